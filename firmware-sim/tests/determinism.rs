//! The simulation is deterministic: fixed dt, rapier's `enhanced-determinism`, seeded sensor
//! noise. Two runs with the same seed give bit-identical CAN frames and ground truth.

use telestab_sim::iso::{self, Attach, Prep};
use telestab_sim::outputs::{CanTx, Recorder};
use telestab_sim::run::Pace;
use telestab_sim::sensors::Sensors;
use telestab_sim::SimMachine;

fn run(seed: u64) -> Recorder {
    let mut m = SimMachine::reference();
    m.sim.tilt_rate_rad_s = 4f64.to_radians();
    m.sim.settle_s = 0.5;
    let mut case = iso::cases(&m, 5, None).remove(0);
    case.prep = Prep::Fixed;
    let mut rec = Recorder::default();
    let tx = CanTx::new(&m.path, &m.sim.sensors).unwrap();
    let attach = Attach {
        bus: Some((Sensors::new(&m.sim.sensors, seed), tx)),
        outputs: vec![Box::new(&mut rec)],
        pace: Pace::Fast,
        stop_after_liftoff_s: None,
    };
    iso::run_case(&m, &case, attach).unwrap();
    rec
}

fn truth_bits(rec: &Recorder) -> Vec<u64> {
    rec.truth
        .iter()
        .flat_map(|t| {
            let mut v = vec![
                t.t_ns,
                t.platform_tilt_rad.to_bits(),
                t.axle_roll_rad.to_bits(),
            ];
            v.extend(t.tyre_normal_n.iter().map(|x| x.to_bits()));
            v.extend(t.cg_m.iter().map(|x| x.to_bits()));
            v.extend(t.accel_mps2.iter().map(|x| x.to_bits()));
            v
        })
        .collect()
}

#[test]
fn same_seed_gives_bit_identical_frames_and_ground_truth() {
    let a = run(42);
    let b = run(42);
    assert!(a.frames.len() > 1000, "{} frames", a.frames.len());
    assert_eq!(a.frames.len(), b.frames.len(), "frame count");
    assert_eq!(a.frames, b.frames, "frame contents");
    assert_eq!(truth_bits(&a), truth_bits(&b), "ground truth bits");
    let c = run(43);
    assert_eq!(
        truth_bits(&a),
        truth_bits(&c),
        "the plant does not depend on the noise seed"
    );
    assert_ne!(
        a.frames, c.frames,
        "another seed must give other sensor noise"
    );
}

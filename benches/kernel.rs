//! `Monitor::step` on the reference machine: mass model → resultant load → reactions (free
//! pivot, or four tyres with compliance at the stop) → stability pyramid with plane and
//! force-angle margins → indices → load-cell cross-check. Seeded, varied inputs.
//! `monitor_step_*` returns the assessment by value, `monitor_step_ref_*` borrows it;
//! `monitor_step_stream_*` is `step` on a continuous 100 Hz stream instead of independent
//! random samples.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use telestab_kernel::{Attitude, AxleMode, Monitor, MonitorConfig, ReactionModel, Sample};
use telestab_machine::MachineFile;

fn samples(n: usize) -> Vec<Sample> {
    // A small deterministic generator (xorshift): no rand dependency, same inputs every run.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|k| {
            let att = Attitude {
                pitch_rad: 0.3 * (next() - 0.5),
                roll_rad: 0.5 * (next() - 0.5),
            };
            let mut s = Sample::at_rest(
                k as u64 * 10_000_000,
                att,
                -0.17 + 1.2 * next(),
                1.24 * next(),
                1600.0 * next(),
            );
            s.accel_mps2 = Vector3::new(4.0 * (next() - 0.5), 2.0 * (next() - 0.5), 0.0);
            s.roll_rate_rad_s = 0.2 * (next() - 0.5);
            s.rear_axle_load_n = Some(2000.0 + 4000.0 * next());
            s
        })
        .collect()
}

/// A continuous 100 Hz sample stream through the same ranges as [`samples`]: every input a
/// sum of two sines of incommensurate periods (0.7–17 s), so consecutive samples are close,
/// as on a machine (the random samples defeat the branch predictors; this does not).
fn stream(n: usize) -> Vec<Sample> {
    use std::f64::consts::TAU;
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.01;
            // In [−1, 1].
            let wave = |p1: f64, p2: f64, phase: f64| {
                0.5 * (TAU * t / p1 + phase).sin() + 0.5 * (TAU * t / p2 + 2.0 * phase).sin()
            };
            let att = Attitude {
                pitch_rad: 0.15 * wave(7.3, 2.9, 0.3),
                roll_rad: 0.25 * wave(11.1, 3.7, 1.1),
            };
            let mut s = Sample::at_rest(
                k as u64 * 10_000_000,
                att,
                0.43 + 0.6 * wave(13.0, 5.1, 0.7),
                0.62 + 0.62 * wave(9.7, 4.3, 2.0),
                800.0 + 800.0 * wave(17.0, 6.1, 0.4),
            );
            s.accel_mps2 = Vector3::new(2.0 * wave(3.1, 1.3, 0.9), wave(2.3, 1.7, 0.2), 0.0);
            s.roll_rate_rad_s = 0.1 * wave(1.9, 0.7, 0.5);
            s.rear_axle_load_n = Some(4000.0 + 2000.0 * wave(5.5, 2.2, 0.1));
            s
        })
        .collect()
}

/// Benchmarks `call` on a fresh monitor over `inputs`. Time only moves forward: each sample
/// gets the next time stamp in place, not copied.
fn bench_monitor(
    c: &mut Criterion,
    name: &str,
    monitor: Monitor,
    inputs: &[Sample],
    mut call: impl FnMut(&mut Monitor, &Sample),
) {
    c.bench_function(name, |b| {
        let mut inputs = inputs.to_vec();
        // A power of two, so picking the next sample is a mask, not a division.
        assert!(inputs.len().is_power_of_two());
        let mask = inputs.len() - 1;
        let mut i = 0usize;
        let mut mon = monitor;
        b.iter(|| {
            let s = &mut inputs[i & mask];
            s.t_ns = i as u64;
            i += 1;
            call(&mut mon, black_box(s));
        })
    });
}

fn bench_step(c: &mut Criterion) {
    let machine = MachineFile::reference()
        .machine()
        .expect("reference machine has a mass model");
    let inputs = samples(1024);
    let stream_inputs = stream(4096);
    for (name, axle) in [
        ("free", AxleMode::Free),
        ("stops", AxleMode::Stops),
        ("locked", AxleMode::Locked),
    ] {
        let config = MonitorConfig::for_machine(&machine, axle, ReactionModel::Platform).unwrap();
        let monitor = Monitor::new(machine, config).unwrap();
        bench_monitor(
            c,
            &format!("monitor_step_{name}"),
            monitor,
            &inputs,
            |m, s| {
                let assessment = m.step(s);
                black_box(&assessment);
            },
        );
        bench_monitor(
            c,
            &format!("monitor_step_stream_{name}"),
            monitor,
            &stream_inputs,
            |m, s| {
                let assessment = m.step(s);
                black_box(&assessment);
            },
        );
        bench_monitor(
            c,
            &format!("monitor_step_ref_{name}"),
            monitor,
            &inputs,
            |m, s| {
                black_box(m.step_ref(s).map(|a| a.min_margin_rad)).ok();
            },
        );
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);

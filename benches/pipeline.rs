//! One monitor cycle of the daemon pipeline on the reference bus: decode the cycle's frames
//! (≈ 10 at 10 ms), update the freshness table, build the sample, `Monitor::step`, decide,
//! encode the status and heartbeat. Criterion reports the mean; before it, a plain loop of
//! 20 000 timed cycles prints p50 / p99 / max (target: p99 ≤ 50 µs).

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use criterion::Criterion;
use telestab_can::Codec;
use telestab_daemon::synthetic::{Ramp, SyntheticBus};
use telestab_daemon::{Pipeline, PipelineOptions};
use telestab_machine::MachineFile;

const MS: u64 = 1_000_000;
const T0: u64 = 1_797_000_000_000_000_000;

fn setup() -> (Pipeline, Vec<Vec<telestab_can::TimedFrame>>) {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/machines/reference.toml"
    ));
    let machine = MachineFile::load(path).unwrap().machine().unwrap();
    let codec = Codec::load(path).unwrap();
    let ramp = Ramp {
        heading_rad: 1.915,
        tilt_rate_rad_s: 0.5f64.to_radians(),
        max_tilt_rad: 0.3,
        boom_angle_rad: 0.6,
        extension_m: 0.8,
        payload_kg: 800.0,
    };
    let mut bus = SyntheticBus::new(codec.clone(), machine, ramp, T0);
    let per_cycle: Vec<Vec<_>> = (0..4000u64)
        .map(|k| bus.frames_until(T0 + k * 10 * MS))
        .collect();
    (
        Pipeline::new(machine, codec, PipelineOptions::default()).unwrap(),
        per_cycle,
    )
}

fn percentiles() {
    let (mut pipe, cycles) = setup();
    let mut times = Vec::with_capacity(cycles.len() * 5);
    for round in 0..5u64 {
        for (k, frames) in cycles.iter().enumerate() {
            let t = T0 + (round * cycles.len() as u64 + k as u64) * 10 * MS;
            let start = Instant::now();
            for f in frames {
                let mut f = *f;
                f.t_ns = t;
                black_box(pipe.feed(&f).1.is_ok());
            }
            black_box(pipe.tick(t, &mut |_| {}).decision.level);
            times.push(start.elapsed().as_nanos() as u64);
        }
    }
    times.drain(..cycles.len()); // the first round includes the start-up
    times.sort_unstable();
    let q = |p: f64| times[((times.len() as f64 * p) as usize).min(times.len() - 1)] as f64 / 1e3;
    println!(
        "pipeline cycle over {} cycles: p50 {:.2} µs, p99 {:.2} µs, max {:.2} µs",
        times.len(),
        q(0.5),
        q(0.99),
        *times.last().unwrap() as f64 / 1e3
    );
}

fn bench(c: &mut Criterion) {
    let (mut pipe, cycles) = setup();
    let mut k = 0usize;
    c.bench_function("pipeline_cycle", |b| {
        b.iter(|| {
            let t = T0 + k as u64 * 10 * MS;
            for f in &cycles[k % cycles.len()] {
                let mut f = *f;
                f.t_ns = t;
                black_box(pipe.feed(&f).1.is_ok());
            }
            k += 1;
            black_box(pipe.tick(t, &mut |_| {}).decision.level)
        })
    });
}

fn main() {
    percentiles();
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    c.final_summary();
}

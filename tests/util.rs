//! Running the binary.

use std::path::PathBuf;
use std::process::{Command, Output};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn reference() -> String {
    root().join("machines/reference.toml").display().to_string()
}

pub fn telestab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_telestab"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run telestab")
}

/// Runs and parses stdout as one JSON object; panics with stderr on failure.
pub fn json(args: &[&str]) -> serde_json::Value {
    let out = telestab(args);
    assert!(
        out.status.success(),
        "telestab {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

pub fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Writes a candump log of the reference bus for a Test 5-like lateral ramp (boom 62°, full
/// extension, unladen, 1°/s) lasting `seconds`, with a one-second gap in the inclinometer at
/// `gap_at_s` when given.
pub fn synthetic_log(dir: &std::path::Path, seconds: f64, gap_at_s: Option<f64>) -> PathBuf {
    use telestab_can::{CandumpWriter, Codec};
    use telestab_daemon::synthetic::{Ramp, SyntheticBus};
    let machine_path = root().join("machines/reference.toml");
    let machine = telestab_machine::MachineFile::load(&machine_path)
        .unwrap()
        .machine()
        .unwrap();
    let codec = Codec::load(&machine_path).unwrap();
    let ramp = Ramp {
        heading_rad: 90f64.to_radians() + (0.628f64 / 1.75).atan(),
        tilt_rate_rad_s: 1f64.to_radians(),
        max_tilt_rad: 30f64.to_radians(),
        boom_angle_rad: 62f64.to_radians(),
        extension_m: 1.24,
        payload_kg: 0.0,
    };
    let t0 = 1_797_000_000_000_000_000u64;
    let mut bus = SyntheticBus::new(codec, machine, ramp, t0);
    let path = dir.join("ramp.log");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = CandumpWriter::new(file, "can0");
    let step = 10_000_000u64;
    let end = t0 + (seconds * 1e9) as u64;
    let mut t = t0;
    while t < end {
        if let Some(g) = gap_at_s {
            let g0 = t0 + (g * 1e9) as u64;
            if t >= g0 && t < g0 + 1_000_000_000 {
                bus.silenced = vec![telestab_kernel::Input::Pitch];
            } else {
                bus.silenced.clear();
            }
        }
        for f in bus.frames_until(t) {
            w.write(&f).unwrap();
        }
        t += step;
    }
    w.finish().unwrap();
    path
}

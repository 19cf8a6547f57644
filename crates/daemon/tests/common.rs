//! Shared set-up: the reference machine, its codec and a pipeline. Each test binary uses a
//! part of it.
#![allow(dead_code)]

use std::path::PathBuf;

use telestab_can::Codec;
use telestab_daemon::synthetic::{Ramp, SyntheticBus};
use telestab_daemon::{Pipeline, PipelineOptions};
use telestab_kernel::Machine;
use telestab_machine::MachineFile;

pub const MS: u64 = 1_000_000;
/// A realistic epoch (2026) so time arithmetic runs on real magnitudes.
pub const T0: u64 = 1_797_000_000_000_000_000;

pub fn machine_path() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../machines/reference.toml"
    ))
}

pub fn machine() -> Machine {
    MachineFile::load(&machine_path())
        .unwrap()
        .machine()
        .unwrap()
}

pub fn codec() -> Codec {
    Codec::load(&machine_path()).unwrap()
}

pub fn pipeline() -> Pipeline {
    Pipeline::new(machine(), codec(), PipelineOptions::default()).unwrap()
}

/// ISO Test 5-like: boom 62°, full extension, unladen, lateral heading (V1 parallel to the
/// tilt axis), tilting at `rate_deg_s`.
pub fn lateral_ramp(rate_deg_s: f64) -> Ramp {
    Ramp {
        heading_rad: 90f64.to_radians() + (0.628f64 / 1.75).atan(),
        tilt_rate_rad_s: rate_deg_s.to_radians(),
        max_tilt_rad: 20f64.to_radians(),
        boom_angle_rad: 62f64.to_radians(),
        extension_m: 1.24,
        payload_kg: 0.0,
    }
}

pub fn bus(ramp: Ramp) -> SyntheticBus {
    SyntheticBus::new(codec(), machine(), ramp, T0)
}

/// Travel position (boom lowest, retracted), unladen, same heading and rate.
pub fn travel_ramp(rate_deg_s: f64) -> Ramp {
    Ramp {
        boom_angle_rad: (-10f64).to_radians(),
        extension_m: 0.0,
        ..lateral_ramp(rate_deg_s)
    }
}

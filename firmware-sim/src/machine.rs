//! The machine as the simulator needs it: the machine file (one source of truth with the
//! kernel) plus the simulator's own `[sim]` table.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use telestab_kernel::{BoomModel, Geometry, LoadCell, Machine, MassModel, Tyres};
use telestab_machine::MachineFile;

use crate::config::{RawSim, SimParams};
use crate::error::SimError;

/// Where the mass model came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MassSource {
    /// The machine file's `[mass]` and `[boom]` tables.
    File,
    /// The file has no mass model: [`fallback_mass_model`] (stated in the README).
    Fallback,
}

/// Everything the simulator knows about one machine.
#[derive(Clone, Debug)]
pub struct SimMachine {
    /// Machine name.
    pub name: String,
    /// The file it came from (`machines/reference.toml` for the compiled-in reference).
    pub path: PathBuf,
    /// Contacts and pivot.
    pub geometry: Geometry,
    /// Component mass model (the kernel's CG model).
    pub mass: MassModel,
    /// Where [`SimMachine::mass`] came from.
    pub mass_source: MassSource,
    /// Tyre vertical stiffness and damping.
    pub tyres: Tyres,
    /// Loaded tyre radius (wheel centre height), m.
    pub tyre_radius_m: f64,
    /// Rear-axle load cell calibration.
    pub load_cell: LoadCell,
    /// `[sim]`.
    pub sim: SimParams,
    /// The file's TOML text (for the `[bus]` mapping), when loaded from a file.
    pub toml_text: Option<String>,
}

/// The mass model used when the machine file has none: a least-squares fit of the paper's
/// Table 4 rows EP-1…EP-9 (12 mm RMS) with the boom pivot fixed at (−0.25, 0, 1.35) m and a
/// 350 kg boom base at 1.6 m along the boom (CG data cannot separate these, NOTES.md).
pub fn fallback_mass_model() -> MassModel {
    MassModel {
        chassis_mass_kg: 1910.0,
        chassis_cg_m: Point3::new(0.6875, -0.0825, 0.6453),
        chassis_gyration_m: 0.8,
        boom: BoomModel {
            pivot_m: Point3::new(-0.25, 0.0, 1.35),
            angle_gain: 1.1564,
            angle_offset_rad: (-9.68f64).to_radians(),
            base_mass_kg: 350.0,
            base_cg_along_m: 1.6,
            base_cg_normal_m: 0.0,
            moving_mass_kg: 451.8,
            moving_cg_along_m: 1.0899,
            moving_cg_normal_m: 0.0,
            tip_along_m: 2.2076,
            tip_normal_m: 0.0,
            load_centre_from_tip_m: Vector3::new(0.8432, -0.0956, 0.146),
            max_extension_m: 1.24,
            min_angle_rad: (-10f64).to_radians(),
            max_angle_rad: 62f64.to_radians(),
        },
        max_payload_kg: 1600.0,
    }
}

impl SimMachine {
    fn from_file(file: MachineFile, text: Option<String>) -> Result<SimMachine, SimError> {
        let raw = match &text {
            Some(t) => RawSim::from_toml_str(t)?,
            None => RawSim::default(),
        };
        let sim = raw.validate()?;
        let (mass, mass_source) = match file.mass {
            Some(m) => (m, MassSource::File),
            None => (fallback_mass_model(), MassSource::Fallback),
        };
        let m = SimMachine {
            name: file.name.clone(),
            path: file.path.clone(),
            geometry: file.geometry,
            mass,
            mass_source,
            tyres: file.tyres,
            tyre_radius_m: file.tyre_radius_m,
            load_cell: file.load_cell,
            sim,
            toml_text: text,
        };
        m.kernel_machine().validate()?;
        Ok(m)
    }

    /// Loads a machine file (its own tables through `telestab-machine`, `[sim]` here).
    pub fn load(path: &Path) -> Result<SimMachine, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::io(path.display().to_string(), e))?;
        let file = MachineFile::from_toml_str(&text, path)
            .map_err(|e| SimError::Machine(e.to_string()))?;
        SimMachine::from_file(file, Some(text))
    }

    /// The reference machine (`machines/reference.toml`, compiled into `telestab-machine`).
    pub fn reference() -> SimMachine {
        let text = include_str!("../../machines/reference.toml").to_string();
        let mut m = SimMachine::from_file(MachineFile::reference(), Some(text))
            .expect("machines/reference.toml is valid for the simulator (tested)");
        // The file itself (the CAN codec reads its [bus] and the DBC it names), when the
        // workspace is there; otherwise the relative path.
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../machines/reference.toml");
        if let Ok(abs) = p.canonicalize() {
            m.path = abs;
        }
        m
    }

    /// The kernel's view of this machine.
    pub fn kernel_machine(&self) -> Machine {
        Machine {
            geometry: self.geometry,
            mass: self.mass,
            tyres: self.tyres,
            load_cell: self.load_cell,
        }
    }

    /// Machine weight at a payload, N.
    pub fn weight_n(&self, payload_kg: f64) -> f64 {
        (self.mass.unladen_mass_kg() + payload_kg) * telestab_kernel::GRAVITY_MPS2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_loads_with_a_valid_mass_model() {
        let m = SimMachine::reference();
        m.mass.validate().unwrap();
        assert!(m.tyre_radius_m > 0.1);
        let unladen = m.mass.unladen_mass_kg();
        assert!((2000.0..3500.0).contains(&unladen), "{unladen}");
    }

    #[test]
    fn fallback_reproduces_table_4_ep1() {
        let s = fallback_mass_model()
            .state((-10f64).to_radians(), 0.0, 0.0)
            .unwrap();
        assert!((s.cg_m - Point3::new(0.7632, -0.0617, 0.7035)).norm() < 0.03);
    }
}

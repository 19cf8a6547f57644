//! One machine, as the kernel needs it: geometry, mass model, tyres and the load cell.

use crate::cg::MassModel;
use crate::error::{check_param, Field, KernelError};
use crate::geometry::Geometry;

/// Tyre compliance, used where the support is statically indeterminate (four wheels on the
/// ground with the rear axle locked or at its stop).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tyres {
    /// Vertical (radial) stiffness of one tyre, N/m, the same for the four tyres.
    pub vertical_stiffness_n_per_m: f64,
    /// Vertical damping of one tyre, N·s/m (used by the simulator only).
    pub vertical_damping_n_s_per_m: f64,
}

impl Tyres {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), KernelError> {
        check_param(
            self.vertical_stiffness_n_per_m,
            1.0e3,
            1.0e9,
            Field::TyreStiffness,
        )?;
        check_param(
            self.vertical_damping_n_s_per_m,
            0.0,
            1.0e8,
            Field::TyreStiffness,
        )
    }
}

impl Default for Tyres {
    /// A 12.0/75-18 class telehandler tyre at 6 bar: about 500 kN/m.
    fn default() -> Tyres {
        Tyres {
            vertical_stiffness_n_per_m: 5.0e5,
            vertical_damping_n_s_per_m: 5.0e3,
        }
    }
}

/// The rear-axle load cell: `reading_n = gain · rear_axle_reaction_n + offset_n`, where the
/// rear-axle reaction is the total normal load on the rear axle. EN 15000 LLMC systems cut
/// the aggravating movements when the reading falls to `cutoff_n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadCell {
    /// Fraction of the rear-axle reaction the cell sees.
    pub gain: f64,
    /// Reading with no load on the axle, N.
    pub offset_n: f64,
    /// Reading at which the LLMC cuts off, N.
    pub cutoff_n: f64,
}

impl LoadCell {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), KernelError> {
        check_param(self.gain, 1.0e-4, 10.0, Field::LoadCell)?;
        check_param(self.offset_n, -1.0e6, 1.0e6, Field::LoadCell)?;
        check_param(self.cutoff_n, -1.0e6, 1.0e6, Field::LoadCell)
    }

    /// Expected reading for a rear-axle reaction, N.
    pub fn reading_n(&self, rear_axle_reaction_n: f64) -> f64 {
        self.gain * rear_axle_reaction_n + self.offset_n
    }

    /// Rear-axle reaction implied by a reading, N.
    pub fn reaction_n(&self, reading_n: f64) -> f64 {
        self.inverse().reaction_n(reading_n)
    }

    /// [`LoadCell::reaction_n`] with the gain inverted once, for a monitor to keep: a
    /// multiplication each cycle instead of a division.
    pub(crate) fn inverse(&self) -> LoadCellInverse {
        LoadCellInverse {
            offset_n: self.offset_n,
            per_gain: 1.0 / self.gain,
        }
    }
}

/// A load cell's reading → rear-axle reaction map (see [`LoadCell::inverse`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LoadCellInverse {
    offset_n: f64,
    /// `1/gain`.
    per_gain: f64,
}

impl LoadCellInverse {
    /// Rear-axle reaction implied by a reading, N.
    pub(crate) fn reaction_n(&self, reading_n: f64) -> f64 {
        (reading_n - self.offset_n) * self.per_gain
    }
}

impl Default for LoadCell {
    /// A cell that reads the whole rear-axle reaction, cutting off at 2600 N.
    fn default() -> LoadCell {
        LoadCell {
            gain: 1.0,
            offset_n: 0.0,
            cutoff_n: 2600.0,
        }
    }
}

/// Everything the kernel knows about one machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Machine {
    /// Contacts and pivot.
    pub geometry: Geometry,
    /// Component mass model.
    pub mass: MassModel,
    /// Tyre compliance.
    pub tyres: Tyres,
    /// Rear-axle load cell.
    pub load_cell: LoadCell,
}

impl Machine {
    /// Checks every part.
    pub fn validate(&self) -> Result<(), KernelError> {
        self.geometry.validate()?;
        self.mass.validate()?;
        self.tyres.validate()?;
        self.load_cell.validate()
    }
}

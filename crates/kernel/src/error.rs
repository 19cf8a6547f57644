//! The kernel's error type: a small `Copy` enum with numeric payloads, never a message string.

use core::fmt;

use crate::Input;

/// A machine parameter named in [`KernelError`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Field {
    /// `Geometry::wheelbase_m`.
    Wheelbase,
    /// `Geometry::front_track_m`.
    FrontTrack,
    /// `Geometry::rear_track_m`.
    RearTrack,
    /// `Geometry::pivot_height_m`.
    PivotHeight,
    /// `Geometry::axle_stop_rad`.
    AxleStop,
    /// A component mass of the mass model.
    Mass,
    /// A centre-of-gravity coordinate (of a component, or a CG override).
    Cg,
    /// A boom dimension of the mass model.
    Boom,
    /// Tyre vertical stiffness.
    TyreStiffness,
    /// A nominal margin used to normalise margins.
    NominalMargin,
    /// A decision or monitor threshold.
    Threshold,
    /// The load-cell calibration.
    LoadCell,
}

impl Field {
    /// Lowercase name.
    pub const fn name(self) -> &'static str {
        match self {
            Field::Wheelbase => "wheelbase",
            Field::FrontTrack => "front_track",
            Field::RearTrack => "rear_track",
            Field::PivotHeight => "pivot_height",
            Field::AxleStop => "axle_stop",
            Field::Mass => "mass",
            Field::Cg => "cg",
            Field::Boom => "boom",
            Field::TyreStiffness => "tyre_stiffness",
            Field::NominalMargin => "nominal_margin",
            Field::Threshold => "threshold",
            Field::LoadCell => "load_cell",
        }
    }
}

/// Everything that can go wrong in the kernel. No variant ever comes with a "stable" answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KernelError {
    /// A measured input is NaN or infinite.
    NonFinite {
        /// Which input.
        input: Input,
    },
    /// A measured input is outside its physically possible range.
    OutOfRange {
        /// Which input.
        input: Input,
        /// The value received (SI).
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// A machine parameter is NaN or infinite.
    NonFiniteParameter {
        /// Which parameter.
        field: Field,
    },
    /// A machine parameter is outside its sensible range.
    ParameterOutOfRange {
        /// Which parameter.
        field: Field,
        /// The value given (SI).
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// The support points are collinear (or the load has no component into the support):
    /// the equilibrium equations have no unique solution.
    Singular,
    /// The support contacts do not form a strictly convex polygon of 3 to 8 vertices.
    BadPolygon,
    /// The resultant force does not press the machine onto its support (|F| ≈ 0 or pointing
    /// away from the ground): no margin is defined.
    NoDownforce,
    /// The CG lies on or below the support plane (e.g. below the plane through the front
    /// contacts and the elevated pivot): the stability pyramid is inverted and undefined.
    CgBelowSupport,
    /// The monitor has no mass model (a geometry-only machine file): give a CG and mass.
    NoMassModel,
    /// The sample's time stamp is earlier than the previous one.
    TimeWentBackwards {
        /// Previous sample time, ns.
        previous_ns: u64,
        /// This sample's time, ns.
        now_ns: u64,
    },
}

impl fmt::Display for KernelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            KernelError::NonFinite { input } => write!(f, "input {input} is not finite"),
            KernelError::OutOfRange {
                input,
                value,
                min,
                max,
            } => write!(
                f,
                "input {input} = {value} {} is outside [{min}, {max}]",
                input.unit()
            ),
            KernelError::NonFiniteParameter { field } => {
                write!(f, "machine parameter {} is not finite", field.name())
            }
            KernelError::ParameterOutOfRange {
                field,
                value,
                min,
                max,
            } => write!(
                f,
                "machine parameter {} = {value} is outside [{min}, {max}]",
                field.name()
            ),
            KernelError::Singular => f.write_str("support points are collinear: singular system"),
            KernelError::BadPolygon => {
                f.write_str("support contacts do not form a convex polygon of 3..=8 vertices")
            }
            KernelError::NoDownforce => {
                f.write_str("resultant force does not press the machine onto its support")
            }
            KernelError::NoMassModel => {
                f.write_str("the machine has no mass model: give the CG and the mass")
            }
            KernelError::CgBelowSupport => {
                f.write_str("centre of gravity lies on or below the support plane")
            }
            KernelError::TimeWentBackwards {
                previous_ns,
                now_ns,
            } => write!(
                f,
                "sample time went backwards: {now_ns} ns after {previous_ns} ns"
            ),
        }
    }
}

impl core::error::Error for KernelError {}

/// Checks a parameter is finite and within `[min, max]`.
pub(crate) fn check_param(value: f64, min: f64, max: f64, field: Field) -> Result<(), KernelError> {
    if !value.is_finite() {
        Err(KernelError::NonFiniteParameter { field })
    } else if value < min || value > max {
        Err(KernelError::ParameterOutOfRange {
            field,
            value,
            min,
            max,
        })
    } else {
        Ok(())
    }
}

/// Checks a measured input is finite and within `[min, max]`.
#[inline(always)]
pub(crate) fn check_input(value: f64, min: f64, max: f64, input: Input) -> Result<(), KernelError> {
    // The common case first, in one branch; which error it is only when it fails.
    if value >= min && value <= max && value.is_finite() {
        Ok(())
    } else if !value.is_finite() {
        Err(KernelError::NonFinite { input })
    } else if value < min || value > max {
        Err(KernelError::OutOfRange {
            input,
            value,
            min,
            max,
        })
    } else {
        Ok(())
    }
}

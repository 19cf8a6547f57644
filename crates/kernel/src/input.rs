//! The kernel's measured inputs, named once. The CAN mapping, the freshness table and the
//! kernel's `NonFinite`/`OutOfRange` errors all refer to inputs by this enum.

use core::fmt;

/// One measured input of [`crate::Sample`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Input {
    /// Chassis pitch, rad, + nose down (right-hand rotation about machine +y).
    Pitch,
    /// Chassis roll, rad, + left side up (right-hand rotation about machine +x).
    Roll,
    /// Chassis roll rate, rad/s, about machine +x.
    RollRate,
    /// Chassis pitch rate, rad/s, about machine +y.
    PitchRate,
    /// Vehicle acceleration along machine x, m/s², gravity removed.
    AccelX,
    /// Vehicle acceleration along machine y, m/s², gravity removed.
    AccelY,
    /// Vehicle acceleration along machine z, m/s², gravity removed.
    AccelZ,
    /// Boom elevation angle, rad, + raises the boom tip.
    BoomAngle,
    /// Telescopic extension, m, 0 = fully retracted.
    BoomExtension,
    /// Payload mass on the attachment, kg.
    Payload,
    /// Rear-axle load-cell reading, N.
    RearAxleLoad,
    /// Rear-axle oscillation angle relative to the chassis, rad, + when the chassis rolls
    /// left-side-up relative to the axle.
    AxleAngle,
    /// Vehicle speed, m/s, + forward.
    VehicleSpeed,
}

impl Input {
    /// Every input, in declaration order.
    pub const ALL: [Input; 13] = [
        Input::Pitch,
        Input::Roll,
        Input::RollRate,
        Input::PitchRate,
        Input::AccelX,
        Input::AccelY,
        Input::AccelZ,
        Input::BoomAngle,
        Input::BoomExtension,
        Input::Payload,
        Input::RearAxleLoad,
        Input::AxleAngle,
        Input::VehicleSpeed,
    ];

    /// Number of inputs (length of [`Input::ALL`]).
    pub const COUNT: usize = Self::ALL.len();

    /// Dense index, `0..Input::COUNT`, for fixed-size tables.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The snake_case name used in machine files and JSON (`"rear_axle_load"`).
    pub const fn name(self) -> &'static str {
        match self {
            Input::Pitch => "pitch",
            Input::Roll => "roll",
            Input::RollRate => "roll_rate",
            Input::PitchRate => "pitch_rate",
            Input::AccelX => "accel_x",
            Input::AccelY => "accel_y",
            Input::AccelZ => "accel_z",
            Input::BoomAngle => "boom_angle",
            Input::BoomExtension => "boom_extension",
            Input::Payload => "payload",
            Input::RearAxleLoad => "rear_axle_load",
            Input::AxleAngle => "axle_angle",
            Input::VehicleSpeed => "vehicle_speed",
        }
    }

    /// SI unit of the kernel-side value.
    pub const fn unit(self) -> &'static str {
        match self {
            Input::Pitch | Input::Roll | Input::BoomAngle | Input::AxleAngle => "rad",
            Input::RollRate | Input::PitchRate => "rad/s",
            Input::AccelX | Input::AccelY | Input::AccelZ => "m/s2",
            Input::BoomExtension => "m",
            Input::Payload => "kg",
            Input::RearAxleLoad => "N",
            Input::VehicleSpeed => "m/s",
        }
    }

    /// Inverse of [`Input::name`].
    pub fn from_name(name: &str) -> Option<Input> {
        Input::ALL.iter().copied().find(|i| i.name() == name)
    }
}

impl fmt::Display for Input {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_matches_position_and_names_round_trip() {
        for (i, input) in Input::ALL.iter().enumerate() {
            assert_eq!(input.index(), i);
            assert_eq!(Input::from_name(input.name()), Some(*input));
        }
        assert_eq!(Input::from_name("nope"), None);
    }
}

//! The virtual tilt-rotary platform (paper section 4): a tilt table rotating about the global
//! y axis (through the global origin) carrying a turntable that rotates about the table's
//! normal. Both are driven kinematically by rate-limited ramps.
//!
//! Poses follow [`telestab_kernel::frames`]: `global_from_turntable = R_y(α)·R_z(β)`; a
//! machine standing on the turntable with its frame at `machine − centre` therefore has
//! `global_from_machine = R_y(α)·R_z(β)` (the kernel's platform pose).

use nalgebra::{Rotation3, Vector3};
use telestab_kernel::frames::{global_from_machine_platform, rot_y};

/// A rate-limited set point: moves towards `target` at most `rate` per second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    /// Current value.
    pub value: f64,
    /// Where it is going.
    pub target: f64,
    /// Largest rate of change, units per second (> 0).
    pub rate: f64,
    /// Rate of change during the last step, units per second.
    pub velocity: f64,
}

impl Ramp {
    /// A ramp at rest at `value`.
    pub fn new(value: f64, rate: f64) -> Ramp {
        Ramp {
            value,
            target: value,
            rate,
            velocity: 0.0,
        }
    }

    /// Advances by `dt_s`; returns the new value.
    pub fn step(&mut self, dt_s: f64) -> f64 {
        let max = self.rate * dt_s;
        let d = (self.target - self.value).clamp(-max, max);
        self.value += d;
        self.velocity = d / dt_s;
        self.value
    }

    /// True once the value has reached the target.
    pub fn done(&self) -> bool {
        self.value == self.target
    }
}

/// The platform's state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformState {
    /// Tilt α about the global y axis, rad (+ puts the machine's nose down at β = 0).
    pub tilt_rad: f64,
    /// Turntable heading β about the table normal, rad (this project's convention).
    pub heading_rad: f64,
    /// dα/dt, rad/s.
    pub tilt_rate_rad_s: f64,
    /// dβ/dt, rad/s.
    pub heading_rate_rad_s: f64,
}

impl PlatformState {
    /// `global_from_turntable = R_y(α)·R_z(β)`.
    pub fn global_from_turntable(&self) -> Rotation3<f64> {
        global_from_machine_platform(self.tilt_rad, self.heading_rad)
    }

    /// Unit normal of the table surface, global frame.
    pub fn normal(&self) -> Vector3<f64> {
        rot_y(self.tilt_rad) * Vector3::z()
    }

    /// Angular velocity of the turntable, global frame, rad/s.
    pub fn angular_velocity(&self) -> Vector3<f64> {
        Vector3::y() * self.tilt_rate_rad_s + self.normal() * self.heading_rate_rad_s
    }

    /// Velocity of the turntable-fixed point currently at `p` (global), m/s.
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.angular_velocity().cross(p)
    }
}

/// The two ramps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Platform {
    /// Tilt ramp, rad.
    pub tilt: Ramp,
    /// Heading ramp, rad.
    pub heading: Ramp,
}

impl Platform {
    /// A platform at rest at `tilt`, `heading`.
    pub fn new(tilt_rad: f64, heading_rad: f64, tilt_rate: f64, heading_rate: f64) -> Platform {
        Platform {
            tilt: Ramp::new(tilt_rad, tilt_rate),
            heading: Ramp::new(heading_rad, heading_rate),
        }
    }

    /// Advances both ramps by `dt_s` and returns the state at the end of the step.
    pub fn step(&mut self, dt_s: f64) -> PlatformState {
        self.tilt.step(dt_s);
        self.heading.step(dt_s);
        self.state()
    }

    /// The current state.
    pub fn state(&self) -> PlatformState {
        PlatformState {
            tilt_rad: self.tilt.value,
            heading_rad: self.heading.value,
            tilt_rate_rad_s: self.tilt.velocity,
            heading_rate_rad_s: self.heading.velocity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn ramp_is_rate_limited_and_lands_exactly() {
        let mut r = Ramp::new(0.0, 2.0);
        r.target = 1.0;
        r.step(0.1);
        assert_relative_eq!(r.value, 0.2, epsilon = 1e-15);
        assert_relative_eq!(r.velocity, 2.0, epsilon = 1e-12);
        for _ in 0..10 {
            r.step(0.1);
        }
        assert_eq!(r.value, 1.0);
        assert!(r.done());
        assert_eq!(r.velocity, 0.0);
    }

    #[test]
    fn point_velocity_is_the_derivative_of_the_pose() {
        let q = Vector3::new(1.2, -0.4, 0.3);
        let s = PlatformState {
            tilt_rad: 0.2,
            heading_rad: 0.7,
            tilt_rate_rad_s: 0.05,
            heading_rate_rad_s: 0.1,
        };
        let dt = 1e-6;
        let s2 = PlatformState {
            tilt_rad: s.tilt_rad + s.tilt_rate_rad_s * dt,
            heading_rad: s.heading_rad + s.heading_rate_rad_s * dt,
            ..s
        };
        let p1 = s.global_from_turntable() * q;
        let p2 = s2.global_from_turntable() * q;
        assert_relative_eq!((p2 - p1) / dt, s.point_velocity(&p1), epsilon = 1e-6);
    }
}

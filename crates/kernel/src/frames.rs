//! Frames, rotation order and sign conventions — written down once.
//!
//! **Machine frame** (`machine`): fixed to the front chassis. Origin on the ground plane
//! directly below the rear-axle centre; +x forward (rear axle → front axle), +y to the
//! **left**, +z up; metres. Right-hand wheels have y < 0.
//!
//! **Global frame** (`global`): +z vertical up, fixed to the ground.
//!
//! **Platform pose** (the virtual tilt-rotary platform of the paper): tilt `α` about the
//! global y axis, then heading `β` about the platform normal. The rotation that maps machine
//! vectors into the global frame is
//! `global_from_machine = R_y(α)·R_z(β)`, i.e. `v_global = R_y(α)·R_z(β)·v_machine`.
//! (The paper's `R_n(β)·R_y(α)` with `n = (sin α, 0, cos α)` is the same matrix.) With α > 0
//! the +x end goes down: at β = 0 the machine faces the tilt axis nose-down (longitudinal
//! tests). At β = 90° the machine's +x points along global +y and its **right** side is
//! downhill; β = 90° + atan(t/2 / wheelbase) puts the right virtual roll axis V1 (P→FR)
//! parallel to the tilt axis (the ISO lateral tests; the paper's figures use 360° − β).
//!
//! **Chassis attitude** (what an inclinometer on the chassis reports): pitch `p` then roll `r`,
//! `global_from_machine = R_y(p)·R_x(r)` (yaw is irrelevant to stability and taken as 0).
//! `pitch_rad` > 0 is nose down (right-hand about +y); `roll_rad` > 0 is left side up,
//! i.e. rolled towards the right (right-hand about +x). Gravity in the machine frame is then
//! `g·(sin p, −sin r·cos p, −cos r·cos p)`.
//!
//! **Acceleration convention**: `accel_mps2` is the vehicle's kinematic acceleration in the
//! machine frame (gravity removed); braking while driving forward is `accel_mps2.x < 0`.
//! The quasi-static loading per unit mass at the CG is `g_machine − accel` (d'Alembert).

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::trig::{sin_cos, sin_cos_pair};

/// Gravitational acceleration used throughout (the paper's value), m/s².
pub const GRAVITY_MPS2: f64 = 9.81;

/// `R_y(angle)`: right-hand rotation about +y.
pub fn rot_y(angle_rad: f64) -> Rotation3<f64> {
    let (s, c) = sin_cos(angle_rad);
    Rotation3::from_matrix_unchecked(Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c))
}

/// `R_x(angle)`: right-hand rotation about +x.
pub fn rot_x(angle_rad: f64) -> Rotation3<f64> {
    let (s, c) = sin_cos(angle_rad);
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// `R_z(angle)`: right-hand rotation about +z.
pub fn rot_z(angle_rad: f64) -> Rotation3<f64> {
    let (s, c) = sin_cos(angle_rad);
    Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
}

/// Rotation about an arbitrary axis (Rodrigues' formula); `axis` need not be unit length.
/// Returns `None` for a zero or non-finite axis.
pub fn rot_axis(axis: &Vector3<f64>, angle_rad: f64) -> Option<Rotation3<f64>> {
    let n = axis.norm();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let k = axis / n;
    let kx = k.cross_matrix();
    let m =
        Matrix3::identity() + kx * libm::sin(angle_rad) + kx * kx * (1.0 - libm::cos(angle_rad));
    Some(Rotation3::from_matrix_unchecked(m))
}

/// The platform pose: `global_from_machine = R_y(tilt)·R_z(heading)` (paper Annex 1,
/// corrected A13).
pub fn global_from_machine_platform(tilt_rad: f64, heading_rad: f64) -> Rotation3<f64> {
    rot_y(tilt_rad) * rot_z(heading_rad)
}

/// Chassis attitude as an inclinometer reports it. See the module docs for signs.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Attitude {
    /// Pitch, rad, + nose down.
    pub pitch_rad: f64,
    /// Roll, rad, + left side up (rolled to the right).
    pub roll_rad: f64,
}

impl Attitude {
    /// `global_from_machine = R_y(pitch)·R_x(roll)`.
    pub fn global_from_machine(&self) -> Rotation3<f64> {
        rot_y(self.pitch_rad) * rot_x(self.roll_rad)
    }

    /// Unit vector of gravity ("down") in the machine frame.
    pub fn down_in_machine(&self) -> Vector3<f64> {
        let ([sp, sr], [cp, cr]) = sin_cos_pair([self.pitch_rad, self.roll_rad]);
        Vector3::new(sp, -sr * cp, -cr * cp)
    }

    /// The attitude whose gravity direction equals `down` (any length > 0, machine frame).
    /// Returns `None` for a zero or non-finite vector.
    pub fn from_down(down: &Vector3<f64>) -> Option<Attitude> {
        let n = down.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let d = down / n;
        Some(Attitude {
            pitch_rad: libm::asin(d.x.clamp(-1.0, 1.0)),
            roll_rad: libm::atan2(-d.y, -d.z),
        })
    }

    /// The chassis attitude of a machine standing on the platform at `tilt`, `heading`.
    pub fn from_platform(tilt_rad: f64, heading_rad: f64) -> Attitude {
        let down = global_from_machine_platform(tilt_rad, heading_rad).inverse()
            * Vector3::new(0.0, 0.0, -1.0);
        // A unit vector is never zero: from_down cannot fail here.
        Attitude::from_down(&down).unwrap_or_default()
    }

    /// Angle between the machine's +z axis and the vertical, rad (the platform tilt).
    pub fn tilt_rad(&self) -> f64 {
        libm::acos((-self.down_in_machine().z).clamp(-1.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn assert_orthonormal(r: &Rotation3<f64>) {
        let m = r.matrix();
        assert_relative_eq!(m * m.transpose(), Matrix3::identity(), epsilon = 1e-12);
        assert_relative_eq!(m.determinant(), 1.0, epsilon = 1e-12);
    }

    #[test]
    fn platform_rotation_is_paper_a13_corrected_and_orthonormal() {
        let (a, b) = (0.3_f64, 1.1_f64);
        let r = global_from_machine_platform(a, b);
        assert_orthonormal(&r);
        let (sa, ca, sb, cb) = (a.sin(), a.cos(), b.sin(), b.cos());
        // A13 with the (3,1) sign corrected.
        let a13 = Matrix3::new(ca * cb, -sb * ca, sa, sb, cb, 0.0, -sa * cb, sb * sa, ca);
        assert_relative_eq!(*r.matrix(), a13, epsilon = 1e-12);
        // R_n(β)·R_y(α) with n = (sin α, 0, cos α) is the same rotation.
        let n = Vector3::new(sa, 0.0, ca);
        let rn = rot_axis(&n, b).unwrap() * rot_y(a);
        assert_relative_eq!(*rn.matrix(), *r.matrix(), epsilon = 1e-12);
    }

    #[test]
    fn positive_tilt_puts_the_nose_down_at_zero_heading() {
        let r = global_from_machine_platform(0.2, 0.0);
        let nose = r * Vector3::x();
        assert!(nose.z < 0.0);
        // Heading 90°: the right side (−y) is downhill.
        let r = global_from_machine_platform(0.2, core::f64::consts::FRAC_PI_2);
        assert!((r * -Vector3::y()).z < 0.0);
    }

    #[test]
    fn attitude_round_trips_through_gravity() {
        for &(p, r) in &[(0.0, 0.0), (0.1, -0.2), (-0.4, 0.3), (0.7, 1.2)] {
            let att = Attitude {
                pitch_rad: p,
                roll_rad: r,
            };
            let down = att.global_from_machine().inverse() * Vector3::new(0.0, 0.0, -1.0);
            assert_relative_eq!(down, att.down_in_machine(), epsilon = 1e-12);
            let back = Attitude::from_down(&down).unwrap();
            assert_relative_eq!(back.pitch_rad, p, epsilon = 1e-12);
            assert_relative_eq!(back.roll_rad, r, epsilon = 1e-12);
            assert_orthonormal(&att.global_from_machine());
        }
        assert!(Attitude::from_down(&Vector3::zeros()).is_none());
    }

    #[test]
    fn platform_attitude_has_platform_tilt_for_every_heading() {
        for k in 0..36 {
            let b = k as f64 * 10f64.to_radians();
            let att = Attitude::from_platform(0.25, b);
            assert_relative_eq!(att.tilt_rad(), 0.25, epsilon = 1e-12);
            let down = global_from_machine_platform(0.25, b).inverse() * -Vector3::z();
            assert_relative_eq!(att.down_in_machine(), down, epsilon = 1e-12);
        }
    }
}

//! Tyre–platform contact: a unilateral point contact with a linear spring-damper along the
//! platform normal (vertical stiffness and damping from the machine file's `[tyres]`), and
//! the in-plane anti-slide constraints (see [`crate::config::AntiSlide`]).
//!
//! The contact point is fixed in the wheel's body (the chassis for the front wheels, the rear
//! axle for the rear ones) at the kernel's contact coordinates `(x, ±track/2, 0)`, so the
//! simulated and the quasi-static contact geometry are the same points. The normal force is
//! computed by us every step, so it is read exactly, not estimated from solver impulses.

use nalgebra::Vector3;
use telestab_kernel::ContactId;

/// The four tyres in the order used by every per-tyre array: FR, FL, RR, RL.
pub const TYRES: [ContactId; 4] = [
    ContactId::FrontRight,
    ContactId::FrontLeft,
    ContactId::RearRight,
    ContactId::RearLeft,
];

/// Index of a wheel contact in [`TYRES`] order (`None` for the pivot and outriggers).
pub fn tyre_index(id: ContactId) -> Option<usize> {
    TYRES.iter().position(|t| *t == id)
}

/// Normal force of a unilateral spring-damper contact, N (≥ 0).
///
/// `penetration_m` > 0 when the contact point is below the platform surface;
/// `penetration_rate_m_s` is its time derivative. The damper never pulls: the force is
/// clamped at zero, so a tyre leaving the surface carries exactly zero.
pub fn normal_force_n(
    stiffness_n_per_m: f64,
    damping_n_s_per_m: f64,
    penetration_m: f64,
    penetration_rate_m_s: f64,
) -> f64 {
    if penetration_m <= 0.0 {
        return 0.0;
    }
    (stiffness_n_per_m * penetration_m + damping_n_s_per_m * penetration_rate_m_s).max(0.0)
}

/// In-plane spring-damper force along the unit direction `dir` (platform plane): pulls the
/// contact point at displacement `disp` (from its anchor) and relative velocity `vel` back.
pub fn chock_force_n(
    stiffness_n_per_m: f64,
    damping_n_s_per_m: f64,
    dir: &Vector3<f64>,
    disp: &Vector3<f64>,
    vel: &Vector3<f64>,
) -> Vector3<f64> {
    dir * -(stiffness_n_per_m * disp.dot(dir) + damping_n_s_per_m * vel.dot(dir))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn tyre_order_and_index() {
        assert_eq!(tyre_index(ContactId::RearLeft), Some(3));
        assert_eq!(tyre_index(ContactId::Pivot), None);
    }

    proptest! {
        /// A lifted tyre carries nothing and a loaded one never pulls.
        #[test]
        fn normal_force_is_unilateral(d in -0.1f64..0.1, v in -2.0f64..2.0) {
            let n = normal_force_n(5e5, 5e3, d, v);
            prop_assert!(n >= 0.0);
            if d <= 0.0 { prop_assert_eq!(n, 0.0); }
        }
    }

    #[test]
    fn chock_acts_only_along_its_direction() {
        let f = chock_force_n(
            1e6,
            0.0,
            &Vector3::y(),
            &Vector3::new(0.01, 0.002, 0.0),
            &Vector3::zeros(),
        );
        assert_eq!(f, Vector3::new(0.0, -2000.0, 0.0));
    }
}

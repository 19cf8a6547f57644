//! The resultant load at the CG (paper eqs 19–28, corrected): gravity, the global inertial
//! load of the vehicle's acceleration, and the functional inertial loads of moving masses
//! (boom, telescope, payload) with their moment about the CG. Everything in the machine frame.

use nalgebra::{Point3, Vector3};

use crate::frames::GRAVITY_MPS2;

/// Largest number of functional inertial loads one sample carries.
pub const MAX_FUNCTIONAL_LOADS: usize = 4;

/// A moving mass inside the machine (eq 23–24).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FunctionalLoad {
    /// The moving mass, kg.
    pub mass_kg: f64,
    /// Its position, machine frame, m.
    pub position_m: Point3<f64>,
    /// Its acceleration relative to the chassis, machine frame, m/s².
    pub accel_rel_mps2: Vector3<f64>,
}

/// Resultant force and moment acting at the CG, machine frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Load {
    /// Resultant force, N (gravity + d'Alembert forces).
    pub force_n: Vector3<f64>,
    /// Resultant moment about the CG, N·m.
    pub moment_nm: Vector3<f64>,
}

impl Load {
    /// Every component of force and moment is finite.
    pub fn is_finite(&self) -> bool {
        let (f, m) = (&self.force_n, &self.moment_nm);
        f.x.is_finite()
            && f.y.is_finite()
            && f.z.is_finite()
            && m.x.is_finite()
            && m.y.is_finite()
            && m.z.is_finite()
    }

    /// The load of gravity alone on `mass_kg` for a unit `down` direction.
    pub fn gravity(mass_kg: f64, down: &Vector3<f64>) -> Load {
        Load {
            force_n: down * (mass_kg * GRAVITY_MPS2),
            moment_nm: Vector3::zeros(),
        }
    }
}

/// Eqs 19–28 in the machine frame: `F = m·g·down − m·accel + Σ −mᵢ·aᵢ`,
/// `M = Σ (rᵢ − r_G) × (−mᵢ·aᵢ)`.
///
/// `down` is the unit gravity direction in the machine frame (see
/// [`crate::Attitude::down_in_machine`]); `accel_mps2` the vehicle's kinematic acceleration
/// (braking forward is `x < 0`).
pub fn resultant_load(
    mass_kg: f64,
    cg_m: &Point3<f64>,
    down: &Vector3<f64>,
    accel_mps2: &Vector3<f64>,
    functional: &[FunctionalLoad],
) -> Load {
    let mut force = down * (mass_kg * GRAVITY_MPS2) - accel_mps2 * mass_kg;
    let mut moment = Vector3::zeros();
    for f in functional {
        let fi = -f.accel_rel_mps2 * f.mass_kg;
        force += fi;
        moment += (f.position_m - cg_m).cross(&fi);
    }
    Load {
        force_n: force,
        moment_nm: moment,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn braking_pushes_the_load_forward() {
        let l = resultant_load(
            1000.0,
            &Point3::new(1.0, 0.0, 1.0),
            &Vector3::new(0.0, 0.0, -1.0),
            &Vector3::new(-5.0, 0.0, 0.0),
            &[],
        );
        assert_relative_eq!(l.force_n, Vector3::new(5000.0, 0.0, -9810.0));
        assert_relative_eq!(l.moment_nm, Vector3::zeros());
    }

    #[test]
    fn a_braked_boom_adds_force_and_moment_about_the_cg() {
        let cg = Point3::new(1.0, 0.0, 1.0);
        // 500 kg payload 3 m ahead of the CG decelerating downward motion: a_rel = +2 m/s² up.
        let f = FunctionalLoad {
            mass_kg: 500.0,
            position_m: Point3::new(4.0, 0.0, 1.0),
            accel_rel_mps2: Vector3::new(0.0, 0.0, 2.0),
        };
        let l = resultant_load(3000.0, &cg, &-Vector3::z(), &Vector3::zeros(), &[f]);
        assert_relative_eq!(l.force_n.z, -3000.0 * GRAVITY_MPS2 - 1000.0);
        // r = (3,0,0), F = (0,0,-1000): r × F = (0, 3000, 0): pitches the nose down.
        assert_relative_eq!(l.moment_nm, Vector3::new(0.0, 3000.0, 0.0));
    }
}

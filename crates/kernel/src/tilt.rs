//! Quasi-static tilt limits: the lowest platform tilt at which a support reaction reaches zero
//! (the number to hold against an ISO 22915-14 test), and, where the rear axle has stops, the
//! tilt at which the machine actually tips after the chassis has rolled onto the stop.

use nalgebra::{Point3, Rotation3, Vector3};

use crate::cg::MassState;
use crate::error::KernelError;
use crate::frames::global_from_machine_platform;
use crate::geometry::{ContactId, Geometry, Side};
use crate::loads::{resultant_load, Load};
use crate::machine::Tyres;
use crate::rear_axle::{compensate, delta_at_stop, AxleMode};
use crate::transfer::{reactions, reactions_on_ground, ReactionModel, Reactions, Support};

/// What lifts first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Lifting {
    /// One tyre.
    Wheel(ContactId),
    /// The whole rear axle (both rear tyres at once: a free-pivot forward tip).
    RearAxle,
}

impl Lifting {
    /// `fr`, `fl`, `rr`, `rl` or `rear`.
    pub const fn name(self) -> &'static str {
        match self {
            Lifting::Wheel(id) => id.name(),
            Lifting::RearAxle => "rear",
        }
    }
}

/// Result of [`tilt_limit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltLimit {
    /// Lowest tilt at which a reaction reaches zero, rad (0 if one is already ≤ 0 level).
    pub tilt_rad: f64,
    /// What reaches zero there.
    pub lifting: Lifting,
    /// Tilt at which no admissible support remains (the machine tips), rad. Equal to
    /// `tilt_rad` where the first lift-off is already the tip (free pivot); larger with four
    /// tyres (locked) or stops (Phase II), `None` if it does not happen below 89°.
    pub tip_tilt_rad: Option<f64>,
}

const MAX_TILT_RAD: f64 = 89.0 * core::f64::consts::PI / 180.0;
const SCAN_STEP_RAD: f64 = 0.25 * core::f64::consts::PI / 180.0;

fn gravity_load(mass: &MassState, r: &Rotation3<f64>) -> Load {
    let down = r.inverse() * -Vector3::z();
    resultant_load(mass.mass_kg, &mass.cg_m, &down, &Vector3::zeros(), &[])
}

fn support_of(axle: AxleMode) -> Support {
    match axle {
        AxleMode::Locked => Support::FourWheel {
            axle_angle_rad: 0.0,
        },
        AxleMode::Free | AxleMode::Stops => Support::FreePivot,
    }
}

fn evaluate(
    geometry: &Geometry,
    tyres: &Tyres,
    mass: &MassState,
    heading_rad: f64,
    tilt_rad: f64,
    support: Support,
    model: ReactionModel,
) -> Result<Reactions, KernelError> {
    let r = global_from_machine_platform(tilt_rad, heading_rad);
    reactions(
        geometry,
        tyres,
        &mass.cg_m,
        &gravity_load(mass, &r),
        &r,
        support,
        model,
    )
}

fn min_reaction(r: &Reactions, support: Support) -> (f64, Lifting) {
    let (id, n) = r.min_wheel();
    if matches!(support, Support::FreePivot)
        && matches!(id, ContactId::RearLeft | ContactId::RearRight)
        && r.rear_axle_n <= n.abs() * 2.0 + 1e-6 * r.total_n().abs()
    {
        return (r.rear_axle_n.min(n), Lifting::RearAxle);
    }
    (n, Lifting::Wheel(id))
}

/// Scans `f` from `start` upward for the first tilt where it becomes ≤ 0 and refines it by
/// bisection. `Ok(None)` if it stays positive up to 89°.
fn first_root(
    start: f64,
    mut f: impl FnMut(f64) -> Result<f64, KernelError>,
) -> Result<Option<f64>, KernelError> {
    if f(start)? <= 0.0 {
        return Ok(Some(start));
    }
    let mut lo = start;
    while lo < MAX_TILT_RAD {
        let hi = (lo + SCAN_STEP_RAD).min(MAX_TILT_RAD);
        if f(hi)? <= 0.0 {
            let (mut a, mut b) = (lo, hi);
            for _ in 0..50 {
                let mid = 0.5 * (a + b);
                if f(mid)? <= 0.0 {
                    b = mid;
                } else {
                    a = mid;
                }
            }
            return Ok(Some(b));
        }
        lo = hi;
    }
    Ok(None)
}

/// The machine rolled onto its axle stop about the V1 of `side`, on the platform at
/// (`tilt`, `heading`): reactions on the ground (Phase II geometry, platform formulation).
pub fn phase_ii_reactions(
    geometry: &Geometry,
    tyres: &Tyres,
    mass: &MassState,
    side: Side,
    tilt_rad: f64,
    heading_rad: f64,
) -> Result<Reactions, KernelError> {
    let delta = delta_at_stop(geometry, side);
    let comp = compensate(geometry, side, delta);
    let wheels: [Point3<f64>; 4] = [
        comp.to_ground(geometry, &geometry.fr()),
        comp.to_ground(geometry, &geometry.fl()),
        comp.rr_m,
        comp.rl_m,
    ];
    let cg = comp.to_ground(geometry, &mass.cg_m);
    let r = global_from_machine_platform(tilt_rad, heading_rad);
    let down = r.inverse() * -Vector3::z();
    let load = resultant_load(mass.mass_kg, &cg, &down, &Vector3::zeros(), &[]);
    reactions_on_ground(&wheels, tyres, &cg, &load)
}

/// The lowest platform tilt at `heading_rad` at which a reaction reaches zero, for a machine
/// at rest (gravity only). `Ok(None)` when nothing lifts below 89°.
pub fn tilt_limit(
    geometry: &Geometry,
    tyres: &Tyres,
    mass: &MassState,
    heading_rad: f64,
    axle: AxleMode,
    model: ReactionModel,
) -> Result<Option<TiltLimit>, KernelError> {
    if !heading_rad.is_finite() {
        return Err(KernelError::NonFiniteParameter {
            field: crate::Field::Threshold,
        });
    }
    let support = support_of(axle);
    let eval = |t: f64| evaluate(geometry, tyres, mass, heading_rad, t, support, model);
    let Some(tilt) = first_root(0.0, |t| Ok(min_reaction(&eval(t)?, support).0))? else {
        return Ok(None);
    };
    // Label what lifts: the minimum just past the root.
    let lifting = min_reaction(&eval(tilt)?, support).1;
    let tip = match (axle, lifting) {
        (AxleMode::Free, _) | (_, Lifting::RearAxle) => Some(tilt),
        (AxleMode::Locked, _) => first_root(tilt, |t| {
            let r = eval(t)?;
            Ok(if r.equilibrium { 1.0 } else { -1.0 })
        })?,
        (AxleMode::Stops, Lifting::Wheel(id)) => {
            let side = match id {
                ContactId::FrontLeft => Some(Side::Right),
                ContactId::FrontRight => Some(Side::Left),
                _ => None,
            };
            match side {
                Some(side) => first_root(tilt, |t| {
                    let r = phase_ii_reactions(geometry, tyres, mass, side, t, heading_rad)?;
                    Ok(if r.equilibrium { 1.0 } else { -1.0 })
                })?,
                None => Some(tilt),
            }
        }
    };
    Ok(Some(TiltLimit {
        tilt_rad: tilt,
        lifting,
        tip_tilt_rad: tip,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pyramid::Pyramid;
    use approx::assert_abs_diff_eq;

    fn ep1() -> MassState {
        MassState::point(2700.0, Point3::new(0.7632, -0.0617, 0.7036), 0.8).unwrap()
    }

    #[test]
    fn free_pivot_lateral_limit_is_where_the_right_face_goes_vertical() {
        let g = Geometry::reference();
        let heading = 90f64.to_radians() + (0.628f64 / 1.75).atan();
        let lim = tilt_limit(
            &g,
            &Tyres::default(),
            &ep1(),
            heading,
            AxleMode::Free,
            ReactionModel::Paper,
        )
        .unwrap()
        .unwrap();
        assert_eq!(lim.lifting, Lifting::Wheel(ContactId::FrontLeft));
        // At the limit the force lies in the right face: its plane angle is zero.
        let r = global_from_machine_platform(lim.tilt_rad, heading);
        let load = gravity_load(&ep1(), &r);
        let p = Pyramid::new(&g.free_pivot_triangle(), &ep1().cg_m, &load).unwrap();
        assert_abs_diff_eq!(
            p.side(Side::Right).unwrap().plane_angle_rad,
            0.0,
            epsilon = 1e-9
        );
        // And the V1 margin of Table 3 bounds it from below (the tilt axis is not the face).
        assert!(lim.tilt_rad.to_degrees() > 27.69);
    }

    /// EP-1's limit at the heading of Test 4 (towards V1's normal), platform model.
    fn ep1_at_test_4_heading(tyres: &Tyres, axle: AxleMode) -> TiltLimit {
        let heading = 90f64.to_radians() + (0.628f64 / 1.75).atan();
        let g = Geometry::reference();
        tilt_limit(&g, tyres, &ep1(), heading, axle, ReactionModel::Platform)
            .unwrap()
            .unwrap()
    }

    /// On a flat platform (no gaps) the locked machine's reactions do not depend on the tyre
    /// stiffness, so neither may its tip tilt: the active set must not be thrown by rounding
    /// at the front tyre's lift-off.
    #[test]
    fn locked_tip_tilt_does_not_depend_on_tyre_stiffness() {
        let tip = |k: f64| {
            let t = Tyres {
                vertical_stiffness_n_per_m: k,
                ..Tyres::default()
            };
            let lim = ep1_at_test_4_heading(&t, AxleMode::Locked);
            (lim.tilt_rad, lim.tip_tilt_rad.unwrap())
        };
        let (lift, tip_ref) = tip(5.0e5);
        assert!(tip_ref > lift + 0.1, "tips {tip_ref} at lift-off {lift}");
        for k in [1.1e4, 3.3e5, 7.7e6, 9.9e7] {
            let (l, t) = tip(k);
            assert_abs_diff_eq!(l, lift, epsilon = 1e-6);
            assert_abs_diff_eq!(t, tip_ref, epsilon = 1e-6);
        }
    }

    #[test]
    fn stops_tip_between_v1_and_v2_as_in_test_4() {
        let t = Tyres::default();
        let free = ep1_at_test_4_heading(&t, AxleMode::Free);
        let locked = ep1_at_test_4_heading(&t, AxleMode::Locked);
        let stops = ep1_at_test_4_heading(&t, AxleMode::Stops);
        assert_abs_diff_eq!(stops.tilt_rad, free.tilt_rad, epsilon = 1e-9);
        let (v1, v2, c) = (
            free.tip_tilt_rad.unwrap().to_degrees(),
            locked.tip_tilt_rad.unwrap().to_degrees(),
            stops.tip_tilt_rad.unwrap().to_degrees(),
        );
        assert!(v1 < c && c < v2, "V1 {v1}, stops {c}, V2 {v2}");
    }

    #[test]
    fn forward_limit_at_zero_heading_lifts_the_rear_axle() {
        let g = Geometry::reference();
        // EP-7-like laden CG.
        let m = MassState::point(4300.0, Point3::new(1.5101, -0.0709, 1.4169), 0.8).unwrap();
        let lim = tilt_limit(
            &g,
            &Tyres::default(),
            &m,
            0.0,
            AxleMode::Free,
            ReactionModel::Platform,
        )
        .unwrap()
        .unwrap();
        assert_eq!(lim.lifting, Lifting::RearAxle);
        // Nose-down tilt: the rear unloads when the CG passes over the front axle:
        // tan α = (b − x_G)/z_G.
        assert_abs_diff_eq!(
            lim.tilt_rad.to_degrees(),
            ((1.75f64 - 1.5101) / 1.4169).atan().to_degrees(),
            epsilon = 1e-6
        );
    }
}

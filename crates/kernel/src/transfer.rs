//! Load transfer: the normal reaction at every support from the resultant load at the CG.
//!
//! Two formulations, both named so a caller chooses knowingly:
//!
//! * [`ReactionModel::Paper`] — the paper's eqs 29–33 as intended (NOTES: points **and** CG
//!   rotated into the global frame, `b = A⁻¹c`): vertical reactions at FR, FL and P, moments
//!   about G. Horizontal (inertial) loads act only through their vertical component.
//! * [`ReactionModel::Platform`] — the physically consistent one: reactions normal to the
//!   support plane, moments about the contact plane, so in-plane loads produce their
//!   overturning moment `z_G·F`. With a free pivot the rear axle's resultant on the ground sits
//!   at `y = y_P − h_P·F_y/F_z` (friction used uniformly at all wheels: the axle's free body has
//!   no moment about its pivot).
//!
//! With four wheels on the ground (axle locked or at its stop) the support is statically
//! indeterminate. We resolve it with tyre compliance: every tyre is a linear vertical spring
//! of the same stiffness, the chassis is rigid, and a tyre whose spring would go into tension
//! lifts off (an active-set iteration). A tyre whose contact point sits above the ground plane
//! (a gap, e.g. the hovering wheel of a twisted axle) only carries load once its spring closes
//! the gap.

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

use crate::compliance::TyreContacts;
use crate::error::KernelError;
use crate::geometry::{ContactId, Geometry};
use crate::loads::Load;
use crate::machine::Tyres;

/// Which load-transfer formulation to use (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReactionModel {
    /// Normal reactions in the support-plane frame; in-plane loads overturn.
    Platform,
    /// The paper's eqs 29–33: vertical reactions, global frame, moments about G.
    Paper,
}

/// How the rear axle supports the chassis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Support {
    /// Free oscillating axle: the chassis stands on FR, FL and the pivot P (Phase I).
    FreePivot,
    /// Rigid chassis on four tyres: axle locked, or against its stop. `axle_angle_rad` is the
    /// axle's angle relative to the chassis ([`crate::Input::AxleAngle`] convention).
    FourWheel {
        /// Axle angle relative to the chassis, rad.
        axle_angle_rad: f64,
    },
}

/// Wheel order of every per-wheel array: front right, front left, rear right, rear left.
pub const WHEELS: [ContactId; 4] = [
    ContactId::FrontRight,
    ContactId::FrontLeft,
    ContactId::RearRight,
    ContactId::RearLeft,
];

/// Normal reactions of one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reactions {
    /// Normal reaction per tyre `[fr, fl, rr, rl]`, N, + pushes the machine up. With a free
    /// pivot the rear pair is the axle resultant split by its lateral position. A negative
    /// value means that support would have to pull: the machine is tipping about the
    /// opposite axis.
    pub normal_n: [f64; 4],
    /// Total normal load on the rear axle, N (the pivot reaction in the paper model).
    pub rear_axle_n: f64,
    /// Lateral position of the rear axle's resultant on the ground, machine frame, m.
    pub rear_resultant_y_m: f64,
    /// Which tyres carry no load (`normal_n ≤ 0`), same order as `normal_n`.
    pub lifted: [bool; 4],
    /// False when no non-negative set of reactions balances the load: the machine tips.
    pub equilibrium: bool,
}

impl Reactions {
    /// Reaction of one tyre, N.
    pub fn wheel_n(&self, id: ContactId) -> Option<f64> {
        WHEELS
            .iter()
            .position(|w| *w == id)
            .map(|i| self.normal_n[i])
    }

    /// Sum of the four, N.
    pub fn total_n(&self) -> f64 {
        self.normal_n.iter().sum()
    }

    /// The least-loaded tyre and its reaction.
    pub fn min_wheel(&self) -> (ContactId, f64) {
        let mut best = (WHEELS[0], self.normal_n[0]);
        for (id, n) in WHEELS.iter().zip(self.normal_n.iter()).skip(1) {
            if *n < best.1 {
                best = (*id, *n);
            }
        }
        best
    }
}

/// Solves `Σ Nⱼ = r0, Σ yⱼ·Nⱼ = r1, Σ xⱼ·Nⱼ = r2` for three supports at `(xⱼ, yⱼ)`
/// (Cramer's rule: the matrix's first row is all ones).
fn solve3(xy: [(f64, f64); 3], r: Vector3<f64>) -> Result<Vector3<f64>, KernelError> {
    let [(x1, y1), (x2, y2), (x3, y3)] = xy;
    let c1 = y2 * x3 - y3 * x2;
    let c2 = y3 * x1 - y1 * x3;
    let c3 = y1 * x2 - y2 * x1;
    let det = c1 + c2 + c3;
    if det == 0.0 {
        return Err(KernelError::Singular);
    }
    let inv = 1.0 / det;
    let n = Vector3::new(
        (c1 * r.x + (x2 - x3) * r.y + (y3 - y2) * r.z) * inv,
        (c2 * r.x + (x3 - x1) * r.y + (y1 - y3) * r.z) * inv,
        (c3 * r.x + (x1 - x2) * r.y + (y2 - y1) * r.z) * inv,
    );
    if n.x.is_finite() && n.y.is_finite() && n.z.is_finite() {
        Ok(n)
    } else {
        Err(KernelError::Singular)
    }
}

/// Right-hand side of the platform equilibrium for a load at `g` (coordinates in a frame
/// whose z is the support-plane normal and whose origin lies on that plane):
/// `[−F_z, −(y_G·F_z − z_G·F_y + M_x), z_G·F_x − x_G·F_z + M_y]`.
fn platform_rhs(g: &Point3<f64>, load: &Load) -> Vector3<f64> {
    let (f, m) = (&load.force_n, &load.moment_nm);
    Vector3::new(
        -f.z,
        -(g.y * f.z - g.z * f.y + m.x),
        g.z * f.x - g.x * f.z + m.y,
    )
}

/// The force presses the machine onto its support: `F_z < −10⁻⁹·max(|F|, 1 N)` (without a
/// square root; false for a NaN).
fn presses_down(f: &Vector3<f64>) -> bool {
    f.z < 0.0 && f.z * f.z > 1e-18 * f.norm_squared().max(1.0)
}

fn finish(normal_n: [f64; 4], rear_resultant_y_m: f64, equilibrium: bool) -> Reactions {
    let mut lifted = [false; 4];
    for j in 0..4 {
        lifted[j] = normal_n[j] <= 0.0;
    }
    Reactions {
        normal_n,
        rear_axle_n: normal_n[2] + normal_n[3],
        rear_resultant_y_m,
        lifted,
        equilibrium: equilibrium && normal_n.iter().all(|n| *n >= 0.0),
    }
}

/// Lateral position of the rear pair's resultant, m (0 when the pair carries nothing).
fn rear_resultant_y(n: &[f64; 4], y_rr: f64, y_rl: f64) -> f64 {
    let rear = n[2] + n[3];
    if rear.abs() > 0.0 {
        (n[2] * y_rr + n[3] * y_rl) / rear
    } else {
        0.0
    }
}

/// Splits a rear-axle resultant `n` at lateral position `y` between the rear wheels at
/// `y_rr` and `y_rl` (lever rule). Returns `(rr, rl)`.
fn split_rear(n: f64, y: f64, y_rr: f64, y_rl: f64) -> (f64, f64) {
    let rl = n * (y - y_rr) / (y_rl - y_rr);
    (n - rl, rl)
}

/// A frame for the ground under four tyre contacts given in the machine frame: the plane
/// through both rear contacts and the lower front one (the other front contact is then on or
/// above it). Returns `ground_from_machine` and the origin (on the plane) in machine
/// coordinates.
fn ground_frame(pts: &[Point3<f64>; 4]) -> (Rotation3<f64>, Point3<f64>) {
    let (fr, fl, rr, rl) = (pts[0], pts[1], pts[2], pts[3]);
    let plane_normal = |front: Point3<f64>| {
        let n = (rl - rr).cross(&(front - rr));
        if n.z < 0.0 {
            -n
        } else {
            n
        }
    };
    // Pick the plane that leaves the other front contact on or above it.
    let n_fr = plane_normal(fr);
    let other_above = n_fr.dot(&(fl - rr)) >= -1e-12;
    let n = if other_above { n_fr } else { plane_normal(fl) };
    let z = n.normalize();
    let mid_rear = Point3::from((rr.coords + rl.coords) * 0.5);
    let mid_front = Point3::from((fr.coords + fl.coords) * 0.5);
    let fwd = mid_front - mid_rear;
    let x = (fwd - z * fwd.dot(&z)).normalize();
    let y = z.cross(&x);
    let machine_from_ground = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    // Origin: below the rear-axle centre on the plane.
    let origin = mid_rear;
    (machine_from_ground.inverse(), origin)
}

/// The ground under the four tyres for one axle angle, in the frame the compliance model
/// works in (the plane through both rear contacts and the lower front one): everything of
/// [`ReactionModel::Platform`]'s four-wheel reactions that does not depend on the load.
/// Prepare it once per support.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TyreGround {
    ground_from_machine: Rotation3<f64>,
    /// `ground_from_machine` is exactly the identity (level contacts, the usual locked axle):
    /// the load needs no rotating.
    level: bool,
    /// The ground frame's origin, machine frame.
    origin: Point3<f64>,
    /// The tyres on that ground, [`WHEELS`] order.
    contacts: TyreContacts,
    /// Machine-frame y of the rear-right and rear-left contacts.
    rear_y: (f64, f64),
}

impl TyreGround {
    /// The ground for the axle at `axle_angle_rad` relative to the chassis.
    pub fn new(geometry: &Geometry, tyres: &Tyres, axle_angle_rad: f64) -> TyreGround {
        let (rr, rl) = geometry.rear_contacts_rotated(axle_angle_rad);
        let pts = [geometry.fr(), geometry.fl(), rr, rl];
        let (ground_from_machine, origin) = ground_frame(&pts);
        let mut coords = [(0.0, 0.0); 4];
        let mut gaps = [0.0; 4];
        for j in 0..4 {
            let p = ground_from_machine * (pts[j] - origin);
            coords[j] = (p.x, p.y);
            gaps[j] = p.z.max(0.0);
        }
        TyreGround {
            ground_from_machine,
            level: ground_from_machine == Rotation3::identity(),
            origin,
            contacts: TyreContacts::new(coords, gaps, tyres.vertical_stiffness_n_per_m),
            rear_y: (rr.y, rl.y),
        }
    }
}

/// [`ReactionModel::Platform`] reactions on four tyres (axle locked or at its stop) for a load
/// at `cg_m` (machine frame).
pub fn four_wheel_reactions(
    ground: &TyreGround,
    cg_m: &Point3<f64>,
    load: &Load,
) -> Result<Reactions, KernelError> {
    if !load.is_finite() {
        return Err(KernelError::Singular);
    }
    let r = &ground.ground_from_machine;
    let (g, load_g) = if ground.level {
        (Point3::from(cg_m - ground.origin), *load)
    } else {
        let load_g = Load {
            force_n: r * load.force_n,
            moment_nm: r * load.moment_nm,
        };
        (Point3::from(r * (cg_m - ground.origin)), load_g)
    };
    if !presses_down(&load_g.force_n) {
        return Err(KernelError::NoDownforce);
    }
    let (n, eq) = ground.contacts.reactions(&platform_rhs(&g, &load_g))?;
    Ok(finish(
        n,
        rear_resultant_y(&n, ground.rear_y.0, ground.rear_y.1),
        eq,
    ))
}

/// Normal reactions of the machine for a load at `cg_m` (machine frame).
///
/// `global_from_machine` is only used by [`ReactionModel::Paper`] (its reactions are
/// vertical); [`ReactionModel::Platform`] needs nothing but the load in the machine frame.
pub fn reactions(
    geometry: &Geometry,
    tyres: &Tyres,
    cg_m: &Point3<f64>,
    load: &Load,
    global_from_machine: &Rotation3<f64>,
    support: Support,
    model: ReactionModel,
) -> Result<Reactions, KernelError> {
    if !load.is_finite() {
        return Err(KernelError::Singular);
    }
    match (support, model) {
        (Support::FreePivot, ReactionModel::Platform) => {
            let f = &load.force_n;
            if !presses_down(f) {
                return Err(KernelError::NoDownforce);
            }
            let p = geometry.pivot();
            let y_r = p.y - geometry.pivot_height_m * f.y / f.z;
            let (fr, fl) = (geometry.fr(), geometry.fl());
            let n = solve3(
                [(fr.x, fr.y), (fl.x, fl.y), (p.x, y_r)],
                platform_rhs(cg_m, load),
            )?;
            let (rr, rl) = split_rear(n[2], y_r, geometry.rr().y, geometry.rl().y);
            Ok(finish([n[0], n[1], rr, rl], y_r, true))
        }
        (Support::FreePivot, ReactionModel::Paper) => {
            let r = global_from_machine;
            let g = r * cg_m;
            let f = r * load.force_n;
            let m = r * load.moment_nm;
            if !presses_down(&f) {
                return Err(KernelError::NoDownforce);
            }
            let q = [r * geometry.fr(), r * geometry.fl(), r * geometry.pivot()];
            let rel = |p: &Point3<f64>| (p.x - g.x, p.y - g.y);
            let n = solve3(
                [rel(&q[0]), rel(&q[1]), rel(&q[2])],
                Vector3::new(-f.z, -m.x, m.y),
            )?;
            // Split the pivot reaction by where P's vertical projection falls between the
            // rear wheels' projections.
            let (qrr, qrl) = (r * geometry.rr(), r * geometry.rl());
            let d = Vector3::new(qrl.x - qrr.x, qrl.y - qrr.y, 0.0);
            let t = Vector3::new(q[2].x - qrr.x, q[2].y - qrr.y, 0.0).dot(&d) / d.norm_squared();
            let rl = n[2] * t;
            let y_res = geometry.rr().y + t * (geometry.rl().y - geometry.rr().y);
            Ok(finish([n[0], n[1], n[2] - rl, rl], y_res, true))
        }
        (Support::FourWheel { axle_angle_rad }, ReactionModel::Platform) => four_wheel_reactions(
            &TyreGround::new(geometry, tyres, axle_angle_rad),
            cg_m,
            load,
        ),
        (Support::FourWheel { axle_angle_rad }, ReactionModel::Paper) => {
            let r = global_from_machine;
            let g = r * cg_m;
            let f = r * load.force_n;
            let m = r * load.moment_nm;
            if !presses_down(&f) {
                return Err(KernelError::NoDownforce);
            }
            let (rr, rl) = geometry.rear_contacts_rotated(axle_angle_rad);
            let pts = [geometry.fr(), geometry.fl(), rr, rl];
            let mut coords = [(0.0, 0.0); 4];
            for j in 0..4 {
                let q = r * pts[j];
                coords[j] = (q.x - g.x, q.y - g.y);
            }
            let (n, eq) = TyreContacts::new(coords, [0.0; 4], tyres.vertical_stiffness_n_per_m)
                .reactions(&Vector3::new(-f.z, -m.x, m.y))?;
            Ok(finish(n, rear_resultant_y(&n, rr.y, rl.y), eq))
        }
    }
}

/// Reactions on a flat ground plane for a machine whose parts are given directly in the
/// ground frame (z = 0 is the ground, z up): used for the chassis rolled about a tipping axis
/// relative to the platform (Phase II). `wheels` in [`WHEELS`] order; a wheel above the ground
/// has a gap. Gaps close through tyre compliance.
pub fn reactions_on_ground(
    wheels: &[Point3<f64>; 4],
    tyres: &Tyres,
    cg_ground_m: &Point3<f64>,
    load_ground: &Load,
) -> Result<Reactions, KernelError> {
    if !presses_down(&load_ground.force_n) {
        return Err(KernelError::NoDownforce);
    }
    let mut coords = [(0.0, 0.0); 4];
    let mut gaps = [0.0; 4];
    for j in 0..4 {
        coords[j] = (wheels[j].x, wheels[j].y);
        gaps[j] = wheels[j].z.max(0.0);
    }
    let (n, eq) = TyreContacts::new(coords, gaps, tyres.vertical_stiffness_n_per_m)
        .reactions(&platform_rhs(cg_ground_m, load_ground))?;
    Ok(finish(
        n,
        rear_resultant_y(&n, wheels[2].y, wheels[3].y),
        eq,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{global_from_machine_platform, Attitude, GRAVITY_MPS2};
    use crate::loads::resultant_load;
    use approx::assert_relative_eq;

    const EP1: [f64; 3] = [0.7632, -0.0617, 0.7036];

    fn cg() -> Point3<f64> {
        Point3::new(EP1[0], EP1[1], EP1[2])
    }

    fn gravity_load(m: f64, tilt: f64, heading: f64) -> (Load, Rotation3<f64>) {
        let r = global_from_machine_platform(tilt, heading);
        let down = r.inverse() * -Vector3::z();
        (resultant_load(m, &cg(), &down, &Vector3::zeros(), &[]), r)
    }

    #[test]
    fn level_ground_free_pivot_is_the_lever_rule_in_both_models() {
        let g = Geometry::reference();
        let (load, r) = gravity_load(2700.0, 0.0, 0.0);
        for model in [ReactionModel::Platform, ReactionModel::Paper] {
            let re = reactions(
                &g,
                &Tyres::default(),
                &cg(),
                &load,
                &r,
                Support::FreePivot,
                model,
            )
            .unwrap();
            let w = 2700.0 * GRAVITY_MPS2;
            assert_relative_eq!(re.total_n(), w, epsilon = 1e-6);
            assert_relative_eq!(re.rear_axle_n, w * (1.0 - EP1[0] / 1.75), epsilon = 1e-6);
            // Front lateral split: the moment about x.
            let front = w * EP1[0] / 1.75;
            let diff = re.normal_n[1] - re.normal_n[0];
            assert_relative_eq!(diff * 0.628, w * EP1[1], epsilon = 1e-6);
            assert_relative_eq!(re.normal_n[0] + re.normal_n[1], front, epsilon = 1e-6);
            assert!(re.equilibrium);
        }
    }

    #[test]
    fn braking_on_level_ground_transfers_load_forward_only_in_the_platform_model() {
        let g = Geometry::reference();
        let r = Rotation3::identity();
        let load = resultant_load(
            2700.0,
            &cg(),
            &-Vector3::z(),
            &Vector3::new(-3.0, 0.0, 0.0),
            &[],
        );
        let plat = reactions(
            &g,
            &Tyres::default(),
            &cg(),
            &load,
            &r,
            Support::FreePivot,
            ReactionModel::Platform,
        )
        .unwrap();
        let paper = reactions(
            &g,
            &Tyres::default(),
            &cg(),
            &load,
            &r,
            Support::FreePivot,
            ReactionModel::Paper,
        )
        .unwrap();
        let w = 2700.0 * GRAVITY_MPS2;
        // Platform: ΔN_rear = −m·a·z_G / b.
        assert_relative_eq!(
            plat.rear_axle_n,
            w * (1.0 - EP1[0] / 1.75) - 2700.0 * 3.0 * EP1[2] / 1.75,
            epsilon = 1e-6
        );
        assert_relative_eq!(paper.rear_axle_n, w * (1.0 - EP1[0] / 1.75), epsilon = 1e-6);
    }

    /// A level prepared ground skips rotating the load; the answer is the rotated one's.
    #[test]
    fn level_ground_needs_no_rotation_and_gives_the_same_reactions() {
        let g = Geometry::reference();
        let level = TyreGround::new(&g, &Tyres::default(), 0.0);
        assert!(level.level);
        assert!(!TyreGround::new(&g, &Tyres::default(), g.axle_stop_rad).level);
        let rotated = TyreGround {
            level: false,
            ..level
        };
        for (tilt, heading, ax) in [(0.0, 0.0, 0.0), (0.3, 1.9, -2.0), (0.45, 4.0, 1.5)] {
            let (mut load, _) = gravity_load(2700.0, tilt, heading);
            load.force_n.x -= 2700.0 * ax;
            load.moment_nm = Vector3::new(150.0, -80.0, 30.0);
            let a = four_wheel_reactions(&level, &cg(), &load).unwrap();
            let b = four_wheel_reactions(&rotated, &cg(), &load).unwrap();
            assert_eq!(a, b);
        }
    }

    #[test]
    fn locked_axle_on_level_ground_matches_rigid_statics() {
        let g = Geometry::reference();
        let (load, r) = gravity_load(2700.0, 0.0, 0.0);
        let re = reactions(
            &g,
            &Tyres::default(),
            &cg(),
            &load,
            &r,
            Support::FourWheel {
                axle_angle_rad: 0.0,
            },
            ReactionModel::Platform,
        )
        .unwrap();
        let w = 2700.0 * GRAVITY_MPS2;
        assert_relative_eq!(re.total_n(), w, epsilon = 1e-6);
        assert_relative_eq!(re.rear_axle_n, w * (1.0 - EP1[0] / 1.75), epsilon = 1e-6);
        // Σ y N = y_G W
        let my: f64 = re.normal_n[0] * -0.628
            + re.normal_n[1] * 0.628
            + re.normal_n[2] * -0.628
            + re.normal_n[3] * 0.628;
        assert_relative_eq!(my, w * EP1[1], epsilon = 1e-6);
        assert!(re.equilibrium && re.lifted == [false; 4]);
    }

    #[test]
    fn locked_axle_lifts_a_wheel_before_it_tips() {
        let g = Geometry::reference();
        let heading = 109.74f64.to_radians();
        let mut first_lift = None;
        let mut tip = None;
        for i in 0..900 {
            let tilt = (i as f64 * 0.05).to_radians();
            let (load, r) = gravity_load(2700.0, tilt, heading);
            let re = reactions(
                &g,
                &Tyres::default(),
                &cg(),
                &load,
                &r,
                Support::FourWheel {
                    axle_angle_rad: 0.0,
                },
                ReactionModel::Platform,
            )
            .unwrap();
            if first_lift.is_none() && re.lifted.iter().any(|l| *l) {
                first_lift = Some((i, re.min_wheel().0));
            }
            if !re.equilibrium {
                tip = Some(i);
                break;
            }
        }
        let (lift, wheel) = first_lift.unwrap();
        assert_eq!(wheel, ContactId::FrontLeft);
        assert!(tip.unwrap() > lift);
    }

    #[test]
    fn attitude_and_platform_pose_give_the_same_platform_reactions() {
        let g = Geometry::reference();
        let (tilt, heading) = (0.3, 2.0);
        let (load, _) = gravity_load(3000.0, tilt, heading);
        let att = Attitude::from_platform(tilt, heading);
        let load2 = resultant_load(
            3000.0,
            &cg(),
            &att.down_in_machine(),
            &Vector3::zeros(),
            &[],
        );
        let a = reactions(
            &g,
            &Tyres::default(),
            &cg(),
            &load,
            &Rotation3::identity(),
            Support::FreePivot,
            ReactionModel::Platform,
        )
        .unwrap();
        let b = reactions(
            &g,
            &Tyres::default(),
            &cg(),
            &load2,
            &att.global_from_machine(),
            Support::FreePivot,
            ReactionModel::Platform,
        )
        .unwrap();
        for j in 0..4 {
            assert_relative_eq!(a.normal_n[j], b.normal_n[j], epsilon = 1e-6);
        }
    }
}

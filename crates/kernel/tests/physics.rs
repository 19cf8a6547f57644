//! Physics invariants of the load transfer and the stability pyramid, as property tests:
//! reactions balance the load, y → −y mirror symmetry, a reaction changes sign exactly where
//! the force crosses the matching pyramid face, margins are continuous in tilt and heading.

use nalgebra::{Point3, Rotation3, Vector3};
use proptest::prelude::*;
use telestab_kernel::frames::global_from_machine_platform;
use telestab_kernel::{
    reactions, Geometry, Load, Pyramid, ReactionModel, Reactions, Side, Support, Tyres,
};

fn cg_strategy() -> impl Strategy<Value = Point3<f64>> {
    (0.1f64..1.6, -0.3f64..0.3, 0.6f64..3.0).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

fn load_at(tilt: f64, heading: f64, accel: Vector3<f64>) -> (Load, Rotation3<f64>) {
    let r = global_from_machine_platform(tilt, heading);
    let down = r.inverse() * -Vector3::z();
    let m = 3000.0;
    (
        Load {
            force_n: (down * 9.81 - accel) * m,
            moment_nm: Vector3::zeros(),
        },
        r,
    )
}

fn solve(
    cg: &Point3<f64>,
    load: &Load,
    r: &Rotation3<f64>,
    support: Support,
    model: ReactionModel,
) -> Reactions {
    reactions(
        &Geometry::reference(),
        &Tyres::default(),
        cg,
        load,
        r,
        support,
        model,
    )
    .unwrap()
}

fn mirror_p(p: &Point3<f64>) -> Point3<f64> {
    Point3::new(p.x, -p.y, p.z)
}

fn mirror_load(l: &Load) -> Load {
    Load {
        force_n: Vector3::new(l.force_n.x, -l.force_n.y, l.force_n.z),
        moment_nm: Vector3::new(-l.moment_nm.x, l.moment_nm.y, -l.moment_nm.z),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn platform_reactions_sum_to_the_normal_load(
        cg in cg_strategy(), tilt in 0.0f64..0.7, heading in 0.0f64..std::f64::consts::TAU,
        ax in -4.0f64..4.0, ay in -3.0f64..3.0,
    ) {
        let (load, r) = load_at(tilt, heading, Vector3::new(ax, ay, 0.0));
        let re = solve(&cg, &load, &r, Support::FreePivot, ReactionModel::Platform);
        prop_assert!((re.total_n() + load.force_n.z).abs() < 1e-6 * load.force_n.norm());
        let locked = solve(&cg, &load, &r, Support::FourWheel { axle_angle_rad: 0.0 }, ReactionModel::Platform);
        if locked.equilibrium {
            prop_assert!((locked.total_n() + load.force_n.z).abs() < 1e-6 * load.force_n.norm());
            prop_assert!(locked.normal_n.iter().all(|n| *n >= 0.0));
        }
    }

    #[test]
    fn paper_reactions_sum_to_the_weight(cg in cg_strategy(), tilt in 0.0f64..0.7, heading in 0.0f64..std::f64::consts::TAU) {
        let (load, r) = load_at(tilt, heading, Vector3::zeros());
        let re = solve(&cg, &load, &r, Support::FreePivot, ReactionModel::Paper);
        prop_assert!((re.total_n() - 3000.0 * 9.81).abs() < 1e-6 * 3000.0 * 9.81);
    }

    #[test]
    fn mirror_symmetry_swaps_left_and_right(
        cg in cg_strategy(), tilt in 0.0f64..0.6, heading in 0.0f64..std::f64::consts::TAU,
        ax in -3.0f64..3.0, ay in -3.0f64..3.0, mx in -2e4f64..2e4, my in -2e4f64..2e4,
    ) {
        let (mut load, _) = load_at(tilt, heading, Vector3::new(ax, ay, 0.0));
        load.moment_nm = Vector3::new(mx, my, 0.0);
        let id = Rotation3::identity();
        let g = Geometry::reference();
        for support in [Support::FreePivot, Support::FourWheel { axle_angle_rad: 0.0 }] {
            let a = solve(&cg, &load, &id, support, ReactionModel::Platform);
            let b = solve(&mirror_p(&cg), &mirror_load(&load), &id, support, ReactionModel::Platform);
            prop_assert_eq!(a.equilibrium, b.equilibrium);
            // Four tyres past the tip have no unique "would have to pull" solution (a symmetric
            // forward tip lifts both rear tyres at once): compare where equilibrium exists.
            if !a.equilibrium && matches!(support, Support::FourWheel { .. }) {
                continue;
            }
            let tol = 1e-6 * load.force_n.norm();
            prop_assert!((a.normal_n[0] - b.normal_n[1]).abs() < tol);
            prop_assert!((a.normal_n[1] - b.normal_n[0]).abs() < tol);
            prop_assert!((a.normal_n[2] - b.normal_n[3]).abs() < tol);
            prop_assert!((a.normal_n[3] - b.normal_n[2]).abs() < tol);
        }
        let pa = Pyramid::new(&g.free_pivot_triangle(), &cg, &load).unwrap();
        let pb = Pyramid::new(&g.free_pivot_triangle(), &mirror_p(&cg), &mirror_load(&load)).unwrap();
        let d = |p: &Pyramid, s| p.side(s).unwrap().plane_angle_rad;
        let fa = |p: &Pyramid, s| p.side(s).unwrap().force_angle_rad;
        prop_assert!((d(&pa, Side::Left) - d(&pb, Side::Right)).abs() < 1e-9);
        prop_assert!((d(&pa, Side::Front) - d(&pb, Side::Front)).abs() < 1e-9);
        prop_assert!((fa(&pa, Side::Left) - fa(&pb, Side::Right)).abs() < 1e-9);
    }

    /// Paper model, gravity only: FL is loaded exactly while the force is inside the right
    /// face (FR–P), FR while inside the left face, the rear axle while inside the front face.
    #[test]
    fn paper_reaction_sign_matches_the_face_for_gravity(cg in cg_strategy(), tilt in 0.0f64..1.0, heading in 0.0f64..std::f64::consts::TAU) {
        let (load, r) = load_at(tilt, heading, Vector3::zeros());
        let re = solve(&cg, &load, &r, Support::FreePivot, ReactionModel::Paper);
        let p = Pyramid::new(&Geometry::reference().free_pivot_triangle(), &cg, &load).unwrap();
        check_signs(&re, &p)?;
    }

    /// Platform model: the same holds for any force in the machine's y–z plane (NOTES: the
    /// rear resultant at y = −h_P·F_y/F_z lies on the line through P parallel to the force).
    #[test]
    fn platform_reaction_sign_matches_the_face_in_the_yz_plane(
        cg in cg_strategy(), fy in -0.9f64..0.9,
    ) {
        let load = Load { force_n: Vector3::new(0.0, fy, -1.0) * 3e4, moment_nm: Vector3::zeros() };
        let re = solve(&cg, &load, &Rotation3::identity(), Support::FreePivot, ReactionModel::Platform);
        let p = Pyramid::new(&Geometry::reference().free_pivot_triangle(), &cg, &load).unwrap();
        check_signs(&re, &p)?;
    }

    /// Platform model, any force: the rear axle is loaded exactly while the force is inside the
    /// front face (the front axis lies on the ground).
    #[test]
    fn platform_rear_sign_matches_the_front_face(cg in cg_strategy(), fx in -0.9f64..0.9, fy in -0.9f64..0.9) {
        let load = Load { force_n: Vector3::new(fx, fy, -1.0) * 3e4, moment_nm: Vector3::zeros() };
        let re = solve(&cg, &load, &Rotation3::identity(), Support::FreePivot, ReactionModel::Platform);
        let p = Pyramid::new(&Geometry::reference().free_pivot_triangle(), &cg, &load).unwrap();
        let front = p.side(Side::Front).unwrap().plane_angle_rad;
        prop_assume!(front.abs() > 1e-6);
        prop_assert_eq!(re.rear_axle_n > 0.0, front > 0.0);
    }

    #[test]
    fn margins_are_continuous_in_tilt_and_heading(cg in cg_strategy(), tilt in 0.0f64..1.0, heading in 0.0f64..std::f64::consts::TAU) {
        let g = Geometry::reference();
        let h = 1e-6;
        let (l0, _) = load_at(tilt, heading, Vector3::zeros());
        let (l1, _) = load_at(tilt + h, heading + h, Vector3::zeros());
        let p0 = Pyramid::new(&g.free_pivot_triangle(), &cg, &l0).unwrap();
        let p1 = Pyramid::new(&g.free_pivot_triangle(), &cg, &l1).unwrap();
        for (a, b) in p0.faces().iter().zip(p1.faces()) {
            prop_assert!((a.plane_angle_rad - b.plane_angle_rad).abs() < 10.0 * h);
            prop_assert!((a.force_angle_rad - b.force_angle_rad).abs() < 10.0 * h);
        }
    }
}

fn check_signs(re: &Reactions, p: &Pyramid) -> Result<(), TestCaseError> {
    let pairs = [
        (re.normal_n[1], Side::Right),
        (re.normal_n[0], Side::Left),
        (re.rear_axle_n, Side::Front),
    ];
    for (n, side) in pairs {
        let m = p.side(side).unwrap().plane_angle_rad;
        if m.abs() > 1e-6 {
            prop_assert_eq!(n > 0.0, m > 0.0, "{:?}: reaction {} margin {}", side, n, m);
        }
    }
    Ok(())
}

//! Guards the kernel against the paper's published numbers: Table 4's plane-angle margins
//! for the eleven reproducible operating points (NOTES.md: EP-5's row is a copy of EP-1's;
//! EP-9's frontal 43.1 should read 43.9; EP-4 and EP-8 carry their CG ahead of the front axle,
//! so their frontal margins are negative).

use nalgebra::{Point3, Vector3};
use telestab_kernel::{Geometry, Load, Pyramid, Side};

/// EP, X, Y, Z (mm), right, left, frontal (deg) as printed, errata applied.
const TABLE4: [(&str, [f64; 3], [f64; 3]); 11] = [
    ("EP-1", [763.2, -61.7, 703.5], [27.7, 40.1, 54.5]),
    ("EP-2", [968.6, -62.5, 643.4], [35.2, 45.7, 50.5]),
    ("EP-3", [1441.6, -73.3, 685.6], [36.8, 45.0, 24.2]),
    ("EP-4", [2013.7, -73.5, 514.7], [47.4, 53.1, -27.1]),
    ("EP-6", [966.7, -57.0, 1058.4], [19.1, 25.9, 36.5]),
    ("EP-7", [1510.1, -70.9, 1416.9], [18.8, 24.0, 9.6]),
    ("EP-8", [2044.4, -70.3, 1661.3], [20.2, 24.2, -10.1]),
    ("EP-9", [598.8, -51.5, 1196.3], [10.6, 17.1, 43.9]),
    ("EP-10", [632.6, -48.4, 1458.1], [8.7, 13.4, 37.5]),
    ("EP-11", [999.4, -66.0, 2253.9], [7.9, 11.4, 18.4]),
    ("EP-12", [1240.1, -64.4, 2980.8], [7.3, 9.8, 9.7]),
];

#[test]
fn table_4_margins_for_the_eleven_reproducible_operating_points() {
    let g = Geometry::reference();
    let load = Load::gravity(1.0, &Vector3::new(0.0, 0.0, -1.0));
    let mut worst: f64 = 0.0;
    for (ep, cg_mm, want) in TABLE4 {
        let cg = Point3::new(cg_mm[0], cg_mm[1], cg_mm[2]) / 1000.0;
        let p = Pyramid::new(&g.free_pivot_triangle(), &cg, &load).unwrap();
        let got = [Side::Right, Side::Left, Side::Front]
            .map(|s| p.side(s).unwrap().plane_angle_rad.to_degrees());
        for k in 0..3 {
            let err = (got[k] - want[k]).abs();
            worst = worst.max(err);
            assert!(
                err <= 0.06,
                "{ep} column {k}: got {:.3}, printed {}",
                got[k],
                want[k]
            );
        }
    }
    assert!(worst > 0.0);
}

/// EP-5's printed row is EP-1's; its own CG gives 17.68 / 26.09 / 44.79 (NOTES).
#[test]
fn ep5_margins_from_its_own_cg() {
    let g = Geometry::reference();
    let cg = Point3::new(0.7802, -0.0577, 0.9771);
    let p = Pyramid::new(
        &g.free_pivot_triangle(),
        &cg,
        &Load::gravity(1.0, &-Vector3::z()),
    )
    .unwrap();
    let d = |s| p.side(s).unwrap().plane_angle_rad.to_degrees();
    assert!((d(Side::Right) - 17.68).abs() < 0.01);
    assert!((d(Side::Left) - 26.09).abs() < 0.01);
    assert!((d(Side::Front) - 44.79).abs() < 0.01);
}

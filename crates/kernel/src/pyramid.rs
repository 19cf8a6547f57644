//! The stability pyramid (paper §3.1): faces through the CG and each edge of the support
//! polygon, and two margins per face.
//!
//! * **Plane angle** (Tables 3 and 4): the angle between the resultant force and the face
//!   plane, `θ = asin(s·(F·n)/(|F||n|))`, positive while the force points into the pyramid
//!   (`s` orients `n` towards the polygon's interior). Geometrically: the smallest rotation of
//!   the force, about any axis, that puts it in the face. It ignores the moment.
//! * **Force angle** (Papadopoulos & Rey, eqs 12–16 corrected): in the plane normal to the
//!   edge, the angle between the effective force `F* = F⊥ + (l̂ × (M·â)â)/|l|` and the vector
//!   `l` from the CG to the edge, `θ = σ·atan2(|F*×l̂|, F*·l̂)`, σ = + when `F*` is turned from
//!   `l` towards the interior. It is the rotation about the edge itself.
//!
//! Face normals are reported unnormalised, as Table 3 prints them:
//! `n = (first − G) × (second − G)` with the end points in [`Edge::table_order`].

use nalgebra::{Point3, Vector3};

use crate::error::KernelError;
use crate::geometry::{ContactId, Edge, Side, SupportPolygon, MAX_CONTACTS};
use crate::loads::Load;

/// One face of the pyramid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Face {
    /// The side of the machine this face bounds.
    pub side: Side,
    /// The edge's end points (counter-clockwise order).
    pub ends: (ContactId, ContactId),
    /// Plane `[A, B, C, D]`, `Ax + By + Cz + D = 0`, unnormalised as in Table 3.
    pub plane: [f64; 4],
    /// Plane-angle margin, rad, + stable.
    pub plane_angle_rad: f64,
    /// Papadopoulos–Rey force-angle margin, rad, + stable.
    pub force_angle_rad: f64,
    /// Distance from the CG to the edge, m.
    pub lever_m: f64,
    /// Unit vector along the edge.
    pub axis: Vector3<f64>,
    /// A point on the edge.
    pub axis_point: Point3<f64>,
}

impl Face {
    const EMPTY: Face = Face {
        side: Side::Front,
        ends: (ContactId::Pivot, ContactId::Pivot),
        plane: [0.0; 4],
        plane_angle_rad: 0.0,
        force_angle_rad: 0.0,
        lever_m: 0.0,
        axis: Vector3::new(0.0, 0.0, 0.0),
        axis_point: Point3::new(0.0, 0.0, 0.0),
    };
}

/// All faces of one pyramid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pyramid {
    faces: [Face; MAX_CONTACTS],
    len: usize,
    /// The support plane `[A, B, C, D]` through the polygon's first three vertices.
    pub support_plane: [f64; 4],
}

fn face_for_edge(
    edge: &Edge,
    centroid: &Point3<f64>,
    g: &Point3<f64>,
    load: &Load,
) -> Result<Face, KernelError> {
    let f = load.force_n;
    let f_norm = f.norm();
    let (p, q) = edge.table_order();
    let n = (p - g).cross(&(q - g));
    let n_norm = n.norm();
    if !(n_norm > 1e-12) {
        // The CG lies on the edge's line.
        return Err(KernelError::Singular);
    }
    // Orient n towards the interior (the polygon's centroid lies on the inner side).
    let s = if n.dot(&(centroid - g)) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let plane_angle = libm::asin((s * f.dot(&n) / (f_norm * n_norm)).clamp(-1.0, 1.0));

    let a_hat = (edge.b.1 - edge.a.1).normalize();
    let perp = |v: Vector3<f64>| v - a_hat * v.dot(&a_hat);
    let l = perp(edge.a.1 - g);
    let l_norm = l.norm();
    let l_hat = l / l_norm;
    let m_axial = a_hat * load.moment_nm.dot(&a_hat);
    let f_star = perp(f) + l_hat.cross(&m_axial) / l_norm;
    let magnitude = libm::atan2(f_star.cross(&l_hat).norm(), f_star.dot(&l_hat));
    // Interior direction, normal to the edge and to l.
    let inward = perp(centroid - edge.a.1);
    let w = inward - l_hat * inward.dot(&l_hat);
    let sigma = if f_star.dot(&w) >= 0.0 { 1.0 } else { -1.0 };
    Ok(Face {
        side: edge.side,
        ends: (edge.a.0, edge.b.0),
        plane: [n.x, n.y, n.z, -n.dot(&g.coords)],
        plane_angle_rad: plane_angle,
        force_angle_rad: sigma * magnitude,
        lever_m: l_norm,
        axis: a_hat,
        axis_point: edge.a.1,
    })
}

impl Pyramid {
    /// Builds the pyramid of `polygon` with apex at the CG `cg_m` under `load`.
    pub fn new(
        polygon: &SupportPolygon,
        cg_m: &Point3<f64>,
        load: &Load,
    ) -> Result<Pyramid, KernelError> {
        let f = load.force_n;
        if !(f.iter().all(|v| v.is_finite()) && load.moment_nm.iter().all(|v| v.is_finite())) {
            return Err(KernelError::Singular);
        }
        if !(f.norm() > 1e-9) {
            return Err(KernelError::NoDownforce);
        }
        // The apex must lie above the support plane, or the pyramid is inverted (a CG below
        // the plane through the front contacts and an elevated pivot).
        let sp = polygon.support_plane();
        let up = if sp[2] >= 0.0 { 1.0 } else { -1.0 };
        let height = up * (sp[0] * cg_m.x + sp[1] * cg_m.y + sp[2] * cg_m.z + sp[3]);
        if !(height > 0.0) {
            return Err(KernelError::CgBelowSupport);
        }
        let centroid = polygon.centroid();
        let mut faces = [Face::EMPTY; MAX_CONTACTS];
        for (i, face) in faces.iter_mut().enumerate().take(polygon.len()) {
            *face = face_for_edge(&polygon.edge(i), &centroid, cg_m, load)?;
        }
        Ok(Pyramid {
            faces,
            len: polygon.len(),
            support_plane: polygon.support_plane(),
        })
    }

    /// The faces, one per polygon edge, in edge order.
    pub fn faces(&self) -> &[Face] {
        &self.faces[..self.len]
    }

    /// The face with the smallest plane-angle margin.
    pub fn critical(&self) -> &Face {
        let mut best = &self.faces[0];
        for f in self.faces() {
            if f.plane_angle_rad < best.plane_angle_rad {
                best = f;
            }
        }
        best
    }

    /// The most critical face bounding `side`, if the polygon has one.
    pub fn side(&self, side: Side) -> Option<&Face> {
        let mut best: Option<&Face> = None;
        for f in self.faces().iter().filter(|f| f.side == side) {
            if best.is_none_or(|b| f.plane_angle_rad < b.plane_angle_rad) {
                best = Some(f);
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::GRAVITY_MPS2;
    use crate::geometry::Geometry;
    use approx::assert_abs_diff_eq;

    fn table3() -> Pyramid {
        let g = Geometry::reference();
        let cg = Point3::new(0.7632, -0.0617, 0.7036);
        let load = Load::gravity(1.0, &Vector3::new(0.0, 0.0, -1.0));
        Pyramid::new(&g.free_pivot_triangle(), &cg, &load).unwrap()
    }

    /// Table 3 prints B = 0.6946 where its printed CG gives 0.69448: the spreadsheet carried
    /// z_G ≈ 0.70367 (printed 0.7036). We hold the printed CG to one unit of the last digit.
    #[test]
    fn table_3_planes_to_the_printed_digits() {
        let p = table3();
        let right = p.side(Side::Right).unwrap().plane;
        let left = p.side(Side::Left).unwrap().plane;
        let front = p.side(Side::Front).unwrap().plane;
        let expect = [
            (right, [0.1338, 0.6946, -0.3713, 0.2020]),
            (left, [-0.0667, 0.6946, 0.5873, -0.3195]),
            (front, [0.8838, 0.0000, 1.2394, -1.5466]),
            (p.support_plane, [0.6833, 0.0000, 2.1980, -1.1957]),
        ];
        for (got, want) in expect {
            for k in 0..4 {
                assert_abs_diff_eq!(got[k], want[k], epsilon = 1.5e-4);
            }
        }
    }

    #[test]
    fn table_3_margins_to_the_printed_digits() {
        let p = table3();
        let deg = |s| p.side(s).unwrap().plane_angle_rad.to_degrees();
        // Table 3 prints 27.69, Table 4 27.7 for the same CG; the CG as printed gives 27.700.
        assert_abs_diff_eq!(deg(Side::Right), 27.70, epsilon = 0.005);
        assert_abs_diff_eq!(deg(Side::Left), 40.09, epsilon = 0.005);
        assert_abs_diff_eq!(deg(Side::Front), 54.51, epsilon = 0.005);
        assert_eq!(p.critical().side, Side::Right);
        // Force angle: larger on the V1 axes, equal on the front axis.
        let fa = |s| p.side(s).unwrap().force_angle_rad.to_degrees();
        assert_abs_diff_eq!(fa(Side::Front), deg(Side::Front), epsilon = 1e-9);
        for s in [Side::Right, Side::Left] {
            let d = fa(s) - deg(s);
            assert!(d > 0.3 && d < 3.3, "{s:?}: {d}");
        }
    }

    #[test]
    fn a_cg_ahead_of_the_front_axle_gives_a_negative_front_margin() {
        let g = Geometry::reference();
        // EP-4: X = 2013.7 mm.
        let cg = Point3::new(2.0137, -0.0735, 0.5147);
        let load = Load::gravity(1.0, &-Vector3::z());
        let p = Pyramid::new(&g.free_pivot_triangle(), &cg, &load).unwrap();
        let front = p.side(Side::Front).unwrap();
        assert_abs_diff_eq!(front.plane_angle_rad.to_degrees(), -27.1, epsilon = 0.05);
        assert!(front.force_angle_rad < 0.0);
    }

    #[test]
    fn a_moment_about_the_front_axis_changes_only_the_force_angle() {
        let g = Geometry::reference();
        let cg = Point3::new(1.2, 0.0, 1.0);
        let w = 3000.0 * GRAVITY_MPS2;
        let plain = Load::gravity(3000.0, &-Vector3::z());
        let mut tipping = plain;
        // A nose-down pitching moment (about +y) pushes towards the front edge.
        tipping.moment_nm = Vector3::new(0.0, 0.1 * w, 0.0);
        let a = Pyramid::new(&g.free_pivot_triangle(), &cg, &plain).unwrap();
        let b = Pyramid::new(&g.free_pivot_triangle(), &cg, &tipping).unwrap();
        let (fa, fb) = (a.side(Side::Front).unwrap(), b.side(Side::Front).unwrap());
        assert_abs_diff_eq!(fa.plane_angle_rad, fb.plane_angle_rad, epsilon = 1e-12);
        assert!(fb.force_angle_rad < fa.force_angle_rad - 0.01);
        // The equivalent couple is exact: the front margin vanishes when the moment equals
        // the restoring moment of the weight about the front edge, w·(b − x_G).
        let mut limit = plain;
        limit.moment_nm = Vector3::new(0.0, w * (1.75 - 1.2), 0.0);
        let c = Pyramid::new(&g.free_pivot_triangle(), &cg, &limit).unwrap();
        assert_abs_diff_eq!(
            c.side(Side::Front).unwrap().force_angle_rad,
            0.0,
            epsilon = 1e-9
        );
    }
}

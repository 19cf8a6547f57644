//! Machine geometry: wheel-ground contacts, the rear-axle pivot, and convex support polygons.
//!
//! All points are in the machine frame (see [`crate::frames`]).

use nalgebra::{Point3, Vector3};

use crate::error::{check_param, Field, KernelError};

/// Largest number of vertices a [`SupportPolygon`] holds (four wheels plus outriggers).
pub const MAX_CONTACTS: usize = 8;

/// A named support point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ContactId {
    /// Front-right tyre contact.
    FrontRight,
    /// Front-left tyre contact.
    FrontLeft,
    /// Rear-right tyre contact.
    RearRight,
    /// Rear-left tyre contact.
    RearLeft,
    /// Rear-axle pivot P (elevated; the apex of the free-pivot support triangle).
    Pivot,
    /// Outrigger pad or any other extra support, numbered by the integrator.
    Outrigger(u8),
}

impl ContactId {
    /// Short lowercase name: `fr`, `fl`, `rr`, `rl`, `pivot`, `outrigger`.
    pub const fn name(self) -> &'static str {
        match self {
            ContactId::FrontRight => "fr",
            ContactId::FrontLeft => "fl",
            ContactId::RearRight => "rr",
            ContactId::RearLeft => "rl",
            ContactId::Pivot => "pivot",
            ContactId::Outrigger(_) => "outrigger",
        }
    }
}

/// The geometry of a telehandler with an oscillating rear axle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// Rear axle to front axle, m.
    pub wheelbase_m: f64,
    /// Front track (centre to centre of the tyre contacts), m.
    pub front_track_m: f64,
    /// Rear track, m.
    pub rear_track_m: f64,
    /// Height of the rear-axle pivot P above the ground, m.
    pub pivot_height_m: f64,
    /// Oscillation stop of the rear axle relative to the chassis, rad (± symmetric).
    pub axle_stop_rad: f64,
}

impl Geometry {
    /// The paper's reference machine (Table 3): wheelbase 1.75 m, track 1.256 m, pivot
    /// 0.544 m, stops ±7°.
    pub fn reference() -> Geometry {
        Geometry {
            wheelbase_m: 1.75,
            front_track_m: 1.256,
            rear_track_m: 1.256,
            pivot_height_m: 0.544,
            axle_stop_rad: 7.0f64.to_radians(),
        }
    }

    /// Checks every dimension is finite and in a physically sensible range.
    pub fn validate(&self) -> Result<(), KernelError> {
        check_param(self.wheelbase_m, 0.3, 10.0, Field::Wheelbase)?;
        check_param(self.front_track_m, 0.3, 5.0, Field::FrontTrack)?;
        check_param(self.rear_track_m, 0.3, 5.0, Field::RearTrack)?;
        check_param(self.pivot_height_m, 0.0, 3.0, Field::PivotHeight)?;
        check_param(self.axle_stop_rad, 0.0, 0.5, Field::AxleStop)?;
        Ok(())
    }

    /// Front-right contact.
    pub fn fr(&self) -> Point3<f64> {
        Point3::new(self.wheelbase_m, -self.front_track_m / 2.0, 0.0)
    }
    /// Front-left contact.
    pub fn fl(&self) -> Point3<f64> {
        Point3::new(self.wheelbase_m, self.front_track_m / 2.0, 0.0)
    }
    /// Rear-right contact (axle not rotated relative to the chassis).
    pub fn rr(&self) -> Point3<f64> {
        Point3::new(0.0, -self.rear_track_m / 2.0, 0.0)
    }
    /// Rear-left contact (axle not rotated relative to the chassis).
    pub fn rl(&self) -> Point3<f64> {
        Point3::new(0.0, self.rear_track_m / 2.0, 0.0)
    }
    /// Rear-axle pivot P.
    pub fn pivot(&self) -> Point3<f64> {
        Point3::new(0.0, 0.0, self.pivot_height_m)
    }
    /// Mean of front and rear track, m (the SSF's T).
    pub fn mean_track_m(&self) -> f64 {
        0.5 * (self.front_track_m + self.rear_track_m)
    }

    /// Rear contacts when the axle is rotated by `axle_angle_rad` relative to the chassis
    /// (see [`crate::Input::AxleAngle`]: + when the chassis is rolled left-side-up relative to
    /// the axle, so the axle turns by −angle about the chassis-fixed pivot axis through P).
    /// Returns `(rr, rl)`.
    pub fn rear_contacts_rotated(&self, axle_angle_rad: f64) -> (Point3<f64>, Point3<f64>) {
        let r = crate::frames::rot_x(-axle_angle_rad);
        let p = self.pivot();
        (p + r * (self.rr() - p), p + r * (self.rl() - p))
    }

    /// The free-pivot support triangle FR → FL → P (counter-clockwise seen from above).
    pub fn free_pivot_triangle(&self) -> SupportPolygon {
        SupportPolygon::from_ccw_unchecked(&[
            (ContactId::FrontRight, self.fr()),
            (ContactId::FrontLeft, self.fl()),
            (ContactId::Pivot, self.pivot()),
        ])
    }

    /// The four-wheel rectangle FR → FL → RL → RR with the axle at `axle_angle_rad`.
    pub fn four_wheel_polygon(&self, axle_angle_rad: f64) -> SupportPolygon {
        let (rr, rl) = self.rear_contacts_rotated(axle_angle_rad);
        SupportPolygon::from_ccw_unchecked(&[
            (ContactId::FrontRight, self.fr()),
            (ContactId::FrontLeft, self.fl()),
            (ContactId::RearLeft, rl),
            (ContactId::RearRight, rr),
        ])
    }
}

/// Which side of the machine an edge of the support polygon bounds, from the direction of its
/// outward normal in the machine x–y plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// Outward normal mostly +x: tipping forward.
    Front,
    /// Outward normal mostly −x: tipping rearward.
    Rear,
    /// Outward normal mostly +y: tipping to the left.
    Left,
    /// Outward normal mostly −y: tipping to the right.
    Right,
}

impl Side {
    /// All sides, in the order used for per-side arrays.
    pub const ALL: [Side; 4] = [Side::Front, Side::Rear, Side::Left, Side::Right];

    /// Index into per-side arrays (`[front, rear, left, right]`).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Lowercase name (`"front"`, `"rear"`, `"left"`, `"right"`).
    pub const fn name(self) -> &'static str {
        match self {
            Side::Front => "front",
            Side::Rear => "rear",
            Side::Left => "left",
            Side::Right => "right",
        }
    }

    fn of_outward_normal(nx: f64, ny: f64) -> Side {
        if libm::fabs(nx) >= libm::fabs(ny) {
            if nx >= 0.0 {
                Side::Front
            } else {
                Side::Rear
            }
        } else if ny >= 0.0 {
            Side::Left
        } else {
            Side::Right
        }
    }
}

/// A convex support polygon: its vertices in counter-clockwise order seen from above
/// (machine +z), each with its [`ContactId`]. Vertices may be elevated (the pivot P).
#[derive(Clone, Copy, Debug)]
pub struct SupportPolygon {
    ids: [ContactId; MAX_CONTACTS],
    points: [Point3<f64>; MAX_CONTACTS],
    len: usize,
}

/// One edge of a support polygon: a potential tipping axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// Start vertex (counter-clockwise order).
    pub a: (ContactId, Point3<f64>),
    /// End vertex.
    pub b: (ContactId, Point3<f64>),
    /// The side of the machine this edge bounds.
    pub side: Side,
}

impl Edge {
    /// The edge's end points in the order the paper's Table 3 uses for the face plane
    /// `n = (first − G) × (second − G)`: for a front or rear edge the right-hand (smaller y)
    /// point first; for a left or right edge the forward (larger x) point first.
    pub fn table_order(&self) -> (Point3<f64>, Point3<f64>) {
        let (p, q) = (self.a.1, self.b.1);
        let p_first = match self.side {
            Side::Front | Side::Rear => p.y <= q.y,
            Side::Left | Side::Right => p.x >= q.x,
        };
        if p_first {
            (p, q)
        } else {
            (q, p)
        }
    }
}

// By hand: entries past `len` mean nothing (see [`SupportPolygon::assign`]).
impl PartialEq for SupportPolygon {
    fn eq(&self, other: &SupportPolygon) -> bool {
        self.ids() == other.ids() && self.points() == other.points()
    }
}

impl SupportPolygon {
    /// Makes `self` equal to `other`, vertex by vertex: a copy of what is used (a monitor
    /// does this whenever the support changes), where `*self = *other` copies all
    /// [`MAX_CONTACTS`] slots with one call to the C library's `memcpy`.
    #[inline]
    pub(crate) fn assign(&mut self, other: &SupportPolygon) {
        for i in 0..MAX_CONTACTS {
            if i < other.len {
                self.ids[i] = other.ids[i];
                self.points[i] = other.points[i];
            }
        }
        self.len = other.len;
    }

    /// No vertices: a placeholder to be overwritten.
    pub(crate) const EMPTY: SupportPolygon = SupportPolygon {
        ids: [ContactId::Pivot; MAX_CONTACTS],
        points: [Point3::new(0.0, 0.0, 0.0); MAX_CONTACTS],
        len: 0,
    };

    fn from_ccw_unchecked(contacts: &[(ContactId, Point3<f64>)]) -> SupportPolygon {
        let mut poly = SupportPolygon::EMPTY;
        for (i, (id, p)) in contacts.iter().take(MAX_CONTACTS).enumerate() {
            poly.ids[i] = *id;
            poly.points[i] = *p;
            poly.len = i + 1;
        }
        poly
    }

    /// Builds a polygon from contacts in any order: sorts them counter-clockwise about their
    /// centroid and checks that they form a strictly convex polygon of 3 to
    /// [`MAX_CONTACTS`] vertices with finite coordinates.
    pub fn new(contacts: &[(ContactId, Point3<f64>)]) -> Result<SupportPolygon, KernelError> {
        let n = contacts.len();
        if !(3..=MAX_CONTACTS).contains(&n) {
            return Err(KernelError::BadPolygon);
        }
        if contacts
            .iter()
            .any(|(_, p)| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(KernelError::BadPolygon);
        }
        let mut c = Vector3::zeros();
        for (_, p) in contacts {
            c += p.coords;
        }
        c /= n as f64;
        let mut sorted = [(ContactId::Pivot, Point3::origin()); MAX_CONTACTS];
        sorted[..n].copy_from_slice(contacts);
        let key = |p: &Point3<f64>| libm::atan2(p.y - c.y, p.x - c.x);
        // Insertion sort: n ≤ 8, no allocation.
        for i in 1..n {
            let mut j = i;
            while j > 0 && key(&sorted[j - 1].1) > key(&sorted[j].1) {
                sorted.swap(j - 1, j);
                j -= 1;
            }
        }
        let poly = SupportPolygon::from_ccw_unchecked(&sorted[..n]);
        for i in 0..n {
            let p0 = poly.points[i];
            let p1 = poly.points[(i + 1) % n];
            let p2 = poly.points[(i + 2) % n];
            let cross = (p1.x - p0.x) * (p2.y - p1.y) - (p1.y - p0.y) * (p2.x - p1.x);
            if !(cross > 1e-9) {
                return Err(KernelError::BadPolygon);
            }
        }
        Ok(poly)
    }

    /// The polygon of the vertices `keep` accepts, in the same order (a convex polygon stays
    /// convex); `None` when fewer than three remain.
    pub fn retain(&self, keep: impl Fn(ContactId) -> bool) -> Option<SupportPolygon> {
        let mut out = SupportPolygon::EMPTY;
        for (id, p) in self.ids().iter().zip(self.points()) {
            if keep(*id) {
                out.ids[out.len] = *id;
                out.points[out.len] = *p;
                out.len += 1;
            }
        }
        (out.len >= 3).then_some(out)
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a polygon has at least three vertices.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Vertex `i` (counter-clockwise order).
    pub fn vertex(&self, i: usize) -> (ContactId, Point3<f64>) {
        (self.ids[i], self.points[i])
    }

    /// The vertices as points.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points[..self.len]
    }

    /// The vertex ids.
    pub fn ids(&self) -> &[ContactId] {
        &self.ids[..self.len]
    }

    /// Edge `i`, from vertex `i` to vertex `i + 1`.
    pub fn edge(&self, i: usize) -> Edge {
        let a = self.vertex(i);
        let b = self.vertex((i + 1) % self.len);
        // Outward normal of a counter-clockwise edge in the x–y plane: (dy, −dx).
        let side = Side::of_outward_normal(b.1.y - a.1.y, -(b.1.x - a.1.x));
        Edge { a, b, side }
    }

    /// Mean of the vertices: a point strictly inside the (convex) polygon.
    pub fn centroid(&self) -> Point3<f64> {
        let mut c = Vector3::zeros();
        for p in self.points() {
            c += p.coords;
        }
        Point3::from(c / self.len as f64)
    }

    /// The support plane through the first three vertices,
    /// `n = (v1 − v0) × (v2 − v0)`, `D = −n·v0` (Table 3's "rear plane" for FR–FL–P).
    pub fn support_plane(&self) -> [f64; 4] {
        let (p0, p1, p2) = (self.points[0], self.points[1], self.points[2]);
        let n = (p1 - p0).cross(&(p2 - p0));
        [n.x, n.y, n.z, -n.dot(&p0.coords)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn reference_contacts_match_table_3() {
        let g = Geometry::reference();
        assert_eq!(g.fr(), Point3::new(1.75, -0.628, 0.0));
        assert_eq!(g.fl(), Point3::new(1.75, 0.628, 0.0));
        assert_eq!(g.rr(), Point3::new(0.0, -0.628, 0.0));
        assert_eq!(g.rl(), Point3::new(0.0, 0.628, 0.0));
        assert_eq!(g.pivot(), Point3::new(0.0, 0.0, 0.544));
        g.validate().unwrap();
    }

    #[test]
    fn support_plane_of_the_free_pivot_triangle_is_table_3_rear_plane() {
        let p = Geometry::reference().free_pivot_triangle().support_plane();
        assert_relative_eq!(p[0], 0.6833, epsilon = 5e-5);
        assert_relative_eq!(p[1], 0.0, epsilon = 5e-5);
        assert_relative_eq!(p[2], 2.1980, epsilon = 5e-5);
        assert_relative_eq!(p[3], -1.1957, epsilon = 5e-5);
    }

    #[test]
    fn edges_are_named_by_side() {
        let g = Geometry::reference();
        let t = g.free_pivot_triangle();
        let sides: [Side; 3] = [t.edge(0).side, t.edge(1).side, t.edge(2).side];
        assert_eq!(sides, [Side::Front, Side::Left, Side::Right]);
        let r = g.four_wheel_polygon(0.0);
        let sides: [Side; 4] = [
            r.edge(0).side,
            r.edge(1).side,
            r.edge(2).side,
            r.edge(3).side,
        ];
        assert_eq!(sides, [Side::Front, Side::Left, Side::Rear, Side::Right]);
    }

    #[test]
    fn polygon_new_sorts_and_rejects_non_convex() {
        let g = Geometry::reference();
        let poly = SupportPolygon::new(&[
            (ContactId::RearRight, g.rr()),
            (ContactId::FrontLeft, g.fl()),
            (ContactId::FrontRight, g.fr()),
            (ContactId::RearLeft, g.rl()),
        ])
        .unwrap();
        assert_eq!(
            poly.ids(),
            &[
                ContactId::RearRight,
                ContactId::FrontRight,
                ContactId::FrontLeft,
                ContactId::RearLeft
            ]
        );
        // A point inside the triangle makes it non-convex.
        let bad = SupportPolygon::new(&[
            (ContactId::FrontRight, g.fr()),
            (ContactId::FrontLeft, g.fl()),
            (ContactId::Pivot, g.pivot()),
            (ContactId::Outrigger(0), Point3::new(1.0, 0.0, 0.0)),
        ]);
        assert_eq!(bad, Err(KernelError::BadPolygon));
        assert_eq!(
            SupportPolygon::new(&[(ContactId::FrontRight, g.fr())]),
            Err(KernelError::BadPolygon)
        );
    }

    #[test]
    fn rotated_axle_keeps_the_pivot_distance() {
        let g = Geometry::reference();
        let (rr, rl) = g.rear_contacts_rotated(0.1);
        let p = g.pivot();
        assert_relative_eq!((rr - p).norm(), (g.rr() - p).norm(), epsilon = 1e-12);
        // Chassis rolled left-side-up relative to the axle: seen from the chassis the axle's
        // left wheel hangs lower and the right wheel higher.
        assert!(rl.z < 0.0 && rr.z > 0.0);
        assert_relative_eq!(rr.z - rl.z, 1.256 * 0.1f64.sin(), epsilon = 1e-12);
    }
}

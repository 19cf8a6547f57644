//! Tyre compliance: how a rigid chassis on four tyres shares a load between them.
//!
//! Four tyres stand on a plane (z = 0 in the frame used here, z up); each is a linear
//! vertical spring of stiffness `k`, the same for all four. Tyre `j` sits at `(xⱼ, yⱼ)`, its
//! contact point a gap `gⱼ ≥ 0` above the ground (the hovering wheel of a twisted axle). With
//! the chassis sunk by `q = (q₀, q₁, q₂)` — a height and the two slopes — the tyre deflects by
//! `δⱼ = vⱼ·q − gⱼ`, `vⱼ = (1, yⱼ, xⱼ)`, and carries `Nⱼ = k·δⱼ` while it touches. Equilibrium
//! is `Σ Nⱼ·vⱼ = r` over the tyres in contact, `r` the vertical force and the moments about
//! the ground's y and x axes (see `transfer::platform_rhs`).
//!
//! For a set `C` of tyres in contact this gives `q = (k·Σ_C v·vᵀ)⁻¹·(r + k·Σ_C gⱼ·vⱼ)`, so
//! every `k·δⱼ` — the reaction of a touching tyre, the spring force a lifted one would need
//! to close its gap — is affine in `r`: `k·δ = D_C·r + e_C`. Those maps depend only on where
//! the tyres are, so [`TyreContacts::new`] builds them once for the five sets that can carry
//! a chassis (all four, and each three); [`TyreContacts::reactions`] then finds the set by an
//! active-set iteration (drop the tyre in most tension, or add the one that would penetrate
//! deepest) at a few multiply-adds per try. With three tyres the chassis is statically
//! determinate and the map is the rigid solution, whatever `k` and the gaps are.

use nalgebra::{Matrix3, Vector3};

use crate::error::KernelError;

/// Index of the set with all four tyres in contact; sets `0..4` leave out that tyre.
const ALL: usize = 4;

/// One set of tyres in contact: `k·δⱼ = gain[j]·r + offset[j]` for the four tyres.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ContactSet {
    gain: [Vector3<f64>; 4],
    offset: [f64; 4],
}

impl ContactSet {
    /// The set of the tyres `j` with `active[j]`, or `None` when they cannot carry a chassis
    /// (in a line).
    fn new(
        coords: &[(f64, f64); 4],
        gaps: &[f64; 4],
        k: f64,
        active: [bool; 4],
    ) -> Option<ContactSet> {
        let v = coords.map(|(x, y)| Vector3::new(1.0, y, x));
        let mut stiffness = Matrix3::zeros();
        let mut preload = Vector3::zeros();
        for j in (0..4).filter(|j| active[*j]) {
            stiffness += v[j] * v[j].transpose() * k;
            preload += v[j] * (k * gaps[j]);
        }
        let compliance = stiffness.try_inverse()?;
        let q0 = compliance * preload;
        let set = ContactSet {
            gain: core::array::from_fn(|j| compliance * v[j] * k),
            offset: core::array::from_fn(|j| k * (v[j].dot(&q0) - gaps[j])),
        };
        let finite = set.gain.iter().all(|g| g.iter().all(|c| c.is_finite()))
            && set.offset.iter().all(|o| o.is_finite());
        finite.then_some(set)
    }

    /// `k·δⱼ` of every tyre under `rhs`.
    fn spring_forces(&self, rhs: &Vector3<f64>) -> [f64; 4] {
        core::array::from_fn(|j| self.gain[j].dot(rhs) + self.offset[j])
    }
}

/// Four tyres on a ground plane, ready to share any load (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TyreContacts {
    /// Indexed by the tyre left out (`0..4`), or [`ALL`]; `None` where singular.
    sets: [Option<ContactSet>; 5],
    /// The set the iteration starts from: the three lowest tyres, or all four when the
    /// fourth touches too.
    start: usize,
}

impl TyreContacts {
    /// Tyres at `coords[j] = (xⱼ, yⱼ)` with gaps `gaps[j] ≥ 0` above the ground, each of
    /// vertical stiffness `k` (N/m).
    pub fn new(coords: [(f64, f64); 4], gaps: [f64; 4], k: f64) -> TyreContacts {
        let without = |out: usize| core::array::from_fn(|j| j != out);
        let sets = [0, 1, 2, 3, ALL].map(|out| ContactSet::new(&coords, &gaps, k, without(out)));
        // The highest tyre (the last of equal ones) starts out of contact unless it touches.
        let mut highest = 0;
        for j in 1..4 {
            if gaps[j] >= gaps[highest] {
                highest = j;
            }
        }
        let start = if gaps[highest] <= 1e-9 { ALL } else { highest };
        TyreContacts { sets, start }
    }

    /// Normal reactions `[N₀..N₃]` (N) for the equilibrium right-hand side `rhs`, and whether
    /// they are admissible (no tyre pulls). When no set of tyres in contact balances the
    /// load the machine tips: the result is then the rigid three-tyre solution closest to
    /// admissible (largest minimum reaction), negative values and all, so the caller sees
    /// which support would have to pull; choosing by value keeps y → −y symmetry.
    pub fn reactions(&self, rhs: &Vector3<f64>) -> Result<([f64; 4], bool), KernelError> {
        // Tolerances relative to the normal load, far above rounding: a tyre exactly at
        // lift-off must not be dropped and re-added on rounding noise alone.
        let tol_n = 1e-9 * libm::fabs(rhs.x).max(1.0);
        // A set is the answer when its touching tyres push and its lifted one clears the
        // ground (the compliance problem has one such set, if any).
        let admissible = |set: usize, n: &[f64; 4]| {
            (0..4).all(|j| {
                if j == set {
                    n[j] <= tol_n
                } else {
                    n[j] >= -tol_n
                }
            })
        };
        let answer = |set: usize, mut n: [f64; 4]| {
            if set != ALL {
                n[set] = 0.0;
            }
            // What is left negative is zero within the tolerance.
            Ok((n.map(|v| v.max(0.0)), true))
        };
        // Usually one or two tries: a lifted tyre that would penetrate touches, else the
        // touching tyre in most tension lifts.
        let mut set = self.start;
        for _ in 0..4 {
            let Some(contact) = &self.sets[set] else {
                break;
            };
            let n = contact.spring_forces(rhs);
            if admissible(set, &n) {
                return answer(set, n);
            }
            if set != ALL && n[set] > tol_n {
                set = ALL;
                continue;
            }
            let mut worst = 0;
            for j in 1..4 {
                if n[j] < n[worst] {
                    worst = j;
                }
            }
            if set != ALL {
                // Two tyres out: no set of three carries the load this way.
                break;
            }
            set = worst;
        }
        // The greedy path can miss it when two tyres start out wrong: try every set.
        for (set, contact) in self.sets.iter().enumerate() {
            if let Some(contact) = contact {
                let n = contact.spring_forces(rhs);
                if admissible(set, &n) {
                    return answer(set, n);
                }
            }
        }
        let mut best: Option<([f64; 4], f64)> = None;
        for (out, contact) in self.sets[..ALL].iter().enumerate() {
            let Some(contact) = contact else { continue };
            let mut n = contact.spring_forces(rhs);
            n[out] = 0.0;
            let least = (0..4)
                .filter(|j| *j != out)
                .map(|j| n[j])
                .fold(f64::INFINITY, f64::min);
            if best.is_none_or(|b| least > b.1) {
                best = Some((n, least));
            }
        }
        best.map(|(n, _)| (n, false)).ok_or(KernelError::Singular)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// A 1.75 m × 1.6 m rectangle, rear axle at x = 0: FR, FL, RR, RL.
    const RECT: [(f64, f64); 4] = [(1.75, -0.8), (1.75, 0.8), (0.0, -0.8), (0.0, 0.8)];
    const K: f64 = 4.0e5;

    /// Equilibrium residual of reactions `n` against `rhs`, relative to the load.
    fn residual(n: &[f64; 4], rhs: &Vector3<f64>) -> f64 {
        let mut sum = Vector3::zeros();
        for (j, (x, y)) in RECT.iter().enumerate() {
            sum += Vector3::new(1.0, *y, *x) * n[j];
        }
        (sum - rhs).norm() / rhs.x
    }

    #[test]
    fn centred_load_on_a_rectangle_shares_equally() {
        let c = TyreContacts::new(RECT, [0.0; 4], K);
        let w = 20_000.0;
        let (n, ok) = c.reactions(&Vector3::new(w, 0.0, w * 0.875)).unwrap();
        assert!(ok);
        for v in n {
            assert_relative_eq!(v, w / 4.0, max_relative = 1e-12);
        }
    }

    #[test]
    fn four_tyres_match_the_least_squares_plane_and_balance_the_load() {
        // With equal springs and no gaps the deflections are the plane through the four
        // contacts closest to the load's: for a rectangle, N = W/4 + a·y + b·x exactly.
        let c = TyreContacts::new(RECT, [0.0; 4], K);
        let (w, yg, xg) = (20_000.0, 0.1, 0.7);
        let rhs = Vector3::new(w, w * yg, w * xg);
        let (n, ok) = c.reactions(&rhs).unwrap();
        assert!(ok);
        assert!(residual(&n, &rhs) < 1e-12);
        // Lever rule per axis on a symmetric rectangle.
        let front = n[0] + n[1];
        assert_relative_eq!(front, w * xg / 1.75, max_relative = 1e-12);
        let left = n[1] + n[3];
        assert_relative_eq!(left, w * (0.5 + yg / 1.6), max_relative = 1e-12);
        // A rectangle's plane: the diagonal sums are equal (no twist).
        assert_relative_eq!(n[0] + n[3], n[1] + n[2], max_relative = 1e-12);
    }

    #[test]
    fn a_tyre_in_tension_lifts_and_the_rest_is_the_rigid_solution() {
        let c = TyreContacts::new(RECT, [0.0; 4], K);
        // Far to the left and forward: the rear right tyre would pull.
        let (w, yg, xg) = (20_000.0, 0.55, 1.3);
        let rhs = Vector3::new(w, w * yg, w * xg);
        let (n, ok) = c.reactions(&rhs).unwrap();
        assert!(ok);
        assert_eq!(n[2], 0.0);
        assert!(n.iter().all(|v| *v >= 0.0));
        assert!(residual(&n, &rhs) < 1e-12);
    }

    #[test]
    fn a_gap_closes_only_under_enough_load() {
        // RR hovers 2 mm above the ground.
        let gaps = [0.0, 0.0, 0.002, 0.0];
        let c = TyreContacts::new(RECT, gaps, K);
        // Light and to the left: the three-tyre plane would sink RR by k·δ = 355 N, less
        // than the k·gap = 800 N that closing the gap takes, so it stays open.
        let light = Vector3::new(500.0, 500.0 * 0.3, 500.0 * 0.8);
        let (n, ok) = c.reactions(&light).unwrap();
        assert!(ok);
        assert_eq!(n[2], 0.0);
        assert!(residual(&n, &light) < 1e-12);
        // Heavy and towards RR: the gap closes and RR carries load, less than the plane
        // without a gap would give it by the preload k·gap spread over the set.
        let heavy = Vector3::new(60_000.0, 60_000.0 * -0.3, 60_000.0 * 0.5);
        let (n, ok) = c.reactions(&heavy).unwrap();
        assert!(ok);
        assert!(n[2] > 0.0);
        assert!(residual(&n, &heavy) < 1e-12);
        let (flat, _) = TyreContacts::new(RECT, [0.0; 4], K)
            .reactions(&heavy)
            .unwrap();
        assert!(n[2] < flat[2]);
    }

    #[test]
    fn tipping_reports_the_rigid_solution_with_the_pulling_support() {
        let c = TyreContacts::new(RECT, [0.0; 4], K);
        // CG outside the rectangle on the left: no admissible set.
        let (w, yg, xg) = (20_000.0, 1.2, 0.8);
        let rhs = Vector3::new(w, w * yg, w * xg);
        let (n, ok) = c.reactions(&rhs).unwrap();
        assert!(!ok);
        assert!(n.iter().any(|v| *v < 0.0));
        assert!(residual(&n, &rhs) < 1e-12);
    }

    #[test]
    fn contacts_in_a_line_are_singular() {
        let line = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)];
        let c = TyreContacts::new(line, [0.0; 4], K);
        assert_eq!(
            c.reactions(&Vector3::new(1.0, 0.0, 1.0)),
            Err(KernelError::Singular)
        );
    }

    /// Every contact set solved from scratch, without the prepared maps: `(reactions,
    /// admissible)` per set, `None` where singular.
    fn brute_force(gaps: &[f64; 4], rhs: &Vector3<f64>) -> [Option<([f64; 4], bool)>; 5] {
        [0, 1, 2, 3, ALL].map(|out| {
            let v = RECT.map(|(x, y)| Vector3::new(1.0, y, x));
            let (mut a, mut b) = (Matrix3::zeros(), *rhs);
            for j in (0..4).filter(|j| *j != out) {
                a += v[j] * v[j].transpose() * K;
                b += v[j] * (K * gaps[j]);
            }
            let q = a.try_inverse()? * b;
            let n: [f64; 4] = core::array::from_fn(|j| K * (v[j].dot(&q) - gaps[j]));
            let tol = 1e-7 * rhs.x;
            let ok = (0..4).all(|j| if j == out { n[j] <= tol } else { n[j] >= -tol });
            Some((n, ok))
        })
    }

    #[test]
    fn the_answer_is_the_admissible_set_whenever_there_is_one() {
        let mut next = crate::xorshift::uniform(0x2545_F491_4F6C_DD1D);
        let (mut found, mut tipped) = (0, 0);
        for _ in 0..20_000 {
            // Up to 4 mm under one tyre, sometimes two; the load anywhere near the rectangle.
            let mut gaps = [0.0; 4];
            gaps[(next() * 4.0) as usize] = 0.004 * next();
            if next() < 0.3 {
                gaps[(next() * 4.0) as usize] = 0.004 * next();
            }
            let w = 1_000.0 + 80_000.0 * next();
            let (xg, yg) = (-0.3 + 2.35 * next(), -1.1 + 2.2 * next());
            let rhs = Vector3::new(w, w * yg, w * xg);
            let (n, ok) = TyreContacts::new(RECT, gaps, K).reactions(&rhs).unwrap();
            let sets = brute_force(&gaps, &rhs);
            let admissible: Vec<_> = sets.iter().flatten().filter(|s| s.1).collect();
            assert_eq!(ok, !admissible.is_empty(), "{gaps:?} {rhs:?}");
            assert!(residual(&n, &rhs) < 1e-9);
            if ok {
                found += 1;
                assert!(n.iter().all(|v| *v >= 0.0));
                let direct = admissible[0].0.map(|v| v.max(0.0));
                for j in 0..4 {
                    assert!((n[j] - direct[j]).abs() <= 1e-6 * w, "{n:?} {direct:?}");
                }
            } else {
                tipped += 1;
                assert!(n.iter().any(|v| *v < 0.0));
            }
        }
        // Both outcomes were exercised.
        assert!(found > 5_000 && tipped > 2_000, "{found} {tipped}");
    }
}

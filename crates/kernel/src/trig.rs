//! Trigonometry for the per-cycle path: `atan2` and `sin`/`cos` of angles within ±π/2, as
//! short polynomials, also two at once ([`atan2_pair`], [`sin_cos_pair`]: one vector of two
//! lanes, the same results).
//!
//! libm's versions are correct to an ulp everywhere, and spend most of their time on range
//! reduction and special cases a cycle never meets (a `Monitor::step` calls about eight of
//! them). These are within two units in the last place of libm on their domain (tests
//! below) and hand everything else — zeros on both axes, infinities, NaN, angles past ±π/2 —
//! to libm, so every input still gets libm's answer to within rounding.
//!
//! The coefficients are Chebyshev fits (mpmath `chebyfit`, 50 digits) in `z = x²`:
//! `atan(u) = u·P(u²)` on `|u| ≤ tan(π/8)`, `sin(x) = x·S(x²)` and `cos(x) = C(x²)` on
//! `|x| ≤ π/2`; the fit errors (3e-17, 2e-19, 6e-21 relative) are below f64 rounding.

use core::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use core::ops::{Add, Mul};

use wide::f64x2;

/// tan(π/8) = √2 − 1: above it, `atan(t) = π/4 + atan((t − 1)/(t + 1))`.
const TAN_FRAC_PI_8: f64 = 0.414_213_562_373_095_03;

const ATAN: [f64; 11] = [
    1.0,
    -0.333_333_333_333_284_4,
    0.199_999_999_988_551_1,
    -0.142_857_141_809_764_67,
    0.111_111_061_804_559_46,
    -0.090_907_730_748_084_14,
    0.076_899_534_963_068_57,
    -0.066_402_339_304_294_08,
    0.056_883_492_268_090_106,
    -0.043_480_522_157_164_62,
    0.021_135_373_157_693_246,
];

const SIN: [f64; 9] = [
    1.0,
    -0.166_666_666_666_666_66,
    0.008_333_333_333_333_186,
    -0.000_198_412_698_412_086_76,
    2.755_731_921_122_960_6e-6,
    -2.505_210_689_056_952e-8,
    1.605_894_087_848_656e-10,
    -7.643_026_557_971_632e-13,
    2.721_574_942_298_344_3e-15,
];

const COS: [f64; 10] = [
    1.0,
    -0.5,
    0.041_666_666_666_666_66,
    -0.001_388_888_888_888_853,
    2.480_158_730_149_264e-5,
    -2.755_731_920_965_447e-7,
    2.087_675_566_657_890_4e-9,
    -1.147_067_016_532_327_1e-11,
    4.776_872_249_144_807_3e-14,
    -1.511_982_783_421_799_5e-16,
];

/// A value the polynomials evaluate on: one `f64`, or two in the lanes of an [`f64x2`].
trait Lanes: Copy + Add<Output = Self> + Mul<Output = Self> {
    fn splat(c: f64) -> Self;
}

impl Lanes for f64 {
    #[inline(always)]
    fn splat(c: f64) -> f64 {
        c
    }
}

impl Lanes for f64x2 {
    #[inline(always)]
    fn splat(c: f64) -> f64x2 {
        f64x2::splat(c)
    }
}

/// `Σ c[i]·zⁱ` by Estrin's scheme: neighbouring terms paired, `c[2j] + c[2j+1]·z`, then the
/// pairs paired with `z²`, then with `z⁴`…: about log₂ N dependent multiply-adds instead of
/// N/2 for two Horner chains, so a polynomial on a step's critical path finishes sooner.
#[inline(always)]
fn poly<T: Lanes, const N: usize>(z: T, c: &[f64; N]) -> T {
    let mut t = c.map(T::splat);
    let mut n = N;
    let mut x = z;
    while n > 1 {
        let half = n.div_ceil(2);
        for j in 0..half {
            t[j] = if 2 * j + 1 < n {
                t[2 * j] + t[2 * j + 1] * x
            } else {
                t[2 * j]
            };
        }
        n = half;
        x = x * x;
    }
    t[0]
}

/// Four-quadrant arctangent of `y/x`, rad, in `[−π, π]`, with libm's signs of zero.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    // t = num/den; above tan(π/8) use (t − 1)/(t + 1) = (num − den)/(num + den): one
    // division either way.
    let reduce = num > TAN_FRAC_PI_8 * den;
    // As arithmetic, not a branch the data decides: `k·den` and `k·num` are exact, and
    // adding or subtracting a zero changes nothing.
    let k = if reduce { 1.0 } else { 0.0 };
    let u = (num - k * den) / (den + k * num);
    // Both zero, a NaN or an infinity give a NaN quotient; near the largest finite values
    // `num + den` could overflow.
    if u.is_nan() || den > 1e300 {
        return libm::atan2(y, x);
    }
    let mut r = u * poly(u * u, &ATAN);
    r += k * FRAC_PI_4;
    if swap {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    r.copysign(y)
}

/// [`atan2`] of two pairs at once, `[atan2(y[0], x[0]), atan2(y[1], x[1])]` (see
/// [`atan2_lanes`]).
#[inline]
pub fn atan2_pair(y: [f64; 2], x: [f64; 2]) -> [f64; 2] {
    atan2_lanes(f64x2::new(y), f64x2::new(x)).to_array()
}

/// [`atan2`] in each of the two lanes of a vector (SSE2 on x86-64, NEON on AArch64, plain
/// `f64`s elsewhere): the same operations as [`atan2`] with its branches as lane masks, so
/// the same results, for about the price of one. (A scalar `atan2` as one lane of this was
/// measured: +130 instructions and +20–35 ns a step, so both forms stay.)
#[inline]
pub fn atan2_lanes(yv: f64x2, xv: f64x2) -> f64x2 {
    let sign = f64x2::splat(-0.0);
    let (ax, ay) = (xv.abs(), yv.abs());
    let swap = ay.simd_gt(ax);
    let (num, den) = (swap.select(ax, ay), swap.select(ay, ax));
    let reduce = num.simd_gt(f64x2::splat(TAN_FRAC_PI_8) * den);
    let u = (num - (reduce & den)) / (den + (reduce & num));
    if (u.is_nan() | den.simd_gt(f64x2::splat(1e300))).any() {
        let (y, x) = (yv.to_array(), xv.to_array());
        return f64x2::new([atan2(y[0], x[0]), atan2(y[1], x[1])]);
    }
    let mut r = u * poly(u * u, &ATAN);
    r += reduce & f64x2::splat(FRAC_PI_4);
    // π/2 − r where swapped, π − r where x < 0: flip the sign bit, add the constant.
    r = (r ^ (swap & sign)) + (swap & f64x2::splat(FRAC_PI_2));
    let left = xv.is_sign_negative();
    r = (r ^ (left & sign)) + (left & f64x2::splat(PI));
    (r & !sign) | (yv & sign)
}

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !(x.abs() <= FRAC_PI_2) {
        return libm::sincos(x);
    }
    let z = x * x;
    (x * poly(z, &SIN), poly(z, &COS))
}

/// [`sin_cos`] of two angles at once, `([sin x₀, sin x₁], [cos x₀, cos x₁])`, as
/// [`atan2_pair`] is to [`atan2`]: the same results.
#[inline]
pub fn sin_cos_pair(x: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let xv = f64x2::new(x);
    if !xv.abs().simd_le(f64x2::splat(FRAC_PI_2)).all() {
        let ((s0, c0), (s1, c1)) = (sin_cos(x[0]), sin_cos(x[1]));
        return ([s0, s1], [c0, c1]);
    }
    let z = xv * xv;
    ((xv * poly(z, &SIN)).to_array(), poly(z, &COS).to_array())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::xorshift::spread;

    #[test]
    fn atan2_matches_libm_in_every_octant() {
        let mut worst: f64 = 0.0;
        let ys = spread(0x2545_F491_4F6C_DD1D, 200_000, -3.0, 3.0).collect::<Vec<_>>();
        for (k, x) in spread(0x9E37_79B9_7F4A_7C15, 200_000, -3.0, 3.0).enumerate() {
            let y = ys[k];
            let b = libm::atan2(y, x);
            worst = worst.max((atan2(y, x) - b).abs() / b.abs().max(1.0));
        }
        // Two units in the last place.
        assert!(worst <= 4.5e-16, "max relative error {worst:e}");
        // Around the reduction points, the octant boundaries and large ratios.
        for t in [
            0.0,
            1e-300,
            1e-8,
            TAN_FRAC_PI_8,
            0.414_213_562_373_095,
            0.414_213_562_373_096,
            1.0 - 1e-16,
            1.0,
            1.0 + 1e-15,
            2.414_213_562_373_095,
            1e8,
            1e300,
        ] {
            for (y, x) in [(t, 1.0), (1.0, t), (-t, 1.0), (t, -1.0), (-1.0, -t)] {
                let (a, b) = (atan2(y, x), libm::atan2(y, x));
                assert!(
                    (a - b).abs() <= 4.5e-16 * b.abs().max(1.0),
                    "atan2({y}, {x}): {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn atan2_special_values_are_libms() {
        let inf = f64::INFINITY;
        let cases = [
            (0.0, 0.0),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (0.0, 2.0),
            (-0.0, 2.0),
            (0.0, -2.0),
            (-0.0, -2.0),
            (3.0, 0.0),
            (3.0, -0.0),
            (-3.0, -0.0),
            (inf, inf),
            (-inf, inf),
            (inf, -inf),
            (1.0, inf),
            (1.0, -inf),
            (inf, 1.0),
            (1.7e308, 1e308),
            (-1e308, 1.7e308),
            (f64::MAX, f64::MAX),
        ];
        for (y, x) in cases {
            let (a, b) = (atan2(y, x), libm::atan2(y, x));
            assert_eq!(a.to_bits(), b.to_bits(), "atan2({y}, {x}): {a} vs {b}");
        }
        assert!(atan2(f64::NAN, 1.0).is_nan());
        assert!(atan2(1.0, f64::NAN).is_nan());
        assert!(atan2(f64::NAN, f64::NAN).is_nan());
    }

    #[test]
    fn atan2_pair_is_atan2_in_each_lane() {
        let inf = f64::INFINITY;
        let ys = spread(0x2545_F491_4F6C_DD1D, 100_000, -3.0, 3.0).collect::<Vec<_>>();
        let xs = spread(0x9E37_79B9_7F4A_7C15, 100_000, -3.0, 3.0).collect::<Vec<_>>();
        for k in 0..xs.len() - 1 {
            let (y, x) = ([ys[k], ys[k + 1]], [xs[k], xs[k + 1]]);
            let got = atan2_pair(y, x);
            for l in 0..2 {
                assert_eq!(
                    got[l].to_bits(),
                    atan2(y[l], x[l]).to_bits(),
                    "lane {l}: {y:?} {x:?}"
                );
            }
        }
        // Special values in either lane (the pair then takes the scalar path for both).
        let odd = [
            (0.0, -0.0),
            (-0.0, -2.0),
            (3.0, -0.0),
            (inf, -inf),
            (1.7e308, 1e308),
        ];
        for (y, x) in odd {
            for (a, b) in [([y, 0.3], [x, -0.7]), ([-0.3, y], [0.7, x])] {
                let got = atan2_pair(a, b);
                for l in 0..2 {
                    assert_eq!(got[l].to_bits(), atan2(a[l], b[l]).to_bits(), "{a:?} {b:?}");
                }
            }
        }
        let nan = atan2_pair([f64::NAN, 1.0], [1.0, 1.0]);
        assert!(nan[0].is_nan() && nan[1] == core::f64::consts::FRAC_PI_4);
    }

    #[test]
    fn sin_cos_pair_is_sin_cos_in_each_lane() {
        let xs = spread(5, 100_000, -FRAC_PI_2, FRAC_PI_2).collect::<Vec<_>>();
        let odd = [0.0, -0.0, FRAC_PI_2, -FRAC_PI_2, 1.6, -3.0, 1e6, f64::NAN];
        let pairs = xs.windows(2).map(|w| [w[0], w[1]]);
        for x in pairs.chain(odd.iter().flat_map(|&o| [[o, 0.3], [-0.3, o]])) {
            let (s, c) = sin_cos_pair(x);
            for l in 0..2 {
                let (ws, wc) = sin_cos(x[l]);
                assert!(s[l].to_bits() == ws.to_bits() || (s[l].is_nan() && ws.is_nan()));
                assert!(c[l].to_bits() == wc.to_bits() || (c[l].is_nan() && wc.is_nan()));
            }
        }
    }

    #[test]
    fn sin_cos_match_libm_and_fall_back_outside_half_pi() {
        let mut worst: f64 = 0.0;
        for x in spread(7, 200_000, -FRAC_PI_2, FRAC_PI_2).chain([0.0, -0.0, FRAC_PI_2, -FRAC_PI_2])
        {
            let (s, c) = sin_cos(x);
            let (ls, lc) = libm::sincos(x);
            worst = worst.max((s - ls).abs()).max((c - lc).abs());
        }
        assert!(worst <= 4.5e-16, "max error {worst:e}");
        assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        for x in [1.6, -2.0, 3.0, 100.0, -1e6] {
            assert_eq!(sin_cos(x), libm::sincos(x));
        }
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        assert!(sin_cos(f64::INFINITY).0.is_nan());
    }
}

//! A small deterministic random source for the unit tests (xorshift64): the same values on
//! every run and no `rand` dependency.

/// Uniform values in `[0, 1)` from a seed (any non-zero value).
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut x = seed;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` values spread uniformly over `[lo, hi)`.
pub(crate) fn spread(seed: u64, n: usize, lo: f64, hi: f64) -> impl Iterator<Item = f64> {
    let mut next = uniform(seed);
    (0..n).map(move |_| lo + (hi - lo) * next())
}

//! The binary entropy `H(p) = −p log₂ p − (1−p) log₂(1−p)` of many cells at once,
//! without a library logarithm per cell, within a stated bound of the exact value.
//!
//! The expected map's cells where particles disagree take values no table can hold
//! (each is a weighted mean of the particles' probabilities), so each needs two
//! logarithms, and on a building-sized map there are 10⁵ of them at every filter
//! step. A call to `log2` costs tens of nanoseconds and does not vectorise;
//! [`log2_bounded`] is written so that the compiler can run it on several lanes at
//! once, and [`entropy_sum_bits`] feeds it eight cells at a time.
//!
//! **The bound.** For a normal `x > 0` write `x = 2^e · m` with `m ∈ [√½, √2)`, and
//! `s = (m − 1)/(m + 1)`, so `|s| ≤ (√2 − 1)/(√2 + 1) < 0.1716`. Then
//! `ln m = 2 Σ_{k≥0} s^{2k+1}/(2k+1)` (the series of `atanh`), and [`log2_bounded`]
//! keeps the terms up to `s^{17}`. What it drops is at most
//! `2|s|^{19} / (19 (1 − s²)) < 3.2·10⁻¹⁶` in `ln m`, i.e. `4.6·10⁻¹⁶` in `log₂ x`.
//! The evaluation in `f64` adds rounding of a few units in the last place of the
//! result. Since `H(p)` weighs the two logarithms by `p` and `1 − p`, which sum to 1,
//! the error of [`binary_entropy_bits_bounded`] is below
//! [`ENTROPY_ERROR_BOUND_BITS`] = 10⁻¹⁴ bits for every `p` (the tests check it against
//! [`crate::information::binary_entropy_bits`] over the whole range, to
//! 2·10⁻¹⁵). Summed over `N` cells the error is below `N · 10⁻¹⁴` bits: on a map of
//! 10⁶ observed cells with an EMMI of 0.5, a relative error of 2·10⁻¹⁴ in the EMI.
//!
//! The sums are taken in a fixed order (eight lanes, then the lanes in pairs), so the
//! result depends only on the input slice.

use std::f64::consts::{LOG2_E, SQRT_2};

/// Bound on `|binary_entropy_bits_bounded(p) − H(p)|`, bits, for any `p` (see the
/// module docs for the proof).
pub const ENTROPY_ERROR_BOUND_BITS: f64 = 1e-14;

/// `2^52` as a float: the exponent field of a double `e` (an integer below 2048)
/// OR-ed into the mantissa of this number and subtracted from it gives `e` as a
/// float, which vectorises where an integer-to-float conversion would not.
const TWO_52: f64 = 4_503_599_627_370_496.0;

/// `x = 2^e · m` with `m ∈ [√½, √2)`, for a normal, positive, finite `x`: `(m, e)`.
#[inline(always)]
fn fold(x: f64) -> (f64, f64) {
    let bits = x.to_bits();
    let exponent = f64::from_bits(TWO_52.to_bits() | (bits >> 52)) - TWO_52 - 1023.0;
    // The mantissa as a number in [1, 2).
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 1.0f64.to_bits());
    // Folded into [√½, √2): the series converges fastest around 1.
    let above = m > SQRT_2;
    (
        if above { 0.5 * m } else { m },
        if above { exponent + 1.0 } else { exponent },
    )
}

/// `log₂(2^e · m)` from `s = (m − 1)/(m + 1)`: the series of the module docs.
#[inline(always)]
fn log2_from_series(e: f64, s: f64) -> f64 {
    let t = s * s;
    // Horner's scheme in fused multiply-adds: one rounding per step instead of two,
    // and half the instructions where the processor has them (a library call
    // otherwise, with the same result).
    let series = [
        1.0 / 15.0,
        1.0 / 13.0,
        1.0 / 11.0,
        1.0 / 9.0,
        1.0 / 7.0,
        1.0 / 5.0,
        1.0 / 3.0,
        1.0,
    ]
    .iter()
    .fold(1.0 / 17.0, |acc, &c| t.mul_add(acc, c));
    ((2.0 * LOG2_E) * s).mul_add(series, e)
}

/// `log₂ x` for a normal, positive, finite `x`, within `4.6·10⁻¹⁶` plus a few units
/// in the last place (module docs). Other inputs give unspecified results; callers
/// rule them out.
#[inline(always)]
pub fn log2_bounded(x: f64) -> f64 {
    let (m, e) = fold(x);
    log2_from_series(e, (m - 1.0) / (m + 1.0))
}

/// `H(p)` in bits within [`ENTROPY_ERROR_BOUND_BITS`]; 0 for `p ≤ 0` or `p ≥ 1`.
///
/// The two logarithms share one division (the slowest operation here):
/// `1/((m_p + 1)(m_q + 1))` gives both `s`. That adds three roundings to each `s`,
/// a relative error below `2.5 · 2⁻⁵³` on `|s| < 0.1716`, i.e. below `1.5·10⁻¹⁶`
/// in each logarithm (whose derivative in `s` is below 3), far inside the bound.
///
/// # Example
/// ```
/// use emslam_core::entropy::{ENTROPY_ERROR_BOUND_BITS, binary_entropy_bits_bounded};
/// use emslam_core::information::binary_entropy_bits;
/// for p in [1e-9, 0.0025, 0.3, 0.5, 0.9975] {
///     let d = binary_entropy_bits_bounded(p) - binary_entropy_bits(p);
///     assert!(d.abs() < ENTROPY_ERROR_BOUND_BITS);
/// }
/// ```
#[inline(always)]
pub fn binary_entropy_bits_bounded(p: f64) -> f64 {
    // Keep the logarithms' arguments inside their domain; the result is replaced
    // below where they were not.
    let inside = p > 0.0 && p < 1.0;
    let a = if inside { p } else { 0.5 };
    let q = 1.0 - a;
    let (ma, ea) = fold(a);
    let (mq, eq) = fold(q);
    let (da, dq) = (ma + 1.0, mq + 1.0);
    let r = 1.0 / (da * dq);
    let log_a = log2_from_series(ea, (ma - 1.0) * dq * r);
    let log_q = log2_from_series(eq, (mq - 1.0) * da * r);
    let h = -a.mul_add(log_a, q * log_q);
    if inside { h } else { 0.0 }
}

/// `Σ H(p)` over `ps`, bits, within `ps.len() · `[`ENTROPY_ERROR_BOUND_BITS`].
/// Eight independent lanes, combined in pairs in a fixed order: the result depends
/// only on `ps`, not on the instructions the processor offers (the loop is compiled
/// for the widest vector unit found at run time, through `pulp`, and every operation
/// in it is an exactly rounded IEEE operation whatever the width).
///
/// # Example
/// ```
/// use emslam_core::entropy::entropy_sum_bits;
/// let h = entropy_sum_bits(&[0.5, 0.5, 0.25, 1.0, 0.0]);
/// assert!((h - (2.0 + 0.811_278_124_459_132_8)).abs() < 1e-13);
/// ```
pub fn entropy_sum_bits(ps: &[f32]) -> f64 {
    struct Sum<'a>(&'a [f32]);
    impl pulp::WithSimd for Sum<'_> {
        type Output = f64;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _: S) -> f64 {
            sum_in_lanes(self.0)
        }
    }
    pulp::Arch::new().dispatch(Sum(ps))
}

#[inline(always)]
fn sum_in_lanes(ps: &[f32]) -> f64 {
    let mut lanes = [0.0f64; LANES];
    let (chunks, rest) = ps.as_chunks::<LANES>();
    for chunk in chunks {
        for (lane, &p) in lanes.iter_mut().zip(chunk) {
            *lane += binary_entropy_bits_bounded(p as f64);
        }
    }
    for (lane, &p) in lanes.iter_mut().zip(rest) {
        *lane += binary_entropy_bits_bounded(p as f64);
    }
    ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]))
        + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]))
}

/// Independent sums in [`entropy_sum_bits`]: eight, one `f64` lane each of the
/// widest vectors (AVX-512) and two of the common ones (AVX2), so that the loop keeps
/// every lane busy whichever it gets, with the same result.
const LANES: usize = 8;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::information::binary_entropy_bits;

    #[test]
    fn log2_is_within_its_bound_over_many_decades() {
        let mut worst = 0.0f64;
        let mut x = 1e-30f64;
        while x < 1e30 {
            for k in 0..97 {
                let y = x * (1.0 + k as f64 / 97.0);
                let d = (log2_bounded(y) - y.log2()).abs();
                worst = worst.max(d / y.log2().abs().max(1.0));
            }
            x *= 1.37;
        }
        assert!(worst < 4.0 * f64::EPSILON, "{worst:e}");
        assert_eq!(log2_bounded(1.0), 0.0);
        assert_eq!(log2_bounded(0.5), -1.0);
        assert_eq!(log2_bounded(8.0), 3.0);
    }

    #[test]
    fn entropy_is_within_its_bound_for_every_f32_neighbourhood() {
        // Every probability an expected-map cell can take is an f32: sweep them
        // densely near 0, near 1/2 and near 1, and coarsely in between.
        let mut worst = 0.0f64;
        let mut check = |p: f32| {
            let p = p as f64;
            worst = worst.max((binary_entropy_bits_bounded(p) - binary_entropy_bits(p)).abs());
        };
        for i in 1..200_000u32 {
            check(f32::from_bits(i * 5_000));
            check(1.0 - f32::from_bits(i * 5_000).min(1.0));
            check(0.5 + (i as f32) * 2.5e-6);
            check(i as f32 / 200_000.0);
        }
        assert!(worst < 0.2 * ENTROPY_ERROR_BOUND_BITS, "{worst:e}");
        assert_eq!(binary_entropy_bits_bounded(0.5), 1.0);
        assert_eq!(binary_entropy_bits_bounded(0.0), 0.0);
        assert_eq!(binary_entropy_bits_bounded(1.0), 0.0);
        assert_eq!(binary_entropy_bits_bounded(-0.5), 0.0);
    }

    #[test]
    fn the_dispatched_sum_is_the_plain_one_bit_for_bit() {
        let ps: Vec<f32> = (0..4099)
            .map(|i| ((i * 7919) % 4096) as f32 / 4096.0)
            .collect();
        assert_eq!(entropy_sum_bits(&ps), sum_in_lanes(&ps));
    }

    #[test]
    fn sums_match_the_library_within_the_stated_bound() {
        let ps: Vec<f32> = (0..1001).map(|i| (i as f32 / 1000.0).powi(3)).collect();
        let exact: f64 = ps.iter().map(|&p| binary_entropy_bits(p as f64)).sum();
        let fast = entropy_sum_bits(&ps);
        assert!((fast - exact).abs() < ps.len() as f64 * ENTROPY_ERROR_BOUND_BITS);
        assert_eq!(entropy_sum_bits(&[]), 0.0);
    }
}

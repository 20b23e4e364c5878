//! The weighing of [`super::kernel`] with AVX2 and FMA, for the processors without
//! AVX-512 VBMI: most laptops', and many servers'.
//!
//! There the portable loop, a scalar look-up and a compare, round and filing per cell,
//! ran the measures at 40–45 % of the mapping on intel and at 2.4 times it on
//! fr-clinic. Here a row's cells are handled eight at a time: the look-ups are eight
//! scalar loads put into vectors (the gather instruction was slower, see [`lookup8`];
//! a tile's cells are looked up as `f64`, [`lookup8_pd`]), an octet of pure cells
//! gets no sums and an octet where a tile holds the reference's values reuses the
//! reference's probabilities (on intel most differing rows differ in a few cells),
//! each tile's rows are asked for ahead of use as in the AVX-512 build, and the
//! weighed cells are rounded, compared and packed for the logarithms by a permute
//! chosen by their mask ([`COMPRESS`]).
//!
//! The sixteen vector registers hold the `f64` sums of half a row, so a row is weighed
//! in two halves of 32 cells; which tiles' rows equal the reference's is found first
//! for the whole row, since it sets the row's `W_on_r`. Every cell's sum is the same
//! chain of fused multiply-adds as in the portable build, and the cells handed to the
//! logarithms leave in the portable build's order ([`super::kernel::PERM`]), so the
//! three builds give the same bits (checked by the tests on fixed and on random
//! tiles).
//!
//! Vector loads and stores go through pointers, so this module holds `unsafe` code:
//! intrinsics called once the processor has been seen to have them, and loads and
//! stores through pointers taken from arrays of the size they read or write.

use std::arch::x86_64::*;
use std::sync::LazyLock;

use super::kernel::{Found, ROW, Weights, prefetch_rows_ahead};
use crate::grid::cells::{LogOdds, p_occupied_table};
use crate::grid::tiles::Tile;
use crate::information::OBSERVED_TOLERANCE;

/// Whether this processor runs [`weigh_avx2`].
static AVAILABLE: LazyLock<bool> = LazyLock::new(|| {
    is_x86_feature_detected!("avx2")
        && is_x86_feature_detected!("fma")
        && is_x86_feature_detected!("popcnt")
});

/// Whether [`weigh`] runs here.
pub(super) fn available() -> bool {
    *AVAILABLE
}

/// For each 8-bit mask, the positions of its set bits in increasing order (then
/// zeros): the byte or lane indices that pack the selected elements to the front.
static COMPRESS: [[u8; 8]; 256] = {
    let mut table = [[0u8; 8]; 256];
    let mut mask = 0;
    while mask < 256 {
        let (mut bit, mut next) = (0, 0);
        while bit < 8 {
            if mask >> bit & 1 == 1 {
                table[mask][next] = bit as u8;
                next += 1;
            }
            bit += 1;
        }
        mask += 1;
    }
    table
};

/// Weighs an index's tiles into `found` as [`super::kernel`]'s portable build does, if
/// the processor has the instructions; `false` (nothing done) otherwise.
pub(super) fn weigh(
    reference: &Tile,
    others: &[(&Tile, f64)],
    weights: Weights,
    found: &mut Found,
    equal: &mut Vec<u64>,
) -> bool {
    if !available() {
        return false;
    }
    // SAFETY: every feature `weigh_avx2` enables was detected on this processor.
    unsafe { weigh_avx2(reference, others, weights, found, equal) };
    true
}

/// The probabilities of the eight cells whose values are the bytes of `values`
/// (little-endian), from `table` ([`p_occupied_table`], asked for once per index:
/// asked for here, its check of being initialised sat on every look-up's path): the
/// reference's octets, whose `f32` values the weighed cells are compared with (the
/// other tiles' go through [`lookup8_pd`]).
///
/// Eight scalar loads put into a vector: on the AMD EPYC (Zen 3) these figures were
/// taken on, 0.23 ns per cell in a loop of look-ups and adds, against 0.44–0.67 ns
/// for the 8-lane gather instruction in the same loop.
///
/// # Safety
/// The processor must have the features [`weigh_avx2`] enables (every caller is
/// inlined into it).
#[inline(always)]
unsafe fn lookup8(values: u64, table: &[f32; 256]) -> __m256 {
    let p = |j: u32| table[(values >> (8 * j)) as u8 as usize];
    // SAFETY: the caller guarantees the features.
    unsafe { _mm256_setr_ps(p(0), p(1), p(2), p(3), p(4), p(5), p(6), p(7)) }
}

/// [`p_occupied_table`] widened to `f64`, for the tiles other than the reference.
static P_WIDE: LazyLock<[f64; 256]> = LazyLock::new(|| p_occupied_table().map(f64::from));

/// The probabilities of the eight cells whose values are the bytes of `values`
/// (little-endian), as `f64` in two vectors of four: what [`widen`] of [`lookup8`]
/// gives, from `wide` ([`P_WIDE`]).
///
/// With [`octet`]'s one load, this made the whole pass 0.95 of its CPU on intel and
/// 0.92 on fr-clinic against [`lookup8`] and [`widen`] on eight byte loads (one
/// particle set, at update 700, passed with each in turn inside one process; the
/// fastest of many passes of two builds run in turn, the measure bench's `--repeat`:
/// 0.96 and 0.97–1.00): a scalar `f64` goes into its lane with fewer shuffles than an
/// `f32`, and no widening follows. Either change alone gave 0.99–1.00.
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
unsafe fn lookup8_pd(values: u64, wide: &[f64; 256]) -> (__m256d, __m256d) {
    let p = |j: u32| wide[(values >> (8 * j)) as u8 as usize];
    // SAFETY: the caller guarantees the features.
    unsafe {
        (
            _mm256_setr_pd(p(0), p(1), p(2), p(3)),
            _mm256_setr_pd(p(4), p(5), p(6), p(7)),
        )
    }
}

/// The cells `8k..8k + 8` of a half row, as the bytes of a `u64`, in one load.
///
/// Through a vector register: read as bytes, the compiler made it eight byte loads,
/// beside the eight table loads of each octet (figures at [`lookup8_pd`]).
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
unsafe fn octet(half: &[LogOdds; 32], k: usize) -> u64 {
    let bytes = &half[8 * k..8 * k + 8];
    // SAFETY: the caller guarantees the features; `bytes` is 8 bytes, read as one
    // unaligned 8-byte load.
    unsafe { _mm_cvtsi128_si64(_mm_loadl_epi64(bytes.as_ptr().cast())) as u64 }
}

/// The lower and upper four lanes of `v`, as `f64`.
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
unsafe fn widen(v: __m256) -> (__m256d, __m256d) {
    // SAFETY: the caller guarantees the features.
    unsafe {
        (
            _mm256_cvtps_pd(_mm256_castps256_ps128(v)),
            _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)),
        )
    }
}

/// The two 32-byte halves of a row.
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
unsafe fn load_halves(row: &[LogOdds; ROW]) -> [__m256i; 2] {
    // SAFETY: a row is 64 bytes, read as two 32-byte vectors.
    unsafe {
        let p = row.as_ptr().cast::<__m256i>();
        [_mm256_loadu_si256(p), _mm256_loadu_si256(p.add(1))]
    }
}

/// Bit `c` set where `a[c] == b[c]`, for the 64 cells of two rows.
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
unsafe fn equal_mask(a: &[__m256i; 2], b: &[__m256i; 2]) -> u64 {
    // SAFETY: the caller guarantees the features.
    unsafe {
        let low = _mm256_movemask_epi8(_mm256_cmpeq_epi8(a[0], b[0])) as u32;
        let high = _mm256_movemask_epi8(_mm256_cmpeq_epi8(a[1], b[1])) as u32;
        u64::from(low) | u64::from(high) << 32
    }
}

/// The elements of `v` selected by `mask`, packed to the front (the rest
/// unspecified).
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
unsafe fn compress_ps(v: __m256, mask: u8) -> __m256 {
    // SAFETY: a table entry is 8 bytes, read as the low half of a vector.
    unsafe {
        let lanes = _mm_loadl_epi64(COMPRESS[mask as usize].as_ptr().cast());
        _mm256_permutevar8x32_ps(v, _mm256_cvtepu8_epi32(lanes))
    }
}

/// The figures of one row from the tiles that differ from the reference there, into
/// `found`: its pure cells by value, its weighed cells rounded, compared and filed.
///
/// `equal[i]` is the mask of the cells where `others[i]`'s row equals the
/// reference's; `pure` their intersection, not all ones.
///
/// # Safety
/// As [`lookup8`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn weigh_row(
    row: usize,
    reference_row: &[LogOdds; ROW],
    others: &[(&Tile, f64)],
    equal: &[u64],
    pure: u64,
    on_reference: f64,
    half_missing: f64,
    table: &[f32; 256],
    wide: &[f64; 256],
    found: &mut Found,
) {
    // SAFETY: the caller guarantees the features; the stores are bounded as stated at
    // each.
    unsafe {
        let mut expected = [0.0f32; ROW];
        let (mut observed, mut exact) = (0u64, 0u64);
        let w_reference = _mm256_set1_pd(on_reference);
        let half_missing = _mm256_set1_pd(half_missing);
        let half = _mm256_set1_ps(0.5);
        let tolerance = _mm256_set1_ps(OBSERVED_TOLERANCE);
        let sign = _mm256_set1_ps(-0.0);
        for h in 0..2 {
            let reference_half = &reference_row.as_chunks::<32>().0[h];
            // Spelled out, not `array::from_fn`: its closure would not inherit the
            // target features.
            let reference_p = [
                lookup8(octet(reference_half, 0), table),
                lookup8(octet(reference_half, 1), table),
                lookup8(octet(reference_half, 2), table),
                lookup8(octet(reference_half, 3), table),
            ];
            // An octet of pure cells needs no sums, and an octet where a tile holds
            // the reference's values needs no look-up: on intel most differing rows
            // differ in a few cells.
            let pure_octets = (pure >> (32 * h)) as u32;
            let reference_wide = [
                widen(reference_p[0]),
                widen(reference_p[1]),
                widen(reference_p[2]),
                widen(reference_p[3]),
            ];
            let mut sums = [_mm256_setzero_pd(); 8];
            for (&(tile, weight), &e) in others.iter().zip(equal) {
                if e == u64::MAX {
                    continue;
                }
                let equal_octets = (e >> (32 * h)) as u32;
                let half = &tile.cells().as_chunks::<ROW>().0[row].as_chunks::<32>().0[h];
                let w = _mm256_set1_pd(weight);
                for k in 0..4 {
                    if (pure_octets >> (8 * k)) as u8 == u8::MAX {
                        continue;
                    }
                    let (low, high) = if (equal_octets >> (8 * k)) as u8 == u8::MAX {
                        reference_wide[k]
                    } else {
                        lookup8_pd(octet(half, k), wide)
                    };
                    sums[2 * k] = _mm256_fmadd_pd(w, low, sums[2 * k]);
                    sums[2 * k + 1] = _mm256_fmadd_pd(w, high, sums[2 * k + 1]);
                }
            }
            for (k, (r, (low, high))) in reference_p.into_iter().zip(reference_wide).enumerate() {
                let p_low =
                    _mm256_add_pd(_mm256_fmadd_pd(w_reference, low, sums[2 * k]), half_missing);
                let p_high = _mm256_add_pd(
                    _mm256_fmadd_pd(w_reference, high, sums[2 * k + 1]),
                    half_missing,
                );
                let p = _mm256_set_m128(_mm256_cvtpd_ps(p_high), _mm256_cvtpd_ps(p_low));
                let at = 32 * h + 8 * k;
                // `expected` holds a row, 8 cells from `at ≤ 56`.
                _mm256_storeu_ps(expected[at..at + 8].as_mut_ptr(), p);
                let distance = _mm256_andnot_ps(sign, _mm256_sub_ps(p, half));
                let far = _mm256_cmp_ps::<_CMP_GT_OQ>(distance, tolerance);
                let same = _mm256_cmp_ps::<_CMP_EQ_OQ>(p, r);
                observed |= u64::from(_mm256_movemask_ps(far) as u8) << at;
                exact |= u64::from(_mm256_movemask_ps(same) as u8) << at;
            }
        }
        let weighed = !pure;
        found.weighed += u64::from(weighed.count_ones());
        found.unobserved += u64::from((weighed & !observed).count_ones());
        // Pure cells are counted by value, so their order is free: packed eight
        // columns at a time. Each cell adds at most one to `pure_len`, so before the
        // columns `8k..8k + 8` it is at most `4 096 − 8`, and the 8-byte store stays
        // in the array.
        for k in 0..ROW / 8 {
            let mask = (pure >> (8 * k)) as u8;
            if mask == 0 {
                continue;
            }
            let values = _mm_loadl_epi64(reference_row[8 * k..].as_ptr().cast());
            let lanes = _mm_loadl_epi64(COMPRESS[mask as usize].as_ptr().cast());
            let start = found.pure_len;
            _mm_storel_epi64(
                found.pure[start..start + 8].as_mut_ptr().cast(),
                _mm_shuffle_epi8(values, lanes),
            );
            found.pure_len += mask.count_ones() as usize;
        }
        let exact = exact & observed & weighed;
        let mut bits = exact;
        while bits != 0 {
            let column = bits.trailing_zeros() as usize;
            found.exact[reference_row[column] as u8 as usize] += 1;
            bits &= bits - 1;
        }
        // The cells for the logarithms in [`PERM`] order: its positions `16q..16q+16`
        // are the columns `4q..4q+4`, `16+4q..`, `32+4q..` and `48+4q..`, packed as
        // two octets. As for the pure cells, `pending_len` is at most `4 096 − 8`
        // before each octet.
        let pending = weighed & observed & !exact;
        for q in 0..4 {
            for first in [4 * q, 32 + 4 * q] {
                let mask =
                    ((pending >> first) & 0xF | ((pending >> (first + 16)) & 0xF) << 4) as u8;
                if mask == 0 {
                    continue;
                }
                let v = _mm256_set_m128(
                    _mm_loadu_ps(expected[first + 16..first + 20].as_ptr()),
                    _mm_loadu_ps(expected[first..first + 4].as_ptr()),
                );
                let start = found.pending_len;
                _mm256_storeu_ps(
                    found.pending[start..start + 8].as_mut_ptr(),
                    compress_ps(v, mask),
                );
                found.pending_len += mask.count_ones() as usize;
            }
        }
    }
}

/// Row by row: which tiles' rows equal the reference's (into `equal`, one mask per
/// tile of `others`), then, unless every cell is pure, the row weighed in two halves
/// ([`weigh_row`]).
///
/// # Safety
/// The processor must have every feature enabled here.
#[target_feature(enable = "avx2,fma,popcnt")]
unsafe fn weigh_avx2(
    reference: &Tile,
    others: &[(&Tile, f64)],
    weights: Weights,
    found: &mut Found,
    equal: &mut Vec<u64>,
) {
    let (reference_rows, _) = reference.cells().as_chunks::<ROW>();
    let half_missing = weights.half_missing();
    let table = p_occupied_table();
    let wide = &*P_WIDE;
    equal.clear();
    equal.resize(others.len(), 0);
    for (row, reference_row) in reference_rows.iter().enumerate() {
        prefetch_rows_ahead(reference, row);
        // SAFETY: this function's features are the helpers' (# Safety).
        let r = unsafe { load_halves(reference_row) };
        let mut on_reference = weights.reference;
        let mut pure = u64::MAX;
        for (&(tile, weight), e) in others.iter().zip(equal.iter_mut()) {
            // Too many short streams for the hardware prefetchers (see the AVX-512
            // build).
            prefetch_rows_ahead(tile, row);
            // SAFETY: as above.
            *e = unsafe { equal_mask(&load_halves(&tile.cells().as_chunks::<ROW>().0[row]), &r) };
            pure &= *e;
            if *e == u64::MAX {
                on_reference += weight;
            }
        }
        if pure == u64::MAX {
            found.add_pure_row(reference_row);
            continue;
        }
        // SAFETY: as above.
        unsafe {
            weigh_row(
                row,
                reference_row,
                others,
                equal,
                pure,
                on_reference,
                half_missing,
                table,
                wide,
                found,
            )
        };
    }
}

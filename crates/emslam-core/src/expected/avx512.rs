//! The weighing of [`super::kernel`] with AVX-512 VBMI: 64 cells per instruction.
//!
//! The cost of the pass is a probability look-up and a multiply-add for each cell of
//! each distinct tile where the tiles differ, tens of millions per update on a
//! building-sized map. Scalar look-ups take a load each; here the 256-entry `f32`
//! probability table is held in sixteen registers as four byte planes, and
//! `vpermi2b` looks up one byte of 64 cells' probabilities at once (two permutes and a
//! blend per plane). Interleaving the planes back into `f32`s leaves the cells in the
//! order [`PERM`] names, which the sums keep: each cell's sum is the same chain of
//! fused multiply-adds as in the portable build, whatever lane it sits in, and the
//! cells handed on to the logarithms are compressed out in that order, which the
//! portable build follows too. The two builds give the same bits (checked by the
//! tests on every shape of row).
//!
//! The permutes need VBMI, for which `pulp` (which the rest of the crate uses to reach
//! vector instructions safely) offers no safe wrapper, so this module holds the
//! crate's `unsafe` code (beside [`crate::prefetch`]'s hints, which it asks for rows
//! ahead through): intrinsics called once the processor has been seen to have them,
//! and loads and stores through pointers taken from arrays of the size they read or
//! write.

use std::arch::x86_64::*;
use std::sync::LazyLock;

use super::kernel::{Found, PERM, ROW, Weights, prefetch_rows_ahead};
use crate::grid::cells::LogOdds;
use crate::grid::cells::p_occupied_table;
use crate::grid::tiles::Tile;
use crate::information::OBSERVED_TOLERANCE;

/// Whether this processor runs [`weigh_vbmi`].
static AVAILABLE: LazyLock<bool> = LazyLock::new(|| {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512dq")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("avx512vbmi")
        && is_x86_feature_detected!("avx512vbmi2")
        && is_x86_feature_detected!("bmi2")
        && is_x86_feature_detected!("popcnt")
        && is_x86_feature_detected!("fma")
});

/// Byte `j` of every entry of the probability table, `PLANES[j][value as u8]`.
static PLANES: LazyLock<[[u8; 256]; 4]> = LazyLock::new(|| {
    let mut planes = [[0u8; 256]; 4];
    for (v, p) in p_occupied_table().iter().enumerate() {
        for (plane, byte) in planes.iter_mut().zip(p.to_le_bytes()) {
            plane[v] = byte;
        }
    }
    planes
});

/// Whether [`weigh`] runs here.
pub(super) fn available() -> bool {
    *AVAILABLE
}

/// Weighs an index's tiles into `found` as [`super::kernel`]'s portable build does, if
/// the processor has the instructions; `false` (nothing done) otherwise.
pub(super) fn weigh(
    reference: &Tile,
    others: &[(&Tile, f64)],
    weights: Weights,
    found: &mut Found,
) -> bool {
    if !*AVAILABLE {
        return false;
    }
    // SAFETY: every feature `weigh_vbmi` enables was detected on this processor.
    unsafe { weigh_vbmi(reference, others, weights, found) };
    true
}

/// The probabilities of 64 cells' values, as four vectors of 16 `f32` in [`PERM`]
/// order.
///
/// # Safety
/// The processor must have the features [`weigh_vbmi`] enables (its only caller).
#[inline(always)]
unsafe fn lookup(values: __m512i, planes: &[[__m512i; 4]; 4]) -> [__m512; 4] {
    // SAFETY: the caller guarantees the features (see # Safety).
    unsafe {
        let high = _mm512_movepi8_mask(values);
        let b: [__m512i; 4] = std::array::from_fn(|j| {
            let t = &planes[j];
            _mm512_mask_blend_epi8(
                high,
                _mm512_permutex2var_epi8(t[0], values, t[1]),
                _mm512_permutex2var_epi8(t[2], values, t[3]),
            )
        });
        let low01 = _mm512_unpacklo_epi8(b[0], b[1]);
        let high01 = _mm512_unpackhi_epi8(b[0], b[1]);
        let low23 = _mm512_unpacklo_epi8(b[2], b[3]);
        let high23 = _mm512_unpackhi_epi8(b[2], b[3]);
        [
            _mm512_castsi512_ps(_mm512_unpacklo_epi16(low01, low23)),
            _mm512_castsi512_ps(_mm512_unpackhi_epi16(low01, low23)),
            _mm512_castsi512_ps(_mm512_unpacklo_epi16(high01, high23)),
            _mm512_castsi512_ps(_mm512_unpackhi_epi16(high01, high23)),
        ]
    }
}

/// The lower and upper eight lanes of `v`, as `f64`.
///
/// # Safety
/// The processor must have the features [`weigh_vbmi`] enables (its only caller).
#[inline(always)]
unsafe fn widen(v: __m512) -> (__m512d, __m512d) {
    // SAFETY: the caller guarantees the features (see # Safety).
    unsafe {
        let low = _mm512_cvtps_pd(_mm512_castps512_ps256(v));
        let high = _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(
            _mm512_castps_pd(v),
        )));
        (low, high)
    }
}

/// Bits of a row mask (bit = column) for the 16 cells of [`PERM`] positions
/// `16q..16q + 16`, in position order.
const QUARTER_COLUMNS: [u64; 4] = [
    0x000F_000F_000F_000F,
    0x00F0_00F0_00F0_00F0,
    0x0F00_0F00_0F00_0F00,
    0xF000_F000_F000_F000,
];

/// The expected values of the 16 cells of [`PERM`] positions `16q..16q + 16`, as the
/// module docs of [`super::kernel`] define them: `(fma(W_on_r, p(r), sums) + ½(1 − S))`
/// rounded to `f32`.
///
/// # Safety
/// The processor must have the features [`weigh_vbmi`] enables (its only caller).
#[inline(always)]
unsafe fn expected_quarter(
    sums: &[__m512d; 8],
    q: usize,
    on_reference: __m512d,
    reference_p: __m512,
    half_missing: __m512d,
) -> __m512 {
    // SAFETY: the caller guarantees the features (see # Safety).
    unsafe {
        let (low, high) = widen(reference_p);
        let p_low = _mm512_add_pd(
            _mm512_fmadd_pd(on_reference, low, sums[2 * q]),
            half_missing,
        );
        let p_high = _mm512_add_pd(
            _mm512_fmadd_pd(on_reference, high, sums[2 * q + 1]),
            half_missing,
        );
        _mm512_castpd_ps(_mm512_insertf64x4::<1>(
            _mm512_castps_pd(_mm512_castps256_ps512(_mm512_cvtpd_ps(p_low))),
            _mm256_castps_pd(_mm512_cvtpd_ps(p_high)),
        ))
    }
}

/// The figures of one row from its sums (`Σ W_g p` over the tiles whose row differs,
/// 64 cells in [`PERM`] order as eight vectors), into `found`.
///
/// # Safety
/// The processor must have the features [`weigh_vbmi`] enables (its only caller).
#[inline(always)]
unsafe fn finish_row(
    reference_row: &[LogOdds; ROW],
    sums: [__m512d; 8],
    on_reference: f64,
    pure_mask: u64,
    half_missing: __m512d,
    planes: &[[__m512i; 4]; 4],
    found: &mut Found,
) {
    // SAFETY: the caller guarantees the features (see # Safety); the stores are
    // bounded as stated at each.
    unsafe {
        if pure_mask == u64::MAX {
            found.add_pure_row(reference_row);
            return;
        }
        let values = _mm512_loadu_si512(reference_row.as_ptr().cast());
        // At most 64 of the 4 096 cells are stored from `pure_len`, which counts the
        // pure cells of the rows before this one.
        _mm512_mask_compressstoreu_epi8(
            found.pure[found.pure_len..].as_mut_ptr(),
            pure_mask,
            values,
        );
        found.pure_len += pure_mask.count_ones() as usize;
        let weighed = !pure_mask;
        found.weighed += weighed.count_ones() as u64;
        let half = _mm512_set1_ps(0.5);
        let tolerance = _mm512_set1_ps(OBSERVED_TOLERANCE);
        let reference_p = lookup(values, planes);
        let w = _mm512_set1_pd(on_reference);
        // Spelled out, not `array::from_fn`: its closure does not inherit the target
        // features, so the intrinsics inside were calls.
        let expected = [
            expected_quarter(&sums, 0, w, reference_p[0], half_missing),
            expected_quarter(&sums, 1, w, reference_p[1], half_missing),
            expected_quarter(&sums, 2, w, reference_p[2], half_missing),
            expected_quarter(&sums, 3, w, reference_p[3], half_missing),
        ];
        for (q, (&r, &p)) in reference_p.iter().zip(&expected).enumerate() {
            let lanes = _pext_u64(weighed, QUARTER_COLUMNS[q]) as u16;
            let distance = _mm512_abs_ps(_mm512_sub_ps(p, half));
            let observed = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(distance, tolerance) & lanes;
            let exact = _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(p, r) & observed;
            let pending = observed & !exact;
            // At most 16 of the 4 096 cells are stored from `pending_len`, which
            // counts the cells stored before.
            _mm512_mask_compressstoreu_ps(
                found.pending[found.pending_len..].as_mut_ptr(),
                pending,
                p,
            );
            found.pending_len += pending.count_ones() as usize;
            found.unobserved += (lanes & !observed).count_ones() as u64;
            let mut exact = exact;
            while exact != 0 {
                let column = PERM[16 * q + exact.trailing_zeros() as usize] as usize;
                found.exact[reference_row[column] as u8 as usize] += 1;
                exact &= exact - 1;
            }
        }
    }
}

/// `fma(w, p, sums)` for the 64 probabilities `p` of a row (four `f32` vectors).
///
/// # Safety
/// The processor must have the features [`weigh_vbmi`] enables (its only caller).
#[inline(always)]
unsafe fn add_row(sums: &mut [__m512d; 8], w: __m512d, p: &[__m512; 4]) {
    // SAFETY: the caller guarantees the features (see # Safety). (A loop: spelled out,
    // the sums stayed in registers and yet cost 1.03–1.06 times the CPU.)
    unsafe {
        for (q, &p) in p.iter().enumerate() {
            let (low, high) = widen(p);
            sums[2 * q] = _mm512_fmadd_pd(w, low, sums[2 * q]);
            sums[2 * q + 1] = _mm512_fmadd_pd(w, high, sums[2 * q + 1]);
        }
    }
}

/// Row by row, each row's sums held in registers while every distinct tile's row is
/// added to them (0.95 of the CPU of sums kept in memory for blocks of rows, tile by
/// tile, on intel and on fr-clinic, first 800 updates).
///
/// # Safety
/// The processor must have every feature enabled here.
#[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl,avx512vbmi,avx512vbmi2")]
#[target_feature(enable = "bmi2,popcnt,fma,avx2")]
unsafe fn weigh_vbmi(
    reference: &Tile,
    others: &[(&Tile, f64)],
    weights: Weights,
    found: &mut Found,
) {
    let planes: [[__m512i; 4]; 4] = std::array::from_fn(|j| {
        // SAFETY: each plane is 256 bytes, read as four 64-byte vectors.
        std::array::from_fn(|k| unsafe { _mm512_loadu_si512(PLANES[j][64 * k..].as_ptr().cast()) })
    });
    let (reference_rows, _) = reference.cells().as_chunks::<ROW>();
    let half_missing = _mm512_set1_pd(weights.half_missing());
    let load = |row: &[LogOdds; ROW]| -> __m512i {
        // SAFETY: a row is 64 bytes.
        unsafe { _mm512_loadu_si512(row.as_ptr().cast()) }
    };
    for (row, reference_row) in reference_rows.iter().enumerate() {
        prefetch_rows_ahead(reference, row);
        let r = load(reference_row);
        let mut sums = [_mm512_setzero_pd(); 8];
        let mut on_reference = weights.reference;
        let mut pure = u64::MAX;
        for &(tile, weight) in others {
            let (tile_rows, _) = tile.cells().as_chunks::<ROW>();
            // Every tile is read row by row alongside the others: too many short
            // streams for the hardware to prefetch (without this: 1.39 times the
            // measures' CPU on intel and on fr-clinic, first 800 updates).
            prefetch_rows_ahead(tile, row);
            let cells = load(&tile_rows[row]);
            let equal = _mm512_cmpeq_epi8_mask(cells, r);
            pure &= equal;
            if equal == u64::MAX {
                on_reference += weight;
                continue;
            }
            // SAFETY: this function's features are the helpers' (# Safety).
            unsafe { add_row(&mut sums, _mm512_set1_pd(weight), &lookup(cells, &planes)) };
        }
        // SAFETY: as above.
        unsafe {
            finish_row(
                reference_row,
                sums,
                on_reference,
                pure,
                half_missing,
                &planes,
                found,
            )
        };
    }
}

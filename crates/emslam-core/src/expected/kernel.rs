//! The expected map over one lattice index: the cells of the distinct tiles held there,
//! weighed row by row, measured as they are computed.
//!
//! [`expected_tile`] is the one definition of every figure the pass gives. Each cell's
//! expected value is
//!
//! ```text
//! EM(c) = W_on_r(row) · p(r_c) + Σ_g W_g · p(t_g,c) + ½ (1 − S)
//! ```
//!
//! with `r` the first distinct tile (the reference), `S` the summed weight of every
//! tile held at the index (particles lacking one contribute ½ each: the last term),
//! `W_on_r(row)` the reference's weight plus that of every tile whose row equals the
//! reference's, and the sum over the tiles whose row differs, one fused multiply-add
//! per tile in group order (`acc = fma(W_g, p, acc)` from 0, then
//! `fma(W_on_r, p(r_c), acc) + ½(1 − S)`), rounded to `f32` like the stored map. A cell
//! where every tile holds the reference's value (a "pure" cell) is instead
//! `(S · p(v) + ½(1 − S)) as f32`, the value a tile held alone gives, so such cells are
//! only counted by value and each value is measured once.
//!
//! Three builds compute it ([`Build`]): [`super::avx512`], 64 cells per instruction
//! where the processor has AVX-512 VBMI (the table look-ups as byte permutes),
//! [`super::avx2`], eight cells per instruction where it has AVX2 and FMA, and the
//! portable loop here, which also fills a stored map. Their arithmetic is the same
//! exactly rounded IEEE operations in the same order for every cell, the cells left to
//! the vectorised logarithm are handed over in the same order ([`PERM`]), and the
//! counts are order-free integers, so all three give the same bits.

use std::sync::LazyLock;

use crate::entropy::entropy_sum_bits;
use crate::grid::cells::LogOdds;
use crate::grid::cells::p_occupied_table;
use crate::grid::tiles::{TILE_CELLS, TILE_SIDE, Tile};
use crate::information::{
    CellSums, EntropyMemo, OBSERVED_TOLERANCE, entropy_table_bits, histogram,
};
use crate::prefetch::{prefetch, prefetch_l2};

/// Cells in a row of a tile.
pub(super) const ROW: usize = TILE_SIDE as usize;

/// The order in which a row's cells that need a logarithm are handed to it: position
/// `i` holds column `PERM[i]`. It is the order in which the vector build's byte-plane
/// look-up leaves the cells (interleaving bytes, then words, within each 128-bit
/// lane), so that build can store them without shuffling them back.
pub(super) const PERM: [u8; ROW] = {
    let mut perm = [0u8; ROW];
    let mut i = 0;
    while i < ROW {
        let (q, j) = (i / 16, i % 16);
        perm[i] = (16 * (j / 4) + 4 * q + j % 4) as u8;
        i += 1;
    }
    perm
};

/// What [`expected_tile`] adds up for one tile index.
pub(super) struct TileOutcome {
    /// Sums over the expected map's cells of this tile.
    pub em: CellSums,
    /// `Σ_g W_g I(tile_g)`, bits.
    pub particle_information_bits: f64,
    /// Whether the figures are a tile's remembered ones (no cell was read).
    pub summarized: bool,
    /// Cells weighed one by one ([`super::ExpectedMapStats::weighed_cells`]).
    pub weighed_cells: u64,
}

/// Working memory of [`expected_tile`], one per rayon task, reused from tile to tile
/// so that no tile index pays for allocating it.
pub(super) struct Scratch {
    memo: EntropyMemo,
    /// Bits of the last total weight `S` found to leave the probability table as it
    /// is ([`table_is_exact`]). Tiles held by every particle all carry the same total.
    exact_total: Option<u64>,
    /// The weighing's results, filled from the front.
    pub(super) found: Found,
    /// The tiles' information sums with their summed weights.
    by_information: Vec<(f64, f64)>,
    /// Working memory of the AVX2 build: per tile other than the reference, the
    /// mask of the current row's cells equal to the reference's.
    equal: Vec<u64>,
}

/// What the weighing of one tile index leaves for [`expected_tile`] to measure.
pub(super) struct Found {
    /// Values of the pure cells, to be counted by value.
    pub pure: Box<[LogOdds; TILE_CELLS]>,
    pub pure_len: usize,
    /// Pure cells of rows holding one value throughout (empty space, unknown
    /// space), counted by that value without being copied out: counting the others
    /// one by one was most of the figures' cost on intel.
    pub uniform: Box<[u32; 256]>,
    /// Expected values of the other observed cells whose entropy is not in the table,
    /// in row order and within a row in [`PERM`] order.
    pub pending: Box<[f32; TILE_CELLS]>,
    pub pending_len: usize,
    /// Cells (not pure) whose expected value is exactly their reference value's table
    /// probability, by that value.
    pub exact: Box<[u32; 256]>,
    /// Cells (not pure) within [`OBSERVED_TOLERANCE`] of ½.
    pub unobserved: u64,
    /// Cells that are not pure.
    pub weighed: u64,
}

impl Scratch {
    pub(super) fn new() -> Self {
        Scratch {
            memo: EntropyMemo::new(),
            exact_total: None,
            by_information: Vec::new(),
            found: Found {
                pure: Box::new([0; TILE_CELLS]),
                pure_len: 0,
                uniform: Box::new([0; 256]),
                pending: Box::new([0.0; TILE_CELLS]),
                pending_len: 0,
                exact: Box::new([0; 256]),
                unobserved: 0,
                weighed: 0,
            },
            equal: Vec::new(),
        }
    }

    /// Whether a tile held with total weight `total` by all the particles at its index
    /// is, cell for cell, its own expected map.
    fn is_exact(&mut self, total: f64) -> bool {
        if self.exact_total == Some(total.to_bits()) {
            return true;
        }
        let exact = table_is_exact(total);
        if exact {
            self.exact_total = Some(total.to_bits());
        }
        exact
    }
}

impl Found {
    /// Counts a row of pure cells by value.
    #[inline(always)]
    pub(super) fn add_pure_row(&mut self, values: &[LogOdds; ROW]) {
        if values.iter().all(|&v| v == values[0]) {
            self.uniform[values[0] as u8 as usize] += ROW as u32;
        } else {
            self.pure[self.pure_len..self.pure_len + ROW].copy_from_slice(values);
            self.pure_len += ROW;
        }
    }

    fn clear(&mut self) {
        self.pure_len = 0;
        self.uniform.fill(0);
        self.pending_len = 0;
        self.exact.fill(0);
        self.unobserved = 0;
        self.weighed = 0;
    }
}

/// How many rows ahead of the one weighed the vector builds ask for each tile's row,
/// into the first-level cache (AVX-512 build: 4 measured 1.03 times the CPU of 2 on
/// fr-clinic, 8 1.1 times; AVX2 build: 4 no different from 2 on intel)...
const AHEAD: usize = 2;
/// ... and into the second-level cache as well (0.975 of the CPU without, fr-clinic;
/// no change on intel).
const AHEAD_L2: usize = 8;

/// Asks for `tile`'s row [`AHEAD`] rows after `row` into the first-level cache (just
/// past the last row, for the line of the tile's information sum instead, which
/// [`measure`] reads once the index is weighed: that load was two thirds of that
/// step's samples on fr-clinic), and its row [`AHEAD_L2`] rows after into the second.
#[inline(always)]
pub(super) fn prefetch_rows_ahead(tile: &Tile, row: usize) {
    let (rows, _) = tile.cells().as_chunks::<ROW>();
    match rows.get(row + AHEAD) {
        Some(ahead) => prefetch(ahead),
        None if row + AHEAD == rows.len() => prefetch(tile.information_sum()),
        None => {}
    }
    if let Some(ahead) = rows.get(row + AHEAD_L2) {
        prefetch_l2(ahead);
    }
}

/// Asks for the first rows of an index's tiles, to be weighed next by `build` if it
/// is a vector build (the portable one, the reference, asks for nothing).
pub(super) fn prefetch_start(groups: &[(&Tile, f64)], build: Build) {
    if build == Build::Portable {
        return;
    }
    for &(tile, _) in groups {
        let (rows, _) = tile.cells().as_chunks::<ROW>();
        rows[..2].iter().for_each(prefetch);
    }
}

/// The builds of the weighing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Build {
    /// [`weigh_portable`], any processor.
    Portable,
    /// [`super::avx2`].
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// [`super::avx512`].
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Build {
    /// The fastest build this processor runs.
    fn fastest() -> Build {
        *Build::available().last().unwrap_or(&Build::Portable)
    }

    /// Every build this processor runs, the portable one first and the fastest last.
    pub(super) fn available() -> Vec<Build> {
        let mut builds = vec![Build::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if super::avx2::available() {
                builds.push(Build::Avx2);
            }
            if super::avx512::available() {
                builds.push(Build::Avx512);
            }
        }
        builds
    }

    /// The name [`super::kernel_build`] gives it, and `EMSLAM_KERNEL` takes.
    pub(super) fn name(self) -> &'static str {
        match self {
            Build::Portable => "portable",
            #[cfg(target_arch = "x86_64")]
            Build::Avx2 => "avx2",
            #[cfg(target_arch = "x86_64")]
            Build::Avx512 => "avx512-vbmi",
        }
    }

    /// The build asked for by `name` if this processor runs it, else the fastest.
    pub(super) fn select(name: Option<&str>) -> Build {
        Build::available()
            .into_iter()
            .find(|b| Some(b.name()) == name)
            .unwrap_or_else(Build::fastest)
    }

    /// The build the pass runs: the fastest, unless the environment variable
    /// `EMSLAM_KERNEL` names another this processor runs (read once).
    pub(super) fn chosen() -> Build {
        static CHOSEN: LazyLock<Build> =
            LazyLock::new(|| Build::select(std::env::var("EMSLAM_KERNEL").ok().as_deref()));
        *CHOSEN
    }
}

/// The weights an index's tiles are weighed with.
#[derive(Clone, Copy)]
pub(super) struct Weights {
    /// The reference's own weight, where every row's `W_on_r` starts.
    pub reference: f64,
    /// `S`, the summed weight of every tile held at the index.
    pub total: f64,
}

impl Weights {
    /// `½ (1 − S)`: the particles that hold no tile here.
    pub(super) fn half_missing(self) -> f64 {
        half_missing(self.total)
    }
}

/// `½ (1 − S)` for a total weight `S`.
fn half_missing(total: f64) -> f64 {
    0.5 * (1.0 - total)
}

/// The expected value of a pure cell holding `value`, at total weight `total`.
#[inline(always)]
pub(super) fn pure_value(total: f64, value: LogOdds) -> f32 {
    (total * p_occupied_table()[value as u8 as usize] as f64 + half_missing(total)) as f32
}

/// Whether the expected value of a pure cell is its table probability for every
/// value, at total weight `total`. True when `S` is 1 to rounding (normalised weights
/// summed in any order), which is when the cached figures of a tile are those of its
/// expected map.
fn table_is_exact(total: f64) -> bool {
    let p_table = p_occupied_table();
    (0..=255u8).all(|v| pure_value(total, v as LogOdds) == p_table[v as usize])
}

/// The expected map over one tile index (the distinct tiles found there, each with the
/// summed weight of its holders, in group order), measured as it is computed and, if
/// `out` is given, stored there, with the weighing of `build` (which the processor
/// must run), or the portable one where a stored map is to be filled.
///
/// Its cost follows how much the tiles disagree, not the tile's size:
///
/// * An index held through one tile by every weighted particle is its own expected
///   map (checked by [`table_is_exact`]), so its figures, and its share of
///   `Σ_g W_g I(tile_g)`, are that tile's remembered ones ([`Tile::summary`]): no
///   cell is read.
/// * Otherwise each tile's rows are compared with the reference's (64 cells at once);
///   a row equal to the reference's only adds its weight to that row's `W_on_r`, the
///   others are weighed cell by cell. Pure cells are counted by value; the rest are
///   measured one by one, their entropy by table where their value is a table
///   probability, by one vectorised pass ([`entropy_sum_bits`]) otherwise.
///
/// Every term is added in a fixed order (tiles in group order, values in value order,
/// the pending cells in the order of [`Found::pending`]), so the result does not
/// depend on who runs it or on the build.
pub(super) fn expected_tile(
    build: Build,
    groups: &[(&Tile, f64)],
    out: Option<&mut [f32; TILE_CELLS]>,
    scratch: &mut Scratch,
) -> TileOutcome {
    let p_table = p_occupied_table();
    let Some((&(reference, reference_weight), others)) = groups.split_first() else {
        if let Some(o) = out {
            o.fill(0.5);
        }
        return TileOutcome {
            em: CellSums {
                entropy_bits: TILE_CELLS as f64,
                cells: TILE_CELLS as u64,
                ..CellSums::default()
            },
            particle_information_bits: 0.0,
            summarized: false,
            weighed_cells: 0,
        };
    };
    // In group order; a row's `W_on_r` where every tile equals the reference is
    // summed in the same order, so it is bitwise this total.
    let total = groups.iter().fold(0.0, |sum, &(_, weight)| sum + weight);
    if others.is_empty() && scratch.is_exact(total) {
        if let Some(o) = out {
            for (p, &v) in o.iter_mut().zip(reference.cells()) {
                *p = p_table[v as u8 as usize];
            }
        }
        return TileOutcome {
            em: reference.summary().into(),
            particle_information_bits: weighted_information_bits(
                groups,
                &mut scratch.by_information,
            ),
            summarized: true,
            weighed_cells: 0,
        };
    }
    let weights = Weights {
        reference: reference_weight,
        total,
    };
    let found = &mut scratch.found;
    found.clear();
    // The vector builds measure; a stored map is filled by the portable one.
    #[cfg(target_arch = "x86_64")]
    if out.is_none() {
        let weighed = match build {
            Build::Avx512 => super::avx512::weigh(reference, others, weights, found),
            Build::Avx2 => {
                super::avx2::weigh(reference, others, weights, found, &mut scratch.equal)
            }
            Build::Portable => false,
        };
        if weighed {
            return measure(groups, total, scratch);
        }
    }
    // Elsewhere only the portable build exists.
    #[cfg(not(target_arch = "x86_64"))]
    let _ = build;
    weigh_dispatched(reference.cells(), others, weights, found, out);
    measure(groups, total, scratch)
}

/// The portable weighing, compiled for AVX2 and FMA where the processor has them
/// (`mul_add` is one instruction there, a library call otherwise; the same bits).
fn weigh_dispatched(
    reference: &[LogOdds; TILE_CELLS],
    others: &[(&Tile, f64)],
    weights: Weights,
    found: &mut Found,
    out: Option<&mut [f32; TILE_CELLS]>,
) {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        struct Weigh<'a, 'b>(
            &'a [LogOdds; TILE_CELLS],
            &'a [(&'b Tile, f64)],
            Weights,
            &'a mut Found,
            Option<&'a mut [f32; TILE_CELLS]>,
        );
        impl pulp::NullaryFnOnce for Weigh<'_, '_> {
            type Output = ();
            #[inline(always)]
            fn call(self) {
                weigh_portable(self.0, self.1, self.2, self.3, self.4);
            }
        }
        return simd.vectorize(Weigh(reference, others, weights, found, out));
    }
    weigh_portable(reference, others, weights, found, out);
}

/// Bit `c` set where `cells[c] == reference[c]`.
#[inline(always)]
fn equal_mask(cells: &[LogOdds; ROW], reference: &[LogOdds; ROW]) -> u64 {
    cells
        .iter()
        .zip(reference)
        .enumerate()
        .fold(0u64, |mask, (c, (a, b))| mask | (((a == b) as u64) << c))
}

/// Weighs an index's rows (the module docs' definition), leaving in `found` what
/// [`measure`] needs, and the cell values in `out` if given.
#[inline(always)]
fn weigh_portable(
    reference: &[LogOdds; TILE_CELLS],
    others: &[(&Tile, f64)],
    weights: Weights,
    found: &mut Found,
    mut out: Option<&mut [f32; TILE_CELLS]>,
) {
    let p_table = p_occupied_table();
    let (total, half_missing) = (weights.total, weights.half_missing());
    let (reference_rows, _) = reference.as_chunks::<ROW>();
    for (row, reference_row) in reference_rows.iter().enumerate() {
        let mut sums = [0.0f64; ROW];
        let mut on_reference = weights.reference;
        let mut pure = u64::MAX;
        for &(tile, weight) in others {
            let cells = &tile.cells().as_chunks::<ROW>().0[row];
            let equal = equal_mask(cells, reference_row);
            pure &= equal;
            if equal == u64::MAX {
                on_reference += weight;
                continue;
            }
            for (s, &v) in sums.iter_mut().zip(cells) {
                *s = weight.mul_add(p_table[v as u8 as usize] as f64, *s);
            }
        }
        let mut out_row = out
            .as_deref_mut()
            .map(|o| &mut o.as_chunks_mut::<ROW>().0[row]);
        if pure == u64::MAX {
            found.add_pure_row(reference_row);
            if let Some(o) = out_row {
                for (p, &v) in o.iter_mut().zip(reference_row) {
                    *p = pure_value(total, v);
                }
            }
            continue;
        }
        for &column in &PERM {
            let c = column as usize;
            let v = reference_row[c];
            if pure >> c & 1 == 1 {
                found.pure[found.pure_len] = v;
                found.pure_len += 1;
                if let Some(o) = out_row.as_deref_mut() {
                    o[c] = pure_value(total, v);
                }
                continue;
            }
            found.weighed += 1;
            let reference_p = p_table[v as u8 as usize];
            let p = (on_reference.mul_add(reference_p as f64, sums[c]) + half_missing) as f32;
            if let Some(o) = out_row.as_deref_mut() {
                o[c] = p;
            }
            if (p - 0.5).abs() > OBSERVED_TOLERANCE {
                if p == reference_p {
                    found.exact[v as u8 as usize] += 1;
                } else {
                    found.pending[found.pending_len] = p;
                    found.pending_len += 1;
                }
            } else {
                found.unobserved += 1;
            }
        }
    }
}

/// The figures of an index from its weighing: pure cells by value, table-exact cells by
/// value, the others through one vectorised pass of logarithms.
fn measure(groups: &[(&Tile, f64)], total: f64, scratch: &mut Scratch) -> TileOutcome {
    let p_table = p_occupied_table();
    let entropy = entropy_table_bits();
    let found = &scratch.found;
    let memo = &mut scratch.memo;
    let mut counts = [[0u32; 256]; 4];
    histogram(&found.pure[..found.pure_len], &mut counts);
    let mut em = CellSums::default();
    for value in 0..256 {
        let n = counts[0][value]
            + counts[1][value]
            + counts[2][value]
            + counts[3][value]
            + found.uniform[value];
        if n == 0 {
            continue;
        }
        let p = pure_value(total, value as u8 as LogOdds);
        if (p - 0.5).abs() > OBSERVED_TOLERANCE {
            let h = if p == p_table[value] {
                entropy[value]
            } else {
                memo.entropy_bits(p)
            };
            em.entropy_bits += n as f64 * h;
            em.information_bits += n as f64 * (1.0 - h);
            em.observed_cells += n as u64;
        } else {
            em.entropy_bits += n as f64;
        }
    }
    for (value, &n) in found.exact.iter().enumerate() {
        if n > 0 {
            let h = entropy[value];
            em.entropy_bits += n as f64 * h;
            em.information_bits += n as f64 * (1.0 - h);
            em.observed_cells += n as u64;
        }
    }
    let pending = &found.pending[..found.pending_len];
    let logged = entropy_sum_bits(pending);
    em.entropy_bits += logged + found.unobserved as f64;
    em.information_bits += pending.len() as f64 - logged;
    em.observed_cells += pending.len() as u64;
    em.cells = TILE_CELLS as u64;
    TileOutcome {
        em,
        // Each tile's information sum sits in the line just after its cells, which the
        // vector weighing asked for as it passed the last rows.
        particle_information_bits: weighted_information_bits(groups, &mut scratch.by_information),
        summarized: false,
        weighed_cells: found.weighed,
    }
}

/// `Σ_g W_g I(tile_g)` from the tiles' own information sums
/// ([`Tile::information_bits`], kept by their writes as exact integers, so a tile
/// rewritten at every step costs nothing to ask). The weights of tiles with the same
/// sum are added first (in group order), so tiles holding the same cells give
/// bitwise what one tile holding them with the summed weight gives.
fn weighted_information_bits(groups: &[(&Tile, f64)], by_information: &mut Vec<(f64, f64)>) -> f64 {
    by_information.clear();
    for &(tile, weight) in groups {
        let information = tile.information_bits();
        match by_information
            .iter_mut()
            .find(|(i, _)| i.to_bits() == information.to_bits())
        {
            Some((_, w)) => *w += weight,
            None => by_information.push((information, weight)),
        }
    }
    by_information.iter().fold(0.0, |sum, &(i, w)| sum + w * i)
}

/// [`expected_tile`] through the weighing of `build` (which the processor must run),
/// the portable one filling a stored map: what the tests compare the builds with.
#[cfg(test)]
pub(super) fn expected_tile_by(
    build: Build,
    groups: &[(&Tile, f64)],
    scratch: &mut Scratch,
) -> TileOutcome {
    if build == Build::Portable {
        let mut out = Box::new([0.0f32; TILE_CELLS]);
        return expected_tile(build, groups, Some(&mut out), scratch);
    }
    expected_tile(build, groups, None, scratch)
}

//! Information measures of occupancy grids: entropy `H` (eqs. 7–8 of Blanco et al.
//! 2008), information `I` (eq. 9) and mean information `MI` (eq. 10).
//!
//! Every cell is a Bernoulli variable with entropy `H(p) = −p log₂ p − (1−p) log₂(1−p)`
//! bits; its information is `1 − H(p)`: 0 for an unobserved cell (p = 0.5), 1 bit for a
//! certain one. The three figures of a map answer different questions:
//!
//! * `H` sums the entropy of the cells of a *region*. It depends on which region you
//!   pick: every unobserved cell adds its full bit, so the same map has a different
//!   entropy in a bigger rectangle, or at a finer resolution. That is the drawback the
//!   paper points out, and why [`EntropyRegion`] must be stated explicitly.
//! * `I = Σ (1 − H)` and `MI = I / N_obs` do not depend on the region: unobserved cells
//!   add nothing to `I` nor to `N_obs`. Both are always computed over the whole map.
//!   `MI` divides a sum over *observed* cells by the number of observed cells (MRPT's
//!   `mean_H` divides an all-cells sum by the observed count, which is meaningless).
//!
//! The same code measures two kinds of maps: particle grids ([`OccupancyGrid`], `i8`
//! log-odds cells) via [`grid_information`], and expected maps (`f32` probabilities,
//! [`crate::expected::ExpectedMap::information`]). Both go through one generic routine
//! over tiles; only the per-tile kernel differs. For `i8` tiles the kernel counts the
//! 256 possible values (a histogram) and combines the counts with a 256-entry entropy
//! table, so no logarithm is evaluated per cell.
//!
//! Results are deterministic: each tile is summed by one thread in a fixed order and
//! tiles are combined sequentially in the order the map lists them, so the bits of the
//! result do not depend on the number of threads.

use std::ops::Range;
use std::sync::LazyLock;

use rayon::prelude::*;

use crate::OccupancyGrid;
use crate::grid::CellRect;
use crate::grid::cells::{LogOdds, p_occupied_table};
use crate::grid::tiles::{TILE_CELLS, TILE_SIDE, Tile, TileIndex, TileSummary};

/// Entropy of a Bernoulli variable with probability `p`, in bits (eq. 7 with base-2
/// logarithms). Certain values (`p ≤ 0` or `p ≥ 1`) have zero entropy.
///
/// # Example
/// ```
/// use emslam_core::information::binary_entropy_bits;
/// assert_eq!(binary_entropy_bits(0.5), 1.0);
/// assert_eq!(binary_entropy_bits(1.0), 0.0);
/// assert!((binary_entropy_bits(0.9) - 0.469).abs() < 1e-3);
/// ```
#[inline]
pub fn binary_entropy_bits(p: f64) -> f64 {
    if p <= 0.0 || p >= 1.0 {
        return 0.0;
    }
    let q = 1.0 - p;
    -(p * p.log2() + q * q.log2())
}

/// Entropy in bits of every `i8` cell value, index = `value as u8`. Computed from the
/// crate's probability table so that a grid and an expected map built from that grid
/// alone measure the same.
static ENTROPY_BITS: LazyLock<[f64; 256]> = LazyLock::new(|| {
    let p = p_occupied_table();
    let mut table = [0.0f64; 256];
    for (slot, &p) in table.iter_mut().zip(p.iter()) {
        *slot = binary_entropy_bits(p as f64);
    }
    // The unknown value must weigh exactly one bit (and zero information), whatever
    // the rounding of the probability table.
    table[0] = 1.0;
    table
});

/// Entropy of one grid cell, bits.
#[inline]
pub fn cell_entropy_bits(value: LogOdds) -> f64 {
    ENTROPY_BITS[value as u8 as usize]
}

/// The whole cell-entropy table (bits, index = `value as u8`), for hot loops.
pub fn entropy_table_bits() -> &'static [f64; 256] {
    &ENTROPY_BITS
}

/// An expected-map cell counts as observed when its probability differs from 0.5 by
/// more than this. A weighted sum of `f32` probabilities of unknown cells can land a
/// few ulps away from 0.5, and contradictory particles (p and 1 − p with equal weights)
/// can too; such cells carry less than 3·10⁻¹² bits and are treated as unobserved
/// (entropy 1 bit, information 0), which is what the paper's "p ≠ 0.5" means for
/// exact arithmetic.
pub const OBSERVED_TOLERANCE: f32 = 1e-6;

/// Which cells the entropy `H` is summed over. `I`, `MI` and `N_obs` ignore it.
///
/// The entropy of a map is not a property of the map alone: it grows by one bit for
/// every unobserved cell you decide to include (section 4 of the paper). Say which
/// cells you mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntropyRegion {
    /// Every cell of every allocated tile. Cheap, but which tiles happen to be
    /// allocated is an implementation detail (a cell written and reset allocates its
    /// tile), so compare such figures only between maps built the same way.
    AllocatedTiles,
    /// Every cell of a rectangle (inclusive corners), whether allocated or not;
    /// cells outside the map's tiles count as unknown (1 bit each). An empty rectangle
    /// (`max < min` on an axis) holds no cells.
    Rect(CellRect),
}

/// Every information figure of one map, in the spirit of MRPT's `TEntropyInfo`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridInformation {
    /// Entropy `H` summed over the stated [`EntropyRegion`], bits (eq. 8).
    pub entropy_bits: f64,
    /// Information `I = Σ (1 − H)` over the whole map, bits (eq. 9).
    pub information_bits: f64,
    /// Mean information `MI = I / N_obs`, bits per observed cell, in `[0, 1]`; 0 when
    /// nothing is observed (eq. 10).
    pub mean_information: f64,
    /// `N_obs`: cells whose occupancy probability is not 0.5, over the whole map.
    pub observed_cells: u64,
    /// Area of the observed cells, square metres.
    pub observed_area_m2: f64,
    /// Number of cells `H` was summed over.
    pub region_cells: u64,
}

impl GridInformation {
    /// The entropy in nats, for comparison with Gaussian path entropies (eq. 12).
    pub fn entropy_nats(&self) -> f64 {
        self.entropy_bits * std::f64::consts::LN_2
    }
}

impl CellSums {
    /// The figures of a map whose every cell (and only those) was summed, with `H`
    /// over the same cells.
    pub(crate) fn into_information(self, resolution: f64) -> GridInformation {
        GridInformation {
            entropy_bits: self.entropy_bits,
            information_bits: self.information_bits,
            mean_information: if self.observed_cells > 0 {
                self.information_bits / self.observed_cells as f64
            } else {
                0.0
            },
            observed_cells: self.observed_cells,
            observed_area_m2: self.observed_cells as f64 * resolution * resolution,
            region_cells: self.cells,
        }
    }
}

/// Measures an occupancy grid: `H` over `region`, `I` and `MI` over the whole grid.
///
/// # Example
/// ```
/// use emslam_core::OccupancyGrid;
/// use emslam_core::grid::{CellRect, tiles::CellIndex};
/// use emslam_core::information::{EntropyRegion, grid_information};
/// let mut grid = OccupancyGrid::new(0.1);
/// grid.set_log_odds(CellIndex { x: 0, y: 0 }, 127);
/// let rect = CellRect { min: CellIndex { x: 0, y: 0 }, max: CellIndex { x: 9, y: 9 } };
/// let info = grid_information(&grid, EntropyRegion::Rect(rect));
/// assert_eq!(info.observed_cells, 1);
/// assert_eq!(info.region_cells, 100);
/// assert!(info.mean_information > 0.98 && info.entropy_bits > 99.0);
/// ```
pub fn grid_information(grid: &OccupancyGrid, region: EntropyRegion) -> GridInformation {
    let tiles: Vec<(TileIndex, &Tile)> = grid.tiles().map(|(t, tile)| (t, &**tile)).collect();
    information_over(&tiles, grid.resolution(), region)
}

/// Measures cells given as occupancy probabilities, one per cell (e.g. a map file's
/// pixels as its reader defines them): `H` over all of them, `I`, `MI` and `N_obs`
/// over those whose probability is not exactly 0.5 (eq. 10's observed cells). No
/// value is clamped: a certain cell (0 or 1) carries exactly 1 bit.
///
/// # Example
/// ```
/// use emslam_core::information::probability_information;
/// let info = probability_information(&[0.0, 1.0, 0.5, 0.5], 0.1);
/// assert_eq!((info.information_bits, info.mean_information), (2.0, 1.0));
/// assert_eq!((info.entropy_bits, info.observed_cells, info.region_cells), (2.0, 2, 4));
/// ```
pub fn probability_information(probabilities: &[f64], resolution: f64) -> GridInformation {
    let mut sums = CellSums::default();
    for &p in probabilities {
        let h = binary_entropy_bits(p);
        sums.entropy_bits += h;
        sums.cells += 1;
        if p != 0.5 {
            sums.information_bits += 1.0 - h;
            sums.observed_cells += 1;
        }
    }
    sums.into_information(resolution)
}

/// Entropy of the cells of one grid tile that lie in `region`, bits, and how many
/// cells that is: `(Σ H, cells)`. With [`EntropyRegion::AllocatedTiles`] the whole
/// tile counts.
///
/// This is the per-tile kernel of [`grid_information`], for callers that measure many
/// grids sharing tiles (the particles of a filter) and want to read each distinct
/// tile once; `index` is the tile's lattice index, needed to clip it to a rectangle.
///
/// # Example
/// ```
/// use emslam_core::grid::tiles::{Tile, TileIndex};
/// use emslam_core::information::{EntropyRegion, tile_entropy_bits};
/// let tile = Tile::unknown();
/// let (h, n) = tile_entropy_bits(TileIndex { x: 0, y: 0 }, &tile, EntropyRegion::AllocatedTiles);
/// assert_eq!((h, n), (4096.0, 4096));
/// ```
pub fn tile_entropy_bits(index: TileIndex, tile: &Tile, region: EntropyRegion) -> (f64, u64) {
    let window = match region {
        EntropyRegion::AllocatedTiles => Some(TileWindow::FULL),
        EntropyRegion::Rect(r) => TileWindow::of(index, &r),
    };
    window.map_or((0.0, 0), |w| {
        let s = tile.sums(&w);
        (s.entropy_bits, s.cells)
    })
}

/// Cells of one tile, as offset ranges (columns × rows) inside the tile.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct TileWindow {
    /// Columns, `0..TILE_SIDE` for the whole tile.
    pub columns: Range<usize>,
    /// Rows, `0..TILE_SIDE` for the whole tile.
    pub rows: Range<usize>,
}

impl TileWindow {
    /// The whole tile.
    pub const FULL: TileWindow = TileWindow {
        columns: 0..TILE_SIDE as usize,
        rows: 0..TILE_SIDE as usize,
    };

    fn is_full(&self) -> bool {
        *self == Self::FULL
    }

    /// The part of tile `t` inside `rect`, if any.
    fn of(t: TileIndex, rect: &CellRect) -> Option<TileWindow> {
        let x0 = t.x as i64 * TILE_SIDE as i64;
        let y0 = t.y as i64 * TILE_SIDE as i64;
        let side = TILE_SIDE as i64;
        let cx = (rect.min.x as i64 - x0).max(0)..(rect.max.x as i64 - x0 + 1).min(side);
        let cy = (rect.min.y as i64 - y0).max(0)..(rect.max.y as i64 - y0 + 1).min(side);
        (cx.start < cx.end && cy.start < cy.end).then_some(TileWindow {
            columns: cx.start as usize..cx.end as usize,
            rows: cy.start as usize..cy.end as usize,
        })
    }
}

/// Sums of the per-cell figures over some cells.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct CellSums {
    /// Σ H, bits.
    pub entropy_bits: f64,
    /// Σ (1 − H) over observed cells, bits.
    pub information_bits: f64,
    /// Cells with p ≠ 0.5.
    pub observed_cells: u64,
    /// Cells summed.
    pub cells: u64,
}

impl CellSums {
    pub(crate) fn add(&mut self, other: &CellSums) {
        self.entropy_bits += other.entropy_bits;
        self.information_bits += other.information_bits;
        self.observed_cells += other.observed_cells;
        self.cells += other.cells;
    }
}

/// A tile whose cells can be measured; the one place where grid tiles and
/// expected-map tiles differ.
pub(crate) trait InformationTile: Sync {
    /// Sums over the cells of `window`, in a fixed order.
    fn sums(&self, window: &TileWindow) -> CellSums;
}

/// Counts how many cells take each of the 256 values. Four sub-histograms let
/// consecutive equal values (the common case: runs of free or unknown cells) update
/// different counters instead of waiting on one another.
pub(crate) fn histogram(cells: &[LogOdds], counts: &mut [[u32; 256]; 4]) {
    let mut chunks = cells.chunks_exact(4);
    for c in &mut chunks {
        counts[0][c[0] as u8 as usize] += 1;
        counts[1][c[1] as u8 as usize] += 1;
        counts[2][c[2] as u8 as usize] += 1;
        counts[3][c[3] as u8 as usize] += 1;
    }
    for &v in chunks.remainder() {
        counts[0][v as u8 as usize] += 1;
    }
}

/// The sums over cells counted by value (`counts[k][value as u8]`, the four
/// sub-histograms of [`histogram`]), added in value order.
fn sums_of_counts(counts: &[[u32; 256]; 4]) -> CellSums {
    let table = entropy_table_bits();
    let mut sums = CellSums::default();
    for (value, &h) in table.iter().enumerate() {
        let n = counts[0][value] + counts[1][value] + counts[2][value] + counts[3][value];
        if n == 0 {
            continue;
        }
        sums.entropy_bits += n as f64 * h;
        sums.cells += n as u64;
        if value != 0 {
            sums.information_bits += n as f64 * (1.0 - h);
            sums.observed_cells += n as u64;
        }
    }
    sums
}

/// The [`TileSummary`] of a tile's cells: what [`Tile::summary`] remembers.
pub(crate) fn summarize_cells(cells: &[LogOdds; TILE_CELLS]) -> TileSummary {
    let mut counts = [[0u32; 256]; 4];
    histogram(cells, &mut counts);
    let sums = sums_of_counts(&counts);
    TileSummary {
        entropy_bits: sums.entropy_bits,
        information_bits: sums.information_bits,
        observed_cells: sums.observed_cells as u32,
    }
}

impl From<&TileSummary> for CellSums {
    fn from(s: &TileSummary) -> Self {
        CellSums {
            entropy_bits: s.entropy_bits,
            information_bits: s.information_bits,
            observed_cells: s.observed_cells as u64,
            cells: TILE_CELLS as u64,
        }
    }
}

impl InformationTile for Tile {
    fn sums(&self, window: &TileWindow) -> CellSums {
        if window.is_full() {
            // Remembered by the tile until its next write: a grid that shares most
            // tiles with the one measured before costs little to measure.
            return self.summary().into();
        }
        let mut counts = [[0u32; 256]; 4];
        for row in window.rows.clone() {
            let start = row * TILE_SIDE as usize;
            histogram(
                &self.cells()[start + window.columns.start..start + window.columns.end],
                &mut counts,
            );
        }
        sums_of_counts(&counts)
    }
}

/// A direct-mapped memo of [`binary_entropy_bits`] keyed by the bits of an `f32`.
///
/// Expected-map tiles hold few distinct values (a tile shared by every particle has
/// at most 256, one per cell value), so most cells find their entropy here instead of
/// taking two logarithms. The memo returns exactly what the function would, so results
/// do not depend on it.
pub(crate) struct EntropyMemo {
    keys: [u32; Self::SLOTS],
    values: [f64; Self::SLOTS],
}

impl EntropyMemo {
    const SLOTS: usize = 1024;

    pub(crate) fn new() -> Self {
        // u32::MAX is a NaN pattern, and NaN never reaches the memo (the observed
        // test above it is false for NaN), so it can mark an empty slot.
        EntropyMemo {
            keys: [u32::MAX; Self::SLOTS],
            values: [0.0; Self::SLOTS],
        }
    }

    #[inline]
    pub(crate) fn entropy_bits(&mut self, p: f32) -> f64 {
        let key = p.to_bits();
        let slot = (key.wrapping_mul(0x9E37_79B1) >> (32 - Self::SLOTS.trailing_zeros())) as usize;
        if self.keys[slot] != key {
            self.keys[slot] = key;
            self.values[slot] = binary_entropy_bits(p as f64);
        }
        self.values[slot]
    }
}

impl InformationTile for [f32; TILE_CELLS] {
    fn sums(&self, window: &TileWindow) -> CellSums {
        let mut memo = EntropyMemo::new();
        let mut sums = CellSums::default();
        for row in window.rows.clone() {
            let start = row * TILE_SIDE as usize;
            for &p in &self[start + window.columns.start..start + window.columns.end] {
                if (p - 0.5).abs() > OBSERVED_TOLERANCE {
                    let h = memo.entropy_bits(p);
                    sums.entropy_bits += h;
                    sums.information_bits += 1.0 - h;
                    sums.observed_cells += 1;
                } else {
                    sums.entropy_bits += 1.0;
                }
            }
            sums.cells += window.columns.len() as u64;
        }
        sums
    }
}

/// Number of cells in a rectangle (0 if empty).
fn rect_cells(rect: &CellRect) -> u64 {
    let w = (rect.max.x as i64 - rect.min.x as i64 + 1).max(0) as u64;
    let h = (rect.max.y as i64 - rect.min.y as i64 + 1).max(0) as u64;
    w * h
}

/// The measures of any tiled map. `tiles` are the allocated tiles, in the order their
/// sums are combined; cells outside them are unknown.
pub(crate) fn information_over<T: InformationTile>(
    tiles: &[(TileIndex, &T)],
    resolution: f64,
    region: EntropyRegion,
) -> GridInformation {
    let rect = match region {
        EntropyRegion::AllocatedTiles => None,
        EntropyRegion::Rect(r) => Some(r),
    };
    let per_tile: Vec<(CellSums, CellSums)> = tiles
        .par_iter()
        .map(|(t, tile)| {
            let full = tile.sums(&TileWindow::FULL);
            let in_region = match &rect {
                None => full,
                Some(r) => match TileWindow::of(*t, r) {
                    None => CellSums::default(),
                    Some(w) if w.is_full() => full,
                    Some(w) => tile.sums(&w),
                },
            };
            (full, in_region)
        })
        .collect();
    // Sequential, in tile order: floating-point sums must not depend on how rayon
    // split the work.
    let mut whole = CellSums::default();
    let mut in_region = CellSums::default();
    for (full, part) in &per_tile {
        whole.add(full);
        in_region.add(part);
    }
    let (entropy_bits, region_cells) = match &rect {
        None => (in_region.entropy_bits, in_region.cells),
        Some(r) => {
            // Cells of the rectangle outside every allocated tile are unknown and weigh
            // one bit each; counting them instead of visiting them keeps a huge
            // rectangle around a small map cheap.
            let n = rect_cells(r);
            (in_region.entropy_bits + (n - in_region.cells) as f64, n)
        }
    };
    let mean_information = if whole.observed_cells > 0 {
        whole.information_bits / whole.observed_cells as f64
    } else {
        0.0
    };
    GridInformation {
        entropy_bits,
        information_bits: whole.information_bits,
        mean_information,
        observed_cells: whole.observed_cells,
        observed_area_m2: whole.observed_cells as f64 * resolution * resolution,
        region_cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::tiles::CellIndex;

    #[test]
    fn entropy_table_is_symmetric_and_bounded() {
        for v in -127i8..=127 {
            let h = cell_entropy_bits(v);
            assert!((0.0..=1.0).contains(&h));
            assert!((h - cell_entropy_bits(-v)).abs() < 1e-5);
        }
        assert_eq!(cell_entropy_bits(0), 1.0);
        assert!(cell_entropy_bits(127) < 0.02);
    }

    #[test]
    fn histogram_matches_a_per_cell_sum() {
        let mut tile = Tile::unknown();
        for (i, c) in tile.cells_mut().iter_mut().enumerate() {
            *c = ((i * 37) % 255) as u8 as i8;
        }
        let windows = [
            TileWindow::FULL,
            TileWindow {
                columns: 3..17,
                rows: 5..6,
            },
            TileWindow {
                columns: 0..63,
                rows: 1..64,
            },
        ];
        for w in windows {
            let fast = tile.sums(&w);
            let mut slow = CellSums::default();
            for row in w.rows.clone() {
                for col in w.columns.clone() {
                    let v = tile.cells()[row * 64 + col];
                    slow.entropy_bits += cell_entropy_bits(v);
                    slow.cells += 1;
                    if v != 0 {
                        slow.information_bits += 1.0 - cell_entropy_bits(v);
                        slow.observed_cells += 1;
                    }
                }
            }
            assert_eq!(fast.cells, slow.cells);
            assert_eq!(fast.observed_cells, slow.observed_cells);
            assert!((fast.entropy_bits - slow.entropy_bits).abs() < 1e-9);
            assert!((fast.information_bits - slow.information_bits).abs() < 1e-9);
        }
    }

    #[test]
    fn window_of_a_rect_clips_to_the_tile() {
        let rect = CellRect {
            min: CellIndex { x: -3, y: 10 },
            max: CellIndex { x: 70, y: 10 },
        };
        let w = TileWindow::of(TileIndex { x: -1, y: 0 }, &rect).unwrap();
        assert_eq!(w.columns, 61..64);
        assert_eq!(w.rows, 10..11);
        let w = TileWindow::of(TileIndex { x: 1, y: 0 }, &rect).unwrap();
        assert_eq!(w.columns, 0..7);
        assert!(TileWindow::of(TileIndex { x: 0, y: 1 }, &rect).is_none());
    }

    #[test]
    fn rect_outside_every_tile_is_all_unknown() {
        let mut g = OccupancyGrid::new(0.05);
        g.set_log_odds(CellIndex { x: 0, y: 0 }, 50);
        let far = CellRect {
            min: CellIndex { x: 1000, y: 1000 },
            max: CellIndex { x: 1009, y: 1004 },
        };
        let info = grid_information(&g, EntropyRegion::Rect(far));
        assert_eq!(info.region_cells, 50);
        assert_eq!(info.entropy_bits, 50.0);
        assert_eq!(info.observed_cells, 1);
    }
}

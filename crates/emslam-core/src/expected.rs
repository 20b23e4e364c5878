//! The expected map (EM) of a particle filter, eq. (6) of Blanco et al. (2008), and
//! the measures built on it: EMI = `I(EM)` and EMMI = `MI(EM)`.
//!
//! Each EM cell is the weighted mean of the particles' occupancy *probabilities*,
//! `EM(c) = Σᵢ wᵢ pᵢ(c)`, with a particle that never observed `c` contributing 0.5.
//! (Averaging log-odds instead, as MRPT's "average map" does, turns a free/occupied
//! contradiction into a confident cell, hiding exactly what the EM is for.) Cells
//! where particles disagree come out near 0.5 and carry little information, so the
//! EMMI falls when hypotheses diverge and rises when a loop closure kills the wrong
//! ones.
//!
//! [`expected_map`] is the fast path. Particles of a Rao-Blackwellized filter share
//! most of their tiles (`Arc`, copy-on-write, see [`crate::grid::tiles`]), so it groups
//! the tiles found at each lattice index by `Arc` pointer and reads a tile shared by
//! `k` particles once, with the sum of their weights. It computes
//! `EM(c) = 0.5 + Σ_g W_g (p_g(c) − 0.5)` over the distinct tiles `g` at that index.
//! This is eq. (6) unchanged: the particles lacking the tile ("missing weight"
//! `1 − Σ_g W_g`) contribute `0.5 · (1 − Σ_g W_g)`, which the centred form folds into
//! the leading 0.5, and it makes unknown cells come out as exactly 0.5 rather than a
//! sum of rounded halves.
//!
//! [`expected_map_dense`] is the textbook loop, particles × cells over the bounding
//! rectangle of all maps, kept as the baseline of the benchmark and as a cross-check
//! in tests (both agree to 10⁻⁶).
//!
//! Results are bitwise reproducible whatever the number of rayon threads: each output
//! tile is computed by one thread, summing its distinct tiles in particle order.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::{Arc, LazyLock};

use rayon::prelude::*;

use crate::OccupancyGrid;
use crate::grid::CellRect;
use crate::grid::cells::p_occupied_table;
use crate::grid::tiles::{CellIndex, TILE_CELLS, TILE_SIDE, Tile, TileIndex};
use crate::information::{EntropyRegion, GridInformation, information_over};

/// Why a set of weights cannot be normalised into a probability distribution.
#[derive(Clone, Debug, PartialEq)]
pub enum WeightError {
    /// There are no samples (particles) at all.
    Empty,
    /// The number of weights differs from the number of samples.
    LengthMismatch {
        /// Number of samples.
        samples: usize,
        /// Number of weights.
        weights: usize,
    },
    /// A weight is negative, infinite or NaN.
    Invalid {
        /// Position of the weight.
        index: usize,
        /// Its value.
        weight: f64,
    },
    /// Every weight is zero.
    ZeroTotal,
}

impl fmt::Display for WeightError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WeightError::Empty => write!(f, "no samples to weight"),
            WeightError::LengthMismatch { samples, weights } => {
                write!(f, "{weights} weights given for {samples} samples")
            }
            WeightError::Invalid { index, weight } => {
                write!(
                    f,
                    "weight {index} is {weight}; weights must be finite and ≥ 0"
                )
            }
            WeightError::ZeroTotal => write!(f, "all weights are zero"),
        }
    }
}

impl std::error::Error for WeightError {}

/// Checks `weights` (one per sample, finite, ≥ 0, not all zero) and scales them to sum
/// to 1. Shared by every weighted average over particles in this crate.
///
/// Weights are divided by their maximum before summing, so huge finite weights do not
/// overflow the sum.
pub fn normalized_weights(weights: &[f64], samples: usize) -> Result<Vec<f64>, WeightError> {
    if samples == 0 {
        return Err(WeightError::Empty);
    }
    if weights.len() != samples {
        return Err(WeightError::LengthMismatch {
            samples,
            weights: weights.len(),
        });
    }
    if let Some((index, &weight)) = weights
        .iter()
        .enumerate()
        .find(|(_, w)| !(w.is_finite() && **w >= 0.0))
    {
        return Err(WeightError::Invalid { index, weight });
    }
    let max = weights.iter().copied().fold(0.0f64, f64::max);
    if max == 0.0 {
        return Err(WeightError::ZeroTotal);
    }
    let total: f64 = weights.iter().map(|w| w / max).sum();
    Ok(weights.iter().map(|w| w / max / total).collect())
}

/// Why an expected map cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum ExpectedMapError {
    /// The particle weights are unusable.
    Weights(WeightError),
    /// A grid's cell size differs from the first grid's, so cells do not line up.
    ResolutionMismatch {
        /// Position of the offending grid.
        index: usize,
        /// Resolution of grid 0, metres.
        expected: f64,
        /// Resolution of grid `index`, metres.
        found: f64,
    },
}

impl fmt::Display for ExpectedMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExpectedMapError::Weights(e) => write!(f, "invalid particle weights: {e}"),
            ExpectedMapError::ResolutionMismatch {
                index,
                expected,
                found,
            } => write!(
                f,
                "grid {index} has {found} m cells but grid 0 has {expected} m cells"
            ),
        }
    }
}

impl std::error::Error for ExpectedMapError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ExpectedMapError::Weights(e) => Some(e),
            ExpectedMapError::ResolutionMismatch { .. } => None,
        }
    }
}

impl From<WeightError> for ExpectedMapError {
    fn from(e: WeightError) -> Self {
        ExpectedMapError::Weights(e)
    }
}

/// Counts of the work [`expected_map`] did, so tests and benchmarks can check that
/// shared tiles are read once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExpectedMapStats {
    /// Distinct tiles (distinct `Arc`s) read.
    pub distinct_tiles_visited: usize,
    /// (particle, tile) pairs examined, i.e. allocated tiles summed over the
    /// particles with non-zero weight.
    pub tile_references: usize,
    /// Particle cells read (`distinct_tiles_visited × TILE_CELLS`).
    pub cells_visited: u64,
}

/// The expected map: occupancy probabilities (`f32`) in tiles on the global lattice.
///
/// Cells outside the stored tiles are unknown (0.5). Tiles no particle with non-zero
/// weight has allocated are not stored.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpectedMap {
    resolution: f64,
    tiles: BTreeMap<TileIndex, Box<[f32; TILE_CELLS]>>,
}

impl ExpectedMap {
    /// Cell side, metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Occupancy probability of a cell (0.5 outside the stored tiles).
    #[inline]
    pub fn p(&self, cell: CellIndex) -> f32 {
        let (t, o) = cell.split();
        self.tiles.get(&t).map_or(0.5, |tile| tile[o])
    }

    /// The stored tiles in lattice-index order, cells row-major as in
    /// [`crate::grid::tiles::Tile`].
    pub fn tiles(&self) -> impl Iterator<Item = (TileIndex, &[f32; TILE_CELLS])> + '_ {
        self.tiles.iter().map(|(t, tile)| (*t, &**tile))
    }

    /// The tile at a lattice index, if stored.
    pub fn tile(&self, index: TileIndex) -> Option<&[f32; TILE_CELLS]> {
        self.tiles.get(&index).map(|t| &**t)
    }

    /// Number of stored tiles.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// Every stored cell with its probability, tile by tile.
    pub fn cells(&self) -> impl Iterator<Item = (CellIndex, f32)> + '_ {
        self.tiles()
            .flat_map(|(t, tile)| tile.iter().enumerate().map(move |(o, &p)| (t.cell(o), p)))
    }

    /// The rectangle covered by stored tiles, if any.
    pub fn tile_bounds(&self) -> Option<CellRect> {
        self.tiles.keys().fold(None, |acc, t| {
            let r = tile_rect(*t);
            Some(acc.map_or(r, |q: CellRect| q.union(&r)))
        })
    }

    /// `H`, `I` and `MI` of the expected map: `information_bits` is the EMI and
    /// `mean_information` the EMMI. A cell counts as observed when
    /// `|p − 0.5| > `[`crate::information::OBSERVED_TOLERANCE`].
    pub fn information(&self, region: EntropyRegion) -> GridInformation {
        let tiles: Vec<(TileIndex, &[f32; TILE_CELLS])> = self.tiles().collect();
        information_over(&tiles, self.resolution, region)
    }
}

fn tile_rect(t: TileIndex) -> CellRect {
    CellRect {
        min: t.cell(0),
        max: t.cell(TILE_CELLS - 1),
    }
}

/// `p(value) − 0.5` for every cell value, index = `value as u8`; exactly 0 for the
/// unknown value.
static CENTRED_P: LazyLock<[f64; 256]> = LazyLock::new(|| {
    let mut t = [0.0f64; 256];
    for (slot, &p) in t.iter_mut().zip(p_occupied_table().iter()) {
        // Exact: an f32 in [0, 1] minus 0.5 is representable in f64.
        *slot = p as f64 - 0.5;
    }
    t[0] = 0.0;
    t
});

fn check_inputs(grids: &[&OccupancyGrid], weights: &[f64]) -> Result<Vec<f64>, ExpectedMapError> {
    let w = normalized_weights(weights, grids.len())?;
    let expected = grids[0].resolution();
    for (index, g) in grids.iter().enumerate() {
        if g.resolution() != expected {
            return Err(ExpectedMapError::ResolutionMismatch {
                index,
                expected,
                found: g.resolution(),
            });
        }
    }
    Ok(w)
}

fn zeroed_tile() -> Box<[f32; TILE_CELLS]> {
    vec![0.0f32; TILE_CELLS]
        .into_boxed_slice()
        .try_into()
        .unwrap_or_else(|_| unreachable!("the vector has TILE_CELLS elements"))
}

/// The distinct tiles found at one lattice index, each with the summed weight of the
/// particles holding it, in order of the first particle holding it.
struct TileJob<'a> {
    index: TileIndex,
    groups: Vec<(&'a Tile, f64)>,
}

/// Builds the expected map of particle grids with (unnormalised) weights, reading each
/// distinct tile once.
///
/// Weights must be finite and ≥ 0 with a positive sum; they are normalised to sum 1.
/// All grids must share one resolution. Particles of weight 0 are skipped.
///
/// # Example
/// ```
/// use emslam_core::OccupancyGrid;
/// use emslam_core::expected::expected_map;
/// use emslam_core::grid::tiles::CellIndex;
/// let c = CellIndex { x: 1, y: 2 };
/// let mut free = OccupancyGrid::new(0.05);
/// free.set_log_odds(c, -127);
/// let mut occupied = free.clone();
/// occupied.set_log_odds(c, 127);
/// let (em, stats) = expected_map(&[&free, &occupied], &[1.0, 1.0]).unwrap();
/// assert!((em.p(c) - 0.5).abs() < 1e-6); // contradiction: maximum entropy
/// assert_eq!(stats.distinct_tiles_visited, 2);
/// ```
pub fn expected_map(
    grids: &[&OccupancyGrid],
    weights: &[f64],
) -> Result<(ExpectedMap, ExpectedMapStats), ExpectedMapError> {
    let w = check_inputs(grids, weights)?;

    let mut references: Vec<(TileIndex, usize, &Arc<Tile>)> = Vec::new();
    for (i, grid) in grids.iter().enumerate() {
        if w[i] > 0.0 {
            references.extend(grid.tiles().map(|(t, tile)| (t, i, tile)));
        }
    }
    // (tile index, particle) is unique, so the order is total and deterministic; the
    // pointer addresses (which vary between runs) never decide an order.
    references.sort_unstable_by_key(|&(t, i, _)| (t, i));

    let mut jobs: Vec<TileJob<'_>> = Vec::new();
    for &(index, particle, tile) in &references {
        if jobs.last().is_none_or(|j| j.index != index) {
            jobs.push(TileJob {
                index,
                groups: Vec::new(),
            });
        }
        let job = jobs.last_mut().unwrap_or_else(|| unreachable!());
        // Few distinct tiles live at one index, so a linear search beats hashing.
        match job
            .groups
            .iter_mut()
            .find(|(g, _)| std::ptr::eq(*g, Arc::as_ptr(tile)))
        {
            Some((_, weight)) => *weight += w[particle],
            None => job.groups.push((&**tile, w[particle])),
        }
    }

    let distinct_tiles_visited = jobs.iter().map(|j| j.groups.len()).sum();
    let stats = ExpectedMapStats {
        distinct_tiles_visited,
        tile_references: references.len(),
        cells_visited: (distinct_tiles_visited * TILE_CELLS) as u64,
    };
    let tiles: BTreeMap<TileIndex, Box<[f32; TILE_CELLS]>> = jobs
        .par_iter()
        .map(|job| (job.index, expected_tile(&job.groups)))
        .collect::<Vec<_>>()
        .into_iter()
        .collect();
    Ok((
        ExpectedMap {
            resolution: grids[0].resolution(),
            tiles,
        },
        stats,
    ))
}

/// `0.5 + Σ_g W_g (p_g − 0.5)` for every cell of one tile index.
///
/// The distinct tiles at one index are mostly copies of one ancestor that differ in
/// the cells their particles rewrote since. So each tile is compared with the first
/// one, `r`, a chunk of cells at a time (a cheap comparison of a few bytes): where a
/// chunk equals `r`'s, its weight is only added to that chunk's weight on `r`, and the
/// table look-ups for those cells are made once, at the end, for all such tiles
/// together; only differing chunks are looked up tile by tile. Every term is added in a
/// fixed order (tiles in particle order), so the result does not depend on who runs it.
fn expected_tile(groups: &[(&Tile, f64)]) -> Box<[f32; TILE_CELLS]> {
    const LANES: usize = 8;
    const CHUNKS: usize = TILE_CELLS / LANES;
    let centred = &*CENTRED_P;
    let Some(&(reference, reference_weight)) = groups.first() else {
        return Box::new([0.5; TILE_CELLS]);
    };
    let (reference_chunks, _) = reference.cells.as_chunks::<LANES>();
    let mut weight_on_reference = vec![reference_weight; CHUNKS];
    let mut acc = vec![0.0f64; TILE_CELLS];
    for &(tile, weight) in &groups[1..] {
        // Scaling the 256-entry table once per tile saves a multiply per cell and
        // gives the same products as multiplying cell by cell.
        let scaled: [f64; 256] = std::array::from_fn(|v| weight * centred[v]);
        let (chunks, _) = tile.cells.as_chunks::<LANES>();
        for (k, (chunk, reference_chunk)) in chunks.iter().zip(reference_chunks).enumerate() {
            if chunk == reference_chunk {
                weight_on_reference[k] += weight;
            } else {
                for (a, &v) in acc[k * LANES..(k + 1) * LANES].iter_mut().zip(chunk) {
                    *a += scaled[v as u8 as usize];
                }
            }
        }
    }
    let mut out = zeroed_tile();
    for (k, reference_chunk) in reference_chunks.iter().enumerate() {
        let w = weight_on_reference[k];
        let range = k * LANES..(k + 1) * LANES;
        for ((o, a), &r) in out[range.clone()]
            .iter_mut()
            .zip(&acc[range])
            .zip(reference_chunk)
        {
            *o = (0.5 + (a + w * centred[r as u8 as usize])) as f32;
        }
    }
    out
}

/// The expected map by the textbook loop: for every particle, for every cell of the
/// union of all grids' tile rectangles, add `wᵢ pᵢ(c)`. Same validation and (to 10⁻⁶)
/// the same values as [`expected_map`], at `O(M · N)` cost; it stores every tile of
/// that rectangle, including tiles no particle allocated.
pub fn expected_map_dense(
    grids: &[&OccupancyGrid],
    weights: &[f64],
) -> Result<ExpectedMap, ExpectedMapError> {
    let w = check_inputs(grids, weights)?;
    let resolution = grids[0].resolution();
    let Some(rect) = grids
        .iter()
        .filter_map(|g| g.tile_bounds())
        .reduce(|a, b| a.union(&b))
    else {
        return Ok(ExpectedMap {
            resolution,
            tiles: BTreeMap::new(),
        });
    };
    let (width, height) = (rect.width(), rect.height());
    let mut acc = vec![0.0f64; width * height];
    for (grid, &wi) in grids.iter().zip(&w) {
        for (row, y) in (rect.min.y..=rect.max.y).enumerate() {
            let line = &mut acc[row * width..(row + 1) * width];
            for (a, x) in line.iter_mut().zip(rect.min.x..=rect.max.x) {
                *a += wi * grid.p_occupied(CellIndex { x, y }) as f64;
            }
        }
    }
    // The union of tile rectangles is tile-aligned: cut it back into tiles.
    let mut tiles = BTreeMap::new();
    let (t0, _) = rect.min.split();
    let (t1, _) = rect.max.split();
    for tx in t0.x..=t1.x {
        for ty in t0.y..=t1.y {
            let t = TileIndex { x: tx, y: ty };
            let mut tile = zeroed_tile();
            for (o, p) in tile.iter_mut().enumerate() {
                let c = t.cell(o);
                let (col, row) = ((c.x - rect.min.x) as usize, (c.y - rect.min.y) as usize);
                *p = acc[row * width + col] as f32;
            }
            tiles.insert(t, tile);
        }
    }
    debug_assert_eq!(tiles.len() * TILE_CELLS, width * height);
    debug_assert_eq!(width % TILE_SIDE as usize, 0);
    Ok(ExpectedMap { resolution, tiles })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_validated_and_normalised() {
        assert_eq!(normalized_weights(&[], 0), Err(WeightError::Empty));
        assert_eq!(
            normalized_weights(&[1.0], 2),
            Err(WeightError::LengthMismatch {
                samples: 2,
                weights: 1
            })
        );
        assert!(matches!(
            normalized_weights(&[1.0, f64::NAN], 2),
            Err(WeightError::Invalid { index: 1, .. })
        ));
        assert!(matches!(
            normalized_weights(&[-1.0, 2.0], 2),
            Err(WeightError::Invalid { index: 0, .. })
        ));
        assert_eq!(
            normalized_weights(&[0.0, 0.0], 2),
            Err(WeightError::ZeroTotal)
        );
        let w = normalized_weights(&[1e308, 1e308, 0.0], 3).unwrap();
        assert_eq!(w, vec![0.5, 0.5, 0.0]);
    }

    #[test]
    fn resolutions_must_match() {
        let a = OccupancyGrid::new(0.05);
        let b = OccupancyGrid::new(0.1);
        let e = expected_map(&[&a, &b], &[1.0, 1.0]).unwrap_err();
        assert!(matches!(
            e,
            ExpectedMapError::ResolutionMismatch { index: 1, .. }
        ));
        assert!(expected_map_dense(&[&a, &b], &[1.0, 1.0]).is_err());
    }

    #[test]
    fn unknown_cells_are_exactly_one_half() {
        let mut a = OccupancyGrid::new(0.05);
        a.set_log_odds(CellIndex { x: 0, y: 0 }, 40);
        let b = OccupancyGrid::new(0.05);
        let (em, _) = expected_map(&[&a, &b], &[0.3, 0.7]).unwrap();
        let tile = em.tile(TileIndex { x: 0, y: 0 }).unwrap();
        assert!(tile[1..].iter().all(|&p| p == 0.5));
        let expected = 0.3 * p_occupied_table()[40] as f64 + 0.7 * 0.5;
        assert!((tile[0] as f64 - expected).abs() < 1e-7);
    }
}

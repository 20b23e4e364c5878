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
//! The same pass measures each expected-map cell as it computes it, so
//! [`expected_map_summary`] gives the EMI, EMMI and `N_obs` (and the weighted
//! information `Σᵢ wᵢ I(mᵢ)` of the particles' own maps, the map term of the joint
//! entropy, from the sums the tiles keep through their writes,
//! [`Tile::information_bits`]) without storing the expected map or reading it again;
//! a filter can afford that at every step. [`expected_map_with_summary`] does both.
//!
//! **What it costs.** A lattice index that every weighted particle holds through one
//! tile is that tile's own expected map, so its figures are the tile's remembered
//! [`crate::grid::tiles::TileSummary`] and none of its cells is read
//! ([`ExpectedMapStats::summarized_tiles`] counts them). Elsewhere the work is the
//! comparison of every distinct tile with the first one and a look-up per cell of the
//! chunks where they differ, so it follows how many tiles the particles disagree on.
//! On real logs that is most of it: between resamplings the tiles near the robot are
//! held through 10 to 20 distinct tiles each (intel: 1 500 to 1 900 distinct tiles
//! over 85 to 130 indices, almost none shared by all; fr-clinic: 11 000 to 22 000
//! distinct tiles over 750 to 5 800 indices, because its particles' lineages stay
//! apart for hundreds of metres; an index every particle shares costs next to
//! nothing). [`ExpectedMapStats::weighed_cells`] counts the cells that cost. Each
//! distinct tile is read once, front to back, into accumulators of one tile that stay
//! in the first-level cache (a walk row by row across the distinct tiles, kept while
//! the tiles fitted in the caches, cost 1.3 times the CPU on fr-clinic, whose do not).
//!
//! Why it streams rather than keeping state between steps: a step *writes* little
//! (on intel 2–7 % of the (distinct tile, 8 × 8 block) pairs change per update), but
//! every particle weight changes, so every cell where the particles disagree must be
//! weighed again: about 1.1 million (cell, distinct content) values differ from the
//! per-cell majority at each intel update, over 137 000 cells; on fr-clinic, where
//! the particles' lineages stay apart for hundreds of metres, 4.5 to 5 million cells
//! (90 % of the cells of the allocated tiles at update 700). Kept as block state
//! (contents filed by id, tiles known by a mark, the differing cells compiled per
//! block) that is 5 MB or more read from scattered memory per update, which
//! measured slower than streaming the distinct tiles front to back (intel, 700
//! updates: 6.8 ms per update against 4.3 ms; fr-clinic, whole log: 292 % of the
//! mapping CPU against 260 %), so that state was removed. Grouping cells by the
//! values their tiles hold (equal values, equal expected cell) would save at most 2
//! to 5 times the entropies on fr-clinic and 1.8 times on intel (counted on the
//! particle sets).
//!
//! Cells whose entropy is not in the table (where particles disagree) are summed in
//! one vectorised pass ([`crate::entropy::entropy_sum_bits`], within 10⁻¹⁴ bits per
//! cell of the library logarithm).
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
use crate::entropy::entropy_sum_bits;
use crate::grid::CellRect;
use crate::grid::cells::p_occupied_table;
use crate::grid::tiles::{CellIndex, TILE_CELLS, TILE_SIDE, Tile, TileIndex};
use crate::information::{
    CellSums, EntropyMemo, EntropyRegion, GridInformation, OBSERVED_TOLERANCE, entropy_table_bits,
    histogram, information_over,
};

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
    /// Particle cells read cell by cell: `TILE_CELLS` for every distinct tile except
    /// those of [`ExpectedMapStats::summarized_tiles`].
    pub cells_visited: u64,
    /// Tile indices held through one tile by every weighted particle, whose figures
    /// came from that tile's remembered [`crate::grid::tiles::TileSummary`] without
    /// reading its cells (beyond computing the summary once after the tile's last
    /// write).
    pub summarized_tiles: usize,
    /// Expected-map cells weighed one by one: those of the runs of eight cells (in
    /// a row) where some particle's tile differs from another's. The other cells
    /// take their value from one tile, so they are counted by value; the cost of a
    /// pass follows this count (the disagreement), not the size of the map.
    pub weighed_cells: u64,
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

/// What one pass over the distinct tiles tells about a particle set: the information
/// figures of its expected map and the weighted mean information of the particles'
/// own maps, without necessarily storing the expected map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpectedMapSummary {
    /// `H`, `I`, `MI`, `N_obs` of the expected map, `H` over the cells of its tiles
    /// (every tile a particle with non-zero weight allocated): `information_bits` is
    /// the EMI and `mean_information` the EMMI. The same figures (to rounding; the
    /// counts exactly) as [`ExpectedMap::information`] with
    /// [`EntropyRegion::AllocatedTiles`].
    pub information: GridInformation,
    /// `Σᵢ wᵢ I(mᵢ)` (weights normalised), bits: the particles' own map information,
    /// weighted. Over the expected map's tiles `R`, `Σᵢ wᵢ H(mᵢ) = |R| − Σᵢ wᵢ I(mᵢ)`,
    /// which is the map term of the joint entropy (eq. 11) at no extra pass.
    pub weighted_particle_information_bits: f64,
    /// The work done.
    pub stats: ExpectedMapStats,
}

/// The tiles' jobs of an expected map: for every tile index held by a particle with
/// non-zero weight, its distinct tiles with their summed weights.
fn tile_jobs<'a>(grids: &[&'a OccupancyGrid], w: &[f64]) -> (Vec<TileJob<'a>>, ExpectedMapStats) {
    let mut references: Vec<(TileIndex, usize, &'a Arc<Tile>)> = Vec::new();
    for (i, grid) in grids.iter().enumerate() {
        if w[i] > 0.0 {
            references.extend(grid.tiles().map(|(t, tile)| (t, i, tile)));
        }
    }
    // Row by row, then by particle: (tile index, particle) is unique, so the order is
    // total and deterministic; the pointer addresses (which vary between runs) never
    // decide an order. Each grid lists its tiles row by row already, so the list is
    // one sorted run per particle, which a stable sort merges in O(n log M) rather
    // than sorting from scratch (a counting sort over the tiles' rectangle measured
    // no faster on fr-clinic).
    references.sort_by_key(|&(t, i, _)| (t.y, t.x, i));

    let mut jobs: Vec<TileJob<'a>> = Vec::new();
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
        summarized_tiles: 0,
        weighed_cells: 0,
    };
    (jobs, stats)
}

/// One stored tile of an expected map.
type EmTile = Box<[f32; TILE_CELLS]>;

/// Runs the tile kernel over every job (in parallel; results in job order) and
/// combines the sums in job order, so the figures do not depend on the threads.
fn run_jobs(
    jobs: &[TileJob<'_>],
    stats: ExpectedMapStats,
    resolution: f64,
    materialize: bool,
) -> (Vec<(TileIndex, EmTile)>, ExpectedMapSummary) {
    let outcomes: Vec<(Option<EmTile>, TileOutcome)> = jobs
        .par_iter()
        .map_init(Scratch::new, |scratch, job| {
            let mut out = materialize.then(zeroed_tile);
            let outcome = expected_tile(&job.groups, out.as_deref_mut(), scratch);
            (out, outcome)
        })
        .collect();
    let mut em = CellSums::default();
    let mut particle_information = 0.0;
    let mut tiles = Vec::with_capacity(if materialize { jobs.len() } else { 0 });
    let mut stats = stats;
    for (job, (out, outcome)) in jobs.iter().zip(outcomes) {
        if outcome.summarized {
            stats.summarized_tiles += 1;
            stats.cells_visited -= TILE_CELLS as u64;
        }
        stats.weighed_cells += outcome.weighed_cells;
        em.add(&outcome.em);
        particle_information += outcome.particle_information_bits;
        if let Some(tile) = out {
            tiles.push((job.index, tile));
        }
    }
    let summary = ExpectedMapSummary {
        information: em.into_information(resolution),
        weighted_particle_information_bits: particle_information,
        stats,
    };
    (tiles, summary)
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
    expected_map_with_summary(grids, weights).map(|(em, summary)| (em, summary.stats))
}

/// [`expected_map`] together with its [`ExpectedMapSummary`], from the same pass.
pub fn expected_map_with_summary(
    grids: &[&OccupancyGrid],
    weights: &[f64],
) -> Result<(ExpectedMap, ExpectedMapSummary), ExpectedMapError> {
    let w = check_inputs(grids, weights)?;
    let resolution = grids[0].resolution();
    let (jobs, stats) = tile_jobs(grids, &w);
    let (tiles, summary) = run_jobs(&jobs, stats, resolution, true);
    let em = ExpectedMap {
        resolution,
        tiles: tiles.into_iter().collect(),
    };
    Ok((em, summary))
}

/// The [`ExpectedMapSummary`] of particle grids (EMI, EMMI, `N_obs`, and the
/// weighted information of the particles' maps) without storing the expected map:
/// each expected-map cell is measured as it is computed. Same inputs and errors as
/// [`expected_map`].
///
/// # Example
/// ```
/// use emslam_core::OccupancyGrid;
/// use emslam_core::expected::{expected_map, expected_map_summary};
/// use emslam_core::grid::tiles::CellIndex;
/// use emslam_core::information::EntropyRegion;
/// let mut a = OccupancyGrid::new(0.05);
/// a.set_log_odds(CellIndex { x: 0, y: 0 }, 90);
/// let mut b = a.clone();
/// b.set_log_odds(CellIndex { x: 1, y: 0 }, -90);
/// let s = expected_map_summary(&[&a, &b], &[1.0, 3.0]).unwrap();
/// let (em, _) = expected_map(&[&a, &b], &[1.0, 3.0]).unwrap();
/// let stored = em.information(EntropyRegion::AllocatedTiles);
/// assert!((s.information.information_bits - stored.information_bits).abs() < 1e-9);
/// assert_eq!(s.information.observed_cells, 2);
/// ```
pub fn expected_map_summary(
    grids: &[&OccupancyGrid],
    weights: &[f64],
) -> Result<ExpectedMapSummary, ExpectedMapError> {
    let w = check_inputs(grids, weights)?;
    let (jobs, stats) = tile_jobs(grids, &w);
    Ok(run_jobs(&jobs, stats, grids[0].resolution(), false).1)
}

/// What [`expected_tile`] adds up for one tile index.
struct TileOutcome {
    /// Sums over the expected map's cells of this tile.
    em: CellSums,
    /// `Σ_g W_g I(tile_g)`, bits.
    particle_information_bits: f64,
    /// Whether the figures are a tile's remembered ones (no cell was read).
    summarized: bool,
    /// Cells weighed one by one ([`ExpectedMapStats::weighed_cells`]).
    weighed_cells: u64,
}

/// Working memory of [`expected_tile`], one per rayon task, reused from tile to tile
/// so that no tile index pays for allocating and clearing it.
struct Scratch {
    memo: EntropyMemo,
    /// Probabilities of cells whose entropy is left to one vectorised pass (each
    /// cell of a tile at most once), filled from the front. A fixed array rather than
    /// a `Vec`, whose length and capacity a push would load and store again for every
    /// cell (fr-clinic, first 500 updates: 0.96 of the pass's CPU; intel, first
    /// 1 000: 0.97; the same bits).
    pending: Box<[f32; TILE_CELLS]>,
    /// Bits of the last total weight `W` found to leave the probability table as it
    /// is (`(0.5 + W (p − 0.5)) as f32 == p` for every cell value; see
    /// [`table_is_exact`]). Tiles held by every particle all carry the same total.
    exact_total: Option<u64>,
    /// Per chunk of [`CHUNK_CELLS`] cells: the weight of the tiles equal to the
    /// reference there.
    weight_on_reference: Box<[f64; TILE_CHUNKS]>,
    /// Per chunk: whether every tile equals the reference there.
    pure: Box<[bool; TILE_CHUNKS]>,
    /// Per cell: `Σ W_g (p_g − 0.5)` over the tiles that differ from the reference
    /// in the cell's chunk.
    acc: Box<[f64; TILE_CELLS]>,
    /// Per cell value: the current tile's weight times `p − 0.5`.
    weighted: Box<[f64; 256]>,
}

/// Cells compared at once between tiles: eight, one 8-byte word.
const CHUNK_CELLS: usize = 8;
/// Chunks in a tile.
const TILE_CHUNKS: usize = TILE_CELLS / CHUNK_CELLS;

impl Scratch {
    fn new() -> Self {
        Scratch {
            memo: EntropyMemo::new(),
            pending: Box::new([0.0; TILE_CELLS]),
            exact_total: None,
            weight_on_reference: Box::new([0.0; TILE_CHUNKS]),
            pure: Box::new([true; TILE_CHUNKS]),
            acc: Box::new([0.0; TILE_CELLS]),
            weighted: Box::new([0.0; 256]),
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

/// Whether the expected-map value `(0.5 + W (p(v) − 0.5)) as f32` of a cell that
/// reads `v` in every tile at its index is `p(v)` itself, for every value `v`. True
/// when `W` is 1 to rounding (normalised weights summed in any order), which is when
/// the cached figures of a tile are those of its expected map.
fn table_is_exact(total: f64) -> bool {
    let p_table = p_occupied_table();
    CENTRED_P
        .iter()
        .zip(p_table)
        .all(|(&c, &p)| (0.5 + total * c) as f32 == p)
}

/// The expected map over one tile index, `0.5 + Σ_g W_g (p_g − 0.5)` for every cell,
/// measured as it is computed (and stored in `out`, if given).
///
/// Its cost follows how much the tiles disagree, not the tile's size:
///
/// * A tile index held through one tile by every weighted particle is its own
///   expected map (checked by [`table_is_exact`]), so its figures, and its share of
///   `Σ_g W_g I(tile_g)`, are that tile's remembered ones ([`Tile::summary`]): no
///   cell is read.
/// * Otherwise the distinct tiles are mostly copies of one ancestor that differ in
///   the cells their particles rewrote since. Each tile is compared with the first
///   one, `r`, a chunk of cells at a time (a cheap comparison of a few bytes): where
///   a chunk equals `r`'s, its weight is only added to that chunk's weight on `r`;
///   only differing chunks are looked up tile by tile. Tiles are read one after the
///   other, front to back, which is what the hardware prefetches best.
/// * A chunk where no tile differs from `r` ("pure") holds cells whose expected
///   value depends on `r`'s value alone, so such cells are only counted by value and
///   each value present is measured once. Only the other chunks are measured cell by
///   cell. `Σ_g W_g I(tile_g)` is summed from the same reads.
///
/// Every term is added in a fixed order (tiles in particle order, values in value
/// order, differing cells lane by lane in cell order), so the result does not depend
/// on who runs it. The cell values are bitwise those of the stored map, and the sums
/// agree with a separate pass over it to rounding. The one-tile case gives bitwise
/// what the general case gives for the same tile (its cached figures are summed by
/// value in the same way).
fn expected_tile(
    groups: &[(&Tile, f64)],
    out: Option<&mut [f32; TILE_CELLS]>,
    scratch: &mut Scratch,
) -> TileOutcome {
    // Compiled once more for AVX2 and chosen at run time where the processor has it
    // (fr-clinic, first 600 updates: 0.93 of the measures' CPU of the plain build;
    // the AVX-512 build was 1.08, its gathers slower than the scalar look-ups).
    // Every operation is an exactly rounded IEEE one in the same order, so both
    // builds give the same bits. That build also asks for the next tile's rows while
    // it reads the current one's (a hint, no read: 0.93 again on fr-clinic, whose
    // tiles come from memory, and 0.90 on intel).
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        struct Kernel<'a, 'b>(
            pulp::x86::V3,
            &'a [(&'b Tile, f64)],
            Option<&'a mut [f32; TILE_CELLS]>,
            &'a mut Scratch,
        );
        impl pulp::NullaryFnOnce for Kernel<'_, '_> {
            type Output = TileOutcome;
            #[inline(always)]
            fn call(self) -> TileOutcome {
                let simd = self.0;
                let prefetch = |row: &[i8]| {
                    simd.sse
                        ._mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(row.as_ptr());
                };
                expected_tile_kernel(self.1, self.2, self.3, prefetch)
            }
        }
        return simd.vectorize(Kernel(simd, groups, out, scratch));
    }
    expected_tile_kernel(groups, out, scratch, |_| {})
}

/// [`expected_tile`]'s body, inlined into each build of it; `prefetch` hints that a row of
/// cells will be read soon (or does nothing).
#[inline(always)]
fn expected_tile_kernel(
    groups: &[(&Tile, f64)],
    mut out: Option<&mut [f32; TILE_CELLS]>,
    scratch: &mut Scratch,
    prefetch: impl Fn(&[i8]),
) -> TileOutcome {
    const LANES: usize = CHUNK_CELLS;
    const ROW: usize = TILE_SIDE as usize;
    const ROW_CHUNKS: usize = ROW / LANES;
    let centred = &*CENTRED_P;
    let entropy = entropy_table_bits();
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
    // In group order; the weight of a pure chunk below is summed in the same order,
    // so it is bitwise this total.
    let total = groups.iter().fold(0.0, |sum, &(_, weight)| sum + weight);
    if others.is_empty() && scratch.is_exact(total) {
        if let Some(o) = out {
            for (p, &v) in o.iter_mut().zip(reference.cells()) {
                *p = p_table[v as u8 as usize];
            }
        }
        let summary = reference.summary();
        return TileOutcome {
            em: summary.into(),
            particle_information_bits: weighted_information_bits(groups),
            summarized: true,
            weighed_cells: 0,
        };
    }

    let (reference_rows, _) = reference.cells().as_chunks::<ROW>();
    let mut counts = [[0u32; 256]; 4];
    let mut observed_entropy = [0.0f64; LANES];
    let mut observed_information = [0.0f64; LANES];
    let mut observed = 0u64;
    let mut unobserved = 0u64;
    let mut weighed_chunks = 0u64;
    let memo = &mut scratch.memo;
    let pending: &mut [f32; TILE_CELLS] = &mut scratch.pending;
    let mut pending_cells = 0usize;
    // Tile by tile, each read front to back once: a contiguous 4 KiB run that the
    // hardware prefetches, where a walk row by row across the tiles jumped between
    // pages (fr-clinic, whose distinct tiles do not fit in the caches: 0.77 of the
    // measures' CPU; intel, whose do: the same). The accumulators of the whole tile
    // (32 KiB) stay in the first-level cache.
    //
    // The weight of the tiles equal to the reference in each chunk (summed in group
    // order, so a pure chunk's is bitwise `total`), whether any tile differs there,
    // and `Σ W_g (p_g − 0.5)` over the tiles that differ.
    //
    // Each buffer is borrowed as the array itself, not through its `Box`: a store
    // into one could otherwise (for the compiler) move another's `Box`, whose
    // pointer would be loaded again at every cell (fr-clinic, first 500 updates,
    // and intel, first 1 000: 0.92 and 0.93 of the pass's CPU, the same bits).
    let weight_on_reference: &mut [f64; TILE_CHUNKS] = &mut scratch.weight_on_reference;
    weight_on_reference.fill(reference_weight);
    let pure: &mut [bool; TILE_CHUNKS] = &mut scratch.pure;
    pure.fill(true);
    let acc: &mut [f64; TILE_CELLS] = &mut scratch.acc;
    acc.fill(0.0);
    let weighted: &mut [f64; 256] = &mut scratch.weighted;
    // The hardware prefetcher stops at the end of a page, so each tile would
    // start with misses: its rows are asked for one by one while the previous
    // tile is read.
    for (g, &(tile, weight)) in others.iter().enumerate() {
        // `W_g (p(v) − 0.5)` for every value: the same products the look-ups would
        // form, once per tile rather than once per differing cell (a tile differs in
        // hundreds of chunks on real logs: 0.96–0.97 of the measures' CPU).
        for (w, &c) in weighted.iter_mut().zip(centred) {
            *w = weight * c;
        }
        let (rows, _) = tile.cells().as_chunks::<ROW>();
        let next = others
            .get(g + 1)
            .map(|(t, _)| t.cells().as_chunks::<ROW>().0);
        for (row, (cells, reference_cells)) in rows.iter().zip(reference_rows).enumerate() {
            if let Some(next) = next {
                prefetch(&next[row]);
            }
            let (chunks, _) = cells.as_chunks::<LANES>();
            let (reference_chunks, _) = reference_cells.as_chunks::<LANES>();
            let first = row * ROW_CHUNKS;
            // Whole rows are often equal: one test (of eight 8-byte comparisons,
            // without branches) skips them.
            let row_equal = chunks
                .iter()
                .zip(reference_chunks)
                .fold(true, |equal, (a, b)| equal & (a == b));
            if row_equal {
                for w in &mut weight_on_reference[first..first + ROW_CHUNKS] {
                    *w += weight;
                }
                continue;
            }
            for (j, (chunk, reference_chunk)) in chunks.iter().zip(reference_chunks).enumerate() {
                let k = first + j;
                if chunk == reference_chunk {
                    weight_on_reference[k] += weight;
                    continue;
                }
                pure[k] = false;
                let c: [f64; LANES] = std::array::from_fn(|l| weighted[chunk[l] as u8 as usize]);
                let (lanes, _) = acc[k * LANES..(k + 1) * LANES].as_chunks_mut::<LANES>();
                for (a, c) in lanes[0].iter_mut().zip(c) {
                    *a += c;
                }
            }
        }
    }
    // Each tile's information sum sits just after its cells (`Tile` is laid out in
    // declaration order), which the hardware brings in as the cells stream past;
    // asked for before them, each tile started with a miss (fr-clinic and intel,
    // first 500 and 1 000 updates: 0.98 of the pass's CPU, the same bits).
    let particle_information_bits = weighted_information_bits(groups);
    // Pure chunks are counted by value; the others are measured cell by cell, lane
    // by lane.
    let (reference_chunks, _) = reference.cells().as_chunks::<LANES>();
    for (k, reference_chunk) in reference_chunks.iter().enumerate() {
        if pure[k] {
            histogram(reference_chunk, &mut counts);
            if let Some(tile) = out.as_deref_mut() {
                let cells = tile[k * LANES..(k + 1) * LANES].iter_mut();
                for (p, &r) in cells.zip(reference_chunk) {
                    *p = (0.5 + total * centred[r as u8 as usize]) as f32;
                }
            }
            continue;
        }
        weighed_chunks += 1;
        let w = weight_on_reference[k];
        let lanes = acc[k * LANES..(k + 1) * LANES].iter();
        for (lane, (a, &r)) in lanes.zip(reference_chunk).enumerate() {
            let r = r as u8 as usize;
            let p = (0.5 + (*a + w * centred[r])) as f32;
            if let Some(tile) = out.as_deref_mut() {
                tile[k * LANES + lane] = p;
            }
            if (p - 0.5).abs() > OBSERVED_TOLERANCE {
                // The table holds exactly binary_entropy_bits(p_table[r]); other
                // values wait for one vectorised pass below.
                if p == p_table[r] {
                    let h = entropy[r];
                    observed_entropy[lane] += h;
                    observed_information[lane] += 1.0 - h;
                    observed += 1;
                } else {
                    pending[pending_cells] = p;
                    pending_cells += 1;
                }
            } else {
                unobserved += 1;
            }
        }
    }
    let mut em = CellSums::default();
    for (value, &c) in centred.iter().enumerate() {
        let n = counts[0][value] + counts[1][value] + counts[2][value] + counts[3][value];
        if n == 0 {
            continue;
        }
        let p = (0.5 + total * c) as f32;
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
    let pending = &pending[..pending_cells];
    let logged = entropy_sum_bits(pending);
    em.entropy_bits += observed_entropy.iter().sum::<f64>() + logged + unobserved as f64;
    em.information_bits +=
        observed_information.iter().sum::<f64>() + (pending.len() as f64 - logged);
    observed += pending.len() as u64;
    em.observed_cells += observed;
    em.cells = TILE_CELLS as u64;
    TileOutcome {
        em,
        particle_information_bits,
        summarized: false,
        weighed_cells: weighed_chunks * LANES as u64,
    }
}

/// `Σ_g W_g I(tile_g)` from the tiles' own information sums
/// ([`Tile::information_bits`], kept by their writes as exact integers, so a tile
/// rewritten at every step costs nothing to ask). The weights of tiles with the same
/// sum are added first (in group order), so tiles holding the same cells give
/// bitwise what one tile holding them with the summed weight gives.
fn weighted_information_bits(groups: &[(&Tile, f64)]) -> f64 {
    let mut by_information: Vec<(f64, f64)> = Vec::with_capacity(groups.len());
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

    /// A grid whose cells `x ∈ [-70, 70)`, `y ∈ ys` hold `value(x, y)`: a base map
    /// over several tiles for particles to rewrite.
    fn patterned_grid(ys: std::ops::Range<i32>, value: impl Fn(i32, i32) -> i8) -> OccupancyGrid {
        let mut grid = OccupancyGrid::new(0.05);
        for x in -70..70 {
            for y in ys.clone() {
                grid.set_log_odds(CellIndex { x, y }, value(x, y));
            }
        }
        grid
    }

    #[test]
    fn summary_matches_the_stored_map_and_the_particles() {
        use crate::information::grid_information;
        // Three particles sharing a base map, each rewriting part of it, one tile
        // only some of them hold, and one particle of zero weight.
        let base = patterned_grid(-10..10, |x, y| ((x * 7 + y * 3) % 90) as i8);
        let mut grids = [base.clone(), base.clone(), base.clone(), base];
        for (i, g) in grids.iter_mut().enumerate() {
            for x in 0..(20 * (i as i32 + 1)) {
                g.set_log_odds(CellIndex { x, y: 3 }, 100 - 40 * i as i8);
            }
        }
        grids[1].set_log_odds(CellIndex { x: 300, y: 300 }, -50);
        let refs: Vec<&OccupancyGrid> = grids.iter().collect();
        let weights = [0.2, 0.5, 0.3, 0.0];
        let (em, with) = expected_map_with_summary(&refs, &weights).unwrap();
        let summary = expected_map_summary(&refs, &weights).unwrap();
        assert_eq!(with, summary);
        let (em2, stats) = expected_map(&refs, &weights).unwrap();
        assert_eq!(em, em2);
        assert_eq!(stats, summary.stats);
        let stored = em.information(EntropyRegion::AllocatedTiles);
        let (a, b) = (summary.information, stored);
        assert_eq!(
            (a.observed_cells, a.region_cells),
            (b.observed_cells, b.region_cells)
        );
        assert!((a.entropy_bits - b.entropy_bits).abs() < 1e-9 * b.entropy_bits);
        assert!((a.information_bits - b.information_bits).abs() < 1e-9 * b.information_bits);
        assert!((a.mean_information - b.mean_information).abs() < 1e-12);
        let weighted: f64 = refs
            .iter()
            .zip(&weights)
            .map(|(g, w)| w * grid_information(g, EntropyRegion::AllocatedTiles).information_bits)
            .sum();
        assert!((summary.weighted_particle_information_bits - weighted).abs() < 1e-9 * weighted);
        // The dense loop agrees on every cell.
        let dense = expected_map_dense(&refs, &weights).unwrap();
        for (c, p) in em.cells() {
            assert!((p - dense.p(c)).abs() < 1e-6, "{c:?}");
        }
    }

    #[test]
    fn weighed_cells_are_the_chunks_where_tiles_differ() {
        let mut base = OccupancyGrid::new(0.05);
        for x in 0..64 {
            base.set_log_odds(CellIndex { x, y: 0 }, -40);
        }
        let shared = [base.clone(), base.clone()];
        let refs: Vec<&OccupancyGrid> = shared.iter().collect();
        let s = expected_map_summary(&refs, &[1.0, 2.0]).unwrap();
        assert_eq!(s.stats.weighed_cells, 0);
        // One cell rewritten in one chunk, three in another chunk of another row:
        // two runs of eight cells are weighed, whatever the number of cells in each.
        let mut other = base.clone();
        other.set_log_odds(CellIndex { x: 3, y: 0 }, 60);
        for x in 17..20 {
            other.set_log_odds(CellIndex { x, y: 5 }, 60);
        }
        let grids = [base, other];
        let refs: Vec<&OccupancyGrid> = grids.iter().collect();
        let s = expected_map_summary(&refs, &[1.0, 2.0]).unwrap();
        assert_eq!(s.stats.weighed_cells, 16);
    }

    /// The build chosen at run time (AVX2 where the processor has it, with prefetch
    /// hints) and the plain build give the same bits, cell values and sums, on tiles
    /// that differ in some chunks, in whole rows, and not at all.
    #[test]
    fn every_build_of_the_kernel_gives_the_same_bits() {
        let base = patterned_grid(-40..40, |x, y| ((x * 13 + y * 7) % 120) as i8);
        let mut grids = [base.clone(), base.clone(), base.clone(), base];
        for (i, g) in grids.iter_mut().enumerate() {
            let i = i as i32;
            for x in -60..(10 * i) {
                g.set_log_odds(CellIndex { x, y: 3 * i }, (90 - 50 * i) as i8);
            }
            for y in -30..30 {
                g.set_log_odds(CellIndex { x: 5 + i, y }, (-100 + 30 * i) as i8);
            }
        }
        let refs: Vec<&OccupancyGrid> = grids.iter().collect();
        let w = normalized_weights(&[0.1, 0.4, 0.2, 0.3], 4).unwrap();
        let (jobs, _) = tile_jobs(&refs, &w);
        assert!(jobs.iter().any(|j| j.groups.len() > 1));
        let mut scratch = Scratch::new();
        for job in &jobs {
            let (mut a, mut b) = (zeroed_tile(), zeroed_tile());
            let dispatched = expected_tile(&job.groups, Some(&mut a), &mut scratch);
            let plain = expected_tile_kernel(&job.groups, Some(&mut b), &mut scratch, |_| {});
            assert_eq!(a, b, "{:?}", job.index);
            assert_eq!(dispatched.em, plain.em, "{:?}", job.index);
            assert_eq!(dispatched.weighed_cells, plain.weighed_cells);
            assert_eq!(
                dispatched.particle_information_bits.to_bits(),
                plain.particle_information_bits.to_bits()
            );
        }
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

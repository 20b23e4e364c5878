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
//! `k` particles once, with the sum of their weights `W_g`. It computes
//! `EM(c) = Σ_g W_g p_g(c) + ½ (1 − Σ_g W_g)` over the distinct tiles `g` at that
//! index: eq. (6) unchanged, the particles lacking the tile contributing ½ each (so
//! a cell nobody observed comes out as exactly ½). `kernel` states the order of every
//! operation, which makes the figures the same bits whoever computes them.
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
//! ([`ExpectedMapStats::summarized_tiles`] counts them). Elsewhere every distinct tile
//! is read once, row by row beside the others, and each row that differs from the
//! first tile's costs a probability look-up and a fused multiply-add per cell; the
//! cells where the tiles disagree then cost a logarithm each
//! ([`ExpectedMapStats::weighed_cells`] counts them). So the cost follows how many
//! tiles the particles disagree on, and on real logs that is most of it: between
//! resamplings the tiles near the robot are held through 10 to 20 distinct tiles each
//! (intel: 1 500 to 1 900 distinct tiles over 85 to 130 indices; fr-clinic: 11 000 to
//! 22 000 distinct tiles over 750 to 5 800 indices, because its particles' lineages
//! stay apart for hundreds of metres, and 90 % of their cells differ). Where the
//! processor has AVX-512 VBMI (`avx512`), the look-ups are byte permutes, 64 cells per
//! instruction, and the pass is bound by reading the tiles; where it has AVX2 and FMA
//! (`avx2`), eight cells at a time, skipping the look-ups of the octets where a tile
//! holds the reference's values; elsewhere the same arithmetic runs cell by cell
//! (`kernel`). All three give the same bits.
//!
//! Why it streams rather than keeping state between steps: a step *writes* little
//! (on intel 2–7 % of the (distinct tile, 8 × 8 block) pairs change per update), but
//! every particle weight changes, so every cell where the particles disagree must be
//! weighed again, and the distinct tiles are the most compact form of what that
//! needs: the cells of fr-clinic's particle sets around update 1 000 hold 2.36 M
//! distinct tuples of values with 25.8 M values that differ from the first tile's,
//! against 30.1 M cells of differing chunks. State kept between steps (contents filed
//! by id, the differing cells compiled per block) measured slower than streaming the
//! tiles (intel, 700 updates: 6.8 ms per update against 4.3 ms), and no particle is
//! light enough, nor any weight change small enough, for a stale or partial figure to
//! stay within the 10⁻⁹ bound (README, "Tried and measured").
//!
//! Cells whose entropy is not in the table (where particles disagree) are summed in
//! one vectorised pass ([`crate::entropy::entropy_sum_bits`], within 10⁻¹⁴ bits per
//! cell of the library logarithm).
//!
//! [`expected_map_dense`] is the textbook loop, particles × cells over the bounding
//! rectangle of all maps, kept as the baseline of the benchmark and as a cross-check
//! in tests (both agree to 10⁻⁶).
//!
//! Results are bitwise reproducible whatever the number of rayon threads and whichever
//! build of the pass runs: each output tile is computed by one thread, summing its
//! distinct tiles in particle order, and the sums are combined in index order.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2;
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx512;
mod kernel;

use kernel::{Build, Scratch, TileOutcome, expected_tile};

use crate::OccupancyGrid;
use crate::grid::CellRect;
use crate::grid::tiles::{CellIndex, TILE_CELLS, TILE_SIDE, Tile, TileIndex};
use crate::information::{CellSums, EntropyRegion, GridInformation, information_over};

/// Which build of the expected-map pass runs: `"avx512-vbmi"`, `"avx2"` or
/// `"portable"`. All give the same bits; they differ in speed (on an AVX2-only Zen 3
/// the AVX2 build took 0.41–0.58 of the portable one's CPU on intel and 0.64 on
/// fr-clinic), so benchmarks print it beside their figures.
///
/// The fastest build the processor runs is chosen, unless the environment variable
/// `EMSLAM_KERNEL` names another it runs (read once, at the first expected map), to
/// compare builds or to check that they agree; a name the processor cannot run is
/// ignored, and this function says what runs. [`expected_map_summary_with`] runs a
/// given [`Kernel`] instead, to time the builds against each other in one process.
///
/// # Example
/// ```
/// let build = emslam_core::expected::kernel_build();
/// assert!(["avx512-vbmi", "avx2", "portable"].contains(&build));
/// ```
pub fn kernel_build() -> &'static str {
    Build::chosen().name()
}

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
    /// Expected-map cells weighed one by one: those where some particle's tile
    /// differs from another's. The other cells take their value from one tile, so
    /// they are counted by value; the cost of a pass follows this count and the
    /// distinct tiles (the disagreement), not the size of the map.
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
    /// Particles holding a tile here.
    holders: usize,
}

impl TileJob<'_> {
    fn new(index: TileIndex) -> Self {
        TileJob {
            index,
            groups: Vec::new(),
            holders: 0,
        }
    }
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
///
/// Indices in row-major order, and at each index the particles in order, so the
/// jobs and their groups never depend on pointer addresses.
fn tile_jobs<'a>(grids: &[&'a OccupancyGrid], w: &[f64]) -> (Vec<TileJob<'a>>, ExpectedMapStats) {
    let weighted = weighted_grids(grids, w);
    let jobs = match span_to_walk(&weighted) {
        Some(span) => jobs_over_span(&weighted, span),
        None => jobs_by_merging(&weighted),
    };
    let distinct_tiles_visited = jobs.iter().map(|j| j.groups.len()).sum();
    let tile_references = jobs.iter().map(|j| j.holders).sum();
    let stats = ExpectedMapStats {
        distinct_tiles_visited,
        tile_references,
        cells_visited: (distinct_tiles_visited * TILE_CELLS) as u64,
        summarized_tiles: 0,
        weighed_cells: 0,
    };
    (jobs, stats)
}

/// The grids the jobs are made of, with their weights: those of positive weight that
/// have room for a tile (a grid without room holds none).
fn weighted_grids<'a>(grids: &[&'a OccupancyGrid], w: &[f64]) -> Vec<(&'a OccupancyGrid, f64)> {
    grids
        .iter()
        .zip(w)
        .filter(|&(g, &wi)| wi > 0.0 && g.tile_span().is_some())
        .map(|(&g, &wi)| (g, wi))
        .collect()
}

/// How many times the grids' own slots the walk of [`span_to_walk`] may cover.
const WALK_SLACK: i64 = 4;

/// The union of the grids' slot spans, if asking every grid about every index in it
/// costs at most [`WALK_SLACK`] times the walks the grids would make of their own
/// slots; `None` if the grids lie so far apart that most of it would be the empty
/// space between them (or if no grid has room for a tile), where their lists of
/// tiles are merged instead. A filter's particles map one region, so for them it is
/// the walk, which gives the jobs' order for free (merging by a sort was 8 % of the
/// measures on intel).
fn span_to_walk(weighted: &[(&OccupancyGrid, f64)]) -> Option<(TileIndex, TileIndex)> {
    let spans: Vec<(TileIndex, TileIndex)> =
        weighted.iter().filter_map(|(g, _)| g.tile_span()).collect();
    let area = |(lo, hi): (TileIndex, TileIndex)| {
        (i64::from(hi.x) - i64::from(lo.x) + 1) * (i64::from(hi.y) - i64::from(lo.y) + 1)
    };
    let union = spans.iter().copied().reduce(|(lo, hi), (a, b)| {
        let min = TileIndex {
            x: lo.x.min(a.x),
            y: lo.y.min(a.y),
        };
        let max = TileIndex {
            x: hi.x.max(b.x),
            y: hi.y.max(b.y),
        };
        (min, max)
    })?;
    // Each span is backed by a slot array, so their sum fits; the union of spans at
    // opposite ends of the lattice times thousands of grids may not.
    let own_slots: i64 = spans.iter().map(|&s| area(s)).sum();
    (area(union).saturating_mul(weighted.len() as i64) <= WALK_SLACK * own_slots).then_some(union)
}

/// Adds a particle's tile to its index's groups: few distinct tiles live at one
/// index, so a linear search beats hashing.
fn add_holder<'a>(job: &mut TileJob<'a>, tile: &'a Arc<Tile>, weight: f64) {
    job.holders += 1;
    match job
        .groups
        .iter_mut()
        .find(|(g, _)| std::ptr::eq(*g, Arc::as_ptr(tile)))
    {
        Some((_, w)) => *w += weight,
        None => job.groups.push((&**tile, weight)),
    }
}

/// [`tile_jobs`] by asking every grid for its tile at each index of `span`.
fn jobs_over_span<'a>(
    weighted: &[(&'a OccupancyGrid, f64)],
    (lo, hi): (TileIndex, TileIndex),
) -> Vec<TileJob<'a>> {
    let mut jobs = Vec::new();
    // One growing list for every index, copied out at its size where tiles were found
    // (the growth of a list per index was a fifth of this walk's samples).
    let mut job = TileJob::new(lo);
    for y in lo.y..=hi.y {
        for x in lo.x..=hi.x {
            job.index = TileIndex { x, y };
            job.groups.clear();
            job.holders = 0;
            for &(grid, weight) in weighted {
                if let Some(tile) = grid.tile(job.index) {
                    add_holder(&mut job, tile, weight);
                }
            }
            if job.holders > 0 {
                jobs.push(TileJob {
                    groups: job.groups.clone(),
                    ..job
                });
            }
        }
    }
    jobs
}

/// [`tile_jobs`] by merging the grids' lists of tiles.
fn jobs_by_merging<'a>(weighted: &[(&'a OccupancyGrid, f64)]) -> Vec<TileJob<'a>> {
    let mut references: Vec<(TileIndex, usize, &'a Arc<Tile>)> = Vec::new();
    for (i, (grid, _)) in weighted.iter().enumerate() {
        references.extend(grid.tiles().map(|(t, tile)| (t, i, tile)));
    }
    // Each grid lists its tiles row by row, so this stable sort merges one sorted
    // run per particle; (index, particle) is unique, so the order is total.
    references.sort_by_key(|&(t, i, _)| (t.y, t.x, i));
    let mut jobs: Vec<TileJob<'a>> = Vec::new();
    for &(index, particle, tile) in &references {
        if jobs.last().is_none_or(|j| j.index != index) {
            jobs.push(TileJob::new(index));
        }
        let job = jobs.last_mut().unwrap_or_else(|| unreachable!());
        add_holder(job, tile, weighted[particle].1);
    }
    jobs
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
    build: Build,
) -> (Vec<(TileIndex, EmTile)>, ExpectedMapSummary) {
    // A few pieces per thread, each run in order, so that each index can ask for the
    // next one's tiles while it is weighed; a few pieces balance the indices'
    // unequal costs.
    let pieces = 4 * rayon::current_num_threads();
    let outcomes: Vec<(Option<EmTile>, TileOutcome)> = jobs
        .par_chunks(jobs.len().div_ceil(pieces).max(1))
        .flat_map_iter(|chunk| {
            let mut scratch = Scratch::new();
            chunk.iter().enumerate().map(move |(i, job)| {
                // The next index's first rows, asked for while this one is weighed
                // (0.95 of the measures' CPU on fr-clinic, whose tiles come from
                // memory; 0.985 on intel).
                if let Some(next) = chunk.get(i + 1) {
                    kernel::prefetch_start(&next.groups, build);
                }
                let mut out = materialize.then(zeroed_tile);
                let outcome = expected_tile(build, &job.groups, out.as_deref_mut(), &mut scratch);
                (out, outcome)
            })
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
    let (tiles, summary) = run_jobs(&jobs, stats, resolution, true, Build::chosen());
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
    expected_map_summary_with(Kernel::chosen(), grids, weights)
}

/// A build of the expected-map pass that this processor runs (see [`kernel_build`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernel(Build);

impl Kernel {
    /// Every build this processor runs, the portable one first and the fastest last.
    pub fn available() -> Vec<Kernel> {
        Build::available().into_iter().map(Kernel).collect()
    }

    /// The build the pass runs by default ([`kernel_build`] names it).
    pub fn chosen() -> Kernel {
        Kernel(Build::chosen())
    }

    /// Its name, as [`kernel_build`] gives it and `EMSLAM_KERNEL` takes it.
    pub fn name(self) -> &'static str {
        self.0.name()
    }
}

/// [`expected_map_summary`] through the weighing of `kernel` rather than the chosen
/// one: the same figures, bit for bit, at that build's speed, so that the builds can be
/// timed against each other on the same particles in one process.
///
/// # Example
/// ```
/// use emslam_core::OccupancyGrid;
/// use emslam_core::expected::{Kernel, expected_map_summary_with};
/// use emslam_core::grid::tiles::CellIndex;
/// let mut a = OccupancyGrid::new(0.05);
/// a.set_log_odds(CellIndex { x: 0, y: 0 }, 90);
/// let mut b = a.clone();
/// b.set_log_odds(CellIndex { x: 1, y: 0 }, -90);
/// let bits: Vec<u64> = Kernel::available()
///     .into_iter()
///     .map(|k| {
///         let s = expected_map_summary_with(k, &[&a, &b], &[1.0, 3.0]).unwrap();
///         s.information.information_bits.to_bits()
///     })
///     .collect();
/// assert!(bits.iter().all(|&b| b == bits[0]));
/// ```
pub fn expected_map_summary_with(
    kernel: Kernel,
    grids: &[&OccupancyGrid],
    weights: &[f64],
) -> Result<ExpectedMapSummary, ExpectedMapError> {
    let w = check_inputs(grids, weights)?;
    let (jobs, stats) = tile_jobs(grids, &w);
    Ok(run_jobs(&jobs, stats, grids[0].resolution(), false, kernel.0).1)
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
    use crate::grid::cells::{LogOdds, p_occupied_table};

    /// A job as (index, [(tile address, weight bits)], holders), comparable.
    type JobRow = (TileIndex, Vec<(usize, u64)>, usize);

    fn job_list(jobs: &[TileJob<'_>]) -> Vec<JobRow> {
        jobs.iter()
            .map(|j| {
                let groups = j
                    .groups
                    .iter()
                    .map(|&(t, w)| (t as *const Tile as usize, w.to_bits()))
                    .collect();
                (j.index, groups, j.holders)
            })
            .collect()
    }

    proptest::proptest! {
        /// Walking the grids' slot span and merging their tile lists give the same
        /// jobs, groups, weights and order, on grids that share tiles, grids side by
        /// side and grids far apart (which `tile_jobs` merges rather than walk the
        /// space between).
        #[test]
        fn both_ways_to_the_jobs_agree(
            cells in proptest::collection::vec(((-200..200i32, -200..200i32), 0..4usize), 1..40),
            far in proptest::prelude::any::<bool>(),
            zero in 0..5usize,
        ) {
            let mut base = OccupancyGrid::new(0.1);
            base.set_log_odds(CellIndex { x: 0, y: 0 }, 20);
            // The far grid holds only far tiles (its slots would span the gap).
            let fourth = if far { OccupancyGrid::new(0.1) } else { base.clone() };
            let mut grids = [base.clone(), base.clone(), base, fourth];
            for &((x, y), g) in &cells {
                let shift = if far && g == 3 { 1 << 20 } else { 0 };
                grids[g].set_log_odds(CellIndex { x: x + shift, y: y - shift }, -30);
            }
            let refs: Vec<&OccupancyGrid> = grids.iter().collect();
            let w: Vec<f64> = (0..4).map(|i| if i == zero { 0.0 } else { 0.1 + i as f64 }).collect();
            let weighted = weighted_grids(&refs, &w);
            let merged = job_list(&jobs_by_merging(&weighted));
            let (jobs, stats) = tile_jobs(&refs, &w);
            proptest::prop_assert_eq!(&job_list(&jobs), &merged);
            let holders: usize = merged.iter().map(|j| j.2).sum();
            proptest::prop_assert_eq!(stats.tile_references, holders);
            // The far grid, when it carries weight and holds a tile, is merged; grids
            // with one span (as a filter's are, near enough) are walked; where it
            // walks, the walk gives the merge's jobs.
            let far_and_weighted = far && zero != 3 && grids[3].tile_span().is_some();
            let one_span = weighted.windows(2).all(|p| p[0].0.tile_span() == p[1].0.tile_span());
            match span_to_walk(&weighted) {
                Some(span) => {
                    proptest::prop_assert!(!far_and_weighted);
                    proptest::prop_assert_eq!(job_list(&jobs_over_span(&weighted, span)), merged);
                }
                None => proptest::prop_assert!(far_and_weighted || !one_span),
            }
        }
    }

    #[test]
    fn a_filters_grids_are_walked_and_the_walk_is_the_merge() {
        let mut g = OccupancyGrid::new(0.1);
        for k in 0..5 {
            g.set_log_odds(
                CellIndex {
                    x: 70 * k,
                    y: -50 * k,
                },
                40,
            );
        }
        let mut h = g.clone();
        h.set_log_odds(CellIndex { x: 3, y: 3 }, -40);
        let weighted = [(&g, 0.5), (&h, 0.25), (&g, 0.25)];
        let span = span_to_walk(&weighted).expect("one region is walked");
        let walked = job_list(&jobs_over_span(&weighted, span));
        assert_eq!(walked, job_list(&jobs_by_merging(&weighted)));
        assert_eq!(walked.len(), 5);
        assert_eq!(walked.iter().map(|j| j.2).sum::<usize>(), 15);
    }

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
    fn weighed_cells_are_the_cells_where_tiles_differ() {
        let mut base = OccupancyGrid::new(0.05);
        for x in 0..64 {
            base.set_log_odds(CellIndex { x, y: 0 }, -40);
        }
        let shared = [base.clone(), base.clone()];
        let refs: Vec<&OccupancyGrid> = shared.iter().collect();
        let s = expected_map_summary(&refs, &[1.0, 2.0]).unwrap();
        assert_eq!(s.stats.weighed_cells, 0);
        // One cell rewritten in one row, three in another: those four are weighed.
        let mut other = base.clone();
        other.set_log_odds(CellIndex { x: 3, y: 0 }, 60);
        for x in 17..20 {
            other.set_log_odds(CellIndex { x, y: 5 }, 60);
        }
        let grids = [base, other];
        let refs: Vec<&OccupancyGrid> = grids.iter().collect();
        let s = expected_map_summary(&refs, &[1.0, 2.0]).unwrap();
        assert_eq!(s.stats.weighed_cells, 4);
    }

    /// The build chosen at run time (AVX-512 VBMI where the processor has it) and the
    /// portable build give the same bits, on tiles that differ in some cells, in whole
    /// rows, not at all, and where some particles hold no tile; the stored map's
    /// cells are the ones the sums were taken over.
    #[test]
    fn every_build_of_the_kernel_gives_the_same_bits() {
        let base = patterned_grid(-40..40, |x, y| ((x * 13 + y * 7) % 120) as i8);
        let mut grids = [
            base.clone(),
            base.clone(),
            base.clone(),
            base,
            OccupancyGrid::new(0.05),
        ];
        for (i, g) in grids.iter_mut().take(4).enumerate() {
            let i = i as i32;
            for x in -60..(10 * i) {
                g.set_log_odds(CellIndex { x, y: 3 * i }, (90 - 50 * i) as i8);
            }
            for y in -30..30 {
                g.set_log_odds(CellIndex { x: 5 + i, y }, (-100 + 30 * i) as i8);
            }
            // Contradicting cells whose mean lands on ½, and a cell rewritten with
            // its own value.
            g.set_log_odds(
                CellIndex { x: 20, y: 20 },
                if i % 2 == 0 { 60 } else { -60 },
            );
            g.set_log_odds(CellIndex { x: 21, y: 20 }, 33);
        }
        grids[4].set_log_odds(CellIndex { x: 70, y: 70 }, -127);
        let refs: Vec<&OccupancyGrid> = grids.iter().collect();
        for raw in [
            [0.1, 0.4, 0.2, 0.3, 0.0],
            [0.25, 0.25, 0.25, 0.25, 0.0],
            [0.1, 0.2, 0.1, 0.2, 0.4],
        ] {
            let w = normalized_weights(&raw, 5).unwrap();
            let (jobs, _) = tile_jobs(&refs, &w);
            assert!(jobs.iter().any(|j| j.groups.len() > 1));
            let mut scratch = Scratch::new();
            for job in &jobs {
                let portable = kernel::expected_tile_by(Build::Portable, &job.groups, &mut scratch);
                // Past the portable build, which comes first.
                for build in Build::available().into_iter().skip(1) {
                    let built = kernel::expected_tile_by(build, &job.groups, &mut scratch);
                    assert_eq!(built.em, portable.em, "{build:?} at {:?}", job.index);
                    assert_eq!(built.weighed_cells, portable.weighed_cells);
                    assert_eq!(
                        built.particle_information_bits.to_bits(),
                        portable.particle_information_bits.to_bits()
                    );
                }
                let dispatched = expected_tile(Build::chosen(), &job.groups, None, &mut scratch);
                assert_eq!(dispatched.em, portable.em);
            }
        }
    }

    /// One row of a tile derived from a reference row: how it differs.
    #[derive(Clone, Copy, Debug)]
    enum RowChange {
        /// Equal to the reference's row.
        Same,
        /// These columns set to this value (a few cells, as a scan writes them).
        Cells(u64, i8),
        /// Every cell from a seed: the tiles of lineages that split long ago.
        All(u8),
    }

    fn row_change() -> impl proptest::strategy::Strategy<Value = RowChange> {
        use proptest::prelude::*;
        prop_oneof![
            3 => Just(RowChange::Same),
            3 => (any::<u64>(), any::<i8>()).prop_map(|(m, v)| RowChange::Cells(m & m.rotate_left(7), v)),
            1 => any::<u8>().prop_map(RowChange::All),
        ]
    }

    proptest::proptest! {
        /// Every build of the weighing gives the portable one's bits, on tiles whose
        /// rows equal the reference's, differ in a few cells or in all, with the
        /// reference's values written back, some particles holding no tile, and
        /// every value of the table.
        #[test]
        fn every_build_gives_the_portable_bits_on_random_tiles(
            reference in proptest::collection::vec(proptest::prelude::any::<i8>(), TILE_CELLS),
            changes in proptest::collection::vec(
                proptest::collection::vec(row_change(), TILE_SIDE as usize),
                0..6,
            ),
            raw in proptest::collection::vec(0.0..1.0f64, 7),
            missing in 0.0..0.5f64,
        ) {
            let reference: [LogOdds; TILE_CELLS] = reference.try_into().unwrap();
            let mut tiles = vec![Tile::from_cells(reference)];
            for rows in &changes {
                let mut cells = reference;
                for (row, change) in rows.iter().enumerate() {
                    let cells = &mut cells[row * 64..row * 64 + 64];
                    match *change {
                        RowChange::Same => {}
                        RowChange::Cells(mask, v) => (0..64)
                            .filter(|c| mask >> c & 1 == 1)
                            .for_each(|c| cells[c] = v),
                        RowChange::All(s) => cells
                            .iter_mut()
                            .enumerate()
                            .for_each(|(c, x)| *x = (c as u8).wrapping_mul(s | 1) as i8),
                    }
                }
                tiles.push(Tile::from_cells(cells));
            }
            let total: f64 = raw[..tiles.len()].iter().sum::<f64>() + 1e-3;
            let scale = (1.0 - missing) / total;
            let groups: Vec<(&Tile, f64)> = tiles
                .iter()
                .zip(&raw)
                .map(|(t, &w)| (t, (w + 1e-3 / tiles.len() as f64) * scale))
                .collect();
            let mut scratch = Scratch::new();
            let portable = kernel::expected_tile_by(Build::Portable, &groups, &mut scratch);
            // Past the portable build, which comes first.
            for build in Build::available().into_iter().skip(1) {
                let built = kernel::expected_tile_by(build, &groups, &mut scratch);
                proptest::prop_assert_eq!(built.em, portable.em, "{:?}", build);
                proptest::prop_assert_eq!(built.weighed_cells, portable.weighed_cells);
            }
        }
    }

    #[test]
    fn a_named_build_is_chosen_only_where_it_runs() {
        let available = Build::available();
        let fastest = *available.last().unwrap();
        assert_eq!(Build::select(None), fastest);
        assert_eq!(Build::select(Some("no such build")), fastest);
        for name in ["portable", "avx2", "avx512-vbmi"] {
            let chosen = Build::select(Some(name));
            match available.iter().find(|b| b.name() == name) {
                Some(&build) => assert_eq!(chosen, build),
                None => assert_eq!(chosen, fastest, "{name} does not run here"),
            }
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

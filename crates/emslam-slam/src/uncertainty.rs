//! The uncertainty of the filter after a step: the expected-map measures of Blanco et
//! al. (2008) and the measures the paper compares them with (section 5, Fig. 8 e–h),
//! all from one particle set in one call, [`measure`].
//!
//! | measure | definition | dimensions |
//! |---|---|---|
//! | EMI, EMMI | `I(EM)` and `MI(EM)` of the expected map, eq. (6), bits and bits/cell | map cells |
//! | path entropy | Gaussian fitted to the particles' poses at each update of their paths, entropy `½ ln((2πe)^d \|Σ\|)` (eq. 12) averaged along the path, nats | x, y, θ (also reported for x, y alone) |
//! | joint entropy | eq. (11): path entropy + `Σᵢ wᵢ H(mᵢ)`, nats | poses and map cells |
//! | N_eff | `1 / Σ wᵢ²` | weights |
//! | particle area | area of the 99.7 % ellipse of the Gaussian fitted to the current x, y | x, y |
//!
//! **Which dimensions, and why.** The path entropy is the entropy of `x₁:ₖ`, and the
//! paper's `x` is the pose `[x y φ]ᵀ` (section 3.1), so it is fitted in x, y and θ.
//! Heading is also what makes particle maps disagree: a 1° heading error moves a wall
//! 10 m away by 17 cm, more than the particles' spread in position usually is, so an
//! x–y path entropy would miss the main source of the inconsistency the EM sees. The
//! paper's numbers for the path entropy (1 mm in x and y ⇒ −10.98 nats) are 2-D, so
//! the x–y entropy is reported too ([`StepMeasures::path_entropy_xy_nats`]); it is not
//! part of the joint entropy. Positions are in metres and headings in radians, so the
//! minimum standard deviation that keeps a collapsed cloud finite (section 5.1.2) has
//! one value per unit ([`UncertaintyConfig::path_min_std_m`], 1 mm, and
//! [`UncertaintyConfig::min_angle_std_rad`], 1 mrad): θ is scaled by their ratio
//! before the principal axes are floored, and the Jacobian of the scaling is taken
//! out again, so a collapsed cloud has exactly `½ ln((2πe)³ σ²ₓ σ²ᵧ σ²_θ)` with the
//! floors. The particle area is a position area, so it uses x and y only, as in
//! Fig. 8(h).
//!
//! **The region of the map term.** A map's entropy depends on the cells it is summed
//! over (section 4). Here `H(mᵢ)` is summed over the same cells for every particle:
//! by default ([`JointMapRegion::AllocatedTiles`]) every cell of every tile that any
//! particle carrying weight has allocated (the tiles of the expected map), with the
//! cells of tiles a particle lacks counting as unknown (1 bit). So the term does not
//! depend on which tiles a particle happens to have allocated, only on what it
//! observed; it does grow by up to 4096 bits (one tile) when exploration allocates a
//! tile. [`JointMapRegion::Rect`] fixes the region instead, for comparisons over time
//! in one environment.
//!
//! **Cost.** One pass over the distinct tiles (`Arc` pointers) gives the EM's
//! figures and, from the same cells, `Σᵢ wᵢ I(mᵢ)`
//! ([`emslam_core::expected::expected_map_summary`]; a tile every particle shares is
//! answered from its remembered summary without reading its cells); over the EM's
//! tiles `R`,
//! `Σᵢ wᵢ H(mᵢ) = |R| − Σᵢ wᵢ I(mᵢ)`, so the joint entropy's map term costs nothing
//! more. (With a fixed rectangle, the entropy of each distinct tile inside it is
//! computed once and weighted by the summed weights of the particles holding it.)
//! The particles' own map information `I(mᵢ)` is read from their tiles, which keep
//! it through every write ([`Tile::information_bits`]), so that pass does not look
//! it up cell by cell. The EM is not stored unless asked for ([`measure_with_map`]);
//! `emslam map` measures through a [`Measurer`].
//! The path entropy walks the trajectory tree one update at a time from the
//! particles' newest nodes, merging particles as their histories meet (nodes are
//! shared), and stops walking once one node is left: every older update then has a
//! single pose, whose floored entropy is a constant. [`measure`] caches nothing
//! across steps, so its figures depend only on the particle set. A [`Measurer`]
//! keeps the walk's plan (which poses each level fits, where each weight goes; it
//! depends on the tree and on which particles carry weight, not on the weights'
//! values) from one update to the next and adds
//! the newest level to it, where a walk chases a pointer per lineage and level back
//! to where the lineages meet, over a thousand levels deep by the end of intel; the
//! figures are the same bits.
//!
//! Every sum runs in a fixed order (particle order, then tile order), so the figures
//! are bitwise identical whatever the number of threads.

use std::collections::HashMap;
use std::fmt;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::Arc;

use rayon::prelude::*;

use emslam_core::expected::{
    ExpectedMap, ExpectedMapError, ExpectedMapSummary, WeightError, expected_map_summary,
    expected_map_with_summary, normalized_weights,
};
use emslam_core::gaussian::{
    area_997, fit_gaussian_2d, gaussian_entropy_2d, gaussian_entropy_3d_of_points,
};
use emslam_core::grid::CellRect;
use emslam_core::grid::tiles::{Tile, TileIndex};
use emslam_core::information::{EntropyRegion, tile_entropy_bits};
use emslam_core::prefetch::prefetch;
use emslam_core::{OccupancyGrid, Pose2, normalize_angle};

use crate::filter::{Particle, Rbpf};
use crate::trajectory::TrajectoryNode;

/// Cells over which the map term `Σᵢ wᵢ H(mᵢ)` of the joint entropy is summed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum JointMapRegion {
    /// Every cell of every tile allocated by at least one particle with non-zero
    /// weight (the union of the particles' tile rectangles, i.e. the tiles of the
    /// expected map), the same cells for every particle.
    #[default]
    AllocatedTiles,
    /// A fixed rectangle of cells (inclusive corners); cells outside a particle's
    /// tiles count as unknown.
    Rect(CellRect),
}

/// Parameters of [`measure`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UncertaintyConfig {
    /// Floor on each principal standard deviation of the position part of the fitted
    /// pose Gaussians, metres (the paper's 1 mm, section 5.1.2), so the entropy of
    /// a collapsed cloud stays finite.
    pub path_min_std_m: f64,
    /// Floor on the heading standard deviation, radians (1 mrad by default).
    pub min_angle_std_rad: f64,
    /// Region of the joint entropy's map term.
    pub joint_map_region: JointMapRegion,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        UncertaintyConfig {
            path_min_std_m: 1e-3,
            min_angle_std_rad: 1e-3,
            joint_map_region: JointMapRegion::AllocatedTiles,
        }
    }
}

impl UncertaintyConfig {
    /// Checks that both floors are finite and positive.
    pub fn validate(&self) -> Result<(), MeasureError> {
        for (name, v) in [
            ("path_min_std_m", self.path_min_std_m),
            ("min_angle_std_rad", self.min_angle_std_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(MeasureError::Config(format!(
                    "{name} must be finite and > 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// Every uncertainty measure of one particle set (see the module docs for the
/// definitions and dimensions).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StepMeasures {
    /// Number of particles.
    pub particles: usize,
    /// EMI: information of the expected map, bits.
    pub emi_bits: f64,
    /// EMMI: mean information of the expected map, bits per observed cell, in [0, 1].
    pub emmi: f64,
    /// Observed cells of the expected map (`N_obs`).
    pub em_observed_cells: u64,
    /// Area of those cells, m².
    pub em_area_m2: f64,
    /// Distinct tiles the expected map read.
    pub em_distinct_tiles: usize,
    /// Expected-map cells weighed one by one because the particles' tiles differ
    /// there ([`emslam_core::expected::ExpectedMapStats::weighed_cells`]): what the
    /// expected map's cost follows.
    pub em_weighed_cells: u64,
    /// Joint path–map entropy, eq. (11): `joint_path_term_nats + joint_map_term_nats`.
    pub joint_entropy_nats: f64,
    /// The path term of eq. (11): equal to [`StepMeasures::path_entropy_nats`], kept
    /// apart so that the joint entropy's two terms read side by side.
    pub joint_path_term_nats: f64,
    /// The map term of eq. (11), `Σᵢ wᵢ H(mᵢ)` over the configured region, nats.
    pub joint_map_term_nats: f64,
    /// Cells in the map term's region.
    pub joint_map_region_cells: u64,
    /// Path entropy over (x, y, θ), averaged along the path, nats.
    pub path_entropy_nats: f64,
    /// Path entropy over (x, y) only, averaged along the path, nats (the paper's 2-D
    /// figures, e.g. −10.98 for a cloud collapsed to the 1 mm floor).
    pub path_entropy_xy_nats: f64,
    /// Updates the path entropy averages over (path length).
    pub path_updates: usize,
    /// Effective sample size `1 / Σ wᵢ²`, in [1, M].
    pub n_eff: f64,
    /// Area of the 99.7 % ellipse of the x–y Gaussian of the current poses, m².
    pub particle_area_m2: f64,
}

/// Why the measures of a particle set cannot be computed.
#[derive(Debug, Clone, PartialEq)]
pub enum MeasureError {
    /// There are no particles (no scan was processed).
    NoParticles,
    /// The particle weights are unusable (NaN log-weights, all zero).
    Weights(WeightError),
    /// The particles' grids do not combine (different resolutions).
    Map(ExpectedMapError),
    /// An [`UncertaintyConfig`] value is out of range.
    Config(String),
}

impl fmt::Display for MeasureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeasureError::NoParticles => write!(f, "the filter has no particles yet"),
            MeasureError::Weights(e) => write!(f, "invalid particle weights: {e}"),
            MeasureError::Map(e) => write!(f, "cannot build the expected map: {e}"),
            MeasureError::Config(m) => write!(f, "invalid uncertainty configuration: {m}"),
        }
    }
}

impl std::error::Error for MeasureError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            MeasureError::Weights(e) => Some(e),
            MeasureError::Map(e) => Some(e),
            MeasureError::NoParticles | MeasureError::Config(_) => None,
        }
    }
}

impl From<WeightError> for MeasureError {
    fn from(e: WeightError) -> Self {
        MeasureError::Weights(e)
    }
}

impl From<ExpectedMapError> for MeasureError {
    fn from(e: ExpectedMapError) -> Self {
        MeasureError::Map(e)
    }
}

/// Every measure of the filter's current particle set.
///
/// # Errors
/// [`MeasureError::NoParticles`] before the first scan; [`MeasureError::Config`] for
/// a bad configuration.
///
/// # Example
/// ```
/// use emslam_core::{LaserScan, Pose2};
/// use emslam_slam::uncertainty::{UncertaintyConfig, measure};
/// use emslam_slam::{Rbpf, RbpfConfig};
/// let mut filter = Rbpf::new(RbpfConfig { particles: 4, ..RbpfConfig::default() }).unwrap();
/// let scan = LaserScan {
///     angle_start: -1.5, angle_step: 0.01, ranges: vec![3.0; 300], no_return_range: 80.0,
/// };
/// filter.process(Pose2::IDENTITY, Pose2::IDENTITY, &scan);
/// let m = measure(&filter, &UncertaintyConfig::default()).unwrap();
/// assert_eq!(m.n_eff, 4.0); // one scan: identical particles, uniform weights
/// assert!(m.emmi > 0.0 && m.emmi <= 1.0);
/// assert!((m.path_entropy_xy_nats + 10.98).abs() < 0.01); // collapsed to the floor
/// ```
pub fn measure(filter: &Rbpf, config: &UncertaintyConfig) -> Result<StepMeasures, MeasureError> {
    measure_particles(filter.particles(), config, false).map(|(m, _)| m)
}

/// Like [`measure`], also returning the expected map it built (for images).
pub fn measure_with_map(
    filter: &Rbpf,
    config: &UncertaintyConfig,
) -> Result<(StepMeasures, ExpectedMap), MeasureError> {
    let (m, em) = measure_particles(filter.particles(), config, true)?;
    let em = em.unwrap_or_else(|| unreachable!("keep_map builds the map"));
    Ok((m, em))
}

/// The measures of any particle set (weights from the particles' `log_weight`,
/// normalised here), with its expected map if `keep_map` (building it costs a
/// little more than measuring it alone).
pub fn measure_particles(
    particles: &[Particle],
    config: &UncertaintyConfig,
    keep_map: bool,
) -> Result<(StepMeasures, Option<ExpectedMap>), MeasureError> {
    measure_from(
        particles,
        config,
        |grids, weights| {
            if keep_map {
                expected_map_with_summary(grids, weights).map(|(em, s)| (Some(em), s))
            } else {
                expected_map_summary(grids, weights).map(|s| (None, s))
            }
        },
        |weights| path_entropy(particles, weights, config),
    )
}

/// Every measure of one particle set after another, as a filter steps (what
/// `emslam map` calls after every update): [`measure`] with its configuration
/// checked once.
///
/// It keeps the path entropy's walk from one update to the next (the same bits as a
/// fresh walk; on intel's whole log the measures' CPU is 0.84 of [`measure`]'s on the
/// same particle sets). It measures the expected map with the stateless pass
/// ([`emslam_core::expected::expected_map_summary`]). Keeping block state from one
/// step to the next was tried and dropped: every particle weight changes at every
/// step, so every cell where the particles disagree is weighed again anyway, and the
/// bookkeeping cost more than the reads it saved (intel, first 700 updates: 25.7–27.0 %
/// of the mapping CPU with the state, 22.2–22.5 % without; fr-clinic, whole log:
/// 292 % against 260 %).
///
/// # Example
/// ```
/// use emslam_core::{LaserScan, Pose2};
/// use emslam_slam::uncertainty::{Measurer, UncertaintyConfig, measure};
/// use emslam_slam::{Rbpf, RbpfConfig};
/// let mut filter = Rbpf::new(RbpfConfig { particles: 4, ..RbpfConfig::default() }).unwrap();
/// let mut measurer = Measurer::new(UncertaintyConfig::default()).unwrap();
/// let scan = LaserScan {
///     angle_start: -1.5, angle_step: 0.01, ranges: vec![3.0; 300], no_return_range: 80.0,
/// };
/// for i in 0..3 {
///     filter.process(Pose2::new(0.2 * i as f64, 0.0, 0.0), Pose2::IDENTITY, &scan);
///     let m = measurer.measure(&filter).unwrap();
///     let fresh = measure(&filter, &UncertaintyConfig::default()).unwrap();
///     assert!((m.emi_bits - fresh.emi_bits).abs() <= 1e-9 * fresh.emi_bits);
/// }
/// ```
pub struct Measurer {
    config: UncertaintyConfig,
    /// The path walk of the last particle set measured, kept up to date a level at
    /// a time ([`PathPlan::update`]).
    plan: Option<PathPlan>,
}

impl Measurer {
    /// A measurer with no history.
    ///
    /// # Errors
    /// [`MeasureError::Config`] for a bad configuration.
    pub fn new(config: UncertaintyConfig) -> Result<Self, MeasureError> {
        config.validate()?;
        Ok(Measurer { config, plan: None })
    }

    /// The configuration it measures with.
    pub fn config(&self) -> &UncertaintyConfig {
        &self.config
    }

    /// Every measure of the filter's current particle set.
    ///
    /// # Errors
    /// As [`measure`].
    pub fn measure(&mut self, filter: &Rbpf) -> Result<StepMeasures, MeasureError> {
        self.measure_particles(filter.particles())
    }

    /// Every measure of a particle set (the filter's, as it steps).
    ///
    /// # Errors
    /// As [`measure_particles`].
    pub fn measure_particles(
        &mut self,
        particles: &[Particle],
    ) -> Result<StepMeasures, MeasureError> {
        let Measurer { config, plan } = self;
        measure_from(
            particles,
            config,
            |grids, weights| expected_map_summary(grids, weights).map(|s| (None, s)),
            |weights| {
                let updated = PathPlan::update(plan.take(), particles, weights);
                let path = updated.run(weights, config);
                *plan = Some(updated);
                path
            },
        )
        .map(|(m, _)| m)
    }
}

type EmPass = Result<(Option<ExpectedMap>, ExpectedMapSummary), ExpectedMapError>;

/// The measures of a particle set, with its expected-map pass done by `em_pass`
/// (on the grids and the normalised weights) and its path entropies by `path_pass`
/// (on the normalised weights).
fn measure_from(
    particles: &[Particle],
    config: &UncertaintyConfig,
    em_pass: impl FnOnce(&[&OccupancyGrid], &[f64]) -> EmPass + Send,
    path_pass: impl FnOnce(&[f64]) -> PathEntropy + Send,
) -> Result<(StepMeasures, Option<ExpectedMap>), MeasureError> {
    config.validate()?;
    if particles.is_empty() {
        return Err(MeasureError::NoParticles);
    }
    let raw: Vec<f64> = particles.iter().map(|p| p.log_weight.exp()).collect();
    let weights = normalized_weights(&raw, particles.len())?;

    let grids: Vec<&OccupancyGrid> = particles.iter().map(|p| &p.grid).collect();
    // The path walk is serial; it runs beside the (parallel) expected-map pass.
    let (em, path) = rayon::join(|| em_pass(&grids, &weights), || path_pass(&weights));
    let (em, summary) = em?;
    let em_info = summary.information;
    let map_term = match config.joint_map_region {
        // Over the expected map's tiles, Σᵢ wᵢ H(mᵢ) = |R| − Σᵢ wᵢ I(mᵢ), and the EM
        // pass has just summed the second term.
        JointMapRegion::AllocatedTiles => MapTerm {
            entropy_bits: em_info.region_cells as f64 - summary.weighted_particle_information_bits,
            region_cells: em_info.region_cells,
        },
        JointMapRegion::Rect(rect) => map_entropy_in_rect(&grids, &weights, rect),
    };

    let positions: Vec<[f64; 2]> = particles
        .iter()
        .map(|p| [p.world_from_robot.x, p.world_from_robot.y])
        .collect();
    let particle_area_m2 = area_997(&fit_gaussian_2d(&positions, &weights)?.cov);
    let sum_sq: f64 = weights.iter().map(|w| w * w).sum();

    let joint_map_term_nats = map_term.entropy_bits * std::f64::consts::LN_2;
    let measures = StepMeasures {
        particles: particles.len(),
        emi_bits: em_info.information_bits,
        emmi: em_info.mean_information,
        em_observed_cells: em_info.observed_cells,
        em_area_m2: em_info.observed_area_m2,
        em_distinct_tiles: summary.stats.distinct_tiles_visited,
        em_weighed_cells: summary.stats.weighed_cells,
        joint_entropy_nats: path.pose_nats + joint_map_term_nats,
        joint_path_term_nats: path.pose_nats,
        joint_map_term_nats,
        joint_map_region_cells: map_term.region_cells,
        path_entropy_nats: path.pose_nats,
        path_entropy_xy_nats: path.position_nats,
        path_updates: path.updates,
        // Weights sum to 1, so Σw² ∈ [1/M, 1]; the clamp only removes rounding.
        n_eff: (1.0 / sum_sq).clamp(1.0, particles.len() as f64),
        particle_area_m2,
    };
    Ok((measures, em))
}

/// `Σᵢ wᵢ H(mᵢ)` in bits, with the number of cells of the region.
struct MapTerm {
    entropy_bits: f64,
    region_cells: u64,
}

/// `Σᵢ wᵢ H(mᵢ)` over a rectangle, the same cells for every particle, reading each
/// distinct tile once: `|R| + Σ_g W_g (H_g − n_g)` (see the module docs). `weights`
/// sum to 1.
fn map_entropy_in_rect(grids: &[&OccupancyGrid], weights: &[f64], rect: CellRect) -> MapTerm {
    // Distinct tiles in order of first appearance (particle order, then the grid's
    // tile order), each with the summed weight of its holders.
    let mut slot_of: HashMap<*const Tile, usize> = HashMap::new();
    let mut groups: Vec<(TileIndex, &Tile, f64)> = Vec::new();
    for (grid, &w) in grids.iter().zip(weights) {
        for (t, tile) in grid.tiles() {
            let slot = *slot_of.entry(Arc::as_ptr(tile)).or_insert_with(|| {
                groups.push((t, &**tile, 0.0));
                groups.len() - 1
            });
            groups[slot].2 += w;
        }
    }
    let region_cells = rect_cells(&rect);
    let per_tile: Vec<(f64, u64)> = groups
        .par_iter()
        .map(|&(t, tile, _)| tile_entropy_bits(t, tile, EntropyRegion::Rect(rect)))
        .collect();
    // Sequential, in group order: the sum must not depend on rayon's split.
    let mut excess = 0.0;
    for ((_, _, w), (h, n)) in groups.iter().zip(&per_tile) {
        excess += w * (h - *n as f64);
    }
    MapTerm {
        entropy_bits: region_cells as f64 + excess,
        region_cells,
    }
}

fn rect_cells(r: &CellRect) -> u64 {
    let w = (r.max.x as i64 - r.min.x as i64 + 1).max(0) as u64;
    let h = (r.max.y as i64 - r.min.y as i64 + 1).max(0) as u64;
    w * h
}

/// A hasher for pointers: one multiplication (Fibonacci hashing). Addresses are
/// already unique; SipHash's protection against chosen keys buys nothing here and
/// costs most of the path walk.
#[derive(Default)]
struct PointerHasher(u64);

impl Hasher for PointerHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_usize(&mut self, n: usize) {
        self.0 = (n as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type NodeSlots = HashMap<*const TrajectoryNode, usize, BuildHasherDefault<PointerHasher>>;

/// Path entropies averaged along the path.
struct PathEntropy {
    /// Over (x, y, θ), nats.
    pose_nats: f64,
    /// Over (x, y), nats.
    position_nats: f64,
    /// Updates averaged over.
    updates: usize,
}

/// Entropies (x, y, θ) and (x, y), nats, of `poses` with weights proportional to
/// `weights` (`total` is their sum), with the floors of `config`.
///
/// One pass of weighted moments about the first pose (deviations from it are
/// small, so the moments lose nothing to cancellation). Headings are unwrapped around
/// the first heading (`wrap(θᵢ − θ₀)`, so a cloud straddling ±π is one cloud)
/// and fitted as numbers: the maximum-likelihood Gaussian of the unwrapped values.
/// For the spreads a filter has (far below π) this is the circular fit of
/// [`emslam_core::gaussian::fit_pose_gaussian`] without its two trigonometric calls
/// per pose, which dominated this walk.
fn level_entropies(
    poses: &[Pose2],
    weights: &[f64],
    total: f64,
    config: &UncertaintyConfig,
) -> (f64, f64) {
    let Some(&origin) = poses.first() else {
        return (f64::NAN, f64::NAN);
    };
    // θ is scaled so that its floor becomes the position floor; the scaling's
    // Jacobian (ln scale) is taken out of the entropy below.
    let scale = config.path_min_std_m / config.min_angle_std_rad;
    let mut mean = [0.0f64; 3];
    let mut second = [[0.0f64; 3]; 3];
    for (p, &w) in poses.iter().zip(weights) {
        let w = w / total;
        let d = [
            p.x - origin.x,
            p.y - origin.y,
            scale * normalize_angle(p.theta - origin.theta),
        ];
        // The upper triangle only: the matrix is symmetric, and the mirror half was
        // a third of the products of this accumulation, the walk's largest cost.
        for r in 0..3 {
            let wd = w * d[r];
            mean[r] += wd;
            for k in r..3 {
                second[r][k] += wd * d[k];
            }
        }
    }
    let mut cov = [[0.0f64; 3]; 3];
    for r in 0..3 {
        for k in r..3 {
            cov[r][k] = second[r][k] - mean[r] * mean[k];
            cov[k][r] = cov[r][k];
        }
    }
    let floor = config.path_min_std_m;
    // A level of two or three entries (29 % of intel's) has a singular covariance,
    // whose eigenvalues come in closed form.
    let pose = gaussian_entropy_3d_of_points(&cov, floor, poses.len()) - scale.ln();
    let position = gaussian_entropy_2d(&[[cov[0][0], cov[0][1]], [cov[1][0], cov[1][1]]], floor);
    (pose, position)
}

/// The path entropies of the particles (eq. 12 at each update, averaged): the walk
/// of [`PathPlan`], compiled and run at once.
fn path_entropy(
    particles: &[Particle],
    weights: &[f64],
    config: &UncertaintyConfig,
) -> PathEntropy {
    PathPlan::build(particles, weights).run(weights, config)
}

/// An entry whose weight goes nowhere: a node that reached the root, or a particle
/// without weight.
const LEAVES: usize = usize::MAX;

/// One level of a walk: each entry's pose and destination in the next level.
type Level = (Vec<Pose2>, Vec<usize>);

/// How the path entropy walks the particles' history, compiled from the trajectory
/// tree: which poses each level fits, and which entry of the next (older) level
/// each entry's weight goes to. It depends on the tree alone (and on which
/// particles carry weight), not on the weights, so a [`Measurer`] keeps it from
/// one measure to the next and only adds the levels since, where the walk itself
/// chases a pointer per lineage and level back to where the lineages meet (on
/// intel over a thousand levels deep by the end of the log: a fifth of the
/// measures' CPU over the whole log). It costs 32 bytes per lineage and level back
/// to that point, beside the tree's own nodes.
///
/// The walk goes back from the newest nodes one update at a time. At each level the
/// particles are grouped by node (shared history is fitted once, with the summed
/// weight); the nodes at the newest remaining update move to their parents, and
/// nodes that reach the root leave the walk. When one node is left, the remaining
/// levels hold one pose each, whose entropy is the floor's: they are counted, not
/// fitted. The filter gives every particle one node per update, so level `u` holds
/// every particle's pose at update `u`. Entries are in order of first appearance
/// (particle order, then the order of the entries they come from), which never
/// depends on addresses. Running a plan adds the same numbers in the same order as
/// walking the tree; a kept plan is the plan a fresh compile would give, because the
/// walk from a level depends on that level alone and the tree never changes under
/// it (the plan holds its newest nodes, so none of them or their ancestors can be
/// freed or mutated). Both rest on the trees being the filter's: every node's update
/// is later than its parent's ([`TrajectoryNode::update`]).
struct PathPlan {
    /// The newest level's nodes in walk order, held so that no other node can take
    /// their addresses while the plan compares pointers with them.
    newest: Vec<Arc<TrajectoryNode>>,
    /// The entry of each particle in the newest level (`LEAVES` for a particle
    /// without weight).
    particle_entries: Vec<usize>,
    /// Every fitted level's poses, oldest level first.
    poses: Vec<Pose2>,
    /// For each of `poses`, the entry of the next older level that takes its weight
    /// (`LEAVES` if none).
    destinations: Vec<usize>,
    /// Where each level starts in `poses`, oldest level first.
    starts: Vec<usize>,
    /// The node left alone when the walk ends there, and how many levels it and its
    /// ancestors count for.
    tail: Option<(Pose2, usize)>,
}

impl PathPlan {
    /// The newest level: the particles carrying weight grouped by node, in order of
    /// first appearance, and each particle's entry in it.
    fn newest_level(
        particles: &[Particle],
        weights: &[f64],
    ) -> (Vec<Arc<TrajectoryNode>>, Vec<usize>) {
        let mut nodes: Vec<Arc<TrajectoryNode>> = Vec::with_capacity(particles.len());
        let mut slot_of = NodeSlots::default();
        let entries = particles
            .iter()
            .zip(weights)
            .map(|(p, &w)| {
                // Zero-weight particles do not shape the fitted Gaussians.
                if w > 0.0 {
                    *slot_of.entry(Arc::as_ptr(&p.node)).or_insert_with(|| {
                        nodes.push(Arc::clone(&p.node));
                        nodes.len() - 1
                    })
                } else {
                    LEAVES
                }
            })
            .collect();
        (nodes, entries)
    }

    /// One step of the walk from `level`: where each entry's weight goes in the
    /// next level, and that level's nodes.
    fn step<'a>(
        level: &[&'a TrajectoryNode],
        slot_of: &mut NodeSlots,
    ) -> (Vec<usize>, Vec<&'a TrajectoryNode>) {
        let newest = level.iter().map(|n| n.update).max().unwrap_or(0);
        slot_of.clear();
        let mut next: Vec<&TrajectoryNode> = Vec::with_capacity(level.len());
        let mut slot = |node: &'a TrajectoryNode, next: &mut Vec<&'a TrajectoryNode>| {
            *slot_of
                .entry(node as *const TrajectoryNode)
                .or_insert_with(|| {
                    next.push(node);
                    next.len() - 1
                })
        };
        let destinations = level
            .iter()
            .map(|&node| {
                if node.update != newest {
                    slot(node, &mut next)
                } else if let Some(parent) = &node.parent {
                    // A parent that only this node holds (no other child, no particle)
                    // cannot meet another entry: no look-up needed. Between
                    // resamplings that is every parent, except where a kept plan
                    // holds it too (its newest level).
                    if Arc::strong_count(parent) == 1 {
                        next.push(parent);
                        next.len() - 1
                    } else {
                        slot(parent, &mut next)
                    }
                } else {
                    LEAVES
                }
            })
            .collect();
        (destinations, next)
    }

    /// Steps the walk from `level` while `go_on` says so: the levels it fitted, newest
    /// first (each entry's pose and destination), and the level it stopped at.
    fn walk<'a>(
        mut level: Vec<&'a TrajectoryNode>,
        mut go_on: impl FnMut(&[&'a TrajectoryNode]) -> bool,
    ) -> (Vec<Level>, Vec<&'a TrajectoryNode>) {
        let mut levels = Vec::new();
        let mut slot_of = NodeSlots::default();
        while go_on(&level) {
            let (destinations, next) = Self::step(&level, &mut slot_of);
            levels.push((
                level.iter().map(|n| n.world_from_robot).collect(),
                destinations,
            ));
            level = next;
        }
        (levels, level)
    }

    /// Appends `levels` (newest first, as [`PathPlan::walk`] gives them) as the
    /// plan's newest levels.
    fn append(&mut self, levels: Vec<Level>) {
        for (poses, destinations) in levels.into_iter().rev() {
            self.starts.push(self.poses.len());
            self.poses.extend(poses);
            self.destinations.extend(destinations);
        }
    }

    /// Compiles the walk from the particles' newest nodes.
    fn build(particles: &[Particle], weights: &[f64]) -> Self {
        let (newest, particle_entries) = Self::newest_level(particles, weights);
        let level = newest.iter().map(|n| &**n).collect();
        // A level of one node ends the walk: its ancestors are counted, not fitted.
        let (levels, last) = Self::walk(level, |l| l.len() > 1);
        let tail = last.first().map(|node| {
            let count = std::iter::successors(Some(*node), |n| n.parent.as_deref()).count();
            (node.world_from_robot, count)
        });
        let mut plan = PathPlan {
            newest,
            particle_entries,
            poses: Vec::new(),
            destinations: Vec::new(),
            starts: Vec::new(),
            tail,
        };
        plan.append(levels);
        plan
    }

    /// The plan for `particles`, this one brought up to date where it can be: kept
    /// as it is when their newest level is the one it starts from, given the levels
    /// in between when their walk steps onto that level (one per update, or more
    /// when updates went unmeasured, `--metrics-every K`), compiled afresh otherwise
    /// (after a resampling, say).
    fn update(plan: Option<Self>, particles: &[Particle], weights: &[f64]) -> Self {
        let Some(mut plan) = plan else {
            return Self::build(particles, weights);
        };
        let (newest, particle_entries) = Self::newest_level(particles, weights);
        let met = |level: &[&TrajectoryNode]| {
            plan.newest.len() == level.len()
                && plan
                    .newest
                    .iter()
                    .zip(level)
                    .all(|(x, y)| std::ptr::eq(&**x, *y))
        };
        // Each step moves the level's newest nodes back one update, so once the walk
        // is no newer than the plan's level without being it, it never will be.
        let planned = plan.newest.iter().map(|n| n.update).max();
        let level = newest.iter().map(|n| &**n).collect();
        let (levels, last) = Self::walk(level, |l| {
            !met(l) && l.len() > 1 && l.iter().map(|n| n.update).max() > planned
        });
        if !met(&last) {
            return Self::build(particles, weights);
        }
        plan.append(levels);
        plan.newest = newest;
        plan.particle_entries = particle_entries;
        plan
    }

    /// The path entropies with these weights (one per particle, as built).
    fn run(&self, weights: &[f64], config: &UncertaintyConfig) -> PathEntropy {
        let (mut pose_sum, mut position_sum, mut updates) = (0.0, 0.0, 0usize);
        let mut level_weights = vec![0.0f64; self.newest.len()];
        for (&entry, &w) in self.particle_entries.iter().zip(weights) {
            if entry != LEAVES {
                level_weights[entry] += w;
            }
        }
        let mut next_weights: Vec<f64> = Vec::with_capacity(self.newest.len());
        for (level, &start) in self.starts.iter().enumerate().rev() {
            let end = self
                .starts
                .get(level + 1)
                .copied()
                .unwrap_or(self.poses.len());
            // The levels are stored oldest first and run newest first, an order the
            // hardware does not follow: the level after next is asked for here (without:
            // 1.5 times this walk's time on intel, its poses' loads 40 % of its samples).
            if let Some(older) = level.checked_sub(2) {
                let (from, to) = (self.starts[older], self.starts[older + 1]);
                // Steps of 2 poses (48 bytes) and 8 destinations (64) skip no 64-byte line.
                self.poses[from..to].iter().step_by(2).for_each(prefetch);
                self.destinations[from..to]
                    .iter()
                    .step_by(8)
                    .for_each(prefetch);
            }
            // Nodes that have reached the root take their weight with them; the
            // survivors' weights are renormalised.
            let total: f64 = level_weights.iter().sum();
            let (pose, position) =
                level_entropies(&self.poses[start..end], &level_weights, total, config);
            pose_sum += pose;
            position_sum += position;
            updates += 1;
            let next_len = match level.checked_sub(1) {
                Some(older) => start - self.starts[older],
                None => usize::from(self.tail.is_some()),
            };
            next_weights.clear();
            next_weights.resize(next_len, 0.0);
            for (&to, &w) in self.destinations[start..end].iter().zip(&level_weights) {
                if to != LEAVES {
                    next_weights[to] += w;
                }
            }
            std::mem::swap(&mut level_weights, &mut next_weights);
        }
        if let Some((pose, count)) = self.tail {
            let (pose, position) = level_entropies(&[pose], &[1.0], 1.0, config);
            pose_sum += count as f64 * pose;
            position_sum += count as f64 * position;
            updates += count;
        }
        let n = updates.max(1) as f64;
        PathEntropy {
            pose_nats: pose_sum / n,
            position_nats: position_sum / n,
            updates,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use emslam_core::Pose2;
    use emslam_core::gaussian::CHI2_2DOF_997;
    use emslam_core::grid::tiles::{CellIndex, TILE_CELLS};
    use emslam_core::information::{cell_entropy_bits, grid_information};
    use std::f64::consts::{E, LN_2, PI, TAU};

    const RES: f64 = 0.1;

    fn particle(grid: OccupancyGrid, node: Arc<TrajectoryNode>, log_weight: f64) -> Particle {
        Particle {
            world_from_robot: node.world_from_robot,
            log_weight,
            path_log_likelihood: 0.0,
            grid,
            node,
        }
    }

    fn root() -> Arc<TrajectoryNode> {
        TrajectoryNode::child_of(None, Pose2::IDENTITY, 0)
    }

    /// A 20 × 10 block of free cells with an occupied row on top.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(RES);
        for x in 0..20 {
            for y in 0..10 {
                g.set_log_odds(CellIndex { x, y }, if y == 9 { 100 } else { -60 });
            }
        }
        g
    }

    fn uniform(particles: Vec<Particle>) -> Vec<Particle> {
        let lw = -(particles.len() as f64).ln();
        particles
            .into_iter()
            .map(|mut p| {
                p.log_weight = lw;
                p
            })
            .collect()
    }

    fn run(particles: &[Particle]) -> (StepMeasures, ExpectedMap) {
        let (m, em) = measure_particles(particles, &UncertaintyConfig::default(), true).unwrap();
        let (alone, none) =
            measure_particles(particles, &UncertaintyConfig::default(), false).unwrap();
        assert_eq!(m, alone, "the measures do not depend on keeping the map");
        assert!(none.is_none());
        (m, em.unwrap())
    }

    /// Entropy of a collapsed (x, y, θ) cloud at the default floors.
    fn pose_floor() -> f64 {
        0.5 * (3.0 * (TAU * E).ln() + 3.0 * (1e-6f64).ln())
    }

    #[test]
    fn two_identical_particles_give_their_map() {
        let g = room();
        let ps = uniform(vec![
            particle(g.clone(), root(), 0.0),
            particle(g.clone(), root(), 0.0),
        ]);
        let (m, em) = run(&ps);
        for (c, p) in em.cells() {
            assert!((p - g.p_occupied(c)).abs() < 1e-6, "{c:?}");
        }
        let info = grid_information(&g, EntropyRegion::AllocatedTiles);
        assert_eq!(m.em_observed_cells, info.observed_cells);
        assert!((m.emi_bits - info.information_bits).abs() < 1e-6);
        assert!((m.emmi - info.mean_information).abs() < 1e-9);
        assert_eq!(m.em_distinct_tiles, 1, "the shared tile is read once");
        assert_eq!(m.n_eff, 2.0);
        // Both maps share one tile, so the map term is that map's entropy.
        assert!((m.joint_map_term_nats - info.entropy_nats()).abs() < 1e-9);
        assert_eq!(m.particle_area_m2, 0.0);
    }

    #[test]
    fn n_eff_is_m_for_uniform_weights_and_one_for_a_single_survivor() {
        let g = room();
        let ps = uniform((0..7).map(|_| particle(g.clone(), root(), 0.0)).collect());
        assert!((run(&ps).0.n_eff - 7.0).abs() < 1e-12);
        let mut ps = ps;
        for (i, p) in ps.iter_mut().enumerate() {
            p.log_weight = if i == 3 { 0.0 } else { f64::NEG_INFINITY };
        }
        assert_eq!(run(&ps).0.n_eff, 1.0);
    }

    /// Fig. 7: the joint entropy's map term cannot tell consistent maps from
    /// contradictory ones; the EM can.
    #[test]
    fn fig7_contradiction_is_seen_by_the_em_only() {
        let c = CellIndex { x: 5, y: 5 };
        let base = room();
        let (mut free, mut occupied) = (base.clone(), base.clone());
        free.set_log_odds(c, -127);
        occupied.set_log_odds(c, 127);
        let contradictory = uniform(vec![
            particle(free.clone(), root(), 0.0),
            particle(occupied, root(), 0.0),
        ]);
        let consistent = uniform(vec![
            particle(free.clone(), root(), 0.0),
            particle(free.clone(), root(), 0.0),
        ]);
        let (mc, emc) = run(&contradictory);
        let (ms, ems) = run(&consistent);
        // The joint entropy's map term calls both certain (and equal) at that cell.
        assert!(cell_entropy_bits(127) < 0.02 && cell_entropy_bits(-127) < 0.02);
        assert!((mc.joint_map_term_nats - ms.joint_map_term_nats).abs() < 1e-4);
        assert!((mc.joint_entropy_nats - ms.joint_entropy_nats).abs() < 1e-4);
        // The EM: 0.5 (maximum entropy, unobserved) when they disagree, certain when not.
        assert!((emc.p(c) - 0.5).abs() < 1e-6);
        assert!(ems.p(c) < 0.01);
        assert_eq!(mc.em_observed_cells + 1, ms.em_observed_cells);
        assert!(mc.emi_bits < ms.emi_bits - 0.98);
        assert!(mc.emmi < ms.emmi);
    }

    #[test]
    fn the_map_term_ignores_which_tiles_a_particle_allocated() {
        let g = room();
        let mut padded = g.clone();
        // Allocate a far tile and leave it unknown.
        padded.set_log_odds(CellIndex { x: 500, y: 500 }, 0);
        assert_eq!(padded.allocated_tiles(), g.allocated_tiles() + 1);
        let other = {
            let mut o = g.clone();
            o.set_log_odds(CellIndex { x: 500, y: 501 }, 50);
            o
        };
        let a = run(&uniform(vec![
            particle(g.clone(), root(), 0.0),
            particle(other.clone(), root(), 0.0),
        ]))
        .0;
        let b = run(&uniform(vec![
            particle(padded, root(), 0.0),
            particle(other, root(), 0.0),
        ]))
        .0;
        assert_eq!(a.joint_map_region_cells, 2 * TILE_CELLS as u64);
        assert_eq!(a.joint_map_region_cells, b.joint_map_region_cells);
        assert!((a.joint_map_term_nats - b.joint_map_term_nats).abs() < 1e-9);
    }

    /// Section 5.1.2: 100 new cells (1 m² at 0.10 m) reduce the map entropy by
    /// 69.3 nats (less the small entropy a clamped cell keeps).
    #[test]
    fn hundred_certain_cells_remove_about_69_nats() {
        let r = CellRect {
            min: CellIndex { x: -50, y: -50 },
            max: CellIndex { x: 149, y: 149 },
        };
        let config = UncertaintyConfig {
            joint_map_region: JointMapRegion::Rect(r),
            ..UncertaintyConfig::default()
        };
        let g = room();
        let mut more = g.clone();
        for x in 30..40 {
            for y in 30..40 {
                more.set_log_odds(CellIndex { x, y }, 127);
            }
        }
        let before = measure_particles(&[particle(g, root(), 0.0)], &config, false)
            .unwrap()
            .0;
        let after = measure_particles(&[particle(more, root(), 0.0)], &config, false)
            .unwrap()
            .0;
        let drop = before.joint_map_term_nats - after.joint_map_term_nats;
        let expected = 100.0 * (1.0 - cell_entropy_bits(127)) * LN_2;
        assert!((drop - expected).abs() < 1e-9, "{drop}");
        assert!((drop - 69.3).abs() < 1.5, "{drop}");
        assert_eq!(before.joint_map_region_cells, 200 * 200);
    }

    /// Four particles at (±√2, 0), (0, ±√2): σx = σy = 1 m, headings equal.
    fn spread_particles(parent: Option<Arc<TrajectoryNode>>, update: usize) -> Vec<Particle> {
        let s = 2f64.sqrt();
        let g = room();
        uniform(
            [[s, 0.0], [-s, 0.0], [0.0, s], [0.0, -s]]
                .iter()
                .map(|p| {
                    let n = TrajectoryNode::child_of(
                        parent.clone(),
                        Pose2::new(p[0], p[1], 0.0),
                        update,
                    );
                    particle(g.clone(), n, 0.0)
                })
                .collect(),
        )
    }

    #[test]
    fn path_entropy_floors_and_the_papers_13_82() {
        // Collapsed: every particle on one node.
        let r = root();
        let g = room();
        let collapsed = uniform(
            (0..4)
                .map(|_| particle(g.clone(), r.clone(), 0.0))
                .collect(),
        );
        let m = run(&collapsed).0;
        assert!(
            (m.path_entropy_xy_nats + 10.98).abs() < 0.005,
            "{}",
            m.path_entropy_xy_nats
        );
        assert!((m.path_entropy_nats - pose_floor()).abs() < 1e-9);
        assert_eq!(m.joint_path_term_nats, m.path_entropy_nats);
        assert!(
            (m.joint_entropy_nats - m.joint_path_term_nats - m.joint_map_term_nats).abs() < 1e-9
        );
        assert_eq!(m.path_updates, 1);
        // Spread to σ = 1 m in x and y (one update, no history).
        let spread = spread_particles(None, 0);
        let s = run(&spread).0;
        assert!((s.path_entropy_xy_nats - (TAU * E).ln()).abs() < 1e-9);
        let reduction = s.path_entropy_xy_nats - m.path_entropy_xy_nats;
        assert!((reduction - 13.82).abs() < 0.005, "{reduction}");
        // Heading is still collapsed: the 3-D entropy moves by the same amount.
        assert!((s.path_entropy_nats - m.path_entropy_nats - reduction).abs() < 1e-9);
        // 99.7 % ellipse of a unit circle.
        assert!((s.particle_area_m2 - PI * CHI2_2DOF_997).abs() < 1e-9);
    }

    #[test]
    fn path_entropy_averages_along_a_shared_history() {
        // Updates 0..=9 shared by every particle, then update 10 spread out.
        let mut node = root();
        for u in 1..10 {
            node = TrajectoryNode::child_of(Some(node), Pose2::new(u as f64, 0.0, 0.0), u);
        }
        let ps = spread_particles(Some(node), 10);
        let m = run(&ps).0;
        assert_eq!(m.path_updates, 11);
        let floor_xy = gaussian_entropy_2d(&[[0.0; 2]; 2], 1e-3);
        let expected = (10.0 * floor_xy + (TAU * E).ln()) / 11.0;
        assert!((m.path_entropy_xy_nats - expected).abs() < 1e-9);
        let spread_pose = (TAU * E).ln() + 0.5 * ((TAU * E).ln() + (1e-6f64).ln());
        let expected = (10.0 * pose_floor() + spread_pose) / 11.0;
        assert!((m.path_entropy_nats - expected).abs() < 1e-9);
    }

    /// The path walk as it was before it was compiled into a [`PathPlan`] (a9d3e32,
    /// verbatim but for the Gaussian fit of a level, which is [`level_entropies`]
    /// for both): the oracle that kept and fresh plans must equal, bit for bit.
    fn old_level_entropies(
        nodes: &[(&TrajectoryNode, f64)],
        total: f64,
        config: &UncertaintyConfig,
    ) -> (f64, f64) {
        let poses: Vec<Pose2> = nodes.iter().map(|(n, _)| n.world_from_robot).collect();
        let weights: Vec<f64> = nodes.iter().map(|&(_, w)| w).collect();
        level_entropies(&poses, &weights, total, config)
    }

    /// The walk itself.
    fn old_path_entropy(
        particles: &[Particle],
        weights: &[f64],
        config: &UncertaintyConfig,
    ) -> PathEntropy {
        fn push<'a>(
            frontier: &mut Vec<(&'a TrajectoryNode, f64)>,
            slot_of: &mut NodeSlots,
            node: &'a TrajectoryNode,
            w: f64,
        ) {
            let slot = *slot_of
                .entry(node as *const TrajectoryNode)
                .or_insert_with(|| {
                    frontier.push((node, 0.0));
                    frontier.len() - 1
                });
            frontier[slot].1 += w;
        }
        let mut frontier: Vec<(&TrajectoryNode, f64)> = Vec::with_capacity(particles.len());
        let mut slot_of = NodeSlots::default();
        for (p, &w) in particles.iter().zip(weights) {
            if w > 0.0 {
                push(&mut frontier, &mut slot_of, &p.node, w);
            }
        }
        let (mut pose_sum, mut position_sum, mut updates) = (0.0, 0.0, 0usize);
        let mut next: Vec<(&TrajectoryNode, f64)> = Vec::with_capacity(frontier.len());
        while !frontier.is_empty() {
            if let [(node, _)] = frontier[..] {
                let (pose, position) = old_level_entropies(&[(node, 1.0)], 1.0, config);
                let levels = std::iter::successors(Some(node), |n| n.parent.as_deref()).count();
                pose_sum += levels as f64 * pose;
                position_sum += levels as f64 * position;
                updates += levels;
                break;
            }
            let total: f64 = frontier.iter().map(|e| e.1).sum();
            let (pose, position) = old_level_entropies(&frontier, total, config);
            pose_sum += pose;
            position_sum += position;
            updates += 1;
            let newest = frontier.iter().map(|e| e.0.update).max().unwrap_or(0);
            slot_of.clear();
            next.clear();
            for &(node, w) in &frontier {
                if node.update != newest {
                    push(&mut next, &mut slot_of, node, w);
                } else if let Some(parent) = &node.parent {
                    if Arc::strong_count(parent) == 1 {
                        next.push((parent, w));
                    } else {
                        push(&mut next, &mut slot_of, parent, w);
                    }
                }
            }
            std::mem::swap(&mut frontier, &mut next);
        }
        let n = updates.max(1) as f64;
        PathEntropy {
            pose_nats: pose_sum / n,
            position_nats: position_sum / n,
            updates,
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]
        /// A measurer keeps the path walk from one update to the next; kept and fresh
        /// plans must give bit for bit what the tree walk gives, on forests of every
        /// shape the filter's trees can take (several roots, nodes that wait a level,
        /// lineages ending at a root while others go on, shared nodes, headings near
        /// ±π), through resamplings that change the particle count, zero weights,
        /// updates left unmeasured, particle sets measured twice.
        #[test]
        fn kept_and_fresh_path_walks_give_what_the_tree_walk_gives(
            particles in 1..8usize,
            seed in proptest::prelude::any::<u64>(),
            p_stale in 0..40u64,
            p_newroot in 0..15u64,
            p_resample in 0..40u64,
            p_zero in 0..40u64,
            skip in 0..4u64,
        ) {
            let g = room();
            let mut state = seed | 1;
            let mut next = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state
            };
            let config = UncertaintyConfig::default();
            let mut measurer = Measurer::new(config).unwrap();
            let mut nodes: Vec<Arc<TrajectoryNode>> = (0..particles).map(|i| {
                if i % 2 == 0 { root() } else { TrajectoryNode::child_of(None, Pose2::new(0.5, 0.0, 0.0), 0) }
            }).collect();
            let mut update = 0usize;
            for _ in 1..100 {
                update += 1 + (next() % 4 == 0 && skip > 0) as usize * (next() % (skip + 1)) as usize;
                if next() % 100 < p_resample {
                    let old = nodes.clone();
                    let mut idx: Vec<usize> = (0..nodes.len()).map(|_| next() as usize % old.len()).collect();
                    if next() % 2 == 0 { idx.sort(); }
                    if next() % 5 == 0 { idx.push(next() as usize % old.len()); }
                    if idx.len() > 1 && next() % 5 == 0 { idx.pop(); }
                    nodes = idx.iter().map(|&i| Arc::clone(&old[i])).collect();
                }
                for n in &mut nodes {
                    let r = next();
                    if r % 100 < p_stale {
                        continue; // this particle's node waits
                    }
                    let pose = Pose2::new(
                        update as f64 * 0.1 + (r % 1000) as f64 * 1e-4,
                        ((r >> 10) % 1000) as f64 * 1e-4,
                        ((r >> 20) % 1000) as f64 * 1e-3 + if (r >> 40) % 7 == 0 { 3.1 } else { 0.0 },
                    );
                    let parent = if (r >> 32) % 100 < p_newroot { None } else { Some(Arc::clone(n)) };
                    *n = TrajectoryNode::child_of(parent, pose, update);
                }
                let ps: Vec<Particle> = nodes
                    .iter()
                    .enumerate()
                    .map(|(i, n)| {
                        let r = next();
                        let lw = if i > 0 && r % 100 < p_zero { f64::NEG_INFINITY } else { -(((r >> 8) % 7) as f64) };
                        particle(g.clone(), Arc::clone(n), lw)
                    })
                    .collect();
                if next() % 6 == 0 {
                    continue;
                }
                for _ in 0..1 + next() % 2 {
                    let raw: Vec<f64> = ps.iter().map(|p| p.log_weight.exp()).collect();
                    let w = normalized_weights(&raw, ps.len()).unwrap();
                    let o = old_path_entropy(&ps, &w, &config);
                    let kept = measurer.measure_particles(&ps).unwrap();
                    let (fresh, _) = measure_particles(&ps, &config, false).unwrap();
                    for m in [kept, fresh] {
                        proptest::prop_assert_eq!(m.path_entropy_nats.to_bits(), o.pose_nats.to_bits());
                        proptest::prop_assert_eq!(m.path_entropy_xy_nats.to_bits(), o.position_nats.to_bits());
                        proptest::prop_assert_eq!(m.path_updates, o.updates);
                    }
                }
            }
        }
    }

    #[test]
    fn heading_spread_counts_in_the_pose_entropy_only() {
        let g = room();
        let at_headings = |headings: &[f64]| {
            uniform(
                headings
                    .iter()
                    .map(|&t| {
                        particle(
                            g.clone(),
                            TrajectoryNode::child_of(None, Pose2::new(0.0, 0.0, t), 0),
                            0.0,
                        )
                    })
                    .collect(),
            )
        };
        let m = run(&at_headings(&[0.1, -0.1, 0.1, -0.1])).0;
        assert!((m.path_entropy_xy_nats + 10.98).abs() < 0.005);
        // σθ = 0.1 rad instead of the 1 mrad floor: ln(100) more.
        assert!((m.path_entropy_nats - pose_floor() - 100f64.ln()).abs() < 1e-9);
        // Headings across ±π are not spread.
        let m = run(&at_headings(&[PI - 0.1, -PI + 0.1])).0;
        assert!((m.path_entropy_nats - pose_floor() - 100f64.ln()).abs() < 1e-6);
    }

    #[test]
    fn errors() {
        let c = UncertaintyConfig::default();
        assert_eq!(
            measure_particles(&[], &c, false).unwrap_err(),
            MeasureError::NoParticles
        );
        let bad = UncertaintyConfig {
            path_min_std_m: 0.0,
            ..c
        };
        let p = vec![particle(room(), root(), 0.0)];
        assert!(matches!(
            measure_particles(&p, &bad, false),
            Err(MeasureError::Config(_))
        ));
        let mut nan = p.clone();
        nan[0].log_weight = f64::NAN;
        assert!(matches!(
            measure_particles(&nan, &c, false),
            Err(MeasureError::Weights(_))
        ));
    }

    #[test]
    fn a_real_filter_step() {
        use crate::config::RbpfConfig;
        use emslam_core::LaserScan;
        let mut filter = Rbpf::new(RbpfConfig {
            particles: 6,
            ..RbpfConfig::default()
        })
        .unwrap();
        let scan = LaserScan {
            angle_start: -1.5,
            angle_step: 0.01,
            ranges: vec![3.0; 300],
            no_return_range: 80.0,
        };
        for i in 0..6 {
            filter.process(Pose2::new(0.3 * i as f64, 0.0, 0.0), Pose2::IDENTITY, &scan);
        }
        let (m, em) = measure_with_map(&filter, &UncertaintyConfig::default()).unwrap();
        assert_eq!(m.particles, 6);
        assert_eq!(m.path_updates, filter.updates());
        assert!((1.0..=6.0).contains(&m.n_eff));
        assert!((0.0..=1.0).contains(&m.emmi) && m.emmi > 0.0, "{m:?}");
        assert!(m.joint_entropy_nats.is_finite() && m.particle_area_m2.is_finite());
        assert_eq!(
            em.information(EntropyRegion::AllocatedTiles).observed_cells,
            m.em_observed_cells
        );
    }
}

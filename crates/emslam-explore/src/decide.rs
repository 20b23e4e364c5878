//! One decision: candidates, predictions, utilities and the choice.
//!
//! For the EMI and joint-entropy policies every candidate's path is predicted
//! ([`crate::predict`]) `repetitions` times on clones of the filter, each clone
//! seeded from (seed, decision, candidate, repetition), and the gains are averaged
//! in repetition order; candidates run in parallel (rayon) and their results are
//! collected in candidate order, so a decision is the same whatever the thread
//! count. Both gains are computed for every candidate whichever policy chooses, so
//! the decision log shows the two rankings side by side (Fig. 9, right):
//!
//! * EMI gain = `EMI(after) − EMI(before)`, bits;
//! * joint gain = `H(before) − H(after)` of the joint path–map entropy, converted
//!   from nats to bits, with its map term summed over one fixed rectangle for the
//!   whole decision (the tiles of the map and everything a predicted scan could
//!   reach), so that allocating a tile does not count as uncertainty;
//! * utility = gain − α · path length.
//!
//! The frontier policy predicts nothing: it takes the frontier with the shortest
//! path.

use rayon::prelude::*;

use emslam_core::Pose2;
use emslam_core::expected::ExpectedMap;
use emslam_core::grid::CellRect;
use emslam_core::grid::tiles::CellIndex;
use emslam_sim::LaserConfig;
use emslam_slam::Rbpf;
use emslam_slam::uncertainty::{JointMapRegion, StepMeasures, UncertaintyConfig, measure};

use crate::ExploreError;
use crate::config::{ExploreConfig, Policy};
use crate::planner::PlanningGrid;
use crate::predict::{RobotState, predict_path};
use crate::targets::{Candidate, TargetKind, frontier_targets, loop_targets};

/// A candidate with its predicted gains and utilities.
#[derive(Clone, Debug)]
pub struct Evaluated {
    /// The candidate.
    pub candidate: Candidate,
    /// Predicted EMI gain, bits (NaN when not predicted: frontier policy).
    pub emi_gain_bits: f64,
    /// Predicted decrease of the joint entropy, bits (NaN when not predicted).
    pub joint_gain_bits: f64,
    /// N_eff of the predicted particle set after the path, averaged over the
    /// repetitions (NaN when not predicted): below the filter's when the predicted
    /// scans tell particles apart, as revisiting known places does.
    pub n_eff_after: f64,
    /// EMI gain − α · length, bits (NaN when not predicted).
    pub emi_utility: f64,
    /// Joint gain − α · length, bits (NaN when not predicted).
    pub joint_utility: f64,
    /// The expected map predicted after the path (first repetition), kept for the
    /// best candidates of each utility when pictures are asked for.
    pub predicted_em: Option<ExpectedMap>,
}

/// One decision of an exploration.
#[derive(Clone, Debug)]
pub struct Decision {
    /// Index of the decision (0 first).
    pub index: usize,
    /// The robot's estimated pose (most likely particle) when deciding.
    pub world_from_robot: Pose2,
    /// The measures of the filter when deciding (joint entropy over the decision's
    /// rectangle), `None` for the frontier policy.
    pub before: Option<StepMeasures>,
    /// Every candidate, in proposal order: frontiers (largest first), then loop
    /// closing targets (shortest first).
    pub candidates: Vec<Evaluated>,
    /// Index into `candidates` of the one the policy chose; `None` when there is
    /// no frontier left to explore.
    pub chosen: Option<usize>,
    /// The policy that chose.
    pub policy: Policy,
}

impl Decision {
    /// Indices of candidates by decreasing utility (`emi` or joint), ties by index;
    /// unpredicted candidates (NaN utilities) last.
    pub fn ranking(&self, emi: bool) -> Vec<usize> {
        let u = |i: usize| {
            let e = &self.candidates[i];
            if emi { e.emi_utility } else { e.joint_utility }
        };
        let mut idx: Vec<usize> = (0..self.candidates.len()).collect();
        let key = |i: usize| {
            let v = u(i);
            if v.is_nan() { f64::NEG_INFINITY } else { v }
        };
        idx.sort_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
        idx
    }

    /// Whether any frontier target is left.
    pub fn has_frontier(&self) -> bool {
        self.candidates
            .iter()
            .any(|c| c.candidate.kind == TargetKind::Frontier)
    }
}

/// A candidate's averaged EMI gain and joint-entropy decrease (bits), averaged
/// predicted N_eff, and its first predicted expected map.
type Gains = (f64, f64, f64, Option<ExpectedMap>);

/// SplitMix64 finaliser: spreads structured seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of the prediction of (decision, candidate, repetition).
pub fn prediction_seed(seed: u64, decision: usize, candidate: usize, repetition: usize) -> u64 {
    mix(
        mix(mix(mix(seed ^ 0x6578_706c_6f72_6521) ^ decision as u64) ^ candidate as u64)
            ^ repetition as u64,
    )
}

/// The most likely particle's estimate of the robot's pose for the odometry
/// reading `odom_from_robot`: its pose at the last update moved by the odometry
/// since.
pub fn estimated_pose(filter: &Rbpf, odom_from_robot: Pose2) -> Option<Pose2> {
    let best = filter.best()?;
    let last = *filter.update_odometry().last()?;
    Some(best.world_from_robot * last.between(&odom_from_robot))
}

/// What a decision needs besides the filter.
#[derive(Clone, Copy, Debug)]
pub struct DecisionContext<'a> {
    /// Everything configurable.
    pub config: &'a ExploreConfig,
    /// The laser (its beams and range are what predicted scans have).
    pub laser: &'a LaserConfig,
    /// The policy.
    pub policy: Policy,
    /// Seed of the exploration.
    pub seed: u64,
    /// Frontier targets already reached (map frame), not proposed again.
    pub visited: &'a [[f64; 2]],
    /// Keep the predicted expected maps of this many best candidates per utility.
    pub keep_maps: usize,
}

/// Makes decision `index` for the filter as it is, with the robot's odometry
/// reading `odom_from_robot`.
pub fn decide(
    filter: &Rbpf,
    odom_from_robot: Pose2,
    robot_from_laser: Pose2,
    index: usize,
    ctx: &DecisionContext<'_>,
) -> Result<Decision, ExploreError> {
    let config = ctx.config;
    let best = filter.best().ok_or(ExploreError::NoScan)?;
    let world_from_robot = estimated_pose(filter, odom_from_robot).ok_or(ExploreError::NoScan)?;
    let mut decision = Decision {
        index,
        world_from_robot,
        before: None,
        candidates: Vec::new(),
        chosen: None,
        policy: ctx.policy,
    };
    let from = [world_from_robot.x, world_from_robot.y];
    let Some(grid) = PlanningGrid::new(&best.grid, &config.planner) else {
        return Ok(decision);
    };
    let Some(reach) = grid.search(from, 1.0) else {
        return Ok(decision);
    };
    let standoff = config.planner.robot_radius_m + config.planner.clearance_m;
    let mut candidates =
        frontier_targets(&grid, &reach, from, &config.targets, standoff, ctx.visited);
    if candidates.is_empty() {
        // Nothing new to see: the exploration is over, whatever loops are left.
        return Ok(decision);
    }
    let alpha = config.utility.alpha_bits_per_m;
    if ctx.policy == Policy::Frontier {
        // The nearest frontier (ties: the larger cluster, listed first); nothing
        // is predicted, so there are no gains or utilities.
        let nearest = (0..candidates.len()).min_by(|&a, &b| {
            candidates[a]
                .path
                .length_m
                .total_cmp(&candidates[b].path.length_m)
                .then(a.cmp(&b))
        });
        decision.candidates = candidates
            .into_iter()
            .map(|c| Evaluated {
                candidate: c,
                emi_gain_bits: f64::NAN,
                joint_gain_bits: f64::NAN,
                n_eff_after: f64::NAN,
                emi_utility: f64::NAN,
                joint_utility: f64::NAN,
                predicted_em: None,
            })
            .collect();
        decision.chosen = nearest;
        return Ok(decision);
    }
    candidates.extend(loop_targets(
        &grid,
        &reach,
        from,
        &best.node.path(),
        &config.targets,
    ));

    let uncertainty = UncertaintyConfig {
        joint_map_region: JointMapRegion::Rect(decision_rect(best, &candidates, ctx.laser)),
        ..UncertaintyConfig::default()
    };
    let before = measure(filter, &uncertainty).map_err(|e| ExploreError::Measure(e.to_string()))?;
    let robot = RobotState {
        odom_from_robot,
        world_from_robot,
        robot_from_laser,
    };
    let reps = config.prediction.repetitions;
    let keep = ctx.keep_maps > 0;
    let results: Vec<Result<Gains, ExploreError>> = candidates
        .par_iter()
        .enumerate()
        .map(|(c, cand)| {
            let (mut emi, mut joint, mut n_eff, mut em) = (0.0, 0.0, 0.0, None);
            for r in 0..reps {
                let p = predict_path(
                    filter,
                    &best.grid,
                    &robot,
                    &cand.path,
                    ctx.laser,
                    &config.prediction,
                    config.planner.occupied_p,
                    &uncertainty,
                    prediction_seed(ctx.seed, index, c, r),
                    keep && r == 0,
                )?;
                emi += p.measures.emi_bits - before.emi_bits;
                joint += (before.joint_entropy_nats - p.measures.joint_entropy_nats)
                    / std::f64::consts::LN_2;
                n_eff += p.measures.n_eff;
                if r == 0 {
                    em = p.expected_map;
                }
            }
            let n = reps as f64;
            Ok((emi / n, joint / n, n_eff / n, em))
        })
        .collect();
    for (cand, r) in candidates.into_iter().zip(results) {
        let (emi, joint, n_eff_after, em) = r?;
        let cost = alpha * cand.path.length_m;
        decision.candidates.push(Evaluated {
            candidate: cand,
            emi_gain_bits: emi,
            joint_gain_bits: joint,
            n_eff_after,
            emi_utility: emi - cost,
            joint_utility: joint - cost,
            predicted_em: em,
        });
    }
    decision.before = Some(before);
    let by_emi = decision.ranking(true);
    let by_joint = decision.ranking(false);
    decision.chosen = match ctx.policy {
        Policy::Emi => by_emi.first().copied(),
        _ => by_joint.first().copied(),
    };
    // Keep the predicted maps of the best few of each ranking only.
    let keep_set: Vec<usize> = by_emi
        .iter()
        .take(ctx.keep_maps)
        .chain(by_joint.iter().take(ctx.keep_maps))
        .copied()
        .collect();
    for (i, e) in decision.candidates.iter_mut().enumerate() {
        if !keep_set.contains(&i) {
            e.predicted_em = None;
        }
    }
    Ok(decision)
}

/// One rectangle of cells for the joint entropy's map term of a whole decision:
/// the most likely map's tiles and every cell a predicted scan along any candidate
/// path could reach.
fn decision_rect(
    best: &emslam_slam::Particle,
    candidates: &[Candidate],
    laser: &LaserConfig,
) -> CellRect {
    let g = &best.grid;
    let reach = laser.max_range + 1.0;
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in candidates.iter().flat_map(|c| c.path.points.iter()) {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a] - reach);
            hi[a] = hi[a].max(p[a] + reach);
        }
    }
    let paths = (lo[0].is_finite()).then(|| CellRect {
        min: g.cell_from_world(lo),
        max: g.cell_from_world(hi),
    });
    match (g.tile_bounds(), paths) {
        (Some(t), Some(p)) => t.union(&p),
        (Some(t), None) => t,
        (None, Some(p)) => p,
        (None, None) => CellRect {
            min: CellIndex { x: 0, y: 0 },
            max: CellIndex { x: 0, y: 0 },
        },
    }
}

//! The exploration's configuration: one plain struct with a section per module
//! (planner, targets, prediction, utility, budget), with defaults made for the
//! simulated worlds at 0.1 m cells, and one [`ExploreConfig::validate`] that names
//! the bad field.

use serde::{Deserialize, Serialize};

use emslam_slam::detect::{DetectorConfig, Threshold};

use crate::ExploreError;

/// Which measure chooses the robot's next target.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// Utility = predicted EMI gain − α · path length (Blanco et al. 2008, §6.2).
    Emi,
    /// Utility = predicted decrease of the joint path–map entropy − α · path length
    /// (Stachniss et al. 2005a), the paper's comparison.
    Joint,
    /// The nearest reachable frontier, no prediction (Yamauchi 1998, as
    /// `explore_lite` does).
    Frontier,
}

impl Policy {
    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Emi => "emi",
            Policy::Joint => "joint",
            Policy::Frontier => "frontier",
        }
    }

    /// Parses [`Policy::name`].
    pub fn from_name(name: &str) -> Option<Policy> {
        match name {
            "emi" => Some(Policy::Emi),
            "joint" => Some(Policy::Joint),
            "frontier" => Some(Policy::Frontier),
            _ => None,
        }
    }
}

/// The planner for a circular robot on the most likely map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Radius of the robot's footprint, metres.
    pub robot_radius_m: f64,
    /// Extra clearance kept from obstacles on top of the radius, metres: the map
    /// is only as good as the pose estimate, and the robot tracks the path with a
    /// few centimetres of error.
    pub clearance_m: f64,
    /// Side of the planning cells, metres (a multiple of the map's cells is used).
    pub cell_m: f64,
    /// A map cell with at least this occupancy probability is an obstacle.
    pub occupied_p: f64,
    /// A map cell with at most this occupancy probability is free.
    pub free_p: f64,
    /// Pure-pursuit look-ahead for following planned paths, metres: shorter than
    /// a scenario's, because planned paths turn sharply around corners and a long
    /// look-ahead cuts them by more than the clearance.
    pub lookahead_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            robot_radius_m: 0.2,
            clearance_m: 0.25,
            cell_m: 0.2,
            occupied_p: 0.6,
            free_p: 0.45,
            lookahead_m: 0.4,
        }
    }
}

/// Which targets are proposed at a decision.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetConfig {
    /// Frontier clusters smaller than this many planning cells are ignored (gaps
    /// in walls seen at grazing angles).
    pub min_frontier_cells: usize,
    /// At most this many frontier targets (the largest clusters).
    pub max_frontiers: usize,
    /// At most this many loop-closing targets.
    pub max_loop_targets: usize,
    /// Loop-closing targets are places of the past trajectory at least this far
    /// apart along it, metres.
    pub loop_spacing_m: f64,
    /// A past place qualifies when the robot has travelled at least this far since
    /// it was there, metres.
    pub loop_min_travel_m: f64,
    /// …and at least this many times farther than the planned path back to it:
    /// a shortcut through the map, i.e. a loop (Stachniss et al. 2004).
    pub loop_min_ratio: f64,
    /// Targets closer than this along the path are not worth a decision, metres.
    pub min_path_m: f64,
    /// Targets farther than this along the path are not proposed, metres.
    pub max_path_m: f64,
    /// A frontier target this close to a frontier target already reached is
    /// dropped, metres (it could not be cleared from there: a decision would
    /// choose it forever).
    pub visited_radius_m: f64,
}

impl Default for TargetConfig {
    fn default() -> Self {
        TargetConfig {
            min_frontier_cells: 4,
            max_frontiers: 12,
            max_loop_targets: 8,
            loop_spacing_m: 6.0,
            loop_min_travel_m: 25.0,
            loop_min_ratio: 3.0,
            min_path_m: 1.0,
            max_path_m: 80.0,
            visited_radius_m: 1.0,
        }
    }
}

/// How the observations along a path are predicted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionConfig {
    /// Distance between predicted scans along a path, metres.
    pub scan_spacing_m: f64,
    /// At most this many predicted scans per path (the spacing widens on long
    /// paths): the decision's cost is bounded by candidates × scans × particles.
    pub max_scans: usize,
    /// Predicted beams: every `beam_step`-th beam of the laser.
    pub beam_step: usize,
    /// A predicted beam runs through unknown space as if it were free for at most
    /// this far, metres; then it is predicted to return nothing (the paper's
    /// "unobserved areas contain free space", bounded so that a beam into the
    /// unknown does not predict a 30 m corridor).
    pub unknown_free_m: f64,
    /// Predictions per candidate, averaged (the paper's suggested remedy for the
    /// randomness of predicted utilities).
    pub repetitions: usize,
}

impl Default for PredictionConfig {
    fn default() -> Self {
        PredictionConfig {
            scan_spacing_m: 1.0,
            max_scans: 8,
            beam_step: 4,
            unknown_free_m: 6.0,
            repetitions: 1,
        }
    }
}

/// Utility = gain − α · path length.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UtilityConfig {
    /// α, bits per metre of path, for both measures (the joint-entropy decrease is
    /// converted to bits so that one α serves both).
    pub alpha_bits_per_m: f64,
}

impl Default for UtilityConfig {
    fn default() -> Self {
        UtilityConfig {
            alpha_bits_per_m: 20.0,
        }
    }
}

/// When an exploration ends, besides running out of reachable frontiers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetConfig {
    /// Distance travelled, metres.
    pub max_distance_m: f64,
    /// Simulated time, seconds.
    pub max_time_s: f64,
    /// Decisions.
    pub max_decisions: usize,
}

impl Default for BudgetConfig {
    fn default() -> Self {
        BudgetConfig {
            max_distance_m: 500.0,
            max_time_s: 1500.0,
            max_decisions: 80,
        }
    }
}

/// Active loop closing: how a loop-closing path ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopClosingConfig {
    /// The EMMI detector that stops the robot when the map has sharpened.
    pub detector: DetectorConfig,
    /// Having reached a loop-closing target, the robot keeps retracing its past
    /// trajectory from there until the detector fires, at most this far, metres.
    pub follow_max_m: f64,
}

impl Default for LoopClosingConfig {
    fn default() -> Self {
        LoopClosingConfig {
            // A path is watched from its first update, so no warm-up; and a rise of
            // 0.04 bits/cell, half of the mapping detector's: along a loop-closing
            // path the map is already built and EMMI moves less than when a loop
            // closes by surprise (measured rises of 0.005–0.031, docs/exploration.md).
            detector: DetectorConfig {
                threshold: Threshold::Absolute(0.04),
                warmup: 0,
                ..DetectorConfig::EMMI
            },
            follow_max_m: 25.0,
        }
    }
}

/// Everything an exploration needs besides the filter and the simulator.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExploreConfig {
    /// The planner.
    pub planner: PlannerConfig,
    /// The candidate targets.
    pub targets: TargetConfig,
    /// Predicted observations.
    pub prediction: PredictionConfig,
    /// The utility's path cost.
    pub utility: UtilityConfig,
    /// The budget.
    pub budget: BudgetConfig,
    /// Active loop closing.
    pub loop_closing: LoopClosingConfig,
}

impl ExploreConfig {
    /// Reads, parses and validates a TOML file; every error names the file (and the
    /// line and column, or the field).
    pub fn from_toml_file(path: &std::path::Path) -> Result<Self, ExploreError> {
        let in_file = |message: String| ExploreError::ConfigFile {
            path: path.display().to_string(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| in_file(format!("cannot read it: {e}")))?;
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            in_file(format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.valid_up_to()
            ))
        })?;
        let config: ExploreConfig = toml::from_str(text).map_err(|e| in_file(e.to_string()))?;
        config.validate().map_err(|e| in_file(e.to_string()))?;
        Ok(config)
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), ExploreError> {
        let p = &self.planner;
        let t = &self.targets;
        let q = &self.prediction;
        let b = &self.budget;
        let positive: [(&str, f64, f64); 13] = [
            ("planner.lookahead_m", p.lookahead_m, 100.0),
            ("planner.cell_m", p.cell_m, 5.0),
            ("targets.loop_spacing_m", t.loop_spacing_m, 1e4),
            ("targets.loop_min_ratio", t.loop_min_ratio, 1e4),
            ("targets.max_path_m", t.max_path_m, 1e5),
            ("targets.visited_radius_m", t.visited_radius_m, 100.0),
            ("prediction.scan_spacing_m", q.scan_spacing_m, 100.0),
            ("prediction.unknown_free_m", q.unknown_free_m, 1000.0),
            ("budget.max_distance_m", b.max_distance_m, 1e6),
            ("budget.max_time_s", b.max_time_s, 1e7),
            (
                "loop_closing.follow_max_m",
                self.loop_closing.follow_max_m,
                1e5,
            ),
            ("planner.occupied_p", p.occupied_p, 1.0),
            ("planner.free_p", p.free_p, 1.0),
        ];
        for (name, v, hi) in positive {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(ExploreError::Config(format!(
                    "{name} must be in (0, {hi}], got {v}"
                )));
            }
        }
        let non_negative: [(&str, f64, f64); 5] = [
            ("planner.robot_radius_m", p.robot_radius_m, 10.0),
            ("planner.clearance_m", p.clearance_m, 10.0),
            ("targets.loop_min_travel_m", t.loop_min_travel_m, 1e6),
            ("targets.min_path_m", t.min_path_m, 1e5),
            (
                "utility.alpha_bits_per_m",
                self.utility.alpha_bits_per_m,
                1e9,
            ),
        ];
        for (name, v, hi) in non_negative {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(ExploreError::Config(format!(
                    "{name} must be in [0, {hi}], got {v}"
                )));
            }
        }
        if p.free_p >= p.occupied_p {
            return Err(ExploreError::Config(format!(
                "planner.free_p ({}) must be below planner.occupied_p ({})",
                p.free_p, p.occupied_p
            )));
        }
        if t.min_path_m >= t.max_path_m {
            return Err(ExploreError::Config(format!(
                "targets.min_path_m ({}) must be below targets.max_path_m ({})",
                t.min_path_m, t.max_path_m
            )));
        }
        let counts: [(&str, usize, usize); 6] = [
            (
                "targets.min_frontier_cells",
                t.min_frontier_cells,
                1_000_000,
            ),
            ("targets.max_frontiers", t.max_frontiers, 1000),
            ("prediction.max_scans", q.max_scans, 10_000),
            ("prediction.beam_step", q.beam_step, 1000),
            ("prediction.repetitions", q.repetitions, 1000),
            ("budget.max_decisions", b.max_decisions, 1_000_000),
        ];
        for (name, v, hi) in counts {
            if !(1..=hi).contains(&v) {
                return Err(ExploreError::Config(format!(
                    "{name} must be in 1..={hi}, got {v}"
                )));
            }
        }
        if t.max_loop_targets > 1000 {
            return Err(ExploreError::Config(format!(
                "targets.max_loop_targets must be in 0..=1000, got {}",
                t.max_loop_targets
            )));
        }
        self.loop_closing
            .detector
            .validate()
            .map_err(|e| ExploreError::Config(format!("loop_closing.detector: {e}")))
    }
}

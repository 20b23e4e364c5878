//! The filter's configuration: one plain struct with a section per module, with
//! defaults that work on real logs (intel, aces, fr-clinic) without tuning.
//!
//! The TOML sections mirror the structs: `[motion]`, `[matcher]`, `[resampling]`,
//! `[grid]`, `[update]`. Every field has a default, so a file only states what it
//! changes; unknown keys are rejected so a typo does not silently do nothing.

use serde::{Deserialize, Serialize};

use emslam_core::OdometryNoise;
use emslam_core::grid::cells::LOG_ODDS_QUANTUM;
use emslam_core::grid::insert::BeamModel;

use crate::SlamError;

/// Everything the particle filter needs to know.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RbpfConfig {
    /// Number of particles.
    pub particles: usize,
    /// Seed of every random draw of the filter.
    pub seed: u64,
    /// Odometry noise of the proposal.
    pub motion: MotionConfig,
    /// Scan matcher of the improved proposal and the observation likelihood.
    pub matcher: MatcherConfig,
    /// When to resample.
    pub resampling: ResamplingConfig,
    /// The particles' occupancy grids and the inverse sensor model.
    pub grid: GridConfig,
    /// When a scan triggers a filter update.
    pub update: UpdateConfig,
}

impl Default for RbpfConfig {
    fn default() -> Self {
        RbpfConfig {
            particles: 30,
            seed: 1,
            motion: MotionConfig::default(),
            matcher: MatcherConfig::default(),
            resampling: ResamplingConfig::default(),
            grid: GridConfig::default(),
            update: UpdateConfig::default(),
        }
    }
}

/// Odometry noise per unit of motion (GMapping's parameters, same meaning).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Translation error per metre of translation (m/m).
    pub srr: f64,
    /// Rotation error per metre of translation (rad/m).
    pub srt: f64,
    /// Translation error per radian of rotation (m/rad).
    pub str: f64,
    /// Rotation error per radian of rotation (rad/rad).
    pub stt: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        let n = OdometryNoise::default();
        MotionConfig {
            srr: n.srr,
            srt: n.srt,
            str: n.str,
            stt: n.stt,
        }
    }
}

impl MotionConfig {
    /// The core noise model.
    pub fn noise(&self) -> OdometryNoise {
        OdometryNoise {
            srr: self.srr,
            srt: self.srt,
            str: self.str,
            stt: self.stt,
        }
    }
}

/// The scan matcher (hill climbing on a windowed likelihood field) and the
/// observation likelihood that weights the particles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MatcherConfig {
    /// Standard deviation of the matching score's Gaussian, metres.
    pub score_sigma: f64,
    /// Half-width of the window searched for an occupied cell, cells.
    pub window: i32,
    /// Initial translation step of the hill climber, metres.
    pub linear_step: f64,
    /// Initial rotation step of the hill climber, radians.
    pub angular_step: f64,
    /// How many times the steps are halved before the climb stops.
    pub refinements: u32,
    /// Headings tried before climbing: ±k angular steps around the prediction.
    pub heading_sweep: u32,
    /// Use every k-th beam for matching (1 = all).
    pub beam_skip: usize,
    /// Matched end points closer than this to the previous one are dropped,
    /// metres (0 = keep all). The likelihood always uses every beam.
    pub min_point_spacing: f64,
    /// Beams longer than this are not matched, metres.
    pub max_range: f64,
    /// Minimum score, as a fraction of the matched end points, to accept the
    /// matched pose; below it the particle keeps its odometry sample.
    pub minimum_score: f64,
    /// A match that moves the pose further than this from the odometry prediction
    /// is rejected as a false optimum (metres).
    pub max_correction_linear: f64,
    /// The same bound in heading (radians).
    pub max_correction_angular: f64,
    /// Standard deviation of the end-point likelihood, metres.
    pub likelihood_sigma: f64,
    /// Divides the summed log-likelihood: beams are far from independent, and
    /// without tempering one scan decides the whole particle set.
    pub likelihood_temperature: f64,
}

impl Default for MatcherConfig {
    fn default() -> Self {
        MatcherConfig {
            score_sigma: 0.05,
            window: 1,
            linear_step: 0.05,
            angular_step: 0.05,
            refinements: 3,
            heading_sweep: 3,
            beam_skip: 1,
            min_point_spacing: 0.05,
            max_range: 30.0,
            minimum_score: 0.15,
            max_correction_linear: 0.3,
            max_correction_angular: 0.2,
            likelihood_sigma: 0.075,
            likelihood_temperature: 90.0,
        }
    }
}

/// Adaptive resampling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResamplingConfig {
    /// Resample when N_eff / M falls below this.
    pub threshold: f64,
}

impl Default for ResamplingConfig {
    fn default() -> Self {
        ResamplingConfig { threshold: 0.5 }
    }
}

/// The occupancy grids and the inverse sensor model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridConfig {
    /// Cell side, metres.
    pub resolution: f64,
    /// p(occupied | beam ended in the cell).
    pub p_hit: f64,
    /// p(occupied | beam crossed the cell).
    pub p_miss: f64,
    /// Cells never get more certain than this probability (or its complement).
    pub p_clamp: f64,
    /// Returns beyond this range only clear free space up to it, metres.
    pub max_usable_range: f64,
    /// Free space cleared along beams with no return, metres (0 = none).
    pub no_return_free_range: f64,
}

impl Default for GridConfig {
    fn default() -> Self {
        let m = BeamModel::default();
        GridConfig {
            resolution: 0.05,
            p_hit: 0.7,
            p_miss: 0.4,
            p_clamp: 0.997,
            max_usable_range: m.max_usable_range,
            no_return_free_range: m.no_return_free_range,
        }
    }
}

impl GridConfig {
    /// The quantised inverse sensor model.
    pub fn beam_model(&self) -> BeamModel {
        let q = |p: f64| ((p / (1.0 - p)).ln() / LOG_ODDS_QUANTUM).round() as i16;
        BeamModel {
            hit_delta: q(self.p_hit),
            free_delta: q(self.p_miss),
            clamp: q(self.p_clamp).min(127),
            max_usable_range: self.max_usable_range,
            no_return_free_range: self.no_return_free_range,
        }
    }
}

/// Which scans trigger a filter update (the rest only move the particles).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UpdateConfig {
    /// Update after this much translation since the last update, metres.
    pub linear: f64,
    /// Update after this much rotation since the last update, radians.
    pub angular: f64,
}

impl Default for UpdateConfig {
    fn default() -> Self {
        UpdateConfig {
            linear: 0.3,
            angular: 0.1,
        }
    }
}

fn positive(name: &str, v: f64) -> Result<(), SlamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SlamError::Config(format!(
            "{name} must be a positive number, got {v}"
        )))
    }
}

impl RbpfConfig {
    /// Parses a TOML configuration (sections as in the struct; all optional).
    pub fn from_toml_str(text: &str) -> Result<Self, SlamError> {
        let config: RbpfConfig =
            toml::from_str(text).map_err(|e| SlamError::Config(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads and parses a TOML configuration file; every error names the file
    /// (and, from the TOML parser, the line and column, or the offending key).
    pub fn from_toml_file(path: &std::path::Path) -> Result<Self, SlamError> {
        let in_file = |message: String| SlamError::ConfigFile {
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
        Self::from_toml_str(text).map_err(|e| match e {
            SlamError::Config(m) => in_file(m),
            other => other,
        })
    }

    /// Checks every parameter; the error names the offending one.
    pub fn validate(&self) -> Result<(), SlamError> {
        if !(1..=100_000).contains(&self.particles) {
            return Err(SlamError::Config(format!(
                "particles must be in 1..=100000, got {}",
                self.particles
            )));
        }
        self.motion.noise().validate().map_err(SlamError::Config)?;
        let m = &self.matcher;
        positive("matcher.score_sigma", m.score_sigma)?;
        positive("matcher.linear_step", m.linear_step)?;
        positive("matcher.angular_step", m.angular_step)?;
        positive("matcher.max_range", m.max_range)?;
        positive("matcher.likelihood_sigma", m.likelihood_sigma)?;
        positive("matcher.max_correction_linear", m.max_correction_linear)?;
        positive("matcher.max_correction_angular", m.max_correction_angular)?;
        positive("matcher.likelihood_temperature", m.likelihood_temperature)?;
        if !(0..=5).contains(&m.window) {
            return Err(SlamError::Config(format!(
                "matcher.window must be in 0..=5 cells, got {}",
                m.window
            )));
        }
        if m.heading_sweep > 50 {
            return Err(SlamError::Config(format!(
                "matcher.heading_sweep must be ≤ 50, got {}",
                m.heading_sweep
            )));
        }
        if m.refinements > 20 {
            return Err(SlamError::Config(format!(
                "matcher.refinements must be ≤ 20, got {}",
                m.refinements
            )));
        }
        if !(m.min_point_spacing.is_finite() && (0.0..=10.0).contains(&m.min_point_spacing)) {
            return Err(SlamError::Config(format!(
                "matcher.min_point_spacing must be in [0, 10] metres, got {}",
                m.min_point_spacing
            )));
        }
        if m.beam_skip == 0 {
            return Err(SlamError::Config("matcher.beam_skip must be ≥ 1".into()));
        }
        if !(m.minimum_score.is_finite() && (0.0..=1.0).contains(&m.minimum_score)) {
            return Err(SlamError::Config(format!(
                "matcher.minimum_score must be a fraction in [0, 1], got {}",
                m.minimum_score
            )));
        }
        let r = self.resampling.threshold;
        if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
            return Err(SlamError::Config(format!(
                "resampling.threshold must be in [0, 1], got {r}"
            )));
        }
        let g = &self.grid;
        if !(g.resolution.is_finite() && (0.001..=10.0).contains(&g.resolution)) {
            return Err(SlamError::Config(format!(
                "grid.resolution must be in [0.001, 10] metres, got {}",
                g.resolution
            )));
        }
        for (name, p, lo, hi) in [
            ("grid.p_hit", g.p_hit, 0.5, 0.999),
            ("grid.p_miss", g.p_miss, 0.001, 0.5),
            ("grid.p_clamp", g.p_clamp, 0.6, 0.9983),
        ] {
            if !(p.is_finite() && p > lo && p < hi) {
                return Err(SlamError::Config(format!(
                    "{name} must be in ({lo}, {hi}), got {p}"
                )));
            }
        }
        g.beam_model()
            .validate()
            .map_err(|e| SlamError::Config(format!("grid: {e}")))?;
        let u = &self.update;
        if !(u.linear.is_finite() && u.linear >= 0.0 && u.angular.is_finite() && u.angular >= 0.0) {
            return Err(SlamError::Config(format!(
                "update.linear and update.angular must be ≥ 0, got {} and {}",
                u.linear, u.angular
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let c = RbpfConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        assert_eq!(RbpfConfig::from_toml_str(&text).unwrap(), c);
    }

    #[test]
    fn partial_files_keep_defaults() {
        let c = RbpfConfig::from_toml_str("particles = 10\n[grid]\nresolution = 0.1\n").unwrap();
        assert_eq!(c.particles, 10);
        assert_eq!(c.grid.resolution, 0.1);
        assert_eq!(c.matcher, MatcherConfig::default());
    }

    #[test]
    fn bad_values_name_the_field() {
        for (text, field) in [
            ("particles = 0", "particles"),
            ("[grid]\nresolution = -1.0", "grid.resolution"),
            ("[grid]\nresolution = nan", "grid.resolution"),
            ("[matcher]\nbeam_skip = 0", "beam_skip"),
            ("[resampling]\nthreshold = 2.0", "resampling.threshold"),
            ("[motion]\nsrr = -0.1", "srr"),
            ("[grid]\nresolutoin = 0.1", "resolutoin"),
        ] {
            let e = RbpfConfig::from_toml_str(text).unwrap_err().to_string();
            assert!(e.contains(field), "{text:?} gave {e}");
        }
    }
}

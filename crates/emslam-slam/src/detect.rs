//! Loop-closure detection from an uncertainty measure's series (section 5.1.2 and
//! Fig. 8 of Blanco et al. 2008): what the paper shows by eye, as a rule.
//!
//! When a loop closes, the particles that drifted lose their weight, the expected
//! map sharpens and its mean information (EMMI) *rises*; the particle cloud shrinks
//! (its area *falls*) and the weights concentrate (N_eff before resampling *falls*).
//! [`ExtremumDetector`] is one rule for all three: it fires when the series has
//! moved from its extremum over a recent window (the minimum for a rise, the
//! maximum for a fall) by at least a threshold, absolute or relative to that
//! extremum. Then it is disarmed (hysteresis) until the move is over, i.e. the
//! series has set no new extremum in the direction of the move for `settle`
//! samples; on re-arming, the window restarts from the current sample, so one
//! closure fires once however long it takes to complete.
//!
//! [`LoopClosureDetectors`] runs the three side by side on a filter's measures, as
//! `emslam map` (columns of `metrics.csv`), `emslam figure detection` and active
//! loop closing in exploration use them. Windows count samples, i.e. measured
//! updates: with measures every update they are filter updates.
//!
//! # Example
//! ```
//! use emslam_slam::detect::{Direction, DetectorConfig, ExtremumDetector, Threshold};
//! let mut d = ExtremumDetector::new(DetectorConfig {
//!     direction: Direction::Rise,
//!     threshold: Threshold::Absolute(0.05),
//!     window: 50,
//!     settle: 10,
//!     warmup: 0,
//! })
//! .unwrap();
//! // A slow fall, then a sharp recovery: one detection, at the sample where the
//! // rise from the window's minimum first reaches 0.05.
//! let series = [0.50, 0.48, 0.46, 0.44, 0.42, 0.45, 0.48, 0.52, 0.53, 0.53];
//! let fired: Vec<usize> = series
//!     .iter()
//!     .enumerate()
//!     .filter_map(|(i, &v)| d.push(v).map(|_| i))
//!     .collect();
//! assert_eq!(fired, vec![6]);
//! ```

use std::collections::VecDeque;

use crate::SlamError;
use crate::uncertainty::StepMeasures;

/// Which way the series moves at a loop closure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// The series rises (EMMI).
    Rise,
    /// The series falls (particle area, N_eff).
    Fall,
}

/// How far the series must move from the window's extremum.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Threshold {
    /// In the measure's units.
    Absolute(f64),
    /// As a fraction of the extremum's magnitude (0.5: half of it).
    Relative(f64),
}

/// Parameters of an [`ExtremumDetector`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// The direction of the move that marks a closure.
    pub direction: Direction,
    /// How large the move must be.
    pub threshold: Threshold,
    /// Samples over which the reference extremum is taken (≥ 1).
    pub window: usize,
    /// Samples without a new extremum after which a fired detector re-arms (≥ 1).
    pub settle: usize,
    /// Samples at the start that are ignored (they neither fire nor enter the
    /// window): while the map is a few scans old every measure swings, and no loop
    /// can have closed yet.
    pub warmup: usize,
}

impl DetectorConfig {
    /// The EMMI detector: a rise of 0.08 bits/cell above the minimum of the last
    /// 150 samples. The three defaults are the best points of each detector's
    /// threshold sweep over 20 realizations of two laps of the simulated `loop`
    /// (`emslam figure detection`): detection rate against false alarms per 100 m.
    pub const EMMI: DetectorConfig = DetectorConfig {
        direction: Direction::Rise,
        threshold: Threshold::Absolute(0.08),
        window: 150,
        settle: 20,
        warmup: 100,
    };

    /// The N_eff detector: N_eff before resampling (as a fraction of the particles)
    /// falls to less than half of its maximum over the last 150 samples — which,
    /// with resampling at N_eff < M/2, is the detector of a resampling.
    pub const N_EFF: DetectorConfig = DetectorConfig {
        direction: Direction::Fall,
        threshold: Threshold::Relative(0.5),
        window: 150,
        settle: 20,
        warmup: 100,
    };

    /// The particle-area detector: the 99.7 % area falls to less than a tenth of
    /// its maximum over the last 150 samples.
    pub const PARTICLE_AREA: DetectorConfig = DetectorConfig {
        direction: Direction::Fall,
        threshold: Threshold::Relative(0.9),
        window: 150,
        settle: 20,
        warmup: 100,
    };

    /// Checks the threshold is finite and positive (a relative one below 1 for a
    /// fall, which cannot exceed the whole extremum) and both counts are ≥ 1.
    pub fn validate(&self) -> Result<(), SlamError> {
        let bad = |what: String| Err(SlamError::Config(format!("loop-closure detector: {what}")));
        let t = match self.threshold {
            Threshold::Absolute(t) | Threshold::Relative(t) => t,
        };
        if !(t.is_finite() && t > 0.0) {
            return bad(format!("threshold must be finite and > 0, got {t}"));
        }
        if matches!(self.threshold, Threshold::Relative(t) if t >= 1.0)
            && self.direction == Direction::Fall
        {
            return bad(format!("a relative fall threshold must be < 1, got {t}"));
        }
        if self.window == 0 || self.settle == 0 {
            return bad(format!(
                "window ({}) and settle ({}) must be ≥ 1",
                self.window, self.settle
            ));
        }
        Ok(())
    }
}

/// A detection: the sample at which the move reached the threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// Index of the sample that fired (counting every sample pushed).
    pub index: usize,
    /// Index of the reference extremum.
    pub reference_index: usize,
    /// The reference extremum's value.
    pub reference: f64,
    /// The sample's value.
    pub value: f64,
}

/// The detector (see the module docs). Non-finite samples are ignored: they
/// neither fire nor enter the window.
#[derive(Clone, Debug)]
pub struct ExtremumDetector {
    config: DetectorConfig,
    /// (index, value) of the armed window, a monotonic deque: the front is the
    /// window's extremum (minimum for a rise, maximum for a fall).
    window: VecDeque<(usize, f64)>,
    /// When fired: the extremum of the move so far and the samples since it was set.
    fired: Option<(f64, usize)>,
    next_index: usize,
}

impl ExtremumDetector {
    /// A detector, after checking its configuration.
    pub fn new(config: DetectorConfig) -> Result<Self, SlamError> {
        config.validate()?;
        Ok(ExtremumDetector {
            config,
            window: VecDeque::new(),
            fired: None,
            next_index: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Whether the detector is waiting for the last move to settle.
    pub fn is_disarmed(&self) -> bool {
        self.fired.is_some()
    }

    /// Feeds the next sample; returns the detection if it fires here.
    pub fn push(&mut self, value: f64) -> Option<Detection> {
        let index = self.next_index;
        self.next_index += 1;
        if !value.is_finite() || index < self.config.warmup {
            return None;
        }
        // `further(a, b)`: a is beyond b in the direction of the move.
        let rise = self.config.direction == Direction::Rise;
        let further = |a: f64, b: f64| if rise { a > b } else { a < b };
        if let Some((extreme, since)) = &mut self.fired {
            if further(value, *extreme) {
                *extreme = value;
                *since = 0;
            } else {
                *since += 1;
            }
            if *since < self.config.settle {
                return None;
            }
            self.fired = None;
            self.window.clear();
        }
        // Keep the window's extremum at the front: drop samples that can never be
        // the extremum again (older and not more extreme than this one).
        while self.window.back().is_some_and(|&(_, v)| !further(value, v)) {
            self.window.pop_back();
        }
        self.window.push_back((index, value));
        while self
            .window
            .front()
            .is_some_and(|&(i, _)| i + self.config.window <= index)
        {
            self.window.pop_front();
        }
        let (reference_index, reference) = *self.window.front().expect("just pushed");
        let moved = if rise {
            value - reference
        } else {
            reference - value
        };
        let needed = match self.config.threshold {
            Threshold::Absolute(t) => t,
            Threshold::Relative(f) => f * reference.abs(),
        };
        if moved >= needed && moved > 0.0 {
            self.fired = Some((value, 0));
            return Some(Detection {
                index,
                reference_index,
                reference,
                value,
            });
        }
        None
    }
}

/// Which detectors fired at one measured update.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ClosureFlags {
    /// The EMMI detector.
    pub emmi: bool,
    /// The N_eff detector.
    pub n_eff: bool,
    /// The particle-area detector.
    pub particle_area: bool,
}

/// Parameters of [`LoopClosureDetectors`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorsConfig {
    /// Over EMMI.
    pub emmi: DetectorConfig,
    /// Over N_eff before resampling, as a fraction of the particles.
    pub n_eff: DetectorConfig,
    /// Over the particle area.
    pub particle_area: DetectorConfig,
}

impl Default for DetectorsConfig {
    fn default() -> Self {
        DetectorsConfig {
            emmi: DetectorConfig::EMMI,
            n_eff: DetectorConfig::N_EFF,
            particle_area: DetectorConfig::PARTICLE_AREA,
        }
    }
}

/// The EMMI, N_eff and particle-area detectors side by side.
#[derive(Clone, Debug)]
pub struct LoopClosureDetectors {
    /// Over EMMI.
    pub emmi: ExtremumDetector,
    /// Over N_eff before resampling / particles.
    pub n_eff: ExtremumDetector,
    /// Over the particle area.
    pub particle_area: ExtremumDetector,
}

impl LoopClosureDetectors {
    /// The three detectors, after checking each configuration.
    pub fn new(config: &DetectorsConfig) -> Result<Self, SlamError> {
        Ok(LoopClosureDetectors {
            emmi: ExtremumDetector::new(config.emmi)?,
            n_eff: ExtremumDetector::new(config.n_eff)?,
            particle_area: ExtremumDetector::new(config.particle_area)?,
        })
    }

    /// Feeds one measured update: its measures and the N_eff the filter reported
    /// before resampling ([`crate::StepReport::n_eff`]).
    pub fn push(&mut self, measures: &StepMeasures, n_eff_before_resampling: f64) -> ClosureFlags {
        let particles = measures.particles.max(1) as f64;
        ClosureFlags {
            emmi: self.emmi.push(measures.emmi).is_some(),
            n_eff: self
                .n_eff
                .push(n_eff_before_resampling / particles)
                .is_some(),
            particle_area: self.particle_area.push(measures.particle_area_m2).is_some(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fired(config: DetectorConfig, series: &[f64]) -> Vec<usize> {
        let mut d = ExtremumDetector::new(config).unwrap();
        series
            .iter()
            .enumerate()
            .filter_map(|(i, &v)| d.push(v).map(|_| i))
            .collect()
    }

    const RISE: DetectorConfig = DetectorConfig {
        direction: Direction::Rise,
        threshold: Threshold::Absolute(1.0),
        window: 5,
        settle: 3,
        warmup: 0,
    };

    #[test]
    fn a_slow_drift_never_fires_but_a_step_does() {
        // Rising 0.1 per sample: over a 5-sample window that is 0.4 < 1.
        let drift: Vec<f64> = (0..100).map(|i| 0.1 * i as f64).collect();
        assert!(fired(RISE, &drift).is_empty());
        let mut step = vec![0.0; 10];
        step.extend([1.5; 10]);
        assert_eq!(fired(RISE, &step), vec![10]);
    }

    #[test]
    fn one_long_rise_fires_once_and_a_later_one_again() {
        let mut s: Vec<f64> = (0..20).map(|i| 0.6 * i as f64).collect(); // one long rise
        s.extend([11.4; 5]); // settles
        s.extend([13.0; 5]); // a second step
        assert_eq!(fired(RISE, &s), vec![2, 25]);
    }

    #[test]
    fn the_reference_is_the_minimum_within_the_window_only() {
        // At sample 5 the minimum (0) has left the 5-sample window: 1.05 is only
        // 0.55 above the window's minimum; 1.6 at sample 6 is 1.1 above it.
        let s = [0.0, 0.5, 0.5, 0.5, 0.5, 1.05, 1.6];
        assert_eq!(fired(RISE, &s), vec![6]);
    }

    #[test]
    fn a_relative_fall_fires_below_the_fraction_of_the_maximum() {
        let fall = DetectorConfig {
            direction: Direction::Fall,
            threshold: Threshold::Relative(0.5),
            window: 10,
            settle: 2,
            warmup: 0,
        };
        assert_eq!(fired(fall, &[4.0, 3.0, 2.5, 1.9, 1.0, 1.0, 1.0]), vec![3]);
        assert!(fired(fall, &[4.0, 3.0, 2.5, 2.1, 2.1]).is_empty());
    }

    #[test]
    fn nothing_fires_during_the_warmup() {
        // The warm-up's samples do not even enter the window: the rise from 0 to 6
        // during it is not measured against the later samples.
        let warm = DetectorConfig { warmup: 3, ..RISE };
        assert_eq!(fired(warm, &[0.0, 2.0, 4.0, 6.0, 6.0, 8.0]), vec![5]);
        // Without it the first rise fires, and the detector stays disarmed while it goes on.
        assert_eq!(fired(RISE, &[0.0, 2.0, 4.0, 6.0, 6.0, 8.0]), vec![1]);
    }

    #[test]
    fn non_finite_samples_are_ignored() {
        let s = [0.0, f64::NAN, f64::INFINITY, 0.2, 1.1];
        assert_eq!(fired(RISE, &s), vec![4]);
    }

    #[test]
    fn bad_configurations_are_refused() {
        for bad in [
            DetectorConfig {
                threshold: Threshold::Absolute(f64::NAN),
                ..RISE
            },
            DetectorConfig {
                threshold: Threshold::Absolute(0.0),
                ..RISE
            },
            DetectorConfig { window: 0, ..RISE },
            DetectorConfig { settle: 0, ..RISE },
            DetectorConfig {
                direction: Direction::Fall,
                threshold: Threshold::Relative(1.0),
                ..RISE
            },
        ] {
            assert!(ExtremumDetector::new(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_window_extremum_matches_a_brute_force_scan() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        for direction in [Direction::Rise, Direction::Fall] {
            let config = DetectorConfig {
                direction,
                threshold: Threshold::Absolute(0.9),
                window: 7,
                settle: 1,
                warmup: 0,
            };
            let series: Vec<f64> = (0..2000).map(|_| rng.random_range(0.0..1.0)).collect();
            // Brute force: the same rule with the window scanned each time.
            let mut expected = Vec::new();
            let mut start: usize = 0; // first sample of the armed window
            let mut state: Option<(f64, usize)> = None;
            for (i, &v) in series.iter().enumerate() {
                if let Some((e, since)) = &mut state {
                    let beyond = if direction == Direction::Rise {
                        v > *e
                    } else {
                        v < *e
                    };
                    if beyond {
                        *e = v;
                        *since = 0;
                    } else {
                        *since += 1;
                    }
                    if *since < config.settle {
                        continue;
                    }
                    state = None;
                    start = i;
                }
                let lo = start.max((i + 1).saturating_sub(config.window));
                let w = &series[lo..=i];
                let moved = match direction {
                    Direction::Rise => v - w.iter().copied().fold(f64::INFINITY, f64::min),
                    Direction::Fall => w.iter().copied().fold(f64::NEG_INFINITY, f64::max) - v,
                };
                if moved >= 0.9 {
                    expected.push(i);
                    state = Some((v, 0));
                }
            }
            assert!(!expected.is_empty());
            assert_eq!(fired(config, &series), expected, "{direction:?}");
        }
    }
}

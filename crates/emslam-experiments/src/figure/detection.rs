//! Loop-closure detection, measured: the detectors of [`emslam_slam::detect`] over
//! EMMI, N_eff and the particle area — and over the EMMI near the robot
//! ([`super::ensemble::local_emmi`], not one of the paper's measures) — run on every
//! realization of the ensemble and scored against the true closures.
//!
//! A detection within [`LEAD_M`] before to [`MAX_DELAY_M`] after a true closure
//! (in distance travelled) detects it — the first such detection, with its delay;
//! the lead allows for the filter closing the loop as soon as the old map comes
//! into the laser's view, before the robot is back at the place. Further
//! detections in the same window are counted as repeats; every other detection is
//! a false alarm. Each detector is scored at its default threshold and over a sweep
//! of thresholds, which gives its operating curve (detection rate against false
//! alarms per 100 m) — so the comparison does not hang on one tuned threshold.

use std::io::Write;

use anyhow::Context;

use emslam_slam::detect::{DetectorConfig, ExtremumDetector, Threshold};

use super::Output;
use super::ensemble::{Ensemble, Realization, Sample};
use super::loops::mean_std;
use crate::plural;
use emslam_io::plot::{Annotation, Panel, Series, Stroke, line_charts};

/// How far before a true closure a detection may come, metres.
pub const LEAD_M: f64 = 10.0;
/// How far after a true closure a detection may come, metres.
pub const MAX_DELAY_M: f64 = 30.0;

/// One of the compared detectors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Rise of EMMI.
    Emmi,
    /// Rise of the EMMI near the robot ([`super::ensemble::local_emmi`]), with
    /// EMMI's configuration.
    LocalEmmi,
    /// Fall of N_eff before resampling (fraction of the particles).
    NEff,
    /// Fall of the particle area.
    ParticleArea,
}

impl Kind {
    /// All, in table order.
    pub const ALL: [Kind; 4] = [Kind::Emmi, Kind::LocalEmmi, Kind::NEff, Kind::ParticleArea];

    /// Name in the CSV.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Emmi => "emmi",
            Kind::LocalEmmi => "local_emmi",
            Kind::NEff => "n_eff",
            Kind::ParticleArea => "particle_area",
        }
    }

    /// The detector's default configuration.
    pub fn default_config(self) -> DetectorConfig {
        match self {
            Kind::Emmi | Kind::LocalEmmi => DetectorConfig::EMMI,
            Kind::NEff => DetectorConfig::N_EFF,
            Kind::ParticleArea => DetectorConfig::PARTICLE_AREA,
        }
    }

    /// What the detector watches, and the unit of its threshold, for a title.
    pub fn description(self) -> &'static str {
        match self {
            Kind::Emmi => "EMMI rise (threshold: bits/cell)",
            Kind::LocalEmmi => "EMMI near the robot, 15 m square, rise (bits/cell)",
            Kind::NEff => "N_eff fall (threshold: fraction of the extremum)",
            Kind::ParticleArea => "particle area fall (threshold: fraction of the extremum)",
        }
    }

    /// The series the detector reads.
    pub fn value(self, s: &Sample) -> f64 {
        match self {
            Kind::Emmi => s.measures.emmi,
            Kind::LocalEmmi => s.local_emmi,
            Kind::NEff => s.n_eff_before_resampling / s.measures.particles.max(1) as f64,
            Kind::ParticleArea => s.measures.particle_area_m2,
        }
    }

    /// The thresholds of the sweep, in the units of the default's threshold.
    pub fn sweep(self) -> Vec<Threshold> {
        match self {
            Kind::Emmi | Kind::LocalEmmi => [
                0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3, 0.4,
            ]
            .into_iter()
            .map(Threshold::Absolute)
            .collect(),
            Kind::NEff | Kind::ParticleArea => [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95]
                .into_iter()
                .map(Threshold::Relative)
                .collect(),
        }
    }
}

/// The samples at which the detector fires on one realization.
pub fn detections(
    r: &Realization,
    kind: Kind,
    config: DetectorConfig,
) -> anyhow::Result<Vec<&Sample>> {
    let mut d = ExtremumDetector::new(config)?;
    Ok(r.samples
        .iter()
        .filter(|s| d.push(kind.value(s)).is_some())
        .collect())
}

/// What one detection was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The first detection of true closure `k`.
    Detects(usize),
    /// A later detection in the window of closure `k`.
    Repeat(usize),
    /// Not near any true closure.
    FalseAlarm,
}

/// Judges detections (sorted by distance) against the true closures.
pub fn judge(detected_m: &[f64], closures_m: &[f64]) -> Vec<Verdict> {
    let mut found = vec![false; closures_m.len()];
    detected_m
        .iter()
        .map(|&d| {
            match closures_m
                .iter()
                .position(|&c| (c - LEAD_M..=c + MAX_DELAY_M).contains(&d))
            {
                Some(k) if !found[k] => {
                    found[k] = true;
                    Verdict::Detects(k)
                }
                Some(k) => Verdict::Repeat(k),
                None => Verdict::FalseAlarm,
            }
        })
        .collect()
}

/// A detector's score over the ensemble.
#[derive(Clone, Debug, Default)]
pub struct Score {
    /// True closures over all realizations.
    pub closures: usize,
    /// Of those, detected.
    pub detected: usize,
    /// Detections far from every closure.
    pub false_alarms: usize,
    /// Extra detections of an already detected closure.
    pub repeats: usize,
    /// Distance of all realizations, metres.
    pub distance_m: f64,
    /// Delay of each detection, metres (negative: before the robot is back).
    pub delays_m: Vec<f64>,
    /// Delay of each detection in filter updates.
    pub delays_updates: Vec<f64>,
}

impl Score {
    /// Detected / closures.
    pub fn detection_rate(&self) -> f64 {
        if self.closures == 0 {
            f64::NAN
        } else {
            self.detected as f64 / self.closures as f64
        }
    }

    /// False alarms per 100 m travelled.
    pub fn false_alarms_per_100m(&self) -> f64 {
        100.0 * self.false_alarms as f64 / self.distance_m.max(f64::MIN_POSITIVE)
    }
}

/// Scores one detector configuration on every realization.
pub fn score(ensemble: &Ensemble, kind: Kind, config: DetectorConfig) -> anyhow::Result<Score> {
    let mut s = Score::default();
    for r in &ensemble.realizations {
        let Some(last) = r.samples.last() else {
            continue;
        };
        s.distance_m += last.distance_m;
        // Only closures the realization reached count.
        let closures: Vec<f64> = ensemble
            .closures_m
            .iter()
            .copied()
            .filter(|&c| c <= last.distance_m)
            .collect();
        s.closures += closures.len();
        let hits = detections(r, kind, config)?;
        let at: Vec<f64> = hits.iter().map(|h| h.distance_m).collect();
        for (h, v) in hits.iter().zip(judge(&at, &closures)) {
            match v {
                Verdict::Detects(k) => {
                    s.detected += 1;
                    s.delays_m.push(h.distance_m - closures[k]);
                    let closure_update = r
                        .samples
                        .iter()
                        .find(|x| x.distance_m >= closures[k])
                        .map_or(h.update, |x| x.update);
                    s.delays_updates
                        .push(h.update as f64 - closure_update as f64);
                }
                Verdict::Repeat(_) => s.repeats += 1,
                Verdict::FalseAlarm => s.false_alarms += 1,
            }
        }
    }
    Ok(s)
}

/// One point of an operating curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint {
    /// The detector's threshold, in the units of [`Kind::description`].
    pub threshold: f64,
    /// False alarms per 100 m travelled.
    pub false_alarms_per_100m: f64,
    /// Detected / true closures.
    pub detection_rate: f64,
}

/// The points of a threshold sweep as an operating curve: in order of false-alarm
/// rate (then of detection rate), so the line between them never doubles back.
pub fn operating_curve(mut points: Vec<OperatingPoint>) -> Vec<OperatingPoint> {
    points.sort_by(|a, b| {
        a.false_alarms_per_100m
            .total_cmp(&b.false_alarms_per_100m)
            .then(a.detection_rate.total_cmp(&b.detection_rate))
    });
    points
}

fn threshold_value(t: Threshold) -> f64 {
    match t {
        Threshold::Absolute(v) | Threshold::Relative(v) => v,
    }
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Writes detection.csv (every detector at every swept threshold and at its
/// default), detection_events.csv (every default detection and its verdict),
/// detection_curves.csv (the operating curves as drawn) and detection.png (one
/// operating curve per detector, its points labelled with their thresholds and the
/// default marked); returns the summary text.
pub fn run(out: &Output, ensemble: &Ensemble, seconds: f64) -> anyhow::Result<String> {
    let mut rows = Vec::new();
    let mut curves: Vec<(Kind, Vec<OperatingPoint>)> = Vec::new();
    let mut defaults = Vec::new();
    for kind in Kind::ALL {
        let base = kind.default_config();
        let mut points = Vec::new();
        let mut configs: Vec<(DetectorConfig, bool)> = kind
            .sweep()
            .into_iter()
            .map(|t| {
                (
                    DetectorConfig {
                        threshold: t,
                        ..base
                    },
                    false,
                )
            })
            .collect();
        configs.push((base, true));
        for (config, is_default) in configs {
            let s = score(ensemble, kind, config)?;
            let (mean_delay_m, _) = mean_std(s.delays_m.iter().copied());
            let (mean_delay_updates, _) = mean_std(s.delays_updates.iter().copied());
            rows.push(format!(
                "{},{},{},{},{},{},{},{},{},{},{}",
                kind.name(),
                threshold_value(config.threshold),
                u8::from(is_default),
                s.closures,
                s.detected,
                s.detection_rate(),
                s.false_alarms,
                s.false_alarms_per_100m(),
                s.repeats,
                mean_delay_m,
                mean_delay_updates,
            ));
            if is_default {
                defaults.push((kind, config, s));
            } else {
                points.push(OperatingPoint {
                    threshold: threshold_value(config.threshold),
                    false_alarms_per_100m: s.false_alarms_per_100m(),
                    detection_rate: s.detection_rate(),
                });
            }
        }
        curves.push((kind, operating_curve(points)));
    }
    out.csv(
        "detector,threshold,default,closures,detected,detection_rate,false_alarms,\
         false_alarms_per_100m,repeats,mean_delay_m,mean_delay_updates",
        &rows,
    )?;
    write_events(out, ensemble)?;
    write_curves(out, &curves)?;
    let n = ensemble.realizations.len();
    let max_fa = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.false_alarms_per_100m))
        .chain(defaults.iter().map(|d| d.2.false_alarms_per_100m()))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let panels: Vec<Panel> = curves
        .iter()
        .zip(&defaults)
        .enumerate()
        .map(|(k, ((kind, curve), (_, config, s)))| Panel {
            title: kind.description().into(),
            x_label: "false alarms per 100 m travelled".into(),
            y_label: "detection rate (fraction of true closures)".into(),
            x_range: Some((-0.04 * max_fa.max(0.1), 1.06 * max_fa.max(0.1))),
            y_range: Some((-0.03, 1.08)),
            series: vec![
                Series {
                    label: format!(
                        "threshold sweep, {n} {}",
                        plural(n, "realization", "realizations")
                    ),
                    points: curve
                        .iter()
                        .map(|p| (p.false_alarms_per_100m, p.detection_rate))
                        .collect(),
                    color: k,
                    stroke: Stroke::Markers,
                },
                Series {
                    label: format!("default threshold {}", threshold_value(config.threshold)),
                    points: vec![(s.false_alarms_per_100m(), s.detection_rate())],
                    color: 6,
                    stroke: Stroke::Ring,
                },
            ],
            annotations: curve
                .iter()
                .map(|p| Annotation {
                    at: (p.false_alarms_per_100m, p.detection_rate),
                    text: format!("{}", p.threshold),
                    color: k,
                })
                .collect(),
            ..Panel::default()
        })
        .collect();
    out.png(&line_charts(&panels, 2, (760, 520))?)?;

    let mut text = format!(
        "{n} {} on {} ({:.0} m in all), {} true {} each; a detection counts from {LEAD_M} m before to {MAX_DELAY_M} m after one\n",
        plural(n, "realization", "realizations"),
        ensemble.source,
        defaults.first().map_or(0.0, |d| d.2.distance_m),
        ensemble.closures_m.len(),
        plural(ensemble.closures_m.len(), "closure", "closures")
    );
    text.push_str("detector       threshold  detected      false alarms/100 m  repeats  delay median (m)  delay median (updates)\n");
    for (kind, config, s) in &defaults {
        text.push_str(&format!(
            "{:<14} {:<10} {:>3}/{:<3} {:>5.1} %  {:>8.3}            {:>5}    {:>8.1}          {:>8.1}\n",
            kind.name(),
            threshold_value(config.threshold),
            s.detected,
            s.closures,
            100.0 * s.detection_rate(),
            s.false_alarms_per_100m(),
            s.repeats,
            median(&s.delays_m),
            median(&s.delays_updates),
        ));
    }
    text.push_str(&format!("{seconds:.1} s wall time\n"));
    Ok(text)
}

/// detection_curves.csv: the operating curves as drawn, point by point.
fn write_curves(out: &Output, curves: &[(Kind, Vec<OperatingPoint>)]) -> anyhow::Result<()> {
    let path = out.dir.join(format!("{}_curves.csv", out.stem));
    emslam_io::write_atomically(&path, |w| {
        writeln!(
            w,
            "detector,order,threshold,false_alarms_per_100m,detection_rate"
        )?;
        for (kind, curve) in curves {
            for (i, p) in curve.iter().enumerate() {
                writeln!(
                    w,
                    "{},{i},{},{},{}",
                    kind.name(),
                    p.threshold,
                    p.false_alarms_per_100m,
                    p.detection_rate
                )?;
            }
        }
        Ok(())
    })
    .with_context(|| format!("cannot write {}", path.display()))
}

/// detection_events.csv: every detection of every default detector.
fn write_events(out: &Output, ensemble: &Ensemble) -> anyhow::Result<()> {
    let path = out.dir.join(format!("{}_events.csv", out.stem));
    let mut lines = Vec::new();
    for r in &ensemble.realizations {
        let last = r.samples.last().map_or(0.0, |s| s.distance_m);
        let closures: Vec<f64> = ensemble
            .closures_m
            .iter()
            .copied()
            .filter(|&c| c <= last)
            .collect();
        for kind in Kind::ALL {
            let hits = detections(r, kind, kind.default_config())?;
            let at: Vec<f64> = hits.iter().map(|h| h.distance_m).collect();
            for (h, v) in hits.iter().zip(judge(&at, &closures)) {
                let (verdict, closure) = match v {
                    Verdict::Detects(k) => ("detects", format!("{:.1}", closures[k])),
                    Verdict::Repeat(k) => ("repeat", format!("{:.1}", closures[k])),
                    Verdict::FalseAlarm => ("false_alarm", String::new()),
                };
                lines.push(format!(
                    "{},{},{},{},{:.6},{:.2},{},{},{}",
                    r.seed,
                    kind.name(),
                    h.update,
                    h.scan,
                    h.timestamp,
                    h.distance_m,
                    kind.value(h),
                    verdict,
                    closure
                ));
            }
        }
    }
    emslam_io::write_atomically(&path, |w| {
        writeln!(
            w,
            "seed,detector,update,scan,timestamp,distance_m,value,verdict,closure_at_m"
        )?;
        for l in &lines {
            writeln!(w, "{l}")?;
        }
        Ok(())
    })
    .with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detections_are_judged_against_the_closure_windows() {
        let closures = [100.0, 300.0];
        let verdicts = judge(&[20.0, 95.0, 110.0, 200.0, 329.0, 331.0], &closures);
        assert_eq!(
            verdicts,
            vec![
                Verdict::FalseAlarm,
                Verdict::Detects(0),
                Verdict::Repeat(0),
                Verdict::FalseAlarm,
                Verdict::Detects(1),
                Verdict::FalseAlarm,
            ]
        );
    }
}

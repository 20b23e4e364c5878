//! Fig. 8: the uncertainty measures of N realizations of the filter on two laps of
//! the `loop` world (or on a real log), as the mean and the band from the 2.5th to
//! the 97.5th percentile of the realizations against distance travelled, with the
//! true loop closure marked, and EM snapshots before, during and after the
//! closure. Percentiles rather than mean ± 2σ: the measures are bounded (N_eff by
//! the particle count, the particle area and EMMI by zero) and skewed near their
//! bounds, where a symmetric band would leave the quantity's range.
//!
//! The paper plots against the time step; here the x axis is the distance
//! travelled, because filter updates fire on travelled distance and turning, so
//! the same update index falls at slightly different places in different
//! realizations, while the true path (and with it the true closure) is the same in
//! all of them. Each realization's value at a distance is its last measurement
//! there (updates are 0.3 m apart at most).

use std::io::Write;

use anyhow::Context;

use super::Output;
use super::ensemble::Ensemble;
use crate::plural;
use emslam_io::plot::{Band, Marker, MarkerStyle, Panel, Series, Stroke, line_charts};

/// Spacing of the distance grid the realizations are averaged on, metres.
pub const GRID_STEP_M: f64 = 0.5;
/// "Before the closure" in the summary: the minimum over this stretch before it, m.
pub const BEFORE_M: f64 = 20.0;
/// "After the closure" in the summary: this far past it, metres.
pub const AFTER_M: f64 = 20.0;

/// A measure of the figure: a name, its unit and how to read it off a sample.
pub struct Measure {
    /// CSV column stem.
    pub key: &'static str,
    /// Panel title.
    pub title: &'static str,
    /// y-axis label: the measure in words and its unit.
    pub unit: &'static str,
    /// The value.
    pub value: fn(&super::ensemble::Sample) -> f64,
}

/// The four measures of Fig. 8 (e)–(h).
pub const MEASURES: [Measure; 4] = [
    Measure {
        key: "emmi",
        title: "(e) EMMI, the mean information of the expected map",
        unit: "EMMI (bits/cell)",
        value: |s| s.measures.emmi,
    },
    Measure {
        key: "joint_entropy",
        title: "(f) joint path–map entropy, eq. (11)",
        unit: "joint entropy (nats)",
        value: |s| s.measures.joint_entropy_nats,
    },
    Measure {
        key: "n_eff",
        title: "(g) effective sample size after resampling,",
        unit: "N_eff (particles)",
        value: |s| s.measures.n_eff,
    },
    Measure {
        key: "particle_area",
        title: "(h) particle area, 99.7 % ellipse of x–y",
        unit: "particle area (m²)",
        value: |s| s.measures.particle_area_m2,
    },
];

/// Lower and upper percentile of the bands, per cent.
pub const BAND_PERCENTILES: (f64, f64) = (2.5, 97.5);

/// The statistics of one measure over the realizations at one distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stats {
    /// Mean.
    pub mean: f64,
    /// Sample (n − 1) standard deviation.
    pub std: f64,
    /// [`BAND_PERCENTILES`]`.0`-th percentile.
    pub lower: f64,
    /// [`BAND_PERCENTILES`]`.1`-th percentile.
    pub upper: f64,
}

/// The statistics of each measure on the distance grid.
pub struct Bands {
    /// The grid, metres.
    pub distance_m: Vec<f64>,
    /// Per measure (as [`MEASURES`]), per grid point.
    pub stats: Vec<Vec<Stats>>,
}

/// The bands of an ensemble, on the distance covered by every realization.
pub fn bands(ensemble: &Ensemble) -> Bands {
    let end = ensemble
        .realizations
        .iter()
        .map(|r| r.samples.last().map_or(0.0, |s| s.distance_m))
        .fold(f64::INFINITY, f64::min);
    let n = (end / GRID_STEP_M).floor() as usize + 1;
    let distance_m: Vec<f64> = (0..n).map(|k| k as f64 * GRID_STEP_M).collect();
    let resampled: Vec<Vec<&super::ensemble::Sample>> = ensemble
        .realizations
        .iter()
        .filter(|r| !r.samples.is_empty())
        .map(|r| r.at_distances(&distance_m))
        .collect();
    let stats = MEASURES
        .iter()
        .map(|m| {
            (0..n)
                .map(|k| {
                    let mut v: Vec<f64> = resampled.iter().map(|r| (m.value)(r[k])).collect();
                    let (mean, std) = mean_std(v.iter().copied());
                    v.sort_by(f64::total_cmp);
                    Stats {
                        mean,
                        std,
                        lower: percentile(&v, BAND_PERCENTILES.0),
                        upper: percentile(&v, BAND_PERCENTILES.1),
                    }
                })
                .collect()
        })
        .collect();
    Bands { distance_m, stats }
}

/// The `q`-th percentile (0–100) of sorted values, interpolated linearly between
/// order statistics (Hyndman and Fan's type 7, as numpy's default), so it always
/// lies between the smallest and the largest value; NaN for no values.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = (n - 1) as f64 * (q / 100.0).clamp(0.0, 1.0);
            let (i, f) = (h.floor() as usize, h - h.floor());
            let next = sorted[(i + 1).min(n - 1)];
            sorted[i] + f * (next - sorted[i])
        }
    }
}

/// Mean and sample (n − 1) standard deviation; 0 for one value.
pub fn mean_std(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = values.clone().count();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.clone().sum::<f64>() / n as f64;
    let var = if n > 1 {
        values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// What the loop figure found around the first true closure, per measure: the
/// ensemble mean of each realization's mean over the [`BEFORE_M`] before the
/// closure and of its value [`AFTER_M`] after it, and in how many realizations the
/// value after is higher.
pub struct ClosureEffect {
    /// Per measure (as [`MEASURES`]): (mean before, mean after, realizations in
    /// which after > before).
    pub per_measure: Vec<(f64, f64, usize)>,
}

/// See [`ClosureEffect`]; `None` when no closure is known or a run stops first.
pub fn closure_effect(ensemble: &Ensemble) -> Option<ClosureEffect> {
    let c = *ensemble.closures_m.first()?;
    let mut per_measure = Vec::new();
    for m in &MEASURES {
        let (mut before, mut after, mut up) = (Vec::new(), Vec::new(), 0);
        for r in &ensemble.realizations {
            let b: Vec<f64> = r
                .samples
                .iter()
                .filter(|s| (c - BEFORE_M..=c).contains(&s.distance_m))
                .map(m.value)
                .collect();
            let a = r.at_distances(&[c + AFTER_M]);
            if b.is_empty() || a[0].distance_m < c {
                return None;
            }
            let b = b.iter().sum::<f64>() / b.len() as f64;
            let a = (m.value)(a[0]);
            up += usize::from(a > b);
            before.push(b);
            after.push(a);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        per_measure.push((mean(&before), mean(&after), up));
    }
    Some(ClosureEffect { per_measure })
}

/// Writes loop.csv (mean, standard deviation and percentiles per distance),
/// loop_runs.csv (every measured update of every
/// realization), loop.png and the EM snapshots; returns the summary text.
pub fn run(out: &Output, ensemble: &Ensemble, seconds: f64) -> anyhow::Result<String> {
    let b = bands(ensemble);
    let header = std::iter::once("distance_m".to_string())
        .chain(MEASURES.iter().flat_map(|m| {
            [
                format!("{}_mean", m.key),
                format!("{}_std", m.key),
                format!("{}_p2_5", m.key),
                format!("{}_p97_5", m.key),
            ]
        }))
        .collect::<Vec<_>>()
        .join(",");
    let rows: Vec<String> = (0..b.distance_m.len())
        .map(|k| {
            let mut row = format!("{}", b.distance_m[k]);
            for s in &b.stats {
                let v = s[k];
                row.push_str(&format!(",{},{},{},{}", v.mean, v.std, v.lower, v.upper));
            }
            row
        })
        .collect();
    out.csv(&header, &rows)?;
    write_runs_csv(out, ensemble)?;

    let markers: Vec<Marker> = ensemble
        .closures_m
        .iter()
        .map(|&x| Marker {
            x,
            color: 1,
            label: "true loop closure".into(),
            style: MarkerStyle::Dashed,
        })
        .collect();
    let n = ensemble.realizations.len();
    let particles = ensemble
        .realizations
        .iter()
        .find_map(|r| r.samples.first())
        .map_or(0, |s| s.measures.particles);
    let panels: Vec<Panel> = MEASURES
        .iter()
        .zip(&b.stats)
        .map(|(m, s)| Panel {
            title: if m.key == "n_eff" {
                format!("{} of {particles} particles", m.title)
            } else {
                m.title.into()
            },
            x_label: "distance travelled (m)".into(),
            y_label: m.unit.into(),
            bands: vec![Band {
                label: format!(
                    "{}–{} % of the realizations",
                    BAND_PERCENTILES.0, BAND_PERCENTILES.1
                ),
                points: b
                    .distance_m
                    .iter()
                    .zip(s)
                    .map(|(&d, v)| (d, v.lower, v.upper))
                    .collect(),
                color: 0,
            }],
            series: vec![Series {
                label: format!("mean of {n} {}", plural(n, "realization", "realizations")),
                points: b
                    .distance_m
                    .iter()
                    .zip(s)
                    .map(|(&d, v)| (d, v.mean))
                    .collect(),
                color: 0,
                stroke: Stroke::Thin,
            }],
            markers: markers.clone(),
            // Beside the chart: inside, it would need headroom that stretches
            // bounded axes (N_eff past the particle count).
            legend_outside: true,
            ..Panel::default()
        })
        .collect();
    out.png(&line_charts(&panels, 2, (960, 520))?)?;
    let snapshots = write_snapshots(out, ensemble)?;
    Ok(summary(ensemble, seconds, &snapshots))
}

fn write_runs_csv(out: &Output, ensemble: &Ensemble) -> anyhow::Result<()> {
    let path = out.dir.join(format!("{}_runs.csv", out.stem));
    emslam_io::write_atomically(&path, |w| {
        writeln!(
            w,
            "seed,update,scan,timestamp,distance_m,emmi,emi_bits,joint_entropy_nats,\
             path_entropy_nats,n_eff,n_eff_before_resampling,resampled,particle_area_m2"
        )?;
        for r in &ensemble.realizations {
            for s in &r.samples {
                let m = &s.measures;
                writeln!(
                    w,
                    "{},{},{},{:.6},{:.4},{},{},{},{},{},{},{},{}",
                    r.seed,
                    s.update,
                    s.scan,
                    s.timestamp,
                    s.distance_m,
                    m.emmi,
                    m.emi_bits,
                    m.joint_entropy_nats,
                    m.path_entropy_nats,
                    m.n_eff,
                    s.n_eff_before_resampling,
                    u8::from(s.resampled),
                    m.particle_area_m2
                )?;
            }
        }
        Ok(())
    })
    .with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `<stem>_em_<k>.png` for the first realization's snapshots; returns
/// (file name, label, distance) of each.
fn write_snapshots(
    out: &Output,
    ensemble: &Ensemble,
) -> anyhow::Result<Vec<(String, String, f64)>> {
    let Some(first) = ensemble.realizations.first() else {
        return Ok(Vec::new());
    };
    let mut written = Vec::new();
    for (k, s) in first.snapshots.iter().enumerate() {
        let name = format!("{}_em_{}.png", out.stem, k + 1);
        let path = out.dir.join(&name);
        emslam_io::mapimage::write_image_picture(
            &path,
            &s.image,
            &emslam_io::mapimage::Picture::default(),
        )
        .with_context(|| format!("cannot write {}", path.display()))?;
        written.push((name, s.label.clone(), s.distance_m));
    }
    Ok(written)
}

fn summary(ensemble: &Ensemble, seconds: f64, snapshots: &[(String, String, f64)]) -> String {
    let n = ensemble.realizations.len();
    let mut s = format!(
        "{n} {} on {}, {:.1} m each; true loop closures at {} m\n",
        plural(n, "realization", "realizations"),
        ensemble.source,
        ensemble.total_m,
        ensemble
            .closures_m
            .iter()
            .map(|c| format!("{c:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    match closure_effect(ensemble) {
        Some(e) => {
            for (m, (before, after, up)) in MEASURES.iter().zip(&e.per_measure) {
                s.push_str(&format!(
                    "  {:<14} mean over the {BEFORE_M} m before the closure {before:.4}, {AFTER_M} m after it {after:.4} (higher after in {up}/{n})\n",
                    m.key
                ));
            }
        }
        None => s.push_str("  no closure inside every realization: no before/after figures\n"),
    }
    let ates: Vec<f64> = ensemble
        .realizations
        .iter()
        .filter_map(|r| r.ate_rms_m)
        .collect();
    if !ates.is_empty() {
        let (mean, std) = mean_std(ates.iter().copied());
        s.push_str(&format!(
            "  trajectory error (ATE RMS) {mean:.3} ± {std:.3} m\n"
        ));
    }
    let per_run: Vec<f64> = ensemble.realizations.iter().map(|r| r.seconds).collect();
    let (mean, _) = mean_std(per_run.iter().copied());
    s.push_str(&format!(
        "  {seconds:.1} s wall time for all, {mean:.1} s per realization on {} threads\n",
        rayon::current_num_threads()
    ));
    for (name, label, d) in snapshots {
        s.push_str(&format!("  EM snapshot {name}: {label}, at {d:.1} m\n"));
    }
    s
}

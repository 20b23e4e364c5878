//! The uncertainty measures of `emslam map`: after every due filter update, the
//! measures of [`emslam_slam::uncertainty`] as one row; at the end `metrics.csv`,
//! `uncertainty.png` (Fig. 8 e–h of Blanco et al. 2008) and the expected map
//! (`expected_map.pgm`/`.yaml`/`.png`); on
//! request, expected-map snapshots `em_XXXXX.png` along the way.
//!
//! Each row also goes through the loop-closure detectors of
//! [`emslam_slam::detect`] (EMMI, N_eff, particle area): their firings are columns
//! of `metrics.csv`, lists in the summary and green lines in `uncertainty.png`.
//!
//! Only the time spent in `measure` is counted as metrics time, so the summary can
//! state what the measures cost next to the mapping itself. Every figure in the CSV
//! is deterministic (no timings in it), so runs can be compared byte for byte.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde_json::json;

use emslam_experiments::outputs::{self, MARGIN_CELLS};
use emslam_experiments::uncertainty_plot;
use emslam_io::carmen::LaserReading;
use emslam_io::mapimage;
use emslam_slam::detect::{ClosureFlags, DetectorsConfig, LoopClosureDetectors};
use emslam_slam::uncertainty::{
    Measurer, StepMeasures, UncertaintyConfig, measure, measure_with_map,
};
use emslam_slam::{Rbpf, StepReport};

/// Runs of `measure` on the final particles whose best time the summary reports.
const FINAL_TIMING_RUNS: usize = 5;

/// One row of `metrics.csv`.
pub(crate) struct Row {
    pub(crate) update: usize,
    scan: usize,
    timestamp: f64,
    pub(crate) distance_m: f64,
    pub(crate) resampled: bool,
    pub(crate) n_eff_before_resampling: f64,
    /// Mean match score of the particles (fraction of end points on a wall).
    match_score: f64,
    /// Particles whose match was rejected.
    rejected_matches: usize,
    /// Share of the scan the best particle's map contradicts.
    contradiction_share: f64,
    pub(crate) measures: StepMeasures,
    pub(crate) closures: ClosureFlags,
}

/// Collects the measures during a mapping run and writes them out at the end.
pub struct MetricsRecorder {
    out: PathBuf,
    every: usize,
    snapshots: usize,
    config: UncertaintyConfig,
    /// Measures each recorded update (its configuration checked once; it keeps the
    /// path entropy's walk from one update to the next, the same bits as a fresh one).
    measurer: Measurer,
    detectors: LoopClosureDetectors,
    rows: Vec<Row>,
    resampling_distances_m: Vec<f64>,
    distance_m: f64,
    previous_odometry: Option<[f64; 2]>,
    measure_s: f64,
    last_measure_s: f64,
    snapshot_s: f64,
    snapshots_written: usize,
}

impl MetricsRecorder {
    /// Measures every `every` updates (0: never) and writes an EM snapshot every
    /// `snapshots` updates (0: never), into `out`.
    pub fn new(out: &Path, every: usize, snapshots: usize) -> Self {
        MetricsRecorder {
            out: out.to_path_buf(),
            every,
            snapshots,
            config: UncertaintyConfig::default(),
            measurer: Measurer::new(UncertaintyConfig::default())
                .expect("the default uncertainty configuration is valid"),
            detectors: LoopClosureDetectors::new(&DetectorsConfig::default())
                .expect("the default detectors are valid"),
            rows: Vec::new(),
            resampling_distances_m: Vec::new(),
            distance_m: 0.0,
            previous_odometry: None,
            measure_s: 0.0,
            last_measure_s: 0.0,
            snapshot_s: 0.0,
            snapshots_written: 0,
        }
    }

    /// The latest row (for `--record`).
    pub(crate) fn last_row(&self) -> Option<&Row> {
        self.rows.last()
    }

    /// Seconds spent measuring the recorded rows (summary.json's `metrics_time_s`).
    pub(crate) fn measure_seconds(&self) -> f64 {
        self.measure_s
    }

    /// Whether any row is recorded.
    pub fn enabled(&self) -> bool {
        self.every > 0
    }

    /// Call after the filter processed scan `scan` (`reading`) with `report`.
    pub fn after_scan(
        &mut self,
        filter: &Rbpf,
        scan: usize,
        reading: &LaserReading,
        report: &StepReport,
    ) -> anyhow::Result<()> {
        // Distance travelled: the length of the odometry path, scan to scan.
        let here = [reading.odom_from_robot.x, reading.odom_from_robot.y];
        if let Some(prev) = self.previous_odometry {
            self.distance_m += (here[0] - prev[0]).hypot(here[1] - prev[1]);
        }
        self.previous_odometry = Some(here);
        let Some(update) = report.update else {
            return Ok(());
        };
        if report.resampled {
            self.resampling_distances_m.push(self.distance_m);
        }
        let due = |k: usize| k > 0 && update % k == 0;
        let (row_due, snapshot_due) = (due(self.every), due(self.snapshots));
        if !(row_due || snapshot_due) {
            return Ok(());
        }
        let started = Instant::now();
        // The expected map is only kept (which costs a little more) for a snapshot.
        let (measures, em) = if snapshot_due {
            let (m, em) = measure_with_map(filter, &self.config)
                .with_context(|| format!("cannot measure the particles at update {update}"))?;
            (m, Some(em))
        } else {
            let m = self
                .measurer
                .measure(filter)
                .with_context(|| format!("cannot measure the particles at update {update}"))?;
            (m, None)
        };
        let elapsed = started.elapsed().as_secs_f64();
        if row_due {
            self.measure_s += elapsed;
            self.last_measure_s = elapsed;
            let closures = self.detectors.push(&measures, report.n_eff);
            self.rows.push(Row {
                update,
                scan,
                timestamp: reading.timestamp,
                distance_m: self.distance_m,
                resampled: report.resampled,
                n_eff_before_resampling: report.n_eff,
                match_score: report.match_score,
                rejected_matches: report.rejected_matches,
                contradiction_share: report.contradiction_share,
                measures,
                closures,
            });
        }
        if let Some(em) = em {
            let started = Instant::now();
            let path = self.out.join(format!("em_{update:05}.png"));
            let written = mapimage::write_expected_map_picture(
                &path,
                &em,
                MARGIN_CELLS,
                &mapimage::Picture::default(),
            )
            .with_context(|| format!("cannot write {}", path.display()))?;
            if written.is_some() {
                self.snapshots_written += 1;
            }
            self.snapshot_s += started.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// Writes `expected_map.pgm` + `.yaml` (the data) and `expected_map.png` (the
    /// picture) of the final particles, streamed, and, when rows
    /// were recorded, `metrics.csv` and `uncertainty.png`; returns the summary's
    /// part about the measures.
    pub fn finish(&self, filter: &Rbpf) -> anyhow::Result<serde_json::Value> {
        // The cost of one measure on the final (largest) particle set, best of a few
        // runs so that a busy machine inflates it less than the per-update timings.
        let final_measure_ms = (0..FINAL_TIMING_RUNS)
            .map(|_| {
                let started = Instant::now();
                measure(filter, &self.config).map(|_| 1e3 * started.elapsed().as_secs_f64())
            })
            .collect::<Result<Vec<f64>, _>>()
            .context("cannot measure the final particles")?
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        let last = measure(filter, &self.config).context("cannot measure the final particles")?;
        outputs::write_expected_map_files(&self.out, filter)?;
        if self.enabled() {
            self.write_csv()?;
            self.write_plot()?;
        }
        let rows = self.rows.len();
        let fired = |f: fn(&ClosureFlags) -> bool| -> Vec<serde_json::Value> {
            self.rows
                .iter()
                .filter(|r| f(&r.closures))
                .map(|r| json!({"update": r.update, "scan": r.scan, "timestamp": r.timestamp, "distance_m": r.distance_m}))
                .collect()
        };
        Ok(json!({
            "loop_closures_detected": {
                "emmi": fired(|c| c.emmi),
                "n_eff": fired(|c| c.n_eff),
                "particle_area": fired(|c| c.particle_area),
            },
            "metrics_every": self.every,
            "metrics_rows": rows,
            "metrics_time_s": self.measure_s,
            "measure_kernel": emslam_core::expected::kernel_build(),
            "measure_mean_ms": if rows > 0 { 1e3 * self.measure_s / rows as f64 } else { 0.0 },
            "measure_last_ms": 1e3 * self.last_measure_s,
            "measure_final_best_ms": final_measure_ms,
            "em_snapshots_every": self.snapshots,
            "em_snapshots_written": self.snapshots_written,
            "em_snapshots_time_s": self.snapshot_s,
            "final_measures": serde_json::to_value(last)?,
        }))
    }

    fn write_csv(&self) -> anyhow::Result<()> {
        let path = self.out.join("metrics.csv");
        emslam_io::write_atomically(&path, |w| {
            writeln!(
                w,
                "step,scan,timestamp,distance_m,emi_bits,emmi,em_observed_cells,\
                 joint_entropy_nats,joint_path_term_nats,joint_map_term_nats,\
                 path_entropy_nats,n_eff,particle_area_m2,resampled,\
                 n_eff_before_resampling,path_entropy_xy_nats,em_area_m2,\
                 joint_map_region_cells,closure_emmi,closure_n_eff,closure_particle_area,\
                 match_score,rejected_matches,contradiction_share"
            )?;
            for r in &self.rows {
                let m = &r.measures;
                writeln!(
                    w,
                    "{},{},{:.6},{:.4},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{},{:.4}",
                    r.update,
                    r.scan,
                    r.timestamp,
                    r.distance_m,
                    m.emi_bits,
                    m.emmi,
                    m.em_observed_cells,
                    m.joint_entropy_nats,
                    m.joint_path_term_nats,
                    m.joint_map_term_nats,
                    m.path_entropy_nats,
                    m.n_eff,
                    m.particle_area_m2,
                    u8::from(r.resampled),
                    r.n_eff_before_resampling,
                    m.path_entropy_xy_nats,
                    m.em_area_m2,
                    m.joint_map_region_cells,
                    u8::from(r.closures.emmi),
                    u8::from(r.closures.n_eff),
                    u8::from(r.closures.particle_area),
                    r.match_score,
                    r.rejected_matches,
                    r.contradiction_share,
                )?;
            }
            Ok(())
        })
        .with_context(|| format!("cannot write {}", path.display()))
    }

    fn write_plot(&self) -> anyhow::Result<()> {
        let particles = self.rows.last().map_or(0, |r| r.measures.particles);
        let mut trace = uncertainty_plot::Trace::new(particles, Vec::new());
        for &d in &self.resampling_distances_m {
            trace.resampled_at(d);
        }
        for r in &self.rows {
            trace.push(r.distance_m, &r.measures, &r.closures);
        }
        let path = self.out.join("uncertainty.png");
        uncertainty_plot::render(&trace)
            .and_then(|rgb| rgb.write_png(&path))
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

//! The demo: the paper in one run, with no data needed.
//!
//! Two laps of the built-in `loop` world (a 60 m × 40 m ring of corridors, 188 m
//! a lap) are simulated and written as a CARMEN log with its truth; the log is read
//! back and mapped with the particle filter as `emslam map` would, measuring the
//! expected map and the paper's uncertainty measures at every filter update; and
//! the result is scored against the truth. What the run shows is what the paper
//! is about: while the robot drives the first lap its odometry drifts, the
//! particles disagree about where the walls are and the expected map blurs; when it
//! comes back to its start the loop closes, the particles that drifted lose their
//! weight, the particle cloud collapses and EMMI jumps.
//!
//! Files written into the output folder (see [`FILES`]); `report.txt` says in
//! words what happened, with the figures.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;

use emslam_core::Pose2;
use emslam_core::evaluation::{AbsoluteTrajectoryErrors, Alignment};
use emslam_io::carmen::{ReadOptions, read_log};
use emslam_io::mapimage;
use emslam_io::trajectory::{Stamped, write_trajectory};
use emslam_sim::{Scenario, simulate_in};
use emslam_slam::detect::{ClosureFlags, DetectorsConfig, LoopClosureDetectors};
use emslam_slam::uncertainty::{StepMeasures, UncertaintyConfig, measure, measure_with_map};
use emslam_slam::{MappingSession, RbpfConfig};

use crate::evaluation::{DEFAULT_TOLERANCE_CELLS, ate, score_with};
use crate::figure::detection::{LEAD_M, MAX_DELAY_M, Verdict, judge};
use crate::figure::ensemble::{true_closures_m, world_region};
use crate::mapscore::MapScore;
use crate::outputs::MARGIN_CELLS;
use crate::plural;
use crate::simulation::{
    LapEnd, drift_at_lap_end, lap_length, truth_path, world_and_start, write_log, write_maps,
    write_truth,
};
use crate::uncertainty_plot::{self, Trace};

/// Every file the demo writes, with what it holds.
pub const FILES: [(&str, &str); 15] = [
    ("loop.clf.gz", "the simulated CARMEN log"),
    ("loop.truth.txt", "the true pose at every scan"),
    (
        "map.png",
        "the best particle's map, its path red, the true path green",
    ),
    ("map.pgm", "the map for ROS map_server (with map.yaml)"),
    ("map.yaml", "map_server's description of map.pgm"),
    ("trajectory.txt", "the filter's pose at every scan"),
    (
        "expected_map.png",
        "the expected map at the end, as a picture with a scale bar",
    ),
    (
        "expected_map.pgm",
        "the expected map at the end, one grey level per cell (with expected_map.yaml)",
    ),
    (
        "expected_map.yaml",
        "map_server's description of expected_map.pgm",
    ),
    (
        "em_before_closure.png",
        "the expected map just before the loop closes: blurred where the particles disagree",
    ),
    (
        "em_after_closure.png",
        "the expected map just after the loop closed: sharp again",
    ),
    (
        "uncertainty.png",
        "EMMI, joint entropy, N_eff and particle area against distance travelled, with the true and the detected closures",
    ),
    (
        "metrics.csv",
        "every measure at every filter update, and which detectors fired",
    ),
    (
        "map_errors.png",
        "the map's cells that contradict the world, red and blue, with a legend",
    ),
    ("report.txt", "what happened, in words and figures"),
];

/// The report tells a closure as seen when the particle area after it is below this
/// fraction of the area before it.
const COLLAPSE_RATIO: f64 = 0.5;
/// How much of the run the report compares before and after the closure, metres.
const AROUND_CLOSURE_M: f64 = 20.0;
/// The EM snapshots: this far before and after the true closure, metres.
const SNAPSHOT_BEFORE_M: f64 = 5.0;
const SNAPSHOT_AFTER_M: f64 = 15.0;

/// What to run.
#[derive(Clone, Debug)]
pub struct DemoSpec {
    /// Seed of the simulation and of the filter (the filter's own is replaced).
    pub seed: u64,
    /// Laps of the loop.
    pub laps: u32,
    /// Cap on simulated time, seconds (for quick checks).
    pub duration_s: Option<f64>,
    /// The filter.
    pub filter: RbpfConfig,
}

/// One measured filter update.
struct Row {
    update: usize,
    scan: usize,
    distance_m: f64,
    measures: StepMeasures,
    n_eff_before_resampling: f64,
    resampled: bool,
    closures: ClosureFlags,
}

/// What the demo found; [`Demo::report`] puts it in words.
pub struct Demo {
    scenario: Scenario,
    particles: usize,
    scans: usize,
    distance_m: f64,
    sim_time_s: f64,
    lap_end: Option<LapEnd>,
    drift_at_end_m: f64,
    closures_m: Vec<f64>,
    odometry: AbsoluteTrajectoryErrors,
    filter: AbsoluteTrajectoryErrors,
    map: MapScore,
    rows: Vec<Row>,
    resamplings: usize,
    snapshots: Vec<(&'static str, f64)>,
    /// The files of [`FILES`] this run wrote (the snapshots need a closure).
    files: Vec<(&'static str, &'static str)>,
    /// Seconds: simulate and write, map and measure, score and write.
    times_s: [f64; 3],
}

/// Runs the demo, writing every file of [`FILES`] into `out` (an existing
/// folder); `on_scan(done, total)` is called as the log is mapped.
///
/// # Errors
/// Invalid parameters, and any file that cannot be written.
pub fn run(
    spec: &DemoSpec,
    out: &Path,
    on_scan: &mut dyn FnMut(usize, usize),
) -> anyhow::Result<Demo> {
    let started = Instant::now();
    let mut config = spec.filter.clone();
    config.seed = spec.seed;
    config.validate().context("invalid parameters")?;
    let mut scenario = Scenario::builtin("loop").context("the built-in loop scenario")?;
    scenario.seed = spec.seed;
    scenario.path.laps = spec.laps;
    if let Some(d) = spec.duration_s {
        scenario.duration_s = d;
    }
    scenario.validate().context("invalid parameters")?;

    // 1. Simulate and write the log with its truth.
    let (world, start) = world_and_start(&scenario)?;
    let sim = simulate_in(&scenario, &world).context("the simulation failed")?;
    anyhow::ensure!(!sim.steps.is_empty(), "the scenario produced no scans");
    let log_path = out.join("loop.clf.gz");
    write_log(&log_path, &scenario, &sim)?;
    write_truth(&truth_path(&log_path), &sim)?;
    let closures_m = true_closures_m(&sim);
    let travelled = sim.distance_travelled();
    let t_sim = started.elapsed().as_secs_f64();

    // 2. Map it, reading the log back as `emslam map` would, measuring at every
    // update and keeping the expected map just before and after the closure.
    let log = read_log(
        &log_path,
        &ReadOptions {
            keep_file_order: true,
            ..ReadOptions::default()
        },
    )?;
    anyhow::ensure!(
        log.lasers.len() == travelled.len(),
        "the log holds {} scans, the simulation {}",
        log.lasers.len(),
        travelled.len()
    );
    let measures_config = UncertaintyConfig {
        joint_map_region: world_region(&world, config.grid.resolution),
        ..UncertaintyConfig::default()
    };
    let mut moments: Vec<(&'static str, f64)> = closures_m
        .first()
        .map(|&c| {
            vec![
                ("em_before_closure.png", c - SNAPSHOT_BEFORE_M),
                ("em_after_closure.png", c + SNAPSHOT_AFTER_M),
            ]
        })
        .unwrap_or_default();
    let mut snapshots = Vec::new();
    let mut session = MappingSession::new(config)?;
    let mut detectors = LoopClosureDetectors::new(&DetectorsConfig::default())?;
    let mut rows = Vec::new();
    let total = log.lasers.len();
    for (scan, (laser, &distance_m)) in log.lasers.iter().zip(&travelled).enumerate() {
        let report = session.process(laser.odom_from_robot, laser.robot_from_laser, &laser.scan);
        on_scan(scan + 1, total);
        let Some(update) = report.update else {
            continue;
        };
        let filter = session.filter();
        let measures = match moments.first() {
            Some(&(name, at)) if distance_m >= at => {
                let (m, em) = measure_with_map(filter, &measures_config)
                    .with_context(|| format!("cannot measure the particles at update {update}"))?;
                write_em(out, name, &em)?;
                snapshots.push((name, distance_m));
                moments.remove(0);
                m
            }
            _ => measure(filter, &measures_config)
                .with_context(|| format!("cannot measure the particles at update {update}"))?,
        };
        let closures = detectors.push(&measures, report.n_eff);
        rows.push(Row {
            update,
            scan,
            distance_m,
            measures,
            n_eff_before_resampling: report.n_eff,
            resampled: report.resampled,
            closures,
        });
    }
    let t_map = started.elapsed().as_secs_f64();

    // 3. Score and write the outputs.
    let stamp = |poses: &mut dyn Iterator<Item = Pose2>| -> Vec<Stamped> {
        log.lasers
            .iter()
            .zip(poses)
            .map(|(l, pose)| Stamped {
                timestamp: l.timestamp,
                pose,
            })
            .collect()
    };
    let estimate = stamp(&mut session.corrected_trajectory().into_iter());
    let odometry = stamp(&mut log.lasers.iter().map(|l| l.odom_from_robot));
    let truth: Vec<Stamped> = log
        .true_poses
        .iter()
        .map(|t| Stamped {
            timestamp: t.timestamp,
            pose: t.world_from_robot,
        })
        .collect();
    let filter = session.filter();
    let best = filter.best().context("the log produced no filter update")?;
    let image = mapimage::image_from_grid(&best.grid, MARGIN_CELLS).context("the map is empty")?;
    write_maps(out, &best.grid, &estimate, &truth)?;
    let traj = out.join("trajectory.txt");
    emslam_io::write_atomically(&traj, |w| write_trajectory(w, &estimate))
        .with_context(|| format!("cannot write {}", traj.display()))?;
    crate::outputs::write_expected_map_files(out, filter)?;
    let map = score_with(
        &image,
        &world,
        start,
        Pose2::IDENTITY,
        DEFAULT_TOLERANCE_CELLS,
        Some(&out.join("map_errors.png")),
    )?;
    let particles = filter.particles().len();
    write_metrics(out, &rows)?;
    let trace = trace(&rows, particles, &closures_m);
    let plot = out.join("uncertainty.png");
    uncertainty_plot::render(&trace)
        .and_then(|rgb| rgb.write_png(&plot))
        .with_context(|| format!("cannot write {}", plot.display()))?;
    let mut demo = Demo {
        particles,
        scans: sim.steps.len(),
        distance_m: travelled.last().copied().unwrap_or(0.0),
        sim_time_s: sim.steps.last().map_or(0.0, |s| s.timestamp),
        lap_end: drift_at_lap_end(&sim, lap_length(&scenario)?),
        drift_at_end_m: sim.odometry_drift().last().copied().unwrap_or(0.0),
        closures_m,
        odometry: ate(&odometry, &truth, Alignment::BestRigid)?,
        filter: ate(&estimate, &truth, Alignment::BestRigid)?,
        map,
        resamplings: session.stats().resamplings,
        rows,
        snapshots,
        scenario,
        files: FILES
            .into_iter()
            .filter(|(f, _)| *f == "report.txt" || out.join(f).exists())
            .collect(),
        times_s: [t_sim, t_map - t_sim, 0.0],
    };
    demo.times_s[2] = started.elapsed().as_secs_f64() - t_map;
    let text = demo.report();
    let path = out.join("report.txt");
    emslam_io::write_atomically(&path, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(demo)
}

fn write_em(out: &Path, name: &str, em: &emslam_core::expected::ExpectedMap) -> anyhow::Result<()> {
    let path = out.join(name);
    mapimage::write_expected_map_picture(&path, em, MARGIN_CELLS, &mapimage::Picture::default())
        .with_context(|| format!("cannot write {}", path.display()))?
        .context("the expected map is empty")?;
    Ok(())
}

fn write_metrics(out: &Path, rows: &[Row]) -> anyhow::Result<()> {
    let path = out.join("metrics.csv");
    emslam_io::write_atomically(&path, |w| {
        writeln!(
            w,
            "update,scan,distance_m,emmi,emi_bits,joint_entropy_nats,path_entropy_nats,\
             n_eff,n_eff_before_resampling,resampled,particle_area_m2,\
             closure_emmi,closure_n_eff,closure_particle_area"
        )?;
        for r in rows {
            let m = &r.measures;
            writeln!(
                w,
                "{},{},{:.4},{},{},{},{},{},{},{},{},{},{},{}",
                r.update,
                r.scan,
                r.distance_m,
                m.emmi,
                m.emi_bits,
                m.joint_entropy_nats,
                m.path_entropy_nats,
                m.n_eff,
                r.n_eff_before_resampling,
                u8::from(r.resampled),
                m.particle_area_m2,
                u8::from(r.closures.emmi),
                u8::from(r.closures.n_eff),
                u8::from(r.closures.particle_area),
            )?;
        }
        Ok(())
    })
    .with_context(|| format!("cannot write {}", path.display()))
}

fn trace(rows: &[Row], particles: usize, closures_m: &[f64]) -> Trace {
    let mut trace = Trace::new(particles, closures_m.to_vec());
    for r in rows {
        if r.resampled {
            trace.resampled_at(r.distance_m);
        }
        trace.push(r.distance_m, &r.measures, &r.closures);
    }
    trace
}

impl Demo {
    /// The mean of `f` over the updates in `[a, b]` metres, NaN when none.
    fn mean_over(&self, a: f64, b: f64, f: fn(&StepMeasures) -> f64) -> f64 {
        let v: Vec<f64> = self
            .rows
            .iter()
            .filter(|r| (a..=b).contains(&r.distance_m))
            .map(|r| f(&r.measures))
            .collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    }

    /// The largest `f` over the updates in `[a, b]` metres.
    fn max_over(&self, a: f64, b: f64, f: fn(&StepMeasures) -> f64) -> f64 {
        self.rows
            .iter()
            .filter(|r| (a..=b).contains(&r.distance_m))
            .map(|r| f(&r.measures))
            .fold(f64::NAN, f64::max)
    }

    /// The time the filter took to map and measure, seconds.
    pub fn mapping_s(&self) -> f64 {
        self.times_s[1]
    }

    /// The report, in words: what the robot did, what the particles did before,
    /// at and after the loop closure, what the detectors saw, and how good the
    /// result is.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let sc = &self.scenario;
        s.push_str(&format!(
            "emslam {} demo: {} {} of the simulated `{}` world (a 60 m x 40 m ring of corridors), seed {}, {} particles, {} threads\n\n",
            env!("CARGO_PKG_VERSION"),
            sc.path.laps,
            plural(sc.path.laps as usize, "lap", "laps"),
            sc.name,
            sc.seed,
            self.particles,
            rayon::current_num_threads()
        ));
        s.push_str("What happened\n");
        let mut story = format!(
            "The robot drove {:.1} m in {:.0} s of simulated time ({} laser scans).",
            self.distance_m, self.sim_time_s, self.scans
        );
        match self.lap_end {
            Some(l) => story.push_str(&format!(
                " Its odometry drifted: when it came back to its start after {:.1} m, the odometry put it {:.2} m and {:.1} degrees away ({:.2} m at the end).",
                l.travelled_m, l.drift_m, l.heading_drift_deg, self.drift_at_end_m
            )),
            None => story.push_str(&format!(
                " The run is shorter than a lap; the odometry drifted {:.2} m.",
                self.drift_at_end_m
            )),
        }
        s.push_str(&wrap(&story));
        let area = |m: &StepMeasures| m.particle_area_m2;
        let emmi = |m: &StepMeasures| m.emmi;
        match self.closures_m.first() {
            Some(&c) => {
                let before = c - AROUND_CLOSURE_M;
                let area_peak = self.max_over(0.0, c, area);
                let area_before = self.mean_over(before, c, area);
                let area_after = self.mean_over(c + 10.0, c + AROUND_CLOSURE_M, area);
                let emmi_before = self.mean_over(before, c, emmi);
                let emmi_after = self.mean_over(c + 10.0, c + AROUND_CLOSURE_M, emmi);
                s.push_str(&wrap(&format!(
                    "The loop closed at {c:.1} m, where the robot saw its start again. Before that, \
                     the particles disagreed more and more about where the robot was: the particle \
                     area grew to {area_peak:.2} m² and was {area_before:.2} m² on average over the \
                     last {AROUND_CLOSURE_M:.0} m, and the expected map is blurred where their maps \
                     differ (em_before_closure.png{}). EMMI, the mean information of the expected \
                     map, was {emmi_before:.3} bits/cell there."
                    ,
                    self.snapshot_at("em_before_closure.png"),
                )));
                // The story follows the numbers: a cloud that did not shrink to under
                // half is not told as a closure the filter saw.
                let collapsed = area_after < COLLAPSE_RATIO * area_before;
                let numbers = format!(
                    "from 10 m to {AROUND_CLOSURE_M:.0} m after it the particle area was \
                     {area_after:.3} m² ({}), EMMI {emmi_after:.3} bits/cell ({})",
                    ratio_words(area_after, area_before),
                    change_words(emmi_after - emmi_before, "bits/cell"),
                );
                s.push_str(&wrap(&if collapsed {
                    format!(
                        "At the closure, the particles whose maps did not fit the start lost their \
                         weight and were resampled away: {numbers}, and the expected map is sharp \
                         (em_after_closure.png{}).",
                        self.snapshot_at("em_after_closure.png"),
                    )
                } else {
                    format!(
                        "The particle cloud did not collapse at the closure: {numbers}; the \
                         filter did not settle on one explanation of the loop \
                         (em_after_closure.png{}).",
                        self.snapshot_at("em_after_closure.png"),
                    )
                }));
            }
            None => s.push_str(&wrap(
                "The run ended before the robot came back to its start: there was no loop to close.",
            )),
        }
        s.push_str(&self.detections_text());
        s.push_str("\nHow good the result is\n");
        let e = |name: &str, a: &AbsoluteTrajectoryErrors| {
            format!(
                "  {name} {:.3} m RMS from the true path (max {:.3} m; rotation {:.2} degrees RMS)\n",
                a.translation_m.rms, a.translation_m.max, a.rotation_deg.rms
            )
        };
        s.push_str("  absolute trajectory error, after the best rigid alignment:\n");
        s.push_str(&e("  odometry alone:", &self.odometry));
        s.push_str(&e("  the filter:    ", &self.filter));
        let m = &self.map;
        s.push_str(&wrap(&format!(
            "map: {:.3} % of its {} observed cells contradict the world ({} false occupied of {} \
             occupied, {} false free of {} free; map_errors.png shows where), not counting the {} \
             cells within {:.2} m of a wall",
            100.0 * m.error_rate(),
            m.observed,
            m.false_occupied,
            m.occupied,
            m.false_free,
            m.free,
            m.near_wall,
            m.tolerance_m
        )));
        s.push_str(&format!(
            "  filter: {} updates, {} resamplings\n",
            self.rows.len(),
            self.resamplings
        ));
        let [sim, map, score] = self.times_s;
        s.push_str(&format!(
            "\nWall time {:.1} s: simulate and write {sim:.1} s, map and measure every update {map:.1} s,\nscore and write {score:.1} s\n",
            sim + map + score
        ));
        s.push_str("\nFiles\n");
        for (name, what) in &self.files {
            s.push_str(&format!("  {name:<22} {what}\n"));
        }
        s
    }

    fn snapshot_at(&self, name: &str) -> String {
        self.snapshots.iter().find(|(n, _)| *n == name).map_or_else(
            || ", not taken: the run ended first".into(),
            |(_, d)| format!(", at {d:.1} m"),
        )
    }

    /// Which detectors found the closure, how late, and how often they fired
    /// elsewhere.
    fn detections_text(&self) -> String {
        let mut s = wrap(&format!(
            "The loop-closure detectors (a detection from {LEAD_M:.0} m before to \
             {MAX_DELAY_M:.0} m after the true closure counts; any other is a false alarm):"
        ));
        let detectors: [(&str, Fired); 3] = [
            ("EMMI rise", |c| c.emmi),
            ("N_eff fall", |c| c.n_eff),
            ("particle-area fall", |c| c.particle_area),
        ];
        for (name, fired) in detectors {
            let at: Vec<f64> = self
                .rows
                .iter()
                .filter(|r| fired(&r.closures))
                .map(|r| r.distance_m)
                .collect();
            let verdicts = judge(&at, &self.closures_m);
            let found: Vec<String> = at
                .iter()
                .zip(&verdicts)
                .filter_map(|(&d, v)| match v {
                    Verdict::Detects(k) => {
                        let delay = d - self.closures_m[*k];
                        Some(format!(
                            "found it at {d:.1} m ({:.1} m {})",
                            delay.abs(),
                            if delay < 0.0 { "early" } else { "late" }
                        ))
                    }
                    _ => None,
                })
                .collect();
            let false_alarms = verdicts
                .iter()
                .filter(|v| **v == Verdict::FalseAlarm)
                .count();
            s.push_str(&format!(
                "    {name:<19} {}; {false_alarms} false {} over {:.0} m\n",
                if found.is_empty() {
                    "missed it".to_string()
                } else {
                    found.join(", ")
                },
                plural(false_alarms, "alarm", "alarms"),
                self.distance_m
            ));
        }
        s
    }
}

/// Reads one detector's flag.
type Fired = fn(&ClosureFlags) -> bool;

/// A paragraph filled to 88 columns, indented by two spaces.
fn wrap(paragraph: &str) -> String {
    const WIDTH: usize = 88;
    let mut out = String::new();
    let mut line = String::from(" ");
    for word in paragraph.split_whitespace() {
        if line.chars().count() + 1 + word.chars().count() > WIDTH && !line.trim().is_empty() {
            out.push_str(&line);
            out.push('\n');
            line = String::from(" ");
        }
        line.push(' ');
        line.push_str(word);
    }
    if !line.trim().is_empty() {
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// "2 % of what it was before", "3.2 times what it was before".
fn ratio_words(after: f64, before: f64) -> String {
    if !(after.is_finite() && before.is_finite()) || before <= 0.0 {
        return "no comparison".into();
    }
    let r = after / before;
    if r < 1.0 {
        format!("{:.0} % of what it was before the closure", 100.0 * r)
    } else {
        format!("{r:.1} times what it was before the closure")
    }
}

/// "up 0.061 bits/cell", "down …".
fn change_words(delta: f64, unit: &str) -> String {
    if !delta.is_finite() {
        return "no comparison".into();
    }
    format!(
        "{} {:.3} {unit}",
        if delta >= 0.0 { "up" } else { "down" },
        delta.abs()
    )
}

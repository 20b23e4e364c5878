//! `emslam demo`: the whole system on a fresh machine with no data.
//!
//! Simulates two laps of the built-in `loop` (a 60 m × 40 m ring of corridors,
//! 188 m a lap), writes the log and its truth as `emslam simulate` does, reads the
//! log back and maps it with the particle filter as `emslam map` does, then scores
//! the result against the truth: odometry drift at the end of the first lap, the
//! absolute trajectory error of the raw odometry and of the filter, and the map's
//! cells that contradict the world (see [`crate::mapscore`]). Everything lands in
//! one directory with a short `report.txt`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

use emslam_core::Pose2;
use emslam_core::evaluation::{AbsoluteTrajectoryErrors, Alignment};
use emslam_io::carmen::{LaserLog, ReadOptions, read_log};
use emslam_io::mapimage;
use emslam_io::trajectory::{Stamped, write_trajectory};
use emslam_sim::{Scenario, simulate_in};
use emslam_slam::{MappingSession, RbpfConfig};

use crate::eval::{DEFAULT_TOLERANCE_CELLS, ate, score_with};
use crate::mapscore::MapScore;
use crate::simulate::{
    LapEnd, drift_at_lap_end, lap_length, truth_path, world_and_start, write_log, write_truth,
};
use crate::util::ensure_dir;

/// Arguments of `emslam demo`.
#[derive(Args, Debug)]
#[command(after_help = "\
Writes into DIR: loop.clf.gz (the simulated CARMEN log), loop.truth.txt (true pose
per scan), map.pgm + map.yaml + map.png (the best particle's map, its path in red,
the truth in green), map_errors.png (cells contradicting the world: false occupied
red, false free blue), trajectory.txt (the filter's pose per scan) and report.txt.

Score the outputs again, or other runs, with:
  emslam eval DIR/trajectory.txt --truth DIR/loop.truth.txt --map DIR/map.yaml --world loop")]
pub struct DemoArgs {
    /// Output directory (created if missing).
    #[arg(long, default_value = "emslam-demo")]
    pub out: PathBuf,
    /// Seed of the simulation and of the filter.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of particles.
    #[arg(long, default_value_t = 30)]
    pub particles: usize,
    /// Laps of the loop.
    #[arg(long, default_value_t = 2)]
    pub laps: u32,
    /// Stop the simulation after this many seconds (for quick checks).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Filter configuration TOML, as for `emslam map --config`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// No progress bar, no report on the terminal.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Maps a log with a fresh session, as `emslam map` does, showing progress.
pub fn map_log(log: &LaserLog, config: RbpfConfig, quiet: bool) -> anyhow::Result<MappingSession> {
    let progress = crate::util::mapping_progress(log.lasers.len(), quiet);
    let mut session = MappingSession::new(config)?;
    for (i, laser) in log.lasers.iter().enumerate() {
        session.process(laser.odom_from_robot, laser.robot_from_laser, &laser.scan);
        if i % 32 == 0 {
            progress.set_position(i as u64);
        }
    }
    progress.finish_and_clear();
    Ok(session)
}

/// The map files `emslam map` writes (map.pgm/.yaml, the map.png picture with the
/// path and a scale bar, and trajectory.txt), with the true path drawn under the
/// estimate.
fn write_maps(
    out: &Path,
    grid: &emslam_core::OccupancyGrid,
    estimate: &[Stamped],
    truth: &[Stamped],
) -> anyhow::Result<()> {
    let xy = |v: &[Stamped]| v.iter().map(|s| [s.pose.x, s.pose.y]).collect::<Vec<_>>();
    let (truth_xy, estimate_xy) = (xy(truth), xy(estimate));
    let lines = [
        mapimage::Polyline {
            points_in_world: &truth_xy,
            color: [40, 170, 40],
        },
        mapimage::Polyline {
            points_in_world: &estimate_xy,
            color: [220, 30, 30],
        },
    ];
    let frame = mapimage::grid_frame(grid, 10).context("the best particle's map is empty")?;
    let picture = mapimage::Picture {
        lines: &lines,
        ..mapimage::Picture::default()
    };
    mapimage::write_grid_files(out, "map", grid, &frame, &picture).with_context(|| {
        format!(
            "cannot write map.pgm / map.yaml / map.png in {}",
            out.display()
        )
    })?;
    let traj = out.join("trajectory.txt");
    emslam_io::write_atomically(&traj, |w| write_trajectory(w, estimate))
        .with_context(|| format!("cannot write {}", traj.display()))
}

/// Everything the report says.
struct Report {
    scenario: Scenario,
    particles: usize,
    scans: usize,
    distance_m: f64,
    sim_time_s: f64,
    lap_end: Option<LapEnd>,
    drift_at_end_m: f64,
    odometry: AbsoluteTrajectoryErrors,
    filter: AbsoluteTrajectoryErrors,
    filter_unaligned: AbsoluteTrajectoryErrors,
    map: MapScore,
    updates: usize,
    resamplings: usize,
    times_s: [f64; 4],
}

impl Report {
    fn text(&self) -> String {
        let mut s = String::new();
        let sc = &self.scenario;
        s.push_str(&format!(
            "emslam {} demo: {} laps of `{}`, seed {}, {} particles, {} threads\n\n",
            env!("CARGO_PKG_VERSION"),
            sc.path.laps,
            sc.name,
            sc.seed,
            self.particles,
            rayon::current_num_threads()
        ));
        s.push_str(&format!(
            "run            {} scans, {:.1} m in {:.1} s of simulated time\n",
            self.scans, self.distance_m, self.sim_time_s
        ));
        match self.lap_end {
            Some(l) => s.push_str(&format!(
                "odometry drift {:.2} m and {:.1} deg at the end of lap 1 (scan {}, {:.1} m travelled); {:.2} m at the end\n",
                l.drift_m, l.heading_drift_deg, l.step, l.travelled_m, self.drift_at_end_m
            )),
            None => s.push_str(&format!(
                "odometry drift {:.2} m at the end (the run is shorter than a lap)\n",
                self.drift_at_end_m
            )),
        }
        let ate_line = |name: &str, e: &AbsoluteTrajectoryErrors| {
            format!(
                "{name} RMS {:.3} m, mean {:.3} m, median {:.3} m, max {:.3} m; rotation RMS {:.2} deg\n",
                e.translation_m.rms,
                e.translation_m.mean,
                e.translation_m.median,
                e.translation_m.max,
                e.rotation_deg.rms
            )
        };
        s.push_str("absolute trajectory error (after the best rigid alignment):\n");
        s.push_str(&ate_line("  odometry     ", &self.odometry));
        s.push_str(&ate_line("  filter       ", &self.filter));
        s.push_str(&ate_line(
            "  filter, unaligned (map frame = world frame):\n               ",
            &self.filter_unaligned,
        ));
        let m = &self.map;
        s.push_str(&format!(
            "map error      {:.3} % of {} observed cells: {} false occupied of {} occupied, {} false free of {} free\n\
             \x20              (cells within {:.2} m of a wall not scored: {})\n",
            100.0 * m.error_rate(),
            m.observed,
            m.false_occupied,
            m.occupied,
            m.false_free,
            m.free,
            m.tolerance_m,
            m.near_wall
        ));
        s.push_str(&format!(
            "filter         {} updates, {} resamplings\n",
            self.updates, self.resamplings
        ));
        let [sim, map, score, total] = self.times_s;
        s.push_str(&format!(
            "wall time      {total:.1} s (simulate and write {sim:.1} s, map {map:.1} s, score and write {score:.1} s)\n"
        ));
        s
    }
}

/// The filter configuration of the demo: defaults (or the file), then the flags.
fn demo_config(args: &DemoArgs) -> anyhow::Result<RbpfConfig> {
    let mut config = crate::util::load_config(args.config.as_deref())?;
    config.particles = args.particles;
    config.seed = args.seed;
    config
        .validate()
        .context("invalid command-line parameters")?;
    Ok(config)
}

/// Runs `emslam demo`.
pub fn run(args: DemoArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let config = demo_config(&args)?;
    let mut scenario = Scenario::builtin("loop").context("the built-in loop scenario")?;
    scenario.seed = args.seed;
    scenario.path.laps = args.laps;
    if let Some(d) = args.duration {
        scenario.duration_s = d;
    }
    scenario
        .validate()
        .context("invalid command-line parameters")?;
    ensure_dir(&args.out)?;

    // 1. Simulate and write the log with its truth.
    let (world, start) = world_and_start(&scenario)?;
    let sim = simulate_in(&scenario, &world).context("the simulation failed")?;
    anyhow::ensure!(!sim.steps.is_empty(), "the scenario produced no scans");
    let log_path = args.out.join("loop.clf.gz");
    write_log(&log_path, &scenario, &sim)?;
    write_truth(&truth_path(&log_path), &sim)?;
    let t_sim = started.elapsed().as_secs_f64();

    // 2. Map it, reading the log back from disk as `emslam map` would.
    let log = read_log(
        &log_path,
        &ReadOptions {
            keep_file_order: true,
            ..ReadOptions::default()
        },
    )?;
    let session = map_log(&log, config, args.quiet)?;
    let t_map = started.elapsed().as_secs_f64();

    // 3. Score and write the outputs.
    let trajectory = session.corrected_trajectory();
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
    let estimate = stamp(&mut trajectory.iter().copied());
    let odometry = stamp(&mut log.lasers.iter().map(|l| l.odom_from_robot));
    let truth: Vec<Stamped> = log
        .true_poses
        .iter()
        .map(|t| Stamped {
            timestamp: t.timestamp,
            pose: t.world_from_robot,
        })
        .collect();
    let best = session
        .filter()
        .best()
        .context("the log produced no filter update")?;
    let image =
        mapimage::image_from_grid(&best.grid, 10).context("the best particle's map is empty")?;
    write_maps(&args.out, &best.grid, &estimate, &truth)?;
    let map = score_with(
        &image,
        &world,
        start,
        Pose2::IDENTITY,
        DEFAULT_TOLERANCE_CELLS,
        Some(&args.out.join("map_errors.png")),
    )?;
    let stats = session.stats();
    let mut report = Report {
        scans: sim.steps.len(),
        distance_m: sim.distance_travelled().last().copied().unwrap_or(0.0),
        sim_time_s: sim.steps.last().map_or(0.0, |s| s.timestamp),
        lap_end: drift_at_lap_end(&sim, lap_length(&scenario)?),
        drift_at_end_m: sim.odometry_drift().last().copied().unwrap_or(0.0),
        odometry: ate(&odometry, &truth, Alignment::BestRigid)?,
        filter: ate(&estimate, &truth, Alignment::BestRigid)?,
        filter_unaligned: ate(&estimate, &truth, Alignment::Fixed(Pose2::IDENTITY))?,
        map,
        updates: stats.updates,
        resamplings: stats.resamplings,
        particles: args.particles,
        scenario,
        times_s: [t_sim, t_map - t_sim, 0.0, 0.0],
    };
    let total = started.elapsed().as_secs_f64();
    report.times_s[2] = total - t_map;
    report.times_s[3] = total;
    let text = report.text();
    let report_path = args.out.join("report.txt");
    emslam_io::write_atomically(&report_path, |w| {
        std::io::Write::write_all(w, text.as_bytes())
    })
    .with_context(|| format!("cannot write {}", report_path.display()))?;
    if !args.quiet {
        print!("{text}");
        eprintln!("outputs in {}", args.out.display());
    }
    Ok(ExitCode::SUCCESS)
}

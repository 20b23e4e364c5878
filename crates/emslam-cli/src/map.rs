//! `emslam map`: a CARMEN log or a ROS 2 bag ([`crate::bag`]) in, maps, a trajectory
//! and a summary out, with the uncertainty measures of every update
//! ([`crate::metrics`]) alongside.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use emslam_core::Pose2;
use emslam_core::cancel::Cancel;
use emslam_experiments::outputs;
use emslam_io::carmen::{LaserLog, ReadOptions, read_log};
use emslam_io::mapimage;
use emslam_io::trajectory::{Stamped, write_trajectory};
use emslam_slam::memory::estimate_memory;
use emslam_slam::{MappingSession, RbpfConfig};

use crate::interrupt;
use crate::metrics::MetricsRecorder;
use crate::util::{commit, peak_rss_bytes, stage, write_json};

/// Arguments of `emslam map`.
#[derive(Args, Debug)]
#[command(after_help = "\
Memory: the maps (all particles' tiles, shared copy-on-write) may use --max-memory (default:
half the physical memory) less what the process holds when it starts and a tenth for the rest.
A run whose estimate does not fit is refused before it starts, and one whose maps pass the
budget stops at once; both exit with status 2, say what to change, and write nothing.

Ctrl-C (SIGINT) or SIGTERM: mapping stops at the next scan and the outputs of the scans
processed so far are written, with \"interrupted\": true and the last scan in summary.json;
the exit status is then 130 (SIGINT) or 143 (SIGTERM). A second Ctrl-C quits at once and
leaves DIR as it was (the files are staged in a hidden .DIR.emslam-partial-* folder beside
DIR, which is then left behind).")]
pub struct MapArgs {
    /// The log: CARMEN text, gzip or bzip2 (detected from the content), or a ROS 2
    /// bag (a rosbag2 folder, or one .mcap or .db3 file).
    pub log: PathBuf,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of particles (overrides the configuration file).
    #[arg(long)]
    pub particles: Option<usize>,
    /// Grid cell size in metres (overrides the configuration file).
    #[arg(long)]
    pub resolution: Option<f64>,
    /// Seed of every random draw (overrides the configuration file).
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML file with `[motion]`, `[laser_odometry]`, `[matcher]`, `[resampling]`, `[grid]`,
    /// `[update]` (any subset; see the README for the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Skip malformed log lines or bag messages (counted in the summary) instead of
    /// failing; a truncated MCAP is read up to the damage.
    #[arg(long)]
    pub skip_bad_lines: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Compute the uncertainty measures (EMI, EMMI, joint and path entropies, N_eff,
    /// particle area) every K filter updates into metrics.csv and uncertainty.png;
    /// 0 turns them off.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub metrics_every: usize,
    /// Write the expected map as em_XXXXX.png every K filter updates (0: never).
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub em_snapshots: usize,
    /// Most memory the run may use, e.g. 4G or 512M (default: half the physical
    /// memory).
    #[arg(long, value_name = "SIZE", value_parser = crate::budget::parse_size)]
    pub max_memory: Option<u64>,
    #[command(flatten)]
    pub bag: crate::bag::BagArgs,
    #[command(flatten)]
    pub record: crate::record::RecordArgs,
}

/// Builds the filter configuration: defaults, then the file, then the flags.
pub fn config_from(args: &MapArgs) -> anyhow::Result<RbpfConfig> {
    let mut config = crate::util::load_config(args.config.as_deref())?;
    if let Some(p) = args.particles {
        config.particles = p;
    }
    if let Some(r) = args.resolution {
        config.grid.resolution = r;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    config
        .validate()
        .context("invalid command-line parameters")?;
    Ok(config)
}

/// Runs `emslam map`; `cancel` stops it between scans (see the command's help).
pub fn run(args: MapArgs, cancel: &Cancel) -> anyhow::Result<ExitCode> {
    let config = config_from(&args)?;
    let started = Instant::now();
    let options = ReadOptions {
        skip_bad_lines: args.skip_bad_lines,
        // The filter steps through scans in file order: intel's timestamps run
        // backwards where its odometry does not (see ReadOptions::keep_file_order).
        keep_file_order: true,
        ..ReadOptions::default()
    };
    let (log, bag) = if emslam_io::rosbag::is_bag(&args.log) {
        let bag = args.bag.read(&args.log, args.skip_bad_lines)?;
        (bag.log, Some(bag.info))
    } else {
        args.bag.refuse_for(&args.log)?;
        (read_log(&args.log, &options)?, None)
    };
    if let Err(c) = cancel.check() {
        eprintln!(
            "{}: stopped while reading the log; nothing was written",
            interrupt::signal_name(c)
        );
        return Ok(interrupt::exit_code(c));
    }
    let plan = crate::budget::Plan::new(args.max_memory)?;
    let estimate = estimate_memory(
        log.lasers
            .iter()
            .map(|l| (l.odom_from_robot, l.robot_from_laser, &l.scan)),
        &config,
    );
    plan.check_estimate(&estimate, &config)?;
    // Everything is written into a staging folder and moved to --out at the end;
    // a run that fails (or passes its memory budget) leaves nothing.
    let staged = stage(&args.out)?;
    let out = staged.path();
    let mut recording = args.record.start(&log, bag.as_ref())?;

    let progress = crate::util::mapping_progress(log.lasers.len(), args.quiet);
    let mut session = MappingSession::new(config.clone())?.with_memory_budget(plan.budget.clone());
    let mut metrics = MetricsRecorder::new(out, args.metrics_every, args.em_snapshots);
    let mut interrupted = None;
    for (i, laser) in log.lasers.iter().enumerate() {
        if let Err(c) = cancel.check() {
            interrupted = Some((c, i));
            break;
        }
        let report = session.process(laser.odom_from_robot, laser.robot_from_laser, &laser.scan);
        if let Err(e) = plan.budget.check() {
            progress.finish_and_clear();
            return Err(plan.exceeded(e, &estimate, &config, i + 1, log.lasers.len()));
        }
        metrics.after_scan(session.filter(), i, laser, &report)?;
        if let Some(r) = recording.as_mut() {
            r.after_scan(session.filter(), i, laser, &report, metrics.last_row())?;
        }
        if i % 64 == 0 {
            progress.set_position(i as u64);
            progress.set_message(format!("{} resamplings", session.stats().resamplings));
        }
    }
    progress.finish_and_clear();
    if let Some((c, next)) = interrupted {
        eprintln!(
            "{}: stopped after scan {next} of {}; writing the outputs of the scans processed so far (Ctrl-C again to quit at once)",
            interrupt::signal_name(c),
            log.lasers.len()
        );
    }
    let mapping_s = started.elapsed().as_secs_f64();

    let trajectory = session.corrected_trajectory();
    let best = session
        .filter()
        .best()
        .context("the log produced no filter update")?;
    write_outputs(out, &log, &trajectory, &best.grid)?;
    let measures = metrics.finish(session.filter())?;
    let recorded = recording.map(|r| r.finish(session.filter())).transpose()?;

    let stats = session.stats();
    let health = session.health();
    let processed = stats.scans;
    let summary = json!({
        "interrupted": interrupted.is_some(),
        "scans_processed": processed,
        "last_scan": processed.checked_sub(1).map(|i| json!({
            "index": i,
            "line": log.lasers[i].line,
            "timestamp": log.lasers[i].timestamp,
        })),
        "memory": {
            "limit_bytes": plan.limit,
            "in_use_at_start_bytes": plan.in_use,
            "maps_budget_bytes": plan.budget.limit_bytes(),
            "maps_peak_bytes": plan.budget.peak_bytes(),
            "maps_estimate_bytes": estimate.bytes,
            "estimate": estimate,
        },
        "log": args.log.display().to_string(),
        "emslam_version": env!("CARGO_PKG_VERSION"),
        "seed": config.seed,
        "threads": rayon::current_num_threads(),
        "parameters": config,
        "scans_read": log.lasers.len(),
        "skipped_bad_lines": log.stats.skipped_bad,
        "first_skipped_errors": log.stats.first_errors,
        "unknown_messages": log.stats.unknown_messages,
        "laser_messages_out_of_time_order": log.stats.reordered,
        "updates": stats.updates,
        "resamplings": stats.resamplings,
        "match_evaluations": stats.match_evaluations,
        "health": &health,
        "best_particle": session.filter().best_index(),
        "wall_time_s": started.elapsed().as_secs_f64(),
        "mapping_time_s": mapping_s,
        "peak_rss_bytes": peak_rss_bytes(),
        "uncertainty": measures,
        "metrics_time_s": measures["metrics_time_s"],
        "bag": bag.as_ref().map(crate::bag::summary),
        "record": recorded,
    });
    write_json(&out.join("summary.json"), &summary)?;
    commit(staged)?;
    if let Some((c, _)) = interrupted {
        eprintln!(
            "interrupted: mapped {processed} of {} scans; outputs in {} (\"interrupted\": true in summary.json)",
            log.lasers.len(),
            args.out.display()
        );
        return Ok(interrupt::exit_code(c));
    }
    // Always said, --quiet or not: a bent map must not pass for a good one.
    for w in &health.warnings {
        eprintln!("warning: this run looks broken: {w}");
    }
    if !health.warnings.is_empty() {
        eprintln!(
            "warning: the map in {} is likely wrong; the figures are under \"health\" in summary.json",
            args.out.display()
        );
    }
    if !args.quiet {
        for w in bag.iter().flat_map(crate::bag::warnings) {
            eprintln!("warning: {w}");
        }
        eprintln!(
            "mapped {} scans ({} updates, {} resamplings) in {:.1} s{}; outputs in {}",
            log.lasers.len(),
            stats.updates,
            stats.resamplings,
            mapping_s,
            measures_share(args.metrics_every, metrics.measure_seconds(), mapping_s),
            args.out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// What the run's last line says of the uncertainty measures: their share of the
/// time, and how to measure less often when they are most of it (on buildings whose
/// particles disagree almost everywhere they cost more than the mapping).
fn measures_share(every: usize, measures_s: f64, total_s: f64) -> String {
    if every == 0 {
        return String::new();
    }
    let cadence = if every == 1 {
        "at every update".to_string()
    } else {
        format!("every {every} updates")
    };
    let hint = if measures_s > 0.5 * total_s {
        " (`--metrics-every K` measures every K-th update)"
    } else {
        ""
    };
    format!(", {measures_s:.1} s of it measuring the uncertainty {cadence}{hint}")
}

/// The map files (map.pgm + map.yaml at full resolution, the map.png picture with
/// the path and a scale bar), streamed row by row, and the trajectory, each written
/// atomically.
fn write_outputs(
    out: &Path,
    log: &LaserLog,
    trajectory: &[Pose2],
    grid: &emslam_core::OccupancyGrid,
) -> anyhow::Result<()> {
    let path: Vec<[f64; 2]> = trajectory.iter().map(|p| [p.x, p.y]).collect();
    let lines = [mapimage::Polyline {
        points_in_world: &path,
        color: [220, 30, 30],
    }];
    outputs::write_map_files(out, grid, &lines, "the best particle's map")?;
    let stamped: Vec<Stamped> = log
        .lasers
        .iter()
        .zip(trajectory)
        .map(|(l, p)| Stamped {
            timestamp: l.timestamp,
            pose: *p,
        })
        .collect();
    let traj = out.join("trajectory.txt");
    emslam_io::write_atomically(&traj, |w| write_trajectory(w, &stamped))
        .with_context(|| format!("cannot write {}", traj.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::measures_share;

    #[test]
    fn the_last_line_gives_the_measures_share_and_a_hint_when_they_dominate() {
        assert_eq!(measures_share(0, 0.0, 10.0), "");
        assert_eq!(
            measures_share(1, 3.0, 10.0),
            ", 3.0 s of it measuring the uncertainty at every update"
        );
        assert_eq!(
            measures_share(5, 6.0, 10.0),
            ", 6.0 s of it measuring the uncertainty every 5 updates \
             (`--metrics-every K` measures every K-th update)"
        );
    }
}

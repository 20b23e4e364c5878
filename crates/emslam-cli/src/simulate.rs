//! `emslam simulate`: a scenario in, a CARMEN log with its ground truth out (the
//! files are described in [`emslam_experiments::simulation`]).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use emslam_experiments::simulation::{
    drift_at_lap_end, lap_length, load_scenario, log_stem, parent_dir, truth_path, world_and_start,
    write_log, write_truth, write_world_map,
};
use emslam_sim::{Scenario, simulate_in};

/// Arguments of `emslam simulate`.
#[derive(Args, Debug)]
#[command(after_help = "\
Writes LOG (gzip-compressed when it ends in .gz), LOG's stem + .truth.txt, and with
--world-map the world as <stem>.world.pgm/.yaml. All files are written atomically.

Examples:
  emslam simulate loop --out runs/loop.clf
  emslam simulate my-scenario.toml --out runs/mine.clf.gz --seed 7")]
pub struct SimulateArgs {
    /// A scenario TOML file, or a built-in scenario: loop, rooms, circle, branches.
    pub scenario: String,
    /// The CARMEN log to write; `.gz` compresses it.
    #[arg(long, value_name = "LOG")]
    pub out: PathBuf,
    /// Seed of every random draw (overrides the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Cap on simulated time, seconds (overrides the scenario's `duration_s`).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Laps of the route (overrides the scenario's `path.laps`).
    #[arg(long)]
    pub laps: Option<u32>,
    /// Also write the world rasterised with cells of this size (metres) as a
    /// map_server map `<stem>.world.pgm/.yaml`: walls occupied, space on the
    /// robot's side of them free, solid interiors unknown.
    #[arg(long, value_name = "METRES")]
    pub world_map: Option<f64>,
    /// Print nothing.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The scenario with the command line's overrides applied, validated.
pub fn scenario_from(args: &SimulateArgs) -> anyhow::Result<Scenario> {
    let mut scenario = load_scenario(&args.scenario)?;
    if let Some(seed) = args.seed {
        scenario.seed = seed;
    }
    if let Some(d) = args.duration {
        scenario.duration_s = d;
    }
    if let Some(l) = args.laps {
        scenario.path.laps = l;
    }
    scenario
        .validate()
        .context("invalid command-line parameters")?;
    Ok(scenario)
}

/// Runs `emslam simulate`.
pub fn run(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    let scenario = scenario_from(&args)?;
    let (world, start) = world_and_start(&scenario)?;
    let sim = simulate_in(&scenario, &world).context("the simulation failed")?;
    anyhow::ensure!(!sim.steps.is_empty(), "the scenario produced no scans");
    // The log, its truth and the world map appear together or not at all.
    let dir = parent_dir(&args.out);
    let staged = crate::util::stage(dir)?;
    let name = args
        .out
        .file_name()
        .with_context(|| format!("{} names no file", args.out.display()))?;
    let staged_log = staged.path().join(name);
    write_log(&staged_log, &scenario, &sim)?;
    write_truth(&truth_path(&staged_log), &sim)?;
    if let Some(res) = args.world_map {
        write_world_map(&log_stem(&staged_log), &world, start, res)?;
    }
    crate::util::commit(staged)?;
    let truth = truth_path(&args.out);
    let world_map = args.world_map.map(|_| {
        dir.join(format!(
            "{}.world.yaml",
            log_stem(Path::new(name)).display()
        ))
    });
    if !args.quiet {
        let travelled = sim.distance_travelled().last().copied().unwrap_or(0.0);
        let drift = sim.odometry_drift().last().copied().unwrap_or(0.0);
        if let Some(l) = drift_at_lap_end(&sim, lap_length(&scenario)?) {
            eprintln!(
                "odometry drift at the end of lap 1 (scan {}, {:.1} m): {:.2} m, {:.1} deg",
                l.step, l.travelled_m, l.drift_m, l.heading_drift_deg
            );
        }
        eprintln!(
            "simulated {} scans over {:.1} s and {:.1} m ({}); odometry drift at the end {:.2} m",
            sim.steps.len(),
            sim.steps.last().map_or(0.0, |s| s.timestamp),
            travelled,
            if sim.completed {
                "path completed"
            } else {
                "stopped at the time cap"
            },
            drift
        );
        eprintln!("wrote {} and {}", args.out.display(), truth.display());
        if let Some(m) = world_map {
            eprintln!("wrote {}", m.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

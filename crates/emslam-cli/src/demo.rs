//! `emslam demo`: the paper in one run on a fresh machine with no data — two laps
//! of the simulated `loop`, mapped with every uncertainty measure, the loop
//! closure seen in them, and the result scored against the truth. The run is
//! [`emslam_experiments::demo`]'s; this module parses the flags, shows progress,
//! stages the output folder and prints the report.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use emslam_experiments::demo::DemoSpec;

use crate::util::{commit, stage};

/// Arguments of `emslam demo`.
#[derive(Args, Debug)]
#[command(after_help = DEMO_HELP)]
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

/// The files, for `--help`.
const DEMO_HELP: &str = "\
Writes into DIR (all at once at the end, or nothing if the run fails):
  loop.clf.gz, loop.truth.txt   the simulated log and the true pose at every scan
  map.png, map.pgm, map.yaml    the best particle's map (path red, truth green)
  expected_map.png              the expected map at the end
  em_before_closure.png         the expected map just before the loop closes (blurred)
  em_after_closure.png          ... and just after (sharp)
  uncertainty.png, metrics.csv  EMMI, joint entropy, N_eff, particle area per update
  map_errors.png                cells contradicting the world, with a legend
  trajectory.txt, report.txt    the filter's poses, and what happened in words

Score the outputs again, or other runs, with:
  emslam eval DIR/trajectory.txt --truth DIR/loop.truth.txt --map DIR/map.yaml --world loop";

/// Runs `emslam demo`.
pub fn run(args: DemoArgs) -> anyhow::Result<ExitCode> {
    let mut filter = crate::util::load_config(args.config.as_deref())?;
    filter.particles = args.particles;
    filter.seed = args.seed;
    filter
        .validate()
        .context("invalid command-line parameters")?;
    let spec = DemoSpec {
        seed: args.seed,
        laps: args.laps,
        duration_s: args.duration,
        filter,
    };
    let staged = stage(&args.out)?;
    let progress = crate::util::mapping_progress(0, args.quiet);
    let demo = emslam_experiments::demo::run(&spec, staged.path(), &mut |done, total| {
        if done % 32 == 0 || done == total {
            progress.set_length(total as u64);
            progress.set_position(done as u64);
        }
    })?;
    progress.finish_and_clear();
    commit(staged)?;
    if !args.quiet {
        print!("{}", demo.report());
        println!("\noutputs in {}", args.out.display());
    }
    Ok(ExitCode::SUCCESS)
}

//! `emslam`: the command line. Subcommands only parse arguments into library
//! configurations, call the libraries and report; no algorithm lives here.

mod bag;
mod bench;
mod budget;
mod demo;
mod eval;
mod explore;
mod figure;
mod info;
mod interrupt;
mod map;
mod metrics;
mod record;
mod simulate;
mod util;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// 2D laser SLAM with Rao–Blackwellized particle filters and the expected-map
/// uncertainty measures of Blanco et al. (IJRR 2008).
#[derive(Parser, Debug)]
#[command(name = "emslam", version, about, long_about = None)]
struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Map a CARMEN log (plain, .gz or .bz2) or a ROS 2 bag with the particle filter.
    Map(map::MapArgs),
    /// Score a trajectory against ground-truth relations (Kümmerle et al. 2009)
    /// or a simulated truth, or a map against a simulated world.
    Eval(eval::EvalArgs),
    /// Simulate a robot in a 2-D world: a CARMEN log with ground truth.
    Simulate(simulate::SimulateArgs),
    /// The paper in one run, no data needed: two simulated laps of `loop` mapped
    /// with every uncertainty measure, the loop closure seen in them, the result scored.
    Demo(demo::DemoArgs),
    /// Time `emslam map` over particle counts and resolutions.
    Bench(bench::BenchArgs),
    /// Entropy, information, mean information and observed area of a map file
    /// (map_server YAML + PGM, or PNG with a sidecar YAML).
    Info(info::InfoArgs),
    /// Explore a simulated world: targets chosen by predicted EMI gain, joint
    /// entropy or nearest frontier, with active loop closing.
    Explore(explore::ExploreArgs),
    /// The paper's experiments as PNG plots and CSV tables: consistency, limit,
    /// resolution, alignment, loop, detection, exploration.
    Figure(figure::FigureArgs),
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    if let Some(n) = cli.threads {
        anyhow::ensure!(
            (1..=1024).contains(&n),
            "--threads must be in 1..=1024, got {n}"
        );
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| anyhow::anyhow!("cannot start {n} worker threads: {e}"))?;
    }
    // Only the commands that check the flag take over Ctrl-C; the others keep the
    // default (the process ends at once).
    let cancel = match &cli.command {
        Command::Map(_) | Command::Explore(_) | Command::Figure(_) => interrupt::install()?,
        _ => emslam_core::cancel::Cancel::new(),
    };
    match cli.command {
        Command::Map(args) => map::run(args, &cancel),
        Command::Eval(args) => eval::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Bench(args) => bench::run(args, cli.threads),
        Command::Info(args) => info::run(args),
        Command::Explore(args) => explore::run(args, &cancel),
        Command::Figure(args) => figure::run(args, &cancel),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            // A closed pipe (`emslam eval … | head`) is the reader's choice, not a failure.
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return ExitCode::SUCCESS;
            }
            eprint!("{}", util::error_report(&e));
            ExitCode::from(2)
        }
    }
}

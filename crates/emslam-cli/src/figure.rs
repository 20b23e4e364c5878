//! `emslam figure NAME`: the paper's experiments (computed and drawn by
//! [`emslam_experiments::figure`]), each as a PNG plot and the CSV behind it,
//! written atomically into `--out`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::builder::PossibleValue;
use clap::{Args, ValueEnum};
use emslam_core::cancel::Cancel;

use emslam_experiments::figure::{
    Figure, Output, alignment, consistency, detection, ensemble, exploration, limit, loops,
    resolution,
};

/// Progress of long figures, one line each on stderr.
fn progress(line: &str) {
    eprintln!("{line}");
}

/// Arguments of `emslam figure`.
#[derive(Args, Debug)]
#[command(after_help = "\
Ctrl-C (SIGINT) or SIGTERM stops every run at its next scan and writes nothing (a figure of
part of its runs is not the figure); the exit status is 130 (SIGINT) or 143 (SIGTERM).")]
pub struct FigureArgs {
    /// Which figure to make.
    #[arg(value_enum)]
    name: FigureName,
    /// Directory for NAME.png and NAME.csv (created if missing).
    #[arg(long, default_value = ".")]
    out: PathBuf,
    /// Seed of every random draw (simulated range noise, true offsets); `loop` and
    /// `detection` use SEED, SEED+1, … for their realizations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Realizations of the filter (`loop`, `detection`: 20 by default) or seeds per
    /// policy (`exploration`: 10).
    #[arg(long)]
    runs: Option<usize>,
    /// Particles of the filter (`loop`, `detection`; overrides --config).
    #[arg(long)]
    particles: Option<usize>,
    /// Filter configuration TOML, as for `emslam map --config` (`loop`, `detection`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Laps of the `loop` world (`loop`, `detection`).
    #[arg(long, default_value_t = 2)]
    laps: u32,
    /// Cap on simulated time, seconds (`loop`, `detection`; for quick checks).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Run `loop` or `detection` on this CARMEN log instead of the simulator
    /// (realizations then differ in the filter's seed only).
    #[arg(long, value_name = "LOG")]
    log: Option<PathBuf>,
    /// With --log: the log's relations file, whose pairs of scans far apart in time
    /// mark the true revisits.
    #[arg(long, value_name = "FILE", requires = "log")]
    relations: Option<PathBuf>,
}

/// A figure as a command-line value: its file stem, with its description as the
/// value's help.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct FigureName(Figure);

const FIGURE_NAMES: [FigureName; 7] = [
    FigureName(Figure::ALL[0]),
    FigureName(Figure::ALL[1]),
    FigureName(Figure::ALL[2]),
    FigureName(Figure::ALL[3]),
    FigureName(Figure::ALL[4]),
    FigureName(Figure::ALL[5]),
    FigureName(Figure::ALL[6]),
];

impl ValueEnum for FigureName {
    fn value_variants<'a>() -> &'a [Self] {
        &FIGURE_NAMES
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0.stem()).help(self.0.description()))
    }
}

impl FigureName {
    fn stem(self) -> &'static str {
        self.0.stem()
    }
}

/// Refuses flags the chosen figure would ignore, so that a typo in a long run is
/// not found out after it.
fn check_flags(args: &FigureArgs) -> anyhow::Result<()> {
    let ensemble = matches!(args.name.0, Figure::Loop | Figure::Detection);
    let given = [
        ("--runs", args.runs.is_some()),
        ("--particles", args.particles.is_some()),
        ("--config", args.config.is_some()),
        ("--laps", args.laps != 2),
        ("--duration", args.duration.is_some()),
        ("--log", args.log.is_some()),
    ];
    for (flag, set) in given {
        let applies = ensemble || (flag == "--runs" && args.name.0 == Figure::Exploration);
        anyhow::ensure!(
            !set || applies,
            "{flag} does not apply to `figure {}`",
            args.name.stem()
        );
    }
    Ok(())
}

/// Runs `emslam figure`; `cancel` stops it (see the command's help).
pub fn run(args: FigureArgs, cancel: &Cancel) -> anyhow::Result<ExitCode> {
    check_flags(&args)?;
    let staged = crate::util::stage(&args.out)?;
    let out = Output {
        dir: staged.path(),
        stem: args.name.stem(),
    };
    let summary = match draw(&args, &out, cancel) {
        Ok(summary) => summary,
        Err(_) if cancel.is_cancelled() => {
            // A figure of part of its realizations is not the figure: the staged
            // folder is dropped, so nothing is written.
            drop(staged);
            let c = cancel.check().expect_err("cancelled");
            eprintln!(
                "{}: stopped; the figure needs all its runs, so nothing was written",
                crate::interrupt::signal_name(c)
            );
            return Ok(crate::interrupt::exit_code(c));
        }
        Err(e) => return Err(e),
    };
    crate::util::commit(staged)?;
    println!("{summary}");
    let stem = args.name.stem();
    println!(
        "wrote {} and {}",
        args.out.join(format!("{stem}.png")).display(),
        args.out.join(format!("{stem}.csv")).display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Computes the figure `args` names and writes it into `out`; returns its summary.
fn draw(args: &FigureArgs, out: &Output<'_>, cancel: &Cancel) -> anyhow::Result<String> {
    Ok(match args.name.0 {
        Figure::Consistency => consistency::run(out)?,
        Figure::Limit => limit::run(out)?,
        Figure::Resolution => resolution::run(out, args.seed)?,
        Figure::Alignment => alignment::run(out, args.seed)?,
        Figure::Loop | Figure::Detection => {
            let started = std::time::Instant::now();
            let ensemble = ensemble_of(args, cancel)?;
            let seconds = started.elapsed().as_secs_f64();
            if args.name.0 == Figure::Loop {
                loops::run(out, &ensemble, seconds)?
            } else {
                detection::run(out, &ensemble, seconds)?
            }
        }
        Figure::Exploration => exploration::run(out, args.seed, args.runs, cancel, &progress)?,
    })
}

/// The realizations `loop` and `detection` are computed from.
fn ensemble_of(args: &FigureArgs, cancel: &Cancel) -> anyhow::Result<ensemble::Ensemble> {
    let mut filter = crate::util::load_config(args.config.as_deref())?;
    if let Some(n) = args.particles {
        filter.particles = n;
    }
    filter
        .validate()
        .context("invalid command-line parameters")?;
    let spec = ensemble::EnsembleSpec {
        runs: args.runs.unwrap_or(20),
        seed: args.seed,
        filter,
        laps: args.laps,
        duration_s: args.duration,
        snapshots: args.name.0 == Figure::Loop,
        local_emmi: args.name.0 == Figure::Detection,
        cancel: cancel.clone(),
    };
    match &args.log {
        Some(log) => ensemble::on_log(&spec, log, args.relations.as_deref(), &progress),
        None => ensemble::simulated(&spec, &progress),
    }
}

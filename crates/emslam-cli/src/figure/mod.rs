//! `emslam figure NAME`: the paper's experiments, each as a PNG plot and the CSV
//! behind it, written atomically into `--out`.
//!
//! Each figure is a pure computation (`compute`, returning the table) and a writer;
//! the computations call the libraries (`emslam_core::limit`, grids, information
//! measures, the simulator) and nothing here is an algorithm of its own.

mod alignment;
mod consistency;
mod detection;
mod ensemble;
mod exploration;
mod limit;
mod loops;
pub mod plot;
mod resolution;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use emslam_core::cancel::Cancel;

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

/// The figures `emslam figure` can make.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum FigureName {
    /// Fig. 7: a cell's term in the joint entropy vs in the expected map, two particles.
    Consistency,
    /// Appendix A, Fig. 10: MI of one 360° scan converging to eq. (15).
    Limit,
    /// Fig. 5 (e–h): MI and H of the same scans at cell sizes 1.28 m … 0.0025 m.
    Resolution,
    /// Fig. 6: MI of a fused map against injected pose error, per range noise σ.
    Alignment,
    /// Fig. 8: EMMI, joint entropy, N_eff and particle area over N realizations on
    /// two laps of the `loop` world (or a log), mean ± 2σ, with EM snapshots.
    Loop,
    /// Loop-closure detection from EMMI, N_eff and particle area over N
    /// realizations: detection rate, false alarms per 100 m, delay.
    Detection,
    /// Section 6.2: EMI, joint-entropy and nearest-frontier exploration of `branches`.
    Exploration,
}

impl FigureName {
    fn stem(self) -> &'static str {
        match self {
            FigureName::Consistency => "consistency",
            FigureName::Limit => "limit",
            FigureName::Resolution => "resolution",
            FigureName::Alignment => "alignment",
            FigureName::Loop => "loop",
            FigureName::Detection => "detection",
            FigureName::Exploration => "exploration",
        }
    }
}

/// Refuses flags the chosen figure would ignore, so that a typo in a long run is
/// not found out after it.
fn check_flags(args: &FigureArgs) -> anyhow::Result<()> {
    let ensemble = matches!(args.name, FigureName::Loop | FigureName::Detection);
    let given = [
        ("--runs", args.runs.is_some()),
        ("--particles", args.particles.is_some()),
        ("--config", args.config.is_some()),
        ("--laps", args.laps != 2),
        ("--duration", args.duration.is_some()),
        ("--log", args.log.is_some()),
    ];
    for (flag, set) in given {
        let applies = ensemble || (flag == "--runs" && args.name == FigureName::Exploration);
        anyhow::ensure!(
            !set || applies,
            "{flag} does not apply to `figure {}`",
            args.name.stem()
        );
    }
    Ok(())
}

/// Runs `emslam figure`.
pub fn run(args: FigureArgs, cancel: &Cancel) -> anyhow::Result<ExitCode> {
    check_flags(&args)?;
    let created = !args.out.exists();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    match draw(&args, cancel) {
        Err(_) if cancel.is_cancelled() => {
            // A figure of part of its realizations is not the figure: leave nothing.
            if created {
                let _ = std::fs::remove_dir(&args.out);
            }
            let c = cancel.check().expect_err("cancelled");
            eprintln!(
                "{}: stopped; the figure needs all its runs, so nothing was written",
                crate::interrupt::signal_name(c)
            );
            Ok(crate::interrupt::exit_code(c))
        }
        other => other,
    }
}

/// Computes and writes the figure `args` names.
fn draw(args: &FigureArgs, cancel: &Cancel) -> anyhow::Result<ExitCode> {
    let out = Output {
        dir: &args.out,
        stem: args.name.stem(),
    };
    let summary = match args.name {
        FigureName::Consistency => consistency::run(&out)?,
        FigureName::Limit => limit::run(&out)?,
        FigureName::Resolution => resolution::run(&out, args.seed)?,
        FigureName::Alignment => alignment::run(&out, args.seed)?,
        FigureName::Loop | FigureName::Detection => {
            let started = std::time::Instant::now();
            let ensemble = ensemble_of(args, cancel)?;
            let seconds = started.elapsed().as_secs_f64();
            if args.name == FigureName::Loop {
                loops::run(&out, &ensemble, seconds)?
            } else {
                detection::run(&out, &ensemble, seconds)?
            }
        }
        FigureName::Exploration => exploration::run(&out, args.seed, args.runs, cancel)?,
    };
    println!("{summary}");
    println!(
        "wrote {} and {}",
        out.path("png").display(),
        out.path("csv").display()
    );
    Ok(ExitCode::SUCCESS)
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
        snapshots: args.name == FigureName::Loop,
        local_emmi: args.name == FigureName::Detection,
        cancel: cancel.clone(),
    };
    match &args.log {
        Some(log) => ensemble::on_log(&spec, log, args.relations.as_deref()),
        None => ensemble::simulated(&spec),
    }
}

/// Where one figure's files go.
struct Output<'a> {
    dir: &'a Path,
    stem: &'a str,
}

impl Output<'_> {
    fn path(&self, ext: &str) -> PathBuf {
        self.dir.join(format!("{}.{ext}", self.stem))
    }

    /// Writes the CSV: a header line and one line per row.
    fn csv(&self, header: &str, rows: &[String]) -> anyhow::Result<()> {
        let path = self.path("csv");
        emslam_io::write_atomically(&path, |w| {
            writeln!(w, "{header}")?;
            for r in rows {
                writeln!(w, "{r}")?;
            }
            Ok(())
        })
        .with_context(|| format!("cannot write {}", path.display()))
    }

    fn png(&self, image: &plot::Rgb) -> anyhow::Result<()> {
        let path = self.path("png");
        emslam_io::mapimage::write_png_rgb(&path, image.width, image.height, &image.pixels)
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

//! `emslam figure NAME`: the paper's experiments, each as a PNG plot and the CSV
//! behind it, written atomically into `--out`.
//!
//! Each figure is a pure computation (`compute`, returning the table) and a writer;
//! the computations call the libraries (`emslam_core::limit`, grids, information
//! measures, the simulator) and nothing here is an algorithm of its own.

mod alignment;
mod consistency;
mod exploration;
mod limit;
pub mod plot;
mod resolution;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};

/// Arguments of `emslam figure`.
#[derive(Args, Debug)]
pub struct FigureArgs {
    /// Which figure to make.
    #[arg(value_enum)]
    name: FigureName,
    /// Directory for NAME.png and NAME.csv (created if missing).
    #[arg(long, default_value = ".")]
    out: PathBuf,
    /// Seed of every random draw (simulated range noise, true offsets).
    #[arg(long, default_value_t = 1)]
    seed: u64,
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
            FigureName::Exploration => "exploration",
        }
    }
}

/// Runs `emslam figure`.
pub fn run(args: FigureArgs) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let out = Output {
        dir: &args.out,
        stem: args.name.stem(),
    };
    let summary = match args.name {
        FigureName::Consistency => consistency::run(&out)?,
        FigureName::Limit => limit::run(&out)?,
        FigureName::Resolution => resolution::run(&out, args.seed)?,
        FigureName::Alignment => alignment::run(&out, args.seed)?,
        FigureName::Exploration => exploration::run(&out, args.seed, None)?,
    };
    println!("{summary}");
    println!(
        "wrote {} and {}",
        out.path("png").display(),
        out.path("csv").display()
    );
    Ok(ExitCode::SUCCESS)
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

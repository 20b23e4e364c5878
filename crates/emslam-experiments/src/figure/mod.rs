//! The paper's experiments, each as a pure computation (`compute`, returning the
//! table behind the figure) and a writer (`run`) that puts a PNG plot and the CSV
//! into a directory and returns a summary in words.
//!
//! The computations call the libraries (`emslam_core::limit`, grids, information
//! measures, the simulator, the filter); nothing here is an algorithm of its own.

pub mod alignment;
pub mod consistency;
pub mod detection;
pub mod ensemble;
pub mod exploration;
pub mod limit;
pub mod loops;
pub mod resolution;

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

/// The figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    /// Fig. 7: a cell's term in the joint entropy vs in the expected map, two particles.
    Consistency,
    /// Appendix A, Fig. 10: MI of one 360° scan converging to eq. (15).
    Limit,
    /// Fig. 5 (e–h): MI and H of the same scans at cell sizes 1.28 m … 0.0025 m.
    Resolution,
    /// Fig. 6: MI of a fused map against injected pose error, per range noise σ.
    Alignment,
    /// Fig. 8: EMMI, joint entropy, N_eff and particle area over N realizations.
    Loop,
    /// Loop-closure detection from EMMI, N_eff and particle area over N realizations.
    Detection,
    /// Section 6.2: EMI, joint-entropy and nearest-frontier exploration of `branches`.
    Exploration,
}

impl Figure {
    /// Every figure, in the order of the paper's sections.
    pub const ALL: [Figure; 7] = [
        Figure::Consistency,
        Figure::Limit,
        Figure::Resolution,
        Figure::Alignment,
        Figure::Loop,
        Figure::Detection,
        Figure::Exploration,
    ];

    /// What the figure shows, in a line (for `--help`).
    pub fn description(self) -> &'static str {
        match self {
            Figure::Consistency => {
                "Fig. 7: a cell's term in the joint entropy vs in the expected map, two particles"
            }
            Figure::Limit => "Appendix A, Fig. 10: MI of one 360° scan converging to eq. (15)",
            Figure::Resolution => {
                "Fig. 5 (e–h): MI and H of the same scans at cell sizes 1.28 m … 0.0025 m"
            }
            Figure::Alignment => {
                "Fig. 6: MI of a fused map against injected pose error, per range noise σ"
            }
            Figure::Loop => {
                "Fig. 8: EMMI, joint entropy, N_eff and particle area over N realizations on two \
                 laps of the `loop` world (or a log), mean and 2.5–97.5 % band, with EM snapshots"
            }
            Figure::Detection => {
                "Loop-closure detection from EMMI, N_eff and particle area over N realizations: \
                 operating curves, false alarms per 100 m, delay"
            }
            Figure::Exploration => {
                "Section 6.2: EMI, joint-entropy and nearest-frontier exploration of `branches`"
            }
        }
    }

    /// The stem of the figure's files (`loop.png`, `loop.csv`, …).
    pub fn stem(self) -> &'static str {
        match self {
            Figure::Consistency => "consistency",
            Figure::Limit => "limit",
            Figure::Resolution => "resolution",
            Figure::Alignment => "alignment",
            Figure::Loop => "loop",
            Figure::Detection => "detection",
            Figure::Exploration => "exploration",
        }
    }
}

/// Where one figure's files go: `dir/stem.png`, `dir/stem.csv`, `dir/stem_*.…`.
pub struct Output<'a> {
    /// The directory (it must exist).
    pub dir: &'a Path,
    /// The stem of every file name.
    pub stem: &'a str,
}

impl Output<'_> {
    /// `dir/stem.ext`.
    pub fn path(&self, ext: &str) -> PathBuf {
        self.dir.join(format!("{}.{ext}", self.stem))
    }

    /// Writes the CSV: a header line and one line per row, atomically.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn csv(&self, header: &str, rows: &[String]) -> anyhow::Result<()> {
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

    /// Writes the PNG, atomically.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn png(&self, image: &emslam_io::plot::Rgb) -> anyhow::Result<()> {
        let path = self.path("png");
        image
            .write_png(&path)
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

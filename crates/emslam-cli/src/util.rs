//! Small helpers shared by subcommands: output directories, JSON files, memory.

use std::path::Path;

use anyhow::Context;

/// Creates `dir` (and parents) or says which directory could not be made.
pub fn ensure_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}

/// Writes `value` as pretty JSON atomically.
pub fn write_json(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    emslam_io::write_atomically(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        std::io::Write::write_all(w, b"\n")
    })
    .with_context(|| format!("cannot write {}", path.display()))
}

/// Peak resident set size of this process in bytes, where the OS tells it.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The progress bar of a mapping run over `scans` scans (hidden when `quiet`).
pub fn mapping_progress(scans: usize, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    indicatif::ProgressBar::new(scans as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} mapping [{bar:40}] {pos}/{len} scans, {per_sec}, eta {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    )
}

/// The filter configuration in `path` (TOML), or the defaults when there is none.
pub fn load_config(path: Option<&Path>) -> anyhow::Result<emslam_slam::RbpfConfig> {
    match path {
        Some(path) => Ok(emslam_slam::RbpfConfig::from_toml_file(path)?),
        None => Ok(emslam_slam::RbpfConfig::default()),
    }
}

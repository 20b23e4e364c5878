//! Small helpers shared by subcommands: staged output directories, JSON files,
//! memory, the error report.

use std::path::Path;

use anyhow::Context;

/// Creates `dir` (and parents) or says which directory could not be made.
pub fn ensure_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}

/// Stages the output directory `out`: the run writes into the returned folder's
/// `path()`, and its files reach `out` at [`commit`] only (see
/// [`emslam_io::OutputDir`]), so a run that fails leaves no outputs behind.
pub fn stage(out: &Path) -> anyhow::Result<emslam_io::OutputDir> {
    emslam_io::OutputDir::create(out)
        .with_context(|| format!("cannot prepare the output directory {}", out.display()))
}

/// Moves a run's staged outputs into place.
pub fn commit(staged: emslam_io::OutputDir) -> anyhow::Result<()> {
    let target = staged.target().to_path_buf();
    staged
        .commit()
        .with_context(|| format!("the outputs were not written to {}", target.display()))?;
    Ok(())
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

/// The text `main` prints for a failed run: the error, then each cause that says
/// something new. Libraries often put their source's message into their own (the
/// file name with the operating system's reason), so a cause whose text was
/// already printed is left out instead of repeating it.
pub fn error_report(e: &anyhow::Error) -> String {
    let mut printed: Vec<String> = Vec::new();
    let mut out = String::new();
    for (k, cause) in e.chain().enumerate() {
        let text = cause.to_string();
        if printed.iter().any(|p| p.contains(&text)) {
            continue;
        }
        if k == 0 {
            out.push_str(&format!("error: {text}\n"));
        } else {
            out.push_str(&format!("  caused by: {text}\n"));
        }
        printed.push(text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_said_is_not_repeated() {
        let os = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = anyhow::Error::new(os)
            .context("x.clf: No such file or directory")
            .context("cannot read the log");
        let report = error_report(&e);
        assert_eq!(
            report,
            "error: cannot read the log\n  caused by: x.clf: No such file or directory\n"
        );
        assert_eq!(report.matches("No such file").count(), 1);
    }
}

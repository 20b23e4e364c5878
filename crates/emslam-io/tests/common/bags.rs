//! Bags of real logs, written at test time by `tests/fixtures/make_bags.py` with the
//! Python `rosbags` library (the real data may not be committed). Shared with the
//! CLI's tests, which include this file by path.

use std::path::{Path, PathBuf};

/// `crates/emslam-io/tests/fixtures/make_bags.py` (a path that works from any crate
/// of the workspace).
pub fn bag_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../emslam-io/tests/fixtures/make_bags.py")
}

/// Writes bags of a real CARMEN log with the Python `rosbags` library
/// (`make_bags.py real LOG OUT [--limit N]`: `mcap/`, `db3/`, `odom/` and the CARMEN
/// lines used, `log.clf`) into a temporary folder, or says why it
/// cannot: no `python3`, or no `rosbags` (`.ci/run` installs the pinned version).
/// A script that starts but fails is a test failure, not a skip.
pub fn real_bags(log: &Path, limit: Option<usize>) -> Result<tempfile::TempDir, String> {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = std::process::Command::new(&python)
        .args(["-c", "import rosbags"])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !probe.status.success() {
        return Err(format!(
            "the Python library rosbags is not installed (pip install rosbags==0.11.9): {}",
            String::from_utf8_lossy(&probe.stderr).trim()
        ));
    }
    let out = tempfile::tempdir().map_err(|e| e.to_string())?;
    let mut cmd = std::process::Command::new(&python);
    cmd.arg(bag_script()).arg("real").arg(log).arg(out.path());
    if let Some(n) = limit {
        cmd.arg("--limit").arg(n.to_string());
    }
    let run = cmd
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    assert!(
        run.status.success(),
        "make_bags.py failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    Ok(out)
}

/// Unwraps the bags of [`real_bags`] or prints why the test is skipped and returns.
#[macro_export]
macro_rules! bags_or_skip {
    ($log:expr, $limit:expr) => {
        match $crate::common::bags::real_bags($log, $limit) {
            Ok(dir) => dir,
            Err(reason) => {
                println!("skipped: {reason}");
                return;
            }
        }
    };
}

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Bags of real logs written at test time by `rosbags` (shared with emslam-io's tests).
#[path = "../../emslam-io/tests/common/bags.rs"]
pub mod bags;

/// The real datasets, from `EMSLAM_DATA` or `../shared/data` beside the repository.
pub fn data_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("EMSLAM_DATA") {
        let d = PathBuf::from(d);
        return d.is_dir().then_some(d);
    }
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    d.is_dir().then_some(d)
}

/// The data file `rel`, or `None` after printing why the test is skipped.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    match data_dir() {
        Some(d) if d.join(rel).is_file() => Some(d.join(rel)),
        Some(d) => {
            println!("skipped: {} not found", d.join(rel).display());
            None
        }
        None => {
            println!("skipped: no data (set EMSLAM_DATA or provide ../shared/data)");
            None
        }
    }
}

pub fn emslam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_emslam"))
        .args(args)
        .output()
        .expect("the emslam binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Names of the files in a directory, sorted.
pub fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect(),
        Err(_) => Vec::new(),
    };
    v.sort();
    v
}

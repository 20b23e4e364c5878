//! Helpers shared by the test modules.

use std::path::{Path, PathBuf};

/// A file of the bad-input corpus.
pub fn corpus(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/corpus")
        .join(name)
}

/// The shared data folder: `$EMSLAM_DATA`, else `shared/data` next to the repository.
pub fn data_dir() -> Result<PathBuf, String> {
    let dir = match std::env::var_os("EMSLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    };
    if dir.is_dir() {
        Ok(dir)
    } else {
        Err(format!(
            "no data folder at {} (set EMSLAM_DATA)",
            dir.display()
        ))
    }
}

/// A file in the data folder, or the reason it is not there.
pub fn data_file(relative: &str) -> Result<PathBuf, String> {
    let path = data_dir()?.join(relative);
    if path.is_file() {
        Ok(path)
    } else {
        Err(format!("{} is missing", path.display()))
    }
}

/// Unwraps a data file or prints why the test is skipped and returns from it.
#[macro_export]
macro_rules! data_or_skip {
    ($relative:expr) => {
        match $crate::common::data_file($relative) {
            Ok(p) => p,
            Err(reason) => {
                println!("skipped: {reason}");
                return;
            }
        }
    };
}

/// A committed synthetic bag of `tests/fixtures/bags` (made by `make_bags.py synthetic`).
pub fn fixture_bag(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/bags")
        .join(name)
}

pub mod bags;

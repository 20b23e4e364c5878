//! Where a bag's messages are: a rosbag2 folder's `metadata.yaml` (its storage
//! files in order, and whether rosbag2 compressed them), or a single `.mcap` /
//! `.db3` file given directly.
//!
//! Only the keys that say where the data is and how it is packed are read
//! (`relative_file_paths`, `compression_mode`, `compression_format`); topics and
//! types come from the storage files themselves, which are the ground truth (and
//! all a folder without `metadata.yaml`, left by a recorder that was killed, has).

use std::path::{Path, PathBuf};

use saphyr::{LoadableYamlNode, Yaml};

use super::BagError;

/// How rosbag2 compressed the storage files (`compression_mode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// Not compressed by rosbag2 (MCAP chunks may still be zstd-compressed inside).
    None,
    /// Each storage file is one zstd stream (`*.mcap.zstd`, `*.db3.zstd`).
    File,
    /// Each message's bytes are a zstd frame.
    Message,
}

/// The storage files of a bag, in recording order, and how they are compressed.
#[derive(Clone, Debug, PartialEq)]
pub struct BagFiles {
    /// The path the user gave.
    pub bag: PathBuf,
    /// Storage files, in order.
    pub files: Vec<PathBuf>,
    /// rosbag2 compression.
    pub compression: Compression,
    /// Whether the list came from `metadata.yaml` (false: a single file, or the
    /// storage files found in a folder without one).
    pub from_metadata: bool,
}

/// Resolves `path` (a rosbag2 folder, or one storage file) into its storage files.
pub fn resolve(path: &Path) -> Result<BagFiles, BagError> {
    let meta = std::fs::metadata(path).map_err(|source| BagError::Io {
        path: path.display().to_string(),
        source,
    })?;
    if !meta.is_dir() {
        let compression = if path.extension().is_some_and(|e| e == "zstd") {
            Compression::File
        } else {
            Compression::None
        };
        return Ok(BagFiles {
            bag: path.to_path_buf(),
            files: vec![path.to_path_buf()],
            compression,
            from_metadata: false,
        });
    }
    let yaml = path.join("metadata.yaml");
    match std::fs::read_to_string(&yaml) {
        Ok(text) => parse(path, &yaml, &text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => storage_files_in(path),
        Err(source) => Err(BagError::Io {
            path: yaml.display().to_string(),
            source,
        }),
    }
}

/// A folder without `metadata.yaml`: its `.mcap` / `.db3` files (possibly
/// `.zstd`-compressed), sorted by name (rosbag2 numbers them `_0`, `_1`, …).
fn storage_files_in(dir: &Path) -> Result<BagFiles, BagError> {
    let io = |source| BagError::Io {
        path: dir.display().to_string(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let p = entry.map_err(io)?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let base = name.strip_suffix(".zstd").unwrap_or(name);
        if (base.ends_with(".mcap") || base.ends_with(".db3")) && p.is_file() {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(BagError::Format {
            path: dir.display().to_string(),
            message: "a folder without metadata.yaml and without .mcap or .db3 files: \
                      not a rosbag2 bag"
                .into(),
        });
    }
    // Natural order, so that bag_10 comes after bag_9.
    files.sort_by_key(|p| {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        let name = name.unwrap_or_default();
        let digits: String = name
            .rsplit('_')
            .next()
            .unwrap_or("")
            .chars()
            .take_while(|c| c.is_ascii_digit())
            .collect();
        (
            name.rsplit_once('_').map(|(a, _)| a.to_string()),
            digits.parse::<u64>().unwrap_or(u64::MAX),
            name,
        )
    });
    let compression = if files
        .iter()
        .all(|p| p.extension().is_some_and(|e| e == "zstd"))
    {
        Compression::File
    } else {
        Compression::None
    };
    Ok(BagFiles {
        bag: dir.to_path_buf(),
        files,
        compression,
        from_metadata: false,
    })
}

fn parse(dir: &Path, yaml_path: &Path, text: &str) -> Result<BagFiles, BagError> {
    let bad = |message: String| BagError::Format {
        path: yaml_path.display().to_string(),
        message,
    };
    let docs = Yaml::load_from_str(text).map_err(|e| bad(format!("not YAML: {e}")))?;
    let info = docs
        .first()
        .and_then(|d| d.as_mapping_get("rosbag2_bagfile_information"))
        .ok_or_else(|| bad("no `rosbag2_bagfile_information` mapping".into()))?;
    let string = |key: &str| -> Result<String, BagError> {
        match info.as_mapping_get(key) {
            None => Ok(String::new()),
            Some(v) if v.is_null() => Ok(String::new()),
            Some(v) => v
                .as_str()
                .map(str::to_string)
                .ok_or_else(|| bad(format!("`{key}` is not a string"))),
        }
    };
    let mode = string("compression_mode")?;
    let format = string("compression_format")?;
    let compression = match mode.to_ascii_uppercase().as_str() {
        "" | "NONE" => Compression::None,
        "FILE" => Compression::File,
        "MESSAGE" => Compression::Message,
        other => return Err(bad(format!("unknown compression_mode `{other}`"))),
    };
    if compression != Compression::None && !format.eq_ignore_ascii_case("zstd") {
        return Err(BagError::Unsupported {
            path: yaml_path.display().to_string(),
            message: format!(
                "compression_format `{format}`: only zstd (rosbag2's only compressor) is supported"
            ),
        });
    }
    let paths = info
        .as_mapping_get("relative_file_paths")
        .and_then(Yaml::as_vec)
        .ok_or_else(|| bad("no `relative_file_paths` list".into()))?;
    let mut files = Vec::with_capacity(paths.len());
    for (i, p) in paths.iter().enumerate() {
        let rel = p
            .as_str()
            .ok_or_else(|| bad(format!("relative_file_paths[{i}] is not a string")))?;
        files.push(locate(dir, rel).ok_or_else(|| BagError::Format {
            path: yaml_path.display().to_string(),
            message: format!(
                "relative_file_paths[{i}]: `{rel}` is not in {}",
                dir.display()
            ),
        })?);
    }
    if files.is_empty() {
        return Err(bad(
            "`relative_file_paths` is empty: the bag has no data".into()
        ));
    }
    Ok(BagFiles {
        bag: dir.to_path_buf(),
        files,
        compression,
        from_metadata: true,
    })
}

/// A storage file named in `metadata.yaml`. ROS 2 Foxy wrote the paths with the
/// bag's folder name in front (`bag/bag_0.db3`); a bag that was renamed or moved
/// then only has the file name right.
fn locate(dir: &Path, rel: &str) -> Option<PathBuf> {
    let direct = dir.join(rel);
    if direct.is_file() {
        return Some(direct);
    }
    let by_name = dir.join(Path::new(rel).file_name()?);
    by_name.is_file().then_some(by_name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HUMBLE: &str = r#"rosbag2_bagfile_information:
  version: 5
  storage_identifier: sqlite3
  duration:
    nanoseconds: 1000
  starting_time:
    nanoseconds_since_epoch: 1
  message_count: 2
  topics_with_message_count:
    - topic_metadata:
        name: /scan
        type: sensor_msgs/msg/LaserScan
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\n  depth: 0\n"
      message_count: 2
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - run_0.db3
  files:
    - path: run_0.db3
      starting_time:
        nanoseconds_since_epoch: 1
      duration:
        nanoseconds: 1000
      message_count: 2
"#;

    fn bag_dir(files: &[&str]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for f in files {
            std::fs::write(dir.path().join(f), b"x").unwrap();
        }
        dir
    }

    #[test]
    fn humble_metadata() {
        let dir = bag_dir(&["run_0.db3"]);
        let f = parse(dir.path(), &dir.path().join("metadata.yaml"), HUMBLE).unwrap();
        assert_eq!(f.files, vec![dir.path().join("run_0.db3")]);
        assert_eq!(f.compression, Compression::None);
        assert!(f.from_metadata);
    }

    #[test]
    fn foxy_paths_with_the_folder_name_and_compression() {
        let dir = bag_dir(&["run_0.mcap.zstd", "run_1.mcap.zstd"]);
        let text = "rosbag2_bagfile_information:\n  compression_format: zstd\n  \
                    compression_mode: FILE\n  relative_file_paths: [old/run_0.mcap.zstd, \
                    old/run_1.mcap.zstd]\n";
        let f = parse(dir.path(), Path::new("m.yaml"), text).unwrap();
        assert_eq!(f.files.len(), 2);
        assert!(f.files[1].ends_with("run_1.mcap.zstd"));
        assert_eq!(f.compression, Compression::File);
    }

    #[test]
    fn bad_metadata_names_the_file_and_the_problem() {
        let dir = bag_dir(&[]);
        let m = Path::new("bag/metadata.yaml");
        for (text, expected) in [
            ("a: [1, 2", "not YAML"),
            ("other: 1", "rosbag2_bagfile_information"),
            (
                "rosbag2_bagfile_information:\n  version: 5\n",
                "relative_file_paths",
            ),
            (
                "rosbag2_bagfile_information:\n  relative_file_paths: [missing.db3]\n",
                "missing.db3",
            ),
            (
                "rosbag2_bagfile_information:\n  relative_file_paths: []\n",
                "is empty",
            ),
            (
                "rosbag2_bagfile_information:\n  compression_mode: FILE\n  \
                 compression_format: lz4\n  relative_file_paths: [a]\n",
                "only zstd",
            ),
        ] {
            let e = parse(dir.path(), m, text).unwrap_err().to_string();
            assert!(
                e.contains("bag/metadata.yaml") && e.contains(expected),
                "{e}"
            );
        }
    }

    #[test]
    fn folder_without_metadata_lists_storage_files_in_natural_order() {
        let dir = bag_dir(&["b_10.mcap", "b_9.mcap", "b_0.mcap", "notes.txt"]);
        let f = resolve(dir.path()).unwrap();
        let names: Vec<_> = f
            .files
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
            .collect();
        assert_eq!(names, ["b_0.mcap", "b_9.mcap", "b_10.mcap"]);
        assert!(!f.from_metadata);
        let empty = bag_dir(&["notes.txt"]);
        assert!(
            resolve(empty.path())
                .unwrap_err()
                .to_string()
                .contains("not a rosbag2")
        );
    }
}

//! Plain-text trajectories, one pose per line: `timestamp x y theta`.
//!
//! This is what `emslam` writes for an estimated path (the poses of the best particle
//! at each laser timestamp) and reads back for evaluation against relations. Fixed
//! six decimals (microseconds, micrometres, microradians) keep files diffable and
//! match the CARMEN precision of the inputs. `#` lines are comments.

use std::fs::File;
use std::io::{self, BufRead, BufReader, Write};
use std::path::Path;

use emslam_core::Pose2;

/// A pose with the time it holds at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stamped {
    /// Seconds (CARMEN `ipc_timestamp` for poses estimated from a log).
    pub timestamp: f64,
    /// The pose (for an estimated path, `world_from_robot`).
    pub pose: Pose2,
}

/// Why a trajectory file could not be read.
#[derive(thiserror::Error, Debug)]
pub enum TrajectoryError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        source: io::Error,
    },
    /// A line is not `timestamp x y theta`.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
}

/// Writes one `timestamp x y theta` line per pose, six decimals each.
///
/// # Example
/// ```
/// use emslam_core::Pose2;
/// use emslam_io::trajectory::{Stamped, write_trajectory};
/// let mut out = Vec::new();
/// write_trajectory(&mut out, &[Stamped { timestamp: 1.5, pose: Pose2::new(1.0, -2.0, 0.25) }])?;
/// assert_eq!(String::from_utf8(out).unwrap(), "1.500000 1.000000 -2.000000 0.250000\n");
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn write_trajectory(w: &mut impl Write, poses: &[Stamped]) -> io::Result<()> {
    for s in poses {
        writeln!(
            w,
            "{:.6} {:.6} {:.6} {:.6}",
            s.timestamp, s.pose.x, s.pose.y, s.pose.theta
        )?;
    }
    Ok(())
}

const FIELDS: [&str; 4] = ["timestamp", "x", "y", "theta"];

/// Reads a trajectory written by [`write_trajectory`] (or by hand).
///
/// # Errors
/// [`TrajectoryError::Io`] if the file cannot be read; [`TrajectoryError::Parse`],
/// with the line, for a line that is not four finite numbers.
pub fn read_trajectory(path: &Path) -> Result<Vec<Stamped>, TrajectoryError> {
    let name = path.display().to_string();
    let io_err = |source| TrajectoryError::Io {
        path: name.clone(),
        source,
    };
    let mut reader = BufReader::new(File::open(path).map_err(io_err)?);
    let mut poses = Vec::new();
    let mut buf = Vec::new();
    let mut line_no = 0;
    loop {
        buf.clear();
        if reader.read_until(b'\n', &mut buf).map_err(io_err)? == 0 {
            break;
        }
        line_no += 1;
        let parse_err = |message: String| TrajectoryError::Parse {
            path: name.clone(),
            line: line_no,
            message,
        };
        let text = std::str::from_utf8(&buf)
            .map_err(|e| parse_err(format!("not valid UTF-8 ({e})")))?
            .trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let count = text.split_ascii_whitespace().count();
        if count != 4 {
            return Err(parse_err(format!(
                "expected 4 fields `timestamp x y theta`, found {count}"
            )));
        }
        let mut values = [0.0f64; 4];
        for ((slot, token), field) in values
            .iter_mut()
            .zip(text.split_ascii_whitespace())
            .zip(FIELDS)
        {
            *slot = token
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| parse_err(format!("{field}: not a finite number: {token:?}")))?;
        }
        let [timestamp, x, y, theta] = values;
        poses.push(Stamped {
            timestamp,
            pose: Pose2::new(x, y, theta),
        });
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_at_six_decimals() {
        let poses: Vec<Stamped> = (0..50)
            .map(|i| {
                let f = i as f64;
                Stamped {
                    timestamp: 976052857.337530 + f * 0.2,
                    pose: Pose2::new(f * 0.123456789, -f * 1.5, f * 0.3 - 3.0),
                }
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.txt");
        crate::write_atomically(&path, |w| {
            writeln!(w, "# timestamp x y theta")?;
            write_trajectory(w, &poses)
        })
        .unwrap();
        let back = read_trajectory(&path).unwrap();
        assert_eq!(back.len(), poses.len());
        for (a, b) in poses.iter().zip(&back) {
            assert!((a.timestamp - b.timestamp).abs() < 1e-6);
            assert!((a.pose.x - b.pose.x).abs() <= 5e-7);
            assert!((a.pose.y - b.pose.y).abs() <= 5e-7);
            assert!(emslam_core::normalize_angle(a.pose.theta - b.pose.theta).abs() <= 5e-7);
        }
    }

    #[test]
    fn errors_name_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        for (content, needle) in [
            ("1 2 3 4\n1 2 3\n", "found 3"),
            ("1 2 3 4\n1 2 y 4\n", "y: not a finite number"),
            ("1 2 3 4\ninf 2 3 4\n", "timestamp"),
        ] {
            let path = dir.path().join("bad.txt");
            std::fs::write(&path, content).unwrap();
            let e = read_trajectory(&path).unwrap_err();
            let text = e.to_string();
            assert!(
                matches!(e, TrajectoryError::Parse { line: 2, .. }),
                "{text}"
            );
            assert!(
                text.starts_with(&format!("{}:2: ", path.display())),
                "{text}"
            );
            assert!(text.contains(needle), "{text}");
        }
    }
}

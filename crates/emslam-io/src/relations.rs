//! Ground-truth relations of Kümmerle et al., "On measuring the accuracy of SLAM
//! algorithms" (Autonomous Robots, 2009).
//!
//! Each line is `t1 t2 dx dy dz droll dpitch dyaw`: the pose of the robot at `t2`
//! expressed in its frame at `t1` (metres, radians). Timestamps are CARMEN
//! `ipc_timestamp`s of laser messages. The 2D files carry zeros for `dz`, `droll` and
//! `dpitch`; those columns are checked to be numbers and then dropped. Runs of
//! spaces (the mit-csail file has a double space) and `#` comments are accepted.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use emslam_core::Pose2;

/// One relation between two laser timestamps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relation {
    /// First timestamp (CARMEN `ipc_timestamp`), seconds.
    pub t1: f64,
    /// Second timestamp, seconds.
    pub t2: f64,
    /// The pose at `t2` in the robot frame at `t1` (`robot1_from_robot2`).
    pub delta: Pose2,
    /// 1-based line in the file.
    pub line: usize,
}

/// Why a relations file could not be read.
#[derive(thiserror::Error, Debug)]
pub enum RelationsError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A line is not a relation.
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

const FIELDS: [&str; 8] = ["t1", "t2", "dx", "dy", "dz", "droll", "dpitch", "dyaw"];

/// Reads every relation of a relations file, in file order.
///
/// # Errors
/// [`RelationsError::Io`] if the file cannot be read, [`RelationsError::Parse`] (with
/// the line) for a line that does not hold exactly eight finite numbers.
pub fn read_relations(path: &Path) -> Result<Vec<Relation>, RelationsError> {
    let name = path.display().to_string();
    let io_err = |source| RelationsError::Io {
        path: name.clone(),
        source,
    };
    let mut reader = BufReader::new(File::open(path).map_err(io_err)?);
    let mut relations = Vec::new();
    let mut buf = Vec::new();
    let mut line_no = 0;
    loop {
        buf.clear();
        if reader.read_until(b'\n', &mut buf).map_err(io_err)? == 0 {
            break;
        }
        line_no += 1;
        let parse_err = |message: String| RelationsError::Parse {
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
        let mut values = [0.0f64; 8];
        let mut tokens = text.split_ascii_whitespace();
        for (slot, field) in values.iter_mut().zip(FIELDS) {
            let token = tokens.next().ok_or_else(|| {
                parse_err(format!(
                    "expected 8 fields `t1 t2 dx dy dz droll dpitch dyaw`, found {}",
                    text.split_ascii_whitespace().count()
                ))
            })?;
            *slot = parse_finite(token)
                .ok_or_else(|| parse_err(format!("{field}: not a finite number: {token:?}")))?;
        }
        if tokens.next().is_some() {
            return Err(parse_err(format!(
                "expected 8 fields `t1 t2 dx dy dz droll dpitch dyaw`, found {}",
                text.split_ascii_whitespace().count()
            )));
        }
        let [t1, t2, dx, dy, _dz, _droll, _dpitch, dyaw] = values;
        relations.push(Relation {
            t1,
            t2,
            delta: Pose2::new(dx, dy, dyaw),
            line: line_no,
        });
    }
    Ok(relations)
}

fn parse_finite(token: &str) -> Option<f64> {
    token.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn file_with(content: &str) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(content.as_bytes()).unwrap();
        f
    }

    #[test]
    fn parses_runs_of_spaces_and_comments() {
        let f = file_with(
            "# header\n\n10.5 11.25 0.1 -0.2 0.000000  0.000000 0.000000 0.3\r\n\
             11.25\t12.0 1 2 0 0 0 -0.5",
        );
        let r = read_relations(f.path()).unwrap();
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].line, 3);
        assert_eq!((r[0].t1, r[0].t2), (10.5, 11.25));
        assert_eq!(r[0].delta, Pose2::new(0.1, -0.2, 0.3));
        assert_eq!(r[1].line, 4);
        assert_eq!(r[1].delta.theta, -0.5);
    }

    #[test]
    fn errors_name_file_and_line() {
        for (content, needle) in [
            ("1 2 3 4 5 6 7 8\n1 2 3 4 5 6 7\n", "found 7"),
            ("1 2 3 4 5 6 7 8\n1 2 3 4 5 6 7 8 9\n", "found 9"),
            ("1 2 3 4 5 6 7 8\n1 2 x 4 5 6 7 8\n", "dx"),
            ("1 2 3 4 5 6 7 8\n1 2 3 4 5 6 7 NaN\n", "dyaw"),
            ("1 2 3 4 5 6 7 8\n1 2 3 4 5 6 7 \u{ff}\n", "number"),
        ] {
            let f = file_with(content);
            let e = read_relations(f.path()).unwrap_err();
            let text = e.to_string();
            assert!(matches!(e, RelationsError::Parse { line: 2, .. }), "{text}");
            assert!(
                text.starts_with(&format!("{}:2: ", f.path().display())),
                "{text}"
            );
            assert!(text.contains(needle), "{text}");
        }
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(b"1 2 3 4 5 6 7 8\n\xff\xfe\n").unwrap();
        let e = read_relations(f.path()).unwrap_err();
        assert!(matches!(e, RelationsError::Parse { line: 2, .. }), "{e}");
    }

    #[test]
    fn missing_file_is_an_io_error() {
        let e = read_relations(Path::new("/no/such/file.relations")).unwrap_err();
        assert!(matches!(e, RelationsError::Io { .. }));
        assert!(e.to_string().starts_with("/no/such/file.relations: "));
    }
}

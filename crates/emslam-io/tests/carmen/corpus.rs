//! Every file of `tests/corpus/` gives the documented error, naming file and line,
//! and `skip_bad_lines` keeps the good lines around the bad one.

use emslam_io::carmen::{CarmenError, ReadOptions, read_log};

use crate::common::corpus;

const STRICT: ReadOptions = ReadOptions {
    skip_bad_lines: false,
    no_return_range: None,
    keep_file_order: false,
};
const SKIP: ReadOptions = ReadOptions {
    skip_bad_lines: true,
    no_return_range: None,
    keep_file_order: false,
};

/// Reads `name` strictly and checks it fails at `line` with a message containing
/// `needle`, prefixed by `path:line: `.
fn expect_parse_error(name: &str, line: usize, needle: &str) -> String {
    let path = corpus(name);
    match read_log(&path, &STRICT) {
        Err(e @ CarmenError::Parse { .. }) => {
            let CarmenError::Parse { line: got, .. } = &e else {
                unreachable!()
            };
            let text = e.to_string();
            assert_eq!(*got, line, "{text}");
            let prefix = format!("{}:{line}: ", path.display());
            assert!(
                text.starts_with(&prefix),
                "{text} should start with {prefix}"
            );
            assert!(text.contains(needle), "{text} should mention {needle:?}");
            text
        }
        other => panic!("{name}: expected a parse error, got {other:?}"),
    }
}

/// The files that have one bad line 5 between good lasers on lines 4 and 6.
fn expect_one_bad_line_skipped(name: &str) {
    let log = read_log(&corpus(name), &SKIP).unwrap();
    assert_eq!(log.lasers.len(), 2, "{name}");
    assert_eq!(log.lasers[0].line, 4);
    assert_eq!(log.lasers[1].line, 6);
    assert_eq!(log.stats.skipped_bad, 1);
    assert_eq!(log.stats.first_errors.len(), 1);
    assert!(
        log.stats.first_errors[0].contains(&format!("{name}:5: ")),
        "{:?}",
        log.stats.first_errors
    );
    assert_eq!(log.stats.lines, 6);
    assert_eq!(log.odometry_messages, 1);
}

#[test]
fn truncated_line() {
    expect_parse_error("truncated_line.clf", 5, "expected 16 tokens");
    expect_one_bad_line_skipped("truncated_line.clf");
}

#[test]
fn wrong_beam_count() {
    let text = expect_parse_error(
        "wrong_beam_count.clf",
        5,
        "num_readings 6: expected 17 tokens",
    );
    assert!(text.contains("found 16"), "{text}");
    expect_one_bad_line_skipped("wrong_beam_count.clf");
}

#[test]
fn nan_range() {
    expect_parse_error(
        "nan_range.clf",
        5,
        "range of beam 2 (token 5): expected a finite number, found \"nan\"",
    );
    expect_one_bad_line_skipped("nan_range.clf");
}

#[test]
fn negative_range() {
    expect_parse_error(
        "negative_range.clf",
        5,
        "range of beam 2 (token 5) is negative: -0.5",
    );
    expect_one_bad_line_skipped("negative_range.clf");
}

#[test]
fn non_numeric_field() {
    expect_parse_error(
        "non_numeric.clf",
        5,
        "odom_y (token 12): expected a finite number, found \"two\"",
    );
    expect_one_bad_line_skipped("non_numeric.clf");
}

#[test]
fn infinite_timestamp() {
    expect_parse_error("inf_timestamp.clf", 5, "ipc_timestamp (token 14)");
    expect_one_bad_line_skipped("inf_timestamp.clf");
}

#[test]
fn huge_beam_count() {
    expect_parse_error("huge_beam_count.clf", 5, "4294967296 is outside 1..=10000");
    expect_one_bad_line_skipped("huge_beam_count.clf");
}

#[test]
fn zero_beams() {
    expect_parse_error("zero_beams.clf", 5, "0 is outside 1..=10000");
    expect_one_bad_line_skipped("zero_beams.clf");
}

#[test]
fn bad_odometry() {
    expect_parse_error(
        "bad_odom.clf",
        5,
        "x (token 2): expected a finite number, found \"1.0.0\"",
    );
    let log = read_log(&corpus("bad_odom.clf"), &SKIP).unwrap();
    assert_eq!(
        (
            log.lasers.len(),
            log.odometry_messages,
            log.stats.skipped_bad
        ),
        (2, 1, 1)
    );
}

#[test]
fn binary_garbage() {
    expect_parse_error("binary_garbage.clf", 1, "not text: invalid UTF-8");
    // Skipping every garbage line leaves nothing: that is an empty log, not success.
    let e = read_log(&corpus("binary_garbage.clf"), &SKIP).unwrap_err();
    assert!(matches!(e, CarmenError::Empty { .. }), "{e}");
}

#[test]
fn empty_files_and_files_without_lasers() {
    for name in ["empty.clf", "only_comments.clf", "only_odometry.clf"] {
        let path = corpus(name);
        match read_log(&path, &STRICT) {
            Err(e @ CarmenError::Empty { .. }) => {
                assert_eq!(
                    e.to_string(),
                    format!(
                        "{}: no laser messages (FLASER or ROBOTLASER1) in the log",
                        path.display()
                    )
                );
            }
            other => panic!("{name}: {other:?}"),
        }
    }
}

#[test]
fn unknown_messages_are_counted_not_errors() {
    let log = read_log(&corpus("unknown_messages.clf"), &STRICT).unwrap();
    assert_eq!(log.lasers.len(), 3);
    assert_eq!(log.stats.rear_lasers, 1);
    let counts: Vec<(&str, usize)> = log
        .stats
        .unknown_messages
        .iter()
        .map(|(k, v)| (k.as_str(), *v))
        .collect();
    assert_eq!(counts, vec![("NEFF", 2), ("RAWLASER1", 1), ("SYNC", 1)]);
    assert_eq!(log.stats.comments, 1);
    assert_eq!(log.stats.lines, 11);
    assert_eq!(
        log.params,
        vec![("robot_frontlaser_offset".to_string(), "0.0".to_string())]
    );
    assert_eq!(log.stats.skipped_bad, 0);
}

#[test]
fn skip_bad_lines_counts_and_keeps_the_first_ten_errors() {
    let path = corpus("mixed_bad.clf");
    expect_parse_error("mixed_bad.clf", 3, "is negative");
    let log = read_log(&path, &SKIP).unwrap();
    assert_eq!(log.lasers.len(), 12);
    assert_eq!(log.stats.skipped_bad, 12);
    assert_eq!(log.stats.first_errors.len(), 10);
    assert!(log.stats.first_errors[0].starts_with(&format!("{}:3: ", path.display())));
    assert!(log.stats.first_errors[1].starts_with(&format!("{}:5: ", path.display())));
    assert!(log.stats.first_errors[1].contains("expected 16 tokens"));
    // Good lines are the odd ones, 2, 4, …, 24.
    let lines: Vec<usize> = log.lasers.iter().map(|l| l.line).collect();
    assert_eq!(lines, (1..=12).map(|i| 2 * i).collect::<Vec<_>>());
}

#[test]
fn out_of_order_lasers_are_counted_and_sorted_stably() {
    let log = read_log(&corpus("reordered.clf"), &STRICT).unwrap();
    let stamps: Vec<f64> = log.lasers.iter().map(|l| l.timestamp).collect();
    assert_eq!(stamps, vec![9.0, 10.0, 11.0, 12.0, 12.0, 13.0]);
    // 11.0 after 12.0 and 9.0 after 12.0; the second 12.0 is not earlier than anything.
    assert_eq!(log.stats.reordered, 2);
    let lines: Vec<usize> = log.lasers.iter().map(|l| l.line).collect();
    assert_eq!(
        lines,
        vec![6, 2, 4, 3, 5, 7],
        "equal stamps keep file order"
    );
    let opts = ReadOptions {
        keep_file_order: true,
        ..Default::default()
    };
    let log = read_log(&corpus("reordered.clf"), &opts).unwrap();
    let lines: Vec<usize> = log.lasers.iter().map(|l| l.line).collect();
    assert_eq!(lines, vec![2, 3, 4, 5, 6, 7]);
    assert_eq!(log.stats.reordered, 2);
}

#[test]
fn flaser_defaults_without_params() {
    let log = read_log(&corpus("unknown_messages.clf"), &STRICT).unwrap();
    let l = &log.lasers[0];
    assert_eq!(l.scan.angle_start, -std::f64::consts::FRAC_PI_2);
    assert_eq!(l.scan.angle_step, std::f64::consts::PI / 4.0);
    // The maximum, 3.0, appears once per scan: 3 of 15 readings, a "spike".
    assert_eq!(l.scan.no_return_range, 3.0);
    let opts = ReadOptions {
        no_return_range: Some(2.75),
        ..Default::default()
    };
    let log = read_log(&corpus("unknown_messages.clf"), &opts).unwrap();
    assert!(log.lasers.iter().all(|l| l.scan.no_return_range == 2.75));
    let bad = ReadOptions {
        no_return_range: Some(f64::NAN),
        ..Default::default()
    };
    assert!(matches!(
        read_log(&corpus("unknown_messages.clf"), &bad),
        Err(CarmenError::InvalidOption(_))
    ));
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let path = corpus("no_such_file.clf");
    let e = read_log(&path, &STRICT).unwrap_err();
    assert!(matches!(e, CarmenError::Io { .. }));
    assert!(
        e.to_string().starts_with(&format!("{}: ", path.display())),
        "{e}"
    );
}

#[test]
fn overlong_line_in_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.clf");
    let mut text = std::fs::read_to_string(corpus("unknown_messages.clf")).unwrap();
    text.push_str("FLASER 5 ");
    text.push_str(&"1.0 ".repeat(300_000));
    text.push('\n');
    std::fs::write(&path, &text).unwrap();
    let e = read_log(&path, &STRICT).unwrap_err();
    assert!(
        e.to_string()
            .starts_with(&format!("{}:12: line longer than", path.display())),
        "{e}"
    );
    let log = read_log(&path, &SKIP).unwrap();
    assert_eq!((log.lasers.len(), log.stats.skipped_bad), (3, 1));
}

//! Bad input through the whole binary: a clear error naming the file and line,
//! exit code 2, and no output files left behind.

use crate::common::{emslam, listing, stderr};

fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn flaser(ranges: &str, n: usize, t: f64) -> String {
    format!("FLASER {n} {ranges} 0 0 0 0 0 0 {t} host {t}\n")
}

#[test]
fn malformed_log_fails_with_file_and_line_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let good = flaser(&vec!["1.0"; 180].join(" "), 180, 1.0);
    let cases = [
        (
            "nan.clf",
            format!("{good}{}", flaser(&vec!["nan"; 180].join(" "), 180, 2.0)),
            ":2:",
        ),
        ("short.clf", format!("{good}FLASER 180 1.0 2.0\n"), ":2:"),
        (
            "text.clf",
            format!("{good}{}", flaser(&vec!["abc"; 180].join(" "), 180, 2.0)),
            ":2:",
        ),
        (
            "negative.clf",
            format!("{}{good}", flaser(&vec!["-1.0"; 180].join(" "), 180, 0.5)),
            ":1:",
        ),
        ("empty.clf", String::new(), "no laser messages"),
    ];
    for (name, text, needle) in cases {
        let log = write(tmp.path(), name, &text);
        let out = tmp.path().join(format!("out-{name}"));
        let o = emslam(&[
            "map",
            log.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
        assert!(listing(&out).is_empty(), "{name} left {:?}", listing(&out));
    }
}

#[test]
fn skip_bad_lines_counts_them() {
    let tmp = tempfile::tempdir().unwrap();
    let mut text = String::new();
    for i in 0..20 {
        // A robot standing in a 180° arc of radius 3 m.
        text += &flaser(&vec!["3.0"; 180].join(" "), 180, i as f64);
        if i == 5 {
            text += "FLASER 180 oops\n";
        }
    }
    let log = write(tmp.path(), "some-bad.clf", &text);
    let out = tmp.path().join("out");
    let o = emslam(&[
        "map",
        log.to_str().unwrap(),
        "--quiet",
        "--skip-bad-lines",
        "--particles",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["skipped_bad_lines"], 1);
    assert_eq!(summary["scans_read"], 20);
    let traj = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
    assert_eq!(traj.lines().count(), 20);
    assert_eq!(
        listing(&out),
        [
            "expected_map.pgm",
            "expected_map.png",
            "expected_map.yaml",
            "map.pgm",
            "map.png",
            "map.yaml",
            "metrics.csv",
            "summary.json",
            "trajectory.txt",
            "uncertainty.png"
        ]
    );
}

#[test]
fn absurd_parameters_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let log = write(
        tmp.path(),
        "ok.clf",
        &flaser(&vec!["1.0"; 180].join(" "), 180, 1.0),
    );
    let out = tmp.path().join("out");
    for args in [
        vec!["--particles", "0"],
        vec!["--resolution=-0.05"],
        vec!["--resolution", "NaN"],
    ] {
        let mut all = vec![
            "map",
            log.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        all.extend(args.iter());
        let o = emslam(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains("invalid"), "{args:?}: {}", stderr(&o));
        assert!(!out.exists());
    }
    let cfg = write(tmp.path(), "bad.toml", "[grid]\nresolutoin = 0.1\n");
    let o = emslam(&[
        "map",
        log.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("bad.toml") && stderr(&o).contains("resolutoin"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn eval_reports_unreadable_files_and_unmatched_relations() {
    let tmp = tempfile::tempdir().unwrap();
    let traj = write(
        tmp.path(),
        "t.txt",
        "1.000000 0 0 0\n2.000000 1 0 0\nbad line\n",
    );
    let rel = write(tmp.path(), "r.relations", "1.0 2.0 1 0 0 0 0 0\n");
    let o = emslam(&["eval", traj.to_str().unwrap(), rel.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("t.txt:3"), "{}", stderr(&o));
    let traj = write(tmp.path(), "t2.txt", "1.000000 0 0 0\n2.000000 1 0 0\n");
    let rel = write(
        tmp.path(),
        "r2.relations",
        "1.0 2.0 1 0 0 0 0 0\n1.0 9.0 1 0 0 0 0 0\n",
    );
    let o = emslam(&["eval", traj.to_str().unwrap(), rel.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(crate::common::stdout(&o).contains("matched 1/2"));
}

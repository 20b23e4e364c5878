//! What a user reads when something is off: no perfect-looking score from nothing,
//! errors that say what was expected, each reason once, the help that lists
//! everything, sentences in English — and runs that fail leave no outputs.

use crate::common::{emslam, listing, stderr, stdout};

fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A robot standing in a 180° arc of radius 3 m, `n` scans.
fn arc_log(dir: &std::path::Path, n: usize) -> std::path::PathBuf {
    let ranges = vec!["3.0"; 180].join(" ");
    let text: String = (0..n)
        .map(|i| format!("FLASER 180 {ranges} 0 0 0 0 0 0 {i} host {i}\n"))
        .collect();
    write(dir, "arc.clf", &text)
}

/// `emslam map LOG --quiet --particles 3 --out OUT`.
fn map(log: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    emslam(&[
        "map",
        log.to_str().unwrap(),
        "--quiet",
        "--particles",
        "3",
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn eval_with_no_matched_relation_fails_before_any_score() {
    let tmp = tempfile::tempdir().unwrap();
    let traj = write(tmp.path(), "t.txt", "1.000000 0 0 0\n2.000000 1 0 0\n");
    let rel = write(
        tmp.path(),
        "r.relations",
        "100.0 200.0 1 0 0 0 0 0\n300.0 400.0 1 0 0 0 0 0\n",
    );
    for json in [false, true] {
        let mut args = vec!["eval", traj.to_str().unwrap(), rel.to_str().unwrap()];
        if json {
            args.push("--json");
        }
        let o = emslam(&args);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert_eq!(stdout(&o), "", "nothing that reads like a score");
        let err = stderr(&o);
        assert!(
            err.contains("none of the 2 relations") && err.contains("r.relations"),
            "{err}"
        );
    }
}

#[test]
fn info_on_a_log_says_it_wants_a_map() {
    let tmp = tempfile::tempdir().unwrap();
    let log = write(
        tmp.path(),
        "x.clf",
        "# a log\nPARAM robot_front_laser_max_range 80 nohost 0\nODOM 0 0 0 0 0 0 0 host 0\n",
    );
    let o = emslam(&["info", log.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("x.clf") && err.contains("CARMEN log") && err.contains("map_server YAML"),
        "{err}"
    );
    assert!(!err.contains("key: value"), "{err}");
}

#[test]
fn a_missing_file_is_reported_once() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nowhere.clf");
    let m = missing.to_str().unwrap();
    let out = tmp.path().join("out");
    let runs: [Vec<&str>; 4] = [
        vec!["map", m, "--out", out.to_str().unwrap()],
        vec!["info", m],
        vec!["eval", m, m],
        vec!["eval", m, "--truth", m],
    ];
    for args in runs {
        let o = emslam(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = stderr(&o);
        assert!(err.contains("nowhere.clf"), "{args:?}: {err}");
        assert_eq!(
            err.matches("No such file or directory").count(),
            1,
            "{args:?}: {err}"
        );
    }
    assert!(!out.exists());
}

#[test]
fn the_help_lists_every_figure() {
    let o = emslam(&["--help"]);
    assert!(o.status.success());
    let help = stdout(&o);
    for name in [
        "consistency",
        "limit",
        "resolution",
        "alignment",
        "loop",
        "detection",
        "exploration",
    ] {
        assert!(help.contains(name), "{name} missing from\n{help}");
    }
}

#[test]
fn explore_reports_in_sentences() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = emslam(&[
        "explore",
        "--out",
        out.to_str().unwrap(),
        "--max-decisions",
        "1",
        "--particles",
        "5",
        "--no-pictures",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("stopped at the decision budget after 1 decision,"),
        "{text}"
    );
    assert!(!text.contains("Decisions after") && !text.contains("1 decisions"));
    assert!(text.contains("0 true revisits") || text.contains("1 true revisit,"));
}

#[test]
fn a_run_that_fails_part_way_leaves_no_outputs() {
    // map.png cannot be written over a directory: before, map.pgm and map.yaml
    // were left behind as if the run had worked.
    let tmp = tempfile::tempdir().unwrap();
    let log = arc_log(tmp.path(), 10);
    let out = tmp.path().join("out");
    std::fs::create_dir_all(out.join("map.png")).unwrap();
    let o = map(&log, &out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("map.png"), "{}", stderr(&o));
    assert_eq!(listing(&out), ["map.png"]);
    assert_eq!(listing(tmp.path()), ["arc.clf", "out"], "no staging left");
    // The same run into a fresh folder writes everything.
    let out = tmp.path().join("out2");
    let o = map(&log, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(listing(&out).contains(&"map.png".to_string()));
}

#[test]
fn figures_and_simulations_are_staged_too() {
    let tmp = tempfile::tempdir().unwrap();
    // A figure into a folder where its PNG cannot go: no CSV appears either.
    let out = tmp.path().join("fig");
    std::fs::create_dir_all(out.join("consistency.png")).unwrap();
    let o = emslam(&["figure", "consistency", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(listing(&out), ["consistency.png"]);
    // A simulated log whose truth file is blocked: no log either.
    let dir = tmp.path().join("sim");
    std::fs::create_dir_all(dir.join("a.truth.txt")).unwrap();
    let log = dir.join("a.clf");
    let o = emslam(&[
        "simulate",
        "loop",
        "--duration",
        "5",
        "--quiet",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(listing(&dir), ["a.truth.txt"]);
}

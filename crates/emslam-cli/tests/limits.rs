//! Long runs that must end well, tried through the binary: the memory budget
//! (refused before the start, stopped during the run, nothing written either way)
//! and Ctrl-C / SIGTERM (stops within a couple of seconds, writes the outputs of
//! the scans so far marked as interrupted).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{emslam, listing, stderr};

/// A two-minute simulated drive around `loop` (about 600 scans), made once.
fn short_log() -> PathBuf {
    static LOG: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    LOG.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("emslam-limits-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("loop.clf");
        let o = emslam(&[
            "simulate",
            "loop",
            "--duration",
            "120",
            "-q",
            "--out",
            log.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        log
    })
    .clone()
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn map_args<'a>(log: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "map",
        log.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--metrics-every",
        "0",
        "-q",
    ]
}

#[test]
fn a_run_that_cannot_fit_is_refused_before_it_starts() {
    let log = short_log();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut args = map_args(&log, &out);
    args.extend(["--resolution", "0.002", "--max-memory", "64M"]);
    let started = Instant::now();
    let o = emslam(&args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("not started") && e.contains("0.002 m"), "{e}");
    assert!(
        e.contains("--resolution") && e.contains("--max-memory"),
        "{e}"
    );
    assert!(!out.exists(), "nothing is written");
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "refused at once"
    );
}

#[test]
fn a_run_whose_maps_pass_the_budget_stops_and_writes_nothing() {
    let log = short_log();
    let tmp = tempfile::tempdir().unwrap();
    // A first run measures what the maps need and what the estimate said.
    let free = tmp.path().join("free");
    let o = emslam(&map_args(&log, &free));
    assert!(o.status.success(), "{}", stderr(&o));
    let m = &summary(&free)["memory"];
    let (peak, estimate, in_use) = (
        m["maps_peak_bytes"].as_f64().unwrap(),
        m["maps_estimate_bytes"].as_f64().unwrap(),
        m["in_use_at_start_bytes"].as_f64().unwrap(),
    );
    assert!(
        peak > 1.5 * estimate,
        "the estimate {estimate} is low of {peak} here"
    );
    // A budget between the two lets the run start and stops it part way.
    let budget = (peak * estimate).sqrt();
    let limit = ((budget + in_use) / 0.9) as u64;
    let out = tmp.path().join("out");
    let mut args = map_args(&log, &out);
    let limit = limit.to_string();
    args.extend(["--max-memory", &limit]);
    let o = emslam(&args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("stopped at scan") && e.contains("memory budget"),
        "{e}"
    );
    assert!(!e.contains("memory allocation"), "{e}");
    assert!(!out.exists(), "nothing is written: {:?}", listing(&out));
    assert_eq!(listing(tmp.path()), ["free"], "no staging folder is left");
}

/// Starts a long mapping run, signals it once scans are flowing, and returns the
/// exit status, the seconds from the signal to the exit, and stderr.
fn signalled(signal: &str, out: &Path) -> (Option<i32>, f64, String) {
    let log = short_log();
    let mut args = map_args(&log, out);
    // Metrics at every update make the run slow enough to be caught in the middle.
    args.retain(|a| *a != "0" && *a != "--metrics-every");
    args.extend(["--particles", "60"]);
    signal_after(&args, signal, Duration::from_millis(2500))
}

#[test]
fn ctrl_c_stops_mapping_and_writes_what_was_mapped() {
    for (signal, code) in [("-INT", 130), ("-TERM", 143)] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let (status, latency, e) = signalled(signal, &out);
        assert_eq!(status, Some(code), "{signal}: {e}");
        println!("{signal}: exited {latency:.2} s after the signal");
        assert!(latency < 10.0, "{signal}: {latency} s");
        assert!(e.contains("interrupted"), "{e}");
        let s = summary(&out);
        assert_eq!(s["interrupted"], true);
        let processed = s["scans_processed"].as_u64().unwrap();
        assert!(processed > 0 && processed < s["scans_read"].as_u64().unwrap());
        assert_eq!(s["last_scan"]["index"].as_u64(), Some(processed - 1));
        let files = listing(&out);
        for f in [
            "map.pgm",
            "map.yaml",
            "map.png",
            "trajectory.txt",
            "metrics.csv",
        ] {
            assert!(files.iter().any(|n| n == f), "{f} in {files:?}");
        }
        let poses = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
        assert_eq!(poses.lines().count() as u64, processed);
        assert_eq!(listing(tmp.path()), ["out"], "no staging folder is left");
    }
}

/// Runs `args`, sends `kill SIGNAL` after `after`, and returns the status, the
/// seconds from the signal to the exit, and stderr.
fn signal_after(args: &[&str], signal: &str, after: Duration) -> (Option<i32>, f64, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_emslam"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    let sent = Instant::now();
    assert!(
        Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let status = child.wait().unwrap();
    let latency = sent.elapsed().as_secs_f64();
    let mut text = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut text).unwrap();
    (status.code(), latency, text)
}

#[test]
fn ctrl_c_stops_a_figure_and_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("fig");
    let (status, latency, e) = signal_after(
        &[
            "figure",
            "loop",
            "--runs",
            "4",
            "--out",
            out.to_str().unwrap(),
        ],
        "-INT",
        Duration::from_secs(3),
    );
    println!("figure: exited {latency:.2} s after the signal");
    assert_eq!(status, Some(130), "{e}");
    assert!(latency < 10.0, "{latency} s");
    assert!(e.contains("nothing was written"), "{e}");
    assert!(!out.exists(), "{:?}", listing(&out));
    assert!(listing(tmp.path()).is_empty(), "{:?}", listing(tmp.path()));
    // Into a folder that holds an earlier figure: it stays as it was.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("loop.csv"), "earlier\n").unwrap();
    let (status, _, e) = signal_after(
        &[
            "figure",
            "loop",
            "--runs",
            "4",
            "--out",
            out.to_str().unwrap(),
        ],
        "-TERM",
        Duration::from_secs(3),
    );
    assert_eq!(status, Some(143), "{e}");
    assert_eq!(listing(&out), ["loop.csv"]);
    assert_eq!(
        std::fs::read_to_string(out.join("loop.csv")).unwrap(),
        "earlier\n"
    );
    assert_eq!(listing(tmp.path()), ["fig"], "no staging folder is left");
}

#[test]
fn ctrl_c_stops_an_exploration_and_writes_what_was_explored() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("explore");
    let (status, latency, e) = signal_after(
        &[
            "explore",
            "--no-pictures",
            "-q",
            "--out",
            out.to_str().unwrap(),
        ],
        "-INT",
        Duration::from_secs(4),
    );
    println!("explore: exited {latency:.2} s after the signal");
    assert_eq!(status, Some(130), "{e}");
    assert!(latency < 10.0, "{latency} s");
    let s = summary(&out);
    assert_eq!(s["interrupted"], true, "{s}");
    assert_eq!(s["termination"], "interrupted");
    assert!(s["last_scan"].as_u64().is_some());
    for f in ["map.pgm", "map.png", "trajectory.txt", "summary.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert_eq!(
        listing(tmp.path()),
        ["explore"],
        "no staging folder is left"
    );
}

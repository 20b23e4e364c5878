//! `emslam figure`: the figure data (the CSVs), checked against closed forms and
//! against the paper's claims. The pictures are not compared.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::{emslam, stderr, stdout};

/// Runs `emslam figure NAME` into a fresh directory and returns the CSV rows as
/// header → column maps.
fn figure(name: &str, dir: &Path) -> Vec<BTreeMap<String, String>> {
    figure_with(name, dir, &[]).0
}

/// As [`figure`], with more arguments; also returns standard output.
fn figure_with(name: &str, dir: &Path, extra: &[&str]) -> (Vec<BTreeMap<String, String>>, String) {
    let mut args = vec![
        "figure",
        name,
        "--out",
        dir.to_str().unwrap(),
        "--seed",
        "1",
    ];
    args.extend_from_slice(extra);
    let out = emslam(&args);
    assert!(
        out.status.success(),
        "figure {name} failed: {}",
        stderr(&out)
    );
    assert!(dir.join(format!("{name}.png")).is_file());
    (read_rows(&dir.join(format!("{name}.csv"))), stdout(&out))
}

/// A CSV file as header → column maps.
fn read_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {} is not a number", row[key]))
}

#[test]
fn consistency_matches_closed_forms() {
    let dir = tempfile::tempdir().unwrap();
    let rows = figure("consistency", dir.path());
    assert_eq!(rows.len(), 101 * 101);
    let at = |p1: f64, p2: f64| {
        rows.iter()
            .find(|r| (num(r, "p1") - p1).abs() < 1e-9 && (num(r, "p2") - p2).abs() < 1e-9)
            .unwrap()
    };
    // Contradictory particles: certain for the joint entropy, one full bit for the EM.
    let r = at(0.0, 1.0);
    assert_eq!(num(r, "joint_entropy_bits"), 0.0);
    assert!((num(r, "expected_map_entropy_bits") - 1.0).abs() < 1e-9);
    // H(0.1) = H(0.9) = 0.468996 bits; their average is 0.5 → 1 bit.
    let r = at(0.1, 0.9);
    assert!((num(r, "joint_entropy_bits") - 0.468_995_59).abs() < 1e-6);
    assert!((num(r, "expected_map_entropy_bits") - 1.0).abs() < 1e-9);
    for r in &rows {
        let (j, e) = (
            num(r, "joint_entropy_bits"),
            num(r, "expected_map_entropy_bits"),
        );
        // Agreeing particles: both terms equal; otherwise the EM term is larger
        // (concavity of H), never smaller.
        if (num(r, "p1") - num(r, "p2")).abs() < 1e-12 {
            assert!((j - e).abs() < 1e-9, "{r:?}");
        }
        assert!(e >= j - 1e-9, "{r:?}");
    }
}

#[test]
fn limit_converges_to_eq_15() {
    let dir = tempfile::tempdir().unwrap();
    let rows = figure("limit", dir.path());
    let mut cells: Vec<f64> = rows.iter().map(|r| num(r, "cell_size_m")).collect();
    cells.sort_by(|a, b| b.total_cmp(a));
    cells.dedup();
    let rms = |h: f64| {
        let e: Vec<f64> = rows
            .iter()
            .filter(|r| num(r, "cell_size_m") == h)
            .map(|r| num(r, "error_bits"))
            .collect();
        (e.iter().map(|e| e * e).sum::<f64>() / e.len() as f64).sqrt()
    };
    // The error of one case changes sign with the lattice (which cell centres fall
    // inside the disc), so the monotone trend is checked on the RMS over the six
    // (R, σ) cases: it falls at each of the last four refinements (0.04 → 0.0025 m).
    let tail: Vec<f64> = cells[cells.len() - 5..].iter().map(|&h| rms(h)).collect();
    for w in tail.windows(2) {
        assert!(w[1] < w[0], "RMS error does not fall: {tail:?}");
    }
    // At the finest cell (0.0025 m) every case is within 2·10⁻⁵ bits of eq. (15).
    let finest = cells[cells.len() - 1];
    for r in rows.iter().filter(|r| num(r, "cell_size_m") == finest) {
        assert!(num(r, "error_bits").abs() < 2e-5, "{r:?}");
        assert!(num(r, "limit_error_estimate_bits") < 1e-11, "{r:?}");
    }
}

#[test]
fn resolution_mi_is_flat_while_entropy_grows() {
    let dir = tempfile::tempdir().unwrap();
    let rows = figure("resolution", dir.path());
    for insertion in ["beams", "swept"] {
        let of: Vec<_> = rows
            .iter()
            .filter(|r| r["insertion"] == insertion)
            .collect();
        assert_eq!(of.len(), 10);
        // Rows go from coarse to fine cells; H over the bounding rectangle grows at
        // every refinement (roughly fourfold), whatever the insertion.
        for w in of.windows(2) {
            assert!(num(w[0], "cell_size_m") > num(w[1], "cell_size_m"));
            assert!(
                num(w[1], "entropy_bits") > 2.0 * num(w[0], "entropy_bits"),
                "{insertion}: {:?} → {:?}",
                w[0],
                w[1]
            );
        }
    }
    // Property (iii) with the swept-area model: MI stays within ±2 % of its mean for
    // every cell size ≤ 0.1 m (0.08 … 0.0025 m).
    let fine: Vec<f64> = rows
        .iter()
        .filter(|r| r["insertion"] == "swept" && num(r, "cell_size_m") <= 0.1)
        .map(|r| num(r, "mi_bits"))
        .collect();
    let mean = fine.iter().sum::<f64>() / fine.len() as f64;
    for m in &fine {
        assert!(
            (m / mean - 1.0).abs() < 0.02,
            "MI {m} vs mean {mean}: {fine:?}"
        );
    }
    // One traced line per beam updates a fine cell once per crossing beam at most,
    // so its MI falls towards the information of a single free update,
    // 1 − H(0.4) ≈ 0.03 bits: the model, not the measure, breaks property (iii).
    let beams_finest = rows
        .iter()
        .filter(|r| r["insertion"] == "beams")
        .map(|r| num(r, "mi_bits"))
        .next_back()
        .unwrap();
    assert!(beams_finest < 0.1, "{beams_finest}");
}

#[test]
fn alignment_peaks_at_zero_error_and_sharper_for_smaller_sigma() {
    let dir = tempfile::tempdir().unwrap();
    let rows = figure("alignment", dir.path());
    let at = |sigma: f64, axis: &str, error: f64| {
        rows.iter()
            .find(|r| {
                num(r, "sigma_m") == sigma
                    && r["axis"] == axis
                    && (num(r, "error") - error).abs() < 1e-9
            })
            .map(|r| num(r, "mi_mean_bits"))
            .unwrap()
    };
    let sigmas = [0.005, 0.02, 0.05];
    for axis in ["theta_deg", "x_m", "y_m"] {
        for &s in &sigmas {
            let zero = at(s, axis, 0.0);
            for r in rows
                .iter()
                .filter(|r| num(r, "sigma_m") == s && r["axis"] == axis)
            {
                if num(r, "error") != 0.0 {
                    assert!(num(r, "mi_mean_bits") < zero, "{r:?} vs {zero}");
                }
            }
        }
        // Sharper for smaller σ: the drop from the peak at a given error is larger.
        let e = if axis == "theta_deg" { 2.0 } else { 0.1 };
        let drops: Vec<f64> = sigmas
            .iter()
            .map(|&s| at(s, axis, 0.0) - (at(s, axis, e) + at(s, axis, -e)) / 2.0)
            .collect();
        assert!(
            drops[0] > drops[1] && drops[1] > drops[2],
            "{axis}: {drops:?}"
        );
    }
}

/// Realizations and particles of the ensemble tests: few, to keep CI fast; the
/// README's figures use the defaults (20 realizations, 30 particles).
const ENSEMBLE: [&str; 4] = ["--runs", "3", "--particles", "15"];

/// The distance of the true closure, from the summary line "true loop closures at X m".
fn closure_at(summary: &str) -> f64 {
    let line = summary
        .lines()
        .find(|l| l.contains("true loop closures at"))
        .unwrap_or_else(|| panic!("no closure line in {summary}"));
    let x = line.rsplit("at ").next().unwrap().trim_end_matches(" m");
    x.split(',').next().unwrap().trim().parse().unwrap()
}

#[test]
fn loop_emmi_recovers_at_the_closure_while_the_particle_cloud_collapses() {
    let dir = tempfile::tempdir().unwrap();
    let (rows, summary) = figure_with("loop", dir.path(), &ENSEMBLE);
    let c = closure_at(&summary);
    // Two laps of a 188 m loop: the closure ends the first lap.
    assert!((175.0..195.0).contains(&c), "{c}");
    let mean_over = |key: &str, lo: f64, hi: f64| {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| (lo..=hi).contains(&num(r, "distance_m")))
            .map(|r| num(r, key))
            .collect();
        assert!(!v.is_empty());
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (emmi_before, emmi_after) = (
        mean_over("emmi_mean", c - 20.0, c),
        mean_over("emmi_mean", c + 15.0, c + 25.0),
    );
    assert!(
        emmi_after > emmi_before + 0.03,
        "{emmi_before} → {emmi_after}"
    );
    // The second lap is on known ground: EMMI stays up.
    let emmi_end = mean_over("emmi_mean", c + 100.0, c + 150.0);
    assert!(emmi_end > emmi_before + 0.03, "{emmi_before} → {emmi_end}");
    let (area_before, area_after) = (
        mean_over("particle_area_mean", c - 20.0, c),
        mean_over("particle_area_mean", c + 15.0, c + 25.0),
    );
    assert!(
        area_after < 0.2 * area_before,
        "{area_before} → {area_after}"
    );
    for r in &rows {
        for key in [
            "emmi_std",
            "n_eff_std",
            "particle_area_std",
            "joint_entropy_std",
        ] {
            assert!(num(r, key) >= 0.0);
        }
        assert!((0.0..=1.0).contains(&num(r, "emmi_mean")));
        // The bands stay inside each quantity's range: N_eff within the 15
        // particles, the particle area and EMMI at or above zero, EMMI at most one
        // bit; and they hold the mean.
        assert!(num(r, "n_eff_p97_5") <= 15.0 + 1e-9, "{r:?}");
        assert!(num(r, "n_eff_p2_5") >= 1.0 - 1e-9, "{r:?}");
        assert!(num(r, "particle_area_p2_5") >= 0.0, "{r:?}");
        assert!(
            num(r, "emmi_p2_5") >= 0.0 && num(r, "emmi_p97_5") <= 1.0,
            "{r:?}"
        );
        for m in ["emmi", "joint_entropy", "n_eff", "particle_area"] {
            let (lo, mean, hi) = (
                num(r, &format!("{m}_p2_5")),
                num(r, &format!("{m}_mean")),
                num(r, &format!("{m}_p97_5")),
            );
            assert!(
                lo <= mean + 1e-9 && mean <= hi + 1e-9,
                "{m}: {lo} {mean} {hi}"
            );
        }
    }
    // Every realization's updates, and the four EM snapshots of the first.
    let runs = read_rows(&dir.path().join("loop_runs.csv"));
    let seeds: std::collections::BTreeSet<String> =
        runs.iter().map(|r| r["seed"].clone()).collect();
    assert_eq!(seeds.len(), 3);
    for k in 1..=4 {
        assert!(dir.path().join(format!("loop_em_{k}.png")).is_file());
    }
}

#[test]
fn detection_scores_every_detector_against_the_true_closures() {
    let dir = tempfile::tempdir().unwrap();
    let (rows, _) = figure_with("detection", dir.path(), &ENSEMBLE);
    let default = |name: &str| {
        rows.iter()
            .find(|r| r["detector"] == name && r["default"] == "1")
            .unwrap_or_else(|| panic!("no default row for {name}"))
    };
    for name in ["emmi", "local_emmi", "n_eff", "particle_area"] {
        let r = default(name);
        assert_eq!(num(r, "closures"), 3.0, "one closure per realization");
        let rate = num(r, "detection_rate");
        assert!((0.0..=1.0).contains(&rate));
        assert_eq!(num(r, "detected") / 3.0, rate);
    }
    // The closure is there to be seen: EMMI's rise and the cloud's collapse find it.
    assert!(num(default("emmi"), "detection_rate") >= 2.0 / 3.0);
    assert!(num(default("particle_area"), "detection_rate") >= 2.0 / 3.0);
    // Every default detection is listed with its verdict, and the counts agree.
    let events = read_rows(&dir.path().join("detection_events.csv"));
    for name in ["emmi", "local_emmi", "n_eff", "particle_area"] {
        let count = |verdict: &str| {
            events
                .iter()
                .filter(|e| e["detector"] == name && e["verdict"] == verdict)
                .count() as f64
        };
        let r = default(name);
        assert_eq!(count("detects"), num(r, "detected"));
        assert_eq!(count("false_alarm"), num(r, "false_alarms"));
        assert_eq!(count("repeat"), num(r, "repeats"));
    }
    // A higher threshold never raises the false alarms of a fall detector by much
    // more than noise: the sweep is monotone at its ends.
    let swept = |name: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r["detector"] == name && r["default"] == "0")
            .map(|r| num(r, "false_alarms"))
            .collect()
    };
    for name in ["emmi", "local_emmi", "n_eff", "particle_area"] {
        let fa = swept(name);
        assert!(fa.first() >= fa.last(), "{name}: {fa:?}");
    }
    // The operating curves as drawn: every swept threshold once, in order of
    // false-alarm rate, so the line never doubles back.
    let curves = read_rows(&dir.path().join("detection_curves.csv"));
    for name in ["emmi", "local_emmi", "n_eff", "particle_area"] {
        let curve: Vec<&BTreeMap<String, String>> =
            curves.iter().filter(|r| r["detector"] == name).collect();
        assert_eq!(curve.len(), swept(name).len(), "{name}");
        for w in curve.windows(2) {
            let (a, b) = (
                num(w[0], "false_alarms_per_100m"),
                num(w[1], "false_alarms_per_100m"),
            );
            assert!(a <= b, "{name}: {a} then {b}");
        }
    }
}

#[test]
fn ensembles_do_not_depend_on_the_thread_count() {
    let run = |threads: &str| {
        let dir = tempfile::tempdir().unwrap();
        let out = emslam(&[
            "--threads",
            threads,
            "figure",
            "detection",
            "--out",
            dir.path().to_str().unwrap(),
            "--runs",
            "2",
            "--particles",
            "8",
            "--duration",
            "60",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        ["detection.csv", "detection_events.csv", "detection.png"]
            .map(|f| std::fs::read(dir.path().join(f)).unwrap())
    };
    assert!(run("1") == run("2"));
}

#[test]
fn ensembles_refuse_bad_parameters() {
    for extra in [
        &["--runs", "0"][..],
        &["--particles", "0"][..],
        &["--relations", "x.txt"][..],
        &["--log", "/nonexistent/log.clf"][..],
        &["--config", "/nonexistent/filter.toml"][..],
    ] {
        let dir = tempfile::tempdir().unwrap();
        let mut args = vec!["figure", "loop", "--out", dir.path().to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = emslam(&args);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {}", stderr(&out));
        assert!(!dir.path().join("loop.csv").exists());
    }
    // Flags a figure would ignore are refused before it runs.
    let dir = tempfile::tempdir().unwrap();
    let out = emslam(&[
        "figure",
        "limit",
        "--runs",
        "3",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--runs does not apply to `figure limit`"),
        "{}",
        stderr(&out)
    );
    assert!(!dir.path().join("limit.csv").exists());
}

#[test]
fn loop_runs_on_a_log_with_only_the_filter_seed_changing() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("short.clf");
    let out = emslam(&[
        "simulate",
        "loop",
        "--out",
        log.to_str().unwrap(),
        "--duration",
        "40",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let fig = dir.path().join("fig");
    let (rows, summary) = figure_with(
        "loop",
        &fig,
        &[
            "--log",
            log.to_str().unwrap(),
            "--runs",
            "2",
            "--particles",
            "8",
        ],
    );
    assert!(summary.contains("2 realizations on short.clf"), "{summary}");
    // No relations: no closure to mark, snapshots at the quarters of the run.
    assert!(summary.contains("no closure"), "{summary}");
    assert!(rows.len() > 20);
    let runs = read_rows(&fig.join("loop_runs.csv"));
    let seeds: std::collections::BTreeSet<String> =
        runs.iter().map(|r| r["seed"].clone()).collect();
    assert_eq!(seeds.len(), 2);
    // The same data for both seeds: the same scans trigger the first updates.
    assert_eq!(runs[0]["scan"], "0");
    for k in 1..=4 {
        assert!(fig.join(format!("loop_em_{k}.png")).is_file());
    }
}

//! The real logs: accuracy against the ground-truth relations, and determinism
//! across thread counts. Skipped, with a message, where the data is absent.

use crate::common::{data_file, emslam, stderr, stdout};

/// `emslam [global…] map LOG --quiet --out OUT [map_args…]`.
fn map(log: &std::path::Path, out: &std::path::Path, global: &[&str]) {
    map_with(log, out, global, &[]);
}

fn map_with(log: &std::path::Path, out: &std::path::Path, global: &[&str], map_args: &[&str]) {
    let mut args: Vec<&str> = global.to_vec();
    args.extend([
        "map",
        log.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    args.extend(map_args);
    let o = emslam(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// (translational mean m, rotational mean deg) from `emslam eval --json`.
fn eval(traj: &std::path::Path, rel: &std::path::Path) -> (f64, f64) {
    let o = emslam(&[
        "eval",
        "--json",
        traj.to_str().unwrap(),
        rel.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["matched"], v["total"]);
    (
        v["translation_m"]["mean"].as_f64().unwrap(),
        v["rotation_deg"]["mean"].as_f64().unwrap(),
    )
}

#[test]
fn intel_is_accurate_and_identical_for_one_and_two_threads() {
    let (Some(log), Some(rel)) = (
        data_file("intel/intel.clf.bz2"),
        data_file("intel/intel.relations"),
    ) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("t1"), tmp.path().join("t2"));
    map(&log, &one, &["--threads", "1"]);
    map(&log, &two, &["--threads", "2"]);
    for f in ["trajectory.txt", "map.pgm", "map.yaml", "map.png"] {
        let a = std::fs::read(one.join(f)).unwrap();
        let b = std::fs::read(two.join(f)).unwrap();
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    let scans = std::fs::read_to_string(one.join("trajectory.txt"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(scans, 13631, "one pose per FLASER message");
    let (trans, rot) = eval(&one.join("trajectory.txt"), &rel);
    println!("intel: {trans:.4} m, {rot:.3} deg");
    // Measured 0.0254 m, 0.442 deg. GMapping (30 particles): 0.046–0.048 m, 1.93
    // deg; Cartographer 0.023 m.
    assert!(
        trans < 0.030 && rot < 0.55,
        "intel error {trans} m {rot} deg"
    );
    assert_sound(&one);
}

/// The run raised no warning about itself (summary.json's health).
fn assert_sound(out: &std::path::Path) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let warnings = summary["health"]["warnings"].as_array().unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// Maps `log` with the defaults and checks its error against `relations`.
fn maps_within(log: &str, relations: &str, max_trans: f64, max_rot: f64) {
    let (Some(log), Some(rel)) = (data_file(log), data_file(relations)) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    map_with(&log, tmp.path(), &[], &["--metrics-every", "0"]);
    let (trans, rot) = eval(&tmp.path().join("trajectory.txt"), &rel);
    println!("{}: {trans:.4} m, {rot:.3} deg", log.display());
    assert!(
        trans < max_trans && rot < max_rot,
        "{}: error {trans} m {rot} deg",
        log.display()
    );
    assert_sound(tmp.path());
}

/// fr079's wheel odometry reverses and slips between updates (the map bent by
/// 45° before the laser odometry). Measured 0.0365 m, 0.551 deg (seeds 2, 3:
/// 0.0360, 0.0368 m); GMapping every scan 0.041 m, Cartographer 0.045 m.
#[test]
fn fr079_is_accurate() {
    maps_within("fr079/fr079.clf.bz2", "fr079/fr079.relations", 0.045, 0.65);
}

/// One scan per metre with perturbed odometry (was 19.66 m). Measured 0.0555 m,
/// 0.529 deg; GMapping 0.064 m.
#[test]
fn fhw_is_accurate() {
    maps_within(
        "radish/fhw-perturbed.clf.gz",
        "radish/fhw-perturbed.relations",
        0.07,
        0.65,
    );
}

/// A long straight castle that came out L-shaped (14.16 m). Measured 0.0287 m,
/// 0.352 deg; GMapping 0.027 m.
#[test]
fn belgioioso_is_accurate() {
    maps_within(
        "radish/belgioioso-perturbed.clf.gz",
        "radish/belgioioso-perturbed.relations",
        0.04,
        0.45,
    );
}

#[test]
fn aces_is_accurate() {
    let (Some(log), Some(rel)) = (
        data_file("aces/aces.clf.bz2"),
        data_file("aces/aces.relations"),
    ) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    map(&log, tmp.path(), &[]);
    let (trans, rot) = eval(&tmp.path().join("trajectory.txt"), &rel);
    println!("aces: {trans:.4} m, {rot:.3} deg");
    // Measured 0.0503 m, 0.380 deg. GMapping (30 particles): 0.055–0.060 m,
    // 1.08–1.11 deg; Cartographer 0.038 m.
    assert!(
        trans < 0.058 && rot < 0.45,
        "aces error {trans} m {rot} deg"
    );
    assert_sound(tmp.path());
    closures_are_detected_at_the_revisits(tmp.path(), &rel);
}

/// The revisits of a relations file: the later time of each relation spanning at
/// least 120 s, grouped into returns 30 s apart (as `emslam figure detection`).
fn revisits(relations: &std::path::Path) -> Vec<f64> {
    let mut later: Vec<f64> = std::fs::read_to_string(relations)
        .unwrap()
        .lines()
        .filter_map(|l| {
            let f: Vec<f64> = l
                .split_whitespace()
                .take(2)
                .filter_map(|x| x.parse().ok())
                .collect();
            (f.len() == 2 && (f[1] - f[0]).abs() >= 120.0).then(|| f[0].max(f[1]))
        })
        .collect();
    later.sort_by(f64::total_cmp);
    let mut events: Vec<f64> = Vec::new();
    for (i, &t) in later.iter().enumerate() {
        if i == 0 || t - later[i - 1] > 30.0 {
            events.push(t);
        }
    }
    events
}

/// `emslam map` marks loop closures (summary.json) near the log's revisits: on aces
/// the particle-area detector finds 4 of the 5 revisits (within 30 s before to 100 s
/// after; the last, at 1 329 s, closes with the particles already together), and
/// EMMI's detector fires at least once near one.
fn closures_are_detected_at_the_revisits(out: &std::path::Path, relations: &std::path::Path) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let detected = &summary["uncertainty"]["loop_closures_detected"];
    let times = |name: &str| -> Vec<f64> {
        detected[name]
            .as_array()
            .unwrap_or_else(|| panic!("no {name} detections in {detected}"))
            .iter()
            .map(|d| d["timestamp"].as_f64().unwrap())
            .collect()
    };
    let events = revisits(relations);
    assert_eq!(events.len(), 5, "{events:?}");
    let found = |name: &str| {
        let t = times(name);
        events
            .iter()
            .filter(|&&e| t.iter().any(|&d| (e - 30.0..=e + 100.0).contains(&d)))
            .count()
    };
    let (area, emmi) = (found("particle_area"), found("emmi"));
    println!("aces revisits detected: particle area {area}/5, EMMI {emmi}/5");
    assert!(area >= 4);
    assert!(emmi >= 1);
    // The CSV carries the same detections.
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "closure_particle_area")
        .unwrap();
    let flagged = csv
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(col) == Some("1"))
        .count();
    assert_eq!(flagged, times("particle_area").len());
}

/// The per-update measures `emslam map` uses (the streamed expected map of
/// [`emslam_slam::uncertainty::Measurer`]) equal the dense textbook loop on a real
/// log: every update of the first part of intel is measured, and every 25th is
/// checked against [`emslam_core::expected::expected_map_dense`] and the stateless
/// [`emslam_slam::uncertainty::measure`], to 1e-9 relative (it is near 1e-14).
#[test]
fn per_update_measures_equal_the_dense_expected_map_on_intel() {
    use emslam_core::OccupancyGrid;
    use emslam_core::expected::expected_map_dense;
    use emslam_core::information::EntropyRegion;
    use emslam_io::carmen::{ReadOptions, read_log};
    use emslam_slam::uncertainty::{Measurer, UncertaintyConfig, measure};
    use emslam_slam::{MappingSession, RbpfConfig};

    let Some(log) = data_file("intel/intel.clf.bz2") else {
        return;
    };
    let options = ReadOptions {
        keep_file_order: true,
        ..ReadOptions::default()
    };
    let log = read_log(&log, &options).unwrap();
    let mut session = MappingSession::new(RbpfConfig::default()).unwrap();
    let mut measurer = Measurer::new(UncertaintyConfig::default()).unwrap();
    let (mut updates, mut checked, mut worst) = (0usize, 0, 0.0f64);
    let relative = |a: f64, b: f64| ((a - b) / b).abs();
    for laser in &log.lasers {
        let report = session.process(laser.odom_from_robot, laser.robot_from_laser, &laser.scan);
        if report.update.is_none() {
            continue;
        }
        updates += 1;
        let m = measurer.measure(session.filter()).unwrap();
        if !updates.is_multiple_of(25) {
            continue;
        }
        let particles = session.filter().particles();
        let grids: Vec<&OccupancyGrid> = particles.iter().map(|p| &p.grid).collect();
        let raw: Vec<f64> = particles.iter().map(|p| p.log_weight.exp()).collect();
        let dense = expected_map_dense(&grids, &raw)
            .unwrap()
            .information(EntropyRegion::AllocatedTiles);
        assert_eq!(
            m.em_observed_cells, dense.observed_cells,
            "update {updates}"
        );
        let stateless = measure(session.filter(), &UncertaintyConfig::default()).unwrap();
        for (a, b) in [
            (m.emi_bits, dense.information_bits),
            (m.emmi, dense.mean_information),
            (m.emi_bits, stateless.emi_bits),
            (m.joint_map_term_nats, stateless.joint_map_term_nats),
            (m.joint_entropy_nats, stateless.joint_entropy_nats),
        ] {
            worst = worst.max(relative(a, b));
        }
        assert_eq!(m.n_eff, stateless.n_eff);
        assert_eq!(m.path_entropy_nats, stateless.path_entropy_nats);
        checked += 1;
        if updates >= 500 {
            break;
        }
    }
    println!("{checked} updates checked, largest relative difference {worst:e}");
    assert!(checked >= 20);
    assert!(worst <= 1e-9, "{worst:e}");
}

//! Whole runs: determinism, separate noise streams, frames, drift, loop closures.

use emslam_core::{OdometryNoise, Pose2};
use emslam_sim::run::build_world;
use emslam_sim::{Scenario, simulate, simulate_scan};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// A shorter `loop`: one lap, for tests that need a run but not two laps of it.
fn one_lap() -> Scenario {
    let mut s = Scenario::builtin("loop").unwrap();
    s.path.laps = 1;
    s
}

#[test]
fn same_seed_same_run_different_seed_different_noise() {
    let mut s = one_lap();
    s.duration_s = 60.0;
    let a = simulate(&s).unwrap();
    let b = simulate(&s).unwrap();
    assert_eq!(a, b);
    s.seed += 1;
    let c = simulate(&s).unwrap();
    assert_eq!(a.steps.len(), c.steps.len());
    // The truth does not depend on the seed; both kinds of noise do.
    for (x, y) in a.steps.iter().zip(&c.steps) {
        assert_eq!(x.world_from_robot, y.world_from_robot);
        assert_eq!(x.timestamp, y.timestamp);
    }
    assert!(
        a.steps
            .iter()
            .zip(&c.steps)
            .any(|(x, y)| x.scan.ranges != y.scan.ranges)
    );
    assert!(
        a.steps
            .iter()
            .zip(&c.steps)
            .skip(1)
            .all(|(x, y)| x.odom_from_robot != y.odom_from_robot)
    );
}

#[test]
fn laser_and_odometry_noise_are_separate_streams() {
    let mut s = one_lap();
    s.duration_s = 60.0;
    let base = simulate(&s).unwrap();

    // No laser noise: the odometry is unchanged.
    let mut quiet_laser = s.clone();
    quiet_laser.laser.range_sigma = 0.0;
    let r = simulate(&quiet_laser).unwrap();
    for (x, y) in base.steps.iter().zip(&r.steps) {
        assert_eq!(x.odom_from_robot, y.odom_from_robot);
    }
    assert!(
        base.steps
            .iter()
            .zip(&r.steps)
            .any(|(x, y)| x.scan != y.scan)
    );

    // No odometry noise: the scans are unchanged, and odometry is the truth.
    let mut quiet_odometry = s.clone();
    quiet_odometry.odometry = OdometryNoise::NONE;
    let r = simulate(&quiet_odometry).unwrap();
    for (x, y) in base.steps.iter().zip(&r.steps) {
        assert_eq!(x.scan, y.scan);
        assert!(
            y.world_from_robot
                .between(&y.odom_from_robot)
                .translation_norm()
                < 1e-9
        );
    }

    // More beams: the odometry is unchanged.
    let mut more_beams = s.clone();
    more_beams.laser.beams = 361;
    let r = simulate(&more_beams).unwrap();
    for (x, y) in base.steps.iter().zip(&r.steps) {
        assert_eq!(x.odom_from_robot, y.odom_from_robot);
    }
}

/// Each scan is taken from `world_from_robot * robot_from_laser`, at the scan rate.
#[test]
fn scans_come_from_the_laser_pose() {
    let mut s = one_lap();
    s.duration_s = 20.0;
    s.laser.range_sigma = 0.0;
    s.laser.offset = Pose2::new(0.3, -0.1, 0.2);
    let world = build_world(&s.world).unwrap();
    let run = simulate(&s).unwrap();
    assert_eq!(run.steps.len(), 101);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    for (k, step) in run.steps.iter().enumerate() {
        assert_eq!(step.robot_from_laser, s.laser.offset);
        assert!((step.timestamp - k as f64 * 0.2).abs() < 1e-9);
        let world_from_laser = step.world_from_robot * step.robot_from_laser;
        assert_eq!(
            step.scan,
            simulate_scan(&world, world_from_laser, &s.laser, &mut rng)
        );
    }
    assert_eq!(run.steps[0].odom_from_robot, run.steps[0].world_from_robot);
}

/// With the built-in noise the odometry has drifted at least a metre by the time
/// the first lap of `loop` closes; GMapping's defaults drift far more.
#[test]
fn odometry_drifts_over_the_first_lap_of_loop() {
    let scenario = Scenario::builtin("loop").unwrap();
    let run = simulate(&scenario).unwrap();
    let closures = run.loop_closures(50.0, 1.0);
    let lap_end = closures.events[0].step;
    let drift = run.odometry_drift();
    println!(
        "loop, seed {}: odometry drift {:.2} m at the end of lap 1 (step {lap_end}, {:.1} m), \
         max {:.2} m over two laps",
        scenario.seed,
        drift[lap_end],
        closures.distance_travelled_m[lap_end],
        drift.iter().copied().fold(0.0, f64::max)
    );
    assert!(drift[lap_end] >= 1.0, "drift {} m", drift[lap_end]);

    // Over several seeds the drift at lap end is typically metres, not centimetres.
    let mut at_lap_end: Vec<f64> = (1..=8)
        .map(|seed| {
            let mut s = one_lap();
            s.seed = seed;
            *simulate(&s).unwrap().odometry_drift().last().unwrap()
        })
        .collect();
    at_lap_end.sort_by(f64::total_cmp);
    println!("loop, seeds 1..=8: drift at the end of lap 1, sorted: {at_lap_end:.2?}");
    assert!(at_lap_end[4] >= 1.0, "median {}", at_lap_end[4]);

    let mut gmapping = one_lap();
    gmapping.odometry = OdometryNoise::default();
    let d = *simulate(&gmapping)
        .unwrap()
        .odometry_drift()
        .last()
        .unwrap();
    println!("loop, GMapping's default odometry noise: drift {d:.1} m at the end of lap 1");
}

/// The ground-truth loop closure of `loop` is the return to the start after one
/// lap; the second lap is one long revisit, not a string of new events.
#[test]
fn loop_closes_once_after_the_first_lap() {
    let run = simulate(&Scenario::builtin("loop").unwrap()).unwrap();
    let lc = run.loop_closures(50.0, 1.0);
    assert_eq!(lc.distance_travelled_m.len(), run.steps.len());
    assert!(lc.distance_travelled_m.windows(2).all(|w| w[1] >= w[0]));
    assert_eq!(lc.events.len(), 1, "{:?}", lc.events);
    let e = lc.events[0];
    println!(
        "loop: true loop closure at step {} ({} m)",
        e.step, lc.distance_travelled_m[e.step]
    );
    assert!(e.revisited_step < 10, "{e:?}");
    assert!((e.travelled_between_m - 188.0).abs() < 4.0, "{e:?}");
    let p = run.steps[e.step].world_from_robot;
    let q = run.steps[e.revisited_step].world_from_robot;
    assert!(p.between(&q).translation_norm() <= 1.0);
}

/// Going into a room and straight back out is a revisit only when the detour is
/// longer than the minimum separation.
#[test]
fn loop_closures_respect_the_minimum_separation() {
    let run = simulate(&Scenario::builtin("rooms").unwrap()).unwrap();
    // Each room visit is a 6–7 m out-and-back: with 5 m it counts, with 20 m only
    // the walk back along the corridor at the end does.
    let short = run.loop_closures(5.0, 0.5);
    let long = run.loop_closures(20.0, 0.5);
    assert!(short.events.len() >= 7, "{:?}", short.events);
    assert!(!long.events.is_empty() && long.events.len() < short.events.len());
    for e in &long.events {
        assert!(e.travelled_between_m >= 20.0);
    }
    assert!(run.loop_closures(1e6, 0.5).events.is_empty());
}

/// A scenario whose world is an image file runs end to end.
#[test]
fn image_world_scenario_runs() {
    let dir = std::env::temp_dir().join(format!("emslam-sim-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A 10 m × 6 m room of 0.1 m pixels with a one-pixel dark border.
    let (w, h) = (100, 60);
    let px: Vec<u8> = (0..w * h)
        .map(|i| {
            let (col, row) = (i % w, i / w);
            if col == 0 || row == 0 || col == w - 1 || row == h - 1 {
                0
            } else {
                254
            }
        })
        .collect();
    {
        let f = std::io::BufWriter::new(std::fs::File::create(dir.join("room.png")).unwrap());
        let mut enc = png::Encoder::new(f, w as u32, h as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(&px).unwrap();
    }
    let toml = "seed = 3\nduration_s = 30.0\n\
        [world]\nkind = \"image\"\npath = \"room.png\"\nresolution = 0.1\norigin = [0.0, 0.0]\n\
        [laser]\nrange_sigma = 0.0\n\
        [path]\nwaypoints = [[2.0, 3.0], [8.0, 3.0]]\n";
    std::fs::write(dir.join("room.toml"), toml).unwrap();
    let s = Scenario::from_toml_file(&dir.join("room.toml")).unwrap();
    let run = simulate(&s).unwrap();
    assert!(run.completed);
    // At the start, facing +x from (2, 3): the wall straight ahead is at x = 9.9.
    let ahead = run.steps[0].scan.ranges[90];
    assert!((ahead as f64 - 7.9).abs() < 1e-5, "{ahead}");
    std::fs::remove_dir_all(&dir).unwrap();
}

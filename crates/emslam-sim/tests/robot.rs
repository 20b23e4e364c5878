//! The robot on the built-in paths: it finishes them, and never touches a wall.

use emslam_sim::{BUILTIN_WORLDS, Scenario, SimulatedRun, World, builtin, simulate};

/// Smallest distance from the true pose to any wall, and whether every move
/// between consecutive samples is free of walls.
fn clearance(world: &World, run: &SimulatedRun) -> (f64, bool) {
    let xy: Vec<[f64; 2]> = run
        .steps
        .iter()
        .map(|s| [s.world_from_robot.x, s.world_from_robot.y])
        .collect();
    let min = xy
        .iter()
        .map(|p| world.distance_to_nearest(*p))
        .fold(f64::INFINITY, f64::min);
    let clear = xy.windows(2).all(|w| world.segment_is_clear(w[0], w[1]));
    (min, clear)
}

/// Two laps of `loop`: the robot finishes, travels two laps' worth, ends where it
/// began, and keeps more than its radius (0.2 m) from every wall throughout.
#[test]
fn loop_two_laps_inside_the_corridors() {
    let scenario = Scenario::builtin("loop").unwrap();
    let world = builtin("loop").unwrap();
    let run = simulate(&scenario).unwrap();
    assert!(
        run.completed,
        "the robot did not finish within {} s",
        scenario.duration_s
    );
    let travelled = *run.distance_travelled().last().unwrap();
    // The centreline is 188 m a lap; rounded corners shorten it a little.
    assert!(
        (travelled - 2.0 * 188.0).abs() < 6.0,
        "travelled {travelled} m"
    );
    let (first, last) = (
        run.steps[0].world_from_robot,
        run.steps.last().unwrap().world_from_robot,
    );
    assert!(
        first.between(&last).translation_norm() < 0.1,
        "{first:?} → {last:?}"
    );

    let (min, clear) = clearance(&world, &run);
    let radius = scenario.robot.radius_m;
    println!("loop: closest approach to a wall {min:.3} m (robot radius {radius} m)");
    assert!(min > radius, "came within {min} m of a wall");
    assert!(clear, "a move between two scans crossed a wall");
    // Inside the corridor ring (or the lobby off it): never in the block, never
    // outside the building.
    for s in &run.steps {
        let (x, y) = (s.world_from_robot.x, s.world_from_robot.y);
        assert!(x.abs() < 30.0 && y.abs() < 20.0, "outside at ({x}, {y})");
        assert!(
            x.abs() > 27.0 || y.abs() > 17.0,
            "inside the block at ({x}, {y})"
        );
    }
}

/// Every built-in scenario finishes its path without touching a wall.
#[test]
fn every_builtin_path_is_collision_free() {
    for name in BUILTIN_WORLDS {
        let scenario = Scenario::builtin(name).unwrap();
        let world = builtin(name).unwrap();
        let run = simulate(&scenario).unwrap();
        assert!(run.completed, "{name}: did not finish");
        let (min, clear) = clearance(&world, &run);
        assert!(
            min > scenario.robot.radius_m,
            "{name}: came within {min} m of a wall"
        );
        assert!(clear, "{name}: crossed a wall");
    }
}

/// Speeds and turn rates between scans respect the configured limits.
#[test]
fn motion_respects_the_limits() {
    let scenario = Scenario::builtin("rooms").unwrap();
    let run = simulate(&scenario).unwrap();
    let period = 1.0 / scenario.robot.scan_hz;
    for w in run.steps.windows(2) {
        let step = w[0].world_from_robot.between(&w[1].world_from_robot);
        assert!(step.translation_norm() <= scenario.robot.max_speed_mps * period + 1e-9);
        assert!(step.theta.abs() <= scenario.robot.max_angular_speed_rps * period + 1e-9);
        assert!((w[1].timestamp - w[0].timestamp - period).abs() < 1e-9);
    }
}

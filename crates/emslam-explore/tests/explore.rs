//! A short exploration in the simulator: the robot keeps clear of the walls, the
//! budget stops it, coverage grows, and the same seed gives the same run.

use emslam_explore::config::{ExploreConfig, Policy};
use emslam_explore::run::{Exploration, Setup, Termination, explore};
use emslam_sim::{Scenario, world::builtin::builtin};
use emslam_slam::RbpfConfig;

fn short(policy: Policy, seed: u64) -> Exploration {
    let sc = Scenario::builtin("branches").unwrap();
    let world = builtin("branches").unwrap();
    let mut filter = RbpfConfig {
        particles: 6,
        seed,
        ..RbpfConfig::default()
    };
    filter.grid.resolution = 0.1;
    let mut explore_config = ExploreConfig::default();
    explore_config.budget.max_distance_m = 30.0;
    let setup = Setup {
        world: &world,
        start: sc.path.start_pose().unwrap(),
        laser: sc.laser.clone(),
        odometry: sc.odometry,
        robot: sc.robot.clone(),
        filter,
        explore: explore_config,
        policy,
        seed,
        keep_maps: 0,
    };
    let mut seen = 0;
    let e = explore(&setup, &mut |d, _| {
        assert_eq!(d.index, seen);
        seen += 1;
        Ok(())
    })
    .unwrap();
    assert_eq!(seen, e.decisions.len());
    e
}

#[test]
fn a_short_exploration_keeps_clear_and_covers_more_and_more() {
    let e = short(Policy::Emi, 2);
    assert_eq!(e.termination, Termination::Distance);
    assert!((30.0..32.0).contains(&e.distance_m()), "{}", e.distance_m());
    let world = builtin("branches").unwrap();
    let radius = Scenario::builtin("branches").unwrap().robot.radius_m;
    for s in &e.steps {
        let p = s.world_from_robot;
        assert!(
            world.distance_to_nearest([p.x, p.y]) >= radius - 0.01,
            "{p:?}"
        );
    }
    assert!(e.coverage.len() >= 2);
    assert!(
        e.coverage
            .windows(2)
            .all(|w| w[1].distance_m >= w[0].distance_m)
    );
    let (first, last) = (
        e.coverage[0].observed_m2,
        e.coverage.last().unwrap().observed_m2,
    );
    assert!(last > first + 50.0, "{first} → {last} m²");
    assert_eq!(e.executed.len(), e.decisions.len());
}

#[test]
fn the_same_seed_gives_the_same_exploration() {
    let (a, b) = (short(Policy::Frontier, 4), short(Policy::Frontier, 4));
    assert_eq!(a.steps, b.steps);
    let c = short(Policy::Frontier, 5);
    assert_ne!(a.steps, c.steps);
}

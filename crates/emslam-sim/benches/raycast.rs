//! Beams per second on the `loop` world: the bucketed caster against brute force.
//!
//! The rays are those a SICK laser casts along the `loop` scenario's two laps (181
//! beams per scan, one scan per 0.2 m), so the figure is the one a simulated run
//! sees. Each measurement is the median of several repetitions on one thread.
//! Run with `cargo bench -p emslam-sim --bench raycast`.
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Instant;

use emslam_sim::robot::{Path, drive};
use emslam_sim::world::builtin::builtin_waypoints;
use emslam_sim::{LaserConfig, Scenario, World, builtin, simulate_scan};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Median beams per second of `cast` over `rays`, from `reps` timed passes.
fn beams_per_second(
    reps: usize,
    rays: &[([f64; 2], [f64; 2])],
    cast: impl Fn([f64; 2], [f64; 2]) -> Option<f64>,
) -> f64 {
    let mut rates: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            let mut sum = 0.0;
            for &(origin, dir) in rays {
                sum += cast(black_box(origin), black_box(dir)).unwrap_or(0.0);
            }
            black_box(sum);
            rays.len() as f64 / start.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    rates[rates.len() / 2]
}

fn main() {
    let scenario = Scenario::builtin("loop").expect("the loop scenario is built in");
    let world = builtin("loop").expect("the loop world is built in");
    let waypoints = builtin_waypoints("loop").expect("the loop path is built in");
    let start = scenario
        .path
        .start_pose()
        .expect("the loop path has waypoints");
    let trajectory = drive(
        Path::new(&waypoints, scenario.path.laps, scenario.path.closed),
        &scenario.robot,
        start,
        scenario.duration_s,
    );
    let laser = &scenario.laser;
    let rays: Vec<([f64; 2], [f64; 2])> = trajectory
        .samples
        .iter()
        .flat_map(|s| {
            let world_from_laser = s.world_from_robot * laser.offset;
            (0..laser.beams).map(move |i| {
                let bearing =
                    world_from_laser.theta + laser.angle_start() + i as f64 * laser.angle_step();
                (
                    [world_from_laser.x, world_from_laser.y],
                    [bearing.cos(), bearing.sin()],
                )
            })
        })
        .collect();
    let max_range = laser.max_range;
    println!(
        "loop world: {} segments, {} circles; {} rays from {} scans, max range {max_range} m",
        world.segments().len(),
        world.circles().len(),
        rays.len(),
        trajectory.samples.len()
    );

    // The two casters must agree before their speeds mean anything.
    let disagreements = rays
        .iter()
        .filter(|(o, d)| world.cast(*o, *d, max_range) != world.cast_brute_force(*o, *d, max_range))
        .count();
    println!("disagreements between bucketed and brute force: {disagreements}");

    let bucketed = beams_per_second(11, &rays, |o, d| world.cast(o, d, max_range));
    println!(
        "bucketed (auto bucket {:.2} m): {:>6.2} M beams/s",
        world.bucket_size(),
        bucketed / 1e6
    );
    let subset: Vec<_> = rays.iter().step_by(10).copied().collect();
    let brute = beams_per_second(5, &subset, |o, d| world.cast_brute_force(o, d, max_range));
    println!(
        "brute force:                  {:>6.2} M beams/s",
        brute / 1e6
    );
    println!("speed-up: {:.1}×", bucketed / brute);

    for cell in [0.5, 1.0, 2.0, 4.0] {
        let w = World::with_bucket_size(
            world.segments().to_vec(),
            world.circles().to_vec(),
            Some(cell),
        )
        .expect("the loop world's geometry is valid");
        let rate = beams_per_second(5, &rays, |o, d| w.cast(o, d, max_range));
        println!(
            "bucket {cell:.1} m:                 {:>6.2} M beams/s",
            rate / 1e6
        );
    }

    // Whole scans, with bearings and noise: what `simulate` pays per scan.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let cfg = LaserConfig::default();
    let poses: Vec<_> = trajectory
        .samples
        .iter()
        .map(|s| s.world_from_robot * laser.offset)
        .collect();
    let mut rates: Vec<f64> = (0..5)
        .map(|_| {
            let start = Instant::now();
            for p in &poses {
                black_box(simulate_scan(&world, *p, &cfg, &mut rng));
            }
            (poses.len() * cfg.beams) as f64 / start.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    println!(
        "simulate_scan (with noise):   {:>6.2} M beams/s",
        rates[2] / 1e6
    );
}

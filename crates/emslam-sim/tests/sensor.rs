//! The simulated laser and odometry.

use std::f64::consts::{PI, TAU};

use emslam_core::{OdometryNoise, Pose2};
use emslam_sim::world::{Segment, World};
use emslam_sim::{LaserConfig, OdometrySimulator, simulate_scan};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

fn full_turn(beams: usize, sigma: f64) -> LaserConfig {
    LaserConfig {
        fov_rad: TAU,
        beams,
        range_sigma: sigma,
        ..LaserConfig::default()
    }
}

/// From the centre of a round room of radius R every beam reads R ± 4σ, whatever
/// the laser's heading.
#[test]
fn circle_centre_reads_the_radius_within_four_sigma() {
    let sigma = 0.01;
    for (seed, radius) in [(1, 1.0), (2, 5.0), (3, 12.5)] {
        let world = World::circle(radius).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for heading in [0.0, 0.7, -2.9] {
            let scan = simulate_scan(
                &world,
                Pose2::new(0.0, 0.0, heading),
                &full_turn(360, sigma),
                &mut rng,
            );
            assert_eq!(scan.ranges.len(), 360);
            for (i, &r) in scan.ranges.iter().enumerate() {
                assert!(
                    (r as f64 - radius).abs() <= 4.0 * sigma,
                    "R = {radius}: beam {i} reads {r}"
                );
            }
            // And the noise is there: not every reading is R.
            assert!(scan.ranges.iter().any(|&r| r as f64 != radius));
        }
    }
}

/// Without noise the reading is exactly R (R is representable in f32).
#[test]
fn circle_centre_reads_exactly_the_radius_without_noise() {
    for radius in [1.0, 5.0, 12.5, 29.75] {
        let world = World::circle(radius).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        for cfg in [
            full_turn(360, 0.0),
            LaserConfig {
                range_sigma: 0.0,
                ..LaserConfig::default()
            },
        ] {
            let scan = simulate_scan(&world, Pose2::new(0.0, 0.0, 1.0), &cfg, &mut rng);
            assert!(
                scan.ranges.iter().all(|&r| r as f64 == radius),
                "R = {radius}: {:?}",
                scan.ranges
            );
        }
    }
}

/// Beams go out at exactly the bearings the scan reports, in the laser's frame.
#[test]
fn beams_go_out_at_the_reported_bearings() {
    // A long wall 2 m ahead of a laser at (1, 1) facing +x.
    let world = World::new(vec![Segment::new([3.0, -100.0], [3.0, 100.0])], vec![]).unwrap();
    let cfg = LaserConfig {
        range_sigma: 0.0,
        max_range: 100.0,
        no_return_value: 100.0,
        ..LaserConfig::default()
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let scan = simulate_scan(&world, Pose2::new(1.0, 1.0, 0.0), &cfg, &mut rng);
    assert_eq!(scan.angle_start, -PI / 2.0);
    assert!((scan.angle_step - PI / 180.0).abs() < 1e-15);
    for (bearing, r) in scan.beams() {
        if bearing.abs() < 1.3 {
            let expected = 2.0 / bearing.cos();
            assert!(
                (r as f64 - expected).abs() < 1e-5 * expected,
                "bearing {bearing}: {r} vs {expected}"
            );
        }
    }
    // Rotating the laser rotates the scan: facing +y, the wall is at bearing −90°.
    let turned = simulate_scan(&world, Pose2::new(1.0, 1.0, PI / 2.0), &cfg, &mut rng);
    assert!(
        (turned.ranges[0] - 2.0).abs() < 1e-6,
        "{}",
        turned.ranges[0]
    );
    assert!(!turned.is_return(turned.ranges[180]));
}

/// A beam that sees nothing reads the no-return value, and readers know it.
#[test]
fn misses_read_the_no_return_value() {
    let world = World::circle(40.0).unwrap();
    let cfg = LaserConfig {
        no_return_value: 81.83,
        ..LaserConfig::default()
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let scan = simulate_scan(&world, Pose2::IDENTITY, &cfg, &mut rng);
    assert!(
        scan.ranges
            .iter()
            .all(|&r| r == 81.83f32 && !scan.is_return(r))
    );
    assert_eq!(scan.no_return_range, 30.0);
}

/// Odometry without noise follows the truth; with noise it drifts, by amounts
/// that grow with the motion.
#[test]
fn odometry_accumulates_noisy_increments() {
    let truth: Vec<Pose2> = (0..200)
        .map(|k| Pose2::new(0.1 * k as f64, 0.0, 0.01 * k as f64))
        .collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let mut exact = OdometrySimulator::new(OdometryNoise::NONE, truth[0], truth[0]);
    let mut noisy = OdometrySimulator::new(OdometryNoise::default(), truth[0], truth[0]);
    let mut max_err: f64 = 0.0;
    for p in &truth[1..] {
        let e = exact.update(*p, &mut rng);
        assert!(
            (e.x - p.x).abs() < 1e-9
                && (e.y - p.y).abs() < 1e-9
                && (e.theta - p.theta).abs() < 1e-9
        );
        let n = noisy.update(*p, &mut rng);
        max_err = max_err.max((n.x - p.x).hypot(n.y - p.y));
    }
    assert!(max_err > 0.1, "{max_err}");
    // Standing still adds no error.
    let before = noisy.odom_from_robot();
    let last = *truth.last().unwrap();
    let after = noisy.update(last, &mut rng);
    assert!(before.between(&after).translation_norm() < 1e-12);
}

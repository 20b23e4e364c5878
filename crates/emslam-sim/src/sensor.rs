//! Simulated sensors: a planar laser range finder and wheel odometry.
//!
//! The laser casts exact beams through a [`World`] and adds Gaussian range noise;
//! the odometry corrupts true motion with [`OdometryNoise`], the very model the
//! particle filter samples from, so a filter run on simulated data faces exactly
//! the error it believes in (or a chosen mismatch, if the scenario sets one).

use std::f64::consts::{PI, TAU};

use emslam_core::{LaserScan, OdometryNoise, Pose2};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::World;

/// A planar laser range finder.
///
/// The default is a SICK LMS in CARMEN's `FLASER` layout: 181 beams over 180°,
/// beam 0 at −π/2 and one beam per degree, 30 m range, σ = 1 cm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserConfig {
    /// Field of view, radians, in `(0, 2π]`. Beams span it symmetrically about the
    /// laser's x axis, ends included, except for a full turn (2π), where the last
    /// beam would repeat the first and the step is `2π / beams` instead.
    pub fov_rad: f64,
    /// Number of beams, 1 to 10 000.
    pub beams: usize,
    /// Farthest range the sensor reports, metres.
    pub max_range: f64,
    /// Standard deviation of the additive Gaussian range noise, metres.
    pub range_sigma: f64,
    /// The reading written when a beam hits nothing within `max_range`, metres;
    /// at least `max_range`. The default is `max_range` itself, CARMEN's and ROS's
    /// convention for a SICK ("a reading at max range is no return"), rather than
    /// a magic value such as the Intel log's 81.83.
    pub no_return_value: f64,
    /// Where the laser sits on the robot: `robot_from_laser`, as `[x, y, θ]`
    /// (metres, metres, radians) in TOML.
    #[serde(with = "pose_as_array")]
    pub offset: Pose2,
}

impl Default for LaserConfig {
    fn default() -> Self {
        LaserConfig {
            fov_rad: PI,
            beams: 181,
            max_range: 30.0,
            range_sigma: 0.01,
            no_return_value: 30.0,
            offset: Pose2::IDENTITY,
        }
    }
}

impl LaserConfig {
    /// Bearing of beam 0 in the laser frame, radians.
    pub fn angle_start(&self) -> f64 {
        -self.fov_rad / 2.0
    }

    /// Angle between consecutive beams, radians: `fov / (beams − 1)`, or
    /// `2π / beams` for a full turn (0 for a single beam).
    pub fn angle_step(&self) -> f64 {
        if self.is_full_turn() {
            TAU / self.beams as f64
        } else if self.beams > 1 {
            self.fov_rad / (self.beams - 1) as f64
        } else {
            0.0
        }
    }

    fn is_full_turn(&self) -> bool {
        (self.fov_rad - TAU).abs() < 1e-9
    }

    /// Checks every field; the error names the field (as `laser.<field>`).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |f: &str, why: String| Err((format!("laser.{f}"), why));
        if !(self.fov_rad.is_finite() && self.fov_rad > 0.0 && self.fov_rad <= TAU + 1e-9) {
            return bad(
                "fov_rad",
                format!("must be in (0, 2π], got {}", self.fov_rad),
            );
        }
        if !(1..=10_000).contains(&self.beams) {
            return bad("beams", format!("must be in 1..=10000, got {}", self.beams));
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0 && self.max_range <= 1000.0) {
            return bad(
                "max_range",
                format!("must be in (0, 1000] m, got {}", self.max_range),
            );
        }
        if !(self.range_sigma.is_finite() && (0.0..=10.0).contains(&self.range_sigma)) {
            return bad(
                "range_sigma",
                format!("must be in [0, 10] m, got {}", self.range_sigma),
            );
        }
        if !(self.no_return_value.is_finite() && self.no_return_value >= self.max_range) {
            return bad(
                "no_return_value",
                format!(
                    "must be finite and at least max_range ({}), got {}",
                    self.max_range, self.no_return_value
                ),
            );
        }
        if !self.offset.is_finite() {
            return bad("offset", "must be finite".into());
        }
        Ok(())
    }
}

/// One simulated sweep of the laser at `world_from_laser`.
///
/// Beam `i` is cast at bearing `angle_start + i·angle_step` exactly (the scan's own
/// [`LaserScan::bearing`]); a hit at true range `r` reads `max(0, r + σ·n)` with `n`
/// standard normal. A beam that hits nothing within `max_range`, or whose noisy
/// reading reaches `max_range`, reads `no_return_value`, and the scan's
/// `no_return_range` is `max_range`, so a reader cannot mistake either for a wall.
/// One normal draw is taken per beam, hit or not, so the noise of beam `i` does
/// not depend on what the other beams saw.
pub fn simulate_scan<R: Rng + ?Sized>(
    world: &World,
    world_from_laser: Pose2,
    cfg: &LaserConfig,
    rng: &mut R,
) -> LaserScan {
    let (angle_start, angle_step) = (cfg.angle_start(), cfg.angle_step());
    let origin = [world_from_laser.x, world_from_laser.y];
    let ranges = (0..cfg.beams)
        .map(|i| {
            // The same expression as `LaserScan::bearing`, so readers see the exact
            // angle each beam was cast at.
            let bearing_in_laser = angle_start + i as f64 * angle_step;
            let (s, c) = (world_from_laser.theta + bearing_in_laser).sin_cos();
            let n: f64 = StandardNormal.sample(rng);
            match world.cast(origin, [c, s], cfg.max_range) {
                Some(r) => {
                    let noisy = (r + cfg.range_sigma * n).max(0.0);
                    if noisy >= cfg.max_range {
                        cfg.no_return_value as f32
                    } else {
                        noisy as f32
                    }
                }
                None => cfg.no_return_value as f32,
            }
        })
        .collect();
    LaserScan {
        angle_start,
        angle_step,
        ranges,
        no_return_range: cfg.max_range,
    }
}

/// Wheel odometry: true motion corrupted increment by increment.
///
/// Each call to [`OdometrySimulator::update`] takes the true pose, forms the true
/// increment in the frame of the previous true pose, draws a noisy increment from
/// [`OdometryNoise::sample`] and composes it onto the odometry pose. The error
/// therefore accumulates as real dead reckoning does, and its size per update is
/// what the filter's motion model assumes for an increment of that size (so the
/// rate at which updates happen matters: the simulator updates once per scan).
#[derive(Clone, Debug)]
pub struct OdometrySimulator {
    noise: OdometryNoise,
    last_world_from_robot: Pose2,
    odom_from_robot: Pose2,
}

impl OdometrySimulator {
    /// Starts at the true pose `world_from_robot` with the odometry reading
    /// `odom_from_robot`.
    pub fn new(noise: OdometryNoise, world_from_robot: Pose2, odom_from_robot: Pose2) -> Self {
        OdometrySimulator {
            noise,
            last_world_from_robot: world_from_robot,
            odom_from_robot,
        }
    }

    /// Moves to the true pose `world_from_robot`; returns the new odometry reading.
    /// Always draws three normals, so the stream stays aligned whatever the motion.
    pub fn update<R: Rng + ?Sized>(&mut self, world_from_robot: Pose2, rng: &mut R) -> Pose2 {
        let true_delta = self.last_world_from_robot.between(&world_from_robot);
        let noisy_delta = self.noise.sample(&true_delta, rng);
        self.odom_from_robot = self.odom_from_robot * noisy_delta;
        self.last_world_from_robot = world_from_robot;
        self.odom_from_robot
    }

    /// The current odometry reading.
    pub fn odom_from_robot(&self) -> Pose2 {
        self.odom_from_robot
    }
}

/// Serde for a [`Pose2`] as `[x, y, θ]`.
pub(crate) mod pose_as_array {
    use emslam_core::Pose2;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(p: &Pose2, s: S) -> Result<S::Ok, S::Error> {
        [p.x, p.y, p.theta].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Pose2, D::Error> {
        let [x, y, theta] = <[f64; 3]>::deserialize(d)?;
        // Built field by field: `Pose2::new` would wrap θ, and validation must see
        // a NaN rather than have it silently wrapped into another NaN.
        Ok(Pose2 { x, y, theta })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn default_layout_is_carmen_flaser() {
        let cfg = LaserConfig::default();
        assert_eq!(cfg.angle_start(), -PI / 2.0);
        assert!((cfg.angle_step() - PI / 180.0).abs() < 1e-15);
        assert!(cfg.validate().is_ok());
    }

    #[test]
    fn full_turn_does_not_repeat_a_beam() {
        let cfg = LaserConfig {
            fov_rad: TAU,
            beams: 360,
            ..LaserConfig::default()
        };
        assert!((cfg.angle_step() - TAU / 360.0).abs() < 1e-15);
    }

    #[test]
    fn nothing_in_range_reads_no_return() {
        let world = World::circle(50.0).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let scan = simulate_scan(&world, Pose2::IDENTITY, &LaserConfig::default(), &mut rng);
        assert!(scan.ranges.iter().all(|&r| r == 30.0 && !scan.is_return(r)));
    }

    #[test]
    fn noiseless_odometry_is_exact() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let start = Pose2::new(1.0, 2.0, 0.3);
        let mut odo = OdometrySimulator::new(OdometryNoise::NONE, start, start);
        let end = Pose2::new(4.0, -1.0, 2.0);
        let reading = odo.update(end, &mut rng);
        assert!((reading.x - end.x).abs() < 1e-12 && (reading.y - end.y).abs() < 1e-12);
        assert!((reading.theta - end.theta).abs() < 1e-12);
    }
}

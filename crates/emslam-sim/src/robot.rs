//! A differential-drive robot that follows a waypoint path.
//!
//! The controller is pure pursuit: steer along the arc through a point a fixed
//! distance ahead on the path. It respects limits on linear and angular speed and
//! acceleration, slows before corners (so it turns where the path does instead of
//! swinging wide), turns in place when the target is behind it, and stops at the
//! end of the path. Motion is integrated exactly (unicycle arcs) at a fixed time
//! step; the robot is sampled at the scan rate. This module knows nothing of walls:
//! the paths of the built-in scenarios are laid along corridor centrelines, and the
//! tests check that the robot never comes within its radius of a wall.

use std::f64::consts::FRAC_PI_2;

use emslam_core::{Pose2, normalize_angle};
use serde::{Deserialize, Serialize};

/// Limits and rates of the simulated robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Top linear speed, m/s.
    pub max_speed_mps: f64,
    /// Top angular speed, rad/s.
    pub max_angular_speed_rps: f64,
    /// Linear acceleration limit, m/s².
    pub max_accel_mps2: f64,
    /// Angular acceleration limit, rad/s².
    pub max_angular_accel_rps2: f64,
    /// Pure-pursuit look-ahead distance along the path, metres.
    pub lookahead_m: f64,
    /// The path is finished when the robot is this close to its last point, metres.
    pub goal_tolerance_m: f64,
    /// Integration step, seconds (rounded down so a whole number of steps fits
    /// between scans).
    pub dt_s: f64,
    /// Scan (and odometry) rate, Hz.
    pub scan_hz: f64,
    /// Radius of the robot's footprint, metres, for clearance checks.
    pub radius_m: f64,
}

impl Default for RobotConfig {
    /// A wheelchair-like robot: 1 m/s, 1 rad/s, gentle accelerations, 5 Hz scans.
    fn default() -> Self {
        RobotConfig {
            max_speed_mps: 1.0,
            max_angular_speed_rps: 1.0,
            max_accel_mps2: 0.5,
            max_angular_accel_rps2: 2.0,
            lookahead_m: 1.0,
            goal_tolerance_m: 0.05,
            dt_s: 0.01,
            scan_hz: 5.0,
            radius_m: 0.2,
        }
    }
}

impl RobotConfig {
    /// Checks every field; the error names the field (as `robot.<field>`).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let checks: [(&str, f64, f64, f64); 9] = [
            ("max_speed_mps", self.max_speed_mps, 0.0, 50.0),
            (
                "max_angular_speed_rps",
                self.max_angular_speed_rps,
                0.0,
                50.0,
            ),
            ("max_accel_mps2", self.max_accel_mps2, 0.0, 100.0),
            (
                "max_angular_accel_rps2",
                self.max_angular_accel_rps2,
                0.0,
                100.0,
            ),
            ("lookahead_m", self.lookahead_m, 0.0, 100.0),
            ("goal_tolerance_m", self.goal_tolerance_m, 0.0, 100.0),
            ("dt_s", self.dt_s, 0.0, 1.0),
            ("scan_hz", self.scan_hz, 0.0, 1000.0),
            ("radius_m", self.radius_m, -1.0, 10.0),
        ];
        for (name, v, lo, hi) in checks {
            // Strictly positive everywhere but the radius, which may be zero.
            let ok = v.is_finite() && v > lo && v <= hi && !(name == "radius_m" && v < 0.0);
            if !ok {
                let lower = if name == "radius_m" { "[0" } else { "(0" };
                return Err((
                    format!("robot.{name}"),
                    format!("must be in {lower}, {hi}], got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// Integration steps between two scans, and the step they imply, seconds.
    pub fn substeps(&self) -> (usize, f64) {
        let period = 1.0 / self.scan_hz;
        let n = ((period / self.dt_s) - 1e-9).ceil().max(1.0) as usize;
        (n, period / n as f64)
    }
}

/// A polyline to follow, parameterised by arc length.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    points: Vec<[f64; 2]>,
    /// Arc length at each point, metres; `cumulative[0] == 0`.
    cumulative: Vec<f64>,
}

impl Path {
    /// The path through `waypoints`, repeated `laps` times.
    ///
    /// Between laps the path returns to the first waypoint; with `closed` it also
    /// returns after the last lap, so a closed path ends where it began. Repeated
    /// consecutive waypoints are dropped. An empty list gives an empty path.
    pub fn new(waypoints: &[[f64; 2]], laps: u32, closed: bool) -> Path {
        let mut points: Vec<[f64; 2]> = Vec::new();
        let laps = laps.max(1);
        for lap in 0..laps {
            points.extend_from_slice(waypoints);
            if (lap + 1 < laps || closed) && !waypoints.is_empty() {
                points.push(waypoints[0]);
            }
        }
        points.dedup();
        let mut cumulative = Vec::with_capacity(points.len());
        let mut acc = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                acc += dist(points[i - 1], *p);
            }
            cumulative.push(acc);
        }
        Path { points, cumulative }
    }

    /// The vertices, world frame, metres.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Total length, metres.
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// The point at arc length `s` (clamped to the path), metres.
    pub fn point_at(&self, s: f64) -> [f64; 2] {
        match self.points.len() {
            0 => [0.0, 0.0],
            1 => self.points[0],
            _ => {
                let s = s.clamp(0.0, self.length());
                let i = self.segment_at(s);
                let (a, b) = (self.points[i], self.points[i + 1]);
                let len = self.cumulative[i + 1] - self.cumulative[i];
                let u = if len > 0.0 {
                    (s - self.cumulative[i]) / len
                } else {
                    0.0
                };
                [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]
            }
        }
    }

    /// Index of the segment holding arc length `s`.
    fn segment_at(&self, s: f64) -> usize {
        let i = self.cumulative.partition_point(|&c| c <= s);
        i.saturating_sub(1).min(self.points.len().saturating_sub(2))
    }

    /// The arc length in `[s_from, s_to]` of the path point nearest to `p`.
    pub fn project(&self, p: [f64; 2], s_from: f64, s_to: f64) -> f64 {
        if self.points.len() < 2 {
            return 0.0;
        }
        let (s_from, s_to) = (s_from.max(0.0), s_to.min(self.length()));
        let mut best = (f64::INFINITY, s_from);
        let mut i = self.segment_at(s_from);
        while i + 1 < self.points.len() && self.cumulative[i] <= s_to {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let (c0, len) = (
                self.cumulative[i],
                self.cumulative[i + 1] - self.cumulative[i],
            );
            let u = if len > 0.0 {
                ((p[0] - a[0]) * (b[0] - a[0]) + (p[1] - a[1]) * (b[1] - a[1])) / (len * len)
            } else {
                0.0
            };
            let s = (c0 + u * len).clamp(s_from.max(c0), s_to.min(c0 + len));
            let d = dist(p, self.point_at(s));
            if d < best.0 {
                best = (d, s);
            }
            i += 1;
        }
        best.1
    }

    /// Turning angle at each interior vertex, radians in `[0, π]` (0 at the ends).
    fn turn_angles(&self) -> Vec<f64> {
        let n = self.points.len();
        (0..n)
            .map(|i| {
                if i == 0 || i + 1 >= n {
                    return 0.0;
                }
                let (a, b, c) = (self.points[i - 1], self.points[i], self.points[i + 1]);
                let h0 = (b[1] - a[1]).atan2(b[0] - a[0]);
                let h1 = (c[1] - b[1]).atan2(c[0] - b[0]);
                normalize_angle(h1 - h0).abs()
            })
            .collect()
    }
}

/// A pose with its time stamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedPose {
    /// Seconds since the start.
    pub t_s: f64,
    /// The true pose of the robot.
    pub world_from_robot: Pose2,
}

/// The robot's true motion, sampled at the scan rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// One sample per scan, from t = 0.
    pub samples: Vec<TimedPose>,
    /// True when the robot reached the end of its path before the time cap.
    pub completed: bool,
}

/// Pure pursuit of a [`Path`] by a differential-drive robot.
#[derive(Clone, Debug)]
pub struct PathFollower {
    path: Path,
    config: RobotConfig,
    turn_angles: Vec<f64>,
    world_from_robot: Pose2,
    speed_mps: f64,
    angular_speed_rps: f64,
    progress_m: f64,
    finished: bool,
}

/// Beyond this heading error the robot stops and turns in place, radians.
const TURN_IN_PLACE: f64 = FRAC_PI_2;

impl PathFollower {
    /// A robot at rest at `world_from_robot`, about to follow `path`.
    pub fn new(path: Path, config: RobotConfig, world_from_robot: Pose2) -> Self {
        let turn_angles = path.turn_angles();
        let finished = path.points().len() < 2;
        PathFollower {
            path,
            config,
            turn_angles,
            world_from_robot,
            speed_mps: 0.0,
            angular_speed_rps: 0.0,
            progress_m: 0.0,
            finished,
        }
    }

    /// The robot's true pose.
    pub fn world_from_robot(&self) -> Pose2 {
        self.world_from_robot
    }

    /// Linear and angular speed, m/s and rad/s.
    pub fn velocity(&self) -> (f64, f64) {
        (self.speed_mps, self.angular_speed_rps)
    }

    /// Arc length of the path already followed, metres.
    pub fn progress_m(&self) -> f64 {
        self.progress_m
    }

    /// True once the robot has reached the end of the path (it then stays put).
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Advances the robot by `dt` seconds.
    pub fn tick(&mut self, dt: f64) {
        if self.finished {
            self.speed_mps = 0.0;
            self.angular_speed_rps = 0.0;
            return;
        }
        let cfg = &self.config;
        let pos = [self.world_from_robot.x, self.world_from_robot.y];
        let lookahead = cfg.lookahead_m;
        let length = self.path.length();
        // Progress only moves forward and only a little per step, so where the path
        // passes the same place twice (laps, rooms entered and left) the robot keeps
        // to the pass it is on.
        let window = lookahead + cfg.max_speed_mps * dt + 0.5;
        self.progress_m = self.progress_m.max(self.path.project(
            pos,
            self.progress_m,
            self.progress_m + window,
        ));
        let remaining = length - self.progress_m;
        let end = self.path.point_at(length);
        let to_end = dist(pos, end);
        if remaining <= lookahead && to_end <= cfg.goal_tolerance_m {
            self.finished = true;
            self.speed_mps = 0.0;
            self.angular_speed_rps = 0.0;
            return;
        }

        let target = self.path.point_at(self.progress_m + lookahead);
        let target_in_robot = self.world_from_robot.inverse().transform_point(target);
        let d_target = target_in_robot[0].hypot(target_in_robot[1]);
        let alpha = target_in_robot[1].atan2(target_in_robot[0]);

        let (mut v_des, mut w_des) = if d_target < 1e-9 {
            (0.0, 0.0)
        } else if alpha.abs() > TURN_IN_PLACE {
            (
                0.0,
                (2.0 * alpha).clamp(-cfg.max_angular_speed_rps, cfg.max_angular_speed_rps),
            )
        } else {
            let curvature = 2.0 * alpha.sin() / d_target;
            let stop_distance = if remaining > lookahead {
                remaining
            } else {
                to_end
            };
            let v = cfg
                .max_speed_mps
                .min((2.0 * cfg.max_accel_mps2 * stop_distance).sqrt())
                .min(self.corner_speed_limit())
                // Slow while the heading is far off, so turning happens in place
                // rather than along a wide arc.
                .min(cfg.max_speed_mps * alpha.cos().max(0.0));
            (v, v * curvature)
        };
        if w_des.abs() > cfg.max_angular_speed_rps {
            // Keep the curvature: slow down rather than swing wide.
            let scale = cfg.max_angular_speed_rps / w_des.abs();
            v_des *= scale;
            w_des *= scale;
        }

        let dv = cfg.max_accel_mps2 * dt;
        let dw = cfg.max_angular_accel_rps2 * dt;
        self.speed_mps += (v_des - self.speed_mps).clamp(-dv, dv);
        self.angular_speed_rps += (w_des - self.angular_speed_rps).clamp(-dw, dw);
        self.world_from_robot = integrate(
            self.world_from_robot,
            self.speed_mps,
            self.angular_speed_rps,
            dt,
        );
    }

    /// Highest speed from which the robot can still slow to a safe speed at each
    /// corner within braking distance ahead, m/s.
    fn corner_speed_limit(&self) -> f64 {
        let cfg = &self.config;
        let a = cfg.max_accel_mps2;
        let horizon = cfg.max_speed_mps * cfg.max_speed_mps / (2.0 * a) + cfg.lookahead_m;
        let first = self
            .path
            .cumulative
            .partition_point(|&c| c <= self.progress_m);
        let mut limit = f64::INFINITY;
        for i in first..self.path.points.len() {
            let d = self.path.cumulative[i] - self.progress_m;
            if d > horizon {
                break;
            }
            let phi = self.turn_angles[i];
            if phi < 1e-6 {
                continue;
            }
            // Pure pursuit rounds a corner of angle φ with radius about
            // L / (2 sin(φ/2)); take it at the speed the angular limit allows there,
            // and stop outright for hairpins.
            let v_corner = if phi > 2.0 {
                0.0
            } else {
                cfg.max_angular_speed_rps * cfg.lookahead_m / (2.0 * (phi / 2.0).sin())
            };
            // The turn begins about half a look-ahead before the vertex.
            let d_brake = (d - 0.5 * cfg.lookahead_m).max(0.0);
            limit = limit.min((v_corner * v_corner + 2.0 * a * d_brake).sqrt());
        }
        limit.max(0.05 * cfg.max_speed_mps)
    }
}

/// Drives `path` from `start`, sampling the true pose at the scan rate from t = 0
/// until the path is finished (one last sample at rest) or `max_duration_s`.
pub fn drive(path: Path, config: &RobotConfig, start: Pose2, max_duration_s: f64) -> Trajectory {
    let (substeps, dt) = config.substeps();
    let period = 1.0 / config.scan_hz;
    let mut robot = PathFollower::new(path, config.clone(), start);
    let mut samples = vec![TimedPose {
        t_s: 0.0,
        world_from_robot: start,
    }];
    let mut k: u64 = 0;
    while !robot.is_finished() {
        let t = (k + 1) as f64 * period;
        if t > max_duration_s {
            break;
        }
        for _ in 0..substeps {
            robot.tick(dt);
        }
        k += 1;
        samples.push(TimedPose {
            t_s: t,
            world_from_robot: robot.world_from_robot(),
        });
    }
    Trajectory {
        samples,
        completed: robot.is_finished(),
    }
}

/// Exact motion along a unicycle arc for `dt` seconds at speeds `v` and `w`.
fn integrate(p: Pose2, v: f64, w: f64, dt: f64) -> Pose2 {
    let dtheta = w * dt;
    let delta_in_robot = if dtheta.abs() < 1e-9 {
        Pose2::new(v * dt, 0.0, dtheta)
    } else {
        let r = v / w;
        Pose2::new(r * dtheta.sin(), r * (1.0 - dtheta.cos()), dtheta)
    };
    p * delta_in_robot
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laps_return_to_the_start() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]];
        let open = Path::new(&sq, 1, false);
        assert_eq!(open.length(), 2.0);
        let closed = Path::new(&sq, 2, true);
        assert!((closed.length() - 2.0 * (2.0 + 2f64.sqrt())).abs() < 1e-12);
        assert_eq!(*closed.points().last().unwrap(), [0.0, 0.0]);
        assert_eq!(closed.point_at(1.5), [1.0, 0.5]);
    }

    #[test]
    fn projection_stays_in_its_window() {
        // Out and back along the same line: the window decides which pass is meant.
        let p = Path::new(&[[0.0, 0.0], [4.0, 0.0], [0.0, 0.0]], 1, false);
        assert!((p.project([1.0, 0.1], 0.0, 2.0) - 1.0).abs() < 1e-12);
        assert!((p.project([1.0, 0.1], 6.0, 8.0) - 7.0).abs() < 1e-12);
    }

    #[test]
    fn follows_a_straight_line_and_stops() {
        let path = Path::new(&[[0.0, 0.0], [10.0, 0.0]], 1, false);
        let traj = drive(path, &RobotConfig::default(), Pose2::IDENTITY, 100.0);
        assert!(traj.completed);
        let last = traj.samples.last().unwrap().world_from_robot;
        assert!(
            (last.x - 10.0).abs() < 0.06 && last.y.abs() < 1e-9,
            "{last:?}"
        );
        // Never faster than allowed.
        for w in traj.samples.windows(2) {
            let step = w[0].world_from_robot.between(&w[1].world_from_robot);
            assert!(step.translation_norm() <= 1.0 * 0.2 + 1e-9);
        }
    }

    #[test]
    fn turns_a_corner_close_to_the_path() {
        let path = Path::new(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]], 1, false);
        let traj = drive(
            path.clone(),
            &RobotConfig::default(),
            Pose2::IDENTITY,
            100.0,
        );
        assert!(traj.completed);
        for s in &traj.samples {
            let p = [s.world_from_robot.x, s.world_from_robot.y];
            let on = path.point_at(path.project(p, 0.0, path.length()));
            assert!(dist(p, on) < 0.4, "{p:?} strays from the path");
        }
    }

    #[test]
    fn turns_in_place_at_a_hairpin() {
        let path = Path::new(&[[0.0, 0.0], [3.0, 0.0], [0.0, 0.0]], 1, false);
        let traj = drive(path, &RobotConfig::default(), Pose2::IDENTITY, 100.0);
        assert!(traj.completed);
        let max_x = traj
            .samples
            .iter()
            .map(|s| s.world_from_robot.x)
            .fold(f64::MIN, f64::max);
        assert!(max_x < 3.3, "overshoots the hairpin to x = {max_x}");
    }

    #[test]
    fn config_validation_names_the_field() {
        let cfg = RobotConfig {
            max_speed_mps: -1.0,
            ..RobotConfig::default()
        };
        assert_eq!(cfg.validate().unwrap_err().0, "robot.max_speed_mps");
        assert!(RobotConfig::default().validate().is_ok());
        let zero_radius = RobotConfig {
            radius_m: 0.0,
            ..RobotConfig::default()
        };
        assert!(zero_radius.validate().is_ok());
    }
}

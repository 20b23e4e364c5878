//! Laser odometry: every scan matched against a local map of the recent scans.
//!
//! Wheel odometry fails in ways no noise model describes: fr079's poses advance
//! while the robot backs up, aces' laser messages carry poses up to 0.25 s stale in
//! fast turns, wheels slip on thresholds. A filter that only looks at a scan every
//! 0.3 m of odometry never sees those errors until they exceed its search. This
//! front end looks at every scan: it matches it against a small local map built from
//! the scans of the last few metres, with a wide search in heading and a coarse,
//! wide-basin stage before the fine one, and integrates the result into a pose in its
//! own frame. The filter takes its motion between updates from here.
//!
//! The local map holds the recent scans only, so a match never aligns to a part of
//! the building seen long ago: what comes out is relative motion, never a loop
//! closure (that is the particles' job, each on its own map). Two local maps are kept,
//! started half a lifetime apart, and the older one is matched; each scan is fused
//! into both, with only its end points and the few cells in front of them, which is
//! all the matcher reads (a fraction of a full ray trace).
//!
//! The match is fused with the wheel odometry's increment as two Gaussians
//! ([`crate::gain`]): where the scan is blind (along a corridor) odometry carries
//! the pose. When the match lies beyond the odometry's gate (squared Mahalanobis
//! distance under the motion model), odometry is taken to have failed for this
//! scan and the match is trusted almost alone.

use emslam_core::grid::cells::LogOdds;
use emslam_core::grid::raycast::trace_line;
use emslam_core::{LaserScan, OccupancyGrid, OdometryNoise, Pose2};

use crate::config::{LaserOdometryConfig, MatcherConfig};
use crate::gain;
use crate::matcher::{PreparedScan, ScanMatcher};

/// One local map and how much motion it has seen.
#[derive(Clone, Debug)]
struct LocalMap {
    grid: OccupancyGrid,
    /// Translation plus `ROTATION_LENGTH` × rotation since the map was started.
    age: f64,
    scans: usize,
    started: bool,
}

/// Metres of "age" one radian of rotation counts for.
const ROTATION_LENGTH: f64 = 1.0;

/// The front end.
#[derive(Clone, Debug)]
pub struct LaserOdometry {
    fine: ScanMatcher,
    coarse: ScanMatcher,
    maps: [LocalMap; 2],
    /// Age at which a local map is restarted.
    lifetime: f64,
    /// Pose of the robot in the laser-odometry frame at the last scan.
    pose: Pose2,
    /// Wheel odometry at the last scan.
    last_odometry: Option<Pose2>,
    /// Pose at the last insertion (scans taken standing still are not fused again).
    last_inserted: Option<Pose2>,
    /// The wheel odometry's noise, the prior a match is fused with.
    noise: OdometryNoise,
    /// Squared Mahalanobis distance beyond which odometry is taken to have failed.
    gate: f64,
}

/// Log-odds a local map adds for an end point and removes for a cell in front of it.
const HIT: LogOdds = 17;
const FREE: LogOdds = -8;

/// How much of the odometry prior is kept for a scan where odometry failed.
const FAILED_PRIOR: f64 = 1e-4;

/// What tracking one scan did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    /// Pose of the robot in the laser-odometry frame.
    pub pose: Pose2,
    /// Whether the scan was matched (else the pose is the odometry prediction).
    pub matched: bool,
    /// Fraction of matched end points that found a wall (0..1).
    pub score_fraction: f64,
    /// Correction the match made to the odometry prediction.
    pub correction: Pose2,
    /// Whether the match was beyond the odometry's gate (odometry failed here).
    pub odometry_failed: bool,
}

impl LaserOdometry {
    /// A front end for grids of `resolution` metres, matching like `matcher` (its
    /// fine stage) and fusing with wheel odometry of `noise`.
    pub fn new(
        config: &LaserOdometryConfig,
        matcher: &MatcherConfig,
        resolution: f64,
        noise: OdometryNoise,
    ) -> Self {
        // The coarse stage: a wide-basin score (three times the fine score's σ,
        // three cells searched), big steps and a wide heading sweep, on a thinned
        // scan. It finds the basin of errors of 0.2–0.5 m and 10–20° that the fine
        // climb alone, started from a failed odometry step, never reaches.
        let coarse_config = MatcherConfig {
            window: 3,
            score_sigma: 3.0 * matcher.score_sigma,
            linear_step: 0.1,
            angular_step: 0.05,
            refinements: 1,
            heading_sweep: 4,
            min_point_spacing: 0.2,
            ..matcher.clone()
        };
        let empty = LocalMap {
            grid: OccupancyGrid::new(resolution),
            age: 0.0,
            scans: 0,
            started: false,
        };
        let mut first = empty.clone();
        first.started = true;
        LaserOdometry {
            fine: ScanMatcher::new(matcher, resolution),
            coarse: ScanMatcher::new(&coarse_config, resolution),
            maps: [first, empty],
            lifetime: config.local_map_length,
            pose: Pose2::IDENTITY,
            last_odometry: None,
            last_inserted: None,
            noise,
            gate: config.gate,
        }
    }

    /// Tracks one scan taken at wheel-odometry pose `odom_from_robot`;
    /// `prepared` is `scan` prepared with the matcher configuration this front end
    /// was built with (the filter prepares it once for both).
    pub fn track(
        &mut self,
        odom_from_robot: Pose2,
        robot_from_laser: &Pose2,
        scan: &LaserScan,
        prepared: &PreparedScan,
    ) -> Track {
        let step = self
            .last_odometry
            .map_or(Pose2::IDENTITY, |o| o.between(&odom_from_robot));
        self.last_odometry = Some(odom_from_robot);
        let predicted = self.pose * step;
        let mut track = Track {
            pose: predicted,
            matched: false,
            score_fraction: 0.0,
            correction: Pose2::IDENTITY,
            odometry_failed: false,
        };
        let reference = if self.maps[0].scans >= self.maps[1].scans {
            0
        } else {
            1
        };
        if self.maps[reference].scans > 0 && prepared.matched_len() > 0 {
            let grid = &self.maps[reference].grid;
            let coarse_scan = PreparedScan::new(scan, self.coarse.config());
            // The fine climb from the prediction, and the coarse stage followed by
            // a fine climb from where it ends, side by side (independent, so the
            // result does not depend on the threads).
            let (from_prediction, from_coarse) = rayon::join(
                || {
                    self.fine
                        .optimize(grid, predicted, robot_from_laser, prepared)
                },
                || {
                    let start = self
                        .coarse
                        .optimize(grid, predicted, robot_from_laser, &coarse_scan)
                        .world_from_robot;
                    (start != predicted)
                        .then(|| self.fine.optimize(grid, start, robot_from_laser, prepared))
                },
            );
            let mut m = from_prediction;
            if let Some(m2) = from_coarse
                && m2.score > m.score
            {
                m = m2;
            }
            track.score_fraction = m.score / prepared.matched_len() as f64;
            if track.score_fraction >= self.fine.config().minimum_score {
                let h =
                    self.fine
                        .information(grid, &m.world_from_robot, robot_from_laser, prepared);
                let prior = gain::prior_information(self.noise.sigmas(&step), self.pose.theta);
                let d = gain::difference(&predicted, &m.world_from_robot);
                let mut c = gain::gain(&h, &prior, &d);
                if gain::quadratic(&prior, &c) > self.gate {
                    c = gain::gain(&h, &gain::scale(&prior, FAILED_PRIOR), &d);
                    track.odometry_failed = true;
                }
                track.pose = gain::offset(&predicted, &c);
                track.matched = true;
                track.correction = predicted.between(&track.pose);
            }
        }
        self.pose = track.pose;
        self.insert(robot_from_laser, scan);
        track
    }

    fn insert(&mut self, robot_from_laser: &Pose2, scan: &LaserScan) {
        let moved = self.last_inserted.map(|p| p.between(&self.pose));
        if let Some(m) = moved
            && m.translation_norm() < 0.01
            && m.theta.abs() < 0.01
        {
            return;
        }
        let age = moved.map_or(0.0, |m| {
            m.translation_norm() + ROTATION_LENGTH * m.theta.abs()
        });
        self.last_inserted = Some(self.pose);
        let world_from_laser = self.pose * *robot_from_laser;
        // Map 0 starts with the first scan, map 1 half a lifetime later; a map that
        // reaches its lifetime starts again empty, so the older one always holds
        // between half a lifetime and a lifetime of scans.
        if !self.maps[1].started && self.maps[0].age >= 0.5 * self.lifetime {
            self.maps[1].started = true;
        }
        for map in &mut self.maps {
            if !map.started {
                continue;
            }
            map.age += age;
            if map.age > self.lifetime {
                map.grid = OccupancyGrid::new(map.grid.resolution());
                map.age = 0.0;
                map.scans = 0;
            }
            insert_ends(
                &mut map.grid,
                &world_from_laser,
                scan,
                self.fine.config().max_range,
            );
            map.scans += 1;
        }
    }
}

/// Fuses the end points of `scan` and the three cells in front of each.
fn insert_ends(
    grid: &mut OccupancyGrid,
    world_from_laser: &Pose2,
    scan: &LaserScan,
    max_range: f64,
) {
    let res = grid.resolution();
    let mut ends = Vec::with_capacity(scan.ranges.len());
    for (bearing, r) in scan.beams() {
        if !(scan.is_return(r) && (r as f64) <= max_range) {
            continue;
        }
        let r = r as f64;
        let end = world_from_laser.transform_point([r * bearing.cos(), r * bearing.sin()]);
        let back = (r - 3.0 * res).max(0.0);
        let from = world_from_laser.transform_point([back * bearing.cos(), back * bearing.sin()]);
        let (c_end, c_from) = (grid.cell_from_world(end), grid.cell_from_world(from));
        trace_line(c_from, c_end, |c| grid.update_cell(c, FREE as i16, 120));
        ends.push(c_end);
    }
    for c in ends {
        grid.update_cell(c, HIT as i16, 120);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scan of 360 beams from `pose` inside an 8 m × 5 m room centred on the
    /// origin, with a 1 m × 1 m pillar at (2, 1) so that no pose looks like another.
    fn room_scan(pose: Pose2) -> LaserScan {
        let n = 360;
        let step = std::f64::consts::TAU / n as f64;
        let boxes = [(-4.0, -2.5, 4.0, 2.5, true), (1.5, 0.5, 2.5, 1.5, false)];
        let ranges = (0..n)
            .map(|i| {
                let a = pose.theta - std::f64::consts::PI + i as f64 * step;
                let (dx, dy) = (a.cos(), a.sin());
                let mut best = f64::INFINITY;
                for &(x0, y0, x1, y1, _) in &boxes {
                    for (t, along) in [
                        ((x0 - pose.x) / dx, 1),
                        ((x1 - pose.x) / dx, 1),
                        ((y0 - pose.y) / dy, 0),
                        ((y1 - pose.y) / dy, 0),
                    ] {
                        if !(t > 1e-9 && t.is_finite()) {
                            continue;
                        }
                        let (hx, hy) = (pose.x + t * dx, pose.y + t * dy);
                        let inside = if along == 1 {
                            (y0..=y1).contains(&hy)
                        } else {
                            (x0..=x1).contains(&hx)
                        };
                        if inside {
                            best = best.min(t);
                        }
                    }
                }
                best as f32
            })
            .collect();
        LaserScan {
            angle_start: -std::f64::consts::PI,
            angle_step: step,
            ranges,
            no_return_range: 80.0,
        }
    }

    /// Tracks `scan` as the filter does, preparing it with the default matcher.
    fn track(lo: &mut LaserOdometry, odometry: Pose2, scan: &LaserScan) -> Track {
        let prepared = PreparedScan::new(scan, &crate::config::MatcherConfig::default());
        lo.track(odometry, &Pose2::IDENTITY, scan, &prepared)
    }

    fn frontend() -> LaserOdometry {
        let c = crate::config::RbpfConfig::default();
        LaserOdometry::new(
            &c.laser_odometry,
            &c.matcher,
            c.grid.resolution,
            c.motion.noise(),
        )
    }

    #[test]
    fn follows_the_robot_where_wheel_odometry_reverses_and_slips() {
        let mut lo = frontend();
        let mut truth = Pose2::new(-2.0, -0.5, 0.1);
        let mut odometry = Pose2::new(10.0, 3.0, -1.0);
        let first = truth;
        track(&mut lo, odometry, &room_scan(truth));
        let mut failed = 0;
        for i in 0..30 {
            // The robot drives 0.1 m forward per scan and turns 0.3 rad at scan
            // 20; the wheels report 0.1 m backwards for scans 5–9 and no turn.
            let true_step = Pose2::new(0.1, 0.0, if i == 20 { 0.3 } else { 0.0 });
            let wheel_step = Pose2::new(if (5..10).contains(&i) { -0.1 } else { 0.1 }, 0.0, 0.0);
            truth = truth * true_step;
            odometry = odometry * wheel_step;
            let t = track(&mut lo, odometry, &room_scan(truth));
            assert!(t.matched, "scan {i}");
            failed += usize::from(t.odometry_failed);
            // Laser odometry's frame starts at the first scan's pose.
            let estimate = first * t.pose;
            let e = estimate.between(&truth);
            assert!(
                e.translation_norm() < 0.03 && e.theta.abs() < 0.01,
                "scan {i}: {estimate:?} vs {truth:?}"
            );
        }
        // The five reversed steps and the slipped turn were seen as failures.
        assert!((6..=8).contains(&failed), "{failed}");
    }

    #[test]
    fn a_match_with_nothing_to_match_keeps_the_odometry() {
        let mut lo = frontend();
        let empty = LaserScan {
            angle_start: 0.0,
            angle_step: 0.01,
            ranges: vec![f32::INFINITY; 100],
            no_return_range: 80.0,
        };
        track(&mut lo, Pose2::IDENTITY, &empty);
        let t = track(&mut lo, Pose2::new(0.5, 0.0, 0.2), &empty);
        assert!(!t.matched);
        assert_eq!(t.pose, Pose2::new(0.5, 0.0, 0.2));
    }
}

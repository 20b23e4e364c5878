//! Predicted observations along a path, integrated into a copy of the filter.
//!
//! Poses are laid along the path every `scan_spacing_m` (at most `max_scans`,
//! the last at the target), each facing along the path. At each, a scan is cast
//! in the most likely particle's map: a beam stops at the first cell whose
//! occupancy probability reaches the planner's `occupied_p` (a return there),
//! crosses free cells, and crosses never-observed cells as if they were free —
//! the paper's prediction that unobserved areas contain free space — for at most
//! `unknown_free_m` of unknown; beyond that, or beyond the laser's range, it is
//! predicted to return nothing. The scans carry no noise: the randomness of a
//! prediction is the filter's own (its motion samples), so repeated predictions
//! differ only through the copy's seed.
//!
//! The scans are fed to a clone of the filter with the odometry the planned motion
//! would produce, so every particle moves by the same increments from its own
//! pose, matches the predicted scan against its own map and is weighted by it: on
//! a path back to known places, particles whose maps disagree with the most likely
//! one lose weight, and the predicted expected map sharpens. Cloning shares every
//! map tile (copy-on-write), so a copy costs the tiles its predicted scans write.
//! The copy does not resample (see [`predict_path`]).

use emslam_core::expected::ExpectedMap;
use emslam_core::grid::cells::log_odds_from_probability;
use emslam_core::{LaserScan, OccupancyGrid, Pose2};
use emslam_sim::LaserConfig;
use emslam_slam::Rbpf;
use emslam_slam::uncertainty::{StepMeasures, UncertaintyConfig, measure_particles};

use crate::ExploreError;
use crate::config::PredictionConfig;
use crate::planner::PlannedPath;

/// Poses along a path (map frame) where scans are predicted: every
/// `spacing_m`, widened so that at most `max_scans` fit, the last at the end;
/// each faces along its segment of the path.
pub fn poses_along(path: &PlannedPath, spacing_m: f64, max_scans: usize) -> Vec<Pose2> {
    let pts = &path.points;
    if pts.len() < 2 || path.length_m <= 0.0 {
        return Vec::new();
    }
    let n = ((path.length_m / spacing_m).ceil() as usize).clamp(1, max_scans.max(1));
    let step = path.length_m / n as f64;
    let mut poses = Vec::with_capacity(n);
    let (mut seg, mut seg_start) = (0usize, 0.0f64);
    for k in 1..=n {
        let s = (k as f64 * step).min(path.length_m);
        loop {
            let len = (pts[seg + 1][0] - pts[seg][0]).hypot(pts[seg + 1][1] - pts[seg][1]);
            if s <= seg_start + len || seg + 2 >= pts.len() {
                let u = if len > 0.0 {
                    ((s - seg_start) / len).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let (a, b) = (pts[seg], pts[seg + 1]);
                let heading = (b[1] - a[1]).atan2(b[0] - a[0]);
                poses.push(Pose2::new(
                    a[0] + u * (b[0] - a[0]),
                    a[1] + u * (b[1] - a[1]),
                    heading,
                ));
                break;
            }
            seg_start += len;
            seg += 1;
        }
    }
    poses
}

/// The scan a laser at `world_from_laser` is predicted to take in `grid` (see the
/// module docs): every `beam_step`-th beam of `laser`.
pub fn predict_scan(
    grid: &OccupancyGrid,
    world_from_laser: Pose2,
    laser: &LaserConfig,
    beam_step: usize,
    unknown_free_m: f64,
    occupied_p: f64,
) -> LaserScan {
    let step = beam_step.max(1);
    let occupied_at = log_odds_from_probability(occupied_p);
    let res = grid.resolution();
    // Half a cell per step: no cell is jumped over.
    let dt = 0.5 * res;
    let beams = laser.beams.div_ceil(step);
    let angle_step = laser.angle_step() * step as f64;
    let angle_start = laser.angle_start();
    let no_return = laser.no_return_value as f32;
    let ranges = (0..beams)
        .map(|b| {
            let bearing = world_from_laser.theta + angle_start + b as f64 * angle_step;
            let (s, c) = bearing.sin_cos();
            let (mut t, mut unknown) = (dt, 0.0);
            while t < laser.max_range {
                let p = [world_from_laser.x + t * c, world_from_laser.y + t * s];
                let v = grid.log_odds(grid.cell_from_world(p));
                if v >= occupied_at {
                    return t as f32;
                }
                if v == 0 {
                    unknown += dt;
                    if unknown > unknown_free_m {
                        return no_return;
                    }
                }
                t += dt;
            }
            no_return
        })
        .collect();
    LaserScan {
        angle_start,
        angle_step,
        ranges,
        no_return_range: laser.max_range,
    }
}

/// What a copy of the filter looks like after a predicted path.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// The measures of the copy's particle set after the path.
    pub measures: StepMeasures,
    /// Its expected map, when asked for.
    pub expected_map: Option<ExpectedMap>,
    /// Predicted scans fed.
    pub scans: usize,
}

/// Where the robot is and what it carries, for a prediction.
#[derive(Clone, Copy, Debug)]
pub struct RobotState {
    /// The odometry reading now.
    pub odom_from_robot: Pose2,
    /// The most likely particle's estimate of the robot's pose now (its pose at the
    /// last update moved by the odometry since).
    pub world_from_robot: Pose2,
    /// Where the laser sits on the robot.
    pub robot_from_laser: Pose2,
}

/// Predicts the observations along `path` in `grid` and integrates them into a
/// clone of `filter` seeded with `seed` (see the module docs).
#[allow(clippy::too_many_arguments)]
pub fn predict_path(
    filter: &Rbpf,
    grid: &OccupancyGrid,
    robot: &RobotState,
    path: &PlannedPath,
    laser: &LaserConfig,
    config: &PredictionConfig,
    occupied_p: f64,
    uncertainty: &UncertaintyConfig,
    seed: u64,
    keep_map: bool,
) -> Result<Prediction, ExploreError> {
    let mut copy = filter.clone();
    copy.reseed(seed);
    // Measure the weighted set the predicted scans leave, not a resampled draw of
    // it: the draw's duplicates make the expected map sharper at random (Jensen:
    // information is convex in the cell probabilities), which would reward any
    // path that happens to trigger a resampling.
    copy.set_resampling_threshold(0.0);
    let poses = poses_along(path, config.scan_spacing_m, config.max_scans);
    let robot_from_predicted = |pose: &Pose2| robot.world_from_robot.between(pose);
    for pose in &poses {
        let scan = predict_scan(
            grid,
            *pose * robot.robot_from_laser,
            laser,
            config.beam_step,
            config.unknown_free_m,
            occupied_p,
        );
        let odom = robot.odom_from_robot * robot_from_predicted(pose);
        copy.process(odom, robot.robot_from_laser, &scan);
    }
    let (measures, expected_map) = measure_particles(copy.particles(), uncertainty, keep_map)
        .map_err(|e| ExploreError::Measure(e.to_string()))?;
    Ok(Prediction {
        measures,
        expected_map,
        scans: poses.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use emslam_core::grid::tiles::CellIndex;

    #[test]
    fn poses_are_spaced_and_end_at_the_target() {
        let path = PlannedPath {
            points: vec![[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]],
            length_m: 7.0,
        };
        let p = poses_along(&path, 1.0, 100);
        assert_eq!(p.len(), 7);
        assert!((p[2].x - 3.0).abs() < 1e-12 && p[2].y.abs() < 1e-12);
        assert!((p[6].y - 4.0).abs() < 1e-12);
        assert!((p[6].theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(poses_along(&path, 1.0, 3).len(), 3);
    }

    #[test]
    fn beams_stop_at_walls_and_run_through_bounded_unknown() {
        let mut g = OccupancyGrid::new(0.1);
        let free = log_odds_from_probability(0.1);
        let occ = log_odds_from_probability(0.95);
        // Known free for 3 m along +x; a wall 2 m along −x across unknown cells.
        for x in 0..30 {
            g.set_log_odds(CellIndex { x, y: 0 }, free);
        }
        g.set_log_odds(CellIndex { x: -20, y: 0 }, occ);
        let laser = LaserConfig {
            fov_rad: std::f64::consts::TAU,
            beams: 4,
            ..LaserConfig::default()
        };
        let scan = predict_scan(&g, Pose2::new(0.05, 0.05, 0.0), &laser, 1, 4.0, 0.6);
        // Beam 0 points at −π, at the wall whose near face is 1.95 m away.
        assert!((scan.ranges[0] - 1.95).abs() < 0.06, "{:?}", scan.ranges);
        // Beam 2 points at 0: 3 m known free, then 4 m of unknown: no return.
        assert_eq!(scan.ranges[2], laser.no_return_value as f32);
    }
}

//! A mapping session: the filter plus the bookkeeping that turns its updates into
//! a corrected pose for every scan of a log.
//!
//! The filter only updates after enough travel; a scan in between gets a pose
//! from the best particle's poses at the updates before and after it, so a
//! trajectory has one pose per scan, as tools that evaluate against ground truth
//! (and users overlaying scans) expect. Each update's match corrects the motion
//! accumulated since the previous one; a scan in between takes that correction in
//! proportion to the travel it lies along the way (on intel this halves the
//! rotation error of the scans between updates, 1.0° to 0.5°, against relying on
//! the motion since the last update alone).

use emslam_core::grid::budget::MemoryBudget;
use emslam_core::pose::normalize_angle;
use emslam_core::{LaserScan, Pose2};

use crate::SlamError;
use crate::config::RbpfConfig;
use crate::filter::{Rbpf, StepReport};
use crate::health::{HealthReport, RunHealth};

/// Counts over a whole session.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct SessionStats {
    /// Scans fed to the filter.
    pub scans: usize,
    /// Filter updates (scans that moved the particles and changed the maps).
    pub updates: usize,
    /// Resamplings.
    pub resamplings: usize,
    /// Scan-matcher score evaluations, all particles and updates.
    pub match_evaluations: u64,
}

/// Where one scan lies along the motion between two updates.
#[derive(Clone, Copy, Debug)]
struct ScanPlace {
    /// The last update at or before the scan.
    update: usize,
    /// The robot's motion from that update to the scan (identity at an update).
    since_update: Pose2,
    /// Travel from that update to the scan (metres, plus half a metre per radian).
    travel: f64,
}

/// Travel of a motion: its translation plus half a metre per radian of rotation,
/// so that turning on the spot also moves a scan along between updates.
fn travel(step: &Pose2) -> f64 {
    step.translation_norm() + 0.5 * step.theta.abs()
}

/// The filter and, per scan processed, what is needed to give that scan a pose.
#[derive(Debug)]
pub struct MappingSession {
    filter: Rbpf,
    scans: Vec<ScanPlace>,
    /// For each update: the motion from the previous update and its travel
    /// (identity and zero for update 0).
    updates: Vec<(Pose2, f64)>,
    stats: SessionStats,
    health: RunHealth,
}

impl MappingSession {
    /// A session with a fresh filter.
    pub fn new(config: RbpfConfig) -> Result<Self, SlamError> {
        Ok(MappingSession {
            filter: Rbpf::new(config)?,
            scans: Vec::new(),
            updates: Vec::new(),
            stats: SessionStats::default(),
            health: RunHealth::default(),
        })
    }

    /// Charges the particles' maps to `budget` (see [`Rbpf::with_memory_budget`]).
    pub fn with_memory_budget(mut self, budget: std::sync::Arc<MemoryBudget>) -> Self {
        self.filter = self.filter.with_memory_budget(budget);
        self
    }

    /// Feeds one scan (see [`Rbpf::process`]).
    pub fn process(
        &mut self,
        odom_from_robot: Pose2,
        robot_from_laser: Pose2,
        scan: &LaserScan,
    ) -> StepReport {
        let report = self.filter.process(odom_from_robot, robot_from_laser, scan);
        let previous = self.scans.last().copied();
        let travelled = previous.map_or(0.0, |p| {
            p.travel + travel(&p.since_update.between(&report.motion_since_update))
        });
        let place = match report.update {
            Some(update) => {
                self.updates.push((report.motion_since_update, travelled));
                ScanPlace {
                    update,
                    since_update: Pose2::IDENTITY,
                    travel: 0.0,
                }
            }
            None => ScanPlace {
                update: previous.map_or(0, |p| p.update),
                since_update: report.motion_since_update,
                travel: travelled,
            },
        };
        self.scans.push(place);
        self.health.observe(&self.filter, &report);
        self.stats.scans += 1;
        self.stats.updates = self.filter.updates();
        self.stats.resamplings = self.filter.resamplings();
        self.stats.match_evaluations += report.evaluations;
        report
    }

    /// The filter.
    pub fn filter(&self) -> &Rbpf {
        &self.filter
    }

    /// Counts so far.
    pub fn stats(&self) -> &SessionStats {
        &self.stats
    }

    /// Whether the run looks sound so far, with its figures ([`crate::health`]).
    pub fn health(&self) -> HealthReport {
        self.health.report()
    }

    /// The best particle's corrected robot pose at every scan processed, in the
    /// order the scans were fed.
    pub fn corrected_trajectory(&self) -> Vec<Pose2> {
        let Some(best) = self.filter.best() else {
            return Vec::new();
        };
        // The path holds one node per update, in order, from update 0.
        let path = best.node.path();
        self.scans
            .iter()
            .map(|s| {
                let from_before = path[s.update].1 * s.since_update;
                let Some(&(increment, span)) = self.updates.get(s.update + 1) else {
                    return from_before;
                };
                if s.since_update == Pose2::IDENTITY || span <= 0.0 {
                    return from_before;
                }
                let from_after = path[s.update + 1].1 * increment.inverse() * s.since_update;
                let f = (s.travel / span).clamp(0.0, 1.0);
                let turn = normalize_angle(from_after.theta - from_before.theta);
                Pose2::new(
                    from_before.x + f * (from_after.x - from_before.x),
                    from_before.y + f * (from_after.y - from_before.y),
                    from_before.theta + f * turn,
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::tests::box_scan;

    /// A session of 4 particles fed `n` identical box scans while odometry
    /// reports `step` metres forward per scan (the scans say the robot stands still).
    fn fed(laser_odometry: bool, step: f64, n: usize) -> MappingSession {
        let mut s = MappingSession::new(RbpfConfig {
            particles: 4,
            laser_odometry: crate::config::LaserOdometryConfig {
                enabled: laser_odometry,
                ..Default::default()
            },
            ..RbpfConfig::default()
        })
        .unwrap();
        let scan = box_scan();
        for i in 0..n {
            s.process(
                Pose2::new(step * i as f64, 0.0, 0.0),
                Pose2::IDENTITY,
                &scan,
            );
        }
        s
    }

    #[test]
    fn every_scan_gets_a_pose_and_updates_follow_travel() {
        // Without laser odometry the filter moves by the wheels: updates follow
        // their travel, and the trajectory has one pose per scan.
        let s = fed(false, 0.1, 10);
        let t = s.corrected_trajectory();
        assert_eq!(t.len(), 10);
        assert_eq!(s.stats().scans, 10);
        // Updates at 0 and once per 0.3 m of odometry (0.1 m steps sum to just
        // below or above 0.3).
        assert!((3..=4).contains(&s.stats().updates), "{:?}", s.stats());
        assert_eq!(t[0], Pose2::IDENTITY);
    }

    #[test]
    fn laser_odometry_overrules_odometry_the_scans_contradict() {
        // The same log with the defaults: every scan shows the room from the same
        // place, so the robot stood still whatever the wheels said (a slip).
        let s = fed(true, 0.1, 10);
        assert_eq!(s.stats().updates, 1, "{:?}", s.stats());
        let h = s.health();
        assert_eq!((h.odometry_matched, h.odometry_failed), (9, 9), "{h:?}");
        for p in s.corrected_trajectory() {
            assert!(p.translation_norm() < 0.01 && p.theta.abs() < 0.01, "{p:?}");
        }
    }

    #[test]
    fn scans_between_updates_share_the_next_update_s_correction() {
        // Each update's match pulls the particles back towards where the scans
        // say the robot is; a scan between two updates lies between their
        // corrected poses.
        let s = fed(false, 0.11, 7);
        let t = s.corrected_trajectory();
        let updates: Vec<usize> = s
            .scans
            .iter()
            .enumerate()
            .filter(|(_, p)| p.since_update == Pose2::IDENTITY)
            .map(|(i, _)| i)
            .collect();
        assert!(updates.len() >= 2, "{updates:?}");
        let (a, b) = (updates[0], updates[1]);
        assert!(b > a + 1, "{updates:?}");
        for p in &t[a + 1..b] {
            let (lo, hi) = (t[a].x.min(t[b].x), t[a].x.max(t[b].x));
            assert!(p.x >= lo - 1e-9 && p.x <= hi + 1e-9, "{t:?}");
        }
    }
}

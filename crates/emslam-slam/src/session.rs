//! A mapping session: the filter plus the bookkeeping that turns its updates into
//! a corrected pose for every scan of a log.
//!
//! The filter only updates after enough travel; a scan in between gets the best
//! particle's pose at the last update moved by the odometry since then, so a
//! trajectory has one pose per scan, as tools that evaluate against ground truth
//! (and users overlaying scans) expect.

use emslam_core::grid::budget::MemoryBudget;
use emslam_core::{LaserScan, Pose2};

use crate::SlamError;
use crate::config::RbpfConfig;
use crate::filter::{Rbpf, StepReport};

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
    /// Particle updates whose match was rejected (kept the odometry sample).
    pub rejected_matches: u64,
}

/// The filter and, per scan processed, what is needed to give that scan a pose.
#[derive(Debug)]
pub struct MappingSession {
    filter: Rbpf,
    /// For each scan: the last update at or before it, and its odometry.
    scans: Vec<(usize, Pose2)>,
    stats: SessionStats,
}

impl MappingSession {
    /// A session with a fresh filter.
    pub fn new(config: RbpfConfig) -> Result<Self, SlamError> {
        Ok(MappingSession {
            filter: Rbpf::new(config)?,
            scans: Vec::new(),
            stats: SessionStats::default(),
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
        let last_update = report
            .update
            .unwrap_or_else(|| self.scans.last().map_or(0, |s| s.0));
        self.scans.push((last_update, odom_from_robot));
        self.stats.scans += 1;
        self.stats.updates = self.filter.updates();
        self.stats.resamplings = self.filter.resamplings();
        self.stats.match_evaluations += report.evaluations;
        self.stats.rejected_matches += report.rejected_matches as u64;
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

    /// The best particle's corrected robot pose at every scan processed, in the
    /// order the scans were fed.
    pub fn corrected_trajectory(&self) -> Vec<Pose2> {
        let Some(best) = self.filter.best() else {
            return Vec::new();
        };
        let path = best.node.path();
        let odometry = self.filter.update_odometry();
        self.scans
            .iter()
            .map(|&(update, odom_from_robot)| {
                // The path holds one node per update, in order, from update 0.
                let (_, world_from_robot_at_update) = path[update];
                world_from_robot_at_update * odometry[update].between(&odom_from_robot)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::tests::box_scan;

    #[test]
    fn every_scan_gets_a_pose_and_updates_follow_travel() {
        let mut s = MappingSession::new(RbpfConfig {
            particles: 4,
            ..RbpfConfig::default()
        })
        .unwrap();
        let scan = box_scan();
        // Ten scans 0.1 m apart without moving the world: the scan says the robot
        // stands still, odometry says it moves; the trajectory has ten poses.
        for i in 0..10 {
            s.process(Pose2::new(0.1 * i as f64, 0.0, 0.0), Pose2::IDENTITY, &scan);
        }
        let t = s.corrected_trajectory();
        assert_eq!(t.len(), 10);
        assert_eq!(s.stats().scans, 10);
        // Updates at 0 and once per 0.5 m of odometry.
        assert!(s.stats().updates >= 2, "{:?}", s.stats());
        assert_eq!(t[0], Pose2::IDENTITY);
    }
}

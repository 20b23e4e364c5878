//! Whether a mapping run looks broken, from figures the filter produces anyway.
//!
//! A filter that has lost track still writes a map, and a bent map looks like a
//! map. What gives it away is in the updates: the scan matches stop agreeing with
//! the particles' maps (rejected matches, low scores), the particles spread over
//! square metres instead of centimetres, the laser odometry stops finding the
//! walls it saw a moment ago. [`RunHealth`] follows those figures over a run and
//! [`RunHealth::report`] turns them into warnings with their numbers, so that a
//! user is told, not left to find out from the map.
//!
//! The thresholds sit well outside what good runs show (see each constant) and
//! inside what lost runs showed before the laser odometry existed (acapulco,
//! edmonton and fhw rejected 57 %, 41 % and 25 % of their matches; fhw ended with
//! its particles over 107 m²).
//!
//! What this does not see: a map bent by drift that every local match agrees
//! with (fr079 before the laser odometry: 4.7 m of error, 1 % of matches
//! rejected). Nothing inside one run tells that apart from a building that bends;
//! only a reference (relations, `emslam eval`) does. Nor is a large particle area
//! along the way a sign of trouble: before a loop closes the particles spread
//! along corridors by design (acapulco, mapped to 0.06 m, reaches 50 m² and
//! collapses to 0.03 m² at the closure), so only the area at the end counts.

use emslam_core::gaussian::{area_997, fit_gaussian_2d};
use serde::Serialize;

use crate::filter::{Rbpf, StepReport};

/// Share of particle matches rejected over a run above which it is flagged. The
/// 23 benchmark runs that map to within 0.07 m reject at most 0.5 %.
pub const MAX_REJECTED_SHARE: f64 = 0.10;

/// Particle area (99.7 % ellipse of the particles' positions) after the last
/// update above which a run is flagged, m². Good runs end below 5 m² (edmonton,
/// whose last stretch is a long corridor, 4.7 m²; most below 0.1 m²).
pub const MAX_FINAL_PARTICLE_AREA_M2: f64 = 20.0;

/// Mean contradiction share over [`CONTRADICTION_WINDOW`] updates above which a
/// run is flagged as possibly bent. Good runs of the benchmark peak at 0.18–0.48
/// (doors, people, glass, the far ends of corridors seen again; aces, mapped to
/// 0.05 m, 0.48 where its last loop closes); fr079 mapped without the laser
/// odometry (5.7 m of error) peaks at 0.59. A loop closed onto 0.7 m of drift
/// (belgioioso, perturbation seed 3) peaks at 0.50 and is not flagged: the
/// margin is thin both ways, so the warning says "may".
pub const MAX_CONTRADICTION_SHARE: f64 = 0.55;

/// Share of scans the laser odometry must match; below it the motion between
/// updates came from wheel odometry alone for too long.
pub const MIN_ODOMETRY_MATCHED_SHARE: f64 = 0.90;

/// Figures of a run so far, and what they say.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct HealthReport {
    /// Particle matches made (updates after the first × particles).
    pub matches: u64,
    /// Those rejected (the particle kept its motion sample).
    pub rejected_matches: u64,
    /// `rejected_matches / matches` (0 with no match).
    pub rejected_share: f64,
    /// Mean over updates of the mean match score (fraction of matched end points
    /// that found a wall).
    pub mean_match_score: f64,
    /// Largest particle area after an update, m², and the update.
    pub max_particle_area_m2: f64,
    /// The update of the largest particle area.
    pub max_particle_area_update: usize,
    /// Particle area after the last update, m².
    pub final_particle_area_m2: f64,
    /// Mean over updates of the share of the scan the best particle's map
    /// contradicts.
    pub mean_contradiction_share: f64,
    /// Largest mean of that share over [`CONTRADICTION_WINDOW`] consecutive
    /// updates, and the last update of that window.
    pub worst_contradiction_share: f64,
    /// The last update of the worst window.
    pub worst_contradiction_update: usize,
    /// The scan (index from 0) of that update.
    pub worst_contradiction_scan: usize,
    /// Scans the laser odometry saw.
    pub odometry_scans: u64,
    /// Scans it matched.
    pub odometry_matched: u64,
    /// Scans where it found wheel odometry failed.
    pub odometry_failed: u64,
    /// What looks wrong, each with its figures; empty for a run that looks sound.
    pub warnings: Vec<String>,
}

/// Follows a run's updates.
#[derive(Clone, Debug, Default)]
pub struct RunHealth {
    report: HealthReport,
    score_sum: f64,
    scored_updates: u64,
    contradiction_sum: f64,
    scans: usize,
    /// The last updates' contradiction shares (a ring of CONTRADICTION_WINDOW).
    window: std::collections::VecDeque<f64>,
}

/// Updates over which the contradiction share is averaged.
pub const CONTRADICTION_WINDOW: usize = 20;

impl RunHealth {
    /// Takes the filter right after it processed a scan, with that scan's report.
    pub fn observe(&mut self, filter: &Rbpf, step: &StepReport) {
        let r = &mut self.report;
        let scan = self.scans;
        self.scans += 1;
        if let Some(track) = step.odometry {
            r.odometry_scans += 1;
            r.odometry_matched += u64::from(track.matched);
            r.odometry_failed += u64::from(track.odometry_failed);
        }
        let Some(update) = step.update else {
            return;
        };
        if update == 0 {
            return;
        }
        let particles = filter.particles();
        r.matches += particles.len() as u64;
        r.rejected_matches += step.rejected_matches as u64;
        self.score_sum += step.match_score;
        self.scored_updates += 1;
        self.contradiction_sum += step.contradiction_share;
        self.window.push_back(step.contradiction_share);
        if self.window.len() > CONTRADICTION_WINDOW {
            self.window.pop_front();
        }
        if self.window.len() == CONTRADICTION_WINDOW {
            let mean = self.window.iter().sum::<f64>() / CONTRADICTION_WINDOW as f64;
            if mean > r.worst_contradiction_share {
                r.worst_contradiction_share = mean;
                r.worst_contradiction_update = update;
                r.worst_contradiction_scan = scan;
            }
        }
        let positions: Vec<[f64; 2]> = particles
            .iter()
            .map(|p| [p.world_from_robot.x, p.world_from_robot.y])
            .collect();
        let weights = filter.weights();
        // Weights are normalised by the filter; a fit can only fail on no particles.
        let area = fit_gaussian_2d(&positions, &weights).map_or(0.0, |g| area_997(&g.cov));
        r.final_particle_area_m2 = area;
        if area > r.max_particle_area_m2 {
            r.max_particle_area_m2 = area;
            r.max_particle_area_update = update;
        }
    }

    /// The figures so far and the warnings they raise.
    pub fn report(&self) -> HealthReport {
        let mut r = self.report.clone();
        r.rejected_share = if r.matches > 0 {
            r.rejected_matches as f64 / r.matches as f64
        } else {
            0.0
        };
        r.mean_match_score = if self.scored_updates > 0 {
            self.score_sum / self.scored_updates as f64
        } else {
            0.0
        };
        r.mean_contradiction_share = if self.scored_updates > 0 {
            self.contradiction_sum / self.scored_updates as f64
        } else {
            0.0
        };
        r.warnings.clear();
        if r.rejected_share > MAX_REJECTED_SHARE {
            r.warnings.push(format!(
                "{} of {} scan matches ({:.1} %) were rejected (more than {:.0} %): the scans \
                 stopped agreeing with the maps, which happens when the filter has lost track",
                r.rejected_matches,
                r.matches,
                100.0 * r.rejected_share,
                100.0 * MAX_REJECTED_SHARE
            ));
        }
        if r.final_particle_area_m2 > MAX_FINAL_PARTICLE_AREA_M2 {
            r.warnings.push(format!(
                "at the end the particles spread over {:.1} m² (more than \
                 {MAX_FINAL_PARTICLE_AREA_M2} m²; {:.1} m² at most, at update {}): they disagree \
                 by metres about where the robot is",
                r.final_particle_area_m2, r.max_particle_area_m2, r.max_particle_area_update
            ));
        }
        if r.worst_contradiction_share > MAX_CONTRADICTION_SHARE {
            r.warnings.push(format!(
                "over the {CONTRADICTION_WINDOW} updates up to update {} (scan {}) the map contradicted \
                 {:.0} % of each scan (free space where the scan saw a wall; more than {:.0} %): \
                 where a loop closed there, the map may be bent",
                r.worst_contradiction_update,
                r.worst_contradiction_scan,
                100.0 * r.worst_contradiction_share,
                100.0 * MAX_CONTRADICTION_SHARE
            ));
        }
        if r.odometry_scans > 0 {
            let share = r.odometry_matched as f64 / r.odometry_scans as f64;
            if share < MIN_ODOMETRY_MATCHED_SHARE {
                r.warnings.push(format!(
                    "the laser odometry matched only {} of {} scans ({:.1} %, fewer than {:.0} %): \
                     between updates the motion came from wheel odometry alone",
                    r.odometry_matched,
                    r.odometry_scans,
                    100.0 * share,
                    100.0 * MIN_ODOMETRY_MATCHED_SHARE
                ));
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RbpfConfig;
    use crate::config::LaserOdometryConfig;
    use crate::filter::tests::box_scan;
    use emslam_core::Pose2;

    fn run(laser_odometry: bool, step: f64) -> HealthReport {
        let mut f = Rbpf::new(RbpfConfig {
            particles: 10,
            laser_odometry: LaserOdometryConfig {
                enabled: laser_odometry,
                ..Default::default()
            },
            ..RbpfConfig::default()
        })
        .unwrap();
        let mut h = RunHealth::default();
        for i in 0..25 {
            let r = f.process(
                Pose2::new(step * i as f64, 0.0, 0.0),
                Pose2::IDENTITY,
                &box_scan(),
            );
            h.observe(&f, &r);
        }
        h.report()
    }

    #[test]
    fn a_filter_whose_odometry_runs_away_from_its_scans_is_flagged() {
        // Wheels report 1 m per scan while the scans show a robot standing in a
        // box: the matches cannot follow, the particles keep their spreading
        // motion samples and end up metres apart.
        let r = run(false, 1.0);
        assert!(r.rejected_matches > 0, "{r:?}");
        assert!(
            r.final_particle_area_m2 > MAX_FINAL_PARTICLE_AREA_M2,
            "{r:?}"
        );
        assert!(
            r.warnings.iter().any(|w| w.contains("spread over")),
            "{r:?}"
        );
    }

    #[test]
    fn a_sound_run_raises_nothing() {
        // The same scans with laser odometry: the robot is seen to stand still.
        let r = run(true, 0.05);
        assert!(r.warnings.is_empty(), "{r:?}");
        assert_eq!(r.odometry_scans, 25);
        assert_eq!(r.odometry_matched, 24);
    }

    #[test]
    fn a_stretch_of_contradicted_scans_is_flagged_and_located() {
        let mut f = Rbpf::new(RbpfConfig {
            particles: 3,
            ..RbpfConfig::default()
        })
        .unwrap();
        let first = f.process(Pose2::IDENTITY, Pose2::IDENTITY, &box_scan());
        let mut h = RunHealth::default();
        let first = StepReport {
            odometry: None,
            ..first
        };
        h.observe(&f, &first);
        // 30 updates where 10 % of each scan is contradicted, then 20 at 80 %.
        for u in 1..=50 {
            let step = StepReport {
                update: Some(u),
                contradiction_share: if u > 30 { 0.8 } else { 0.1 },
                ..first
            };
            h.observe(&f, &step);
            let r = h.report();
            // The window's mean passes 55 % with 13 of its 20 updates at 80 %.
            assert_eq!(!r.warnings.is_empty(), u >= 43, "update {u}: {r:?}");
        }
        let r = h.report();
        assert!((r.worst_contradiction_share - 0.8).abs() < 1e-12);
        assert_eq!(
            (r.worst_contradiction_update, r.worst_contradiction_scan),
            (50, 50)
        );
        assert!(r.warnings[0].contains("update 50 (scan 50)"), "{r:?}");
    }
}

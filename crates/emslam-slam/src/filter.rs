//! The Rao–Blackwellized particle filter: each particle is a path hypothesis
//! (a node of the shared trajectory tree) with the map built along it.
//!
//! Every scan first goes through the laser odometry ([`crate::frontend`]), which
//! matches it against a local map of the last few metres and so follows the robot
//! where wheel odometry fails (slips, stale or reversed poses). An update
//! (triggered by that motion since the last one) runs, for every particle in
//! parallel: move the particle by the increment, scan-match the new scan against
//! the particle's own map from there (the improved proposal: the particle moves to
//! the optimum), then spread it by the motion model's noise only in the directions
//! the scan does not pin down ([`crate::gain::residual`]: along a corridor, not
//! across it), and weight it by the scan's likelihood at that pose. Weights are
//! normalised in log space; when N_eff/M falls below the threshold, systematic
//! resampling clones particles (sharing map tiles and history). Finally every particle fuses the scan into its map, copying only the
//! tiles it touches.
//!
//! Every random draw comes from a generator seeded by (seed, update, particle
//! index) or (seed, update) for the resampling offset, so results are identical
//! whatever the number of threads.

use std::sync::Arc;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use emslam_core::grid::budget::MemoryBudget;
use emslam_core::grid::insert::BeamModel;
use emslam_core::{LaserScan, OccupancyGrid, OdometryNoise, Pose2};

use crate::SlamError;
use crate::config::RbpfConfig;
use crate::frontend::{LaserOdometry, Track};
use crate::gain;
use crate::matcher::{PreparedScan, ScanMatcher};
use crate::resample::{effective_sample_size, normalize_log_weights, systematic_resample};
use crate::trajectory::TrajectoryNode;

/// One path-and-map hypothesis.
#[derive(Clone, Debug)]
pub struct Particle {
    /// Current corrected robot pose.
    pub world_from_robot: Pose2,
    /// Log of the normalised importance weight.
    pub log_weight: f64,
    /// Sum of the tempered log-likelihoods of every update of this path (kept
    /// through resampling): how GMapping picks the best particle.
    pub path_log_likelihood: f64,
    /// The map built along this particle's path.
    pub grid: OccupancyGrid,
    /// Newest node of this particle's path.
    pub node: Arc<TrajectoryNode>,
}

/// What one call to [`Rbpf::process`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// Index of the filter update this scan triggered, if it did.
    pub update: Option<usize>,
    /// Whether the particles were resampled.
    pub resampled: bool,
    /// Effective sample size after weighting (before resampling).
    pub n_eff: f64,
    /// Scan-matcher score evaluations spent, all particles.
    pub evaluations: u64,
    /// Particles whose match was rejected (score below the minimum, or a
    /// correction beyond the bounds): they kept the motion model's sample.
    pub rejected_matches: usize,
    /// Mean over the particles of the fraction of matched end points that found a
    /// wall where the match ended (0..1; 0 when no update ran).
    pub match_score: f64,
    /// The robot's motion from its pose at the last update to this scan, as the
    /// filter took it (laser odometry, or wheel odometry where that is off). At an
    /// update scan this is the increment the particles moved by.
    pub motion_since_update: Pose2,
    /// What the laser odometry did with this scan (`None` where it is off).
    pub odometry: Option<Track>,
    /// Fraction of the scan's matched end points that the best particle's map
    /// contradicts at its new pose (free cells, no wall near; 0 when no update
    /// ran; see [`ScanMatcher::contradiction_share`]).
    pub contradiction_share: f64,
}

/// The filter.
///
/// A clone is cheap: particles share their map tiles (`Arc`, copy-on-write) and
/// trajectory nodes with the original, so predicting "what if" futures on a copy
/// (active exploration) copies only the tiles the copy then writes.
#[derive(Clone, Debug)]
pub struct Rbpf {
    config: RbpfConfig,
    noise: OdometryNoise,
    beam_model: BeamModel,
    matcher: ScanMatcher,
    /// Laser odometry (`None` when the configuration turns it off).
    frontend: Option<LaserOdometry>,
    /// The robot's pose in the motion frame (laser odometry's, else wheel
    /// odometry's) at the last update.
    motion_at_update: Pose2,
    particles: Vec<Particle>,
    /// Odometry pose (robot) at each update, indexed by update.
    update_odometry: Vec<Pose2>,
    resamplings: usize,
    /// What every particle's map is charged to, if bounded.
    budget: Option<Arc<MemoryBudget>>,
}

/// SplitMix64: turns structured seeds into well-spread generator seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn stream(seed: u64, update: usize, particle: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(mix(mix(mix(seed) ^ update as u64) ^ particle))
}

impl Rbpf {
    /// A filter with no scan processed yet.
    pub fn new(config: RbpfConfig) -> Result<Self, SlamError> {
        config.validate()?;
        Ok(Rbpf {
            noise: config.motion.noise(),
            beam_model: config.grid.beam_model(),
            matcher: ScanMatcher::new(&config.matcher, config.grid.resolution),
            frontend: config.laser_odometry.enabled.then(|| {
                LaserOdometry::new(
                    &config.laser_odometry,
                    &config.matcher,
                    config.grid.resolution,
                    config.motion.noise(),
                )
            }),
            motion_at_update: Pose2::IDENTITY,
            particles: Vec::new(),
            update_odometry: Vec::new(),
            resamplings: 0,
            budget: None,
            config,
        })
    }

    /// Charges every particle's map to `budget` (copy-on-write tiles shared by
    /// particles are counted once). Once it is spent, map writes that need new tiles
    /// are dropped and [`MemoryBudget::exceeded`] is set: check
    /// [`MemoryBudget::check`] after each [`Rbpf::process`] and stop, since the maps
    /// are incomplete from then on. Set it before the first scan.
    pub fn with_memory_budget(mut self, budget: Arc<MemoryBudget>) -> Self {
        self.budget = Some(budget);
        self
    }

    /// The budget the maps are charged to, if any.
    pub fn memory_budget(&self) -> Option<&Arc<MemoryBudget>> {
        self.budget.as_ref()
    }

    /// The configuration in use.
    pub fn config(&self) -> &RbpfConfig {
        &self.config
    }

    /// Changes the N_eff/M below which later updates resample (0 never resamples).
    /// A copy that predicts a future keeps its weighted particle set instead: a
    /// resampling only adds Monte-Carlo noise to the set it represents, and that
    /// noise would look like information to a measure of the set.
    pub fn set_resampling_threshold(&mut self, threshold: f64) {
        self.config.resampling.threshold = threshold;
    }

    /// Changes the seed of the draws of later updates (the updates so far are
    /// untouched). A copy of the filter that predicts a future gets its own
    /// random stream this way, so repeated predictions differ.
    pub fn reseed(&mut self, seed: u64) {
        self.config.seed = seed;
    }

    /// The particles (empty before the first scan).
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// Normalised weights of the particles.
    pub fn weights(&self) -> Vec<f64> {
        self.particles.iter().map(|p| p.log_weight.exp()).collect()
    }

    /// Filter updates so far (the first scan is update 0).
    pub fn updates(&self) -> usize {
        self.update_odometry.len()
    }

    /// Resamplings so far.
    pub fn resamplings(&self) -> usize {
        self.resamplings
    }

    /// Odometry pose of the robot at each update.
    pub fn update_odometry(&self) -> &[Pose2] {
        &self.update_odometry
    }

    /// Index of the most likely particle: the best path log-likelihood (ties: the
    /// lower index).
    pub fn best_index(&self) -> usize {
        let mut best = 0;
        for (i, p) in self.particles.iter().enumerate() {
            if p.path_log_likelihood > self.particles[best].path_log_likelihood {
                best = i;
            }
        }
        best
    }

    /// The most likely particle, if any scan was processed.
    pub fn best(&self) -> Option<&Particle> {
        self.particles.get(self.best_index())
    }

    /// Feeds one scan with the odometry pose at which it was taken.
    pub fn process(
        &mut self,
        odom_from_robot: Pose2,
        robot_from_laser: Pose2,
        scan: &LaserScan,
    ) -> StepReport {
        let mut report = StepReport {
            update: None,
            resampled: false,
            n_eff: self.particles.len() as f64,
            evaluations: 0,
            rejected_matches: 0,
            match_score: 0.0,
            motion_since_update: Pose2::IDENTITY,
            odometry: None,
            contradiction_share: 0.0,
        };
        // The scan as the matcher reads it: the laser odometry needs it at every
        // scan, the particles at an update; it is prepared once for both.
        let mut prepared = None;
        // The motion frame: laser odometry where it runs, else wheel odometry.
        let motion_pose = match self.frontend.as_mut() {
            Some(frontend) => {
                let p = prepared.insert(PreparedScan::new(scan, &self.config.matcher));
                let track = frontend.track(odom_from_robot, &robot_from_laser, scan, p);
                report.odometry = Some(track);
                track.pose
            }
            None => odom_from_robot,
        };
        if self.update_odometry.is_empty() {
            self.initialize(odom_from_robot, robot_from_laser, scan);
            self.motion_at_update = motion_pose;
            report.update = Some(0);
            report.n_eff = self.particles.len() as f64;
            return report;
        }
        let delta = self.motion_at_update.between(&motion_pose);
        report.motion_since_update = delta;
        if delta.translation_norm() < self.config.update.linear
            && delta.theta.abs() < self.config.update.angular
        {
            return report;
        }
        self.motion_at_update = motion_pose;
        let update = self.update_odometry.len();
        self.update_odometry.push(odom_from_robot);
        report.update = Some(update);

        let prepared = prepared.unwrap_or_else(|| PreparedScan::new(scan, &self.config.matcher));
        let (seed, noise, matcher) = (self.config.seed, self.noise, &self.matcher);
        let mc = &self.config.matcher;
        let (minimum_score, temperature) = (mc.minimum_score, mc.likelihood_temperature);
        let (max_linear, max_angular) = (mc.max_correction_linear, mc.max_correction_angular);
        let sigmas = noise.sigmas(&delta);
        let outcomes: Vec<(u32, bool, f64)> = self
            .particles
            .par_iter_mut()
            .enumerate()
            .map(|(i, p)| {
                let mut rng = stream(seed, update, i as u64);
                let odometry_only = p.world_from_robot * delta;
                let sampled = p.world_from_robot * noise.sample(&delta, &mut rng);
                let (pose, evaluations, rejected, score) = if prepared.is_empty() {
                    (sampled, 0, true, 0.0)
                } else {
                    // Climb from the increment itself, not from a sample of the
                    // motion noise: at a metre between scans the noise reaches
                    // beyond the climber's basin, while the increment's own error
                    // is what the match is there to remove.
                    let m = matcher.optimize(&p.grid, odometry_only, &robot_from_laser, &prepared);
                    let score = m.score / prepared.matched_len() as f64;
                    let correction = odometry_only.between(&m.world_from_robot);
                    if score >= minimum_score
                        && correction.translation_norm() <= max_linear
                        && correction.theta.abs() <= max_angular
                    {
                        // The particles still differ where the scan is blind: keep
                        // the part of the motion-noise sample the match cannot see.
                        let h = matcher.information(
                            &p.grid,
                            &m.world_from_robot,
                            &robot_from_laser,
                            &prepared,
                        );
                        let prior = gain::prior_information(sigmas, p.world_from_robot.theta);
                        let deviation = gain::difference(&odometry_only, &sampled);
                        let pose = gain::offset(
                            &m.world_from_robot,
                            &gain::residual(&h, &prior, &deviation),
                        );
                        (pose, m.evaluations, false, score)
                    } else {
                        (sampled, m.evaluations, true, score)
                    }
                };
                let ll = matcher.log_likelihood(&p.grid, &pose, &robot_from_laser, &prepared)
                    / temperature;
                p.world_from_robot = pose;
                p.log_weight += ll;
                p.path_log_likelihood += ll;
                p.node = TrajectoryNode::child_of(Some(p.node.clone()), pose, update);
                (evaluations, rejected, score)
            })
            .collect();
        report.evaluations = outcomes.iter().map(|o| o.0 as u64).sum();
        report.rejected_matches = outcomes.iter().filter(|o| o.1).count();
        report.match_score = outcomes.iter().map(|o| o.2).sum::<f64>() / outcomes.len() as f64;
        let best = &self.particles[self.best_index()];
        report.contradiction_share = matcher.contradiction_share(
            &best.grid,
            &best.world_from_robot,
            &robot_from_laser,
            &prepared,
        );

        let mut log_weights: Vec<f64> = self.particles.iter().map(|p| p.log_weight).collect();
        let weights = normalize_log_weights(&mut log_weights);
        for (p, l) in self.particles.iter_mut().zip(&log_weights) {
            p.log_weight = *l;
        }
        report.n_eff = effective_sample_size(&weights);
        let m = self.particles.len();
        if report.n_eff < self.config.resampling.threshold * m as f64 {
            let u0: f64 = stream(seed, update, u64::MAX).random();
            let indices = systematic_resample(&weights, m, u0);
            let uniform = -(m as f64).ln();
            self.particles = indices
                .iter()
                .map(|&i| {
                    let mut p = self.particles[i].clone();
                    p.log_weight = uniform;
                    p
                })
                .collect();
            self.resamplings += 1;
            report.resampled = true;
        }

        let model = &self.beam_model;
        self.particles.par_iter_mut().for_each(|p| {
            p.grid
                .insert_scan(&(p.world_from_robot * robot_from_laser), scan, model);
        });
        report
    }

    fn initialize(&mut self, odom_from_robot: Pose2, robot_from_laser: Pose2, scan: &LaserScan) {
        // The world frame is the odometry frame at the first scan, so maps and
        // raw odometry can be overlaid.
        let world_from_robot = odom_from_robot;
        let resolution = self.config.grid.resolution;
        let mut grid = match &self.budget {
            Some(b) => OccupancyGrid::with_budget(resolution, b.clone()),
            None => OccupancyGrid::new(resolution),
        };
        grid.insert_scan(
            &(world_from_robot * robot_from_laser),
            scan,
            &self.beam_model,
        );
        let root = TrajectoryNode::child_of(None, world_from_robot, 0);
        let m = self.config.particles;
        let uniform = -(m as f64).ln();
        self.particles = (0..m)
            .map(|_| Particle {
                world_from_robot,
                log_weight: uniform,
                path_log_likelihood: 0.0,
                grid: grid.clone(),
                node: root.clone(),
            })
            .collect();
        self.update_odometry.push(odom_from_robot);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A robot in a 6 m square room, 360 beams.
    pub(crate) fn box_scan() -> LaserScan {
        let n = 360;
        let ranges = (0..n)
            .map(|i| {
                let b = -std::f64::consts::PI + i as f64 * std::f64::consts::TAU / n as f64;
                let (c, s) = (b.cos().abs(), b.sin().abs());
                (3.0 / c.max(s)) as f32
            })
            .collect();
        LaserScan {
            angle_start: -std::f64::consts::PI,
            angle_step: std::f64::consts::TAU / n as f64,
            ranges,
            no_return_range: 80.0,
        }
    }

    fn started() -> Rbpf {
        started_with(RbpfConfig::default().laser_odometry)
    }

    fn started_with(laser_odometry: crate::config::LaserOdometryConfig) -> Rbpf {
        let mut f = Rbpf::new(RbpfConfig {
            particles: 6,
            laser_odometry,
            ..RbpfConfig::default()
        })
        .unwrap();
        f.process(Pose2::IDENTITY, Pose2::IDENTITY, &box_scan());
        f
    }

    #[test]
    fn a_clone_shares_tiles_and_evolves_on_its_own() {
        let original = started();
        let mut copy = original.clone();
        let tile = |f: &Rbpf| {
            let (_, t) = f.particles()[0].grid.tiles().next().unwrap();
            Arc::as_ptr(t)
        };
        assert_eq!(tile(&original), tile(&copy));
        copy.process(Pose2::new(0.5, 0.0, 0.0), Pose2::IDENTITY, &box_scan());
        assert_eq!(copy.updates(), 2);
        assert_eq!(original.updates(), 1);
        assert_eq!(original.particles()[0].world_from_robot, Pose2::IDENTITY);
        assert_ne!(copy.particles()[0].world_from_robot, Pose2::IDENTITY);
    }

    #[test]
    fn reseeding_changes_the_draws_of_later_updates_only() {
        let step = |seed: Option<u64>| {
            let mut f = started();
            if let Some(s) = seed {
                f.reseed(s);
            }
            f.process(Pose2::new(0.5, 0.0, 0.0), Pose2::IDENTITY, &box_scan());
            f.particles()
                .iter()
                .map(|p| p.world_from_robot)
                .collect::<Vec<_>>()
        };
        assert_eq!(step(None), step(Some(1)));
        assert_ne!(step(None), step(Some(2)));
    }

    #[test]
    fn a_zero_threshold_never_resamples() {
        // Odometry says the robot drives 8 m; the scan says it stands still: the
        // particles' weights spread, and a threshold of 1 (resample whenever any
        // weight differs) resamples, while 0 never does. (Laser odometry would
        // see the robot stand still and never update, so it is off here.)
        let resamplings = |threshold: f64| {
            let mut f = started_with(crate::config::LaserOdometryConfig {
                enabled: false,
                ..Default::default()
            });
            f.set_resampling_threshold(threshold);
            for i in 1..20 {
                f.process(
                    Pose2::new(0.4 * i as f64, 0.0, 0.0),
                    Pose2::IDENTITY,
                    &box_scan(),
                );
            }
            f.resamplings()
        };
        assert!(resamplings(1.0) > 0);
        assert_eq!(resamplings(0.0), 0);
    }
}

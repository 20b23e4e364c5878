//! An exploration in the simulator: decide, drive the chosen path while mapping
//! with the full filter, decide again, until no reachable frontier is left or the
//! budget is spent.
//!
//! **Frames.** Paths are planned in the map frame (the most likely particle's).
//! The robot follows a path with its estimate of where it is at the decision:
//! the path is moved into the world by `world_from_robot_true ·
//! world_from_robot_estimated⁻¹`, then followed by the simulator's pure-pursuit
//! controller, so along one path the robot drifts exactly as its odometry-free
//! controller would. The simulator has no physics: a bumper stops the robot when
//! its footprint would touch a wall (`robot.radius_m`); it backs up until it is
//! clear and decides again.
//!
//! **Active loop closing.** On a loop-closing path the EMMI detector
//! ([`emslam_slam::detect::ExtremumDetector`], fed the EMMI at the decision and then
//! after every filter update of the path) stops the robot as soon as EMMI has
//! recovered from its minimum since the decision; if the target is reached
//! first, the robot goes on retracing its past trajectory from the target (the
//! most likely particle's path after that place) for up to `follow_max_m`, still
//! watching EMMI (Stachniss et al. 2004, with the paper's EMMI as the stop rule).
//!
//! **Determinism.** The odometry and laser noise come from one xoshiro256++
//! stream seeded with the seed and its 2¹²⁸-jump (as `emslam_sim::simulate`), the
//! filter from the filter's seed, predictions from per-(decision, candidate,
//! repetition) seeds: the same seed gives the same exploration on any number of
//! threads.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use emslam_core::cancel::Cancel;
use emslam_core::{OdometryNoise, Pose2};
use emslam_sim::{
    LaserConfig, OdometrySimulator, Path, PathFollower, RobotConfig, SimStep, SimulatedRun, World,
    simulate_scan,
};
use emslam_slam::detect::ExtremumDetector;
use emslam_slam::uncertainty::{UncertaintyConfig, measure};
use emslam_slam::{MappingSession, RbpfConfig};

use crate::ExploreError;
use crate::config::{ExploreConfig, Policy};
use crate::decide::{Decision, DecisionContext, decide};
use crate::targets::TargetKind;

/// Everything an exploration run is made of.
#[derive(Clone, Debug)]
pub struct Setup<'a> {
    /// The true world.
    pub world: &'a World,
    /// The robot's true starting pose (also the map frame's origin).
    pub start: Pose2,
    /// The laser.
    pub laser: LaserConfig,
    /// The odometry's true noise.
    pub odometry: OdometryNoise,
    /// The robot.
    pub robot: RobotConfig,
    /// The filter (its seed is used as given).
    pub filter: RbpfConfig,
    /// The exploration.
    pub explore: ExploreConfig,
    /// Who chooses.
    pub policy: Policy,
    /// Seed of the simulation's noise and of the predictions.
    pub seed: u64,
    /// Keep the predicted expected maps of this many best candidates per utility
    /// in the decisions handed to the observer (for pictures).
    pub keep_maps: usize,
}

/// How the robot's drive along one chosen path ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PathOutcome {
    /// It reached the end of the path.
    Reached,
    /// Loop closing: the EMMI detector fired.
    LoopClosed,
    /// The bumper stopped it.
    Bumped,
    /// It did not finish in the time allowed for the path.
    TimedOut,
    /// The exploration's budget ran out on the way.
    Budget,
}

/// Why the exploration ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// No reachable frontier was left: explored.
    Explored,
    /// Distance budget.
    Distance,
    /// Time budget.
    Time,
    /// Decision budget.
    Decisions,
    /// Several paths in a row ended without moving the robot.
    Stalled,
    /// Stopped from outside ([`explore_until`]'s cancellation flag).
    Interrupted,
}

impl Termination {
    /// Why the exploration ended, as the end of a sentence ("it …").
    pub fn describe(self) -> &'static str {
        match self {
            Termination::Explored => "explored every reachable frontier",
            Termination::Distance => "stopped at the distance budget",
            Termination::Time => "stopped at the time budget",
            Termination::Decisions => "stopped at the decision budget",
            Termination::Stalled => "stalled: several paths in a row did not move the robot",
            Termination::Interrupted => "was stopped from outside (Ctrl-C or SIGTERM)",
        }
    }
}

/// One executed decision.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Executed {
    /// Decision index.
    pub decision: usize,
    /// What the chosen target was.
    pub kind: TargetKind,
    /// Planned path length, metres.
    pub planned_m: f64,
    /// Distance actually driven (including loop-closing retracing), metres.
    pub driven_m: f64,
    /// How it ended.
    pub outcome: PathOutcome,
    /// Loop closing: the EMMI at the decision, then after every filter update of
    /// the path (what the stop rule saw). Empty for frontiers.
    pub emmi: Vec<f64>,
}

/// Observed area of the most likely map against the distance travelled.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct CoverageSample {
    /// Distance travelled, metres.
    pub distance_m: f64,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Area of the observed cells of the most likely particle's map, m².
    pub observed_m2: f64,
}

/// The result of an exploration.
#[derive(Debug)]
pub struct Exploration {
    /// Every scan with its odometry and its true pose.
    pub steps: Vec<SimStep>,
    /// The mapping session (the filter at the end, and a pose per scan).
    pub session: MappingSession,
    /// Every decision, without predicted maps.
    pub decisions: Vec<Decision>,
    /// What became of each chosen path.
    pub executed: Vec<Executed>,
    /// Coverage at each decision and at the end.
    pub coverage: Vec<CoverageSample>,
    /// Why it ended.
    pub termination: Termination,
    /// Where the bumper stopped the robot: its true pose and the clearance the
    /// next pose would have had, metres.
    pub bumps: Vec<(Pose2, f64)>,
}

impl Exploration {
    /// Distance travelled, metres.
    pub fn distance_m(&self) -> f64 {
        self.coverage.last().map_or(0.0, |c| c.distance_m)
    }

    /// The run as the simulator's type (for ground-truth revisits and writers).
    pub fn as_run(&self) -> SimulatedRun {
        SimulatedRun {
            steps: self.steps.clone(),
            completed: self.termination == Termination::Explored,
        }
    }

    /// Loop-closing paths that ended with the EMMI detector firing.
    pub fn loop_closures_detected(&self) -> usize {
        self.executed
            .iter()
            .filter(|e| e.outcome == PathOutcome::LoopClosed)
            .count()
    }

    /// Loop-closing paths driven.
    pub fn loop_closing_paths(&self) -> usize {
        self.executed
            .iter()
            .filter(|e| e.kind == TargetKind::LoopClosing)
            .count()
    }
}

/// Area of the observed cells of a grid, m².
pub fn observed_area_m2(grid: &emslam_core::OccupancyGrid) -> f64 {
    let cells: usize = grid
        .tiles()
        .map(|(_, t)| t.cells().iter().filter(|&&v| v != 0).count())
        .sum();
    cells as f64 * grid.resolution() * grid.resolution()
}

/// The simulated robot and its sensors, and the mapping session fed by them.
struct Rig<'a> {
    setup: &'a Setup<'a>,
    session: MappingSession,
    odometry: OdometrySimulator,
    odometry_rng: Xoshiro256PlusPlus,
    laser_rng: Xoshiro256PlusPlus,
    steps: Vec<SimStep>,
    true_pose: Pose2,
    distance_m: f64,
    time_s: f64,
    bumps: Vec<(Pose2, f64)>,
    /// EMMI after each filter update of the current loop-closing path.
    emmi_trace: Vec<f64>,
    cancel: &'a Cancel,
}

impl Rig<'_> {
    /// Records a scan at the current true pose and feeds it to the filter; returns
    /// whether the filter updated.
    fn record(&mut self) -> bool {
        let odom = if self.steps.is_empty() {
            self.odometry.odom_from_robot()
        } else {
            self.odometry.update(self.true_pose, &mut self.odometry_rng)
        };
        let robot_from_laser = self.setup.laser.offset;
        let scan = simulate_scan(
            self.setup.world,
            self.true_pose * robot_from_laser,
            &self.setup.laser,
            &mut self.laser_rng,
        );
        let report = self.session.process(odom, robot_from_laser, &scan);
        self.steps.push(SimStep {
            timestamp: self.time_s,
            scan,
            odom_from_robot: odom,
            world_from_robot: self.true_pose,
            robot_from_laser,
        });
        report.update.is_some()
    }

    fn odom_now(&self) -> Pose2 {
        self.odometry.odom_from_robot()
    }

    fn over_budget(&self) -> Option<Termination> {
        let b = &self.setup.explore.budget;
        if self.cancel.is_cancelled() {
            Some(Termination::Interrupted)
        } else if self.distance_m >= b.max_distance_m {
            Some(Termination::Distance)
        } else if self.time_s >= b.max_time_s {
            Some(Termination::Time)
        } else {
            None
        }
    }

    fn coverage(&self) -> CoverageSample {
        CoverageSample {
            distance_m: self.distance_m,
            time_s: self.time_s,
            observed_m2: self
                .session
                .filter()
                .best()
                .map_or(0.0, |b| observed_area_m2(&b.grid)),
        }
    }

    /// The bumper's recovery: backs straight up, a scan period at a time, while
    /// that moves the footprint away from the wall, until it is 10 cm clear (at
    /// most six periods).
    fn back_off(&mut self) {
        let robot = &self.setup.robot;
        let period = 1.0 / robot.scan_hz;
        let step = (0.5 * robot.max_speed_mps * period).min(0.1);
        let clearance = |p: Pose2| self.setup.world.distance_to_nearest([p.x, p.y]);
        for _ in 0..6 {
            let next = self.true_pose * Pose2::new(-step, 0.0, 0.0);
            let (now, then) = (clearance(self.true_pose), clearance(next));
            if then <= now {
                break;
            }
            self.distance_m += step;
            self.true_pose = next;
            self.time_s += period;
            self.record();
            if then >= robot.radius_m + 0.1 {
                break;
            }
        }
    }

    /// Drives `points` (world frame) until the end, the bumper, the budget, or —
    /// with a detector — the detector firing after a filter update.
    fn drive(
        &mut self,
        points: &[[f64; 2]],
        mut detector: Option<&mut ExtremumDetector>,
        time_allowed_s: f64,
    ) -> Result<(PathOutcome, f64), ExploreError> {
        let robot = &RobotConfig {
            lookahead_m: self.setup.explore.planner.lookahead_m,
            ..self.setup.robot.clone()
        };
        let (substeps, dt) = robot.substeps();
        let period = 1.0 / robot.scan_hz;
        let mut follower =
            PathFollower::new(Path::new(points, 1, false), robot.clone(), self.true_pose);
        let (start_distance, start_time) = (self.distance_m, self.time_s);
        let measure_cfg = UncertaintyConfig::default();
        loop {
            if follower.is_finished() {
                return Ok((PathOutcome::Reached, self.distance_m - start_distance));
            }
            if self.over_budget().is_some() {
                return Ok((PathOutcome::Budget, self.distance_m - start_distance));
            }
            if self.time_s - start_time > time_allowed_s {
                return Ok((PathOutcome::TimedOut, self.distance_m - start_distance));
            }
            for _ in 0..substeps {
                follower.tick(dt);
            }
            let next = follower.world_from_robot();
            // The bumper stops motion that would bring the footprint into a wall;
            // moving away from one (leaving after a bump) is allowed.
            let clearance = self.setup.world.distance_to_nearest([next.x, next.y]);
            if clearance < robot.radius_m
                && clearance
                    < self
                        .setup
                        .world
                        .distance_to_nearest([self.true_pose.x, self.true_pose.y])
            {
                self.bumps.push((self.true_pose, clearance));
                return Ok((PathOutcome::Bumped, self.distance_m - start_distance));
            }
            self.distance_m += self.true_pose.between(&next).translation_norm();
            self.true_pose = next;
            self.time_s += period;
            let updated = self.record();
            if let (true, Some(d)) = (updated, detector.as_deref_mut()) {
                let m = measure(self.session.filter(), &measure_cfg)
                    .map_err(|e| ExploreError::Measure(e.to_string()))?;
                self.emmi_trace.push(m.emmi);
                if d.push(m.emmi).is_some() {
                    return Ok((PathOutcome::LoopClosed, self.distance_m - start_distance));
                }
            }
        }
    }
}

/// Runs an exploration; `on_decision` sees every decision (with the filter it was
/// made on) before the robot acts on it, and may fail the run (e.g. when it cannot
/// write a picture).
pub fn explore(
    setup: &Setup<'_>,
    on_decision: &mut dyn FnMut(&Decision, &emslam_slam::Rbpf) -> Result<(), ExploreError>,
) -> Result<Exploration, ExploreError> {
    explore_until(setup, &Cancel::new(), on_decision)
}

/// [`explore`] that also stops, with [`Termination::Interrupted`] and everything
/// done so far, once `cancel` is set (checked at every simulated scan and before
/// every decision).
pub fn explore_until(
    setup: &Setup<'_>,
    cancel: &Cancel,
    on_decision: &mut dyn FnMut(&Decision, &emslam_slam::Rbpf) -> Result<(), ExploreError>,
) -> Result<Exploration, ExploreError> {
    setup.explore.validate()?;
    setup
        .robot
        .validate()
        .map_err(|(f, why)| ExploreError::Config(format!("{f} {why}")))?;
    setup
        .laser
        .validate()
        .map_err(|(f, why)| ExploreError::Config(format!("{f} {why}")))?;
    if !setup.start.is_finite() {
        return Err(ExploreError::Config("the start pose must be finite".into()));
    }
    let session = MappingSession::new(setup.filter.clone())
        .map_err(|e| ExploreError::Config(e.to_string()))?;
    let odometry_rng = Xoshiro256PlusPlus::seed_from_u64(setup.seed);
    let mut laser_rng = odometry_rng.clone();
    laser_rng.jump();
    let mut rig = Rig {
        setup,
        session,
        odometry: OdometrySimulator::new(setup.odometry, setup.start, setup.start),
        odometry_rng,
        laser_rng,
        steps: Vec::new(),
        true_pose: setup.start,
        distance_m: 0.0,
        time_s: 0.0,
        bumps: Vec::new(),
        emmi_trace: Vec::new(),
        cancel,
    };
    rig.record();

    let mut decisions = Vec::new();
    let mut executed = Vec::new();
    let mut coverage = Vec::new();
    let mut visited: Vec<[f64; 2]> = Vec::new();
    let mut stalls = 0usize;
    let robot_from_laser = setup.laser.offset;
    let termination = loop {
        if let Some(t) = rig.over_budget() {
            break t;
        }
        if decisions.len() >= setup.explore.budget.max_decisions {
            break Termination::Decisions;
        }
        if stalls >= 5 {
            break Termination::Stalled;
        }
        coverage.push(rig.coverage());
        let ctx = DecisionContext {
            config: &setup.explore,
            laser: &setup.laser,
            policy: setup.policy,
            seed: setup.seed,
            visited: &visited,
            keep_maps: setup.keep_maps,
        };
        let mut decision = decide(
            rig.session.filter(),
            rig.odom_now(),
            robot_from_laser,
            decisions.len(),
            &ctx,
        )?;
        on_decision(&decision, rig.session.filter())?;
        for c in &mut decision.candidates {
            c.predicted_em = None;
        }
        let Some(chosen) = decision.chosen else {
            decisions.push(decision);
            break Termination::Explored;
        };
        let cand = decision.candidates[chosen].candidate.clone();
        let index = decision.index;
        let estimated = decision.world_from_robot;
        let emmi_at_decision = decision.before.map(|m| m.emmi);
        let past = rig
            .session
            .filter()
            .best()
            .map(|b| b.node.path())
            .unwrap_or_default();
        decisions.push(decision);

        // The path in the world frame, as the robot's controller sees it.
        let world_from_map = rig.true_pose * estimated.inverse();
        let mut points: Vec<[f64; 2]> = cand
            .path
            .points
            .iter()
            .map(|p| world_from_map.transform_point(*p))
            .collect();
        points[0] = [rig.true_pose.x, rig.true_pose.y];
        let mut detector = None;
        if let (TargetKind::LoopClosing, Some((update, _))) = (cand.kind, cand.past_place) {
            // Retrace the old path after the target, up to follow_max_m.
            let mut travelled = 0.0;
            let mut last = cand.target;
            for (_, pose) in past.iter().filter(|(u, _)| *u > update) {
                let p = [pose.x, pose.y];
                travelled += (p[0] - last[0]).hypot(p[1] - last[1]);
                if travelled > setup.explore.loop_closing.follow_max_m {
                    break;
                }
                points.push(world_from_map.transform_point(p));
                last = p;
            }
            let mut d = ExtremumDetector::new(setup.explore.loop_closing.detector)
                .map_err(|e| ExploreError::Config(e.to_string()))?;
            // The EMMI when the robot decided to close the loop is the first
            // reference: the recovery is measured from there.
            if let Some(emmi) = emmi_at_decision {
                d.push(emmi);
            }
            detector = Some(d);
        }
        let path_len: f64 = points
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum();
        // Generous: turning in place, slowing at corners.
        let allowed = 3.0 * path_len / setup.robot.max_speed_mps + 30.0;
        rig.emmi_trace.clear();
        if detector.is_some() {
            rig.emmi_trace.extend(emmi_at_decision);
        }
        let (outcome, driven) = rig.drive(&points, detector.as_mut(), allowed)?;
        if outcome == PathOutcome::Bumped {
            rig.back_off();
        }
        if cand.kind == TargetKind::Frontier
            && matches!(outcome, PathOutcome::Reached | PathOutcome::Bumped)
        {
            visited.push(cand.target);
        }
        stalls = if driven < 0.05 { stalls + 1 } else { 0 };
        executed.push(Executed {
            decision: index,
            kind: cand.kind,
            planned_m: cand.path.length_m,
            driven_m: driven,
            outcome,
            emmi: std::mem::take(&mut rig.emmi_trace),
        });
    };
    coverage.push(rig.coverage());
    Ok(Exploration {
        steps: rig.steps,
        session: rig.session,
        decisions,
        executed,
        coverage,
        termination,
        bumps: rig.bumps,
    })
}

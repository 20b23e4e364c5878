//! Running a scenario: the robot drives, the sensors record, the truth is kept.
//!
//! [`simulate`] turns a [`Scenario`] into a [`SimulatedRun`]: one [`SimStep`] per
//! scan, each with the noisy scan, the noisy odometry and the true pose. A run is a
//! pure function of its scenario: the seed starts one xoshiro256++ stream for the
//! odometry, and the laser's stream is the same generator jumped 2¹²⁸ draws ahead,
//! so the two never overlap and changing how one is used (more beams, no odometry
//! noise) leaves the other's draws unchanged.

use emslam_core::{LaserScan, Pose2};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::robot::{Path, drive};
use crate::scenario::{Scenario, ScenarioError, WorldSpec};
use crate::sensor::{OdometrySimulator, simulate_scan};
use crate::world::builtin::builtin;
use crate::world::{World, WorldError};

/// Why a run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The world could not be built (an unreadable image, bad geometry).
    #[error(transparent)]
    World(#[from] WorldError),
}

/// What the robot recorded at one scan, with the truth beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct SimStep {
    /// Seconds since the start of the run.
    pub timestamp: f64,
    /// The laser scan, in the laser frame.
    pub scan: LaserScan,
    /// The odometry reading. The odometry frame is the world frame at the start
    /// (`odom_from_robot == world_from_robot` at step 0), so drift reads directly as
    /// the difference of the two.
    pub odom_from_robot: Pose2,
    /// Ground truth.
    pub world_from_robot: Pose2,
    /// Where the laser sits on the robot.
    pub robot_from_laser: Pose2,
}

/// A simulated run: the recorded steps, one per scan.
#[derive(Clone, Debug, PartialEq)]
pub struct SimulatedRun {
    /// The steps, in time order.
    pub steps: Vec<SimStep>,
    /// True when the robot finished its path before the scenario's time cap.
    pub completed: bool,
}

/// A return of the robot to a place it had left: ground truth for loop closing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopClosure {
    /// The first step of the return.
    pub step: usize,
    /// The earlier step it returns to (the nearest such, in position).
    pub revisited_step: usize,
    /// Travel between the two, metres.
    pub travelled_between_m: f64,
}

/// Ground-truth revisits of a run, from [`SimulatedRun::loop_closures`].
#[derive(Clone, Debug, PartialEq)]
pub struct LoopClosures {
    /// Each return, in time order.
    pub events: Vec<LoopClosure>,
    /// Distance travelled from the start up to each step, metres.
    pub distance_travelled_m: Vec<f64>,
}

/// Builds the world a scenario names.
pub fn build_world(spec: &WorldSpec) -> Result<World, SimError> {
    match spec {
        WorldSpec::Builtin {
            name,
            radius: Some(r),
        } if name == "circle" => Ok(World::circle(*r)?),
        WorldSpec::Builtin { name, .. } => builtin(name).ok_or_else(|| {
            ScenarioError::Invalid {
                field: "world.name".into(),
                reason: format!("is {name:?}, not a built-in world"),
            }
            .into()
        }),
        WorldSpec::Image {
            path,
            resolution,
            origin,
        } => Ok(World::from_image_file(path, *resolution, *origin)?),
    }
}

/// Runs a scenario, building its world first.
pub fn simulate(scenario: &Scenario) -> Result<SimulatedRun, SimError> {
    scenario.validate()?;
    let world = build_world(&scenario.world)?;
    simulate_in(scenario, &world)
}

/// Runs a scenario in a world already built (to share one world among many runs).
pub fn simulate_in(scenario: &Scenario, world: &World) -> Result<SimulatedRun, SimError> {
    scenario.validate()?;
    let waypoints = scenario.path.resolve_waypoints()?;
    let start = scenario.path.start_pose()?;
    let path = Path::new(&waypoints, scenario.path.laps, scenario.path.closed);
    let trajectory = drive(path, &scenario.robot, start, scenario.duration_s);

    let mut odometry_rng = Xoshiro256PlusPlus::seed_from_u64(scenario.seed);
    let mut laser_rng = odometry_rng.clone();
    laser_rng.jump();

    let robot_from_laser = scenario.laser.offset;
    let mut odometry = OdometrySimulator::new(scenario.odometry, start, start);
    let steps = trajectory
        .samples
        .iter()
        .enumerate()
        .map(|(i, sample)| {
            let world_from_robot = sample.world_from_robot;
            let odom_from_robot = if i == 0 {
                odometry.odom_from_robot()
            } else {
                odometry.update(world_from_robot, &mut odometry_rng)
            };
            let scan = simulate_scan(
                world,
                world_from_robot * robot_from_laser,
                &scenario.laser,
                &mut laser_rng,
            );
            SimStep {
                timestamp: sample.t_s,
                scan,
                odom_from_robot,
                world_from_robot,
                robot_from_laser,
            }
        })
        .collect();
    Ok(SimulatedRun {
        steps,
        completed: trajectory.completed,
    })
}

impl SimulatedRun {
    /// Distance travelled (true path) from the start up to each step, metres.
    pub fn distance_travelled(&self) -> Vec<f64> {
        let mut acc = 0.0;
        let mut out = Vec::with_capacity(self.steps.len());
        for (i, s) in self.steps.iter().enumerate() {
            if i > 0 {
                acc += self.steps[i - 1]
                    .world_from_robot
                    .between(&s.world_from_robot)
                    .translation_norm();
            }
            out.push(acc);
        }
        out
    }

    /// Odometry error in position at each step: the distance between where the
    /// odometry says the robot is and where it is, metres.
    pub fn odometry_drift(&self) -> Vec<f64> {
        self.steps
            .iter()
            .map(|s| {
                (s.odom_from_robot.x - s.world_from_robot.x)
                    .hypot(s.odom_from_robot.y - s.world_from_robot.y)
            })
            .collect()
    }

    /// Ground-truth loop closures: the steps at which the robot comes back within
    /// `revisit_radius_m` of a position it occupied at least `min_separation_m` of
    /// travel earlier.
    ///
    /// Consecutive revisiting steps form one return, reported at its first step
    /// (the "true loop-closure step" of the paper's Fig. 8), with the nearest
    /// earlier step it revisits. Revisits are of position only: heading is ignored,
    /// as a place is the same place whichever way the robot faces.
    pub fn loop_closures(&self, min_separation_m: f64, revisit_radius_m: f64) -> LoopClosures {
        let travelled = self.distance_travelled();
        let xy: Vec<[f64; 2]> = self
            .steps
            .iter()
            .map(|s| [s.world_from_robot.x, s.world_from_robot.y])
            .collect();
        let mut events = Vec::new();
        let mut in_return = false;
        for i in 0..xy.len() {
            // Earlier steps at least `min_separation_m` of travel back; `travelled` is
            // non-decreasing, so they form a prefix.
            let eligible = travelled.partition_point(|&d| d <= travelled[i] - min_separation_m);
            let nearest = (0..eligible)
                .map(|j| (j, (xy[i][0] - xy[j][0]).hypot(xy[i][1] - xy[j][1])))
                .filter(|&(_, d)| d <= revisit_radius_m)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match nearest {
                Some((j, _)) if !in_return => {
                    events.push(LoopClosure {
                        step: i,
                        revisited_step: j,
                        travelled_between_m: travelled[i] - travelled[j],
                    });
                    in_return = true;
                }
                Some(_) => {}
                None => in_return = false,
            }
        }
        LoopClosures {
            events,
            distance_travelled_m: travelled,
        }
    }
}

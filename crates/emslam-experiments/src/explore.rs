//! Explorations of a simulated world (`emslam_explore`) run to the end and scored:
//! the most likely map against the world, the trajectory against the truth, and
//! the true revisits — what `emslam explore` reports and `figure exploration`
//! compares across policies.

use std::path::Path;
use std::time::Instant;

use anyhow::Context;

use emslam_core::Pose2;
use emslam_core::cancel::Cancel;
use emslam_core::evaluation::{AbsoluteTrajectoryErrors, Alignment};
use emslam_explore::{Decision, Exploration, ExploreConfig, Policy, Setup, explore_until};
use emslam_io::mapimage;
use emslam_io::trajectory::Stamped;
use emslam_sim::{Scenario, World};
use emslam_slam::RbpfConfig;

use crate::evaluation::{DEFAULT_TOLERANCE_CELLS, ate, score_with};
use crate::mapscore::MapScore;

/// One exploration with its scores.
pub struct Scored {
    /// The run.
    pub exploration: Exploration,
    /// The most likely map against the world.
    pub map: MapScore,
    /// Its trajectory against the truth (best rigid alignment).
    pub ate: AbsoluteTrajectoryErrors,
    /// Ground-truth returns to places left ≥ 30 m of travel earlier.
    pub true_revisits: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
}

/// The filter of an exploration: the defaults with `particles`, `resolution`, `seed`.
pub fn filter_config(particles: usize, resolution: f64, seed: u64) -> anyhow::Result<RbpfConfig> {
    let mut c = RbpfConfig {
        particles,
        seed,
        ..RbpfConfig::default()
    };
    c.grid.resolution = resolution;
    c.validate().context("invalid filter parameters")?;
    Ok(c)
}

/// The estimate and the truth per scan, stamped.
pub fn trajectories(e: &Exploration) -> (Vec<Stamped>, Vec<Stamped>) {
    let estimate = e
        .steps
        .iter()
        .zip(e.session.corrected_trajectory())
        .map(|(s, pose)| Stamped {
            timestamp: s.timestamp,
            pose,
        })
        .collect();
    let truth = e
        .steps
        .iter()
        .map(|s| Stamped {
            timestamp: s.timestamp,
            pose: s.world_from_robot,
        })
        .collect();
    (estimate, truth)
}

/// The simulator and filter set-up of one exploration of `world`.
pub fn setup<'a>(
    world: &'a World,
    start: Pose2,
    scenario: &Scenario,
    filter: RbpfConfig,
    config: &ExploreConfig,
    policy: Policy,
    seed: u64,
) -> Setup<'a> {
    Setup {
        world,
        start,
        laser: scenario.laser.clone(),
        odometry: scenario.odometry,
        robot: scenario.robot.clone(),
        filter,
        explore: config.clone(),
        policy,
        seed,
        keep_maps: 0,
    }
}

/// Runs one exploration and scores it; with `pictures`, writes a picture per
/// decision there. `cancel` stops the exploration at its next scan or decision;
/// the run so far is then scored, with [`emslam_explore::Termination::Interrupted`].
pub fn run_scored(
    setup: Setup<'_>,
    pictures: Option<&Path>,
    cancel: &Cancel,
) -> anyhow::Result<Scored> {
    run_scored_observing(setup, pictures, cancel, &mut |_, _| {})
}

/// As [`run_scored`], calling `on_decision` with every decision and the filter it
/// was made on.
pub fn run_scored_observing(
    mut setup: Setup<'_>,
    pictures: Option<&Path>,
    cancel: &Cancel,
    on_decision: &mut dyn FnMut(&Decision, &emslam_slam::Rbpf),
) -> anyhow::Result<Scored> {
    let started = Instant::now();
    setup.keep_maps = if pictures.is_some() { 2 } else { 0 };
    let mut observer =
        |d: &Decision, f: &emslam_slam::Rbpf| -> Result<(), emslam_explore::ExploreError> {
            on_decision(d, f);
            if let Some(dir) = pictures {
                let path = dir.join(format!("decision_{:03}.png", d.index));
                crate::decision_picture::write(&path, d, f)
                    .map_err(|e| emslam_explore::ExploreError::Observer(format!("{e:#}")))?;
            }
            Ok(())
        };
    let exploration = explore_until(&setup, cancel, &mut observer)?;
    score(setup.world, setup.start, exploration, started)
}

/// Scores a finished exploration against its world.
pub fn score(
    world: &World,
    start: Pose2,
    exploration: Exploration,
    started: Instant,
) -> anyhow::Result<Scored> {
    let best = exploration
        .session
        .filter()
        .best()
        .context("the exploration processed no scan")?;
    let image = mapimage::image_from_grid(&best.grid, 10).context("the map is empty")?;
    let map = score_with(
        &image,
        world,
        start,
        Pose2::IDENTITY,
        DEFAULT_TOLERANCE_CELLS,
        None,
    )?;
    let (estimate, truth) = trajectories(&exploration);
    let ate = ate(&estimate, &truth, Alignment::BestRigid)?;
    let true_revisits = exploration.as_run().loop_closures(30.0, 2.0).events.len();
    Ok(Scored {
        exploration,
        map,
        ate,
        true_revisits,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

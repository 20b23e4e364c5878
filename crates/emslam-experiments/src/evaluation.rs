//! How good a trajectory or a map is, against ground truth:
//!
//! * the relative-pose error of a trajectory file against ground-truth relations
//!   (Kümmerle et al. 2009), for real logs ([`evaluate`]);
//! * the absolute trajectory error against the true pose at every scan, after the
//!   best rigid alignment ([`ate`], truth from [`read_truth`]);
//! * the cells of a map that contradict a simulated world's exact geometry
//!   ([`score_with`], [`map_error`]; the rule is [`crate::mapscore`]'s).

use std::path::Path;

use anyhow::Context;

use emslam_core::Pose2;
use emslam_core::evaluation::{
    AbsoluteTrajectoryErrors, Alignment, PoseRelation, RelationErrors, absolute_trajectory_errors,
    relative_pose_errors,
};
use emslam_io::carmen::{ReadOptions, read_log};
use emslam_io::relations::read_relations;
use emslam_io::trajectory::{Stamped, read_trajectory};

use crate::mapscore::{
    MapScore, WorldTruth, error_picture, read_map, score_map, score_map_with_picture,
};

/// Timestamps of a relation and of a trajectory entry match within this, seconds.
pub const TIMESTAMP_TOLERANCE_S: f64 = 1e-4;

/// Default near-wall band of map scoring, cells: two cells of 5 cm are the 0.10 m
/// pose accuracy a correct map is held to, so walls drawn one cell off by a pose
/// error that small are not counted twice (the trajectory error measures it), while
/// a wall doubled by a failed loop closure, a metre off, is.
pub const DEFAULT_TOLERANCE_CELLS: f64 = 2.0;

/// Scores a trajectory file against a relations file.
///
/// # Errors
/// Unreadable files, and a trajectory of which no pose matches the relations'
/// timestamps (a score over no relation would read as a perfect one).
pub fn evaluate(trajectory: &Path, relations_file: &Path) -> anyhow::Result<RelationErrors> {
    let poses = read_trajectory(trajectory)?;
    let relations = read_relations(relations_file)?;
    let poses: Vec<_> = poses.iter().map(|s| (s.timestamp, s.pose)).collect();
    let relations: Vec<PoseRelation> = relations
        .iter()
        .map(|r| PoseRelation {
            t1: r.t1,
            t2: r.t2,
            delta: r.delta,
        })
        .collect();
    let errors = relative_pose_errors(&poses, &relations, TIMESTAMP_TOLERANCE_S);
    anyhow::ensure!(
        errors.matched > 0,
        "none of the {} relations in {} has both its timestamps among the {} poses of {} \
         (within {TIMESTAMP_TOLERANCE_S} s): are they of the same log?{}",
        errors.total,
        relations_file.display(),
        poses.len(),
        trajectory.display(),
        match (poses.first(), relations.first()) {
            (Some(p), Some(r)) => format!(
                " The trajectory starts at t = {:.6}, the first relation is at t = {:.6}.",
                p.0, r.t1
            ),
            _ => String::new(),
        }
    );
    Ok(errors)
}

/// Ground truth from a `timestamp x y theta` file or from the TRUEPOS lines of a
/// CARMEN log (plain or compressed), whichever the file is.
pub fn read_truth(path: &Path) -> anyhow::Result<Vec<Stamped>> {
    let as_trajectory = read_trajectory(path);
    if let Ok(poses) = &as_trajectory
        && !poses.is_empty()
    {
        return Ok(poses.clone());
    }
    match read_log(path, &ReadOptions::default()) {
        Ok(log) if !log.true_poses.is_empty() => Ok(log
            .true_poses
            .iter()
            .map(|t| Stamped {
                timestamp: t.timestamp,
                pose: t.world_from_robot,
            })
            .collect()),
        Ok(_) => anyhow::bail!(
            "{}: a CARMEN log without TRUEPOS lines holds no ground truth",
            path.display()
        ),
        Err(log_error) => match as_trajectory {
            Ok(_) => anyhow::bail!("{}: no poses in the file", path.display()),
            Err(e) => Err(anyhow::anyhow!(
                "{}: neither a trajectory ({e}) nor a CARMEN log ({log_error})",
                path.display()
            )),
        },
    }
}

/// The absolute trajectory error of `estimate` against `truth`.
pub fn ate(
    estimate: &[Stamped],
    truth: &[Stamped],
    alignment: Alignment,
) -> anyhow::Result<AbsoluteTrajectoryErrors> {
    let pairs = |v: &[Stamped]| v.iter().map(|s| (s.timestamp, s.pose)).collect::<Vec<_>>();
    absolute_trajectory_errors(
        &pairs(estimate),
        &pairs(truth),
        TIMESTAMP_TOLERANCE_S,
        alignment,
    )
    .with_context(|| {
        format!("no pose of the trajectory has a true pose within {TIMESTAMP_TOLERANCE_S} s")
    })
}

/// Scores a map file against a world (name or scenario file); with
/// `error_image`, also writes the picture of its errors there.
pub fn map_error(
    map: &Path,
    world: &str,
    world_from_map: Pose2,
    tolerance_cells: f64,
    error_image: Option<&Path>,
) -> anyhow::Result<MapScore> {
    let img = read_map(map)?;
    let (world, start, _) = crate::simulation::load_world(world)?;
    score_with(
        &img,
        &world,
        start,
        world_from_map,
        tolerance_cells,
        error_image,
    )
}

/// Scores a map image against a world whose free side holds `start`; with
/// `error_image`, also writes the picture of its errors there.
pub fn score_with(
    img: &emslam_io::mapimage::MapImage,
    world: &emslam_sim::World,
    start: Pose2,
    world_from_map: Pose2,
    tolerance_cells: f64,
    error_image: Option<&Path>,
) -> anyhow::Result<MapScore> {
    anyhow::ensure!(
        tolerance_cells.is_finite() && (0.0..=10.0).contains(&tolerance_cells),
        "--tolerance must be in [0, 10] cells, got {tolerance_cells}"
    );
    // The reach of the distance index only has to cover the tolerance band.
    let reach = (tolerance_cells * img.resolution).max(img.resolution);
    let truth = WorldTruth::new(world, [start.x, start.y], reach)?;
    let Some(path) = error_image else {
        return score_map(img, &truth, world_from_map, tolerance_cells);
    };
    let (score, verdicts) = score_map_with_picture(img, &truth, world_from_map, tolerance_cells)?;
    error_picture(img, &score, &verdicts)?
        .write_png(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(score)
}

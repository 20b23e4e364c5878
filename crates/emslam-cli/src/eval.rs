//! `emslam eval`: the relative-pose error of a trajectory against relations.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use emslam_core::evaluation::{PoseRelation, RelationErrors, relative_pose_errors};
use emslam_io::relations::read_relations;
use emslam_io::trajectory::read_trajectory;

/// Timestamps of a relation and of a trajectory entry match within this, seconds.
pub const TIMESTAMP_TOLERANCE_S: f64 = 1e-4;

/// Arguments of `emslam eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Trajectory: lines of `timestamp x y theta`.
    pub trajectory: PathBuf,
    /// Relations: lines of `t1 t2 dx dy dz droll dpitch dyaw`.
    pub relations: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Scores a trajectory file against a relations file.
pub fn evaluate(
    trajectory: &std::path::Path,
    relations: &std::path::Path,
) -> anyhow::Result<RelationErrors> {
    let poses = read_trajectory(trajectory)?;
    let relations = read_relations(relations)?;
    let poses: Vec<_> = poses.iter().map(|s| (s.timestamp, s.pose)).collect();
    let relations: Vec<PoseRelation> = relations
        .iter()
        .map(|r| PoseRelation {
            t1: r.t1,
            t2: r.t2,
            delta: r.delta,
        })
        .collect();
    Ok(relative_pose_errors(
        &poses,
        &relations,
        TIMESTAMP_TOLERANCE_S,
    ))
}

/// Runs `emslam eval`; exits 1 when a relation has no matching poses.
pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let e = evaluate(&args.trajectory, &args.relations)
        .with_context(|| format!("evaluating {}", args.trajectory.display()))?;
    if args.json {
        let v = serde_json::json!({
            "matched": e.matched,
            "total": e.total,
            "translation_m": {"mean": e.translation_m.mean, "std": e.translation_m.std},
            "rotation_deg": {"mean": e.rotation_deg.mean, "std": e.rotation_deg.std},
            "translation_sq_m2": e.translation_sq_m2,
            "rotation_sq_deg2": e.rotation_sq_deg2,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("matched {}/{} relations", e.matched, e.total);
        println!(
            "translational error {:.4} ± {:.4} m   (mean squared {:.5} m²)",
            e.translation_m.mean, e.translation_m.std, e.translation_sq_m2
        );
        println!(
            "rotational error    {:.3} ± {:.3} deg (mean squared {:.3} deg²)",
            e.rotation_deg.mean, e.rotation_deg.std, e.rotation_sq_deg2
        );
        if let Some((t, r)) = e.worst {
            println!(
                "worst relation      {:.4} m between t = {:.6} and {:.6}",
                t, r.t1, r.t2
            );
        }
    }
    if let Some(r) = e.first_unmatched {
        eprintln!(
            "error: {} of {} relations have no trajectory pose within {} s (first: t1 = {:.6}, t2 = {:.6})",
            e.total - e.matched,
            e.total,
            TIMESTAMP_TOLERANCE_S,
            r.t1,
            r.t2
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

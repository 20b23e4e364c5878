//! `emslam eval`: how good a trajectory or a map is.
//!
//! Three measures, chosen by what is given:
//!
//! * `TRAJECTORY RELATIONS`: the relative-pose error against ground-truth
//!   relations (Kümmerle et al. 2009), for real logs;
//! * `TRAJECTORY --truth TRUTH`: the absolute trajectory error against the true
//!   pose at every scan (a `timestamp x y theta` file such as the `.truth.txt` of
//!   `emslam simulate`, or a CARMEN log with `TRUEPOS` lines), after the best rigid
//!   alignment;
//! * `--map MAP --world WORLD`: the cells of a map that contradict the world's
//!   exact geometry (see [`emslam_experiments::mapscore`]); with `--align-map` (which needs
//!   `TRAJECTORY --truth`) the map is first moved by the trajectory's alignment,
//!   for maps whose frame is not the world's.
//!
//! The last two combine in one call; the first stands alone.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{ArgGroup, Args};

use emslam_core::Pose2;
use emslam_core::evaluation::{AbsoluteTrajectoryErrors, Alignment};
/// The relations score, for `emslam bench` too.
pub use emslam_experiments::evaluation::evaluate;
use emslam_experiments::evaluation::{
    DEFAULT_TOLERANCE_CELLS, TIMESTAMP_TOLERANCE_S, ate, map_error, read_truth,
};
use emslam_experiments::mapscore::MapScore;
use emslam_io::trajectory::read_trajectory;

/// Arguments of `emslam eval`.
#[derive(Args, Debug)]
#[command(
    group(ArgGroup::new("reference").args(["relations", "truth", "map"]).required(true).multiple(true)),
    override_usage = "emslam eval TRAJECTORY RELATIONS [--json]\n       \
        emslam eval TRAJECTORY --truth TRUTH [--map MAP --world WORLD [--align-map]] [OPTIONS]\n       \
        emslam eval --map MAP --world WORLD [OPTIONS]",
    after_help = "\
Modes:
  emslam eval TRAJECTORY RELATIONS          relative-pose error (Kuemmerle et al. 2009)
  emslam eval TRAJECTORY --truth TRUTH      absolute trajectory error (after the best
                                            rigid alignment, no scale)
  emslam eval --map MAP.yaml --world WORLD  map cells contradicting the world
The last two combine. TRUTH is a `timestamp x y theta` file or a CARMEN log with
TRUEPOS lines; poses match when their timestamps are within 1e-4 s. WORLD is a
built-in world (loop, rooms, circle, branches) or a scenario TOML file.

Map scoring: every observed cell is judged at its centre. Within --tolerance cells
(default 2) of a wall either label is accepted; elsewhere a cell the map calls
occupied where the world is free, or free where the world is solid, is an error.
The error rate is errors over observed cells. The map frame is taken as the world frame, which holds
for logs from `emslam simulate` (the filter's world frame is the odometry frame at
the first scan, and the simulated odometry starts at the true pose); --align-map
moves the map by the trajectory's alignment instead.

Exit status: 0, or 1 when a relation or pose has no match in TRAJECTORY.")]
pub struct EvalArgs {
    /// Trajectory: lines of `timestamp x y theta`.
    pub trajectory: Option<PathBuf>,
    /// Relations: lines of `t1 t2 dx dy dz droll dpitch dyaw`.
    #[arg(requires = "trajectory")]
    pub relations: Option<PathBuf>,
    /// Ground truth for the absolute trajectory error: a `timestamp x y theta`
    /// file or a CARMEN log with TRUEPOS lines.
    #[arg(long, requires = "trajectory", conflicts_with = "relations")]
    pub truth: Option<PathBuf>,
    /// A map_server map (YAML, or an image with a sidecar YAML) to score against
    /// the world.
    #[arg(long, requires = "world", conflicts_with = "relations")]
    pub map: Option<PathBuf>,
    /// The world the map is scored against: a built-in world or a scenario file.
    #[arg(long, requires = "map", value_name = "NAME|SCENARIO")]
    pub world: Option<String>,
    /// Move the map into the world by the alignment of TRAJECTORY to --truth.
    #[arg(long, requires_all = ["map", "truth"])]
    pub align_map: bool,
    /// Also write the map with its errors marked (false occupied red, false free
    /// blue) as a PNG.
    #[arg(long, requires = "map", value_name = "PNG")]
    pub error_image: Option<PathBuf>,
    /// Near-wall band of map scoring in which either label is accepted, cells.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE_CELLS, value_name = "CELLS")]
    pub tolerance: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The absolute trajectory error as JSON.
pub fn ate_json(e: &AbsoluteTrajectoryErrors) -> serde_json::Value {
    let a = e.truth_from_estimate;
    let stats = |s: &emslam_core::evaluation::ErrorStats| serde_json::json!({"rms": s.rms, "mean": s.mean, "median": s.median, "max": s.max});
    serde_json::json!({
        "matched": e.matched,
        "total": e.total,
        "truth_from_estimate": {"x": a.x, "y": a.y, "theta_rad": a.theta},
        "translation_m": stats(&e.translation_m),
        "rotation_deg": stats(&e.rotation_deg),
        "worst": e.worst.map(|(t, err)| serde_json::json!({"timestamp": t, "error_m": err})),
    })
}

/// The absolute trajectory error as text lines.
pub fn ate_text(e: &AbsoluteTrajectoryErrors) -> String {
    let a = e.truth_from_estimate;
    let t = &e.translation_m;
    let mut s = format!(
        "matched {}/{} poses with the truth\n\
         alignment (truth from estimate) x {:.4} m, y {:.4} m, theta {:.3} deg\n\
         absolute trajectory error  RMS {:.4} m, mean {:.4} m, median {:.4} m, max {:.4} m\n\
         rotation error             RMS {:.3} deg, max {:.3} deg\n",
        e.matched,
        e.total,
        a.x,
        a.y,
        a.theta.to_degrees(),
        t.rms,
        t.mean,
        t.median,
        t.max,
        e.rotation_deg.rms,
        e.rotation_deg.max
    );
    if let Some((time, err)) = e.worst {
        s.push_str(&format!(
            "worst pose                 {err:.4} m at t = {time:.6}\n"
        ));
    }
    s
}

/// The map score as JSON.
pub fn map_json(s: &MapScore) -> serde_json::Value {
    let mut v = serde_json::to_value(s).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.insert("errors".into(), s.errors().into());
        o.insert("error_rate".into(), s.error_rate().into());
    }
    v
}

/// The map score as text lines.
pub fn map_text(s: &MapScore) -> String {
    let pct = |a: usize, b: usize| {
        if b == 0 {
            0.0
        } else {
            100.0 * a as f64 / b as f64
        }
    };
    format!(
        "observed cells   {} ({} occupied, {} free) at {} m; {} within {:.3} m of a wall, not scored\n\
         false occupied   {} ({:.2} % of occupied)\n\
         false free       {} ({:.3} % of free)\n\
         map error rate   {:.3} % ({} of {} observed cells)\n",
        s.observed,
        s.occupied,
        s.free,
        s.resolution_m,
        s.near_wall,
        s.tolerance_m,
        s.false_occupied,
        pct(s.false_occupied, s.occupied),
        s.false_free,
        pct(s.false_free, s.free),
        100.0 * s.error_rate(),
        s.errors(),
        s.observed
    )
}

/// Runs `emslam eval`; exits 1 when a relation (or pose) has no matching poses.
pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    if let Some(relations) = &args.relations {
        // `relations` requires `trajectory` (clap checks it).
        let trajectory = args.trajectory.as_deref().unwrap_or(Path::new(""));
        return run_relations(trajectory, relations, args.json);
    }
    anyhow::ensure!(
        args.trajectory.is_none() || args.truth.is_some(),
        "a TRAJECTORY needs RELATIONS or --truth to be scored against"
    );
    let mut json = serde_json::Map::new();
    let mut text = String::new();
    let mut code = ExitCode::SUCCESS;
    let mut world_from_map = Pose2::IDENTITY;
    if let (Some(trajectory), Some(truth_path)) = (&args.trajectory, &args.truth) {
        let estimate = read_trajectory(trajectory)?;
        let truth = read_truth(truth_path)?;
        let e = ate(&estimate, &truth, Alignment::BestRigid)
            .with_context(|| format!("evaluating {}", trajectory.display()))?;
        if args.align_map {
            world_from_map = e.truth_from_estimate;
        }
        json.insert("ate".into(), ate_json(&e));
        text.push_str(&ate_text(&e));
        if let Some(t) = e.first_unmatched {
            eprintln!(
                "error: {} of {} poses have no true pose within {} s (first: t = {:.6})",
                e.total - e.matched,
                e.total,
                TIMESTAMP_TOLERANCE_S,
                t
            );
            code = ExitCode::from(1);
        }
    }
    if let (Some(map), Some(world)) = (&args.map, &args.world) {
        let s = map_error(
            map,
            world,
            world_from_map,
            args.tolerance,
            args.error_image.as_deref(),
        )
        .with_context(|| format!("scoring {} against {world}", map.display()))?;
        let mut v = map_json(&s);
        if let Some(o) = v.as_object_mut() {
            o.insert("world".into(), world.clone().into());
            o.insert("aligned".into(), args.align_map.into());
        }
        json.insert("map".into(), v);
        text.push_str(&format!(
            "map {} against world {world}{}\n",
            map.display(),
            if args.align_map {
                format!(
                    " (moved by x {:.4} m, y {:.4} m, theta {:.3} deg)",
                    world_from_map.x,
                    world_from_map.y,
                    world_from_map.theta.to_degrees()
                )
            } else {
                " (map frame = world frame)".into()
            }
        ));
        text.push_str(&map_text(&s));
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::Value::Object(json))?
        );
    } else {
        print!("{text}");
    }
    Ok(code)
}

fn run_relations(trajectory: &Path, relations: &Path, json: bool) -> anyhow::Result<ExitCode> {
    let e = evaluate(trajectory, relations)
        .with_context(|| format!("evaluating {}", trajectory.display()))?;
    if json {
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

//! Simulated runs as files: a scenario in, a CARMEN log with its ground truth out
//! (what `emslam simulate` and `emslam demo` write), and the scenarios and worlds
//! they come from.
//!
//! The log is what `emslam map` reads from a real robot, plus the truth a real
//! robot never has:
//!
//! * comment lines holding the scenario as TOML, so a log documents how it was made;
//! * `PARAM` lines for the front laser (`robot_front_laser_max_range`,
//!   `laser_front_laser_resolution`, `laser_front_laser_fov`,
//!   `robot_frontlaser_offset`), so [`read_log`](emslam_io::carmen::read_log)
//!   rebuilds the exact beam layout and the no-return range instead of guessing
//!   them from the data;
//! * per scan, `ODOM`, then `FLASER` (the scan with the odometry embedded, as the
//!   filter consumes it), then `TRUEPOS` (true pose and odometry), all at the scan's
//!   timestamp. A laser whose layout FLASER cannot carry (FLASER has no angle
//!   fields, and the writer only accepts CARMEN's default layout for a beam count,
//!   e.g. the 360° sensor of `circle`) is written as `ROBOTLASER1`, which does.
//!
//! Next to the log goes `<stem>.truth.txt` (`timestamp x y theta` of the true
//! robot pose at every scan) for `emslam eval --truth`, and with `--world-map` the
//! world rasterised as a map_server map, `<stem>.world.{pgm,yaml}`.
//!
//! The odometry frame of the log is the world frame (the simulated odometry starts
//! at the true start pose), and the filter takes the odometry frame at the first
//! scan as its world frame: maps made from a simulated log are in world
//! coordinates and can be scored against the world without any alignment.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

use emslam_core::Pose2;
use emslam_io::carmen::{
    LaserReading, OdometryReading, TruePose, write_flaser, write_odom, write_param,
    write_robotlaser, write_truepos,
};
use emslam_io::trajectory::{Stamped, write_trajectory};
use emslam_sim::run::build_world;
use emslam_sim::{BUILTIN_WORLDS, Scenario, SimulatedRun, World};

use crate::mapscore::{WorldTruth, rasterise_world};

/// Host name written in every log line.
const HOST: &str = "emslam-sim";

/// A scenario from a file, or a built-in one by name. A file of that name wins, so
/// a scenario called `loop` in the working directory is not shadowed.
pub fn load_scenario(spec: &str) -> anyhow::Result<Scenario> {
    let path = Path::new(spec);
    if path.is_file() {
        return Scenario::from_toml_file(path)
            .with_context(|| format!("cannot load scenario {}", path.display()));
    }
    Scenario::builtin(spec).with_context(|| {
        format!(
            "{spec:?} is neither a scenario file nor a built-in scenario ({})",
            BUILTIN_WORLDS.join(", ")
        )
    })
}

/// The scenario's world and the pose the robot starts at (in free space, which
/// tells [`WorldTruth`] which side of the walls is free).
pub fn world_and_start(scenario: &Scenario) -> anyhow::Result<(World, Pose2)> {
    let world = build_world(&scenario.world).context("cannot build the scenario's world")?;
    let start = scenario
        .path
        .start_pose()
        .context("the scenario has no start pose")?;
    Ok((world, start))
}

/// A world given by name or scenario file, for `emslam eval --world`: a built-in
/// name stands for its built-in scenario. Returns the world, the scenario's start
/// pose and a label for reports.
pub fn load_world(spec: &str) -> anyhow::Result<(World, Pose2, String)> {
    let scenario = load_scenario(spec)?;
    let (world, start) = world_and_start(&scenario)?;
    let label = if scenario.name.is_empty() {
        spec.to_string()
    } else {
        scenario.name.clone()
    };
    Ok((world, start, label))
}

/// `dir/run.clf.gz` → `dir/run`, `dir/run.clf` → `dir/run`: the stem next to
/// which the truth and the world map are written.
pub fn log_stem(log: &Path) -> PathBuf {
    let mut stem = log.to_path_buf();
    if stem
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
    {
        stem.set_extension("");
    }
    if stem.extension().is_some() {
        stem.set_extension("");
    }
    stem
}

/// `<stem>.truth.txt` for a log path.
pub fn truth_path(log: &Path) -> PathBuf {
    with_suffix(&log_stem(log), ".truth.txt")
}

fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// The laser reading of one step, as the writers take it.
fn reading(step: &emslam_sim::SimStep) -> LaserReading {
    LaserReading {
        timestamp: step.timestamp,
        scan: step.scan.clone(),
        odom_from_robot: step.odom_from_robot,
        robot_from_laser: step.robot_from_laser,
        line: 0,
    }
}

/// Writes the whole log body (see the module docs) to `w`.
fn write_log_body(
    w: &mut impl Write,
    scenario: &Scenario,
    run: &SimulatedRun,
) -> std::io::Result<()> {
    writeln!(
        w,
        "# CARMEN log written by emslam {} simulate; the scenario:",
        env!("CARGO_PKG_VERSION")
    )?;
    for line in scenario.to_toml_string().lines() {
        writeln!(w, "# {line}")?;
    }
    let laser = &scenario.laser;
    let t0 = run.steps.first().map_or(0.0, |s| s.timestamp);
    // Degrees, as CARMEN states them; the shortest decimal of the f64 converts back
    // to the same radians for the usual layouts (1°, 0.5°, 180°), checked by tests.
    let params = [
        ("robot_front_laser_max_range", laser.max_range),
        (
            "laser_front_laser_resolution",
            laser.angle_step().to_degrees(),
        ),
        ("laser_front_laser_fov", laser.fov_rad.to_degrees()),
        ("robot_frontlaser_offset", laser.offset.x),
    ];
    for (name, value) in params {
        // A single-beam laser has no resolution, and the reader wants it positive.
        if value > 0.0 || name == "robot_frontlaser_offset" {
            write_param(w, name, &format!("{value}"), t0, HOST)?;
        }
    }
    // FLASER when its fixed layout fits this laser, ROBOTLASER1 otherwise: try the
    // first scan, so the choice follows the writer's own rule.
    let use_flaser = run
        .steps
        .first()
        .is_some_and(|s| write_flaser(&mut std::io::sink(), &reading(s), HOST).is_ok());
    for step in &run.steps {
        write_odom(
            w,
            &OdometryReading {
                timestamp: step.timestamp,
                odom_from_robot: step.odom_from_robot,
                line: 0,
            },
            HOST,
        )?;
        let r = reading(step);
        if use_flaser {
            write_flaser(w, &r, HOST)?;
        } else {
            write_robotlaser(w, &r, HOST)?;
        }
        write_truepos(
            w,
            &TruePose {
                timestamp: step.timestamp,
                world_from_robot: step.world_from_robot,
                odom_from_robot: step.odom_from_robot,
                line: 0,
            },
            HOST,
        )?;
    }
    Ok(())
}

/// Writes the CARMEN log of a run, atomically, gzip-compressed when the path ends
/// in `.gz`.
pub fn write_log(path: &Path, scenario: &Scenario, run: &SimulatedRun) -> anyhow::Result<()> {
    let gz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    emslam_io::write_atomically(path, |w| {
        if gz {
            // No file name or time in the gzip header: the same run gives the same bytes.
            let mut enc = flate2::write::GzEncoder::new(w, flate2::Compression::default());
            write_log_body(&mut enc, scenario, run)?;
            enc.finish()?;
            Ok(())
        } else {
            write_log_body(w, scenario, run)
        }
    })
    .with_context(|| format!("cannot write {}", path.display()))
}

/// The map files of a simulated run: map.pgm + map.yaml, and map.png (with its
/// scale bar) with the true path green under the estimated one red.
///
/// # Errors
/// When the map is empty or a file cannot be written.
pub fn write_maps(
    out: &Path,
    grid: &emslam_core::grid::OccupancyGrid,
    estimate: &[Stamped],
    truth: &[Stamped],
) -> anyhow::Result<()> {
    use emslam_io::mapimage;
    let xy = |v: &[Stamped]| v.iter().map(|s| [s.pose.x, s.pose.y]).collect::<Vec<_>>();
    let (truth_xy, estimate_xy) = (xy(truth), xy(estimate));
    let lines = [
        mapimage::Polyline {
            points_in_world: &truth_xy,
            color: [40, 170, 40],
        },
        mapimage::Polyline {
            points_in_world: &estimate_xy,
            color: [220, 30, 30],
        },
    ];
    crate::outputs::write_map_files(out, grid, &lines, "the map")
}

/// The true robot pose at every scan.
pub fn truth_of(run: &SimulatedRun) -> Vec<Stamped> {
    run.steps
        .iter()
        .map(|s| Stamped {
            timestamp: s.timestamp,
            pose: s.world_from_robot,
        })
        .collect()
}

/// Writes the true robot pose at every scan as a `timestamp x y theta` file.
pub fn write_truth(path: &Path, run: &SimulatedRun) -> anyhow::Result<()> {
    let stamped = truth_of(run);
    emslam_io::write_atomically(path, |w| write_trajectory(w, &stamped))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// The parent directory of a file path, `.` for a bare name.
pub fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes the world rasterised at `resolution` as `<stem>.world.{pgm,yaml}`.
pub fn write_world_map(
    stem: &Path,
    world: &World,
    start: Pose2,
    resolution: f64,
) -> anyhow::Result<PathBuf> {
    anyhow::ensure!(
        resolution.is_finite() && (0.005..=10.0).contains(&resolution),
        "--world-map must be a cell size in [0.005, 10] m, got {resolution}"
    );
    let truth = WorldTruth::new(world, [start.x, start.y], resolution)?;
    let image = rasterise_world(&truth, resolution)?;
    let name = stem
        .file_name()
        .map(|n| format!("{}.world", n.to_string_lossy()))
        .context("the log path has no file name")?;
    let dir = parent_dir(stem);
    emslam_io::mapimage::write_pgm_yaml(dir, &name, &image)
        .with_context(|| format!("cannot write {name}.pgm / {name}.yaml in {}", dir.display()))?;
    Ok(dir.join(format!("{name}.yaml")))
}

/// Drift of the odometry at the end of the first lap: where the robot comes back
/// nearest its start, among the steps between half a lap and one and a half laps
/// of travel. `None` for a run too short to come back.
pub fn drift_at_lap_end(run: &SimulatedRun, lap_length_m: f64) -> Option<LapEnd> {
    let travelled = run.distance_travelled();
    let drift = run.odometry_drift();
    let start = run.steps.first()?.world_from_robot;
    (0..run.steps.len())
        .filter(|&i| (0.5 * lap_length_m..=1.5 * lap_length_m).contains(&travelled[i]))
        .map(|i| {
            let p = run.steps[i].world_from_robot;
            (i, (p.x - start.x).hypot(p.y - start.y))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| LapEnd {
            step: i,
            travelled_m: travelled[i],
            drift_m: drift[i],
            heading_drift_deg: run.steps[i]
                .world_from_robot
                .between(&run.steps[i].odom_from_robot)
                .theta
                .abs()
                .to_degrees(),
        })
}

/// The odometry at the end of a lap.
#[derive(Clone, Copy, Debug)]
pub struct LapEnd {
    /// The step.
    pub step: usize,
    /// True distance travelled up to it, metres.
    pub travelled_m: f64,
    /// Distance between the odometry and the true position, metres.
    pub drift_m: f64,
    /// Heading error of the odometry, degrees.
    pub heading_drift_deg: f64,
}

/// The length of one lap of the scenario's route, metres.
pub fn lap_length(scenario: &Scenario) -> anyhow::Result<f64> {
    let waypoints = scenario.path.resolve_waypoints()?;
    Ok(emslam_sim::Path::new(&waypoints, 1, scenario.path.closed).length())
}

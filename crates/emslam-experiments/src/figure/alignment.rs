//! Fig. 6, property (iv): the mean information of a map fused from several scans is
//! highest when the scans are inserted at their true poses, and falls faster with
//! pose error when the range noise σ is smaller.
//!
//! At every marked place of the `rooms` world a few scans are simulated from small
//! true offsets around the place. The first is inserted at its true pose and the
//! others with one injected error (orientation, or position along x or y in the world
//! frame) added to theirs; the scans are the same for every error (common random
//! numbers), so the curves show the error, not the noise of redrawn scans.

use emslam_core::grid::insert::BeamModel;
use emslam_core::information::{EntropyRegion, grid_information};
use emslam_core::{LaserScan, OccupancyGrid, Pose2};
use emslam_sim::{LaserConfig, builtin, simulate_scan};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::Output;
use emslam_io::plot::{Panel, Series, Stroke, line_charts};

/// Range noise of the simulated laser, metres.
pub const SIGMAS: [f64; 3] = [0.005, 0.02, 0.05];
/// Cell size of the fused maps, metres.
pub const CELL_SIZE: f64 = 0.02;
/// Scans per place and repetition.
pub const SCANS_PER_PLACE: usize = 4;
/// Independent repetitions (new offsets and noise) per place.
pub const REPETITIONS: usize = 2;
/// Range of the simulated laser, metres: the rooms and the corridor next to them,
/// which keeps the swept area (and the time) small.
pub const MAX_RANGE: f64 = 8.0;
/// Largest true offset of a scan from its place: metres, radians.
pub const TRUE_OFFSET: (f64, f64) = (0.1, 0.05);
/// Orientation errors, degrees: dense near zero, where the peak is.
pub fn orientation_errors_deg() -> Vec<f64> {
    vec![
        -10.0, -8.0, -6.0, -4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0,
    ]
}
/// Position errors, metres: dense near zero, where the peak is.
pub fn position_errors_m() -> Vec<f64> {
    vec![
        -0.5, -0.4, -0.3, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5,
    ]
}

/// Which component of the pose is wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorAxis {
    /// Heading, the error in degrees.
    Theta,
    /// World x, metres.
    X,
    /// World y, metres.
    Y,
}

impl ErrorAxis {
    fn name(self) -> &'static str {
        match self {
            ErrorAxis::Theta => "theta_deg",
            ErrorAxis::X => "x_m",
            ErrorAxis::Y => "y_m",
        }
    }

    fn apply(self, pose: Pose2, error: f64) -> Pose2 {
        match self {
            ErrorAxis::Theta => Pose2::new(pose.x, pose.y, pose.theta + error.to_radians()),
            ErrorAxis::X => Pose2::new(pose.x + error, pose.y, pose.theta),
            ErrorAxis::Y => Pose2::new(pose.x, pose.y + error, pose.theta),
        }
    }
}

/// Mean MI over places and repetitions at one error, for one σ.
#[derive(Clone, Copy, Debug)]
pub struct AlignmentRow {
    /// Range noise, metres.
    pub sigma: f64,
    /// Which pose component carries the error.
    pub axis: ErrorAxis,
    /// The error (degrees for θ, metres for x, y).
    pub error: f64,
    /// Mean MI, bits per cell.
    pub mean_information: f64,
    /// Standard deviation of MI over places and repetitions, bits per cell.
    pub std_information: f64,
}

/// The scans of one σ: for every place and repetition, `(true pose, scan)` pairs.
fn scan_sets(seed: u64, sigma: f64) -> anyhow::Result<Vec<Vec<(Pose2, LaserScan)>>> {
    let world = builtin("rooms").ok_or_else(|| anyhow::anyhow!("no built-in rooms world"))?;
    let laser = LaserConfig {
        fov_rad: std::f64::consts::TAU,
        beams: 360,
        range_sigma: sigma,
        max_range: MAX_RANGE,
        no_return_value: MAX_RANGE,
        ..LaserConfig::default()
    };
    let mut sets = Vec::new();
    for (p, place) in world.marked_places().iter().enumerate() {
        for r in 0..REPETITIONS {
            // One stream per (place, repetition): the same offsets for every σ, and a
            // set does not depend on how many others there are.
            let stream = seed ^ ((p as u64) << 32 | r as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(stream);
            let set = (0..SCANS_PER_PLACE)
                .map(|_| {
                    let (d, a) = TRUE_OFFSET;
                    let pose = Pose2::new(
                        place.x + rng.random_range(-d..=d),
                        place.y + rng.random_range(-d..=d),
                        place.theta + rng.random_range(-a..=a),
                    );
                    (pose, simulate_scan(&world, pose, &laser, &mut rng))
                })
                .collect();
            sets.push(set);
        }
    }
    Ok(sets)
}

/// MI of one set fused with the first scan at its true pose and the rest with `error`.
fn fused_mi(set: &[(Pose2, LaserScan)], axis: ErrorAxis, error: f64, model: &BeamModel) -> f64 {
    let mut grid = OccupancyGrid::new(CELL_SIZE);
    for (k, (pose, scan)) in set.iter().enumerate() {
        let inserted = if k == 0 {
            *pose
        } else {
            axis.apply(*pose, error)
        };
        grid.insert_scan_swept(&inserted, scan, model);
    }
    grid_information(&grid, EntropyRegion::AllocatedTiles).mean_information
}

/// Every row of the figure.
pub fn compute(seed: u64) -> anyhow::Result<Vec<AlignmentRow>> {
    use rayon::prelude::*;
    let model = BeamModel::default();
    let mut rows = Vec::new();
    for &sigma in &SIGMAS {
        let sets = scan_sets(seed, sigma)?;
        let jobs: Vec<(ErrorAxis, f64)> = orientation_errors_deg()
            .into_iter()
            .map(|e| (ErrorAxis::Theta, e))
            .chain(position_errors_m().into_iter().map(|e| (ErrorAxis::X, e)))
            .chain(position_errors_m().into_iter().map(|e| (ErrorAxis::Y, e)))
            .collect();
        let part: Vec<AlignmentRow> = jobs
            .par_iter()
            .map(|&(axis, error)| {
                let mis: Vec<f64> = sets
                    .iter()
                    .map(|s| fused_mi(s, axis, error, &model))
                    .collect();
                let n = mis.len() as f64;
                let mean = mis.iter().sum::<f64>() / n;
                let var = mis.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
                AlignmentRow {
                    sigma,
                    axis,
                    error,
                    mean_information: mean,
                    std_information: var.sqrt(),
                }
            })
            .collect();
        rows.extend(part);
    }
    Ok(rows)
}

/// Computes the figure and writes alignment.csv and alignment.png; returns the
/// summary text.
pub fn run(out: &Output, seed: u64) -> anyhow::Result<String> {
    let rows = compute(seed)?;
    let lines: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "{},{},{},{:.9},{:.9}",
                r.sigma,
                r.axis.name(),
                r.error,
                r.mean_information,
                r.std_information
            )
        })
        .collect();
    out.csv("sigma_m,axis,error,mi_mean_bits,mi_std_bits", &lines)?;
    let panel = |axis: ErrorAxis, title: &str, x_label: &str| Panel {
        title: title.into(),
        x_label: x_label.into(),
        y_label: "mean information MI (bits/cell)".into(),
        series: SIGMAS
            .iter()
            .enumerate()
            .map(|(k, &s)| Series {
                label: format!("range noise σ = {s} m"),
                points: rows
                    .iter()
                    .filter(|r| r.axis == axis && r.sigma == s)
                    .map(|r| (r.error, r.mean_information))
                    .collect(),
                color: k,
                stroke: Stroke::Markers,
            })
            .collect(),
        ..Panel::default()
    };
    let panels = [
        panel(
            ErrorAxis::Theta,
            "Orientation error",
            "injected orientation error (degrees)",
        ),
        panel(
            ErrorAxis::X,
            "Position error, x",
            "injected error along x (m)",
        ),
        panel(
            ErrorAxis::Y,
            "Position error, y",
            "injected error along y (m)",
        ),
    ];
    out.png(&line_charts(&panels, 3, (560, 440))?)?;
    let mut summary = String::from("alignment: MI at 0 error / drop at 2° / drop at 0.1 m (x):");
    for &s in &SIGMAS {
        let at = |axis: ErrorAxis, e: f64| {
            rows.iter()
                .find(|r| r.axis == axis && r.sigma == s && (r.error - e).abs() < 1e-9)
                .map_or(f64::NAN, |r| r.mean_information)
        };
        let zero = at(ErrorAxis::Theta, 0.0);
        summary.push_str(&format!(
            " σ={s}: {zero:.4} / {:.4} / {:.4};",
            zero - at(ErrorAxis::Theta, 2.0),
            zero - at(ErrorAxis::X, 0.1)
        ));
    }
    Ok(summary)
}

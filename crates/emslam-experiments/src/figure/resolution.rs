//! Fig. 5 (e–h), property (iii): the mean information of a map hardly depends on the
//! cell size, while its entropy grows without bound. The same scans (simulated along
//! the `rooms` path from the true poses) are fused at every cell size from 1.28 m to
//! 0.0025 m; for each grid we report `MI` and `H` over the map's bounding rectangle
//! (the rectangle of observed cells, whose unobserved cells each add a full bit).
//!
//! Both insertions are shown: `insert_scan` (one traced line per beam, the filter's)
//! makes MI depend on the cell size, because a cell is updated once per beam that
//! crosses it; `insert_scan_swept` (every swept cell once per scan, the model the
//! paper's property (iii) assumes) makes it flat. The whole map is used at every
//! cell size, 0.0025 m included (about 52 million cells, 17 s).

use emslam_core::grid::insert::BeamModel;
use emslam_core::information::{EntropyRegion, grid_information};
use emslam_core::{OccupancyGrid, Pose2};
use emslam_sim::world::builtin::builtin_waypoints;
use emslam_sim::{LaserConfig, builtin, simulate_scan};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::Output;
use emslam_io::plot::{Panel, Series, Stroke, line_charts};

/// Cell sizes, metres, coarse to fine (the paper's 128 cm … 0.25 cm).
pub const CELL_SIZES: [f64; 10] = [
    1.28, 0.64, 0.32, 0.16, 0.08, 0.04, 0.02, 0.01, 0.005, 0.0025,
];
/// Scans fused into every grid.
pub const SCANS: usize = 20;
/// Range noise of the simulated laser, metres.
pub const RANGE_SIGMA: f64 = 0.01;

/// How scans are fused into the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Insertion {
    /// `OccupancyGrid::insert_scan`: one traced line per beam (the filter's model).
    Beams,
    /// `OccupancyGrid::insert_scan_swept`: every cell of the swept area once per scan
    /// (the paper's/MRPT's model).
    Swept,
}

impl Insertion {
    /// Both, in the order of the CSV.
    pub const ALL: [Insertion; 2] = [Insertion::Beams, Insertion::Swept];

    /// Name in the CSV and the legend.
    pub fn name(self) -> &'static str {
        match self {
            Insertion::Beams => "beams",
            Insertion::Swept => "swept",
        }
    }
}

/// One grid of the figure.
#[derive(Clone, Copy, Debug)]
pub struct ResolutionRow {
    /// How the scans were fused.
    pub insertion: Insertion,
    /// Cell side, metres.
    pub cell_size: f64,
    /// `MI`, bits per observed cell.
    pub mean_information: f64,
    /// `H` over the bounding rectangle of the observed cells, bits.
    pub entropy_bits: f64,
    /// `I`, bits.
    pub information_bits: f64,
    /// `N_obs`.
    pub observed_cells: u64,
    /// Cells in the bounding rectangle.
    pub region_cells: u64,
}

/// `count` poses evenly spaced along a polyline, each facing along its segment.
fn poses_along(waypoints: &[[f64; 2]], count: usize) -> Vec<Pose2> {
    let lengths: Vec<f64> = waypoints
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .collect();
    let total: f64 = lengths.iter().sum();
    (0..count)
        .map(|k| {
            // Offsets at the middle of `count` equal stretches, so no pose sits on a
            // corner where the heading is ambiguous.
            let mut s = (k as f64 + 0.5) / count as f64 * total;
            for (w, &l) in waypoints.windows(2).zip(&lengths) {
                if s <= l || l == 0.0 {
                    let f = if l > 0.0 { s / l } else { 0.0 };
                    let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
                    return Pose2::new(w[0][0] + f * dx, w[0][1] + f * dy, dy.atan2(dx));
                }
                s -= l;
            }
            let w = &waypoints[waypoints.len() - 2..];
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            Pose2::new(w[1][0], w[1][1], dy.atan2(dx))
        })
        .collect()
}

/// The scans of the figure: [`SCANS`] poses along the `rooms` path, 360° laser.
fn scans(seed: u64) -> anyhow::Result<Vec<(Pose2, emslam_core::LaserScan)>> {
    let world = builtin("rooms").ok_or_else(|| anyhow::anyhow!("no built-in rooms world"))?;
    let path = builtin_waypoints("rooms").ok_or_else(|| anyhow::anyhow!("no rooms path"))?;
    let laser = LaserConfig {
        fov_rad: std::f64::consts::TAU,
        beams: 360,
        range_sigma: RANGE_SIGMA,
        ..LaserConfig::default()
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    Ok(poses_along(&path, SCANS)
        .into_iter()
        .map(|pose| (pose, simulate_scan(&world, pose, &laser, &mut rng)))
        .collect())
}

/// Every row of the figure (grids built in parallel, one per cell size).
pub fn compute(seed: u64) -> anyhow::Result<Vec<ResolutionRow>> {
    use rayon::prelude::*;
    let scans = scans(seed)?;
    let model = BeamModel::default();
    let jobs: Vec<(Insertion, f64)> = Insertion::ALL
        .iter()
        .flat_map(|&i| CELL_SIZES.iter().map(move |&h| (i, h)))
        .collect();
    Ok(jobs
        .par_iter()
        .map(|&(insertion, h)| {
            let mut grid = OccupancyGrid::new(h);
            for (pose, scan) in &scans {
                match insertion {
                    Insertion::Beams => grid.insert_scan(pose, scan, &model),
                    Insertion::Swept => grid.insert_scan_swept(pose, scan, &model),
                };
            }
            let region = match grid.known_bounds() {
                Some(r) => EntropyRegion::Rect(r),
                None => EntropyRegion::AllocatedTiles,
            };
            let info = grid_information(&grid, region);
            ResolutionRow {
                insertion,
                cell_size: h,
                mean_information: info.mean_information,
                entropy_bits: info.entropy_bits,
                information_bits: info.information_bits,
                observed_cells: info.observed_cells,
                region_cells: info.region_cells,
            }
        })
        .collect())
}

/// `|MI(a) − MI(b)| / MI(b)` in per cent, for the rows at cell sizes `a` and `b`.
pub fn relative_change_percent(
    rows: &[ResolutionRow],
    insertion: Insertion,
    a: f64,
    b: f64,
) -> Option<f64> {
    let at = |h: f64| {
        rows.iter()
            .find(|r| r.insertion == insertion && (r.cell_size - h).abs() < 1e-12)
            .map(|r| r.mean_information)
    };
    Some(100.0 * (at(a)? - at(b)?).abs() / at(b)?)
}

/// Computes the figure and writes resolution.csv and resolution.png; returns the
/// summary text.
pub fn run(out: &Output, seed: u64) -> anyhow::Result<String> {
    let rows = compute(seed)?;
    let lines: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "{},{},{:.9},{:.6},{:.6},{},{}",
                r.insertion.name(),
                r.cell_size,
                r.mean_information,
                r.entropy_bits,
                r.information_bits,
                r.observed_cells,
                r.region_cells
            )
        })
        .collect();
    out.csv(
        "insertion,cell_size_m,mi_bits,entropy_bits,information_bits,observed_cells,region_cells",
        &lines,
    )?;
    let curves = |value: fn(&ResolutionRow) -> f64| -> Vec<Series> {
        Insertion::ALL
            .iter()
            .enumerate()
            .map(|(k, &i)| Series {
                label: match i {
                    Insertion::Beams => "one line per beam (insert_scan)".into(),
                    Insertion::Swept => "swept area (insert_scan_swept)".into(),
                },
                points: rows
                    .iter()
                    .filter(|r| r.insertion == i)
                    .map(|r| (r.cell_size, value(r)))
                    .collect(),
                color: k,
                stroke: Stroke::Markers,
            })
            .collect()
    };
    let panels = [
        Panel {
            title: format!("Mean information MI, {SCANS} scans in rooms"),
            x_label: "cell size (m)".into(),
            y_label: "mean information MI (bits/cell)".into(),
            log_x: true,
            series: curves(|r| r.mean_information),
            ..Panel::default()
        },
        Panel {
            title: "Map entropy H over the bounding rectangle".into(),
            x_label: "cell size (m)".into(),
            y_label: "entropy H of the map (bits)".into(),
            log_x: true,
            log_y: true,
            series: curves(|r| r.entropy_bits),
            ..Panel::default()
        },
    ];
    out.png(&line_charts(&panels, 2, (640, 480))?)?;
    let mut summary = String::from("resolution:");
    for i in Insertion::ALL {
        let of: Vec<&ResolutionRow> = rows.iter().filter(|r| r.insertion == i).collect();
        let (first, last) = (of[0], of[of.len() - 1]);
        let change = relative_change_percent(&rows, i, 0.01, 0.08).unwrap_or(f64::NAN);
        let band = of
            .iter()
            .filter(|r| r.cell_size <= 0.1)
            .map(|r| r.mean_information)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), m| {
                (a.min(m), b.max(m))
            });
        summary.push_str(&format!(
            " [{}] MI {:.4} at {} m … {:.4} at {} m, MI in [{:.4}, {:.4}] for cells ≤ 0.1 m, MI(0.01 m) vs MI(0.08 m) {change:.1} %; H {:.3e} → {:.3e} bits.",
            i.name(),
            first.mean_information,
            first.cell_size,
            last.mean_information,
            last.cell_size,
            band.0,
            band.1,
            first.entropy_bits,
            last.entropy_bits
        ));
    }
    Ok(summary)
}

//! Appendix A, Fig. 10: the mean information of a single 360° observation from the
//! centre of the `circle` world, on grids of falling cell size, converging to the
//! continuous limit of eq. (15). The computations are `emslam_core::limit`'s; this
//! module picks the cases, tabulates and plots.

use emslam_core::limit::{continuous_mean_information, rasterized_mean_information};

use super::Output;
use emslam_io::plot::{Panel, Series, Stroke, line_charts};

/// Circle radii (the range every beam reads), metres.
pub const RADII: [f64; 2] = [2.0, 5.0];
/// Range noise of the inverse sensor model, metres.
pub const SIGMAS: [f64; 3] = [0.05, 0.1, 0.2];
/// Cell sizes, metres, coarse to fine.
pub const CELL_SIZES: [f64; 8] = [0.2, 0.1, 0.05, 0.04, 0.02, 0.01, 0.005, 0.0025];
/// Tolerance of the Simpson integration of eq. (15), bits.
pub const LIMIT_TOLERANCE: f64 = 1e-12;

/// One (R, σ) case: the limit and the grid values.
#[derive(Clone, Debug)]
pub struct LimitCase {
    /// Radius (and range reading), metres.
    pub radius: f64,
    /// Sensor noise, metres.
    pub sigma: f64,
    /// Eq. (15), bits.
    pub limit: f64,
    /// Estimated error of `limit`, bits.
    pub limit_error: f64,
    /// `(cell size, MI exact, MI with i8 cells, N_obs)` per cell size in [`CELL_SIZES`].
    pub grids: Vec<(f64, f64, f64, u64)>,
}

/// Every case of the figure.
pub fn compute() -> Vec<LimitCase> {
    use rayon::prelude::*;
    let cases: Vec<(f64, f64)> = RADII
        .iter()
        .flat_map(|&r| SIGMAS.iter().map(move |&s| (r, s)))
        .collect();
    cases
        .par_iter()
        .map(|&(radius, sigma)| {
            let lim = continuous_mean_information(radius, sigma, LIMIT_TOLERANCE);
            let grids = CELL_SIZES
                .iter()
                .map(|&h| {
                    let g = rasterized_mean_information(radius, sigma, h);
                    (
                        h,
                        g.mean_information,
                        g.mean_information_quantized,
                        g.observed_cells,
                    )
                })
                .collect();
            LimitCase {
                radius,
                sigma,
                limit: lim.mean_information,
                limit_error: lim.error_estimate,
                grids,
            }
        })
        .collect()
}

/// Computes the figure and writes limit.csv and limit.png; returns the summary
/// text.
pub fn run(out: &Output) -> anyhow::Result<String> {
    let cases = compute();
    let mut rows = Vec::new();
    for c in &cases {
        for &(h, mi, mi_q, n) in &c.grids {
            rows.push(format!(
                "{},{},{},{:.12},{:.12},{:.1e},{:.3e},{:.12},{n}",
                c.radius,
                c.sigma,
                h,
                mi,
                c.limit,
                c.limit_error,
                mi - c.limit,
                mi_q
            ));
        }
    }
    out.csv(
        "radius_m,sigma_m,cell_size_m,mi_grid_bits,mi_limit_eq15_bits,limit_error_estimate_bits,error_bits,mi_grid_i8_bits,observed_cells",
        &rows,
    )?;
    let panels: Vec<Panel> = RADII
        .iter()
        .map(|&r| {
            let mut series = Vec::new();
            for (k, c) in cases.iter().filter(|c| c.radius == r).enumerate() {
                series.push(Series {
                    label: format!("grid, σ = {} m", c.sigma),
                    points: c.grids.iter().map(|g| (g.0, g.1)).collect(),
                    color: k,
                    stroke: Stroke::Markers,
                });
                let (lo, hi) = (CELL_SIZES[CELL_SIZES.len() - 1], CELL_SIZES[0]);
                series.push(Series {
                    label: format!("eq. (15), σ = {} m", c.sigma),
                    points: vec![(lo, c.limit), (hi, c.limit)],
                    color: k,
                    stroke: Stroke::Dashed,
                });
            }
            Panel {
                title: format!("One 360° scan in a circle, R = {r} m"),
                x_label: "cell size (m)".into(),
                y_label: "mean information MI (bits/cell)".into(),
                log_x: true,
                series,
                ..Panel::default()
            }
        })
        .collect();
    let mut panels = panels;
    panels.push(Panel {
        title: "Distance of the grid's MI from eq. (15)".into(),
        x_label: "cell size (m)".into(),
        y_label: "|MI(grid) − eq. (15)| (bits/cell)".into(),
        log_x: true,
        log_y: true,
        series: cases
            .iter()
            .enumerate()
            .map(|(k, c)| Series {
                label: format!("R = {} m, σ = {} m", c.radius, c.sigma),
                points: c
                    .grids
                    .iter()
                    .map(|g| (g.0, (g.1 - c.limit).abs()))
                    .collect(),
                color: k,
                stroke: Stroke::Markers,
            })
            .collect(),
        ..Panel::default()
    });
    out.png(&line_charts(&panels, 3, (560, 460))?)?;
    // Per case the error is dominated, at fine cells, by which lattice points fall
    // inside the disc (it changes sign from one cell size to the next); its RMS over
    // the cases shows the trend.
    let rms = |k: usize| {
        (cases
            .iter()
            .map(|c| (c.grids[k].1 - c.limit).powi(2))
            .sum::<f64>()
            / cases.len() as f64)
            .sqrt()
    };
    let trend: Vec<String> = (0..CELL_SIZES.len())
        .map(|k| format!("{} m: {:.1e}", CELL_SIZES[k], rms(k)))
        .collect();
    let last = CELL_SIZES.len() - 1;
    let worst = cases
        .iter()
        .map(|c| (c.grids[last].1 - c.limit).abs())
        .fold(0.0, f64::max);
    Ok(format!(
        "limit: worst |MI(grid {} m) − eq. (15)| over {} cases = {worst:.2e} bits; RMS error by cell size: {}",
        CELL_SIZES[last],
        cases.len(),
        trend.join(", ")
    ))
}

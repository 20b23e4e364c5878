//! The continuous limit of the mean information `MI` (Appendix A of Blanco et al.
//! 2008): one 360° observation from the centre of a circular room of radius `z`,
//! with the inverse sensor model of eq. (13),
//!
//! `p(m_ρ | z) = exp(−(ρ − z)² / 2σ²)` for `ρ ≤ z + σ√ln 4`, else `0.5`.
//!
//! As the cells shrink, the grid's `MI = Σ (1 − H) / N_obs` becomes the ratio of
//! two integrals over the disc of observed positions, eq. (15):
//!
//! `MI∞ = ∫₀^{ρ_max} [1 − H(p(ρ))] ρ dρ / (ρ_max² / 2)`, `ρ_max = z + σ√ln 4`.
//!
//! [`continuous_mean_information`] evaluates eq. (15) by composite Simpson
//! integration to a stated tolerance; [`rasterized_mean_information`] evaluates
//! eq. (10) on a square grid of a given cell size, with each cell's probability taken
//! from its centre's distance to the robot (the robot at the origin, so every beam
//! is radial and the model is the paper's, not a ray-traced approximation of it).
//! Comparing the two shows the convergence of Fig. 10(d).

use crate::grid::cells::log_odds_from_probability;
use crate::information::{binary_entropy_bits, cell_entropy_bits};

/// Radius up to which eq. (13) says anything (`z + σ√ln 4`, metres): there the
/// model reaches 0.5, and beyond it every position is unobserved.
pub fn observed_radius(z: f64, sigma: f64) -> f64 {
    z + sigma * 4f64.ln().sqrt()
}

/// The inverse sensor model of eq. (13): occupancy probability at distance `rho`
/// (metres) from the sensor, given a range reading `z` with noise `sigma` (metres).
///
/// # Example
/// ```
/// use emslam_core::limit::inverse_sensor_model;
/// assert_eq!(inverse_sensor_model(5.0, 5.0, 0.1), 1.0);
/// assert_eq!(inverse_sensor_model(6.0, 5.0, 0.1), 0.5);
/// assert!(inverse_sensor_model(1.0, 5.0, 0.1) < 1e-100);
/// ```
pub fn inverse_sensor_model(rho: f64, z: f64, sigma: f64) -> f64 {
    if rho <= observed_radius(z, sigma) {
        (-(rho - z).powi(2) / (2.0 * sigma * sigma)).exp()
    } else {
        0.5
    }
}

/// Eq. (15) evaluated numerically, and how precisely.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContinuousLimit {
    /// `MI∞`, bits per observed cell.
    pub mean_information: f64,
    /// Estimated absolute error of `mean_information` (difference between the last
    /// two Simpson refinements, Richardson-scaled), bits.
    pub error_estimate: f64,
}

/// Eq. (15): the mean information of the observation in the limit of vanishing cells,
/// by composite Simpson integration refined (doubling the panels) until two
/// successive estimates of `MI∞` differ by less than `tolerance` bits.
///
/// The integrand is split at `ρ = z`, where `1 − H(p(ρ))` has a kink in its second
/// derivative (`H(p) ~ −(1−p) log(1−p)` as `p → 1`), so that each piece is smooth
/// enough for Simpson's rule to converge at its usual rate.
///
/// # Example
/// ```
/// use emslam_core::limit::continuous_mean_information;
/// let lim = continuous_mean_information(5.0, 0.1, 1e-12);
/// assert!(lim.mean_information > 0.9 && lim.mean_information < 1.0);
/// assert!(lim.error_estimate < 1e-12);
/// ```
pub fn continuous_mean_information(z: f64, sigma: f64, tolerance: f64) -> ContinuousLimit {
    let rho_max = observed_radius(z, sigma);
    let integrand =
        |rho: f64| (1.0 - binary_entropy_bits(inverse_sensor_model(rho, z, sigma))) * rho;
    let denominator = rho_max * rho_max / 2.0;
    let mut panels = 64usize;
    let mut previous =
        (simpson(integrand, 0.0, z, panels) + simpson(integrand, z, rho_max, panels)) / denominator;
    loop {
        panels *= 2;
        let current = (simpson(integrand, 0.0, z, panels) + simpson(integrand, z, rho_max, panels))
            / denominator;
        // Simpson's error falls 16-fold per halving; (current − previous)/15 estimates
        // what is left in `current`.
        let error = (current - previous).abs() / 15.0;
        if error < tolerance || panels >= 1 << 24 {
            return ContinuousLimit {
                mean_information: current,
                error_estimate: error,
            };
        }
        previous = current;
    }
}

/// Composite Simpson rule over `[a, b]` with `panels` (even) sub-intervals.
fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, panels: usize) -> f64 {
    let h = (b - a) / panels as f64;
    let mut sum = f(a) + f(b);
    for k in 1..panels {
        let w = if k % 2 == 1 { 4.0 } else { 2.0 };
        sum += w * f(a + k as f64 * h);
    }
    sum * h / 3.0
}

/// Eq. (10) on a square grid with the model of eq. (13) rasterised onto it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RasterMeanInformation {
    /// Cell side, metres.
    pub cell_size: f64,
    /// `MI = I / N_obs` with exact (`f64`) cell probabilities, bits per cell.
    pub mean_information: f64,
    /// `N_obs`: cells whose probability is not 0.5.
    pub observed_cells: u64,
    /// `MI` of the same grid stored as [`crate::OccupancyGrid`] cells (probabilities
    /// quantised to `i8` log-odds, which also clamps them to `[0.0017, 0.9983]` and
    /// turns probabilities within half a quantum of 0.5 into unobserved cells): the
    /// floor that the crate's own grids put on this convergence.
    pub mean_information_quantized: f64,
}

/// Eq. (10) for one 360° observation of range `z` (metres, noise `sigma`) from the
/// origin, on a grid of `cell_size` metres with a cell corner at the origin.
///
/// Each cell takes the probability of eq. (13) at its centre's distance from the
/// origin; a cell with probability exactly 0.5 is unobserved and does not count in
/// `N_obs` (eq. (14)'s `Obs`). The grid is symmetric under the four quadrant
/// reflections, so one quadrant is summed and the counts multiplied by four.
///
/// # Example
/// ```
/// use emslam_core::limit::{continuous_mean_information, rasterized_mean_information};
/// let fine = rasterized_mean_information(2.0, 0.1, 0.005);
/// let lim = continuous_mean_information(2.0, 0.1, 1e-12);
/// assert!((fine.mean_information - lim.mean_information).abs() < 1e-3);
/// ```
pub fn rasterized_mean_information(z: f64, sigma: f64, cell_size: f64) -> RasterMeanInformation {
    let rho_max = observed_radius(z, sigma);
    let n = (rho_max / cell_size).ceil() as i64 + 1;
    let (mut information, mut observed) = (0.0f64, 0u64);
    let (mut information_q, mut observed_q) = (0.0f64, 0u64);
    for i in 0..n {
        let x = (i as f64 + 0.5) * cell_size;
        for j in 0..n {
            let y = (j as f64 + 0.5) * cell_size;
            let rho = x.hypot(y);
            if rho > rho_max {
                // Beyond ρ_max along a row every cell is unobserved.
                break;
            }
            let p = inverse_sensor_model(rho, z, sigma);
            if p != 0.5 {
                information += 1.0 - binary_entropy_bits(p);
                observed += 1;
            }
            let value = log_odds_from_probability(p);
            if value != 0 {
                information_q += 1.0 - cell_entropy_bits(value);
                observed_q += 1;
            }
        }
    }
    let ratio = |i: f64, n: u64| if n > 0 { i / n as f64 } else { 0.0 };
    RasterMeanInformation {
        cell_size,
        mean_information: ratio(information, observed),
        observed_cells: 4 * observed,
        mean_information_quantized: ratio(information_q, observed_q),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simpson_is_exact_for_cubics() {
        let v = simpson(|x| x * x * x - 2.0 * x + 1.0, 0.0, 2.0, 2);
        assert!((v - 2.0).abs() < 1e-12);
    }

    #[test]
    fn limit_is_a_mean_information() {
        for (z, s) in [(2.0, 0.05), (5.0, 0.2)] {
            let lim = continuous_mean_information(z, s, 1e-12);
            assert!(lim.mean_information > 0.0 && lim.mean_information < 1.0);
        }
    }

    #[test]
    fn raster_converges_to_the_limit() {
        let lim = continuous_mean_information(2.0, 0.2, 1e-12).mean_information;
        let coarse = rasterized_mean_information(2.0, 0.2, 0.2).mean_information;
        let fine = rasterized_mean_information(2.0, 0.2, 0.01).mean_information;
        assert!((fine - lim).abs() < (coarse - lim).abs());
    }
}

//! Gaussian summaries of particle clouds: weighted fits, differential entropy (eq. 12
//! of Blanco et al. 2008) and confidence-ellipse areas.
//!
//! These are the path-side terms that the paper compares the expected-map measures
//! with: the joint path–map entropy (eq. 11) approximates the path entropy by fitting
//! a Gaussian to the particle poses at each step and taking its entropy
//! `½ ln((2πe)^d |Σ|)` nats. After a loop closure the particles collapse onto one
//! hypothesis, `|Σ| → 0` and that entropy goes to −∞; the paper suggests a floor on
//! the standard deviation (1 mm gives −10.98 nats in 2-D). Here the floor is an
//! explicit parameter ([`DEFAULT_MIN_STD_DEV`]), applied to each principal axis.
//!
//! Fits are maximum-likelihood (weights normalised to 1, no "unbiased" correction):
//! particle weights describe the distribution itself, they are not a sample of it.
//! Headings are averaged on the circle (weighted circular mean) and their deviations
//! are wrapped into `(−π, π]` around that mean, so a cloud straddling ±π is fitted
//! correctly.

use std::f64::consts::{E, PI, TAU};

use crate::expected::{WeightError, normalized_weights};
use crate::pose::{Pose2, normalize_angle};

/// Default floor on each principal standard deviation: 1 mm (and 1 mrad for a
/// heading axis), the value the paper quotes in section 5.1.2.
pub const DEFAULT_MIN_STD_DEV: f64 = 1e-3;

/// Squared Mahalanobis radius of the 2-D ellipse holding 99.7 % of a Gaussian's mass:
/// the chi-square quantile with 2 degrees of freedom, `−2 ln(0.003) ≈ 11.62`.
///
/// The paper speaks of a "3σ (99.7 %)" area. In 2-D those disagree: the ellipse of
/// radius 3σ (`k² = 9`) holds only `1 − e^{−4.5} ≈ 98.9 %`. We keep the probability
/// (99.7 %), which is what the area is meant to say, and thus `k ≈ 3.41`.
pub const CHI2_2DOF_997: f64 = 11.618_285_980_628_054;

/// Chi-square quantile with 2 degrees of freedom, `−2 ln(1 − probability)`: the
/// squared Mahalanobis radius of the ellipse holding `probability` of a 2-D Gaussian.
pub fn chi2_2dof_quantile(probability: f64) -> f64 {
    -2.0 * (1.0 - probability).ln()
}

/// Differential entropy of a `dim`-dimensional Gaussian with covariance determinant
/// `det_cov`, nats (eq. 12), without any floor: `−∞` for a singular covariance.
pub fn gaussian_entropy_from_det(dim: usize, det_cov: f64) -> f64 {
    0.5 * (dim as f64 * (TAU * E).ln() + det_cov.ln())
}

/// Eigenvalues of a symmetric 2×2 matrix (the mean of the off-diagonal entries is
/// used), largest first.
pub fn symmetric_eigenvalues_2d(m: &[[f64; 2]; 2]) -> [f64; 2] {
    let b = 0.5 * (m[0][1] + m[1][0]);
    let mean = 0.5 * (m[0][0] + m[1][1]);
    let half_diff = 0.5 * (m[0][0] - m[1][1]);
    let r = half_diff.hypot(b);
    [mean + r, mean - r]
}

/// The off-diagonal entries `(01, 02, 12)` of a 3×3 matrix made symmetric (each pair
/// averaged), as every 3-D routine here reads them.
fn symmetric_off_diagonal(m: &[[f64; 3]; 3]) -> (f64, f64, f64) {
    let sym = |r: usize, k: usize| 0.5 * (m[r][k] + m[k][r]);
    (sym(0, 1), sym(0, 2), sym(1, 2))
}

/// Eigenvalues of a symmetric 3×3 matrix (off-diagonal pairs averaged), largest
/// first, by the closed-form trigonometric method (Smith 1961).
pub fn symmetric_eigenvalues_3d(m: &[[f64; 3]; 3]) -> [f64; 3] {
    let (a01, a02, a12) = symmetric_off_diagonal(m);
    let off = a01 * a01 + a02 * a02 + a12 * a12;
    let (a00, a11, a22) = (m[0][0], m[1][1], m[2][2]);
    if off == 0.0 {
        let mut d = [a00, a11, a22];
        d.sort_by(|x, y| y.total_cmp(x));
        return d;
    }
    let q = (a00 + a11 + a22) / 3.0;
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * off;
    let p = (p2 / 6.0).sqrt();
    // B = (A − qI) / p; r = det(B) / 2 lies in [−1, 1] up to rounding.
    let (b00, b11, b22) = ((a00 - q) / p, (a11 - q) / p, (a22 - q) / p);
    let (b01, b02, b12) = (a01 / p, a02 / p, a12 / p);
    let det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02);
    let phi = (0.5 * det_b).clamp(-1.0, 1.0).acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + TAU / 3.0).cos();
    [e1, 3.0 * q - e1 - e3, e3]
}

/// Entropy (nats) of a Gaussian with the given principal variances, each raised to at
/// least `min_std_dev²`.
fn floored_entropy(eigenvalues: &[f64], min_std_dev: f64) -> f64 {
    let floor = min_std_dev * min_std_dev;
    let log_det: f64 = eigenvalues.iter().map(|&l| l.max(floor).ln()).sum();
    entropy_of_log_det(eigenvalues.len(), log_det)
}

/// Entropy (nats) of an `n`-D Gaussian whose covariance has log-determinant `log_det`:
/// `½ (n ln(2πe) + ln |Σ|)`.
fn entropy_of_log_det(n: usize, log_det: f64) -> f64 {
    0.5 * (n as f64 * (TAU * E).ln() + log_det)
}

/// Entropy of a 2-D Gaussian, nats (eq. 12), with every principal standard deviation
/// raised to at least `min_std_dev` (same units as the covariance's square root;
/// [`DEFAULT_MIN_STD_DEV`] = 1 mm for metres) so a collapsed cloud stays finite.
/// Pass `0.0` for no floor.
///
/// # Example
/// ```
/// use emslam_core::gaussian::{DEFAULT_MIN_STD_DEV, gaussian_entropy_2d};
/// let one_mm = [[1e-6, 0.0], [0.0, 1e-6]];
/// assert!((gaussian_entropy_2d(&one_mm, DEFAULT_MIN_STD_DEV) + 10.98).abs() < 0.01);
/// let collapsed = [[0.0; 2]; 2];
/// assert_eq!(gaussian_entropy_2d(&collapsed, DEFAULT_MIN_STD_DEV),
///            gaussian_entropy_2d(&one_mm, DEFAULT_MIN_STD_DEV));
/// ```
pub fn gaussian_entropy_2d(cov: &[[f64; 2]; 2], min_std_dev: f64) -> f64 {
    let f = min_std_dev * min_std_dev;
    let s01 = 0.5 * (cov[0][1] + cov[1][0]);
    let det2 = |d: [f64; 2]| d[0] * d[1] - s01 * s01;
    let shifted = [cov[0][0] - f, cov[1][1] - f];
    // Σ − f²I positive definite (Sylvester): every principal variance is above the
    // floor, so the entropy is ½ ln((2πe)² |Σ|), without the eigenvalues.
    if shifted[0] > 0.0 && det2(shifted) > 0.0 {
        return entropy_of_log_det(2, det2([cov[0][0], cov[1][1]]).ln());
    }
    floored_entropy(&symmetric_eigenvalues_2d(cov), min_std_dev)
}

/// Entropy of a 3-D Gaussian (e.g. a pose x, y, θ), nats (eq. 12), with every
/// principal standard deviation raised to at least `min_std_dev`. With mixed units
/// (metres and radians) the one floor applies to both: 1e-3 is 1 mm and 1 mrad.
///
/// Where no principal variance is below the floor it is `½ ln((2πe)³ |Σ|)`, from the
/// determinant, which is also more accurate than the eigenvalues on ill-conditioned
/// covariances; otherwise from the floored eigenvalues.
pub fn gaussian_entropy_3d(cov: &[[f64; 3]; 3], min_std_dev: f64) -> f64 {
    let f = min_std_dev * min_std_dev;
    let (s01, s02, s12) = symmetric_off_diagonal(cov);
    let det3 = |d: [f64; 3]| {
        d[0] * (d[1] * d[2] - s12 * s12) - s01 * (s01 * d[2] - s12 * s02)
            + s02 * (s01 * s12 - d[1] * s02)
    };
    let shifted = [cov[0][0] - f, cov[1][1] - f, cov[2][2] - f];
    // As in 2-D: where Σ − f²I is positive definite no eigenvalue is floored, and
    // ln |Σ| is their logarithms' sum (0.96 of intel's measures' CPU against the
    // eigenvalues' trigonometry).
    if shifted[0] > 0.0 && shifted[0] * shifted[1] - s01 * s01 > 0.0 && det3(shifted) > 0.0 {
        return entropy_of_log_det(3, det3([cov[0][0], cov[1][1], cov[2][2]]).ln());
    }
    floored_entropy(&symmetric_eigenvalues_3d(cov), min_std_dev)
}

/// [`gaussian_entropy_3d`] of the covariance of at most `points` weighted points in
/// 3-D, which has rank at most `points − 1`: for up to three points the eigenvalues
/// that are not zero come in closed form — the trace for two points, the roots of
/// `λ² − tr Σ · λ + m₂` (`m₂` the sum of the principal 2 × 2 minors) for three — and
/// the zero ones are floored, without the trigonometric solver the general case falls
/// back on whenever a variance is floored (with a positive floor, always below four
/// points). From four points on it is [`gaussian_entropy_3d`].
///
/// `points` must bound the number of points the covariance was taken over (a larger
/// value is always safe; a smaller one drops eigenvalues). With no floor
/// (`min_std_dev = 0`) two or three points give −∞, the exact entropy of a singular
/// covariance, where the general solver gives whatever its rounding leaves.
///
/// # Example
/// ```
/// use emslam_core::gaussian::{gaussian_entropy_3d, gaussian_entropy_3d_of_points};
/// // Two equally weighted points 2 cm apart along x: variance 1e-4 along x, none across.
/// let cov = [[1e-4, 0.0, 0.0], [0.0; 3], [0.0; 3]];
/// let closed = gaussian_entropy_3d_of_points(&cov, 1e-3, 2);
/// assert!((closed - gaussian_entropy_3d(&cov, 1e-3)).abs() < 1e-12);
/// ```
pub fn gaussian_entropy_3d_of_points(cov: &[[f64; 3]; 3], min_std_dev: f64, points: usize) -> f64 {
    let trace = cov[0][0] + cov[1][1] + cov[2][2];
    match points {
        0 | 1 => floored_entropy(&[0.0; 3], min_std_dev),
        2 => floored_entropy(&[trace, 0.0, 0.0], min_std_dev),
        3 => {
            let (s01, s02, s12) = symmetric_off_diagonal(cov);
            let (c00, c11, c22) = (cov[0][0], cov[1][1], cov[2][2]);
            let minors =
                (c00 * c11 - s01 * s01) + (c00 * c22 - s02 * s02) + (c11 * c22 - s12 * s12);
            let (large, small) = if trace > 0.0 {
                // Scaled by the trace so that no square overflows; the small root
                // from the product of the roots, without cancellation.
                let ratio = minors.max(0.0) / trace / trace;
                let large = 0.5 * trace * (1.0 + (1.0 - 4.0 * ratio).max(0.0).sqrt());
                (large, minors.max(0.0) / large)
            } else {
                (0.0, 0.0)
            };
            floored_entropy(&[large, small, 0.0], min_std_dev)
        }
        _ => gaussian_entropy_3d(cov, min_std_dev),
    }
}

/// Determinant of a 2×2 matrix.
pub fn det_2d(m: &[[f64; 2]; 2]) -> f64 {
    m[0][0] * m[1][1] - m[0][1] * m[1][0]
}

/// Area of the ellipse `{x : xᵀ Σ⁻¹ x ≤ k²}`, `π k² √|Σ|` (units of the covariance,
/// e.g. m²). A singular covariance gives 0.
pub fn ellipse_area(cov: &[[f64; 2]; 2], k_squared: f64) -> f64 {
    PI * k_squared * det_2d(cov).max(0.0).sqrt()
}

/// Area of the ellipse holding 99.7 % of a 2-D Gaussian ([`CHI2_2DOF_997`]): the
/// paper's "3σ (99.7 %)" area.
pub fn area_997(cov: &[[f64; 2]; 2]) -> f64 {
    ellipse_area(cov, CHI2_2DOF_997)
}

/// A 2-D Gaussian: mean and covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gaussian2 {
    /// Mean.
    pub mean: [f64; 2],
    /// Covariance (symmetric).
    pub cov: [[f64; 2]; 2],
}

impl Gaussian2 {
    /// Entropy, nats; see [`gaussian_entropy_2d`].
    pub fn entropy_nats(&self, min_std_dev: f64) -> f64 {
        gaussian_entropy_2d(&self.cov, min_std_dev)
    }

    /// Area of the 99.7 % ellipse; see [`area_997`].
    pub fn area_997(&self) -> f64 {
        area_997(&self.cov)
    }
}

/// A Gaussian over poses `(x, y, θ)`: the mean heading is a circular mean in
/// `(−π, π]`, and the covariance is of wrapped heading deviations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseGaussian {
    /// Mean pose.
    pub mean: Pose2,
    /// Covariance of `(x, y, θ)`, metres and radians (symmetric).
    pub cov: [[f64; 3]; 3],
}

impl PoseGaussian {
    /// Entropy of the full `(x, y, θ)` Gaussian, nats; see [`gaussian_entropy_3d`].
    pub fn entropy_nats(&self, min_std_dev: f64) -> f64 {
        gaussian_entropy_3d(&self.cov, min_std_dev)
    }

    /// The marginal Gaussian of the position `(x, y)`.
    pub fn position(&self) -> Gaussian2 {
        Gaussian2 {
            mean: [self.mean.x, self.mean.y],
            cov: [
                [self.cov[0][0], self.cov[0][1]],
                [self.cov[1][0], self.cov[1][1]],
            ],
        }
    }
}

/// Fits a Gaussian to weighted 2-D points (weights as in
/// [`crate::expected::normalized_weights`]).
pub fn fit_gaussian_2d(points: &[[f64; 2]], weights: &[f64]) -> Result<Gaussian2, WeightError> {
    let w = normalized_weights(weights, points.len())?;
    let mut mean = [0.0; 2];
    for (p, &wi) in points.iter().zip(&w) {
        mean[0] += wi * p[0];
        mean[1] += wi * p[1];
    }
    let mut cov = [[0.0; 2]; 2];
    for (p, &wi) in points.iter().zip(&w) {
        let d = [p[0] - mean[0], p[1] - mean[1]];
        for r in 0..2 {
            for c in 0..2 {
                cov[r][c] += wi * d[r] * d[c];
            }
        }
    }
    Ok(Gaussian2 { mean, cov })
}

/// Fits a Gaussian to weighted poses: linear mean of `(x, y)`, weighted circular mean
/// of `θ` (`atan2(Σ wᵢ sin θᵢ, Σ wᵢ cos θᵢ)`; 0 if the headings cancel out), and the
/// covariance of `(x − x̄, y − ȳ, wrap(θ − θ̄))`.
pub fn fit_pose_gaussian(poses: &[Pose2], weights: &[f64]) -> Result<PoseGaussian, WeightError> {
    let w = normalized_weights(weights, poses.len())?;
    let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
    for (p, &wi) in poses.iter().zip(&w) {
        x += wi * p.x;
        y += wi * p.y;
        s += wi * p.theta.sin();
        c += wi * p.theta.cos();
    }
    let theta = s.atan2(c);
    let mut cov = [[0.0; 3]; 3];
    for (p, &wi) in poses.iter().zip(&w) {
        let d = [p.x - x, p.y - y, normalize_angle(p.theta - theta)];
        for r in 0..3 {
            for col in 0..3 {
                cov[r][col] += wi * d[r] * d[col];
            }
        }
    }
    Ok(PoseGaussian {
        mean: Pose2::new(x, y, theta),
        cov,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Where no principal variance is floored the entropies come from the
        /// determinant; they must be the eigenvalues' entropies (on matrices whose
        /// condition, below 10⁴, leaves the eigenvalues accurate), with no jump at
        /// the floor, where the eigenvalues take over.
        #[test]
        fn the_determinant_shortcut_is_the_eigenvalue_entropy(
            rotation in prop::array::uniform3(-3.2f64..3.2),
            log_std in prop::array::uniform3(-6.0f64..-1.5),
            floor in prop::sample::select(vec![0.0, 1e-4, 1e-3, 1e-2]),
        ) {
            // Σ = R diag(σ²) Rᵀ with R from three angles.
            let [a, b, c] = rotation;
            let rz = |t: f64| [[t.cos(), -t.sin(), 0.0], [t.sin(), t.cos(), 0.0], [0.0, 0.0, 1.0]];
            let rx = |t: f64| [[1.0, 0.0, 0.0], [0.0, t.cos(), -t.sin()], [0.0, t.sin(), t.cos()]];
            let mul = |p: [[f64; 3]; 3], q: [[f64; 3]; 3]| {
                let mut m = [[0.0; 3]; 3];
                for r in 0..3 {
                    for k in 0..3 {
                        m[r][k] = (0..3).map(|j| p[r][j] * q[j][k]).sum();
                    }
                }
                m
            };
            let rot = mul(mul(rz(a), rx(b)), rz(c));
            let var = log_std.map(|l| (2.0 * l).exp());
            let mut cov = [[0.0; 3]; 3];
            for r in 0..3 {
                for k in 0..3 {
                    cov[r][k] = (0..3).map(|j| rot[r][j] * var[j] * rot[k][j]).sum();
                }
            }
            let by_eigenvalues = floored_entropy(&symmetric_eigenvalues_3d(&cov), floor);
            prop_assert!((gaussian_entropy_3d(&cov, floor) - by_eigenvalues).abs() < 1e-6);
            let planar = [[cov[0][0], cov[0][1]], [cov[1][0], cov[1][1]]];
            let by_eigenvalues = floored_entropy(&symmetric_eigenvalues_2d(&planar), floor);
            prop_assert!((gaussian_entropy_2d(&planar, floor) - by_eigenvalues).abs() < 1e-6);
        }
    }

    /// On an ill-conditioned covariance (variances 1, 2.4·10⁻⁷ and 1.6·10⁻⁸) the
    /// determinant gives the entropy within 2·10⁻¹¹ nats of its value to 50 digits
    /// (mpmath, from these same `f64` entries); the trigonometric eigenvalues are off
    /// by 7·10⁻⁴.
    #[test]
    fn the_determinant_is_accurate_where_the_eigenvalues_are_not() {
        let cov = [
            [0.710955228912154, 0.4533187474821892, 0.0],
            [0.4533187474821892, 0.28904478691861124, 0.0],
            [0.0, 0.0, 2.4457651256100955e-7],
        ];
        let exact = -12.335_708_533_718_58;
        assert!((gaussian_entropy_3d(&cov, 0.0) - exact).abs() < 2e-11);
        let by_eigenvalues = floored_entropy(&symmetric_eigenvalues_3d(&cov), 0.0);
        assert!((by_eigenvalues - exact).abs() > 1e-4);
    }

    #[test]
    fn chi_square_constant_matches_its_formula() {
        assert!((chi2_2dof_quantile(0.997) - CHI2_2DOF_997).abs() < 1e-12);
        // k = 3 holds 98.9 % in 2-D, not 99.7 %.
        assert!((1.0 - (-4.5f64).exp() - 0.98889).abs() < 1e-5);
    }

    proptest! {
        /// The closed forms for two and three points give the eigenvalue entropy of
        /// their weighted covariance (relative 1e-9; the trigonometric solver is the
        /// less accurate of the two on the repeated zero eigenvalue), across the floor,
        /// on the covariances the path levels make: moments in one pass about the first
        /// point, points that coincide or lie on a line, weights that vanish.
        #[test]
        fn few_points_have_the_eigenvalue_entropy(
            first in prop::array::uniform3(-0.05f64..0.05),
            step in prop::array::uniform3(-0.05f64..0.05),
            third in prop::array::uniform3(-0.05f64..0.05),
            shape in 0..4usize,
            three in any::<bool>(),
            weights in prop::collection::vec(prop_oneof![Just(0.0), 0.01f64..1.0], 3),
            floor in prop::sample::select(vec![1e-4, 1e-3, 1e-2]),
        ) {
            let second = [first[0] + step[0], first[1] + step[1], first[2] + step[2]];
            let third = match shape {
                0 => third,
                1 => first,                                              // coincides
                2 => [0, 1, 2].map(|r| first[r] + 2.5 * step[r]),        // on the line
                _ => second,                                             // coincides
            };
            let points: Vec<[f64; 3]> =
                if three { vec![first, second, third] } else { vec![first, second] };
            let total: f64 = weights[..points.len()].iter().sum();
            prop_assume!(total > 0.0);
            let mut mean = [0.0; 3];
            let mut moments = [[0.0; 3]; 3];
            for (p, w) in points.iter().zip(&weights) {
                let d = [0, 1, 2].map(|r| p[r] - first[r]);
                for r in 0..3 {
                    mean[r] += w / total * d[r];
                    for k in 0..3 {
                        moments[r][k] += w / total * d[r] * d[k];
                    }
                }
            }
            let cov: [[f64; 3]; 3] =
                std::array::from_fn(|r| std::array::from_fn(|k| moments[r][k] - mean[r] * mean[k]));
            let closed = gaussian_entropy_3d_of_points(&cov, floor, points.len());
            let general = gaussian_entropy_3d(&cov, floor);
            prop_assert!((closed - general).abs() <= 1e-9 * general.abs(), "{closed} vs {general}");
        }
    }

    #[test]
    fn eigenvalues_3d_of_a_known_matrix() {
        // Rotated diag(4, 2, 1) about z by 30°.
        let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
        let m = [
            [4.0 * c * c + 2.0 * s * s, (4.0 - 2.0) * c * s, 0.0],
            [(4.0 - 2.0) * c * s, 4.0 * s * s + 2.0 * c * c, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let e = symmetric_eigenvalues_3d(&m);
        for (a, b) in e.iter().zip([4.0, 2.0, 1.0]) {
            assert!((a - b).abs() < 1e-12, "{e:?}");
        }
        let e = symmetric_eigenvalues_3d(&[[3.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(e, [5.0, 3.0, 1.0]);
        let e = symmetric_eigenvalues_3d(&[[2.0, 1.0, 1.0], [1.0, 2.0, 1.0], [1.0, 1.0, 2.0]]);
        for (a, b) in e.iter().zip([4.0, 1.0, 1.0]) {
            assert!((a - b).abs() < 1e-12, "{e:?}");
        }
    }

    #[test]
    fn floor_only_lifts_collapsed_axes() {
        let cov = [[1.0, 0.0], [0.0, 0.0]];
        let h = gaussian_entropy_2d(&cov, 1e-3);
        let expected = gaussian_entropy_from_det(2, 1.0 * 1e-6);
        assert!((h - expected).abs() < 1e-12);
        assert_eq!(gaussian_entropy_2d(&cov, 0.0), f64::NEG_INFINITY);
    }

    #[test]
    fn ellipse_area_of_a_circle() {
        let cov = [[0.04, 0.0], [0.0, 0.04]];
        assert!((ellipse_area(&cov, 9.0) - PI * 0.36).abs() < 1e-12);
        assert!(area_997(&cov) > ellipse_area(&cov, 9.0));
    }
}

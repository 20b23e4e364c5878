//! Fusing a scan match with the motion prior, direction by direction.
//!
//! A scan pins the pose down in some directions and says nothing in others: in a
//! corridor the walls fix the lateral position and the heading, but not how far
//! along the corridor the robot is. A matcher that maximises the scan's score alone
//! wanders along such directions (the score ripples with the cells), where odometry
//! is far better. This module weighs the two as Gaussians: the match's information
//! matrix `H` (point-to-line, [`crate::matcher::ScanMatcher::information`]) against
//! the prior's `P⁻¹`, and moves a predicted pose towards the match by the gain
//! `K = (H + P⁻¹)⁻¹ H`: fully where the scan is informative, not at all where it is
//! blind.
//!
//! Poses are handled in world coordinates `(x, y, θ)`; a correction is the
//! component-wise difference with the heading wrapped.

use emslam_core::Pose2;
use emslam_core::pose::normalize_angle;

/// A 3×3 matrix over `(x, y, θ)`.
pub type Mat3 = [[f64; 3]; 3];

/// The zero matrix.
pub const ZERO: Mat3 = [[0.0; 3]; 3];

/// `a + b`.
pub fn add(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] + b[i][j]))
}

/// `s · a`.
pub fn scale(a: &Mat3, s: f64) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] * s))
}

/// `a · v`.
pub fn mul_vec(a: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

/// Solves `a · z = b` for a symmetric positive-definite `a` (Cholesky); `None` when
/// `a` is not positive definite.
// Indices, not iterators: the Cholesky recurrences read rows and columns of two
// matrices at once.
#[allow(clippy::needless_range_loop)]
pub fn solve_spd(a: &Mat3, b: &[f64; 3]) -> Option<[f64; 3]> {
    let mut l = ZERO;
    for i in 0..3 {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0; 3];
    for i in 0..3 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut z = [0.0; 3];
    for i in (0..3).rev() {
        let mut s = y[i];
        for k in (i + 1)..3 {
            s -= l[k][i] * z[k];
        }
        z[i] = s / l[i][i];
    }
    Some(z)
}

/// The information `P⁻¹` of a prior whose standard deviations `sigmas` (x, y metres,
/// θ radians) are along the axes of a frame at heading `frame_theta`, in world
/// coordinates. Standard deviations are floored at 1 µm / 1 µrad so that a motion of
/// zero still gives an invertible prior.
pub fn prior_information(sigmas: [f64; 3], frame_theta: f64) -> Mat3 {
    let inv = |s: f64| 1.0 / s.max(1e-6).powi(2);
    let (a, b) = (inv(sigmas[0]), inv(sigmas[1]));
    let (s, c) = frame_theta.sin_cos();
    // R diag(a, b) Rᵀ for the translation block.
    let xx = c * c * a + s * s * b;
    let yy = s * s * a + c * c * b;
    let xy = c * s * (a - b);
    [[xx, xy, 0.0], [xy, yy, 0.0], [0.0, 0.0, inv(sigmas[2])]]
}

/// `to − from` component-wise, heading wrapped.
pub fn difference(from: &Pose2, to: &Pose2) -> [f64; 3] {
    [
        to.x - from.x,
        to.y - from.y,
        normalize_angle(to.theta - from.theta),
    ]
}

/// `pose + d` component-wise.
pub fn offset(pose: &Pose2, d: &[f64; 3]) -> Pose2 {
    Pose2::new(pose.x + d[0], pose.y + d[1], pose.theta + d[2])
}

/// `K · d` with `K = (H + P⁻¹)⁻¹ H`: the part of a correction `d` the match is
/// trusted with.
pub fn gain(h: &Mat3, prior_information: &Mat3, d: &[f64; 3]) -> [f64; 3] {
    let a = add(h, prior_information);
    solve_spd(&a, &mul_vec(h, d)).unwrap_or([0.0; 3])
}

/// `(I − K) · d = (H + P⁻¹)⁻¹ P⁻¹ d`: the part of a prior deviation `d` the match
/// does not remove.
pub fn residual(h: &Mat3, prior_information: &Mat3, d: &[f64; 3]) -> [f64; 3] {
    let a = add(h, prior_information);
    solve_spd(&a, &mul_vec(prior_information, d)).unwrap_or(*d)
}

/// An information matrix about a pose in one frame, expressed for the same pose in a
/// frame turned by `phi` (and shifted, which does not matter).
pub fn rotate_information(h: &Mat3, phi: f64) -> Mat3 {
    let (s, c) = phi.sin_cos();
    let r = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let mut out = ZERO;
    for i in 0..3 {
        for j in 0..3 {
            let mut v = 0.0;
            for k in 0..3 {
                for l in 0..3 {
                    v += r[i][k] * h[k][l] * r[j][l];
                }
            }
            out[i][j] = v;
        }
    }
    out
}

/// `dᵀ A d`.
pub fn quadratic(a: &Mat3, d: &[f64; 3]) -> f64 {
    let ad = mul_vec(a, d);
    d[0] * ad[0] + d[1] * ad[1] + d[2] * ad[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_inverts_a_spd_matrix() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let z = solve_spd(&a, &[1.0, 2.0, 3.0]).unwrap();
        let back = mul_vec(&a, &z);
        for (b, e) in back.iter().zip([1.0, 2.0, 3.0]) {
            assert!((b - e).abs() < 1e-12);
        }
        assert!(
            solve_spd(
                &[[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                &[1.0; 3]
            )
            .is_none()
        );
    }

    #[test]
    fn the_gain_follows_the_information() {
        // The scan knows y and θ perfectly well, nothing about x (a corridor along x).
        let h = [[0.0, 0.0, 0.0], [0.0, 1e6, 0.0], [0.0, 0.0, 1e6]];
        let p = prior_information([0.03, 0.03, 0.05], 0.0);
        let k = gain(&h, &p, &[0.2, 0.2, 0.2]);
        assert!(k[0].abs() < 1e-9, "{k:?}");
        assert!(
            (k[1] - 0.2).abs() < 1e-3 && (k[2] - 0.2).abs() < 1e-3,
            "{k:?}"
        );
        let r = residual(&h, &p, &[0.2, 0.2, 0.2]);
        for i in 0..3 {
            assert!((k[i] + r[i] - 0.2).abs() < 1e-12);
        }
    }

    #[test]
    fn the_prior_turns_with_its_frame() {
        let p = prior_information([0.1, 0.01, 0.1], std::f64::consts::FRAC_PI_2);
        // The loose axis (frame x) points along world y.
        assert!(p[1][1] < p[0][0]);
        assert!((p[1][1] - 100.0).abs() < 1e-9 && (p[0][0] - 1e4).abs() < 1e-6);
    }
}

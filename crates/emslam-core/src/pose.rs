//! Rigid transforms of the plane, SE(2).
//!
//! A [`Pose2`] is always read as a transform `a_from_b`: it maps points expressed
//! in frame `b` into frame `a`. Composition follows the naming, so
//! `world_from_laser = world_from_robot * robot_from_laser`, and the relative pose
//! of `b` seen from `a` is `a_from_world * world_from_b`, i.e.
//! `world_from_a.inverse() * world_from_b` ([`Pose2::between`], CARMEN's ⊖).

use std::f64::consts::{PI, TAU};
use std::ops::Mul;

/// Wraps an angle in radians into `(-π, π]`.
#[inline]
pub fn normalize_angle(theta: f64) -> f64 {
    // `%` is exact and leaves an angle below a turn as it is, so the library call
    // (most of this function's cost, on every pose of every update's path walk) is
    // only needed beyond a turn.
    let mut a = if theta.abs() < TAU {
        theta
    } else {
        theta % TAU
    };
    if a <= -PI {
        a += TAU;
    } else if a > PI {
        a -= TAU;
    }
    a
}

/// A rigid transform of the plane: a translation (metres) and a rotation (radians).
///
/// # Example
/// ```
/// use emslam_core::Pose2;
/// let world_from_robot = Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2);
/// let robot_from_laser = Pose2::new(0.2, 0.0, 0.0);
/// let world_from_laser = world_from_robot * robot_from_laser;
/// assert!((world_from_laser.x - 1.0).abs() < 1e-12);
/// assert!((world_from_laser.y - 2.2).abs() < 1e-12);
/// let back = world_from_robot.between(&world_from_laser);
/// assert!((back.x - 0.2).abs() < 1e-12 && back.y.abs() < 1e-12);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose2 {
    /// Translation along x, metres.
    pub x: f64,
    /// Translation along y, metres.
    pub y: f64,
    /// Rotation, radians, kept in `(-π, π]` by the constructors and operations.
    pub theta: f64,
}

impl Pose2 {
    /// The identity transform.
    pub const IDENTITY: Pose2 = Pose2 {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };

    /// A pose from its translation (metres) and rotation (radians, wrapped).
    #[inline]
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose2 {
            x,
            y,
            theta: normalize_angle(theta),
        }
    }

    /// The inverse transform: `b_from_a` for `self = a_from_b`.
    #[inline]
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(
            -c * self.x - s * self.y,
            s * self.x - c * self.y,
            -self.theta,
        )
    }

    /// Maps a point from frame `b` into frame `a` (for `self = a_from_b`).
    #[inline]
    pub fn transform_point(&self, point_in_b: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        [
            self.x + c * point_in_b[0] - s * point_in_b[1],
            self.y + s * point_in_b[0] + c * point_in_b[1],
        ]
    }

    /// The pose of `other` in the frame of `self`: `self.inverse() * other`
    /// (the ⊖ operator of Lu & Milios, used by the relations metric).
    #[inline]
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse() * *other
    }

    /// Length of the translation, metres.
    #[inline]
    pub fn translation_norm(&self) -> f64 {
        self.x.hypot(self.y)
    }

    /// True when every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

impl Mul for Pose2 {
    type Output = Pose2;
    /// Composition: `(a_from_b * b_from_c) = a_from_c`.
    #[inline]
    // Composing rotations adds their angles; the `+` is the group operation.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn mul(self, rhs: Pose2) -> Pose2 {
        let [x, y] = self.transform_point([rhs.x, rhs.y]);
        Pose2::new(x, y, self.theta + rhs.theta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &Pose2, b: &Pose2) -> bool {
        (a.x - b.x).abs() < 1e-9
            && (a.y - b.y).abs() < 1e-9
            && normalize_angle(a.theta - b.theta).abs() < 1e-9
    }

    fn pose() -> impl Strategy<Value = Pose2> {
        (-100.0..100.0f64, -100.0..100.0f64, -10.0..10.0f64)
            .prop_map(|(x, y, t)| Pose2::new(x, y, t))
    }

    proptest! {
        #[test]
        fn inverse_composes_to_identity(p in pose()) {
            prop_assert!(close(&(p * p.inverse()), &Pose2::IDENTITY));
            prop_assert!(close(&(p.inverse() * p), &Pose2::IDENTITY));
        }

        #[test]
        fn composition_is_associative(a in pose(), b in pose(), c in pose()) {
            prop_assert!(close(&((a * b) * c), &(a * (b * c))));
        }

        #[test]
        fn between_recovers_relative(a in pose(), d in pose()) {
            prop_assert!(close(&a.between(&(a * d)), &d));
        }

        #[test]
        fn angles_stay_wrapped(t in -1e4..1e4f64) {
            let a = normalize_angle(t);
            prop_assert!(a > -PI - 1e-12 && a <= PI + 1e-12);
            prop_assert!((a.sin() - t.sin()).abs() < 1e-6 && (a.cos() - t.cos()).abs() < 1e-6);
        }

        /// Skipping the remainder below a turn changes no bit: `%` leaves those
        /// angles as they are (the edges ±π, ±2π and a turn's neighbours included).
        #[test]
        fn wrapping_below_a_turn_is_the_remainders_wrapping(
            t in proptest::prop_oneof![
                -20.0..20.0f64,
                proptest::sample::select(vec![PI, -PI, TAU, -TAU, TAU.next_down(), (-TAU).next_up(), 0.0, -0.0]),
            ]
        ) {
            let mut b = t % TAU;
            if b <= -PI {
                b += TAU;
            } else if b > PI {
                b -= TAU;
            }
            prop_assert_eq!(normalize_angle(t).to_bits(), b.to_bits());
        }
    }

    #[test]
    fn transform_point_rotates_then_translates() {
        let p = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
        let q = p.transform_point([1.0, 0.0]);
        assert!((q[0] - 1.0).abs() < 1e-12 && (q[1] - 1.0).abs() < 1e-12);
    }
}

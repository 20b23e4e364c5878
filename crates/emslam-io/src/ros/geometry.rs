//! Rigid 3-D transforms as ROS carries them (a translation and a unit quaternion
//! `x y z w`), the few operations a tf buffer needs (compose, invert, interpolate),
//! and the projection onto the plane that a 2-D mapper works in.

use emslam_core::Pose2;

/// A rigid transform `a_from_b`: a point in frame b maps to
/// `rotation · p + translation` in frame a (`geometry_msgs/Transform` and
/// `geometry_msgs/Pose` share this layout).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform3 {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub rotation: [f64; 4],
}

/// How far a quaternion's norm may be from 1 before it is called corrupt rather than
/// rounded (ROS tools accept 1e-2 or so; floats from text round far less).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn quat_rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    // v' = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z)
    let u = [q[0], q[1], q[2]];
    let w = q[3];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v);
    let t = [2.0 * t[0], 2.0 * t[1], 2.0 * t[2]];
    let c = cross(u, t);
    [
        v[0] + w * t[0] + c[0],
        v[1] + w * t[1] + c[1],
        v[2] + w * t[2] + c[2],
    ]
}

impl Transform3 {
    /// The identity.
    pub const IDENTITY: Transform3 = Transform3 {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// The transform with the rotation normalised, or `None` when a value is not
    /// finite or the quaternion's norm is off 1 by more than
    /// [`QUATERNION_NORM_TOLERANCE`].
    pub fn checked(self) -> Option<Transform3> {
        let all_finite = self
            .translation
            .iter()
            .chain(&self.rotation)
            .all(|v| v.is_finite());
        let norm = self.rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !all_finite || (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return None;
        }
        let r = self.rotation.map(|v| v / norm);
        Some(Transform3 {
            translation: self.translation,
            rotation: r,
        })
    }

    /// A planar pose as a transform (rotation about z).
    pub fn from_pose2(p: &Pose2) -> Transform3 {
        let (s, c) = (0.5 * p.theta).sin_cos();
        Transform3 {
            translation: [p.x, p.y, 0.0],
            rotation: [0.0, 0.0, s, c],
        }
    }

    /// `self * other`: with `self = a_from_b` and `other = b_from_c`, `a_from_c`.
    pub fn compose(&self, other: &Transform3) -> Transform3 {
        let t = quat_rotate(self.rotation, other.translation);
        Transform3 {
            translation: [
                self.translation[0] + t[0],
                self.translation[1] + t[1],
                self.translation[2] + t[2],
            ],
            rotation: quat_mul(self.rotation, other.rotation),
        }
    }

    /// `b_from_a` for `self = a_from_b`.
    pub fn inverse(&self) -> Transform3 {
        let [x, y, z, w] = self.rotation;
        let conj = [-x, -y, -z, w];
        let t = quat_rotate(conj, self.translation);
        Transform3 {
            translation: [-t[0], -t[1], -t[2]],
            rotation: conj,
        }
    }

    /// The transform a fraction `s` ∈ [0, 1] of the way from `self` to `other`:
    /// translation linearly, rotation along the shorter great arc (as tf2 does).
    pub fn interpolate(&self, other: &Transform3, s: f64) -> Transform3 {
        let lerp = |a: f64, b: f64| a + (b - a) * s;
        let translation = [
            lerp(self.translation[0], other.translation[0]),
            lerp(self.translation[1], other.translation[1]),
            lerp(self.translation[2], other.translation[2]),
        ];
        let a = self.rotation;
        let mut b = other.rotation;
        let mut dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        if dot < 0.0 {
            b = b.map(|v| -v);
            dot = -dot;
        }
        let (wa, wb) = if dot > 0.9995 {
            // Nearly parallel: linear blend (renormalised below) avoids 0/0.
            (1.0 - s, s)
        } else {
            let theta = dot.min(1.0).acos();
            let sin = theta.sin();
            (((1.0 - s) * theta).sin() / sin, (s * theta).sin() / sin)
        };
        let q = [
            wa * a[0] + wb * b[0],
            wa * a[1] + wb * b[1],
            wa * a[2] + wb * b[2],
            wa * a[3] + wb * b[3],
        ];
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        Transform3 {
            translation,
            rotation: q.map(|v| v / n),
        }
    }

    /// The third column of the rotation matrix: where this frame's z axis points in
    /// the parent frame.
    pub fn z_axis(&self) -> [f64; 3] {
        quat_rotate(self.rotation, [0.0, 0.0, 1.0])
    }

    /// The projection onto the parent's x–y plane: translation x, y and the heading
    /// of the rotated x axis. Height, roll and pitch are dropped.
    pub fn to_pose2(&self) -> Pose2 {
        let x_axis = quat_rotate(self.rotation, [1.0, 0.0, 0.0]);
        Pose2::new(
            self.translation[0],
            self.translation[1],
            x_axis[1].atan2(x_axis[0]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Transform3, b: &Transform3) -> bool {
        let dt = a
            .translation
            .iter()
            .zip(&b.translation)
            .all(|(x, y)| (x - y).abs() < 1e-12);
        let dot: f64 = a.rotation.iter().zip(&b.rotation).map(|(x, y)| x * y).sum();
        dt && (dot.abs() - 1.0).abs() < 1e-12
    }

    fn roll(angle: f64) -> [f64; 4] {
        let (s, c) = (0.5 * angle).sin_cos();
        [s, 0.0, 0.0, c]
    }

    #[test]
    fn planar_transforms_match_pose2() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(0.3, 0.4, -2.9);
        let ta = Transform3::from_pose2(&a);
        let tb = Transform3::from_pose2(&b);
        let ab = ta.compose(&tb).to_pose2();
        let expected = a * b;
        assert!((ab.x - expected.x).abs() < 1e-12 && (ab.y - expected.y).abs() < 1e-12);
        assert!((ab.theta - expected.theta).abs() < 1e-12);
        let inv = ta.inverse().to_pose2();
        let e = a.inverse();
        assert!((inv.x - e.x).abs() < 1e-12 && (inv.theta - e.theta).abs() < 1e-12);
        assert!(close(&ta.compose(&ta.inverse()), &Transform3::IDENTITY));
    }

    #[test]
    fn interpolation_takes_the_short_way_and_hits_the_ends() {
        let a = Transform3::from_pose2(&Pose2::new(0.0, 0.0, 3.0));
        let b = Transform3::from_pose2(&Pose2::new(2.0, 0.0, -3.0));
        assert!(close(&a.interpolate(&b, 0.0), &a));
        assert!(close(&a.interpolate(&b, 1.0), &b));
        let mid = a.interpolate(&b, 0.5).to_pose2();
        assert!((mid.x - 1.0).abs() < 1e-12);
        // 3 rad and −3 rad are 0.28 rad apart through π, not 6 rad through 0.
        assert!(
            (mid.theta.abs() - std::f64::consts::PI).abs() < 1e-9,
            "{mid:?}"
        );
        // Nearly equal rotations do not divide by zero.
        let c = Transform3::from_pose2(&Pose2::new(0.0, 0.0, 3.0 + 1e-9));
        assert!(
            a.interpolate(&c, 0.5)
                .rotation
                .iter()
                .all(|v| v.is_finite())
        );
    }

    #[test]
    fn an_upside_down_frame_has_its_z_axis_down() {
        let flipped = Transform3 {
            translation: [0.0; 3],
            rotation: roll(std::f64::consts::PI),
        };
        assert!((flipped.z_axis()[2] + 1.0).abs() < 1e-12);
        assert!((Transform3::IDENTITY.z_axis()[2] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn checked_refuses_corrupt_quaternions() {
        let t = |rotation| Transform3 {
            translation: [0.0; 3],
            rotation,
        };
        assert!(t([0.0, 0.0, 0.0, 0.0]).checked().is_none());
        assert!(t([0.0, 0.0, 0.0, f64::NAN]).checked().is_none());
        assert!(t([0.0, 0.0, 0.0, 2.0]).checked().is_none());
        let n = t([0.0, 0.0, 0.0, 1.001]).checked().unwrap();
        assert_eq!(n.rotation[3], 1.0);
    }
}

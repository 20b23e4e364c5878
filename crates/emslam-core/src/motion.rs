//! The odometry motion model: noise proportional to motion.
//!
//! The filter samples particle motion from it and the simulator corrupts true motion
//! with it, so both sides of an experiment share one definition. The parameters are
//! GMapping's (`srr`, `srt`, `str`, `stt`), as standard deviations per unit of motion:
//!
//! * σ_x = srr·|dx| + 0.3·srr·|dy| + str·|dθ|   (metres)
//! * σ_y = srr·|dy| + 0.3·srr·|dx| + str·|dθ|   (metres)
//! * σ_θ = stt·|dθ| + srt·√(dx² + dy²)           (radians)
//!
//! where (dx, dy, dθ) is the odometry increment in the frame of the previous pose.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::Pose2;

/// Standard deviations of odometry error per unit of travel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryNoise {
    /// Translation error per metre of translation (m/m).
    pub srr: f64,
    /// Rotation error per metre of translation (rad/m).
    pub srt: f64,
    /// Translation error per radian of rotation (m/rad).
    pub str: f64,
    /// Rotation error per radian of rotation (rad/rad).
    pub stt: f64,
}

impl Default for OdometryNoise {
    /// GMapping's ROS defaults: 0.1, 0.2, 0.1, 0.2.
    fn default() -> Self {
        OdometryNoise {
            srr: 0.1,
            srt: 0.2,
            str: 0.1,
            stt: 0.2,
        }
    }
}

impl OdometryNoise {
    /// No noise at all.
    pub const NONE: OdometryNoise = OdometryNoise {
        srr: 0.0,
        srt: 0.0,
        str: 0.0,
        stt: 0.0,
    };

    /// Standard deviations (σ_x m, σ_y m, σ_θ rad) for an increment.
    pub fn sigmas(&self, delta: &Pose2) -> [f64; 3] {
        let (dx, dy, dt) = (delta.x.abs(), delta.y.abs(), delta.theta.abs());
        [
            self.srr * dx + 0.3 * self.srr * dy + self.str * dt,
            self.srr * dy + 0.3 * self.srr * dx + self.str * dt,
            self.stt * dt + self.srt * delta.translation_norm(),
        ]
    }

    /// A noisy version of the increment `delta` (robot frame of the previous pose).
    pub fn sample<R: Rng + ?Sized>(&self, delta: &Pose2, rng: &mut R) -> Pose2 {
        let s = self.sigmas(delta);
        let mut n = || -> f64 { StandardNormal.sample(rng) };
        Pose2::new(
            delta.x + s[0] * n(),
            delta.y + s[1] * n(),
            delta.theta + s[2] * n(),
        )
    }

    /// Checks the parameters; returns what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("srr", self.srr),
            ("srt", self.srt),
            ("str", self.str),
            ("stt", self.stt),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(format!("{name} must be in [0, 10], got {v}"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn no_motion_no_noise() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let d = OdometryNoise::default().sample(&Pose2::IDENTITY, &mut rng);
        assert_eq!(d, Pose2::IDENTITY);
    }

    #[test]
    fn spread_matches_the_model() {
        let noise = OdometryNoise::default();
        let delta = Pose2::new(1.0, 0.0, 0.0);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let n = 20000;
        let (mut sx, mut st) = (0.0, 0.0);
        for _ in 0..n {
            let d = noise.sample(&delta, &mut rng);
            sx += (d.x - 1.0).powi(2);
            st += d.theta.powi(2);
        }
        let (sx, st) = ((sx / n as f64).sqrt(), (st / n as f64).sqrt());
        assert!((sx - 0.1).abs() < 0.005, "σx = {sx}");
        assert!((st - 0.2).abs() < 0.01, "σθ = {st}");
    }
}

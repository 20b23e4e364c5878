//! Trajectory accuracy: the relative-pose metric of Kümmerle et al. (2009),
//! "On measuring the accuracy of SLAM algorithms".
//!
//! A relation says what the pose at `t2` looks like from the pose at `t1`
//! (`δ = x_t1⁻¹ · x_t2`, measured by hand-checked scan alignment). The error of an
//! estimate is `ε = δ⁻¹ · (x̂_t1⁻¹ · x̂_t2)`; we report its translation `|ε_xy|`
//! (metres) and rotation `|ε_θ|` (degrees) as mean ± standard deviation, the way
//! the benchmark tables quote them, and the mean squared errors as in the paper's
//! definition.
//!
//! Where the truth is known at every pose (simulated runs), the absolute
//! trajectory error ([`absolute_trajectory_errors`]) compares poses directly,
//! after the rigid motion that best aligns the estimate with the truth
//! ([`align_rigid_2d`]): an estimate is only defined up to the choice of its world
//! frame, and that choice is not an error.

use crate::Pose2;

/// One relation of a ground-truth file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseRelation {
    /// Time of the first pose, seconds.
    pub t1: f64,
    /// Time of the second pose, seconds.
    pub t2: f64,
    /// Pose at `t2` in the frame of the pose at `t1`.
    pub delta: Pose2,
}

/// Mean and population standard deviation of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeanStd {
    /// Arithmetic mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Mean and standard deviation of `values` (zeros when empty).
    pub fn of(values: &[f64]) -> MeanStd {
        if values.is_empty() {
            return MeanStd::default();
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        MeanStd {
            mean,
            std: var.sqrt(),
        }
    }
}

/// The outcome of scoring a trajectory against relations.
#[derive(Clone, Debug, PartialEq)]
pub struct RelationErrors {
    /// Relations whose both timestamps were found in the trajectory.
    pub matched: usize,
    /// Relations in the file.
    pub total: usize,
    /// The first relation that could not be matched, if any.
    pub first_unmatched: Option<PoseRelation>,
    /// Translational error, metres.
    pub translation_m: MeanStd,
    /// Rotational error, degrees.
    pub rotation_deg: MeanStd,
    /// Mean squared translational error, m².
    pub translation_sq_m2: f64,
    /// Mean squared rotational error, deg².
    pub rotation_sq_deg2: f64,
    /// The largest translational error and the relation it came from.
    pub worst: Option<(f64, PoseRelation)>,
}

/// Poses sorted by timestamp, for nearest-in-time look-ups.
struct StampedLookup {
    sorted: Vec<(f64, Pose2)>,
}

impl StampedLookup {
    fn new(poses: &[(f64, Pose2)]) -> Self {
        let mut sorted = poses.to_vec();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        StampedLookup { sorted }
    }

    /// The pose nearest in time to `t`, if one lies within `tolerance_s`.
    fn nearest(&self, t: f64, tolerance_s: f64) -> Option<Pose2> {
        let i = self.sorted.partition_point(|e| e.0 < t);
        [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| self.sorted.get(j))
            .filter(|e| (e.0 - t).abs() <= tolerance_s)
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|e| e.1)
    }
}

/// Scores `trajectory` (timestamp, pose) against `relations`; a timestamp matches
/// a trajectory entry within `tolerance_s` seconds (the nearest one is taken).
pub fn relative_pose_errors(
    trajectory: &[(f64, Pose2)],
    relations: &[PoseRelation],
    tolerance_s: f64,
) -> RelationErrors {
    let lookup = StampedLookup::new(trajectory);
    let find = |t: f64| lookup.nearest(t, tolerance_s);
    let mut trans = Vec::with_capacity(relations.len());
    let mut rot = Vec::with_capacity(relations.len());
    let mut first_unmatched = None;
    let mut worst: Option<(f64, PoseRelation)> = None;
    for r in relations {
        match (find(r.t1), find(r.t2)) {
            (Some(a), Some(b)) => {
                let error = r.delta.between(&a.between(&b));
                let t = error.translation_norm();
                trans.push(t);
                rot.push(error.theta.abs().to_degrees());
                if worst.is_none_or(|w| t > w.0) {
                    worst = Some((t, *r));
                }
            }
            _ => {
                first_unmatched.get_or_insert(*r);
            }
        }
    }
    let mean_sq = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64
        }
    };
    RelationErrors {
        matched: trans.len(),
        total: relations.len(),
        first_unmatched,
        translation_m: MeanStd::of(&trans),
        rotation_deg: MeanStd::of(&rot),
        translation_sq_m2: mean_sq(&trans),
        rotation_sq_deg2: mean_sq(&rot),
        worst,
    }
}

/// Summary of a sample of non-negative errors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    /// Root mean square.
    pub rms: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median (the mean of the two middle values for an even count).
    pub median: f64,
    /// Largest value.
    pub max: f64,
}

impl ErrorStats {
    /// The statistics of `values` (zeros when empty).
    pub fn of(values: &[f64]) -> ErrorStats {
        if values.is_empty() {
            return ErrorStats::default();
        }
        let n = values.len() as f64;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[mid]
        } else {
            0.5 * (sorted[mid - 1] + sorted[mid])
        };
        ErrorStats {
            rms: (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
            mean: values.iter().sum::<f64>() / n,
            median,
            max: sorted[sorted.len() - 1],
        }
    }
}

/// How [`absolute_trajectory_errors`] relates the estimate's frame to the truth's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Alignment {
    /// The rigid motion (rotation and translation, no scale) that minimises the
    /// summed squared position errors ([`align_rigid_2d`]).
    BestRigid,
    /// A given `truth_from_estimate`, e.g. the identity when both are known to
    /// share their world frame.
    Fixed(Pose2),
}

/// The absolute trajectory error of an estimate against the truth.
#[derive(Clone, Debug, PartialEq)]
pub struct AbsoluteTrajectoryErrors {
    /// Estimated poses with a true pose within the timestamp tolerance.
    pub matched: usize,
    /// Estimated poses given.
    pub total: usize,
    /// The first estimated timestamp without a true pose, if any.
    pub first_unmatched: Option<f64>,
    /// The alignment used: `truth_from_estimate`, so that a position in the
    /// estimate's frame maps to `truth_from_estimate * position`.
    pub truth_from_estimate: Pose2,
    /// Position error after alignment, metres.
    pub translation_m: ErrorStats,
    /// Heading error after alignment, degrees.
    pub rotation_deg: ErrorStats,
    /// The largest position error and the timestamp of its pose.
    pub worst: Option<(f64, f64)>,
}

/// The rigid motion `target_from_source` minimising `Σ |t_i − T·s_i|²` over the
/// pairs `(s_i, t_i)`: the closed-form solution of Horn (1987) and Umeyama (1991)
/// without scale, which in 2-D reduces to one `atan2`.
///
/// With the centroids removed, the optimal rotation is the angle of
/// `Σ (s_i · t_i) + i Σ (s_i × t_i)`, and the translation carries the source
/// centroid onto the target centroid. `None` for no pairs or non-finite input; a
/// single pair (or all sources at one point) leaves the rotation undefined, and
/// the identity rotation is taken.
///
/// # Example
/// ```
/// use emslam_core::Pose2;
/// use emslam_core::evaluation::align_rigid_2d;
/// let motion = Pose2::new(1.0, -2.0, 0.5);
/// let pairs: Vec<_> = [[0.0, 0.0], [3.0, 0.0], [0.0, 1.0]]
///     .into_iter()
///     .map(|s| (s, motion.transform_point(s)))
///     .collect();
/// let t = align_rigid_2d(&pairs).unwrap();
/// assert!((t.x - 1.0).abs() < 1e-12 && (t.y + 2.0).abs() < 1e-12);
/// assert!((t.theta - 0.5).abs() < 1e-12);
/// ```
pub fn align_rigid_2d(pairs: &[([f64; 2], [f64; 2])]) -> Option<Pose2> {
    if pairs.is_empty()
        || !pairs
            .iter()
            .all(|(s, t)| s.iter().chain(t).all(|v| v.is_finite()))
    {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut mu_s, mut mu_t) = ([0.0; 2], [0.0; 2]);
    for (s, t) in pairs {
        for k in 0..2 {
            mu_s[k] += s[k] / n;
            mu_t[k] += t[k] / n;
        }
    }
    let (mut dot, mut cross) = (0.0, 0.0);
    for (s, t) in pairs {
        let (sx, sy) = (s[0] - mu_s[0], s[1] - mu_s[1]);
        let (tx, ty) = (t[0] - mu_t[0], t[1] - mu_t[1]);
        dot += sx * tx + sy * ty;
        cross += sx * ty - sy * tx;
    }
    let theta = cross.atan2(dot);
    let (sin, cos) = theta.sin_cos();
    Some(Pose2::new(
        mu_t[0] - (cos * mu_s[0] - sin * mu_s[1]),
        mu_t[1] - (sin * mu_s[0] + cos * mu_s[1]),
        theta,
    ))
}

/// Compares `estimate` with `truth`, both `(timestamp, world_from_robot)`, pose by
/// pose: each estimated pose is paired with the true pose nearest in time within
/// `tolerance_s` seconds, the pairs are aligned as `alignment` says, and the
/// remaining position and heading differences are the errors.
///
/// `None` when no pose pairs up (or the alignment cannot be computed).
pub fn absolute_trajectory_errors(
    estimate: &[(f64, Pose2)],
    truth: &[(f64, Pose2)],
    tolerance_s: f64,
    alignment: Alignment,
) -> Option<AbsoluteTrajectoryErrors> {
    let lookup = StampedLookup::new(truth);
    let find = |t: f64| lookup.nearest(t, tolerance_s);
    let mut pairs = Vec::with_capacity(estimate.len());
    let mut first_unmatched = None;
    for &(t, est) in estimate {
        match find(t) {
            Some(tru) => pairs.push((t, est, tru)),
            None => {
                first_unmatched.get_or_insert(t);
            }
        }
    }
    if pairs.is_empty() {
        return None;
    }
    let truth_from_estimate = match alignment {
        Alignment::Fixed(t) => t,
        Alignment::BestRigid => {
            let points: Vec<([f64; 2], [f64; 2])> = pairs
                .iter()
                .map(|(_, e, t)| ([e.x, e.y], [t.x, t.y]))
                .collect();
            align_rigid_2d(&points)?
        }
    };
    let mut translation = Vec::with_capacity(pairs.len());
    let mut rotation = Vec::with_capacity(pairs.len());
    let mut worst: Option<(f64, f64)> = None;
    for (t, est, tru) in &pairs {
        let aligned = truth_from_estimate * *est;
        let e = (aligned.x - tru.x).hypot(aligned.y - tru.y);
        translation.push(e);
        rotation.push(
            crate::normalize_angle(tru.theta - aligned.theta)
                .abs()
                .to_degrees(),
        );
        if worst.is_none_or(|w| e > w.1) {
            worst = Some((*t, e));
        }
    }
    Some(AbsoluteTrajectoryErrors {
        matched: pairs.len(),
        total: estimate.len(),
        first_unmatched,
        truth_from_estimate,
        translation_m: ErrorStats::of(&translation),
        rotation_deg: ErrorStats::of(&rotation),
        worst,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> Vec<(f64, Pose2)> {
        (0..n)
            .map(|i| (i as f64, Pose2::new(i as f64, 0.0, 0.1 * i as f64)))
            .collect()
    }

    #[test]
    fn exact_trajectory_has_zero_error_and_rigid_motion_changes_nothing() {
        let truth = line(10);
        let relations: Vec<PoseRelation> = (0..9)
            .map(|i| PoseRelation {
                t1: i as f64,
                t2: i as f64 + 1.0,
                delta: truth[i].1.between(&truth[i + 1].1),
            })
            .collect();
        let e = relative_pose_errors(&truth, &relations, 1e-4);
        assert_eq!((e.matched, e.total), (9, 9));
        assert!(e.translation_m.mean < 1e-12 && e.rotation_deg.mean < 1e-9);
        let moved: Vec<_> = truth
            .iter()
            .map(|(t, p)| (*t, Pose2::new(5.0, -2.0, 1.0) * *p))
            .collect();
        let e = relative_pose_errors(&moved, &relations, 1e-4);
        assert!(e.translation_m.mean < 1e-9 && e.rotation_deg.mean < 1e-7);
    }

    #[test]
    fn known_error_and_unmatched_relations() {
        let truth = line(3);
        let relations = [
            PoseRelation {
                t1: 0.0,
                t2: 1.0,
                delta: Pose2::new(1.1, 0.0, 0.1),
            },
            PoseRelation {
                t1: 0.0,
                t2: 7.5,
                delta: Pose2::IDENTITY,
            },
        ];
        let e = relative_pose_errors(&truth, &relations, 1e-4);
        assert_eq!((e.matched, e.total), (1, 2));
        assert!((e.translation_m.mean - 0.1).abs() < 1e-9);
        assert_eq!(e.first_unmatched.map(|r| r.t2), Some(7.5));
        // Within tolerance of a stamp, the nearest entry is used.
        let r = [PoseRelation {
            t1: 0.00005,
            t2: 0.99995,
            delta: truth[0].1.between(&truth[1].1),
        }];
        assert_eq!(relative_pose_errors(&truth, &r, 1e-4).matched, 1);
    }

    fn wiggly(n: usize) -> Vec<(f64, Pose2)> {
        (0..n)
            .map(|i| {
                let f = i as f64;
                (
                    0.2 * f,
                    Pose2::new(f.cos() * 3.0 + f, (0.3 * f).sin() * 2.0, 0.05 * f),
                )
            })
            .collect()
    }

    #[test]
    fn ate_of_the_truth_is_zero_and_rigid_motion_is_aligned_away() {
        let truth = wiggly(50);
        let e = absolute_trajectory_errors(&truth, &truth, 1e-4, Alignment::BestRigid).unwrap();
        assert_eq!((e.matched, e.total), (50, 50));
        assert!(
            e.translation_m.max < 1e-12 && e.rotation_deg.max < 1e-9,
            "{e:?}"
        );
        let motion = Pose2::new(-4.0, 7.5, 2.5);
        let moved: Vec<_> = truth.iter().map(|(t, p)| (*t, motion * *p)).collect();
        let e = absolute_trajectory_errors(&moved, &truth, 1e-4, Alignment::BestRigid).unwrap();
        assert!(
            e.translation_m.max < 1e-9 && e.rotation_deg.max < 1e-7,
            "{e:?}"
        );
        let back = e.truth_from_estimate * motion;
        assert!(back.translation_norm() < 1e-9 && back.theta.abs() < 1e-12);
        // Unaligned, the same motion is all error.
        let e = absolute_trajectory_errors(&moved, &truth, 1e-4, Alignment::Fixed(Pose2::IDENTITY))
            .unwrap();
        assert!(e.translation_m.mean > 1.0);
    }

    #[test]
    fn ate_statistics_and_matching() {
        let truth = wiggly(4);
        // Offsets of 0, 1, 2, 3 m along x; fixed alignment so they stay errors.
        let est: Vec<_> = truth
            .iter()
            .enumerate()
            .map(|(i, (t, p))| (*t + 5e-5, Pose2::new(p.x + i as f64, p.y, p.theta)))
            .chain([(99.0, Pose2::IDENTITY)])
            .collect();
        let e = absolute_trajectory_errors(&est, &truth, 1e-4, Alignment::Fixed(Pose2::IDENTITY))
            .unwrap();
        assert_eq!((e.matched, e.total, e.first_unmatched), (4, 5, Some(99.0)));
        assert!((e.translation_m.mean - 1.5).abs() < 1e-9);
        assert!((e.translation_m.median - 1.5).abs() < 1e-9);
        assert!((e.translation_m.rms - 3.5f64.sqrt()).abs() < 1e-9);
        assert!((e.translation_m.max - 3.0).abs() < 1e-9);
        assert_eq!(e.worst.map(|w| w.0), Some(truth[3].0 + 5e-5));
        assert!(
            absolute_trajectory_errors(&est[4..], &truth, 1e-4, Alignment::BestRigid).is_none()
        );
        assert!(align_rigid_2d(&[]).is_none());
        let one = align_rigid_2d(&[([1.0, 1.0], [2.0, 3.0])]).unwrap();
        assert_eq!(one, Pose2::new(1.0, 2.0, 0.0));
    }
}

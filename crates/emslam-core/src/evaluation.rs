//! Trajectory accuracy: the relative-pose metric of Kümmerle et al. (2009),
//! "On measuring the accuracy of SLAM algorithms".
//!
//! A relation says what the pose at `t2` looks like from the pose at `t1`
//! (`δ = x_t1⁻¹ · x_t2`, measured by hand-checked scan alignment). The error of an
//! estimate is `ε = δ⁻¹ · (x̂_t1⁻¹ · x̂_t2)`; we report its translation `|ε_xy|`
//! (metres) and rotation `|ε_θ|` (degrees) as mean ± standard deviation, the way
//! the benchmark tables quote them, and the mean squared errors as in the paper's
//! definition.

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

/// Scores `trajectory` (timestamp, pose) against `relations`; a timestamp matches
/// a trajectory entry within `tolerance_s` seconds (the nearest one is taken).
pub fn relative_pose_errors(
    trajectory: &[(f64, Pose2)],
    relations: &[PoseRelation],
    tolerance_s: f64,
) -> RelationErrors {
    let mut sorted: Vec<(f64, Pose2)> = trajectory.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let find = |t: f64| -> Option<Pose2> {
        let i = sorted.partition_point(|e| e.0 < t);
        [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| sorted.get(j))
            .filter(|e| (e.0 - t).abs() <= tolerance_s)
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|e| e.1)
    };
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
}

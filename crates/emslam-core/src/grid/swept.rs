//! Scan insertion that updates every cell of the swept area once per scan.
//!
//! [`OccupancyGrid::insert_scan`] traces one line per beam, so a cell is updated as
//! often as beams cross it: at coarse cells many times per scan, at cells finer than
//! the gap between beams (1° at 5 m is 8.7 cm) once or not at all. The number of
//! updates a cell receives, and so its information, then depends on the cell size,
//! which is not a property of the environment. The paper's property (iii) (MI is
//! nearly independent of the resolution, Fig. 5 e–h) and its Appendix A assume the
//! sensor observes the whole area it sweeps, as MRPT's insertion does by filling the
//! sector between beams.
//!
//! [`OccupancyGrid::insert_scan_swept`] implements that: each cell whose centre lies
//! within the scan's field of view takes the reading of the nearest beam (by bearing)
//! and is updated once: free when its centre is nearer than the reading by more than
//! half a cell, occupied when it is within half a cell of a return, untouched beyond.
//! The same [`BeamModel`] deltas, clamp and range rules apply.

use std::f64::consts::TAU;

use crate::Pose2;
use crate::scan::LaserScan;

use super::insert::{BeamModel, is_insertable};
use super::tiles::CellIndex;
use super::{CellRect, OccupancyGrid};

/// How far one beam's reading reaches and whether it ends on an obstacle.
#[derive(Clone, Copy, Debug)]
struct Reach {
    range: f64,
    hit: bool,
}

impl OccupancyGrid {
    /// Fuses one scan taken from `world_from_laser`, updating every cell of the area
    /// it swept exactly once (see the module documentation).
    ///
    /// The cost is proportional to the cells in the bounding rectangle of the scan,
    /// not to the beams; use [`OccupancyGrid::insert_scan`] in the filter's hot loop.
    /// Returns the number of beams used.
    ///
    /// # Example
    /// ```
    /// use emslam_core::{LaserScan, OccupancyGrid, Pose2};
    /// use emslam_core::grid::insert::BeamModel;
    /// let scan = LaserScan {
    ///     angle_start: 0.0,
    ///     angle_step: std::f64::consts::TAU / 360.0,
    ///     ranges: vec![2.003; 360],
    ///     no_return_range: 30.0,
    /// };
    /// let mut grid = OccupancyGrid::new(0.01);
    /// grid.insert_scan_swept(&Pose2::new(0.0, 0.0, 0.0), &scan, &BeamModel::default());
    /// // Between two beams at 1.5 m the free space is still observed.
    /// let between = grid.cell_from_world([1.5 * 0.5f64.to_radians().cos(), 1.5 * 0.5f64.to_radians().sin()]);
    /// assert!(grid.p_occupied(between) < 0.5);
    /// assert!(grid.p_occupied(grid.cell_from_world([0.0, 2.003])) > 0.5);
    /// assert_eq!(grid.p_occupied(grid.cell_from_world([0.0, 2.1])), 0.5);
    /// ```
    pub fn insert_scan_swept(
        &mut self,
        world_from_laser: &Pose2,
        scan: &LaserScan,
        model: &BeamModel,
    ) -> usize {
        if !is_insertable(world_from_laser) || scan.ranges.is_empty() {
            return 0;
        }
        // The same per-beam rules as `insert_scan`: long returns are cut and mark
        // nothing; no-returns clear up to `no_return_free_range`.
        let reaches: Vec<Option<Reach>> = scan
            .ranges
            .iter()
            .map(|&r| {
                model
                    .beam_reach(scan, r)
                    .map(|(range, hit)| Reach { range, hit })
            })
            .collect();
        let used = reaches.iter().flatten().count();
        let far = reaches
            .iter()
            .flatten()
            .map(|r| r.range)
            .fold(0.0, f64::max);
        if used == 0 {
            return 0;
        }
        let h = self.resolution();
        let half = 0.5 * h;
        // Bounding rectangle: the sensor and every beam's end (plus half a cell for
        // hits drawn up to half a cell beyond the reading).
        let origin = self.cell_from_world([world_from_laser.x, world_from_laser.y]);
        let mut rect = CellRect {
            min: origin,
            max: origin,
        };
        for (i, reach) in reaches.iter().enumerate() {
            if let Some(reach) = reach {
                let b = scan.bearing(i);
                let d = reach.range + half;
                let end = world_from_laser.transform_point([d * b.cos(), d * b.sin()]);
                let c = self.cell_from_world(end);
                rect = rect.union(&CellRect { min: c, max: c });
            }
        }
        // Beams are interpolated between their bearings, so the swept area can bulge
        // past the end points by up to half a beam gap; pad by that.
        let pad = ((far * scan.angle_step.abs() * 0.5) / h).ceil() as i32 + 1;
        rect.min.x -= pad;
        rect.min.y -= pad;
        rect.max.x += pad;
        rect.max.y += pad;
        self.reserve(rect);
        let n = scan.ranges.len() as i64;
        let step = scan.angle_step;
        // A full turn: bearings wrap, and beam n−1 neighbours beam 0.
        let full_turn = step != 0.0 && (step.abs() * n as f64 - TAU).abs() < 1e-6;
        let laser_from_world = world_from_laser.inverse();
        let far_sq = (far + half) * (far + half);
        let sensor = [world_from_laser.x, world_from_laser.y];
        for y in rect.min.y..=rect.max.y {
            // Only the chord of this row inside the disc of radius `far` can be swept.
            let dy = (y as f64 + 0.5) * h - sensor[1];
            let chord_sq = far_sq - dy * dy;
            if chord_sq < 0.0 {
                continue;
            }
            let chord = chord_sq.sqrt();
            let x_lo = (((sensor[0] - chord) / h).floor() as i32 - 1).max(rect.min.x);
            let x_hi = (((sensor[0] + chord) / h).ceil() as i32 + 1).min(rect.max.x);
            for x in x_lo..=x_hi {
                let cell = CellIndex { x, y };
                let p = laser_from_world.transform_point(self.world_from_cell(cell));
                let d_sq = p[0] * p[0] + p[1] * p[1];
                if d_sq > far_sq {
                    continue;
                }
                let beam = if step == 0.0 {
                    0
                } else {
                    // Bearing past the first beam, in the scan's sweep direction,
                    // in [0, 2π): right for any field of view, even one across ±π.
                    let b = fast_atan2(p[1], p[0]);
                    let rel = if step > 0.0 {
                        (b - scan.angle_start).rem_euclid(TAU)
                    } else {
                        (scan.angle_start - b).rem_euclid(TAU)
                    };
                    let k = (rel / step.abs()).round() as i64;
                    if full_turn {
                        k.rem_euclid(n)
                    } else if k < n {
                        k
                    } else if ((rel - TAU) / step.abs()).round() as i64 == 0 {
                        // Just before the first beam.
                        0
                    } else {
                        // Outside the field of view (beyond half a step past its ends).
                        continue;
                    }
                };
                let Some(reach) = reaches[beam as usize] else {
                    continue;
                };
                let d = d_sq.sqrt();
                if d <= reach.range - half {
                    self.update_reserved(cell, model.free_delta, model.clamp);
                } else if d <= reach.range + half {
                    let delta = if reach.hit {
                        model.hit_delta
                    } else {
                        model.free_delta
                    };
                    self.update_reserved(cell, delta, model.clamp);
                }
            }
        }
        used
    }
}

/// `atan2(y, x)` to within 1.7·10⁻⁶ rad (an odd degree-11 minimax polynomial on `[0, 1]` with the
/// octant folded in), several times cheaper than `f64::atan2`. Swept insertion
/// evaluates it once per cell only to pick the nearest beam, which this error moves
/// by less than a millimetre at 30 m (the test bounds it by 5·10⁻⁶ rad).
#[inline]
fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let s = a * a;
    let mut r = a
        * (0.999_977_26
            + s * (-0.332_623_47
                + s * (0.193_543_46
                    + s * (-0.116_432_87 + s * (0.052_653_32 - s * 0.011_721_20)))));
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

#[cfg(test)]
mod tests {
    #[test]
    fn fast_atan2_is_close_to_atan2() {
        for k in 0..10_000 {
            let a = k as f64 * 0.000_628_3 - std::f64::consts::PI;
            for r in [0.01, 1.0, 30.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                let d = crate::normalize_angle(super::fast_atan2(y, x) - y.atan2(x));
                assert!(d.abs() < 5e-6, "{a}: {d}");
            }
        }
    }

    use super::*;

    fn ring(range: f32, beams: usize) -> LaserScan {
        LaserScan {
            angle_start: 0.0,
            angle_step: std::f64::consts::TAU / beams as f64,
            ranges: vec![range; beams],
            no_return_range: 30.0,
        }
    }

    #[test]
    fn every_swept_cell_is_updated_once() {
        let m = BeamModel::default();
        let mut g = OccupancyGrid::new(0.01);
        g.insert_scan_swept(&Pose2::new(0.0, 0.0, 0.3), &ring(1.0, 360), &m);
        let free = m.free_delta as i8;
        for k in 0..200 {
            let a = k as f64 * 0.0314;
            let c = g.cell_from_world([0.6 * a.cos(), 0.6 * a.sin()]);
            assert_eq!(g.log_odds(c), free, "bearing {a}");
        }
    }

    #[test]
    fn a_half_scan_leaves_the_back_unobserved() {
        let m = BeamModel::default();
        let mut g = OccupancyGrid::new(0.05);
        let s = LaserScan {
            angle_start: -std::f64::consts::FRAC_PI_2,
            angle_step: std::f64::consts::PI / 180.0,
            ranges: vec![2.0; 181],
            no_return_range: 30.0,
        };
        g.insert_scan_swept(&Pose2::new(0.0, 0.0, 0.0), &s, &m);
        assert!(g.p_occupied(g.cell_from_world([1.0, 0.0])) < 0.5);
        assert_eq!(g.p_occupied(g.cell_from_world([-1.0, 0.0])), 0.5);
    }
}

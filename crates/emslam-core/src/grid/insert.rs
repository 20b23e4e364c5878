//! The inverse sensor model of a laser beam and its fusion into a grid.
//!
//! Fig. 3 of Blanco et al. (2008) in discrete form: every cell the beam crosses
//! before its end point is made more likely free (`free_delta`), the end-point cell
//! more likely occupied (`hit_delta`), and nothing beyond it changes. Each update is
//! eq. (3) done in log-odds, clamped to `±clamp` quanta so cells can still change
//! their minds when the world (or the pose estimate) changes.
//!
//! Beams with no return clear free space up to `no_return_free_range` and mark
//! nothing occupied; returns longer than `max_usable_range` are cut there and also
//! mark nothing, because at long range one degree of bearing error is already
//! several cells of position error.
//!
//! All free updates of a scan are applied before its hits, so a neighbouring beam
//! that grazes a wall cell cannot erase the hit the scan itself put there.

use crate::Pose2;
use crate::scan::LaserScan;

use super::cells::{LOG_ODDS_QUANTUM, LogOdds, add_clamped};
use super::raycast::trace_line;
use super::tiles::{CellIndex, TILE_SIDE};
use super::{CellRect, OccupancyGrid};

/// Parameters of the discrete inverse sensor model, in log-odds quanta.
#[derive(Clone, Debug, PartialEq)]
pub struct BeamModel {
    /// Log-odds added to a beam's end-point cell (quanta of [`LOG_ODDS_QUANTUM`]).
    pub hit_delta: i16,
    /// Log-odds added to each cell a beam crosses (negative).
    pub free_delta: i16,
    /// Bound on the magnitude of any cell, quanta (≤ 127).
    pub clamp: i16,
    /// Returns beyond this range (metres) update free space only, up to it.
    pub max_usable_range: f64,
    /// Free space cleared along a beam with no return, metres (0 disables).
    pub no_return_free_range: f64,
}

impl Default for BeamModel {
    /// p(occ | hit) = 0.7, p(occ | pass) = 0.4, clamp at p ∈ [0.0025, 0.9975].
    fn default() -> Self {
        BeamModel {
            hit_delta: ((0.7f64 / 0.3).ln() / LOG_ODDS_QUANTUM).round() as i16,
            free_delta: -((0.6f64 / 0.4).ln() / LOG_ODDS_QUANTUM).round() as i16,
            clamp: 120,
            max_usable_range: 30.0,
            no_return_free_range: 8.0,
        }
    }
}

impl BeamModel {
    /// Checks that the parameters describe a usable model; returns what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.hit_delta <= 0 {
            return Err(format!("hit_delta must be > 0, got {}", self.hit_delta));
        }
        if self.free_delta >= 0 {
            return Err(format!("free_delta must be < 0, got {}", self.free_delta));
        }
        if !(1..=127).contains(&self.clamp) {
            return Err(format!("clamp must be in 1..=127, got {}", self.clamp));
        }
        if !(self.max_usable_range.is_finite() && self.max_usable_range > 0.0) {
            return Err(format!(
                "max_usable_range must be a positive number of metres, got {}",
                self.max_usable_range
            ));
        }
        if !(self.no_return_free_range.is_finite() && self.no_return_free_range >= 0.0) {
            return Err(format!(
                "no_return_free_range must be ≥ 0 metres, got {}",
                self.no_return_free_range
            ));
        }
        Ok(())
    }

    /// How far a reading `r` of `scan` updates the grid (metres) and whether it marks
    /// an obstacle at that distance; `None` for readings that update nothing (NaN,
    /// ≤ 0, or a zero reach). Returns beyond `max_usable_range` are cut there and
    /// mark nothing; no-returns clear up to `no_return_free_range`.
    pub fn beam_reach(&self, scan: &LaserScan, r: f32) -> Option<(f64, bool)> {
        let (reach, hit) = if scan.is_return(r) {
            let r = r as f64;
            if r <= self.max_usable_range {
                (r, true)
            } else {
                (self.max_usable_range, false)
            }
        } else if r.is_finite() && r as f64 >= scan.no_return_range {
            (self.no_return_free_range.min(self.max_usable_range), false)
        } else {
            return None;
        };
        (reach > 0.0).then_some((reach, hit))
    }

    /// The cell value a single hit leaves in an unknown cell.
    pub fn single_hit_value(&self) -> LogOdds {
        self.hit_delta.clamp(-self.clamp, self.clamp) as LogOdds
    }
}

/// Largest |x| or |y| (metres) of a sensor pose that [`OccupancyGrid::insert_scan`]
/// accepts.
pub const MAX_COORDINATE: f64 = 1.0e6;

/// Whether scans may be inserted from this pose: finite and within
/// [`MAX_COORDINATE`] of the origin. Poses this far out are corrupt input, not a
/// robot: refusing them beats allocating a grid the size of a continent.
pub(crate) fn is_insertable(world_from_laser: &Pose2) -> bool {
    world_from_laser.is_finite()
        && world_from_laser.x.abs() < MAX_COORDINATE
        && world_from_laser.y.abs() < MAX_COORDINATE
}

/// Where one beam ends and whether it marks an obstacle there.
#[derive(Clone, Copy, Debug)]
struct BeamEnd {
    cell: CellIndex,
    hit: bool,
}

impl OccupancyGrid {
    /// Fuses one scan taken from `world_from_laser` into the grid.
    ///
    /// Returns the number of beams used (invalid readings — NaN, ≤ 0 — are skipped).
    pub fn insert_scan(
        &mut self,
        world_from_laser: &Pose2,
        scan: &LaserScan,
        model: &BeamModel,
    ) -> usize {
        if !is_insertable(world_from_laser) {
            return 0;
        }
        let origin = self.cell_from_world([world_from_laser.x, world_from_laser.y]);
        let mut ends: Vec<BeamEnd> = Vec::with_capacity(scan.ranges.len());
        let mut rect = CellRect {
            min: origin,
            max: origin,
        };
        for (bearing, r) in scan.beams() {
            let Some((reach, hit)) = model.beam_reach(scan, r) else {
                continue;
            };
            let end_in_world =
                world_from_laser.transform_point([reach * bearing.cos(), reach * bearing.sin()]);
            let cell = self.cell_from_world(end_in_world);
            rect = rect.union(&CellRect {
                min: cell,
                max: cell,
            });
            ends.push(BeamEnd { cell, hit });
        }
        self.reserve(rect);
        // The cells of a ray go to the tiles in runs (a ray never comes back to a
        // tile it left: it is monotone in x and y), written in the ray's order.
        let free = |v| add_clamped(v, model.free_delta, model.clamp);
        let mut run: Vec<u16> = Vec::with_capacity(TILE_SIDE as usize * 2);
        for end in &ends {
            let mut run_tile = None;
            trace_line(origin, end.cell, |c| {
                let (t, o) = c.split();
                if run_tile != Some(t) {
                    if let Some(previous) = run_tile {
                        self.tiles.write_run(previous, &run, free);
                    }
                    run.clear();
                    run_tile = Some(t);
                }
                run.push(o as u16);
            });
            if let Some(last) = run_tile {
                self.tiles.write_run(last, &run, free);
                run.clear();
            }
            if !end.hit {
                self.update_reserved(end.cell, model.free_delta, model.clamp);
            }
        }
        for end in ends.iter().filter(|e| e.hit) {
            self.update_reserved(end.cell, model.hit_delta, model.clamp);
        }
        ends.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(ranges: Vec<f32>) -> LaserScan {
        let n = ranges.len();
        LaserScan {
            angle_start: -std::f64::consts::FRAC_PI_2,
            angle_step: std::f64::consts::PI / (n.max(2) - 1) as f64,
            ranges,
            no_return_range: 80.0,
        }
    }

    #[test]
    fn default_model_is_valid_and_has_sensible_deltas() {
        let m = BeamModel::default();
        m.validate().unwrap();
        assert_eq!(m.hit_delta, 17);
        assert_eq!(m.free_delta, -8);
    }

    #[test]
    fn beam_frees_the_ray_and_marks_the_end() {
        let mut g = OccupancyGrid::new(0.1);
        let s = LaserScan {
            angle_start: 0.0,
            angle_step: 0.0,
            ranges: vec![2.0],
            no_return_range: 80.0,
        };
        let m = BeamModel::default();
        assert_eq!(g.insert_scan(&Pose2::new(0.05, 0.05, 0.0), &s, &m), 1);
        for i in 0..20 {
            assert!(g.p_occupied(CellIndex { x: i, y: 0 }) < 0.5, "cell {i}");
        }
        assert!(g.p_occupied(CellIndex { x: 20, y: 0 }) > 0.5);
        assert_eq!(g.p_occupied(CellIndex { x: 21, y: 0 }), 0.5);
        assert_eq!(g.p_occupied(CellIndex { x: 5, y: 1 }), 0.5);
    }

    #[test]
    fn no_return_clears_up_to_the_cap_and_marks_nothing() {
        let mut g = OccupancyGrid::new(0.1);
        let m = BeamModel {
            no_return_free_range: 3.0,
            ..BeamModel::default()
        };
        let s = LaserScan {
            angle_start: 0.0,
            angle_step: 0.0,
            ranges: vec![81.83],
            no_return_range: 81.83,
        };
        g.insert_scan(&Pose2::new(0.05, 0.05, 0.0), &s, &m);
        assert!(g.p_occupied(CellIndex { x: 29, y: 0 }) < 0.5);
        assert!(g.p_occupied(CellIndex { x: 30, y: 0 }) < 0.5);
        assert_eq!(g.p_occupied(CellIndex { x: 31, y: 0 }), 0.5);
        let b = g.known_bounds().unwrap();
        assert!(b.max.x <= 30);
    }

    #[test]
    fn absurd_poses_insert_nothing() {
        let mut g = OccupancyGrid::new(0.1);
        let s = scan(vec![1.0; 10]);
        assert_eq!(
            g.insert_scan(&Pose2::new(1e9, 0.0, 0.0), &s, &BeamModel::default()),
            0
        );
        assert_eq!(
            g.insert_scan(&Pose2::new(f64::NAN, 0.0, 0.0), &s, &BeamModel::default()),
            0
        );
        assert_eq!(g.allocated_tiles(), 0);
    }

    #[test]
    fn invalid_readings_are_skipped() {
        let mut g = OccupancyGrid::new(0.1);
        let used = g.insert_scan(
            &Pose2::IDENTITY,
            &scan(vec![f32::NAN, -1.0, 0.0, 1.0, f32::INFINITY]),
            &BeamModel::default(),
        );
        assert_eq!(used, 1);
    }

    #[test]
    fn grazing_beams_do_not_erase_hits_of_the_same_scan() {
        // Two beams: one ends on cell (10,0), the other passes through it.
        let mut g = OccupancyGrid::new(0.1);
        let s = LaserScan {
            angle_start: 0.0,
            angle_step: 0.0001,
            ranges: vec![1.05, 2.05],
            no_return_range: 80.0,
        };
        g.insert_scan(&Pose2::new(0.05, 0.05, 0.0), &s, &BeamModel::default());
        assert!(g.p_occupied(CellIndex { x: 10, y: 0 }) > 0.5);
    }
}

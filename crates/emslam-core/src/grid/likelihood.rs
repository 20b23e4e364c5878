//! What a scan matcher reads from a grid: the distance from a beam's end point to
//! the nearest cell that looks occupied, in a small window.
//!
//! This is the windowed likelihood field of GMapping's matcher: the score of an end
//! point is `exp(-d² / 2σ²)` where `d` is the distance to the centre of the
//! nearest occupied cell within `±window` cells, and a candidate cell only counts
//! when the cell just in front of it, seen from the sensor, is free — so a beam is
//! never matched against the back of a wall. The minimum over the window is
//! continuous in the end point, which lets a hill climber refine below the cell size.

use super::OccupancyGrid;
use super::cells::LogOdds;
use super::tiles::CellIndex;

/// The window search of [`OccupancyGrid::nearest_hit_sq`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HitQuery {
    /// Half-width of the search window, cells.
    pub window: i32,
    /// A cell counts as occupied at or above this log-odds.
    pub occupied_at: LogOdds,
    /// The cell in front counts as free at or below this log-odds.
    pub free_at: LogOdds,
}

impl OccupancyGrid {
    /// Squared distance (m²) from `end_in_world` to the nearest occupied cell centre
    /// within the query window whose cell towards the sensor (`toward_sensor`, a unit
    /// vector pointing from the end point back to the sensor) is free; `None` when
    /// there is none.
    #[inline]
    pub fn nearest_hit_sq(
        &self,
        end_in_world: [f64; 2],
        toward_sensor: [f64; 2],
        query: &HitQuery,
    ) -> Option<f64> {
        let res = self.resolution();
        let c = self.cell_from_world(end_in_world);
        // The "free" probe: one and a half cells back along the beam.
        let back = 1.5 * res;
        let f = self.cell_from_world([
            end_in_world[0] + back * toward_sensor[0],
            end_in_world[1] + back * toward_sensor[1],
        ]);
        let mut best = f64::INFINITY;
        for dy in -query.window..=query.window {
            for dx in -query.window..=query.window {
                let cell = CellIndex {
                    x: c.x + dx,
                    y: c.y + dy,
                };
                if self.log_odds(cell) < query.occupied_at {
                    continue;
                }
                let free = CellIndex {
                    x: f.x + dx,
                    y: f.y + dy,
                };
                if self.log_odds(free) > query.free_at {
                    continue;
                }
                let w = self.world_from_cell(cell);
                let d2 = (w[0] - end_in_world[0]).powi(2) + (w[1] - end_in_world[1]).powi(2);
                best = best.min(d2);
            }
        }
        best.is_finite().then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_nearest_wall_with_free_space_in_front() {
        let mut g = OccupancyGrid::new(0.1);
        // A wall at column 10, free space at columns < 10.
        for y in -5..5 {
            g.set_log_odds(CellIndex { x: 10, y }, 60);
            for x in 0..10 {
                g.set_log_odds(CellIndex { x, y }, -60);
            }
        }
        let q = HitQuery {
            window: 2,
            occupied_at: 10,
            free_at: -1,
        };
        // End point 0.12 m in front of the wall centre (x = 1.05).
        let d2 = g.nearest_hit_sq([0.93, 0.05], [-1.0, 0.0], &q).unwrap();
        assert!((d2.sqrt() - 0.12).abs() < 1e-9);
        // Seen from behind the wall, the free probe lands in unknown space: no match.
        assert!(g.nearest_hit_sq([1.15, 0.05], [1.0, 0.0], &q).is_none());
        // Far from anything: no match.
        assert!(g.nearest_hit_sq([5.0, 5.0], [-1.0, 0.0], &q).is_none());
    }
}

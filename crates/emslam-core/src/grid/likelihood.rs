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
use super::tiles::{CellIndex, TILE_SHIFT};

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

/// `floor` for values well inside the `i32` range, without a libm call (the
/// baseline x86-64 target has no rounding instruction, and this sits in the
/// innermost loop of scan matching).
#[inline(always)]
pub(crate) fn floor_i32(v: f64) -> i32 {
    let i = v as i32;
    if (i as f64) > v { i - 1 } else { i }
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
        let inv = 1.0 / res;
        let (fx, fy) = (end_in_world[0] * inv, end_in_world[1] * inv);
        let c = CellIndex {
            x: floor_i32(fx),
            y: floor_i32(fy),
        };
        // End point relative to the centre of its cell, in cells.
        let (ox, oy) = (fx - c.x as f64 - 0.5, fy - c.y as f64 - 0.5);
        // The "free" probe: one and a half cells back along the beam.
        let f = CellIndex {
            x: floor_i32(fx + 1.5 * toward_sensor[0]),
            y: floor_i32(fy + 1.5 * toward_sensor[1]),
        };
        let w = query.window;
        let mut best = f64::INFINITY;
        let consider = |best: &mut f64, dx: i32, dy: i32| {
            let free = CellIndex {
                x: f.x + dx,
                y: f.y + dy,
            };
            if self.log_odds(free) > query.free_at {
                return;
            }
            let d2 = (dx as f64 - ox).powi(2) + (dy as f64 - oy).powi(2);
            *best = best.min(d2);
        };
        let (t0, o0) = CellIndex {
            x: c.x - w,
            y: c.y - w,
        }
        .split();
        let (t1, _) = CellIndex {
            x: c.x + w,
            y: c.y + w,
        }
        .split();
        // Rows from the end point's outwards: a row whose nearest possible cell is
        // no nearer than the best hit so far cannot improve it, and neither can
        // the rows beyond it (the minimum, hence the score, is unchanged; on a
        // wall, most of a wide window is never read).
        let rows = std::iter::once(0).chain((1..=w).flat_map(|k| [-k, k]));
        let row_is_useful = |dy: i32, best: f64| (dy as f64 - oy).powi(2) < best;
        let (p0, q0) = CellIndex {
            x: f.x - w,
            y: f.y - w,
        }
        .split();
        let (p1, _) = CellIndex {
            x: f.x + w,
            y: f.y + w,
        }
        .split();
        if t0 == t1 && p0 == t0 && p1 == t0 && w <= 5 {
            // Both windows, the end point's and the probe's, sit in one tile (the
            // common case): index it directly.
            let tile = self.tiles.get(t0)?;
            let cells = tile.cells();
            const ROWS_OUTWARDS: [i32; 11] = [0, -1, 1, -2, 2, -3, 3, -4, 4, -5, 5];
            let side = (2 * w + 1) as usize;
            for &dy in &ROWS_OUTWARDS[..side] {
                if !row_is_useful(dy, best) {
                    continue;
                }
                let row = o0 + ((dy + w) << TILE_SHIFT) as usize;
                let probe_row = q0 + ((dy + w) << TILE_SHIFT) as usize;
                if w == 1 {
                    // The default window, unrolled: one bounds check per row.
                    let (Some(window_row), Some(probe_cells)) =
                        (cells.get(row..row + 3), cells.get(probe_row..probe_row + 3))
                    else {
                        continue;
                    };
                    for k in 0..3 {
                        if window_row[k] >= query.occupied_at && probe_cells[k] <= query.free_at {
                            let dx = k as i32 - 1;
                            let d2 = (dx as f64 - ox).powi(2) + (dy as f64 - oy).powi(2);
                            best = best.min(d2);
                        }
                    }
                    continue;
                }
                for dx in -w..=w {
                    let k = (dx + w) as usize;
                    if cells[row + k] >= query.occupied_at && cells[probe_row + k] <= query.free_at
                    {
                        let d2 = (dx as f64 - ox).powi(2) + (dy as f64 - oy).powi(2);
                        best = best.min(d2);
                    }
                }
            }
        } else if t0 == t1 {
            // The whole window sits in one tile (the common case): index it directly.
            let tile = self.tiles.get(t0)?;
            let cells = tile.cells();
            for dy in rows {
                if !row_is_useful(dy, best) {
                    continue;
                }
                let row = o0 + ((dy + w) << TILE_SHIFT) as usize;
                for dx in -w..=w {
                    let v = cells[row + (dx + w) as usize];
                    if v >= query.occupied_at {
                        consider(&mut best, dx, dy);
                    }
                }
            }
        } else {
            for dy in rows {
                if !row_is_useful(dy, best) {
                    continue;
                }
                for dx in -w..=w {
                    let v = self.log_odds(CellIndex {
                        x: c.x + dx,
                        y: c.y + dy,
                    });
                    if v >= query.occupied_at {
                        consider(&mut best, dx, dy);
                    }
                }
            }
        }
        best.is_finite().then_some(best * res * res)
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
        // Same answers where the window straddles tiles (column 63/64 boundary).
        let mut h = OccupancyGrid::new(0.1);
        for y in -5..5 {
            h.set_log_odds(CellIndex { x: 64, y }, 60);
            for x in 54..64 {
                h.set_log_odds(CellIndex { x, y }, -60);
            }
        }
        let d2 = h.nearest_hit_sq([6.33, 0.05], [-1.0, 0.0], &q).unwrap();
        assert!((d2.sqrt() - 0.12).abs() < 1e-9);
        let d2 = h.nearest_hit_sq([6.33, 0.0], [-1.0, 0.0], &q).unwrap();
        assert!((d2 - (0.12f64.powi(2) + 0.05f64.powi(2))).abs() < 1e-9);
        // Far from anything: no match.
        assert!(g.nearest_hit_sq([5.0, 5.0], [-1.0, 0.0], &q).is_none());
    }

    proptest::proptest! {
        /// The row-skipping search finds exactly the minimum of a full scan of
        /// the window, on random grids, end points and windows (tile edges included,
        /// and windows with their probe cells inside one tile).
        #[test]
        fn equals_the_brute_force_minimum(
            cells in proptest::collection::vec(((58..70i32, -6..12i32), -60..60i8), 0..180),
            end in (5.8f64..7.0, -0.6f64..1.2),
            angle in 0.0f64..std::f64::consts::TAU,
            window in 0..4i32,
        ) {
            let mut g = OccupancyGrid::new(0.1);
            for ((x, y), v) in &cells {
                g.set_log_odds(CellIndex { x: *x, y: *y }, *v);
            }
            let q = HitQuery { window, occupied_at: 10, free_at: -1 };
            let toward = [angle.cos(), angle.sin()];
            let inv = 1.0 / 0.1;
            let (fx, fy) = (end.0 * inv, end.1 * inv);
            let (cx, cy) = (fx.floor() as i32, fy.floor() as i32);
            let (ox, oy) = (fx - cx as f64 - 0.5, fy - cy as f64 - 0.5);
            let (px, py) = ((fx + 1.5 * toward[0]).floor() as i32, (fy + 1.5 * toward[1]).floor() as i32);
            let mut best = f64::INFINITY;
            for dy in -window..=window {
                for dx in -window..=window {
                    let occupied = g.log_odds(CellIndex { x: cx + dx, y: cy + dy }) >= q.occupied_at;
                    let free = g.log_odds(CellIndex { x: px + dx, y: py + dy }) <= q.free_at;
                    if occupied && free {
                        best = best.min((dx as f64 - ox).powi(2) + (dy as f64 - oy).powi(2));
                    }
                }
            }
            let expected = best.is_finite().then_some(best * 0.1 * 0.1);
            let got = g.nearest_hit_sq([end.0, end.1], toward, &q);
            proptest::prop_assert_eq!(got, expected);
        }
    }
}

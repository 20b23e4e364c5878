//! Collision-free paths for a circular robot on the most likely map.
//!
//! The particle's grid is coarsened to planning cells ([`PlanningGrid`]): a cell is
//! an *obstacle* if any of its map cells is occupied, *free* if at least half of
//! them are free and none is occupied, and *unknown* otherwise. Obstacles are
//! inflated by the robot's radius plus a clearance: a planning cell is *blocked*
//! when its centre is within that distance of the centre of an occupied map cell,
//! or of an unknown planning cell that borders free space (unseen space may hide
//! a wall, so the robot keeps the same clearance from it).
//! The robot may travel over free, unblocked cells only (never into the unknown,
//! which is what frontiers are for). One Dijkstra search from the robot's cell
//! (8-connected, no corner cutting, `pathfinding::dijkstra_all`) gives the distance
//! to every reachable cell at once, so all candidates of a decision share one
//! search; a path is then read back from the search tree and smoothed by
//! line-of-sight shortcuts over traversable cells ([`PlanningGrid::smooth`]).

use std::collections::HashMap;

use emslam_core::OccupancyGrid;
use emslam_core::grid::cells::log_odds_from_probability;
use emslam_core::grid::raycast::trace_line;
use emslam_core::grid::tiles::CellIndex;
use pathfinding::directed::dijkstra::dijkstra_all;

use crate::config::PlannerConfig;

/// What a planning cell holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    /// Never (or not enough) observed.
    Unknown,
    /// Observed free.
    Free,
    /// Holds an occupied map cell.
    Obstacle,
}

/// The coarsened, inflated map the planner searches.
#[derive(Clone, Debug)]
pub struct PlanningGrid {
    /// Planning cell side, metres.
    cell_m: f64,
    /// World position of the lower-left corner of cell (0, 0), metres.
    origin: [f64; 2],
    width: usize,
    height: usize,
    state: Vec<CellState>,
    blocked: Vec<bool>,
}

/// The search from the robot's cell: distance (metres) and parent of every
/// reachable planning cell.
#[derive(Clone, Debug)]
pub struct Reach {
    start: (i32, i32),
    parents: HashMap<(i32, i32), ((i32, i32), u64)>,
}

/// Fixed-point unit of path costs: costs are integers for Dijkstra, in
/// millimetres-per-cell so that √2 is represented to 1e-3.
const COST_UNIT: f64 = 1000.0;

impl PlanningGrid {
    /// Coarsens and inflates `grid` (see the module docs). `None` when the grid has
    /// observed nothing.
    pub fn new(grid: &OccupancyGrid, config: &PlannerConfig) -> Option<PlanningGrid> {
        let bounds = grid.known_bounds()?;
        let res = grid.resolution();
        let k = (config.cell_m / res).round().max(1.0) as i32;
        let cell_m = k as f64 * res;
        // Planning cell (i, j) covers map cells [x0 + k·i, x0 + k·(i+1)).
        let x0 = bounds.min.x.div_euclid(k) * k;
        let y0 = bounds.min.y.div_euclid(k) * k;
        let width = ((bounds.max.x - x0) / k + 1) as usize;
        let height = ((bounds.max.y - y0) / k + 1) as usize;
        let occupied_at = log_odds_from_probability(config.occupied_p);
        let free_at = log_odds_from_probability(config.free_p);
        let mut state = vec![CellState::Unknown; width * height];
        // Centres of the map cells the robot must keep clear of.
        let mut occupied_centres: Vec<[f64; 2]> = Vec::new();
        let mut unknown_planning_cells: Vec<(usize, usize)> = Vec::new();
        let half = (k * k) as usize / 2;
        for j in 0..height {
            for i in 0..width {
                let (mut free, mut occupied) = (0usize, false);
                for dy in 0..k {
                    for dx in 0..k {
                        let c = CellIndex {
                            x: x0 + k * i as i32 + dx,
                            y: y0 + k * j as i32 + dy,
                        };
                        let v = grid.log_odds(c);
                        if v >= occupied_at {
                            occupied = true;
                            occupied_centres.push(grid.world_from_cell(c));
                        } else if v <= free_at {
                            free += 1;
                        }
                    }
                }
                state[j * width + i] = if occupied {
                    CellState::Obstacle
                } else if free >= half.max(1) {
                    CellState::Free
                } else {
                    unknown_planning_cells.push((i, j));
                    CellState::Unknown
                };
            }
        }
        let origin = [x0 as f64 * res, y0 as f64 * res];
        let mut planning = PlanningGrid {
            cell_m,
            origin,
            width,
            height,
            state,
            blocked: vec![false; width * height],
        };
        // Stamp a disc of the inflation radius around every occupied map cell and,
        // since a wall may hide in space never seen (a door recess seen at a grazing
        // angle), around every unknown planning cell next to free space.
        let r = config.robot_radius_m + config.clearance_m;
        for (i, j) in unknown_planning_cells {
            let (i, j) = (i as i32, j as i32);
            let borders_free = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(di, dj)| planning.state(i + di, j + dj) == CellState::Free);
            if borders_free {
                occupied_centres.push(planning.centre(i, j));
            }
        }
        let reach = (r / cell_m).ceil() as i32 + 1;
        for p in occupied_centres {
            let (ci, cj) = planning.cell_of(p);
            for dj in -reach..=reach {
                for di in -reach..=reach {
                    let (i, j) = (ci + di, cj + dj);
                    let Some(idx) = planning.index(i, j) else {
                        continue;
                    };
                    let c = planning.centre(i, j);
                    if (c[0] - p[0]).hypot(c[1] - p[1]) <= r {
                        planning.blocked[idx] = true;
                    }
                }
            }
        }
        Some(planning)
    }

    /// Planning cell side, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// The planning cell holding a world point (may lie outside the grid).
    pub fn cell_of(&self, p: [f64; 2]) -> (i32, i32) {
        (
            ((p[0] - self.origin[0]) / self.cell_m).floor() as i32,
            ((p[1] - self.origin[1]) / self.cell_m).floor() as i32,
        )
    }

    /// Centre of a planning cell, world frame, metres.
    pub fn centre(&self, i: i32, j: i32) -> [f64; 2] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.cell_m,
            self.origin[1] + (j as f64 + 0.5) * self.cell_m,
        ]
    }

    fn index(&self, i: i32, j: i32) -> Option<usize> {
        (i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height)
            .then(|| j as usize * self.width + i as usize)
    }

    /// The state of a cell (unknown outside the grid).
    pub fn state(&self, i: i32, j: i32) -> CellState {
        self.index(i, j)
            .map_or(CellState::Unknown, |k| self.state[k])
    }

    /// Whether the robot's centre may be in this cell: free and not within the
    /// inflation radius of an obstacle.
    pub fn traversable(&self, i: i32, j: i32) -> bool {
        self.index(i, j)
            .is_some_and(|k| self.state[k] == CellState::Free && !self.blocked[k])
    }

    /// Width and height in cells.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Searches from the robot at `from` (world frame). When the robot's own cell
    /// is not traversable (it stands within the clearance of a wall, or on a cell
    /// the map has not called free yet), the search starts from the nearest
    /// traversable cell within `snap_m`; `None` if there is none.
    pub fn search(&self, from: [f64; 2], snap_m: f64) -> Option<Reach> {
        let start = self.nearest_traversable(self.cell_of(from), snap_m)?;
        let diagonal = (std::f64::consts::SQRT_2 * COST_UNIT).round() as u64;
        let straight = COST_UNIT as u64;
        let parents = dijkstra_all(&start, |&(i, j)| {
            let mut next: Vec<((i32, i32), u64)> = Vec::with_capacity(8);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                if self.traversable(i + di, j + dj) {
                    next.push(((i + di, j + dj), straight));
                }
            }
            for (di, dj) in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
                // No corner cutting: both cells beside the diagonal must be clear.
                if self.traversable(i + di, j + dj)
                    && self.traversable(i + di, j)
                    && self.traversable(i, j + dj)
                {
                    next.push(((i + di, j + dj), diagonal));
                }
            }
            next
        });
        Some(Reach { start, parents })
    }

    /// The traversable cell nearest to `cell` within `radius_m` (the cell itself
    /// first), ties broken by scan order.
    pub fn nearest_traversable(&self, cell: (i32, i32), radius_m: f64) -> Option<(i32, i32)> {
        if self.traversable(cell.0, cell.1) {
            return Some(cell);
        }
        let r = (radius_m / self.cell_m).ceil() as i32;
        let mut best: Option<((i32, i32), i32)> = None;
        for dj in -r..=r {
            for di in -r..=r {
                let d2 = di * di + dj * dj;
                if d2 > r * r || !self.traversable(cell.0 + di, cell.1 + dj) {
                    continue;
                }
                if best.is_none_or(|(_, b)| d2 < b) {
                    best = Some(((cell.0 + di, cell.1 + dj), d2));
                }
            }
        }
        best.map(|(c, _)| c)
    }

    /// Whether the straight segment between two cells crosses only traversable
    /// cells.
    pub fn line_is_clear(&self, a: (i32, i32), b: (i32, i32)) -> bool {
        let mut clear = self.traversable(b.0, b.1);
        trace_line(
            CellIndex { x: a.0, y: a.1 },
            CellIndex { x: b.0, y: b.1 },
            |c| clear &= self.traversable(c.x, c.y),
        );
        clear
    }

    /// Shortcuts a cell path: from each kept cell, jump to the farthest later cell
    /// in straight line of sight. Returns world points (cell centres).
    pub fn smooth(&self, cells: &[(i32, i32)]) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        let Some(&first) = cells.first() else {
            return out;
        };
        out.push(self.centre(first.0, first.1));
        let mut i = 0;
        while i + 1 < cells.len() {
            let mut j = cells.len() - 1;
            while j > i + 1 && !self.line_is_clear(cells[i], cells[j]) {
                j -= 1;
            }
            out.push(self.centre(cells[j].0, cells[j].1));
            i = j;
        }
        out
    }
}

impl Reach {
    /// The cell the search started from.
    pub fn start(&self) -> (i32, i32) {
        self.start
    }

    /// Path length to a cell along the search tree, metres (before smoothing);
    /// `None` when unreachable.
    pub fn distance_m(&self, cell: (i32, i32), cell_m: f64) -> Option<f64> {
        if cell == self.start {
            return Some(0.0);
        }
        self.parents
            .get(&cell)
            .map(|&(_, c)| c as f64 / COST_UNIT * cell_m)
    }

    /// Whether a cell is reachable.
    pub fn reaches(&self, cell: (i32, i32)) -> bool {
        cell == self.start || self.parents.contains_key(&cell)
    }

    /// The cells from the start to `cell`, inclusive; `None` when unreachable.
    pub fn cells_to(&self, cell: (i32, i32)) -> Option<Vec<(i32, i32)>> {
        if !self.reaches(cell) {
            return None;
        }
        let mut v = vec![cell];
        let mut c = cell;
        while c != self.start {
            c = self.parents.get(&c)?.0;
            v.push(c);
        }
        v.reverse();
        Some(v)
    }

    /// Every reachable cell with its distance, in a fixed (sorted) order.
    pub fn cells(&self) -> Vec<(i32, i32)> {
        let mut v: Vec<(i32, i32)> = self.parents.keys().copied().collect();
        v.push(self.start);
        v.sort_unstable();
        v
    }
}

/// A planned path: world points from the robot to the target, and its length.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedPath {
    /// Vertices, world (map) frame, metres; the first is the robot's position.
    pub points: Vec<[f64; 2]>,
    /// Length of the polyline, metres.
    pub length_m: f64,
}

impl PlannedPath {
    /// The smoothed path from `from` to the reachable cell `target`.
    pub fn plan(
        grid: &PlanningGrid,
        reach: &Reach,
        from: [f64; 2],
        target: (i32, i32),
    ) -> Option<PlannedPath> {
        let cells = reach.cells_to(target)?;
        let mut points = vec![from];
        let smoothed = grid.smooth(&cells);
        // The first smoothed point is the start cell's centre, a few centimetres
        // from the robot: go straight to the second one when the robot sees it.
        let skip_first = smoothed.len() > 1;
        points.extend(smoothed.into_iter().skip(usize::from(skip_first)));
        points.dedup();
        let length_m = points
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum();
        Some(PlannedPath { points, length_m })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use emslam_core::grid::cells::log_odds_from_probability;

    /// A 10 m × 4 m free room at 0.1 m with walls and a wall across it at x = 5
    /// except for a 1.2 m gap at the top.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.1);
        let free = log_odds_from_probability(0.1);
        let occ = log_odds_from_probability(0.95);
        for x in -1..=100 {
            for y in -1..=40 {
                let wall = x == -1 || x == 100 || y == -1 || y == 40 || (x == 50 && y < 28);
                g.set_log_odds(CellIndex { x, y }, if wall { occ } else { free });
            }
        }
        g
    }

    #[test]
    fn paths_go_through_the_gap_and_keep_clear() {
        let g = room();
        let cfg = PlannerConfig::default();
        let pg = PlanningGrid::new(&g, &cfg).unwrap();
        let from = [2.0, 1.0];
        let reach = pg.search(from, 1.0).unwrap();
        let target = pg.cell_of([8.0, 1.0]);
        let path = PlannedPath::plan(&pg, &reach, from, target).unwrap();
        // Around the wall through the gap (y ≥ 2.8 m): longer than straight.
        assert!(path.length_m > 7.0, "{path:?}");
        assert!(path.points.iter().any(|p| p[1] > 2.8));
        // Every vertex keeps the inflation radius from the wall at x = 5.05.
        for p in &path.points[1..] {
            if p[1] < 2.8 {
                assert!((p[0] - 5.05).abs() >= 0.45, "{p:?}");
            }
        }
        // Smoothing leaves few vertices.
        assert!(path.points.len() <= 6, "{path:?}");
    }

    #[test]
    fn a_closed_wall_leaves_the_far_side_unreachable() {
        let mut g = room();
        let occ = log_odds_from_probability(0.95);
        for y in 28..40 {
            g.set_log_odds(CellIndex { x: 50, y }, occ);
        }
        let pg = PlanningGrid::new(&g, &PlannerConfig::default()).unwrap();
        let reach = pg.search([2.0, 1.0], 1.0).unwrap();
        assert!(!reach.reaches(pg.cell_of([8.0, 1.0])));
        assert!(reach.reaches(pg.cell_of([3.0, 3.0])));
    }
}

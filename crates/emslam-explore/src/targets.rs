//! Candidate actions of a decision: targets around the robot on the most likely
//! map, each with its planned path (section 6.2 of Blanco et al. 2008, after
//! Stachniss et al. 2005a).
//!
//! * **Frontier targets**: free planning cells next to unknown ones, grouped into
//!   8-connected clusters; small clusters (gaps in walls seen at grazing angles)
//!   are dropped. A cluster's target is the reachable cell, within the inflation
//!   radius of the cluster, nearest to its centroid (the frontier itself is often
//!   too close to a wall to stand on). The largest clusters are kept.
//! * **Loop-closing targets**: places of the most likely particle's past
//!   trajectory, spaced along it, that the robot left long ago (by travel) and
//!   that the map offers a much shorter way back to: a shortcut through the map is
//!   what a loop is (Stachniss et al. 2004). Each keeps the update index of its
//!   place, so that active loop closing can go on retracing the old path from
//!   there.

use emslam_core::Pose2;

use crate::config::TargetConfig;
use crate::planner::{CellState, PlannedPath, PlanningGrid, Reach};

/// What a target is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetKind {
    /// A frontier: new space.
    Frontier,
    /// A place of the past trajectory: closing a loop.
    LoopClosing,
}

impl TargetKind {
    /// Short name for logs.
    pub fn name(self) -> &'static str {
        match self {
            TargetKind::Frontier => "frontier",
            TargetKind::LoopClosing => "loop",
        }
    }
}

/// One candidate action.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// Frontier or loop closing.
    pub kind: TargetKind,
    /// Where the path ends, map frame, metres.
    pub target: [f64; 2],
    /// The smoothed, collision-free path from the robot.
    pub path: PlannedPath,
    /// Frontier: cells of the cluster. Loop closing: 0.
    pub frontier_cells: usize,
    /// Loop closing: the filter update at which the most likely particle was at
    /// the target, and the travel since then, metres.
    pub past_place: Option<(usize, f64)>,
}

/// Frontier clusters of a planning grid: lists of cells, in a fixed order.
pub fn frontier_clusters(grid: &PlanningGrid) -> Vec<Vec<(i32, i32)>> {
    let (w, h) = grid.size();
    let is_frontier = |i: i32, j: i32| {
        grid.state(i, j) == CellState::Free
            && [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(di, dj)| grid.state(i + di, j + dj) == CellState::Unknown)
    };
    let mut seen = vec![false; w * h];
    let mut clusters = Vec::new();
    for j in 0..h as i32 {
        for i in 0..w as i32 {
            let k = j as usize * w + i as usize;
            if seen[k] || !is_frontier(i, j) {
                continue;
            }
            seen[k] = true;
            let mut cluster = Vec::new();
            let mut stack = vec![(i, j)];
            while let Some((a, b)) = stack.pop() {
                cluster.push((a, b));
                for db in -1..=1 {
                    for da in -1..=1 {
                        let (x, y) = (a + da, b + db);
                        if x < 0 || y < 0 || x >= w as i32 || y >= h as i32 {
                            continue;
                        }
                        let kk = y as usize * w + x as usize;
                        if !seen[kk] && is_frontier(x, y) {
                            seen[kk] = true;
                            stack.push((x, y));
                        }
                    }
                }
            }
            cluster.sort_unstable();
            clusters.push(cluster);
        }
    }
    clusters
}

/// The frontier targets (see the module docs), largest clusters first, at most
/// `config.max_frontiers`, skipping those within `visited_radius_m` of `visited`.
pub fn frontier_targets(
    grid: &PlanningGrid,
    reach: &Reach,
    from: [f64; 2],
    config: &TargetConfig,
    standoff_m: f64,
    visited: &[[f64; 2]],
) -> Vec<Candidate> {
    let mut found: Vec<Candidate> = Vec::new();
    let r = (standoff_m / grid.cell_m()).ceil() as i32 + 1;
    for cluster in frontier_clusters(grid) {
        if cluster.len() < config.min_frontier_cells {
            continue;
        }
        let n = cluster.len() as f64;
        let centroid = cluster.iter().fold([0.0, 0.0], |acc, &(i, j)| {
            let c = grid.centre(i, j);
            [acc[0] + c[0] / n, acc[1] + c[1] / n]
        });
        // Reachable cells near the cluster; the one nearest the centroid.
        let mut best: Option<((i32, i32), f64)> = None;
        for &(i, j) in &cluster {
            for dj in -r..=r {
                for di in -r..=r {
                    let c = (i + di, j + dj);
                    if di * di + dj * dj > r * r || !reach.reaches(c) {
                        continue;
                    }
                    let p = grid.centre(c.0, c.1);
                    let d = (p[0] - centroid[0]).hypot(p[1] - centroid[1]);
                    if best.is_none_or(|(bc, bd)| d < bd || (d == bd && c < bc)) {
                        best = Some((c, d));
                    }
                }
            }
        }
        let Some((cell, _)) = best else {
            continue;
        };
        let target = grid.centre(cell.0, cell.1);
        if visited
            .iter()
            .any(|v| (v[0] - target[0]).hypot(v[1] - target[1]) < config.visited_radius_m)
        {
            continue;
        }
        let Some(path) = PlannedPath::plan(grid, reach, from, cell) else {
            continue;
        };
        if path.length_m < config.min_path_m || path.length_m > config.max_path_m {
            continue;
        }
        found.push(Candidate {
            kind: TargetKind::Frontier,
            target,
            path,
            frontier_cells: cluster.len(),
            past_place: None,
        });
    }
    found.sort_by(|a, b| {
        b.frontier_cells
            .cmp(&a.frontier_cells)
            .then(a.path.length_m.total_cmp(&b.path.length_m))
    });
    found.truncate(config.max_frontiers);
    found
}

/// The loop-closing targets (see the module docs): `past` is the most likely
/// particle's path as (update, pose) pairs, oldest first. At most
/// `config.max_loop_targets`, the shortest paths first, at least
/// `loop_spacing_m` apart from each other.
pub fn loop_targets(
    grid: &PlanningGrid,
    reach: &Reach,
    from: [f64; 2],
    past: &[(usize, Pose2)],
    config: &TargetConfig,
) -> Vec<Candidate> {
    if config.max_loop_targets == 0 || past.len() < 2 {
        return Vec::new();
    }
    // Travel along the path up to each node.
    let mut travelled = Vec::with_capacity(past.len());
    let mut acc = 0.0;
    for (k, (_, p)) in past.iter().enumerate() {
        if k > 0 {
            let q = past[k - 1].1;
            acc += (p.x - q.x).hypot(p.y - q.y);
        }
        travelled.push(acc);
    }
    let total = acc;
    let mut proposals: Vec<Candidate> = Vec::new();
    let mut next_at = 0.0;
    for (k, (update, pose)) in past.iter().enumerate() {
        if travelled[k] < next_at {
            continue;
        }
        let since = total - travelled[k];
        if since < config.loop_min_travel_m {
            break;
        }
        let Some(cell) = grid.nearest_traversable(grid.cell_of([pose.x, pose.y]), 0.5) else {
            continue;
        };
        if !reach.reaches(cell) {
            continue;
        }
        let Some(path) = PlannedPath::plan(grid, reach, from, cell) else {
            continue;
        };
        if path.length_m < config.min_path_m
            || path.length_m > config.max_path_m
            || since < config.loop_min_ratio * path.length_m
        {
            continue;
        }
        next_at = travelled[k] + config.loop_spacing_m;
        proposals.push(Candidate {
            kind: TargetKind::LoopClosing,
            target: grid.centre(cell.0, cell.1),
            path,
            frontier_cells: 0,
            past_place: Some((*update, since)),
        });
    }
    proposals.sort_by(|a, b| a.path.length_m.total_cmp(&b.path.length_m));
    let mut kept: Vec<Candidate> = Vec::new();
    for c in proposals {
        if kept.len() >= config.max_loop_targets {
            break;
        }
        let far = kept.iter().all(|k| {
            (k.target[0] - c.target[0]).hypot(k.target[1] - c.target[1]) >= config.loop_spacing_m
        });
        if far {
            kept.push(c);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlannerConfig;
    use emslam_core::OccupancyGrid;
    use emslam_core::grid::cells::log_odds_from_probability;
    use emslam_core::grid::tiles::CellIndex;

    /// A 10 m × 4 m room at 0.1 m, walled except for a 2 m opening in the east
    /// wall, beyond which nothing is known; plus a 0.2 m gap in the north wall
    /// (too small to be a frontier).
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.1);
        let free = log_odds_from_probability(0.1);
        let occ = log_odds_from_probability(0.95);
        for x in -1..=100 {
            for y in -1..=40 {
                let opening = x == 100 && (10..30).contains(&y);
                let gap = y == 40 && (50..52).contains(&x);
                let wall = x == -1 || x == 100 || y == -1 || y == 40;
                if gap || opening {
                    continue;
                }
                g.set_log_odds(CellIndex { x, y }, if wall { occ } else { free });
            }
        }
        g
    }

    #[test]
    fn the_opening_is_the_one_frontier_and_its_target_is_reachable() {
        let g = room();
        let pc = PlannerConfig::default();
        let grid = PlanningGrid::new(&g, &pc).unwrap();
        let from = [1.0, 2.0];
        let reach = grid.search(from, 1.0).unwrap();
        let cfg = TargetConfig::default();
        let standoff = pc.robot_radius_m + pc.clearance_m;
        let found = frontier_targets(&grid, &reach, from, &cfg, standoff, &[]);
        assert_eq!(found.len(), 1, "{found:?}");
        let t = &found[0];
        assert_eq!(t.kind, TargetKind::Frontier);
        assert!(
            t.target[0] > 9.0 && (1.0..3.0).contains(&t.target[1]),
            "{t:?}"
        );
        assert!((t.path.length_m - (t.target[0] - 1.0)).abs() < 0.5, "{t:?}");
        // Once reached, it is not proposed again.
        let again = frontier_targets(&grid, &reach, from, &cfg, standoff, &[t.target]);
        assert!(again.is_empty());
    }

    #[test]
    fn a_past_place_qualifies_when_the_map_offers_a_shortcut() {
        let g = room();
        let pc = PlannerConfig::default();
        let grid = PlanningGrid::new(&g, &pc).unwrap();
        let from = [8.0, 2.0];
        let reach = grid.search(from, 1.0).unwrap();
        // A path that wandered 60 m (back and forth) before coming to (8, 2).
        let mut past = Vec::new();
        for k in 0..=60 {
            let s = k as f64;
            let x = 1.0
                + if (s as i64 / 7) % 2 == 0 {
                    s % 7.0
                } else {
                    7.0 - s % 7.0
                };
            past.push((k, Pose2::new(x, 2.0, 0.0)));
        }
        past.push((61, Pose2::new(8.0, 2.0, 0.0)));
        let cfg = TargetConfig::default();
        let loops = loop_targets(&grid, &reach, from, &past, &cfg);
        assert!(!loops.is_empty());
        for l in &loops {
            let (_, since) = l.past_place.unwrap();
            assert!(since >= cfg.loop_min_travel_m);
            assert!(since >= cfg.loop_min_ratio * l.path.length_m);
        }
        // Targets are spaced.
        for (i, a) in loops.iter().enumerate() {
            for b in &loops[i + 1..] {
                let d = (a.target[0] - b.target[0]).hypot(a.target[1] - b.target[1]);
                assert!(d >= cfg.loop_spacing_m, "{d}");
            }
        }
    }
}

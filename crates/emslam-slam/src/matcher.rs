//! The scan matcher of the improved proposal (Grisetti et al. 2007), in the style
//! of GMapping's: a hill climber over (x, y, θ) on a windowed likelihood field of
//! the particle's own map ([`emslam_core::grid::likelihood`]).
//!
//! The climber tries six moves (±x, ±y, ±θ) at the current step, takes the best
//! improvement, and halves the steps when nothing improves, `refinements` times.
//! Because the window score is continuous in the pose, the final pose is found
//! below the cell size. The same field, with a wider Gaussian and a floor for beams
//! that match nothing, gives the observation log-likelihood that weights particles.

use emslam_core::grid::likelihood::HitQuery;
use emslam_core::{LaserScan, OccupancyGrid, Pose2};

use crate::config::MatcherConfig;

/// End points and bearings in the laser frame.
#[derive(Clone, Debug, Default)]
struct Points {
    /// End points in the laser frame, metres.
    in_laser: Vec<[f64; 2]>,
    /// Unit bearing of each end point in the laser frame.
    bearings: Vec<[f64; 2]>,
    /// Unit normal of the surface at each end point in the laser frame, from its
    /// neighbours in the scan; zero where the neighbours do not show a surface.
    normals: Vec<[f64; 2]>,
}

/// A scan reduced to what matching needs, for the beams that returned within the
/// matcher's range: all of them for the likelihood, and a thinned set for the
/// climber.
///
/// Thinning keeps every `beam_skip`-th return and then drops returns closer than
/// `min_point_spacing` to the last one kept: near the robot consecutive beams land
/// centimetres apart and say the same thing, so matching them all only costs time.
#[derive(Clone, Debug, Default)]
pub struct PreparedScan {
    all: Points,
    matched: Points,
}

impl PreparedScan {
    /// Keeps the returns of `scan` within `config.max_range`.
    pub fn new(scan: &LaserScan, config: &MatcherConfig) -> Self {
        let mut p = PreparedScan::default();
        let mut last_kept: Option<[f64; 2]> = None;
        let spacing2 = config.min_point_spacing * config.min_point_spacing;
        let skip = config.beam_skip.max(1);
        let mut matched_index = Vec::new();
        for (i, (bearing, r)) in scan.beams().enumerate() {
            if !(scan.is_return(r) && (r as f64) <= config.max_range) {
                continue;
            }
            let (s, c) = bearing.sin_cos();
            let point = [r as f64 * c, r as f64 * s];
            p.all.in_laser.push(point);
            p.all.bearings.push([c, s]);
            let far_enough = last_kept
                .is_none_or(|q| (q[0] - point[0]).powi(2) + (q[1] - point[1]).powi(2) >= spacing2);
            if i % skip == 0 && far_enough {
                p.matched.in_laser.push(point);
                p.matched.bearings.push([c, s]);
                matched_index.push(p.all.in_laser.len() - 1);
                last_kept = Some(point);
            }
        }
        p.all.normals = surface_normals(&p.all.in_laser);
        p.matched.normals = matched_index.iter().map(|&j| p.all.normals[j]).collect();
        p
    }

    /// Number of usable returns.
    pub fn len(&self) -> usize {
        self.all.in_laser.len()
    }

    /// Number of returns the climber matches.
    pub fn matched_len(&self) -> usize {
        self.matched.in_laser.len()
    }

    /// True when the scan has no usable return.
    pub fn is_empty(&self) -> bool {
        self.all.in_laser.is_empty()
    }
}

/// Neighbours within this distance of an end point are on its surface, metres.
const SURFACE_RADIUS: f64 = 0.25;

/// The unit normal at each point of a scan (points in beam order), from the chord
/// between the farthest neighbours within two places on either side that lie within
/// [`SURFACE_RADIUS`]; zero where no such chord exists.
fn surface_normals(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let near = |a: &[f64; 2], b: &[f64; 2]| {
        (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) <= SURFACE_RADIUS * SURFACE_RADIUS
    };
    (0..points.len())
        .map(|j| {
            let p = &points[j];
            let before = (1..=2)
                .filter_map(|k| j.checked_sub(k))
                .rfind(|&i| near(&points[i], p))
                .unwrap_or(j);
            let after = (1..=2)
                .map(|k| j + k)
                .rfind(|&i| i < points.len() && near(&points[i], p))
                .unwrap_or(j);
            let (a, b) = (&points[before], &points[after]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            if before == after || len < 1e-6 {
                [0.0, 0.0]
            } else {
                [-dy / len, dx / len]
            }
        })
        .collect()
}

/// A laser-frame point in the world, for a laser at `world_from_laser` whose
/// heading has sine `s` and cosine `c`.
#[inline(always)]
fn to_world(world_from_laser: &Pose2, s: f64, c: f64, p: &[f64; 2]) -> [f64; 2] {
    [
        world_from_laser.x + c * p[0] - s * p[1],
        world_from_laser.y + s * p[0] + c * p[1],
    ]
}

/// The world unit vector from a beam's end point back to the sensor, for a beam
/// of laser-frame bearing `b` (unit vector) and a laser heading of sine `s`, cosine `c`.
#[inline(always)]
fn toward_sensor(s: f64, c: f64, b: &[f64; 2]) -> [f64; 2] {
    [-(c * b[0] - s * b[1]), -(s * b[0] + c * b[1])]
}

/// Entries of the score table (over the squared distances a window can produce).
const SCORE_TABLE_SIZE: usize = 1024;

/// The matcher: configuration plus the lookups derived from it.
#[derive(Clone, Debug)]
pub struct ScanMatcher {
    config: MatcherConfig,
    query: HitQuery,
    /// `exp(-d² / 2σ²)` sampled over `[0, max_d2]`: `exp` was a fifth of the
    /// matcher's time.
    score_table: Vec<f64>,
    /// Table entries per m² of squared distance.
    score_table_scale: f64,
}

/// Result of matching one scan against one map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchResult {
    /// The best robot pose found.
    pub world_from_robot: Pose2,
    /// Matching score at that pose (≈ number of well-matched beams).
    pub score: f64,
    /// Score evaluations spent (a pose the climb comes back to is scored once).
    pub evaluations: u32,
}

impl ScanMatcher {
    /// A matcher for `config` on grids of `resolution` metres.
    pub fn new(config: &MatcherConfig, resolution: f64) -> Self {
        // The farthest a window cell centre can be from the end point.
        let reach = (config.window as f64 + 0.5) * resolution;
        let max_d2 = 2.0 * reach * reach;
        let scale = (SCORE_TABLE_SIZE - 1) as f64 / max_d2;
        let inv = -0.5 / (config.score_sigma * config.score_sigma);
        ScanMatcher {
            config: config.clone(),
            query: HitQuery {
                window: config.window,
                // p ≥ 0.6 counts as occupied, p ≤ 0.45 in front counts as free.
                occupied_at: 8,
                free_at: -4,
            },
            score_table: (0..SCORE_TABLE_SIZE)
                .map(|i| (i as f64 / scale * inv).exp())
                .collect(),
            score_table_scale: scale,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MatcherConfig {
        &self.config
    }

    /// Calls `f(i, end, toward_sensor)` for every point `i` of `points` seen from
    /// `world_from_laser`: its end point in the world and the unit vector from there
    /// back to the sensor. Every walk of this matcher over a scan's points goes
    /// through here.
    #[inline]
    fn for_each_end(
        &self,
        world_from_laser: &Pose2,
        points: &Points,
        mut f: impl FnMut(usize, [f64; 2], [f64; 2]),
    ) {
        let (s, c) = world_from_laser.theta.sin_cos();
        for (i, (p, b)) in points.in_laser.iter().zip(&points.bearings).enumerate() {
            f(
                i,
                to_world(world_from_laser, s, c, p),
                toward_sensor(s, c, b),
            );
        }
    }

    /// Calls `f(d²)` for every point, with `None` for points that match nothing
    /// in the window.
    #[inline]
    fn for_each_match(
        &self,
        grid: &OccupancyGrid,
        world_from_laser: &Pose2,
        points: &Points,
        mut f: impl FnMut(Option<f64>),
    ) {
        self.for_each_end(world_from_laser, points, |_, end, toward_sensor| {
            f(grid.nearest_hit_sq(end, toward_sensor, &self.query))
        });
    }

    /// The matching score of a robot pose.
    pub fn score(
        &self,
        grid: &OccupancyGrid,
        world_from_robot: &Pose2,
        robot_from_laser: &Pose2,
        scan: &PreparedScan,
    ) -> f64 {
        let mut total = 0.0;
        let last = SCORE_TABLE_SIZE - 1;
        self.for_each_match(
            grid,
            &(*world_from_robot * *robot_from_laser),
            &scan.matched,
            |d2| {
                if let Some(d2) = d2 {
                    let i = ((d2 * self.score_table_scale + 0.5) as usize).min(last);
                    total += self.score_table[i];
                }
            },
        );
        total
    }

    /// Log-likelihood (nats, before tempering) of the scan from a robot pose:
    /// Σ −d²/2σ² over all usable beams, with d capped at the window's reach.
    pub fn log_likelihood(
        &self,
        grid: &OccupancyGrid,
        world_from_robot: &Pose2,
        robot_from_laser: &Pose2,
        scan: &PreparedScan,
    ) -> f64 {
        let sigma = self.config.likelihood_sigma;
        let reach = (self.config.window as f64 + 1.0) * grid.resolution();
        let cap = reach * reach;
        let inv = -0.5 / (sigma * sigma);
        let mut total = 0.0;
        self.for_each_match(
            grid,
            &(*world_from_robot * *robot_from_laser),
            &scan.all,
            |d2| total += d2.unwrap_or(cap).min(cap) * inv,
        );
        total
    }

    /// The information matrix (m⁻², m⁻¹ rad⁻¹, rad⁻²) over the robot pose `(x, y, θ)`
    /// that the matched end points give at `world_from_robot`: point-to-line, each
    /// end point that finds a wall in the window constrains the pose along its surface
    /// normal with the likelihood's standard deviation. Along a corridor the normals
    /// all point across it, and the matrix says nothing about the position along it.
    pub fn information(
        &self,
        grid: &OccupancyGrid,
        world_from_robot: &Pose2,
        robot_from_laser: &Pose2,
        scan: &PreparedScan,
    ) -> crate::gain::Mat3 {
        let world_from_laser = *world_from_robot * *robot_from_laser;
        let (s, c) = world_from_laser.theta.sin_cos();
        let inv = 1.0 / (self.config.likelihood_sigma * self.config.likelihood_sigma);
        let mut h = crate::gain::ZERO;
        let points = &scan.matched;
        self.for_each_end(&world_from_laser, points, |i, end, toward_sensor| {
            let n = points.normals[i];
            if (n[0] == 0.0 && n[1] == 0.0)
                || grid
                    .nearest_hit_sq(end, toward_sensor, &self.query)
                    .is_none()
            {
                return;
            }
            let normal = [c * n[0] - s * n[1], s * n[0] + c * n[1]];
            // ∂end/∂θ about the robot's position.
            let lever = [-(end[1] - world_from_robot.y), end[0] - world_from_robot.x];
            let j = [
                normal[0],
                normal[1],
                normal[0] * lever[0] + normal[1] * lever[1],
            ];
            for r in 0..3 {
                for q in 0..3 {
                    h[r][q] += j[r] * j[q] * inv;
                }
            }
        });
        h
    }

    /// The fraction of matched end points (0..1) that land in a cell the map holds
    /// free with no wall in the window: where the scan contradicts the map. A
    /// moved door or a person gives a few per cent; a map seen again from a pose
    /// that is off (a loop closed onto a bent map) gives many.
    pub fn contradiction_share(
        &self,
        grid: &OccupancyGrid,
        world_from_robot: &Pose2,
        robot_from_laser: &Pose2,
        scan: &PreparedScan,
    ) -> f64 {
        let points = &scan.matched;
        if points.in_laser.is_empty() {
            return 0.0;
        }
        let mut contradicting = 0;
        let world_from_laser = *world_from_robot * *robot_from_laser;
        self.for_each_end(&world_from_laser, points, |_, end, toward_sensor| {
            if grid.log_odds(grid.cell_from_world(end)) <= self.query.free_at
                && grid
                    .nearest_hit_sq(end, toward_sensor, &self.query)
                    .is_none()
            {
                contradicting += 1;
            }
        });
        contradicting as f64 / points.in_laser.len() as f64
    }

    /// Hill-climbs from `initial` to the best-scoring robot pose.
    pub fn optimize(
        &self,
        grid: &OccupancyGrid,
        initial: Pose2,
        robot_from_laser: &Pose2,
        scan: &PreparedScan,
    ) -> MatchResult {
        // The climber steps back onto poses it has scored (after a move of +dl the
        // candidate −dl is where it came from: intel's 4.83 M scores become 4.15 M),
        // so each pose's score is kept and a pose with the same bits is not scored again.
        // The score is a function of the pose, so the climb and its result are the
        // same as without the memo.
        let mut scored: Vec<(Pose2, f64)> = Vec::with_capacity(64);
        let mut score_at = |pose: Pose2| -> f64 {
            let same = |p: &Pose2| {
                p.x.to_bits() == pose.x.to_bits()
                    && p.y.to_bits() == pose.y.to_bits()
                    && p.theta.to_bits() == pose.theta.to_bits()
            };
            if let Some(&(_, s)) = scored.iter().find(|(p, _)| same(p)) {
                return s;
            }
            let s = self.score(grid, &pose, robot_from_laser, scan);
            scored.push((pose, s));
            s
        };
        // A coarse sweep in heading first: odometry is worst in rotation, and a
        // climber that starts more than a step or two off in θ finds a local optimum.
        let mut current = initial;
        let mut current_score = score_at(current);
        let k = self.config.heading_sweep as i32;
        for j in (-k..=k).filter(|&j| j != 0) {
            let candidate = Pose2::new(
                initial.x,
                initial.y,
                initial.theta + j as f64 * self.config.angular_step,
            );
            let s = score_at(candidate);
            if s > current_score {
                current = candidate;
                current_score = s;
            }
        }
        let (mut dl, mut da) = (self.config.linear_step, self.config.angular_step);
        let mut refinements = 0;
        // A bound on iterations keeps a pathological map from spinning the climber.
        for _ in 0..200 {
            let mut best = current;
            let mut best_score = current_score;
            for (dx, dy, dt) in [
                (dl, 0.0, 0.0),
                (-dl, 0.0, 0.0),
                (0.0, dl, 0.0),
                (0.0, -dl, 0.0),
                (0.0, 0.0, da),
                (0.0, 0.0, -da),
            ] {
                let candidate = Pose2::new(current.x + dx, current.y + dy, current.theta + dt);
                let s = score_at(candidate);
                if s > best_score {
                    best_score = s;
                    best = candidate;
                }
            }
            if best_score > current_score {
                current = best;
                current_score = best_score;
            } else {
                refinements += 1;
                if refinements > self.config.refinements {
                    break;
                }
                dl *= 0.5;
                da *= 0.5;
            }
        }
        let evaluations = scored.len() as u32;
        MatchResult {
            world_from_robot: current,
            score: current_score,
            evaluations,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use emslam_core::grid::insert::BeamModel;

    /// A 10 m × 6 m rectangular room with a pillar, scanned from `pose`.
    fn room_scan(world_from_laser: &Pose2) -> LaserScan {
        let n = 361;
        let mut ranges = Vec::with_capacity(n);
        for i in 0..n {
            let b = -std::f64::consts::PI + i as f64 * std::f64::consts::TAU / n as f64;
            let a = world_from_laser.theta + b;
            let (dx, dy) = (a.cos(), a.sin());
            let (ox, oy) = (world_from_laser.x, world_from_laser.y);
            let mut best = f64::INFINITY;
            for (t, ok) in [
                ((5.0 - ox) / dx, dx > 0.0),
                ((-5.0 - ox) / dx, dx < 0.0),
                ((3.0 - oy) / dy, dy > 0.0),
                ((-3.0 - oy) / dy, dy < 0.0),
            ] {
                if ok && t > 0.0 {
                    best = best.min(t);
                }
            }
            // Pillar: circle of radius 0.4 at (2, 1).
            let (cx, cy) = (ox - 2.0, oy - 1.0);
            let bq = cx * dx + cy * dy;
            let disc = bq * bq - (cx * cx + cy * cy - 0.16);
            if disc >= 0.0 {
                let t = -bq - disc.sqrt();
                if t > 0.0 {
                    best = best.min(t);
                }
            }
            ranges.push(best as f32);
        }
        LaserScan {
            angle_start: -std::f64::consts::PI,
            angle_step: std::f64::consts::TAU / n as f64,
            ranges,
            no_return_range: 80.0,
        }
    }

    #[test]
    fn recovers_a_perturbed_pose() {
        let mut grid = OccupancyGrid::new(0.05);
        let model = BeamModel::default();
        let truth = Pose2::new(0.3, -0.2, 0.1);
        for _ in 0..3 {
            grid.insert_scan(&truth, &room_scan(&truth), &model);
        }
        // Every beam, to test the climber's precision rather than the thinning.
        let config = MatcherConfig {
            min_point_spacing: 0.0,
            ..MatcherConfig::default()
        };
        let matcher = ScanMatcher::new(&config, 0.05);
        let moved = Pose2::new(-1.0, 0.5, -0.3);
        let scan = PreparedScan::new(&room_scan(&moved), &config);
        let guess = Pose2::new(-1.06, 0.54, -0.33);
        let r = matcher.optimize(&grid, guess, &Pose2::IDENTITY, &scan);
        assert!(
            (r.world_from_robot.x - moved.x).abs() < 0.02
                && (r.world_from_robot.y - moved.y).abs() < 0.02
                && (r.world_from_robot.theta - moved.theta).abs() < 0.01,
            "{:?}",
            r
        );
        let at_truth = matcher.log_likelihood(&grid, &moved, &Pose2::IDENTITY, &scan);
        let off = matcher.log_likelihood(&grid, &guess, &Pose2::IDENTITY, &scan);
        assert!(at_truth > off);
    }

    /// The climb without the memo of scored poses, scoring every candidate: the
    /// pose, score and number of candidates it considered.
    fn climb_scoring_every_candidate(
        matcher: &ScanMatcher,
        grid: &OccupancyGrid,
        initial: Pose2,
        scan: &PreparedScan,
    ) -> (Pose2, f64, u32) {
        let c = &matcher.config;
        let score = |p: &Pose2| matcher.score(grid, p, &Pose2::IDENTITY, scan);
        let (mut current, mut current_score, mut candidates) = (initial, score(&initial), 1);
        let k = c.heading_sweep as i32;
        for j in (-k..=k).filter(|&j| j != 0) {
            let p = Pose2::new(
                initial.x,
                initial.y,
                initial.theta + j as f64 * c.angular_step,
            );
            candidates += 1;
            if score(&p) > current_score {
                (current, current_score) = (p, score(&p));
            }
        }
        let (mut dl, mut da, mut refinements) = (c.linear_step, c.angular_step, 0);
        for _ in 0..200 {
            let (mut best, mut best_score) = (current, current_score);
            for (dx, dy, dt) in [(dl, 0.0, 0.0), (-dl, 0.0, 0.0), (0.0, dl, 0.0)]
                .into_iter()
                .chain([(0.0, -dl, 0.0), (0.0, 0.0, da), (0.0, 0.0, -da)])
            {
                let p = Pose2::new(current.x + dx, current.y + dy, current.theta + dt);
                candidates += 1;
                if score(&p) > best_score {
                    (best, best_score) = (p, score(&p));
                }
            }
            if best_score > current_score {
                (current, current_score) = (best, best_score);
            } else {
                refinements += 1;
                if refinements > c.refinements {
                    break;
                }
                (dl, da) = (dl * 0.5, da * 0.5);
            }
        }
        (current, current_score, candidates)
    }

    #[test]
    fn the_memo_of_scored_poses_changes_nothing_but_the_cost() {
        let mut grid = OccupancyGrid::new(0.05);
        let truth = Pose2::new(0.3, -0.2, 0.1);
        grid.insert_scan(&truth, &room_scan(&truth), &BeamModel::default());
        let config = MatcherConfig::default();
        let matcher = ScanMatcher::new(&config, 0.05);
        let mut saved = 0;
        for (i, start) in [(0.12, -0.05, 0.04), (-0.2, 0.1, -0.12), (0.0, 0.0, 0.0)]
            .into_iter()
            .enumerate()
        {
            let moved = Pose2::new(0.3 + 0.1 * i as f64, -0.2, 0.1);
            let scan = PreparedScan::new(&room_scan(&moved), &config);
            let guess = Pose2::new(moved.x + start.0, moved.y + start.1, moved.theta + start.2);
            let r = matcher.optimize(&grid, guess, &Pose2::IDENTITY, &scan);
            let (pose, score, candidates) =
                climb_scoring_every_candidate(&matcher, &grid, guess, &scan);
            assert_eq!((r.world_from_robot, r.score), (pose, score), "start {i}");
            assert!(r.evaluations <= candidates);
            saved += candidates - r.evaluations;
        }
        // The climbs that move step back onto the poses they came from.
        assert!(saved > 0);
    }
}

//! Scoring an occupancy map against the exact geometry of a simulated world, and
//! rasterising a world into the map a perfect mapper would make.
//!
//! A world is walls (segments) and circles: boundaries between free space and
//! solid matter, with no thickness. Which side of them is free is not stored, so
//! [`WorldTruth`] learns it from one point known to be free (the robot's start):
//! every closed boundary crossed on the way from there flips the side, and the
//! parity of the crossings of a ray to infinity tells the side of any point.
//!
//! # The scoring rule
//!
//! Each cell the map observed (map_server's trinary reading of its pixel: occupied
//! above `occupied_thresh`, free below `free_thresh`, else unknown) is judged at
//! its centre `c`, moved into the world frame by `world_from_map`:
//!
//! * if a boundary passes within the **tolerance** of `c` (`emslam eval` uses two
//!   cells), the cell is *near a wall* and either label is accepted. A wall
//!   crosses this cell or a neighbour, and which of them a beam end falls into
//!   depends on range noise, on where the wall sits on the lattice (a wall on a
//!   cell border is equally far from both centres) and on pose errors of a few
//!   centimetres that the trajectory error already measures;
//! * otherwise `c` is *free* in the world when it lies on the free side, and
//!   *occupied* (inside a wall, a pillar or rock) when it does not.
//!
//! A cell the map calls occupied where the world is free is a **false occupied**
//! cell (a wall drawn into free space: a misaligned scan, a ghost from a pose
//! error); a cell it calls free where the world is occupied is a **false free**
//! cell (a beam traced through a wall: a pose error again). The **error rate** is
//! their sum over all observed cells. A correct map of a simulated run scores a
//! fraction of a percent (beams grazing a wall leak a little free space through
//! it); a map whose loop failed to close draws a second copy of the walls a metre
//! off and scores percents.
//!
//! # The perfect map
//!
//! [`rasterise_world`] draws what an ideal mapper would: cells whose centre is on
//! the solid side within one cell of a boundary, or on the free side within half a
//! cell of it, are occupied (walls one cell thick, on the solid side when a wall
//! runs along a cell border); the rest of the free side is free; solid interiors
//! deeper than a cell are unknown (no beam reaches them). It scores zero errors by
//! construction (for any tolerance of half a cell or more), which makes it the
//! reference for tests of frames and image orientation.

use anyhow::Context;
use rayon::prelude::*;

use emslam_core::Pose2;
use emslam_io::mapimage::{
    DEFAULT_FREE_THRESH, DEFAULT_OCCUPIED_THRESH, FREE_PIXEL, MapImage, OCCUPIED_PIXEL,
    UNKNOWN_PIXEL,
};
use emslam_sim::World;
use emslam_sim::world::{Bounds, Circle, Segment};

/// What the world holds at a point, as far as scoring a map cell is concerned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TruthClass {
    /// Free space farther than the tolerance from any boundary.
    Free,
    /// Solid matter farther than the tolerance from any boundary.
    Occupied,
    /// Within the tolerance of a boundary: either label is right.
    NearWall,
}

/// A world with the knowledge of which side of its boundaries is free, and an
/// index for "how far is the nearest boundary" queries up to a reach.
#[derive(Debug)]
pub struct WorldTruth<'a> {
    world: &'a World,
    /// Parity of boundary crossings (of a ray towards +x) that means free space.
    free_parity: bool,
    /// Distances beyond this are reported as infinite, metres.
    reach: f64,
    buckets: Buckets,
}

/// Primitives near each square of a uniform grid (compressed rows): the circles
/// are numbered after the segments.
#[derive(Debug)]
struct Buckets {
    origin: [f64; 2],
    side: f64,
    cols: usize,
    rows: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl<'a> WorldTruth<'a> {
    /// The truth of `world`, whose free side is the side `free_point` (world frame,
    /// metres) is on, answering distances up to `reach_m` metres.
    ///
    /// # Errors
    /// When `free_point` is on a boundary (it cannot tell a side), the world is
    /// empty or `reach_m` is not positive.
    pub fn new(world: &'a World, free_point: [f64; 2], reach_m: f64) -> anyhow::Result<Self> {
        anyhow::ensure!(
            reach_m.is_finite() && reach_m > 0.0,
            "the reach of world queries must be positive, got {reach_m}"
        );
        let bounds = world.bounds();
        anyhow::ensure!(
            !bounds.is_empty(),
            "the world has no walls to score against"
        );
        anyhow::ensure!(
            world.distance_to_nearest(free_point) > 1e-6,
            "the start point {free_point:?} lies on a wall, so the free side is unknown"
        );
        let buckets = Buckets::build(world, bounds, reach_m);
        let mut truth = WorldTruth {
            world,
            free_parity: false,
            reach: reach_m,
            buckets,
        };
        truth.free_parity = truth.crossing_parity(free_point);
        Ok(truth)
    }

    /// Parity of the boundary crossings of the ray from `p` towards +x. Segments
    /// count with half-open ends (an end on the ray counts for the segment going
    /// up from it only), so a ray through a corner of a closed outline crosses it
    /// once, not twice.
    fn crossing_parity(&self, p: [f64; 2]) -> bool {
        let mut odd = false;
        for s in self.world.segments() {
            if (s.a[1] > p[1]) != (s.b[1] > p[1]) {
                let x = s.a[0] + (p[1] - s.a[1]) * (s.b[0] - s.a[0]) / (s.b[1] - s.a[1]);
                if x > p[0] {
                    odd = !odd;
                }
            }
        }
        for c in self.world.circles() {
            let dy = p[1] - c.center[1];
            if dy.abs() < c.radius {
                let h = (c.radius * c.radius - dy * dy).sqrt();
                odd ^= c.center[0] - h > p[0];
                odd ^= c.center[0] + h > p[0];
            }
        }
        odd
    }

    /// True when `p` (world frame) is on the free side of the boundaries.
    pub fn is_free_side(&self, p: [f64; 2]) -> bool {
        self.crossing_parity(p) == self.free_parity
    }

    /// Distance from `p` to the nearest boundary, metres, or infinity when it is
    /// farther than the reach.
    pub fn distance_to_boundary(&self, p: [f64; 2]) -> f64 {
        let d = self.buckets.nearest(self.world, p);
        if d <= self.reach { d } else { f64::INFINITY }
    }

    /// The class of `p` with a near-wall band of `tolerance_m` (at most the reach).
    pub fn classify(&self, p: [f64; 2], tolerance_m: f64) -> TruthClass {
        if self.distance_to_boundary(p) <= tolerance_m {
            TruthClass::NearWall
        } else if self.is_free_side(p) {
            TruthClass::Free
        } else {
            TruthClass::Occupied
        }
    }
}

impl Buckets {
    fn build(world: &World, bounds: Bounds, reach: f64) -> Buckets {
        // About a metre a bucket: walls of the built-in worlds are metres long, so a
        // bucket holds a handful of primitives.
        let side = 1.0f64.max(2.0 * reach);
        let origin = [bounds.min[0] - reach - side, bounds.min[1] - reach - side];
        let [w, h] = bounds.size();
        let cols = ((w + 2.0 * (reach + side)) / side).ceil() as usize + 1;
        let rows = ((h + 2.0 * (reach + side)) / side).ceil() as usize + 1;
        let square = |col: usize, row: usize| Bounds {
            min: [origin[0] + col as f64 * side, origin[1] + row as f64 * side],
            max: [
                origin[0] + (col + 1) as f64 * side,
                origin[1] + (row + 1) as f64 * side,
            ],
        };
        let span = |b: Bounds| {
            let c0 = ((b.min[0] - reach - origin[0]) / side).floor().max(0.0) as usize;
            let r0 = ((b.min[1] - reach - origin[1]) / side).floor().max(0.0) as usize;
            let c1 = (((b.max[0] + reach - origin[0]) / side).floor() as usize).min(cols - 1);
            let r1 = (((b.max[1] + reach - origin[1]) / side).floor() as usize).min(rows - 1);
            (c0, r0, c1, r1)
        };
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cols * rows];
        let segments: &[Segment] = world.segments();
        let circles: &[Circle] = world.circles();
        for (i, s) in segments.iter().enumerate() {
            let (c0, r0, c1, r1) = span(s.bounds());
            for row in r0..=r1 {
                for col in c0..=c1 {
                    if s.touches(&square(col, row), reach) {
                        lists[row * cols + col].push(i as u32);
                    }
                }
            }
        }
        for (i, c) in circles.iter().enumerate() {
            let (c0, r0, c1, r1) = span(c.bounds());
            for row in r0..=r1 {
                for col in c0..=c1 {
                    if c.touches(&square(col, row), reach) {
                        lists[row * cols + col].push((segments.len() + i) as u32);
                    }
                }
            }
        }
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut items = Vec::new();
        starts.push(0);
        for l in &lists {
            items.extend_from_slice(l);
            starts.push(items.len() as u32);
        }
        Buckets {
            origin,
            side,
            cols,
            rows,
            starts,
            items,
        }
    }

    /// The distance to the nearest primitive listed in `p`'s bucket (exact when
    /// that distance is within the reach, otherwise at least the reach).
    fn nearest(&self, world: &World, p: [f64; 2]) -> f64 {
        let col = ((p[0] - self.origin[0]) / self.side).floor();
        let row = ((p[1] - self.origin[1]) / self.side).floor();
        if !(col >= 0.0 && row >= 0.0 && (col as usize) < self.cols && (row as usize) < self.rows) {
            return f64::INFINITY;
        }
        let b = row as usize * self.cols + col as usize;
        let (segments, circles) = (world.segments(), world.circles());
        self.items[self.starts[b] as usize..self.starts[b + 1] as usize]
            .iter()
            .map(|&i| match segments.get(i as usize) {
                Some(s) => s.distance_to(p),
                None => circles[i as usize - segments.len()].distance_to(p),
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// A map cell as map_server reads its pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum MapCell {
    Occupied,
    Free,
    Unknown,
}

fn map_cell(img: &MapImage, v: u8) -> MapCell {
    let occupancy = if img.negate {
        f64::from(v) / 255.0
    } else {
        f64::from(255 - v) / 255.0
    };
    if occupancy > img.occupied_thresh {
        MapCell::Occupied
    } else if occupancy < img.free_thresh {
        MapCell::Free
    } else {
        MapCell::Unknown
    }
}

/// How a map compares with the world (see the [module docs](self) for the rule).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct MapScore {
    /// Cell side of the map, metres.
    pub resolution_m: f64,
    /// Width of the near-wall band in which either label is accepted, metres.
    pub tolerance_m: f64,
    /// Cells the map calls occupied or free.
    pub observed: usize,
    /// Cells the map calls occupied.
    pub occupied: usize,
    /// Cells the map calls free.
    pub free: usize,
    /// Observed cells within the tolerance of a wall (not scored).
    pub near_wall: usize,
    /// Occupied in the map, free in the world.
    pub false_occupied: usize,
    /// Free in the map, occupied in the world.
    pub false_free: usize,
}

impl MapScore {
    /// False occupied plus false free cells.
    pub fn errors(&self) -> usize {
        self.false_occupied + self.false_free
    }

    /// Errors over observed cells (0 for a map that observed nothing).
    pub fn error_rate(&self) -> f64 {
        if self.observed == 0 {
            0.0
        } else {
            self.errors() as f64 / self.observed as f64
        }
    }
}

/// Scores `img` against the world, with the map's frame placed in the world by
/// `world_from_map` and a near-wall band of `tolerance_cells` cells.
///
/// # Errors
/// When the tolerance is negative or wider than the reach `truth` was built with.
pub fn score_map(
    img: &MapImage,
    truth: &WorldTruth,
    world_from_map: Pose2,
    tolerance_cells: f64,
) -> anyhow::Result<MapScore> {
    judge(img, truth, world_from_map, tolerance_cells, false).map(|(s, _)| s)
}

/// As [`score_map`], with a picture of the verdicts: the map in grey with false
/// occupied cells red and false free cells blue (RGB, row 0 at the top, the size of
/// `img`), to see where a map went wrong.
pub fn score_map_with_picture(
    img: &MapImage,
    truth: &WorldTruth,
    world_from_map: Pose2,
    tolerance_cells: f64,
) -> anyhow::Result<(MapScore, Vec<u8>)> {
    judge(img, truth, world_from_map, tolerance_cells, true)
}

/// The picture of a map's errors for a person: the map faded to light grey, each
/// false occupied cell a red dot and each false free cell a blue dot (large enough
/// to see one cell on a map of a thousand pixels), under a title and a legend that
/// say what the colours mean, how many there are and what was not scored, with a
/// scale bar. `verdicts` is [`score_map_with_picture`]'s picture of `img`.
///
/// # Errors
/// If drawing fails or `verdicts` is not the size of `img`.
pub fn error_picture(
    img: &MapImage,
    score: &MapScore,
    verdicts: &[u8],
) -> anyhow::Result<emslam_io::plot::Rgb> {
    use emslam_io::plot::{Area, Canvas, Rgb};
    anyhow::ensure!(
        verdicts.len() == 3 * img.width * img.height,
        "the verdicts are not a picture of the map"
    );
    const HEADER: usize = 118;
    let width = img.width.max(980);
    let mut canvas = Canvas::new(width, img.height + HEADER)?;
    let mut faded = Vec::with_capacity(verdicts.len());
    let (mut false_occupied, mut false_free) = (Vec::new(), Vec::new());
    for (k, px) in verdicts.chunks(3).enumerate() {
        let at = ((k % img.width) as i32, (HEADER + k / img.width) as i32);
        let grey = if px == FALSE_OCCUPIED_RGB {
            false_occupied.push(at);
            255
        } else if px == FALSE_FREE_RGB {
            false_free.push(at);
            255
        } else {
            px[0]
        };
        // Walls stay readable, everything else recedes behind the dots.
        let v = 255 - ((255 - u32::from(grey)) * 2 / 5) as u8;
        faded.extend([v, v, v]);
    }
    canvas.paste(
        &Rgb {
            width: img.width,
            height: img.height,
            pixels: faded,
        },
        Area {
            x: 0,
            y: HEADER,
            width: img.width,
            height: img.height,
        },
    );
    canvas.dots(&false_occupied, 3, FALSE_OCCUPIED_RGB)?;
    canvas.dots(&false_free, 3, FALSE_FREE_RGB)?;
    let title = format!(
        "Cells of the map that contradict the world: {:.3} % of {} observed cells",
        100.0 * score.error_rate(),
        score.observed
    );
    canvas.text(&title, (12, 8), 19.0, [0, 0, 0])?;
    let lines = [
        (
            FALSE_OCCUPIED_RGB,
            format!(
                "false occupied ({}): the map draws a wall where the world is free",
                score.false_occupied
            ),
        ),
        (
            FALSE_FREE_RGB,
            format!(
                "false free ({}): the map sees free space inside a wall or a pillar",
                score.false_free
            ),
        ),
    ];
    for (k, (rgb, text)) in lines.iter().enumerate() {
        let y = 40 + 22 * k as i32;
        canvas.dots(&[(20, y + 8)], 5, *rgb)?;
        canvas.text(text, (34, y), 15.0, [0, 0, 0])?;
    }
    canvas.text(
        &format!(
            "not scored: the {} observed cells within {:.2} m of a wall, where either label is right",
            score.near_wall, score.tolerance_m
        ),
        (34, 84),
        15.0,
        [90, 90, 90],
    )?;
    // A scale bar of a round length about 120 pixels long.
    let metres = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]
        .into_iter()
        .find(|m| m / img.resolution >= 100.0)
        .unwrap_or(200.0);
    let px = (metres / img.resolution).round() as i32;
    let (x0, y) = (width as i32 - px - 30, 52);
    canvas.line(&[(x0, y), (x0 + px, y)], 3, [0, 0, 0])?;
    for x in [x0, x0 + px] {
        canvas.line(&[(x, y - 6), (x, y + 6)], 2, [0, 0, 0])?;
    }
    canvas.text(
        &format!("{metres} m"),
        (x0 + px / 2 - 14, y + 10),
        15.0,
        [0, 0, 0],
    )?;
    Ok(canvas.into_rgb())
}

/// Colour of a false occupied cell in [`score_map_with_picture`].
pub const FALSE_OCCUPIED_RGB: [u8; 3] = [230, 20, 20];
/// Colour of a false free cell in [`score_map_with_picture`].
pub const FALSE_FREE_RGB: [u8; 3] = [30, 80, 240];

fn judge(
    img: &MapImage,
    truth: &WorldTruth,
    world_from_map: Pose2,
    tolerance_cells: f64,
    picture: bool,
) -> anyhow::Result<(MapScore, Vec<u8>)> {
    let res = img.resolution;
    let tolerance_m = tolerance_cells * res;
    anyhow::ensure!(
        tolerance_m.is_finite() && tolerance_m >= 0.0 && tolerance_m <= truth.reach,
        "the tolerance must be in [0, {:.3}] m, got {tolerance_m}",
        truth.reach
    );
    let width = img.width.max(1);
    let rows: Vec<(MapScore, Vec<u8>)> = img
        .pixels
        .par_chunks(width)
        .take(img.height)
        .enumerate()
        .map(|(row, line)| {
            let mut s = MapScore::default();
            let mut rgb = Vec::with_capacity(if picture { 3 * line.len() } else { 0 });
            let y = img.origin[1] + ((img.height - 1 - row) as f64 + 0.5) * res;
            for (col, &v) in line.iter().enumerate() {
                let label = map_cell(img, v);
                let mut colour = None;
                if label != MapCell::Unknown {
                    s.observed += 1;
                    let x = img.origin[0] + (col as f64 + 0.5) * res;
                    let c = world_from_map.transform_point([x, y]);
                    match (label, truth.classify(c, tolerance_m)) {
                        (_, TruthClass::NearWall) => s.near_wall += 1,
                        (MapCell::Occupied, TruthClass::Free) => {
                            s.false_occupied += 1;
                            colour = Some(FALSE_OCCUPIED_RGB);
                        }
                        (MapCell::Free, TruthClass::Occupied) => {
                            s.false_free += 1;
                            colour = Some(FALSE_FREE_RGB);
                        }
                        _ => {}
                    }
                    match label {
                        MapCell::Occupied => s.occupied += 1,
                        _ => s.free += 1,
                    }
                }
                if picture {
                    let grey = if img.negate { 255 - v } else { v };
                    rgb.extend(colour.unwrap_or([grey; 3]));
                }
            }
            (s, rgb)
        })
        .collect();
    let mut total = MapScore {
        resolution_m: res,
        tolerance_m,
        ..MapScore::default()
    };
    let mut rgb = Vec::with_capacity(if picture { 3 * img.pixels.len() } else { 0 });
    for (r, row_rgb) in rows {
        total.observed += r.observed;
        total.occupied += r.occupied;
        total.free += r.free;
        total.near_wall += r.near_wall;
        total.false_occupied += r.false_occupied;
        total.false_free += r.false_free;
        rgb.extend(row_rgb);
    }
    Ok((total, rgb))
}

/// The world as a perfect mapper would draw it (see the [module docs](self)),
/// with cells of `resolution` metres on the lattice the filter's grids use (cell
/// corners at multiples of the resolution), two cells of margin around the world.
///
/// # Errors
/// When `truth` was built with a reach under one cell, or the image would be over
/// [`emslam_io::mapimage::MAX_SIDE`] pixels a side.
pub fn rasterise_world(truth: &WorldTruth, resolution: f64) -> anyhow::Result<MapImage> {
    anyhow::ensure!(
        resolution > 0.0 && truth.reach >= resolution,
        "rasterising at {resolution} m needs world queries reaching a cell"
    );
    let b = truth.world.bounds();
    let x0 = (b.min[0] / resolution).floor() as i64 - 2;
    let y0 = (b.min[1] / resolution).floor() as i64 - 2;
    let x1 = (b.max[0] / resolution).ceil() as i64 + 2;
    let y1 = (b.max[1] / resolution).ceil() as i64 + 2;
    let (width, height) = ((x1 - x0) as usize, (y1 - y0) as usize);
    let max = emslam_io::mapimage::MAX_SIDE;
    anyhow::ensure!(
        width <= max && height <= max,
        "the world at {resolution} m would be {width} x {height} pixels, over {max} a side"
    );
    // Below half a cell by a hair, so that a wall on a cell border (exactly half a
    // cell from both centres, up to rounding) marks only the cell on the solid side.
    let half = resolution * (0.5 - 1e-6);
    let mut pixels = vec![UNKNOWN_PIXEL; width * height];
    pixels
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(row, line)| {
            let y = (y1 as f64 - row as f64 - 0.5) * resolution;
            for (col, px) in line.iter_mut().enumerate() {
                let x = ((x0 + col as i64) as f64 + 0.5) * resolution;
                let d = truth.distance_to_boundary([x, y]);
                let free_side = truth.is_free_side([x, y]);
                *px = match (free_side, d) {
                    (true, d) if d < half => OCCUPIED_PIXEL,
                    (true, _) => FREE_PIXEL,
                    (false, d) if d <= resolution => OCCUPIED_PIXEL,
                    (false, _) => UNKNOWN_PIXEL,
                };
            }
        });
    Ok(MapImage {
        width,
        height,
        pixels,
        resolution,
        origin: [x0 as f64 * resolution, y0 as f64 * resolution, 0.0],
        negate: false,
        occupied_thresh: DEFAULT_OCCUPIED_THRESH,
        free_thresh: DEFAULT_FREE_THRESH,
    })
}

/// The cells a perfect mapper observes in a world (free or occupied in its
/// [`rasterise_world`] map), to measure how much of the world a map has seen.
///
/// A map's own count of observed cells is no measure of coverage: beams grazing a
/// wall and range noise mark cells behind walls and inside solid matter, so a map
/// that saw everything "observes" more than the world offers (102 % of `branches`).
/// Coverage is instead the share of the observable cells that the map observed.
#[derive(Clone, Debug)]
pub struct ObservableCells {
    /// Centres of the observable cells, world frame, metres.
    centres: Vec<[f64; 2]>,
    resolution: f64,
}

impl ObservableCells {
    /// The observable cells of a perfect map.
    pub fn of(perfect: &MapImage) -> ObservableCells {
        let res = perfect.resolution;
        let mut centres = Vec::new();
        for (row, line) in perfect.pixels.chunks(perfect.width.max(1)).enumerate() {
            let y = perfect.origin[1] + ((perfect.height - 1 - row) as f64 + 0.5) * res;
            for (col, &v) in line.iter().enumerate() {
                if v == FREE_PIXEL || v == OCCUPIED_PIXEL {
                    centres.push([perfect.origin[0] + (col as f64 + 0.5) * res, y]);
                }
            }
        }
        ObservableCells {
            centres,
            resolution: res,
        }
    }

    /// Their area, m².
    pub fn area_m2(&self) -> f64 {
        self.centres.len() as f64 * self.resolution * self.resolution
    }

    /// The fraction of them that `grid` has observed (any non-zero log-odds in
    /// the cell holding the centre), in [0, 1]; 0 for a world with none.
    pub fn fraction_observed(&self, grid: &emslam_core::OccupancyGrid) -> f64 {
        if self.centres.is_empty() {
            return 0.0;
        }
        let seen = self
            .centres
            .iter()
            .filter(|&&c| grid.log_odds(grid.cell_from_world(c)) != 0)
            .count();
        seen as f64 / self.centres.len() as f64
    }
}

/// Reads a map for scoring, saying which file failed.
pub fn read_map(path: &std::path::Path) -> anyhow::Result<MapImage> {
    emslam_io::mapimage::read_map(path)
        .with_context(|| format!("cannot read map {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_room() -> World {
        // A 4 m square room, walls on the 0.25 m lattice, with a pillar.
        let s = |a, b| Segment::new(a, b);
        World::new(
            vec![
                s([0.0, 0.0], [4.0, 0.0]),
                s([4.0, 0.0], [4.0, 4.0]),
                s([4.0, 4.0], [0.0, 4.0]),
                s([0.0, 4.0], [0.0, 0.0]),
            ],
            vec![Circle::new([3.0, 3.0], 0.3)],
        )
        .unwrap()
    }

    #[test]
    fn sides_and_distances() {
        let w = square_room();
        let t = WorldTruth::new(&w, [1.0, 1.0], 0.2).unwrap();
        assert!(t.is_free_side([2.0, 2.0]));
        assert!(!t.is_free_side([5.0, 2.0]));
        assert!(!t.is_free_side([3.0, 3.0]), "inside the pillar");
        // A ray through a corner of the outline (y = 0 and y = 4 are wall lines).
        assert!(!t.is_free_side([-1.0, 0.0]) && !t.is_free_side([-1.0, 4.0]));
        assert!((t.distance_to_boundary([0.1, 2.0]) - 0.1).abs() < 1e-12);
        assert!(t.distance_to_boundary([2.0, 2.0]).is_infinite());
        assert_eq!(t.classify([0.05, 2.0], 0.05), TruthClass::NearWall);
        assert_eq!(t.classify([-0.5, 2.0], 0.05), TruthClass::Occupied);
        assert!(WorldTruth::new(&w, [0.0, 2.0], 0.2).is_err());
    }

    #[test]
    fn coverage_counts_observable_cells_only() {
        let w = square_room();
        let t = WorldTruth::new(&w, [1.0, 1.0], 0.1).unwrap();
        let res = 0.1;
        let cells = ObservableCells::of(&rasterise_world(&t, res).unwrap());
        // About the room's 16 m² (walls one cell thick, the pillar's inside unseen).
        assert!(
            (15.0..18.0).contains(&cells.area_m2()),
            "{}",
            cells.area_m2()
        );
        // A map that saw the room and, through its walls, a metre all around it:
        // every observable cell, and far more cells than the world offers.
        let mut grid = emslam_core::OccupancyGrid::new(res);
        let mut marked = 0;
        for i in -10..50 {
            for j in -10..50 {
                let c = emslam_core::grid::tiles::CellIndex { x: i, y: j };
                grid.set_log_odds(c, 5);
                marked += 1;
            }
        }
        assert!(marked as f64 * res * res > 1.5 * cells.area_m2());
        assert_eq!(cells.fraction_observed(&grid), 1.0);
        // Half the room seen: about half.
        let mut half = emslam_core::OccupancyGrid::new(res);
        for i in -10..20 {
            for j in -10..50 {
                half.set_log_odds(emslam_core::grid::tiles::CellIndex { x: i, y: j }, -5);
            }
        }
        let f = cells.fraction_observed(&half);
        assert!((0.45..0.56).contains(&f), "{f}");
        assert_eq!(
            cells.fraction_observed(&emslam_core::OccupancyGrid::new(res)),
            0.0
        );
    }

    #[test]
    fn the_raster_scores_zero_and_a_shifted_one_does_not() {
        let w = square_room();
        let t = WorldTruth::new(&w, [1.0, 1.0], 0.1).unwrap();
        let img = rasterise_world(&t, 0.05).unwrap();
        let s = score_map(&img, &t, Pose2::IDENTITY, 1.0).unwrap();
        assert_eq!(s.errors(), 0, "{s:?}");
        assert!(s.occupied > 4 * 80 && s.free > 70 * 70, "{s:?}");
        let shifted = score_map(&img, &t, Pose2::new(0.3, 0.0, 0.0), 1.0).unwrap();
        assert!(
            shifted.false_occupied > 100 && shifted.false_free > 50,
            "{shifted:?}"
        );
        // Walls one cell thick: 80 cells a side along the 4 m walls.
        let occupied_rows = img
            .pixels
            .chunks(img.width)
            .filter(|r| r.iter().filter(|&&v| v == OCCUPIED_PIXEL).count() > 60)
            .count();
        assert_eq!(occupied_rows, 2);
    }
}

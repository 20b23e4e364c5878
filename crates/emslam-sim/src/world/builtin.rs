//! The built-in worlds, each made for one of the paper's experiments, and the
//! default robot paths through them.
//!
//! Buildings are painted as free rectangles carved out of solid rock on a 0.25 m
//! lattice (a power of two, so every wall coordinate is exact in binary), then
//! turned into merged axis-aligned walls; pillars and round furniture are exact
//! circles. The walls carry features (door recesses, alcoves, pillars) at
//! irregular spacing: a long featureless corridor leaves a scan matcher with no
//! constraint along it, and regular spacing would make places alias one another.
//!
//! Coordinates are metres in the world frame, x to the right, y up.

use std::f64::consts::{FRAC_PI_2, PI};

use emslam_core::Pose2;

use super::World;
use super::geometry::{Bounds, Circle};
use super::raster::Raster;

/// Names accepted by [`builtin`] and [`builtin_waypoints`].
pub const BUILTIN_WORLDS: [&str; 4] = ["loop", "rooms", "circle", "branches"];

/// Default radius of the `circle` world, metres.
pub const DEFAULT_CIRCLE_RADIUS: f64 = 5.0;

/// Width of the corridors of `loop` and `branches`, metres.
pub const CORRIDOR_WIDTH: f64 = 3.0;

/// Lattice the buildings are painted on, metres.
const LATTICE: f64 = 0.25;

/// A built-in world by name (one of [`BUILTIN_WORLDS`]), with default parameters.
pub fn builtin(name: &str) -> Option<World> {
    match name {
        "loop" => Some(loop_world()),
        "rooms" => Some(rooms_world()),
        "circle" => Some(circle_world(DEFAULT_CIRCLE_RADIUS)),
        "branches" => Some(branches_world()),
        _ => None,
    }
}

/// The default path (waypoints, world frame, metres) through a built-in world: the
/// robot starts at the first waypoint facing the second.
///
/// * `loop`: the corridor centreline counter-clockwise from the south corridor,
///   one lap (repeat it, closed, for more);
/// * `rooms`: along the corridor, into and out of each room, back to the start;
/// * `circle`: the centre only (the robot stands still, as in Appendix A);
/// * `branches`: the big loop counter-clockwise from the south corridor, one lap.
pub fn builtin_waypoints(name: &str) -> Option<Vec<[f64; 2]>> {
    let c = CORRIDOR_WIDTH / 2.0;
    match name {
        "loop" => Some(vec![
            [8.0, -20.0 + c],
            [30.0 - c, -20.0 + c],
            [30.0 - c, 20.0 - c],
            [-30.0 + c, 20.0 - c],
            [-30.0 + c, -20.0 + c],
        ]),
        "rooms" => {
            let mut w = vec![[1.0, 0.0]];
            for (x, into) in ROOM_VISITS {
                w.extend([[x, 0.0], [x, into], [x, 0.0]]);
            }
            w.push([1.0, 0.0]);
            Some(w)
        }
        "circle" => Some(vec![[0.0, 0.0]]),
        "branches" => Some(vec![
            [-8.0, -15.0 + c],
            [20.0 - c, -15.0 + c],
            [20.0 - c, 15.0 - c],
            [-20.0 + c, 15.0 - c],
            [-20.0 + c, -15.0 + c],
        ]),
        _ => None,
    }
}

/// A circular wall of `radius` metres around the origin (paper, Appendix A).
///
/// ```text
///         .-'''-.
///       /         \
///      |    (0,0)  |   one Circle, radius R (default 5 m);
///      |     +     |   a robot at the centre reads R on every beam
///       \         /
///         '-...-'
/// ```
///
/// # Panics
/// Never for a positive finite radius; a bad radius yields an empty world.
pub fn circle_world(radius: f64) -> World {
    World::circle(radius).unwrap_or_else(|_| empty())
}

/// `loop`: a building block ringed by 3 m corridors, 60 m × 40 m outside.
///
/// ```text
///  (-30,20) ┌──────────────────────────────────────────────────────┐ (30,20)
///           │ ▫  door   alcove   ○ pillar        door   ▫         │
///           │  ┌──────────────────────────────────────────────┐   │
///           │  │(-27,17)                               (27,17)│   │
///           │ ▫│                                              │○  │
///           │  │              building block                  │   │
///           │ ○│              (solid)                         │▫  │
///           │  │                                              │   │
///           │  │(-27,-17)       ┌──lobby──┐           (27,-17)│   │
///           │  └────────────────┘  ○     └─────────────────────┘   │
///           │ ○   ▫       ▫     ▫      S →  ○     ▫       ▫        │
///  (-30,-20)└──────────────────────────────────────────────────────┘ (30,-20)
/// ```
///
/// Every wall carries features every 3–6.5 m in an irregular order: door
/// recesses (1 m wide, 0.5 m deep), alcoves (2 m × 1.25 m) and pillars (circles of
/// radius 0.2 m standing 0.6 m off the wall). A lobby (8 m × 4 m, with a central
/// pillar) opens off the south corridor and breaks the ring's symmetry. The
/// default path (`S`, [`builtin_waypoints`]) runs along the corridor centreline,
/// 188 m a lap; two laps close the loop and then travel it again, like the campus
/// loop of the paper's section 6.1.
pub fn loop_world() -> World {
    let mut canvas = Canvas::new(Bounds {
        min: [-32.0, -22.0],
        max: [32.0, 22.0],
    });
    canvas.free([-30.0, -20.0, 30.0, 20.0]);
    canvas.solid([-27.0, -17.0, 27.0, 17.0]);
    // The lobby off the south corridor, with a pillar in its middle.
    canvas.free([-4.0, -17.0, 4.0, -13.0]);
    canvas.circles.push(Circle::new([0.0, -15.0], 0.3));

    let walls = [
        // Outer walls: recesses go outwards.
        Wall::along_x(-20.0, -27.0, 27.0, -1.0, &[]),
        Wall::along_y(30.0, -17.0, 17.0, 1.0, &[]),
        Wall::along_x(20.0, -27.0, 27.0, 1.0, &[]),
        Wall::along_y(-30.0, -17.0, 17.0, -1.0, &[]),
        // Walls of the block: recesses go into it.
        Wall::along_x(-17.0, -25.0, 25.0, 1.0, &[(-4.0, 4.0)]),
        Wall::along_y(27.0, -15.0, 15.0, -1.0, &[]),
        Wall::along_x(17.0, -25.0, 25.0, -1.0, &[]),
        Wall::along_y(-27.0, -15.0, 15.0, 1.0, &[]),
    ];
    for (i, wall) in walls.iter().enumerate() {
        canvas.decorate(wall, i);
    }
    canvas.finish()
}

/// `rooms`: an office floor, seven rooms off a 2 m × 24 m corridor, with furniture.
///
/// ```text
///  y=6.75 ┌────────┬─────────┬─────────┬──────────┐
///         │ ▭   N1 │ N2      │○  N3  ▭ │ ▭  N4  ▮ │   ▭ ▮ desks, tables, cabinets
///         │○     * │ * ▭▭▭▭  │ ▭ *     │  *     ▮ │   ○   round tables, bins
///         │      ▮ │       ▮ │ ▭       │        ▮ │   *   marked places
///  y=1.25 └─────┘ └┴─┘ └────┴─────┘ └─┴──┘ └─────┘
///         │ S → *          corridor   *        * │   (0,0) … (24,0)
///  y=-1.25┌──┘ └──────┬──────┘ └──────┬──────┘ └─┐
///         │ *  S1   ○ │  *  S2     ▮  │  * S3 ▭   │
///         │ ▭      ▭▭ │ ▭▭      ○     │ ▭         │
///  y=-6.75└───────────┴───────────────┴───────────┘
///        x=0         x=8            x=16         x=24
/// ```
///
/// Doors are 1.25 m wide. [`World::marked_places`] lists the poses from which the
/// pose-error experiment of the paper's Fig. 6 takes its observation sets: one
/// inside each room, facing in, and three along the corridor. The default path
/// ([`builtin_waypoints`]) walks the corridor and steps into every room.
pub fn rooms_world() -> World {
    let mut canvas = Canvas::new(Bounds {
        min: [-1.0, -8.0],
        max: [25.0, 8.0],
    });
    canvas.free([0.0, -1.0, 24.0, 1.0]);
    let north = [(0.0, 5.75), (6.0, 11.75), (12.0, 17.75), (18.0, 24.0)];
    let south = [(0.0, 7.75), (8.0, 15.75), (16.0, 24.0)];
    for (x0, x1) in north {
        canvas.free([x0, 1.25, x1, 6.75]);
    }
    for (x0, x1) in south {
        canvas.free([x0, -6.75, x1, -1.25]);
    }
    for (x, into) in ROOM_VISITS {
        let (y0, y1) = if into > 0.0 {
            (1.0, 1.25)
        } else {
            (-1.25, -1.0)
        };
        canvas.free([x - 0.625, y0, x + 0.625, y1]);
    }
    for rect in FURNITURE {
        canvas.solid(rect);
    }
    canvas.circles.extend([
        Circle::new([1.0, 2.5], 0.3),
        Circle::new([13.0, 5.75], 0.35),
        Circle::new([6.5, -2.75], 0.4),
        Circle::new([14.0, -5.25], 0.3),
    ]);
    let marked = vec![
        Pose2::new(4.625, 3.5, FRAC_PI_2),
        Pose2::new(7.625, 3.0, FRAC_PI_2),
        Pose2::new(15.125, 3.5, FRAC_PI_2),
        Pose2::new(19.625, 3.5, FRAC_PI_2),
        Pose2::new(2.625, -3.5, -FRAC_PI_2),
        Pose2::new(11.625, -3.5, -FRAC_PI_2),
        Pose2::new(22.125, -3.5, -FRAC_PI_2),
        Pose2::new(3.5, 0.0, 0.0),
        Pose2::new(13.5, 0.0, 0.0),
        Pose2::new(21.0, 0.0, PI),
    ];
    canvas.finish().with_marked_places(marked)
}

/// Doors of `rooms`, west to east: the x of the door's centre and how far into the
/// room (y) the default path steps.
const ROOM_VISITS: [(f64, f64); 7] = [
    (2.625, -3.5),
    (4.625, 3.5),
    (7.625, 3.0),
    (11.625, -3.5),
    (15.125, 3.5),
    (19.625, 3.5),
    (22.125, -3.5),
];

/// Furniture of `rooms` as `[x0, y0, x1, y1]`, metres, all at least 0.9 m from the
/// default path.
const FURNITURE: [[f64; 4]; 13] = [
    // N1
    [0.5, 5.5, 2.5, 6.25],
    [5.25, 5.0, 5.75, 6.75],
    // N2
    [8.75, 4.0, 11.0, 5.25],
    [11.25, 1.75, 11.75, 3.25],
    // N3
    [12.25, 2.0, 13.5, 4.0],
    [16.25, 4.5, 17.5, 6.5],
    // N4
    [22.5, 2.0, 23.5, 6.25],
    [18.5, 5.0, 20.75, 6.25],
    // S1
    [0.25, -6.25, 1.5, -4.5],
    [4.5, -6.5, 7.5, -5.5],
    // S2
    [8.5, -5.5, 10.25, -4.0],
    [15.0, -4.5, 15.5, -2.0],
    // S3
    [16.5, -6.5, 17.75, -3.0],
];

/// `branches`: a 40 m × 30 m corridor loop with branches into unexplored space,
/// dead ends and rooms, for exploration (paper, Fig. 9).
///
/// ```text
///                    ┌──── R1 ────┐
///                    │   ▭     ○  │              y=26
///                    └───┐  ┌─────┘
///  ┌─────┐               │B2│
///  │ ○   │  (-20,15) ┌───┘  └──────────────────────┐ (20,15)
///  │     │           │  ┌────────┐ door ┌────────┐│
///  │ ○  hall═══B3════│  │  R3 (room in block)    ││
///  │     │           │  └────────────────────────┘│══════B1═══╡ dead end x=30
///  │ ○   │           │  │   block        stub ═══││
///  │     │  (-20,-15)└───┐  ┌────────┐  ┌────────┘│
///  └─────┘               │B5│ S →    │B4│ (20,-15)
///                   ┌────┘  └────┐   │  └──────┐
///                   │   R2   ▭   │   └─────────┘ dead end (L)
///                   └────────────┘
/// ```
///
/// The loop's corridors are 3 m wide and decorated like `loop`'s; branches are 2 m
/// wide: B1 east to a dead end, B2 north into room R1, B3 west into a pillared hall
/// the loop never sees, B4 south into an L-shaped dead end, B5 south into room R2;
/// R3 is a room inside the block entered by a door from the north corridor, and a
/// dead-end stub leaves the east corridor into the block. The default path
/// ([`builtin_waypoints`]) is one lap of the loop, starting in the south corridor.
pub fn branches_world() -> World {
    let mut canvas = Canvas::new(Bounds {
        min: [-34.0, -28.0],
        max: [34.0, 28.0],
    });
    canvas.free([-20.0, -15.0, 20.0, 15.0]);
    canvas.solid([-17.0, -12.0, 17.0, 12.0]);
    // B1: east to a dead end.
    canvas.free([20.0, -1.0, 30.0, 1.0]);
    // B2 and room R1.
    canvas.free([-9.0, 15.0, -7.0, 20.0]);
    canvas.free([-13.0, 20.0, -3.0, 26.0]);
    canvas.solid([-11.0, 23.0, -9.0, 24.5]);
    canvas.circles.push(Circle::new([-5.5, 22.5], 0.3));
    // B3 and the hall.
    canvas.free([-28.0, 3.0, -20.0, 5.0]);
    canvas.free([-33.0, -10.0, -28.0, 14.0]);
    canvas.circles.extend([
        Circle::new([-30.5, -6.0], 0.3),
        Circle::new([-30.5, 0.0], 0.3),
        Circle::new([-30.5, 9.0], 0.3),
    ]);
    // B4: an L-shaped dead end.
    canvas.free([6.0, -24.0, 8.0, -15.0]);
    canvas.free([6.0, -24.0, 16.0, -22.0]);
    // B5 and room R2.
    canvas.free([-12.0, -20.0, -10.0, -15.0]);
    canvas.free([-16.0, -26.0, -6.0, -20.0]);
    canvas.solid([-15.0, -25.0, -13.0, -24.0]);
    // R3 inside the block, with its door to the north corridor.
    canvas.free([-6.0, 4.0, 4.0, 10.0]);
    canvas.free([-1.5, 10.0, -0.25, 12.0]);
    canvas.solid([1.0, 5.0, 3.0, 6.0]);
    // A dead-end stub from the east corridor into the block.
    canvas.free([11.0, -6.0, 17.0, -4.0]);

    let walls = [
        Wall::along_x(-15.0, -17.0, 17.0, -1.0, &[(6.0, 8.0), (-12.0, -10.0)]),
        Wall::along_y(20.0, -12.0, 12.0, 1.0, &[(-1.0, 1.0)]),
        Wall::along_x(15.0, -17.0, 17.0, 1.0, &[(-9.0, -7.0)]),
        Wall::along_y(-20.0, -12.0, 12.0, -1.0, &[(3.0, 5.0)]),
        Wall::along_x(-12.0, -15.0, 15.0, 1.0, &[]),
        Wall::along_y(17.0, -10.0, 10.0, -1.0, &[(-6.0, -4.0)]),
        Wall::along_x(12.0, -15.0, 15.0, -1.0, &[(-1.5, -0.25)]),
        Wall::along_y(-17.0, -10.0, 10.0, 1.0, &[]),
    ];
    for (i, wall) in walls.iter().enumerate() {
        canvas.decorate(wall, i);
    }
    canvas.finish()
}

fn empty() -> World {
    // An empty world is always valid: nothing in it can be non-finite.
    World::new(Vec::new(), Vec::new()).unwrap_or_else(|_| unreachable!())
}

/// A straight wall to decorate with features.
struct Wall<'a> {
    /// True when the wall runs along x (at y = `at`), false along y (at x = `at`).
    along_x: bool,
    /// The wall's fixed coordinate, metres.
    at: f64,
    /// Extent along the wall that may carry features, metres.
    from: f64,
    to: f64,
    /// +1 or −1: the side of the wall that is solid, where recesses dig in.
    solid_side: f64,
    /// Intervals along the wall that stay plain (openings to branches, the lobby).
    keep_out: &'a [(f64, f64)],
}

impl<'a> Wall<'a> {
    fn along_x(y: f64, from: f64, to: f64, solid_side: f64, keep_out: &'a [(f64, f64)]) -> Self {
        Wall {
            along_x: true,
            at: y,
            from,
            to,
            solid_side,
            keep_out,
        }
    }

    fn along_y(x: f64, from: f64, to: f64, solid_side: f64, keep_out: &'a [(f64, f64)]) -> Self {
        Wall {
            along_x: false,
            at: x,
            from,
            to,
            solid_side,
            keep_out,
        }
    }

    /// The rectangle `[s0, s1]` along the wall, `[d0, d1]` across it (positive
    /// into the solid side), as `[x0, y0, x1, y1]`.
    fn rect(&self, s0: f64, s1: f64, d0: f64, d1: f64) -> [f64; 4] {
        let (c0, c1) = (
            self.at + self.solid_side * d0,
            self.at + self.solid_side * d1,
        );
        if self.along_x {
            [s0, c0.min(c1), s1, c0.max(c1)]
        } else {
            [c0.min(c1), s0, c0.max(c1), s1]
        }
    }

    fn point(&self, s: f64, d: f64) -> [f64; 2] {
        let c = self.at + self.solid_side * d;
        if self.along_x { [s, c] } else { [c, s] }
    }
}

#[derive(Clone, Copy)]
enum Feature {
    Door,
    Alcove,
    Pillar,
}

/// Solid rock to carve free space from, plus exact circles.
struct Canvas {
    raster: Raster,
    circles: Vec<Circle>,
}

impl Canvas {
    fn new(bounds: Bounds) -> Self {
        Canvas {
            raster: Raster::solid(bounds, LATTICE),
            circles: Vec::new(),
        }
    }

    fn free(&mut self, rect: [f64; 4]) {
        self.raster.paint(rect, false);
    }

    fn solid(&mut self, rect: [f64; 4]) {
        self.raster.paint(rect, true);
    }

    /// Puts features along `wall` at irregular gaps; `phase` shifts the sequences
    /// of gaps and kinds so no two walls look alike.
    fn decorate(&mut self, wall: &Wall, phase: usize) {
        const GAPS: [f64; 8] = [4.0, 5.5, 3.5, 6.5, 4.5, 5.0, 3.0, 6.0];
        const KINDS: [Feature; 7] = [
            Feature::Door,
            Feature::Pillar,
            Feature::Door,
            Feature::Alcove,
            Feature::Pillar,
            Feature::Door,
            Feature::Alcove,
        ];
        let mut s = wall.from + 1.5 + 0.5 * (phase % 3) as f64;
        let mut k = 0;
        while s < wall.to - 1.5 {
            let kind = KINDS[(k + 2 * phase) % KINDS.len()];
            let half = match kind {
                Feature::Door => 0.5,
                Feature::Alcove => 1.0,
                Feature::Pillar => 0.25,
            };
            let clear = |&(a, b): &(f64, f64)| s + half + 0.75 < a || s - half - 0.75 > b;
            if s - half >= wall.from && s + half <= wall.to && wall.keep_out.iter().all(clear) {
                match kind {
                    Feature::Door => self.free(wall.rect(s - half, s + half, 0.0, 0.5)),
                    Feature::Alcove => self.free(wall.rect(s - half, s + half, 0.0, 1.25)),
                    Feature::Pillar => self.circles.push(Circle::new(wall.point(s, -0.6), 0.2)),
                }
            }
            s += GAPS[(k + 3 * phase) % GAPS.len()];
            k += 1;
        }
    }

    fn finish(self) -> World {
        let segments = self.raster.boundary_segments(true);
        // Built from finite constants with positive radii: construction cannot fail.
        World::new(segments, self.circles).unwrap_or_else(|_| empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_builds_and_has_a_path() {
        for name in BUILTIN_WORLDS {
            let world = builtin(name).unwrap();
            assert!(!world.segments().is_empty() || !world.circles().is_empty());
            let path = builtin_waypoints(name).unwrap();
            // Every waypoint is clear of walls by more than a robot radius.
            for p in &path {
                let d = world.distance_to_nearest(*p);
                assert!(d > 0.5, "{name}: waypoint {p:?} is {d} m from a wall");
            }
        }
        assert!(builtin("nowhere").is_none());
    }

    #[test]
    fn loop_corridor_is_three_metres_wide() {
        let w = loop_world();
        // Looking across the south corridor from its centreline, away from features.
        let up = w.cast([8.0, -18.5], [0.0, 1.0], 30.0).unwrap();
        let down = w.cast([8.0, -18.5], [0.0, -1.0], 30.0).unwrap();
        assert!((up + down - 3.0).abs() < 1.0 + 1e-9, "{up} + {down}");
    }

    #[test]
    fn rooms_has_marked_places_in_free_space() {
        let w = rooms_world();
        assert!(w.marked_places().len() >= 6);
        for p in w.marked_places() {
            assert!(w.distance_to_nearest([p.x, p.y]) > 0.5, "{p:?}");
        }
    }
}

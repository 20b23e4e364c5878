//! Worlds made of exact geometry, and fast exact ray casting through them.
//!
//! A [`World`] is a set of line segments and circles. Ranges cast through it are
//! exact (closed-form intersections, [`geometry`]), not quantised to a grid, so a
//! simulated scan differs from the truth only by the noise the sensor model adds:
//! the experiments that measure how map information depends on resolution and
//! noise (Figs. 5, 6 and 10 of the paper) must not have a second, hidden grid.
//!
//! Casting goes through a uniform grid of buckets (the private `buckets` module),
//! so a beam tests only the few primitives near its path;
//! [`World::cast_brute_force`] tests them all and is kept as the reference the
//! tests and the benchmark compare with.
//!
//! Worlds come from three places: [`World::new`] (any geometry),
//! [`World::from_occupancy_image`] (a map image, dark pixels occupied), and the
//! built-in worlds of [`builtin`] (see [`builtin::builtin`]).

mod buckets;
pub mod builtin;
pub mod geometry;
pub mod image;
mod raster;

use std::path::{Path, PathBuf};

use emslam_core::Pose2;

use buckets::BucketGrid;
pub use geometry::{Bounds, Circle, Segment};
pub use image::GrayImage;
use raster::Raster;

/// What can be wrong with the geometry or the image a world is made from.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WorldError {
    /// A segment end or circle centre is NaN or infinite.
    #[error("{what} {index} has a non-finite coordinate")]
    NonFinite {
        /// `"segment"` or `"circle"`.
        what: &'static str,
        /// Its position in the list.
        index: usize,
    },
    /// A circle's radius is not a positive finite number.
    #[error("circle {index} has radius {radius}; it must be positive and finite")]
    BadRadius {
        /// Its position in the list.
        index: usize,
        /// The offending radius, metres.
        radius: f64,
    },
    /// The pixel buffer does not match the stated size, or the size is zero.
    #[error("image is {width}×{height} but has {len} pixels")]
    ImageSize {
        /// Stated columns.
        width: usize,
        /// Stated rows.
        height: usize,
        /// Pixels given.
        len: usize,
    },
    /// The resolution or origin of an image world is not usable.
    #[error(
        "image resolution {resolution} m/px and origin {origin:?} must be finite, resolution positive"
    )]
    ImageFrame {
        /// Metres per pixel.
        resolution: f64,
        /// World position of the lower-left corner, metres.
        origin: [f64; 2],
    },
    /// More segments or circles than the bucket index can number.
    #[error("{count} {what} are more than a world can hold")]
    TooLarge {
        /// `"segments"` or `"circles"`.
        what: &'static str,
        /// How many were given.
        count: usize,
    },
    /// An image file could not be read or decoded.
    #[error("cannot read image {}: {reason}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// Exact planar geometry to cast laser beams through.
///
/// Fields are private so the bucket index can never go stale: a world is built
/// once, with its index, and read by any number of threads.
///
/// # Example
/// ```
/// use emslam_sim::world::{Circle, Segment, World};
/// let world = World::new(
///     vec![Segment::new([3.0, -1.0], [3.0, 1.0])],
///     vec![Circle::new([0.0, 5.0], 0.5)],
/// )
/// .unwrap();
/// assert_eq!(world.cast([0.0, 0.0], [1.0, 0.0], 10.0), Some(3.0));
/// assert_eq!(world.cast([0.0, 0.0], [0.0, 1.0], 10.0), Some(4.5));
/// assert_eq!(world.cast([0.0, 0.0], [-1.0, 0.0], 10.0), None);
/// ```
#[derive(Clone, Debug)]
pub struct World {
    segments: Vec<Segment>,
    circles: Vec<Circle>,
    bounds: Bounds,
    marked_places: Vec<Pose2>,
    index: BucketGrid,
}

impl World {
    /// A world of the given walls and circles, with a bucket size chosen from its
    /// extent and number of primitives.
    pub fn new(segments: Vec<Segment>, circles: Vec<Circle>) -> Result<World, WorldError> {
        Self::with_bucket_size(segments, circles, None)
    }

    /// As [`World::new`], with the bucket side in metres forced (for tuning and the
    /// benchmark); `None` chooses it automatically.
    pub fn with_bucket_size(
        segments: Vec<Segment>,
        circles: Vec<Circle>,
        bucket_size_m: Option<f64>,
    ) -> Result<World, WorldError> {
        for (what, count) in [("segments", segments.len()), ("circles", circles.len())] {
            if count > buckets::MAX_PRIMITIVES {
                return Err(WorldError::TooLarge { what, count });
            }
        }
        for (index, s) in segments.iter().enumerate() {
            if !(s.a.iter().chain(&s.b).all(|v| v.is_finite())) {
                return Err(WorldError::NonFinite {
                    what: "segment",
                    index,
                });
            }
        }
        for (index, c) in circles.iter().enumerate() {
            if !(c.center[0].is_finite() && c.center[1].is_finite()) {
                return Err(WorldError::NonFinite {
                    what: "circle",
                    index,
                });
            }
            if !(c.radius.is_finite() && c.radius > 0.0) {
                return Err(WorldError::BadRadius {
                    index,
                    radius: c.radius,
                });
            }
        }
        let bounds = segments
            .iter()
            .map(Segment::bounds)
            .chain(circles.iter().map(Circle::bounds))
            .fold(Bounds::EMPTY, |acc, b| acc.union(&b));
        let cell = match bucket_size_m {
            Some(c) if c.is_finite() && c > 0.0 => c,
            _ => BucketGrid::auto_cell(&bounds, segments.len() + circles.len()),
        };
        let index = BucketGrid::build(&segments, &circles, &bounds, cell);
        Ok(World {
            segments,
            circles,
            bounds,
            marked_places: Vec::new(),
            index,
        })
    }

    /// The same world with a list of marked places: poses (world frame) from which
    /// an experiment takes its observations, as the circled positions of the
    /// paper's Fig. 6(a).
    pub fn with_marked_places(mut self, marked_places: Vec<Pose2>) -> World {
        self.marked_places = marked_places;
        self
    }

    /// A world from an occupancy image: pixels darker than 128 are occupied.
    ///
    /// `pixels_row0_top` holds `width × height` grey levels, row 0 at the top as
    /// images store them. Pixel (col, row) covers the square of side `resolution`
    /// metres whose lower-left corner is
    /// `origin + resolution · (col, height − 1 − row)`: `origin` is the world
    /// position of the image's lower-left corner, as in a ROS map_server YAML.
    /// The boundaries between occupied and free pixels become axis-aligned
    /// segments (runs merged), so the image goes through the same exact caster as
    /// any other world. Beyond the image is free space: a beam leaving the image
    /// sees nothing.
    ///
    /// # Example
    /// ```
    /// use emslam_sim::world::World;
    /// // A 4×3 image with a dark right-hand column, 0.5 m pixels.
    /// let px = [255, 255, 255, 0, 255, 255, 255, 0, 255, 255, 255, 0];
    /// let world = World::from_occupancy_image(4, 3, &px, 0.5, [0.0, 0.0]).unwrap();
    /// assert_eq!(world.cast([0.25, 0.75], [1.0, 0.0], 10.0), Some(1.25));
    /// ```
    pub fn from_occupancy_image(
        width: usize,
        height: usize,
        pixels_row0_top: &[u8],
        resolution: f64,
        origin: [f64; 2],
    ) -> Result<World, WorldError> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(pixels_row0_top.len()) {
            return Err(WorldError::ImageSize {
                width,
                height,
                len: pixels_row0_top.len(),
            });
        }
        if !(resolution.is_finite() && resolution > 0.0 && origin.iter().all(|v| v.is_finite())) {
            return Err(WorldError::ImageFrame { resolution, origin });
        }
        let mut raster = Raster::filled(origin, resolution, width, height, false);
        for (row_from_top, line) in pixels_row0_top.chunks_exact(width).enumerate() {
            let row = height - 1 - row_from_top;
            for (col, &grey) in line.iter().enumerate() {
                raster.occupied[row * width + col] = grey < 128;
            }
        }
        World::new(raster.boundary_segments(false), Vec::new())
    }

    /// A world from an image file (PNG, or PGM `P5`/`P2`), as
    /// [`World::from_occupancy_image`].
    pub fn from_image_file(
        path: &Path,
        resolution: f64,
        origin: [f64; 2],
    ) -> Result<World, WorldError> {
        let img = image::read_gray_image(path)?;
        World::from_occupancy_image(img.width, img.height, &img.pixels, resolution, origin)
    }

    /// A circular wall of `radius` metres centred at the origin: the synthetic
    /// environment of the paper's Appendix A.
    pub fn circle(radius: f64) -> Result<World, WorldError> {
        World::new(Vec::new(), vec![Circle::new([0.0, 0.0], radius)])
    }

    /// The walls.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The circles (pillars, round walls).
    pub fn circles(&self) -> &[Circle] {
        &self.circles
    }

    /// The smallest rectangle holding every primitive ([`Bounds::EMPTY`] for an
    /// empty world).
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// Poses from which observation sets are taken (see
    /// [`World::with_marked_places`]); empty for most worlds.
    pub fn marked_places(&self) -> &[Pose2] {
        &self.marked_places
    }

    /// Side of the acceleration buckets, metres.
    pub fn bucket_size(&self) -> f64 {
        self.index.cell()
    }

    /// Distance (metres) along the ray from `origin` in direction `dir` to the
    /// nearest wall or circle, if one lies within `max_range`.
    ///
    /// `dir` need not be normalised; a zero or non-finite direction, a non-finite
    /// origin or a negative or NaN `max_range` hit nothing.
    #[inline]
    pub fn cast(&self, origin: [f64; 2], dir: [f64; 2], max_range: f64) -> Option<f64> {
        let dir = unit(origin, dir, max_range)?;
        self.index
            .cast(&self.segments, &self.circles, origin, dir, max_range)
    }

    /// As [`World::cast`], testing every primitive: the slow, obviously right
    /// reference for tests and benchmarks.
    pub fn cast_brute_force(&self, origin: [f64; 2], dir: [f64; 2], max_range: f64) -> Option<f64> {
        let dir = unit(origin, dir, max_range)?;
        let mut best = f64::INFINITY;
        for s in &self.segments {
            if let Some(t) = s.ray_hit(origin, dir, max_range) {
                best = best.min(t);
            }
        }
        for c in &self.circles {
            if let Some(t) = c.ray_hit(origin, dir, max_range) {
                best = best.min(t);
            }
        }
        (best <= max_range).then_some(best)
    }

    /// Distance from `point` to the nearest wall or circle boundary, metres
    /// (infinite for an empty world). Tests use it to check clearance.
    pub fn distance_to_nearest(&self, point: [f64; 2]) -> f64 {
        self.segments
            .iter()
            .map(|s| s.distance_to(point))
            .chain(self.circles.iter().map(|c| c.distance_to(point)))
            .fold(f64::INFINITY, f64::min)
    }

    /// True when the straight move from `from` to `to` crosses no wall or circle.
    pub fn segment_is_clear(&self, from: [f64; 2], to: [f64; 2]) -> bool {
        let d = [to[0] - from[0], to[1] - from[1]];
        let len = d[0].hypot(d[1]);
        len == 0.0 || self.cast(from, d, len).is_none()
    }
}

/// `dir` scaled to unit length, or `None` when the cast cannot hit anything.
#[inline]
fn unit(origin: [f64; 2], dir: [f64; 2], max_range: f64) -> Option<[f64; 2]> {
    let n = dir[0].hypot(dir[1]);
    let ok = n > 0.0
        && n.is_finite()
        && origin[0].is_finite()
        && origin[1].is_finite()
        && max_range >= 0.0;
    ok.then(|| {
        if n == 1.0 {
            dir
        } else {
            [dir[0] / n, dir[1] / n]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_geometry_is_rejected() {
        assert_eq!(
            World::new(vec![Segment::new([f64::NAN, 0.0], [1.0, 1.0])], vec![]).unwrap_err(),
            WorldError::NonFinite {
                what: "segment",
                index: 0
            }
        );
        assert!(matches!(
            World::new(vec![], vec![Circle::new([0.0, 0.0], -1.0)]),
            Err(WorldError::BadRadius { .. })
        ));
        assert!(World::from_occupancy_image(2, 2, &[0; 3], 0.1, [0.0, 0.0]).is_err());
        assert!(World::from_occupancy_image(1, 1, &[0], 0.0, [0.0, 0.0]).is_err());
    }

    #[test]
    fn empty_world_hits_nothing() {
        let w = World::new(vec![], vec![]).unwrap();
        assert_eq!(w.cast([0.0, 0.0], [1.0, 0.0], 10.0), None);
        assert!(w.distance_to_nearest([0.0, 0.0]).is_infinite());
    }

    #[test]
    fn image_rows_start_at_the_top() {
        // Row 0 (top) is dark: the wall is at the top of the 1×3 column.
        let w = World::from_occupancy_image(1, 3, &[0, 255, 255], 1.0, [10.0, 20.0]).unwrap();
        assert_eq!(w.cast([10.5, 20.5], [0.0, 1.0], 10.0), Some(1.5));
        assert_eq!(w.cast([10.5, 20.5], [0.0, -1.0], 10.0), None);
    }

    #[test]
    fn bad_directions_hit_nothing() {
        let w = World::circle(1.0).unwrap();
        assert_eq!(w.cast([0.0, 0.0], [0.0, 0.0], 10.0), None);
        assert_eq!(w.cast([0.0, 0.0], [f64::NAN, 1.0], 10.0), None);
        assert_eq!(w.cast([0.0, 0.0], [1.0, 0.0], f64::NAN), None);
        assert_eq!(w.cast([0.0, 0.0], [3.0, 0.0], 10.0), Some(1.0));
    }
}

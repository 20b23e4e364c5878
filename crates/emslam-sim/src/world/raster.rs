//! Rasters of occupied cells, turned into exact axis-aligned walls.
//!
//! Two things produce rasters: occupancy images ([`super::World::from_occupancy_image`])
//! and the built-in worlds, which are painted as free rectangles carved out of
//! solid rock (a "canvas") because a union of rectangles gives closed, consistent
//! walls with no hand-written segment lists to get wrong. Either way the boundary
//! between occupied and free cells becomes line segments, with runs of collinear
//! cell edges merged into one segment, so the exact caster sees long walls and the
//! bucket grid stays small.

use super::geometry::{Bounds, Segment};

/// A rectangle of cells on a lattice, `occupied[row * width + col]`, row 0 at the
/// lowest y (world convention, unlike images).
#[derive(Clone, Debug)]
pub(crate) struct Raster {
    /// World coordinates of the lower-left corner of cell (0, 0), metres.
    pub origin: [f64; 2],
    /// Cell side, metres.
    pub resolution: f64,
    pub width: usize,
    pub height: usize,
    pub occupied: Vec<bool>,
}

impl Raster {
    /// A raster of `width × height` cells, all occupied or all free.
    pub fn filled(
        origin: [f64; 2],
        resolution: f64,
        width: usize,
        height: usize,
        occupied: bool,
    ) -> Self {
        Raster {
            origin,
            resolution,
            width,
            height,
            occupied: vec![occupied; width * height],
        }
    }

    /// A solid raster covering `bounds`, to carve free space out of.
    pub fn solid(bounds: Bounds, resolution: f64) -> Self {
        let [w, h] = bounds.size();
        let width = (w / resolution).round() as usize;
        let height = (h / resolution).round() as usize;
        Raster::filled(bounds.min, resolution, width, height, true)
    }

    fn at(&self, col: isize, row: isize, outside: bool) -> bool {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            outside
        } else {
            self.occupied[row as usize * self.width + col as usize]
        }
    }

    /// Sets every cell whose centre lies in `[x0, x1] × [y0, y1]` (metres).
    pub fn paint(&mut self, rect: [f64; 4], occupied: bool) {
        let [x0, y0, x1, y1] = rect;
        let r = self.resolution;
        let col = |x: f64| {
            ((x - self.origin[0]) / r)
                .round()
                .clamp(0.0, self.width as f64) as usize
        };
        let row = |y: f64| {
            ((y - self.origin[1]) / r)
                .round()
                .clamp(0.0, self.height as f64) as usize
        };
        let (c0, c1) = (col(x0.min(x1)), col(x0.max(x1)));
        let (r0, r1) = (row(y0.min(y1)), row(y0.max(y1)));
        for rr in r0..r1 {
            self.occupied[rr * self.width + c0..rr * self.width + c1].fill(occupied);
        }
    }

    /// The walls between occupied and free cells, merged into maximal runs.
    /// `outside_occupied` says what lies beyond the raster's border.
    pub fn boundary_segments(&self, outside_occupied: bool) -> Vec<Segment> {
        let (w, h) = (self.width as isize, self.height as isize);
        let r = self.resolution;
        let x_at = |c: isize| self.origin[0] + c as f64 * r;
        let y_at = |c: isize| self.origin[1] + c as f64 * r;
        let mut out = Vec::new();
        // Vertical walls on the line x = x_at(c), between columns c-1 and c.
        for c in 0..=w {
            let mut run: Option<isize> = None;
            for row in 0..=h {
                let differs = row < h
                    && self.at(c - 1, row, outside_occupied) != self.at(c, row, outside_occupied);
                match (differs, run) {
                    (true, None) => run = Some(row),
                    (false, Some(start)) => {
                        out.push(Segment::new([x_at(c), y_at(start)], [x_at(c), y_at(row)]));
                        run = None;
                    }
                    _ => {}
                }
            }
        }
        // Horizontal walls on the line y = y_at(row), between rows row-1 and row.
        for row in 0..=h {
            let mut run: Option<isize> = None;
            for c in 0..=w {
                let differs = c < w
                    && self.at(c, row - 1, outside_occupied) != self.at(c, row, outside_occupied);
                match (differs, run) {
                    (true, None) => run = Some(c),
                    (false, Some(start)) => {
                        out.push(Segment::new([x_at(start), y_at(row)], [x_at(c), y_at(row)]));
                        run = None;
                    }
                    _ => {}
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_free_box_in_rock_has_four_walls() {
        let mut r = Raster::filled([0.0, 0.0], 0.5, 10, 10, true);
        r.paint([1.0, 1.0, 4.0, 3.0], false);
        let mut segs = r.boundary_segments(true);
        segs.sort_by(|a, b| a.a.partial_cmp(&b.a).unwrap());
        assert_eq!(segs.len(), 4, "{segs:?}");
        let total: f64 = segs.iter().map(Segment::length).sum();
        assert_eq!(total, 2.0 * (3.0 + 2.0));
    }

    #[test]
    fn outside_free_closes_an_occupied_block() {
        let mut r = Raster::filled([0.0, 0.0], 1.0, 3, 3, false);
        r.paint([0.0, 0.0, 3.0, 1.0], true);
        let segs = r.boundary_segments(false);
        let total: f64 = segs.iter().map(Segment::length).sum();
        assert_eq!(segs.len(), 4);
        assert_eq!(total, 8.0);
    }
}

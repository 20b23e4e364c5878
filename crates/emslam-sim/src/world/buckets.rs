//! A uniform grid of buckets over a world's primitives, to cast rays fast.
//!
//! Each bucket lists the primitives that touch it (grown by a tiny pad, so that
//! rounding in the walk can never skip a primitive lying on a bucket border). A ray
//! walks the buckets it crosses in order (the DDA of Amanatides & Woo, 1987), tests
//! only the primitives listed there, and stops at the first bucket whose exit lies
//! beyond the nearest hit found so far: every primitive that could be hit sooner
//! touches a bucket already visited. The buckets are stored flat (one offsets array,
//! one items array), so a walk touches contiguous memory and allocates nothing.

use super::geometry::{Bounds, Circle, Segment};

/// Marks a circle in the item list; segments use the plain index.
const CIRCLE_BIT: u32 = 1 << 31;

/// Most primitives of each kind a grid can index (the item ids are 31 bits).
pub(crate) const MAX_PRIMITIVES: usize = (CIRCLE_BIT - 1) as usize;

/// Most buckets a world may have: past this the bucket size grows instead, so a
/// huge sparse world cannot exhaust memory.
const MAX_BUCKETS: f64 = 4.0e6;

/// The bucket grid. Built once by [`super::World`], read by every cast.
#[derive(Clone, Debug)]
pub(crate) struct BucketGrid {
    origin: [f64; 2],
    cell: f64,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    /// Bucket `k` holds `items[offsets[k]..offsets[k + 1]]`, with `k = iy * nx + ix`.
    offsets: Vec<usize>,
    items: Vec<u32>,
}

impl BucketGrid {
    /// A bucket side that keeps a few primitives per occupied bucket: about half the
    /// mean spacing between primitives, clamped to a sensible range of metres.
    pub(crate) fn auto_cell(bounds: &Bounds, primitives: usize) -> f64 {
        if bounds.is_empty() || primitives == 0 {
            return 1.0;
        }
        let [w, h] = bounds.size();
        let area = (w * h).max(1e-6);
        let spacing = (area / primitives as f64).sqrt();
        let cell = (0.5 * spacing).clamp(0.25, 8.0);
        cell.max((area / MAX_BUCKETS).sqrt())
    }

    /// Files every primitive into the buckets it touches. `cell` is the bucket side
    /// in metres (positive and finite; enlarged if the grid would be too big).
    pub(crate) fn build(
        segments: &[Segment],
        circles: &[Circle],
        bounds: &Bounds,
        cell: f64,
    ) -> Self {
        let empty = BucketGrid {
            origin: [0.0, 0.0],
            cell: 1.0,
            inv_cell: 1.0,
            nx: 0,
            ny: 0,
            offsets: vec![0],
            items: Vec::new(),
        };
        if bounds.is_empty() {
            return empty;
        }
        let [w, h] = bounds.size();
        let cell = cell.max(((w * h) / MAX_BUCKETS).sqrt()).max(1e-6);
        let nx = ((w / cell).ceil() as usize).max(1);
        let ny = ((h / cell).ceil() as usize).max(1);
        let mut grid = BucketGrid {
            origin: bounds.min,
            cell,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            offsets: vec![0; nx * ny + 1],
            items: Vec::new(),
        };
        // Pad by far more than the walk's rounding error, far less than any feature.
        let pad = 1e-7 * (1.0 + w.max(h));

        // Two passes: count per bucket, then fill, so the item array is exact-sized.
        let mut counts = vec![0usize; nx * ny];
        grid.for_each_touched(segments, circles, pad, |k, _| counts[k] += 1);
        let mut acc = 0usize;
        for (k, c) in counts.iter().enumerate() {
            grid.offsets[k] = acc;
            acc += c;
        }
        grid.offsets[nx * ny] = acc;
        grid.items = vec![0; acc];
        let mut cursor: Vec<usize> = grid.offsets[..nx * ny].to_vec();
        let mut items = std::mem::take(&mut grid.items);
        grid.for_each_touched(segments, circles, pad, |k, id| {
            items[cursor[k]] = id;
            cursor[k] += 1;
        });
        grid.items = items;
        grid
    }

    /// Calls `f(bucket, item)` for every bucket each primitive touches.
    fn for_each_touched(
        &self,
        segments: &[Segment],
        circles: &[Circle],
        pad: f64,
        mut f: impl FnMut(usize, u32),
    ) {
        let mut visit = |b: Bounds, touches: &dyn Fn(&Bounds) -> bool, id: u32| {
            let (x0, y0) = self.index_of([b.min[0] - pad, b.min[1] - pad]);
            let (x1, y1) = self.index_of([b.max[0] + pad, b.max[1] + pad]);
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    if touches(&self.bucket_rect(ix, iy)) {
                        f(iy * self.nx + ix, id);
                    }
                }
            }
        };
        for (i, s) in segments.iter().enumerate() {
            visit(s.bounds(), &|r| s.touches(r, pad), i as u32);
        }
        for (i, c) in circles.iter().enumerate() {
            visit(c.bounds(), &|r| c.touches(r, pad), CIRCLE_BIT | i as u32);
        }
    }

    /// The bucket holding `point`, clamped into the grid.
    fn index_of(&self, point: [f64; 2]) -> (usize, usize) {
        let fx = ((point[0] - self.origin[0]) * self.inv_cell).floor();
        let fy = ((point[1] - self.origin[1]) * self.inv_cell).floor();
        (
            (fx.max(0.0) as usize).min(self.nx - 1),
            (fy.max(0.0) as usize).min(self.ny - 1),
        )
    }

    fn bucket_rect(&self, ix: usize, iy: usize) -> Bounds {
        let x = self.origin[0] + ix as f64 * self.cell;
        let y = self.origin[1] + iy as f64 * self.cell;
        Bounds {
            min: [x, y],
            max: [x + self.cell, y + self.cell],
        }
    }

    /// Bucket side, metres.
    pub(crate) fn cell(&self) -> f64 {
        self.cell
    }

    /// Nearest hit along `origin + t·dir` for `t` in `[0, max_range]`; `dir` must be a
    /// unit vector.
    pub(crate) fn cast(
        &self,
        segments: &[Segment],
        circles: &[Circle],
        origin: [f64; 2],
        dir: [f64; 2],
        max_range: f64,
    ) -> Option<f64> {
        if self.nx == 0 {
            return None;
        }
        // Clip the ray to the grid rectangle: nothing lies outside it.
        let lo = self.origin;
        let hi = [
            self.origin[0] + self.nx as f64 * self.cell,
            self.origin[1] + self.ny as f64 * self.cell,
        ];
        let (mut t_in, mut t_out) = (0.0f64, max_range);
        for a in 0..2 {
            if dir[a] != 0.0 {
                let inv = 1.0 / dir[a];
                let (ta, tb) = ((lo[a] - origin[a]) * inv, (hi[a] - origin[a]) * inv);
                t_in = t_in.max(ta.min(tb));
                t_out = t_out.min(ta.max(tb));
            } else if origin[a] < lo[a] || origin[a] > hi[a] {
                return None;
            }
        }
        if t_in > t_out {
            return None;
        }

        let start = [origin[0] + t_in * dir[0], origin[1] + t_in * dir[1]];
        let (mut ix, mut iy) = self.index_of(start);
        // Per axis: which way the walk steps, the ray parameter at the next bucket
        // border, and the parameter spent crossing one bucket.
        let axis = |d: f64, o: f64, i: usize, base: f64| -> (isize, f64, f64) {
            if d > 0.0 {
                let border = base + (i + 1) as f64 * self.cell;
                (1, (border - o) / d, self.cell / d)
            } else if d < 0.0 {
                let border = base + i as f64 * self.cell;
                (-1, (border - o) / d, -self.cell / d)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (step_x, mut next_x, delta_x) = axis(dir[0], origin[0], ix, self.origin[0]);
        let (step_y, mut next_y, delta_y) = axis(dir[1], origin[1], iy, self.origin[1]);

        let mut best = f64::INFINITY;
        loop {
            let k = iy * self.nx + ix;
            let (a, b) = (self.offsets[k], self.offsets[k + 1]);
            let limit = best.min(max_range);
            for &id in &self.items[a..b] {
                let hit = if id & CIRCLE_BIT == 0 {
                    segments[id as usize].ray_hit(origin, dir, limit)
                } else {
                    circles[(id & !CIRCLE_BIT) as usize].ray_hit(origin, dir, limit)
                };
                if let Some(t) = hit
                    && t < best
                {
                    best = t;
                }
            }
            let t_exit = next_x.min(next_y);
            if best <= t_exit || t_exit > t_out {
                break;
            }
            if next_x < next_y {
                ix = match ix.checked_add_signed(step_x) {
                    Some(i) if i < self.nx => i,
                    _ => break,
                };
                next_x += delta_x;
            } else {
                iy = match iy.checked_add_signed(step_y) {
                    Some(i) if i < self.ny => i,
                    _ => break,
                };
                next_y += delta_y;
            }
        }
        (best <= max_range).then_some(best)
    }
}

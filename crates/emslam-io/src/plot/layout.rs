//! Where boxes of text go so that they hide nothing: the legend of a chart in the
//! corner its curves leave empty, and labels beside their points without
//! overlapping one another (the thresholds along an operating curve, the numbers of
//! the candidates of an exploration decision).
//!
//! Everything is in pixels, y down.

/// An axis-aligned rectangle, pixels: left, top, width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// Left edge.
    pub x: i32,
    /// Top edge.
    pub y: i32,
    /// Width.
    pub w: i32,
    /// Height.
    pub h: i32,
}

impl Rect {
    /// Whether the point is inside (edges included).
    pub fn contains(&self, (x, y): (i32, i32)) -> bool {
        x >= self.x && x <= self.x + self.w && y >= self.y && y <= self.y + self.h
    }

    /// Whether the two rectangles share any pixel.
    pub fn intersects(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }

    /// Whether `o` lies entirely inside.
    pub fn encloses(&self, o: &Rect) -> bool {
        o.x >= self.x
            && o.y >= self.y
            && o.x + o.w <= self.x + self.w
            && o.y + o.h <= self.y + self.h
    }

    /// The rectangle grown by `d` pixels on every side.
    pub fn grown(&self, d: i32) -> Rect {
        Rect {
            x: self.x - d,
            y: self.y - d,
            w: self.w + 2 * d,
            h: self.h + 2 * d,
        }
    }

    /// The shared area, pixels².
    pub fn overlap_area(&self, o: &Rect) -> i64 {
        let w = (self.x + self.w).min(o.x + o.w) - self.x.max(o.x);
        let h = (self.y + self.h).min(o.y + o.h) - self.y.max(o.y);
        if w > 0 && h > 0 {
            i64::from(w) * i64::from(h)
        } else {
            0
        }
    }
}

/// Points every `step` pixels along the polyline through `points` (its vertices
/// included), for counting what a box would cover.
pub fn sample_polyline(points: &[(i32, i32)], step: f64, out: &mut Vec<(i32, i32)>) {
    out.extend(points.first());
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
        let n = (dx.hypot(dy) / step).ceil().max(1.0) as i32;
        for k in 1..=n {
            let t = f64::from(k) / f64::from(n);
            out.push((a.0 + (t * dx).round() as i32, a.1 + (t * dy).round() as i32));
        }
    }
}

/// Where in `area` a `w` × `h` box may go, `inset` pixels in from the edges: the
/// four corners first (upper right first, as readers look there), then the middles
/// of the top and bottom edges, then positions down the right and left edges and
/// across the middle, so that a gap between curves is found before the chart has
/// to grow headroom.
pub fn legend_candidates(area: Rect, (w, h): (i32, i32), inset: i32) -> Vec<Rect> {
    let (left, right) = (area.x + inset, area.x + area.w - inset - w);
    let (top, bottom) = (area.y + inset, area.y + area.h - inset - h);
    let middle_x = area.x + (area.w - w) / 2;
    let mut at = vec![
        (right, top),
        (left, top),
        (right, bottom),
        (left, bottom),
        (middle_x, top),
        (middle_x, bottom),
    ];
    for k in 1..8 {
        let y = top + (bottom - top) * k / 8;
        at.extend([(right, y), (left, y), (middle_x, y)]);
    }
    at.into_iter().map(|(x, y)| Rect { x, y, w, h }).collect()
}

/// The candidate box covering the fewest `obstacles` (first in order among equals)
/// and that count.
pub fn least_covering(candidates: &[Rect], obstacles: &[(i32, i32)], pad: i32) -> (Rect, usize) {
    let mut best = (candidates[0], usize::MAX);
    for c in candidates {
        let g = c.grown(pad);
        let n = obstacles.iter().filter(|&&p| g.contains(p)).count();
        if n < best.1 {
            best = (*c, n);
        }
    }
    best
}

/// Boxes for labels of the given sizes beside their anchors: each tries positions
/// around its anchor at growing distances and takes the first inside `bounds` that
/// touches no earlier label and none of `avoid` (the points being labelled, say);
/// failing that, the position with the least overlap. Labels are placed in order,
/// so put the important ones first.
pub fn place_labels(
    anchors: &[(i32, i32)],
    sizes: &[(i32, i32)],
    avoid: &[Rect],
    bounds: Rect,
) -> Vec<Rect> {
    let mut placed: Vec<Rect> = Vec::with_capacity(anchors.len());
    for (&(ax, ay), &(w, h)) in anchors.iter().zip(sizes) {
        let mut best: Option<(i64, Rect)> = None;
        'search: for r in [5, 9, 14, 22, 32, 44, 58] {
            // East, north-east, north, north-west, west, south-west, south, south-east.
            for (dx, dy) in [
                (1, 0),
                (1, -1),
                (0, -1),
                (-1, -1),
                (-1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                let x = match dx {
                    1 => ax + r,
                    -1 => ax - r - w,
                    _ => ax - w / 2,
                };
                let y = match dy {
                    1 => ay + r,
                    -1 => ay - r - h,
                    _ => ay - h / 2,
                };
                let b = Rect { x, y, w, h };
                let outside = if bounds.encloses(&b) {
                    0
                } else {
                    i64::from(w) * i64::from(h)
                };
                let cost = outside
                    + placed
                        .iter()
                        .chain(avoid)
                        .map(|o| o.overlap_area(&b.grown(1)))
                        .sum::<i64>();
                if best.is_none_or(|(c, _)| cost < c) {
                    best = Some((cost, b));
                }
                if cost == 0 {
                    break 'search;
                }
            }
        }
        let (_, b) = best.unwrap_or((0, Rect { x: ax, y: ay, w, h }));
        placed.push(b);
    }
    placed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crowded_labels_do_not_overlap() {
        // Twenty labels on points 6 px apart along a line: each needs 30 x 14 px.
        let anchors: Vec<(i32, i32)> = (0..20).map(|k| (200 + 6 * k, 200 + 3 * k)).collect();
        let dots: Vec<Rect> = anchors
            .iter()
            .map(|&(x, y)| Rect {
                x: x - 3,
                y: y - 3,
                w: 6,
                h: 6,
            })
            .collect();
        let sizes = vec![(30, 14); anchors.len()];
        let bounds = Rect {
            x: 0,
            y: 0,
            w: 600,
            h: 500,
        };
        let boxes = place_labels(&anchors, &sizes, &dots, bounds);
        for (i, a) in boxes.iter().enumerate() {
            assert!(bounds.encloses(a));
            for b in &boxes[i + 1..] {
                assert!(!a.intersects(b), "{a:?} and {b:?} overlap");
            }
            for d in &dots {
                assert!(!a.intersects(d), "{a:?} hides the dot {d:?}");
            }
        }
    }

    #[test]
    fn the_legend_takes_the_empty_corner() {
        let area = Rect {
            x: 0,
            y: 0,
            w: 400,
            h: 300,
        };
        // A curve through the upper half: the legend goes to a lower corner.
        let mut curve = Vec::new();
        sample_polyline(&[(0, 20), (200, 30), (400, 40)], 2.0, &mut curve);
        let (r, n) = least_covering(&legend_candidates(area, (120, 60), 6), &curve, 3);
        assert_eq!(n, 0);
        assert!(r.y > 150, "{r:?}");
    }
}

//! The primitives a world is made of, and their exact ray intersections.
//!
//! Everything here is closed-form: a ray hits a segment or a circle at a distance
//! computed to floating-point precision, not at the resolution of a grid. Both the
//! bucketed caster and the brute-force reference call these same functions, so the
//! two agree bit for bit whenever they pick the same primitive.

/// A wall: the straight line segment from `a` to `b`, world frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// One end, metres.
    pub a: [f64; 2],
    /// The other end, metres.
    pub b: [f64; 2],
}

/// A circular wall of radius `radius` around `center` (a pillar seen from outside,
/// or a round room seen from inside: rays hit the boundary from either side).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle {
    /// Centre, world frame, metres.
    pub center: [f64; 2],
    /// Radius, metres, positive.
    pub radius: f64,
}

/// An axis-aligned rectangle, world frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lowest x and y, metres.
    pub min: [f64; 2],
    /// Highest x and y, metres.
    pub max: [f64; 2],
}

impl Segment {
    /// The segment from `a` to `b`.
    pub fn new(a: [f64; 2], b: [f64; 2]) -> Self {
        Segment { a, b }
    }

    /// Length, metres.
    pub fn length(&self) -> f64 {
        (self.b[0] - self.a[0]).hypot(self.b[1] - self.a[1])
    }

    /// Distance along the ray `origin + t·dir` (`dir` a unit vector) to this segment,
    /// if it is hit at some `t` in `[0, t_max]`.
    ///
    /// A ray running exactly along a collinear segment is not a hit: it grazes a
    /// set of measure zero, and its neighbours in a scan hit the segment's ends or
    /// the walls joined to it.
    #[inline]
    pub fn ray_hit(&self, origin: [f64; 2], dir: [f64; 2], t_max: f64) -> Option<f64> {
        let e = [self.b[0] - self.a[0], self.b[1] - self.a[1]];
        let denom = cross(dir, e);
        if denom == 0.0 {
            return None;
        }
        let ao = [self.a[0] - origin[0], self.a[1] - origin[1]];
        // origin + t·dir = a + u·e, solved by Cramer's rule.
        let t = cross(ao, e) / denom;
        let u = cross(ao, dir) / denom;
        (t >= 0.0 && t <= t_max && (0.0..=1.0).contains(&u)).then_some(t)
    }

    /// Euclidean distance from `point` to the closest point of the segment, metres.
    pub fn distance_to(&self, point: [f64; 2]) -> f64 {
        let e = [self.b[0] - self.a[0], self.b[1] - self.a[1]];
        let ap = [point[0] - self.a[0], point[1] - self.a[1]];
        let len2 = e[0] * e[0] + e[1] * e[1];
        let u = if len2 > 0.0 {
            ((ap[0] * e[0] + ap[1] * e[1]) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (ap[0] - u * e[0]).hypot(ap[1] - u * e[1])
    }

    /// The smallest axis-aligned rectangle holding the segment.
    pub fn bounds(&self) -> Bounds {
        Bounds {
            min: [self.a[0].min(self.b[0]), self.a[1].min(self.b[1])],
            max: [self.a[0].max(self.b[0]), self.a[1].max(self.b[1])],
        }
    }

    /// True when the segment touches the rectangle grown by `pad` on every side.
    ///
    /// Used to file segments into buckets; the separating-axis test is exact, so a
    /// long diagonal wall lands only in the buckets it crosses, not in every bucket
    /// of its bounding box.
    pub fn touches(&self, rect: &Bounds, pad: f64) -> bool {
        let (lo, hi) = (
            [rect.min[0] - pad, rect.min[1] - pad],
            [rect.max[0] + pad, rect.max[1] + pad],
        );
        let sb = self.bounds();
        if sb.max[0] < lo[0] || sb.min[0] > hi[0] || sb.max[1] < lo[1] || sb.min[1] > hi[1] {
            return false;
        }
        // The remaining separating axis is the segment's normal: the rectangle's
        // corners must not all lie strictly on one side of the segment's line.
        let e = [self.b[0] - self.a[0], self.b[1] - self.a[1]];
        let side = |p: [f64; 2]| cross(e, [p[0] - self.a[0], p[1] - self.a[1]]);
        let s = [
            side(lo),
            side([hi[0], lo[1]]),
            side(hi),
            side([lo[0], hi[1]]),
        ];
        !(s.iter().all(|&v| v > 0.0) || s.iter().all(|&v| v < 0.0))
    }
}

impl Circle {
    /// The circle of `radius` metres around `center`.
    pub fn new(center: [f64; 2], radius: f64) -> Self {
        Circle { center, radius }
    }

    /// Distance along the ray `origin + t·dir` (`dir` a unit vector) to the circle,
    /// if it is hit at some `t` in `[0, t_max]`: the near crossing from outside, the
    /// far one from inside.
    #[inline]
    pub fn ray_hit(&self, origin: [f64; 2], dir: [f64; 2], t_max: f64) -> Option<f64> {
        let oc = [origin[0] - self.center[0], origin[1] - self.center[1]];
        // |oc + t·dir|² = r² with |dir| = 1: t² + 2bt + c = 0.
        let b = oc[0] * dir[0] + oc[1] * dir[1];
        let c = oc[0] * oc[0] + oc[1] * oc[1] - self.radius * self.radius;
        let disc = b * b - c;
        if disc < 0.0 {
            return None;
        }
        let root = disc.sqrt();
        let near = -b - root;
        let t = if near >= 0.0 { near } else { -b + root };
        (t >= 0.0 && t <= t_max).then_some(t)
    }

    /// Distance from `point` to the circle's boundary, metres (inside or outside).
    pub fn distance_to(&self, point: [f64; 2]) -> f64 {
        ((point[0] - self.center[0]).hypot(point[1] - self.center[1]) - self.radius).abs()
    }

    /// The smallest axis-aligned rectangle holding the circle.
    pub fn bounds(&self) -> Bounds {
        let r = self.radius;
        Bounds {
            min: [self.center[0] - r, self.center[1] - r],
            max: [self.center[0] + r, self.center[1] + r],
        }
    }

    /// True when the circle's boundary (the ring, not the disc) touches the
    /// rectangle grown by `pad`: a bucket wholly inside a large round room holds
    /// nothing a ray could hit.
    pub fn touches(&self, rect: &Bounds, pad: f64) -> bool {
        let (lo, hi) = (
            [rect.min[0] - pad, rect.min[1] - pad],
            [rect.max[0] + pad, rect.max[1] + pad],
        );
        let c = self.center;
        let nearest = [c[0].clamp(lo[0], hi[0]), c[1].clamp(lo[1], hi[1])];
        let d_min = (nearest[0] - c[0]).hypot(nearest[1] - c[1]);
        let far_x = (lo[0] - c[0]).abs().max((hi[0] - c[0]).abs());
        let far_y = (lo[1] - c[1]).abs().max((hi[1] - c[1]).abs());
        let d_max = far_x.hypot(far_y);
        d_min <= self.radius && d_max >= self.radius
    }
}

impl Bounds {
    /// The empty rectangle, the neutral element of [`Bounds::union`].
    pub const EMPTY: Bounds = Bounds {
        min: [f64::INFINITY, f64::INFINITY],
        max: [f64::NEG_INFINITY, f64::NEG_INFINITY],
    };

    /// True when the rectangle holds no point.
    pub fn is_empty(&self) -> bool {
        !(self.min[0] <= self.max[0] && self.min[1] <= self.max[1])
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, other: &Bounds) -> Bounds {
        Bounds {
            min: [self.min[0].min(other.min[0]), self.min[1].min(other.min[1])],
            max: [self.max[0].max(other.max[0]), self.max[1].max(other.max[1])],
        }
    }

    /// Width and height, metres.
    pub fn size(&self) -> [f64; 2] {
        [self.max[0] - self.min[0], self.max[1] - self.min[1]]
    }

    /// True when `point` lies inside or on the border.
    pub fn contains(&self, point: [f64; 2]) -> bool {
        point[0] >= self.min[0]
            && point[0] <= self.max[0]
            && point[1] >= self.min[1]
            && point[1] <= self.max[1]
    }
}

/// The z component of the cross product of two plane vectors.
#[inline]
pub(crate) fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_hit_is_exact() {
        let wall = Segment::new([2.0, -1.0], [2.0, 1.0]);
        assert_eq!(wall.ray_hit([0.0, 0.0], [1.0, 0.0], 10.0), Some(2.0));
        assert_eq!(wall.ray_hit([0.0, 0.0], [-1.0, 0.0], 10.0), None);
        assert_eq!(wall.ray_hit([0.0, 0.0], [1.0, 0.0], 1.5), None);
        // Past the end of the wall.
        assert_eq!(wall.ray_hit([0.0, 1.5], [1.0, 0.0], 10.0), None);
        // Parallel.
        assert_eq!(wall.ray_hit([0.0, 0.0], [0.0, 1.0], 10.0), None);
    }

    #[test]
    fn circle_hit_from_outside_and_inside() {
        let c = Circle::new([0.0, 0.0], 5.0);
        assert_eq!(c.ray_hit([0.0, 0.0], [1.0, 0.0], 10.0), Some(5.0));
        assert_eq!(c.ray_hit([-10.0, 0.0], [1.0, 0.0], 20.0), Some(5.0));
        assert_eq!(c.ray_hit([-10.0, 0.0], [-1.0, 0.0], 20.0), None);
        assert_eq!(c.ray_hit([-10.0, 6.0], [1.0, 0.0], 20.0), None);
    }

    #[test]
    fn segment_box_overlap() {
        let r = Bounds {
            min: [0.0, 0.0],
            max: [1.0, 1.0],
        };
        assert!(Segment::new([-1.0, 0.5], [2.0, 0.5]).touches(&r, 0.0));
        assert!(!Segment::new([-1.0, 2.5], [2.0, 1.5]).touches(&r, 0.0));
        // Diagonal that passes the corner region without touching the box.
        assert!(!Segment::new([1.2, 0.0], [2.0, 0.8]).touches(&r, 0.0));
        assert!(Segment::new([1.0, 0.0], [2.0, 0.8]).touches(&r, 0.0));
    }

    #[test]
    fn ring_box_overlap() {
        let c = Circle::new([0.0, 0.0], 5.0);
        let inside = Bounds {
            min: [-1.0, -1.0],
            max: [1.0, 1.0],
        };
        let on_ring = Bounds {
            min: [4.5, -0.5],
            max: [5.5, 0.5],
        };
        assert!(!c.touches(&inside, 0.0));
        assert!(c.touches(&on_ring, 0.0));
    }

    #[test]
    fn distances() {
        let s = Segment::new([0.0, 0.0], [2.0, 0.0]);
        assert_eq!(s.distance_to([1.0, 3.0]), 3.0);
        assert_eq!(s.distance_to([5.0, 4.0]), 5.0);
        assert_eq!(Circle::new([0.0, 0.0], 1.0).distance_to([0.0, 0.25]), 0.75);
    }
}

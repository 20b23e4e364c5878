//! One sweep of a planar laser range finder, in the laser's own frame.

/// A planar laser scan: ranges at equally spaced bearings in the laser frame.
///
/// Beam `i` points at `angle_start + i * angle_step` radians (counter-clockwise,
/// 0 = the laser's x axis). A reading `>= no_return_range` (or non-finite, or not
/// positive) carries no obstacle: the sensor saw nothing within its range.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserScan {
    /// Bearing of the first beam in the laser frame, radians.
    pub angle_start: f64,
    /// Angle between consecutive beams, radians.
    pub angle_step: f64,
    /// Measured ranges, metres.
    pub ranges: Vec<f32>,
    /// Readings at or beyond this range (metres) mean "no return".
    pub no_return_range: f64,
}

impl LaserScan {
    /// Bearing of beam `i` in the laser frame, radians.
    #[inline]
    pub fn bearing(&self, i: usize) -> f64 {
        self.angle_start + i as f64 * self.angle_step
    }

    /// True when reading `r` is a real return (finite, positive, below the no-return value).
    #[inline]
    pub fn is_return(&self, r: f32) -> bool {
        r.is_finite() && r > 0.0 && (r as f64) < self.no_return_range
    }

    /// Iterates `(bearing, range)` over all beams.
    pub fn beams(&self) -> impl Iterator<Item = (f64, f32)> + '_ {
        self.ranges
            .iter()
            .enumerate()
            .map(|(i, &r)| (self.bearing(i), r))
    }
}

//! Integer ray traversal between two cells (Bresenham), allocation-free.

use super::tiles::CellIndex;

/// Calls `visit` for every cell on the digital line from `from` to `to`,
/// excluding `to` itself, in order from `from`. Cells are 8-connected; the
/// traversal is symmetric in cost to the longer axis (one cell per step).
///
/// # Example
/// ```
/// use emslam_core::grid::{raycast::trace_line, tiles::CellIndex};
/// let mut seen = Vec::new();
/// trace_line(CellIndex { x: 0, y: 0 }, CellIndex { x: 3, y: 1 }, |c| seen.push((c.x, c.y)));
/// assert_eq!(seen, vec![(0, 0), (1, 0), (2, 1)]);
/// ```
#[inline]
pub fn trace_line(from: CellIndex, to: CellIndex, mut visit: impl FnMut(CellIndex)) {
    let dx = (to.x - from.x).abs();
    let dy = -(to.y - from.y).abs();
    let sx = if from.x < to.x { 1 } else { -1 };
    let sy = if from.y < to.y { 1 } else { -1 };
    let mut err = dx + dy;
    let (mut x, mut y) = (from.x, from.y);
    while x != to.x || y != to.y {
        visit(CellIndex { x, y });
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn lines_are_connected_and_end_next_to_target(
            x0 in -200i32..200, y0 in -200i32..200, x1 in -200i32..200, y1 in -200i32..200
        ) {
            let from = CellIndex { x: x0, y: y0 };
            let to = CellIndex { x: x1, y: y1 };
            let mut cells = Vec::new();
            trace_line(from, to, |c| cells.push(c));
            prop_assert_eq!(cells.len() as i32, (x1 - x0).abs().max((y1 - y0).abs()));
            let mut prev = None;
            for c in cells.iter().copied().chain(std::iter::once(to)) {
                if let Some(p) = prev {
                    let p: CellIndex = p;
                    prop_assert!((c.x - p.x).abs() <= 1 && (c.y - p.y).abs() <= 1);
                }
                prev = Some(c);
            }
            if let Some(first) = cells.first() {
                prop_assert_eq!(*first, from);
            }
        }
    }
}

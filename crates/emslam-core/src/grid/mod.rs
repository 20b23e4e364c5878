//! Occupancy grids: log-odds cells in copy-on-write tiles on a global lattice.
//!
//! The grid is split by concern, as MRPT splits `COccupancyGridMap2D`:
//! [`cells`] (the cell type and its tables), [`tiles`] (COW storage that grows in
//! any direction), [`raycast`] (integer ray traversal), [`insert`] (the inverse
//! sensor model of a laser beam, fused with eq. (3) of the paper), [`swept`] (the
//! same model over the whole area a scan sweeps, once per cell) and
//! [`likelihood`] (what a scan matcher reads).
//!
//! Cloning an [`OccupancyGrid`] is cheap: it copies a small array of `Arc`s. A
//! particle filter clones grids at resampling and every write copies only the tile
//! it touches, so particles share all the map they have not changed. A grid made
//! with [`OccupancyGrid::with_budget`] (and every clone of it) charges its tiles to a
//! [`budget::MemoryBudget`], which bounds the memory of all the particles together.

pub mod budget;
pub mod cells;
pub mod insert;
pub mod likelihood;
pub mod raycast;
pub mod swept;
pub mod tiles;

use std::sync::Arc;

use budget::MemoryBudget;
use cells::{LogOdds, add_clamped, p_occupied};
use tiles::{CellIndex, TILE_SIDE, Tile, TileIndex, TileStore};

/// An occupancy grid with square cells of a fixed size, on the global lattice.
///
/// # Example
/// ```
/// use emslam_core::grid::{OccupancyGrid, tiles::CellIndex};
/// let mut grid = OccupancyGrid::new(0.05);
/// let c = grid.cell_from_world([1.02, -0.01]);
/// assert_eq!(c, CellIndex { x: 20, y: -1 });
/// grid.update_cell(c, 17, 120);
/// assert!(grid.p_occupied(c) > 0.7);
/// let shared = grid.clone(); // shares every tile
/// assert_eq!(shared.p_occupied(c), grid.p_occupied(c));
/// ```
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    resolution: f64,
    tiles: TileStore,
}

/// A rectangle of cells, inclusive of both corners.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellRect {
    /// Lowest column and row.
    pub min: CellIndex,
    /// Highest column and row.
    pub max: CellIndex,
}

impl CellRect {
    /// Columns in the rectangle.
    pub fn width(&self) -> usize {
        (self.max.x - self.min.x + 1) as usize
    }
    /// Rows in the rectangle.
    pub fn height(&self) -> usize {
        (self.max.y - self.min.y + 1) as usize
    }
    /// The smallest rectangle holding both.
    pub fn union(&self, other: &CellRect) -> CellRect {
        CellRect {
            min: CellIndex {
                x: self.min.x.min(other.min.x),
                y: self.min.y.min(other.min.y),
            },
            max: CellIndex {
                x: self.max.x.max(other.max.x),
                y: self.max.y.max(other.max.y),
            },
        }
    }
}

impl OccupancyGrid {
    /// An empty (all unknown) grid with cells of `resolution` metres.
    ///
    /// # Panics
    /// If `resolution` is not a finite positive number; configuration code
    /// validates user input before it gets here.
    pub fn new(resolution: f64) -> Self {
        assert!(
            resolution.is_finite() && resolution > 0.0,
            "grid resolution must be positive, got {resolution}"
        );
        OccupancyGrid {
            resolution,
            tiles: TileStore::default(),
        }
    }

    /// An empty grid like [`OccupancyGrid::new`] whose tiles, and those of every
    /// clone of it, are charged to `budget`. Once the budget is spent, writes that
    /// need a new tile are dropped and [`MemoryBudget::exceeded`] says so; the caller
    /// checks it and stops.
    ///
    /// # Panics
    /// As [`OccupancyGrid::new`].
    pub fn with_budget(resolution: f64, budget: Arc<MemoryBudget>) -> Self {
        OccupancyGrid {
            tiles: TileStore::with_budget(budget),
            ..OccupancyGrid::new(resolution)
        }
    }

    /// The budget this grid's tiles are charged to, if any.
    pub fn budget(&self) -> Option<&Arc<MemoryBudget>> {
        self.tiles.budget()
    }

    /// The part of the grid in tiles `min..=max`, sharing its tiles (no cell is
    /// copied), so measures of a neighbourhood cost what the neighbourhood holds.
    pub fn crop(&self, min: TileIndex, max: TileIndex) -> OccupancyGrid {
        let mut tiles = TileStore::default();
        for y in min.y..=max.y {
            for x in min.x..=max.x {
                let t = TileIndex { x, y };
                if let Some(tile) = self.tiles.get(t) {
                    tiles.insert_shared(t, Arc::clone(tile));
                }
            }
        }
        OccupancyGrid {
            resolution: self.resolution,
            tiles,
        }
    }

    /// Cell side, metres.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The cell holding a world point (metres).
    #[inline]
    pub fn cell_from_world(&self, point_in_world: [f64; 2]) -> CellIndex {
        let inv = 1.0 / self.resolution;
        CellIndex {
            x: likelihood::floor_i32(point_in_world[0] * inv),
            y: likelihood::floor_i32(point_in_world[1] * inv),
        }
    }

    /// The centre of a cell in world coordinates (metres).
    #[inline]
    pub fn world_from_cell(&self, cell: CellIndex) -> [f64; 2] {
        [
            (cell.x as f64 + 0.5) * self.resolution,
            (cell.y as f64 + 0.5) * self.resolution,
        ]
    }

    /// Quantised log-odds of a cell (0 when never observed).
    #[inline]
    pub fn log_odds(&self, cell: CellIndex) -> LogOdds {
        self.tiles.cell(cell)
    }

    /// Occupancy probability of a cell (0.5 when never observed).
    #[inline]
    pub fn p_occupied(&self, cell: CellIndex) -> f32 {
        p_occupied(self.log_odds(cell))
    }

    /// Makes sure the tiles covering `rect` can be written without reallocation.
    pub fn reserve(&mut self, rect: CellRect) {
        let (a, _) = rect.min.split();
        let (b, _) = rect.max.split();
        self.tiles.reserve(a, b);
    }

    /// Fuses `delta` quanta of log-odds into a cell, clamped to `±clamp` quanta.
    /// This is eq. (3) of the paper in log-odds form (prior 0.5). Dropped if the
    /// grid's budget refuses the tile.
    ///
    /// A cell already at the clamp that the update would push further is not
    /// written at all: its tile stays shared with the grids it was copied from.
    #[inline]
    pub fn update_cell(&mut self, cell: CellIndex, delta: i16, clamp: i16) {
        let (t, _) = cell.split();
        self.tiles.reserve(t, t);
        self.update_reserved(cell, delta, clamp);
    }

    /// Like [`OccupancyGrid::update_cell`] for a cell already covered by
    /// [`OccupancyGrid::reserve`]: the hot path of scan insertion.
    #[inline]
    pub(crate) fn update_reserved(&mut self, cell: CellIndex, delta: i16, clamp: i16) {
        self.tiles.write(cell, |v| add_clamped(v, delta, clamp));
    }

    /// Sets a cell's log-odds directly (for loading maps and building tests). Like
    /// every write, it allocates the cell's tile if needed, even to store 0.
    /// Dropped if the grid's budget refuses the tile.
    pub fn set_log_odds(&mut self, cell: CellIndex, value: LogOdds) {
        let (t, _) = cell.split();
        self.tiles.reserve(t, t);
        self.tiles.write(cell, |_| value);
    }

    /// Every allocated tile with its lattice index.
    pub fn tiles(&self) -> impl Iterator<Item = (TileIndex, &Arc<Tile>)> + '_ {
        self.tiles.iter()
    }

    /// The tile at a lattice index, if allocated.
    pub fn tile(&self, index: TileIndex) -> Option<&Arc<Tile>> {
        self.tiles.get(index)
    }

    /// The lowest and highest tile index (inclusive) the grid has room for without
    /// growing, `None` while it has room for none (a new grid): every allocated tile
    /// lies between them. Constant time, unlike [`OccupancyGrid::tile_bounds`], and
    /// possibly wider (room is made by [`OccupancyGrid::reserve`] and by writes).
    pub fn tile_span(&self) -> Option<(TileIndex, TileIndex)> {
        self.tiles.slot_span()
    }

    /// Number of allocated tiles.
    pub fn allocated_tiles(&self) -> usize {
        self.tiles.allocated()
    }

    /// The rectangle of cells that were observed (log-odds ≠ 0), if any.
    pub fn known_bounds(&self) -> Option<CellRect> {
        known_bounds_of(self.tiles())
    }

    /// The rectangle covered by allocated tiles, if any (cheaper than
    /// [`OccupancyGrid::known_bounds`], and a superset of it).
    pub fn tile_bounds(&self) -> Option<CellRect> {
        self.tiles().fold(None, |acc, (t, _)| {
            let r = CellRect {
                min: CellIndex {
                    x: t.x * TILE_SIDE,
                    y: t.y * TILE_SIDE,
                },
                max: CellIndex {
                    x: t.x * TILE_SIDE + TILE_SIDE - 1,
                    y: t.y * TILE_SIDE + TILE_SIDE - 1,
                },
            };
            Some(acc.map_or(r, |q: CellRect| q.union(&r)))
        })
    }

    /// Bytes held by this grid's tiles (shared tiles counted in full).
    pub fn tile_bytes(&self) -> usize {
        self.allocated_tiles() * std::mem::size_of::<Tile>()
    }
}

/// The rectangle of the observed cells (log-odds ≠ 0) of `tiles`, if any.
pub fn known_bounds_of<'a>(
    tiles: impl IntoIterator<Item = (TileIndex, &'a Arc<Tile>)>,
) -> Option<CellRect> {
    let mut rect: Option<CellRect> = None;
    for (t, tile) in tiles {
        for (o, &v) in tile.cells().iter().enumerate() {
            if v != 0 {
                let c = t.cell(o);
                let r = CellRect { min: c, max: c };
                rect = Some(rect.map_or(r, |q| q.union(&r)));
            }
        }
    }
    rect
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_cell_round_trip() {
        let g = OccupancyGrid::new(0.1);
        for p in [[0.0, 0.0], [-0.05, 3.33], [12.34, -7.89]] {
            let c = g.cell_from_world(p);
            let w = g.world_from_cell(c);
            assert!((w[0] - p[0]).abs() <= 0.05 + 1e-12 && (w[1] - p[1]).abs() <= 0.05 + 1e-12);
            assert_eq!(g.cell_from_world(w), c);
        }
    }

    #[test]
    fn grows_in_every_direction() {
        let mut g = OccupancyGrid::new(0.05);
        for p in [[0.0, 0.0], [-100.0, 0.0], [0.0, -100.0], [100.0, 100.0]] {
            let c = g.cell_from_world(p);
            g.update_cell(c, 20, 100);
        }
        for p in [[0.0, 0.0], [-100.0, 0.0], [0.0, -100.0], [100.0, 100.0]] {
            assert_eq!(g.log_odds(g.cell_from_world(p)), 20);
        }
        assert_eq!(g.allocated_tiles(), 4);
    }

    #[test]
    fn updates_clamp() {
        let mut g = OccupancyGrid::new(0.05);
        let c = CellIndex { x: 3, y: 4 };
        for _ in 0..20 {
            g.update_cell(c, 17, 100);
        }
        assert_eq!(g.log_odds(c), 100);
        for _ in 0..40 {
            g.update_cell(c, -8, 100);
        }
        assert_eq!(g.log_odds(c), -100);
    }
}

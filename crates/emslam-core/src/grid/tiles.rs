//! Fixed-size tiles of cells held behind `Arc` and copied on write.
//!
//! The lattice of tiles is global: tile `(tx, ty)` covers cells
//! `[tx·64, tx·64+64) × [ty·64, ty·64+64)` in every grid, so the grids of
//! different particles line up cell for cell (the expected map relies on it), and a
//! particle that copies another's grid shares every tile until it writes to it.
//! Tiles that were never written are not allocated at all (they read as unknown).
//!
//! A tile also remembers its own information figures ([`TileSummary`]) once they have
//! been asked for, until its cells are next written. The particles of a filter share
//! most tiles, and a tile's figures do not depend on who holds it or with what weight,
//! so the expected-map measures read a tile that every particle shares in `O(1)`
//! instead of visiting its 4096 cells at every filter step. The cells are private so
//! that every write goes through [`Tile::set`] or [`Tile::cells_mut`], which forget
//! the figures.
//!
//! A store may be charged to a [`MemoryBudget`] ([`TileStore::with_budget`]): each
//! tile it allocates or copies, and its slot array, count against the budget, and
//! once the budget is spent the writes that would need more are dropped (see
//! [`super::budget`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, LazyLock, OnceLock};

use super::budget::{Charge, MemoryBudget, SLOT_BYTES};
use super::cells::LogOdds;

/// log2 of the tile side in cells.
pub const TILE_SHIFT: u32 = 6;
/// Side of a tile in cells.
pub const TILE_SIDE: i32 = 1 << TILE_SHIFT;
/// Cells in one tile.
pub const TILE_CELLS: usize = (TILE_SIDE * TILE_SIDE) as usize;
const TILE_MASK: i32 = TILE_SIDE - 1;

/// Integer coordinates of a cell on the global lattice (cell `(0, 0)` has its
/// lower-left corner at the world origin).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CellIndex {
    /// Column.
    pub x: i32,
    /// Row.
    pub y: i32,
}

/// Integer coordinates of a tile on the global tile lattice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TileIndex {
    /// Tile column.
    pub x: i32,
    /// Tile row.
    pub y: i32,
}

impl CellIndex {
    /// The tile holding this cell and the cell's offset inside that tile's array.
    #[inline]
    pub fn split(self) -> (TileIndex, usize) {
        (
            TileIndex {
                x: self.x >> TILE_SHIFT,
                y: self.y >> TILE_SHIFT,
            },
            (((self.y & TILE_MASK) << TILE_SHIFT) | (self.x & TILE_MASK)) as usize,
        )
    }
}

impl TileIndex {
    /// The cell at offset `offset` (row-major) of this tile.
    #[inline]
    pub fn cell(self, offset: usize) -> CellIndex {
        let o = offset as i32;
        CellIndex {
            x: (self.x << TILE_SHIFT) | (o & TILE_MASK),
            y: (self.y << TILE_SHIFT) | (o >> TILE_SHIFT),
        }
    }
}

/// Bits of information one unit of [`Tile::information_bits`]'s integer sum is
/// worth: 2⁻⁴⁸, so that a tile's 4096 cells sum below 2⁶⁰.
const INFORMATION_UNIT_BITS: f64 = 1.0 / (1u64 << 48) as f64;
/// "Not computed yet" for a tile's information sum (no sum reaches it).
const UNKNOWN_INFORMATION: u64 = u64::MAX;

/// The information `1 − H` of each cell value (index `value as u8`), in units of
/// [`INFORMATION_UNIT_BITS`], rounded to the nearest unit (an error of at most
/// 2⁻⁴⁹ bits per cell; exactly 0 for the unknown value).
static INFORMATION_FIXED: LazyLock<[u64; 256]> = LazyLock::new(|| {
    let h = crate::information::entropy_table_bits();
    std::array::from_fn(|v| ((1.0 - h[v]) / INFORMATION_UNIT_BITS).round() as u64)
});

/// The information figures of one tile's cells on their own, as
/// [`crate::information`] defines them (the same numbers, bit for bit, as
/// [`crate::information::grid_information`] sums for this tile).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TileSummary {
    /// `Σ H` over the tile's cells, bits (an unknown cell weighs 1 bit).
    pub entropy_bits: f64,
    /// `Σ (1 − H)` over the tile's observed cells, bits.
    pub information_bits: f64,
    /// Cells whose log-odds is not 0.
    pub observed_cells: u32,
}

/// A square block of `TILE_SIDE × TILE_SIDE` cells, row-major, with its
/// [`TileSummary`] once computed.
// Aligned to a cache line, so that each row of 64 cells is one line: the
// expected-map pass ([`crate::expected`]) loads and prefetches tiles row by row, and
// rows straddling two lines cost it 1.0–1.1 times the CPU (intel's and fr-clinic's
// first 1 000–1 500 updates). In declaration order (`repr(C)`), so the information
// sum that pass reads sits in the line just after the cells.
#[repr(C, align(64))]
pub struct Tile {
    cells: [LogOdds; TILE_CELLS],
    /// Valid for the current `cells`: emptied by every write ([`Tile::set`],
    /// [`Tile::cells_mut`]). A clone made by `Arc::make_mut` copies it, which is
    /// right until the clone's first write, and that write empties it.
    summary: OnceLock<TileSummary>,
    /// `Σ (1 − H)` over the cells in units of 2⁻⁴⁸ bits ([`INFORMATION_FIXED`]), or
    /// [`UNKNOWN_INFORMATION`] until first asked for. Kept by every [`Tile::set`]
    /// (an integer sum is exact, so it does not depend on the order of the writes);
    /// atomic so that a reader holding the tile shared can fill it in.
    information: AtomicU64,
    /// The budget this tile's memory is charged to, if any: never read, held for
    /// its `Drop`, which gives the bytes back.
    #[allow(dead_code)]
    charge: Option<Charge>,
}

impl Clone for Tile {
    /// A copy holds the same cells, so it keeps the summary and the information
    /// sum; it is a new allocation, so it is charged to the budget too.
    fn clone(&self) -> Self {
        self.copy_charged(self.charge.clone())
    }
}

impl Tile {
    /// A tile of unknown cells.
    pub fn unknown() -> Self {
        Self::from_cells([0; TILE_CELLS])
    }

    /// A tile holding `cells`, row-major (`offset = row · TILE_SIDE + column`).
    pub fn from_cells(cells: [LogOdds; TILE_CELLS]) -> Self {
        Tile {
            cells,
            summary: OnceLock::new(),
            information: AtomicU64::new(UNKNOWN_INFORMATION),
            charge: None,
        }
    }

    /// A copy of this tile's cells, summary and information sum, holding `charge`.
    fn copy_charged(&self, charge: Option<Charge>) -> Tile {
        Tile {
            cells: self.cells,
            summary: self.summary.clone(),
            information: AtomicU64::new(self.information.load(Ordering::Relaxed)),
            charge,
        }
    }

    /// The cells, row-major (`offset = row · TILE_SIDE + column`).
    #[inline]
    pub fn cells(&self) -> &[LogOdds; TILE_CELLS] {
        &self.cells
    }

    /// Writes one cell (`offset` row-major), forgetting the tile's [`TileSummary`]
    /// and keeping its information sum.
    #[inline]
    pub fn set(&mut self, offset: usize, value: LogOdds) {
        self.summary.take();
        let information = self.information.get_mut();
        if *information != UNKNOWN_INFORMATION {
            let fixed = &*INFORMATION_FIXED;
            *information = information
                .wrapping_sub(fixed[self.cells[offset] as u8 as usize])
                .wrapping_add(fixed[value as u8 as usize]);
        }
        self.cells[offset] = value;
    }

    /// The cells for writing. Forgets the tile's [`TileSummary`] and its
    /// information sum, since any cell may change ([`Tile::set`] keeps the sum).
    #[inline]
    pub fn cells_mut(&mut self) -> &mut [LogOdds; TILE_CELLS] {
        self.summary.take();
        *self.information.get_mut() = UNKNOWN_INFORMATION;
        &mut self.cells
    }

    /// `Σ (1 − H)` over the tile's cells, bits (the `information_bits` of its
    /// [`TileSummary`], to within 2⁻⁴⁹ bits per cell): kept up to date by every
    /// [`Tile::set`], so that reading it costs nothing after the first time (one
    /// pass over the cells). The expected map weighs the particles' own map
    /// information with it.
    #[inline]
    pub fn information_bits(&self) -> f64 {
        let mut fixed = self.information.load(Ordering::Relaxed);
        if fixed == UNKNOWN_INFORMATION {
            let table = &*INFORMATION_FIXED;
            fixed = self.cells.iter().map(|&v| table[v as u8 as usize]).sum();
            self.information.store(fixed, Ordering::Relaxed);
        }
        fixed as f64 * INFORMATION_UNIT_BITS
    }

    /// What [`Tile::information_bits`] reads, to ask for it ahead of time.
    #[inline]
    pub(crate) fn information_sum(&self) -> &AtomicU64 {
        &self.information
    }

    /// The tile's information figures, computed on the first call after a write
    /// (one pass over the cells) and remembered until the next write. Safe to call
    /// from several threads at once: one computes, the others wait for it.
    #[inline]
    pub fn summary(&self) -> &TileSummary {
        self.summary
            .get_or_init(|| crate::information::summarize_cells(&self.cells))
    }

    /// Whether the [`TileSummary`] is currently remembered (for tests of the
    /// invalidation).
    pub fn has_summary(&self) -> bool {
        self.summary.get().is_some()
    }
}

/// Tiles are equal when their cells are; whether the summary has been computed yet
/// does not matter.
impl PartialEq for Tile {
    fn eq(&self, other: &Self) -> bool {
        self.cells == other.cells
    }
}

impl Eq for Tile {}

impl std::fmt::Debug for Tile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let known = self.cells.iter().filter(|&&c| c != 0).count();
        write!(f, "Tile {{ known cells: {known} }}")
    }
}

/// A growable rectangle of tile slots; empty slots are unknown tiles.
#[derive(Debug, Default)]
pub struct TileStore {
    origin: TileIndex,
    width: i32,
    height: i32,
    slots: Vec<Option<Arc<Tile>>>,
    budget: Option<Arc<MemoryBudget>>,
}

impl Clone for TileStore {
    /// Shares every tile; the copied slot array is charged to the budget.
    fn clone(&self) -> Self {
        if let Some(b) = &self.budget {
            b.force_charge(self.slots.len() * SLOT_BYTES);
        }
        TileStore {
            origin: self.origin,
            width: self.width,
            height: self.height,
            slots: self.slots.clone(),
            budget: self.budget.clone(),
        }
    }
}

impl Drop for TileStore {
    fn drop(&mut self) {
        if let Some(b) = &self.budget {
            b.release(self.slots.len() * SLOT_BYTES);
        }
    }
}

impl TileStore {
    /// An empty store whose tiles and slots are charged to `budget`.
    pub fn with_budget(budget: Arc<MemoryBudget>) -> Self {
        TileStore {
            origin: TileIndex::default(),
            width: 0,
            height: 0,
            slots: Vec::new(),
            budget: Some(budget),
        }
    }

    /// The budget this store is charged to, if any.
    pub fn budget(&self) -> Option<&Arc<MemoryBudget>> {
        self.budget.as_ref()
    }

    #[inline]
    fn slot_of(&self, t: TileIndex) -> Option<usize> {
        let dx = t.x.wrapping_sub(self.origin.x);
        let dy = t.y.wrapping_sub(self.origin.y);
        if (dx as u32) < self.width as u32 && (dy as u32) < self.height as u32 {
            Some((dy * self.width + dx) as usize)
        } else {
            None
        }
    }

    /// The tile at `t`, if it was ever written.
    #[inline]
    pub fn get(&self, t: TileIndex) -> Option<&Arc<Tile>> {
        self.slot_of(t).and_then(|s| self.slots[s].as_ref())
    }

    /// Puts a tile shared with another store at `t` (no copy: the `Arc` is shared).
    /// Nothing is stored if the budget refuses the slots.
    pub fn insert_shared(&mut self, t: TileIndex, tile: Arc<Tile>) {
        self.reserve(t, t);
        if let Some(slot) = self.slot_of(t) {
            self.slots[slot] = Some(tile);
        }
    }

    /// Value of one cell (0 = unknown).
    #[inline]
    pub fn cell(&self, c: CellIndex) -> LogOdds {
        let (t, o) = c.split();
        match self.get(t) {
            Some(tile) => tile.cells()[o],
            None => 0,
        }
    }

    /// Grows the slot rectangle so that it covers tiles `min..=max`.
    /// Grows by at least half again in each direction it extends, so a robot that
    /// explores steadily pays for O(log n) reallocations of the (small) slot array.
    /// A store whose budget refuses the larger array stays as it is (and later
    /// writes outside it are dropped).
    pub fn reserve(&mut self, min: TileIndex, max: TileIndex) {
        if self.width > 0 && self.slot_of(min).is_some() && self.slot_of(max).is_some() {
            return;
        }
        let (mut x0, mut y0, mut x1, mut y1) = if self.width == 0 {
            (min.x, min.y, max.x + 1, max.y + 1)
        } else {
            (
                self.origin.x.min(min.x),
                self.origin.y.min(min.y),
                (self.origin.x + self.width).max(max.x + 1),
                (self.origin.y + self.height).max(max.y + 1),
            )
        };
        if self.width > 0 {
            let grow_x = (self.width / 2).max(2);
            let grow_y = (self.height / 2).max(2);
            if x0 < self.origin.x {
                x0 = x0.min(self.origin.x - grow_x);
            }
            if y0 < self.origin.y {
                y0 = y0.min(self.origin.y - grow_y);
            }
            if x1 > self.origin.x + self.width {
                x1 = x1.max(self.origin.x + self.width + grow_x);
            }
            if y1 > self.origin.y + self.height {
                y1 = y1.max(self.origin.y + self.height + grow_y);
            }
        }
        let (w, h) = (x1 - x0, y1 - y0);
        let len = w as usize * h as usize;
        if let Some(b) = &self.budget {
            if !b.try_charge(len * SLOT_BYTES) {
                return;
            }
            b.release(self.slots.len() * SLOT_BYTES);
        }
        let mut slots = vec![None; len];
        for ty in 0..self.height {
            for tx in 0..self.width {
                let old = (ty * self.width + tx) as usize;
                let new = ((ty + self.origin.y - y0) * w + (tx + self.origin.x - x0)) as usize;
                slots[new] = self.slots[old].take();
            }
        }
        self.origin = TileIndex { x: x0, y: y0 };
        self.width = w;
        self.height = h;
        self.slots = slots;
    }

    /// The tile at `t` for writing: allocated if unknown, copied if shared;
    /// `None` when `t` is outside the reserved rectangle ([`TileStore::reserve`]) or
    /// the budget refuses the new tile.
    #[inline]
    pub fn get_mut(&mut self, t: TileIndex) -> Option<&mut Tile> {
        let s = self.slot_of(t)?;
        // We hold `&mut self` and never make `Weak`s, so a count of 1 cannot grow
        // under us: the tile is ours to write.
        if !matches!(&self.slots[s], Some(tile) if Arc::strong_count(tile) == 1) {
            self.own_slot(s)?;
        }
        self.slots[s].as_mut().map(Arc::make_mut)
    }

    /// Puts a tile of our own in slot `s`: a copy of the shared one, or a new
    /// unknown tile; `None` if the budget refuses it.
    #[cold]
    fn own_slot(&mut self, s: usize) -> Option<()> {
        let charge = match &self.budget {
            Some(b) => Some(Charge::tile(b)?),
            None => None,
        };
        let tile = match &self.slots[s] {
            Some(shared) => shared.copy_charged(charge),
            None => Tile {
                charge,
                ..Tile::unknown()
            },
        };
        self.slots[s] = Some(Arc::new(tile));
        Some(())
    }

    /// Writes one cell unless it already holds `value`, so that rewriting a cell
    /// with what it holds (a free cell at the clamp seen free again: most cells of a
    /// scan) neither copies a shared tile nor forgets what readers know of it. A cell
    /// of a tile that was never allocated is always written, which allocates it.
    /// The slot rectangle must cover the cell's tile ([`TileStore::reserve`]).
    #[inline]
    pub fn write(&mut self, c: CellIndex, value: impl FnOnce(LogOdds) -> LogOdds) {
        let (t, o) = c.split();
        if let Some(tile) = self.get(t) {
            let old = tile.cells()[o];
            let new = value(old);
            if new == old {
                return;
            }
            if let Some(tile) = self.get_mut(t) {
                tile.set(o, new);
            }
        } else if let Some(tile) = self.get_mut(t) {
            tile.set(o, value(0));
        }
    }

    /// Writes `value(old)` into the cells `offsets` of tile `t`, one after the other:
    /// the same as a [`TileStore::write`] per cell, in order, but the tile is looked
    /// up (and copied, if shared) once for the run rather than once per cell. A ray
    /// crosses a tile in a run of up to 64 cells, and each separate write re-reads
    /// the slot and the tile's reference count (an atomic exchange), which sit on
    /// other cache lines than the cell. As with `write`, a run that changes no cell of an
    /// allocated tile leaves it alone (no copy), and a tile that was never allocated
    /// is allocated. The slot rectangle must cover `t` ([`TileStore::reserve`]).
    #[inline]
    pub fn write_run(&mut self, t: TileIndex, offsets: &[u16], value: impl Fn(LogOdds) -> LogOdds) {
        if offsets.is_empty() {
            // No write: an unallocated tile stays unallocated.
            return;
        }
        let first_change = match self.get(t) {
            Some(tile) => {
                let cells = tile.cells();
                match offsets.iter().position(|&o| {
                    let old = cells[o as usize];
                    value(old) != old
                }) {
                    Some(i) => i,
                    None => return,
                }
            }
            None => 0,
        };
        match self.get_mut(t) {
            Some(tile) => {
                for &o in &offsets[first_change..] {
                    let o = o as usize;
                    let new = value(tile.cells[o]);
                    if new != tile.cells[o] {
                        tile.set(o, new);
                    }
                }
            }
            // The budget refused the tile: cell by cell, as `write` would (memory
            // freed meanwhile by another store lets a later cell through).
            None => {
                for &o in &offsets[first_change..] {
                    self.write(t.cell(usize::from(o)), &value);
                }
            }
        }
    }

    /// Every allocated tile with its index, in row-major slot order.
    pub fn iter(&self) -> impl Iterator<Item = (TileIndex, &Arc<Tile>)> + '_ {
        self.slots.iter().enumerate().filter_map(move |(s, t)| {
            t.as_ref().map(|t| {
                let s = s as i32;
                (
                    TileIndex {
                        x: self.origin.x + s % self.width,
                        y: self.origin.y + s / self.width,
                    },
                    t,
                )
            })
        })
    }

    /// The first and last tile index (inclusive, row-major) this store has slots
    /// for, `None` if it has none: every allocated tile lies between them, and
    /// the answer costs nothing (it may be wider than the allocated tiles' bounds).
    pub fn slot_span(&self) -> Option<(TileIndex, TileIndex)> {
        (self.width > 0 && self.height > 0).then(|| {
            let last = TileIndex {
                x: self.origin.x + self.width - 1,
                y: self.origin.y + self.height - 1,
            };
            (self.origin, last)
        })
    }

    /// Number of allocated tiles.
    pub fn allocated(&self) -> usize {
        self.slots.iter().filter(|t| t.is_some()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tile_keeps_its_information_through_writes_copies_and_bulk_edits() {
        let close = |t: &Tile| {
            let (kept, summed) = (t.information_bits(), t.summary().information_bits);
            assert!(
                (kept - summed).abs() <= 1e-12 * summed.max(1.0),
                "{kept} vs {summed}"
            );
        };
        let mut tile = Tile::unknown();
        assert_eq!(tile.information_bits(), 0.0);
        // Asked once, then kept by every write: values in and out of the clamp,
        // rewrites of the same cell, back to unknown.
        for i in 0..20_000usize {
            let offset = (i * 7919) % TILE_CELLS;
            let value = ((i * 37) % 255) as i32 - 127;
            tile.set(offset, if i % 11 == 0 { 0 } else { value as LogOdds });
            if i % 1000 == 0 {
                close(&tile);
            }
        }
        close(&tile);
        // A copy keeps the sum and both follow their own writes.
        let mut copy = tile.clone();
        copy.set(5, 100);
        tile.set(5, -100);
        close(&copy);
        close(&tile);
        // A bulk edit forgets it; the next read sums the cells again.
        tile.cells_mut().fill(-127);
        close(&tile);
        let fresh = Tile::from_cells(*tile.cells());
        assert_eq!(
            fresh.information_bits().to_bits(),
            tile.information_bits().to_bits()
        );
    }

    #[test]
    fn split_and_rebuild_cells_including_negative() {
        for (x, y) in [(0, 0), (63, 63), (64, 0), (-1, -1), (-64, -65), (1000, -3)] {
            let c = CellIndex { x, y };
            let (t, o) = c.split();
            assert_eq!(t.cell(o), c);
        }
    }

    #[test]
    fn reserve_keeps_tiles_in_place() {
        let mut s = TileStore::default();
        let a = TileIndex { x: 0, y: 0 };
        s.reserve(a, a);
        s.get_mut(a).unwrap().set(5, 7);
        let far = TileIndex { x: -10, y: 12 };
        s.reserve(far, far);
        s.get_mut(far).unwrap().set(0, -3);
        assert_eq!(s.get(a).map(|t| t.cells()[5]), Some(7));
        assert_eq!(s.get(far).map(|t| t.cells()[0]), Some(-3));
        assert_eq!(s.allocated(), 2);
        let seen: Vec<_> = s.iter().map(|(t, _)| t).collect();
        assert!(seen.contains(&a) && seen.contains(&far));
    }

    #[test]
    fn writes_copy_shared_tiles_only() {
        let mut a = TileStore::default();
        let t0 = TileIndex { x: 0, y: 0 };
        let t1 = TileIndex { x: 1, y: 0 };
        a.reserve(t0, t1);
        a.get_mut(t0).unwrap().set(0, 1);
        a.get_mut(t1).unwrap().set(0, 1);
        let mut b = a.clone();
        b.get_mut(t1).unwrap().set(0, 9);
        assert!(Arc::ptr_eq(a.get(t0).unwrap(), b.get(t0).unwrap()));
        assert!(!Arc::ptr_eq(a.get(t1).unwrap(), b.get(t1).unwrap()));
        assert_eq!(a.get(t1).unwrap().cells()[0], 1);
    }

    proptest::proptest! {
        /// A run written at once leaves every store as the same writes one cell at
        /// a time do: same cells and information sums, a shared tile copied only if
        /// the run changes one of its cells, a never-allocated tile allocated.
        #[test]
        fn a_run_is_its_cells_written_in_turn(
            base in proptest::collection::vec((0..TILE_CELLS, -100..100i8), 0..200),
            run in proptest::collection::vec(0..TILE_CELLS as u16, 0..100),
            delta in -20..20i16,
            allocated in proptest::bool::ANY,
        ) {
            let t = TileIndex { x: -1, y: 2 };
            let mut shared = TileStore::default();
            shared.reserve(t, t);
            if allocated {
                let tile = shared.get_mut(t).unwrap();
                for &(o, v) in &base {
                    tile.set(o, v);
                }
            }
            let update = |v: LogOdds| crate::grid::cells::add_clamped(v, delta, 100);
            let (mut by_cell, mut by_run) = (shared.clone(), shared.clone());
            for &o in &run {
                by_cell.write(t.cell(usize::from(o)), update);
            }
            by_run.write_run(t, &run, update);
            let (a, b) = (by_cell.get(t), by_run.get(t));
            proptest::prop_assert_eq!(a.map(|t| *t.cells()), b.map(|t| *t.cells()));
            proptest::prop_assert_eq!(
                a.map(|t| t.information_bits().to_bits()),
                b.map(|t| t.information_bits().to_bits())
            );
            let copied = |s: &TileStore| match (s.get(t), shared.get(t)) {
                (Some(x), Some(y)) => !Arc::ptr_eq(x, y),
                (x, y) => x.is_some() != y.is_some(),
            };
            proptest::prop_assert_eq!(copied(&by_cell), copied(&by_run));
        }
    }

    #[test]
    fn a_budget_counts_distinct_tiles_and_refuses_past_its_limit() {
        use crate::grid::budget::TILE_BYTES;
        let budget = Arc::new(MemoryBudget::new(1 << 20));
        let (t0, t1) = (TileIndex { x: 0, y: 0 }, TileIndex { x: 1, y: 0 });
        let mut a = TileStore::with_budget(budget.clone());
        a.reserve(t0, t1);
        let slots = budget.used_bytes();
        a.get_mut(t0).unwrap().cells_mut()[0] = 1;
        a.get_mut(t1).unwrap().cells_mut()[0] = 1;
        assert_eq!(budget.used_bytes(), slots + 2 * TILE_BYTES);
        let mut b = a.clone();
        assert_eq!(
            budget.used_bytes(),
            2 * slots + 2 * TILE_BYTES,
            "tiles shared"
        );
        b.get_mut(t1).unwrap().cells_mut()[0] = 9;
        assert_eq!(budget.used_bytes(), 2 * slots + 3 * TILE_BYTES, "one copy");
        drop(a);
        assert_eq!(budget.used_bytes(), slots + 2 * TILE_BYTES);
        drop(b);
        assert_eq!(budget.used_bytes(), 0);
        assert!(!budget.exceeded());

        let small = Arc::new(MemoryBudget::new(slots + TILE_BYTES));
        let mut c = TileStore::with_budget(small.clone());
        c.reserve(t0, t1);
        assert!(c.get_mut(t0).is_some());
        assert!(c.get_mut(t1).is_none(), "the second tile does not fit");
        assert!(small.exceeded());
        assert!(c.get(t1).is_none());
        // Writes to the tile it owns still go through.
        c.get_mut(t0).unwrap().cells_mut()[3] = 5;
        assert_eq!(c.cell(CellIndex { x: 3, y: 0 }), 5);
    }
}

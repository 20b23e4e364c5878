//! A memory budget for map storage, shared by every grid of a run.
//!
//! The particles of a filter share tiles copy-on-write, so the memory of a run is
//! not particles × map size but the number of *distinct* tiles alive, which no
//! single grid can see. A [`MemoryBudget`] is that count, kept in bytes by the
//! tiles themselves: a tile charges the budget when it is allocated or copied and
//! gives the bytes back when its last holder drops it; a grid's array of tile slots
//! is charged the same way. Nothing is counted on the hot path of a write to a tile
//! the grid already owns; only allocations touch the shared counter.
//!
//! When an allocation would pass the limit it is refused: the write that needed
//! the new tile is dropped, the grid stays consistent (just incomplete), and the
//! budget remembers that it was exceeded ([`MemoryBudget::exceeded`]). A run checks
//! that after each step and stops with the figures ([`BudgetExceeded`]) instead of
//! letting the allocator abort the process later. This crate does no I/O: saying
//! what went wrong is the caller's job.
//!
//! Grids made with [`crate::OccupancyGrid::new`] have no budget and count nothing.

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use super::tiles::Tile;

/// Bytes one allocated tile costs, with the `Arc`'s two counters before it (padded to
/// the tile's alignment, as the `Arc` lays them out).
pub const TILE_BYTES: usize = (2 * std::mem::size_of::<usize>())
    .next_multiple_of(std::mem::align_of::<Tile>())
    + std::mem::size_of::<Tile>();

/// Bytes one slot of a grid's tile array costs (an `Option<Arc<Tile>>`).
pub const SLOT_BYTES: usize = std::mem::size_of::<Option<Arc<Tile>>>();

/// A limit on the bytes that grids sharing it may hold in tiles and tile slots.
///
/// # Example
/// ```
/// use std::sync::Arc;
/// use emslam_core::OccupancyGrid;
/// use emslam_core::grid::budget::{MemoryBudget, TILE_BYTES};
/// use emslam_core::grid::tiles::CellIndex;
/// let budget = Arc::new(MemoryBudget::new(3 * TILE_BYTES));
/// let mut grid = OccupancyGrid::with_budget(0.05, budget.clone());
/// grid.set_log_odds(CellIndex { x: 0, y: 0 }, 40);
/// let copy = grid.clone(); // shares the tile: nothing new is charged
/// assert!(budget.used_bytes() < 2 * TILE_BYTES);
/// // Tiles far apart need a bigger slot array and more tiles than the budget holds.
/// for x in 0..10 {
///     grid.set_log_odds(CellIndex { x: 64 * x, y: 0 }, 40);
/// }
/// assert!(budget.exceeded());
/// assert_eq!(copy.log_odds(CellIndex { x: 0, y: 0 }), 40);
/// ```
#[derive(Debug)]
pub struct MemoryBudget {
    limit: usize,
    used: AtomicUsize,
    peak: AtomicUsize,
    exceeded: AtomicBool,
    refused: AtomicUsize,
}

/// What a budget looked like when it was found exceeded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BudgetExceeded {
    /// The limit, bytes.
    pub limit_bytes: usize,
    /// Bytes held when the figures were taken.
    pub used_bytes: usize,
    /// Most bytes ever held at once.
    pub peak_bytes: usize,
    /// Allocations refused so far.
    pub refused_allocations: usize,
}

impl fmt::Display for BudgetExceeded {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mib = |b: usize| b as f64 / (1024.0 * 1024.0);
        write!(
            f,
            "the maps need more than their memory budget of {:.1} MiB ({:.1} MiB in use, {} tile allocations refused)",
            mib(self.limit_bytes),
            mib(self.peak_bytes.max(self.used_bytes)),
            self.refused_allocations
        )
    }
}

impl std::error::Error for BudgetExceeded {}

impl MemoryBudget {
    /// A budget of `limit_bytes`.
    pub fn new(limit_bytes: usize) -> Self {
        MemoryBudget {
            limit: limit_bytes,
            used: AtomicUsize::new(0),
            peak: AtomicUsize::new(0),
            exceeded: AtomicBool::new(false),
            refused: AtomicUsize::new(0),
        }
    }

    /// The limit, bytes.
    pub fn limit_bytes(&self) -> usize {
        self.limit
    }

    /// Bytes held now by the tiles and slot arrays charged to this budget.
    pub fn used_bytes(&self) -> usize {
        self.used.load(Ordering::Relaxed)
    }

    /// Most bytes held at once so far.
    pub fn peak_bytes(&self) -> usize {
        self.peak.load(Ordering::Relaxed)
    }

    /// Whether an allocation was refused (or a copy went past the limit).
    #[inline]
    pub fn exceeded(&self) -> bool {
        self.exceeded.load(Ordering::Relaxed)
    }

    /// `Err` with the figures once the budget was exceeded.
    pub fn check(&self) -> Result<(), BudgetExceeded> {
        if self.exceeded() {
            Err(BudgetExceeded {
                limit_bytes: self.limit,
                used_bytes: self.used_bytes(),
                peak_bytes: self.peak_bytes(),
                refused_allocations: self.refused.load(Ordering::Relaxed),
            })
        } else {
            Ok(())
        }
    }

    /// Charges `bytes` if they fit under the limit; otherwise charges nothing,
    /// marks the budget exceeded and returns `false`.
    pub(crate) fn try_charge(&self, bytes: usize) -> bool {
        let before = self.used.fetch_add(bytes, Ordering::Relaxed);
        let after = before.saturating_add(bytes);
        if after > self.limit {
            self.used.fetch_sub(bytes, Ordering::Relaxed);
            self.exceeded.store(true, Ordering::Relaxed);
            self.refused.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        self.peak.fetch_max(after, Ordering::Relaxed);
        true
    }

    /// Charges `bytes` that are already allocated (a clone cannot be refused);
    /// past the limit the budget is marked exceeded.
    pub(crate) fn force_charge(&self, bytes: usize) {
        let after = self
            .used
            .fetch_add(bytes, Ordering::Relaxed)
            .saturating_add(bytes);
        self.peak.fetch_max(after, Ordering::Relaxed);
        if after > self.limit {
            self.exceeded.store(true, Ordering::Relaxed);
        }
    }

    /// Gives back `bytes` charged earlier.
    pub(crate) fn release(&self, bytes: usize) {
        self.used.fetch_sub(bytes, Ordering::Relaxed);
    }
}

/// A tile's claim on a budget: charged when made, released when dropped, so a
/// tile shared by many grids is counted once.
#[derive(Debug)]
pub(crate) struct Charge(Arc<MemoryBudget>);

impl Charge {
    /// Charges one tile, or `None` when the budget is spent.
    pub(crate) fn tile(budget: &Arc<MemoryBudget>) -> Option<Charge> {
        budget
            .try_charge(TILE_BYTES)
            .then(|| Charge(Arc::clone(budget)))
    }
}

impl Clone for Charge {
    /// A clone of a tile is a new allocation: it is charged too.
    fn clone(&self) -> Self {
        self.0.force_charge(TILE_BYTES);
        Charge(Arc::clone(&self.0))
    }
}

impl Drop for Charge {
    fn drop(&mut self) {
        self.0.release(TILE_BYTES);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tile_costs_its_arc_allocation_and_each_row_is_a_cache_line() {
        // An `Arc` allocates its two counters and the value as one `repr(C)` block.
        let (block, _) = std::alloc::Layout::new::<[usize; 2]>()
            .extend(std::alloc::Layout::new::<Tile>())
            .unwrap();
        assert_eq!(TILE_BYTES, block.pad_to_align().size());
        let tile = Arc::new(Tile::from_cells([0; crate::grid::tiles::TILE_CELLS]));
        assert_eq!(tile.cells().as_ptr() as usize % 64, 0);
        // The information sum the expected-map pass asks for sits in the next line.
        let offset =
            std::ptr::from_ref(tile.information_sum()) as usize - tile.cells().as_ptr() as usize;
        assert_eq!(offset / 64, crate::grid::tiles::TILE_CELLS / 64);
    }

    #[test]
    fn charges_are_refused_past_the_limit_and_given_back() {
        let b = MemoryBudget::new(100);
        assert!(b.try_charge(60));
        assert!(!b.try_charge(50));
        assert!(b.exceeded());
        assert_eq!(b.used_bytes(), 60);
        b.release(60);
        assert_eq!((b.used_bytes(), b.peak_bytes()), (0, 60));
        let e = b.check().unwrap_err();
        assert_eq!((e.limit_bytes, e.refused_allocations), (100, 1));
        assert!(e.to_string().contains("memory budget"), "{e}");
    }
}

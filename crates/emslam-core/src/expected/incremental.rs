//! The expected map's measures kept from one filter step to the next
//! ([`ExpectedMapCache`]), so that what did not change since the last step is not
//! read again.
//!
//! **Where the work is.** Every particle weight changes at every filter step, so
//! every expected-map cell where the particles disagree must be re-weighed at every
//! step: that work follows the disagreement and cannot be skipped. What can be
//! skipped is reading tiles that did not change. A tile index is measured in one of
//! three ways:
//!
//! * held through one tile by every particle: from that tile's remembered
//!   [`Tile::summary`], no cell read;
//! * held through several tiles that particles *write* (within their sensor's range,
//!   at every step): by the stateless kernel of [`super::expected_map_summary`],
//!   which streams through every distinct tile; state kept for such an index would
//!   have to be re-filed at every step, and weighing it costs more than streaming;
//! * held through several tiles that nobody wrote since the last step (the robot
//!   has left; the lineages that disagree there are still alive): from *block state*
//!   kept between steps, re-weighed without reading a tile, as long as that is
//!   cheaper than streaming (a cost model counts both).
//!
//! **Block state.** For each of an index's 64 blocks of 8 × 8 cells, the distinct
//! *contents* its tiles hold there (64 cell values each, found equal by value), each
//! filed under an id that the cache also stores in the tile ([`Tile::set_block_id`]).
//! A write to a cell marks its block's id [`DIRTY`], and a tile copied on write keeps
//! the ids of the blocks it copied, so a block whose clean id the cache knows is that
//! content, unread. Each block also keeps a *reference* (per cell, the value most of
//! its contents hold) and, per content, the mask of the cells where it differs from
//! it, so that with the contents' weights `W_j` (summed over the tiles holding them)
//! `EM(c) = 0.5 + W·(p(r_c) − 0.5) + Σ_j W_j (p(v_j(c)) − p(r_c))`, `W = Σ_j W_j`,
//! the sum running over the cells where content `j` differs from the reference.
//! Whether an index's tiles were written since the last step is seen from a mark
//! stored in each tile ([`Tile::set_mark`]), which any write makes dirty.
//!
//! **Exactness.** The figures are those of [`super::expected_map_summary`] to
//! rounding: the cells' probabilities are rounded to `f32` as there, and only the
//! order of the additions and the logarithm differ (the latter within
//! [`crate::entropy::ENTROPY_ERROR_BOUND_BITS`] per cell). The tests compare both with
//! [`super::expected_map_dense`], on random histories and on real logs, to 10⁻⁹
//! relative (the differences found are near 10⁻¹⁴). Which way an index is measured,
//! and which reference a block keeps, depend on the steps the cache has seen, so two
//! caches fed different steps may differ in the last bits of a figure; a cache fed
//! the same steps gives the same bits whatever the number of threads (every index is
//! summed by one task, the indices are combined in lattice order, and ids never
//! decide an order).
//!
//! **Sharing tiles between caches.** A tile keeps one id per block and one mark, so
//! two caches fed grids that share tiles overwrite each other's: both stay exact,
//! but each reads what the other filed. Give each particle set its own cache, and
//! measure other grids with the stateless functions (which leave ids and marks
//! alone).

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use super::{
    CENTRED_P, ExpectedMapError, ExpectedMapStats, ExpectedMapSummary, INFORMATION_BITS, Scratch,
    TileJob, check_inputs, expected_tile, tile_jobs,
};
use crate::OccupancyGrid;
use crate::entropy::entropy_sum_bits;
use crate::grid::cells::p_occupied_table;
use crate::grid::tiles::{BLOCK_CELLS, BLOCKS, DIRTY, TILE_CELLS, Tile, TileIndex, block_offsets};
use crate::information::{CellSums, OBSERVED_TOLERANCE, entropy_table_bits};

/// Low bits of a content id: its number in its block (see [`Block`]), so that an id
/// is found in two look-ups; the bits above come from [`NEXT_ID`], so no id is ever
/// handed out twice (2⁴⁷ registrations: years of filter steps), and the top bit is
/// the tiles' [`DIRTY`].
const NUMBER_BITS: u32 = 16;
const NUMBER_MASK: u64 = (1 << NUMBER_BITS) - 1;
/// "No position": a free number.
const FREE: u16 = u16::MAX;
/// Indices held through more distinct tiles than this are measured without state,
/// so that a block never needs more numbers than a `u16` holds (it holds at most
/// the contents of two steps).
const MAX_GROUPS: usize = (FREE as usize) / 2 - 1;
/// Steps an index must stay held through one tile by every particle before its
/// block state is dropped (it is then measured from the tile's summary).
const SETTLE_STEPS: u32 = 16;
/// Calls in a row an index must be left unwritten before it keeps block state: an
/// index at the edge of the sensor's range, written every other step, would
/// otherwise build state only to drop it.
const QUIET_STEPS: u32 = 4;
/// Calls an index whose block state cost more than the stateless kernel waits
/// before trying again.
const RETRY_AFTER: u32 = 32;
/// Ids a task takes from [`NEXT_ID`] at a time.
const ID_BATCH: u64 = 1 << 10;

/// Process-wide source of content ids (0 is never handed out: it means "unknown").
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// Ids reserved by one task, handed out without touching [`NEXT_ID`] each time.
#[derive(Default)]
struct Ids {
    next: u64,
    end: u64,
}

impl Ids {
    fn take(&mut self, number: u16) -> u64 {
        if self.next == self.end {
            self.next = NEXT_ID.fetch_add(ID_BATCH, Ordering::Relaxed);
            self.end = self.next + ID_BATCH;
        }
        let id = (self.next << NUMBER_BITS) | u64::from(number);
        self.next += 1;
        id & !DIRTY
    }
}

/// Bits of the cells where `a` and `b` differ.
#[inline]
fn difference_mask(a: &[i8; BLOCK_CELLS], b: &[i8; BLOCK_CELLS]) -> u64 {
    a.iter()
        .zip(b)
        .enumerate()
        .fold(0u64, |m, (i, (x, y))| m | (u64::from(x != y) << i))
}

fn hash_cells(cells: &[i8; BLOCK_CELLS]) -> u64 {
    let (words, _) = cells.as_chunks::<8>();
    words.iter().fold(0x9E37_79B9_7F4A_7C15u64, |h, w| {
        (h ^ u64::from_le_bytes(w.map(|b| b as u8)))
            .wrapping_mul(0x0100_0000_01B3)
            .rotate_left(23)
    })
}

/// One distinct set of 64 cell values found in a block; what every step reads
/// comes first.
struct Content {
    id: u64,
    /// The summed weight of the tiles holding it at step `seen`.
    weight: f64,
    /// `Σ (1 − H)` (table) over the observed cells, bits: this block's share of the
    /// information of any particle map holding it.
    information_bits: f64,
    /// Cells where `cells` differs from the block's reference.
    mask: u64,
    seen: u32,
    /// Its number in the block (see [`Block`]).
    number: u16,
    observed: u16,
    /// `Σ H` (table) over the 64 cells, bits.
    entropy_bits: f64,
    /// A hash of `cells`, to find equal contents without comparing them all.
    hash: u64,
    cells: [i8; BLOCK_CELLS],
}

/// One block of one tile index: its distinct contents, side by side, and its
/// reference.
///
/// Each content is stored with the mask of the cells where it differs from the
/// block's *reference* (per cell, the value most contents held when it was last
/// chosen), so the expected map of a cell is
/// `W q(r) + Σ_j W_j (q(v_j) − q(r))` over the contents that differ there, with
/// `q(v) = p(v) − 0.5` and `W` the total weight: the work follows the disagreement.
/// The contents are kept contiguous (a removed one is replaced by the last), so a
/// step reads each block's state front to back; an id names a content by a number
/// that does not move with it, and `position[number]` says where it is.
struct Block {
    reference: [i8; BLOCK_CELLS],
    contents: Vec<Content>,
    position: Vec<u16>,
    free_numbers: Vec<u16>,
    /// Cells differing from the reference, summed over the contents, and the
    /// number of contents, just after the reference was chosen.
    exceptions_at_choice: u32,
    contents_at_choice: u32,
    /// Cells differing from the reference, summed over the contents, at the last
    /// step.
    exceptions: u32,
}

impl Default for Block {
    fn default() -> Self {
        Block {
            reference: [0; BLOCK_CELLS],
            contents: Vec::new(),
            position: Vec::new(),
            free_numbers: Vec::new(),
            exceptions_at_choice: 0,
            contents_at_choice: 0,
            exceptions: 0,
        }
    }
}

impl Block {
    #[inline]
    fn find(&self, id: u64) -> Option<usize> {
        let number = (id & NUMBER_MASK) as usize;
        let position = *self.position.get(number)? as usize;
        (self.contents.get(position)?.id == id && id != 0).then_some(position)
    }

    /// Files the cells `tile` holds in block `b` (reading them), reusing an equal
    /// content if there is one. Returns the content's position.
    fn register(&mut self, tile: &Tile, b: usize, ids: &mut Ids) -> usize {
        let mut cells = [0i8; BLOCK_CELLS];
        for (c, o) in cells.iter_mut().zip(block_offsets(b)) {
            *c = tile.cells()[o];
        }
        let hash = hash_cells(&cells);
        if let Some(position) = self
            .contents
            .iter()
            .position(|c| c.hash == hash && c.cells == cells)
        {
            return position;
        }
        if self.contents.is_empty() {
            self.reference = cells;
            self.exceptions_at_choice = 0;
            self.contents_at_choice = 1;
        }
        let (entropy, information) = (entropy_table_bits(), &*INFORMATION_BITS);
        let mut sums = (0.0, 0.0, 0u16);
        for &v in &cells {
            sums.0 += entropy[v as u8 as usize];
            sums.1 += information[v as u8 as usize];
            sums.2 += u16::from(v != 0);
        }
        let number = self.free_numbers.pop().unwrap_or_else(|| {
            self.position.push(FREE);
            (self.position.len() - 1) as u16
        });
        let position = self.contents.len();
        self.position[number as usize] = position as u16;
        self.contents.push(Content {
            id: ids.take(number),
            weight: 0.0,
            information_bits: sums.1,
            mask: difference_mask(&cells, &self.reference),
            seen: 0,
            number,
            observed: sums.2,
            entropy_bits: sums.0,
            hash,
            cells,
        });
        position
    }

    /// Removes the contents no tile held at step `stamp`.
    fn prune(&mut self, stamp: u32) {
        let mut i = 0;
        while i < self.contents.len() {
            if self.contents[i].seen == stamp {
                i += 1;
                continue;
            }
            let number = self.contents[i].number;
            self.position[number as usize] = FREE;
            self.free_numbers.push(number);
            self.contents.swap_remove(i);
            if let Some(moved) = self.contents.get(i) {
                self.position[moved.number as usize] = i as u16;
            }
        }
    }

    /// Per cell, the value most contents hold (the first of them to reach the top
    /// count, on a tie), and every mask again.
    fn choose_reference(&mut self) {
        let mut counts = [0u16; 256];
        for i in 0..BLOCK_CELLS {
            let mut best = (0u16, 0i8);
            for c in &self.contents {
                let n = &mut counts[c.cells[i] as u8 as usize];
                *n += 1;
                if *n > best.0 {
                    best = (*n, c.cells[i]);
                }
            }
            self.reference[i] = best.1;
            for c in &self.contents {
                counts[c.cells[i] as u8 as usize] = 0;
            }
        }
        let mut exceptions = 0;
        for c in &mut self.contents {
            c.mask = difference_mask(&c.cells, &self.reference);
            exceptions += c.mask.count_ones();
        }
        self.exceptions_at_choice = exceptions;
        self.contents_at_choice = self.contents.len() as u32;
    }

    /// Adds this block's expected-map cells to `sums`; says whether the block holds
    /// one content. Call after [`Block::prune`].
    fn evaluate(&mut self, total: f64, exact: bool, sums: &mut Sums) -> bool {
        let centred = &*CENTRED_P;
        if let [c] = &self.contents[..] {
            sums.particle_information_bits += c.weight * c.information_bits;
            if exact {
                sums.table.entropy_bits += c.entropy_bits;
                sums.table.information_bits += c.information_bits;
                sums.table.observed_cells += u64::from(c.observed);
            } else {
                for &v in &c.cells {
                    sums.cell((0.5 + total * centred[v as u8 as usize]) as f32, v);
                }
            }
            return true;
        }
        // Choose the reference again when the cells differing from it, per content,
        // grew by a quarter since it was chosen (counted at the last step).
        let n = self.contents.len() as u32;
        let at_choice = self.contents_at_choice.max(1);
        if 4 * self.exceptions * at_choice > (5 * self.exceptions_at_choice + 8 * at_choice) * n {
            self.choose_reference();
        }
        let reference = &self.reference;
        let mut q_reference = [0.0f64; BLOCK_CELLS];
        let mut x = [0.0f64; BLOCK_CELLS];
        for ((q, x), &r) in q_reference.iter_mut().zip(&mut x).zip(reference) {
            *q = centred[r as u8 as usize];
            *x = total * *q;
        }
        let mut exceptions = 0;
        for c in &self.contents {
            sums.particle_information_bits += c.weight * c.information_bits;
            let mut m = c.mask;
            exceptions += m.count_ones();
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                x[i] += c.weight * (centred[c.cells[i] as u8 as usize] - q_reference[i]);
            }
        }
        self.exceptions = exceptions;
        for (&x, &r) in x.iter().zip(reference) {
            sums.cell((0.5 + x) as f32, r);
        }
        false
    }
}

/// The block state of one tile index.
struct IndexEntry {
    blocks: Box<[Block; BLOCKS]>,
    /// Consecutive steps every block held one content with the full weight.
    settled: u32,
}

impl IndexEntry {
    fn new() -> Self {
        IndexEntry {
            blocks: Box::new(std::array::from_fn(|_| Block::default())),
            settled: 0,
        }
    }

    /// Files the groups' blocks, then measures the index. Returns the sums, the
    /// cells read, and whether the state is worth keeping.
    fn step(
        &mut self,
        groups: &[(&Tile, f64)],
        total: f64,
        exact: bool,
        stamp: u32,
        work: &mut Work,
    ) -> (IndexOutcome, bool) {
        let mut cells_read = 0u64;
        for &(tile, weight) in groups {
            for (b, block) in self.blocks.iter_mut().enumerate() {
                let position = match block.find(tile.block_id(b)) {
                    Some(position) => position,
                    None => {
                        cells_read += BLOCK_CELLS as u64;
                        let position = block.register(tile, b, &mut work.ids);
                        tile.set_block_id(b, block.contents[position].id);
                        position
                    }
                };
                let c = &mut block.contents[position];
                if c.seen != stamp {
                    c.seen = stamp;
                    c.weight = 0.0;
                }
                c.weight += weight;
            }
        }
        work.pending.clear();
        let mut sums = Sums {
            table: CellSums::default(),
            unobserved: 0,
            pending: &mut work.pending,
            particle_information_bits: 0.0,
        };
        let mut single = true;
        let mut work_units = (64 * groups.len()) as u64;
        for block in self.blocks.iter_mut() {
            block.prune(stamp);
            let one = block.evaluate(total, exact, &mut sums);
            single &= one;
            if !one {
                work_units += 128 + 2 * u64::from(block.exceptions);
            }
        }
        let logged = entropy_sum_bits(sums.pending);
        let n = sums.pending.len() as u64;
        let mut em = sums.table;
        em.entropy_bits += logged + sums.unobserved as f64;
        em.information_bits += n as f64 - logged;
        em.observed_cells += n;
        em.cells = TILE_CELLS as u64;
        self.settled = if single && exact { self.settled + 1 } else { 0 };
        let outcome = IndexOutcome {
            em,
            particle_information_bits: sums.particle_information_bits,
            summarized: false,
            cells_read,
        };
        // Against the stateless kernel's chunk comparisons (a rough model of both
        // costs, measured on intel's logs): state that costs more than streaming
        // through the tiles is not worth keeping.
        let cheaper = work_units < (TILE_CELLS / 4 * groups.len()) as u64;
        (outcome, self.settled < SETTLE_STEPS && cheaper)
    }
}

/// Sums over the expected-map cells of one tile index.
struct Sums<'a> {
    /// Cells whose entropy came from the table.
    table: CellSums,
    unobserved: u64,
    /// Probabilities of the observed cells whose entropy needs a logarithm.
    pending: &'a mut Vec<f32>,
    particle_information_bits: f64,
}

impl Sums<'_> {
    /// One expected-map cell of probability `p`, where the reference (or only)
    /// value is `v`.
    #[inline]
    fn cell(&mut self, p: f32, v: i8) {
        if (p - 0.5).abs() > OBSERVED_TOLERANCE {
            // The table holds exactly binary_entropy_bits(p_table[v]).
            if p == p_occupied_table()[v as u8 as usize] {
                let h = entropy_table_bits()[v as u8 as usize];
                self.table.entropy_bits += h;
                self.table.information_bits += 1.0 - h;
                self.table.observed_cells += 1;
            } else {
                self.pending.push(p);
            }
        } else {
            self.unobserved += 1;
        }
    }
}

/// Working memory of one rayon task.
struct Work {
    scratch: Scratch,
    pending: Vec<f32>,
    ids: Ids,
}

struct IndexOutcome {
    em: CellSums,
    particle_information_bits: f64,
    summarized: bool,
    cells_read: u64,
}

/// The expected-map summary of a particle set that changes a little between calls,
/// reading again only tiles written since the last call (see the module docs).
///
/// Feed it one particle set as it evolves (a filter's particles after each step).
/// Any grids give correct figures; grids unrelated to the previous call's only cost
/// a full read, as [`super::expected_map_summary`] does.
///
/// # Example
/// ```
/// use emslam_core::OccupancyGrid;
/// use emslam_core::expected::{ExpectedMapCache, expected_map_summary};
/// use emslam_core::grid::tiles::CellIndex;
/// let mut a = OccupancyGrid::new(0.05);
/// a.set_log_odds(CellIndex { x: 0, y: 0 }, 90);
/// let mut b = a.clone();
/// b.set_log_odds(CellIndex { x: 1, y: 0 }, -90);
/// let mut cache = ExpectedMapCache::new();
/// for step in 0..6 {
///     cache.summary(&[&a, &b], &[1.0 + step as f64, 3.0]).unwrap();
/// }
/// // Nothing was written for a while: only the weights are new, no cell is read.
/// let quiet = cache.summary(&[&a, &b], &[1.0, 1.0]).unwrap();
/// assert_eq!(quiet.stats.cells_visited, 0);
/// let stateless = expected_map_summary(&[&a, &b], &[1.0, 1.0]).unwrap();
/// let (x, y) = (quiet.information, stateless.information);
/// assert_eq!(x.observed_cells, y.observed_cells);
/// assert!((x.information_bits - y.information_bits).abs() < 1e-12 * y.information_bits);
/// ```
#[derive(Default)]
pub struct ExpectedMapCache {
    /// In lattice order (row by row), as the jobs come.
    entries: Vec<(TileIndex, State)>,
    stamp: u32,
}

impl ExpectedMapCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Tile indices that keep block state.
    pub fn indices_kept(&self) -> usize {
        self.entries
            .iter()
            .filter(|(_, s)| matches!(s, State::Entry(_)))
            .count()
    }

    /// Bytes of block state held (an estimate: the contents' slots and the blocks).
    pub fn state_bytes(&self) -> usize {
        self.entries
            .iter()
            .filter_map(|(_, s)| match s {
                State::Entry(e) => Some(e),
                State::Marked(..) => None,
            })
            .map(|e| {
                std::mem::size_of::<IndexEntry>()
                    + std::mem::size_of::<[Block; BLOCKS]>()
                    + e.blocks
                        .iter()
                        .map(|b| {
                            b.contents.capacity() * std::mem::size_of::<Content>()
                                + (b.position.capacity() + b.free_numbers.capacity()) * 2
                        })
                        .sum::<usize>()
            })
            .sum()
    }

    /// The [`ExpectedMapSummary`] of `grids` with (unnormalised) `weights`: the same
    /// inputs, errors and figures as [`super::expected_map_summary`], at the cost
    /// of what changed since the last call.
    pub fn summary(
        &mut self,
        grids: &[&OccupancyGrid],
        weights: &[f64],
    ) -> Result<ExpectedMapSummary, ExpectedMapError> {
        let w = check_inputs(grids, weights)?;
        let (jobs, stats) = tile_jobs(grids, &w);
        self.stamp = self.stamp.wrapping_add(1);
        let stamp = self.stamp;

        // Pair every job with the state of its index, if kept (both in lattice
        // order); state of indices no weighted particle holds is dropped.
        let mut old = std::mem::take(&mut self.entries).into_iter().peekable();
        let mut slots: Vec<Option<State>> = Vec::with_capacity(jobs.len());
        for job in &jobs {
            let key = (job.index.y, job.index.x);
            while old.peek().is_some_and(|(t, _)| (t.y, t.x) < key) {
                old.next();
            }
            slots.push(old.next_if(|(t, _)| *t == job.index).map(|(_, s)| s));
        }
        drop(old);

        let outcomes: Vec<IndexOutcome> = jobs
            .par_iter()
            .zip(slots.par_iter_mut())
            .map_init(
                || Work {
                    scratch: Scratch::new(),
                    pending: Vec::with_capacity(TILE_CELLS),
                    ids: Ids::default(),
                },
                |work, (job, slot)| measure_index(job, slot, stamp, work),
            )
            .collect();

        let mut em = CellSums::default();
        let mut particle_information = 0.0;
        let mut stats = ExpectedMapStats {
            cells_visited: 0,
            ..stats
        };
        for outcome in &outcomes {
            em.add(&outcome.em);
            particle_information += outcome.particle_information_bits;
            stats.cells_visited += outcome.cells_read;
            stats.summarized_tiles += usize::from(outcome.summarized);
        }
        self.entries = jobs
            .iter()
            .zip(slots)
            .filter_map(|(job, slot)| slot.map(|s| (job.index, s)))
            .collect();
        Ok(ExpectedMapSummary {
            information: em.into_information(grids[0].resolution()),
            weighted_particle_information_bits: particle_information,
            stats,
        })
    }
}

/// What the cache keeps of one tile index between calls.
enum State {
    /// Measured without state; its tiles carry this mark ([`Tile::set_mark`]),
    /// which a write makes dirty. The index starts keeping block state once it has
    /// been left unwritten for [`QUIET_STEPS`] calls in a row (counted by the
    /// second number), and not before the third number of calls has passed since
    /// block state was last found too dear there.
    Marked(u64, u32, u32),
    /// Block state, kept while no tile of the index is written.
    Entry(Box<IndexEntry>),
}

/// One index: from the tile's summary when every particle holds one tile; from the
/// block state while nothing is written at the index; by the stateless kernel
/// (which streams through every distinct tile) while particles write there, as
/// they do within their sensor's range at every step: there, block state would be
/// re-filed at every step, and weighing its contents costs more than streaming
/// through the tiles.
fn measure_index(
    job: &TileJob<'_>,
    slot: &mut Option<State>,
    stamp: u32,
    work: &mut Work,
) -> IndexOutcome {
    let groups = &job.groups[..];
    let total = groups.iter().fold(0.0, |sum, &(_, weight)| sum + weight);
    let exact = work.scratch.is_exact(total);
    let has_entry = matches!(slot, Some(State::Entry(_)));
    if groups.len() > MAX_GROUPS || (!has_entry && groups.len() == 1 && exact) {
        *slot = None;
        let unread = groups.len() == 1 && groups[0].0.has_summary();
        let outcome = expected_tile(groups, None, &mut work.scratch);
        return IndexOutcome {
            em: outcome.em,
            particle_information_bits: outcome.particle_information_bits,
            summarized: outcome.summarized,
            cells_read: if unread {
                0
            } else {
                (groups.len() * TILE_CELLS) as u64
            },
        };
    }
    let (mut entry, new) = match slot.take() {
        Some(State::Entry(entry)) => (Some(entry), false),
        Some(State::Marked(m, quiet, wait)) => {
            let quiet = if groups.iter().all(|(tile, _)| tile.mark() == m) {
                quiet + 1
            } else {
                0
            };
            if quiet >= QUIET_STEPS && wait == 0 {
                (Some(Box::new(IndexEntry::new())), true)
            } else {
                let outcome = stateless(groups, work);
                let wait = wait.saturating_sub(1);
                *slot = Some(if quiet > 0 {
                    State::Marked(m, quiet, wait)
                } else {
                    mark(groups, &mut work.ids, wait)
                });
                return outcome;
            }
        }
        None => (None, false),
    };
    if let Some(e) = entry.as_mut() {
        let (outcome, keep) = e.step(groups, total, exact, stamp, work);
        // Blocks had to be read: particles write here again.
        let written = !new && outcome.cells_read > 0;
        *slot = if keep && !written {
            entry.map(State::Entry)
        } else if keep || e.settled >= SETTLE_STEPS {
            Some(mark(groups, &mut work.ids, 0))
        } else {
            Some(mark(groups, &mut work.ids, RETRY_AFTER))
        };
        return outcome;
    }
    let outcome = stateless(groups, work);
    *slot = Some(mark(groups, &mut work.ids, 0));
    outcome
}

/// The stateless kernel's figures for one index.
fn stateless(groups: &[(&Tile, f64)], work: &mut Work) -> IndexOutcome {
    let outcome = expected_tile(groups, None, &mut work.scratch);
    IndexOutcome {
        em: outcome.em,
        particle_information_bits: outcome.particle_information_bits,
        summarized: false,
        cells_read: (groups.len() * TILE_CELLS) as u64,
    }
}

/// Marks the groups' tiles with a fresh id, to see at the next call whether any
/// was written.
fn mark(groups: &[(&Tile, f64)], ids: &mut Ids, wait: u32) -> State {
    let m = ids.take(FREE);
    for (tile, _) in groups {
        tile.set_mark(m);
    }
    State::Marked(m, 0, wait)
}

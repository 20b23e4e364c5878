//! The incremental expected-map summary ([`ExpectedMapCache`]) against the dense
//! textbook loop, over random histories of the kind a particle filter makes: particles
//! writing cells (rewriting most with what they hold), copies at resampling, weights
//! that change at every step, steps where nothing is written, particles that lack
//! tiles, and a second cache reading the same tiles.
use emslam_core::OccupancyGrid;
use emslam_core::expected::{ExpectedMapCache, expected_map_dense, expected_map_summary};
use emslam_core::grid::budget::{MemoryBudget, TILE_BYTES};
use emslam_core::grid::tiles::{BLOCKS, CellIndex, DIRTY, TileIndex};
use emslam_core::information::{EntropyRegion, grid_information};
use proptest::prelude::*;

use crate::information::cell;

/// One step of a history.
#[derive(Clone, Debug)]
enum Op {
    /// Particle `p` adds `delta` to a run of `len` cells from `(x, y)` (clamped at
    /// ±100, so most of a long history rewrites cells at the clamp).
    Write {
        p: usize,
        x: i32,
        y: i32,
        len: i32,
        delta: i16,
    },
    /// Particle `to` becomes a copy of particle `from` (resampling).
    Copy { from: usize, to: usize },
    /// Nothing is written (only the weights change).
    Idle,
}

const PARTICLES: usize = 5;

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (0..PARTICLES, -70i32..140, -70i32..140, 1i32..40, -30i16..30)
            .prop_map(|(p, x, y, len, delta)| Op::Write { p, x, y, len, delta }),
        1 => (0..PARTICLES, 0..PARTICLES).prop_map(|(from, to)| Op::Copy { from, to }),
        2 => Just(Op::Idle),
    ]
}

fn apply(grids: &mut [OccupancyGrid], op: &Op) {
    match *op {
        Op::Write {
            p,
            x,
            y,
            len,
            delta,
        } => {
            for k in 0..len {
                grids[p].update_cell(cell(x + k, y + k % 3), delta, 100);
            }
        }
        Op::Copy { from, to } => grids[to] = grids[from].clone(),
        Op::Idle => {}
    }
}

/// Checks one summary against the dense map and the particles' own maps.
fn check(grids: &[OccupancyGrid], weights: &[f64], cache: &mut ExpectedMapCache) {
    let refs: Vec<&OccupancyGrid> = grids.iter().collect();
    let s = cache.summary(&refs, weights).unwrap();
    let stateless = expected_map_summary(&refs, weights).unwrap();
    let dense = expected_map_dense(&refs, weights)
        .unwrap()
        .information(EntropyRegion::AllocatedTiles);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    assert_eq!(s.information.observed_cells, dense.observed_cells);
    assert!(
        close(s.information.information_bits, dense.information_bits),
        "{} vs {}",
        s.information.information_bits,
        dense.information_bits
    );
    assert!(close(
        s.information.mean_information,
        dense.mean_information
    ));
    assert_eq!(
        s.information.region_cells,
        stateless.information.region_cells
    );
    assert!(close(
        s.information.entropy_bits,
        stateless.information.entropy_bits
    ));
    let total: f64 = weights.iter().sum();
    let weighted: f64 = grids
        .iter()
        .zip(weights)
        .map(|(g, w)| {
            w / total * grid_information(g, EntropyRegion::AllocatedTiles).information_bits
        })
        .sum();
    assert!(close(s.weighted_particle_information_bits, weighted));
    assert_eq!(
        s.stats.distinct_tiles_visited,
        stateless.stats.distinct_tiles_visited
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn the_cache_follows_any_history_as_the_dense_loop_does(
        ops in proptest::collection::vec(op(), 1..60),
        weights in proptest::collection::vec(
            proptest::collection::vec(0.0f64..1.0, PARTICLES), 60),
    ) {
        let mut grids: Vec<OccupancyGrid> = (0..PARTICLES).map(|_| OccupancyGrid::new(0.05)).collect();
        // A shared start, as after the first scan.
        for x in -10..90 {
            grids[0].update_cell(cell(x, 5), -40, 100);
        }
        for p in 1..PARTICLES {
            grids[p] = grids[0].clone();
        }
        let mut cache = ExpectedMapCache::new();
        for (op, w) in ops.iter().zip(&weights) {
            apply(&mut grids, op);
            // Weights of exactly 0 too: those particles drop out of the EM.
            let w: Vec<f64> = w.iter().map(|&v| if v < 0.1 { 0.0 } else { v }).collect();
            if w.iter().all(|&v| v == 0.0) {
                continue;
            }
            check(&grids, &w, &mut cache);
        }
    }
}

#[test]
fn a_long_quiet_history_keeps_state_and_stays_exact() {
    // Five particles that disagree on a band of cells, then stop writing: the cache
    // keeps block state for the quiet indices and re-weighs it at every step.
    let mut grids: Vec<OccupancyGrid> = (0..PARTICLES).map(|_| OccupancyGrid::new(0.05)).collect();
    for (p, g) in grids.iter_mut().enumerate() {
        for x in 0..300 {
            for y in 0..6 {
                g.update_cell(
                    cell(x, y + p as i32 % 2),
                    if y == 3 { 60 } else { -30 },
                    100,
                );
            }
        }
    }
    let mut cache = ExpectedMapCache::new();
    for step in 0..30 {
        let w: Vec<f64> = (0..PARTICLES)
            .map(|p| 1.0 + ((step * 7 + p * 3) % 11) as f64)
            .collect();
        check(&grids, &w, &mut cache);
    }
    assert!(cache.indices_kept() > 0, "quiet indices keep block state");
    let refs: Vec<&OccupancyGrid> = grids.iter().collect();
    let quiet = cache.summary(&refs, &[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
    assert_eq!(
        quiet.stats.cells_visited, 0,
        "nothing written, nothing read"
    );
    // A write into a quiet index: only its block is read again.
    grids[2].update_cell(cell(10, 2), 50, 100);
    let refs: Vec<&OccupancyGrid> = grids.iter().collect();
    let after = cache.summary(&refs, &[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
    assert_eq!(after.stats.cells_visited, 64);
    check(&grids, &[5.0, 4.0, 3.0, 2.0, 1.0], &mut cache);
}

#[test]
fn two_caches_reading_the_same_tiles_both_stay_exact() {
    let mut grids: Vec<OccupancyGrid> = (0..3).map(|_| OccupancyGrid::new(0.05)).collect();
    let (mut a, mut b) = (ExpectedMapCache::new(), ExpectedMapCache::new());
    for step in 0..20i32 {
        for (p, g) in grids.iter_mut().enumerate() {
            if step % 4 != 3 {
                g.update_cell(cell(step * 3 + p as i32, 7), 30 - 20 * p as i16, 100);
            }
        }
        let w = [1.0, 0.5 + step as f64, 2.0];
        check(&grids, &w, &mut a);
        check(&grids, &w, &mut b);
    }
}

#[test]
fn writes_mark_blocks_and_tiles_dirty_and_unchanged_writes_keep_tiles_shared() {
    // The same with and without a memory budget: a budgeted copy goes through the
    // store's own copy path, which must keep the ids too, and charge one tile.
    let budget = std::sync::Arc::new(MemoryBudget::new(1 << 24));
    for mut a in [
        OccupancyGrid::new(0.05),
        OccupancyGrid::with_budget(0.05, budget.clone()),
    ] {
        a.update_cell(cell(0, 0), -100, 100);
        let t = TileIndex { x: 0, y: 0 };
        let tile = a.tile(t).unwrap();
        for b in 0..BLOCKS {
            tile.set_block_id(b, 40 + b as u64);
        }
        tile.set_mark(7);
        let b = a.clone();
        let used = budget.used_bytes();
        // At the clamp: the write changes nothing, so nothing is copied or marked.
        a.update_cell(cell(0, 0), -8, 100);
        assert!(std::sync::Arc::ptr_eq(
            a.tile(t).unwrap(),
            b.tile(t).unwrap()
        ));
        assert_eq!(a.tile(t).unwrap().mark(), 7);
        assert_eq!(
            budget.used_bytes(),
            used,
            "an unchanged write charges nothing"
        );
        // A real change copies the tile; the copy marks the written block and itself
        // dirty and keeps every other id, the original keeps all.
        a.update_cell(CellIndex { x: 9, y: 0 }, 17, 100);
        let (copy, original) = (a.tile(t).unwrap(), b.tile(t).unwrap());
        assert!(!std::sync::Arc::ptr_eq(copy, original));
        assert_eq!(copy.block_id(1), 41 | DIRTY);
        assert_eq!(copy.block_id(0), 40);
        assert_eq!(copy.mark(), 7 | DIRTY);
        assert_eq!(original.block_id(1), 41);
        assert_eq!(original.mark(), 7);
        if a.budget().is_some() {
            assert_eq!(budget.used_bytes(), used + TILE_BYTES, "one copy charged");
        }
    }
    assert_eq!(
        budget.used_bytes(),
        0,
        "every tile and slot array given back"
    );
}

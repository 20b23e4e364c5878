//! The tiles' remembered information figures ([`Tile::summary`]): every write forgets
//! them, and the expected-map measures that use them give what a pass over the cells
//! gives.
use std::sync::Arc;

use emslam_core::expected::{expected_map, expected_map_dense, expected_map_summary};
use emslam_core::grid::insert::BeamModel;
use emslam_core::grid::tiles::{TILE_CELLS, Tile, TileIndex};
use emslam_core::information::{EntropyRegion, cell_entropy_bits, grid_information};
use emslam_core::{OccupancyGrid, Pose2};
use proptest::prelude::*;

use crate::grid_sharing::ring_scan;
use crate::information::{cell, cells_strategy, family};

/// Σ H, Σ (1 − H) over observed cells and the observed count of a tile, cell by cell.
fn by_hand(tile: &Tile) -> (f64, f64, u32) {
    let (mut h, mut i, mut n) = (0.0, 0.0, 0);
    for &v in tile.cells() {
        h += cell_entropy_bits(v);
        if v != 0 {
            i += 1.0 - cell_entropy_bits(v);
            n += 1;
        }
    }
    (h, i, n)
}

fn assert_summary_is_fresh(tile: &Tile) {
    let s = *tile.summary();
    let (h, i, n) = by_hand(tile);
    assert_eq!(s.observed_cells, n);
    assert!(
        (s.entropy_bits - h).abs() < 1e-9,
        "{} vs {h}",
        s.entropy_bits
    );
    assert!(
        (s.information_bits - i).abs() < 1e-9,
        "{} vs {i}",
        s.information_bits
    );
    // And bitwise what a tile built from the same cells computes.
    assert_eq!(*Tile::from_cells(*tile.cells()).summary(), s);
}

#[test]
fn every_write_path_forgets_the_summary_of_the_tile_it_writes() {
    let t0 = TileIndex { x: 0, y: 0 };
    let mut a = OccupancyGrid::new(0.05);
    a.set_log_odds(cell(3, 3), 40);
    a.set_log_odds(cell(70, 3), -40);
    // Measuring the grid computes and keeps every tile's summary.
    let before = grid_information(&a, EntropyRegion::AllocatedTiles);
    assert!(a.tiles().all(|(_, t)| t.has_summary()));

    // A clone shares the tiles and their summaries; its first write copies the tile
    // and forgets the copy's summary, not the original's.
    let mut b = a.clone();
    b.set_log_odds(cell(4, 3), 90);
    assert!(!b.tile(t0).unwrap().has_summary());
    assert!(a.tile(t0).unwrap().has_summary());
    assert_summary_is_fresh(b.tile(t0).unwrap());
    assert_eq!(grid_information(&a, EntropyRegion::AllocatedTiles), before);
    let t1 = TileIndex { x: 1, y: 0 };
    assert!(Arc::ptr_eq(a.tile(t1).unwrap(), b.tile(t1).unwrap()));
    assert!(b.tile(t1).unwrap().has_summary());

    // A tile the grid owns alone is written in place: the summary goes all the same,
    // whichever way the cell is written.
    let writes: [&dyn Fn(&mut OccupancyGrid); 4] = [
        &|g| g.set_log_odds(cell(5, 3), -20),
        &|g| g.update_cell(cell(5, 3), 17, 100),
        &|g| {
            g.insert_scan(
                &Pose2::new(0.3, 0.3, 0.0),
                &ring_scan(90, 1.0),
                &BeamModel::default(),
            );
        },
        &|g| {
            g.insert_scan_swept(
                &Pose2::new(0.2, 0.25, 0.1),
                &ring_scan(90, 1.0),
                &BeamModel::default(),
            );
        },
    ];
    for write in writes {
        let owned = Arc::as_ptr(b.tile(t0).unwrap());
        let old = *b.tile(t0).unwrap().summary();
        write(&mut b);
        let tile = b.tile(t0).unwrap();
        assert_eq!(Arc::as_ptr(tile), owned, "written in place");
        assert!(!tile.has_summary());
        assert_summary_is_fresh(tile);
        assert_ne!(*tile.summary(), old);
    }
    // Writing a value a cell already holds changes nothing, so the tile keeps its
    // summary (and stays shared with the grids it was copied from).
    let v = b.log_odds(cell(5, 3));
    b.tile(t0).unwrap().summary();
    let shared = b.clone();
    b.set_log_odds(cell(5, 3), v);
    assert!(b.tile(t0).unwrap().has_summary());
    assert!(Arc::ptr_eq(b.tile(t0).unwrap(), shared.tile(t0).unwrap()));
}

#[test]
fn tile_equality_ignores_the_summary() {
    let mut cells = [0i8; TILE_CELLS];
    cells[7] = 12;
    let a = Tile::from_cells(cells);
    let b = Tile::from_cells(cells);
    a.summary();
    assert!(a.has_summary() && !b.has_summary());
    assert_eq!(a, b);
}

/// The particles of `grids`, rebuilt cell by cell: the same maps, no tile shared and
/// no summary computed.
fn unshared(grids: &[OccupancyGrid]) -> Vec<OccupancyGrid> {
    grids
        .iter()
        .map(|g| {
            let mut copy = OccupancyGrid::new(g.resolution());
            for (t, tile) in g.tiles() {
                for (o, &v) in tile.cells().iter().enumerate() {
                    copy.set_log_odds(t.cell(o), v);
                }
            }
            copy
        })
        .collect()
}

#[test]
fn a_tile_shared_by_all_gives_bitwise_what_its_unshared_copies_give() {
    // One tile held by every particle (answered from its summary) against the same
    // cells held through distinct copies (measured cell by cell, every chunk equal).
    let mut base = OccupancyGrid::new(0.05);
    for x in 0..64 {
        for y in 0..64 {
            base.set_log_odds(cell(x, y), ((x * 13 + y * 7) % 255 - 127) as i8);
        }
    }
    let shared = vec![base.clone(), base.clone(), base];
    let copies = unshared(&shared);
    let weights = [0.3, 0.2, 0.5];
    let s = expected_map_summary(&shared.iter().collect::<Vec<_>>(), &weights).unwrap();
    let c = expected_map_summary(&copies.iter().collect::<Vec<_>>(), &weights).unwrap();
    assert_eq!(s.stats.summarized_tiles, 1);
    assert_eq!(c.stats.summarized_tiles, 0);
    assert_eq!(c.stats.distinct_tiles_visited, 3);
    assert_eq!(s.information, c.information);
    assert_eq!(
        s.weighted_particle_information_bits.to_bits(),
        c.weighted_particle_information_bits.to_bits()
    );
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The summary pass (cached figures where a tile is every particle's) against the
    /// dense textbook expected map and the particles' own maps measured one by one;
    /// and the same bits whether the tiles' summaries were already computed or not.
    #[test]
    fn cached_measures_equal_uncached_ones(
        base in cells_strategy(100, 300),
        children in proptest::collection::vec((0usize..8, cells_strategy(180, 40)), 0..7),
        raw_weights in proptest::collection::vec(prop_oneof![Just(0.0f64), 0.0f64..1.0], 8),
        later in cells_strategy(180, 20),
    ) {
        let mut grids = family(&base, &children);
        let mut weights = raw_weights[..grids.len()].to_vec();
        weights[0] += 1e-3;
        for step in 0..2 {
            let refs: Vec<&OccupancyGrid> = grids.iter().collect();
            let cold = expected_map_summary(&refs, &weights).unwrap();
            let warm = expected_map_summary(&refs, &weights).unwrap();
            prop_assert_eq!(cold, warm);

            let (fast, _) = expected_map(&refs, &weights).unwrap();
            let dense = expected_map_dense(&refs, &weights).unwrap();
            let stored = fast.information(EntropyRegion::AllocatedTiles);
            let d = dense.information(EntropyRegion::AllocatedTiles);
            let s = cold.information;
            prop_assert_eq!(s.observed_cells, stored.observed_cells);
            prop_assert_eq!(s.region_cells, stored.region_cells);
            prop_assert!(close(s.information_bits, stored.information_bits));
            prop_assert!(close(s.entropy_bits, stored.entropy_bits));
            prop_assert!((s.information_bits - d.information_bits).abs() < 1e-3);
            for (c, p) in dense.cells() {
                prop_assert!((fast.p(c) - p).abs() < 1e-6);
            }
            let total: f64 = weights.iter().sum();
            let weighted: f64 = grids
                .iter()
                .zip(&weights)
                .map(|(g, w)| {
                    w / total * grid_information(g, EntropyRegion::AllocatedTiles).information_bits
                })
                .sum();
            prop_assert!(close(cold.weighted_particle_information_bits, weighted));

            // Unshared copies of the same maps are measured cell by cell.
            let copies = unshared(&grids);
            let copy_refs: Vec<&OccupancyGrid> = copies.iter().collect();
            let c = expected_map_summary(&copy_refs, &weights).unwrap();
            if weights.iter().filter(|w| **w > 0.0).count() > 1 {
                // No tile is every weighted particle's.
                prop_assert_eq!(c.stats.summarized_tiles, 0);
            }
            prop_assert_eq!(c.information.observed_cells, s.observed_cells);
            prop_assert!(close(c.information.information_bits, s.information_bits));
            prop_assert!(close(c.information.entropy_bits, s.entropy_bits));
            prop_assert!(close(
                c.weighted_particle_information_bits,
                cold.weighted_particle_information_bits
            ));

            // Then every particle writes a little more, and the measures follow.
            if step == 0 {
                for g in &mut grids {
                    for &(x, y, v) in &later {
                        g.set_log_odds(cell(x, y), v);
                    }
                }
            }
        }
    }
}

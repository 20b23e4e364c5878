//! Copy-on-write sharing of tiles between grids.
use std::sync::Arc;

use emslam_core::grid::insert::BeamModel;
use emslam_core::{LaserScan, OccupancyGrid, Pose2};

pub(crate) fn ring_scan(n: usize, r: f32) -> LaserScan {
    LaserScan {
        angle_start: -std::f64::consts::PI,
        angle_step: std::f64::consts::TAU / n as f64,
        ranges: vec![r; n],
        no_return_range: 80.0,
    }
}

#[test]
fn a_clone_shares_every_tile_until_it_writes() {
    let mut a = OccupancyGrid::new(0.05);
    let model = BeamModel::default();
    a.insert_scan(&Pose2::IDENTITY, &ring_scan(360, 10.0), &model);
    let mut b = a.clone();
    let shared_before = a
        .tiles()
        .filter(|(t, tile)| b.tile(*t).is_some_and(|bt| Arc::ptr_eq(bt, tile)))
        .count();
    assert_eq!(shared_before, a.allocated_tiles());
    // A small local scan far from the origin touches few tiles.
    b.insert_scan(&Pose2::new(8.0, 0.0, 0.0), &ring_scan(90, 0.5), &model);
    let shared_after = a
        .tiles()
        .filter(|(t, tile)| b.tile(*t).is_some_and(|bt| Arc::ptr_eq(bt, tile)))
        .count();
    assert!(shared_after < shared_before);
    assert!(
        shared_after >= shared_before - 4,
        "{shared_after} of {shared_before}"
    );
}

#[test]
fn a_crop_shares_the_tiles_inside_its_rectangle_and_nothing_else() {
    use emslam_core::grid::tiles::TileIndex;
    let mut a = OccupancyGrid::new(0.05);
    a.insert_scan(
        &Pose2::IDENTITY,
        &ring_scan(360, 10.0),
        &BeamModel::default(),
    );
    let (min, max) = (TileIndex { x: -1, y: -2 }, TileIndex { x: 1, y: 0 });
    let crop = a.crop(min, max);
    let inside = |t: TileIndex| (min.x..=max.x).contains(&t.x) && (min.y..=max.y).contains(&t.y);
    let expected = a.tiles().filter(|(t, _)| inside(*t)).count();
    assert!(expected > 0 && expected < a.allocated_tiles());
    assert_eq!(crop.allocated_tiles(), expected);
    for (t, tile) in crop.tiles() {
        assert!(inside(t), "{t:?}");
        assert!(
            Arc::ptr_eq(tile, a.tile(t).unwrap()),
            "a crop copies no tile"
        );
    }
    assert_eq!(crop.resolution(), a.resolution());
}

//! Information measures, the expected map and Gaussian entropies, checked against the
//! figures and properties of Blanco et al. (2008), sections 4–5 and Appendix A.

use std::f64::consts::{LN_2, PI, TAU};

use emslam_core::expected::{ExpectedMapError, expected_map, expected_map_dense};
use emslam_core::gaussian::{
    DEFAULT_MIN_STD_DEV, area_997, fit_gaussian_2d, fit_pose_gaussian, gaussian_entropy_2d,
    gaussian_entropy_3d,
};
use emslam_core::grid::CellRect;
use emslam_core::grid::cells::{log_odds_from_probability, p_occupied};
use emslam_core::grid::insert::BeamModel;
use emslam_core::grid::tiles::{CellIndex, TILE_CELLS, TileIndex};
use emslam_core::information::{
    EntropyRegion, GridInformation, binary_entropy_bits, cell_entropy_bits, grid_information,
};
use emslam_core::{LaserScan, OccupancyGrid, Pose2};
use proptest::prelude::*;

pub(crate) fn cell(x: i32, y: i32) -> CellIndex {
    CellIndex { x, y }
}

fn single(c: CellIndex) -> EntropyRegion {
    EntropyRegion::Rect(CellRect { min: c, max: c })
}

/// A 360° scan from `world_from_laser` inside the square room `[-half, half]²`.
fn room_scan(world_from_laser: &Pose2, half: f64) -> LaserScan {
    let n = 720;
    let step = TAU / n as f64;
    let ranges = (0..n)
        .map(|i| {
            let a = world_from_laser.theta + (-PI + i as f64 * step);
            let (s, c) = a.sin_cos();
            let mut r = f64::INFINITY;
            if c > 1e-12 {
                r = r.min((half - world_from_laser.x) / c);
            } else if c < -1e-12 {
                r = r.min((-half - world_from_laser.x) / c);
            }
            if s > 1e-12 {
                r = r.min((half - world_from_laser.y) / s);
            } else if s < -1e-12 {
                r = r.min((-half - world_from_laser.y) / s);
            }
            r as f32
        })
        .collect();
    LaserScan {
        angle_start: -PI,
        angle_step: step,
        ranges,
        no_return_range: 80.0,
    }
}

fn room_map(poses: &[Pose2]) -> OccupancyGrid {
    let mut g = OccupancyGrid::new(0.05);
    let model = BeamModel::default();
    for p in poses {
        g.insert_scan(p, &room_scan(p, 4.0), &model);
    }
    g
}

// ---------------------------------------------------------------- section 5.1.2

#[test]
fn eq12_one_millimetre_gaussian_has_minus_10_98_nats() {
    let one_mm = [[1e-6, 0.0], [0.0, 1e-6]];
    let h = gaussian_entropy_2d(&one_mm, DEFAULT_MIN_STD_DEV);
    assert!((h + 10.98).abs() < 0.01, "{h}");
    // A collapsed cloud is held at the floor instead of −∞.
    let collapsed = gaussian_entropy_2d(&[[0.0; 2]; 2], DEFAULT_MIN_STD_DEV);
    assert!((collapsed - h).abs() < 1e-12);
    assert_eq!(gaussian_entropy_2d(&[[0.0; 2]; 2], 0.0), f64::NEG_INFINITY);
}

#[test]
fn loop_closure_gains_13_82_nats_but_100_new_cells_gain_69_3() {
    // Closing the loop: σx = σy from 1 m to 1 mm.
    let one_m = gaussian_entropy_2d(&[[1.0, 0.0], [0.0, 1.0]], DEFAULT_MIN_STD_DEV);
    let one_mm = gaussian_entropy_2d(&[[1e-6, 0.0], [0.0, 1e-6]], DEFAULT_MIN_STD_DEV);
    assert!((one_m - one_mm - 13.82).abs() < 0.01, "{}", one_m - one_mm);

    // Exploring 1 m² at 0.10 m: 100 cells from p = 0.5 to certain.
    let mut grid = OccupancyGrid::new(0.10);
    let patch = CellRect {
        min: cell(0, 0),
        max: cell(9, 9),
    };
    let before = grid_information(&grid, EntropyRegion::Rect(patch));
    assert_eq!(before.region_cells, 100);
    assert!((before.entropy_nats() - 69.3).abs() < 0.05);
    let certain_limit = 100.0 * (binary_entropy_bits(0.5) - binary_entropy_bits(1.0)) * LN_2;
    assert!((certain_limit - 69.3).abs() < 0.05, "{certain_limit}");
    // The i8 cells stop at p = 0.9983, so the grid gets within 2 % of that limit.
    for y in 0..10 {
        for x in 0..10 {
            grid.set_log_odds(cell(x, y), if (x + y) % 2 == 0 { 127 } else { -127 });
        }
    }
    let after = grid_information(&grid, EntropyRegion::Rect(patch));
    let reduction = before.entropy_nats() - after.entropy_nats();
    assert!(reduction > 0.98 * 69.3 && reduction <= 69.32, "{reduction}");
    // The joint entropy prefers the small exploration to the loop closure.
    assert!(reduction > 4.0 * (one_m - one_mm));
    // The information measures do not: 100 new certain cells gain 98 bits of I, but
    // MI stays about the same as that of any well-observed map.
    assert!(after.information_bits > 98.0);
    assert!(after.mean_information > 0.98);
}

// ---------------------------------------------------------------- section 5.2, fig. 7

#[test]
fn fig7_contradicting_particles_give_a_certain_joint_term_but_an_uncertain_em() {
    let c = cell(3, -4);
    let mut free = OccupancyGrid::new(0.1);
    free.set_log_odds(c, -127);
    let mut occupied = OccupancyGrid::new(0.1);
    occupied.set_log_odds(c, 127);

    // Joint-entropy map term Σ wᵢ H(pᵢ): both maps look certain.
    let joint = 0.5 * grid_information(&free, single(c)).entropy_bits
        + 0.5 * grid_information(&occupied, single(c)).entropy_bits;
    assert!(joint < 0.02, "{joint}");

    // The EM averages the probabilities: 0.5, maximum entropy, no information.
    let (em, _) = expected_map(&[&free, &occupied], &[1.0, 1.0]).unwrap();
    assert!((em.p(c) - 0.5).abs() < 1e-6, "{}", em.p(c));
    let info = em.information(single(c));
    assert!((info.entropy_bits - 1.0).abs() < 1e-9);
    assert_eq!(info.observed_cells, 0);
    assert_eq!(info.mean_information, 0.0);

    // Consistent particles: the EM cell equals them and stays certain.
    let same = occupied.clone();
    let (em, _) = expected_map(&[&occupied, &same], &[1.0, 1.0]).unwrap();
    assert!((em.p(c) - occupied.p_occupied(c)).abs() < 1e-6);
    let info = em.information(single(c));
    assert!(info.entropy_bits < 0.02 && info.mean_information > 0.98);
}

#[test]
fn em_entropy_is_never_below_the_joint_map_term() {
    // Jensen: H(Σ wᵢ pᵢ) ≥ Σ wᵢ H(pᵢ), with equality only for equal pᵢ (fig. 7).
    let c = cell(0, 0);
    for v1 in (-127i8..=127).step_by(9) {
        for v2 in (-127i8..=127).step_by(11) {
            let mut a = OccupancyGrid::new(0.1);
            a.set_log_odds(c, v1);
            let mut b = OccupancyGrid::new(0.1);
            b.set_log_odds(c, v2);
            let (em, _) = expected_map(&[&a, &b], &[1.0, 1.0]).unwrap();
            let h_em = binary_entropy_bits(em.p(c) as f64);
            let joint = 0.5 * (cell_entropy_bits(v1) + cell_entropy_bits(v2));
            assert!(h_em >= joint - 1e-6, "{v1} {v2}: {h_em} < {joint}");
        }
    }
}

// ---------------------------------------------------------------- the expected map

#[test]
fn em_of_identical_particles_is_that_map_at_the_cost_of_one_map() {
    let base = room_map(&[Pose2::new(-1.0, -0.5, 0.0), Pose2::new(1.0, 0.8, 0.5)]);
    let particles: Vec<OccupancyGrid> = (0..10).map(|_| base.clone()).collect();
    let refs: Vec<&OccupancyGrid> = particles.iter().collect();
    let weights: Vec<f64> = (1..=10).map(|i| i as f64).collect();
    let (em, stats) = expected_map(&refs, &weights).unwrap();

    assert_eq!(stats.distinct_tiles_visited, base.allocated_tiles());
    assert_eq!(stats.tile_references, 10 * base.allocated_tiles());
    // Every index is held through one tile by all particles: each is its own
    // expected map, answered from the tile's remembered figures.
    assert_eq!(stats.summarized_tiles, base.allocated_tiles());
    assert_eq!(stats.cells_visited, 0);
    assert_eq!(em.tile_count(), base.allocated_tiles());
    for (t, tile) in base.tiles() {
        for (o, &v) in tile.cells().iter().enumerate() {
            let c = t.cell(o);
            assert!((em.p(c) - p_occupied(v)).abs() < 1e-6, "{c:?}");
        }
    }
    let of_em = em.information(EntropyRegion::AllocatedTiles);
    let of_map = grid_information(&base, EntropyRegion::AllocatedTiles);
    assert_eq!(of_em.observed_cells, of_map.observed_cells);
    assert_eq!(of_em.region_cells, of_map.region_cells);
    assert!((of_em.information_bits - of_map.information_bits).abs() < 1e-3);
    assert!((of_em.mean_information - of_map.mean_information).abs() < 1e-6);
}

#[test]
fn em_rejects_bad_weights() {
    let g = OccupancyGrid::new(0.05);
    assert!(matches!(
        expected_map(&[], &[]),
        Err(ExpectedMapError::Weights(_))
    ));
    assert!(matches!(
        expected_map(&[&g, &g], &[1.0]),
        Err(ExpectedMapError::Weights(_))
    ));
    assert!(matches!(
        expected_map(&[&g], &[f64::INFINITY]),
        Err(ExpectedMapError::Weights(_))
    ));
    assert!(matches!(
        expected_map_dense(&[&g], &[0.0]),
        Err(ExpectedMapError::Weights(_))
    ));
}

/// Particle grids that share tiles the way a particle filter's do: each particle
/// copies an earlier one (or the base) and then writes a few cells.
/// Cell writes `(x, y, log-odds)`.
pub(crate) type Writes = Vec<(i32, i32, i8)>;

pub(crate) fn family(
    base_cells: &[(i32, i32, i8)],
    children: &[(usize, Writes)],
) -> Vec<OccupancyGrid> {
    let mut base = OccupancyGrid::new(0.05);
    for &(x, y, v) in base_cells {
        base.set_log_odds(cell(x, y), v);
    }
    let mut grids = vec![base];
    for (parent, writes) in children {
        let mut g = grids[parent % grids.len()].clone();
        for &(x, y, v) in writes {
            g.set_log_odds(cell(x, y), v);
        }
        grids.push(g);
    }
    grids
}

fn info_bits_eq(a: &GridInformation, b: &GridInformation) -> bool {
    a.entropy_bits.to_bits() == b.entropy_bits.to_bits()
        && a.information_bits.to_bits() == b.information_bits.to_bits()
        && a.mean_information.to_bits() == b.mean_information.to_bits()
        && a.observed_cells == b.observed_cells
}

#[test]
fn em_bits_do_not_depend_on_the_thread_count() {
    let base = room_map(&[Pose2::new(-1.0, -0.5, 0.0)]);
    let mut particles = Vec::new();
    for i in 0..12 {
        let mut g = base.clone();
        let p = Pose2::new(1.0 + 0.01 * i as f64, 0.8, 0.5 - 0.003 * i as f64);
        g.insert_scan(&p, &room_scan(&p, 4.0), &BeamModel::default());
        particles.push(g);
    }
    let refs: Vec<&OccupancyGrid> = particles.iter().collect();
    let weights: Vec<f64> = (0..12).map(|i| 1.0 / (1.0 + i as f64)).collect();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let (em, stats) = expected_map(&refs, &weights).unwrap();
                let info = em.information(EntropyRegion::AllocatedTiles);
                let bits: Vec<u32> = em.cells().map(|(_, p)| p.to_bits()).collect();
                (bits, stats, info)
            })
    };
    let (bits1, stats1, info1) = run(1);
    let (bits4, stats4, info4) = run(4);
    assert_eq!(stats1, stats4);
    assert!(bits1 == bits4);
    assert!(info_bits_eq(&info1, &info4), "{info1:?} {info4:?}");
    // The second scan sees the whole room: only the base's tiles are shared.
    assert_eq!(stats1.tile_references, 12 * base.allocated_tiles());
    assert!(stats1.distinct_tiles_visited <= stats1.tile_references);
}

pub(crate) fn cells_strategy(span: i32, max: usize) -> impl Strategy<Value = Writes> {
    proptest::collection::vec((-span..span, -span..span, any::<i8>()), 0..max)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn fast_em_equals_dense_em(
        base in cells_strategy(100, 300),
        children in proptest::collection::vec((0usize..8, cells_strategy(180, 40)), 0..7),
        raw_weights in proptest::collection::vec(prop_oneof![Just(0.0f64), 0.0f64..1.0], 8),
    ) {
        let grids = family(&base, &children);
        let refs: Vec<&OccupancyGrid> = grids.iter().collect();
        let mut weights = raw_weights[..grids.len()].to_vec();
        weights[0] += 1e-3;
        let (fast, stats) = expected_map(&refs, &weights).unwrap();
        let dense = expected_map_dense(&refs, &weights).unwrap();
        let distinct: usize = {
            // Particles of weight 0 are skipped.
            let mut ptrs: Vec<(TileIndex, *const _)> = grids
                .iter()
                .zip(&weights)
                .filter(|(_, w)| **w > 0.0)
                .map(|(g, _)| g)
                .flat_map(|g| g.tiles().map(|(t, a)| (t, std::sync::Arc::as_ptr(a))))
                .collect();
            ptrs.sort();
            ptrs.dedup();
            ptrs.len()
        };
        prop_assert_eq!(stats.distinct_tiles_visited, distinct);
        for (t, _) in fast.tiles() {
            prop_assert!(dense.tile(t).is_some());
        }
        for (c, p) in dense.cells() {
            prop_assert!((fast.p(c) - p).abs() < 1e-6, "{:?}: {} vs {}", c, fast.p(c), p);
        }
        let (fi, di) = (
            fast.information(EntropyRegion::AllocatedTiles),
            dense.information(EntropyRegion::AllocatedTiles),
        );
        prop_assert!((fi.information_bits - di.information_bits).abs() < 1e-3);
        if let Some(rect) = dense.tile_bounds() {
            let (fr, dr) = (
                fast.information(EntropyRegion::Rect(rect)),
                dense.information(EntropyRegion::Rect(rect)),
            );
            prop_assert_eq!(fr.region_cells, dr.region_cells);
            prop_assert!((fr.entropy_bits - dr.entropy_bits).abs() < 1e-3);
        }
    }

    #[test]
    fn information_is_non_negative_and_mean_information_is_bounded(
        cells in cells_strategy(200, 400),
    ) {
        let grids = family(&cells, &[]);
        let info = grid_information(&grids[0], EntropyRegion::AllocatedTiles);
        prop_assert!(info.information_bits >= 0.0);
        prop_assert!((0.0..=1.0).contains(&info.mean_information));
        prop_assert!(info.entropy_bits <= info.region_cells as f64 + 1e-9);
        prop_assert!(info.observed_cells <= info.region_cells);
        let (em, _) = expected_map(&[&grids[0]], &[1.0]).unwrap();
        let em_info = em.information(EntropyRegion::AllocatedTiles);
        prop_assert!(em_info.information_bits >= 0.0);
        prop_assert!((0.0..=1.0).contains(&em_info.mean_information));
        prop_assert_eq!(em_info.observed_cells, info.observed_cells);
    }

    #[test]
    fn padding_with_unknown_cells_raises_h_but_not_i_or_mi(
        cells in cells_strategy(100, 300),
        far in (300i32..2000, -2000i32..2000),
        margin in 1i32..500,
    ) {
        let grid = family(&cells, &[]).remove(0);
        let before = grid_information(&grid, EntropyRegion::AllocatedTiles);

        // Write and reset a far cell: its tile is allocated but stays unknown.
        let mut padded = grid.clone();
        padded.set_log_odds(cell(far.0, far.1), 90);
        padded.set_log_odds(cell(far.0, far.1), 0);
        prop_assert_eq!(padded.allocated_tiles(), grid.allocated_tiles() + 1);
        let after = grid_information(&padded, EntropyRegion::AllocatedTiles);
        prop_assert_eq!(after.information_bits, before.information_bits);
        prop_assert_eq!(after.mean_information, before.mean_information);
        prop_assert_eq!(after.observed_cells, before.observed_cells);
        prop_assert!((after.entropy_bits - before.entropy_bits - TILE_CELLS as f64).abs() < 1e-6);

        // A larger rectangle around the same map.
        let inner = CellRect { min: cell(-100, -100), max: cell(99, 99) };
        let outer = CellRect {
            min: cell(-100 - margin, -100 - margin),
            max: cell(99 + margin, 99 + margin),
        };
        let small = grid_information(&grid, EntropyRegion::Rect(inner));
        let large = grid_information(&grid, EntropyRegion::Rect(outer));
        prop_assert_eq!(small.information_bits, large.information_bits);
        prop_assert_eq!(small.mean_information, large.mean_information);
        let added = (large.region_cells - small.region_cells) as f64;
        prop_assert!(added > 0.0);
        prop_assert!((large.entropy_bits - small.entropy_bits - added).abs() < 1e-6);
    }
}

#[test]
fn an_empty_map_has_no_information() {
    // Property (i).
    let grid = OccupancyGrid::new(0.05);
    let info = grid_information(&grid, EntropyRegion::AllocatedTiles);
    assert_eq!(info.information_bits, 0.0);
    assert_eq!(info.mean_information, 0.0);
    assert_eq!(info.observed_cells, 0);
    assert_eq!(info.region_cells, 0);
    assert_eq!(info.entropy_bits, 0.0);
    let rect = CellRect {
        min: cell(-10, -10),
        max: cell(9, 9),
    };
    let info = grid_information(&grid, EntropyRegion::Rect(rect));
    assert_eq!((info.information_bits, info.mean_information), (0.0, 0.0));
    assert_eq!(info.entropy_bits, 400.0);

    // Allocated but unknown tiles, and the EM of empty particles, are empty too.
    let mut touched = OccupancyGrid::new(0.05);
    touched.set_log_odds(cell(5, 5), 30);
    touched.set_log_odds(cell(5, 5), 0);
    let info = grid_information(&touched, EntropyRegion::AllocatedTiles);
    assert_eq!((info.information_bits, info.mean_information), (0.0, 0.0));
    let (em, _) = expected_map(&[&touched, &grid], &[0.4, 0.6]).unwrap();
    let info = em.information(EntropyRegion::AllocatedTiles);
    assert_eq!((info.information_bits, info.mean_information), (0.0, 0.0));
    assert_eq!(info.entropy_bits, TILE_CELLS as f64);
}

#[test]
fn aligned_observations_give_a_higher_mi_than_misaligned_ones() {
    // Property (iv), fig. 5(c)–(d): two scans of a square room fused with the right
    // poses, or with the second one placed 0.3 m off.
    let first = Pose2::new(-1.0, -0.5, 0.0);
    let second = Pose2::new(1.0, 0.8, 0.5);
    let model = BeamModel::default();
    let scan2 = room_scan(&second, 4.0);

    let alone = room_map(&[first]);
    let mut aligned = alone.clone();
    aligned.insert_scan(&second, &scan2, &model);
    let mut misaligned = alone.clone();
    misaligned.insert_scan(&Pose2::new(1.3, 0.8, 0.5), &scan2, &model);

    let mi =
        |g: &OccupancyGrid| grid_information(g, EntropyRegion::AllocatedTiles).mean_information;
    let (mi_alone, mi_aligned, mi_misaligned) = (mi(&alone), mi(&aligned), mi(&misaligned));
    assert!(
        mi_aligned > mi_misaligned + 0.005,
        "aligned {mi_aligned} vs misaligned {mi_misaligned}"
    );
    assert!(
        mi_aligned > mi_alone,
        "aligned {mi_aligned} vs alone {mi_alone}"
    );

    // The same holds in an EM: two particles that disagree by 0.3 m blur it.
    let second_at = |p: Pose2| {
        let mut g = alone.clone();
        g.insert_scan(&p, &scan2, &model);
        g
    };
    let (good_a, good_b) = (second_at(second), second_at(second));
    let bad = second_at(Pose2::new(1.3, 0.8, 0.5));
    let emmi = |a: &OccupancyGrid, b: &OccupancyGrid| {
        let (em, _) = expected_map(&[a, b], &[1.0, 1.0]).unwrap();
        em.information(EntropyRegion::AllocatedTiles)
            .mean_information
    };
    assert!(emmi(&good_a, &good_b) > emmi(&good_a, &bad) + 0.005);
}

// ---------------------------------------------------------------- Appendix A

/// MI of a circular world of radius `z` seen once from its centre with the inverse
/// sensor model of eq. (13), on a grid of `resolution` metres.
fn appendix_a_grid_mi(z: f64, sigma: f64, resolution: f64) -> f64 {
    let mut grid = OccupancyGrid::new(resolution);
    let reach = z + sigma * 4f64.ln().sqrt();
    let n = (reach / resolution).ceil() as i32 + 1;
    for y in -n..n {
        for x in -n..n {
            let c = cell(x, y);
            let [wx, wy] = grid.world_from_cell(c);
            let rho = wx.hypot(wy);
            if rho <= reach {
                let p = (-(rho - z).powi(2) / (2.0 * sigma * sigma)).exp();
                grid.set_log_odds(c, log_odds_from_probability(p));
            }
        }
    }
    grid_information(&grid, EntropyRegion::AllocatedTiles).mean_information
}

/// Eq. (15) by numerical integration, with `p` seen through the same `i8` cells as
/// the grid (so the comparison isolates the effect of the resolution).
fn appendix_a_limit(z: f64, sigma: f64) -> f64 {
    let reach = z + sigma * 4f64.ln().sqrt();
    let steps = 200_000;
    let d = reach / steps as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..steps {
        let rho = (i as f64 + 0.5) * d;
        let v = log_odds_from_probability((-(rho - z).powi(2) / (2.0 * sigma * sigma)).exp());
        if v != 0 {
            num += (1.0 - cell_entropy_bits(v)) * rho * d;
            den += rho * d;
        }
    }
    num / den
}

#[test]
fn appendix_a_mi_converges_to_its_limit_as_cells_shrink() {
    let (z, sigma) = (2.0, 0.1);
    let limit = appendix_a_limit(z, sigma);
    let fine = appendix_a_grid_mi(z, sigma, 0.01);
    let coarse = appendix_a_grid_mi(z, sigma, 0.10);
    assert!((fine - limit).abs() < 0.005, "fine {fine} vs limit {limit}");
    // Property (iii): from 1 to 10 cm the MI hardly moves.
    assert!(
        (coarse - fine).abs() < 0.03,
        "coarse {coarse} vs fine {fine}"
    );
}

// ---------------------------------------------------------------- Gaussians

#[test]
fn pose_fit_uses_the_circular_mean_across_pi() {
    let poses = [
        Pose2::new(1.0, 2.0, PI - 0.01),
        Pose2::new(1.2, 2.0, -PI + 0.01),
    ];
    let g = fit_pose_gaussian(&poses, &[1.0, 1.0]).unwrap();
    assert!((g.mean.theta.abs() - PI).abs() < 1e-9, "{}", g.mean.theta);
    assert!((g.cov[2][2] - 1e-4).abs() < 1e-12, "{}", g.cov[2][2]);
    assert!((g.mean.x - 1.1).abs() < 1e-12 && (g.cov[0][0] - 0.01).abs() < 1e-12);
    assert!(g.cov[0][2].abs() < 1e-12 + 0.1 * 0.01);
    let h = g.entropy_nats(DEFAULT_MIN_STD_DEV);
    assert!(h.is_finite());
    assert_eq!(
        h,
        gaussian_entropy_3d(&g.cov, DEFAULT_MIN_STD_DEV),
        "entropy_nats is eq. (12) of the fitted covariance"
    );
}

#[test]
fn weighted_2d_fit_and_its_997_area() {
    let points = [[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]];
    let g = fit_gaussian_2d(&points, &[1.0; 4]).unwrap();
    assert_eq!(g.mean, [1.0, 1.0]);
    assert_eq!(g.cov, [[1.0, 0.0], [0.0, 1.0]]);
    assert!((area_997(&g.cov) - PI * 11.6183).abs() < 1e-3);
    // A weight of zero removes a point.
    let g = fit_gaussian_2d(&points, &[1.0, 1.0, 0.0, 0.0]).unwrap();
    assert_eq!(g.mean, [1.0, 0.0]);
    assert_eq!(g.cov[1][1], 0.0);
    assert_eq!(g.area_997(), 0.0);
    assert!(fit_gaussian_2d(&points, &[1.0]).is_err());
}

//! Benchmark of the expected map: the dense particles × cells loop against the
//! shared-tile fast path (plus its EMMI), on 100 particle grids that share tiles the
//! way a Rao-Blackwellized particle filter's do.
//!
//! One base map of a 40 m × 40 m building (0.05 m cells) is built from synthetic scans
//! along a lawnmower path; each of 100 particles clones it and re-inserts the last few
//! scans at perturbed poses, so each owns a tenth or so of its tiles, as after a few
//! steps of divergence since the last resampling. Prints median times.
//!
//! `CARGO_TARGET_DIR=/work/target-info cargo bench -p emslam-core --bench expected_map`

use std::hint::black_box;
use std::time::{Duration, Instant};

use emslam_core::expected::{expected_map, expected_map_dense, expected_map_summary};
use emslam_core::grid::insert::BeamModel;
use emslam_core::grid::tiles::TILE_CELLS;
use emslam_core::information::EntropyRegion;
use emslam_core::{LaserScan, OccupancyGrid, Pose2};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const PARTICLES: usize = 100;
const RESOLUTION: f64 = 0.05;

/// Wall segments of a 40 m × 40 m building: outer walls and a 4 × 4 grid of rooms
/// with doorways on the robot's rows and columns.
fn walls() -> Vec<[f64; 4]> {
    let mut w = vec![
        [0.0, 0.0, 40.0, 0.0],
        [40.0, 0.0, 40.0, 40.0],
        [40.0, 40.0, 0.0, 40.0],
        [0.0, 40.0, 0.0, 0.0],
    ];
    for k in 1..4 {
        let c = 10.0 * k as f64;
        for room in 0..4 {
            let a = 10.0 * room as f64;
            // Vertical wall at x = c with a doorway 3..7 m into the room span.
            w.push([c, a, c, a + 3.0]);
            w.push([c, a + 7.0, c, a + 10.0]);
            // Horizontal wall at y = c with a doorway at 3..7 m.
            w.push([a, c, a + 3.0, c]);
            w.push([a + 7.0, c, a + 10.0, c]);
        }
    }
    // Some clutter in every room.
    for i in 0..4 {
        for j in 0..4 {
            let (x, y) = (10.0 * i as f64 + 1.5, 10.0 * j as f64 + 8.5);
            w.push([x, y, x + 1.0, y]);
            w.push([x + 1.0, y, x + 1.0, y - 0.6]);
        }
    }
    w
}

/// A 360-beam scan from `world_from_laser`, cast against `walls`.
fn cast(world_from_laser: &Pose2, walls: &[[f64; 4]]) -> LaserScan {
    let n = 360;
    let step = std::f64::consts::TAU / n as f64;
    let ranges = (0..n)
        .map(|i| {
            let a = world_from_laser.theta - std::f64::consts::PI + i as f64 * step;
            let (dx, dy) = (a.cos(), a.sin());
            let mut best = f64::INFINITY;
            for &[x0, y0, x1, y1] in walls {
                let (ex, ey) = (x1 - x0, y1 - y0);
                let den = dx * ey - dy * ex;
                if den.abs() < 1e-12 {
                    continue;
                }
                let (wx, wy) = (x0 - world_from_laser.x, y0 - world_from_laser.y);
                let t = (wx * ey - wy * ex) / den;
                let u = (wx * dy - wy * dx) / den;
                if t > 0.0 && (0.0..=1.0).contains(&u) {
                    best = best.min(t);
                }
            }
            best.min(81.9) as f32
        })
        .collect();
    LaserScan {
        angle_start: -std::f64::consts::PI,
        angle_step: step,
        ranges,
        no_return_range: 81.9,
    }
}

fn lawnmower() -> Vec<Pose2> {
    let mut poses = Vec::new();
    for (row, y) in [5.0, 15.0, 25.0, 35.0].into_iter().enumerate() {
        for k in 0..=30 {
            let x = if row % 2 == 0 {
                5.0 + k as f64
            } else {
                35.0 - k as f64
            };
            let heading = if row % 2 == 0 {
                0.0
            } else {
                std::f64::consts::PI
            };
            poses.push(Pose2::new(x, y, heading));
        }
    }
    poses
}

fn median(mut samples: Vec<Duration>) -> f64 {
    samples.sort();
    samples[samples.len() / 2].as_secs_f64() * 1e3
}

fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let samples = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            black_box(f());
            t0.elapsed()
        })
        .collect();
    median(samples)
}

fn main() {
    let walls = walls();
    let path = lawnmower();
    let base_model = BeamModel {
        max_usable_range: 15.0,
        ..BeamModel::default()
    };
    let mut base = OccupancyGrid::new(RESOLUTION);
    for p in &path {
        base.insert_scan(p, &cast(p, &walls), &base_model);
    }

    // Each particle re-inserts the last scans with its own pose error; a shorter
    // usable range stands for the local divergence since the last resampling.
    let local_model = BeamModel {
        max_usable_range: 6.0,
        ..BeamModel::default()
    };
    let recent = &path[path.len() - 3..];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let particles: Vec<OccupancyGrid> = (0..PARTICLES)
        .map(|_| {
            let mut g = base.clone();
            for true_pose in recent {
                let p = Pose2::new(
                    true_pose.x + rng.random_range(-0.1..0.1),
                    true_pose.y + rng.random_range(-0.1..0.1),
                    true_pose.theta + rng.random_range(-0.02..0.02),
                );
                g.insert_scan(&p, &cast(true_pose, &walls), &local_model);
            }
            g
        })
        .collect();
    let refs: Vec<&OccupancyGrid> = particles.iter().collect();
    let weights: Vec<f64> = (0..PARTICLES).map(|_| rng.random_range(0.5..1.5)).collect();

    let (em, stats) = expected_map(&refs, &weights).expect("valid particles");
    let per_particle = particles[0].allocated_tiles();
    let owned: f64 = particles
        .iter()
        .map(|g| {
            g.tiles()
                .filter(|(t, tile)| {
                    !base
                        .tile(*t)
                        .is_some_and(|b| std::sync::Arc::ptr_eq(b, tile))
                })
                .count() as f64
                / g.allocated_tiles() as f64
        })
        .sum::<f64>()
        / PARTICLES as f64;
    println!(
        "{PARTICLES} particles at {RESOLUTION} m: {} tiles each ({:.0} m²), {:.1} % owned; \
         {} tile references, {} distinct tiles read, {} EM tiles",
        per_particle,
        per_particle as f64 * TILE_CELLS as f64 * RESOLUTION * RESOLUTION,
        100.0 * owned,
        stats.tile_references,
        stats.distinct_tiles_visited,
        em.tile_count()
    );

    // How far the particles' own tiles are from the first particle's tile at the same
    // index, in the 8-cell chunks the fast path compares.
    let (mut chunks, mut differing) = (0u64, 0u64);
    let first = &particles[0];
    for g in &particles[1..] {
        for (t, tile) in g.tiles() {
            if let Some(r) = first.tile(t).filter(|r| !std::sync::Arc::ptr_eq(r, tile)) {
                for (a, b) in tile.cells().chunks(8).zip(r.cells().chunks(8)) {
                    chunks += 1;
                    differing += u64::from(a != b);
                }
            }
        }
    }
    println!(
        "unshared tiles differ from particle 0's in {:.1} % of their 8-cell chunks",
        100.0 * differing as f64 / chunks.max(1) as f64
    );

    let dense = expected_map_dense(&refs, &weights).expect("valid particles");
    let max_diff = dense
        .cells()
        .map(|(c, p)| (em.p(c) - p).abs())
        .fold(0.0f32, f32::max);
    let (fast_info, dense_info) = (
        em.information(EntropyRegion::AllocatedTiles),
        dense.information(EntropyRegion::AllocatedTiles),
    );
    println!(
        "check: max |fast − dense| = {max_diff:.2e}; EMI {:.1} vs {:.1} bits; EMMI {:.6} vs {:.6}",
        fast_info.information_bits,
        dense_info.information_bits,
        fast_info.mean_information,
        dense_info.mean_information
    );
    drop(dense);

    let dense_ms = time(5, || {
        let em = expected_map_dense(&refs, &weights).expect("valid particles");
        em.information(EntropyRegion::AllocatedTiles)
            .mean_information
    });
    let fast_em_ms = time(31, || {
        expected_map(&refs, &weights).expect("valid particles")
    });
    let emmi_ms = time(31, || em.information(EntropyRegion::AllocatedTiles));
    let fast_ms = time(31, || {
        let (em, _) = expected_map(&refs, &weights).expect("valid particles");
        em.information(EntropyRegion::AllocatedTiles)
            .mean_information
    });
    // What the filter's measures run at every step: the figures without storing the
    // expected map. Tiles every particle shares come from their remembered summaries
    // (computed by the calls above).
    let summary_ms = time(31, || {
        expected_map_summary(&refs, &weights).expect("valid particles")
    });
    let summary = expected_map_summary(&refs, &weights).expect("valid particles");
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    let fast_1t_ms = single.install(|| {
        time(31, || {
            let (em, _) = expected_map(&refs, &weights).expect("valid particles");
            em.information(EntropyRegion::AllocatedTiles)
                .mean_information
        })
    });

    let bytes = stats.distinct_tiles_visited * TILE_CELLS
        + em.tile_count() * TILE_CELLS * std::mem::size_of::<f32>();
    println!("dense EM + EMMI:         {dense_ms:9.2} ms (median of 5)");
    println!(
        "shared-tile EM + EMMI:   {fast_ms:9.2} ms (median of 31; EM {fast_em_ms:.2} ms, EMMI {emmi_ms:.2} ms), {} threads",
        rayon::current_num_threads()
    );
    println!("shared-tile, 1 thread:   {fast_1t_ms:9.2} ms");
    println!(
        "summary only (EMI, EMMI, Σ wᵢ I(mᵢ); no EM stored): {summary_ms:.2} ms (median of 31); \
         {} of {} tile indices answered from a tile's summary",
        summary.stats.summarized_tiles,
        em.tile_count()
    );
    println!(
        "speed-up: {:.1}× ({:.1}× on one thread)",
        dense_ms / fast_ms,
        dense_ms / fast_1t_ms
    );
    println!(
        "fast path reads {:.1} MB of particle tiles and writes {:.1} MB: {:.2} GB/s",
        (stats.distinct_tiles_visited * TILE_CELLS) as f64 / 1e6,
        (em.tile_count() * TILE_CELLS * 4) as f64 / 1e6,
        bytes as f64 / (fast_em_ms * 1e-3) / 1e9
    );
}

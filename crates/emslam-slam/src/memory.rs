//! How much map memory a mapping run will need, estimated before it starts from the
//! log's odometry and scans, so a run that cannot fit its
//! [`MemoryBudget`](emslam_core::grid::budget::MemoryBudget) is refused at once
//! rather than after an hour.
//!
//! The estimate lays every scan the filter would insert (one per update distance)
//! at its odometry pose on a coarse raster of the floor, and measures two areas: the
//! union of what the scans observe (the map every particle holds, shared
//! copy-on-write where the particles agree) and the mean area that a window of
//! [`WINDOW_SCANS`] consecutive scans observes (the tiles each particle has
//! rewritten since the last resampling and so holds a copy of its own). The run
//! then needs about
//!
//! `tile bytes × (map tiles + (particles − 1) × window tiles) + particles × slot bytes × bounding-box tiles`.
//!
//! It is an estimate, low where tiles are large (partly covered tiles are not
//! counted below the raster's 0.5 m), where odometry drifts, or where the filter
//! resamples rarely; the budget's own check during the run catches what it misses. It costs one coarse ray trace
//! per beam of the inserted scans, whatever the resolution.

use std::collections::HashMap;

use emslam_core::grid::budget::{SLOT_BYTES, TILE_BYTES};
use emslam_core::grid::raycast::trace_line;
use emslam_core::grid::tiles::{CellIndex, TILE_SIDE};
use emslam_core::{LaserScan, Pose2};

use crate::config::RbpfConfig;

/// Side of the raster cells that measure the observed area, metres, when the
/// grid's tiles are smaller than this (else the tiles themselves are the raster).
const AREA_CELL_M: f64 = 0.5;

/// Inserted scans whose union a particle is taken to hold a copy of its own.
///
/// Between two resamplings every particle writes its own copy of each tile it
/// touches, so at the peak it privately holds the tiles of every scan since the last
/// resampling (intel, 30 particles at 0.05 m: 26 resamplings in 3 289 updates, and
/// about 90 private tiles per particle at the peak, the union of some 20 scans'
/// tiles). How long that window is depends on the log; 20 scans is that measured one.
pub const WINDOW_SCANS: u32 = 20;

/// The map memory a run is estimated to need (a lower estimate, see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MemoryEstimate {
    /// Area the inserted scans observe together, m².
    pub observed_area_m2: f64,
    /// Mean area that [`WINDOW_SCANS`] consecutive inserted scans observe, m²: what
    /// each particle is taken to hold a copy of its own.
    pub window_area_m2: f64,
    /// Area of the bounding box of the observed area, m².
    pub bounding_box_m2: f64,
    /// Grid cells per m² at the configured resolution.
    pub cells_per_m2: f64,
    /// Particles.
    pub particles: usize,
    /// Scans laid on the raster (those the filter would insert).
    pub scans_used: usize,
    /// The estimate, bytes.
    pub bytes: f64,
}

impl MemoryEstimate {
    /// Bytes the same log would need with `particles` particles and cells of
    /// `resolution` metres (the areas stay, tile counts scale with the cell area).
    pub fn bytes_with(&self, particles: usize, resolution: f64) -> f64 {
        let tile_m2 = (TILE_SIDE as f64 * resolution).powi(2);
        let tiles = |area: f64| (area / tile_m2).ceil();
        let m = particles.max(1) as f64;
        TILE_BYTES as f64 * (tiles(self.observed_area_m2) + (m - 1.0) * tiles(self.window_area_m2))
            + m * SLOT_BYTES as f64 * tiles(self.bounding_box_m2)
    }

    /// The most particles that fit in `budget_bytes` at `resolution` (0 if none).
    pub fn particles_within(&self, budget_bytes: f64, resolution: f64) -> usize {
        let (mut lo, mut hi) = (0usize, self.particles.max(1));
        if self.bytes_with(hi, resolution) <= budget_bytes {
            return hi;
        }
        while lo + 1 < hi {
            let mid = (lo + hi) / 2;
            if self.bytes_with(mid, resolution) <= budget_bytes {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The finest of 0.001, 0.002, 0.0025, 0.005, 0.01, … 1 m at which the run's
    /// particles fit in `budget_bytes`, if any.
    pub fn resolution_within(&self, budget_bytes: f64) -> Option<f64> {
        let steps = [1.0, 2.0, 2.5, 5.0];
        (-3..=0)
            .flat_map(|e| steps.iter().map(move |s| s * 10f64.powi(e)))
            .filter(|&r| r <= 1.0)
            .find(|&r| self.bytes_with(self.particles, r) <= budget_bytes)
    }
}

/// Estimates the map memory of mapping `scans` (`odom_from_robot`,
/// `robot_from_laser`, scan, in the order the filter gets them) with `config`.
pub fn estimate_memory<'a>(
    scans: impl IntoIterator<Item = (Pose2, Pose2, &'a LaserScan)>,
    config: &RbpfConfig,
) -> MemoryEstimate {
    let resolution = config.grid.resolution;
    let tile_m = TILE_SIDE as f64 * resolution;
    let cell_m = tile_m.max(AREA_CELL_M);
    let model = config.grid.beam_model();
    // Raster cell → the last scan that saw it, so each scan's own area is counted
    // in the same pass as the union.
    let mut seen: HashMap<CellIndex, u32> = HashMap::new();
    let mut scan_cells_total = 0usize;
    let mut scans_used = 0u32;
    let mut last: Option<Pose2> = None;
    let raster = |p: [f64; 2]| CellIndex {
        x: (p[0] / cell_m).floor().clamp(-1e9, 1e9) as i32,
        y: (p[1] / cell_m).floor().clamp(-1e9, 1e9) as i32,
    };
    for (odom_from_robot, robot_from_laser, scan) in scans {
        if let Some(prev) = last {
            let d = prev.between(&odom_from_robot);
            if d.translation_norm() < config.update.linear && d.theta.abs() < config.update.angular
            {
                continue;
            }
        }
        let world_from_laser = odom_from_robot * robot_from_laser;
        if !world_from_laser.is_finite() {
            continue;
        }
        last = Some(odom_from_robot);
        scans_used += 1;
        // One stamp per window: a cell counts once per window it is seen in.
        let stamp = scans_used.div_ceil(WINDOW_SCANS);
        let origin = raster([world_from_laser.x, world_from_laser.y]);
        let mut visit = |c: CellIndex| {
            let slot = seen.entry(c).or_insert(0);
            if *slot != stamp {
                *slot = stamp;
                scan_cells_total += 1;
            }
        };
        visit(origin);
        for (bearing, r) in scan.beams() {
            let Some((reach, _)) = model.beam_reach(scan, r) else {
                continue;
            };
            let end =
                world_from_laser.transform_point([reach * bearing.cos(), reach * bearing.sin()]);
            let end = raster(end);
            trace_line(origin, end, &mut visit);
            visit(end);
        }
    }
    let cell_m2 = cell_m * cell_m;
    let observed_area_m2 = seen.len() as f64 * cell_m2;
    let window_area_m2 = if scans_used > 0 {
        scan_cells_total as f64 / f64::from(scans_used.div_ceil(WINDOW_SCANS)) * cell_m2
    } else {
        0.0
    };
    let bounding_box_m2 = if seen.is_empty() {
        0.0
    } else {
        let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for c in seen.keys() {
            (x0, y0, x1, y1) = (x0.min(c.x), y0.min(c.y), x1.max(c.x), y1.max(c.y));
        }
        (f64::from(x1 - x0) + 1.0) * (f64::from(y1 - y0) + 1.0) * cell_m2
    };
    let mut estimate = MemoryEstimate {
        observed_area_m2,
        window_area_m2,
        bounding_box_m2,
        cells_per_m2: 1.0 / (resolution * resolution),
        particles: config.particles,
        scans_used: scans_used as usize,
        bytes: 0.0,
    };
    estimate.bytes = estimate.bytes_with(config.particles, resolution);
    estimate
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::tests::box_scan;

    #[test]
    fn one_room_scanned_from_one_place() {
        let scan = box_scan();
        let config = RbpfConfig {
            particles: 10,
            ..RbpfConfig::default()
        };
        let e = estimate_memory(
            (0..5).map(|_| (Pose2::IDENTITY, Pose2::IDENTITY, &scan)),
            &config,
        );
        // Standing still: one scan is inserted; the 6 m room covers about 36 m²
        // (in 3.2 m tiles at 0.05 m: a 3 × 3 block around the centre at least).
        assert_eq!(e.scans_used, 1);
        assert!((36.0..=4.0 * 36.0).contains(&e.observed_area_m2), "{e:?}");
        assert_eq!(e.window_area_m2, e.observed_area_m2);
        assert!(e.bytes > 10.0 * TILE_BYTES as f64);
        // Finer cells need more, fewer particles less.
        assert!(e.bytes_with(10, 0.01) > e.bytes);
        assert!(e.bytes_with(1, 0.05) < e.bytes);
        assert_eq!(e.particles_within(e.bytes, 0.05), 10);
        assert!(e.particles_within(e.bytes / 3.0, 0.05) < 10);
        let r = e.resolution_within(e.bytes / 3.0).unwrap();
        assert!(r > 0.05 && e.bytes_with(10, r) <= e.bytes / 3.0, "{r}");
        assert_eq!(e.resolution_within(1.0), None);
    }
}

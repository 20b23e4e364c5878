//! Benchmark of [`emslam_slam::uncertainty::measure`] on a real log: the filter maps
//! the log (default configuration, as `emslam map` does) and every uncertainty
//! measure is computed after every filter update, as `emslam map --metrics-every 1`
//! does. Prints the CPU time of the measures against the CPU time of the mapping.
//!
//! CPU time (summed over the process's threads, from `/proc/self/task/*/schedstat`)
//! rather than wall time, because the machines this runs on are shared: a process
//! that waits for a core does not accumulate CPU time, so the ratio stays meaningful
//! when other work runs beside it.
//!
//! `cargo bench -p emslam-slam --bench measure -- [LOG] [--updates N]`; LOG defaults
//! to intel from the shared data folder (`$EMSLAM_DATA`, else `../shared/data` from
//! the repository root). Without the data it prints why and exits.

use std::path::{Path, PathBuf};
use std::time::Instant;

use emslam_core::OccupancyGrid;
use emslam_core::expected::expected_map_summary;
use emslam_core::grid::tiles::TILE_CELLS;
use emslam_io::carmen::{ReadOptions, read_log};
use emslam_slam::uncertainty::{UncertaintyConfig, measure};
use emslam_slam::{MappingSession, RbpfConfig};

/// CPU time of every thread of this process so far, nanoseconds.
fn process_cpu_ns() -> u64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0;
    };
    tasks
        .filter_map(|t| t.ok())
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn default_log() -> PathBuf {
    let data = std::env::var_os("EMSLAM_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    );
    data.join("intel/intel.clf.bz2")
}

fn main() {
    let mut log_path = None;
    let mut max_updates = usize::MAX;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--updates" => {
                max_updates = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .expect("--updates takes a number")
            }
            // cargo bench passes --bench to every bench binary.
            "--bench" => {}
            other => log_path = Some(PathBuf::from(other)),
        }
    }
    let log_path = log_path.unwrap_or_else(default_log);
    if !log_path.exists() {
        println!("skipped: no log at {}", log_path.display());
        return;
    }
    let options = ReadOptions {
        keep_file_order: true,
        ..ReadOptions::default()
    };
    let log = read_log(&log_path, &options).expect("a readable CARMEN log");
    let config = UncertaintyConfig::default();
    let mut session = MappingSession::new(RbpfConfig::default()).expect("default configuration");

    let (cpu0, wall0) = (process_cpu_ns(), Instant::now());
    let mut measure_cpu = Vec::new();
    let mut measure_wall = Vec::new();
    let mut distinct_tiles = Vec::new();
    let mut last = None;
    let mut sharing = Vec::new();
    for laser in &log.lasers {
        let report = session.process(laser.odom_from_robot, laser.robot_from_laser, &laser.scan);
        if report.update.is_none() {
            continue;
        }
        let (c, w) = (process_cpu_ns(), Instant::now());
        let m = measure(session.filter(), &config).expect("measurable particles");
        measure_wall.push(w.elapsed().as_secs_f64() * 1e3);
        measure_cpu.push((process_cpu_ns() - c) as f64 * 1e-6);
        distinct_tiles.push(m.em_distinct_tiles as f64);
        if measure_cpu.len() % 100 == 0 {
            // Outside the timed part: how much of the map the particles share.
            let particles = session.filter().particles();
            let grids: Vec<&OccupancyGrid> = particles.iter().map(|p| &p.grid).collect();
            let raw: Vec<f64> = particles.iter().map(|p| p.log_weight.exp()).collect();
            let s = expected_map_summary(&grids, &raw).expect("measurable particles");
            // Indices where every particle's tile holds the same cells, whether
            // or not it is the same tile.
            let mut same_cells = 0;
            if let Some(first) = grids.first() {
                for (t, tile) in first.tiles() {
                    if grids
                        .iter()
                        .all(|g| g.tile(t).is_some_and(|o| o.cells() == tile.cells()))
                    {
                        same_cells += 1;
                    }
                }
            }
            sharing.push((
                m.joint_map_region_cells / TILE_CELLS as u64,
                s.stats.distinct_tiles_visited,
                s.stats.summarized_tiles,
                same_cells,
            ));
        }
        last = Some(m);
        if measure_cpu.len() >= max_updates {
            break;
        }
    }
    let total_cpu_s = (process_cpu_ns() - cpu0) as f64 * 1e-9;
    let wall_s = wall0.elapsed().as_secs_f64();
    let measures_cpu_s: f64 = measure_cpu.iter().sum::<f64>() * 1e-3;
    let mapping_cpu_s = total_cpu_s - measures_cpu_s;
    let updates = measure_cpu.len();
    println!(
        "{}: {updates} updates, {} particles, {} threads, {wall_s:.1} s wall",
        log_path.display(),
        session.filter().particles().len(),
        rayon::current_num_threads()
    );
    println!(
        "CPU: mapping {mapping_cpu_s:.2} s, measures {measures_cpu_s:.2} s \
         ({:.1} % of mapping)",
        100.0 * measures_cpu_s / mapping_cpu_s
    );
    println!(
        "per update: measures {:.3} ms CPU (median; mean {:.3}), {:.3} ms wall (median); \
         {:.0} distinct tiles (median)",
        median(&mut measure_cpu.clone()),
        measures_cpu_s * 1e3 / updates.max(1) as f64,
        median(&mut measure_wall),
        median(&mut distinct_tiles)
    );
    for (i, (indices, distinct, summarized, same)) in sharing.iter().enumerate() {
        println!(
            "update {}: {indices} tile indices, {distinct} distinct tiles, \
             {summarized} indices held through one tile by every particle, \
             {same} where every particle's tile holds the same cells",
            100 * (i + 1)
        );
    }
    if let Some(m) = last {
        println!(
            "last: EMI {:e} bits, EMMI {:e}, N_obs {}, joint {:e} nats, path {:e} nats",
            m.emi_bits, m.emmi, m.em_observed_cells, m.joint_entropy_nats, m.path_entropy_nats
        );
    }
}

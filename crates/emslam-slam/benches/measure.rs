//! What every uncertainty measure at every filter update costs next to the mapping,
//! on real logs: the filter maps each log (default configuration, as `emslam map`
//! does) and after every update a [`Measurer`] computes every measure (EMI, EMMI,
//! joint and path entropies, N_eff, particle area), as `emslam map --metrics-every 1`
//! does.
//!
//! Per log it prints the CPU time of the mapping, of the measures and their ratio,
//! the cost per update, and how it evolves as the map grows (the run cut in fifths:
//! map area and tile indices, the particles' disagreement — distinct tiles and the
//! cells weighed one by one because tiles differ there —, cost per update and per
//! million weighed cells).
//! `--stateless` also times [`measure`] on the same particle sets, right after the
//! measurer (so on tiles the measurer has just brought into the caches: a lower bound
//! for whatever the measurer does; today both run the same pass); `--check K` compares
//! the EMI and
//! EMMI with the dense textbook loop every K updates and prints the largest relative
//! difference. Neither enters the mapping or measure times.
//!
//! CPU time (summed over the process's threads, from `/proc/self/task/*/schedstat`)
//! rather than wall time, because the machines this runs on are shared: a process
//! that waits for a core does not accumulate CPU time, so the ratio stays meaningful
//! when other work runs beside it.
//!
//! `--repeat N:K` instead stops after update N and times K passes of the expected map
//! on its particles with each build of the pass the processor runs, in turn: the
//! figures to compare builds with (and, run in turn, two commits' passes).
//!
//! `cargo bench -p emslam-slam --bench measure -- [LOG ...] [--updates N] [--stateless]
//! [--check K] [--repeat N:K]`; LOG defaults to intel from the shared data folder
//! (`$EMSLAM_DATA`, else `../shared/data` from the repository root), a bare name such
//! as `aces` or `fr-clinic` stands for the one CARMEN log in that folder of it, and a
//! missing log is reported and skipped. `sim:NAME` or `sim:NAME:LAPS` maps a built-in
//! scenario of the simulator instead (`loop`, `rooms`, `branches`; the path driven
//! LAPS times), which needs no data: in `sim:loop:2` the second lap adds no area, so it
//! shows what the cost does while the map stops growing.

use std::path::{Path, PathBuf};
use std::time::Instant;

use emslam_core::expected::{Kernel, expected_map_dense, expected_map_summary_with};
use emslam_core::information::EntropyRegion;
use emslam_core::{LaserScan, OccupancyGrid, Pose2};
use emslam_io::carmen::{ReadOptions, read_log};
use emslam_sim::{BUILTIN_WORLDS, Scenario, simulate};
use emslam_slam::uncertainty::{Measurer, UncertaintyConfig, measure};
use emslam_slam::{MappingSession, Rbpf, RbpfConfig};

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

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn data_dir() -> PathBuf {
    std::env::var_os("EMSLAM_DATA").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        PathBuf::from,
    )
}

/// One measured update.
struct Sample {
    measure_ms: f64,
    stateless_ms: f64,
    observed_m2: f64,
    distinct_tiles: f64,
    tile_indices: f64,
    weighed_cells: f64,
}

struct Options {
    max_updates: usize,
    stateless: bool,
    check_every: usize,
    /// `--repeat N:K`: after update N, K expected-map passes on its particles.
    repeat: Option<(usize, usize)>,
}

/// One laser reading to map: odometry, where the laser sits, the scan.
struct Reading {
    odom_from_robot: Pose2,
    robot_from_laser: Pose2,
    scan: LaserScan,
}

/// The readings of a CARMEN log, in file order.
fn log_readings(path: &Path) -> Vec<Reading> {
    let read = ReadOptions {
        keep_file_order: true,
        ..ReadOptions::default()
    };
    let log = read_log(path, &read).expect("a readable CARMEN log");
    log.lasers
        .into_iter()
        .map(|l| Reading {
            odom_from_robot: l.odom_from_robot,
            robot_from_laser: l.robot_from_laser,
            scan: l.scan,
        })
        .collect()
}

/// The readings of a built-in scenario of the simulator, driven `laps` times round
/// its path (the time cap grows with it); `None` for a name that is not built in.
fn simulated_readings(name: &str, laps: u32) -> Option<Vec<Reading>> {
    let mut scenario = Scenario::builtin(name)?;
    scenario.path.laps = laps;
    scenario.duration_s *= f64::from(laps);
    let run = simulate(&scenario).expect("a built-in scenario simulates");
    let readings = run
        .steps
        .into_iter()
        .map(|s| Reading {
            odom_from_robot: s.odom_from_robot,
            robot_from_laser: s.robot_from_laser,
            scan: s.scan,
        })
        .collect();
    Some(readings)
}

fn run(name: &str, readings: &[Reading], options: &Options) {
    let config = UncertaintyConfig::default();
    let mut session = MappingSession::new(RbpfConfig::default()).expect("default configuration");
    let mut measurer = Measurer::new(config).expect("default configuration");

    let wall = Instant::now();
    let (mut mapping_ns, mut measure_ns) = (0u64, 0u64);
    let mut samples: Vec<Sample> = Vec::new();
    let mut worst_relative = (0.0f64, 0.0f64);
    let mut checks = 0;
    for laser in readings {
        let c = process_cpu_ns();
        let report = session.process(laser.odom_from_robot, laser.robot_from_laser, &laser.scan);
        mapping_ns += process_cpu_ns() - c;
        if report.update.is_none() {
            continue;
        }
        let c = process_cpu_ns();
        let m = measurer
            .measure(session.filter())
            .expect("measurable particles");
        let dt = process_cpu_ns() - c;
        measure_ns += dt;
        let stateless_ms = if options.stateless {
            let c = process_cpu_ns();
            let s = measure(session.filter(), &config).expect("measurable particles");
            let dt = process_cpu_ns() - c;
            assert_eq!(s.em_observed_cells, m.em_observed_cells);
            // The measurer keeps the path walk between updates; a fresh one walks
            // the tree: the same figures, bit for bit.
            assert_eq!(s.path_entropy_nats.to_bits(), m.path_entropy_nats.to_bits());
            assert_eq!(
                s.path_entropy_xy_nats.to_bits(),
                m.path_entropy_xy_nats.to_bits()
            );
            assert_eq!(s.path_updates, m.path_updates);
            dt as f64 * 1e-6
        } else {
            f64::NAN
        };
        samples.push(Sample {
            measure_ms: dt as f64 * 1e-6,
            stateless_ms,
            observed_m2: m.em_area_m2,
            distinct_tiles: m.em_distinct_tiles as f64,
            weighed_cells: m.em_weighed_cells as f64,
            tile_indices: m.joint_map_region_cells as f64 / 4096.0,
        });
        if options.check_every > 0 && samples.len().is_multiple_of(options.check_every) {
            let particles = session.filter().particles();
            let grids: Vec<&OccupancyGrid> = particles.iter().map(|p| &p.grid).collect();
            let dense = expected_map_dense(&grids, &session.filter().weights())
                .expect("measurable particles")
                .information(EntropyRegion::AllocatedTiles);
            let rel = |a: f64, b: f64| ((a - b) / b).abs();
            worst_relative.0 = worst_relative
                .0
                .max(rel(m.emi_bits, dense.information_bits));
            worst_relative.1 = worst_relative.1.max(rel(m.emmi, dense.mean_information));
            checks += 1;
        }
        if let Some((at, passes)) = options.repeat
            && samples.len() == at
        {
            repeat_pass(name, at, passes, session.filter());
            return;
        }
        if samples.len() >= options.max_updates {
            break;
        }
    }
    let (mapping_s, measures_s) = (mapping_ns as f64 * 1e-9, measure_ns as f64 * 1e-9);
    let updates = samples.len();
    println!(
        "{name}: {updates} updates, {} particles, {} threads, {} kernel, {:.1} s wall",
        session.filter().particles().len(),
        rayon::current_num_threads(),
        emslam_core::expected::kernel_build(),
        wall.elapsed().as_secs_f64()
    );
    let per_update: Vec<f64> = samples.iter().map(|s| s.measure_ms).collect();
    println!(
        "  CPU: mapping {mapping_s:.2} s, measures {measures_s:.2} s = {:.1} % of mapping; \
         per update {:.3} ms median, {:.3} ms mean (mapping {:.3} ms mean)",
        100.0 * measures_s / mapping_s,
        median(&per_update),
        mean(&per_update),
        mapping_s * 1e3 / updates.max(1) as f64,
    );
    if options.stateless {
        let s: Vec<f64> = samples.iter().map(|s| s.stateless_ms).collect();
        println!(
            "  stateless measure on the same particle sets: {:.3} ms median, {:.3} ms mean \
             per update = {:.1} % of mapping",
            median(&s),
            mean(&s),
            100.0 * s.iter().sum::<f64>() * 1e-3 / mapping_s
        );
    }
    if checks > 0 {
        println!(
            "  against the dense loop at {checks} updates: largest relative difference \
             EMI {:.1e}, EMMI {:.1e}",
            worst_relative.0, worst_relative.1
        );
    }
    // What the cost follows: per fifth of the run, the map's size (observed area,
    // tile indices), the particles' disagreement (distinct tiles, cells weighed one
    // by one) and the cost per update and per million weighed cells.
    println!(
        "  {:>6} {:>12} {:>10} {:>10} {:>14} {:>14} {:>12}",
        "fifth",
        "observed m²",
        "indices",
        "distinct",
        "weighed cells",
        "measure ms/upd",
        "ms/M weighed"
    );
    let fifth = updates.div_ceil(5).max(1);
    for (i, part) in samples.chunks(fifth).enumerate() {
        let f = |g: fn(&Sample) -> f64| mean(&part.iter().map(g).collect::<Vec<_>>());
        println!(
            "  {:>6} {:>12.0} {:>10.0} {:>10.0} {:>14.0} {:>14.3} {:>12.2}",
            i + 1,
            f(|s| s.observed_m2),
            f(|s| s.tile_indices),
            f(|s| s.distinct_tiles),
            f(|s| s.weighed_cells),
            f(|s| s.measure_ms),
            1e6 * f(|s| s.measure_ms) / f(|s| s.weighed_cells).max(1.0)
        );
    }
}

/// `passes` expected-map passes ([`expected_map_summary_with`], what the measures
/// spend most of their time in) on the particles after update `at` with every build
/// of the pass the processor runs, the builds taking turns pass by pass (so that the
/// machine's drift falls on all of them alike), each pass timed on its own.
///
/// The mapping is deterministic, so two builds of the bench (two commits, say) also
/// reach the same particles and can be compared on them, run in turn.
fn repeat_pass(name: &str, at: usize, passes: usize, filter: &Rbpf) {
    let grids: Vec<&OccupancyGrid> = filter.particles().iter().map(|p| &p.grid).collect();
    let weights = filter.weights();
    let kernels = Kernel::available();
    let mut ms = vec![Vec::with_capacity(passes); kernels.len()];
    let mut emi = None;
    for pass in 0..passes {
        for turn in 0..kernels.len() {
            // Each build follows each other in turn, not always the same one.
            let k = (pass + turn) % kernels.len();
            let c = process_cpu_ns();
            let summary = expected_map_summary_with(kernels[k], &grids, &weights)
                .expect("measurable particles");
            ms[k].push((process_cpu_ns() - c) as f64 * 1e-6);
            let bits = summary.information.information_bits.to_bits();
            assert_eq!(*emi.get_or_insert(bits), bits, "the builds disagree");
        }
    }
    let chosen = Kernel::chosen();
    let chosen_ms = kernels
        .iter()
        .position(|&k| k == chosen)
        .map_or(f64::NAN, |i| median(&ms[i]));
    println!(
        "{name}: expected-map passes on update {at}'s particles, {passes} per build, in turn \
         (EMI {:.6} bits from every build, bit for bit):",
        f64::from_bits(emi.unwrap_or(0))
    );
    for (kernel, ms) in kernels.iter().zip(&ms) {
        let median = median(ms);
        let (fastest, slowest) = ms.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &m| {
            (lo.min(m), hi.max(m))
        });
        println!(
            "  {:>12}: {:.3} ms of CPU per pass median ({fastest:.3}–{slowest:.3}), \
             {:.3} times the {}'s",
            kernel.name(),
            median,
            median / chosen_ms,
            chosen.name()
        );
    }
}

/// The log a bare name stands for: the one CARMEN log (`*.clf`, `*.clf.gz`,
/// `*.clf.bz2`) in that folder of the shared data (`intel`, `fr-clinic`), unless the
/// name is itself a path.
fn log_named(name: &Path) -> Option<PathBuf> {
    if name.exists() || name.components().count() != 1 {
        return None;
    }
    let mut logs = std::fs::read_dir(data_dir().join(name))
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p.to_string_lossy();
            [".clf", ".clf.gz", ".clf.bz2"]
                .iter()
                .any(|x| n.ends_with(x))
        });
    let log = logs.next()?;
    logs.next().is_none().then_some(log)
}

fn main() {
    let mut logs = Vec::new();
    let mut options = Options {
        max_updates: usize::MAX,
        stateless: false,
        check_every: 0,
        repeat: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--updates" => {
                options.max_updates = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .expect("--updates takes a number")
            }
            "--check" => {
                options.check_every = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .expect("--check takes a number")
            }
            "--stateless" => options.stateless = true,
            "--repeat" => {
                options.repeat = args
                    .next()
                    .and_then(|r| {
                        let (at, passes) = r.split_once(':')?;
                        Some((at.parse().ok()?, passes.parse().ok()?))
                    })
                    .filter(|&(at, passes)| at > 0 && passes > 0);
                assert!(options.repeat.is_some(), "--repeat takes N:K, both above 0");
            }
            // cargo bench passes --bench to every bench binary.
            "--bench" => {}
            other => logs.push(PathBuf::from(other)),
        }
    }
    if logs.is_empty() {
        logs.push(data_dir().join("intel/intel.clf.bz2"));
    }
    for log in &logs {
        // `sim:NAME` or `sim:NAME:LAPS`: a built-in scenario of the simulator.
        if let Some(spec) = log.to_str().and_then(|l| l.strip_prefix("sim:")) {
            let (name, laps) = spec.split_once(':').unwrap_or((spec, "1"));
            let laps: u32 = laps.parse().expect("sim:NAME:LAPS takes a number of laps");
            match simulated_readings(name, laps) {
                Some(readings) => run(
                    &format!("simulated {name}, {laps} laps"),
                    &readings,
                    &options,
                ),
                None => println!(
                    "skipped: no built-in scenario {name:?} (built in: {})",
                    BUILTIN_WORLDS.join(", ")
                ),
            }
            continue;
        }
        let log = log_named(log).unwrap_or_else(|| log.clone());
        if log.exists() {
            let name = log.file_name().map_or_else(
                || log.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            run(&name, &log_readings(&log), &options);
        } else {
            println!("skipped: no log at {}", log.display());
        }
    }
}

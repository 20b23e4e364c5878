//! Every parser of emslam under [`emslam_fuzz::fuzz`], from real files: excerpts of
//! the CARMEN logs and relations in the shared data folder (or, without it, the
//! repository's CARMEN corpus), trajectories and maps made from those excerpts by
//! our own writers, the default configurations and the shipped scenarios.
//!
//! The tests here run a quick slice (`EMSLAM_FUZZ_CASES`, default 10 000 cases per
//! parser); the long run is the ignored test (100 000 cases per parser):
//! `cargo test --release -p emslam-fuzz -- --ignored --nocapture`
//! (`EMSLAM_FUZZ_ONLY=map,scenario` for some of them).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use emslam_fuzz::{FuzzConfig, FuzzReport, Seed, fuzz};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn data_dir() -> Option<PathBuf> {
    let d = std::env::var_os("EMSLAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared/data"));
    d.is_dir().then_some(d)
}

/// The first `n` lines of a (possibly compressed) text file.
fn head(path: &Path, n: usize) -> Option<Vec<u8>> {
    let file = std::fs::File::open(path).ok()?;
    let mut raw = std::io::BufReader::new(file);
    let mut text = Vec::new();
    let name = path.to_string_lossy();
    let reader: Box<dyn Read> = if name.ends_with(".bz2") {
        Box::new(bzip2::read::MultiBzDecoder::new(raw))
    } else if name.ends_with(".gz") {
        Box::new(flate2::read::MultiGzDecoder::new(raw))
    } else {
        let mut all = Vec::new();
        raw.read_to_end(&mut all).ok()?;
        Box::new(std::io::Cursor::new(all))
    };
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(reader));
    for _ in 0..n {
        match lines.next() {
            Some(Ok(l)) => {
                text.extend_from_slice(l.as_bytes());
                text.push(b'\n');
            }
            _ => break,
        }
    }
    (!text.is_empty()).then_some(text)
}

/// Excerpts of the real logs, or the repository's corpus without the data.
fn log_seeds() -> Vec<Seed> {
    let mut seeds = Vec::new();
    if let Some(d) = data_dir() {
        for (file, lines) in [
            ("intel/intel.clf.bz2", 40),
            ("aces/aces.clf.bz2", 40),
            ("fr-clinic/fr-clinic_robotlaser.clf.bz2", 20),
            ("fr079/fr079.clf.bz2", 30),
            ("radish/edmonton-perturbed.clf.gz", 30),
        ] {
            if let Some(text) = head(&d.join(file), lines) {
                seeds.push(Seed::new("log.clf", text));
            }
        }
    } else {
        println!("no data folder: CARMEN seeds from the repository's corpus only");
    }
    let corpus = repo().join("crates/emslam-io/tests/corpus");
    for name in [
        "mixed_bad.clf",
        "reordered.clf",
        "unknown_messages.clf",
        "only_odometry.clf",
    ] {
        if let Ok(b) = std::fs::read(corpus.join(name)) {
            seeds.push(Seed::new("log.clf", b));
        }
    }
    // One compressed seed, so that damage reaches the decompressors.
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(&seeds[0].bytes).unwrap();
    seeds.push(Seed::new("log.clf.gz", gz.finish().unwrap()));
    seeds
}

fn config(cases: usize, whole_file: &[&'static str]) -> FuzzConfig {
    FuzzConfig {
        cases,
        whole_file_places: whole_file.to_vec(),
        ..FuzzConfig::default()
    }
}

fn carmen(cases: usize) -> FuzzReport {
    use emslam_io::carmen::{ReadOptions, read_log};
    fuzz(
        "carmen",
        &log_seeds(),
        &config(cases, &["no laser messages"]),
        |p| {
            let log = read_log(p, &ReadOptions::default())?;
            // What the filter will rely on.
            for l in &log.lasers {
                assert!(l.timestamp.is_finite() && l.odom_from_robot.is_finite());
                assert!(l.scan.ranges.iter().all(|r| r.is_finite() && *r >= 0.0));
            }
            Ok::<_, emslam_io::carmen::CarmenError>(log.lasers.len())
        },
    )
}

fn relations(cases: usize) -> FuzzReport {
    let mut seeds = Vec::new();
    if let Some(d) = data_dir() {
        for f in [
            "intel/intel.relations",
            "aces/aces.relations",
            "fr079/fr079.relations",
        ] {
            if let Some(t) = head(&d.join(f), 30) {
                seeds.push(Seed::new("log.relations", t));
            }
        }
    }
    if seeds.is_empty() {
        seeds.push(Seed::new(
            "log.relations",
            b"976052857.337530 976052858.337530 0.1 -0.2 0 0 0 0.3\n".to_vec(),
        ));
    }
    fuzz("relations", &seeds, &config(cases, &[]), |p| {
        emslam_io::relations::read_relations(p).map(|r| r.len())
    })
}

/// The lasers of the first log seed, for trajectories and maps.
fn real_lasers() -> Vec<emslam_io::carmen::LaserReading> {
    use emslam_io::carmen::{CarmenReader, Record};
    let seeds = log_seeds();
    CarmenReader::new(&seeds[0].bytes[..], "seed")
        .filter_map(|r| match r {
            Ok(Record::Laser(l)) => Some(l),
            _ => None,
        })
        .collect()
}

fn trajectories(cases: usize) -> FuzzReport {
    use emslam_io::trajectory::{Stamped, write_trajectory};
    let poses: Vec<Stamped> = real_lasers()
        .iter()
        .map(|l| Stamped {
            timestamp: l.timestamp,
            pose: l.odom_from_robot,
        })
        .collect();
    let mut text = Vec::new();
    write_trajectory(&mut text, &poses).unwrap();
    fuzz(
        "trajectory",
        &[Seed::new("trajectory.txt", text)],
        &config(cases, &[]),
        |p| emslam_io::trajectory::read_trajectory(p).map(|t| t.len()),
    )
}

/// A map made from the real scans at their odometry poses: `(yaml naming pgm,
/// pgm, yaml naming png, png)`.
fn map_files() -> (Vec<u8>, Vec<u8>, Vec<u8>, Vec<u8>) {
    use emslam_core::OccupancyGrid;
    use emslam_core::grid::insert::BeamModel;
    use emslam_io::mapimage;
    let mut grid = OccupancyGrid::new(0.1);
    for l in real_lasers().iter().take(20) {
        grid.insert_scan(
            &(l.odom_from_robot * l.robot_from_laser),
            &l.scan,
            &BeamModel::default(),
        );
    }
    let img = mapimage::image_from_grid(&grid, 2).expect("the seed scans observe something");
    let dir = tempfile::tempdir().unwrap();
    mapimage::write_pgm_yaml(dir.path(), "a", &img).unwrap();
    mapimage::write_png_yaml(dir.path(), "b", &img).unwrap();
    let read = |n: &str| std::fs::read(dir.path().join(n)).unwrap();
    let fix = |yaml: Vec<u8>, from: &str| {
        String::from_utf8(yaml)
            .unwrap()
            .replace(from, &format!("map{}", &from[1..]))
            .into_bytes()
    };
    (
        fix(read("a.yaml"), "a.pgm"),
        read("a.pgm"),
        fix(read("b.yaml"), "b.png"),
        read("b.png"),
    )
}

fn maps(cases: usize) -> FuzzReport {
    use emslam_io::mapimage;
    let (yaml_pgm, pgm, yaml_png, png) = map_files();
    let seeds = [
        Seed::new("map.yaml", yaml_pgm.clone()).with_companion("map.pgm", pgm.clone()),
        Seed::new("map.yaml", yaml_png.clone()).with_companion("map.png", png.clone()),
        Seed::new("map.pgm", pgm).with_companion("map.yaml", yaml_pgm),
        Seed::new("map.png", png).with_companion("map.yaml", yaml_png),
    ];
    fuzz(
        "map",
        &seeds,
        &config(
            cases,
            &[
                "pgm",
                "png",
                "missing key",
                "need yaml",
                "header",
                "truncated",
                "maxval",
                "not a yaml",
            ],
        ),
        |p| {
            let img = mapimage::read_map(p)?;
            let grid = mapimage::grid_from_image(&img);
            Ok::<_, mapimage::MapError>(grid.allocated_tiles())
        },
    )
}

/// Errors of a configuration's values name the key (`matcher.beam_skip must be …`).
const KEY_PLACES: &[&str] = &[" must ", "unknown field", "missing field", "invalid type"];

fn slam_config(cases: usize) -> FuzzReport {
    use emslam_slam::RbpfConfig;
    let mut text = toml::to_string(&RbpfConfig::default()).unwrap();
    text.insert_str(0, "# emslam map --config: every section and key\n");
    fuzz(
        "slam-config",
        &[Seed::new("filter.toml", text.into_bytes())],
        &config(cases, KEY_PLACES),
        RbpfConfig::from_toml_file,
    )
}

fn explore_config(cases: usize) -> FuzzReport {
    use emslam_explore::ExploreConfig;
    let text = toml::to_string(&ExploreConfig::default()).unwrap();
    fuzz(
        "explore-config",
        &[Seed::new("explore.toml", text.into_bytes())],
        &config(cases, KEY_PLACES),
        ExploreConfig::from_toml_file,
    )
}

fn scenarios(cases: usize) -> FuzzReport {
    use emslam_sim::Scenario;
    let mut seeds = Vec::new();
    for dir in ["crates/emslam-sim/scenarios", "docs"] {
        for e in std::fs::read_dir(repo().join(dir)).unwrap().flatten() {
            if e.path().extension().is_some_and(|x| x == "toml") {
                seeds.push(Seed::new("scenario.toml", std::fs::read(e.path()).unwrap()));
            }
        }
    }
    fuzz("scenario", &seeds, &config(cases, &["field `"]), |p| {
        let s = Scenario::from_toml_file(p)?;
        s.path.resolve_waypoints()?;
        s.path.start_pose().map(|_| ())
    })
}

type Parser = fn(usize) -> FuzzReport;

const PARSERS: &[(&str, Parser)] = &[
    ("carmen", carmen),
    ("relations", relations),
    ("trajectory", trajectories),
    ("map", maps),
    ("slam-config", slam_config),
    ("explore-config", explore_config),
    ("scenario", scenarios),
];

/// Every parser, or those `EMSLAM_FUZZ_ONLY` names (comma-separated).
fn run_all(cases: usize) {
    let only = std::env::var("EMSLAM_FUZZ_ONLY").ok();
    let chosen = |name: &str| {
        only.as_ref()
            .is_none_or(|o| o.split(',').any(|n| n == name))
    };
    let mut dirty = Vec::new();
    for (name, parser) in PARSERS.iter().filter(|(n, _)| chosen(n)) {
        let report = parser(cases);
        println!("{report}");
        if !report.is_clean() {
            dirty.push(name);
        }
    }
    assert!(dirty.is_empty(), "parsers with failures: {dirty:?}");
}

/// The quick slice CI runs.
#[test]
fn every_parser_survives_a_quick_slice_of_mutations() {
    let cases = std::env::var("EMSLAM_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    run_all(cases);
}

/// The long run: `cargo test --release -p emslam-fuzz -- --ignored --nocapture`.
#[test]
#[ignore = "100 000 cases per parser: run it by hand (see the README)"]
fn every_parser_survives_100_000_mutations() {
    run_all(100_000);
}

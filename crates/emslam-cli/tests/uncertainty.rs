//! The uncertainty measures through the binary: `emslam map` writes one row of
//! measures per filter update (and the EM and plot images), `emslam info` measures
//! map files like `grid_information` does, and bad map files fail naming the file.

use std::path::{Path, PathBuf};

use emslam_core::information::probability_information;
use emslam_io::mapimage;

use crate::common::{emslam, listing, stderr, stdout};

const PARTICLES: usize = 5;

/// Range from `(x, 0)` along `bearing` in a corridor 3 m wide (walls at y = ±1.5),
/// closed at x = −2 and x = 12, with a pillar (a square 0.4 m a side) against the
/// left wall every 3 m so that scans constrain the position along the corridor.
fn corridor_range(x: f64, bearing: f64) -> f64 {
    let (c, s) = (bearing.cos(), bearing.sin());
    let mut best = f64::INFINITY;
    let mut hit = |t: f64| {
        if t > 1e-9 && t < best {
            best = t;
        }
    };
    if s.abs() > 1e-12 {
        hit(1.5f64.copysign(s) / s);
    }
    if c.abs() > 1e-12 {
        hit(((if c > 0.0 { 12.0 } else { -2.0 }) - x) / c);
    }
    // Pillars: [px, px + 0.4] × [1.1, 1.5]; their faces y = 1.1 and x = px, px + 0.4.
    for k in 0..4 {
        let px = 3.0 * k as f64 + 1.0;
        if s > 1e-12 {
            let t = 1.1 / s;
            let hx = x + t * c;
            if (px..=px + 0.4).contains(&hx) {
                hit(t);
            }
        }
        if c.abs() > 1e-12 {
            for face in [px, px + 0.4] {
                let t = (face - x) / c;
                let hy = t * s;
                if (1.1..=1.5).contains(&hy) {
                    hit(t);
                }
            }
        }
    }
    best.min(50.0)
}

/// A CARMEN log of a robot driving 8 m down the corridor, 0.1 m per scan.
fn corridor_log(dir: &Path) -> PathBuf {
    let mut text = String::from("# synthetic corridor\n");
    for i in 0..=80 {
        let x = 0.1 * i as f64;
        let ranges: Vec<String> = (0..180)
            .map(|b| {
                let bearing = (-90.0 + b as f64).to_radians();
                format!("{:.3}", corridor_range(x, bearing))
            })
            .collect();
        let t = 1.0 + 0.2 * i as f64;
        text += &format!(
            "FLASER 180 {} {x:.3} 0 0 {x:.3} 0 0 {t:.3} host {t:.3}\n",
            ranges.join(" ")
        );
    }
    let path = dir.join("corridor.clf");
    std::fs::write(&path, text).unwrap();
    path
}

fn map(log: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "map",
        log.to_str().unwrap(),
        "--quiet",
        "--particles",
        "5",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = emslam(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `metrics.csv` as a header and rows of fields.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

/// The build of the expected-map pass named by `EMSLAM_KERNEL` runs and says so, and
/// every build writes the same measures, byte for byte, as the fastest one.
#[test]
fn every_build_of_the_pass_writes_the_same_measures() {
    let tmp = tempfile::tempdir().unwrap();
    let log = corridor_log(tmp.path());
    let run = |kernel: Option<&str>| {
        let out = tmp.path().join(kernel.unwrap_or("default"));
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_emslam"));
        command.args(["map", log.to_str().unwrap(), "--quiet", "--particles", "5"]);
        command.arg("--out").arg(&out);
        match kernel {
            Some(k) => command.env("EMSLAM_KERNEL", k),
            None => command.env_remove("EMSLAM_KERNEL"),
        };
        let o = command.output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let kernel = summary["uncertainty"]["measure_kernel"]
            .as_str()
            .unwrap()
            .to_string();
        let files =
            ["metrics.csv", "expected_map.pgm"].map(|f| std::fs::read(out.join(f)).unwrap());
        (kernel, files)
    };
    let (fastest, expected) = run(None);
    for name in ["portable", "avx2", "avx512-vbmi"] {
        let (kernel, files) = run(Some(name));
        // A build this processor cannot run is not chosen.
        assert!(kernel == name || kernel == fastest, "{name}: ran {kernel}");
        assert!(
            files == expected,
            "{kernel} wrote other measures than {fastest}"
        );
    }
    let (kernel, _) = run(Some("portable"));
    assert_eq!(kernel, "portable");
}

#[test]
fn map_writes_one_row_of_measures_per_update() {
    let tmp = tempfile::tempdir().unwrap();
    let log = corridor_log(tmp.path());
    let out = tmp.path().join("out");
    let summary = map(&log, &out, &["--em-snapshots", "5"]);
    let updates = summary["updates"].as_u64().unwrap() as usize;
    assert!(updates >= 10, "{summary}");
    let files = listing(&out);
    for f in [
        "metrics.csv",
        "uncertainty.png",
        "expected_map.png",
        "expected_map.yaml",
        "em_00000.png",
        "em_00005.png",
        "map.png",
    ] {
        assert!(files.contains(&f.to_string()), "{f} missing: {files:?}");
    }
    let snapshots = files.iter().filter(|f| f.starts_with("em_")).count();
    assert_eq!(snapshots, updates.div_ceil(5));
    assert!(summary["metrics_time_s"].as_f64().unwrap() >= 0.0);
    assert_eq!(summary["uncertainty"]["metrics_rows"], updates);
    assert_eq!(
        summary["uncertainty"]["measure_kernel"],
        emslam_core::expected::kernel_build()
    );

    let (header, rows) = read_csv(&out.join("metrics.csv"));
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    assert_eq!(rows.len(), updates, "one row per filter update");
    let number = |row: &Vec<String>, name: &str| -> f64 { row[col(name)].parse().unwrap() };
    let mut distance = 0.0;
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), header.len());
        assert_eq!(number(row, "step"), k as f64);
        for (name, value) in header.iter().zip(row) {
            let v: f64 = value
                .parse()
                .unwrap_or_else(|_| panic!("{name} = {value:?}"));
            assert!(v.is_finite(), "row {k}: {name} = {v}");
        }
        let n_eff = number(row, "n_eff");
        assert!(
            (1.0..=PARTICLES as f64).contains(&n_eff),
            "row {k}: {n_eff}"
        );
        let emmi = number(row, "emmi");
        assert!((0.0..=1.0).contains(&emmi) && emmi > 0.0, "row {k}: {emmi}");
        assert!(["0", "1"].contains(&row[col("resampled")].as_str()));
        let joint = number(row, "joint_entropy_nats");
        let sum = number(row, "joint_path_term_nats") + number(row, "joint_map_term_nats");
        assert!((joint - sum).abs() <= 1e-9 * joint.abs().max(1.0));
        let d = number(row, "distance_m");
        assert!(d >= distance);
        distance = d;
    }
    // The robot drove 8 m; updates start at the first scan.
    assert!((distance - 8.0).abs() < 0.6, "{distance}");
    assert_eq!(number(&rows[0], "distance_m"), 0.0);
    // The EM's observed cells grow as the corridor is explored.
    let first = number(&rows[0], "em_observed_cells");
    let last = number(rows.last().unwrap(), "em_observed_cells");
    assert!(last > first);
    // The final EM image has the margin of map.png and reads back as a map.
    let (em_img, em_info) = measure(&out.join("expected_map.yaml"));
    assert!(em_img.pixels.contains(&205));
    assert!(em_info.observed_cells > 0);
}

#[test]
fn metrics_period_and_off() {
    let tmp = tempfile::tempdir().unwrap();
    let log = corridor_log(tmp.path());
    let out = tmp.path().join("every3");
    let summary = map(&log, &out, &["--metrics-every", "3"]);
    let updates = summary["updates"].as_u64().unwrap() as usize;
    let (_, rows) = read_csv(&out.join("metrics.csv"));
    assert_eq!(rows.len(), updates.div_ceil(3));
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0], (3 * k).to_string());
    }
    let off = tmp.path().join("off");
    let summary = map(&log, &off, &["--metrics-every", "0"]);
    let files = listing(&off);
    assert!(!files.contains(&"metrics.csv".to_string()), "{files:?}");
    assert!(!files.contains(&"uncertainty.png".to_string()), "{files:?}");
    assert!(files.contains(&"expected_map.png".to_string()), "{files:?}");
    assert_eq!(summary["metrics_time_s"].as_f64(), Some(0.0));
    // The measures do not change the mapping.
    let a = std::fs::read(out.join("trajectory.txt")).unwrap();
    let b = std::fs::read(off.join("trajectory.txt")).unwrap();
    assert!(a == b);
}

/// What `emslam info` should print: the measures of the map's pixels as map_server
/// reads them, `p = value / 100`, over the image rectangle.
fn measure(path: &Path) -> (mapimage::MapImage, emslam_core::GridInformation) {
    let (img, mode) = mapimage::read_map_with_mode(path).unwrap();
    let p: Vec<f64> = mapimage::occupancy_values(&img, mode)
        .into_iter()
        .map(|v| if v < 0 { 0.5 } else { f64::from(v) / 100.0 })
        .collect();
    let info = probability_information(&p, img.resolution);
    (img, info)
}

/// Writes `pixels` (w × h) as a PGM with a YAML saying `extra`.
fn write_map(dir: &Path, name: &str, w: usize, h: usize, pixels: &[u8], extra: &str) -> PathBuf {
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend_from_slice(pixels);
    std::fs::write(dir.join(format!("{name}.pgm")), pgm).unwrap();
    let yaml = dir.join(format!("{name}.yaml"));
    std::fs::write(
        &yaml,
        format!("image: {name}.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n{extra}\n"),
    )
    .unwrap();
    yaml
}

fn info_json(path: &Path) -> serde_json::Value {
    let o = emslam(&["info", "--json", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

/// The issue's case: a trinary map whose 1 200 known cells are 0 (occupied) or 255
/// (free) is certain everywhere it is known: MI = 1 and I = 1 200 bits exactly.
#[test]
fn info_reads_a_trinary_map_of_certain_cells_as_certain() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (50, 40);
    let pixels: Vec<u8> = (0..w * h)
        .map(|i| match i % 5 {
            0 => 0,
            1 | 2 => 255,
            _ => 205,
        })
        .collect();
    assert_eq!(pixels.iter().filter(|&&v| v != 205).count(), 1200);
    for extra in [
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary",
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196",
    ] {
        let v = info_json(&write_map(tmp.path(), "t", w, h, &pixels, extra));
        assert_eq!(v["mean_information_bits_per_cell"].as_f64(), Some(1.0));
        assert_eq!(v["information_bits"].as_f64(), Some(1200.0));
        assert_eq!(v["observed_cells"].as_u64(), Some(1200));
        assert_eq!(v["entropy_bits"].as_f64(), Some(800.0));
        assert_eq!(v["mode"], "trinary");
    }
    // negate reads every grey the other way round (unknown is then 50): the same
    // figures.
    let negated: Vec<u8> = pixels.iter().map(|&v| 255 - v).collect();
    let v = info_json(&write_map(
        tmp.path(),
        "n",
        w,
        h,
        &negated,
        "negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196",
    ));
    assert_eq!(v["information_bits"].as_f64(), Some(1200.0));
}

/// Scale and raw modes keep the probabilities between the thresholds, as the ROS 2
/// map server does.
#[test]
fn info_reads_scale_and_raw_maps_as_map_server_does() {
    let tmp = tempfile::tempdir().unwrap();
    // Scale, thresholds 0.25 / 0.75: occ = 1 − v/255. v = 127.5·… pick v = 128:
    // occ = 0.498 → rint(100 (0.498 − 0.25) / 0.5) = 50 → p = 0.5 (unobserved);
    // v = 64: occ = 0.749 → 100 · 0.998 → 100 (p = 1); v = 191: occ = 0.251 → 0.
    let yaml = write_map(
        tmp.path(),
        "s",
        4,
        1,
        &[128, 64, 191, 0],
        "negate: 0\noccupied_thresh: 0.75\nfree_thresh: 0.25\nmode: scale",
    );
    let (img, mode) = mapimage::read_map_with_mode(&yaml).unwrap();
    assert_eq!(mode, mapimage::MapMode::Scale);
    assert_eq!(
        mapimage::occupancy_values(&img, mode),
        vec![50, 100, 0, 100]
    );
    // Raw: the value is the percentage; above 100 unknown; negate does not apply.
    let yaml = write_map(
        tmp.path(),
        "r",
        4,
        1,
        &[0, 30, 100, 205],
        "negate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: raw",
    );
    let (img, mode) = mapimage::read_map_with_mode(&yaml).unwrap();
    assert_eq!(mapimage::occupancy_values(&img, mode), vec![0, 30, 100, -1]);
    let v = info_json(&yaml);
    let h30 = emslam_core::information::binary_entropy_bits(0.3);
    assert_eq!(v["observed_cells"].as_u64(), Some(3));
    let i = v["information_bits"].as_f64().unwrap();
    assert!((i - (3.0 - h30)).abs() < 1e-12, "{i}");
    // --help says how pixels are read.
    let o = emslam(&["info", "--help"]);
    let help = stdout(&o);
    for word in [
        "trinary",
        "scale",
        "raw",
        "negate",
        "occupied_thresh",
        "free_thresh",
    ] {
        assert!(help.contains(word), "{word}: {help}");
    }
}

#[test]
fn info_prints_the_measures_of_the_map_it_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let log = corridor_log(tmp.path());
    let out = tmp.path().join("out");
    map(&log, &out, &["--metrics-every", "0"]);
    for file in [
        "map.yaml",
        "map.pgm",
        "expected_map.yaml",
        "expected_map.png",
    ] {
        let path = out.join(file);
        let (img, expected) = measure(&path);
        let o = emslam(&["info", "--json", path.to_str().unwrap()]);
        assert!(o.status.success(), "{file}: {}", stderr(&o));
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        let close = |key: &str, want: f64| {
            let got = v[key].as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{file}: {key} {got} vs {want}"
            );
        };
        close("entropy_bits", expected.entropy_bits);
        close("information_bits", expected.information_bits);
        close("mean_information_bits_per_cell", expected.mean_information);
        close("observed_area_m2", expected.observed_area_m2);
        assert_eq!(v["observed_cells"].as_u64(), Some(expected.observed_cells));
        assert_eq!(
            v["region_cells"].as_u64(),
            Some((img.width * img.height) as u64)
        );
        assert!(expected.observed_cells > 0 && expected.mean_information > 0.0);

        // The text form shows the same figures, rounded.
        let o = emslam(&["info", path.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = stdout(&o);
        assert!(
            text.contains(&format!("{:.3} bits", expected.information_bits)),
            "{text}"
        );
        assert!(
            text.contains(&format!("{:.6} bits/cell", expected.mean_information)),
            "{text}"
        );
        assert!(
            text.contains(&expected.observed_cells.to_string()),
            "{text}"
        );
    }
}

#[test]
fn info_errors_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let missing = dir.join("missing.yaml");
    let garbage = write("garbage.yaml", b"resolution: fast\nimage: x.pgm\n");
    let dangling = write(
        "dangling.yaml",
        b"image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    );
    let truncated_pgm = write("truncated.pgm", b"P5\n10 10\n255\nabc");
    write(
        "truncated.yaml",
        b"image: truncated.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    );
    let truncated_yaml = dir.join("truncated.yaml");
    let bare_png = write("bare.png", b"\x89PNG\r\n\x1a\nnot really");
    let cases: [(&Path, &str); 6] = [
        (&missing, "missing.yaml"),
        (&garbage, "garbage.yaml"),
        (&dangling, "nowhere.pgm"),
        (&truncated_pgm, "truncated.pgm"),
        (&truncated_yaml, "truncated.pgm"),
        (&bare_png, "bare"),
    ];
    for (path, needle) in cases {
        let o = emslam(&["info", path.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", path.display());
        assert!(err.contains(needle), "{}: {err}", path.display());
        assert!(stdout(&o).is_empty());
    }
}

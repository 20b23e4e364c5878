//! map_server maps and PNGs: write then read back, and every malformed file gives
//! an error that names it.

use std::path::Path;

use emslam_core::OccupancyGrid;
use emslam_core::grid::tiles::CellIndex;
use emslam_io::mapimage::{
    MapError, MapImage, draw_polyline, grid_from_image, image_from_grid, read_map, rgb_from_image,
    write_pgm_yaml, write_png_gray, write_png_rgb,
};

fn sample_grid() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(0.05);
    for x in -20..30 {
        for y in -7..12 {
            let v = if x == -20 || y == 11 { 80 } else { -30 };
            g.set_log_odds(CellIndex { x, y }, v);
        }
    }
    g.set_log_odds(CellIndex { x: 0, y: 0 }, 3);
    g
}

fn error_text(path: &Path) -> (MapError, String) {
    match read_map(path) {
        Ok(img) => panic!("{} read as {}x{}", path.display(), img.width, img.height),
        Err(e) => {
            let t = e.to_string();
            (e, t)
        }
    }
}

#[test]
fn pgm_yaml_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let img = image_from_grid(&sample_grid(), 5).unwrap();
    assert_eq!((img.width, img.height), (60, 29));
    write_pgm_yaml(dir.path(), "intel map", &img).unwrap();
    let yaml = std::fs::read_to_string(dir.path().join("intel map.yaml")).unwrap();
    assert!(
        yaml.starts_with("image: \"intel map.pgm\"\nresolution: 0.05\norigin: [-1.25"),
        "{yaml}"
    );
    assert!(
        yaml.contains("negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"),
        "{yaml}"
    );
    let back = read_map(&dir.path().join("intel map.yaml")).unwrap();
    assert_eq!(back, img);
    // The PGM alone finds its sidecar YAML.
    assert_eq!(read_map(&dir.path().join("intel map.pgm")).unwrap(), img);
    // And the grid comes back cell for cell in its classes.
    let g = grid_from_image(&back);
    assert_eq!(g.known_bounds(), sample_grid().known_bounds());
    assert!(g.p_occupied(CellIndex { x: -20, y: 0 }) > 0.65);
    assert!(g.p_occupied(CellIndex { x: 5, y: 0 }) < 0.196);
    assert_eq!(g.log_odds(CellIndex { x: -30, y: 0 }), 0);
}

#[test]
fn png_maps_with_sidecar_yaml() {
    let dir = tempfile::tempdir().unwrap();
    let img = image_from_grid(&sample_grid(), 2).unwrap();
    let yaml = "image: m.png\nresolution: 0.05\norigin: [-1.1, -0.45, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n";
    std::fs::write(dir.path().join("m.yaml"), yaml).unwrap();
    write_png_gray(
        &dir.path().join("m.png"),
        img.width,
        img.height,
        &img.pixels,
    )
    .unwrap();
    let gray = read_map(&dir.path().join("m.png")).unwrap();
    assert_eq!(gray.pixels, img.pixels);
    assert_eq!(gray.origin, [-1.1, -0.45, 0.0]);
    assert_eq!(read_map(&dir.path().join("m.yaml")).unwrap(), gray);
    // RGB reduces to the channel mean; a trajectory drawn in colour shows as grey.
    let mut rgb = rgb_from_image(&img);
    draw_polyline(&mut rgb, &img, &[[-0.5, 0.0], [1.0, 0.3]], [255, 0, 0]);
    write_png_rgb(&dir.path().join("m.png"), img.width, img.height, &rgb).unwrap();
    let coloured = read_map(&dir.path().join("m.png")).unwrap();
    let changed = coloured
        .pixels
        .iter()
        .zip(&img.pixels)
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 20 && changed < 60, "{changed} pixels on the line");
    assert!(
        coloured.pixels.contains(&85),
        "red (255, 0, 0) reads as grey 85"
    );
}

#[test]
fn ascii_pgm_and_negate() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("a.pgm"),
        "P2\n# hand made\n3 2\n255\n255 0 50\n205 255 0\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("a.yaml"),
        "image: a.pgm\nresolution: 1.0\norigin: [0, 0, 0]\nnegate: 1\n",
    )
    .unwrap();
    let img = read_map(&dir.path().join("a.yaml")).unwrap();
    assert_eq!(img.pixels, vec![255, 0, 50, 205, 255, 0]);
    assert!(img.negate);
    let g = grid_from_image(&img);
    // Negated: 255 is occupied, 0 free, and 50 (= 205 after negation) unknown.
    assert!(g.p_occupied(CellIndex { x: 0, y: 1 }) > 0.99);
    assert!(g.p_occupied(CellIndex { x: 1, y: 1 }) < 0.01);
    assert_eq!(g.log_odds(CellIndex { x: 2, y: 1 }), 0);
    assert_ne!(
        g.log_odds(CellIndex { x: 0, y: 0 }),
        0,
        "205 is not unknown under negate"
    );
}

#[test]
fn malformed_maps_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let yaml_for = |stem: &str, image: &str, extra: &str| {
        std::fs::write(
            d.join(format!("{stem}.yaml")),
            format!("image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n{extra}"),
        )
        .unwrap();
        d.join(format!("{stem}.yaml"))
    };
    // Truncated PGM.
    let mut bytes = b"P5\n10 10\n255\n".to_vec();
    bytes.extend_from_slice(&[0u8; 57]);
    std::fs::write(d.join("short.pgm"), &bytes).unwrap();
    let (_, t) = error_text(&yaml_for("short", "short.pgm", ""));
    assert!(
        t.starts_with(&format!("{}: truncated PGM", d.join("short.pgm").display())),
        "{t}"
    );
    // Bad header.
    std::fs::write(d.join("hdr.pgm"), b"P5\nten 10\n255\n").unwrap();
    let (_, t) = error_text(&yaml_for("hdr", "hdr.pgm", ""));
    assert!(t.contains("hdr.pgm: bad PGM header"), "{t}");
    // Absurd size.
    std::fs::write(d.join("huge.pgm"), b"P5\n200000 200000\n255\n").unwrap();
    let (_, t) = error_text(&yaml_for("huge", "huge.pgm", ""));
    assert!(
        t.contains("huge.pgm: PGM size 200000 x 200000 is outside"),
        "{t}"
    );
    // Missing image: the YAML's `image:` line is where the fault is.
    let (e, t) = error_text(&yaml_for("lost", "nowhere.pgm", ""));
    assert!(
        matches!(e, MapError::Parse { line: 1, .. })
            && t.contains("lost.yaml:1: image ")
            && t.contains("nowhere.pgm"),
        "{t}"
    );
    // Bare image without YAML.
    std::fs::write(d.join("bare.pgm"), b"P5\n1 1\n255\n\x00").unwrap();
    let (_, t) = error_text(&d.join("bare.pgm"));
    assert!(t.contains("bare.pgm: need YAML for resolution"), "{t}");
    // Bad YAML values, with line numbers.
    std::fs::write(d.join("ok.pgm"), b"P5\n1 1\n255\n\x00").unwrap();
    for (stem, text, line, needle) in [
        (
            "neg",
            "image: ok.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n",
            2,
            "positive",
        ),
        (
            "nan",
            "image: ok.pgm\nresolution: .nan\norigin: [0, 0, 0]\n",
            2,
            "finite",
        ),
        (
            "yaw",
            "image: ok.pgm\nresolution: 0.05\norigin: [0, 0, 1.57]\n",
            3,
            "yaw",
        ),
        (
            "mode",
            "image: ok.pgm\nmode: ternary\nresolution: 0.05\norigin: [0, 0, 0]\n",
            2,
            "trinary, scale or raw",
        ),
    ] {
        let p = d.join(format!("{stem}.yaml"));
        std::fs::write(&p, text).unwrap();
        let (e, t) = error_text(&p);
        assert!(
            matches!(e, MapError::Parse { line: l, .. } if l == line),
            "{t}"
        );
        assert!(
            t.starts_with(&format!("{}:{line}: ", p.display())) && t.contains(needle),
            "{t}"
        );
    }
    let p = d.join("nores.yaml");
    std::fs::write(&p, "image: ok.pgm\norigin: [0, 0, 0]\n").unwrap();
    assert_eq!(
        error_text(&p).1,
        format!("{}: missing key resolution", p.display())
    );
    // Not an image at all, and a corrupt PNG.
    std::fs::write(d.join("text.pgm"), b"hello").unwrap();
    let (_, t) = error_text(&yaml_for("text", "text.pgm", ""));
    assert!(
        t.contains("text.pgm: not a PGM (P5/P2) or PNG image"),
        "{t}"
    );
    let img = image_from_grid(&sample_grid(), 0).unwrap();
    write_png_gray(&d.join("cut.png"), img.width, img.height, &img.pixels).unwrap();
    let png = std::fs::read(d.join("cut.png")).unwrap();
    std::fs::write(d.join("cut.png"), &png[..png.len() / 2]).unwrap();
    let (_, t) = error_text(&yaml_for("cut", "cut.png", ""));
    assert!(t.contains("cut.png: bad or truncated PNG"), "{t}");
    // Binary junk as YAML.
    std::fs::write(d.join("junk.yaml"), b"\xff\xfe\x00garbage").unwrap();
    let (_, t) = error_text(&d.join("junk.yaml"));
    assert!(t.contains("junk.yaml: not a YAML text file"), "{t}");
}

#[test]
fn writers_check_sizes() {
    let dir = tempfile::tempdir().unwrap();
    assert!(write_png_gray(&dir.path().join("a.png"), 3, 3, &[0; 8]).is_err());
    assert!(write_png_rgb(&dir.path().join("a.png"), 3, 3, &[0; 9]).is_err());
    let bad = MapImage {
        width: 2,
        height: 2,
        pixels: vec![0; 3],
        resolution: 0.05,
        origin: [0.0; 3],
        negate: false,
        occupied_thresh: 0.65,
        free_thresh: 0.196,
    };
    assert!(write_pgm_yaml(dir.path(), "bad", &bad).is_err());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing left behind"
    );
}

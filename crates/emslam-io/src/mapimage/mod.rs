//! Occupancy grids as images: ROS map_server maps (PGM + YAML), PNG, expected maps
//! as grey levels, and drawing trajectories on top.
//!
//! A [`MapImage`] is what map_server and map_saver exchange: 8-bit grey pixels, row 0
//! at the top (north), with the world pose of the lower-left corner of the
//! lower-left pixel as `origin`. Occupancy is `(255 − v) / 255` (`v / 255` when
//! `negate`). We write occupied cells as 0, free as 254, unknown as exactly 205,
//! and cells in between as `round(255 · (1 − p))` (never 205), so map_server reads
//! our maps with its default thresholds (0.65 and 0.196) and other tools' maps load
//! back into an [`OccupancyGrid`] for `emslam info`. An expected map
//! ([`image_from_expected_map`]) is written without thresholds, every cell as
//! `round(255 · (1 − p))` and unknown as 205, so its blur stays visible.
//!
//! Sizes are capped at [`MAX_SIDE`] pixels a side; every malformed file is a
//! [`MapError`] naming the file (and the line, for YAML and ASCII PGM).
//!
//! The outputs of a mapping run are written row by row ([`write_grid_files`],
//! [`write_expected_map_files`], [`write_picture`]), never as a whole image in
//! memory: the PGM keeps one pixel per cell, the PNG picture for people is shrunk to
//! at most [`DEFAULT_MAX_SIDE`] pixels a side and carries a scale bar in metres.

mod pgm;
mod png_io;
mod render;
pub(crate) use render::{metres_label, scale_bar_metres};
mod yaml;

pub use render::{
    DEFAULT_MAX_SIDE, Frame, Picture, PictureInfo, Polyline, write_pgm_yaml_rows, write_picture,
};

use std::io;
use std::path::{Path, PathBuf};

use emslam_core::grid::CellRect;
use emslam_core::grid::cells::{LogOdds, log_odds_from_probability, p_occupied};
use emslam_core::grid::tiles::CellIndex;
use emslam_core::information::OBSERVED_TOLERANCE;
use emslam_core::{ExpectedMap, OccupancyGrid};

/// The largest width or height accepted, pixels.
pub const MAX_SIDE: usize = 100_000;
/// The pixel value for an unknown cell (map_saver's convention).
pub const UNKNOWN_PIXEL: u8 = 205;
/// The pixel value for an occupied cell.
pub const OCCUPIED_PIXEL: u8 = 0;
/// The pixel value for a free cell.
pub const FREE_PIXEL: u8 = 254;
/// map_server's default `occupied_thresh`.
pub const DEFAULT_OCCUPIED_THRESH: f64 = 0.65;
/// map_server's default `free_thresh`.
pub const DEFAULT_FREE_THRESH: f64 = 0.196;

/// How map_server turns a pixel into an occupancy value (the YAML's `mode`), as
/// [`occupancy_values`] applies it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MapMode {
    /// Occupied above `occupied_thresh`, free below `free_thresh`, unknown between.
    #[default]
    Trinary,
    /// As trinary outside the thresholds; between them, the occupancy scaled
    /// linearly from `free_thresh` (0 %) to `occupied_thresh` (100 %).
    Scale,
    /// The pixel value itself is the occupancy in percent (0..=100); any other
    /// value is unknown. `negate` does not apply.
    Raw,
}

/// The occupancy value map_server publishes for every pixel, row 0 at the top: 0 to
/// 100 (percent), or −1 for unknown. This follows the ROS 2 map server
/// (`nav2_map_server`'s `loadMapFromFile`) exactly, for grey pixels: with
/// `shade = v / 255` and `occ = shade` if `negate` else `1 − shade`, trinary gives
/// 100 for `occ > occupied_thresh`, 0 for `occ < free_thresh`, −1 otherwise; scale
/// gives the same outside the thresholds and
/// `rint((occ − free_thresh) / (occupied_thresh − free_thresh) · 100)` between them;
/// raw gives `v` where `v ≤ 100` and −1 elsewhere. Colour pixels were reduced to
/// the mean of their channels when read, and a pixel that is not fully opaque to
/// 205 (unknown in trinary mode with the usual thresholds; the ROS 1 map server makes
/// such pixels unknown in scale mode, the ROS 2 one in scale mode too but averages
/// alpha into the colour in trinary mode).
pub fn occupancy_values(img: &MapImage, mode: MapMode) -> Vec<i8> {
    let mut lut = [0i8; 256];
    for (v, slot) in lut.iter_mut().enumerate() {
        let shade = v as f64 / 255.0;
        let occ = if img.negate { shade } else { 1.0 - shade };
        *slot = match mode {
            MapMode::Raw => {
                if v <= 100 {
                    v as i8
                } else {
                    -1
                }
            }
            _ if img.occupied_thresh < occ => 100,
            _ if occ < img.free_thresh => 0,
            MapMode::Trinary => -1,
            MapMode::Scale => ((occ - img.free_thresh) / (img.occupied_thresh - img.free_thresh)
                * 100.0)
                .round_ties_even() as i8,
        };
    }
    img.pixels.iter().map(|&v| lut[v as usize]).collect()
}

/// A map image with its map_server metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct MapImage {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Grey values, row-major, row 0 at the top of the image (largest world y).
    pub pixels: Vec<u8>,
    /// Side of a pixel, metres.
    pub resolution: f64,
    /// World pose `[x, y, yaw]` (metres, radians) of the lower-left corner of the
    /// lower-left pixel, as in map_server; yaw is always 0 here.
    pub origin: [f64; 3],
    /// Occupancy is `v / 255` instead of `(255 − v) / 255`.
    pub negate: bool,
    /// Occupancy above this is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below this is free.
    pub free_thresh: f64,
}

/// Why a map could not be read.
#[derive(thiserror::Error, Debug)]
pub enum MapError {
    /// A file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the operating system said.
        source: io::Error,
    },
    /// A file is malformed as a whole (header, sizes, truncation, missing keys).
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// A line of a YAML or ASCII PGM file is malformed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
}

/// The pixel for a cell's log-odds (see the module docs).
fn pixel_from_log_odds(value: LogOdds, occupied_thresh: f64, free_thresh: f64) -> u8 {
    if value == 0 {
        return UNKNOWN_PIXEL;
    }
    let p = f64::from(p_occupied(value));
    if p > occupied_thresh {
        OCCUPIED_PIXEL
    } else if p < free_thresh {
        FREE_PIXEL
    } else {
        match (255.0 * (1.0 - p)).round() as u8 {
            // 205 is reserved for unknown; 204 keeps the cell on the same side of
            // free_thresh (occupancy 0.2 rather than 0.192).
            UNKNOWN_PIXEL => UNKNOWN_PIXEL - 1,
            v => v,
        }
    }
}

/// The map image of the observed part of a grid, with `margin_cells` of unknown
/// around it; `None` when nothing was observed.
///
/// One pixel per cell; `origin` is the lower-left corner of the lower-left cell, so
/// pixel centres are cell centres.
pub fn image_from_grid(grid: &OccupancyGrid, margin_cells: usize) -> Option<MapImage> {
    let bounds = grid.known_bounds()?;
    let mut lut = [0u8; 256];
    for (i, slot) in lut.iter_mut().enumerate() {
        *slot = pixel_from_log_odds(i as u8 as i8, DEFAULT_OCCUPIED_THRESH, DEFAULT_FREE_THRESH);
    }
    Some(raster(bounds, margin_cells, grid.resolution(), |c| {
        lut[grid.log_odds(c) as u8 as usize]
    }))
}

/// The image of `bounds` grown by `margin_cells`, one pixel per cell from `pixel`,
/// top row first; `origin` is the lower-left corner of the lower-left cell.
fn raster(
    bounds: CellRect,
    margin_cells: usize,
    resolution: f64,
    pixel: impl Fn(CellIndex) -> u8,
) -> MapImage {
    // A margin beyond the grid lattice's reach would overflow the cell indices.
    let margin = margin_cells.min(1 << 20) as i32;
    let (x0, y0) = (bounds.min.x - margin, bounds.min.y - margin);
    let (x1, y1) = (bounds.max.x + margin, bounds.max.y + margin);
    let width = (x1 - x0 + 1) as usize;
    let height = (y1 - y0 + 1) as usize;
    let mut pixels = Vec::with_capacity(width * height);
    for y in (y0..=y1).rev() {
        for x in x0..=x1 {
            pixels.push(pixel(CellIndex { x, y }));
        }
    }
    MapImage {
        width,
        height,
        pixels,
        resolution,
        origin: [f64::from(x0) * resolution, f64::from(y0) * resolution, 0.0],
        negate: false,
        occupied_thresh: DEFAULT_OCCUPIED_THRESH,
        free_thresh: DEFAULT_FREE_THRESH,
    }
}

/// The grey level of an expected-map cell: `round(255 · (1 − p))`, 205 exactly for an
/// unknown cell (`|p − 0.5| ≤` [`OBSERVED_TOLERANCE`]), and 204 for an observed cell
/// that would round to 205, so unknown stays unambiguous.
fn pixel_from_probability(p: f32) -> u8 {
    if (p - 0.5).abs() <= OBSERVED_TOLERANCE || p.is_nan() {
        return UNKNOWN_PIXEL;
    }
    match (255.0 * (1.0 - f64::from(p).clamp(0.0, 1.0))).round() as u8 {
        UNKNOWN_PIXEL => UNKNOWN_PIXEL - 1,
        v => v,
    }
}

/// The image of an expected map, grey levels without thresholds (see
/// `pixel_from_probability`: `255 · (1 − p)`, unknown exactly 205), so cells where the
/// particles disagree show as the blur they are.
///
/// Cropped like [`image_from_grid`]: the observed cells' bounding rectangle with
/// `margin_cells` of unknown around it; `None` when nothing is observed.
pub fn image_from_expected_map(em: &ExpectedMap, margin_cells: usize) -> Option<MapImage> {
    let observed = |p: f32| (p - 0.5).abs() > OBSERVED_TOLERANCE;
    let bounds = em
        .cells()
        .filter(|&(_, p)| observed(p))
        .map(|(c, _)| CellRect { min: c, max: c })
        .reduce(|a, b| a.union(&b))?;
    Some(raster(bounds, margin_cells, em.resolution(), |c| {
        pixel_from_probability(em.p(c))
    }))
}

/// The grid a map image describes: pixels of 205 (after `negate`) are unknown
/// (log-odds 0), others get the log-odds of their occupancy `(255 − v) / 255`.
///
/// Each pixel sets the grid cell holding its centre. The grid lattice is anchored at
/// the world origin, so an `origin` that is not a multiple of the resolution shifts
/// the map by less than one cell. `origin` yaw is taken as 0 ([`read_map`] rejects
/// other values). A pixel whose occupancy rounds to log-odds 0 (v = 127 or 128)
/// reads as unknown: the grid has no separate "observed, p = 0.5".
///
/// # Panics
/// If `img.resolution` is not finite and positive ([`read_map`] never returns such
/// an image).
pub fn grid_from_image(img: &MapImage) -> OccupancyGrid {
    let mut grid = OccupancyGrid::new(img.resolution);
    let mut lut = [None; 256];
    for (v, slot) in lut.iter_mut().enumerate() {
        let v = if img.negate { 255 - v } else { v };
        if v != UNKNOWN_PIXEL as usize {
            let l = log_odds_from_probability((255 - v) as f64 / 255.0);
            *slot = (l != 0).then_some(l);
        }
    }
    let res = img.resolution;
    for (row, line) in img
        .pixels
        .chunks(img.width.max(1))
        .take(img.height)
        .enumerate()
    {
        let y = img.origin[1] + ((img.height - 1 - row) as f64 + 0.5) * res;
        for (col, &v) in line.iter().enumerate() {
            if let Some(l) = lut[v as usize] {
                let x = img.origin[0] + (col as f64 + 0.5) * res;
                grid.set_log_odds(grid.cell_from_world([x, y]), l);
            }
        }
    }
    grid
}

fn check_image(img: &MapImage) -> io::Result<()> {
    let ok = img.width > 0
        && img.height > 0
        && img.width.checked_mul(img.height) == Some(img.pixels.len())
        && img.resolution.is_finite()
        && img.resolution > 0.0
        && img.origin[0].is_finite()
        && img.origin[1].is_finite()
        && img.origin[2] == 0.0
        && (0.0..=1.0).contains(&img.free_thresh)
        && (0.0..=1.0).contains(&img.occupied_thresh);
    if ok {
        Ok(())
    } else {
        Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "not a writable map image: {} x {} with {} pixels, resolution {}, origin {:?}",
                img.width,
                img.height,
                img.pixels.len(),
                img.resolution,
                img.origin
            ),
        ))
    }
}

/// Writes `dir/stem.pgm` (binary P5) and `dir/stem.yaml` (map_server metadata with
/// `image: stem.pgm`), each atomically, the image first so that the YAML never
/// points at a missing or stale image.
///
/// # Errors
/// `InvalidInput` for an inconsistent image (pixel count, resolution, non-zero yaw),
/// otherwise I/O errors.
pub fn write_pgm_yaml(dir: &Path, stem: &str, img: &MapImage) -> io::Result<()> {
    check_image(img)?;
    let image_name = format!("{stem}.pgm");
    let pgm = pgm::encode_p5(img.width, img.height, &img.pixels);
    crate::write_atomically(&dir.join(&image_name), |w| io::Write::write_all(w, &pgm))?;
    write_yaml(dir, stem, image_name, img)
}

/// Writes `dir/stem.png` (8-bit grey) and `dir/stem.yaml` (map_server metadata with
/// `image: stem.png`), like [`write_pgm_yaml`]; [`read_map`] reads either file back.
///
/// # Errors
/// As [`write_pgm_yaml`].
pub fn write_png_yaml(dir: &Path, stem: &str, img: &MapImage) -> io::Result<()> {
    check_image(img)?;
    let image_name = format!("{stem}.png");
    write_png_gray(&dir.join(&image_name), img.width, img.height, &img.pixels)?;
    write_yaml(dir, stem, image_name, img)
}

/// The YAML half of [`write_pgm_yaml`] and [`write_png_yaml`].
fn write_yaml(dir: &Path, stem: &str, image_name: String, img: &MapImage) -> io::Result<()> {
    let meta = yaml::MapMeta {
        image: Some(image_name),
        image_line: 0,
        resolution: img.resolution,
        origin: img.origin,
        negate: img.negate,
        occupied_thresh: img.occupied_thresh,
        free_thresh: img.free_thresh,
        // Not written: map_server's default.
        mode: MapMode::Trinary,
    };
    let text = yaml::render(&meta);
    crate::write_atomically(&dir.join(format!("{stem}.yaml")), |w| {
        io::Write::write_all(w, text.as_bytes())
    })
}

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

fn read_bytes(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn is_image(bytes: &[u8]) -> bool {
    bytes.starts_with(PNG_SIGNATURE) || bytes.starts_with(b"P5") || bytes.starts_with(b"P2")
}

/// What a file given as a map is, when it is plainly something else (a log or a
/// bag, the usual mix-up): `None` for anything that may be a map's YAML.
fn not_a_map(bytes: &[u8]) -> Option<&'static str> {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        return Some("a gzip-compressed file (a compressed log?)");
    }
    if bytes.starts_with(b"BZh") {
        return Some("a bzip2-compressed file (a compressed log?)");
    }
    if bytes.starts_with(b"\x89MCAP") {
        return Some("an MCAP file (a ROS 2 bag)");
    }
    if bytes.starts_with(b"SQLite format 3\0") {
        return Some("an SQLite database (a ROS 2 .db3 bag?)");
    }
    // A CARMEN log: its first line that is not a comment names a message.
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(4096)]);
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))?;
    let word = first.split_whitespace().next()?;
    const CARMEN: [&str; 8] = [
        "PARAM",
        "FLASER",
        "RLASER",
        "ODOM",
        "ROBOTLASER1",
        "RAWLASER1",
        "TRUEPOS",
        "SYNC",
    ];
    CARMEN.contains(&word).then_some("a CARMEN log")
}

/// Decodes image bytes (PGM or PNG, by content) to `(width, height, pixels)`.
fn decode_image_bytes(bytes: &[u8], path: &Path) -> Result<(usize, usize, Vec<u8>), MapError> {
    let name = path.display().to_string();
    if bytes.starts_with(PNG_SIGNATURE) {
        png_io::decode(bytes, &name)
    } else if is_image(bytes) {
        pgm::decode(bytes, &name)
    } else {
        Err(MapError::Format {
            path: name,
            message: "not a PGM (P5/P2) or PNG image".into(),
        })
    }
}

fn parse_yaml_bytes(bytes: &[u8], path: &Path) -> Result<yaml::MapMeta, MapError> {
    let name = path.display().to_string();
    let text = std::str::from_utf8(bytes).map_err(|e| MapError::Format {
        path: name.clone(),
        message: format!(
            "not a YAML text file (invalid UTF-8 at byte {})",
            e.valid_up_to()
        ),
    })?;
    yaml::parse(text, &name)
}

fn assemble(meta: yaml::MapMeta, (width, height, pixels): (usize, usize, Vec<u8>)) -> MapImage {
    MapImage {
        width,
        height,
        pixels,
        resolution: meta.resolution,
        origin: meta.origin,
        negate: meta.negate,
        occupied_thresh: meta.occupied_thresh,
        free_thresh: meta.free_thresh,
    }
}

/// Reads a map: a map_server `.yaml` (whose `image:` is found relative to the YAML's
/// directory), or a `.pgm` (P5 or P2, 8-bit) or `.png` (grey, RGB or RGBA, reduced
/// to grey) whose resolution and origin come from a sidecar `.yaml` (or `.yml`) of
/// the same stem. The file type is told by content, not by name.
///
/// # Errors
/// A [`MapError`] naming the offending file: unreadable or missing files, a bare
/// image with no sidecar YAML ("need YAML for resolution"), malformed or truncated
/// images, sizes over [`MAX_SIDE`], non-positive or NaN resolutions, origin yaw ≠ 0,
/// `mode: raw`.
pub fn read_map(path: &Path) -> Result<MapImage, MapError> {
    read_map_with_mode(path).map(|(img, _)| img)
}

/// [`read_map`], with the YAML's `mode` (trinary when the YAML says none).
///
/// # Errors
/// As [`read_map`].
pub fn read_map_with_mode(path: &Path) -> Result<(MapImage, MapMode), MapError> {
    let bytes = read_bytes(path)?;
    if let Some(what) = not_a_map(&bytes) {
        return Err(MapError::Format {
            path: path.display().to_string(),
            message: format!(
                "this is {what}, not a map: a map is a map_server YAML (with the PGM or \
                 PNG it names), or a PGM / PNG with a YAML of the same stem beside it"
            ),
        });
    }
    if !is_image(&bytes) {
        let meta = parse_yaml_bytes(&bytes, path)?;
        let image = meta.image.clone().ok_or_else(|| MapError::Format {
            path: path.display().to_string(),
            message: "missing key image".into(),
        })?;
        let image_path = match path.parent() {
            Some(dir) if Path::new(&image).is_relative() => dir.join(&image),
            _ => PathBuf::from(&image),
        };
        // A missing or unreadable image is the YAML's `image:` line's fault.
        let image_bytes = std::fs::read(&image_path).map_err(|e| MapError::Parse {
            path: path.display().to_string(),
            line: meta.image_line,
            message: format!("image {}: {e}", image_path.display()),
        })?;
        let mode = meta.mode;
        return Ok((
            assemble(meta, decode_image_bytes(&image_bytes, &image_path)?),
            mode,
        ));
    }
    let sidecar = ["yaml", "yml"]
        .iter()
        .map(|ext| path.with_extension(ext))
        .find(|p| p.is_file())
        .ok_or_else(|| MapError::Format {
            path: path.display().to_string(),
            message: format!(
                "need YAML for resolution: no {} next to the image",
                path.with_extension("yaml").file_name().map_or_else(
                    || "sidecar .yaml".into(),
                    |n| n.to_string_lossy().into_owned()
                )
            ),
        })?;
    let meta = parse_yaml_bytes(&read_bytes(&sidecar)?, &sidecar)?;
    let mode = meta.mode;
    Ok((assemble(meta, decode_image_bytes(&bytes, path)?), mode))
}

/// Writes 8-bit grey pixels (row-major, row 0 at the top) as a PNG, atomically.
///
/// # Errors
/// `InvalidInput` if `pixels.len() != width * height` or a side is 0, otherwise I/O
/// errors.
pub fn write_png_gray(path: &Path, width: usize, height: usize, pixels: &[u8]) -> io::Result<()> {
    png_io::write(path, width, height, pixels, png::ColorType::Grayscale, 1)
}

/// Writes 8-bit RGB pixels (3 bytes per pixel, row-major, row 0 at the top) as a
/// PNG, atomically.
///
/// # Errors
/// `InvalidInput` if `rgb.len() != 3 * width * height` or a side is 0, otherwise I/O
/// errors.
pub fn write_png_rgb(path: &Path, width: usize, height: usize, rgb: &[u8]) -> io::Result<()> {
    png_io::write(path, width, height, rgb, png::ColorType::Rgb, 3)
}

/// The image as RGB bytes (grey replicated; `negate` applied so that occupied is
/// dark), ready for [`draw_polyline`] and [`write_png_rgb`].
pub fn rgb_from_image(img: &MapImage) -> Vec<u8> {
    img.pixels
        .iter()
        .flat_map(|&v| {
            let v = if img.negate { 255 - v } else { v };
            [v, v, v]
        })
        .collect()
}

/// Clips the segment `a`–`b` to the box `[0, w] × [0, h]` (Liang–Barsky).
fn clip(a: [f64; 2], b: [f64; 2], w: f64, h: f64) -> Option<([f64; 2], [f64; 2])> {
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d[0], a[0]),
        (d[0], w - a[0]),
        (-d[1], a[1]),
        (d[1], h - a[1]),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                if r > t1 {
                    return None;
                }
                t0 = t0.max(r);
            } else {
                if r < t0 {
                    return None;
                }
                t1 = t1.min(r);
            }
        }
    }
    Some((
        [a[0] + t0 * d[0], a[1] + t0 * d[1]],
        [a[0] + t1 * d[0], a[1] + t1 * d[1]],
    ))
}

/// Draws a polyline given in world coordinates (metres) onto `rgb` (as made by
/// [`rgb_from_image`] for `img`), one pixel wide, clipped to the image.
///
/// Points map to pixels through `img.origin` and `img.resolution`. Non-finite
/// points break the line; a single point draws one pixel. Pixels outside `rgb` (if
/// it does not match `img`) are left alone.
pub fn draw_polyline(rgb: &mut [u8], img: &MapImage, points_in_world: &[[f64; 2]], color: [u8; 3]) {
    if !(img.resolution.is_finite() && img.resolution > 0.0) {
        return;
    }
    let h = img.height as f64;
    // Continuous pixel coordinates: column from the left, row from the top.
    let to_pixel = |p: &[f64; 2]| {
        [
            (p[0] - img.origin[0]) / img.resolution,
            h - (p[1] - img.origin[1]) / img.resolution,
        ]
    };
    render::trace_in_image(points_in_world, to_pixel, img.width, img.height, |c| {
        let i = (c.y as usize * img.width + c.x as usize) * 3;
        if let Some(px) = rgb.get_mut(i..i + 3) {
            px.copy_from_slice(&color);
        }
    });
}

/// The frame of the observed part of a grid with `margin_cells` of unknown around
/// it (what [`image_from_grid`] covers); `None` when nothing was observed.
pub fn grid_frame(grid: &OccupancyGrid, margin_cells: usize) -> Option<Frame> {
    Some(Frame::around(
        grid.known_bounds()?,
        margin_cells,
        grid.resolution(),
    ))
}

/// The pixel of each cell of `grid` (see the module docs).
fn grid_pixels(grid: &OccupancyGrid) -> impl Fn(CellIndex) -> u8 + '_ {
    let mut lut = [0u8; 256];
    for (i, slot) in lut.iter_mut().enumerate() {
        *slot = pixel_from_log_odds(i as u8 as i8, DEFAULT_OCCUPIED_THRESH, DEFAULT_FREE_THRESH);
    }
    move |c| lut[grid.log_odds(c) as u8 as usize]
}

/// Writes a grid's map files, each streamed row by row and atomically:
/// `dir/stem.pgm` + `dir/stem.yaml` at one pixel per cell of `frame`, and the
/// picture `dir/stem.png` as `picture` says (shrunk, lines, scale bar).
///
/// # Errors
/// As [`write_pgm_yaml_rows`] and [`write_picture`].
pub fn write_grid_files(
    dir: &Path,
    stem: &str,
    grid: &OccupancyGrid,
    frame: &Frame,
    picture: &Picture<'_>,
) -> io::Result<PictureInfo> {
    write_pgm_yaml_rows(dir, stem, frame, grid_pixels(grid))?;
    write_picture(
        &dir.join(format!("{stem}.png")),
        frame,
        picture,
        grid_pixels(grid),
    )
}

/// The rectangle of cells observed in any of `grids`, each distinct (shared) tile
/// read once.
fn union_of_known_bounds(grids: &[&OccupancyGrid]) -> Option<CellRect> {
    let mut seen = std::collections::HashSet::new();
    emslam_core::grid::known_bounds_of(
        grids
            .iter()
            .flat_map(|g| g.tiles())
            .filter(|(_, tile)| seen.insert(std::sync::Arc::as_ptr(tile))),
    )
}

/// Writes the expected map of `grids` weighted by `weights` as `dir/stem.pgm` +
/// `dir/stem.yaml` (grey levels without thresholds, one pixel per cell) and the
/// picture `dir/stem.png`, streamed: the expected map is computed one row of tiles
/// at a time over crops of the grids (which share their tiles), so memory stays at
/// one band of the map whatever its size. Returns `Ok(None)` when nothing is
/// observed.
///
/// # Errors
/// `InvalidInput` for unusable weights, otherwise as [`write_grid_files`].
pub fn write_expected_map_files(
    dir: &Path,
    stem: &str,
    grids: &[&OccupancyGrid],
    weights: &[f64],
    margin_cells: usize,
    picture: &Picture<'_>,
) -> io::Result<Option<PictureInfo>> {
    emslam_core::expected::normalized_weights(weights, grids.len())
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))?;
    let Some(bounds) = union_of_known_bounds(grids) else {
        return Ok(None);
    };
    let resolution = grids[0].resolution();
    let frame = Frame::around(bounds, margin_cells, resolution);
    let (tmin, _) = frame.bounds.min.split();
    let (tmax, _) = frame.bounds.max.split();
    let banded = || {
        let mut band: Option<(i32, Option<ExpectedMap>)> = None;
        move |c: CellIndex| {
            let (t, _) = c.split();
            if band.as_ref().is_none_or(|(row, _)| *row != t.y) {
                let lo = emslam_core::grid::tiles::TileIndex { x: tmin.x, y: t.y };
                let hi = emslam_core::grid::tiles::TileIndex { x: tmax.x, y: t.y };
                let crops: Vec<OccupancyGrid> = grids.iter().map(|g| g.crop(lo, hi)).collect();
                let refs: Vec<&OccupancyGrid> = crops.iter().collect();
                let em = emslam_core::expected_map(&refs, weights)
                    .ok()
                    .map(|(em, _)| em);
                band = Some((t.y, em));
            }
            match band.as_ref().and_then(|(_, em)| em.as_ref()) {
                Some(em) => pixel_from_probability(em.p(c)),
                None => UNKNOWN_PIXEL,
            }
        }
    };
    write_pgm_yaml_rows(dir, stem, &frame, banded())?;
    write_picture(&dir.join(format!("{stem}.png")), &frame, picture, banded()).map(Some)
}

/// Writes a grey map image held in memory (as [`image_from_expected_map`] and
/// [`image_from_grid`] make) as a picture: shrunk, with `picture`'s lines and scale
/// bar, like every other map picture.
///
/// # Errors
/// `InvalidInput` when the pixels do not fill the image; otherwise as
/// [`write_picture`].
pub fn write_image_picture(
    path: &Path,
    img: &MapImage,
    picture: &Picture<'_>,
) -> io::Result<PictureInfo> {
    if img.width == 0 || img.height == 0 || img.pixels.len() != img.width * img.height {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}: a {} x {} image needs {} pixels, not {}",
                path.display(),
                img.width,
                img.height,
                img.width * img.height,
                img.pixels.len()
            ),
        ));
    }
    // The image's pixels as cells of a lattice whose lower-left cell is (0, 0); the
    // picture's scale and lines only need the resolution and the origin in metres.
    let (w, h) = (img.width as i32, img.height as i32);
    let min = CellIndex {
        x: (img.origin[0] / img.resolution).round() as i32,
        y: (img.origin[1] / img.resolution).round() as i32,
    };
    let frame = Frame::around(
        CellRect {
            min,
            max: CellIndex {
                x: min.x + w - 1,
                y: min.y + h - 1,
            },
        },
        0,
        img.resolution,
    );
    write_picture(path, &frame, picture, |c| {
        let (col, row) = ((c.x - min.x) as usize, (h - 1 - (c.y - min.y)) as usize);
        img.pixels[row * img.width + col]
    })
}

/// Writes an expected map held in memory as a picture (shrunk, scale bar), cropped
/// like [`image_from_expected_map`]; `Ok(None)` when nothing is observed.
///
/// # Errors
/// As [`write_picture`].
pub fn write_expected_map_picture(
    path: &Path,
    em: &ExpectedMap,
    margin_cells: usize,
    picture: &Picture<'_>,
) -> io::Result<Option<PictureInfo>> {
    let observed = |p: f32| (p - 0.5).abs() > OBSERVED_TOLERANCE;
    let Some(bounds) = em
        .cells()
        .filter(|&(_, p)| observed(p))
        .map(|(c, _)| CellRect { min: c, max: c })
        .reduce(|a, b| a.union(&b))
    else {
        return Ok(None);
    };
    let frame = Frame::around(bounds, margin_cells, em.resolution());
    write_picture(path, &frame, picture, |c| pixel_from_probability(em.p(c))).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_grid() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.1);
        for x in -3..=4 {
            for y in 2..=5 {
                g.set_log_odds(CellIndex { x, y }, -40);
            }
        }
        g.set_log_odds(CellIndex { x: 4, y: 5 }, 60);
        g.set_log_odds(CellIndex { x: -3, y: 2 }, 5);
        g
    }

    #[test]
    fn pixel_rule() {
        assert_eq!(pixel_from_log_odds(0, 0.65, 0.196), 205);
        assert_eq!(pixel_from_log_odds(100, 0.65, 0.196), 0);
        assert_eq!(pixel_from_log_odds(-100, 0.65, 0.196), 254);
        for v in -127i8..=127 {
            let px = pixel_from_log_odds(v, 0.65, 0.196);
            assert_eq!(px == 205, v == 0, "log-odds {v}");
        }
        // A cell at p just above free_thresh would round to 205.
        let l = (1..127i8)
            .map(|k| -k)
            .find(|&l| (255.0 * (1.0 - f64::from(p_occupied(l)))).round() as u8 == 205);
        if let Some(l) = l {
            assert_eq!(pixel_from_log_odds(l, 0.65, 0.196), 204);
        }
    }

    #[test]
    fn an_image_picture_holds_the_image_and_a_scale_bar_under_it() {
        let img = image_from_grid(&sample_grid(), 40).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let bare = Picture {
            scale_bar: false,
            ..Picture::default()
        };
        let info = write_image_picture(&path, &img, &bare).unwrap();
        assert_eq!((info.width, info.height), (img.width, img.height));
        let (w, h, px) = png_io::decode(&std::fs::read(&path).unwrap(), "p").unwrap();
        assert_eq!((w, h), (img.width, img.height));
        assert_eq!(px, img.pixels, "pixel for pixel, north up");
        // With the bar: the same rows on top, the strip below.
        let info = write_image_picture(&path, &img, &Picture::default()).unwrap();
        assert_eq!(info.map_height, img.height);
        assert!(info.height > img.height && info.scale_bar_m > 0.0);
        let short = MapImage {
            pixels: vec![0; 3],
            ..img
        };
        assert!(write_image_picture(&path, &short, &bare).is_err());
    }

    #[test]
    fn image_layout_is_north_up_with_margin() {
        let g = sample_grid();
        let img = image_from_grid(&g, 2).unwrap();
        assert_eq!((img.width, img.height), (8 + 4, 4 + 4));
        assert!((img.origin[0] - (-5.0 * 0.1)).abs() < 1e-12);
        assert!((img.origin[1] - 0.0).abs() < 1e-12);
        // Top-left of the known block is cell (-3, 5): row 2, column 2.
        let at = |col: usize, row: usize| img.pixels[row * img.width + col];
        assert_eq!(at(2, 2), 254);
        assert_eq!(at(9, 2), 0, "occupied cell (4, 5) at the top right");
        assert_eq!(at(0, 0), 205);
        let mid = at(2, 5);
        assert!(mid > 89 && mid < 205 && mid != 205, "in-between cell {mid}");
        assert!(image_from_grid(&OccupancyGrid::new(0.1), 3).is_none());
    }

    #[test]
    fn expected_map_image_is_grey_levels_with_unknown_205() {
        use emslam_core::expected::expected_map;
        let g = sample_grid();
        let mut other = g.clone();
        other.set_log_odds(CellIndex { x: 4, y: 5 }, -20);
        let (em, _) = expected_map(&[&g, &other], &[1.0, 1.0]).unwrap();
        let img = image_from_expected_map(&em, 2).unwrap();
        let grid_img = image_from_grid(&g, 2).unwrap();
        assert_eq!(
            (img.width, img.height, img.origin),
            (grid_img.width, grid_img.height, grid_img.origin)
        );
        let at = |col: usize, row: usize| img.pixels[row * img.width + col];
        assert_eq!(at(0, 0), 205);
        let free = (255.0 * (1.0 - f64::from(p_occupied(-40)))).round() as u8;
        assert_eq!(at(2, 2), free, "no thresholding");
        // The disputed cell (4, 5): half occupied, half free.
        let p = 0.5 * (f64::from(p_occupied(60)) + f64::from(p_occupied(-20)));
        assert_eq!(at(9, 2), (255.0 * (1.0 - p)).round() as u8);
        assert_eq!(pixel_from_probability(0.5), 205);
        assert_eq!(pixel_from_probability(1.0 - 205.0 / 255.0), 204);
        assert_eq!(pixel_from_probability(1.0), 0);
        assert_eq!(pixel_from_probability(0.0), 255);
        let empty = expected_map(&[&OccupancyGrid::new(0.1)], &[1.0]).unwrap().0;
        assert!(image_from_expected_map(&empty, 3).is_none());
    }

    #[test]
    fn png_yaml_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let img = image_from_grid(&sample_grid(), 1).unwrap();
        write_png_yaml(dir.path(), "m", &img).unwrap();
        assert_eq!(read_map(&dir.path().join("m.yaml")).unwrap(), img);
        assert_eq!(read_map(&dir.path().join("m.png")).unwrap(), img);
    }

    #[test]
    fn grid_image_grid_keeps_classes_and_places() {
        let g = sample_grid();
        let img = image_from_grid(&g, 1).unwrap();
        let back = grid_from_image(&img);
        assert_eq!(back.known_bounds(), g.known_bounds());
        let b = g.known_bounds().unwrap();
        for y in b.min.y - 1..=b.max.y + 1 {
            for x in b.min.x - 1..=b.max.x + 1 {
                let c = CellIndex { x, y };
                let (p, q) = (g.p_occupied(c), back.p_occupied(c));
                assert_eq!(g.log_odds(c) == 0, back.log_odds(c) == 0, "{c:?}");
                assert_eq!(p > 0.65, q > 0.65, "{c:?}");
                assert_eq!(p < 0.196, q < 0.196, "{c:?}");
                if (0.196..=0.65).contains(&p) {
                    assert!((p - q).abs() < 0.01, "{c:?}: {p} vs {q}");
                }
            }
        }
        let mut negated = img.clone();
        negated.negate = true;
        for v in &mut negated.pixels {
            *v = 255 - *v;
        }
        let back2 = grid_from_image(&negated);
        assert_eq!(back2.known_bounds(), g.known_bounds());
        assert_eq!(
            back2.log_odds(CellIndex { x: 4, y: 5 }),
            back.log_odds(CellIndex { x: 4, y: 5 })
        );
    }

    #[test]
    fn polyline_is_clipped_and_lands_on_the_right_pixels() {
        let img = MapImage {
            width: 10,
            height: 5,
            pixels: vec![205; 50],
            resolution: 0.5,
            origin: [-1.0, -1.0, 0.0],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
        };
        let mut rgb = rgb_from_image(&img);
        assert_eq!(rgb.len(), 150);
        let red = [255, 0, 0];
        // Along world y = 0.25 (row 2 from the top: rows cover y in [1.0, 1.5) at row 0).
        draw_polyline(&mut rgb, &img, &[[-100.0, 0.25], [100.0, 0.25]], red);
        for col in 0..10 {
            let i = (2 * 10 + col) * 3;
            assert_eq!(&rgb[i..i + 3], &red, "col {col}");
        }
        let painted = rgb.chunks(3).filter(|p| p == &red).count();
        assert_eq!(painted, 10);
        // Entirely outside, NaN and a single point.
        let before = rgb.clone();
        draw_polyline(
            &mut rgb,
            &img,
            &[[-100.0, 50.0], [100.0, 50.0]],
            [0, 0, 255],
        );
        draw_polyline(&mut rgb, &img, &[[f64::NAN, 0.0], [1.0, 1.0]], [0, 0, 255]);
        assert_eq!(rgb, before);
        draw_polyline(&mut rgb, &img, &[[-0.9, -0.9]], [0, 255, 0]);
        let i = (4 * 10) * 3;
        assert_eq!(&rgb[i..i + 3], &[0, 255, 0]);
        // A diagonal through the whole image touches a connected run of pixels.
        let mut rgb = rgb_from_image(&img);
        draw_polyline(&mut rgb, &img, &[[-1.0, -1.0], [4.0, 1.5]], red);
        assert_eq!(rgb.chunks(3).filter(|p| p == &red).count(), 10);
        // A wrong-sized buffer is not a panic.
        draw_polyline(&mut [0u8; 7], &img, &[[-1.0, -1.0], [4.0, 1.5]], red);
    }
}

/// No bytes make the map parsers panic: random input, and random mutations of
/// valid PGM, PNG and YAML files.
#[cfg(test)]
mod no_panic {
    use proptest::prelude::*;

    fn valid_pgm() -> Vec<u8> {
        super::pgm::encode_p5(7, 5, &(0..35).map(|i| (i * 7) as u8).collect::<Vec<_>>())
    }

    fn valid_png() -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut e = png::Encoder::new(&mut out, 6, 4);
            e.set_color(png::ColorType::Rgba);
            e.set_depth(png::BitDepth::Eight);
            let mut w = e.write_header().unwrap();
            w.write_image_data(&[128u8; 6 * 4 * 4]).unwrap();
            w.finish().unwrap();
        }
        out
    }

    const VALID_YAML: &str = "image: 'a b.pgm'\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\n\
                              negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: scale\n";

    fn check(bytes: &[u8]) {
        if let Ok((w, h, px)) = super::pgm::decode(bytes, "x.pgm") {
            assert_eq!(w * h, px.len());
        }
        if let Ok((w, h, px)) = super::png_io::decode(bytes, "x.png") {
            assert_eq!(w * h, px.len());
        }
        if let Ok(text) = std::str::from_utf8(bytes)
            && let Ok(meta) = super::yaml::parse(text, "x.yaml")
        {
            assert!(meta.resolution > 0.0 && meta.resolution.is_finite());
        }
    }

    fn mutated(base: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
        let len = base.len();
        (
            proptest::collection::vec((0..len, any::<u8>()), 0..6),
            0..=len,
        )
            .prop_map(move |(flips, keep)| {
                let mut b = base.clone();
                for (i, v) in flips {
                    b[i] = v;
                }
                b.truncate(keep);
                b
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]

        #[test]
        fn random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            check(&bytes);
            let mut with_magic = b"P5".to_vec();
            with_magic.extend_from_slice(&bytes);
            check(&with_magic);
        }

        #[test]
        fn mutated_pgm(bytes in mutated(valid_pgm())) { check(&bytes); }

        #[test]
        fn mutated_png(bytes in mutated(valid_png())) { check(&bytes); }

        #[test]
        fn mutated_yaml(bytes in mutated(VALID_YAML.as_bytes().to_vec())) { check(&bytes); }
    }
}

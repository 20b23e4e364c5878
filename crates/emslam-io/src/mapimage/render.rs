//! Map images written row by row, so that no output needs the whole image in
//! memory: a [`Frame`] (a rectangle of cells, north up) is read one row of cells at
//! a time from a pixel function and streamed into a PGM ([`write_pgm_yaml_rows`], full
//! resolution: the data) or a PNG picture ([`write_picture`]: for people, shrunk to
//! at most [`Picture::max_side`] pixels a side, with polylines such as the robot's
//! path and a scale bar in metres, in a white strip under the map so that it hides
//! no cell). Peak memory is a few rows of the image, plus the
//! pixels of the polylines and the scale bar's small patch.
//!
//! A shrunk picture shows each block of `k × k` cells as its darkest observed cell
//! (unknown only if every cell of the block is unknown), so thin walls stay visible
//! however large the building.

use std::io::{self, Write};
use std::path::Path;

use emslam_core::grid::CellRect;
use emslam_core::grid::raycast::trace_line;
use emslam_core::grid::tiles::CellIndex;

use super::{UNKNOWN_PIXEL, yaml};

/// Longest side of a map picture by default, pixels: readable in any viewer, and
/// at most 8 000 × 8 000 × 3 bytes even when decoded whole.
pub const DEFAULT_MAX_SIDE: usize = 8000;

/// A rectangle of cells drawn one pixel per cell at full resolution, top row (the
/// largest `y`) first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The cells, inclusive.
    pub bounds: CellRect,
    /// Side of a cell, metres.
    pub resolution: f64,
}

impl Frame {
    /// `bounds` grown by `margin_cells` on every side (capped so that indices stay
    /// within the lattice).
    pub fn around(bounds: CellRect, margin_cells: usize, resolution: f64) -> Frame {
        let m = margin_cells.min(1 << 20) as i32;
        Frame {
            bounds: CellRect {
                min: CellIndex {
                    x: bounds.min.x.saturating_sub(m),
                    y: bounds.min.y.saturating_sub(m),
                },
                max: CellIndex {
                    x: bounds.max.x.saturating_add(m),
                    y: bounds.max.y.saturating_add(m),
                },
            },
            resolution,
        }
    }

    /// Pixels per row at full resolution.
    pub fn width(&self) -> usize {
        self.bounds.width()
    }

    /// Rows at full resolution.
    pub fn height(&self) -> usize {
        self.bounds.height()
    }

    /// World pose `[x, y, 0]` of the lower-left corner of the lower-left cell.
    pub fn origin(&self) -> [f64; 3] {
        [
            f64::from(self.bounds.min.x) * self.resolution,
            f64::from(self.bounds.min.y) * self.resolution,
            0.0,
        ]
    }

    /// Fills `out` (one value per column) with row `row` (0 at the top).
    fn fill_row(&self, row: usize, out: &mut [u8], pixel: &mut impl FnMut(CellIndex) -> u8) {
        let y = self.bounds.max.y - row as i32;
        for (x, v) in (self.bounds.min.x..).zip(out.iter_mut()) {
            *v = pixel(CellIndex { x, y });
        }
    }
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

fn check_frame(frame: &Frame) -> io::Result<()> {
    let ok = frame.bounds.max.x >= frame.bounds.min.x
        && frame.bounds.max.y >= frame.bounds.min.y
        && frame.width() <= super::MAX_SIDE
        && frame.height() <= super::MAX_SIDE
        && frame.resolution.is_finite()
        && frame.resolution > 0.0;
    if ok {
        Ok(())
    } else {
        Err(invalid(format!(
            "cannot draw a map of {} x {} cells of {} m (at most {} a side)",
            frame.bounds.max.x as i64 - frame.bounds.min.x as i64 + 1,
            frame.bounds.max.y as i64 - frame.bounds.min.y as i64 + 1,
            frame.resolution,
            super::MAX_SIDE
        )))
    }
}

/// Writes `dir/stem.pgm` (binary P5, one pixel per cell of `frame` from `pixel`,
/// streamed row by row) and `dir/stem.yaml` (map_server metadata), each atomically,
/// the image first.
///
/// # Errors
/// `InvalidInput` for an empty or oversized frame, otherwise I/O errors.
pub fn write_pgm_yaml_rows(
    dir: &Path,
    stem: &str,
    frame: &Frame,
    mut pixel: impl FnMut(CellIndex) -> u8,
) -> io::Result<()> {
    check_frame(frame)?;
    let (w, h) = (frame.width(), frame.height());
    let image_name = format!("{stem}.pgm");
    crate::write_atomically(&dir.join(&image_name), |file| {
        write!(file, "P5\n{w} {h}\n255\n")?;
        let mut row = vec![0u8; w];
        for r in 0..h {
            frame.fill_row(r, &mut row, &mut pixel);
            file.write_all(&row)?;
        }
        Ok(())
    })?;
    let meta = yaml::MapMeta {
        image: Some(image_name),
        image_line: 0,
        resolution: frame.resolution,
        origin: frame.origin(),
        negate: false,
        occupied_thresh: super::DEFAULT_OCCUPIED_THRESH,
        free_thresh: super::DEFAULT_FREE_THRESH,
        mode: super::MapMode::Trinary,
    };
    let text = yaml::render(&meta);
    crate::write_atomically(&dir.join(format!("{stem}.yaml")), |w| {
        w.write_all(text.as_bytes())
    })
}

/// A line to draw on a picture: points in world coordinates (metres) and a colour.
#[derive(Clone, Copy, Debug)]
pub struct Polyline<'a> {
    /// The points; a non-finite point breaks the line.
    pub points_in_world: &'a [[f64; 2]],
    /// RGB.
    pub color: [u8; 3],
}

/// How a map picture is drawn.
#[derive(Clone, Copy, Debug)]
pub struct Picture<'a> {
    /// Longest side, pixels: larger maps are shrunk by a whole factor to fit.
    pub max_side: usize,
    /// Lines drawn over the map, later ones on top.
    pub lines: &'a [Polyline<'a>],
    /// Draw a scale bar in metres in the lower-left corner.
    pub scale_bar: bool,
}

impl Default for Picture<'_> {
    fn default() -> Self {
        Picture {
            max_side: DEFAULT_MAX_SIDE,
            lines: &[],
            scale_bar: true,
        }
    }
}

/// What [`write_picture`] wrote.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PictureInfo {
    /// Pixels per row.
    pub width: usize,
    /// Rows: the map's, and the strip under it that holds the scale bar.
    pub height: usize,
    /// Rows of the map itself (the picture's first rows).
    pub map_height: usize,
    /// Cells per pixel side (1: full resolution).
    pub cells_per_pixel: usize,
    /// Metres per pixel side.
    pub metres_per_pixel: f64,
    /// Length of the scale bar, metres (0 without one).
    pub scale_bar_m: f64,
}

/// The pixels the polylines cover in a `w × h` picture whose pixels are
/// `metres_per_pixel` wide with the top-left corner at `top_left` (world), sorted
/// by row, as `(row, column, colour)`.
fn polyline_pixels(
    lines: &[Polyline<'_>],
    top_left: [f64; 2],
    metres_per_pixel: f64,
    w: usize,
    h: usize,
) -> Vec<(u32, u32, [u8; 3])> {
    let mut out = Vec::new();
    for (order, line) in lines.iter().enumerate() {
        let to_pixel = |p: &[f64; 2]| {
            [
                (p[0] - top_left[0]) / metres_per_pixel,
                (top_left[1] - p[1]) / metres_per_pixel,
            ]
        };
        trace_in_image(line.points_in_world, to_pixel, w, h, |c| {
            out.push((order, c.y as u32, c.x as u32, line.color));
        });
    }
    // Later lines on top: sort by row, and within a pixel keep the last line's colour.
    out.sort_by_key(|&(order, row, col, _)| (row, col, order));
    out.into_iter()
        .map(|(_, r, c, color)| (r, c, color))
        .collect()
}

/// A round length for a scale bar about a fifth of `width_m` metres: 1, 2 or 5 × 10ⁿ.
pub(crate) fn scale_bar_metres(width_m: f64) -> f64 {
    let target = width_m / 5.0;
    let base = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|s| s * base)
        .find(|&l| l <= target)
        .unwrap_or(base)
}

pub(crate) fn metres_label(m: f64) -> String {
    if m >= 1.0 {
        format!("{m:.0} m")
    } else if m >= 0.01 {
        format!("{:.0} cm", m * 100.0)
    } else {
        format!("{:.0} mm", m * 1000.0)
    }
}

/// Writes a map picture of `frame` (grey cells from `pixel`) as an RGB PNG,
/// atomically, streamed row by row (see the module docs).
///
/// # Errors
/// `InvalidInput` for an empty or oversized frame or `max_side` 0, otherwise I/O
/// errors.
pub fn write_picture(
    path: &Path,
    frame: &Frame,
    picture: &Picture<'_>,
    mut pixel: impl FnMut(CellIndex) -> u8,
) -> io::Result<PictureInfo> {
    check_frame(frame)?;
    if picture.max_side == 0 {
        return Err(invalid("a picture needs max_side > 0".into()));
    }
    let (w, h) = (frame.width(), frame.height());
    let k = w.max(h).div_ceil(picture.max_side).max(1);
    let (out_w, out_h) = (w.div_ceil(k), h.div_ceil(k));
    let metres_per_pixel = frame.resolution * k as f64;
    let origin = frame.origin();
    let top_left = [origin[0], origin[1] + h as f64 * frame.resolution];
    let lines = polyline_pixels(picture.lines, top_left, metres_per_pixel, out_w, out_h);

    // The scale bar: a patch in a white strip under the map, at its left, if the
    // map is wide enough. Under, not over: pasted on the map it hid its corner.
    let mut bar: Option<(usize, usize, usize, usize, Vec<u8>)> = None;
    let mut strip_h = 0;
    let mut scale_bar_m = 0.0;
    if picture.scale_bar {
        let length_m = scale_bar_metres(out_w as f64 * metres_per_pixel);
        let bar_px = (length_m / metres_per_pixel).round() as u32;
        if bar_px >= 4
            && let Ok((pw, ph, rgb)) = crate::plot::scale_bar_patch(
                bar_px,
                &metres_label(length_m),
                // Text 16 px tall up to 1 500 px pictures, proportionally larger beyond.
                (out_w.max(out_h) / 1500).max(1) as u32,
            )
        {
            let (pw, ph) = (pw as usize, ph as usize);
            let gap = 8 * (ph / 34).max(1);
            if pw + gap <= out_w {
                strip_h = ph + 2 * gap;
                bar = Some((gap, out_h + gap, pw, ph, rgb));
                scale_bar_m = length_m;
            }
        }
    }

    let total_h = out_h + strip_h;
    let (Ok(pw), Ok(ph)) = (u32::try_from(out_w), u32::try_from(total_h)) else {
        return Err(invalid(format!("{out_w} x {total_h} is too large for PNG")));
    };
    crate::write_atomically(path, |file| {
        let mut encoder = png::Encoder::new(file, pw, ph);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(super::png_io::to_io)?;
        let mut stream = writer.stream_writer().map_err(super::png_io::to_io)?;
        let mut cells = vec![0u8; w];
        let mut block = vec![UNKNOWN_PIXEL; out_w];
        let mut rgb = vec![0u8; out_w * 3];
        let mut next_line = 0usize;
        for r in 0..out_h {
            block.fill(UNKNOWN_PIXEL);
            for cell_row in r * k..((r + 1) * k).min(h) {
                frame.fill_row(cell_row, &mut cells, &mut pixel);
                for (x, &v) in cells.iter().enumerate() {
                    let b = &mut block[x / k];
                    // Observed beats unknown; among observed, the darkest wins.
                    if v != UNKNOWN_PIXEL && (*b == UNKNOWN_PIXEL || v < *b) {
                        *b = v;
                    }
                }
            }
            for (px, &v) in rgb.chunks_exact_mut(3).zip(&block) {
                px.fill(v);
            }
            while let Some(&(row, col, color)) = lines.get(next_line) {
                if row as usize != r {
                    break;
                }
                let i = col as usize * 3;
                rgb[i..i + 3].copy_from_slice(&color);
                next_line += 1;
            }
            stream.write_all(&rgb)?;
        }
        for r in out_h..total_h {
            rgb.fill(255);
            if let Some((x0, y0, bw, bh, patch)) = &bar
                && (*y0..y0 + bh).contains(&r)
            {
                let src = &patch[(r - y0) * bw * 3..(r - y0 + 1) * bw * 3];
                rgb[x0 * 3..(x0 + bw) * 3].copy_from_slice(src);
            }
            stream.write_all(&rgb)?;
        }
        stream.finish().map_err(super::png_io::to_io)?;
        writer.finish().map_err(super::png_io::to_io)
    })?;
    Ok(PictureInfo {
        width: out_w,
        height: total_h,
        map_height: out_h,
        cells_per_pixel: k,
        metres_per_pixel,
        scale_bar_m,
    })
}

/// Calls `plot` for every pixel of a `w × h` image (columns and rows from the top
/// left) that the polyline crosses; `to_pixel` maps a world point to continuous
/// pixel coordinates. Segments are clipped to the image; a single point plots one
/// pixel; non-finite points break the line.
pub(super) fn trace_in_image(
    points_in_world: &[[f64; 2]],
    to_pixel: impl Fn(&[f64; 2]) -> [f64; 2],
    w: usize,
    h: usize,
    mut plot: impl FnMut(CellIndex),
) {
    if w == 0 || h == 0 {
        return;
    }
    let (wf, hf) = (w as f64, h as f64);
    // Images are at most MAX_SIDE pixels a side, so columns and rows fit in i32.
    let cell = |p: [f64; 2]| CellIndex {
        x: (p[0].floor() as i64).clamp(0, w as i64 - 1) as i32,
        y: (p[1].floor() as i64).clamp(0, h as i64 - 1) as i32,
    };
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    if let [only] = points_in_world {
        let p = to_pixel(only);
        if finite(&p) && (0.0..wf).contains(&p[0]) && (0.0..hf).contains(&p[1]) {
            plot(cell(p));
        }
        return;
    }
    for pair in points_in_world.windows(2) {
        let (a, b) = (to_pixel(&pair[0]), to_pixel(&pair[1]));
        if !(finite(&a) && finite(&b)) {
            continue;
        }
        let Some((a, b)) = super::clip(a, b, wf, hf) else {
            continue;
        };
        // Both end points are inside after clipping, and so is every pixel between.
        let end = cell(b);
        trace_line(cell(a), end, &mut plot);
        plot(end);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: i32, h: i32) -> Frame {
        Frame {
            bounds: CellRect {
                min: CellIndex { x: 0, y: 0 },
                max: CellIndex { x: w - 1, y: h - 1 },
            },
            resolution: 0.1,
        }
    }

    #[test]
    fn scale_bars_are_round_lengths() {
        assert_eq!(scale_bar_metres(100.0), 20.0);
        assert_eq!(scale_bar_metres(60.0), 10.0);
        assert_eq!(scale_bar_metres(30.0), 5.0);
        assert_eq!(scale_bar_metres(0.3), 0.05);
        assert_eq!(metres_label(20.0), "20 m");
        assert_eq!(metres_label(0.05), "5 cm");
    }

    #[test]
    fn large_maps_are_shrunk_keeping_walls() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        // 1000 x 300 cells, free, with one wall cell in each 10 x 10 block column 5.
        let f = frame(1000, 300);
        let info = write_picture(
            &path,
            &f,
            &Picture {
                max_side: 100,
                lines: &[],
                scale_bar: false,
            },
            |c| {
                if c.x % 10 == 5 && c.y % 10 == 3 {
                    0
                } else {
                    254
                }
            },
        )
        .unwrap();
        assert_eq!(
            (info.width, info.height, info.cells_per_pixel),
            (100, 30, 10)
        );
        assert!((info.metres_per_pixel - 1.0).abs() < 1e-12);
        let (w, h, px) = super::super::png_io::decode(&std::fs::read(&path).unwrap(), "p").unwrap();
        assert_eq!((w, h), (100, 30));
        assert!(px.iter().all(|&v| v == 0), "every block holds a wall");
    }

    #[test]
    fn lines_and_scale_bar_land_where_they_should() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let f = frame(400, 200);
        // A horizontal path along y = 10.05 m, the middle of row 99 from the top.
        let path_pts = [[-5.0, 10.05], [50.0, 10.05]];
        let lines = [Polyline {
            points_in_world: &path_pts,
            color: [220, 30, 30],
        }];
        let info = write_picture(
            &path,
            &f,
            &Picture {
                max_side: 8000,
                lines: &lines,
                scale_bar: true,
            },
            |_| 254,
        )
        .unwrap();
        assert_eq!(info.cells_per_pixel, 1);
        assert_eq!(info.scale_bar_m, 5.0);
        assert_eq!(info.map_height, 200);
        assert_eq!(info.height, 200 + 34 + 2 * 8, "a strip under the map");
        let bytes = std::fs::read(&path).unwrap();
        let mut decoder = png::Decoder::new(std::io::Cursor::new(&bytes[..]));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        let at = |col: usize, row: usize| &buf[(row * 400 + col) * 3..(row * 400 + col) * 3 + 3];
        for col in [0, 200, 399] {
            assert_eq!(at(col, 99), &[220, 30, 30], "col {col}");
        }
        assert_eq!(at(200, 98), &[254, 254, 254]);
        // The bar (black) is 50 pixels (5 m) long, under the map's lower-left
        // corner, which it leaves as it was.
        let dark = (0..400).filter(|&c| at(c, 200 + 8 + 14)[0] == 0).count();
        assert!((50..=53).contains(&dark), "{dark}");
        for row in 150..200 {
            for col in 0..100 {
                assert_eq!(at(col, row), &[254, 254, 254], "({col}, {row})");
            }
        }
    }

    #[test]
    fn pgm_rows_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let f = frame(7, 3);
        write_pgm_yaml_rows(dir.path(), "m", &f, |c| (c.x * 10 + c.y) as u8).unwrap();
        let img = super::super::read_map(&dir.path().join("m.yaml")).unwrap();
        assert_eq!((img.width, img.height), (7, 3));
        // Row 0 is the top (y = 2).
        assert_eq!(img.pixels[0], 2);
        assert_eq!(img.pixels[7 + 3], 31);
        assert_eq!(img.origin, [0.0, 0.0, 0.0]);
    }
}

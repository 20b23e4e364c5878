//! Every picture emslam draws that is not a raster map: line charts and heat maps
//! ([`charts`]: the paper's figures, `uncertainty.png`) and free-form composites
//! ([`canvas`]: the exploration decisions), drawn with `plotters` into an
//! in-memory RGB buffer ([`Rgb`]) that is written with
//! [`crate::mapimage::write_png_rgb`], so a picture appears atomically like every
//! other output. Legends and labels are placed by [`layout`] so that they hide no
//! data.
//!
//! Text is set in DejaVu Sans, shipped once in `assets/` with its licence and
//! compiled in, so plotting needs no system fonts and works headless; [`text`]
//! lays it out glyph by glyph (plotters' own layout loses the side bearings).
//!
//! The data is plain numbers, so this module knows nothing of particle filters;
//! the callers decide what goes in which panel.

pub mod canvas;
pub mod charts;
pub mod layout;
pub mod text;

use std::io;
use std::path::Path;
use std::sync::OnceLock;

use plotters::style::{FontStyle, register_font};

pub use canvas::{Area, BarChart, BarSeries, Canvas};
pub use charts::{
    Annotation, Band, HeatMap, Marker, MarkerStyle, Panel, PanelLayout, Series, Stroke, heat_maps,
    line_charts, line_charts_with_layout,
};

/// Font family name the shipped font is registered under.
pub const FONT: &str = "sans-serif";

/// DejaVu Sans (Bitstream Vera licence, see `assets/DejaVuSans-LICENSE.txt`).
pub static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the shipped font as [`FONT`] (once; later calls return at once).
///
/// # Errors
/// When the font does not parse (never, for the file in the repository).
pub fn register_shipped_font() -> io::Result<()> {
    static READY: OnceLock<bool> = OnceLock::new();
    if *READY.get_or_init(|| register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok()) {
        Ok(())
    } else {
        Err(plot_error("the shipped DejaVu Sans font does not parse"))
    }
}

/// A drawing error as an I/O error (so it travels with the file it was for).
pub fn plot_error(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(format!("cannot draw the plot: {e}"))
}

/// An RGB image, 3 bytes per pixel, row 0 at the top.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rgb {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `3 · width · height` bytes.
    pub pixels: Vec<u8>,
}

impl Rgb {
    /// Writes the image as a PNG at `path`, atomically.
    ///
    /// # Errors
    /// I/O errors, or a buffer whose size does not match the dimensions.
    pub fn write_png(&self, path: &Path) -> io::Result<()> {
        crate::mapimage::write_png_rgb(path, self.width, self.height, &self.pixels)
    }
}

/// The scale bar of a map picture: a white box with a black bar `bar_px` pixels
/// long and its `label` (e.g. "10 m") beside it, drawn `scale` times the size of
/// 16 px text (so it stays readable on a large picture), as RGB bytes of
/// `(width, height, pixels)`, for the row-by-row map renderer to paste in.
pub(crate) fn scale_bar_patch(
    bar_px: u32,
    label: &str,
    scale: u32,
) -> io::Result<(u32, u32, Vec<u8>)> {
    use plotters::prelude::*;
    register_shipped_font()?;
    let k = scale.max(1);
    let text_size = 16.0 * f64::from(k);
    let (label_w, _) = text::text_box(label, text_size);
    let (w, h) = (bar_px + label_w + 34 * k, 34 * k);
    let mut buffer = vec![255u8; w as usize * h as usize * 3];
    {
        let root =
            text::Typeset(BitMapBackend::with_buffer(&mut buffer, (w, h))).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let k = k as i32;
        let (x0, y0) = (10 * k, 12 * k);
        let x1 = x0 + bar_px as i32;
        root.draw(&Rectangle::new(
            [(x0, y0), (x1, y0 + 8 * k)],
            BLACK.filled(),
        ))
        .map_err(plot_error)?;
        for x in [x0, x1] {
            root.draw(&Rectangle::new(
                [(x, y0 - 5 * k), (x + k, y0 + 12 * k)],
                BLACK.filled(),
            ))
            .map_err(plot_error)?;
        }
        root.draw(&Text::new(
            label.to_string(),
            (x1 + 10 * k, y0 - 4 * k),
            (FONT, text_size).into_font().color(&BLACK),
        ))
        .map_err(plot_error)?;
        root.draw(&Rectangle::new(
            [(0, 0), (w as i32 - 1, h as i32 - 1)],
            RGBColor(120, 120, 120).stroke_width(k as u32),
        ))
        .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok((w, h, buffer))
}

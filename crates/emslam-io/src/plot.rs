//! Line plots of measures against a shared x axis (the filter step), one panel per
//! measure stacked top to bottom, with thin vertical lines marking events (the
//! resampling steps) — the layout of Fig. 8 (e)–(h) of Blanco et al. (2008).
//!
//! Drawn with `plotters` into an in-memory RGB buffer and written with
//! [`crate::mapimage::write_png_rgb`], so the PNG appears atomically like every other
//! output. Text is set in DejaVu Sans, shipped in `assets/` with its licence and
//! compiled in: plotting needs no system fonts, so it works headless and in CI.
//!
//! The data is plain slices, so this module knows nothing of particle filters; the
//! command line decides what goes in which panel.

use std::io;
use std::path::Path;
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// Font family name the shipped font is registered under.
const FONT: &str = "sans-serif";

/// DejaVu Sans (Bitstream Vera licence, see `assets/DejaVuSans-LICENSE.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the shipped font once; false if it does not parse (never, for the file
/// in the repository).
fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok())
}

/// One panel: a title (say what and in which unit) and one value per x.
#[derive(Clone, Copy, Debug)]
pub struct Panel<'a> {
    /// Title above the panel, e.g. `"EMMI (bits/cell)"`.
    pub title: &'a str,
    /// One value per entry of [`StepPlot::x`]; non-finite values break the line.
    pub values: &'a [f64],
    /// x positions of events of this panel alone (where its loop-closure detector
    /// fired), drawn as dark green vertical lines.
    pub events: &'a [f64],
}

/// Stacked panels against one x axis.
#[derive(Clone, Copy, Debug)]
pub struct StepPlot<'a> {
    /// The x coordinates, shared by every panel (increasing).
    pub x: &'a [f64],
    /// Label of the x axis, e.g. `"filter update"`.
    pub x_label: &'a str,
    /// The panels, top to bottom.
    pub panels: &'a [Panel<'a>],
    /// x positions of vertical marker lines (e.g. resampling steps).
    pub markers: &'a [f64],
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

fn plot_error(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(format!("cannot draw the plot: {e}"))
}

/// `[lo, hi]` of the finite values, widened so that a constant series still gets a
/// visible band; `[0, 1]` when there is no finite value.
fn value_range(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.05 * lo.abs().max(1.0)
    };
    (lo - pad, hi + pad)
}

/// A y tick: as many decimals as the magnitude needs (`1.5e5` is `150000`, `0.75`
/// stays `0.750`).
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a >= 1000.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.01 || a == 0.0 {
        format!("{v:.3}")
    } else {
        format!("{v:.1e}")
    }
}

/// Renders `plot` as RGB bytes (3 per pixel, row-major, row 0 at the top).
///
/// # Errors
/// `InvalidInput` for an empty image or a panel whose length differs from `x`;
/// other errors if drawing fails.
pub fn render_rgb(plot: &StepPlot<'_>) -> io::Result<Vec<u8>> {
    let invalid = |m: String| io::Error::new(io::ErrorKind::InvalidInput, m);
    if plot.width == 0 || plot.height == 0 || plot.panels.is_empty() {
        return Err(invalid(format!(
            "a plot needs a non-empty image and panels, got {} x {} with {} panels",
            plot.width,
            plot.height,
            plot.panels.len()
        )));
    }
    if let Some(p) = plot.panels.iter().find(|p| p.values.len() != plot.x.len()) {
        return Err(invalid(format!(
            "panel {:?} has {} values for {} steps",
            p.title,
            p.values.len(),
            plot.x.len()
        )));
    }
    if !font_ready() {
        return Err(plot_error("the shipped font does not load"));
    }
    let mut buffer = vec![255u8; plot.width as usize * plot.height as usize * 3];
    {
        let root =
            BitMapBackend::with_buffer(&mut buffer, (plot.width, plot.height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let (x0, x1) = match (plot.x.first(), plot.x.last()) {
            (Some(&a), Some(&b)) if b > a => (a, b),
            (Some(&a), _) => (a - 0.5, a + 0.5),
            _ => (0.0, 1.0),
        };
        let marker_style = RGBColor(235, 150, 150).stroke_width(1);
        let event_style = RGBColor(0, 140, 60).stroke_width(1);
        // One pixel wide: plotters' bitmap backend draws wider lines as polygons that
        // escape the panel on steep segments (a resampling's jump in N_eff).
        let line_style = RGBColor(20, 60, 160).stroke_width(1);
        for (area, panel) in root
            .split_evenly((plot.panels.len(), 1))
            .iter()
            .zip(plot.panels)
        {
            let (y0, y1) = value_range(panel.values);
            let mut chart = ChartBuilder::on(area)
                .caption(panel.title, (FONT, 18))
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(80)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .x_desc(plot.x_label)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| tick_label(*v))
                .label_style((FONT, 13))
                .light_line_style(RGBColor(240, 240, 240))
                .draw()
                .map_err(plot_error)?;
            chart
                .draw_series(
                    plot.markers
                        .iter()
                        .filter(|m| (x0..=x1).contains(*m))
                        .map(|&m| PathElement::new(vec![(m, y0), (m, y1)], marker_style)),
                )
                .map_err(plot_error)?;
            chart
                .draw_series(
                    panel
                        .events
                        .iter()
                        .filter(|m| (x0..=x1).contains(*m))
                        .map(|&m| PathElement::new(vec![(m, y0), (m, y1)], event_style)),
                )
                .map_err(plot_error)?;
            // One line per run of finite values, so a gap shows as a gap.
            let points: Vec<(f64, f64)> = plot
                .x
                .iter()
                .copied()
                .zip(panel.values.iter().copied())
                .collect();
            for run in points.split(|(x, y)| !(x.is_finite() && y.is_finite())) {
                if !run.is_empty() {
                    chart
                        .draw_series(LineSeries::new(run.iter().copied(), line_style))
                        .map_err(plot_error)?;
                }
            }
        }
        root.present().map_err(plot_error)?;
    }
    Ok(buffer)
}

/// Renders `plot` and writes it as a PNG at `path`, atomically.
///
/// # Example
/// ```
/// use emslam_io::plot::{Panel, StepPlot, write_png};
/// let dir = tempfile::tempdir()?;
/// let x = [0.0, 1.0, 2.0, 3.0];
/// let plot = StepPlot {
///     x: &x,
///     x_label: "step",
///     panels: &[Panel { title: "N_eff", values: &[10.0, 6.0, 3.0, 10.0], events: &[] }],
///     markers: &[3.0],
///     width: 400,
///     height: 200,
/// };
/// write_png(&dir.path().join("p.png"), &plot)?;
/// # Ok::<(), std::io::Error>(())
/// ```
///
/// # Errors
/// As [`render_rgb`], and I/O errors.
pub fn write_png(path: &Path, plot: &StepPlot<'_>) -> io::Result<()> {
    let rgb = render_rgb(plot)?;
    crate::mapimage::write_png_rgb(path, plot.width as usize, plot.height as usize, &rgb)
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
    if !font_ready() {
        return Err(plot_error("the shipped font does not load"));
    }
    let k = scale.max(1);
    let text_px = k * (8 * label.chars().count() as u32 + 24);
    let (w, h) = (bar_px + text_px + 14 * k, 34 * k);
    let mut buffer = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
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
            (FONT, 16.0 * f64::from(k)).into_font().color(&BLACK),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_stay_inside_their_panel() {
        // Saw teeth with vertical jumps (N_eff restored by resampling) in the top
        // panel; nothing drawn in the bottom one, so any line colour there leaked.
        let x: Vec<f64> = (0..1500).map(f64::from).collect();
        let saw: Vec<f64> = x.iter().map(|v| 30.0 - (v % 97.0) * 0.16).collect();
        let empty = vec![f64::NAN; x.len()];
        let plot = StepPlot {
            x: &x,
            x_label: "step",
            panels: &[
                Panel {
                    title: "saw",
                    values: &saw,
                    events: &[],
                },
                Panel {
                    title: "empty",
                    values: &empty,
                    events: &[],
                },
            ],
            markers: &[],
            width: 1000,
            height: 600,
        };
        let rgb = render_rgb(&plot).unwrap();
        let line = [20u8, 60, 160];
        let leaked = rgb[300 * 1000 * 3..]
            .chunks(3)
            .filter(|p| *p == line)
            .count();
        assert_eq!(leaked, 0);
    }

    #[test]
    fn tick_labels() {
        assert_eq!(tick_label(150000.0), "150000");
        assert_eq!(tick_label(-13.25), "-13.2");
        assert_eq!(tick_label(0.75), "0.750");
        assert_eq!(tick_label(0.0), "0.000");
        assert_eq!(tick_label(0.0012), "1.2e-3");
    }

    #[test]
    fn ranges_cover_finite_values_only() {
        let (lo, hi) = value_range(&[1.0, f64::NAN, 3.0, f64::INFINITY]);
        assert!(lo < 1.0 && hi > 3.0 && hi < 3.2);
        let (lo, hi) = value_range(&[5.0, 5.0]);
        assert!(lo < 5.0 && hi > 5.0);
        assert_eq!(value_range(&[f64::NAN]), (0.0, 1.0));
    }

    #[test]
    fn draws_lines_markers_and_text() {
        let x: Vec<f64> = (0..50).map(f64::from).collect();
        let a: Vec<f64> = x.iter().map(|v| (v / 7.0).sin()).collect();
        let mut b: Vec<f64> = x.iter().map(|v| v * v).collect();
        b[20] = f64::NAN;
        let plot = StepPlot {
            x: &x,
            x_label: "filter update",
            panels: &[
                Panel {
                    title: "a",
                    values: &a,
                    events: &[],
                },
                Panel {
                    title: "b",
                    values: &b,
                    events: &[],
                },
            ],
            markers: &[10.0, 30.0],
            width: 300,
            height: 300,
        };
        let rgb = render_rgb(&plot).unwrap();
        assert_eq!(rgb.len(), 300 * 300 * 3);
        let count = |c: [u8; 3]| rgb.chunks(3).filter(|p| *p == c).count();
        assert!(count([20, 60, 160]) > 100, "the series are drawn");
        assert!(count([235, 150, 150]) > 50, "the markers are drawn");
        // Text and axes: dark pixels that are neither.
        assert!(
            rgb.chunks(3)
                .filter(|p| p[0] < 80 && p[1] < 80 && p[2] < 80)
                .count()
                > 100
        );
        let bad = StepPlot {
            panels: &[Panel {
                title: "short",
                values: &a[..3],
                events: &[],
            }],
            ..plot
        };
        assert_eq!(
            render_rgb(&bad).unwrap_err().kind(),
            io::ErrorKind::InvalidInput
        );
    }
}

//! Line charts and heat maps for the paper's figures: panels of curves on linear or
//! logarithmic axes laid out in a grid, and scalar fields on the unit square with a
//! shared colour bar.

use std::io;

use plotters::prelude::*;

use super::{FONT, Rgb, plot_error, register_shipped_font};

/// Colours for successive series (colour-blind-safe Okabe–Ito palette).
pub(crate) const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

/// One curve of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `(x, y)` points, drawn in order.
    pub points: Vec<(f64, f64)>,
    /// Index into the palette (curves that belong together share one).
    pub color: usize,
    /// How the curve is drawn.
    pub stroke: Stroke,
}

/// How a [`Series`] is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stroke {
    /// A solid line with a dot at each point (few points, each a measurement).
    Markers,
    /// A solid line (many points, such as a per-step series).
    Line,
    /// A dashed line (reference values such as limits, confidence bands).
    Dashed,
}

/// A vertical line across a chart, marking an event (a true loop closure).
#[derive(Clone, Debug)]
pub struct Marker {
    /// Where, in x.
    pub x: f64,
    /// Index into the palette.
    pub color: usize,
    /// Legend text (the first marker with a given text gets the legend entry).
    pub label: String,
}

/// One chart: axes, labels and its curves.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Title above the chart.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The curves.
    pub series: Vec<Series>,
    /// Where the legend goes (pick the corner the curves leave empty).
    pub legend: Legend,
    /// Vertical lines drawn under the curves.
    pub markers: Vec<Marker>,
}

/// Legend placement inside a chart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Legend {
    /// Bottom right corner.
    LowerRight,
    /// Top right corner.
    UpperRight,
    /// Bottom, centred.
    LowerMiddle,
}

/// Draws `panels` side by side in `columns` columns, each `panel_size` pixels.
///
/// # Errors
/// If drawing fails.
pub fn line_charts(panels: &[Panel], columns: usize, panel_size: (u32, u32)) -> io::Result<Rgb> {
    register_shipped_font()?;
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let (w, h) = (panel_size.0 * columns as u32, panel_size.1 * rows as u32);
    let mut pixels = vec![255u8; 3 * w as usize * h as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let areas = root.split_evenly((rows, columns));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(panel, area)
                .map_err(|e| io::Error::other(format!("drawing “{}”: {e}", panel.title)))?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(Rgb {
        width: w as usize,
        height: h as usize,
        pixels,
    })
}

/// The data range of one axis, padded so curves do not touch the frame.
fn axis_range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (1.0, 10.0);
    }
    if log {
        (lo / 1.3, hi * 1.3)
    } else {
        let pad = ((hi - lo) * 0.06).max(1e-9 * hi.abs().max(1.0));
        (lo - pad, hi + pad)
    }
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> io::Result<()> {
    let xs = axis_range(
        panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0)),
        panel.log_x,
    );
    let ys = axis_range(
        panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1)),
        panel.log_y,
    );
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70);
    // The four axis combinations are four chart types; one macro keeps them equal.
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .light_line_style(RGBColor(235, 235, 235))
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .draw()
                .map_err(plot_error)?;
            let mut labelled: Vec<&str> = Vec::new();
            for m in &panel.markers {
                let color = PALETTE[m.color % PALETTE.len()];
                let style = ShapeStyle::from(&color.mix(0.6)).stroke_width(2);
                let drawn = chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(m.x, ys.0), (m.x, ys.1)],
                        style,
                    )))
                    .map_err(plot_error)?;
                if !labelled.contains(&m.label.as_str()) {
                    labelled.push(&m.label);
                    drawn
                        .label(m.label.as_str())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                }
            }
            for s in &panel.series {
                let color = PALETTE[s.color % PALETTE.len()];
                let style = ShapeStyle::from(&color).stroke_width(2);
                let points = s.points.clone();
                let drawn = match s.stroke {
                    Stroke::Dashed => chart.draw_series(DashedLineSeries::new(points, 8, 5, style)),
                    Stroke::Line => chart.draw_series(LineSeries::new(points, style)),
                    Stroke::Markers => {
                        chart
                            .draw_series(LineSeries::new(points.clone(), style))
                            .map_err(plot_error)?;
                        chart.draw_series(
                            points
                                .into_iter()
                                .map(|p| Circle::new(p, 3, ShapeStyle::from(&color).filled())),
                        )
                    }
                };
                let drawn = drawn.map_err(plot_error)?;
                // An empty label keeps a curve out of the legend (the lower of a band).
                if !s.label.is_empty() {
                    drawn.label(s.label.as_str()).legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 18, y)],
                            ShapeStyle::from(&color).stroke_width(2),
                        )
                    });
                }
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 13))
                .position(match panel.legend {
                    Legend::LowerRight => SeriesLabelPosition::LowerRight,
                    Legend::UpperRight => SeriesLabelPosition::UpperRight,
                    Legend::LowerMiddle => SeriesLabelPosition::LowerMiddle,
                })
                .draw()
                .map_err(plot_error)?;
        }};
    }
    match (panel.log_x, panel.log_y) {
        (false, false) => body!(
            builder
                .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
                .map_err(plot_error)?
        ),
        (true, false) => body!(
            builder
                .build_cartesian_2d((xs.0..xs.1).log_scale(), ys.0..ys.1)
                .map_err(plot_error)?
        ),
        (false, true) => body!(
            builder
                .build_cartesian_2d(xs.0..xs.1, (ys.0..ys.1).log_scale())
                .map_err(plot_error)?
        ),
        (true, true) => body!(
            builder
                .build_cartesian_2d((xs.0..xs.1).log_scale(), (ys.0..ys.1).log_scale())
                .map_err(plot_error)?
        ),
    }
    Ok(())
}

/// A tick label: plain for moderate values, scientific for very large or small ones.
fn tick(v: f64) -> String {
    let a = v.abs();
    // Tick positions are computed, so zero can arrive as ±1e-16.
    if a < 1e-12 {
        "0".into()
    } else if !(1e-3..1e7).contains(&a) {
        format!("{v:.0e}")
    } else {
        // Up to four significant digits, without trailing zeros.
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

/// A scalar field on a square lattice for [`heat_maps`]: `values[j * n + i]` at
/// `x = i / (n − 1)`, `y = j / (n − 1)` (unit square).
pub struct HeatMap {
    /// Title above the map.
    pub title: String,
    /// Samples per side.
    pub n: usize,
    /// `n²` values, row-major with `y` rows.
    pub values: Vec<f64>,
}

/// Draws heat maps side by side over the unit square with a shared colour scale
/// `[0, vmax]` and a colour bar on the right.
///
/// # Errors
/// If drawing fails.
pub fn heat_maps(
    maps: &[HeatMap],
    x_label: &str,
    y_label: &str,
    vmax: f64,
    panel_size: (u32, u32),
) -> io::Result<Rgb> {
    register_shipped_font()?;
    let bar = 110u32;
    let (w, h) = (panel_size.0 * maps.len() as u32 + bar, panel_size.1);
    let mut pixels = vec![255u8; 3 * w as usize * h as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let (maps_area, bar_area) = root.split_horizontally(w - bar);
        let areas = maps_area.split_evenly((1, maps.len().max(1)));
        for (map, area) in maps.iter().zip(areas.iter()) {
            let mut chart = ChartBuilder::on(area)
                .caption(&map.title, (FONT, 20))
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..1.0f64, 0.0..1.0f64)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()
                .map_err(plot_error)?;
            let n = map.n.max(2);
            let step = 1.0 / (n - 1) as f64;
            chart
                .draw_series((0..n * n).map(|k| {
                    let (i, j) = (k % n, k / n);
                    let (x, y) = (i as f64 * step, j as f64 * step);
                    let half = step / 2.0;
                    Rectangle::new(
                        [(x - half, y - half), (x + half, y + half)],
                        colormap(map.values[k] / vmax).filled(),
                    )
                }))
                .map_err(plot_error)?;
        }
        // Colour bar: 0 at the bottom, vmax at the top.
        let mut chart = ChartBuilder::on(&bar_area)
            .margin_top(40)
            .margin_bottom(54)
            .margin_right(50)
            .y_label_area_size(0)
            .right_y_label_area_size(45)
            .build_cartesian_2d(0.0..1.0f64, 0.0..vmax)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("bits")
            .label_style((FONT, 14))
            .draw()
            .map_err(plot_error)?;
        let steps = 100;
        chart
            .draw_series((0..steps).map(|k| {
                let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
                Rectangle::new(
                    [(0.0, a * vmax), (1.0, b * vmax)],
                    colormap((a + b) / 2.0).filled(),
                )
            }))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(Rgb {
        width: w as usize,
        height: h as usize,
        pixels,
    })
}

/// A perceptually ordered colour for `t ∈ [0, 1]` (a viridis approximation by five
/// stops, linearly interpolated).
fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let mix = |u: f64, v: f64| (u + (v - u) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

//! Line charts and heat maps for the paper's figures: panels of curves, shaded
//! bands and vertical event markers on linear or logarithmic axes, laid out in a
//! grid; and scalar fields on the unit square with a shared colour bar.
//!
//! What a reader needs is built in rather than left to each caller: every axis has
//! its label; the legend is drawn where it covers no curve (the chart grows
//! headroom above the data when no corner is free) with swatches drawn as their
//! lines are (dashed, dotted, shaded); labels of points are placed so that they do
//! not overlap.

use std::io;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::prelude::*;

use super::layout::{Rect, least_covering, legend_candidates, place_labels, sample_polyline};
use super::text::{Typeset, text_box};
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

/// The palette colour `k` (wrapping).
pub(crate) fn palette(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Text size of tick labels, legend entries and axis descriptions, pixels.
const TICK_PX: f64 = 14.0;
const LEGEND_PX: f64 = 13.0;
const AXIS_PX: f64 = 16.0;
const TITLE_PX: f64 = 19.0;
const ANNOTATION_PX: f64 = 11.0;
/// Length of a legend swatch, pixels.
const SWATCH_PX: i32 = 28;
/// Dashes of [`Stroke::Dashed`] and [`MarkerStyle::Dashed`]: on, off, pixels.
const DASH: (u32, u32) = (8, 5);

/// One curve of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// `(x, y)` points, drawn in order; a non-finite value breaks the line.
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
    /// A solid line, 2 px.
    Line,
    /// A solid line, 1 px (many points with jumps, such as a per-update series:
    /// wider lines are drawn as polygons that overshoot at vertical jumps).
    Thin,
    /// A dashed line (reference values such as limits).
    Dashed,
    /// A large ring at each point and no line (an operating point to pick out).
    Ring,
}

/// A shaded band between a lower and an upper curve (a percentile range).
#[derive(Clone, Debug)]
pub struct Band {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// `(x, lower, upper)` in increasing x.
    pub points: Vec<(f64, f64, f64)>,
    /// Index into the palette.
    pub color: usize,
}

/// A vertical line across a chart, marking an event (a true loop closure, a
/// resampling, a detection).
#[derive(Clone, Debug)]
pub struct Marker {
    /// Where, in x.
    pub x: f64,
    /// Index into the palette.
    pub color: usize,
    /// Legend text (the first marker with a given text gets the legend entry).
    pub label: String,
    /// How the line is drawn.
    pub style: MarkerStyle,
}

/// How a [`Marker`] is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerStyle {
    /// 2 px, in the marker's colour.
    Solid,
    /// 1 px, pale: frequent events behind the data.
    Faint,
    /// 2 px, dashed.
    Dashed,
}

/// A short text attached to a point of the chart (placed beside it, clear of other
/// annotations and of the points of the curves).
#[derive(Clone, Debug)]
pub struct Annotation {
    /// The point, data coordinates.
    pub at: (f64, f64),
    /// The text.
    pub text: String,
    /// Index into the palette.
    pub color: usize,
}

/// One chart: axes, labels and what it shows.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// Title above the chart.
    pub title: String,
    /// x-axis label: the quantity in words and its unit.
    pub x_label: String,
    /// y-axis label: the quantity in words and its unit.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The curves, drawn over the bands and markers.
    pub series: Vec<Series>,
    /// Shaded bands, drawn first.
    pub bands: Vec<Band>,
    /// Vertical lines drawn under the curves.
    pub markers: Vec<Marker>,
    /// Labels of points.
    pub annotations: Vec<Annotation>,
    /// The x range to show (default: the data's, padded).
    pub x_range: Option<(f64, f64)>,
    /// The y range to show (default: the data's, padded, with headroom for the
    /// legend when it needs it).
    pub y_range: Option<(f64, f64)>,
    /// The legend goes to the right of the plotting area instead of inside it
    /// (for wide panels of bounded quantities, where headroom would stretch the
    /// axis past the quantity's range).
    pub legend_outside: bool,
}

/// Where the legend and the labels of one panel went, pixels of the image.
#[derive(Clone, Debug, PartialEq)]
pub struct PanelLayout {
    /// The plotting area (inside the axes).
    pub plot_area: Rect,
    /// The legend box, if the panel has one.
    pub legend: Option<Rect>,
    /// Sampled points of curves, bands and markers under the legend (0 unless no
    /// position was free even with headroom).
    pub legend_covers: usize,
    /// The box of each annotation, in order.
    pub annotations: Vec<Rect>,
    /// The y range drawn.
    pub y_range: (f64, f64),
}

/// Draws `panels` in `columns` columns, each `panel_size` pixels.
///
/// # Errors
/// If drawing fails.
pub fn line_charts(panels: &[Panel], columns: usize, panel_size: (u32, u32)) -> io::Result<Rgb> {
    line_charts_with_layout(panels, columns, panel_size).map(|(rgb, _)| rgb)
}

/// As [`line_charts`], with where each panel's legend and labels went.
///
/// # Errors
/// If drawing fails.
pub fn line_charts_with_layout(
    panels: &[Panel],
    columns: usize,
    panel_size: (u32, u32),
) -> io::Result<(Rgb, Vec<PanelLayout>)> {
    register_shipped_font()?;
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let (w, h) = (panel_size.0 * columns as u32, panel_size.1 * rows as u32);
    let mut pixels = vec![255u8; 3 * w as usize * h as usize];
    let mut layouts = Vec::with_capacity(panels.len());
    {
        let root = Typeset(BitMapBackend::with_buffer(&mut pixels, (w, h))).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let areas = root.split_evenly((rows, columns));
        // Legends beside their panels share one width, so stacked panels keep
        // their x axes aligned.
        let outside = panels
            .iter()
            .filter(|p| p.legend_outside)
            .filter_map(|p| legend_size(&entries(p)))
            .map(|(w, _)| w + 16)
            .max()
            .unwrap_or(0);
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let outside = if panel.legend_outside { outside } else { 0 };
            let layout = draw_panel(panel, area, outside)
                .map_err(|e| io::Error::other(format!("drawing “{}”: {e}", panel.title)))?;
            layouts.push(layout);
        }
        root.present().map_err(plot_error)?;
    }
    Ok((
        Rgb {
            width: w as usize,
            height: h as usize,
            pixels,
        },
        layouts,
    ))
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

/// `range` with its top raised so that the data keep `1 − fraction` of the height.
fn with_headroom((lo, hi): (f64, f64), fraction: f64, log: bool) -> (f64, f64) {
    let keep = (1.0 - fraction).clamp(0.3, 1.0);
    if log {
        let (a, b) = (lo.log10(), hi.log10());
        (lo, 10f64.powf(a + (b - a) / keep))
    } else {
        (lo, lo + (hi - lo) / keep)
    }
}

/// A legend line: its text and how its swatch is drawn.
struct Entry<'a> {
    label: &'a str,
    swatch: Swatch,
}

#[derive(Clone, Copy)]
enum Swatch {
    Series(Stroke, RGBColor),
    Band(RGBColor),
    Marker(MarkerStyle, RGBColor),
}

fn entries(panel: &Panel) -> Vec<Entry<'_>> {
    let mut out: Vec<Entry> = Vec::new();
    for b in panel.bands.iter().filter(|b| !b.label.is_empty()) {
        out.push(Entry {
            label: &b.label,
            swatch: Swatch::Band(palette(b.color)),
        });
    }
    for s in panel.series.iter().filter(|s| !s.label.is_empty()) {
        out.push(Entry {
            label: &s.label,
            swatch: Swatch::Series(s.stroke, palette(s.color)),
        });
    }
    for m in panel.markers.iter().filter(|m| !m.label.is_empty()) {
        if !out.iter().any(|e| e.label == m.label) {
            out.push(Entry {
                label: &m.label,
                swatch: Swatch::Marker(m.style, palette(m.color)),
            });
        }
    }
    out
}

/// The size of the legend box of `entries`, pixels; `None` when there are none.
fn legend_size(entries: &[Entry]) -> Option<(i32, i32)> {
    if entries.is_empty() {
        return None;
    }
    let text_w = entries
        .iter()
        .map(|e| text_box(e.label, LEGEND_PX).0 as i32)
        .max()
        .unwrap_or(0);
    let row = (LEGEND_PX * 1.45).round() as i32;
    Some((
        6 + SWATCH_PX + 8 + text_w + 8,
        8 + row * entries.len() as i32,
    ))
}

fn marker_color(style: MarkerStyle, color: RGBColor) -> ShapeStyle {
    match style {
        MarkerStyle::Solid | MarkerStyle::Dashed => {
            ShapeStyle::from(&color.mix(0.8)).stroke_width(2)
        }
        MarkerStyle::Faint => ShapeStyle::from(&color.mix(0.35)).stroke_width(1),
    }
}

fn series_style(stroke: Stroke, color: RGBColor) -> ShapeStyle {
    let width = if stroke == Stroke::Thin { 1 } else { 2 };
    ShapeStyle::from(&color).stroke_width(width)
}

/// The dashes of a polyline, pixels: pieces of [`DASH`] on and off along its
/// length, the pattern running on across vertices (so a dense curve is dashed too).
fn dashes(points: &[(i32, i32)]) -> Vec<Vec<(i32, i32)>> {
    let (on, off) = (f64::from(DASH.0), f64::from(DASH.1));
    let mut out: Vec<Vec<(i32, i32)>> = Vec::new();
    let mut current: Vec<(i32, i32)> = Vec::new();
    // Distance left in the current phase, and whether the pen is down.
    let (mut left, mut down) = (on, true);
    if let Some(&p) = points.first() {
        current.push(p);
    }
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
        let len = dx.hypot(dy);
        let at = |s: f64| {
            if len == 0.0 {
                a
            } else {
                (
                    a.0 + (dx * s / len).round() as i32,
                    a.1 + (dy * s / len).round() as i32,
                )
            }
        };
        let mut s = 0.0;
        while len - s > left {
            s += left;
            let p = at(s);
            if down {
                current.push(p);
                out.push(std::mem::take(&mut current));
            } else {
                current = vec![p];
            }
            down = !down;
            left = if down { on } else { off };
        }
        left -= len - s;
        if down {
            current.push(b);
        }
    }
    if down && current.len() >= 2 {
        out.push(current);
    }
    out
}

/// Runs of consecutive finite points.
fn finite_runs(points: &[(f64, f64)]) -> impl Iterator<Item = &[(f64, f64)]> {
    points
        .split(|(x, y)| !(x.is_finite() && y.is_finite()))
        .filter(|r| !r.is_empty())
}

/// What stops a placement: it must draw, or it asks for more headroom.
enum Placement {
    Drawn(PanelLayout),
    NeedsHeadroom(f64),
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
    outside: i32,
) -> io::Result<PanelLayout> {
    let xs = panel.x_range.unwrap_or_else(|| {
        axis_range(
            panel
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.0))
                .chain(
                    panel
                        .bands
                        .iter()
                        .flat_map(|b| b.points.iter().map(|p| p.0)),
                )
                .chain(panel.annotations.iter().map(|a| a.at.0)),
            panel.log_x,
        )
    });
    let mut ys = panel.y_range.unwrap_or_else(|| {
        axis_range(
            panel
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1))
                .chain(
                    panel
                        .bands
                        .iter()
                        .flat_map(|b| b.points.iter().flat_map(|p| [p.1, p.2])),
                )
                .chain(panel.annotations.iter().map(|a| a.at.1)),
            panel.log_y,
        )
    });
    // Headroom is only added to ranges the caller left free, at most three times.
    let tries = if panel.y_range.is_some() || panel.legend_outside {
        0
    } else {
        3
    };

    for attempt in 0..=tries {
        area.fill(&WHITE).map_err(plot_error)?;
        let last = attempt == tries;
        let mut builder = ChartBuilder::on(area);
        builder
            .caption(&panel.title, (FONT, TITLE_PX))
            .margin(12)
            .margin_right(12 + outside as u32)
            .x_label_area_size(46)
            .y_label_area_size(78);
        let placement = match (panel.log_x, panel.log_y) {
            (false, false) => paint(&mut builder, area, xs.0..xs.1, ys.0..ys.1, panel, ys, last),
            (true, false) => paint(
                &mut builder,
                area,
                (xs.0..xs.1).log_scale(),
                ys.0..ys.1,
                panel,
                ys,
                last,
            ),
            (false, true) => paint(
                &mut builder,
                area,
                xs.0..xs.1,
                (ys.0..ys.1).log_scale(),
                panel,
                ys,
                last,
            ),
            (true, true) => paint(
                &mut builder,
                area,
                (xs.0..xs.1).log_scale(),
                (ys.0..ys.1).log_scale(),
                panel,
                ys,
                last,
            ),
        }?;
        match placement {
            Placement::Drawn(layout) => return Ok(layout),
            Placement::NeedsHeadroom(f) => ys = with_headroom(ys, f, panel.log_y),
        }
    }
    unreachable!("the last attempt always draws")
}

fn paint<DB, XR, YR, X, Y>(
    builder: &mut ChartBuilder<'_, '_, DB>,
    area: &DrawingArea<DB, Shift>,
    x_spec: XR,
    y_spec: YR,
    panel: &Panel,
    ys: (f64, f64),
    must_draw: bool,
) -> io::Result<Placement>
where
    DB: DrawingBackend,
    XR: AsRangedCoord<CoordDescType = X, Value = f64>,
    YR: AsRangedCoord<CoordDescType = Y, Value = f64>,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut chart = builder
        .build_cartesian_2d(x_spec, y_spec)
        .map_err(plot_error)?;
    let (px, py) = chart.plotting_area().get_pixel_range();
    let plot_area = Rect {
        x: px.start,
        y: py.start,
        w: px.end - px.start,
        h: py.end - py.start,
    };
    let to_px = |p: (f64, f64)| chart.backend_coord(&p);

    // Everything a legend or a label must not hide, sampled along its length.
    let mut obstacles: Vec<(i32, i32)> = Vec::new();
    for s in &panel.series {
        for run in finite_runs(&s.points) {
            let pts: Vec<(i32, i32)> = run.iter().map(|&p| to_px(p)).collect();
            if s.stroke == Stroke::Ring {
                obstacles.extend(pts);
            } else {
                sample_polyline(&pts, 2.0, &mut obstacles);
            }
        }
    }
    for b in &panel.bands {
        for &(x, lo, hi) in &b.points {
            if x.is_finite() && lo.is_finite() && hi.is_finite() {
                sample_polyline(&[to_px((x, lo)), to_px((x, hi))], 3.0, &mut obstacles);
            }
        }
    }
    for m in &panel.markers {
        if m.style != MarkerStyle::Faint {
            sample_polyline(
                &[to_px((m.x, ys.0)), to_px((m.x, ys.1))],
                3.0,
                &mut obstacles,
            );
        }
    }

    // Pixels of what is drawn by hand (dashes, marker lines, labels' anchors).
    let dashed_px: Vec<Vec<Vec<(i32, i32)>>> = panel
        .series
        .iter()
        .map(|s| {
            if s.stroke == Stroke::Dashed {
                finite_runs(&s.points)
                    .map(|run| run.iter().map(|&p| to_px(p)).collect())
                    .collect()
            } else {
                Vec::new()
            }
        })
        .collect();
    let marker_px: Vec<((i32, i32), (i32, i32))> = panel
        .markers
        .iter()
        .map(|m| (to_px((m.x, ys.1)), to_px((m.x, ys.0))))
        .collect();
    let anchors: Vec<(i32, i32)> = panel.annotations.iter().map(|a| to_px(a.at)).collect();
    // Rings are large: labels keep clear of the whole circle.
    let rings: Vec<Rect> = panel
        .series
        .iter()
        .filter(|s| s.stroke == Stroke::Ring)
        .flat_map(|s| finite_runs(&s.points).flatten())
        .map(|&p| {
            let (x, y) = to_px(p);
            Rect {
                x: x - 10,
                y: y - 10,
                w: 20,
                h: 20,
            }
        })
        .collect();

    let entries = entries(panel);
    let legend = legend_size(&entries).map(|(w, h)| {
        if panel.legend_outside {
            let r = Rect {
                x: plot_area.x + plot_area.w + 16,
                y: plot_area.y,
                w,
                h,
            };
            (r, 0)
        } else {
            least_covering(&legend_candidates(plot_area, (w, h), 6), &obstacles, 3)
        }
    });
    if let Some((r, covered)) = legend
        && covered > 0
        && !must_draw
    {
        return Ok(Placement::NeedsHeadroom(
            (f64::from(r.h) + 16.0) / f64::from(plot_area.h.max(1)),
        ));
    }

    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FONT, TICK_PX))
        .axis_desc_style((FONT, AXIS_PX))
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(plot_error)?;
    let root = chart.plotting_area().strip_coord_spec();
    let base = root.get_base_pixel();
    let rel = |p: (i32, i32)| (p.0 - base.0, p.1 - base.1);

    for b in &panel.bands {
        let color = palette(b.color);
        let pts: Vec<&(f64, f64, f64)> = b
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
            .collect();
        let polygon: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| (p.0, p.2))
            .chain(pts.iter().rev().map(|p| (p.0, p.1)))
            .collect();
        if polygon.len() >= 3 {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    polygon,
                    color.mix(0.22).filled(),
                )))
                .map_err(plot_error)?;
        }
    }
    for (m, &(a, b)) in panel.markers.iter().zip(&marker_px) {
        if !m.x.is_finite() {
            continue;
        }
        let style = marker_color(m.style, palette(m.color));
        let (a, b) = (rel(a), rel(b));
        if m.style == MarkerStyle::Dashed {
            for d in dashes(&[a, b]) {
                root.draw(&PathElement::new(d, style)).map_err(plot_error)?;
            }
        } else {
            root.draw(&PathElement::new(vec![a, b], style))
                .map_err(plot_error)?;
        }
    }
    for (s, dashed) in panel.series.iter().zip(&dashed_px) {
        let color = palette(s.color);
        let style = series_style(s.stroke, color);
        for run in dashed {
            let pts: Vec<(i32, i32)> = run.iter().map(|&p| rel(p)).collect();
            for d in dashes(&pts) {
                root.draw(&PathElement::new(d, style)).map_err(plot_error)?;
            }
        }
        for run in finite_runs(&s.points) {
            match s.stroke {
                Stroke::Dashed => {}
                Stroke::Line | Stroke::Thin => {
                    chart
                        .draw_series(LineSeries::new(run.iter().copied(), style))
                        .map_err(plot_error)?;
                }
                Stroke::Markers => {
                    chart
                        .draw_series(LineSeries::new(run.iter().copied(), style))
                        .map_err(plot_error)?;
                    chart
                        .draw_series(
                            run.iter()
                                .map(|&p| Circle::new(p, 3, ShapeStyle::from(&color).filled())),
                        )
                        .map_err(plot_error)?;
                }
                Stroke::Ring => {
                    chart
                        .draw_series(
                            run.iter().map(|&p| {
                                Circle::new(p, 8, ShapeStyle::from(&color).stroke_width(2))
                            }),
                        )
                        .map_err(plot_error)?;
                }
            }
        }
    }

    // Annotations beside their points, clear of each other and of the points.
    let sizes: Vec<(i32, i32)> = panel
        .annotations
        .iter()
        .map(|a| {
            let (w, h) = text_box(&a.text, ANNOTATION_PX);
            (w as i32, h as i32)
        })
        .collect();
    let mut avoid: Vec<Rect> = obstacles
        .iter()
        .step_by(3)
        .map(|&(x, y)| Rect {
            x: x - 2,
            y: y - 2,
            w: 4,
            h: 4,
        })
        .collect();
    avoid.extend(&rings);
    if let Some((r, _)) = legend {
        avoid.push(r);
    }
    let boxes = place_labels(&anchors, &sizes, &avoid, plot_area);
    for ((a, b), &anchor) in panel.annotations.iter().zip(&boxes).zip(&anchors) {
        let color = palette(a.color);
        // A leader from the point to the nearest edge of its label, only for a
        // label pushed well away (a short one would read as a minus sign).
        let edge = (
            anchor.0.clamp(b.x, b.x + b.w),
            anchor.1.clamp(b.y, b.y + b.h),
        );
        if (edge.0 - anchor.0).abs() + (edge.1 - anchor.1).abs() > 14 {
            root.draw(&PathElement::new(
                vec![rel(anchor), rel(edge)],
                ShapeStyle::from(&color.mix(0.5)).stroke_width(1),
            ))
            .map_err(plot_error)?;
        }
        root.draw(&Text::new(
            a.text.clone(),
            rel((b.x, b.y)),
            (FONT, ANNOTATION_PX).into_font().color(&color),
        ))
        .map_err(plot_error)?;
    }

    let (legend_rect, legend_covers) = match legend {
        Some((r, covered)) => {
            // On the panel's area: the plotting area clips what leaves it.
            let base = area.get_base_pixel();
            draw_legend(area, (r.x - base.0, r.y - base.1), r, &entries)?;
            (Some(r), covered)
        }
        None => (None, 0),
    };
    Ok(Placement::Drawn(PanelLayout {
        plot_area,
        legend: legend_rect,
        legend_covers,
        annotations: boxes,
        y_range: ys,
    }))
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    at: (i32, i32),
    r: Rect,
    entries: &[Entry],
) -> io::Result<()> {
    area.draw(&Rectangle::new(
        [at, (at.0 + r.w, at.1 + r.h)],
        WHITE.mix(0.92).filled(),
    ))
    .map_err(plot_error)?;
    area.draw(&Rectangle::new(
        [at, (at.0 + r.w, at.1 + r.h)],
        ShapeStyle::from(&RGBColor(90, 90, 90)).stroke_width(1),
    ))
    .map_err(plot_error)?;
    let row = (LEGEND_PX * 1.45).round() as i32;
    let (_, text_h) = text_box("Mg", LEGEND_PX);
    for (k, e) in entries.iter().enumerate() {
        let top = at.1 + 4 + row * k as i32;
        let mid = top + row / 2;
        let (x0, x1) = (at.0 + 6, at.0 + 6 + SWATCH_PX);
        match e.swatch {
            Swatch::Series(stroke, color) => {
                let style = series_style(stroke, color);
                match stroke {
                    Stroke::Dashed => {
                        for d in dashes(&[(x0, mid), (x1, mid)]) {
                            area.draw(&PathElement::new(d, style)).map_err(plot_error)?;
                        }
                    }
                    Stroke::Ring => {
                        area.draw(&Circle::new(
                            ((x0 + x1) / 2, mid),
                            6,
                            ShapeStyle::from(&color).stroke_width(2),
                        ))
                        .map_err(plot_error)?;
                    }
                    Stroke::Line | Stroke::Thin | Stroke::Markers => {
                        area.draw(&PathElement::new(vec![(x0, mid), (x1, mid)], style))
                            .map_err(plot_error)?;
                        if stroke == Stroke::Markers {
                            area.draw(&Circle::new(
                                ((x0 + x1) / 2, mid),
                                3,
                                ShapeStyle::from(&color).filled(),
                            ))
                            .map_err(plot_error)?;
                        }
                    }
                }
            }
            Swatch::Band(color) => {
                area.draw(&Rectangle::new(
                    [(x0, mid - 5), (x1, mid + 5)],
                    color.mix(0.22).filled(),
                ))
                .map_err(plot_error)?;
            }
            Swatch::Marker(style, color) => {
                let s = marker_color(style, color);
                let (a, b) = (((x0 + x1) / 2, top + 1), ((x0 + x1) / 2, top + row - 1));
                if style == MarkerStyle::Dashed {
                    let short = [(a, (a.0, a.1 + 5)), ((b.0, b.1 - 5), b)];
                    for (p, q) in short {
                        area.draw(&PathElement::new(vec![p, q], s))
                            .map_err(plot_error)?;
                    }
                } else {
                    area.draw(&PathElement::new(vec![a, b], s))
                        .map_err(plot_error)?;
                }
            }
        }
        area.draw(&Text::new(
            e.label.to_string(),
            (x1 + 8, mid - text_h as i32 / 2),
            (FONT, LEGEND_PX).into_font(),
        ))
        .map_err(plot_error)?;
    }
    Ok(())
}

/// A tick label: plain for moderate values, scientific for very large or small ones.
pub(crate) fn tick(v: f64) -> String {
    let a = v.abs();
    // Tick positions are computed, so zero can arrive as ±1e-16.
    if a < 1e-12 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        // Three significant digits, so that 150 000 and 200 000 do not both read
        // "2e5"; trailing zeros of the mantissa dropped ("1e7", "2.5e5").
        let s = format!("{v:.2e}");
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        format!("{mantissa}e{exponent}")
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
/// `[0, vmax]` and a colour bar on the right; the labels are of the x axis, the y
/// axis and the colour bar.
///
/// # Errors
/// If drawing fails.
pub fn heat_maps(
    maps: &[HeatMap],
    (x_label, y_label, bar_label): (&str, &str, &str),
    vmax: f64,
    panel_size: (u32, u32),
) -> io::Result<Rgb> {
    register_shipped_font()?;
    let bar = 130u32;
    let (w, h) = (panel_size.0 * maps.len() as u32 + bar, panel_size.1);
    let mut pixels = vec![255u8; 3 * w as usize * h as usize];
    {
        let root = Typeset(BitMapBackend::with_buffer(&mut pixels, (w, h))).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let (maps_area, bar_area) = root.split_horizontally(w - bar);
        let areas = maps_area.split_evenly((1, maps.len().max(1)));
        for (map, area) in maps.iter().zip(areas.iter()) {
            let mut chart = ChartBuilder::on(area)
                .caption(&map.title, (FONT, TITLE_PX))
                .margin(12)
                .x_label_area_size(46)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..1.0f64, 0.0..1.0f64)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .label_style((FONT, TICK_PX))
                .axis_desc_style((FONT, AXIS_PX))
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
            .margin_right(40)
            .y_label_area_size(0)
            .right_y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0f64, 0.0..vmax)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(bar_label)
            // A space between the tick mark and its number, which would otherwise
            // read as a minus sign.
            .y_label_formatter(&|v| format!(" {}", tick(*v)))
            .label_style((FONT, TICK_PX))
            .axis_desc_style((FONT, AXIS_PX))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn line(label: &str, points: Vec<(f64, f64)>, color: usize, stroke: Stroke) -> Series {
        Series {
            label: label.into(),
            points,
            color,
            stroke,
        }
    }

    #[test]
    fn thin_lines_stay_inside_their_panel() {
        // Saw teeth with vertical jumps (N_eff restored by resampling) in the top
        // panel; nothing drawn in the bottom one, so any line colour there leaked.
        let saw: Vec<(f64, f64)> = (0..1500)
            .map(|v| (f64::from(v), 30.0 - (f64::from(v) % 97.0) * 0.16))
            .collect();
        let panels = [
            Panel {
                title: "saw".into(),
                series: vec![line("", saw, 0, Stroke::Thin)],
                ..Panel::default()
            },
            Panel {
                title: "empty".into(),
                ..Panel::default()
            },
        ];
        let rgb = line_charts(&panels, 1, (1000, 300)).unwrap();
        let c = palette(0);
        let leaked = rgb.pixels[300 * 1000 * 3..]
            .chunks(3)
            .filter(|p| *p == [c.0, c.1, c.2])
            .count();
        assert_eq!(leaked, 0);
    }

    #[test]
    fn the_legend_never_covers_a_curve() {
        // Curves that fill every corner of the data's box: only headroom frees one.
        let n = 200;
        let up: Vec<(f64, f64)> = (0..n).map(|i| (f64::from(i), f64::from(i))).collect();
        let down: Vec<(f64, f64)> = (0..n).map(|i| (f64::from(i), f64::from(n - i))).collect();
        let flat_top: Vec<(f64, f64)> = (0..n).map(|i| (f64::from(i), f64::from(n))).collect();
        let flat_bottom: Vec<(f64, f64)> = (0..n).map(|i| (f64::from(i), 0.0)).collect();
        let panel = Panel {
            title: "crowded".into(),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            series: vec![
                line("rising", up, 0, Stroke::Line),
                line("falling", down, 1, Stroke::Dashed),
                line("top", flat_top, 2, Stroke::Markers),
                line("bottom", flat_bottom, 3, Stroke::Thin),
            ],
            markers: vec![Marker {
                x: 100.0,
                color: 4,
                label: "an event".into(),
                style: MarkerStyle::Dashed,
            }],
            ..Panel::default()
        };
        let (_, layouts) = line_charts_with_layout(&[panel], 1, (600, 400)).unwrap();
        let l = &layouts[0];
        assert_eq!(l.legend_covers, 0, "{l:?}");
        assert!(l.y_range.1 > 200.0, "headroom above the data: {l:?}");
        let legend = l.legend.unwrap();
        assert!(l.plot_area.encloses(&legend), "{l:?}");
    }

    #[test]
    fn dashes_run_on_across_vertices() {
        // A dense polyline (a vertex every 2 px) is dashed, not solid.
        let pts: Vec<(i32, i32)> = (0..=50).map(|k| (2 * k, 0)).collect();
        let d = dashes(&pts);
        assert!(d.len() >= 7, "{} dashes over 100 px", d.len());
        for piece in &d {
            let len = piece.last().unwrap().0 - piece[0].0;
            assert!((7..=9).contains(&len), "{piece:?}");
        }
    }

    #[test]
    fn annotations_do_not_overlap() {
        let points: Vec<(f64, f64)> = (0..14)
            .map(|k| (f64::from(k) * 0.02, 0.5 + f64::from(k) * 0.01))
            .collect();
        let panel = Panel {
            title: "operating curve".into(),
            series: vec![line("a detector", points.clone(), 0, Stroke::Markers)],
            annotations: points
                .iter()
                .map(|&at| Annotation {
                    at,
                    text: format!("{:.2}", at.0),
                    color: 0,
                })
                .collect(),
            ..Panel::default()
        };
        let (_, layouts) = line_charts_with_layout(&[panel], 1, (700, 500)).unwrap();
        let boxes = &layouts[0].annotations;
        assert_eq!(boxes.len(), 14);
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                assert!(!a.intersects(b), "{a:?} {b:?}");
            }
            assert!(!a.intersects(&layouts[0].legend.unwrap()));
        }
    }
}

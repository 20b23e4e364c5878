//! A free-form picture: images pasted into boxes, text, dots and bar charts placed
//! in pixels — for composite pictures such as an exploration decision (a map with
//! numbered targets beside a chart of their utilities).

use std::io;

use plotters::prelude::*;

use super::charts::{palette, tick};
use super::layout::{Rect, place_labels};
use super::text::{Typeset, text_box};
use super::{FONT, Rgb, plot_error, register_shipped_font};

/// A white RGB picture to draw on.
pub struct Canvas {
    rgb: Rgb,
}

/// A rectangle of a [`Canvas`], pixels: left, top, width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Area {
    /// Left edge.
    pub x: usize,
    /// Top edge.
    pub y: usize,
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
}

/// Bars side by side per category (candidate 0, 1, …), one colour per series.
#[derive(Clone, Debug)]
pub struct BarChart {
    /// Title above the chart.
    pub caption: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// The series; a non-finite value draws no bar.
    pub series: Vec<BarSeries>,
}

/// One series of a [`BarChart`].
#[derive(Clone, Debug)]
pub struct BarSeries {
    /// Legend text (empty: no legend entry).
    pub label: String,
    /// One value per category.
    pub values: Vec<f64>,
    /// Index into the palette.
    pub color: usize,
}

impl Canvas {
    /// A white canvas of `width` × `height` pixels.
    ///
    /// # Errors
    /// When the shipped font does not load.
    pub fn new(width: usize, height: usize) -> io::Result<Canvas> {
        register_shipped_font()?;
        Ok(Canvas {
            rgb: Rgb {
                width,
                height,
                pixels: vec![255; 3 * width * height],
            },
        })
    }

    /// The picture drawn so far.
    pub fn into_rgb(self) -> Rgb {
        self.rgb
    }

    /// Pastes `image`, scaled by nearest neighbour to fit `area` with its aspect
    /// ratio kept, at the area's top left corner; returns the scale (pixels of the
    /// canvas per pixel of the image).
    pub fn paste(&mut self, image: &Rgb, area: Area) -> f64 {
        let (w, h) = (image.width, image.height);
        if w == 0 || h == 0 {
            return 1.0;
        }
        let s = (area.width as f64 / w as f64).min(area.height as f64 / h as f64);
        let (tw, th) = ((w as f64 * s) as usize, (h as f64 * s) as usize);
        let (cw, ch) = (self.rgb.width, self.rgb.height);
        for row in 0..th.min(area.height) {
            let src_row = ((row as f64 / s) as usize).min(h - 1);
            for col in 0..tw.min(area.width) {
                let src_col = ((col as f64 / s) as usize).min(w - 1);
                let (dx, dy) = (area.x + col, area.y + row);
                if dx >= cw || dy >= ch {
                    continue;
                }
                let d = (dy * cw + dx) * 3;
                let src = (src_row * w + src_col) * 3;
                self.rgb.pixels[d..d + 3].copy_from_slice(&image.pixels[src..src + 3]);
            }
        }
        s
    }

    fn with_root<F>(&mut self, f: F) -> io::Result<()>
    where
        F: FnOnce(
            &DrawingArea<Typeset<BitMapBackend<'_>>, plotters::coord::Shift>,
        ) -> io::Result<()>,
    {
        let size = (self.rgb.width as u32, self.rgb.height as u32);
        let root =
            Typeset(BitMapBackend::with_buffer(&mut self.rgb.pixels, size)).into_drawing_area();
        f(&root)?;
        root.present().map_err(plot_error)
    }

    /// Text of `size` pixels with its top left corner at `at`.
    ///
    /// # Errors
    /// If drawing fails.
    pub fn text(&mut self, text: &str, at: (i32, i32), size: f64, rgb: [u8; 3]) -> io::Result<()> {
        self.with_root(|root| {
            let color = RGBColor(rgb[0], rgb[1], rgb[2]);
            root.draw(&Text::new(text, at, (FONT, size).into_font().color(&color)))
                .map_err(plot_error)
        })
    }

    /// Labels of `size` pixels beside their anchors, none overlapping another, any
    /// of `avoid` or leaving `bounds` where that can be helped (see
    /// [`place_labels`]); a label pushed away from its anchor gets a thin leader
    /// line. Returns the labels' boxes.
    ///
    /// # Errors
    /// If drawing fails.
    pub fn labels(
        &mut self,
        labels: &[((i32, i32), String, [u8; 3])],
        size: f64,
        avoid: &[Rect],
        bounds: Rect,
    ) -> io::Result<Vec<Rect>> {
        let anchors: Vec<(i32, i32)> = labels.iter().map(|l| l.0).collect();
        let sizes: Vec<(i32, i32)> = labels
            .iter()
            .map(|l| {
                let (w, h) = text_box(&l.1, size);
                (w as i32, h as i32)
            })
            .collect();
        let boxes = place_labels(&anchors, &sizes, avoid, bounds);
        self.with_root(|root| {
            for ((anchor, text, rgb), b) in labels.iter().zip(&boxes) {
                let color = RGBColor(rgb[0], rgb[1], rgb[2]);
                let near_x = anchor.0.clamp(b.x, b.x + b.w);
                let near_y = anchor.1.clamp(b.y, b.y + b.h);
                // A leader only for a label pushed well away: a short one next to a
                // number would read as a minus sign.
                if (near_x - anchor.0).abs() + (near_y - anchor.1).abs() > 14 {
                    root.draw(&PathElement::new(
                        vec![*anchor, (near_x, near_y)],
                        ShapeStyle::from(&color.mix(0.6)).stroke_width(1),
                    ))
                    .map_err(plot_error)?;
                }
                // A pale box behind the number keeps it legible over paths.
                root.draw(&Rectangle::new(
                    [(b.x - 1, b.y), (b.x + b.w + 1, b.y + b.h)],
                    WHITE.mix(0.75).filled(),
                ))
                .map_err(plot_error)?;
                root.draw(&Text::new(
                    text.as_str(),
                    (b.x, b.y),
                    (FONT, size).into_font().color(&color),
                ))
                .map_err(plot_error)?;
            }
            Ok(())
        })?;
        Ok(boxes)
    }

    /// Filled dots of `radius` pixels centred at each of `at`.
    ///
    /// # Errors
    /// If drawing fails.
    pub fn dots(&mut self, at: &[(i32, i32)], radius: u32, rgb: [u8; 3]) -> io::Result<()> {
        self.with_root(|root| {
            let color = RGBColor(rgb[0], rgb[1], rgb[2]);
            for &p in at {
                root.draw(&Circle::new(p, radius, color.filled()))
                    .map_err(plot_error)?;
            }
            Ok(())
        })
    }

    /// A line `width` pixels wide through `points`.
    ///
    /// # Errors
    /// If drawing fails.
    pub fn line(&mut self, points: &[(i32, i32)], width: u32, rgb: [u8; 3]) -> io::Result<()> {
        self.with_root(|root| {
            let color = RGBColor(rgb[0], rgb[1], rgb[2]);
            root.draw(&PathElement::new(
                points.to_vec(),
                ShapeStyle::from(&color).stroke_width(width),
            ))
            .map_err(plot_error)
        })
    }

    /// The scale bar of a map pasted at `metres_per_pixel` and `width_px` wide: a
    /// round length about a fifth of the width, drawn like the map pictures' own
    /// (see [`crate::mapimage::write_picture`]) with its top left corner at `at`.
    /// Returns the length drawn, metres, and the bar's box (or `None` when the map
    /// is too narrow for one).
    ///
    /// # Errors
    /// If drawing fails.
    pub fn scale_bar(
        &mut self,
        at: (usize, usize),
        metres_per_pixel: f64,
        width_px: usize,
    ) -> io::Result<Option<(f64, Area)>> {
        if !(metres_per_pixel.is_finite() && metres_per_pixel > 0.0) {
            return Ok(None);
        }
        let metres = crate::mapimage::scale_bar_metres(width_px as f64 * metres_per_pixel);
        let bar_px = (metres / metres_per_pixel).round() as u32;
        if bar_px < 4 {
            return Ok(None);
        }
        let (w, h, pixels) =
            super::scale_bar_patch(bar_px, &crate::mapimage::metres_label(metres), 1)?;
        let area = Area {
            x: at.0,
            y: at.1,
            width: w as usize,
            height: h as usize,
        };
        let patch = Rgb {
            width: area.width,
            height: area.height,
            pixels,
        };
        self.paste(&patch, area);
        Ok(Some((metres, area)))
    }

    /// A filled dot of `radius` pixels centred at `at`.
    ///
    /// # Errors
    /// If drawing fails.
    pub fn dot(&mut self, at: (i32, i32), radius: u32, rgb: [u8; 3]) -> io::Result<()> {
        self.with_root(|root| {
            let color = RGBColor(rgb[0], rgb[1], rgb[2]);
            root.draw(&Circle::new(at, radius, color.filled()))
                .map_err(plot_error)
        })
    }

    /// A bar chart in `area`, with zero included in the value axis.
    ///
    /// # Errors
    /// If drawing fails.
    pub fn bar_chart(&mut self, area: Area, chart: &BarChart) -> io::Result<()> {
        self.with_root(|root| {
            let sub = root.clone().shrink(
                (area.x as u32, area.y as u32),
                (area.width as u32, area.height as u32),
            );
            draw_bars(&sub, chart)
        })
    }
}

fn draw_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    chart: &BarChart,
) -> io::Result<()> {
    let n = chart
        .series
        .iter()
        .map(|s| s.values.len())
        .max()
        .unwrap_or(0)
        .max(1);
    let finite = chart
        .series
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((0.0f64, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
    let pad = 0.05 * (hi - lo).max(1.0);
    // The legend is a row of swatches under the caption, above the bars.
    let legend: Vec<&BarSeries> = chart
        .series
        .iter()
        .filter(|s| !s.label.is_empty())
        .collect();
    let legend_px = if legend.is_empty() { 0 } else { 24 };
    let (top, _) = area.split_vertically(34 + legend_px);
    top.draw(&Text::new(
        chart.caption.as_str(),
        (10, 8),
        (FONT, 16.0).into_font(),
    ))
    .map_err(plot_error)?;
    let mut x = 70;
    for s in &legend {
        let color = palette(s.color);
        top.draw(&Rectangle::new([(x, 38), (x + 16, 50)], color.filled()))
            .map_err(plot_error)?;
        top.draw(&Text::new(
            s.label.as_str(),
            (x + 22, 36),
            (FONT, 14.0).into_font(),
        ))
        .map_err(plot_error)?;
        x += 22 + text_box(&s.label, 14.0).0 as i32 + 24;
    }
    let body = area.clone().margin(34 + legend_px, 0, 0, 0);
    let mut c = ChartBuilder::on(&body)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (lo - pad)..(hi + pad))
        .map_err(plot_error)?;
    c.configure_mesh()
        .disable_x_mesh()
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .label_style((FONT, 13.0))
        .axis_desc_style((FONT, 15.0))
        .x_labels(n.min(25))
        .x_label_formatter(&|v| format!("{}", v.round() as i64))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(plot_error)?;
    let k = chart.series.len().max(1) as f64;
    let width = 0.8 / k;
    for (j, s) in chart.series.iter().enumerate() {
        let color = palette(s.color);
        for (i, &v) in s.values.iter().enumerate() {
            if !v.is_finite() {
                continue;
            }
            let x0 = i as f64 - 0.4 + j as f64 * width;
            c.draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x0 + width, v)],
                color.filled(),
            )))
            .map_err(plot_error)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scale_bar_is_a_round_length_at_the_maps_scale() {
        let mut canvas = Canvas::new(1200, 300).unwrap();
        // A 1 000 px map at 5 cm a pixel is 50 m wide: a 10 m bar of 200 px.
        let (metres, area) = canvas
            .scale_bar((20, 100), 0.05, 1000)
            .unwrap()
            .expect("room for a bar");
        assert_eq!(metres, 10.0);
        let rgb = canvas.into_rgb();
        let dark = |x: usize, y: usize| rgb.pixels[(y * rgb.width + x) * 3] < 60;
        // The bar's row: black over 200 px from its left end, white after it.
        let row = (area.y..area.y + area.height)
            .find(|&y| (area.x + 12..area.x + 200).all(|x| dark(x, y)))
            .expect("a bar row");
        let inked = (area.x..area.x + area.width)
            .filter(|&x| dark(x, row))
            .count();
        assert!((200..=204).contains(&inked), "{inked} px of bar");
        // Too narrow a map gets none.
        let mut small = Canvas::new(50, 50).unwrap();
        assert!(small.scale_bar((0, 0), 0.05, 3).unwrap().is_none());
    }
}

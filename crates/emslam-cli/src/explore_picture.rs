//! The picture of one exploration decision, laid out like a row of the paper's
//! Fig. 9: the most likely map with every candidate path and its numbered target
//! (the chosen path in red, loop-closing targets in green, frontiers in blue), a
//! bar chart of both utilities per candidate, and the expected maps predicted for
//! the best target of each utility.

use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use emslam_explore::{Decision, TargetKind};
use emslam_io::mapimage::{self, MapImage};
use emslam_slam::Rbpf;

use emslam_io::plot::{FONT, plot_error, register_shipped_font};

const WIDTH: usize = 1400;
const HEIGHT: usize = 900;
/// The map panel's size, pixels.
const MAP_BOX: (usize, usize) = (800, 600);

/// Copies `rgb` (`w` × `h`) scaled by nearest neighbour to fit the box at
/// (`x0`, `y0`) of size `bw` × `bh`; returns the scale and the offset used.
fn blit(
    canvas: &mut [u8],
    rgb: &[u8],
    (w, h): (usize, usize),
    (x0, y0): (usize, usize),
    (bw, bh): (usize, usize),
) -> f64 {
    if w == 0 || h == 0 {
        return 1.0;
    }
    let s = (bw as f64 / w as f64).min(bh as f64 / h as f64);
    let (tw, th) = ((w as f64 * s) as usize, (h as f64 * s) as usize);
    for row in 0..th.min(bh) {
        let src_row = ((row as f64 / s) as usize).min(h - 1);
        for col in 0..tw.min(bw) {
            let src_col = ((col as f64 / s) as usize).min(w - 1);
            let (dx, dy) = (x0 + col, y0 + row);
            if dx >= WIDTH || dy >= HEIGHT {
                continue;
            }
            let d = (dy * WIDTH + dx) * 3;
            let src = (src_row * w + src_col) * 3;
            canvas[d..d + 3].copy_from_slice(&rgb[src..src + 3]);
        }
    }
    s
}

fn gray_to_rgb(img: &MapImage) -> Vec<u8> {
    img.pixels.iter().flat_map(|&v| [v, v, v]).collect()
}

/// Writes the picture of decision `d`, made on `filter`, to `path`.
pub fn write(path: &Path, d: &Decision, filter: &Rbpf) -> anyhow::Result<()> {
    register_shipped_font()?;
    let best = filter.best().context("the filter has no particle")?;
    let image = mapimage::image_from_grid(&best.grid, 10).context("the map is empty")?;
    let mut map_rgb = mapimage::rgb_from_image(&image);
    for (i, c) in d.candidates.iter().enumerate() {
        if d.chosen != Some(i) {
            let color = match c.candidate.kind {
                TargetKind::Frontier => [90, 140, 230],
                TargetKind::LoopClosing => [40, 170, 40],
            };
            mapimage::draw_polyline(&mut map_rgb, &image, &c.candidate.path.points, color);
        }
    }
    if let Some(c) = d.chosen.and_then(|i| d.candidates.get(i)) {
        mapimage::draw_polyline(
            &mut map_rgb,
            &image,
            &c.candidate.path.points,
            [220, 30, 30],
        );
    }
    let mut canvas = vec![255u8; WIDTH * HEIGHT * 3];
    let scale = blit(
        &mut canvas,
        &map_rgb,
        (image.width, image.height),
        (0, 30),
        (MAP_BOX.0, MAP_BOX.1 - 30),
    );
    let to_pixel = |p: [f64; 2]| -> (i32, i32) {
        let col = (p[0] - image.origin[0]) / image.resolution * scale;
        let row = (image.height as f64 - (p[1] - image.origin[1]) / image.resolution) * scale;
        (col as i32, row as i32 + 30)
    };

    // Predicted EMs of the best target of each utility.
    let ranking_emi = d.ranking(true);
    let ranking_joint = d.ranking(false);
    let predicted = [
        ("EMI", ranking_emi.first().copied()),
        ("joint entropy", ranking_joint.first().copied()),
    ];
    let mut em_titles = Vec::new();
    for (k, (name, idx)) in predicted.iter().enumerate() {
        let Some(i) = *idx else { continue };
        let Some(em) = d.candidates[i].predicted_em.as_ref() else {
            continue;
        };
        let Some(img) = mapimage::image_from_expected_map(em, 5) else {
            continue;
        };
        let x0 = k * WIDTH / 2;
        blit(
            &mut canvas,
            &gray_to_rgb(&img),
            (img.width, img.height),
            (x0 + 10, MAP_BOX.1 + 30),
            (WIDTH / 2 - 20, HEIGHT - MAP_BOX.1 - 35),
        );
        em_titles.push((x0 + 10, format!("predicted EM after #{i} (best by {name})")));
    }

    {
        let root = BitMapBackend::with_buffer(&mut canvas, (WIDTH as u32, HEIGHT as u32))
            .into_drawing_area();
        let title = format!(
            "decision {} ({} policy): {} candidates, chosen #{}",
            d.index,
            d.policy.name(),
            d.candidates.len(),
            d.chosen.map_or("none".to_string(), |c| c.to_string())
        );
        root.draw(&Text::new(title, (10, 5), (FONT, 20).into_font()))
            .map_err(plot_error)?;
        for (i, c) in d.candidates.iter().enumerate() {
            let (x, y) = to_pixel(c.candidate.target);
            let color = if d.chosen == Some(i) {
                RGBColor(200, 0, 0)
            } else {
                RGBColor(0, 0, 0)
            };
            root.draw(&Circle::new((x, y), 3, color.filled()))
                .map_err(plot_error)?;
            root.draw(&Text::new(
                format!("{i}"),
                (x + 4, y - 14),
                (FONT, 14).into_font().color(&color),
            ))
            .map_err(plot_error)?;
        }
        for (x, t) in em_titles {
            root.draw(&Text::new(
                t,
                (x as i32, MAP_BOX.1 as i32 + 8),
                (FONT, 16).into_font(),
            ))
            .map_err(plot_error)?;
        }

        let (_, right) = root.split_horizontally(MAP_BOX.0 as u32);
        let (bars, _) = right.split_vertically(MAP_BOX.1 as u32);
        let n = d.candidates.len().max(1);
        // Without predictions (frontier policy) the chart shows what chose: lengths.
        let predicted = d.candidates.iter().any(|c| c.emi_utility.is_finite());
        let values: Vec<(f64, f64)> = d
            .candidates
            .iter()
            .map(|c| {
                if predicted {
                    (c.emi_utility, c.joint_utility)
                } else {
                    (c.candidate.path.length_m, f64::NAN)
                }
            })
            .collect();
        let caption = if predicted {
            "utility = gain − α·length (bits): EMI blue, joint entropy orange"
        } else {
            "path length (m): the nearest frontier is chosen"
        };
        let finite = values
            .iter()
            .flat_map(|&(a, b)| [a, b])
            .filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((0.0f64, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
        let pad = 0.05 * (hi - lo).max(1.0);
        let mut chart = ChartBuilder::on(&bars)
            .caption(caption, (FONT, 15))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (lo - pad)..(hi + pad))
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("candidate #")
            .x_labels(n.min(25))
            .x_label_formatter(&|v| format!("{}", v.round() as i64))
            .draw()
            .map_err(plot_error)?;
        let emi_color = RGBColor(0, 114, 178);
        let joint_color = RGBColor(213, 94, 0);
        for (i, &(a, b)) in values.iter().enumerate() {
            let x = i as f64;
            if a.is_finite() {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.4, 0.0), (x, a)],
                        emi_color.filled(),
                    )))
                    .map_err(plot_error)?;
            }
            if b.is_finite() {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x, 0.0), (x + 0.4, b)],
                        joint_color.filled(),
                    )))
                    .map_err(plot_error)?;
            }
        }
        root.present().map_err(plot_error)?;
    }
    mapimage::write_png_rgb(path, WIDTH, HEIGHT, &canvas)
        .with_context(|| format!("cannot write {}", path.display()))
}

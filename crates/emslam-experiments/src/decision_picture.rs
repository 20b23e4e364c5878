//! The picture of one exploration decision, laid out like a row of the paper's
//! Fig. 9: the most likely map with every candidate path and its numbered target
//! (the chosen path in red, loop-closing targets in green, frontiers in blue), a
//! bar chart of both utilities per candidate, and the expected maps predicted for
//! the best target of each utility.

use std::path::Path;

use anyhow::Context;

use emslam_explore::{Decision, TargetKind};
use emslam_io::mapimage::{self, MapImage};
use emslam_io::plot::layout::Rect;
use emslam_io::plot::{Area, BarChart, BarSeries, Canvas, Rgb};
use emslam_slam::Rbpf;

const WIDTH: usize = 1400;
const HEIGHT: usize = 900;
/// The map panel's size, pixels.
const MAP_BOX: (usize, usize) = (800, 600);
/// Room under each pasted map for its scale bar, pixels.
const SCALE_ROOM: usize = 40;

fn gray_to_rgb(img: &MapImage) -> Rgb {
    Rgb {
        width: img.width,
        height: img.height,
        pixels: img.pixels.iter().flat_map(|&v| [v, v, v]).collect(),
    }
}

/// The picture of decision `d`, made on `filter`.
pub fn render(d: &Decision, filter: &Rbpf) -> anyhow::Result<Rgb> {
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
    let mut canvas = Canvas::new(WIDTH, HEIGHT)?;
    let scale = canvas.paste(
        &Rgb {
            width: image.width,
            height: image.height,
            pixels: map_rgb,
        },
        Area {
            x: 0,
            y: 30,
            width: MAP_BOX.0,
            height: MAP_BOX.1 - 30 - SCALE_ROOM,
        },
    );
    // Each map is pasted at its own scale, so each gets its own scale bar.
    let map_h = (image.height as f64 * scale) as usize;
    canvas.scale_bar(
        (10, 30 + map_h + 4),
        image.resolution / scale,
        (image.width as f64 * scale) as usize,
    )?;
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
        let em_scale = canvas.paste(
            &gray_to_rgb(&img),
            Area {
                x: x0 + 10,
                y: MAP_BOX.1 + 30,
                width: WIDTH / 2 - 20,
                height: HEIGHT - MAP_BOX.1 - 35 - SCALE_ROOM,
            },
        );
        canvas.scale_bar(
            (
                x0 + 10,
                MAP_BOX.1 + 30 + (img.height as f64 * em_scale) as usize + 4,
            ),
            img.resolution / em_scale,
            (img.width as f64 * em_scale) as usize,
        )?;
        em_titles.push((x0 + 10, format!("predicted EM after #{i} (best by {name})")));
    }

    let title = format!(
        "decision {} ({} policy): {} candidates, chosen #{}",
        d.index,
        d.policy.name(),
        d.candidates.len(),
        d.chosen.map_or("none".to_string(), |c| c.to_string())
    );
    canvas.text(&title, (10, 5), 20.0, [0, 0, 0])?;
    // Targets are often a few pixels apart (frontier cells along one opening), so
    // their numbers are placed clear of each other and of every target's dot, the
    // chosen one first so that it sits next to its dot.
    let mut order: Vec<usize> = (0..d.candidates.len()).collect();
    order.sort_by_key(|&i| d.chosen != Some(i));
    let mut labels = Vec::new();
    let mut dots = Vec::new();
    for &i in &order {
        let (x, y) = to_pixel(d.candidates[i].candidate.target);
        let color = if d.chosen == Some(i) {
            [200, 0, 0]
        } else {
            [0, 0, 0]
        };
        canvas.dot((x, y), 3, color)?;
        dots.push(Rect {
            x: x - 4,
            y: y - 4,
            w: 8,
            h: 8,
        });
        labels.push(((x, y), format!("{i}"), color));
    }
    let map_area = Rect {
        x: 0,
        y: 30,
        w: MAP_BOX.0 as i32,
        h: map_h as i32,
    };
    canvas.labels(&labels, 14.0, &dots, map_area)?;
    for (x, t) in em_titles {
        canvas.text(&t, (x as i32, MAP_BOX.1 as i32 + 8), 16.0, [0, 0, 0])?;
    }

    // Without predictions (frontier policy) the chart shows what chose: lengths.
    let predicted = d.candidates.iter().any(|c| c.emi_utility.is_finite());
    let chart = if predicted {
        BarChart {
            caption: "Utility of each candidate: predicted gain − α · path length".into(),
            x_label: "candidate #".into(),
            y_label: "utility (bits)".into(),
            series: vec![
                BarSeries {
                    label: "EMI utility".into(),
                    values: d.candidates.iter().map(|c| c.emi_utility).collect(),
                    color: 0,
                },
                BarSeries {
                    label: "joint-entropy utility".into(),
                    values: d.candidates.iter().map(|c| c.joint_utility).collect(),
                    color: 1,
                },
            ],
        }
    } else {
        BarChart {
            caption: "Path length of each candidate: the nearest frontier is chosen".into(),
            x_label: "candidate #".into(),
            y_label: "path length (m)".into(),
            series: vec![BarSeries {
                label: String::new(),
                values: d
                    .candidates
                    .iter()
                    .map(|c| c.candidate.path.length_m)
                    .collect(),
                color: 0,
            }],
        }
    };
    canvas.bar_chart(
        Area {
            x: MAP_BOX.0,
            y: 0,
            width: WIDTH - MAP_BOX.0,
            height: MAP_BOX.1,
        },
        &chart,
    )?;
    Ok(canvas.into_rgb())
}

/// Writes the picture of decision `d`, made on `filter`, to `path`.
pub fn write(path: &Path, d: &Decision, filter: &Rbpf) -> anyhow::Result<()> {
    render(d, filter)?
        .write_png(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

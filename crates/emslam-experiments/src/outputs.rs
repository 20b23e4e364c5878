//! The map files every run writes, in one place: `map.pgm` / `.yaml` / `.png` of a grid
//! with paths drawn on the picture, and `expected_map.pgm` / `.yaml` / `.png` of a
//! filter's particles. `emslam map`, the simulator's runs and the demo all write them,
//! with the same margin and the same errors.

use std::path::Path;

use anyhow::Context;

use emslam_core::OccupancyGrid;
use emslam_io::mapimage;
use emslam_slam::Rbpf;

/// Unknown cells around the pictures of a run's maps: `map.png`, `expected_map.png`
/// and the expected-map snapshots of `emslam map`, the demo and the figures.
pub const MARGIN_CELLS: usize = 10;

/// Writes `map.pgm`, `map.yaml` and `map.png` of `grid` into `out`, with `lines` drawn
/// on the picture.
///
/// # Errors
/// When the grid is empty (`"{what} is empty"`) or a file cannot be written.
pub fn write_map_files(
    out: &Path,
    grid: &OccupancyGrid,
    lines: &[mapimage::Polyline<'_>],
    what: &str,
) -> anyhow::Result<()> {
    let frame =
        mapimage::grid_frame(grid, MARGIN_CELLS).with_context(|| format!("{what} is empty"))?;
    let picture = mapimage::Picture {
        lines,
        ..mapimage::Picture::default()
    };
    mapimage::write_grid_files(out, "map", grid, &frame, &picture).with_context(|| {
        format!(
            "cannot write map.pgm / map.yaml / map.png in {}",
            out.display()
        )
    })?;
    Ok(())
}

/// Writes `expected_map.pgm`, `expected_map.yaml` and `expected_map.png` of the
/// filter's particles (with their weights) into `out`.
///
/// # Errors
/// When the expected map is empty or a file cannot be written.
pub fn write_expected_map_files(out: &Path, filter: &Rbpf) -> anyhow::Result<()> {
    let grids: Vec<&OccupancyGrid> = filter.particles().iter().map(|p| &p.grid).collect();
    mapimage::write_expected_map_files(
        out,
        "expected_map",
        &grids,
        &filter.weights(),
        MARGIN_CELLS,
        &mapimage::Picture::default(),
    )
    .with_context(|| {
        format!(
            "cannot write expected_map.pgm / .yaml / .png in {}",
            out.display()
        )
    })?
    .context("the expected map is empty")?;
    Ok(())
}

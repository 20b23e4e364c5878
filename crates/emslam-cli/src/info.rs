//! `emslam info MAP`: the information measures of section 4 of Blanco et al. (2008)
//! for a map file, so they can be compared across SLAM systems: entropy `H` over the
//! image rectangle, information `I`, mean information `MI`, `N_obs` and the observed
//! area.
//!
//! The map is read with [`emslam_io::mapimage::read_map`] (map_server YAML + PGM, or
//! a PGM/PNG with a sidecar YAML) and turned into a grid with `grid_from_image`, one
//! cell per pixel; the figures are [`emslam_core::grid_information`] of that grid.
//! A thresholded map (map_saver's 0 / 254 / 205) holds near-certain cells only, so
//! its `MI` is close to 1: `MI` says most about maps that keep their probabilities.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::json;

use emslam_core::grid::CellRect;
use emslam_core::information::{EntropyRegion, GridInformation, grid_information};
use emslam_io::mapimage::{self, MapImage};

/// Arguments of `emslam info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The map: a map_server .yaml, or a .pgm / .png with a .yaml of the same stem.
    pub map: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The cells of the grid that `grid_from_image` fills from `img`: one per pixel,
/// the cell holding the pixel's centre.
pub fn image_rect(img: &MapImage, grid: &emslam_core::OccupancyGrid) -> CellRect {
    let res = img.resolution;
    let lower_left = [img.origin[0] + 0.5 * res, img.origin[1] + 0.5 * res];
    let upper_right = [
        img.origin[0] + (img.width as f64 - 0.5) * res,
        img.origin[1] + (img.height as f64 - 0.5) * res,
    ];
    CellRect {
        min: grid.cell_from_world(lower_left),
        max: grid.cell_from_world(upper_right),
    }
}

/// Reads a map and measures it over its image rectangle.
pub fn measure_map(path: &std::path::Path) -> anyhow::Result<(MapImage, GridInformation)> {
    // The error names the offending file (the YAML or the image it points at).
    let img = mapimage::read_map(path)?;
    let grid = mapimage::grid_from_image(&img);
    let rect = image_rect(&img, &grid);
    let info = grid_information(&grid, EntropyRegion::Rect(rect));
    Ok((img, info))
}

/// Runs `emslam info`.
pub fn run(args: InfoArgs) -> anyhow::Result<ExitCode> {
    let (img, info) = measure_map(&args.map)?;
    if args.json {
        let value = json!({
            "map": args.map.display().to_string(),
            "width": img.width,
            "height": img.height,
            "resolution_m": img.resolution,
            "region_cells": info.region_cells,
            "entropy_bits": info.entropy_bits,
            "entropy_nats": info.entropy_nats(),
            "information_bits": info.information_bits,
            "mean_information_bits_per_cell": info.mean_information,
            "observed_cells": info.observed_cells,
            "observed_area_m2": info.observed_area_m2,
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        println!("map                    {}", args.map.display());
        println!(
            "size                   {} x {} cells of {} m ({:.2} m²)",
            img.width,
            img.height,
            img.resolution,
            info.region_cells as f64 * img.resolution * img.resolution
        );
        println!(
            "entropy H              {:.3} bits over the {} cells of the image",
            info.entropy_bits, info.region_cells
        );
        println!("information I          {:.3} bits", info.information_bits);
        println!(
            "mean information MI    {:.6} bits/cell",
            info.mean_information
        );
        println!("observed cells N_obs   {}", info.observed_cells);
        println!("observed area          {:.3} m²", info.observed_area_m2);
    }
    Ok(ExitCode::SUCCESS)
}

//! `emslam info MAP`: the information measures of section 4 of Blanco et al. (2008)
//! for a map file, so they can be compared across SLAM systems: entropy `H` over the
//! image rectangle, information `I`, mean information `MI`, `N_obs` and the observed
//! area.
//!
//! The map is read with [`emslam_io::mapimage::read_map_with_mode`] (map_server YAML +
//! PGM, or a PGM/PNG with a sidecar YAML), and every pixel's occupancy is what the map
//! server would publish for it ([`emslam_io::mapimage::occupancy_values`]: the YAML's
//! `mode`, `negate` and thresholds): `p = value / 100`, unknown pixels 0.5. The
//! figures are [`emslam_core::information::probability_information`] of those
//! probabilities, unclamped, so a thresholded map (map_saver's 0 / 254 / 205, trinary)
//! holds certain cells only and has `MI = 1`: `MI` says most about maps that keep
//! their probabilities (`mode: scale` or `raw`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::json;

use emslam_core::information::{GridInformation, probability_information};
use emslam_io::mapimage::{self, MapImage, MapMode};

/// How `emslam info` reads a map's pixels, for `--help`.
const READING: &str = "How pixels are read (as the ROS 2 map server does, from the YAML's \
mode, negate, occupied_thresh and free_thresh): with occ = v / 255 if negate, else 1 - v / 255 \
for a pixel of grey value v (colour: the mean of the channels; not fully opaque: 205), \
mode trinary (the default) makes a pixel occupied (p = 1) when occ > occupied_thresh, free \
(p = 0) when occ < free_thresh, and unknown otherwise; mode scale does the same outside the \
thresholds and between them sets p = rint(100 (occ - free_thresh) / (occupied_thresh - \
free_thresh)) / 100; mode raw takes v itself as the occupancy in percent (p = v / 100 for \
v <= 100, unknown above; negate does not apply). Unknown pixels have p = 0.5 and count as \
unobserved; no probability is clamped, so a certain cell carries 1 bit (eq. 9) and a \
trinary map has MI = 1.";

/// Arguments of `emslam info`.
#[derive(Args, Debug)]
#[command(after_long_help = READING)]
pub struct InfoArgs {
    /// The map: a map_server .yaml, or a .pgm / .png with a .yaml of the same stem.
    pub map: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Reads a map and measures it over its image rectangle, pixels read as map_server
/// reads them (see the module docs).
pub fn measure_map(path: &std::path::Path) -> anyhow::Result<(MapImage, MapMode, GridInformation)> {
    // The error names the offending file (the YAML or the image it points at).
    let (img, mode) = mapimage::read_map_with_mode(path)?;
    let probabilities: Vec<f64> = mapimage::occupancy_values(&img, mode)
        .into_iter()
        .map(|v| if v < 0 { 0.5 } else { f64::from(v) / 100.0 })
        .collect();
    let info = probability_information(&probabilities, img.resolution);
    Ok((img, mode, info))
}

/// Runs `emslam info`.
pub fn run(args: InfoArgs) -> anyhow::Result<ExitCode> {
    let (img, mode, info) = measure_map(&args.map)?;
    let mode = match mode {
        MapMode::Trinary => "trinary",
        MapMode::Scale => "scale",
        MapMode::Raw => "raw",
    };
    if args.json {
        let value = json!({
            "map": args.map.display().to_string(),
            "mode": mode,
            "negate": img.negate,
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
            "read as                mode {mode}, negate {}, thresholds {} / {}",
            u8::from(img.negate),
            img.free_thresh,
            img.occupied_thresh
        );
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

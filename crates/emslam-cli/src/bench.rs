//! `emslam bench`: wall time and peak memory of `emslam map` as the particle count
//! and the grid resolution change, each configuration run in its own process (so
//! peak RSS belongs to that run alone), with medians over repetitions and, given
//! relations, the accuracy of each run.

use std::path::PathBuf;
use std::process::{Command, ExitCode};

use anyhow::{Context, bail};
use clap::Args;

use crate::eval::evaluate;

/// Arguments of `emslam bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The log to map.
    pub log: PathBuf,
    /// Ground-truth relations: adds the error of each run to the table.
    #[arg(long)]
    pub relations: Option<PathBuf>,
    /// Particle counts to time (at the default resolution).
    #[arg(long, value_delimiter = ',', default_values_t = vec![10usize, 30, 100])]
    pub particles: Vec<usize>,
    /// Resolutions to time, metres (at 30 particles).
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.1f64, 0.05, 0.025])]
    pub resolutions: Vec<f64>,
    /// Runs per configuration (the median is reported).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Seed of the first repetition (repetition k uses seed + k).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Passed to `emslam map --metrics-every`: 0 (the default here) times the
    /// mapping alone, 1 includes the uncertainty measures at every update.
    #[arg(long, default_value_t = 0)]
    pub metrics_every: usize,
    /// Scratch directory for the runs' outputs (default: a temporary directory).
    #[arg(long)]
    pub work_dir: Option<PathBuf>,
}

struct RunFigures {
    wall_s: f64,
    peak_rss_mb: Option<f64>,
    error: Option<(f64, f64)>,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Runs `emslam bench`.
pub fn run(args: BenchArgs, threads: Option<usize>) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        (1..=100).contains(&args.repeat),
        "--repeat must be in 1..=100"
    );
    let exe = std::env::current_exe().context("cannot find the emslam executable")?;
    let scratch = match &args.work_dir {
        Some(d) => {
            crate::util::ensure_dir(d)?;
            tempfile::tempdir_in(d)
        }
        None => tempfile::tempdir(),
    }
    .context("cannot create a scratch directory")?;
    let mut configs: Vec<(usize, f64)> = args.particles.iter().map(|&p| (p, 0.05)).collect();
    for &r in &args.resolutions {
        if !configs.contains(&(30, r)) {
            configs.push((30, r));
        }
    }
    println!(
        "log {} — {} thread(s), median of {} run(s)",
        args.log.display(),
        threads.map_or_else(
            || rayon::current_num_threads().to_string(),
            |t| t.to_string()
        ),
        args.repeat
    );
    println!(
        "{:>9} {:>10} {:>10} {:>12} {:>16} {:>12}",
        "particles", "resolution", "wall s", "peak RSS MB", "trans. error m", "rot. deg"
    );
    for (particles, resolution) in configs {
        let mut runs = Vec::new();
        for k in 0..args.repeat {
            let out = scratch
                .path()
                .join(format!("p{particles}_r{resolution}_{k}"));
            let mut cmd = Command::new(&exe);
            if let Some(t) = threads {
                cmd.arg("--threads").arg(t.to_string());
            }
            cmd.arg("map")
                .arg(&args.log)
                .arg("--quiet")
                .arg("--out")
                .arg(&out)
                .arg("--particles")
                .arg(particles.to_string())
                .arg("--resolution")
                .arg(resolution.to_string())
                .arg("--seed")
                .arg((args.seed + k as u64).to_string())
                .arg("--metrics-every")
                .arg(args.metrics_every.to_string());
            let status = cmd.status().context("cannot run emslam map")?;
            if !status.success() {
                bail!("emslam map failed ({status}) for {particles} particles at {resolution} m");
            }
            let summary: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(out.join("summary.json"))
                    .context("the run wrote no summary.json")?,
            )?;
            let error = match &args.relations {
                Some(rel) => {
                    let e = evaluate(&out.join("trajectory.txt"), rel)?;
                    Some((e.translation_m.mean, e.rotation_deg.mean))
                }
                None => None,
            };
            runs.push(RunFigures {
                wall_s: summary["mapping_time_s"].as_f64().unwrap_or(f64::NAN),
                peak_rss_mb: summary["peak_rss_bytes"].as_f64().map(|b| b / 1e6),
                error,
            });
        }
        let wall = median(&mut runs.iter().map(|r| r.wall_s).collect::<Vec<_>>());
        let rss: Vec<f64> = runs.iter().filter_map(|r| r.peak_rss_mb).collect();
        let rss = if rss.is_empty() {
            "n/a".to_string()
        } else {
            format!("{:.0}", median(&mut rss.clone()))
        };
        let (trans, rot) = if runs.iter().all(|r| r.error.is_some()) && args.relations.is_some() {
            let t: Vec<f64> = runs.iter().filter_map(|r| r.error.map(|e| e.0)).collect();
            let r: Vec<f64> = runs.iter().filter_map(|r| r.error.map(|e| e.1)).collect();
            (
                format!("{:.4}", median(&mut t.clone())),
                format!("{:.3}", median(&mut r.clone())),
            )
        } else {
            ("-".into(), "-".into())
        };
        println!("{particles:>9} {resolution:>10} {wall:>10.2} {rss:>12} {trans:>16} {rot:>12}");
    }
    Ok(ExitCode::SUCCESS)
}

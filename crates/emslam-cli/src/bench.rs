//! `emslam bench`: what `emslam map` costs and how accurate it is, each run in its
//! own process (so peak RSS belongs to that run alone), with medians over
//! repetitions.
//!
//! Given a log, it times the log as the particle count and the grid resolution
//! change. Given a folder, it is the benchmark: every log in the folder (and below)
//! that has ground-truth relations beside it (`NAME.clf[.gz|.bz2]`, `NAME.log…`,
//! `NAME.mcap` with `NAME.relations`, as in the SLAM benchmark and the `radish/`
//! naming) is mapped with the same settings, and one table gives each log's
//! translational and rotational error, wall time, peak memory and whether the run
//! flagged itself as broken.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{Context, bail};
use clap::Args;

use crate::eval::evaluate;

/// Arguments of `emslam bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The log to map, or a folder: every log in it with a `.relations` beside it.
    pub log: PathBuf,
    /// Ground-truth relations for a single log: adds the error of each run.
    #[arg(long)]
    pub relations: Option<PathBuf>,
    /// Particle counts to time (a single log: at the default resolution; default
    /// 10,30,100). A folder runs every log with the first (default 30).
    #[arg(long, value_delimiter = ',')]
    pub particles: Vec<usize>,
    /// Resolutions to time, metres (a single log, at 30 particles; default
    /// 0.1,0.05,0.025). A folder uses the first (default: the configuration's).
    #[arg(long, value_delimiter = ',')]
    pub resolutions: Vec<f64>,
    /// Configuration file passed to every `emslam map` run.
    #[arg(long)]
    pub config: Option<PathBuf>,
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
    /// Print the folder's table as Markdown (for a README).
    #[arg(long)]
    pub markdown: bool,
    /// Scratch directory for the runs' outputs (default: a temporary directory).
    #[arg(long)]
    pub work_dir: Option<PathBuf>,
}

/// Figures of one `emslam map` run.
struct RunFigures {
    wall_s: f64,
    peak_rss_mb: Option<f64>,
    error: Option<(f64, f64)>,
    warnings: usize,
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

/// Median of one figure over runs, `None` when there is no run or any run lacks it.
fn median_of(runs: &[RunFigures], f: impl Fn(&RunFigures) -> Option<f64>) -> Option<f64> {
    let mut v: Vec<f64> = runs.iter().map(f).collect::<Option<_>>()?;
    (!v.is_empty()).then(|| median(&mut v))
}

/// One run's settings.
struct Setting<'a> {
    particles: Option<usize>,
    resolution: Option<f64>,
    seed: u64,
    args: &'a BenchArgs,
    threads: Option<usize>,
}

fn map_once(
    exe: &Path,
    log: &Path,
    relations: Option<&Path>,
    out: &Path,
    s: &Setting,
) -> anyhow::Result<RunFigures> {
    let mut cmd = Command::new(exe);
    if let Some(t) = s.threads {
        cmd.arg("--threads").arg(t.to_string());
    }
    cmd.arg("map")
        .arg(log)
        .arg("--quiet")
        .arg("--out")
        .arg(out)
        .arg("--seed")
        .arg(s.seed.to_string())
        .arg("--metrics-every")
        .arg(s.args.metrics_every.to_string());
    if let Some(p) = s.particles {
        cmd.arg("--particles").arg(p.to_string());
    }
    if let Some(r) = s.resolution {
        cmd.arg("--resolution").arg(r.to_string());
    }
    if let Some(c) = &s.args.config {
        cmd.arg("--config").arg(c);
    }
    // The runs' own warnings go to the terminal as they happen; the table counts them.
    let status = cmd.status().context("cannot run emslam map")?;
    if !status.success() {
        bail!("emslam map {} failed ({status})", log.display());
    }
    let summary_path = out.join("summary.json");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&summary_path)
            .with_context(|| format!("the run wrote no {}", summary_path.display()))?,
    )
    .with_context(|| format!("{}: not JSON", summary_path.display()))?;
    let error = match relations {
        Some(rel) => {
            let e = evaluate(&out.join("trajectory.txt"), rel)?;
            Some((e.translation_m.mean, e.rotation_deg.mean))
        }
        None => None,
    };
    Ok(RunFigures {
        wall_s: summary["wall_time_s"].as_f64().unwrap_or(f64::NAN),
        peak_rss_mb: summary["peak_rss_bytes"].as_f64().map(|b| b / 1e6),
        error,
        warnings: summary["health"]["warnings"]
            .as_array()
            .map_or(0, |w| w.len()),
    })
}

/// Log file names the benchmark recognises, without their stem.
const LOG_SUFFIXES: [&str; 8] = [
    ".clf", ".clf.gz", ".clf.bz2", ".log", ".log.gz", ".log.bz2", ".mcap", ".db3",
];

/// Every log under `dir` with a `.relations` file of the same stem beside it,
/// sorted by path: `(name, log, relations)`.
pub fn benchmark_logs(dir: &Path) -> anyhow::Result<Vec<(String, PathBuf, PathBuf)>> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        let entries =
            std::fs::read_dir(&d).with_context(|| format!("cannot read {}", d.display()))?;
        for entry in entries {
            let entry = entry.with_context(|| format!("cannot read {}", d.display()))?;
            let path = entry.path();
            if path.is_dir() {
                pending.push(path);
                continue;
            }
            let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            let Some(stem) = name.strip_suffix(".relations") else {
                continue;
            };
            if let Some(log) = LOG_SUFFIXES
                .iter()
                .map(|s| d.join(format!("{stem}{s}")))
                .find(|p| p.is_file())
            {
                let display = path
                    .parent()
                    .and_then(|p| p.strip_prefix(dir).ok())
                    .map(|p| p.join(stem))
                    .unwrap_or_else(|| PathBuf::from(stem));
                found.push((display.display().to_string(), log, path));
            }
        }
    }
    found.sort();
    Ok(found)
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
    let threads_text = threads.map_or_else(
        || rayon::current_num_threads().to_string(),
        |t| t.to_string(),
    );
    if args.log.is_dir() {
        anyhow::ensure!(
            args.relations.is_none(),
            "--relations is for a single log; a folder finds each log's relations beside it"
        );
        return run_folder(&args, threads, &threads_text, &exe, scratch.path());
    }
    let particles = if args.particles.is_empty() {
        vec![10, 30, 100]
    } else {
        args.particles.clone()
    };
    let resolutions = if args.resolutions.is_empty() {
        vec![0.1, 0.05, 0.025]
    } else {
        args.resolutions.clone()
    };
    let mut configs: Vec<(usize, f64)> = particles.iter().map(|&p| (p, 0.05)).collect();
    for &r in &resolutions {
        if !configs.contains(&(30, r)) {
            configs.push((30, r));
        }
    }
    println!(
        "log {} — {threads_text} thread(s), median of {} run(s)",
        args.log.display(),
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
            let setting = Setting {
                particles: Some(particles),
                resolution: Some(resolution),
                seed: args.seed + k as u64,
                args: &args,
                threads,
            };
            runs.push(map_once(
                &exe,
                &args.log,
                args.relations.as_deref(),
                &out,
                &setting,
            )?);
        }
        let wall = median_of(&runs, |r| Some(r.wall_s)).unwrap_or(f64::NAN);
        let rss = median_of(&runs, |r| r.peak_rss_mb).map_or("n/a".into(), |v| format!("{v:.0}"));
        let trans =
            median_of(&runs, |r| r.error.map(|e| e.0)).map_or("-".into(), |v| format!("{v:.4}"));
        let rot =
            median_of(&runs, |r| r.error.map(|e| e.1)).map_or("-".into(), |v| format!("{v:.3}"));
        println!("{particles:>9} {resolution:>10} {wall:>10.2} {rss:>12} {trans:>16} {rot:>12}");
    }
    Ok(ExitCode::SUCCESS)
}

fn run_folder(
    args: &BenchArgs,
    threads: Option<usize>,
    threads_text: &str,
    exe: &Path,
    scratch: &Path,
) -> anyhow::Result<ExitCode> {
    let logs = benchmark_logs(&args.log)?;
    if logs.is_empty() {
        bail!(
            "{}: no log with a .relations file beside it (NAME.clf[.gz|.bz2], NAME.log, \
             NAME.mcap with NAME.relations)",
            args.log.display()
        );
    }
    let particles = args.particles.first().copied();
    let resolution = args.resolutions.first().copied();
    println!(
        "{} logs in {} — {} particles, {} thread(s), seed {}, median of {} run(s){}",
        logs.len(),
        args.log.display(),
        particles.map_or("30 (default)".into(), |p| p.to_string()),
        threads_text,
        args.seed,
        args.repeat,
        args.config
            .as_ref()
            .map_or(String::new(), |c| format!(", config {}", c.display()))
    );
    let header = [
        "log",
        "trans. error m",
        "rot. error deg",
        "wall s",
        "peak RSS MB",
        "warnings",
    ];
    let width = logs.iter().map(|l| l.0.len()).max().unwrap_or(3).max(3);
    if args.markdown {
        println!("| {} |", header.join(" | "));
        println!("|{}", "---|".repeat(header.len()));
    } else {
        println!(
            "{:<width$} {:>14} {:>14} {:>8} {:>11} {:>8}",
            header[0], header[1], header[2], header[3], header[4], header[5]
        );
    }
    let mut failed = 0;
    for (i, (name, log, relations)) in logs.iter().enumerate() {
        let mut runs = Vec::new();
        for k in 0..args.repeat {
            let out = scratch.join(format!("{i:03}_{k}"));
            let setting = Setting {
                particles,
                resolution,
                seed: args.seed + k as u64,
                args,
                threads,
            };
            match map_once(exe, log, Some(relations), &out, &setting) {
                Ok(r) => runs.push(r),
                Err(e) => {
                    eprintln!("{name}: {e:#}");
                    failed += 1;
                }
            }
        }
        let f = |v: Option<f64>, digits: usize| {
            v.map_or("failed".to_string(), |v| format!("{v:.digits$}"))
        };
        let trans = f(median_of(&runs, |r| r.error.map(|e| e.0)), 4);
        let rot = f(median_of(&runs, |r| r.error.map(|e| e.1)), 3);
        let wall = f(median_of(&runs, |r| Some(r.wall_s)), 1);
        let rss = f(median_of(&runs, |r| r.peak_rss_mb), 0);
        let warnings = runs.iter().map(|r| r.warnings).max().unwrap_or(0);
        if args.markdown {
            println!("| {name} | {trans} | {rot} | {wall} | {rss} | {warnings} |");
        } else {
            println!("{name:<width$} {trans:>14} {rot:>14} {wall:>8} {rss:>11} {warnings:>8}");
        }
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

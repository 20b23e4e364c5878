//! `emslam explore`: active exploration of a simulated world (Blanco et al. 2008,
//! section 6.2), driven by the EMI, by the joint entropy, or by the nearest
//! frontier, with the final maps, the trajectory, a decision log and a picture per
//! decision, scored against the world like `emslam demo`.
//!
//! The algorithms are in `emslam-explore`; this module parses flags into its
//! configuration, writes the files and reports; the scoring is
//! [`emslam_experiments::explore`]'s, shared with `emslam figure exploration`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};

use emslam_core::cancel::Cancel;
use emslam_experiments::explore::{Scored, filter_config, run_scored, setup, trajectories};
use emslam_experiments::plural;
use emslam_experiments::simulation::{load_scenario, world_and_start, write_maps};
use emslam_explore::{ExploreConfig, Policy, Termination};
use emslam_io::mapimage;
use emslam_io::trajectory::write_trajectory;
use emslam_slam::uncertainty::{UncertaintyConfig, measure_with_map};

use crate::util::{commit, ensure_dir, stage, write_json};

/// The policies, as flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PolicyArg {
    /// Predicted EMI gain − α · length.
    Emi,
    /// Predicted joint-entropy decrease − α · length.
    Joint,
    /// The nearest frontier.
    Frontier,
}

impl From<PolicyArg> for Policy {
    fn from(p: PolicyArg) -> Policy {
        match p {
            PolicyArg::Emi => Policy::Emi,
            PolicyArg::Joint => Policy::Joint,
            PolicyArg::Frontier => Policy::Frontier,
        }
    }
}

/// Arguments of `emslam explore`.
#[derive(Args, Debug)]
#[command(after_help = "\
Writes into DIR: map.pgm + map.yaml + map.png (the most likely map, estimated path red,
true path green), expected_map.png, trajectory.txt (estimate per scan), truth.txt,
decisions.csv (every candidate of every decision: kind, target, path length, EMI gain,
joint-entropy gain, both utilities, chosen), paths.csv (how each chosen path ended),
coverage.csv (observed area against distance), decisions/decision_NNN.png (Fig. 9:
the map with numbered targets, both utilities, predicted expected maps of the best
targets) and summary.json (distance, map error, trajectory error, loop closures).

Ctrl-C (SIGINT) or SIGTERM stops the exploration at the next simulated scan or decision and
writes the outputs of the run so far, with \"interrupted\": true and the last scan in
summary.json; the exit status is then 130 (SIGINT) or 143 (SIGTERM). A second Ctrl-C quits at
once.")]
pub struct ExploreArgs {
    /// A built-in world (its scenario gives the start, laser, odometry and robot)
    /// or a scenario TOML file.
    #[arg(long, default_value = "branches")]
    pub world: String,
    /// Who chooses the next target.
    #[arg(long, value_enum, default_value = "emi")]
    pub policy: PolicyArg,
    /// Seed of the simulation, the filter and the predictions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Particles of the filter.
    #[arg(long, default_value_t = 30)]
    pub particles: usize,
    /// Cell size of the particles' maps, metres.
    #[arg(long, default_value_t = 0.1)]
    pub resolution: f64,
    /// Stop after this distance, metres (default: the configuration's, 500 m).
    #[arg(long)]
    pub max_distance: Option<f64>,
    /// Stop after this many decisions (default: the configuration's, 80).
    #[arg(long)]
    pub max_decisions: Option<usize>,
    /// Predictions per candidate, averaged.
    #[arg(long)]
    pub repetitions: Option<usize>,
    /// α, bits per metre of path.
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Exploration configuration TOML ([planner] [targets] [prediction] [utility]
    /// [budget] [loop_closing]); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// No picture per decision (faster).
    #[arg(long)]
    pub no_pictures: bool,
    /// Nothing on the terminal but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The exploration configuration: defaults (or the file), then the flags.
fn explore_config(args: &ExploreArgs) -> anyhow::Result<ExploreConfig> {
    let mut c = match &args.config {
        Some(path) => ExploreConfig::from_toml_file(path)?,
        None => ExploreConfig::default(),
    };
    if let Some(d) = args.max_distance {
        c.budget.max_distance_m = d;
    }
    if let Some(n) = args.max_decisions {
        c.budget.max_decisions = n;
    }
    if let Some(r) = args.repetitions {
        c.prediction.repetitions = r;
    }
    if let Some(a) = args.alpha {
        c.utility.alpha_bits_per_m = a;
    }
    c.validate().context("invalid command-line parameters")?;
    Ok(c)
}

fn csv_num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        String::new()
    }
}

/// Writes every output of `emslam explore` into `out`.
fn write_outputs(out: &Path, args: &ExploreArgs, s: &Scored) -> anyhow::Result<()> {
    let e = &s.exploration;
    let filter = e.session.filter();
    let best = filter.best().context("no particle")?;
    let (estimate, truth) = trajectories(e);
    write_maps(out, &best.grid, &estimate, &truth)?;
    let (_, em) = measure_with_map(filter, &UncertaintyConfig::default())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let p = out.join("expected_map.png");
    mapimage::write_expected_map_picture(&p, &em, 10, &mapimage::Picture::default())
        .with_context(|| format!("cannot write {}", p.display()))?;
    for (name, v) in [("trajectory.txt", &estimate), ("truth.txt", &truth)] {
        let p = out.join(name);
        emslam_io::write_atomically(&p, |w| write_trajectory(w, v))
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    let write_csv = |name: &str, text: String| -> anyhow::Result<()> {
        let p = out.join(name);
        emslam_io::write_atomically(&p, |w| w.write_all(text.as_bytes()))
            .with_context(|| format!("cannot write {}", p.display()))
    };
    let mut t = String::from(
        "decision,distance_m,candidate,kind,target_x,target_y,path_m,emi_gain_bits,joint_gain_bits,emi_utility,joint_utility,chosen,n_eff_after\n",
    );
    for (d, cov) in e.decisions.iter().zip(&e.coverage) {
        for (i, c) in d.candidates.iter().enumerate() {
            t.push_str(&format!(
                "{},{:.3},{},{},{:.3},{:.3},{:.3},{},{},{},{},{},{}\n",
                d.index,
                cov.distance_m,
                i,
                c.candidate.kind.name(),
                c.candidate.target[0],
                c.candidate.target[1],
                c.candidate.path.length_m,
                csv_num(c.emi_gain_bits),
                csv_num(c.joint_gain_bits),
                csv_num(c.emi_utility),
                csv_num(c.joint_utility),
                u8::from(d.chosen == Some(i)),
                csv_num(c.n_eff_after)
            ));
        }
    }
    write_csv("decisions.csv", t)?;
    let mut t = String::from(
        "decision,kind,planned_m,driven_m,outcome,emmi_at_decision,emmi_min,emmi_max,emmi_end\n",
    );
    for x in &e.executed {
        let (first, last) = (x.emmi.first(), x.emmi.last());
        let min = x.emmi.iter().copied().fold(f64::INFINITY, f64::min);
        let max = x.emmi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let opt = |v: Option<&f64>| v.map_or(String::new(), |v| format!("{v:.5}"));
        let fin = |v: f64| {
            if v.is_finite() {
                format!("{v:.5}")
            } else {
                String::new()
            }
        };
        t.push_str(&format!(
            "{},{},{:.3},{:.3},{},{},{},{},{}\n",
            x.decision,
            x.kind.name(),
            x.planned_m,
            x.driven_m,
            serde_json::to_value(x.outcome)?.as_str().unwrap_or("?"),
            opt(first),
            fin(min),
            fin(max),
            opt(last)
        ));
    }
    write_csv("paths.csv", t)?;
    let mut t = String::from("distance_m,time_s,observed_m2\n");
    for c in &e.coverage {
        t.push_str(&format!(
            "{:.3},{:.3},{:.3}\n",
            c.distance_m, c.time_s, c.observed_m2
        ));
    }
    write_csv("coverage.csv", t)?;
    write_json(&out.join("summary.json"), &summary_json(args, s))
}

/// The summary of one scored exploration as JSON.
pub fn summary_json(args: &ExploreArgs, s: &Scored) -> serde_json::Value {
    let e = &s.exploration;
    serde_json::json!({
        "world": args.world,
        "policy": Policy::from(args.policy).name(),
        "seed": args.seed,
        "particles": args.particles,
        "resolution_m": args.resolution,
        "termination": e.termination,
        "interrupted": e.termination == Termination::Interrupted,
        "last_scan": e.steps.len().checked_sub(1),
        "distance_m": e.distance_m(),
        "time_s": e.steps.last().map_or(0.0, |st| st.timestamp),
        "scans": e.steps.len(),
        "decisions": e.decisions.len(),
        "loop_closing_paths": e.loop_closing_paths(),
        "emmi_loop_closures": e.loop_closures_detected(),
        "true_revisits": s.true_revisits,
        "bumps": e.bumps.iter().map(|(p, c)| serde_json::json!({"x": p.x, "y": p.y, "clearance_m": c})).collect::<Vec<_>>(),
        "observed_m2": e.coverage.last().map_or(0.0, |c| c.observed_m2),
        "map_error_rate": s.map.error_rate(),
        "map_observed_cells": s.map.observed,
        "ate_rms_m": s.ate.translation_m.rms,
        "ate_rotation_rms_deg": s.ate.rotation_deg.rms,
        "filter_updates": e.session.stats().updates,
        "resamplings": e.session.stats().resamplings,
        "threads": rayon::current_num_threads(),
    })
}

/// Runs `emslam explore`; `cancel` stops it (see the command's help).
pub fn run(args: ExploreArgs, cancel: &Cancel) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let config = explore_config(&args)?;
    let filter = filter_config(args.particles, args.resolution, args.seed)?;
    let mut scenario = load_scenario(&args.world)?;
    scenario.seed = args.seed;
    scenario
        .validate()
        .context("invalid command-line parameters")?;
    let (world, start) = world_and_start(&scenario)?;
    let staged = stage(&args.out)?;
    let pictures = (!args.no_pictures).then(|| staged.path().join("decisions"));
    if let Some(p) = &pictures {
        ensure_dir(p)?;
    }
    let scored = run_scored(
        setup(
            &world,
            start,
            &scenario,
            filter,
            &config,
            args.policy.into(),
            args.seed,
        ),
        pictures.as_deref(),
        cancel,
    )?;
    write_outputs(staged.path(), &args, &scored)?;
    commit(staged)?;
    if let (Termination::Interrupted, Err(c)) = (scored.exploration.termination, cancel.check()) {
        eprintln!(
            "{}: exploration stopped after {} decisions and {:.1} m; outputs of the run so far in {} (\"interrupted\": true in summary.json)",
            crate::interrupt::signal_name(c),
            scored.exploration.decisions.len(),
            scored.exploration.distance_m(),
            args.out.display()
        );
        return Ok(crate::interrupt::exit_code(c));
    }
    if !args.quiet {
        let e = &scored.exploration;
        let decisions = e.decisions.len();
        let paths = e.loop_closing_paths();
        let revisits = scored.true_revisits;
        println!(
            "{} policy in `{}`, seed {}: {} after {decisions} {}, {:.1} m travelled, {:.0} m² observed",
            Policy::from(args.policy).name(),
            scenario.name,
            args.seed,
            e.termination.describe(),
            plural(decisions, "decision", "decisions"),
            e.distance_m(),
            e.coverage.last().map_or(0.0, |c| c.observed_m2)
        );
        println!(
            "map error {:.3} %, trajectory error {:.3} m RMS, {paths} loop-closing {} ({} stopped by EMMI), {revisits} true {}",
            100.0 * scored.map.error_rate(),
            scored.ate.translation_m.rms,
            plural(paths, "path", "paths"),
            e.loop_closures_detected(),
            plural(revisits, "revisit", "revisits")
        );
        eprintln!(
            "outputs in {} ({:.1} s)",
            args.out.display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(ExitCode::SUCCESS)
}

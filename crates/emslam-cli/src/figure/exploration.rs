//! `emslam figure exploration`: the three policies of `emslam explore` (EMI, joint
//! entropy, nearest frontier) over several seeds of the `branches` world, each run
//! to completion (no reachable frontier left) or to the budget: distance
//! travelled, map error against the world, trajectory error, loop closures, and
//! coverage against distance — the quantitative side of the paper's section 6.2.
//!
//! Coverage is the observed area of the most likely map as a fraction of the area
//! a perfect map of the world observes ([`crate::mapscore::rasterise_world`]).

use anyhow::Context;
use emslam_core::cancel::Cancel;

use emslam_core::evaluation::MeanStd;
use emslam_explore::{ExploreConfig, Policy};
use emslam_io::mapimage::{FREE_PIXEL, OCCUPIED_PIXEL};

use super::Output;
use super::plot::{Legend, Panel, Series, Stroke, line_charts};
use crate::explore::{Scored, filter_config, run_scored, setup};
use crate::mapscore::{WorldTruth, rasterise_world};
use crate::simulate::{load_scenario, world_and_start};

/// Seeds per policy unless told otherwise.
pub const DEFAULT_RUNS: usize = 10;
/// Particles of every run.
const PARTICLES: usize = 30;
/// Cell size of every run, metres.
const RESOLUTION: f64 = 0.1;
const POLICIES: [Policy; 3] = [Policy::Emi, Policy::Joint, Policy::Frontier];

/// One run's figures.
pub struct RunRow {
    /// Policy.
    pub policy: Policy,
    /// Seed.
    pub seed: u64,
    /// The scored run.
    pub scored: Scored,
    /// Observed area over distance: (metres, fraction of the world).
    pub coverage: Vec<(f64, f64)>,
}

/// Runs every policy for `runs` seeds from `first_seed`.
pub fn compute(
    first_seed: u64,
    runs: usize,
    cancel: &Cancel,
) -> anyhow::Result<(Vec<RunRow>, f64)> {
    anyhow::ensure!(
        (1..=1000).contains(&runs),
        "runs must be in 1..=1000, got {runs}"
    );
    let config = ExploreConfig::default();
    let mut rows = Vec::new();
    let mut world_area = 0.0;
    for k in 0..runs as u64 {
        let seed = first_seed + k;
        let mut scenario = load_scenario("branches")?;
        scenario.seed = seed;
        let (world, start) = world_and_start(&scenario)?;
        if world_area == 0.0 {
            let truth = WorldTruth::new(&world, [start.x, start.y], RESOLUTION)?;
            let perfect = rasterise_world(&truth, RESOLUTION)?;
            let cells = perfect
                .pixels
                .iter()
                .filter(|&&v| v == FREE_PIXEL || v == OCCUPIED_PIXEL)
                .count();
            world_area = cells as f64 * RESOLUTION * RESOLUTION;
        }
        for policy in POLICIES {
            let filter = filter_config(PARTICLES, RESOLUTION, seed)?;
            let scored = run_scored(
                setup(&world, start, &scenario, filter, &config, policy, seed),
                None,
                cancel,
            )
            .with_context(|| format!("{} policy, seed {seed}", policy.name()))?;
            let coverage = scored
                .exploration
                .coverage
                .iter()
                .map(|c| (c.distance_m, c.observed_m2 / world_area))
                .collect();
            eprintln!(
                "exploration: {} seed {seed}: {:.0} m, map error {:.3} %, ATE {:.3} m, {:.0} s",
                policy.name(),
                scored.exploration.distance_m(),
                100.0 * scored.map.error_rate(),
                scored.ate.translation_m.rms,
                scored.wall_s
            );
            rows.push(RunRow {
                policy,
                seed,
                scored,
                coverage,
            });
        }
    }
    Ok((rows, world_area))
}

/// Coverage of a run at distance `d` (the last sample at or before it).
fn coverage_at(c: &[(f64, f64)], d: f64) -> f64 {
    c.iter()
        .take_while(|p| p.0 <= d)
        .last()
        .map_or(0.0, |p| p.1)
}

/// Runs the figure with `runs` seeds (default [`DEFAULT_RUNS`]).
pub fn run(
    out: &Output,
    seed: u64,
    runs: Option<usize>,
    cancel: &Cancel,
) -> anyhow::Result<String> {
    let runs = runs.unwrap_or(DEFAULT_RUNS);
    let (rows, world_area) = compute(seed, runs, cancel)?;
    cancel.check()?;
    let mut csv = Vec::new();
    for r in &rows {
        let s = &r.scored;
        let e = &s.exploration;
        csv.push(format!(
            "{},{},{:.3},{:.1},{},{},{:.5},{:.5},{},{},{},{:.3},{:.5}",
            r.policy.name(),
            r.seed,
            e.distance_m(),
            e.steps.last().map_or(0.0, |st| st.timestamp),
            e.decisions.len(),
            serde_json::to_value(e.termination)?.as_str().unwrap_or("?"),
            100.0 * s.map.error_rate(),
            s.ate.translation_m.rms,
            e.loop_closing_paths(),
            e.loop_closures_detected(),
            s.true_revisits,
            e.coverage.last().map_or(0.0, |c| c.observed_m2),
            r.coverage.last().map_or(0.0, |c| c.1),
        ));
    }
    out.csv(
        "policy,seed,distance_m,time_s,decisions,termination,map_error_pct,ate_rms_m,loop_closing_paths,emmi_loop_closures,true_revisits,observed_m2,coverage",
        &csv,
    )?;

    // Mean coverage of each policy on a common distance axis, and every run.
    let max_d = rows
        .iter()
        .map(|r| r.scored.exploration.distance_m())
        .fold(0.0, f64::max);
    let grid: Vec<f64> = (0..=50).map(|i| max_d * i as f64 / 50.0).collect();
    let mut mean_series = Vec::new();
    let mut run_series = Vec::new();
    for (k, policy) in POLICIES.iter().enumerate() {
        let mine: Vec<&RunRow> = rows.iter().filter(|r| r.policy == *policy).collect();
        let points = grid
            .iter()
            .map(|&d| {
                let v: Vec<f64> = mine.iter().map(|r| coverage_at(&r.coverage, d)).collect();
                (d, 100.0 * MeanStd::of(&v).mean)
            })
            .collect();
        mean_series.push(Series {
            label: policy.name().to_string(),
            points,
            color: k,
            stroke: Stroke::Line,
        });
        for r in &mine {
            run_series.push(Series {
                label: if r.seed == seed {
                    policy.name().to_string()
                } else {
                    String::new()
                },
                points: r.coverage.iter().map(|&(d, c)| (d, 100.0 * c)).collect(),
                color: k,
                stroke: Stroke::Dashed,
            });
        }
    }
    let panels = [
        Panel {
            title: format!("coverage of branches, mean of {runs} seeds"),
            x_label: "distance travelled (m)".into(),
            y_label: "observed area (% of the world)".into(),
            log_x: false,
            log_y: false,
            series: mean_series,
            legend: Legend::LowerRight,
            markers: Vec::new(),
        },
        Panel {
            title: "coverage, every run".into(),
            x_label: "distance travelled (m)".into(),
            y_label: "observed area (% of the world)".into(),
            log_x: false,
            log_y: false,
            series: run_series,
            legend: Legend::LowerRight,
            markers: Vec::new(),
        },
    ];
    out.png(&line_charts(&panels, 2, (700, 500))?)?;

    let mut summary = format!(
        "exploration of branches ({world_area:.0} m² observable), {runs} seeds from {seed}, {PARTICLES} particles, mean ± std:\n\
         policy    distance (m)      map error (%)     ATE RMS (m)       loop paths   EMMI stops   coverage (%)\n"
    );
    for policy in POLICIES {
        let mine: Vec<&RunRow> = rows.iter().filter(|r| r.policy == policy).collect();
        let stat = |f: &dyn Fn(&RunRow) -> f64| {
            MeanStd::of(&mine.iter().map(|r| f(r)).collect::<Vec<_>>())
        };
        let d = stat(&|r| r.scored.exploration.distance_m());
        let m = stat(&|r| 100.0 * r.scored.map.error_rate());
        let a = stat(&|r| r.scored.ate.translation_m.rms);
        let l = stat(&|r| r.scored.exploration.loop_closing_paths() as f64);
        let e = stat(&|r| r.scored.exploration.loop_closures_detected() as f64);
        let c = stat(&|r| 100.0 * r.coverage.last().map_or(0.0, |c| c.1));
        summary.push_str(&format!(
            "{:9} {:6.1} ± {:5.1}   {:6.3} ± {:6.3}   {:6.3} ± {:6.3}   {:4.1} ± {:3.1}   {:4.1} ± {:3.1}   {:5.1} ± {:4.1}\n",
            policy.name(),
            d.mean,
            d.std,
            m.mean,
            m.std,
            a.mean,
            a.std,
            l.mean,
            l.std,
            e.mean,
            e.std,
            c.mean,
            c.std
        ));
    }
    Ok(summary)
}

//! `emslam figure exploration`: the three policies of `emslam explore` (EMI, joint
//! entropy, nearest frontier) over several seeds of the `branches` world, each run
//! to completion (no reachable frontier left) or to the budget: distance
//! travelled, map error against the world, trajectory error, loop closures, and
//! coverage against distance — the quantitative side of the paper's section 6.2.
//!
//! Coverage is the share of the cells a perfect map of the world observes
//! ([`crate::mapscore::ObservableCells`]) that the most likely map has observed,
//! at every decision and at the end.

use anyhow::Context;
use emslam_core::cancel::Cancel;

use emslam_core::evaluation::MeanStd;
use emslam_explore::{ExploreConfig, Policy};

use super::Output;
use crate::Progress;
use crate::explore::{Scored, filter_config, run_scored_observing, setup};
use crate::mapscore::{ObservableCells, WorldTruth, rasterise_world};
use crate::plural;
use crate::simulation::{load_scenario, world_and_start};
use emslam_io::plot::{Panel, Series, Stroke, line_charts};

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
    /// Coverage over distance: (metres, fraction of the observable cells), at
    /// every decision and at the end.
    pub coverage: Vec<(f64, f64)>,
}

/// Runs every policy for `runs` seeds from `first_seed`, reporting each finished
/// run through `progress`; `cancel` stops it at the next scan (an error).
pub fn compute(
    first_seed: u64,
    runs: usize,
    cancel: &Cancel,
    progress: Progress<'_>,
) -> anyhow::Result<(Vec<RunRow>, f64)> {
    anyhow::ensure!(
        (1..=1000).contains(&runs),
        "runs must be in 1..=1000, got {runs}"
    );
    let config = ExploreConfig::default();
    let mut rows = Vec::new();
    let mut observable: Option<ObservableCells> = None;
    for k in 0..runs as u64 {
        let seed = first_seed + k;
        let mut scenario = load_scenario("branches")?;
        scenario.seed = seed;
        let (world, start) = world_and_start(&scenario)?;
        let cells = match &observable {
            Some(c) => c,
            None => {
                let truth = WorldTruth::new(&world, [start.x, start.y], RESOLUTION)?;
                observable.insert(ObservableCells::of(&rasterise_world(&truth, RESOLUTION)?))
            }
        };
        for policy in POLICIES {
            cancel.check()?;
            let filter = filter_config(PARTICLES, RESOLUTION, seed)?;
            // The coverage at each decision (the exploration samples its distance
            // there too), then at the end.
            let mut seen = Vec::new();
            let scored = run_scored_observing(
                setup(&world, start, &scenario, filter, &config, policy, seed),
                None,
                cancel,
                &mut |_, f| seen.push(f.best().map_or(0.0, |b| cells.fraction_observed(&b.grid))),
            )
            .with_context(|| format!("{} policy, seed {seed}", policy.name()))?;
            if let Some(b) = scored.exploration.session.filter().best() {
                seen.push(cells.fraction_observed(&b.grid));
            }
            let coverage = scored
                .exploration
                .coverage
                .iter()
                .zip(&seen)
                .map(|(c, &f)| (c.distance_m, f))
                .collect();
            progress(&format!(
                "exploration: {} seed {seed}: {:.0} m, map error {:.3} %, ATE {:.3} m, {:.0} s",
                policy.name(),
                scored.exploration.distance_m(),
                100.0 * scored.map.error_rate(),
                scored.ate.translation_m.rms,
                scored.wall_s
            ));
            rows.push(RunRow {
                policy,
                seed,
                scored,
                coverage,
            });
        }
    }
    Ok((rows, observable.map_or(0.0, |c| c.area_m2())))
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
    progress: Progress<'_>,
) -> anyhow::Result<String> {
    let runs = runs.unwrap_or(DEFAULT_RUNS);
    let (rows, world_area) = compute(seed, runs, cancel, progress)?;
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
            label: format!("{} policy", policy.name()),
            points,
            color: k,
            stroke: Stroke::Line,
        });
        // One legend entry per policy, however many runs.
        for (i, r) in mine.iter().enumerate() {
            run_series.push(Series {
                label: if i == 0 {
                    format!(
                        "{} policy ({} {})",
                        policy.name(),
                        mine.len(),
                        plural(mine.len(), "run", "runs")
                    )
                } else {
                    String::new()
                },
                points: r.coverage.iter().map(|&(d, c)| (d, 100.0 * c)).collect(),
                color: k,
                stroke: Stroke::Thin,
            });
        }
    }
    let panels = [
        Panel {
            title: format!(
                "Coverage of branches, mean of {runs} {}",
                plural(runs, "seed", "seeds")
            ),
            x_label: "distance travelled (m)".into(),
            y_label: "coverage (% of the observable cells)".into(),
            y_range: Some((0.0, 104.0)),
            series: mean_series,
            ..Panel::default()
        },
        Panel {
            title: format!("Coverage, each of the {} runs", rows.len()),
            x_label: "distance travelled (m)".into(),
            y_label: "coverage (% of the observable cells)".into(),
            y_range: Some((0.0, 104.0)),
            series: run_series,
            ..Panel::default()
        },
    ];
    out.png(&line_charts(&panels, 2, (700, 500))?)?;

    let mut summary = format!(
        "exploration of branches ({world_area:.0} m² observable), {runs} {} from {seed}, {PARTICLES} particles, mean ± std:\n\
         policy    distance (m)      map error (%)     ATE RMS (m)       loop paths   EMMI stops   coverage (%)\n",
        plural(runs, "seed", "seeds")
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

//! Repeated realizations of the filter with every measure at every update: the
//! data behind `figure loop` (Fig. 8) and `figure detection`.
//!
//! On the simulator each realization is an independent draw of the whole
//! experiment: the `loop` world driven for its laps with the realization's seed for
//! the odometry and laser noise *and* for the filter. The true path is the same in
//! every realization (the robot follows the same route), so the true loop closures
//! sit at the same distance travelled in all of them, and the realizations can be
//! averaged at equal distance. On a real log (`--log`) the data are fixed and only
//! the filter's seed changes, as in the paper's 20 realizations of its campus loop;
//! revisits come from the relations file when one is given.
//!
//! Every realization is a pure function of its seed, and they run in parallel
//! (rayon) with their results collected in seed order, so the outputs do not depend
//! on the number of threads.

use emslam_core::cancel::Cancel;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;

use emslam_core::evaluation::Alignment;
use emslam_core::grid::CellRect;
use emslam_core::grid::tiles::CellIndex;
use emslam_core::{LaserScan, Pose2};
use emslam_io::carmen::{ReadOptions, read_log};
use emslam_io::mapimage::{self, MapImage};
use emslam_io::relations::read_relations;
use emslam_io::trajectory::Stamped;
use emslam_sim::{Scenario, simulate_in};
use emslam_slam::uncertainty::{
    JointMapRegion, StepMeasures, UncertaintyConfig, measure, measure_with_map,
};
use emslam_slam::{MappingSession, RbpfConfig};

use crate::Progress;
use crate::evaluation::ate;
use crate::outputs::MARGIN_CELLS;
use crate::simulation::{truth_of, world_and_start};

/// A true revisit is a return within this distance of a place left at least
/// [`REVISIT_SEPARATION_M`] of travel earlier (the sim's ground truth).
pub const REVISIT_RADIUS_M: f64 = 1.5;
/// See [`REVISIT_RADIUS_M`].
pub const REVISIT_SEPARATION_M: f64 = 50.0;
/// On a real log, a relation between scans at least this far apart in time marks
/// the later scan as a revisit.
pub const RELATION_REVISIT_GAP_S: f64 = 120.0;
/// Revisit relations closer than this in time belong to one return.
pub const RELATION_EVENT_GAP_S: f64 = 30.0;

/// What to run.
#[derive(Clone, Debug)]
pub struct EnsembleSpec {
    /// Realizations.
    pub runs: usize,
    /// Seed of the first realization; realization `r` uses `seed + r`.
    pub seed: u64,
    /// The filter's configuration; its seed is replaced by each realization's.
    pub filter: RbpfConfig,
    /// Laps of the `loop` world (simulator only).
    pub laps: u32,
    /// Cap on simulated time, seconds (simulator only; for quick checks).
    pub duration_s: Option<f64>,
    /// Keep four EM snapshots of the first realization.
    pub snapshots: bool,
    /// Also measure the local EMMI ([`local_emmi`]) at every update.
    pub local_emmi: bool,
    /// Stops every realization at its next scan.
    pub cancel: Cancel,
}

/// One measured filter update.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Filter update index.
    pub update: usize,
    /// Scan index in the run.
    pub scan: usize,
    /// Distance travelled up to this scan, metres (true path on the simulator,
    /// odometry path on a log).
    pub distance_m: f64,
    /// Timestamp of the scan, seconds.
    pub timestamp: f64,
    /// Every measure after the update.
    pub measures: StepMeasures,
    /// N_eff after weighting, before any resampling.
    pub n_eff_before_resampling: f64,
    /// Whether the update resampled.
    pub resampled: bool,
    /// EMMI of the expected map near the robot ([`local_emmi`]); NaN unless asked for.
    pub local_emmi: f64,
}

/// Half the side of the square of [`local_emmi`], metres.
pub const LOCAL_M: f64 = 15.0;

/// EMMI of the expected map over the tiles within [`LOCAL_M`] (a square) of the
/// particles' weighted mean position: the mean information where a closure
/// happens, which one closure moves as much in a large map as in a small one,
/// unlike the EMMI of the whole map. Not one of the paper's measures; the
/// detection figure compares it with them.
pub fn local_emmi(filter: &emslam_slam::Rbpf) -> f64 {
    let w = filter.weights();
    let (mut x, mut y) = (0.0, 0.0);
    for (p, wi) in filter.particles().iter().zip(&w) {
        x += wi * p.world_from_robot.x;
        y += wi * p.world_from_robot.y;
    }
    let g = &filter.particles()[0].grid;
    let (min, _) = g.cell_from_world([x - LOCAL_M, y - LOCAL_M]).split();
    let (max, _) = g.cell_from_world([x + LOCAL_M, y + LOCAL_M]).split();
    let crops: Vec<emslam_core::OccupancyGrid> = filter
        .particles()
        .iter()
        .map(|p| p.grid.crop(min, max))
        .collect();
    let refs: Vec<&emslam_core::OccupancyGrid> = crops.iter().collect();
    emslam_core::expected::expected_map_summary(&refs, &w)
        .map_or(f64::NAN, |s| s.information.mean_information)
}

/// An EM picture at one moment of the first realization.
pub struct Snapshot {
    /// What moment it is ("before the closure", …).
    pub label: String,
    /// Distance travelled, metres.
    pub distance_m: f64,
    /// The expected map as a grey image.
    pub image: MapImage,
}

/// One realization's trace.
pub struct Realization {
    /// Its seed.
    pub seed: u64,
    /// One per filter update.
    pub samples: Vec<Sample>,
    /// RMS absolute trajectory error after rigid alignment, metres (simulator only).
    pub ate_rms_m: Option<f64>,
    /// Snapshots (first realization, when asked for).
    pub snapshots: Vec<Snapshot>,
    /// Wall time of the realization, seconds.
    pub seconds: f64,
}

/// All realizations and the truth they are judged against.
pub struct Ensemble {
    /// In seed order.
    pub realizations: Vec<Realization>,
    /// Distance travelled at each true loop closure (revisit), metres.
    pub closures_m: Vec<f64>,
    /// Distance of the whole run, metres (the shortest realization's on a log).
    pub total_m: f64,
    /// What the data are ("2 laps of the `loop` world", a log's name).
    pub source: String,
}

/// The inputs of one run, scan by scan.
struct Input {
    timestamp: f64,
    distance_m: f64,
    odom_from_robot: Pose2,
    robot_from_laser: Pose2,
    scan: LaserScan,
}

/// The distance travelled at each true loop closure of a simulated run, metres:
/// each return within [`REVISIT_RADIUS_M`] of a place left at least
/// [`REVISIT_SEPARATION_M`] of travel earlier.
pub fn true_closures_m(run: &emslam_sim::SimulatedRun) -> Vec<f64> {
    let closures = run.loop_closures(REVISIT_SEPARATION_M, REVISIT_RADIUS_M);
    closures
        .events
        .iter()
        .map(|e| closures.distance_travelled_m[e.step])
        .collect()
}

/// The joint entropy's map term over one fixed region, the world's bounding box
/// (the map frame is the world frame: simulated odometry starts at the true pose),
/// so that it changes with what the particles observe, not with the tiles they
/// allocate.
pub fn world_region(world: &emslam_sim::World, resolution: f64) -> JointMapRegion {
    let b = world.bounds();
    let cell = |v: f64| (v / resolution).floor() as i32;
    JointMapRegion::Rect(CellRect {
        min: CellIndex {
            x: cell(b.min[0]),
            y: cell(b.min[1]),
        },
        max: CellIndex {
            x: cell(b.max[0]),
            y: cell(b.max[1]),
        },
    })
}

/// Runs the ensemble on the simulated `loop` world.
/// Reports one line per finished realization through `progress`.
pub fn simulated(spec: &EnsembleSpec, progress: Progress<'_>) -> anyhow::Result<Ensemble> {
    anyhow::ensure!(spec.runs >= 1, "--runs must be at least 1");
    let mut base = Scenario::builtin("loop").context("the built-in loop scenario")?;
    base.path.laps = spec.laps;
    if let Some(d) = spec.duration_s {
        base.duration_s = d;
    }
    base.validate().context("invalid parameters")?;
    let (world, _) = world_and_start(&base)?;
    // The true path does not depend on the seed: the closures are the same for all.
    let truth_run = simulate_in(&base, &world).context("the simulation failed")?;
    let closures_m = true_closures_m(&truth_run);
    let total_m = truth_run
        .distance_travelled()
        .last()
        .copied()
        .unwrap_or(0.0);
    let region = world_region(&world, spec.filter.grid.resolution);
    let realizations = (0..spec.runs)
        .into_par_iter()
        .map(|r| {
            let seed = spec.seed + r as u64;
            let mut scenario = base.clone();
            scenario.seed = seed;
            let sim = simulate_in(&scenario, &world).context("the simulation failed")?;
            let distances = sim.distance_travelled();
            let inputs: Vec<Input> = sim
                .steps
                .iter()
                .zip(&distances)
                .map(|(s, &d)| Input {
                    timestamp: s.timestamp,
                    distance_m: d,
                    odom_from_robot: s.odom_from_robot,
                    robot_from_laser: s.robot_from_laser,
                    scan: s.scan.clone(),
                })
                .collect();
            let truth = truth_of(&sim);
            let moments =
                (spec.snapshots && r == 0).then(|| snapshot_moments(&closures_m, total_m));
            realize(
                seed,
                spec,
                &inputs,
                Some(&truth),
                moments.as_deref(),
                region,
                progress,
            )
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Ensemble {
        realizations,
        closures_m,
        total_m,
        source: format!("{} laps of the `loop` world", spec.laps),
    })
}

/// Runs the ensemble on a CARMEN log; revisits from `relations` when given.
/// Reports one line per finished realization through `progress`.
pub fn on_log(
    spec: &EnsembleSpec,
    log: &Path,
    relations: Option<&Path>,
    progress: Progress<'_>,
) -> anyhow::Result<Ensemble> {
    anyhow::ensure!(spec.runs >= 1, "--runs must be at least 1");
    let data = read_log(
        log,
        &ReadOptions {
            keep_file_order: true,
            ..ReadOptions::default()
        },
    )?;
    anyhow::ensure!(!data.lasers.is_empty(), "{}: no laser scans", log.display());
    let mut travelled = 0.0;
    let mut previous: Option<Pose2> = None;
    let inputs: Vec<Input> = data
        .lasers
        .iter()
        .map(|l| {
            if let Some(p) = previous {
                travelled += p.between(&l.odom_from_robot).translation_norm();
            }
            previous = Some(l.odom_from_robot);
            Input {
                timestamp: l.timestamp,
                distance_m: travelled,
                odom_from_robot: l.odom_from_robot,
                robot_from_laser: l.robot_from_laser,
                scan: l.scan.clone(),
            }
        })
        .collect();
    let closures_m = match relations {
        Some(path) => {
            let rel = read_relations(path)?;
            let times = revisit_events(rel.iter().map(|r| (r.t1, r.t2)));
            times
                .into_iter()
                .map(|t| distance_at_time(&inputs, t))
                .collect()
        }
        None => Vec::new(),
    };
    let total_m = travelled;
    let realizations = (0..spec.runs)
        .into_par_iter()
        .map(|r| {
            let moments =
                (spec.snapshots && r == 0).then(|| snapshot_moments(&closures_m, total_m));
            realize(
                spec.seed + r as u64,
                spec,
                &inputs,
                None,
                moments.as_deref(),
                JointMapRegion::AllocatedTiles,
                progress,
            )
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Ensemble {
        realizations,
        closures_m,
        total_m,
        source: log.file_name().map_or_else(
            || log.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
    })
}

/// The times at which the robot returns to places it left long before: the later
/// time of each relation spanning at least [`RELATION_REVISIT_GAP_S`], grouped into
/// returns (gaps under [`RELATION_EVENT_GAP_S`]) reported at their first time.
pub fn revisit_events(relations: impl Iterator<Item = (f64, f64)>) -> Vec<f64> {
    let mut later: Vec<f64> = relations
        .filter(|(a, b)| (b - a).abs() >= RELATION_REVISIT_GAP_S)
        .map(|(a, b)| a.max(b))
        .collect();
    later.sort_by(f64::total_cmp);
    let mut events: Vec<f64> = Vec::new();
    let mut last: Option<f64> = None;
    for t in later {
        if last.is_none_or(|l| t - l > RELATION_EVENT_GAP_S) {
            events.push(t);
        }
        last = Some(t);
    }
    events
}

fn distance_at_time(inputs: &[Input], t: f64) -> f64 {
    let i = inputs.partition_point(|x| x.timestamp < t);
    inputs[i.min(inputs.len() - 1)].distance_m
}

/// Where the four EM snapshots of Fig. 8 (a)–(d) are taken: half-way to the first
/// closure, just before it, after it, and at the end (quarters of the run when no
/// closure is known).
fn snapshot_moments(closures_m: &[f64], total_m: f64) -> Vec<(String, f64)> {
    match closures_m.first() {
        Some(&c) => vec![
            ("half-way to the closure".to_string(), 0.5 * c),
            ("just before the closure".to_string(), (c - 5.0).max(0.0)),
            ("after the closure".to_string(), (c + 15.0).min(total_m)),
            ("end".to_string(), total_m),
        ],
        None => (1..=4)
            .map(|k| (format!("{k}/4 of the run"), total_m * k as f64 / 4.0))
            .collect(),
    }
}

/// One realization: the filter over `inputs` with measures at every update.
fn realize(
    seed: u64,
    spec: &EnsembleSpec,
    inputs: &[Input],
    truth: Option<&[Stamped]>,
    moments: Option<&[(String, f64)]>,
    joint_map_region: JointMapRegion,
    progress: Progress<'_>,
) -> anyhow::Result<Realization> {
    let started = Instant::now();
    let (with_local, cancel) = (spec.local_emmi, &spec.cancel);
    let config = RbpfConfig {
        seed,
        ..spec.filter.clone()
    };
    config.validate().context("invalid parameters")?;
    let measures_config = UncertaintyConfig {
        joint_map_region,
        ..UncertaintyConfig::default()
    };
    let mut session = MappingSession::new(config)?;
    let mut samples = Vec::new();
    let mut snapshots = Vec::new();
    let mut next_moment = 0;
    for (scan, input) in inputs.iter().enumerate() {
        cancel.check()?;
        let report = session.process(input.odom_from_robot, input.robot_from_laser, &input.scan);
        let Some(update) = report.update else {
            continue;
        };
        let filter = session.filter();
        let due = moments
            .and_then(|m| m.get(next_moment))
            .is_some_and(|(_, d)| input.distance_m >= *d);
        let measures = if due {
            let (m, em) = measure_with_map(filter, &measures_config)
                .with_context(|| format!("cannot measure the particles at update {update}"))?;
            let (label, _) = &moments.expect("due")[next_moment];
            if let Some(image) = mapimage::image_from_expected_map(&em, MARGIN_CELLS) {
                snapshots.push(Snapshot {
                    label: label.clone(),
                    distance_m: input.distance_m,
                    image,
                });
            }
            next_moment += 1;
            m
        } else {
            measure(filter, &measures_config)
                .with_context(|| format!("cannot measure the particles at update {update}"))?
        };
        samples.push(Sample {
            update,
            scan,
            distance_m: input.distance_m,
            timestamp: input.timestamp,
            measures,
            n_eff_before_resampling: report.n_eff,
            resampled: report.resampled,
            local_emmi: if with_local {
                local_emmi(filter)
            } else {
                f64::NAN
            },
        });
    }
    // Moments past the last update (the end of the run) are taken on the final set.
    if let Some(moments) = moments {
        let filter = session.filter();
        for (label, _) in &moments[next_moment.min(moments.len())..] {
            let (_, em) = measure_with_map(filter, &measures_config)
                .context("cannot measure the final particles")?;
            if let Some(image) = mapimage::image_from_expected_map(&em, MARGIN_CELLS) {
                snapshots.push(Snapshot {
                    label: label.clone(),
                    distance_m: inputs.last().map_or(0.0, |i| i.distance_m),
                    image,
                });
            }
        }
    }
    let ate_rms_m = match truth {
        Some(truth) => {
            let estimate: Vec<Stamped> = inputs
                .iter()
                .zip(session.corrected_trajectory())
                .map(|(i, pose)| Stamped {
                    timestamp: i.timestamp,
                    pose,
                })
                .collect();
            Some(
                ate(&estimate, truth, Alignment::BestRigid)?
                    .translation_m
                    .rms,
            )
        }
        None => None,
    };
    let seconds = started.elapsed().as_secs_f64();
    progress(&format!(
        "realization seed {seed}: {} updates in {seconds:.1} s",
        samples.len()
    ));
    Ok(Realization {
        seed,
        samples,
        ate_rms_m,
        snapshots,
        seconds,
    })
}

impl Realization {
    /// The last sample at or before each distance of `grid` (the first sample
    /// before the run's first update).
    pub fn at_distances(&self, grid: &[f64]) -> Vec<&Sample> {
        let mut out = Vec::with_capacity(grid.len());
        let mut i = 0;
        for &d in grid {
            while i + 1 < self.samples.len() && self.samples[i + 1].distance_m <= d {
                i += 1;
            }
            out.push(&self.samples[i]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn revisits_group_long_relations_into_returns() {
        let rel = [
            (0.0, 10.0),    // short: local
            (5.0, 400.0),   // revisit at 400
            (6.0, 410.0),   // same return
            (20.0, 460.0),  // 50 s later: a new return
            (300.0, 350.0), // short
            (900.0, 100.0), // order of t1, t2 does not matter: revisit at 900
        ];
        assert_eq!(revisit_events(rel.into_iter()), vec![400.0, 460.0, 900.0]);
    }
}

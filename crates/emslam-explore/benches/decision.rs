//! Benchmark of one exploration decision: 30 particles, about 20 candidates.
//!
//! The situation is the Fig. 9 one: the `branches` loop driven once (125 s of
//! simulated time, back in the south corridor near the start), mapped with 30
//! particles at 0.1 m; then one decision (targets, planning, a prediction per
//! candidate, both gains) is timed several times with different prediction seeds.
//! Prints the median, fastest and slowest wall time and the candidate count.
//!
//! `CARGO_TARGET_DIR=/work/target-explore cargo bench -p emslam-explore`

use std::time::Instant;

use emslam_explore::config::{ExploreConfig, Policy};
use emslam_explore::decide::{DecisionContext, decide};
use emslam_sim::{Scenario, simulate};
use emslam_slam::{MappingSession, RbpfConfig};

const PARTICLES: usize = 30;
const REPEAT: usize = 7;

fn main() {
    let mut scenario = Scenario::builtin("branches").expect("built-in scenario");
    scenario.duration_s = 125.0;
    let run = simulate(&scenario).expect("the scenario runs");
    let mut filter = RbpfConfig {
        particles: PARTICLES,
        ..RbpfConfig::default()
    };
    filter.grid.resolution = 0.1;
    let mut session = MappingSession::new(filter).expect("valid configuration");
    let t0 = Instant::now();
    for s in &run.steps {
        session.process(s.odom_from_robot, s.robot_from_laser, &s.scan);
    }
    println!(
        "setup: {} scans mapped in {:.1} s, {} threads",
        run.steps.len(),
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    let last = run.steps.last().expect("scans");
    let mut config = ExploreConfig::default();
    // Room for twenty candidates: up to 14 frontiers and 8 loop-closing targets
    // (the situation offers 19 in all; the count is printed).
    config.targets.max_frontiers = 14;
    config.targets.max_loop_targets = 8;
    let mut times = Vec::with_capacity(REPEAT);
    let mut candidates = 0;
    for k in 0..REPEAT {
        let ctx = DecisionContext {
            config: &config,
            laser: &scenario.laser,
            policy: Policy::Emi,
            seed: 1,
            visited: &[],
            keep_maps: 0,
        };
        let t = Instant::now();
        let d = decide(
            session.filter(),
            last.odom_from_robot,
            last.robot_from_laser,
            k,
            &ctx,
        )
        .expect("a decision");
        times.push(t.elapsed().as_secs_f64());
        candidates = d.candidates.len();
        std::hint::black_box(d);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "decision, {PARTICLES} particles, {candidates} candidates, {} predicted scans max each: median {:.3} s (min {:.3}, max {:.3}) over {REPEAT}",
        config.prediction.max_scans,
        times[REPEAT / 2],
        times[0],
        times[REPEAT - 1]
    );
}

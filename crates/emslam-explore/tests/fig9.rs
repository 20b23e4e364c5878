use emslam_explore::config::{ExploreConfig, Policy};
use emslam_explore::decide::{Decision, DecisionContext, decide};
use emslam_explore::targets::TargetKind;
use emslam_sim::{Scenario, simulate};
use emslam_slam::{MappingSession, RbpfConfig};

fn filter_config(particles: usize, seed: u64) -> RbpfConfig {
    let mut c = RbpfConfig {
        particles,
        seed,
        ..RbpfConfig::default()
    };
    c.grid.resolution = 0.1;
    c
}

/// Drives the `branches` loop for `duration_s` and decides once.
fn decision_after(duration_s: f64, seed: u64, odometry_scale: f64) -> Decision {
    let mut sc = Scenario::builtin("branches").unwrap();
    sc.duration_s = duration_s;
    sc.seed = seed;
    sc.odometry.srr *= odometry_scale;
    sc.odometry.srt *= odometry_scale;
    sc.odometry.str *= odometry_scale;
    sc.odometry.stt *= odometry_scale;
    if let Some(r) = std::env::var("FIG9_RANGE")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
    {
        sc.laser.max_range = r;
        sc.laser.no_return_value = r;
    }
    let run = simulate(&sc).unwrap();
    let mut session = MappingSession::new(filter_config(30, seed)).unwrap();
    for s in &run.steps {
        session.process(s.odom_from_robot, s.robot_from_laser, &s.scan);
    }
    let last = run.steps.last().unwrap();
    println!("true pose at the end {:?}", last.world_from_robot);
    let mut config = ExploreConfig::default();
    if let Some(r) = std::env::var("FIG9_REPS").ok().and_then(|v| v.parse().ok()) {
        config.prediction.repetitions = r;
    }
    let t0 = std::time::Instant::now();
    let ctx = DecisionContext {
        config: &config,
        laser: &sc.laser,
        policy: Policy::Emi,
        seed,
        visited: &[],
        keep_maps: 0,
    };
    let d = decide(
        session.filter(),
        last.odom_from_robot,
        last.robot_from_laser,
        0,
        &ctx,
    )
    .unwrap();
    println!(
        "decision: {:.2} s, {} candidates",
        t0.elapsed().as_secs_f64(),
        d.candidates.len()
    );
    let b = d.before.unwrap();
    println!(
        "before: EMI {:.0} bits, EMMI {:.4}, joint {:.0} nats, area {:.3} m², n_eff {:.1}",
        b.emi_bits, b.emmi, b.joint_entropy_nats, b.particle_area_m2, b.n_eff
    );
    for (i, e) in d.candidates.iter().enumerate() {
        println!(
            "#{i:2} {:8} ({:6.1},{:6.1}) len {:5.1}  emi {:8.1} joint {:8.1}  u_emi {:8.1} u_joint {:8.1}",
            e.candidate.kind.name(),
            e.candidate.target[0],
            e.candidate.target[1],
            e.candidate.path.length_m,
            e.emi_gain_bits,
            e.joint_gain_bits,
            e.emi_utility,
            e.joint_utility
        );
    }
    d
}

#[test]
fn after_one_lap_emi_closes_the_loop_and_the_joint_entropy_explores() {
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let d = decision_after(
        env("FIG9_T", 115.0),
        env("FIG9_SEED", 1.0) as u64,
        env("FIG9_SCALE", 1.0),
    );
    let emi_first = &d.candidates[d.ranking(true)[0]].candidate;
    let joint_first = &d.candidates[d.ranking(false)[0]].candidate;
    assert_eq!(emi_first.kind, TargetKind::LoopClosing);
    assert_eq!(joint_first.kind, TargetKind::Frontier);
}

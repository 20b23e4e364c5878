//! The third decision of the paper's Fig. 9: after one lap of a loop with high pose
//! uncertainty, the EMI ranks a loop-closing target first, while the joint entropy
//! ranks a target in unknown space first.
//!
//! The situation: the `branches` loop driven once, counter-clockwise from the south
//! corridor, for 125 s of simulated time (the robot is back in the south corridor,
//! 4 m short of its start, and sees the start area), by a robot with a 10 m laser
//! and odometry six times noisier than the built-in scenario's, mapped with 30
//! particles at 0.1 m and no laser odometry (as the paper's filter); then one
//! decision with two predictions per candidate.

use emslam_explore::config::{ExploreConfig, Policy};
use emslam_explore::decide::{Decision, DecisionContext, decide};
use emslam_explore::targets::TargetKind;
use emslam_sim::{Scenario, simulate};
use emslam_slam::{MappingSession, RbpfConfig};

/// Drives the `branches` loop for `duration_s` (laser range `range_m`, odometry
/// noise scaled by `odometry_scale`) and decides once.
fn decision_after(duration_s: f64, seed: u64, odometry_scale: f64, range_m: f64) -> Decision {
    let mut sc = Scenario::builtin("branches").unwrap();
    sc.duration_s = duration_s;
    sc.seed = seed;
    sc.odometry.srr *= odometry_scale;
    sc.odometry.srt *= odometry_scale;
    sc.odometry.str *= odometry_scale;
    sc.odometry.stt *= odometry_scale;
    sc.laser.max_range = range_m;
    sc.laser.no_return_value = range_m;
    let run = simulate(&sc).unwrap();
    let mut filter = RbpfConfig {
        particles: 30,
        seed,
        ..RbpfConfig::default()
    };
    filter.grid.resolution = 0.1;
    // The paper's filter moves by odometry between updates. Laser odometry
    // measures the motion well enough that the lap ends with 0.03 m² of particle
    // area and nothing left to close, which is not the situation of Fig. 9.
    filter.laser_odometry.enabled = false;
    let mut session = MappingSession::new(filter).unwrap();
    for s in &run.steps {
        session.process(s.odom_from_robot, s.robot_from_laser, &s.scan);
    }
    let last = run.steps.last().unwrap();
    let mut config = ExploreConfig::default();
    config.prediction.repetitions = 2;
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
    // The whole table, for whoever has to look at a failure.
    let b = d.before.unwrap();
    println!(
        "true pose {:?}; before: EMI {:.0} bits, EMMI {:.4}, particle area {:.3} m², N_eff {:.1}",
        last.world_from_robot, b.emi_bits, b.emmi, b.particle_area_m2, b.n_eff
    );
    for (i, e) in d.candidates.iter().enumerate() {
        println!(
            "#{i:2} {:8} ({:6.1}, {:6.1}) {:5.1} m  EMI gain {:7.1}  joint gain {:7.1}  utilities {:7.1} {:7.1}  N_eff after {:4.1}",
            e.candidate.kind.name(),
            e.candidate.target[0],
            e.candidate.target[1],
            e.candidate.path.length_m,
            e.emi_gain_bits,
            e.joint_gain_bits,
            e.emi_utility,
            e.joint_utility,
            e.n_eff_after
        );
    }
    d
}

#[test]
fn after_one_lap_emi_closes_the_loop_and_the_joint_entropy_explores() {
    let d = decision_after(125.0, 1, 6.0, 10.0);
    let before = d.before.unwrap();
    // High pose uncertainty: a cloud of decimetres, a visibly blurred EM.
    assert!(before.particle_area_m2 > 0.1, "{before:?}");
    assert!(before.emmi < 0.75, "{before:?}");
    let kinds = |k| {
        d.candidates
            .iter()
            .filter(|c| c.candidate.kind == k)
            .count()
    };
    assert!(kinds(TargetKind::LoopClosing) >= 3 && kinds(TargetKind::Frontier) >= 8);

    let emi_first = &d.candidates[d.ranking(true)[0]];
    let joint_first = &d.candidates[d.ranking(false)[0]];
    assert_eq!(emi_first.candidate.kind, TargetKind::LoopClosing);
    assert_eq!(joint_first.candidate.kind, TargetKind::Frontier);
    // The predicted scans of the way back concentrate the weights: the particles
    // whose maps of the old places disagree lose them (16.2 -> 7.9 here, against
    // 15.6 on the way to the frontier; the particles now differ only where the
    // scans are blind, so fewer of them are far off than with the GMapping
    // proposal, which fell below a quarter).
    assert!(
        emi_first.n_eff_after < 0.6 * before.n_eff
            && emi_first.n_eff_after < joint_first.n_eff_after,
        "N_eff {} before, {} after the loop path, {} after the frontier path",
        before.n_eff,
        emi_first.n_eff_after,
        joint_first.n_eff_after
    );
    // The joint entropy barely tells closing the loop from staying put: its gain
    // for the EMI's choice is a fraction of the EMI's.
    assert!(
        emi_first.joint_gain_bits < 0.5 * emi_first.emi_gain_bits,
        "{} vs {}",
        emi_first.joint_gain_bits,
        emi_first.emi_gain_bits
    );
}

//! Decisions: the same whatever the thread count; candidates have collision-free
//! paths on the map they were planned on.

use emslam_explore::config::{ExploreConfig, Policy};
use emslam_explore::decide::{Decision, DecisionContext, decide};
use emslam_explore::planner::PlanningGrid;
use emslam_sim::{Scenario, simulate};
use emslam_slam::{MappingSession, RbpfConfig};

fn situation(duration_s: f64) -> (MappingSession, emslam_sim::SimStep, Scenario) {
    let mut sc = Scenario::builtin("branches").unwrap();
    sc.duration_s = duration_s;
    let run = simulate(&sc).unwrap();
    let mut filter = RbpfConfig {
        particles: 8,
        ..RbpfConfig::default()
    };
    filter.grid.resolution = 0.1;
    let mut session = MappingSession::new(filter).unwrap();
    for s in &run.steps {
        session.process(s.odom_from_robot, s.robot_from_laser, &s.scan);
    }
    let last = run.steps.last().unwrap().clone();
    (session, last, sc)
}

fn decide_on(threads: usize, policy: Policy) -> Decision {
    let (session, last, sc) = situation(40.0);
    let config = ExploreConfig::default();
    let ctx = DecisionContext {
        config: &config,
        laser: &sc.laser,
        policy,
        seed: 7,
        visited: &[],
        keep_maps: 0,
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            decide(
                session.filter(),
                last.odom_from_robot,
                last.robot_from_laser,
                3,
                &ctx,
            )
            .unwrap()
        })
}

#[test]
fn a_decision_does_not_depend_on_the_thread_count() {
    let (a, b) = (decide_on(1, Policy::Emi), decide_on(2, Policy::Emi));
    assert!(a.candidates.len() >= 3, "{}", a.candidates.len());
    assert_eq!(a.chosen, b.chosen);
    for (x, y) in a.candidates.iter().zip(&b.candidates) {
        assert_eq!(x.candidate, y.candidate);
        assert_eq!(x.emi_gain_bits.to_bits(), y.emi_gain_bits.to_bits());
        assert_eq!(x.joint_gain_bits.to_bits(), y.joint_gain_bits.to_bits());
    }
}

#[test]
fn paths_stay_on_traversable_cells_and_utilities_rank_the_choice() {
    let (session, last, sc) = situation(40.0);
    let config = ExploreConfig::default();
    for policy in [Policy::Emi, Policy::Joint, Policy::Frontier] {
        let ctx = DecisionContext {
            config: &config,
            laser: &sc.laser,
            policy,
            seed: 1,
            visited: &[],
            keep_maps: 1,
        };
        let d = decide(
            session.filter(),
            last.odom_from_robot,
            last.robot_from_laser,
            0,
            &ctx,
        )
        .unwrap();
        let grid =
            PlanningGrid::new(&session.filter().best().unwrap().grid, &config.planner).unwrap();
        for e in &d.candidates {
            let pts = &e.candidate.path.points;
            // Every leg after the first (which leaves the robot's own cell) runs
            // over traversable cells only.
            for w in pts.windows(2).skip(1) {
                assert!(
                    grid.line_is_clear(grid.cell_of(w[0]), grid.cell_of(w[1])),
                    "{policy:?}: {w:?}"
                );
            }
            let len: f64 = pts
                .windows(2)
                .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
                .sum();
            assert!((len - e.candidate.path.length_m).abs() < 1e-9);
        }
        let chosen = d.chosen.unwrap();
        if policy == Policy::Frontier {
            // The nearest frontier, no predictions.
            let shortest = d
                .candidates
                .iter()
                .map(|c| c.candidate.path.length_m)
                .fold(f64::INFINITY, f64::min);
            assert_eq!(d.candidates[chosen].candidate.path.length_m, shortest);
            assert!(d.candidates.iter().all(|c| c.emi_gain_bits.is_nan()));
        } else {
            let first = d.ranking(policy == Policy::Emi)[0];
            assert_eq!(chosen, first, "{policy:?}");
            assert!(d.candidates.iter().all(|c| c.emi_gain_bits.is_finite()));
            // Predicted maps are kept for the best of each ranking only.
            let kept = d
                .candidates
                .iter()
                .filter(|c| c.predicted_em.is_some())
                .count();
            assert!((1..=2).contains(&kept), "{kept}");
        }
    }
}

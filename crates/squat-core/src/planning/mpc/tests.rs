//! Tests of the receding-horizon loop.

use super::*;

#[test]
fn late_plans_are_counted_and_only_dropped_when_enforced() {
    let (cfg, world, start, goal, r) = benchmark_problem_a();
    // A 1 ns budget: every solve is late.
    let cfg = PlannerConfig {
        solve_budget_s: 1e-9,
        ..cfg
    };
    let mut relaxed = MpcPlanner::new(cfg.clone(), &world, start, goal, r).unwrap();
    let f = fly_planner_only(&mut relaxed, 0.1, 2.0);
    let st = relaxed.stats().unwrap();
    assert_eq!(st.late_solves, st.replans);
    assert!(f.samples.last().unwrap().1.p.x > 1.0, "flies on by default");
    let mut strict = MpcPlanner::new(
        PlannerConfig {
            enforce_wall_budget: true,
            ..cfg
        },
        &world,
        start,
        goal,
        r,
    )
    .unwrap();
    let f = fly_planner_only(&mut strict, 0.1, 2.0);
    let st = strict.stats().unwrap();
    // Every solve that succeeded was discarded for lateness.
    assert_eq!(st.failed_solves, 0);
    assert_eq!(
        strict.failure_counts().late_discarded,
        st.replans - st.failed_solves
    );
    // Every plan dropped: the vehicle holds the start, at rest.
    assert_eq!(f.samples.last().unwrap().1.p, start);
}

#[test]
fn bad_missions_are_refused() {
    let (cfg, world, start, goal, r) = benchmark_problem_a();
    let inside = Vector3::new(3.0, 0.2, 1.0);
    let e = MpcPlanner::new(cfg.clone(), &world, inside, goal, r)
        .err()
        .unwrap();
    assert!(e.to_string().contains("mission.start"), "{e}");
    let e = MpcPlanner::new(cfg.clone(), &world, start, Vector3::new(99.0, 0.0, 1.0), r)
        .err()
        .unwrap();
    assert!(e.to_string().contains("outside the flight bounds"), "{e}");
    let e = MpcPlanner::new(PlannerConfig { steps: 0, ..cfg }, &world, start, goal, r)
        .err()
        .unwrap();
    assert!(e.to_string().contains("planner.steps must be ≥ 1"), "{e}");
}

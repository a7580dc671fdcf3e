//! Whole flights of the receding-horizon MPC (`[planner] kind = "mpc"`).

mod support;

use nalgebra::Vector3;
use squat_core::planning::*;
use squat_core::scenario::Scenario;
use squat_core::sim::Simulation;
use squat_core::trajectory::ReferenceSource;
use squat_core::world::World;
use support::load;

/// Smallest clearance of the densely sampled reference from the inflated obstacles.
fn min_clearance(
    samples: &[(f64, squat_core::trajectory::FlatOutput)],
    world: &World,
    r: f64,
) -> f64 {
    samples
        .iter()
        .map(|(_, s)| world.nearest(&s.p).0 - r)
        .fold(f64::INFINITY, f64::min)
}

/// The forest of `seed` planned with the quadrotor model (formulation 2), then `more`.
fn forest_quadrotor(seed: u64, more: &[&str]) -> Scenario {
    let seed_set = format!("world.random_forest.seed={seed}");
    let mut sets = vec![seed_set.as_str(), "planner.model=quadrotor"];
    sets.extend(more);
    load("forest", &sets)
}

fn planner_for(sc: &Scenario) -> MpcPlanner {
    MpcPlanner::new(
        sc.planner.clone().expect("has a planner"),
        &sc.world(),
        Vector3::from(sc.mission.start),
        Vector3::from(sc.mission.goal),
        sc.vehicle.collision_radius,
    )
    .expect("planner builds")
}

/// Benchmark problem A's local problem from rest at `start`, the bounds shrunk by `r`.
fn local_problem(
    world: &World,
    start: Vector3<f64>,
    goal: Vector3<f64>,
    r: f64,
) -> LocalProblem<'_> {
    LocalProblem {
        start: ChainState::at_rest(start),
        t0_s: 0.0,
        goal,
        obstacles: world.obstacles.iter().collect(),
        radius_m: r,
        bounds: (
            world.bounds_min.add_scalar(r),
            world.bounds_max.add_scalar(-r),
        ),
        ball: None,
    }
}

/// The cold guess below (−y) the cylinders: at rest at y = −2 along x from 0 to 10 m.
fn plan_below() -> Plan {
    Plan {
        t0_s: 0.0,
        dt_s: 0.1,
        knots: (0..=30)
            .map(|k| ChainState::at_rest(Vector3::new(10.0 * k as f64 / 30.0, -2.0, 1.0)))
            .collect(),
        snaps: vec![Vector3::zeros(); 30],
    }
}

/// Solve the SCP from `guess` in a fresh workspace; also say how many QPs it solved.
fn solve_counting_qps(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    guess: &Plan,
) -> (Result<ScpResult, SolveFailure>, usize) {
    use squat_core::planning::integrator::scp::solve_scp_in;
    use squat_core::planning::sparse_qp::QpWorkspace;
    let mut ws = QpWorkspace::default();
    let r = solve_scp_in(cfg, prob, guess, &mut ws);
    let (reused, built) = ws.counts();
    (r, reused + built)
}

#[test]
fn an_scp_left_unsafe_at_the_loose_gap_is_solved_again_at_the_tight_one() {
    let (cfg, world, start, goal, r) = benchmark_problem_a();
    let prob = local_problem(&world, start, goal, r);
    // The cold guess below the cylinders (at rest at y = −2) and one SCP iteration: the
    // tangent planes at the guess's knots leave the plan cutting a cylinder between knots.
    let below = plan_below();
    let one = |retry: f64| {
        let c = PlannerConfig {
            scp_max_iterations: 1,
            solver_gap_tolerance: 1e-3,
            solver_retry_gap_tolerance: retry,
            ..cfg.clone()
        };
        solve_counting_qps(&c, &prob, &below)
    };
    let (loose, qps_loose) = one(1e-3);
    let (retried, qps_retried) = one(1e-6);
    assert!(matches!(loose, Err(SolveFailure::Unsafe)), "{loose:?}");
    assert!(matches!(retried, Err(SolveFailure::Unsafe)), "{retried:?}");
    // The second attempt ran (its QPs at the tight gap), and only because the first failed.
    assert!(qps_retried > qps_loose, "{qps_retried} vs {qps_loose}");
    // With the SCP iterations it needs the first attempt is safe: no second one.
    let (ok, qps_ok) = {
        let c = PlannerConfig {
            solver_gap_tolerance: 1e-3,
            ..cfg.clone()
        };
        solve_counting_qps(&c, &prob, &below)
    };
    let ok = ok.expect("enough SCP iterations find a safe plan at the loose gap");
    assert_eq!(ok.qps, qps_ok, "no second attempt when the first is safe");
    assert!(ok.qps >= 1);
}

#[test]
fn benchmark_a_cross_checks() {
    let (cfg, world, start, goal, r) = benchmark_problem_a();
    // The cold plan in the homotopy that passes below (−y) the cylinders: the reference
    // answer's 1726.34 (docs/benchmark-problem-a.md) with the benchmark's cost definition,
    // knot constraints only.
    let knots_only = PlannerConfig {
        subknot_samples: 0,
        scp_max_iterations: 30,
        scp_tolerance_m: 1e-6,
        ..cfg.clone()
    };
    let prob = local_problem(&world, start, goal, r);
    let below = plan_below();
    let cold = solve_scp(&knots_only, &prob, &below).expect("cold plan");
    let cost = plan_cost(&cold.plan, &goal, 1.0, 1e-3);
    // Where the expected figures come from: the problem is defined in
    // `scenarios/bench_mpc.toml` (and `benchmark_problem_a`); 1726.34 (cold cost), 52 replans
    // and a path of 11.01 m are what independent solvers — GEKKO, CasADi + IPOPT and a Python
    // clarabel SCP — all reach on it (docs/benchmark-problem-a.md).
    // Measured here: 1726.33988, 52 replans, 10.9715 m. The cost is given to 2 decimals, so
    // it must match to the rounding.
    assert!((cost - 1726.34).abs() <= 0.005, "cold cost {cost}");

    // Closed loop, planner only, as the benchmark defines it, with the QP gap of
    // `scenarios/bench_mpc.toml` (1e-3; a replan the loose gap leaves unsafe is solved
    // again at the tight gap).
    let cfg = PlannerConfig {
        solver_gap_tolerance: 1e-3,
        ..cfg
    };
    let mut pl = MpcPlanner::new(cfg, &world, start, goal, r).unwrap();
    let flight = fly_planner_only(&mut pl, 0.1, 12.0);
    assert_eq!(flight.progress, Progress::Reached);
    let st = pl.stats().unwrap();
    assert_eq!(st.replans, 52, "replans (the reference solvers' figure)");
    assert_eq!(st.failed_solves, 0);
    let path: f64 = pl
        .executed_knots()
        .windows(2)
        .map(|w| (w[1] - w[0]).norm())
        .sum();
    // The reference solvers' 11.01 m; this planner's path is 10.9715 m (0.04 m shorter).
    assert!((path - 11.01).abs() < 0.05, "path {path}");
    // Every executed knot is outside every inflated obstacle, and the path passes below.
    for p in pl.executed_knots() {
        for o in &world.obstacles {
            assert!(o.signed_distance(p) - r >= -1e-6, "knot {p:?} inside");
        }
    }
    assert!(pl.executed_knots().iter().any(|p| p.y < -1.5));
    // At the 10 ms samples of the flight (measured +2.9 mm).
    let clear = min_clearance(&flight.samples, &world, r);
    assert!(clear >= 0.0, "clearance {clear} m");
    // Between the knots too (sub-knot checks), with the default sampling: fly it again
    // sampled every 7 ms, so nearly every sample falls between the 0.1 s knots.
    let (cfg, ..) = benchmark_problem_a();
    let cfg = PlannerConfig {
        solver_gap_tolerance: 1e-3,
        ..cfg
    };
    let dt = cfg.dt_s();
    let mut pl = MpcPlanner::new(cfg, &world, start, goal, r).unwrap();
    let dense = fly_planner_only(&mut pl, 0.007, 12.0);
    let between = dense
        .samples
        .iter()
        .filter(|(t, _)| {
            let f = t / dt;
            (f - f.round()).abs() > 0.05
        })
        .count();
    assert!(between > dense.samples.len() * 3 / 4, "{between}");
    assert!(min_clearance(&dense.samples, &world, r) > -1e-3);
}

/// Fly `pl` with perfect tracking every 10 ms from `t0_s` to `t1_s`; returns the samples.
fn fly_from(
    pl: &mut MpcPlanner,
    t0_s: f64,
    t1_s: f64,
    state: &mut squat_core::dynamics::State,
) -> Vec<(f64, squat_core::trajectory::FlatOutput)> {
    let mut out = Vec::new();
    let (i0, i1) = ((t0_s / 0.01).round() as u64, (t1_s / 0.01).round() as u64);
    for i in i0..i1 {
        let t = i as f64 * 0.01;
        let r = pl.reference(t, state);
        state.p = r.p;
        state.v = r.v;
        out.push((t, r));
    }
    out
}

#[test]
fn emergency_stop_when_an_obstacle_appears_across_the_plan() {
    use squat_core::world::{Obstacle, Shape};
    let world = World {
        bounds_min: Vector3::new(-5.0, -5.0, 0.0),
        bounds_max: Vector3::new(40.0, 5.0, 5.0),
        obstacles: vec![],
    };
    let start = Vector3::new(0.0, 0.0, 2.0);
    let goal = Vector3::new(35.0, 0.0, 2.0);
    let mut pl = MpcPlanner::new(PlannerConfig::default(), &world, start, goal, 0.5).unwrap();
    let mut state = squat_core::dynamics::State::at_rest(start);
    fly_from(&mut pl, 0.0, 4.0, &mut state);
    assert!(state.v.x > 1.0, "cruising: {:?}", state.v);
    // A ball appears 3 m ahead, across the plan in hand, and every solve from now on fails
    // (iteration limit 1).
    let obstacle = Obstacle {
        center: state.p + Vector3::new(3.0, 0.0, 0.0),
        shape: Shape::Ellipsoid {
            semi_axes: Vector3::repeat(0.6),
        },
    };
    let in_hand: f64 = (0..300)
        .map(|i| 4.0 + i as f64 * 0.01)
        .map(|t| obstacle.signed_distance(&pl.plan_at(t).sample(t).p) - 0.5)
        .fold(f64::INFINITY, f64::min);
    assert!(in_hand < 0.0, "the plan in hand runs into it ({in_hand})");
    pl.add_obstacle(obstacle.clone());
    pl.config_mut().solver_max_iterations = 1;
    let after = fly_from(&mut pl, 4.0, 10.0, &mut state);
    assert!(pl.failure_counts().emergency_stops >= 1);
    let clear = after
        .iter()
        .map(|(_, r)| obstacle.signed_distance(&r.p) - 0.5)
        .fold(f64::INFINITY, f64::min);
    assert!(clear >= 0.0, "clearance {clear}");
    // It stopped in front of it and stays at rest.
    let (_, last) = after.last().unwrap();
    assert!(
        last.v.norm() < 1e-6 && last.p.x < obstacle.center.x,
        "{last:?}"
    );
}

#[test]
fn emergency_stop_keeps_the_floor() {
    // A fast descent to a goal near the floor with a small vertical acceleration limit (as a
    // tube leaves it under disturbances): the stop that brakes along the velocity must still
    // keep the plans' floor bound (z ≥ 0 + radius 0.5 + margin), at every moment of the
    // flight. Forest seed 68 under both disturbances crashed into the floor on such a stop.
    let world = World {
        bounds_min: Vector3::new(-5.0, -5.0, 0.0),
        bounds_max: Vector3::new(40.0, 5.0, 6.0),
        obstacles: vec![],
    };
    let start = Vector3::new(0.0, 0.0, 5.0);
    let goal = Vector3::new(14.0, 0.0, 0.6);
    let cfg = PlannerConfig {
        max_velocity_mps: 3.0,
        max_acceleration_mps2: 3.0,
        max_vertical_acceleration_mps2: Some(0.5),
        ..PlannerConfig::default()
    };
    let floor = 0.5 + cfg.constraint_margin_m;
    let mut pl = MpcPlanner::new(cfg, &world, start, goal, 0.5).unwrap();
    let mut state = squat_core::dynamics::State::at_rest(start);
    let (mut lowest, mut fastest_down) = (f64::INFINITY, 0.0f64);
    for i in 0..120 {
        let t = i as f64 * 0.1;
        fly_from(&mut pl, t, t + 0.1, &mut state);
        fastest_down = fastest_down.min(state.v.z);
        let stop = pl.emergency_stop_plan(t + 0.1).expect("a stop plan");
        let end = stop.end_s();
        assert!(stop.sample(end).v.norm() < 1e-6, "the stop ends at rest");
        let z = (0..=400)
            .map(|j| {
                stop.sample(t + 0.1 + (end - t - 0.1) * j as f64 / 400.0)
                    .p
                    .z
            })
            .fold(f64::INFINITY, f64::min);
        lowest = lowest.min(z);
    }
    assert!(fastest_down < -0.5, "it descends fast: {fastest_down} m/s");
    assert!(
        lowest >= floor - 1e-4,
        "a stop dips to z = {lowest} (floor {floor})"
    );
}

#[test]
fn forest_seed_68_under_both_disturbances_keeps_the_floor() {
    // Its emergency stop braked along a descending velocity through the floor bound: the
    // flight crashed into the floor at 25.17 s. The stop now keeps the bounds.
    let sc = load(
        "forest",
        &[
            "world.random_forest.seed=68",
            "sim.model_error=0.1",
            "sim.wind=[1.0, 0.0, 0.0]",
            "sim.gust=[0.5, 0.5, 0.2]",
        ],
    );
    let s = support::fly_summary(&sc);
    // It keeps 0.027 m; the floor is a fifth of that.
    assert!(
        s.reached_goal && !s.collided && s.min_clearance_m > 0.005,
        "{}",
        s.human()
    );
}

#[test]
fn forest_on_forced_solver_failures_stays_clear() {
    // Every solve fails from t = 5 s on (iteration limit 1): the plans in hand (each ends at
    // rest inside what was sensed) and the emergency stop bring the vehicle to rest clear.
    for seed in [0u64, 3, 7] {
        let sc = load("forest", &[&format!("world.random_forest.seed={seed}")]);
        let world = sc.world();
        let mut pl = planner_for(&sc);
        let mut state = squat_core::dynamics::State::at_rest(Vector3::from(sc.mission.start));
        let mut samples = fly_from(&mut pl, 0.0, 5.0, &mut state);
        let failed_before = pl.stats().unwrap().failed_solves;
        pl.config_mut().solver_max_iterations = 1;
        samples.extend(fly_from(&mut pl, 5.0, 12.0, &mut state));
        let st = pl.stats().unwrap();
        assert!(
            st.failed_solves >= failed_before + 10,
            "seed {seed}: {st:?}"
        );
        assert!(min_clearance(&samples, &world, 0.5) >= -1e-3, "seed {seed}");
        assert!(
            samples.last().unwrap().1.v.norm() < 1e-6,
            "seed {seed}: at rest"
        );
    }
    // The iteration limit from the start, in the closed loop: no plan is ever accepted and
    // the vehicle holds the start.
    let sc = load(
        "forest",
        &["planner.solver_max_iterations=1", "sim.duration=5.0"],
    );
    let mut sim = Simulation::new(&sc).unwrap();
    sim.run_to_end();
    let s = sim.summary(0.0);
    // Holding the start: the clearance stays the start's (0.86 m).
    assert!(!s.collided && s.min_clearance_m > 0.8, "{}", s.human());
    let p = s.planner.unwrap();
    assert_eq!(p.failed_solves, p.replans);
}

#[test]
fn bench_toml_is_problem_a_and_flies_clear() {
    let sc = load("bench_mpc", &[]);
    let (cfg, world, start, goal, r) = benchmark_problem_a();
    let p = sc.planner.clone().unwrap();
    assert_eq!(
        (p.steps, p.horizon_s, p.replan_period_s, p.solve_budget_s),
        (cfg.steps, cfg.horizon_s, 0.1, 0.0)
    );
    assert_eq!(sc.world().obstacles, world.obstacles);
    assert_eq!(
        (
            Vector3::from(sc.mission.start),
            Vector3::from(sc.mission.goal),
            sc.vehicle.collision_radius
        ),
        (start, goal, r)
    );
    let mut sim = Simulation::new(&sc).unwrap();
    sim.run_to_end();
    let s = sim.summary(1.0);
    assert!(s.reached_goal && !s.collided, "{}", s.human());
    let pl = s.planner.clone().unwrap();
    // 52: the figure of the reference solvers (see `benchmark_a_cross_checks`).
    assert_eq!(pl.replans, 52, "{}", s.human());
}

#[test]
fn forest_flies_with_the_full_dynamics() {
    let sc = load("forest", &[]);
    let mut sim = Simulation::new(&sc).unwrap();
    sim.run_to_end();
    let s = sim.summary(1.0);
    assert!(
        s.reached_goal && !s.collided && !s.diverged,
        "{}",
        s.human()
    );
    assert!(s.saturated_fraction == 0.0, "{}", s.human());
    // Deterministic: the same flight twice.
    let mut again = Simulation::new(&sc).unwrap();
    again.run_to_end();
    assert_eq!(sim.state(), again.state());
}

#[test]
fn forest_seeds_0_to_19_reach_the_goal_safely() {
    use rayon::prelude::*;
    // Full rigid-body flights with seed 000's PD controller, one per forest seed.
    let failures: Vec<(u64, String)> = (0u64..20)
        .into_par_iter()
        .filter_map(|seed| {
            let sc = load("forest", &[&format!("world.random_forest.seed={seed}")]);
            let cfg = sc.planner.clone().unwrap();
            let mut sim = Simulation::new(&sc).unwrap();
            sim.run_to_end();
            let s = sim.summary(1.0);
            // The reference the vehicle was given never breaks the planner's limits.
            let within = |x: &Vector3<f64>, lim: f64| x.amax() <= lim * (1.0 + 1e-4);
            let lim_ok = sim.telemetry().iter().all(|t| {
                let r = &t.reference;
                within(&r.v, cfg.max_velocity_mps)
                    && within(&r.a, cfg.max_acceleration_mps2)
                    && within(&r.j, cfg.max_jerk_mps3)
                    && within(&r.s, cfg.max_snap_mps4)
            });
            // The forest's settings fly these seeds at 2.51–2.99 m/s on average (path to
            // the first sample within 0.5 m of the goal ÷ that time; seed 000's planner
            // 2.2–2.3 m/s where it gets through).
            let fast = s.average_speed_mps.is_some_and(|v| v >= 2.4);
            let ok = s.reached_goal
                && !s.collided
                && !s.diverged
                && s.saturated_fraction == 0.0
                && fast
                && lim_ok;
            (!ok).then(|| (seed, format!("reference limits ok {lim_ok}\n{}", s.human())))
        })
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn forest_quadrotor_seeds_25_and_58_leave_their_stalls() {
    use rayon::prelude::*;
    // Formulation 2 stalled for good on these seeds: 25 wedged between two cylinders
    // whose gap the guidance path went through (its search started from the nearest free
    // cell, on the far side of the gap), 58 in a dead end above the floor where two SQP
    // iterations per replan, warm-started from the hover, never reached a plan that passes
    // the check. Measured: arrival at 17.5 s and 23.0 s, min clearance 13 and 18 mm.
    let failures: Vec<(u64, String)> = [25u64, 58]
        .into_par_iter()
        .filter_map(|seed| {
            let sc = forest_quadrotor(seed, &[]);
            let mut sim = Simulation::new(&sc).unwrap();
            sim.run_to_end();
            let s = sim.summary(1.0);
            let ok = s.reached_goal
                && !s.collided
                && s.saturated_fraction == 0.0
                && s.arrival_time_s.is_some_and(|t| t <= 26.0);
            (!ok).then(|| (seed, s.human()))
        })
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn trap_is_escaped_with_the_guidance() {
    let sc = load("trap", &[]);
    let world = sc.world();
    let mut pl = planner_for(&sc);
    let f = fly_planner_only(&mut pl, 0.02, 90.0);
    assert_eq!(f.progress, Progress::Reached, "{:?}", pl.stats());
    // Measured +0.0100 m: the plan keeps its 0.01 m constraint margin between knots too.
    let clear = min_clearance(&f.samples, &world, 0.5);
    assert!(clear >= 0.005, "clearance {clear} m");
    // Without the guidance it stays stuck in the cup.
    let mut stuck = MpcPlanner::new(
        PlannerConfig {
            guidance: false,
            guided_cold_start: false,
            ..sc.planner.clone().unwrap()
        },
        &world,
        Vector3::from(sc.mission.start),
        Vector3::from(sc.mission.goal),
        0.5,
    )
    .unwrap();
    let g = fly_planner_only(&mut stuck, 0.02, 40.0);
    assert_ne!(g.progress, Progress::Reached);
}

fn boxed_in(sets: &[&str]) -> Scenario {
    let mut text = std::fs::read_to_string(support::repo("scenarios/trap.toml")).unwrap();
    // Close the cup's mouth: the start is boxed in.
    text.push_str("\n[[obstacles]]\nshape = \"box\"\ncenter = [5.0, -2.0, 5.0]\nhalf_extents = [4.2, 0.2, 4.2]\n");
    text = text.replace(
        "[5.0, 4.5, 1.0]\nhalf_extents = [4.2, 2.7, 0.2]",
        "[5.0, 2.5, 1.0]\nhalf_extents = [4.2, 4.7, 0.2]",
    );
    text = text.replace(
        "[5.0, 4.5, 9.0]\nhalf_extents = [4.2, 2.7, 0.2]",
        "[5.0, 2.5, 9.0]\nhalf_extents = [4.2, 4.7, 0.2]",
    );
    text = text.replace(
        "[1.0, 4.5, 5.0]\nhalf_extents = [0.2, 2.7, 4.2]",
        "[1.0, 2.5, 5.0]\nhalf_extents = [0.2, 4.7, 4.2]",
    );
    text = text.replace(
        "[9.0, 4.5, 5.0]\nhalf_extents = [0.2, 2.7, 4.2]",
        "[9.0, 2.5, 5.0]\nhalf_extents = [0.2, 4.7, 4.2]",
    );
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::from_toml(&text, "boxed-in", &sets).unwrap()
}

#[test]
fn boxed_in_start_stops_safely() {
    let sc = boxed_in(&["sim.duration=40"]);
    let mut sim = Simulation::new(&sc).unwrap();
    sim.run_to_end();
    let s = sim.summary(1.0);
    assert!(
        !s.reached_goal && !s.collided && !s.diverged,
        "{}",
        s.human()
    );
    let pl = s.planner.as_ref().unwrap();
    assert!(
        pl.planner_stop_reason
            .as_deref()
            .unwrap_or("")
            .contains("no path"),
        "{}",
        s.human()
    );
    assert!(sim.state().v.norm() < 0.05);
}

#[test]
fn bad_inputs_give_clear_errors() {
    let try_set = |sets: &[&str]| -> String {
        let sc = load("trap", &[]);
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let text = std::fs::read_to_string(support::repo("scenarios/trap.toml")).unwrap();
        match Scenario::from_toml(&text, "trap", &sets) {
            Err(e) => e.to_string(),
            Ok(sc2) => match Simulation::new(&sc2) {
                Err(e) => e.to_string(),
                Ok(_) => {
                    let _ = sc;
                    "accepted".to_string()
                }
            },
        }
    };
    assert!(
        try_set(&["planner.steps=0"]).contains("planner.steps"),
        "{}",
        try_set(&["planner.steps=0"])
    );
    assert!(try_set(&["planner.max_velocity_mps=0"]).contains("planner.max_velocity_mps"));
    assert!(try_set(&["planner.max_snap_mps4=-3"]).contains("planner.max_snap_mps4"));
    assert!(try_set(&["mission.goal=[5.0, 7.0, 5.0]"]).contains("mission.goal"));
    assert!(try_set(&["mission.start=[5.0, 7.0, 5.0]"]).contains("mission.start"));
    assert!(try_set(&["mission.goal=[5.0, 70.0, 5.0]"]).contains("mission.goal"));
    assert!(try_set(&["planner.stepz=3"]).contains("stepz"));
}

mod random_worlds {
    use super::*;
    use proptest::prelude::*;
    use squat_core::world::RandomForestConfig;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed),
            failure_persistence: None,
            .. ProptestConfig::default()
        })]
        #[test]
        fn executed_path_never_collides(seed in 0u64..10_000, count in 5usize..25) {
            let start = Vector3::new(5.0, 0.0, 5.0);
            let goal = Vector3::new(5.0, 25.0, 5.0);
            let forest = RandomForestConfig { count, seed, map_max: [10.0, 25.0, 10.0], ..Default::default() };
            let world = World {
                bounds_min: Vector3::new(-10.0, -5.0, 0.0),
                bounds_max: Vector3::new(20.0, 30.0, 15.0),
                obstacles: forest.generate(&start, &goal, 0.5),
            };
            let mut pl = MpcPlanner::new(PlannerConfig::default(), &world, start, goal, 0.5).unwrap();
            let f = fly_planner_only(&mut pl, 0.02, 40.0);
            let clear = min_clearance(&f.samples, &world, 0.5);
            prop_assert!(clear >= -1e-3, "clearance {} ({:?})", clear, f.progress);
        }
    }
}

#[test]
fn formulation_2_emergency_stops_keep_inside_the_tube() {
    use rayon::prelude::*;
    // With 10 % model error, forest seeds 63 and 23 fail a few replans and fly the
    // emergency stop. It brakes at the planner's per-axis limits; they were not fitted to
    // the thrust the tube leaves formulation 2 (a 3 / 3 / 2 m/s² stop on every axis at once
    // asked for 38 N of the vehicle's 25.5 N): the thrust saturated for 7 % of the flight
    // and the error reached 0.183 m against a 0.162 m tube. Measured now: 0.034 m, max
    // thrust 24.7 N.
    let failures: Vec<(u64, String)> = [23u64, 63]
        .into_par_iter()
        .filter_map(|seed| {
            let sc = forest_quadrotor(seed, &["sim.model_error=0.1"]);
            let thrust_max = sc.vehicle_params().thrust_max_n;
            let s = support::fly_summary(&sc);
            let tube = s.planner.as_ref().unwrap().tube_radius_m;
            let ok = s.reached_goal
                && !s.collided
                && s.max_position_error_m <= tube
                && s.max_thrust_n < thrust_max
                && s.saturated_fraction <= 0.01;
            (!ok).then(|| (seed, format!("tube {tube}\n{}", s.human())))
        })
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn declared_disturbances_stay_inside_the_tube() {
    // 10 % model error, 1 N wind and gusts: the planner keeps the tube's radius more from
    // everything, the tracking error stays inside it and the sphere never touches.
    let disturbed = [
        "sim.model_error=0.1",
        "sim.wind=[1.0, 0.0, 0.0]",
        "sim.gust=[0.5, 0.5, 0.2]",
    ];
    for model in ["integrator", "quadrotor"] {
        let m = format!("planner.model={model}");
        let mut sets = vec!["world.random_forest.seed=5", m.as_str()];
        sets.extend(disturbed);
        let sc = load("forest", &sets);
        let s = support::fly_summary(&sc);
        let tube = s.planner.as_ref().unwrap().tube_radius_m;
        assert!(tube > 0.02 && tube < 0.3, "{model}: tube {tube}");
        assert!(
            s.max_position_error_m <= tube,
            "{model}: error {} beyond the tube {tube}",
            s.max_position_error_m
        );
        assert!(s.reached_goal && !s.collided, "{model}: {}", s.human());
        // Formulation 1's plans fit the thrust the tube leaves; formulation 2's too, now
        // that its plans price the thrust's jumps (they clipped the moment for 0.08 % of
        // the steps here before).
        assert!(
            s.saturated_fraction == 0.0,
            "{model}: {}",
            s.saturated_fraction
        );
        // Arrival: first within 0.5 m of the goal, average speed over the path up to then.
        let (t, v) = (s.arrival_time_s.unwrap(), s.average_speed_mps.unwrap());
        assert!(t > 10.0 && t < s.sim_time_s, "{t}");
        assert!(v * t <= s.path_length_m && v * t > 39.0, "{v} {t}");
    }
    // Nothing declared: no tube.
    let sc = load(
        "forest",
        &["world.random_forest.seed=5", "sim.duration=2.0"],
    );
    let mut sim = Simulation::new(&sc).unwrap();
    sim.run_to_end();
    assert_eq!(sim.summary(0.0).planner.unwrap().tube_radius_m, 0.0);
}

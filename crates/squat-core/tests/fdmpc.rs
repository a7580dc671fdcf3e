//! Full-dynamics MPC (seed 000, formulation 2, `planner.model = "quadrotor"`): the SQP core
//! and whole flights planned with it.

mod support;

use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;
use squat_core::dynamics::{Input, Plant, State, StepScheme, VehicleParams};
use squat_core::planning::quadrotor::model::{
    NU, NX, Tangent, boxminus, boxplus, pack_input, unpack_input,
};
use squat_core::planning::quadrotor::{
    QuadModel, QuadPlan, SqpConfig, SqpProblem, solve_sqp, warm_start,
};
use squat_core::planning::{MpcPlanner, PlannerModel, Progress};
use squat_core::scenario::Scenario;
use squat_core::sim::{Simulation, planner_for};
use squat_core::trajectory::ReferenceSource;
use squat_core::world::{Axis, Obstacle, Shape};
use support::load;

/// Seed 000's vehicle: 2 kg, J = diag(0.0125, 0.0125, 0.025), thrust [0.2, 1.3] m g,
/// torque (m g / 4)·2·0.2·0.195 N·m per axis, collision radius 0.5 m.
fn reference_vehicle() -> VehicleParams {
    VehicleParams::reference_2kg()
}

fn within_limits(v: &VehicleParams, u: &Input) -> bool {
    let eps = 1e-9;
    u.thrust_n >= v.thrust_min_n - eps
        && u.thrust_n <= v.thrust_max_n + eps
        && (0..3).all(|a| u.moment_body_nm[a].abs() <= v.moment_max_nm[a] + eps)
}

/// Seed 000's free-space problem: start (5, 0, 5), goal 40 m ahead, 5 m sensing.
fn open_problem<'a>(model: &'a QuadModel, obstacles: Vec<&'a Obstacle>) -> SqpProblem<'a> {
    let start = Vector3::new(5.0, 0.0, 5.0);
    SqpProblem {
        model,
        start: State::at_rest(start),
        t0_s: 0.0,
        goal: Vector3::new(5.0, 40.0, 5.0),
        obstacles,
        radius_m: 0.5,
        bounds: (
            Vector3::new(-9.5, -4.5, 0.5),
            Vector3::new(19.5, 44.5, 14.5),
        ),
        ball: Some((start, 4.5)),
        previous_input: None,
    }
}

#[test]
fn rk4_jacobians_match_central_differences_at_an_aggressive_state() {
    let model = QuadModel::new(reference_vehicle());
    let x = State {
        p: Vector3::new(-1.0, 2.0, 0.5),
        v: Vector3::new(2.5, -1.0, 0.8),
        q: UnitQuaternion::from_euler_angles(0.6, -0.4, 2.5),
        omega_body: Vector3::new(3.0, -2.0, 1.5),
    };
    let u = Input {
        thrust_n: 25.0,
        moment_body_nm: Vector3::new(-0.3, 0.35, 0.1),
    };
    for h in [0.05, 0.2] {
        let (next, a, b) = model.step_jacobian(&x, &u, h);
        let eps = 1e-6;
        let mut worst = 0.0f64;
        for i in 0..NX + NU {
            let (fp, fm) = if i < NX {
                let mut d = Tangent::zeros();
                d[i] = eps;
                (
                    model.step(&boxplus(&x, &d), &u, h),
                    model.step(&boxplus(&x, &(-d)), &u, h),
                )
            } else {
                let (mut up, mut um) = (pack_input(&u), pack_input(&u));
                up[i - NX] += eps;
                um[i - NX] -= eps;
                (
                    model.step(&x, &unpack_input(&up), h),
                    model.step(&x, &unpack_input(&um), h),
                )
            };
            let fd = (boxminus(&fp, &next) - boxminus(&fm, &next)) / (2.0 * eps);
            let an: Tangent = if i < NX {
                a.column(i).into_owned()
            } else {
                b.column(i - NX).into_owned()
            };
            worst = worst.max((fd - an).norm() / (1.0 + fd.norm()));
        }
        // Measured: 9.9e-11 (h = 0.05 s) and 4.6e-10 (h = 0.2 s).
        assert!(worst < 4e-9, "h {h}: worst relative column error {worst:e}");
    }
}

#[test]
fn one_solve_from_rest_heads_for_the_goal_within_limits() {
    let model = QuadModel::new(reference_vehicle());
    let cfg = SqpConfig {
        max_iterations: 12,
        ..SqpConfig::default()
    };
    let prob = open_problem(&model, vec![]);
    let res = solve_sqp(&cfg, &prob, &[]).unwrap_or_else(|e| panic!("{e}"));
    let plan = &res.plan;
    let end = plan.knots.last().unwrap();
    assert!(res.improved);
    assert!(plan.inputs.iter().all(|u| within_limits(&model.vehicle, u)));
    // Towards the goal, as far as the sensing ball allows, and at rest, level, at the end.
    assert!(end.p.y > 4.0, "{}", end.p);
    assert!((end.p - prob.start.p).norm() <= 4.5 + 1e-6);
    assert!(end.v.norm() < cfg.terminal_velocity_tol, "{}", end.v);
    assert!(end.omega_body.norm() < cfg.terminal_rate_tol);
    assert!((end.q * Vector3::z() - Vector3::z()).norm() < cfg.terminal_tilt_tol);
    // The cost fell from hovering in place.
    let hover =
        squat_core::planning::quadrotor::QuadPlan::hold(&model, 0.0, 0.2, 1, 15, prob.start.p);
    assert!(res.cost < squat_core::planning::quadrotor::plan_cost(&cfg, &prob, &hover));
}

#[test]
fn a_given_terminal_yaw_is_reached() {
    let model = QuadModel::new(reference_vehicle());
    let cfg = SqpConfig {
        max_iterations: 15,
        terminal_yaw_rad: Some(0.5),
        ..SqpConfig::default()
    };
    let res = solve_sqp(&cfg, &open_problem(&model, vec![]), &[]).unwrap_or_else(|e| panic!("{e}"));
    let end = res.plan.knots.last().unwrap();
    let yaw = squat_core::planning::quadrotor::yaw_of(&end.q);
    assert!((yaw - 0.5).abs() < cfg.terminal_tilt_tol, "yaw {yaw}");
    assert!(end.v.norm() < cfg.terminal_velocity_tol);
}

#[test]
fn one_solve_goes_around_an_obstacle_straight_ahead() {
    let model = QuadModel::new(reference_vehicle());
    // A vertical cylinder across the straight line, slightly off-centre (seed 000 notes a
    // dead-centre obstacle stalls any local planner).
    let pole = Obstacle {
        center: Vector3::new(5.2, 3.0, 0.0),
        shape: Shape::Cylinder {
            axis: Axis::Z,
            radius: 0.6,
            half_length: None,
        },
    };
    let cfg = SqpConfig {
        max_iterations: 12,
        ..SqpConfig::default()
    };
    let prob = open_problem(&model, vec![&pole]);
    let res = solve_sqp(&cfg, &prob, &[]).unwrap_or_else(|e| panic!("{e}"));
    let plan = &res.plan;
    assert!(plan.inputs.iter().all(|u| within_limits(&model.vehicle, u)));
    let t_end = plan.end_s();
    let n = 600;
    let clearance = (0..=n)
        .map(|i| pole.signed_distance(&plan.state_at(t_end * i as f64 / n as f64).0.p) - 0.5)
        .fold(f64::INFINITY, f64::min);
    assert!(clearance >= -1e-6, "clearance {clearance}");
    assert!(plan.knots.last().unwrap().p.y > 3.0);
}

#[test]
fn warm_start_reproduces_the_previous_plan_on_an_offset_grid() {
    let model = QuadModel::new(reference_vehicle());
    let cfg = SqpConfig {
        max_iterations: 12,
        ..SqpConfig::default()
    };
    let first = solve_sqp(&cfg, &open_problem(&model, vec![]), &[])
        .unwrap()
        .plan;
    // Replan 0.5 s later: 2.5 steps of 0.2 s, so the new knots fall mid-step of the old.
    let t0 = 0.5;
    let mut prob = open_problem(&model, vec![]);
    prob.start = first.state_at(t0).0;
    prob.t0_s = t0;
    let guess = warm_start(&cfg, &prob, &first);
    let rolled = QuadPlan::rollout(&model, t0, cfg.dt_s, cfg.substeps, prob.start, guess);
    let dev = (0..=50)
        .map(|i| {
            let t = t0 + (first.end_s() - t0) * i as f64 / 50.0;
            (rolled.state_at(t).0.p - first.state_at(t).0.p).norm()
        })
        .fold(0.0f64, f64::max);
    // The mean inputs alone drift by decimetres over the horizon; the tracked ones stay close.
    assert!(
        dev < 0.05,
        "warm start deviates {dev} m from the previous plan"
    );
    let end = rolled.knots.last().unwrap();
    assert!(end.v.norm() < 0.1, "{}", end.v);
}

#[test]
fn quadrotor_model_is_selected_by_set_and_needs_the_vehicle() {
    let sc = load("forest", &["planner.model=quadrotor"]);
    let cfg = sc.planner.clone().unwrap();
    assert_eq!(cfg.model, PlannerModel::Quadrotor);
    let start = Vector3::from(sc.mission.start);
    let goal = Vector3::from(sc.mission.goal);
    let err = MpcPlanner::new(cfg.clone(), &sc.world(), start, goal, 0.5)
        .err()
        .expect("needs the vehicle");
    assert!(err.to_string().contains("with_vehicle"), "{err}");
    assert!(MpcPlanner::with_vehicle(cfg, &sc.world(), start, goal, &sc.vehicle_params()).is_ok());
    let bad = Scenario::load(
        &support::repo("scenarios/forest.toml"),
        &["planner.model=fulldynamics".to_string()],
    );
    assert!(bad.is_err());
}

/// Fly the forest (seed `seed`) closed loop with plant and tracking controller, checking
/// every accepted plan's inputs and the tracking error against the plan. Returns (max
/// position error, RMS position error, largest |commanded − planned thrust|, reached).
fn fly_checked(seed: u64) -> (f64, f64, f64, bool) {
    let sc = load(
        "forest",
        &[
            "planner.model=quadrotor",
            &format!("world.random_forest.seed={seed}"),
        ],
    );
    let vehicle = sc.vehicle_params();
    let mut pl = planner_for(&sc).unwrap().unwrap();
    let plant = Plant::new(vehicle.clone(), StepScheme::Rk4);
    let mut ctrl = sc.controller();
    let dt = 1.0 / sc.sim.controller_rate_hz;
    let sub = sc.sim.substeps();
    let mut state = State::at_rest(Vector3::from(sc.mission.start));
    let (mut max_err, mut sum_sq, mut n, mut max_df) = (0.0f64, 0.0, 0usize, 0.0f64);
    let mut checked_t0 = f64::NEG_INFINITY;
    for i in 0..6000 {
        let t = i as f64 * dt;
        let r = pl.reference(t, &state);
        for p in pl.plans() {
            let q = p.as_quadrotor().expect("quadrotor plans only");
            if q.t0_s > checked_t0 {
                assert!(
                    q.inputs.iter().all(|u| within_limits(&vehicle, u)),
                    "plan at {} breaks the input limits",
                    q.t0_s
                );
                checked_t0 = q.t0_s;
            }
        }
        let out = ctrl.update(&state, &r, &vehicle, dt);
        if let Some(q) = pl.plan_at(t).as_quadrotor()
            && t < q.end_s()
        {
            max_df = max_df.max((out.command.thrust_n - q.input_at(t).thrust_n).abs());
        }
        let (u, _) = out.command.saturate(&vehicle);
        for _ in 0..sub {
            state = plant.step(&state, &u, &Vector3::zeros(), dt / sub as f64);
        }
        let e = (state.p - pl.plan_at(t + dt).sample(t + dt).p).norm();
        max_err = max_err.max(e);
        sum_sq += e * e;
        n += 1;
        if pl.finished() && state.v.norm() < 0.05 {
            break;
        }
    }
    (
        max_err,
        (sum_sq / n as f64).sqrt(),
        max_df,
        *pl.progress() == Progress::Reached,
    )
}

#[test]
fn executed_flight_tracks_the_plan_and_plans_respect_the_input_limits() {
    let (max_err, rms, max_df, reached) = fly_checked(3);
    eprintln!(
        "forest seed 3: max tracking error {max_err:.4} m, RMS {rms:.5} m, |T_cmd − T_plan| ≤ {max_df:.3} N"
    );
    assert!(reached);
    // The mission's tolerance is 2 cm of the plan everywhere and 5 mm RMS with seed 000's
    // PD gains; measured: 4.3 mm, 1.0 mm RMS, thrust within 0.43 N of the plan. Asserted
    // within 2× of the measurement, so a regression fails.
    assert!(max_err < 0.008, "max tracking error {max_err} m");
    assert!(rms < 0.002, "RMS tracking error {rms} m");
    assert!(
        max_df < 0.8,
        "commanded vs planned thrust differ by {max_df} N"
    );
}

fn quadrotor_flight(name: &str, sets: &[&str]) -> Result<(), String> {
    let mut all = vec!["planner.model=quadrotor"];
    all.extend_from_slice(sets);
    let sc = load(name, &all);
    let mut sim = Simulation::new(&sc).map_err(|e| e.to_string())?;
    sim.run_to_end();
    let s = sim.summary(1.0);
    if s.reached_goal && !s.collided && !s.diverged {
        Ok(())
    } else {
        Err(format!("{name} {sets:?}: {}", s.human()))
    }
}

#[test]
fn forest_seeds_0_to_9_and_city_reach_the_goal_without_collision() {
    let seeds: Vec<String> = (0..10)
        .map(|s| format!("world.random_forest.seed={s}"))
        .collect();
    let mut runs: Vec<(&str, Vec<&str>)> =
        seeds.iter().map(|s| ("forest", vec![s.as_str()])).collect();
    runs.push(("city", vec![]));
    let failures: Vec<String> = runs
        .par_iter()
        .filter_map(|(name, sets)| quadrotor_flight(name, sets).err())
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The forest planner with `sets`, flown planner-only (the vehicle on its reference) for
/// `replans` replan periods: the references at every period and the QPs of every replan.
fn planner_only(sets: &[&str], replans: usize) -> (Vec<State>, Vec<usize>) {
    let sc = load("forest", sets);
    let cfg = sc.planner.clone().unwrap();
    let mut pl = planner_for(&sc).unwrap().unwrap();
    let mut state = State::at_rest(Vector3::from(sc.mission.start));
    let mut out = Vec::new();
    for k in 0..replans {
        let r = pl.reference(k as f64 * cfg.replan_period_s, &state);
        state.p = r.p;
        state.v = r.v;
        out.push(state);
    }
    (out, pl.qps_per_replan().to_vec())
}

#[test]
fn a_replan_whose_loose_plans_miss_the_check_margin_is_solved_at_the_tight_gap() {
    // No plan keeps 10 m beyond the keep-out: every loose-gap attempt ends unsafe, and the
    // replan is the tight-gap solve's, exactly what a planner at that gap plans.
    let base = [
        "planner.model=quadrotor",
        "planner.sqp_solver_gap_tolerance=1e-5",
    ];
    let (tight, tight_qps) = planner_only(&base, 12);
    let retried = [
        "planner.model=quadrotor",
        "planner.sqp_solver_gap_tolerance=1e-3",
        "planner.sqp_solver_retry_gap_tolerance=1e-5",
        "planner.sqp_retry_check_margin_m=10",
    ];
    let (again, again_qps) = planner_only(&retried, 12);
    assert_eq!(tight.len(), again.len());
    for (a, b) in tight.iter().zip(&again) {
        assert_eq!((a.p, a.v), (b.p, b.v));
    }
    // Every replan also spent the QPs of its failed loose attempt.
    assert!(tight_qps.len() >= 10, "{tight_qps:?}");
    assert_eq!(tight_qps.len(), again_qps.len());
    for (t, a) in tight_qps.iter().zip(&again_qps) {
        assert!(a > t, "{tight_qps:?} {again_qps:?}");
    }
    // With a margin of 5 mm (about the tracking error without disturbance), loose plans
    // are flown: fewer QPs in all.
    let mut some = retried;
    some[3] = "planner.sqp_retry_check_margin_m=0.005";
    let (_, loose_qps) = planner_only(&some, 12);
    let sum = |v: &[usize]| v.iter().sum::<usize>();
    assert!(
        sum(&loose_qps) < sum(&again_qps),
        "{loose_qps:?} {again_qps:?}"
    );
}

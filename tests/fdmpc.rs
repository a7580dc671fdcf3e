//! Full-dynamics MPC (formulation 2): the SQP core and flights planned with it.

use nalgebra::{Matrix3, Vector3};
use squat::dynamics::{STANDARD_GRAVITY, State, VehicleParams};
use squat::planning::quadrotor::{QuadModel, SqpConfig, SqpProblem, solve_sqp};
use squat::world::{Axis, Obstacle, Shape};
#[allow(unused_imports)]

/// Seed 000's vehicle: 2 kg, J = diag(0.0125, 0.0125, 0.025), thrust [0.2, 1.3] m g,
/// torque (m g / 4)·2·0.2·0.195 N·m per axis, collision radius 0.5 m.
fn seed000_vehicle() -> VehicleParams {
    let m = 2.0;
    let g = STANDARD_GRAVITY;
    VehicleParams {
        mass_kg: m,
        inertia: Matrix3::from_diagonal(&Vector3::new(0.0125, 0.0125, 0.025)),
        collision_radius_m: 0.5,
        thrust_min_n: 0.2 * m * g,
        thrust_max_n: 1.3 * m * g,
        moment_max_nm: Vector3::repeat(m * g / 4.0 * 2.0 * 0.2 * 0.195),
        arm_length_m: 0.2,
        gravity_mps2: g,
    }
}

fn within_limits(model: &QuadModel, u: &squat::dynamics::Input) -> bool {
    let v = &model.vehicle;
    let eps = 1e-9;
    u.thrust_n >= v.thrust_min_n - eps
        && u.thrust_n <= v.thrust_max_n + eps
        && (0..3).all(|a| u.moment_body_nm[a].abs() <= v.moment_max_nm[a] + eps)
}

#[test]
fn one_solve_from_rest_heads_for_the_goal_within_limits() {
    let model = QuadModel::new(seed000_vehicle());
    let cfg = SqpConfig {
        max_iterations: 15,
        ..SqpConfig::default()
    };
    let start = Vector3::new(5.0, 0.0, 5.0);
    let goal = Vector3::new(5.0, 40.0, 5.0);
    let prob = SqpProblem {
        model: &model,
        start: State::at_rest(start),
        t0_s: 0.0,
        goal,
        obstacles: vec![],
        radius_m: 0.5,
        bounds: (Vector3::new(0.5, -1.0, 0.5), Vector3::new(9.5, 39.5, 9.5)),
        ball: Some((start, 4.5)),
    };
    let t = std::time::Instant::now();
    let res = solve_sqp(&cfg, &prob, &[]).unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "{:.2} ms, {} SQP, {} IPM, converged {}, cost {:.1}",
        t.elapsed().as_secs_f64() * 1e3,
        res.sqp_iterations,
        res.qp_iterations,
        res.converged,
        res.cost
    );
    let plan = &res.plan;
    let end = plan.knots.last().unwrap();
    eprintln!("end p {} v {} z {}", end.p, end.v, end.q * Vector3::z());
    for u in &plan.inputs {
        eprintln!(
            "{:.3} {:.4} {:.4} {:.4}",
            u.thrust_n, u.moment_body_nm.x, u.moment_body_nm.y, u.moment_body_nm.z
        );
    }
    assert!(res.improved);
    assert!(plan.inputs.iter().all(|u| within_limits(&model, u)));
    // Towards the goal, ending at rest inside the sensing ball.
    assert!(end.p.y > start.y + 2.0, "{}", end.p);
    assert!(end.v.norm() < cfg.terminal_velocity_tol);
    assert!((end.p - start).norm() <= 4.5 + 1e-6);
}

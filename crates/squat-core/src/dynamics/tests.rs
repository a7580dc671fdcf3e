//! The equations of motion against nalgebra and the textbook equations.

use super::*;

fn vehicle() -> VehicleParams {
    VehicleParams {
        mass_kg: 0.25,
        inertia: Matrix3::from_diagonal(&Vector3::new(1.5e-4, 1.5e-4, 2.8e-4)),
        collision_radius_m: 0.15,
        thrust_min_n: 0.0,
        thrust_max_n: 6.0,
        moment_max_nm: Vector3::repeat(0.1),
        arm_length_m: 0.1,
        gravity_mps2: STANDARD_GRAVITY,
    }
}

/// A deterministic pseudo-random sequence in `[−half_range, half_range)` from `seed`.
fn sequence(seed: f64, half_range: f64) -> impl FnMut() -> f64 {
    let mut k = seed;
    move || {
        k = (k * 7.31 + 0.113).fract();
        k * (2.0 * half_range) - half_range
    }
}

#[test]
fn rotated_z_matches_nalgebra() {
    let mut next = sequence(0.61, 1.0);
    for _ in 0..1000 {
        let q = UnitQuaternion::new_normalize(Quaternion::new(next(), next(), next(), next()));
        assert_eq!(rotated_z(&q), q * Vector3::z());
    }
}

#[test]
fn written_out_quaternion_rate_matches_nalgebra() {
    let mut next = sequence(0.29, 3.0);
    for _ in 0..1000 {
        let q = Quaternion::new(next(), next(), next(), next());
        let w = Vector3::new(next(), next(), next());
        assert_eq!(
            half_q_times_omega(&q, &w),
            q * Quaternion::from_parts(0.0, w) * 0.5
        );
    }
}

/// The equations of motion as written in the module doc, with nalgebra's rotation matrix
/// and matrix inverse: an independent check of the written-out [`RigidBody`].
fn textbook_derivative(
    v: &VehicleParams,
    x: &[f64; 13],
    input: &Input,
    f_ext: &Vector3<f64>,
) -> [f64; 13] {
    let vel = Vector3::new(x[3], x[4], x[5]);
    let q = Quaternion::new(x[6], x[7], x[8], x[9]);
    let w = Vector3::new(x[10], x[11], x[12]);
    let r = UnitQuaternion::new_normalize(q).to_rotation_matrix();
    let acc = v.gravity() + (r * Vector3::new(0.0, 0.0, input.thrust_n) + f_ext) / v.mass_kg;
    let q_dot = q * Quaternion::from_parts(0.0, w) * 0.5;
    let w_dot =
        v.inertia.try_inverse().unwrap() * (input.moment_body_nm - w.cross(&(v.inertia * w)));
    [
        vel.x, vel.y, vel.z, acc.x, acc.y, acc.z, q_dot.w, q_dot.i, q_dot.j, q_dot.k, w_dot.x,
        w_dot.y, w_dot.z,
    ]
}

fn textbook_rk4(
    v: &VehicleParams,
    s: &State,
    input: &Input,
    f_ext: &Vector3<f64>,
    h: f64,
) -> State {
    let q = s.q.quaternion();
    let x0 = [
        s.p.x,
        s.p.y,
        s.p.z,
        s.v.x,
        s.v.y,
        s.v.z,
        q.w,
        q.i,
        q.j,
        q.k,
        s.omega_body.x,
        s.omega_body.y,
        s.omega_body.z,
    ];
    let add = |a: &[f64; 13], k: &[f64; 13], c: f64| -> [f64; 13] {
        std::array::from_fn(|i| a[i] + c * k[i])
    };
    let k1 = textbook_derivative(v, &x0, input, f_ext);
    let k2 = textbook_derivative(v, &add(&x0, &k1, h / 2.0), input, f_ext);
    let k3 = textbook_derivative(v, &add(&x0, &k2, h / 2.0), input, f_ext);
    let k4 = textbook_derivative(v, &add(&x0, &k3, h), input, f_ext);
    let x: [f64; 13] =
        std::array::from_fn(|i| x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    State {
        p: Vector3::new(x[0], x[1], x[2]),
        v: Vector3::new(x[3], x[4], x[5]),
        q: UnitQuaternion::new_normalize(Quaternion::new(x[6], x[7], x[8], x[9])),
        omega_body: Vector3::new(x[10], x[11], x[12]),
    }
}

fn tumbling_state() -> State {
    State {
        p: Vector3::new(1.0, -2.0, 3.0),
        v: Vector3::new(0.4, 1.1, -0.3),
        q: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        omega_body: Vector3::new(7.0, -13.0, 4.0),
    }
}

#[test]
fn rk4_step_matches_the_textbook_equations() {
    let mut full = vehicle();
    // A non-diagonal inertia (principal axes off the body axes) takes the general path.
    full.inertia[(0, 1)] = 2e-5;
    full.inertia[(1, 0)] = 2e-5;
    full.inertia[(0, 2)] = -1e-5;
    full.inertia[(2, 0)] = -1e-5;
    let input = Input {
        thrust_n: 3.1,
        moment_body_nm: Vector3::new(2e-3, -1e-3, 5e-4),
    };
    let wind = Vector3::new(0.3, -0.2, 0.1);
    for v in [vehicle(), full] {
        let body = RigidBody::new(&v);
        assert_eq!(body.diagonal.is_some(), v.inertia[(0, 1)] == 0.0);
        let (mut a, mut b) = (tumbling_state(), tumbling_state());
        for _ in 0..500 {
            a = body.rk4_step(&a, &input, &wind, 1e-3);
            b = textbook_rk4(&v, &b, &input, &wind, 1e-3);
        }
        let scale = 1.0 + b.omega_body.norm() + b.v.norm() + b.p.norm();
        let err = (a.p - b.p).norm()
            + (a.v - b.v).norm()
            + (a.omega_body - b.omega_body).norm()
            + a.q.angle_to(&b.q);
        // Round-off only: about 3e-16 of the scale here.
        assert!(err < 3e-15 * scale, "{err}");
        // And it went somewhere: 0.5 s of tumbling under thrust and wind.
        assert!((a.p - tumbling_state().p).norm() > 0.5);
    }
}

#[test]
fn diagonal_inertia_path_matches_the_general_one() {
    let v = vehicle();
    let diag = RigidBody::new(&v);
    let general = RigidBody {
        diagonal: None,
        ..diag.clone()
    };
    let input = Input {
        thrust_n: 2.0,
        moment_body_nm: Vector3::new(1e-3, 2e-3, -1e-3),
    };
    for scheme in [StepScheme::Rk4, StepScheme::Euler] {
        let (mut a, mut b) = (tumbling_state(), tumbling_state());
        for _ in 0..1000 {
            a = diag.step(scheme, &a, &input, &Vector3::zeros(), 1e-3);
            b = general.step(scheme, &b, &input, &Vector3::zeros(), 1e-3);
        }
        // Round-off only (about 2e-16 and 2e-15 here).
        assert!((a.omega_body - b.omega_body).norm() < 2e-15 * a.omega_body.norm());
        assert!(a.q.angle_to(&b.q) < 2e-14);
    }
}

#[test]
fn free_fall_matches_closed_form() {
    let v = vehicle();
    let plant = Plant::new(v.clone(), StepScheme::Rk4);
    let mut s = State::at_rest(Vector3::new(0.0, 0.0, 10.0));
    let input = Input::default();
    for _ in 0..1000 {
        s = plant.step(&s, &input, &Vector3::zeros(), 1e-3);
    }
    let expect = 10.0 - 0.5 * STANDARD_GRAVITY;
    assert!((s.p.z - expect).abs() < 1e-9, "{}", s.p.z);
}

#[test]
fn thrust_acts_along_body_z() {
    let v = vehicle();
    let plant = Plant::new(v.clone(), StepScheme::Rk4);
    let mut s = State::at_rest(Vector3::zeros());
    // Tilted 90° about x: body z points along world −y.
    s.q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let input = Input {
        thrust_n: v.mass_kg * 2.0,
        moment_body_nm: Vector3::zeros(),
    };
    let s1 = plant.step(&s, &input, &Vector3::zeros(), 0.01);
    assert!(s1.v.y < -0.0199 && s1.v.y > -0.0201, "{}", s1.v);
    assert!((s1.v.z + STANDARD_GRAVITY * 0.01).abs() < 1e-9);
}

#[test]
fn torque_free_spin_keeps_unit_quaternion_and_energy() {
    let v = vehicle();
    let plant = Plant::new(v.clone(), StepScheme::Rk4);
    let mut s = State::at_rest(Vector3::zeros());
    s.omega_body = Vector3::new(3.0, -2.0, 5.0);
    let energy = |s: &State| 0.5 * s.omega_body.dot(&(v.inertia * s.omega_body));
    let e0 = energy(&s);
    for _ in 0..5000 {
        s = plant.step(
            &s,
            &Input {
                thrust_n: 0.0,
                moment_body_nm: Vector3::zeros(),
            },
            &Vector3::zeros(),
            1e-3,
        );
    }
    assert!((s.q.quaternion().norm() - 1.0).abs() < 1e-12);
    assert!(((energy(&s) - e0) / e0).abs() < 1e-8);
}

#[test]
fn quaternion_kinematics_constant_rate() {
    // Constant body rate about z for 1 s gives a rotation of |ω| rad about z.
    let v = vehicle();
    let plant = Plant::new(v, StepScheme::Rk4);
    let mut s = State::at_rest(Vector3::zeros());
    s.omega_body = Vector3::new(0.0, 0.0, 1.2);
    for _ in 0..1000 {
        s = plant.step(&s, &Input::default(), &Vector3::zeros(), 1e-3);
    }
    let expect = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.2);
    assert!(s.q.angle_to(&expect) < 1e-10);
}

#[test]
fn saturation_clips_and_replaces_nan() {
    let v = vehicle();
    let (u, sat) = Input {
        thrust_n: 100.0,
        moment_body_nm: Vector3::new(1.0, -1.0, 0.0),
    }
    .saturate(&v);
    assert!(sat);
    assert_eq!(u.thrust_n, 6.0);
    assert_eq!(u.moment_body_nm, Vector3::new(0.1, -0.1, 0.0));
    let (u, sat) = Input {
        thrust_n: f64::NAN,
        moment_body_nm: Vector3::zeros(),
    }
    .saturate(&v);
    assert!(sat && u.thrust_n == 0.0);
}

//! The analysis against README's small-angle formulas and the Jacobian's known entries.

use super::*;
use nalgebra::Complex;

fn warehouse(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::builtin("warehouse", &sets).unwrap_or_else(|e| panic!("{e}"))
}

fn sliding(kp: f64, kd: f64, lambda: f64, k: f64) -> Scenario {
    let s = [
        format!("controller.kp={kp}"),
        format!("controller.kd={kd}"),
        format!("controller.lambda={lambda}"),
        format!("controller.k={k}"),
        "controller.kind=sliding".to_string(),
    ];
    let refs: Vec<&str> = s.iter().map(String::as_str).collect();
    warehouse(&refs)
}

/// Roots of s² + b s + c.
fn quadratic(b: f64, c: f64) -> [Complex<f64>; 2] {
    let d = Complex::new(b * b - 4.0 * c, 0.0).sqrt();
    [(-b + d) / 2.0, (-b - d) / 2.0]
}

/// Every pole in `got` lies within `rel` (relative) of one of `want`, and every one of
/// `want` is matched.
fn assert_poles_near(got: &[[f64; 2]], want: &[Complex<f64>], rel: f64, what: &str) {
    let near = |p: [f64; 2], w: &Complex<f64>| {
        (Complex::new(p[0], p[1]) - w).norm() <= rel * w.norm().max(1e-9)
    };
    for p in got {
        assert!(
            want.iter().any(|w| near(*p, w)),
            "{what}: pole {p:?} is not within {rel} of any of {want:?}"
        );
    }
    for w in want {
        assert!(
            got.iter().any(|p| near(*p, w)),
            "{what}: {w} missing from {got:?}"
        );
    }
}

#[test]
fn design_loops_match_the_small_angle_analysis_within_2_percent() {
    for (kp, kd, lambda, k) in [
        (100.0, 20.0, 80.0, 80.0),
        (100.0, 10.0, 20.0, 20.0),
        (16.0, 8.0, 20.0, 20.0),
        (30.0, 7.0, 50.0, 15.0),
    ] {
        let r = analyse_scenario(&sliding(kp, kd, lambda, k), None).unwrap();
        assert_poles_near(
            &r.attitude_alone.poles,
            &[Complex::new(-lambda / 2.0, 0.0), Complex::new(-k, 0.0)],
            0.02,
            "sliding attitude",
        );
        assert_eq!(r.attitude_alone.poles.len(), 6);
        let pos = r.position_alone.as_ref().expect("attitude loop is stable");
        assert_poles_near(&pos.poles, &quadratic(kd, kp), 0.02, "position");
        assert_eq!(pos.poles.len(), 6);
        let want_ratio =
            (lambda / 2.0).min(k) / quadratic(kd, kp)[0].norm().min(quadratic(kd, kp)[1].norm());
        let got = r.bandwidth_ratio.unwrap();
        assert!(
            (got / want_ratio - 1.0).abs() < 0.02,
            "ratio {got} vs {want_ratio}"
        );
    }
}

#[test]
fn pd_attitude_poles_are_the_roots_of_s2_kd_s_kp_over_2() {
    // The forest's PD law without its integral term (with it the position loop is cubic).
    let s = Scenario::builtin("forest", &["controller.ki=0".to_string()]).unwrap();
    let c = &s.controller;
    assert_eq!(c.kind, ControllerKind::Pd);
    let r = analyse_scenario(&s, None).unwrap();
    assert_poles_near(
        &r.attitude_alone.poles,
        &quadratic(c.kd_att, c.kp_att / 2.0),
        0.02,
        "PD attitude",
    );
    assert_poles_near(
        &r.position_alone.as_ref().unwrap().poles,
        &quadratic(c.kd, c.kp),
        0.02,
        "PD position",
    );
}

#[test]
fn coupled_poles_approach_the_design_poles_when_the_loops_are_far_apart() {
    // Attitude 100× faster than the position loop: in continuous time the coupled poles
    // are the design ones.
    let s = sliding(100.0, 10.0, 2000.0, 3000.0);
    let hover = FlatOutput::hover(Vector3::from(s.mission.start));
    let r = analyse(&s.controller(), &s.vehicle_params(), &hover, "hover").unwrap();
    assert_eq!(r.verdict, Verdict::Stable, "{}", r.reason);
    assert_eq!(r.position.poles.len(), 6, "{:?}", r.poles);
    assert_eq!(r.attitude.poles.len(), 6, "{:?}", r.poles);
    assert_poles_near(
        &r.position.poles,
        &quadratic(10.0, 100.0),
        0.02,
        "coupled position",
    );
    assert_poles_near(
        &r.attitude.poles,
        &[Complex::new(-1000.0, 0.0), Complex::new(-3000.0, 0.0)],
        0.02,
        "coupled attitude",
    );
    // Sampled at the warehouse's 1 kHz, K T = 3: the loop that flies fails.
    let r = analyse_scenario(&s, None).unwrap();
    assert!(r.verdict.fails(), "{:?}: {}", r.verdict, r.reason);
    assert!(r.reason.contains("lower K = 3000"), "{}", r.reason);
}

#[test]
fn jacobian_has_the_tilt_coupling_and_the_position_feedback() {
    let s = sliding(100.0, 20.0, 80.0, 80.0);
    let v = s.vehicle_params();
    let a = jacobian(
        &s.controller(),
        &v,
        &FlatOutput::hover(Vector3::new(1.0, 1.0, 1.0)),
    );
    let g = v.gravity_mps2;
    // A pitch error c_y = θ tilts the thrust towards +x: ẍ = g θ; roll c_x towards −y.
    assert!((a[(3, 7)] - g).abs() < 1e-6 * g, "{}", a[(3, 7)]);
    assert!((a[(4, 6)] + g).abs() < 1e-6 * g, "{}", a[(4, 6)]);
    // The z loop is the position law itself: z̈ = −Kp e_z − Kd ė_z.
    assert!((a[(5, 2)] + 100.0).abs() < 1e-5, "{}", a[(5, 2)]);
    assert!((a[(5, 5)] + 20.0).abs() < 1e-5, "{}", a[(5, 5)]);
    // ṗ = v.
    for i in 0..3 {
        assert!((a[(i, i + 3)] - 1.0).abs() < 1e-9);
    }
}

#[test]
fn verdicts_and_reasons_of_seed_001s_gain_sets() {
    let r = analyse_scenario(&sliding(100.0, 10.0, 20.0, 20.0), None).unwrap();
    assert_eq!(r.verdict, Verdict::Unstable);
    assert!(
        r.reason
            .starts_with("position loop too fast for the attitude loop")
            && r.reason.contains("raise K = 20"),
        "{}",
        r.reason
    );
    assert!(r.poles.iter().any(|p| p.re > 0.1), "{:?}", r.poles);
    for (lambda, k) in [(0.0, 0.0), (5.0, 0.0)] {
        let r = analyse_scenario(&sliding(100.0, 10.0, lambda, k), None).unwrap();
        assert_eq!(r.verdict, Verdict::Unstable);
        assert!(r.reason.contains("raise λ and K above 0"), "{}", r.reason);
        assert!(r.position_alone.is_none());
    }
    let r = analyse_scenario(&warehouse(&[]), None).unwrap();
    assert_eq!(r.verdict, Verdict::Stable, "{}", r.reason);
    assert!((r.bandwidth_ratio.unwrap() - 4.0).abs() < 0.08);
    // Little damping in the position loop: Kd = 1 with Kp = 100 gives ζ ≈ 0.05.
    let r = analyse_scenario(&sliding(100.0, 1.0, 400.0, 400.0), None).unwrap();
    assert_eq!(r.verdict, Verdict::LightlyDamped, "{}", r.reason);
    assert!(r.reason.contains("position loop"), "{}", r.reason);
}

#[test]
fn integral_term_adds_three_states_and_stays_stable() {
    let r = analyse_scenario(&warehouse(&["controller.ki=300"]), None).unwrap();
    assert_eq!(r.jacobian.nrows(), 15);
    assert_eq!(r.position.poles.len() + r.attitude.poles.len(), 15);
    assert_ne!(r.verdict, Verdict::Unstable, "{}", r.reason);
    assert_eq!(r.position_alone.as_ref().unwrap().poles.len(), 9);
}

#[test]
fn step_response_settles_at_one_metre_when_stable_and_grows_when_not() {
    let r = analyse_scenario(&warehouse(&[]), None).unwrap();
    let s = r.step_response(r.step_duration(), 400);
    let last = *s.x_m.last().unwrap();
    assert!((last - 1.0).abs() < 1e-3, "{last}");
    assert_eq!(s.x_m[0], 0.0);
    // Critically damped position loop (double pole at −10): no overshoot to speak of.
    let peak = s.x_m.iter().copied().fold(f64::MIN, f64::max);
    assert!(peak < 1.02, "{peak}");
    let r = analyse_scenario(&sliding(100.0, 10.0, 20.0, 20.0), None).unwrap();
    let s = r.step_response(3.0, 300);
    let worst = s.x_m.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
    assert!(worst > 10.0, "{worst}");
    assert!(s.x_m.iter().all(|x| x.is_finite()));
}

#[test]
fn about_the_reference_needs_a_fixed_trajectory_and_a_valid_time() {
    let s = warehouse(&[]);
    let r = analyse_scenario(&s, Some(7.5)).unwrap();
    assert_eq!(r.verdict, Verdict::Stable, "{}", r.reason);
    assert!(r.about.contains("7.5"));
    assert!(matches!(
        analyse_scenario(&s, Some(f64::NAN)),
        Err(AnalysisError::BadTime(_))
    ));
    let forest = Scenario::builtin("forest", &[]).unwrap();
    assert!(matches!(
        analyse_scenario(&forest, Some(1.0)),
        Err(AnalysisError::PlannerReference)
    ));
}

//! Whole flights: physics and behaviour of the flight core.

mod support;

use nalgebra::Vector3;
use squat_core::dynamics::{Input, Plant, State, StepScheme};
use squat_core::scenario::{PRESETS, Scenario, preset};
use squat_core::sim::{Simulation, StopReason};
use support::load;

fn fly(s: &Scenario) -> Simulation {
    let mut sim = Simulation::new(s).unwrap_or_else(|e| panic!("{e}"));
    sim.run_to_end();
    sim
}

fn with_preset(name: &str, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = preset(name)
        .unwrap()
        .sets
        .iter()
        .map(|s| s.to_string())
        .collect();
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

#[test]
fn hover_holds_position_over_ten_seconds() {
    let s = load("warehouse", &["trajectory.kind=hover", "sim.duration=10"]);
    let sim = fly(&s);
    // Measured: exactly 0 (the hover is an exact equilibrium of the closed loop).
    let drift = (sim.state().p - Vector3::from(s.mission.start)).norm();
    assert!(drift <= 1e-12, "hover drifted {drift} m");
    assert!(sim.state().v.norm() <= 1e-12);
    assert_eq!(sim.stop_reason(), StopReason::Completed);
}

#[test]
fn euler_converges_to_rk4_as_dt_shrinks() {
    let s = load("warehouse", &[]);
    let v = s.vehicle_params();
    // Open-loop spin-up and tilt: a fixed input over 1 s.
    let input = Input {
        thrust_n: v.mass_kg * 11.0,
        moment_body_nm: Vector3::new(2e-4, -1e-4, 5e-5),
    };
    let run = |integ: StepScheme, dt: f64| {
        let plant = Plant::new(v.clone(), integ);
        let mut st = State::at_rest(Vector3::zeros());
        let n = (1.0 / dt).round() as usize;
        for _ in 0..n {
            st = plant.step(&st, &input, &Vector3::zeros(), dt);
        }
        st
    };
    let reference = run(StepScheme::Rk4, 1e-4);
    let mut last = f64::INFINITY;
    for dt in [1e-2, 5e-3, 2.5e-3, 1.25e-3] {
        let e = (run(StepScheme::Euler, dt).p - reference.p).norm();
        assert!(
            e < last * 0.6,
            "Euler error {e} at dt {dt} did not shrink (previous {last})"
        );
        last = e;
    }
    // RK4 at a coarse step is already far better than Euler at a fine one.
    let rk = (run(StepScheme::Rk4, 1e-2).p - reference.p).norm();
    assert!(rk < last, "rk4 {rk} vs euler {last}");
}

#[test]
fn warehouse_reaches_goal_with_mm_tracking() {
    let sim = fly(&load("warehouse", &[]));
    let sum = sim.summary(0.0);
    assert!(sum.reached_goal, "{}", sum.human());
    assert!(!sum.collided);
    // The legs keep 0.17 m from the stack (measured 0.1728 m).
    assert!(sum.min_clearance_m > 0.17, "{}", sum.min_clearance_m);
    // The mission asks for mm tracking (5e-3 m RMS); the ideal model achieves 3.5e-7 m
    // (measured), so the test holds it to 1e-6 m.
    assert!(
        sum.rms_position_error_m <= 1e-6,
        "RMS {}",
        sum.rms_position_error_m
    );
}

#[test]
fn warehouse_with_model_error_and_integral() {
    let sum = fly(&load("warehouse", &["sim.model_error=0.05"])).summary(0.0);
    // Without integral action the 5 % heavier plant sags by about 0.05 g / (1.05 Kp) =
    // 4.67 mm; measured RMS 4.88 mm (seed 001's point mass: 5.15 mm).
    assert!(
        (sum.rms_position_error_m - 4.9e-3).abs() < 0.3e-3,
        "5 % error: RMS {}",
        sum.rms_position_error_m
    );
    let with_i = fly(&load(
        "warehouse",
        &["sim.model_error=0.05", "controller.ki=300"],
    ))
    .summary(0.0);
    // Measured 0.40 mm RMS with ki = 300, and 25 µm at the end.
    assert!(
        with_i.rms_position_error_m <= 0.8e-3,
        "with integral: RMS {}",
        with_i.rms_position_error_m
    );
    assert!(
        with_i.final_position_error_m <= 1e-4,
        "{}",
        with_i.final_position_error_m
    );
}

#[test]
fn seed_sliding_preset_crashes_into_the_solid_floor_with_finite_numbers() {
    let s = Scenario::load(
        &support::repo("scenarios/warehouse.toml"),
        &with_preset("seed001-sliding", &[]),
    )
    .unwrap();
    let sim = fly(&s);
    let sum = sim.summary(0.0);
    assert_eq!(sim.stop_reason(), StopReason::Crashed, "{}", sum.human());
    assert!(sum.collided && !sum.reached_goal, "{}", sum.human());
    assert!(
        sum.first_collision_s
            .is_some_and(|t| (t - sim.time()).abs() < 1e-9)
    );
    // It ends at the floor, not through it: below floor + radius by at most one step.
    let floor = s.world.bounds_min[2] + s.vehicle.collision_radius
        - squat_core::sim::FLOOR_CONTACT_TOLERANCE_M;
    let z = sim.state().p.z;
    assert!(
        z < floor && z > floor - 0.05,
        "z = {z} m, floor at {floor} m"
    );
    assert_eq!(
        serde_json::to_value(&sum).unwrap()["stop_reason"],
        "crashed"
    );
    assert!(sim.state().is_finite());
    assert!(
        sim.telemetry()
            .iter()
            .all(|t| t.position_error_m.is_finite() && t.input.thrust_n.is_finite())
    );
    // The stable preset flies the same mission.
    let ok = fly(&Scenario::load(
        &support::repo("scenarios/warehouse.toml"),
        &with_preset("stable", &[]),
    )
    .unwrap())
    .summary(0.0);
    assert!(ok.reached_goal && !ok.diverged && !ok.collided);
}

#[test]
fn leaving_the_bounds_ends_the_flight_as_a_collision() {
    // (25, 5, 10, 10): the attitude loop is no faster than the position loop; the vehicle
    // swings out sideways before it reaches the floor.
    let s = load(
        "warehouse",
        &[
            "controller.kp=25",
            "controller.kd=5",
            "controller.lambda=10",
            "controller.k=10",
        ],
    );
    let sim = fly(&s);
    let sum = sim.summary(0.0);
    assert_eq!(sim.stop_reason(), StopReason::LeftBounds, "{}", sum.human());
    assert!(sum.collided);
    assert!(!sim.world().in_bounds(&sim.state().p));
    assert_eq!(
        serde_json::to_value(&sum).unwrap()["stop_reason"],
        "left_bounds"
    );
}

#[test]
fn every_preset_runs_without_panic_or_nan() {
    for p in PRESETS {
        let s = Scenario::load(
            &support::repo("scenarios/warehouse.toml"),
            &with_preset(p.name, &["sim.duration=5"]),
        )
        .unwrap();
        let sim = fly(&s);
        assert!(sim.state().is_finite(), "{}", p.name);
        let sum = sim.summary(0.0);
        assert!(sum.rms_position_error_m.is_finite(), "{}", p.name);
    }
}

#[test]
fn feedforward_cuts_error_on_aggressive_scenario() {
    let with = fly(&load("aggressive", &[])).summary(0.0);
    let without = fly(&load("aggressive", &["controller.feedforward=false"])).summary(0.0);
    assert!(
        with.max_speed_mps >= 4.0,
        "not aggressive: {} m/s",
        with.max_speed_mps
    );
    assert!(!with.diverged && !without.diverged);
    // Measured: 35.8 mm without, 0.093 mm with: a cut of 386×.
    assert!(
        with.rms_position_error_m <= 2e-4,
        "with feed-forward: RMS {}",
        with.rms_position_error_m
    );
    let ratio = without.rms_position_error_m / with.rms_position_error_m;
    assert!(
        ratio >= 100.0,
        "feed-forward only cut RMS by {ratio:.2}× ({} vs {})",
        without.rms_position_error_m,
        with.rms_position_error_m
    );
}

#[test]
fn lateral_acceleration_of_aggressive_reaches_one_g() {
    let sim = fly(&load("aggressive", &[]));
    let max_lat = sim
        .telemetry()
        .iter()
        .map(|s| s.reference.a.xy().norm())
        .fold(0.0, f64::max);
    assert!(max_lat >= 9.8, "peak lateral acceleration {max_lat} m/s²");
}

#[test]
fn two_runs_are_bit_identical() {
    let s = load(
        "warehouse",
        &[
            "sim.model_error=0.05",
            "sim.gust=[0.05, 0.05, 0.02]",
            "sim.duration=8",
        ],
    );
    let a = fly(&s);
    let b = fly(&s);
    assert_eq!(a.telemetry().len(), b.telemetry().len());
    for (x, y) in a.telemetry().iter().zip(b.telemetry()) {
        assert_eq!(x.state.p.map(f64::to_bits), y.state.p.map(f64::to_bits));
        assert_eq!(
            x.state.q.coords.map(f64::to_bits),
            y.state.q.coords.map(f64::to_bits)
        );
        assert_eq!(
            x.input.moment_body_nm.map(f64::to_bits),
            y.input.moment_body_nm.map(f64::to_bits)
        );
    }
}

#[test]
fn every_shipped_scenario_parses_and_flies_without_collision() {
    for entry in std::fs::read_dir(support::repo("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let s = Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
        // Every shipped scenario must build; planner scenarios fly their first 40 s here and
        // whole in their own tests.
        let mut sim = Simulation::new(&s).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        sim.run_until(sim.duration_hint().min(40.0));
        let sum = sim.summary(0.0);
        assert!(!sum.collided, "{}: collided", path.display());
        assert!(!sum.diverged, "{}: diverged", path.display());
    }
}

#[test]
fn wind_pushes_and_the_controller_holds() {
    let calm = fly(&load(
        "warehouse",
        &["trajectory.kind=hover", "sim.duration=5"],
    ))
    .summary(0.0);
    let windy = fly(&load(
        "warehouse",
        &[
            "trajectory.kind=hover",
            "sim.duration=5",
            "sim.wind=[0.2, 0.0, 0.0]",
        ],
    ))
    .summary(0.0);
    assert!(windy.max_position_error_m > calm.max_position_error_m + 1e-4);
    // Steady offset F / (m Kp) = 0.2 / (0.25·100) = 8 mm; measured within 1.2e-14 m of it.
    assert!(
        (windy.final_position_error_m - 0.008).abs() < 1e-9,
        "{}",
        windy.final_position_error_m
    );
}

#[test]
fn actuator_limits_are_respected_and_recorded() {
    let s = load(
        "warehouse",
        &[
            "vehicle.moment_max=[0.0004, 0.0004, 0.0004]",
            "sim.duration=10",
        ],
    );
    let sim = fly(&s);
    let sum = sim.summary(0.0);
    assert!(sum.max_moment_nm <= 0.0004 + 1e-15);
    assert!(sum.saturated_fraction > 0.0);
}

#[test]
fn recording_off_gives_the_same_flight_and_summary() {
    let s = load("warehouse", &["sim.duration=6", "sim.model_error=0.05"]);
    let full = fly(&s);
    let mut lean = Simulation::new(&s).unwrap();
    lean.set_recording(false);
    lean.run_to_end();
    assert!(lean.telemetry().is_empty());
    assert_eq!(
        full.state().p.map(f64::to_bits),
        lean.state().p.map(f64::to_bits)
    );
    let (a, b) = (full.summary(0.0), lean.summary(0.0));
    assert_eq!(
        a.rms_position_error_m.to_bits(),
        b.rms_position_error_m.to_bits()
    );
    assert_eq!(a.steps, b.steps);
    assert_eq!(
        lean.last_sample().map(|x| x.t_s),
        full.telemetry().last().map(|x| x.t_s)
    );
}

/// A summary-only flight skips clearance queries that cannot matter: its summary must
/// still be the recorded flight's bit for bit, with and without a collision, with wind.
#[test]
fn summary_only_gives_the_recorded_summary_bit_for_bit() {
    for sets in [
        &[][..],
        &["vehicle.collision_radius=0.4"][..],
        &[
            "sim.duration=12",
            "sim.model_error=0.05",
            "sim.wind=[0.1, 0, 0]",
            "sim.gust=[0.05, 0.05, 0]",
        ][..],
    ] {
        let s = load("warehouse", sets);
        let full = fly(&s);
        let mut lean = Simulation::new(&s).unwrap();
        lean.set_summary_only(true);
        lean.run_to_end();
        assert!(lean.telemetry().is_empty());
        let json = |sim: &Simulation| serde_json::to_string(&sim.summary(1.0)).unwrap();
        assert_eq!(json(&full), json(&lean), "{sets:?}");
        let (a, b) = (full.summary(1.0), lean.summary(1.0));
        assert_eq!(a.min_clearance_m.to_bits(), b.min_clearance_m.to_bits());
        assert_eq!(a.first_collision_s, b.first_collision_s);
        // The last step skipped its query: its bound lies below the exact clearance.
        let exact = full.telemetry().last().unwrap().clearance_m;
        assert!(lean.last_sample().unwrap().clearance_m < exact);
        if sets.len() == 1 {
            assert!(b.collided && b.min_clearance_m < 0.0, "{b:?}");
        }
    }
}

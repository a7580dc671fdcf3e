//! Every input that sets an amount of work or memory is refused before any work when it
//! asks for more than `squat_core::limits` allows, naming the key, the value and the limit; at the
//! limit it is accepted. The cases are the ones issue 13 found aborting or hanging.

mod support;

use std::path::Path;

use squat_core::limits;
use squat_core::scenario::{BUILTIN, Scenario};
use squat_core::sim::Simulation;

fn refused(name: &str, sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match Scenario::builtin(name, &sets) {
        Ok(_) => panic!("{name} {sets:?} was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_inputs_that_aborted_or_hung_are_refused_with_key_value_and_limit() {
    let limit = |l: &limits::Limit| format!("{} {}, over the limit of {}", "", l.name, l.max);
    for (name, sets, key, value, lim) in [
        (
            "warehouse",
            &["sim.duration=1e9"][..],
            "sim.duration",
            "1000000000",
            limits::CONTROLLER_STEPS,
        ),
        (
            "aggressive",
            &["trajectory.laps=1e9"],
            "trajectory.laps",
            "1000000000",
            limits::CONTROLLER_STEPS,
        ),
        (
            "warehouse",
            &["sim.dt=1e-12", "sim.controller_rate_hz=1e12"],
            "sim.controller_rate_hz",
            "1e12",
            limits::CONTROLLER_STEPS,
        ),
        (
            "warehouse",
            &["sim.dt=1e-12"],
            "sim.dt",
            "1e-12",
            limits::PLANT_SUBSTEPS,
        ),
        (
            "forest",
            &["world.random_forest.count=1000000000000"],
            "world.random_forest.count",
            "1000000000000",
            limits::OBSTACLES,
        ),
        (
            "trap",
            &["planner.guidance_cell_m=1e-3"],
            "planner.guidance_cell_m",
            "0.001",
            limits::GUIDANCE_CELLS,
        ),
        (
            "trap",
            &["planner.guidance_cell_m=0.01"],
            "planner.guidance_cell_m",
            "0.01",
            limits::GUIDANCE_CELLS,
        ),
        (
            "trap",
            &[
                "world.bounds_min=[-1e6,-1e6,-1e6]",
                "world.bounds_max=[1e6,1e6,1e6]",
            ],
            "world.bounds_max",
            "[1000000.0, 1000000.0, 1000000.0] (bounds_min [-1000000.0, -1000000.0, -1000000.0])",
            limits::GUIDANCE_CELLS,
        ),
        (
            "forest",
            &["planner.steps=100000"],
            "planner.steps",
            "100000",
            limits::PLANNER_STEPS,
        ),
        (
            "forest",
            &["planner.replan_period_s=1e-3"],
            "planner.replan_period_s",
            "0.001",
            limits::REPLANS,
        ),
        (
            "forest",
            &["planner.subknot_samples=100000"],
            "planner.subknot_samples",
            "100000",
            limits::SUBKNOT_SAMPLES,
        ),
        (
            "forest",
            &["planner.scp_max_iterations=1000000"],
            "planner.scp_max_iterations",
            "1000000",
            limits::PLANNER_ITERATIONS,
        ),
    ] {
        let e = refused(name, sets);
        assert!(
            e.contains(&format!("`{key}` = {value} asks for")),
            "{sets:?}: {e}"
        );
        assert!(e.contains(&limit(&lim)[1..]), "{sets:?}: {e}");
        // Attributed to the override that set the key.
        assert!(e.starts_with("--set "), "{sets:?}: {e}");
    }
}

#[test]
fn a_min_snap_through_2000_waypoints_is_refused() {
    let text = BUILTIN
        .iter()
        .find(|(n, _)| *n == "warehouse")
        .unwrap()
        .1
        .replace("durations = [15.0, 15.0]\n", "");
    let wps: Vec<String> = (0..2000)
        .map(|i| format!("[{:.4}, 9.5, 2.0]", 0.5 + 9.0 * i as f64 / 1999.0))
        .collect();
    let sets = vec![
        "trajectory.kind=min_snap".to_string(),
        format!("mission.waypoints=[{}]", wps.join(",")),
    ];
    let e = Scenario::from_toml(&text, "w.toml", &sets)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`mission.waypoints`") && e.contains("over the limit of 1000"),
        "{e}"
    );
    // 99 waypoints (100 segments, the limit) are accepted.
    let sets = vec![
        "trajectory.kind=min_snap".to_string(),
        format!(
            "mission.waypoints=[{}]",
            wps.iter()
                .step_by(21)
                .take(99)
                .cloned()
                .collect::<Vec<_>>()
                .join(",")
        ),
    ];
    Scenario::from_toml(&text, "w.toml", &sets).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn amounts_at_the_limit_are_accepted() {
    let steps = limits::CONTROLLER_STEPS.max as f64 / 1000.0;
    let s = Scenario::builtin("warehouse", &[format!("sim.duration={steps}")]).unwrap();
    assert_eq!(s.flight_steps(), limits::CONTROLLER_STEPS.max as f64);
    Scenario::builtin("warehouse", &["sim.dt=1e-6".into()]).unwrap();
    Scenario::builtin("forest", &["planner.steps=200".into()]).unwrap();
    Scenario::builtin("forest", &["world.random_forest.count=2000".into()]).unwrap();
    let e = Scenario::builtin("forest", &["world.random_forest.count=2001".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("over the limit of 2000"), "{e}");
    let many: Vec<String> = (0..1001).map(|_| "controller.kp=100".to_string()).collect();
    let e = Scenario::builtin("warehouse", &many)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`--set` = 1001 overrides asks for 1001 --set overrides"),
        "{e}"
    );
    Scenario::builtin("warehouse", &many[..1000]).unwrap();
}

#[test]
fn recorded_flights_have_their_own_limit() {
    let max_s = limits::RECORDED_STEPS.max as f64 / 1000.0;
    let ok = Scenario::builtin("warehouse", &[format!("sim.duration={max_s}")]).unwrap();
    ok.check_recordable().unwrap();
    let long = Scenario::builtin("warehouse", &["sim.duration=5000".into()]).unwrap();
    let e = long.check_recordable().unwrap_err().to_string();
    assert!(
        e.contains("`sim.duration` = 5000 asks for 5000000 recorded controller steps"),
        "{e}"
    );
}

#[test]
fn flight_duration_is_the_simulations_for_every_shipped_scenario() {
    for entry in std::fs::read_dir(support::repo("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        let s = Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
        let sim = Simulation::new(&s).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            s.flight_duration().seconds,
            sim.duration_hint(),
            "{}",
            path.display()
        );
    }
    let hover = Scenario::load(Path::new("warehouse"), &["trajectory.kind=hover".into()]).unwrap();
    assert_eq!(
        hover.flight_duration().seconds,
        Simulation::new(&hover).unwrap().duration_hint()
    );
}

#[test]
fn a_summary_only_flight_keeps_no_telemetry() {
    let s = Scenario::builtin("warehouse", &["sim.duration=2".into()]).unwrap();
    let mut sim = Simulation::new(&s).unwrap();
    sim.set_recording(false);
    sim.run_to_end();
    assert!(sim.telemetry().is_empty());
    let sum = sim.summary(0.0);
    // The final error comes from the last step even when nothing was recorded.
    let full = {
        let mut f = Simulation::new(&s).unwrap();
        f.run_to_end();
        f.summary(0.0)
    };
    assert_eq!(sum.final_position_error_m, full.final_position_error_m);
    assert!(sum.final_position_error_m > 0.0);
}

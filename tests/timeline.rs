//! Flights as recorded timelines: replay bit for bit, scrubbing, "fly from here", memory.

use squat_core::flight::{Action, Event, Flight, FlightRun, History, fly, step_of};
use squat_core::scenario::Scenario;
use squat_core::sim::{Sample, Simulation};
use squat_render::{SceneBuilder, SceneOptions, hud_from_frame, hud_from_sim};

fn scenario(name: &str, sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::builtin(name, &sets).unwrap()
}

/// Bit-for-bit equality of two telemetries (`{:?}` of an f64 round-trips its bits).
fn assert_same_telemetry(a: &[Sample], b: &[Sample]) {
    assert_eq!(a.len(), b.len(), "step counts differ");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(format!("{x:?}"), format!("{y:?}"), "step {i} differs");
    }
}

fn set(line: &str) -> Action {
    Action::set_lines([line]).unwrap()
}

#[test]
fn live_session_replays_bit_for_bit() {
    // A "GUI session": changes pushed while flying, at whatever step the flight is at.
    let s = scenario("warehouse", &["sim.duration=12"]);
    let mut live = FlightRun::new(Flight::new(s.clone())).unwrap();
    live.run_until(2.0);
    live.push_now(set("controller.kp=60")).unwrap();
    live.run_until(3.3);
    live.push_now(Action::Preset("gentle".into())).unwrap();
    live.push_now(set("sim.model_error=0.05")).unwrap();
    live.run_until(5.05);
    live.push_now(set("controller.feedforward=false")).unwrap();
    live.push_now(set("sim.wind=[0.2, -0.1, 0]")).unwrap();
    live.push_now(Action::Caption {
        text: "display only".into(),
        duration_s: 1.0,
    })
    .unwrap();
    live.run_until(8.0);
    live.push_now(set("controller.kind=pd")).unwrap();
    // A key that cannot change while flying is not a live change at all.
    assert!(Action::set_lines(["mission.goal=[1, 1, 1]"]).is_err());
    assert!(live.push_now(set("controller.kd=nan")).is_err());
    live.run_to_end();
    let recorded = live.flight().clone();
    assert_eq!(recorded.events.len(), 7);
    let live_history = live.into_history();

    // Replayed headlessly from scenario + events.
    let (replayed, _) = fly(recorded.clone()).unwrap();
    assert_same_telemetry(&live_history.samples, &replayed.samples);

    // The changes did something: without them the flight differs after 2 s.
    let (plain, _) = fly(Flight::new(s)).unwrap();
    let k = step_of(2.0, recorded.period_s()) as usize;
    // The change applies before step k: step k is the first that differs.
    assert_same_telemetry(&plain.samples[..k], &replayed.samples[..k]);
    assert_ne!(
        format!("{:?}", plain.samples[k]),
        format!("{:?}", replayed.samples[k])
    );
}

#[test]
fn a_preset_event_at_step_zero_equals_the_preset_in_the_scenario() {
    let base = scenario("warehouse", &["sim.duration=6"]);
    let with_event = Flight::new(base).with_events([Event {
        step: 0,
        action: Action::Preset("gentle".into()),
    }]);
    let (a, _) = fly(with_event).unwrap();
    let preset: Vec<String> = squat_core::scenario::preset("gentle")
        .unwrap()
        .sets
        .iter()
        .map(|s| s.to_string())
        .chain(["sim.duration=6".to_string()])
        .collect();
    let mut sim = Simulation::new(&Scenario::builtin("warehouse", &preset).unwrap()).unwrap();
    sim.run_to_end();
    assert_same_telemetry(&a.samples, sim.telemetry());
}

/// Scrubbing: the scene and HUD built from the history at t equal those of a fresh
/// simulation stopped at t.
fn check_scrub(s: &Scenario, times: &[f64]) -> History {
    let (history, _) = fly(Flight::new(s.clone())).unwrap();
    let opts = SceneOptions::default();
    for &t in times {
        let mut sim = Simulation::new(s).unwrap();
        sim.run_until(t);
        let fresh = SceneBuilder::new().build(&sim, &opts);
        let frame = history.frame_at(t);
        assert_eq!(frame.step, sim.steps(), "t = {t}");
        let scrubbed = SceneBuilder::new().build_frame(&frame, &opts);
        assert_eq!(scrubbed, fresh, "scene at t = {t}");
        assert_eq!(hud_from_frame(&frame), hud_from_sim(&sim), "HUD at t = {t}");
        assert_same_telemetry(frame.telemetry, sim.telemetry());
    }
    history
}

#[test]
fn scrubbing_a_fixed_trajectory_shows_the_flight_as_it_was() {
    let s = scenario("warehouse", &["sim.duration=10"]);
    let h = check_scrub(&s, &[0.0, 0.0004, 1.0, 3.7, 9.999, 10.0]);
    // Backwards after forwards (scrubbed to the end first): the history is not consumed,
    // the frame at 3.7 s is still the flight's at 3.7 s.
    let opts = SceneOptions::default();
    let _ = SceneBuilder::new().build_frame(&h.frame_at(10.0), &opts);
    let back = h.frame_at(3.7);
    let mut sim = Simulation::new(&s).unwrap();
    sim.run_until(3.7);
    assert_eq!(back.step, sim.steps());
    assert_eq!(
        SceneBuilder::new().build_frame(&back, &opts),
        SceneBuilder::new().build(&sim, &opts)
    );
    assert_ne!(
        SceneBuilder::new().build_frame(&back, &opts),
        SceneBuilder::new().build_frame(&h.frame_at(1.0), &opts),
        "frames at 1 s and 3.7 s are alike: the comparison shows nothing"
    );
}

#[test]
fn scrubbing_a_planner_flight_shows_its_plan_and_known_obstacles_then() {
    let s = scenario("forest", &["sim.duration=14"]);
    let h = check_scrub(&s, &[0.0, 0.5, 0.51, 4.0, 7.25, 13.0]);
    // The plans and the known obstacles did change over the flight.
    assert!(h.plans.len() > 10, "{} plans", h.plans.len());
    let known = |t: f64| {
        h.frame_at(t)
            .preview
            .unwrap()
            .known_obstacles
            .iter()
            .filter(|k| **k)
            .count()
    };
    assert!(
        known(13.0) > known(0.5),
        "{} vs {}",
        known(13.0),
        known(0.5)
    );
}

#[test]
fn fly_from_here_equals_a_flight_with_the_change_at_that_time() {
    let s = scenario("aggressive", &["sim.duration=8"]);
    let original = Flight::new(s.clone()).with_events([Event {
        step: step_of(1.0, 0.001),
        action: set("controller.kd=15"),
    }]);
    let (a, _) = fly(original.clone()).unwrap();
    let t = 4.2;
    let step = a.step_at(t);
    let restarted = original.fly_from(step, [set("controller.feedforward=false")]);
    let (b, _) = fly(restarted).unwrap();
    // Up to the restart it is the recorded flight, bit for bit, and it starts from the
    // recorded state.
    assert_same_telemetry(&a.samples[..step as usize], &b.samples[..step as usize]);
    assert_eq!(a.state_at_step(step), b.state_at_step(step));
    // It equals a flight written with the change at that time.
    let written = Flight::new(s).with_events([
        Event {
            step: step_of(1.0, 0.001),
            action: set("controller.kd=15"),
        },
        Event {
            step: step_of(4.2, 0.001),
            action: set("controller.feedforward=false"),
        },
    ]);
    let (c, _) = fly(written).unwrap();
    assert_same_telemetry(&b.samples, &c.samples);
    // And the change matters: without feed-forward the figure-eight is tracked worse.
    let rms = |h: &History| {
        let e: Vec<f64> = h.samples[step as usize..]
            .iter()
            .map(|s| s.position_error_m)
            .collect();
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    };
    eprintln!(
        "feed-forward off/on: {:.3e} / {:.3e} m = {:.0}×",
        rms(&b),
        rms(&a),
        rms(&b) / rms(&a)
    );
    // About 430× (2.4 cm against 0.056 mm).
    assert!(rms(&b) > 100.0 * rms(&a), "{} vs {}", rms(&b), rms(&a));
}

#[test]
fn history_costs_well_under_a_kilobyte_per_step() {
    for (name, sets) in [
        ("warehouse", vec![]),
        ("forest", vec!["sim.duration=20"]),
        ("forest", vec!["sim.duration=8", "planner.model=quadrotor"]),
    ] {
        let (h, _) = fly(Flight::new(scenario(name, &sets))).unwrap();
        let b = h.bytes_per_step();
        println!(
            "{name} {sets:?}: {} steps, {} plans, {:.0} bytes per step (Sample {} bytes)",
            h.steps(),
            h.plans.len(),
            b,
            std::mem::size_of::<Sample>()
        );
        assert!(b < 700.0, "{name}: {b} bytes per step");
        // Without a planner a step costs its sample and nothing more (plans cost 180–220
        // bytes a step on top in the forest).
        if sets.is_empty() {
            let sample = std::mem::size_of::<Sample>() as f64;
            assert!(
                b < sample + 1.0,
                "{name}: {b} bytes per step, a sample is {sample}"
            );
        }
    }
}

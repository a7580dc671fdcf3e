//! The loop analysis against whole simulated flights, and `squat analyse`.

mod support;

use squat_core::analysis::{Verdict, analyse_scenario};
use squat_core::scenario::{PRESETS, Scenario, overrides_with_preset};
use squat_core::sim::{Simulation, StopReason};
use support::{assert_no_temporaries, ok, read_json, refused, scratch, squat, stdout};

/// Fly the whole warehouse mission: did it fail (diverge, crash, leave the bounds, miss
/// the goal)?
fn flight_fails(s: &Scenario) -> (bool, String) {
    let mut sim = Simulation::new(s).unwrap();
    sim.set_recording(false);
    sim.run_to_end();
    let sum = sim.summary(0.0);
    let failed = sim.stop_reason() != StopReason::Completed || !sum.reached_goal;
    (
        failed,
        format!(
            "{:?} at {:.2} s, max error {:.3e} m",
            sim.stop_reason(),
            sim.time(),
            sum.max_position_error_m
        ),
    )
}

#[test]
fn verdict_matches_the_flight_for_every_preset_on_the_warehouse() {
    for p in PRESETS {
        let sets = overrides_with_preset(Some(p.name), &[]).unwrap();
        let s = Scenario::builtin("warehouse", &sets).unwrap();
        let r = analyse_scenario(&s, None).unwrap();
        let (failed, how) = flight_fails(&s);
        assert_eq!(
            r.verdict == Verdict::Unstable,
            failed,
            "{}: verdict {:?} ({}) but the flight {how}",
            p.name,
            r.verdict,
            r.reason
        );
    }
}

#[test]
fn verdict_matches_the_flight_on_a_grid_of_gain_sets() {
    let mut cases: Vec<Vec<String>> = Vec::new();
    for kp in [25.0_f64, 100.0] {
        for zeta in [0.5, 1.0] {
            let kd = 2.0 * zeta * kp.sqrt();
            for lambda in [10.0, 20.0, 40.0, 80.0, 160.0] {
                for k in [10.0, 40.0, 160.0] {
                    cases.push(vec![
                        "controller.kind=sliding".into(),
                        format!("controller.kp={kp}"),
                        format!("controller.kd={kd}"),
                        format!("controller.lambda={lambda}"),
                        format!("controller.k={k}"),
                    ]);
                }
            }
        }
    }
    for (kp_att, kd_att) in [(50.0, 5.0), (250.0, 50.0), (2500.0, 100.0), (400.0, 10.0)] {
        for (kp, kd) in [(25.0, 10.0), (100.0, 20.0)] {
            cases.push(vec![
                "controller.kind=pd".into(),
                format!("controller.kp={kp}"),
                format!("controller.kd={kd}"),
                format!("controller.kp_att={kp_att}"),
                format!("controller.kd_att={kd_att}"),
            ]);
        }
    }
    assert!(cases.len() >= 50);
    let mut unstable = 0;
    let mut undecided = Vec::new();
    let mut mismatches = Vec::new();
    for sets in &cases {
        let mut sets = sets.clone();
        sets.push("sim.duration=60".into());
        let s = Scenario::builtin("warehouse", &sets).unwrap();
        let r = analyse_scenario(&s, None).unwrap();
        let worst = r.poles.iter().map(|p| p.re).fold(f64::MIN, f64::max);
        let (grows, how) = error_grows(&s);
        unstable += usize::from(r.verdict == Verdict::Unstable);
        eprintln!(
            "{:?}: {:?} (max Re {worst:.3}), flight {how}",
            &sets[1..5],
            r.verdict
        );
        if worst.abs() < UNDECIDED_RATE {
            undecided.push(format!("{sets:?}"));
        } else if (r.verdict == Verdict::Unstable) != grows {
            mismatches.push(format!("{sets:?}: {:?} ({}) vs {how}", r.verdict, r.reason));
        }
    }
    assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
    assert!(undecided.len() <= 2, "{undecided:?}");
    // The grid has both outcomes.
    assert!(unstable >= 10 && unstable <= cases.len() - 10, "{unstable}");
}

/// A sustained error above this in the hover after the mission is a limit cycle, m: 10×
/// the largest a stable set of the grid keeps over 50–60 s (4.0e-6 m; the old 1 cm was
/// 2500× above it).
const LIMIT_CYCLE_M: f64 = 4e-5;

/// Poles this close to the imaginary axis (rad/s) neither grow nor decay measurably in a
/// 60 s flight; the grid comparison leaves them out (and requires them to be rare).
const UNDECIDED_RATE: f64 = 0.02;

/// Fly the warehouse mission (30 s) and 30 s of hover at the goal: does the error grow?
/// Unstable loops end the flight (diverged, crashed, left the bounds), or their largest
/// error over 50–60 s exceeds that over 40–50 s (nothing excites them after 30 s, so a
/// stable loop's error only decays), or they settle into an oscillation that the actuator
/// limits hold at more than [`LIMIT_CYCLE_M`] (stable sets here stay below 4.1e-6 m).
fn error_grows(s: &Scenario) -> (bool, String) {
    let mut sim = Simulation::new(s).unwrap();
    sim.set_recording(false);
    sim.run_until(40.0);
    let max_in = |sim: &mut Simulation, until: f64| {
        let mut m: f64 = 0.0;
        while !sim.is_finished() && sim.time() < until - 1e-9 {
            sim.step();
            m = m.max(sim.last_sample().map_or(0.0, |x| x.position_error_m));
        }
        m
    };
    let e1 = max_in(&mut sim, 50.0);
    let e2 = max_in(&mut sim, 60.0);
    let stop = sim.stop_reason();
    let ended_badly = !matches!(stop, StopReason::Completed | StopReason::Running);
    (
        ended_badly || (e2 > e1 && e2 > 1e-9) || e2 > LIMIT_CYCLE_M,
        format!(
            "{stop:?} at {:.2} s, max error 40–50 s {e1:.2e} m, 50–60 s {e2:.2e} m",
            sim.time()
        ),
    )
}

/// The value of `squat analyse`'s verdict line (the line itself: `contains("STABLE")`
/// would also pass on "UNSTABLE").
fn verdict(text: &str) -> Option<&str> {
    text.lines()
        .find_map(|l| l.strip_prefix("verdict"))
        .map(str::trim)
}

#[test]
fn analyse_prints_the_verdict_and_writes_json_atomically() {
    let dir = scratch("analyse");
    let json = dir.join("loops.json");
    let out = ok(squat()
        .args([
            "analyse",
            "warehouse",
            "--preset",
            "seed001-sliding",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap());
    let text = stdout(&out);
    assert_eq!(verdict(&text), Some("UNSTABLE"), "{text}");
    assert!(
        text.contains("position loop too fast for the attitude loop")
            && text.contains("raise K = 20"),
        "{text}"
    );
    let v = read_json(&json);
    assert_eq!(v["verdict"], "unstable");
    assert_eq!(v["poles"].as_array().unwrap().len(), 12);
    assert!(v["bandwidth_ratio"].as_f64().unwrap() > 0.9);
    assert_no_temporaries(&dir);

    let out = ok(squat().args(["analyse", "warehouse"]).output().unwrap());
    let text = stdout(&out);
    assert_eq!(verdict(&text), Some("STABLE"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn analyse_exit_codes() {
    // Bad input: 2.
    for args in [
        vec!["analyse", "warehouse", "--preset", "nope"],
        vec!["analyse", "no/such/file.toml"],
        vec!["analyse", "warehouse", "--set", "controller.kp=-1"],
        vec!["analyse", "forest", "--at", "3"],
        vec!["analyse", "warehouse", "--at", "nan"],
    ] {
        let out = squat().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!out.stderr.is_empty());
    }
    // A report that cannot be written is refused before the analysis: 2.
    let out = squat()
        .args(["analyse", "warehouse", "--json", "/no/such/dir/x.json"])
        .output()
        .unwrap();
    refused(&out, "x.json", &"--json /no/such/dir/x.json");
}

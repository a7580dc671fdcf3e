//! `squat tune`: from seed 001's unstable gains on the warehouse at 5 % model error it finds
//! a stable set within 20 % of the best cell of a 20 × 20 sweep over the same box, and the
//! tuned scenario flies it under `squat run`.

mod support;

use support::{ok, read, read_json, refused, scratch, squat, stdout};

const BASE: [&str; 5] = [
    "warehouse",
    "--preset",
    "seed001-sliding",
    "--set",
    "sim.model_error=0.05",
];

#[test]
fn tuning_seed001_gains_reaches_the_best_cell_of_a_sweep() {
    let dir = scratch("box");
    // The 20 × 20 sweep over λ, K ∈ [10, 200].
    let csv = dir.join("sweep.csv");
    let json = dir.join("sweep.json");
    ok(squat()
        .arg("sweep")
        .args(BASE)
        .args([
            "--grid",
            "controller.lambda=10..200:20",
            "--grid",
            "controller.k=10..200:20",
            "--quiet",
            "--out",
        ])
        .arg(&csv)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap());
    let j = read_json(&json);
    let best = &j["points"][j["best_grid_point"].as_u64().unwrap() as usize];
    assert_eq!(best["success_rate"], 1.0);
    let best_rms = best["metric"]["mean"].as_f64().unwrap();
    // The start, λ = K = 20, is a crossed-out cell of that map.
    let start = j["points"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["values"]["controller.lambda"] == 20.0 && p["values"]["controller.k"] == 20.0)
        .unwrap();
    assert_eq!(start["success_rate"], 0.0);

    let tuned = dir.join("tuned.toml");
    let out = ok(squat()
        .arg("tune")
        .args(BASE)
        .args([
            "--params",
            "controller.lambda,controller.k",
            "--bounds",
            "controller.lambda=10..200",
            "--bounds",
            "controller.k=10..200",
            "--budget",
            "60",
            "--out",
        ])
        .arg(&tuned)
        .output()
        .unwrap());
    let text = stdout(&out);
    assert!(
        text.contains("start:") && text.contains("(infeasible)"),
        "{text}"
    );
    assert!(text.contains("result:"), "{text}");

    // The tuned scenario flies, stably, with an RMS error within 20 % of the best cell.
    let summary = dir.join("run.json");
    ok(squat()
        .arg("run")
        .arg(&tuned)
        .arg("--quiet")
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .unwrap());
    let s = read_json(&summary);
    assert_eq!(s["diverged"], false);
    assert_eq!(s["collided"], false);
    let rms = s["rms_position_error_m"].as_f64().unwrap();
    assert!(
        rms <= 1.2 * best_rms,
        "tuned RMS {rms:.4e} vs best cell {best_rms:.4e}"
    );
    // The file keeps the preset's other gains and the model error.
    let toml = read(&tuned);
    assert!(toml.contains("model_error = 0.05"), "{toml}");
    assert!(toml.contains("kd = 10.0"), "{toml}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn robust_tuning_over_samples_beats_its_start() {
    let dir = scratch("robust");
    let tuned = dir.join("t.toml");
    let out = ok(squat()
        .args([
            "tune",
            "warehouse",
            "--set",
            "sim.duration=8",
            "--set",
            "controller.kp=20",
            "--params",
            "controller.kp",
            "--bounds",
            "controller.kp=5..300",
            "--samples",
            "3",
            "--vary",
            "sim.model_error=uniform(0.02,0.08)",
            "--objective",
            "p90",
            "--budget",
            "25",
            "--out",
        ])
        .arg(&tuned)
        .output()
        .unwrap());
    let text = stdout(&out);
    let metric = |line: &str| -> f64 {
        let l = text
            .lines()
            .skip_while(|l| !l.starts_with(line))
            .nth(1)
            .unwrap();
        l.split_whitespace()
            .nth(2)
            .unwrap()
            .trim_end_matches(';')
            .parse()
            .unwrap()
    };
    let (start, result) = (metric("start:"), metric("result:"));
    // The error falls as 1/Kp under model error: the tuned Kp is much larger, the p90 smaller.
    // About 14× smaller (0.028 → 0.0020 m); "better than half" let a tuner that barely
    // moved pass.
    eprintln!(
        "robust tuning: p90 {start} → {result} ({:.1}×)",
        start / result
    );
    assert!(result < start / 5.0, "{start} → {result}\n{text}");
    assert!(read(&tuned).contains("[controller]"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_tuning_flags_exit_2() {
    let dir = scratch("bad");
    let out = dir.join("t.toml");
    for (extra, needle) in [
        (vec!["--params", "controller.nope"], "--params"),
        (vec!["--params", "controller.kind"], "--params"),
        (
            vec![
                "--params",
                "controller.kp",
                "--bounds",
                "controller.kp=5..1",
            ],
            "--bounds",
        ),
        (
            vec![
                "--params",
                "controller.kp",
                "--bounds",
                "controller.kd=1..5",
            ],
            "--bounds",
        ),
        (
            vec![
                "--params",
                "controller.kp",
                "--bounds",
                "controller.kp=-5..1",
            ],
            "--bounds",
        ),
        (vec!["--params", "controller.ki"], "--bounds"),
        (
            vec!["--params", "controller.kp", "--budget", "1"],
            "--budget",
        ),
        (
            vec!["--params", "controller.kp", "--objective", "max"],
            "--objective",
        ),
        (
            vec![
                "--params",
                "controller.kp",
                "--vary",
                "sim.model_error=uniform(1,0)",
            ],
            "--vary",
        ),
        (
            vec!["--params", "controller.kp", "--metric", "stop_reason"],
            "--metric",
        ),
    ] {
        let o = squat()
            .args(["tune", "warehouse", "--out"])
            .arg(&out)
            .args(&extra)
            .output()
            .unwrap();
        refused(&o, needle, &extra);
        assert!(!out.exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// On the Crazyflie (rotors, sensors, estimator, latency) the tuning landscape is a valley:
/// `squat tune` over Kp and Kd in the default box (the scenario's values ÷ 10 to × 10)
/// ends strictly inside it, not within 5 % of a bound on a log scale, and its gains fly.
#[test]
fn tuning_the_crazyflie_ends_inside_the_valley() {
    let dir = scratch("crazyflie");
    let tuned = dir.join("t.toml");
    ok(squat()
        .args([
            "tune",
            "crazyflie",
            "--params",
            "controller.kp,controller.kd",
            "--budget",
            "80",
            "--quiet",
            "--out",
        ])
        .arg(&tuned)
        .output()
        .unwrap());
    let s = squat_core::scenario::Scenario::load(&tuned, &[]).unwrap();
    let base = squat_core::scenario::Scenario::builtin("crazyflie", &[]).unwrap();
    for (name, got, start) in [
        ("kp", s.controller.kp, base.controller.kp),
        ("kd", s.controller.kd, base.controller.kd),
    ] {
        let (lo, hi) = ((start / 10.0).ln(), (start * 10.0).ln());
        let u = (got.ln() - lo) / (hi - lo);
        assert!(
            (0.05..=0.95).contains(&u),
            "{name} = {got} sits at {u:.3} of its log box"
        );
    }
    let mut sim = squat_core::sim::Simulation::new(&s).unwrap();
    sim.run_to_end();
    let sum = sim.summary(0.0);
    assert!(sum.reached_goal && !sum.collided, "{}", sum.human());
    // Better than the scenario's own gains (5.2 mm RMS there).
    assert!(
        sum.rms_position_error_m < 5.2e-3,
        "{}",
        sum.rms_position_error_m
    );
}

//! Hostile inputs to `squat tune` (issue 26): `--out` reserved before any flight and never
//! the scenario tuned, duplicate `--bounds`, spaces in `--params`, and SIGTERM writing the
//! best values so far with exit status 130.

use super::support::*;

use std::path::Path;
use std::process::Output;

fn tune(dir: &Path, args: &[&str]) -> Output {
    squat()
        .current_dir(dir)
        .args([
            "tune",
            "s.toml",
            "--set",
            "sim.duration=0.5",
            "--budget",
            "4",
            "-q",
        ])
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn bad_outputs_and_duplicate_bounds_are_refused_before_any_flight() {
    let dir = scratch("tune", "refused");
    scenario_in(&dir);
    let before = std::fs::read(dir.join("s.toml")).unwrap();
    for (args, says) in [
        (
            vec!["--params", "controller.kp", "--out", "s.toml"],
            "also an input",
        ),
        (
            vec!["--params", "controller.kp", "--out", "./s.toml"],
            "also an input",
        ),
        (
            vec!["--params", "controller.kp", "--out", "/proc/t.toml"],
            "--out",
        ),
        (
            vec!["--params", "controller.kp", "--out", "/no/such/dir/t.toml"],
            "--out",
        ),
        (
            vec![
                "--params",
                "controller.kp",
                "--bounds",
                "controller.kp=1..10",
                "--bounds",
                "controller.kp=50..100",
                "--out",
                "t.toml",
            ],
            "given twice",
        ),
    ] {
        let o = tune(&dir, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(std::fs::read(dir.join("s.toml")).unwrap(), before);
        assert_eq!(entries(&dir), ["s.toml"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn params_with_spaces_after_the_commas_are_the_keys() {
    let dir = scratch("tune", "spaces");
    scenario_in(&dir);
    let o = tune(
        &dir,
        &[
            "--params",
            "controller.kp, controller.kd",
            "--bounds",
            "controller.kd=5..40",
            "--out",
            "t.toml",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(entries(&dir), ["s.toml", "t.toml"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM during a long tuning: exit 130 and the best values so far in `--out` (it used
/// to exit 1 with nothing written).
#[test]
fn sigterm_writes_the_best_so_far_and_exits_130() {
    for wait_ms in [2000u64, 5000, 15_000, 40_000] {
        let dir = scratch("tune", &format!("sigterm-{wait_ms}"));
        scenario_in(&dir);
        let mut cmd = squat();
        cmd.current_dir(&dir).args([
            "tune",
            "s.toml",
            "--params",
            "controller.kp,controller.kd",
            // Long enough to be stopped: without samples the tune converges in 2 s.
            "--budget",
            "2000",
            "--vary",
            "sim.model_error=uniform(0,0.05)",
            "--samples",
            "50",
            "-q",
            "--out",
            "t.toml",
        ]);
        let start = std::time::Instant::now();
        let wait = std::time::Duration::from_millis(wait_ms);
        let (out, took) = signal_when(cmd, "-TERM", || start.elapsed() >= wait);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(130), "{err}");
        // The partial outputs are written within 0.5 s of the signal.
        assert!(
            took < std::time::Duration::from_millis(500),
            "exited {took:?} after the signal"
        );
        if !dir.join("t.toml").exists() {
            // Stopped before the start was scored: nothing to write.
            assert!(err.contains("nothing written"), "{err}");
            assert_eq!(entries(&dir), ["s.toml"]);
            std::fs::remove_dir_all(&dir).ok();
            continue;
        }
        assert!(err.contains("best so far"), "{err}");
        let tuned = std::fs::read_to_string(dir.join("t.toml")).unwrap();
        assert!(tuned.starts_with("# Tuned by `squat tune`"), "{tuned}");
        // What was written flies.
        let o = squat()
            .current_dir(&dir)
            .args(["run", "t.toml", "--set", "sim.duration=0.5", "-q"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(entries(&dir), ["s.toml", "t.toml"]);
        std::fs::remove_dir_all(&dir).ok();
        return;
    }
    panic!("the start was never scored before the signal, even after 40 s");
}

/// Negative numbers to `tune`'s numeric flags name the flag, before any flight.
#[test]
fn negative_numbers_name_their_flag() {
    let dir = scratch("tune", "negative");
    scenario_in(&dir);
    for (args, flag) in [
        (vec!["--budget", "-1"], "--budget"),
        (vec!["--samples", "-1"], "--samples"),
        (vec!["--seed", "-1"], "--seed"),
    ] {
        let mut all = vec!["--params", "controller.kp", "--out", "t.toml"];
        all.extend(args.iter().copied());
        let o = tune(&dir, &all);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag) && !err.contains("unexpected argument"),
            "{args:?}: {err}"
        );
        assert_eq!(entries(&dir), ["s.toml"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

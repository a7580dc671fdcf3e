//! The `squat` binary: exit codes, files written atomically, help.

mod support;

use std::process::Command;

use support::{assert_no_temporaries, names, ok, read, read_json, scratch, squat, stderr, stdout};

#[test]
fn run_writes_summary_and_csv() {
    let dir = scratch("run");
    let json = dir.join("s.json");
    let csv = dir.join("t.csv");
    ok(squat()
        .args([
            "run",
            "scenarios/warehouse.toml",
            "--set",
            "sim.duration=3",
            "--quiet",
            "--summary-json",
        ])
        .arg(&json)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap());
    let v = read_json(&json);
    for key in [
        "reached_goal",
        "collided",
        "min_clearance_m",
        "rms_position_error_m",
        "max_position_error_m",
        "final_position_error_m",
        "max_attitude_error_rad",
        "max_thrust_n",
        "max_moment_nm",
        "saturated_fraction",
        "sim_time_s",
        "wall_time_s",
        "steps",
    ] {
        assert!(v.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(v["steps"].as_u64(), Some(3000));
    let rows = read(&csv).lines().count();
    assert_eq!(rows, 3001);
    assert_no_temporaries(&dir);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    let dir = scratch("bad");
    let json = dir.join("s.json");
    for args in [
        vec![
            "run",
            "scenarios/warehouse.toml",
            "--set",
            "vehicle.mass=-1",
        ],
        vec![
            "run",
            "scenarios/warehouse.toml",
            "--set",
            "controller.nope=1",
        ],
        vec!["run", "scenarios/warehouse.toml", "--preset", "nope"],
        vec!["run", "no-such-file.toml"],
    ] {
        let out = squat()
            .args(&args)
            .arg("--summary-json")
            .arg(&json)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!stderr(&out).is_empty());
        assert!(!json.exists(), "{args:?} wrote a file");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn help_lists_every_flag() {
    let out = squat().args(["run", "--help"]).output().unwrap();
    let text = stdout(&out);
    for flag in ["--set", "--preset", "--csv", "--summary-json"] {
        assert!(text.contains(flag), "{flag} missing from help");
    }
}

#[test]
fn builtin_scenario_by_name() {
    ok(squat()
        .args(["run", "warehouse", "--set", "sim.duration=1", "--quiet"])
        .output()
        .unwrap());
}

/// Summary JSON without the fields that measure the machine (wall time and its ratios).
fn strip_timing(mut v: serde_json::Value) -> serde_json::Value {
    if let Some(o) = v.as_object_mut() {
        o.retain(|k, _| {
            !k.starts_with("wall") && k != "real_time_factor" && !k.starts_with("solve_ms")
        });
    }
    v
}

fn run_json(dir: &std::path::Path, name: &str, args: &[&str]) -> serde_json::Value {
    let json = dir.join(name);
    ok(squat()
        .arg("run")
        .args(args)
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap());
    read_json(&json)
}

#[test]
fn compare_set_flies_two_flights_equal_to_two_separate_runs() {
    let dir = scratch("ab");
    for (a_args, b_extra) in [
        (
            vec!["aggressive", "--set", "sim.duration=6"],
            vec!["--set", "controller.feedforward=false"],
        ),
        (
            vec!["forest", "--set", "sim.duration=8"],
            vec!["--set", "planner.snap_weight=1.0"],
        ),
    ] {
        let compare: Vec<&str> = b_extra
            .chunks(2)
            .flat_map(|c| ["--compare-set", c[1]])
            .collect();
        let both = run_json(
            &dir,
            "ab.json",
            &[&a_args[..], &compare[..], &["--quiet"]].concat(),
        );
        let a = run_json(&dir, "a.json", &[&a_args[..], &["--quiet"]].concat());
        let b = run_json(
            &dir,
            "b.json",
            &[&a_args[..], &b_extra[..], &["--quiet"]].concat(),
        );
        assert_eq!(strip_timing(both["a"].clone()), strip_timing(a.clone()));
        assert_eq!(strip_timing(both["b"].clone()), strip_timing(b.clone()));
        assert_ne!(a["rms_position_error_m"], b["rms_position_error_m"]);
        assert_eq!(both["b_label"], b_extra[1]);
    }
    // The printed table puts both side by side and marks the better value.
    let out = squat()
        .args([
            "run",
            "aggressive",
            "--set",
            "sim.duration=6",
            "--compare-set",
            "controller.feedforward=false",
        ])
        .output()
        .unwrap();
    let text = stdout(&out);
    assert!(text.contains("A: aggressive"), "{text}");
    assert!(text.contains("B: controller.feedforward=false"), "{text}");
    let rms = text
        .lines()
        .find(|l| l.starts_with("RMS position error") && l.contains('*'))
        .unwrap_or_else(|| panic!("{text}"));
    // Feed-forward on (A) tracks the figure-eight better: the mark is on A's value.
    let first = rms.split_whitespace().nth(3).unwrap();
    assert!(first.ends_with('*'), "{rms}");
    // A bad compare line is bad input: exit 2, nothing written.
    let json = dir.join("bad.json");
    let out = squat()
        .args([
            "run",
            "warehouse",
            "--compare-set",
            "controller.kp=-3",
            "--summary-json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    support::refused(&out, "controller.kp", &"--compare-set");
    assert!(!json.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_second_output_keeps_the_first_and_exits_2_before_flying() {
    let dir = scratch("keep");
    let keep = dir.join("keep.csv");
    std::fs::write(&keep, "old").unwrap();
    for bad in ["/proc/x.json", "/nonexistent-dir/x.json"] {
        let out = squat()
            .args(["run", "warehouse", "--set", "sim.duration=1", "-q", "--csv"])
            .arg(&keep)
            .args(["--summary-json", bad])
            .output()
            .unwrap();
        // Refused before the flight: bad input, exit 2, with the flag named.
        let err = support::refused(&out, "--summary-json", &bad);
        assert!(
            err.contains("cannot write") || err.contains("not created under"),
            "{err}"
        );
        assert_eq!(read(&keep), "old");
        assert_eq!(names(&dir), ["keep.csv"], "a temporary was left");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_flags_exit_2_before_any_work() {
    for args in [
        &["run", "warehouse", "--set", "sim.duration=1\nsim.dt=2"][..],
        &["run", "warehouse", "--set", "sim.duration=1e9"],
        &["gui", "--start-at", "nan"],
        &["gui", "--start-at=-5"],
        &["gui", "--start-at=-inf"],
        &["gui", "--screenshot", "x.jpg"],
        &[
            "gui",
            "--screenshot",
            "x.png",
            "--after-frames",
            "1000000000",
        ],
        &["render", "warehouse", "--out", "x.gif", "--duration", "1e9"],
        &[
            "render",
            "warehouse",
            "--out",
            "x.png",
            "--set",
            "sim.duration=5000",
        ],
    ] {
        let out = squat().args(args).output().unwrap();
        let err = support::refused(&out, "error: ", &args);
        assert!(err.starts_with("error: "), "{args:?}: {err}");
    }
    assert!(!std::path::Path::new("x.gif").exists() && !std::path::Path::new("x.png").exists());
}

#[test]
fn help_documents_the_exit_statuses() {
    for cmd in [&["--help"][..], &["run", "--help"], &["render", "--help"]] {
        let out = squat().args(cmd).output().unwrap();
        let text = stdout(&out);
        for s in [
            "2 bad input",
            "1 failure after work started",
            "130 interrupted",
        ] {
            assert!(text.contains(s), "{cmd:?} --help lacks `{s}`");
        }
    }
}

#[test]
fn the_run_says_when_it_flies_a_builtin() {
    let out = squat()
        .args(["run", "warehouse", "--set", "sim.duration=1"])
        .output()
        .unwrap();
    let text = stdout(&out);
    assert!(
        text.starts_with("source                 built-in scenario `warehouse`"),
        "{text}"
    );
}

/// SIGTERM and SIGHUP during a long flight: exit 130, the old output kept, no temporary.
#[test]
fn sigterm_and_sighup_leave_no_temporary_and_keep_the_old_output() {
    for signal in ["-TERM", "-HUP", "-INT"] {
        let dir = scratch(&format!("sig{signal}"));
        let json = dir.join("s.json");
        std::fs::write(&json, "old").unwrap();
        // 20 000 s at 1 kHz: far longer than the test waits.
        let mut child = squat()
            .args(["run", "warehouse", "--set", "sim.duration=20000", "-q"])
            .arg("--summary-json")
            .arg(&json)
            .spawn()
            .unwrap();
        let t0 = std::time::Instant::now();
        while names(&dir).len() < 2 && t0.elapsed().as_secs() < 20 {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        assert_eq!(names(&dir).len(), 2, "the output was never reserved");
        let ok = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(130), "{signal}");
        assert_eq!(read(&json), "old");
        assert_eq!(names(&dir), ["s.json"], "{signal}: a temporary was left");
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// A wind of 1e300 N: the flight is reported as diverged (non-finite), every figure of the
/// summary is a number (no `inf`, which JSON writes as `null`).
#[test]
fn a_flight_that_overflows_is_a_diverged_flight_with_finite_figures() {
    let dir = scratch("overflow");
    let json = dir.join("s.json");
    ok(squat()
        .args(["run", "warehouse", "--set", "sim.wind=[1e300, 0, 0]", "-q"])
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap());
    let v = read_json(&json);
    assert_eq!(v["diverged"], true);
    assert_eq!(v["stop_reason"], "non_finite");
    for (k, x) in v.as_object().unwrap() {
        // Only the "when" figures may be absent (never reached, never arrived, never
        // collided), and the average speed up to an arrival that never came.
        if !matches!(
            k.as_str(),
            "time_to_goal_s" | "first_collision_s" | "arrival_time_s" | "average_speed_mps"
        ) {
            assert!(!x.is_null(), "{k} is null");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_storyboards_exit_2_with_file_line_column_and_key_and_write_nothing() {
    let dir = scratch("sb");
    let good = read(std::path::Path::new("storyboards/feedforward.toml"));
    for (name, text, expect) in [
        (
            "unknown_key.toml",
            good.replacen("duration = 16.0", "duration = 16.0\nspeed = 2", 1),
            "speed",
        ),
        (
            "bad_value.toml",
            good.replacen("zoom = 1.6", "zoom = -1.6", 1),
            "`act.0.event.5.zoom`",
        ),
        (
            "bad_set.toml",
            good.replacen(
                "feedforward = false",
                "set = [\"controller.lambda=-80\"]",
                1,
            ),
            "controller.lambda",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, &text).unwrap();
        let out_file = dir.join(format!("{name}.gif"));
        let out = squat()
            .args(["render"])
            .arg(&path)
            .arg("--out")
            .arg(&out_file)
            .output()
            .unwrap();
        let err = support::refused(&out, &format!("{}:", path.display()), &name);
        // file:line:column
        let loc = err.split(&format!("{}:", path.display())).nth(1).unwrap();
        let mut it = loc.split(':');
        assert!(it.next().unwrap().parse::<usize>().is_ok(), "{name}: {err}");
        assert!(it.next().unwrap().parse::<usize>().is_ok(), "{name}: {err}");
        assert!(err.contains(expect), "{name}: {err}");
        assert!(!out_file.exists(), "{name}: output written");
        assert_no_temporaries(&dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shipped_storyboards_load() {
    for name in [
        "storyboards/seed001_gains.toml",
        "storyboards/feedforward.toml",
        "storyboards/forest.toml",
    ] {
        let sb = squat_core::flight::storyboard::Storyboard::load(std::path::Path::new(name))
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(sb.acts.len() >= 2, "{name}");
    }
    // The forest's: its second act declares disturbances, so it flies with a tube; the
    // third flies the ideal vehicle beside the disturbed one.
    let forest = squat_core::flight::storyboard::Storyboard::load(std::path::Path::new(
        "storyboards/forest.toml",
    ))
    .unwrap();
    assert!(forest.acts[0].flight.scenario.planner.is_some());
    let tube = |s: &squat_core::scenario::Scenario| {
        squat_core::sim::Simulation::new(s)
            .unwrap()
            .summary(0.0)
            .planner
            .map_or(0.0, |p| p.tube_radius_m)
    };
    assert_eq!(tube(&forest.acts[0].flight.scenario), 0.0);
    let r = tube(&forest.acts[1].flight.scenario);
    assert!(r > 0.03 && r < 0.5, "{r}");
    let ghost = forest.acts[2].compare.as_ref().expect("a ghost");
    assert_eq!(tube(ghost), r);
    let sb = squat_core::flight::storyboard::Storyboard::load(std::path::Path::new(
        "storyboards/seed001_gains.toml",
    ))
    .unwrap();
    let kp: Vec<(f64, f64, f64, f64)> = sb
        .acts
        .iter()
        .map(|a| {
            let c = &a.flight.scenario.controller;
            (c.kp, c.kd, c.lambda, c.k)
        })
        .collect();
    assert_eq!(
        kp,
        vec![
            (100.0, 0.0, 0.0, 0.0),
            (100.0, 10.0, 0.0, 0.0),
            (100.0, 10.0, 5.0, 0.0),
            (100.0, 10.0, 20.0, 20.0),
            (100.0, 20.0, 80.0, 80.0)
        ]
    );
}

/// The trap's goal walled in on every side: the planner finds no path, stops safely, and
/// the summary's stop reason says so (`goal_unreachable`, issue 25).
#[test]
fn a_walled_in_goal_is_reported_unreachable() {
    let dir = scratch("unreachable");
    let mut text =
        read(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/trap.toml"));
    for (c, h) in [
        ([5.0, 16.0, 5.0], [2.2, 0.2, 2.2]),
        ([5.0, 20.0, 5.0], [2.2, 0.2, 2.2]),
        ([3.0, 18.0, 5.0], [0.2, 2.2, 2.2]),
        ([7.0, 18.0, 5.0], [0.2, 2.2, 2.2]),
        ([5.0, 18.0, 3.0], [2.2, 2.2, 0.2]),
        ([5.0, 18.0, 7.0], [2.2, 2.2, 0.2]),
    ] {
        text.push_str(&format!(
            "\n[[obstacles]]\nshape = \"box\"\ncenter = {c:?}\nhalf_extents = {h:?}\n"
        ));
    }
    let scenario = dir.join("walled.toml");
    std::fs::write(&scenario, text).unwrap();
    let json = dir.join("s.json");
    ok(squat()
        .arg("run")
        .arg(&scenario)
        .args([
            "--set",
            "planner.sensing_radius_m=60",
            "-q",
            "--summary-json",
        ])
        .arg(&json)
        .output()
        .unwrap());
    let v = read_json(&json);
    assert_eq!(v["stop_reason"], "goal_unreachable", "{v}");
    assert_eq!(
        (&v["reached_goal"], &v["collided"]),
        (&false.into(), &false.into())
    );
    assert!(
        v["planner_stop_reason"]
            .as_str()
            .is_some_and(|r| r.contains("no path")),
        "{v}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

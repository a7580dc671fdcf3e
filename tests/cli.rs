//! The `squat` binary: exit codes, files written atomically, help.

use std::process::Command;

fn squat() -> Command {
    Command::new(env!("CARGO_BIN_EXE_squat"))
}

#[test]
fn run_writes_summary_and_csv() {
    let dir = std::env::temp_dir().join(format!("squat-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("s.json");
    let csv = dir.join("t.csv");
    let out = squat()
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
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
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
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert_eq!(rows, 3001);
    // No temp files left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("squat-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
        assert!(!String::from_utf8_lossy(&out.stderr).is_empty());
        assert!(!json.exists(), "{args:?} wrote a file");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn help_lists_every_flag() {
    let out = squat().args(["run", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in ["--set", "--preset", "--csv", "--summary-json"] {
        assert!(text.contains(flag), "{flag} missing from help");
    }
}

#[test]
fn builtin_scenario_by_name() {
    let out = squat()
        .args(["run", "warehouse", "--set", "sim.duration=1", "--quiet"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

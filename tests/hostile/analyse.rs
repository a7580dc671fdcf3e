//! Hostile inputs to `squat analyse` (issue 26): `--at` outside the reference, a report
//! that would replace the scenario, an unwritable report refused before the analysis.

use super::support::*;

use std::path::Path;

#[test]
fn at_past_the_end_of_the_reference_is_refused() {
    // The warehouse's reference lasts 30 s.
    let o = squat()
        .args(["analyse", "warehouse", "--at", "30"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = squat()
        .args(["analyse", "warehouse", "--at", "-1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--at -1"), "{err}");
    for at in ["30.5", "1e9"] {
        let o = squat()
            .args(["analyse", "warehouse", "--at", at])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{at}: {err}");
        assert!(
            err.contains("--at") && err.contains("past the end"),
            "{err}"
        );
        assert!(o.stdout.is_empty(), "{at}: analysed anyway");
    }
}

#[test]
fn a_report_onto_the_scenario_or_unwritable_is_refused_before_the_analysis() {
    let dir = scratch("analyse", "json");
    let s = dir.join("s.toml");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/warehouse.toml"),
        &s,
    )
    .unwrap();
    let before = std::fs::read(&s).unwrap();
    for (json, says) in [
        ("s.toml", "also an input"),
        ("./s.toml", "also an input"),
        ("/proc/x.json", "--json"),
        (".", "--json"),
    ] {
        let o = squat()
            .current_dir(&dir)
            .args(["analyse", "s.toml", "--json", json])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{json}: {err}");
        assert!(err.contains(says), "{json}: {err}");
        assert!(o.stdout.is_empty(), "{json}: analysed anyway");
        assert_eq!(std::fs::read(&s).unwrap(), before);
    }
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["s.toml"]);
    // `-` is standard output.
    let o = squat()
        .current_dir(&dir)
        .args(["analyse", "s.toml", "-q", "--json", "-"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["verdict"].is_string());
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM, SIGINT or SIGHUP during a long analysis (the Crazyflie at 2 kHz with a
/// 0.1 ms plant step, about 2 s): exit 130 within 0.5 s, no report, no temporary.
#[test]
fn a_signal_during_the_analysis_exits_130_within_half_a_second() {
    let dir = scratch("analyse", "signal");
    for signal in ["-TERM", "-INT", "-HUP"] {
        let mut c = squat();
        c.current_dir(&dir).args([
            "analyse",
            "crazyflie",
            "--set",
            "sim.dt=0.0001",
            "--set",
            "sim.controller_rate_hz=2000",
            "-q",
            "--json",
            "a.json",
        ]);
        // Ready once the report is reserved (the analysis is under way).
        let (o, took) = signal_when(c, signal, || entries(&dir).len() == 1);
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        assert!(
            took < std::time::Duration::from_millis(500),
            "{signal}: {took:?}"
        );
        assert!(entries(&dir).is_empty(), "{signal}: {:?}", entries(&dir));
    }
    std::fs::remove_dir_all(&dir).ok();
}

//! Hostile inputs to `squat run` (issue 26): outputs that would destroy an input or another
//! output, special files, `-`, symbolic links, long names, flight B's CSV.

use super::support::*;

use std::path::Path;
use std::process::{Command, Output, Stdio};

fn run(dir: &Path, args: &[&str]) -> Output {
    squat()
        .current_dir(dir)
        .args(["run", "s.toml", "--set", "sim.duration=0.5", "-q"])
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn an_output_that_is_the_scenario_is_refused_and_the_scenario_kept() {
    let dir = scratch("run", "input");
    let s = scenario_in(&dir);
    let before = std::fs::read(&s).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink("s.toml", dir.join("link.toml")).unwrap();
    for args in [
        vec!["--csv", "s.toml"],
        vec!["--summary-json", "./s.toml"],
        vec!["--summary-json", "link.toml"],
        vec!["--compare", "s.toml", "--csv", "s.toml"],
    ] {
        let o = run(&dir, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("also an input") && err.contains(args[args.len() - 2]),
            "{args:?}: {err}"
        );
        assert!(o.stdout.is_empty(), "{args:?}: it flew");
        assert_eq!(std::fs::read(&s).unwrap(), before, "{args:?}");
    }
    assert!(entries(&dir).iter().all(|n| !n.ends_with(".tmp")));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn two_outputs_that_are_one_file_are_refused() {
    let dir = scratch("run", "twice");
    scenario_in(&dir);
    std::fs::write(dir.join("a.csv"), "old").unwrap();
    for args in [
        vec!["--csv", "a.csv", "--summary-json", "./a.csv"],
        vec!["--csv", "-", "--summary-json", "-"],
        // Flight B's CSV is a.b.csv, given again as the JSON.
        vec![
            "--csv",
            "a.csv",
            "--summary-json",
            "a.b.csv",
            "--compare-set",
            "controller.kp=50",
        ],
    ] {
        let o = run(&dir, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("two outputs"), "{args:?}: {err}");
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "old");
        assert_eq!(entries(&dir), ["a.csv", "s.toml"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn flight_b_csv_goes_beside_flight_a_and_not_to_standard_output() {
    let dir = scratch("run", "b-csv");
    scenario_in(&dir);
    let o = run(
        &dir,
        &["--csv", "t.csv", "--compare-set", "controller.kp=50"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(entries(&dir), ["s.toml", "t.b.csv", "t.csv"]);
    let a = std::fs::read_to_string(dir.join("t.csv")).unwrap();
    let b = std::fs::read_to_string(dir.join("t.b.csv")).unwrap();
    assert!(a.starts_with("t_s,") && b.starts_with("t_s,"));
    assert_ne!(a, b, "B flies other gains");
    let o = run(&dir, &["--csv", "-", "--compare-set", "controller.kp=50"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("FILE.b.csv"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn dash_and_dev_stdout_write_to_standard_output_in_place() {
    let dir = scratch("run", "stdout");
    scenario_in(&dir);
    let o = run(&dir, &["--summary-json", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["scenario"], "Warehouse");
    // Standard output redirected to a file: /dev/stdout is written through it, the file
    // is not replaced by a rename (its inode stays) and /dev/stdout stays what it was.
    let dev_stdout = std::fs::symlink_metadata("/dev/stdout").map(|m| m.file_type());
    let redirected = dir.join("out.txt");
    let file = std::fs::File::create(&redirected).unwrap();
    #[cfg(unix)]
    let ino = {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(&redirected).unwrap().ino()
    };
    let o = squat()
        .current_dir(&dir)
        .args([
            "run",
            "s.toml",
            "--set",
            "sim.duration=0.5",
            "-q",
            "--summary-json",
            "/dev/stdout",
        ])
        .stdout(Stdio::from(file))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&redirected).unwrap()).unwrap();
    assert_eq!(v["scenario"], "Warehouse");
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        assert_eq!(
            std::fs::metadata(&redirected).unwrap().ino(),
            ino,
            "replaced"
        );
    }
    assert_eq!(
        std::fs::symlink_metadata("/dev/stdout")
            .map(|m| m.file_type())
            .ok(),
        dev_stdout.ok(),
        "/dev/stdout was replaced"
    );
    assert_eq!(entries(&dir), ["out.txt", "s.toml"], "a temporary was left");
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(unix)]
#[test]
fn devices_and_fifos_are_written_in_place_never_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let dir = scratch("run", "special");
    scenario_in(&dir);
    // /dev/null twice (both outputs), still the device afterwards.
    let o = run(&dir, &["--csv", "/dev/null", "--summary-json", "/dev/null"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    // A symbolic link to a device: the device is written, the link kept.
    std::os::unix::fs::symlink("/dev/null", dir.join("null.json")).unwrap();
    let o = run(&dir, &["--summary-json", "null.json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::symlink_metadata(dir.join("null.json"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    // A FIFO: its reader gets the JSON, and it is still a FIFO.
    let fifo = dir.join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let o = run(&dir, &["--summary-json", "fifo"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let got = reader.join().unwrap();
    let v: serde_json::Value = serde_json::from_str(&got).unwrap();
    assert_eq!(v["scenario"], "Warehouse");
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    // Nothing is created under /dev.
    let o = run(&dir, &["--summary-json", "/dev/squat-hostile.json"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!Path::new("/dev/squat-hostile.json").exists());
    assert_eq!(entries(&dir), ["fifo", "null.json", "s.toml"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(unix)]
#[test]
fn a_symlinked_output_replaces_its_target_and_keeps_the_link() {
    let dir = scratch("run", "symlink");
    scenario_in(&dir);
    std::fs::create_dir(dir.join("real")).unwrap();
    std::fs::write(dir.join("real/s.json"), "old").unwrap();
    std::os::unix::fs::symlink("real/s.json", dir.join("s.json")).unwrap();
    let o = run(&dir, &["--summary-json", "s.json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::symlink_metadata(dir.join("s.json"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("real/s.json")).unwrap()).unwrap();
    assert_eq!(v["scenario"], "Warehouse");
    assert_eq!(
        entries(&dir.join("real")),
        ["s.json"],
        "a temporary was left"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_250_byte_name_is_written_and_a_256_byte_one_refused_before_flying() {
    let dir = scratch("run", "long");
    scenario_in(&dir);
    let name = format!("{}.json", "n".repeat(245));
    assert_eq!(name.len(), 250);
    let o = run(&dir, &["--summary-json", &name]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join(&name).is_file());
    let long = "n".repeat(256);
    let o = run(&dir, &["--summary-json", &long]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--summary-json") && stderr(&o).contains("256 bytes"));
    assert_eq!(entries(&dir), [name.as_str(), "s.toml"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unwritable_output_is_refused_before_the_flight() {
    let dir = scratch("run", "unwritable");
    scenario_in(&dir);
    // 20 000 s of flight: had it flown, the summary would be printed (no -q here).
    for bad in ["/proc/x.json", "/no/such/dir/x.json", "."] {
        let o = squat()
            .current_dir(&dir)
            .args([
                "run",
                "s.toml",
                "--set",
                "sim.duration=20000",
                "--summary-json",
            ])
            .arg(bad)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{bad}: it flew");
        assert!(
            stderr(&o).contains("--summary-json"),
            "{bad}: {}",
            stderr(&o)
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A scenario that is a FIFO or a device is refused with a clear message (it used to be
/// read until memory ran out, or twice).
#[cfg(unix)]
#[test]
fn a_scenario_that_is_a_fifo_or_a_device_is_refused_clearly() {
    let dir = scratch("run", "fifo-input");
    let fifo = dir.join("s.toml");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    for (cmd, path) in [
        (vec!["run"], "s.toml"),
        (vec!["run"], "/dev/zero"),
        (vec!["analyse"], "/dev/zero"),
        (vec!["sweep"], "/dev/zero"),
        (vec!["render"], "/dev/zero"),
    ] {
        let mut c = squat();
        c.current_dir(&dir).args(&cmd).arg(path);
        match cmd[0] {
            "sweep" => {
                c.args(["--out", "x.csv"]);
            }
            "render" => {
                c.args(["--out", "x.png"]);
            }
            _ => {}
        }
        let o = c.output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd:?} {path}: {err}");
        assert!(err.contains("not a regular file"), "{cmd:?} {path}: {err}");
    }
    let o = run(&dir, &["--compare", "/dev/zero"]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM while a 500 s flight's CSV (about 600 MB) is being written: exit 130 within
/// 0.5 s of the signal, the temporary removed, the old CSV kept (the CSV used to be
/// written whole first).
#[test]
fn sigterm_while_the_csv_is_written_stops_within_half_a_second() {
    let dir = scratch("run", "sigterm-csv");
    scenario_in(&dir);
    std::fs::write(dir.join("s.csv"), "old").unwrap();
    let mut c = squat();
    c.current_dir(&dir).args([
        "run",
        "s.toml",
        "--set",
        "sim.duration=500",
        "-q",
        "--csv",
        "s.csv",
    ]);
    // Ready once the temporary holds 4 MB: the flight is over and the CSV on its way.
    let (o, took) = signal_when(c, "-TERM", || {
        largest_other(&dir, &["s.toml", "s.csv"]) > 4 << 20
    });
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(
        took < std::time::Duration::from_millis(500),
        "stopped {took:?} after the signal"
    );
    assert_eq!(entries(&dir), ["s.csv", "s.toml"], "a temporary was left");
    assert_eq!(std::fs::read_to_string(dir.join("s.csv")).unwrap(), "old");
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGINT, SIGTERM and SIGHUP during a flight with every output: exit 130 within 0.5 s,
/// nothing written, no temporary.
#[test]
fn every_signal_during_a_flight_exits_130_within_half_a_second() {
    for signal in ["-INT", "-TERM", "-HUP"] {
        let dir = scratch("run", &format!("signal{signal}"));
        scenario_in(&dir);
        let mut c = squat();
        c.current_dir(&dir).args([
            "run",
            "s.toml",
            "--set",
            "sim.duration=20000",
            "-q",
            "--summary-json",
            "s.json",
        ]);
        let (o, took) = signal_when(c, signal, || entries(&dir).len() == 2);
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        assert!(
            took < std::time::Duration::from_millis(500),
            "{signal}: {took:?}"
        );
        assert_eq!(entries(&dir), ["s.toml"], "{signal}");
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// A huge estimator gain (found by the fuzzing of issue 26): the estimate turned NaN while
/// saturation kept the plant finite, and the flight went on with `null` error figures and
/// `diverged: false`. Now it stops as a non-finite flight, every figure a number.
#[test]
fn a_non_finite_estimate_is_a_non_finite_flight_with_finite_figures() {
    let dir = scratch("run", "nan-estimate");
    let o = squat()
        .current_dir(&dir)
        .args([
            "run",
            "crazyflie",
            "--set",
            "sensors.gyro_bias_gain=8.4e165",
            "--set",
            "sim.duration=1",
            "-q",
            "--summary-json",
            "s.json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
    assert_eq!(v["stop_reason"], "non_finite", "{v:#}");
    assert_eq!(v["diverged"], true);
    for (k, x) in v.as_object().unwrap() {
        if !matches!(
            k.as_str(),
            "time_to_goal_s" | "first_collision_s" | "arrival_time_s" | "average_speed_mps"
        ) {
            assert!(!x.is_null(), "{k} is null");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Flight B of `--compare-set` is held to the recorded-step limit as flight A is, before
/// either flies (`run --csv` and `render` keep every step of both).
#[test]
fn flight_b_past_the_recorded_step_limit_is_refused_before_any_work() {
    let dir = scratch("run", "compare-limit");
    scenario_in(&dir);
    for args in [
        vec!["run", "s.toml", "--csv", "t.csv"],
        vec!["render", "s.toml", "--out", "x.gif"],
    ] {
        let t0 = std::time::Instant::now();
        let o = squat()
            .current_dir(&dir)
            .args(&args)
            .args(["--compare-set", "sim.duration=600", "-q"])
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("recorded controller steps"), "{args:?}: {err}");
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(3),
            "{args:?}: refused after {:?}",
            t0.elapsed()
        );
        assert_eq!(entries(&dir), ["s.toml"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A reader that has gone before the report is printed (`squat run … | head -1`): the
/// command fails with exit status 1 naming standard output, never the panic of `print!`
/// (exit 101), and leaves no temporary behind.
#[test]
fn a_closed_standard_output_is_a_failure_not_a_panic() {
    let dir = scratch("run", "closed-stdout");
    scenario_in(&dir);
    let short = ["--set", "sim.duration=0.5"];
    let grid = ["--grid", "controller.kp=[50,100]", "--out", "o.csv"];
    let tune = [
        "--params",
        "controller.kp",
        "--budget",
        "3",
        "--out",
        "t.toml",
    ];
    let commands: [Vec<&str>; 6] = [
        [&["run", "s.toml"][..], &short].concat(),
        [
            &["run", "s.toml", "--compare-set", "controller.kp=90"][..],
            &short,
        ]
        .concat(),
        [&["sweep", "s.toml"][..], &short, &grid].concat(),
        [&["tune", "s.toml"][..], &short, &tune].concat(),
        vec!["analyse", "s.toml"],
        vec!["presets"],
    ];
    for args in &commands {
        // The reader is closed before the child exists, so no process (this one, or a
        // child another test forks meanwhile) holds it when the report is written.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = squat()
            .current_dir(&dir)
            .args(args)
            .stdout(writer)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("standard output") && !err.contains("panicked"),
            "{args:?}: {err}"
        );
        let left: Vec<_> = entries(&dir)
            .into_iter()
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "{args:?}: {left:?}");
    }
}

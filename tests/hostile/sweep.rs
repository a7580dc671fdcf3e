//! Hostile inputs to `squat sweep` (issue 26): every output (CSV, JSON, table, figure)
//! reserved before any flight and committed together, outputs that are inputs or each
//! other, `-`, and a signal that still writes the finished flights, figure included.

use super::support::*;

use std::path::Path;
use std::process::Output;

/// A small sweep in `dir` (4 flights of 0.5 s), with `args` after it.
fn sweep(dir: &Path, args: &[&str]) -> Output {
    squat()
        .current_dir(dir)
        .args([
            "sweep",
            "s.toml",
            "--set",
            "sim.duration=0.5",
            "--grid",
            "controller.kp=[50,100]",
            "--grid",
            "controller.kd=[10,20]",
        ])
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn an_output_that_is_an_input_or_another_output_is_refused_before_flying() {
    let dir = scratch("sweep", "same");
    scenario_in(&dir);
    let o = sweep(&dir, &["--out", "f.csv", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scenario = std::fs::read(dir.join("s.toml")).unwrap();
    let rows = std::fs::read(dir.join("f.csv")).unwrap();
    for (args, says) in [
        (vec!["--out", "s.toml"], "also an input"),
        (
            vec!["--out", "./s.toml", "--json", "j.json"],
            "also an input",
        ),
        (vec!["--from", "f.csv", "--json", "f.csv"], "also an input"),
        (
            vec!["--from", "f.csv", "--table", "./f.csv"],
            "also an input",
        ),
        (vec!["--out", "a.png", "--plot", "a.png"], "two outputs"),
        (vec!["--out", "o.csv", "--json", "o.csv"], "two outputs"),
        (
            vec!["--from", "f.csv", "--json", "-", "--table", "-"],
            "two outputs",
        ),
    ] {
        let o = sweep(&dir, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(
            !err.contains("sweep:"),
            "{args:?}: flights were started: {err}"
        );
        assert_eq!(std::fs::read(dir.join("s.toml")).unwrap(), scenario);
        assert_eq!(std::fs::read(dir.join("f.csv")).unwrap(), rows);
        assert_eq!(entries(&dir), ["f.csv", "s.toml"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unwritable_figure_or_table_keeps_every_old_output_and_flies_nothing() {
    let dir = scratch("sweep", "unwritable");
    scenario_in(&dir);
    std::fs::write(dir.join("s.csv"), "old").unwrap();
    std::fs::write(dir.join("s.json"), "old").unwrap();
    for (flag, bad) in [
        ("--plot", "/proc/p.png"),
        ("--table", "/proc/t.md"),
        ("--plot", "/no/such/dir/p.png"),
        ("--table", "."),
    ] {
        let o = sweep(&dir, &["--out", "s.csv", "--json", "s.json", flag, bad]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains(flag), "{bad}: {err}");
        assert!(
            !err.contains("sweep:"),
            "{bad}: flights were started: {err}"
        );
        assert_eq!(std::fs::read_to_string(dir.join("s.csv")).unwrap(), "old");
        assert_eq!(std::fs::read_to_string(dir.join("s.json")).unwrap(), "old");
        assert_eq!(entries(&dir), ["s.csv", "s.json", "s.toml"], "{bad}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_output_is_written_together_and_dash_is_standard_output() {
    let dir = scratch("sweep", "together");
    scenario_in(&dir);
    let o = sweep(
        &dir,
        &[
            "--out", "s.csv", "--json", "-", "--plot", "p.png", "--table", "t.md", "-q",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["flights"], 4);
    assert_eq!(entries(&dir), ["p.png", "s.csv", "s.toml", "t.md"]);
    let png = std::fs::read(dir.join("p.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "not a PNG");
    assert!(
        std::fs::read_to_string(dir.join("t.md"))
            .unwrap()
            .starts_with('|')
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// SIGTERM during a long sweep with a figure: exit 130, and the CSV, the JSON and the
/// figure of the flights finished so far are all written (the figure used to fail, exit 1).
#[test]
fn sigterm_writes_the_finished_flights_csv_json_and_figure_and_exits_130() {
    // Wait longer on a slow machine until some flights had finished before the signal.
    for wait_ms in [1500u64, 4000, 10_000, 30_000] {
        let dir = scratch("sweep", &format!("sigterm-{wait_ms}"));
        scenario_in(&dir);
        let mut cmd = squat();
        cmd.current_dir(&dir).args([
            "sweep",
            "s.toml",
            "--grid",
            "controller.lambda=40..200:100",
            "--grid",
            "controller.k=40..200:100",
            "-q",
            "--out",
            "s.csv",
            "--json",
            "s.json",
            "--plot",
            "s.png",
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
        let csv = std::fs::read_to_string(dir.join("s.csv")).unwrap();
        let rows = csv.lines().count() - 1;
        if rows == 0 {
            std::fs::remove_dir_all(&dir).ok();
            continue;
        }
        assert!(rows < 10_000, "the signal did not stop the sweep");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).unwrap()).unwrap();
        assert_eq!(v["flights"].as_u64(), Some(rows as u64));
        assert_eq!(v["flights_asked"], 10_000);
        let png = std::fs::read(dir.join("s.png")).unwrap();
        assert!(png.starts_with(b"\x89PNG"), "no figure");
        assert_eq!(entries(&dir), ["s.csv", "s.json", "s.png", "s.toml"]);
        std::fs::remove_dir_all(&dir).ok();
        return;
    }
    panic!("no flight finished before the signal, even after 30 s");
}

/// `--from` with a summary value that is not a finite number (it used to count as a
/// success with a missing metric), a file of newlines (it took 45× its size before the
/// row count was checked), an endless device.
#[test]
fn from_refuses_non_finite_values_with_line_and_column_and_bounds_its_memory() {
    let dir = scratch("sweep", "from");
    scenario_in(&dir);
    let o = sweep(&dir, &["--out", "f.csv", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("f.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "rms_position_error_m")
        .unwrap();
    for bad in ["inf", "NaN", "-inf", "fast", "1e999"] {
        let mut lines: Vec<String> = csv.lines().map(String::from).collect();
        let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
        cells[col] = bad.to_string();
        lines[3] = cells.join(",");
        std::fs::write(dir.join("bad.csv"), lines.join("\n") + "\n").unwrap();
        let o = sweep(&dir, &["--from", "bad.csv", "--json", "j.json"]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(
            err.contains("line 4")
                && err.contains(&format!("column {}", col + 1))
                && err.contains("rms_position_error_m")
                && err.contains("not a finite number"),
            "{bad}: {err}"
        );
        assert!(!dir.join("j.json").exists());
    }
    // 200 001 lines of nothing: refused at the first (the header is checked before any
    // row is read, and each row as it is split).
    std::fs::write(dir.join("nl.csv"), "\n".repeat(200_001)).unwrap();
    let o = sweep(&dir, &["--from", "nl.csv", "--json", "j.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nl.csv: line 1:"), "{}", stderr(&o));
    let (head, _) = csv.split_once('\n').unwrap();
    std::fs::write(
        dir.join("nl.csv"),
        format!("{head}\n{}", "\n".repeat(200_000)),
    )
    .unwrap();
    let o = sweep(&dir, &["--from", "nl.csv", "--json", "j.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("nl.csv: line 2: 1 cells"),
        "{}",
        stderr(&o)
    );
    #[cfg(unix)]
    {
        let o = sweep(&dir, &["--from", "/dev/zero", "--json", "j.json"]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains("at most"), "{}", stderr(&o));
    }
    assert!(!dir.join("j.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// Negative numbers to numeric flags name the flag (clap used to say only "unexpected
/// argument '-1' found"); a distribution whose draws overflow is refused.
#[test]
fn refusals_name_their_flag_before_any_flight() {
    let dir = scratch("sweep", "flags");
    scenario_in(&dir);
    for (args, flag) in [
        (vec!["--samples", "-1"], "--samples"),
        (vec!["--seed", "-1"], "--seed"),
        (vec!["--plot", "p.png", "--dpi", "-3"], "--dpi"),
        (
            vec!["--plot", "p.png", "--plot-size", "-3x5in"],
            "--plot-size",
        ),
        // Without a figure too: a bad size is refused, not ignored.
        (vec!["--plot-size", "0x0"], "--plot-size"),
        (vec!["--dpi", "0"], "--dpi"),
        (
            vec!["--vary", "controller.kd=uniform(-1e308,1e308)"],
            "--vary",
        ),
        (
            vec!["--vary", "controller.kd=normal(1e308,1e307)"],
            "--vary",
        ),
    ] {
        let mut all = vec!["--out", "s.csv"];
        all.extend(args.iter().copied());
        let o = sweep(&dir, &all);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
        assert_eq!(entries(&dir), ["s.toml"], "{args:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Integer grids are exact up to the 64 bits of a TOML integer (2^53 + 1 used to become
/// the float 9007199254740992.0), or refused: a range past 2^53 on an integer key, a list
/// item past 64 bits, a range whose width overflows.
#[test]
fn integer_grids_are_exact_or_refused() {
    let dir = scratch("sweep", "integers");
    // The forest's random forest has an integer seed.
    let forest = |args: &[&str]| {
        squat()
            .current_dir(&dir)
            .args(["sweep", "forest", "--set", "sim.duration=0.2", "-q"])
            .args(args)
            .output()
            .unwrap()
    };
    let o = forest(&[
        "--grid",
        "world.random_forest.seed=[9007199254740993,9223372036854775807]",
        "--out",
        "s.csv",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("s.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "world.random_forest.seed")
        .unwrap();
    let seeds: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap())
        .collect();
    assert_eq!(seeds, ["9007199254740993", "9223372036854775807"]);
    std::fs::remove_file(dir.join("s.csv")).unwrap();
    for (grid, says) in [
        ("world.random_forest.seed=0..1e16:3", "2^53"),
        (
            "world.random_forest.seed=[9223372036854775808]",
            "64-bit integer",
        ),
        ("controller.kp=-1e308..1e308:3", "overflows"),
        ("controller.kp=-5e-324..0:3", "distinct"),
    ] {
        let o = forest(&["--grid", grid, "--out", "s.csv"]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{grid}: {err}");
        assert!(
            err.contains("--grid") && err.contains(says),
            "{grid}: {err}"
        );
        assert!(entries(&dir).is_empty(), "{grid}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--from` holds the text and the flights, one row's cells at a time: peak memory for
/// 20 000 rows (a 5.8 MB file) stays under the bound README states (64 MiB + twice the
/// text + 8 kB a flight), and a file of 48 MB of newlines is refused holding about its
/// own size. (Measured: 135 MB and 60 MB; a file of newlines took 45× its size before the
/// row count was checked.)
#[cfg(unix)]
#[test]
fn from_peak_memory_stays_within_the_stated_bound() {
    let dir = scratch("sweep", "from-memory");
    let grids = [
        "--grid",
        "controller.kp=1..200:200",
        "--grid",
        "controller.kd=1..100:100",
    ];
    let o = squat()
        .current_dir(&dir)
        .args(["sweep", "warehouse", "--set", "sim.duration=0.2"])
        .args(["--grid", "controller.kp=[1]", "--grid", "controller.kd=[1]"])
        .args(["--out", "one.csv", "-q"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let one = std::fs::read_to_string(dir.join("one.csv")).unwrap();
    let (header, row) = one.split_once('\n').unwrap();
    let row: Vec<&str> = row.trim_end().split(',').collect();
    let mut text = format!("{header}\n");
    for i in 0..20_000 {
        let mut cells: Vec<String> = row.iter().map(|c| c.to_string()).collect();
        cells[0] = i.to_string();
        cells[1] = i.to_string();
        cells[3] = (i / 100 + 1).to_string();
        cells[4] = (i % 100 + 1).to_string();
        text.push_str(&cells.join(","));
        text.push('\n');
    }
    std::fs::write(dir.join("all.csv"), &text).unwrap();
    let from = |file: &str, json: &str| {
        let mut args = vec!["sweep", "warehouse", "--set", "sim.duration=0.2"];
        args.extend(grids);
        args.extend(["--from", file, "--json", json]);
        output_and_peak_rss(&dir, &args)
    };
    let (o, rss) = from("all.csv", "all.json");
    assert!(o.status.success(), "{}", stderr(&o));
    let bound = (64 << 20) + 2 * text.len() as u64 + 8_000 * 20_000;
    eprintln!("--from 20 000 rows, {} bytes: peak {rss} bytes", text.len());
    assert!(rss < bound, "peak {rss} bytes, bound {bound}");

    assert_newlines_refused_within_their_size(&dir, header, "--from", "nl.json", || {
        from("nl.csv", "nl.json")
    });
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn from_refuses_the_flights_of_another_scenario() {
    let dir = scratch("sweep", "from-other");
    scenario_in(&dir);
    let text = std::fs::read_to_string(dir.join("s.toml")).unwrap();
    let other = text.replacen("name = \"Warehouse\"", "name = \"Other\"", 1);
    assert_ne!(other, text, "the warehouse's name line moved");
    std::fs::write(dir.join("o.toml"), other).unwrap();
    let o = squat()
        .current_dir(&dir)
        .args(["sweep", "o.toml", "--set", "sim.duration=0.5"])
        .args([
            "--grid",
            "controller.kp=[50,100]",
            "--grid",
            "controller.kd=[10,20]",
        ])
        .args(["--out", "o.csv", "-q"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // Same grids, same columns: only the rows' scenario tells the studies apart.
    let o = sweep(&dir, &["--from", "o.csv", "--json", "j.json"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("o.csv: line 2:")
            && err.contains("`Other` is not this study's scenario `Warehouse`"),
        "{err}"
    );
    assert!(!dir.join("j.json").exists());
    // The name a --set gives is the study's: the same rows are then its own.
    let o = sweep(
        &dir,
        &[
            "--set",
            "name=\"Other\"",
            "--from",
            "o.csv",
            "--json",
            "j.json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read_to_string(dir.join("j.json"))
            .unwrap()
            .contains("\"flights\": 4")
    );
}

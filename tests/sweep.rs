//! `squat sweep`: bad flags exit 2 naming the flag; shards concatenate to the whole; the
//! Monte Carlo is bit-identical; cells are the flights `squat run` flies; Ctrl-C leaves a
//! valid partial CSV.

mod support;

use std::path::Path;
use std::process::{Command, Output};

use support::{assert_no_temporaries, ok, read, read_json, refused, scratch, squat};

/// Pixels of strong colour (the spread of their channels over 60): a heatmap's cells,
/// not its white background, grey grid or black text.
fn colourful_pixels(img: &image::RgbImage) -> usize {
    img.pixels()
        .filter(|p| {
            let (hi, lo) = (p.0.iter().max().unwrap(), p.0.iter().min().unwrap());
            hi - lo > 60
        })
        .count()
}

/// Parse a CSV of plain cells (the study CSV quotes only cells with commas): header and rows.
fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    fn split(line: &str) -> Vec<String> {
        let mut cells = Vec::new();
        let mut cur = String::new();
        let mut quoted = false;
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '"' if quoted && chars.peek() == Some(&'"') => {
                    cur.push('"');
                    chars.next();
                }
                '"' => quoted = !quoted,
                ',' if !quoted => cells.push(std::mem::take(&mut cur)),
                _ => cur.push(c),
            }
        }
        cells.push(cur);
        cells
    }
    let mut lines = text.lines();
    let header = split(lines.next().expect("a header"));
    let rows: Vec<Vec<String>> = lines.map(split).collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len(), "row {i} has {} cells", r.len());
    }
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

#[test]
fn bad_grids_and_distributions_exit_2_naming_the_flag() {
    let dir = scratch("bad");
    let out = dir.join("s.csv");
    for (extra, flag) in [
        (vec!["--grid", "controller.kp=5..1:3"], "--grid"),
        (vec!["--grid", "controller.kp=1..5:0"], "--grid"),
        (vec!["--grid", "controller.kp=log(-1..5):3"], "--grid"),
        (vec!["--grid", "controller.kp=[1,2"], "--grid"),
        (vec!["--grid", "controller.nope=1..2:2"], "--grid"),
        (vec!["--grid", "controller.kp=-5..1:3"], "--grid"),
        (vec!["--grid", "controller.kp=1..2:2000000"], "--grid"),
        (
            vec![
                "--grid",
                "controller.kp=1..2:2",
                "--grid",
                "controller.kp=[3]",
            ],
            "twice",
        ),
        (
            vec![
                "--grid",
                "controller.kp=1..2:1000",
                "--grid",
                "controller.kd=1..2:1000",
            ],
            "flights",
        ),
        (
            vec!["--vary", "sim.model_error=uniform(0.1,-0.1)"],
            "--vary",
        ),
        (vec!["--vary", "sim.model_error=normal(0,-1)"], "--vary"),
        (vec!["--vary", "sim.wind=normal([0,0,0],[1,1])"], "--vary"),
        (vec!["--vary", "sim.model_error=gauss(0,1)"], "--vary"),
        (vec!["--vary", "sim.nope=uniform(0,1)"], "--vary"),
        (vec!["--samples", "0"], "--samples"),
        (vec!["--samples", "many"], "--samples"),
        (vec!["--shard", "3/2"], "--shard"),
        (vec!["--shard", "0/2"], "--shard"),
        (vec!["--metric", "stop_reason"], "--metric"),
        (vec!["--metric", "nope"], "--metric"),
        (vec!["--preset", "nope"], "--preset"),
    ] {
        let o = squat()
            .args(["sweep", "warehouse", "--out"])
            .arg(&out)
            .args(&extra)
            .output()
            .unwrap();
        refused(&o, flag, &extra);
        assert!(!out.exists(), "{extra:?} wrote the CSV");
    }
    // An output folder that does not exist is refused before any flight.
    let o = squat()
        .args(["sweep", "warehouse", "--out", "/no/such/dir/s.csv"])
        .output()
        .unwrap();
    refused(&o, "--out", &"a missing folder");
    std::fs::remove_dir_all(&dir).ok();
}

fn study_command(out: &Path, extra: &[&str]) -> Command {
    let mut c = squat();
    c.args([
        "sweep",
        "warehouse",
        "--set",
        "sim.duration=2",
        "--grid",
        "controller.lambda=[20,80,140]",
        "--grid",
        "controller.k=log(20..180):2",
        "--samples",
        "3",
        "--vary",
        "sim.model_error=uniform(-0.1,0.1)",
        "--vary",
        "sim.wind=normal([0,0,0],[0.05,0.05,0.02])",
        "--quiet",
        "--out",
    ])
    .arg(out)
    .args(extra);
    if !extra.contains(&"--seed") {
        c.args(["--seed", "11"]);
    }
    c
}

fn small_study(out: &Path, extra: &[&str]) -> Output {
    study_command(out, extra).output().unwrap()
}

#[test]
fn shards_concatenate_to_the_whole_and_runs_repeat_bit_for_bit() {
    let dir = scratch("shards");
    let whole = dir.join("whole.csv");
    ok(small_study(&whole, &[]));
    let text = read(&whole);
    let (header, rows) = parse_csv(&text);
    assert_eq!(rows.len(), 18, "3 × 2 points × 3 samples");
    for c in [
        "flight",
        "grid_point",
        "sample",
        "controller.lambda",
        "controller.k",
        "sim.model_error",
        "sim.wind.0",
        "sim.wind.2",
        "rms_position_error_m",
        "reached_goal",
        "diverged",
        "error",
    ] {
        col(&header, c);
    }
    assert!(!header.iter().any(|h| h == "wall_time_s"));
    // Sample s draws the same values at every grid point (common random numbers).
    let (me, sm) = (col(&header, "sim.model_error"), col(&header, "sample"));
    for r in &rows {
        let first = rows.iter().find(|q| q[sm] == r[sm]).unwrap();
        assert_eq!(r[me], first[me]);
    }
    let draws: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[me].as_str()).collect();
    assert_eq!(draws.len(), 3, "three distinct samples");

    // Again, and on one thread: the same bytes.
    let again = dir.join("again.csv");
    ok(small_study(&again, &[]));
    assert_eq!(read(&again), text);
    let one_thread = dir.join("one.csv");
    ok(study_command(&one_thread, &[])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap());
    assert_eq!(read(&one_thread), text);
    // Another seed: other draws.
    let other = dir.join("other.csv");
    ok(small_study(&other, &["--seed", "12"]));
    assert_ne!(read(&other), text);

    // Five uneven shards: their rows in order, under one header, are the whole.
    let mut joined = String::new();
    for k in 1..=5 {
        let part = dir.join(format!("part{k}.csv"));
        ok(small_study(&part, &["--shard", &format!("{k}/5")]));
        let t = read(&part);
        let mut lines = t.lines();
        let h = lines.next().unwrap();
        if k == 1 {
            joined.push_str(h);
            joined.push('\n');
        } else {
            assert_eq!(h, text.lines().next().unwrap());
        }
        for l in lines {
            joined.push_str(l);
            joined.push('\n');
        }
    }
    assert_eq!(joined, text);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn cells_are_the_flights_squat_run_flies() {
    let dir = scratch("cells");
    let csv = dir.join("s.csv");
    let json = dir.join("s.json");
    ok(squat()
        .args([
            "sweep",
            "warehouse",
            "--preset",
            "seed001-sliding",
            "--set",
            "sim.model_error=0.05",
            "--grid",
            "controller.lambda=20..140:3",
            "--grid",
            "controller.k=[20,100]",
            "--quiet",
            "--out",
        ])
        .arg(&csv)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap());
    let (header, rows) = parse_csv(&read(&csv));
    assert_eq!(rows.len(), 6);
    let (lc, kc) = (
        col(&header, "controller.lambda"),
        col(&header, "controller.k"),
    );
    let fields = [
        "rms_position_error_m",
        "max_position_error_m",
        "diverged",
        "steps",
        "min_clearance_m",
    ];
    let mut diverged = 0;
    for r in &rows {
        let summary = dir.join("run.json");
        ok(squat()
            .args([
                "run",
                "warehouse",
                "--preset",
                "seed001-sliding",
                "--set",
                "sim.model_error=0.05",
                "--set",
                &format!("controller.lambda={}", r[lc]),
                "--set",
                &format!("controller.k={}", r[kc]),
                "--quiet",
                "--summary-json",
            ])
            .arg(&summary)
            .output()
            .unwrap());
        let v = read_json(&summary);
        for f in fields {
            assert_eq!(
                r[col(&header, f)],
                v[f].to_string(),
                "{f} at λ={} K={}",
                r[lc],
                r[kc]
            );
        }
        // Diverged, or ended against the floor or the walls first (they are solid).
        diverged += usize::from(v["diverged"].as_bool().unwrap() || v["collided"] == true);
    }
    // Seed 001's λ = K = 20 diverges; a fast attitude loop does not: the sweep sees both.
    assert!(
        diverged >= 1 && diverged < rows.len(),
        "{diverged} diverged"
    );
    let j = read_json(&json);
    let points = j["points"].as_array().unwrap();
    assert_eq!(points.len(), 6);
    let first = &points[0];
    assert_eq!(first["values"]["controller.lambda"], 20.0);
    assert_eq!(first["values"]["controller.k"], 20.0);
    assert_eq!(first["success_rate"], 0.0);
    let best = j["best_grid_point"].as_u64().unwrap() as usize;
    assert_eq!(points[best]["success_rate"], 1.0);
    for p in points {
        let m = &p["metric"];
        let (lo, med, hi) = (
            m["p10"].as_f64().unwrap(),
            m["median"].as_f64().unwrap(),
            m["p90"].as_f64().unwrap(),
        );
        assert!(lo <= med && med <= hi);
        if p["success_rate"] == 1.0 {
            assert!(
                m["mean"].as_f64().unwrap() >= points[best]["metric"]["mean"].as_f64().unwrap()
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn string_and_integer_grids_on_the_planner_scenario() {
    let dir = scratch("forest");
    let csv = dir.join("f.csv");
    ok(squat()
        .args([
            "sweep",
            "forest",
            "--set",
            "sim.duration=0.3",
            "--grid",
            "planner.model=[integrator,quadrotor]",
            "--grid",
            "world.random_forest.seed=0..2:3",
            "--quiet",
            "--out",
        ])
        .arg(&csv)
        .output()
        .unwrap());
    let (header, rows) = parse_csv(&read(&csv));
    assert_eq!(rows.len(), 6);
    let (m, s) = (
        col(&header, "planner.model"),
        col(&header, "world.random_forest.seed"),
    );
    assert_eq!(rows[0][m], "integrator");
    assert_eq!(rows[5][m], "quadrotor");
    let seeds: Vec<&str> = rows.iter().map(|r| r[s].as_str()).collect();
    assert_eq!(seeds, ["0", "1", "2", "0", "1", "2"]);
    let e = col(&header, "error");
    assert!(rows.iter().all(|r| r[e].is_empty()), "{rows:?}");
    col(&header, "replans");
    // Seeds are whole numbers: 0..2:4 would fly seed 0.666…
    let o = squat()
        .args([
            "sweep",
            "forest",
            "--grid",
            "world.random_forest.seed=0..2:4",
            "--out",
        ])
        .arg(dir.join("bad.csv"))
        .output()
        .unwrap();
    let err = refused(&o, "--grid", &"seeds 0..2:4");
    assert!(err.contains("whole"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Ctrl-C during a long sweep: exit 130 and a valid CSV of the flights finished so far.
/// The checks need rows: the signal is sent later on a slower machine until some flights
/// had finished (every check used to hold on an empty CSV too).
#[test]
fn ctrl_c_writes_the_finished_flights_as_a_valid_csv() {
    for wait_ms in [1500u64, 4000, 10_000, 30_000] {
        let dir = scratch(&format!("ctrlc-{wait_ms}"));
        let csv = dir.join("s.csv");
        let child = squat()
            .args([
                "sweep",
                "warehouse",
                "--grid",
                "controller.lambda=40..200:100",
                "--grid",
                "controller.k=40..200:100",
                "--quiet",
                "--out",
            ])
            .arg(&csv)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(wait_ms));
        let kill = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(130), "{err}");
        let (header, rows) = parse_csv(&read(&csv));
        if rows.is_empty() {
            std::fs::remove_dir_all(&dir).ok();
            continue;
        }
        assert!(rows.len() < 10_000, "Ctrl-C did not stop the sweep");
        assert!(
            err.contains(&format!("{} of 10000 flights", rows.len())),
            "{err}"
        );
        // The rows are whole flights, in order, each with its own grid values.
        let f = col(&header, "flight");
        let idx: Vec<usize> = rows.iter().map(|r| r[f].parse().unwrap()).collect();
        assert!(idx.windows(2).all(|w| w[0] < w[1]));
        let steps = col(&header, "steps");
        assert!(
            rows.iter()
                .all(|r| r[steps] == "30000" || r[col(&header, "diverged")] == "true"),
            "a flight cut short was written"
        );
        let k = col(&header, "controller.k");
        for (r, i) in rows.iter().zip(&idx) {
            let want = 40.0 + 160.0 * (i % 100) as f64 / 99.0;
            let got: f64 = r[k].parse().unwrap();
            assert!(
                (got - want).abs() < 1e-9,
                "flight {i}: k = {got}, not {want}"
            );
        }
        assert_no_temporaries(&dir);
        std::fs::remove_dir_all(&dir).ok();
        return;
    }
    panic!("no flight finished before Ctrl-C, even after 30 s");
}

#[test]
fn plots_for_one_and_two_grids_and_refusals() {
    let dir = scratch("plot");
    let csv = dir.join("s.csv");
    let png = dir.join("map.png");
    // Whole flights (a 1 s flight never reaches the goal: every cell was a grey failure).
    ok(squat()
        .args([
            "sweep",
            "warehouse",
            "--grid",
            "controller.lambda=[20,80]",
            "--grid",
            "controller.k=[20,80,140]",
            "--log-scale",
            "--plot-size",
            "4x3in",
            "--dpi",
            "150",
            "--quiet",
            "--out",
        ])
        .arg(&csv)
        .arg("--plot")
        .arg(&png)
        .output()
        .unwrap());
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (600, 450));
    // Its six cells are painted (a blank or grey figure of the right size used to pass).
    let colourful = colourful_pixels(&img.to_rgb8());
    assert!(
        colourful > 600 * 450 / 4,
        "{colourful} coloured pixels of {}",
        600 * 450
    );
    let svg = dir.join("band.svg");
    ok(squat()
        .args([
            "sweep",
            "warehouse",
            "--set",
            "sim.duration=1",
            "--grid",
            "controller.kp=log(10..400):4",
            "--quiet",
            "--out",
        ])
        .arg(&csv)
        .arg("--plot")
        .arg(&svg)
        .output()
        .unwrap());
    let text = read(&svg);
    assert!(text.starts_with("<svg") && text.contains("controller.kp [1/s²]"));
    for (extra, needle) in [
        (
            vec!["--plot", "x.jpg", "--grid", "controller.k=[1,2]"],
            "--plot",
        ),
        (
            vec![
                "--plot",
                "x.png",
                "--grid",
                "controller.k=[1,2]",
                "--grid",
                "controller.kp=[1,2]",
                "--grid",
                "controller.kd=[1,2]",
            ],
            "--plot",
        ),
        (vec!["--plot", "x.png"], "--plot"),
        (
            vec![
                "--plot",
                "x.png",
                "--grid",
                "controller.k=[1,2]",
                "--plot-size",
                "9x",
            ],
            "--plot-size",
        ),
    ] {
        let o = squat()
            .current_dir(&dir)
            .args(["sweep", "warehouse", "--out", "o.csv"])
            .args(&extra)
            .output()
            .unwrap();
        refused(&o, needle, &extra);
        assert!(!dir.join("o.csv").exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The forest benchmark in small: seeds × models, short flights.
fn forest_bench(dir: &Path, extra: &[&str]) -> Command {
    let mut c = squat();
    c.current_dir(dir)
        .args([
            "sweep",
            "forest",
            "--set",
            "sim.duration=2",
            "--grid",
            "world.random_forest.seed=0..3:4",
            "--grid",
            "planner.model=[integrator,quadrotor]",
            "--metric",
            "path_length_m",
            "--quiet",
        ])
        .args(extra);
    c
}

#[test]
fn seed_grids_are_aggregated_and_shards_resummarise_to_the_whole() {
    let dir = scratch("resummary");
    ok(forest_bench(
        &dir,
        &[
            "--out",
            "whole.csv",
            "--json",
            "whole.json",
            "--table",
            "whole.md",
            "--plot",
            "whole.png",
        ],
    )
    .output()
    .unwrap());
    let (header, rows) = parse_csv(&read(&dir.join("whole.csv")));
    assert_eq!(rows.len(), 8);
    // The JSON keeps every grid point and adds one group per model over the four seeds.
    let doc = read_json(&dir.join("whole.json"));
    assert_eq!(doc["points"].as_array().unwrap().len(), 8);
    assert_eq!(doc["aggregated_over"][0], "world.random_forest.seed");
    let groups = doc["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 2);
    let (m, len) = (col(&header, "planner.model"), col(&header, "path_length_m"));
    for (g, model) in groups.iter().zip(["integrator", "quadrotor"]) {
        assert_eq!(g["values"]["planner.model"], model);
        assert_eq!(g["flights"], 4);
        // The group's mean path length is the mean over that model's four rows.
        let lengths: Vec<f64> = rows
            .iter()
            .filter(|r| r[m] == model)
            .map(|r| r[len].parse().unwrap())
            .collect();
        let mean = lengths.iter().sum::<f64>() / 4.0;
        let got = g["metric"]["mean"].as_f64().unwrap();
        assert!(
            (got - mean).abs() <= 1e-12 * mean.abs().max(1.0),
            "{got} vs {mean}"
        );
    }
    // The table: one line per model, its success counted from the rows.
    let table = read(&dir.join("whole.md"));
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 4, "{table}");
    assert!(lines[0].starts_with("| planner.model | success | collisions |"));
    let (rg, co, dv) = (
        col(&header, "reached_goal"),
        col(&header, "collided"),
        col(&header, "diverged"),
    );
    for (line, model) in lines[2..].iter().zip(["integrator", "quadrotor"]) {
        let ok = rows
            .iter()
            .filter(|r| r[m] == model && r[rg] == "true" && r[co] == "false" && r[dv] == "false")
            .count();
        assert!(line.starts_with(&format!("| {model} | {ok}/4 |")), "{line}");
        assert!(
            line.contains(" ms |"),
            "in-memory table has solve times: {line}"
        );
    }
    let img = image::open(dir.join("whole.png")).unwrap();
    assert_eq!((img.width(), img.height()), (900, 700));

    // Three shards, joined under one header, re-summarised: the same JSON, byte for byte.
    let mut joined = String::new();
    for k in 1..=3 {
        let part = format!("part{k}.csv");
        ok(
            forest_bench(&dir, &["--out", &part, "--shard", &format!("{k}/3")])
                .output()
                .unwrap(),
        );
        let t = read(&dir.join(&part));
        for (i, l) in t.lines().enumerate() {
            if i > 0 || k == 1 {
                joined.push_str(l);
                joined.push('\n');
            }
        }
    }
    std::fs::write(dir.join("joined.csv"), &joined).unwrap();
    ok(forest_bench(
        &dir,
        &[
            "--from",
            "joined.csv",
            "--json",
            "again.json",
            "--table",
            "again.md",
            "--plot",
            "again.png",
        ],
    )
    .output()
    .unwrap());
    assert_eq!(read(&dir.join("again.json")), read(&dir.join("whole.json")));
    // Without --timings the CSV has no solve times: the table says so, the rest is equal.
    let again = read(&dir.join("again.md"));
    assert!(again.contains("— (no --timings)"), "{again}");
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| {
                let mut c: Vec<&str> = l.split(" | ").collect();
                if c.len() > 6 {
                    c.remove(6);
                }
                c.join(" | ")
            })
            .collect()
    };
    assert_eq!(strip(&again), strip(&table));
    // The figure from the CSV is the figure of the run, pixel for pixel.
    assert!(
        image::open(dir.join("again.png")).unwrap().to_rgb8()
            == image::open(dir.join("whole.png")).unwrap().to_rgb8(),
        "the re-summarised figure differs"
    );

    // With --timings, the table from the CSV is the table of the run.
    ok(forest_bench(
        &dir,
        &["--out", "timed.csv", "--timings", "--table", "timed.md"],
    )
    .output()
    .unwrap());
    ok(
        forest_bench(&dir, &["--from", "timed.csv", "--table", "timed2.md"])
            .output()
            .unwrap(),
    );
    assert_eq!(read(&dir.join("timed2.md")), read(&dir.join("timed.md")));

    // Refusals, exit 2 naming --from and the line: other flags, a second header (plain
    // `cat` of the shards), flights out of order, a missing file.
    let whole_text = read(&dir.join("whole.csv"));
    let mut lines: Vec<&str> = whole_text.lines().collect();
    let doubled = format!("{}\n{}\n", whole_text.trim_end(), lines[0]);
    std::fs::write(dir.join("doubled.csv"), doubled).unwrap();
    lines.swap(1, 2);
    std::fs::write(dir.join("swapped.csv"), lines.join("\n") + "\n").unwrap();
    for (file, extra, needle) in [
        ("whole.csv", vec!["--grid", "controller.kp=[1,2]"], "line 1"),
        ("doubled.csv", vec![], "line 10: a second header"),
        ("swapped.csv", vec![], "line 3: flight 0 after flight 1"),
        ("missing.csv", vec![], "missing.csv"),
    ] {
        let o = forest_bench(&dir, &["--from", file, "--json", "bad.json"])
            .args(&extra)
            .output()
            .unwrap();
        let err = refused(&o, needle, &file);
        assert!(err.contains("--from"), "{file}: {err}");
        assert!(!dir.join("bad.json").exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--known-ratio`: each world flown again with the whole world known; the table adds the
/// ratio of arrival times and the speed as a fraction of the limit, and the rest of the
/// table is that of the sweep without it (the scenario's own flights, unchanged).
#[test]
fn known_ratio_pairs_each_world_with_the_whole_world_known() {
    let dir = scratch("known_ratio");
    let bench = |extra: &[&str]| {
        let mut c = squat();
        c.current_dir(&dir)
            .args([
                "sweep",
                "forest",
                "--grid",
                "world.random_forest.seed=0..1:2",
                "--grid",
                "planner.model=[integrator,quadrotor]",
                "--quiet",
            ])
            .args(extra);
        c
    };
    ok(bench(&[
        "--known-ratio",
        "--out",
        "k.csv",
        "--table",
        "k.md",
        "--json",
        "k.json",
    ])
    .output()
    .unwrap());
    // The JSON counts the scenario's flights only.
    let doc = read_json(&dir.join("k.json"));
    assert_eq!(
        (doc["flights"].as_u64(), doc["flights_asked"].as_u64()),
        (Some(4), Some(4))
    );
    assert_eq!(doc["points"].as_array().unwrap().len(), 4);
    ok(bench(&["--out", "plain.csv", "--table", "plain.md"])
        .output()
        .unwrap());
    // The CSV holds both flights of each world, the sensing radius as the last grid.
    let (header, rows) = parse_csv(&read(&dir.join("k.csv")));
    assert_eq!(rows.len(), 8);
    let r = col(&header, "planner.sensing_radius_m");
    assert_eq!(
        rows.iter().map(|row| row[r].as_str()).collect::<Vec<_>>(),
        ["5.0", "inf", "5.0", "inf", "5.0", "inf", "5.0", "inf"]
    );
    let table = read(&dir.join("k.md"));
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 4, "{table}");
    assert!(
        lines[0].ends_with(
            "| arrival ÷ known world median / p90 (worlds) | avg speed ÷ limit median (known world) |"
        ),
        "{table}"
    );
    let cells = |l: &str| -> Vec<String> {
        l.trim_matches('|')
            .split(" | ")
            .map(|c| c.trim().to_string())
            .collect()
    };
    for line in &lines[2..] {
        let c = cells(line);
        let n = c.len();
        // Both worlds arrived both ways: "m / p× (2)".
        let (ratio, pairs) = c[n - 2].split_once("× (").expect(line);
        assert_eq!(pairs, "2)", "{line}");
        let (m, p) = ratio.split_once(" / ").expect(line);
        let (m, p): (f64, f64) = (m.parse().unwrap(), p.parse().unwrap());
        // Knowing less must not make it much faster, nor cost an order of magnitude.
        assert!((1.0..2.0).contains(&m) && m <= p && p < 2.0, "{line}");
        let (own, known) = c[n - 1].split_once(" (").expect(line);
        let own: f64 = own.parse().unwrap();
        let known: f64 = known.trim_end_matches(')').parse().unwrap();
        // Average speed ÷ 4 m/s, per axis: a fraction, the known world's no slower.
        assert!(0.4 < own && own <= known && known < 1.1, "{line}");
    }
    let plain = read(&dir.join("plain.md"));
    for (k, p) in lines.iter().zip(plain.lines()).skip(2) {
        let (c, n) = (cells(k), cells(k).len());
        // Solve times are wall-clock: compared without them.
        let mut own = c[..n - 2].to_vec();
        let mut theirs = cells(p);
        own.remove(6);
        theirs.remove(6);
        assert_eq!(own, theirs);
    }
    // Re-summarised from the CSV with the flag again: the same table but the solve times.
    ok(
        bench(&["--known-ratio", "--from", "k.csv", "--table", "again.md"])
            .output()
            .unwrap(),
    );
    let again = read(&dir.join("again.md"));
    for (a, k) in again.lines().zip(table.lines()).skip(2) {
        let (mut a, mut k) = (cells(a), cells(k));
        a.remove(6);
        k.remove(6);
        assert_eq!(a, k);
    }
    // Re-summarised without the flag, or a plain CSV with it: refused, saying which.
    for (extra, needle) in [
        (
            vec!["--from", "k.csv"],
            "flown with --known-ratio: give it again",
        ),
        (
            vec!["--from", "plain.csv", "--known-ratio"],
            "flown without --known-ratio",
        ),
    ] {
        let o = bench(&extra).args(["--table", "bad.md"]).output().unwrap();
        refused(&o, needle, &extra);
        assert!(!dir.join("bad.md").exists());
    }
    // Refusals, exit 2 naming the flag: the radius gridded too; a scenario without a planner.
    for (args, needle) in [
        (
            vec![
                "sweep",
                "forest",
                "--grid",
                "planner.sensing_radius_m=[3,5]",
                "--known-ratio",
                "--out",
                "bad.csv",
            ],
            "--known-ratio: --grid planner.sensing_radius_m",
        ),
        (
            vec!["sweep", "warehouse", "--known-ratio", "--out", "bad.csv"],
            "--known-ratio: scenario",
        ),
    ] {
        let o = squat().current_dir(&dir).args(&args).output().unwrap();
        refused(&o, needle, &args);
        assert!(!dir.join("bad.csv").exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

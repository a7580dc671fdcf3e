//! Fuzzing the study surfaces (issue 26 §4): sweep specifications (`--grid`, `--vary`,
//! `--shard`), the study CSVs `sweep --from` reads back, and the telemetry CSVs `squat plot`
//! draws. proptest generates hostile specifications from their grammar and mutates real
//! CSVs (cells set to hostile values, lines dropped, repeated or swapped, bytes inserted,
//! the text cut short); nothing may panic, every refusal names its flag or file and line,
//! and whatever is accepted is sane (exact numbers, finite draws, shards that partition
//! the study, flights in order, figures drawn in bounded time).
//!
//! `cargo test` runs a small seeded set of cases; a long run:
//! `SQUAT_FUZZ_SECONDS=600 cargo test --release -p squat-study --test fuzz -- --nocapture`
//! (rounds of cases with their own seeds until the time is spent). What long runs found is
//! kept below as regression tests.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use squat_core::world::SplitMix64;
use squat_study::cli::parse_shard;
use squat_study::figure::{FigureSize, render_rgb};
use squat_study::limits::{MAX_GRID_POINTS, MAX_SHARDS};
use squat_study::resummary::parse_study_csv;
use squat_study::spec::{Distribution, Grid, Spacing, Vary};
use squat_study::sweep::{StudyPlan, StudyScenario, run_flights, summary_columns, write_csv};
use squat_study::telemetry_plot::{Panel, TelemetryFigure, parse_run};

/// Numbers that have broken parsers and formatters before.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-0.0",
    "1",
    "-1",
    "0.1",
    "1e-7",
    "5e-324",
    "-5e-324",
    "2.2250738585072014e-308",
    "1e-310",
    "1e300",
    "-1e300",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "-1.7976931348623157e308",
    "1e309",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "9007199254740992",
    "9007199254740993",
    "-9007199254740993",
    "9223372036854775807",
    "9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "100",
    "10000",
    "10001",
    "1000000",
    "0x10",
    "1_000",
    "+5",
    " 3 ",
    "",
    "x",
    "quadrotor",
    "\"a,b\"",
];

fn budget() -> Option<Duration> {
    std::env::var("SQUAT_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .map(Duration::from_secs)
}

fn runner(round: u64, salt: &[u8; 8], cases: u32) -> TestRunner {
    let mut seed = [0u8; 32];
    seed[..8].copy_from_slice(&round.to_le_bytes());
    seed[8..16].copy_from_slice(salt);
    TestRunner::new_with_rng(
        Config {
            cases,
            failure_persistence: None,
            max_shrink_iters: 2000,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &seed),
    )
}

/// Run `check` on `strategy`'s cases: `cases` once under `cargo test`, rounds of
/// `long_cases` until `SQUAT_FUZZ_SECONDS` have passed otherwise. Returns the cases run.
fn fuzz<S: Strategy>(
    name: &str,
    salt: &[u8; 8],
    cases: u32,
    long_cases: u32,
    strategy: S,
    check: impl Fn(S::Value) -> Result<(), TestCaseError>,
) -> u64 {
    let budget = budget();
    let per_round = if budget.is_some() { long_cases } else { cases };
    let t0 = Instant::now();
    let mut total = 0u64;
    for round in 0u64.. {
        let mut r = runner(round, salt, per_round);
        if let Err(e) = r.run(&strategy, &check) {
            panic!("{name}, round {round}: {e}");
        }
        total += u64::from(per_round);
        if budget.is_none_or(|b| t0.elapsed() >= b) {
            break;
        }
    }
    eprintln!(
        "fuzz {name}: {total} cases in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    total
}

/// The built-in warehouse as a study's scenario, flown for `duration` seconds.
fn warehouse(duration: &str) -> StudyScenario {
    let text = squat_core::scenario::BUILTIN
        .iter()
        .find(|(n, _)| *n == "warehouse")
        .unwrap()
        .1
        .to_string();
    StudyScenario::from_text(
        "warehouse".into(),
        text,
        vec![format!("sim.duration={duration}")],
    )
    .unwrap()
}

fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => (0..NUMBERS.len()).prop_map(|i| NUMBERS[i].to_string()),
        2 => any::<f64>().prop_map(|x| format!("{x}")),
        1 => any::<i64>().prop_map(|x| x.to_string()),
        1 => (-1000i64..1000).prop_map(|x| x.to_string()),
        1 => "[ -~]{0,6}",
    ]
}

fn key() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => prop::sample::select(vec![
            "controller.kp",
            "controller.kd",
            "controller.kind",
            "controller.lambda",
            "sim.model_error",
            "sim.wind",
            "sim.duration",
            "world.random_forest.seed",
            "world.random_forest.count",
            "planner.model",
        ])
        .prop_map(String::from),
        1 => "[a-z_.0-9-]{0,12}",
        1 => "[ -~]{0,8}",
    ]
}

/// A `--grid` argument from its grammar (and near misses).
fn grid_arg() -> impl Strategy<Value = String> {
    let points = prop_oneof![
        (0usize..30).prop_map(|n| n.to_string()),
        Just(MAX_GRID_POINTS.to_string()),
        Just((MAX_GRID_POINTS + 1).to_string()),
        number(),
    ];
    let list = prop::collection::vec(number(), 0..6).prop_map(|v| format!("[{}]", v.join(",")));
    let spec = prop_oneof![
        3 => (number(), number(), points.clone()).prop_map(|(a, b, n)| format!("{a}..{b}:{n}")),
        2 => (number(), number(), points).prop_map(|(a, b, n)| format!("log({a}..{b}):{n}")),
        3 => list,
        1 => "[ -~]{0,16}",
    ];
    (key(), spec).prop_map(|(k, s)| format!("{k}={s}"))
}

/// A `--vary` argument from its grammar (and near misses).
fn vary_arg() -> impl Strategy<Value = String> {
    let param = prop_oneof![
        3 => number(),
        1 => prop::collection::vec(number(), 0..4).prop_map(|v| format!("[{}]", v.join(","))),
    ];
    let spec = prop_oneof![
        2 => (param.clone(), param.clone()).prop_map(|(a, b)| format!("uniform({a},{b})")),
        2 => (param.clone(), param).prop_map(|(a, b)| format!("normal({a},{b})")),
        2 => prop::collection::vec(number(), 0..5).prop_map(|v| format!("choice({})", v.join(","))),
        1 => ("[a-z]{0,8}", "[ -~]{0,10}").prop_map(|(n, a)| format!("{n}({a})")),
        1 => "[ -~]{0,16}",
    ];
    (key(), spec).prop_map(|(k, s)| format!("{k}={s}"))
}

fn shard_arg() -> impl Strategy<Value = String> {
    let part = prop_oneof![
        (0usize..20).prop_map(|n| n.to_string()),
        Just(MAX_SHARDS.to_string()),
        Just((MAX_SHARDS + 1).to_string()),
        number(),
    ];
    prop_oneof![
        4 => (part.clone(), part).prop_map(|(k, n)| format!("{k}/{n}")),
        1 => "[ -~]{0,8}",
    ]
}

/// A list item the parser takes as an integer: its text must stay that integer.
fn integer_literal(item: &str) -> Option<i128> {
    let t = item.trim();
    if t.contains(['.', 'e', 'E']) {
        return None;
    }
    t.parse::<i128>().ok()
}

fn check_grid(arg: &str) -> Result<(), TestCaseError> {
    let g = match Grid::parse(arg) {
        Err(e) => {
            prop_assert!(!e.is_empty());
            return Ok(());
        }
        Ok(g) => g,
    };
    prop_assert!(!g.values.is_empty() && g.values.len() <= MAX_GRID_POINTS);
    for v in &g.values {
        if let Some(x) = v.num {
            prop_assert!(x.is_finite(), "{arg}: {x}");
            // The text is the number flown: it reads back as the same float.
            let back: f64 = v
                .text
                .parse()
                .map_err(|_| TestCaseError::fail(format!("{arg}: `{}` not a number", v.text)))?;
            // (−0 is written `0`: equal, not the same bits.)
            prop_assert_eq!(back, x, "{}: `{}`", arg, v.text);
        }
    }
    match g.spacing {
        Spacing::List => {
            let inner = arg.split_once('=').unwrap().1.trim();
            let items: Vec<&str> = inner[1..inner.len() - 1].split(',').collect();
            if items.len() == g.values.len() {
                for (item, v) in items.iter().zip(&g.values) {
                    // Whole numbers are written as integers, exactly as given (2^53 + 1
                    // used to become the float 9007199254740992.0).
                    if let Some(i) = integer_literal(item)
                        && v.num.is_some()
                    {
                        prop_assert_eq!(
                            v.text.parse::<i128>().ok(),
                            Some(i),
                            "{}: `{}` became `{}`",
                            arg,
                            item,
                            v.text
                        );
                    }
                }
            }
        }
        Spacing::Linear | Spacing::Log => {
            prop_assert!(g.values.len() >= 2);
            let x: Vec<f64> = g.values.iter().map(|v| v.num.unwrap()).collect();
            prop_assert!(
                x.windows(2).all(|w| w[0] < w[1]),
                "{}: not increasing: {:?}",
                arg,
                x
            );
            if g.spacing == Spacing::Log {
                prop_assert!(x[0] > 0.0);
            }
        }
    }
    Ok(())
}

fn toml_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

fn check_vary(arg: &str) -> Result<(), TestCaseError> {
    let v = match Vary::parse(arg) {
        Err(e) => {
            prop_assert!(!e.is_empty());
            return Ok(());
        }
        Ok(v) => v,
    };
    let mut rng = SplitMix64::new(7);
    for _ in 0..64 {
        let s = v.sample(&mut rng);
        prop_assert!(
            s.components.iter().all(|x| x.is_finite()),
            "{}: drew {:?}",
            arg,
            s.components
        );
        // What is drawn is what is flown: the --set text reads back as the components.
        if !s.components.is_empty() {
            let t: toml::Table = toml::from_str(&format!("v = {}", s.text))
                .map_err(|e| TestCaseError::fail(format!("{arg}: `{}`: {e}", s.text)))?;
            let back: Vec<f64> = match &t["v"] {
                toml::Value::Array(a) => a.iter().filter_map(toml_number).collect(),
                other => toml_number(other).into_iter().collect(),
            };
            prop_assert_eq!(&back, &s.components, "{}: `{}`", arg, s.text);
        }
        if let Distribution::Uniform { lo, hi } = &v.dist {
            for ((x, l), h) in s.components.iter().zip(lo).zip(hi) {
                prop_assert!(l <= x && x <= h, "{arg}: {x} outside [{l}, {h}]");
            }
        }
    }
    let want = match &v.dist {
        Distribution::Uniform { lo: c, .. } | Distribution::Normal { mean: c, .. } if v.vector => {
            c.len()
        }
        _ => 1,
    };
    prop_assert_eq!(v.columns().len(), want);
    Ok(())
}

fn check_shard(arg: &str, flights: usize) -> Result<(), TestCaseError> {
    let (k, n) = match parse_shard(arg) {
        Err(e) => {
            prop_assert!(!e.is_empty());
            return Ok(());
        }
        Ok(kn) => kn,
    };
    prop_assert!(1 <= k && k <= n && n <= MAX_SHARDS);
    // Shards of a study are contiguous, in order and cover it exactly once.
    let plan = StudyPlan {
        grids: vec![Grid::parse(&format!("controller.kp=1..2:{}", flights.max(2))).unwrap()],
        samples: 1,
        ..StudyPlan::default()
    };
    let total = plan.flights();
    let r = plan.shard(k, n);
    prop_assert!(r.start <= r.end && r.end <= total);
    if k > 1 {
        prop_assert_eq!(plan.shard(k - 1, n).end, r.start);
    } else {
        prop_assert_eq!(r.start, 0);
    }
    if k == n {
        prop_assert_eq!(r.end, total);
    }
    Ok(())
}

static SPEC_PLANS_CHECKED: AtomicU64 = AtomicU64::new(0);

/// `--grid`, `--vary` and `--shard`, each alone and together in a plan checked against the
/// warehouse (errors name the flag or the key).
#[test]
fn fuzz_sweep_specifications() {
    let study = warehouse("0.2");
    let strategy = (
        prop::collection::vec(grid_arg(), 0..3),
        prop::collection::vec(vary_arg(), 0..3),
        shard_arg(),
        1usize..2000,
    );
    let total = fuzz(
        "sweep specifications",
        b"squatspc",
        3000,
        20_000,
        strategy,
        |(grids, varies, shard, flights)| {
            for g in &grids {
                check_grid(g)?;
            }
            for v in &varies {
                check_vary(v)?;
            }
            check_shard(&shard, flights)?;
            let (Ok(grids), Ok(varies)) = (
                grids
                    .iter()
                    .map(|g| Grid::parse(g))
                    .collect::<Result<Vec<_>, _>>(),
                varies
                    .iter()
                    .map(|v| Vary::parse(v))
                    .collect::<Result<Vec<_>, _>>(),
            ) else {
                return Ok(());
            };
            // Small plans only: the check builds the scenario once per grid value.
            if grids.iter().map(|g| g.values.len()).sum::<usize>() > 24 {
                return Ok(());
            }
            let plan = StudyPlan {
                grids,
                varies,
                samples: 2,
                seed: 1,
            };
            SPEC_PLANS_CHECKED.fetch_add(1, Relaxed);
            if let Err(e) = plan.check(&study) {
                prop_assert!(
                    e.contains("--grid") || e.contains("--vary") || e.contains('`'),
                    "names no flag: {e}"
                );
                return Ok(());
            }
            // An accepted plan's first flight builds from its overrides, or is a flight
            // that fails with a message (never a panic).
            let spec = plan.flight(0);
            let _ = study.build(&spec.sets);
            Ok(())
        },
    );
    let checked = SPEC_PLANS_CHECKED.load(Relaxed);
    eprintln!("{checked} plans checked against the scenario");
    assert!(
        checked * 10 >= total,
        "only {checked} of {total} plans parsed"
    );
}

/// Regressions of the specifications (kept as plain tests).
#[test]
fn spec_regressions() {
    for arg in [
        "world.random_forest.seed=[9007199254740993]",
        "world.random_forest.seed=[9223372036854775807, -9223372036854775808]",
        // Found by the fuzzing: (b − a)·i overflowed, the points became infinite.
        "controller.kp=0..1e308:4",
        "controller.kp=-1e308..1e308:3",
        "controller.kp=-1.7976931348623157e308..1.7976931348623157e308:3",
        // Found by the fuzzing: points that round to one another repeated a flight.
        "controller.kp=-5e-324..0:3",
        "controller.kp=log(1..1.0000000000000002):3",
    ] {
        check_grid(arg).unwrap_or_else(|e| panic!("{arg}: {e}"));
    }
}

/// A hostile CSV cell.
fn cell() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => number(),
        1 => Just("true".to_string()),
        1 => Just("\"".to_string()),
        1 => Just("\"a\"\"b\"".to_string()),
        1 => Just("\"x,\ny\"".to_string()),
        1 => Just("flight".to_string()),
        1 => "[ -~]{0,6}",
    ]
}

/// One mutation of a CSV's text.
#[derive(Clone, Debug)]
enum CsvOp {
    /// Cell `c` of line `l` (both modulo their counts) set to a value.
    Cell(usize, usize, String),
    DropLine(usize),
    RepeatLine(usize),
    SwapLines(usize, usize),
    /// A cell added to or removed from a line.
    AddCell(usize),
    DropCell(usize, usize),
    Insert(usize, Vec<u8>),
    Truncate(usize),
}

fn csv_op() -> impl Strategy<Value = CsvOp> {
    prop_oneof![
        8 => (any::<usize>(), any::<usize>(), cell()).prop_map(|(l, c, v)| CsvOp::Cell(l, c, v)),
        1 => any::<usize>().prop_map(CsvOp::DropLine),
        1 => any::<usize>().prop_map(CsvOp::RepeatLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| CsvOp::SwapLines(a, b)),
        1 => any::<usize>().prop_map(CsvOp::AddCell),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(l, c)| CsvOp::DropCell(l, c)),
        1 => (any::<usize>(), prop::collection::vec(
            prop_oneof![Just(b','), Just(b'"'), Just(b'\n'), Just(b'\r'), Just(b'-'),
                        Just(b'e'), Just(b'.'), any::<u8>()], 1..5))
            .prop_map(|(p, b)| CsvOp::Insert(p, b)),
        1 => any::<usize>().prop_map(CsvOp::Truncate),
    ]
}

fn apply_csv(text: &str, op: &CsvOp) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    if lines.is_empty() {
        return text.to_string();
    }
    let n = lines.len();
    match op {
        CsvOp::Cell(l, c, v) => {
            let mut cells: Vec<String> = lines[l % n].split(',').map(String::from).collect();
            let k = c % cells.len();
            cells[k] = v.clone();
            lines[l % n] = cells.join(",");
        }
        CsvOp::DropLine(l) => {
            lines.remove(l % n);
        }
        CsvOp::RepeatLine(l) => {
            let line = lines[l % n].clone();
            lines.insert(l % n, line);
        }
        CsvOp::SwapLines(a, b) => lines.swap(a % n, b % n),
        CsvOp::AddCell(l) => lines[l % n].push_str(",0"),
        CsvOp::DropCell(l, c) => {
            let mut cells: Vec<&str> = lines[l % n].split(',').collect();
            let k = c % cells.len();
            cells.remove(k);
            lines[l % n] = cells.join(",");
        }
        CsvOp::Insert(p, bytes) => {
            let mut b = text.as_bytes().to_vec();
            let at = p % (b.len() + 1);
            b.splice(at..at, bytes.iter().copied());
            return String::from_utf8_lossy(&b).into_owned();
        }
        CsvOp::Truncate(p) => {
            let b = text.as_bytes();
            return String::from_utf8_lossy(&b[..p % (b.len() + 1)]).into_owned();
        }
    }
    lines.join("\n") + "\n"
}

fn mutated(text: &'static str) -> impl Strategy<Value = String> {
    prop::collection::vec(csv_op(), 0..4).prop_map(move |ops| {
        let mut t = text.to_string();
        for o in &ops {
            t = apply_csv(&t, o);
        }
        t
    })
}

/// The line an error names (`line N` or `NAME:N`), if any.
fn named_line(e: &str, name: &str) -> Option<usize> {
    let digits = |s: &str| {
        s.split(|c: char| !c.is_ascii_digit())
            .next()
            .and_then(|d| d.parse().ok())
    };
    if let Some(rest) = e.split("line ").nth(1) {
        return digits(rest);
    }
    digits(e.strip_prefix(&format!("{name}:"))?)
}

static FROM_ACCEPTED: AtomicU64 = AtomicU64::new(0);

/// `sweep --from` CSVs: a real study's CSV (2 × 2 grid, a drawn parameter, 2 samples),
/// mutated.
#[test]
fn fuzz_from_csvs() {
    let study = warehouse("0.3");
    let plan = StudyPlan {
        grids: vec![
            Grid::parse("controller.kp=[50,100]").unwrap(),
            Grid::parse("controller.kd=[10,20]").unwrap(),
        ],
        varies: vec![Vary::parse("sim.model_error=uniform(0,0.1)").unwrap()],
        samples: 2,
        seed: 3,
    };
    plan.check(&study).unwrap();
    let records = run_flights(&study, &plan, 0..plan.flights(), &|| false, &|_| {});
    let columns = summary_columns(&study, false).unwrap();
    let mut buf = Vec::new();
    write_csv(&mut buf, &plan, &columns, &records).unwrap();
    let text: &'static str = String::from_utf8(buf).unwrap().leak();
    let whole = parse_study_csv("--from", "f.csv", text, &study, &plan).unwrap();
    assert_eq!(whole.outcomes.len(), 8);
    let lines = text.lines().count();
    let total = fuzz("--from CSVs", b"squatfrm", 2000, 5000, mutated(text), |t| {
        match parse_study_csv("--from", "f.csv", &t, &study, &plan) {
            Err(e) => {
                prop_assert!(e.starts_with("--from f.csv: "), "{e}");
                if let Some(l) = named_line(&e, "--from f.csv") {
                    prop_assert!(l >= 1 && l <= t.lines().count().max(lines) + 2, "{e}");
                }
            }
            Ok(r) => {
                FROM_ACCEPTED.fetch_add(1, Relaxed);
                prop_assert!(r.outcomes.len() <= plan.flights());
                prop_assert!(r.outcomes.windows(2).all(|w| w[0].flight < w[1].flight));
                for o in &r.outcomes {
                    prop_assert_eq!(o.point, o.flight / 2);
                    for (k, v) in &o.fields {
                        prop_assert!(v.as_f64().is_none_or(f64::is_finite), "{k}: {v}");
                    }
                }
            }
        }
        Ok(())
    });
    let accepted = FROM_ACCEPTED.load(Relaxed);
    eprintln!("{accepted} accepted");
    assert!(
        accepted * 20 >= total,
        "{accepted} of {total} accepted: mutations that keep a valid file (a row dropped, a harmless cell) must pass"
    );
}

static PLOT_ACCEPTED: AtomicU64 = AtomicU64::new(0);

/// `squat plot` CSVs: a real 0.1 s telemetry, mutated; every accepted one drawn (all four
/// panels, small) within a second.
#[test]
fn fuzz_plot_csvs() {
    let s =
        squat_core::scenario::Scenario::builtin("warehouse", &["sim.duration=0.1".into()]).unwrap();
    let mut sim = squat_core::sim::Simulation::new(&s).unwrap();
    sim.run_to_end();
    let mut buf = Vec::new();
    squat_core::sim::write_csv_rows(&mut buf, sim.telemetry(), &[]).unwrap();
    let text: &'static str = String::from_utf8(buf).unwrap().leak();
    assert!(parse_run(text, "t.csv", "t".into()).is_ok());
    let size = FigureSize::pixels(240, 180);
    let total = fuzz("plot CSVs", b"squatplt", 600, 2000, mutated(text), |t| {
        match parse_run(&t, "t.csv", "t".into()) {
            Err(e) => {
                prop_assert!(e.starts_with("t.csv"), "{e}");
                if let Some(l) = named_line(&e, "t.csv") {
                    prop_assert!(l >= 1 && l <= t.lines().count() + 1, "{e}");
                }
            }
            Ok(run) => {
                PLOT_ACCEPTED.fetch_add(1, Relaxed);
                let n = run.t_s.len();
                prop_assert!(n >= 1);
                for c in [&run.error_m, &run.attitude_rad, &run.thrust_n]
                    .into_iter()
                    .chain(run.moment_nm.iter())
                {
                    prop_assert_eq!(c.len(), n);
                    prop_assert!(c.iter().all(|x| x.is_finite()));
                }
                prop_assert!(run.t_s.windows(2).all(|w| w[0] <= w[1]));
                let fig = TelemetryFigure {
                    runs: vec![run],
                    panels: vec![Panel::Error, Panel::Attitude, Panel::Moment, Panel::Thrust],
                };
                let t0 = Instant::now();
                render_rgb(&fig, &size).map_err(TestCaseError::fail)?;
                prop_assert!(
                    t0.elapsed() < Duration::from_secs(1),
                    "drawing took {:?}",
                    t0.elapsed()
                );
            }
        }
        Ok(())
    });
    let accepted = PLOT_ACCEPTED.load(Relaxed);
    eprintln!("{accepted} accepted");
    assert!(accepted * 10 >= total, "{accepted} of {total} accepted");
}

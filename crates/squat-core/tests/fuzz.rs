//! Fuzzing the scenario parser, its validation and `--set`: proptest generates scenario
//! documents (the built-ins, mutated: keys set to hostile values, lines dropped or repeated,
//! bytes inserted, the text cut short) and `--set` strings (known and made-up keys, hostile
//! values, control characters), and checks that loading never panics and that whatever is
//! accepted is sane: it round-trips through TOML, its flight is within the limits, it builds
//! or is refused with a message, and its first steps stay finite.
//!
//! In `cargo test` it runs a fixed, seeded set of cases. A long run:
//! `SQUAT_FUZZ_SECONDS=600 cargo test --release --test fuzz -- --nocapture` (each round of
//! cases gets its own seed; the total number of cases is printed). What long runs found is
//! kept in `tests/fuzz_corpus/` and replayed by [`corpus_replays`].

mod support;

use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use squat_core::limits;
use squat_core::scenario::{BUILTIN, Scenario};
use squat_core::sim::Simulation;

/// Values that have broken parsers and validators before.
const VALUES: &[&str] = &[
    "0",
    "-0.0",
    "-1",
    "1",
    "2",
    "1e-12",
    "1e-300",
    "1e12",
    "1e300",
    "-1e300",
    "nan",
    "inf",
    "-inf",
    "0.001",
    "0.5",
    "100000",
    "2000",
    "1000000000000",
    "18446744073709551615",
    "9223372036854775807",
    "-9223372036854775808",
    "\"pd\"",
    "\"sliding\"",
    "\"min_snap\"",
    "\"lemniscate\"",
    "\"hover\"",
    "\"quadrotor\"",
    "\"box\"",
    "\"x\"",
    "\"\"",
    "true",
    "false",
    "[]",
    "[1.0]",
    "[1.0, 2.0, 3.0]",
    "[1.0, 2.0, 3.0, 4.0]",
    "[0.0, 0.0, 0.0]",
    "[nan, 0.0, 0.0]",
    "[1e300, 0.0, 0.0]",
    "[-1e6, -1e6, -1e6]",
    "[1e6, 1e6, 1e6]",
    "[[1.0, 2.0, 3.0]]",
    "[[5.0, 5.0, 2.0], [5.0, 9.0, 2.5]]",
    "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
];

/// Every dotted leaf key of the built-ins, as `to_toml` writes them (defaults included).
fn known_keys() -> Vec<String> {
    let mut keys = Vec::new();
    for (name, _) in BUILTIN {
        let s = Scenario::builtin(name, &[]).unwrap_or_else(|e| panic!("{e}"));
        let v: toml::Value = toml::from_str(&s.to_toml().unwrap()).unwrap();
        squat_core::scenario::leaf_keys(&v, "", &mut keys);
    }
    keys.extend(
        [
            "planner",
            "world.random_forest",
            "obstacles.99.radius",
            "sim.wind.0",
            "mission.waypoints.0",
            "mission.waypoints.5",
            "a.b",
            "planner.model",
            "trajectory.durations",
        ]
        .map(String::from),
    );
    keys.sort();
    keys.dedup();
    keys
}

/// One mutation of a document.
#[derive(Clone, Debug)]
enum Op {
    /// Set a known key to one of [`VALUES`] (through the TOML tree).
    SetKey(usize, usize),
    /// Set a known key to a number.
    SetNumber(usize, f64),
    /// Drop line `n` (modulo the line count).
    DropLine(usize),
    /// Repeat line `n`.
    RepeatLine(usize),
    /// Insert bytes at a position (modulo the length).
    Insert(usize, Vec<u8>),
    /// Cut the text at a position.
    Truncate(usize),
}

/// A generated input: a built-in's text, mutations, and `--set` strings.
#[derive(Clone, Debug)]
struct Input {
    text: String,
    sets: Vec<String>,
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (any::<usize>(), 0..VALUES.len()).prop_map(|(k, v)| Op::SetKey(k, v)),
        2 => (any::<usize>(), any::<f64>()).prop_map(|(k, x)| Op::SetNumber(k, x)),
        1 => any::<usize>().prop_map(Op::DropLine),
        1 => any::<usize>().prop_map(Op::RepeatLine),
        1 => (any::<usize>(), prop::collection::vec(
            prop_oneof![Just(b'['), Just(b']'), Just(b'='), Just(b'"'), Just(b'\n'),
                        Just(b'.'), Just(b'#'), any::<u8>()], 1..6))
            .prop_map(|(p, b)| Op::Insert(p, b)),
        1 => any::<usize>().prop_map(Op::Truncate),
    ]
}

fn set_string(keys: &'static [String]) -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (0..keys.len(), 0..VALUES.len())
            .prop_map(move |(k, v)| format!("{}={}", keys[k], VALUES[v])),
        2 => (0..keys.len(), any::<f64>()).prop_map(move |(k, x)| format!("{}={x}", keys[k])),
        1 => "[a-z_.0-9]{0,12}=[ -~\n\t]{0,12}",
        1 => "[ -~\n]{0,20}",
    ]
}

fn set_in_tree(text: &str, key: &str, value: toml::Value) -> String {
    let Ok(mut table) = toml::from_str::<toml::Table>(text) else {
        return text.to_string();
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = &mut table;
    for p in &parts[..parts.len() - 1] {
        match node
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        {
            toml::Value::Table(t) => node = t,
            _ => return text.to_string(),
        }
    }
    node.insert(parts[parts.len() - 1].to_string(), value);
    toml::to_string(&table).unwrap_or_else(|_| text.to_string())
}

fn apply(text: &str, op: &Op, keys: &[String]) -> String {
    match op {
        Op::SetKey(k, v) => {
            let key = &keys[k % keys.len()];
            match toml::from_str::<toml::Table>(&format!("v = {}", VALUES[*v])) {
                Ok(mut t) => set_in_tree(text, key, t.remove("v").unwrap()),
                Err(_) => text.to_string(),
            }
        }
        Op::SetNumber(k, x) => set_in_tree(text, &keys[k % keys.len()], toml::Value::Float(*x)),
        Op::DropLine(n) | Op::RepeatLine(n) => {
            let mut lines: Vec<&str> = text.lines().collect();
            if lines.is_empty() {
                return text.to_string();
            }
            let i = n % lines.len();
            if matches!(op, Op::DropLine(_)) {
                lines.remove(i);
            } else {
                lines.insert(i, lines[i]);
            }
            lines.join("\n")
        }
        Op::Insert(p, bytes) => {
            let mut b = text.as_bytes().to_vec();
            let at = p % (b.len() + 1);
            b.splice(at..at, bytes.iter().copied());
            String::from_utf8_lossy(&b).into_owned()
        }
        Op::Truncate(p) => {
            let b = text.as_bytes();
            String::from_utf8_lossy(&b[..p % (b.len() + 1)]).into_owned()
        }
    }
}

fn input(keys: &'static [String]) -> impl Strategy<Value = Input> {
    (
        0..BUILTIN.len(),
        prop::collection::vec(op(), 0..5),
        prop::collection::vec(set_string(keys), 0..4),
    )
        .prop_map(move |(b, ops, sets)| {
            let mut text = BUILTIN[b].1.to_string();
            for o in &ops {
                text = apply(&text, o, keys);
            }
            Input { text, sets }
        })
}

/// Load, and check what is accepted. Panics (caught by proptest) and failed checks are
/// findings.
fn check(input: &Input) -> Result<(), TestCaseError> {
    let loaded = Scenario::from_toml(&input.text, "fuzz.toml", &input.sets);
    let s = match loaded {
        Err(e) => {
            let m = e.to_string();
            prop_assert!(!e.message.is_empty(), "empty message: {m}");
            if let Some(l) = e.line {
                prop_assert!(l <= input.text.lines().count().max(1) + 1, "line {l}: {m}");
                prop_assert!(e.column.is_some(), "a line without a column: {m}");
            }
            return Ok(());
        }
        Ok(s) => s,
    };
    // Accepted: within every limit, and the same scenario once saved and read back.
    prop_assert!(s.flight_steps() <= limits::CONTROLLER_STEPS.max as f64);
    let saved = s
        .to_toml()
        .map_err(|e| TestCaseError::fail(format!("to_toml: {e}")))?;
    let back = Scenario::from_toml(&saved, "fuzz.toml", &[])
        .map_err(|e| TestCaseError::fail(format!("saved scenario refused: {e}\n{saved}")))?;
    prop_assert_eq!(&back, &s);
    // Building may refuse (a trajectory that cannot be solved), but never panics.
    let Ok(mut sim) = Simulation::new(&s) else {
        return Ok(());
    };
    prop_assert!(
        (sim.duration_hint() - s.flight_duration().seconds).abs()
            <= 1e-9 * sim.duration_hint().max(1.0)
    );
    if s.planner.is_none() {
        for _ in 0..50 {
            sim.step();
        }
        prop_assert!(sim.state().is_finite());
        let sum = sim.summary(0.0);
        let json = serde_json::to_value(&sum).unwrap();
        for (k, v) in json.as_object().unwrap() {
            prop_assert!(
                !v.is_null()
                    || k.ends_with("_s")
                    || k == "planner_stop_reason"
                    || k == "average_speed_mps",
                "summary {k} is null"
            );
        }
    }
    Ok(())
}

fn runner(round: u64, cases: u32) -> TestRunner {
    let mut seed = [0u8; 32];
    seed[..8].copy_from_slice(&round.to_le_bytes());
    seed[8..16].copy_from_slice(b"squatfuz");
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

#[test]
fn fuzz_scenarios_and_sets() {
    let keys: &'static [String] = Box::leak(known_keys().into_boxed_slice());
    let budget = std::env::var("SQUAT_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .map(Duration::from_secs);
    let first_round: u64 = std::env::var("SQUAT_FUZZ_ROUND")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let cases = if budget.is_some() { 2000 } else { 1000 };
    let t0 = Instant::now();
    let mut total = 0u64;
    let slowest = std::cell::RefCell::new((Duration::ZERO, None::<Input>));
    for round in first_round.. {
        let mut r = runner(round, cases);
        let result = r.run(&input(keys), |i| {
            let t = Instant::now();
            let out = check(&i);
            let dt = t.elapsed();
            let mut sl = slowest.borrow_mut();
            if dt > sl.0 {
                *sl = (dt, Some(i));
            }
            out
        });
        if let Err(e) = result {
            panic!("round {round}: {e}");
        }
        total += u64::from(cases);
        if budget.is_none_or(|b| t0.elapsed() >= b) {
            break;
        }
    }
    let (dt, case) = slowest.into_inner();
    eprintln!(
        "fuzz: {total} cases in {:.1} s; slowest case {:.1} ms: {:?}",
        t0.elapsed().as_secs_f64(),
        dt.as_secs_f64() * 1e3,
        case.as_ref().map(|i| &i.sets)
    );
    if let Some(c) = case
        && budget.is_some()
    {
        eprintln!("slowest case's text:\n{}", c.text);
    }
}

/// Replays `tests/fuzz_corpus/*.toml`: each file is a scenario whose leading comments give
/// the `--set` strings (`# set: KEY=VALUE`, repeatable) and what must happen
/// (`# expect: ok` or `# expect: error CONTAINS`).
#[test]
fn corpus_replays() {
    let mut n = 0;
    let mut paths: Vec<_> = std::fs::read_dir(support::krate("tests/fuzz_corpus"))
        .expect("tests/fuzz_corpus")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    for path in paths {
        let text = std::fs::read_to_string(&path).unwrap();
        let sets: Vec<String> = text
            .lines()
            .filter_map(|l| l.strip_prefix("# set: ").map(str::to_string))
            .collect();
        let expect = text
            .lines()
            .find_map(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{}: no `# expect:` line", path.display()));
        let input = Input {
            text: text.clone(),
            sets: sets.clone(),
        };
        check(&input).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let got = Scenario::from_toml(&text, "corpus.toml", &sets);
        match (expect.strip_prefix("error "), got) {
            (None, Ok(_)) => assert_eq!(expect, "ok", "{}", path.display()),
            (Some(want), Err(e)) => {
                assert!(e.to_string().contains(want), "{}: {e}", path.display())
            }
            (None, Err(e)) => panic!("{}: expected ok, got {e}", path.display()),
            (Some(want), Ok(_)) => panic!("{}: expected an error with {want}", path.display()),
        }
        n += 1;
    }
    assert!(n >= 5, "only {n} corpus files");
}

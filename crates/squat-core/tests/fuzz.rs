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
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Scenarios accepted, built, planner flights seen and stepped: a validator that refused
/// everything, or a harness that never reached a planner, would pass without these.
static ACCEPTED: AtomicU64 = AtomicU64::new(0);
static BUILT: AtomicU64 = AtomicU64::new(0);
static PLANNER_SEEN: AtomicU64 = AtomicU64::new(0);
static PLANNER_FLOWN: AtomicU64 = AtomicU64::new(0);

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

/// One mutation of a document with `nkeys` known keys, set to one of `nvalues` values
/// (a scenario's [`VALUES`]; a storyboard's, then [`STORY_VALUES`]) or to a number.
fn op(nkeys: usize, nvalues: usize) -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (0..nkeys, 0..nvalues).prop_map(|(k, v)| Op::SetKey(k, v)),
        2 => (0..nkeys, any::<f64>()).prop_map(|(k, x)| Op::SetNumber(k, x)),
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

/// Set dotted `key` (array elements by index: `act.0.duration`) in TOML `text`; the text
/// unchanged when it does not parse or the path runs into a value.
fn set_in_tree(text: &str, key: &str, value: toml::Value) -> String {
    let Ok(table) = toml::from_str::<toml::Table>(text) else {
        return text.to_string();
    };
    let mut root = toml::Value::Table(table);
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = &mut root;
    for p in &parts[..parts.len() - 1] {
        node = match node {
            toml::Value::Table(t) => t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            toml::Value::Array(a) => match p.parse::<usize>().ok().and_then(|i| a.get_mut(i)) {
                Some(v) => v,
                None => return text.to_string(),
            },
            _ => return text.to_string(),
        };
    }
    let last = parts[parts.len() - 1];
    match node {
        toml::Value::Table(t) => {
            t.insert(last.to_string(), value);
        }
        toml::Value::Array(a) => match last.parse::<usize>().ok().and_then(|i| a.get_mut(i)) {
            Some(v) => *v = value,
            None => return text.to_string(),
        },
        _ => return text.to_string(),
    }
    toml::to_string(&root).unwrap_or_else(|_| text.to_string())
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
        prop::collection::vec(op(keys.len(), VALUES.len()), 0..5),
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
    ACCEPTED.fetch_add(1, Relaxed);
    // Building may refuse (a trajectory that cannot be solved), but never panics.
    let Ok(mut sim) = Simulation::new(&s) else {
        return Ok(());
    };
    BUILT.fetch_add(1, Relaxed);
    prop_assert!(
        (sim.duration_hint() - s.flight_duration().seconds).abs()
            <= 1e-9 * sim.duration_hint().max(1.0)
    );
    // Planner flights are stepped too (every fourth: a plan costs milliseconds), far enough
    // for the first plan and one replan.
    let planned = s.planner.is_some();
    if planned && !PLANNER_SEEN.fetch_add(1, Relaxed).is_multiple_of(4) {
        return Ok(());
    }
    let steps = if planned {
        (0.06 / sim.period()).ceil() as usize
    } else {
        50
    };
    for _ in 0..steps {
        sim.step();
    }
    prop_assert!(
        sim.state().is_finite(),
        "state not finite after {steps} steps"
    );
    if planned {
        PLANNER_FLOWN.fetch_add(1, Relaxed);
        return Ok(());
    }
    {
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

/// A long run's time budget, `SQUAT_FUZZ_SECONDS` (none: one round of cases).
fn budget() -> Option<Duration> {
    std::env::var("SQUAT_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .map(Duration::from_secs)
}

/// Rounds of `cases` cases, from round `first` on, each with its own seed (the round
/// `^ salt`), run by `run` until `budget` is spent (one round without one). Panics with
/// the round of a finding; returns how many cases ran.
fn rounds<E: std::fmt::Display>(
    first: u64,
    salt: u64,
    cases: u32,
    budget: Option<Duration>,
    mut run: impl FnMut(&mut TestRunner) -> Result<(), E>,
) -> u64 {
    let t0 = Instant::now();
    let mut total = 0u64;
    for round in first.. {
        if let Err(e) = run(&mut runner(round ^ salt, cases)) {
            panic!("round {round}: {e}");
        }
        total += u64::from(cases);
        if budget.is_none_or(|b| t0.elapsed() >= b) {
            break;
        }
    }
    total
}

#[test]
fn fuzz_scenarios_and_sets() {
    let keys: &'static [String] = Box::leak(known_keys().into_boxed_slice());
    let budget = budget();
    let first_round: u64 = std::env::var("SQUAT_FUZZ_ROUND")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let cases = if budget.is_some() { 2000 } else { 1000 };
    let t0 = Instant::now();
    let slowest = std::cell::RefCell::new((Duration::ZERO, None::<Input>));
    let total = rounds(first_round, 0, cases, budget, |r| {
        r.run(&input(keys), |i| {
            let t = Instant::now();
            let out = check(&i);
            let dt = t.elapsed();
            let mut sl = slowest.borrow_mut();
            if dt > sl.0 {
                *sl = (dt, Some(i));
            }
            out
        })
    });
    let (dt, case) = slowest.into_inner();
    let (accepted, built, flown) = (
        ACCEPTED.load(Relaxed),
        BUILT.load(Relaxed),
        PLANNER_FLOWN.load(Relaxed),
    );
    eprintln!(
        "fuzz: {total} cases in {:.1} s ({accepted} accepted, {built} built, {flown} planner flights stepped); slowest case {:.1} ms: {:?}",
        t0.elapsed().as_secs_f64(),
        dt.as_secs_f64() * 1e3,
        case.as_ref().map(|i| &i.sets)
    );
    // About 7 % of the mutated scenarios are accepted, nearly all build, and 1 % are
    // planner flights stepped: a loader that refused everything fails here.
    assert!(
        accepted * 40 >= total && built * 2 >= accepted && flown * 300 >= total,
        "{accepted} accepted, {built} built, {flown} planner flights of {total} cases"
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

/// Values for storyboard keys, beside [`VALUES`]: what an act or an event takes.
const STORY_VALUES: &[&str] = &[
    "600",
    "1e9",
    "0.02",
    "\"warehouse\"",
    "\"forest\"",
    "\"/dev/zero\"",
    "\"../scenarios/warehouse.toml\"",
    "\"follow\"",
    "\"orbit\"",
    "[\"sim.duration=600\"]",
    "[\"sim.controller_rate_hz=32000\"]",
    "[\"controller.kp=nan\"]",
    "[\"nope=1\"]",
    "\"gentle\"",
    "\"nope\"",
];

/// Every dotted leaf key of the shipped storyboards (acts and events by index), and a few
/// made up.
fn storyboard_keys(texts: &[String]) -> Vec<String> {
    let mut keys = Vec::new();
    for t in texts {
        let v: toml::Value = toml::from_str(t).unwrap();
        squat_core::scenario::leaf_keys(&v, "", &mut keys);
    }
    keys.extend(
        [
            "act.0.preset",
            "act.0.set",
            "act.0.compare_set",
            "act.0.wait",
            "act.0.event.0.set",
            "act.0.event.0.preset",
            "act.0.event.0.wind",
            "act.0.event.0.model_error",
            "act.1.duration",
            "act.9.duration",
            "set",
            "slow_motion",
            "act.0.event.0.slow_motion",
        ]
        .map(String::from),
    );
    keys.sort();
    keys.dedup();
    keys
}

/// A storyboard op: `SetKey` indexes [`VALUES`] then [`STORY_VALUES`].
fn apply_story(text: &str, op: &Op, keys: &[String]) -> String {
    match op {
        Op::SetKey(k, v) => {
            let value = VALUES
                .get(*v)
                .copied()
                .unwrap_or_else(|| STORY_VALUES[*v - VALUES.len()]);
            match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) => set_in_tree(text, &keys[*k], t.remove("v").unwrap()),
                Err(_) => text.to_string(),
            }
        }
        other => apply(text, other, keys),
    }
}

static STORY_ACCEPTED: AtomicU64 = AtomicU64::new(0);
static STORY_STEPPED: AtomicU64 = AtomicU64::new(0);

/// Parse a storyboard; refused: a message that names a key or a line; accepted: every act
/// within the recorded-step limit, its first act's flight built and stepped, its director
/// run over the act.
fn check_storyboard(text: &str, dir: &std::path::Path) -> Result<(), TestCaseError> {
    use squat_core::flight::FlightRun;
    use squat_core::flight::storyboard::{Director, Storyboard};
    let board = match Storyboard::from_toml(text, "fuzz.toml", Some(dir)) {
        Err(e) => {
            let m = e.to_string();
            prop_assert!(!e.message.is_empty(), "empty message: {m}");
            prop_assert!(
                e.key.is_some() || e.line.is_some(),
                "an error that names neither a key nor a line: {m}"
            );
            if let Some(l) = e.line {
                prop_assert!(l <= text.lines().count().max(1) + 1, "line {l}: {m}");
            }
            return Ok(());
        }
        Ok(b) => b,
    };
    STORY_ACCEPTED.fetch_add(1, Relaxed);
    prop_assert!(!board.acts.is_empty());
    for act in &board.acts {
        prop_assert!(act.duration_s.is_finite() && act.duration_s > 0.0);
        for s in std::iter::once(&act.flight.scenario).chain(act.compare.as_ref()) {
            prop_assert!(
                act.duration_s * s.sim.controller_rate_hz <= limits::RECORDED_STEPS.max as f64,
                "act `{}`: {} s at {} Hz past the recorded-step limit",
                act.title,
                act.duration_s,
                s.sim.controller_rate_hz
            );
        }
        let mut d = Director::new(act);
        let mut n = 0;
        while !d.at_end() && n < 200_000 {
            d.advance(1.0);
            n += 1;
        }
        prop_assert!(d.at_end(), "the director never reaches the act's end");
    }
    let act = &board.acts[0];
    if let Ok(mut run) = FlightRun::new(act.flight.clone()) {
        run.run_until(0.05f64.min(act.duration_s));
        prop_assert!(run.sim().state().is_finite());
        STORY_STEPPED.fetch_add(1, Relaxed);
    }
    Ok(())
}

/// Storyboards (the shipped ones, mutated: keys of acts and events set to hostile values,
/// lines dropped or repeated, bytes inserted, the text cut short): loading never panics,
/// every refusal names a key or a line, every accepted act is within the limits and plays.
/// `SQUAT_FUZZ_SECONDS` runs it for that long, as [`fuzz_scenarios_and_sets`].
#[test]
fn fuzz_storyboards() {
    let dir = support::repo("storyboards");
    let mut texts: Vec<String> = ["feedforward.toml", "seed001_gains.toml"]
        .iter()
        .map(|f| std::fs::read_to_string(dir.join(f)).unwrap())
        .collect();
    texts.push(
        "title = \"t\"\nscenario = \"warehouse\"\n\n[[act]]\ntitle = \"a\"\nduration = 1.0\nset = [\"controller.kp=60\"]\n\n[[act.event]]\nt = 0.5\nset = \"controller.kd=12\"\n"
            .into(),
    );
    let texts: &'static [String] = Box::leak(texts.into_boxed_slice());
    let keys: &'static [String] = Box::leak(storyboard_keys(texts).into_boxed_slice());
    let cases = 1000;
    let strategy = (
        0..texts.len(),
        prop::collection::vec(op(keys.len(), VALUES.len() + STORY_VALUES.len()), 0..5),
    )
        .prop_map(move |(b, ops)| {
            let mut text = texts[b].clone();
            for o in &ops {
                text = apply_story(&text, o, keys);
            }
            text
        });
    let t0 = Instant::now();
    let total = rounds(0, 0x5707_B0A2D, cases, budget(), |r| {
        r.run(&strategy, |text| check_storyboard(&text, &dir))
    });
    let (accepted, stepped) = (STORY_ACCEPTED.load(Relaxed), STORY_STEPPED.load(Relaxed));
    eprintln!(
        "fuzz storyboards: {total} cases in {:.1} s ({accepted} accepted, {stepped} stepped)",
        t0.elapsed().as_secs_f64()
    );
    // About a fifth of the mutated storyboards are accepted and all of those fly.
    assert!(
        accepted * 20 >= total && stepped * 2 >= accepted,
        "{accepted} accepted, {stepped} stepped of {total}"
    );
}

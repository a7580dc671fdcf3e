//! Batches of flights: one scenario, grids and Monte Carlo samples, flown in parallel
//! (rayon across flights, each flight single-threaded and summary-only).
//!
//! Flight `i` of a study is grid point `i / samples`, Monte Carlo sample `i % samples`; the
//! grid points run through the grids with the last one fastest. Its scenario is the base
//! scenario (file, `--preset`, `--set`) plus one `--set KEY=VALUE` per grid and per `--vary`,
//! built by [`Scenario::from_toml`] as `squat run` builds it, so every row is the flight
//! `squat run … --set …` flies with those values. Sample `s` draws from the generator
//! [`sample_rng`]`(seed, s)`, so the rows depend on nothing but the flags: not on threads,
//! not on shards, not on timing.

mod known;
mod stats;

pub use known::*;
pub use stats::*;

use std::ops::Range;
use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;
use serde::de::{Deserialize, Deserializer, MapAccess, Visitor};

use super::limits::{MAX_FLIGHTS, MAX_GRIDS, MAX_SAMPLES, MAX_VARY};
use super::spec::{Grid, GridValue, MAX_EXACT_INTEGER, Sampled, Spacing, Vary, sample_rng};
use squat_core::scenario::{Scenario, ScenarioError, overrides_with_preset};
use squat_core::sim::{Simulation, Summary};

/// Summary fields that are measurements of this machine, not results of the flight; left
/// out of the CSV unless asked for, so that the same flags give the same file bit for bit.
pub const TIMING_FIELDS: &[&str] = &[
    "wall_time_s",
    "real_time_factor",
    "late_solves",
    "solve_ms_median",
    "solve_ms_p90",
    "solve_ms_p99",
    "solve_ms_max",
];

/// The scenario a study varies: read once, rebuilt per flight with extra overrides.
#[derive(Clone, Debug)]
pub struct StudyScenario {
    origin: String,
    text: String,
    base_sets: Vec<String>,
    /// The scenario with `--preset` and `--set` applied.
    pub base: Scenario,
    tree: toml::Table,
}

/// What a key holds in the base scenario (for checking grid and sample values early).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyKind {
    /// A whole number (`world.random_forest.seed`, `…count`).
    Integer,
    /// Anything else, or a key the base scenario leaves out.
    Other,
}

impl StudyScenario {
    /// Load `path` (a file or a built-in name) with a preset and `--set` overrides, as
    /// `squat run` does. The error is the one `squat run` prints.
    pub fn load(path: &Path, preset: Option<&str>, sets: &[String]) -> Result<Self, String> {
        let base_sets = overrides_with_preset(preset, sets)?;
        let (origin, text) = Scenario::read_source(path).map_err(|e| e.to_string())?;
        Self::from_text(origin, text, base_sets).map_err(|e| e.to_string())
    }

    /// From TOML text named `origin`, with base overrides.
    pub fn from_text(
        origin: String,
        text: String,
        base_sets: Vec<String>,
    ) -> Result<Self, ScenarioError> {
        let base = Scenario::from_toml(&text, &origin, &base_sets)?;
        let tree = toml::Table::try_from(&base).unwrap_or_default();
        Ok(Self {
            origin,
            text,
            base_sets,
            base,
            tree,
        })
    }

    /// From an already built scenario (the GUI's current one): its TOML is the text.
    pub fn from_scenario(scenario: &Scenario) -> Result<Self, String> {
        let text = scenario.to_toml().map_err(|e| e.to_string())?;
        Self::from_text(scenario.origin.clone(), text, Vec::new()).map_err(|e| e.to_string())
    }

    /// The base scenario with `extra` overrides applied after the base ones.
    pub fn build(&self, extra: &[String]) -> Result<Scenario, ScenarioError> {
        if extra.is_empty() {
            return Ok(self.base.clone());
        }
        let mut sets = self.base_sets.clone();
        sets.extend_from_slice(extra);
        Scenario::from_toml(&self.text, &self.origin, &sets)
    }

    /// The base overrides (preset, then `--set`).
    pub fn base_sets(&self) -> &[String] {
        &self.base_sets
    }

    /// The value at dotted `key` in the base scenario (defaults included), if any.
    fn lookup(&self, key: &str) -> Option<&toml::Value> {
        let mut parts = key.split('.');
        let mut node = self.tree.get(parts.next()?)?;
        for part in parts {
            node = match node {
                toml::Value::Table(t) => t.get(part)?,
                toml::Value::Array(a) => a.get(part.parse::<usize>().ok()?)?,
                _ => return None,
            };
        }
        Some(node)
    }

    /// What `key` holds in the base scenario.
    pub fn key_kind(&self, key: &str) -> KeyKind {
        match self.lookup(key) {
            Some(toml::Value::Integer(_)) => KeyKind::Integer,
            _ => KeyKind::Other,
        }
    }

    /// The value `key` has in the base scenario, as a number, if it is one.
    pub fn number_at(&self, key: &str) -> Option<f64> {
        match self.lookup(key)? {
            toml::Value::Integer(i) => Some(*i as f64),
            toml::Value::Float(f) => Some(*f),
            _ => None,
        }
    }
}

/// The flights of a study: grids × samples (not a flight's plan, which is `planning`'s).
#[derive(Clone, Debug, Default)]
pub struct StudyPlan {
    /// `--grid`s, outermost first.
    pub grids: Vec<Grid>,
    /// `--vary`s, drawn in this order.
    pub varies: Vec<Vary>,
    /// Monte Carlo samples per grid point (≥ 1).
    pub samples: usize,
    /// Study seed.
    pub seed: u64,
}

/// A flight's overrides and what was drawn for it.
#[derive(Clone, Debug)]
pub struct FlightSpec {
    /// Flight index in the study.
    pub flight: usize,
    /// Grid point index.
    pub point: usize,
    /// Monte Carlo sample index.
    pub sample: usize,
    /// `KEY=VALUE` overrides: grids, then samples.
    pub sets: Vec<String>,
    /// Drawn values, one per `--vary`.
    pub sampled: Vec<Sampled>,
}

impl StudyPlan {
    /// Grid points (1 without grids).
    pub fn points(&self) -> usize {
        self.grids.iter().map(|g| g.values.len()).product()
    }

    /// Flights in the whole study.
    pub fn flights(&self) -> usize {
        self.points() * self.samples.max(1)
    }

    /// Index into each grid of grid point `point` (last grid fastest).
    pub fn grid_index(&self, point: usize) -> Vec<usize> {
        let mut idx = vec![0; self.grids.len()];
        let mut rest = point;
        for (i, g) in self.grids.iter().enumerate().rev() {
            idx[i] = rest % g.values.len();
            rest /= g.values.len();
        }
        idx
    }

    /// The grid values of point `point`.
    pub fn point_values(&self, point: usize) -> Vec<&GridValue> {
        self.grid_index(point)
            .iter()
            .zip(&self.grids)
            .map(|(&i, g)| &g.values[i])
            .collect()
    }

    /// The overrides and draws of flight `flight`.
    pub fn flight(&self, flight: usize) -> FlightSpec {
        let samples = self.samples.max(1);
        let (point, sample) = (flight / samples, flight % samples);
        let mut sets: Vec<String> = self
            .point_values(point)
            .iter()
            .zip(&self.grids)
            .map(|(v, g)| format!("{}={}", g.key, v.text))
            .collect();
        let mut rng = sample_rng(self.seed, sample as u64);
        let sampled: Vec<Sampled> = self.varies.iter().map(|v| v.sample(&mut rng)).collect();
        sets.extend(
            self.varies
                .iter()
                .zip(&sampled)
                .map(|(v, s)| format!("{}={}", v.key, s.text)),
        );
        FlightSpec {
            flight,
            point,
            sample,
            sets,
            sampled,
        }
    }

    /// Check the plan against the scenario before any flight: sizes within the limits, no
    /// key given twice, every grid value and every distribution's central value accepted by
    /// the scenario, no continuous distribution on an integer key. The error names the flag.
    pub fn check(&self, study: &StudyScenario) -> Result<(), String> {
        if self.grids.len() > MAX_GRIDS {
            return Err(format!(
                "--grid: {} grids; at most {MAX_GRIDS} are allowed",
                self.grids.len()
            ));
        }
        if self.varies.len() > MAX_VARY {
            return Err(format!(
                "--vary: {} parameters; at most {MAX_VARY} are allowed",
                self.varies.len()
            ));
        }
        if !(1..=MAX_SAMPLES).contains(&self.samples) {
            return Err(format!(
                "--samples {}: must lie in 1–{MAX_SAMPLES}",
                self.samples
            ));
        }
        let points = self
            .grids
            .iter()
            .try_fold(1usize, |acc, g| acc.checked_mul(g.values.len()));
        let flights = points.and_then(|p| p.checked_mul(self.samples));
        match flights {
            Some(f) if f <= MAX_FLIGHTS => {}
            _ => {
                let sizes: Vec<String> = self
                    .grids
                    .iter()
                    .map(|g| g.values.len().to_string())
                    .collect();
                return Err(format!(
                    "--grid/--samples: {} × {} samples is more than {MAX_FLIGHTS} flights",
                    if sizes.is_empty() {
                        "1".to_string()
                    } else {
                        sizes.join(" × ")
                    },
                    self.samples
                ));
            }
        }
        let mut keys: Vec<&str> = Vec::new();
        for key in self
            .grids
            .iter()
            .map(|g| g.key.as_str())
            .chain(self.varies.iter().map(|v| v.key.as_str()))
        {
            if keys.contains(&key) {
                return Err(format!("`{key}` is given to --grid/--vary twice"));
            }
            keys.push(key);
        }
        for g in &self.grids {
            let integer = study.key_kind(&g.key) == KeyKind::Integer;
            for v in &g.values {
                if integer && v.num.is_some_and(|x| x.fract() != 0.0) {
                    return Err(format!(
                        "--grid {}: `{}` holds whole numbers, and {} is not one",
                        g.key, g.key, v.text
                    ));
                }
                // A range's points past 2^53 are rounded floats, not the integers asked
                // for; a list keeps them exact.
                if integer
                    && g.spacing != Spacing::List
                    && v.num.is_some_and(|x| x.abs() > MAX_EXACT_INTEGER)
                {
                    return Err(format!(
                        "--grid {}: {} is past 2^53, where a range's points are not exact integers; list the values `[a, b, …]`",
                        g.key, v.text
                    ));
                }
                study
                    .build(&[format!("{}={}", g.key, v.text)])
                    .map_err(|e| format!("--grid {}={}: {e}", g.key, v.text))?;
            }
        }
        for v in &self.varies {
            if v.is_continuous() && study.key_kind(&v.key) == KeyKind::Integer {
                return Err(format!(
                    "--vary {}: `{}` holds whole numbers; draw it with choice(…)",
                    v.key, v.key
                ));
            }
            for text in v.central_values() {
                study
                    .build(&[format!("{}={text}", v.key)])
                    .map_err(|e| format!("--vary {}: {e}", v.key))?;
            }
        }
        Ok(())
    }

    /// Names of the plan's own CSV columns: indices, grid keys, sampled columns.
    pub fn columns(&self) -> Vec<String> {
        let mut c = vec!["flight".into(), "grid_point".into(), "sample".into()];
        c.extend(self.grids.iter().map(|g| g.key.clone()));
        c.extend(self.varies.iter().flat_map(Vary::columns));
        c
    }

    /// The flights of shard `k` (1-based) of `n`: a contiguous slice, so the shards' rows
    /// in order are the whole study's rows.
    pub fn shard(&self, k: usize, n: usize) -> Range<usize> {
        let total = self.flights();
        (total * (k - 1) / n)..(total * k / n)
    }
}

impl Vary {
    /// Values that must be accepted for the distribution to make sense: the mid-point, the
    /// mean, or every choice.
    pub fn central_values(&self) -> Vec<String> {
        use super::spec::{Distribution, format_number};
        let vec_text = |v: Vec<f64>| {
            if self.vector {
                let parts: Vec<String> = v.iter().map(|x| format_number(*x)).collect();
                format!("[{}]", parts.join(", "))
            } else {
                format_number(v[0])
            }
        };
        match &self.dist {
            Distribution::Uniform { lo, hi } => vec![vec_text(
                lo.iter().zip(hi).map(|(l, h)| 0.5 * (l + h)).collect(),
            )],
            Distribution::Normal { mean, .. } => vec![vec_text(mean.clone())],
            Distribution::Choice(values) => values.iter().map(|v| v.text.clone()).collect(),
        }
    }
}

/// One flown (or refused) flight.
#[derive(Clone, Debug)]
pub struct FlightRecord {
    /// Its overrides and draws.
    pub spec: FlightSpec,
    /// The summary, or why the flight could not be built (a sampled value the scenario
    /// refuses, a planner that cannot start).
    pub result: Result<Summary, String>,
}

impl FlightRecord {
    /// Reached the goal, no collision, not diverged.
    pub fn success(&self) -> bool {
        self.result
            .as_ref()
            .is_ok_and(|s| s.reached_goal && !s.collided && !s.diverged)
    }
}

/// Build and fly one flight, summary-only. `None` when `cancel` turned true before it
/// finished (the flight is then not counted).
pub fn fly(
    study: &StudyScenario,
    sets: &[String],
    cancel: &(dyn Fn() -> bool + Sync),
) -> Option<Result<Summary, String>> {
    if cancel() {
        return None;
    }
    let scenario = match study.build(sets) {
        Ok(s) => s,
        Err(e) => return Some(Err(e.to_string())),
    };
    let mut sim = match Simulation::new(&scenario) {
        Ok(s) => s,
        Err(e) => return Some(Err(e.to_string())),
    };
    // Only the summary is kept: no telemetry, and no clearance queries that cannot matter.
    sim.set_summary_only(true);
    let t0 = std::time::Instant::now();
    // Check for cancellation every simulated second.
    while !sim.is_finished() {
        if cancel() {
            return None;
        }
        sim.run_until(sim.time() + 1.0);
    }
    Some(Ok(sim.summary(t0.elapsed().as_secs_f64())))
}

/// Fly the flights `range` of `plan` in parallel (rayon), calling `done` after each.
/// Flights not started or not finished when `cancel` turns true are left out; the rest come
/// back in flight order.
pub fn run_flights(
    study: &StudyScenario,
    plan: &StudyPlan,
    range: Range<usize>,
    cancel: &(dyn Fn() -> bool + Sync),
    done: &(dyn Fn(&FlightRecord) + Sync),
) -> Vec<FlightRecord> {
    range
        .into_par_iter()
        .with_max_len(1)
        .filter_map(|i| {
            let spec = plan.flight(i);
            let result = fly(study, &spec.sets, cancel)?;
            let rec = FlightRecord { spec, result };
            done(&rec);
            Some(rec)
        })
        .collect()
}

/// A summary's fields in their declared order (the JSON `squat run --summary-json` writes).
pub fn summary_fields(s: &Summary) -> Vec<(String, serde_json::Value)> {
    struct Ordered(Vec<(String, serde_json::Value)>);
    impl<'de> Deserialize<'de> for Ordered {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct V;
            impl<'de> Visitor<'de> for V {
                type Value = Ordered;
                fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                    f.write_str("a summary object")
                }
                fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Ordered, A::Error> {
                    let mut v = Vec::new();
                    while let Some(e) = m.next_entry()? {
                        v.push(e);
                    }
                    Ok(Ordered(v))
                }
            }
            d.deserialize_map(V)
        }
    }
    serde_json::to_string(s)
        .ok()
        .and_then(|t| serde_json::from_str::<Ordered>(&t).ok())
        .map_or_else(Vec::new, |o| o.0)
}

/// A numeric summary field by name (`true`/`false` as 1/0).
pub fn summary_number(s: &Summary, name: &str) -> Option<f64> {
    summary_fields(s)
        .into_iter()
        .find(|(k, _)| k == name)
        .and_then(|(_, v)| v.as_f64().or_else(|| v.as_bool().map(f64::from)))
}

/// The summary columns of a study's CSV: every field of the base scenario's summary, less
/// [`TIMING_FIELDS`] unless `timings`.
pub fn summary_columns(study: &StudyScenario, timings: bool) -> Result<Vec<String>, String> {
    let sim = Simulation::new(&study.base).map_err(|e| e.to_string())?;
    Ok(summary_fields(&sim.summary(0.0))
        .into_iter()
        .map(|(k, _)| k)
        .filter(|k| timings || !TIMING_FIELDS.contains(&k.as_str()))
        .collect())
}

/// A CSV cell (quoted when it holds a comma, a quote or a line break).
pub fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn json_cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => csv_cell(s),
        other => csv_cell(&other.to_string()),
    }
}

/// Write the CSV (header, then one row per record) to `w`.
pub fn write_csv(
    w: &mut dyn std::io::Write,
    plan: &StudyPlan,
    summary_columns: &[String],
    records: &[FlightRecord],
) -> std::io::Result<()> {
    let mut header = plan.columns();
    header.extend(summary_columns.iter().cloned());
    header.push("error".into());
    let header: Vec<String> = header.iter().map(|h| csv_cell(h)).collect();
    writeln!(w, "{}", header.join(","))?;
    for r in records {
        let s = &r.spec;
        let mut row = vec![
            s.flight.to_string(),
            s.point.to_string(),
            s.sample.to_string(),
        ];
        row.extend(plan.point_values(s.point).iter().map(|v| csv_cell(&v.text)));
        for sampled in &s.sampled {
            if sampled.components.is_empty() {
                row.push(csv_cell(&sampled.text));
            } else {
                row.extend(sampled.components.iter().map(|x| format!("{x:?}")));
            }
        }
        match &r.result {
            Ok(summary) => {
                let fields = summary_fields(summary);
                for c in summary_columns {
                    row.push(
                        fields
                            .iter()
                            .find(|(k, _)| k == c)
                            .map_or_else(String::new, |(_, v)| json_cell(v)),
                    );
                }
                row.push(String::new());
            }
            Err(e) => {
                row.extend(summary_columns.iter().map(|_| String::new()));
                row.push(csv_cell(e));
            }
        }
        writeln!(w, "{}", row.join(","))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;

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

use std::ops::Range;
use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;
use serde::de::{Deserialize, Deserializer, MapAccess, Visitor};

use super::limits::{MAX_FLIGHTS, MAX_GRIDS, MAX_SAMPLES, MAX_VARY};
use super::spec::{Grid, GridValue, Sampled, Vary, sample_rng};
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

/// Order statistics of the metric over one grid point's flights.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MetricStats {
    /// Mean over the flights whose metric is finite.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// 10th percentile.
    pub p10: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Worst flight (largest; smallest for metrics where more is better).
    pub worst: f64,
    /// Best flight.
    pub best: f64,
}

/// One grid point's figures.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PointStats {
    /// Grid point index.
    pub grid_point: usize,
    /// Grid key → value (the `--set` text).
    pub values: serde_json::Map<String, serde_json::Value>,
    /// Flights flown (finished) at this point.
    pub flights: usize,
    /// Fraction that reached the goal without collision or divergence.
    pub success_rate: f64,
    /// Flights that diverged.
    pub diverged: usize,
    /// Flights that collided.
    pub collided: usize,
    /// Flights whose scenario could not be built (see the CSV's `error`).
    pub errors: usize,
    /// The metric's statistics; `None` when no flight gave a finite value.
    pub metric: Option<MetricStats>,
}

/// Whether a larger value of `metric` is better (clearances, average speed, real-time
/// factor); otherwise smaller is.
pub fn higher_is_better(metric: &str) -> bool {
    matches!(
        metric,
        "min_clearance_m" | "average_speed_mps" | "real_time_factor"
    )
}

/// Order statistics of `values` (non-finite ones left out); `None` when none is finite.
pub fn metric_stats(values: &[f64], higher_better: bool) -> Option<MetricStats> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    // Linear interpolation between the closest ranks (the median of an even count is the
    // mean of the middle two).
    let q = |p: f64| {
        let x = p * (v.len() - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        if i + 1 < v.len() {
            v[i] + f * (v[i + 1] - v[i])
        } else {
            v[i]
        }
    };
    let (lo, hi) = (v[0], v[v.len() - 1]);
    Some(MetricStats {
        mean: v.iter().sum::<f64>() / v.len() as f64,
        median: q(0.5),
        p10: q(0.1),
        p90: q(0.9),
        worst: if higher_better { lo } else { hi },
        best: if higher_better { hi } else { lo },
    })
}

/// A flight's outcome as its CSV row holds it: the per-point figures, the groups and the
/// benchmark table are made from these, both for a sweep just flown and for rows read back
/// from a CSV (merged shards), so the two give the same figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Flight index in the study.
    pub flight: usize,
    /// Grid point index (of the plan the figures are made for).
    pub point: usize,
    /// Summary fields by name, in the summary's order (empty when `error` is set).
    pub fields: Vec<(String, serde_json::Value)>,
    /// Why the flight could not be built, if it could not.
    pub error: Option<String>,
}

impl Outcome {
    /// The outcome of a flown (or refused) flight.
    pub fn of_record(r: &FlightRecord) -> Self {
        let (fields, error) = match &r.result {
            Ok(s) => (summary_fields(s), None),
            Err(e) => (Vec::new(), Some(e.clone())),
        };
        Self {
            flight: r.spec.flight,
            point: r.spec.point,
            fields,
            error,
        }
    }

    /// A field by name.
    pub fn field(&self, name: &str) -> Option<&serde_json::Value> {
        self.fields.iter().find(|(k, _)| k == name).map(|(_, v)| v)
    }

    /// A numeric field (`true`/`false` as 1/0); `None` when missing, empty or not a number.
    pub fn number(&self, name: &str) -> Option<f64> {
        self.field(name)
            .and_then(|v| v.as_f64().or_else(|| v.as_bool().map(f64::from)))
    }

    /// A boolean field (false when missing).
    pub fn flag(&self, name: &str) -> bool {
        self.field(name)
            .is_some_and(|v| v.as_bool().unwrap_or(false))
    }

    /// Reached the goal, no collision, not diverged.
    pub fn success(&self) -> bool {
        self.error.is_none()
            && self.flag("reached_goal")
            && !self.flag("collided")
            && !self.flag("diverged")
    }
}

/// Per-grid-point figures of `records` (points with no finished flight are left out).
pub fn point_stats(plan: &StudyPlan, records: &[FlightRecord], metric: &str) -> Vec<PointStats> {
    let outcomes: Vec<Outcome> = records.iter().map(Outcome::of_record).collect();
    outcome_stats(plan, &outcomes, metric)
}

/// Per-grid-point figures of `outcomes`, which come grouped by point (in flight order, or
/// grouped by [`Reduced::regroup`]); points with no finished flight are left out.
pub fn outcome_stats(plan: &StudyPlan, outcomes: &[Outcome], metric: &str) -> Vec<PointStats> {
    group_by_point(outcomes)
        .into_iter()
        .map(|group| {
            let point = group[0].point;
            let values: Vec<f64> = group.iter().filter_map(|o| o.number(metric)).collect();
            PointStats {
                grid_point: point,
                values: point_values_json(plan, point),
                flights: group.len(),
                success_rate: group.iter().filter(|o| o.success()).count() as f64
                    / group.len() as f64,
                diverged: group.iter().filter(|o| o.flag("diverged")).count(),
                collided: group.iter().filter(|o| o.flag("collided")).count(),
                errors: group.iter().filter(|o| o.error.is_some()).count(),
                metric: metric_stats(&values, higher_is_better(metric)),
            }
        })
        .collect()
}

/// Runs of consecutive outcomes with the same point.
pub fn group_by_point(outcomes: &[Outcome]) -> Vec<&[Outcome]> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < outcomes.len() {
        let point = outcomes[i].point;
        let mut j = i;
        while j < outcomes.len() && outcomes[j].point == point {
            j += 1;
        }
        out.push(&outcomes[i..j]);
        i = j;
    }
    out
}

/// Grid key → value of grid point `point` (numbers as numbers, the rest as text).
pub fn point_values_json(
    plan: &StudyPlan,
    point: usize,
) -> serde_json::Map<String, serde_json::Value> {
    let mut map = serde_json::Map::new();
    for (g, v) in plan.grids.iter().zip(plan.point_values(point)) {
        let value = v
            .num
            .and_then(serde_json::Number::from_f64)
            .map_or_else(|| serde_json::Value::String(v.text.clone()), Into::into);
        map.insert(g.key.clone(), value);
    }
    map
}

/// Whether a grid over `key` holds replicates rather than a parameter: a seed
/// (`world.random_forest.seed`, any key whose last part is `seed`) picks another world of
/// the same distribution, so figures and tables aggregate over it.
pub fn is_replicate_key(key: &str) -> bool {
    key.rsplit('.').next() == Some("seed")
}

/// A plan with its replicate grids (seeds) folded into the samples: what the figures, the
/// JSON's `groups` and the benchmark table show.
#[derive(Clone, Debug)]
pub struct Reduced {
    /// The grids that are parameters; `samples` counts the replicates too.
    pub plan: StudyPlan,
    /// The keys aggregated over.
    pub over: Vec<String>,
    /// Grid index in the full plan of each of `plan`'s grids.
    kept: Vec<usize>,
    full: StudyPlan,
}

impl Reduced {
    /// The reduced plan when some grid is a replicate and at least one other grid is left;
    /// `None` otherwise (the figures then show every grid point).
    pub fn of(plan: &StudyPlan) -> Option<Self> {
        let (rep, kept): (Vec<usize>, Vec<usize>) =
            (0..plan.grids.len()).partition(|&i| is_replicate_key(&plan.grids[i].key));
        if rep.is_empty() || kept.is_empty() {
            return None;
        }
        let replicates: usize = rep.iter().map(|&i| plan.grids[i].values.len()).product();
        Some(Self {
            plan: StudyPlan {
                grids: kept.iter().map(|&i| plan.grids[i].clone()).collect(),
                varies: plan.varies.clone(),
                samples: plan.samples.max(1) * replicates,
                seed: plan.seed,
            },
            over: rep.iter().map(|&i| plan.grids[i].key.clone()).collect(),
            kept,
            full: plan.clone(),
        })
    }

    /// The reduced grid point of the full plan's grid point `point`.
    pub fn point_of(&self, point: usize) -> usize {
        let idx = self.full.grid_index(point);
        self.kept
            .iter()
            .zip(&self.plan.grids)
            .fold(0, |acc, (&i, g)| acc * g.values.len() + idx[i])
    }

    /// `outcomes` (of the full plan) with reduced points, grouped by reduced point, each
    /// group in flight order.
    pub fn regroup(&self, outcomes: &[Outcome]) -> Vec<Outcome> {
        let mut out: Vec<Outcome> = outcomes
            .iter()
            .map(|o| Outcome {
                point: self.point_of(o.point),
                ..o.clone()
            })
            .collect();
        out.sort_by_key(|o| (o.point, o.flight));
        out
    }
}

/// The best grid point: the highest success rate, then the best mean metric.
pub fn best_point<'a>(stats: &'a [PointStats], metric: &str) -> Option<&'a PointStats> {
    let sign = if higher_is_better(metric) { -1.0 } else { 1.0 };
    stats
        .iter()
        .filter(|p| p.metric.is_some() && p.success_rate > 0.0)
        .min_by(|a, b| {
            b.success_rate.total_cmp(&a.success_rate).then_with(|| {
                let (ma, mb) = (a.metric.as_ref().unwrap(), b.metric.as_ref().unwrap());
                (sign * ma.mean).total_cmp(&(sign * mb.mean))
            })
        })
}

/// The summary fields that hold numbers (or booleans, or numbers that may be missing such
/// as `time_to_goal_s`): what `--metric` may name.
pub fn numeric_summary_fields(study: &StudyScenario) -> Vec<String> {
    let Ok(sim) = Simulation::new(&study.base) else {
        return Vec::new();
    };
    summary_fields(&sim.summary(0.0))
        .into_iter()
        .filter(|(k, v)| match v {
            serde_json::Value::Number(_) | serde_json::Value::Bool(_) => true,
            serde_json::Value::Null => !k.ends_with("reason"),
            _ => false,
        })
        .map(|(k, _)| k)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> StudyPlan {
        StudyPlan {
            grids: vec![
                Grid::parse("controller.lambda=[20,80]").unwrap(),
                Grid::parse("controller.k=10..30:3").unwrap(),
            ],
            varies: vec![Vary::parse("sim.model_error=uniform(-0.1,0.1)").unwrap()],
            samples: 2,
            seed: 5,
        }
    }

    #[test]
    fn flights_run_through_the_grid_last_key_fastest() {
        let p = plan();
        assert_eq!(p.points(), 6);
        assert_eq!(p.flights(), 12);
        let f = p.flight(7);
        assert_eq!((f.point, f.sample), (3, 1));
        assert_eq!(f.sets[0], "controller.lambda=80");
        assert_eq!(f.sets[1], "controller.k=10");
        assert!(f.sets[2].starts_with("sim.model_error="));
        // Sample 1 draws the same at every grid point.
        assert_eq!(p.flight(1).sampled, f.sampled);
        assert_ne!(p.flight(0).sampled, f.sampled);
        assert_eq!(
            p.columns(),
            [
                "flight",
                "grid_point",
                "sample",
                "controller.lambda",
                "controller.k",
                "sim.model_error"
            ]
        );
    }

    #[test]
    fn seed_grids_fold_into_the_samples() {
        let p = StudyPlan {
            grids: vec![
                Grid::parse("controller.k=[1,2]").unwrap(),
                Grid::parse("world.random_forest.seed=0..2:3").unwrap(),
                Grid::parse("planner.model=[integrator,quadrotor]").unwrap(),
            ],
            samples: 2,
            ..StudyPlan::default()
        };
        let r = Reduced::of(&p).unwrap();
        assert_eq!(r.over, ["world.random_forest.seed"]);
        assert_eq!(r.plan.grids.len(), 2);
        assert_eq!(r.plan.samples, 6);
        assert_eq!(r.plan.flights(), p.flights());
        for point in 0..p.points() {
            let full = p.point_values(point);
            let reduced = r.plan.point_values(r.point_of(point));
            assert_eq!(
                (full[0], full[2]),
                (reduced[0], reduced[1]),
                "point {point}"
            );
        }
        // Regrouped outcomes come grouped by reduced point, in flight order within.
        let outcomes: Vec<Outcome> = (0..p.flights())
            .map(|f| Outcome {
                flight: f,
                point: f / 2,
                fields: Vec::new(),
                error: None,
            })
            .collect();
        let g = r.regroup(&outcomes);
        let groups = group_by_point(&g);
        assert_eq!(groups.len(), 4);
        assert!(groups.iter().all(|g| g.len() == 6));
        assert!(
            g.windows(2)
                .all(|w| (w[0].point, w[0].flight) < (w[1].point, w[1].flight))
        );
        // No seed grid, or nothing but seeds: nothing to fold.
        assert!(Reduced::of(&plan()).is_none());
        let only = StudyPlan {
            grids: vec![Grid::parse("world.random_forest.seed=0..2:3").unwrap()],
            samples: 1,
            ..StudyPlan::default()
        };
        assert!(Reduced::of(&only).is_none());
    }

    #[test]
    fn shards_partition_the_flights_in_order() {
        let p = plan();
        for n in 1..=15 {
            let mut next = 0;
            for k in 1..=n {
                let r = p.shard(k, n);
                assert_eq!(r.start, next);
                next = r.end;
            }
            assert_eq!(next, p.flights());
        }
    }

    #[test]
    fn stats_and_cells() {
        let s = metric_stats(&[3.0, f64::NAN, 1.0, 2.0, 10.0], false).unwrap();
        assert_eq!((s.best, s.worst, s.median), (1.0, 10.0, 2.5));
        assert!((s.p90 - 7.9).abs() < 1e-12, "{}", s.p90);
        assert_eq!(s.mean, 4.0);
        let h = metric_stats(&[0.1, 0.5], true).unwrap();
        assert_eq!((h.best, h.worst), (0.5, 0.1));
        assert!(metric_stats(&[f64::INFINITY], false).is_none());
        assert_eq!(csv_cell("a,b"), "\"a,b\"");
        assert_eq!(csv_cell("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(csv_cell("plain"), "plain");
    }

    #[test]
    fn checks_name_the_flag_and_know_integer_keys() {
        let study = StudyScenario::load(Path::new("forest"), None, &[]).unwrap();
        assert_eq!(study.key_kind("world.random_forest.seed"), KeyKind::Integer);
        assert_eq!(study.key_kind("controller.kp"), KeyKind::Other);
        assert_eq!(
            study.number_at("controller.kp"),
            Some(study.base.controller.kp)
        );
        let bad = StudyPlan {
            varies: vec![Vary::parse("world.random_forest.seed=uniform(0,9)").unwrap()],
            samples: 1,
            ..StudyPlan::default()
        };
        assert!(bad.check(&study).unwrap_err().contains("choice"));
        let ok = StudyPlan {
            varies: vec![Vary::parse("world.random_forest.seed=choice(1,2)").unwrap()],
            samples: 1,
            ..StudyPlan::default()
        };
        ok.check(&study).unwrap();
    }
}

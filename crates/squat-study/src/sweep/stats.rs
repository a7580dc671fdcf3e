//! Statistics of a sweep's flights: per metric and grid point, outcomes, replicates
//! reduced, the best point.

use super::*;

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
fn point_values_json(plan: &StudyPlan, point: usize) -> serde_json::Map<String, serde_json::Value> {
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
fn is_replicate_key(key: &str) -> bool {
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

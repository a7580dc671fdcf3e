//! The planner benchmark table of a sweep (`squat sweep … --table FILE.md`): one row per
//! group of flights — per grid point, aggregated over the replicate grids (seeds), e.g. one
//! row per `planner.model` over 100 forests — with success, collisions, the smallest
//! clearance, arrival time median / p90, average speed median (min), solve time and failed
//! solves, saturated flights, the largest tracking error and the tube radius.
//!
//! Definitions (the summary's): success = reached the goal, no collision, not diverged;
//! arrival = first time within 0.5 m of the goal; average speed = path length up to then ÷
//! that time (over the flights that arrived); solve time: the median over the flights of
//! each flight's median solve time, and of each flight's 99th percentile, with the worst
//! flight's 99th percentile (wall-clock figures: only when the timing columns are there).
//!
//! With `--known-ratio` ([`crate::sweep::KnownWorld`]) each world is flown twice, as the
//! scenario senses it and with the whole world known (`planner.sensing_radius_m = inf`),
//! and each row adds the price of not knowing ([`KnownRatio`]): the median and p90, over
//! the worlds where both flights arrived, of arrival time ÷ the known world's arrival
//! time, and the average speed as a fraction of the planner's speed limit.

use super::sweep::{Outcome, StudyPlan, group_by_point};

/// One row of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct TableRow {
    /// `key=value` of the group's grid values (`planner.model=quadrotor`).
    pub label: Vec<String>,
    /// Flights in the group.
    pub flights: usize,
    /// Flights that succeeded.
    pub successes: usize,
    /// Flights that collided.
    pub collisions: usize,
    /// Flights whose scenario could not be built.
    pub errors: usize,
    /// Smallest clearance over the group's flights, m.
    pub min_clearance_m: Option<f64>,
    /// Arrival time median and p90 over the flights that arrived, s.
    pub arrival_s: Option<(f64, f64)>,
    /// Average speed median and minimum over the flights that arrived, m/s.
    pub average_speed_mps: Option<(f64, f64)>,
    /// Median of the flights' median solve times, median of their p99s, worst p99, ms.
    pub solve_ms: Option<(f64, f64, f64)>,
    /// Failed solves, summed over the flights.
    pub failed_solves: Option<u64>,
    /// Stall escapes (the planner followed the guidance path only as far as it saw along
    /// it), summed over the flights, and the flights with at least one.
    pub stall_escapes: Option<(u64, usize)>,
    /// Flights with at least one clipped command.
    pub saturated_flights: usize,
    /// Largest tracking error ‖p − p_ref‖ over the group's flights, m.
    pub max_tracking_error_m: Option<f64>,
    /// Largest tracking-tube radius the plans kept (0: no disturbance declared), m.
    pub tube_radius_m: Option<f64>,
    /// The price of not knowing (`--known-ratio` only).
    pub known: Option<KnownRatio>,
}

/// The price of not knowing over one group of worlds: each world flown as the scenario
/// senses it and with the whole world known, the two flights paired by their flight index
/// (the same grid values and Monte Carlo sample).
#[derive(Clone, Debug, PartialEq)]
pub struct KnownRatio {
    /// Worlds where both flights arrived: the ratio's sample.
    pub pairs: usize,
    /// Worlds left out of the ratio: one flight of the pair, or both, did not arrive, could
    /// not be built, or is not there (an interrupted sweep, a shard).
    pub excluded: usize,
    /// Median and p90 over the pairs of arrival time ÷ the known world's arrival time.
    pub ratio: Option<(f64, f64)>,
    /// Median over the scenario's flights that arrived of average speed ÷ the flight's
    /// `planner.max_velocity_mps` (a per-axis limit: a diagonal flight may pass 1).
    pub speed_fraction: Option<f64>,
    /// The same over the known world's flights that arrived.
    pub known_speed_fraction: Option<f64>,
}

/// [`KnownRatio`] of one group: `own` its flights as the scenario senses, `known` the same
/// worlds known, paired by [`Outcome::flight`]; `limit` gives a flight's speed limit, m/s.
pub fn known_ratio(own: &[Outcome], known: &[Outcome], limit: SpeedLimit<'_>) -> KnownRatio {
    use std::collections::BTreeMap;
    let arrival = |o: &Outcome| o.number("arrival_time_s").filter(|t| t.is_finite());
    let mut worlds: BTreeMap<usize, (Option<f64>, Option<f64>)> = BTreeMap::new();
    for o in own {
        worlds.entry(o.flight).or_default().0 = arrival(o);
    }
    for o in known {
        worlds.entry(o.flight).or_default().1 = arrival(o);
    }
    let ratios: Vec<f64> = worlds
        .values()
        .filter_map(|&(a, b)| match (a, b) {
            (Some(a), Some(b)) if b > 0.0 => Some(a / b),
            _ => None,
        })
        .collect();
    let fraction = |flights: &[Outcome]| -> Option<f64> {
        let f: Vec<f64> = flights
            .iter()
            .filter(|o| arrival(o).is_some())
            .filter_map(|o| {
                let v = limit(o.flight).filter(|&v| v > 0.0)?;
                Some(o.number("average_speed_mps")? / v)
            })
            .collect();
        quantile(&f, 0.5)
    };
    KnownRatio {
        pairs: ratios.len(),
        excluded: worlds.len() - ratios.len(),
        ratio: quantile(&ratios, 0.5).zip(quantile(&ratios, 0.9)),
        speed_fraction: fraction(own),
        known_speed_fraction: fraction(known),
    }
}

/// Linear-interpolated quantile of finite `v` (sorted here); `None` when empty.
fn quantile(v: &[f64], q: f64) -> Option<f64> {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let x = q * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    Some(if i + 1 < v.len() {
        v[i] + f * (v[i + 1] - v[i])
    } else {
        v[i]
    })
}

/// The rows of `outcomes`, grouped by point of `plan` (see [`super::sweep::Reduced`]).
pub fn table_rows(plan: &StudyPlan, outcomes: &[Outcome]) -> Vec<TableRow> {
    table_rows_known(plan, outcomes, None)
}

/// A flight's speed limit by flight index, m/s (`None`: not known).
pub type SpeedLimit<'a> = &'a dyn Fn(usize) -> Option<f64>;

/// [`table_rows`], each row with its [`KnownRatio`] when `known` gives the known world's
/// flights (numbered and grouped as `outcomes`) and the speed limit of a flight.
pub fn table_rows_known(
    plan: &StudyPlan,
    outcomes: &[Outcome],
    known: Option<(&[Outcome], SpeedLimit<'_>)>,
) -> Vec<TableRow> {
    group_by_point(outcomes)
        .into_iter()
        .map(|g| {
            let numbers = |f: &str| -> Vec<f64> { g.iter().filter_map(|o| o.number(f)).collect() };
            let label = plan
                .grids
                .iter()
                .zip(plan.point_values(g[0].point))
                .map(|(grid, v)| format!("{}={}", grid.key, v.text))
                .collect();
            let arrival = numbers("arrival_time_s");
            let speed = numbers("average_speed_mps");
            let (med, p99) = (numbers("solve_ms_median"), numbers("solve_ms_p99"));
            let failed = numbers("failed_solves");
            let escapes = numbers("stall_escapes");
            TableRow {
                label,
                flights: g.len(),
                successes: g.iter().filter(|o| o.success()).count(),
                collisions: g.iter().filter(|o| o.flag("collided")).count(),
                errors: g.iter().filter(|o| o.error.is_some()).count(),
                min_clearance_m: numbers("min_clearance_m").into_iter().reduce(f64::min),
                arrival_s: quantile(&arrival, 0.5).zip(quantile(&arrival, 0.9)),
                average_speed_mps: quantile(&speed, 0.5)
                    .zip(speed.iter().copied().reduce(f64::min)),
                solve_ms: match (
                    quantile(&med, 0.5),
                    quantile(&p99, 0.5),
                    p99.iter().copied().reduce(f64::max),
                ) {
                    (Some(a), Some(b), Some(c)) => Some((a, b, c)),
                    _ => None,
                },
                failed_solves: (!failed.is_empty()).then(|| failed.iter().sum::<f64>() as u64),
                stall_escapes: (!escapes.is_empty()).then(|| {
                    let n = escapes.iter().sum::<f64>() as u64;
                    (n, escapes.iter().filter(|&&e| e > 0.0).count())
                }),
                saturated_flights: numbers("saturated_fraction")
                    .iter()
                    .filter(|&&x| x > 0.0)
                    .count(),
                max_tracking_error_m: numbers("max_position_error_m").into_iter().reduce(f64::max),
                tube_radius_m: numbers("tube_radius_m").into_iter().reduce(f64::max),
                known: known.map(|(k, limit)| {
                    let same: Vec<Outcome> = k
                        .iter()
                        .filter(|o| o.point == g[0].point)
                        .cloned()
                        .collect();
                    known_ratio(g, &same, limit)
                }),
            }
        })
        .collect()
}

/// The table as Markdown: a header, then one line per row. `timings` says whether the
/// solve-time columns could be filled (the CSV's timing fields).
pub fn markdown(plan: &StudyPlan, rows: &[TableRow], timings: bool) -> String {
    let keys: Vec<&str> = plan.grids.iter().map(|g| g.key.as_str()).collect();
    let mut head: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
    if head.is_empty() {
        head.push("flights".into());
    }
    head.extend(
        [
            "success",
            "collisions",
            "min clearance",
            "arrival median / p90",
            "avg speed median (min)",
            "solve median / p99 (worst p99)",
            "failed solves",
            "stall escapes (flights)",
            "saturated flights",
            "max tracking error",
            "tube",
        ]
        .map(String::from),
    );
    let with_known = rows.iter().any(|r| r.known.is_some());
    if with_known {
        head.push("arrival ÷ known world median / p90 (worlds)".into());
        head.push("avg speed ÷ limit median (known world)".into());
    }
    let mut out = format!("| {} |\n", head.join(" | "));
    out += &format!("|{}\n", "---|".repeat(head.len()));
    let dash = || "—".to_string();
    for r in rows {
        let mut cells: Vec<String> = r
            .label
            .iter()
            .map(|l| l.split_once('=').map_or(l.as_str(), |(_, v)| v).to_string())
            .collect();
        if cells.is_empty() {
            cells.push(r.flights.to_string());
        }
        cells.push(format!(
            "{}/{}{}",
            r.successes,
            r.flights,
            if r.errors > 0 {
                format!(" ({} not built)", r.errors)
            } else {
                String::new()
            }
        ));
        cells.push(r.collisions.to_string());
        cells.push(r.min_clearance_m.map_or_else(dash, |c| format!("{c:.3} m")));
        cells.push(r.arrival_s.map_or_else(dash, |(m, p)| {
            format!(
                "{m:.1} / {p:.1} s ({:.2}×)",
                if m > 0.0 { p / m } else { 0.0 }
            )
        }));
        cells.push(
            r.average_speed_mps
                .map_or_else(dash, |(m, lo)| format!("{m:.2} ({lo:.2}) m/s")),
        );
        cells.push(match r.solve_ms {
            Some((m, p, w)) => format!("{m:.2} / {p:.2} ({w:.1}) ms"),
            None if !timings => "— (no --timings)".into(),
            None => dash(),
        });
        cells.push(r.failed_solves.map_or_else(dash, |f| f.to_string()));
        cells.push(
            r.stall_escapes
                .map_or_else(dash, |(n, f)| format!("{n} ({f})")),
        );
        cells.push(r.saturated_flights.to_string());
        cells.push(
            r.max_tracking_error_m
                .map_or_else(dash, |e| format!("{e:.3} m")),
        );
        cells.push(r.tube_radius_m.map_or_else(dash, |t| format!("{t:.3} m")));
        if with_known {
            let k = r.known.as_ref();
            cells.push(k.map_or_else(dash, |k| {
                let left_out = if k.excluded > 0 {
                    format!(", {} left out", k.excluded)
                } else {
                    String::new()
                };
                match k.ratio {
                    Some((m, p)) => format!("{m:.2} / {p:.2}× ({}{left_out})", k.pairs),
                    None => format!("— (0{left_out})"),
                }
            }));
            let f = |x: Option<f64>| x.map_or_else(dash, |x| format!("{x:.2}"));
            cells.push(k.map_or_else(dash, |k| {
                format!("{} ({})", f(k.speed_fraction), f(k.known_speed_fraction))
            }));
        }
        out += &format!("| {} |\n", cells.join(" | "));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Grid;
    use serde_json::json;

    fn outcome(flight: usize, point: usize, fields: serde_json::Value) -> Outcome {
        Outcome {
            flight,
            point,
            fields: fields
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            error: None,
        }
    }

    #[test]
    fn rows_aggregate_each_group() {
        let plan = StudyPlan {
            grids: vec![Grid::parse("planner.model=[integrator,quadrotor]").unwrap()],
            samples: 3,
            ..StudyPlan::default()
        };
        let f = |reached: bool, arrival: Option<f64>, clear: f64, med: f64, p99: f64| {
            json!({"reached_goal": reached, "collided": clear < 0.0, "diverged": false,
                   "min_clearance_m": clear, "arrival_time_s": arrival,
                   "average_speed_mps": arrival.map(|t| 40.0 / t),
                   "solve_ms_median": med, "solve_ms_p99": p99, "failed_solves": 2,
                   "saturated_fraction": if reached { 0.0 } else { 0.01 },
                   "max_position_error_m": med / 100.0, "tube_radius_m": 0.05,
                   "stall_escapes": if reached { 0 } else { 3 }})
        };
        let outcomes = vec![
            outcome(0, 0, f(true, Some(20.0), 0.2, 1.0, 5.0)),
            outcome(1, 0, f(true, Some(40.0), 0.1, 3.0, 9.0)),
            outcome(2, 0, f(false, None, 0.3, 2.0, 30.0)),
            outcome(3, 1, f(true, Some(10.0), -0.01, 4.0, 8.0)),
        ];
        let rows = table_rows(&plan, &outcomes);
        assert_eq!(rows.len(), 2);
        let a = &rows[0];
        assert_eq!(a.label, ["planner.model=integrator"]);
        assert_eq!((a.flights, a.successes, a.collisions), (3, 2, 0));
        assert_eq!(a.min_clearance_m, Some(0.1));
        assert_eq!(a.arrival_s, Some((30.0, 38.0)));
        assert_eq!(a.average_speed_mps, Some((1.5, 1.0)));
        assert_eq!(a.solve_ms, Some((2.0, 9.0, 30.0)));
        assert_eq!((a.failed_solves, a.saturated_flights), (Some(6), 1));
        assert_eq!(a.stall_escapes, Some((3, 1)));
        assert_eq!(
            (a.max_tracking_error_m, a.tube_radius_m),
            (Some(0.03), Some(0.05))
        );
        let b = &rows[1];
        assert_eq!((b.successes, b.collisions), (0, 1));
        let md = markdown(&plan, &rows, true);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines.len(), 4, "{md}");
        assert!(lines[0].starts_with("| planner.model | success |"), "{md}");
        assert!(
            lines[2].starts_with("| integrator | 2/3 | 0 | 0.100 m | 30.0 / 38.0 s (1.27×) | 1.50 (1.00) m/s | 2.00 / 9.00 (30.0) ms | 6 | 3 (1) | 1 | 0.030 m | 0.050 m |"),
            "{md}"
        );
        // Without timing columns the solve cell says why it is empty.
        let mut bare = outcomes.clone();
        for o in &mut bare {
            o.fields.retain(|(k, _)| !k.starts_with("solve_ms"));
        }
        let md = markdown(&plan, &table_rows(&plan, &bare), false);
        assert!(md.contains("— (no --timings)"), "{md}");
    }

    #[test]
    fn known_ratio_pairs_worlds_and_counts_those_left_out() {
        let f = |arrival: Option<f64>| {
            json!({"reached_goal": arrival.is_some(), "collided": false, "diverged": false,
                   "arrival_time_s": arrival,
                   "average_speed_mps": arrival.map(|t| 40.0 / t)})
        };
        // World 0 and 1: both arrived (ratios 1.25 and 1.5). World 2: the known world's
        // flight did not arrive. World 3: the scenario's flight could not be built. World 4
        // (another group) must not be paired with this one's.
        let own = vec![
            outcome(0, 0, f(Some(20.0))),
            outcome(1, 0, f(Some(30.0))),
            outcome(2, 0, f(Some(25.0))),
            Outcome {
                error: Some("refused".into()),
                ..outcome(3, 0, json!({}))
            },
            outcome(4, 1, f(Some(10.0))),
        ];
        let known = vec![
            outcome(0, 0, f(Some(16.0))),
            outcome(1, 0, f(Some(20.0))),
            outcome(2, 0, f(None)),
            outcome(3, 0, f(Some(8.0))),
            outcome(4, 1, f(Some(10.0))),
        ];
        let limit = |flight: usize| Some(if flight == 4 { 2.0 } else { 4.0 });
        let k = known_ratio(&own[..4], &known[..4], &limit);
        assert_eq!((k.pairs, k.excluded), (2, 2));
        let (m, p90) = k.ratio.unwrap();
        assert!(
            (m - 1.375).abs() < 1e-12 && (p90 - 1.475).abs() < 1e-12,
            "{k:?}"
        );
        // Speeds ÷ 4 m/s over the flights that arrived: own 2, 1.33, 1.6 m/s; known 2.5,
        // 2, 5 m/s.
        assert!((k.speed_fraction.unwrap() - 0.4).abs() < 1e-12, "{k:?}");
        assert!(
            (k.known_speed_fraction.unwrap() - 0.625).abs() < 1e-12,
            "{k:?}"
        );
        // Nothing paired: no ratio, every world left out.
        let none = known_ratio(&own[2..3], &known[2..3], &limit);
        assert_eq!((none.pairs, none.excluded, none.ratio), (0, 1, None));

        // Through the table: rows per model, each paired within its own group only.
        let plan = StudyPlan {
            grids: vec![Grid::parse("planner.model=[integrator,quadrotor]").unwrap()],
            samples: 4,
            ..StudyPlan::default()
        };
        let rows = table_rows_known(&plan, &own, Some((&known, &limit)));
        assert_eq!(rows[0].known.as_ref(), Some(&k));
        let b = rows[1].known.as_ref().unwrap();
        assert_eq!((b.pairs, b.excluded, b.ratio), (1, 0, Some((1.0, 1.0))));
        assert_eq!(b.speed_fraction, Some(2.0));
        let md = markdown(&plan, &rows, false);
        let lines: Vec<&str> = md.lines().collect();
        assert!(
            lines[0].ends_with(
                "| arrival ÷ known world median / p90 (worlds) | avg speed ÷ limit median (known world) |"
            ),
            "{md}"
        );
        assert!(
            lines[2].ends_with("| 1.38 / 1.48× (2, 2 left out) | 0.40 (0.62) |"),
            "{md}"
        );
        assert!(
            lines[3].ends_with("| 1.00 / 1.00× (1) | 2.00 (2.00) |"),
            "{md}"
        );
        // Without the known world the table has no such columns.
        assert!(!markdown(&plan, &table_rows(&plan, &own), false).contains("known world"));
    }
}

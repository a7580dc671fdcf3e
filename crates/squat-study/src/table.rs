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
    /// Flights with at least one clipped command.
    pub saturated_flights: usize,
    /// Largest tracking error ‖p − p_ref‖ over the group's flights, m.
    pub max_tracking_error_m: Option<f64>,
    /// Largest tracking-tube radius the plans kept (0: no disturbance declared), m.
    pub tube_radius_m: Option<f64>,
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
                saturated_flights: numbers("saturated_fraction")
                    .iter()
                    .filter(|&&x| x > 0.0)
                    .count(),
                max_tracking_error_m: numbers("max_position_error_m").into_iter().reduce(f64::max),
                tube_radius_m: numbers("tube_radius_m").into_iter().reduce(f64::max),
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
            "saturated flights",
            "max tracking error",
            "tube",
        ]
        .map(String::from),
    );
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
        cells.push(r.saturated_flights.to_string());
        cells.push(
            r.max_tracking_error_m
                .map_or_else(dash, |e| format!("{e:.3} m")),
        );
        cells.push(r.tube_radius_m.map_or_else(dash, |t| format!("{t:.3} m")));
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
                   "max_position_error_m": med / 100.0, "tube_radius_m": 0.05})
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
            lines[2].starts_with("| integrator | 2/3 | 0 | 0.100 m | 30.0 / 38.0 s (1.27×) | 1.50 (1.00) m/s | 2.00 / 9.00 (30.0) ms | 6 | 1 | 0.030 m | 0.050 m |"),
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
}

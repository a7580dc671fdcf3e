//! A/B comparison of two flights: which flight B is, and the figures side by side.
//!
//! Flight A is the scenario as given; flight B is the same scenario with `--compare-set`
//! lines applied after A's own overrides, or another scenario file (`--compare`, with only
//! the `--compare-set` lines applied to it). The table compares the figures a tuner asks
//! about, with the better value marked.

use std::path::Path;

use crate::scenario::{Scenario, ScenarioError};
use crate::sim::{Simulation, StopReason, Summary};

/// What flight B is, relative to flight A.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CompareSpec {
    /// Overrides applied on top of A's (or to `other`).
    pub sets: Vec<String>,
    /// Another scenario file (or built-in name) to fly as B.
    pub other: Option<std::path::PathBuf>,
}

impl CompareSpec {
    /// Whether a comparison was asked for.
    pub fn is_active(&self) -> bool {
        !self.sets.is_empty() || self.other.is_some()
    }

    /// Load flight B: A's path and overrides (`a_overrides`, preset included) followed by
    /// the compare lines, or the other file with the compare lines only.
    pub fn load_b(&self, a_path: &Path, a_overrides: &[String]) -> Result<Scenario, ScenarioError> {
        match &self.other {
            Some(other) => Scenario::load(other, &self.sets),
            None => {
                let mut all = a_overrides.to_vec();
                all.extend(self.sets.iter().cloned());
                Scenario::load(a_path, &all)
            }
        }
    }

    /// A short label for B: the compare lines, or the other file's name.
    pub fn label(&self) -> String {
        let mut parts = Vec::new();
        if let Some(o) = &self.other {
            parts.push(o.display().to_string());
        }
        parts.extend(self.sets.iter().cloned());
        parts.join(" ")
    }
}

/// Which flight has the better value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Better {
    /// Flight A.
    A,
    /// Flight B.
    B,
    /// Equal values.
    Tie,
}

/// One row of the A/B table.
#[derive(Clone, Debug, PartialEq)]
pub struct AbRow {
    /// What is compared.
    pub name: &'static str,
    /// Unit of the values.
    pub unit: &'static str,
    /// Flight A's value (`None`: not reached / not applicable).
    pub a: Option<f64>,
    /// Flight B's value.
    pub b: Option<f64>,
    /// The better one (lower is better, except for clearance; a value beats none).
    pub better: Option<Better>,
}

fn better(a: Option<f64>, b: Option<f64>, higher_is_better: bool) -> Option<Better> {
    match (a, b) {
        (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some(if x == y {
            Better::Tie
        } else if (x < y) != higher_is_better {
            Better::A
        } else {
            Better::B
        }),
        (Some(_), None) => Some(Better::A),
        (None, Some(_)) => Some(Better::B),
        _ => None,
    }
}

/// How a flight ended, in a word or two: "reached the goal", "completed" (its time ran out
/// away from the goal), "goal unreachable" (the planner found no way through what it knows
/// and stopped safely), "crashed", "diverged", "non-finite", "left the bounds".
pub fn outcome(s: &Summary) -> &'static str {
    match s.stop_reason {
        StopReason::Crashed => "crashed",
        StopReason::Diverged => "diverged",
        StopReason::NonFinite => "non-finite",
        StopReason::LeftBounds => "left the bounds",
        _ if s.collided => "collided",
        _ if s.reached_goal => "reached the goal",
        StopReason::Running => "flying",
        StopReason::Completed => "completed",
        StopReason::GoalUnreachable => "goal unreachable",
    }
}

/// Whether a flight failed: it crashed, touched an obstacle, diverged or left the world.
/// A failed flight never gets the "better" mark (its short errors or large clearance
/// are those of a flight that did not fly the course).
pub fn failed(s: &Summary) -> bool {
    s.collided
        || !matches!(
            s.stop_reason,
            StopReason::Completed | StopReason::Running | StopReason::GoalUnreachable
        )
}

/// The A/B table: RMS and max position error, max attitude error, max thrust, saturated
/// fraction, time to goal and minimum clearance, each with the better value marked; a
/// flight that [`failed`] is never marked better (when both failed, neither is).
pub fn ab_rows(a: &Summary, b: &Summary) -> Vec<AbRow> {
    let (a_failed, b_failed) = (failed(a), failed(b));
    let row = |name, unit, x: Option<f64>, y: Option<f64>, hib| AbRow {
        name,
        unit,
        a: x,
        b: y,
        better: match better(x, y, hib) {
            Some(Better::A) if a_failed => None,
            Some(Better::B) if b_failed => None,
            Some(Better::Tie) if a_failed || b_failed => None,
            other => other,
        },
    };
    vec![
        row(
            "RMS position error",
            "m",
            Some(a.rms_position_error_m),
            Some(b.rms_position_error_m),
            false,
        ),
        row(
            "max position error",
            "m",
            Some(a.max_position_error_m),
            Some(b.max_position_error_m),
            false,
        ),
        row(
            "max attitude error",
            "rad",
            Some(a.max_attitude_error_rad),
            Some(b.max_attitude_error_rad),
            false,
        ),
        row(
            "max thrust",
            "N",
            Some(a.max_thrust_n),
            Some(b.max_thrust_n),
            false,
        ),
        row(
            "saturated fraction",
            "",
            Some(a.saturated_fraction),
            Some(b.saturated_fraction),
            false,
        ),
        row(
            "time to goal",
            "s",
            a.time_to_goal_s,
            b.time_to_goal_s,
            false,
        ),
        row(
            "min clearance",
            "m",
            Some(a.min_clearance_m),
            Some(b.min_clearance_m),
            true,
        ),
    ]
}

/// A value as the tables print it.
pub fn fmt_value(v: Option<f64>) -> String {
    match v {
        None => "—".to_string(),
        Some(0.0) => "0".to_string(),
        Some(x) if x.abs() >= 1e4 || x.abs() < 1e-2 => format!("{x:.3e}"),
        Some(x) => format!("{x:.4}"),
    }
}

/// Both summaries side by side (every line of [`Summary::human`]), then the A/B table
/// with `*` at the better value.
pub fn side_by_side(a: &Summary, b: &Summary, label_a: &str, label_b: &str) -> String {
    const LABEL: usize = 23;
    let split = |s: &str| -> Vec<(String, String)> {
        s.lines()
            .map(|l| {
                let cut = l.char_indices().nth(LABEL).map_or(l.len(), |(i, _)| i);
                (l[..cut].trim().to_string(), l[cut..].trim().to_string())
            })
            .collect()
    };
    let (ha, hb) = (a.human(), b.human());
    let (la, lb) = (split(&ha), split(&hb));
    let mut labels: Vec<String> = la.iter().map(|(k, _)| k.clone()).collect();
    for (k, _) in &lb {
        if !labels.contains(k) {
            labels.push(k.clone());
        }
    }
    let get = |v: &[(String, String)], k: &str| {
        v.iter()
            .find(|(x, _)| x == k)
            .map_or(String::new(), |(_, y)| y.clone())
    };
    let width = la
        .iter()
        .map(|(_, v)| v.chars().count())
        .max()
        .unwrap_or(0)
        .clamp(label_a.chars().count().min(60), 60)
        + 2;
    let mut out = String::new();
    use std::fmt::Write;
    let _ = writeln!(
        out,
        "{:<LABEL$}{:<width$}B: {}",
        "",
        format!("A: {label_a}"),
        label_b
    );
    for k in &labels {
        let _ = writeln!(out, "{:<LABEL$}{:<width$}{}", k, get(&la, k), get(&lb, k));
    }
    let _ = writeln!(out, "\nA/B ( * = better; a failed flight is never better )");
    let _ = writeln!(
        out,
        "{:<LABEL$}{:>14}  {:>14}",
        "outcome",
        outcome(a),
        outcome(b)
    );
    for r in ab_rows(a, b) {
        let mark = |side| match r.better {
            Some(x) if x == side => "*",
            _ => " ",
        };
        let _ = writeln!(
            out,
            "{:<LABEL$}{:>14}{} {:>14}{} {}",
            r.name,
            fmt_value(r.a),
            mark(Better::A),
            fmt_value(r.b),
            mark(Better::B),
            r.unit
        );
    }
    out
}

/// The JSON written by `--summary-json` in a comparison: both summaries and their labels.
pub fn summaries_json(a: &Summary, b: &Summary, label_a: &str, label_b: &str) -> serde_json::Value {
    serde_json::json!({
        "a_label": label_a,
        "b_label": label_b,
        "a": a,
        "b": b,
    })
}

/// A flown simulation and its wall time, s.
pub type FlownSim = (Simulation, f64);

/// Fly A and B to the end, side by side on two threads (each flight is deterministic on
/// its own), recording their telemetry when `record` is set. Returns both simulations and
/// their wall times.
pub fn fly_pair(a: &Scenario, b: &Scenario, record: bool) -> Result<[FlownSim; 2], ScenarioError> {
    let fly = |s: &Scenario| -> Result<(Simulation, f64), ScenarioError> {
        let mut sim = Simulation::new(s)?;
        sim.set_recording(record);
        let t0 = std::time::Instant::now();
        sim.run_to_end();
        Ok((sim, t0.elapsed().as_secs_f64()))
    };
    let (ra, rb) = rayon::join(|| fly(a), || fly(b));
    Ok([ra?, rb?])
}

/// [`super::fly_recorded`] for A and B in parallel; `Ok(None)` when `stop` ended either.
pub fn fly_pair_recorded(
    a: &Scenario,
    b: &Scenario,
    stop: impl Fn() -> bool + Sync,
) -> Result<Option<[(super::FlightRun, f64); 2]>, ScenarioError> {
    let (ra, rb) = rayon::join(
        || super::fly_recorded(a, &stop),
        || super::fly_recorded(b, &stop),
    );
    Ok(match (ra?, rb?) {
        (Some(a), Some(b)) => Some([a, b]),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn better_marks_lower_values_and_higher_clearance() {
        assert_eq!(better(Some(1.0), Some(2.0), false), Some(Better::A));
        assert_eq!(better(Some(1.0), Some(2.0), true), Some(Better::B));
        assert_eq!(better(Some(1.0), Some(1.0), true), Some(Better::Tie));
        assert_eq!(better(None, Some(3.0), false), Some(Better::B));
        assert_eq!(better(None, None, false), None);
        assert_eq!(better(Some(f64::NAN), Some(1.0), false), None);
    }
}

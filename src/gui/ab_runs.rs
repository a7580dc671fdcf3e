//! Run history and the A/B comparison in the GUI: the last runs kept with their recorded
//! histories, one of them pinned as the reference "A" (the current run is "B"), drawn as a
//! ghost at the same sim time, and a table of their figures with the better value marked.

use std::collections::BTreeMap;

use egui::{Color32, RichText};

use super::live::LiveFlight;
use squat_core::flight::History;
use squat_core::flight::compare::{Better, ab_rows, failed, fmt_value, outcome};
use squat_core::sim::Summary;

/// Runs kept in the history.
pub const MAX_RUNS: usize = 8;

/// A finished (or abandoned) run.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// What the run was (number, scenario, what differed).
    pub label: String,
    /// Its recorded history.
    pub history: History,
    /// Its figures.
    pub summary: Summary,
}

/// The run history: the earlier runs and the one pinned as the reference A.
#[derive(Debug, Default)]
pub struct AbRuns {
    /// Earlier runs (at most [`MAX_RUNS`]), oldest first.
    pub runs: Vec<RunRecord>,
    /// The run pinned as the reference A, by index in [`Self::runs`].
    pub pinned: Option<usize>,
    /// Runs kept so far (numbers the labels).
    made: usize,
}

impl AbRuns {
    /// Put the run of `sim` into the history (if it flew at all); the oldest run goes
    /// when more than [`MAX_RUNS`] are kept.
    pub fn keep(&mut self, sim: &mut LiveFlight) {
        sim.sync();
        if sim.telemetry().is_empty() {
            return;
        }
        self.made += 1;
        let h = sim.history();
        let changes = h
            .events
            .iter()
            .filter(|e| e.action.changes_flight())
            .count();
        let c = &sim.scenario().controller;
        let label = format!(
            "run {}: {} (Kp {}, Kd {}, λ {}, K {}){} {:.1} s",
            self.made,
            sim.scenario().name,
            sig3(c.kp),
            sig3(c.kd),
            sig3(c.lambda),
            sig3(c.k),
            if changes > 0 {
                format!(", {changes} changes,")
            } else {
                ",".into()
            },
            sim.time()
        );
        self.runs.push(RunRecord {
            label,
            history: h.clone(),
            summary: sim.summary().clone(),
        });
        if self.runs.len() > MAX_RUNS {
            self.runs.remove(0);
            self.pinned = self.pinned.and_then(|p| p.checked_sub(1));
        }
    }

    /// Fly `scenario` headlessly to its end and keep it as the pinned reference run A.
    pub fn add_reference(
        &mut self,
        scenario: &squat_core::scenario::Scenario,
        label: &str,
    ) -> Result<(), String> {
        let (history, summary) =
            squat_core::flight::fly(squat_core::flight::Flight::new(scenario.clone()))
                .map_err(|e| e.to_string())?;
        self.runs.push(RunRecord {
            label: format!("reference: {label}"),
            history,
            summary,
        });
        self.pinned = Some(self.runs.len() - 1);
        Ok(())
    }

    /// Pin the latest run as the reference A (when there is one).
    pub fn pin_latest(&mut self) {
        if !self.runs.is_empty() {
            self.pinned = Some(self.runs.len() - 1);
        }
    }

    /// The pinned reference run A, if any.
    pub fn pinned_run(&self) -> Option<&RunRecord> {
        self.pinned.and_then(|i| self.runs.get(i))
    }

    /// The pinned run, when it flew the scenario named `scenario` (so its ghost and plot
    /// lines are drawn at the same sim time).
    pub fn ghost_run(&self, scenario: &str) -> Option<&RunRecord> {
        self.pinned_run()
            .filter(|r| r.history.scenario.name == scenario)
    }
}

/// The run history panel: pick the reference run A, and the A/B table (against
/// `current`, this flight's figures) when one is pinned. Each run's radio button is
/// recorded in `widget_rects` as `run.I`, "none" (no reference) as `run.none`; a run that
/// failed says how, in the warning colour.
pub fn panel(
    ui: &mut egui::Ui,
    runs: &mut AbRuns,
    current: &Summary,
    widget_rects: &mut BTreeMap<String, egui::Rect>,
) {
    ui.label(RichText::new("Runs (A = reference, B = this flight)").strong());
    if runs.runs.is_empty() {
        ui.label(RichText::new("press R to keep this run and fly again").weak());
        return;
    }
    let mut pin = runs.pinned;
    let none = ui.radio(pin.is_none(), "none (no reference)");
    widget_rects.insert("run.none".into(), none.rect);
    if none.clicked() {
        pin = None;
    }
    for (i, r) in runs.runs.iter().enumerate().rev() {
        let text = if failed(&r.summary) {
            RichText::new(format!("{}: {}", r.label, outcome(&r.summary)))
                .color(Color32::from_rgb(200, 30, 30))
        } else {
            RichText::new(&r.label)
        };
        let resp = ui.radio(pin == Some(i), text);
        widget_rects.insert(format!("run.{i}"), resp.rect);
        if resp.clicked() {
            pin = if pin == Some(i) { None } else { Some(i) };
        }
    }
    runs.pinned = pin;
    if let Some(a) = runs.pinned_run() {
        ab_table(ui, &a.summary, current);
    }
}

/// `x` to 3 significant figures, without trailing zeros (a gain in a label: 134.896… is
/// "135", 12.345 is "12.3", 0.0525 is "0.0525", 2500 is "2500").
pub fn sig3(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let e = x.abs().log10().floor() as i32;
    if e >= 2 {
        let p = 10f64.powi(e - 2);
        return format!("{}", (x / p).round() * p);
    }
    if e < -4 {
        return format!("{x:.2e}");
    }
    let s = format!("{:.*}", (2 - e) as usize, x);
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The A/B table.
pub fn ab_table(ui: &mut egui::Ui, a: &Summary, b: &Summary) {
    egui::Grid::new("squat-ab").striped(false).show(ui, |ui| {
        ui.label(RichText::new("").small());
        ui.label(RichText::new("A").strong());
        ui.label(RichText::new("B").strong());
        ui.end_row();
        ui.label(RichText::new("outcome").small());
        for s in [a, b] {
            let text = RichText::new(outcome(s)).small();
            ui.label(if failed(s) {
                text.strong().color(Color32::from_rgb(200, 30, 30))
            } else {
                text
            });
        }
        ui.end_row();
        for r in ab_rows(a, b) {
            ui.label(RichText::new(format!("{} {}", r.name, r.unit)).small());
            for (v, side) in [(r.a, Better::A), (r.b, Better::B)] {
                let text = RichText::new(fmt_value(v)).monospace().small();
                ui.label(if r.better == Some(side) {
                    text.strong().color(Color32::from_rgb(20, 130, 40))
                } else {
                    text
                });
            }
            ui.end_row();
        }
    });
}

#[cfg(test)]
mod tests {
    use super::sig3;

    #[test]
    fn labels_round_gains_to_three_figures() {
        assert_eq!(sig3(134.89628825916532), "135");
        assert_eq!(sig3(2500.0), "2500");
        assert_eq!(sig3(123_456.0), "123000");
        assert_eq!(sig3(12.345), "12.3");
        assert_eq!(sig3(10.0), "10");
        assert_eq!(sig3(-0.052_51), "-0.0525");
        assert_eq!(sig3(0.0), "0");
        assert_eq!(sig3(1e-7), "1.00e-7");
    }
}

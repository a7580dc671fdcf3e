//! Run history and the A/B comparison in the GUI: the last runs kept with their recorded
//! histories, one of them pinned as the reference "A" (the current run is "B"), drawn as a
//! ghost at the same sim time, and a table of their figures with the better value marked.

use egui::{Color32, RichText};

use super::state::AppState;
use squat_core::flight::History;
use squat_core::flight::compare::{Better, ab_rows, fmt_value};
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

/// The run history panel: pick the reference run A, and the A/B table when one is pinned.
pub fn panel(ui: &mut egui::Ui, state: &mut AppState) {
    ui.label(RichText::new("Runs (A = reference, B = this flight)").strong());
    if state.runs.is_empty() {
        ui.label(RichText::new("press R to keep this run and fly again").weak());
        return;
    }
    let mut pin = state.pinned;
    for (i, r) in state.runs.iter().enumerate().rev() {
        let resp = ui.radio(pin == Some(i), format!("A: {}", r.label));
        state.widget_rects.insert(format!("run.{i}"), resp.rect);
        if resp.clicked() {
            pin = if pin == Some(i) { None } else { Some(i) };
        }
    }
    state.pinned = pin;
    if let Some(a) = state.pinned_run() {
        let b = state.sim.summary();
        ab_table(ui, &a.summary, b);
    }
}

/// The A/B table.
pub fn ab_table(ui: &mut egui::Ui, a: &Summary, b: &Summary) {
    egui::Grid::new("squat-ab").striped(false).show(ui, |ui| {
        ui.label(RichText::new("").small());
        ui.label(RichText::new("A").strong());
        ui.label(RichText::new("B").strong());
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

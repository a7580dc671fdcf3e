//! The Controller and Presets sections: the control law, feed-forward, the gains (warned
//! when the loop analysis predicts a failing flight), the presets.

use super::number_row::{NumSpec, fmt_num, number_row};
use super::{note, section};
use crate::gui::loops_panel;
use crate::gui::sliders::gain_travel;
use crate::gui::state::AppState;
use squat_core::control::ControllerKind;
use squat_core::flight::{Change, Param, Value};
use squat_core::scenario::PRESETS;

/// The controller law, feed-forward and gains (those of the other law disabled, warned
/// when the loop is unstable).
pub(super) fn controller_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Controller");
    ui.horizontal(|ui| {
        ui.radio_value(&mut state.edited.controller.kind, ControllerKind::Pd, "PD");
        ui.radio_value(
            &mut state.edited.controller.kind,
            ControllerKind::Sliding,
            "sliding mode",
        );
    });
    ui.checkbox(
        &mut state.edited.controller.feedforward,
        "flatness feed-forward",
    );
    let pd = state.is_pd();
    // Only the gains the verdict's reason names turn the warning colour (every gain in use
    // when it names none, e.g. a latency that no gain fixes).
    let (unstable, named): (bool, Vec<String>) =
        loops_panel::report(ui.ctx(), state).map_or((false, Vec::new()), |r| {
            let named = loops_panel::gains_named(&r.0.reason);
            (
                r.0.verdict.fails(),
                named.into_iter().map(str::to_string).collect(),
            )
        });
    let gains: [(Param, &str, &str, bool); 7] = [
        (Param::Kp, "Kp", "position proportional gain, 1/s²", true),
        (Param::Kd, "Kd", "position derivative gain, 1/s", true),
        (Param::Ki, "Ki", "position integral gain, 1/s³", true),
        (
            Param::Lambda,
            "λ",
            "sliding surface slope, 1/s (sliding mode)",
            !pd,
        ),
        (
            Param::K,
            "K",
            "sliding reaching gain, 1/s (sliding mode)",
            !pd,
        ),
        (
            Param::KpAtt,
            "Kp_att",
            "attitude proportional gain, 1/s² (PD)",
            pd,
        ),
        (
            Param::KdAtt,
            "Kd_att",
            "attitude derivative gain, 1/s (PD)",
            pd,
        ),
    ];
    for (param, label, hint, used) in gains {
        let Some(Value::Number(mut value)) = param.get(&state.edited) else {
            continue;
        };
        let travel = gain_travel(param);
        let hint = format!(
            "{hint}; slider {}–{} (log), far left = 0; type any value in 0–{}",
            fmt_num(travel.lo),
            fmt_num(travel.hi),
            fmt_num(travel.hi)
        );
        let spec = NumSpec {
            key: param.field(),
            label,
            hint: &hint,
            range: 0.0..=travel.hi,
            travel: Some(travel),
            warn: unstable
                && used
                && if named.is_empty() {
                    param != Param::Ki
                } else {
                    named.iter().any(|n| n == label)
                },
        };
        let changed = ui
            .add_enabled_ui(used, |ui| {
                number_row(ui, &mut state.panels, &mut state.status, &spec, &mut value)
            })
            .inner;
        if changed && let Some(c) = Change::number(param, value) {
            c.write_to(&mut state.edited);
        }
    }
}

/// The presets and "reset to scenario values".
pub(super) fn preset_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Presets");
    ui.horizontal_wrapped(|ui| {
        for p in PRESETS {
            let b = ui.button(p.name).on_hover_text(format!(
                "{}\n{}",
                p.description,
                p.sets.join("  ")
            ));
            note(state, format!("preset.{}", p.name), b.rect);
            if b.clicked() {
                state.apply_preset(p.name);
            }
        }
    });
    let rv = ui.button("Reset to scenario values");
    note(state, "reset_values", rv.rect);
    if rv.clicked() {
        state.reset_values();
    }
}

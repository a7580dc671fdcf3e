//! The Planner section: the MPC's weights and sensing radius.

use egui::RichText;

use super::number_row::{NumSpec, number_row};
use crate::gui::sliders::Travel;
use crate::gui::state::AppState;

/// The MPC's weights and sensing radius, when the scenario has a planner. The planner is
/// built with the flight, so these apply when the flight restarts (R or Reset).
pub(super) fn planner_controls(ui: &mut egui::Ui, state: &mut AppState) {
    let Some(cfg) = state.edited.planner.as_mut() else {
        ui.label(RichText::new("no planner in this scenario (fixed reference trajectory)").weak());
        return;
    };
    let specs: [(&str, &str, &str, f64, f64); 3] = [
        (
            "position_weight",
            "position w",
            "stage position cost Σ‖p_k − g‖², 1/m²",
            0.0,
            1e3,
        ),
        ("snap_weight", "snap w", "snap cost Σ‖s_k‖²", 0.0, 1e3),
        (
            "terminal_weight",
            "terminal w",
            "terminal position cost",
            0.0,
            1e6,
        ),
    ];
    for (key, label, hint, lo, hi) in specs {
        let value = match key {
            "position_weight" => &mut cfg.position_weight,
            "snap_weight" => &mut cfg.snap_weight,
            _ => &mut cfg.terminal_weight,
        };
        let spec = NumSpec {
            key,
            label,
            hint,
            range: lo..=hi,
            travel: Some(Travel::gain(hi * 1e-4, hi)),
            warn: false,
        };
        number_row(ui, &mut state.panels, &mut state.status, &spec, value);
    }
    let mut everything = cfg.sensing_radius_m.is_infinite();
    if ui
        .checkbox(&mut everything, "knows the whole world (sensing ∞)")
        .changed()
    {
        cfg.sensing_radius_m = if everything { f64::INFINITY } else { 5.0 };
    }
    if !everything {
        let spec = NumSpec {
            key: "sensing_radius",
            label: "sensing [m]",
            hint: "obstacles within this distance of the vehicle become known",
            range: 0.5..=100.0,
            travel: Some(Travel::log(0.5, 100.0)),
            warn: false,
        };
        number_row(
            ui,
            &mut state.panels,
            &mut state.status,
            &spec,
            &mut cfg.sensing_radius_m,
        );
    }
    let pending = state.loaded_planner_differs();
    let note = if pending {
        "changed: press R to replan with these"
    } else {
        "applied when the flight restarts (R)"
    };
    ui.label(RichText::new(note).weak());
}

//! The Scenario and Flight sections: the scenario picker, "open file", play / step /
//! reset, the time scale and where the flight stands.

use egui::{Color32, RichText};

use super::number_row::{NumSpec, number_row};
use super::{note, section};
use crate::gui::playback::TIME_SCALE_RANGE;
use crate::gui::sliders::Travel;
use crate::gui::state::AppState;

/// The scenario picker and "open file".
pub(super) fn scenario_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Scenario");
    let current = state
        .files
        .selected
        .and_then(|i| state.files.catalog.get(i))
        .map_or_else(|| state.loaded.origin.clone(), |s| s.label());
    let mut pick = None;
    egui::ComboBox::from_id_salt("squat-scenario")
        .selected_text(current)
        .width(ui.available_width() - 8.0)
        .show_ui(ui, |ui| {
            for (i, s) in state.files.catalog.iter().enumerate() {
                if ui
                    .selectable_label(state.files.selected == Some(i), s.label())
                    .clicked()
                {
                    pick = Some(i);
                }
            }
        });
    if let Some(i) = pick {
        state.select(i);
    }
    ui.horizontal(|ui| {
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.files.open_path)
                .hint_text("path/to/scenario.toml")
                .desired_width(ui.available_width() - 50.0),
        );
        let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if ui.button("Open").clicked() || enter {
            state.open_typed_path();
        }
    });
}

/// Play, step, reset, the time scale and where the flight stands.
pub(super) fn flight_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Flight");
    ui.horizontal(|ui| {
        let play = ui
            .button(if state.flight.playing {
                "Pause"
            } else {
                "Play"
            })
            .on_hover_text("Space");
        note(state, "play", play.rect);
        if play.clicked() {
            state.toggle_play();
        }
        if ui
            .button("Step")
            .on_hover_text(". (one controller period)")
            .clicked()
        {
            state.single_step();
        }
        let reset = ui
            .button("Reset")
            .on_hover_text("R: restart the flight with the current values");
        note(state, "reset", reset.rect);
        if reset.clicked() {
            state.reset_flight();
        }
    });
    let mut scale = state.flight.time_scale;
    let spec = NumSpec {
        key: "time_scale",
        label: "speed ×",
        hint: "sim seconds per real second",
        range: TIME_SCALE_RANGE.0..=TIME_SCALE_RANGE.1,
        travel: Some(Travel::log(TIME_SCALE_RANGE.0, TIME_SCALE_RANGE.1)),
        warn: false,
    };
    if number_row(ui, &mut state.panels, &mut state.status, &spec, &mut scale) {
        state.set_time_scale(scale);
    }
    let status = state.flight.flight_word();
    let color = if state.flight.failed() {
        Color32::from_rgb(200, 30, 30)
    } else {
        ui.visuals().text_color()
    };
    // Paused or stepping: the time to the millisecond (one controller period at 1 kHz).
    let t_text = if state.flight.playing && !state.flight.sim.is_finished() {
        format!("{:.2}", state.flight.sim.time())
    } else {
        format!("{:.3}", state.flight.sim.time())
    };
    ui.label(
        RichText::new(format!(
            "t = {t_text} / {:.1} s — {status}",
            state.flight.sim.duration_hint()
        ))
        .color(color),
    );
    if state.flight.sim.is_finished() && state.flight.changed_after_flight {
        ui.horizontal_wrapped(|ui| {
            ui.label(
                RichText::new("values changed after the flight ended:")
                    .color(Color32::from_rgb(190, 110, 0)),
            );
            let again = ui.button("Fly again (R)");
            note(state, "fly_again", again.rect);
            if again.clicked() {
                state.reset_flight();
            }
        });
    }
}

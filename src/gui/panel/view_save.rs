//! The Save, View and Compare sections: saving the scenario or the session, the 3-D view's
//! options, the run history with the A/B table, and the sweep.

use super::{note, section};
use crate::gui::state::AppState;
use squat_render::TrailColoring;

/// The scenario's name, "save as" and "save session".
pub(super) fn save_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Save as scenario");
    ui.horizontal(|ui| {
        ui.label("name");
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.edited.name)
                .hint_text("scenario name")
                .desired_width(ui.available_width() - 8.0),
        );
        note(state, "save_name", r.rect);
    });
    ui.horizontal(|ui| {
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.files.save_path)
                .desired_width(ui.available_width() - 50.0),
        );
        note(state, "save_path", r.rect);
        let s = ui.button("Save");
        note(state, "save", s.rect);
        if s.clicked() {
            state.save_as();
        }
    });
    ui.horizontal(|ui| {
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.files.session_path)
                .desired_width(ui.available_width() - 90.0),
        );
        note(state, "session_path", r.rect);
        let s = ui
            .button("Save session")
            .on_hover_text("this flight and every change as a storyboard: squat render it later");
        note(state, "save_session", s.rect);
        if s.clicked() {
            state.save_session();
        }
    });
}

/// The 3-D view's options.
pub(super) fn view_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "View");
    ui.horizontal(|ui| {
        if ui
            .checkbox(&mut state.view.follow, "follow drone")
            .on_hover_text("follow the drone; obstacles in front of it are drawn see-through")
            .changed()
        {
            state.story.camera = false;
        }
        if ui.button("Reset view").clicked() {
            state.reset_view();
            state.story.camera = false;
        }
    });
    ui.horizontal(|ui| {
        ui.label("trail:");
        ui.radio_value(&mut state.view.trail, TrailColoring::Speed, "speed");
        ui.radio_value(&mut state.view.trail, TrailColoring::Error, "error");
    });
    trail_legend(ui, state);
    ui_scale(ui);
    ui.horizontal(|ui| {
        ui.label("theme:");
        let before = state.view.theme;
        ui.radio_value(&mut state.view.theme, squat_render::Theme::Light, "light");
        ui.radio_value(&mut state.view.theme, squat_render::Theme::Dark, "dark");
        if state.view.theme != before {
            ui.ctx()
                .set_theme(crate::gui::view::egui_theme(state.view.theme));
        }
    });
    ui.checkbox(&mut state.view.see_through, "see-through obstacles");
    ui.checkbox(
        &mut state.panels.show_loops,
        "Loops panel (margins, poles, Bode)",
    );
    ui.horizontal(|ui| {
        ui.label("vehicle drawn");
        let current = squat_render::VehicleScale::ALL
            .iter()
            .find(|(v, _)| *v == state.view.vehicle_scale)
            .map_or("", |(_, l)| l);
        egui::ComboBox::from_id_salt("squat-vehicle-scale")
            .selected_text(current)
            .show_ui(ui, |ui| {
                for (v, label) in squat_render::VehicleScale::ALL {
                    ui.selectable_value(&mut state.view.vehicle_scale, v, label);
                }
            })
            .response
            .on_hover_text("display scale of the vehicle model only: the physics and the collision sphere keep their true size");
    });
    ui.checkbox(
        &mut state.view.show_collision_sphere,
        "collision sphere (true size)",
    );
    if state.flight.sim.scenario().sensors.is_some() || state.edited.sensors.is_some() {
        ui.horizontal_wrapped(|ui| {
            let c = ui
                .checkbox(&mut state.view.show_estimate, "estimated pose")
                .on_hover_text(
                    "the pose the controller reads (the estimate, after the latency), translucent teal, joined to the true one",
                );
            note(state, "view.estimate", c.rect);
            ui.add_enabled_ui(state.view.show_estimate, |ui| {
                egui::ComboBox::from_id_salt("squat-estimate-exaggeration")
                    .selected_text(format!("error ×{}", state.view.estimate_exaggeration))
                    .show_ui(ui, |ui| {
                        for k in crate::gui::view::ESTIMATE_EXAGGERATIONS {
                            ui.selectable_value(
                                &mut state.view.estimate_exaggeration,
                                k,
                                format!("error ×{k}"),
                            );
                        }
                    })
                    .response
                    .on_hover_text(
                        "draw the estimate this many times as far from the true pose as it is (position and attitude); the HUD's est. line gives the true error",
                    );
            });
        });
    }
    ui.horizontal(|ui| {
        ui.checkbox(&mut state.view.auto_render_scale, "auto");
        ui.add_enabled(
            !state.view.auto_render_scale,
            egui::Slider::new(&mut state.view.render_scale, 0.25..=1.0).text("3-D resolution"),
        );
    });
}

/// The run history with the A/B table, and the sweep.
pub(super) fn compare_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Compare");
    crate::gui::ab_runs::panel(
        ui,
        &mut state.ab,
        state.flight.sim.summary(),
        &mut state.panels.widget_rects,
    );

    let sweep = egui::CollapsingHeader::new("Sweep")
        .id_salt("squat-sweep")
        .show(ui, |ui| {
            crate::gui::sweep_panel::show(
                ui,
                &mut state.sweep,
                &state.edited,
                &mut state.panels.widget_rects,
            )
        });
    for action in sweep.body_returned.into_iter().flatten() {
        state.apply_sweep(action);
    }
    note(state, "sweep.header", sweep.header_response.rect);
}

/// What the trail's colours mean: the ramp from blue (0) through green and yellow to red,
/// over the flight's speed (0 to its fastest so far, at least 1 m/s) or its position error
/// (0 to [`squat_render::TRAIL_ERROR_SCALE_M`]), as `squat_render::trail` colours it.
fn trail_legend(ui: &mut egui::Ui, state: &mut AppState) {
    let (lo, hi) = match state.view.trail {
        TrailColoring::Speed => {
            let vmax = squat_render::trail_speed_scale(state.flight.sim.telemetry());
            ("0".to_string(), format!("{vmax:.1} m/s"))
        }
        TrailColoring::Error => (
            "0".to_string(),
            format!("{} m", squat_render::TRAIL_ERROR_SCALE_M),
        ),
        _ => return,
    };
    ui.horizontal(|ui| {
        ui.label(egui::RichText::new(lo).small());
        let (rect, r) = ui.allocate_exact_size(egui::vec2(90.0, 10.0), egui::Sense::hover());
        const N: usize = 12;
        for k in 0..N {
            let c = squat_render::palette::ramp((k as f64 + 0.5) / N as f64);
            let x0 = rect.left() + rect.width() * k as f32 / N as f32;
            let x1 = rect.left() + rect.width() * (k + 1) as f32 / N as f32;
            let seg = egui::Rect::from_x_y_ranges(x0..=x1, rect.y_range());
            ui.painter().rect_filled(
                seg,
                0.0,
                egui::Color32::from_rgb(
                    (c[0] * 255.0) as u8,
                    (c[1] * 255.0) as u8,
                    (c[2] * 255.0) as u8,
                ),
            );
        }
        state
            .panels
            .widget_rects
            .insert("trail.legend".into(), r.rect);
        ui.label(egui::RichText::new(hi).small());
    });
}

/// The UI scale (egui's zoom factor: text, widgets and panels together), by buttons rather
/// than a slider (a slider would move under the pointer as it rescales the panel); egui's
/// Ctrl + = / Ctrl + − / Ctrl + 0 do the same from the keyboard.
fn ui_scale(ui: &mut egui::Ui) {
    let z = ui.ctx().zoom_factor();
    ui.horizontal(|ui| {
        ui.label(format!("UI scale {:.0} %", z * 100.0))
            .on_hover_text("Ctrl + = / Ctrl + − / Ctrl + 0 (reset)");
        for (label, to) in [("-", z / 1.1), ("+", z * 1.1), ("100 %", 1.0)] {
            if ui.button(label).clicked() {
                ui.ctx().set_zoom_factor(to.clamp(0.5, 3.0));
            }
        }
    });
}

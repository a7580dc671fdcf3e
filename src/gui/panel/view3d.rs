//! Over the 3-D view: camera input (orbit, pan, zoom) and the HUD.

use egui::{Color32, RichText};

use crate::gui::state::AppState;
use squat_render::hud_from_frame;
use squat_render::overlay::hud;

/// Orbit (left drag), pan (right or middle drag) and zoom (wheel) on the 3-D view.
pub(super) fn camera_input(ui: &egui::Ui, response: &egui::Response, state: &mut AppState) {
    let h = response.rect.height().max(1.0) as f64;
    let d = response.drag_delta();
    let scroll = if response.hovered() {
        ui.input(|i| i.smooth_scroll_delta.y) as f64
    } else {
        0.0
    };
    if response.dragged() || scroll != 0.0 {
        // The user takes the camera over from a storyboard.
        state.story.camera = false;
    }
    if let Some(c) = state.directed_camera() {
        state.view.camera = c;
        state.view.follow =
            state.story_camera_mode() == Some(squat_core::flight::CameraMode::Follow);
    }
    if response.dragged_by(egui::PointerButton::Primary) {
        state
            .view
            .camera
            .orbit(-d.x as f64 * 0.008, d.y as f64 * 0.008);
    } else if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
    {
        state.view.camera.pan(-d.x as f64 / h, d.y as f64 / h);
        state.view.follow = false;
    }
    if scroll != 0.0 {
        state.view.camera.zoom((-scroll * 0.002).exp());
    }
    if state.view.follow && !state.story.camera {
        let p = state.shown_frame().state.p;
        state.view.camera.follow(p);
    }
}

/// The HUD over the 3-D view's top-left corner.
pub(super) fn hud_overlay(ui: &egui::Ui, rect: egui::Rect, state: &AppState) {
    let fill = crate::gui::viewport::overlay_fill(ui.visuals(), 210);
    egui::Area::new(egui::Id::unique("squat-gui-hud"))
        .fixed_pos(rect.min + egui::vec2(8.0, 8.0))
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            crate::gui::viewport::backdrop_frame(
                ui,
                rect,
                &state.view.backdrops,
                fill,
                4.0,
                6.0,
                |ui| {
                    hud(ui, &hud_from_frame(&state.shown_frame()));
                    let mono = |s: String| RichText::new(s).monospace();
                    ui.label(mono(format!(
                        "frame {:6.1} ms {:5.0} FPS",
                        state.frames.frame_ms,
                        state.frames.fps()
                    )));
                    if state.view.render_scale < 1.0 {
                        ui.label(
                            mono(format!(
                                "3-D at {:.0} % resolution",
                                state.view.render_scale * 100.0
                            ))
                            .weak(),
                        );
                    }
                    let status = state.flight_status();
                    if state.flight.failed() {
                        ui.label(
                            RichText::new(status)
                                .strong()
                                .color(Color32::from_rgb(220, 20, 20)),
                        );
                    }
                },
            );
        });
}

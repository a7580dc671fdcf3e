//! The GUI's egui code as ordinary functions over [`AppState`]: the control panel, the
//! plots, the HUD, camera input and keyboard shortcuts. The 3-D view itself is painted by a
//! caller-supplied function, so all of this runs on a plain `egui::Context` in tests.
//!
//! Rooms: this file holds the window ([`show`]), the control panel's order of sections
//! ([`controls`]), the status line and the shortcuts; one file per group of sections:
//! - `number_row`: the slider-with-entry row every section uses ([`fmt_num`], [`parse_number`]);
//! - `flight`: Scenario and Flight (picker, open, play / step / reset, speed);
//! - `gains`: Controller and Presets;
//! - `disturbances`: model error, wind, sensor noise, latency, motor lag;
//! - `planner`: the MPC's weights and sensing radius;
//! - `view_save`: Save, View and Compare (A/B runs, sweep);
//! - `plot_panel`: the right-hand plots ([`plots`]);
//! - `view3d`: camera input and the HUD over the 3-D view.

use egui::{Color32, RichText};

use super::loops_panel;
use super::state::AppState;

mod disturbances;
mod flight;
mod gains;
mod number_row;
mod planner;
mod plot_panel;
mod view3d;
mod view_save;

pub use number_row::{fmt_num, fmt_si, parse_number};
pub use planner::uncovered_disturbances;
pub use plot_panel::plots;

/// The control panel: scenario, flight, controller, disturbances, presets, saving, view.
fn controls(ui: &mut egui::Ui, state: &mut AppState) {
    ui.heading("SQuAT");
    ui.label(RichText::new(&state.edited.name).strong());
    super::story_panel::act_controls(ui, state);
    flight::scenario_controls(ui, state);
    flight::flight_controls(ui, state);
    gains::controller_controls(ui, state);
    gains::preset_controls(ui, state);
    disturbances::disturbance_controls(ui, state);
    section(ui, "Planner");
    planner::planner_controls(ui, state);
    view_save::save_controls(ui, state);
    view_save::view_controls(ui, state);
    view_save::compare_controls(ui, state);
}

/// Warning colour (unstable loop, failed flight).
pub(super) const WARN: Color32 = Color32::from_rgb(200, 30, 30);

/// Rows of the status line, fixed (see [`status_line`]).
const STATUS_ROWS: usize = 2;

/// The status line, at the top of the panel above the scrolled controls, so a message (a
/// file that does not open, a refused value) is always in view.
fn status_line(ui: &mut egui::Ui, state: &mut AppState) {
    let (text, c) = match &state.status {
        Some(s) if s.is_error => (s.text.as_str(), WARN),
        Some(s) => (s.text.as_str(), ui.visuals().weak_text_color()),
        None => ("ready", ui.visuals().weak_text_color()),
    };
    // Always two rows high, whatever the message: a message that changes length must not
    // move the controls below it under the mouse. Longer text ends in "…", whole on hover.
    let font = egui::TextStyle::Body.resolve(ui.style());
    let row_h = ui.fonts_mut(|f| f.row_height(&font));
    let width = ui.available_width();
    let mut job = egui::text::LayoutJob::simple(text.to_owned(), font, c, width);
    job.wrap.max_rows = STATUS_ROWS;
    job.wrap.overflow_character = Some('…');
    let galley = ui.painter().layout_job(job);
    let (rect, r) = ui.allocate_exact_size(
        egui::vec2(width, STATUS_ROWS as f32 * row_h),
        egui::Sense::hover(),
    );
    let elided = galley.elided;
    ui.painter().galley(rect.min, galley, c);
    if elided {
        r.on_hover_text(text);
    }
    note(state, "status", rect);
    ui.separator();
}

/// Remember where widget `name` was drawn (the tests find widgets by name).
pub(super) fn note(state: &mut AppState, name: impl Into<String>, rect: egui::Rect) {
    state.panels.widget_rects.insert(name.into(), rect);
}

pub(super) fn section(ui: &mut egui::Ui, title: &str) {
    ui.add_space(4.0);
    ui.separator();
    ui.label(RichText::new(title).strong());
}

/// Keyboard shortcuts (ignored while a text field has the keyboard): Space play/pause,
/// R reset (while a storyboard plays: the act again from its start), `.` single step,
/// PgUp / PgDn the previous / next act.
fn shortcuts(ctx: &egui::Context, state: &mut AppState) {
    if ctx.egui_wants_keyboard_input() {
        return;
    }
    let (space, r, dot, up, down) = ctx.input(|i| {
        (
            i.key_pressed(egui::Key::Space),
            i.key_pressed(egui::Key::R),
            i.key_pressed(egui::Key::Period),
            i.key_pressed(egui::Key::PageUp),
            i.key_pressed(egui::Key::PageDown),
        )
    });
    if space {
        state.toggle_play();
    }
    if r {
        if state.story.act().is_some() {
            state.step_act(0);
        } else {
            state.reset_flight();
        }
    }
    if up {
        state.step_act(-1);
    }
    if down {
        state.step_act(1);
    }
    if dot {
        state.single_step();
    }
}

/// Widths of the side panels for a window `width` points wide.
fn panel_widths(width: f32) -> (f32, f32) {
    (
        (width * 0.23).clamp(170.0, 300.0),
        (width * 0.27).clamp(150.0, 380.0),
    )
}

/// The whole window: controls on the left, plots on the right, the 3-D view in the middle
/// (painted by `paint_view` into the rect it is given) with the HUD over it.
pub fn show(
    ui: &mut egui::Ui,
    state: &mut AppState,
    paint_view: &mut dyn FnMut(&mut egui::Ui, egui::Rect, &AppState),
) {
    shortcuts(ui.ctx(), state);
    super::timeline::keys(ui.ctx(), state);
    state.view.backdrops.clear();
    let (left_w, right_w) = panel_widths(ui.available_width());
    // The panels paint no background of their own: the window's clear colour is the panel
    // colour (see `app`). Big filled rectangles are what a software rasteriser pays for.
    let frame = egui::Frame::side_top_panel(ui.style()).fill(Color32::TRANSPARENT);
    egui::Panel::left("squat-controls")
        .exact_size(left_w)
        .resizable(false)
        .frame(frame)
        .show(ui, |ui| {
            status_line(ui, state);
            egui::ScrollArea::vertical().show(ui, |ui| controls(ui, state));
        });
    egui::Panel::right("squat-plots")
        .exact_size(right_w)
        .resizable(false)
        .frame(frame)
        .show(ui, |ui| plots(ui, state));
    egui::CentralPanel::no_frame().show(ui, |ui| {
        let full = ui.available_rect_before_wrap();
        let bar_h = super::timeline::BAR_HEIGHT.min(full.height() * 0.3);
        let rect = egui::Rect::from_min_max(full.min, egui::pos2(full.max.x, full.max.y - bar_h));
        let bar = egui::Rect::from_min_max(egui::pos2(full.min.x, rect.max.y), full.max);
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        note(state, "view", rect);
        state.view.view_aspect = (rect.width() / rect.height().max(1.0)) as f64;
        if state.view.reframe {
            state.reset_view();
        }
        view3d::camera_input(ui, &response, state);
        paint_view(ui, rect, state);
        view3d::hud_overlay(ui, rect, state);
        loops_panel::overlay(ui, rect, state);
        super::timeline::bar(ui, bar, state);
        let captions = state.story_captions();
        if !captions.is_empty() {
            let size = [rect.width().max(1.0) as u32, rect.height().max(1.0) as u32];
            let vehicle = state
                .view
                .camera
                .project(&state.shown_frame().state.p, size)
                .map(|[x, y]| rect.min + egui::vec2(x as f32, y as f32));
            ui.scope_builder(egui::UiBuilder::new().max_rect(rect), |ui| {
                squat_render::captions::captions_ui(ui, &captions, vehicle);
            });
        }
    });
}

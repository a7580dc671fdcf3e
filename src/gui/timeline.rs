//! The timeline bar under the 3-D view: the recorded flight from 0 to now, a marker for
//! every event (hover: what changed), drag to scrub, replay the recording forwards or
//! backwards, "Fly from here", and the keys (←/→ step, Home/End).

use egui::{Color32, Pos2, Rect, RichText, Sense, Stroke, vec2};

use super::state::AppState;

/// Height of the bar with its buttons, points.
pub const BAR_HEIGHT: f32 = 44.0;

/// Playback speeds offered for replaying the recording (× real time; negative: backwards).
pub const REPLAY_SPEEDS: [f64; 4] = [0.25, 0.5, 1.0, 2.0];

fn x_of(rect: Rect, t: f64, end: f64) -> f32 {
    rect.left() + rect.width() * (t / end.max(1e-9)).clamp(0.0, 1.0) as f32
}

/// Draw the bar in `rect` and handle its input.
pub fn bar(ui: &mut egui::Ui, rect: Rect, state: &mut AppState) {
    let strip = Rect::from_min_max(
        rect.min + vec2(8.0, 4.0),
        Pos2::new(rect.max.x - 8.0, rect.min.y + 18.0),
    );
    let end = state.flight.sim.time();
    let period = state.flight.sim.period();
    let response = ui.allocate_rect(strip, Sense::click_and_drag());
    state.panels.widget_rects.insert("timeline".into(), strip);
    let painter = ui.painter_at(rect);
    painter.rect_filled(strip, 0.0, Color32::from_gray(215));
    let shown_t = state.shown_time();
    painter.rect_filled(
        Rect::from_min_max(strip.min, Pos2::new(x_of(strip, shown_t, end), strip.max.y)),
        0.0,
        Color32::from_rgb(150, 180, 230),
    );
    // Event markers, with the one under the pointer described.
    let mut hovered: Option<String> = None;
    let pointer = response.hover_pos();
    for e in &state.flight.sim.history().events {
        let t = e.step as f64 * period;
        let x = x_of(strip, t, end);
        let color = if e.action.changes_flight() {
            Color32::from_rgb(200, 60, 40)
        } else {
            Color32::from_rgb(70, 70, 70)
        };
        painter.line_segment(
            [
                Pos2::new(x, strip.top() - 2.0),
                Pos2::new(x, strip.bottom() + 2.0),
            ],
            Stroke::new(2.0, color),
        );
        if pointer.is_some_and(|p| (p.x - x).abs() <= 4.0) {
            hovered = Some(format!("t = {t:.3} s: {}", e.action.describe()));
        }
    }
    let cx = x_of(strip, shown_t, end);
    painter.line_segment(
        [
            Pos2::new(cx, strip.top() - 3.0),
            Pos2::new(cx, strip.bottom() + 3.0),
        ],
        Stroke::new(2.5, Color32::from_rgb(20, 40, 120)),
    );
    state.panels.timeline_hover.clone_from(&hovered);
    if let Some(text) = hovered {
        response.clone().on_hover_text(text);
    }
    if (response.dragged() || response.clicked())
        && let Some(p) = response.interact_pointer_pos()
        && end > 0.0
    {
        let f = ((p.x - strip.left()) / strip.width().max(1.0)).clamp(0.0, 1.0) as f64;
        state.scrub_to_time(f * end);
    }
    // Buttons under the strip.
    let row = Rect::from_min_max(Pos2::new(rect.min.x + 8.0, strip.max.y + 4.0), rect.max);
    ui.scope_builder(egui::UiBuilder::new().max_rect(row), |ui| {
        ui.horizontal(|ui| {
            let live = state.replay.scrub.is_none();
            let label = if live {
                format!("live  t = {end:.2} s")
            } else {
                format!("viewing t = {shown_t:.3} s of {end:.2} s")
            };
            ui.label(RichText::new(label).monospace());
            let r = ui.button("<<").on_hover_text("replay the recording backwards");
            state.panels.widget_rects.insert("replay_back".into(), r.rect);
            if r.clicked() {
                state.start_replay(-state.replay.speed);
            }
            let r = ui.button(">>").on_hover_text("replay the recording");
            state.panels.widget_rects.insert("replay_fwd".into(), r.rect);
            if r.clicked() {
                state.start_replay(state.replay.speed);
            }
            egui::ComboBox::from_id_salt("replay-speed")
                .width(56.0)
                .selected_text(format!("{}×", state.replay.speed))
                .show_ui(ui, |ui| {
                    for s in REPLAY_SPEEDS {
                        ui.selectable_value(&mut state.replay.speed, s, format!("{s}×"));
                    }
                });
            let r = ui
                .add_enabled(!live, egui::Button::new("Fly from here"))
                .on_hover_text("restart from the viewed time with the values now in the panel; the old flight stays in the run history");
            state.panels.widget_rects.insert("fly_from_here".into(), r.rect);
            if r.clicked() {
                state.fly_from_here();
            }
            let r = ui.add_enabled(!live, egui::Button::new("Live"));
            state.panels.widget_rects.insert("live".into(), r.rect);
            if r.clicked() {
                state.go_live();
            }
        });
    });
}

/// ←/→ step one controller period through the recording (Shift: 0.1 s), Home/End jump to
/// its ends. Ignored while a text field has the keyboard.
pub fn keys(ctx: &egui::Context, state: &mut AppState) {
    if ctx.egui_wants_keyboard_input() {
        return;
    }
    let (left, right, home, end, shift) = ctx.input(|i| {
        (
            i.key_pressed(egui::Key::ArrowLeft),
            i.key_pressed(egui::Key::ArrowRight),
            i.key_pressed(egui::Key::Home),
            i.key_pressed(egui::Key::End),
            i.modifiers.shift,
        )
    });
    let per = if shift {
        (0.1 / state.flight.sim.period()).round().max(1.0) as i64
    } else {
        1
    };
    if left {
        state.scrub_by(-per);
    }
    if right {
        state.scrub_by(per);
    }
    if home {
        state.scrub_to_step(0);
    }
    if end {
        state.go_live();
    }
}

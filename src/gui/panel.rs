//! The GUI's egui code as ordinary functions over [`AppState`]: the control panel, the
//! plots, the HUD, camera input and keyboard shortcuts. The 3-D view itself is painted by a
//! caller-supplied function, so all of this runs on a plain `egui::Context` in tests.

use std::ops::RangeInclusive;

use egui::{Color32, RichText};

use super::loops_panel;
use super::playback::TIME_SCALE_RANGE;
use super::plots::{seed_plots, solve_time_plot, window_rows};
use super::sliders::{self, Travel, gain_travel};
use super::state::{AppState, Status};
use squat_core::control::ControllerKind;
use squat_core::flight::{Change, Param, Value};
use squat_core::scenario::PRESETS;
use squat_render::TrailColoring;
use squat_render::hud_from_frame;
use squat_render::overlay::hud;

/// Rows handed to the plots at most (60 s at 2 kHz); they draw at most
/// [`squat_render::overlay::MAX_PLOT_POINTS`] points per line of them.
const MAX_PLOT_ROWS: usize = 120_000;

/// Format a number for an entry field: up to six significant digits, so typed values keep
/// their precision (12.3456 stays 12.3456), trailing zeros dropped.
pub fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-4..1e7).contains(&a) {
        return format!("{x:.5e}")
            .replace("0e", "e")
            .replace(".0000e", "e")
            .to_string();
    }
    let digits = (5 - a.log10().floor() as i32).clamp(0, 9) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Parse a typed value: finite numbers only, clamped into `range`. Returns the value and
/// whether it was clamped, or why it was refused.
pub fn parse_number(text: &str, range: &RangeInclusive<f64>) -> Result<(f64, bool), String> {
    let t = text.trim();
    let x: f64 = t.parse().map_err(|_| format!("`{t}` is not a number"))?;
    if !x.is_finite() {
        return Err(format!("`{t}` is not a finite number"));
    }
    let c = x.clamp(*range.start(), *range.end());
    Ok((c, c != x))
}

/// What a numeric row edits.
struct NumSpec<'a> {
    key: &'a str,
    label: &'a str,
    hint: &'a str,
    range: RangeInclusive<f64>,
    /// Logarithmic travel ([`sliders::Travel`]); `None`: a linear slider over `range`.
    travel: Option<Travel>,
    /// Draw the row in the warning colour (the loop is unstable).
    warn: bool,
}

/// A labelled slider with a typed entry beside it. The slider clamps; the entry accepts
/// finite numbers only (clamped into range, refusals reported in `status`). Returns whether
/// the value changed.
fn number_row(
    ui: &mut egui::Ui,
    texts: &mut std::collections::BTreeMap<String, String>,
    rects: &mut std::collections::BTreeMap<String, egui::Rect>,
    status: &mut Option<Status>,
    spec: &NumSpec<'_>,
    value: &mut f64,
) -> bool {
    let before = *value;
    if !value.is_finite() {
        *value = *spec.range.start();
    }
    ui.horizontal(|ui| {
        let mut label = RichText::new(spec.label);
        if spec.warn {
            label = label.color(WARN);
            let v = ui.visuals_mut();
            v.selection.bg_fill = WARN;
            v.widgets.inactive.bg_fill = WARN.gamma_multiply(0.6);
            v.widgets.inactive.fg_stroke.color = WARN;
        }
        ui.add_sized([56.0, 18.0], egui::Label::new(label).truncate())
            .on_hover_text(spec.hint);
        let id = egui::Id::unique(("squat-num", spec.key));
        let text_w = 56.0;
        ui.spacing_mut().slider_width = (ui.available_width() - text_w - 8.0).max(40.0);
        let slider = match &spec.travel {
            Some(t) => sliders::slider(ui, t, value),
            None => ui.add(
                egui::Slider::new(value, spec.range.clone())
                    .show_value(false)
                    .clamping(egui::SliderClamping::Always),
            ),
        };
        let slider = if spec.warn {
            slider.on_hover_text(
                "the loop analysis predicts a failing flight with this value: unstable, saturating or chattering (see Loops)",
            )
        } else {
            slider.on_hover_text(spec.hint)
        };
        rects.insert(format!("{}.slider", spec.key), slider.rect);
        let focused_before = ui.memory(|m| m.has_focus(id));
        let text = texts.entry(spec.key.to_string()).or_default();
        if !focused_before {
            *text = fmt_num(*value);
        }
        let edit = ui.add(
            egui::TextEdit::singleline(text)
                .id(id)
                .desired_width(text_w),
        );
        rects.insert(format!("{}.text", spec.key), edit.rect);
        // Leaving the field without editing it keeps the exact value (the text is rounded).
        if edit.lost_focus() && *text != fmt_num(*value) {
            match parse_number(text, &spec.range) {
                Ok((x, clamped)) => {
                    *value = x;
                    if clamped {
                        *status = Some(Status {
                            text: format!("{}: clamped to {}", spec.label, fmt_num(x)),
                            is_error: false,
                        });
                    }
                }
                Err(e) => {
                    *status = Some(Status {
                        text: format!("{}: {e}; kept {}", spec.label, fmt_num(*value)),
                        is_error: true,
                    });
                }
            }
            *text = fmt_num(*value);
        }
    });
    *value != before
}

/// The control panel: scenario, flight, controller, disturbances, presets, saving, view.
pub fn controls(ui: &mut egui::Ui, state: &mut AppState) {
    ui.heading("SQuAT");
    ui.label(RichText::new(&state.edited.name).strong());
    super::story_panel::act_controls(ui, state);
    scenario_controls(ui, state);
    flight_controls(ui, state);
    controller_controls(ui, state);
    preset_controls(ui, state);
    disturbance_controls(ui, state);
    section(ui, "Planner");
    planner_controls(ui, state);
    save_controls(ui, state);
    view_controls(ui, state);
    compare_controls(ui, state);
}

/// The scenario picker and "open file".
fn scenario_controls(ui: &mut egui::Ui, state: &mut AppState) {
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
fn flight_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Flight");
    ui.horizontal(|ui| {
        let play = ui
            .button(if state.flight.playing {
                "Pause"
            } else {
                "Play"
            })
            .on_hover_text("Space");
        state.panels.widget_rects.insert("play".into(), play.rect);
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
        state.panels.widget_rects.insert("reset".into(), reset.rect);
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
    if number_row(
        ui,
        &mut state.panels.field_text,
        &mut state.panels.widget_rects,
        &mut state.status,
        &spec,
        &mut scale,
    ) {
        state.set_time_scale(scale);
    }
    let status = state.flight_status();
    let color = if state.flight.sim.is_finished() && status != "completed" {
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
            state
                .panels
                .widget_rects
                .insert("fly_again".into(), again.rect);
            if again.clicked() {
                state.reset_flight();
            }
        });
    }
}

/// The controller law, feed-forward and gains (those of the other law disabled, warned
/// when the loop is unstable).
fn controller_controls(ui: &mut egui::Ui, state: &mut AppState) {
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
    let unstable = loops_panel::report(ui.ctx(), state).is_some_and(|r| r.0.verdict.fails());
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
            warn: unstable && used && param != Param::Ki,
        };
        let changed = ui
            .add_enabled_ui(used, |ui| {
                number_row(
                    ui,
                    &mut state.panels.field_text,
                    &mut state.panels.widget_rects,
                    &mut state.status,
                    &spec,
                    &mut value,
                )
            })
            .inner;
        if changed && let Some(c) = Change::number(param, value) {
            c.write_to(&mut state.edited);
        }
    }
}

/// The presets and "reset to scenario values".
fn preset_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Presets");
    ui.horizontal_wrapped(|ui| {
        for p in PRESETS {
            let b = ui.button(p.name).on_hover_text(format!(
                "{}\n{}",
                p.description,
                p.sets.join("  ")
            ));
            state
                .panels
                .widget_rects
                .insert(format!("preset.{}", p.name), b.rect);
            if b.clicked() {
                state.apply_preset(p.name);
            }
        }
    });
    let rv = ui.button("Reset to scenario values");
    state
        .panels
        .widget_rects
        .insert("reset_values".into(), rv.rect);
    if rv.clicked() {
        state.reset_values();
    }
}

/// The model error, the wind, and the real vehicle's sensor noise, latency and motor lag.
fn disturbance_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Disturbances");
    let mut pct = state.edited.sim.model_error * 100.0;
    let spec = NumSpec {
        key: "model_error",
        label: "model %",
        hint: "model error e in %: true mass and inertia = (1 + e) × what the controller assumes",
        range: -50.0..=100.0,
        travel: None,
        warn: false,
    };
    if number_row(
        ui,
        &mut state.panels.field_text,
        &mut state.panels.widget_rects,
        &mut state.status,
        &spec,
        &mut pct,
    ) {
        state.edited.sim.model_error = pct / 100.0;
    }
    for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let key = format!("wind_{axis}");
        let label = format!("wind {axis}");
        let v = &state.edited.vehicle;
        let hint = format!(
            "constant wind force along this world axis, N (the vehicle weighs {} N)",
            fmt_num((v.mass * v.gravity * 1e3).round() / 1e3)
        );
        let spec = NumSpec {
            key: &key,
            label: &label,
            hint: &hint,
            range: -3.0..=3.0,
            travel: None,
            warn: false,
        };
        let w = &mut state.edited.sim.wind[i];
        number_row(
            ui,
            &mut state.panels.field_text,
            &mut state.panels.widget_rects,
            &mut state.status,
            &spec,
            w,
        );
    }
    real_vehicle_controls(ui, state);
}

/// One live value of the real vehicle as the panel edits it: shown in `scale` × the
/// scenario's SI unit, over `range` (in the shown unit).
struct RealRow {
    param: Param,
    label: &'static str,
    hint: &'static str,
    scale: f64,
    range: RangeInclusive<f64>,
}

/// The rows for `[sensors]` (noise densities, position noise, latency), the scenario's key
/// of each in its hint. The ranges run from 0 to a few times the Crazyflie's values.
const SENSOR_ROWS: [RealRow; 4] = [
    RealRow {
        param: Param::GyroNoiseDensity,
        label: "gyro",
        hint: "gyro white-noise density, mrad/s/√Hz (sensors.gyro_noise_density; a Crazyflie's BMI088: 0.244)",
        scale: 1e3,
        range: 0.0..=1.0,
    },
    RealRow {
        param: Param::AccelNoiseDensity,
        label: "accel",
        hint: "accelerometer white-noise density, mm/s²/√Hz (sensors.accel_noise_density; a Crazyflie's BMI088: 1.72)",
        scale: 1e3,
        range: 0.0..=10.0,
    },
    RealRow {
        param: Param::PositionNoise,
        label: "pos noise",
        hint: "motion-capture position noise, mm per axis, 1σ (sensors.position_noise_m; Vicon-like: 0.5)",
        scale: 1e3,
        range: 0.0..=2.5,
    },
    RealRow {
        param: Param::Latency,
        label: "latency",
        hint: "measurement-to-command delay, ms (sensors.latency_s), rounded to whole controller periods; see the delay margin in Loops",
        scale: 1e3,
        range: 0.0..=50.0,
    },
];

/// The row for the rotors' motor lag.
const MOTOR_ROW: RealRow = RealRow {
    param: Param::MotorTimeConstant,
    label: "motor τ",
    hint: "motor time constant, ms (vehicle.motor_time_constant_s): each rotor's speed follows its command as a first-order lag (a Crazyflie: 72)",
    scale: 1e3,
    range: 0.0..=150.0,
};

/// Sensor noise, latency and the motor time constant, when the edited scenario models
/// them (`[sensors]`, rotors): live, like the wind.
fn real_vehicle_controls(ui: &mut egui::Ui, state: &mut AppState) {
    let rotors = state.edited.rotor_params().is_some();
    let sensors = state.edited.sensors.is_some();
    if !(rotors || sensors) {
        return;
    }
    let units = match (sensors, rotors) {
        (true, true) => {
            "real vehicle: gyro in mrad/s/√Hz, accel in mm/s²/√Hz, pos noise in mm, latency and motor τ in ms"
        }
        (true, false) => {
            "real vehicle: gyro in mrad/s/√Hz, accel in mm/s²/√Hz, pos noise in mm, latency in ms"
        }
        _ => "real vehicle: motor τ in ms",
    };
    ui.add_space(2.0);
    ui.add(egui::Label::new(RichText::new(units).weak()).wrap());
    let mut rows: Vec<&RealRow> = Vec::new();
    if sensors {
        rows.extend(&SENSOR_ROWS);
    }
    if rotors {
        rows.push(&MOTOR_ROW);
    }
    // The latency's row ends at the limit on it (whole controller periods).
    let latency_max_ms =
        1e3 * squat_core::limits::LATENCY_PERIODS.max as f64 / state.edited.sim.controller_rate_hz;
    for row in rows {
        // Left out, the motor time constant is 0: speeds follow at once.
        let si = match row.param.get(&state.edited) {
            Some(Value::Number(x)) => x,
            _ => 0.0,
        };
        let range = if row.param == Param::Latency {
            *row.range.start()..=row.range.end().min(latency_max_ms)
        } else {
            row.range.clone()
        };
        let spec = NumSpec {
            key: row.param.key(),
            label: row.label,
            hint: row.hint,
            range,
            travel: None,
            warn: false,
        };
        let mut shown = si * row.scale;
        if number_row(
            ui,
            &mut state.panels.field_text,
            &mut state.panels.widget_rects,
            &mut state.status,
            &spec,
            &mut shown,
        ) && let Some(c) = Change::number(row.param, shown / row.scale)
        {
            c.write_to(&mut state.edited);
        }
    }
}

/// The scenario's name, "save as" and "save session".
fn save_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Save as scenario");
    ui.horizontal(|ui| {
        ui.label("name");
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.edited.name)
                .hint_text("scenario name")
                .desired_width(ui.available_width() - 8.0),
        );
        state.panels.widget_rects.insert("save_name".into(), r.rect);
    });
    ui.horizontal(|ui| {
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.files.save_path)
                .desired_width(ui.available_width() - 50.0),
        );
        state.panels.widget_rects.insert("save_path".into(), r.rect);
        let s = ui.button("Save");
        state.panels.widget_rects.insert("save".into(), s.rect);
        if s.clicked() {
            state.save_as();
        }
    });
    ui.horizontal(|ui| {
        let r = ui.add(
            egui::TextEdit::singleline(&mut state.files.session_path)
                .desired_width(ui.available_width() - 90.0),
        );
        state
            .panels
            .widget_rects
            .insert("session_path".into(), r.rect);
        let s = ui
            .button("Save session")
            .on_hover_text("this flight and every change as a storyboard: squat render it later");
        state
            .panels
            .widget_rects
            .insert("save_session".into(), s.rect);
        if s.clicked() {
            state.save_session();
        }
    });
}

/// The 3-D view's options.
fn view_controls(ui: &mut egui::Ui, state: &mut AppState) {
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
            state
                .panels
                .widget_rects
                .insert("view.estimate".into(), c.rect);
            ui.add_enabled_ui(state.view.show_estimate, |ui| {
                egui::ComboBox::from_id_salt("squat-estimate-exaggeration")
                    .selected_text(format!("error ×{}", state.view.estimate_exaggeration))
                    .show_ui(ui, |ui| {
                        for k in super::view::ESTIMATE_EXAGGERATIONS {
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
fn compare_controls(ui: &mut egui::Ui, state: &mut AppState) {
    section(ui, "Compare");
    super::ab_runs::panel(
        ui,
        &mut state.ab,
        state.flight.sim.summary(),
        &mut state.panels.widget_rects,
    );

    let sweep = egui::CollapsingHeader::new("Sweep")
        .id_salt("squat-sweep")
        .show(ui, |ui| {
            super::sweep_panel::show(
                ui,
                &mut state.sweep,
                &state.edited,
                &mut state.panels.widget_rects,
            )
        });
    for action in sweep.body_returned.into_iter().flatten() {
        state.apply_sweep(action);
    }
    state
        .panels
        .widget_rects
        .insert("sweep.header".into(), sweep.header_response.rect);
}

/// Warning colour (unstable loop, failed flight).
const WARN: Color32 = Color32::from_rgb(200, 30, 30);

/// Rows of the status line, fixed (see [`status_line`]).
const STATUS_ROWS: usize = 2;

/// The status line, at the top of the panel above the scrolled controls, so a message (a
/// file that does not open, a refused value) is always in view.
pub fn status_line(ui: &mut egui::Ui, state: &mut AppState) {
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
    state.panels.widget_rects.insert("status".into(), rect);
    ui.separator();
}

/// The MPC's weights and sensing radius, when the scenario has a planner. The planner is
/// built with the flight, so these apply when the flight restarts (R or Reset).
fn planner_controls(ui: &mut egui::Ui, state: &mut AppState) {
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
        number_row(
            ui,
            &mut state.panels.field_text,
            &mut state.panels.widget_rects,
            &mut state.status,
            &spec,
            value,
        );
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
            &mut state.panels.field_text,
            &mut state.panels.widget_rects,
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

fn section(ui: &mut egui::Ui, title: &str) {
    ui.add_space(4.0);
    ui.separator();
    ui.label(RichText::new(title).strong());
}

/// The plots: the seeds' four over a rolling window, plus MPC solve times with a planner.
pub fn plots(ui: &mut egui::Ui, state: &mut AppState) {
    let log_id = egui::Id::unique("squat-plots-log");
    let comp_id = egui::Id::unique("squat-plots-components");
    let (mut log, mut comp) = ui.data(|d| {
        (
            d.get_temp::<bool>(log_id).unwrap_or(false),
            d.get_temp::<bool>(comp_id).unwrap_or(false),
        )
    });
    // Narrow windows (960 px) leave the plots panel about 260 px: the rows wrap and the
    // slider shrinks instead of pushing the panel's content out of view.
    ui.horizontal_wrapped(|ui| {
        ui.spacing_mut().slider_width = (ui.available_width() - 170.0).clamp(40.0, 100.0);
        ui.label("window");
        ui.add(
            egui::Slider::new(&mut state.panels.plot_window_s, 1.0..=60.0)
                .suffix(" s")
                .logarithmic(true),
        );
        let mut paused = state.panels.plots_frozen_at.is_some();
        if ui.checkbox(&mut paused, "pause").changed() {
            state.panels.plots_frozen_at = paused.then(|| state.flight.sim.time());
        }
    });
    ui.horizontal_wrapped(|ui| {
        let l = ui
            .checkbox(&mut log, "log errors")
            .on_hover_text("position and attitude error on a log10 scale");
        state.panels.widget_rects.insert("plots.log".into(), l.rect);
        let c = ui
            .checkbox(&mut comp, "x/y/z")
            .on_hover_text("errors per axis: x, y, z; roll, pitch, yaw");
        state
            .panels
            .widget_rects
            .insert("plots.components".into(), c.rect);
        ui.label(
            RichText::new("drag: pan · double-click: reset")
                .weak()
                .small(),
        );
    });
    ui.data_mut(|d| {
        d.insert_temp(log_id, log);
        d.insert_temp(comp_id, comp);
    });
    let end = state.plot_end();
    // Every row of the window (bounded by the window: at most 60 s of steps); the plots
    // decimate by min/max per bucket.
    let mut live_cache = std::mem::take(&mut state.panels.plot_rows);
    let mut ghost_cache = std::mem::take(&mut state.panels.ghost_plot_rows);
    let all_rows = live_cache.rows(state.flight.flight_generation, state.flight.sim.telemetry());
    let rows = window_rows(all_rows, end, state.panels.plot_window_s, MAX_PLOT_ROWS);
    let stats = state.flight.sim.planner_stats();
    let n_plots = if stats.is_some() { 5.0 } else { 4.0 };
    let h = ((ui.available_height() - n_plots * 20.0 - 18.0) / n_plots).max(40.0);
    ui.spacing_mut().item_spacing.y = 2.0;
    let x0 = (end - state.panels.plot_window_s).max(0.0);
    let x = [x0, x0 + state.panels.plot_window_s];
    let pinned = state.ab.pinned.unwrap_or(0) as u64;
    let ghost = state.ghost_run().map(|r| {
        // A run's history never changes: the pinned index and its length name it.
        let key = (pinned << 40) | r.history.samples.len() as u64;
        let s = ghost_cache.rows(key, &r.history.samples);
        let lo = s.partition_point(|x| x.t_s <= end - state.panels.plot_window_s);
        let hi = s.partition_point(|x| x.t_s <= end).max(lo);
        &s[lo..hi]
    });
    let extras = squat_render::overlay::PlotExtras {
        ghost,
        labels: None,
        cursor_s: state.replay.scrub.map(|_| state.shown_time()),
    };
    let rects = seed_plots(ui, &rows, x, h, log, comp, &extras);
    drop(rows);
    state.panels.plot_rows = live_cache;
    state.panels.ghost_plot_rows = ghost_cache;
    for (name, r) in ["pos", "att", "moment", "thrust"].iter().zip(rects) {
        state.panels.widget_rects.insert(format!("plot.{name}"), r);
    }
    let stats = state.flight.sim.planner_stats();
    if let Some(stats) = stats {
        let budget_ms = state
            .flight
            .sim
            .scenario()
            .planner
            .as_ref()
            .map_or(0.0, |p| p.solve_budget_s * 1e3);
        solve_time_plot(ui, &stats.solve_t_s, &stats.solve_ms, budget_ms, x, h);
    }
}

/// Keyboard shortcuts (ignored while a text field has the keyboard): Space play/pause,
/// R reset (while a storyboard plays: the act again from its start), `.` single step,
/// PgUp / PgDn the previous / next act.
pub fn shortcuts(ctx: &egui::Context, state: &mut AppState) {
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

/// Orbit (left drag), pan (right or middle drag) and zoom (wheel) on the 3-D view.
fn camera_input(ui: &egui::Ui, response: &egui::Response, state: &mut AppState) {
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
fn hud_overlay(ui: &egui::Ui, rect: egui::Rect, state: &AppState) {
    let fill = Color32::from_rgba_unmultiplied(255, 255, 255, 210);
    egui::Area::new(egui::Id::unique("squat-gui-hud"))
        .fixed_pos(rect.min + egui::vec2(8.0, 8.0))
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            super::viewport::backdrop_frame(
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
                    if state.flight.sim.is_finished() && status != "completed" {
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
        state.panels.widget_rects.insert("view".into(), rect);
        state.view.view_aspect = (rect.width() / rect.height().max(1.0)) as f64;
        if state.view.reframe {
            state.reset_view();
        }
        camera_input(ui, &response, state);
        paint_view(ui, rect, state);
        hud_overlay(ui, rect, state);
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

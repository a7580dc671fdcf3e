//! The Planner section: the prediction model, the MPC's weights and sensing radius (applied
//! when the flight restarts), the limits the flying plans keep, the tracking tube's radius
//! and whether the live disturbances are still inside what the tube was computed for.

use egui::RichText;

use super::number_row::{NumSpec, fmt_si, number_row};
use super::{WARN, note};
use crate::gui::sliders::Travel;
use crate::gui::state::AppState;
use squat_core::flight::{Param, Value};
use squat_core::planning::PlannerModel;
use squat_core::scenario::Scenario;

/// The model, the weights and sensing radius, the limits and the tube, when the scenario
/// has a planner. The planner is built with the flight, so the edits apply when the flight
/// restarts (R or Reset); the limits and the tube shown are the flying planner's.
pub(super) fn planner_controls(ui: &mut egui::Ui, state: &mut AppState) {
    let Some(cfg) = state.edited.planner.as_mut() else {
        ui.label(RichText::new("no planner in this scenario (fixed reference trajectory)").weak());
        return;
    };
    ui.horizontal_wrapped(|ui| {
        ui.label("model");
        let models = [
            (
                PlannerModel::Integrator,
                "integrator",
                "formulation 1: a chain of integrators per axis, input snap; limits on velocity, acceleration, jerk and snap",
            ),
            (
                PlannerModel::Quadrotor,
                "quadrotor",
                "formulation 2: the rigid body, inputs thrust and body moments (SQP); limits on velocity, thrust and moments",
            ),
        ];
        for (m, name, hint) in models {
            ui.selectable_value(&mut cfg.model, m, name)
                .on_hover_text(hint);
        }
    });
    let quad = cfg.model == PlannerModel::Quadrotor;
    let specs: [(&str, &str, &str, f64, f64, bool); 5] = [
        (
            "position_weight",
            "position weight [1/m²]",
            "stage position cost Σ‖p_k − g‖², 1/m²",
            0.0,
            1e3,
            true,
        ),
        (
            "snap_weight",
            "snap weight [s⁸/m²]",
            "snap cost Σ‖s_k‖² (formulation 1), s⁸/m²",
            0.0,
            1e3,
            !quad,
        ),
        (
            "terminal_weight",
            "terminal weight [1/m]",
            "terminal position cost, divided by the distance from the plan's start to the goal, 1/m",
            0.0,
            1e6,
            true,
        ),
        (
            "thrust_weight",
            "thrust weight [1/N²]",
            "thrust cost K_f Σ f_B² (formulation 2), 1/N²",
            0.0,
            1e2,
            quad,
        ),
        (
            "moment_weight",
            "moment weight [1/(N·m)²]",
            "moment cost K_M Σ ‖M_B‖² (formulation 2), 1/(N·m)²",
            0.0,
            1e4,
            quad,
        ),
    ];
    for (key, label, hint, lo, hi, shown) in specs {
        if !shown {
            continue;
        }
        let value = match key {
            "position_weight" => &mut cfg.position_weight,
            "snap_weight" => &mut cfg.snap_weight,
            "thrust_weight" => &mut cfg.thrust_weight,
            "moment_weight" => &mut cfg.moment_weight,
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
    let note_text = if pending {
        "changed: press R to replan with these"
    } else {
        "applied when the flight restarts (R)"
    };
    ui.label(RichText::new(note_text).weak());
    flying_limits(ui, state);
    tube_coverage(ui, state);
}

/// The flying planner's model, horizon and limits (after the tube shrank them), one row
/// each, units in every row.
fn flying_limits(ui: &mut egui::Ui, state: &mut AppState) {
    let flown = state.flight.sim.scenario();
    let Some(cfg) = flown.planner.as_ref() else {
        return;
    };
    let limits = state.shown_plan_profile().map(|p| p.limits);
    let mut rows: Vec<(&str, String)> = vec![
        (
            "model",
            match cfg.model {
                PlannerModel::Integrator => "integrator (formulation 1)".into(),
                PlannerModel::Quadrotor => "quadrotor (formulation 2)".into(),
            },
        ),
        (
            "horizon",
            format!(
                "{} in {} steps, replan every {}",
                fmt_si(cfg.horizon_s, "s"),
                cfg.steps,
                fmt_si(cfg.replan_period_s, "s")
            ),
        ),
    ];
    if let Some(l) = limits {
        rows.push((
            "speed",
            format!("±{} per axis", fmt_si(l.velocity_mps, "m/s")),
        ));
        if let Some((h, z)) = l.acceleration_mps2 {
            // The vertical limit only where it differs from the horizontal one.
            let text = if z == h {
                format!("±{} m/s²", fmt_si(h, ""))
            } else {
                format!("±{} m/s² (z ±{} m/s²)", fmt_si(h, ""), fmt_si(z, ""))
            };
            rows.push(("accel", text));
        }
        if let Some(j) = l.jerk_mps3 {
            rows.push(("jerk", format!("±{}", fmt_si(j, "m/s³"))));
        }
        if let Some(s) = l.snap_mps4 {
            rows.push(("snap", format!("±{}", fmt_si(s, "m/s⁴"))));
        }
        if let Some((lo, hi)) = l.thrust_n {
            rows.push((
                "thrust",
                format!("{} to {}", fmt_si(lo, "N"), fmt_si(hi, "N")),
            ));
        }
        if let Some(m) = l.moment_nm {
            // One prefix for the three (the largest's), so they read side by side.
            let (k, prefix) =
                squat_render::overlay::si_prefix(m.iter().fold(0.0, |a, x| x.abs().max(a)));
            let m = m.map(|x| fmt_si(x * k, ""));
            rows.push((
                "moments",
                format!("±{} / {} / {} {prefix}N·m", m[0], m[1], m[2]),
            ));
        }
    }
    ui.add_space(2.0);
    ui.label(RichText::new("flying planner (the plans keep these limits)").strong());
    let g = egui::Grid::new("squat-planner-limits")
        .num_columns(2)
        .spacing([6.0, 1.0])
        .show(ui, |ui| {
            for (name, value) in rows {
                ui.label(RichText::new(name).weak());
                ui.add(egui::Label::new(value).wrap());
                ui.end_row();
            }
        });
    note(state, "planner.limits", g.response.rect);
}

/// The tube radius, what it was computed for, and a warning when the live disturbances
/// (the Disturbances section's sliders) go beyond that.
fn tube_coverage(ui: &mut egui::Ui, state: &mut AppState) {
    let flown = state.flight.sim.scenario();
    if flown.planner.is_none() {
        return;
    }
    let radius = state.flight.sim.tube_radius_m();
    let s = &flown.sim;
    let declared = if radius > 0.0 {
        format!(
            "tracking tube {} for model error {} %, wind ({}) N, gust ({}) N",
            fmt_si(radius, "m"),
            fmt_si(s.model_error * 100.0, ""),
            s.wind.map(|w| fmt_si(w, "")).join(", "),
            s.gust.map(|w| fmt_si(w, "")).join(", "),
        )
    } else {
        "no tracking tube: no disturbance declared, the plans assume perfect tracking".into()
    };
    let beyond = uncovered_disturbances(flown, &state.edited);
    let r = ui.add(egui::Label::new(RichText::new(declared).weak()).wrap());
    note(state, "planner.tube", r.rect);
    if !beyond.is_empty() {
        let text = format!(
            "NOT COVERED: the tube was computed for less than the live {}; press R to fly again with a tube for these",
            beyond.join(", ")
        );
        let r = ui.add(egui::Label::new(RichText::new(text).color(WARN).strong()).wrap());
        note(state, "planner.uncovered", r.rect);
    }
}

/// The live disturbances of `live` that the tube computed for `declared` does not cover,
/// each as "what: live value (declared value)". The tube's bound is linear in the
/// disturbance: per axis, a constant wind up to |declared wind| + gust amplitude is inside
/// it (the step response's peak is at most the impulse response's L1 norm); a model error
/// is covered between 0 and the declared one; sensor noise and latency up to the declared
/// values (they set the estimator's error bound).
pub fn uncovered_disturbances(declared: &Scenario, live: &Scenario) -> Vec<String> {
    let (d, l) = (&declared.sim, &live.sim);
    let mut out = Vec::new();
    let e = d.model_error;
    let e_live = l.model_error;
    let inside = if e >= 0.0 {
        (0.0..=e).contains(&e_live)
    } else {
        (e..=0.0).contains(&e_live)
    };
    if !inside {
        out.push(format!(
            "model error {} % ({} %)",
            fmt_si(e_live * 100.0, ""),
            fmt_si(e * 100.0, "")
        ));
    }
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        let bound = d.wind[i].abs() + d.gust[i].abs();
        if l.wind[i].abs() > bound + 1e-12 {
            out.push(format!(
                "wind {axis} {} (covered up to ±{})",
                fmt_si(l.wind[i], "N"),
                fmt_si(bound, "N")
            ));
        }
    }
    let sensor = [
        (Param::GyroNoiseDensity, "gyro noise", "rad/s/√Hz"),
        (Param::AccelNoiseDensity, "accel noise", "m/s²/√Hz"),
        (Param::PositionNoise, "position noise", "m"),
        (Param::Latency, "latency", "s"),
    ];
    for (param, name, unit) in sensor {
        let num = |s: &Scenario| match param.get(s) {
            Some(Value::Number(x)) if s.sensors.is_some() => x,
            _ => 0.0,
        };
        let (was, now) = (num(declared), num(live));
        if now > was * (1.0 + 1e-9) + 1e-15 {
            out.push(format!(
                "{name} {} ({})",
                fmt_si(now, unit),
                fmt_si(was, unit)
            ));
        }
    }
    out
}

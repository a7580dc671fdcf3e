//! The Disturbances section: model error, wind, and the real vehicle's sensor noise,
//! latency and motor lag.

use std::ops::RangeInclusive;

use egui::RichText;

use super::number_row::{NumSpec, fmt_num, number_row};
use super::section;
use crate::gui::state::AppState;
use squat_core::flight::{Change, Param, Value};

/// The model error, the wind, and the real vehicle's sensor noise, latency and motor lag.
pub(super) fn disturbance_controls(ui: &mut egui::Ui, state: &mut AppState) {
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
    if number_row(ui, &mut state.panels, &mut state.status, &spec, &mut pct) {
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
        number_row(ui, &mut state.panels, &mut state.status, &spec, w);
    }
    real_vehicle_controls(ui, state);
    // Beside the sliders as well as in the Planner section: the plans' tube no longer
    // holds once these go beyond what it was computed for.
    if state.flight.sim.scenario().planner.is_some()
        && !super::uncovered_disturbances(state.flight.sim.scenario(), &state.edited).is_empty()
    {
        let r = ui.add(
            egui::Label::new(
                RichText::new("beyond the tracking tube: see Planner")
                    .color(super::WARN)
                    .strong(),
            )
            .wrap(),
        );
        super::note(state, "disturbances.uncovered", r.rect);
    }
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
        if number_row(ui, &mut state.panels, &mut state.status, &spec, &mut shown)
            && let Some(c) = Change::number(row.param, shown / row.scale)
        {
            c.write_to(&mut state.edited);
        }
    }
}

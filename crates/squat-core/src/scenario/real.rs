//! The scenario's real-vehicle keys: rotors (`vehicle.rotor_*`,
//! `vehicle.motor_time_constant_s`) and `[sensors]`.

use super::Scenario;
use crate::dynamics::{RotorLayout, RotorParams};
use crate::limits::{self, LimitError};

/// Largest rotor speed accepted, rad/s (about 1 million rpm: beyond any motor).
const MAX_ROTOR_SPEED_RADPS: f64 = 1e5;
/// Lowest sensor rate accepted, Hz.
const MIN_SENSOR_RATE_HZ: f64 = 1.0;

/// Greatest common divisor of two whole numbers held as `f64` (at most 1/dt·1 s apart).
fn gcd_f64(a: f64, b: f64) -> f64 {
    let (mut a, mut b) = (a, b);
    while b >= 0.5 {
        let r = a % b;
        a = b;
        b = r;
    }
    a
}

/// Largest motor time constant accepted, s.
const MAX_MOTOR_TIME_CONSTANT_S: f64 = 10.0;

impl Scenario {
    /// The rotors, when the scenario models them (`vehicle.rotor_thrust_coefficient` given).
    pub fn rotor_params(&self) -> Option<RotorParams> {
        let v = &self.vehicle;
        Some(RotorParams {
            layout: v.rotor_layout.unwrap_or(RotorLayout::X),
            arm_length_m: v.arm_length,
            thrust_coefficient: v.rotor_thrust_coefficient?,
            torque_coefficient: v.rotor_torque_coefficient.unwrap_or(0.0),
            speed_min_radps: v.rotor_speed_min_radps.unwrap_or(0.0),
            speed_max_radps: v.rotor_speed_max_radps.unwrap_or(0.0),
            motor_time_constant_s: v.motor_time_constant_s.unwrap_or(0.0),
        })
    }

    /// Whether anything of the real vehicle is on (rotors or sensors).
    pub fn has_real_vehicle(&self) -> bool {
        self.rotor_params().is_some() || self.sensors.is_some()
    }

    /// Whole controller periods of `sensors.latency_s` (0 without sensors).
    pub fn latency_periods(&self) -> usize {
        self.sensors.as_ref().map_or(0, |s| {
            (s.latency_s * self.sim.controller_rate_hz).round().max(0.0) as usize
        })
    }

    /// Check the rotor keys and `[sensors]` (after `[vehicle]` and `[sim]` themselves).
    pub(super) fn validate_real(&self) -> Result<(), (String, String)> {
        let v = &self.vehicle;
        let err = |k: &str, m: String| Err((format!("vehicle.{k}"), m));
        let given = [
            ("rotor_layout", v.rotor_layout.is_some()),
            (
                "rotor_torque_coefficient",
                v.rotor_torque_coefficient.is_some(),
            ),
            ("rotor_speed_min_radps", v.rotor_speed_min_radps.is_some()),
            ("rotor_speed_max_radps", v.rotor_speed_max_radps.is_some()),
            ("motor_time_constant_s", v.motor_time_constant_s.is_some()),
        ];
        match self.rotor_params() {
            None => {
                if let Some((k, _)) = given.iter().find(|(_, g)| *g) {
                    return err(
                        k,
                        "needs vehicle.rotor_thrust_coefficient (rotors are modelled only with it)"
                            .into(),
                    );
                }
            }
            Some(r) => {
                for (k, x, lo) in [
                    ("rotor_thrust_coefficient", r.thrust_coefficient, 0.0),
                    ("rotor_torque_coefficient", r.torque_coefficient, 0.0),
                ] {
                    if !(x.is_finite() && x > lo && x < 1.0) {
                        return err(k, format!("must be a finite number in (0, 1), got {x}"));
                    }
                }
                if v.rotor_speed_max_radps.is_none() {
                    return err(
                        "rotor_speed_max_radps",
                        "is needed with vehicle.rotor_thrust_coefficient".into(),
                    );
                }
                let (lo, hi) = (r.speed_min_radps, r.speed_max_radps);
                if !(lo.is_finite() && lo >= 0.0) {
                    return err("rotor_speed_min_radps", format!("must be ≥ 0, got {lo}"));
                }
                if !(hi.is_finite() && hi > lo && hi <= MAX_ROTOR_SPEED_RADPS) {
                    return err(
                        "rotor_speed_max_radps",
                        format!(
                            "must exceed vehicle.rotor_speed_min_radps and be at most {MAX_ROTOR_SPEED_RADPS} rad/s, got {hi}"
                        ),
                    );
                }
                let tau = r.motor_time_constant_s;
                if !(tau.is_finite() && (0.0..=MAX_MOTOR_TIME_CONSTANT_S).contains(&tau)) {
                    return err(
                        "motor_time_constant_s",
                        format!("must lie in [0, {MAX_MOTOR_TIME_CONSTANT_S}] s, got {tau}"),
                    );
                }
                // The mixer inverts the rotors' allocation: an arm such as 1e226 m (found by
                // the fuzzing of issue 26) overflows it to NaN, which panicked in the
                // mixer's clamp.
                let probe =
                    crate::dynamics::rotors::Mixer::new(r).allocate(&crate::dynamics::Input {
                        thrust_n: 1.0,
                        moment_body_nm: nalgebra::Vector3::repeat(1.0),
                    });
                if !probe.iter().all(|f| f.is_finite()) {
                    return err(
                        "arm_length",
                        format!(
                            "{} m with these rotor coefficients gives a rotor allocation that is not finite",
                            v.arm_length
                        ),
                    );
                }
                let weight = v.mass * v.gravity;
                let (t_lo, t_hi) = r.thrust_range_n();
                if t_hi <= weight || t_lo >= weight {
                    return err(
                        "rotor_speed_max_radps",
                        format!(
                            "the rotors give {t_lo:.4}–{t_hi:.4} N, which cannot hover {} kg ({weight:.4} N)",
                            v.mass
                        ),
                    );
                }
            }
        }
        let Some(s) = &self.sensors else {
            return Ok(());
        };
        s.validate()?;
        let dt = self.sim.dt;
        let mut steps = Vec::new();
        for (k, hz) in [
            ("imu_rate_hz", s.imu_rate_hz),
            ("position_rate_hz", s.position_rate_hz),
        ] {
            if hz < MIN_SENSOR_RATE_HZ {
                return Err((
                    format!("sensors.{k}"),
                    format!("must be at least {MIN_SENSOR_RATE_HZ} Hz, got {hz}"),
                ));
            }
            let ratio = (1.0 / hz) / dt;
            if ratio < 0.999 || (ratio - ratio.round()).abs() > 1e-6 {
                return Err((
                    format!("sensors.{k}"),
                    format!("its period must be a whole number (≥ 1) of sim.dt = {dt} s"),
                ));
            }
            steps.push(ratio.round());
        }
        // The schedule's period, in controller periods (f64: no overflow).
        let ctrl = self.sim.substeps() as f64;
        let lcm = steps.iter().fold(ctrl, |l, &e| l / gcd_f64(l, e) * e);
        limits::SCHEDULE_PERIODS
            .check(
                "sensors.imu_rate_hz, sensors.position_rate_hz",
                format!("{} Hz, {} Hz", s.imu_rate_hz, s.position_rate_hz),
                lcm / ctrl,
            )
            .map_err(LimitError::into_key_message)?;
        let periods = s.latency_s * self.sim.controller_rate_hz;
        limits::LATENCY_PERIODS
            .check("sensors.latency_s", s.latency_s.to_string(), periods)
            .map_err(LimitError::into_key_message)?;
        Ok(())
    }
}

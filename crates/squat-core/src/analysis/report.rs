//! What a [`LoopReport`] shows: the step response of its loop and the human report.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::{LoopFigures, LoopReport};
use crate::control::ControllerKind;

pub(super) fn fmt_pole(p: [f64; 2]) -> String {
    if p[1].abs() < 5e-3 * (1.0 + p[0].abs()) {
        format!("{:.3}", p[0])
    } else {
        format!("{:.3} ± {:.3}i", p[0], p[1].abs())
    }
}

/// A step response of the linearised loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepResponse {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// x position after a 1 m step of the x reference at t = 0, m.
    pub x_m: Vec<f64>,
    /// Pitch-axis attitude error (the tilt that moves x), rad.
    pub tilt_rad: Vec<f64>,
}

impl LoopReport {
    /// The linearised loop's response to a 1 m step of the x reference, over `duration_s`
    /// in `samples` steps (bounded to 2–10 000), by the exact transition matrix exp(A dt).
    /// Values are clamped to ±1e6 so an unstable loop stays finite.
    pub fn step_response(&self, duration_s: f64, samples: usize) -> StepResponse {
        let samples = samples.clamp(2, 10_000);
        let duration = if duration_s.is_finite() && duration_s > 0.0 {
            duration_s.min(1e4)
        } else {
            1.0
        };
        let (phi, n, dt, mut x) = match &self.sampled_map {
            // The sampled loop: whole schedule periods per sample.
            Some((map, moved)) => {
                let h = self
                    .sampled
                    .as_ref()
                    .map_or(1e-3, |s| s.schedule_periods as f64 / s.controller_rate_hz);
                let stride = ((duration / (samples - 1) as f64) / h).round().max(1.0) as usize;
                let mut phi = DMatrix::identity(map.nrows(), map.nrows());
                for _ in 0..stride {
                    phi = map * phi;
                }
                let mut x: DVector<f64> = DVector::zeros(map.nrows());
                for &i in moved {
                    x[i] = -1.0;
                }
                (phi, map.nrows(), stride as f64 * h, x)
            }
            None => {
                let dt = duration / (samples - 1) as f64;
                let n = self.jacobian.nrows();
                let mut x: DVector<f64> = DVector::zeros(n);
                x[0] = -1.0;
                ((&self.jacobian * dt).exp(), n, dt, x)
            }
        };
        let _ = n;
        let mut out = StepResponse {
            t_s: Vec::with_capacity(samples),
            x_m: Vec::with_capacity(samples),
            tilt_rad: Vec::with_capacity(samples),
        };
        for k in 0..samples {
            out.t_s.push(k as f64 * dt);
            let xm = 1.0 + x[0];
            out.x_m.push(if xm.is_finite() {
                xm.clamp(-1e6, 1e6)
            } else {
                1e6
            });
            let tilt = x[7];
            out.tilt_rad.push(if tilt.is_finite() {
                tilt.clamp(-1e6, 1e6)
            } else {
                1e6
            });
            x = &phi * x;
            if !x.iter().all(|v| v.is_finite()) || x.amax() > 1e12 {
                x.fill(1e12);
            }
        }
        out
    }

    /// A duration that shows the position loop settle: 12 time constants of its slowest
    /// pole, within 0.2–20 s.
    pub fn step_duration(&self) -> f64 {
        let w = self
            .position_alone
            .as_ref()
            .and_then(|p| p.slowest_frequency())
            .or(self.position.slowest_frequency())
            .unwrap_or(1.0);
        if w > 1e-9 {
            (12.0 / w).clamp(0.2, 20.0)
        } else {
            20.0
        }
    }

    /// Multi-line human report (what `squat analyse` prints).
    pub fn human(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let g = &self.gains;
        let _ = writeln!(s, "linearised about        {}", self.about);
        let gains = match self.law {
            ControllerKind::Sliding => format!(
                "sliding mode, Kp {} Kd {} Ki {} λ {} K {}",
                g.kp, g.kd, g.ki, g.lambda, g.k
            ),
            ControllerKind::Pd => format!(
                "PD, Kp {} Kd {} Ki {} Kp_att {} Kd_att {}",
                g.kp, g.kd, g.ki, g.kp_att, g.kd_att
            ),
        };
        let _ = writeln!(
            s,
            "controller              {gains}, feed-forward {}",
            if self.feedforward { "on" } else { "off" }
        );
        let _ = writeln!(
            s,
            "verdict                 {}",
            self.verdict.label().to_uppercase()
        );
        let _ = writeln!(s, "reason                  {}", self.reason);
        let loop_line = |s: &mut String, name: &str, f: &LoopFigures| {
            let list: Vec<String> = dedup_pairs(&f.poles).into_iter().map(fmt_pole).collect();
            let _ = writeln!(s, "{name:<24}{}", list.join(", "));
            if let (Some(w), Some(z)) = (f.natural_frequency_radps, f.min_damping) {
                let _ = writeln!(
                    s,
                    "{:<24}dominant ωn {w:.3} rad/s, least damping {z:.3}",
                    ""
                );
            }
        };
        if let Some(sm) = &self.sampled {
            let _ = writeln!(
                s,
                "sampled loop            {} states at {} Hz, schedule {} period(s), spectral radius {:.6}",
                sm.states, sm.controller_rate_hz, sm.schedule_periods, sm.spectral_radius
            );
        }
        loop_line(&mut s, "position poles", &self.position);
        margins_line(&mut s, &self.position);
        loop_line(&mut s, "attitude poles", &self.attitude);
        margins_line(&mut s, &self.attitude);
        if self.sampled.is_some() {
            let _ = writeln!(
                s,
                "delay margin (latency)  {}",
                self.delay_margin_s
                    .map_or("—".to_string(), |d| format!("{:.1} ms", d * 1e3))
            );
        }
        match &self.position_alone {
            Some(p) => loop_line(&mut s, "position loop alone", p),
            None => {
                let _ = writeln!(
                    s,
                    "position loop alone     (undefined: attitude not corrected)"
                );
            }
        }
        loop_line(&mut s, "attitude loop alone", &self.attitude_alone);
        match self.bandwidth_ratio {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "bandwidth ratio         {r:.2} (attitude / position, slowest poles)"
                );
            }
            None => {
                let _ = writeln!(s, "bandwidth ratio         undefined");
            }
        }
        s
    }
}

/// The margins of one loop, when computed.
fn margins_line(s: &mut String, f: &LoopFigures) {
    use std::fmt::Write;
    if f.gain_margin_db.is_none() && f.phase_margin_deg.is_none() && f.delay_margin_s.is_none() {
        return;
    }
    let or_dash = |x: Option<f64>, unit: &str, scale: f64| {
        x.map_or("—".to_string(), |v| format!("{:.1} {unit}", v * scale))
    };
    let _ = writeln!(
        s,
        "{:<24}margins: gain {}, phase {}, delay {}",
        "",
        or_dash(f.gain_margin_db, "dB", 1.0),
        or_dash(f.phase_margin_deg, "°", 1.0),
        or_dash(f.delay_margin_s, "ms", 1e3)
    );
}

/// Pole list without the repeats (x and y give every lateral pole twice), for printing.
fn dedup_pairs(poles: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for p in poles {
        if p[1] < -1e-9 * (1.0 + p[0].abs()) {
            continue; // shown with its conjugate as ±
        }
        let tol = 1e-6 * (1.0 + p[0].hypot(p[1]));
        if !out
            .iter()
            .any(|q| (q[0] - p[0]).abs() < tol && (q[1] - p[1]).abs() < tol)
        {
            out.push(*p);
        }
    }
    out
}

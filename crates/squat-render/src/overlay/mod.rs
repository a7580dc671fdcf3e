//! The 2-D overlay: telemetry plots and a heads-up display, as plain egui code.
//!
//! [`telemetry_plots`] and [`hud`] only take an `egui::Ui`, so the GUI calls them in its
//! panels and the headless exporter calls them through [`OverlayRenderer`], which runs an
//! egui pass offscreen and paints it over an already rendered frame with `egui_wgpu`.
//!
//! The plots are the seeds' four: position error (m), attitude error (rad), applied moment
//! (N·m, three components) and applied thrust (N), over sim time. They are made to be
//! read at every window size from 960×540 up: tick labels on both axes always (the grid
//! marks are chosen for the plot's size, never denser than a label needs), SI prefixes
//! for small values (mm, µrad, mN·m: the data is scaled and the caption names the unit),
//! `t [s]` under the bottom plot, at least three x tick labels. Lines are decimated by
//! keeping the minimum and the maximum of each bucket, so they stay continuous and spikes
//! survive; non-finite samples are left out instead of breaking the line.

mod axes;
mod hud;
mod offscreen_paint;
mod plan_limits;
mod plots;

pub use axes::{
    MAX_PLOT_POINTS, YMap, compact, decade_marks, decimate_min_max, series, si_prefix, spaced_marks,
};
pub use hud::{
    ROTOR_COLOR, ROTOR_LIMIT_COLOR, attitude_indicator, hud, overlay_layout, overlay_layout_with,
    overlay_plan_layout, rotor_bars,
};
pub use offscreen_paint::OverlayRenderer;
pub use plan_limits::{LIMIT_COLOR, plan_limit_plot_count, plan_limit_plots};
pub use plots::{PlotExtras, PlotStyle, telemetry_plots, telemetry_plots_with};

/// One telemetry row as the plots need it. Implemented for `squat_core::sim::Sample`; any
/// other row type (a test fixture, a recorded log) can implement it too.
pub trait TelemetryRow {
    /// Sim time, s.
    fn t_s(&self) -> f64;
    /// Norm of the position error, m.
    fn position_error_m(&self) -> f64;
    /// Attitude error angle, rad.
    fn attitude_error_rad(&self) -> f64;
    /// Applied (saturated) body moment, N·m.
    fn moment_nm(&self) -> [f64; 3];
    /// Applied (saturated) collective thrust, N.
    fn thrust_n(&self) -> f64;
    /// Position error p − p_ref per world axis, m.
    fn position_error_xyz(&self) -> [f64; 3];
    /// Attitude error as a rotation vector of q_d⁻¹ q (body roll, pitch, yaw), rad.
    fn attitude_error_xyz(&self) -> [f64; 3];
}

/// What the heads-up display shows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Hud {
    /// Sim time, s.
    pub t_s: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Distance to the nearest obstacle surface, m (∞ in an empty world).
    pub clearance_m: f64,
    /// Planner / solver status in a few words ("fixed trajectory", "replanning", …).
    pub solver_status: String,
    /// Whether the vehicle has collided.
    pub collided: bool,
    /// Roll of the vehicle (about body x, ZYX Euler angles), rad.
    pub roll_rad: f64,
    /// Pitch of the vehicle, rad.
    pub pitch_rad: f64,
    /// Applied thrust over the maximum thrust, 0–1.
    pub thrust_fraction: f64,
    /// The four rotor speeds against their limits, when the flight models rotors.
    pub rotors: Option<RotorBars>,
    /// How far the state the controller reads (the estimate, after the latency) is from
    /// the true one at the same step, when the flight models sensors: `[position m,
    /// attitude rad]`.
    pub estimate_error: Option<[f64; 2]>,
}

/// The rotors' speeds as the HUD draws them: four bars against the speed range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorBars {
    /// Speeds of rotors 1–4, rad/s.
    pub speeds_radps: [f64; 4],
    /// Lowest rotor speed, rad/s.
    pub min_radps: f64,
    /// Highest rotor speed, rad/s.
    pub max_radps: f64,
}

impl RotorBars {
    /// Share of the speed range below which (or above one minus which) a rotor counts as
    /// at its limit.
    pub const LIMIT_BAND: f64 = 0.01;

    /// Each rotor's speed as a fraction of the range, in [0, 1] (0 when not finite).
    pub fn fractions(&self) -> [f64; 4] {
        let span = self.max_radps - self.min_radps;
        self.speeds_radps.map(|w| {
            let f = (w - self.min_radps) / span;
            if f.is_finite() {
                f.clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
    }

    /// Whether each rotor is at a limit: within [`Self::LIMIT_BAND`] of the range from
    /// either end.
    pub fn at_limit(&self) -> [bool; 4] {
        self.fractions()
            .map(|f| f <= Self::LIMIT_BAND || f >= 1.0 - Self::LIMIT_BAND)
    }
}

#[cfg(test)]
mod tests;

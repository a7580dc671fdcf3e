//! The GUI's plots: the seeds' four panels (position error norm, attitude error angle,
//! applied moment, applied thrust) over a rolling window of sim time, and the MPC solve
//! times when a planner runs.
//!
//! The panels themselves are [`crate::render::overlay::telemetry_plots`], shared with the
//! exporter's overlay, drawn in the GUI's lean [`gui_style`]: no plot background and a
//! sparse grid (each faint grid line is a feathered quad across the plot, and on lavapipe
//! their pixels cost as much as the rest of the panel), the x axis pinned to the window so
//! the plots scroll with sim time.

use egui::{Color32, RichText};
use egui_plot::PlotPoints;

use crate::render::overlay::{PlotStyle, TelemetryRow, telemetry_plots};

use crate::sim::Sample;

/// One decimated telemetry row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotRow {
    /// Sim time, s.
    pub t_s: f64,
    /// ‖p − p_ref‖, m.
    pub position_error_m: f64,
    /// Attitude error angle, rad.
    pub attitude_error_rad: f64,
    /// Applied body moment, N·m.
    pub moment_nm: [f64; 3],
    /// Applied collective thrust, N.
    pub thrust_n: f64,
}

impl From<&Sample> for PlotRow {
    fn from(s: &Sample) -> Self {
        let m = s.input.moment_body_nm;
        Self {
            t_s: s.t_s,
            position_error_m: s.position_error_m,
            attitude_error_rad: s.attitude_error_rad,
            moment_nm: [m.x, m.y, m.z],
            thrust_n: s.input.thrust_n,
        }
    }
}

/// The telemetry rows with `end − window < t ≤ end`, decimated evenly to at most
/// `max_rows` (the newest row always kept). The plots follow sim time, whatever the frame
/// rate, and draw a bounded number of points however long the flight.
pub fn plot_rows(samples: &[Sample], end_s: f64, window_s: f64, max_rows: usize) -> Vec<PlotRow> {
    let lo = samples.partition_point(|s| s.t_s <= end_s - window_s);
    let hi = samples.partition_point(|s| s.t_s <= end_s).max(lo);
    let slice = &samples[lo..hi];
    let step = slice.len().div_ceil(max_rows.max(1)).max(1);
    let mut rows: Vec<PlotRow> = slice.iter().step_by(step).map(PlotRow::from).collect();
    if let Some(last) = slice.last()
        && !(slice.len() - 1).is_multiple_of(step)
    {
        rows.push(PlotRow::from(last));
    }
    rows
}

/// The GUI's plot style: no background, sparse grid, 2 px lines (without anti-aliasing
/// fringes, see `app::lean_style`, a thinner line breaks up into dots), x pinned to `x`.
pub fn gui_style(x: [f64; 2], height: f32) -> PlotStyle {
    PlotStyle {
        id_salt: "squat-gui-plot".into(),
        height,
        x_range: Some(x),
        background: false,
        line_width: Some(2.0),
        legend_alpha: 0.0,
    }
}

/// The seeds' four plots stacked, each `height` points high, x over `x` (sim seconds).
pub fn seed_plots(ui: &mut egui::Ui, rows: &[PlotRow], x: [f64; 2], height: f32) {
    telemetry_plots(ui, rows, &gui_style(x, height));
}

/// [`seed_plots`] with the reference run's muted lines and a cursor at the scrubbed time.
pub fn seed_plots_with(
    ui: &mut egui::Ui,
    rows: &[PlotRow],
    x: [f64; 2],
    height: f32,
    ghost: Option<&[Sample]>,
    cursor_s: Option<f64>,
) {
    let extras = crate::render::overlay::PlotExtras {
        ghost,
        labels: None,
        cursor_s,
    };
    crate::render::overlay::telemetry_plots_with(ui, rows, &gui_style(x, height), &extras);
}

/// MPC solve time of the last 300 solves, ms, against the solve index.
pub fn solve_time_plot(ui: &mut egui::Ui, solve_ms: &[f64], height: f32) {
    ui.label(RichText::new("MPC solve time [ms]").small().strong());
    let from = solve_ms.len().saturating_sub(300);
    let pts: Vec<[f64; 2]> = solve_ms[from..]
        .iter()
        .enumerate()
        .map(|(i, ms)| [(from + i) as f64, *ms])
        .collect();
    let to = solve_ms.len().max(from + 20);
    let style = gui_style([from as f64, to as f64], height);
    style.plot("solve").show(ui, |p| {
        p.line(
            style
                .line("solve", PlotPoints::new(pts))
                .color(Color32::from_rgb(20, 150, 150)),
        );
    });
}

impl TelemetryRow for PlotRow {
    fn t_s(&self) -> f64 {
        self.t_s
    }
    fn position_error_m(&self) -> f64 {
        self.position_error_m
    }
    fn attitude_error_rad(&self) -> f64 {
        self.attitude_error_rad
    }
    fn moment_nm(&self) -> [f64; 3] {
        self.moment_nm
    }
    fn thrust_n(&self) -> f64 {
        self.thrust_n
    }
}

//! The GUI's plots: the seeds' four panels (position error norm, attitude error angle,
//! applied moment, applied thrust) over a rolling window of sim time, and the MPC solve
//! times when a planner runs.
//!
//! Same panels, colours and captions as [`crate::render::overlay::telemetry_plots`], drawn
//! for a software rasteriser: no plot background and a sparse grid (each faint grid line is
//! a feathered quad across the plot, and on lavapipe their pixels cost as much as the rest
//! of the panel), the x axis pinned to the window so the plots scroll with sim time.

use egui::{Color32, RichText};
use egui_plot::{Legend, Line, Plot, PlotPoints};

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

/// Short tick labels: 0.0012 → "1.2e-3", 2.5 → "2.5".
fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 10.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    }
}

fn plot(name: &str, height: f32, x: [f64; 2]) -> Plot<'static> {
    Plot::new(("squat-gui-plot", name.to_string()))
        .height(height)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .show_x(false)
        .show_y(false)
        .show_background(false)
        .grid_spacing(24.0..=160.0)
        .y_axis_min_width(30.0)
        .y_axis_formatter(|m, _| tick(m.value))
        .include_x(x[0])
        .include_x(x[1])
        .include_y(0.0)
}

/// A plot line 2 px wide: without anti-aliasing fringes (see `app::lean_style`) a
/// thinner line would break up into dots.
fn line<'a>(name: &str, points: PlotPoints<'a>) -> Line<'a> {
    Line::new(name, points).width(2.0)
}

fn points(rows: &[PlotRow], f: impl Fn(&PlotRow) -> f64) -> PlotPoints<'static> {
    PlotPoints::new(rows.iter().map(|r| [r.t_s, f(r)]).collect())
}

fn caption(ui: &mut egui::Ui, text: &str) {
    ui.label(RichText::new(text).small().strong());
}

/// The seeds' four plots stacked, each `height` points high, x over `x` (sim seconds).
pub fn seed_plots(ui: &mut egui::Ui, rows: &[PlotRow], x: [f64; 2], height: f32) {
    caption(ui, "position error [m]");
    plot("pos", height, x).show(ui, |p| {
        p.line(
            line("‖e_p‖", points(rows, |r| r.position_error_m))
                .color(Color32::from_rgb(40, 110, 230)),
        );
    });
    caption(ui, "attitude error [rad]");
    plot("att", height, x).show(ui, |p| {
        p.line(
            line("e_R", points(rows, |r| r.attitude_error_rad))
                .color(Color32::from_rgb(160, 60, 200)),
        );
    });
    caption(ui, "moment [N·m]");
    plot("moment", height, x)
        .legend(Legend::default().background_alpha(0.0))
        .show(ui, |p| {
            let colors = [
                Color32::from_rgb(220, 50, 50),
                Color32::from_rgb(40, 170, 60),
                Color32::from_rgb(40, 90, 230),
            ];
            for (i, name) in ["Mx", "My", "Mz"].into_iter().enumerate() {
                p.line(line(name, points(rows, |r| r.moment_nm[i])).color(colors[i]));
            }
        });
    caption(ui, "thrust [N]");
    plot("thrust", height, x).show(ui, |p| {
        p.line(line("T", points(rows, |r| r.thrust_n)).color(Color32::from_rgb(240, 130, 20)));
    });
}

/// MPC solve time of the last 300 solves, ms, against the solve index.
pub fn solve_time_plot(ui: &mut egui::Ui, solve_ms: &[f64], height: f32) {
    caption(ui, "MPC solve time [ms]");
    let from = solve_ms.len().saturating_sub(300);
    let pts: Vec<[f64; 2]> = solve_ms[from..]
        .iter()
        .enumerate()
        .map(|(i, ms)| [(from + i) as f64, *ms])
        .collect();
    let to = solve_ms.len().max(from + 20);
    plot("solve", height, [from as f64, to as f64]).show(ui, |p| {
        p.line(line("solve", PlotPoints::new(pts)).color(Color32::from_rgb(20, 150, 150)));
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(2.0), "2");
        assert_eq!(tick(120.0), "120");
        assert_eq!(tick(0.0001), "1e-4");
    }
}

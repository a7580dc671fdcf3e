//! The GUI's plots: the seeds' four panels (position error norm, attitude error angle,
//! applied moment, applied thrust) over a window of sim time that follows the flight, or
//! the timeline's cursor while scrubbing, or spans the whole flight ([`plot_x_range`]);
//! and the MPC solve times when a planner runs. The whole recording is kept.
//!
//! The panels themselves are [`squat_render::overlay::telemetry_plots`], shared with the
//! exporter's overlay, drawn in the GUI's lean [`gui_style`]: no plot background and a
//! sparse grid (each faint grid line is a feathered quad across the plot, and on lavapipe
//! their pixels cost as much as the rest of the panel), the x axis pinned to the window so
//! the plots scroll with sim time.

use egui::{Color32, RichText};
use egui_plot::PlotPoints;

use squat_render::overlay::{PlotExtras, PlotStyle, TelemetryRow, telemetry_plots_with};

use squat_core::sim::Sample;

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
    /// p − p_ref per world axis, m.
    pub position_error_xyz: [f64; 3],
    /// Attitude error rotation vector (body roll, pitch, yaw), rad.
    pub attitude_error_xyz: [f64; 3],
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
            position_error_xyz: s.position_error_xyz(),
            attitude_error_xyz: s.attitude_error_xyz(),
        }
    }
}

/// The telemetry rows with `end − window < t ≤ end`, decimated evenly to at most
/// `max_rows` (the newest row always kept). The plots follow sim time, whatever the frame
/// rate; the GUI passes a `max_rows` above the window's row count and lets the plots'
/// min/max decimation bound the points drawn.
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

/// The sim-time span the plots show, s, over a recording that ends at `recorded_s`:
/// - `whole`: the whole flight, `[0, recorded_s]` (at least 1 s wide);
/// - scrubbing (`cursor_s`): a `window_s` span centred on the cursor, shifted to stay
///   inside the recording where it can, so the cursor is never on an empty edge;
/// - otherwise the `window_s` ending at `end_s` (sim time, or the frozen time).
pub fn plot_x_range(
    recorded_s: f64,
    end_s: f64,
    window_s: f64,
    cursor_s: Option<f64>,
    whole: bool,
) -> [f64; 2] {
    let w = if window_s.is_finite() && window_s > 0.0 {
        window_s
    } else {
        10.0
    };
    let recorded_s = if recorded_s.is_finite() {
        recorded_s.max(0.0)
    } else {
        0.0
    };
    if whole {
        return [0.0, recorded_s.max(1.0)];
    }
    let x0 = match cursor_s.filter(|t| t.is_finite()) {
        Some(t) => (t - w / 2.0).min(recorded_s - w).max(0.0),
        None => (end_s - w).max(0.0),
    };
    [x0, x0 + w]
}

/// `ghost`'s rows with every value clipped into twice the range of `live`'s (per
/// field, about zero), so a reference run that diverged does not scale the plots to itself
/// and flatten this flight's lines; returns whether anything was clipped.
pub fn clip_to_scale_of(ghost: &[PlotRow], live: &[PlotRow]) -> (Vec<PlotRow>, bool) {
    fn fields(r: &PlotRow) -> [f64; 12] {
        let [m0, m1, m2] = r.moment_nm;
        let [p0, p1, p2] = r.position_error_xyz;
        let [a0, a1, a2] = r.attitude_error_xyz;
        [
            r.position_error_m,
            r.attitude_error_rad,
            m0,
            m1,
            m2,
            r.thrust_n,
            p0,
            p1,
            p2,
            a0,
            a1,
            a2,
        ]
    }
    let mut bound = [0.0f64; 12];
    for r in live {
        for (b, v) in bound.iter_mut().zip(fields(r)) {
            if v.is_finite() {
                *b = b.max(2.0 * v.abs());
            }
        }
    }
    let mut clipped = false;
    let rows = ghost
        .iter()
        .map(|r| {
            let f = fields(r);
            let mut c = [0.0; 12];
            for k in 0..12 {
                let b = bound[k].max(1e-12);
                c[k] = if f[k].is_nan() {
                    0.0
                } else {
                    f[k].clamp(-b, b)
                };
                clipped |= c[k] != f[k];
            }
            PlotRow {
                t_s: r.t_s,
                position_error_m: c[0],
                attitude_error_rad: c[1],
                moment_nm: [c[2], c[3], c[4]],
                thrust_n: c[5],
                position_error_xyz: [c[6], c[7], c[8]],
                attitude_error_xyz: [c[9], c[10], c[11]],
            }
        })
        .collect();
    (rows, clipped)
}

/// Recorded samples converted to [`PlotRow`]s once and kept: the plots read these every
/// frame, and converting a window of samples (an attitude error per sample, 350-byte rows)
/// every frame cost the UI thread several milliseconds at 1 kHz. The flight's history only
/// grows, so each frame converts just the new samples; another flight (or a shorter or
/// changed history) starts the rows again.
#[derive(Clone, Debug, Default)]
pub struct PlotRowCache {
    /// Which history the rows are of (caller's key: a flight generation, a run).
    key: u64,
    rows: Vec<PlotRow>,
}

impl PlotRowCache {
    /// The rows of `samples` (the whole history of the flight named `key`).
    pub fn rows(&mut self, key: u64, samples: &[Sample]) -> &[PlotRow] {
        let n = self.rows.len();
        let same = self.key == key
            && n <= samples.len()
            && (n == 0 || self.rows[n - 1] == PlotRow::from(&samples[n - 1]));
        if !same {
            self.key = key;
            self.rows.clear();
        }
        let from = self.rows.len();
        self.rows.extend(samples[from..].iter().map(PlotRow::from));
        &self.rows
    }
}

/// The rows with `end − window < t ≤ end` of time-ordered `rows`, evenly decimated to at
/// most `max_rows` as [`plot_rows`] does (borrowed when no decimation is needed).
pub fn window_rows(
    rows: &[PlotRow],
    end_s: f64,
    window_s: f64,
    max_rows: usize,
) -> std::borrow::Cow<'_, [PlotRow]> {
    let lo = rows.partition_point(|s| s.t_s <= end_s - window_s);
    let hi = rows.partition_point(|s| s.t_s <= end_s).max(lo);
    let slice = &rows[lo..hi];
    let step = slice.len().div_ceil(max_rows.max(1)).max(1);
    if step == 1 {
        return std::borrow::Cow::Borrowed(slice);
    }
    let mut out: Vec<PlotRow> = slice.iter().step_by(step).copied().collect();
    if let Some(last) = slice.last()
        && !(slice.len() - 1).is_multiple_of(step)
    {
        out.push(*last);
    }
    std::borrow::Cow::Owned(out)
}

/// The GUI's plot style: no background, 2 px anti-aliased lines, x pinned to `x`, interactive
/// (hover readout, drag to pan, drag / pinch to zoom, double-click to reset).
pub fn gui_style(x: [f64; 2], height: f32) -> PlotStyle {
    PlotStyle {
        id_salt: "squat-gui-plot".into(),
        height,
        x_range: Some(x),
        background: false,
        line_width: Some(2.0),
        interactive: true,
        log_errors: false,
        components: false,
    }
}

/// The seeds' four plots stacked, each `height` points high, x over `x` (sim seconds),
/// errors on a log scale (`log`) and per component (`components`) when asked.
///
/// `extras` adds the reference run's muted lines and a cursor at the scrubbed time.
pub fn seed_plots(
    ui: &mut egui::Ui,
    rows: &[PlotRow],
    x: [f64; 2],
    height: f32,
    log: bool,
    components: bool,
    extras: &PlotExtras<'_, PlotRow>,
) -> [egui::Rect; 4] {
    let style = PlotStyle {
        log_errors: log,
        components,
        ..gui_style(x, height)
    };
    telemetry_plots_with(ui, rows, &style, extras)
}

/// MPC solve time of each solve, ms (log scale), against the sim time it was made at, on
/// the same x range `x` as the other plots, with the solve budget `budget_ms` as a line.
pub fn solve_time_plot(
    ui: &mut egui::Ui,
    solve_t_s: &[f64],
    solve_ms: &[f64],
    budget_ms: f64,
    x: [f64; 2],
    height: f32,
) {
    ui.label(
        RichText::new(format!(
            "MPC solve time [ms, log scale]; budget {budget_ms:.0} ms"
        ))
        .small()
        .strong(),
    );
    let from = solve_t_s.partition_point(|t| *t < x[0]);
    let pts: Vec<[f64; 2]> = solve_t_s[from..]
        .iter()
        .zip(&solve_ms[from.min(solve_ms.len())..])
        .filter(|(t, ms)| t.is_finite() && ms.is_finite() && **t <= x[1])
        .map(|(t, ms)| [*t, ms.max(1e-3).log10()])
        .collect();
    let style = gui_style(x, height);
    let budget = budget_ms.max(1e-3).log10();
    style
        .plot_with("solve", true, false)
        .include_y(budget + 0.2)
        .include_y(-0.2)
        .show(ui, |p| {
            p.hline(
                egui_plot::HLine::new("budget", budget)
                    .color(Color32::from_rgb(210, 25, 25))
                    .style(egui_plot::LineStyle::dashed_loose()),
            );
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
    fn position_error_xyz(&self) -> [f64; 3] {
        self.position_error_xyz
    }
    fn attitude_error_xyz(&self) -> [f64; 3] {
        self.attitude_error_xyz
    }
}

#[cfg(test)]
mod tests {
    use super::{PlotRow, clip_to_scale_of, plot_x_range};

    #[test]
    fn a_diverged_ghost_is_clipped_to_the_flights_scale() {
        let row = |t: f64, e: f64| PlotRow {
            t_s: t,
            position_error_m: e,
            attitude_error_rad: e,
            moment_nm: [e, -e, 0.0],
            thrust_n: 0.3,
            position_error_xyz: [e, 0.0, 0.0],
            attitude_error_xyz: [0.0, e, 0.0],
        };
        let live = [row(0.0, 0.01), row(1.0, 0.02)];
        let ghost = [row(0.0, 0.01), row(1.0, 5e6), row(2.0, f64::NAN)];
        let (c, clipped) = clip_to_scale_of(&ghost, &live);
        assert!(clipped);
        assert_eq!(c[0], ghost[0], "values within the scale stay");
        assert_eq!(c[1].position_error_m, 0.04);
        assert_eq!(c[1].moment_nm, [0.04, -0.04, 0.0]);
        assert_eq!(c[2].position_error_m, 0.0);
        let (c, clipped) = clip_to_scale_of(&live, &live);
        assert!(!clipped && c == live);
    }

    #[test]
    fn the_window_follows_the_cursor_and_can_span_the_flight() {
        // Live: the last 10 s.
        assert_eq!(plot_x_range(30.0, 30.0, 10.0, None, false), [20.0, 30.0]);
        assert_eq!(plot_x_range(4.0, 4.0, 10.0, None, false), [0.0, 10.0]);
        // Scrubbed back to 5 s of a 30 s flight: the window holds the cursor, not the end.
        assert_eq!(
            plot_x_range(30.0, 30.0, 10.0, Some(5.0), false),
            [0.0, 10.0]
        );
        assert_eq!(
            plot_x_range(30.0, 30.0, 10.0, Some(15.0), false),
            [10.0, 20.0]
        );
        // Near the end it stays inside the recording.
        assert_eq!(
            plot_x_range(30.0, 30.0, 10.0, Some(29.0), false),
            [20.0, 30.0]
        );
        // The whole flight.
        assert_eq!(plot_x_range(30.0, 12.0, 10.0, Some(3.0), true), [0.0, 30.0]);
        assert_eq!(plot_x_range(0.0, 0.0, 10.0, None, true), [0.0, 1.0]);
        // Nonsense windows fall back to 10 s.
        assert_eq!(
            plot_x_range(30.0, 30.0, f64::NAN, None, false),
            [20.0, 30.0]
        );
    }
}

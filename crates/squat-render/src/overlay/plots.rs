//! The telemetry plots: their style and the four panels (with a ghost flight and markers).

use std::ops::RangeInclusive;

use egui_plot::{AxisHints, GridInput, GridMark, Line, Plot, PlotPoints};

use super::TelemetryRow;
use super::axes::{YMap, compact, decade_marks, series, si_prefix, spaced_marks};

/// How [`telemetry_plots`] draws: the exporter's overlay uses [`PlotStyle::overlay`]; the
/// GUI uses a leaner, interactive style (no plot background, wider lines, the x axis pinned
/// to its rolling window, hover readout, zoom and pan), because on a software rasteriser
/// every filled pixel counts.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotStyle {
    /// Keeps plot ids unique when the plots are drawn more than once.
    pub id_salt: String,
    /// Height of each plot, points.
    pub height: f32,
    /// Sim-time range the x axis always covers, s (`None`: fit the data).
    pub x_range: Option<[f64; 2]>,
    /// Fill the plot background and draw the default grid.
    pub background: bool,
    /// Line width, points (`None`: egui_plot's default).
    pub line_width: Option<f32>,
    /// Hover readout, drag to pan, scroll / drag to zoom, double-click to reset.
    pub interactive: bool,
    /// Error plots on a log10 scale.
    pub log_errors: bool,
    /// Error plots per component (x, y, z; roll, pitch, yaw) instead of the norm.
    pub components: bool,
}

impl PlotStyle {
    /// The exporter overlay's style.
    pub fn overlay(id_salt: &str, height: f32) -> Self {
        Self {
            id_salt: id_salt.to_string(),
            height,
            x_range: None,
            background: true,
            line_width: None,
            interactive: false,
            log_errors: false,
            components: false,
        }
    }

    /// A plot named `name` in this style, linear y axis, no x title.
    pub fn plot(&self, name: &str) -> Plot<'static> {
        self.plot_with(name, false, false)
    }

    /// A plot named `name` in this style: y on a log10 scale when `log_y`. Tick labels on
    /// both axes whatever the size. (`x_title` is reserved: [`telemetry_plots`] writes
    /// `t [s]` under its bottom plot, where it cannot cover a tick label.)
    pub fn plot_with(&self, name: &str, log_y: bool, x_title: bool) -> Plot<'static> {
        let y_fmt = move |m: GridMark, _r: &RangeInclusive<f64>| {
            if log_y {
                format!("1e{}", m.value.round() as i64)
            } else {
                compact(m.value)
            }
        };
        let _ = x_title; // the caller writes `t [s]` under the bottom plot
        let x_axis = AxisHints::new_x()
            .label_spacing(22.0..=26.0)
            .formatter(|m: GridMark, _r: &RangeInclusive<f64>| compact(m.value));
        let y_axis = AxisHints::new_y()
            .label_spacing(11.0..=13.0)
            .min_thickness(30.0)
            .formatter(y_fmt);
        let mut plot = Plot::new(format!("{}-{name}", self.id_salt))
            .height(self.height)
            .allow_drag(self.interactive)
            .allow_zoom(self.interactive)
            .allow_scroll(false)
            .allow_boxed_zoom(self.interactive)
            .allow_double_click_reset(self.interactive)
            .show_x(self.interactive)
            .show_y(self.interactive)
            .custom_x_axes(vec![x_axis])
            .custom_y_axes(vec![y_axis])
            .x_grid_spacer(|i: GridInput| spaced_marks(i.bounds, 3.0))
            .y_grid_spacer(move |i: GridInput| {
                if log_y {
                    decade_marks(i.bounds)
                } else {
                    spaced_marks(i.bounds, 2.0)
                }
            });
        if !log_y {
            plot = plot.include_y(0.0);
        }
        if !self.background {
            plot = plot.show_background(false);
        }
        if let Some([a, b]) = self.x_range {
            plot = plot.include_x(a).include_x(b);
        }
        plot
    }

    /// A line in this style. Never drawn as egui_plot's "band" (its aggregation of points
    /// denser than pixels into vertical spans, which leaves a dashed line wherever the
    /// line is steep): the lines are decimated to [`super::axes::MAX_PLOT_POINTS`] already.
    pub fn line<'a>(&self, name: &str, points: PlotPoints<'a>) -> Line<'a> {
        let line = Line::new(name, points).allow_band(false);
        match self.line_width {
            Some(w) => line.width(w),
            None => line,
        }
    }
}

/// What the plots draw besides the flight's own lines. The ghost's rows are recorded
/// samples by default; the GUI passes rows it converted once and keeps.
#[derive(Clone, Copy, Debug)]
pub struct PlotExtras<'a, G = squat_core::sim::Sample> {
    /// The other flight of an A/B comparison, drawn as muted lines under the flight's own.
    pub ghost: Option<&'a [G]>,
    /// Names of the two flights (solid, ghost), shown by the overlay's HUD.
    pub labels: Option<[&'a str; 2]>,
    /// A vertical cursor at this sim time in every plot (the scrubbed instant), s.
    pub cursor_s: Option<f64>,
}

impl<G> Default for PlotExtras<'_, G> {
    fn default() -> Self {
        Self {
            ghost: None,
            labels: None,
            cursor_s: None,
        }
    }
}

/// A colour faded towards grey for the ghost's lines.
fn muted(c: egui::Color32) -> egui::Color32 {
    let m = |x: u8| ((x as u16 + 2 * 170) / 3) as u8;
    egui::Color32::from_rgba_unmultiplied(m(c.r()), m(c.g()), m(c.b()), 200)
}

/// Colours of x, y, z components.
pub(super) const AXIS_COLORS: [egui::Color32; 3] = [
    egui::Color32::from_rgb(220, 50, 50),
    egui::Color32::from_rgb(40, 170, 60),
    egui::Color32::from_rgb(40, 90, 230),
];

type RowFn<'a> = &'a dyn Fn(&dyn TelemetryRow) -> f64;

/// One plot: caption with the unit (SI-prefixed for the shown data, or "log"), then the
/// lines. Returns the plot's rect.
#[allow(clippy::too_many_arguments)]
fn panel<S: TelemetryRow, G: TelemetryRow>(
    ui: &mut egui::Ui,
    style: &PlotStyle,
    name: &str,
    title: &str,
    unit: &str,
    lines: &[(&str, egui::Color32, RowFn<'_>)],
    rows: &[S],
    log: bool,
    x_title: bool,
    extras: &PlotExtras<'_, G>,
) -> egui::Rect {
    let max_abs = lines
        .iter()
        .flat_map(|(_, _, f)| rows.iter().map(move |r| f(r).abs()))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let (map, unit_text) = if log {
        (YMap::Log10, format!("{unit}, log scale"))
    } else {
        let (k, prefix) = si_prefix(max_abs);
        (YMap::Linear(k), format!("{prefix}{unit}"))
    };
    // The lines' names in their colours after the caption, not a legend inside the plot
    // (at 960×540 a legend covers the lines it names). One label, as high as before.
    let font = egui::TextStyle::Small.resolve(ui.style());
    let strong = ui.visuals().strong_text_color();
    let mut job = egui::text::LayoutJob::default();
    job.append(
        &format!("{title} [{unit_text}]"),
        0.0,
        egui::TextFormat::simple(font.clone(), strong),
    );
    if lines.len() > 1 {
        for (label, color, _) in lines {
            job.append(label, 6.0, egui::TextFormat::simple(font.clone(), *color));
        }
    }
    ui.label(job);
    let plot = style.plot_with(name, log, x_title);
    plot.show(ui, |p| {
        if let Some(g) = extras.ghost {
            for (_, color, f) in lines {
                p.line(
                    style
                        .line("", PlotPoints::new(series(g, |r| f(r), map)))
                        .color(muted(*color)),
                );
            }
        }
        for (label, color, f) in lines {
            p.line(
                style
                    .line(label, PlotPoints::new(series(rows, |r| f(r), map)))
                    .color(*color),
            );
        }
        if let Some(t) = extras.cursor_s {
            p.vline(
                egui_plot::VLine::new("now", t)
                    .color(egui::Color32::from_rgb(90, 90, 90))
                    .width(1.0),
            );
        }
    })
    .response
    .rect
}

/// Draw the four telemetry plots stacked vertically over the full width of `ui`; returns
/// the rect of each plot.
pub fn telemetry_plots<S: TelemetryRow>(
    ui: &mut egui::Ui,
    rows: &[S],
    style: &PlotStyle,
) -> [egui::Rect; 4] {
    telemetry_plots_with(
        ui,
        rows,
        style,
        &PlotExtras::<squat_core::sim::Sample>::default(),
    )
}

/// An error panel's lines: one per axis in [`AXIS_COLORS`] when `components`, else the
/// norm alone.
fn error_lines<'a>(
    components: bool,
    axes: [(&'a str, RowFn<'a>); 3],
    norm: (&'a str, egui::Color32, RowFn<'a>),
) -> Vec<(&'a str, egui::Color32, RowFn<'a>)> {
    if components {
        axes.into_iter()
            .zip(AXIS_COLORS)
            .map(|((name, f), c)| (name, c, f))
            .collect()
    } else {
        vec![norm]
    }
}

/// [`telemetry_plots`] with a comparison's muted lines and a time cursor.
pub fn telemetry_plots_with<S: TelemetryRow, G: TelemetryRow>(
    ui: &mut egui::Ui,
    rows: &[S],
    style: &PlotStyle,
    extras: &PlotExtras<'_, G>,
) -> [egui::Rect; 4] {
    let pos_norm = |r: &dyn TelemetryRow| r.position_error_m();
    let px = |r: &dyn TelemetryRow| r.position_error_xyz()[0];
    let py = |r: &dyn TelemetryRow| r.position_error_xyz()[1];
    let pz = |r: &dyn TelemetryRow| r.position_error_xyz()[2];
    let att_norm = |r: &dyn TelemetryRow| r.attitude_error_rad();
    let ax = |r: &dyn TelemetryRow| r.attitude_error_xyz()[0];
    let ay = |r: &dyn TelemetryRow| r.attitude_error_xyz()[1];
    let az = |r: &dyn TelemetryRow| r.attitude_error_xyz()[2];
    let pos = error_lines(
        style.components,
        [("e_x", &px), ("e_y", &py), ("e_z", &pz)],
        ("‖e_p‖", egui::Color32::from_rgb(40, 110, 230), &pos_norm),
    );
    let att = error_lines(
        style.components,
        [("roll", &ax), ("pitch", &ay), ("yaw", &az)],
        ("e_R", egui::Color32::from_rgb(160, 60, 200), &att_norm),
    );
    let mx = |r: &dyn TelemetryRow| r.moment_nm()[0];
    let my = |r: &dyn TelemetryRow| r.moment_nm()[1];
    let mz = |r: &dyn TelemetryRow| r.moment_nm()[2];
    let thrust = |r: &dyn TelemetryRow| r.thrust_n();
    let log = style.log_errors;
    let rects = [
        panel(
            ui,
            style,
            "pos",
            "position error",
            "m",
            &pos,
            rows,
            log,
            false,
            extras,
        ),
        panel(
            ui,
            style,
            "att",
            "attitude error",
            "rad",
            &att,
            rows,
            log,
            false,
            extras,
        ),
        panel(
            ui,
            style,
            "moment",
            "moment",
            "N·m",
            &[
                ("Mx", AXIS_COLORS[0], &mx),
                ("My", AXIS_COLORS[1], &my),
                ("Mz", AXIS_COLORS[2], &mz),
            ],
            rows,
            false,
            false,
            extras,
        ),
        panel(
            ui,
            style,
            "thrust",
            "thrust",
            "N",
            &[("T", egui::Color32::from_rgb(240, 130, 20), &thrust)],
            rows,
            false,
            true,
            extras,
        ),
    ];
    ui.with_layout(egui::Layout::right_to_left(egui::Align::Min), |ui| {
        ui.label(egui::RichText::new("t [s]").small());
    });
    rects
}

//! The plan against its limits: the current plan's states and inputs over its horizon with
//! the limit lines the planner keeps them inside (seed 000's slides): formulation 1's
//! per-axis velocity, acceleration, jerk and snap; formulation 2's velocity, thrust and
//! body moments. Shared by the GUI's plots column and the exporter's overlay.

use egui_plot::{HLine, LineStyle, PlotPoints};
use squat_core::trajectory::PlanProfile;

use super::axes::{decimate_min_max, si_prefix};
use super::plots::{AXIS_COLORS, PlotStyle};

/// Colour of the limit lines.
pub const LIMIT_COLOR: egui::Color32 = egui::Color32::from_rgb(200, 30, 30);

/// One plot's content: per-axis series (or one), and the limits as horizontal lines, each
/// with the colour of the axis it bounds (or [`LIMIT_COLOR`] for all axes).
struct Panel<'a> {
    name: &'a str,
    title: &'a str,
    unit: &'a str,
    series: Vec<(&'a str, egui::Color32, Vec<[f64; 2]>)>,
    limits: Vec<(f64, egui::Color32)>,
}

/// The panels `profile` has data and limits for, in the order drawn.
fn panels(profile: &PlanProfile) -> Vec<Panel<'static>> {
    let l = &profile.limits;
    let t = &profile.t_s;
    let xyz = |v: &[[f32; 3]]| -> Vec<(&'static str, egui::Color32, Vec<[f64; 2]>)> {
        ["x", "y", "z"]
            .into_iter()
            .enumerate()
            .map(|(i, n)| {
                let pts = t
                    .iter()
                    .zip(v)
                    .map(|(t, v)| [*t as f64, v[i] as f64])
                    .collect();
                (n, AXIS_COLORS[i], pts)
            })
            .collect()
    };
    let sym = |x: f64| vec![(x, LIMIT_COLOR), (-x, LIMIT_COLOR)];
    let mut out = vec![Panel {
        name: "plan-v",
        title: "plan velocity",
        unit: "m/s",
        series: xyz(&profile.v),
        limits: sym(l.velocity_mps),
    }];
    if let Some((h, z)) = l.acceleration_mps2 {
        let mut limits = sym(h);
        if (z - h).abs() > 1e-9 * h.abs() {
            limits.extend([(z, AXIS_COLORS[2]), (-z, AXIS_COLORS[2])]);
        }
        out.push(Panel {
            name: "plan-a",
            title: "plan acceleration",
            unit: "m/s²",
            series: xyz(&profile.a),
            limits,
        });
    }
    let higher = [
        (l.jerk_mps3, "plan-j", "plan jerk", "m/s³", &profile.j),
        (l.snap_mps4, "plan-s", "plan snap", "m/s⁴", &profile.s),
    ];
    for (limit, name, title, unit, data) in higher {
        if let Some(x) = limit {
            out.push(Panel {
                name,
                title,
                unit,
                series: xyz(data),
                limits: sym(x),
            });
        }
    }
    if let Some((lo, hi)) = l.thrust_n
        && !profile.thrust_n.is_empty()
    {
        let pts = t
            .iter()
            .zip(&profile.thrust_n)
            .map(|(t, f)| [*t as f64, *f as f64]);
        out.push(Panel {
            name: "plan-thrust",
            title: "plan thrust",
            unit: "N",
            series: vec![("T", egui::Color32::from_rgb(240, 130, 20), pts.collect())],
            limits: vec![(lo, LIMIT_COLOR), (hi, LIMIT_COLOR)],
        });
    }
    if let Some(m) = l.moment_nm
        && !profile.moment_nm.is_empty()
    {
        let same = m.iter().all(|x| (x - m[0]).abs() <= 1e-9 * m[0].abs());
        let limits = if same {
            sym(m[0])
        } else {
            (0..3)
                .flat_map(|i| [(m[i], AXIS_COLORS[i]), (-m[i], AXIS_COLORS[i])])
                .collect()
        };
        out.push(Panel {
            name: "plan-moment",
            title: "plan moments",
            unit: "N·m",
            series: xyz(&profile.moment_nm),
            limits,
        });
    }
    out
}

/// How many plots [`plan_limit_plots`] draws for `profile` (3 or 4; 1 without limits).
pub fn plan_limit_plot_count(profile: &PlanProfile) -> usize {
    panels(profile).len()
}

/// The plan's states and inputs over its horizon, one plot per quantity stacked over the
/// width of `ui`, each with its limits as dashed lines; the y axis always shows the
/// limits, scaled with the SI prefix of the larger of data and limit. Returns each plot's
/// name and rect.
pub fn plan_limit_plots(
    ui: &mut egui::Ui,
    profile: &PlanProfile,
    style: &PlotStyle,
) -> Vec<(&'static str, egui::Rect)> {
    let mut rects = Vec::new();
    ui.label(
        egui::RichText::new("plan over its horizon · x red, y green, z blue · limits dashed")
            .small(),
    );
    for panel in panels(profile) {
        let max_abs = panel
            .series
            .iter()
            .flat_map(|(_, _, pts)| pts.iter().map(|p| p[1].abs()))
            .chain(panel.limits.iter().map(|(x, _)| x.abs()))
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let (k, prefix) = si_prefix(max_abs);
        ui.label(
            egui::RichText::new(format!("{} [{prefix}{}]", panel.title, panel.unit))
                .small()
                .strong(),
        );
        let mut plot = style.plot(panel.name);
        for (x, _) in &panel.limits {
            if x.is_finite() {
                // A little beyond the limit, so its line is not on the frame's edge.
                plot = plot.include_y(x * k * 1.1);
            }
        }
        let r = plot.show(ui, |p| {
            for (x, c) in &panel.limits {
                if x.is_finite() {
                    p.hline(
                        HLine::new("", x * k)
                            .color(*c)
                            .width(1.0)
                            .style(LineStyle::dashed_loose()),
                    );
                }
            }
            for (name, c, pts) in &panel.series {
                let scaled: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], p[1] * k]).collect();
                let pts = decimate_min_max(&scaled, super::axes::MAX_PLOT_POINTS);
                p.line(style.line(name, PlotPoints::new(pts)).color(*c));
            }
        });
        rects.push((panel.name, r.response.rect));
    }
    ui.with_layout(egui::Layout::right_to_left(egui::Align::Min), |ui| {
        ui.label(egui::RichText::new("t from the plan's start [s]").small());
    });
    rects
}

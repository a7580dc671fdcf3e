//! The heads-up display: its text lines, the rotor-speed bars, the attitude indicator and
//! the overlay's layout of HUD and plots.

use super::plots::{PlotExtras, PlotStyle, telemetry_plots_with};
use super::{Hud, RotorBars, TelemetryRow};

/// Draw the heads-up display lines.
pub fn hud(ui: &mut egui::Ui, h: &Hud) {
    let mono = |s: String| egui::RichText::new(s).monospace();
    ui.label(mono(format!("t     {:7.2} s", h.t_s)));
    ui.label(mono(format!("speed {:7.2} m/s", h.speed_mps)));
    let clearance = if h.clearance_m.is_finite() {
        format!("clear {:7.2} m", h.clearance_m)
    } else {
        "clear       ∞".to_string()
    };
    ui.label(mono(clearance));
    if !h.solver_status.is_empty() {
        ui.label(mono(h.solver_status.clone()));
    }
    if h.collided {
        ui.label(
            egui::RichText::new("COLLISION")
                .strong()
                .color(egui::Color32::from_rgb(230, 20, 20)),
        );
    }
    if let Some([p, a]) = h.estimate_error {
        ui.label(mono(format!("est.  {:7.2} mm {:.2}°", p * 1e3, a.to_degrees())))
            .on_hover_text(
                "how far the state the controller reads (the estimate, after the latency) is from the true state",
            );
    }
    match &h.rotors {
        Some(r) => {
            ui.horizontal(|ui| {
                attitude_indicator(ui, h.roll_rad, h.pitch_rad, h.thrust_fraction);
                rotor_bars(ui, r);
            });
        }
        None => attitude_indicator(ui, h.roll_rad, h.pitch_rad, h.thrust_fraction),
    }
}

/// Colour of a rotor bar within its range.
pub const ROTOR_COLOR: egui::Color32 = egui::Color32::from_rgb(40, 150, 80);
/// Colour of a rotor bar at a limit.
pub const ROTOR_LIMIT_COLOR: egui::Color32 = egui::Color32::from_rgb(220, 30, 30);

/// Four small vertical bars, the rotor speeds from the lowest (bottom) to the highest
/// (top) speed, labelled 1–4 underneath, red at a limit; as high as the thrust bar.
pub fn rotor_bars(ui: &mut egui::Ui, r: &RotorBars) {
    let (w, gap) = (7.0, 3.0);
    let size = egui::vec2(4.0 * w + 3.0 * gap + 4.0, 64.0);
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    let limits = r.at_limit();
    for (i, f) in r.fractions().into_iter().enumerate() {
        let x0 = rect.left() + 2.0 + i as f32 * (w + gap);
        let bar = egui::Rect::from_min_max(
            egui::pos2(x0, rect.top() + 4.0),
            egui::pos2(x0 + w, rect.bottom() - 14.0),
        );
        let color = if limits[i] {
            ROTOR_LIMIT_COLOR
        } else {
            ROTOR_COLOR
        };
        let filled = egui::Rect::from_min_max(
            egui::pos2(bar.left(), bar.bottom() - bar.height() * f as f32),
            bar.max,
        );
        painter.rect_filled(filled, 0.0, color);
        let stroke = if limits[i] {
            egui::Stroke::new(1.5, ROTOR_LIMIT_COLOR)
        } else {
            egui::Stroke::new(1.0, egui::Color32::DARK_GRAY)
        };
        painter.rect_stroke(bar, 0.0, stroke, egui::StrokeKind::Inside);
        painter.text(
            egui::pos2(bar.center().x, rect.bottom() - 1.0),
            egui::Align2::CENTER_BOTTOM,
            format!("{}", i + 1),
            egui::FontId::proportional(10.0),
            if limits[i] {
                ROTOR_LIMIT_COLOR
            } else {
                egui::Color32::DARK_GRAY
            },
        );
    }
}

/// Clip the convex polygon `poly` to the half-plane `n·(p − c) ≥ 0`.
fn clip_half_plane(poly: &[egui::Pos2], c: egui::Pos2, n: egui::Vec2) -> Vec<egui::Pos2> {
    let d = |p: egui::Pos2| n.dot(p - c);
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (da, db) = (d(a), d(b));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// An artificial horizon (sky above, ground below; the horizon turns with roll and moves
/// with pitch, 45° of pitch = the radius) with a thrust bar (fraction of the maximum
/// thrust) beside it, 64 points high.
pub fn attitude_indicator(ui: &mut egui::Ui, roll_rad: f64, pitch_rad: f64, thrust_fraction: f64) {
    let size = egui::vec2(96.0, 64.0);
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    let r = 30.0;
    let c = rect.left_center() + egui::vec2(r + 2.0, 0.0);
    let circle: Vec<egui::Pos2> = (0..48)
        .map(|i| {
            let a = i as f32 / 48.0 * std::f32::consts::TAU;
            c + egui::vec2(a.cos(), a.sin()) * r
        })
        .collect();
    let ground = egui::Color32::from_rgb(150, 105, 60);
    let sky = egui::Color32::from_rgb(90, 160, 230);
    painter.add(egui::Shape::convex_polygon(
        circle.clone(),
        ground,
        egui::Stroke::NONE,
    ));
    let (roll, pitch) = (
        if roll_rad.is_finite() {
            roll_rad as f32
        } else {
            0.0
        },
        if pitch_rad.is_finite() {
            pitch_rad as f32
        } else {
            0.0
        },
    );
    // Screen y points down; "up" of the horizon turns by −roll, nose-up pitch lowers it.
    let up = egui::vec2(roll.sin(), -roll.cos());
    let offset = (pitch / std::f32::consts::FRAC_PI_4).clamp(-1.2, 1.2) * r;
    let on_line = c - up * offset;
    let sky_poly = clip_half_plane(&circle, on_line, up);
    if sky_poly.len() >= 3 {
        painter.add(egui::Shape::convex_polygon(
            sky_poly,
            sky,
            egui::Stroke::NONE,
        ));
    }
    let along = egui::vec2(-up.y, up.x);
    painter.line_segment(
        [on_line - along * r, on_line + along * r],
        egui::Stroke::new(1.5, egui::Color32::WHITE),
    );
    // The aircraft symbol stays level with the screen.
    let black = egui::Stroke::new(2.0, egui::Color32::BLACK);
    painter.line_segment([c - egui::vec2(14.0, 0.0), c - egui::vec2(4.0, 0.0)], black);
    painter.line_segment([c + egui::vec2(4.0, 0.0), c + egui::vec2(14.0, 0.0)], black);
    painter.circle_stroke(c, r, egui::Stroke::new(1.0, egui::Color32::DARK_GRAY));
    // Thrust bar.
    let f = if thrust_fraction.is_finite() {
        thrust_fraction.clamp(0.0, 1.0) as f32
    } else {
        0.0
    };
    let bar = egui::Rect::from_min_max(
        egui::pos2(c.x + r + 10.0, rect.top() + 4.0),
        egui::pos2(c.x + r + 20.0, rect.bottom() - 14.0),
    );
    painter.rect_stroke(
        bar,
        0.0,
        egui::Stroke::new(1.0, egui::Color32::DARK_GRAY),
        egui::StrokeKind::Inside,
    );
    let filled = egui::Rect::from_min_max(
        egui::pos2(bar.left(), bar.bottom() - bar.height() * f),
        bar.max,
    );
    painter.rect_filled(filled, 0.0, egui::Color32::from_rgb(240, 130, 20));
    painter.text(
        egui::pos2(bar.center().x, rect.bottom() - 1.0),
        egui::Align2::CENTER_BOTTOM,
        format!("T {:.0}%", f * 100.0),
        egui::FontId::proportional(10.0),
        egui::Color32::DARK_GRAY,
    );
}

/// The layout the exporter uses: the HUD in the top-left corner and the four plots in a
/// column on the right, both on translucent panels.
pub fn overlay_layout<S: TelemetryRow>(ui: &mut egui::Ui, h: &Hud, rows: &[S]) {
    overlay_layout_with(ui, h, rows, &PlotExtras::default());
}

/// [`overlay_layout`] with a comparison (its names under the HUD, muted plot lines).
pub fn overlay_layout_with<S: TelemetryRow>(
    ui: &mut egui::Ui,
    h: &Hud,
    rows: &[S],
    extras: &PlotExtras<'_>,
) {
    overlay_columns(ui, h, extras, |ui, width, height| {
        // Four plots plus their captions, the x title and the frame margins.
        let plot_h = ((height - 16.0 - 12.0 - 4.0 * 18.0 - 16.0) / 4.0).max(20.0);
        ui.set_width(width - 12.0);
        telemetry_plots_with(
            ui,
            rows,
            &PlotStyle::overlay("squat-overlay", plot_h),
            extras,
        );
    });
}

/// The overlay with the plan's states and inputs against their limits in the plots
/// column (`squat render --overlay --plots plan`), as the GUI's *plan vs limits* shows.
pub fn overlay_plan_layout(
    ui: &mut egui::Ui,
    h: &Hud,
    profile: &squat_core::trajectory::PlanProfile,
    extras: &PlotExtras<'_>,
) {
    overlay_columns(ui, h, extras, |ui, width, height| {
        let n = super::plan_limit_plot_count(profile) as f32;
        // Each plot with its caption; the column's note and x title.
        let plot_h = ((height - 16.0 - 2.0 * 18.0 - n * 18.0 - 16.0) / n).max(20.0);
        ui.set_width(width - 12.0);
        let style = PlotStyle {
            x_range: None,
            ..PlotStyle::overlay("squat-overlay-plan", plot_h)
        };
        super::plan_limit_plots(ui, profile, &style);
    });
}

/// The HUD at the top left and a plots column at the right, `plots(ui, width, height)`
/// filling it (the column's width and the screen's height, points).
fn overlay_columns(
    ui: &mut egui::Ui,
    h: &Hud,
    extras: &PlotExtras<'_>,
    plots: impl FnOnce(&mut egui::Ui, f32, f32),
) {
    let screen = ui.max_rect();
    // Translucent panels in the visuals' own lightness (light, or dark with `--theme dark`).
    let fill = if ui.visuals().dark_mode {
        egui::Color32::from_rgba_unmultiplied(24, 26, 30, 210)
    } else {
        egui::Color32::from_rgba_unmultiplied(255, 255, 255, 200)
    };
    let frame = egui::Frame::new()
        .fill(fill)
        .corner_radius(4.0)
        .inner_margin(6.0);
    egui::Area::new(egui::Id::unique("squat-hud"))
        .fixed_pos(screen.min + egui::vec2(8.0, 8.0))
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            frame.show(ui, |ui| {
                hud(ui, h);
                if let Some([a, b]) = extras.labels {
                    ui.label(egui::RichText::new(format!("solid: A {a}")).small());
                    ui.label(
                        egui::RichText::new(format!("ghost: B {b}"))
                            .small()
                            .color(egui::Color32::from_rgb(120, 80, 190)),
                    );
                }
            });
        });
    let width = (screen.width() * 0.34).max(120.0);
    egui::Area::new(egui::Id::unique("squat-plots"))
        .fixed_pos(egui::pos2(screen.max.x - width - 8.0, screen.min.y + 8.0))
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            frame.show(ui, |ui| {
                ui.spacing_mut().item_spacing.y = 2.0;
                plots(ui, width, screen.height());
            });
        });
}

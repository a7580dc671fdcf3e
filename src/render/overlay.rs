//! The 2-D overlay: telemetry plots and a heads-up display, as plain egui code.
//!
//! [`telemetry_plots`] and [`hud`] only take an `egui::Ui`, so the GUI calls them in its
//! panels and the headless exporter calls them through [`OverlayRenderer`], which runs an
//! egui pass offscreen and paints it over an already rendered frame with `egui_wgpu`.
//!
//! The plots are the seeds' four: position error norm (m), attitude error angle (rad),
//! applied moment (N·m, three components) and applied thrust (N), over sim time.

use egui_plot::{Legend, Line, Plot, PlotPoints};

/// One telemetry row as the plots need it. Implemented for `crate::sim::Sample`; any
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
}

/// At most this many points per plotted line; longer series are decimated evenly.
const MAX_PLOT_POINTS: usize = 500;

fn series<S: TelemetryRow>(rows: &[S], f: impl Fn(&S) -> f64) -> PlotPoints<'static> {
    let step = rows.len().div_ceil(MAX_PLOT_POINTS).max(1);
    let mut pts: Vec<[f64; 2]> = rows.iter().step_by(step).map(|r| [r.t_s(), f(r)]).collect();
    // Always include the latest sample so the plot reaches the current time.
    if let Some(last) = rows.last()
        && !(rows.len() - 1).is_multiple_of(step)
    {
        pts.push([last.t_s(), f(last)]);
    }
    PlotPoints::new(pts)
}

/// A short axis label: `0`, `12`, `0.25`, `3e-6`.
pub fn compact(v: f64) -> String {
    let a = v.abs();
    if a < 1e-12 {
        "0".to_string()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 10.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// How [`telemetry_plots`] draws: the exporter's overlay uses [`PlotStyle::overlay`]; the
/// GUI uses a leaner style (no plot background, a sparse grid, wider lines, the x axis
/// pinned to its rolling window), because on a software rasteriser every filled pixel counts.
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
    /// Opacity of the moment legend's background.
    pub legend_alpha: f32,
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
            legend_alpha: 0.6,
        }
    }

    /// A non-interactive plot named `name` in this style.
    pub fn plot(&self, name: &str) -> Plot<'static> {
        let mut plot = Plot::new(format!("{}-{name}", self.id_salt))
            .height(self.height)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .allow_double_click_reset(false)
            .show_x(false)
            .show_y(false)
            .y_axis_min_width(28.0)
            .y_axis_formatter(|mark, _range| compact(mark.value))
            .include_y(0.0);
        if !self.background {
            plot = plot.show_background(false).grid_spacing(24.0..=160.0);
        }
        if let Some([a, b]) = self.x_range {
            plot = plot.include_x(a).include_x(b);
        }
        plot
    }

    /// A line in this style.
    pub fn line<'a>(&self, name: &str, points: PlotPoints<'a>) -> Line<'a> {
        let line = Line::new(name, points);
        match self.line_width {
            Some(w) => line.width(w),
            None => line,
        }
    }
}

/// What the plots draw besides the flight's own lines.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlotExtras<'a> {
    /// The other flight of an A/B comparison, drawn as muted lines under the flight's own.
    pub ghost: Option<&'a [crate::sim::Sample]>,
    /// Names of the two flights (solid, ghost), shown by the overlay's HUD.
    pub labels: Option<[&'a str; 2]>,
    /// A vertical cursor at this sim time in every plot (the scrubbed instant), s.
    pub cursor_s: Option<f64>,
}

/// A colour faded towards grey for the ghost's lines.
fn muted(c: egui::Color32) -> egui::Color32 {
    let m = |x: u8| ((x as u16 + 2 * 170) / 3) as u8;
    egui::Color32::from_rgba_unmultiplied(m(c.r()), m(c.g()), m(c.b()), 200)
}

/// Draw the four telemetry plots stacked vertically over the full width of `ui`.
pub fn telemetry_plots<S: TelemetryRow>(ui: &mut egui::Ui, rows: &[S], style: &PlotStyle) {
    telemetry_plots_with(ui, rows, style, &PlotExtras::default());
}

/// [`telemetry_plots`] with a comparison's muted lines and a time cursor.
pub fn telemetry_plots_with<S: TelemetryRow>(
    ui: &mut egui::Ui,
    rows: &[S],
    style: &PlotStyle,
    extras: &PlotExtras<'_>,
) {
    let caption = |ui: &mut egui::Ui, text: &str| {
        ui.label(egui::RichText::new(text).small().strong());
    };
    let cursor = |p: &mut egui_plot::PlotUi<'_>| {
        if let Some(t) = extras.cursor_s {
            p.vline(
                egui_plot::VLine::new("now", t)
                    .color(egui::Color32::from_rgb(90, 90, 90))
                    .width(1.0),
            );
        }
    };
    let one = |ui: &mut egui::Ui,
               id: &str,
               name: &str,
               color: egui::Color32,
               f: &dyn Fn(&dyn TelemetryRow) -> f64| {
        style.plot(id).show(ui, |p| {
            if let Some(g) = extras.ghost {
                p.line(style.line("", series(g, |r| f(r))).color(muted(color)));
            }
            p.line(style.line(name, series(rows, |r| f(r))).color(color));
            cursor(p);
        });
    };
    caption(ui, "position error [m]");
    one(
        ui,
        "pos",
        "‖e_p‖",
        egui::Color32::from_rgb(40, 110, 230),
        &|r| r.position_error_m(),
    );
    caption(ui, "attitude error [rad]");
    one(
        ui,
        "att",
        "e_R",
        egui::Color32::from_rgb(160, 60, 200),
        &|r| r.attitude_error_rad(),
    );
    caption(ui, "moment [N·m]");
    style
        .plot("moment")
        .legend(Legend::default().background_alpha(style.legend_alpha))
        .show(ui, |p| {
            let colors = [
                egui::Color32::from_rgb(220, 50, 50),
                egui::Color32::from_rgb(40, 170, 60),
                egui::Color32::from_rgb(40, 90, 230),
            ];
            if let Some(g) = extras.ghost {
                for (i, color) in colors.iter().enumerate() {
                    p.line(
                        style
                            .line("", series(g, |r| r.moment_nm()[i]))
                            .color(muted(*color)),
                    );
                }
            }
            for (i, name) in ["Mx", "My", "Mz"].into_iter().enumerate() {
                p.line(
                    style
                        .line(name, series(rows, |r| r.moment_nm()[i]))
                        .color(colors[i]),
                );
            }
            cursor(p);
        });
    caption(ui, "thrust [N]");
    one(
        ui,
        "thrust",
        "T",
        egui::Color32::from_rgb(240, 130, 20),
        &|r| r.thrust_n(),
    );
}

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
    let screen = ui.max_rect();
    let frame = egui::Frame::new()
        .fill(egui::Color32::from_rgba_unmultiplied(255, 255, 255, 200))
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
    // Four plots plus their captions and the frame margins.
    let plot_h = ((screen.height() - 16.0 - 12.0 - 4.0 * 18.0) / 4.0).max(20.0);
    egui::Area::new(egui::Id::unique("squat-plots"))
        .fixed_pos(egui::pos2(screen.max.x - width - 8.0, screen.min.y + 8.0))
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            frame.show(ui, |ui| {
                ui.set_width(width - 12.0);
                ui.spacing_mut().item_spacing.y = 2.0;
                telemetry_plots_with(
                    ui,
                    rows,
                    &PlotStyle::overlay("squat-overlay", plot_h),
                    extras,
                );
            });
        });
}

/// Paints egui output over a frame offscreen: owns an egui context and an
/// `egui_wgpu::Renderer` for one target format.
pub struct OverlayRenderer {
    ctx: egui::Context,
    renderer: egui_wgpu::Renderer,
    /// Screen size of the previous paint; a new size re-runs the layout pass.
    last_size: Option<[u32; 2]>,
}

impl OverlayRenderer {
    /// Create the egui context (animations off, for reproducible frames) and renderer.
    pub fn new(device: &wgpu::Device, target_format: wgpu::TextureFormat) -> Self {
        let ctx = egui::Context::default();
        ctx.all_styles_mut(|s| s.animation_time = 0.0);
        ctx.set_visuals(egui::Visuals::light());
        let renderer = egui_wgpu::Renderer::new(
            device,
            target_format,
            egui_wgpu::RendererOptions::PREDICTABLE,
        );
        Self {
            ctx,
            renderer,
            last_size: None,
        }
    }

    /// Run `ui_fn` and paint its output over `target` (loaded, not cleared). `t_s` is the
    /// time given to egui (use sim time, never wall time). The first paint at a size runs
    /// the egui pass twice so layouts that size themselves from the previous pass settle;
    /// later paints run it once (the previous frame's layout is already settled).
    #[allow(clippy::too_many_arguments)]
    pub fn paint(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size_px: [u32; 2],
        t_s: f64,
        mut ui_fn: impl FnMut(&mut egui::Ui),
    ) {
        let ppp = (size_px[1] as f32 / 540.0).clamp(0.6, 2.0);
        let screen = egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(size_px[0] as f32 / ppp, size_px[1] as f32 / ppp),
        );
        let mut output = None;
        let mut to_free = Vec::new();
        let passes = if self.last_size == Some(size_px) {
            1
        } else {
            2
        };
        self.last_size = Some(size_px);
        for _ in 0..passes {
            let mut raw = egui::RawInput {
                screen_rect: Some(screen),
                time: Some(t_s),
                max_texture_side: Some(device.limits().max_texture_dimension_2d as usize),
                ..Default::default()
            };
            raw.viewports
                .entry(egui::ViewportId::ROOT)
                .or_default()
                .native_pixels_per_point = Some(ppp);
            let out = self.ctx.run_ui(raw, &mut ui_fn);
            // Apply every texture delta of every pass so none is lost.
            for (id, deltas) in &out.textures_delta.set {
                for delta in deltas {
                    self.renderer.update_texture(device, queue, *id, delta);
                }
            }
            to_free.extend(out.textures_delta.free.iter().copied());
            output = Some(out);
        }
        let out = output.expect("at least one pass ran");
        let jobs = self.ctx.tessellate(out.shapes, out.pixels_per_point);
        let screen_desc = egui_wgpu::ScreenDescriptor {
            size_in_pixels: size_px,
            pixels_per_point: out.pixels_per_point,
        };
        let extra = self
            .renderer
            .update_buffers(device, queue, encoder, &jobs, &screen_desc);
        if !extra.is_empty() {
            queue.submit(extra);
        }
        let mut pass = encoder
            .begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("squat overlay"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            })
            .forget_lifetime();
        self.renderer.render(&mut pass, &jobs, &screen_desc);
        drop(pass);
        // Freed only after painting, as egui requires.
        for id in &to_free {
            self.renderer.free_texture(id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Row(f64);
    impl TelemetryRow for Row {
        fn t_s(&self) -> f64 {
            self.0
        }
        fn position_error_m(&self) -> f64 {
            self.0 * 2.0
        }
        fn attitude_error_rad(&self) -> f64 {
            0.0
        }
        fn moment_nm(&self) -> [f64; 3] {
            [0.0; 3]
        }
        fn thrust_n(&self) -> f64 {
            1.0
        }
    }

    #[test]
    fn series_is_decimated_and_keeps_last_point() {
        let rows: Vec<Row> = (0..2001).map(|i| Row(i as f64 * 0.01)).collect();
        let pts = series(&rows, |r| r.position_error_m());
        let pts = pts.points();
        assert!(pts.len() <= MAX_PLOT_POINTS + 1, "{}", pts.len());
        let last = pts.last().unwrap();
        assert!((last.x - 20.0).abs() < 1e-9 && (last.y - 40.0).abs() < 1e-9);
    }

    #[test]
    fn axis_labels_are_compact() {
        assert_eq!(compact(0.0), "0");
        assert_eq!(compact(0.25), "0.25");
        assert_eq!(compact(2.0), "2");
        assert_eq!(compact(150.0), "150");
        assert_eq!(compact(-0.000002), "-2e-6");
    }
}

#[cfg(test)]
mod compact_tests {
    use super::compact;

    #[test]
    fn axis_labels_are_short() {
        assert_eq!(compact(0.0), "0");
        assert_eq!(compact(2.5), "2.5");
        assert_eq!(compact(2.0), "2");
        assert_eq!(compact(120.0), "120");
        assert_eq!(compact(0.0001), "1e-4");
        assert_eq!(compact(-3e-6), "-3e-6");
    }
}

//! [`OverlayRenderer`]: paints an egui layout (the plots and HUD) over an offscreen
//! target, for the exporter and the offscreen host.

use crate::scene::Theme;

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

    /// Paint with egui's light visuals for [`Theme::Light`], its dark ones for
    /// [`Theme::Dark`].
    pub fn set_theme(&mut self, theme: Theme) {
        self.ctx.set_visuals(match theme {
            Theme::Light => egui::Visuals::light(),
            Theme::Dark => egui::Visuals::dark(),
        });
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

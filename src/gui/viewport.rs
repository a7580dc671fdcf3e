//! The 3-D view inside egui: an `egui_wgpu` paint callback. In `prepare` the shared
//! [`SceneRenderer`] draws the frame's scene into an offscreen texture (in egui's encoder);
//! in `paint` a one-triangle pipeline samples that texture over the callback's viewport.
//! Rendering offscreen lets the 3-D view run at a lower resolution than the window (the
//! blit upscales with linear filtering) and keeps the renderer window-free.
//!
//! The translucent panels over the view (HUD, Loops) get their background from the blit
//! too ([`Backdrops`]): egui blending a large translucent rectangle is one of the dearest
//! things a software rasteriser draws (about 6 ms a frame for the Loops panel on lavapipe),
//! while the blit shades those pixels anyway, so mixing the panel colour in there is free.

use std::sync::{Arc, Mutex};

use egui::PaintCallbackInfo;
use egui_wgpu::{CallbackResources, CallbackTrait, ScreenDescriptor};

use squat_render::{Camera, Scene, SceneRenderer};

const BLIT_WGSL: &str = r#"
struct Out {
    @builtin(position) pos: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> Out {
    var p = array<vec2<f32>, 3>(vec2<f32>(-1.0, -3.0), vec2<f32>(-1.0, 1.0), vec2<f32>(3.0, 1.0));
    var o: Out;
    o.pos = vec4<f32>(p[i], 0.0, 1.0);
    o.uv = vec2<f32>(p[i].x * 0.5 + 0.5, 0.5 - p[i].y * 0.5);
    return o;
}

@group(0) @binding(0) var t_color: texture_2d<f32>;
@group(0) @binding(1) var s_color: sampler;

struct Backdrops {
    // x: how many; the rest unused.
    count: vec4<u32>,
    // Per backdrop: min.x, min.y, max.x, max.y in framebuffer pixels.
    rect: array<vec4<f32>, 4>,
    // Per backdrop: colour (in the target's encoding) and alpha.
    color: array<vec4<f32>, 4>,
    // Per backdrop: corner radius in pixels.
    radius: array<vec4<f32>, 4>,
};
@group(0) @binding(2) var<uniform> backdrops: Backdrops;

@fragment
fn fs_main(o: Out) -> @location(0) vec4<f32> {
    var rgb = textureSample(t_color, s_color, o.uv).rgb;
    for (var i = 0u; i < min(backdrops.count.x, 4u); i = i + 1u) {
        let r = backdrops.rect[i];
        let half = (r.zw - r.xy) * 0.5;
        let rad = backdrops.radius[i].x;
        let q = abs(o.pos.xy - (r.xy + half)) - half + vec2<f32>(rad, rad);
        let d = length(max(q, vec2<f32>(0.0, 0.0))) + min(max(q.x, q.y), 0.0) - rad;
        if d <= 0.0 {
            let c = backdrops.color[i];
            rgb = mix(rgb, c.rgb, c.a);
        }
    }
    return vec4<f32>(rgb, 1.0);
}

// The same without backdrops, for the parts of the view no backdrop touches (the loop and
// its distance tests would otherwise run for every pixel: llvmpipe runs them under a lane
// mask whether or not any lane is inside).
@fragment
fn fs_plain(o: Out) -> @location(0) vec4<f32> {
    return vec4<f32>(textureSample(t_color, s_color, o.uv).rgb, 1.0);
}
"#;

/// Most backdrops one frame draws.
pub const MAX_BACKDROPS: usize = 4;

/// A panel background the blit paints under an egui panel over the 3-D view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Backdrop {
    /// Where, egui points.
    pub rect: egui::Rect,
    /// Colour (unmultiplied sRGB with alpha).
    pub color: egui::Color32,
    /// Corner radius, points.
    pub corner_radius: f32,
}

/// The backdrops of the frame being laid out, shared between the panel code (which adds
/// them as it lays the panels out) and the paint callback (which draws them in `prepare`,
/// after the layout).
#[derive(Clone, Debug, Default)]
pub struct Backdrops(Arc<Mutex<Vec<Backdrop>>>);

impl Backdrops {
    /// Forget the previous frame's backdrops.
    pub fn clear(&self) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    /// Add one; `false` (nothing added) when the frame already has [`MAX_BACKDROPS`].
    pub fn push(&self, b: Backdrop) -> bool {
        let mut v = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if v.len() >= MAX_BACKDROPS {
            return false;
        }
        v.push(b);
        true
    }

    /// The backdrops added so far.
    pub fn get(&self) -> Vec<Backdrop> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// The translucent fill of a panel over the 3-D view, `alpha` of 255 opaque: white in the
/// light theme, the panels' colour in the dark one (the text colour follows the theme).
pub fn overlay_fill(visuals: &egui::Visuals, alpha: u8) -> egui::Color32 {
    if visuals.dark_mode {
        let c = visuals.panel_fill;
        egui::Color32::from_rgba_unmultiplied(c.r(), c.g(), c.b(), alpha)
    } else {
        egui::Color32::from_rgba_unmultiplied(255, 255, 255, alpha)
    }
}

/// An egui frame with `margin` and a background `fill` with `corner_radius` around
/// `add_contents`. When the frame lies inside the 3-D `view` (whose blit then paints the
/// background) its fill goes to `backdrops`; otherwise egui paints it.
pub fn backdrop_frame<R>(
    ui: &mut egui::Ui,
    view: egui::Rect,
    backdrops: &Backdrops,
    fill: egui::Color32,
    corner_radius: f32,
    margin: f32,
    add_contents: impl FnOnce(&mut egui::Ui) -> R,
) -> egui::InnerResponse<R> {
    let background = ui.painter().add(egui::Shape::Noop);
    let inner = egui::Frame::new()
        .inner_margin(margin)
        .show(ui, add_contents);
    let rect = inner.response.rect;
    let in_view = view.contains_rect(rect);
    if !(in_view
        && backdrops.push(Backdrop {
            rect,
            color: fill,
            corner_radius,
        }))
    {
        ui.painter().set(
            background,
            egui::epaint::RectShape::filled(rect, corner_radius, fill),
        );
    }
    inner
}

#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct BackdropUniform {
    count: [u32; 4],
    rect: [[f32; 4]; MAX_BACKDROPS],
    color: [[f32; 4]; MAX_BACKDROPS],
    radius: [[f32; 4]; MAX_BACKDROPS],
}

struct Target {
    size: [u32; 2],
    view: wgpu::TextureView,
    bind_group: wgpu::BindGroup,
}

/// GPU state of the 3-D view, kept in egui_wgpu's callback resources.
pub struct ViewResources {
    renderer: SceneRenderer,
    format: wgpu::TextureFormat,
    pipeline: wgpu::RenderPipeline,
    /// The blit without backdrops (`fs_plain`).
    plain_pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    backdrop_buffer: wgpu::Buffer,
    target: Option<Target>,
}

impl ViewResources {
    /// Pipelines for drawing into (and blitting onto) targets of `format`, the scene with
    /// `msaa_samples` (1 or 4) samples.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, msaa_samples: u32) -> Self {
        let renderer = SceneRenderer::new(device, format, msaa_samples);
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("squat gui blit"),
            source: wgpu::ShaderSource::Wgsl(BLIT_WGSL.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("squat gui blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("squat gui blit"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let blit = |entry: &str| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("squat gui blit"),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets: &[Some(format.into())],
                }),
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                multiview_mask: None,
                cache: None,
            })
        };
        let pipeline = blit("fs_main");
        let plain_pipeline = blit("fs_plain");
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("squat gui blit"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let backdrop_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("squat gui backdrops"),
            size: std::mem::size_of::<BackdropUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            renderer,
            format,
            pipeline,
            plain_pipeline,
            layout,
            sampler,
            backdrop_buffer,
            target: None,
        }
    }

    fn ensure_target(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        if self.target.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("squat gui 3-D view"),
            size: wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: self.format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("squat gui blit"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: self.backdrop_buffer.as_entire_binding(),
                },
            ],
        });
        self.target = Some(Target {
            size,
            view,
            bind_group,
        });
    }
}

/// One frame of the 3-D view: the scene, the camera and the offscreen resolution.
pub struct ViewCallback {
    /// What to draw.
    pub scene: Arc<Scene>,
    /// From where.
    pub camera: Camera,
    /// Offscreen resolution, pixels (the blit stretches it over the callback's rect).
    pub size_px: [u32; 2],
    /// Panel backgrounds the blit paints (read in `prepare`, after the layout).
    pub backdrops: Backdrops,
    /// The scene's colours (background, floor, grid, ambient light).
    pub theme: squat_render::Theme,
}

impl CallbackTrait for ViewCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(res) = resources.get_mut::<ViewResources>() else {
            return Vec::new();
        };
        if res.renderer.theme() != self.theme {
            res.renderer.set_theme(self.theme);
        }
        let max = device.limits().max_texture_dimension_2d;
        let size = [self.size_px[0].clamp(1, max), self.size_px[1].clamp(1, max)];
        res.ensure_target(device, size);
        let mut u = BackdropUniform::default();
        let ppp = screen.pixels_per_point;
        let srgb = res.format.is_srgb();
        for (i, b) in self.backdrops.get().iter().take(MAX_BACKDROPS).enumerate() {
            let r = b.rect;
            u.rect[i] = [r.min.x * ppp, r.min.y * ppp, r.max.x * ppp, r.max.y * ppp];
            let [cr, cg, cb, ca] = b.color.to_srgba_unmultiplied();
            let enc = |c: u8| {
                let x = f32::from(c) / 255.0;
                // An sRGB target stores linear values (the hardware encodes them).
                if srgb {
                    egui::ecolor::linear_f32_from_gamma_u8(c)
                } else {
                    x
                }
            };
            u.color[i] = [enc(cr), enc(cg), enc(cb), f32::from(ca) / 255.0];
            u.radius[i] = [b.corner_radius * ppp, 0.0, 0.0, 0.0];
            u.count[0] = i as u32 + 1;
        }
        queue.write_buffer(&res.backdrop_buffer, 0, bytemuck::bytes_of(&u));
        let Some(target) = &res.target else {
            return Vec::new();
        };
        res.renderer.render(
            device,
            queue,
            encoder,
            &target.view,
            size,
            &self.scene,
            &self.camera,
        );
        Vec::new()
    }

    fn paint(
        &self,
        info: PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        let Some(res) = resources.get::<ViewResources>() else {
            return;
        };
        let Some(target) = &res.target else {
            return;
        };
        pass.set_bind_group(0, &target.bind_group, &[]);
        let ppp = info.pixels_per_point;
        let px = |r: egui::Rect| {
            [
                (r.min.x * ppp).floor() as i32,
                (r.min.y * ppp).floor() as i32,
                (r.max.x * ppp).ceil() as i32,
                (r.max.y * ppp).ceil() as i32,
            ]
        };
        let vp = info.viewport_in_pixels();
        let clip = info.clip_rect_in_pixels();
        let area = [
            vp.left_px.max(clip.left_px),
            vp.top_px.max(clip.top_px),
            (vp.left_px + vp.width_px).min(clip.left_px + clip.width_px),
            (vp.top_px + vp.height_px).min(clip.top_px + clip.height_px),
        ];
        let backdrops: Vec<[i32; 4]> = self
            .backdrops
            .get()
            .iter()
            .take(MAX_BACKDROPS)
            .map(|b| px(b.rect))
            .collect();
        for (cell, with_backdrops) in blit_cells(area, &backdrops) {
            pass.set_pipeline(if with_backdrops {
                &res.pipeline
            } else {
                &res.plain_pipeline
            });
            pass.set_scissor_rect(
                cell[0] as u32,
                cell[1] as u32,
                (cell[2] - cell[0]) as u32,
                (cell[3] - cell[1]) as u32,
            );
            pass.draw(0..3, 0..1);
        }
    }
}

/// Split the pixel rectangle `area` (`[x0, y0, x1, y1)`) into disjoint cells along the
/// edges of the `backdrops` (pixel rectangles, in any place): each cell with whether some
/// backdrop overlaps it (drawn with the backdrop shader) or none does (the plain blit).
/// Together the cells cover `area` exactly.
fn blit_cells(area: [i32; 4], backdrops: &[[i32; 4]]) -> Vec<([i32; 4], bool)> {
    if area[0] >= area[2] || area[1] >= area[3] {
        return Vec::new();
    }
    let edges = |lo: usize, hi: usize| {
        let mut v = vec![area[lo], area[hi]];
        for b in backdrops {
            v.push(b[lo].clamp(area[lo], area[hi]));
            v.push(b[hi].clamp(area[lo], area[hi]));
        }
        v.sort_unstable();
        v.dedup();
        v
    };
    let (xs, ys) = (edges(0, 2), edges(1, 3));
    let mut cells: Vec<([i32; 4], bool)> = Vec::new();
    for y in ys.windows(2) {
        for x in xs.windows(2) {
            let cell = [x[0], y[0], x[1], y[1]];
            let hit = backdrops
                .iter()
                .any(|b| b[0] < cell[2] && cell[0] < b[2] && b[1] < cell[3] && cell[1] < b[3]);
            // Merge with the cell to the left in the same row when the shader is the same.
            match cells.last_mut() {
                Some((last, h)) if *h == hit && last[1] == cell[1] && last[2] == cell[0] => {
                    last[2] = cell[2];
                }
                _ => cells.push((cell, hit)),
            }
        }
    }
    cells
}

#[cfg(test)]
mod tests {
    use super::blit_cells;

    #[test]
    fn blit_cells_cover_the_area_once_and_mark_the_backdrops() {
        let area = [300, 0, 940, 680];
        let backdrops = [
            [308, 8, 530, 200],
            [650, 340, 935, 672],
            [900, 600, 1000, 700],
        ];
        let cells = blit_cells(area, &backdrops);
        let mut count = vec![0u8; 640 * 680];
        for (c, hit) in &cells {
            assert!(c[0] < c[2] && c[1] < c[3], "{c:?}");
            let touches = backdrops
                .iter()
                .any(|b| b[0] < c[2] && c[0] < b[2] && b[1] < c[3] && c[1] < b[3]);
            assert_eq!(*hit, touches, "{c:?}");
            for y in c[1]..c[3] {
                for x in c[0]..c[2] {
                    count[y as usize * 640 + (x - 300) as usize] += 1;
                }
            }
        }
        assert!(
            count.iter().all(|&n| n == 1),
            "every pixel in exactly one cell"
        );
        // Every backdrop pixel inside the area is in a backdrop cell.
        for b in &backdrops {
            for y in b[1].max(area[1])..b[3].min(area[3]) {
                for x in b[0].max(area[0])..b[2].min(area[2]) {
                    assert!(cells.iter().any(|(c, hit)| *hit
                        && c[0] <= x
                        && x < c[2]
                        && c[1] <= y
                        && y < c[3]));
                }
            }
        }
        // Rows without backdrops are one plain cell each: few draws.
        assert!(cells.len() <= 20, "{}", cells.len());
        assert_eq!(blit_cells([5, 5, 5, 9], &backdrops), Vec::new());
        assert_eq!(blit_cells(area, &[]), vec![(area, false)]);
    }
}

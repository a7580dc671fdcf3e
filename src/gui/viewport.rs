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

use crate::render::{Camera, Scene, SceneRenderer};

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
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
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
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
        });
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
        _info: PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &CallbackResources,
    ) {
        let Some(res) = resources.get::<ViewResources>() else {
            return;
        };
        let Some(target) = &res.target else {
            return;
        };
        pass.set_pipeline(&res.pipeline);
        pass.set_bind_group(0, &target.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}

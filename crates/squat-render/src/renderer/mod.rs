//! [`SceneRenderer`]: draws a [`Scene`] into any colour target with wgpu.
//!
//! The renderer owns its multisampled colour and depth attachments (recreated when the
//! size changes) and resolves into the caller's target view, so the same code serves a
//! window surface and an offscreen texture. Per frame it only rewrites three growable
//! buffers (globals, mesh instances, line segments); meshes are uploaded once.
//!
//! Draw order: first the key light's depth pass into the shadow map (the obstacles, however
//! faded, the vehicle and the markers, from a directional light fitted to the world), then
//! opaque meshes (depth write), ribbons (depth test, blended), translucent meshes (depth
//! test, no depth write, blended, back to front) — faded obstacles, the contact shadow under
//! the vehicle, the collision halo and the sensing sphere — and last the collision ring.
//!
//! Lighting (`shaders/mesh.wgsl`): hemisphere ambient, the key light with soft (PCF)
//! shadows, a weak headlight, and a fade towards the background with distance from the eye
//! (a depth cue in large worlds). Everything it uses is in wgpu's downlevel defaults: one
//! 1024² depth texture sampled through a comparison sampler.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};

mod build;
mod setup;

use build::to_f32_mat;

use super::camera::Camera;
use super::mesh::{self, MeshData, Vertex};
use super::scene::{Polyline, Rgba, Scene, Theme, palette};
use squat_core::world::{Axis, Shape};

/// Depth attachment format (also the shadow map's).
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Side of the square shadow map, texels (4 MiB of depth; wgpu's downlevel defaults allow
/// 2048): the forest's bounds get texels of about 6 cm, a 10 m room 1 cm, and the depth pass
/// costs lavapipe about 9 ms of CPU a frame in the forest.
const SHADOW_MAP_PX: u32 = 1024;

/// Direction towards the key light (world frame, z up; normalised when used): from the
/// default camera's right, 55° above the horizon, so shadows fall to its left, on the floor
/// in view, and the faces turned to the camera's right are lit.
pub const KEY_LIGHT_DIR: [f64; 3] = [0.32, -0.47, 0.82];

/// [`KEY_LIGHT_DIR`], normalised.
pub fn key_light_direction() -> Vector3<f64> {
    Vector3::from(KEY_LIGHT_DIR).normalize()
}

/// Alpha of obstacles the planner has not sensed yet.
const UNKNOWN_ALPHA: f32 = 0.22;
/// Alpha of obstacles in see-through mode.
const SEE_THROUGH_ALPHA: f32 = 0.35;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light_dir: [f32; 4],
    viewport: [f32; 4],
    shadow: [f32; 4],
    fog: [f32; 4],
    fog_color: [f32; 4],
    sky: [f32; 4],
    ground: [f32; 4],
}

/// Per-instance data of a mesh draw (see `shaders/mesh.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Instance {
    model: [[f32; 4]; 4],
    normal: [[f32; 4]; 3],
    color: [f32; 4],
}

/// One ribbon segment (see `shaders/line.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Segment {
    p0_width: [f32; 4],
    p1: [f32; 4],
    c0: [f32; 4],
    c1: [f32; 4],
    /// x: share of the depth fade; y: width in metres (0: pixels only).
    style: [f32; 4],
}

/// Which unit mesh an instance uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum MeshKind {
    Cube = 0,
    Cylinder = 1,
    Sphere = 2,
    /// A coarser sphere for spheres drawn small on screen (plan knots, markers, far
    /// obstacles): a quarter of the triangles, within a third of a pixel of the fine one.
    SphereCoarse = 3,
    /// The unit disc's square, `[-1, 1]²` at z = 0 facing +z (the contact shadow).
    Quad = 4,
}

const MESH_COUNT: usize = 5;

/// Spheres whose projected radius is below this many pixels use the coarse mesh.
const COARSE_SPHERE_MAX_PX: f64 = 16.0;

#[derive(Clone, Copy, Debug)]
struct MeshRange {
    first_index: u32,
    index_count: u32,
    base_vertex: i32,
}

impl MeshRange {
    /// Draw instances `instances` of this mesh.
    fn draw(&self, pass: &mut wgpu::RenderPass<'_>, instances: std::ops::Range<u32>) {
        pass.draw_indexed(
            self.first_index..self.first_index + self.index_count,
            self.base_vertex,
            instances,
        );
    }
}

/// Draw each mesh's instance range of `ranges` (mesh k's instances `start..end`; empty
/// ranges are skipped).
fn draw_mesh_ranges(
    pass: &mut wgpu::RenderPass<'_>,
    meshes: &[MeshRange; MESH_COUNT],
    ranges: &[(u32, u32)],
) {
    for (m, &(start, end)) in meshes.iter().zip(ranges) {
        if end > start {
            m.draw(pass, start..end);
        }
    }
}

/// A growable GPU buffer that keeps its allocation between frames.
struct GrowBuffer {
    buffer: wgpu::Buffer,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl GrowBuffer {
    fn new(
        device: &wgpu::Device,
        label: &'static str,
        usage: wgpu::BufferUsages,
        capacity: u64,
    ) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: capacity,
            usage,
            mapped_at_creation: false,
        });
        Self {
            buffer,
            capacity,
            usage,
            label,
        }
    }

    /// Upload `data`, growing (to the next power of two) when it does not fit.
    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, data: &[u8]) {
        let needed = data.len() as u64;
        if needed > self.capacity {
            self.capacity = needed.next_power_of_two();
            self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: self.capacity,
                usage: self.usage,
                mapped_at_creation: false,
            });
        }
        if !data.is_empty() {
            queue.write_buffer(&self.buffer, 0, data);
        }
    }
}

/// Attachments sized for one viewport.
struct Attachments {
    size: [u32; 2],
    msaa_view: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
}

/// Draws [`Scene`]s with wgpu; knows nothing of windows.
pub struct SceneRenderer {
    format: wgpu::TextureFormat,
    msaa_samples: u32,
    srgb_target: bool,
    opaque_pipeline: wgpu::RenderPipeline,
    translucent_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    shadow_pipeline: wgpu::RenderPipeline,
    globals_buffer: wgpu::Buffer,
    globals_bind_group: wgpu::BindGroup,
    /// Binds the globals only: the shadow pass writes the texture the main pass samples.
    shadow_bind_group: wgpu::BindGroup,
    shadow_view: wgpu::TextureView,
    vertex_buffer: wgpu::Buffer,
    index_buffer: wgpu::Buffer,
    meshes: [MeshRange; MESH_COUNT],
    instance_buffer: GrowBuffer,
    segment_buffer: GrowBuffer,
    attachments: Option<Attachments>,
    // Scratch space reused every frame.
    opaque: [Vec<Instance>; MESH_COUNT],
    translucent: Vec<(f32, MeshKind, Instance)>,
    /// What the shadow pass draws, per mesh.
    casters: [Vec<Instance>; MESH_COUNT],
    /// World → shadow-map clip space of the frame being built, and one texel's size, m.
    light_view_proj: Matrix4<f64>,
    shadow_texel_m: f64,
    /// The depth fade of the frame being built (see `Globals::fog` in `common.wgsl`).
    fog: [f32; 4],
    /// The share of the depth fade given to the meshes being pushed (1, less for the
    /// vehicle).
    mesh_fog: f32,
    segments: Vec<Segment>,
    /// Segments drawn after the translucent meshes (the collision ring), so no halo or
    /// sensing sphere tints them.
    late_segments: Vec<Segment>,
    /// `segments`, each repeated once per ribbon corner, as uploaded.
    segment_vertices: Vec<Segment>,
    instance_bytes: Vec<Instance>,
    /// Pixels per metre at one metre from the eye in the frame being built.
    px_per_m_at_1m: f64,
    /// The eye of the frame being built.
    build_eye: Vector3<f64>,
    /// Colours of the background, the floor and its grid, and the ambient light.
    theme: Theme,
}

/// Where [`SceneRenderer::upload_instances`] put each group: the opaque instances of each
/// mesh, the first translucent instance, the early segments and all segments.
struct Uploaded {
    opaque_ranges: [(u32, u32); MESH_COUNT],
    caster_ranges: [(u32, u32); MESH_COUNT],
    translucent_start: u32,
    early_segments: u32,
    total: u32,
}

impl SceneRenderer {
    /// Create the pipelines and upload the unit meshes. `target_format` is the format of
    /// the views later passed to [`Self::render`]; `msaa_samples` is 1 or 4 (other values
    /// are rounded to one of these).
    pub fn new(
        device: &wgpu::Device,
        target_format: wgpu::TextureFormat,
        msaa_samples: u32,
    ) -> Self {
        let msaa_samples = if msaa_samples >= 4 { 4 } else { 1 };
        let b = setup::bindings(device);
        let pipelines = setup::pipelines(
            device,
            [&b.layout, &b.shadow_layout],
            target_format,
            msaa_samples,
        );
        let (vertex_buffer, index_buffer, meshes) = setup::unit_meshes(device);
        Self {
            format: target_format,
            msaa_samples,
            srgb_target: target_format.is_srgb(),
            opaque_pipeline: pipelines.opaque,
            translucent_pipeline: pipelines.translucent,
            line_pipeline: pipelines.line,
            shadow_pipeline: pipelines.shadow,
            globals_buffer: b.globals_buffer,
            globals_bind_group: b.bind_group,
            shadow_bind_group: b.shadow_bind_group,
            shadow_view: b.shadow_view,
            vertex_buffer,
            index_buffer,
            meshes,
            instance_buffer: GrowBuffer::new(
                device,
                "squat instances",
                wgpu::BufferUsages::VERTEX,
                64 * 1024,
            ),
            segment_buffer: GrowBuffer::new(
                device,
                "squat segments",
                wgpu::BufferUsages::VERTEX,
                256 * 1024,
            ),
            attachments: None,
            opaque: Default::default(),
            translucent: Vec::new(),
            casters: Default::default(),
            light_view_proj: Matrix4::identity(),
            shadow_texel_m: 0.0,
            fog: [0.0; 4],
            mesh_fog: 1.0,
            segments: Vec::new(),
            late_segments: Vec::new(),
            segment_vertices: Vec::new(),
            instance_bytes: Vec::new(),
            px_per_m_at_1m: 0.0,
            build_eye: Vector3::zeros(),
            theme: Theme::Light,
        }
    }

    /// The colour theme in use.
    pub fn theme(&self) -> Theme {
        self.theme
    }

    /// Draw with `theme`'s background, floor, grid and ambient light from the next frame.
    pub fn set_theme(&mut self, theme: Theme) {
        self.theme = theme;
    }

    /// The colour format this renderer draws into.
    pub fn target_format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// MSAA sample count in use (1 or 4).
    pub fn msaa_samples(&self) -> u32 {
        self.msaa_samples
    }

    /// Record the drawing of `scene` seen by `camera` into `encoder`, clearing and then
    /// resolving into `target` (a view of `size_px`, in the format given to [`Self::new`]).
    /// Buffers are uploaded through `queue` before the encoder is submitted.
    #[allow(clippy::too_many_arguments)]
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size_px: [u32; 2],
        scene: &Scene,
        camera: &Camera,
    ) {
        let size_px = [size_px[0].max(1), size_px[1].max(1)];
        self.ensure_attachments(device, size_px);
        self.build(scene, camera, size_px);

        self.upload_globals(queue, camera, size_px);
        let Uploaded {
            opaque_ranges,
            caster_ranges,
            translucent_start,
            early_segments,
            total,
        } = self.upload_instances(device, queue);
        self.shadow_pass(encoder, &caster_ranges);

        let (view, resolve) = match &self.attachments.as_ref().expect("attachments").msaa_view {
            Some(msaa) => (msaa, Some(target)),
            None => (target, None),
        };
        // The clear colour is written as is: linear for an sRGB target, sRGB otherwise.
        let background = self.theme.colors().background;
        let bg = if self.srgb_target {
            self.color(background)
        } else {
            background
        };
        let depth_view = &self.attachments.as_ref().expect("attachments").depth_view;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("squat scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: resolve,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0] as f64,
                        g: bg[1] as f64,
                        b: bg[2] as f64,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.globals_bind_group, &[]);

        // Opaque meshes.
        pass.set_pipeline(&self.opaque_pipeline);
        pass.set_vertex_buffer(0, self.vertex_buffer.slice(..));
        pass.set_index_buffer(self.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
        if !self.instance_bytes.is_empty() {
            pass.set_vertex_buffer(1, self.instance_buffer.buffer.slice(..));
        }
        draw_mesh_ranges(&mut pass, &self.meshes, &opaque_ranges);

        // Ribbons.
        if early_segments > 0 {
            pass.set_pipeline(&self.line_pipeline);
            pass.set_vertex_buffer(0, self.segment_buffer.buffer.slice(..));
            pass.draw(0..6 * early_segments, 0..1);
        }

        // Translucent meshes, back to front; consecutive instances of one mesh share a draw.
        if !self.translucent.is_empty() {
            pass.set_pipeline(&self.translucent_pipeline);
            pass.set_vertex_buffer(0, self.vertex_buffer.slice(..));
            pass.set_vertex_buffer(1, self.instance_buffer.buffer.slice(..));
            let mut i = 0;
            while i < self.translucent.len() {
                let kind = self.translucent[i].1;
                let mut j = i + 1;
                while j < self.translucent.len() && self.translucent[j].1 == kind {
                    j += 1;
                }
                self.meshes[kind as usize].draw(
                    &mut pass,
                    translucent_start + i as u32..translucent_start + j as u32,
                );
                i = j;
            }
        }

        // Late ribbons, over the translucent layer.
        if total > early_segments {
            pass.set_pipeline(&self.line_pipeline);
            pass.set_vertex_buffer(0, self.segment_buffer.buffer.slice(..));
            pass.draw(6 * early_segments..6 * total, 0..1);
        }
    }

    /// The key light's depth pass: clear the shadow map and draw the casters into it.
    fn shadow_pass(&self, encoder: &mut wgpu::CommandEncoder, ranges: &[(u32, u32); MESH_COUNT]) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("squat shadow map"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.shadow_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        if ranges.iter().all(|(s, e)| e <= s) {
            return;
        }
        pass.set_pipeline(&self.shadow_pipeline);
        pass.set_bind_group(0, &self.shadow_bind_group, &[]);
        pass.set_vertex_buffer(0, self.vertex_buffer.slice(..));
        pass.set_vertex_buffer(1, self.instance_buffer.buffer.slice(..));
        pass.set_index_buffer(self.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
        draw_mesh_ranges(&mut pass, &self.meshes, ranges);
    }

    /// Upload the camera, the key light and its shadow map's frame, the viewport, the
    /// depth fade and the ambient light.
    fn upload_globals(&self, queue: &wgpu::Queue, camera: &Camera, size_px: [u32; 2]) {
        let aspect = size_px[0] as f64 / size_px[1] as f64;
        let vp = to_f32_mat(&camera.view_proj(aspect));
        let eye = camera.eye();
        let light = key_light_direction();
        let colors = self.theme.colors();
        let lin = |c: Rgba| {
            let l = self.color(c);
            [l[0], l[1], l[2], 1.0]
        };
        let globals = Globals {
            view_proj: vp,
            light_view_proj: to_f32_mat(&self.light_view_proj),
            eye: [eye.x as f32, eye.y as f32, eye.z as f32, 1.0],
            light_dir: [
                light.x as f32,
                light.y as f32,
                light.z as f32,
                colors.key_light,
            ],
            viewport: [
                size_px[0] as f32,
                size_px[1] as f32,
                camera.near() as f32,
                if self.srgb_target { 0.0 } else { 1.0 },
            ],
            shadow: [
                1.0 / SHADOW_MAP_PX as f32,
                (2.0 * self.shadow_texel_m) as f32,
                0.75,
                self.px_per_m_at_1m as f32,
            ],
            fog: self.fog,
            fog_color: lin(colors.background),
            sky: lin(colors.sky),
            ground: lin(colors.ground),
        };
        queue.write_buffer(&self.globals_buffer, 0, bytemuck::bytes_of(&globals));
    }

    /// Upload the instances (opaque groups, then the translucent ones sorted back to front)
    /// and the ribbon segments (early, then late); say where each group lies.
    fn upload_instances(&mut self, device: &wgpu::Device, queue: &wgpu::Queue) -> Uploaded {
        // Concatenate instances: opaque groups then translucent (sorted back to front).
        self.instance_bytes.clear();
        let mut opaque_ranges = [(0u32, 0u32); MESH_COUNT];
        for (k, list) in self.opaque.iter().enumerate() {
            let start = self.instance_bytes.len() as u32;
            self.instance_bytes.extend_from_slice(list);
            opaque_ranges[k] = (start, self.instance_bytes.len() as u32);
        }
        self.translucent
            .sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap_or(std::cmp::Ordering::Equal));
        let translucent_start = self.instance_bytes.len() as u32;
        self.instance_bytes
            .extend(self.translucent.iter().map(|(_, _, inst)| *inst));
        let mut caster_ranges = [(0u32, 0u32); MESH_COUNT];
        for (k, list) in self.casters.iter().enumerate() {
            let start = self.instance_bytes.len() as u32;
            self.instance_bytes.extend_from_slice(list);
            caster_ranges[k] = (start, self.instance_bytes.len() as u32);
        }
        self.instance_buffer
            .write(device, queue, bytemuck::cast_slice(&self.instance_bytes));
        let early_segments = self.segments.len() as u32;
        self.segments.extend_from_slice(&self.late_segments);
        let total = self.segments.len() as u32;
        self.segment_vertices.clear();
        for seg in &self.segments {
            self.segment_vertices.extend_from_slice(&[*seg; 6]);
        }
        self.segment_buffer
            .write(device, queue, bytemuck::cast_slice(&self.segment_vertices));
        Uploaded {
            opaque_ranges,
            caster_ranges,
            translucent_start,
            early_segments,
            total,
        }
    }

    fn ensure_attachments(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        if self.attachments.as_ref().is_some_and(|a| a.size == size) {
            return;
        }
        let extent = wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        };
        let msaa_view = (self.msaa_samples > 1).then(|| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("squat msaa colour"),
                    size: extent,
                    mip_level_count: 1,
                    sample_count: self.msaa_samples,
                    dimension: wgpu::TextureDimension::D2,
                    format: self.format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        });
        let depth_view = device
            .create_texture(&wgpu::TextureDescriptor {
                label: Some("squat depth"),
                size: extent,
                mip_level_count: 1,
                sample_count: self.msaa_samples,
                dimension: wgpu::TextureDimension::D2,
                format: DEPTH_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            })
            .create_view(&Default::default());
        self.attachments = Some(Attachments {
            size,
            msaa_view,
            depth_view,
        });
    }
}

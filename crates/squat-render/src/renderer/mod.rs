//! [`SceneRenderer`]: draws a [`Scene`] into any colour target with wgpu.
//!
//! The renderer owns its multisampled colour and depth attachments (recreated when the
//! size changes) and resolves into the caller's target view, so the same code serves a
//! window surface and an offscreen texture. Per frame it only rewrites three growable
//! buffers (globals, mesh instances, line segments); meshes are uploaded once.
//!
//! Draw order: opaque meshes (depth write), ribbons (depth test, blended), translucent
//! meshes (depth test, no depth write, blended, back to front) — faded obstacles, the
//! collision halo and the sensing sphere — and last the collision ring.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};

mod build;
mod setup;

use build::to_f32_mat;

use super::camera::Camera;
use super::mesh::{self, MeshData, Vertex};
use super::scene::{Polyline, Rgba, Scene, palette};
use squat_core::world::{Axis, Shape};

/// Depth attachment format.
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Alpha of obstacles the planner has not sensed yet.
const UNKNOWN_ALPHA: f32 = 0.22;
/// Alpha of obstacles in see-through mode.
const SEE_THROUGH_ALPHA: f32 = 0.35;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light_dir: [f32; 4],
    viewport: [f32; 4],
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
}

const MESH_COUNT: usize = 4;

/// Spheres whose projected radius is below this many pixels use the coarse mesh.
const COARSE_SPHERE_MAX_PX: f64 = 16.0;

#[derive(Clone, Copy, Debug)]
struct MeshRange {
    first_index: u32,
    index_count: u32,
    base_vertex: i32,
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
    globals_buffer: wgpu::Buffer,
    globals_bind_group: wgpu::BindGroup,
    vertex_buffer: wgpu::Buffer,
    index_buffer: wgpu::Buffer,
    meshes: [MeshRange; MESH_COUNT],
    instance_buffer: GrowBuffer,
    segment_buffer: GrowBuffer,
    attachments: Option<Attachments>,
    // Scratch space reused every frame.
    opaque: [Vec<Instance>; MESH_COUNT],
    translucent: Vec<(f32, MeshKind, Instance)>,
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
    /// Clear colour (sRGB).
    pub background: Rgba,
}

/// Where [`SceneRenderer::upload_instances`] put each group: the opaque instances of each
/// mesh, the first translucent instance, the early segments and all segments.
struct Uploaded {
    opaque_ranges: [(u32, u32); MESH_COUNT],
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
        let (globals_buffer, globals_bind_group, layout) = setup::globals(device);
        let pipelines = setup::pipelines(device, &layout, target_format, msaa_samples);
        let (vertex_buffer, index_buffer, meshes) = setup::unit_meshes(device);
        Self {
            format: target_format,
            msaa_samples,
            srgb_target: target_format.is_srgb(),
            opaque_pipeline: pipelines.opaque,
            translucent_pipeline: pipelines.translucent,
            line_pipeline: pipelines.line,
            globals_buffer,
            globals_bind_group,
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
            segments: Vec::new(),
            late_segments: Vec::new(),
            segment_vertices: Vec::new(),
            instance_bytes: Vec::new(),
            px_per_m_at_1m: 0.0,
            build_eye: Vector3::zeros(),
            background: [0.93, 0.94, 0.96, 1.0],
        }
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
            translucent_start,
            early_segments,
            total,
        } = self.upload_instances(device, queue);

        let (view, resolve) = match &self.attachments.as_ref().expect("attachments").msaa_view {
            Some(msaa) => (msaa, Some(target)),
            None => (target, None),
        };
        // The clear colour is written as is: linear for an sRGB target, sRGB otherwise.
        let bg = if self.srgb_target {
            self.color(self.background)
        } else {
            self.background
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
        for (k, &(start, end)) in opaque_ranges.iter().enumerate() {
            if end > start {
                let m = self.meshes[k];
                pass.draw_indexed(
                    m.first_index..m.first_index + m.index_count,
                    m.base_vertex,
                    start..end,
                );
            }
        }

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
                let m = self.meshes[kind as usize];
                let (s, e) = (translucent_start + i as u32, translucent_start + j as u32);
                pass.draw_indexed(
                    m.first_index..m.first_index + m.index_count,
                    m.base_vertex,
                    s..e,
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

    /// Upload the camera, the light and the viewport.
    fn upload_globals(&self, queue: &wgpu::Queue, camera: &Camera, size_px: [u32; 2]) {
        let aspect = size_px[0] as f64 / size_px[1] as f64;
        let vp = to_f32_mat(&camera.view_proj(aspect));
        let eye = camera.eye();
        let light = Vector3::new(0.35, 0.55, 0.9).normalize();
        let globals = Globals {
            view_proj: vp,
            eye: [eye.x as f32, eye.y as f32, eye.z as f32, 1.0],
            light_dir: [light.x as f32, light.y as f32, light.z as f32, 0.0],
            viewport: [
                size_px[0] as f32,
                size_px[1] as f32,
                camera.near() as f32,
                if self.srgb_target { 0.0 } else { 1.0 },
            ],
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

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
        let globals_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("squat globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("squat globals layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let globals_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("squat globals"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals_buffer.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("squat layout"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let mesh_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("squat mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                concat!(
                    include_str!("../../../../shaders/common.wgsl"),
                    include_str!("../../../../shaders/mesh.wgsl")
                )
                .into(),
            ),
        });
        let line_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("squat line.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                concat!(
                    include_str!("../../../../shaders/common.wgsl"),
                    include_str!("../../../../shaders/line.wgsl")
                )
                .into(),
            ),
        });

        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attrs = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
            6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4
        ];
        let mesh_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attrs,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attrs,
            }),
        ];
        let segment_attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4, 2 => Float32x4, 3 => Float32x4];
        // Each segment is stored six times (one per ribbon corner) and drawn without
        // instancing: lavapipe pays a fixed cost per instance, which made thousands of
        // one-segment instances the most expensive part of a frame.
        let segment_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Segment>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &segment_attrs,
        })];
        let multisample = wgpu::MultisampleState {
            count: msaa_samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        };
        // common.wgsl's ENCODE_SRGB: the shader encodes unless the target does.
        let encode_srgb = [(
            "ENCODE_SRGB",
            if target_format.is_srgb() { 0.0 } else { 1.0 },
        )];
        let fragment_options = wgpu::PipelineCompilationOptions {
            constants: &encode_srgb,
            ..Default::default()
        };
        let make = |label: &str,
                    module: &wgpu::ShaderModule,
                    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
                    blend: Option<wgpu::BlendState>,
                    depth_write: bool,
                    cull: Option<wgpu::Face>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: cull,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth_write),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample,
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some("fs_main"),
                    compilation_options: fragment_options.clone(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: target_format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let opaque_pipeline = make(
            "squat opaque",
            &mesh_shader,
            &mesh_buffers,
            None,
            true,
            Some(wgpu::Face::Back),
        );
        let translucent_pipeline = make(
            "squat translucent",
            &mesh_shader,
            &mesh_buffers,
            Some(wgpu::BlendState::ALPHA_BLENDING),
            false,
            None,
        );
        let line_pipeline = make(
            "squat lines",
            &line_shader,
            &segment_buffers,
            Some(wgpu::BlendState::ALPHA_BLENDING),
            false,
            None,
        );

        // Upload the unit meshes into one vertex and one index buffer.
        let datas: [MeshData; MESH_COUNT] = [
            mesh::cube(),
            mesh::cylinder(32),
            mesh::sphere(32, 16),
            mesh::sphere(16, 8),
        ];
        let mut vertices: Vec<Vertex> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut meshes = [MeshRange {
            first_index: 0,
            index_count: 0,
            base_vertex: 0,
        }; MESH_COUNT];
        for (i, d) in datas.iter().enumerate() {
            meshes[i] = MeshRange {
                first_index: indices.len() as u32,
                index_count: d.indices.len() as u32,
                base_vertex: vertices.len() as i32,
            };
            vertices.extend_from_slice(&d.vertices);
            indices.extend_from_slice(&d.indices);
        }
        let vertex_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("squat mesh vertices"),
            size: (vertices.len() * std::mem::size_of::<Vertex>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: true,
        });
        vertex_buffer
            .slice(..)
            .get_mapped_range_mut()
            .expect("freshly mapped buffer")
            .copy_from_slice(bytemuck::cast_slice(&vertices));
        vertex_buffer.unmap();
        let index_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("squat mesh indices"),
            size: (indices.len() * 4) as u64,
            usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: true,
        });
        index_buffer
            .slice(..)
            .get_mapped_range_mut()
            .expect("freshly mapped buffer")
            .copy_from_slice(bytemuck::cast_slice(&indices));
        index_buffer.unmap();

        Self {
            format: target_format,
            msaa_samples,
            srgb_target: target_format.is_srgb(),
            opaque_pipeline,
            translucent_pipeline,
            line_pipeline,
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

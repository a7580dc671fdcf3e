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
                    include_str!("../../../shaders/common.wgsl"),
                    include_str!("../../../shaders/mesh.wgsl")
                )
                .into(),
            ),
        });
        let line_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("squat line.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                concat!(
                    include_str!("../../../shaders/common.wgsl"),
                    include_str!("../../../shaders/line.wgsl")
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

    /// Convert an sRGB scene colour to linear for shading. Shaders encode back to sRGB
    /// themselves when the target is not an sRGB format, so both kinds look the same.
    fn color(&self, c: Rgba) -> [f32; 4] {
        [
            srgb_to_linear(c[0]),
            srgb_to_linear(c[1]),
            srgb_to_linear(c[2]),
            c[3],
        ]
    }

    /// The sphere mesh to use for a sphere instance `model`: the coarse one when its
    /// largest semi-axis projects to fewer than [`COARSE_SPHERE_MAX_PX`] pixels.
    fn sphere_lod(&self, kind: MeshKind, model: &Matrix4<f64>) -> MeshKind {
        if kind != MeshKind::Sphere {
            return kind;
        }
        let m3 = model.fixed_view::<3, 3>(0, 0);
        let r = (0..3).map(|c| m3.column(c).norm()).fold(0.0, f64::max);
        let center = Vector3::new(model[(0, 3)], model[(1, 3)], model[(2, 3)]);
        let dist = (center - self.build_eye).norm();
        // Inside or touching the sphere it fills the view: keep the fine mesh.
        let coarse = dist > r && r * self.px_per_m_at_1m < COARSE_SPHERE_MAX_PX * (dist - r);
        if coarse { MeshKind::SphereCoarse } else { kind }
    }

    fn push_opaque(&mut self, kind: MeshKind, model: &Matrix4<f64>, color: Rgba, unlit: bool) {
        let kind = self.sphere_lod(kind, model);
        let inst = instance(model, self.color(color), unlit);
        self.opaque[kind as usize].push(inst);
    }

    fn push_translucent(
        &mut self,
        kind: MeshKind,
        model: &Matrix4<f64>,
        color: Rgba,
        eye: &Vector3<f64>,
    ) {
        let kind = self.sphere_lod(kind, model);
        let center = Vector3::new(model[(0, 3)], model[(1, 3)], model[(2, 3)]);
        let dist = (center - eye).norm() as f32;
        let inst = instance(model, self.color(color), false);
        self.translucent.push((dist, kind, inst));
    }

    fn push_mesh(&mut self, kind: MeshKind, model: &Matrix4<f64>, color: Rgba, eye: &Vector3<f64>) {
        if color[3] < 0.999 {
            self.push_translucent(kind, model, color, eye);
        } else {
            self.push_opaque(kind, model, color, false);
        }
    }

    fn push_segment(
        &mut self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        ca: Rgba,
        cb: Rgba,
        width_px: f32,
    ) {
        let (ca, cb) = (self.color(ca), self.color(cb));
        self.segments.push(Segment {
            p0_width: [a.x as f32, a.y as f32, a.z as f32, width_px],
            p1: [b.x as f32, b.y as f32, b.z as f32, 0.0],
            c0: ca,
            c1: cb,
        });
    }

    fn push_polyline(&mut self, line: &Polyline) {
        let pts = &line.points;
        for i in 1..pts.len() {
            let (ca, cb) = match &line.vertex_colors {
                Some(c) if c.len() == pts.len() => (c[i - 1], c[i]),
                _ => (line.color, line.color),
            };
            if !(pts[i - 1].iter().all(|x| x.is_finite()) && pts[i].iter().all(|x| x.is_finite())) {
                continue;
            }
            self.push_segment(&pts[i - 1], &pts[i], ca, cb, line.width_px);
        }
    }

    /// Turn the scene into instance and segment lists.
    fn build(&mut self, scene: &Scene, camera: &Camera, size_px: [u32; 2]) {
        for l in self.opaque.iter_mut() {
            l.clear();
        }
        self.translucent.clear();
        self.segments.clear();
        self.late_segments.clear();
        let eye = camera.eye();
        self.build_eye = eye;
        self.px_per_m_at_1m = size_px[1] as f64 / (2.0 * (camera.fov_y * 0.5).tan());
        let (bmin, bmax) = (scene.bounds_min, scene.bounds_max);
        let extent = bmax - bmin;

        // Ground slab just under the floor, then the grid and the bounds box.
        let ground_pad = 0.05 * extent.x.max(extent.y);
        let ground_t = 0.02 * extent.max().max(0.1);
        let ground_center = Vector3::new(
            (bmin.x + bmax.x) * 0.5,
            (bmin.y + bmax.y) * 0.5,
            bmin.z - ground_t * 0.5 - 1e-3,
        );
        let ground_size = Vector3::new(
            extent.x + 2.0 * ground_pad,
            extent.y + 2.0 * ground_pad,
            ground_t,
        );
        self.push_opaque(
            MeshKind::Cube,
            &trs(&ground_center, &Matrix3::identity(), &ground_size),
            [0.80, 0.81, 0.83, 1.0],
            false,
        );
        let spacing = grid_spacing(extent.x.max(extent.y));
        let grid_color = [0.55, 0.57, 0.62, 0.8];
        let z = bmin.z + 1e-3 * extent.max().max(1.0);
        let mut x = (bmin.x / spacing).ceil() * spacing;
        while x <= bmax.x + 1e-9 {
            self.push_segment(
                &Vector3::new(x, bmin.y, z),
                &Vector3::new(x, bmax.y, z),
                grid_color,
                grid_color,
                1.5,
            );
            x += spacing;
        }
        let mut y = (bmin.y / spacing).ceil() * spacing;
        while y <= bmax.y + 1e-9 {
            self.push_segment(
                &Vector3::new(bmin.x, y, z),
                &Vector3::new(bmax.x, y, z),
                grid_color,
                grid_color,
                1.5,
            );
            y += spacing;
        }
        let box_color = [0.35, 0.37, 0.42, 0.9];
        let corner = |i: usize| {
            Vector3::new(
                if i & 1 == 0 { bmin.x } else { bmax.x },
                if i & 2 == 0 { bmin.y } else { bmax.y },
                if i & 4 == 0 { bmin.z } else { bmax.z },
            )
        };
        for i in 0..8usize {
            for bit in [1usize, 2, 4] {
                if i & bit == 0 {
                    let (a, b) = (corner(i), corner(i | bit));
                    self.push_segment(&a, &b, box_color, box_color, 2.0);
                }
            }
        }

        // Obstacles. Those between the camera and the vehicle go translucent when asked.
        let target = scene
            .drone
            .as_ref()
            .map(|d| d.p)
            .filter(|_| scene.see_through_occluders);
        for so in &scene.obstacles {
            let occludes = target.is_some_and(|t| segment_hits(&so.obstacle, &eye, &t));
            let base = if so.known {
                palette::OBSTACLE
            } else {
                palette::OBSTACLE_UNKNOWN
            };
            let alpha = if !so.known {
                UNKNOWN_ALPHA
            } else if scene.see_through || occludes {
                SEE_THROUGH_ALPHA
            } else {
                1.0
            };
            let color = [base[0], base[1], base[2], alpha];
            let o = &so.obstacle;
            let (kind, model) = match &o.shape {
                Shape::Box { half_extents } => (
                    MeshKind::Cube,
                    trs(&o.center, &Matrix3::identity(), &(half_extents * 2.0)),
                ),
                Shape::Ellipsoid { semi_axes } => (
                    MeshKind::Sphere,
                    trs(&o.center, &Matrix3::identity(), semi_axes),
                ),
                Shape::Cylinder {
                    axis,
                    radius,
                    half_length,
                } => {
                    let a = axis.index();
                    let (center, half) = match half_length {
                        Some(h) => (o.center, *h),
                        None => {
                            // Clip an infinite cylinder to the world bounds along its axis.
                            let mut c = o.center;
                            c[a] = (bmin[a] + bmax[a]) * 0.5;
                            (c, (bmax[a] - bmin[a]) * 0.5)
                        }
                    };
                    (
                        MeshKind::Cylinder,
                        trs(
                            &center,
                            &axis_rotation(*axis),
                            &Vector3::new(*radius, *radius, half),
                        ),
                    )
                }
            };
            self.push_mesh(kind, &model, color, &eye);
        }

        // Polylines.
        for line in &scene.polylines {
            self.push_polyline(line);
        }

        // Markers and plan knots.
        for m in &scene.markers {
            let model = trs(
                &m.position,
                &Matrix3::identity(),
                &Vector3::repeat(m.radius_m),
            );
            self.push_mesh(MeshKind::Sphere, &model, m.color, &eye);
        }
        let knot_r = 0.012 * extent.max().max(1.0);
        for k in &scene.plan_knots {
            let model = trs(k, &Matrix3::identity(), &Vector3::repeat(knot_r));
            self.push_opaque(MeshKind::Sphere, &model, palette::PLAN, false);
        }

        // Vehicle, and the comparison's ghost.
        if let Some(d) = &scene.drone {
            self.push_drone(d, camera, size_px, scene, &eye);
        }
        if let Some(g) = &scene.ghost {
            self.push_ghost(g, camera, size_px, &eye);
        }

        // Sensing range.
        if let Some(s) = &scene.sensing
            && s.radius_m.is_finite()
            && s.radius_m > 0.0
        {
            let model = trs(
                &s.center,
                &Matrix3::identity(),
                &Vector3::repeat(s.radius_m),
            );
            self.push_translucent(MeshKind::Sphere, &model, palette::SENSING, &eye);
        }
    }

    /// The ghost vehicle: body, arms and rotors translucent, no axes or arrows.
    fn push_ghost(
        &mut self,
        d: &super::scene::DronePose,
        camera: &Camera,
        size_px: [u32; 2],
        eye: &Vector3<f64>,
    ) {
        if !d.p.iter().all(|x| x.is_finite()) {
            return;
        }
        let px_per_m = {
            let h = size_px[1] as f64;
            let dist = (d.p - camera.eye()).norm().max(1e-6);
            h / (2.0 * dist * (camera.fov_y * 0.5).tan())
        };
        let min_arm_px = (0.02 * size_px[1] as f64).clamp(4.0, 14.0);
        let arm = d.arm_length_m.max(1e-3).max(min_arm_px / px_per_m);
        let rot: Matrix3<f64> = *d.q.to_rotation_matrix().matrix();
        let model = |c: Vector3<f64>, r: Matrix3<f64>, s: Vector3<f64>| {
            trs(&(d.p + rot * c), &(rot * r), &s)
        };
        let c = palette::GHOST;
        let body = model(
            Vector3::zeros(),
            Matrix3::identity(),
            Vector3::new(0.6, 0.6, 0.25) * arm,
        );
        self.push_translucent(MeshKind::Cube, &body, c, eye);
        for k in 0..2 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let r = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
            let m = model(
                Vector3::zeros(),
                r,
                Vector3::new(2.0 * arm, 0.12 * arm, 0.08 * arm),
            );
            self.push_translucent(MeshKind::Cube, &m, c, eye);
        }
        for k in 0..4 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let at = Vector3::new(yaw.cos(), yaw.sin(), 0.12) * arm;
            let m = model(
                at,
                Matrix3::identity(),
                Vector3::new(0.45 * arm, 0.45 * arm, 0.03 * arm),
            );
            self.push_translucent(MeshKind::Cylinder, &m, c, eye);
        }
    }

    fn push_drone(
        &mut self,
        d: &super::scene::DronePose,
        camera: &Camera,
        size_px: [u32; 2],
        scene: &Scene,
        eye: &Vector3<f64>,
    ) {
        let collided = scene.collided;
        if !d.p.iter().all(|x| x.is_finite()) {
            return;
        }
        if scene.show_collision_sphere && d.collision_radius_m > 0.0 {
            let model = trs(
                &d.p,
                &Matrix3::identity(),
                &Vector3::repeat(d.collision_radius_m),
            );
            self.push_translucent(MeshKind::Sphere, &model, palette::COLLISION_SPHERE, eye);
        }
        // Never draw the model smaller than a few pixels: scale the arm up when far away.
        let px_per_m = {
            let h = size_px[1] as f64;
            let dist = (d.p - camera.eye()).norm().max(1e-6);
            h / (2.0 * dist * (camera.fov_y * 0.5).tan())
        };
        let min_arm_px = (0.02 * size_px[1] as f64).clamp(4.0, 14.0);
        let arm = scene
            .vehicle_scale
            .drawn_arm(d.arm_length_m, px_per_m, min_arm_px);
        let rot: Matrix3<f64> = *d.q.to_rotation_matrix().matrix();
        let body_model =
            |local_center: Vector3<f64>, local_rot: Matrix3<f64>, scale: Vector3<f64>| {
                let c = d.p + rot * local_center;
                trs(&c, &(rot * local_rot), &scale)
            };
        let body = [0.18, 0.20, 0.24, 1.0];
        let arm_color = [0.30, 0.32, 0.36, 1.0];
        let rotor = [0.20, 0.60, 0.95, 1.0];
        self.push_opaque(
            MeshKind::Cube,
            &body_model(
                Vector3::zeros(),
                Matrix3::identity(),
                Vector3::new(0.6, 0.6, 0.25) * arm,
            ),
            body,
            false,
        );
        for k in 0..2 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let r = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
            self.push_opaque(
                MeshKind::Cube,
                &body_model(
                    Vector3::zeros(),
                    r,
                    Vector3::new(2.0 * arm, 0.12 * arm, 0.08 * arm),
                ),
                arm_color,
                false,
            );
        }
        for k in 0..4 {
            let yaw = std::f64::consts::FRAC_PI_4 + k as f64 * std::f64::consts::FRAC_PI_2;
            let c = Vector3::new(yaw.cos(), yaw.sin(), 0.12) * arm;
            self.push_opaque(
                MeshKind::Cylinder,
                &body_model(
                    c,
                    Matrix3::identity(),
                    Vector3::new(0.45 * arm, 0.45 * arm, 0.03 * arm),
                ),
                rotor,
                false,
            );
        }
        // Body axes (x red, y green, z blue) and the thrust arrow.
        let axes = [
            (Vector3::x(), [0.9, 0.15, 0.15, 1.0]),
            (Vector3::y(), [0.15, 0.75, 0.2, 1.0]),
            (Vector3::z(), [0.15, 0.3, 0.95, 1.0]),
        ];
        for (axis, c) in axes {
            let tip = d.p + rot * axis * (1.6 * arm);
            self.push_segment(&d.p, &tip, c, c, 2.5);
        }
        let weight = d.mass_kg * d.gravity_mps2;
        if weight > 0.0 && d.thrust_n.is_finite() && d.thrust_n > 0.0 {
            let len = 2.5 * arm * d.thrust_n / weight;
            let dir = rot * Vector3::z();
            let base = d.p + dir * (0.2 * arm);
            let tip = base + dir * len;
            let c = [0.98, 0.55, 0.05, 1.0];
            self.push_segment(&base, &tip, c, c, 4.0);
            // Arrow head: a short cone approximated by a thin sphere at the tip.
            let head = trs(&tip, &rot, &Vector3::new(0.18 * arm, 0.18 * arm, 0.3 * arm));
            self.push_opaque(MeshKind::Sphere, &head, c, false);
        }
        if collided {
            let halo = trs(&d.p, &Matrix3::identity(), &Vector3::repeat(2.2 * arm));
            self.push_translucent(MeshKind::Sphere, &halo, palette::COLLISION, eye);
            let ring = [1.0, 0.0, 0.0, 1.0];
            let r = 2.4 * arm;
            let n = 32;
            for i in 0..n {
                let a0 = i as f64 / n as f64 * std::f64::consts::TAU;
                let a1 = (i + 1) as f64 / n as f64 * std::f64::consts::TAU;
                let p0 = d.p + Vector3::new(a0.cos(), a0.sin(), 0.0) * r;
                let p1 = d.p + Vector3::new(a1.cos(), a1.sin(), 0.0) * r;
                self.push_segment(&p0, &p1, ring, ring, 4.0);
                let seg = self.segments.pop().expect("just pushed");
                self.late_segments.push(seg);
            }
        }
    }
}

/// A grid step of 1, 2 or 5 × 10ⁿ m giving about 10–25 lines across `extent`.
fn grid_spacing(extent: f64) -> f64 {
    if !(extent.is_finite() && extent > 0.0) {
        return 1.0;
    }
    let raw = extent / 12.0;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let step = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    step * p
}

/// Rotation taking the mesh z axis onto a world axis.
fn axis_rotation(axis: Axis) -> Matrix3<f64> {
    match axis {
        Axis::Z => Matrix3::identity(),
        Axis::X => {
            *UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2)
                .to_rotation_matrix()
                .matrix()
        }
        Axis::Y => {
            *UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
                .to_rotation_matrix()
                .matrix()
        }
    }
}

/// Translation × rotation × scale.
fn trs(t: &Vector3<f64>, r: &Matrix3<f64>, s: &Vector3<f64>) -> Matrix4<f64> {
    let rs = r * Matrix3::from_diagonal(s);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rs);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

fn instance(model: &Matrix4<f64>, color: [f32; 4], unlit: bool) -> Instance {
    let m3: Matrix3<f64> = model.fixed_view::<3, 3>(0, 0).into_owned();
    let n = m3
        .try_inverse()
        .map(|i| i.transpose())
        .unwrap_or_else(Matrix3::identity);
    let mut normal = [[0.0f32; 4]; 3];
    for (c, col) in normal.iter_mut().enumerate() {
        for r in 0..3 {
            col[r] = n[(r, c)] as f32;
        }
    }
    normal[0][3] = if unlit { 1.0 } else { 0.0 };
    Instance {
        model: to_f32_mat(model),
        normal,
        color,
    }
}

/// Column-major f32 copy of a matrix (WGSL's layout).
fn to_f32_mat(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = m[(r, c)] as f32;
        }
    }
    out
}

/// sRGB transfer function inverse.
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Whether the segment from `a` to `b` passes through `o` (sampled every 1/64 of its
/// length, the last 5 % next to the vehicle left out so the obstacle the vehicle touches
/// stays opaque).
fn segment_hits(o: &squat_core::world::Obstacle, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    (0..61).any(|i| {
        let p = a + (b - a) * (i as f64 / 64.0);
        o.signed_distance(&p) < 0.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_spacing_is_round() {
        assert_eq!(grid_spacing(10.0), 1.0);
        assert_eq!(grid_spacing(30.0), 2.0);
        assert_eq!(grid_spacing(100.0), 10.0);
        assert_eq!(grid_spacing(f64::NAN), 1.0);
    }

    #[test]
    fn axis_rotation_maps_z_to_axis() {
        for (axis, e) in [
            (Axis::X, Vector3::x()),
            (Axis::Y, Vector3::y()),
            (Axis::Z, Vector3::z()),
        ] {
            assert!((axis_rotation(axis) * Vector3::z() - e).norm() < 1e-12);
        }
    }

    #[test]
    fn segment_hits_finds_the_occluder_only() {
        use squat_core::world::{Obstacle, Shape};
        let wall = Obstacle {
            center: Vector3::new(5.0, 0.0, 0.0),
            shape: Shape::Box {
                half_extents: Vector3::new(0.5, 2.0, 2.0),
            },
        };
        let eye = Vector3::new(0.0, 0.0, 0.0);
        assert!(segment_hits(&wall, &eye, &Vector3::new(10.0, 0.0, 0.0)));
        assert!(!segment_hits(&wall, &eye, &Vector3::new(10.0, 9.0, 0.0)));
        assert!(!segment_hits(&wall, &eye, &Vector3::new(3.0, 0.0, 0.0)));
    }
}

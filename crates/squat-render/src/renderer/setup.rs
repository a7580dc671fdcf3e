//! What [`SceneRenderer::new`] creates once: the globals' uniform and its bindings, the
//! shadow map, the pipelines (opaque and translucent meshes, line ribbons, the shadow pass)
//! and the unit meshes in one vertex and one index buffer.

use super::*;

/// What binds the per-frame data: the globals' uniform, the shadow map and its sampler.
pub(super) struct Bindings {
    pub(super) globals_buffer: wgpu::Buffer,
    /// Globals, shadow map and comparison sampler (the main pass).
    pub(super) bind_group: wgpu::BindGroup,
    pub(super) layout: wgpu::PipelineLayout,
    /// Globals only (the shadow pass, which writes the shadow map).
    pub(super) shadow_bind_group: wgpu::BindGroup,
    pub(super) shadow_layout: wgpu::PipelineLayout,
    /// The shadow map, as depth attachment and as sampled texture.
    pub(super) shadow_view: wgpu::TextureView,
}

/// The globals' uniform buffer, the shadow map, the bind groups and the two pipeline
/// layouts (main passes, shadow pass).
pub(super) fn bindings(device: &wgpu::Device) -> Bindings {
    let globals_buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("squat globals"),
        size: std::mem::size_of::<Globals>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let globals_entry = wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("squat globals layout"),
        entries: &[
            globals_entry,
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Depth,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                count: None,
            },
        ],
    });
    let shadow_bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("squat shadow pass layout"),
        entries: &[globals_entry],
    });
    let shadow_view = device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("squat shadow map"),
            size: wgpu::Extent3d {
                width: SHADOW_MAP_PX,
                height: SHADOW_MAP_PX,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        })
        .create_view(&Default::default());
    // Bilinear comparison: each tap is a 2 × 2 percentage-closer filter.
    let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("squat shadow sampler"),
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        compare: Some(wgpu::CompareFunction::LessEqual),
        ..Default::default()
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("squat globals"),
        layout: &bgl,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: globals_buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&shadow_view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(&shadow_sampler),
            },
        ],
    });
    let shadow_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("squat shadow pass globals"),
        layout: &shadow_bgl,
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
    let shadow_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("squat shadow layout"),
        bind_group_layouts: &[Some(&shadow_bgl)],
        immediate_size: 0,
    });
    Bindings {
        globals_buffer,
        bind_group,
        layout,
        shadow_bind_group,
        shadow_layout,
        shadow_view,
    }
}

/// A WGSL shader module from its source.
fn shader(device: &wgpu::Device, label: &str, source: &'static str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    })
}

/// The renderer's pipelines.
pub(super) struct Pipelines {
    pub(super) opaque: wgpu::RenderPipeline,
    pub(super) translucent: wgpu::RenderPipeline,
    pub(super) line: wgpu::RenderPipeline,
    /// Depth only, into the shadow map.
    pub(super) shadow: wgpu::RenderPipeline,
}

/// What every pipeline shares: its layout, target format, multisampling and the fragment
/// shader's constants.
struct Target<'a> {
    device: &'a wgpu::Device,
    layout: &'a wgpu::PipelineLayout,
    format: wgpu::TextureFormat,
    multisample: wgpu::MultisampleState,
    fragment_options: wgpu::PipelineCompilationOptions<'a>,
}

/// How one pipeline differs from the others.
struct Pass<'a> {
    label: &'a str,
    module: &'a wgpu::ShaderModule,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    blend: Option<wgpu::BlendState>,
    depth_write: bool,
    cull: Option<wgpu::Face>,
}

impl Target<'_> {
    fn pipeline(&self, pass: Pass<'_>) -> wgpu::RenderPipeline {
        let Pass {
            label,
            module,
            buffers,
            blend,
            depth_write,
            cull,
        } = pass;
        self.device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(self.layout),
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
                multisample: self.multisample,
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some("fs_main"),
                    compilation_options: self.fragment_options.clone(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: self.format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
    }
}

/// The shaders and the opaque, translucent and line pipelines drawing into
/// `target_format` with `msaa_samples` samples (through `layouts[0]`), and the shadow
/// pass's (through `layouts[1]`).
pub(super) fn pipelines(
    device: &wgpu::Device,
    layouts: [&wgpu::PipelineLayout; 2],
    target_format: wgpu::TextureFormat,
    msaa_samples: u32,
) -> Pipelines {
    let mesh_shader = shader(
        device,
        "squat mesh.wgsl",
        concat!(
            include_str!("../../../../shaders/common.wgsl"),
            include_str!("../../../../shaders/mesh.wgsl")
        ),
    );
    let line_shader = shader(
        device,
        "squat line.wgsl",
        concat!(
            include_str!("../../../../shaders/common.wgsl"),
            include_str!("../../../../shaders/line.wgsl")
        ),
    );

    let shadow_shader = shader(
        device,
        "squat shadow.wgsl",
        concat!(
            include_str!("../../../../shaders/common.wgsl"),
            include_str!("../../../../shaders/shadow.wgsl")
        ),
    );
    let [layout, shadow_layout] = layouts;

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
    let segment_attrs = wgpu::vertex_attr_array![
        0 => Float32x4, 1 => Float32x4, 2 => Float32x4, 3 => Float32x4, 4 => Float32x4
    ];
    // Each segment is stored six times (one per ribbon corner) and drawn without
    // instancing: lavapipe pays a fixed cost per instance, which made thousands of
    // one-segment instances the most expensive part of a frame.
    let segment_buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Segment>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &segment_attrs,
    })];
    // common.wgsl's ENCODE_SRGB: the shader encodes unless the target does.
    let encode_srgb = [(
        "ENCODE_SRGB",
        if target_format.is_srgb() { 0.0 } else { 1.0 },
    )];
    let target = Target {
        device,
        layout,
        format: target_format,
        multisample: wgpu::MultisampleState {
            count: msaa_samples,
            mask: !0,
            alpha_to_coverage_enabled: false,
        },
        fragment_options: wgpu::PipelineCompilationOptions {
            constants: &encode_srgb,
            ..Default::default()
        },
    };
    Pipelines {
        opaque: target.pipeline(Pass {
            label: "squat opaque",
            module: &mesh_shader,
            buffers: &mesh_buffers,
            blend: None,
            depth_write: true,
            cull: Some(wgpu::Face::Back),
        }),
        translucent: target.pipeline(Pass {
            label: "squat translucent",
            module: &mesh_shader,
            buffers: &mesh_buffers,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
            depth_write: false,
            cull: None,
        }),
        line: target.pipeline(Pass {
            label: "squat lines",
            module: &line_shader,
            buffers: &segment_buffers,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
            depth_write: false,
            cull: None,
        }),
        shadow: shadow_pipeline(device, shadow_layout, &shadow_shader, &mesh_buffers),
    }
}

/// The depth-only pipeline of the key light's pass. Front faces are culled, so what the map
/// holds is each closed caster's far side: lit faces never compare against themselves
/// (no acne) and a slope-scaled bias covers the rest.
fn shadow_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("squat shadow"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Front),
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: Default::default(),
            bias: wgpu::DepthBiasState {
                constant: 2,
                slope_scale: 1.5,
                clamp: 0.0,
            },
        }),
        multisample: Default::default(),
        fragment: None,
        multiview_mask: None,
        cache: None,
    })
}

/// A buffer created mapped, filled with `bytes` and unmapped.
fn filled_buffer(
    device: &wgpu::Device,
    label: &str,
    usage: wgpu::BufferUsages,
    bytes: &[u8],
) -> wgpu::Buffer {
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.len() as u64,
        usage: usage | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: true,
    });
    buffer
        .slice(..)
        .get_mapped_range_mut()
        .expect("freshly mapped buffer")
        .copy_from_slice(bytes);
    buffer.unmap();
    buffer
}

/// The unit meshes uploaded into one vertex and one index buffer, and each one's range.
pub(super) fn unit_meshes(
    device: &wgpu::Device,
) -> (wgpu::Buffer, wgpu::Buffer, [MeshRange; MESH_COUNT]) {
    let datas: [MeshData; MESH_COUNT] = [
        mesh::cube(),
        mesh::cylinder(32),
        mesh::sphere(32, 16),
        mesh::sphere(16, 8),
        mesh::quad(),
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
    let vertex_buffer = filled_buffer(
        device,
        "squat mesh vertices",
        wgpu::BufferUsages::VERTEX,
        bytemuck::cast_slice(&vertices),
    );
    let index_buffer = filled_buffer(
        device,
        "squat mesh indices",
        wgpu::BufferUsages::INDEX,
        bytemuck::cast_slice(&indices),
    );
    (vertex_buffer, index_buffer, meshes)
}

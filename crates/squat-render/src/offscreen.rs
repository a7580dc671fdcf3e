//! [`OffscreenRenderer`]: the headless host of [`SceneRenderer`].
//!
//! Creates its own wgpu instance, adapter and device (any backend; on a machine without a
//! GPU, Mesa's lavapipe is the Vulkan CPU adapter), renders into an `Rgba8UnormSrgb`
//! texture and reads it back into an [`image::RgbaImage`], stripping the 256-byte row
//! padding wgpu requires for texture → buffer copies. Failing to find an adapter is a
//! [`RenderError::NoAdapter`], never a panic.

use image::RgbaImage;

use super::camera::Camera;
use super::overlay::OverlayRenderer;
use super::renderer::SceneRenderer;
use super::scene::{Scene, Theme};

/// Colour format of the offscreen target.
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// Errors of headless rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No wgpu adapter could be created.
    #[error(
        "no graphics adapter found ({0}); install a Vulkan driver (for a CPU renderer: \
         `apt-get install mesa-vulkan-drivers libvulkan1`)"
    )]
    NoAdapter(String),
    /// The adapter refused to create a device.
    #[error("could not create a graphics device: {0}")]
    Device(String),
    /// Width or height is zero.
    #[error("image size must be at least 1×1 pixels, got {0}×{1}")]
    ZeroSize(u32, u32),
    /// Larger than the device's texture limit.
    #[error("image size {0}×{1} exceeds the device limit of {2} pixels per side")]
    TooLarge(u32, u32, u32),
    /// Mapping the read-back buffer failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
}

/// An adapter from a fresh instance limited to `backends`.
fn request_adapter(backends: wgpu::Backends) -> Result<wgpu::Adapter, String> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    // Validation layers are slow on lavapipe and not needed here.
    desc.flags = wgpu::InstanceFlags::empty();
    let instance = wgpu::Instance::new(desc);
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .map_err(|e| e.to_string())
}

/// Where the last frame's time went, on the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameTimings {
    /// Building the draw lists, laying out and tessellating the overlay, recording and
    /// submitting the commands.
    pub record: std::time::Duration,
    /// Waiting for the device (on lavapipe: the rasteriser's threads drawing the frame).
    pub device: std::time::Duration,
    /// Copying the pixels out of the mapped read-back buffer.
    pub copy: std::time::Duration,
}

struct Target {
    size: [u32; 2],
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

/// Renders scenes to images without a window.
pub struct OffscreenRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    scene_renderer: SceneRenderer,
    overlay: Option<OverlayRenderer>,
    target: Option<Target>,
    timings: FrameTimings,
}

impl OffscreenRenderer {
    /// Create an instance, pick an adapter (high performance preferred) and a device, and
    /// build a 4× MSAA scene renderer for [`OFFSCREEN_FORMAT`].
    pub fn new() -> Result<Self, RenderError> {
        Self::with_msaa(4)
    }

    /// As [`Self::new`] with a given MSAA sample count (1 or 4).
    pub fn with_msaa(msaa_samples: u32) -> Result<Self, RenderError> {
        // `WGPU_BACKEND` (e.g. `vulkan`, `gl`) picks the backends; otherwise Vulkan / Metal /
        // DX12 first and OpenGL only as a fallback.
        let adapter = match wgpu::Backends::from_env() {
            Some(backends) => request_adapter(backends),
            None => request_adapter(wgpu::Backends::PRIMARY).or_else(|primary| {
                request_adapter(wgpu::Backends::GL).map_err(|gl| format!("{primary}; OpenGL: {gl}"))
            }),
        }
        .map_err(RenderError::NoAdapter)?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("squat offscreen"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let scene_renderer = SceneRenderer::new(&device, OFFSCREEN_FORMAT, msaa_samples);
        Ok(Self {
            device,
            queue,
            scene_renderer,
            overlay: None,
            target: None,
            timings: FrameTimings::default(),
        })
    }

    /// Draw scenes and the overlay in `theme`'s colours from the next frame.
    pub fn set_theme(&mut self, theme: Theme) {
        self.scene_renderer.set_theme(theme);
        if let Some(ov) = &mut self.overlay {
            ov.set_theme(theme);
        }
    }

    /// Where the last frame's time went.
    pub fn last_timings(&self) -> FrameTimings {
        self.timings
    }

    /// The wgpu device (for hosts that add their own passes).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// Render `scene` at `size_px` and read it back.
    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        size_px: [u32; 2],
    ) -> Result<RgbaImage, RenderError> {
        self.render_with_overlay(scene, camera, size_px, None::<(f64, fn(&mut egui::Ui))>)
    }

    /// Render `scene`, then, if `overlay` is given as `(t_s, ui_fn)`, paint the egui UI drawn
    /// by `ui_fn` (with egui time `t_s`) over it; read the result back.
    pub fn render_with_overlay<F: FnMut(&mut egui::Ui)>(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        size_px: [u32; 2],
        overlay: Option<(f64, F)>,
    ) -> Result<RgbaImage, RenderError> {
        let [w, h] = size_px;
        if w == 0 || h == 0 {
            return Err(RenderError::ZeroSize(w, h));
        }
        let max = self.device.limits().max_texture_dimension_2d;
        if w > max || h > max {
            return Err(RenderError::TooLarge(w, h, max));
        }
        let t0 = std::time::Instant::now();
        self.ensure_target(size_px);
        let target = self.target.as_ref().expect("target");
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("squat frame"),
            });
        self.scene_renderer.render(
            &self.device,
            &self.queue,
            &mut encoder,
            &target.view,
            size_px,
            scene,
            camera,
        );
        if let Some((t_s, ui_fn)) = overlay {
            let theme = self.scene_renderer.theme();
            let ov = self.overlay.get_or_insert_with(|| {
                let mut ov = OverlayRenderer::new(&self.device, OFFSCREEN_FORMAT);
                ov.set_theme(theme);
                ov
            });
            ov.paint(
                &self.device,
                &self.queue,
                &mut encoder,
                &target.view,
                size_px,
                t_s,
                ui_fn,
            );
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &target.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &target.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(target.padded_row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let t1 = std::time::Instant::now();

        let slice = target.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let t2 = std::time::Instant::now();
        let row = (w * 4) as usize;
        let mut pixels = Vec::with_capacity(row * h as usize);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for y in 0..h as usize {
                let start = y * target.padded_row as usize;
                pixels.extend_from_slice(&data[start..start + row]);
            }
        }
        target.readback.unmap();
        self.timings = FrameTimings {
            record: t1 - t0,
            device: t2 - t1,
            copy: t2.elapsed(),
        };
        Ok(RgbaImage::from_raw(w, h, pixels).expect("buffer holds w×h×4 bytes"))
    }

    fn ensure_target(&mut self, size: [u32; 2]) {
        if self.target.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("squat offscreen target"),
            size: wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: OFFSCREEN_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (size[0] * 4).div_ceil(align) * align;
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("squat readback"),
            size: padded_row as u64 * size[1] as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.target = Some(Target {
            size,
            texture,
            view,
            readback,
            padded_row,
        });
    }
}

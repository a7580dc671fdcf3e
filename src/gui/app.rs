//! The eframe glue: window, wgpu setup (Vulkan), the per-frame loop (advance the flight,
//! lay out the panel, paint the 3-D view) and screenshot mode.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::panel;
use super::profile::WARMUP_FRAMES;
use super::state::AppState;
use super::viewport::{ViewCallback, ViewResources};
use squat_core::scenario::Scenario;
use squat_render::{SceneBuilder, SceneOptions};

/// Frame time the automatic 3-D render scale aims under, ms.
const TARGET_FRAME_MS: f64 = 25.0;

/// Frames after the screenshot request before giving up on its reply.
const SCREENSHOT_PATIENCE_FRAMES: u64 = 120;

/// How to open the window.
#[derive(Clone, Debug)]
pub struct GuiOptions {
    /// Inner window size, logical points.
    pub size: [u32; 2],
    /// Folder whose `*.toml` files the scenario picker lists.
    pub scenario_dir: PathBuf,
    /// Screenshot mode: save the window as PNG here after `after_frames` frames, then exit.
    pub screenshot: Option<PathBuf>,
    /// Frames to fly before the screenshot.
    pub after_frames: u64,
    /// Screenshot mode: also write the per-frame log (CSV, see [`super::profile::FrameLog`])
    /// here, with the screenshot.
    pub frame_log: Option<PathBuf>,
    /// Fly this many sim seconds before the window opens.
    pub start_at_s: f64,
    /// MSAA samples of the 3-D view (1 or 4).
    pub msaa: u32,
    /// Fixed 3-D render scale in (0.25, 1]; `None`: adapt to the frame time.
    pub render_scale: Option<f32>,
    /// A reference flight A (the scenario with `--compare-set` lines), flown before the
    /// window opens and pinned, so its ghost flies beside the live flight.
    pub compare: Option<Scenario>,
    /// A storyboard to play (its first act flies; the next starts when one ends).
    pub storyboard: Option<squat_core::flight::storyboard::Storyboard>,
    /// Open the plots column on the plan against its limits (planner scenarios).
    pub plots_plan: bool,
    /// The window's and the 3-D view's colours at start.
    pub theme: squat_render::Theme,
}

impl Default for GuiOptions {
    fn default() -> Self {
        Self {
            size: [1280, 720],
            scenario_dir: PathBuf::from("scenarios"),
            screenshot: None,
            after_frames: 60,
            frame_log: None,
            start_at_s: 0.0,
            msaa: 1,
            render_scale: None,
            compare: None,
            storyboard: None,
            plots_plan: false,
            theme: squat_render::Theme::Light,
        }
    }
}

/// Screenshot-mode bookkeeping.
struct Shot {
    path: PathBuf,
    after_frames: u64,
    requested_at: Option<u64>,
    image: Arc<Mutex<Option<Arc<egui::ColorImage>>>>,
    result: Arc<Mutex<Option<Result<(), String>>>>,
}

struct GuiApp {
    state: AppState,
    scenes: SceneBuilder,
    scenes_generation: u64,
    shot: Option<Shot>,
    started: Instant,
    first_frame_ms: Option<f64>,
    /// Screenshot mode's in-process timers (from the end of the warm-up).
    profile: super::profile::FrameProfile,
    /// Time spent building this frame's scene, ms.
    scene_ms: f64,
    /// Screenshot mode's per-frame log, and where to write it.
    frame_log: Option<(PathBuf, super::profile::FrameLog)>,
}

impl GuiApp {
    fn screenshot_step(&mut self, ctx: &egui::Context) {
        let frames = self.state.frames.frames;
        let Some(shot) = &mut self.shot else {
            return;
        };
        if shot.requested_at.is_none() && frames >= shot.after_frames {
            shot.requested_at = Some(frames);
            let slot = shot.image.clone();
            let repaint = ctx.clone();
            ctx.request_screenshot(move |img| {
                *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(img);
                repaint.request_repaint();
            });
            return;
        }
        let image = shot.image.lock().unwrap_or_else(|e| e.into_inner()).take();
        let outcome = match image {
            Some(img) => Some(save_outputs(&shot.path, &img, self.frame_log.as_ref())),
            None if shot
                .requested_at
                .is_some_and(|r| frames > r + SCREENSHOT_PATIENCE_FRAMES) =>
            {
                Some(Err("the screenshot never arrived".to_string()))
            }
            None => None,
        };
        if let Some(outcome) = outcome {
            if outcome.is_ok() {
                let f = &self.state.frames;
                let timing = match f.mean_ms() {
                    Some(mean) => format!(
                        "mean frame {mean:.1} ms = {:.1} FPS, p99 {:.1} ms, max {:.1} ms (after {WARMUP_FRAMES} warm-up frames)",
                        1e3 / mean,
                        f.quantile_ms(0.99).unwrap_or(f64::NAN),
                        f.max_ms().unwrap_or(f64::NAN)
                    ),
                    None => {
                        format!(
                            "too few frames for a mean frame time (at least {} needed)",
                            WARMUP_FRAMES + 2
                        )
                    }
                };
                if let Some(p) = self.profile.report(f.frames) {
                    eprintln!("{p}");
                }
                let screen = ctx.content_rect().size() * ctx.pixels_per_point();
                eprintln!(
                    "saved {} ({}×{} px); first frame after {:.0} ms; {} frames, {timing}; 3-D render scale {:.2}; sim t = {:.2} s",
                    shot.path.display(),
                    screen.x.round(),
                    screen.y.round(),
                    self.first_frame_ms.unwrap_or(f64::NAN),
                    f.frames,
                    self.state.view.render_scale,
                    self.state.flight.sim.time()
                );
            }
            if let (Ok(()), Some((path, log))) = (&outcome, &self.frame_log) {
                eprintln!(
                    "frame log: {} ({} frames)",
                    path.display(),
                    log.len().saturating_sub(1)
                );
            }
            *shot.result.lock().unwrap_or_else(|e| e.into_inner()) = Some(outcome);
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn paint_view(
        scenes: &mut SceneBuilder,
        scene_ms: &mut f64,
        ui: &mut egui::Ui,
        rect: egui::Rect,
        state: &AppState,
    ) {
        let t0 = Instant::now();
        let ppp = ui.ctx().pixels_per_point();
        let scale = state.view.render_scale.clamp(0.25, 1.0);
        let w = (rect.width() * ppp * scale).round().max(1.0) as u32;
        let h = (rect.height() * ppp * scale).round().max(1.0) as u32;
        let mut scene = scenes.build_frame(&state.shown_frame(), &scene_options(state));
        if let Some(a) = state.ghost_run() {
            squat_render::add_ghost(&mut scene, &a.history.frame_at(state.shown_time()));
        }
        *scene_ms += t0.elapsed().as_secs_f64() * 1e3;
        let cb = ViewCallback {
            scene: Arc::new(scene),
            camera: state.view.camera,
            size_px: [w, h],
            backdrops: state.view.backdrops.clone(),
            theme: state.view.theme,
        };
        ui.painter()
            .add(egui_wgpu::Callback::new_paint_callback(rect, cb));
    }
}

impl eframe::App for GuiApp {
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        if self.first_frame_ms.is_none() {
            self.first_frame_ms = Some((now - self.started).as_secs_f64() * 1e3);
        }
        let real_dt = self.state.frames.tick(now);
        if let Some((_, log)) = &mut self.frame_log {
            log.start_frame(
                self.state.frames.frames,
                self.state.view.render_scale,
                self.state.flight.sim.time(),
            );
        }
        // Screenshot mode flies a fixed 1/60 s per frame, so its pictures are reproducible.
        let dt = if self.shot.is_some() {
            1.0 / 60.0
        } else {
            real_dt
        };
        // Once the screenshot is asked for, the flight holds: the picture and the printed
        // sim time are those of the frame it was taken in.
        if self.shot.as_ref().is_none_or(|s| s.requested_at.is_none()) {
            self.state.advance(dt);
        }
        if let Some(shot) = &self.shot
            && shot.requested_at.is_none()
            && self.state.frames.frames >= shot.after_frames
        {
            // The screenshot's frame waits for the flight to reach the time asked of it, so
            // the picture does not depend on how fast the worker was.
            self.state.settle(std::time::Duration::from_secs(600));
        }
        self.state.adapt_render_scale(TARGET_FRAME_MS);
        if self.scenes_generation != self.state.flight.flight_generation {
            self.scenes.reset();
            self.scenes_generation = self.state.flight.flight_generation;
        }
        let scenes = &mut self.scenes;
        let scene_ms = &mut self.scene_ms;
        *scene_ms = 0.0;
        panel::show(ui, &mut self.state, &mut |ui, rect, state| {
            Self::paint_view(scenes, scene_ms, ui, rect, state)
        });
        if self.shot.is_some() {
            let frames = self.state.frames.frames;
            if frames > WARMUP_FRAMES {
                self.profile.start(frames);
            }
            self.profile
                .add(now.elapsed().as_secs_f64() * 1e3, self.scene_ms);
        }
        if let Some((_, log)) = &mut self.frame_log {
            log.end_frame(now.elapsed().as_secs_f64() * 1e3);
        }
        self.screenshot_step(ui.ctx());
        if self.shot.is_some() || self.state.needs_repaint() {
            ui.ctx().request_repaint();
        }
    }
}

/// Style for a software rasteriser: square corners (fewer triangles per frame and panel).
/// Lines and shapes keep egui's anti-aliasing fringe: turning it off halved the triangles
/// but left 1–2 px plot lines jagged, which is not a trade the GUI makes for speed.
pub fn lean_style(ctx: &egui::Context) {
    ctx.all_styles_mut(|s| {
        let w = &mut s.visuals.widgets;
        for v in [
            &mut w.noninteractive,
            &mut w.inactive,
            &mut w.hovered,
            &mut w.active,
            &mut w.open,
        ] {
            v.corner_radius = egui::CornerRadius::ZERO;
        }
        s.visuals.window_corner_radius = egui::CornerRadius::ZERO;
        s.visuals.menu_corner_radius = egui::CornerRadius::ZERO;
    });
}

/// The scene options the view settings of `state` ask for.
fn scene_options(state: &AppState) -> SceneOptions {
    SceneOptions {
        see_through: state.view.see_through,
        trail: state.view.trail,
        vehicle_scale: state.view.vehicle_scale,
        show_collision_sphere: state.view.show_collision_sphere,
        // Following the drone, whatever stands in front of it goes see-through.
        see_through_occluders: state.view.follow,
        show_estimate: state.view.show_estimate,
        estimate_exaggeration: state.view.estimate_exaggeration,
        ..SceneOptions::default()
    }
}

/// Write an egui screenshot as PNG and, if asked, the frame log beside it: both or neither.
fn save_outputs(
    path: &std::path::Path,
    img: &egui::ColorImage,
    frame_log: Option<&(PathBuf, super::profile::FrameLog)>,
) -> Result<(), String> {
    let [w, h] = img.size;
    let mut bytes = Vec::with_capacity(w * h * 4);
    for c in &img.pixels {
        bytes.extend_from_slice(&c.to_srgba_unmultiplied());
    }
    let rgba = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or("screenshot has an inconsistent size")?;
    let mut png = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgba8(rgba)
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| format!("cannot encode the screenshot: {e}"))?;
    let mut staging = squat_core::util::Staging::new();
    let staged = |staging: &mut squat_core::util::Staging,
                  dest: &std::path::Path,
                  write: &dyn Fn(&mut dyn std::io::Write) -> std::io::Result<()>| {
        staging
            .file(dest)
            .and_then(|tmp| squat_core::util::write_file(&tmp, write))
            .map_err(|e| format!("{}: cannot write: {e}", dest.display()))
    };
    staged(&mut staging, path, &|wr| wr.write_all(png.get_ref()))?;
    if let Some((log_path, log)) = frame_log {
        staged(&mut staging, log_path, &|wr| log.write_csv(wr))?;
    }
    staging
        .commit()
        .map_err(|e| format!("{}: cannot write screenshot: {e}", path.display()))
}

/// Open the window on `scenario` and run until it is closed (or, in screenshot mode, until
/// the screenshot is saved).
pub fn run(scenario: Scenario, opts: GuiOptions) -> Result<(), String> {
    let started = Instant::now();
    let mut state = AppState::new(scenario, &opts.scenario_dir)?;
    state.panels.plots_plan = opts.plots_plan;
    state.view.theme = opts.theme;
    if let Some(b) = &opts.compare {
        state.add_reference_run(b, "--compare-set")?;
    }
    if let Some(sb) = opts.storyboard.clone() {
        state.play_storyboard(sb)?;
    }
    if opts.start_at_s > 0.0 && opts.start_at_s.is_finite() {
        state
            .flight
            .sim
            .send(super::worker::Command::RunUntil(opts.start_at_s));
        state.settle(std::time::Duration::from_secs(600));
    }
    if opts.screenshot.is_some() {
        // Pipelined: each frame asks for 1/60 s more and draws what has arrived.
        state.flight.step_budget = std::time::Duration::ZERO;
    } else {
        state.flight.paced = true;
    }
    if let Some(s) = opts.render_scale {
        state.view.auto_render_scale = false;
        state.view.render_scale = if s.is_finite() {
            s.clamp(0.25, 1.0)
        } else {
            1.0
        };
    }
    let result = Arc::new(Mutex::new(None));
    let shot = opts.screenshot.clone().map(|path| Shot {
        path,
        after_frames: opts.after_frames.max(1),
        requested_at: None,
        image: Arc::new(Mutex::new(None)),
        result: result.clone(),
    });
    let screenshot_mode = shot.is_some();
    let theme = opts.theme;
    let mut setup = egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    // Vulkan only: the GL backend gave a black window on the reference machine.
    setup.instance_descriptor.backends = wgpu::Backends::VULKAN;
    let wgpu_options = egui_wgpu::WgpuConfiguration {
        wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(setup),
        surface: egui_wgpu::SurfaceConfig {
            present_mode: if screenshot_mode {
                wgpu::PresentMode::AutoNoVsync
            } else {
                wgpu::PresentMode::AutoVsync
            },
            desired_maximum_frame_latency: Some(2),
        },
        ..Default::default()
    };
    let [w, h] = [opts.size[0].max(320), opts.size[1].max(240)];
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("SQuAT")
            .with_inner_size([w as f32, h as f32])
            .with_min_inner_size([320.0, 240.0])
            .with_resizable(!screenshot_mode),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options,
        // Dithering costs a noise evaluation per pixel, which a software rasteriser feels.
        dithering: false,
        ..Default::default()
    };
    let msaa = opts.msaa;
    eframe::run_native(
        "SQuAT",
        native,
        Box::new(move |cc| {
            let rs = cc
                .wgpu_render_state
                .as_ref()
                .ok_or("eframe started without a wgpu render state")?;
            if screenshot_mode {
                let info = rs.adapter.get_info();
                eprintln!(
                    "adapter: {} ({:?}, {}); surface format {:?}",
                    info.name, info.backend, info.driver_info, rs.target_format
                );
            }
            let resources = ViewResources::new(&rs.device, rs.target_format, msaa);
            rs.renderer.write().callback_resources.insert(resources);
            cc.egui_ctx.set_theme(super::view::egui_theme(theme));
            // Windows and areas appear at once (a fade-in would show in screenshots).
            cc.egui_ctx.all_styles_mut(|s| s.animation_time = 0.0);
            // On a software rasteriser (lavapipe, llvmpipe): square corners (fewer triangles).
            if rs.adapter.get_info().device_type == wgpu::DeviceType::Cpu {
                lean_style(&cc.egui_ctx);
            }
            Ok(Box::new(GuiApp {
                state,
                scenes: SceneBuilder::new(),
                scenes_generation: 0,
                shot,
                started,
                first_frame_ms: None,
                profile: Default::default(),
                frame_log: opts
                    .frame_log
                    .clone()
                    .filter(|_| screenshot_mode)
                    .map(|p| (p, Default::default())),
                scene_ms: 0.0,
            }))
        }),
    )
    .map_err(|e| format!("cannot open the window: {e}"))?;
    match result.lock().unwrap_or_else(|e| e.into_inner()).take() {
        Some(r) => r,
        None if screenshot_mode => Err("the window closed before the screenshot was taken".into()),
        None => Ok(()),
    }
}

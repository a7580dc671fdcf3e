//! `squat render`: the headless host. Flies a scenario and writes a still PNG, an
//! animated GIF, an MP4 (through ffmpeg) or a directory of numbered PNG frames.
//!
//! Invariants: output is atomic (staged by [`squat_core::util::Staging`]: written to a temporary
//! path next to the target and renamed when complete; on any error, Ctrl-C, SIGTERM or
//! SIGHUP nothing is left behind and an existing file is kept), and the same scenario and
//! flags give the same frames bit for bit (frame times come from the sim clock, never from
//! wall time). Errors carry their kind ([`squat_core::util::Failure`]): bad input (exit 2),
//! failure after work started (exit 1), interrupted (exit 130).

mod encode;
mod output;
mod story_video;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use image::RgbaImage;

pub use encode::{AnimFormat, find_on_path};
pub use output::check_mp4;
pub use story_video::render_storyboard;

use crate::camera::camera_for;
use crate::overlay::{PlotExtras, overlay_layout_with, overlay_plan_layout};
use crate::{
    Camera, OffscreenRenderer, SceneBuilder, SceneOptions, Theme, TrailColoring, add_ghost,
    hud_from_sim,
};
pub use squat_core::flight::CameraMode;
use squat_core::flight::Frame;
use squat_core::scenario::Scenario;
use squat_core::sim::Simulation;
use squat_core::util::{Failure, Staging, check_interrupted, install_interrupt_handler};

/// Highest accepted frame rate.
const MAX_FPS: f64 = 240.0;

/// What the overlay's plots column shows (`--plots`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlotsArg {
    /// The tracking errors, moment and thrust over the flight so far.
    #[default]
    Tracking,
    /// The current plan's states and inputs over its horizon against the limits it keeps
    /// (planner scenarios; the tracking plots for the others).
    Plan,
}

/// How the trail is coloured (command-line form of [`TrailColoring`]).
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TrailArg {
    /// By speed.
    #[default]
    Speed,
    /// By position error.
    Error,
    /// One colour.
    Plain,
}

/// Arguments of `squat render`.
#[derive(clap::Args, Clone, Debug)]
pub struct RenderArgs {
    /// Scenario file (TOML), or the name of a built-in scenario (`warehouse`, `aggressive`).
    #[arg(value_name = "SCENARIO")]
    pub scenario: PathBuf,
    /// Output: FILE.png (still), FILE.gif or FILE.mp4 (animation), or DIR/ (numbered PNG frames).
    #[arg(long, short, value_name = "FILE")]
    pub out: PathBuf,
    /// Sim time of a still image, s (default: the end of the flight as flown: a planner's
    /// flight ends at its goal, a diverged one where it stopped).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub at: Option<f64>,
    /// Image size in pixels.
    #[arg(long, value_name = "WxH", default_value = "1280x720", value_parser = parse_size, allow_hyphen_values = true)]
    pub size: [u32; 2],
    /// Camera motion: fixed (the whole world), follow, orbit, or chase (the vehicle, its
    /// planned horizon and the stretch ahead, followed smoothly). Default: chase for
    /// planner scenarios, fixed for the others.
    #[arg(long, value_name = "MODE", value_parser = camera_mode_arg())]
    pub camera: Option<CameraMode>,
    /// Paint the telemetry plots and the HUD over the 3-D view.
    #[arg(long)]
    pub overlay: bool,
    /// What the overlay's plots column shows: `tracking` (errors, moment, thrust) or, for
    /// a planner scenario, `plan` (the plan's states and inputs against their limits).
    #[arg(long, value_enum, value_name = "WHICH", default_value_t = PlotsArg::Tracking)]
    pub plots: PlotsArg,
    /// Draw obstacles translucent.
    #[arg(long)]
    pub see_through: bool,
    /// Trail colouring.
    #[arg(long, value_enum, default_value_t = TrailArg::Speed)]
    pub trail: TrailArg,
    /// Frames per second of an animation.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    pub fps: f64,
    /// Length of an animation in sim seconds (default: the whole flight).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Multisample anti-aliasing: 1 (off) or 4.
    #[arg(long, default_value_t = 4, value_parser = parse_msaa, allow_hyphen_values = true)]
    pub msaa: u32,
    /// Override a scenario key by its dotted path, e.g. `--set controller.kp=100` (repeatable;
    /// applied in order, after any preset).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Apply a named gain preset (see `squat presets`).
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// Print nothing but errors (no progress bar, no timing report).
    #[arg(long, short)]
    pub quiet: bool,
    /// Also fly flight B, this scenario with these overrides after its own (repeatable),
    /// and draw it as a translucent ghost with a faded trail and muted plot lines.
    #[arg(long = "compare-set", value_name = "KEY=VALUE")]
    pub compare_set: Vec<String>,
    /// Fly another scenario file as the ghost flight B (with only the --compare-set lines).
    #[arg(long, value_name = "OTHER")]
    pub compare: Option<PathBuf>,
    /// Also write the whole flight (and flight B) as MCAP, as `squat run --mcap` does;
    /// written together with --out.
    #[arg(long, value_name = "FILE.mcap")]
    pub mcap: Option<PathBuf>,
    /// Colours of the background, floor and overlay: light (suited to printed figures) or
    /// dark.
    #[arg(long, value_enum, default_value_t = Theme::Light)]
    pub theme: Theme,
}

impl RenderArgs {
    /// The scene options these flags ask for (`--see-through`, `--trail`).
    fn scene_options(&self) -> SceneOptions {
        SceneOptions {
            see_through: self.see_through,
            trail: match self.trail {
                TrailArg::Speed => TrailColoring::Speed,
                TrailArg::Error => TrailColoring::Error,
                TrailArg::Plain => TrailColoring::Plain,
            },
            ..SceneOptions::default()
        }
    }

    /// Arguments with the command line's defaults for `scenario` and `out`, except that
    /// `quiet` is on (no progress bar or report when called as a library).
    pub fn new(scenario: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        Self {
            scenario: scenario.into(),
            out: out.into(),
            at: None,
            size: [1280, 720],
            camera: None,
            overlay: false,
            plots: PlotsArg::Tracking,
            see_through: false,
            trail: TrailArg::Speed,
            fps: 30.0,
            duration: None,
            msaa: 4,
            set: Vec::new(),
            preset: None,
            quiet: true,
            compare_set: Vec::new(),
            compare: None,
            mcap: None,
            theme: Theme::Light,
        }
    }
}

/// Parse `WxH` (e.g. `640x360`). Zero is accepted here and rejected by [`run`] with a
/// clearer message.
pub fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("size must look like 640x360, got `{s}`"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("size must look like 640x360, got `{s}`"))
    };
    Ok([p(w)?, p(h)?])
}

/// Parse `--msaa`: 1 or 4.
fn parse_msaa(s: &str) -> Result<u32, String> {
    match s.trim() {
        "1" => Ok(1),
        "4" => Ok(4),
        _ => Err(format!("--msaa must be 1 or 4, got `{s}`")),
    }
}

/// What the output path asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// One PNG.
    Still,
    /// An animation.
    Animation(AnimFormat),
}

/// Decide the output kind from the path: `.png`, `.gif`, `.mp4`, or a trailing `/` (or an
/// existing directory) for PNG frames.
pub fn output_kind(out: &Path) -> Result<OutputKind> {
    let s = out.to_string_lossy();
    if s.ends_with('/') || s.ends_with(std::path::MAIN_SEPARATOR) || out.is_dir() {
        return Ok(OutputKind::Animation(AnimFormat::PngDir));
    }
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "png" => Ok(OutputKind::Still),
        "gif" => Ok(OutputKind::Animation(AnimFormat::Gif)),
        "mp4" => Ok(OutputKind::Animation(AnimFormat::Mp4)),
        "" => bail!(
            "output {} has no extension: use FILE.png (still), FILE.gif or FILE.mp4 (animation), or DIR/ (PNG frames)",
            out.display()
        ),
        other => bail!(
            "unknown output extension `.{other}` in {}: use .png (still), .gif or .mp4 (animation), or DIR/ (PNG frames)",
            out.display()
        ),
    }
}

fn validate(args: &RenderArgs) -> Result<OutputKind> {
    let [w, h] = args.size;
    if w == 0 || h == 0 {
        bail!("--size {w}x{h}: width and height must be at least 1 pixel");
    }
    if w > 8192 || h > 8192 {
        bail!("--size {w}x{h}: at most 8192 pixels per side");
    }
    squat_core::limits::FRAME_PIXELS.check(
        "--size",
        format!("{w}x{h}"),
        f64::from(w) * f64::from(h),
    )?;
    let kind = output_kind(&args.out)?;
    match kind {
        OutputKind::Still => {
            if args.duration.is_some() {
                bail!("--duration applies to animations (.gif, .mp4, DIR/), not to a .png still");
            }
        }
        OutputKind::Animation(_) => {
            if args.at.is_some() {
                bail!("--at applies to a .png still; for an animation use --duration");
            }
            if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= MAX_FPS) {
                bail!("--fps {}: must be in (0, {MAX_FPS}]", args.fps);
            }
            if let Some(d) = args.duration {
                if !(d.is_finite() && d > 0.0) {
                    bail!("--duration {d}: must be a positive number of seconds");
                }
                squat_core::limits::FRAMES.check("--duration", d, frame_count(d, args.fps))?;
            }
        }
    }
    if let Some(t) = args.at
        && !(t.is_finite() && t >= 0.0)
    {
        bail!("--at {t}: must be a non-negative number of seconds");
    }
    Ok(kind)
}

/// Frames of an animation of `duration_s` at `fps` (both ends included).
fn frame_count(duration_s: f64, fps: f64) -> f64 {
    (duration_s * fps + 1e-9).floor() + 1.0
}

/// The frame-by-frame state of one render: simulation, scene builder, camera, renderer.
struct Session {
    sim: Simulation,
    /// Flight B of a comparison, flown in step with `sim` and drawn as a ghost.
    ghost: Option<Simulation>,
    labels: [String; 2],
    builder: SceneBuilder,
    opts: SceneOptions,
    base_camera: Camera,
    mode: CameraMode,
    overlay: bool,
    plots: PlotsArg,
    size: [u32; 2],
    renderer: OffscreenRenderer,
}

/// Load the scenario of `args` and build its flight; every error is bad input. Refuses a
/// flight whose telemetry (kept whole for the trail and plots) would pass
/// [`squat_core::limits::RECORDED_STEPS`], and an animation over [`squat_core::limits::FRAMES`].
fn load_flight(args: &RenderArgs, kind: OutputKind) -> Result<Simulation> {
    let bad = |e: &dyn std::fmt::Display| Failure::bad_input(e);
    squat_core::util::check_regular_input("scenario", &args.scenario)?;
    if let Some(other) = &args.compare {
        squat_core::util::check_regular_input("--compare scenario", other)?;
    }
    let sets = squat_core::scenario::overrides_with_preset(args.preset.as_deref(), &args.set)
        .map_err(|e| bad(&e))?;
    let scenario = Scenario::load(&args.scenario, &sets).map_err(|e| bad(&e))?;
    scenario.check_recordable().map_err(|e| bad(&e))?;
    if let (OutputKind::Animation(_), None) = (kind, args.duration) {
        let d = scenario.flight_duration();
        squat_core::limits::FRAMES
            .check(&d.key, &d.value, frame_count(d.seconds, args.fps))
            .map_err(|e| bad(&format!("{}: {e} (or give --duration)", scenario.origin)))?;
    }
    Simulation::new(&scenario).map_err(|e| bad(&e).into())
}

impl Session {
    fn new(args: &RenderArgs, sim: Simulation) -> Result<Self> {
        let bad = |e: &dyn std::fmt::Display| Failure::bad_input(e);
        let sets = squat_core::scenario::overrides_with_preset(args.preset.as_deref(), &args.set)
            .map_err(|e| bad(&e))?;
        let spec = squat_core::flight::compare::CompareSpec {
            sets: args.compare_set.clone(),
            other: args.compare.clone(),
        };
        let ghost = if spec.is_active() {
            let b = spec.load_b(&args.scenario, &sets).map_err(|e| bad(&e))?;
            b.check_recordable().map_err(|e| bad(&e))?;
            Some(Simulation::new(&b).map_err(|e| bad(&e))?)
        } else {
            None
        };
        let name = args.scenario.file_name().map_or_else(
            || args.scenario.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let labels = [name, spec.label()];
        let world = sim.world();
        let base_camera = Camera::framing(&world.bounds_min, &world.bounds_max);
        let mut renderer = OffscreenRenderer::with_msaa(args.msaa)?;
        renderer.set_theme(args.theme);
        let opts = args.scene_options();
        let mode = args.camera.unwrap_or(if sim.has_fixed_reference() {
            CameraMode::Fixed
        } else {
            CameraMode::Chase
        });
        Ok(Self {
            sim,
            ghost,
            labels,
            builder: SceneBuilder::new(),
            opts,
            base_camera,
            // Planner flights are chased by default: the whole forest from afar shows the
            // drone as a few pixels and hides its horizon.
            mode,
            overlay: args.overlay,
            plots: args.plots,
            size: args.size,
            renderer,
        })
    }

    /// The camera at the current instant; `horizon` is the current plan's curve (only the
    /// chase camera frames it).
    fn camera(&self, horizon: &[nalgebra::Vector3<f64>]) -> Camera {
        camera_for(
            &self.base_camera,
            self.mode,
            self.sim.world(),
            &self.sim.state().p,
            self.sim.telemetry(),
            horizon,
            self.ghost.as_ref().map(|g| &g.state().p),
            self.sim.time(),
            self.overlay.then_some(self.size),
        )
    }

    /// Render the current instant.
    fn frame(&mut self) -> Result<RgbaImage> {
        // The plan's preview is built once a frame, for the scene, the camera and the plots.
        let fr = Frame::of_sim(&self.sim);
        let preview = fr.preview.as_deref();
        let mut scene = self.builder.build_frame(&fr, &self.opts);
        // Chasing or following the drone, whatever stands between the camera and it goes
        // see-through, so a log never hides the vehicle.
        scene.see_through_occluders |= matches!(self.mode, CameraMode::Follow | CameraMode::Chase);
        if let Some(g) = &self.ghost {
            add_ghost(&mut scene, &Frame::of_sim(g));
        }
        let camera = self.camera(preview.map_or(&[][..], |p| p.curve.as_slice()));
        let img = if self.overlay {
            let hud = hud_from_sim(&self.sim);
            let rows = self.sim.telemetry();
            let extras = PlotExtras {
                ghost: self.ghost.as_ref().map(|g| g.telemetry()),
                labels: self
                    .ghost
                    .as_ref()
                    .map(|_| [self.labels[0].as_str(), self.labels[1].as_str()]),
                cursor_s: None,
            };
            let plan = match self.plots {
                PlotsArg::Plan => preview.map(|p| &p.profile),
                PlotsArg::Tracking => None,
            };
            self.renderer.render_with_overlay(
                &scene,
                &camera,
                self.size,
                Some((self.sim.time(), |ui: &mut egui::Ui| match &plan {
                    Some(profile) => overlay_plan_layout(ui, &hud, profile, &extras),
                    None => overlay_layout_with(ui, &hud, rows, &extras),
                })),
            )?
        } else {
            self.renderer.render(&scene, &camera, self.size)?
        };
        Ok(img)
    }

    /// Advance to `t_s` (`None`: the end of the flight as flown), failing if the flight
    /// ends before it. Honours an interrupt between chunks of a tenth of a sim second.
    fn seek(&mut self, t_s: Option<f64>) -> Result<()> {
        let end = self.sim.duration_hint();
        let target = t_s.unwrap_or(end);
        if target > end + 1e-9 {
            return Err(Failure::bad_input(format!(
                "--at {target} s is past the end of the flight ({end:.3} s)"
            ))
            .into());
        }
        run_interruptible(&mut self.sim, target)?;
        if let Some(g) = &mut self.ghost {
            run_interruptible(g, target)?;
        }
        let Some(t_s) = t_s else { return Ok(()) };
        if self.sim.is_finished() && self.sim.time() + self.sim.period() < t_s - 1e-9 {
            return Err(Failure::bad_input(format!(
                "--at {t_s} s is past the end of the flight: it stopped at {:.3} s ({:?})",
                self.sim.time(),
                self.sim.stop_reason()
            ))
            .into());
        }
        Ok(())
    }
}

/// Fly `sim` until `t_s` or its end, checking for an interrupt every tenth of a sim second.
fn run_interruptible(sim: &mut Simulation, t_s: f64) -> Result<(), Failure> {
    if sim.run_until_unless(t_s, squat_core::util::interrupted) {
        Ok(())
    } else {
        Err(Failure::interrupted())
    }
}

/// `--camera`'s parser: the storyboard's names of [`CameraMode`] (`fixed`, `follow`,
/// `orbit`, `chase`).
fn camera_mode_arg() -> impl clap::builder::TypedValueParser<Value = CameraMode> {
    use clap::builder::{PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(["fixed", "follow", "orbit", "chase"]).map(|name| {
        match name.as_str() {
            "follow" => CameraMode::Follow,
            "orbit" => CameraMode::Orbit,
            "chase" => CameraMode::Chase,
            _ => CameraMode::Fixed,
        }
    })
}

/// Render a still image in memory (what `squat render … --out FILE.png` writes): at
/// `--at`, or at the end of the flight as flown.
pub fn render_still(args: &RenderArgs) -> Result<RgbaImage> {
    let [w, h] = args.size;
    if w == 0 || h == 0 {
        return Err(Failure::bad_input(format!(
            "--size {w}x{h}: width and height must be at least 1 pixel"
        ))
        .into());
    }
    let sim = load_flight(args, OutputKind::Still)?;
    let mut s = Session::new(args, sim)?;
    s.seek(args.at)?;
    s.frame()
}

/// Timings of an animation export.
#[derive(Clone, Copy, Debug, Default)]
pub struct AnimStats {
    /// Frames written.
    pub frames: usize,
    /// Time stepping the simulation.
    pub sim: Duration,
    /// Time building scenes, rendering and reading frames back.
    pub render: Duration,
    /// Of `render`: building the draw lists and the overlay, recording and submitting.
    pub record: Duration,
    /// Of `render`: waiting for the device to draw (lavapipe's rasteriser threads).
    pub device: Duration,
    /// Of `render`: copying the pixels out of the read-back buffer.
    pub copy: Duration,
    /// Busy time of the encoder thread (overlaps rendering).
    pub encode: Duration,
    /// Wall time of the whole export.
    pub wall: Duration,
}

impl AnimStats {
    /// Add one frame's split of the render time.
    fn add_parts(&mut self, t: crate::FrameTimings) {
        self.record += t.record;
        self.device += t.device;
        self.copy += t.copy;
    }

    fn per_frame_ms(&self, d: Duration) -> f64 {
        d.as_secs_f64() * 1e3 / self.frames.max(1) as f64
    }

    /// One-line report: sim, render (and where it went) and encode ms/frame and the wall
    /// time.
    pub fn report(&self) -> String {
        format!(
            "{} frames in {:.2} s wall: sim {:.1} ms/frame, render {:.1} ms/frame \
             (record {:.1}, device {:.1}, read back {:.1}), encode {:.1} ms/frame (encoder thread, overlapped)",
            self.frames,
            self.wall.as_secs_f64(),
            self.per_frame_ms(self.sim),
            self.per_frame_ms(self.render),
            self.per_frame_ms(self.record),
            self.per_frame_ms(self.device),
            self.per_frame_ms(self.copy),
            self.per_frame_ms(self.encode),
        )
    }
}

/// Reserve `--out` (a folder of frames when `dir`) before any rendering, refused as bad
/// input (exit 2) when it cannot be written or names an input: the scenario, `--compare`,
/// or one of `more` (a storyboard's files).
pub(crate) fn reserve_out(
    args: &RenderArgs,
    dir: bool,
    more: &[&Path],
) -> Result<(Staging, PathBuf), Failure> {
    let mut staging = Staging::new();
    staging.inputs(
        [args.scenario.as_path()]
            .into_iter()
            .chain(args.compare.as_deref())
            .chain(more.iter().copied()),
    )?;
    let tmp = if dir {
        staging
            .dir(&args.out)
            .map_err(|e| Failure::bad_input(format!("--out: {e}")))?
    } else {
        staging.output("--out", &args.out)?
    };
    Ok((staging, tmp))
}

/// Reserve `--mcap` beside `--out` (same staging: both or neither are written).
fn reserve_mcap(args: &RenderArgs, staging: &mut Staging) -> Result<Option<PathBuf>, Failure> {
    let Some(p) = &args.mcap else {
        return Ok(None);
    };
    if !p
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
    {
        return Err(Failure::bad_input(format!(
            "--mcap {}: the flight is written as MCAP; name the file FILE.mcap",
            p.display()
        )));
    }
    staging.output("--mcap", p).map(Some)
}

/// Fly the flight (and flight B) again, recorded whole, and write it as MCAP to `tmp`:
/// the same flights as rendered (a flight is a pure function of its scenario).
fn write_mcap(args: &RenderArgs, tmp: Option<&Path>) -> Result<()> {
    let Some(tmp) = tmp else {
        return Ok(());
    };
    let bad = |e: &dyn std::fmt::Display| Failure::bad_input(e);
    let sets = squat_core::scenario::overrides_with_preset(args.preset.as_deref(), &args.set)
        .map_err(|e| bad(&e))?;
    let a = Scenario::load(&args.scenario, &sets).map_err(|e| bad(&e))?;
    let spec = squat_core::flight::compare::CompareSpec {
        sets: args.compare_set.clone(),
        other: args.compare.clone(),
    };
    let stop = squat_core::util::interrupted;
    let label_a = args.scenario.display().to_string();
    let bytes = if spec.is_active() {
        let b = spec.load_b(&args.scenario, &sets).map_err(|e| bad(&e))?;
        let [(ra, _), (rb, _)] = squat_core::flight::compare::fly_pair_recorded(&a, &b, stop)
            .map_err(|e| bad(&e))?
            .ok_or_else(Failure::interrupted)?;
        squat_core::flight::mcap::encode_flown(&[(&label_a, &ra), (&spec.label(), &rb)])?
    } else {
        let (ra, _) = squat_core::flight::fly_recorded(&a, stop)
            .map_err(|e| bad(&e))?
            .ok_or_else(Failure::interrupted)?;
        squat_core::flight::mcap::encode_flown(&[(&label_a, &ra)])?
    };
    squat_core::util::write_file(tmp, |w| w.write_all(&bytes)).with_context(|| {
        let dest = args.mcap.as_deref().unwrap_or(tmp);
        format!("--mcap {}: cannot write", dest.display())
    })?;
    Ok(())
}

/// Run `squat render`: validate, fly, render and write the output atomically.
pub fn run(args: &RenderArgs) -> Result<()> {
    if squat_core::flight::storyboard::is_storyboard(&args.scenario) {
        if args.mcap.is_some() {
            return Err(Failure::bad_input(
                "--mcap: a storyboard plays several flights; write each act's flight with \
                 `squat run SCENARIO --mcap`",
            )
            .into());
        }
        return story_video::run(args);
    }
    let kind = validate(args).map_err(|e| Failure::bad_input(format!("{e:#}")))?;
    install_interrupt_handler();
    match kind {
        OutputKind::Still => {
            let t0 = Instant::now();
            let sim = load_flight(args, kind)?;
            // Reserve the output before rendering: an unwritable path fails at once.
            let (mut staging, tmp) = reserve_out(args, false, &[])?;
            let mcap = reserve_mcap(args, &mut staging)?;
            let mut s = Session::new(args, sim)?;
            s.seek(args.at)?;
            let img = s.frame()?;
            check_interrupted()?;
            encode::save_png(&img, &tmp)?;
            write_mcap(args, mcap.as_deref())?;
            staging.commit().map_err(Failure::failed)?;
            if !args.quiet {
                eprintln!(
                    "wrote {} ({}×{}) in {:.2} s",
                    args.out.display(),
                    args.size[0],
                    args.size[1],
                    t0.elapsed().as_secs_f64()
                );
            }
            Ok(())
        }
        OutputKind::Animation(format) => {
            let stats = render_animation(args, format)?;
            if !args.quiet {
                eprintln!("wrote {}: {}", args.out.display(), stats.report());
            }
            Ok(())
        }
    }
}

/// Render an animation into `args.out`; returns the timings.
fn render_animation(args: &RenderArgs, format: AnimFormat) -> Result<AnimStats> {
    let wall0 = Instant::now();
    let sim = load_flight(args, OutputKind::Animation(format))?;
    let (mut staging, tmp) = reserve_out(args, format == AnimFormat::PngDir, &[])?;
    let mcap = reserve_mcap(args, &mut staging)?;
    let mut session = Session::new(args, sim)?;
    let end = session.sim.duration_hint();
    let duration = args.duration.unwrap_or(end);
    let frames = frame_count(duration, args.fps) as usize;
    let mut encoder = encode::Encoder::spawn(format, &tmp, args.size, args.fps)?;
    let bar = progress_bar(frames as u64, args.quiet);
    let mut stats = AnimStats {
        frames,
        ..Default::default()
    };
    stats.frames = 0;
    for i in 0..frames {
        check_interrupted()?;
        let t = i as f64 / args.fps;
        // Without --duration, stop after the first frame past the end of a flight that
        // ended early (a planner reaching its goal, a divergence); with it, hold the end.
        let ghost_done = session
            .ghost
            .as_ref()
            .is_none_or(|g| g.is_finished() && t > g.time());
        if args.duration.is_none()
            && session.sim.is_finished()
            && t > session.sim.time()
            && ghost_done
        {
            break;
        }
        let t0 = Instant::now();
        run_interruptible(&mut session.sim, t)?;
        if let Some(g) = &mut session.ghost {
            run_interruptible(g, t)?;
        }
        let t1 = Instant::now();
        let img = session
            .frame()
            .with_context(|| format!("rendering frame {i} (t = {t:.3} s)"))?;
        let t2 = Instant::now();
        encoder.push(img)?;
        stats.sim += t1 - t0;
        stats.render += t2 - t1;
        stats.add_parts(session.renderer.last_timings());
        stats.frames += 1;
        bar.inc(1);
    }
    check_interrupted()?;
    stats.encode = encoder.finish()?;
    bar.finish_and_clear();
    if format == AnimFormat::Mp4 {
        check_mp4(&tmp)?;
    }
    write_mcap(args, mcap.as_deref())?;
    staging.commit().map_err(Failure::failed)?;
    stats.wall = wall0.elapsed();
    Ok(stats)
}

pub(crate) fn progress_bar(len: u64, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(len),
        indicatif::ProgressDrawTarget::stderr(),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} rendering [{bar:30}] {pos}/{len} frames, {per_sec}, ETA {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_extensions_parse() {
        assert_eq!(parse_size("640x360").unwrap(), [640, 360]);
        assert_eq!(parse_size("0x10").unwrap(), [0, 10]);
        assert!(parse_size("640").is_err());
        assert!(parse_size("ax3").is_err());
        assert_eq!(output_kind(Path::new("a.PNG")).unwrap(), OutputKind::Still);
        assert_eq!(
            output_kind(Path::new("a.gif")).unwrap(),
            OutputKind::Animation(AnimFormat::Gif)
        );
        assert_eq!(
            output_kind(Path::new("a.mp4")).unwrap(),
            OutputKind::Animation(AnimFormat::Mp4)
        );
        assert_eq!(
            output_kind(Path::new("frames/")).unwrap(),
            OutputKind::Animation(AnimFormat::PngDir)
        );
        let e = output_kind(Path::new("a.webm")).unwrap_err().to_string();
        assert!(e.contains(".webm"), "{e}");
        assert!(output_kind(Path::new("noext")).is_err());
    }

    #[test]
    fn the_report_splits_the_render_time() {
        let ms = Duration::from_millis;
        let stats = AnimStats {
            frames: 2,
            sim: ms(4),
            render: ms(10),
            record: ms(2),
            device: ms(7),
            copy: ms(1),
            encode: ms(6),
            wall: ms(30),
        };
        let r = stats.report();
        assert!(
            r.contains("render 5.0 ms/frame (record 1.0, device 3.5, read back 0.5)"),
            "{r}"
        );
        assert!(
            r.starts_with("2 frames in 0.03 s wall: sim 2.0 ms/frame"),
            "{r}"
        );
        assert!(r.contains("encode 3.0 ms/frame"), "{r}");
    }
}

//! `squat render STORYBOARD --out demo.mp4|gif|DIR/`: plays a storyboard's acts in turn
//! and writes them as one animation with large captions and the storyboard's camera moves.
//!
//! Each act is flown by a [`FlightRun`] (its events applied at their exact steps) and drawn
//! from the recorded history, with the optional ghost flight B beside it. Frame times come
//! from the storyboard's [`Director`] (pauses hold the picture, slow motion stretches sim
//! time), never from wall time, so the same storyboard gives the same frames bit for bit.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use image::RgbaImage;

use super::encode::{self, AnimFormat};
use super::{AnimStats, OutputKind, RenderArgs};
use crate::camera::camera_for;
use crate::overlay::{PlotExtras, overlay_layout_with};
use crate::{Camera, OffscreenRenderer, SceneBuilder, SceneOptions, add_ghost, hud_from_frame};
use squat_core::flight::CameraMode;
use squat_core::flight::storyboard::{Act, Director, Storyboard};
use squat_core::flight::{FlightRun, Frame};
use squat_core::sim::Simulation;
use squat_core::util::{Failure, check_interrupted};

/// Most frames one storyboard may produce: the limit of any animation.
const MAX_FRAMES: usize = squat_core::limits::FRAMES.max as usize;

/// Validate the options that apply to a storyboard, load it and render it.
pub fn run(args: &RenderArgs) -> Result<()> {
    let bad = |e: String| -> anyhow::Error { Failure::bad_input(e).into() };
    let kind = super::output_kind(&args.out).map_err(|e| bad(format!("{e:#}")))?;
    let OutputKind::Animation(format) = kind else {
        return Err(bad(format!(
            "{} is a storyboard: render it to an animation (.gif, .mp4 or DIR/), not a .png still",
            args.scenario.display()
        )));
    };
    if args.at.is_some() || args.duration.is_some() {
        return Err(bad(
            "--at and --duration do not apply to a storyboard: its acts set the times".to_string(),
        ));
    }
    if !args.set.is_empty()
        || args.preset.is_some()
        || !args.compare_set.is_empty()
        || args.compare.is_some()
    {
        return Err(bad(
            "--set, --preset, --compare-set and --compare do not apply to a storyboard: write them in its acts".to_string(),
        ));
    }
    let [w, h] = args.size;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(bad(format!(
            "--size {w}x{h}: width and height must lie in 1–8192 pixels"
        )));
    }
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= super::MAX_FPS) {
        return Err(bad(format!(
            "--fps {}: must be in (0, {}]",
            args.fps,
            super::MAX_FPS
        )));
    }
    let sb = Storyboard::load(&args.scenario).map_err(|e| bad(format!("{e:#}")))?;
    squat_core::util::install_interrupt_handler();
    let stats = render_storyboard(args, &sb, format)?;
    if !args.quiet {
        eprintln!("wrote {}: {}", args.out.display(), stats.report());
    }
    Ok(())
}

/// Frames of a storyboard at `fps`, counted before any rendering (bounds the work).
fn frame_count(sb: &Storyboard, fps: f64) -> usize {
    sb.acts
        .iter()
        .map(|a| {
            let mut d = Director::new(a);
            let mut n = 1usize;
            while !d.at_end() && n < MAX_FRAMES {
                d.advance(1.0 / fps);
                n += 1;
            }
            n + hold_frames(a, &d, fps)
        })
        .sum()
}

/// One act being played.
struct ActPlayer<'a> {
    act: &'a Act,
    run: FlightRun,
    ghost: Option<Simulation>,
    director: Director,
}

/// Render a loaded storyboard into `args.out`.
pub fn render_storyboard(
    args: &RenderArgs,
    sb: &Storyboard,
    format: AnimFormat,
) -> Result<AnimStats> {
    let wall0 = Instant::now();
    let frames = frame_count(sb, args.fps);
    if frames >= MAX_FRAMES {
        return Err(Failure::bad_input(format!(
            "{}: {frames} frames at {} FPS is more than {MAX_FRAMES}: shorten the acts or lower --fps",
            sb.origin,
            args.fps
        ))
        .into());
    }
    let scenarios: Vec<&Path> = sb
        .acts
        .iter()
        .map(|a| Path::new(a.flight.scenario.origin.as_str()))
        .collect();
    let (staging, tmp) = super::reserve_out(args, format == AnimFormat::PngDir, &scenarios)?;
    let mut renderer = OffscreenRenderer::with_msaa(args.msaa)?;
    renderer.set_theme(args.theme);
    let mut encoder = encode::Encoder::spawn(format, &tmp, args.size, args.fps)?;
    let bar = super::progress_bar(frames as u64, args.quiet);
    let opts = args.scene_options();
    let mut stats = AnimStats::default();
    let dt = 1.0 / args.fps;
    for (i, act) in sb.acts.iter().enumerate() {
        let mut p = ActPlayer {
            act,
            run: FlightRun::new(act.flight.clone())
                .with_context(|| format!("act {} of {}", i + 1, sb.origin))?,
            ghost: match &act.compare {
                Some(s) => Some(Simulation::new(s)?),
                None => None,
            },
            director: Director::new(act),
        };
        let mut builder = SceneBuilder::new();
        let mut t = 0.0;
        loop {
            check_interrupted()?;
            let t0 = Instant::now();
            p.run.run_until(t);
            if let Some(g) = &mut p.ghost {
                g.run_until(t);
            }
            let t1 = Instant::now();
            let img = frame(&mut renderer, &mut builder, &p, &opts, args, &sb.title, i)
                .with_context(|| format!("rendering act {} at t = {t:.3} s", i + 1))?;
            let t2 = Instant::now();
            stats.add_parts(renderer.last_timings());
            let done = p.director.at_end()
                || (p.run.is_finished()
                    && t >= p.run.time()
                    && p.ghost
                        .as_ref()
                        .is_none_or(|g| g.is_finished() && t >= g.time()));
            let copies = if done {
                1 + hold_frames(act, &p.director, args.fps)
            } else {
                1
            };
            for _ in 0..copies {
                encoder.push(img.clone())?;
                stats.frames += 1;
                bar.inc(1);
            }
            stats.sim += t1 - t0;
            stats.render += t2 - t1;
            if done {
                break;
            }
            t = p.director.advance(dt);
        }
    }
    check_interrupted()?;
    stats.encode = encoder.finish()?;
    bar.finish_and_clear();
    if format == AnimFormat::Mp4 {
        super::check_mp4(&tmp)?;
    }
    staging.commit().map_err(Failure::failed)?;
    stats.wall = wall0.elapsed();
    Ok(stats)
}

/// Frames the act's last picture holds: its `hold`, or longer while a caption is owed
/// reading time ([`Director::caption_time_left_s`]). A video does not `wait`.
fn hold_frames(act: &Act, d: &Director, fps: f64) -> usize {
    (act.hold_s.max(d.caption_time_left_s()) * fps).round() as usize
}

fn frame(
    renderer: &mut OffscreenRenderer,
    builder: &mut SceneBuilder,
    p: &ActPlayer<'_>,
    opts: &SceneOptions,
    args: &RenderArgs,
    title: &str,
    act_index: usize,
) -> Result<RgbaImage> {
    let history = p.run.history();
    let fr: Frame<'_> = history.frame_at_step(p.run.step_index());
    let mut scene = builder.build_frame(&fr, opts);
    if let Some(g) = &p.ghost {
        add_ghost(&mut scene, &Frame::of_sim(g));
    }
    let t = p.director.time();
    let (mode, zoom) = p.director.camera_at(t);
    let world = &history.world;
    let base = Camera::framing(&world.bounds_min, &world.bounds_max);
    let mut camera = camera_for(
        &base,
        mode,
        world,
        &fr.state.p,
        fr.telemetry,
        fr.preview.as_ref().map_or(&[][..], |p| p.curve.as_slice()),
        p.ghost.as_ref().map(|g| &g.state().p),
        fr.t_s,
        args.overlay.then_some(args.size),
    );
    camera.zoom(1.0 / zoom);
    // Following the drone, whatever stands between the camera and it goes see-through
    // (as in the GUI's follow view), so a log never hides the vehicle.
    scene.see_through_occluders |= matches!(mode, CameraMode::Follow | CameraMode::Chase);
    let captions: Vec<String> = p
        .director
        .captions()
        .iter()
        .map(|s| s.to_string())
        .collect();
    // Points are pixels in the offscreen overlay (its scale factor is 1).
    let vehicle_px = camera
        .project(&fr.state.p, args.size)
        .map(|[x, y]| egui::pos2(x as f32, y as f32));
    let hud_data = hud_from_frame(&fr);
    let act_title = if p.act.title.is_empty() {
        format!("{title} — act {}", act_index + 1)
    } else {
        p.act.title.clone()
    };
    let labels = p.ghost.as_ref().map(|_| ["", p.act.compare_label.as_str()]);
    let ghost_rows = p.ghost.as_ref().map(|g| g.telemetry());
    let overlay = args.overlay;
    let img = renderer.render_with_overlay(
        &scene,
        &camera,
        args.size,
        Some((fr.t_s, |ui: &mut egui::Ui| {
            let title = if overlay {
                let extras = PlotExtras {
                    ghost: ghost_rows,
                    labels,
                    cursor_s: None,
                };
                overlay_layout_with(ui, &hud_data, fr.telemetry, &extras);
                None
            } else {
                Some(corner(ui, &act_title, &hud_data, labels.map(|l| l[1])))
            };
            // Captions moved to the top start below the act's title.
            let keep_clear: Vec<egui::Rect> = title.into_iter().collect();
            crate::captions::captions_ui_clear_of(ui, &captions, vehicle_px, &keep_clear);
        })),
    )?;
    Ok(img)
}

/// The act's title, the sim time and (with a ghost) what the ghost is, top left; returns
/// the label's rect.
fn corner(
    ui: &mut egui::Ui,
    title: &str,
    h: &crate::overlay::Hud,
    ghost: Option<&str>,
) -> egui::Rect {
    let screen = ui.max_rect();
    egui::Area::new(egui::Id::unique("squat-story-corner"))
        .fixed_pos(screen.min + egui::vec2(8.0, 8.0))
        .fade_in(false)
        .interactable(false)
        .show(ui.ctx(), |ui| {
            egui::Frame::new()
                .fill(egui::Color32::from_rgba_unmultiplied(255, 255, 255, 200))
                .corner_radius(4.0)
                .inner_margin(6.0)
                .show(ui, |ui| {
                    ui.style_mut().wrap_mode = Some(egui::TextWrapMode::Extend);
                    ui.label(egui::RichText::new(title).strong());
                    ui.label(egui::RichText::new(format!("t = {:5.2} s", h.t_s)).monospace());
                    if let Some(g) = ghost {
                        ui.label(
                            egui::RichText::new(format!("ghost: {g}"))
                                .small()
                                .color(egui::Color32::from_rgb(120, 60, 190)),
                        );
                    }
                    if h.collided {
                        ui.label(
                            egui::RichText::new("COLLISION")
                                .strong()
                                .color(egui::Color32::from_rgb(230, 20, 20)),
                        );
                    }
                });
        })
        .response
        .rect
}

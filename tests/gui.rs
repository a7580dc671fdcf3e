//! The GUI: its panel driven headlessly on a plain `egui::Context` (sliders, typed values,
//! presets, saving, keys, divergence and reset), and the real window under `xvfb-run` in
//! screenshot mode.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use egui::{Event, Key, Modifiers, PointerButton, Pos2, RawInput, Rect, pos2, vec2};
use squat::gui::AppState;
use squat::gui::panel;
use squat::gui::state::Status;
use squat_core::scenario::Scenario;
use squat_core::sim::StopReason;

/// Runs frames of the GUI's panel on a plain egui context, with no window and no GPU.
struct Harness {
    ctx: egui::Context,
    state: AppState,
    t: f64,
    /// The window, points.
    size: egui::Vec2,
}

impl Harness {
    fn new() -> Self {
        Self::with("warehouse")
    }

    /// The GUI flying the built-in scenario `name`.
    fn with(name: &str) -> Self {
        Self::with_sets(name, &[])
    }

    /// The GUI flying the built-in scenario `name` with `sets` overrides.
    fn with_sets(name: &str, sets: &[&str]) -> Self {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scenario = Scenario::builtin(name, &sets).unwrap();
        let mut state = AppState::new(scenario, Path::new("scenarios")).unwrap();
        // Step counts below must not depend on how busy the test machine is.
        state.flight.step_budget = std::time::Duration::from_secs(10);
        let ctx = egui::Context::default();
        ctx.all_styles_mut(|s| s.animation_time = 0.0);
        let mut h = Self {
            ctx,
            state,
            t: 0.0,
            size: vec2(1280.0, 1400.0),
        };
        // Two frames so every widget has a place (and a recorded rect).
        h.frame(vec![]);
        h.frame(vec![]);
        h
    }

    fn frame(&mut self, events: Vec<Event>) {
        let _ = self.frame_output(events);
    }

    /// One frame, returning what egui painted.
    fn frame_output(&mut self, events: Vec<Event>) -> egui::FullOutput {
        self.t += 1.0 / 60.0;
        let raw = RawInput {
            screen_rect: Some(Rect::from_min_size(Pos2::ZERO, self.size)),
            time: Some(self.t),
            events,
            ..Default::default()
        };
        let state = &mut self.state;
        let out = self.ctx.run_ui(raw, |ui| {
            panel::show(ui, state, &mut |_ui, _rect, _state| {});
        });
        // As the app does after every frame: push the edits into the flight.
        self.state.apply_live();
        out
    }

    /// The texts painted in the last frame inside `area` (their galleys' top-left corner).
    fn texts_in(&mut self, area: Rect) -> Vec<String> {
        let out = self.frame_output(vec![]);
        let mut texts = Vec::new();
        for c in &out.shapes {
            if let egui::Shape::Text(t) = &c.shape
                && area.contains(t.pos)
                && t.fallback_color.a() > 0
            {
                texts.push(t.galley.text().to_string());
            }
        }
        texts
    }

    fn rect(&self, name: &str) -> Rect {
        *self.state.panels.widget_rects.get(name).unwrap_or_else(|| {
            panic!(
                "no widget named {name}: {:?}",
                self.state.panels.widget_rects.keys()
            )
        })
    }

    fn click(&mut self, name: &str) {
        let p = self.rect(name).center();
        self.frame(vec![Event::PointerMoved(p)]);
        self.frame(vec![button(p, true)]);
        self.frame(vec![button(p, false)]);
    }

    fn drag(&mut self, from: Pos2, to: Pos2) {
        self.frame(vec![Event::PointerMoved(from)]);
        self.frame(vec![button(from, true)]);
        for i in 1..=5 {
            let p = from + (to - from) * (i as f32 / 5.0);
            self.frame(vec![Event::PointerMoved(p)]);
        }
        self.frame(vec![button(to, false)]);
    }

    /// Type `text` into the numeric entry `key` (replacing its content) and press Enter.
    fn type_into(&mut self, key: &str, text: &str) {
        self.click(&format!("{key}.text"));
        self.state
            .panels
            .field_text
            .insert(key.to_string(), text.to_string());
        self.frame(vec![press(Key::Enter)]);
        self.frame(vec![]);
    }

    fn kp_used(&self) -> f64 {
        self.state.flight.sim.controller().gains.kp
    }
}

fn button(pos: Pos2, pressed: bool) -> Event {
    Event::PointerButton {
        pos,
        button: PointerButton::Primary,
        pressed,
        modifiers: Modifiers::default(),
    }
}

fn press(key: Key) -> Event {
    Event::Key {
        key,
        physical_key: None,
        pressed: true,
        repeat: false,
        modifiers: Modifiers::default(),
    }
}

#[test]
fn dragging_the_kp_slider_changes_the_gain_the_flight_uses() {
    let mut h = Harness::new();
    assert_eq!(h.kp_used(), 100.0);
    let r = h.rect("kp.slider");
    h.drag(r.center(), pos2(r.left() + 2.0, r.center().y));
    let kp = h.state.edited.controller.kp;
    assert_eq!(kp, 0.0, "dragged to the left end (the \"0\" end stop)");
    assert_eq!(
        h.kp_used(),
        kp,
        "the controller in the flight uses the slider's value"
    );
    // Steps after the change are computed with it: the flight goes on and stays finite.
    h.state.advance(0.05);
    assert!(h.state.flight.sim.state().is_finite());
    // Dragging far past the right end clamps to the slider's maximum.
    let r = h.rect("kp.slider");
    h.drag(r.center(), pos2(r.right() + 500.0, r.center().y));
    assert_eq!(h.state.edited.controller.kp, 1000.0);
    assert_eq!(h.kp_used(), 1000.0);
}

#[test]
fn typed_values_are_applied_clamped_or_refused() {
    let mut h = Harness::new();
    h.type_into("kp", "250");
    assert_eq!(h.kp_used(), 250.0);
    assert!(h.state.status.is_none(), "{:?}", h.state.status);

    for bad in ["nan", "NaN", "inf", "-inf", "abc", ""] {
        h.type_into("kp", bad);
        assert_eq!(h.kp_used(), 250.0, "`{bad}` must be refused");
        assert_eq!(h.state.edited.controller.kp, 250.0);
        let s = h.state.status.clone().expect("a refusal is reported");
        assert!(s.is_error && s.text.contains("Kp"), "{s:?}");
        assert_eq!(
            h.state.panels.field_text["kp"], "250",
            "the field shows the kept value again"
        );
    }

    h.type_into("kd", "-5");
    assert_eq!(
        h.state.flight.sim.controller().gains.kd,
        0.0,
        "negative gains clamp to 0"
    );
    h.type_into("lambda", "1e12");
    assert_eq!(
        h.state.flight.sim.controller().gains.lambda,
        1000.0,
        "huge values clamp to the maximum"
    );
    assert!(
        h.state
            .status
            .as_ref()
            .is_some_and(|s| s.text.contains("clamped"))
    );

    // Disturbances go live too.
    h.type_into("model_error", "20");
    assert!((h.state.edited.sim.model_error - 0.2).abs() < 1e-12);
    h.type_into("model_error", "nan");
    assert!((h.state.edited.sim.model_error - 0.2).abs() < 1e-12);
    h.type_into("wind_x", "1.5");
    assert_eq!(h.state.edited.sim.wind, [1.5, 0.0, 0.0]);
    h.type_into("time_scale", "0");
    assert_eq!(h.state.flight.time_scale, 0.1);
    h.type_into("time_scale", "1000");
    assert_eq!(h.state.flight.time_scale, 10.0);
}

#[test]
fn presets_apply_with_one_click_and_reset_restores_the_scenario() {
    let mut h = Harness::new();
    h.click("preset.gentle");
    let g = h.state.flight.sim.controller().gains;
    assert_eq!((g.kp, g.kd, g.lambda, g.k), (16.0, 8.0, 20.0, 20.0));
    assert!(
        h.state
            .status
            .as_ref()
            .is_some_and(|s| !s.is_error && s.text.contains("gentle"))
    );
    h.click("reset_values");
    let g = h.state.flight.sim.controller().gains;
    assert_eq!((g.kp, g.kd, g.lambda, g.k), (100.0, 20.0, 80.0, 80.0));
}

#[test]
fn keys_play_pause_step_and_reset() {
    let mut h = Harness::new();
    assert!(h.state.flight.playing);
    h.frame(vec![press(Key::Space)]);
    assert!(!h.state.flight.playing);
    let t0 = h.state.flight.sim.time();
    h.frame(vec![press(Key::Period)]);
    assert!(
        (h.state.flight.sim.time() - t0 - h.state.flight.sim.period()).abs() < 1e-12,
        "one controller period"
    );
    h.frame(vec![press(Key::Space)]);
    assert!(h.state.flight.playing);
    h.state.advance(0.05);
    assert!(h.state.flight.sim.time() > 0.04);
    h.frame(vec![press(Key::R)]);
    assert_eq!(h.state.flight.sim.time(), 0.0);
    // After clicking the Pause button, Space toggles once (not once for the shortcut and
    // once more for a focused button).
    h.click("play");
    assert!(!h.state.flight.playing);
    h.frame(vec![press(Key::Space)]);
    h.frame(vec![]);
    assert!(h.state.flight.playing);
    // While a text field has the keyboard, the shortcuts are the field's.
    h.click("kp.text");
    h.state.advance(0.05);
    let t = h.state.flight.sim.time();
    assert!(t > 0.0);
    h.frame(vec![press(Key::R), press(Key::Space)]);
    assert!(h.state.flight.playing);
    assert_eq!(h.state.flight.sim.time(), t);
}

#[test]
fn a_diverging_flight_stops_itself_and_reset_recovers() {
    let mut h = Harness::new();
    // Seed 001's (100, 10, 20, 20) diverges on the coupled vehicle.
    h.click("preset.seed001-sliding");
    for _ in 0..2000 {
        h.state.advance(0.1);
        if h.state.flight.sim.is_finished() {
            break;
        }
    }
    // It falls: the solid floor ends the flight.
    assert_eq!(h.state.flight.sim.stop_reason(), StopReason::Crashed);
    assert!(h.state.flight_status().contains("CRASHED"));
    assert!(
        h.state
            .flight
            .sim
            .telemetry()
            .iter()
            .all(|s| s.state.is_finite())
    );
    h.frame(vec![]); // the panel draws a diverged flight without trouble
    h.click("preset.stable");
    h.click("reset");
    assert_eq!(h.state.flight.sim.stop_reason(), StopReason::Running);
    assert_eq!(h.state.flight.sim.time(), 0.0);
    h.state.advance(0.1);
    assert!(h.state.flight.sim.time() > 0.09);
}

#[test]
fn the_sim_advances_by_sim_time_with_bounded_work_per_frame() {
    let mut h = Harness::new();
    let period = h.state.flight.sim.period();
    // 1/60 s at 1× is 16 or 17 controller periods of 1 ms, whatever the frame rate.
    let mut steps = 0;
    for _ in 0..60 {
        steps += h.state.advance(1.0 / 60.0);
    }
    assert!(
        (steps as f64 * period - 1.0).abs() <= period + 1e-9,
        "{steps} steps for 1 s"
    );
    // A 10 s stall counts as at most 0.1 s (× the time scale): no spiral of catch-up.
    h.state.set_time_scale(10.0);
    let n = h.state.advance(10.0);
    assert!(n as f64 * period <= 1.0 + 1e-9, "{n} steps after a stall");
    // Garbage time deltas do nothing.
    assert_eq!(h.state.advance(f64::NAN), 0);
    assert_eq!(h.state.advance(-1.0), 0);
    // Out of wall-clock budget, a frame does not wait for the flight (a slow step, e.g. a
    // planner solve, runs on the worker thread): it shows what has arrived, and the
    // flight reaches the time asked of it on its own.
    h.state.flight.step_budget = std::time::Duration::ZERO;
    h.state.set_time_scale(1.0);
    let t0 = h.state.flight.sim.time();
    let _ = h.state.advance(0.05);
    assert!(h.state.settle(std::time::Duration::from_secs(30)));
    assert!((h.state.flight.sim.time() - t0 - 50.0 * period).abs() < 1e-9);
}

#[test]
fn a_gui_session_replays_bit_for_bit_from_its_recorded_events() {
    let mut h = Harness::new();
    h.state.advance(0.1);
    h.type_into("kp", "64");
    h.state.advance(0.1);
    h.click("preset.gentle");
    h.state.advance(0.1);
    h.type_into("wind_y", "-0.5");
    h.state.advance(0.1);
    h.click("preset.seed001-sliding");
    h.state.advance(0.1);
    let flight = h.state.flight.sim.flight();
    // Each preset is one event that names it; the panel shows the values that fly.
    use squat_core::flight::Action;
    let presets: Vec<(u64, &Action)> = flight
        .events
        .iter()
        .filter(|e| matches!(e.action, Action::Preset(_)))
        .map(|e| (e.step, &e.action))
        .collect();
    assert_eq!(
        presets.iter().map(|p| p.1).collect::<Vec<_>>(),
        [
            &Action::Preset("gentle".into()),
            &Action::Preset("seed001-sliding".into())
        ],
        "{:?}",
        flight.events
    );
    assert_eq!(flight.events.len(), 4, "{:?}", flight.events);
    let flying = h.state.flight.sim.controller().gains;
    assert_eq!(
        (flying.kp, flying.kd, flying.lambda, flying.k),
        (100.0, 10.0, 20.0, 20.0)
    );
    assert_eq!(h.state.edited.controller.kp, 100.0);
    assert_eq!(h.state.edited.controller.lambda, 20.0);
    // The timeline marker of the last preset says which it was.
    let period = h.state.flight.sim.period();
    let end = h.state.flight.sim.time();
    let bar = h.rect("timeline");
    let x = bar.left() + bar.width() * (presets[1].0 as f64 * period / end) as f32;
    h.frame(vec![Event::PointerMoved(pos2(x, bar.center().y))]);
    h.frame(vec![]);
    assert_eq!(
        h.state.panels.timeline_hover.as_deref(),
        Some(
            format!(
                "t = {:.3} s: preset seed001-sliding",
                presets[1].0 as f64 * period
            )
            .as_str()
        )
    );
    let live: Vec<String> = h
        .state
        .flight
        .sim
        .telemetry()
        .iter()
        .map(|s| format!("{s:?}"))
        .collect();
    let mut run = squat_core::flight::FlightRun::new(flight).unwrap();
    run.run_until(h.state.flight.sim.time());
    let replayed: Vec<String> = run
        .history()
        .samples
        .iter()
        .map(|s| format!("{s:?}"))
        .collect();
    assert_eq!(live.len(), replayed.len());
    assert!(live == replayed, "the replay differs from the session");
}

#[test]
fn the_sim_thread_ends_on_scenario_change_and_window_close() {
    let mut h = Harness::new();
    let first = h.state.flight.sim.alive_flag();
    assert!(first.load(std::sync::atomic::Ordering::SeqCst));
    let i = h
        .state
        .files
        .catalog
        .iter()
        .position(|c| c.label().starts_with("forest"))
        .unwrap();
    h.state.select(i);
    assert!(!first.load(std::sync::atomic::Ordering::SeqCst));
    let second = h.state.flight.sim.alive_flag();
    h.frame(vec![]);
    assert!(second.load(std::sync::atomic::Ordering::SeqCst));
    drop(h);
    assert!(!second.load(std::sync::atomic::Ordering::SeqCst));
}

#[test]
fn save_as_writes_a_scenario_that_loads_with_the_current_values() {
    let mut h = Harness::new();
    h.type_into("kp", "64");
    h.type_into("wind_y", "-0.5");
    let dir = std::env::temp_dir().join(format!("squat-gui-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tuned.toml");
    h.state.files.save_path = path.display().to_string();
    h.click("save");
    assert!(
        h.state.status.as_ref().is_some_and(|s| !s.is_error),
        "{:?}",
        h.state.status
    );
    let back = Scenario::load(&path, &[]).unwrap();
    assert_eq!(back.controller.kp, 64.0);
    assert_eq!(back.sim.wind, [0.0, -0.5, 0.0]);
    assert_eq!(back.obstacles, h.state.loaded.obstacles);
    // And `squat run` accepts it.
    let out = Command::new(env!("CARGO_BIN_EXE_squat"))
        .args(["run", "--quiet", "--set", "sim.duration=0.5"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Saving into a folder that does not exist fails with a message, not a panic.
    h.state.files.save_path = dir.join("no/such/dir/x.toml").display().to_string();
    h.click("save");
    assert!(h.state.status.as_ref().is_some_and(|s| s.is_error));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn opening_a_bad_path_reports_and_keeps_flying() {
    let mut h = Harness::new();
    h.state.files.open_path = "no/such/file.toml".into();
    h.state.open_typed_path();
    assert!(h.state.status.as_ref().is_some_and(|s| s.is_error));
    assert_eq!(h.state.edited.name, "Warehouse");
    h.state.files.open_path = "aggressive".into();
    h.state.open_typed_path();
    assert_ne!(h.state.edited.name, "Warehouse");
    assert!(h.state.files.catalog.len() >= 2);
}

// ---- The real window under Xvfb. ----

fn have(cmd: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {cmd}"))
        .output()
        .is_ok_and(|o| o.status.success())
}

fn png(path: &Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

/// Mean and variance of the luminance in a region.
fn stats(img: &image::RgbaImage, x0: u32, y0: u32, x1: u32, y1: u32) -> (f64, f64) {
    let mut v = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            let p = img.get_pixel(x, y);
            v.push(0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64);
        }
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    (mean, var)
}

/// Whether a 960×540 picture of the warehouse window shows the 3-D scene and the panel: the
/// reason it does not, if not.
fn shows_the_warehouse(img: &image::RgbaImage) -> Result<(), String> {
    if img.dimensions() != (960, 540) {
        return Err(format!(
            "the picture is {:?}, not 960×540",
            img.dimensions()
        ));
    }
    // Layout at 960 points: controls 0–221, plots 701–960, the 3-D view between.
    let (view_mean, view_var) = stats(img, 260, 80, 660, 500);
    let (panel_mean, panel_var) = stats(img, 4, 4, 200, 530);
    if view_var <= 200.0 {
        return Err(format!("the 3-D view is flat (variance {view_var:.1})"));
    }
    if panel_var <= 50.0 {
        return Err(format!("the panel shows nothing (variance {panel_var:.1})"));
    }
    if (view_mean - panel_mean).abs() <= 3.0 && (view_var - panel_var).abs() <= 100.0 {
        return Err("view and panel look alike".into());
    }
    // The obstacle's orange-brown shows in the view (red well above blue: a picture with red
    // and blue exchanged fails here).
    let brown = orange_in_view(img);
    if brown <= 2000 {
        return Err(format!("no obstacle in the view ({brown} orange pixels)"));
    }
    Ok(())
}

/// The obstacle-orange pixels (red well above blue) in the 3-D view of a 960×540 picture.
fn orange_in_view(img: &image::RgbaImage) -> usize {
    (260..660)
        .flat_map(|x| (80..500).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let p = img.get_pixel(x, y);
            p[0] as i32 - p[2] as i32 > 40 && p[0] > 80
        })
        .count()
}

/// `squat gui warehouse` in screenshot mode under Xvfb at 960×540 (10 frames after
/// t = 12 s), the picture written to `png`, with `extra` arguments.
fn warehouse_screenshot(png: &Path, extra: &[&dyn AsRef<std::ffi::OsStr>]) -> std::process::Output {
    let mut cmd = Command::new("xvfb-run");
    cmd.args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_squat"))
        .args([
            "gui",
            "warehouse",
            "--after-frames",
            "10",
            "--size",
            "960x540",
        ])
        .args(["--start-at", "12", "--screenshot"])
        .arg(png);
    for a in extra {
        cmd.arg(a);
    }
    cmd.output().unwrap()
}

/// Fail in CI, or skip with a note elsewhere, when `cmd` is not installed.
fn require(cmd: &str, test: &str) -> bool {
    if have(cmd) {
        return true;
    }
    if std::env::var_os("CI").is_some() {
        panic!(
            "{cmd} is required in CI (apt-get install xvfb xauth mesa-vulkan-drivers libvulkan1 ffmpeg)"
        );
    }
    eprintln!("SKIPPED {test}: {cmd} is not installed");
    false
}

/// What the X server shows of the window: the window, not a capture of it, must show the
/// scene, in its colours.
#[test]
fn the_window_shows_the_scene() {
    let test = "the_window_shows_the_scene";
    if !require("Xvfb", test) || !require("ffmpeg", test) {
        return;
    }
    let dir = std::env::temp_dir().join(format!("squat-gui-present-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // An X server of its own, on the first free display (-displayfd writes its number).
    let mut xvfb = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "960x540x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut number = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(xvfb.stdout.take().unwrap()),
        &mut number,
    )
    .unwrap();
    let display = format!(":{}", number.trim());
    // The warehouse flight is over at 40 s: the window draws its last picture and holds it.
    let mut gui = Command::new(env!("CARGO_BIN_EXE_squat"));
    gui.args(["gui", "warehouse", "--size", "960x540", "--start-at", "40"])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    let mut gui = gui.spawn().unwrap();
    let grab = dir.join("grab.png");
    let mut verdict = Err("the window never showed".to_string());
    let deadline = Instant::now() + Duration::from_secs(120);
    while Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(500));
        if let Ok(Some(status)) = gui.try_wait() {
            verdict = Err(format!("the GUI exited: {status}"));
            break;
        }
        // Under `timeout`: a grab that hangs must not hang the test.
        let grabbed = Command::new("timeout")
            .args([
                "30",
                "ffmpeg",
                "-loglevel",
                "error",
                "-y",
                "-f",
                "x11grab",
                "-video_size",
                "960x540",
            ])
            .args(["-i", &format!("{display}+0,0"), "-frames:v", "1"])
            .arg(&grab)
            .status()
            .is_ok_and(|s| s.success());
        if grabbed {
            verdict = shows_the_warehouse(&png(&grab));
            if verdict.is_ok() {
                break;
            }
        }
    }
    gui.kill().ok();
    gui.wait().ok();
    xvfb.kill().ok();
    xvfb.wait().ok();
    if let Err(why) = verdict {
        panic!("{why}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn screenshot_mode_shows_the_scene_and_the_panel() {
    if !require("xvfb-run", "screenshot_mode_shows_the_scene_and_the_panel") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("squat-gui-shot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out_png: PathBuf = dir.join("shot.png");
    let out_log: PathBuf = dir.join("frames.csv");
    let out = warehouse_screenshot(&out_png, &[&"--frame-log", &out_log]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}\n{stderr}", out.status);
    assert!(stderr.contains("mean frame"), "{stderr}");
    let img = png(&out_png);
    if let Err(why) = shows_the_warehouse(&img) {
        panic!("{why}");
    }
    // The frame log: one row per frame up to the one the screenshot came in, numbered in
    // turn, each with its interval and the rasteriser's CPU time.
    let log = std::fs::read_to_string(&out_log).unwrap();
    let mut lines = log.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[..3], ["frame", "start_ms", "interval_ms"]);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!((10..200).contains(&rows.len()), "{log}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut raster_ms = 0.0;
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len(), "{log}");
        assert_eq!(r[0], (k + 1).to_string(), "{log}");
        let interval: f64 = r[col("interval_ms")].parse().unwrap();
        assert!(interval > 0.0 && interval < 60_000.0, "{log}");
        raster_ms += r[col("raster_cpu_ms")].parse::<f64>().unwrap();
    }
    assert!(raster_ms > 0.0, "no rasteriser time logged\n{log}");
    // No temp file left beside the PNG.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(left.is_empty());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn gui_arguments_are_checked_before_opening_a_window() {
    let bin = env!("CARGO_BIN_EXE_squat");
    for args in [
        vec!["gui", "--size", "10x10"],
        vec!["gui", "--size", "wide"],
        vec!["gui", "--msaa", "3"],
        vec!["gui", "--render-scale", "0"],
        vec!["gui", "no-such-scenario.toml"],
        vec!["gui", "--preset", "nope"],
        vec!["gui", "--set", "controller.kp=-1"],
        vec!["gui", "--frame-log", "frames.csv"],
        vec!["gui", "--screenshot", "a.png", "--frame-log", "frames.txt"],
    ] {
        let out = Command::new(bin)
            .args(&args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(
            !String::from_utf8_lossy(&out.stderr).trim().is_empty(),
            "{args:?} gives no message"
        );
    }
}

#[test]
fn extreme_values_fly_or_stop_but_never_crash() {
    let mut h = Harness::new();
    for text in ["0", "1e9"] {
        for key in [
            "kp",
            "kd",
            "ki",
            "lambda",
            "k",
            "kp_att",
            "kd_att",
            "model_error",
            "wind_x",
            "wind_y",
            "wind_z",
        ] {
            h.type_into(key, text);
        }
        for pd in [false, true] {
            h.state.edited.controller.kind = if pd {
                squat_core::control::ControllerKind::Pd
            } else {
                squat_core::control::ControllerKind::Sliding
            };
            h.state.reset_flight();
            for _ in 0..40 {
                h.state.advance(0.1);
                h.frame(vec![]);
            }
            let sim = &h.state.flight.sim;
            assert!(
                sim.state().is_finite(),
                "{text} pd={pd}: the state must stay finite"
            );
            assert!(
                sim.is_finished() || sim.time() > 3.9,
                "{text} pd={pd}: neither flying nor stopped ({:?} at {} s)",
                sim.stop_reason(),
                sim.time()
            );
        }
    }
}

#[test]
fn planner_weights_and_sensing_apply_at_the_next_restart() {
    let mut h = Harness::new();
    h.state.files.open_path = "scenarios/forest.toml".into();
    h.state.open_typed_path();
    assert!(
        h.state.status.as_ref().is_some_and(|s| !s.is_error),
        "{:?}",
        h.state.status
    );
    h.frame(vec![]);
    h.frame(vec![]);
    let before = h
        .state
        .flight
        .sim
        .scenario()
        .planner
        .clone()
        .expect("forest has a planner");
    h.type_into("snap_weight", "3");
    h.type_into("sensing_radius", "nan");
    assert!(h.state.status.as_ref().is_some_and(|s| s.is_error));
    h.type_into("sensing_radius", "8");
    assert!(h.state.loaded_planner_differs());
    assert_eq!(
        h.state.flight.sim.scenario().planner.as_ref(),
        Some(&before),
        "the flying planner is untouched"
    );
    h.frame(vec![press(Key::R)]);
    let now = h.state.flight.sim.scenario().planner.clone().unwrap();
    assert_eq!((now.snap_weight, now.sensing_radius_m), (3.0, 8.0));
    assert!(!h.state.loaded_planner_differs());
    // The new planner flies.
    for _ in 0..10 {
        h.state.advance(0.1);
    }
    assert!(h.state.flight.sim.time() > 0.9);
    assert_eq!(
        h.state
            .flight
            .sim
            .plan_preview()
            .map(|p| p.sensing_radius_m),
        Some(8.0)
    );
}

#[test]
fn gain_sliders_are_logarithmic_with_a_zero_end_stop() {
    let mut h = Harness::new();
    let r = h.rect("kp.slider");
    // Wide enough at 1280 px that 20 px of travel never spans more than a factor of 3.
    assert!(r.width() >= 140.0, "Kp slider only {} px wide", r.width());
    let travel = squat::gui::sliders::gain_travel(squat_core::flight::Param::Kp);
    assert!(travel.max_ratio_per(20.0, r.width() as f64 - r.height() as f64) <= 3.0);
    let mut last = 0.0;
    for frac in [0.1_f32, 0.5, 0.9] {
        let r = h.rect("kp.slider");
        let x = r.left() + r.width() * frac;
        h.drag(pos2(x, r.center().y), pos2(x + 0.01, r.center().y));
        let kp = h.state.edited.controller.kp;
        assert!(
            (travel.lo..=travel.hi).contains(&kp) && kp > last,
            "at {frac}: Kp = {kp}"
        );
        last = kp;
    }
    // Mid travel is the typical range (tens), not a crowd near 0.
    h.drag(h.rect("kp.slider").center(), h.rect("kp.slider").center());
    let mid = h.state.edited.controller.kp;
    assert!((10.0..=100.0).contains(&mid), "{mid}");
    // 0 is typed or at the end stop.
    h.type_into("lambda", "0");
    assert_eq!(h.state.flight.sim.controller().gains.lambda, 0.0);
}

#[test]
fn typed_values_keep_their_precision() {
    let mut h = Harness::new();
    h.type_into("kp", "12.3456");
    assert_eq!(h.kp_used(), 12.3456);
    assert_eq!(h.state.panels.field_text["kp"], "12.3456");
    assert_eq!(panel::fmt_num(0.000123), "0.000123");
    assert_eq!(panel::fmt_num(2500.0), "2500");
}

#[test]
fn changing_a_gain_after_the_flight_says_so_and_offers_fly_again() {
    let mut h = Harness::new();
    h.state.set_time_scale(10.0);
    for _ in 0..400 {
        h.state.advance(0.1);
        if h.state.flight.sim.is_finished() {
            break;
        }
    }
    assert!(h.state.flight.sim.is_finished());
    h.frame(vec![]);
    assert!(!h.state.panels.widget_rects.contains_key("fly_again"));
    h.click("preset.gentle");
    assert!(h.state.flight.changed_after_flight);
    h.frame(vec![]);
    assert!(
        h.state.flight.sim.is_finished(),
        "a preset does not restart the flight"
    );
    h.click("fly_again");
    assert_eq!(h.state.flight.sim.time(), 0.0);
    assert_eq!(h.state.flight.sim.controller().gains.kp, 16.0);
    assert!(!h.state.flight.changed_after_flight);
    // "Reset to scenario values" keeps the playing state too.
    h.state.flight.playing = false;
    h.frame(vec![]); // the layout settles after the note went away
    h.click("reset_values");
    assert!(!h.state.flight.playing);
    assert_eq!(h.state.flight.sim.controller().gains.kp, 100.0);
}

#[test]
fn the_status_line_stays_at_the_top_of_the_panel() {
    let mut h = Harness::new();
    h.state.files.open_path = "no/such/scenario.toml".into();
    h.state.open_typed_path();
    h.frame(vec![]);
    let r = h.rect("status");
    assert!(r.top() < 40.0 && r.bottom() < 200.0, "{r:?}");
    assert!(h.state.status.as_ref().is_some_and(|s| s.is_error));
    // Scrolling the controls does not move it.
    h.frame(vec![Event::PointerMoved(pos2(100.0, 400.0))]);
    h.frame(vec![Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: vec2(0.0, -2000.0),
        modifiers: Modifiers::default(),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
    }]);
    h.frame(vec![]);
    assert_eq!(h.rect("status"), r);
    // Messages of one word or of five lines: the status keeps its size and the controls
    // below it stay where they are (a click meant for one must not land on another).
    let mut places = Vec::new();
    for text in [
        "ok",
        &"a long message that wraps over many lines ".repeat(8),
    ] {
        h.state.status = Some(Status {
            text: text.to_string(),
            is_error: true,
        });
        h.frame(vec![]);
        h.frame(vec![]);
        places.push((h.rect("status"), h.rect("reset_values").top()));
    }
    assert_eq!(places[0], places[1]);
}

#[test]
fn the_loops_panel_follows_the_sliders_before_the_flight_does() {
    let mut h = Harness::new();
    h.frame(vec![]);
    let verdict = |h: &Harness| {
        squat::gui::loops_panel::report(&h.ctx, &h.state)
            .map(|r| r.0.verdict)
            .unwrap()
    };
    assert_eq!(verdict(&h), squat_core::analysis::Verdict::Stable);
    assert!(h.state.panels.widget_rects.contains_key("loops.poles"));
    h.click("preset.seed001-sliding");
    assert_eq!(verdict(&h), squat_core::analysis::Verdict::Unstable);
    // Still flying fine at this instant: the panel says it first.
    assert!(!h.state.flight.sim.is_finished());
    let report = squat::gui::loops_panel::report(&h.ctx, &h.state).unwrap();
    assert!(
        report.0.reason.contains("raise K = 20"),
        "{}",
        report.0.reason
    );
    // The step preview of an unstable loop runs away from 1 m.
    assert!(report.1.x_m.iter().any(|x| (x - 1.0).abs() > 1.0));
}

#[test]
fn saved_scenarios_carry_their_name_and_join_the_picker() {
    let mut h = Harness::new();
    let dir = std::env::temp_dir().join(format!("squat-gui-named-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("named.toml");
    h.state.files.save_path = path.display().to_string();
    h.state.edited.name = "My tuned warehouse".into();
    h.click("save");
    assert!(
        h.state.status.as_ref().is_some_and(|s| !s.is_error),
        "{:?}",
        h.state.status
    );
    let s = Scenario::load(&path, &[]).unwrap();
    assert_eq!(s.name, "My tuned warehouse");
    let label = path.display().to_string();
    assert!(h.state.files.catalog.iter().any(|c| c.label() == label));
    let _ = std::fs::remove_dir_all(&dir);
}

fn settle_to(h: &mut Harness, t: f64) {
    while h.state.flight.sim.time() < t - 1e-9 {
        h.state.advance(0.05);
    }
    h.state.settle(std::time::Duration::from_secs(30));
}

#[test]
fn scrubbing_the_timeline_shows_the_recorded_flight_and_replays_it_backwards() {
    use squat_render::{SceneBuilder, SceneOptions};
    let mut h = Harness::new();
    settle_to(&mut h, 1.0);
    h.frame(vec![press(Key::Space)]); // pause the live flight
    let end = h.state.flight.sim.time();
    // Drag the bar to its middle.
    let r = h.rect("timeline");
    h.drag(r.left_center() + vec2(2.0, 0.0), r.center());
    let shown = h.state.shown_time();
    assert!(h.state.replay.scrub.is_some());
    assert!((shown - end / 2.0).abs() < 0.05 * end, "{shown} of {end}");
    // The view shows the flight as it was: equal to a fresh flight stopped there.
    let mut fresh = squat_core::sim::Simulation::new(&h.state.loaded).unwrap();
    fresh.run_until(shown);
    let opts = SceneOptions::default();
    assert_eq!(
        SceneBuilder::new().build_frame(&h.state.shown_frame(), &opts),
        SceneBuilder::new().build(&fresh, &opts)
    );
    // Arrow keys step one controller period, Home and End jump.
    let n = h.state.replay.scrub.unwrap();
    h.frame(vec![press(Key::ArrowLeft)]);
    assert_eq!(h.state.replay.scrub, Some(n - 1));
    h.frame(vec![press(Key::ArrowRight)]);
    h.frame(vec![press(Key::ArrowRight)]);
    assert_eq!(h.state.replay.scrub, Some(n + 1));
    h.frame(vec![press(Key::Home)]);
    assert_eq!(h.state.replay.scrub, Some(0));
    // Replay backwards from 0.8 s at 1×: 0.1 s of real time shows 0.7 s, no re-simulation.
    h.state.scrub_to_time(0.8);
    h.state.start_replay(-1.0);
    let steps_before = h.state.flight.sim.telemetry().len();
    h.state.advance(0.1);
    assert!(
        (h.state.shown_time() - 0.7).abs() < 2e-3,
        "{}",
        h.state.shown_time()
    );
    assert_eq!(h.state.flight.sim.telemetry().len(), steps_before);
    h.frame(vec![press(Key::End)]);
    assert_eq!(h.state.replay.scrub, None);
}

#[test]
fn fly_from_here_equals_a_flight_with_the_change_at_that_time() {
    use squat_core::flight::{Action, Event, Flight, FlightRun};
    let mut h = Harness::new();
    settle_to(&mut h, 1.0);
    h.frame(vec![press(Key::Space)]);
    h.state.scrub_to_time(0.5);
    h.type_into("kp", "60");
    h.click("fly_from_here");
    assert_eq!(
        h.state.ab.runs.len(),
        1,
        "the old flight stays in the run history"
    );
    assert!((h.state.flight.sim.time() - 0.5).abs() < 1e-9);
    h.frame(vec![press(Key::Space)]);
    settle_to(&mut h, 1.2);
    let t = h.state.flight.sim.time();
    let written = Flight::new(h.state.loaded.clone()).with_events([Event {
        step: 500,
        action: Action::set_lines(["controller.kp=60.0"]).unwrap(),
    }]);
    let mut run = FlightRun::new(written).unwrap();
    run.run_until(t);
    let a: Vec<String> = run
        .history()
        .samples
        .iter()
        .map(|s| format!("{s:?}"))
        .collect();
    let b: Vec<String> = h
        .state
        .flight
        .sim
        .telemetry()
        .iter()
        .map(|s| format!("{s:?}"))
        .collect();
    assert_eq!(a.len(), b.len());
    assert!(a == b, "fly-from-here differs from the written flight");
}

#[test]
fn reset_after_a_gain_change_pins_the_previous_run_as_a_and_the_table_matches() {
    let mut h = Harness::new();
    settle_to(&mut h, 2.0);
    h.type_into("kd", "12");
    h.frame(vec![press(Key::R)]);
    assert_eq!(h.state.ab.runs.len(), 1);
    assert_eq!(
        h.state.ab.pinned,
        Some(0),
        "R after a gain change pins the previous run"
    );
    settle_to(&mut h, 2.0);
    h.frame(vec![]);
    assert!(h.state.ghost_run().is_some());
    // The table's A is the first run's summary, B this run's: equal to the same flights
    // flown headlessly.
    let a_run = h.state.pinned_run().unwrap().clone();
    let mut a = squat_core::flight::FlightRun::new(squat_core::flight::Flight {
        scenario: a_run.history.scenario.clone(),
        events: a_run.history.events.clone(),
    })
    .unwrap();
    a.run_until(a_run.history.end_s());
    assert_eq!(
        a.summary(0.0).rms_position_error_m,
        a_run.summary.rms_position_error_m
    );
    let rows = squat_core::flight::compare::ab_rows(&a_run.summary, h.state.flight.sim.summary());
    assert_eq!(rows[0].a, Some(a_run.summary.rms_position_error_m));
    assert_eq!(
        rows[0].b,
        Some(h.state.flight.sim.summary().rms_position_error_m)
    );
    assert_ne!(rows[0].a, rows[0].b, "Kd 20 and Kd 12 fly differently");
    // Eight runs at most.
    for _ in 0..10 {
        h.state.advance(0.05);
        h.frame(vec![press(Key::R)]);
    }
    assert_eq!(h.state.ab.runs.len(), 8);
}

#[test]
fn the_sweep_panel_maps_two_gains_in_the_background_and_a_click_flies_a_cell() {
    let mut h = Harness::new();
    // Tall enough for the whole panel: labels out of view are not painted.
    h.size = vec2(1280.0, 2000.0);
    h.click("sweep.header");
    h.frame(vec![]);
    h.state.edited.sim.duration = Some(2.0);
    h.click("sweep.start");
    let (_, total) = h.state.sweep.progress().expect("a sweep started");
    assert_eq!(total, 144, "12 × 12 around λ and K");
    // The UI keeps running frames while the flights fill the map in.
    let t0 = std::time::Instant::now();
    while h.state.sweep.progress().unwrap().0 < total {
        h.frame(vec![]);
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(t0.elapsed().as_secs() < 120, "sweep did not finish");
    }
    h.frame(vec![]);
    h.frame(vec![]);
    // The top-right cell: λ and K five times the scenario's (80 → 400).
    let map = h.rect("sweep.map");
    let panel = h.rect("status");
    assert!(
        map.right() <= panel.right() + 1.0,
        "the map in the panel: {map:?}"
    );
    let p = map.right_top() + vec2(-3.0, 3.0);
    // Ticks under and left of the map (first, middle, last grid points), a colour bar,
    // and the hovered cell's gains and error read out.
    let under = Rect::from_min_max(
        pos2(map.left() - 30.0, map.bottom()),
        pos2(map.right() + 30.0, map.bottom() + 16.0),
    );
    let ticks = h.texts_in(under);
    assert!(
        ticks.iter().any(|t| t == "16") && ticks.iter().any(|t| t == "400"),
        "{ticks:?}"
    );
    assert!(h.rect("sweep.colorbar").width() > 50.0);
    // The centre cell (92.6 on the grid; its 2 s flights end before the goal: "failed").
    let centre = pos2(
        map.left() + map.width() * 6.5 / 12.0,
        map.bottom() - map.height() * 6.5 / 12.0,
    );
    h.frame(vec![Event::PointerMoved(centre)]);
    let said = h.texts_in(h.rect("sweep.hover").expand(2.0));
    assert!(
        said.iter()
            .any(|t| t.starts_with("λ 92.6, K 92.6: ") && t.contains("RMS ") && t.ends_with("m)")),
        "{said:?}"
    );
    h.frame(vec![Event::PointerMoved(p)]);
    let said = h.texts_in(h.rect("sweep.hover").expand(2.0));
    assert!(
        said.iter().any(|t| t.starts_with("λ 400, K 400: ")),
        "{said:?}"
    );
    h.frame(vec![button(p, true)]);
    h.frame(vec![button(p, false)]);
    assert_eq!(h.state.edited.controller.lambda, 400.0);
    assert_eq!(h.state.edited.controller.k, 400.0);
    assert_eq!(h.state.flight.sim.controller().gains.lambda, 400.0);
    assert!(h.state.flight.sim.time() < 0.1, "the flight restarted");
}

#[test]
fn a_saved_session_is_a_storyboard_that_replays_the_flight() {
    let mut h = Harness::new();
    settle_to(&mut h, 0.5);
    h.type_into("kp", "70");
    settle_to(&mut h, 1.0);
    h.click("preset.gentle");
    settle_to(&mut h, 1.5);
    let dir = std::env::temp_dir().join(format!("squat-gui-session-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lecture.toml");
    h.state.files.session_path = path.display().to_string();
    h.click("save_session");
    assert!(
        h.state.status.as_ref().is_some_and(|s| !s.is_error),
        "{:?}",
        h.state.status
    );
    assert!(dir.join("lecture.scenario.toml").is_file());
    let sb = squat_core::flight::storyboard::Storyboard::load(&path).unwrap();
    let act = &sb.acts[0];
    assert_eq!(act.flight.events, h.state.flight.sim.flight().events);
    let mut run = squat_core::flight::FlightRun::new(act.flight.clone()).unwrap();
    run.run_until(h.state.flight.sim.time());
    let a: Vec<String> = run
        .history()
        .samples
        .iter()
        .map(|s| format!("{s:?}"))
        .collect();
    let b: Vec<String> = h
        .state
        .flight
        .sim
        .telemetry()
        .iter()
        .map(|s| format!("{s:?}"))
        .collect();
    assert!(a == b, "the saved session does not replay the flight");
    // Beside it, the flight so far as MCAP: one telemetry message per recorded step.
    let bytes = std::fs::read(dir.join("lecture.mcap")).unwrap();
    let runs = squat_core::flight::mcap::read_telemetry(&bytes, 1 << 20).unwrap();
    assert_eq!(runs.len(), 1);
    assert_eq!(runs[0].1.len(), h.state.flight.sim.history().samples.len());
    assert_eq!(
        runs[0].1.last().unwrap()["t_s"].as_f64(),
        h.state.flight.sim.history().samples.last().map(|s| s.t_s)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_storyboard_plays_its_acts_with_captions() {
    let sb = squat_core::flight::storyboard::Storyboard::load(Path::new(
        "storyboards/seed001_gains.toml",
    ))
    .unwrap();
    let mut h = Harness::new();
    h.state.play_storyboard(sb).unwrap();
    assert_eq!(
        h.state.flight.sim.controller().gains.kd,
        0.0,
        "act 1: seed001-p"
    );
    assert!(!h.state.story_captions().is_empty());
    // The act list shows every act, the first selected.
    h.frame(vec![]);
    for k in 0..5 {
        assert!(
            h.state
                .panels
                .widget_rects
                .contains_key(&format!("act.{k}")),
            "act {k}"
        );
    }
    // Act 1 diverges before its 6 s; it waits at its end for the speaker (`wait`).
    for _ in 0..400 {
        h.state.advance(0.1);
    }
    assert_eq!(h.state.story.act(), Some(0), "the lecture waits");
    let status = h
        .state
        .status
        .as_ref()
        .map(|s| s.text.clone())
        .unwrap_or_default();
    assert!(status.contains("PgDn"), "{status}");
    // PgDn: act 2 (seed001-pd) flies.
    h.frame(vec![press(Key::PageDown)]);
    assert_eq!(h.state.story.act(), Some(1));
    assert_eq!(h.state.flight.sim.controller().gains.kd, 10.0);
    assert_eq!(h.state.ab.runs.len(), 1, "act 1 is kept in the run history");
    // PgUp goes back to act 1; "next >" forward again.
    h.frame(vec![press(Key::PageUp)]);
    assert_eq!(h.state.story.act(), Some(0));
    assert_eq!(h.state.flight.sim.controller().gains.kd, 0.0);
    h.click("act.next");
    assert_eq!(h.state.story.act(), Some(1));
    h.click("act.4");
    assert_eq!(h.state.story.act(), Some(4));
    assert_eq!(
        h.state.flight.sim.controller().gains.kd,
        20.0,
        "the stable act"
    );
    // An event inside an act shows in the panel once the flight passes it.
    let ff =
        squat_core::flight::storyboard::Storyboard::load(Path::new("storyboards/feedforward.toml"))
            .unwrap();
    h.state.play_storyboard(ff).unwrap();
    assert!(h.state.edited.controller.feedforward);
    settle_to(&mut h, 9.2);
    assert!(
        !h.state.flight.sim.controller().feedforward,
        "the act switched it off at 9 s"
    );
    assert!(!h.state.edited.controller.feedforward, "the panel shows it");
}

#[test]
fn frames_are_drawn_only_while_something_can_change() {
    let mut h = Harness::new();
    settle_to(&mut h, 0.5);
    assert!(h.state.flight.playing);
    assert!(h.state.needs_repaint(), "a flying flight");
    // Paused, with everything the worker flew shown: nothing changes without input.
    h.frame(vec![press(Key::Space)]);
    assert!(!h.state.flight.playing);
    h.state.settle(std::time::Duration::from_secs(30));
    h.state.advance(0.1);
    assert!(!h.state.needs_repaint(), "a paused flight draws no frames");
    // Work asked of the worker keeps frames coming until it is shown.
    h.state
        .flight
        .sim
        .send(squat::gui::worker::Command::RunUntil(1.0));
    assert!(h.state.needs_repaint(), "a command not taken yet");
    h.state.settle(std::time::Duration::from_secs(30));
    assert!(!h.state.needs_repaint());
    assert!((h.state.flight.sim.time() - 1.0).abs() <= h.state.flight.sim.period() + 1e-9);
    // Replaying the recording draws frames.
    h.state.scrub_to_time(0.2);
    h.state.replay.rate = Some(1.0);
    assert!(h.state.needs_repaint(), "a replay");
    h.state.replay.rate = None;
    assert!(!h.state.needs_repaint());
}

#[test]
fn a_storyboard_act_holds_its_last_picture_for_its_hold_before_the_next_act() {
    let text = r#"
title = "hold"
scenario = "warehouse"

[[act]]
duration = 1.0
hold = 0.6

[[act]]
duration = 1.0
set = ["controller.kd=8"]
"#;
    let sb =
        squat_core::flight::storyboard::Storyboard::from_toml(text, "hold.toml", None).unwrap();
    let mut h = Harness::new();
    h.state.play_storyboard(sb).unwrap();
    let tol = h.state.flight.sim.period() + 1e-9;
    let act = |h: &Harness| h.state.story.board.as_ref().map(|s| s.1);
    // Fly act 1 to its end (1 s of real time at rate 1).
    let mut real = 0.0;
    while !h.state.story_holding() && real < 3.0 {
        h.state.advance(0.1);
        real += 0.1;
    }
    assert!(h.state.story_holding(), "act 1 reached its end");
    let t_end = h.state.flight.sim.time();
    assert!((t_end - 1.0).abs() <= tol, "{t_end}");
    assert_eq!(act(&h), Some(0));
    // Holding: the picture stays (no sim time passes), still act 1.
    for _ in 0..4 {
        h.state.advance(0.1);
        h.frame(vec![]);
    }
    assert_eq!(act(&h), Some(0), "0.5 s into a 0.6 s hold");
    assert_eq!(h.state.flight.sim.time(), t_end, "the flight holds");
    // Paused by the user: the hold does not run out.
    h.state.toggle_play();
    for _ in 0..10 {
        h.state.advance(0.1);
    }
    assert_eq!(act(&h), Some(0), "a paused hold waits");
    h.state.toggle_play();
    // The rest of the hold, then act 2 flies from its start.
    for _ in 0..3 {
        h.state.advance(0.1);
    }
    assert_eq!(act(&h), Some(1), "act 2 after the hold");
    assert_eq!(h.state.flight.sim.controller().gains.kd, 8.0);
    assert!(
        h.state.flight.sim.time() < 0.5,
        "{}",
        h.state.flight.sim.time()
    );
    // The last act never holds: its flight flies on past its duration.
    let mut real = 0.0;
    while h.state.flight.sim.time() < 1.3 && real < 5.0 {
        h.state.advance(0.1);
        real += 0.1;
    }
    assert!(!h.state.story_holding());
    assert!(
        h.state.flight.sim.time() >= 1.3 - 1e-9,
        "{}",
        h.state.flight.sim.time()
    );
}

#[test]
fn a_storyboard_paces_the_flight_and_moves_the_camera_until_the_user_takes_it_over() {
    use squat_core::flight::CameraMode;
    let text = r#"
title = "pacing"
scenario = "warehouse"

[[act]]
duration = 4.0
camera = "orbit"

[[act.event]]
t = 1.0
speed = 0.25
for = 1.0

[[act.event]]
t = 1.5
camera = "follow"

[[act.event]]
t = 2.5
pause = 0.5

[[act.event]]
t = 3.0
zoom = 2.0
over = 0.0
"#;
    let sb =
        squat_core::flight::storyboard::Storyboard::from_toml(text, "pacing.toml", None).unwrap();
    let mut h = Harness::new();
    h.state.play_storyboard(sb).unwrap();
    let period = h.state.flight.sim.period();
    let tol = period + 1e-9;
    let play = |h: &mut Harness, real_s: f64| {
        for _ in 0..(real_s / 0.1).round() as usize {
            h.state.advance(0.1);
        }
        h.frame(vec![]);
    };
    // Real time at the act's rate 1; the camera orbits at 0.2 rad/s of sim time.
    play(&mut h, 0.5);
    assert!(
        (h.state.flight.sim.time() - 0.5).abs() <= tol,
        "{}",
        h.state.flight.sim.time()
    );
    assert_eq!(h.state.story_camera_mode(), Some(CameraMode::Orbit));
    let (t_a, yaw_a) = (h.state.shown_time(), h.state.view.camera.yaw);
    play(&mut h, 0.5);
    let t1 = h.state.flight.sim.time();
    assert!((t1 - 1.0).abs() <= tol, "{t1}");
    let dyaw = (h.state.view.camera.yaw - yaw_a).rem_euclid(std::f64::consts::TAU);
    assert!(
        (dyaw - 0.2 * (h.state.shown_time() - t_a)).abs() < 1e-9,
        "{dyaw}"
    );
    // Slow motion: 0.8 s of real time is 0.2 s of sim time.
    play(&mut h, 0.8);
    let t2 = h.state.flight.sim.time();
    assert!((t2 - t1 - 0.2).abs() <= tol, "{t1} -> {t2}");
    // Paused by the user: neither the director nor the flight moves.
    h.state.toggle_play();
    play(&mut h, 0.5);
    assert_eq!(h.state.flight.sim.time(), t2);
    h.state.toggle_play();
    // On to 1.5 s (still slow): the act switches the camera to follow the drone.
    play(&mut h, 1.2);
    assert!((h.state.flight.sim.time() - 1.5).abs() <= tol);
    assert_eq!(h.state.story_camera_mode(), Some(CameraMode::Follow));
    assert!(h.state.view.follow);
    let p = h.state.shown_frame().state.p;
    assert!((h.state.view.camera.target - p).norm() < 1e-12);
    // Scrubbing back shows the camera the act had then.
    h.state.scrub_to_time(t_a);
    h.frame(vec![]);
    assert_eq!(h.state.story_camera_mode(), Some(CameraMode::Orbit));
    assert!((h.state.view.camera.yaw - yaw_a).abs() < 1e-9);
    h.state.go_live();
    // The rest of the slow span (0.5 s of sim time in 2 s), then 0.5 s at rate 1.
    play(&mut h, 2.0);
    assert!((h.state.flight.sim.time() - 2.0).abs() <= tol);
    for _ in 0..20 {
        if h.state.flight.sim.time() >= 2.5 - 1e-9 {
            break;
        }
        play(&mut h, 0.1);
    }
    let t_pause = h.state.flight.sim.time();
    assert!((t_pause - 2.5).abs() <= tol, "{t_pause}");
    // The act's pause holds the flight for 0.5 s of real time.
    play(&mut h, 0.4);
    assert_eq!(h.state.flight.sim.time(), t_pause);
    let d_before = h.state.view.camera.distance;
    play(&mut h, 1.0);
    assert!(
        h.state.flight.sim.time() > 3.0,
        "{}",
        h.state.flight.sim.time()
    );
    assert!(
        (h.state.view.camera.distance / d_before - 0.5).abs() < 1e-9,
        "the act zoomed in twice: {} -> {}",
        d_before,
        h.state.view.camera.distance
    );
    // Dragging the view takes the camera over: the storyboard stops moving it.
    let v = h.rect("view");
    h.drag(v.center(), v.center() + vec2(60.0, 0.0));
    assert!(!h.state.story.camera);
    assert_eq!(h.state.story_camera_mode(), None);
    let (yaw, dist) = (h.state.view.camera.yaw, h.state.view.camera.distance);
    play(&mut h, 0.5);
    assert_eq!(h.state.view.camera.yaw, yaw);
    assert_eq!(h.state.view.camera.distance, dist);
    // Past the act's 4 s (the last act) the flight flies on at the panel's speed.
    while h.state.story.director.as_ref().is_some_and(|d| !d.at_end())
        && h.state.flight.sim.time() < 5.0
    {
        play(&mut h, 0.1);
    }
    let t_end = h.state.flight.sim.time();
    assert!((t_end - 4.0).abs() <= tol, "{t_end}");
    play(&mut h, 1.0);
    assert!(h.state.story.director.is_none());
    assert!((h.state.flight.sim.time() - t_end - 1.0).abs() <= tol);
}

/// The real vehicle's rows: the keys of the panel's rows for `[sensors]` and the motor lag.
const REAL_ROWS: [&str; 5] = [
    "sensors.gyro_noise_density",
    "sensors.accel_noise_density",
    "sensors.position_noise_m",
    "sensors.latency_s",
    "vehicle.motor_time_constant_s",
];

#[test]
fn sensor_noise_latency_and_motor_lag_rows_appear_only_for_a_real_vehicle() {
    let h = Harness::with("crazyflie");
    for key in REAL_ROWS {
        for part in ["slider", "text"] {
            let r = h.rect(&format!("{key}.{part}"));
            assert!(r.width() > 10.0, "{key}.{part}: {r:?}");
        }
    }
    // Shown in the panel's units: mrad/s/√Hz, mm/s²/√Hz, mm, ms, ms.
    let shown: Vec<&str> = REAL_ROWS
        .iter()
        .map(|k| h.state.panels.field_text[*k].as_str())
        .collect();
    assert_eq!(shown, ["0.244", "1.72", "0.5", "4", "72"]);
    let wh = Harness::new();
    for key in REAL_ROWS {
        assert!(
            !wh.state
                .panels
                .widget_rects
                .contains_key(&format!("{key}.slider")),
            "warehouse has no {key} row"
        );
    }
}

#[test]
fn the_latency_and_motor_rows_change_the_flying_scenario_live() {
    let mut h = Harness::with("crazyflie");
    h.state.advance(0.1);
    assert!(h.state.settle(Duration::from_secs(60)));
    let flying = |h: &Harness| {
        let sim = &h.state.flight.sim;
        sim.flight().scenario_at(sim.history().steps())
    };
    assert_eq!(flying(&h).sensors.unwrap().latency_s, 0.004);
    // (Latencies stay small here: the Loops panel analyses every value, at once in tests,
    // and a long delay line makes that analysis slow.)
    h.type_into("sensors.latency_s", "8");
    assert_eq!(h.state.edited.sensors.as_ref().unwrap().latency_s, 0.008);
    assert_eq!(flying(&h).sensors.unwrap().latency_s, 0.008);
    let events = h.state.flight.sim.flight().events;
    assert!(
        events
            .iter()
            .any(|e| e.action.describe().contains("sensors.latency_s=0.008")),
        "{events:?}"
    );
    // Refused and clamped as any other row.
    h.type_into("sensors.latency_s", "nan");
    assert_eq!(flying(&h).sensors.unwrap().latency_s, 0.008);
    h.type_into("sensors.latency_s", "-3");
    assert_eq!(flying(&h).sensors.unwrap().latency_s, 0.0);
    // Dragged from 0 a fifth of the way along the slider (0–50 ms): about 10 ms.
    let r = h.rect("sensors.latency_s.slider");
    let y = r.center().y;
    h.drag(pos2(r.left(), y), pos2(r.left() + 0.2 * r.width(), y));
    let dragged = h.state.edited.sensors.as_ref().unwrap().latency_s;
    assert!((0.006..0.014).contains(&dragged), "{dragged}");
    assert_eq!(flying(&h).sensors.unwrap().latency_s, dragged);
    h.type_into("vehicle.motor_time_constant_s", "100");
    assert_eq!(flying(&h).vehicle.motor_time_constant_s, Some(0.1));
    h.type_into("sensors.gyro_noise_density", "0.5");
    assert_eq!(flying(&h).sensors.unwrap().gyro_noise_density, 5e-4);
    h.state.advance(0.3);
    assert!(h.state.settle(Duration::from_secs(60)));
    // The flight flew the changes: replayed from its events it is the same, bit for bit,
    // and differs from the flight without them.
    let flight = h.state.flight.sim.flight();
    let t = h.state.flight.sim.time();
    let fly = |f: squat_core::flight::Flight| {
        let mut run = squat_core::flight::FlightRun::new(f).unwrap();
        run.run_until(t);
        run.history().samples.clone()
    };
    let live = h.state.flight.sim.telemetry().to_vec();
    assert!(
        fly(flight.clone()) == live,
        "the replay differs from the session"
    );
    let plain = squat_core::flight::Flight::new(flight.scenario.clone());
    assert!(fly(plain) != live, "the changes did not change the flight");
    // What the view shows carries the real vehicle's record: the rotor bars' data.
    let frame = h.state.shown_frame();
    let real = frame
        .last_real
        .expect("the estimate and rotor speeds reach the view");
    assert_eq!(
        real,
        h.state.flight.sim.history().real_samples.last().unwrap()
    );
    let hud = squat_render::hud_from_frame(&frame);
    assert_eq!(hud.rotors.unwrap().speeds_radps, real.rotor_speeds_radps);
}

#[test]
fn the_loops_panel_shows_the_margins_and_a_bode_plot_that_follow_the_latency() {
    let mut h = Harness::with("crazyflie");
    h.frame(vec![]);
    let report = |h: &Harness| squat::gui::loops_panel::report(&h.ctx, &h.state).unwrap();
    let r = report(&h);
    for f in [&r.0.position, &r.0.attitude] {
        let cells = squat::gui::loops_panel::margin_cells(f);
        assert!(cells.iter().all(|c| c != "—"), "{cells:?}");
        assert!(f.bode.len() > 40);
        assert!(squat::gui::loops_plots::crossover(&f.bode).is_some());
    }
    let dm = r.0.delay_margin_s.unwrap();
    assert!(dm > 0.0);
    // A real vehicle opens on the Bode plot, beside the margins.
    assert!(h.rect("loops.margins").height() > 20.0);
    let bode = h.rect("loops.bode");
    assert!(bode.height() > 100.0, "{bode:?}");
    // More latency leaves less delay margin: the panel's analysis follows the sensors.
    h.type_into("sensors.latency_s", "8");
    let r2 = report(&h);
    let dm2 = r2.0.delay_margin_s.unwrap();
    assert!(
        (dm2 - (dm - 0.004)).abs() < 0.002,
        "delay margin {dm} s at 4 ms, {dm2} s at 8 ms"
    );
    // The pole map on request.
    assert!(!h.state.panels.widget_rects.contains_key("loops.poles"));
    h.click("loops.show_poles");
    assert!(h.rect("loops.poles").height() > 100.0);
    // An ideal vehicle opens on the pole map, with its margins too.
    let w = Harness::new();
    assert!(w.state.panels.widget_rects.contains_key("loops.poles"));
    assert!(!w.state.panels.widget_rects.contains_key("loops.bode"));
    let rw = squat::gui::loops_panel::report(&w.ctx, &w.state).unwrap();
    assert!(rw.0.attitude.phase_margin_deg.is_some());
}

#[test]
fn in_the_window_the_loop_analysis_runs_in_the_background_and_keeps_the_last_result() {
    let mut h = Harness::with("crazyflie");
    let loops = |h: &Harness| {
        (
            squat::gui::loops_panel::report(&h.ctx, &h.state).unwrap(),
            squat::gui::loops_panel::is_current(&h.ctx, &h.state),
        )
    };
    let (before, current) = loops(&h);
    assert!(current);
    // As the interactive window flies (paced by real time).
    h.state.flight.paced = true;
    h.type_into("sensors.latency_s", "10");
    let (shown, current) = loops(&h);
    assert!(
        !current,
        "a crazyflie's analysis takes long enough to be seen running"
    );
    assert!(
        std::sync::Arc::ptr_eq(&shown, &before),
        "the last result is shown meanwhile"
    );
    let start = Instant::now();
    while !loops(&h).1 {
        assert!(start.elapsed() < Duration::from_secs(120), "never arrived");
        std::thread::sleep(Duration::from_millis(20));
    }
    let (after, _) = loops(&h);
    assert!(after.0.delay_margin_s.unwrap() < before.0.delay_margin_s.unwrap());
    // Back to the first values: analysed again, the same figures.
    h.type_into("sensors.latency_s", "4");
    let start = Instant::now();
    while !loops(&h).1 {
        assert!(start.elapsed() < Duration::from_secs(120), "never arrived");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        loops(&h).0.0.delay_margin_s,
        before.0.delay_margin_s,
        "the same values give the same analysis"
    );
}

/// Fly on (100× time scale) until the flight ends, within 10 000 frames.
fn fly_to_end(h: &mut Harness) {
    h.state.set_time_scale(100.0);
    let mut n = 0;
    while !h.state.flight.sim.is_finished() && n < 10_000 {
        h.state.advance(0.05);
        n += 1;
    }
}

/// Restart with no damping (Kd = λ = K = 0) and fly until it crashes.
fn fly_undamped(h: &mut Harness) {
    h.state.edited.controller.kd = 0.0;
    h.state.edited.controller.lambda = 0.0;
    h.state.edited.controller.k = 0.0;
    h.state.reset_flight();
    fly_to_end(h);
}

#[test]
fn a_finished_flight_says_its_error_time_to_goal_and_clearance() {
    let mut h = Harness::new();
    fly_to_end(&mut h);
    assert!(h.state.flight.sim.is_finished());
    let summary = h.state.flight.sim.summary().clone();
    let status = h
        .state
        .status
        .clone()
        .expect("a status once the flight ends");
    assert!(!status.is_error, "{}", status.text);
    // The warehouse flies its 30 s with errors of centimetres and reaches its goal.
    assert!(
        status.text.starts_with("completed: RMS error "),
        "{}",
        status.text
    );
    let t_goal = summary
        .time_to_goal_s
        .expect("the warehouse reaches its goal");
    assert!(
        status.text.contains(&format!("goal at {t_goal:.1} s")),
        "{}",
        status.text
    );
    assert!(status.text.contains("min clearance"), "{}", status.text);
    assert_eq!(h.state.flight_status(), status.text);
    // A crash says so, in the warning colour's flag.
    let mut h = Harness::new();
    fly_undamped(&mut h);
    let status = h.state.status.clone().unwrap();
    assert!(
        status.is_error && h.state.flight.failed(),
        "{}",
        status.text
    );
    assert!(status.text.contains("press R"), "{}", status.text);
}

#[test]
fn a_crashed_run_is_marked_and_never_better() {
    use squat_core::flight::compare::{Better, ab_rows, failed, outcome};
    let mut h = Harness::new();
    // Run A: no damping; it crashes.
    fly_undamped(&mut h);
    assert!(h.state.flight.failed());
    // Back to the stable gains: A is kept and pinned, B flies to its end.
    h.state.edited.controller.kd = 20.0;
    h.state.edited.controller.lambda = 80.0;
    h.state.edited.controller.k = 80.0;
    h.frame(vec![press(Key::R)]);
    h.state.ab.pin_latest();
    fly_to_end(&mut h);
    h.frame(vec![]);
    let a = h.state.ab.pinned_run().unwrap().summary.clone();
    let b = h.state.flight.sim.summary().clone();
    assert!(
        failed(&a) && !failed(&b),
        "{} / {}",
        outcome(&a),
        outcome(&b)
    );
    assert_eq!(outcome(&b), "reached the goal");
    let rows = ab_rows(&a, &b);
    assert!(
        rows.iter()
            .all(|r| r.better != Some(Better::A) && r.better != Some(Better::Tie))
    );
    assert!(rows.iter().any(|r| r.better == Some(Better::B)));
    // Unpinned by "none": no reference, no table.
    h.click("run.none");
    assert_eq!(h.state.ab.pinned, None);
    assert!(
        h.state.ab.runs[0].label.contains("Kd 0,"),
        "{}",
        h.state.ab.runs[0].label
    );
}

#[test]
fn the_plots_follow_the_scrubbed_cursor_and_can_show_the_whole_flight() {
    let mut h = Harness::new();
    settle_to(&mut h, 24.0);
    h.frame(vec![press(Key::Space)]); // pause
    h.frame(vec![]);
    let end = h.state.flight.sim.time();
    let x = h.state.panels.plot_x;
    assert!(
        (x[1] - end).abs() < 1e-9 && (x[1] - x[0] - 10.0).abs() < 1e-9,
        "{x:?}"
    );
    // Scrub back to about 5 s: the window is centred on the cursor, not pinned to the end.
    let r = h.rect("timeline");
    let to = r.left_center() + vec2(r.width() * (5.0 / end) as f32, 0.0);
    h.drag(r.center(), to);
    h.frame(vec![]);
    let shown = h.state.shown_time();
    assert!((shown - 5.0).abs() < 1.0, "{shown}");
    let x = h.state.panels.plot_x;
    assert!(x[0] == 0.0 && x[1] == 10.0, "{x:?} around {shown}");
    // Scrubbed to the middle: centred.
    h.drag(to, r.center());
    h.frame(vec![]);
    let shown = h.state.shown_time();
    let x = h.state.panels.plot_x;
    assert!(
        ((x[0] + x[1]) / 2.0 - shown).abs() < 1e-6,
        "{x:?} around {shown}"
    );
    // "whole flight": from 0 to the end of the recording.
    h.click("plots.whole");
    h.frame(vec![]);
    assert_eq!(h.state.panels.plot_x, [0.0, end]);
}

#[test]
fn a_failed_reference_is_clipped_to_this_flights_scale_and_named() {
    let mut h = Harness::new();
    fly_undamped(&mut h);
    h.state.edited.controller.kd = 20.0;
    h.state.edited.controller.lambda = 80.0;
    h.state.edited.controller.k = 80.0;
    h.frame(vec![press(Key::R)]);
    h.state.ab.pin_latest();
    settle_to(&mut h, 3.0);
    h.frame(vec![]);
    h.frame(vec![]);
    // The legend names both flights and says A was clipped to B's scale.
    assert!(h.state.panels.widget_rects.contains_key("plots.legend"));
    assert!(h.state.panels.widget_rects.contains_key("plots.clipped"));
    // A reference that flew well is drawn as it is.
    h.frame(vec![press(Key::R)]);
    h.state.ab.pin_latest();
    settle_to(&mut h, 3.0);
    h.state.panels.widget_rects.clear();
    h.frame(vec![]);
    assert!(h.state.panels.widget_rects.contains_key("plots.legend"));
    assert!(!h.state.panels.widget_rects.contains_key("plots.clipped"));
}

#[test]
fn only_the_gains_the_verdict_names_turn_red() {
    let mut h = Harness::new();
    // Kd = 3: the position loop's damping fails; the reason names Kd and Kp.
    h.state.edited.controller.kd = 3.0;
    let mut warned = Vec::new();
    for _ in 0..200 {
        h.frame(vec![]);
        warned = h
            .state
            .panels
            .widget_rects
            .keys()
            .filter_map(|k| k.strip_suffix(".warn").map(str::to_string))
            .collect();
        if !warned.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    warned.sort();
    assert_eq!(warned, ["kd", "kp"]);
}

#[test]
fn the_loops_panel_moves_out_of_the_drones_way() {
    let mut h = Harness::new();
    settle_to(&mut h, 5.0);
    h.frame(vec![press(Key::Space)]); // pause
    h.frame(vec![]);
    let drone_px = |h: &Harness| {
        let view = h.rect("view");
        let size = [view.width() as u32, view.height() as u32];
        let p = h.state.shown_frame().state.p;
        h.state
            .view
            .camera
            .project(&p, size)
            .map(|[x, y]| view.min + vec2(x as f32, y as f32))
            .unwrap()
    };
    assert!(!h.state.panels.loops_at_top);
    let first = h.rect("loops");
    assert!(
        !first.contains(drone_px(&h)),
        "the drone starts clear of it"
    );
    // Pan the view until the drone sits in the middle of the panel's place.
    let view_h = h.rect("view").height() as f64;
    for _ in 0..40 {
        let e = first.center() - drone_px(&h);
        h.state
            .view
            .camera
            .pan(-0.5 * e.x as f64 / view_h, 0.5 * e.y as f64 / view_h);
    }
    assert!(first.contains(drone_px(&h)), "panned under the panel");
    // The panel goes to the top-right corner, off the drone, and stays there.
    h.frame(vec![]);
    h.frame(vec![]);
    assert!(h.state.panels.loops_at_top);
    let moved = h.rect("loops");
    assert!(
        moved.top() < first.top() && !moved.contains(drone_px(&h)),
        "{moved:?}"
    );
    h.frame(vec![]);
    assert!(h.state.panels.loops_at_top, "no flicker");
}

#[test]
fn in_a_small_window_the_loops_panel_starts_without_its_details() {
    let mut h = Harness::new();
    h.size = vec2(960.0, 540.0);
    for _ in 0..3 {
        h.frame(vec![]);
    }
    let view = h.rect("view");
    let loops = h.rect("loops");
    // Verdict and reason only: the panel leaves most of the view free.
    assert!(loops.area() < 0.3 * view.area(), "{loops:?} in {view:?}");
    h.state.panels.widget_rects.remove("loops.margins");
    h.frame(vec![]);
    assert!(!h.state.panels.widget_rects.contains_key("loops.margins"));
    // "details" shows the rest.
    h.click("loops.details");
    h.frame(vec![]);
    assert_eq!(h.state.panels.loops_details, Some(true));
    assert!(h.state.panels.widget_rects.contains_key("loops.margins"));
    assert!(h.rect("loops").area() > loops.area() * 2.0);
}

/// Whether widget `name` was drawn in a fresh frame (the recorded rects are kept between
/// frames, so they are cleared first).
fn drawn(h: &mut Harness, name: &str) -> bool {
    h.state.panels.widget_rects.clear();
    h.frame(vec![]);
    h.state.panels.widget_rects.contains_key(name)
}

#[test]
fn the_planner_section_names_its_model_limits_and_tube_in_full_with_units() {
    let mut h = Harness::with_sets("forest", &["sim.model_error=0.05", "sim.wind=[0,0.3,0]"]);
    settle_to(&mut h, 1.0);
    h.frame(vec![]);
    // The weights' labels carry their units and are never cut short: too wide for the
    // label column, they get a line of their own (a truncated label fits in 56 points).
    for key in ["position_weight", "terminal_weight", "snap_weight"] {
        let r = h.rect(&format!("{key}.label"));
        assert!(r.width() > 100.0, "{key}: {r:?}");
        assert!(
            r.max.y <= h.rect(&format!("{key}.slider")).min.y + 1.0,
            "{key} above its slider"
        );
    }
    // A short label stays in front of its slider.
    let (l, s) = (h.rect("wind_y.label"), h.rect("wind_y.slider"));
    assert!(l.max.x <= s.min.x && (l.center().y - s.center().y).abs() < 4.0);
    for name in ["planner.limits", "planner.tube"] {
        assert!(drawn(&mut h, name), "{name}");
    }
    let stats = h.state.flight.sim.planner_stats().unwrap();
    assert!(stats.tube_radius_m > 0.01, "{}", stats.tube_radius_m);
    let limits = h.state.shown_plan_profile().unwrap().limits;
    let cfg = h.state.flight.sim.scenario().planner.clone().unwrap();
    assert_eq!(limits.velocity_mps, cfg.max_velocity_mps);
    // The tube shrinks the acceleration the plans may use below the configured limit.
    let (a_h, a_z) = limits.acceleration_mps2.unwrap();
    assert!(a_h <= cfg.max_acceleration_mps2 && a_z < a_h, "{a_h} {a_z}");
    assert_eq!(limits.thrust_n, None);
    assert!(!drawn(&mut h, "planner.uncovered"));
    // The quadrotor model, chosen for the next flight, plans thrust and moments.
    h.state.edited.planner.as_mut().unwrap().model = squat_core::planning::PlannerModel::Quadrotor;
    h.frame(vec![press(Key::R)]);
    settle_to(&mut h, 1.0);
    let limits = h.state.shown_plan_profile().unwrap().limits;
    let (lo, hi) = limits
        .thrust_n
        .expect("a rigid-body plan has thrust limits");
    let weight = h.state.edited.vehicle.mass * h.state.edited.vehicle.gravity;
    assert!(lo < weight && weight < hi, "{lo} {weight} {hi}");
    assert!(limits.moment_nm.is_some() && limits.jerk_mps3.is_none());
}

#[test]
fn live_disturbances_beyond_what_the_tube_covers_are_flagged_until_the_next_flight() {
    let mut h = Harness::with_sets("forest", &["sim.model_error=0.05", "sim.wind=[0,0.3,0]"]);
    h.frame(vec![]);
    assert!(!drawn(&mut h, "planner.uncovered"));
    // Less wind than declared is covered; more is not.
    h.type_into("wind_y", "0.2");
    assert!(!drawn(&mut h, "planner.uncovered"));
    h.type_into("wind_y", "1");
    assert!(drawn(&mut h, "planner.uncovered"));
    assert!(
        h.state
            .panels
            .widget_rects
            .contains_key("disturbances.uncovered")
    );
    let flown = h.state.flight.sim.scenario().clone();
    let said = squat::gui::panel::uncovered_disturbances(&flown, &h.state.edited);
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(said[0].starts_with("wind y 1 N"), "{said:?}");
    h.type_into("wind_y", "0.3");
    assert!(!drawn(&mut h, "planner.uncovered"));
    // A model error past the declared one, or of the other sign.
    for pct in ["8", "-2"] {
        h.type_into("model_error", pct);
        assert!(drawn(&mut h, "planner.uncovered"), "{pct} %");
    }
    h.type_into("model_error", "3");
    assert!(!drawn(&mut h, "planner.uncovered"));
    // Flying again computes the tube for the live values: no flag, a wider tube.
    h.type_into("model_error", "5");
    let before = h.state.flight.sim.planner_stats().unwrap().tube_radius_m;
    h.type_into("wind_y", "3");
    h.frame(vec![press(Key::R)]);
    assert!(!drawn(&mut h, "planner.uncovered"));
    settle_to(&mut h, 0.5);
    let after = h.state.flight.sim.planner_stats().unwrap().tube_radius_m;
    assert!(after > before * 1.02, "{before} -> {after}");
    // A gust covers constant wind up to |wind| + gust on its axis.
    let mut declared = flown.clone();
    declared.sim.wind = [0.0, 0.3, 0.0];
    declared.sim.gust = [0.2, 0.0, 0.0];
    let mut live = declared.clone();
    live.sim.wind = [-0.2, -0.3, 0.0];
    assert!(squat::gui::panel::uncovered_disturbances(&declared, &live).is_empty());
    live.sim.wind = [0.21, 0.3, 0.0];
    assert_eq!(
        squat::gui::panel::uncovered_disturbances(&declared, &live).len(),
        1
    );
}

#[test]
fn the_plots_column_shows_the_plan_against_the_limits_it_keeps() {
    for (model, plots) in [
        ("integrator", &["plan-v", "plan-a", "plan-j", "plan-s"][..]),
        ("quadrotor", &["plan-v", "plan-thrust", "plan-moment"][..]),
    ] {
        let mut h = Harness::with_sets("forest", &[&format!("planner.model={model}")]);
        settle_to(&mut h, 3.0);
        h.frame(vec![]);
        assert!(drawn(&mut h, "plot.pos"), "tracking plots by default");
        h.click("plots.plan");
        for name in plots {
            assert!(drawn(&mut h, &format!("plot.{name}")), "{model}: {name}");
        }
        assert!(
            !drawn(&mut h, "plot.pos"),
            "{model}: the plan's plots replace the tracking plots"
        );
        let f = h.state.shown_plan_profile().unwrap();
        let l = f.limits;
        assert!(
            f.t_s.len() >= 30 && f.t_s.len() == f.v.len(),
            "{}",
            f.t_s.len()
        );
        let horizon = h
            .state
            .flight
            .sim
            .scenario()
            .planner
            .as_ref()
            .unwrap()
            .horizon_s;
        assert!((*f.t_s.last().unwrap() as f64 - horizon).abs() < 1e-3);
        // The plan flies (3 s into the forest it moves at a good part of its speed limit)
        // and keeps every limit it is drawn against.
        let v_max =
            f.v.iter()
                .flatten()
                .fold(0.0f64, |m, x| m.max(x.abs() as f64));
        assert!(
            v_max > 0.3 * l.velocity_mps && v_max <= l.velocity_mps * 1.001,
            "{model}: {v_max}"
        );
        if let Some((a_h, a_z)) = l.acceleration_mps2 {
            assert_eq!(f.a.len(), f.t_s.len());
            for a in &f.a {
                let a = a.map(|x| x as f64);
                assert!(a[0].abs().max(a[1].abs()) <= a_h * 1.001 && a[2].abs() <= a_z * 1.001);
            }
            let s = l.snap_mps4.unwrap();
            assert!(f.s.iter().flatten().all(|x| x.abs() as f64 <= s * 1.001));
        }
        if let Some((lo, hi)) = l.thrust_n {
            assert_eq!(f.thrust_n.len(), f.t_s.len());
            assert!(
                f.thrust_n
                    .iter()
                    .all(|t| (lo - 1e-5..=hi + 1e-5).contains(&(*t as f64)))
            );
            let m = l.moment_nm.unwrap();
            let inside = |x: &[f32; 3]| (0..3).all(|i| x[i].abs() as f64 <= m[i] * 1.001);
            assert!(f.moment_nm.iter().all(inside));
        }
        h.click("plots.tracking");
        assert!(drawn(&mut h, "plot.pos"));
    }
}

#[test]
fn the_pole_map_labels_its_real_axis_at_every_gain() {
    for gains in [80.0, 400.0, 2000.0] {
        let mut h = Harness::new();
        h.click("preset.seed001-sliding");
        h.state.edited.controller.lambda = gains;
        h.state.edited.controller.k = gains;
        for _ in 0..300 {
            h.frame(vec![]);
            if squat::gui::loops_panel::is_current(&h.ctx, &h.state)
                && h.state.panels.widget_rects.contains_key("loops.poles")
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        h.frame(vec![]);
        let poles = h.rect("loops.poles");
        // The tick labels under the plot (Re s) and left of it (Im s).
        let under = Rect::from_min_max(
            pos2(poles.left() - 4.0, poles.bottom()),
            pos2(poles.right() + 4.0, poles.bottom() + 16.0),
        );
        let re = h.texts_in(under);
        let ticks: Vec<&String> = re
            .iter()
            .filter(|t| {
                t.trim_start_matches('-')
                    .trim_end_matches('k')
                    .parse::<f64>()
                    .is_ok()
            })
            .collect();
        assert!(ticks.len() >= 3, "λ = K = {gains}: Re ticks {re:?}");
        assert!(ticks.iter().any(|t| *t == "0"), "λ = K = {gains}: {re:?}");
    }
}

#[test]
fn the_plots_name_their_lines_above_them_not_over_them() {
    let mut h = Harness::new();
    h.size = vec2(960.0, 540.0);
    settle_to(&mut h, 2.0);
    h.frame(vec![]);
    h.frame(vec![]);
    let plot = h.rect("plot.moment");
    let inside = h.texts_in(plot);
    assert!(
        !inside
            .iter()
            .any(|t| ["Mx", "My", "Mz"].contains(&t.as_str())),
        "a legend over the lines: {inside:?}"
    );
    let above = Rect::from_min_max(
        pos2(plot.left() - 40.0, plot.top() - 22.0),
        pos2(plot.right(), plot.top()),
    );
    let names = h.texts_in(above);
    for n in ["Mx", "My", "Mz"] {
        assert!(
            names
                .iter()
                .any(|t| t.starts_with("moment") && t.contains(n)),
            "{n} not named above the plot: {names:?}"
        );
    }
}

/// `--theme dark` (also View → theme) darkens the panels and the 3-D view's background
/// and floor together, and the scene still shows; the light theme is the default.
#[test]
fn the_dark_theme_darkens_the_panels_and_the_view() {
    if !require("xvfb-run", "the_dark_theme_darkens_the_panels_and_the_view") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("squat-gui-theme-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shot = |theme: Option<&str>| {
        let out_png = dir.join(format!("{}.png", theme.unwrap_or("default")));
        let out = match theme {
            Some(t) => warehouse_screenshot(&out_png, &[&"--theme", &t]),
            None => warehouse_screenshot(&out_png, &[]),
        };
        assert!(
            out.status.success(),
            "{theme:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        png(&out_png)
    };
    let (light, dark) = (shot(None), shot(Some("dark")));
    let (light_panel, _) = stats(&light, 4, 4, 200, 530);
    let (dark_panel, _) = stats(&dark, 4, 4, 200, 530);
    let (light_view, _) = stats(&light, 260, 80, 660, 500);
    let (dark_view, _) = stats(&dark, 260, 80, 660, 500);
    eprintln!("panel {light_panel:.0} / {dark_panel:.0}, view {light_view:.0} / {dark_view:.0}");
    assert!(
        light_panel > 200.0 && dark_panel < 60.0,
        "panel {light_panel} / {dark_panel}"
    );
    assert!(
        dark_view < light_view - 80.0,
        "view {light_view} / {dark_view}"
    );
    // The scene is there in the dark: the obstacle's orange-brown.
    let brown = orange_in_view(&dark);
    assert!(brown > 2000, "{brown} orange pixels in the dark view");
    std::fs::remove_dir_all(&dir).ok();
}

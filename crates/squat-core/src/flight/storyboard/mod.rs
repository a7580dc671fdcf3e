//! Storyboards: scripted demos as TOML. A storyboard names a scenario and lists acts; each
//! act is one flight (the scenario with the act's overrides) plus its timed events —
//! gain changes, presets, model error, wind, feed-forward, captions, camera moves, pauses
//! and slow motion — and, optionally, a ghost flight B to compare against.
//!
//! ```toml
//! title = "Feed-forward on the figure-eight"
//! scenario = "aggressive"          # a built-in name, or a path relative to this file
//! set = ["sim.duration=10"]        # overrides for every act (optional)
//!
//! [[act]]
//! title = "with feed-forward"
//! set = ["controller.feedforward=true"]
//! duration = 8.0                   # sim seconds shown (default: the whole flight)
//! hold = 1.0                       # playback seconds the last picture stays (default 1)
//! compare_set = ["controller.feedforward=false"]   # ghost flight B (optional)
//!
//! [[act.event]]
//! t = 0.0
//! caption = "Differential flatness gives the body rates the figure-eight needs"
//! for = 4.0                        # caption time, sim seconds (default 4)
//! ```
//!
//! Event keys (one action per event, besides `t`): `set = [...]`, `preset`,
//! `model_error`, `wind = [x, y, z]`, `feedforward`, `caption` (+ `for`), `camera`
//! (`"orbit"`, `"follow"`, `"chase"`, `"fixed"`), `zoom` (+ `over`, s), `pause` (playback seconds),
//! `speed` (playback speed, 0.05–10: below 1 slower, above 1 faster, + `for`, sim
//! seconds). Bad storyboards are refused like bad scenarios: file, line, column and key.
//!
//! A caption stays on screen for at least [`caption_min_s`] of playback (3 s plus 0.25 s
//! a word), whatever the speed: past its `for` it lingers, and the act's last picture
//! holds until it has been read. An act with `wait = true` waits at its end for the
//! viewer (the GUI's "next act", PgDn); a video plays on after its `hold`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Flight;
use super::change::{Change, Param, Value, apply_changes};
use super::event::{Action, CameraMode, Event, step_of};
use crate::scenario::{Scenario, ScenarioError};

/// Most acts in one storyboard.
pub const MAX_ACTS: usize = 64;
/// Most events in one act.
pub const MAX_EVENTS: usize = 1000;
/// Longest act, sim seconds.
pub const MAX_ACT_S: f64 = 600.0;

/// A storyboard file as written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoryboardFile {
    /// Shown at the start.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub title: String,
    /// Scenario: a built-in name or a path relative to the storyboard.
    pub scenario: String,
    /// Overrides applied to the scenario for every act.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
    /// The acts, played in order.
    pub act: Vec<ActFile>,
}

/// One `[[act]]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActFile {
    /// Shown in the corner while the act plays.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub title: String,
    /// A gain preset applied before the act's own overrides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Overrides of this act's flight.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
    /// Sim seconds shown (default: the whole flight).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// Playback seconds the last picture stays.
    #[serde(default = "default_hold")]
    pub hold: f64,
    /// Wait at the act's end for the viewer to ask for the next act (the GUI).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub wait: bool,
    /// Camera at the start of the act.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraMode>,
    /// Overrides of a ghost flight B flown beside the act's flight.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub compare_set: Vec<String>,
    /// Timed events.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub event: Vec<EventFile>,
}

fn default_hold() -> f64 {
    1.0
}

/// One `[[act.event]]`: `t` and exactly one action.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventFile {
    /// Sim time, s (rounded to the nearest controller step).
    pub t: f64,
    /// Live overrides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set: Option<Vec<String>>,
    /// A gain preset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Model error of the plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error: Option<f64>,
    /// Constant wind force, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind: Option<[f64; 3]>,
    /// Feed-forward on or off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedforward: Option<bool>,
    /// Caption text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caption: Option<String>,
    /// Caption or slow-motion span, sim seconds.
    #[serde(default, rename = "for", skip_serializing_if = "Option::is_none")]
    pub for_s: Option<f64>,
    /// Camera mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraMode>,
    /// Zoom factor (> 1: closer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zoom: Option<f64>,
    /// Zoom easing time, sim seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub over: Option<f64>,
    /// Pause, playback seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pause: Option<f64>,
    /// Playback speed over the next `for` sim seconds (below 1: slow motion).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// The old name of `speed`, refused with a message saying what to write.
    #[serde(default, skip_serializing)]
    pub slow_motion: Option<toml::Value>,
}

impl EventFile {
    /// The file form of an event at sim time `t_s`.
    fn from_action(t_s: f64, action: &Action) -> Self {
        let mut e = EventFile {
            t: t_s,
            ..Default::default()
        };
        match action {
            Action::Set(changes) => {
                e.set = Some(changes.iter().map(|c| c.to_string()).collect());
            }
            Action::Preset(p) => e.preset = Some(p.clone()),
            Action::Caption { text, duration_s } => {
                e.caption = Some(text.clone());
                e.for_s = Some(*duration_s);
            }
            Action::Camera(m) => e.camera = Some(*m),
            Action::Zoom { factor, over_s } => {
                e.zoom = Some(*factor);
                e.over = Some(*over_s);
            }
            Action::Pause { duration_s } => e.pause = Some(*duration_s),
            Action::Speed { duration_s, speed } => {
                e.speed = Some(*speed);
                e.for_s = Some(*duration_s);
            }
        }
        e
    }

    /// The action, or (the key at fault, what is wrong).
    fn action(&self) -> Result<Action, (&'static str, String)> {
        // The file's shorthand keys are typed changes of one parameter each.
        let one = |param, value| Action::Set(Change::new(param, value).into_iter().collect());
        let mut found: Vec<(&'static str, Action)> = Vec::new();
        if let Some(s) = &self.set {
            found.push(("set", Action::set_lines(s).map_err(|m| ("set", m))?));
        }
        if let Some(p) = &self.preset {
            found.push(("preset", Action::Preset(p.clone())));
        }
        if let Some(e) = self.model_error {
            found.push(("model_error", one(Param::ModelError, Value::Number(e))));
        }
        if let Some(w) = self.wind {
            found.push(("wind", one(Param::Wind, Value::Vector(w))));
        }
        if let Some(f) = self.feedforward {
            found.push(("feedforward", one(Param::Feedforward, Value::Flag(f))));
        }
        if let Some(text) = &self.caption {
            found.push((
                "caption",
                Action::Caption {
                    text: text.clone(),
                    duration_s: self.for_s.unwrap_or(4.0),
                },
            ));
        }
        if let Some(m) = self.camera {
            found.push(("camera", Action::Camera(m)));
        }
        if let Some(z) = self.zoom {
            if !(z.is_finite() && (0.1..=20.0).contains(&z)) {
                return Err(("zoom", format!("must lie in 0.1–20, got {z}")));
            }
            found.push((
                "zoom",
                Action::Zoom {
                    factor: z,
                    over_s: self.over.unwrap_or(1.0),
                },
            ));
        }
        if let Some(p) = self.pause {
            if !(p.is_finite() && p > 0.0 && p <= 60.0) {
                return Err(("pause", format!("must lie in (0, 60] seconds, got {p}")));
            }
            found.push(("pause", Action::Pause { duration_s: p }));
        }
        if let Some(old) = &self.slow_motion {
            return Err((
                "slow_motion",
                format!(
                    "is now `speed`, the playback speed (below 1 slower, above 1 faster): `slow_motion = {old}` played {old}× as fast; for slow motion write e.g. `speed = 0.5`"
                ),
            ));
        }
        if let Some(v) = self.speed {
            if !(v.is_finite() && (0.05..=10.0).contains(&v)) {
                return Err(("speed", format!("must lie in 0.05–10, got {v}")));
            }
            found.push((
                "speed",
                Action::Speed {
                    duration_s: self.for_s.unwrap_or(1.0),
                    speed: v,
                },
            ));
        }
        if let Some(f) = self.for_s
            && !(f.is_finite() && f > 0.0 && f <= MAX_ACT_S)
        {
            return Err((
                "for",
                format!("must lie in (0, {MAX_ACT_S}] seconds, got {f}"),
            ));
        }
        if let Some(o) = self.over
            && !(o.is_finite() && (0.0..=MAX_ACT_S).contains(&o))
        {
            return Err((
                "over",
                format!("must lie in [0, {MAX_ACT_S}] seconds, got {o}"),
            ));
        }
        if self.for_s.is_some() && self.caption.is_none() && self.speed.is_none() {
            return Err(("for", "applies to `caption` and `speed` only".into()));
        }
        if self.over.is_some() && self.zoom.is_none() {
            return Err(("over", "applies to `zoom` only".into()));
        }
        match found.len() {
            1 => Ok(found.pop().expect("one").1),
            0 => Err((
                "t",
                "an event needs one action: set, preset, model_error, wind, feedforward, caption, camera, zoom, pause or speed".into(),
            )),
            _ => Err((
                found[1].0,
                format!(
                    "one action per event (this one also has `{}`): split it into two events at the same t",
                    found[0].0
                ),
            )),
        }
    }
}

/// One act ready to play.
#[derive(Clone, Debug)]
pub struct Act {
    /// Shown in the corner.
    pub title: String,
    /// The flight: scenario plus events (display events included).
    pub flight: Flight,
    /// Sim seconds shown.
    pub duration_s: f64,
    /// Playback seconds the last picture stays.
    pub hold_s: f64,
    /// Wait at the end for the viewer (the GUI's "next act").
    pub wait: bool,
    /// Camera at the start.
    pub camera: CameraMode,
    /// The ghost flight B, if any.
    pub compare: Option<Scenario>,
    /// The ghost's label.
    pub compare_label: String,
}

/// A loaded, validated storyboard.
#[derive(Clone, Debug)]
pub struct Storyboard {
    /// Title.
    pub title: String,
    /// Where it came from.
    pub origin: String,
    /// The acts.
    pub acts: Vec<Act>,
}

/// Whether `path` names a storyboard (a TOML file with `[[act]]` tables) rather than a
/// scenario.
/// Only a regular file within [`crate::limits::STORYBOARD_BYTES`] is looked into (a FIFO
/// is never read here, so reading it is left to the one loader that takes it).
pub fn is_storyboard(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.is_file())
        && crate::util::read_input_to_string(path, crate::limits::STORYBOARD_BYTES.max)
            .ok()
            .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
            .is_some_and(|t| t.contains_key("act"))
}

impl Storyboard {
    /// Read, parse and validate a storyboard file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let origin = path.display().to_string();
        // Read once, within its limit (a FIFO or a device too).
        let text = crate::util::read_input_to_string(path, crate::limits::STORYBOARD_BYTES.max)
            .map_err(|m| {
                let m = m.strip_prefix(&format!("{origin}: ")).unwrap_or(&m);
                ScenarioError::plain(&origin, m)
            })?;
        Self::from_toml(&text, &origin, path.parent())
    }

    /// Parse and validate storyboard text; `dir` resolves a relative scenario path.
    pub fn from_toml(text: &str, origin: &str, dir: Option<&Path>) -> Result<Self, ScenarioError> {
        let file: StoryboardFile =
            toml::from_str(text).map_err(|e| ScenarioError::from_toml(origin, text, &e))?;
        let at =
            |key: &str, message: String| ScenarioError::invalid(origin, text, &[], key, message);
        if file.act.is_empty() {
            return Err(at("act", "needs at least one [[act]]".into()));
        }
        if file.act.len() > MAX_ACTS {
            return Err(at(
                "act",
                format!("{} acts: at most {MAX_ACTS}", file.act.len()),
            ));
        }
        let scenario_path: PathBuf = match dir {
            Some(d) if d.join(&file.scenario).is_file() => d.join(&file.scenario),
            _ => PathBuf::from(&file.scenario),
        };
        // Each act reads it again: a FIFO or a device is refused, not read without bound.
        crate::util::check_regular_input("scenario", &scenario_path)
            .map_err(|f| at("scenario", f.message))?;
        let mut acts = Vec::with_capacity(file.act.len());
        for (i, a) in file.act.iter().enumerate() {
            let key = |k: &str| format!("act.{i}.{k}");
            // The storyboard's lines, then the act's preset, then the act's lines.
            let mut sets = file.set.clone();
            sets.extend(
                crate::scenario::overrides_with_preset(a.preset.as_deref(), &[])
                    .map_err(|m| at(&key("preset"), m))?,
            );
            sets.extend(a.set.iter().cloned());
            let scenario = Scenario::load(&scenario_path, &sets).map_err(|e| {
                let k = if a.set.is_empty() {
                    "scenario".to_string()
                } else {
                    key("set")
                };
                at(&k, format!("{e}"))
            })?;
            let compare = if a.compare_set.is_empty() {
                None
            } else {
                let mut b = sets.clone();
                b.extend(a.compare_set.iter().cloned());
                Some(
                    Scenario::load(&scenario_path, &b)
                        .map_err(|e| at(&key("compare_set"), format!("{e}")))?,
                )
            };
            let period = 1.0 / scenario.sim.controller_rate_hz;
            if a.event.len() > MAX_EVENTS {
                return Err(at(
                    &key("event"),
                    format!("{} events: at most {MAX_EVENTS} per act", a.event.len()),
                ));
            }
            let duration_s = match a.duration {
                Some(d) if !(d.is_finite() && d > 0.0 && d <= MAX_ACT_S) => {
                    return Err(at(
                        &key("duration"),
                        format!("must lie in (0, {MAX_ACT_S}] seconds, got {d}"),
                    ));
                }
                Some(d) => d,
                None => {
                    let sim = crate::sim::Simulation::new(&scenario)
                        .map_err(|e| at("scenario", format!("{e}")))?;
                    sim.duration_hint().min(MAX_ACT_S)
                }
            };
            // Every step of an act is recorded (scrubbing, the video, the ghost's plots):
            // the limit of `squat run --csv`, checked before anything is flown.
            for s in std::iter::once(&scenario).chain(compare.as_ref()) {
                let steps = duration_s * s.sim.controller_rate_hz;
                crate::limits::RECORDED_STEPS
                    .check("", crate::limits::number(duration_s), steps)
                    .map_err(|e| {
                        let k = match (a.duration, a.set.is_empty()) {
                            (Some(_), _) => key("duration"),
                            (None, true) => "scenario".to_string(),
                            (None, false) => key("set"),
                        };
                        at(
                            &k,
                            format!(
                                "{duration_s} s at {} Hz asks for {steps:.0} {}, over the limit of {} (README: Limits)",
                                s.sim.controller_rate_hz, e.limit.name, e.limit.max
                            ),
                        )
                    })?;
            }
            if !(a.hold.is_finite() && (0.0..=60.0).contains(&a.hold)) {
                return Err(at(
                    &key("hold"),
                    format!("must lie in [0, 60] seconds, got {}", a.hold),
                ));
            }
            let mut live = scenario.clone();
            let mut events = Vec::with_capacity(a.event.len());
            for (j, e) in a.event.iter().enumerate() {
                let ekey = |k: &str| format!("act.{i}.event.{j}.{k}");
                if !(e.t.is_finite() && e.t >= 0.0 && e.t <= duration_s) {
                    return Err(at(
                        &ekey("t"),
                        format!(
                            "must lie in [0, {duration_s}] s (the act's duration), got {}",
                            e.t
                        ),
                    ));
                }
                let action = e.action().map_err(|(k, m)| at(&ekey(k), m))?;
                let changes = action.changes().map_err(|m| at(&ekey("preset"), m))?;
                apply_changes(&mut live, &changes).map_err(|m| {
                    let k = if e.preset.is_some() {
                        "preset"
                    } else if e.set.is_some() {
                        "set"
                    } else if e.model_error.is_some() {
                        "model_error"
                    } else if e.wind.is_some() {
                        "wind"
                    } else {
                        "feedforward"
                    };
                    at(&ekey(k), m)
                })?;
                events.push(Event {
                    step: step_of(e.t, period),
                    action,
                });
            }
            acts.push(Act {
                title: a.title.clone(),
                flight: Flight::new(scenario).with_events(events),
                duration_s,
                hold_s: a.hold,
                wait: a.wait,
                camera: a.camera.unwrap_or(CameraMode::Fixed),
                compare,
                compare_label: a.compare_set.join(" "),
            });
        }
        Ok(Self {
            title: file.title,
            origin: origin.to_string(),
            acts,
        })
    }
}

/// A storyboard of one act from a recorded flight ("save session"): the scenario's file
/// (or built-in name) and every event, as TOML.
pub fn session_toml(
    scenario_ref: &str,
    flight: &Flight,
    title: &str,
    duration_s: f64,
) -> Result<String, String> {
    let period = flight.period_s();
    let file = StoryboardFile {
        title: title.to_string(),
        scenario: scenario_ref.to_string(),
        set: Vec::new(),
        act: vec![ActFile {
            title: title.to_string(),
            duration: Some(duration_s),
            hold: default_hold(),
            event: flight
                .events
                .iter()
                .map(|e| EventFile::from_action(e.step as f64 * period, &e.action))
                .collect(),
            ..Default::default()
        }],
    };
    toml::to_string(&file).map_err(|e| e.to_string())
}

/// Playback seconds a caption of `text` stays on screen at least: 3 s, plus 0.25 s a word.
pub fn caption_min_s(text: &str) -> f64 {
    3.0 + 0.25 * text.split_whitespace().count() as f64
}

/// Playback of one act: maps playback time to sim time through the act's pauses and
/// speed changes, and says which captions show (each for at least [`caption_min_s`] of
/// playback) and where the camera is.
#[derive(Clone, Debug)]
pub struct Director {
    events: Vec<(f64, Action)>,
    /// Target sim time, s.
    t_s: f64,
    pause_left_s: f64,
    paused: Vec<bool>,
    end_s: f64,
    initial_camera: CameraMode,
    /// Playback time since the act started, s.
    clock_s: f64,
    /// Per event: the playback time its caption first showed.
    shown_at: Vec<Option<f64>>,
}

impl Director {
    /// A director for `act`, at sim time 0.
    pub fn new(act: &Act) -> Self {
        let period = act.flight.period_s();
        let events: Vec<(f64, Action)> = act
            .flight
            .events
            .iter()
            .map(|e| (e.step as f64 * period, e.action.clone()))
            .collect();
        let mut d = Self {
            paused: vec![false; events.len()],
            shown_at: vec![None; events.len()],
            events,
            t_s: 0.0,
            pause_left_s: 0.0,
            end_s: act.duration_s,
            initial_camera: act.camera,
            clock_s: 0.0,
        };
        d.mark_shown();
        d
    }

    /// Note the playback time at which each caption visible by sim time first shows.
    fn mark_shown(&mut self) {
        let t_s = self.t_s;
        for (k, (t0, a)) in self.events.iter().enumerate() {
            if let Action::Caption { duration_s, .. } = a
                && self.shown_at[k].is_none()
                && *t0 <= t_s + 1e-12
                && t_s < t0 + duration_s
            {
                self.shown_at[k] = Some(self.clock_s);
            }
        }
    }

    /// Playback seconds until every caption shown so far has been on screen for its
    /// [`caption_min_s`] (0 when none is owed). An act's last picture holds at least
    /// this long.
    pub fn caption_time_left_s(&self) -> f64 {
        self.events
            .iter()
            .zip(&self.shown_at)
            .filter_map(|((_, a), at)| match (a, at) {
                (Action::Caption { text, .. }, Some(at)) => {
                    Some(caption_min_s(text) - (self.clock_s - at))
                }
                _ => None,
            })
            .fold(0.0, f64::max)
    }

    /// Let `dt_s` of playback pass without moving sim time (the act's last picture
    /// holding): captions owed time go on showing.
    pub fn hold(&mut self, dt_s: f64) {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.clock_s += dt_s;
        }
    }

    /// Captions showing now: those whose `for` spans the sim time (before the act's
    /// end), and those shown for less than their [`caption_min_s`] of playback.
    pub fn captions(&self) -> Vec<&str> {
        self.events
            .iter()
            .zip(&self.shown_at)
            .filter_map(|((t0, a), at)| match a {
                Action::Caption { text, duration_s } => {
                    // At the act's end a caption shows only while it is owed time.
                    let by_sim =
                        *t0 <= self.t_s + 1e-12 && self.t_s < t0 + duration_s && !self.at_end();
                    let owed = at.is_some_and(|at| self.clock_s - at < caption_min_s(text));
                    (by_sim || owed).then_some(text.as_str())
                }
                _ => None,
            })
            .collect()
    }

    /// Sim time the playback has reached, s.
    pub fn time(&self) -> f64 {
        self.t_s
    }

    /// Whether the act's sim time is used up.
    pub fn at_end(&self) -> bool {
        self.t_s >= self.end_s - 1e-9 && self.pause_left_s <= 0.0
    }

    /// Playback speed at sim time `t_s` (slow-motion spans; 1 elsewhere).
    pub fn rate_at(&self, t_s: f64) -> f64 {
        self.events
            .iter()
            .rev()
            .find_map(|(t0, a)| match a {
                Action::Speed { duration_s, speed }
                    if *t0 <= t_s + 1e-12 && t_s < t0 + duration_s =>
                {
                    Some(*speed)
                }
                _ => None,
            })
            .unwrap_or(1.0)
    }

    /// Advance by `dt_s` of playback time; returns the sim time to show.
    pub fn advance(&mut self, dt_s: f64) -> f64 {
        self.hold(dt_s);
        let t = self.advance_sim(dt_s);
        self.mark_shown();
        t
    }

    fn advance_sim(&mut self, dt_s: f64) -> f64 {
        // A pause lasts its duration of playback exactly: the frame in which it ends plays
        // the rest of its step, and a remainder below a nanosecond (what summing frame steps
        // leaves of 0.5 s) ends it rather than holding one frame more.
        let mut dt_s = dt_s;
        if self.pause_left_s > 0.0 {
            if dt_s < self.pause_left_s - 1e-9 {
                self.pause_left_s -= dt_s;
                return self.t_s;
            }
            dt_s = (dt_s - self.pause_left_s).max(0.0);
            self.pause_left_s = 0.0;
            if dt_s < 1e-9 {
                return self.t_s;
            }
        }
        let mut next = (self.t_s + dt_s * self.rate_at(self.t_s)).min(self.end_s);
        for (k, (t0, a)) in self.events.iter().enumerate() {
            if let Action::Pause { duration_s } = a
                && !self.paused[k]
                && *t0 <= next + 1e-12
            {
                self.paused[k] = true;
                next = t0.max(self.t_s);
                self.pause_left_s = *duration_s;
                break;
            }
        }
        self.t_s = next;
        self.t_s
    }

    /// Captions whose `for` spans sim time `t_s` (a scrubbed instant, without playback).
    pub fn captions_at(&self, t_s: f64) -> Vec<&str> {
        self.events
            .iter()
            .filter_map(|(t0, a)| match a {
                Action::Caption { text, duration_s }
                    if *t0 <= t_s + 1e-12 && t_s < t0 + duration_s =>
                {
                    Some(text.as_str())
                }
                _ => None,
            })
            .collect()
    }

    /// Camera mode and zoom factor at sim time `t_s` (zooms ease in with a smoothstep).
    pub fn camera_at(&self, t_s: f64) -> (CameraMode, f64) {
        let mut mode = self.initial_camera;
        let mut zoom = 1.0;
        for (t0, a) in &self.events {
            if *t0 > t_s + 1e-12 {
                break;
            }
            match a {
                Action::Camera(m) => mode = *m,
                Action::Zoom { factor, over_s } => {
                    let x = if *over_s > 0.0 {
                        ((t_s - t0) / over_s).clamp(0.0, 1.0)
                    } else {
                        1.0
                    };
                    let s = x * x * (3.0 - 2.0 * x);
                    zoom *= (factor / zoom).powf(s);
                }
                _ => {}
            }
        }
        (mode, zoom)
    }
}

#[cfg(test)]
mod tests;

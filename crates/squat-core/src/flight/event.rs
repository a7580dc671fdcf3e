//! Timed events of a flight: what changes, and when.
//!
//! An event is applied at the start of one controller step (before the step runs), so a
//! flight is a pure function of its scenario and its events. Events that change the flight
//! are typed [`Change`]s of the live parameters ([`Param`]); the others (captions, camera
//! moves, pauses, slow motion) only change how the flight is shown.

use serde::{Deserialize, Serialize};

use super::change::Change;
#[cfg(doc)]
use super::change::Param;
use crate::scenario::preset;

/// How the camera moves from an event on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraMode {
    /// The default framing of the whole world, fixed.
    #[default]
    Fixed,
    /// Closer, the vehicle at the centre, seen from behind its recent motion.
    Follow,
    /// The default framing, circling slowly around the world's centre.
    Orbit,
    /// Frames the vehicle, its planned horizon and the stretch ahead, from behind and
    /// above its recent motion: follows the flight smoothly, without cuts (`squat render`'s
    /// default for planner scenarios).
    Chase,
}

/// What an event does.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Change live parameters (`controller.kp=50`, `sim.wind=[1, 0, 0]`), in order.
    Set(Vec<Change>),
    /// Apply a named gain preset (`squat presets`).
    Preset(String),
    /// Show a caption over the view for `duration_s` seconds of sim time.
    Caption {
        /// The text.
        text: String,
        /// How long it stays, s of sim time.
        duration_s: f64,
    },
    /// Switch the camera mode.
    Camera(CameraMode),
    /// Zoom the camera by `factor` (> 1: closer), eased over `over_s` seconds of sim time.
    Zoom {
        /// Distance divisor relative to the mode's framing.
        factor: f64,
        /// Easing time, s.
        over_s: f64,
    },
    /// Hold the picture for `duration_s` seconds of playback time (the flight waits).
    Pause {
        /// Playback seconds.
        duration_s: f64,
    },
    /// Play the next `duration_s` seconds of sim time at `speed` × real time (below 1:
    /// slow motion).
    Speed {
        /// Span of sim time, s.
        duration_s: f64,
        /// Playback speed, 0 < speed ≤ 1.
        speed: f64,
    },
}

impl Action {
    /// Whether the action changes the simulated flight (and not only how it is shown).
    pub fn changes_flight(&self) -> bool {
        matches!(self, Action::Set(_) | Action::Preset(_))
    }

    /// Change live parameters given as `KEY=VALUE` lines (storyboards, tests): the first
    /// line that is not a live parameter with a value of its type is the error.
    pub fn set_lines<S: AsRef<str>>(lines: impl IntoIterator<Item = S>) -> Result<Action, String> {
        Change::parse_all(lines).map(Action::Set)
    }

    /// The changes the action applies to the live scenario (empty for display actions).
    /// An unknown preset is an error.
    pub fn changes(&self) -> Result<Vec<Change>, String> {
        match self {
            Action::Set(changes) => Ok(changes.clone()),
            Action::Preset(name) => preset(name)
                .ok_or_else(|| format!("no preset named `{name}` (see `squat presets`)"))
                .and_then(|p| Change::parse_all(p.sets)),
            _ => Ok(Vec::new()),
        }
    }

    /// A few words saying what the action does (timeline tooltips, captions of sessions).
    pub fn describe(&self) -> String {
        match self {
            Action::Set(changes) => changes
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            Action::Preset(name) => format!("preset {name}"),
            Action::Caption { text, .. } => format!("caption: {text}"),
            Action::Camera(m) => format!("camera {m:?}").to_lowercase(),
            Action::Zoom { factor, .. } => format!("zoom ×{factor}"),
            Action::Pause { duration_s } => format!("pause {duration_s} s"),
            Action::Speed { duration_s, speed } => {
                format!("speed {speed}× for {duration_s} s")
            }
        }
    }
}

/// One event at an exact controller step.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Controller step before which the event applies (sim time = step × period).
    pub step: u64,
    /// What it does.
    pub action: Action,
}

/// Controller step of sim time `t_s` for a controller period `period_s` (nearest step).
pub fn step_of(t_s: f64, period_s: f64) -> u64 {
    (t_s / period_s).round().max(0.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_changes_and_steps_round() {
        let c = Action::Preset("gentle".into()).changes().unwrap();
        assert!(!c.is_empty());
        assert!(Action::Preset("nope".into()).changes().is_err());
        assert!(
            Action::Camera(CameraMode::Follow)
                .changes()
                .unwrap()
                .is_empty()
        );
        let set = Action::set_lines(["controller.kp=50", "sim.wind=[1, 0, 0]"]).unwrap();
        assert_eq!(
            set.describe(),
            "controller.kp=50.0, sim.wind=[1.0, 0.0, 0.0]"
        );
        assert!(Action::set_lines(["mission.goal=[1, 1, 1]"]).is_err());
        assert_eq!(step_of(1.2345, 0.001), 1235);
    }
}

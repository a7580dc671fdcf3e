//! A storyboard played in the window: the act flying, the values its own events have set,
//! the hold of its last picture, and its [`Director`] (pauses, slow motion, camera), as in
//! `squat render STORYBOARD`.

use super::live::LiveFlight;
use squat_core::flight::CameraMode;
use squat_core::flight::storyboard::{Act, Director, Storyboard};
use squat_core::scenario::Scenario;

/// The storyboard being played, if any.
#[derive(Clone, Debug, Default)]
pub struct Story {
    /// A storyboard being played, and the act flying.
    pub board: Option<(Storyboard, usize)>,
    /// The act's flight-changing events already shown in the panel.
    events_shown: usize,
    /// Playback seconds the current act has held its last picture (its `hold`), s.
    hold_s: f64,
    /// Playback of the act flying (its pauses, slow motion and camera), as in
    /// `squat render STORYBOARD`; `None` outside a storyboard or once its flight restarts.
    pub director: Option<Director>,
    /// The storyboard drives the camera (until the user drags or zooms the view).
    pub camera: bool,
}

impl Story {
    /// The index of the act flying, while a storyboard plays.
    pub fn act(&self) -> Option<usize> {
        self.board.as_ref().map(|(_, i)| *i)
    }

    /// Let `act` direct the flight and the camera (its [`Director`]).
    pub fn direct(&mut self, act: &Act) {
        self.director = Some(Director::new(act));
        self.camera = true;
    }

    /// Make act `i` the one flying, with nothing shown or held yet.
    pub fn enter_act(&mut self, i: usize) {
        if let Some(story) = &mut self.board {
            story.1 = i;
        }
        self.events_shown = 0;
        self.hold_s = 0.0;
    }

    /// The act's values at step `now` when its flight-changing events up to `now` differ
    /// from those last shown (they are then marked shown); `None` otherwise.
    pub fn new_values(&mut self, now: u64) -> Option<Scenario> {
        let (sb, i) = self.board.as_ref()?;
        let act = &sb.acts[*i].flight;
        let passed = act
            .events
            .iter()
            .filter(|e| e.action.changes_flight() && e.step <= now)
            .count();
        if passed == self.events_shown {
            return None;
        }
        self.events_shown = passed;
        Some(act.scenario_at(now))
    }

    /// Add `playback_s` seconds to the hold of the act's last picture (captions owed
    /// reading time go on showing).
    pub fn hold(&mut self, playback_s: f64) {
        self.hold_s += playback_s;
        if let Some(d) = &mut self.director {
            d.hold(playback_s);
        }
    }

    /// Whether the act's last picture has been held for the act's `hold` and every
    /// caption for its reading time ([`Director::caption_time_left_s`]).
    pub fn hold_done(&self) -> bool {
        let Some((sb, i)) = &self.board else {
            return false;
        };
        let captions_left = self
            .director
            .as_ref()
            .map_or(0.0, Director::caption_time_left_s);
        self.hold_s >= sb.acts[*i].hold_s.max(captions_left) - 1e-9
    }

    /// Whether the act holding waits for the viewer ("next act", PgDn) instead of
    /// going on by itself (the act's `wait`).
    pub fn waits(&self) -> bool {
        self.board
            .as_ref()
            .is_some_and(|(sb, i)| sb.acts.get(*i).is_some_and(|a| a.wait))
    }

    /// The acts' titles (numbered where untitled) and the index of the one flying.
    pub fn act_titles(&self) -> Option<(Vec<String>, usize)> {
        let (sb, i) = self.board.as_ref()?;
        let titles = sb
            .acts
            .iter()
            .enumerate()
            .map(|(k, a)| {
                if a.title.is_empty() {
                    format!("act {}", k + 1)
                } else {
                    a.title.clone()
                }
            })
            .collect();
        Some((titles, *i))
    }

    /// Whether the act playing has flown its duration (or `sim`'s flight ended) and
    /// another act follows: its last picture then holds for the act's `hold` before the
    /// next act starts. The last act never holds: its flight flies on.
    pub fn holding(&self, sim: &LiveFlight) -> bool {
        let Some((sb, i)) = &self.board else {
            return false;
        };
        *i + 1 < sb.acts.len() && (sim.time() >= sb.acts[*i].duration_s - 1e-9 || sim.is_finished())
    }

    /// The camera mode and zoom the storyboard asks for at sim time `t_s`, while it
    /// drives the camera.
    pub fn camera_at(&self, t_s: f64) -> Option<(CameraMode, f64)> {
        if !self.camera {
            return None;
        }
        Some(self.director.as_ref()?.camera_at(t_s))
    }

    /// The captions of the act playing: the director's while it plays the act (each
    /// caption shown for its reading time), else those whose `for` spans sim time `t_s`
    /// (a scrubbed instant, a flight flown on).
    pub fn captions_at(&self, t_s: f64) -> Vec<String> {
        let Some((sb, i)) = &self.board else {
            return Vec::new();
        };
        let Some(act) = sb.acts.get(*i) else {
            return Vec::new();
        };
        let own = |d: &Director| d.captions().into_iter().map(str::to_string).collect();
        match &self.director {
            Some(d) => own(d),
            None => Director::new(act)
                .captions_at(t_s)
                .into_iter()
                .map(str::to_string)
                .collect(),
        }
    }
}

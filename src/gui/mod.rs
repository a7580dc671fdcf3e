//! The interactive GUI: a thin eframe host over the shared scene renderer and the one
//! [`squat_core::sim::Simulation`].
//!
//! - [`state`]: the plain application state ([`AppState`], holding each concern's part)
//!   and every action the panel offers;
//! - [`files`]: the scenario picker's catalog and the typed paths, saving a scenario or a
//!   session;
//! - [`playback`]: the flight on its worker, play and pause, time scale, and the replay of
//!   its recording;
//! - [`ab_runs`]: the run history, the reference run A and the A/B table;
//! - [`story`]: a storyboard being played (its acts, holds and director);
//! - [`story_panel`]: the act list with previous / restart / next act;
//! - [`view`]: the 3-D view's camera and drawing options;
//! - [`sweep_panel`]: the gain sweep map flown in the background;
//! - [`panel`]: the egui code (controls, plots, HUD, camera input, shortcuts) as ordinary
//!   functions over that state, testable on a plain `egui::Context`;
//! - [`plots`]: the seeds' four plots and the MPC solve times over a rolling window;
//! - [`loops_panel`]: the live loop analysis (poles, verdict, step response);
//! - [`sliders`]: logarithmic gain sliders with a "0" end stop;
//! - [`viewport`]: the egui_wgpu paint callback that draws the frame's scene (built by
//!   [`squat_render::SceneBuilder`]) offscreen with
//!   [`squat_render::SceneRenderer`] and blits it into the window;
//! - [`app`]: the eframe glue, [`run`] and screenshot mode;
//! - [`worker`]: a flight on its own thread, fed changes as timed events.
//!
//! The simulation advances in-process at its own fixed step, decoupled from the frame rate
//! ([`state::AppState::advance`]). Files depend one way: `state` holds the parts defined
//! by `files`, `playback`, `ab_runs`, `story`, `view`, `sweep_panel` and `plots`, none of
//! which imports it; the panel-drawing functions of `ab_runs` and `sweep_panel` take the
//! parts they draw.

pub mod ab_runs;
pub mod app;
pub mod files;
pub mod live;
pub mod loops_panel;
pub mod loops_plots;
pub mod panel;
pub mod playback;
pub mod plots;
pub mod profile;
pub mod sliders;
pub mod state;
pub mod story;
pub mod story_panel;
pub mod sweep_panel;
pub mod timeline;
pub mod view;
pub mod viewport;
pub mod worker;

pub use app::{GuiOptions, run};
pub use state::AppState;

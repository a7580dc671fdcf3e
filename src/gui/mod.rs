//! The interactive GUI: a thin eframe host over the shared scene renderer and the one
//! [`squat_core::sim::Simulation`].
//!
//! - [`state`]: the plain application state and every action the panel offers;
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
//! ([`state::AppState::advance`]).

pub mod app;
pub mod compare;
pub mod live;
pub mod loops_panel;
pub mod panel;
pub mod plots;
pub mod profile;
pub mod sliders;
pub mod state;
pub mod sweep_panel;
pub mod timeline;
pub mod viewport;
pub mod worker;

pub use app::{GuiOptions, run};
pub use state::AppState;

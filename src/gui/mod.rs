//! The interactive GUI: a thin eframe host over the shared scene renderer and the one
//! [`crate::sim::Simulation`].
//!
//! - [`state`]: the plain application state and every action the panel offers;
//! - [`panel`]: the egui code (controls, plots, HUD, camera input, shortcuts) as ordinary
//!   functions over that state, testable on a plain `egui::Context`;
//! - [`plots`]: the seeds' four plots and the MPC solve times over a rolling window;
//! - [`viewport`]: the egui_wgpu paint callback that draws the frame's scene (built by
//!   [`crate::render::SceneBuilder`]) offscreen with
//!   [`crate::render::SceneRenderer`] and blits it into the window;
//! - [`app`]: the eframe glue, [`run`] and screenshot mode.
//!
//! The simulation advances in-process at its own fixed step, decoupled from the frame rate
//! ([`state::AppState::advance`]).

pub mod app;
pub mod panel;
pub mod plots;
pub mod state;
pub mod sweep_panel;
pub mod viewport;

pub use app::{GuiOptions, run};
pub use state::AppState;

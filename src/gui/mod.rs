//! The interactive GUI: a thin eframe host over the shared scene renderer and the one
//! [`crate::sim::Simulation`].
//!
//! - [`state`]: the plain application state and every action the panel offers;
//! - [`panel`]: the egui code (controls, plots, HUD, camera input, shortcuts) as ordinary
//!   functions over that state, testable on a plain `egui::Context`;
//! - [`scene`]: the frame's [`crate::render::Scene`] from the flight and the view options;
//! - [`viewport`]: the egui_wgpu paint callback that draws the scene offscreen with
//!   [`crate::render::SceneRenderer`] and blits it into the window;
//! - [`app`]: the eframe glue, [`run`] and screenshot mode.
//!
//! The simulation advances in-process at its own fixed step, decoupled from the frame rate
//! ([`state::AppState::advance`]).

pub mod app;
pub mod panel;
pub mod scene;
pub mod state;
pub mod viewport;

pub use app::{GuiOptions, run};
pub use state::AppState;

//! SQuAT: Smooth QUadrotor Agile Trajectory planning.
//!
//! Layers, lowest first (imports only point down):
//! - [`dynamics`], [`trajectory`], [`world`]: physics, reference polynomials, geometry;
//! - [`control`]: tracking controllers (pure functions of state, reference and gains);
//! - [`planning`]: receding-horizon MPC over the world;
//! - [`scenario`]: TOML scenarios, validation and `--set` overrides;
//! - [`sim`]: the closed-loop simulation and its telemetry;
//! - [`analysis`]: the linearised closed loop, its poles and a stability verdict;
//! - [`render`], [`export`], [`gui`]: the scene renderer and its two hosts;
//! - [`study`]: sweeps, Monte Carlo, tuning and figures over many flights.
//!
//! Nothing below `render` imports wgpu, winit or egui.

pub mod analysis;
pub mod control;
pub mod dynamics;
pub mod export;
pub mod flight;
pub mod gui;
pub mod limits;
pub mod planning;
pub mod render;
pub mod scenario;
pub mod sim;
pub mod study;
pub mod trajectory;
pub mod util;
pub mod world;

//! The scene renderer shared by the GUI and the headless exporter.
//!
//! - [`Scene`]: plain data for one frame (world, obstacles, vehicle, lines, markers),
//!   built from a simulation by [`SceneBuilder`];
//! - [`Camera`]: an orbit camera;
//! - [`SceneRenderer`]: draws a scene into any wgpu colour target (window or texture);
//! - [`OffscreenRenderer`]: a headless host that returns `image::RgbaImage`s;
//! - [`overlay`]: egui plots and HUD, reusable in the GUI and paintable offscreen;
//! - [`export`]: `squat render`, the headless exporter (stills, GIF, MP4, frame folders).
//!
//! Nothing here knows about windows; nothing in `squat-core` knows about wgpu.

mod camera;
pub mod captions;
pub mod export;
mod mesh;
mod offscreen;
pub mod overlay;
mod renderer;
mod scene;
mod scene_from_sim;

pub use camera::{Camera, camera_for};
pub use offscreen::{FrameTimings, OFFSCREEN_FORMAT, OffscreenRenderer, RenderError};
pub use renderer::{KEY_LIGHT_DIR, SceneRenderer, key_light_direction};
pub use scene::{
    AUTO_VEHICLE_PX, DronePose, Marker, Polyline, Rgba, Scene, SceneObstacle, SensingSphere, Theme,
    ThemeColors, VehicleScale, palette,
};
pub use scene_from_sim::{
    SceneBuilder, SceneOptions, TRAIL_ERROR_SCALE_M, TrailColoring, add_ghost, estimate_pose,
    hud_from_frame, hud_from_sim, reference_path, trail, trail_speed_scale,
};

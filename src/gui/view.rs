//! The 3-D view's camera and drawing options: where it looks from, what it draws and at
//! what resolution, and the backdrops of the panels over it.

use super::profile::FrameStats;
use super::viewport::Backdrops;
use squat_core::scenario::Scenario;
use squat_render::{Camera, TrailColoring, VehicleScale};

/// The automatic 3-D render scale goes no lower: the 3-D view is a small part of a frame's
/// cost on a software rasteriser, and below this it looks blocky.
const MIN_AUTO_RENDER_SCALE: f32 = 0.7;

/// A camera looking down at the centre of `s`'s world from the −y side, far enough that the
/// whole box fits a view of aspect `aspect` (width / height) both ways.
pub fn home_camera(s: &Scenario, aspect: f64) -> Camera {
    let w = s.world();
    let mut c = Camera::framing(&w.bounds_min, &w.bounds_max);
    // From the −y side, a little to −x, fairly high: tall obstacles hide less of the path.
    c.yaw = -1.9;
    c.pitch = 1.0;
    let aspect = if aspect.is_finite() && aspect > 0.05 {
        aspect
    } else {
        1.0
    };
    let radius = ((w.bounds_max - w.bounds_min) * 0.5).norm().max(0.5);
    let half_fov_x = (aspect * (c.fov_y * 0.5).tan()).atan();
    c.distance = c.distance.max(radius / half_fov_x.sin() * 0.95);
    c
}

/// The choices of [`View::estimate_exaggeration`]: a Crazyflie's estimate is off by
/// millimetres and tenths of a degree, invisible at true scale.
pub const ESTIMATE_EXAGGERATIONS: [f64; 3] = [1.0, 10.0, 100.0];

/// The 3-D view's camera and options.
#[derive(Clone, Debug)]
pub struct View {
    /// The 3-D view's camera.
    pub camera: Camera,
    /// Keep the camera's target on the drone.
    pub follow: bool,
    /// Width / height of the 3-D view, updated by the panel every frame.
    pub view_aspect: f64,
    /// Set when the camera should frame the whole world again at the next frame (after
    /// the layout has given the view its aspect).
    pub reframe: bool,
    /// Trail colouring.
    pub trail: TrailColoring,
    /// Draw obstacles translucent.
    pub see_through: bool,
    /// The window's and the 3-D view's colours.
    pub theme: squat_render::Theme,
    /// Resolution of the 3-D view relative to the window's pixels, in (0.25, 1].
    pub render_scale: f32,
    /// Lower the render scale by itself when frames are slow.
    pub auto_render_scale: bool,
    /// Display scale of the vehicle model.
    pub vehicle_scale: VehicleScale,
    /// Draw the collision sphere.
    pub show_collision_sphere: bool,
    /// Draw the estimated pose beside the true one (flights with sensors).
    pub show_estimate: bool,
    /// How many times its true distance from the true pose the estimate is drawn
    /// ([`ESTIMATE_EXAGGERATIONS`]).
    pub estimate_exaggeration: f64,
    /// Backgrounds of the panels over the 3-D view, painted by its blit (see
    /// [`Backdrops`]); refilled every frame.
    pub backdrops: Backdrops,
}

impl View {
    /// The view of a window of aspect 16:9 framing `scenario`'s world (reframed again
    /// once the layout has given the view its aspect).
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            camera: home_camera(scenario, 16.0 / 9.0),
            follow: false,
            view_aspect: 16.0 / 9.0,
            reframe: true,
            trail: TrailColoring::Speed,
            see_through: false,
            render_scale: 1.0,
            auto_render_scale: true,
            vehicle_scale: VehicleScale::Auto,
            show_collision_sphere: false,
            show_estimate: true,
            estimate_exaggeration: 10.0,
            backdrops: Default::default(),
            theme: squat_render::Theme::Light,
        }
    }

    /// Frame the whole world of `s` again and stop following.
    pub fn reset(&mut self, s: &Scenario) {
        self.camera = home_camera(s, self.view_aspect);
        self.follow = false;
        self.reframe = false;
    }

    /// Let the frame time (`frames`) steer the 3-D render scale (when automatic): down by
    /// steps when frames are slower than `target_ms`, back up when well under it.
    pub fn adapt_render_scale(&mut self, frames: &FrameStats, target_ms: f64) {
        if !self.auto_render_scale || frames.frames < 10 || !frames.frames.is_multiple_of(15) {
            return;
        }
        let ms = frames.frame_ms;
        if ms > target_ms * 1.1 {
            self.render_scale = (self.render_scale - 0.1).max(MIN_AUTO_RENDER_SCALE);
        } else if ms < target_ms * 0.6 {
            self.render_scale = (self.render_scale + 0.1).min(1.0);
        }
    }
}

/// egui's theme for `theme`, so that the panels, plots and text match the 3-D view (egui
/// keeps a style per theme: the software-rasteriser tweaks apply to both).
pub fn egui_theme(theme: squat_render::Theme) -> egui::Theme {
    match theme {
        squat_render::Theme::Light => egui::Theme::Light,
        squat_render::Theme::Dark => egui::Theme::Dark,
    }
}

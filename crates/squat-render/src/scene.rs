//! The plain-data description of one frame: what to draw, in world coordinates (f64).
//!
//! A [`Scene`] is rebuilt by its host every frame (see [`super::scene_from_sim`]); the
//! renderer converts to `f32` only when it uploads. Colours are sRGB RGBA in `[0, 1]`.

use nalgebra::{UnitQuaternion, Vector3};

use squat_core::world::Obstacle;

/// An sRGB colour with alpha, components in `[0, 1]`.
pub type Rgba = [f32; 4];

/// One obstacle to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObstacle {
    /// The obstacle's geometry.
    pub obstacle: Obstacle,
    /// Whether the planner has sensed it; unknown obstacles are drawn faded.
    pub known: bool,
}

/// The vehicle's pose and what is needed for its thrust arrow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DronePose {
    /// Position of the centre of mass, world frame, m.
    pub p: Vector3<f64>,
    /// Attitude (body to world).
    pub q: UnitQuaternion<f64>,
    /// Arm length (centre to rotor), m; scales the model.
    pub arm_length_m: f64,
    /// Applied collective thrust, N.
    pub thrust_n: f64,
    /// Vehicle mass, kg.
    pub mass_kg: f64,
    /// Gravity magnitude, m/s²: the thrust arrow is one arm long per `m g` of thrust.
    pub gravity_mps2: f64,
    /// Radius of the collision sphere, m (drawn at true size when asked).
    pub collision_radius_m: f64,
}

/// How large the vehicle model is drawn: a display scale only, the physics and the
/// collision sphere keep their true size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum VehicleScale {
    /// True size (never below a few pixels).
    #[default]
    True,
    /// Twice the true size.
    Double,
    /// Four times the true size.
    Quadruple,
    /// At least [`AUTO_VEHICLE_PX`] pixels across on screen, true size when larger.
    Auto,
}

/// What [`VehicleScale::Auto`] keeps the vehicle at least as wide as, pixels.
pub const AUTO_VEHICLE_PX: f64 = 40.0;

impl VehicleScale {
    /// Every choice, in menu order, with its label.
    pub const ALL: [(VehicleScale, &'static str); 4] = [
        (VehicleScale::True, "1× (true size)"),
        (VehicleScale::Double, "2×"),
        (VehicleScale::Quadruple, "4×"),
        (VehicleScale::Auto, "auto (≥ 40 px)"),
    ];

    /// Arm length to draw, m, for a true arm of `arm_m` shown at `px_per_m` pixels per
    /// metre; `min_px` is the floor every scale keeps (a few pixels).
    pub fn drawn_arm(self, arm_m: f64, px_per_m: f64, min_px: f64) -> f64 {
        let arm = arm_m.max(1e-3);
        let ppm = px_per_m.max(1e-9);
        let scaled = match self {
            VehicleScale::True => arm,
            VehicleScale::Double => 2.0 * arm,
            VehicleScale::Quadruple => 4.0 * arm,
            // Across the rotors the model is about 2.6 arms wide.
            VehicleScale::Auto => arm.max(AUTO_VEHICLE_PX / 2.6 / ppm),
        };
        scaled.max(min_px / ppm)
    }
}

/// A polyline drawn as a ribbon of constant screen-space width.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    /// Vertices, world frame, m.
    pub points: Vec<Vector3<f64>>,
    /// Colour of the whole line (used when `vertex_colors` is `None`).
    pub color: Rgba,
    /// Optional per-vertex colours (same length as `points`), e.g. a trail coloured by speed.
    pub vertex_colors: Option<Vec<Rgba>>,
    /// Width on screen, pixels; with `width_m` set, the least width on screen.
    pub width_px: f32,
    /// Width in metres (a band as wide as a tube of this diameter looks from the eye), drawn
    /// no narrower than `width_px`; 0 for a width in pixels only.
    pub width_m: f64,
}

/// A spherical marker (start, goal, waypoint, plan knot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marker {
    /// Centre, world frame, m.
    pub position: Vector3<f64>,
    /// Colour.
    pub color: Rgba,
    /// Radius, m.
    pub radius_m: f64,
}

/// The planner's sensing range, drawn as a transparent sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensingSphere {
    /// Centre (the vehicle), m.
    pub center: Vector3<f64>,
    /// Radius, m.
    pub radius_m: f64,
}

/// Everything drawn in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Lower corner of the world bounds, m. The ground grid lies at `bounds_min.z`.
    pub bounds_min: Vector3<f64>,
    /// Upper corner of the world bounds, m.
    pub bounds_max: Vector3<f64>,
    /// Obstacles; infinite cylinders are clipped to the bounds when drawn.
    pub obstacles: Vec<SceneObstacle>,
    /// Draw every obstacle translucent so the path behind it shows.
    pub see_through: bool,
    /// The vehicle, if one is shown.
    pub drone: Option<DronePose>,
    /// Paths, trails and plans.
    pub polylines: Vec<Polyline>,
    /// Start, goal and waypoint markers.
    pub markers: Vec<Marker>,
    /// Optional sensing range.
    pub sensing: Option<SensingSphere>,
    /// Knots of the current plan, drawn as small dots.
    pub plan_knots: Vec<Vector3<f64>>,
    /// The vehicle has collided: drawn as a red halo around it.
    pub collided: bool,
    /// A second flight's vehicle (the A/B comparison), drawn translucent.
    pub ghost: Option<DronePose>,
    /// The estimated pose (what the controller reads), drawn as a translucent vehicle of
    /// the drawn vehicle's size, joined to the true one by a line.
    pub estimate: Option<DronePose>,
    /// Display scale of the vehicle model.
    pub vehicle_scale: VehicleScale,
    /// Draw the vehicle's collision sphere (true size, translucent).
    pub show_collision_sphere: bool,
    /// Draw the obstacles that stand between the camera and the vehicle translucent.
    pub see_through_occluders: bool,
}

impl Scene {
    /// An empty scene over the given bounds.
    pub fn new(bounds_min: Vector3<f64>, bounds_max: Vector3<f64>) -> Self {
        Self {
            bounds_min,
            bounds_max,
            obstacles: Vec::new(),
            see_through: false,
            drone: None,
            polylines: Vec::new(),
            markers: Vec::new(),
            sensing: None,
            plan_knots: Vec::new(),
            collided: false,
            ghost: None,
            estimate: None,
            vehicle_scale: VehicleScale::True,
            show_collision_sphere: false,
            see_through_occluders: false,
        }
    }
}

/// The colours of what surrounds the scene: background, floor, grid, ambient light (and,
/// in the exporter, the overlay's panels).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Theme {
    /// A near-white background and a light floor (the default; suited to printed figures).
    #[default]
    Light,
    /// A dark background and a dark floor (screens, slides).
    Dark,
}

/// What a [`Theme`] sets, sRGB except `key_light`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThemeColors {
    /// Clear colour; far things fade towards it.
    pub background: Rgba,
    /// The ground slab under the floor.
    pub floor: Rgba,
    /// The floor grid.
    pub grid: Rgba,
    /// The edges of the world bounds.
    pub bounds: Rgba,
    /// Ambient light from above (what a surface facing up receives besides the key light).
    pub sky: Rgba,
    /// Ambient light from below.
    pub ground: Rgba,
    /// Strength of the directional key light (linear, multiplies the surface colour).
    pub key_light: f32,
    /// Colour of the contact shadow under the vehicle (its alpha is set by the height).
    pub contact_shadow: Rgba,
}

impl Theme {
    /// The theme's colours.
    pub fn colors(self) -> ThemeColors {
        match self {
            Theme::Light => ThemeColors {
                background: [0.96, 0.965, 0.975, 1.0],
                floor: [0.86, 0.865, 0.875, 1.0],
                grid: [0.52, 0.54, 0.59, 0.8],
                bounds: [0.35, 0.37, 0.42, 0.9],
                sky: [0.64, 0.66, 0.70, 1.0],
                ground: [0.47, 0.45, 0.43, 1.0],
                key_light: 0.70,
                contact_shadow: [0.05, 0.06, 0.08, 1.0],
            },
            Theme::Dark => ThemeColors {
                background: [0.10, 0.11, 0.13, 1.0],
                floor: [0.36, 0.37, 0.40, 1.0],
                grid: [0.58, 0.60, 0.65, 0.7],
                bounds: [0.70, 0.72, 0.78, 0.9],
                sky: [0.58, 0.61, 0.67, 1.0],
                ground: [0.40, 0.38, 0.36, 1.0],
                key_light: 0.75,
                contact_shadow: [0.0, 0.0, 0.0, 1.0],
            },
        }
    }
}

/// Palette shared by the scene builders and hosts, sRGB.
pub mod palette {
    use super::Rgba;

    /// The vehicle's rear rotors.
    pub const ROTOR: Rgba = [0.20, 0.60, 0.95, 1.0];
    /// The vehicle's front rotors (body +x), so its heading reads at any zoom.
    pub const ROTOR_FRONT: Rgba = [0.95, 0.30, 0.20, 1.0];
    /// The nose on the front of the vehicle's body.
    pub const VEHICLE_FRONT: Rgba = [0.98, 0.90, 0.30, 1.0];
    /// Known obstacles.
    pub const OBSTACLE: Rgba = [0.80, 0.55, 0.30, 1.0];
    /// Obstacles the planner has not sensed yet (alpha applied by the renderer).
    pub const OBSTACLE_UNKNOWN: Rgba = [0.62, 0.62, 0.66, 1.0];
    /// Start marker.
    pub const START: Rgba = [0.20, 0.75, 0.30, 1.0];
    /// Goal marker.
    pub const GOAL: Rgba = [0.90, 0.20, 0.25, 1.0];
    /// Waypoint markers.
    pub const WAYPOINT: Rgba = [0.95, 0.80, 0.20, 1.0];
    /// The reference path.
    pub const REFERENCE: Rgba = [0.25, 0.45, 0.95, 0.9];
    /// The current plan.
    pub const PLAN: Rgba = [0.65, 0.25, 0.85, 1.0];
    /// Global guidance path.
    pub const GUIDANCE: Rgba = [0.45, 0.45, 0.45, 0.8];
    /// Rings of the tracking tube around the plan.
    pub const TUBE: Rgba = [0.85, 0.45, 0.95, 0.8];
    /// The tracking tube's band along the plan (translucent).
    pub const TUBE_BAND: Rgba = [0.85, 0.45, 0.95, 0.28];
    /// Sensing sphere.
    pub const SENSING: Rgba = [0.35, 0.70, 1.0, 0.12];
    /// The vehicle's collision sphere.
    pub const COLLISION_SPHERE: Rgba = [0.95, 0.35, 0.30, 0.25];
    /// Collision halo.
    pub const COLLISION: Rgba = [1.0, 0.05, 0.05, 0.45];
    /// The ghost vehicle of an A/B comparison (alpha applied as given).
    pub const GHOST: Rgba = [0.60, 0.25, 0.90, 0.5];
    /// The ghost's faded trail.
    pub const GHOST_TRAIL: Rgba = [0.60, 0.25, 0.90, 0.5];
    /// The estimated pose (alpha applied as given).
    pub const ESTIMATE: Rgba = [0.05, 0.80, 0.75, 0.45];

    /// A blue → green → yellow → red ramp for `x` in `[0, 1]` (clamped), for trails.
    pub fn ramp(x: f64) -> Rgba {
        let x = if x.is_finite() {
            x.clamp(0.0, 1.0) as f32
        } else {
            0.0
        };
        let stops: [[f32; 3]; 4] = [
            [0.15, 0.35, 0.95],
            [0.15, 0.80, 0.40],
            [0.95, 0.85, 0.15],
            [0.95, 0.20, 0.15],
        ];
        let s = x * 3.0;
        let i = (s.floor() as usize).min(2);
        let f = s - i as f32;
        let a = stops[i];
        let b = stops[i + 1];
        [
            a[0] + (b[0] - a[0]) * f,
            a[1] + (b[1] - a[1]) * f,
            a[2] + (b[2] - a[2]) * f,
            1.0,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vehicle_scale_is_a_display_scale_with_an_auto_floor() {
        // 0.1 m arm seen at 100 px/m: 10 px arm, ~26 px across.
        let (arm, ppm, floor) = (0.1, 100.0, 4.0);
        assert_eq!(VehicleScale::True.drawn_arm(arm, ppm, floor), 0.1);
        assert_eq!(VehicleScale::Double.drawn_arm(arm, ppm, floor), 0.2);
        assert_eq!(VehicleScale::Quadruple.drawn_arm(arm, ppm, floor), 0.4);
        let auto = VehicleScale::Auto.drawn_arm(arm, ppm, floor);
        assert!((auto * 2.6 * ppm - AUTO_VEHICLE_PX).abs() < 1e-9, "{auto}");
        // Close up, auto is the true size.
        assert_eq!(VehicleScale::Auto.drawn_arm(arm, 10_000.0, floor), 0.1);
        // Far away every scale keeps the few-pixel floor.
        assert!((VehicleScale::True.drawn_arm(arm, 1.0, floor) - 4.0).abs() < 1e-12);
    }
}

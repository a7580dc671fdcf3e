//! Orbit camera: a target point, yaw and pitch around it, and a distance.
//!
//! Right-handed world with +z up. Yaw is measured from +x towards +y of the direction
//! from the target to the eye; pitch is the elevation of the eye above the target.
//! The projection maps depth to `[0, 1]` (wgpu convention).

use nalgebra::{Matrix4, Point3, Vector3};
use squat_core::flight::CameraMode;

/// Yaw rate of the `orbit` camera, rad per second of sim time.
const ORBIT_RATE_RAD_S: f64 = 0.2;

/// Pitch stays inside ±`PITCH_LIMIT` rad so the view never flips over the pole.
const PITCH_LIMIT: f64 = 1.55;

/// An orbit camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Point looked at, world frame, m.
    pub target: Vector3<f64>,
    /// Azimuth of the eye around the target, rad (0: the eye is on the +x side).
    pub yaw: f64,
    /// Elevation of the eye, rad (positive: looking down).
    pub pitch: f64,
    /// Distance from the eye to the target, m.
    pub distance: f64,
    /// Vertical field of view, rad.
    pub fov_y: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            target: Vector3::zeros(),
            yaw: -2.2,
            pitch: 0.6,
            distance: 10.0,
            fov_y: 45f64.to_radians(),
        }
    }
}

impl Camera {
    /// The default view of a world: looking at the centre of the bounds from above one
    /// corner, far enough that the whole box fits.
    pub fn framing(bounds_min: &Vector3<f64>, bounds_max: &Vector3<f64>) -> Self {
        let mut c = Self::default();
        let center = (bounds_min + bounds_max) * 0.5;
        let radius = ((bounds_max - bounds_min) * 0.5).norm().max(0.5);
        // Aim a little below the centre so the floor, where most detail is, fills the frame.
        c.target = center - Vector3::new(0.0, 0.0, 0.15 * (bounds_max.z - bounds_min.z));
        c.distance = radius / (c.fov_y * 0.5).sin() * 0.92;
        c
    }

    /// Eye position, world frame, m.
    pub fn eye(&self) -> Vector3<f64> {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + Vector3::new(cp * cy, cp * sy, sp) * self.distance
    }

    /// Near clipping distance, m.
    pub fn near(&self) -> f64 {
        (self.distance * 0.01).clamp(0.01, 1.0)
    }

    /// Far clipping distance, m.
    pub fn far(&self) -> f64 {
        self.distance * 20.0 + 200.0
    }

    /// View matrix (world → camera).
    pub fn view(&self) -> Matrix4<f64> {
        let eye = Point3::from(self.eye());
        let target = Point3::from(self.target);
        Matrix4::look_at_rh(&eye, &target, &Vector3::z())
    }

    /// Right-handed perspective projection with depth in `[0, 1]`.
    pub fn projection(&self, aspect: f64) -> Matrix4<f64> {
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let f = 1.0 / (self.fov_y * 0.5).tan();
        let (n, fa) = (self.near(), self.far());
        #[rustfmt::skip]
        let m = Matrix4::new(
            f / aspect, 0.0, 0.0, 0.0,
            0.0, f, 0.0, 0.0,
            0.0, 0.0, fa / (n - fa), n * fa / (n - fa),
            0.0, 0.0, -1.0, 0.0,
        );
        m
    }

    /// Combined projection × view for a viewport of the given width / height.
    pub fn view_proj(&self, aspect: f64) -> Matrix4<f64> {
        self.projection(aspect) * self.view()
    }

    /// Project a world point to pixel coordinates (origin top-left) of a `size_px` viewport;
    /// `None` when the point is behind the camera.
    pub fn project(&self, p: &Vector3<f64>, size_px: [u32; 2]) -> Option<[f64; 2]> {
        let (w, h) = (size_px[0] as f64, size_px[1] as f64);
        let c = self.view_proj(w / h) * p.push(1.0);
        if c.w <= self.near() * 0.5 {
            return None;
        }
        let (x, y) = (c.x / c.w, c.y / c.w);
        Some([(x + 1.0) * 0.5 * w, (1.0 - y) * 0.5 * h])
    }

    /// Rotate around the target: `dx` adds to yaw, `dy` to pitch, radians.
    pub fn orbit(&mut self, dx: f64, dy: f64) {
        self.yaw = (self.yaw + dx).rem_euclid(std::f64::consts::TAU);
        self.pitch = (self.pitch + dy).clamp(-PITCH_LIMIT, PITCH_LIMIT);
    }

    /// Move the target in the view plane. `dx`, `dy` are fractions of the distance
    /// (positive `dx` moves the view content left, i.e. the camera right; positive `dy` up).
    pub fn pan(&mut self, dx: f64, dy: f64) {
        let forward = (self.target - self.eye()).normalize();
        let right = forward
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let up = right.cross(&forward);
        self.target += (right * dx + up * dy) * self.distance;
    }

    /// Multiply the distance by `factor` (< 1 zooms in), kept within `[0.05, 10⁴]` m.
    pub fn zoom(&mut self, factor: f64) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.distance * factor).clamp(0.05, 1e4);
        }
    }

    /// Look at `target` (keeping yaw, pitch and distance).
    pub fn follow(&mut self, target: Vector3<f64>) {
        self.target = target;
    }
}

/// The camera of one frame: `base` moved by `mode` at sim time `t_s` around a vehicle at
/// `p` (whose recent `telemetry` gives the follow camera's direction; the chase camera also
/// frames the plan's `horizon`); following or chasing, an A/B comparison's `ghost` vehicle
/// is kept in view too; with `overlay_size`, the world is centred in the part the plots
/// leave free.
#[allow(clippy::too_many_arguments)]
pub fn camera_for(
    base: &Camera,
    mode: CameraMode,
    world: &squat_core::world::World,
    p: &nalgebra::Vector3<f64>,
    telemetry: &[squat_core::sim::Sample],
    horizon: &[Vector3<f64>],
    ghost: Option<&Vector3<f64>>,
    t_s: f64,
    overlay_size: Option<[u32; 2]>,
) -> Camera {
    let mut c = *base;
    match mode {
        CameraMode::Fixed => {}
        CameraMode::Orbit => c.orbit(ORBIT_RATE_RAD_S * t_s, 0.0),
        CameraMode::Follow => {
            let radius = ((world.bounds_max - world.bounds_min) * 0.5).norm();
            c.follow(*p);
            c.distance = (radius * 0.45).clamp(1.5, 40.0);
            c.pitch = 0.45;
            c.yaw = chase_yaw(telemetry, p, c.yaw);
            // Both vehicles of an A/B comparison: aim between them, far enough for both.
            if let Some(g) = ghost {
                c.follow((p + g) * 0.5);
                let fit = 0.5 * (g - p).norm() * 1.4 / (c.fov_y * 0.5).tan();
                c.distance = c.distance.max(fit.min(radius.max(1.5)));
            }
        }
        CameraMode::Chase => {
            let mut keep: Vec<Vector3<f64>> = horizon.to_vec();
            keep.extend(ghost.copied());
            chase(&mut c, world, p, telemetry, &keep);
        }
    }
    if let Some(size) = overlay_size {
        // The plots cover the right third: centre the world in the rest, a bit smaller.
        let aspect = size[0] as f64 / size[1].max(1) as f64;
        let width_over_distance = 2.0 * (c.fov_y * 0.5).tan() * aspect;
        c.zoom(1.15);
        c.pan(0.17 * width_over_distance, 0.0);
    }
    c
}

/// Yaw that puts the eye behind the vehicle's recent horizontal motion (its displacement
/// over the last [`CHASE_WINDOW_S`]), blended towards `default_yaw` when it barely moved, so
/// the view turns smoothly and never jumps when the vehicle stops.
fn chase_yaw(
    telemetry: &[squat_core::sim::Sample],
    p: &nalgebra::Vector3<f64>,
    default_yaw: f64,
) -> f64 {
    let Some(last) = telemetry.last() else {
        return default_yaw;
    };
    let t_old = last.t_s - CHASE_WINDOW_S;
    let i = telemetry.partition_point(|s| s.t_s < t_old);
    let old = telemetry[i.min(telemetry.len() - 1)].state.p;
    let d = nalgebra::Vector2::new(p.x - old.x, p.y - old.y);
    let weight = (d.norm() / 0.5).clamp(0.0, 1.0);
    if weight == 0.0 {
        return default_yaw;
    }
    let chase = (-d.y).atan2(-d.x);
    // Shortest-arc blend between the two angles.
    let delta = (chase - default_yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    default_yaw + weight * delta
}

/// Window of the follow camera's motion estimate, s.
const CHASE_WINDOW_S: f64 = 1.5;

/// Share of the chase camera's aim taken by the horizon's centroid (the rest: the vehicle).
const CHASE_AHEAD: f64 = 0.35;

/// The chase camera: aims between the vehicle and the centroid of its planned horizon,
/// from behind its recent motion ([`chase_yaw`]) and above it, at the distance that fits
/// the vehicle, the horizon and the last [`CHASE_WINDOW_S`] of the trail in view with a
/// margin (at least 2.5 m, at most the world's size). Every input changes continuously
/// with time (the horizon recedes a little at each replan), so the view has no cuts.
fn chase(
    c: &mut Camera,
    world: &squat_core::world::World,
    p: &Vector3<f64>,
    telemetry: &[squat_core::sim::Sample],
    horizon: &[Vector3<f64>],
) {
    let centroid = if horizon.is_empty() {
        *p
    } else {
        horizon.iter().sum::<Vector3<f64>>() / horizon.len() as f64
    };
    let target = p * (1.0 - CHASE_AHEAD) + centroid * CHASE_AHEAD;
    let t_old = telemetry.last().map_or(0.0, |s| s.t_s - CHASE_WINDOW_S);
    let recent = &telemetry[telemetry.partition_point(|s| s.t_s < t_old)..];
    let reach = horizon
        .iter()
        .chain(recent.iter().map(|s| &s.state.p))
        .chain(std::iter::once(p))
        .map(|q| (q - target).norm())
        .fold(0.0, f64::max);
    let radius = ((world.bounds_max - world.bounds_min) * 0.5).norm();
    c.follow(target);
    // From well above: in a forest of logs a low eye sees trunks, not the way through.
    c.pitch = 0.8;
    c.yaw = chase_yaw(telemetry, p, c.yaw);
    c.distance = (reach * 1.25 / (c.fov_y * 0.5).tan()).clamp(2.5, radius.max(2.5));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_projects_to_viewport_centre_and_depth_in_range() {
        let c = Camera::framing(&Vector3::zeros(), &Vector3::new(10.0, 10.0, 5.0));
        let px = c.project(&c.target, [320, 180]).unwrap();
        assert!(
            (px[0] - 160.0).abs() < 1e-9 && (px[1] - 90.0).abs() < 1e-9,
            "{px:?}"
        );
        let clip = c.view_proj(16.0 / 9.0) * c.target.push(1.0);
        let z = clip.z / clip.w;
        assert!(z > 0.0 && z < 1.0, "{z}");
        // Every corner of the bounds is in view.
        for i in 0..8 {
            let p = Vector3::new(
                if i & 1 == 0 { 0.0 } else { 10.0 },
                if i & 2 == 0 { 0.0 } else { 10.0 },
                if i & 4 == 0 { 0.0 } else { 5.0 },
            );
            let q = c.project(&p, [320, 180]).unwrap();
            assert!(
                q[0] >= 0.0 && q[0] <= 320.0 && q[1] >= 0.0 && q[1] <= 180.0,
                "{p} {q:?}"
            );
        }
    }

    #[test]
    fn up_is_up_and_orbit_clamps_pitch() {
        let mut c = Camera::default();
        let above = c.project(&(c.target + Vector3::z()), [100, 100]).unwrap();
        assert!(above[1] < 50.0, "{above:?}");
        c.orbit(0.0, 10.0);
        assert!(c.pitch <= PITCH_LIMIT);
        c.zoom(0.5);
        assert!((c.distance - 5.0).abs() < 1e-12);
        let t0 = c.target;
        c.pan(0.1, 0.0);
        assert!(((c.target - t0).norm() - 0.5).abs() < 1e-9);
    }

    #[test]
    fn chase_frames_the_vehicle_and_its_horizon_and_moves_without_cuts() {
        let world = squat_core::world::World {
            bounds_min: Vector3::new(0.0, -10.0, 0.0),
            bounds_max: Vector3::new(50.0, 10.0, 10.0),
            obstacles: Vec::new(),
        };
        let base = Camera::framing(&world.bounds_min, &world.bounds_max);
        let horizon = |p: Vector3<f64>| -> Vec<Vector3<f64>> {
            (0..30)
                .map(|k| p + Vector3::new(0.3 * k as f64, 0.1 * k as f64, 0.0))
                .collect()
        };
        let cam = |p: Vector3<f64>| {
            camera_for(
                &base,
                CameraMode::Chase,
                &world,
                &p,
                &[],
                &horizon(p),
                None,
                0.0,
                None,
            )
        };
        let p = Vector3::new(10.0, 0.0, 2.0);
        let c = cam(p);
        // Closer than the whole-world view, everything framed is in view.
        assert!(
            c.distance < base.distance,
            "{} vs {}",
            c.distance,
            base.distance
        );
        for q in std::iter::once(p).chain(horizon(p)) {
            let px = c.project(&q, [1280, 720]).unwrap();
            assert!(
                (0.0..1280.0).contains(&px[0]) && (0.0..720.0).contains(&px[1]),
                "{q} at {px:?}"
            );
        }
        // 1 cm of travel moves the view by about 1 cm: no jump.
        let c2 = cam(p + Vector3::new(0.01, 0.0, 0.0));
        assert!(
            (c2.eye() - c.eye()).norm() < 0.02,
            "{}",
            (c2.eye() - c.eye()).norm()
        );
        // Without a horizon it still frames the vehicle, at least 2.5 m away.
        let c3 = camera_for(
            &base,
            CameraMode::Chase,
            &world,
            &p,
            &[],
            &[],
            None,
            0.0,
            None,
        );
        assert!((c3.target - p).norm() < 1e-9 && c3.distance >= 2.5);
    }

    #[test]
    fn following_an_ab_pair_keeps_both_vehicles_in_view() {
        let world = squat_core::world::World {
            bounds_min: Vector3::new(-5.0, -5.0, 0.0),
            bounds_max: Vector3::new(5.0, 5.0, 4.0),
            obstacles: Vec::new(),
        };
        let base = Camera::framing(&world.bounds_min, &world.bounds_max);
        let (a, b) = (Vector3::new(-2.0, 0.0, 1.5), Vector3::new(2.5, 1.0, 1.0));
        for mode in [CameraMode::Follow, CameraMode::Chase] {
            let c = camera_for(&base, mode, &world, &a, &[], &[], Some(&b), 0.0, None);
            for q in [a, b] {
                let px = c.project(&q, [960, 540]).unwrap();
                assert!(
                    (0.0..960.0).contains(&px[0]) && (0.0..540.0).contains(&px[1]),
                    "{mode:?}: {q} at {px:?}"
                );
            }
        }
    }
}

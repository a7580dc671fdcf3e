//! Building a [`Scene`] (and the overlay's [`Hud`]) from a running [`Simulation`].
//!
//! Both hosts call this every frame, so what the GUI shows and what the exporter writes
//! are the same picture. [`SceneBuilder`] caches what does not change during a flight
//! (the fixed reference path) so per-frame work stays proportional to what moved.

use nalgebra::{UnitQuaternion, Vector3};

use super::overlay::{Hud, RotorBars, TelemetryRow};
use super::scene::{
    DronePose, Marker, Polyline, Rgba, Scene, SceneObstacle, SensingSphere, palette,
};
use squat_core::flight::Frame;
use squat_core::sim::{Sample, Simulation};

/// At most this many vertices in the trail; older parts are decimated evenly.
const MAX_TRAIL_POINTS: usize = 1500;

/// How the flown trail is coloured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TrailColoring {
    /// By speed, blue (slow) to red (the fastest speed of the flight so far).
    #[default]
    Speed,
    /// By position error, blue (0) to red (0.5 m or more).
    Error,
    /// One colour.
    Plain,
}

/// What to include when building a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneOptions {
    /// Draw obstacles translucent.
    pub see_through: bool,
    /// Draw the planner's sensing sphere (when there is a planner with a finite range).
    pub show_sensing: bool,
    /// Draw the reference path.
    pub show_reference: bool,
    /// Draw the planner's current plan and knots.
    pub show_plan: bool,
    /// Trail colouring.
    pub trail: TrailColoring,
    /// Display scale of the vehicle model.
    pub vehicle_scale: super::VehicleScale,
    /// Draw the vehicle's collision sphere.
    pub show_collision_sphere: bool,
    /// Draw obstacles between the camera and the vehicle translucent.
    pub see_through_occluders: bool,
    /// Draw the estimated pose (the state the controller reads) beside the true one, when
    /// the flight models sensors.
    pub show_estimate: bool,
    /// The estimated pose is drawn this many times as far from the true one as it is (in
    /// position and in attitude), so that millimetres show; 1: as it is.
    pub estimate_exaggeration: f64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            see_through: false,
            show_sensing: true,
            show_reference: true,
            show_plan: true,
            trail: TrailColoring::Speed,
            vehicle_scale: super::VehicleScale::True,
            show_collision_sphere: false,
            see_through_occluders: false,
            show_estimate: false,
            estimate_exaggeration: 1.0,
        }
    }
}

impl TelemetryRow for Sample {
    fn t_s(&self) -> f64 {
        self.t_s
    }
    fn position_error_m(&self) -> f64 {
        self.position_error_m
    }
    fn attitude_error_rad(&self) -> f64 {
        self.attitude_error_rad
    }
    fn moment_nm(&self) -> [f64; 3] {
        let m = self.input.moment_body_nm;
        [m.x, m.y, m.z]
    }
    fn thrust_n(&self) -> f64 {
        self.input.thrust_n
    }
    fn position_error_xyz(&self) -> [f64; 3] {
        let e = self.state.p - self.reference.p;
        [e.x, e.y, e.z]
    }
    fn attitude_error_xyz(&self) -> [f64; 3] {
        let e = (self.q_desired.inverse() * self.state.q).scaled_axis();
        [e.x, e.y, e.z]
    }
}

/// Builds scenes from a simulation, caching the fixed reference path between frames.
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    reference_cache: Option<Vec<Vector3<f64>>>,
}

impl SceneBuilder {
    /// A builder with an empty cache. Use one builder per flight (or call [`Self::reset`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget cached data (after the scenario changed).
    pub fn reset(&mut self) {
        self.reference_cache = None;
    }

    /// The scene of the simulation's current instant.
    pub fn build(&mut self, sim: &Simulation, opts: &SceneOptions) -> Scene {
        self.build_frame(&Frame::of_sim(sim), opts)
    }

    /// The scene of one instant of a flight (running, or recorded: see
    /// [`squat_core::flight::History::frame_at`]).
    pub fn build_frame(&mut self, frame: &Frame<'_>, opts: &SceneOptions) -> Scene {
        let world = frame.world;
        let preview = frame.preview.as_deref();
        let mut scene = Scene::new(world.bounds_min, world.bounds_max);
        scene.see_through = opts.see_through;
        scene.vehicle_scale = opts.vehicle_scale;
        scene.show_collision_sphere = opts.show_collision_sphere;
        scene.see_through_occluders = opts.see_through_occluders;
        scene.obstacles = world
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| SceneObstacle {
                obstacle: o.clone(),
                known: preview
                    .and_then(|p| p.known_obstacles.get(i).copied())
                    .unwrap_or(true),
            })
            .collect();

        let state = &frame.state;
        let vehicle = frame.vehicle;
        let thrust = frame
            .last_sample()
            .map_or(vehicle.mass_kg * vehicle.gravity_mps2, |s| s.input.thrust_n);
        scene.drone = Some(DronePose {
            p: state.p,
            q: state.q,
            arm_length_m: vehicle.arm_length_m,
            thrust_n: thrust,
            mass_kg: vehicle.mass_kg,
            gravity_mps2: vehicle.gravity_mps2,
            collision_radius_m: vehicle.collision_radius_m,
        });
        scene.collided = frame.collided;
        if opts.show_estimate {
            scene.estimate = estimate_pose(frame, opts.estimate_exaggeration);
        }

        let extent = (world.bounds_max - world.bounds_min).max().max(1.0);
        if opts.show_reference {
            let reference = if preview.is_none() {
                self.reference_cache
                    .get_or_insert_with(|| reference_path(frame))
                    .clone()
            } else {
                reference_path(frame)
            };
            scene.polylines.push(Polyline {
                points: reference,
                color: palette::REFERENCE,
                vertex_colors: None,
                width_px: 2.0,
                width_m: 0.0,
            });
        }
        if let Some(p) = preview {
            if opts.show_plan {
                if !p.guidance_path.is_empty() {
                    scene.polylines.push(Polyline {
                        points: p.guidance_path.clone(),
                        color: palette::GUIDANCE,
                        vertex_colors: None,
                        width_px: 1.5,
                        width_m: 0.0,
                    });
                }
                // The tube first, so the plan's line is drawn over its band.
                scene
                    .polylines
                    .extend(tube_rings(&p.curve, p.tube_radius_m));
                if !p.curve.is_empty() {
                    scene.polylines.push(Polyline {
                        points: p.curve.clone(),
                        color: palette::PLAN,
                        vertex_colors: None,
                        width_px: 3.0,
                        width_m: 0.0,
                    });
                }
                scene.plan_knots = p.knots.clone();
                if let Some(g) = p.guidance_goal {
                    scene.markers.push(Marker {
                        position: g,
                        color: palette::GUIDANCE,
                        radius_m: 0.012 * extent,
                    });
                }
            }
            if opts.show_sensing && p.sensing_radius_m.is_finite() && p.sensing_radius_m > 0.0 {
                scene.sensing = Some(SensingSphere {
                    center: state.p,
                    radius_m: p.sensing_radius_m,
                });
            }
        }
        scene.polylines.push(trail(frame.telemetry, opts.trail));

        let mission = &frame.scenario.mission;
        let r = 0.012 * extent;
        let v3 = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
        scene.markers.push(Marker {
            position: v3(&mission.start),
            color: palette::START,
            radius_m: r,
        });
        for w in &mission.waypoints {
            scene.markers.push(Marker {
                position: v3(w),
                color: palette::WAYPOINT,
                radius_m: r * 0.7,
            });
        }
        scene.markers.push(Marker {
            position: v3(&mission.goal),
            color: palette::GOAL,
            radius_m: r,
        });
        scene
    }
}

/// The least width on screen of the tracking tube's band, pixels: wider than the plan's
/// line (3 px), so that in an overview the tube still shows around it.
pub const TUBE_MIN_WIDTH_PX: f32 = 7.0;

/// The position error a [`TrailColoring::Error`] trail shows at the top of its ramp, m.
pub const TRAIL_ERROR_SCALE_M: f64 = 0.5;

/// The samples a trail draws: at most [`MAX_TRAIL_POINTS`] evenly spaced, the last kept.
fn trail_samples(samples: &[Sample]) -> Vec<&Sample> {
    let step = samples.len().div_ceil(MAX_TRAIL_POINTS).max(1);
    let mut picked: Vec<&Sample> = samples.iter().step_by(step).collect();
    if let Some(last) = samples.last()
        && !(samples.len() - 1).is_multiple_of(step)
    {
        picked.push(last);
    }
    picked
}

/// The speed a [`TrailColoring::Speed`] trail of `samples` shows at the top of its colour
/// ramp (red), m/s: the fastest of its points, at least 1 m/s.
pub fn trail_speed_scale(samples: &[Sample]) -> f64 {
    speed_scale(&trail_samples(samples))
}

fn speed_scale(picked: &[&Sample]) -> f64 {
    picked
        .iter()
        .map(|s| s.state.v.norm())
        .fold(1.0f64, f64::max)
}

/// The flown path so far as a coloured polyline.
pub fn trail(samples: &[Sample], coloring: TrailColoring) -> Polyline {
    let picked = trail_samples(samples);
    let points: Vec<Vector3<f64>> = picked.iter().map(|s| s.state.p).collect();
    let vertex_colors: Option<Vec<Rgba>> = match coloring {
        TrailColoring::Plain => None,
        TrailColoring::Speed => {
            let vmax = speed_scale(&picked);
            Some(
                picked
                    .iter()
                    .map(|s| palette::ramp(s.state.v.norm() / vmax))
                    .collect(),
            )
        }
        TrailColoring::Error => Some(
            picked
                .iter()
                .map(|s| palette::ramp(s.position_error_m / TRAIL_ERROR_SCALE_M))
                .collect(),
        ),
    };
    Polyline {
        points,
        color: [0.10, 0.10, 0.12, 1.0],
        vertex_colors,
        width_px: 3.5,
        width_m: 0.0,
    }
}

/// Add a second flight (the A/B comparison's other run) to a scene: its vehicle as a
/// translucent ghost and its trail up to the frame's time, faded and plain.
pub fn add_ghost(scene: &mut Scene, frame: &Frame<'_>) {
    let v = frame.vehicle;
    scene.ghost = Some(DronePose {
        p: frame.state.p,
        q: frame.state.q,
        arm_length_m: v.arm_length_m,
        thrust_n: frame
            .last_sample()
            .map_or(v.mass_kg * v.gravity_mps2, |s| s.input.thrust_n),
        mass_kg: v.mass_kg,
        gravity_mps2: v.gravity_mps2,
        collision_radius_m: v.collision_radius_m,
    });
    let mut t = trail(frame.telemetry, TrailColoring::Plain);
    t.color = palette::GHOST_TRAIL;
    t.width_px = 2.5;
    // Under the main trail (drawn first).
    let at = scene.polylines.len().saturating_sub(1);
    scene.polylines.insert(at, t);
}

/// The estimated pose of a frame (the state the controller read at the latest step) as
/// drawn beside the true one: the error from the true state at that step, times
/// `exaggeration` (position and rotation angle), added to the frame's true pose. `None`
/// without a real vehicle's record, or when the estimate is exact (no sensors).
pub fn estimate_pose(frame: &Frame<'_>, exaggeration: f64) -> Option<DronePose> {
    let (real, last) = (frame.last_real?, frame.last_sample()?);
    let (est, truth) = (&real.estimate, &last.state);
    if est.p == truth.p && est.q == truth.q {
        return None;
    }
    let k = if exaggeration.is_finite() {
        exaggeration.clamp(0.0, 1e3)
    } else {
        1.0
    };
    // The attitude error in the body frame, its angle scaled.
    let dq = (truth.q.inverse() * est.q).scaled_axis() * k;
    let p = frame.state.p + (est.p - truth.p) * k;
    let q = frame.state.q * UnitQuaternion::from_scaled_axis(dq);
    if !(p.iter().all(|x| x.is_finite()) && q.coords.iter().all(|x| x.is_finite())) {
        return None;
    }
    let v = frame.vehicle;
    Some(DronePose {
        p,
        q,
        arm_length_m: v.arm_length_m,
        thrust_n: last.input.thrust_n,
        mass_kg: v.mass_kg,
        gravity_mps2: v.gravity_mps2,
        collision_radius_m: v.collision_radius_m,
    })
}

/// The reference path of a frame, sampled for drawing: the whole trajectory for fixed
/// references (as [`Simulation::reference_path`]), the references flown so far for planners.
pub fn reference_path(frame: &Frame<'_>) -> Vec<Vector3<f64>> {
    if frame.fixed_reference
        && let Ok(traj) = frame.scenario.trajectory()
    {
        let d = traj.duration();
        let n = ((d / 0.05).ceil() as usize).clamp(2, 4000);
        return (0..=n)
            .map(|i| traj.sample(d * i as f64 / n as f64).p)
            .collect();
    }
    frame
        .telemetry
        .iter()
        .step_by(20)
        .map(|s| s.reference.p)
        .collect()
}

/// The heads-up display of the simulation's current instant.
pub fn hud_from_sim(sim: &Simulation) -> Hud {
    hud_from_frame(&Frame::of_sim(sim))
}

/// The heads-up display of one instant of a flight.
pub fn hud_from_frame(frame: &Frame<'_>) -> Hud {
    let last = frame.last_sample();
    let solver_status = match (&frame.preview, &frame.planner) {
        (Some(_), Some(status)) => status.line(),
        _ => "fixed trajectory".to_string(),
    };
    let (roll, pitch, _) = frame.state.q.euler_angles();
    let thrust = last.map_or(0.0, |s| s.input.thrust_n);
    let real = frame.last_real;
    let rotors = match (real, frame.scenario.rotor_params()) {
        (Some(r), Some(p)) if r.rotor_speeds_radps.iter().any(|w| *w != 0.0) => Some(RotorBars {
            speeds_radps: r.rotor_speeds_radps,
            min_radps: p.speed_min_radps,
            max_radps: p.speed_max_radps,
        }),
        _ => None,
    };
    // The estimate and the true state at the same step (the frame's state is a step later).
    let estimate_error = match (real, last) {
        (Some(r), Some(s)) if frame.scenario.sensors.is_some() || r.estimate != s.state => Some([
            (r.estimate.p - s.state.p).norm(),
            r.estimate.q.angle_to(&s.state.q),
        ]),
        _ => None,
    };
    Hud {
        t_s: frame.t_s,
        speed_mps: frame.state.v.norm(),
        clearance_m: last.map_or(f64::INFINITY, |s| s.clearance_m),
        solver_status,
        collided: frame.collided,
        roll_rad: roll,
        pitch_rad: pitch,
        thrust_fraction: thrust / frame.vehicle.thrust_max_n.max(1e-9),
        rotors,
        estimate_error,
    }
}

/// The tracking tube around the plan (none without a tube): a translucent band along the
/// curve as wide as the tube looks from the eye and never narrower than
/// [`TUBE_MIN_WIDTH_PX`], so the tube shows in an overview, and a ring of the tube's radius
/// across the curve at about every 8th curve point, which gives its shape close up.
fn tube_rings(curve: &[Vector3<f64>], radius_m: f64) -> Vec<Polyline> {
    if !(radius_m > 0.0 && radius_m.is_finite()) || curve.len() < 2 {
        return Vec::new();
    }
    let step = (curve.len() / 16).max(1);
    let band = palette::TUBE_BAND;
    let mut rings = vec![Polyline {
        points: curve.to_vec(),
        color: band,
        vertex_colors: None,
        width_px: TUBE_MIN_WIDTH_PX,
        width_m: 2.0 * radius_m,
    }];
    for i in (0..curve.len()).step_by(step) {
        let a = curve[i.saturating_sub(1)];
        let b = curve[(i + 1).min(curve.len() - 1)];
        let t = b - a;
        let Some(t) = t.try_normalize(1e-9) else {
            continue;
        };
        // Two unit vectors across the tangent.
        let helper = if t.z.abs() < 0.9 {
            Vector3::z()
        } else {
            Vector3::x()
        };
        let u = t.cross(&helper).normalize();
        let w = t.cross(&u);
        let points = (0..=24)
            .map(|k| {
                let th = std::f64::consts::TAU * k as f64 / 24.0;
                curve[i] + (u * th.cos() + w * th.sin()) * radius_m
            })
            .collect();
        rings.push(Polyline {
            points,
            color: palette::TUBE,
            vertex_colors: None,
            width_px: 1.5,
            width_m: 0.0,
        });
    }
    rings
}

#[cfg(test)]
mod tests {
    use super::*;
    use squat_core::scenario::Scenario;

    /// A flight of `name` flown to `t_s`.
    fn flown(name: &str, t_s: f64) -> Simulation {
        let sc = Scenario::builtin(name, &[]).unwrap();
        let mut sim = Simulation::new(&sc).unwrap();
        sim.run_until(t_s);
        sim
    }

    #[test]
    fn the_hud_shows_a_crazyflies_rotor_speeds_against_their_limits_and_its_estimate_error() {
        let sim = flown("crazyflie", 2.0);
        let h = hud_from_sim(&sim);
        let bars = h.rotors.expect("a Crazyflie has rotors");
        assert_eq!((bars.min_radps, bars.max_radps), (0.0, 2500.0));
        let real = sim.last_real_sample().unwrap();
        assert_eq!(bars.speeds_radps, real.rotor_speeds_radps);
        // Near hover each rotor carries a quarter of the weight: ω = √(m g / 4 k_f).
        let hover: f64 = (0.03 * 9.80665 / (4.0 * 2.3e-8_f64)).sqrt();
        for w in bars.speeds_radps {
            assert!((w / hover - 1.0).abs() < 0.2, "{w} rad/s vs hover {hover}");
        }
        let f = bars.fractions();
        assert!(f.iter().all(|x| (0.5..0.9).contains(x)), "{f:?}");
        assert_eq!(bars.at_limit(), [false; 4]);
        // The estimate is off by what its sensors allow, not by nothing and not by metres.
        let [p, a] = h.estimate_error.expect("a Crazyflie has sensors");
        assert!(p > 0.0 && p < 0.01, "{p} m");
        assert!(a > 0.0 && a < 0.05, "{a} rad");
        // An ideal vehicle shows neither.
        let ideal = hud_from_sim(&flown("warehouse", 2.0));
        assert_eq!(ideal.rotors, None);
        assert_eq!(ideal.estimate_error, None);
    }

    #[test]
    fn rotor_bars_are_red_within_one_percent_of_a_limit() {
        let bars = RotorBars {
            speeds_radps: [0.0, 1250.0, 2490.0, 2600.0],
            min_radps: 0.0,
            max_radps: 2500.0,
        };
        assert_eq!(bars.fractions(), [0.0, 0.5, 0.996, 1.0]);
        assert_eq!(bars.at_limit(), [true, false, true, true]);
        let idle = RotorBars {
            speeds_radps: [120.0, 130.0, f64::NAN, 1000.0],
            min_radps: 100.0,
            max_radps: 1100.0,
        };
        assert_eq!(idle.at_limit(), [false, false, true, false]);
        assert_eq!(idle.fractions()[2], 0.0);
    }

    #[test]
    fn the_estimated_pose_is_drawn_at_its_error_times_the_exaggeration() {
        let sim = flown("crazyflie", 2.0);
        let frame = Frame::of_sim(&sim);
        let (real, last) = (frame.last_real.unwrap(), frame.last_sample().unwrap());
        let err = real.estimate.p - last.state.p;
        let angle = real.estimate.q.angle_to(&last.state.q);
        for k in [1.0, 10.0, 100.0] {
            let e = estimate_pose(&frame, k).unwrap();
            let d = e.p - frame.state.p;
            assert!((d - err * k).norm() < 1e-12, "×{k}: {d:?} vs {err:?}");
            let drawn = e.q.angle_to(&frame.state.q);
            assert!((drawn - (angle * k).min(std::f64::consts::PI)).abs() < 1e-6 * (1.0 + drawn));
        }
        // Only when asked, and never for an ideal vehicle.
        let mut b = SceneBuilder::new();
        assert!(b.build(&sim, &SceneOptions::default()).estimate.is_none());
        let opts = SceneOptions {
            show_estimate: true,
            estimate_exaggeration: 10.0,
            ..SceneOptions::default()
        };
        assert!(b.build(&sim, &opts).estimate.is_some());
        let ideal = flown("warehouse", 2.0);
        assert!(SceneBuilder::new().build(&ideal, &opts).estimate.is_none());
    }

    #[test]
    fn tube_rings_surround_the_plan_only_when_a_disturbance_is_declared() {
        let rings_of = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            let sc = Scenario::load(std::path::Path::new("forest"), &sets).unwrap();
            let mut sim = Simulation::new(&sc).unwrap();
            sim.run_until(4.0);
            let scene = SceneBuilder::new().build(&sim, &SceneOptions::default());
            let preview = sim.plan_preview().unwrap();
            let rings: Vec<Polyline> = scene
                .polylines
                .into_iter()
                .filter(|l| l.color == palette::TUBE)
                .collect();
            (rings, preview)
        };
        let (rings, preview) = rings_of(&["sim.model_error=0.1"]);
        let r = preview.tube_radius_m;
        assert!(r > 0.0 && !rings.is_empty());
        for ring in &rings {
            // Every ring point is the tube's radius from the ring's centre, a curve point.
            let c = ring.points.iter().sum::<Vector3<f64>>() / ring.points.len() as f64;
            let on_curve = preview.curve.iter().any(|p| (p - c).norm() < 0.05 * r);
            assert!(on_curve, "ring centre {c:?} not on the plan");
            for p in &ring.points {
                assert!(((p - c).norm() - r).abs() < 0.1 * r, "{}", (p - c).norm());
            }
        }
        // The band along the plan: as wide as the tube, never under its least width.
        let sc = Scenario::load(
            std::path::Path::new("forest"),
            &["sim.model_error=0.1".into()],
        )
        .unwrap();
        let mut sim = Simulation::new(&sc).unwrap();
        sim.run_until(4.0);
        let scene = SceneBuilder::new().build(&sim, &SceneOptions::default());
        let band = scene
            .polylines
            .iter()
            .find(|l| l.color == palette::TUBE_BAND)
            .expect("the tube's band");
        assert_eq!(band.width_m, 2.0 * r);
        assert_eq!(band.width_px, TUBE_MIN_WIDTH_PX);
        let (none, _) = rings_of(&[]);
        assert!(none.is_empty());
    }
}

//! The GUI's [`Scene`] for the current frame, built from the one [`Simulation`] and the
//! view options of [`AppState`].

use crate::render::{DronePose, Marker, Polyline, Scene, SceneObstacle, SensingSphere, palette};
use crate::sim::Simulation;

use super::state::{AppState, TrailColor};

/// At most this many trail vertices are drawn; older parts are decimated evenly.
const MAX_TRAIL_POINTS: usize = 1500;

/// Builds the frame's scene, caching the fixed reference path of a flight.
#[derive(Debug, Default)]
pub struct SceneCache {
    reference: Option<(String, Vec<nalgebra::Vector3<f64>>)>,
}

impl SceneCache {
    /// The scene for `state`'s flight and view options.
    pub fn build(&mut self, state: &AppState) -> Scene {
        let sim = &state.sim;
        let world = sim.world();
        let mut scene = Scene::new(world.bounds_min, world.bounds_max);
        let preview = sim.plan_preview();
        scene.obstacles = world
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| SceneObstacle {
                obstacle: o.clone(),
                known: preview
                    .as_ref()
                    .is_none_or(|p| p.known_obstacles.get(i).copied().unwrap_or(true)),
            })
            .collect();
        scene.see_through = state.see_through;
        let st = sim.state();
        let v = sim.vehicle();
        scene.drone = Some(DronePose {
            p: st.p,
            q: st.q,
            arm_length_m: v.arm_length_m,
            thrust_n: sim
                .last_sample()
                .map_or(v.mass_kg * v.gravity_mps2, |s| s.input.thrust_n),
            mass_kg: v.mass_kg,
            gravity_mps2: v.gravity_mps2,
        });
        scene.polylines.push(Polyline {
            points: self.reference(sim),
            color: palette::REFERENCE,
            vertex_colors: None,
            width_px: 2.0,
        });
        scene.polylines.push(trail(sim, state.trail));
        if let Some(p) = &preview {
            if p.guidance_path.len() >= 2 {
                scene.polylines.push(Polyline {
                    points: p.guidance_path.clone(),
                    color: palette::GUIDANCE,
                    vertex_colors: None,
                    width_px: 1.5,
                });
            }
            if p.curve.len() >= 2 {
                scene.polylines.push(Polyline {
                    points: p.curve.clone(),
                    color: palette::PLAN,
                    vertex_colors: None,
                    width_px: 3.0,
                });
            }
            scene.plan_knots = p.knots.clone();
            if p.sensing_radius_m.is_finite() && p.sensing_radius_m > 0.0 {
                scene.sensing = Some(SensingSphere {
                    center: st.p,
                    radius_m: p.sensing_radius_m,
                });
            }
        }
        let m = &sim.scenario().mission;
        let r = (v.arm_length_m * 0.8).max(0.05);
        scene.markers.push(Marker {
            position: m.start.into(),
            color: palette::START,
            radius_m: r,
        });
        for w in &m.waypoints {
            scene.markers.push(Marker {
                position: (*w).into(),
                color: palette::WAYPOINT,
                radius_m: r * 0.8,
            });
        }
        scene.markers.push(Marker {
            position: m.goal.into(),
            color: palette::GOAL,
            radius_m: r,
        });
        scene.collided = sim.collided();
        scene
    }

    fn reference(&mut self, sim: &Simulation) -> Vec<nalgebra::Vector3<f64>> {
        if sim.plan_preview().is_some() {
            return sim.reference_path();
        }
        // A fixed trajectory depends only on the scenario's route and timing.
        let key = format!(
            "{:?}{:?}",
            sim.scenario().mission,
            sim.scenario().trajectory
        );
        match &self.reference {
            Some((k, path)) if *k == key => path.clone(),
            _ => {
                let path = sim.reference_path();
                self.reference = Some((key, path.clone()));
                path
            }
        }
    }
}

/// The flown path, coloured by speed (blue → red at the fastest so far) or by position
/// error (blue at 0 → red at 0.5 m and beyond).
fn trail(sim: &Simulation, coloring: TrailColor) -> Polyline {
    let samples = sim.telemetry();
    let step = samples.len().div_ceil(MAX_TRAIL_POINTS).max(1);
    let mut picked: Vec<_> = samples.iter().step_by(step).collect();
    if let Some(last) = samples.last()
        && (samples.len() - 1) % step != 0
    {
        picked.push(last);
    }
    let mut points: Vec<_> = picked.iter().map(|s| s.state.p).collect();
    points.push(sim.state().p);
    let vmax = picked
        .iter()
        .map(|s| s.state.v.norm())
        .fold(0.1_f64, f64::max);
    let mut colors: Vec<_> = picked
        .iter()
        .map(|s| match coloring {
            TrailColor::Speed => palette::ramp(s.state.v.norm() / vmax),
            TrailColor::Error => palette::ramp(s.position_error_m / 0.5),
        })
        .collect();
    colors.push(*colors.last().unwrap_or(&palette::ramp(0.0)));
    Polyline {
        points,
        color: palette::ramp(0.0),
        vertex_colors: Some(colors),
        width_px: 3.0,
    }
}

//! Flights of the planner alone (perfect tracking) and benchmark problem A.

use nalgebra::Vector3;

use super::{MpcPlanner, Progress};
use crate::dynamics::State;
use crate::planning::config::PlannerConfig;
use crate::trajectory::{FlatOutput, ReferenceSource};
use crate::world::{Obstacle, World};

/// A flight with perfect tracking: the vehicle is wherever the reference is.
#[derive(Clone, Debug)]
pub struct PlannerOnlyFlight {
    /// Reference samples `(t, flat output)` every `dt_s`.
    pub samples: Vec<(f64, FlatOutput)>,
    /// How it ended.
    pub progress: Progress,
    /// Sim time when the planner finished, s (`None` if it ran out of time).
    pub finished_s: Option<f64>,
}

/// Fly `planner` with perfect tracking, sampling its reference every `dt_s` until it
/// finishes (goal reached or stopped; then until its last plan is at rest) or `max_s`.
pub fn fly_planner_only(planner: &mut MpcPlanner, dt_s: f64, max_s: f64) -> PlannerOnlyFlight {
    let mut samples = Vec::new();
    let mut state = State::at_rest(planner.plan_at(0.0).start_position());
    let mut finished_s = None;
    let mut i = 0u64;
    loop {
        let t = i as f64 * dt_s;
        if t > max_s + 1e-9 {
            break;
        }
        let r = planner.reference(t, &state);
        state.p = r.p;
        state.v = r.v;
        samples.push((t, r));
        if planner.finished() && finished_s.is_none() {
            finished_s = Some(t);
        }
        if let Some(tf) = finished_s {
            let end = planner.plans().last().map_or(tf, |p| p.end_s());
            if t >= end {
                break;
            }
        }
        i += 1;
    }
    PlannerOnlyFlight {
        samples,
        progress: planner.progress().clone(),
        finished_s,
    }
}

/// Benchmark problem A (`docs/benchmark-problem-a.md`): its planner settings, world, start,
/// goal and the obstacle margin (used as the collision radius).
pub fn benchmark_problem_a() -> (PlannerConfig, World, Vector3<f64>, Vector3<f64>, f64) {
    use crate::world::{Axis, Shape};
    let cfg = PlannerConfig {
        horizon_s: 3.0,
        steps: 30,
        sensing_radius_m: f64::INFINITY,
        solve_budget_s: 0.0,
        replan_period_s: 0.1,
        position_weight: 1.0,
        snap_weight: 1e-3,
        terminal_weight: 0.0,
        terminal_normalised: false,
        max_velocity_mps: 3.0,
        max_acceleration_mps2: 5.0,
        max_jerk_mps3: 20.0,
        max_snap_mps4: 100.0,
        goal_tolerance_m: 0.1,
        constraint_margin_m: 0.0,
        guidance: false,
        activation_distance_m: 0.6,
        solver_equilibrate: false,
        ..PlannerConfig::default()
    };
    let cyl = |x: f64, y: f64| Obstacle {
        center: Vector3::new(x, y, 0.0),
        shape: Shape::Cylinder {
            axis: Axis::Z,
            radius: 0.8,
            half_length: None,
        },
    };
    let world = World {
        bounds_min: Vector3::new(-10.0, -10.0, -10.0),
        bounds_max: Vector3::new(20.0, 10.0, 10.0),
        obstacles: vec![
            cyl(3.0, 0.2),
            cyl(5.5, -0.5),
            cyl(7.5, 0.4),
            Obstacle {
                center: Vector3::new(4.5, 1.5, 1.5),
                shape: Shape::Ellipsoid {
                    semi_axes: Vector3::new(1.0, 0.7, 0.7),
                },
            },
        ],
    };
    (
        cfg,
        world,
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(10.0, 0.0, 1.0),
        0.25,
    )
}

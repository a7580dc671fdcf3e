//! Where the tracking reference comes from each controller step: a fixed trajectory, or a
//! planner that replans while flying. The simulation only sees this trait.

use nalgebra::Vector3;
use serde::Serialize;

use super::{FlatOutput, Trajectory};
use crate::dynamics::State;

/// What a planner shows of itself for drawing: the current plan and what it knows.
#[derive(Clone, Debug, Default)]
pub struct PlanPreview {
    /// Planned knots (positions), world frame, m.
    pub knots: Vec<Vector3<f64>>,
    /// The plan's continuous curve, sampled densely, m.
    pub curve: Vec<Vector3<f64>>,
    /// Sensing radius around the vehicle, m (`f64::INFINITY` when everything is known).
    pub sensing_radius_m: f64,
    /// For each obstacle of the world, whether the planner has sensed it.
    pub known_obstacles: Vec<bool>,
    /// Intermediate goal given by the global guidance, if one is active.
    pub guidance_goal: Option<Vector3<f64>>,
    /// Global guidance path, if any, m.
    pub guidance_path: Vec<Vector3<f64>>,
    /// Radius of the tracking tube around the plan (0: none), m.
    pub tube_radius_m: f64,
    /// The plan's states and inputs over its horizon, with the limits it was planned under.
    pub profile: PlanProfile,
}

/// The limits a plan was planned under (after the tracking tube shrank them); a limit the
/// plan's model does not have is `None`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanLimits {
    /// Per-axis speed limit, m/s.
    pub velocity_mps: f64,
    /// Per-axis horizontal / vertical acceleration limits, m/s² (formulation 1).
    pub acceleration_mps2: Option<(f64, f64)>,
    /// Per-axis jerk limit, m/s³ (formulation 1).
    pub jerk_mps3: Option<f64>,
    /// Per-axis snap limit, m/s⁴ (formulation 1).
    pub snap_mps4: Option<f64>,
    /// The thrust range a plan may use, N (formulation 2).
    pub thrust_n: Option<(f64, f64)>,
    /// The body moment limits a plan may use, per axis, N·m (formulation 2).
    pub moment_nm: Option<[f64; 3]>,
}

/// A plan sampled over its horizon: time from the plan's start and, per sample, the
/// quantities its model is limited in: velocity, acceleration, jerk and snap for a chain
/// of integrators; velocity, thrust and body moments for a rigid-body plan (the other
/// series empty). In `f32`: a flight's history keeps one per plan, and these are for
/// drawing. Empty without a plan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanProfile {
    /// Time since the plan's first knot, s.
    pub t_s: Vec<f32>,
    /// Velocity, world frame, m/s.
    pub v: Vec<[f32; 3]>,
    /// Acceleration, m/s² (formulation 1).
    pub a: Vec<[f32; 3]>,
    /// Jerk, m/s³ (formulation 1).
    pub j: Vec<[f32; 3]>,
    /// Snap, m/s⁴ (formulation 1).
    pub s: Vec<[f32; 3]>,
    /// Planned collective thrust, N (formulation 2).
    pub thrust_n: Vec<f32>,
    /// Planned body moment, N·m (formulation 2).
    pub moment_nm: Vec<[f32; 3]>,
    /// The limits the plan keeps.
    pub limits: PlanLimits,
}

/// Counters and timings of a replanning source, for the run summary.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PlannerStats {
    /// Number of replans attempted.
    pub replans: usize,
    /// Solves that failed or were infeasible (the old plan was kept).
    pub failed_solves: usize,
    /// Solves that overran their budget (the old plan was kept).
    pub late_solves: usize,
    /// Wall time of every solve, ms.
    pub solve_ms: Vec<f64>,
    /// Sim time at which each solve of `solve_ms` was made, s.
    pub solve_t_s: Vec<f64>,
    /// Interior-point iterations of every solve (summed over SCP/SQP iterations).
    pub qp_iterations: Vec<usize>,
    /// Set when the planner gave up or stopped safely, with the reason.
    pub stop_reason: Option<String>,
    /// Radius of the tracking tube the plans keep clear (0: none), m.
    pub tube_radius_m: f64,
    /// Stalls the planner escaped from along the guidance path (escapes started).
    pub stall_escapes: usize,
    /// Set when the planner stopped because no path to the goal exists through the
    /// obstacles it knows (a simulated flight then ends with the stop reason "goal unreachable").
    pub goal_unreachable: bool,
}

/// A source of the tracking reference.
pub trait ReferenceSource: Send {
    /// The reference at sim time `t_s`, given the (perfectly estimated) state. Called once per
    /// controller step, with non-decreasing `t_s`.
    fn reference(&mut self, t_s: f64, state: &State) -> FlatOutput;
    /// Total duration for fixed trajectories; `None` for planners (they run until the goal).
    fn duration(&self) -> Option<f64>;
    /// The current plan for drawing, if this is a planner.
    fn preview(&self) -> Option<PlanPreview> {
        None
    }
    /// Counters and timings, if this is a planner.
    fn stats(&self) -> Option<PlannerStats> {
        None
    }
    /// A counter that changes whenever [`ReferenceSource::preview`] may have changed
    /// (a planner's replan count); constant for fixed trajectories.
    fn revision(&self) -> u64 {
        0
    }
    /// Whether a planner has given up (it holds its last plan, which ends at rest).
    fn stopped(&self) -> bool {
        false
    }
    /// A copy in the same state, which gives the same references from here on (for
    /// snapshots of a flight); `None` when this source cannot be copied.
    fn clone_source(&self) -> Option<Box<dyn ReferenceSource>> {
        None
    }
}

/// A fixed trajectory as a reference source (shared: a trajectory is immutable).
#[derive(Clone)]
pub struct FixedTrajectory(pub std::sync::Arc<dyn Trajectory>);

impl ReferenceSource for FixedTrajectory {
    fn reference(&mut self, t_s: f64, _state: &State) -> FlatOutput {
        self.0.sample(t_s)
    }
    fn duration(&self) -> Option<f64> {
        Some(self.0.duration())
    }
    fn clone_source(&self) -> Option<Box<dyn ReferenceSource>> {
        Some(Box::new(self.clone()))
    }
}

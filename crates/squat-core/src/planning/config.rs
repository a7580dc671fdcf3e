//! [`PlannerConfig`]: the `[planner]` table of a scenario. Every field has a default equal
//! to seed 000's value, so `[planner] kind = "mpc"` alone flies the seed's planner.

use serde::{Deserialize, Serialize};

/// Which planner a scenario uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// Receding-horizon MPC over a chain of integrators with sequential convex programming.
    #[default]
    Mpc,
}

/// The MPC's prediction model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PlannerModel {
    /// Seed 000's formulation 1: a chain of integrators per axis, input snap.
    #[default]
    Integrator,
    /// Seed 000's formulation 2: the quaternion rigid body with inputs thrust and body
    /// moment, solved by SQP ([`crate::planning::quadrotor`]). Its input limits are the
    /// vehicle's thrust and moment limits; `max_acceleration_mps2`, `max_jerk_mps3`,
    /// `max_snap_mps4` and `snap_weight` do not apply to it.
    Quadrotor,
}

/// Configuration of the receding-horizon planner (`[planner]`).
///
/// Cost of one plan with knots `k = 0..N` and step `dt = horizon_s / steps`:
/// `J = position_weight Σ_{k=1..N} ‖p_k − g‖² + snap_weight Σ_{k=0..N−1} ‖s_k‖²
///      + terminal_weight ‖p_N − g‖² / d`,
/// where `g` is the (intermediate) goal and `d` is `max(1 m, ‖p_0 − g‖)` when
/// `terminal_normalised` is true and 1 m otherwise. Seed 000's `Σ‖s‖²dt + 1e5‖p_N − g‖² /
/// (2‖p_0 − g‖)` is `snap_weight = dt = 0.2`, `terminal_weight = 5e4`.
///
/// Timing: a replan starts every `replan_period_s` of sim time; it plans from the state the
/// current plan reaches `solve_budget_s` later, and the new plan takes over at that time.
/// Whether a solve is "late" is decided by its measured wall time, but a late plan is only
/// discarded when `enforce_wall_budget` is true: by default a flight is bit-for-bit
/// deterministic for the same scenario and flags (wall time is measured and reported in
/// `late_solves`, never acted on). A zero budget models instantaneous solves (benchmark
/// A): the plan starts from the current plan's state at the replan time, and a solve
/// counts as late only past the replan period.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Planner family; only `"mpc"`.
    pub kind: PlannerKind,
    /// Prediction model; only `"integrator"`.
    pub model: PlannerModel,
    /// Horizon length, s.
    pub horizon_s: f64,
    /// Number of steps (knots after the start) in the horizon.
    pub steps: usize,
    /// Sensing radius, m: only obstacles intersecting this sphere around the vehicle become
    /// known (and stay known). `inf` knows the whole world.
    pub sensing_radius_m: f64,
    /// Solve budget, s: each plan starts this far ahead on the current plan.
    pub solve_budget_s: f64,
    /// Replan period, s of sim time.
    pub replan_period_s: f64,
    /// Discard plans whose measured wall time exceeds `solve_budget_s` (makes flights depend
    /// on the machine; off by default).
    pub enforce_wall_budget: bool,
    /// Weight of the stage position cost Σ‖p_k − g‖², 1/m².
    pub position_weight: f64,
    /// Weight of the snap cost Σ‖s_k‖².
    pub snap_weight: f64,
    /// Weight of the terminal position cost.
    pub terminal_weight: f64,
    /// Divide the terminal cost by the distance from the plan's start to the goal (≥ 1 m).
    pub terminal_normalised: bool,
    /// Per-axis speed limit, m/s.
    pub max_velocity_mps: f64,
    /// Per-axis acceleration limit, m/s².
    pub max_acceleration_mps2: f64,
    /// Vertical acceleration limit, m/s² (left out: `max_acceleration_mps2`; a larger value
    /// is capped by it). Climbing takes thrust on top of the weight, so the thrust limits
    /// allow less vertically than sideways.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_vertical_acceleration_mps2: Option<f64>,
    /// Per-axis jerk limit, m/s³.
    pub max_jerk_mps3: f64,
    /// Per-axis snap limit, m/s⁴.
    pub max_snap_mps4: f64,
    /// The flight ends when the reference is within this distance of the goal, at rest.
    pub goal_tolerance_m: f64,
    /// Extra clearance kept from the inflated obstacles by every constraint, m.
    pub constraint_margin_m: f64,
    /// Obstacles whose inflated surface is within this distance of a knot of the previous
    /// iterate get a tangent half-space at that knot, m.
    pub activation_distance_m: f64,
    /// Limits used by more than this fraction in the first guess enter the QP from the
    /// start; the rest only once a solution breaks them (0 = always all of them).
    pub bound_activation: f64,
    /// Maximum sequential-convex-programming iterations (QPs) per replan.
    pub scp_max_iterations: usize,
    /// SCP stops when, at every nearly active obstacle constraint, the tangent plane of the
    /// last linearisation is within this distance of the true surface distance, m.
    pub scp_tolerance_m: f64,
    /// Points checked inside every step of the continuous plan (0 = knots only).
    pub subknot_samples: usize,
    /// Sub-knot points where the warm start passes closer than this to an inflated
    /// obstacle get a tangent half-space in the first QP, m.
    pub subknot_activation_m: f64,
    /// Clarabel's feasibility tolerance (primal and dual residuals, relative to the QP
    /// data's norms): how far a plan may break a linearised constraint, so it stays tight
    /// against the 1–3 cm constraint margins.
    pub solver_tolerance: f64,
    /// Clarabel's duality-gap tolerance (absolute and relative): how close a plan's cost
    /// must be to the QP's optimum. The default equals `solver_tolerance`. Looser gaps save
    /// interior-point iterations: `scenarios/bench_mpc.toml` takes 1e-3 (benchmark A: 7 → 4
    /// iterations per replan, about 15 % of the replan time), with the second attempt at
    /// `solver_retry_gap_tolerance` for a replan left unsafe. It is not the default: on the
    /// forest (equilibrated QPs, sensing cones) one of seeds 0–19 (seed 5) then stalls at
    /// 12.7 s on QPs that are infeasible at any gap. A cold plan compared with the
    /// reference solvers' cost needs the tight gap (with 1e-3 it is 0.03–0.2 off 1726.34).
    /// For formulation 2 see `sqp_solver_gap_tolerance`.
    pub solver_gap_tolerance: f64,
    /// Duality gap of formulation 1's second attempt at a replan whose SCP found no plan
    /// that passes the continuous check at `solver_gap_tolerance` (no second attempt when it
    /// is not tighter than that).
    pub solver_retry_gap_tolerance: f64,
    /// Clarabel's iteration limit per QP.
    pub solver_max_iterations: u32,
    /// Clarabel's iterative refinement of the KKT solves (off: faster, and these QPs are
    /// well scaled; a failed solve keeps the previous plan anyway).
    pub solver_iterative_refinement: bool,
    /// Clarabel's Ruiz equilibration of the QP data. Needed by the seed's weights (a large
    /// distance-normalised terminal weight and the sensing cones); benchmark A's QP is well
    /// scaled and solves in about 30 % fewer iterations without it.
    pub solver_equilibrate: bool,
    /// Use the global guidance path when the plan stalls.
    pub guidance: bool,
    /// Seed the SCP of a plan that starts from the initial hover (no plan accepted yet) with
    /// the guidance path over the known obstacles instead of the hover itself; this picks
    /// the shortest way around what is in front.
    pub guided_cold_start: bool,
    /// Cell size of the guidance grid, m.
    pub guidance_cell_m: f64,
    /// Replans without progress that trigger the guidance.
    pub stall_replans: usize,
    /// Progress (decrease of the best distance to the goal) that counts, m.
    pub stall_progress_m: f64,
    /// Time the plan starts may stay within `stall_progress_m` of each other, with the
    /// guidance on, before the planner escapes the stall: it then follows the guidance path
    /// only as far as it sees along it, until it is nearer the goal than before the stall
    /// (at least `stall_replans` replans), s.
    pub stall_escape_s: f64,
    /// `model = "quadrotor"`: weight K_f of Σ f_B², 1/N² (seed 000: 0.01).
    pub thrust_weight: f64,
    /// `model = "quadrotor"`: weight K_M of Σ ‖M_B‖², 1/(N·m)² (seed 000: 20).
    pub moment_weight: f64,
    /// `model = "quadrotor"`: weight R_f of Σ (f_k − f_{k−1})², the jump of the thrust from
    /// one step to the next and from the input flown to a new plan's first, 1/N² (seed 000:
    /// 0). Under a wind, a thrust jump turns the attitude the position loop asks for.
    pub sqp_thrust_rate_weight: f64,
    /// `model = "quadrotor"`: weight R_M of Σ ‖M_k − M_{k−1}‖², likewise, 1/(N·m)² (seed
    /// 000: 0).
    pub sqp_moment_rate_weight: f64,
    /// `model = "quadrotor"`: RK4 steps per horizon step of the prediction model.
    pub model_substeps: usize,
    /// `model = "quadrotor"`: SQP iterations (QPs) per replan, warm-started from the
    /// shifted plan.
    pub sqp_max_iterations: usize,
    /// `model = "quadrotor"`: SQP iterations of the first plan (cold start from hover).
    pub sqp_first_iterations: usize,
    /// `model = "quadrotor"`: SQP iterations of a replan while the planner is stuck (the
    /// guidance is on and the plans' starts have not moved for `stall_replans` replans);
    /// the default equals `sqp_first_iterations`' default.
    pub sqp_stuck_iterations: usize,
    /// `model = "quadrotor"`: clarabel's gap and feasibility tolerance for the SQP's QPs
    /// (each QP only gives a step direction, so it needs less accuracy than formulation 1's).
    pub sqp_solver_tolerance: f64,
    /// `model = "quadrotor"`: clarabel's duality-gap tolerance for the SQP's QPs; the
    /// default equals `sqp_solver_tolerance`. A looser gap saves interior-point iterations
    /// (forest seed 3's warm replans: 24 at 1e-5, 22 at 1e-4, 20 at 1e-3); a replan it
    /// leaves without a plan that passes the dense check is solved again at
    /// `sqp_solver_retry_gap_tolerance`. The forest takes 1e-4 with the retry's check
    /// margin (`sqp_retry_check_margin_m`): 1e-3 alone gives one collision in seeds 0–19
    /// (seed 13, −0.5 mm: its plans ride the keep-out), and with the margin it leaves seed
    /// 47 in a pocket the guidance finds no way out of. The price of 1e-4: forest seeds 14
    /// and 19 in wind clip the moment for 0.05–0.1 % of their steps (none at 1e-5).
    pub sqp_solver_gap_tolerance: f64,
    /// `model = "quadrotor"`: duality gap of the second SQP attempt at a replan whose first
    /// attempt (at `sqp_solver_gap_tolerance`) found no plan that passes the dense check (no
    /// second attempt when it is not tighter than that).
    pub sqp_solver_retry_gap_tolerance: f64,
    /// `model = "quadrotor"`: clearance beyond the collision radius that a plan of the
    /// loose-gap attempt must keep from the known obstacles to be flown, m; a replan
    /// without one is solved again at `sqp_solver_retry_gap_tolerance`, whose plans need
    /// only the keep-out itself. Only used when the retry gap is tighter. Forest seeds
    /// 0–99 with gap 1e-4 and 5 mm (the tracking error without disturbance): closest pass
    /// 5 mm with no disturbance (main at gap 1e-5: 0.36 mm); planner-only at gap 1e-3,
    /// seeds 0, 5, 13, 14, 21: 0–7 retried replans per flight.
    pub sqp_retry_check_margin_m: f64,
    /// `model = "quadrotor"`: obstacles, bounds and the sensing sphere closer than this to
    /// a point of the SQP's iterate get a linearised constraint there, m (its iterates move
    /// further per iteration than formulation 1's, so it looks further).
    pub sqp_activation_distance_m: f64,
    /// `model = "quadrotor"`: yaw every plan ends at, rad; left out, the terminal yaw is free
    /// (only level attitude, v = 0 and ω = 0 are imposed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terminal_yaw_rad: Option<f64>,
    /// `model = "quadrotor"`: thrust kept free for the tracking feedback at both ends of the
    /// vehicle's thrust range, as a fraction of its weight (a plan may use
    /// `[thrust_min + h·m·g, thrust_max − h·m·g]`; seed 000: 0, the whole range).
    pub plan_thrust_headroom: f64,
    /// `model = "quadrotor"`: fraction of the vehicle's moment limits a plan may use; the
    /// rest is the attitude feedback's (seed 000: 1, the whole range; under a tracking tube
    /// at most [`crate::planning::quadrotor::PLAN_MOMENT_HEADROOM`]).
    pub plan_moment_fraction: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            kind: PlannerKind::Mpc,
            model: PlannerModel::Integrator,
            horizon_s: 3.0,
            steps: 15,
            sensing_radius_m: 5.0,
            solve_budget_s: 0.5,
            replan_period_s: 0.5,
            enforce_wall_budget: false,
            position_weight: 0.0,
            snap_weight: 0.2,
            terminal_weight: 5e4,
            terminal_normalised: true,
            max_velocity_mps: 3.0,
            max_acceleration_mps2: 2.0,
            max_vertical_acceleration_mps2: None,
            max_jerk_mps3: 10.0,
            max_snap_mps4: 300.0,
            goal_tolerance_m: 0.2,
            constraint_margin_m: 0.01,
            activation_distance_m: 1.0,
            bound_activation: 0.5,
            scp_max_iterations: 8,
            scp_tolerance_m: 0.01,
            subknot_samples: 6,
            subknot_activation_m: 0.05,
            solver_tolerance: 1e-6,
            solver_gap_tolerance: 1e-6,
            solver_retry_gap_tolerance: 1e-6,
            solver_max_iterations: 100,
            solver_iterative_refinement: false,
            solver_equilibrate: true,
            guidance: true,
            guided_cold_start: true,
            guidance_cell_m: 0.5,
            stall_replans: 6,
            stall_progress_m: 0.5,
            stall_escape_s: 2.0,
            thrust_weight: 0.01,
            moment_weight: 20.0,
            sqp_thrust_rate_weight: 0.0,
            sqp_moment_rate_weight: 0.0,
            model_substeps: 1,
            sqp_max_iterations: 2,
            sqp_solver_tolerance: 1e-5,
            sqp_solver_gap_tolerance: 1e-5,
            sqp_solver_retry_gap_tolerance: 1e-5,
            sqp_retry_check_margin_m: 0.0,
            sqp_activation_distance_m: 1.5,
            terminal_yaw_rad: None,
            sqp_first_iterations: 12,
            sqp_stuck_iterations: 12,
            plan_thrust_headroom: 0.0,
            plan_moment_fraction: 1.0,
        }
    }
}

impl PlannerConfig {
    /// Step of the horizon, s.
    pub fn dt_s(&self) -> f64 {
        self.horizon_s / self.steps as f64
    }

    /// The vertical acceleration limit in force, m/s².
    pub fn vertical_acceleration_mps2(&self) -> f64 {
        self.max_vertical_acceleration_mps2
            .map_or(self.max_acceleration_mps2, |a| {
                a.min(self.max_acceleration_mps2)
            })
    }

    /// Limit of derivative `order` (1 = v, 2 = a, 3 = j, 4 = s) on axis `ax` (2 = z).
    pub fn limit(&self, order: usize, ax: usize) -> f64 {
        match order {
            1 => self.max_velocity_mps,
            2 if ax == 2 => self.vertical_acceleration_mps2(),
            2 => self.max_acceleration_mps2,
            3 => self.max_jerk_mps3,
            _ => self.max_snap_mps4,
        }
    }

    /// Check every value; each error names its key (`planner.steps must be ≥ 1`).
    pub fn validate(&self) -> Result<(), Vec<String>> {
        let mut errs = Vec::new();
        let mut positive = |key: &str, v: f64| {
            if v.is_nan() || v <= 0.0 {
                errs.push(format!("planner.{key} must be > 0 (got {v})"));
            }
        };
        positive("horizon_s", self.horizon_s);
        positive("sensing_radius_m", self.sensing_radius_m);
        positive("replan_period_s", self.replan_period_s);
        positive("max_velocity_mps", self.max_velocity_mps);
        positive("max_acceleration_mps2", self.max_acceleration_mps2);
        positive("max_jerk_mps3", self.max_jerk_mps3);
        positive("max_snap_mps4", self.max_snap_mps4);
        positive("goal_tolerance_m", self.goal_tolerance_m);
        if let Some(a) = self.max_vertical_acceleration_mps2 {
            positive("max_vertical_acceleration_mps2", a);
        }
        positive("scp_tolerance_m", self.scp_tolerance_m);
        positive("solver_tolerance", self.solver_tolerance);
        positive("sqp_solver_tolerance", self.sqp_solver_tolerance);
        positive("solver_gap_tolerance", self.solver_gap_tolerance);
        positive("sqp_solver_gap_tolerance", self.sqp_solver_gap_tolerance);
        positive(
            "sqp_solver_retry_gap_tolerance",
            self.sqp_solver_retry_gap_tolerance,
        );
        positive(
            "solver_retry_gap_tolerance",
            self.solver_retry_gap_tolerance,
        );
        positive("guidance_cell_m", self.guidance_cell_m);
        positive("stall_escape_s", self.stall_escape_s);
        let mut finite = |key: &str, v: f64, allow_inf: bool| {
            if v.is_nan() || (!allow_inf && v.is_infinite()) {
                errs.push(format!("planner.{key} must be finite (got {v})"));
            }
        };
        finite("horizon_s", self.horizon_s, false);
        finite("sensing_radius_m", self.sensing_radius_m, true);
        finite("replan_period_s", self.replan_period_s, false);
        finite("solve_budget_s", self.solve_budget_s, false);
        finite("stall_escape_s", self.stall_escape_s, false);
        for (key, v) in [
            ("max_velocity_mps", self.max_velocity_mps),
            ("max_acceleration_mps2", self.max_acceleration_mps2),
            ("max_jerk_mps3", self.max_jerk_mps3),
            ("max_snap_mps4", self.max_snap_mps4),
            (
                "max_vertical_acceleration_mps2",
                self.max_vertical_acceleration_mps2.unwrap_or(1.0),
            ),
        ] {
            finite(key, v, false);
        }
        let mut nonneg = |key: &str, v: f64| {
            if v.is_nan() || v < 0.0 || v.is_infinite() {
                errs.push(format!("planner.{key} must be ≥ 0 and finite (got {v})"));
            }
        };
        nonneg("solve_budget_s", self.solve_budget_s);
        nonneg("position_weight", self.position_weight);
        nonneg("snap_weight", self.snap_weight);
        nonneg("terminal_weight", self.terminal_weight);
        nonneg("constraint_margin_m", self.constraint_margin_m);
        nonneg("activation_distance_m", self.activation_distance_m);
        nonneg("stall_progress_m", self.stall_progress_m);
        nonneg("bound_activation", self.bound_activation);
        nonneg("subknot_activation_m", self.subknot_activation_m);
        nonneg("thrust_weight", self.thrust_weight);
        nonneg("moment_weight", self.moment_weight);
        nonneg("sqp_thrust_rate_weight", self.sqp_thrust_rate_weight);
        nonneg("sqp_moment_rate_weight", self.sqp_moment_rate_weight);
        nonneg("sqp_activation_distance_m", self.sqp_activation_distance_m);
        nonneg("sqp_retry_check_margin_m", self.sqp_retry_check_margin_m);
        if !(0.0..0.5).contains(&self.plan_thrust_headroom) {
            errs.push(format!(
                "planner.plan_thrust_headroom must be in [0, 0.5) (got {})",
                self.plan_thrust_headroom
            ));
        }
        if !(self.plan_moment_fraction > 0.0 && self.plan_moment_fraction <= 1.0) {
            errs.push(format!(
                "planner.plan_moment_fraction must be in (0, 1] (got {})",
                self.plan_moment_fraction
            ));
        }
        if let Some(y) = self.terminal_yaw_rad
            && !y.is_finite()
        {
            errs.push(format!("planner.terminal_yaw_rad must be finite (got {y})"));
        }
        for (key, v) in [
            ("model_substeps", self.model_substeps),
            ("sqp_max_iterations", self.sqp_max_iterations),
            ("sqp_first_iterations", self.sqp_first_iterations),
            ("sqp_stuck_iterations", self.sqp_stuck_iterations),
        ] {
            if v < 1 {
                errs.push(format!("planner.{key} must be ≥ 1"));
            }
        }
        if self.steps < 1 {
            errs.push("planner.steps must be ≥ 1".to_string());
        }
        if self.scp_max_iterations < 1 {
            errs.push("planner.scp_max_iterations must be ≥ 1".to_string());
        }
        if self.solver_max_iterations < 1 {
            errs.push("planner.solver_max_iterations must be ≥ 1".to_string());
        }
        if self.stall_replans < 1 {
            errs.push("planner.stall_replans must be ≥ 1".to_string());
        }
        if self.position_weight == 0.0 && self.terminal_weight == 0.0 {
            errs.push(
                "planner.position_weight and planner.terminal_weight cannot both be 0 (nothing pulls towards the goal)"
                    .to_string(),
            );
        }
        if self.steps >= 1 && self.horizon_s > 0.0 && self.solve_budget_s >= self.horizon_s {
            errs.push(format!(
                "planner.solve_budget_s ({}) must be shorter than planner.horizon_s ({})",
                self.solve_budget_s, self.horizon_s
            ));
        }
        if errs.is_empty() { Ok(()) } else { Err(errs) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_seed_000_and_valid() {
        let c = PlannerConfig::default();
        assert_eq!(c.steps, 15);
        assert_eq!(c.horizon_s, 3.0);
        assert_eq!(c.max_snap_mps4, 300.0);
        assert!((c.dt_s() - 0.2).abs() < 1e-15);
        c.validate().unwrap();
    }

    #[test]
    fn bad_values_name_their_key() {
        let c = PlannerConfig {
            steps: 0,
            max_jerk_mps3: -1.0,
            solver_retry_gap_tolerance: f64::NAN,
            sqp_solver_retry_gap_tolerance: 0.0,
            sqp_retry_check_margin_m: -0.01,
            sqp_stuck_iterations: 0,
            ..Default::default()
        };
        let e = c.validate().unwrap_err();
        for start in [
            "planner.sqp_solver_retry_gap_tolerance must be > 0",
            "planner.sqp_retry_check_margin_m must be",
            "planner.steps must be ≥ 1",
            "planner.solver_retry_gap_tolerance must be > 0",
            "planner.max_jerk_mps3 must be > 0",
            "planner.sqp_stuck_iterations must be ≥ 1",
        ] {
            assert!(e.iter().any(|m| m.starts_with(start)), "{start}: {e:?}");
        }
    }

    #[test]
    fn toml_rejects_unknown_keys_and_fills_defaults() {
        let c: PlannerConfig =
            toml::from_str("kind = \"mpc\"\nsteps = 30\nsensing_radius_m = inf").unwrap();
        assert_eq!(c.steps, 30);
        assert!(c.sensing_radius_m.is_infinite());
        assert_eq!(c.horizon_s, 3.0);
        assert!(toml::from_str::<PlannerConfig>("stepz = 3").is_err());
        assert!(toml::from_str::<PlannerConfig>("model = \"full\"").is_err());
    }

    #[test]
    fn quadrotor_model_parses_with_seed_000_weights() {
        let c: PlannerConfig = toml::from_str("model = \"quadrotor\"").unwrap();
        assert_eq!(c.model, PlannerModel::Quadrotor);
        assert_eq!((c.thrust_weight, c.moment_weight), (0.01, 20.0));
        c.validate().unwrap();
        let bad = PlannerConfig {
            model_substeps: 0,
            ..c
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .iter()
                .any(|m| m == "planner.model_substeps must be ≥ 1")
        );
    }
}

//! Sequential quadratic programming over the full quadrotor dynamics (seed 000,
//! formulation 2), one clarabel QP per iteration.
//!
//! Problem, for knots `k = 0..N` with step `dt` and inputs `u_k = (f_k, M_k)`:
//! ```text
//! min  Σ_{k<N} (K_f f_k² + K_M ‖M_k‖² + R_f (f_k − f_{k−1})² + R_M ‖M_k − M_{k−1}‖²)
//!      + K_p Σ_{k=1..N} ‖p_k − g‖² + W ‖p_N − g‖²
//! s.t. x_{k+1} = F(x_k, u_k)        (RK4, `substeps` steps per dt)
//!      u_min ≤ u_k ≤ u_max          (thrust and moment limits of the vehicle)
//!      v_N = 0, z_b(q_N) = e₃ (level; yaw free, or ψ_N given), ω_N = 0
//!      sd(p, obstacle) ≥ r, flight bounds, sensing ball, |v_i| ≤ v_max  (soft, exact penalty)
//! ```
//! with `W = terminal_weight / max(1 m, ‖p_0 − g‖)` when normalised (seed 000:
//! `1e5 / 2 = 5e4`). The input-rate weights `R_f`, `R_M` (seed 000: 0) price the jump
//! between consecutive inputs, `u_{−1}` being the input flown just before the plan starts
//! ([`SqpProblem::previous_input`]; no `k = 0` term without one): a jump of the thrust
//! turns the attitude the position feedback asks for (a fixed wind correction tilts the
//! thrust more when the thrust is small), a jump the attitude loop can only follow with
//! more moment than the plan leaves it.
//!
//! Method (a Gauss–Newton SQP; with `max_iterations` 1–2 per replan, a real-time iteration
//! scheme). Iterates are rollouts of the input sequence from the start, so they satisfy the
//! dynamics exactly and the quaternion stays on its manifold (RK4 plus renormalisation; all
//! increments live in the tangent space, `q ← q ⊗ exp(δθ/2)`). Each iteration:
//! 1. linearises the RK4 map about the iterate in tangent coordinates (analytic Jacobians,
//!    [`super::model`]), and the constraints at every knot, every RK4 sub-step point and
//!    every point a dense check found in violation: obstacles by the supporting half-space
//!    of the obstacle offset by the collision radius at the projection of the iterate's
//!    point, bounds and sensing ball by their tangent planes, speed per axis;
//! 2. solves one sparse QP with clarabel in the variables `(δu_k, δx_{k+1})` ordered by time
//!    step (banded KKT): exact Hessian of the quadratic cost plus a small Levenberg term,
//!    linearised dynamics and terminal conditions as equalities, input limits intersected
//!    with a trust region on δu, a trust region on every knot's δθ, constraints the iterate
//!    meets as hard rows and those it breaks with slacks priced μ_c (s + κ s²/2) (an exact
//!    penalty, so a newly sensed obstacle cannot make the QP infeasible);
//! 3. rolls the step out under a time-varying LQR about the QP's predicted states
//!    (`u = ū + α δu + K (x ⊟ (x̄ ⊞ α δx))`), which keeps the nonlinear trial close to the
//!    QP's prediction over the 3 s horizon, and backtracks on the exact-penalty merit
//!    `φ = J + μ_c V_soft + μ_T V_terminal` (V_soft = Σ (v + κ v²/2) over the violations,
//!    V_terminal the ℓ1 terminal residual) until `φ(α) ≤ φ(0) − 10⁻⁴ α Δ`, Δ the QP's
//!    predicted decrease (μ_c is `penalty` times the cost's gradient scale, μ_T ≥ 1.5 × the
//!    largest terminal multiplier). The δu trust radius grows after full steps and shrinks
//!    after short ones.
//!
//! Acceptance: a plan is returned only if a dense check (knots, sub-steps and
//! `check_samples` points inside each sub-step) finds its sphere clear of every known
//! obstacle, inside the bounds and sensing ball, under the speed limit, and at rest at its
//! end within the terminal tolerances. Otherwise the solve fails and the caller keeps its
//! old plan.

mod check;
mod linearise;
mod qp;
mod rollout;

use nalgebra::Vector3;

use super::model::{QuadModel, pack_input};
use super::plan::QuadPlan;
use crate::dynamics::{Input, State};
use crate::planning::config::PlannerConfig;
use crate::planning::sparse_qp::{QpSettings, QpWorkspace};
use crate::world::Obstacle;
use check::{Point, check, merit, points};
use linearise::{build_cuts, linearise};
use qp::solve_qp;
pub use rollout::warm_start;
use rollout::{clamp_input, feedback_rollout, lqr_gains};

/// The sensing ball, the flight bounds and the speed limit are imposed this much inside
/// (m, m/s), so that plans riding on them still pass the dense check against the true
/// values.
const INNER_MARGIN: f64 = 0.02;

/// Settings of the SQP (every field is a plain number; see the module docs for the cost).
#[derive(Clone, Debug, PartialEq)]
pub struct SqpConfig {
    /// Number of steps N.
    pub steps: usize,
    /// Step length, s.
    pub dt_s: f64,
    /// RK4 steps per horizon step.
    pub substeps: usize,
    /// Stage position weight K_p, 1/m².
    pub position_weight: f64,
    /// Thrust weight K_f, 1/N².
    pub thrust_weight: f64,
    /// Moment weight K_M, 1/(N·m)².
    pub moment_weight: f64,
    /// Thrust-rate weight R_f of Σ (f_k − f_{k−1})², 1/N².
    pub thrust_rate_weight: f64,
    /// Moment-rate weight R_M of Σ ‖M_k − M_{k−1}‖², 1/(N·m)².
    pub moment_rate_weight: f64,
    /// Terminal position weight (divided by the start's distance to the goal when
    /// `terminal_normalised`).
    pub terminal_weight: f64,
    /// Divide the terminal weight by `max(1 m, ‖p_0 − g‖)`.
    pub terminal_normalised: bool,
    /// Per-axis speed limit, m/s.
    pub max_velocity_mps: f64,
    /// Obstacles (and bounds, ball) closer than this to a point of the iterate get a
    /// linearised constraint there, m.
    pub activation_distance_m: f64,
    /// Clearance kept beyond the collision radius, m.
    pub constraint_margin_m: f64,
    /// Maximum SQP iterations (QPs).
    pub max_iterations: usize,
    /// Stop when the predicted decrease is below `tolerance × (1 + J)`.
    pub tolerance: f64,
    /// Penalty factor: the weight μ_c of soft-constraint violations (per m or m/s) is this
    /// times `1 + ‖∇J‖`, the gradient scale of the cost at the initial iterate.
    pub penalty: f64,
    /// Initial trust radius: every input increment is limited to this fraction of its range
    /// (grown after full steps, shrunk after short ones, within `[0.01, 1]`).
    pub trust_radius: f64,
    /// Levenberg regularisation added to the QP Hessian.
    pub regularisation: f64,
    /// Trust region on every knot's attitude increment δθ (per component), rad.
    pub attitude_trust_rad: f64,
    /// Extra points checked inside every RK4 sub-step.
    pub check_samples: usize,
    /// Clearance the dense check asks beyond the collision radius from known obstacles, m
    /// (0: the keep-out itself; see `Quadrotor::solve` for the loose-gap attempt's).
    pub check_margin_m: f64,
    /// Terminal speed tolerance, m/s.
    pub terminal_velocity_tol: f64,
    /// Terminal tilt tolerance (‖z_b − e₃‖ components), rad.
    pub terminal_tilt_tol: f64,
    /// Terminal body-rate tolerance, rad/s.
    pub terminal_rate_tol: f64,
    /// Terminal yaw (rad, shortest-arc-plus-yaw convention); `None` leaves it free. Its
    /// tolerance is `terminal_tilt_tol`.
    pub terminal_yaw_rad: Option<f64>,
    /// Clarabel's feasibility tolerance.
    pub solver_tolerance: f64,
    /// Clarabel's duality-gap tolerance.
    pub solver_gap_tolerance: f64,
    /// Clarabel's iteration limit.
    pub solver_max_iterations: u32,
    /// Clarabel's iterative refinement of the KKT solves.
    pub iterative_refinement: bool,
}

impl SqpConfig {
    /// The SQP settings of a `[planner]` table with `model = "quadrotor"`: its horizon,
    /// weights, speed limit, margin, `sqp_*` values and clarabel settings, and
    /// `sqp_first_iterations` (the first plan), `sqp_stuck_iterations` (a stuck planner's
    /// replans) or `sqp_max_iterations` iterations. `subknot_samples` points per step are
    /// checked (spread over the RK4 sub-steps).
    pub fn from_planner(cfg: &PlannerConfig, first_plan: bool, stuck: bool) -> Self {
        let substeps = cfg.model_substeps.max(1);
        Self {
            steps: cfg.steps,
            dt_s: cfg.dt_s(),
            substeps,
            position_weight: cfg.position_weight,
            thrust_weight: cfg.thrust_weight,
            moment_weight: cfg.moment_weight,
            thrust_rate_weight: cfg.sqp_thrust_rate_weight,
            moment_rate_weight: cfg.sqp_moment_rate_weight,
            terminal_weight: cfg.terminal_weight,
            terminal_normalised: cfg.terminal_normalised,
            max_velocity_mps: cfg.max_velocity_mps,
            activation_distance_m: cfg.sqp_activation_distance_m,
            constraint_margin_m: cfg.constraint_margin_m,
            max_iterations: if first_plan {
                cfg.sqp_first_iterations
            } else if stuck {
                cfg.sqp_stuck_iterations
            } else {
                cfg.sqp_max_iterations
            },
            check_samples: cfg.subknot_samples.div_ceil(substeps).max(1),
            solver_tolerance: cfg.sqp_solver_tolerance,
            solver_gap_tolerance: cfg.sqp_solver_gap_tolerance,
            solver_max_iterations: cfg.solver_max_iterations,
            iterative_refinement: cfg.solver_iterative_refinement,
            terminal_yaw_rad: cfg.terminal_yaw_rad,
            ..Self::default()
        }
    }
}

impl SqpConfig {
    /// Clarabel's settings for the SQP's QPs (with clarabel's default equilibration).
    pub fn qp_settings(&self) -> QpSettings {
        QpSettings {
            tolerance: self.solver_tolerance,
            gap_tolerance: self.solver_gap_tolerance,
            max_iterations: self.solver_max_iterations,
            iterative_refinement: self.iterative_refinement,
            equilibrate: true,
        }
    }
}

impl Default for SqpConfig {
    /// Seed 000's formulation 2: 3 s over 15 steps, K_f 0.01, K_M 20, terminal 1e5/2.
    fn default() -> Self {
        Self {
            steps: 15,
            dt_s: 0.2,
            substeps: 2,
            position_weight: 0.0,
            thrust_weight: 0.01,
            moment_weight: 20.0,
            thrust_rate_weight: 0.0,
            moment_rate_weight: 0.0,
            terminal_weight: 5e4,
            terminal_normalised: true,
            max_velocity_mps: 3.0,
            activation_distance_m: 1.5,
            constraint_margin_m: 1e-3,
            max_iterations: 6,
            tolerance: 1e-4,
            penalty: 10.0,
            trust_radius: 0.5,
            attitude_trust_rad: 0.1,
            regularisation: 1e-6,
            check_samples: 2,
            check_margin_m: 0.0,
            terminal_velocity_tol: 0.05,
            terminal_tilt_tol: 0.02,
            terminal_rate_tol: 0.05,
            terminal_yaw_rad: None,
            solver_tolerance: 1e-7,
            solver_gap_tolerance: 1e-7,
            solver_max_iterations: 100,
            iterative_refinement: false,
        }
    }
}

/// One replan's problem.
#[derive(Clone, Debug)]
pub struct SqpProblem<'a> {
    /// Prediction model (nominal vehicle).
    pub model: &'a QuadModel,
    /// Start state (full rigid-body state).
    pub start: State,
    /// Sim time of the start, s.
    pub t0_s: f64,
    /// Goal position, m.
    pub goal: Vector3<f64>,
    /// Known obstacles (true surfaces); the vehicle's sphere must clear them.
    pub obstacles: Vec<&'a Obstacle>,
    /// Collision radius: every point keeps at least this distance from every obstacle, m.
    pub radius_m: f64,
    /// Flight bounds shrunk by the collision radius `(min, max)`, m.
    pub bounds: (Vector3<f64>, Vector3<f64>),
    /// Sensing ball `(centre, radius)` the plan must stay in, if sensing is finite.
    pub ball: Option<(Vector3<f64>, f64)>,
    /// The input flown just before `t0_s` (the plan in hand's), which the input-rate cost
    /// joins the first input to; `None`: no cost on the first input's jump.
    pub previous_input: Option<Input>,
}

/// Why an SQP solve produced no plan.
#[derive(Clone, Debug, PartialEq)]
pub enum SqpFailure {
    /// Clarabel found a QP (primal) infeasible.
    Infeasible(String),
    /// Clarabel stopped without a solution (iterations, numerical trouble).
    Solver(String),
    /// No iterate passed the dense check (what the last one broke, and the QPs and
    /// interior-point iterations spent).
    Unsafe {
        /// What the last iterate broke.
        reason: String,
        /// QPs solved.
        qps: usize,
        /// Interior-point iterations summed over the QPs.
        iterations: usize,
    },
}

impl std::fmt::Display for SqpFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SqpFailure::Infeasible(s) => write!(f, "QP infeasible: {s}"),
            SqpFailure::Solver(s) => write!(f, "QP solver: {s}"),
            SqpFailure::Unsafe { reason, .. } => write!(f, "no safe iterate: {reason}"),
        }
    }
}

/// Outcome of one SQP solve.
#[derive(Clone, Debug)]
pub struct SqpResult {
    /// The accepted plan.
    pub plan: QuadPlan,
    /// QPs solved.
    pub sqp_iterations: usize,
    /// Interior-point iterations summed over the QPs.
    pub qp_iterations: usize,
    /// Whether the predicted decrease fell below the tolerance.
    pub converged: bool,
    /// Whether the plan differs from the (clamped) initial guess.
    pub improved: bool,
    /// Cost J of the plan (without penalties).
    pub cost: f64,
}

fn weights(cfg: &SqpConfig, prob: &SqpProblem<'_>) -> f64 {
    let d = if cfg.terminal_normalised {
        (prob.start.p - prob.goal).norm().max(1.0)
    } else {
        1.0
    };
    cfg.terminal_weight / d
}

/// Cost J of a plan.
pub fn plan_cost(cfg: &SqpConfig, prob: &SqpProblem<'_>, plan: &QuadPlan) -> f64 {
    let w_term = weights(cfg, prob);
    let mut j = 0.0;
    let mut before = prob.previous_input;
    for u in &plan.inputs {
        j += cfg.thrust_weight * u.thrust_n * u.thrust_n
            + cfg.moment_weight * u.moment_body_nm.norm_squared();
        if let Some(b) = before {
            let df = u.thrust_n - b.thrust_n;
            j += cfg.thrust_rate_weight * df * df
                + cfg.moment_rate_weight * (u.moment_body_nm - b.moment_body_nm).norm_squared();
        }
        before = Some(*u);
    }
    for x in &plan.knots[1..] {
        j += cfg.position_weight * (x.p - prob.goal).norm_squared();
    }
    j + w_term * (plan.knots.last().expect("knots").p - prob.goal).norm_squared()
}

/// Solve one replan by SQP from the initial input sequence `guess` (shorter sequences are
/// padded with the hover input, longer ones cut; every input is clamped to the limits).
pub fn solve_sqp(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    guess: &[Input],
) -> Result<SqpResult, SqpFailure> {
    solve_sqp_in(cfg, prob, guess, &mut QpWorkspace::default())
}

/// [`solve_sqp`] with its QPs solved in `workspace` (in place when one has the sparsity
/// of the QP solved there before it).
pub fn solve_sqp_in(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    guess: &[Input],
    workspace: &mut QpWorkspace,
) -> Result<SqpResult, SqpFailure> {
    let model = prob.model;
    let hover = model.hover_input();
    let mut u: Vec<Input> = (0..cfg.steps)
        .map(|k| clamp_input(model, &pack_input(guess.get(k).unwrap_or(&hover))))
        .collect();
    let roll =
        |u: Vec<Input>| QuadPlan::rollout(model, prob.t0_s, cfg.dt_s, cfg.substeps, prob.start, u);
    let mut plan = roll(u.clone());
    let mut extra: Vec<Point> = Vec::new();
    let (bad, reason) = check(cfg, prob, &plan);
    let mut last_reason = reason.clone();
    let mut best: Option<(QuadPlan, bool)> = if reason.is_none() {
        Some((plan.clone(), false))
    } else {
        None
    };
    extra.extend(bad);
    // Penalty scale: the cost's gradient with respect to the positions at the first iterate.
    let w_term = weights(cfg, prob);
    let grad: f64 = 2.0 * w_term * (plan.knots[cfg.steps].p - prob.goal).norm()
        + plan.knots[1..]
            .iter()
            .map(|x| 2.0 * cfg.position_weight * (x.p - prob.goal).norm())
            .sum::<f64>();
    let mu_c = cfg.penalty * (1.0 + grad);
    let mut mu_t = mu_c;
    let mut trust = cfg.trust_radius.clamp(0.01, 1.0);
    let mut qp_iterations = 0usize;
    let mut sqp_iterations = 0usize;
    let mut converged = false;
    let mut improved = false;
    for _ in 0..cfg.max_iterations {
        let pts = points(cfg, &extra);
        let lin = linearise(cfg, model, &plan);
        let cuts = build_cuts(cfg, prob, &plan, &lin, &pts);
        let gains = lqr_gains(model, &lin);
        let step = match solve_qp(cfg, prob, &plan, &lin, &cuts, mu_c, trust, workspace) {
            Ok(s) => s,
            Err(e) => {
                if best.is_some() {
                    break;
                }
                return Err(e);
            }
        };
        sqp_iterations += 1;
        qp_iterations += step.iterations as usize;
        mu_t = mu_t.max(1.5 * step.terminal_dual);
        let m0 = merit(cfg, prob, &plan, &pts);
        let (phi0, j0, soft0, term0) = (m0.value(mu_c, mu_t), m0.cost, m0.soft, m0.terminal);
        let pred = mu_c * soft0 + mu_t * (term0 - step.terminal_left) - step.obj;
        if pred <= cfg.tolerance * (1.0 + j0.abs()) {
            converged = true;
            break;
        }
        let mut alpha = 1.0;
        let mut accepted = None;
        for _ in 0..8 {
            let trial = feedback_rollout(cfg, prob, &plan, &u, &step, &gains, alpha);
            let p = roll(trial.clone());
            let phi = merit(cfg, prob, &p, &pts).value(mu_c, mu_t);
            if phi <= phi0 - 1e-4 * alpha * pred {
                accepted = Some((trial, p));
                break;
            }
            alpha *= 0.5;
        }
        let Some((trial, p)) = accepted else {
            trust = (trust * 0.25).max(0.01);
            continue;
        };
        if alpha == 1.0 {
            trust = (trust * 2.0).min(1.0);
        } else if alpha < 0.3 {
            trust = (trust * 0.5).max(0.01);
        }
        u = trial;
        plan = p;
        improved = true;
        let (bad, reason) = check(cfg, prob, &plan);
        if reason.is_none() {
            best = Some((plan.clone(), true));
        }
        last_reason = reason;
        for b in bad {
            if !extra.contains(&b) {
                extra.push(b);
            }
        }
    }
    match best {
        Some((plan, is_iterate)) => {
            let cost = plan_cost(cfg, prob, &plan);
            Ok(SqpResult {
                plan,
                sqp_iterations,
                qp_iterations,
                converged,
                improved: improved && is_iterate,
                cost,
            })
        }
        None => Err(SqpFailure::Unsafe {
            reason: last_reason.unwrap_or_else(|| "no accepted step".to_string()),
            qps: sqp_iterations,
            iterations: qp_iterations,
        }),
    }
}

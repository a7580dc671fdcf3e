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

use nalgebra::{SMatrix, Vector3};

use super::model::{InputVector, NU, NX, QuadModel, pack_input, unpack_input};
use super::plan::{QuadPlan, yaw_of};
use crate::dynamics::{Input, State};
use crate::planning::config::PlannerConfig;
use crate::planning::sparse_qp::{Cones, QpData, QpError, QpSettings, QpWorkspace, Triplets};
use crate::world::Obstacle;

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

/// A point of the plan where constraints are linearised: `tau_s ∈ (0, dt]` into step `k`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Point {
    step: usize,
    tau_s: f64,
}

/// One linearised soft row `nᵀ y ≥ rhs`, y the position (order 0) or velocity (order 1)
/// at a point.
struct Cut {
    step: usize,
    /// The point is knot `step + 1` (use the knot variable).
    knot: bool,
    order: usize,
    normal: Vector3<f64>,
    rhs: f64,
    /// Value of y at the iterate.
    value: Vector3<f64>,
    /// ∂y/∂(δx_step, δu_step), 3 × 16 (unused for knots).
    jac: SMatrix<f64, 3, 16>,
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

/// Terminal residuals `(v_N, z_b,xy, ω_N)`, and the yaw error when the yaw is given.
fn terminal_residual(cfg: &SqpConfig, plan: &QuadPlan) -> Vec<f64> {
    let x = plan.knots.last().expect("knots");
    let z = x.q * Vector3::z();
    let mut r = vec![
        x.v.x,
        x.v.y,
        x.v.z,
        z.x,
        z.y,
        x.omega_body.x,
        x.omega_body.y,
        x.omega_body.z,
    ];
    if let Some(yaw) = cfg.terminal_yaw_rad {
        r.push(wrap_angle(yaw_of(&x.q) - yaw));
    }
    r
}

/// An angle wrapped into [−π, π).
fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// State at a point of the plan.
fn point_state(plan: &QuadPlan, pt: &Point) -> State {
    plan.state_at(plan.t0_s + pt.step as f64 * plan.dt_s + pt.tau_s)
        .0
}

/// Price of a soft constraint's violation `v ≥ 0` (per unit of μ_c): `v + κ v²/2`, the
/// QP's price of its slack, κ = [`SLACK_CURVATURE`].
fn penalty(v: f64) -> f64 {
    v + 0.5 * SLACK_CURVATURE * v * v
}

/// Curvature κ of the soft constraints' price μ_c (s + κ s²/2), per m (or m/s), in the QP
/// and in the merit function alike. The quadratic part leaves the penalty exact (its slope
/// at s = 0 is μ_c) and prices a 10 cm violation 0.05 % more, but it gives the slacks
/// curvature: with a linear price alone clarabel's initial point puts them near −μ_c
/// (forest: a primal cost 10⁵ × the optimum's) and its iterations walk back (forest seed
/// 3's warm replans: 28 → 24 interior-point iterations; κ = 0.1–1 gives no fewer, and
/// with κ ≥ 0.03 the cold solve of `tests/fdmpc.rs::a_given_terminal_yaw_is_reached` ends
/// outside the sensing ball).
const SLACK_CURVATURE: f64 = 0.01;

/// Priced violation of the soft constraints at one position/velocity, Σ [`penalty`] (at
/// knots the speed excess is the largest component's, matching the QP's one slack per
/// knot).
fn soft_violation(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    p: &Vector3<f64>,
    v: &Vector3<f64>,
    knot: bool,
) -> f64 {
    let mut viol = 0.0;
    for o in &prob.obstacles {
        let reach = prob.radius_m + cfg.constraint_margin_m;
        if o.box_distance(p) >= reach || o.surely_beyond(p, reach) {
            continue;
        }
        let d = o.signed_distance(p) - prob.radius_m;
        if d < cfg.constraint_margin_m {
            viol += penalty(cfg.constraint_margin_m - d);
        }
    }
    let (lo, hi) = prob.bounds;
    let mut v_max_excess = 0.0f64;
    for a in 0..3 {
        viol += penalty((lo[a] + INNER_MARGIN - p[a]).max(0.0))
            + penalty((p[a] - (hi[a] - INNER_MARGIN)).max(0.0));
        let e = (v[a].abs() - (cfg.max_velocity_mps - INNER_MARGIN)).max(0.0);
        if knot {
            v_max_excess = v_max_excess.max(e);
        } else {
            viol += penalty(e);
        }
    }
    viol += penalty(v_max_excess);
    if let Some((c, r)) = prob.ball.map(|(c, r)| (c, r - INNER_MARGIN)) {
        viol += penalty(((p - c).norm() - r).max(0.0));
    }
    viol
}

/// Every point where constraints are imposed: sub-step ends and the extra points.
fn points(cfg: &SqpConfig, extra: &[Point]) -> Vec<Point> {
    let h = cfg.dt_s / cfg.substeps as f64;
    let mut pts = Vec::with_capacity(cfg.steps * cfg.substeps + extra.len());
    for k in 0..cfg.steps {
        for j in 1..=cfg.substeps {
            pts.push(Point {
                step: k,
                tau_s: if j == cfg.substeps {
                    cfg.dt_s
                } else {
                    j as f64 * h
                },
            });
        }
    }
    pts.extend_from_slice(extra);
    pts
}

/// Terms of the merit function of one iterate.
struct Merit {
    /// Cost J.
    cost: f64,
    /// Priced violation of the soft constraints (Σ [`penalty`]).
    soft: f64,
    /// ℓ1 norm of the terminal residual.
    terminal: f64,
}

impl Merit {
    fn value(&self, mu_c: f64, mu_t: f64) -> f64 {
        self.cost + mu_c * self.soft + mu_t * self.terminal
    }
}

fn merit(cfg: &SqpConfig, prob: &SqpProblem<'_>, plan: &QuadPlan, pts: &[Point]) -> Merit {
    let soft: f64 = pts
        .iter()
        .map(|pt| {
            let s = point_state(plan, pt);
            let knot = (pt.tau_s - cfg.dt_s).abs() < 1e-12;
            soft_violation(cfg, prob, &s.p, &s.v, knot)
        })
        .sum();
    Merit {
        cost: plan_cost(cfg, prob, plan),
        soft,
        terminal: terminal_residual(cfg, plan).iter().map(|r| r.abs()).sum(),
    }
}

/// Dense check of a plan. Returns the interior points found in violation (to be added as
/// constraint points) and a description of what is wrong, if anything.
fn check(cfg: &SqpConfig, prob: &SqpProblem<'_>, plan: &QuadPlan) -> (Vec<Point>, Option<String>) {
    let tol = 1e-6;
    let mut bad_points = Vec::new();
    let mut reason = None;
    let m = cfg.substeps;
    let h = cfg.dt_s / m as f64;
    let per = cfg.check_samples + 1;
    let (lo, hi) = prob.bounds;
    // Obstacles: the check keeps the keep-out itself. Half the constraint margin on top
    // (for the few mm of tracking error without disturbance) was tried: plans riding
    // their obstacle constraints then failed the check at every replan (forest seeds 6,
    // 62 and 83 in wind: 300 of 300 solves failed), while without it forest seeds 0–99
    // keep a clearance ≥ 0.36 mm with no disturbance and the replans keep the whole tube
    // (`kept_tube_m` in planning/mpc.rs). A loose-gap attempt asks `check_margin_m` more,
    // and a replan whose loose plans miss it is solved again at the tight gap with none.
    let keep = prob.radius_m + cfg.check_margin_m;
    for k in 0..cfg.steps {
        for i in 1..=(m * per) {
            let tau = h * i as f64 / per as f64;
            let pt = Point {
                step: k,
                tau_s: if i == m * per { cfg.dt_s } else { tau },
            };
            let s = point_state(plan, &pt);
            let mut what = None;
            if let Some(o) = prob.obstacles.iter().position(|o| {
                o.box_distance(&s.p) < keep
                    && !o.surely_beyond(&s.p, keep)
                    && o.signed_distance(&s.p) < keep - tol
            }) {
                what = Some(format!("within the collision radius of known obstacle {o}"));
            } else if (0..3).any(|a| s.p[a] < lo[a] - tol || s.p[a] > hi[a] + tol) {
                what = Some("outside the flight bounds".to_string());
            } else if prob.ball.is_some_and(|(c, r)| (s.p - c).norm() > r + tol) {
                what = Some("outside the sensing ball".to_string());
            } else if s.v.iter().any(|v| v.abs() > cfg.max_velocity_mps + 1e-3) {
                what = Some("over the speed limit".to_string());
            }
            if let Some(w) = what {
                if reason.is_none() {
                    reason = Some(format!("step {k}, {tau:.3} s in: {w}"));
                }
                if i % per != 0 {
                    bad_points.push(pt);
                }
            }
        }
    }
    let r = terminal_residual(cfg, plan);
    let v = Vector3::new(r[0], r[1], r[2]).norm();
    let tilt = (r[3] * r[3] + r[4] * r[4]).sqrt();
    let w = Vector3::new(r[5], r[6], r[7]).norm();
    let yaw = r.get(8).map_or(0.0, |e| e.abs());
    if reason.is_none()
        && (v > cfg.terminal_velocity_tol
            || tilt > cfg.terminal_tilt_tol
            || w > cfg.terminal_rate_tol
            || yaw > cfg.terminal_tilt_tol)
    {
        reason = Some(format!(
            "not at rest at the end (|v| {v:.3} m/s, tilt {tilt:.3}, |ω| {w:.3} rad/s, yaw error {yaw:.3} rad)"
        ));
    }
    (bad_points, reason)
}

/// Linearisation of one iterate: per step the tangent Jacobians `A_k`, `B_k`, and the
/// 12 × 16 sensitivities of every sub-step state to `(δx_k, δu_k)`.
struct Linearisation {
    a: Vec<SMatrix<f64, NX, NX>>,
    b: Vec<SMatrix<f64, NX, NU>>,
    /// `sub[k][j]`: sensitivity of the state after `j + 1` sub-steps of step k.
    sub: Vec<Vec<SMatrix<f64, NX, 16>>>,
}

fn compose(
    phi: &SMatrix<f64, NX, 16>,
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
) -> SMatrix<f64, NX, 16> {
    let mut out = a * phi;
    let mut cols = out.fixed_view_mut::<NX, NU>(0, NX);
    cols += b;
    out
}

fn identity_phi() -> SMatrix<f64, NX, 16> {
    let mut phi = SMatrix::<f64, NX, 16>::zeros();
    phi.fixed_view_mut::<NX, NX>(0, 0).fill_with_identity();
    phi
}

fn linearise(cfg: &SqpConfig, model: &QuadModel, plan: &QuadPlan) -> Linearisation {
    let m = cfg.substeps;
    let h = cfg.dt_s / m as f64;
    let mut lin = Linearisation {
        a: Vec::with_capacity(cfg.steps),
        b: Vec::with_capacity(cfg.steps),
        sub: Vec::with_capacity(cfg.steps),
    };
    for k in 0..cfg.steps {
        let u = plan.inputs[k];
        let mut phi = identity_phi();
        let mut subs = Vec::with_capacity(m);
        for j in 0..m {
            let (_, a, b) = model.step_jacobian(&plan.fine[k * m + j], &u, h);
            phi = compose(&phi, &a, &b);
            subs.push(phi);
        }
        lin.a.push(phi.fixed_view::<NX, NX>(0, 0).into_owned());
        lin.b.push(phi.fixed_view::<NX, NU>(0, NX).into_owned());
        lin.sub.push(subs);
    }
    lin
}

/// Sensitivity of the state at a point.
fn point_sensitivity(
    cfg: &SqpConfig,
    model: &QuadModel,
    plan: &QuadPlan,
    lin: &Linearisation,
    pt: &Point,
) -> SMatrix<f64, NX, 16> {
    let m = cfg.substeps;
    let h = cfg.dt_s / m as f64;
    let i = ((pt.tau_s / h).floor() as usize).min(m);
    let r = pt.tau_s - i as f64 * h;
    let base = if i == 0 {
        identity_phi()
    } else {
        lin.sub[pt.step][i - 1]
    };
    if r <= 1e-12 || i == m {
        return base;
    }
    let (_, a, b) = model.step_jacobian(&plan.fine[pt.step * m + i], &plan.inputs[pt.step], r);
    compose(&base, &a, &b)
}

/// Build the soft rows at every point.
fn build_cuts(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    lin: &Linearisation,
    pts: &[Point],
) -> Vec<Cut> {
    let mut cuts = Vec::new();
    let act = cfg.activation_distance_m;
    let (lo, hi) = prob.bounds;
    for pt in pts {
        let s = point_state(plan, pt);
        let knot = (pt.tau_s - cfg.dt_s).abs() < 1e-12;
        let mut jac: Option<SMatrix<f64, NX, 16>> = None;
        let mut sens = || -> SMatrix<f64, NX, 16> {
            if knot {
                SMatrix::zeros()
            } else {
                *jac.get_or_insert_with(|| point_sensitivity(cfg, prob.model, plan, lin, pt))
            }
        };
        let mut push =
            |order: usize, normal: Vector3<f64>, rhs: f64, sens: SMatrix<f64, NX, 16>| {
                let (value, j) = if order == 0 {
                    (s.p, sens.fixed_view::<3, 16>(0, 0).into_owned())
                } else {
                    (s.v, sens.fixed_view::<3, 16>(3, 0).into_owned())
                };
                cuts.push(Cut {
                    step: pt.step,
                    knot,
                    order,
                    normal,
                    rhs,
                    value,
                    jac: j,
                });
            };
        for o in &prob.obstacles {
            if o.box_distance(&s.p) >= prob.radius_m + act
                || o.surely_beyond(&s.p, prob.radius_m + act)
            {
                continue;
            }
            // Supporting half-space of the obstacle offset by the radius, at the projection.
            let prox = o.proximity(&s.p);
            if prox.signed_distance - prob.radius_m < act {
                let rhs = prox.normal.dot(&prox.closest) + prob.radius_m + cfg.constraint_margin_m;
                push(0, prox.normal, rhs, sens());
            }
        }
        for a in 0..3 {
            let mut e = Vector3::zeros();
            e[a] = 1.0;
            if s.p[a] - lo[a] < act {
                push(0, e, lo[a] + INNER_MARGIN, sens());
            }
            if hi[a] - s.p[a] < act {
                push(0, -e, -(hi[a] - INNER_MARGIN), sens());
            }
            if !knot && s.v[a].abs() > 0.5 * cfg.max_velocity_mps {
                let sg = s.v[a].signum();
                push(1, -e * sg, -(cfg.max_velocity_mps - INNER_MARGIN), sens());
            }
        }
        // Sensing ball: the tangent plane of the sphere through the point's direction (an
        // outer approximation, tightened every iteration; the dense check has the last word).
        if let Some((c, r)) = prob.ball.map(|(c, r)| (c, r - INNER_MARGIN)) {
            let d = s.p - c;
            let dn = d.norm();
            if dn > r - act && dn > 1e-9 {
                let u = d / dn;
                push(0, -u, -r - u.dot(&c), sens());
            }
        }
    }
    cuts
}

/// Column of `δu_k`.
fn ucol(k: usize) -> usize {
    16 * k
}

/// Column of `δx_k` (k ≥ 1).
fn xcol(k: usize) -> usize {
    16 * (k - 1) + NU
}

/// Triplet accumulator for one block of rows.
#[derive(Default)]
struct Rows {
    a: Triplets,
    b: Vec<f64>,
}

impl Rows {
    fn entry(&mut self, row: usize, col: usize, val: f64) {
        if val != 0.0 {
            self.a.push(row, col, val);
        }
    }
}

/// The QP's answer.
struct QpStep {
    du: Vec<InputVector>,
    /// Predicted state increments `δx_1..δx_N`.
    dx: Vec<super::model::Tangent>,
    /// Objective value at the solution (δ-coordinates, including slack penalties).
    obj: f64,
    /// Largest |multiplier| of the terminal rows.
    terminal_dual: f64,
    /// ℓ1 terminal residual the QP's step leaves (attitude corrections beyond the trust
    /// region).
    terminal_left: f64,
    iterations: u32,
}

/// Variable layout: `[δu_0, δx_1, δu_1, δx_2, …, δu_{N−1}, δx_N]` (16 per step, banded by
/// time), then one slack per cut the iterate violates (cuts it satisfies are hard: δ = 0
/// meets them), one speed slack per knot.
#[allow(clippy::too_many_arguments)]
fn solve_qp(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    lin: &Linearisation,
    cuts: &[Cut],
    mu_c: f64,
    trust: f64,
    workspace: &mut QpWorkspace,
) -> Result<QpStep, SqpFailure> {
    let n_steps = cfg.steps;
    let n_main = 16 * n_steps;
    let mut slack_of = Vec::with_capacity(cuts.len());
    let mut n_soft = 0;
    for c in cuts {
        if c.normal.dot(&c.value) < c.rhs {
            slack_of.push(Some(n_main + n_soft));
            n_soft += 1;
        } else {
            slack_of.push(None);
        }
    }
    let vel0 = n_main + n_soft;
    let n = vel0 + n_steps;
    let w_term = weights(cfg, prob);
    let reg = cfg.regularisation;
    // Objective ½ zᵀ P z + qᵀ z (P upper triangle; here diagonal).
    let mut pi = Vec::with_capacity(n);
    let mut pv = Vec::with_capacity(n);
    let mut q = vec![0.0; n];
    for k in 0..n_steps {
        let u = pack_input(&plan.inputs[k]);
        let c = ucol(k);
        pi.push(c);
        pv.push(2.0 * cfg.thrust_weight + reg);
        q[c] = 2.0 * cfg.thrust_weight * u[0];
        for a in 1..4 {
            pi.push(c + a);
            pv.push(2.0 * cfg.moment_weight + reg);
            q[c + a] = 2.0 * cfg.moment_weight * u[a];
        }
        let kx = k + 1;
        let w = cfg.position_weight + if kx == n_steps { w_term } else { 0.0 };
        let xc = xcol(kx);
        let e = plan.knots[kx].p - prob.goal;
        for a in 0..NX {
            pi.push(xc + a);
            if a < 3 {
                pv.push(2.0 * w + reg);
                q[xc + a] = 2.0 * w * e[a];
            } else {
                pv.push(reg);
            }
        }
    }
    let mut pj = pi.clone();
    // Input rates: R (ū_k + δu_k − ū_{k−1} − δu_{k−1})², ū_{−1} the input flown before
    // (fixed: δu_{−1} = 0).
    let rate = [
        cfg.thrust_rate_weight,
        cfg.moment_rate_weight,
        cfg.moment_rate_weight,
        cfg.moment_rate_weight,
    ];
    if rate.iter().any(|w| *w > 0.0) {
        for k in 0..n_steps {
            let u = pack_input(&plan.inputs[k]);
            let before = if k == 0 {
                prob.previous_input.map(|b| pack_input(&b))
            } else {
                Some(pack_input(&plan.inputs[k - 1]))
            };
            let Some(b) = before else { continue };
            for a in 0..NU {
                let w = rate[a];
                let d = u[a] - b[a];
                let c = ucol(k) + a;
                pi.push(c);
                pj.push(c);
                pv.push(2.0 * w);
                q[c] += 2.0 * w * d;
                if k >= 1 {
                    let cb = ucol(k - 1) + a;
                    pi.push(cb);
                    pj.push(cb);
                    pv.push(2.0 * w);
                    pi.push(cb);
                    pj.push(c);
                    pv.push(-2.0 * w);
                    q[cb] -= 2.0 * w * d;
                }
            }
        }
    }
    // Slacks: μ_c (s + κ s²/2).
    for (i, qi) in q.iter_mut().enumerate().skip(n_main) {
        *qi = mu_c;
        pi.push(i);
        pj.push(i);
        pv.push(SLACK_CURVATURE * mu_c);
    }
    let p_mat = Triplets {
        i: pi,
        j: pj,
        v: pv,
    };

    // Equalities: dynamics, then terminal.
    let mut eq = Rows::default();
    for k in 0..n_steps {
        let r0 = 12 * k;
        for a in 0..NX {
            eq.entry(r0 + a, xcol(k + 1) + a, 1.0);
            if k >= 1 {
                for c in 0..NX {
                    eq.entry(r0 + a, xcol(k) + c, -lin.a[k][(a, c)]);
                }
            }
            for c in 0..NU {
                eq.entry(r0 + a, ucol(k) + c, -lin.b[k][(a, c)]);
            }
            eq.b.push(0.0);
        }
    }
    let t0 = 12 * n_steps;
    let xn = plan.knots.last().expect("knots");
    let xc = xcol(n_steps);
    for a in 0..3 {
        eq.entry(t0 + a, xc + 3 + a, 1.0);
        eq.b.push(-xn.v[a]);
    }
    let rot = xn.q.to_rotation_matrix();
    let rm = rot.matrix();
    let z = xn.q * Vector3::z();
    // Attitude corrections asked of one QP stay inside the attitude trust region (else the
    // QP is infeasible); what is left of the residual is carried by the merit function.
    let reach = 0.9 * cfg.attitude_trust_rad;
    let mut left = 0.0;
    let mut target = |residual: f64| {
        let c = residual.clamp(-reach, reach);
        left += residual.abs() - c.abs();
        -c
    };
    for a in 0..2 {
        // z_b ≈ z̄ + R̄ (δθ × e₃) = z̄ + R̄ (δθ_y, −δθ_x, 0).
        eq.entry(t0 + 3 + a, xc + 6, -rm[(a, 1)]);
        eq.entry(t0 + 3 + a, xc + 7, rm[(a, 0)]);
        eq.b.push(target(z[a]));
    }
    for a in 0..3 {
        eq.entry(t0 + 5 + a, xc + 9 + a, 1.0);
        eq.b.push(-xn.omega_body[a]);
    }
    if let Some(yaw) = cfg.terminal_yaw_rad {
        // Near level, the yaw moves with the world-z component of the rotation R̄ δθ.
        for c in 0..3 {
            eq.entry(t0 + 8, xc + 6 + c, rm[(2, c)]);
        }
        eq.b.push(target(wrap_angle(yaw_of(&xn.q) - yaw)));
    }
    let n_term = eq.b.len() - t0;
    let n_eq = eq.b.len();

    // Inequalities: input box, soft rows, slack signs.
    let mut ineq = Rows::default();
    let lo = prob.model.input_lower();
    let hi = prob.model.input_upper();
    let mut row = 0;
    for k in 0..n_steps {
        let u = pack_input(&plan.inputs[k]);
        for a in 0..NU {
            // Limits and trust region in one box: |δu| ≤ trust × range.
            let tr = trust * (hi[a] - lo[a]);
            ineq.entry(row, ucol(k) + a, 1.0);
            ineq.b.push((hi[a] - u[a]).min(tr));
            row += 1;
            ineq.entry(row, ucol(k) + a, -1.0);
            ineq.b.push((u[a] - lo[a]).min(tr));
            row += 1;
        }
    }
    for (i, c) in cuts.iter().enumerate() {
        // −nᵀ J z − s ≤ nᵀ ȳ − rhs.
        if c.knot {
            let off = xcol(c.step + 1) + 3 * c.order;
            for a in 0..3 {
                ineq.entry(row, off + a, -c.normal[a]);
            }
        } else {
            let g = c.normal.transpose() * c.jac;
            if c.step >= 1 {
                for a in 0..NX {
                    ineq.entry(row, xcol(c.step) + a, -g[a]);
                }
            }
            for a in 0..NU {
                ineq.entry(row, ucol(c.step) + a, -g[NX + a]);
            }
        }
        if let Some(si) = slack_of[i] {
            ineq.entry(row, si, -1.0);
        }
        ineq.b.push(c.normal.dot(&c.value) - c.rhs);
        row += 1;
    }
    // Speed at every knot where a component exceeds 30 % of the limit:
    // ±v_i − s_k ≤ v_max ∓ v̄_i (one slack per knot).
    for k in 1..=n_steps {
        let v = plan.knots[k].v;
        for a in 0..3 {
            if v[a].abs() <= 0.3 * cfg.max_velocity_mps {
                continue;
            }
            for sg in [1.0, -1.0] {
                ineq.entry(row, xcol(k) + 3 + a, sg);
                ineq.entry(row, vel0 + k - 1, -1.0);
                ineq.b.push(cfg.max_velocity_mps - INNER_MARGIN - sg * v[a]);
                row += 1;
            }
        }
    }
    // Trust region on the attitude increments, where the linearisation of the rotation holds.
    let th = cfg.attitude_trust_rad;
    if th.is_finite() {
        for k in 1..=n_steps {
            for a in 0..3 {
                for sg in [1.0, -1.0] {
                    ineq.entry(row, xcol(k) + 6 + a, sg);
                    ineq.b.push(th);
                    row += 1;
                }
            }
        }
    }
    // Every slack is non-negative.
    for i in n_main..n {
        ineq.entry(row, i, -1.0);
        ineq.b.push(0.0);
        row += 1;
    }
    let n_ineq = ineq.b.len();
    let mut a_mat = eq.a;
    a_mat.i.extend(ineq.a.i.iter().map(|r| r + n_eq));
    a_mat.j.extend(ineq.a.j);
    a_mat.v.extend(ineq.a.v);
    let mut b = eq.b;
    b.extend(ineq.b);
    let data = QpData {
        n,
        p: p_mat,
        q,
        a: a_mat,
        b,
        cones: Cones {
            zero: n_eq,
            nonnegative: n_ineq,
            second_order: Vec::new(),
        },
    };
    let sol = workspace
        .solve(&data, &cfg.qp_settings())
        .map_err(|e| match e {
            QpError::Infeasible(s) => SqpFailure::Infeasible(s),
            QpError::Setup(s) | QpError::Status(s) => SqpFailure::Solver(s),
        })?;
    let du = (0..n_steps)
        .map(|k| InputVector::from_fn(|a, _| sol.x[ucol(k) + a]))
        .collect();
    let dx = (1..=n_steps)
        .map(|k| super::model::Tangent::from_fn(|a, _| sol.x[xcol(k) + a]))
        .collect();
    let terminal_dual = sol.z[t0..t0 + n_term]
        .iter()
        .fold(0.0f64, |m, z| m.max(z.abs()));
    Ok(QpStep {
        du,
        dx,
        obj: sol.objective,
        terminal_dual,
        terminal_left: left,
        iterations: sol.iterations,
    })
}

/// Time-varying LQR gains `K_k` (δu = K δx) of the linearisation, with Bryson-style
/// weights (0.1 m, 0.2 m/s, 0.05 rad, 0.2 rad/s; a tenth of the input range). They only
/// stabilise the rollout of a trial step about the QP's predicted states.
fn lqr_gains(model: &QuadModel, lin: &Linearisation) -> Vec<SMatrix<f64, NU, NX>> {
    let mut qd = super::model::Tangent::zeros();
    for a in 0..3 {
        qd[a] = 100.0;
        qd[3 + a] = 25.0;
        qd[6 + a] = 400.0;
        qd[9 + a] = 25.0;
    }
    let q = SMatrix::<f64, NX, NX>::from_diagonal(&qd);
    let range = model.input_upper() - model.input_lower();
    let r = SMatrix::<f64, NU, NU>::from_diagonal(&InputVector::from_fn(|a, _| {
        1.0 / (0.1 * range[a]).powi(2)
    }));
    let n = lin.a.len();
    let mut p = q * 10.0;
    let mut gains = vec![SMatrix::<f64, NU, NX>::zeros(); n];
    for k in (0..n).rev() {
        let (a, b) = (&lin.a[k], &lin.b[k]);
        let bp = b.transpose() * p;
        let s = r + bp * b;
        let Some(s_inv) = s.try_inverse() else {
            break;
        };
        let kk = -(s_inv * bp * a);
        p = q + a.transpose() * p * (a + b * kk);
        p = (p + p.transpose()) * 0.5;
        gains[k] = kk;
    }
    gains
}

/// Roll a trial step out: `u_k = ū_k + α δu_k + K_k (x_k ⊟ (x̄_k ⊞ α δx_k))`, clamped.
#[allow(clippy::too_many_arguments)]
fn feedback_rollout(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    u: &[Input],
    step: &QpStep,
    gains: &[SMatrix<f64, NU, NX>],
    alpha: f64,
) -> Vec<Input> {
    let model = prob.model;
    let mut x = prob.start;
    let mut out = Vec::with_capacity(u.len());
    for k in 0..u.len() {
        let mut uk = pack_input(&u[k]) + step.du[k] * alpha;
        if k > 0 {
            let target = super::model::boxplus(&plan.knots[k], &(step.dx[k - 1] * alpha));
            uk += gains[k] * super::model::boxminus(&x, &target);
        }
        let ui = clamp_input(model, &uk);
        x = *model
            .interval(&x, &ui, cfg.dt_s, cfg.substeps)
            .last()
            .expect("substeps ≥ 1");
        out.push(ui);
    }
    out
}

fn clamp_input(model: &QuadModel, u: &InputVector) -> Input {
    let lo = model.input_lower();
    let hi = model.input_upper();
    unpack_input(&InputVector::from_fn(|a, _| u[a].clamp(lo[a], hi[a])))
}

/// Warm start from the plan being flown: the inputs that reproduce `previous` from the new
/// start on the new step grid. Each new step first takes `previous`'s mean input over its
/// interval; that sequence is then rolled out under a time-varying LQR that tracks
/// `previous`'s states at the new knots (at rest at its end once past it), which absorbs the
/// misalignment when the plans' step grids are offset by a fraction of a step.
pub fn warm_start(cfg: &SqpConfig, prob: &SqpProblem<'_>, previous: &QuadPlan) -> Vec<Input> {
    let model = prob.model;
    let dt = cfg.dt_s;
    let samples = 8;
    let mean: Vec<Input> = (0..cfg.steps)
        .map(|k| {
            let t = prob.t0_s + k as f64 * dt;
            let sum = (0..samples).fold(InputVector::zeros(), |acc, i| {
                acc + pack_input(&previous.input_at(t + dt * (i as f64 + 0.5) / samples as f64))
            });
            clamp_input(model, &(sum / samples as f64))
        })
        .collect();
    let plan = QuadPlan::rollout(model, prob.t0_s, dt, cfg.substeps, prob.start, mean.clone());
    let gains = lqr_gains(model, &linearise(cfg, model, &plan));
    let mut x = prob.start;
    let mut out = Vec::with_capacity(cfg.steps);
    for k in 0..cfg.steps {
        let target = previous.state_at(prob.t0_s + k as f64 * dt).0;
        let u = pack_input(&mean[k]) + gains[k] * super::model::boxminus(&x, &target);
        let ui = clamp_input(model, &u);
        x = *model
            .interval(&x, &ui, dt, cfg.substeps)
            .last()
            .expect("substeps ≥ 1");
        out.push(ui);
    }
    out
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

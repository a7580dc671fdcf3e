//! The QP of one SQP iteration: its variables, cost, equalities and inequalities, solved
//! by clarabel.

use nalgebra::Vector3;

use super::check::{SLACK_CURVATURE, wrap_angle};
use super::linearise::{Cut, Linearisation};
use super::{INNER_MARGIN, SqpConfig, SqpFailure, SqpProblem, weights};
use crate::planning::quadrotor::model::{InputVector, NU, NX, Tangent, pack_input};
use crate::planning::quadrotor::plan::{QuadPlan, yaw_of};
use crate::planning::sparse_qp::{Cones, QpData, QpError, QpWorkspace, Triplets};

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
pub(super) struct QpStep {
    pub(super) du: Vec<InputVector>,
    /// Predicted state increments `δx_1..δx_N`.
    pub(super) dx: Vec<Tangent>,
    /// Objective value at the solution (δ-coordinates, including slack penalties).
    pub(super) obj: f64,
    /// Largest |multiplier| of the terminal rows.
    pub(super) terminal_dual: f64,
    /// ℓ1 terminal residual the QP's step leaves (attitude corrections beyond the trust
    /// region).
    pub(super) terminal_left: f64,
    pub(super) iterations: u32,
}

/// Variable layout: `[δu_0, δx_1, δu_1, δx_2, …, δu_{N−1}, δx_N]` (16 per step, banded by
/// time), then one slack per cut the iterate violates (cuts it satisfies are hard: δ = 0
/// meets them), one speed slack per knot.
struct Layout {
    n_steps: usize,
    /// Columns of the steps' `(δu_k, δx_{k+1})`.
    n_main: usize,
    /// The slack column of every cut the iterate violates.
    slack_of: Vec<Option<usize>>,
    /// Column of the first knot's speed slack.
    vel0: usize,
    /// All columns.
    n: usize,
}

impl Layout {
    fn new(n_steps: usize, cuts: &[Cut]) -> Self {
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
        Self {
            n_steps,
            n_main,
            slack_of,
            vel0,
            n: vel0 + n_steps,
        }
    }
}

/// The equality rows and what the solve reads back from them.
struct Equalities {
    rows: Rows,
    /// First terminal row.
    t0: usize,
    /// Number of terminal rows.
    n_term: usize,
    /// ℓ1 terminal residual left beyond the attitude trust region.
    left: f64,
}

/// Solve the QP of one iteration (see [`Layout`] for its variables).
#[allow(clippy::too_many_arguments)]
pub(super) fn solve_qp(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    lin: &Linearisation,
    cuts: &[Cut],
    mu_c: f64,
    trust: f64,
    workspace: &mut QpWorkspace,
) -> Result<QpStep, SqpFailure> {
    let lay = Layout::new(cfg.steps, cuts);
    let n_steps = lay.n_steps;
    let (p_mat, q) = objective(cfg, prob, plan, &lay, mu_c);
    let eq = equalities(cfg, plan, lin, n_steps);
    let (t0, n_term, left) = (eq.t0, eq.n_term, eq.left);
    let eq = eq.rows;
    let n_eq = eq.b.len();
    let ineq = inequalities(cfg, prob, plan, cuts, &lay, trust);
    let n_ineq = ineq.b.len();
    let mut a_mat = eq.a;
    a_mat.i.extend(ineq.a.i.iter().map(|r| r + n_eq));
    a_mat.j.extend(ineq.a.j);
    a_mat.v.extend(ineq.a.v);
    let mut b = eq.b;
    b.extend(ineq.b);
    let data = QpData {
        n: lay.n,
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
        .map(|k| Tangent::from_fn(|a, _| sol.x[xcol(k) + a]))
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

/// Objective ½ zᵀ P z + qᵀ z (P upper triangle): the stage and terminal cost about the
/// iterate with the Levenberg term, the input rates, the slacks' price.
fn objective(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    lay: &Layout,
    mu_c: f64,
) -> (Triplets, Vec<f64>) {
    let (n_steps, n_main, n) = (lay.n_steps, lay.n_main, lay.n);
    let w_term = weights(cfg, prob);
    let reg = cfg.regularisation;
    // Diagonal part.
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
    let pj = pi.clone();
    let mut p = Triplets {
        i: pi,
        j: pj,
        v: pv,
    };
    input_rate_terms(cfg, prob, plan, n_steps, &mut p, &mut q);
    // Slacks: μ_c (s + κ s²/2).
    for (i, qi) in q.iter_mut().enumerate().skip(n_main) {
        *qi = mu_c;
        p.i.push(i);
        p.j.push(i);
        p.v.push(SLACK_CURVATURE * mu_c);
    }
    (p, q)
}

/// Input rates: R (ū_k + δu_k − ū_{k−1} − δu_{k−1})², ū_{−1} the input flown before
/// (fixed: δu_{−1} = 0).
fn input_rate_terms(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    n_steps: usize,
    p: &mut Triplets,
    q: &mut [f64],
) {
    let rate = [
        cfg.thrust_rate_weight,
        cfg.moment_rate_weight,
        cfg.moment_rate_weight,
        cfg.moment_rate_weight,
    ];
    if !rate.iter().any(|w| *w > 0.0) {
        return;
    }
    let (pi, pj, pv) = (&mut p.i, &mut p.j, &mut p.v);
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

/// Equalities: the linearised dynamics, then the terminal conditions.
fn equalities(cfg: &SqpConfig, plan: &QuadPlan, lin: &Linearisation, n_steps: usize) -> Equalities {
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
    let left = terminal_rows(cfg, plan, &mut eq, t0, xcol(n_steps));
    Equalities {
        n_term: eq.b.len() - t0,
        rows: eq,
        t0,
        left,
    }
}

/// The terminal rows from row `t0` on (`xc` the last knot's column): at rest, level, and
/// at the given yaw. Returns the ℓ1 residual left beyond the attitude trust region.
fn terminal_rows(cfg: &SqpConfig, plan: &QuadPlan, eq: &mut Rows, t0: usize, xc: usize) -> f64 {
    let xn = plan.knots.last().expect("knots");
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
    left
}

/// Inequalities: input box, soft rows, speed, attitude trust region, slack signs.
fn inequalities(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    cuts: &[Cut],
    lay: &Layout,
    trust: f64,
) -> Rows {
    let n_steps = lay.n_steps;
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
        if let Some(si) = lay.slack_of[i] {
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
                ineq.entry(row, lay.vel0 + k - 1, -1.0);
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
    for i in lay.n_main..lay.n {
        ineq.entry(row, i, -1.0);
        ineq.b.push(0.0);
        row += 1;
    }
    ineq
}

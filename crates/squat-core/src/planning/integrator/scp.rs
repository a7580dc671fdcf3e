//! Formulation 1's solver: sequential convex programming (SCP) of one replan.
//!
//! At every knot, and at the sub-knot times where the warm start grazes an obstacle or an
//! earlier iterate's continuous polynomial cut into one, the obstacle grown by the collision
//! radius is replaced by the tangent plane of the *true* surface at the projection of the
//! previous iterate, moved out by the radius. For a convex obstacle that half-space lies
//! outside the exact Minkowski sum, so the inflation is exact (no grown-shape
//! approximation). Limits that the warm start does not approach enter the QP only when a
//! solution breaks them; v and a between knots are bounded by the inner Bernstein
//! coefficients of their polynomials.
//!
//! Invariants of an accepted plan: it ends at rest, stays in the flight bounds and the
//! sensing ball, keeps the collision radius (plus `constraint_margin_m` in the QP) from
//! every obstacle at its knots and at every checked sub-knot time, and respects the
//! v/a/j/s limits everywhere (v and a at their exact extrema).

use nalgebra::Vector3;

use super::chain::Plan;
use super::qp::{
    BOUND_ROWS, BallPoint, Cut, QpProblem, QpSettings, QpWorkspace, bernstein_inner, bound_index,
};
use crate::planning::config::PlannerConfig;
use crate::planning::formulation::{LocalProblem, SolveFailure};
use crate::world::Obstacle;

/// Outcome of one SCP solve.
#[derive(Clone, Debug)]
pub struct ScpResult {
    /// The accepted plan.
    pub plan: Plan,
    /// QPs solved.
    pub qps: usize,
    /// Interior-point iterations summed over the QPs.
    pub iterations: usize,
}

/// What the continuous check found wrong with a plan.
#[derive(Default, Debug)]
struct Violations {
    /// Sub-knot times (step, τ) that cut into an obstacle.
    obstacle_points: Vec<(usize, f64)>,
    /// Knots inside an obstacle or out of bounds (handled by re-linearisation).
    knots: usize,
    /// Between-knot limit violations: the cut at the peak and, from step 1 on, the
    /// Bernstein rows (mask indices) that rule the violation out for the whole step.
    limit_cuts: Vec<(Cut, Vec<usize>)>,
    /// Sub-knot points outside the sensing ball.
    ball_points: Vec<BallPoint>,
}

impl Violations {
    fn is_empty(&self) -> bool {
        self.obstacle_points.is_empty()
            && self.knots == 0
            && self.limit_cuts.is_empty()
            && self.ball_points.is_empty()
    }
}

/// Sequential convex programming for one replan. `guess` is sampled at the knot and
/// sub-knot times for the first linearisation.
pub fn solve_scp(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    guess: &Plan,
) -> Result<ScpResult, SolveFailure> {
    solve_scp_in(cfg, prob, guess, &mut QpWorkspace::default())
}

/// [`solve_scp`] with its QPs solved in `workspace`: a QP with the sparsity of the one
/// solved there before it (an earlier SCP iteration, or the previous replan's last QP)
/// updates that solver in place.
///
/// The QPs are solved to `solver_gap_tolerance`. When no iterate passes the continuous
/// check (the SCP ends unsafe) and `solver_retry_gap_tolerance` is tighter, the replan is
/// solved again at that gap: a loose gap saves interior-point iterations wherever its
/// plan is good enough, and a replan that the loose solve leaves unsafe gets the tight
/// one. The QP and SCP counts of both attempts add up.
pub fn solve_scp_in(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    guess: &Plan,
    workspace: &mut QpWorkspace,
) -> Result<ScpResult, SolveFailure> {
    let mut counts = (0, 0);
    match scp_attempt(
        cfg,
        prob,
        guess,
        workspace,
        cfg.solver_gap_tolerance,
        &mut counts,
    ) {
        Err(SolveFailure::Unsafe) if cfg.solver_retry_gap_tolerance < cfg.solver_gap_tolerance => {
            scp_attempt(
                cfg,
                prob,
                guess,
                workspace,
                cfg.solver_retry_gap_tolerance,
                &mut counts,
            )
        }
        r => r,
    }
}

/// One SCP at duality gap `gap_tolerance`; `counts` accumulates (QPs, IPM iterations).
fn scp_attempt(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    guess: &Plan,
    workspace: &mut QpWorkspace,
    gap_tolerance: f64,
    counts: &mut (usize, usize),
) -> Result<ScpResult, SolveFailure> {
    let n = cfg.steps;
    let dt = cfg.dt_s();
    let mut qp = local_qp(cfg, prob);
    let mut mask = initial_bound_mask(cfg, prob, guess, qp.limits[0]);
    let settings = QpSettings {
        tolerance: cfg.solver_tolerance,
        gap_tolerance,
        max_iterations: cfg.solver_max_iterations,
        iterative_refinement: cfg.solver_iterative_refinement,
        equilibrate: cfg.solver_equilibrate,
    };
    let mut sub_points: Vec<(usize, f64)> = Vec::new();
    let mut limit_cuts: Vec<Cut> = Vec::new();
    let mut reference = guess.clone();
    let mut best_safe: Option<Plan> = None;
    let mut spent = *counts;
    for it in 0..cfg.scp_max_iterations {
        qp.cuts.clear();
        let t0 = prob.t0_s;
        let mut lin = Vec::new();
        let mut cut_at = |k: usize, tau: f64| {
            linearise_at(
                cfg,
                prob,
                &reference,
                t0,
                k,
                tau,
                dt,
                &mut qp.cuts,
                &mut lin,
            );
        };
        for k in 0..n {
            cut_at(k, dt);
        }
        for &(k, tau) in &sub_points {
            cut_at(k, tau);
        }
        // Sub-knot times where the reference runs close to an obstacle get their tangent
        // planes up front (the warm start predicts where the polynomial will graze).
        if it == 0 && cfg.subknot_samples > 0 {
            for (k, tau) in grazing_points(cfg, prob, &reference) {
                sub_points.push((k, tau));
                cut_at(k, tau);
            }
        }
        qp.cuts.extend_from_slice(&limit_cuts);
        let solved = solve_within_limits(
            cfg, prob, &mut qp, &settings, workspace, &mut mask, &mut spent,
        );
        let plan = match solved {
            Ok(plan) => plan,
            // A later iteration that fails leaves the last safe iterate standing.
            Err(_) if best_safe.is_some() => break,
            Err(e) => return Err(e),
        };
        let viol = check_plan(cfg, prob, &plan);
        let moved = linearisation_gap(cfg, prob, &qp.cuts, &lin, &plan);
        let safe = viol.is_empty();
        if safe {
            best_safe = Some(plan.clone());
            if moved <= cfg.scp_tolerance_m {
                break;
            }
        } else {
            for p in viol.obstacle_points {
                if !sub_points.contains(&p) {
                    sub_points.push(p);
                }
            }
            for (cut, rows) in viol.limit_cuts {
                // Prefer the Bernstein rows (one settles the whole step); the cut at the
                // peak when there are none or they are in already.
                if !rows.is_empty() && rows.iter().any(|&r| !mask[r]) {
                    rows.iter().for_each(|&r| mask[r] = true);
                } else {
                    limit_cuts.push(cut);
                }
            }
            for b in viol.ball_points {
                if !qp.ball_points.contains(&b) {
                    qp.ball_points.push(b);
                }
            }
        }
        reference = plan;
    }
    *counts = spent;
    let (qps, iterations) = spent;
    match best_safe {
        Some(plan) => Ok(ScpResult {
            plan,
            qps,
            iterations,
        }),
        None => Err(SolveFailure::Unsafe),
    }
}

/// The local problem's QP before any cut: horizon, weights (the terminal one divided by
/// the start's distance to the goal when normalised), limits, sensing ball at the knots.
fn local_qp(cfg: &PlannerConfig, prob: &LocalProblem<'_>) -> QpProblem {
    let n = cfg.steps;
    let dt = cfg.dt_s();
    let lim = [
        cfg.max_velocity_mps,
        cfg.max_acceleration_mps2,
        cfg.max_jerk_mps3,
        cfg.max_snap_mps4,
    ];
    let d_goal = if cfg.terminal_normalised {
        (prob.start.p - prob.goal).norm().max(1.0)
    } else {
        1.0
    };
    QpProblem {
        start: prob.start,
        goal: prob.goal,
        dt_s: dt,
        steps: n,
        position_weight: cfg.position_weight,
        snap_weight: cfg.snap_weight,
        terminal_weight: cfg.terminal_weight / d_goal,
        limits: lim,
        vertical_acceleration: cfg.vertical_acceleration_mps2(),
        cuts: Vec::new(),
        ball: prob.ball,
        ball_points: (0..n).map(|k| BallPoint { step: k, tau_s: dt }).collect(),
        bound_mask: None,
    }
}

/// The limit rows constrained from the start: those the guess uses by more than
/// `bound_activation` (the others are added when a solution breaks them). `v_max` is the
/// speed limit the Bernstein rows of the speed keep.
fn initial_bound_mask(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    guess: &Plan,
    v_max: f64,
) -> Vec<bool> {
    let n = cfg.steps;
    let dt = cfg.dt_s();
    let mut mask = vec![false; 2 * 3 * BOUND_ROWS * n];
    for k in 0..n {
        let (x, _) = guess.state_at(prob.t0_s + (k as f64 + 1.0) * dt);
        let (_, s_k) = guess.state_at(prob.t0_s + (k as f64 + 0.5) * dt);
        let (x_k, _) = guess.state_at(prob.t0_s + k as f64 * dt);
        for ax in 0..3 {
            for order in 1..=4 {
                let val = if order == 4 {
                    s_k[ax]
                } else {
                    x.order(order)[ax]
                };
                if val.abs() > cfg.bound_activation * cfg.limit(order, ax) {
                    mask[bound_index(k, ax, order, val)] = true;
                }
            }
            let b = bernstein_inner(x_k.v[ax], x_k.a[ax], x_k.j[ax], dt);
            let a_lim = cfg.limit(2, ax);
            for (i, (bv, l)) in b.iter().zip([v_max, v_max, a_lim]).enumerate() {
                if k >= 1 && bv.abs() > cfg.bound_activation * l {
                    mask[bound_index(k, ax, 5 + i, *bv)] = true;
                }
            }
        }
    }
    mask
}

/// Sub-knot times `(step, τ)` where `reference` runs within `subknot_activation_m` of an
/// obstacle, in time order.
fn grazing_points(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    reference: &Plan,
) -> Vec<(usize, f64)> {
    let dt = cfg.dt_s();
    let t0 = prob.t0_s;
    let mut points = Vec::new();
    for k in 0..cfg.steps {
        for i in 1..=cfg.subknot_samples {
            let tau = dt * i as f64 / (cfg.subknot_samples + 1) as f64;
            let x = reference.sample(t0 + k as f64 * dt + tau);
            let p = x.p;
            if prob
                .obstacles
                .iter()
                .any(|o| o.clearance_below(&p, prob.radius_m, cfg.subknot_activation_m))
            {
                points.push((k, tau));
            }
        }
    }
    points
}

/// Solve `qp` with the limit rows of `mask`. A relaxation that broke a left-out limit is
/// not this linearisation's solution: the broken limits are added (after three tries,
/// all) and it is solved again. `spent` accumulates (QPs, IPM iterations).
fn solve_within_limits(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    qp: &mut QpProblem,
    settings: &QpSettings,
    workspace: &mut QpWorkspace,
    mask: &mut [bool],
    spent: &mut (usize, usize),
) -> Result<Plan, SolveFailure> {
    let mut tries = 0;
    loop {
        qp.bound_mask = Some(mask.to_vec());
        let sol = match qp.solve_in(settings, workspace) {
            Ok(sol) => sol,
            Err(e) if e.is_infeasible() => return Err(SolveFailure::Infeasible(e.to_string())),
            Err(e) => return Err(SolveFailure::Solver(e.to_string())),
        };
        spent.0 += 1;
        spent.1 += sol.iterations as usize;
        let plan = Plan::rollout(prob.t0_s, cfg.dt_s(), prob.start, sol.snaps);
        tries += 1;
        let broken = add_broken_limits(&plan, cfg, mask);
        if broken == 0 {
            return Ok(plan);
        }
        if tries >= 3 {
            mask.iter_mut().for_each(|m| *m = true);
        }
    }
}

/// How far re-linearising at `plan` could relax a nearly active obstacle constraint: the
/// gap between the true distance and the tangent plane (≥ 0 for convex obstacles) wherever
/// the plane is within 5 cm of active; the SCP has converged when it is below its
/// tolerance. `linearised` pairs each obstacle cut in `cuts` with its obstacle.
fn linearisation_gap(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    cuts: &[Cut],
    linearised: &[(usize, usize)],
    plan: &Plan,
) -> f64 {
    let (t0, dt) = (prob.t0_s, cfg.dt_s());
    linearised
        .iter()
        .filter_map(|&(ci, oi)| {
            let c = &cuts[ci];
            let p = plan.sample(t0 + c.step as f64 * dt + c.tau_s).p;
            let plane = c.normal.dot(&p) - (c.rhs - cfg.constraint_margin_m);
            (plane < 0.05).then(|| prob.obstacles[oi].signed_distance(&p) - prob.radius_m - plane)
        })
        .fold(0.0, f64::max)
}

/// Mark every knot limit the plan breaks (beyond a relative 1e-6) in `mask`; returns how
/// many were newly marked (a broken limit already in the mask cannot happen beyond the
/// solver tolerance and is ignored).
fn add_broken_limits(plan: &Plan, cfg: &PlannerConfig, mask: &mut [bool]) -> usize {
    let mut added = 0;
    let n = plan.steps();
    for k in 0..n {
        for ax in 0..3 {
            for order in 1..=4 {
                if order < 4 && k + 1 == n {
                    continue;
                }
                let val = if order == 4 {
                    plan.snaps[k][ax]
                } else {
                    plan.knots[k + 1].order(order)[ax]
                };
                let i = bound_index(k, ax, order, val);
                if !mask[i] && val.abs() > cfg.limit(order, ax) * (1.0 + 1e-6) {
                    mask[i] = true;
                    added += 1;
                }
            }
        }
    }
    added
}

/// Tangent half-spaces (obstacles and bounds) at `τ` into step `k`, linearised at the
/// reference curve. Obstacle cuts are also recorded in `linearised` as (cut index in
/// `cuts`, obstacle index).
#[allow(clippy::too_many_arguments)]
fn linearise_at(
    cfg: &PlannerConfig,
    prob: &LocalProblem<'_>,
    reference: &Plan,
    t0: f64,
    k: usize,
    tau: f64,
    dt: f64,
    cuts: &mut Vec<Cut>,
    linearised: &mut Vec<(usize, usize)>,
) {
    let p = reference.sample(t0 + k as f64 * dt + tau).p;
    // Knots take every obstacle near them; a sub-knot point only the ones it grazes.
    let act = if (tau - dt).abs() <= 1e-12 {
        cfg.activation_distance_m
    } else {
        cfg.subknot_activation_m.max(cfg.constraint_margin_m)
    };
    for (oi, o) in prob.obstacles.iter().enumerate() {
        if o.box_distance(&p) - prob.radius_m >= act + 1e-9
            || o.surely_beyond(&p, prob.radius_m + act)
        {
            continue;
        }
        let prox = o.proximity(&p);
        if prox.signed_distance - prob.radius_m < act {
            linearised.push((cuts.len(), oi));
            cuts.push(Cut {
                step: k,
                tau_s: tau,
                order: 0,
                normal: prox.normal,
                rhs: prox.normal.dot(&prox.closest) + prob.radius_m + cfg.constraint_margin_m,
            });
        }
    }
    let (lo, hi) = prob.bounds;
    for ax in 0..3 {
        let mut e = Vector3::zeros();
        e[ax] = 1.0;
        if p[ax] - lo[ax] < act {
            cuts.push(Cut {
                step: k,
                tau_s: tau,
                order: 0,
                normal: e,
                rhs: lo[ax],
            });
        }
        if hi[ax] - p[ax] < act {
            cuts.push(Cut {
                step: k,
                tau_s: tau,
                order: 0,
                normal: -e,
                rhs: -hi[ax],
            });
        }
    }
}

/// Check the continuous plan: knots and `subknot_samples` interior points per step against
/// the obstacles, the bounds, the sensing ball and the v/a limits (j is linear and s
/// constant inside a step, so their knot bounds hold throughout).
fn check_plan(cfg: &PlannerConfig, prob: &LocalProblem<'_>, plan: &Plan) -> Violations {
    let mut v = Violations::default();
    let dt = plan.dt_s;
    let m = cfg.subknot_samples;
    let reach = 3f64.sqrt() * cfg.max_velocity_mps * dt * 1.5 + cfg.activation_distance_m;
    let (lo, hi) = prob.bounds;
    let tol = 1e-6;
    for k in 0..plan.steps() {
        let x0 = plan.knots[k];
        let s = plan.snaps[k];
        // Knot k+1.
        let pk = plan.knots[k + 1].p;
        let knot_bad = prob
            .obstacles
            .iter()
            .any(|o| o.clearance_below(&pk, prob.radius_m, -tol))
            || (0..3).any(|i| pk[i] < lo[i] - tol || pk[i] > hi[i] + tol);
        if knot_bad {
            v.knots += 1;
        }
        if m == 0 {
            continue;
        }
        let near: Vec<&&Obstacle> = prob
            .obstacles
            .iter()
            .filter(|o| o.clearance_below(&x0.p, prob.radius_m, reach))
            .collect();
        for i in 1..=m {
            let tau = dt * i as f64 / (m + 1) as f64;
            let x = x0.advance(&s, tau);
            if near
                .iter()
                .any(|o| o.clearance_below(&x.p, prob.radius_m, -tol))
                || (0..3).any(|a| x.p[a] < lo[a] - tol || x.p[a] > hi[a] + tol)
            {
                v.obstacle_points.push((k, tau));
            }
            if let Some((c, r)) = prob.ball
                && (x.p - c).norm() > r + tol
            {
                v.ball_points.push(BallPoint {
                    step: k,
                    tau_s: tau,
                });
            }
        }
        // v (cubic) and a (quadratic) peak between the knots where their derivative
        // vanishes: check them exactly there.
        for ax in 0..3 {
            let (a0, j0, s0) = (x0.a[ax], x0.j[ax], s[ax]);
            let mut times: Vec<(usize, f64)> = Vec::new();
            if s0 != 0.0 {
                times.push((2, -j0 / s0));
                // a(τ) = a0 + j0 τ + s0 τ²/2 = 0.
                let disc = j0 * j0 - 2.0 * s0 * a0;
                if disc >= 0.0 {
                    let r = disc.sqrt();
                    times.push((1, (-j0 + r) / s0));
                    times.push((1, (-j0 - r) / s0));
                }
            } else if j0 != 0.0 {
                times.push((1, -a0 / j0));
            }
            for (order, tau) in times {
                if !(tau > 1e-9 && tau < dt - 1e-9) {
                    continue;
                }
                let lim = cfg.limit(order, ax);
                let val = x0.advance(&s, tau).order(order)[ax];
                if val.abs() > lim * (1.0 + 1e-6) {
                    let mut nrm = Vector3::zeros();
                    nrm[ax] = -val.signum();
                    let rows = match (k, order) {
                        (0, _) => vec![],
                        (_, 1) => vec![bound_index(k, ax, 5, val), bound_index(k, ax, 6, val)],
                        _ => vec![bound_index(k, ax, 7, val)],
                    };
                    v.limit_cuts.push((
                        Cut {
                            step: k,
                            tau_s: tau,
                            order,
                            normal: nrm,
                            rhs: -lim,
                        },
                        rows,
                    ));
                }
            }
        }
    }
    v
}

/// The benchmark's cost of a plan: `Σ_{k=1..N} w_p‖p_k − g‖² + w_s Σ_{k=0..N−1} ‖s_k‖²`.
pub fn plan_cost(plan: &Plan, goal: &Vector3<f64>, position_weight: f64, snap_weight: f64) -> f64 {
    let pos: f64 = plan.knots[1..]
        .iter()
        .map(|k| (k.p - goal).norm_squared())
        .sum();
    let snap: f64 = plan.snaps.iter().map(|s| s.norm_squared()).sum();
    position_weight * pos + snap_weight * snap
}

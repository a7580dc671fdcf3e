//! The dense check of an iterate and its merit: the points where constraints are imposed,
//! the priced violation of the soft constraints, the terminal residual.

use nalgebra::Vector3;

use super::{INNER_MARGIN, SqpConfig, SqpProblem, plan_cost};
use crate::dynamics::State;
use crate::planning::quadrotor::plan::{QuadPlan, yaw_of};

/// A point of the plan where constraints are linearised: `tau_s ∈ (0, dt]` into step `k`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Point {
    pub(super) step: usize,
    pub(super) tau_s: f64,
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
pub(super) fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// State at a point of the plan.
pub(super) fn point_state(plan: &QuadPlan, pt: &Point) -> State {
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
pub(super) const SLACK_CURVATURE: f64 = 0.01;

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
pub(super) fn points(cfg: &SqpConfig, extra: &[Point]) -> Vec<Point> {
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
pub(super) struct Merit {
    /// Cost J.
    pub(super) cost: f64,
    /// Priced violation of the soft constraints (Σ [`penalty`]).
    pub(super) soft: f64,
    /// ℓ1 norm of the terminal residual.
    pub(super) terminal: f64,
}

impl Merit {
    pub(super) fn value(&self, mu_c: f64, mu_t: f64) -> f64 {
        self.cost + mu_c * self.soft + mu_t * self.terminal
    }
}

pub(super) fn merit(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
    pts: &[Point],
) -> Merit {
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
pub(super) fn check(
    cfg: &SqpConfig,
    prob: &SqpProblem<'_>,
    plan: &QuadPlan,
) -> (Vec<Point>, Option<String>) {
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

//! The linearisation of one iterate: the tangent Jacobians of every step, the sensitivities
//! of every sub-step state, and the linearised soft rows (cuts) at every constraint point.

use nalgebra::{SMatrix, Vector3};

use super::check::{Point, point_state};
use super::{INNER_MARGIN, SqpConfig, SqpProblem};
use crate::planning::quadrotor::model::{NU, NX, QuadModel};
use crate::planning::quadrotor::plan::QuadPlan;

/// One linearised soft row `nᵀ y ≥ rhs`, y the position (order 0) or velocity (order 1)
/// at a point.
pub(super) struct Cut {
    pub(super) step: usize,
    /// The point is knot `step + 1` (use the knot variable).
    pub(super) knot: bool,
    pub(super) order: usize,
    pub(super) normal: Vector3<f64>,
    pub(super) rhs: f64,
    /// Value of y at the iterate.
    pub(super) value: Vector3<f64>,
    /// ∂y/∂(δx_step, δu_step), 3 × 16 (unused for knots).
    pub(super) jac: SMatrix<f64, 3, 16>,
}

/// Linearisation of one iterate: per step the tangent Jacobians `A_k`, `B_k`, and the
/// 12 × 16 sensitivities of every sub-step state to `(δx_k, δu_k)`.
pub(super) struct Linearisation {
    pub(super) a: Vec<SMatrix<f64, NX, NX>>,
    pub(super) b: Vec<SMatrix<f64, NX, NU>>,
    /// `sub[k][j]`: sensitivity of the state after `j + 1` sub-steps of step k.
    pub(super) sub: Vec<Vec<SMatrix<f64, NX, 16>>>,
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

pub(super) fn linearise(cfg: &SqpConfig, model: &QuadModel, plan: &QuadPlan) -> Linearisation {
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
pub(super) fn build_cuts(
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

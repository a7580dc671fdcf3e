//! Rolling steps out: the time-varying LQR that stabilises a trial step about the QP's
//! prediction, and the warm start from the plan being flown.

use nalgebra::SMatrix;

use super::linearise::{Linearisation, linearise};
use super::qp::QpStep;
use super::{SqpConfig, SqpProblem};
use crate::dynamics::Input;
use crate::planning::quadrotor::model::{
    self, InputVector, NU, NX, QuadModel, pack_input, unpack_input,
};
use crate::planning::quadrotor::plan::QuadPlan;

/// Time-varying LQR gains `K_k` (δu = K δx) of the linearisation, with Bryson-style
/// weights (0.1 m, 0.2 m/s, 0.05 rad, 0.2 rad/s; a tenth of the input range). They only
/// stabilise the rollout of a trial step about the QP's predicted states.
pub(super) fn lqr_gains(model: &QuadModel, lin: &Linearisation) -> Vec<SMatrix<f64, NU, NX>> {
    let mut qd = model::Tangent::zeros();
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
pub(super) fn feedback_rollout(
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
            let target = model::boxplus(&plan.knots[k], &(step.dx[k - 1] * alpha));
            uk += gains[k] * model::boxminus(&x, &target);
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

pub(super) fn clamp_input(model: &QuadModel, u: &InputVector) -> Input {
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
        let u = pack_input(&mean[k]) + gains[k] * model::boxminus(&x, &target);
        let ui = clamp_input(model, &u);
        x = *model
            .interval(&x, &ui, dt, cfg.substeps)
            .last()
            .expect("substeps ≥ 1");
        out.push(ui);
    }
    out
}

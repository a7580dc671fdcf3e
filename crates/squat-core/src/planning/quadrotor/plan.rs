//! [`QuadPlan`]: one full-dynamics plan, a piecewise-constant input sequence and the
//! RK4 trajectory it produces, sampled as a tracking reference.
//!
//! Step `k` (of `N`) holds input `u_k` over `[t0 + k·dt, t0 + (k+1)·dt)`, integrated in
//! `substeps` RK4 steps of `h = dt / substeps`; `fine[k·substeps + j]` is the state after
//! `j` of them (so `fine[k·substeps] = knots[k]`). A sample at time `t` integrates one RK4
//! step of the remaining fraction of `h` from the last fine state, so samples reproduce
//! the knots exactly. Past the end the plan holds its final position at rest with its final
//! yaw; before `t0` it returns its first knot.
//!
//! The reference handed to the controller is exact for this motion: `a = g + R e₃ f/m`,
//! jerk `R (ω × e₃) f/m` and snap `R (ω × (ω × e₃) + ω̇ × e₃) f/m` (f is constant inside a
//! step), and yaw, yaw rate and yaw acceleration in the shortest-arc-plus-yaw convention of
//! [`crate::control::desired_attitude`]. With those, the controller's
//! differential-flatness feed-forward returns the plan's own body rate ω and ω̇ (tested),
//! so no extra attitude feed-forward path is needed.

use nalgebra::{UnitQuaternion, Vector3};

use super::model::QuadModel;
use crate::control::desired_attitude;
use crate::dynamics::{Input, State};
use crate::trajectory::FlatOutput;

/// A full-dynamics plan.
#[derive(Clone, Debug)]
pub struct QuadPlan {
    /// Sim time of knot 0, s.
    pub t0_s: f64,
    /// Step of the horizon, s.
    pub dt_s: f64,
    /// RK4 steps per horizon step.
    pub substeps: usize,
    /// Knot states `x_0..x_N`.
    pub knots: Vec<State>,
    /// Inputs `u_0..u_{N−1}`, within the vehicle's limits.
    pub inputs: Vec<Input>,
    /// Every RK4 state, `N·substeps + 1` of them.
    pub fine: Vec<State>,
    model: QuadModel,
}

impl QuadPlan {
    /// Roll `inputs` out from `start` at time `t0_s`.
    pub fn rollout(
        model: &QuadModel,
        t0_s: f64,
        dt_s: f64,
        substeps: usize,
        start: State,
        inputs: Vec<Input>,
    ) -> Self {
        let m = substeps.max(1);
        let mut fine = Vec::with_capacity(inputs.len() * m + 1);
        fine.push(start);
        let mut knots = Vec::with_capacity(inputs.len() + 1);
        knots.push(start);
        for u in &inputs {
            let x = *fine.last().expect("non-empty");
            fine.extend(model.interval(&x, u, dt_s, m));
            knots.push(*fine.last().expect("non-empty"));
        }
        Self {
            t0_s,
            dt_s,
            substeps: m,
            knots,
            inputs,
            fine,
            model: model.clone(),
        }
    }

    /// A plan that hovers at `p` (hover thrust, zero moment) for `steps` steps.
    pub fn hold(
        model: &QuadModel,
        t0_s: f64,
        dt_s: f64,
        substeps: usize,
        steps: usize,
        p: Vector3<f64>,
    ) -> Self {
        let u = model.hover_input();
        Self::rollout(
            model,
            t0_s,
            dt_s,
            substeps,
            State::at_rest(p),
            vec![u; steps],
        )
    }

    /// Number of steps N.
    pub fn steps(&self) -> usize {
        self.inputs.len()
    }

    /// Time of the last knot, s.
    pub fn end_s(&self) -> f64 {
        self.t0_s + self.dt_s * self.steps() as f64
    }

    /// The prediction model the plan was rolled out with.
    pub fn model(&self) -> &QuadModel {
        &self.model
    }

    /// The input applied at time `t_s`; the hover input past the end, the first before t0.
    pub fn input_at(&self, t_s: f64) -> Input {
        if self.inputs.is_empty() || t_s >= self.end_s() {
            return self.model.hover_input();
        }
        let k = (((t_s - self.t0_s) / self.dt_s).floor().max(0.0) as usize).min(self.steps() - 1);
        self.inputs[k]
    }

    /// The planned state and input at time `t_s` (past the end: at rest at the final
    /// position, level with the final yaw, hover input).
    pub fn state_at(&self, t_s: f64) -> (State, Input) {
        let tau = t_s - self.t0_s;
        let n = self.steps();
        if n == 0 || tau >= n as f64 * self.dt_s {
            let last = self.knots.last().expect("at least one knot");
            let mut s = State::at_rest(last.p);
            s.q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_of(&last.q));
            return (s, self.model.hover_input());
        }
        if tau <= 0.0 {
            return (self.knots[0], self.inputs[0]);
        }
        let h = self.dt_s / self.substeps as f64;
        let i = ((tau / h).floor() as usize).min(n * self.substeps - 1);
        let k = i / self.substeps;
        let r = tau - i as f64 * h;
        let u = self.inputs[k];
        let s = if r > 1e-12 {
            self.model.step(&self.fine[i], &u, r)
        } else {
            self.fine[i]
        };
        (s, u)
    }

    /// The tracking reference at time `t_s`.
    pub fn sample(&self, t_s: f64) -> FlatOutput {
        if t_s >= self.end_s() {
            let (s, _) = self.state_at(t_s);
            return FlatOutput {
                p: s.p,
                yaw: yaw_of(&s.q),
                ..Default::default()
            };
        }
        let (s, u) = self.state_at(t_s);
        flat_output(&self.model, &s, &u)
    }

    /// Positions along the plan, `per_step` samples per step (for drawing).
    pub fn curve(&self, per_step: usize) -> Vec<Vector3<f64>> {
        let m = per_step.max(1);
        let n = self.steps() * m;
        (0..=n)
            .map(|i| {
                self.state_at(self.t0_s + self.dt_s * i as f64 / m as f64)
                    .0
                    .p
            })
            .collect()
    }
}

/// Yaw of `q` in the convention `q = (shortest arc e₃ → z_b) ⊗ Rz(ψ)`.
pub fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    let zb = q * Vector3::z();
    let tilt = desired_attitude(&zb, 0.0);
    let r = (tilt.inverse() * q).into_inner();
    2.0 * r.k.atan2(r.w)
}

/// The flat output (and yaw derivatives) of the rigid-body motion at state `s` under input
/// `u` held constant.
pub fn flat_output(model: &QuadModel, s: &State, u: &Input) -> FlatOutput {
    let veh = &model.vehicle;
    let c = u.thrust_n / veh.mass_kg;
    let e3 = Vector3::z();
    let omega = s.omega_body;
    let alpha = model.angular_acceleration(&omega, u);
    let zb = s.q * e3;
    let zdot = s.q * omega.cross(&e3);
    let zddot = s.q * (omega.cross(&omega.cross(&e3)) + alpha.cross(&e3));
    let den = (1.0 + zb.z).max(1e-9);
    let cross_dot = zb.y * zdot.x - zb.x * zdot.y;
    let yaw_rate = omega.z - cross_dot / den;
    let yaw_acc =
        alpha.z - (zb.y * zddot.x - zb.x * zddot.y) / den + cross_dot * zdot.z / (den * den);
    FlatOutput {
        p: s.p,
        v: s.v,
        a: veh.gravity() + zb * c,
        j: zdot * c,
        s: zddot * c,
        yaw: yaw_of(&s.q),
        yaw_rate,
        yaw_acc,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::flatness::body_rates;
    use crate::dynamics::VehicleParams;

    fn vehicle() -> VehicleParams {
        VehicleParams::reference_2kg()
    }

    fn wiggly_plan() -> QuadPlan {
        let model = QuadModel::new(vehicle());
        let inputs = (0..6)
            .map(|k| {
                let t = k as f64;
                Input {
                    thrust_n: 20.0 + 2.0 * t.sin(),
                    moment_body_nm: Vector3::new(0.05 * (1.3 * t).cos(), -0.04 * t.sin(), 0.01),
                }
            })
            .collect();
        QuadPlan::rollout(
            &model,
            1.0,
            0.2,
            2,
            State::at_rest(Vector3::new(0.0, 0.0, 5.0)),
            inputs,
        )
    }

    #[test]
    fn samples_reproduce_knots_and_are_continuous() {
        let plan = wiggly_plan();
        for (k, x) in plan.knots.iter().enumerate() {
            let r = plan.sample(plan.t0_s + k as f64 * plan.dt_s - 1e-12);
            assert!((r.p - x.p).norm() < 1e-9, "knot {k}");
        }
        // The sampled velocity is the derivative of the sampled position.
        let t = 1.37;
        let h = 1e-5;
        let dv = (plan.sample(t + h).p - plan.sample(t - h).p) / (2.0 * h);
        let da = (plan.sample(t + h).v - plan.sample(t - h).v) / (2.0 * h);
        let dj = (plan.sample(t + h).a - plan.sample(t - h).a) / (2.0 * h);
        let ds = (plan.sample(t + h).j - plan.sample(t - h).j) / (2.0 * h);
        // (RK4 over a partial step is consistent with the exact derivatives to O(h⁴).)
        let r = plan.sample(t);
        let errs = [
            (dv - r.v).norm() / (1.0 + r.v.norm()),
            (da - r.a).norm() / (1.0 + r.a.norm()),
            (dj - r.j).norm() / (1.0 + r.j.norm()),
            (ds - r.s).norm() / (1.0 + r.s.norm()),
        ];
        assert!(errs.iter().all(|e| *e < 1e-4), "{errs:?}");
    }

    #[test]
    fn flatness_feedforward_recovers_the_plan_body_rates() {
        let plan = wiggly_plan();
        for &t in &[1.05, 1.33, 1.71, 2.02] {
            let (s, u) = plan.state_at(t);
            let r = plan.sample(t);
            let ff = body_rates(&r, plan.model().vehicle.gravity_mps2);
            assert!(
                (ff.omega - s.omega_body).norm() < 1e-9,
                "{} vs {}",
                ff.omega,
                s.omega_body
            );
            let alpha = plan.model().angular_acceleration(&s.omega_body, &u);
            assert!(
                (ff.alpha - alpha).norm() < 1e-8,
                "{} vs {}",
                ff.alpha,
                alpha
            );
            // The attitude the controller builds from (a, yaw) is the plan's attitude.
            let qd = desired_attitude(&(r.a + Vector3::new(0.0, 0.0, 9.80665)), r.yaw);
            assert!(qd.angle_to(&s.q) < 1e-9);
        }
    }

    #[test]
    fn past_the_end_it_holds_at_rest() {
        let plan = wiggly_plan();
        let end = plan.end_s();
        let r = plan.sample(end + 3.0);
        assert_eq!(r.v, Vector3::zeros());
        assert!((r.p - plan.knots.last().unwrap().p).norm() < 1e-15);
        assert_eq!(plan.input_at(end + 1.0), plan.model().hover_input());
    }
}

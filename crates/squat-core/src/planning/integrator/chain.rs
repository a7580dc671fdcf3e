//! The per-axis chain of integrators `p → v → a → j`, driven by a piecewise-constant snap:
//! its exact step of a [`ChainState`] (the flat state both formulations share, defined in
//! [`flown`](crate::planning::flown)) and the plans it produces.
//!
//! The discretisation is the exact zero-order hold: with snap `s` held over a step of `dt`,
//! the state moves along the quartic `p(τ) = p + vτ + aτ²/2 + jτ³/6 + sτ⁴/24` (and its
//! derivatives), so a [`Plan`] is an exact piecewise polynomial and can be sampled (and
//! collision-checked) anywhere between its knots, not only at them.

use nalgebra::{Matrix4, Vector3, Vector4};

use crate::planning::flown::ChainState;
use crate::trajectory::FlatOutput;

/// Exact zero-order-hold discretisation `x⁺ = Φ x + Γ s` of the 4-state chain of
/// integrators `ẋ = A x + B s` with `x = (p, v, a, j)`, computed from the (terminating)
/// series of the matrix exponential of the nilpotent `A`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discretisation {
    /// Step, s.
    pub dt_s: f64,
    /// State transition `Φ = exp(A dt)`.
    pub phi: Matrix4<f64>,
    /// Input column `Γ = ∫₀^dt exp(Aσ) dσ B`.
    pub gamma: Vector4<f64>,
}

impl Discretisation {
    /// Discretise over `dt_s`.
    pub fn new(dt_s: f64) -> Self {
        let mut a = Matrix4::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 2)] = 1.0;
        a[(2, 3)] = 1.0;
        let b = Vector4::new(0.0, 0.0, 0.0, 1.0);
        // exp(A dt) = Σ (A dt)^k / k!, and Γ = Σ A^k dt^(k+1) / (k+1)! B; A⁴ = 0.
        let mut phi = Matrix4::identity();
        let mut gamma_m = Matrix4::identity() * dt_s;
        let mut term = Matrix4::identity();
        let mut fact = 1.0;
        for k in 1..4i32 {
            term *= a;
            fact *= k as f64;
            phi += term * dt_s.powi(k) / fact;
            gamma_m += term * dt_s.powi(k + 1) / (fact * (k as f64 + 1.0));
        }
        Self {
            dt_s,
            phi,
            gamma: gamma_m * b,
        }
    }

    /// Coefficients of `(p, v, a, j, s)` that give derivative `order` (0 = position) after
    /// `tau_s` into a step (0 ≤ τ ≤ dt): `value = c · (p, v, a, j, s)`.
    pub fn sub_step_row(tau_s: f64, order: usize) -> [f64; 5] {
        let mut c = [0.0; 5];
        // d^order/dτ^order of Σ_i x_i τ^i / i!, for i = order..4.
        let mut f = 1.0;
        for (i, ci) in c.iter_mut().enumerate().skip(order) {
            let m = i - order;
            if m > 0 {
                f *= m as f64;
            }
            *ci = tau_s.powi(m as i32) / f;
        }
        c
    }
}

/// The exact step of the chain of integrators.
impl ChainState {
    /// Advance by `tau_s` with snap `s` held (exact).
    pub fn advance(&self, s: &Vector3<f64>, tau_s: f64) -> ChainState {
        let eval = |order: usize| -> Vector3<f64> {
            let c = Discretisation::sub_step_row(tau_s, order);
            self.p * c[0] + self.v * c[1] + self.a * c[2] + self.j * c[3] + s * c[4]
        };
        ChainState {
            p: eval(0),
            v: eval(1),
            a: eval(2),
            j: eval(3),
        }
    }
}

/// A plan: knots at `t0 + k·dt` (k = 0..=N) joined by the exact quartic of each held snap.
/// Outside its span it holds its first knot (before) or rests at its last knot (after).
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Time of knot 0, s (sim time).
    pub t0_s: f64,
    /// Knot spacing, s.
    pub dt_s: f64,
    /// Knot states, N + 1 of them (rolled out exactly from knot 0 and the snaps).
    pub knots: Vec<ChainState>,
    /// Held snap of each step, N of them, m/s⁴.
    pub snaps: Vec<Vector3<f64>>,
}

impl Plan {
    /// A plan that holds `p` at rest from `t0_s` on.
    pub fn hold(t0_s: f64, p: Vector3<f64>) -> Self {
        Self {
            t0_s,
            dt_s: 1.0,
            knots: vec![ChainState::at_rest(p)],
            snaps: Vec::new(),
        }
    }

    /// Roll the snaps out exactly from `start`.
    pub fn rollout(t0_s: f64, dt_s: f64, start: ChainState, snaps: Vec<Vector3<f64>>) -> Self {
        let mut knots = Vec::with_capacity(snaps.len() + 1);
        knots.push(start);
        for s in &snaps {
            let last = *knots.last().expect("non-empty");
            knots.push(last.advance(s, dt_s));
        }
        Self {
            t0_s,
            dt_s,
            knots,
            snaps,
        }
    }

    /// Number of steps N.
    pub fn steps(&self) -> usize {
        self.snaps.len()
    }

    /// Time of the last knot, s.
    pub fn end_s(&self) -> f64 {
        self.t0_s + self.dt_s * self.steps() as f64
    }

    /// Chain state and held snap at sim time `t_s`.
    pub fn state_at(&self, t_s: f64) -> (ChainState, Vector3<f64>) {
        let n = self.steps();
        if n == 0 || t_s <= self.t0_s {
            let k = self.knots[0];
            if n == 0 {
                return (ChainState::at_rest(k.p), Vector3::zeros());
            }
            return (k, self.snaps[0]);
        }
        let rel = (t_s - self.t0_s) / self.dt_s;
        if rel >= n as f64 {
            // Past the end: the last knot ends at rest (terminal constraint), hold it.
            return (ChainState::at_rest(self.knots[n].p), Vector3::zeros());
        }
        let k = (rel.floor() as usize).min(n - 1);
        let tau = t_s - (self.t0_s + k as f64 * self.dt_s);
        let s = self.snaps[k];
        (self.knots[k].advance(&s, tau), s)
    }

    /// Flat output at sim time `t_s` (zero yaw).
    pub fn sample(&self, t_s: f64) -> FlatOutput {
        let (x, s) = self.state_at(t_s);
        FlatOutput {
            p: x.p,
            v: x.v,
            a: x.a,
            j: x.j,
            s,
            ..Default::default()
        }
    }

    /// Positions of the curve sampled `per_step` times per step (plus the end), m.
    pub fn curve(&self, per_step: usize) -> Vec<Vector3<f64>> {
        let per = per_step.max(1);
        let mut out = Vec::with_capacity(self.steps() * per + 1);
        for k in 0..self.steps() {
            for m in 0..per {
                let tau = self.dt_s * m as f64 / per as f64;
                out.push(self.knots[k].advance(&self.snaps[k], tau).p);
            }
        }
        out.push(self.knots.last().expect("non-empty").p);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_matches_fine_integration() {
        let d = Discretisation::new(0.2);
        let x0 = Vector4::new(1.0, -0.5, 0.3, 2.0);
        let s = 7.0;
        let exact = d.phi * x0 + d.gamma * s;
        // RK4 with tiny steps on the continuous chain.
        let f = |x: &Vector4<f64>| Vector4::new(x[1], x[2], x[3], s);
        let mut x = x0;
        let h = 0.2 / 2000.0;
        for _ in 0..2000 {
            let k1 = f(&x);
            let k2 = f(&(x + k1 * (h / 2.0)));
            let k3 = f(&(x + k2 * (h / 2.0)));
            let k4 = f(&(x + k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        assert!((exact - x).norm() < 1e-12, "{exact} vs {x}");
        // And it is not Euler: Φ has the dt²/2 … entries.
        assert!((d.phi[(0, 2)] - 0.02).abs() < 1e-15);
        assert!((d.gamma[0] - 0.2f64.powi(4) / 24.0).abs() < 1e-15);
    }

    #[test]
    fn sub_step_rows_are_derivatives() {
        let x = ChainState {
            p: Vector3::new(1.0, 2.0, 3.0),
            v: Vector3::new(0.5, 0.0, -1.0),
            a: Vector3::new(0.1, 0.2, 0.3),
            j: Vector3::new(-1.0, 1.0, 0.0),
        };
        let s = Vector3::new(3.0, -2.0, 1.0);
        let d = Discretisation::new(0.3);
        let y = x.advance(&s, 0.3);
        for ax in 0..3 {
            let xv = Vector4::new(x.p[ax], x.v[ax], x.a[ax], x.j[ax]);
            let e = d.phi * xv + d.gamma * s[ax];
            assert!((e[0] - y.p[ax]).abs() < 1e-13);
            assert!((e[1] - y.v[ax]).abs() < 1e-13);
            assert!((e[2] - y.a[ax]).abs() < 1e-13);
            assert!((e[3] - y.j[ax]).abs() < 1e-13);
        }
    }

    #[test]
    fn plan_samples_are_continuous_and_rest_at_end() {
        let snaps = vec![Vector3::new(10.0, 0.0, 0.0), Vector3::new(-10.0, 0.0, 0.0)];
        let plan = Plan::rollout(1.0, 0.5, ChainState::at_rest(Vector3::zeros()), snaps);
        let a = plan.sample(1.5 - 1e-9);
        let b = plan.sample(1.5 + 1e-9);
        assert!((a.p - b.p).norm() < 1e-8 && (a.a - b.a).norm() < 1e-7);
        let after = plan.sample(10.0);
        assert_eq!(after.v, Vector3::zeros());
        assert_eq!(after.p, plan.knots[2].p);
    }
}

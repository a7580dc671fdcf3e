//! One convex subproblem of the MPC: a sparse QP (plus second-order cones for the sensing
//! ball) over the knot states, assembled for clarabel.
//!
//! Decision variables, stage by stage (an ordering that keeps the KKT system banded):
//! for knots `k = 1..N−1` the 12 values `(p, v, a, j)` per axis, and for knot `N` only `p`
//! (its `v = a = j = 0` is the terminal stop, substituted as constants, like knot 0's given
//! state). The snap is eliminated: `s_k = (j_{k+1} − j_k)/dt` is exact for the ZOH chain,
//! so the dynamics leave three equality rows per axis and step. Every constraint is a
//! [`Cut`]: a linear inequality on one derivative of the continuous plan at a time inside
//! a step (at a knot or between knots).

use nalgebra::Vector3;

use super::chain::Discretisation;
use crate::planning::flown::ChainState;
use crate::planning::sparse_qp::{Cones, QpData, Triplets};
pub use crate::planning::sparse_qp::{QpError, QpSettings, QpWorkspace};

/// A linear inequality `n · x⁽ᵒ⁾(t_k + τ) ≥ rhs` on derivative `order` of the plan at
/// `τ` into step `step` (`0 < τ ≤ dt`; `τ = dt` is knot `step + 1`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cut {
    /// Step index, 0..N−1.
    pub step: usize,
    /// Time into the step, s.
    pub tau_s: f64,
    /// Derivative order (0 = position).
    pub order: usize,
    /// Direction.
    pub normal: Vector3<f64>,
    /// Lower bound of `n · x`.
    pub rhs: f64,
}

/// A point of the plan that must stay inside a ball (the sensing sphere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallPoint {
    /// Step index, 0..N−1.
    pub step: usize,
    /// Time into the step, s (`dt` = the next knot).
    pub tau_s: f64,
}

/// Data of one QP.
#[derive(Clone, Debug)]
pub struct QpProblem {
    /// Plan start (knot 0), fixed.
    pub start: ChainState,
    /// Goal of the cost, m.
    pub goal: Vector3<f64>,
    /// Step, s.
    pub dt_s: f64,
    /// Number of steps N ≥ 1.
    pub steps: usize,
    /// Stage position weight.
    pub position_weight: f64,
    /// Snap weight.
    pub snap_weight: f64,
    /// Terminal position weight (already normalised).
    pub terminal_weight: f64,
    /// Per-axis limits of v, a, j, s.
    pub limits: [f64; 4],
    /// Limit of the vertical (z) acceleration, m/s² (≤ `limits[1]`; the thrust limits bound
    /// climbing harder than moving sideways).
    pub vertical_acceleration: f64,
    /// Which limit rows (each side apart) to include, by [`bound_index`]; `None` includes
    /// all.
    /// Leaving out limits that cannot be active keeps the KKT system small; the caller
    /// checks the solution against every limit.
    pub bound_mask: Option<Vec<bool>>,
    /// Linear cuts (obstacles, bounds, sub-knot limits).
    pub cuts: Vec<Cut>,
    /// Ball that `ball_points` must stay in: centre and radius.
    pub ball: Option<(Vector3<f64>, f64)>,
    /// Points constrained to the ball.
    pub ball_points: Vec<BallPoint>,
}

/// The QP's answer.
#[derive(Clone, Debug)]
pub struct QpSolution {
    /// Snaps s_0..s_{N−1}.
    pub snaps: Vec<Vector3<f64>>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Wall time of assembly and solver setup (equilibration, ordering) or in-place
    /// update, s.
    pub setup_s: f64,
    /// Wall time of the interior-point iterations, s.
    pub solve_s: f64,
}

/// Limits per step and axis in [`QpProblem::bound_mask`] (each with two sides).
pub const BOUND_ROWS: usize = 7;

/// Index in [`QpProblem::bound_mask`] of one side (`sign` > 0: `x ≤ limit`, else
/// `−x ≤ limit`) of a limit on `axis`: `order` 1, 2, 3 are v, a, j at knot `step + 1`; 4
/// is the snap of step `step`; 5 and 6 are the inner Bernstein coefficients of the cubic
/// v(τ) over step `step`, 7 the inner one of the quadratic a(τ). By the convex-hull
/// property of the Bernstein basis, rows 5–7 together with the knot limits bound v and a
/// over the whole step, not only at the knots. A plan rarely presses both sides of a limit
/// within one step, so the two sides are masked apart: the rows of the side it does not
/// approach stay out of the QP (the caller adds them if a solution breaks them).
pub fn bound_index(step: usize, axis: usize, order: usize, sign: f64) -> usize {
    2 * ((step * 3 + axis) * BOUND_ROWS + (order - 1)) + usize::from(sign < 0.0)
}

/// The inner Bernstein coefficients `(v b1, v b2, a b1)` of v(τ) and a(τ) over a step of
/// `dt_s` that starts at `(v, a, j)`.
pub fn bernstein_inner(v: f64, a: f64, j: f64, dt_s: f64) -> [f64; 3] {
    [
        v + a * dt_s / 3.0,
        v + 2.0 * a * dt_s / 3.0 + j * dt_s * dt_s / 6.0,
        a + j * dt_s / 2.0,
    ]
}

/// Most terms of a [`Lin`]: a cut at a sub-knot time has up to 6 per axis (p, v, a, j of
/// its knot and the two jerks of its snap), so 18.
const MAX_TERMS: usize = 18;

/// A sparse linear form `Σ c_i x_i + c0`, its terms inline (a QP assembles thousands of
/// these per replan: no allocation for any).
#[derive(Clone, Copy, Debug)]
struct Lin {
    terms: [(usize, f64); MAX_TERMS],
    len: usize,
    c0: f64,
}

impl Default for Lin {
    fn default() -> Self {
        Self::constant(0.0)
    }
}

impl Lin {
    /// The constant `c0`.
    fn constant(c0: f64) -> Self {
        Self {
            terms: [(0, 0.0); MAX_TERMS],
            len: 0,
            c0,
        }
    }

    /// The variable `x_i`.
    fn var(i: usize) -> Self {
        let mut l = Self::constant(0.0);
        l.push_term(i, 1.0);
        l
    }

    fn terms(&self) -> &[(usize, f64)] {
        &self.terms[..self.len]
    }

    fn push_term(&mut self, i: usize, c: f64) {
        assert!(
            self.len < MAX_TERMS,
            "a linear form of more than {MAX_TERMS} terms"
        );
        self.terms[self.len] = (i, c);
        self.len += 1;
    }

    fn add(&mut self, other: &Lin, scale: f64) {
        for &(i, c) in other.terms() {
            self.push_term(i, c * scale);
        }
        self.c0 += other.c0 * scale;
    }
}

/// Variable layout.
struct Layout {
    steps: usize,
}

impl Layout {
    fn n_vars(&self) -> usize {
        12 * self.steps - 9
    }

    /// State component `order` of `axis` at knot `k` as a linear form.
    fn comp(&self, start: &ChainState, k: usize, axis: usize, order: usize) -> Lin {
        if k == 0 {
            return Lin::constant(start.order(order)[axis]);
        }
        if k == self.steps && order > 0 {
            return Lin::default();
        }
        Lin::var(12 * (k - 1) + 3 * order + axis)
    }

    /// Snap of step k on `axis`.
    fn snap(&self, start: &ChainState, k: usize, axis: usize, dt: f64) -> Lin {
        let mut l = self.comp(start, k + 1, axis, 3);
        l.add(&self.comp(start, k, axis, 3), -1.0);
        let mut out = Lin::default();
        out.add(&l, 1.0 / dt);
        out
    }

    /// Derivative `order` on `axis` at `τ` into step `k`.
    fn at(
        &self,
        start: &ChainState,
        k: usize,
        tau: f64,
        axis: usize,
        order: usize,
        dt: f64,
    ) -> Lin {
        if (tau - dt).abs() <= 1e-12 * dt.max(1.0) {
            return self.comp(start, k + 1, axis, order);
        }
        let row = Discretisation::sub_step_row(tau, order);
        let mut out = Lin::default();
        for (o, &c) in row.iter().enumerate().take(4) {
            if c != 0.0 {
                out.add(&self.comp(start, k, axis, o), c);
            }
        }
        if row[4] != 0.0 {
            out.add(&self.snap(start, k, axis, dt), row[4]);
        }
        out
    }
}

/// Assembles rows of `A x + s = b` for one cone kind.
#[derive(Default)]
struct Rows {
    a: Triplets,
    b: Vec<f64>,
}

impl Rows {
    /// `x ≤ limit` (when `upper`) and `−x ≤ limit` (when `lower`), as rows `… ≤ 0`.
    fn push_bounds(&mut self, x: &Lin, limit: f64, upper: bool, lower: bool) {
        if upper {
            let mut up = *x;
            up.c0 -= limit;
            self.push(&up);
        }
        if lower {
            let mut lo = Lin::default();
            lo.add(x, -1.0);
            lo.c0 -= limit;
            self.push(&lo);
        }
    }

    /// Row `lin(x) = 0` (zero cone) or `lin(x) ≤ 0` (nonnegative cone).
    fn push(&mut self, lin: &Lin) {
        let r = self.b.len();
        for &(c, v) in lin.terms() {
            self.a.push(r, c, v);
        }
        self.b.push(-lin.c0);
    }
    fn len(&self) -> usize {
        self.b.len()
    }
}

/// Objective `½ xᵀPx + qᵀx` accumulated from weighted squares.
struct Objective {
    p: Triplets,
    q: Vec<f64>,
}

impl Objective {
    /// Add `w (lin(x))²`.
    fn add_square(&mut self, w: f64, lin: &Lin) {
        if w == 0.0 {
            return;
        }
        for &(a, ca) in lin.terms() {
            for &(b, cb) in lin.terms() {
                if a <= b {
                    // P_ab = 2w·c_a·c_b (upper triangle; repeated indices add up correctly).
                    self.p.push(a, b, 2.0 * w * ca * cb);
                }
            }
            self.q[a] += 2.0 * w * lin.c0 * ca;
        }
    }
}

impl QpProblem {
    /// Limit of derivative `order` (1 = v … 4 = s) on axis `ax`.
    pub fn limit(&self, order: usize, ax: usize) -> f64 {
        if order == 2 && ax == 2 {
            self.vertical_acceleration.min(self.limits[1])
        } else {
            self.limits[order - 1]
        }
    }

    /// Step `k`'s rows on axis `ax`: its cost, its dynamics, and the bounds on its snap,
    /// its Bernstein coefficients and the next knot's v, a, j (those `bound_mask` keeps).
    fn step_rows(
        &self,
        k: usize,
        ax: usize,
        phi: &Discretisation,
        obj: &mut Objective,
        eq: &mut Rows,
        ineq: &mut Rows,
    ) {
        let n_steps = self.steps;
        let lay = Layout { steps: n_steps };
        let dt = self.dt_s;
        let st = &self.start;
        // Cost.
        let mut e = lay.comp(st, k + 1, ax, 0);
        e.c0 -= self.goal[ax];
        obj.add_square(self.position_weight, &e);
        if k + 1 == n_steps {
            obj.add_square(self.terminal_weight, &e);
        }
        let s = lay.snap(st, k, ax, dt);
        obj.add_square(self.snap_weight, &s);
        // Dynamics: x_{k+1}[o] = Σ Φ[o][i] x_k[i] + Γ[o] s_k, o = p, v, a.
        for o in 0..3 {
            let mut row = lay.comp(st, k + 1, ax, o);
            for i in o..4 {
                let c = phi.phi[(o, i)];
                if c != 0.0 {
                    row.add(&lay.comp(st, k, ax, i), -c);
                }
            }
            row.add(&s, -phi.gamma[o]);
            eq.push(&row);
        }
        let wanted = |order: usize, sign: f64| {
            self.bound_mask
                .as_ref()
                .is_none_or(|m| m[bound_index(k, ax, order, sign)])
        };
        // Snap bounds ±s ≤ s_max.
        ineq.push_bounds(&s, self.limits[3], wanted(4, 1.0), wanted(4, -1.0));
        // Bernstein rows over step k (k ≥ 1: step 0 starts from constants).
        if k >= 1 {
            for (order, c, limit) in [
                (5, [1.0, dt / 3.0, 0.0], self.limits[0]),
                (6, [1.0, 2.0 * dt / 3.0, dt * dt / 6.0], self.limits[0]),
                (7, [0.0, 1.0, dt / 2.0], self.limit(2, ax)),
            ] {
                let (upper, lower) = (wanted(order, 1.0), wanted(order, -1.0));
                if !upper && !lower {
                    continue;
                }
                let mut b = Lin::default();
                for (o, &ci) in c.iter().enumerate() {
                    if ci != 0.0 {
                        b.add(&lay.comp(st, k, ax, o + 1), ci);
                    }
                }
                ineq.push_bounds(&b, limit, upper, lower);
            }
        }
        // v, a, j bounds at knots 1..N−1 (knot N is at rest).
        if k + 1 < n_steps {
            for o in 1..4 {
                let x = lay.comp(st, k + 1, ax, o);
                ineq.push_bounds(&x, self.limit(o, ax), wanted(o, 1.0), wanted(o, -1.0));
            }
        }
    }

    /// Assemble and solve with a new clarabel solver.
    pub fn solve(&self, settings: &QpSettings) -> Result<QpSolution, QpError> {
        self.solve_in(settings, &mut QpWorkspace::default())
    }

    /// Assemble and solve in `workspace` (in place when the previous QP solved there had
    /// the same sparsity).
    pub fn solve_in(
        &self,
        settings: &QpSettings,
        workspace: &mut QpWorkspace,
    ) -> Result<QpSolution, QpError> {
        let clock = std::time::Instant::now();
        let n_steps = self.steps;
        assert!(n_steps >= 1, "a QP needs at least one step");
        let lay = Layout { steps: n_steps };
        let n = lay.n_vars();
        let dt = self.dt_s;
        let st = &self.start;
        let mut obj = Objective {
            p: Triplets::default(),
            q: vec![0.0; n],
        };
        let mut eq = Rows::default();
        let mut ineq = Rows::default();
        let mut soc = Rows::default();
        let phi = Discretisation::new(dt);

        for k in 0..n_steps {
            for ax in 0..3 {
                self.step_rows(k, ax, &phi, &mut obj, &mut eq, &mut ineq);
            }
        }
        for cut in &self.cuts {
            // n·x ≥ rhs  ⇔  rhs − n·x ≤ 0.
            let mut row = Lin::constant(cut.rhs);
            for ax in 0..3 {
                if cut.normal[ax] != 0.0 {
                    row.add(
                        &lay.at(st, cut.step, cut.tau_s, ax, cut.order, dt),
                        -cut.normal[ax],
                    );
                }
            }
            ineq.push(&row);
        }
        let mut socs = 0;
        if let Some((c, r)) = self.ball {
            for bp in &self.ball_points {
                // s = (r, c − p) ∈ SOC: row 0 is the constant r; rows 1..3 are p − c with A = I.
                soc.push(&Lin::constant(-r));
                for ax in 0..3 {
                    let mut p = lay.at(st, bp.step, bp.tau_s, ax, 0, dt);
                    // Row: A x + s = b with s = c − p ⇒ A = coefficients of p, b = c − p.c0.
                    p.c0 -= c[ax];
                    soc.push(&p);
                }
                socs += 1;
            }
        }
        // Stack rows: zero cone, nonnegative cone, SOCs.
        let mut a = Triplets::with_capacity(eq.a.len() + ineq.a.len() + soc.a.len());
        let mut b = Vec::with_capacity(eq.len() + ineq.len() + soc.len());
        let mut off = 0;
        for rows in [&eq, &ineq, &soc] {
            a.i.extend(rows.a.i.iter().map(|r| r + off));
            a.j.extend_from_slice(&rows.a.j);
            a.v.extend_from_slice(&rows.a.v);
            b.extend_from_slice(&rows.b);
            off += rows.len();
        }
        let data = QpData {
            n,
            p: obj.p,
            q: obj.q,
            a,
            b,
            cones: Cones {
                zero: eq.len(),
                nonnegative: ineq.len(),
                second_order: vec![4; socs],
            },
        };
        let assembly_s = clock.elapsed().as_secs_f64();
        let sol = workspace.solve(&data, settings)?;
        let x = &sol.x;
        let snaps = (0..n_steps)
            .map(|k| {
                let mut s = Vector3::zeros();
                for ax in 0..3 {
                    let l = lay.snap(st, k, ax, dt);
                    s[ax] = l.c0 + l.terms().iter().map(|&(i, c)| c * x[i]).sum::<f64>();
                }
                s
            })
            .collect();
        Ok(QpSolution {
            snaps,
            iterations: sol.iterations,
            setup_s: assembly_s + sol.setup_s,
            solve_s: sol.solve_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::integrator::chain::Plan;

    fn problem() -> QpProblem {
        QpProblem {
            start: ChainState {
                p: Vector3::new(0.0, 0.0, 1.0),
                v: Vector3::new(1.0, 0.0, 0.0),
                ..Default::default()
            },
            goal: Vector3::new(4.0, 1.0, 1.0),
            dt_s: 0.2,
            steps: 15,
            position_weight: 1.0,
            snap_weight: 1e-3,
            terminal_weight: 0.0,
            limits: [2.0, 3.0, 10.0, 100.0],
            vertical_acceleration: 3.0,
            bound_mask: None,
            cuts: Vec::new(),
            ball: None,
            ball_points: Vec::new(),
        }
    }

    fn settings() -> QpSettings {
        QpSettings {
            tolerance: 1e-8,
            gap_tolerance: 1e-8,
            max_iterations: 100,
            iterative_refinement: true,
            equilibrate: true,
        }
    }

    #[test]
    fn solution_ends_at_rest_and_keeps_every_limit_and_cut() {
        let mut qp = problem();
        // A wall x ≤ 3 at every knot.
        qp.cuts = (0..15)
            .map(|k| Cut {
                step: k,
                tau_s: 0.2,
                order: 0,
                normal: -Vector3::x(),
                rhs: -3.0,
            })
            .collect();
        let sol = qp.solve(&settings()).unwrap();
        let plan = Plan::rollout(0.0, 0.2, qp.start, sol.snaps.clone());
        let end = plan.knots.last().unwrap();
        assert!(
            end.v.norm() < 1e-6 && end.a.norm() < 1e-6 && end.j.norm() < 1e-6,
            "{end:?}"
        );
        for k in &plan.knots[1..] {
            assert!(k.p.x <= 3.0 + 1e-6);
            assert!(
                k.v.amax() <= 2.0 + 1e-6 && k.a.amax() <= 3.0 + 1e-6 && k.j.amax() <= 10.0 + 1e-6
            );
        }
        assert!(sol.snaps.iter().all(|s| s.amax() <= 100.0 + 1e-6));
        // The wall is active: the plan presses against it.
        assert!(plan.knots.iter().any(|k| k.p.x > 2.99));
    }

    #[test]
    fn bernstein_rows_bound_v_and_a_between_knots() {
        // Tight velocity limit: with all rows (mask None) the Bernstein rows are in.
        let mut qp = problem();
        qp.limits[0] = 1.2;
        let sol = qp.solve(&settings()).unwrap();
        let plan = Plan::rollout(0.0, 0.2, qp.start, sol.snaps);
        for k in 1..15 {
            for i in 0..=50 {
                let t = 0.2 * (k as f64 + i as f64 / 50.0);
                let x = plan.sample(t);
                assert!(x.v.amax() <= 1.2 + 1e-6, "v {} at {t}", x.v.amax());
                assert!(x.a.amax() <= 3.0 + 1e-6, "a {} at {t}", x.a.amax());
            }
        }
        let b = bernstein_inner(1.0, 2.0, -3.0, 0.3);
        assert!(
            (b[0] - 1.2).abs() < 1e-12
                && (b[1] - (1.0 + 0.4 - 0.045)).abs() < 1e-12
                && (b[2] - 1.55).abs() < 1e-12
        );
    }

    #[test]
    fn infeasible_problems_say_so() {
        let mut qp = problem();
        // x ≥ 50 at the first knot is out of reach in 0.2 s.
        qp.cuts.push(Cut {
            step: 0,
            tau_s: 0.2,
            order: 0,
            normal: Vector3::x(),
            rhs: 50.0,
        });
        let e = qp.solve(&settings()).unwrap_err();
        assert!(e.is_infeasible(), "{e}");
    }
}

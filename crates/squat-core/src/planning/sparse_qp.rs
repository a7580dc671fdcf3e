//! The sparse-QP layer both formulations solve their subproblems with: triplets to CSC,
//! clarabel's settings, its status mapped to one error type, and a [`QpWorkspace`] that
//! keeps the last clarabel solver and updates its data in place when the next QP has the
//! same sparsity (so the KKT matrix's ordering and symbolic factorisation are not redone).
//!
//! A QP is `min ½ xᵀPx + qᵀx  s.t.  A x + s = b,  s ∈ K`, with the rows of `A` stacked as
//! [`Cones`]: zero cone (equalities), nonnegative cone (`A x ≤ b`), then second-order cones.
//!
//! In-place updates (clarabel 0.11's `update_P`/`update_q`/`update_A`/`update_b`) keep the
//! equilibration computed from the *first* data the solver was built with. Without
//! equilibration that changes nothing: the reused solver runs the same arithmetic as a new
//! one and its answer is bit-identical (tested). With equilibration the stale scaling would
//! change the iterates, so a QP with `equilibrate` set is always solved by a new solver.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Solver settings of a QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings {
    /// Feasibility tolerance (clarabel's `tol_feas`: primal and dual residuals relative
    /// to the data's norms). This one decides how far a solution may break a constraint.
    pub tolerance: f64,
    /// Duality-gap tolerance (clarabel's `tol_gap_abs` and `tol_gap_rel`): how close the
    /// cost must be to the optimum. A plan needs far less accuracy here than in
    /// feasibility; a loose gap saves interior-point iterations.
    pub gap_tolerance: f64,
    /// Iteration limit.
    pub max_iterations: u32,
    /// Iterative refinement of every KKT solve (clarabel's default; costs about 40 % of
    /// the solve time on these well-scaled QPs).
    pub iterative_refinement: bool,
    /// Clarabel's Ruiz equilibration of the data (a QP with it is never solved in place).
    pub equilibrate: bool,
}

impl QpSettings {
    fn clarabel(&self) -> Result<DefaultSettings<f64>, QpError> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(self.max_iterations)
            .tol_gap_abs(self.gap_tolerance)
            .tol_gap_rel(self.gap_tolerance)
            .tol_feas(self.tolerance)
            .iterative_refinement_enable(self.iterative_refinement)
            .equilibrate_enable(self.equilibrate)
            // No presolve and no dropped zeros: the data stay updatable in place (neither
            // ever applies to these QPs, which have no infinite bound).
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .build()
            .map_err(|e| QpError::Setup(e.to_string()))
    }
}

/// Why a QP gave no solution.
#[derive(Clone, Debug, PartialEq)]
pub enum QpError {
    /// Clarabel rejected the data or the settings.
    Setup(String),
    /// Solver status other than solved (iteration limit, numerical trouble, dual
    /// infeasibility).
    Status(String),
    /// Clarabel certified (primal) infeasibility.
    Infeasible(String),
}

impl QpError {
    /// Whether the QP was found infeasible (rather than unsolved).
    pub fn is_infeasible(&self) -> bool {
        matches!(self, QpError::Infeasible(_))
    }
}

impl std::fmt::Display for QpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            QpError::Setup(s) => write!(f, "QP setup failed: {s}"),
            QpError::Status(s) => write!(f, "QP not solved: {s}"),
            QpError::Infeasible(s) => write!(f, "QP infeasible: {s}"),
        }
    }
}

/// Entries `(row, column, value)` of a sparse matrix; repeated positions add up.
#[derive(Clone, Debug, Default)]
pub struct Triplets {
    /// Row indices.
    pub i: Vec<usize>,
    /// Column indices.
    pub j: Vec<usize>,
    /// Values.
    pub v: Vec<f64>,
}

impl Triplets {
    /// An empty set with room for `nnz` entries.
    pub fn with_capacity(nnz: usize) -> Self {
        Self {
            i: Vec::with_capacity(nnz),
            j: Vec::with_capacity(nnz),
            v: Vec::with_capacity(nnz),
        }
    }

    /// Add `value` at `(row, col)` (kept even when zero: the sparsity is what the caller
    /// builds, not what the values happen to be).
    pub fn push(&mut self, row: usize, col: usize, value: f64) {
        self.i.push(row);
        self.j.push(col);
        self.v.push(value);
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.v.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.v.is_empty()
    }

    /// The `m × n` CSC matrix (rows sorted within each column, repeated entries summed),
    /// by a counting sort over the columns.
    fn to_csc(&self, m: usize, n: usize) -> CscMatrix<f64> {
        let mut colptr = vec![0usize; n + 1];
        for &c in &self.j {
            colptr[c + 1] += 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        let mut next = colptr.clone();
        let nnz = self.v.len();
        let mut rows = vec![0usize; nnz];
        let mut vals = vec![0.0; nnz];
        for ((&r, &c), &v) in self.i.iter().zip(&self.j).zip(&self.v) {
            debug_assert!(r < m && c < n, "entry ({r}, {c}) outside {m} × {n}");
            rows[next[c]] = r;
            vals[next[c]] = v;
            next[c] += 1;
        }
        // Sort each (short) column by row and sum repeats, compacting in place.
        let mut out_ptr = vec![0usize; n + 1];
        let mut w = 0;
        let mut col: Vec<(usize, f64)> = Vec::new();
        for c in 0..n {
            col.clear();
            col.extend(
                rows[colptr[c]..colptr[c + 1]]
                    .iter()
                    .copied()
                    .zip(vals[colptr[c]..colptr[c + 1]].iter().copied()),
            );
            // Stable: repeated entries add up in insertion order (as clarabel's own
            // triplet constructor does).
            col.sort_by_key(|&(r, _)| r);
            let start = w;
            for &(r, v) in &col {
                if w > start && rows[w - 1] == r {
                    vals[w - 1] += v;
                } else {
                    rows[w] = r;
                    vals[w] = v;
                    w += 1;
                }
            }
            out_ptr[c + 1] = w;
        }
        rows.truncate(w);
        vals.truncate(w);
        CscMatrix::new(m, n, out_ptr, rows, vals)
    }
}

/// Row counts of the cone blocks of `A`, in row order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Cones {
    /// Equality rows.
    pub zero: usize,
    /// Inequality rows `a·x ≤ b`.
    pub nonnegative: usize,
    /// Dimensions of the second-order cones that follow.
    pub second_order: Vec<usize>,
}

impl Cones {
    /// Total rows.
    pub fn rows(&self) -> usize {
        self.zero + self.nonnegative + self.second_order.iter().sum::<usize>()
    }

    fn clarabel(&self) -> Vec<SupportedConeT<f64>> {
        let mut c = vec![
            SupportedConeT::ZeroConeT(self.zero),
            SupportedConeT::NonnegativeConeT(self.nonnegative),
        ];
        c.extend(
            self.second_order
                .iter()
                .map(|&d| SupportedConeT::SecondOrderConeT(d)),
        );
        c
    }
}

/// One QP's data.
#[derive(Clone, Debug, Default)]
pub struct QpData {
    /// Number of variables.
    pub n: usize,
    /// Upper triangle of `P` (entries with `i ≤ j`).
    pub p: Triplets,
    /// Linear cost.
    pub q: Vec<f64>,
    /// Constraint rows, stacked as `cones` says.
    pub a: Triplets,
    /// Right-hand side.
    pub b: Vec<f64>,
    /// Cone blocks.
    pub cones: Cones,
}

/// Clarabel's answer.
#[derive(Clone, Debug)]
pub struct QpAnswer {
    /// Primal solution.
    pub x: Vec<f64>,
    /// Dual solution (one multiplier per row).
    pub z: Vec<f64>,
    /// Objective value.
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Wall time of the CSC build and solver setup (or in-place update), s.
    pub setup_s: f64,
    /// Wall time of the interior-point iterations, s.
    pub solve_s: f64,
    /// Whether the previous solver was updated in place (same sparsity and settings).
    pub reused: bool,
}

/// The last solver and the data it holds now.
struct Cached {
    solver: DefaultSolver<f64>,
    settings: QpSettings,
    cones: Cones,
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
}

impl Cached {
    fn new(
        p: CscMatrix<f64>,
        q: Vec<f64>,
        a: CscMatrix<f64>,
        b: Vec<f64>,
        cones: Cones,
        settings: QpSettings,
    ) -> Result<Self, QpError> {
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones.clarabel(), settings.clarabel()?)
            .map_err(|e| QpError::Setup(e.to_string()))?;
        Ok(Self {
            solver,
            settings,
            cones,
            p,
            q,
            a,
            b,
        })
    }
}

/// Keeps the last clarabel solver for in-place updates. A clarabel solver cannot be
/// copied: a clone builds a new one from the last QP's data, so a copied planner solves its
/// next QP the way the original would (and a reused solver answers bit for bit as a new
/// one would anyway).
#[derive(Default)]
pub struct QpWorkspace {
    cached: Option<Cached>,
    reused: usize,
    built: usize,
}

impl Clone for QpWorkspace {
    fn clone(&self) -> Self {
        let cached = self.cached.as_ref().and_then(|c| {
            Cached::new(
                c.p.clone(),
                c.q.clone(),
                c.a.clone(),
                c.b.clone(),
                c.cones.clone(),
                c.settings,
            )
            .ok()
        });
        Self {
            cached,
            reused: self.reused,
            built: self.built,
        }
    }
}

impl std::fmt::Debug for QpWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpWorkspace")
            .field("cached", &self.cached.is_some())
            .field("reused", &self.reused)
            .field("built", &self.built)
            .finish()
    }
}

impl QpWorkspace {
    /// QPs solved by updating the previous solver in place, and by a new solver.
    pub fn counts(&self) -> (usize, usize) {
        (self.reused, self.built)
    }

    /// Solve `data`: in place when the previous QP had the same sparsity, cones and
    /// settings (and no equilibration), else with a new solver that is kept for the next.
    pub fn solve(&mut self, data: &QpData, settings: &QpSettings) -> Result<QpAnswer, QpError> {
        let clock = std::time::Instant::now();
        let m = data.cones.rows();
        if data.b.len() != m || data.q.len() != data.n {
            return Err(QpError::Setup(format!(
                "{} rows of b for {m} cone rows, {} entries of q for {} variables",
                data.b.len(),
                data.q.len(),
                data.n
            )));
        }
        let p = data.p.to_csc(data.n, data.n);
        let a = data.a.to_csc(m, data.n);
        let same = |c: &Cached| {
            !settings.equilibrate
                && c.settings == *settings
                && c.cones == data.cones
                && c.p.colptr == p.colptr
                && c.p.rowval == p.rowval
                && c.a.colptr == a.colptr
                && c.a.rowval == a.rowval
        };
        let reused = match self.cached.as_mut().filter(|c| same(c)) {
            Some(c) => {
                let s = &mut c.solver;
                s.update_P(&p.nzval)
                    .and_then(|_| s.update_q(&data.q))
                    .and_then(|_| s.update_A(&a.nzval))
                    .and_then(|_| s.update_b(&data.b))
                    .map_err(|e| QpError::Setup(e.to_string()))?;
                c.p.nzval.copy_from_slice(&p.nzval);
                c.q.copy_from_slice(&data.q);
                c.a.nzval.copy_from_slice(&a.nzval);
                c.b.copy_from_slice(&data.b);
                self.reused += 1;
                true
            }
            None => {
                self.cached = None;
                self.cached = Some(Cached::new(
                    p,
                    data.q.clone(),
                    a,
                    data.b.clone(),
                    data.cones.clone(),
                    *settings,
                )?);
                self.built += 1;
                false
            }
        };
        let solver = &mut self.cached.as_mut().expect("a solver was just set").solver;
        let setup_s = clock.elapsed().as_secs_f64();
        solver.solve();
        let solve_s = clock.elapsed().as_secs_f64() - setup_s;
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            s @ (SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible) => {
                return Err(QpError::Infeasible(format!("{s:?}")));
            }
            s => return Err(QpError::Status(format!("{s:?}"))),
        }
        Ok(QpAnswer {
            x: sol.x.clone(),
            z: sol.z.clone(),
            objective: sol.obj_val,
            iterations: sol.iterations,
            setup_s,
            solve_s,
            reused,
        })
    }
}

/// Solve `data` once with a new solver.
pub fn solve(data: &QpData, settings: &QpSettings) -> Result<QpAnswer, QpError> {
    QpWorkspace::default().solve(data, settings)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½‖x‖² + qᵀx s.t. x₀ + x₁ = 1, x ≤ u, ‖(1, x₀, x₁)‖ second-order cone.
    fn data(q: [f64; 3], u: f64) -> QpData {
        let mut p = Triplets::default();
        for k in 0..3 {
            p.push(k, k, 0.5);
            // Repeated entries add up.
            p.push(k, k, 0.5);
        }
        p.push(0, 1, 0.1);
        let mut a = Triplets::default();
        a.push(0, 0, 1.0);
        a.push(0, 1, 1.0);
        for k in 0..3 {
            a.push(1 + k, k, 1.0);
        }
        // SOC: s = (2, −x₀, −x₁) ∈ Q³ ⇔ ‖(x₀, x₁)‖ ≤ 2.
        a.push(5, 0, 1.0);
        a.push(6, 1, 1.0);
        QpData {
            n: 3,
            p,
            q: q.to_vec(),
            a,
            b: vec![1.0, u, u, u, 2.0, 0.0, 0.0],
            cones: Cones {
                zero: 1,
                nonnegative: 3,
                second_order: vec![3],
            },
        }
    }

    fn settings() -> QpSettings {
        QpSettings {
            tolerance: 1e-9,
            gap_tolerance: 1e-9,
            max_iterations: 50,
            iterative_refinement: false,
            equilibrate: false,
        }
    }

    #[test]
    fn csc_sorts_rows_and_sums_repeats() {
        let mut t = Triplets::default();
        t.push(2, 0, 1.0);
        t.push(0, 0, 2.0);
        t.push(2, 0, 3.0);
        t.push(1, 2, 0.0);
        let m = t.to_csc(3, 3);
        assert_eq!(m.colptr, vec![0, 2, 2, 3]);
        assert_eq!(m.rowval, vec![0, 2, 1]);
        assert_eq!(m.nzval, vec![2.0, 4.0, 0.0]);
    }

    #[test]
    fn answers_the_kkt_conditions_and_maps_infeasibility() {
        let ans = solve(&data([-1.0, 0.0, 2.0], 10.0), &settings()).unwrap();
        let x = &ans.x;
        assert!((x[0] + x[1] - 1.0).abs() < 1e-8, "{x:?}");
        // Stationarity of the reduced problem in x₂ (decoupled): x₂ = −q₂.
        assert!((x[2] + 2.0).abs() < 1e-6, "{x:?}");
        // x ≤ −1 with x₀ + x₁ = 1 is infeasible.
        let e = solve(&data([0.0; 3], -1.0), &settings()).unwrap_err();
        assert!(e.is_infeasible(), "{e}");
        let bad = QpData {
            b: vec![0.0],
            ..data([0.0; 3], 1.0)
        };
        assert!(matches!(solve(&bad, &settings()), Err(QpError::Setup(_))));
    }

    #[test]
    fn in_place_updates_give_the_new_solvers_answer_bit_for_bit() {
        let mut ws = QpWorkspace::default();
        let first = ws
            .solve(&data([-1.0, 0.0, 2.0], 10.0), &settings())
            .unwrap();
        assert!(!first.reused);
        // Same sparsity, other values: updated in place.
        let mut d = data([3.0, -1.0, 0.5], 0.8);
        d.p.v[6] = -0.2;
        d.a.v[0] = 2.0;
        let upd = ws.solve(&d, &settings()).unwrap();
        assert!(upd.reused);
        let fresh = solve(&d, &settings()).unwrap();
        assert_eq!(upd.x, fresh.x);
        assert_eq!(upd.z, fresh.z);
        assert_eq!(upd.iterations, fresh.iterations);
        assert!(
            (upd.x[0] - first.x[0]).abs() > 1e-3,
            "the new data were used"
        );
        // Another sparsity, or equilibration: a new solver.
        let mut other = d.clone();
        other.a.push(1, 2, 1.0);
        assert!(!ws.solve(&other, &settings()).unwrap().reused);
        let eq = QpSettings {
            equilibrate: true,
            ..settings()
        };
        assert!(!ws.solve(&other, &eq).unwrap().reused);
        assert!(!ws.solve(&other, &eq).unwrap().reused);
        assert_eq!(ws.counts(), (1, 4));
        // A clone holds a solver of the last data: the next QP of that sparsity is solved
        // in place there too, with the same answer.
        let mut ws = QpWorkspace::default();
        ws.solve(&data([-1.0, 0.0, 2.0], 10.0), &settings())
            .unwrap();
        let mut copy = ws.clone();
        let a = ws.solve(&d, &settings()).unwrap();
        let b = copy.solve(&d, &settings()).unwrap();
        assert!(a.reused && b.reused);
        assert_eq!(a.x, b.x);
    }
}

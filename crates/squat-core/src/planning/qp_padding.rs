//! Inequality-row slots of a [`QpWorkspace`](super::sparse_qp::QpWorkspace): how a QP is
//! padded so that the QPs of the next replans fit the solver built for it, and how a later
//! QP's rows are placed in those slots.
//!
//! Clarabel can update a solver's data in place only when the sparsity is the same; its
//! setup (the KKT matrix's ordering and symbolic factorisation) is then skipped. A receding
//! horizon's QPs keep most of their rows from one replan to the next, but one stage
//! earlier: a constraint at knot `k` is, a replan later, the same kind of row at knot
//! `k − 1`, with every column one stage lower. So when a solver is built, every inequality
//! row is also laid out (as an all-zero row `0 ≤ 1`) shifted by one to
//! `stages_ahead` stages; a later QP whose rows (equalities and cones in order, inequalities
//! in any order) each find a free slot of the same columns fills them, and the slots it
//! leaves are `0 ≤ 1` (a slack fixed at 1, no effect on the solution).

use std::collections::{BTreeMap, HashMap};

use super::sparse_qp::{Cones, QpData, RowPadding, Triplets};

/// Right-hand side of an unused slot: `0·x + s = 1`, `s ≥ 0`.
const UNUSED_RHS: f64 = 1.0;

/// The sorted, distinct columns of each of the `m` rows of `a`.
pub(super) fn row_patterns(a: &Triplets, m: usize) -> Vec<Vec<usize>> {
    let mut rows = vec![Vec::new(); m];
    for (&i, &j) in a.i.iter().zip(&a.j) {
        rows[i].push(j);
    }
    for r in &mut rows {
        r.sort_unstable();
        r.dedup();
    }
    rows
}

/// A QP laid out in a solver's rows: the data the solver holds, and the solver row of each
/// of the QP's rows.
pub(super) struct Placed {
    /// The QP with the slots' rows.
    pub data: QpData,
    /// Solver row of each QP row.
    pub row_of: Vec<usize>,
    /// Columns of each solver row (set when a new layout was made).
    pub patterns: Option<Vec<Vec<usize>>>,
}

/// Place `data` (with row patterns `rows`) in the slots `slots` of a solver with cones
/// `cones` and `n` variables: equality and second-order rows must match in order, each
/// inequality row takes the first free slot with its columns. `None` when one does not fit.
pub(super) fn fit(
    data: &QpData,
    rows: &[Vec<usize>],
    slots: &[Vec<usize>],
    cones: &Cones,
    n: usize,
) -> Option<Placed> {
    let (z, nn, cn) = (data.cones.zero, data.cones.nonnegative, cones.nonnegative);
    if n != data.n
        || cones.zero != z
        || cones.second_order != data.cones.second_order
        || rows[..z] != slots[..z]
        || rows[z + nn..] != slots[z + cn..]
    {
        return None;
    }
    let mut free: HashMap<&[usize], Vec<usize>> = HashMap::new();
    for r in (z..z + cn).rev() {
        free.entry(slots[r].as_slice()).or_default().push(r);
    }
    let mut row_of = Vec::with_capacity(rows.len());
    row_of.extend(0..z);
    for row in &rows[z..z + nn] {
        row_of.push(free.get_mut(row.as_slice())?.pop()?);
    }
    row_of.extend(z + cn..slots.len());
    let mut unused: Vec<usize> = free.into_values().flatten().collect();
    unused.sort_unstable();
    Some(Placed {
        data: laid_out(data, &row_of, slots.len(), cn, &unused, slots),
        row_of,
        patterns: None,
    })
}

/// A new layout of `data`: its rows in order, then after its inequalities one zero slot for
/// each inequality row shifted by 1..=`stages_ahead` stages that the QP does not already
/// hold (as a multiset: a pattern held twice is padded twice).
pub(super) fn pad(data: &QpData, rows: &[Vec<usize>], padding: RowPadding) -> Placed {
    let (z, nn) = (data.cones.zero, data.cones.nonnegative);
    let mut have: BTreeMap<&[usize], usize> = BTreeMap::new();
    for row in &rows[z..z + nn] {
        *have.entry(row.as_slice()).or_default() += 1;
    }
    let mut want: BTreeMap<Vec<usize>, usize> = BTreeMap::new();
    for d in 1..=padding.stages_ahead {
        let off = d * padding.stage_columns;
        for (&pat, &count) in &have {
            if pat.first().is_some_and(|&c| c >= off) {
                let shifted: Vec<usize> = pat.iter().map(|c| c - off).collect();
                let w = want.entry(shifted).or_default();
                *w = (*w).max(count);
            }
        }
    }
    let mut extra: Vec<Vec<usize>> = Vec::new();
    for (pat, w) in want {
        let held = have.get(pat.as_slice()).copied().unwrap_or(0);
        for _ in held..w {
            extra.push(pat.clone());
        }
    }
    let n_extra = extra.len();
    let mut row_of: Vec<usize> = (0..z + nn).collect();
    row_of.extend((z + nn..rows.len()).map(|r| r + n_extra));
    let mut patterns = Vec::with_capacity(rows.len() + n_extra);
    patterns.extend_from_slice(&rows[..z + nn]);
    patterns.extend(extra);
    patterns.extend_from_slice(&rows[z + nn..]);
    let unused: Vec<usize> = (z + nn..z + nn + n_extra).collect();
    let data = laid_out(
        data,
        &row_of,
        patterns.len(),
        nn + n_extra,
        &unused,
        &patterns,
    );
    Placed {
        data,
        row_of,
        patterns: Some(patterns),
    }
}

/// `data` with row `r` moved to `row_of[r]` of `m` rows (`nonnegative` of them
/// inequalities), and the `unused` rows zero (with their columns from `slots`).
fn laid_out(
    data: &QpData,
    row_of: &[usize],
    m: usize,
    nonnegative: usize,
    unused: &[usize],
    slots: &[Vec<usize>],
) -> QpData {
    let zeros: usize = unused.iter().map(|&r| slots[r].len()).sum();
    let mut a = Triplets::with_capacity(data.a.len() + zeros);
    for ((&i, &j), &v) in data.a.i.iter().zip(&data.a.j).zip(&data.a.v) {
        a.push(row_of[i], j, v);
    }
    let mut b = vec![UNUSED_RHS; m];
    for (&r, &v) in row_of.iter().zip(&data.b) {
        b[r] = v;
    }
    for &r in unused {
        for &c in &slots[r] {
            a.push(r, c, 0.0);
        }
    }
    QpData {
        n: data.n,
        p: data.p.clone(),
        q: data.q.clone(),
        a,
        b,
        cones: Cones {
            nonnegative,
            ..data.cones.clone()
        },
        padding: None,
    }
}

#[cfg(test)]
mod tests {
    use super::super::sparse_qp::{QpSettings, QpWorkspace, solve};
    use super::*;

    /// min ½‖x − t‖² over 3 stages of 2 columns, with `x_{k,0} + x_{k,1} ≤ c` for each
    /// `(k, c)` of `rows`.
    fn data(t: f64, rows: &[(usize, f64)]) -> QpData {
        let mut p = Triplets::default();
        for c in 0..6 {
            p.push(c, c, 1.0);
        }
        let mut a = Triplets::default();
        for (r, &(k, _)) in rows.iter().enumerate() {
            a.push(r, 2 * k, 1.0);
            a.push(r, 2 * k + 1, 1.0);
        }
        QpData {
            n: 6,
            p,
            q: vec![-t; 6],
            a,
            b: rows.iter().map(|&(_, c)| c).collect(),
            cones: Cones {
                zero: 0,
                nonnegative: rows.len(),
                second_order: Vec::new(),
            },
            padding: Some(RowPadding {
                stage_columns: 2,
                stages_ahead: 1,
            }),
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
    fn the_next_stage_rows_fit_the_slots_and_answer_as_an_unpadded_solve() {
        let mut ws = QpWorkspace::default();
        let first = ws
            .solve(&data(1.0, &[(2, 1.0), (1, 3.0)]), &settings())
            .unwrap();
        assert!(!first.reused);
        // Stage 2's row is active: x₄ = x₅ = 0.5 (the target is 1).
        assert!((first.x[4] - 0.5).abs() < 1e-6, "{:?}", first.x);
        // One stage later: rows at stages 1 and 0, listed the other way round.
        let next = data(1.0, &[(0, 0.4), (1, 1.0)]);
        let padded = ws.solve(&next, &settings()).unwrap();
        assert!(padded.reused, "the shifted rows fill the slots");
        let fresh = solve(
            &QpData {
                padding: None,
                ..next.clone()
            },
            &settings(),
        )
        .unwrap();
        for (x, y) in padded.x.iter().zip(&fresh.x) {
            assert!((x - y).abs() < 1e-6, "{:?} against {:?}", padded.x, fresh.x);
        }
        // Multipliers come back in the QP's own row order: both rows active, row 0 with
        // x₀ + x₁ = 0.4 has the larger one (1 − 0.2 against 1 − 0.5).
        assert_eq!(padded.z.len(), 2);
        for (z, w) in padded.z.iter().zip(&fresh.z) {
            assert!((z - w).abs() < 1e-5, "{:?} against {:?}", padded.z, fresh.z);
        }
        assert!((padded.z[0] - 0.8).abs() < 1e-5 && (padded.z[1] - 0.5).abs() < 1e-5);
        // Two rows of one pattern where the solver has one slot of it: a new solver.
        let twice = data(1.0, &[(2, 1.0), (2, 2.0)]);
        assert!(!ws.solve(&twice, &settings()).unwrap().reused);
        assert_eq!(ws.counts(), (1, 2));
    }

    #[test]
    fn padding_adds_each_shifted_pattern_once_beyond_what_the_qp_holds() {
        let d = data(0.0, &[(2, 1.0), (2, 1.0), (1, 1.0)]);
        let rows = row_patterns(&d.a, 3);
        let placed = pad(&d, &rows, d.padding.unwrap());
        // Stage 2 twice → stage 1 twice (one held: one more); stage 1 → stage 0 once.
        let pats = placed.patterns.unwrap();
        assert_eq!(pats.len(), 5);
        assert_eq!(pats[3..], [vec![0, 1], vec![2, 3]]);
        assert_eq!(placed.data.b[3..], [UNUSED_RHS, UNUSED_RHS]);
        assert_eq!(placed.row_of, vec![0, 1, 2]);
    }
}

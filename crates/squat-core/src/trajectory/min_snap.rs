//! Minimum-snap trajectories (Mellinger & Kumar, 2011) and a simple segment-time rule.
//!
//! [`min_snap()`] fits one 7th-order polynomial per segment through the waypoints, at rest
//! (v = a = j = 0) at the first and last waypoint, with *free* velocity, acceleration and
//! jerk at the interior waypoints, minimising `∫‖snap‖² dt`. It is solved per axis as an
//! equality-constrained QP through one dense KKT solve. [`allocate_durations`] turns a
//! cruise speed into segment durations.

use nalgebra::{DMatrix, Vector3};

use super::min_jerk::validate_inputs;
use super::polynomial::falling_factorial;
use super::{PiecewisePolynomial, PolySegment, TrajectoryError};

/// Coefficients per segment and axis (7th order).
const N_COEFF: usize = 8;
/// Derivative whose square is integrated (4 = snap).
const COST_ORDER: usize = 4;
/// Highest derivative constrained to be continuous at interior waypoints. Continuity of
/// derivatives 5 and 6 then follows from optimality (the solution is C⁶).
const CONTINUITY_ORDER: usize = 4;
/// Derivatives held at zero at the first and last waypoint (v, a, j).
const REST_ORDER: usize = 3;

/// Factor on `distance / cruise speed` for every segment in [`allocate_durations`].
pub const ALLOCATION_SEGMENT_FACTOR: f64 = 1.2;
/// Extra factor on `distance / cruise speed` for the first and for the last segment in
/// [`allocate_durations`] (accelerating from and braking to rest).
pub const ALLOCATION_END_FACTOR: f64 = 0.6;
/// Shortest segment duration returned by [`allocate_durations`], s.
pub const MIN_SEGMENT_DURATION_S: f64 = 0.2;

/// Minimum-snap trajectory through `waypoints` with segment `i` lasting `durations[i]` s.
///
/// Each segment is a 7th-order polynomial in normalised time `τ = t/Tᵢ ∈ [0, 1]`. Per axis
/// the QP is
///
/// ```text
/// minimise   Σᵢ ∫₀^Tᵢ (d⁴pᵢ/dt⁴)² dt
/// subject to pᵢ(0) = wᵢ, pᵢ(Tᵢ) = wᵢ₊₁                          (interpolation)
///            p₀⁽ᵏ⁾(0) = 0, pₙ₋₁⁽ᵏ⁾(Tₙ₋₁) = 0,          k = 1, 2, 3 (rest at both ends)
///            pᵢ⁽ᵏ⁾(Tᵢ) = pᵢ₊₁⁽ᵏ⁾(0),                  k = 1 … 4   (C⁴ at interior knots)
/// ```
///
/// solved through its KKT system `[H Aᵀ; A 0] [c; λ] = [0; b]` (dense full-pivot LU, one
/// factorisation shared by the three axes). Derivatives 5 and 6 come out continuous too,
/// as optimality demands. For conditioning, durations are divided by their geometric mean
/// (this leaves the minimiser unchanged), continuity rows for derivative `k` between
/// segments `i`, `i+1` are multiplied by `(TᵢTᵢ₊₁)^(k/2)`, positions are taken relative to
/// the first waypoint, and the KKT matrix is equilibrated (symmetric Ruiz scaling) before
/// the solve, followed by two steps of iterative refinement. The result is checked to be
/// finite and, in physical units, to meet the constraints (to 1e-6 relative).
///
/// Well conditioned for durations anywhere in 0.1–20 s (also mixed within one problem);
/// far more extreme ratios (e.g. 1 ms next to 100 s) may be rejected as inaccurate.
///
/// Requires `waypoints.len() == durations.len() + 1 >= 2`, finite waypoints and finite,
/// positive durations (s). Returns [`TrajectoryError::SingularSystem`] if the solve fails.
pub fn min_snap(
    waypoints: &[Vector3<f64>],
    durations: &[f64],
) -> Result<PiecewisePolynomial, TrajectoryError> {
    validate_inputs(waypoints, durations)?;
    let n = durations.len();
    let t_ref = (durations.iter().map(|d| d.ln()).sum::<f64>() / n as f64).exp();
    let h: Vec<f64> = durations.iter().map(|d| d / t_ref).collect();
    if h.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err(TrajectoryError::SingularSystem(
            "durations could not be normalised".into(),
        ));
    }

    let nv = N_COEFF * n;
    let nc = 2 * n + 2 * REST_ORDER + CONTINUITY_ORDER * (n - 1);
    let dim = nv + nc;
    let mut kkt = DMatrix::<f64>::zeros(dim, dim);
    let mut rhs = DMatrix::<f64>::zeros(dim, 3);
    let origin = waypoints[0];

    // Hessian: segment i contributes hᵢ^(1−2k) · Q with Q_ab = a!/(a−k)! · b!/(b−k)! / (a+b−2k+1).
    for (i, &hi) in h.iter().enumerate() {
        let w = hi.powi(1 - 2 * COST_ORDER as i32);
        for a in COST_ORDER..N_COEFF {
            for b in COST_ORDER..N_COEFF {
                kkt[(N_COEFF * i + a, N_COEFF * i + b)] =
                    w * falling_factorial(a, COST_ORDER) * falling_factorial(b, COST_ORDER)
                        / (a + b - 2 * COST_ORDER + 1) as f64;
            }
        }
    }

    // Constraint rows (and their transposes).
    let mut row = nv;
    let put = |kkt: &mut DMatrix<f64>, row: usize, col: usize, val: f64| {
        kkt[(row, col)] = val;
        kkt[(col, row)] = val;
    };
    for i in 0..n {
        let base = N_COEFF * i;
        put(&mut kkt, row, base, 1.0);
        let w0 = waypoints[i] - origin;
        for axis in 0..3 {
            rhs[(row, axis)] = w0[axis];
        }
        row += 1;
        for a in 0..N_COEFF {
            put(&mut kkt, row, base + a, 1.0);
        }
        let w1 = waypoints[i + 1] - origin;
        for axis in 0..3 {
            rhs[(row, axis)] = w1[axis];
        }
        row += 1;
    }
    for k in 1..=REST_ORDER {
        put(&mut kkt, row, k, falling_factorial(k, k));
        row += 1;
        let base = N_COEFF * (n - 1);
        for a in k..N_COEFF {
            put(&mut kkt, row, base + a, falling_factorial(a, k));
        }
        row += 1;
    }
    for i in 0..n.saturating_sub(1) {
        for k in 1..=CONTINUITY_ORDER {
            // hᵢ⁻ᵏ pᵢ⁽ᵏ⁾(τ=1) − hᵢ₊₁⁻ᵏ pᵢ₊₁⁽ᵏ⁾(τ=0) = 0, times (hᵢhᵢ₊₁)^(k/2).
            let r = (h[i + 1] / h[i]).powf(k as f64 / 2.0);
            for a in k..N_COEFF {
                put(&mut kkt, row, N_COEFF * i + a, falling_factorial(a, k) * r);
            }
            put(
                &mut kkt,
                row,
                N_COEFF * (i + 1) + k,
                -falling_factorial(k, k) / r,
            );
            row += 1;
        }
    }
    debug_assert_eq!(row, dim);

    // Symmetric Ruiz equilibration: K̃ = D K D, solve K̃ y = D rhs, x = D y.
    let mut d = vec![1.0; dim];
    for _ in 0..20 {
        let s: Vec<f64> = (0..dim)
            .map(|r| {
                let m = kkt.row(r).amax();
                if m > 0.0 && m.is_finite() {
                    1.0 / m.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        for c in 0..dim {
            for r in 0..dim {
                kkt[(r, c)] *= s[r] * s[c];
            }
        }
        for (dr, sr) in d.iter_mut().zip(&s) {
            *dr *= sr;
        }
    }
    for r in 0..dim {
        for axis in 0..3 {
            rhs[(r, axis)] *= d[r];
        }
    }
    let singular = || TrajectoryError::SingularSystem("KKT matrix is singular".into());
    let lu = kkt.clone().full_piv_lu();
    let mut sol = lu.solve(&rhs).ok_or_else(singular)?;
    // Two steps of iterative refinement (cheap: the factorisation is reused).
    for _ in 0..2 {
        let residual = &rhs - &kkt * &sol;
        sol += lu.solve(&residual).ok_or_else(singular)?;
    }
    for r in 0..dim {
        for axis in 0..3 {
            sol[(r, axis)] *= d[r];
        }
    }
    if sol.iter().any(|x| !x.is_finite()) {
        return Err(TrajectoryError::SingularSystem(
            "KKT solution is not finite".into(),
        ));
    }

    let x = sol.rows(0, nv);
    let segments = (0..n)
        .map(|i| PolySegment {
            duration_s: durations[i],
            coeffs: std::array::from_fn(|axis| {
                let mut c: Vec<f64> = (0..N_COEFF).map(|a| x[(N_COEFF * i + a, axis)]).collect();
                c[0] += origin[axis];
                c
            }),
        })
        .collect();
    let tr = PiecewisePolynomial::new(segments)
        .map_err(|e| TrajectoryError::SingularSystem(format!("bad KKT solution: {e}")))?;
    verify(&tr, waypoints)?;
    Ok(tr)
}

/// `error <= tol`, false for NaN.
fn within(error: f64, tol: f64) -> bool {
    error <= tol
}

/// Relative tolerance of [`verify`].
const VERIFY_TOL: f64 = 1e-6;

/// Check a solved trajectory in physical terms: every segment starts and ends at its
/// waypoints (to `VERIFY_TOL` of the waypoint spread, m), derivatives 1..=`REST_ORDER` vanish
/// at both ends and derivatives 1..=`CONTINUITY_ORDER` are continuous at interior knots (to
/// `VERIFY_TOL` of that derivative's largest magnitude on the trajectory).
fn verify(tr: &PiecewisePolynomial, waypoints: &[Vector3<f64>]) -> Result<(), TrajectoryError> {
    let fail = |what: String| {
        Err(TrajectoryError::SingularSystem(format!(
            "inaccurate solve: {what}"
        )))
    };
    let segs = tr.segments();
    let spread = waypoints
        .iter()
        .map(|w| (w - waypoints[0]).amax())
        .fold(0.0, f64::max);
    let pos_tol = VERIFY_TOL * (1.0 + spread);
    for (i, seg) in segs.iter().enumerate() {
        let start = (seg.derivative(0.0, 0) - waypoints[i]).amax();
        let end = (seg.derivative(seg.duration_s, 0) - waypoints[i + 1]).amax();
        if !(within(start, pos_tol) && within(end, pos_tol)) {
            return fail(format!(
                "segment {i} misses its waypoints by {:e} m",
                start.max(end)
            ));
        }
    }
    let last = &segs[segs.len() - 1];
    for order in 1..=CONTINUITY_ORDER.max(REST_ORDER) {
        let left: Vec<_> = segs
            .iter()
            .map(|s| s.derivative(s.duration_s, order))
            .collect();
        let right: Vec<_> = segs.iter().map(|s| s.derivative(0.0, order)).collect();
        // Scale: the derivative's largest magnitude at the knots and inside the segments,
        // with a tiny absolute floor for (near-)constant trajectories.
        let inside = segs
            .iter()
            .flat_map(|s| [0.25, 0.5, 0.75].map(|f| s.derivative(f * s.duration_s, order).amax()));
        let scale = left
            .iter()
            .chain(&right)
            .map(|d| d.amax())
            .chain(inside)
            .fold(0.0, f64::max);
        let floor = segs
            .iter()
            .map(|s| s.duration_s.powi(-(order as i32)))
            .fold(0.0, f64::max)
            * 1e-12
            * (1.0 + spread);
        let tol = VERIFY_TOL * scale + floor;
        if order <= REST_ORDER {
            let ends = right[0]
                .amax()
                .max(last.derivative(last.duration_s, order).amax());
            if !within(ends, tol) {
                return fail(format!("derivative {order} is {ends:e} at an end, not 0"));
            }
        }
        if order <= CONTINUITY_ORDER {
            for k in 0..segs.len() - 1 {
                let jump = (left[k] - right[k + 1]).amax();
                if !within(jump, tol) {
                    return fail(format!(
                        "derivative {order} jumps by {jump:e} at knot {}",
                        k + 1
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Segment durations for flying through `waypoints` at about `cruise_speed_mps`.
///
/// Rule: segment `i` of length `dᵢ` (m) gets
///
/// ```text
/// Tᵢ = max(MIN_SEGMENT_DURATION_S, (dᵢ / v) · (ALLOCATION_SEGMENT_FACTOR
///          + ALLOCATION_END_FACTOR · [i is the first segment]
///          + ALLOCATION_END_FACTOR · [i is the last segment]))
/// ```
///
/// The factor 1.2 on every segment absorbs the speed overshoot of the min-snap curve at
/// turns; the extra 0.6 on the first and last segment is the time spent accelerating from
/// and braking to rest (a single segment gets both, 2.4 · d / v, close to the 35/16 · d / T
/// peak speed of a rest-to-rest septic). With [`min_snap()`], the resulting peak speed is
/// typically within about ±10 % of `cruise_speed_mps` (up to +20 % on sharp zig-zags).
///
/// Returns `waypoints.len() − 1` durations (none for fewer than two waypoints). If
/// `cruise_speed_mps` is not finite and positive, or a waypoint is not finite, the
/// affected durations are NaN, which [`min_snap()`] and [`super::min_jerk()`] reject.
pub fn allocate_durations(waypoints: &[Vector3<f64>], cruise_speed_mps: f64) -> Vec<f64> {
    let n = waypoints.len().saturating_sub(1);
    let v = cruise_speed_mps;
    let speed_ok = v.is_finite() && v > 0.0;
    waypoints
        .windows(2)
        .enumerate()
        .map(|(i, w)| {
            let dist = (w[1] - w[0]).norm();
            if !speed_ok || !dist.is_finite() {
                return f64::NAN;
            }
            let mut factor = ALLOCATION_SEGMENT_FACTOR;
            if i == 0 {
                factor += ALLOCATION_END_FACTOR;
            }
            if i + 1 == n {
                factor += ALLOCATION_END_FACTOR;
            }
            (factor * dist / v).max(MIN_SEGMENT_DURATION_S)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::test_util::{check_derivatives, warehouse};
    use crate::trajectory::{Trajectory, min_jerk};

    /// A zig-zag of `n + 1` waypoints.
    fn zigzag(n: usize) -> Vec<Vector3<f64>> {
        (0..=n)
            .map(|i| {
                let x = i as f64;
                Vector3::new(2.0 * x, if i % 2 == 0 { 0.0 } else { 3.0 }, 1.0 + 0.3 * x)
            })
            .collect()
    }

    /// Waypoints hit, rest (v = a = j = 0) at both ends.
    fn check_boundary(tr: &PiecewisePolynomial, w: &[Vector3<f64>]) {
        let scale = w.iter().map(|p| p.amax()).fold(1.0, f64::max);
        for (i, &t) in tr.knot_times().iter().enumerate() {
            let p = tr.sample(t).p;
            assert!(
                (p - w[i]).norm() <= 1e-9 * scale,
                "knot {i}: {p} vs {}",
                w[i]
            );
        }
        let t_end = tr.duration();
        for order in 1..=3 {
            // Use the segments directly so the hold-at-rest convention cannot hide anything.
            let first = tr.segments()[0].derivative(0.0, order);
            let last = tr.segments().last().unwrap();
            let end = last.derivative(last.duration_s, order);
            let s = (0..=100)
                .map(|m| tr.derivative(t_end * m as f64 / 100.0, order).amax())
                .fold(1e-300, f64::max);
            assert!(
                first.amax() <= 1e-9 * s,
                "start derivative {order}: {first}"
            );
            assert!(end.amax() <= 1e-9 * s, "end derivative {order}: {end}");
        }
    }

    /// Left and right limits of derivatives 0..=`max_order` agree at interior knots, relative
    /// to that derivative's magnitude at the knots.
    fn check_continuity(tr: &PiecewisePolynomial, max_order: usize, rel_tol: f64) {
        let segs = tr.segments();
        for order in 0..=max_order {
            let pairs: Vec<_> = segs
                .windows(2)
                .map(|s| {
                    (
                        s[0].derivative(s[0].duration_s, order),
                        s[1].derivative(0.0, order),
                    )
                })
                .collect();
            let scale = pairs
                .iter()
                .map(|(l, r)| l.amax().max(r.amax()))
                .fold(1e-300, f64::max);
            for (k, (l, r)) in pairs.iter().enumerate() {
                assert!(
                    (l - r).amax() <= rel_tol * scale,
                    "derivative {order} jumps at knot {}: {l} vs {r}",
                    k + 1
                );
            }
        }
    }

    #[test]
    fn warehouse_boundary_continuity_and_cost() {
        let (w, d) = warehouse();
        let tr = min_snap(&w, &d).unwrap();
        assert!((tr.duration() - 22.5).abs() < 1e-12);
        check_boundary(&tr, &w);
        check_continuity(&tr, 6, 1e-8);
        // The 7th derivative is generically discontinuous (sanity check of the test itself).
        let segs = tr.segments();
        let jump = (segs[0].derivative(7.5, 7) - segs[1].derivative(0.0, 7)).amax();
        assert!(jump > 1e-6, "7th derivative unexpectedly continuous");

        let mj = min_jerk(&w, &d).unwrap();
        let (snap_ms, snap_mj) = (tr.snap_cost(), mj.snap_cost());
        assert!(
            snap_ms < snap_mj,
            "min-snap {snap_ms} vs min-jerk {snap_mj}"
        );
        assert!(snap_ms > 0.0);
        // Interior velocities are free: the vehicle does not stop at waypoint 1.
        assert!(tr.sample(7.5).v.norm() > 0.1);
    }

    #[test]
    fn single_segment_is_septic_smoothstep() {
        let (p0, p1) = (Vector3::new(1.0, -2.0, 3.0), Vector3::new(4.0, 2.0, 3.5));
        let tr = min_snap(&[p0, p1], &[2.5]).unwrap();
        for m in 0..=10 {
            let tau = m as f64 / 10.0;
            let s =
                35.0 * tau.powi(4) - 84.0 * tau.powi(5) + 70.0 * tau.powi(6) - 20.0 * tau.powi(7);
            let expect = p0 + (p1 - p0) * s;
            assert!((tr.sample(2.5 * tau).p - expect).norm() < 1e-10);
        }
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let (w, d) = warehouse();
        let tr = min_snap(&w, &d).unwrap();
        check_derivatives(&tr, 0.0, tr.duration(), 200, 1e-3, 1e-6);
        let tr = min_snap(&zigzag(5), &[0.4, 1.0, 0.7, 2.0, 0.5]).unwrap();
        check_derivatives(&tr, 0.0, tr.duration(), 200, 1e-5, 1e-5);
        let mj = min_jerk(&w, &d).unwrap();
        check_derivatives(&mj, 0.0, mj.duration(), 200, 1e-3, 1e-6);
    }

    #[test]
    fn well_conditioned_over_wide_duration_ranges() {
        for durations in [
            vec![0.1; 20],
            vec![20.0; 20],
            vec![0.1, 20.0, 1.0, 0.5, 20.0, 0.1],
            vec![20.0, 0.1],
        ] {
            let w = zigzag(durations.len());
            let tr = min_snap(&w, &durations).unwrap();
            check_boundary(&tr, &w);
            check_continuity(&tr, 4, 1e-8);
            // Derivatives 5 and 6 are continuous by optimality only: a looser check.
            check_continuity(&tr, 6, 1e-6);
        }
    }

    #[test]
    fn perturbing_the_optimum_raises_the_cost() {
        // The optimum over curves through w0..w3 is also optimal among curves with an extra
        // knot in segment 0: moving that knot's point by 1 cm must cost more, and leaving it
        // on the optimal curve must reproduce the optimum.
        let (w, d) = warehouse();
        let best = min_snap(&w, &d).unwrap();
        let mid = best.sample(3.75).p + Vector3::new(0.0, 0.01, 0.0);
        let w2 = vec![w[0], mid, w[1], w[2], w[3]];
        let worse = min_snap(&w2, &[3.75, 3.75, 7.5, 7.5]).unwrap();
        assert!(best.snap_cost() < worse.snap_cost());
        // And with the exact mid point, splitting reproduces the optimum (same cost).
        let w3 = vec![w[0], best.sample(3.75).p, w[1], w[2], w[3]];
        let same = min_snap(&w3, &[3.75, 3.75, 7.5, 7.5]).unwrap();
        let (c0, c1) = (best.snap_cost(), same.snap_cost());
        assert!((c0 - c1).abs() <= 1e-7 * c0, "{c0} vs {c1}");
    }

    #[test]
    fn rejects_bad_input() {
        let (w, d) = warehouse();
        assert!(matches!(
            min_snap(&[], &[]),
            Err(TrajectoryError::TooFewWaypoints(0))
        ));
        assert!(matches!(
            min_snap(&w, &[1.0]),
            Err(TrajectoryError::CountMismatch { expected: 3, .. })
        ));
        let mut bad_w = w.clone();
        bad_w[0].x = f64::INFINITY;
        assert_eq!(
            min_snap(&bad_w, &d),
            Err(TrajectoryError::NonFiniteWaypoint { index: 0 })
        );
        for bad in [0.0, -2.0, f64::NAN, f64::INFINITY] {
            let mut bad_d = d.clone();
            bad_d[2] = bad;
            assert!(matches!(
                min_snap(&w, &bad_d),
                Err(TrajectoryError::InvalidDuration { index: 2, .. })
            ));
        }
        // Absurd duration ratios: an error (or an accurate result), never a panic.
        for d in [[1e-300, 1e300, 1.0], [1e-3, 100.0, 1.0]] {
            if let Ok(tr) = min_snap(&w, &d) {
                check_boundary(&tr, &w);
            }
        }
        assert!(matches!(
            min_snap(&w, &[1e-300, 1e300, 1.0]),
            Err(TrajectoryError::SingularSystem(_))
        ));
        // Duplicate waypoints are fine (the curve loops back).
        let dup = vec![w[0], w[0], w[1]];
        let tr = min_snap(&dup, &[1.0, 1.0]).unwrap();
        check_boundary(&tr, &dup);
    }

    #[test]
    fn allocate_durations_rule() {
        let (w, _) = warehouse();
        let v = 2.0;
        let d = allocate_durations(&w, v);
        assert_eq!(d.len(), 3);
        let (k, e) = (ALLOCATION_SEGMENT_FACTOR, ALLOCATION_END_FACTOR);
        let len: Vec<f64> = w.windows(2).map(|p| (p[1] - p[0]).norm()).collect();
        assert!((d[0] - (k + e) * len[0] / v).abs() < 1e-12);
        assert!((d[1] - k * len[1] / v).abs() < 1e-12);
        assert!((d[2] - (k + e) * len[2] / v).abs() < 1e-12);
        // Single segment: both end factors. Zero length: the minimum.
        let one = allocate_durations(&w[..2], v);
        assert!((one[0] - (k + 2.0 * e) * len[0] / v).abs() < 1e-12);
        let dup = allocate_durations(&[w[0], w[0], w[0]], v);
        assert_eq!(dup, vec![MIN_SEGMENT_DURATION_S; 2]);
        assert!(allocate_durations(&w[..1], v).is_empty());
        assert!(allocate_durations(&w, 0.0).iter().all(|t| t.is_nan()));
        assert!(allocate_durations(&w, f64::NAN).iter().all(|t| t.is_nan()));
        assert!(min_snap(&w, &allocate_durations(&w, -1.0)).is_err());
        // Usable directly; the resulting min-snap peak speed is close to the cruise speed.
        for (w, v) in [(w.clone(), 2.0), (zigzag(7), 3.0), (w[..2].to_vec(), 1.0)] {
            let tr = min_snap(&w, &allocate_durations(&w, v)).unwrap();
            let peak = (0..=4000)
                .map(|m| tr.sample(tr.duration() * m as f64 / 4000.0).v.norm())
                .fold(0.0, f64::max);
            assert!(
                peak > 0.85 * v && peak < 1.25 * v,
                "peak speed {peak} for {v}"
            );
        }
    }
}

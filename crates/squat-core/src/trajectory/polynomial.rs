//! Piecewise polynomial trajectories: [`PolySegment`] and [`PiecewisePolynomial`].
//!
//! Each segment stores, per axis, polynomial coefficients in the *normalised* local time
//! `τ = t_local / T ∈ [0, 1]` (ascending powers), so the coefficients stay well scaled for
//! any segment duration `T`. Derivatives with respect to physical time follow from the
//! chain rule, `dᵏp/dtᵏ = T⁻ᵏ · dᵏp/dτᵏ`, and are evaluated analytically by Horner's rule
//! on the derivative coefficients.

use nalgebra::Vector3;

use super::{FlatOutput, Trajectory, TrajectoryError};

/// Falling factorial `i · (i−1) · … · (i−k+1)` (the factor of τ^(i−k) in the k-th
/// derivative of τ^i); 1 for `k = 0`, 0 for `k > i`.
pub(crate) fn falling_factorial(i: usize, k: usize) -> f64 {
    if k > i {
        return 0.0;
    }
    ((i - k + 1)..=i).fold(1.0, |acc, m| acc * m as f64)
}

/// The `k`-th τ-derivative of `Σ cᵢ τⁱ` at `tau`, by Horner's rule on the derivative's
/// coefficients `cᵢ · i!/(i−k)!`.
pub(crate) fn poly_derivative(coeffs: &[f64], k: usize, tau: f64) -> f64 {
    if coeffs.len() <= k {
        return 0.0;
    }
    coeffs
        .iter()
        .enumerate()
        .skip(k)
        .rev()
        .fold(0.0, |acc, (i, &c)| acc * tau + c * falling_factorial(i, k))
}

/// [`PolySegment::derivatives_to_snap`] for coefficient lists of at most `N` entries:
/// repeated synthetic division at `tau` on the three axes at once, then the k-th Taylor
/// coefficient scaled by `k!·inv_tᵏ`.
#[inline]
fn taylor_passes<const N: usize>(
    coeffs: &[Vec<f64>; 3],
    tau: f64,
    inv_t: f64,
) -> [Vector3<f64>; 5] {
    const FACT: [f64; 5] = [1.0, 1.0, 2.0, 6.0, 24.0];
    // b[i][axis], zero-padded to N entries.
    let mut b = [[0.0f64; 3]; N];
    for (axis, c) in coeffs.iter().enumerate() {
        for (bi, &ci) in b.iter_mut().zip(c) {
            bi[axis] = ci;
        }
    }
    let mut out = [Vector3::zeros(); 5];
    let mut scale = 1.0;
    for (k, o) in out.iter_mut().enumerate() {
        if k >= N {
            break;
        }
        for i in (k..N - 1).rev() {
            let next = b[i + 1];
            for (bi, n) in b[i].iter_mut().zip(next) {
                *bi += tau * n;
            }
        }
        let (f, bk) = (FACT[k], b[k]);
        *o = Vector3::new(bk[0] * f * scale, bk[1] * f * scale, bk[2] * f * scale);
        scale *= inv_t;
    }
    out
}

/// Most coefficients per axis that a [`HornerTable`] holds (degree 7: min-snap's septics).
const TABLE_LEN: usize = 8;

/// A segment's position and its first four time derivatives as five polynomials in
/// τ = t_local / T whose coefficients already carry the chain rule: order k has
/// `d[k][i] = c_{i+k} · (i+k)!/i! · T⁻ᵏ`, so evaluating it is one Horner pass (no
/// per-sample copying, scaling or division). Axes side by side, zero-padded.
#[derive(Clone, Debug, PartialEq)]
struct HornerTable {
    /// Coefficients in use per order (the longest axis's count), at most [`TABLE_LEN`].
    n: usize,
    /// 1 / T, 1/s.
    inv_t: f64,
    /// `d[k][i][axis]`.
    d: [[[f64; 3]; TABLE_LEN]; 5],
}

impl HornerTable {
    /// The table of `seg`, or `None` when an axis has more than [`TABLE_LEN`] coefficients
    /// (such a segment is evaluated by [`PolySegment::derivatives_to_snap`]).
    fn new(seg: &PolySegment) -> Option<Self> {
        let n = seg.coeffs.iter().map(Vec::len).max().unwrap_or(0);
        if n > TABLE_LEN {
            return None;
        }
        let inv_t = 1.0 / seg.duration_s;
        let mut d = [[[0.0; 3]; TABLE_LEN]; 5];
        for (k, dk) in d.iter_mut().enumerate() {
            let scale = inv_t.powi(k as i32);
            for (axis, c) in seg.coeffs.iter().enumerate() {
                for (i, &ci) in c.iter().enumerate().skip(k) {
                    dk[i - k][axis] = ci * falling_factorial(i, k) * scale;
                }
            }
        }
        Some(HornerTable { n, inv_t, d })
    }

    #[inline]
    fn eval(&self, t_local_s: f64) -> [Vector3<f64>; 5] {
        let tau = t_local_s * self.inv_t;
        match self.n {
            0 => [Vector3::zeros(); 5],
            1 => self.horner::<1>(tau),
            2 => self.horner::<2>(tau),
            3 => self.horner::<3>(tau),
            4 => self.horner::<4>(tau),
            5 => self.horner::<5>(tau),
            6 => self.horner::<6>(tau),
            7 => self.horner::<7>(tau),
            _ => self.horner::<8>(tau),
        }
    }

    /// The five Horner passes for `N` coefficients (unrolled for a fixed `N`).
    #[inline(always)]
    fn horner<const N: usize>(&self, tau: f64) -> [Vector3<f64>; 5] {
        let mut out = [Vector3::zeros(); 5];
        for (k, o) in out.iter_mut().enumerate() {
            if k >= N {
                break;
            }
            let dk = &self.d[k];
            let mut acc = dk[N - 1 - k];
            for di in dk[..N - 1 - k].iter().rev() {
                for (a, c) in acc.iter_mut().zip(di) {
                    *a = *a * tau + c;
                }
            }
            *o = Vector3::new(acc[0], acc[1], acc[2]);
        }
        out
    }
}

/// One polynomial piece of a [`PiecewisePolynomial`].
#[derive(Clone, Debug, PartialEq)]
pub struct PolySegment {
    /// Duration `T` of the segment, s (finite, > 0).
    pub duration_s: f64,
    /// Per axis (x, y, z), coefficients `c₀, c₁, …` of `p(τ) = Σ cᵢ τⁱ` in metres, with
    /// normalised time `τ = t_local / T ∈ [0, 1]`.
    pub coeffs: [Vec<f64>; 3],
}

impl PolySegment {
    /// The `order`-th time derivative (0 = position, 4 = snap) at local time `t_local_s`
    /// (s since the segment's start), SI units. Not clamped: the polynomial is evaluated
    /// as is, also outside `[0, T]`.
    pub fn derivative(&self, t_local_s: f64, order: usize) -> Vector3<f64> {
        let tau = t_local_s / self.duration_s;
        let scale = self.duration_s.powi(-(order as i32));
        Vector3::from_fn(|axis, _| poly_derivative(&self.coeffs[axis], order, tau) * scale)
    }

    /// Position and its first four time derivatives at local time `t_local_s`, in one pass:
    /// repeated synthetic division gives the Taylor coefficients bₖ = p⁽ᵏ⁾(τ)/k!, so the
    /// k-th time derivative is k!·bₖ / Tᵏ.
    fn derivatives_to_snap(&self, t_local_s: f64) -> [Vector3<f64>; 5] {
        let tau = t_local_s / self.duration_s;
        let inv_t = 1.0 / self.duration_s;
        let mut out = [Vector3::zeros(); 5];
        if self.coeffs.iter().any(|c| c.len() > 8) {
            for (axis, c) in self.coeffs.iter().enumerate() {
                for (k, o) in out.iter_mut().enumerate() {
                    o[axis] = poly_derivative(c, k, tau) * inv_t.powi(k as i32);
                }
            }
            return out;
        }
        // The longest axis sets the passes' length; a shorter axis is zero-padded (the
        // padding adds exact zeros). A fixed length lets the compiler unroll each pass, and
        // the three axes go through each pass side by side.
        let n = self.coeffs.iter().map(Vec::len).max().unwrap_or(0);
        match n {
            0 => out,
            1 => taylor_passes::<1>(&self.coeffs, tau, inv_t),
            2 => taylor_passes::<2>(&self.coeffs, tau, inv_t),
            3 => taylor_passes::<3>(&self.coeffs, tau, inv_t),
            4 => taylor_passes::<4>(&self.coeffs, tau, inv_t),
            5 => taylor_passes::<5>(&self.coeffs, tau, inv_t),
            6 => taylor_passes::<6>(&self.coeffs, tau, inv_t),
            7 => taylor_passes::<7>(&self.coeffs, tau, inv_t),
            _ => taylor_passes::<8>(&self.coeffs, tau, inv_t),
        }
    }

    /// `∫₀ᵀ ‖dᵏp/dtᵏ‖² dt` for `k = order`, exactly (closed form of the polynomial
    /// integral): `T^(1−2k) Σᵢⱼ cᵢcⱼ · i!/(i−k)! · j!/(j−k)! / (i+j−2k+1)`.
    fn integral_squared_derivative(&self, order: usize) -> f64 {
        let k = order;
        let mut total = 0.0;
        for c in &self.coeffs {
            for (i, &ci) in c.iter().enumerate().skip(k) {
                for (j, &cj) in c.iter().enumerate().skip(k) {
                    total += ci * cj * falling_factorial(i, k) * falling_factorial(j, k)
                        / (i + j - 2 * k + 1) as f64;
                }
            }
        }
        total * self.duration_s.powi(1 - 2 * k as i32)
    }
}

/// A trajectory made of consecutive [`PolySegment`]s; segment `i` starts when segment
/// `i−1` ends. Outside `[0, duration]` it holds its start / end point at rest. Yaw is the
/// constant [`PiecewisePolynomial::yaw`].
#[derive(Clone, Debug, PartialEq)]
pub struct PiecewisePolynomial {
    segments: Vec<PolySegment>,
    /// Start time of each segment, s, plus the total duration as last entry.
    knot_times: Vec<f64>,
    /// Per segment, the derivative polynomials ready to evaluate (what
    /// [`Trajectory::sample`] uses; `None` for a polynomial too long for a table), built
    /// once from `segments`.
    tables: Vec<Option<HornerTable>>,
    /// Constant yaw, rad (0 unless set).
    pub yaw: f64,
}

impl PiecewisePolynomial {
    /// Build from segments. Errors if there are none, a duration is not finite and
    /// positive, or a coefficient list is empty or non-finite.
    pub fn new(segments: Vec<PolySegment>) -> Result<Self, TrajectoryError> {
        if segments.is_empty() {
            return Err(TrajectoryError::InvalidPolynomial("no segments".into()));
        }
        let mut knot_times = Vec::with_capacity(segments.len() + 1);
        let mut t = 0.0;
        for (index, seg) in segments.iter().enumerate() {
            if !(seg.duration_s.is_finite() && seg.duration_s > 0.0) {
                return Err(TrajectoryError::InvalidDuration {
                    index,
                    value: seg.duration_s,
                });
            }
            for (axis, c) in seg.coeffs.iter().enumerate() {
                if c.is_empty() || c.iter().any(|x| !x.is_finite()) {
                    return Err(TrajectoryError::InvalidPolynomial(format!(
                        "segment {index}, axis {axis}: coefficients must be non-empty and finite"
                    )));
                }
            }
            knot_times.push(t);
            t += seg.duration_s;
        }
        knot_times.push(t);
        let tables = segments.iter().map(HornerTable::new).collect();
        Ok(Self {
            segments,
            knot_times,
            tables,
            yaw: 0.0,
        })
    }

    /// The segments, in order.
    pub fn segments(&self) -> &[PolySegment] {
        &self.segments
    }

    /// Knot times, s: the start of every segment, then the total duration
    /// (`segments().len() + 1` entries, first 0).
    pub fn knot_times(&self) -> &[f64] {
        &self.knot_times
    }

    /// Positions at the knots, m (the waypoints, for [`super::min_jerk()`] and
    /// [`super::min_snap()`]).
    pub fn knot_positions(&self) -> Vec<Vector3<f64>> {
        let mut out: Vec<_> = self.segments.iter().map(|s| s.derivative(0.0, 0)).collect();
        let last = self.segments.last().expect("new() rejects empty");
        out.push(last.derivative(last.duration_s, 0));
        out
    }

    /// The `order`-th time derivative at trajectory time `t_s` (0 = position … 4 = snap),
    /// with the hold-at-rest convention outside `[0, duration]` (position clamped to the end
    /// points, every derivative zero). Inside, a knot time belongs to the segment it starts.
    pub fn derivative(&self, t_s: f64, order: usize) -> Vector3<f64> {
        match self.locate(t_s) {
            Some((idx, t_local)) => self.segments[idx].derivative(t_local, order),
            None if order == 0 => self.clamped_end(t_s),
            None => Vector3::zeros(),
        }
    }

    /// The index of the segment containing `t_s` and the local time, or `None` outside
    /// `[0, duration]` (and for NaN).
    #[inline]
    fn locate(&self, t_s: f64) -> Option<(usize, f64)> {
        if !(t_s >= 0.0 && t_s <= self.duration()) {
            return None;
        }
        let n = self.segments.len();
        // knot_times[0] = 0 ≤ t_s: the segments starting after the first that have begun.
        let idx = self.knot_times[1..n].partition_point(|&k| k <= t_s);
        let duration = self.segments[idx].duration_s;
        Some((idx, (t_s - self.knot_times[idx]).clamp(0.0, duration)))
    }

    /// The end point held outside `[0, duration]`: the start before (and for NaN), the
    /// goal after.
    fn clamped_end(&self, t_s: f64) -> Vector3<f64> {
        if t_s > self.duration() {
            let last = &self.segments[self.segments.len() - 1];
            last.derivative(last.duration_s, 0)
        } else {
            self.segments[0].derivative(0.0, 0)
        }
    }

    /// `∫ ‖dᵏp/dtᵏ‖² dt` over the whole trajectory for `k = order`, exact.
    fn integral_squared_derivative(&self, order: usize) -> f64 {
        self.segments
            .iter()
            .map(|s| s.integral_squared_derivative(order))
            .sum()
    }

    /// `∫ ‖snap‖² dt` over the whole trajectory, m²/s⁷ (exact).
    pub fn snap_cost(&self) -> f64 {
        self.integral_squared_derivative(4)
    }
}

impl Trajectory for PiecewisePolynomial {
    fn sample(&self, t_s: f64) -> FlatOutput {
        let Some((idx, t_local)) = self.locate(t_s) else {
            return FlatOutput {
                p: self.clamped_end(t_s),
                yaw: self.yaw,
                ..Default::default()
            };
        };
        let [p, v, a, j, s] = match &self.tables[idx] {
            Some(table) => table.eval(t_local),
            None => self.segments[idx].derivatives_to_snap(t_local),
        };
        FlatOutput {
            p,
            v,
            a,
            j,
            s,
            yaw: self.yaw,
            yaw_rate: 0.0,
            yaw_acc: 0.0,
        }
    }

    fn duration(&self) -> f64 {
        self.knot_times[self.knot_times.len() - 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cubic_traj() -> PiecewisePolynomial {
        // Segment 0: p(τ) = 1 + 2τ + 3τ² − τ³ (T = 2), segment 1 a quartic (T = 0.5).
        PiecewisePolynomial::new(vec![
            PolySegment {
                duration_s: 2.0,
                coeffs: [vec![1.0, 2.0, 3.0, -1.0], vec![0.0, 1.0], vec![5.0]],
            },
            PolySegment {
                duration_s: 0.5,
                coeffs: [
                    vec![5.0, 0.0, 0.0, 0.0, 1.0],
                    vec![1.0, -2.0, 0.5],
                    vec![5.0, 0.0, 1.0],
                ],
            },
        ])
        .unwrap()
    }

    #[test]
    fn evaluates_known_polynomial_and_chain_rule() {
        let tr = cubic_traj();
        assert_eq!(tr.duration(), 2.5);
        let t = 0.6; // τ = 0.3
        let tau: f64 = 0.3;
        let s = tr.sample(t);
        let p = 1.0 + 2.0 * tau + 3.0 * tau * tau - tau.powi(3);
        let v = (2.0 + 6.0 * tau - 3.0 * tau * tau) / 2.0;
        let a = (6.0 - 6.0 * tau) / 4.0;
        let j = -6.0 / 8.0;
        assert!((s.p.x - p).abs() < 1e-14);
        assert!((s.v.x - v).abs() < 1e-14);
        assert!((s.a.x - a).abs() < 1e-14);
        assert!((s.j.x - j).abs() < 1e-14);
        assert_eq!(s.s.x, 0.0);
        assert!((s.p.y - tau).abs() < 1e-14);
        assert!((s.v.y - 0.5).abs() < 1e-14);
        // Quartic on segment 1: snap = 24 / T⁴.
        let s1 = tr.sample(2.2);
        assert!((s1.s.x - 24.0 / 0.5f64.powi(4)).abs() < 1e-9);
    }

    #[test]
    fn holds_end_points_at_rest_outside() {
        let tr = cubic_traj();
        let before = tr.sample(-1.0);
        assert_eq!(before.p, Vector3::new(1.0, 0.0, 5.0));
        assert_eq!(before.v, Vector3::zeros());
        let after = tr.sample(10.0);
        assert!((after.p - Vector3::new(6.0, -0.5, 6.0)).norm() < 1e-14);
        assert_eq!(after.v, Vector3::zeros());
        assert_eq!(after.a, Vector3::zeros());
        assert_eq!(after.j, Vector3::zeros());
        assert_eq!(after.s, Vector3::zeros());
        let nan = tr.sample(f64::NAN);
        assert!(nan.p.iter().all(|x| x.is_finite()));
        assert_eq!(tr.knot_positions().len(), 3);
    }

    #[test]
    fn squared_derivative_integral_matches_quadrature() {
        let tr = cubic_traj();
        for order in 0..=4 {
            // Composite Simpson on each segment (exact for these low degrees up to rounding).
            let mut q = 0.0;
            for (i, seg) in tr.segments().iter().enumerate() {
                let n = 2000;
                let h = seg.duration_s / n as f64;
                for m in 0..=n {
                    let w = if m == 0 || m == n {
                        1.0
                    } else if m % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    let t = tr.knot_times()[i] + m as f64 * h;
                    let d = seg.derivative(t - tr.knot_times()[i], order);
                    q += w * d.norm_squared() * h / 3.0;
                }
            }
            let exact = tr.integral_squared_derivative(order);
            assert!(
                (q - exact).abs() <= 1e-9 * exact.abs().max(1.0),
                "order {order}: {q} vs {exact}"
            );
        }
    }

    #[test]
    fn rejects_bad_segments() {
        assert!(PiecewisePolynomial::new(vec![]).is_err());
        let bad = |d: f64, c: Vec<f64>| {
            PiecewisePolynomial::new(vec![PolySegment {
                duration_s: d,
                coeffs: [c, vec![0.0], vec![0.0]],
            }])
        };
        assert!(matches!(
            bad(0.0, vec![1.0]),
            Err(TrajectoryError::InvalidDuration { .. })
        ));
        assert!(bad(f64::NAN, vec![1.0]).is_err());
        assert!(bad(1.0, vec![]).is_err());
        assert!(bad(1.0, vec![f64::INFINITY]).is_err());
        assert!(bad(1.0, vec![1.0]).is_ok());
    }

    #[test]
    fn sampled_tables_match_per_order_evaluation() {
        let seg = |d: f64, n: usize, phase: f64| PolySegment {
            duration_s: d,
            coeffs: std::array::from_fn(|axis| {
                (0..n.saturating_sub(axis))
                    .map(|i| ((i * 3 + axis) as f64 + phase).sin() * 2.0)
                    .collect()
            }),
        };
        // Every table length, a long segment (the fallback), short and long durations.
        let segs: Vec<PolySegment> = (1..=TABLE_LEN + 2)
            .map(|n| seg(0.3 + n as f64 * 1.7, n.max(1) + 2, n as f64))
            .collect();
        let tr = PiecewisePolynomial::new(segs).unwrap();
        let mut worst = 0.0f64;
        for i in 0..=997 {
            let t = tr.duration() * i as f64 / 997.0;
            let s = tr.sample(t);
            for (k, d) in [s.p, s.v, s.a, s.j, s.s].iter().enumerate() {
                let one = tr.derivative(t, k);
                worst = worst.max((d - one).norm() / (1.0 + one.norm()));
            }
        }
        // Round-off only: about 5e-16 here.
        assert!(worst < 5e-15, "{worst}");
    }

    #[test]
    fn one_pass_derivatives_match_per_order_evaluation() {
        let seg = PolySegment {
            duration_s: 2.5,
            coeffs: [
                vec![1.0, -2.0, 0.5, 3.0, -1.0, 0.25, 0.1, -0.05],
                vec![0.0, 1.0, 2.0, -3.0, 0.7],
                vec![4.0],
            ],
        };
        for &t in &[0.0, 0.3, 1.7, 2.5] {
            let all = seg.derivatives_to_snap(t);
            for (k, d) in all.iter().enumerate() {
                let one = seg.derivative(t, k);
                assert!(
                    (d - one).norm() <= 1e-12 * (1.0 + one.norm()),
                    "order {k} at {t}: {d} vs {one}"
                );
            }
        }
    }
}

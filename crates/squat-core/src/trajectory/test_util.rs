//! Test helpers for the trajectory generators (compiled in tests only).

use nalgebra::Vector3;

use super::Trajectory;

/// Check, by central differences of step `h` (s), that the analytic v, a, j, s of `tr` are
/// the time derivatives of its p, v, a, j at `n` times spread over `(t0, t1)`. The error of
/// each order must stay below `rel_tol` times that order's peak magnitude over the samples.
pub(crate) fn check_derivatives(
    tr: &dyn Trajectory,
    t0: f64,
    t1: f64,
    n: usize,
    h: f64,
    rel_tol: f64,
) {
    let times: Vec<f64> = (0..n)
        .map(|m| t0 + (t1 - t0) * (m as f64 + 0.5) / n as f64)
        .collect();
    let orders = |t: f64| {
        let f = tr.sample(t);
        [f.p, f.v, f.a, f.j, f.s]
    };
    for k in 0..4 {
        let peak = times
            .iter()
            .map(|&t| orders(t)[k + 1].amax())
            .fold(1e-9, f64::max);
        for &t in &times {
            let fd = (orders(t + h)[k] - orders(t - h)[k]) / (2.0 * h);
            let an = orders(t)[k + 1];
            assert!(
                (fd - an).amax() <= rel_tol * peak,
                "derivative {} at t = {t}: analytic {an} vs finite difference {fd}",
                k + 1
            );
        }
    }
}

/// The warehouse scenario's waypoints and segment durations, s.
pub(crate) fn warehouse() -> (Vec<Vector3<f64>>, Vec<f64>) {
    (
        vec![
            Vector3::new(1.0, 1.0, 1.0),
            Vector3::new(3.2, 9.3, 2.0),
            Vector3::new(6.8, 9.3, 3.0),
            Vector3::new(9.0, 1.0, 4.0),
        ],
        vec![7.5; 3],
    )
}

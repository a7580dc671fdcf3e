//! Rest-to-rest minimum-jerk trajectories: one quintic per segment, stopping (v = a = 0) at
//! every waypoint. Also the input validation shared with [`super::min_snap()`].

use nalgebra::Vector3;

use super::{PiecewisePolynomial, PolySegment, TrajectoryError};

/// Check a waypoint / duration pair: at least two waypoints, all finite;
/// `durations.len() == waypoints.len() - 1`; every duration finite and positive.
pub(crate) fn validate_inputs(
    waypoints: &[Vector3<f64>],
    durations: &[f64],
) -> Result<(), TrajectoryError> {
    if waypoints.len() < 2 {
        return Err(TrajectoryError::TooFewWaypoints(waypoints.len()));
    }
    if durations.len() != waypoints.len() - 1 {
        return Err(TrajectoryError::CountMismatch {
            waypoints: waypoints.len(),
            durations: durations.len(),
            expected: waypoints.len() - 1,
        });
    }
    if let Some(index) = waypoints
        .iter()
        .position(|w| w.iter().any(|x| !x.is_finite()))
    {
        return Err(TrajectoryError::NonFiniteWaypoint { index });
    }
    if let Some((index, &value)) = durations
        .iter()
        .enumerate()
        .find(|(_, d)| !(d.is_finite() && **d > 0.0))
    {
        return Err(TrajectoryError::InvalidDuration { index, value });
    }
    Ok(())
}

/// Piecewise quintic, rest-to-rest trajectory through `waypoints`: segment `i` goes from
/// `waypoints[i]` to `waypoints[i+1]` in `durations[i]` seconds with `v = a = 0` at both
/// ends, i.e. `p(τ) = p₀ + (p₁ − p₀)(10τ³ − 15τ⁴ + 6τ⁵)`, `τ = t/T` (the minimum-jerk
/// solution for these boundary conditions). The vehicle stops at every waypoint.
///
/// Requires `waypoints.len() == durations.len() + 1 >= 2`, finite waypoints and finite,
/// positive durations (s).
pub fn min_jerk(
    waypoints: &[Vector3<f64>],
    durations: &[f64],
) -> Result<PiecewisePolynomial, TrajectoryError> {
    validate_inputs(waypoints, durations)?;
    let segments = waypoints
        .windows(2)
        .zip(durations)
        .map(|(w, &duration_s)| {
            let (p0, d) = (w[0], w[1] - w[0]);
            PolySegment {
                duration_s,
                coeffs: std::array::from_fn(|k| {
                    vec![p0[k], 0.0, 0.0, 10.0 * d[k], -15.0 * d[k], 6.0 * d[k]]
                }),
            }
        })
        .collect();
    PiecewisePolynomial::new(segments)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::Trajectory;
    use crate::trajectory::test_util::warehouse;

    #[test]
    fn hits_waypoints_at_rest() {
        let (w, d) = warehouse();
        let tr = min_jerk(&w, &d).unwrap();
        assert!((tr.duration() - 22.5).abs() < 1e-12);
        for (i, &t) in tr.knot_times().iter().enumerate() {
            let s = tr.sample(t);
            assert!((s.p - w[i]).norm() < 1e-12, "knot {i}");
            assert!(s.v.norm() < 1e-12);
            assert!(s.a.norm() < 1e-12);
        }
        // Midpoint of a quintic rest-to-rest segment: halfway, peak speed 1.875·d/T.
        let s = tr.sample(7.5 / 2.0);
        assert!((s.p - (w[0] + w[1]) / 2.0).norm() < 1e-12);
        assert!((s.v.norm() - 1.875 * (w[1] - w[0]).norm() / 7.5).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_input() {
        let (w, d) = warehouse();
        assert!(matches!(
            min_jerk(&w[..1], &[]),
            Err(TrajectoryError::TooFewWaypoints(1))
        ));
        assert!(matches!(
            min_jerk(&w, &d[..2]),
            Err(TrajectoryError::CountMismatch { .. })
        ));
        let mut bad_w = w.clone();
        bad_w[2].y = f64::NAN;
        assert_eq!(
            min_jerk(&bad_w, &d),
            Err(TrajectoryError::NonFiniteWaypoint { index: 2 })
        );
        for bad in [0.0, -1.0, f64::INFINITY] {
            let mut bad_d = d.clone();
            bad_d[1] = bad;
            assert!(matches!(
                min_jerk(&w, &bad_d),
                Err(TrajectoryError::InvalidDuration { index: 1, .. })
            ));
        }
    }
}

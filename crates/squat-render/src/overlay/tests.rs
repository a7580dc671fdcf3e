//! Tests of the overlay's plots, axes and HUD.

use super::*;

struct Row(f64);
impl TelemetryRow for Row {
    fn t_s(&self) -> f64 {
        self.0
    }
    fn position_error_m(&self) -> f64 {
        self.0 * 2.0
    }
    fn attitude_error_rad(&self) -> f64 {
        // A one-sample spike at t = 7.77 s, NaN at t = 3 s.
        if (self.0 - 7.77).abs() < 1e-9 {
            5.0
        } else if (self.0 - 3.0).abs() < 1e-9 {
            f64::NAN
        } else {
            0.0
        }
    }
    fn moment_nm(&self) -> [f64; 3] {
        [0.0; 3]
    }
    fn thrust_n(&self) -> f64 {
        1.0
    }
    fn position_error_xyz(&self) -> [f64; 3] {
        [self.0, 0.0, 0.0]
    }
    fn attitude_error_xyz(&self) -> [f64; 3] {
        [0.0; 3]
    }
}

#[test]
fn series_is_decimated_keeps_spikes_and_the_last_point_and_skips_nan() {
    let rows: Vec<Row> = (0..20001).map(|i| Row(i as f64 * 0.001)).collect();
    let pts = series(&rows, |r| r.position_error_m(), YMap::Linear(1.0));
    assert!(pts.len() <= MAX_PLOT_POINTS + 1, "{}", pts.len());
    let last = pts.last().unwrap();
    assert!((last[0] - 20.0).abs() < 1e-9 && (last[1] - 40.0).abs() < 1e-9);
    let att = series(&rows, |r| r.attitude_error_rad(), YMap::Linear(1.0));
    assert!(
        att.iter().any(|p| p[1] == 5.0),
        "the spike survives decimation"
    );
    assert!(att.iter().all(|p| p[1].is_finite()));
    // Time stays in order: the line never doubles back.
    assert!(att.windows(2).all(|w| w[1][0] >= w[0][0]));
    // Buckets are contiguous: no gap in time wider than two buckets.
    let gap = att
        .windows(2)
        .map(|w| w[1][0] - w[0][0])
        .fold(0.0, f64::max);
    assert!(
        gap < 2.0 * 20.0 / (MAX_PLOT_POINTS as f64 / 2.0 - 1.0),
        "{gap}"
    );
}

#[test]
fn axis_labels_are_compact() {
    assert_eq!(compact(0.0), "0");
    assert_eq!(compact(0.25), "0.25");
    assert_eq!(compact(2.0), "2");
    assert_eq!(compact(150.0), "150");
    assert_eq!(compact(-0.000002), "-2e-6");
    assert_eq!(compact(0.0001), "1e-4");
}

#[test]
fn si_prefixes_bring_small_values_into_one_to_a_thousand() {
    assert_eq!(si_prefix(2.45), (1.0, ""));
    assert_eq!(si_prefix(0.005), (1e3, "m"));
    assert_eq!(si_prefix(2e-4), (1e6, "µ"));
    assert_eq!(si_prefix(3e-7), (1e9, "n"));
    assert_eq!(si_prefix(0.0), (1.0, ""));
    assert_eq!(si_prefix(f64::NAN), (1.0, ""));
    for v in [0.9, 0.005, 3.3e-5, 7e-8] {
        let (k, _) = si_prefix(v);
        assert!((1.0..1000.0).contains(&(v * k)), "{v}");
    }
}

#[test]
fn marks_give_at_least_three_labels_and_never_too_many() {
    for (lo, hi) in [
        (0.0, 10.0),
        (2.5, 12.5),
        (0.0, 1.0),
        (-0.3, 2.7),
        (0.0, 0.037),
    ] {
        let m = spaced_marks((lo, hi), 3.0);
        assert!(m.len() >= 3 && m.len() <= 9, "{lo}..{hi}: {}", m.len());
        assert!(m.iter().all(|g| (lo..=hi + 1e-9).contains(&g.value)));
    }
    assert!(decade_marks((-9.0, 1.0)).len() <= 5);
    assert!(decade_marks((-9.0, 1.0)).len() >= 2);
    assert!(spaced_marks((1.0, 1.0), 3.0).is_empty());
}

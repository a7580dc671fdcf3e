//! Gain sliders whose travel covers the useful range: logarithmic between `lo` and `hi`,
//! with the typical value near the middle, and — for gains that may be switched off — a
//! "0" end stop at the far left (position 0 is exactly 0; any position right of it is at
//! least `lo`). Typed values may be anything in `[0, hi]` (below `lo` too); the slider
//! then rests at its left end.

use squat_core::flight::Param;

/// Travel of one slider.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Travel {
    /// Value just right of the end stop (or at the left end without one), > 0.
    pub lo: f64,
    /// Value at the right end.
    pub hi: f64,
    /// Whether position 0 means exactly 0.
    pub zero_stop: bool,
}

impl Travel {
    /// Logarithmic travel over `lo..=hi` with a "0" end stop.
    pub const fn gain(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            zero_stop: true,
        }
    }

    /// Logarithmic travel over `lo..=hi` without an end stop.
    pub const fn log(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            zero_stop: false,
        }
    }

    /// The value at slider position `u` ∈ [0, 1] (clamped; NaN gives the left end).
    fn value_at(&self, u: f64) -> f64 {
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        if self.zero_stop && u <= 0.0 {
            return 0.0;
        }
        (self.lo * (self.hi / self.lo).powf(u)).clamp(self.lo, self.hi)
    }

    /// The slider position of `value`: 0 for 0 (and for values below `lo`), 1 at `hi`.
    pub fn position_of(&self, value: f64) -> f64 {
        if !(value.is_finite() && value > 0.0) {
            return if value == f64::INFINITY { 1.0 } else { 0.0 };
        }
        let u = ((value / self.lo).ln() / (self.hi / self.lo).ln()).clamp(0.0, 1.0);
        // A positive value never sits on the end stop (which means exactly 0).
        if self.zero_stop { u.max(1e-12) } else { u }
    }

    /// Largest ratio between the values at the two ends of any `span_px` of travel on a
    /// slider `travel_px` long (the end stop's jump from 0 left out).
    pub fn max_ratio_per(&self, span_px: f64, travel_px: f64) -> f64 {
        (self.hi / self.lo).powf((span_px / travel_px.max(1.0)).min(1.0))
    }
}

/// Documented travel of each controller gain.
pub const GAIN_TRAVEL: [(Param, Travel); 7] = [
    (Param::Kp, Travel::gain(1.0, 1000.0)),
    (Param::Kd, Travel::gain(0.3, 300.0)),
    (Param::Ki, Travel::gain(0.3, 300.0)),
    (Param::Lambda, Travel::gain(1.0, 1000.0)),
    (Param::K, Travel::gain(1.0, 1000.0)),
    (Param::KpAtt, Travel::gain(10.0, 10_000.0)),
    (Param::KdAtt, Travel::gain(1.0, 1000.0)),
];

/// The travel of gain `param` (see [`GAIN_TRAVEL`]); other parameters get 1–1000.
pub fn gain_travel(param: Param) -> Travel {
    GAIN_TRAVEL
        .iter()
        .find(|(p, _)| *p == param)
        .map_or(Travel::gain(1.0, 1000.0), |(_, t)| *t)
}

/// A slider over `travel` editing `value`; returns the response (changed when dragged).
pub fn slider(ui: &mut egui::Ui, travel: &Travel, value: &mut f64) -> egui::Response {
    let mut u = travel.position_of(*value);
    let r = ui.add(
        egui::Slider::new(&mut u, 0.0..=1.0)
            .show_value(false)
            .clamping(egui::SliderClamping::Always),
    );
    if r.changed() {
        *value = travel.value_at(u);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_10_50_90_percent_lie_in_the_range_with_typical_values_mid_travel() {
        for (key, t) in GAIN_TRAVEL {
            let v: Vec<f64> = [0.1, 0.5, 0.9].iter().map(|&u| t.value_at(u)).collect();
            assert!(v.iter().all(|x| (t.lo..=t.hi).contains(x)), "{key}: {v:?}");
            assert!(v[0] < v[1] && v[1] < v[2]);
            // Geometric middle of the travel.
            assert!((v[1] - (t.lo * t.hi).sqrt()).abs() < 1e-9 * v[1], "{key}");
        }
        // The shipped gains sit well inside the travel, not crowded at an end.
        for (key, typical) in [
            (Param::Kp, 100.0),
            (Param::Kd, 20.0),
            (Param::Lambda, 80.0),
            (Param::K, 80.0),
        ] {
            let u = gain_travel(key).position_of(typical);
            assert!((0.3..=0.8).contains(&u), "{key} {typical} at {u}");
        }
        for (key, typical) in [
            (Param::KpAtt, 250.0),
            (Param::KdAtt, 50.0),
            (Param::Kp, 5.0),
            (Param::Kd, 10.0),
        ] {
            let u = gain_travel(key).position_of(typical);
            assert!((0.2..=0.8).contains(&u), "{key} {typical} at {u}");
        }
    }

    #[test]
    fn zero_end_stop_and_round_trip() {
        let t = gain_travel(Param::Kp);
        assert_eq!(t.value_at(0.0), 0.0);
        assert_eq!(t.position_of(0.0), 0.0);
        assert_eq!(t.value_at(1.0), 1000.0);
        assert!(t.value_at(1e-6) >= t.lo);
        for v in [1.0, 3.7, 100.0, 999.0] {
            assert!((t.value_at(t.position_of(v)) - v).abs() < 1e-9 * v);
        }
        assert_eq!(t.position_of(f64::NAN), 0.0);
        assert_eq!(t.value_at(f64::NAN), 0.0);
        assert_eq!(t.position_of(1e9), 1.0);
        let s = Travel::log(0.1, 10.0);
        assert_eq!(s.value_at(0.0), 0.1);
    }

    #[test]
    fn twenty_pixels_never_span_more_than_a_factor_of_three_on_a_140_px_slider() {
        // The panel gives each slider at least 140 px at 1280×720 (checked in tests/gui.rs).
        for (key, t) in GAIN_TRAVEL {
            let r = t.max_ratio_per(20.0, 140.0);
            assert!(r <= 3.0, "{key}: {r}");
            // And directly from the mapping, pixel by pixel.
            for px in 1..120 {
                let a = t.value_at(px as f64 / 140.0);
                let b = t.value_at((px + 20) as f64 / 140.0);
                assert!(b / a <= 3.0 + 1e-9, "{key} at {px} px: {a} → {b}");
            }
        }
    }
}

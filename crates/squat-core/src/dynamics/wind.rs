//! Wind: a constant force plus a deterministic gust made of a few incommensurate sinusoids.

use nalgebra::Vector3;

/// External wind force model, world frame, N.
#[derive(Clone, Debug, PartialEq)]
pub struct Wind {
    /// Constant part of the force, N.
    pub constant_n: Vector3<f64>,
    /// Gust amplitude per axis, N (0 disables gusts).
    pub gust_amplitude_n: Vector3<f64>,
    /// Base gust frequency, Hz.
    pub gust_frequency_hz: f64,
}

impl Default for Wind {
    fn default() -> Self {
        Self {
            constant_n: Vector3::zeros(),
            gust_amplitude_n: Vector3::zeros(),
            gust_frequency_hz: 0.5,
        }
    }
}

impl Wind {
    /// Whether the force is constant in time (no gust): [`Wind::force`] is then
    /// `constant_n` at every time.
    #[inline]
    pub fn is_steady(&self) -> bool {
        self.gust_amplitude_n == Vector3::zeros()
    }

    /// Force at time `t_s`. Deterministic: the same time gives the same force.
    pub fn force(&self, t_s: f64) -> Vector3<f64> {
        if self.is_steady() {
            return self.constant_n;
        }
        let w = 2.0 * std::f64::consts::PI * self.gust_frequency_hz;
        // Three incommensurate components per axis, normalised so the peak is ≤ amplitude.
        let g = |phase: f64| {
            ((w * t_s + phase).sin()
                + 0.5 * (2.618 * w * t_s + 2.0 * phase).sin()
                + 0.25 * (4.236 * w * t_s + 3.0 * phase).sin())
                / 1.75
        };
        self.constant_n
            + Vector3::new(
                self.gust_amplitude_n.x * g(0.0),
                self.gust_amplitude_n.y * g(1.3),
                self.gust_amplitude_n.z * g(2.9),
            )
    }
}

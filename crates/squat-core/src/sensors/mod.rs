//! Sensors and the state estimator a real vehicle flies on (scenario section `[sensors]`).
//!
//! - An IMU ([`Imu`]): gyro and accelerometer with white noise and a bias random walk,
//!   sampled at `imu_rate_hz`. A white noise of density N (unit/√Hz) sampled at f Hz has a
//!   per-sample standard deviation N·√f (Kalibr's convention), and a bias random walk of
//!   density N_b steps by N_b·√Δt per sample.
//! - A pose sensor ([`PoseSensor`], motion capture): position (and attitude, and optionally
//!   velocity) with Gaussian noise at `position_rate_hz`.
//! - The estimator ([`Estimator`]) the controller reads instead of the true state:
//!   attitude by a complementary filter (the gyro integrated, pulled towards the measured
//!   attitude with crossover `attitude_gain` 1/s, its bias estimated by an integral term of
//!   gain `gyro_bias_gain`), and position, velocity and accelerometer bias (world frame) by a
//!   Kalman filter per axis driven by the accelerometer rotated by the estimated attitude.
//!   The three axes share one 3 × 3 covariance (the accelerometer noise is isotropic, so
//!   its world-frame covariance does not depend on the attitude).
//! - Optionally a first-order low-pass on the velocity and body rate the derivative terms
//!   use (`derivative_cutoff_hz`).
//!
//! Every draw comes from one seeded generator (`sensors.seed`, xoshiro256++ with
//! Box–Muller normals): the same seed gives the same flight, bit for bit.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::dynamics::State;

/// `[sensors]`: what the vehicle measures and how it estimates its state. Every noise
/// defaults to zero (a perfect sensor), the latency to zero.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Seed of the noise generator.
    pub seed: u64,
    /// IMU sample rate, Hz (its period a whole number of `sim.dt`).
    pub imu_rate_hz: f64,
    /// Gyro white-noise density, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Gyro bias random walk, rad/s²/√Hz (rad/s·√Hz in RotorPy's naming).
    pub gyro_bias_random_walk: f64,
    /// Gyro bias at the start, rad/s (body frame).
    pub gyro_bias: [f64; 3],
    /// Accelerometer white-noise density, m/s²/√Hz.
    pub accel_noise_density: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_random_walk: f64,
    /// Pose (motion capture) sample rate, Hz (its period a whole number of `sim.dt`).
    pub position_rate_hz: f64,
    /// Position noise, standard deviation per axis, m.
    pub position_noise_m: f64,
    /// Attitude noise of the pose, standard deviation per axis, rad.
    pub attitude_noise_rad: f64,
    /// Velocity noise per axis, m/s; left out: no velocity is measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_noise_mps: Option<f64>,
    /// Measurement-to-command delay, s, applied at the controller rate (rounded to whole
    /// controller periods).
    pub latency_s: f64,
    /// Crossover of the attitude complementary filter, 1/s.
    pub attitude_gain: f64,
    /// Integral gain of the gyro-bias estimate, 1/s².
    pub gyro_bias_gain: f64,
    /// Cut-off of the low-pass on the velocity and body rate fed to the derivative terms,
    /// Hz; left out: no filter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub derivative_cutoff_hz: Option<f64>,
}

impl Default for SensorsConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            imu_rate_hz: 1000.0,
            gyro_noise_density: 0.0,
            gyro_bias_random_walk: 0.0,
            gyro_bias: [0.0; 3],
            accel_noise_density: 0.0,
            accel_bias_random_walk: 0.0,
            position_rate_hz: 100.0,
            position_noise_m: 0.0,
            attitude_noise_rad: 0.0,
            velocity_noise_mps: None,
            latency_s: 0.0,
            attitude_gain: 5.0,
            gyro_bias_gain: 1.0,
            derivative_cutoff_hz: None,
        }
    }
}

impl SensorsConfig {
    /// Check every key; `Err((key, message))` names the first bad one (keys relative to
    /// `sensors.`). Rates against `sim.dt` are checked by the scenario.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: &str| Err((format!("sensors.{k}"), m.to_string()));
        let nonneg = [
            ("gyro_noise_density", self.gyro_noise_density),
            ("gyro_bias_random_walk", self.gyro_bias_random_walk),
            ("accel_noise_density", self.accel_noise_density),
            ("accel_bias_random_walk", self.accel_bias_random_walk),
            ("position_noise_m", self.position_noise_m),
            ("attitude_noise_rad", self.attitude_noise_rad),
            ("latency_s", self.latency_s),
            ("gyro_bias_gain", self.gyro_bias_gain),
        ];
        for (k, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, "must be a finite number ≥ 0");
            }
        }
        for (k, v) in [
            ("imu_rate_hz", self.imu_rate_hz),
            ("position_rate_hz", self.position_rate_hz),
            ("attitude_gain", self.attitude_gain),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, "must be a finite number > 0");
            }
        }
        if !self
            .gyro_bias
            .iter()
            .all(|b| b.is_finite() && b.abs() <= 10.0)
        {
            return bad("gyro_bias", "must be finite, each within ±10 rad/s");
        }
        if let Some(v) = self.velocity_noise_mps
            && !(v.is_finite() && v >= 0.0)
        {
            return bad("velocity_noise_mps", "must be a finite number ≥ 0");
        }
        if let Some(f) = self.derivative_cutoff_hz
            && !(f.is_finite() && f > 0.0)
        {
            return bad("derivative_cutoff_hz", "must be a finite number > 0");
        }
        Ok(())
    }
}

/// The seeded noise generator: xoshiro256++ and the ziggurat method for standard normals
/// (Marsaglia & Tsang, "The Ziggurat Method for Generating Random Variables", J. Stat.
/// Software 5(8), 2000: 256 layers, R = 3.6541528853610088, V = 4.92867323399e-3; the
/// layers are computed from R and V at first use).
#[derive(Clone, Debug)]
pub struct Noise {
    rng: Xoshiro256PlusPlus,
}

/// Layers of the ziggurat.
const ZIG_LAYERS: usize = 256;
/// Where the base strip's tail starts.
const ZIG_R: f64 = 3.654_152_885_361_009;
/// Area of each layer (of the unnormalised density e^{−x²/2}).
const ZIG_V: f64 = 4.928_673_233_99e-3;

/// Layer edges x_i (x_0 the base strip's virtual width V / f(R), x_1 = R, …, x_256 = 0) and
/// the density there, f_i = e^{−x_i²/2}.
struct Ziggurat {
    x: [f64; ZIG_LAYERS + 1],
    f: [f64; ZIG_LAYERS + 1],
}

fn ziggurat() -> &'static Ziggurat {
    static TABLE: std::sync::OnceLock<Ziggurat> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let pdf = |x: f64| (-0.5 * x * x).exp();
        let mut x = [0.0; ZIG_LAYERS + 1];
        x[0] = ZIG_V / pdf(ZIG_R);
        x[1] = ZIG_R;
        for i in 1..ZIG_LAYERS - 1 {
            // Each layer has area V: f(x_{i+1}) = f(x_i) + V / x_i.
            x[i + 1] = (-2.0 * (ZIG_V / x[i] + pdf(x[i])).ln()).sqrt();
        }
        x[ZIG_LAYERS] = 0.0;
        let f = x.map(pdf);
        Ziggurat { x, f }
    })
}

impl Noise {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        }
    }

    /// A uniform number in (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal draw.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let z = ziggurat();
        loop {
            let bits = self.rng.next_u64();
            let i = (bits & 0xff) as usize;
            // 53 bits for a uniform in (−1, 1), the layer from the low 8.
            let u = ((bits >> 11) as f64 + 0.5) * (2.0 / (1u64 << 53) as f64) - 1.0;
            let x = u * z.x[i];
            if x.abs() < z.x[i + 1] {
                return x;
            }
            if i == 0 {
                // The tail beyond R (Marsaglia's method).
                loop {
                    let a = -self.uniform().ln() / ZIG_R;
                    let b = -self.uniform().ln();
                    if 2.0 * b >= a * a {
                        return if u < 0.0 { -(ZIG_R + a) } else { ZIG_R + a };
                    }
                }
            }
            if z.f[i + 1] + (z.f[i] - z.f[i + 1]) * self.uniform() < (-0.5 * x * x).exp() {
                return x;
            }
        }
    }

    /// Three independent normals of standard deviation `sigma`.
    fn normal3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

/// One IMU sample (body frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Measured body rate, rad/s.
    pub gyro_radps: Vector3<f64>,
    /// Measured specific force (acceleration minus gravity), m/s².
    pub accel_mps2: Vector3<f64>,
}

/// Gyro and accelerometer with white noise and bias random walk.
#[derive(Clone, Debug)]
pub struct Imu {
    /// Per-sample gyro noise, rad/s.
    gyro_sigma: f64,
    /// Per-sample gyro bias step, rad/s.
    gyro_walk: f64,
    /// Per-sample accelerometer noise, m/s².
    accel_sigma: f64,
    /// Per-sample accelerometer bias step, m/s².
    accel_walk: f64,
    /// Current gyro bias, rad/s.
    pub gyro_bias: Vector3<f64>,
    /// Current accelerometer bias, m/s².
    pub accel_bias: Vector3<f64>,
}

impl Imu {
    /// The IMU of `cfg`.
    pub fn new(cfg: &SensorsConfig) -> Self {
        let f = cfg.imu_rate_hz;
        let dt = 1.0 / f;
        Self {
            gyro_sigma: cfg.gyro_noise_density * f.sqrt(),
            gyro_walk: cfg.gyro_bias_random_walk * dt.sqrt(),
            accel_sigma: cfg.accel_noise_density * f.sqrt(),
            accel_walk: cfg.accel_bias_random_walk * dt.sqrt(),
            gyro_bias: Vector3::from(cfg.gyro_bias),
            accel_bias: Vector3::zeros(),
        }
    }

    /// Per-sample standard deviation of the gyro's white noise, rad/s.
    pub fn gyro_sigma(&self) -> f64 {
        self.gyro_sigma
    }

    /// Per-sample standard deviation of the accelerometer's white noise, m/s².
    pub fn accel_sigma(&self) -> f64 {
        self.accel_sigma
    }

    /// Sample the true body rate and specific force (body frame); `noise` `None` measures
    /// without noise and without moving the biases.
    #[inline]
    pub fn sample(
        &mut self,
        omega_body: &Vector3<f64>,
        specific_force_body: &Vector3<f64>,
        noise: Option<&mut Noise>,
    ) -> ImuSample {
        match noise {
            Some(n) => {
                if self.gyro_walk > 0.0 {
                    self.gyro_bias += n.normal3(self.gyro_walk);
                }
                if self.accel_walk > 0.0 {
                    self.accel_bias += n.normal3(self.accel_walk);
                }
                let g = if self.gyro_sigma > 0.0 {
                    n.normal3(self.gyro_sigma)
                } else {
                    Vector3::zeros()
                };
                let a = if self.accel_sigma > 0.0 {
                    n.normal3(self.accel_sigma)
                } else {
                    Vector3::zeros()
                };
                ImuSample {
                    gyro_radps: omega_body + self.gyro_bias + g,
                    accel_mps2: specific_force_body + self.accel_bias + a,
                }
            }
            None => ImuSample {
                gyro_radps: omega_body + self.gyro_bias,
                accel_mps2: specific_force_body + self.accel_bias,
            },
        }
    }
}

/// One pose measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSample {
    /// Measured position, world frame, m.
    pub p: Vector3<f64>,
    /// Measured attitude (body to world).
    pub q: UnitQuaternion<f64>,
    /// Measured velocity, world frame, m/s, when the sensor measures it.
    pub v: Option<Vector3<f64>>,
}

/// Motion capture: position, attitude and optionally velocity with Gaussian noise.
#[derive(Clone, Debug)]
pub struct PoseSensor {
    position_sigma: f64,
    attitude_sigma: f64,
    velocity_sigma: Option<f64>,
}

impl PoseSensor {
    /// The pose sensor of `cfg`.
    pub fn new(cfg: &SensorsConfig) -> Self {
        Self {
            position_sigma: cfg.position_noise_m,
            attitude_sigma: cfg.attitude_noise_rad,
            velocity_sigma: cfg.velocity_noise_mps,
        }
    }

    /// Measure `truth`; `noise` `None` measures exactly.
    pub fn sample(&self, truth: &State, noise: Option<&mut Noise>) -> PoseSample {
        match noise {
            Some(n) => {
                let dp = n.normal3(self.position_sigma);
                let dth = n.normal3(self.attitude_sigma);
                let v = self.velocity_sigma.map(|s| truth.v + n.normal3(s));
                PoseSample {
                    p: truth.p + dp,
                    q: truth.q * UnitQuaternion::from_scaled_axis(dth),
                    v,
                }
            }
            None => PoseSample {
                p: truth.p,
                q: truth.q,
                v: self.velocity_sigma.map(|_| truth.v),
            },
        }
    }
}

/// The position/velocity/accelerometer-bias Kalman filter of one axis: its covariance
/// (shared by the three axes) and noise figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisFilter {
    /// Covariance of (p, v, b) per axis, m², (m/s)², (m/s²)².
    pub p: Matrix3<f64>,
    /// Accelerometer white-noise density, m/s²/√Hz (continuous process noise of v).
    accel_density: f64,
    /// Accelerometer bias random-walk density, m/s³/√Hz.
    bias_density: f64,
    /// Position measurement variance, m².
    r_position: f64,
    /// Velocity measurement variance, (m/s)², when velocity is measured.
    r_velocity: Option<f64>,
    /// The transition and process noise of the last step length (dt, F, Q).
    step: Option<(f64, Matrix3<f64>, Matrix3<f64>)>,
}

/// Smallest measurement variance the filter uses, m² or (m/s)² (a perfect sensor would make
/// the innovation covariance singular).
const MIN_VARIANCE: f64 = 1e-12;

impl AxisFilter {
    /// The filter of `cfg`, its covariance at `p0`.
    pub fn new(cfg: &SensorsConfig, p0: Matrix3<f64>) -> Self {
        Self {
            p: p0,
            accel_density: cfg.accel_noise_density,
            bias_density: cfg.accel_bias_random_walk,
            r_position: (cfg.position_noise_m * cfg.position_noise_m).max(MIN_VARIANCE),
            r_velocity: cfg.velocity_noise_mps.map(|s| (s * s).max(MIN_VARIANCE)),
            step: None,
        }
    }

    /// The transition of (p, v, b) over `dt` with the measured acceleration as input:
    /// p += v dt + ½(a − b) dt², v += (a − b) dt.
    pub fn transition(dt: f64) -> Matrix3<f64> {
        Matrix3::new(1.0, dt, -0.5 * dt * dt, 0.0, 1.0, -dt, 0.0, 0.0, 1.0)
    }

    /// Propagate the covariance over `dt`.
    #[inline]
    pub fn predict(&mut self, dt: f64) {
        let (f, q) = match &self.step {
            Some((h, f, q)) if *h == dt => (*f, *q),
            _ => {
                let (f, q) = self.noise_of(dt);
                self.step = Some((dt, f, q));
                (f, q)
            }
        };
        self.p = f * self.p * f.transpose() + q;
    }

    /// F and Q of a step of `dt`.
    fn noise_of(&self, dt: f64) -> (Matrix3<f64>, Matrix3<f64>) {
        let f = Self::transition(dt);
        let qa = self.accel_density * self.accel_density;
        let qb = self.bias_density * self.bias_density;
        // White acceleration noise integrated over the step (and the bias walk on b).
        let q = Matrix3::new(
            qa * dt * dt * dt / 3.0,
            qa * dt * dt / 2.0,
            0.0,
            qa * dt * dt / 2.0,
            qa * dt,
            0.0,
            0.0,
            0.0,
            qb * dt,
        );
        (f, q)
    }

    /// Fold in a position measurement: returns the gain applied to the innovation.
    pub fn update_position(&mut self) -> Vector3<f64> {
        self.update(0, self.r_position)
    }

    /// Fold in a velocity measurement (if the sensor has one): its gain.
    pub fn update_velocity(&mut self) -> Option<Vector3<f64>> {
        self.r_velocity.map(|r| self.update(1, r))
    }

    fn update(&mut self, row: usize, r: f64) -> Vector3<f64> {
        let s = self.p[(row, row)] + r;
        let k = self.p.column(row) / s;
        let h_row = self.p.row(row).into_owned();
        self.p -= k * h_row;
        // Keep it symmetric against rounding.
        self.p = (self.p + self.p.transpose()) * 0.5;
        k
    }
}

/// `q ⊗ exp(θ/2)` for a small rotation vector θ (a gyro step), by the series of the
/// exponential to fourth order (the error is below |θ|⁵/3840: 3e-13 at |θ| = 0.05 rad),
/// renormalised.
#[inline]
fn rotate_by(q: &UnitQuaternion<f64>, theta: &Vector3<f64>) -> UnitQuaternion<f64> {
    let t2 = theta.norm_squared();
    if t2 > 2.5e-3 {
        return q * UnitQuaternion::from_scaled_axis(*theta);
    }
    // cos(|θ|/2) and sin(|θ|/2)/|θ| to fourth order in |θ|.
    let w = 1.0 - t2 / 8.0 + t2 * t2 / 384.0;
    let s = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0;
    let dq = Quaternion::from_parts(w, theta * s);
    UnitQuaternion::new_normalize(q.quaternion() * dq)
}

/// The estimate the controller reads.
#[derive(Clone, Debug)]
pub struct Estimator {
    /// Estimated attitude (body to world).
    pub q: UnitQuaternion<f64>,
    /// Estimated gyro bias, rad/s.
    pub gyro_bias: Vector3<f64>,
    /// Latest bias-corrected body rate, rad/s.
    pub omega: Vector3<f64>,
    /// Estimated position, world frame, m.
    pub p: Vector3<f64>,
    /// Estimated velocity, world frame, m/s.
    pub v: Vector3<f64>,
    /// Estimated accelerometer bias, world frame, m/s².
    pub accel_bias: Vector3<f64>,
    /// The Kalman filter's covariance and noise figures.
    pub filter: AxisFilter,
    /// Gravity, m/s².
    gravity_mps2: f64,
    /// Complementary filter crossover, 1/s.
    attitude_gain: f64,
    /// Gyro-bias integral gain, 1/s².
    bias_gain: f64,
    /// Low-passed velocity and body rate for the derivative terms, when filtered.
    pub filtered: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Cut-off of that filter, Hz.
    cutoff_hz: Option<f64>,
}

impl Estimator {
    /// An estimator that starts at the true state `start` (the vehicle is placed at a known
    /// pose), with the covariance its filter settles to at rest.
    pub fn new(cfg: &SensorsConfig, start: &State, gravity_mps2: f64) -> Self {
        let p0 = Matrix3::from_diagonal(&Vector3::new(
            (cfg.position_noise_m * cfg.position_noise_m).max(MIN_VARIANCE),
            1e-4,
            1e-4,
        ));
        Self {
            q: start.q,
            gyro_bias: Vector3::zeros(),
            omega: start.omega_body,
            p: start.p,
            v: start.v,
            accel_bias: Vector3::zeros(),
            filter: AxisFilter::new(cfg, p0),
            gravity_mps2,
            attitude_gain: cfg.attitude_gain,
            bias_gain: cfg.gyro_bias_gain,
            filtered: cfg
                .derivative_cutoff_hz
                .map(|_| (start.v, start.omega_body)),
            cutoff_hz: cfg.derivative_cutoff_hz,
        }
    }

    /// Take the gains and noise figures of `cfg`, keeping the estimate and its covariance.
    pub fn retune(&mut self, cfg: &SensorsConfig) {
        let p = self.filter.p;
        self.filter = AxisFilter::new(cfg, p);
        self.attitude_gain = cfg.attitude_gain;
        self.bias_gain = cfg.gyro_bias_gain;
        self.cutoff_hz = cfg.derivative_cutoff_hz;
        match (self.filtered.is_some(), cfg.derivative_cutoff_hz.is_some()) {
            (false, true) => self.filtered = Some((self.v, self.omega)),
            (true, false) => self.filtered = None,
            _ => {}
        }
    }

    /// Propagate with one IMU sample over `dt` seconds.
    #[inline]
    pub fn propagate(&mut self, imu: &ImuSample, dt: f64) {
        self.omega = imu.gyro_radps - self.gyro_bias;
        // Acceleration in the world frame from the estimated attitude.
        let mut a = self.q * imu.accel_mps2 - self.accel_bias;
        a.z -= self.gravity_mps2;
        self.p += self.v * dt + a * (0.5 * dt * dt);
        self.v += a * dt;
        self.q = rotate_by(&self.q, &(self.omega * dt));
        self.filter.predict(dt);
    }

    /// Fold in a pose measurement taken `dt` seconds after the previous one.
    pub fn correct(&mut self, pose: &PoseSample, dt: f64) {
        // Attitude: a fraction of the rotation to the measured attitude, and the bias
        // integral on the same error (body frame).
        let err = (self.q.inverse() * pose.q).scaled_axis();
        let alpha = 1.0 - (-self.attitude_gain * dt).exp();
        self.q *= UnitQuaternion::from_scaled_axis(err * alpha);
        self.gyro_bias -= err * (self.bias_gain * dt);
        // Position, velocity and bias: the Kalman updates, axis by axis.
        let k = self.filter.update_position();
        let innovation = pose.p - self.p;
        self.apply(&k, &innovation);
        if let (Some(v), Some(k)) = (pose.v, self.filter.update_velocity()) {
            let innovation = v - self.v;
            self.apply(&k, &innovation);
        }
    }

    fn apply(&mut self, k: &Vector3<f64>, innovation: &Vector3<f64>) {
        self.p += innovation * k[0];
        self.v += innovation * k[1];
        // The filter's b is subtracted from the measured acceleration.
        self.accel_bias += innovation * k[2];
    }

    /// Advance the derivative low-pass by one controller period of `dt` seconds.
    pub fn filter_derivatives(&mut self, dt: f64) {
        if let (Some((v, w)), Some(fc)) = (&mut self.filtered, self.cutoff_hz) {
            let a = 1.0 - (-std::f64::consts::TAU * fc * dt).exp();
            *v += (self.v - *v) * a;
            *w += (self.omega - *w) * a;
        }
    }

    /// The state the controller reads: the estimate, with the low-passed velocity and body
    /// rate when the derivative filter is on.
    pub fn state(&self) -> State {
        let (v, w) = self.filtered.unwrap_or((self.v, self.omega));
        State {
            p: self.p,
            v,
            q: self.q,
            omega_body: w,
        }
    }
}

#[cfg(test)]
mod tests;

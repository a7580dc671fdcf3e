//! The sampled closed loop: what the flight actually is.
//!
//! The controller runs once per period T = 1 / `sim.controller_rate_hz` and holds its
//! command; between the controller and the rigid body lie the latency's delay line, the
//! mixer and the rotors' lag, and between the body and the controller the sensors and the
//! estimator (`sim::real`). The map from the loop's state at one controller step to the
//! next is the very code that flies (`RealVehicle::period`, noise off, no wind), on the
//! nominal vehicle. Its Jacobian is taken by central differences about an operating point
//! (hover, or the reference at a time, frozen), for each period of the sensor schedule,
//! which repeats every N periods ([`RealVehicle::hyperperiod`]); the product of the N
//! per-period maps is the one-hyperperiod map Φ, and its eigenvalues z are the loop's
//! poles (reported also as the equivalent s-plane poles ln z / (N T)).
//!
//! Loop state: true p, v (world), attitude as the rotation vector from the operating
//! attitude, ω (body), ∫e_p (with Ki), then the real vehicle's states
//! ([`RealVehicle::pack`]).
//!
//! Margins break the loop at one signal, linearised as x⁺ = A_j x + B_j u, y = C_j x (the
//! signal is computed from the state at the step's start, so there is no direct term):
//! - the attitude loop at the roll moment command (before the delay line);
//! - the position loop at the x component of the commanded specific force (in the
//!   controller, before the attitude law).
//!
//! The broken loop's frequency response ([`loop_transfer`], the lifted system's harmonic
//! transfer, exact for N = 1) gives the gain margin (dB, upward), the phase margin (deg)
//! and the delay margin (s, PM / ω at the gain crossover) of each loop
//! ([`margins_of_response`]); for N = 1 they equal closing the broken signal through a
//! gain k or a phase e^{−jφ} and asking when Φ's spectral radius reaches 1
//! ([`gain_margin_db`], [`phase_margin_deg`]; tested). The system's delay margin delays all
//! four command channels together by d whole controller periods, searched up to
//! [`DELAY_SEARCH_PERIODS`] and refined between periods by interpolating the spectral
//! radius ([`delay_margin_s`]): it is the extra `sensors.latency_s` that makes the flight
//! unstable.

use nalgebra::{Complex, DMatrix, UnitQuaternion, Vector3};

use crate::control::Controller;
use crate::dynamics::{Input, Plant, State, VehicleParams, Wind};
use crate::scenario::Scenario;
use crate::sim::{PeriodOutcome, RealVehicle};
use crate::trajectory::FlatOutput;

/// Where the loop is broken for a margin.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Break {
    /// The four command channels (thrust, roll, pitch, yaw moment) before the delay line.
    Command,
    /// The x component of the commanded specific force.
    Force,
}

impl Break {
    fn channels(self) -> usize {
        match self {
            Break::Command => 4,
            Break::Force => 1,
        }
    }
}

/// The per-period linearisations of one break: x⁺ = A_j x + B_j u, y = C_j x.
#[derive(Clone, Debug)]
pub struct Broken {
    /// A_j, j = 0..N.
    pub a: Vec<DMatrix<f64>>,
    /// B_j.
    pub b: Vec<DMatrix<f64>>,
    /// C_j.
    pub c: Vec<DMatrix<f64>>,
}

/// The sampled loop of a scenario about an operating point.
#[derive(Clone, Debug)]
pub struct SampledLoop {
    controller: Controller,
    nominal: VehicleParams,
    plant: Plant,
    real: RealVehicle,
    reference: FlatOutput,
    base: UnitQuaternion<f64>,
    truth: State,
    /// Controller period, s.
    pub period_s: f64,
    substeps: usize,
    /// Controller periods per repetition of the sensor schedule.
    pub hyperperiod: usize,
    integral: bool,
    x0: Vec<f64>,
    /// Which loop each state belongs to (`true`: position).
    pub position_states: Vec<bool>,
    /// Index of the estimated x position, when estimated.
    estimate_x: Option<usize>,
}

/// The system's delay margin is searched up to this many controller periods (beyond it:
/// `None`); each step of the search is an eigenvalue problem of n + 4 d states.
pub const DELAY_SEARCH_PERIODS: usize = 32;

/// Step of the central differences, relative to max(1, |x|).
const FD_STEP: f64 = 1e-6;
/// Seconds of covariance recursion that settle the estimator's filter.
const SETTLE_S: f64 = 30.0;

impl SampledLoop {
    /// The sampled loop of `scenario` about `reference` (frozen over the linearisation).
    pub fn new(scenario: &Scenario, reference: &FlatOutput) -> Self {
        let nominal = scenario.vehicle_params();
        let controller = {
            let mut c = scenario.controller();
            c.reset();
            c
        };
        let plant = Plant::new(nominal.clone(), scenario.sim.integrator);
        let q_r = super::reference_attitude(reference, &nominal);
        let (omega_r, _) = super::reference_rates(reference, &nominal);
        let truth = State {
            p: reference.p,
            v: reference.v,
            q: q_r,
            omega_body: omega_r,
        };
        let period_s = 1.0 / scenario.sim.controller_rate_hz;
        let substeps = scenario.sim.substeps();
        let mut real = RealVehicle::new(
            scenario.rotor_params(),
            scenario.sensors.as_ref(),
            &nominal,
            &truth,
            scenario.sim.dt,
            scenario.latency_periods(),
        )
        .without_noise();
        // The command at zero error fills the delay line and sets the rotors' speeds.
        let command = controller
            .clone()
            .update(&truth, reference, &nominal, period_s)
            .command;
        for c in real.delay.iter_mut() {
            *c = command;
        }
        if let Some(r) = &mut real.rotors {
            r.speeds_radps = r.mixer.mix(&command).speeds_radps;
        }
        let hyperperiod = real.hyperperiod(substeps);
        real.settle_covariance(scenario.sim.dt, (hyperperiod * substeps) as u64, SETTLE_S);
        let integral = super::state_count(&controller) > 12;
        let mut position_states = vec![true; 6];
        position_states.extend([false; 6]);
        if integral {
            position_states.extend([true; 3]);
        }
        let offset = position_states.len();
        position_states.extend(real.position_flags());
        let estimate_x = real.estimate_position_index().map(|i| i + offset);
        let mut s = Self {
            controller,
            nominal,
            plant,
            real,
            reference: *reference,
            base: q_r,
            truth,
            period_s,
            substeps,
            hyperperiod,
            integral,
            x0: Vec::new(),
            position_states,
            estimate_x,
        };
        s.x0 = s.pack(&s.truth, &s.controller, &s.real);
        s
    }

    /// Number of loop states.
    pub fn states(&self) -> usize {
        self.x0.len()
    }

    fn pack(&self, truth: &State, ctl: &Controller, real: &RealVehicle) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.x0.len().max(16));
        x.extend(truth.p.iter());
        x.extend(truth.v.iter());
        x.extend((self.base.inverse() * truth.q).scaled_axis().iter());
        x.extend(truth.omega_body.iter());
        if self.integral {
            x.extend(ctl.integral().iter());
        }
        real.pack(&self.base, &mut x);
        x
    }

    fn unpack(&self, x: &[f64]) -> (State, Controller, RealVehicle) {
        let v3 = |i: usize| Vector3::new(x[i], x[i + 1], x[i + 2]);
        let truth = State {
            p: v3(0),
            v: v3(3),
            q: self.base * UnitQuaternion::from_scaled_axis(v3(6)),
            omega_body: v3(9),
        };
        let mut ctl = self.controller.clone();
        let mut i = 12;
        if self.integral {
            ctl.set_integral(v3(12));
            i = 15;
        }
        let mut real = self.real.clone();
        real.unpack(&self.base, &x[i..]);
        (truth, ctl, real)
    }

    /// One period of the very code that flies (`RealVehicle::period`) about the frozen
    /// reference, on the nominal vehicle, in still air.
    fn still_period(
        &self,
        real: &mut RealVehicle,
        truth: &mut State,
        ctl: &mut Controller,
    ) -> PeriodOutcome {
        real.period(
            truth,
            ctl,
            &self.reference,
            &self.nominal,
            &self.plant,
            &Wind::default(),
            0.0,
            self.period_s,
            self.substeps,
        )
    }

    /// One controller period at phase `j` from packed state `x`, the broken signal (if
    /// any) set to `u`: the next state and the broken signal's value as computed.
    fn period(&self, x: &[f64], j: usize, brk: Break, u: Option<&[f64]>) -> (Vec<f64>, Vec<f64>) {
        let (mut truth, mut ctl, mut real) = self.unpack(x);
        real.set_clock((j * self.substeps) as u64);
        match (brk, u) {
            (Break::Command, Some(u)) => {
                real.command_override = Some(Input {
                    thrust_n: u[0],
                    moment_body_nm: Vector3::new(u[1], u[2], u[3]),
                });
            }
            (Break::Force, Some(u)) => ctl.force_override = Some((0, u[0])),
            (_, None) => {}
        }
        let out = self.still_period(&mut real, &mut truth, &mut ctl);
        real.command_override = None;
        ctl.force_override = None;
        let y = match brk {
            Break::Force => vec![out.control.force_command.x],
            Break::Command => {
                let c = out.control.command;
                vec![
                    c.thrust_n,
                    c.moment_body_nm.x,
                    c.moment_body_nm.y,
                    c.moment_body_nm.z,
                ]
            }
        };
        (self.pack(&truth, &ctl, &real), y)
    }

    fn step_of(&self, v: f64) -> f64 {
        FD_STEP * v.abs().max(1.0)
    }

    /// The per-period linearisations with the loop broken at `brk`.
    pub fn broken(&self, brk: Break) -> Broken {
        let n = self.x0.len();
        let m = brk.channels();
        let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
        for j in 0..self.hyperperiod {
            // The operating point's signal value (its own output closes the loop).
            let (_, y0) = self.period(&self.x0, j, brk, None);
            let mut aj = DMatrix::zeros(n, n);
            let mut cj = DMatrix::zeros(m, n);
            for i in 0..n {
                let h = self.step_of(self.x0[i]);
                let mut xp = self.x0.clone();
                xp[i] += h;
                let mut xm = self.x0.clone();
                xm[i] -= h;
                let (fp, yp) = self.period(&xp, j, brk, Some(&y0));
                let (fm, ym) = self.period(&xm, j, brk, Some(&y0));
                for r in 0..n {
                    aj[(r, i)] = (fp[r] - fm[r]) / (2.0 * h);
                }
                for r in 0..m {
                    cj[(r, i)] = (yp[r] - ym[r]) / (2.0 * h);
                }
            }
            let mut bj = DMatrix::zeros(n, m);
            for k in 0..m {
                let h = self.step_of(y0[k]);
                let mut up = y0.clone();
                up[k] += h;
                let mut um = y0.clone();
                um[k] -= h;
                let (fp, _) = self.period(&self.x0, j, brk, Some(&up));
                let (fm, _) = self.period(&self.x0, j, brk, Some(&um));
                for r in 0..n {
                    bj[(r, k)] = (fp[r] - fm[r]) / (2.0 * h);
                }
            }
            a.push(aj);
            b.push(bj);
            c.push(cj);
        }
        Broken { a, b, c }
    }

    /// The one-hyperperiod map of the closed loop.
    pub fn closed_map(broken: &Broken) -> DMatrix<f64> {
        let n = broken.a[0].nrows();
        let mut phi = DMatrix::identity(n, n);
        for j in 0..broken.a.len() {
            let aj = &broken.a[j] + &broken.b[j] * &broken.c[j];
            phi = aj * phi;
        }
        phi
    }

    /// Whether a 1 cm position error (along any axis) or a 1° roll or pitch error already
    /// drives the thrust or the roll or pitch moment to its limit: `(position, attitude)`.
    /// (The yaw moment, which the mixer gives up first, does not count.)
    pub fn saturates(&self) -> (bool, bool) {
        let check = |truth: &State| {
            let mut ctl = self.controller.clone();
            let cmd = ctl
                .update(truth, &self.reference, &self.nominal, self.period_s)
                .command;
            let got = match &self.real.rotors {
                Some(r) => r.mixer.mix(&cmd).achieved,
                None => cmd.saturate(&self.nominal).0,
            };
            let tol = 1e-9 * (1.0 + cmd.thrust_n.abs() + cmd.moment_body_nm.norm());
            !cmd.thrust_n.is_finite()
                || (got.thrust_n - cmd.thrust_n).abs() > tol
                || (got.moment_body_nm.x - cmd.moment_body_nm.x).abs() > tol
                || (got.moment_body_nm.y - cmd.moment_body_nm.y).abs() > tol
        };
        let mut pos = false;
        let mut att = false;
        for sign in [-1.0, 1.0] {
            for axis in 0..3 {
                let mut t = self.truth;
                t.p[axis] += 0.01 * sign;
                pos |= check(&t);
            }
            for axis in 0..2 {
                let mut t = self.truth;
                let mut rot = Vector3::zeros();
                rot[axis] = sign * 1f64.to_radians();
                t.q = self.truth.q * UnitQuaternion::from_scaled_axis(rot);
                att |= check(&t);
            }
        }
        (pos, att)
    }

    /// Fly the sampled loop itself (noise off, actuator limits on) for `seconds` from the
    /// operating point displaced by 1 cm in x and 1° in roll (truth and estimate alike):
    /// whether the saturated loop recovers.
    pub fn recovery(&self, seconds: f64) -> Recovery {
        let mut x = self.x0.clone();
        for i in self.x_position_states() {
            x[i] += 0.01;
        }
        let (mut truth, mut ctl, mut real) = self.unpack(&x);
        let roll = UnitQuaternion::from_scaled_axis(Vector3::new(1f64.to_radians(), 0.0, 0.0));
        truth.q *= roll;
        if let Some(s) = &mut real.sensing {
            s.estimator.q *= roll;
        }
        let periods = (seconds / self.period_s).ceil().max(1.0) as usize;
        let last = periods.saturating_sub((1.0 / self.period_s) as usize);
        let mut out = Recovery {
            peak_error_m: 0.0,
            final_error_m: 0.0,
            recovered: true,
        };
        for k in 0..periods {
            self.still_period(&mut real, &mut truth, &mut ctl);
            let e = (truth.p - self.reference.p).norm();
            if !(e.is_finite() && truth.is_finite()) || e > 1.0 {
                out.recovered = false;
                out.peak_error_m = f64::INFINITY;
                return out;
            }
            out.peak_error_m = out.peak_error_m.max(e);
            if k >= last {
                out.final_error_m = out.final_error_m.max(e);
            }
        }
        // Back below the initial error, and the tilt back under 1°.
        let tilt = truth.q.angle_to(&self.truth.q);
        out.recovered = out.final_error_m < 0.01 && tilt < 1f64.to_radians();
        out
    }

    /// Indices of the states a 1 m step of the x reference moves by −1 m: the true x and,
    /// when estimated, the estimated x.
    pub fn x_position_states(&self) -> Vec<usize> {
        std::iter::once(0).chain(self.estimate_x).collect()
    }
}

/// What [`SampledLoop::recovery`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recovery {
    /// Largest position error on the way, m (∞: it crashed or left the numbers).
    pub peak_error_m: f64,
    /// Largest position error over the last second, m.
    pub final_error_m: f64,
    /// Back below 1 cm and 1° at the end.
    pub recovered: bool,
}

/// Spectral radius of a real matrix.
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    super::eigenvalues(m)
        .iter()
        .map(|z| z.norm())
        .fold(
            0.0,
            |a: f64, b| if b.is_nan() { f64::NAN } else { a.max(b) },
        )
}

fn spectral_radius_complex(m: DMatrix<Complex<f64>>) -> f64 {
    let n = m.nrows();
    match nalgebra::linalg::Schur::try_new(m, 1e-14, 4000) {
        Some(s) => {
            let (_, t) = s.unpack();
            (0..n).map(|i| t[(i, i)].norm()).fold(0.0, f64::max)
        }
        None => f64::NAN,
    }
}

/// Spectral radius of the hyperperiod map with the broken channel `ch` closed through the
/// complex gain `g` (the other channels closed directly).
fn radius_with_gain(broken: &Broken, ch: usize, g: Complex<f64>) -> f64 {
    let n = broken.a[0].nrows();
    let mut phi: DMatrix<Complex<f64>> = DMatrix::identity(n, n);
    for j in 0..broken.a.len() {
        let mut bg: DMatrix<Complex<f64>> = broken.b[j].map(|x| Complex::new(x, 0.0));
        for r in 0..n {
            bg[(r, ch)] *= g;
        }
        let aj = broken.a[j].map(|x| Complex::new(x, 0.0))
            + bg * broken.c[j].map(|x| Complex::new(x, 0.0));
        phi = aj * phi;
    }
    spectral_radius_complex(phi)
}

/// Spectral radius with `d` extra controller periods of delay on the channels `chans`.
fn radius_with_delay(broken: &Broken, chans: &[usize], d: usize) -> f64 {
    let n = broken.a[0].nrows();
    let m = chans.len();
    let size = n + m * d;
    let mut phi = DMatrix::identity(size, size);
    for j in 0..broken.a.len() {
        let (a, b, c) = (&broken.a[j], &broken.b[j], &broken.c[j]);
        // Channels not delayed close directly.
        let mut a_cl = a.clone();
        for k in 0..b.ncols() {
            if !chans.contains(&k) {
                a_cl += b.column(k) * c.row(k);
            }
        }
        let mut aug = DMatrix::zeros(size, size);
        aug.view_mut((0, 0), (n, n)).copy_from(&a_cl);
        // Shift register: block r holds y delayed by r + 1 periods.
        for (slot, &k) in chans.iter().enumerate() {
            let oldest = n + (d - 1) * m + slot;
            // x⁺ gets B_k times the oldest held value.
            for r in 0..n {
                aug[(r, oldest)] = b[(r, k)];
            }
            // The newest slot takes C_k x.
            for col in 0..n {
                aug[(n + slot, col)] = c[(k, col)];
            }
            for age in 1..d {
                aug[(n + age * m + slot, n + (age - 1) * m + slot)] = 1.0;
            }
        }
        phi = aug * phi;
    }
    spectral_radius(&phi)
}

/// The broken loop of one channel, lifted over the schedule and prepared for its
/// frequency response: the per-period maps with the other channels closed, the free
/// responses, and the complex Schur form Φ = Q T Q* of the schedule's free map, so that each
/// frequency costs O(N n²).
struct Lifted {
    a_cl: Vec<DMatrix<Complex<f64>>>,
    b: Vec<nalgebra::DVector<Complex<f64>>>,
    c: Vec<nalgebra::RowDVector<Complex<f64>>>,
    /// C_j Φ_j: the output at period j of the free response (Φ_j the map up to j).
    free_y: Vec<nalgebra::RowDVector<Complex<f64>>>,
    q: DMatrix<Complex<f64>>,
    t: DMatrix<Complex<f64>>,
    period_s: f64,
}

impl Lifted {
    fn new(broken: &Broken, ch: usize, period_s: f64) -> Option<Self> {
        let n_per = broken.a.len();
        let n = broken.a[0].nrows();
        let c64 = |m: &DMatrix<f64>| m.map(|x| Complex::new(x, 0.0));
        let mut a_cl = Vec::with_capacity(n_per);
        let (mut b, mut c, mut free_y) = (Vec::new(), Vec::new(), Vec::new());
        let mut phi: DMatrix<Complex<f64>> = DMatrix::identity(n, n);
        for j in 0..n_per {
            let mut a = broken.a[j].clone();
            for k in 0..broken.b[j].ncols() {
                if k != ch {
                    a += broken.b[j].column(k) * broken.c[j].row(k);
                }
            }
            let a = c64(&a);
            let cj = broken.c[j].row(ch).map(|x| Complex::new(x, 0.0));
            free_y.push(&cj * &phi);
            phi = &a * phi;
            b.push(broken.b[j].column(ch).map(|x| Complex::new(x, 0.0)));
            c.push(cj);
            a_cl.push(a);
        }
        let (q, t) = nalgebra::linalg::Schur::try_new(phi, 1e-14, 4000)?.unpack();
        Some(Self {
            a_cl,
            b,
            c,
            free_y,
            q,
            t,
            period_s,
        })
    }

    /// L at `omega_radps` (see [`loop_transfer`]).
    fn at(&self, omega_radps: f64) -> Complex<f64> {
        let n_per = self.a_cl.len();
        let n = self.t.nrows();
        let u = |j: usize| Complex::from_polar(1.0, omega_radps * self.period_s * j as f64);
        let mut forced: nalgebra::DVector<Complex<f64>> = nalgebra::DVector::zeros(n);
        let mut forced_y = Vec::with_capacity(n_per);
        for j in 0..n_per {
            forced_y.push((&self.c[j] * &forced)[0]);
            forced = &self.a_cl[j] * forced + &self.b[j] * u(j);
        }
        // x = (z I − Φ)⁻¹ forced, by the Schur form: Q (z I − T)⁻¹ Q* forced.
        let z = Complex::from_polar(1.0, omega_radps * self.period_s * n_per as f64);
        let mut m = -self.t.clone();
        for i in 0..n {
            m[(i, i)] += z;
        }
        let rhs = self.q.adjoint() * forced;
        let Some(y) = m.solve_upper_triangular(&rhs) else {
            return Complex::new(f64::NAN, f64::NAN);
        };
        let x = &self.q * y;
        let mut h0 = Complex::new(0.0, 0.0);
        for (j, (fy, free)) in forced_y.iter().zip(&self.free_y).enumerate() {
            let y = fy + (free * &x)[0];
            h0 += y * u(j).conj();
        }
        -(h0 / n_per as f64)
    }
}

/// The broken loop's frequency response at `omega_radps`, as the loop transfer L with the
/// loop closed as 1 + L = 0 (so the phase margin is 180° + arg L at |L| = 1).
///
/// The loop is periodic over the N periods of the sensor schedule: L is the fundamental
/// component of the response to a unit sinusoid injected at the break (the lifted
/// system's harmonic transfer, exact for N = 1), with the other channels closed directly.
pub fn loop_transfer(broken: &Broken, ch: usize, omega_radps: f64, period_s: f64) -> Complex<f64> {
    Lifted::new(broken, ch, period_s)
        .map_or(Complex::new(f64::NAN, f64::NAN), |l| l.at(omega_radps))
}

/// A Bode plot of the broken loop: `points` frequencies log-spaced from `lo` to the
/// controller's Nyquist frequency π / T, as (rad/s, |L| dB, arg L degrees in (−360, 0]).
pub fn bode(broken: &Broken, ch: usize, period_s: f64, lo: f64, points: usize) -> Vec<[f64; 3]> {
    let hi = std::f64::consts::PI / period_s;
    let points = points.clamp(2, 1000);
    let mut out = Vec::with_capacity(points);
    let Some(lifted) = Lifted::new(broken, ch, period_s) else {
        return out;
    };
    let mut last_phase: Option<f64> = None;
    for k in 0..points {
        let w = lo
            * (hi / lo).powf(k as f64 / (points - 1) as f64)
            * if k + 1 == points { 0.999 } else { 1.0 };
        let l = lifted.at(w);
        if !(l.re.is_finite() && l.im.is_finite()) {
            continue;
        }
        // Unwrapped phase, continuous from one frequency to the next.
        let mut ph = l.im.atan2(l.re).to_degrees();
        if let Some(p) = last_phase {
            while ph - p > 180.0 {
                ph -= 360.0;
            }
            while ph - p < -180.0 {
                ph += 360.0;
            }
        } else if ph > 0.0 {
            ph -= 360.0;
        }
        last_phase = Some(ph);
        out.push([w, 20.0 * l.norm().max(1e-300).log10(), ph]);
    }
    out
}

/// Gain, phase and delay margins of channel `ch` from its loop transfer, read on a fine
/// log grid of `points` frequencies from `lo` to the Nyquist frequency, crossings
/// interpolated: the upward gain margin (dB) is −|L| dB where the phase falls through
/// −180° (mod 360°) below 0 dB; the phase margin (°) the smallest |180° + arg L| where |L|
/// falls through 0 dB; the delay margin (s) the smallest phase lag left there over its
/// frequency, PM / ω. `None` where no such crossing lies below the Nyquist frequency.
pub fn margins_of_response(
    broken: &Broken,
    ch: usize,
    period_s: f64,
    lo: f64,
    points: usize,
) -> (Option<f64>, Option<f64>, Option<f64>) {
    let b = bode(broken, ch, period_s, lo, points);
    let (mut gm, mut pm, mut dm): (Option<f64>, Option<f64>, Option<f64>) = (None, None, None);
    let wrap = |ph: f64| (ph + 180.0).rem_euclid(360.0) - 180.0;
    for w in b.windows(2) {
        let ([w0, g0, p0], [w1, g1, p1]) = (w[0], w[1]);
        // Gain crossover (down through 0 dB, or up).
        if (g0 >= 0.0) != (g1 >= 0.0) {
            let t = g0 / (g0 - g1);
            let ph = p0 + t * (p1 - p0);
            let omega = w0 * (w1 / w0).powf(t);
            // Phase left before −180°: positive when stable on this crossing.
            let left = wrap(ph + 180.0);
            pm = Some(pm.map_or(left.abs(), |m: f64| m.min(left.abs())));
            if left > 0.0 {
                let d = left.to_radians() / omega;
                dm = Some(dm.map_or(d, |m: f64| m.min(d)));
            }
        }
        // Phase crossover of −180° (mod 360°) below 0 dB.
        let (q0, q1) = (wrap(p0 + 180.0), wrap(p1 + 180.0));
        if (q0 > 0.0) != (q1 > 0.0) && (q0 - q1).abs() < 180.0 {
            let t = q0 / (q0 - q1);
            let g = g0 + t * (g1 - g0);
            if g < 0.0 {
                gm = Some(gm.map_or(-g, |m: f64| m.min(-g)));
            }
        }
    }
    // At the Nyquist frequency a one-period loop's response is real: a phase of −180°
    // there is a crossing the grid's last point stops just short of.
    let nyquist = loop_transfer(broken, ch, std::f64::consts::PI / period_s, period_s);
    let phase = nyquist.im.atan2(nyquist.re).to_degrees();
    if nyquist.norm() < 1.0 && wrap(phase + 180.0).abs() < 1.0 {
        let g = 20.0 * nyquist.norm().max(1e-300).log10();
        gm = Some(gm.map_or(-g, |m: f64| m.min(-g)));
    }
    (gm, pm, dm)
}

/// The first value in (0, `max`] at which `unstable` turns true, scanning in steps of
/// `step` and bisecting `iterations` times (`None`: unstable at 0 already, or stable up to
/// `max`).
fn first_unstable(
    unstable: impl Fn(f64) -> bool,
    step: f64,
    max: f64,
    iterations: usize,
) -> Option<f64> {
    if unstable(0.0) {
        return None;
    }
    let mut lo = 0.0;
    let mut x = step;
    let mut hi = loop {
        if x > max {
            return None;
        }
        if unstable(x) {
            break x;
        }
        lo = x;
        x += step;
    };
    for _ in 0..iterations {
        let mid = 0.5 * (lo + hi);
        if unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Upward gain margin of channel `ch`, dB, by closing the broken loop through a real gain
/// (None: none up to 80 dB, or unstable already).
pub fn gain_margin_db(broken: &Broken, ch: usize) -> Option<f64> {
    first_unstable(
        |db| radius_with_gain(broken, ch, Complex::new(10f64.powf(db / 20.0), 0.0)) >= 1.0,
        3.0,
        80.0,
        14,
    )
}

/// Phase margin of channel `ch`, degrees, by closing the broken loop through a phase
/// (None: none up to 180°, or unstable already).
pub fn phase_margin_deg(broken: &Broken, ch: usize) -> Option<f64> {
    first_unstable(
        |deg| radius_with_gain(broken, ch, Complex::from_polar(1.0, -deg.to_radians())) >= 1.0,
        4.0,
        180.0,
        12,
    )
}

/// Delay margin of the channels `chans`, s: the extra delay at which the loop becomes
/// unstable (None: stable up to the latency limit, or unstable already).
pub fn delay_margin_s(broken: &Broken, chans: &[usize], period_s: f64) -> Option<f64> {
    let rho = |d: usize| {
        if d == 0 {
            let mut g = broken.clone();
            // Zero delay: all channels closed directly.
            for j in 0..g.a.len() {
                g.a[j] = &g.a[j] + &g.b[j] * &g.c[j];
                g.b[j].fill(0.0);
            }
            spectral_radius(&SampledLoop::closed_map(&g))
        } else {
            radius_with_delay(broken, chans, d)
        }
    };
    let r0 = rho(0);
    if r0.is_nan() || r0 >= 1.0 {
        return None;
    }
    let max = DELAY_SEARCH_PERIODS;
    let (mut lo, mut r_lo) = (0usize, r0);
    let mut d = 1usize;
    let (hi, r_hi) = loop {
        let r = rho(d);
        if r.is_nan() || r >= 1.0 {
            break (d, r);
        }
        lo = d;
        r_lo = r;
        if d >= max {
            return None;
        }
        d = (d * 2).min(max);
    };
    let (mut hi, mut r_hi) = (hi, r_hi);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        let r = rho(mid);
        if r < 1.0 {
            lo = mid;
            r_lo = r;
        } else {
            hi = mid;
            r_hi = r;
        }
    }
    // Between whole periods: where the spectral radius, interpolated, reaches 1.
    let frac = if r_hi.is_finite() && r_hi > r_lo {
        ((1.0 - r_lo) / (r_hi - r_lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    Some((lo as f64 + frac) * period_s)
}

//! The real vehicle's side of one controller period: what lies between the controller and
//! the rigid body when a scenario turns on rotors (`vehicle.rotor_*` keys) or sensors
//! (`[sensors]`).
//!
//! One period ([`RealVehicle::period`]):
//! 1. the controller reads the estimate (the true state without sensors);
//! 2. its command enters the latency's delay line (`sensors.latency_s`, whole controller
//!    periods) and the command leaving it is what the actuators get;
//! 3. with rotors, the mixer turns that command into rotor speed commands (held over the
//!    period), and every plant step advances the rotor speeds by their first-order lag and
//!    applies the wrench of their mean k_f ω² over the step; without rotors the command is
//!    clipped to the thrust and moment limits as in an ideal flight;
//! 4. after each plant step, the IMU samples when its period has elapsed (the estimator
//!    propagates) and the pose sensor likewise (the estimator corrects).
//!
//! The schedule runs on the plant-step clock, so the sampled loop repeats exactly every
//! [`RealVehicle::hyperperiod`] controller periods (the loop analysis linearises that map).
//! [`RealVehicle::pack`] / [`RealVehicle::unpack`] list every state it adds, for that
//! linearisation.

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};

use crate::control::{ControlOutput, Controller};
use crate::dynamics::{Input, Plant, RotorParams, Rotors, State, VehicleParams, Wind};
use crate::sensors::{Estimator, Imu, Noise, PoseSensor, SensorsConfig};
use crate::trajectory::FlatOutput;

/// What one period did.
#[derive(Clone, Copy, Debug)]
pub struct PeriodOutcome {
    /// The controller's outputs (from the state it read).
    pub control: ControlOutput,
    /// The wrench the vehicle felt over the last plant step of the period.
    pub input: Input,
    /// Whether the command was clipped (thrust/moment limits, or the mixer had to give
    /// something up).
    pub saturated: bool,
    /// The state the controller read.
    pub estimate: State,
    /// Rotor speeds at the end of the period, rad/s (zeros without rotors).
    pub rotor_speeds_radps: [f64; 4],
}

/// The sensors, their noise and the estimator.
#[derive(Clone, Debug)]
pub struct Sensing {
    /// The IMU (and its current biases).
    pub imu: Imu,
    /// The pose sensor.
    pub pose: PoseSensor,
    /// The noise generator; `None` measures without noise (the loop analysis).
    pub noise: Option<Noise>,
    /// The estimator.
    pub estimator: Estimator,
    /// Plant steps per IMU sample and per pose sample.
    imu_every: u64,
    pose_every: u64,
}

/// Rotors, sensors, estimator and latency of one flight.
#[derive(Clone, Debug)]
pub struct RealVehicle {
    /// The rotors, when modelled.
    pub rotors: Option<Rotors>,
    /// Sensors and estimator, when modelled.
    pub sensing: Option<Sensing>,
    /// Commands on their way to the actuators, oldest first.
    pub delay: VecDeque<Input>,
    /// Plant steps taken (the sensor schedule's clock).
    plant_step: u64,
    /// When set, replaces the controller's command before the delay line (the loop
    /// analysis breaks the loop here).
    pub command_override: Option<Input>,
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

impl RealVehicle {
    /// The real vehicle of a flight that starts at rest at `start`, holding the nominal
    /// hover (rotors at hover speed, the delay line full of the hover command).
    /// `latency_periods` whole controller periods of delay; `dt_s` the plant step.
    pub fn new(
        rotors: Option<RotorParams>,
        sensors: Option<&SensorsConfig>,
        nominal: &VehicleParams,
        start: &State,
        dt_s: f64,
        latency_periods: usize,
    ) -> Self {
        let weight = nominal.mass_kg * nominal.gravity_mps2;
        let hover = Input {
            thrust_n: weight,
            moment_body_nm: Vector3::zeros(),
        };
        let rotors = rotors.map(|p| Rotors::new(p, [p.hover_speed_radps(weight); 4]));
        let sensing = sensors.map(|cfg| {
            let every = |hz: f64| ((1.0 / hz) / dt_s).round().max(1.0) as u64;
            Sensing {
                imu: Imu::new(cfg),
                pose: PoseSensor::new(cfg),
                noise: Some(Noise::new(cfg.seed)),
                estimator: Estimator::new(cfg, start, nominal.gravity_mps2),
                imu_every: every(cfg.imu_rate_hz),
                pose_every: every(cfg.position_rate_hz),
            }
        });
        Self {
            rotors,
            sensing,
            delay: std::iter::repeat_n(hover, latency_periods).collect(),
            plant_step: 0,
            command_override: None,
        }
    }

    /// The vehicle `old` with its rotors, sensors or latency changed in flight (live
    /// scenario keys), or a new one where there was none: what stays keeps its state (rotor speeds, the estimate, the biases, the noise generator, the
    /// commands under way); what is new starts from `truth` at hover (new rotors at the
    /// nominal hover speed, a new estimator at the true state). A longer delay line is
    /// filled with the newest command under way, a shorter one drops the oldest.
    pub fn reconfigured(
        old: Option<Self>,
        rotors: Option<RotorParams>,
        sensors: Option<&SensorsConfig>,
        nominal: &VehicleParams,
        truth: &State,
        dt_s: f64,
        latency_periods: usize,
    ) -> Self {
        let fresh = RealVehicle::new(rotors, sensors, nominal, truth, dt_s, latency_periods);
        let Some(mut this) = old else {
            return fresh;
        };
        this.reconfigure_from(fresh, rotors, sensors, latency_periods);
        this
    }

    /// [`Self::reconfigured`] of an existing vehicle, `fresh` the new one.
    fn reconfigure_from(
        &mut self,
        fresh: Self,
        rotors: Option<RotorParams>,
        sensors: Option<&SensorsConfig>,
        latency_periods: usize,
    ) {
        self.rotors = match (self.rotors.take(), rotors) {
            (Some(mut r), Some(p)) => {
                r.set_params(p);
                Some(r)
            }
            (_, Some(_)) => fresh.rotors,
            (_, None) => None,
        };
        self.sensing = match (self.sensing.take(), fresh.sensing, sensors) {
            (Some(mut old), Some(new), Some(cfg)) => {
                let (gyro_bias, accel_bias) = (old.imu.gyro_bias, old.imu.accel_bias);
                old.imu = new.imu;
                old.imu.gyro_bias = gyro_bias;
                old.imu.accel_bias = accel_bias;
                old.pose = new.pose;
                old.imu_every = new.imu_every;
                old.pose_every = new.pose_every;
                old.estimator.retune(cfg);
                Some(old)
            }
            (_, new, _) => new,
        };
        let newest = self.delay.back().copied().or(fresh.delay.back().copied());
        while self.delay.len() > latency_periods {
            self.delay.pop_front();
        }
        while self.delay.len() < latency_periods {
            self.delay.push_back(newest.unwrap_or_default());
        }
    }

    /// Measure without noise from now on (the loop analysis).
    pub fn without_noise(mut self) -> Self {
        if let Some(s) = &mut self.sensing {
            s.noise = None;
        }
        self
    }

    /// Controller periods after which the whole schedule (IMU, pose, controller) repeats.
    pub fn hyperperiod(&self, substeps: usize) -> usize {
        let n = substeps as u64;
        let mut l = n;
        if let Some(s) = &self.sensing {
            for e in [s.imu_every, s.pose_every] {
                l = l / gcd(l, e) * e;
            }
        }
        (l / n) as usize
    }

    /// Set the sensor schedule's clock to `plant_step` plant steps (the loop analysis
    /// linearises each period of the schedule from its phase).
    pub fn set_clock(&mut self, plant_step: u64) {
        self.plant_step = plant_step;
    }

    /// Index of the estimated position in [`RealVehicle::pack`]'s layout, when estimated.
    pub fn estimate_position_index(&self) -> Option<usize> {
        self.sensing.as_ref()?;
        Some(4 * usize::from(self.rotors.is_some()) + 4 * self.delay.len() + 9)
    }

    /// Bring the estimator's covariance to the periodic steady state its schedule settles
    /// to (it does not depend on the measurements): `seconds` of predictions and updates,
    /// ending on a multiple of `hyper_steps` plant steps.
    pub fn settle_covariance(&mut self, dt_s: f64, hyper_steps: u64, seconds: f64) {
        let Some(s) = &mut self.sensing else {
            return;
        };
        let steps = ((seconds / dt_s) as u64 / hyper_steps.max(1) + 1) * hyper_steps.max(1);
        for k in 1..=steps {
            if k.is_multiple_of(s.imu_every) {
                s.estimator.filter.predict(s.imu_every as f64 * dt_s);
            }
            if k.is_multiple_of(s.pose_every) {
                s.estimator.filter.update_position();
                s.estimator.filter.update_velocity();
            }
        }
    }

    /// The state the controller reads now.
    pub fn seen(&self, truth: &State) -> State {
        self.sensing
            .as_ref()
            .map_or(*truth, |s| s.estimator.state())
    }

    /// One controller period (module docs): the controller reads the estimate, the command
    /// goes through the delay line and the actuators, `substeps` plant steps of `dt_s` move
    /// `state`, the sensors sample on their schedule.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn period(
        &mut self,
        state: &mut State,
        controller: &mut Controller,
        reference: &FlatOutput,
        nominal: &VehicleParams,
        plant: &Plant,
        wind: &Wind,
        t_s: f64,
        period_s: f64,
        substeps: usize,
    ) -> PeriodOutcome {
        let seen = self.seen(state);
        let control = controller.update(&seen, reference, nominal, period_s);
        let sent = self.command_override.unwrap_or(control.command);
        let command = if self.delay.is_empty() {
            sent
        } else {
            self.delay.push_back(sent);
            self.delay.pop_front().unwrap_or(sent)
        };
        let dt = period_s / substeps as f64;
        let (held, saturated, speed_cmd) = match &self.rotors {
            Some(r) => {
                let mix = r.mixer.mix(&command);
                (mix.achieved, mix.saturated, Some(mix.speeds_radps))
            }
            None => {
                let (i, s) = command.saturate(&plant.vehicle);
                (i, s, None)
            }
        };
        let mut input = held;
        let inv_mass = 1.0 / plant.vehicle.mass_kg;
        let steady = wind.is_steady().then_some(wind.constant_n);
        for k in 0..substeps {
            let f_ext = steady.unwrap_or_else(|| wind.force(t_s + k as f64 * dt));
            if let (Some(r), Some(cmd)) = (&mut self.rotors, &speed_cmd) {
                input = r.advance(cmd, dt);
            }
            *state = plant.step(state, &input, &f_ext, dt);
            self.plant_step += 1;
            if let Some(s) = &mut self.sensing {
                if self.plant_step.is_multiple_of(s.imu_every) {
                    // Specific force in the body frame: thrust along +z and the wind.
                    let mut f_body = Vector3::new(0.0, 0.0, input.thrust_n * inv_mass);
                    if f_ext != Vector3::zeros() {
                        f_body += state.q.inverse_transform_vector(&(f_ext * inv_mass));
                    }
                    let m = s.imu.sample(&state.omega_body, &f_body, s.noise.as_mut());
                    s.estimator.propagate(&m, s.imu_every as f64 * dt);
                }
                if self.plant_step.is_multiple_of(s.pose_every) {
                    let m = s.pose.sample(state, s.noise.as_mut());
                    s.estimator.correct(&m, s.pose_every as f64 * dt);
                }
            }
        }
        if let Some(s) = &mut self.sensing {
            s.estimator.filter_derivatives(period_s);
        }
        PeriodOutcome {
            control,
            input,
            saturated,
            estimate: seen,
            rotor_speeds_radps: self.rotors.as_ref().map_or([0.0; 4], |r| r.speeds_radps),
        }
    }

    /// Every state this adds to the rigid body, appended to `out` (quaternions as the
    /// rotation vector from `base`): rotor speeds, the delay line, and the estimator's
    /// attitude, gyro bias, body rate, position, velocity, accelerometer bias and filter.
    pub fn pack(&self, base: &UnitQuaternion<f64>, out: &mut Vec<f64>) {
        if let Some(r) = &self.rotors {
            out.extend_from_slice(&r.speeds_radps);
        }
        for c in &self.delay {
            out.push(c.thrust_n);
            out.extend(c.moment_body_nm.iter());
        }
        if let Some(s) = &self.sensing {
            let e = &s.estimator;
            out.extend((base.inverse() * e.q).scaled_axis().iter());
            for v in [&e.gyro_bias, &e.omega, &e.p, &e.v, &e.accel_bias] {
                out.extend(v.iter());
            }
            if let Some((v, w)) = &e.filtered {
                out.extend(v.iter());
                out.extend(w.iter());
            }
        }
    }

    /// Read back what [`RealVehicle::pack`] wrote from `x`; returns the entries read.
    pub fn unpack(&mut self, base: &UnitQuaternion<f64>, x: &[f64]) -> usize {
        let mut i = 0;
        let take3 = |i: &mut usize| {
            let v = Vector3::new(x[*i], x[*i + 1], x[*i + 2]);
            *i += 3;
            v
        };
        if let Some(r) = &mut self.rotors {
            r.speeds_radps.copy_from_slice(&x[0..4]);
            i = 4;
        }
        for c in self.delay.iter_mut() {
            c.thrust_n = x[i];
            i += 1;
            c.moment_body_nm = take3(&mut i);
        }
        if let Some(s) = &mut self.sensing {
            let e = &mut s.estimator;
            e.q = base * UnitQuaternion::from_scaled_axis(take3(&mut i));
            e.gyro_bias = take3(&mut i);
            e.omega = take3(&mut i);
            e.p = take3(&mut i);
            e.v = take3(&mut i);
            e.accel_bias = take3(&mut i);
            if let Some((v, w)) = &mut e.filtered {
                *v = take3(&mut i);
                *w = take3(&mut i);
            }
        }
        i
    }

    /// Where each packed entry belongs: `true` for the position loop (estimated position,
    /// velocity, accelerometer bias and filtered velocity), `false` for the attitude loop
    /// (rotors, delayed commands, attitude, rate, gyro bias).
    pub fn position_flags(&self) -> Vec<bool> {
        let mut f = Vec::new();
        if self.rotors.is_some() {
            f.extend([false; 4]);
        }
        // A delayed thrust acts on the position loop, a delayed moment on the attitude.
        for _ in &self.delay {
            f.extend([true, false, false, false]);
        }
        if let Some(s) = &self.sensing {
            f.extend([false; 9]);
            f.extend([true; 9]);
            if s.estimator.filtered.is_some() {
                f.extend([true; 3]);
                f.extend([false; 3]);
            }
        }
        f
    }
}

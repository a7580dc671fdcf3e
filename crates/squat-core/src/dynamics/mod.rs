//! Rigid-body quadrotor dynamics.
//!
//! Frames: the world frame is ENU with +z up; gravity acts along −z. The body frame has
//! +z along the collective thrust. `q` rotates body vectors into the world frame, and the
//! angular rate `omega_body` is expressed in the body frame. All units are SI.
//!
//! Equations of motion (what [`RigidBody::derivative`] evaluates):
//! ṗ = v; m v̇ = m g + R(q)·[0, 0, T] + f_ext; q̇ = ½ q ⊗ (0, ω); J ω̇ = M − ω × Jω.
//!
//! Invariant: every step returns a unit quaternion (renormalised each step). The stepping
//! schemes themselves are the generic ones of [`ode`].

pub mod ode;
pub mod rotors;
pub mod vehicles;
mod wind;

pub use ode::{OdeState, euler_step, rk4_step};
pub use rotors::{Mix, Mixer, RotorLayout, RotorParams, Rotors};
pub use wind::Wind;

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Standard gravity used unless a scenario overrides it, m/s².
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// Physical parameters of one vehicle.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleParams {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Inertia about the centre of mass in the body frame, kg·m².
    pub inertia: Matrix3<f64>,
    /// Radius of the sphere used for collision checks, m.
    pub collision_radius_m: f64,
    /// Minimum collective thrust, N.
    pub thrust_min_n: f64,
    /// Maximum collective thrust, N.
    pub thrust_max_n: f64,
    /// Per-axis limit of the body moment, N·m.
    pub moment_max_nm: Vector3<f64>,
    /// Arm length (centre to rotor), m; used for drawing.
    pub arm_length_m: f64,
    /// Gravity magnitude, m/s².
    pub gravity_mps2: f64,
}

impl VehicleParams {
    /// Gravity vector in the world frame, m/s².
    pub fn gravity(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.gravity_mps2)
    }

    /// Seed 000's vehicle: 2 kg, J = diag(0.0125, 0.0125, 0.025) kg·m², thrust in
    /// [0.2 m g, 1.3 m g] N, moment limit (m g / 4)·2·0.2·0.195 N·m per axis, collision
    /// radius 0.5 m, standard gravity (scenarios/forest.toml writes the same numbers out).
    pub fn reference_2kg() -> Self {
        let m = 2.0;
        let g = STANDARD_GRAVITY;
        Self {
            mass_kg: m,
            inertia: Matrix3::from_diagonal(&Vector3::new(0.0125, 0.0125, 0.025)),
            collision_radius_m: 0.5,
            thrust_min_n: 0.2 * m * g,
            thrust_max_n: 1.3 * m * g,
            moment_max_nm: Vector3::repeat(m * g / 4.0 * 2.0 * 0.2 * 0.195),
            arm_length_m: 0.2,
            gravity_mps2: g,
        }
    }

    /// The same vehicle with mass and inertia scaled by `(1 + error)`: the "true" plant of
    /// a model-error run, while the controller keeps the nominal values.
    pub fn with_model_error(&self, error: f64) -> Self {
        let s = 1.0 + error;
        Self {
            mass_kg: self.mass_kg * s,
            inertia: self.inertia * s,
            ..self.clone()
        }
    }
}

/// Full rigid-body state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Position in the world frame, m.
    pub p: Vector3<f64>,
    /// Velocity in the world frame, m/s.
    pub v: Vector3<f64>,
    /// Attitude: rotates body-frame vectors into the world frame.
    pub q: UnitQuaternion<f64>,
    /// Angular rate in the body frame, rad/s.
    pub omega_body: Vector3<f64>,
}

impl State {
    /// At rest, level, at `p`.
    pub fn at_rest(p: Vector3<f64>) -> Self {
        Self {
            p,
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            omega_body: Vector3::zeros(),
        }
    }

    /// Whether every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        // 0·x is NaN exactly when x is ±∞ or NaN, and a sum of zeros and NaNs is NaN
        // exactly when one term is: one branch-free pass instead of thirteen tests.
        let zeros = self.p * 0.0 + self.v * 0.0 + self.omega_body * 0.0;
        let q = &self.q.coords;
        zeros.x + zeros.y + zeros.z + (q.x * 0.0 + q.y * 0.0 + q.z * 0.0 + q.w * 0.0) == 0.0
    }

    /// Body +z axis (thrust direction) in the world frame.
    #[inline]
    pub fn body_z(&self) -> Vector3<f64> {
        rotated_z(&self.q)
    }
}

/// `q * e3`: nalgebra's rotation `v + w·t + u × t` with `t = 2 u × v` (u the vector
/// part), written out for the unit axis so the products with its zero components drop out.
/// Same arithmetic, same results (up to the sign of a zero).
#[inline]
fn rotated_z(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, u) = (q.w, &q.coords);
    let (tx, ty) = (u.y * 2.0, -u.x * 2.0);
    Vector3::new(
        tx * w - u.z * ty,
        ty * w + u.z * tx,
        (u.x * ty - u.y * tx) + 1.0,
    )
}

/// Actuator command: collective thrust along body +z and the body moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Input {
    /// Collective thrust along body +z, N.
    pub thrust_n: f64,
    /// Moment about the body axes, N·m.
    pub moment_body_nm: Vector3<f64>,
}

impl Input {
    /// Clamp to the vehicle's actuator limits. Returns the applied input and whether any
    /// component was clipped. A non-finite command is replaced by the hover-safe fallback of
    /// minimum thrust and zero moment (and counts as saturated).
    #[inline(always)]
    pub fn saturate(&self, vehicle: &VehicleParams) -> (Input, bool) {
        if !self.thrust_n.is_finite() || !self.moment_body_nm.iter().all(|m| m.is_finite()) {
            return (
                Input {
                    thrust_n: vehicle.thrust_min_n,
                    moment_body_nm: Vector3::zeros(),
                },
                true,
            );
        }
        let thrust = self
            .thrust_n
            .clamp(vehicle.thrust_min_n, vehicle.thrust_max_n);
        let mut sat = thrust != self.thrust_n;
        let mut m = self.moment_body_nm;
        for i in 0..3 {
            let lim = vehicle.moment_max_nm[i];
            let c = m[i].clamp(-lim, lim);
            sat |= c != m[i];
            m[i] = c;
        }
        (
            Input {
                thrust_n: thrust,
                moment_body_nm: m,
            },
            sat,
        )
    }
}

/// Numerical stepping scheme of the plant (scenario key `sim.integrator`, written
/// `"euler"` or `"rk4"`). Not to be confused with the planner's formulation 1,
/// `planning::integrator::Integrator` (the chain of integrators).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StepScheme {
    /// Explicit Euler (the seed's scheme), [`euler_step`].
    Euler,
    /// Classical fourth-order Runge–Kutta, [`rk4_step`].
    #[default]
    Rk4,
}

impl StepScheme {
    /// One step of `h` seconds of `ẋ = f(x)` by this scheme.
    #[inline(always)]
    pub fn step<X: OdeState>(self, x: &X, h: f64, f: impl FnMut(&X) -> X::Rate) -> X {
        match self {
            StepScheme::Euler => euler_step(x, h, f),
            StepScheme::Rk4 => rk4_step(x, h, f),
        }
    }
}

/// Time derivative of the state, as plain vectors (the quaternion derivative is 4-D).
#[derive(Clone, Copy, Debug)]
pub struct StateDot {
    /// ṗ, m/s.
    pub p_dot: Vector3<f64>,
    /// v̇, m/s².
    pub v_dot: Vector3<f64>,
    /// q̇ (not unit).
    pub q_dot: Quaternion<f64>,
    /// ω̇ in the body frame, rad/s².
    pub omega_dot: Vector3<f64>,
}

/// The state as the stages of a step see it: [`State`] with the quaternion as four free
/// numbers (slightly off unit inside a step; [`finish`] renormalises it).
#[derive(Clone, Copy, Debug)]
struct Free {
    /// Position, world frame, m.
    p: Vector3<f64>,
    /// Velocity, world frame, m/s.
    v: Vector3<f64>,
    /// Attitude, body to world, not necessarily unit.
    q: Quaternion<f64>,
    /// Angular rate, body frame, rad/s.
    omega_body: Vector3<f64>,
}

impl Free {
    #[inline(always)]
    fn of(state: &State) -> Self {
        Self {
            p: state.p,
            v: state.v,
            q: *state.q.quaternion(),
            omega_body: state.omega_body,
        }
    }
}

/// `x + k·h` field by field; the RK4 sum as `k1 + (k2 + k3)·2 + k4` (one product by two per
/// component instead of two).
impl OdeState for Free {
    type Rate = StateDot;

    #[inline(always)]
    fn advanced(&self, k: &StateDot, h: f64) -> Self {
        Self {
            p: self.p + k.p_dot * h,
            v: self.v + k.v_dot * h,
            q: self.q + k.q_dot * h,
            omega_body: self.omega_body + k.omega_dot * h,
        }
    }

    #[inline(always)]
    fn rk4_sum(k1: &StateDot, k2: &StateDot, k3: &StateDot, k4: &StateDot) -> StateDot {
        StateDot {
            p_dot: k1.p_dot + (k2.p_dot + k3.p_dot) * 2.0 + k4.p_dot,
            v_dot: k1.v_dot + (k2.v_dot + k3.v_dot) * 2.0 + k4.v_dot,
            q_dot: k1.q_dot + (k2.q_dot + k3.q_dot) * 2.0 + k4.q_dot,
            omega_dot: k1.omega_dot + (k2.omega_dot + k3.omega_dot) * 2.0 + k4.omega_dot,
        }
    }
}

/// q̇ = ½ q ⊗ (0, ω): nalgebra's quaternion product written out for a zero scalar part, so
/// its four products with that zero drop out. Same results (up to the sign of a zero).
#[inline(always)]
fn half_q_times_omega(q: &Quaternion<f64>, omega: &Vector3<f64>) -> Quaternion<f64> {
    let (w, i, j, k) = (q.w, q.i, q.j, q.k);
    let (x, y, z) = (omega.x, omega.y, omega.z);
    Quaternion::new(
        (-(i * x) - j * y - k * z) * 0.5,
        (w * x + j * z - k * y) * 0.5,
        (w * y - i * z + k * x) * 0.5,
        (w * z + i * y - j * x) * 0.5,
    )
}

/// What stays constant over one integrator step (the input and the external force are held):
/// the accelerations they cause, computed once instead of at every RK stage.
#[derive(Clone, Copy, Debug)]
struct Held {
    /// g + f_ext / m, world frame, m/s².
    accel_world_mps2: Vector3<f64>,
    /// T / m, m/s².
    thrust_per_mass_mps2: f64,
    /// J⁻¹ M, body frame, rad/s².
    alpha_moment_radps2: Vector3<f64>,
}

/// The equations of motion of one rigid-body quadrotor and its integrators: the one
/// dynamics function that the simulated plant ([`Plant`]) and the planner's prediction
/// model (`planning::quadrotor::QuadModel`) both step.
///
/// ṗ = v; m v̇ = m g + R(q)·[0, 0, T] + f_ext; q̇ = ½ q ⊗ (0, ω); J ω̇ = M − ω × Jω,
/// with the thrust rotated by the normalised quaternion (an RK stage's quaternion is
/// slightly off unit). Every step returns a unit quaternion.
#[derive(Clone, Debug)]
pub struct RigidBody {
    /// 1 / m, 1/kg.
    inv_mass_per_kg: f64,
    /// Gravity magnitude, m/s² (acting along −z).
    gravity_mps2: f64,
    /// Inertia J, body frame, kg·m².
    inertia: Matrix3<f64>,
    /// J⁻¹.
    inertia_inv: Matrix3<f64>,
    /// For a diagonal J (the usual case): J⁻¹'s diagonal and the gyroscopic coefficients
    /// ((J_y − J_z)/J_x, (J_z − J_x)/J_y, (J_x − J_y)/J_z), so that
    /// −J⁻¹(ω × Jω) = gyro ∘ (ω_y ω_z, ω_z ω_x, ω_x ω_y).
    diagonal: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl RigidBody {
    /// The equations of motion of `vehicle`. The inertia must be invertible (scenario
    /// validation ensures it is positive definite); a singular one falls back to the
    /// identity's inverse.
    pub fn new(vehicle: &VehicleParams) -> Self {
        let inertia_inv = vehicle
            .inertia
            .try_inverse()
            .unwrap_or_else(Matrix3::identity);
        Self::with_inverse_inertia(vehicle, inertia_inv)
    }

    fn with_inverse_inertia(vehicle: &VehicleParams, inertia_inv: Matrix3<f64>) -> Self {
        let j = vehicle.inertia;
        let off_diagonal_zero =
            |m: &Matrix3<f64>| (0..3).all(|r| (0..3).all(|c| r == c || m[(r, c)] == 0.0));
        let diagonal = (off_diagonal_zero(&j) && off_diagonal_zero(&inertia_inv)).then(|| {
            let (jx, jy, jz) = (j[(0, 0)], j[(1, 1)], j[(2, 2)]);
            let j_inv = inertia_inv.diagonal();
            let gyro = Vector3::new(
                (jy - jz) * j_inv.x,
                (jz - jx) * j_inv.y,
                (jx - jy) * j_inv.z,
            );
            (j_inv, gyro)
        });
        Self {
            inv_mass_per_kg: 1.0 / vehicle.mass_kg,
            gravity_mps2: vehicle.gravity_mps2,
            inertia: j,
            inertia_inv,
            diagonal,
        }
    }

    /// Inertia J, body frame, kg·m².
    pub fn inertia(&self) -> &Matrix3<f64> {
        &self.inertia
    }

    /// Inverse inertia J⁻¹, 1/(kg·m²).
    pub fn inertia_inv(&self) -> &Matrix3<f64> {
        &self.inertia_inv
    }

    /// Body angular acceleration `J⁻¹ (M − ω × Jω)`, rad/s².
    pub fn angular_acceleration(
        &self,
        omega: &Vector3<f64>,
        moment_body_nm: &Vector3<f64>,
    ) -> Vector3<f64> {
        let alpha_m = self.inertia_inv * moment_body_nm;
        match &self.diagonal {
            Some((_, gyro)) => angular_diagonal(gyro, &alpha_m, omega),
            None => angular_full(&self.inertia, &self.inertia_inv, &alpha_m, omega),
        }
    }

    /// The equations of motion at `(v, q, ω)` (the position does not enter), `q` possibly
    /// off unit; `f_ext_world_n` is an external world-frame force.
    pub fn derivative(
        &self,
        v: &Vector3<f64>,
        q: &Quaternion<f64>,
        omega: &Vector3<f64>,
        input: &Input,
        f_ext_world_n: &Vector3<f64>,
    ) -> StateDot {
        let held = self.hold(input, f_ext_world_n);
        match &self.diagonal {
            Some((_, gyro)) => stage(&held, v, q, omega, |a, w| angular_diagonal(gyro, a, w)),
            None => stage(&held, v, q, omega, |a, w| {
                angular_full(&self.inertia, &self.inertia_inv, a, w)
            }),
        }
    }

    #[inline(always)]
    fn hold(&self, input: &Input, f_ext_world_n: &Vector3<f64>) -> Held {
        let mut accel = f_ext_world_n * self.inv_mass_per_kg;
        accel.z -= self.gravity_mps2;
        Held {
            accel_world_mps2: accel,
            thrust_per_mass_mps2: input.thrust_n * self.inv_mass_per_kg,
            alpha_moment_radps2: match &self.diagonal {
                Some((j_inv, _)) => j_inv.component_mul(&input.moment_body_nm),
                None => self.inertia_inv * input.moment_body_nm,
            },
        }
    }

    /// Advance `state` by `dt_s` seconds with `input` and the world-frame force
    /// `f_ext_world_n` (N) held, by `scheme`. Returns the new state with a unit quaternion.
    #[inline(always)]
    pub fn step(
        &self,
        scheme: StepScheme,
        state: &State,
        input: &Input,
        f_ext_world_n: &Vector3<f64>,
        dt_s: f64,
    ) -> State {
        let held = self.hold(input, f_ext_world_n);
        let x = Free::of(state);
        finish(match &self.diagonal {
            Some((_, gyro)) => scheme.step(&x, dt_s, |x| {
                stage(&held, &x.v, &x.q, &x.omega_body, |a, w| {
                    angular_diagonal(gyro, a, w)
                })
            }),
            None => scheme.step(&x, dt_s, |x| {
                stage(&held, &x.v, &x.q, &x.omega_body, |a, w| {
                    angular_full(&self.inertia, &self.inertia_inv, a, w)
                })
            }),
        })
    }

    /// One classical RK4 step of `dt_s` ([`RigidBody::step`] with [`StepScheme::Rk4`]).
    pub fn rk4_step(
        &self,
        state: &State,
        input: &Input,
        f_ext_world_n: &Vector3<f64>,
        dt_s: f64,
    ) -> State {
        self.step(StepScheme::Rk4, state, input, f_ext_world_n, dt_s)
    }
}

/// ω̇ = J⁻¹M − J⁻¹(ω × Jω) for a diagonal J: `gyro ∘ (ω_y ω_z, ω_z ω_x, ω_x ω_y)`.
#[inline(always)]
fn angular_diagonal(gyro: &Vector3<f64>, alpha_m: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        alpha_m.x + gyro.x * (w.y * w.z),
        alpha_m.y + gyro.y * (w.z * w.x),
        alpha_m.z + gyro.z * (w.x * w.y),
    )
}

/// ω̇ = J⁻¹M − J⁻¹(ω × Jω) for a general J.
#[inline(always)]
fn angular_full(
    j: &Matrix3<f64>,
    j_inv: &Matrix3<f64>,
    alpha_m: &Vector3<f64>,
    w: &Vector3<f64>,
) -> Vector3<f64> {
    alpha_m - j_inv * w.cross(&(j * w))
}

/// The state derivative at one stage of a step (the position does not enter), with the
/// held accelerations.
#[inline(always)]
fn stage(
    held: &Held,
    v: &Vector3<f64>,
    q: &Quaternion<f64>,
    omega: &Vector3<f64>,
    angular: impl Fn(&Vector3<f64>, &Vector3<f64>) -> Vector3<f64>,
) -> StateDot {
    // Thrust acts along body +z: the third column of R(q/‖q‖), written out so the
    // (slightly non-unit) stage quaternion is normalised by one division.
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let n2 = w * w + x * x + y * y + z * z;
    let s = held.thrust_per_mass_mps2 / n2;
    let a = &held.accel_world_mps2;
    let v_dot = Vector3::new(
        a.x + (2.0 * (x * z + w * y)) * s,
        a.y + (2.0 * (y * z - w * x)) * s,
        a.z + (w * w - x * x - y * y + z * z) * s,
    );
    StateDot {
        p_dot: *v,
        v_dot,
        q_dot: half_q_times_omega(q, omega),
        omega_dot: angular(&held.alpha_moment_radps2, omega),
    }
}

/// The stepped state, its quaternion renormalised (one square root, one division).
#[inline(always)]
fn finish(x: Free) -> State {
    let inv_norm = 1.0 / x.q.norm_squared().sqrt();
    State {
        p: x.p,
        v: x.v,
        q: UnitQuaternion::new_unchecked(x.q * inv_norm),
        omega_body: x.omega_body,
    }
}

/// The simulated vehicle: its true parameters and their equations of motion.
#[derive(Clone, Debug)]
pub struct Plant {
    /// True (possibly perturbed) parameters.
    pub vehicle: VehicleParams,
    body: RigidBody,
    /// Stepping scheme.
    pub integrator: StepScheme,
}

impl Plant {
    /// Build a plant. The inertia must be invertible (scenario validation ensures it is
    /// positive definite); a singular one falls back to the identity's inverse.
    pub fn new(vehicle: VehicleParams, integrator: StepScheme) -> Self {
        let body = RigidBody::new(&vehicle);
        Self {
            vehicle,
            body,
            integrator,
        }
    }

    /// The equations of motion the plant steps.
    pub fn body(&self) -> &RigidBody {
        &self.body
    }

    /// Advance `state` by `dt_s` with the (already saturated) `input` held constant and an
    /// external world-frame force. Returns the new state with a unit quaternion.
    #[inline(always)]
    pub fn step(
        &self,
        state: &State,
        input: &Input,
        f_ext_world_n: &Vector3<f64>,
        dt_s: f64,
    ) -> State {
        self.body
            .step(self.integrator, state, input, f_ext_world_n, dt_s)
    }
}

#[cfg(test)]
mod tests;

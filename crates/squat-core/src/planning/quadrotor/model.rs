//! The prediction model of formulation 2: the rigid-body quadrotor, integrated by RK4, with
//! analytic Jacobians of the integrator step in error-state (tangent-space) coordinates.
//!
//! State `x = (p, v, q, ω)` exactly as [`State`] (world-frame p, v; q rotating body vectors
//! into the world frame; body-frame ω). Input `u = (f_B, M_B)` packed as a 4-vector
//! `(thrust N, M_x, M_y, M_z N·m)`. The tangent vector `δx ∈ R¹²` is `(δp, δv, δθ, δω)` with
//! `x ⊞ δx = (p + δp, v + δv, q ⊗ exp(δθ/2), ω + δω)` (δθ in the body frame), and
//! `y ⊟ x` its inverse. One step is [`RigidBody::rk4_step`] with no wind: the very function
//! the simulated plant ([`Plant::step`](crate::dynamics::Plant::step)) steps, on the
//! nominal vehicle.
//!
//! The Jacobians are forward-mode derivatives of the RK4 stages: the 13 × 16 sensitivity of
//! the raw state `(p, v, q₄, ω)` is pushed through the four stages with the analytic
//! Jacobian of the equations of motion (the stage values from [`RigidBody::derivative`]),
//! by the same generic scheme ([`rk4_step`]) the rigid body steps with, then mapped to the
//! tangent space at the renormalised end quaternion. No finite differences are involved.

use nalgebra::{Matrix3, Quaternion, SMatrix, SVector, UnitQuaternion, Vector3};

use crate::dynamics::{Input, RigidBody, State, VehicleParams, rk4_step};

/// Tangent-space state dimension.
pub const NX: usize = 12;
/// Input dimension (thrust and three moments).
pub const NU: usize = 4;

/// Raw state dimension (p, v, q as four numbers, ω).
const NR: usize = 13;

/// Tangent-space Jacobian with respect to the state, 12 × 12.
pub type StateJacobian = SMatrix<f64, NX, NX>;
/// Tangent-space Jacobian with respect to the input, 12 × 4.
pub type InputJacobian = SMatrix<f64, NX, NU>;
/// A tangent-space state increment.
pub type Tangent = SVector<f64, NX>;
/// A packed input `(f_B, M_x, M_y, M_z)`.
pub type InputVector = SVector<f64, NU>;

type Raw = SVector<f64, NR>;
type Sens = SMatrix<f64, NR, 16>;

/// Skew-symmetric cross-product matrix: `skew(a) b = a × b`.
fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Pack an [`Input`].
pub fn pack_input(u: &Input) -> InputVector {
    InputVector::new(
        u.thrust_n,
        u.moment_body_nm.x,
        u.moment_body_nm.y,
        u.moment_body_nm.z,
    )
}

/// Unpack into an [`Input`].
pub fn unpack_input(u: &InputVector) -> Input {
    Input {
        thrust_n: u[0],
        moment_body_nm: Vector3::new(u[1], u[2], u[3]),
    }
}

/// `x ⊞ δx`: p, v, ω add; `q ← q ⊗ exp(δθ/2)`.
pub fn boxplus(x: &State, d: &Tangent) -> State {
    State {
        p: x.p + d.fixed_rows::<3>(0),
        v: x.v + d.fixed_rows::<3>(3),
        q: x.q * UnitQuaternion::from_scaled_axis(d.fixed_rows::<3>(6).into_owned()),
        omega_body: x.omega_body + d.fixed_rows::<3>(9),
    }
}

/// `y ⊟ x`, the tangent vector at `x` that reaches `y` (δθ = log(q_x⁻¹ ⊗ q_y)).
pub fn boxminus(y: &State, x: &State) -> Tangent {
    let mut d = Tangent::zeros();
    d.fixed_rows_mut::<3>(0).copy_from(&(y.p - x.p));
    d.fixed_rows_mut::<3>(3).copy_from(&(y.v - x.v));
    d.fixed_rows_mut::<3>(6)
        .copy_from(&(x.q.inverse() * y.q).scaled_axis());
    d.fixed_rows_mut::<3>(9)
        .copy_from(&(y.omega_body - x.omega_body));
    d
}

fn to_raw(x: &State) -> Raw {
    let q = x.q.quaternion();
    let mut r = Raw::zeros();
    r.fixed_rows_mut::<3>(0).copy_from(&x.p);
    r.fixed_rows_mut::<3>(3).copy_from(&x.v);
    r[6] = q.w;
    r[7] = q.i;
    r[8] = q.j;
    r[9] = q.k;
    r.fixed_rows_mut::<3>(10).copy_from(&x.omega_body);
    r
}

/// The prediction model: nominal vehicle parameters and their equations of motion.
#[derive(Clone, Debug)]
pub struct QuadModel {
    /// Nominal vehicle (mass, inertia, gravity, actuator limits).
    pub vehicle: VehicleParams,
    body: RigidBody,
}

impl QuadModel {
    /// Model of `vehicle`; a singular inertia falls back to the identity's inverse (scenario
    /// validation rules it out).
    pub fn new(vehicle: VehicleParams) -> Self {
        let body = RigidBody::new(&vehicle);
        Self { vehicle, body }
    }

    /// Lower input limits `(f_min, −M_max)`.
    pub fn input_lower(&self) -> InputVector {
        let m = &self.vehicle.moment_max_nm;
        InputVector::new(self.vehicle.thrust_min_n, -m.x, -m.y, -m.z)
    }

    /// Upper input limits `(f_max, M_max)`.
    pub fn input_upper(&self) -> InputVector {
        let m = &self.vehicle.moment_max_nm;
        InputVector::new(self.vehicle.thrust_max_n, m.x, m.y, m.z)
    }

    /// The hover input: thrust `m g`, zero moment.
    pub fn hover_input(&self) -> Input {
        Input {
            thrust_n: self.vehicle.mass_kg * self.vehicle.gravity_mps2,
            moment_body_nm: Vector3::zeros(),
        }
    }

    /// Body angular acceleration `J⁻¹ (M − ω × Jω)`, rad/s².
    pub fn angular_acceleration(&self, omega: &Vector3<f64>, u: &Input) -> Vector3<f64> {
        self.body.angular_acceleration(omega, &u.moment_body_nm)
    }

    /// Time derivative of the raw state (q may be off unit inside an RK stage): the shared
    /// [`RigidBody::derivative`], packed.
    fn deriv(&self, x: &Raw, u: &InputVector) -> Raw {
        let v = Vector3::new(x[3], x[4], x[5]);
        let q = Quaternion::new(x[6], x[7], x[8], x[9]);
        let om = Vector3::new(x[10], x[11], x[12]);
        let d = self
            .body
            .derivative(&v, &q, &om, &unpack_input(u), &Vector3::zeros());
        let mut r = Raw::zeros();
        r.fixed_rows_mut::<3>(0).copy_from(&d.p_dot);
        r.fixed_rows_mut::<3>(3).copy_from(&d.v_dot);
        r[6] = d.q_dot.w;
        r[7] = d.q_dot.i;
        r[8] = d.q_dot.j;
        r[9] = d.q_dot.k;
        r.fixed_rows_mut::<3>(10).copy_from(&d.omega_dot);
        r
    }

    /// Derivative and its analytic Jacobians with respect to the raw state and the input.
    fn deriv_jac(
        &self,
        x: &Raw,
        u: &InputVector,
    ) -> (Raw, SMatrix<f64, NR, NR>, SMatrix<f64, NR, NU>) {
        let d = self.deriv(x, u);
        let (w, a, b, c) = (x[6], x[7], x[8], x[9]);
        let n2 = w * w + a * a + b * b + c * c;
        let r = Vector3::new(
            2.0 * (a * c + w * b),
            2.0 * (b * c - w * a),
            w * w - a * a - b * b + c * c,
        );
        // ∂r/∂(w, a, b, c).
        let dr = SMatrix::<f64, 3, 4>::new(
            2.0 * b,
            2.0 * c,
            2.0 * w,
            2.0 * a, //
            -2.0 * a,
            -2.0 * w,
            2.0 * c,
            2.0 * b, //
            2.0 * w,
            -2.0 * a,
            -2.0 * b,
            2.0 * c,
        );
        let qvec = nalgebra::Vector4::new(w, a, b, c);
        // z_b = r / n², ∂z_b/∂q = dr/n² − r (2q)ᵀ / n⁴.
        let dzb = dr / n2 - r * (qvec.transpose() * (2.0 / (n2 * n2)));
        let m = &self.vehicle;
        let om = Vector3::new(x[10], x[11], x[12]);
        let qv = Vector3::new(a, b, c);
        let mut fx = SMatrix::<f64, NR, NR>::zeros();
        fx.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        fx.fixed_view_mut::<3, 4>(3, 6)
            .copy_from(&(dzb * (u[0] / m.mass_kg)));
        // q̇ = ½ q ⊗ (0, ω): ∂/∂q = ½ [[0, −ωᵀ], [ω, −[ω]×]], ∂/∂ω = ½ [[−q_vᵀ], [w I + [q_v]×]].
        fx[(6, 7)] = -0.5 * om.x;
        fx[(6, 8)] = -0.5 * om.y;
        fx[(6, 9)] = -0.5 * om.z;
        fx.fixed_view_mut::<3, 1>(7, 6).copy_from(&(om * 0.5));
        fx.fixed_view_mut::<3, 3>(7, 7)
            .copy_from(&(skew(&om) * -0.5));
        fx[(6, 10)] = -0.5 * a;
        fx[(6, 11)] = -0.5 * b;
        fx[(6, 12)] = -0.5 * c;
        fx.fixed_view_mut::<3, 3>(7, 10)
            .copy_from(&((Matrix3::identity() * w + skew(&qv)) * 0.5));
        // ω̇ = J⁻¹ (M − ω × Jω): ∂/∂ω = J⁻¹ (−[ω]× J + [Jω]×).
        let (j, j_inv) = (self.body.inertia(), self.body.inertia_inv());
        let jw = j * om;
        fx.fixed_view_mut::<3, 3>(10, 10)
            .copy_from(&(j_inv * (skew(&jw) - skew(&om) * j)));
        let mut fu = SMatrix::<f64, NR, NU>::zeros();
        fu.fixed_view_mut::<3, 1>(3, 0)
            .copy_from(&(r / (n2 * m.mass_kg)));
        fu.fixed_view_mut::<3, 3>(10, 1).copy_from(j_inv);
        (d, fx, fu)
    }

    /// One RK4 step of `h_s` seconds with `u` held, renormalising q: the plant's
    /// [`RigidBody::rk4_step`] without wind.
    #[inline]
    pub fn step(&self, x: &State, u: &Input, h_s: f64) -> State {
        self.body.rk4_step(x, u, &Vector3::zeros(), h_s)
    }

    /// One RK4 step and its tangent-space Jacobians `A = ∂(x⁺ ⊟ x̄⁺)/∂δx`,
    /// `B = ∂(x⁺ ⊟ x̄⁺)/∂δu`, evaluated analytically (forward mode through the stages).
    pub fn step_jacobian(
        &self,
        x: &State,
        u: &Input,
        h_s: f64,
    ) -> (State, StateJacobian, InputJacobian) {
        let uv = pack_input(u);
        let x0 = to_raw(x);
        // Sensitivity of the raw state to (δx, δu): columns 0..12 tangent, 12..16 input.
        let mut s0 = Sens::zeros();
        for i in 0..6 {
            s0[(i, i)] = 1.0;
        }
        for i in 0..3 {
            s0[(10 + i, 9 + i)] = 1.0;
        }
        let q = x.q.quaternion();
        let qv = q.imag();
        // ∂(q ⊗ exp(δθ/2))/∂δθ at 0 = ½ [−q_vᵀ; w I + [q_v]×].
        s0[(6, 6)] = -0.5 * qv.x;
        s0[(6, 7)] = -0.5 * qv.y;
        s0[(6, 8)] = -0.5 * qv.z;
        s0.fixed_view_mut::<3, 3>(7, 6)
            .copy_from(&((Matrix3::identity() * q.w + skew(&qv)) * 0.5));
        let stage = |xs: &Raw, ss: &Sens| -> (Raw, Sens) {
            let (d, fx, fu) = self.deriv_jac(xs, &uv);
            let mut ds = fx * ss;
            let mut cols = ds.fixed_view_mut::<NR, NU>(0, NX);
            cols += fu;
            (d, ds)
        };
        // The raw state and its sensitivity stepped together by the one RK4 scheme (stages
        // `x + k·(h/2)`, sum `k1 + k2·2 + k3·2 + k4` scaled by `h/6`, entry by entry).
        let (xe, se) = rk4_step(&(x0, s0), h_s, |(xs, ss)| stage(xs, ss));
        // The state itself is the shared step's (the stages above only carry the
        // sensitivities along).
        let next = self.step(x, u, h_s);
        // Tangent projection at the renormalised end quaternion ȳ = q_e/|q_e|:
        // δθ = (2/|q_e|) Im(ȳ* ⊗ dq) = (2/|q_e|) [−ȳ_v | ȳ_w I − [ȳ_v]×] dq.
        let qn = (xe[6] * xe[6] + xe[7] * xe[7] + xe[8] * xe[8] + xe[9] * xe[9]).sqrt();
        let y = next.q.quaternion();
        let yv = y.imag();
        let mut pq = SMatrix::<f64, 3, 4>::zeros();
        pq.fixed_view_mut::<3, 1>(0, 0).copy_from(&(-yv));
        pq.fixed_view_mut::<3, 3>(0, 1)
            .copy_from(&(Matrix3::identity() * y.w - skew(&yv)));
        pq *= 2.0 / qn;
        let mut jac = SMatrix::<f64, NX, 16>::zeros();
        jac.fixed_view_mut::<6, 16>(0, 0)
            .copy_from(&se.fixed_view::<6, 16>(0, 0));
        jac.fixed_view_mut::<3, 16>(6, 0)
            .copy_from(&(pq * se.fixed_view::<4, 16>(6, 0)));
        jac.fixed_view_mut::<3, 16>(9, 0)
            .copy_from(&se.fixed_view::<3, 16>(10, 0));
        (
            next,
            jac.fixed_view::<NX, NX>(0, 0).into_owned(),
            jac.fixed_view::<NX, NU>(0, NX).into_owned(),
        )
    }

    /// `substeps` RK4 steps covering `dt_s`; returns every intermediate state (the last is
    /// the state after `dt_s`).
    pub fn interval(&self, x: &State, u: &Input, dt_s: f64, substeps: usize) -> Vec<State> {
        let h = dt_s / substeps as f64;
        let mut out = Vec::with_capacity(substeps);
        let mut s = *x;
        for _ in 0..substeps {
            s = self.step(&s, u, h);
            out.push(s);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Plant, StepScheme};

    pub(crate) fn reference_vehicle() -> VehicleParams {
        VehicleParams::reference_2kg()
    }

    fn generic_state() -> State {
        State {
            p: Vector3::new(1.0, -2.0, 3.0),
            v: Vector3::new(0.4, 1.1, -0.3),
            q: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            omega_body: Vector3::new(0.7, -1.3, 0.4),
        }
    }

    #[test]
    fn prediction_steps_the_plants_dynamics_function() {
        // One function: the prediction of the nominal vehicle is the plant's RK4 step bit for
        // bit, over many steps (the textbook check of that function is in `dynamics`).
        let v = reference_vehicle();
        let model = QuadModel::new(v.clone());
        let plant = Plant::new(v, StepScheme::Rk4);
        let u = Input {
            thrust_n: 23.0,
            moment_body_nm: Vector3::new(0.1, -0.2, 0.05),
        };
        let (mut a, mut b) = (generic_state(), generic_state());
        for _ in 0..200 {
            a = model.step(&a, &u, 0.005);
            b = plant.step(&b, &u, &Vector3::zeros(), 0.005);
        }
        assert_eq!(a, b);
        // The stepped motion is the commanded one: 200 steps spun the body up by about
        // J⁻¹M·t (the gyroscopic term is small), away from where it started.
        assert!((a.omega_body - generic_state().omega_body).norm() > 10.0);
    }

    #[test]
    fn boxplus_and_boxminus_are_inverse() {
        let x = generic_state();
        let d = Tangent::from_fn(|i, _| 0.1 * (i as f64 + 1.0).sin());
        let y = boxplus(&x, &d);
        assert!((boxminus(&y, &x) - d).norm() < 1e-12);
    }

    #[test]
    fn step_jacobian_matches_central_differences() {
        let model = QuadModel::new(reference_vehicle());
        let x = generic_state();
        let u = Input {
            thrust_n: 21.0,
            moment_body_nm: Vector3::new(0.2, -0.1, 0.03),
        };
        let h = 0.1;
        let (next, a, b) = model.step_jacobian(&x, &u, h);
        assert!(boxminus(&next, &model.step(&x, &u, h)).norm() < 1e-14);
        let eps = 1e-6;
        for i in 0..NX {
            let mut d = Tangent::zeros();
            d[i] = eps;
            let fp = model.step(&boxplus(&x, &d), &u, h);
            let fm = model.step(&boxplus(&x, &(-d)), &u, h);
            let col = (boxminus(&fp, &next) - boxminus(&fm, &next)) / (2.0 * eps);
            let err = (col - a.column(i)).norm();
            assert!(
                err < 1e-7 * (1.0 + col.norm()),
                "A column {i}: {err}\n{col}\n{}",
                a.column(i)
            );
        }
        for i in 0..NU {
            let mut up = pack_input(&u);
            let mut um = up;
            up[i] += eps;
            um[i] -= eps;
            let fp = model.step(&x, &unpack_input(&up), h);
            let fm = model.step(&x, &unpack_input(&um), h);
            let col = (boxminus(&fp, &next) - boxminus(&fm, &next)) / (2.0 * eps);
            let err = (col - b.column(i)).norm();
            assert!(err < 1e-7 * (1.0 + col.norm()), "B column {i}: {err}");
        }
    }
}

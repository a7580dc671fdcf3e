//! The continuous-time linearisation: the real closed loop (controller, actuator limits,
//! plant) in tracking-error coordinates about a reference, and its central-difference
//! Jacobian.

use nalgebra::{DMatrix, DVector, Quaternion, UnitQuaternion, Vector3};

use super::FD_STEP;
use crate::control::{Controller, desired_attitude, flatness};
use crate::dynamics::{RigidBody, State, VehicleParams};
use crate::trajectory::FlatOutput;

/// Everything about the reference the error coordinates need.
struct Operating {
    reference: FlatOutput,
    q_r: UnitQuaternion<f64>,
    omega_r: Vector3<f64>,
    alpha_r: Vector3<f64>,
}

impl Operating {
    fn new(reference: &FlatOutput, vehicle: &VehicleParams) -> Self {
        let f = reference.a - vehicle.gravity();
        let ff = flatness::body_rates(reference, vehicle.gravity_mps2);
        Self {
            reference: *reference,
            q_r: desired_attitude(&f, reference.yaw),
            omega_r: ff.omega,
            alpha_r: ff.alpha,
        }
    }
}

/// The desired attitude of a reference (shortest arc e3 → a_r + g e3, then its yaw).
pub(super) fn reference_attitude(
    reference: &FlatOutput,
    vehicle: &VehicleParams,
) -> UnitQuaternion<f64> {
    Operating::new(reference, vehicle).q_r
}

/// The flatness body rate and acceleration of a reference, rad/s and rad/s².
pub(super) fn reference_rates(
    reference: &FlatOutput,
    vehicle: &VehicleParams,
) -> (Vector3<f64>, Vector3<f64>) {
    let op = Operating::new(reference, vehicle);
    (op.omega_r, op.alpha_r)
}

/// Number of states of the linearised loop of `controller`: 12, or 15 with the integral.
pub fn state_count(controller: &Controller) -> usize {
    if has_integral(controller) { 15 } else { 12 }
}

fn has_integral(c: &Controller) -> bool {
    c.gains.ki > 0.0 && c.integral_limit.abs() >= 1e-3
}

fn v3(x: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(x[i], x[i + 1], x[i + 2])
}

/// ė of the real closed loop at error `x` (layout in the module docs).
fn error_rate(
    ctl: &mut Controller,
    vehicle: &VehicleParams,
    body: &RigidBody,
    op: &Operating,
    x: &[f64],
) -> DVector<f64> {
    let r = &op.reference;
    let (e_p, e_v, c, e_w) = (v3(x, 0), v3(x, 3), v3(x, 6), v3(x, 9));
    let half = c * 0.5;
    let dq = Quaternion::from_parts((1.0 - half.norm_squared()).max(0.0).sqrt(), half);
    let q = op.q_r.quaternion() * dq;
    let state = State {
        p: r.p + e_p,
        v: r.v + e_v,
        q: UnitQuaternion::new_unchecked(q),
        omega_body: op.omega_r + e_w,
    };
    if x.len() > 12 {
        ctl.set_integral(v3(x, 12));
    } else {
        ctl.reset();
    }
    let out = ctl.update(&state, r, vehicle, 0.0);
    let (input, _) = out.command.saturate(vehicle);
    let d = body.derivative(&state.v, &q, &state.omega_body, &input, &Vector3::zeros());
    let w_r = Quaternion::from_parts(0.0, op.omega_r);
    let w = Quaternion::from_parts(0.0, state.omega_body);
    let c_dot = (dq * w - w_r * dq).imag();
    let mut out = DVector::zeros(x.len());
    let rows = [
        state.v - r.v,
        d.v_dot - r.a,
        c_dot,
        d.omega_dot - op.alpha_r,
    ];
    for (k, row) in rows.iter().enumerate() {
        out.fixed_rows_mut::<3>(3 * k).copy_from(row);
    }
    if x.len() > 12 {
        out.fixed_rows_mut::<3>(12).copy_from(&e_p);
    }
    out
}

/// The Jacobian ∂ė/∂e at e = 0 of the real closed loop about `reference`, by central
/// differences of the controller and plant code. `controller`'s integral state is not
/// changed.
pub fn jacobian(
    controller: &Controller,
    vehicle: &VehicleParams,
    reference: &FlatOutput,
) -> DMatrix<f64> {
    let op = Operating::new(reference, vehicle);
    let mut ctl = controller.clone();
    let body = RigidBody::new(vehicle);
    let n = state_count(controller);
    let mut a = DMatrix::zeros(n, n);
    let mut x = vec![0.0; n];
    for j in 0..n {
        x[j] = FD_STEP;
        let plus = error_rate(&mut ctl, vehicle, &body, &op, &x);
        x[j] = -FD_STEP;
        let minus = error_rate(&mut ctl, vehicle, &body, &op, &x);
        x[j] = 0.0;
        a.set_column(j, &((plus - minus) / (2.0 * FD_STEP)));
    }
    a
}

/// Indices of the position states (p, v, ∫e_p) and of the attitude states (c, ω).
pub(super) fn state_split(n: usize) -> (Vec<usize>, Vec<usize>) {
    let mut pos: Vec<usize> = (0..6).collect();
    pos.extend(12..n);
    (pos, (6..12).collect())
}

pub(super) fn submatrix(a: &DMatrix<f64>, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| a[(rows[i], cols[j])])
}

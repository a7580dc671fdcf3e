//! Parameter sets of real vehicles, each number with its published source.
//!
//! - [`reference_2kg`]: the seeds' 2 kg vehicle (seed 000's reference code, as
//!   `VehicleParams::reference_2kg`), ideal actuators (no rotors given by the seeds).
//! - [`warehouse_250g`]: the 250 g warehouse vehicle (seed 001's mass; the inertia of a
//!   250 g frame, as `scenarios/warehouse.toml` explains), ideal actuators.
//! - [`crazyflie_2`]: a Crazyflie 2.x with its rotors, from RotorPy's parameter file
//!   (`rotorpy/vehicles/crazyflie_params.py`, commit 2499cab), whose rotor coefficients come
//!   from Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter" (BSc
//!   thesis, ETH Zürich, 2015). `scenarios/crazyflie.toml` writes the same numbers out (a
//!   test keeps them equal).

use nalgebra::{Matrix3, Vector3};

use super::{RotorLayout, RotorParams, STANDARD_GRAVITY, VehicleParams};

/// A vehicle: rigid-body parameters and, where known, its rotors.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleSet {
    /// Name as scenarios and the README call it.
    pub name: &'static str,
    /// Mass, inertia, limits.
    pub params: VehicleParams,
    /// Its rotors (`None`: ideal thrust and moment).
    pub rotors: Option<RotorParams>,
}

/// The seeds' 2 kg vehicle.
pub fn reference_2kg() -> VehicleSet {
    VehicleSet {
        name: "reference_2kg",
        params: VehicleParams::reference_2kg(),
        rotors: None,
    }
}

/// The 250 g warehouse vehicle (`scenarios/warehouse.toml`'s `[vehicle]`).
fn warehouse_250g() -> VehicleSet {
    VehicleSet {
        name: "warehouse_250g",
        params: VehicleParams {
            mass_kg: 0.25,
            inertia: Matrix3::from_diagonal(&Vector3::new(2.5e-4, 2.5e-4, 4.5e-4)),
            collision_radius_m: 0.15,
            thrust_min_n: 0.0,
            thrust_max_n: 6.0,
            moment_max_nm: Vector3::new(0.15, 0.15, 0.03),
            arm_length_m: 0.1,
            gravity_mps2: STANDARD_GRAVITY,
        },
        rotors: None,
    }
}

/// Crazyflie 2.x rotors: RotorPy's `crazyflie_params.py` (commit 2499cab): arm 0.043 m,
/// k_η = 2.3e-8 N/(rad/s)² and k_m = 7.8e-10 N·m/(rad/s)² (Förster 2015), motor response
/// time τ_m = 0.072 s, rotor speeds 0–2500 rad/s, rotors at ±45° (X), directions
/// (+1, −1, +1, −1).
pub fn crazyflie_2_rotors() -> RotorParams {
    RotorParams {
        layout: RotorLayout::X,
        arm_length_m: 0.043,
        thrust_coefficient: 2.3e-8,
        torque_coefficient: 7.8e-10,
        speed_min_radps: 0.0,
        speed_max_radps: 2500.0,
        motor_time_constant_s: 0.072,
    }
}

/// A Crazyflie 2.x: mass 0.03 kg and inertia diag(1.43e-5, 1.43e-5, 2.89e-5) kg·m²
/// (RotorPy's `crazyflie_params.py`, commit 2499cab), collision sphere 0.08 m over its
/// 92 mm motor-to-motor frame and 45 mm propellers (Bitcraze's Crazyflie 2.1 datasheet);
/// the thrust and moment limits follow from [`crazyflie_2_rotors`].
pub fn crazyflie_2() -> VehicleSet {
    let rotors = crazyflie_2_rotors();
    let (thrust_min_n, thrust_max_n) = rotors.thrust_range_n();
    VehicleSet {
        name: "crazyflie_2",
        params: VehicleParams {
            mass_kg: 0.03,
            inertia: Matrix3::from_diagonal(&Vector3::new(1.43e-5, 1.43e-5, 2.89e-5)),
            collision_radius_m: 0.08,
            thrust_min_n,
            thrust_max_n,
            moment_max_nm: rotors.moment_range_nm(),
            arm_length_m: rotors.arm_length_m,
            gravity_mps2: STANDARD_GRAVITY,
        },
        rotors: Some(rotors),
    }
}

/// Every parameter set.
pub fn all() -> [VehicleSet; 3] {
    [reference_2kg(), warehouse_250g(), crazyflie_2()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_set_can_hover() {
        for v in all() {
            let w = v.params.mass_kg * v.params.gravity_mps2;
            assert!(
                v.params.thrust_max_n > w && v.params.thrust_min_n < w,
                "{}",
                v.name
            );
            if let Some(r) = v.rotors {
                let hover = r.hover_speed_radps(w);
                assert!(hover < r.speed_max_radps, "{}", v.name);
            }
        }
    }

    #[test]
    fn crazyflie_hovers_at_about_seventy_percent_of_its_top_speed() {
        // √(m g / 4 k_f) = √(0.03 · 9.80665 / 9.2e-8) ≈ 1788 rad/s of 2500 (thrust-to-weight
        // about 1.95, as the Crazyflie's 2:1 is usually quoted).
        let v = crazyflie_2();
        let r = v.rotors.unwrap();
        let w = r.hover_speed_radps(v.params.mass_kg * v.params.gravity_mps2);
        assert!((w - 1788.2).abs() < 1.0, "{w}");
    }
}

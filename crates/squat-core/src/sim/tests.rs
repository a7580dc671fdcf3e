//! The simulation's compiled step variants.

use super::Simulation;
use crate::scenario::Scenario;
/// The AVX2 copy of the step (what `step` runs on such CPUs) and the portable copy fly
/// the same flight bit for bit.
#[test]
fn both_compiled_steps_fly_the_same_flight() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    for (name, sets) in [
        ("warehouse.toml", vec![]),
        (
            "warehouse.toml",
            vec![
                "sim.model_error=0.05".to_string(),
                "sim.wind=[0.1,0,0]".to_string(),
                "sim.gust=[0.05,0.05,0]".to_string(),
            ],
        ),
        ("aggressive.toml", vec!["controller.kind=pd".to_string()]),
        // The real vehicle: rotors, sensors, estimator, latency.
        ("crazyflie.toml", vec![]),
    ] {
        let sc = Scenario::load(&dir.join(name), &sets).expect("scenario");
        let mut a = Simulation::new(&sc).expect("sim");
        let mut b = Simulation::new(&sc).expect("sim");
        a.set_recording(false);
        b.set_recording(false);
        let mut steps = 0;
        while !a.is_finished() {
            a.step();
            b.step_portable();
            steps += 1;
            let (x, y) = (a.state(), b.state());
            assert_eq!(
                x.p.map(f64::to_bits),
                y.p.map(f64::to_bits),
                "{name} {steps}"
            );
            assert_eq!(x.q.coords.map(f64::to_bits), y.q.coords.map(f64::to_bits));
            assert_eq!(
                x.omega_body.map(f64::to_bits),
                y.omega_body.map(f64::to_bits)
            );
        }
        assert!(b.is_finished() && steps > 1000, "{name}: {steps} steps");
        let (sa, sb) = (a.summary(0.0), b.summary(0.0));
        assert_eq!(
            sa.rms_position_error_m.to_bits(),
            sb.rms_position_error_m.to_bits()
        );
        assert_eq!(
            sa.max_attitude_error_rad.to_bits(),
            sb.max_attitude_error_rad.to_bits()
        );
    }
}

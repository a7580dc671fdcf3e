//! The real vehicle (rotors, sensors, estimator, latency) and the sampled loop analysis,
//! against whole flights.

use squat_core::analysis::{Verdict, analyse_flying, analyse_scenario};
use squat_core::dynamics::vehicles;
use squat_core::scenario::{Scenario, overrides_with_preset};
use squat_core::sim::{Simulation, StopReason};
use squat_core::trajectory::FlatOutput;

fn crazyflie(sets: &[String]) -> Scenario {
    Scenario::builtin("crazyflie", sets).unwrap_or_else(|e| panic!("{e}"))
}

fn fly(s: &Scenario) -> Simulation {
    let mut sim = Simulation::new(s).unwrap();
    sim.run_to_end();
    sim
}

#[test]
fn crazyflie_scenario_holds_the_published_parameters() {
    let s = crazyflie(&[]);
    let cf = vehicles::crazyflie_2();
    assert_eq!(s.vehicle_params(), cf.params);
    assert_eq!(s.rotor_params(), cf.rotors);
}

#[test]
fn crazyflie_flies_its_mission() {
    let sim = fly(&crazyflie(&[]));
    let sum = sim.summary(0.0);
    assert_eq!(sim.stop_reason(), StopReason::Completed);
    assert!(sum.reached_goal && !sum.collided, "{}", sum.human());
    // Close to what it flies (5.7 mm RMS, estimate within 0.8 mm RMS, hover ≈ 1795 rad/s).
    assert!(
        sum.rms_position_error_m < 0.02,
        "{}",
        sum.rms_position_error_m
    );
    let real = sum.real.expect("real-vehicle figures");
    assert!(real.estimator_rms_position_error_m < 3e-3, "{real:?}");
    assert!(real.estimator_rms_position_error_m > 1e-5, "{real:?}");
    assert!(
        (1700.0..2500.0).contains(&real.peak_rotor_speed_radps),
        "{real:?}"
    );
    assert!(real.rms_rotor_acceleration_radps2 > 0.0);
}

#[test]
fn rotor_hover_stays_put_and_spins_at_the_hover_speed() {
    let sets: Vec<String> = [
        "trajectory.kind=hover",
        "sim.duration=5",
        // No noise: an exact hover.
        "sensors.gyro_noise_density=0",
        "sensors.accel_noise_density=0",
        "sensors.position_noise_m=0",
        "sensors.attitude_noise_rad=0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let s = crazyflie(&sets);
    let sim = fly(&s);
    let start = nalgebra::Vector3::from(s.mission.start);
    assert!((sim.state().p - start).norm() < 1e-9, "{}", sim.state().p);
    let r = s.rotor_params().unwrap();
    let hover = r.hover_speed_radps(s.vehicle.mass * s.vehicle.gravity);
    let w = sim.last_real_sample().unwrap().rotor_speeds_radps;
    for x in w {
        assert!((x - hover).abs() < 1e-6 * hover, "{x} vs {hover}");
    }
}

#[test]
fn same_seed_same_flight_other_seed_other_flight() {
    let run = |seed: u64| {
        let mut sim = Simulation::new(&crazyflie(&[format!("sensors.seed={seed}")])).unwrap();
        sim.run_until(3.0);
        sim.telemetry()
            .iter()
            .map(|s| s.state.p.map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(run(4), run(4));
    assert_ne!(run(4), run(5));
}

/// Did the flight fail: stopped early, collided, missed the goal, its actuators saturated
/// on more than 10 % of its steps, or, in the hover after the mission, an RMS error still
/// growing (its RMS over the last 10 s × 1.5 that of 20 s earlier) or held above 1 cm?
fn fails(s: &Scenario) -> (bool, String) {
    let mut sim = Simulation::new(s).unwrap();
    sim.set_recording(false);
    let end = sim.duration_hint();
    let window = |sim: &mut Simulation, until: f64| {
        let (mut sum, mut n) = (0.0, 0.0);
        while !sim.is_finished() && sim.time() < until - 1e-9 {
            sim.step();
            let e = sim.last_sample().map_or(0.0, |x| x.position_error_m);
            sum += e * e;
            n += 1.0;
        }
        if n > 0.0 { (sum / n).sqrt() } else { 0.0 }
    };
    sim.run_until(end - 30.0);
    let a = window(&mut sim, end - 20.0);
    sim.run_until(end - 10.0);
    let b = window(&mut sim, end);
    let sum = sim.summary(0.0);
    let failed = sim.stop_reason() != StopReason::Completed
        || sum.collided
        || !sum.reached_goal
        || sum.saturated_fraction > 0.1
        || b > 0.01
        || (b > a * 1.5 && b > 1e-7);
    (
        failed,
        format!(
            "{:?} at {:.2} s, goal {}, saturated {:.1} %, hover RMS errors {a:.2e} then {b:.2e} m",
            sim.stop_reason(),
            sim.time(),
            sum.reached_goal,
            100.0 * sum.saturated_fraction
        ),
    )
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Over gain grids that reach the failures on both sides (both laws, gains up to 10⁵–10⁶,
/// the ideal warehouse at 1 kHz and the Crazyflie with rotors, estimator and latency), the
/// verdict of the sampled loop agrees with 90 s flights on at least 97 % of the sets.
#[test]
fn sampled_verdict_agrees_with_the_flight_over_wide_grids() {
    let mut cases: Vec<(&str, Vec<String>)> = Vec::new();
    let wide = [10.0, 100.0, 1e3, 1e4, 1e5];
    for lambda in wide {
        for k in wide {
            cases.push((
                "warehouse",
                vec![
                    "controller.kind=sliding".into(),
                    format!("controller.lambda={lambda}"),
                    format!("controller.k={k}"),
                ],
            ));
        }
    }
    for kp_att in [100.0, 1e3, 1e4, 1e5, 1e6] {
        for kd_att in [10.0, 100.0, 1e3] {
            cases.push((
                "warehouse",
                vec![
                    "controller.kind=pd".into(),
                    format!("controller.kp_att={kp_att}"),
                    format!("controller.kd_att={kd_att}"),
                ],
            ));
        }
    }
    for kd in [1.0, 3.0, 10.0, 30.0, 100.0, 300.0] {
        cases.push(("warehouse", vec![format!("controller.kd={kd}")]));
    }
    for lambda in [3.0, 10.0, 30.0, 100.0, 300.0] {
        for k in [3.0, 10.0, 30.0, 100.0] {
            cases.push((
                "crazyflie",
                vec![
                    format!("controller.lambda={lambda}"),
                    format!("controller.k={k}"),
                ],
            ));
        }
    }
    for kd in [0.5, 2.0, 5.0, 10.0, 20.0, 40.0] {
        cases.push(("crazyflie", vec![format!("controller.kd={kd}")]));
    }
    for latency in [0.0, 0.004, 0.01, 0.02, 0.04] {
        cases.push(("crazyflie", vec![format!("sensors.latency_s={latency}")]));
    }
    let mut agree = 0;
    let mut fail_count = 0;
    let mut mismatches = Vec::new();
    for (name, sets) in &cases {
        let mut sets = sets.clone();
        sets.push("sim.duration=90".into());
        let s = Scenario::builtin(name, &sets).unwrap();
        let start = nalgebra::Vector3::from(s.mission.start);
        let r = analyse_flying(&s, &FlatOutput::hover(start), "hover", false).unwrap();
        let (failed, how) = fails(&s);
        fail_count += usize::from(failed);
        eprintln!("{name} {sets:?}: {:?} — flight {how}", r.verdict);
        if r.verdict.fails() == failed {
            agree += 1;
        } else {
            mismatches.push(format!(
                "{name} {sets:?}: {:?} ({}) vs {how}",
                r.verdict, r.reason
            ));
        }
    }
    let share = agree as f64 / cases.len() as f64;
    eprintln!("agreement {agree}/{} = {:.1} %", cases.len(), 100.0 * share);
    assert!(share >= 0.97, "{:.3}:\n{}", share, mismatches.join("\n"));
    // The grids reach failures and successes alike.
    assert!(
        fail_count >= 15 && fail_count + 15 <= cases.len(),
        "{fail_count}"
    );
}

#[test]
fn crazyflie_delay_margin_predicts_the_flight() {
    let s = crazyflie(&[]);
    let r = analyse_scenario(&s, None).unwrap();
    let margin = r.delay_margin_s.expect("a delay margin");
    let latency = s.sensors.as_ref().unwrap().latency_s;
    eprintln!("delay margin {:.2} ms", margin * 1e3);
    assert!(margin > 0.002 && margin < 0.1, "{margin}");
    let with = |extra: f64| {
        let mut sets = vec![format!("sensors.latency_s={}", latency + extra)];
        sets.push("sim.duration=40".into());
        crazyflie(&sets)
    };
    let (over, how) = fails(&with(1.25 * margin));
    assert!(over, "latency + 1.25 × margin flew: {how}");
    let (under, how) = fails(&with(0.75 * margin));
    assert!(!under, "latency + 0.75 × margin failed: {how}");
}

#[test]
fn huge_sliding_gains_are_saturating_and_low_kd_names_the_position_loop() {
    let sets = overrides_with_preset(
        Some("seed001-sliding"),
        &strings(&["controller.lambda=10000", "controller.k=10000"]),
    )
    .unwrap();
    let r = analyse_scenario(&Scenario::builtin("warehouse", &sets).unwrap(), None).unwrap();
    assert_eq!(r.verdict, Verdict::Saturating, "{}", r.reason);
    assert!(r.reason.contains("lower"), "{}", r.reason);
    let r = analyse_scenario(
        &Scenario::builtin("warehouse", &strings(&["controller.kd=3"])).unwrap(),
        None,
    )
    .unwrap();
    assert!(r.verdict.fails(), "{:?}: {}", r.verdict, r.reason);
    assert!(
        r.reason.starts_with("position loop") && r.reason.contains("raise Kd"),
        "{}",
        r.reason
    );
}

#[test]
fn margins_are_reported_per_loop() {
    let r = analyse_scenario(&crazyflie(&[]), None).unwrap();
    for f in [&r.position, &r.attitude] {
        let gm = f.gain_margin_db.expect("gain margin");
        let pm = f.phase_margin_deg.expect("phase margin");
        let dm = f.delay_margin_s.expect("delay margin");
        assert!(gm > 1.0 && gm < 60.0, "{gm}");
        assert!(pm > 1.0 && pm < 90.0, "{pm}");
        assert!(dm > 1e-3 && dm < 1.0, "{dm}");
    }
    let json = serde_json::to_value(&r).unwrap();
    for key in ["gain_margin_db", "phase_margin_deg", "delay_margin_s"] {
        assert!(json["position"][key].is_number(), "{key}");
        assert!(json["attitude"][key].is_number(), "{key}");
    }
}

/// A sweep of Kd on the Crazyflie: the tracking error falls and then rises.
#[test]
fn kd_sweep_on_the_crazyflie_has_an_interior_minimum() {
    let kds = [1.0, 2.0, 3.5, 5.0, 7.0, 10.0, 14.0];
    let errors: Vec<f64> = kds
        .iter()
        .map(|kd| {
            let mut sim = Simulation::new(&crazyflie(&[format!("controller.kd={kd}")])).unwrap();
            sim.set_summary_only(true);
            sim.run_to_end();
            let s = sim.summary(0.0);
            if s.reached_goal && !s.collided {
                s.rms_position_error_m
            } else {
                f64::INFINITY
            }
        })
        .collect();
    eprintln!("{kds:?}\n{errors:?}");
    let best = (0..kds.len())
        .min_by(|&a, &b| errors[a].total_cmp(&errors[b]))
        .unwrap();
    assert!(best > 0 && best < kds.len() - 1, "{errors:?}");
    assert!(errors[0] > 1.2 * errors[best] && errors[kds.len() - 1] > 1.2 * errors[best]);
}

/// The Bode plot and the margins say the same thing: the phase at the gain crossover is
/// −180° + the phase margin, and the gain at the phase crossover is −(the gain margin).
#[test]
fn bode_plot_agrees_with_the_margins() {
    for s in [Scenario::builtin("warehouse", &[]).unwrap(), crazyflie(&[])] {
        let r = analyse_scenario(&s, None).unwrap();
        for f in [&r.attitude, &r.position] {
            let b = &f.bode;
            assert!(b.len() > 40, "{}", s.name);
            let pm = f.phase_margin_deg.unwrap();
            // Gain crossover: |L| falls through 0 dB.
            let i = b
                .windows(2)
                .position(|w| w[0][1] >= 0.0 && w[1][1] < 0.0)
                .unwrap();
            let t = b[i][1] / (b[i][1] - b[i + 1][1]);
            let phase = b[i][2] + t * (b[i + 1][2] - b[i][2]);
            assert!(
                (phase + 180.0 - pm).abs() < 3.0,
                "{}: phase {phase:.1}° at crossover, margin {pm:.1}°",
                s.name
            );
            // The upward gain margin is read where the phase falls through −180° below
            // 0 dB (it may lie at the Nyquist frequency, past the plot's last point).
            let crossing = b
                .windows(2)
                .position(|w| w[0][2] > -180.0 && w[1][2] <= -180.0 && w[1][1] < 0.0);
            if let (Some(gm), Some(j)) = (f.gain_margin_db, crossing) {
                let t = (b[j][2] + 180.0) / (b[j][2] - b[j + 1][2]);
                let gain = b[j][1] + t * (b[j + 1][1] - b[j][1]);
                assert!(
                    (gain + gm).abs() < 1.5,
                    "{}: {gain:.2} dB vs margin {gm:.2}",
                    s.name
                );
            }
        }
    }
}

/// Latency, sensor noise and the motor lag change in flight as events (the GUI's sliders),
/// deterministically: too much latency at 5 s brings the Crazyflie down, the same events
/// fly the same flight, and an ideal scenario takes sensors mid-flight.
#[test]
fn real_vehicle_keys_change_live() {
    use squat_core::flight::{Action, Event, Flight, fly};
    let at = |t: f64, set: &str| Event {
        step: (t * 500.0) as u64,
        action: Action::set_lines([set]).unwrap(),
    };
    let mut f = Flight::new(crazyflie(&[]));
    f.events.push(at(5.0, "sensors.latency_s=0.03"));
    let (h, sum) = fly(f.clone()).unwrap();
    assert!(
        sum.diverged || sum.collided || !sum.reached_goal,
        "{}",
        sum.human()
    );
    assert!(h.samples.len() > 2500 && h.real_samples.len() == h.samples.len());
    let (h2, _) = fly(f).unwrap();
    assert_eq!(h.samples, h2.samples);
    let mut f = Flight::new(crazyflie(&[]));
    f.events.push(at(3.0, "sensors.gyro_noise_density=1e-3"));
    f.events.push(at(6.0, "vehicle.motor_time_constant_s=0.02"));
    let (_, sum) = fly(f).unwrap();
    assert!(sum.reached_goal && !sum.collided, "{}", sum.human());
    let mut f = Flight::new(Scenario::builtin("warehouse", &[]).unwrap());
    f.events.push(Event {
        step: 10_000,
        action: Action::set_lines(["sensors.position_noise_m=0.001"]).unwrap(),
    });
    let (h, sum) = fly(f).unwrap();
    assert!(sum.reached_goal, "{}", sum.human());
    assert_eq!(h.real_samples.len(), h.samples.len() - 10_000);
    let est = h.real_samples.last().unwrap().estimate.p;
    assert!((est - h.samples.last().unwrap().state.p).norm() < 0.01);
}

/// Bad real-vehicle keys are refused with their key, before any work.
#[test]
fn bad_real_vehicle_keys_name_their_key() {
    for (set, key) in [
        ("sensors.latency_s=-1", "sensors.latency_s"),
        ("sensors.latency_s=1e9", "sensors.latency_s"),
        (
            "sensors.gyro_noise_density=nan",
            "sensors.gyro_noise_density",
        ),
        ("sensors.imu_rate_hz=1e-300", "sensors.imu_rate_hz"),
        ("sensors.imu_rate_hz=333", "sensors.imu_rate_hz"),
        ("sensors.position_rate_hz=999", "sensors.position_rate_hz"),
        // 8 Hz motion capture with a 500 Hz controller: a 125-period schedule.
        (
            "sensors.position_rate_hz=8",
            "sensors.imu_rate_hz, sensors.position_rate_hz",
        ),
        (
            "vehicle.rotor_speed_max_radps=100",
            "vehicle.rotor_speed_max_radps",
        ),
        (
            "vehicle.motor_time_constant_s=-0.1",
            "vehicle.motor_time_constant_s",
        ),
        (
            "vehicle.rotor_thrust_coefficient=0",
            "vehicle.rotor_thrust_coefficient",
        ),
    ] {
        let e = Scenario::builtin("crazyflie", &[set.to_string()]).expect_err(set);
        let text = e.to_string();
        assert!(
            text.contains(key) || e.key.as_deref().is_some_and(|k| k.contains(key)),
            "{set}: {text}"
        );
    }
    let e = Scenario::builtin("warehouse", &["vehicle.motor_time_constant_s=0.02".into()])
        .expect_err("motor lag without rotors");
    assert!(e.to_string().contains("rotor_thrust_coefficient"), "{e}");
}

/// At one period per schedule (the warehouse at 1 kHz, ideal vehicle) the margins read off
/// the frequency response equal those of closing the broken loop through a gain or a
/// phase and asking when the spectral radius reaches 1.
#[test]
fn response_margins_equal_the_spectral_ones_at_one_period() {
    use squat_core::analysis::sampled::{
        Break, SampledLoop, gain_margin_db, margins_of_response, phase_margin_deg,
    };
    let s = Scenario::builtin("warehouse", &[]).unwrap();
    let lp = SampledLoop::new(
        &s,
        &FlatOutput::hover(nalgebra::Vector3::from(s.mission.start)),
    );
    assert_eq!(lp.hyperperiod, 1);
    for (brk, ch) in [(Break::Command, 1), (Break::Force, 0)] {
        let b = lp.broken(brk);
        let (gm, pm, dm) = margins_of_response(&b, ch, lp.period_s, 0.1, 400);
        let (gm, pm) = (gm.unwrap(), pm.unwrap());
        assert!(dm.unwrap() > 0.0);
        let exact_gm = gain_margin_db(&b, ch).unwrap();
        let exact_pm = phase_margin_deg(&b, ch).unwrap();
        assert!(
            (gm - exact_gm).abs() < 0.3,
            "{brk:?}: gain {gm} vs {exact_gm}"
        );
        assert!(
            (pm - exact_pm).abs() < 1.0,
            "{brk:?}: phase {pm} vs {exact_pm}"
        );
    }
}

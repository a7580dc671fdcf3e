//! A scenario's loop as it flies: the sampled loop's poles, margins and verdict, beside the
//! continuous-time design loops.

use nalgebra::Complex;

use super::sampled::{self, Break, SampledLoop};
use super::{
    AnalysisError, LIGHT_DAMPING, LoopFigures, LoopKind, LoopReport, MARGINAL_RATE, Pole,
    SampledFigures, Verdict, analyse, attitude_not_corrected, eigenvalues, fmt_pole,
    position_participation,
};
use crate::control::ControllerKind;
use crate::scenario::Scenario;
use crate::trajectory::FlatOutput;

/// Poles that shrink by more than this per schedule period do not count as ringing.
const LASTING_MODULUS: f64 = 0.5;
/// Poles of smaller modulus per schedule period are not split between the loops (at the
/// Crazyflie's 10 ms schedule: faster than −69 rad/s).
const FAST_MODULUS: f64 = 0.5;
/// Lowest frequency of the Bode plots, rad/s.
const BODE_FROM_RADPS: f64 = 0.1;
/// Frequencies of each Bode plot.
const BODE_POINTS: usize = 80;
/// Frequencies the margins are read on.
const MARGIN_POINTS: usize = 400;
/// Seconds the saturated loop is flown from a small error to see whether it recovers.
const RECOVERY_S: f64 = 10.0;

/// Analyse `s` about `reference` (named `about`) as it flies: the continuous-time design
/// loops of [`analyse`], and the verdict, poles and (when `margins`) margins of the loop
/// sampled at the controller rate with the scenario's latency, rotors and estimator.
pub fn analyse_flying(
    s: &Scenario,
    reference: &FlatOutput,
    about: &str,
    margins: bool,
) -> Result<LoopReport, AnalysisError> {
    let controller = s.controller();
    let mut report = analyse(&controller, &s.vehicle_params(), reference, about)?;
    let lp = SampledLoop::new(s, reference);
    let cmd = lp.broken(Break::Command);
    let phi = SampledLoop::closed_map(&cmd);
    if !phi.iter().all(|x| x.is_finite()) {
        return Err(AnalysisError::NonFinite(about.to_string()));
    }
    let z = eigenvalues(&phi);
    if z.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
        return Err(AnalysisError::NonFinite(about.to_string()));
    }
    let h = lp.period_s * lp.hyperperiod as f64;
    let pos: Vec<usize> = (0..lp.states())
        .filter(|&i| lp.position_states[i])
        .collect();
    // Poles that shrink below half per schedule period (faster than a position loop is
    // ever tuned) are not split between the loops; they count as attitude poles.
    let share = position_participation(&phi, &z, &pos, 1e-3, FAST_MODULUS);
    let mut poles: Vec<(Pole, Complex<f64>)> = z
        .iter()
        .zip(&share)
        .map(|(z, &f)| {
            let s = equivalent_s(*z, h);
            (
                Pole {
                    re: s.re,
                    im: s.im,
                    loop_kind: if f >= 0.5 && z.norm() > FAST_MODULUS {
                        LoopKind::Position
                    } else {
                        LoopKind::Attitude
                    },
                    position_participation: f,
                },
                *z,
            )
        })
        .collect();
    poles.sort_by(|a, b| b.1.norm().total_cmp(&a.1.norm()));
    let of_loop = |k: LoopKind| -> Vec<[f64; 2]> {
        poles
            .iter()
            .filter(|p| p.0.loop_kind == k)
            .map(|p| [p.0.re, p.0.im])
            .collect()
    };
    let mut position = LoopFigures::of(&of_loop(LoopKind::Position));
    let mut attitude = LoopFigures::of(&of_loop(LoopKind::Attitude));
    let radius = z.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let stable = radius < (-MARGINAL_RATE * h).exp();
    let mut system_delay = None;
    let force = margins.then(|| lp.broken(Break::Force));
    if let Some(force) = &force {
        attitude.bode = sampled::bode(&cmd, 1, lp.period_s, BODE_FROM_RADPS, BODE_POINTS);
        position.bode = sampled::bode(force, 0, lp.period_s, BODE_FROM_RADPS, BODE_POINTS);
    }
    if let (Some(force), true) = (&force, stable) {
        let t = lp.period_s;
        (
            attitude.gain_margin_db,
            attitude.phase_margin_deg,
            attitude.delay_margin_s,
        ) = sampled::margins_of_response(&cmd, 1, t, BODE_FROM_RADPS, MARGIN_POINTS);
        (
            position.gain_margin_db,
            position.phase_margin_deg,
            position.delay_margin_s,
        ) = sampled::margins_of_response(force, 0, t, BODE_FROM_RADPS, MARGIN_POINTS);
        system_delay = sampled::delay_margin_s(&cmd, &[0, 1, 2, 3], lp.period_s);
    }
    let (sat_pos, sat_att) = lp.saturates();
    let recovery = (sat_pos || sat_att).then(|| lp.recovery(RECOVERY_S));
    let (verdict, reason) = judge(
        s,
        &report,
        &poles,
        stable,
        (sat_pos, sat_att, recovery),
        lp.period_s,
        h,
    );
    let mut z_poles: Vec<[f64; 2]> = poles.iter().map(|p| [p.1.re, p.1.im]).collect();
    z_poles.dedup();
    report.sampled = Some(SampledFigures {
        controller_rate_hz: s.sim.controller_rate_hz,
        schedule_periods: lp.hyperperiod,
        states: lp.states(),
        z_poles,
        spectral_radius: radius,
        saturates_at_1cm: sat_pos,
        saturates_at_1deg: sat_att,
    });
    report.poles = poles.into_iter().map(|p| p.0).collect();
    report.position = position;
    report.attitude = attitude;
    report.verdict = verdict;
    report.reason = reason;
    report.delay_margin_s = system_delay;
    report.sampled_map = Some((phi, lp.x_position_states()));
    Ok(report)
}

/// The equivalent s-plane pole ln z / h of a z-plane pole over a period of h seconds
/// (z = 0 maps far left).
fn equivalent_s(z: Complex<f64>, h: f64) -> Complex<f64> {
    let r = z.norm().max(1e-300);
    Complex::new(r.ln() / h, z.im.atan2(z.re) / h)
}

/// The gains that set the speed of the attitude loop, largest first, as `name = value`.
fn attitude_gain(s: &Scenario, fast: bool) -> String {
    let c = &s.controller;
    let mut gains = match c.kind {
        ControllerKind::Sliding => vec![("λ", c.lambda), ("K", c.k)],
        ControllerKind::Pd => vec![("Kd_att", c.kd_att), ("Kp_att", c.kp_att.sqrt())],
    };
    gains.sort_by(|a, b| b.1.total_cmp(&a.1));
    let (name, _) = gains[if fast { 0 } else { gains.len() - 1 }];
    let value = match name {
        "λ" => c.lambda,
        "K" => c.k,
        "Kd_att" => c.kd_att,
        _ => c.kp_att,
    };
    format!("{name} = {value}")
}

/// The sampled verdict and its reason. Long (about 190 lines) on purpose: one cascade of
/// cases in the order they are judged (an unstable loop that saturates and recovers or
/// not; stable but saturating; unstable, by the loop its worst pole belongs to; lightly
/// damped; stable), each with the sentence it says and the gains it names; split up, the
/// order that decides which reason wins would be spread over several functions.
#[allow(clippy::too_many_arguments)]
fn judge(
    s: &Scenario,
    continuous: &LoopReport,
    poles: &[(Pole, Complex<f64>)],
    stable: bool,
    (sat_pos, sat_att, recovery): (bool, bool, Option<sampled::Recovery>),
    period_s: f64,
    h: f64,
) -> (Verdict, String) {
    let c = &s.controller;
    let rate = 1.0 / period_s;
    let what_lies_between = {
        let mut parts = vec![format!("sampled at {rate:.0} Hz")];
        if let Some(r) = s.rotor_params()
            && r.motor_time_constant_s > 0.0
        {
            parts.push(format!("{:.0} ms motor lag", r.motor_time_constant_s * 1e3));
        }
        let lat = s.latency_periods() as f64 * period_s;
        if lat > 0.0 {
            parts.push(format!("{:.1} ms latency", lat * 1e3));
        }
        if s.sensors.is_some() {
            parts.push("the estimator".into());
        }
        parts.join(", ")
    };
    let saturation = (sat_att || sat_pos).then(|| {
        let small = if sat_att {
            "1° attitude"
        } else {
            "1 cm position"
        };
        let gain = if sat_att {
            format!("lower {}", attitude_gain(s, true))
        } else {
            format!("lower Kp (Kp = {}) or Kd (Kd = {})", c.kp, c.kd)
        };
        (small, gain)
    });
    if let (Some((small, gain)), Some(rec), false) = (&saturation, recovery, stable) {
        let loop_name = if sat_att { "attitude" } else { "position" };
        if !rec.recovered {
            let how = if rec.peak_error_m.is_finite() {
                format!(
                    "flown from 1 cm and 1° it still errs {:.1} mm after {RECOVERY_S:.0} s",
                    rec.final_error_m * 1e3
                )
            } else {
                "flown from 1 cm and 1° it crashes".to_string()
            };
            return (
                Verdict::Saturating,
                format!(
                    "{loop_name} loop saturating: unstable as it flies ({what_lies_between}), and a {small} error already drives an actuator to its limit, from which the saturated loop does not recover ({how}): {gain}"
                ),
            );
        }
        return (
            Verdict::Chattering,
            format!(
                "{loop_name} loop chattering: unstable as it flies ({what_lies_between}), but a {small} error already saturates the actuators and the saturated loop is held in a limit cycle (peak {:.1} mm): the actuators switch between their limits; {gain}",
                rec.peak_error_m * 1e3
            ),
        );
    }
    // A stable loop that small errors saturate: said in its reason.
    let note = match (&saturation, recovery) {
        (Some((small, _)), Some(rec)) if rec.recovered => {
            format!("; a {small} error saturates an actuator, and the saturated loop recovers")
        }
        (Some((small, gain)), Some(rec)) => format!(
            "; but a {small} error saturates an actuator, and flown from 1 cm and 1° the saturated loop {} ({gain})",
            if rec.peak_error_m.is_finite() {
                format!(
                    "still errs {:.1} mm after {RECOVERY_S:.0} s",
                    rec.final_error_m * 1e3
                )
            } else {
                "crashes: a disturbance that size would bring it down".to_string()
            }
        ),
        _ => String::new(),
    };
    let Some((worst, wz)) = poles.first().copied() else {
        return (Verdict::Unstable, "no poles".into());
    };
    if !stable {
        let growth = format!(
            "pole |z| = {:.3} per {:.1} ms (s = {}) grows an error {:.2}× per second",
            wz.norm(),
            h * 1e3,
            fmt_pole([worst.re, worst.im]),
            worst.re.exp()
        );
        return (
            Verdict::Unstable,
            match worst.loop_kind {
                // Nothing corrects the attitude: whatever loop the pole is read to.
                _ if continuous
                    .attitude_alone
                    .max_real()
                    .is_none_or(|r| r > -MARGINAL_RATE) =>
                {
                    format!("{}; {growth}", attitude_not_corrected(&s.controller()))
                }
                LoopKind::Attitude => {
                    format!(
                        "attitude loop unstable as it flies ({what_lies_between}) though stable in continuous time: too fast for them; lower {}; {growth}",
                        attitude_gain(s, true)
                    )
                }
                LoopKind::Position => {
                    let alone_unstable = continuous
                        .position_alone
                        .as_ref()
                        .is_none_or(|p| p.poles.iter().any(|p| p[0] > -MARGINAL_RATE));
                    let att_speed = continuous.attitude_alone.slowest_frequency().unwrap_or(0.0);
                    if alone_unstable {
                        format!(
                            "position loop unstable even with a perfect attitude loop: raise Kp and Kd above 0 (Kp = {}, Kd = {}); {growth}",
                            c.kp, c.kd
                        )
                    } else if worst.natural_frequency() < 0.5 * att_speed {
                        format!(
                            "position loop unstable: its pole has damping {:.2}; raise Kd (Kd = {}) or lower Kp (Kp = {}); {growth}",
                            worst.damping(),
                            c.kd,
                            c.kp
                        )
                    } else {
                        format!(
                            "position loop too fast for the attitude loop as it flies ({what_lies_between}): lower Kd (Kd = {}) or Kp (Kp = {}), or raise {}; {growth}",
                            c.kd,
                            c.kp,
                            attitude_gain(s, false)
                        )
                    }
                }
            },
        );
    }
    let lasting: Vec<&(Pole, Complex<f64>)> = poles
        .iter()
        .filter(|p| p.1.norm() > LASTING_MODULUS)
        .collect();
    let least = lasting
        .iter()
        .min_by(|a, b| a.0.damping().total_cmp(&b.0.damping()))
        .map(|p| p.0);
    if let Some(l) = least
        && l.damping() < LIGHT_DAMPING
    {
        let fix = match l.loop_kind {
            LoopKind::Position => format!("raise Kd (Kd = {})", c.kd),
            LoopKind::Attitude => match c.kind {
                ControllerKind::Sliding => {
                    format!("raise K (K = {}) or lower λ (λ = {})", c.k, c.lambda)
                }
                ControllerKind::Pd => format!("raise Kd_att (Kd_att = {})", c.kd_att),
            },
        };
        let which = match l.loop_kind {
            LoopKind::Position => "position",
            LoopKind::Attitude => "attitude",
        };
        return (
            Verdict::LightlyDamped,
            format!(
                "{which} loop pole {} has damping {:.2} < {LIGHT_DAMPING}: it rings; {fix}{note}",
                fmt_pole([l.re, l.im]),
                l.damping()
            ),
        );
    }
    let ratio = continuous.bandwidth_ratio.map_or(String::new(), |r| {
        format!("; design loops: attitude {r:.1}× faster than position")
    });
    (
        Verdict::Stable,
        format!(
            "every pole inside the unit circle ({what_lies_between}), slowest {} ({:.2} rad/s), least damping {:.2}{ratio}{note}",
            fmt_pole([worst.re, worst.im]),
            worst.natural_frequency(),
            least.map_or(1.0, |l| l.damping())
        ),
    )
}

//! Loop analysis: why a gain set works (or does not).
//!
//! The real closed loop — the [`Controller`] with its current law, gains and feed-forward,
//! the actuator limits and the plant's equations of motion ([`crate::dynamics::derivative`]),
//! both on the nominal vehicle, without wind — is linearised about an operating point
//! (hover, or the reference at some time) by central-difference Jacobians of the very code
//! that flies. The state is the tracking error
//!
//! e = (p − p_r, v − v_r, c, ω − ω_r[, ∫e_p]),  q = q_r ⊗ (√(1 − ‖c/2‖²), c/2),
//!
//! where q_r is the desired attitude of the reference (the shortest arc e3 → a_r + g e3,
//! then its yaw) and ω_r, ω̇_r its flatness body rate and acceleration, so e ≡ 0 along the
//! reference. ċ = vec(q_e ⊗ ω − ω_r ⊗ q_e) exactly. The integral state is included when
//! `ki > 0` and the anti-windup bound is not zero. The eigenvalues (nalgebra's Schur form)
//! are the closed loop's poles; controller sampling (1 kHz) is not modelled.
//!
//! Poles are split into the position loop and the attitude loop by modal participation:
//! the diagonal of the spectral projector of each (cluster of) eigenvalue(s), computed by
//! a contour integral of the resolvent, summed over the position states (p, v, ∫e_p) and
//! over the attitude states (c, ω); a pole belongs to the loop that carries at least half
//! of it. Repeated poles (x and y are symmetric) are handled as one cluster, whose
//! projector does not depend on the eigenvector basis.
//!
//! The design loops are read off the same Jacobian: the attitude loop alone is its
//! attitude block (position error held at zero); the position loop alone is the reduced
//! model with a perfect attitude loop, A_pp − A_pa A_aa⁻¹ A_ap (the attitude states at
//! their quasi-steady value). Their slowest poles give the bandwidth ratio
//! attitude / position that the README's small-angle analysis talks about (for the sliding
//! law the attitude poles are −λ/2 and −K; for PD the roots of s² + Kd_att s + Kp_att/2;
//! the position poles the roots of s² + Kd s + Kp).
//!
//! That continuous-time linearisation ([`analyse`]) gives the design loops and their
//! bandwidth ratio. The verdict of a scenario ([`analyse_scenario`]) comes from the loop as
//! it flies, sampled at the controller rate with the latency, the rotors' lag, the sensors
//! and the estimator ([`sampled`]): its poles are the eigenvalues of the one-period map
//! (reported as equivalent s-plane poles), its margins those of the loop broken at the roll
//! moment (attitude) and at the commanded x force (position).
//!
//! Verdict: saturating when the sampled loop is unstable, a 1 cm position error or a 1°
//! attitude error already drives an actuator to its limit, and the saturated loop, flown
//! from that error for 10 s, does not recover (chattering when it does, held in a limit
//! cycle at the limits); unstable when a pole lies at Re s > −[`MARGINAL_RATE`] (a time
//! constant of more than 1000 s counts as not corrected); lightly damped when a pole that
//! lasts (|z| > 1/2 per schedule period) has a damping ratio below [`LIGHT_DAMPING`];
//! stable otherwise. The reason names the loop that fails and the gain to change.

mod flying;
mod linear;
mod report;
pub mod sampled;
mod spectrum;

pub use flying::analyse_flying;
pub use linear::{jacobian, state_count};
pub use report::StepResponse;

use nalgebra::{DMatrix, Vector3};
use serde::Serialize;

use crate::control::{Controller, ControllerKind, Gains};
use crate::dynamics::VehicleParams;
use crate::scenario::Scenario;
use crate::trajectory::FlatOutput;
use linear::{reference_attitude, reference_rates, state_split, submatrix};
use report::fmt_pole;
use spectrum::{as_pairs, eigenvalues, position_participation};

/// Poles with a real part above −this (rad/s) count as not asymptotically stable.
pub const MARGINAL_RATE: f64 = 1e-3;
/// Damping ratio under which a stable loop is reported as lightly damped.
pub const LIGHT_DAMPING: f64 = 0.3;
/// The attitude loop should be at least this many times faster than the position loop.
pub const RECOMMENDED_RATIO: f64 = 3.0;

/// Perturbation of the central differences (every state is O(1) in SI units).
const FD_STEP: f64 = 1e-6;
/// Points on each circle of the contour integral of the resolvent.
const CONTOUR_POINTS: usize = 32;

/// Which loop a pole belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopKind {
    /// Position loop (p, v and the integral state).
    Position,
    /// Attitude loop (attitude error and body rate).
    Attitude,
}

/// The overall judgement of a gain set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every pole well inside the left half-plane and damped.
    Stable,
    /// Stable, but some pole has a damping ratio below [`LIGHT_DAMPING`].
    LightlyDamped,
    /// Some pole on or right of the imaginary axis: the flight diverges.
    Unstable,
    /// The sampled loop is unstable, a small error (1 cm, 1°) already drives an actuator
    /// to its limit, and the saturated loop, flown from that error, does not recover: the
    /// flight fails.
    Saturating,
    /// The sampled loop is unstable, but small errors saturate the actuators and the
    /// saturated loop, flown from them, is held in a limit cycle: the actuators switch
    /// between their limits on nearly every step (a failure for a real vehicle, though the
    /// position error stays small).
    Chattering,
}

impl Verdict {
    /// Whether a flight with this verdict is expected to fail: unstable, saturating, or
    /// chattering (its actuators at their limits on nearly every step).
    pub fn fails(self) -> bool {
        matches!(
            self,
            Verdict::Unstable | Verdict::Saturating | Verdict::Chattering
        )
    }

    /// Short label: "stable", "lightly damped", "unstable", "saturating", "chattering".
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Stable => "stable",
            Verdict::LightlyDamped => "lightly damped",
            Verdict::Unstable => "unstable",
            Verdict::Saturating => "saturating",
            Verdict::Chattering => "chattering",
        }
    }
}

/// One closed-loop pole.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pole {
    /// Real part, rad/s.
    pub re: f64,
    /// Imaginary part, rad/s.
    pub im: f64,
    /// The loop it belongs to.
    #[serde(rename = "loop")]
    pub loop_kind: LoopKind,
    /// Share of the pole's participation carried by the position states (0–1).
    pub position_participation: f64,
}

impl Pole {
    /// Natural frequency |s|, rad/s.
    pub fn natural_frequency(&self) -> f64 {
        self.re.hypot(self.im)
    }

    /// Damping ratio −Re s / |s| (1 for s = 0 is meaningless: 0 there).
    pub fn damping(&self) -> f64 {
        damping(self.re, self.im)
    }
}

fn damping(re: f64, im: f64) -> f64 {
    let n = re.hypot(im);
    if n > 1e-12 { -re / n } else { 0.0 }
}

/// Figures of one loop's poles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LoopFigures {
    /// The poles, `[re, im]`, rad/s.
    pub poles: Vec<[f64; 2]>,
    /// The dominant pole (largest real part), `[re, im]`.
    pub dominant: Option<[f64; 2]>,
    /// Natural frequency of the dominant pole, rad/s.
    pub natural_frequency_radps: Option<f64>,
    /// Smallest damping ratio among the poles.
    pub min_damping: Option<f64>,
    /// Upward gain margin of the sampled loop broken at this loop's signal, dB (`None`:
    /// not computed, unstable, or above 80 dB).
    pub gain_margin_db: Option<f64>,
    /// Phase margin there, degrees (`None`: not computed, unstable, or none up to 180°).
    pub phase_margin_deg: Option<f64>,
    /// Delay margin there, s: the extra delay in this loop alone that makes it unstable.
    pub delay_margin_s: Option<f64>,
    /// Bode plot of the loop broken there: `[ω rad/s, |L| dB, arg L °]` from 0.1 rad/s
    /// to the controller's Nyquist frequency (empty when not computed).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub bode: Vec<[f64; 3]>,
}

impl LoopFigures {
    fn of(poles: &[[f64; 2]]) -> Self {
        let dominant = poles.iter().copied().max_by(|a, b| a[0].total_cmp(&b[0]));
        Self {
            poles: poles.to_vec(),
            dominant,
            natural_frequency_radps: dominant.map(|d| d[0].hypot(d[1])),
            min_damping: poles
                .iter()
                .map(|p| damping(p[0], p[1]))
                .min_by(f64::total_cmp),
            gain_margin_db: None,
            phase_margin_deg: None,
            delay_margin_s: None,
            bode: Vec::new(),
        }
    }

    /// Slowest natural frequency among the poles, rad/s (the loop's bandwidth).
    pub fn slowest_frequency(&self) -> Option<f64> {
        self.poles
            .iter()
            .map(|p| p[0].hypot(p[1]))
            .min_by(f64::total_cmp)
    }

    fn max_real(&self) -> Option<f64> {
        self.poles.iter().map(|p| p[0]).max_by(f64::total_cmp)
    }
}

/// Everything the analysis finds about one gain set.
#[derive(Clone, Debug, Serialize)]
pub struct LoopReport {
    /// Where it was linearised ("hover at (1, 1, 1) m", "reference at t = 12 s").
    pub about: String,
    /// Attitude law.
    pub law: ControllerKind,
    /// The gains analysed.
    pub gains: Gains,
    /// Flatness feed-forward on.
    pub feedforward: bool,
    /// Every closed-loop pole of the coupled loop.
    pub poles: Vec<Pole>,
    /// The coupled poles that belong to the position loop.
    pub position: LoopFigures,
    /// The coupled poles that belong to the attitude loop.
    pub attitude: LoopFigures,
    /// Poles of the position loop alone, with a perfect attitude loop (`None` when the
    /// attitude loop alone has a pole at 0, so no quasi-steady attitude exists).
    pub position_alone: Option<LoopFigures>,
    /// Poles of the attitude loop alone (position error held at zero).
    pub attitude_alone: LoopFigures,
    /// Slowest attitude-alone pole over slowest position-alone pole (|s|).
    pub bandwidth_ratio: Option<f64>,
    /// The judgement.
    pub verdict: Verdict,
    /// Why, in words.
    pub reason: String,
    /// The sampled loop as it flies (`None` from the continuous-only [`analyse`]).
    pub sampled: Option<SampledFigures>,
    /// The extra `sensors.latency_s` (all command channels delayed) that makes the sampled
    /// loop unstable, s (`None`: not computed, unstable already, or beyond the limit).
    pub delay_margin_s: Option<f64>,
    /// The continuous-time linearised closed loop (state layout in the module docs).
    #[serde(skip)]
    pub jacobian: DMatrix<f64>,
    /// The sampled loop's one-schedule-period map, and the states a reference step in x
    /// moves (for the step response).
    #[serde(skip)]
    pub sampled_map: Option<(DMatrix<f64>, Vec<usize>)>,
}

/// Figures of the sampled loop.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SampledFigures {
    /// Controller rate, Hz.
    pub controller_rate_hz: f64,
    /// Controller periods after which the sensor schedule repeats (the map's period).
    pub schedule_periods: usize,
    /// States of the sampled loop.
    pub states: usize,
    /// Eigenvalues of the one-schedule-period map, `[re, im]`.
    pub z_poles: Vec<[f64; 2]>,
    /// Largest |z|.
    pub spectral_radius: f64,
    /// A 1 cm position error saturates an actuator.
    pub saturates_at_1cm: bool,
    /// A 1° attitude error saturates an actuator.
    pub saturates_at_1deg: bool,
}

/// Why an analysis could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// `--at` on a scenario whose reference comes from a planner.
    #[error(
        "the scenario's reference comes from a planner, known only while flying: analyse about hover (leave out --at)"
    )]
    PlannerReference,
    /// A time outside the reference.
    #[error("--at {0}: must be a finite time ≥ 0 s")]
    BadTime(f64),
    /// The scenario's trajectory could not be built.
    #[error("{0}")]
    Scenario(String),
    /// The linearised loop is not finite (non-finite gains or vehicle).
    #[error("the linearised loop is not finite at {0}: check the gains and the vehicle")]
    NonFinite(String),
}

/// Linearise `controller` on `vehicle` about `reference` and judge it. `about` names the
/// operating point in the report.
pub fn analyse(
    controller: &Controller,
    vehicle: &VehicleParams,
    reference: &FlatOutput,
    about: &str,
) -> Result<LoopReport, AnalysisError> {
    let a = jacobian(controller, vehicle, reference);
    if !a.iter().all(|x| x.is_finite()) {
        return Err(AnalysisError::NonFinite(about.to_string()));
    }
    let n = a.nrows();
    let (pos, att) = state_split(n);
    let eigs = eigenvalues(&a);
    if eigs.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
        return Err(AnalysisError::NonFinite(about.to_string()));
    }
    let share = position_participation(&a, &eigs, &pos, 1e-2, -1.0);
    let mut poles: Vec<Pole> = eigs
        .iter()
        .zip(&share)
        .map(|(z, &f)| Pole {
            re: z.re,
            im: z.im,
            loop_kind: if f >= 0.5 {
                LoopKind::Position
            } else {
                LoopKind::Attitude
            },
            position_participation: f,
        })
        .collect();
    poles.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    let of_loop = |k: LoopKind| -> Vec<[f64; 2]> {
        poles
            .iter()
            .filter(|p| p.loop_kind == k)
            .map(|p| [p.re, p.im])
            .collect()
    };
    let position = LoopFigures::of(&of_loop(LoopKind::Position));
    let attitude = LoopFigures::of(&of_loop(LoopKind::Attitude));

    // The design loops, from the same Jacobian.
    let a_aa = submatrix(&a, &att, &att);
    let attitude_alone = LoopFigures::of(&as_pairs(&eigenvalues(&a_aa)));
    let att_ok = attitude_alone
        .max_real()
        .is_some_and(|r| r < -MARGINAL_RATE);
    let position_alone = if att_ok {
        a_aa.clone().try_inverse().map(|inv| {
            let reduced = submatrix(&a, &pos, &pos)
                - submatrix(&a, &pos, &att) * inv * submatrix(&a, &att, &pos);
            LoopFigures::of(&as_pairs(&eigenvalues(&reduced)))
        })
    } else {
        None
    };
    let bandwidth_ratio = match (
        attitude_alone.slowest_frequency(),
        position_alone.as_ref().and_then(|p| p.slowest_frequency()),
    ) {
        (Some(wa), Some(wp)) if wp > 1e-9 => Some(wa / wp),
        _ => None,
    };

    let (verdict, reason) = judge(
        controller,
        &poles,
        &attitude_alone,
        position_alone.as_ref(),
        bandwidth_ratio,
    );
    Ok(LoopReport {
        about: about.to_string(),
        law: controller.kind,
        gains: controller.gains,
        feedforward: controller.feedforward,
        poles,
        position,
        attitude,
        position_alone,
        attitude_alone,
        bandwidth_ratio,
        verdict,
        reason,
        sampled: None,
        delay_margin_s: None,
        jacobian: a,
        sampled_map: None,
    })
}

/// Why a loop whose attitude gains leave the attitude uncorrected fails, naming them.
fn attitude_not_corrected(controller: &Controller) -> String {
    let g = &controller.gains;
    match controller.kind {
        ControllerKind::Sliding => format!(
            "attitude loop unstable: nothing drives the attitude error to zero; raise λ and K above 0 (λ = {}, K = {})",
            g.lambda, g.k
        ),
        ControllerKind::Pd => format!(
            "attitude loop unstable: nothing drives the attitude error to zero; raise Kp_att and Kd_att above 0 (Kp_att = {}, Kd_att = {})",
            g.kp_att, g.kd_att
        ),
    }
}

fn judge(
    controller: &Controller,
    poles: &[Pole],
    attitude_alone: &LoopFigures,
    position_alone: Option<&LoopFigures>,
    ratio: Option<f64>,
) -> (Verdict, String) {
    let g = &controller.gains;
    let ratio_words = |r: f64| format!("attitude loop {r:.1}× faster than position loop");
    let worst = poles.iter().max_by(|a, b| a.re.total_cmp(&b.re)).copied();
    let Some(worst) = worst else {
        return (Verdict::Unstable, "no poles".into());
    };
    if worst.re > -MARGINAL_RATE {
        let growth = if worst.re > MARGINAL_RATE {
            format!(
                "; pole {} grows an error {:.2}× per second",
                fmt_pole([worst.re, worst.im]),
                worst.re.exp()
            )
        } else {
            format!("; pole {} is not corrected", fmt_pole([worst.re, worst.im]))
        };
        if attitude_alone.max_real().is_none_or(|r| r > -MARGINAL_RATE) {
            return (
                Verdict::Unstable,
                format!("{}{growth}", attitude_not_corrected(controller)),
            );
        }
        if let Some(p) = position_alone
            && p.max_real().is_none_or(|r| r > -MARGINAL_RATE)
        {
            return (
                Verdict::Unstable,
                format!(
                    "position loop unstable even with a perfect attitude loop: needs Kp > 0 and Kd > 0 (Kp = {}, Kd = {}){growth}",
                    g.kp, g.kd
                ),
            );
        }
        let r = ratio.map_or_else(
            || "attitude loop too slow for the position loop".to_string(),
            |r| {
                format!(
                    "attitude loop only {r:.1}× faster than position loop: needs ≥ {RECOMMENDED_RATIO:.0}×"
                )
            },
        );
        return (Verdict::Unstable, format!("{r}{growth}"));
    }
    let least = poles
        .iter()
        .min_by(|a, b| a.damping().total_cmp(&b.damping()))
        .copied()
        .unwrap_or(worst);
    let ratio_note = ratio.map_or(String::new(), |r| {
        if r < RECOMMENDED_RATIO {
            format!(
                "; {} (≥ {RECOMMENDED_RATIO:.0}× recommended)",
                ratio_words(r)
            )
        } else {
            format!("; {}", ratio_words(r))
        }
    });
    let which = match least.loop_kind {
        LoopKind::Position => "position",
        LoopKind::Attitude => "attitude",
    };
    if least.damping() < LIGHT_DAMPING {
        return (
            Verdict::LightlyDamped,
            format!(
                "{which} loop pole {} has damping {:.2} < {LIGHT_DAMPING}: it rings{ratio_note}",
                fmt_pole([least.re, least.im]),
                least.damping()
            ),
        );
    }
    (
        Verdict::Stable,
        format!(
            "every pole in the left half-plane, slowest {} ({:.2} rad/s), least damping {:.2}{ratio_note}",
            fmt_pole([worst.re, worst.im]),
            worst.natural_frequency(),
            least.damping()
        ),
    )
}

/// Analyse a scenario's loop as it flies ([`analyse_flying`], margins included) about hover
/// at the start (`at_s` `None`) or about its reference trajectory at `at_s` seconds.
pub fn analyse_scenario(s: &Scenario, at_s: Option<f64>) -> Result<LoopReport, AnalysisError> {
    let start = Vector3::from(s.mission.start);
    let (reference, about) = match at_s {
        None => (
            FlatOutput::hover(start),
            format!("hover at ({}, {}, {}) m", start.x, start.y, start.z),
        ),
        Some(t) => {
            if !(t.is_finite() && t >= 0.0) {
                return Err(AnalysisError::BadTime(t));
            }
            if s.planner.is_some() {
                return Err(AnalysisError::PlannerReference);
            }
            let traj = s
                .trajectory()
                .map_err(|e| AnalysisError::Scenario(e.to_string()))?;
            (traj.sample(t), format!("the reference at t = {t} s"))
        }
    };
    analyse_flying(s, &reference, &about, true)
}

#[cfg(test)]
mod tests;

//! `squat tune`: derivative-free optimisation of scenario values (gains) with argmin's
//! Nelder–Mead, within bounds, starting from the scenario's values.
//!
//! The objective of a candidate is the mean (or p90) of the metric over the Monte Carlo
//! samples, every candidate flying the same draws (common random numbers, so the objective
//! is a deterministic function of the gains). A candidate with a flight that diverges,
//! collides or cannot be built is infeasible: it scores [`INFEASIBLE`] × (1 + badness),
//! badness growing the earlier its flights fail, so the search climbs out of an unstable
//! start towards gains that fly longer, and any feasible candidate beats every infeasible
//! one. The search runs in box coordinates `u ∈ [0, 1]ⁿ`; points outside the box are
//! scored at the nearest point inside plus a penalty growing with the distance. When the
//! simplex collapses before the budget is spent, it restarts around the best point.

use std::sync::Mutex;

use argmin::core::{CostFunction, Error as ArgminError, Executor};
use argmin::solver::neldermead::NelderMead;

use super::spec::{Grid, GridValue, Spacing, Vary, format_number};
use super::sweep::{StudyPlan, StudyScenario, run_flights, summary_number};

/// Score of an infeasible candidate (before its badness factor): above any metric a
/// feasible flight can have.
pub const INFEASIBLE: f64 = 1e6;

/// What a candidate is scored by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Objective {
    /// Mean of the metric over the samples.
    Mean,
    /// 90th percentile over the samples.
    P90,
}

/// One tuned parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Dotted scenario key.
    pub key: String,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// The scenario's value (clamped into the bounds).
    pub start: f64,
}

/// A tuning problem.
pub struct Problem<'a> {
    /// The scenario.
    pub study: &'a StudyScenario,
    /// Parameters.
    pub params: Vec<Param>,
    /// Monte Carlo.
    pub varies: Vec<Vary>,
    /// Samples per candidate.
    pub samples: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Summary field minimised.
    pub metric: String,
    /// Mean or p90.
    pub objective: Objective,
    /// Stop asking for flights when this turns true.
    pub cancel: &'a (dyn Fn() -> bool + Sync),
}

/// A scored candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Scored {
    /// Parameter values.
    pub x: Vec<f64>,
    /// Objective (≥ [`INFEASIBLE`] when infeasible).
    pub score: f64,
    /// The metric's objective over the samples (even when infeasible), if finite.
    pub metric: Option<f64>,
    /// Fraction of flights that neither diverged nor collided nor failed to build.
    pub feasible_rate: f64,
    /// Fraction that also reached the goal.
    pub success_rate: f64,
}

impl Scored {
    /// All flights feasible.
    pub fn feasible(&self) -> bool {
        self.score < INFEASIBLE
    }
}

impl Problem<'_> {
    /// The `--set` overrides of candidate `x`.
    pub fn sets(&self, x: &[f64]) -> Vec<String> {
        self.params
            .iter()
            .zip(x)
            .map(|(p, v)| format!("{}={}", p.key, format_number(*v)))
            .collect()
    }

    /// Fly candidate `x` over the samples and score it; `None` when cancelled.
    fn score(&self, x: &[f64]) -> Option<Scored> {
        let plan = StudyPlan {
            grids: self
                .params
                .iter()
                .zip(x)
                .map(|(p, v)| Grid {
                    key: p.key.clone(),
                    values: vec![GridValue {
                        text: format_number(*v),
                        num: Some(*v),
                    }],
                    spacing: Spacing::List,
                })
                .collect(),
            varies: self.varies.clone(),
            samples: self.samples,
            seed: self.seed,
        };
        let records = run_flights(self.study, &plan, 0..plan.flights(), self.cancel, &|_| {});
        if records.len() < plan.flights() {
            return None;
        }
        let duration = squat_core::sim::Simulation::new(&self.study.base)
            .map(|s| s.duration_hint())
            .unwrap_or(1.0)
            .max(1e-9);
        let mut badness = 0.0;
        let mut feasible = 0usize;
        let mut success = 0usize;
        let mut values = Vec::new();
        for r in &records {
            match &r.result {
                Ok(s) => {
                    if let Some(v) = summary_number(s, &self.metric) {
                        values.push(v);
                    }
                    if s.diverged {
                        badness += 1.0 - (s.sim_time_s / duration).clamp(0.0, 1.0);
                    } else if s.collided {
                        badness += 0.5;
                    } else {
                        feasible += 1;
                    }
                    success += usize::from(r.success());
                }
                Err(_) => badness += 1.0,
            }
        }
        let n = records.len().max(1) as f64;
        let metric = objective_of(&values, self.objective);
        let score = if feasible == records.len() {
            metric.unwrap_or(INFEASIBLE)
        } else {
            INFEASIBLE * (1.0 + badness / n)
        };
        Some(Scored {
            x: x.to_vec(),
            score,
            metric,
            feasible_rate: feasible as f64 / n,
            success_rate: success as f64 / n,
        })
    }

    fn unit_to_values(&self, u: &[f64]) -> (Vec<f64>, f64) {
        let mut dist2 = 0.0;
        let x = self
            .params
            .iter()
            .zip(u)
            .map(|(p, &ui)| {
                let c = ui.clamp(0.0, 1.0);
                dist2 += (ui - c) * (ui - c);
                p.lo + c * (p.hi - p.lo)
            })
            .collect();
        (x, dist2.sqrt())
    }

    fn values_to_unit(&self, x: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(x)
            .map(|(p, v)| (v - p.lo) / (p.hi - p.lo))
            .collect()
    }
}

fn objective_of(values: &[f64], objective: Objective) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(match objective {
        Objective::Mean => v.iter().sum::<f64>() / v.len() as f64,
        Objective::P90 => {
            let x = 0.9 * (v.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x - x.floor());
            if i + 1 < v.len() {
                v[i] + f * (v[i + 1] - v[i])
            } else {
                v[i]
            }
        }
    })
}

/// The search's state shared with argmin's cost function.
struct Search<'a, 'b> {
    problem: &'b Problem<'a>,
    budget: usize,
    state: Mutex<SearchState>,
}

#[derive(Default)]
struct SearchState {
    evaluations: usize,
    best: Option<Scored>,
    cancelled: bool,
}

impl CostFunction for Search<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> Result<f64, ArgminError> {
        {
            let st = self
                .state
                .lock()
                .map_err(|_| ArgminError::msg("poisoned"))?;
            // No error here: argmin unwraps the costs of the first simplex. A spent budget
            // or a cancel scores every further point +∞ (never the best), and the run ends
            // at its iteration limit without flying anything more.
            if st.evaluations >= self.budget || st.cancelled {
                return Ok(f64::INFINITY);
            }
        }
        let (x, dist) = self.problem.unit_to_values(u);
        let Some(scored) = self.problem.score(&x) else {
            if let Ok(mut st) = self.state.lock() {
                st.cancelled = true;
            }
            return Ok(f64::INFINITY);
        };
        let mut st = self
            .state
            .lock()
            .map_err(|_| ArgminError::msg("poisoned"))?;
        st.evaluations += 1;
        let value = scored.score + (1.0 + scored.score.abs()) * 10.0 * dist;
        if st.best.as_ref().is_none_or(|b| scored.score < b.score) {
            st.best = Some(scored);
        }
        Ok(value)
    }
}

/// How a tuning ended.
#[derive(Clone, Debug)]
pub struct TuneResult {
    /// The start, scored.
    pub start: Scored,
    /// The best candidate found.
    pub best: Scored,
    /// Objective evaluations spent (each flies `samples` flights).
    pub evaluations: usize,
    /// Nelder–Mead runs (1 + restarts).
    pub runs: usize,
    /// Stopped by Ctrl-C.
    pub cancelled: bool,
}

/// Minimise the objective within `budget` evaluations. `None` only when cancelled before
/// the start was scored.
pub fn tune(problem: &Problem<'_>, budget: usize) -> Option<TuneResult> {
    let x0: Vec<f64> = problem.params.iter().map(|p| p.start).collect();
    let start = problem.score(&x0)?;
    let search = Search {
        problem,
        budget: budget.saturating_sub(1),
        state: Mutex::new(SearchState {
            evaluations: 0,
            best: Some(start.clone()),
            cancelled: false,
        }),
    };
    let n = problem.params.len();
    let mut step = 0.2;
    let mut runs = 0;
    loop {
        let (evals, best, cancelled) = {
            let st = search.state.lock().ok()?;
            (st.evaluations, st.best.clone()?, st.cancelled)
        };
        // A run starts only with the budget for its first simplex (n + 1 points).
        if cancelled || evals + n + 1 > search.budget || step < 1e-4 {
            break;
        }
        let u0 = problem.values_to_unit(&best.x);
        let mut simplex = vec![u0.clone()];
        for i in 0..n {
            let mut u = u0.clone();
            u[i] = if u[i] + step <= 1.0 {
                u[i] + step
            } else {
                u[i] - step
            };
            simplex.push(u);
        }
        let Ok(solver) = NelderMead::new(simplex).with_sd_tolerance(1e-12) else {
            break;
        };
        runs += 1;
        let before = best.score;
        let _ = Executor::new(&search, solver)
            .configure(|s| s.max_iters(search.budget as u64))
            .run();
        let after = search.state.lock().ok()?.best.clone()?.score;
        // A restart that found nothing better searches a smaller neighbourhood next.
        if after >= before {
            step *= 0.5;
        }
    }
    let st = search.state.into_inner().ok()?;
    Some(TuneResult {
        start,
        best: st.best?,
        evaluations: st.evaluations + 1,
        runs,
        cancelled: st.cancelled,
    })
}

impl CostFunction for &Search<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> Result<f64, ArgminError> {
        (*self).cost(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objectives() {
        assert_eq!(
            objective_of(&[1.0, 3.0, f64::NAN], Objective::Mean),
            Some(2.0)
        );
        let p90 = objective_of(
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0],
            Objective::P90,
        );
        assert_eq!(p90, Some(10.0));
        assert_eq!(objective_of(&[], Objective::Mean), None);
    }
}

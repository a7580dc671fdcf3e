//! `squat tune`: its flags, the checks before any flight and the tuning run.

use super::sweep_cmd::check_metric;
use super::*;

/// `squat tune`.
#[derive(Args, Clone, Debug)]
pub struct TuneArgs {
    #[command(flatten)]
    pub scenario: StudyScenarioArgs,
    /// The scenario keys to tune, comma-separated, e.g.
    /// `controller.kp,controller.kd,controller.lambda,controller.k`.
    #[arg(long, value_name = "KEYS", value_delimiter = ',', required = true)]
    pub params: Vec<String>,
    /// Bounds of a parameter, `KEY=lo..hi` (default: the scenario's value ÷ 10 to × 10).
    /// May be repeated.
    #[arg(long = "bounds", value_name = "KEY=LO..HI")]
    pub bounds: Vec<String>,
    /// Objective evaluations at most (each flies `--samples` flights).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 300,
        allow_negative_numbers = true
    )]
    pub budget: usize,
    #[command(flatten)]
    pub monte_carlo: MonteCarloArgs,
    /// The summary field minimised.
    #[arg(long, value_name = "FIELD", default_value = "rms_position_error_m")]
    pub metric: String,
    /// Minimise the mean of the metric over the samples, or its 90th percentile.
    #[arg(long, value_enum, default_value = "mean")]
    pub objective: crate::tune::Objective,
    /// The scenario with the tuned values, as TOML that `squat run` flies.
    #[arg(long, value_name = "FILE", default_value = "tuned.toml")]
    pub out: PathBuf,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

fn parse_bounds(arg: &str) -> Result<(String, f64, f64), String> {
    let (key, range) = arg
        .split_once('=')
        .ok_or_else(|| format!("--bounds {arg}: expected KEY=lo..hi"))?;
    let (lo, hi) = range
        .split_once("..")
        .ok_or_else(|| format!("--bounds {arg}: expected KEY=lo..hi"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("--bounds {arg}: `{}` is not a finite number", t.trim()))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    if lo >= hi {
        return Err(format!("--bounds {arg}: {lo} must be below {hi}"));
    }
    Ok((key.trim().to_string(), lo, hi))
}

/// `squat tune`.
pub fn tune(args: &TuneArgs) -> Result<(), CliError> {
    use crate::tune::Problem;
    let bad = CliError::Input;
    // The output is reserved before any flight: refused with exit 2 when it cannot be
    // written or names the scenario being tuned.
    let mut staging = squat_core::util::Staging::new();
    staging
        .inputs([args.scenario.scenario.as_path()])
        .map_err(|f| bad(f.message))?;
    let out_tmp = staging
        .output("--out", &args.out)
        .map_err(|f| bad(f.message))?;
    check_sizes(args)?;
    let bounds = checked_bounds(args)?;
    let varies = args.monte_carlo.varies()?;
    let study = args.scenario.load()?;
    let params = tuned_params(args, &study, &bounds)?;
    let plan = StudyPlan {
        grids: Vec::new(),
        varies: varies.clone(),
        samples: args.monte_carlo.samples,
        seed: args.monte_carlo.seed,
    };
    plan.check(&study).map_err(bad)?;
    let columns = summary_columns(&study, false).map_err(bad)?;
    check_metric(&study, &columns, &args.metric)?;
    squat_core::util::install_interrupt_handler();
    let problem = Problem {
        study: &study,
        params,
        varies,
        samples: args.monte_carlo.samples,
        seed: args.monte_carlo.seed,
        metric: args.metric.clone(),
        objective: args.objective,
        cancel: &squat_core::util::interrupted,
    };
    let t0 = Instant::now();
    let Some(result) = crate::tune::tune(&problem, args.budget) else {
        return Err(CliError::Interrupted(
            "before the start was scored; nothing written".into(),
        ));
    };
    if !args.quiet {
        print_result(args, &problem, &result, t0)?;
    }
    if !result.best.feasible() {
        if result.cancelled {
            return Err(CliError::Interrupted(format!(
                "stopped after {} evaluations, none feasible; nothing written",
                result.evaluations
            )));
        }
        return Err(CliError::Failed(format!(
            "no feasible values found within the bounds in {} evaluations; nothing written",
            result.evaluations
        )));
    }
    let text = tuned_toml(args, &problem, &result)?;
    // Written after an interrupt too: the best values so far are the point of stopping.
    squat_core::util::write_file_even_if_interrupted(&out_tmp, |w| w.write_all(text.as_bytes()))
        .and_then(|()| staging.commit_even_if_interrupted())
        .map_err(|e| CliError::Failed(format!("{}: cannot write: {e}", args.out.display())))?;
    if !args.quiet {
        squat_core::util::print_out(&format!(
            "wrote {} (squat run {} flies it)\n",
            args.out.display(),
            args.out.display()
        ))
        .map_err(|f| CliError::Failed(f.message))?;
    }
    if result.cancelled {
        return Err(CliError::Interrupted(format!(
            "stopped after {} evaluations; wrote the best so far to {}",
            result.evaluations,
            args.out.display()
        )));
    }
    Ok(())
}

/// The number of parameters, the budget and the flights they make, each within its limit.
fn check_sizes(args: &TuneArgs) -> Result<(), CliError> {
    use crate::limits::{MAX_FLIGHTS, MAX_TUNE_BUDGET, MAX_TUNE_PARAMS};
    let bad = CliError::Input;
    if args.params.is_empty() || args.params.len() > MAX_TUNE_PARAMS {
        return Err(bad(format!(
            "--params: give 1–{MAX_TUNE_PARAMS} keys, got {}",
            args.params.len()
        )));
    }
    if args.budget < args.params.len() + 2 || args.budget > MAX_TUNE_BUDGET {
        return Err(bad(format!(
            "--budget {}: must lie in {}–{MAX_TUNE_BUDGET} (parameters + 2 at least)",
            args.budget,
            args.params.len() + 2
        )));
    }
    if args.budget.saturating_mul(args.monte_carlo.samples) > MAX_FLIGHTS {
        return Err(bad(format!(
            "--budget {} × --samples {} is more than {MAX_FLIGHTS} flights",
            args.budget, args.monte_carlo.samples
        )));
    }
    Ok(())
}

/// `--bounds`, parsed, each naming one of `--params` once.
fn checked_bounds(args: &TuneArgs) -> Result<Vec<(String, f64, f64)>, CliError> {
    let bad = CliError::Input;
    let bounds = args
        .bounds
        .iter()
        .map(|b| parse_bounds(b))
        .collect::<Result<Vec<_>, _>>()
        .map_err(bad)?;
    // `--params 'a, b'`: the keys with the spaces around them trimmed.
    let keys: Vec<&str> = args.params.iter().map(|k| k.trim()).collect();
    if let Some((k, _, _)) = bounds.iter().find(|(k, _, _)| !keys.contains(&k.as_str())) {
        return Err(bad(format!("--bounds {k}: `{k}` is not one of --params")));
    }
    for (i, (k, _, _)) in bounds.iter().enumerate() {
        if bounds[..i].iter().any(|(other, _, _)| other == k) {
            return Err(bad(format!(
                "--bounds {k}: given twice; give one --bounds per parameter"
            )));
        }
    }
    Ok(bounds)
}

/// The tuned parameters: each of `--params` a real number of the scenario, within its
/// bounds (given, or the scenario's value ÷ 10 to × 10), both ends of which build.
fn tuned_params(
    args: &TuneArgs,
    study: &StudyScenario,
    bounds: &[(String, f64, f64)],
) -> Result<Vec<crate::tune::Param>, CliError> {
    use crate::tune::Param;
    let bad = CliError::Input;
    let mut params = Vec::new();
    for key in &args.params {
        let key = key.trim().to_string();
        if params.iter().any(|p: &Param| p.key == key) {
            return Err(bad(format!("--params: `{key}` is given twice")));
        }
        let value = study.number_at(&key).ok_or_else(|| {
            bad(format!(
                "--params {key}: not a number in the scenario (tune numeric keys such as controller.kp)"
            ))
        })?;
        if study.key_kind(&key) == crate::sweep::KeyKind::Integer {
            return Err(bad(format!(
                "--params {key}: holds whole numbers; sweep it instead"
            )));
        }
        let (lo, hi) = match bounds.iter().find(|(k, _, _)| *k == key) {
            Some((_, lo, hi)) => (*lo, *hi),
            None if value > 0.0 => (value / 10.0, value * 10.0),
            None => {
                return Err(bad(format!(
                    "--params {key}: its value is {value}; give --bounds {key}=lo..hi"
                )));
            }
        };
        for v in [lo, hi] {
            study
                .build(&[format!("{key}={}", crate::spec::format_number(v))])
                .map_err(|e| bad(format!("--bounds {key}={lo}..{hi}: {e}")))?;
        }
        params.push(Param {
            key,
            lo,
            hi,
            start: value.clamp(lo, hi),
        });
    }
    Ok(params)
}

/// The start, the result and what it took, on standard output.
fn print_result(
    args: &TuneArgs,
    problem: &crate::tune::Problem<'_>,
    result: &crate::tune::TuneResult,
    t0: Instant,
) -> Result<(), CliError> {
    let describe = |s: &crate::tune::Scored| {
        let values: Vec<String> = problem
            .params
            .iter()
            .zip(&s.x)
            .map(|(p, v)| format!("{}={}", p.key, crate::spec::format_number(*v)))
            .collect();
        format!(
            "{}\n  {:?} {} {}; feasible {:.0} %, success {:.0} %",
            values.join(" "),
            args.objective,
            args.metric,
            s.metric.map_or("—".to_string(), |m| format!("{m:.4e}")),
            100.0 * s.feasible_rate,
            100.0 * s.success_rate
        )
    };
    let infeasible = |s: &crate::tune::Scored| if s.feasible() { "" } else { " (infeasible)" };
    let text = format!(
        "start:  {}{}\nresult: {}{}\n{} evaluations × {} sample(s) in {:.2} s ({} Nelder–Mead run(s))\n",
        describe(&result.start),
        infeasible(&result.start),
        describe(&result.best),
        infeasible(&result.best),
        result.evaluations,
        args.monte_carlo.samples,
        t0.elapsed().as_secs_f64(),
        result.runs
    );
    squat_core::util::print_out(&text).map_err(|f| CliError::Failed(f.message))
}

/// The scenario with the best values, as TOML under a comment saying where it came from,
/// checked to reload with the gains that were scored.
fn tuned_toml(
    args: &TuneArgs,
    problem: &crate::tune::Problem<'_>,
    result: &crate::tune::TuneResult,
) -> Result<String, CliError> {
    let study = problem.study;
    let scenario = study
        .build(&problem.sets(&result.best.x))
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let mut text = format!(
        "# Tuned by `squat tune` ({:?} {} = {:.6e} over {} sample(s)) from {}.\n",
        args.objective,
        args.metric,
        result.best.metric.unwrap_or(f64::NAN),
        args.monte_carlo.samples,
        study.base.origin
    );
    text.push_str(
        &scenario
            .to_toml()
            .map_err(|e| CliError::Failed(e.to_string()))?,
    );
    // What is written must load as what was scored.
    let reloaded =
        squat_core::scenario::Scenario::from_toml(&text, &args.out.display().to_string(), &[])
            .map_err(|e| CliError::Failed(format!("tuned scenario does not reload: {e}")))?;
    if reloaded.controller != scenario.controller {
        return Err(CliError::Failed(
            "tuned scenario does not reload its gains".into(),
        ));
    }
    Ok(text)
}

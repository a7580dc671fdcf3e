//! The command lines of `squat sweep`, `squat tune` and `squat plot`: flags, checks before
//! any work, and exit statuses (2 bad input, 1 failure after work started, 130 interrupted).

mod sweep_cmd;
mod tune_cmd;

pub use sweep_cmd::{PreparedSweep, SweepArgs, SweepReport, prepare_sweep, sweep};
pub use tune_cmd::{TuneArgs, tune};

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::figure::{FigureSize, Format, plot_sweep};
use crate::limits::MAX_SHARDS;
use crate::resummary::read_study_csv;
use crate::spec::{Grid, Vary};
use crate::sweep::{
    FlightRecord, Outcome, PointStats, Reduced, StudyPlan, StudyScenario, best_point,
    outcome_stats, run_flights, summary_columns, write_csv,
};
use crate::table::markdown;

/// How a study command ended.
#[derive(Debug)]
pub enum CliError {
    /// Bad flags or input, found before any work: exit status 2.
    Input(String),
    /// A failure after work started (an output that cannot be written): exit status 1.
    Failed(String),
    /// Ctrl-C: what was finished has been written; exit status 130.
    Interrupted(String),
}

/// Print the error (if any) and give the exit status.
pub fn exit_code(result: Result<(), CliError>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::Input(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(CliError::Failed(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
        Err(CliError::Interrupted(e)) => {
            eprintln!("interrupted: {e}");
            ExitCode::from(130)
        }
    }
}

/// The scenario options every study shares with `squat run`.
#[derive(Args, Clone, Debug)]
pub struct StudyScenarioArgs {
    /// Scenario file (TOML), or the name of a built-in scenario (`warehouse`, `forest`, …).
    #[arg(value_name = "SCENARIO")]
    pub scenario: PathBuf,
    /// Override a scenario key by its dotted path, e.g. `--set controller.kp=100`.
    /// May be repeated; applied in order, after any preset.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Apply a named gain preset (see `squat presets`).
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
}

impl StudyScenarioArgs {
    /// The scenario itself, as `squat run` and `squat analyse` load it.
    pub fn load_scenario(&self) -> Result<squat_core::scenario::Scenario, String> {
        squat_core::util::check_regular_input("scenario", &self.scenario).map_err(|f| f.message)?;
        let sets = squat_core::scenario::overrides_with_preset(self.preset.as_deref(), &self.sets)?;
        squat_core::scenario::Scenario::load(&self.scenario, &sets).map_err(|e| e.to_string())
    }

    /// Load as `squat run` does, for a study.
    pub fn load(&self) -> Result<StudyScenario, CliError> {
        squat_core::util::check_regular_input("scenario", &self.scenario)
            .map_err(|f| CliError::Input(f.message))?;
        StudyScenario::load(&self.scenario, self.preset.as_deref(), &self.sets)
            .map_err(CliError::Input)
    }
}

/// The Monte Carlo options shared by `squat sweep` and `squat tune`.
#[derive(Args, Clone, Debug)]
pub struct MonteCarloArgs {
    /// Draw a scenario key from a distribution for every sample: `KEY=uniform(a,b)`,
    /// `KEY=normal(mean,sd)`, `KEY=choice(x,y,…)`; vectors for vector keys, e.g.
    /// `'sim.wind=normal([0,0,0],[0.3,0.3,0.1])'`. May be repeated.
    #[arg(long = "vary", value_name = "KEY=DIST")]
    pub varies: Vec<String>,
    /// Monte Carlo samples per grid point (per evaluation for `tune`).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1,
        allow_negative_numbers = true
    )]
    pub samples: usize,
    /// Seed of the Monte Carlo draws: sample s of every grid point draws the same values,
    /// from (seed, s) alone.
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0,
        allow_negative_numbers = true
    )]
    pub seed: u64,
}

impl MonteCarloArgs {
    /// The parsed `--vary` flags.
    pub fn varies(&self) -> Result<Vec<Vary>, CliError> {
        self.varies
            .iter()
            .map(|a| Vary::parse(a).map_err(|e| CliError::Input(format!("--vary {a}: {e}"))))
            .collect()
    }
}

/// Parse `K/N` with 1 ≤ K ≤ N ≤ [`MAX_SHARDS`].
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("`{s}`: expected K/N, e.g. 3/8"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("`{k}` is not a shard number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("`{n}` is not a number of shards"))?;
    if n == 0 || n > MAX_SHARDS || k == 0 || k > n {
        return Err(format!(
            "{k}/{n}: need 1 ≤ K ≤ N ≤ {MAX_SHARDS} (shards are numbered from 1)"
        ));
    }
    Ok((k, n))
}

/// A progress bar on stderr with rate and ETA (hidden when `quiet` or not a terminal).
pub fn progress(len: usize, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len as u64);
    let style = ProgressStyle::with_template(&format!(
        "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what} ({{per_sec}}, ETA {{eta}})"
    ))
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    pb.set_style(style);
    pb
}

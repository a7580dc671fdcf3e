//! `squat analyse SCENARIO [--preset NAME] [--set K=V] [--at T] [--json FILE]`: the loop
//! analysis of a scenario's controller, printed and optionally written as JSON.
//!
//! Exit status: 0 done, 2 bad input (scenario, flags, an output that cannot be written or
//! names the scenario), 1 when the analysis or the JSON write fails after it started, 130
//! interrupted. The JSON file is reserved before the analysis and written atomically.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;

use squat_core::analysis::analyse_scenario;
use squat_core::util::Staging;
use squat_study::cli::StudyScenarioArgs;

/// Flags of `squat analyse`.
#[derive(Args, Clone, Debug)]
pub struct AnalyseArgs {
    /// The scenario, its `--set` lines and preset, as `squat run` takes them.
    #[command(flatten)]
    pub scenario: StudyScenarioArgs,
    /// Linearise about the reference trajectory at this time, s (default: hover at the
    /// start).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub at: Option<f64>,
    /// Also write the report as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Run `squat analyse`; returns the process exit status.
pub fn main(args: &AnalyseArgs) -> ExitCode {
    let scenario = match args.scenario.load_scenario() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(t) = args.at {
        if !(t.is_finite() && t >= 0.0) {
            eprintln!("error: --at {t}: must be a finite time ≥ 0 s");
            return ExitCode::from(2);
        }
        // A planner's reference is not known before it flies (analyse_scenario refuses it).
        if scenario.planner.is_none()
            && let Ok(traj) = scenario.trajectory()
            && t > traj.duration()
        {
            eprintln!(
                "error: --at {t}: past the end of the reference trajectory ({} s)",
                traj.duration()
            );
            return ExitCode::from(2);
        }
    }
    // The report is reserved before the analysis: refused (exit 2) when it cannot be
    // written or names the scenario.
    let mut staging = Staging::new();
    let json_tmp = match staging
        .inputs([args.scenario.scenario.as_path()])
        .and_then(|()| {
            args.json
                .as_ref()
                .map(|p| staging.output("--json", p))
                .transpose()
        }) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    squat_core::util::install_interrupt_handler();
    let t0 = Instant::now();
    // The analysis runs on its own thread so that a signal ends the command within
    // milliseconds (the analysis has no loop that polls): `staging` is dropped on the way
    // out, which removes the reserved report's temporary.
    let worker = {
        let (scenario, at) = (scenario.clone(), args.at);
        std::thread::spawn(move || analyse_scenario(&scenario, at))
    };
    while !worker.is_finished() {
        if squat_core::util::interrupted() {
            eprintln!("error: interrupted; nothing written");
            drop(staging);
            return ExitCode::from(squat_core::util::EXIT_INTERRUPTED);
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let analysed = worker
        .join()
        .unwrap_or_else(|p| std::panic::resume_unwind(p));
    if squat_core::util::interrupted() {
        eprintln!("error: interrupted; nothing written");
        return ExitCode::from(squat_core::util::EXIT_INTERRUPTED);
    }
    let report = match analysed {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(match e {
                squat_core::analysis::AnalysisError::PlannerReference
                | squat_core::analysis::AnalysisError::BadTime(_) => 2,
                _ => 1,
            });
        }
    };
    let elapsed = t0.elapsed().as_secs_f64();
    if !args.quiet {
        let text = format!(
            "scenario                {}\n{}analysis time           {:.3} ms\n",
            scenario.name,
            report.human(),
            elapsed * 1e3
        );
        if let Err(f) = squat_core::util::print_out(&text) {
            eprintln!("error: {}", f.message);
            return ExitCode::from(1);
        }
    }
    if let (Some(path), Some(tmp)) = (&args.json, &json_tmp) {
        let written = serde_json::to_string_pretty(&report)
            .map_err(|e| e.to_string())
            .and_then(|json| {
                squat_core::util::write_file(tmp, |w| w.write_all(json.as_bytes()))
                    .map_err(|e| e.to_string())
            });
        if let Err(e) = written {
            eprintln!("error: {}: cannot write the report: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    if let Err(e) = staging.commit() {
        eprintln!("error: {e}");
        return ExitCode::from(if squat_core::util::interrupted() {
            130
        } else {
            1
        });
    }
    ExitCode::SUCCESS
}

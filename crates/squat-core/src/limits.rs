//! Limits on every input that sets an amount of work or memory.
//!
//! Each [`Limit`] caps one amount a command would do or hold (controller steps of a flight,
//! cells of the guidance grid, frames of an animation, …). Inputs are checked against
//! these *before* any work starts: scenario loading ([`crate::scenario::Scenario::validate`])
//! and the command-line hosts compute the amount each input asks for, in `f64` so that
//! nothing overflows, and refuse it with the key, the value and the limit (exit status 2).
//!
//! The table [`ALL`] is the one place the limits are written down; the README's table is
//! generated from it ([`markdown_table`], kept in step by a test). To add a limit, define a
//! `pub const` [`Limit`] here, add it to [`ALL`], and call [`Limit::check`] where the input
//! is read.
//!
//! The values are sized so that an input at a limit still finishes in about a minute or
//! less on a laptop core and holds well under 1 GiB; the figures in each `why` were
//! measured on the 2-core build machine.

use std::fmt;

/// One limit: what it counts, its maximum, which inputs set the amount, and why this value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// Name used in messages and in the README (`controller steps per flight`).
    pub name: &'static str,
    /// Largest accepted amount.
    pub max: u64,
    /// The inputs that set the amount, and how.
    pub set_by: &'static str,
    /// What an amount at the limit costs, and why the limit sits there.
    pub why: &'static str,
}

/// A value refused by a [`Limit`].
#[derive(Clone, Debug, PartialEq)]
pub struct LimitError {
    /// The input (scenario key or command-line flag) that set the amount.
    pub key: String,
    /// The input's value as the user wrote it (or as it was derived).
    pub value: String,
    /// The amount that value asks for (may be non-finite or astronomically large).
    pub amount: f64,
    /// The limit it breaks.
    pub limit: Limit,
}

impl fmt::Display for LimitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}` {}", self.key, self.detail())
    }
}

impl std::error::Error for LimitError {}

impl LimitError {
    /// The message without the key: `= VALUE asks for AMOUNT WHAT, over the limit of MAX`.
    pub fn detail(&self) -> String {
        format!(
            "= {} asks for {} {}, over the limit of {} (README: Limits)",
            self.value,
            format_amount(self.amount),
            self.limit.name,
            self.limit.max,
        )
    }

    /// As the `(key, message)` pair of scenario validation.
    pub fn into_key_message(self) -> (String, String) {
        let message = self.detail();
        (self.key, message)
    }
}

/// A value for a message: plain when that is short, else in scientific form (`1e-12`).
pub fn number(x: f64) -> String {
    let plain = format!("{x}");
    if plain.len() > 12 {
        format!("{x:e}")
    } else {
        plain
    }
}

/// An amount for a message: integers as integers, huge or odd values in scientific form.
fn format_amount(x: f64) -> String {
    if (0.0..1e15).contains(&x) && x.fract() == 0.0 {
        format!("{}", x as u64)
    } else if x.is_finite() {
        format!("{x:.3e}")
    } else {
        format!("{x}")
    }
}

impl Limit {
    /// `Ok` when `amount` (what `key = value` asks for) is at most the limit; NaN and
    /// infinities are refused.
    pub fn check(
        &self,
        key: &str,
        value: impl fmt::Display,
        amount: f64,
    ) -> Result<(), LimitError> {
        if amount <= self.max as f64 {
            Ok(())
        } else {
            Err(LimitError {
                key: key.to_string(),
                value: value.to_string(),
                amount,
                limit: *self,
            })
        }
    }
}

/// Controller steps of one flight: `duration × controller_rate_hz`.
pub const CONTROLLER_STEPS: Limit = Limit {
    name: "controller steps per flight",
    max: 20_000_000,
    set_by: "sim.duration (or the trajectory's duration + sim.settle) × sim.controller_rate_hz",
    why: "20 000 s of flight at 1 kHz: the warehouse took 2.6 µs a step at load 8 (about 50 s), 6 MB whatever the length when only the summary is kept",
};

/// Plant integration steps per controller step: `(1 / controller_rate_hz) / dt`.
pub const PLANT_SUBSTEPS: Limit = Limit {
    name: "plant steps per controller step",
    max: 1_000,
    set_by: "(1 / sim.controller_rate_hz) / sim.dt",
    why: "a controller slower than 1000 plant steps holds its command for so long that the flight is not a control loop any more",
};

/// Plant integration steps of one flight: controller steps × substeps.
pub const PLANT_STEPS: Limit = Limit {
    name: "plant steps per flight",
    max: 100_000_000,
    set_by: "flight duration / sim.dt",
    why: "RK4 plant steps took 0.18 µs at load 8: about 18 s",
};

/// Controller steps kept as telemetry (`squat run --csv`, `squat render`, the GUI).
pub const RECORDED_STEPS: Limit = Limit {
    name: "recorded controller steps",
    max: 500_000,
    set_by: "flight duration × sim.controller_rate_hz, when every step is kept (--csv, render, gui)",
    why: "500 s at 1 kHz; measured 350 bytes of memory and 1.2 kB of CSV a step: 175 MB held, a 600 MB CSV",
};

/// Obstacles of a world: the listed ones plus the random forest's.
pub const OBSTACLES: Limit = Limit {
    name: "obstacles",
    max: 2_000,
    set_by: "[[obstacles]] entries + world.random_forest.count + world.poisson_forest's expected trees (× 2 with canopies) + 5 × world.pockets.count",
    why: "every step measures the clearance to each, the planner senses each: 2000 small ones on the forest took 4.4 ms a controller step at load 10, 10 000 took 94 s for 60 s of flight",
};

/// Expected trees of a Poisson forest (`[world.poisson_forest]`): its mean count.
pub const FOREST_TREES: Limit = Limit {
    name: "expected Poisson-forest trees",
    max: 900,
    set_by: "world.poisson_forest.density_per_m2 × its area (x and y extents of area_min..area_max)",
    why: "each tree is an obstacle, two with a canopy: 900 trees with canopies and a few listed obstacles stay under the 2000 obstacles (a draw is Poisson, and at most twice the limit is drawn)",
};

/// Pockets of a world (`[world.pockets]`).
pub const POCKETS: Limit = Limit {
    name: "pockets",
    max: 200,
    set_by: "world.pockets.count",
    why: "five plates (obstacles) a pocket: 200 pockets are 1000 obstacles, half the obstacle limit",
};

/// `--set` overrides of one command.
pub const OVERRIDES: Limit = Limit {
    name: "--set overrides",
    max: 1_000,
    set_by: "the number of --set KEY=VALUE (and a preset's)",
    why: "each is applied to the whole tree; an error is traced to its override by re-reading the tree after each",
};

/// Waypoints of a mission.
pub const WAYPOINTS: Limit = Limit {
    name: "waypoints",
    max: 1_000,
    set_by: "mission.waypoints",
    why: "one polynomial segment per waypoint; see also the minimum-snap limit",
};

/// Segments of a minimum-snap trajectory (solved by one dense KKT system of about 16 rows
/// per segment).
pub const MIN_SNAP_SEGMENTS: Limit = Limit {
    name: "minimum-snap segments",
    max: 100,
    set_by: "mission.waypoints + 1, with trajectory.kind = \"min_snap\"",
    why: "the dense KKT solve grows as the cube of the segments: 100 segments took 3.8 s at load 8 (50: 0.5 s)",
};

/// Cells of the planner's guidance grid.
pub const GUIDANCE_CELLS: Limit = Limit {
    name: "guidance grid cells",
    max: 2_000_000,
    set_by: "world bounds / planner.guidance_cell_m, cells per axis multiplied",
    why: "about 20 bytes a cell, and 25 more kept per thread for the A* search, which may visit all: the trap with 1.7 million cells (0.16 m) flew in 1.5 s, 32 MB",
};

/// Controller periods of command delay (the latency's delay line, and the states it adds to
/// the discrete loop analysis).
pub const LATENCY_PERIODS: Limit = Limit {
    name: "latency in controller periods",
    max: 25,
    set_by: "sensors.latency_s × sim.controller_rate_hz",
    why: "each period of delay holds one command in the flight and adds four states to the sampled loop that `squat analyse` linearises (its modal split costs O(n³) per pole): 25 periods (50 ms at 500 Hz, 134 states on the Crazyflie) analyse in about 5 s",
};

/// Controller periods after which the sensor schedule repeats (the loop analysis
/// linearises each of them).
pub const SCHEDULE_PERIODS: Limit = Limit {
    name: "sensor schedule in controller periods",
    max: 100,
    set_by: "lcm of the controller, sensors.imu_rate_hz and sensors.position_rate_hz periods (in sim.dt steps) / the controller period",
    why: "`squat analyse` takes one Jacobian per period of the schedule, each 2 n + 8 flights of one period: the Crazyflie's 5 periods (n = 42) take 0.1 s",
};

/// Knots of one MPC plan.
pub const PLANNER_STEPS: Limit = Limit {
    name: "planner steps per plan",
    max: 200,
    set_by: "planner.steps",
    why: "one QP of about 15 variables per step at every replan: 200 steps took a median 33 ms a replan on the forest",
};

/// Sub-knot collision checks per step of a plan.
pub const SUBKNOT_SAMPLES: Limit = Limit {
    name: "sub-knot samples per plan step",
    max: 100,
    set_by: "planner.subknot_samples",
    why: "every sample is checked against every known obstacle at every SCP iteration",
};

/// Sub-knot collision checks of one plan: steps × samples.
pub const SUBKNOT_POINTS: Limit = Limit {
    name: "sub-knot points per plan",
    max: 4_000,
    set_by: "planner.steps × planner.subknot_samples",
    why: "every point is checked against every known obstacle at every SCP iteration",
};

/// Replans of one flight.
pub const REPLANS: Limit = Limit {
    name: "replans per flight",
    max: 5_000,
    set_by: "flight duration / planner.replan_period_s",
    why: "the forest's replans took a median 8.6 ms, p90 19 ms (load 8): about 45 s to 2 minutes of solving",
};

/// Iterations of the planner's outer loops (SCP, SQP).
pub const PLANNER_ITERATIONS: Limit = Limit {
    name: "QPs per replan",
    max: 100,
    set_by: "planner.scp_max_iterations, planner.sqp_max_iterations, planner.sqp_first_iterations, planner.sqp_stuck_iterations",
    why: "each is one QP solve",
};

/// Interior-point iterations of one QP.
pub const SOLVER_ITERATIONS: Limit = Limit {
    name: "interior-point iterations per QP",
    max: 10_000,
    set_by: "planner.solver_max_iterations",
    why: "converged solves take 5–30",
};

/// RK4 steps per horizon step of the quadrotor prediction model.
pub const MODEL_SUBSTEPS: Limit = Limit {
    name: "model RK4 steps per plan step",
    max: 100,
    set_by: "planner.model_substeps",
    why: "each carries its Jacobians through the SQP",
};

/// Frames of one animation.
pub const FRAMES: Limit = Limit {
    name: "frames per animation",
    max: 20_000,
    set_by: "squat render --duration (or the flight's duration) × --fps",
    why: "11 minutes at 30 FPS; 20–50 ms a frame to render: up to about 15 minutes",
};

/// Pixels of one rendered frame.
pub const FRAME_PIXELS: Limit = Limit {
    name: "pixels per frame",
    max: 8192 * 8192,
    set_by: "squat render --size W×H (each side at most 8192)",
    why: "an 8192 × 8192 still held 3.0 GB (4× MSAA colour and depth, read-back) for 17 s; animations queue at most 2 batches of 256 MiB of frames",
};

/// Monte-Carlo samples of one command.
pub const MC_SAMPLES: Limit = Limit {
    name: "Monte-Carlo samples",
    max: 10_000,
    set_by: "`--samples` of squat sweep and squat tune (per grid point / per evaluation)",
    why: "each sample is a whole flight",
};

/// Flights of one sweep or tuning run.
pub const SWEEP_FLIGHTS: Limit = Limit {
    name: "flights per sweep",
    max: 100_000,
    set_by: "squat sweep: grid points × --samples; squat tune: --budget × --samples",
    why: "each is a whole flight",
};

/// Bytes of a storyboard file.
pub const STORYBOARD_BYTES: Limit = Limit {
    name: "bytes of a storyboard file",
    max: 4 << 20,
    set_by: "the storyboard given to squat render or squat gui (a FIFO or other non-regular file is read up to this many bytes)",
    why: "as a scenario file: 64 acts of 1000 events are far smaller; the TOML is parsed whole",
};

/// Every limit, in the order of the README's table.
pub const ALL: &[Limit] = &[
    CONTROLLER_STEPS,
    PLANT_SUBSTEPS,
    PLANT_STEPS,
    RECORDED_STEPS,
    OBSTACLES,
    FOREST_TREES,
    POCKETS,
    OVERRIDES,
    WAYPOINTS,
    MIN_SNAP_SEGMENTS,
    GUIDANCE_CELLS,
    LATENCY_PERIODS,
    SCHEDULE_PERIODS,
    PLANNER_STEPS,
    SUBKNOT_SAMPLES,
    SUBKNOT_POINTS,
    REPLANS,
    PLANNER_ITERATIONS,
    SOLVER_ITERATIONS,
    MODEL_SUBSTEPS,
    FRAMES,
    FRAME_PIXELS,
    MC_SAMPLES,
    SWEEP_FLIGHTS,
    STORYBOARD_BYTES,
];

/// The limits as a Markdown table (what the README shows).
pub fn markdown_table() -> String {
    let mut s = String::from("| limit | at most | set by | why |\n| --- | --- | --- | --- |\n");
    for l in ALL {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            l.name,
            group_digits(l.max),
            l.set_by.replace('|', "\\|"),
            l.why.replace('|', "\\|")
        ));
    }
    s
}

/// `100000000` → `100 000 000`.
fn group_digits(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_accepts_up_to_the_limit_and_names_key_value_limit() {
        assert!(FRAMES.check("--fps", 30, 20_000.0).is_ok());
        let e = FRAMES.check("--duration", "1e9", 3e10).unwrap_err();
        let m = e.to_string();
        assert!(
            m.starts_with("`--duration` = 1e9")
                && m.contains("30000000000 frames")
                && m.contains("limit of 20000"),
            "{m}"
        );
        assert_eq!(e.key, "--duration");
        assert_eq!(number(1e-12), "1e-12");
        assert_eq!(number(0.5), "0.5");
        for bad in [f64::NAN, f64::INFINITY] {
            assert!(FRAMES.check("k", bad, bad).is_err());
        }
    }

    #[test]
    fn readme_shows_the_table() {
        let readme = include_str!("../../../README.md");
        assert!(
            readme.contains(&markdown_table()),
            "README.md's limits table is out of date; paste limits::markdown_table():\n{}",
            markdown_table()
        );
    }

    #[test]
    fn names_are_unique() {
        for (i, a) in ALL.iter().enumerate() {
            assert!(ALL[i + 1..].iter().all(|b| b.name != a.name), "{}", a.name);
        }
        assert_eq!(group_digits(100_000_000), "100 000 000");
        assert_eq!(group_digits(1_000), "1 000");
        assert_eq!(group_digits(100), "100");
    }
}

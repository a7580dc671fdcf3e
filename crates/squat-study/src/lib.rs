//! Studies of the gain space: `squat sweep` (grids × Monte Carlo samples, in parallel),
//! `squat tune` (derivative-free optimisation of gains) and `squat plot` (publication
//! figures of flights), with their figures (heatmaps, bands, telemetry panels).
//!
//! Everything here is a host over [`squat_core::sim`] and [`squat_core::scenario`]: a flight of a
//! study is exactly the flight `squat run SCENARIO --set KEY=VALUE …` flies.

pub mod cli;
pub mod figure;
pub mod raster;
pub mod resummary;
pub mod spec;
pub mod sweep;
pub mod table;
pub mod telemetry_plot;
pub mod tune;

/// Bounds on the work a study may ask for; checked before any flight starts.
pub mod limits {
    /// Most flights one sweep (or one shard's whole study) may hold: each keeps its summary
    /// (about 1 kB) until the CSV is written, and a 30 s warehouse flight costs about 6 ms of
    /// one core, so this is at most ~100 MB and ~10 core-minutes.
    pub const MAX_FLIGHTS: usize = squat_core::limits::SWEEP_FLIGHTS.max as usize;
    /// Most points of one `--grid`.
    pub const MAX_GRID_POINTS: usize = 10_000;
    /// Most items of a list (`[…]`, `choice(…)`, a vector).
    pub const MAX_LIST_ITEMS: usize = 10_000;
    /// Most `--grid` flags.
    pub const MAX_GRIDS: usize = 8;
    /// Most `--vary` flags.
    pub const MAX_VARY: usize = 32;
    /// Most Monte Carlo samples per grid point (or per tuning evaluation).
    pub const MAX_SAMPLES: usize = squat_core::limits::MC_SAMPLES.max as usize;
    /// Most shards of `--shard K/N`.
    pub const MAX_SHARDS: usize = 100_000;
    /// Most objective evaluations of `squat tune --budget` (each flies `--samples` flights,
    /// and budget × samples must stay within [`MAX_FLIGHTS`]).
    pub const MAX_TUNE_BUDGET: usize = 20_000;
    /// Most parameters `squat tune` optimises at once.
    pub const MAX_TUNE_PARAMS: usize = 16;
    /// Largest figure side, pixels.
    pub const MAX_FIGURE_PX: u32 = 8192;
    /// Telemetry files `squat plot` overlays at most.
    pub const MAX_PLOT_FILES: usize = 32;
    /// Largest telemetry CSV `squat plot` reads, bytes (a 60 s flight at 1 kHz is ~20 MB).
    pub const MAX_TELEMETRY_BYTES: u64 = 512 * 1024 * 1024;
    /// Largest study CSV `squat sweep --from` reads, bytes (a row is about 1 kB, so this
    /// holds [`MAX_FLIGHTS`] rows with room to spare).
    pub const MAX_STUDY_CSV_BYTES: u64 = 512 * 1024 * 1024;
}

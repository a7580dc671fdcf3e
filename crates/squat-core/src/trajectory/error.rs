//! Errors of the trajectory generators: bad waypoint/duration input, bad parameters and
//! failed linear solves. No generator panics on bad input; it returns one of these.

/// Why a trajectory could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Fewer than two waypoints were given.
    #[error("need at least 2 waypoints, got {0}")]
    TooFewWaypoints(usize),
    /// `durations.len()` is not `waypoints.len() - 1`.
    #[error("{waypoints} waypoints need {expected} segment durations, got {durations}")]
    CountMismatch {
        /// Number of waypoints given.
        waypoints: usize,
        /// Number of durations given.
        durations: usize,
        /// Number of durations expected (`waypoints - 1`).
        expected: usize,
    },
    /// A segment duration is zero, negative, NaN or infinite.
    #[error("duration of segment {index} is {value} s; durations must be finite and positive")]
    InvalidDuration {
        /// Segment index.
        index: usize,
        /// The offending value, s.
        value: f64,
    },
    /// A waypoint has a NaN or infinite component.
    #[error("waypoint {index} is not finite")]
    NonFiniteWaypoint {
        /// Waypoint index.
        index: usize,
    },
    /// A polynomial has no segments, or a segment has an empty or non-finite coefficient list.
    #[error("invalid polynomial: {0}")]
    InvalidPolynomial(String),
    /// A scalar parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// The KKT system was singular, or its solution non-finite or inaccurate.
    #[error("trajectory optimisation failed: {0}")]
    SingularSystem(String),
}

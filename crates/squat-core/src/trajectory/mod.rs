//! Reference trajectories and their flat outputs.
//!
//! Every trajectory answers [`Trajectory::sample`] with a [`FlatOutput`]: position and its
//! first four derivatives plus yaw and its first two, all evaluated analytically from the
//! polynomials (never by numerical differencing). World frame, SI units.

use nalgebra::Vector3;

/// Differentially flat output of a quadrotor and its derivatives at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FlatOutput {
    /// Position, m.
    pub p: Vector3<f64>,
    /// Velocity, m/s.
    pub v: Vector3<f64>,
    /// Acceleration, m/s².
    pub a: Vector3<f64>,
    /// Jerk, m/s³.
    pub j: Vector3<f64>,
    /// Snap, m/s⁴.
    pub s: Vector3<f64>,
    /// Yaw, rad.
    pub yaw: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Yaw acceleration, rad/s².
    pub yaw_acc: f64,
}

impl FlatOutput {
    /// At rest at `p`, zero yaw.
    pub fn hover(p: Vector3<f64>) -> Self {
        Self {
            p,
            ..Default::default()
        }
    }
}

/// A reference that can be sampled at any time. Outside `[0, duration]` it holds its end
/// points at rest.
pub trait Trajectory: Send + Sync {
    /// The flat output at time `t_s` (s since the trajectory's start).
    fn sample(&self, t_s: f64) -> FlatOutput;
    /// Total duration, s.
    fn duration(&self) -> f64;
}

/// Hold one position forever.
#[derive(Clone, Debug)]
pub struct Hover {
    /// Held position, m.
    pub p: Vector3<f64>,
    /// Held yaw, rad.
    pub yaw: f64,
}

impl Trajectory for Hover {
    fn sample(&self, _t_s: f64) -> FlatOutput {
        FlatOutput {
            p: self.p,
            yaw: self.yaw,
            ..Default::default()
        }
    }
    fn duration(&self) -> f64 {
        0.0
    }
}

mod error;
mod lemniscate;
mod min_jerk;
mod min_snap;
mod polynomial;
mod source;
#[cfg(test)]
mod test_util;

pub use error::TrajectoryError;
pub use lemniscate::Lemniscate;
pub use min_jerk::min_jerk;
pub use min_snap::{
    ALLOCATION_END_FACTOR, ALLOCATION_SEGMENT_FACTOR, MIN_SEGMENT_DURATION_S, allocate_durations,
    min_snap,
};
pub use polynomial::{PiecewisePolynomial, PolySegment};
pub use source::{
    FixedTrajectory, PlanLimits, PlanPreview, PlanProfile, PlannerStats, ReferenceSource,
};

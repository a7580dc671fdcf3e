//! Planning: receding-horizon MPC over the world.
//!
//! - [`quadrotor`]: formulation 2 of seed 000, the full quaternion rigid-body model solved
//!   by SQP.

pub mod quadrotor;

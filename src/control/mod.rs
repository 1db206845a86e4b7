//! The controller: task hierarchies, the hierarchical decoupling, and the hierarchical
//! impedance tracking law of Dietrich & Ott ("Hierarchical Impedance-Based Tracking Control
//! of Kinematically Redundant Robots", IEEE Transactions on Robotics) with feedback
//! linearisation as the baseline behind the same interface.
//!
//! - [`Hierarchy`]: the levels (task, gains), from a TOML file, validated against the model.
//! - [`Decoupling`]: `Λ`, `B`, `Ḃ`, `J̄`, `J̄̇`, `μ` from one block factorisation.
//! - [`Controller::step`]: `τ` and per-level diagnostics into preallocated storage.
//! - [`Singularity`]: the floor of the factorisation's pivots relative to each level's
//!   scale, reported or met by the damped fallback.
//! - [`GainCheck`]: the sampled-data stability of every level's gains at the control period.
//! - [`FlexibleCheck`]: the same law on the robot's elastic joints behind the KRC's torque
//!   loop, linearised at rest, over the range of their parameters ([`flexible_margin`] at
//!   one pose).
//!
//! Frames, units and sign conventions are those of [`crate::model`]. Rotational tasks use
//! the geometric Jacobian (angular velocity rows).
//!
//! # Real-time
//!
//! Building a hierarchy allocates; [`Controller::step`] and [`Controller::hold`] do not
//! allocate, lock or make system calls.

mod decoupling;
mod desired;
mod flexible;
mod gains;
mod hierarchy;
mod law;
mod report;
mod sampled;
mod task;
mod velocity;

pub use decoupling::{Decoupling, Singularity};
pub use desired::{DesiredConfig, LevelDesired};
pub use flexible::{
    Corner, ElasticRange, FlexibleCase, FlexibleCheck, FlexibleLoop, FlexibleMargin, Span,
    flexible_margin,
};
pub use gains::Gains;
pub use hierarchy::{
    Damping, GainConfig, Hierarchy, HierarchyConfig, JointRef, Level, LevelConfig,
};
pub use law::{Controller, Desired, Law, ModelMismatch, Output};
pub use report::{ControlEvaluation, LevelEvaluation};
pub use sampled::{GainCheck, LevelMargin, MAX_MARGIN, SampledData};
pub use task::{Task, orientation_error, wrap_angle};
pub use velocity::VelocityEstimator;

/// What can go wrong when configuring a controller. Each variant names the setting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A configuration key with a bad value.
    #[error("{key} = {value}: {reason}")]
    Config {
        /// The key, e.g. `level[2].stiffness`.
        key: String,
        /// The value as given.
        value: String,
        /// What is wrong and what it must be.
        reason: String,
    },
    /// The task dimensions do not add up to the number of joints.
    #[error(
        "task dimensions {dims} = {sum}, but the robot has {dof} joints: the levels must \
         add up to exactly {dof} (the paper's Assumption 1)"
    )]
    DimensionMismatch {
        /// Σ m_i.
        sum: usize,
        /// Joints.
        dof: usize,
        /// The dimensions, e.g. `3 + 3 + 2`.
        dims: String,
    },
    /// A level's gains are not stable with the margin required at the control period
    /// ([`GainCheck`]).
    #[error(
        "level {level} ({name}): gain margin {margin:.2} at T = {period} s, below the required \
         {required} (the direction closest to instability: ω_n T = {omega_t:.4}, D T/Λ = \
         {damping_t:.4}, ζ = {damping_ratio:.3}, at q = {q:.3?}); lower the stiffness or \
         damping of this level"
    )]
    GainMargin {
        /// 1-based level.
        level: usize,
        /// Its label.
        name: String,
        /// The smallest gain margin found.
        margin: f64,
        /// The margin required.
        required: f64,
        /// The control period \[s\].
        period: f64,
        /// `ω_n T` of that direction.
        omega_t: f64,
        /// `β T` (`D T / Λ`) of that direction.
        damping_t: f64,
        /// Its damping ratio.
        damping_ratio: f64,
        /// The pose.
        q: Vec<f64>,
    },
    /// The law is not stable on the flexible robot with the margin required at some
    /// corner of the elastic parameters' range ([`FlexibleCheck`]).
    #[error(
        "the flexible gain check fails at {corner} (pose {pose}, q = {q:.3?}): margin \
         {margin:.2} < required {required} at T = {period} s (largest pole {spectral_radius:.5} \
         with the gains as set); the torque loop, the joints or the gains must change, or the \
         range in [robot.elastic] is wider than the robot's"
    )]
    FlexibleMargin {
        /// What sets the corner apart from the nominal robot.
        corner: String,
        /// The pose's number (from 1).
        pose: usize,
        /// The pose.
        q: Vec<f64>,
        /// The margin found.
        margin: f64,
        /// The margin required.
        required: f64,
        /// The control period \[s\].
        period: f64,
        /// The largest pole magnitude with the gains as set.
        spectral_radius: f64,
    },
    /// The flexible loop cannot be linearised ([`flexible_margin`]).
    #[error("the flexible loop cannot be linearised: {reason}")]
    Linearisation {
        /// What was wrong.
        reason: &'static str,
    },
    /// Elastic-joint or torque-loop parameters out of range.
    #[error(transparent)]
    Elastic(#[from] crate::model::ElasticError),
}

//! The in-process simulated robot: a plant integrated by RK4 — elastic joints behind the
//! KRC's joint-torque loop, the flexible LWR the simulated KRC runs by default, or rigid
//! joints — and a sensor that reports its joint positions as the KRC does.
//!
//! - [`Plant`]: the truth. It owns its own [`Model`](crate::model::Model) (the controller
//!   may hold a different one), integrates it over one control period with the commanded
//!   torque held (zero-order hold, as the KRC applies it) in RK4 sub-steps, and evaluates
//!   friction and the scheduled external loads at every RK4 stage. With rigid joints (as
//!   [`Plant::new`] builds it) that is
//!   `M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_friction(q̇) = τ + τ_ext(t, q)`. With elastic joints
//!   ([`Plant::set_elastic`]) each joint is a motor, a harmonic drive and a torque sensor in
//!   series: the commanded torque drives the motors, friction acts on them, and the links
//!   are driven by the joint torque `τ_J`.
//! - The elastic joints ([`ElasticJoints`], Spong's reduced model) and the KRC's
//!   joint-torque loop around them ([`TorqueLoop`], [`TorqueController`]): their parameters
//!   are [`crate::model`]'s (re-exported here), shared with the flexible gain check.
//! - [`Friction`]: viscous plus smoothed Coulomb friction per joint.
//! - [`Load`], [`ScheduledLoad`]: wrenches at frames and torques at joints, active on a time
//!   window; they make `τ_ext`.
//! - [`Sensor`]: `msrJntPos` as the robot gives it — `f32` positions, optionally with
//!   Gaussian noise (seeded, reproducible) and quantisation — or the exact positions.
//! - [`Krc`] ([`krc`]): the KUKA KRC2lr with FRI as the remote sees it, without I/O: the
//!   measurement datagrams, the interface statistics and quality, a virtual KRL program with
//!   the FRI-Library handshake, the control strategies and laws, the controller's checks and
//!   its reactions, the drives. Deterministic.
//! - [`FaultInjector`] ([`faults`]): loss, bursts, delay, duplication, reordering,
//!   corruption and network cuts on the datagram streams, seeded.
//! - [`flexible_margin`] ([`linear`]): the closed loop of the law on elastic joints behind
//!   the torque loop, linearised at rest, and its gain margin.
//! - [`peer`]: `lwrd sim-peer`, the emulator behind a UDP socket with a real-time or a
//!   lockstep clock, configured by `config/sim.toml`: elastic joints by default
//!   (`plant.joints = "elastic"`), rigid ones with `plant.joints = "rigid"`.
//!
//! The velocity estimate the daemon computes from these measurements is
//! [`crate::control::VelocityEstimator`].
//!
//! Frames, units and signs are those of [`crate::model`]: wrenches are in `base`, joint
//! torques in N·m (N for a prismatic joint), times in s.
//!
//! # The armature and the 1 kHz loop
//!
//! The LWR model files (`config/model-lwr.toml`) add a reflected rotor inertia of
//! 0.01 kg·m² per joint (an assumption: no public figure exists; `docs/control-law.md`
//! §10), so a rigid plant built from them carries it. That is the rigid plant to simulate
//! the Table III hierarchy on (the paper's simulations do): with it the loop at
//! 1 kHz (torques held over 1 ms, `f32` positions, backward-difference velocity) converges.
//! A rigid plant built from the bare URDF (armature 0) has wrist inertias of ≈1e-4 kg·m², the
//! orientation level's natural frequency is then ≈1500 rad/s, and the same 1 kHz loop
//! diverges within a few tens of milliseconds; `tests/it/sim_plant.rs` measures both.
//!
//! # Real-time
//!
//! Building a plant or a sensor allocates (the load schedule is a `Vec` filled at set-up).
//! [`Plant::step`], [`Plant::external_torque`], [`Friction::torque`] and
//! [`Sensor::measure`] do not allocate, lock or make system calls, so the simulation can run
//! inside the daemon's cycle in place of the robot.

pub mod faults;
mod friction;
pub mod krc;
pub mod linear;
mod load;
pub mod peer;
mod plant;
mod sensor;

pub use crate::model::{ElasticError, ElasticJoints, TorqueController, TorqueLoop};
pub use faults::FaultInjector;
pub use friction::{DEFAULT_COULOMB_VELOCITY, Friction};
pub use krc::Krc;
pub use linear::{FlexibleLoop, FlexibleMargin, flexible_margin};
pub use load::{Load, ScheduledLoad};
pub use plant::{DEFAULT_SUBSTEPS, ELASTIC_STEP, Plant};
pub use sensor::{Sensor, SensorConfig};

/// What can go wrong in the simulation: a bad set-up value, or a step that cannot be taken.
/// `Copy`, carrying only numbers, so that the per-step path can return it without
/// allocating.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// `M(q)` was not positive definite at a stage of the step starting at `t`: forward
    /// dynamics has no solution (a massless joint, or a state far from the model).
    #[error("mass matrix is not positive definite in the step starting at t = {t} s")]
    Singular {
        /// Start of the step \[s\].
        t: f64,
    },
    /// The state became non-finite in the step starting at `t` (an unbounded torque, an
    /// unstable closed loop); the plant keeps the state it had before the step.
    #[error("state of joint {joint} became non-finite in the step starting at t = {t} s")]
    NonFinite {
        /// Start of the step \[s\].
        t: f64,
        /// The first joint (0-based) whose position or velocity is not finite.
        joint: usize,
    },
    /// A step length that is not finite and positive.
    #[error("step length dt = {dt} s must be finite and > 0")]
    BadStep {
        /// The step length given \[s\].
        dt: f64,
    },
    /// A commanded torque that is not finite.
    #[error("commanded torque of joint {joint} is {value}, not finite")]
    BadTorque {
        /// The joint (0-based).
        joint: usize,
        /// The value given [N·m or N].
        value: f64,
    },
    /// A joint-torque load on a joint the plant does not have.
    #[error("load on joint {joint}, but the plant has {dof} joints (0-based indices)")]
    UnknownJoint {
        /// The joint index given (0-based).
        joint: usize,
        /// Joints of the plant.
        dof: usize,
    },
    /// A wrench load at a frame id the plant's model does not have.
    #[error("load at frame id {frame}, but the plant's model has {frames} frames")]
    UnknownFrame {
        /// The frame index given.
        frame: usize,
        /// Frames of the plant's model.
        frames: usize,
    },
    /// A load whose window or values are not usable.
    #[error(
        "load window [{start}, {end}) s with magnitude {magnitude}: need start ≤ end, \
         start not NaN and finite load values"
    )]
    BadLoad {
        /// Window start \[s\].
        start: f64,
        /// Window end \[s\].
        end: f64,
        /// Largest absolute load component given [N, N·m].
        magnitude: f64,
    },
    /// A friction coefficient that is negative or not finite, or a Coulomb smoothing
    /// velocity that is not finite and positive.
    #[error(
        "friction of joint {joint}: viscous {viscous} N·m·s/rad, Coulomb {coulomb} N·m, \
         smoothing velocity {coulomb_velocity} rad/s; need finite coefficients ≥ 0 and a \
         finite smoothing velocity > 0"
    )]
    BadFriction {
        /// The joint (0-based).
        joint: usize,
        /// Its viscous coefficient.
        viscous: f64,
        /// Its Coulomb level.
        coulomb: f64,
        /// The smoothing velocity.
        coulomb_velocity: f64,
    },
    /// An initial or set state that is not finite.
    #[error("state of joint {joint} is not finite: q = {q}, dq = {dq}")]
    BadState {
        /// The joint (0-based).
        joint: usize,
        /// Its position.
        q: f64,
        /// Its velocity.
        dq: f64,
    },
    /// Elastic-joint or torque-loop parameters out of range (see
    /// [`ElasticJoints::validate`], [`TorqueLoop::controller`]).
    #[error(transparent)]
    Elastic(#[from] ElasticError),
    /// A motor state for a plant whose joints are rigid (no motors of their own).
    #[error("the plant's joints are rigid: they have no motor state to set")]
    NotElastic,
    /// Elastic joints on a model that carries an armature: the rotors would count twice.
    #[error(
        "joint {joint} of the plant's model has an armature of {armature} kg·m²; elastic \
         joints carry the rotors as their motor inertia, so the model's armature must be 0"
    )]
    ArmatureWithElastic {
        /// The joint (0-based).
        joint: usize,
        /// Its armature \[kg·m²\].
        armature: f64,
    },
    /// A sensor setting out of range.
    #[error(
        "sensor noise_std = {noise_std} rad, quantum = {quantum} rad: both must be finite and ≥ 0"
    )]
    BadSensor {
        /// Noise standard deviation given \[rad\].
        noise_std: f64,
        /// Quantisation step given \[rad\].
        quantum: f64,
    },
    /// The flexible loop cannot be linearised at the pose ([`flexible_margin`]).
    #[error("the flexible loop cannot be linearised: {reason}")]
    BadLinearisation {
        /// What was wrong.
        reason: &'static str,
    },
}

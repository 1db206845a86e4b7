//! Uploaded trajectories: the upload format (JSON, or CSV for joint space), its validation,
//! and the preallocated piecewise-quintic [`Plan`] that the real-time thread evaluates every
//! cycle without allocating.
//!
//! ```text
//! text ──Upload::from_json / from_csv──▶ Upload ──Plan::build──▶ (Plan, Summary)
//!      ──Plan::begin(current) or Plan::with_approach(current, s)──▶ Plan ──at(t) every 1 ms──▶ Desired
//! ```
//!
//! # The format (version 1)
//!
//! An upload is one JSON object with `"version": 1` and one of two forms. Unknown fields are
//! rejected anywhere (with serde's message, line and column); times are seconds since the
//! plan's start, strictly increasing, the first ≥ 0.
//!
//! ## 1. Per hierarchy level
//!
//! One entry in `levels` per level of the daemon's hierarchy, in its order (for
//! `config/hierarchy-lwr.toml`: TCP translation, TCP orientation, joint 1). An entry is either
//! `{"hold": true}` (the level keeps its value at the start) or `{"waypoints": [...]}` with
//! timed waypoints in the level's coordinates:
//!
//! | task kind            | `x`                                    | `dx`, `ddx`                        |
//! |----------------------|----------------------------------------|------------------------------------|
//! | `translation`        | the level's axes, in its order [m]     | [m/s], [m/s²]                      |
//! | `orientation`        | unit quaternion `[w, x, y, z]`         | angular velocity, acceleration in the base frame [rad/s], [rad/s²] (3 values) |
//! | `planar-orientation` | angle about base z [rad], 1 value      | [rad/s], [rad/s²]                  |
//! | `joints`             | the level's joints, in its order [rad] | [rad/s], [rad/s²]                  |
//!
//! `dx` and `ddx` are optional per waypoint. A level with one waypoint holds that value.
//!
//! ```json
//! {"version": 1, "levels": [
//!   {"waypoints": [
//!     {"t": 0.0, "x": [0.45, -0.25, 0.60]},
//!     {"t": 2.0, "x": [0.50, -0.20, 0.55], "dx": [0.05, 0.0, 0.0]},
//!     {"t": 4.0, "x": [0.55, -0.25, 0.60]}
//!   ]},
//!   {"waypoints": [
//!     {"t": 0.0, "x": [0.0, 0.0, 1.0, 0.0]},
//!     {"t": 4.0, "x": [0.0, 0.0, 0.9950041652780258, 0.09983341664682815]}
//!   ]},
//!   {"hold": true}
//! ]}
//! ```
//!
//! ## 2. Joint space (like ROS `trajectory_msgs/JointTrajectory`)
//!
//! ```json
//! {"version": 1,
//!  "joint_names": ["lwr_a1_joint", "lwr_a2_joint", "lwr_e1_joint", "lwr_a3_joint",
//!                  "lwr_a4_joint", "lwr_a5_joint", "lwr_a6_joint"],
//!  "points": [
//!    {"t": 0.0, "q": [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4]},
//!    {"t": 3.0, "q": [-0.4, -0.354, 0.02, 1.15, -0.04, -0.8, 0.1], "qd": [0, 0, 0, 0, 0, 0, 0]},
//!    {"t": 6.0, "q": [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4]}
//!  ]}
//! ```
//!
//! `joint_names` is optional (default: the model's order) and may list the joints in any
//! order; `qd` [rad/s] and `qdd` [rad/s²] are optional per point. The same points as CSV
//! (`Upload::from_csv`), columns `t,q1..q7[,qd1..qd7[,qdd1..qdd7]]` in the model's joint
//! order, the header optional (but exactly these names when given), `#` starts a comment line:
//!
//! ```text
//! t,q1,q2,q3,q4,q5,q6,q7
//! 0.0,-0.7,-0.554,0.22,1.45,-0.24,-1.1,0.4
//! 3.0,-0.4,-0.354,0.02,1.15,-0.04,-0.8,0.1
//! 6.0,-0.7,-0.554,0.22,1.45,-0.24,-1.1,0.4
//! ```
//!
//! The joint quintic is mapped onto every level by forward kinematics: it is sampled off the
//! real-time thread every `[trajectory] sample_period` (10 ms by default; each segment between
//! points is cut into equal parts no longer than that, so every point is a knot), and each
//! level gets quintic knots with `x(q)`, `ẋ = J q̇` and `ẍ = J q̈ + J̇ q̇` from the model there.
//! The real-time side then only evaluates polynomials, the same as for the per-level form.
//! Between knots this approximates the FK of the joint quintic. Measured on the LWR with
//! `config/trajectory-joints.json` at the default 10 ms (`tests/trajectory_joints.rs`, 5000
//! random times): position 4e-16 m and 2e-15 rad, velocity 1e-13 m/s and 3e-13 rad/s,
//! acceleration 5e-11 m/s² and 9e-11 rad/s² — far below anything the controller sees.
//!
//! Examples: `config/trajectory-exp1.json` (the paper's experiment #1, per level),
//! `config/trajectory-joints.json` and `config/trajectory-joints.csv`.
//!
//! # Interpolation
//!
//! - **Vector levels** (translation, planar angle, joints; and the joint-space form): one
//!   quintic per segment and coordinate, matching position, velocity and acceleration at both
//!   knots, so the plan is C² at every knot.
//! - **Velocities not given** at an interior waypoint: per coordinate the slope of the parabola
//!   through the waypoint and its two neighbours, `(h₁ d₀ + h₀ d₁)/(h₀ + h₁)` with the chord
//!   slopes `d₀`, `d₁` of the neighbouring segments and their durations `h₀`, `h₁`
//!   (Catmull-Rom for even spacing), and **zero where the direction reverses or stops**
//!   (`d₀ d₁ ≤ 0`), so a waypoint that is an extremum is not overshot. Accelerations not given
//!   are zero.
//! - **Orientation**: the segment from `Q_k` to `Q_{k+1}` is `Q(t) = exp(r(t)) Q_k` with a
//!   quintic rotation vector `r(t)` from `0` to `φ = log(Q_{k+1} Q_k⁻¹)` (the short way,
//!   angle ≤ π). Angular velocity and acceleration (base frame) follow exactly from `r`:
//!   `ω = J_l(r) ṙ`, `ω̇ = J_l(r) r̈ + J̇_l(r, ṙ) ṙ` (`J_l` the left Jacobian of SO(3)). When
//!   the waypoints give no velocities, every orientation waypoint is passed at rest and the
//!   segment is exactly **SLERP with the quintic time scaling** `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`
//!   (`ω = s' φ`, `ω̇ = s'' φ`). Given angular velocities and accelerations (base frame) are
//!   met at the waypoints: the end conditions of `r` are `ṙ = J_l(φ)⁻¹ ω`,
//!   `r̈ = J_l(φ)⁻¹ (ω̇ − J̇_l ṙ)`, so `ω`, `ω̇` are continuous across waypoints too.
//! - **Boundaries**: every level starts and ends at rest. A trajectory's first and last
//!   waypoint must not give a non-zero velocity or acceleration (`moving_boundary`): before a
//!   level's first waypoint and after its last the plan holds that waypoint with zero velocity
//!   and acceleration, and a moving boundary would be a jump in the desired velocity.
//!
//! # Validation
//!
//! Every error is a [`TrajectoryError`] with a stable [`code`](TrajectoryError::code), the
//! [`field`](TrajectoryError::field) at fault (`levels[2].waypoints[4].t`; level, waypoint and
//! array indices 1-based, as users count) and a message with the values. Checked: the upload's
//! size (`max_bytes`), `version`, the form, one entry per level, waypoint counts
//! (`max_waypoints`), finite values, times (up to `max_duration`), vector lengths (the
//! level's dimension; 4 for a quaternion), unit quaternions (`|‖q‖ − 1| ≤ 1e-6`, then
//! normalised), joint names, joint values within the URDF limits (at the waypoints, then densely), resting boundaries, the
//! plan's segment count (`max_segments`), and — evaluating the built plan every 1 ms — joint
//! positions, and per level the speed and acceleration against `[trajectory]`'s bounds
//! (translation `|ẋ|`, orientation `|ω|`, planar `|θ̇|`, joints per joint against the URDF
//! velocity limit × `velocity_fraction`; the joint-space form also in joint space before
//! the mapping). The error names the first time a bound is exceeded.
//!
//! # Starting a plan
//!
//! [`Plan::begin`] checks that every level starts within `start_tolerance` of the current
//! desired values ([`Plan::start_deviation`]); [`Plan::with_approach`] instead prepends a
//! quintic (orientation: SLERP) of a given duration from the current desired values to the
//! start and checks the bounds again. Both take `hold` levels' values from the current desired
//! values; a plan is meant to be started through one of them.
//!
//! # Real-time
//!
//! Parsing, building, [`Plan::begin`] and [`Plan::with_approach`] allocate. [`Plan::at`] does
//! not allocate, lock or make system calls (`tests/trajectory_no_alloc.rs`); a plan is `Send`
//! (not `Sync`: each level caches its last segment).

mod limits;
mod plan;
mod segment;
mod upload;

pub use limits::{CartesianLimits, JointKindLimits, TrajectoryLimits};
pub use plan::{CHECK_PERIOD, Form, Kind, LevelSummary, Plan, Summary, UNIT_TOLERANCE};
pub use upload::{JointPoint, JointUpload, LevelUpload, Upload, Waypoint};

/// The reason of a [`TrajectoryError::Time`].
fn time_reason(previous: &Option<f64>) -> String {
    match previous {
        Some(p) => format!("must be later than the previous time {p} s"),
        None => "the first time must be ≥ 0".into(),
    }
}

/// What is wrong with an upload, or why a plan cannot start. Each variant names the field
/// (1-based level, waypoint and array indices) and carries the values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TrajectoryError {
    /// The upload is larger than `max_bytes`.
    #[error("the upload has {bytes} bytes; at most {max} are accepted (trajectory.max_bytes)")]
    TooLarge {
        /// Its size.
        bytes: usize,
        /// The limit.
        max: usize,
    },
    /// Not valid JSON of the format: serde's message names the field (unknown, missing, of
    /// the wrong type).
    #[error("{message}")]
    Json {
        /// serde's message, with the line and column.
        message: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
    },
    /// A malformed CSV row.
    #[error("CSV line {line}: {message}")]
    Csv {
        /// 1-based line.
        line: usize,
        /// What is wrong, with the column.
        message: String,
    },
    /// Not `"version": 1`.
    #[error("version = {found}: only version 1 is understood")]
    Version {
        /// The version given.
        found: u64,
    },
    /// Not exactly one of the two forms.
    #[error("{field}: the upload {reason}")]
    Form {
        /// `levels`, `points` or `joint_names`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A level that is not exactly one of `{"hold": true}` and `{"waypoints": [...]}`.
    #[error("{field} {reason}; give either {{\"hold\": true}} or {{\"waypoints\": [...]}}")]
    LevelForm {
        /// `levels[i]`.
        field: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// Not one entry per hierarchy level.
    #[error("{count} levels given; the hierarchy has {expected} ({names})")]
    LevelCount {
        /// Entries given.
        count: usize,
        /// Levels of the hierarchy.
        expected: usize,
        /// Their numbers and names.
        names: String,
    },
    /// A level (or the joint-space form) without waypoints.
    #[error("{field} is empty; give at least one")]
    NoWaypoints {
        /// `levels[i].waypoints` or `points`.
        field: String,
    },
    /// More waypoints than `max_waypoints`.
    #[error("{field} has {count} entries; at most {max} are accepted (trajectory.max_waypoints)")]
    TooManyWaypoints {
        /// `levels[i].waypoints` or `points`.
        field: String,
        /// Waypoints given.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// The plan would have more segments than `max_segments`.
    #[error(
        "the plan would have {count} segments; at most {max} are accepted \
         (trajectory.max_segments)"
    )]
    TooManySegments {
        /// Segments of all levels.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// A value that is not a finite number (possible in CSV: `nan`, `inf`).
    #[error("{field} = {value}: not a finite number")]
    NotFinite {
        /// The value's field, e.g. `points[3].q[2]`.
        field: String,
        /// The value.
        value: f64,
    },
    /// A vector of the wrong length.
    #[error("{field} has {len} values, {expected} expected: {what}")]
    Length {
        /// E.g. `levels[1].waypoints[2].x`.
        field: String,
        /// Values given.
        len: usize,
        /// Values needed.
        expected: usize,
        /// Why (the level, its kind and dimension).
        what: String,
    },
    /// A time below 0 (the first) or not later than the one before.
    #[error("{field} = {t} s: {}", time_reason(.previous))]
    Time {
        /// E.g. `levels[2].waypoints[4].t`.
        field: String,
        /// The time given [s].
        t: f64,
        /// The previous waypoint's time [s] (`None` for the first).
        previous: Option<f64>,
    },
    /// A time later than `max_duration`.
    #[error("{field} = {t} s: later than {max} s (trajectory.max_duration)")]
    TooLong {
        /// E.g. `points[40].t`.
        field: String,
        /// The time given [s].
        t: f64,
        /// The limit [s].
        max: f64,
    },
    /// A quaternion whose norm is not 1 within [`UNIT_TOLERANCE`].
    #[error(
        "{field} = {value:?} has norm {norm}; a unit quaternion [w, x, y, z] is needed \
         (|norm − 1| ≤ 1e-6)"
    )]
    Quaternion {
        /// E.g. `levels[2].waypoints[1].x`.
        field: String,
        /// The quaternion given.
        value: [f64; 4],
        /// Its norm.
        norm: f64,
    },
    /// A joint value outside the joint's URDF limits, at a waypoint or between waypoints.
    #[error(
        "{field}: joint {joint} at {value} rad at t = {t} s is outside its limits \
         [{lower}, {upper}] rad"
    )]
    JointLimit {
        /// The waypoint's value (`points[2].q[4]`), or the level (`levels[3]`) or `points`
        /// when the interpolation leaves the range between waypoints.
        field: String,
        /// The joint's URDF name.
        joint: String,
        /// The value [rad].
        value: f64,
        /// Lower limit [rad].
        lower: f64,
        /// Upper limit [rad].
        upper: f64,
        /// When [s].
        t: f64,
    },
    /// A non-zero velocity or acceleration at a level's first or last waypoint.
    #[error(
        "{field} = {value:?}: a trajectory starts and ends at rest, so the first and last \
         waypoint's velocity and acceleration must be zero (or left out)"
    )]
    MovingBoundary {
        /// E.g. `levels[1].waypoints[9].dx`.
        field: String,
        /// The values given.
        value: Vec<f64>,
    },
    /// A `joint_names` entry that is not a joint of the model, or appears twice.
    #[error("{field} = {name:?}: {reason}")]
    JointNames {
        /// `joint_names[k]`.
        field: String,
        /// The name given.
        name: String,
        /// What is wrong (with the model's joints).
        reason: String,
    },
    /// A speed above its bound.
    #[error("{field}: {what} moves at {value} {unit} at t = {t} s, above the bound {max} {unit}")]
    VelocityLimit {
        /// `levels[i]`, or `points` for the joint-space form before the mapping.
        field: String,
        /// The level (and joint).
        what: String,
        /// The speed (signed for a joint).
        value: f64,
        /// The bound.
        max: f64,
        /// Unit of both.
        unit: &'static str,
        /// When [s].
        t: f64,
    },
    /// An acceleration above its bound.
    #[error(
        "{field}: {what} accelerates at {value} {unit} at t = {t} s, above the bound {max} \
         {unit}"
    )]
    AccelerationLimit {
        /// `levels[i]`, or `points` for the joint-space form before the mapping.
        field: String,
        /// The level (and joint).
        what: String,
        /// The acceleration (signed for a joint).
        value: f64,
        /// The bound.
        max: f64,
        /// Unit of both.
        unit: &'static str,
        /// When [s].
        t: f64,
    },
    /// The plan starts too far from the current desired values to start without an approach.
    #[error(
        "{field} ({name}) starts {distance} {unit} away from the current desired value; at \
         most {tolerance} {unit} (trajectory.{key}.start_tolerance): start with an approach"
    )]
    StartDeviation {
        /// `levels[i]`.
        field: String,
        /// The level's name.
        name: String,
        /// The distance (see [`Plan::start_deviation`]).
        distance: f64,
        /// The tolerance.
        tolerance: f64,
        /// Unit of both.
        unit: &'static str,
        /// The `[trajectory]` table of the tolerance.
        key: &'static str,
    },
    /// An approach duration that is not a positive finite number.
    #[error("approach time {seconds} s: must be a positive, finite number of seconds")]
    Approach {
        /// The duration given [s].
        seconds: f64,
    },
    /// A bad `[trajectory]` setting.
    #[error("{key} = {value}: {reason}")]
    Limits {
        /// E.g. `trajectory.translation.velocity`.
        key: String,
        /// The value.
        value: String,
        /// What it must be.
        reason: String,
    },
}

impl TrajectoryError {
    /// A stable code for the socket's structured errors, e.g. `invalid_time`.
    pub fn code(&self) -> &'static str {
        match self {
            TrajectoryError::TooLarge { .. } => "too_large",
            TrajectoryError::Json { .. } => "invalid_json",
            TrajectoryError::Csv { .. } => "invalid_csv",
            TrajectoryError::Version { .. } => "unsupported_version",
            TrajectoryError::Form { .. } => "invalid_form",
            TrajectoryError::LevelForm { .. } => "invalid_level",
            TrajectoryError::LevelCount { .. } => "level_count",
            TrajectoryError::NoWaypoints { .. } => "no_waypoints",
            TrajectoryError::TooManyWaypoints { .. } => "too_many_waypoints",
            TrajectoryError::TooManySegments { .. } => "too_many_segments",
            TrajectoryError::NotFinite { .. } => "not_finite",
            TrajectoryError::Length { .. } => "wrong_length",
            TrajectoryError::Time { .. } => "invalid_time",
            TrajectoryError::TooLong { .. } => "too_long",
            TrajectoryError::Quaternion { .. } => "not_unit_quaternion",
            TrajectoryError::JointLimit { .. } => "joint_limit",
            TrajectoryError::MovingBoundary { .. } => "moving_boundary",
            TrajectoryError::JointNames { .. } => "invalid_joint_name",
            TrajectoryError::VelocityLimit { .. } => "velocity_limit",
            TrajectoryError::AccelerationLimit { .. } => "acceleration_limit",
            TrajectoryError::StartDeviation { .. } => "start_deviation",
            TrajectoryError::Approach { .. } => "invalid_approach",
            TrajectoryError::Limits { .. } => "invalid_limits",
        }
    }

    /// The field at fault, e.g. `levels[2].waypoints[4].t` (`version`, `points`,
    /// `trajectory.translation.velocity`, …); `None` for errors of the whole upload (size,
    /// JSON or CSV syntax — the message has the line — segment count, approach time).
    pub fn field(&self) -> Option<&str> {
        match self {
            TrajectoryError::TooLarge { .. }
            | TrajectoryError::Json { .. }
            | TrajectoryError::Csv { .. }
            | TrajectoryError::TooManySegments { .. }
            | TrajectoryError::Approach { .. } => None,
            TrajectoryError::Version { .. } => Some("version"),
            TrajectoryError::LevelCount { .. } => Some("levels"),
            TrajectoryError::Limits { key, .. } => Some(key),
            TrajectoryError::Form { field, .. }
            | TrajectoryError::LevelForm { field, .. }
            | TrajectoryError::NoWaypoints { field }
            | TrajectoryError::TooManyWaypoints { field, .. }
            | TrajectoryError::NotFinite { field, .. }
            | TrajectoryError::Length { field, .. }
            | TrajectoryError::Time { field, .. }
            | TrajectoryError::TooLong { field, .. }
            | TrajectoryError::Quaternion { field, .. }
            | TrajectoryError::JointLimit { field, .. }
            | TrajectoryError::MovingBoundary { field, .. }
            | TrajectoryError::JointNames { field, .. }
            | TrajectoryError::VelocityLimit { field, .. }
            | TrajectoryError::AccelerationLimit { field, .. }
            | TrajectoryError::StartDeviation { field, .. } => Some(field),
        }
    }
}

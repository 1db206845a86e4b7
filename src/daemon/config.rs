//! The daemon's sections of the configuration file (`config/lwrd.toml`): the controller and
//! its model, the session's timings and the safety limits, validated before anything runs.
//! The real-time thread (`[rt]`) and the FRI socket (`[fri]`) sections are [`crate::rt`]'s
//! structs, `[trajectory]` is [`crate::trajectory`]'s. The file as a whole (with the
//! control socket's and the recorder's sections, `--set` and the relative paths) is read by
//! the application room, `app::config`; the paths here are resolved by then.
//!
//! ```toml
//! [controller]
//! hierarchy = "hierarchy-lwr.toml"   # relative to this file's folder
//! law = "hierarchical"               # or "feedback-linearisation"
//! gamma = true                       # the γ terms (hierarchical law)
//! case = 1                           # 1: no external-force feedback, 2: estExtJntTrq fed back
//! external_feedback = 1.0            # feedback linearisation's gain on τ_ext
//! min_pivot = 1e-3                   # floor of the pivot ratios d_j / ḡ_i, [0, 0.1] (0: no guard)
//! singularity = "fault"              # below the floor: "fault" (Braking) or "damped" (fallback)
//! velocity_cutoff_hz = 0.0           # low-pass of the velocity estimate (0: plain differences)
//! period = 0.001                     # s, the FRI period the gain check assumes (friOpen)
//! gain_margin = 1.25                 # the sampled-data gain margin every level must keep, [1, 100]
//! latency = 0.0003                   # s, when a torque acts after its measurement, [0, period]
//! gain_check_poses = 256             # poses of the workspace the gain check samples
//!
//! [model]                            # optional: the robot's model with its payload;
//! urdf = "../models/kuka_lwr4plus.urdf"   # default: the hierarchy file's model
//! armature = 0.01
//!
//! [robot.elastic]                   # the flexible gain check: the robot's joints and torque loop
//! stiffness = 1e4                    # K [N·m/rad], every joint, [10, 1e8]
//! # stiffness_range = [3e3, 3e4]     # optional: the check holds at both ends (and their corners)
//! damping_ratio = 0.02               # ζ_J of each joint's mode, [0, 1]; damping_ratio_range
//! motor_inertia = [0.256, 0.256, 0.256, 0.036, 0.1, 0.1, 0.1]   # B [kg·m²], [1e-6, 100]
//! # motor_inertia_factor_range = [0.333, 3.0]   # a factor on every B, [0.01, 100]
//! torque_gain = 2.0                  # k_T (B_θ = B / (1 + k_T)), [0, 100]; torque_gain_range
//! torque_damping_ratio = 0.7         # ζ of the torque loop, [0, 4]; torque_damping_ratio_range
//! servo_rate = 3000.0                # Hz, the torque loop's rate, [100, 1e5]; servo_rate_range
//! poses = 8                          # the first poses of the rigid check's sequence, 1..=1000
//! gain_margin = 1.25                 # every corner at every pose, [1, 100]
//!
//! [session]
//! blend_time = 0.5                   # s, torque blended in at engage and out at stop
//! silence_timeout = 1.0              # s without a measurement: the FRI session ends
//! start_timeout = 10.0               # s in Starting before the start is given up
//! gravity_compensation = "robot"     # the KRC adds gravity ("robot") or nobody ("none")
//!
//! [krl]
//! program = "lwrd"                   # the KRL program on the KRC: "lwrd" or "stanford"
//!
//! [safety]
//! torque_limit_fraction = 0.9        # of the URDF effort, saturate
//! torque_rate_limit = 10000.0        # N·m/s, saturate
//! position_margin = 0.05             # rad to the URDF limits, fault
//! velocity_limit_fraction = 1.0      # of the URDF velocity limit, fault
//! task_error_bound = []              # per level (m or rad), fault; empty: none
//! max_missed = 3                     # measurements missing in a row, fault
//! min_quality = "ok"                 # unacceptable | bad | ok | perfect
//! brake_time = 0.5                   # s of joint damping after a fault
//! brake_damping = 5.0                # N·m·s/rad
//! ```

use super::session::{GravityCompensation, N, SessionConfig};
use crate::control::{
    Controller, ElasticRange, FlexibleCheck, GainCheck, Hierarchy, HierarchyConfig, Law,
    SampledData, Singularity, Span, VelocityEstimator,
};
use crate::model::{Model, ModelConfig};
use fri_protocol::{KrlProgram, Quality};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What is wrong with a daemon configuration: the key and the value, or the underlying
/// model/hierarchy error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read or parsed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong (the parser's message names the key).
        message: String,
    },
    /// A value out of range.
    #[error("{key} = {value}: {reason}")]
    Value {
        /// The key, e.g. `safety.max_missed`.
        key: String,
        /// The value as given.
        value: String,
        /// What it must be.
        reason: String,
    },
    /// The model.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// The hierarchy.
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
}

fn one() -> f64 {
    1.0
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// The hierarchy file (in the file: relative to the file's folder).
    pub hierarchy: PathBuf,
    /// `hierarchical` or `feedback-linearisation`.
    #[serde(default = "default_law")]
    pub law: String,
    /// The γ terms.
    #[serde(default = "yes")]
    pub gamma: bool,
    /// Case 1 or 2 of (33).
    #[serde(default = "case_one")]
    pub case: u8,
    /// Feedback linearisation's gain on `τ_ext`.
    #[serde(default = "one")]
    pub external_feedback: f64,
    /// Floor of the decoupling's pivot ratios `d_j / ḡ_i` (dimensionless; 0: no guard).
    #[serde(default = "default_min_pivot")]
    pub min_pivot: f64,
    /// What a level below the floor does: `fault` or `damped`.
    #[serde(default = "default_singularity")]
    pub singularity: String,
    /// Low-pass cutoff of the velocity estimate \[Hz\] (0: none).
    #[serde(default)]
    pub velocity_cutoff_hz: f64,
    /// The control period the gain check assumes \[s\].
    #[serde(default = "default_period")]
    pub period: f64,
    /// The sampled-data gain margin every level must keep.
    #[serde(default = "default_gain_margin")]
    pub gain_margin: f64,
    /// How long after its measurement a torque acts, for the gain check \[s\].
    #[serde(default = "default_latency")]
    pub latency: f64,
    /// Poses the gain check samples.
    #[serde(default = "default_gain_check_poses")]
    pub gain_check_poses: usize,
}

fn default_latency() -> f64 {
    SampledData::DEFAULT_LATENCY
}

fn default_min_pivot() -> f64 {
    Singularity::DEFAULT_MIN_PIVOT
}
fn default_singularity() -> String {
    "fault".into()
}
fn default_period() -> f64 {
    SampledData::DEFAULT_PERIOD
}
fn default_gain_margin() -> f64 {
    SampledData::DEFAULT_GAIN_MARGIN
}
fn default_gain_check_poses() -> usize {
    SampledData::DEFAULT_POSES
}

fn default_law() -> String {
    "hierarchical".into()
}
fn yes() -> bool {
    true
}
fn case_one() -> u8 {
    1
}

/// `[robot]`: what the daemon knows of the robot beyond its rigid model.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// `[robot.elastic]`.
    #[serde(default)]
    pub elastic: ElasticSection,
}

/// `[robot.elastic]`: the elastic joints and the KRC's torque loop for the flexible gain
/// check ([`FlexibleCheck`]), each a nominal value and an optional range `[min, max]` the
/// check holds over (`docs/flexible-joints.md`, `docs/configuration.md`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ElasticSection {
    /// `K` of every joint \[N·m/rad\].
    pub stiffness: f64,
    /// Its range \[N·m/rad\].
    pub stiffness_range: Option<[f64; 2]>,
    /// `ζ_J` of each joint's mode.
    pub damping_ratio: f64,
    /// Its range.
    pub damping_ratio_range: Option<[f64; 2]>,
    /// `B` per joint \[kg·m²\].
    pub motor_inertia: Vec<f64>,
    /// The range of a factor on every `B` (nominal 1).
    pub motor_inertia_factor_range: Option<[f64; 2]>,
    /// `k_T`.
    pub torque_gain: f64,
    /// Its range.
    pub torque_gain_range: Option<[f64; 2]>,
    /// `ζ` of the torque loop.
    pub torque_damping_ratio: f64,
    /// Its range.
    pub torque_damping_ratio_range: Option<[f64; 2]>,
    /// The torque loop's rate \[Hz\].
    pub servo_rate: f64,
    /// Its range \[Hz\].
    pub servo_rate_range: Option<[f64; 2]>,
    /// Poses checked (the first of the rigid check's sequence).
    pub poses: usize,
    /// The margin required.
    pub gain_margin: f64,
}

impl Default for ElasticSection {
    fn default() -> Self {
        Self {
            stiffness: 1e4,
            stiffness_range: None,
            damping_ratio: 0.02,
            damping_ratio_range: None,
            motor_inertia: crate::model::LWR_MOTOR_INERTIA.to_vec(),
            motor_inertia_factor_range: None,
            torque_gain: 2.0,
            torque_gain_range: None,
            torque_damping_ratio: 0.7,
            torque_damping_ratio_range: None,
            servo_rate: 3000.0,
            servo_rate_range: None,
            poses: 8,
            gain_margin: SampledData::DEFAULT_GAIN_MARGIN,
        }
    }
}

impl ElasticSection {
    /// The check's parameters.
    ///
    /// # Errors
    /// [`ConfigError::Value`] naming `robot.elastic.…` and the value.
    pub fn range(&self) -> Result<ElasticRange<N>, ConfigError> {
        let span = |nominal: f64, range: Option<[f64; 2]>| {
            let [min, max] = range.unwrap_or([nominal, nominal]);
            Span::new(nominal, min, max)
        };
        let motor_inertia: [f64; N] = self.motor_inertia.as_slice().try_into().map_err(|_| {
            value(
                "robot.elastic.motor_inertia",
                &self.motor_inertia,
                &format!("give one value per joint ({N}) [kg·m²]"),
            )
        })?;
        let range = ElasticRange {
            stiffness: span(self.stiffness, self.stiffness_range),
            damping_ratio: span(self.damping_ratio, self.damping_ratio_range),
            motor_inertia,
            motor_inertia_factor: span(1.0, self.motor_inertia_factor_range),
            torque_gain: span(self.torque_gain, self.torque_gain_range),
            torque_damping_ratio: span(self.torque_damping_ratio, self.torque_damping_ratio_range),
            servo_rate: span(self.servo_rate, self.servo_rate_range),
            poses: self.poses,
            gain_margin: self.gain_margin,
        };
        range.validate().map_err(|e| prefixed("robot.elastic", e))?;
        Ok(range)
    }
}

/// A controller's configuration error with its key under `section`.
fn prefixed(section: &str, e: crate::control::ControlError) -> ConfigError {
    match e {
        crate::control::ControlError::Config { key, value, reason } => {
            ConfigError::Value { key: format!("{section}.{key}"), value, reason }
        }
        other => ConfigError::Control(other),
    }
}

/// `[session]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SessionSection {
    /// Blend time \[s\].
    #[serde(default = "half")]
    pub blend_time: f64,
    /// Silence that ends the FRI session \[s\].
    #[serde(default = "one")]
    pub silence_timeout: f64,
    /// Longest wait in `Starting` \[s\].
    #[serde(default = "ten")]
    pub start_timeout: f64,
    /// Who compensates gravity.
    #[serde(default = "robot")]
    pub gravity_compensation: GravityCompensation,
}

fn half() -> f64 {
    0.5
}
fn ten() -> f64 {
    10.0
}
fn robot() -> GravityCompensation {
    GravityCompensation::Robot
}

impl Default for SessionSection {
    fn default() -> Self {
        Self {
            blend_time: 0.5,
            silence_timeout: 1.0,
            start_timeout: 10.0,
            gravity_compensation: robot(),
        }
    }
}

/// `[krl]`: the KRL program the KRC runs, whose handshake the daemon speaks
/// ([`fri_protocol::krl`] has each program's table).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct KrlSection {
    /// `"lwrd"` (`config/krl/lwrd.src`) or `"stanford"` (the Stanford FRI-Library's
    /// `FRIControl.src`).
    #[serde(default)]
    pub program: KrlProgram,
}

/// `[safety]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// Torque limit as a fraction of the URDF effort.
    #[serde(default = "point_nine")]
    pub torque_limit_fraction: f64,
    /// Torque-rate limit [N·m/s].
    #[serde(default = "ten_thousand")]
    pub torque_rate_limit: f64,
    /// Margin to the position limits \[rad\].
    #[serde(default = "five_cents")]
    pub position_margin: f64,
    /// Velocity limit as a fraction of the URDF velocity limit.
    #[serde(default = "one")]
    pub velocity_limit_fraction: f64,
    /// Per level task-error bounds (m or rad); empty: none.
    #[serde(default)]
    pub task_error_bound: Vec<f64>,
    /// Missing measurements in a row before a fault.
    #[serde(default = "three")]
    pub max_missed: u32,
    /// Lowest quality to command with.
    #[serde(default = "ok")]
    pub min_quality: String,
    /// Braking time \[s\].
    #[serde(default = "half")]
    pub brake_time: f64,
    /// Braking damping [N·m·s/rad].
    #[serde(default = "five")]
    pub brake_damping: f64,
}

fn point_nine() -> f64 {
    0.9
}
fn ten_thousand() -> f64 {
    10_000.0
}
fn five_cents() -> f64 {
    0.05
}
fn three() -> u32 {
    3
}
fn ok() -> String {
    "ok".into()
}
fn five() -> f64 {
    5.0
}

impl Default for SafetySection {
    fn default() -> Self {
        toml::from_str("").expect("every safety key has a default")
    }
}

/// The sections of `lwrd.toml` the daemon runs on (`[socket]` and `[record]` are the
/// control socket's and the recorder's).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonConfig {
    /// `[controller]`.
    pub controller: ControllerSection,
    /// `[model]` (optional).
    #[serde(default)]
    pub model: Option<ModelConfig>,
    /// `[robot]`: the elastic joints and torque loop for the flexible gain check.
    #[serde(default)]
    pub robot: RobotSection,
    /// `[session]`.
    #[serde(default)]
    pub session: SessionSection,
    /// `[krl]`: the KRL program on the KRC.
    #[serde(default)]
    pub krl: KrlSection,
    /// `[safety]`.
    #[serde(default)]
    pub safety: SafetySection,
    /// `[rt]`: the real-time thread.
    #[serde(default)]
    pub rt: crate::rt::RtConfig,
    /// `[fri]`: the FRI socket.
    #[serde(default)]
    pub fri: crate::rt::FriSocketConfig,
    /// `[trajectory]`: bounds and size limits of uploaded trajectories.
    #[serde(default)]
    pub trajectory: crate::trajectory::TrajectoryLimits,
}

/// `session.silence_timeout` \[s\]: longer than a few missed periods, at most a minute.
pub const SILENCE_TIMEOUT: std::ops::RangeInclusive<f64> = 0.01..=60.0;
/// `session.start_timeout` \[s\]: time for the KRC to release its brakes, at most 10 minutes.
pub const START_TIMEOUT: std::ops::RangeInclusive<f64> = 0.1..=600.0;

/// Longest `session.blend_time` \[s\].
const MAX_BLEND_TIME: f64 = 10.0;
/// Longest `safety.brake_time` \[s\].
const MAX_BRAKE_TIME: f64 = 10.0;
/// Largest `safety.brake_damping` \[N·m·s/rad\]: a sampled damping `D` on an inertia `I`
/// holds while `D T / I < 2`; the LWR's last joint has `I` ≈ 0.011 kg·m² (with the 0.01
/// armature), so at `T` = 1 ms anything above about 22 would make the brake ring.
const MAX_BRAKE_DAMPING: f64 = 20.0;
/// Largest `safety.torque_rate_limit` \[N·m/s\].
const MAX_TORQUE_RATE: f64 = 1e6;
/// Largest entry of `safety.task_error_bound` \[m or rad\] (the arm reaches about 1.2 m).
const MAX_TASK_ERROR_BOUND: f64 = 10.0;
/// Largest `safety.position_margin` \[rad\].
const MAX_POSITION_MARGIN: f64 = 1.0;

fn value(key: &str, v: impl std::fmt::Debug, reason: &str) -> ConfigError {
    ConfigError::Value { key: key.into(), value: format!("{v:?}"), reason: reason.into() }
}

impl DaemonConfig {
    /// The model, the hierarchy (validated against it) and the law of the file.
    ///
    /// # Errors
    /// [`ConfigError`] naming the key and value (or the model's / hierarchy's error).
    pub fn controller_parts(&self) -> Result<(Model<N>, Hierarchy<N>, Law), ConfigError> {
        let hierarchy_config = HierarchyConfig::load(&self.controller.hierarchy)?;
        let model: Model<N> = match (&self.model, &hierarchy_config.model) {
            (Some(m), _) => m.build()?,
            (None, Some(path)) => ModelConfig::load(path)?.build()?,
            (None, None) => {
                return Err(value(
                    "model",
                    "<missing>",
                    "give a [model] table or a hierarchy file that names its model",
                ));
            }
        };
        let hierarchy = Hierarchy::new(&hierarchy_config, &model)?;
        let c = &self.controller;
        let law = match (c.law.as_str(), c.case) {
            ("hierarchical", 1 | 2) => {
                Law::Hierarchical { gamma: c.gamma, compensate_external: c.case == 2 }
            }
            ("hierarchical", other) => return Err(value("controller.case", other, "use 1 or 2")),
            ("feedback-linearisation", _) => {
                Law::FeedbackLinearisation { external_feedback: c.external_feedback }
            }
            (other, _) => {
                return Err(value(
                    "controller.law",
                    other,
                    "use hierarchical or feedback-linearisation",
                ));
            }
        };
        Ok((model, hierarchy, law))
    }

    /// The sampled-data gain check of the file's hierarchy, law and period, passed or not
    /// (`lwrd check`).
    ///
    /// # Errors
    /// [`ConfigError`] when the model, the hierarchy or the check's settings do not build.
    pub fn gain_check(&self) -> Result<GainCheck, ConfigError> {
        let (model, hierarchy, law) = self.controller_parts()?;
        Ok(GainCheck::run(&model, &hierarchy, law, &self.sampled_data()?))
    }

    /// What the sampled-data gain check assumes: `controller.period`, `gain_margin`,
    /// `latency`, `gain_check_poses` and the velocity estimate's cutoff.
    ///
    /// # Errors
    /// [`ConfigError::Value`] naming the key and the value.
    pub fn sampled_data(&self) -> Result<SampledData, ConfigError> {
        let c = &self.controller;
        // Above the Nyquist frequency of the control period a low-pass filters nothing.
        let nyquist = 0.5 / c.period;
        let cutoff = match c.velocity_cutoff_hz {
            0.0 => None,
            f if f > 0.0 && f <= nyquist => Some(f),
            f => {
                return Err(value(
                    "controller.velocity_cutoff_hz",
                    f,
                    &format!(
                        "must be 0 (off) or a frequency in (0, {nyquist}] [Hz] (the Nyquist \
                         frequency of controller.period)"
                    ),
                ));
            }
        };
        let sampled =
            SampledData::new(c.period, c.gain_margin, cutoff, c.latency, c.gain_check_poses);
        sampled.map_err(|e| prefixed("controller", e))
    }

    /// The flexible gain check of the file's hierarchy, law and period over
    /// `[robot.elastic]`'s corners, passed or not (`lwrd check`).
    ///
    /// # Errors
    /// [`ConfigError`] when the model, the hierarchy or the check's settings do not build.
    pub fn flexible_check(&self) -> Result<FlexibleCheck, ConfigError> {
        let (model, hierarchy, law) = self.controller_parts()?;
        let elastic = self.robot.elastic.range()?;
        Ok(FlexibleCheck::run(&model, &hierarchy, law, &self.sampled_data()?, &elastic)?)
    }

    /// Builds the controller, the velocity estimator and the session from the file,
    /// checking every value (the gains by the sampled-data check, [`GainCheck`], and when it
    /// passes by the flexible check over `[robot.elastic]`, [`FlexibleCheck`]).
    ///
    /// # Errors
    /// [`ConfigError`] naming the key and value (or the model's / hierarchy's error).
    pub fn build(&self) -> Result<(Model<N>, super::Session), ConfigError> {
        self.trajectory.validate().map_err(|e| ConfigError::Value {
            key: "trajectory".into(),
            value: e.field().unwrap_or("").to_owned(),
            reason: e.to_string(),
        })?;
        let (model, hierarchy, law) = self.controller_parts()?;
        let c = &self.controller;
        let damped = match c.singularity.as_str() {
            "fault" => false,
            "damped" => true,
            other => return Err(value("controller.singularity", other, "use fault or damped")),
        };
        let singularity = Singularity::new(c.min_pivot, damped).map_err(|_| {
            value(
                "controller.min_pivot",
                c.min_pivot,
                &format!("must be in [0, {}] (a dimensionless ratio)", Singularity::MAX_MIN_PIVOT),
            )
        })?;
        let sampled = self.sampled_data()?;
        let velocity = VelocityEstimator::new(sampled.velocity_cutoff_hz)?;
        GainCheck::run(&model, &hierarchy, law, &sampled).verify()?;
        let elastic = self.robot.elastic.range()?;
        FlexibleCheck::run(&model, &hierarchy, law, &sampled, &elastic)?.verify()?;
        let mut controller = Controller::new(model.clone(), hierarchy, law);
        controller.set_singularity(singularity);

        let s = &self.session;
        let f = &self.safety;
        // (0, max]: a value of 1e308 means nothing for the robot.
        let within = |key: &str, v: f64, max: f64, unit: &str| {
            if v > 0.0 && v <= max {
                Ok(v)
            } else {
                Err(value(key, v, &format!("must be in (0, {max}] {unit}")))
            }
        };
        within("session.blend_time", s.blend_time, MAX_BLEND_TIME, "[s]")?;
        for (key, v, range) in [
            ("session.silence_timeout", s.silence_timeout, SILENCE_TIMEOUT),
            ("session.start_timeout", s.start_timeout, START_TIMEOUT),
        ] {
            if !range.contains(&v) {
                return Err(value(
                    key,
                    v,
                    &format!("must be in {}..={} [s]", range.start(), range.end()),
                ));
            }
        }
        within("safety.brake_time", f.brake_time, MAX_BRAKE_TIME, "[s]")?;
        within("safety.brake_damping", f.brake_damping, MAX_BRAKE_DAMPING, "[N·m·s/rad]")?;
        within("safety.torque_rate_limit", f.torque_rate_limit, MAX_TORQUE_RATE, "[N·m/s]")?;
        for (key, v) in [
            ("safety.torque_limit_fraction", f.torque_limit_fraction),
            ("safety.velocity_limit_fraction", f.velocity_limit_fraction),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(value(key, v, "must be in (0, 1]"));
            }
        }
        if !(0.0..=MAX_POSITION_MARGIN).contains(&f.position_margin) {
            return Err(value(
                "safety.position_margin",
                f.position_margin,
                &format!("must be in [0, {MAX_POSITION_MARGIN}] [rad]"),
            ));
        }
        let levels = controller.hierarchy().levels().len();
        let mut bounds = [f64::INFINITY; N];
        if !f.task_error_bound.is_empty() {
            if f.task_error_bound.len() != levels {
                return Err(value(
                    "safety.task_error_bound",
                    &f.task_error_bound,
                    &format!("give one bound per level ({levels}) or none"),
                ));
            }
            for (i, b) in f.task_error_bound.iter().enumerate() {
                bounds[i] =
                    within("safety.task_error_bound", *b, MAX_TASK_ERROR_BOUND, "[m or rad]")?;
            }
        }
        let min_quality = match f.min_quality.as_str() {
            "unacceptable" => Quality::Unacceptable,
            "bad" => Quality::Bad,
            "ok" => Quality::Ok,
            "perfect" => Quality::Perfect,
            other => {
                return Err(value(
                    "safety.min_quality",
                    other,
                    "use unacceptable, bad, ok or perfect",
                ));
            }
        };
        let session = SessionConfig {
            blend_time: s.blend_time,
            brake_time: f.brake_time,
            brake_damping: f.brake_damping,
            torque_limit: model.effort_limits() * f.torque_limit_fraction,
            torque_rate_limit: f.torque_rate_limit,
            position_margin: f.position_margin,
            velocity_limit: model.velocity_limits() * f.velocity_limit_fraction,
            task_error_bound: bounds,
            max_missed: f.max_missed,
            silence_timeout: s.silence_timeout,
            start_timeout: s.start_timeout,
            min_quality,
            gravity_compensation: s.gravity_compensation,
            program: self.krl.program,
            checked_period: c.period,
        };
        Ok((model, super::Session::new(session, controller, velocity)))
    }
}

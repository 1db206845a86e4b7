//! The `[krc]` section of `config/sim.toml`: what the emulated controller does, its KRL
//! handshake, quality thresholds, default impedances and checks. Every field has a
//! default; [`KrcConfig::validate`] names the key and the value of anything out of range.

use super::{Check, KrcError};
use fri_protocol::{KrlProgram, Quality};
use serde::Deserialize;
use std::path::PathBuf;

/// Joints of the LWR.
const N: usize = 7;

/// One value for every joint, or one per joint (like the model's `armature`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    /// The same value on every joint.
    Uniform(f64),
    /// One value per joint, A1 first.
    PerJoint(Vec<f64>),
}

impl PerJoint {
    /// The seven values; `key` names the setting in the error.
    ///
    /// # Errors
    /// [`KrcError::BadSetting`] if a list does not have 7 entries.
    pub fn resolve(&self, key: &str) -> Result<[f64; N], KrcError> {
        match self {
            Self::Uniform(v) => Ok([*v; N]),
            Self::PerJoint(v) => v.as_slice().try_into().map_err(|_| {
                KrcError::bad(
                    key,
                    format!("{v:?}"),
                    format!("needs one value or {N}, got {}", v.len()),
                )
            }),
        }
    }

    /// The values resolved and checked to be finite and `≥ min`.
    fn checked(&self, key: &str, min: f64) -> Result<[f64; N], KrcError> {
        let v = self.resolve(key)?;
        if let Some(k) = v.iter().position(|x| !(x.is_finite() && *x >= min)) {
            return Err(KrcError::bad(
                &format!("{key}[{k}]"),
                v[k].to_string(),
                format!("must be finite and ≥ {min}"),
            ));
        }
        Ok(v)
    }
}

/// What the controller does when a check fires.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Reaction {
    /// The check is disabled.
    Off,
    /// Log it and put its code into the error field; nothing else.
    Report,
    /// As `report`, and fall back from command to monitor mode (the robot is stopped where
    /// it is by the monitor-mode impedance); in monitor mode a start request is refused.
    #[serde(rename = "mon")]
    Monitor,
    /// As `mon`, and apply the brakes: the joint velocities are set to zero and the robot is
    /// held until the interface is in monitor mode and the remote mirrors again.
    Brakes,
}

impl std::fmt::Display for Reaction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Off => "off",
            Self::Report => "report",
            Self::Monitor => "mon",
            Self::Brakes => "brakes",
        })
    }
}

/// A quality level in the configuration: `"unacceptable"`, `"bad"`, `"ok"`, `"perfect"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum QualityLevel {
    /// [`Quality::Unacceptable`].
    Unacceptable,
    /// [`Quality::Bad`].
    Bad,
    /// [`Quality::Ok`].
    Ok,
    /// [`Quality::Perfect`].
    Perfect,
}

impl From<QualityLevel> for Quality {
    fn from(level: QualityLevel) -> Self {
        match level {
            QualityLevel::Unacceptable => Quality::Unacceptable,
            QualityLevel::Bad => Quality::Bad,
            QualityLevel::Ok => Quality::Ok,
            QualityLevel::Perfect => Quality::Perfect,
        }
    }
}

/// What the KRL program does after `friClose`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnClose {
    /// The program ends: after the last datagrams (state OFF) the peer stops.
    Exit,
    /// The program starts over: after `reopen_ms` of silence `friOpen` again (MON).
    Reopen,
}

/// The virtual KRL program and its handshake with the remote on the KRL user data
/// ([`fri_protocol::krl`] has the table of each program's slots and numbers).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandshakeConfig {
    /// Which program the KRC runs: `"lwrd"` (`config/krl/lwrd.src`) or `"stanford"` (the
    /// Stanford FRI-Library's `FRIControl.src`).
    pub program: KrlProgram,
    /// lwrd's program waits for at least this quality … before it calls `friStart` (the
    /// Stanford program calls it at once; the controller itself wants OK or better, the
    /// levels that allow commanding)
    pub start_quality: QualityLevel,
    /// … held for this many consecutive cycles.
    pub start_cycles: u32,
    /// lwrd's program: one `friStart` per start request, as `config/krl/lwrd.src` calls
    /// it: after a start, refused or not, and so after a fall-back to MON, the request must
    /// be withdrawn (any value but 10) before the next `friStart` (so a remote that keeps
    /// asking does not restart at once). `false`: a program that calls `friStart` until
    /// CMD. (The Stanford program needs a `friStop` request between two starts anyway.)
    pub rearm_after_fallback: bool,
    /// What happens after `friClose`.
    pub on_close: OnClose,
    /// lwrd's program: datagrams sent with KRL status 30 in MON before `friClose` (the
    /// program's `WAIT SEC 0.1`), followed by one with state OFF.
    pub close_cycles: u32,
    /// Silence before `friOpen` again, for `on_close = "reopen"` \[ms\].
    pub reopen_ms: u32,
}

impl Default for HandshakeConfig {
    fn default() -> Self {
        Self {
            program: KrlProgram::Lwrd,
            start_quality: QualityLevel::Perfect,
            start_cycles: 100,
            rearm_after_fallback: true,
            on_close: OnClose::Exit,
            close_cycles: 100,
            reopen_ms: 500,
        }
    }
}

/// The statistics one quality level needs (all must hold).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QualityThreshold {
    /// Smallest `answerRate` (0..1) over the last 100 packets.
    pub answer_rate: f64,
    /// Largest average latency, in periods.
    pub latency: f64,
    /// Largest average jitter, in periods.
    pub jitter: f64,
}

/// The thresholds from the statistics to the quality levels (KUKA's are not published);
/// below `bad` the quality is UNACCEPTABLE.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QualityConfig {
    /// PERFECT.
    pub perfect: QualityThreshold,
    /// OK.
    pub ok: QualityThreshold,
    /// BAD.
    pub bad: QualityThreshold,
}

impl Default for QualityConfig {
    fn default() -> Self {
        Self {
            perfect: QualityThreshold { answer_rate: 0.99, latency: 0.5, jitter: 0.2 },
            ok: QualityThreshold { answer_rate: 0.95, latency: 0.7, jitter: 0.35 },
            bad: QualityThreshold { answer_rate: 0.8, latency: 0.9, jitter: 0.5 },
        }
    }
}

/// A joint impedance: stiffness and normalised damping.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpedanceConfig {
    /// Stiffness [N·m/rad], one or seven values.
    pub stiffness: PerJoint,
    /// Normalised damping ratio `d` (`D_jj = 2 d √(k_j M_jj)`), one or seven values.
    pub damping: PerJoint,
}

/// Limits of the commanded impedance (strategy 30); a command outside is invalid (check 9).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImpedanceLimits {
    /// Largest joint stiffness [N·m/rad].
    pub max_stiffness: f64,
    /// Largest normalised damping.
    pub max_damping: f64,
}

impl Default for ImpedanceLimits {
    fn default() -> Self {
        Self { max_stiffness: 5000.0, max_damping: 1.0 }
    }
}

/// A check with only a reaction.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimpleCheck {
    /// The reaction.
    pub reaction: Reaction,
}

/// Check 1: quality in CMD.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QualityCheck {
    /// The reaction (default `mon`).
    pub reaction: Reaction,
    /// Lowest quality that keeps command mode (default `bad`: UNACCEPTABLE falls back).
    pub min: QualityLevel,
}

impl Default for QualityCheck {
    fn default() -> Self {
        Self { reaction: Reaction::Monitor, min: QualityLevel::Bad }
    }
}

/// Check 3: the position is not mirrored in MON or with the drives off.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MirrorCheck {
    /// The reaction (default `brakes`: "FRI interpolation error").
    pub reaction: Reaction,
    /// Largest distance of `jntPos` from both the setpoint `cmdJntPos + cmdJntPosFriOffset`
    /// and the measured `msrJntPos` \[rad\] (default 1 mrad: at the monitor-mode stiffness
    /// of 1000 N·m/rad, a torque step of 1 N·m at the switch to CMD, the size of the
    /// `addJntTrq` step at `friStart` users report the KRC refusing).
    pub tolerance: f64,
}

impl Default for MirrorCheck {
    fn default() -> Self {
        Self { reaction: Reaction::Brakes, tolerance: 1e-3 }
    }
}

/// Check 4: `addJntTrq` not near zero at the switch to CMD.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueInitCheck {
    /// The reaction (default `mon`: the start is refused).
    pub reaction: Reaction,
    /// Largest `|addJntTrq|` at the switch [N·m].
    pub limit: f64,
}

impl Default for TorqueInitCheck {
    fn default() -> Self {
        Self { reaction: Reaction::Monitor, limit: 1.0 }
    }
}

/// Check 5: the speed limit.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedCheck {
    /// The reaction (default `brakes`).
    pub reaction: Reaction,
    /// Largest `|jntPos − msrJntPos|` in CMD \[rad\]; 0 disables this part.
    pub max_deviation: f64,
    /// Commanded (`Δ jntPos / period`) and measured joint speeds may reach this fraction of
    /// the URDF velocity limits (times the `friStart` safety factor); 0 disables this part.
    pub velocity_factor: f64,
}

impl Default for SpeedCheck {
    fn default() -> Self {
        Self { reaction: Reaction::Brakes, max_deviation: 0.1, velocity_factor: 1.0 }
    }
}

/// Check 6: torques beyond the limits.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueCheck {
    /// The reaction (default `brakes`).
    pub reaction: Reaction,
    /// Largest `|addJntTrq|` in CMD [N·m] (KRL `$stiffness.axismaxdeltatrq`), one or seven.
    pub max_add_jnt_trq: PerJoint,
    /// The motor torque may reach this fraction of the URDF effort limits (it is also
    /// saturated there, whatever the reaction).
    pub effort_factor: f64,
}

impl Default for TorqueCheck {
    fn default() -> Self {
        Self {
            reaction: Reaction::Brakes,
            max_add_jnt_trq: PerJoint::PerJoint(vec![
                100.0, 100.0, 100.0, 100.0, 100.0, 30.0, 30.0,
            ]),
            effort_factor: 1.0,
        }
    }
}

/// Check 7: commands missing in CMD.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissingCheck {
    /// The reaction (default `brakes`).
    pub reaction: Reaction,
    /// Missing commands bridged by holding the last one, in a row; one more fires.
    pub bridge_cycles: u32,
}

impl Default for MissingCheck {
    fn default() -> Self {
        Self { reaction: Reaction::Brakes, bridge_cycles: 3 }
    }
}

/// The checks, one table each (`[krc.checks.speed_limit]`, …).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChecksConfig {
    /// 1: quality below the threshold in CMD.
    pub quality: QualityCheck,
    /// 2: command flags changed in CMD (default `brakes`).
    pub flags_changed: SimpleCheck,
    /// 3: position not mirrored in MON or with the drives off.
    pub not_mirrored: MirrorCheck,
    /// 4: added torque not near zero at the switch to CMD.
    pub torque_not_initialised: TorqueInitCheck,
    /// 5: speed limit.
    pub speed_limit: SpeedCheck,
    /// 6: torque limit.
    pub torque_limit: TorqueCheck,
    /// 7: commands missing in CMD.
    pub missing: MissingCheck,
    /// 8: strategy request refused (not in MON, or not 10/30) (default `report`).
    pub strategy_refused: SimpleCheck,
    /// 9: invalid command: non-finite values, impedance out of range (default `brakes`).
    pub invalid_command: SimpleCheck,
}

impl Default for ChecksConfig {
    fn default() -> Self {
        Self {
            quality: QualityCheck::default(),
            flags_changed: SimpleCheck { reaction: Reaction::Brakes },
            not_mirrored: MirrorCheck::default(),
            torque_not_initialised: TorqueInitCheck::default(),
            speed_limit: SpeedCheck::default(),
            torque_limit: TorqueCheck::default(),
            missing: MissingCheck::default(),
            strategy_refused: SimpleCheck { reaction: Reaction::Report },
            invalid_command: SimpleCheck { reaction: Reaction::Brakes },
        }
    }
}

impl ChecksConfig {
    /// The reaction configured for `check`.
    pub fn reaction(&self, check: Check) -> Reaction {
        match check {
            Check::Quality => self.quality.reaction,
            Check::FlagsChanged => self.flags_changed.reaction,
            Check::NotMirrored => self.not_mirrored.reaction,
            Check::TorqueNotInitialised => self.torque_not_initialised.reaction,
            Check::SpeedLimit => self.speed_limit.reaction,
            Check::TorqueLimit => self.torque_limit.reaction,
            Check::CommandMissing => self.missing.reaction,
            Check::StrategyRefused => self.strategy_refused.reaction,
            Check::InvalidCommand => self.invalid_command.reaction,
        }
    }
}

/// The error of the external-torque estimate the controller reports.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimateConfig {
    /// Relative error: `estExtJntTrq = (1 + relative_error) τ_ext + bias`.
    pub relative_error: f64,
    /// Bias [N·m], one or seven values.
    pub bias: PerJoint,
}

impl Default for EstimateConfig {
    fn default() -> Self {
        Self { relative_error: 0.0, bias: PerJoint::Uniform(0.0) }
    }
}

/// The drive temperatures: first order, `T' = (T_ambient + heating τ² − T) / time_constant`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TemperatureConfig {
    /// Ambient and start temperature \[°C\].
    pub ambient: f64,
    /// Steady-state rise per squared motor torque [K/(N·m)²].
    pub heating: f64,
    /// Time constant \[s\].
    pub time_constant: f64,
}

impl Default for TemperatureConfig {
    fn default() -> Self {
        Self { ambient: 30.0, heating: 0.002, time_constant: 600.0 }
    }
}

/// A time window `start ≤ t < end` \[s\].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Start \[s\].
    pub start: f64,
    /// End \[s\] (exclusive).
    pub end: f64,
}

/// The `[krc]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KrcConfig {
    /// The controller's own model for `g_KRC(q)`, `M`, `J` and the frames: a model file
    /// (with a `[model]` table) or a URDF (then with the plant's gravity and armature).
    /// Relative to the configuration file; default: the plant's own model.
    pub gravity_model: Option<PathBuf>,
    /// The strategy selected at `friOpen`: 10 joint position or 30 joint impedance.
    pub strategy: i32,
    /// Drive power at the start.
    pub power: bool,
    /// Windows with the drive power off (`[[krc.power_off]] start = 1.0, end = 1.5`).
    pub power_off: Vec<Window>,
    /// The `friStart` argument, reported as `safetyLimits`; scales the speed limits.
    pub safety_factor: f64,
    /// The first `sendSeqCount` (also after a restart).
    pub first_seq: u16,
    /// Servo ticks per millisecond: the KRC's joint controller runs this often, each tick
    /// one plant step with the torque held (the real rate is not published).
    pub servo_ticks_per_ms: u32,
    /// The joint-torque loop around elastic joints (unused with a rigid plant, whose
    /// joints take the desired torque as it is).
    pub torque_loop: TorqueLoopConfig,
    /// The KRL handshake.
    pub handshake: HandshakeConfig,
    /// Quality thresholds.
    pub quality: QualityConfig,
    /// The KRL's default joint impedance: holds the robot in MON and after a fall-back, and
    /// is used in strategy 30 for what the command's flags leave out.
    pub monitor: ImpedanceConfig,
    /// The position loop of strategy 10 (`τ = k (q_FRI − q) − D q̇ + g_KRC`).
    pub position: ImpedanceConfig,
    /// Limits of the commanded impedance.
    pub limits: ImpedanceLimits,
    /// The checks.
    pub checks: ChecksConfig,
    /// Error of the external-torque estimate.
    pub estimate: EstimateConfig,
    /// Drive temperatures.
    pub temperature: TemperatureConfig,
}

impl Default for KrcConfig {
    fn default() -> Self {
        Self {
            gravity_model: None,
            strategy: 30,
            power: true,
            power_off: Vec::new(),
            safety_factor: 1.0,
            first_seq: 0,
            servo_ticks_per_ms: 3,
            torque_loop: TorqueLoopConfig::default(),
            handshake: HandshakeConfig::default(),
            quality: QualityConfig::default(),
            monitor: ImpedanceConfig {
                stiffness: PerJoint::Uniform(1000.0),
                damping: PerJoint::Uniform(0.7),
            },
            position: ImpedanceConfig {
                stiffness: PerJoint::Uniform(3000.0),
                damping: PerJoint::Uniform(0.7),
            },
            limits: ImpedanceLimits::default(),
            checks: ChecksConfig::default(),
            estimate: EstimateConfig::default(),
            temperature: TemperatureConfig::default(),
        }
    }
}

/// The `[krc.torque_loop]` section: the joint-torque feedback around elastic joints,
/// `τ_m = τ_J + (1 + k_T) (τ_d − τ_J) − k_s τ̇_J`, which makes the motors feel
/// `B_θ = B / (1 + k_T)` to the links (see [`crate::sim::TorqueLoop`]).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueLoopConfig {
    /// The torque gain `k_T`, 0..=100 per joint (0: no torque feedback, `B_θ = B`).
    pub torque_gain: PerJoint,
    /// The loop's damping ratio `ζ` against a clamped link, 0..=4 per joint.
    pub damping_ratio: PerJoint,
}

impl Default for TorqueLoopConfig {
    fn default() -> Self {
        Self { torque_gain: PerJoint::Uniform(2.0), damping_ratio: PerJoint::Uniform(0.7) }
    }
}

/// Largest torque gain `k_T` of [`TorqueLoopConfig`].
const MAX_TORQUE_GAIN: f64 = 100.0;
/// Largest damping ratio of [`TorqueLoopConfig`].
const MAX_TORQUE_DAMPING_RATIO: f64 = 4.0;

impl TorqueLoopConfig {
    /// The loop for motors of inertia `motor_inertia` [kg·m²].
    ///
    /// # Errors
    /// [`KrcError::BadSetting`] naming `krc.torque_loop.…[j]` for a value that is not
    /// finite or out of its range.
    pub fn torque_loop(
        &self,
        motor_inertia: &nalgebra::SVector<f64, N>,
    ) -> Result<crate::sim::TorqueLoop<N>, KrcError> {
        let within = |key: &str, values: &PerJoint, max: f64| -> Result<[f64; N], KrcError> {
            let v = values.checked(key, 0.0)?;
            match v.iter().position(|x| *x > max) {
                Some(k) => Err(KrcError::bad(
                    &format!("{key}[{k}]"),
                    v[k].to_string(),
                    format!("must be at most {max}"),
                )),
                None => Ok(v),
            }
        };
        let gain = within("krc.torque_loop.torque_gain", &self.torque_gain, MAX_TORQUE_GAIN)?;
        let zeta =
            within("krc.torque_loop.damping_ratio", &self.damping_ratio, MAX_TORQUE_DAMPING_RATIO)?;
        Ok(crate::sim::TorqueLoop {
            apparent_inertia: nalgebra::SVector::from_fn(|j, _| motor_inertia[j] / (1.0 + gain[j])),
            damping_ratio: nalgebra::SVector::from(zeta),
        })
    }
}

/// The per-joint settings of a [`KrcConfig`], resolved to arrays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Resolved {
    pub(crate) monitor_stiffness: [f64; N],
    pub(crate) monitor_damping: [f64; N],
    pub(crate) position_stiffness: [f64; N],
    pub(crate) position_damping: [f64; N],
    pub(crate) max_add_jnt_trq: [f64; N],
    pub(crate) estimate_bias: [f64; N],
}

fn finite_at_least(key: &str, value: f64, min: f64) -> Result<(), KrcError> {
    if value.is_finite() && value >= min {
        Ok(())
    } else {
        Err(KrcError::bad(key, value.to_string(), format!("must be finite and ≥ {min}")))
    }
}

impl KrcConfig {
    /// Checks every value and resolves the per-joint ones.
    ///
    /// # Errors
    /// [`KrcError::BadSetting`] naming the key (`krc.…`) and the value.
    pub(crate) fn validate(&self) -> Result<Resolved, KrcError> {
        if !matches!(self.strategy, 10 | 30) {
            return Err(KrcError::bad(
                "krc.strategy",
                self.strategy.to_string(),
                "must be 10 (joint position) or 30 (joint impedance)".to_owned(),
            ));
        }
        finite_at_least("krc.safety_factor", self.safety_factor, 0.0)?;
        if self.safety_factor <= 0.0 {
            return Err(KrcError::bad(
                "krc.safety_factor",
                self.safety_factor.to_string(),
                "must be > 0".to_owned(),
            ));
        }
        if !(1..=100).contains(&self.servo_ticks_per_ms) {
            return Err(KrcError::bad(
                "krc.servo_ticks_per_ms",
                self.servo_ticks_per_ms.to_string(),
                "must be 1..=100".to_owned(),
            ));
        }
        for (i, w) in self.power_off.iter().enumerate() {
            if !(w.start.is_finite() && w.end.is_finite() && w.start <= w.end) {
                return Err(KrcError::bad(
                    &format!("krc.power_off[{i}]"),
                    format!("start = {}, end = {}", w.start, w.end),
                    "needs finite start ≤ end [s]".to_owned(),
                ));
            }
        }
        let q = &self.quality;
        for (name, t) in [("perfect", &q.perfect), ("ok", &q.ok), ("bad", &q.bad)] {
            if !(0.0..=1.0).contains(&t.answer_rate) {
                return Err(KrcError::bad(
                    &format!("krc.quality.{name}.answer_rate"),
                    t.answer_rate.to_string(),
                    "must be in 0..=1".to_owned(),
                ));
            }
            finite_at_least(&format!("krc.quality.{name}.latency"), t.latency, 0.0)?;
            finite_at_least(&format!("krc.quality.{name}.jitter"), t.jitter, 0.0)?;
        }
        for (name, better, worse) in [("ok", &q.perfect, &q.ok), ("bad", &q.ok, &q.bad)] {
            if better.answer_rate < worse.answer_rate
                || better.latency > worse.latency
                || better.jitter > worse.jitter
            {
                return Err(KrcError::bad(
                    &format!("krc.quality.{name}"),
                    format!("{worse:?}"),
                    "a lower level must not be stricter than the one above it".to_owned(),
                ));
            }
        }
        let l = &self.limits;
        finite_at_least("krc.limits.max_stiffness", l.max_stiffness, 0.0)?;
        finite_at_least("krc.limits.max_damping", l.max_damping, 0.0)?;
        let c = &self.checks;
        finite_at_least("krc.checks.not_mirrored.tolerance", c.not_mirrored.tolerance, 0.0)?;
        finite_at_least(
            "krc.checks.torque_not_initialised.limit",
            c.torque_not_initialised.limit,
            0.0,
        )?;
        finite_at_least("krc.checks.speed_limit.max_deviation", c.speed_limit.max_deviation, 0.0)?;
        finite_at_least(
            "krc.checks.speed_limit.velocity_factor",
            c.speed_limit.velocity_factor,
            0.0,
        )?;
        finite_at_least(
            "krc.checks.torque_limit.effort_factor",
            c.torque_limit.effort_factor,
            0.0,
        )?;
        if !self.estimate.relative_error.is_finite() {
            return Err(KrcError::bad(
                "krc.estimate.relative_error",
                self.estimate.relative_error.to_string(),
                "must be finite".to_owned(),
            ));
        }
        let t = &self.temperature;
        if !t.ambient.is_finite() {
            return Err(KrcError::bad(
                "krc.temperature.ambient",
                t.ambient.to_string(),
                "must be finite".to_owned(),
            ));
        }
        finite_at_least("krc.temperature.heating", t.heating, 0.0)?;
        if !(t.time_constant.is_finite() && t.time_constant > 0.0) {
            return Err(KrcError::bad(
                "krc.temperature.time_constant",
                t.time_constant.to_string(),
                "must be finite and > 0 [s]".to_owned(),
            ));
        }
        let bias = self.estimate.bias.resolve("krc.estimate.bias")?;
        if let Some(k) = bias.iter().position(|b| !b.is_finite()) {
            return Err(KrcError::bad(
                &format!("krc.estimate.bias[{k}]"),
                bias[k].to_string(),
                "must be finite".to_owned(),
            ));
        }
        Ok(Resolved {
            monitor_stiffness: self.monitor.stiffness.checked("krc.monitor.stiffness", 0.0)?,
            monitor_damping: self.monitor.damping.checked("krc.monitor.damping", 0.0)?,
            position_stiffness: self.position.stiffness.checked("krc.position.stiffness", 0.0)?,
            position_damping: self.position.damping.checked("krc.position.damping", 0.0)?,
            max_add_jnt_trq: c
                .torque_limit
                .max_add_jnt_trq
                .checked("krc.checks.torque_limit.max_add_jnt_trq", 0.0)?,
            estimate_bias: bias,
        })
    }
}

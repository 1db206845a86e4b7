//! The KRC emulator: a KUKA KRC2lr with the FRI 1.x technology package as the remote sees
//! it, without any I/O. [`Krc`] owns the plant (the true robot), the controller's own model
//! (`g_KRC`, `M`, `J`, frames), the interface statistics and quality, a virtual KRL program,
//! the checks, the control strategy and the drives. The transport ([`crate::sim::peer`])
//! calls it once per FRI cycle:
//!
//! 1. [`Krc::measurement`] at the start of the cycle: the 916-byte measurement datagram for
//!    the current state (`None` while the interface is silent: after a restart, after
//!    `friClose`);
//! 2. [`Krc::receive`] for every datagram that arrives during the cycle, with its latency
//!    (seconds since the measurement was sent). Only the first valid answer acts: a
//!    decode error, a `reflSeqCount` of an older measurement, a duplicate or an answer
//!    later than the period is counted ([`KrcCounters`]) and ignored;
//! 3. [`Krc::finish_cycle`] at the deadline: answered or missed into the statistics, the
//!    quality, the checks, the KRL program, then the plant integrated over one period with
//!    the controller's motor torque.
//!
//! Everything is deterministic: the same calls give the same datagrams, bit for bit. What
//! happened (state, quality, strategy, flags, power, brakes, checks, decode errors) goes to
//! an event queue ([`Krc::drain_events`]) that the transport logs.
//!
//! # The KRL handshake
//!
//! There is no start command in FRI: the KRL program calls `friStart`. The virtual KRL
//! program is `krc.handshake.program` ([`fri_protocol::KrlProgram`]): lwrd's own,
//! `config/krl/lwrd.src` (`tests/it/deploy_krl.rs` ties the two), or the Stanford
//! FRI-Library's `FRIControl.src`; the slots and numbers of both are the table of
//! [`fri_protocol::krl`] (0-based; KRL index = index + 1): `cmd.krl.intData[14]` the
//! strategy wanted, `[15]` the request (10 `friStart`, 20 `friStop`, lwrd's 30 or
//! Stanford's close token `friClose`); `msr.krl.intData[15]` the program's status,
//! `[14]` lwrd's error code ([`Check::code`], cleared by the next `friStart`) or Stanford's
//! close token (30, or 40 after a run closed with 30).
//!
//! **lwrd's program**, in the cycle whose answer carries the request (a remote must wait for
//! the status, not count cycles):
//!
//! - At start (and after a restart) `friOpen(period)`: state MON, status 10, the configured
//!   strategy (`robot.control` 1 or 3), the robot held where it stands.
//! - A strategy request different from the active one is carried out in MON only; in CMD
//!   (or for a number other than 10 and 30; Cartesian impedance, 20, is not emulated) it is
//!   refused and reported (check 8).
//! - `friStart` (request 10 in MON) waits until the quality has been at least
//!   `start_quality` (default PERFECT) for `start_cycles` (default 100) consecutive cycles
//!   and the drives' brakes are released, then asks the controller (below); in CMD, status
//!   20 and the code cleared. `friStart` is called once per request
//!   (`rearm_after_fallback`): after a refused start and after a fall-back to MON the
//!   request must first be withdrawn (any other value) before the next `friStart`.
//! - `friStop` (20 in CMD): MON, status 10, the robot held at the last commanded position.
//! - `friClose` (30): `friStop` first if in CMD, then status 30 in MON for `close_cycles`
//!   datagrams (default 100: the program's `WAIT SEC 0.1` at 1 ms), then `friClose`: one
//!   datagram with state OFF, then silence: the peer ends (`on_close = "exit"`) or the
//!   program starts over after `reopen_ms` (`"reopen"`).
//!
//! **The Stanford program** runs its statements on simulated time, at the end of each
//! cycle, on the user data of the last command received (kept across restarts, as the
//! controller keeps `$FRI_FRM_INT`): its close token chosen from the request the last run
//! left, `friOpen`, status 0 for its message's 0.3 s, then 10; its loop every 50 ms: a start
//! request while its status is not 20 commits the strategy, waits 0.3 s (its message),
//! calls `friStart(1.0)` once whatever the link, waits 0.3 s and sets 20 whether CMD was
//! entered or not; a stop request while its status is not 10 calls `friStop`, waits 0.3 s,
//! sets 10; a fall-back to MON leaves 20; the request equal to its token leaves the loop
//! (`friStop` and 0.3 s first if the status is 20), then `friClose`: one datagram with
//! state OFF, then silence (`on_close` as above).
//!
//! **The controller's own `friStart`** (both): refused (MON stays) while the brakes are on,
//! below OK quality (Stanford's; lwrd's program waited for more), with the position not
//! mirrored (check 3) or `addJntTrq` not near zero (check 4); otherwise CMD, and the
//! command flags of that answer are latched. The program's clean-up before `friOpen`
//! (`friStop`, `friClose` in case FRI was left open): a start over ([`Krc::restart`],
//! `"reopen"`) always passes through OFF and silence, so `friOpen` starts from a closed
//! interface.
//!
//! # The control laws
//!
//! The controller runs its joint controller `servo_ticks_per_ms` times per millisecond (the
//! real rate is not published; default 3), each tick one plant step with the torque held;
//! a command's `jntPos` is interpolated linearly over the period from the previous one.
//! `g_KRC(q)` and `M(q)` come from the controller's model, evaluated at the fed-back
//! position; the normalised damping is `D_jj = 2 d_j √(k_j (M_jj(q) + B_θ,j))` (so `k = 0`
//! means no damping whatever `d`), and `D(d) = −D q̇`.
//!
//! What the laws below give is the desired joint torque `τ_d`. With rigid joints it is
//! applied to the links as it is, and the position and velocity fed back are the links'
//! `q`, `q̇`. With elastic joints ([`crate::sim::ElasticJoints`]) the joint-torque loop
//! ([`crate::sim::TorqueLoop`], `[krc.torque_loop]`) turns it into the motor torque from
//! the torque sensor's `τ_J`, and the laws feed back the motors (collocated, as the DLR and
//! KUKA controllers do): `q` stands for `θ̄ = θ − K⁻¹ g_KRC(θ̄)`, the link position the motor
//! position means under gravity, and `q̇` for `θ̇`; `B_θ`, the motor inertia the loop leaves
//! the links, is added to `M_jj` in the damping.
//!
//! - **MON, and CMD before the first command** (and after a fall-back): the KRL's default
//!   joint impedance ([`KrcConfig::monitor`], default `k = 1000 N·m/rad`, `d = 0.7`) holds
//!   the setpoint `cmdJntPos + cmdJntPosFriOffset`: `τ = k (q_set − q) + D(d) + g_KRC(q)`.
//! - **Strategy 10 in CMD**: a stiff position loop with [`KrcConfig::position`] (default
//!   `k = 3000 N·m/rad`, `d = 0.7`) to `q_FRI = jntPos`, its damping on the velocity error:
//!   `τ = k (q_FRI − q) + D (q̇_FRI − q̇) + g_KRC(q)`, `q̇_FRI` the interpolated command's.
//! - **Strategy 30 in CMD**: `τ = k (q_FRI − q) + D(d) + τ_FRI + g_KRC(q)` with
//!   `q_FRI = jntPos`, `k = jntStiffness`, `d = jntDamping`, `τ_FRI = addJntTrq`; a field
//!   whose flag is not set keeps the default (position: the setpoint; `k`, `d`: the
//!   monitor-mode values; torque: 0). `k = 0, d = 0, τ_FRI = 0` is the KRC's gravity
//!   compensation.
//! - The motor torque saturates at the URDF effort limits.
//! - **Held** (brakes, drives off, state OFF): the plant's velocities are set to zero and
//!   its position kept; the setpoint becomes the held position.
//! - A missing command in CMD is bridged by holding the last one (`bridge_cycles` in a row,
//!   then check 7).
//!
//! # What is reported
//!
//! - `msrJntPos`: the plant's link-side `q` through the [`Sensor`] (f32, optional noise and
//!   quantisation) — with elastic joints what the robot computes as `θ − K⁻¹ τ_J` from its
//!   motor encoders and torque sensors, which the linear spring makes exact; `cmdJntPos`: the KRL program's pose (where it called `friOpen`);
//!   `cmdJntPosFriOffset`: setpoint − `cmdJntPos`.
//! - `msrCartPos` / `cmdCartPos`: the controller model's `tcp` frame at `q` / at
//!   `cmdJntPos`, in `base`; `cmdCartPosFriOffset`: the transform from `cmdCartPos` to the
//!   frame at the setpoint (identity without offset) — the real semantics are not
//!   published.
//! - `msrJntTrq`: the torque sensors' `τ_J` with elastic joints; with rigid ones the torque
//!   of the last servo tick (while held: the torque the brakes hold, `g(q) − τ_ext`); `gravity`: `g_KRC(q)`; `massMatrix`, `jacobian` (rows
//!   x y z rz ry rx, base axes, at the tcp): the controller's model.
//! - `estExtJntTrq = (1 + relative_error) τ_ext + bias` with `τ_ext` the plant's true
//!   external torque (positive when it pushes a joint the positive way); `estExtTcpFT`
//!   (Fx Fy Fz Tz Ty Tx, base axes, at the tcp) = `(J Jᵀ)⁻¹ J estExtJntTrq`, the wrench
//!   that explains the estimate in the least-squares sense (exact for loads at the tcp).
//! - `power` 0x7F with the drives on, 0 off; `temperature`: first-order heating by `τ²`.
//! - `intf`: the period as both sample times, `safetyLimits` = the `friStart` factor, the
//!   statistics of [`StatsWindow`], `timestamp` = simulated time (cycles × period).
//!
//! # The checks
//!
//! Each has a [`Reaction`] (`off`, `report`, `mon`, `brakes`) and its limits in
//! [`ChecksConfig`]; a check fires once when its condition starts to hold (an event with
//! the numbers, its code in the error field) and again only after it stopped holding.
//!
//! | code | check | when | default |
//! |---:|---|---|---|
//! | 1 | quality | quality below `min` (default BAD) in CMD | mon |
//! | 2 | flags changed | `cmdFlags` differ from those latched at `friStart`, in CMD | brakes |
//! | 3 | not mirrored | `jntPos` (flag set) more than `tolerance` from both the setpoint `cmdJntPos + offset` and `msrJntPos`: at `friStart` (the start refused), and in CMD with the drives off | brakes |
//! | 4 | torque not initialised | `|addJntTrq| > limit` (flag set) at `friStart` | mon (start refused) |
//! | 5 | speed limit | `|Δ jntPos| / period` or the measured speed above `velocity_factor × safety × limit`, or `|jntPos − msrJntPos| > max_deviation`, in CMD | brakes |
//! | 6 | torque limit | `|addJntTrq| > max_add_jnt_trq` or motor torque above `effort_factor × effort`, in CMD | brakes |
//! | 7 | command missing | more than `bridge_cycles` answers missing in a row, in CMD | brakes |
//! | 8 | strategy refused | a strategy request in CMD or not 10/30 | report |
//! | 9 | invalid command | non-finite values, or stiffness/damping outside the limits | brakes |
//!
//! `mon` in CMD falls back to MON (robot stopped where it is); `brakes` also applies the
//! brakes until the interface is in MON and the remote mirrors again.
//!
//! # Real-time
//!
//! Building a [`Krc`] allocates; the per-cycle calls allocate only when an event is
//! queued (drain the queue every cycle). The whole emulator runs far faster than real time
//! (a 1 ms cycle with 4 servo ticks costs a few tens of microseconds).

mod config;
mod stats;

pub use config::{
    ChecksConfig, EstimateConfig, HandshakeConfig, ImpedanceConfig, ImpedanceLimits, KrcConfig,
    MirrorCheck, MissingCheck, OnClose, PerJoint, QualityCheck, QualityConfig, QualityLevel,
    QualityThreshold, Reaction, SimpleCheck, SpeedCheck, TemperatureConfig, TorqueCheck,
    TorqueInitCheck, TorqueLoopConfig, Window,
};
pub use stats::{StatsWindow, WINDOW, classify};

use crate::model::{FrameId, Model, ModelError, Workspace};
use crate::sim::{Plant, Sensor, SimError, TorqueController};
use config::Resolved;
use fri_protocol::krl::{
    INFO_INDEX, REQUEST_CLOSE, REQUEST_INDEX, REQUEST_START, REQUEST_STOP, STATUS_CLOSED,
    STATUS_INDEX, STATUS_MON, STATUS_STARTED, STRATEGY_INDEX,
};
use fri_protocol::{
    CartVector, CmdDatagram, CommandData, CommandFlags, ControlStrategy, DecodeError, Frame,
    FriState, InterfaceStatistics, Jacobian, KrlData, KrlProgram, MassMatrix, MsrDatagram, Quality,
    SendCounter, SeqEvent, SeqTracker, seq_diff,
};
use nalgebra::{IsometryMatrix3, SMatrix, SVector};

/// Joints of the LWR.
const N: usize = 7;
type Vector7 = SVector<f64, N>;

/// `robot.power` with every drive on (one bit per drive).
pub const POWER_ON: u16 = 0x7F;
/// The Stanford program's message waits (`WAIT SEC 0.3` after each `$MSG_T` it shows) [s].
const STANFORD_MESSAGE_WAIT: f64 = 0.3;
/// The Stanford program's loop wait (`WAIT SEC 0.05`) [s].
const STANFORD_LOOP_WAIT: f64 = 0.05;

/// What can go wrong in the emulator: a bad setting (naming the key and value), a model
/// that does not load, or a plant step that fails.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum KrcError {
    /// A setting out of range.
    #[error("setting '{key}' = {value}: {reason}")]
    BadSetting {
        /// The key, e.g. `krc.handshake.start_cycles`.
        key: String,
        /// The value as given.
        value: String,
        /// What it must be.
        reason: String,
    },
    /// The controller's model or the plant's model.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The plant could not be built or stepped.
    #[error("plant: {0}")]
    Plant(#[from] SimError),
}

impl KrcError {
    pub(crate) fn bad(key: &str, value: String, reason: String) -> Self {
        Self::BadSetting { key: key.to_owned(), value, reason }
    }
}

/// The controller's checks, with their error codes (the value put in the error field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Check {
    /// 1: quality below the threshold in CMD.
    Quality = 1,
    /// 2: command flags changed in CMD.
    FlagsChanged = 2,
    /// 3: position not mirrored in MON or with the drives off.
    NotMirrored = 3,
    /// 4: added torque not near zero at the switch to CMD.
    TorqueNotInitialised = 4,
    /// 5: commanded or measured speed, or position deviation, too large.
    SpeedLimit = 5,
    /// 6: added or motor torque beyond the limits.
    TorqueLimit = 6,
    /// 7: too many commands missing in a row in CMD.
    CommandMissing = 7,
    /// 8: strategy request refused.
    StrategyRefused = 8,
    /// 9: invalid command values.
    InvalidCommand = 9,
}

impl Check {
    /// Every check, by code.
    pub const ALL: [Check; 9] = [
        Check::Quality,
        Check::FlagsChanged,
        Check::NotMirrored,
        Check::TorqueNotInitialised,
        Check::SpeedLimit,
        Check::TorqueLimit,
        Check::CommandMissing,
        Check::StrategyRefused,
        Check::InvalidCommand,
    ];

    /// The error code (1..=9).
    pub const fn code(self) -> i32 {
        self as i32
    }

    /// The check of that code.
    pub fn from_code(code: i32) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.code() == code)
    }

    /// A short name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            Check::Quality => "quality below threshold",
            Check::FlagsChanged => "cmdFlags changed during cmd mode",
            Check::NotMirrored => "jntPos not mirrored (FRI interpolation error)",
            Check::TorqueNotInitialised => "addJntTrq not properly initialized",
            Check::SpeedLimit => "FRI speed limit",
            Check::TorqueLimit => "torque limit",
            Check::CommandMissing => "commands missing",
            Check::StrategyRefused => "strategy change refused",
            Check::InvalidCommand => "invalid command",
        }
    }
}

/// The numbers behind a fired check: which joint (if any), the value seen and the limit.
/// For flags: the bits received and the bits latched; for quality and strategies: their
/// wire numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckDetail {
    /// The joint (0-based), if the check is per joint.
    pub joint: Option<usize>,
    /// The value seen.
    pub value: f64,
    /// The limit it broke.
    pub limit: f64,
}

/// Why the interface state changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateCause {
    /// `friOpen` (at start and after a restart).
    Open,
    /// `friStart`.
    Start,
    /// `friStop`.
    Stop,
    /// `friClose`.
    Close,
    /// A check fell back to MON.
    Fallback(Check),
    /// The controller restarted (fault injection).
    Restart,
}

/// What happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// The interface state changed.
    State {
        /// Before.
        from: FriState,
        /// After.
        to: FriState,
        /// Why.
        cause: StateCause,
    },
    /// The quality changed.
    Quality {
        /// Before.
        from: Quality,
        /// After.
        to: Quality,
        /// The statistics that made it.
        statistics: InterfaceStatistics,
    },
    /// The control strategy changed (in MON).
    Strategy {
        /// Before.
        from: ControlStrategy,
        /// After.
        to: ControlStrategy,
    },
    /// The remote changed its command flags (in MON: allowed).
    Flags {
        /// Before.
        from: CommandFlags,
        /// After.
        to: CommandFlags,
    },
    /// `friStart` was requested but waits.
    StartWaiting {
        /// The current quality.
        quality: Quality,
        /// Consecutive cycles at the start quality so far.
        good_cycles: u32,
        /// Cycles needed.
        needed: u32,
        /// The brakes are applied (a check fired), so the start waits for them.
        braked: bool,
    },
    /// The Stanford program called `friStart` while the quality was below OK or the
    /// brakes were applied: the controller stayed in MON.
    StartFailed {
        /// The current quality.
        quality: Quality,
        /// The brakes are applied.
        braked: bool,
    },
    /// A check fired.
    Check {
        /// Which.
        check: Check,
        /// What the controller did.
        reaction: Reaction,
        /// The numbers.
        detail: CheckDetail,
    },
    /// Brakes applied or released.
    Brakes {
        /// Applied.
        on: bool,
    },
    /// Drive power switched.
    Power {
        /// On.
        on: bool,
    },
    /// A received datagram did not decode.
    Decode {
        /// Why.
        error: DecodeError,
    },
    /// The controller restarted: silence, then counters reset and `friOpen`.
    Restart {
        /// Silent cycles before `friOpen`.
        silent_cycles: u32,
    },
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::State { from, to, cause } => write!(f, "state {from:?} -> {to:?} ({cause:?})"),
            Self::Quality { from, to, statistics: s } => write!(
                f,
                "quality {from:?} -> {to:?} (answer rate {:.3}, latency {:.3} ms, jitter {:.3} ms, misses {})",
                s.answer_rate,
                s.latency * 1e3,
                s.jitter * 1e3,
                s.miss_counter
            ),
            Self::Strategy { from, to } => write!(f, "strategy {from:?} -> {to:?}"),
            Self::Flags { from, to } => {
                write!(f, "cmdFlags {:#06x} -> {:#06x} (in MON)", from.bits(), to.bits())
            }
            Self::StartWaiting { quality, good_cycles, needed, braked } => write!(
                f,
                "friStart requested, waiting: quality {quality:?} for {good_cycles}/{needed} cycles{}",
                if *braked { ", brakes applied" } else { "" }
            ),
            Self::StartFailed { quality, braked } => write!(
                f,
                "friStart called, failed: quality {quality:?}{}",
                if *braked { ", brakes applied" } else { "" }
            ),
            Self::Check { check, reaction, detail } => {
                write!(f, "check {} ({}): ", check.code(), check.name())?;
                if let Some(j) = detail.joint {
                    write!(f, "joint A{} ", j + 1)?;
                }
                write!(f, "value {} limit {} -> {reaction}", detail.value, detail.limit)
            }
            Self::Brakes { on } => {
                f.write_str(if *on { "brakes applied" } else { "brakes released" })
            }
            Self::Power { on } => f.write_str(if *on { "drives on" } else { "drives off" }),
            Self::Decode { error } => write!(f, "command rejected: {error}"),
            Self::Restart { silent_cycles } => {
                write!(f, "controller restart: silent for {silent_cycles} cycles")
            }
        }
    }
}

/// An event with the cycle and simulated time it happened at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KrcEvent {
    /// Cycle number since the emulator was built.
    pub cycle: u64,
    /// Simulated time \[s\].
    pub time: f64,
    /// What.
    pub kind: EventKind,
}

/// What [`Krc::receive`] made of a datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Receipt {
    /// The first valid answer to this cycle's measurement: it acts.
    Accepted,
    /// It answers this cycle's measurement, but at or after the period (a miss).
    Late,
    /// A second answer to this cycle's measurement.
    Duplicate,
    /// It answers an older measurement.
    Old {
        /// Measurements behind the current one.
        behind: u16,
    },
    /// Its `reflSeqCount` names no measurement sent (ahead of the current one).
    Unexpected,
    /// It did not decode.
    Decode(DecodeError),
    /// No measurement was sent this cycle (the interface is silent or closed).
    NotListening,
}

/// Counts since the emulator was built (not reset by a restart).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KrcCounters {
    /// Measurements built.
    pub measurements: u64,
    /// Cycles answered in time.
    pub answered: u64,
    /// Cycles without an answer in time.
    pub missed: u64,
    /// Answers after the period.
    pub late: u64,
    /// Second answers to a measurement.
    pub duplicates: u64,
    /// Answers to older measurements.
    pub old: u64,
    /// Answers to measurements never sent.
    pub unexpected: u64,
    /// Datagrams that did not decode.
    pub decode_errors: u64,
    /// Times each check fired, by code (index 0 unused).
    pub checks: [u64; 10],
    /// Gaps in the remote's `sendSeqCount` (its lost answers, as the controller sees them).
    pub remote_gaps: u64,
}

/// What a finished cycle was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleOutcome {
    /// The cycle's number.
    pub cycle: u64,
    /// A measurement was sent.
    pub sent: bool,
    /// It was answered in time.
    pub answered: bool,
    /// The interface state after the cycle.
    pub state: FriState,
    /// The quality after the cycle.
    pub quality: Quality,
}

/// Where the interface is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// `friOpen` done: MON or CMD, sending.
    Open,
    /// Closing: sending status 30 for this many more cycles (the program's wait before
    /// `friClose`), the last one with state OFF (`friClose`).
    Closing(u32),
    /// Not sending for this many more cycles, then `friOpen`.
    Silent(u32),
    /// The KRL program ended.
    Finished,
}

/// Where the Stanford program (`FRIControl.src`) is: the statement it runs next, once the
/// wait before it (`wake`) is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StanfordPc {
    /// `friOpen` called; after its message, status 10.
    Opened,
    /// The loop's first `IF`: a start request (10) while the status is not 20.
    StartIf,
    /// The strategy committed and shown: `friStart(1.0)`.
    StartCall,
    /// `friStart` called and its result shown: status 20.
    Started,
    /// The loop's second `IF`: a stop request (20) while the status is not 10.
    StopIf,
    /// `friStop` called and shown: status 10.
    Stopped,
    /// After `WAIT SEC 0.05`: `UNTIL` the request equals the close token.
    Until,
    /// Out of the loop (`friStop` first if the status was 20, then its message):
    /// `friClose`.
    Close,
}

/// The Stanford program's state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stanford {
    pc: StanfordPc,
    /// When the statement at `pc` runs (simulated time) [s].
    wake: f64,
    /// The close token it reports (`$FRI_TO_INT[15]`): 30, or 40 after a run closed with
    /// 30.
    token: i32,
}

/// What the measurement of this cycle said, for checking its answer.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sent {
    seq: u16,
    /// `cmdJntPos + cmdJntPosFriOffset` as the remote computes it from the wire (f32).
    mirror: [f32; N],
    /// `msrJntPos` as sent.
    q_msr: [f32; N],
    /// The measurement said CMD with the drives on: its answer need not mirror.
    commanding: bool,
}

/// Gains of the law in effect.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gains {
    stiffness: Vector7,
    damping: Vector7,
    add_torque: Vector7,
}

/// The emulated KRC2lr with FRI: see [the module docs](self).
#[derive(Debug)]
pub struct Krc {
    config: KrcConfig,
    resolved: Resolved,
    period_ms: u32,
    period: f64,
    plant: Plant<N>,
    model: Model<N>,
    tcp: FrameId,
    sensor: Sensor<N>,
    workspace: Workspace<f64, N, 1>,
    velocity_limits: Vector7,
    effort_limits: Vector7,
    /// The joint-torque loop, with elastic joints.
    torque_loop: Option<TorqueController<N>>,
    /// `B_θ`, the motor inertia the links feel (zero with rigid joints: the model's
    /// armature stands for it).
    apparent_inertia: Vector7,

    phase: Phase,
    state: FriState,
    quality: Quality,
    strategy: ControlStrategy,
    counter: SendCounter,
    refl: u16,
    remote_seq: SeqTracker,
    window: StatsWindow,
    statistics: InterfaceStatistics,
    miss_counter: u32,
    cycle: u64,

    sent: Option<Sent>,
    answer: Option<(CmdDatagram, f64)>,
    /// The measurement whose cycle [`finish_cycle`](Self::finish_cycle) ended with its
    /// answer, until the next measurement: what stray datagrams in between are counted
    /// against (a realtime peer ends the cycle as the answer comes in).
    answered_seq: Option<u16>,

    status: i32,
    error_code: i32,
    /// The KRL program's variables `$FRI_FRM_INT`: the user data of the last command
    /// received (kept across `friClose` and restarts, as on the controller).
    krl_in: [i32; fri_protocol::USER_DATA_SIZE],
    /// The last valid command received in this FRI session (what `friStart` looks at).
    last_cmd: Option<CmdDatagram>,
    /// How far the last command in MON was from mirroring the robot, if too far.
    unmirrored: Option<CheckDetail>,
    stanford: Stanford,
    start_armed: bool,
    start_waiting_reported: bool,
    good_cycles: u32,
    missed_in_row: u32,
    last_flags: Option<CommandFlags>,
    latched_flags: CommandFlags,

    cmd_jnt_pos: Vector7,
    offset: Vector7,
    target: Vector7,
    prev_target: Vector7,
    gains: Gains,
    base_power: bool,
    power: bool,
    brakes: bool,
    tau_motor: Vector7,
    temperature: [f64; N],

    failing: [bool; 10],
    failing_now: [bool; 10],
    counters: KrcCounters,
    events: Vec<KrcEvent>,
}

fn to_f32(v: &Vector7) -> [f32; N] {
    std::array::from_fn(|i| v[i] as f32)
}

fn from_f32(v: &[f32; N]) -> Vector7 {
    Vector7::from_fn(|i, _| f64::from(v[i]))
}

impl Krc {
    /// An emulated controller with `period_ms` (1..=100, the `friOpen` argument), the
    /// plant as the true robot, `model` as the controller's own (`g_KRC`, `M`, `J`; often
    /// a clone of the plant's), and the position sensor. The KRL program calls `friOpen`
    /// at once: state MON, the robot held where the plant stands.
    ///
    /// # Errors
    /// [`KrcError::BadSetting`] for a setting out of range, [`KrcError::Model`] if the
    /// model has no `tcp` frame.
    pub fn new(
        config: &KrcConfig,
        period_ms: u32,
        plant: Plant<N>,
        model: Model<N>,
        sensor: Sensor<N>,
    ) -> Result<Self, KrcError> {
        let resolved = config.validate()?;
        if !(1..=100).contains(&period_ms) {
            return Err(KrcError::bad(
                "peer.period_ms",
                period_ms.to_string(),
                "must be 1..=100 (the friOpen period in ms)".to_owned(),
            ));
        }
        let tcp = model.frame_id("tcp")?;
        let q = *plant.q();
        let (torque_loop, apparent_inertia) = match plant.elastic() {
            Some(joints) => {
                let spec = config.torque_loop.torque_loop(&joints.motor_inertia)?;
                (Some(spec.controller(joints).map_err(SimError::from)?), spec.apparent_inertia)
            }
            None => (None, Vector7::zeros()),
        };
        let monitor = Gains {
            stiffness: Vector7::from(resolved.monitor_stiffness),
            damping: Vector7::from(resolved.monitor_damping),
            add_torque: Vector7::zeros(),
        };
        let strategy = ControlStrategy::from_krl_strategy(config.strategy)
            .unwrap_or(ControlStrategy::JointImpedance);
        let mut krc = Self {
            config: config.clone(),
            resolved,
            period_ms,
            period: f64::from(period_ms) * 1e-3,
            velocity_limits: plant.model().velocity_limits(),
            effort_limits: plant.model().effort_limits(),
            torque_loop,
            apparent_inertia,
            tau_motor: model.gravity_torque(&q),
            plant,
            model,
            tcp,
            sensor,
            workspace: Workspace::new([tcp]),
            phase: Phase::Silent(0),
            state: FriState::Off,
            quality: Quality::Unacceptable,
            strategy,
            counter: SendCounter::new(config.first_seq),
            refl: 0,
            remote_seq: SeqTracker::new(),
            window: StatsWindow::default(),
            statistics: InterfaceStatistics::default(),
            miss_counter: 0,
            cycle: 0,
            sent: None,
            answer: None,
            answered_seq: None,
            status: STATUS_MON,
            error_code: 0,
            krl_in: [0; fri_protocol::USER_DATA_SIZE],
            last_cmd: None,
            unmirrored: None,
            stanford: Stanford { pc: StanfordPc::Opened, wake: 0.0, token: 30 },
            start_armed: true,
            start_waiting_reported: false,
            good_cycles: 0,
            missed_in_row: 0,
            last_flags: None,
            latched_flags: CommandFlags::empty(),
            cmd_jnt_pos: q,
            offset: Vector7::zeros(),
            target: q,
            prev_target: q,
            gains: monitor,
            base_power: config.power,
            power: config.power,
            brakes: false,
            temperature: [config.temperature.ambient; N],
            failing: [false; 10],
            failing_now: [false; 10],
            counters: KrcCounters::default(),
            events: Vec::new(),
        };
        krc.update_power();
        krc.open();
        Ok(krc)
    }

    // ---------------------------------------------------------------------------------
    // Accessors

    /// The configuration.
    pub fn config(&self) -> &KrcConfig {
        &self.config
    }

    /// The period \[s\].
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The period \[ms\].
    pub fn period_ms(&self) -> u32 {
        self.period_ms
    }

    /// Cycles finished so far.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// Simulated time \[s\]: cycles × period.
    pub fn time(&self) -> f64 {
        self.cycle as f64 * self.period
    }

    /// The interface state.
    pub fn state(&self) -> FriState {
        self.state
    }

    /// The quality.
    pub fn quality(&self) -> Quality {
        self.quality
    }

    /// The statistics as the next measurement reports them.
    pub fn statistics(&self) -> InterfaceStatistics {
        self.statistics
    }

    /// The active control strategy.
    pub fn strategy(&self) -> ControlStrategy {
        self.strategy
    }

    /// The KRL status (10, 20, 30).
    pub fn status(&self) -> i32 {
        self.status
    }

    /// The error code of the last check that fired (0 none).
    pub fn error_code(&self) -> i32 {
        self.error_code
    }

    /// Whether the brakes are applied because of a check.
    pub fn brakes(&self) -> bool {
        self.brakes
    }

    /// Whether the drives are powered.
    pub fn power(&self) -> bool {
        self.power
    }

    /// The plant (the true robot).
    pub fn plant(&self) -> &Plant<N> {
        &self.plant
    }

    /// The plant, to change its state or loads between cycles.
    pub fn plant_mut(&mut self) -> &mut Plant<N> {
        &mut self.plant
    }

    /// The controller's own model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// The setpoint `cmdJntPos + cmdJntPosFriOffset` \[rad\].
    pub fn setpoint(&self) -> Vector7 {
        self.cmd_jnt_pos + self.offset
    }

    /// The motor torque of the last servo tick [N·m].
    pub fn motor_torque(&self) -> &Vector7 {
        &self.tau_motor
    }

    /// The counts so far.
    pub fn counters(&self) -> &KrcCounters {
        &self.counters
    }

    /// Whether measurements are being sent (the interface is open or closing).
    pub fn is_sending(&self) -> bool {
        matches!(self.phase, Phase::Open | Phase::Closing(_))
    }

    /// Whether the KRL program has ended (after `friClose` with `on_close = "exit"`).
    pub fn is_finished(&self) -> bool {
        self.phase == Phase::Finished
    }

    /// Takes the events queued so far.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, KrcEvent> {
        self.events.drain(..)
    }

    // ---------------------------------------------------------------------------------
    // Outside interventions

    /// Switches the drive power (as the enabling switch would); the `power_off` windows of
    /// the configuration still apply on top.
    pub fn set_power(&mut self, on: bool) {
        self.base_power = on;
        self.update_power();
    }

    /// A controller restart: silence for `silent_ms`, then the counters reset
    /// (`first_seq`, statistics, miss counter) and the KRL program starts over (`friOpen`,
    /// state MON, the configured strategy, no error). The robot is held meanwhile.
    pub fn restart(&mut self, silent_ms: u32) {
        let silent_cycles = silent_ms.div_ceil(self.period_ms).max(1);
        self.push_event(EventKind::Restart { silent_cycles });
        self.set_state(FriState::Off, StateCause::Restart);
        self.phase = Phase::Silent(silent_cycles);
        self.sent = None;
        self.answer = None;
        self.answered_seq = None;
    }

    // ---------------------------------------------------------------------------------
    // The cycle

    /// The measurement datagram of this cycle, for the current state; `None` while the
    /// interface is silent. Call once per cycle, before [`receive`](Self::receive).
    ///
    /// # Real-time
    /// No allocation: one kinematic sweep and two forward passes of the controller's model.
    pub fn measurement(&mut self) -> Option<MsrDatagram> {
        self.answered_seq = None;
        if !self.is_sending() {
            self.sent = None;
            return None;
        }
        let t = self.time();
        let q = *self.plant.q();
        let q_msr = self.sensor.measure(&q);
        self.model.sweep(&q, &Vector7::zeros(), &mut self.workspace);
        let ws = &self.workspace;
        let tcp = &ws.frames[0];
        let tau_ext = self.plant.external_torque(t, &q);
        let est = tau_ext * (1.0 + self.config.estimate.relative_error)
            + Vector7::from(self.resolved.estimate_bias);
        let j = &tcp.jacobian;
        let wrench = (j * j.transpose())
            .cholesky()
            .map(|c| c.solve(&(j * est)))
            .unwrap_or_else(nalgebra::Vector6::zeros);
        let setpoint = self.setpoint();
        let cmd_pose = self.model.frame_pose(&self.cmd_jnt_pos, self.tcp);
        let set_pose = self.model.frame_pose(&setpoint, self.tcp);
        let offset_pose: IsometryMatrix3<f64> = cmd_pose.inverse() * set_pose;

        let header = self.counter.msr_header(self.refl);
        let mut krl = KrlData::default();
        krl.int_data[STATUS_INDEX] = self.status;
        krl.int_data[INFO_INDEX] = match self.program() {
            KrlProgram::Lwrd => self.error_code,
            KrlProgram::Stanford => self.stanford.token,
        };
        let mut msr = MsrDatagram { header, krl, ..MsrDatagram::default() };
        let i = &mut msr.interface;
        i.timestamp = t as f32;
        i.state = self.state;
        i.quality = self.quality;
        i.desired_msr_sample_time = self.period as f32;
        i.desired_cmd_sample_time = self.period as f32;
        i.safety_limits = self.config.safety_factor as f32;
        i.statistics = self.statistics;
        let r = &mut msr.robot;
        r.power = if self.power { POWER_ON } else { 0 };
        r.control = self.strategy;
        r.error = 0;
        r.warning = 0;
        r.temperature = self.temperature.map(|x| x as f32);
        let d = &mut msr.data;
        d.msr_jnt_pos = to_f32(&q_msr);
        d.msr_cart_pos = Frame::from_rotation_translation(
            tcp.pose.rotation.matrix(),
            &tcp.pose.translation.vector,
        );
        d.cmd_jnt_pos = to_f32(&self.cmd_jnt_pos);
        d.cmd_jnt_pos_fri_offset = to_f32(&self.offset);
        d.cmd_cart_pos = Frame::from_rotation_translation(
            cmd_pose.rotation.matrix(),
            &cmd_pose.translation.vector,
        );
        d.cmd_cart_pos_fri_offset = Frame::from_rotation_translation(
            offset_pose.rotation.matrix(),
            &offset_pose.translation.vector,
        );
        d.msr_jnt_trq = to_f32(&self.plant.joint_torque().unwrap_or(self.tau_motor));
        d.est_ext_jnt_trq = to_f32(&est);
        d.est_ext_tcp_ft = CartVector::from_conventional(&wrench);
        d.jacobian = Jacobian::from_conventional(j);
        d.mass_matrix = MassMatrix::from_matrix(&ws.mass_matrix);
        d.gravity = to_f32(&ws.gravity);

        self.sent = Some(Sent {
            seq: header.send_seq_count,
            mirror: d.mirror_jnt_pos(),
            q_msr: d.msr_jnt_pos,
            commanding: self.state == FriState::Command && self.power,
        });
        self.answer = None;
        self.counters.measurements += 1;
        Some(msr)
    }

    /// One datagram received during this cycle, `latency` \[s\] after this cycle's
    /// measurement was sent (in lockstep: simulated). The first valid answer to this
    /// cycle's measurement with a latency below the period is kept for
    /// [`finish_cycle`](Self::finish_cycle); everything else is counted and ignored. After a
    /// `finish_cycle` that took an answer and before the next measurement, datagrams are
    /// counted against that cycle's measurement (a second answer to it is a duplicate).
    ///
    /// # Real-time
    /// No allocation unless it queues a decode-error event.
    pub fn receive(&mut self, bytes: &[u8], latency: f64) -> Receipt {
        let cmd = match CmdDatagram::decode(bytes) {
            Ok(cmd) => cmd,
            Err(error) => {
                self.counters.decode_errors += 1;
                self.push_event(EventKind::Decode { error });
                return Receipt::Decode(error);
            }
        };
        let Some(sent_seq) = self.sent.map(|s| s.seq).or(self.answered_seq) else {
            return Receipt::NotListening;
        };
        let d = seq_diff(cmd.header.refl_seq_count, sent_seq);
        if d < 0 {
            self.counters.old += 1;
            return Receipt::Old { behind: d.unsigned_abs() };
        }
        if d > 0 {
            self.counters.unexpected += 1;
            return Receipt::Unexpected;
        }
        if self.answer.is_some() || self.sent.is_none() {
            self.counters.duplicates += 1;
            return Receipt::Duplicate;
        }
        if latency.is_nan() || latency >= self.period {
            self.counters.late += 1;
            return Receipt::Late;
        }
        let seq = cmd.header.send_seq_count;
        match self.remote_seq.observe(seq) {
            SeqEvent::Gap { .. } => self.counters.remote_gaps += 1,
            SeqEvent::Old { .. } | SeqEvent::Duplicate => {
                // The remote restarted its counter: accept the new numbering.
                self.remote_seq.reset();
                self.remote_seq.observe(seq);
            }
            SeqEvent::First | SeqEvent::InOrder => {}
        }
        self.refl = seq;
        self.answer = Some((cmd, latency.max(0.0)));
        Receipt::Accepted
    }

    /// Ends the cycle: statistics and quality, the checks and the KRL program on the
    /// answer (if any), the drives, then the plant integrated over one period.
    ///
    /// # Errors
    /// [`KrcError::Plant`] if the plant's state would become non-finite.
    ///
    /// # Real-time
    /// No allocation unless an event is queued.
    pub fn finish_cycle(&mut self) -> Result<CycleOutcome, KrcError> {
        let sent = self.sent.take();
        let answer = self.answer.take();
        self.answered_seq = sent.filter(|_| answer.is_some()).map(|s| s.seq);
        let phase_at_start = self.phase;
        let open = self.phase == Phase::Open;
        if sent.is_some() && open {
            self.window.push(answer.map(|(_, latency)| latency));
            if answer.is_some() {
                self.counters.answered += 1;
            } else {
                self.counters.missed += 1;
                self.miss_counter = self.miss_counter.wrapping_add(1);
            }
            self.statistics = self.window.statistics(self.miss_counter);
            let quality =
                classify(&self.statistics, self.window.len(), &self.config.quality, self.period);
            if quality != self.quality {
                self.push_event(EventKind::Quality {
                    from: self.quality,
                    to: quality,
                    statistics: self.statistics,
                });
                self.quality = quality;
            }
            let start_quality = Quality::from(self.config.handshake.start_quality);
            self.good_cycles =
                if quality >= start_quality { self.good_cycles.saturating_add(1) } else { 0 };
        }
        if open && let Some(sent) = sent {
            self.process(answer.map(|(cmd, _)| cmd), &sent);
        }
        if open && self.phase == Phase::Open && self.program() == KrlProgram::Stanford {
            self.stanford_program();
        }
        self.update_power();
        self.integrate()?;
        // A phase entered in this cycle (friClose) counts from the next one.
        if self.phase == phase_at_start {
            self.advance_phase();
        }
        self.update_temperatures();
        self.failing = self.failing_now;
        self.failing_now = [false; 10];
        self.cycle += 1;
        Ok(CycleOutcome {
            cycle: self.cycle - 1,
            sent: sent.is_some(),
            answered: answer.is_some(),
            state: self.state,
            quality: self.quality,
        })
    }

    // ---------------------------------------------------------------------------------
    // Internals

    fn push_event(&mut self, kind: EventKind) {
        self.events.push(KrcEvent { cycle: self.cycle, time: self.time(), kind });
    }

    fn set_state(&mut self, to: FriState, cause: StateCause) {
        if to != self.state {
            self.push_event(EventKind::State { from: self.state, to, cause });
            self.state = to;
        }
    }

    fn monitor_gains(&self) -> Gains {
        Gains {
            stiffness: Vector7::from(self.resolved.monitor_stiffness),
            damping: Vector7::from(self.resolved.monitor_damping),
            add_torque: Vector7::zeros(),
        }
    }

    /// `friOpen`: counters reset, MON, the configured strategy, the robot held where it is.
    fn open(&mut self) {
        self.counter = SendCounter::new(self.config.first_seq);
        self.refl = 0;
        self.remote_seq = SeqTracker::new();
        self.window.clear();
        self.statistics = InterfaceStatistics::default();
        self.miss_counter = 0;
        self.quality = Quality::Unacceptable;
        self.good_cycles = 0;
        self.missed_in_row = 0;
        self.last_flags = None;
        self.latched_flags = CommandFlags::empty();
        self.error_code = 0;
        self.last_cmd = None;
        self.unmirrored = None;
        self.start_armed = true;
        self.start_waiting_reported = false;
        match self.program() {
            KrlProgram::Lwrd => self.status = STATUS_MON,
            KrlProgram::Stanford => {
                // FRIControl.src: the user data cleared, the close token chosen from the
                // request left by the last run (30, or 40 after a run closed with 30),
                // `friOpen(2)`, its message, then status 10.
                let token = match self.krl_in[REQUEST_INDEX] {
                    30 => 40,
                    _ => 30,
                };
                self.status = 0;
                self.stanford = Stanford {
                    pc: StanfordPc::Opened,
                    wake: self.time() + STANFORD_MESSAGE_WAIT,
                    token,
                };
            }
        }
        let strategy = ControlStrategy::from_krl_strategy(self.config.strategy)
            .unwrap_or(ControlStrategy::JointImpedance);
        if strategy != self.strategy {
            self.push_event(EventKind::Strategy { from: self.strategy, to: strategy });
            self.strategy = strategy;
        }
        self.cmd_jnt_pos = *self.plant.q();
        self.hold_here();
        if self.brakes {
            self.brakes = false;
            self.push_event(EventKind::Brakes { on: false });
        }
        self.phase = Phase::Open;
        self.set_state(FriState::Monitor, StateCause::Open);
    }

    /// The setpoint becomes the robot's present position, with the default impedance.
    fn hold_here(&mut self) {
        let q = *self.plant.q();
        self.offset = q - self.cmd_jnt_pos;
        self.target = q;
        self.prev_target = q;
        self.gains = self.monitor_gains();
    }

    fn update_power(&mut self) {
        let t = self.time();
        let windowed = self.config.power_off.iter().any(|w| w.start <= t && t < w.end);
        let on = self.base_power && !windowed;
        if on != self.power {
            self.power = on;
            self.push_event(EventKind::Power { on });
            self.plant_hold();
            self.hold_here();
        }
    }

    fn advance_phase(&mut self) {
        match self.phase {
            Phase::Closing(left) if left <= 1 => match self.config.handshake.on_close {
                OnClose::Exit => self.phase = Phase::Finished,
                OnClose::Reopen => {
                    self.phase = Phase::Silent(
                        self.config.handshake.reopen_ms.div_ceil(self.period_ms).max(1),
                    );
                }
            },
            Phase::Closing(left) => {
                if left == 2 {
                    // The last datagram of the phase: friClose.
                    self.set_state(FriState::Off, StateCause::Close);
                }
                self.phase = Phase::Closing(left - 1);
            }
            Phase::Silent(left) if left <= 1 => self.open(),
            Phase::Silent(left) => self.phase = Phase::Silent(left - 1),
            Phase::Open | Phase::Finished => {}
        }
    }

    /// A check's condition holds: report it (once per episode) and react.
    fn fire(&mut self, check: Check, detail: CheckDetail) -> bool {
        let reaction = self.config.checks.reaction(check);
        if reaction == Reaction::Off {
            return false;
        }
        let index = check.code() as usize;
        self.failing_now[index] = true;
        if !self.failing[index] {
            self.push_event(EventKind::Check { check, reaction, detail });
            self.counters.checks[index] += 1;
            // Keep `failing` set for the rest of this cycle too (checks inside the servo
            // ticks).
            self.failing[index] = true;
        }
        self.error_code = check.code();
        if reaction < Reaction::Monitor {
            return false;
        }
        if self.state == FriState::Command {
            self.set_state(FriState::Monitor, StateCause::Fallback(check));
            if self.program() == KrlProgram::Lwrd {
                // lwrd.src reports the fall-back; the Stanford program keeps its 20 until
                // a friStop request.
                self.status = STATUS_MON;
            }
            self.hold_here();
        }
        if reaction == Reaction::Brakes && !self.brakes {
            self.brakes = true;
            self.push_event(EventKind::Brakes { on: true });
            self.plant_hold();
            self.hold_here();
        }
        true
    }

    /// Velocities to zero, position kept.
    fn plant_hold(&mut self) {
        let q = *self.plant.q();
        // A finite state stays finite.
        let _ = self.plant.set_state(q, Vector7::zeros());
    }

    fn process(&mut self, answer: Option<CmdDatagram>, sent: &Sent) {
        if self.state == FriState::Command {
            let min = Quality::from(self.config.checks.quality.min);
            if self.quality < min {
                let detail = CheckDetail {
                    joint: None,
                    value: f64::from(self.quality.as_u16()),
                    limit: f64::from(min.as_u16()),
                };
                self.fire(Check::Quality, detail);
            }
        }
        let Some(cmd) = answer else {
            if self.state == FriState::Command {
                self.missed_in_row += 1;
                let bridge = self.config.checks.missing.bridge_cycles;
                if self.missed_in_row > bridge {
                    let detail = CheckDetail {
                        joint: None,
                        value: f64::from(self.missed_in_row),
                        limit: f64::from(bridge),
                    };
                    self.fire(Check::CommandMissing, detail);
                } else {
                    // Bridged: the last command is held.
                    self.prev_target = self.target;
                }
            }
            return;
        };
        self.missed_in_row = 0;
        self.apply_command(&cmd, sent);
        self.krl_in = cmd.krl.int_data;
        self.last_cmd = Some(cmd);
        if self.state != FriState::Off && self.program() == KrlProgram::Lwrd {
            self.lwrd_program(&cmd);
        }
    }

    fn mirror_error(&self, command: &CommandData, sent: &Sent) -> Option<CheckDetail> {
        if !command.flags.contains(CommandFlags::JNT_POS) {
            return None;
        }
        // Mirrored: the setpoint sent back (KUKA's sample remote), or the measured position
        // (the Stanford FRI-Library's, which works on real robots): either way the switch to
        // CMD moves nothing. Not mirrored: a joint far from both.
        let tolerance = self.config.checks.not_mirrored.tolerance;
        (0..N)
            .map(|j| {
                let jnt_pos = f64::from(command.jnt_pos[j]);
                let to_setpoint = jnt_pos - f64::from(sent.mirror[j]);
                let to_measured = jnt_pos - f64::from(sent.q_msr[j]);
                (j, if to_setpoint.abs() <= to_measured.abs() { to_setpoint } else { to_measured })
            })
            .find(|(_, e)| e.abs() > tolerance)
            .map(|(j, e)| CheckDetail { joint: Some(j), value: e, limit: tolerance })
    }

    fn apply_command(&mut self, cmd: &CmdDatagram, sent: &Sent) {
        let c = &cmd.command;
        if let Err(bad) = cmd.check_finite() {
            let detail = CheckDetail {
                joint: Some(bad.index),
                value: f64::from(bad.value),
                limit: f64::NAN,
            };
            self.fire(Check::InvalidCommand, detail);
            return;
        }
        if self.state != FriState::Command {
            if self.last_flags != Some(c.flags) {
                let from = self.last_flags.unwrap_or(CommandFlags::empty());
                self.push_event(EventKind::Flags { from, to: c.flags });
            }
            self.last_flags = Some(c.flags);
            if sent.commanding {
                // It answers a measurement that said CMD (the fall-back came in this cycle).
                self.unmirrored = None;
                return;
            }
            // In MON the command is not applied: how far it is from the mirror matters at
            // the switch to CMD (friStart looks at it), and releases the brakes once small.
            self.unmirrored = self.mirror_error(c, sent);
            if self.unmirrored.is_none() && self.brakes {
                self.brakes = false;
                self.push_event(EventKind::Brakes { on: false });
            }
            return;
        }
        // Command mode.
        self.last_flags = Some(c.flags);
        if c.flags != self.latched_flags {
            let detail = CheckDetail {
                joint: None,
                value: f64::from(c.flags.bits()),
                limit: f64::from(self.latched_flags.bits()),
            };
            if self.fire(Check::FlagsChanged, detail) {
                return;
            }
        }
        let impedance = self.strategy == ControlStrategy::JointImpedance;
        if impedance {
            let l = self.config.limits;
            let out_of = |values: &[f32; N], max: f64| {
                (0..N).find(|&j| !(0.0..=max).contains(&f64::from(values[j])))
            };
            for (flag, values, max) in [
                (CommandFlags::JNT_STIFF, &c.jnt_stiffness, l.max_stiffness),
                (CommandFlags::JNT_DAMP, &c.jnt_damping, l.max_damping),
            ] {
                if c.flags.contains(flag)
                    && let Some(j) = out_of(values, max)
                {
                    let detail =
                        CheckDetail { joint: Some(j), value: f64::from(values[j]), limit: max };
                    if self.fire(Check::InvalidCommand, detail) {
                        return;
                    }
                }
            }
            if c.flags.contains(CommandFlags::JNT_TRQ) {
                let max = &self.resolved.max_add_jnt_trq;
                if let Some(j) = (0..N).find(|&j| f64::from(c.add_jnt_trq[j]).abs() > max[j]) {
                    let detail = CheckDetail {
                        joint: Some(j),
                        value: f64::from(c.add_jnt_trq[j]),
                        limit: max[j],
                    };
                    if self.fire(Check::TorqueLimit, detail) {
                        return;
                    }
                }
            }
        }
        if !self.power {
            // Drives off: the remote must mirror; nothing is applied.
            if let Some(detail) = self.mirror_error(c, sent) {
                self.fire(Check::NotMirrored, detail);
            }
            return;
        }
        let new_target = if c.flags.contains(CommandFlags::JNT_POS) {
            from_f32(&c.jnt_pos)
        } else {
            self.target
        };
        let s = self.config.checks.speed_limit;
        if s.velocity_factor > 0.0 {
            let factor = s.velocity_factor * self.config.safety_factor;
            let speed = (new_target - self.target) / self.period;
            if let Some(j) = (0..N).find(|&j| speed[j].abs() > factor * self.velocity_limits[j]) {
                let detail = CheckDetail {
                    joint: Some(j),
                    value: speed[j],
                    limit: factor * self.velocity_limits[j],
                };
                if self.fire(Check::SpeedLimit, detail) {
                    return;
                }
            }
        }
        if s.max_deviation > 0.0 {
            let q_msr = from_f32(&sent.q_msr);
            if let Some(j) = (0..N).find(|&j| (new_target[j] - q_msr[j]).abs() > s.max_deviation) {
                let detail = CheckDetail {
                    joint: Some(j),
                    value: new_target[j] - q_msr[j],
                    limit: s.max_deviation,
                };
                if self.fire(Check::SpeedLimit, detail) {
                    return;
                }
            }
        }
        self.prev_target = self.target;
        self.target = new_target;
        self.offset = new_target - self.cmd_jnt_pos;
        let monitor = self.monitor_gains();
        self.gains = if impedance {
            let pick = |flag: CommandFlags, values: &[f32; N], default: Vector7| {
                if c.flags.contains(flag) { from_f32(values) } else { default }
            };
            Gains {
                stiffness: pick(CommandFlags::JNT_STIFF, &c.jnt_stiffness, monitor.stiffness),
                damping: pick(CommandFlags::JNT_DAMP, &c.jnt_damping, monitor.damping),
                add_torque: pick(CommandFlags::JNT_TRQ, &c.add_jnt_trq, Vector7::zeros()),
            }
        } else {
            Gains {
                stiffness: Vector7::from(self.resolved.position_stiffness),
                damping: Vector7::from(self.resolved.position_damping),
                add_torque: Vector7::zeros(),
            }
        };
    }

    /// The KRL program the controller runs.
    pub fn program(&self) -> KrlProgram {
        self.config.handshake.program
    }

    /// A strategy wanted by the remote (`$FRI_FRM_INT[15]`): carried out in MON, if it is
    /// joint position (10) or joint impedance (30); otherwise refused (check 8).
    fn commit_strategy(&mut self, requested: i32) {
        if requested == 0 || Some(requested) == self.strategy.krl_strategy() {
            return;
        }
        match ControlStrategy::from_krl_strategy(requested) {
            Some(to @ (ControlStrategy::Position | ControlStrategy::JointImpedance))
                if self.state == FriState::Monitor =>
            {
                self.push_event(EventKind::Strategy { from: self.strategy, to });
                self.strategy = to;
            }
            _ => {
                let detail = CheckDetail {
                    joint: None,
                    value: f64::from(requested),
                    limit: f64::from(self.strategy.krl_strategy().unwrap_or(0)),
                };
                self.fire(Check::StrategyRefused, detail);
            }
        }
    }

    /// lwrd's program (`config/krl/lwrd.src`) reads the remote's requests, in the cycle
    /// whose answer carries them.
    fn lwrd_program(&mut self, cmd: &CmdDatagram) {
        let request = cmd.krl.int_data[REQUEST_INDEX];
        self.commit_strategy(cmd.krl.int_data[STRATEGY_INDEX]);
        if request != REQUEST_START {
            self.start_armed = true;
            self.start_waiting_reported = false;
        }
        match (request, self.state) {
            (REQUEST_START, FriState::Monitor) if self.start_armed => self.try_start(cmd),
            (REQUEST_STOP, FriState::Command) => {
                self.stop();
                self.status = STATUS_MON;
            }
            (REQUEST_CLOSE, FriState::Monitor | FriState::Command) => {
                // As lwrd.src: out of command mode first, status 30 for the program's wait,
                // then friClose (one datagram with state OFF), then silence.
                if self.state == FriState::Command {
                    self.stop();
                }
                self.status = STATUS_CLOSED;
                self.phase = Phase::Closing(self.config.handshake.close_cycles.max(1) + 1);
                self.hold_here();
            }
            _ => {}
        }
    }

    /// The Stanford program (`FRIControl.src` of the Stanford FRI-Library) at the end of a
    /// cycle: the statements whose wait is over, in program order, on the user data of the
    /// last command received. Its loop, every 50 ms: a start request (10) while its status
    /// is not 20 commits the strategy wanted, shows it (0.3 s), calls `friStart(1.0)`
    /// (once: the controller enters CMD or not), shows the result (0.3 s) and sets status
    /// 20; a stop request (20) while its status is not 10 calls `friStop`, shows it
    /// (0.3 s) and sets status 10; the request equal to its close token ends the loop
    /// (`friStop` and its message first if the status is 20), then `friClose`.
    fn stanford_program(&mut self) {
        let t = self.time();
        // At most one pass through the loop's statements per cycle.
        for _ in 0..8 {
            if t + 1e-9 < self.stanford.wake {
                return;
            }
            let request = self.krl_in[REQUEST_INDEX];
            let (next, wait) = match self.stanford.pc {
                StanfordPc::Opened => {
                    self.status = STATUS_MON;
                    (StanfordPc::StartIf, 0.0)
                }
                StanfordPc::StartIf
                    if request == REQUEST_START && self.status != STATUS_STARTED =>
                {
                    self.commit_strategy(self.krl_in[STRATEGY_INDEX]);
                    (StanfordPc::StartCall, STANFORD_MESSAGE_WAIT)
                }
                StanfordPc::StartIf => (StanfordPc::StopIf, 0.0),
                StanfordPc::StartCall => {
                    self.stanford_start();
                    (StanfordPc::Started, STANFORD_MESSAGE_WAIT)
                }
                StanfordPc::Started => {
                    self.status = STATUS_STARTED;
                    (StanfordPc::StopIf, 0.0)
                }
                StanfordPc::StopIf if request == REQUEST_STOP && self.status != STATUS_MON => {
                    if self.state == FriState::Command {
                        self.stop();
                    }
                    (StanfordPc::Stopped, STANFORD_MESSAGE_WAIT)
                }
                StanfordPc::StopIf => (StanfordPc::Until, STANFORD_LOOP_WAIT),
                StanfordPc::Stopped => {
                    self.status = STATUS_MON;
                    (StanfordPc::Until, STANFORD_LOOP_WAIT)
                }
                StanfordPc::Until if request == self.stanford.token => {
                    if self.status == STATUS_STARTED {
                        if self.state == FriState::Command {
                            self.stop();
                        }
                        (StanfordPc::Close, STANFORD_MESSAGE_WAIT)
                    } else {
                        (StanfordPc::Close, 0.0)
                    }
                }
                StanfordPc::Until => (StanfordPc::StartIf, 0.0),
                StanfordPc::Close => {
                    // After friStop's message, status 10; friClose: one datagram with state
                    // OFF, then silence (its status 30 is set after friClose, never sent).
                    self.status = STATUS_MON;
                    self.set_state(FriState::Off, StateCause::Close);
                    self.phase = Phase::Closing(1);
                    self.hold_here();
                    return;
                }
            };
            self.stanford.pc = next;
            self.stanford.wake = t + wait;
        }
    }

    /// `friStop` in CMD: MON, the robot held at the last commanded position (the program
    /// sets its status).
    fn stop(&mut self) {
        self.set_state(FriState::Monitor, StateCause::Stop);
        self.prev_target = self.target;
        self.gains = self.monitor_gains();
    }

    /// lwrd's program and a start request in MON: it waits for the quality and the drives,
    /// then calls `friStart` once (`rearm_after_fallback`: the request is used up until
    /// withdrawn, whether the KRC then enters CMD or refuses it).
    fn try_start(&mut self, cmd: &CmdDatagram) {
        let needed = self.config.handshake.start_cycles;
        if self.brakes || self.good_cycles < needed {
            if !self.start_waiting_reported {
                self.start_waiting_reported = true;
                self.push_event(EventKind::StartWaiting {
                    quality: self.quality,
                    good_cycles: self.good_cycles,
                    needed,
                    braked: self.brakes,
                });
            }
            return;
        }
        if self.config.handshake.rearm_after_fallback {
            self.start_armed = false;
        }
        if self.fri_start(cmd) {
            self.status = STATUS_STARTED;
            self.error_code = 0;
            self.start_waiting_reported = false;
        }
    }

    /// The Stanford program's `friStart(1.0)`, called once whatever the link: it fails
    /// (MON stays) while the brakes are applied or the quality does not allow commanding
    /// (below OK: the quality is itself an average over the last 100 datagrams, KUKA's "for
    /// some time"), or if the controller's own checks of the last command fail.
    fn stanford_start(&mut self) {
        let cmd = self.last_cmd;
        match cmd {
            Some(cmd) if !self.brakes && self.quality >= Quality::Ok => {
                self.fri_start(&cmd);
            }
            _ => self
                .push_event(EventKind::StartFailed { quality: self.quality, braked: self.brakes }),
        }
    }

    /// `friStart` as the controller carries it out: refused while the position is not
    /// mirrored or the command is invalid, or if `addJntTrq` is not near zero (check 4);
    /// otherwise CMD, the command flags latched. Whether CMD was entered.
    fn fri_start(&mut self, cmd: &CmdDatagram) -> bool {
        let c = &cmd.command;
        let invalid = self.failing_now[Check::InvalidCommand.code() as usize]
            && self.config.checks.reaction(Check::InvalidCommand) >= Reaction::Monitor;
        if invalid {
            return false;
        }
        if let Some(detail) = self.unmirrored
            && self.fire(Check::NotMirrored, detail)
        {
            return false;
        }
        if self.strategy == ControlStrategy::JointImpedance
            && c.flags.contains(CommandFlags::JNT_TRQ)
        {
            let limit = self.config.checks.torque_not_initialised.limit;
            if let Some(j) = (0..N).find(|&j| f64::from(c.add_jnt_trq[j]).abs() > limit) {
                let detail =
                    CheckDetail { joint: Some(j), value: f64::from(c.add_jnt_trq[j]), limit };
                if self.fire(Check::TorqueNotInitialised, detail) {
                    return false;
                }
            }
        }
        self.latched_flags = c.flags;
        self.missed_in_row = 0;
        self.set_state(FriState::Command, StateCause::Start);
        true
    }

    /// The position and velocity the joint controller feeds back: the plant's `(q, q̇)`
    /// with rigid joints; with elastic ones the motors' (collocated, as the DLR/KUKA
    /// controllers do), the position as `θ̄ = θ − K⁻¹ g_KRC(θ̄)` (one fixed-point step from
    /// `θ`): the link position the motor position stands for under gravity.
    fn feedback(&self) -> (Vector7, Vector7) {
        match self.plant.elastic() {
            None => (*self.plant.q(), *self.plant.dq()),
            Some(joints) => {
                let theta = self.plant.theta();
                let sag = self.model.gravity_torque(theta).component_div(&joints.stiffness);
                (theta - sag, *self.plant.dtheta())
            }
        }
    }

    /// The law for one servo tick at the plant's state, towards `q_ref` moving at `dq_ref`
    /// (the damping acts on `dq_ref − q̇`): the desired joint torque.
    fn law(&self, q_ref: &Vector7, dq_ref: &Vector7, gains: &Gains) -> Vector7 {
        let (q, dq) = self.feedback();
        let g = self.model.gravity_torque(&q);
        let m: SMatrix<f64, N, N> = self.model.mass_matrix(&q);
        Vector7::from_fn(|j, _| {
            let k = gains.stiffness[j];
            let inertia = m[(j, j)] + self.apparent_inertia[j];
            let damping = 2.0 * gains.damping[j] * (k * inertia).max(0.0).sqrt();
            k * (q_ref[j] - q[j]) + damping * (dq_ref[j] - dq[j]) + gains.add_torque[j] + g[j]
        })
    }

    /// The motor torque for the desired joint torque `tau_d`: `tau_d` itself with rigid
    /// joints, the torque loop's output with elastic ones, within the effort limits.
    fn drive(&self, tau_d: &Vector7) -> Vector7 {
        let tau_m = match (&self.torque_loop, self.plant.joint_torque()) {
            (Some(control), Some(tau_j)) => {
                let rate = self.plant.joint_torque_rate().unwrap_or_default();
                control.motor_torque(tau_d, &tau_j, &rate)
            }
            _ => *tau_d,
        };
        Vector7::from_fn(|j, _| tau_m[j].clamp(-self.effort_limits[j], self.effort_limits[j]))
    }

    fn held(&self) -> bool {
        self.brakes || !self.power || self.state == FriState::Off || self.phase != Phase::Open
    }

    /// Holds the plant (velocities to zero) and reports the torque the brakes take.
    fn hold_plant(&mut self) {
        self.plant_hold();
        let q = *self.plant.q();
        let t = self.plant.t();
        self.tau_motor = self.plant.model().gravity_torque(&q) - self.plant.external_torque(t, &q);
    }

    fn integrate(&mut self) -> Result<(), KrcError> {
        let t_end = (self.cycle + 1) as f64 * self.period;
        let ticks = self.period_ms * self.config.servo_ticks_per_ms;
        let dt = self.period / f64::from(ticks);
        for i in 0..ticks {
            if self.held() {
                self.hold_plant();
                break;
            }
            let commanding = self.state == FriState::Command;
            let gains = if commanding { self.gains } else { self.monitor_gains() };
            let s = f64::from(i + 1) / f64::from(ticks);
            let q_ref = self.prev_target + (self.target - self.prev_target) * s;
            // Strategy 10 is a position loop: its damping acts on the velocity error of the
            // interpolated command. The impedance law damps the joint velocity itself.
            let dq_ref = if commanding && self.strategy == ControlStrategy::Position {
                (self.target - self.prev_target) / self.period
            } else {
                Vector7::zeros()
            };
            let mut tau = self.law(&q_ref, &dq_ref, &gains);
            if commanding {
                let factor = self.config.checks.torque_limit.effort_factor;
                if let Some(j) = (0..N).find(|&j| tau[j].abs() > factor * self.effort_limits[j]) {
                    let detail = CheckDetail {
                        joint: Some(j),
                        value: tau[j],
                        limit: factor * self.effort_limits[j],
                    };
                    if self.fire(Check::TorqueLimit, detail) {
                        if self.held() {
                            self.hold_plant();
                            break;
                        }
                        tau = self.law(
                            &self.target.clone(),
                            &Vector7::zeros(),
                            &self.monitor_gains(),
                        );
                    }
                }
            }
            for j in 0..N {
                tau[j] = tau[j].clamp(-self.effort_limits[j], self.effort_limits[j]);
            }
            self.tau_motor = self.drive(&tau);
            self.plant.step(&self.tau_motor, dt)?;
            let s = self.config.checks.speed_limit;
            if self.state == FriState::Command && s.velocity_factor > 0.0 {
                let factor = s.velocity_factor * self.config.safety_factor;
                let dq = *self.plant.dq();
                if let Some(j) = (0..N).find(|&j| dq[j].abs() > factor * self.velocity_limits[j]) {
                    let detail = CheckDetail {
                        joint: Some(j),
                        value: dq[j],
                        limit: factor * self.velocity_limits[j],
                    };
                    self.fire(Check::SpeedLimit, detail);
                }
            }
        }
        self.prev_target = self.target;
        self.plant.set_time(t_end);
        Ok(())
    }

    fn update_temperatures(&mut self) {
        let c = &self.config.temperature;
        let a = self.period / c.time_constant;
        for j in 0..N {
            let steady = c.ambient + c.heating * self.tau_motor[j] * self.tau_motor[j];
            self.temperature[j] += a * (steady - self.temperature[j]);
        }
    }
}

//! The FRI session of the LWR (7 joints, as FRI 1.x fixes): what the daemon answers to every measurement datagram, as the state
//! machine below and the KRC's rules as the public FRI 1.x clients (the Stanford
//! FRI-Library) describe them; `docs/robot-pc.md` lists what to check on a real controller.
//!
//! ```text
//! Waiting ──packet──▶ Monitoring ──start──▶ Starting ──KRC in CMD, drives on──▶ Engaging
//!    ▲                  ▲    ▲   ◀─start_timeout─┘                                │ blended in
//!    │                  │    └──────────── Stopping ◀──stop── Running ◀──────────┘
//!    │                  │                      (blend out, friStop)
//!  (silence_timeout)    └── recover ── Faulted ◀── Braking ◀── any fault
//!    ▲
//!    └── friClose (OFF) or silence ── Closing ◀──close── Monitoring, Faulted
//! ```
//!
//! - **One FRI session at a time**: it begins with the first valid measurement and ends
//!   when the robot is silent for `silence_timeout` (wall clock, [`Session::on_silence`])
//!   or its counter restarts (a datagram more than [`REORDER_WINDOW`] behind the newest,
//!   or further ahead than `silence_timeout` of periods). Its end cancels the request it
//!   carried (an `engage` waiting in `Starting`, anything queued) with the reason
//!   ([`LastRequest`]), and goes back to `Waiting`; while commanding it is a fault
//!   ([`Fault::LinkLost`], [`Fault::ControllerRestart`]). `Faulted` stays `Faulted`.
//! - **Silence while commanding**: more than `max_missed` periods without a measurement →
//!   [`Fault::LinkLost`] and `Faulted` at once: there is nothing to brake with, and the
//!   KRC, unanswered, falls back to monitor mode and holds the robot by itself. Should the
//!   robot come back still in CMD, `Faulted` brakes again (`Braking`, then `friStop`).
//! - **Clock**: the session's time is the robot's sequence count times the period, gaps
//!   included, from 0 at the first measurement; it stands still while the robot is silent
//!   and while `Waiting`. A **missed** measurement is one the robot's counter skipped,
//!   counted once when the next one arrives (`counters.missed`).
//!
//! - **Commands**: flags fixed once, joint impedance with added torque (`0x0035`), stiffness
//!   and damping sent as zero. `jntPos` mirrors the KRC: `cmdJntPos + cmdJntPosFriOffset`
//!   in MON or with drives off, `msrJntPos` in CMD (so the KRC's interpolator and speed
//!   limit see no deviation). `addJntTrq` is zero except in CMD with drives on.
//! - **Handshake** through the KRL user data, as the KRL program on the KRC expects it
//!   (`session.program`, [`fri_protocol::krl`]: lwrd's own or the Stanford FRI-Library's):
//!   `intData[14]` = strategy 30, `intData[15]` = 10 to ask for `friStart`, 20 for
//!   `friStop`, the program's close request in `Closing`. The interface state is read from
//!   the measurement itself; the program's status only where the Stanford program needs it
//!   (a start after a fall-back first asks for `friStop` until its status is back to 10).
//! - **Engaging**: the desired values are latched at the pose where CMD begins and the
//!   torque is blended in over `blend_time`, so nothing jumps. **Stopping** blends it out
//!   before asking for `friStop`.
//! - **Torque sent**: `addJntTrq = τ − g_robot` when the robot compensates gravity
//!   (`gravity_compensation = "robot"`, the real LWR: the KRC adds the gravity it reports in
//!   `msr.data.gravity`, so the joints receive exactly our `τ`, our model's gravity and
//!   payload included), `τ` when it does not.
//! - **Teaching** ([`Session::teach`], `Running` only): every level's stiffness term is
//!   scaled down to zero over a ramp (damping and gravity compensation stay), then the
//!   desired values follow the measured pose; leaving it holds the measured pose and ramps
//!   the stiffness back in. Every safety limit below stays on.
//! - **Safety** (each limit from [`SessionConfig`]): a non-finite input or output, a joint
//!   past its position margin or velocity limit, a task error past its bound, a level's
//!   pivot ratio below `controller.min_pivot` (a singularity, unless the damped fallback is
//!   configured), too many
//!   missing packets, the KRC leaving CMD by itself, or the quality falling below the
//!   minimum → **Braking** (joint damping only, for `brake_time`) → `friStop` requested →
//!   **Faulted**, which refuses motion until [`Request::Recover`]. Torques are saturated to
//!   a fraction of the URDF effort and rate-limited; both are counted.
//!
//! # Real-time
//!
//! [`Session::on_measurement`] and [`Session::on_silence`] do not allocate, lock, log or
//! make system calls; building a session allocates.

use crate::control::Gains;
use crate::control::{Controller, Desired, VelocityEstimator};
use crate::trajectory::Plan;
use fri_protocol::{
    CmdDatagram, CommandData, CommandFlags, FriState, KrlData, KrlProgram, MsrDatagram, Quality,
    SendCounter, SeqEvent, SeqTracker, krl,
};
use nalgebra::SVector;
use std::time::Instant;

/// Joints of an FRI robot.
pub const N: usize = fri_protocol::NUM_JOINTS;

/// A joint vector.
type Joints = SVector<f64, N>;

/// A measurement's place on the session's clock ([`Session::tick`]).
#[derive(Debug, Clone, Copy)]
struct Tick {
    /// The session's time [s].
    now: f64,
    /// Since the last measurement [s] (gaps included).
    dt: f64,
    /// The session was `Waiting` before this measurement.
    was_waiting: bool,
}

/// Where the session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum State {
    /// No measurement yet (or none for a while).
    Waiting,
    /// FRI in MON: mirroring, no torque.
    Monitoring,
    /// `friStart` requested; waiting for CMD with drives on.
    Starting,
    /// CMD: the torque is being blended in.
    Engaging,
    /// CMD: holding or tracking.
    Running,
    /// Blending out, then `friStop`.
    Stopping,
    /// A fault: joint damping only.
    Braking,
    /// After a fault: no motion until recovered.
    Faulted,
    /// The KRL program asked to close FRI and end (`friClose`); the FRI session ends with
    /// it.
    Closing,
}

/// Why the session stopped the robot. `Copy`, numbers only.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Fault {
    /// A measured value was not finite.
    #[error("non-finite {field}[{index}] in the measurement")]
    NonFiniteInput {
        /// The datagram field.
        field: &'static str,
        /// Its index.
        index: usize,
    },
    /// The controller produced a non-finite torque.
    #[error("non-finite commanded torque on joint {joint}")]
    NonFiniteTorque {
        /// 0-based joint.
        joint: usize,
    },
    /// A joint came closer to its position limit than the margin.
    #[error("joint {joint} at {q:.4} rad, within the margin of its limit {limit:.4} rad")]
    PositionLimit {
        /// 0-based joint.
        joint: usize,
        /// Its position \[rad\].
        q: f64,
        /// The limit it approached \[rad\].
        limit: f64,
    },
    /// A joint moved faster than allowed.
    #[error("joint {joint} at {dq:.3} rad/s, limit {limit:.3} rad/s")]
    VelocityLimit {
        /// 0-based joint.
        joint: usize,
        /// Its velocity [rad/s].
        dq: f64,
        /// The limit [rad/s].
        limit: f64,
    },
    /// A level's task error grew past its bound.
    #[error("level {level} error {error:.4} past its bound {bound:.4}")]
    TaskError {
        /// 1-based level.
        level: usize,
        /// The error norm (m or rad).
        error: f64,
        /// The bound.
        bound: f64,
    },
    /// Too many measurements in a row did not arrive.
    #[error("{missed} measurements missing in a row (at most {allowed})")]
    MissedPackets {
        /// Missing in a row.
        missed: u32,
        /// Allowed.
        allowed: u32,
    },
    /// The KRC left CMD (or cut the drives) while we were commanding.
    #[error(
        "the KRC left command mode (state {state:?}, power {power:#x}, {})",
        krl_code(*code)
    )]
    KrcLeftCommand {
        /// The interface state it reported.
        state: FriState,
        /// Its drive power bits.
        power: u16,
        /// The KRL program's error code (lwrd's program: `msr.krl.intData[14]`; 0: none, and
        /// always 0 for the Stanford program, which reports none).
        code: i32,
    },
    /// No measurement for longer than `max_missed` periods while commanding (wall clock):
    /// the KRC, unanswered, has fallen back to monitor mode and holds the robot itself.
    #[error(
        "link lost: no measurement for {silent_ms:.1} ms while commanding (at most {allowed} \
         may be missing in a row); the KRC falls back to monitor mode and holds the robot"
    )]
    LinkLost {
        /// Time since the last measurement \[ms\].
        silent_ms: f64,
        /// `max_missed`.
        allowed: u32,
    },
    /// The KRC restarted its sequence counter (a reboot, `friClose`/`friOpen`) while
    /// commanding.
    #[error("the KRC restarted its counter (sequence {last} → {seq}) while commanding")]
    ControllerRestart {
        /// The newest sequence number before.
        last: u16,
        /// The one that showed the restart.
        seq: u16,
    },
    /// A level's pivot ratio fell below the floor (`controller.min_pivot`) with
    /// `controller.singularity = "fault"`: the task set is (nearly) singular at this pose.
    #[error(
        "level {level} is singular here: pivot ratio {pivot:.3e} below the floor {min_pivot:e} \
         (controller.min_pivot)"
    )]
    Singular {
        /// 1-based level.
        level: usize,
        /// Its smallest pivot ratio `d_j / ḡ_i` (dimensionless).
        pivot: f64,
        /// The floor.
        min_pivot: f64,
    },
    /// The link quality fell below the minimum while commanding.
    #[error("FRI quality {quality:?} below the minimum {minimum:?}")]
    Quality {
        /// Reported.
        quality: Quality,
        /// Required.
        minimum: Quality,
    },
}

/// The time of the trajectory being followed.
#[derive(Debug, Clone, Copy)]
struct Tracking {
    /// The plan's time [s] (NaN before the first cycle).
    time: f64,
    /// How fast it runs: 1, or less while stopping.
    rate: f64,
    /// Stopping over this long [s].
    stop_time: Option<f64>,
}

/// A value being ramped linearly from `from` to `to` over `duration` seconds, from the
/// first cycle it is applied in (the gains, the teaching's stiffness factor).
#[derive(Debug, Clone, Copy)]
struct Ramp<T> {
    from: T,
    to: T,
    /// Start \[s\] (NaN before the first cycle).
    start: f64,
    /// Length \[s\].
    duration: f64,
}

impl<T> Ramp<T> {
    fn new(from: T, to: T, duration: f64) -> Self {
        Self { from, to, start: f64::NAN, duration }
    }

    /// The fraction done at `now` \[s\], 0..=1; the first call starts the ramp.
    fn fraction(&mut self, now: f64) -> f64 {
        if self.start.is_nan() {
            self.start = now;
        }
        ((now - self.start) / self.duration).clamp(0.0, 1.0)
    }
}

/// The KRL program's code in words: its own checks (quality, strategy) report one; the
/// KRC's internal checks only show on the KCP.
fn krl_code(code: i32) -> String {
    match code {
        0 => "no KRL error code: see the KCP's message window for the KRC's reason".into(),
        c => format!("KRL error code {c}"),
    }
}

/// Why a request was dropped before it was carried out. `Copy`, numbers only.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Cancel {
    /// The FRI session ended: the KRL program closed FRI (`friClose`) as asked.
    #[error("the KRL program closed FRI (friClose) as asked: its FRI session ended")]
    Closed,
    /// The FRI session ended: no measurement for `session.silence_timeout`.
    #[error(
        "the robot fell silent for {silent_ms:.0} ms (session.silence_timeout): its FRI session ended"
    )]
    Silence {
        /// Time since the last measurement \[ms\].
        silent_ms: f64,
    },
    /// The FRI session ended: the KRC restarted its counter.
    #[error("the KRC restarted its counter (sequence {last} → {seq}): its FRI session ended")]
    ControllerRestart {
        /// The newest sequence number before.
        last: u16,
        /// The one that showed the restart.
        seq: u16,
    },
    /// The KRC runs FRI at a period the gains have not been checked at (yet).
    #[error(
        "the KRC runs FRI at {period_ms:.3} ms and the gains were checked at {checked_ms:.3} \
         ms: no engage until they pass the sampled-data check at {period_ms:.3} ms (the \
         status says whether they did)"
    )]
    PeriodUnchecked {
        /// The KRC's period (`desiredCmdSampleTime`) \[ms\].
        period_ms: f64,
        /// The period the gains were checked at \[ms\].
        checked_ms: f64,
    },
    /// The KRC did not switch to command mode with drives on within `session.start_timeout`.
    #[error(
        "the KRC did not switch to command mode with drives on within {seconds} s \
         (session.start_timeout): state {state:?}, quality {quality:?}, power {power:#x}, {}",
        krl_code(*code)
    )]
    StartTimeout {
        /// `session.start_timeout` \[s\].
        seconds: f64,
        /// The interface state last reported.
        state: FriState,
        /// The quality last reported.
        quality: Quality,
        /// The drive power bits last reported.
        power: u16,
        /// The KRL program's code (lwrd's program: `msr.krl.intData[14]`; 0: none).
        code: i32,
    },
}

/// What became of a request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Waiting for the next measurement (a cycle boundary).
    Queued,
    /// Taken: the session changed state for it.
    Accepted,
    /// Not possible in the state it met; nothing changed.
    Ignored {
        /// That state.
        state: State,
    },
    /// Dropped before it was carried out.
    Cancelled(Cancel),
}

/// The last request and what became of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastRequest {
    /// The request.
    pub request: Request,
    /// What became of it.
    pub outcome: Outcome,
}

/// What the non-RT side asks of the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Engage: ask for `friStart`, blend the torque in, hold the pose.
    Start,
    /// Blend out and ask for `friStop`.
    Stop,
    /// Leave `Faulted` (back to `Monitoring`).
    Recover,
    /// Ask the KRL program to close FRI and end (from `Monitoring` or `Faulted`); `Stop`
    /// withdraws it while the program has not closed yet.
    Close,
}

/// Who compensates gravity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GravityCompensation {
    /// The KRC adds the gravity it reports (the real LWR): send `τ − g_robot`.
    Robot,
    /// Nobody does: send `τ`.
    None,
}

/// Limits and timings of a session (the `[session]` and `[safety]` parts of the daemon's
/// configuration).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    /// Time to blend the torque in at engage and out at stop \[s\].
    pub blend_time: f64,
    /// How long to brake before `friStop` \[s\].
    pub brake_time: f64,
    /// Joint damping while braking [N·m·s/rad].
    pub brake_damping: f64,
    /// Per-joint torque limit [N·m] (saturate and count).
    pub torque_limit: Joints,
    /// Largest change of the commanded torque per second [N·m/s] (saturate and count).
    pub torque_rate_limit: f64,
    /// Distance to the position limits that faults \[rad\].
    pub position_margin: f64,
    /// Velocity limits that fault [rad/s].
    pub velocity_limit: Joints,
    /// Bound of each level's task error that faults (`INFINITY`: none).
    pub task_error_bound: [f64; N],
    /// Measurements that may be missing in a row.
    pub max_missed: u32,
    /// Silence that ends the FRI session \[s\] (wall clock; as robot periods when the
    /// counter jumps ahead).
    pub silence_timeout: f64,
    /// Longest wait in `Starting` for the KRC to switch to CMD with drives on \[s\].
    pub start_timeout: f64,
    /// The lowest quality to keep commanding with.
    pub min_quality: Quality,
    /// Who compensates gravity.
    pub gravity_compensation: GravityCompensation,
    /// The KRL program on the KRC, whose handshake the session speaks.
    pub program: KrlProgram,
    /// The FRI period the gains were checked at (`controller.period`) \[s\]: an engage at
    /// another period the KRC reports waits until the non-RT side has checked the gains
    /// there ([`Session::approve_period`]).
    pub checked_period: f64,
}

impl SessionConfig {
    /// Safe defaults for `model`: blend 0.5 s, brake 0.5 s at 5 N·m·s/rad, torques limited
    /// to 90 % of the URDF effort and to 10 N·m per millisecond, faults at 0.05 rad from a
    /// position limit, at the URDF velocity limit, after 3 missing measurements, below OK;
    /// no task-error bound; the session ends after 1 s of silence, a start gives up after
    /// 10 s; the robot compensates gravity; lwrd's KRL program.
    pub fn defaults(model: &crate::model::Model<N>) -> Self {
        Self {
            blend_time: 0.5,
            brake_time: 0.5,
            brake_damping: 5.0,
            torque_limit: model.effort_limits() * 0.9,
            torque_rate_limit: 10_000.0,
            position_margin: 0.05,
            velocity_limit: model.velocity_limits(),
            task_error_bound: [f64::INFINITY; N],
            max_missed: 3,
            silence_timeout: 1.0,
            start_timeout: 10.0,
            min_quality: Quality::Ok,
            gravity_compensation: GravityCompensation::Robot,
            program: KrlProgram::Lwrd,
            checked_period: 1e-3,
        }
    }
}

/// Whether two FRI periods \[s\] are the same, within the rounding of the KRC's f32.
pub fn same_period(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-7
}

/// How far behind the newest a datagram may be and still count as overtaken on the way
/// (ignored); one further behind means the robot restarted its counter.
pub const REORDER_WINDOW: u16 = 64;

/// Counters the status reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// Measurements answered.
    pub cycles: u64,
    /// Measurement datagrams whose content was rejected (non-finite values).
    pub rejected: u64,
    /// Duplicates and old datagrams ignored.
    pub ignored: u64,
    /// Restarts of the robot's sequence counter followed (a datagram more than
    /// [`REORDER_WINDOW`] behind the newest, or more than `silence_timeout` ahead).
    pub resynced: u64,
    /// FRI sessions begun (the first valid measurement after `Waiting` or a restart).
    pub sessions: u64,
    /// Measurements missed: numbers the robot's counter skipped within an FRI session,
    /// counted once when the next measurement arrives (a silence is counted when the robot
    /// resumes, by the numbers it skipped; none while `Waiting`).
    pub missed: u64,
    /// The longest run of consecutive measurements missed (the largest gap).
    pub longest_miss_run: u64,
    /// Cycles with a saturated joint torque.
    pub torque_saturated: u64,
    /// Cycles with a rate-limited joint torque.
    pub rate_limited: u64,
}

/// The answer of a cycle that commands nothing: the reply header (`send`'s count), joint
/// impedance with no added torque, the joint-impedance strategy for the KRL program,
/// `jntPos` mirroring the KRC (what monitor mode requires).
pub(super) fn mirrored_reply(send: &mut SendCounter, msr: &MsrDatagram) -> CmdDatagram {
    let mut cmd = CmdDatagram {
        header: send.reply_header(&msr.header),
        krl: KrlData::default(),
        command: CommandData { flags: CommandFlags::JOINT_IMPEDANCE, ..CommandData::default() },
    };
    cmd.krl.int_data[krl::STRATEGY_INDEX] = krl::STRATEGY_JOINT_IMPEDANCE;
    cmd.command.jnt_pos = msr.data.mirror_jnt_pos();
    cmd
}

/// The FRI session.
#[derive(Debug)]
pub struct Session {
    config: SessionConfig,
    controller: Controller<N>,
    velocity: VelocityEstimator<N>,
    send: SendCounter,
    tracker: SeqTracker,
    state: State,
    /// Time of the last state change [s].
    since: f64,
    /// Time of the last measurement [s].
    last_time: f64,
    desired: Desired<N>,
    tracking: Option<Tracking>,
    gain_ramp: Option<Ramp<Gains<N>>>,
    stiffness_ramp: Option<Ramp<f64>>,
    /// Taught by hand: every level's stiffness ramped to zero.
    teaching: bool,
    /// Hold the measured pose at the next commanding cycle (leaving teaching).
    hold_measured: bool,
    last_tau: Joints,
    fault: Option<Fault>,
    counters: Counters,
    pending: Option<Request>,
    last_request: Option<LastRequest>,
    period: f64,
    /// Between the first valid measurement of an FRI session and its end.
    linked: bool,
    /// Whether the clock has started (the first measurement ever).
    started: bool,
    /// The sequence gap of the last answered measurement.
    last_gap: u32,
    /// In `Starting`: `friStart` has been asked for (before, a Stanford program still
    /// reporting its last start is asked for `friStop`).
    start_asked: bool,
    /// When the law ran in the last cycle (start, end), if it did: its errors are
    /// current, and the loop's cycle record times it.
    law_span: Option<(Instant, Instant)>,
    /// What the law ran on last, for [`Session::rehearse`].
    law_inputs: LawInputs,
}

/// The law's inputs of one step: joint positions \[rad\] and velocities \[rad/s\], the desired
/// values, the external joint torques \[N·m\].
#[derive(Debug, Clone, Copy, Default)]
struct LawInputs {
    q: Joints,
    dq: Joints,
    desired: Desired<N>,
    tau_ext: Joints,
}

impl Session {
    /// A session commanding through `controller`.
    pub fn new(
        config: SessionConfig,
        controller: Controller<N>,
        velocity: VelocityEstimator<N>,
    ) -> Self {
        Self {
            config,
            controller,
            velocity,
            send: SendCounter::new(1),
            tracker: SeqTracker::new(),
            state: State::Waiting,
            since: 0.0,
            last_time: 0.0,
            desired: Desired::default(),
            tracking: None,
            gain_ramp: None,
            stiffness_ramp: None,
            teaching: false,
            hold_measured: false,
            last_tau: SVector::zeros(),
            fault: None,
            counters: Counters::default(),
            pending: None,
            last_request: None,
            period: 1e-3,
            linked: false,
            started: false,
            last_gap: 0,
            start_asked: false,
            law_span: None,
            law_inputs: LawInputs::default(),
        }
    }

    /// The state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The fault that brought the session to `Braking`/`Faulted`, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// The counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The controller (its last output and decoupling).
    pub fn controller(&self) -> &Controller<N> {
        &self.controller
    }

    /// The joint velocity estimate of the last cycle [rad/s].
    pub fn dq(&self) -> &Joints {
        self.velocity.estimate()
    }

    /// The desired values of the last cycle.
    pub fn desired(&self) -> &Desired<N> {
        &self.desired
    }

    /// Queues a request; it acts at the next measurement of this FRI session (a cycle
    /// boundary). One queued before it was taken is replaced.
    pub fn request(&mut self, request: Request) {
        self.pending = Some(request);
        self.last_request = Some(LastRequest { request, outcome: Outcome::Queued });
    }

    /// The last request and what became of it.
    pub fn last_request(&self) -> Option<LastRequest> {
        self.last_request
    }

    /// The non-RT side checked the gains at `period` \[s\] (the KRC's): engaging there is
    /// allowed.
    ///
    /// # Real-time
    /// One store.
    pub fn approve_period(&mut self, period: f64) {
        self.config.checked_period = period;
    }

    /// The period the gains were checked at \[s\].
    pub fn checked_period(&self) -> f64 {
        self.config.checked_period
    }

    /// Whether an FRI session is on (from its first valid measurement to its end).
    pub fn linked(&self) -> bool {
        self.linked
    }

    /// The sequence gap of the last answered measurement: measurements missed just before
    /// it.
    pub fn last_gap(&self) -> u32 {
        self.last_gap
    }

    /// Whether the law ran in the last cycle, i.e. the controller's output (errors,
    /// energies) is this cycle's; it does not run while not commanding.
    pub fn law_ran(&self) -> bool {
        self.law_span.is_some()
    }

    /// When the law ran in the last cycle (its start and end), if it did.
    pub fn law_span(&self) -> Option<(Instant, Instant)> {
        self.law_span
    }

    /// Runs the law again on the last cycle's inputs, if it ran in the last cycle, so that its
    /// code and data are in the caches when the next measurement comes (the loop calls this
    /// as it wakes to busy-poll, `fri.busy_poll_us`, and again every 20 µs of the poll). The law is a function of its inputs:
    /// it leaves the controller as the last cycle left it, and changes nothing else.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls.
    pub fn rehearse(&mut self) {
        if self.law_span.is_some() {
            let LawInputs { q, dq, desired, tau_ext } = self.law_inputs;
            self.controller.step(&q, &dq, &desired, Some(&tau_ext));
        }
    }

    fn settle(&mut self, request: Request, outcome: Outcome) {
        self.last_request = Some(LastRequest { request, outcome });
    }

    /// Cancels what the FRI session carried: a queued request, a start waiting in
    /// `Starting`.
    fn cancel(&mut self, why: Cancel) {
        if let Some(request) = self.pending.take() {
            self.settle(request, Outcome::Cancelled(why));
        }
        if self.state == State::Starting {
            self.settle(Request::Start, Outcome::Cancelled(why));
        }
    }

    /// Ends the FRI session: its request is cancelled, the commanding faults, the sequence
    /// and velocity history is forgotten; `Waiting` (or `Faulted`, kept).
    fn end_link(&mut self, why: Cancel, fault: Fault) {
        self.cancel(why);
        if self.commanding() {
            self.fault.get_or_insert(fault);
        }
        // `Faulted` always carries its fault: it stays.
        let next = if self.fault.is_some() { State::Faulted } else { State::Waiting };
        self.enter(next, self.last_time);
        self.linked = false;
        self.tracker.reset();
        self.velocity.reset();
    }

    /// Starts following the plan passed to [`on_measurement`](Self::on_measurement) from
    /// the next cycle on, at its time 0 (the plan was made to begin at the desired values
    /// then: [`Plan::begin`] or [`Plan::with_approach`]).
    ///
    /// # Real-time
    /// No allocation.
    pub fn start_trajectory(&mut self) {
        self.tracking = Some(Tracking { time: f64::NAN, rate: 1.0, stop_time: None });
    }

    /// Decelerates the trajectory to a hold over `stop_time` \[s\]: its time runs slower and
    /// slower (rate 1 → 0, linearly), so that the desired values come to rest on the path.
    pub fn stop_trajectory(&mut self, stop_time: f64) {
        if let Some(t) = &mut self.tracking {
            t.stop_time = Some(stop_time.max(self.period));
        }
    }

    /// Ramps the controller's gains from where they are to `gains` over `ramp` seconds
    /// (linearly, row by row; `gains` validated by the sender).
    ///
    /// # Real-time
    /// No allocation.
    pub fn ramp_gains(&mut self, gains: Gains<N>, ramp: f64) {
        let from = self.controller.hierarchy().gains();
        self.gain_ramp = Some(Ramp::new(from, gains, ramp));
    }

    fn apply_gain_ramp(&mut self, now: f64) {
        let Some(ramp) = &mut self.gain_ramp else { return };
        let s = ramp.fraction(now);
        let gains = Gains::lerp(&ramp.from, &ramp.to, s);
        self.controller.hierarchy_mut().set_gains(&gains);
        if s >= 1.0 {
            self.gain_ramp = None;
        }
    }

    /// Teaching by hand. `on`: holds the current desired values (the trajectory is
    /// dropped) and ramps the factor of every level's stiffness from where it is to 0 over
    /// `ramp` seconds, linearly; the damping, the gravity compensation and every safety limit
    /// stay, so the arm yields to the hand against damping alone (once the factor is 0 the
    /// desired values follow the measured pose, so the task errors read 0). Off: at the next cycle the
    /// desired values become those of the measured pose (velocity zero), so nothing pulls
    /// the arm back, and the factor ramps back to 1 over `ramp` seconds. The factor is 1
    /// again at every engage. (`ramp` validated by the sender.)
    ///
    /// # Real-time
    /// No allocation.
    pub fn teach(&mut self, on: bool, ramp: f64) {
        if on {
            self.hold();
        } else {
            self.hold_measured = true;
        }
        self.teaching = on;
        let from = self.controller.stiffness_scale();
        let to = if on { 0.0 } else { 1.0 };
        self.stiffness_ramp = Some(Ramp::new(from, to, ramp));
    }

    /// Whether the arm is being taught by hand ([`teach`](Self::teach)).
    pub fn teaching(&self) -> bool {
        self.teaching
    }

    fn apply_stiffness_ramp(&mut self, now: f64) {
        let Some(ramp) = &mut self.stiffness_ramp else { return };
        let s = ramp.fraction(now);
        self.controller.set_stiffness_scale(ramp.from + (ramp.to - ramp.from) * s);
        if s >= 1.0 {
            self.stiffness_ramp = None;
        }
    }

    /// Holds the current desired values at once (velocity and acceleration zero).
    pub fn hold(&mut self) {
        self.tracking = None;
        self.desired.dx = SVector::zeros();
        self.desired.ddx = SVector::zeros();
    }

    /// How fast the trajectory's time runs (1; less while stopping).
    pub fn trajectory_rate(&self) -> f64 {
        self.tracking.as_ref().map_or(1.0, |t| t.rate)
    }

    /// Whether a trajectory is being followed, and its time \[s\] (at most the plan's
    /// duration: at its end the trajectory holds its last values).
    pub fn trajectory_time(&self) -> Option<f64> {
        self.tracking.as_ref().map(|t| if t.time.is_nan() { 0.0 } else { t.time })
    }

    /// The desired values of this cycle from the plan: its time advances by `rate · dt`;
    /// while stopping, `ẋ_des = rate · ẋ_plan`, `ẍ_des = rate² ẍ_plan + ṙate · ẋ_plan`.
    fn follow(&mut self, plan: Option<&Plan<N>>, dt: f64) {
        let (Some(t), Some(plan)) = (&mut self.tracking, plan) else {
            if self.tracking.take().is_some() {
                self.hold();
            }
            return;
        };
        let mut d_rate = 0.0;
        if t.time.is_nan() {
            t.time = 0.0;
        } else {
            if let Some(stop) = t.stop_time {
                d_rate = -1.0 / stop;
                t.rate = (t.rate + d_rate * dt).max(0.0);
            }
            // The plan ends at its duration: hold its last values there.
            t.time = (t.time + t.rate * dt).min(plan.duration());
        }
        let mut d = plan.at(t.time);
        let rate = t.rate;
        d.ddx = d.ddx * (rate * rate) + d.dx * if rate > 0.0 { d_rate } else { 0.0 };
        d.dx *= rate;
        self.desired = d;
        if rate == 0.0 {
            self.hold();
        }
    }

    /// The robot's time: measurement periods since the first one, gaps included \[s\]; it
    /// stands still while the robot is silent (each new FRI session continues one period
    /// after the last measurement of the one before).
    pub fn time(&self) -> f64 {
        self.last_time
    }

    /// The period of the measurements \[s\] (from the datagrams; 1 ms before the first).
    pub fn period(&self) -> f64 {
        self.period
    }

    fn enter(&mut self, state: State, now: f64) {
        self.state = state;
        self.since = now;
        self.start_asked = false;
        if state != State::Running {
            // Teaching is a way of running; the stiffness stays where it is (a disengage
            // blends out from it) until the next engage.
            self.teaching = false;
        }
        if !matches!(state, State::Engaging | State::Running | State::Stopping) {
            // A trajectory ends with the commanding: the desired values hold where it was.
            self.hold();
        }
    }

    fn fail(&mut self, fault: Fault, now: f64) {
        if self.fault.is_none() {
            self.fault = Some(fault);
        }
        if !matches!(self.state, State::Braking | State::Faulted) {
            self.enter(State::Braking, now);
        }
    }

    /// No measurement for `silent` seconds of wall clock since the last one answered (the
    /// loop tells once the silence has lasted its receive timeout):
    /// while commanding, more than `max_missed` periods of it is [`Fault::LinkLost`] and
    /// `Faulted` at once (nothing to brake with); `silence_timeout` of it ends the FRI
    /// session. Nothing is counted: a silence's missed measurements are counted from the
    /// robot's counter when it resumes. Nothing happens while `Waiting`.
    ///
    /// # Real-time
    /// No allocation.
    pub fn on_silence(&mut self, silent: f64) {
        if !self.linked {
            return;
        }
        let silent_ms = silent * 1e3;
        // Measurements overdue: the next was due one period after the last (half a period
        // of tolerance for the arrival jitter).
        let overdue = (silent / self.period - 0.5).floor().max(0.0);
        let allowed = self.config.max_missed;
        if self.commanding() && overdue > f64::from(allowed) {
            self.fault.get_or_insert(Fault::LinkLost { silent_ms, allowed });
            self.enter(State::Faulted, self.last_time);
        }
        if silent >= self.config.silence_timeout {
            self.end_link(Cancel::Silence { silent_ms }, Fault::LinkLost { silent_ms, allowed });
        }
    }

    fn commanding(&self) -> bool {
        matches!(self.state, State::Engaging | State::Running | State::Stopping | State::Braking)
    }

    /// The answer to a measurement datagram, or `None` for one that is not answered: a
    /// duplicate or old datagram, or a non-finite one that would begin an FRI session (it
    /// is counted as rejected and changes nothing). One cycle, in the order of the module
    /// docs: the robot's counter and the session's clock, the reply's
    /// fixed part, a non-finite measurement's fault, the request of this cycle boundary,
    /// the KRC's own transitions, the KRL request, the torque.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls.
    pub fn on_measurement(
        &mut self,
        msr: &MsrDatagram,
        plan: Option<&Plan<N>>,
    ) -> Option<CmdDatagram> {
        self.law_span = None;
        let finite = msr.check_finite();
        if !self.linked && finite.is_err() {
            self.counters.rejected += 1;
            return None;
        }
        let Tick { now, dt, was_waiting } = self.tick(msr)?;
        let mut cmd = self.reply(msr);
        let in_cmd = msr.interface.state == FriState::Command && msr.robot.is_powered();
        if let Err(bad) = finite {
            return Some(self.answer_non_finite(cmd, msr, bad, now, in_cmd));
        }
        let q = Joints::from_fn(|k, _| f64::from(msr.data.msr_jnt_pos[k]));
        let dq = self.velocity.update(&q, dt);
        self.take_request(was_waiting, now);
        self.follow_krc(msr, &q, now, in_cmd);
        // Start/stop requests to the KRL program.
        cmd.krl.int_data[krl::REQUEST_INDEX] = self.krl_request(&msr.krl, now, in_cmd);
        let mut tau_cmd = Joints::zeros();
        if in_cmd && self.commanding() {
            cmd.command.jnt_pos = msr.data.msr_jnt_pos;
            tau_cmd = self.torque(msr, plan, &q, &dq, dt, now);
        }
        Some(self.finish(cmd, now, tau_cmd))
    }

    /// The robot's counter: a duplicate or old datagram is ignored (`None`); the first
    /// measurement, or a restarted counter, begins an FRI session (ending the one before);
    /// otherwise the gap is counted as missed. Then the session's clock moves on (a gap
    /// past `max_missed` while commanding is a fault) and `Waiting` becomes `Monitoring`.
    fn tick(&mut self, msr: &MsrDatagram) -> Option<Tick> {
        let seq = msr.header.send_seq_count;
        let newest = self.tracker.newest();
        // A jump further ahead than a silence that would have ended the session.
        let restart_gap = self.config.silence_timeout / self.period;
        let gap = match self.tracker.observe(seq) {
            // Far behind, or far ahead: the controller restarted its counter (friClose/
            // friOpen, a reboot), not a datagram overtaken on the way. A new FRI session.
            SeqEvent::Old { behind } if behind > REORDER_WINDOW => None,
            SeqEvent::Gap { missed } if f64::from(missed) > restart_gap => None,
            SeqEvent::Duplicate | SeqEvent::Old { .. } => {
                self.counters.ignored += 1;
                return None;
            }
            SeqEvent::Gap { missed } => Some(u32::from(missed)),
            SeqEvent::InOrder => Some(0),
            SeqEvent::First => None,
        };
        let gap = match gap {
            Some(gap) => gap,
            None => {
                if self.linked {
                    let last = newest.unwrap_or(seq);
                    self.counters.resynced += 1;
                    self.end_link(
                        Cancel::ControllerRestart { last, seq },
                        Fault::ControllerRestart { last, seq },
                    );
                    self.tracker.observe(seq);
                }
                self.linked = true;
                self.counters.sessions += 1;
                self.velocity.reset();
                0
            }
        };
        let was_waiting = self.state == State::Waiting;
        self.counters.cycles += 1;
        self.counters.missed += u64::from(gap);
        self.counters.longest_miss_run = self.counters.longest_miss_run.max(u64::from(gap));
        self.last_gap = gap;
        // The period the KRC expects commands at (friOpen's), as it reports it.
        let reported =
            [msr.interface.desired_cmd_sample_time, msr.interface.desired_msr_sample_time]
                .into_iter()
                .find(|t| *t > 0.0 && *t <= 0.1); // FRI runs at 1 to 100 ms
        if let Some(t) = reported {
            self.period = f64::from(t);
        }
        let dt = self.period * f64::from(gap + 1);
        // The session's clock is the robot's: measurement periods, gaps included, from 0 at
        // the first measurement.
        let now = if self.started { self.last_time + dt } else { 0.0 };
        self.started = true;
        if gap > self.config.max_missed && self.commanding() {
            self.fail(Fault::MissedPackets { missed: gap, allowed: self.config.max_missed }, now);
        }
        self.last_time = now;
        if was_waiting {
            self.enter(State::Monitoring, now);
        }
        Some(Tick { now, dt, was_waiting })
    }

    /// The reply's fixed part: the header, joint impedance with added torque, the strategy
    /// for the KRL program, `jntPos` mirroring the KRC.
    fn reply(&mut self, msr: &MsrDatagram) -> CmdDatagram {
        mirrored_reply(&mut self.send, msr)
    }

    /// A non-finite measurement in an FRI session: rejected, a fault; the answer carries
    /// the KRL request and no torque.
    fn answer_non_finite(
        &mut self,
        mut cmd: CmdDatagram,
        msr: &MsrDatagram,
        bad: fri_protocol::NonFinite,
        now: f64,
        in_cmd: bool,
    ) -> CmdDatagram {
        self.counters.rejected += 1;
        self.fail(Fault::NonFiniteInput { field: bad.field, index: bad.index }, now);
        if !in_cmd {
            // Nothing to brake with outside CMD: the KRC holds the robot itself.
            self.enter(State::Faulted, now);
        }
        // Answer anyway, with the KRL request: mirrored (it may itself be non-finite only
        // where the KRC sent garbage; then send zeros instead).
        if cmd.command.check_finite().is_err() {
            cmd.command.jnt_pos = [0.0; 7];
        }
        cmd.krl.int_data[krl::REQUEST_INDEX] = self.krl_request(&msr.krl, now, in_cmd);
        self.finish(cmd, now, Joints::zeros())
    }

    /// The request queued since the last cycle acts at this cycle boundary (one queued while
    /// `Waiting` belonged to no FRI session: it meets `Waiting` and is ignored).
    fn take_request(&mut self, was_waiting: bool, now: f64) {
        let Some(request) = self.pending.take() else { return };
        let state = if was_waiting { State::Waiting } else { self.state };
        let unchecked = !same_period(self.period, self.config.checked_period);
        if request == Request::Start && state == State::Monitoring && unchecked {
            let why = Cancel::PeriodUnchecked {
                period_ms: self.period * 1e3,
                checked_ms: self.config.checked_period * 1e3,
            };
            self.settle(request, Outcome::Cancelled(why));
            return;
        }
        let next = match (request, state) {
            (Request::Start, State::Monitoring) => Some(State::Starting),
            (Request::Stop, State::Starting) => Some(State::Monitoring),
            (Request::Stop, State::Engaging | State::Running) => Some(State::Stopping),
            (Request::Recover, State::Faulted) => {
                self.fault = None;
                Some(State::Monitoring)
            }
            (Request::Close, State::Monitoring | State::Faulted) => Some(State::Closing),
            (Request::Stop, State::Closing) => {
                Some(if self.fault.is_some() { State::Faulted } else { State::Monitoring })
            }
            _ => None,
        };
        match next {
            Some(next) => {
                self.enter(next, now);
                self.settle(request, Outcome::Accepted);
            }
            None => self.settle(request, Outcome::Ignored { state }),
        }
    }

    /// The KRC's own transitions (CMD reached, the start given up, `friStop` done, CMD left,
    /// the link back in CMD after a fault) and the quality's floor while commanding.
    fn follow_krc(&mut self, msr: &MsrDatagram, q: &Joints, now: f64, in_cmd: bool) {
        let in_mon = msr.interface.state == FriState::Monitor;
        match self.state {
            State::Starting if in_cmd => {
                self.desired = self.controller.hold(q);
                self.last_tau = Joints::zeros();
                self.teaching = false;
                self.hold_measured = false;
                self.stiffness_ramp = None;
                self.controller.set_stiffness_scale(1.0);
                self.enter(State::Engaging, now);
            }
            State::Starting if now - self.since >= self.config.start_timeout => {
                let why = Cancel::StartTimeout {
                    seconds: self.config.start_timeout,
                    state: msr.interface.state,
                    quality: msr.interface.quality,
                    power: msr.robot.power,
                    code: self.config.program.error_code(&msr.krl).unwrap_or(0),
                };
                self.settle(Request::Start, Outcome::Cancelled(why));
                self.enter(State::Monitoring, now);
            }
            // friStop done.
            State::Stopping if in_mon && now - self.since >= self.config.blend_time => {
                self.enter(State::Monitoring, now);
            }
            State::Engaging | State::Running | State::Stopping if !in_cmd => {
                let fault = Fault::KrcLeftCommand {
                    state: msr.interface.state,
                    power: msr.robot.power,
                    code: self.config.program.error_code(&msr.krl).unwrap_or(0),
                };
                self.fail(fault, now);
            }
            // Nothing to brake with outside CMD: the KRC holds the robot itself.
            State::Braking if !in_cmd => self.enter(State::Faulted, now),
            // friClose: the FRI session is over (the silence after it would end it too).
            State::Closing if msr.interface.state == FriState::Off => {
                // Not commanding: the fault is never recorded.
                self.end_link(Cancel::Closed, Fault::LinkLost { silent_ms: 0.0, allowed: 0 });
            }
            // Back in CMD after the link was lost: brake, then friStop.
            State::Faulted if in_cmd && self.fault.is_some() => self.enter(State::Braking, now),
            _ => {}
        }
        if self.commanding() && msr.interface.quality < self.config.min_quality {
            self.fail(
                Fault::Quality { quality: msr.interface.quality, minimum: self.config.min_quality },
                now,
            );
        }
    }

    /// The torque of a commanding cycle in CMD, before saturation: joint damping while
    /// braking; otherwise the law on the desired values of this cycle (trajectory, gain
    /// ramp), blended in or out, its state checked against the limits, `g_robot` taken off
    /// when the robot compensates gravity; a singular level brakes from this cycle on.
    fn torque(
        &mut self,
        msr: &MsrDatagram,
        plan: Option<&Plan<N>>,
        q: &Joints,
        dq: &Joints,
        dt: f64,
        now: f64,
    ) -> Joints {
        if self.state == State::Braking {
            return -dq * self.config.brake_damping;
        }
        // Leaving teach, and while taught with the stiffness at zero: the desired values are
        // the measured pose's (nothing pulls the arm; its task errors read zero, and the
        // stiffness ramps back in from where the hand left it).
        let taught = self.teaching && self.controller.stiffness_scale() == 0.0;
        if std::mem::take(&mut self.hold_measured) || taught {
            self.tracking = None;
            self.desired = self.controller.hold(q);
        }
        self.follow(plan, dt);
        self.apply_gain_ramp(now);
        self.apply_stiffness_ramp(now);
        let tau_ext = Joints::from_fn(|k, _| f64::from(msr.data.est_ext_jnt_trq[k]));
        let law_start = Instant::now();
        let out = *self.controller.step(q, dq, &self.desired, Some(&tau_ext));
        self.law_span = Some((law_start, Instant::now()));
        self.law_inputs = LawInputs { q: *q, dq: *dq, desired: self.desired, tau_ext };
        let blend = match self.state {
            State::Engaging => ((now - self.since) / self.config.blend_time).clamp(0.0, 1.0),
            State::Stopping => (1.0 - (now - self.since) / self.config.blend_time).clamp(0.0, 1.0),
            _ => 1.0,
        };
        if self.state == State::Engaging && blend >= 1.0 {
            self.enter(State::Running, now);
        }
        if let Some(fault) = self.check_state(q, dq, &out.error) {
            self.fail(fault, now);
        }
        let gravity = match self.config.gravity_compensation {
            GravityCompensation::Robot => Joints::from_fn(|k, _| f64::from(msr.data.gravity[k])),
            GravityCompensation::None => SVector::zeros(),
        };
        let floor = self.controller.singularity();
        match self.controller.singular_level() {
            // τ is not to be trusted at a singularity: brake from this cycle on.
            Some((level, pivot)) if !floor.damped => {
                let min_pivot = floor.min_pivot;
                self.fail(Fault::Singular { level, pivot, min_pivot }, now);
                -dq * self.config.brake_damping
            }
            _ => (out.tau - gravity) * blend,
        }
    }

    /// The request to the KRL program in this state: `friStart` while starting and
    /// commanding (and braking in CMD, for `brake_time`), the program's close request while
    /// closing, `friStop` otherwise. A start asks for `friStop` first while the Stanford
    /// program still reports the start before (its status 20 outlives a fall-back).
    fn krl_request(&mut self, msr_krl: &KrlData, now: f64, in_cmd: bool) -> i32 {
        match self.state {
            State::Starting
                if !self.start_asked && self.config.program.start_needs_stop(msr_krl) =>
            {
                krl::REQUEST_STOP
            }
            State::Starting => {
                self.start_asked = true;
                krl::REQUEST_START
            }
            State::Engaging | State::Running => krl::REQUEST_START,
            State::Stopping if now - self.since >= self.config.blend_time => krl::REQUEST_STOP,
            State::Stopping => krl::REQUEST_START,
            State::Braking if in_cmd && now - self.since < self.config.brake_time => {
                krl::REQUEST_START
            }
            State::Closing => self.config.program.close_request(msr_krl),
            _ => krl::REQUEST_STOP,
        }
    }

    /// The first position, velocity or task-error limit the state violates.
    fn check_state(&self, q: &Joints, dq: &Joints, error: &Joints) -> Option<Fault> {
        let margin = self.config.position_margin;
        for (k, joint) in self.controller.model().joints().iter().enumerate() {
            let l = &joint.limits;
            if q[k] < l.lower + margin {
                return Some(Fault::PositionLimit { joint: k, q: q[k], limit: l.lower });
            }
            if q[k] > l.upper - margin {
                return Some(Fault::PositionLimit { joint: k, q: q[k], limit: l.upper });
            }
            if dq[k].abs() > self.config.velocity_limit[k] {
                return Some(Fault::VelocityLimit {
                    joint: k,
                    dq: dq[k],
                    limit: self.config.velocity_limit[k],
                });
            }
        }
        for (i, level) in self.controller.hierarchy().levels().iter().enumerate() {
            let e = error.rows(level.offset, level.dim()).norm();
            if e > self.config.task_error_bound[i] {
                return Some(Fault::TaskError {
                    level: i + 1,
                    error: e,
                    bound: self.config.task_error_bound[i],
                });
            }
        }
        None
    }

    /// Safety shaping of the torque, then the datagram.
    fn finish(&mut self, mut cmd: CmdDatagram, now: f64, tau: Joints) -> CmdDatagram {
        let mut tau = tau;
        if let Some(joint) = tau.iter().position(|t| !t.is_finite()) {
            self.fail(Fault::NonFiniteTorque { joint }, now);
            tau = SVector::zeros();
        }
        let max_step = self.config.torque_rate_limit * self.period;
        let mut saturated = false;
        let mut limited = false;
        for k in 0..N {
            let step = tau[k] - self.last_tau[k];
            if step.abs() > max_step {
                tau[k] = self.last_tau[k] + max_step.copysign(step);
                limited = true;
            }
            let limit = self.config.torque_limit[k];
            if tau[k].abs() > limit {
                tau[k] = limit.copysign(tau[k]);
                saturated = true;
            }
        }
        self.counters.torque_saturated += u64::from(saturated);
        self.counters.rate_limited += u64::from(limited);
        self.last_tau = tau;
        for k in 0..N {
            cmd.command.add_jnt_trq[k] = tau[k] as f32;
        }
        cmd
    }
}

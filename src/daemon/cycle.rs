//! The real-time loop: one iteration per measurement datagram, clocked by the robot.
//!
//! 1. Take requests and a new trajectory from the non-RT side (wait-free rings).
//! 2. `recv` with a timeout (`ppoll`, precise to microseconds), from the FRI session's
//!    peer only; decode and validate (size 916, id 0x2006, finite values).
//! 3. The session decides the answer (state machine, velocity estimate, trajectory, law,
//!    safety); encode; answer to the datagram's source. The first source answered with a
//!    valid measurement becomes the session's peer (when `fri.robot` is unset, among any;
//!    else among `fri.robot`'s): the socket drops and counts every other source's
//!    datagrams until the session ends (silence or a controller restart). No measurement
//!    (a timeout, a foreign or undecodable datagram) for at least the receive timeout:
//!    the session is told how long the robot has been silent (wall clock), which may fault
//!    or end it.
//! 4. Record timing; every 100 cycles compare the robot's own `M` and `g` with our model.
//! 5. Publish the status snapshot and push the cycle record (a full ring drops and counts).
//!
//! # Real-time
//!
//! After the first cycle nothing in [`run`] allocates, locks or logs; its only system calls
//! are the socket's `ppoll`/`recvfrom`/`sendto` and the monotonic clock.

use super::session::{Counters, Fault, LastRequest, N, Request, Session, State, mirrored_reply};
use crate::control::{Desired, Gains};
use crate::model::Model;
use crate::rt::{
    BusyPollCounts, CycleTimes, FriSocket, PayloadPoll, RecvError, RtEnd, TimingStats,
};
use crate::trajectory::Plan;
use fri_protocol::{CMD_SIZE, FriState, InterfaceStatistics, MsrDatagram, Quality, SendCounter};
use nalgebra::SVector;
use std::time::{Duration, Instant};

/// What the non-RT side sends the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoopCommand {
    /// A session request (engage, disengage, recover).
    Session(Request),
    /// Decelerate the trajectory to a hold over this long \[s\].
    StopTrajectory(f64),
    /// Hold the current desired values at once; the trajectory goes back to the host.
    Hold,
    /// Ramp the gains to these over `ramp` seconds.
    SetGains {
        /// The gains at the end of the ramp.
        gains: Gains<N>,
        /// Ramp time \[s\].
        ramp: f64,
    },
    /// Teaching by hand: `on` ramps every level's stiffness to zero over `ramp` seconds
    /// (damping and gravity compensation stay); off holds the measured pose of the next
    /// cycle and ramps the stiffness back in ([`Session::teach`]).
    Teach {
        /// Into teaching (true) or out of it.
        on: bool,
        /// Ramp time \[s\].
        ramp: f64,
    },
    /// The gains passed the sampled-data check at this FRI period \[s\] (the KRC's):
    /// engaging there is allowed ([`Session::approve_period`]).
    ApprovePeriod(f64),
    /// Leave the loop as soon as the robot is not commanded (after a stop if needed).
    Shutdown,
}

/// Our model against the robot's: the largest entry-wise differences of the last check.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ModelCheck {
    /// max |M_robot − M_ours| [kg·m²] (ours includes the armature).
    pub mass_matrix: f64,
    /// max |g_robot − g_ours| [N·m].
    pub gravity: f64,
    /// Cycle of the check.
    pub cycle: u64,
}

/// The status snapshot the loop publishes every cycle.
#[derive(Debug, Clone, Copy)]
pub struct Status {
    /// Session state.
    pub state: State,
    /// The fault, if any.
    pub fault: Option<Fault>,
    /// Session counters.
    pub counters: Counters,
    /// Timing histograms and misses.
    pub timing: TimingStats,
    /// The last request and what became of it (cancelled with the reason when its FRI
    /// session ended or the KRC did not follow).
    pub last_request: Option<LastRequest>,
    /// Whether an FRI session is on: `fri_state`, `quality` and `seq` are the robot's
    /// last report; false (no robot, or silent for `session.silence_timeout`): they are
    /// `Off`, `Unacceptable` and 0, not live.
    pub fri_live: bool,
    /// Interface state reported by the robot.
    pub fri_state: FriState,
    /// Link quality reported by the robot.
    pub quality: Quality,
    /// The robot's last `sendSeqCount`.
    pub seq: u16,
    /// The session's clock, robot time \[s\]: the robot's sequence count times the period
    /// since its first measurement, gaps included (0 until then).
    pub time: f64,
    /// The FRI period the KRC reports (`desiredCmdSampleTime`, its `friOpen` period) \[s\];
    /// 1 ms before the first measurement. The law, the velocity estimate and the timing
    /// statistics run at it.
    pub period: f64,
    /// The period the gains passed the sampled-data check at \[s\]: an engage at another
    /// is refused until the non-RT side has checked them there.
    pub checked_period: f64,
    /// Error norm per level (orientation: the error vector's norm) [m or rad] of the last
    /// cycle the law ran; NaN while it does not (not commanding, braking).
    pub level_error: [f64; N],
    /// Energy per level \[J\]; NaN while the law does not run.
    pub level_energy: [f64; N],
    /// Number of levels.
    pub levels: usize,
    /// Measured joint positions \[rad\].
    pub q: [f64; N],
    /// Torque sent (`addJntTrq`) [N·m].
    pub tau_sent: [f32; N],
    /// Our model against the robot's.
    pub model_check: ModelCheck,
    /// Datagrams that did not decode.
    pub decode_errors: u64,
    /// Datagrams from sources other than the session's peer (and `fri.robot`), dropped.
    pub foreign: u64,
    /// What the FRI socket's busy-poll windows caught (`fri.busy_poll_us`).
    pub busy_poll: BusyPollCounts,
    /// Datagrams truncated, or failed receives.
    pub receive_errors: u64,
    /// Answers that could not be sent.
    pub send_errors: u64,
    /// Cycle records dropped (the consumer was too slow).
    pub records_dropped: u64,
    /// Time into the active trajectory \[s\], if any.
    pub trajectory_time: Option<f64>,
    /// The desired values of the last cycle (where a new trajectory must begin).
    pub desired: Desired<N>,
    /// How fast the trajectory's time runs: 1, less while it is being stopped.
    pub trajectory_rate: f64,
    /// Whether the arm is being taught by hand ([`LoopCommand::Teach`]).
    pub teaching: bool,
    /// The factor of every level's stiffness: 1, ramped to 0 for teaching and back.
    pub stiffness_scale: f64,
    /// Trajectory switches whose plan arrived after the time it was planned for (then the
    /// desired values jump; raise `socket.switch_lead`).
    pub late_switches: u64,
    /// Iterations of the loop: measurements, rejected datagrams and receive timeouts alike
    /// (what the systemd watchdog feeds on: it advances while the loop is alive, robot or
    /// not).
    pub iterations: u64,
    /// False once the loop has exited.
    pub running: bool,
}

impl Status {
    /// The status before the first cycle.
    pub fn initial(period: Duration) -> Self {
        Self {
            state: State::Waiting,
            fault: None,
            counters: Counters::default(),
            timing: TimingStats::new(period),
            last_request: None,
            fri_live: false,
            fri_state: FriState::Off,
            quality: Quality::Unacceptable,
            seq: 0,
            time: 0.0,
            period: period.as_secs_f64(),
            checked_period: period.as_secs_f64(),
            level_error: [f64::NAN; N],
            level_energy: [f64::NAN; N],
            levels: 0,
            q: [0.0; N],
            tau_sent: [0.0; N],
            model_check: ModelCheck::default(),
            decode_errors: 0,
            foreign: 0,
            busy_poll: BusyPollCounts::default(),
            receive_errors: 0,
            send_errors: 0,
            records_dropped: 0,
            trajectory_time: None,
            desired: Desired::default(),
            trajectory_rate: 1.0,
            teaching: false,
            stiffness_scale: 1.0,
            late_switches: 0,
            iterations: 0,
            running: true,
        }
    }
}

/// One cycle, for recording: what the robot measured, what the controller made of it, and
/// what was sent. Fixed size and `Copy`, so that it travels through the record ring.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// The session's cycle (`counters.cycles`: 1 for the first measurement answered, one
    /// more for each, one record each), so a record lost on the way to the disk leaves a
    /// gap: the recording's sequence numbers are this.
    pub cycle: u64,
    /// The session's clock, robot time (measurement periods since the first) \[s\].
    pub time: f64,
    /// The robot's `sendSeqCount`.
    pub seq: u16,
    /// The `reflSeqCount` of the answer (our own send counter).
    pub answer_seq: u16,
    /// Session state.
    pub state: State,
    /// The session's fault, if any.
    pub fault: Option<Fault>,
    /// Interface state reported by the robot.
    pub fri_state: FriState,
    /// Link quality reported by the robot.
    pub quality: Quality,
    /// The KRC's link statistics of this datagram.
    pub fri_statistics: InterfaceStatistics,
    /// Measured joint positions `msrJntPos` \[rad\].
    pub q: [f64; N],
    /// Estimated joint velocities [rad/s].
    pub dq: [f64; N],
    /// Torque sent (`addJntTrq`) [N·m].
    pub tau_sent: [f32; N],
    /// Measured joint torques `msrJntTrq` [N·m].
    pub tau_measured: [f32; N],
    /// The KRC's external torque estimate `estExtJntTrq` [N·m].
    pub tau_external: [f32; N],
    /// Stacked task coordinates `x` (orientation rows: unused, see `error`); NaN when the
    /// law did not run in this cycle (not commanding), as for `error` and `energy`.
    pub x: [f64; N],
    /// Stacked desired task coordinates `x_des` (orientation rows: unused).
    pub x_des: [f64; N],
    /// Stacked task errors `x̃` [m, rad]; NaN when the law did not run.
    pub error: [f64; N],
    /// Energy per level \[J\]; NaN when the law did not run.
    pub energy: [f64; N],
    /// Number of levels (the first `levels` entries of `energy` are meaningful).
    pub levels: u8,
    /// Packet-in to packet-out \[µs\].
    pub latency_us: f32,
    /// Decode to encode \[µs\].
    pub compute_us: f32,
    /// Where the cycle's time went.
    pub phases: CyclePhases,
}

/// Where one cycle's time went on the RT thread \[µs\], in the order of the work: decode,
/// prepare, law and shape make up `compute_us`; with the send, `latency_us`. Read with the
/// benchmark's hot step (`lwrd bench loop --baseline`) they say what the loop adds to the
/// work.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CyclePhases {
    /// `recv` returned → the datagram decoded and checked.
    pub decode_us: f32,
    /// → the law began: the sequence count, velocity, requests, the KRC's transitions, the
    /// trajectory's sample and the ramps (to the answer's torque when the law did not run).
    pub prepare_us: f32,
    /// The law (`Controller::step`: model sweep, task rows, decoupling, damping, torque);
    /// NaN when it did not run.
    pub law_us: f32,
    /// Law → the answer's torque: the state's limits, gravity, blend, rate limit and
    /// saturation (0 when the law did not run).
    pub shape_us: f32,
    /// → the answer encoded.
    pub encode_us: f32,
    /// The `sendto`.
    pub send_us: f32,
    /// The previous cycle's work after its send: status snapshot, fault-evidence ring,
    /// record ring, the model check every 100 cycles (not in its latency: the wake-up for
    /// this cycle waits behind it only if it ran long).
    pub bookkeeping_us: f32,
}

impl CyclePhases {
    /// No time anywhere.
    pub const ZERO: Self = Self {
        decode_us: 0.0,
        prepare_us: 0.0,
        law_us: 0.0,
        shape_us: 0.0,
        encode_us: 0.0,
        send_us: 0.0,
        bookkeeping_us: 0.0,
    };
}

/// `to − from` \[µs\].
fn micros(from: Instant, to: Instant) -> f32 {
    (to.saturating_duration_since(from).as_secs_f64() * 1e6) as f32
}

/// Cycles of evidence a fault carries: the last 250 ms at 1 kHz.
pub const FAULT_EVIDENCE: usize = 250;

/// A fault and the cycles that led to it, published once when the fault happens.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultReport {
    /// The fault.
    pub fault: Fault,
    /// The session cycle of the fault.
    pub cycle: u64,
    /// The last cycle records up to and including the faulting one, oldest first (fewer
    /// than [`FAULT_EVIDENCE`] only if the session was younger).
    pub records: Vec<CycleRecord>,
}

/// The last [`FAULT_EVIDENCE`] cycle records, a ring kept on the RT thread, and what the
/// fault channel carries (fixed size, so that copying it allocates nothing).
#[derive(Debug, Clone, Copy)]
pub struct Evidence {
    fault: Option<Fault>,
    cycle: u64,
    ring: [CycleRecord; FAULT_EVIDENCE],
    len: usize,
    next: usize,
}

impl Evidence {
    /// No records, no fault.
    pub const EMPTY: Self =
        Self { fault: None, cycle: 0, ring: [CycleRecord::EMPTY; FAULT_EVIDENCE], len: 0, next: 0 };

    fn push(&mut self, record: CycleRecord) {
        self.ring[self.next] = record;
        self.next = (self.next + 1) % FAULT_EVIDENCE;
        self.len = (self.len + 1).min(FAULT_EVIDENCE);
    }

    /// The report, if this is one (off the RT thread: it allocates).
    pub fn report(&self) -> Option<FaultReport> {
        let fault = self.fault?;
        let first = (self.next + FAULT_EVIDENCE - self.len) % FAULT_EVIDENCE;
        let records = (0..self.len).map(|k| self.ring[(first + k) % FAULT_EVIDENCE]).collect();
        Some(FaultReport { fault, cycle: self.cycle, records })
    }
}

/// The RT end of the fault reports: the evidence ring and the channel it is published
/// through once per fault.
#[derive(Debug)]
pub struct FaultInput {
    ring: Box<Evidence>,
    input: triple_buffer::Input<Evidence>,
    reported: bool,
}

impl FaultInput {
    /// Keeps `record`; publishes the ring when it carries a new fault.
    ///
    /// # Real-time
    /// No allocation: the buffers are copied slice-wise into preallocated memory.
    fn push(&mut self, record: CycleRecord, cycle: u64) {
        self.ring.push(record);
        match record.fault {
            Some(fault) if !self.reported => {
                self.reported = true;
                self.ring.fault = Some(fault);
                self.ring.cycle = cycle;
                let out = self.input.input_buffer_mut();
                out.ring.copy_from_slice(&self.ring.ring);
                (out.fault, out.cycle, out.len, out.next) =
                    (self.ring.fault, self.ring.cycle, self.ring.len, self.ring.next);
                self.input.publish();
            }
            None => self.reported = false,
            Some(_) => {}
        }
    }
}

/// The non-RT end of the fault reports.
pub type FaultOutput = triple_buffer::Output<Evidence>;

/// The fault-report channel, its buffers allocated here (off the RT thread).
pub fn fault_channel() -> (FaultInput, FaultOutput) {
    let (input, output) = triple_buffer::triple_buffer(&Evidence::EMPTY);
    (FaultInput { ring: Box::new(Evidence::EMPTY), input, reported: false }, output)
}

impl CycleRecord {
    /// A record of nothing (before the first cycle).
    pub const EMPTY: Self = Self {
        cycle: 0,
        time: 0.0,
        seq: 0,
        answer_seq: 0,
        state: State::Waiting,
        fault: None,
        fri_state: FriState::Off,
        quality: Quality::Unacceptable,
        fri_statistics: InterfaceStatistics {
            answer_rate: 0.0,
            latency: 0.0,
            jitter: 0.0,
            miss_rate: 0.0,
            miss_counter: 0,
        },
        q: [0.0; N],
        dq: [0.0; N],
        tau_sent: [0.0; N],
        tau_measured: [0.0; N],
        tau_external: [0.0; N],
        x: [0.0; N],
        x_des: [0.0; N],
        error: [0.0; N],
        energy: [0.0; N],
        levels: 0,
        latency_us: 0.0,
        compute_us: 0.0,
        phases: CyclePhases::ZERO,
    };
}

/// How long a shutdown waits for a silent robot before leaving anyway (nothing to stop:
/// a KRC that does not hear from us falls back to monitor mode by itself).
pub const SHUTDOWN_SILENCE: Duration = Duration::from_millis(200);

/// The RT end of the loop's channels.
pub type LoopEnd = RtEnd<LoopCommand, Status, CycleRecord, ScheduledPlan>;

/// A plan for the RT thread and when it takes over.
#[derive(Debug, Clone)]
pub struct ScheduledPlan {
    /// The plan, begun where the desired values will be at the switch.
    pub plan: Plan<N>,
    /// Take over once the running trajectory's time reaches this \[s\] (it was planned from
    /// that trajectory's values then, so the switch is C² continuous); `None`: at once.
    pub after: Option<f64>,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// A [`LoopCommand::Shutdown`] was honoured.
    Shutdown,
    /// The non-RT side went away.
    HostGone,
}

/// Runs the loop until shutdown. `model` is the daemon's model, for the check against the
/// robot's.
///
/// # Real-time
/// See the module docs.
pub fn run(
    mut socket: FriSocket,
    mut session: Session,
    mut end: LoopEnd,
    mut faults: FaultInput,
    model: Model<N>,
) -> Exit {
    let mut buf = [0u8; 2048];
    let mut out = [0u8; CMD_SIZE];
    let mut status = Status::initial(Duration::from_millis(1));
    let mut shutdown = false;
    // When the last measurement was answered: the robot's silence is measured from there.
    let mut last_answer: Option<Instant> = None;
    // A silence counts once it has lasted a whole wait for a measurement (in lockstep the
    // robot's clock stands still while its thread waits for a CPU: a long receive timeout
    // keeps that from being taken for silence, also while other datagrams arrive).
    let timeout = Duration::from_millis(socket.report().receive_timeout_ms);
    // The previous answered cycle's send, and how long its bookkeeping took after it.
    let mut last_sent: Option<Instant> = None;
    let mut bookkeeping_us = 0.0f32;
    let exit = loop {
        while let Some(command) = end.pop_command() {
            match command {
                LoopCommand::Session(request) => session.request(request),
                LoopCommand::StopTrajectory(seconds) => session.stop_trajectory(seconds),
                LoopCommand::SetGains { gains, ramp } => session.ramp_gains(gains, ramp),
                LoopCommand::ApprovePeriod(period) => session.approve_period(period),
                LoopCommand::Teach { on, ramp } => session.teach(on, ramp),
                LoopCommand::Hold => {
                    session.hold();
                    end.release_payload();
                }
                LoopCommand::Shutdown => shutdown = true,
            }
        }
        let now = session.trajectory_time();
        let half = 0.5 * session.period();
        // A trajectory that has ended holds its last values: a switch planned past its end
        // (from those values) takes over at once.
        let ended = match (end.payload(), now) {
            (Some(p), Some(t)) => t >= p.plan.duration(),
            _ => false,
        };
        let due = |p: &ScheduledPlan| match (p.after, now) {
            (Some(after), Some(t)) => ended || t + half >= after,
            _ => true,
        };
        if end.poll_payload_when(due) == PayloadPoll::Swapped {
            // Arrived after the time it was planned for: the switch is not continuous.
            if let (Some(after), Some(t)) = (end.payload().and_then(|p| p.after), now)
                && t > after + session.period()
            {
                status.late_switches += 1;
            }
            session.start_trajectory();
        }
        if shutdown {
            match session.state() {
                State::Waiting | State::Monitoring | State::Faulted | State::Closing => {
                    break Exit::Shutdown;
                }
                State::Engaging | State::Running => session.request(Request::Stop),
                State::Starting => session.request(Request::Stop),
                State::Stopping | State::Braking => {}
            }
            // A shutdown does not wait for a robot that is not there.
            if last_answer.is_none_or(|at| at.elapsed() >= SHUTDOWN_SILENCE) {
                break Exit::Shutdown;
            }
        }
        if end.host_gone() {
            break Exit::HostGone;
        }
        let mut answered = false;
        match socket.recv_with(&mut buf, || session.rehearse()) {
            Ok(received) => {
                let compute_start = Instant::now();
                match MsrDatagram::decode(&buf[..received.len]) {
                    Ok(msr) => {
                        let decoded = Instant::now();
                        if let Some(cmd) =
                            session.on_measurement(&msr, end.payload().map(|p| &p.plan))
                        {
                            let answered_at = Instant::now();
                            answered = true;
                            last_answer = Some(received.at);
                            if session.counters().sessions != status.counters.sessions {
                                // A new FRI session: no period across its start.
                                status.timing.restart_period();
                            }
                            cmd.encode(&mut out);
                            let compute_end = Instant::now();
                            // Without the law, prepare runs to the answer and shape is 0.
                            let (law_start, law_us, law_end) = match session.law_span() {
                                Some((start, end)) => (start, micros(start, end), end),
                                None => (answered_at, f32::NAN, answered_at),
                            };
                            let phases = CyclePhases {
                                decode_us: micros(compute_start, decoded),
                                prepare_us: micros(decoded, law_start),
                                law_us,
                                shape_us: micros(law_end, answered_at),
                                encode_us: micros(answered_at, compute_end),
                                send_us: 0.0,
                                bookkeeping_us,
                            };
                            if socket.send_to(&out, received.from).is_err() {
                                status.send_errors += 1;
                            }
                            // The session's peer: the source of its first valid exchange.
                            if socket.peer().is_none() {
                                socket.lock(received.from);
                            }
                            let sent = Instant::now();
                            last_sent = Some(sent);
                            if let Ok(period) = Duration::try_from_secs_f64(session.period()) {
                                socket.expect(received.at + period);
                            }
                            status.timing.record_cycle(CycleTimes {
                                received: received.at,
                                compute_start,
                                compute_end,
                                sent,
                            });
                            observe(&mut status, &session, &msr, &cmd.command.add_jnt_trq);
                            let cycles = session.counters().cycles;
                            if cycles % 100 == 1 {
                                status.model_check = check_model(&model, &msr, cycles);
                            }
                            let output = &session.controller().output;
                            // The law's output is this cycle's only if it ran.
                            let law = |v: [f64; N]| {
                                if session.law_ran() { v } else { [f64::NAN; N] }
                            };
                            let record = CycleRecord {
                                cycle: session.counters().cycles,
                                time: session.time(),
                                seq: msr.header.send_seq_count,
                                answer_seq: cmd.header.send_seq_count,
                                state: session.state(),
                                fault: session.fault(),
                                fri_state: msr.interface.state,
                                quality: msr.interface.quality,
                                fri_statistics: msr.interface.statistics,
                                q: status.q,
                                dq: (*session.dq()).into(),
                                tau_sent: status.tau_sent,
                                tau_measured: msr.data.msr_jnt_trq,
                                tau_external: msr.data.est_ext_jnt_trq,
                                x: law(output.x.into()),
                                x_des: session.desired().x.into(),
                                error: law(output.error.into()),
                                energy: law(output.energy),
                                levels: status.levels as u8,
                                latency_us: micros(received.at, sent),
                                compute_us: micros(compute_start, compute_end),
                                phases: CyclePhases {
                                    send_us: micros(compute_end, sent),
                                    ..phases
                                },
                            };
                            faults.push(record, session.counters().cycles);
                            end.push_record(record);
                        }
                    }
                    Err(_) => status.decode_errors += 1,
                }
            }
            Err(RecvError::Timeout | RecvError::Foreign { .. }) => {}
            Err(_) => status.receive_errors += 1,
        }
        if !answered
            && let Some(at) = last_answer
            && at.elapsed() >= timeout
        {
            session.on_silence(at.elapsed().as_secs_f64());
        }
        if !session.linked() {
            // The FRI session ended (or never began): its peer's lock goes, and what it
            // last reported is no longer live.
            socket.unlock();
            status.fri_live = false;
            status.fri_state = FriState::Off;
            status.quality = Quality::Unacceptable;
            status.seq = 0;
        }
        status.state = session.state();
        status.fault = session.fault();
        status.last_request = session.last_request();
        status.counters = session.counters();
        status.time = session.time();
        if session.period() != status.period {
            // A new FRI period (friOpen at another rate): the jitter is measured against it.
            if let Ok(period) = Duration::try_from_secs_f64(session.period()) {
                status.timing.set_nominal_period(period);
            }
            status.period = session.period();
        }
        status.checked_period = session.checked_period();
        status.foreign = socket.foreign_count();
        status.busy_poll = socket.busy_poll_counts();
        status.records_dropped = end.records_dropped();
        status.trajectory_time = session.trajectory_time();
        status.desired = *session.desired();
        status.trajectory_rate = session.trajectory_rate();
        status.iterations += 1;
        end.publish_status(&status);
        if let Some(sent) = last_sent.take() {
            bookkeeping_us = micros(sent, Instant::now());
        }
    };
    status.running = false;
    end.publish_status(&status);
    exit
}

/// The bare echo of `lwrd bench loop --baseline`: the socket, thread and channels of [`run`]
/// and nothing more. Each measurement is decoded and answered with the mirrored command
/// (the session's monitor-mode answer: no torque; the KRC stays in monitor mode): no session, no law. Each
/// cycle pushes a record carrying only its timing (`cycle`, `seq`, `latency_us`,
/// `compute_us`, the decode, encode and send phases); the status (its timing histograms)
/// is published every 100 cycles and at the end. Leaves at
/// [`LoopCommand::Shutdown`] (other commands are dropped) or when the host has gone.
///
/// # Real-time
/// As [`run`].
pub fn echo(mut socket: FriSocket, mut end: LoopEnd) -> Exit {
    let mut buf = [0u8; 2048];
    let mut out = [0u8; CMD_SIZE];
    let mut status = Status::initial(Duration::from_millis(1));
    let mut send = SendCounter::new(1);
    let exit = loop {
        if std::iter::from_fn(|| end.pop_command()).any(|c| c == LoopCommand::Shutdown) {
            break Exit::Shutdown;
        }
        if end.host_gone() {
            break Exit::HostGone;
        }
        let Ok(received) = socket.recv(&mut buf) else { continue };
        let compute_start = Instant::now();
        let Ok(msr) = MsrDatagram::decode(&buf[..received.len]) else {
            status.decode_errors += 1;
            continue;
        };
        let decoded = Instant::now();
        let cmd = mirrored_reply(&mut send, &msr);
        cmd.encode(&mut out);
        let compute_end = Instant::now();
        if socket.send_to(&out, received.from).is_err() {
            status.send_errors += 1;
        }
        if socket.peer().is_none() {
            socket.lock(received.from);
        }
        let sent = Instant::now();
        let period = Duration::try_from_secs_f64(f64::from(msr.interface.desired_msr_sample_time));
        if let Some(period) = period.ok().filter(|p| !p.is_zero()) {
            socket.expect(received.at + period);
        }
        status.timing.record_cycle(CycleTimes {
            received: received.at,
            compute_start,
            compute_end,
            sent,
        });
        status.counters.cycles += 1;
        status.iterations += 1;
        end.push_record(CycleRecord {
            cycle: status.counters.cycles,
            seq: msr.header.send_seq_count,
            answer_seq: cmd.header.send_seq_count,
            latency_us: micros(received.at, sent),
            compute_us: micros(compute_start, compute_end),
            phases: CyclePhases {
                decode_us: micros(compute_start, decoded),
                encode_us: micros(decoded, compute_end),
                send_us: micros(compute_end, sent),
                law_us: f32::NAN,
                ..CyclePhases::ZERO
            },
            ..CycleRecord::EMPTY
        });
        if status.counters.cycles.is_multiple_of(100) {
            status.busy_poll = socket.busy_poll_counts();
            end.publish_status(&status);
        }
    };
    status.running = false;
    status.busy_poll = socket.busy_poll_counts();
    end.publish_status(&status);
    exit
}

/// Copies what the status shows of this cycle: the level errors and energies only when the
/// law ran (NaN otherwise: they would be those of the last cycle it ran).
fn observe(status: &mut Status, session: &Session, msr: &MsrDatagram, tau: &[f32; N]) {
    let output = &session.controller().output;
    let levels = session.controller().hierarchy().levels();
    status.levels = levels.len();
    for (i, level) in levels.iter().enumerate() {
        (status.level_error[i], status.level_energy[i]) = if session.law_ran() {
            (output.error.rows(level.offset, level.dim()).norm(), output.energy[i])
        } else {
            (f64::NAN, f64::NAN)
        };
    }
    status.fri_live = true;
    status.fri_state = msr.interface.state;
    status.quality = msr.interface.quality;
    status.seq = msr.header.send_seq_count;
    status.q = std::array::from_fn(|k| f64::from(msr.data.msr_jnt_pos[k]));
    status.tau_sent = *tau;
    status.teaching = session.teaching();
    status.stiffness_scale = session.controller().stiffness_scale();
}

/// The robot's `massMatrix` and `gravity` against our model at its measured pose.
fn check_model(model: &Model<N>, msr: &MsrDatagram, cycle: u64) -> ModelCheck {
    let q = SVector::<f64, N>::from_fn(|k, _| f64::from(msr.data.msr_jnt_pos[k]));
    let m = model.mass_matrix(&q);
    let g = model.gravity_torque(&q);
    let robot_m = msr.data.mass_matrix.to_matrix();
    let robot_g = SVector::<f64, N>::from_fn(|k, _| f64::from(msr.data.gravity[k]));
    ModelCheck { mass_matrix: (robot_m - m).abs().max(), gravity: (robot_g - g).abs().max(), cycle }
}

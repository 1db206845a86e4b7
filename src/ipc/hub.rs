//! The hub: the one thread that owns the [`Daemon`] handle. Every millisecond it drains the
//! cycle records (to the subscribers' broadcast, where a lagging subscriber loses records
//! and nobody waits), publishes the status, feeds the systemd watchdog on the loop's
//! iterations, logs session changes once, and answers the socket's requests — each
//! validated here, off the RT thread, and handed to it through the lock-free rings. What
//! costs time in proportion to a request's size (an upload's plan, a start's approach) is
//! done by the [planner](super::planner) thread, and the hub answers when it comes back: the
//! hub's own work per request is bounded, so `status` answers and the watchdog pings go on
//! while a big plan is built.
//!
//! The gain check of a `set_gains` and the file work of a `record` (opening the new
//! recording, finishing the old one) are the planner's too. Starts, gain changes and
//! recording changes are each prepared one at a time in the order they came (a start begins
//! where the one before it left the plan; new gains are composed on the ones set before);
//! a request of a kind in preparation waits for it. A start whose preparation is overtaken
//! by a `hold`, `stop` or `disengage` is not handed over and answered `wrong_state`. A new
//! recording replaces the old one only once it is open, so a restart loses no record; a
//! recording that cannot be opened leaves the one running (and its directory) as it was.
//!
//! While a `teach` records, the hub samples the taught motion from the cycle records it
//! drains ([`teach`](super::teach)); leaving teach hands the motion's trajectory to the
//! planner as an upload, and the answer carries its id (or why it was refused).

use super::planner::{Basis, Done, Job, NewGains, Planner, Reply, SharedPlan, Started};
use super::protocol::{
    ErrorCode, Gain, Method, RecordParams, RpcError, SetGainsParams, StartParams, TEACH_RAMP,
    TeachParams, UploadParams,
};
use super::teach::{self, Taught};
use crate::control::Gains;
use crate::daemon::{
    CycleRecord, Daemon, DaemonError, LoopCommand, N, Request, ScheduledPlan, State, Status,
    same_period,
};
use crate::record::{RecordConfig, RecordSummary, Recorder, RecorderCounts, RecordingInfo};
use crate::rt::{Backlog, Watchdog};
use crate::trajectory::{Plan, Summary, TrajectoryError};
use serde_json::{Value, json};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc, oneshot, watch};

/// A request for the hub and where its answer goes.
#[derive(Debug)]
pub struct Call {
    /// What is asked.
    pub method: Method,
    /// The answer.
    pub reply: oneshot::Sender<Result<Value, RpcError>>,
}

/// How to reach a running hub.
#[derive(Debug, Clone)]
pub struct HubHandle {
    /// Requests in.
    pub calls: mpsc::Sender<Call>,
    /// The latest status (JSON, as `status` answers it).
    pub status: watch::Receiver<Arc<Value>>,
    /// Every cycle record.
    pub records: broadcast::Sender<CycleRecord>,
    /// The latest status snapshot and the recorder's counts (zero when not recording), as
    /// the recorder's `/status` carries them; published with `status`.
    pub snapshot: watch::Receiver<Option<Arc<(Status, RecorderCounts)>>>,
}

impl HubHandle {
    /// Asks the hub; waits for the answer.
    ///
    /// # Errors
    /// The hub's [`RpcError`], or `busy` if the hub is gone.
    pub async fn call(&self, method: Method) -> Result<Value, RpcError> {
        let (reply, answer) = oneshot::channel();
        let gone = || RpcError::new(ErrorCode::Busy, "the daemon is shutting down");
        self.calls.send(Call { method, reply }).await.map_err(|_| gone())?;
        answer.await.map_err(|_| gone())?
    }
}

/// The recording the hub keeps: how to (re)start it, and the recorder when on.
#[derive(Debug)]
pub struct Recording {
    /// `[record]`.
    pub config: RecordConfig,
    /// What every file says about the robot.
    pub info: RecordingInfo,
    /// The recorder, while recording.
    pub recorder: Option<Recorder>,
    /// Where every recorder counts the records in its queue (the daemon's).
    pub backlog: Backlog,
    /// The configured `record.directory`, against which a `record` request's relative
    /// directory is taken.
    pub base: PathBuf,
}

impl Recording {
    /// Starts recording now if `config.enabled`, its queue counted in `backlog`
    /// ([`Daemon::record_backlog`]).
    ///
    /// # Errors
    /// The recorder's error (a directory that cannot be made, a file that cannot be opened).
    pub fn new(
        config: RecordConfig,
        info: RecordingInfo,
        backlog: Backlog,
    ) -> Result<Self, crate::record::RecordError> {
        let recorder = if config.enabled {
            Some(Recorder::spawn(&config, info.clone(), &backlog)?)
        } else {
            None
        };
        let base = config.directory.clone();
        Ok(Self { config, info, recorder, backlog, base })
    }
}

/// Settings of the hub (from `[socket]`).
#[derive(Debug, Clone, Copy)]
pub struct HubConfig {
    /// Trajectories kept (the oldest is forgotten beyond).
    pub max_uploads: usize,
    /// Time to decelerate a trajectory to a hold on `stop` \[s\].
    pub stop_time: f64,
    /// Ramp time of new gains \[s\].
    pub gain_ramp: f64,
    /// Longest ramp a `set_gains` may ask for \[s\].
    pub max_gain_ramp: f64,
}

/// The running hub.
#[derive(Debug)]
pub struct Hub {
    handle: HubHandle,
    stop: Arc<AtomicBool>,
    thread: JoinHandle<(Result<Status, DaemonError>, Vec<RecordSummary>)>,
}

/// An uploaded trajectory (shared with the planner while a start of it is prepared).
#[derive(Debug)]
struct Uploaded {
    plan: SharedPlan,
    summary: Summary,
}

struct State_ {
    daemon: Daemon,
    config: HubConfig,
    uploads: BTreeMap<u64, Uploaded>,
    next_id: u64,
    /// The trajectory started last, and its duration \[s\].
    active: Option<(u64, f64)>,
    last_state: State,
    last_fault: bool,
    recording: Option<Recording>,
    /// The files of the recordings finished so far.
    recorded: Vec<RecordSummary>,
    planner: Planner,
    /// Which kinds of request the planner is preparing one of.
    in_flight: [bool; Prepared::KINDS],
    /// Requests waiting for the one of their kind being prepared, in the order they came.
    deferred: VecDeque<Call>,
    /// Holds, stops, disengages and teaches so far: a start asked for before the last of
    /// them is not handed over.
    epoch: u64,
    /// While teaching: the motion sampled, if recorded.
    teach: Option<Option<Taught>>,
    /// The gains' check at the FRI period the KRC reports.
    period: PeriodCheck,
}

/// Where the gains stand at the KRC's FRI period: the period they passed the checks at, a
/// check under way on the planner, the last period they failed at and why.
#[derive(Debug, Clone, PartialEq)]
struct PeriodCheck {
    /// \[s\]
    checked: f64,
    /// \[s\]
    pending: Option<f64>,
    /// \[s\], and the check's message.
    refused: Option<(f64, String)>,
}

/// The requests prepared one at a time by the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Prepared {
    Start,
    Gains,
    Record,
}

impl Prepared {
    const KINDS: usize = 3;

    fn of(method: &Method) -> Option<Self> {
        match method {
            Method::Start(_) => Some(Self::Start),
            Method::SetGains(_) => Some(Self::Gains),
            Method::Record(_) => Some(Self::Record),
            _ => None,
        }
    }
}

impl Hub {
    /// Starts the hub thread around `daemon`, recording into `recording` if given.
    pub fn spawn(
        daemon: Daemon,
        config: HubConfig,
        mut watchdog: Option<Watchdog>,
        recording: Option<Recording>,
    ) -> Self {
        let (calls_tx, mut calls) = mpsc::channel::<Call>(64);
        let (status_tx, status_rx) = watch::channel(Arc::new(Value::Null));
        let (records, _) = broadcast::channel(4096);
        let (snapshot_tx, snapshot) = watch::channel(None);
        let handle =
            HubHandle { calls: calls_tx, status: status_rx, records: records.clone(), snapshot };
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("lwrd-hub".into())
            .spawn(move || {
                let planner = Planner::spawn(Basis {
                    hierarchy: daemon.hierarchy().clone(),
                    model: daemon.model().clone(),
                    limits: *daemon.trajectory_limits(),
                    law: daemon.law(),
                    sampled: *daemon.sampled_data(),
                    elastic: *daemon.elastic_range(),
                });
                let mut hub = State_ {
                    planner,
                    in_flight: [false; Prepared::KINDS],
                    deferred: VecDeque::new(),
                    epoch: 0,
                    teach: None,
                    period: PeriodCheck {
                        checked: daemon.sampled_data().period,
                        pending: None,
                        refused: None,
                    },
                    daemon,
                    config,
                    uploads: BTreeMap::new(),
                    next_id: 1,
                    active: None,
                    last_state: State::Waiting,
                    last_fault: false,
                    recording,
                    recorded: Vec::new(),
                };
                let mut last_publish = Instant::now();
                while !flag.load(Ordering::Relaxed) {
                    let mut recorder = hub.recording.as_mut().and_then(|r| r.recorder.as_mut());
                    let mut taught = hub.teach.as_mut().and_then(Option::as_mut);
                    hub.daemon.drain_records(|r| {
                        if let Some(rec) = &mut recorder {
                            rec.push(r);
                        }
                        if let Some(taught) = &mut taught {
                            taught.push(&r);
                        }
                        let _ = records.send(r);
                    });
                    let status = hub.daemon.status();
                    if hub.teach.is_some() && status.state != State::Running {
                        // A fault or a disengage ended the teaching (and its recording).
                        tracing::warn!(state = ?status.state, "teaching ended by the session");
                        hub.teach = None;
                    }
                    if let Some(rec) = recorder {
                        rec.submit();
                        rec.status(&status);
                    }
                    hub.log_changes(&status);
                    hub.check_period(&status);
                    if let Some(w) = &mut watchdog
                        && let Err(e) = w.tick(status.iterations, Instant::now())
                    {
                        tracing::warn!("systemd watchdog: {e}");
                    }
                    while let Ok(call) = calls.try_recv() {
                        hub.take(call);
                    }
                    while let Some(done) = hub.planner.try_done() {
                        hub.finish(done);
                    }
                    if last_publish.elapsed() >= Duration::from_millis(10) {
                        last_publish = Instant::now();
                        let _ = status_tx.send(Arc::new(hub.status_json(&status)));
                        let counts = hub
                            .recording
                            .as_ref()
                            .and_then(|r| r.recorder.as_ref())
                            .map_or_else(RecorderCounts::default, |r| r.stats().counts);
                        let _ = snapshot_tx.send(Some(Arc::new((status, counts))));
                    }
                    if !status.running {
                        tracing::error!("the real-time loop stopped");
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                let mut recorder = hub.recording.as_mut().and_then(|r| r.recorder.as_mut());
                let last = hub
                    .daemon
                    .shutdown_draining(|r| {
                        if let Some(rec) = &mut recorder {
                            rec.push(r);
                        }
                    })
                    .map(|(_, last)| last);
                if let (Ok(last), Some(r)) = (&last, hub.recording.as_mut())
                    && let Some(rec) = r.recorder.take()
                {
                    match rec.finish(last) {
                        Ok(summary) => hub.recorded.push(summary),
                        Err(e) => tracing::error!("recording: {e}"),
                    }
                }
                (last, hub.recorded)
            })
            .expect("spawning the hub thread");
        Self { handle, stop, thread }
    }

    /// The handle for the socket server (and in-process clients).
    pub fn handle(&self) -> HubHandle {
        self.handle.clone()
    }

    /// Whether the hub has stopped (the loop ended).
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Stops: the daemon blends out, asks for `friStop` and leaves; its last status and
    /// the recordings written.
    ///
    /// # Errors
    /// [`DaemonError::Panicked`] if the RT or the hub thread panicked.
    pub fn shutdown(self) -> Result<(Status, Vec<RecordSummary>), DaemonError> {
        self.stop.store(true, Ordering::Relaxed);
        let (last, recorded) = self.thread.join().map_err(|_| DaemonError::Panicked)?;
        Ok((last?, recorded))
    }
}

fn wrong_state(what: &str, state: State) -> RpcError {
    RpcError::new(ErrorCode::WrongState, format!("{what} in state {state:?}"))
}

fn busy(e: DaemonError) -> RpcError {
    RpcError::new(ErrorCode::Busy, e.to_string())
}

/// A trajectory error as the socket's: `invalid_trajectory`, the field under `prefix`.
pub(super) fn trajectory_error(e: &TrajectoryError, prefix: &str) -> RpcError {
    RpcError {
        code: ErrorCode::InvalidTrajectory,
        // The trajectory module's own code first (`invalid_time: …`), for scripts.
        message: format!("{}: {e}", e.code()),
        field: Some(match e.field() {
            Some(f) => format!("{prefix}.{f}"),
            None => prefix.to_owned(),
        }),
    }
}

impl State_ {
    /// A KRC reporting an FRI period the gains have not been checked at (friOpen at 2 ms,
    /// say): their checks at it go to the planner; passed, the RT thread may engage there.
    fn check_period(&mut self, status: &Status) {
        // An f32 of the KRC's milliseconds, to the microsecond (2 ms is 0.002).
        let (p, c) = ((status.period * 1e6).round() * 1e-6, &self.period);
        let refused = c.refused.as_ref().is_some_and(|(r, _)| same_period(*r, p));
        if !status.fri_live || same_period(p, c.checked) || c.pending.is_some() || refused {
            return;
        }
        tracing::info!(
            period_ms = p * 1e3,
            checked_ms = c.checked * 1e3,
            "the KRC runs FRI at another period: checking the gains there"
        );
        self.period.pending = Some(p);
        let gains = Box::new(self.daemon.gains());
        self.planner.submit(Job::Period { period: p, gains });
    }

    fn log_changes(&mut self, status: &Status) {
        if status.state != self.last_state {
            match status.fault {
                Some(fault) if !self.last_fault => {
                    tracing::error!(
                        from = ?self.last_state, to = ?status.state,
                        cycle = status.counters.cycles, "session fault: {fault}"
                    );
                    if let (Some(report), Some(rec)) = (
                        self.daemon.fault_report(),
                        self.recording.as_mut().and_then(|r| r.recorder.as_mut()),
                    ) {
                        rec.fault(report);
                    }
                }
                _ => tracing::info!(
                    from = ?self.last_state, to = ?status.state, cycle = status.counters.cycles,
                    "session state"
                ),
            }
            self.last_state = status.state;
        }
        self.last_fault = status.fault.is_some();
    }

    /// Answers `call` now, hands its work to the planner (answered in
    /// [`finish`](Self::finish)), or defers it behind the one of its kind in preparation.
    fn take(&mut self, call: Call) {
        if let Some(kind) = Prepared::of(&call.method)
            && self.in_flight[kind as usize]
        {
            self.deferred.push_back(call);
            return;
        }
        match call.method {
            Method::Upload(params) => {
                self.planner.submit(Job::Upload { params, taught: None, reply: call.reply });
            }
            Method::Teach(params) => self.teach(&params, call.reply),
            Method::Start(params) => self.prepare_start(params, call.reply),
            Method::SetGains(params) => self.prepare_gains(&params, call.reply),
            Method::Record(params) => self.prepare_record(params, call.reply),
            method => {
                if matches!(method, Method::Hold | Method::Stop | Method::Disengage) {
                    self.epoch += 1;
                }
                let _ = call.reply.send(self.answer(method));
            }
        }
    }

    /// Checks a start and hands its preparation to the planner (or answers the refusal).
    fn prepare_start(&mut self, params: StartParams, reply: Reply) {
        let state = self.daemon.status().state;
        if state != State::Running {
            let _ =
                reply.send(Err(wrong_state("start needs Running (engage first); it is", state)));
            return;
        }
        if self.teach.is_some() {
            let _ = reply.send(Err(RpcError::new(
                ErrorCode::WrongState,
                "start while teaching: leave teach first (teach with \"on\": false)",
            )));
            return;
        }
        let Some(uploaded) = self.uploads.get(&params.id) else {
            let planning = match self.planner.uploads_in_flight {
                0 => String::new(),
                n => format!("; {n} upload(s) still being planned"),
            };
            let _ = reply.send(Err(RpcError::at(
                ErrorCode::UnknownTrajectory,
                "params.id",
                format!(
                    "no trajectory {} (uploaded: {:?}{planning})",
                    params.id,
                    self.uploads.keys().collect::<Vec<_>>()
                ),
            )));
            return;
        };
        let max = self.daemon.trajectory_limits().max_approach;
        if let Some(b) = params.blend
            && !(b.is_finite() && b > 0.0 && b <= max)
        {
            let _ = reply.send(Err(RpcError::at(
                ErrorCode::InvalidParams,
                "params.blend",
                format!(
                    "blend {b} s: give a number of seconds in (0, {max}] (trajectory.max_approach)"
                ),
            )));
            return;
        }
        let plan = Arc::clone(&uploaded.plan);
        let duration = uploaded.summary.duration + params.blend.unwrap_or(0.0);
        let (from, after) = self.daemon.start_point();
        let start = Started { after, duration, epoch: self.epoch, reply };
        self.in_flight[Prepared::Start as usize] = true;
        self.planner.submit(Job::Start {
            id: params.id,
            plan,
            from: Box::new(from),
            blend: params.blend,
            start,
        });
    }

    /// Answers a request whose work the planner has done.
    fn finish(&mut self, done: Done) {
        match done {
            Done::Upload { result, taught, reply } => {
                let result = result.map(|(plan, summary)| {
                    let id = self.next_id;
                    self.next_id += 1;
                    while self.uploads.len() >= self.config.max_uploads {
                        self.uploads.pop_first();
                    }
                    let result = json!({"id": id, "summary": summary});
                    self.uploads.insert(id, Uploaded { plan: Arc::new(Mutex::new(plan)), summary });
                    result
                });
                let _ = reply.send(match taught {
                    None => result,
                    // Teaching was left either way: the recording's refusal is part of the
                    // answer, not an error of the request.
                    Some(answer) => {
                        let mut answer = *answer;
                        match result {
                            Ok(uploaded) => {
                                answer["id"] = uploaded["id"].clone();
                                answer["summary"] = uploaded["summary"].clone();
                            }
                            Err(e) => answer["upload_error"] = json!(e),
                        }
                        Ok(answer)
                    }
                });
            }
            Done::Start { id, result, start } => {
                let _ = start.reply.send(self.hand_over(
                    id,
                    result,
                    start.after,
                    start.duration,
                    start.epoch,
                ));
                self.release(Prepared::Start);
            }
            Done::Gains { result, gains } => {
                let NewGains { gains, ramp, reply, .. } = *gains;
                let _ = reply.send(result.and_then(|(check, flexible)| {
                    self.daemon.set_gains(gains, ramp).map_err(busy)?;
                    Ok(json!({
                        "ramp": ramp,
                        "gains": gains.summary(self.daemon.hierarchy()),
                        "gain_check": check,
                        "flexible_check": flexible,
                    }))
                }));
                self.release(Prepared::Gains);
            }
            Done::Period { period, result } => {
                self.period.pending = None;
                match result {
                    Ok(()) => {
                        tracing::info!(period_ms = period * 1e3, "the gains pass at this period");
                        self.period = PeriodCheck { checked: period, pending: None, refused: None };
                        if let Err(e) = self.daemon.command(LoopCommand::ApprovePeriod(period)) {
                            tracing::warn!("approving the period: {e}");
                        }
                    }
                    Err(message) => {
                        tracing::error!(
                            period_ms = period * 1e3,
                            "the KRC runs FRI at a period the gains do not hold at: {message}"
                        );
                        self.period.refused = Some((period, message));
                    }
                }
            }
            Done::Open { result, config, reply } => {
                let recording = self.recording.as_mut().expect("opened for the hub's recording");
                match result {
                    Ok(recorder) => {
                        recording.config = *config;
                        let answer = json!({
                            "recording": true,
                            "directory": recording.config.directory,
                        });
                        match recording.recorder.replace(*recorder) {
                            Some(old) => self.close(old, answer, reply),
                            None => {
                                let _ = reply.send(Ok(finished(answer, Value::Null)));
                                self.release(Prepared::Record);
                            }
                        }
                    }
                    Err(e) => {
                        let _ = reply.send(Err(e));
                        self.release(Prepared::Record);
                    }
                }
            }
            Done::Close { result, answer, reply } => {
                let _ = reply.send(result.map(|summary| {
                    let files = json!(summary.files);
                    self.recorded.push(summary);
                    finished(answer, files)
                }));
                self.release(Prepared::Record);
            }
        }
    }

    /// Marks the preparation of a `kind` done and takes the requests of that kind that
    /// waited for it, in order, until one is in preparation again.
    fn release(&mut self, kind: Prepared) {
        self.in_flight[kind as usize] = false;
        while !self.in_flight[kind as usize]
            && let Some(k) =
                self.deferred.iter().position(|c| Prepared::of(&c.method) == Some(kind))
        {
            let call = self.deferred.remove(k).expect("the position just found");
            self.take(call);
        }
    }

    /// Hands a prepared plan to the RT thread, unless the session moved on meanwhile.
    fn hand_over(
        &mut self,
        id: u64,
        result: Result<(Plan<N>, Plan<N>), RpcError>,
        after: Option<f64>,
        duration: f64,
        epoch: u64,
    ) -> Result<Value, RpcError> {
        let (plan, running) = result?;
        if epoch != self.epoch {
            return Err(RpcError::new(
                ErrorCode::WrongState,
                format!(
                    "start of trajectory {id}: a hold, stop or disengage came while it was being prepared; it was not started"
                ),
            ));
        }
        let state = self.daemon.status().state;
        if state != State::Running {
            return Err(wrong_state(
                "start needs Running (it left while the start was prepared); it is",
                state,
            ));
        }
        self.daemon
            .start_prepared(Box::new(ScheduledPlan { plan, after }), running)
            .map_err(busy)?;
        self.active = Some((id, duration));
        Ok(json!({"id": id, "duration": duration}))
    }

    /// An engage at the KRC's period `p` \[s\] needs gains that passed their checks there.
    fn period_allows_engage(&self, p: f64) -> Result<(), RpcError> {
        let c = &self.period;
        if same_period(p, c.checked) {
            return Ok(());
        }
        match &c.refused {
            Some((r, message)) if same_period(*r, p) => Err(RpcError::new(
                ErrorCode::InvalidGains,
                format!(
                    "the KRC runs FRI at {:.3} ms, and the gains (checked at {:.3} ms, \
                     controller.period) do not hold there: {message}",
                    p * 1e3,
                    c.checked * 1e3
                ),
            )),
            _ => Err(RpcError::new(
                ErrorCode::Busy,
                format!(
                    "the KRC runs FRI at {:.3} ms and the gains, checked at {:.3} ms, are being \
                     checked there: engage again in a moment",
                    p * 1e3,
                    c.checked * 1e3
                ),
            )),
        }
    }

    fn answer(&mut self, method: Method) -> Result<Value, RpcError> {
        let status = self.daemon.status();
        let state = status.state;
        match method {
            Method::Status => Ok(self.status_json(&status)),
            Method::Engage => {
                if state != State::Monitoring {
                    return Err(wrong_state("engage needs Monitoring; it is", state));
                }
                self.period_allows_engage(status.period)?;
                self.session_request(Request::Start)?;
                Ok(json!({"state": state, "requested": "engage"}))
            }
            Method::Disengage => {
                let states = [State::Starting, State::Engaging, State::Running, State::Closing];
                if !states.contains(&state) {
                    return Err(wrong_state("nothing to disengage", state));
                }
                self.session_request(Request::Stop)?;
                Ok(json!({"state": state, "requested": "disengage"}))
            }
            Method::Recover => {
                if state != State::Faulted {
                    return Err(wrong_state("recover needs Faulted; it is", state));
                }
                self.session_request(Request::Recover)?;
                Ok(json!({"state": state, "requested": "recover"}))
            }
            Method::FriClose => {
                if !matches!(state, State::Monitoring | State::Faulted) {
                    return Err(wrong_state("fri_close needs Monitoring or Faulted; it is", state));
                }
                self.session_request(Request::Close)?;
                Ok(json!({"state": state, "requested": "fri_close"}))
            }
            Method::Stop => {
                if status.trajectory_time.is_none() {
                    return Err(wrong_state("no trajectory to stop", state));
                }
                let seconds = self.config.stop_time;
                self.daemon.command(LoopCommand::StopTrajectory(seconds)).map_err(busy)?;
                Ok(json!({"stopping_within": seconds}))
            }
            Method::Hold => {
                if !matches!(state, State::Engaging | State::Running) {
                    return Err(wrong_state("hold needs Engaging or Running; it is", state));
                }
                self.daemon.command(LoopCommand::Hold).map_err(busy)?;
                self.active = None;
                Ok(json!({"held": true}))
            }
            Method::Upload(_)
            | Method::Start(_)
            | Method::SetGains(_)
            | Method::Record(_)
            | Method::Teach(_) => {
                unreachable!("prepared by the planner")
            }
            Method::Subscribe(_) => Err(RpcError::new(
                ErrorCode::InvalidRequest,
                "subscriptions are served by the connection, not the hub",
            )),
        }
    }

    /// `teach`: into teaching (from `Running`, the trajectory dropped like a `hold`) or out
    /// of it; leaving a recorded teaching hands the taught trajectory to the planner as an
    /// upload, answered with its id (or why it was refused) when it comes back.
    fn teach(&mut self, params: &TeachParams, reply: Reply) {
        let state = self.daemon.status().state;
        let ramp = params.ramp.unwrap_or(TEACH_RAMP);
        let answer = match (params.on, self.teach.is_some()) {
            _ if state != State::Running => Err(wrong_state("teach needs Running; it is", state)),
            (true, true) => Err(RpcError::new(ErrorCode::WrongState, "teach: already teaching")),
            (false, false) => Err(RpcError::new(ErrorCode::WrongState, "teach: not teaching")),
            (true, false) => self
                .daemon
                .command(LoopCommand::Hold)
                .and_then(|()| self.daemon.command(LoopCommand::Teach { on: true, ramp }))
                .map_err(busy)
                .map(|()| {
                    self.epoch += 1;
                    self.active = None;
                    let record = params.record == Some(true);
                    self.teach = Some(record.then(Taught::new));
                    json!({"teaching": true, "ramp": ramp, "recording": record})
                }),
            (false, true) => {
                match self.daemon.command(LoopCommand::Teach { on: false, ramp }).map_err(busy) {
                    Err(e) => Err(e),
                    Ok(()) => {
                        let answer = json!({"teaching": false, "ramp": ramp});
                        match self.teach.take().flatten() {
                            None => Ok(answer),
                            Some(taught) => {
                                self.upload_taught(&taught, answer, reply);
                                return;
                            }
                        }
                    }
                }
            }
        };
        let _ = reply.send(answer);
    }

    /// Hands the taught motion to the planner as an upload of its trajectory document.
    fn upload_taught(&mut self, taught: &Taught, mut answer: Value, reply: Reply) {
        let max_points = self.daemon.trajectory_limits().max_waypoints;
        answer["recorded"] = json!({
            "samples": taught.samples().len(),
            "duration": taught.duration(),
            "sample_period": teach::SAMPLE_PERIOD,
            "stopped_at_limit": taught.full(),
            "max_duration": teach::MAX_DURATION,
        });
        let Some(document) = taught.document(max_points) else {
            answer["trajectory"] = Value::Null;
            answer["id"] = Value::Null;
            answer["upload_error"] = json!(RpcError::new(
                ErrorCode::InvalidTrajectory,
                format!(
                    "{} sample(s): too short a motion to make a trajectory of",
                    taught.samples().len()
                ),
            ));
            let _ = reply.send(Ok(answer));
            return;
        };
        answer["trajectory"] = document.clone();
        let params = UploadParams { trajectory: Some(document), csv: None };
        self.planner.submit(Job::Upload { params, taught: Some(Box::new(answer)), reply });
    }

    /// A session request to the RT thread, recorded.
    fn session_request(&mut self, request: Request) -> Result<(), RpcError> {
        self.daemon.request(request).map_err(busy)?;
        if let Some(rec) = self.recording.as_mut().and_then(|r| r.recorder.as_mut()) {
            rec.request(request);
        }
        Ok(())
    }

    /// Opens the new recording on the planner (the old one goes on until it is open), or
    /// hands the running one to the planner to finish.
    fn prepare_record(&mut self, params: RecordParams, reply: Reply) {
        let Some(recording) = self.recording.as_mut() else {
            let _ = reply.send(Err(RpcError::new(
                ErrorCode::RecordingFailed,
                "this daemon was started without a recorder",
            )));
            return;
        };
        if params.enabled {
            let mut config = recording.config.clone();
            if let Some(dir) = params.directory {
                match request_directory(&recording.base, &dir) {
                    Ok(dir) => config.directory = dir,
                    Err(e) => {
                        let _ = reply.send(Err(e));
                        return;
                    }
                }
            }
            self.in_flight[Prepared::Record as usize] = true;
            self.planner.submit(Job::Open {
                config: Box::new(config),
                info: Box::new(recording.info.clone()),
                backlog: recording.backlog.clone(),
                reply,
            });
        } else {
            self.in_flight[Prepared::Record as usize] = true;
            let answer = json!({"recording": false, "directory": recording.config.directory});
            match recording.recorder.take() {
                Some(old) => self.close(old, answer, reply),
                None => {
                    let _ = reply.send(Ok(finished(answer, Value::Null)));
                    self.release(Prepared::Record);
                }
            }
        }
    }

    /// Hands `recorder` to the planner to finish; `answer` is completed with its files.
    fn close(&mut self, recorder: Recorder, answer: Value, reply: Reply) {
        self.planner.submit(Job::Close {
            recorder: Box::new(recorder),
            last: Box::new(self.daemon.status()),
            answer,
            reply,
        });
    }

    /// Composes the new gains on the ones set (the bounds of each level checked here) and
    /// hands their sampled-data check to the planner; they are set when it passes.
    fn prepare_gains(&mut self, params: &SetGainsParams, reply: Reply) {
        match self.compose_gains(params) {
            Ok((gains, ramp)) => {
                self.in_flight[Prepared::Gains as usize] = true;
                let named = params.levels.iter().map(|l| l.level).collect();
                self.planner.submit(Job::Gains(Box::new(NewGains { gains, ramp, named, reply })));
            }
            Err(e) => {
                let _ = reply.send(Err(e));
            }
        }
    }

    /// The gains a `set_gains` asks for (every level: the ones set, changed where it says)
    /// and their ramp \[s\].
    fn compose_gains(&self, params: &SetGainsParams) -> Result<(Gains<N>, f64), RpcError> {
        let ramp = params.ramp.unwrap_or(self.config.gain_ramp);
        let max = self.config.max_gain_ramp;
        if !(ramp.is_finite() && ramp > 0.0 && ramp <= max) {
            return Err(RpcError::at(
                ErrorCode::InvalidGains,
                "params.ramp",
                format!(
                    "ramp {ramp} s: give a number of seconds in (0, {max}] (socket.max_gain_ramp)"
                ),
            ));
        }
        let levels = self.daemon.hierarchy().levels().len();
        if params.levels.len() > levels {
            return Err(RpcError::at(
                ErrorCode::InvalidGains,
                "params.levels",
                format!("{} entries; the hierarchy has {levels} levels", params.levels.len()),
            ));
        }
        let mut gains = self.daemon.gains();
        for (k, level) in params.levels.iter().enumerate() {
            let values = |g: &Gain| match g {
                Gain::Scalar(v) => vec![*v],
                Gain::PerAxis(v) => v.clone(),
            };
            let stiffness = level.stiffness.as_ref().map(values);
            let ratio = level.damping_ratio.as_ref().map(values);
            gains = self
                .daemon
                .hierarchy()
                .with_level_gains(gains, level.level, stiffness.as_deref(), ratio.as_deref())
                .map_err(|e| {
                    let key = match &e {
                        crate::control::ControlError::Config { key, .. } => key.clone(),
                        _ => String::new(),
                    };
                    RpcError::at(
                        ErrorCode::InvalidGains,
                        format!("params.levels[{}].{key}", k + 1),
                        e.to_string(),
                    )
                })?;
        }
        Ok((gains, ramp))
    }

    fn status_json(&self, s: &Status) -> Value {
        let levels: Vec<Value> = (0..s.levels)
            .map(
                |i| json!({"level": i + 1, "error": s.level_error[i], "energy": s.level_energy[i]}),
            )
            .collect();
        let trajectory = match (s.trajectory_time, self.active) {
            (Some(t), Some((id, duration))) => json!({
                "id": id, "time": t, "duration": duration,
                "progress": if duration > 0.0 { (t / duration).min(1.0) } else { 1.0 },
                "ended": t >= duration,
                "summary": self.uploads.get(&id).map(|u| &u.summary),
            }),
            (Some(t), None) => json!({"time": t}),
            _ => Value::Null,
        };
        json!({
            "state": s.state,
            "fault": s.fault.map(|f| json!({"message": f.to_string(), "detail": format!("{f:?}")})),
            "fri": if s.fri_live {
                json!({
                    "live": true,
                    "state": format!("{:?}", s.fri_state),
                    "quality": format!("{:?}", s.quality),
                    "seq": s.seq,
                })
            } else {
                json!({"live": false, "state": null, "quality": null, "seq": null})
            },
            "last_request": s.last_request.map(last_request_json),
            "counters": s.counters,
            "errors": {
                "decode": s.decode_errors, "foreign": s.foreign, "receive": s.receive_errors,
                "send": s.send_errors,
                "records_dropped": s.records_dropped,
                "late_switches": s.late_switches,
            },
            "busy_poll": s.busy_poll,
            "period": {
                "fri": (s.period * 1e6).round() * 1e-6,
                "checked": self.period.checked,
                "refused": self.period.refused.as_ref().map(|(p, m)| json!({"fri": p, "message": m})),
            },
            "timing": s.timing.summary(),
            "recording": self.recording.as_ref().map(|r| json!({
                "on": r.recorder.is_some(),
                "directory": r.config.directory,
                "progress": r.recorder.as_ref().map(Recorder::stats),
            })),
            "levels": levels,
            "q": &s.q[..],
            "tau_sent": &s.tau_sent[..],
            "model_check": {
                "mass_matrix": s.model_check.mass_matrix,
                "gravity": s.model_check.gravity,
                "cycle": s.model_check.cycle,
            },
            "trajectory": trajectory,
            "teach": {
                "on": self.teach.is_some(),
                "stiffness_scale": s.stiffness_scale,
                "recorded": self.teach.as_ref().and_then(Option::as_ref).map(|t| json!({
                    "duration": t.duration(),
                    "stopped_at_limit": t.full(),
                })),
            },
            "time": s.time,
            "iterations": s.iterations,
        })
    }
}

/// A session request and what became of it, as the status shows it: `request` (the method
/// that made it), `outcome` (`queued`, `accepted`, `ignored`, `cancelled`), `state` (the
/// state an ignored one met), `reason` (a cancelled one's `{"message", "detail"}`).
fn last_request_json(last: crate::daemon::LastRequest) -> Value {
    use crate::daemon::{Outcome, Request};
    let request = match last.request {
        Request::Start => "engage",
        Request::Stop => "disengage",
        Request::Recover => "recover",
        Request::Close => "fri_close",
    };
    let (outcome, state, reason) = match last.outcome {
        Outcome::Queued => ("queued", None, None),
        Outcome::Accepted => ("accepted", None, None),
        Outcome::Ignored { state } => ("ignored", Some(state), None),
        Outcome::Cancelled(why) => ("cancelled", None, Some(why)),
    };
    json!({
        "request": request,
        "outcome": outcome,
        "state": state,
        "reason": reason.map(|r| json!({"message": r.to_string(), "detail": format!("{r:?}")})),
    })
}

/// The directory a `record` request names: an absolute one as it is, a relative one below
/// `base` (the configured `record.directory`); `..` is refused, so a relative directory
/// never leaves `base`.
fn request_directory(base: &Path, dir: &Path) -> Result<PathBuf, RpcError> {
    if dir.as_os_str().is_empty()
        || dir.components().any(|c| matches!(c, std::path::Component::ParentDir))
    {
        return Err(RpcError::at(
            ErrorCode::InvalidParams,
            "params.directory",
            format!(
                "directory {:?}: give an absolute directory, or a relative one below record.directory                  ({}) without '..'",
                dir.display().to_string(),
                base.display()
            ),
        ));
    }
    Ok(if dir.is_absolute() { dir.to_path_buf() } else { base.join(dir) })
}

/// A `record` answer with the files of the recording it finished (`null`: none).
fn finished(mut answer: Value, files: Value) -> Value {
    answer["finished"] = files;
    answer
}

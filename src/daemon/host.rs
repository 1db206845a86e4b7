//! The non-RT side of a running daemon: it builds everything from the configuration, binds
//! the socket, starts the RT thread, and then talks to it only through the lock-free
//! channels (requests and trajectories in, status and cycle records out).

use super::config::{ConfigError, DaemonConfig};
use super::cycle::{
    self, CycleRecord, Exit, FaultOutput, FaultReport, LoopCommand, ScheduledPlan, Status,
};
use super::session::{N, Request, State};
use crate::control::{Desired, ElasticRange, Gains, Hierarchy, Law, SampledData};
use crate::model::Model;
use crate::rt::{self, FriSocket, HostEnd, RtReport, RtThread};
use crate::trajectory::{Plan, Summary, TrajectoryError, TrajectoryLimits, Upload};
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};

/// What can go wrong starting or driving a daemon.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DaemonError {
    /// The configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The FRI socket.
    #[error("FRI socket: {0}")]
    Socket(#[from] rt::SocketError),
    /// The RT thread could not be set up as configured.
    #[error("real-time thread: {0}")]
    Rt(#[from] rt::RtError),
    /// The channels (a capacity out of range).
    #[error("channels: {0}")]
    Channels(#[from] rt::ConfigError),
    /// A request ring was full.
    #[error("the real-time thread does not take requests (ring full)")]
    Busy,
    /// Waiting for a state timed out.
    #[error("timed out after {seconds} s waiting for {what}; state {state:?}, fault {fault:?}")]
    Timeout {
        /// What was awaited.
        what: &'static str,
        /// How long \[s\].
        seconds: f64,
        /// The state then.
        state: State,
        /// The fault then.
        fault: Option<super::Fault>,
    },
    /// A trajectory that does not fit the current pose.
    #[error("trajectory: {0}")]
    Trajectory(#[from] TrajectoryError),
    /// A fault ended a wait for a state.
    #[error("a fault while waiting for {what}: {fault}")]
    Faulted {
        /// What was awaited.
        what: &'static str,
        /// The fault.
        fault: super::Fault,
    },
    /// The RT thread panicked.
    #[error("the real-time thread panicked")]
    Panicked,
}

/// The default of [`Daemon::set_switch_lead`] \[s\].
pub const DEFAULT_SWITCH_LEAD: f64 = 0.05;

/// A running daemon (the non-RT side's handle).
#[derive(Debug)]
pub struct Daemon {
    host: HostEnd<LoopCommand, Status, CycleRecord, ScheduledPlan>,
    /// The plan handed to the RT thread last, as it runs it.
    running: Option<Plan<N>>,
    thread: RtThread<Exit>,
    faults: FaultOutput,
    local: SocketAddr,
    model: Model<N>,
    hierarchy: Hierarchy<N>,
    law: Law,
    sampled: SampledData,
    elastic: ElasticRange<N>,
    limits: TrajectoryLimits,
    switch_lead: f64,
}

impl Daemon {
    /// Builds the session from `config`, binds the FRI socket, starts the RT thread.
    ///
    /// # Errors
    /// [`DaemonError`] naming what failed; nothing keeps running then. With
    /// `rt.require_rt = true`, an unset `fri.robot` is refused ([`ConfigError::Value`]), so
    /// is `fri.peer = "lockstep"`, and so is a busy-poll window over [`rt::SHARED_CPU_BUSY_POLL_US`] unless `rt.cpu` is an
    /// isolated core; with `false` the latter is a warning in [`Daemon::rt_report`].
    pub fn spawn(config: &DaemonConfig) -> Result<Self, DaemonError> {
        if config.rt.require_rt && config.fri.robot.is_none() {
            return Err(ConfigError::Value {
                key: "fri.robot".into(),
                value: "<unset>".into(),
                reason: "rt.require_rt = true needs the KRC's address: without it the first \
                         source on the network to send a valid measurement takes the FRI session"
                    .into(),
            }
            .into());
        }
        if config.rt.require_rt && config.fri.peer == rt::FriPeer::Lockstep {
            return Err(ConfigError::Value {
                key: "fri.peer".into(),
                value: "\"lockstep\"".into(),
                reason: "a lockstep peer is a simulated KRC, and its silence is judged over a \
                         second: rt.require_rt = true is the robot PC's setting, where the KRC \
                         is \"krc\""
                    .into(),
            }
            .into());
        }
        let shared_cpu = rt::wide_window_on_a_shared_cpu(&config.rt, config.fri.busy_poll_us);
        if let Some(reason) = &shared_cpu
            && config.rt.require_rt
        {
            return Err(ConfigError::Value {
                key: "fri.busy_poll_us".into(),
                value: config.fri.busy_poll_us.to_string(),
                reason: format!("{reason} (rt.require_rt = true)"),
            }
            .into());
        }
        let mut daemon = Self::spawn_loop(config, false)?;
        if let Some(reason) = shared_cpu {
            daemon.thread.warn(format!(
                "fri.busy_poll_us = {}: {reason} -- continuing because rt.require_rt = false",
                config.fri.busy_poll_us
            ));
        }
        Ok(daemon)
    }

    /// The bare echo loop of `lwrd bench loop --baseline` ([`cycle::echo`]) with everything
    /// else as [`Daemon::spawn`] makes it (socket, RT thread, channels): the status carries
    /// its timing; it has no session (requests and trajectories go nowhere).
    ///
    /// # Errors
    /// As [`Daemon::spawn`].
    pub fn spawn_echo(config: &DaemonConfig) -> Result<Self, DaemonError> {
        Self::spawn_loop(config, true)
    }

    fn spawn_loop(config: &DaemonConfig, echo: bool) -> Result<Self, DaemonError> {
        let (model, session) = config.build()?;
        let hierarchy = session.controller().hierarchy().clone();
        let law = session.controller().law();
        let sampled = config.sampled_data()?;
        let elastic = config.robot.elastic.range()?;
        let rt_model = model.clone();
        let socket = FriSocket::bind(&config.fri)?;
        let local = socket.local_addr();
        let (end, host) =
            rt::rt_channels(&config.rt.queues, &Status::initial(Duration::from_millis(1)))?;
        let (fault_in, faults) = cycle::fault_channel();
        let thread = rt::spawn("lwrd-rt", &config.rt, move || {
            if echo {
                cycle::echo(socket, end)
            } else {
                cycle::run(socket, session, end, fault_in, rt_model)
            }
        })?;
        Ok(Self {
            host,
            running: None,
            thread,
            faults,
            local,
            model,
            hierarchy,
            law,
            sampled,
            elastic,
            limits: config.trajectory,
            switch_lead: DEFAULT_SWITCH_LEAD,
        })
    }

    /// How far ahead on a running trajectory's time a new one takes over \[s\]
    /// ([`Daemon::start_point`]; the control socket's `socket.switch_lead`, whose bounds its
    /// configuration checks).
    pub fn set_switch_lead(&mut self, seconds: f64) {
        self.switch_lead = seconds;
    }

    /// The FRI socket's local address (the port the robot sends to).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// What the RT thread's set-up achieved (policy, priority, memory lock, warnings).
    pub fn rt_report(&self) -> &RtReport {
        self.thread.report()
    }

    /// Queues a session request.
    ///
    /// # Errors
    /// [`DaemonError::Busy`] if the request ring is full.
    pub fn request(&mut self, request: Request) -> Result<(), DaemonError> {
        self.host.push_command(LoopCommand::Session(request)).map_err(|_| DaemonError::Busy)
    }

    /// Hands a plan to the RT thread, which follows it from the next cycle on (it must
    /// begin at the desired values then: [`Plan::begin`], [`Plan::with_approach`]); drops
    /// the plans it handed back.
    ///
    /// # Errors
    /// [`DaemonError::Busy`] if the payload ring is full.
    pub fn start_plan(&mut self, plan: Box<ScheduledPlan>) -> Result<(), DaemonError> {
        let running = plan.plan.clone();
        self.start_prepared(plan, running)
    }

    /// As [`start_plan`](Self::start_plan), with `running` a copy of `plan.plan` made
    /// elsewhere (a big plan's copy takes milliseconds).
    ///
    /// # Errors
    /// [`DaemonError::Busy`] if the payload ring is full.
    pub fn start_prepared(
        &mut self,
        plan: Box<ScheduledPlan>,
        running: Plan<N>,
    ) -> Result<(), DaemonError> {
        self.host.drop_returned();
        self.host.send_payload(plan).map_err(|_| DaemonError::Busy)?;
        self.running = Some(running);
        Ok(())
    }

    /// Validates `upload` against this daemon's hierarchy, model and trajectory limits.
    ///
    /// # Errors
    /// The [`TrajectoryError`] naming the level, waypoint and value at fault.
    pub fn plan(&self, upload: &Upload) -> Result<(Plan<N>, Summary), TrajectoryError> {
        Plan::build(upload, &self.hierarchy, &self.model, &self.limits)
    }

    /// Reads and validates a trajectory file (`.csv`: joint space; otherwise JSON).
    ///
    /// # Errors
    /// A message naming the file and what was wrong.
    pub fn plan_file(&self, path: &Path) -> Result<(Plan<N>, Summary), String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let upload = if path.extension().is_some_and(|e| e == "csv") {
            Upload::from_csv(&text, N, &self.limits)
        } else {
            Upload::from_json(&text, &self.limits)
        };
        upload.and_then(|u| self.plan(&u)).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// `plan` made to begin at the current desired values, directly (its start within the
    /// start tolerance) or over an approach of `blend` seconds, and handed to the RT thread.
    ///
    /// # Errors
    /// [`DaemonError::Trajectory`] when the start is too far (or the approach too fast);
    /// [`DaemonError::Busy`] if the payload ring is full.
    pub fn start(&mut self, plan: &Plan<N>, blend: Option<f64>) -> Result<(), DaemonError> {
        let (from, after) = self.start_point();
        let plan = match blend {
            Some(seconds) => plan.with_approach(&from, seconds)?.0,
            None => plan.begin(&from)?,
        };
        self.start_plan(Box::new(ScheduledPlan { plan, after }))
    }

    /// Where a plan started now begins: the current desired values at once, or — while a
    /// trajectory runs — its values `switch_lead` ahead on its time (position, velocity,
    /// acceleration: C² continuous), and that time.
    pub fn start_point(&mut self) -> (Desired<N>, Option<f64>) {
        let status = self.status();
        match (&self.running, status.trajectory_time) {
            (Some(old), Some(t)) if status.trajectory_rate == 1.0 => {
                let at = t + self.switch_lead;
                (old.at(at), Some(at))
            }
            _ => (status.desired, None),
        }
    }

    /// The robot model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// The trajectory limits of the configuration.
    pub fn trajectory_limits(&self) -> &TrajectoryLimits {
        &self.limits
    }

    /// The hierarchy with the gains last set.
    pub fn hierarchy(&self) -> &Hierarchy<N> {
        &self.hierarchy
    }

    /// The gains last set.
    pub fn gains(&self) -> Gains<N> {
        self.hierarchy.gains()
    }

    /// The control law.
    pub fn law(&self) -> Law {
        self.law
    }

    /// What the sampled-data check of new gains assumes about the loop.
    pub fn sampled_data(&self) -> &SampledData {
        &self.sampled
    }

    /// The elastic joints and torque loop the flexible check of new gains runs over
    /// (`[robot.elastic]`).
    pub fn elastic_range(&self) -> &ElasticRange<N> {
        &self.elastic
    }

    /// Ramps the controller's gains to `gains` over `ramp` seconds.
    ///
    /// # Errors
    /// [`DaemonError::Busy`] if the command ring is full.
    pub fn set_gains(&mut self, gains: Gains<N>, ramp: f64) -> Result<(), DaemonError> {
        self.command(LoopCommand::SetGains { gains, ramp })?;
        self.hierarchy.set_gains(&gains);
        Ok(())
    }

    /// Queues a loop command (trajectory stop or hold, session requests).
    ///
    /// # Errors
    /// [`DaemonError::Busy`] if the command ring is full.
    pub fn command(&mut self, command: LoopCommand) -> Result<(), DaemonError> {
        if command == LoopCommand::Hold {
            self.running = None;
        }
        self.host.push_command(command).map_err(|_| DaemonError::Busy)
    }

    /// The latest status snapshot.
    pub fn status(&mut self) -> Status {
        *self.host.status()
    }

    /// The latest fault with the cycles that led to it, if there was one.
    pub fn fault_report(&mut self) -> Option<FaultReport> {
        self.faults.read().report()
    }

    /// The records on their way from the RT thread to the disk (for a recorder to count its
    /// queue in, and a lockstep simulation to wait on).
    pub fn record_backlog(&self) -> rt::Backlog {
        self.host.backlog().clone()
    }

    /// Takes the cycle records waiting.
    pub fn drain_records(&mut self, f: impl FnMut(CycleRecord)) -> usize {
        self.host.drain_records(f)
    }

    /// Polls the status until `done` holds, for at most `timeout`, draining records into
    /// `records`.
    ///
    /// # Errors
    /// [`DaemonError::Timeout`] with the state and fault at the end.
    pub fn wait_for(
        &mut self,
        what: &'static str,
        timeout: Duration,
        mut records: impl FnMut(CycleRecord),
        mut done: impl FnMut(&Status) -> bool,
    ) -> Result<Status, DaemonError> {
        let start = Instant::now();
        loop {
            self.host.drain_records(&mut records);
            let status = self.status();
            if done(&status) {
                return Ok(status);
            }
            if start.elapsed() > timeout || !status.running {
                return Err(DaemonError::Timeout {
                    what,
                    seconds: start.elapsed().as_secs_f64(),
                    state: status.state,
                    fault: status.fault,
                });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Asks the loop to stop commanding (blend out, `friStop`) and leave; waits for it.
    ///
    /// # Errors
    /// [`DaemonError::Panicked`] if the RT thread panicked.
    pub fn shutdown(self) -> Result<(Exit, Status), DaemonError> {
        self.shutdown_draining(|_| {})
    }

    /// As [`shutdown`](Self::shutdown), handing every cycle record of the way out (and
    /// those still waiting) to `records`.
    ///
    /// # Errors
    /// [`DaemonError::Panicked`] if the RT thread panicked.
    pub fn shutdown_draining(
        mut self,
        mut records: impl FnMut(CycleRecord),
    ) -> Result<(Exit, Status), DaemonError> {
        while self.host.push_command(LoopCommand::Shutdown).is_err() {
            self.host.drain_records(&mut records);
            std::thread::sleep(Duration::from_millis(1));
        }
        while !self.thread.is_finished() {
            self.host.drain_records(&mut records);
            std::thread::sleep(Duration::from_millis(1));
        }
        let exit = self.thread.join().map_err(|_| DaemonError::Panicked)?;
        self.host.drain_records(&mut records);
        self.host.drop_returned();
        Ok((exit, *self.host.status()))
    }
}

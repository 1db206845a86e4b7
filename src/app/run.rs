//! `lwrd run`: the daemon on the robot PC: RT thread, FRI socket and control socket from the
//! configuration, `READY=1` to systemd, watchdog pings while the loop goes round, SIGTERM →
//! blend out, `friStop`, exit 0.
//!
//! `lwrd run --sim`: the same daemon with the simulated KRC in its process
//! ([`super::simulated`], on the clock the host keeps), serving the control socket, the
//! recorder and the live view of the configuration until SIGTERM or Ctrl-C, with no
//! trajectory of its own: the simulated robot a Python script, a notebook or a test harness
//! talks to.

use super::Result;
use super::config::ConfigArgs;
use super::simulated::{ClockArgs, ClockChoice, Setup, Simulated};
use crate::daemon::Daemon;
use crate::ipc::protocol::Method;
use crate::ipc::{Recording, Service};
use crate::record::RecordingInfo;
use crate::rt::{ShutdownSignal, Watchdog, notify_ready, notify_stopping};
use std::path::PathBuf;
use std::time::Duration;

/// `lwrd run`'s arguments.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// `--config` and `--set`.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Engage as soon as the KRC is in monitor mode and hold the pose.
    #[arg(long)]
    pub start: bool,
    /// With the simulated KRC in this process instead of a robot (loopback FRI).
    #[arg(long)]
    pub sim: bool,
    /// The simulated KRC's configuration (with `--sim`).
    #[arg(long, default_value = "config/sim.toml", requires = "sim")]
    pub sim_config: PathBuf,
    /// With `--sim`: `--realtime`, `--lockstep`; neither: the clock the host keeps.
    #[command(flatten)]
    pub clock: ClockArgs,
}

/// `lwrd run`: the daemon on the robot PC until SIGTERM; `start` engages as soon as the
/// robot is in monitor mode.
///
/// # Errors
/// A configuration, socket or RT set-up that fails (with `require_rt`, a refused SCHED_FIFO;
/// `fri.peer = "lockstep"`).
pub fn run(args: &RunArgs) -> Result<()> {
    if !args.sim && (args.clock.realtime || args.clock.lockstep) {
        return Err(
            "--realtime and --lockstep choose the simulated KRC's clock: they need --sim".into()
        );
    }
    let config = args.config.load()?;
    let signal = ShutdownSignal::install()?;
    if args.sim {
        return run_simulated(args, &config, &signal);
    }
    let daemon = Daemon::spawn(&config.daemon)?;
    let report = daemon.rt_report();
    tracing::info!(
        fri = %daemon.local_addr(), policy = report.policy.name(), priority = report.priority,
        "lwrd: RT thread up"
    );
    for warning in &report.warnings {
        tracing::warn!("{warning}");
    }
    // A recorder even when [record] is off, so that the socket's `record` can turn it on.
    let info = RecordingInfo::from_daemon_config(&config.daemon, &config.file)?;
    let recording = {
        let record = config.record.clone();
        if record.enabled {
            tracing::info!(directory = %record.directory.display(), "recording");
        }
        Some(Recording::new(record, info.clone(), daemon.record_backlog())?)
    };
    let service = Service::start(daemon, &config.socket, Watchdog::from_env(), recording)?;
    tracing::info!(socket = %service.socket_path().display(), "control socket up");
    let _live = crate::live::start_if_enabled(&config.live, &service.handle(), &info)?;
    serve(&service, args.start, &signal)?;
    let (last, recorded) = service.stop()?;
    stopped(&last, &recorded);
    Ok(())
}

/// `lwrd run --sim`.
fn run_simulated(
    args: &RunArgs,
    config: &super::config::Config,
    signal: &ShutdownSignal,
) -> Result<()> {
    let clock = ClockChoice::choose(args.clock, config.daemon.rt.priority);
    tracing::info!("lwrd run --sim: {}", clock.line());
    let setup = Setup {
        file: config,
        sim: &args.sim_config,
        clock: &clock,
        socket: config.socket.clone(),
        record: config.record.clone(),
        live: false,
    };
    let simulated = Simulated::start(setup)?;
    let (fri, krc) = simulated.addresses;
    tracing::info!(
        fri = %fri, krc = %krc, policy = simulated.rt.policy.name(), priority = simulated.rt.priority,
        "lwrd: RT thread up, simulated KRC ({:?} clock, {})", clock.clock, args.sim_config.display()
    );
    for warning in &simulated.rt.warnings {
        tracing::warn!("{warning}");
    }
    if config.record.enabled {
        tracing::info!(directory = %config.record.directory.display(), "recording");
    }
    tracing::info!(socket = %simulated.service.socket_path().display(), "control socket up");
    serve(&simulated.service, args.start, signal)?;
    let (last, recorded, _) = simulated.stop()?;
    stopped(&last, &recorded);
    Ok(())
}

/// `READY=1`, then the loop until SIGTERM (with `start`, engaging once the robot is in
/// monitor mode), then `STOPPING=1`.
fn serve(service: &Service, start: bool, signal: &ShutdownSignal) -> Result<()> {
    notify_ready()?;
    let mut engaged = !start;
    while !signal.requested() {
        if service.is_finished() {
            return Err("the real-time loop stopped".into());
        }
        if !engaged {
            let status = service.call(Method::Status)?;
            if status["state"] == "Monitoring" {
                service.call(Method::Engage)?;
                engaged = true;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::info!("stopping (blend out, friStop)");
    notify_stopping()?;
    Ok(())
}

/// Logs what was recorded and how the session ended.
fn stopped(last: &crate::daemon::Status, recorded: &[crate::record::RecordSummary]) {
    for file in recorded.iter().flat_map(|r| &r.files) {
        tracing::info!(file = %file.display(), "recorded");
    }
    tracing::info!(
        cycles = last.counters.cycles, state = ?last.state,
        "stopped after {} cycles in state {:?}", last.counters.cycles, last.state
    );
}

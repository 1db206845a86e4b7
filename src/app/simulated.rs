//! The simulated robot that `lwrd demo` and `lwrd run --sim` assemble: the daemon with its
//! control socket, recorder and live view, and the simulated KRC ([`crate::sim::peer`]) on a
//! thread of the same process, talking FRI over loopback UDP.
//!
//! # The clock
//!
//! By default the host is measured first ([`crate::rt::probe`]: half a second of 1 ms
//! timer wake-ups at the RT thread's priority). Where none was over half a period late and
//! the machine is not virtual, the simulated KRC runs on its real-time clock, as the robot
//! would; where the host did not keep the timing, or is a virtual machine (whose vCPUs the
//! hypervisor stops for milliseconds now and then, too rarely for half a second to show),
//! it runs paced lockstep: simulated time at real-time pace, which stops while either side
//! waits for a CPU, so that the host's stalls never fault the session. `--realtime` forces
//! the real-time clock, `--lockstep` runs lockstep as fast as it goes (deterministic).
//!
//! On a lockstep clock (paced or not) the daemon takes `fri.peer = "lockstep"` (silence
//! judged over a second), the simulated KRC waits up to a second for each answer, and it
//! waits for the recorder ([`Backpressure`]), so nothing is lost; on the real-time clock
//! what the queues cannot hold is dropped and counted.

use super::Result;
use super::config::Config;
use crate::daemon::{Daemon, Status};
use crate::ipc::{Recording, Service, SocketConfig};
use crate::live::LiveServer;
use crate::record::{RecordConfig, RecordSummary, RecordingInfo};
use crate::rt::probe::{DEFAULT_WAKEUPS, TimerProbe, probe_timer};
use crate::rt::{FriPeer, RtReport};
use crate::sim::peer::{Backpressure, Clock, Overrides, Peer, PeerError, SimConfig, Summary};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// How long the simulated KRC waits for an answer on a lockstep clock \[ms\]: as long as
/// the daemon waits for a measurement there ([`crate::rt::socket::MAX_RECEIVE_TIMEOUT_MS`]).
const LOCKSTEP_ANSWER_TIMEOUT_MS: u32 = 1000;

/// `--realtime` and `--lockstep`: the simulated KRC's clock, chosen by measuring the host
/// when neither is given.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct ClockArgs {
    /// Run the simulated KRC on its real-time clock even where this host did not keep 1 ms
    /// timing (by default such a host gets paced lockstep).
    #[arg(long, conflicts_with = "lockstep")]
    pub realtime: bool,
    /// Run the simulated KRC in lockstep, as fast as it goes (deterministic, faster than
    /// real time), instead of at real-time pace.
    #[arg(long)]
    pub lockstep: bool,
}

/// The clock chosen, and why: [`ClockChoice::line`] says it in one line.
#[derive(Debug, Clone)]
pub struct ClockChoice {
    /// The simulated KRC's clock.
    pub clock: Clock,
    /// The host's measurement, when it was made (neither flag given).
    pub probe: Option<TimerProbe>,
}

impl ClockChoice {
    /// `--realtime`, `--lockstep`, or else the clock [`probe_timer`] at `priority` calls for.
    pub fn choose(args: ClockArgs, priority: u8) -> Self {
        if args.realtime {
            return Self { clock: Clock::Realtime, probe: None };
        }
        if args.lockstep {
            return Self { clock: Clock::Lockstep, probe: None };
        }
        let probe = probe_timer(priority, Duration::from_millis(1), DEFAULT_WAKEUPS);
        let clock = if probe.keeps_time() { Clock::Realtime } else { Clock::Paced };
        Self { clock, probe: Some(probe) }
    }

    /// One line: the clock and why, e.g. "simulated time at real-time pace (paced lockstep):
    /// this host did not keep 1 ms timing (500 timer wake-ups …: 3 over half a period late
    /// …); --realtime forces the real-time clock".
    pub fn line(&self) -> String {
        match (self.clock, &self.probe) {
            (Clock::Realtime, Some(p)) => {
                format!("real-time clock: this host kept 1 ms timing ({p})")
            }
            (Clock::Paced, Some(p)) if p.late > 0 => format!(
                "simulated time at real-time pace (paced lockstep): this host did not keep 1 ms \
                 timing ({p}); --realtime forces the real-time clock"
            ),
            (Clock::Paced, Some(p)) => format!(
                "simulated time at real-time pace (paced lockstep): this host is a virtual \
                 machine, whose vCPUs the hypervisor can stop for milliseconds at any time \
                 ({p}); --realtime forces the real-time clock"
            ),
            (Clock::Realtime, None) => "real-time clock (--realtime)".into(),
            (Clock::Lockstep, _) => "lockstep, as fast as it goes (--lockstep)".into(),
            (Clock::Paced, None) => "simulated time at real-time pace (paced lockstep)".into(),
        }
    }

    /// The simulated KRC's clock is a lockstep one (paced or not).
    pub fn is_lockstep(&self) -> bool {
        self.clock != Clock::Realtime
    }
}

/// Runs the simulated KRC on its own thread, at a real-time priority just below the
/// daemon's when the machine grants one (a KRC is a real-time controller too; on a loaded
/// 2-core VM a normal thread misses cycles).
pub(super) fn spawn_peer(
    mut peer: Peer,
    stop: Arc<AtomicBool>,
    daemon_priority: u8,
) -> JoinHandle<std::result::Result<Summary, PeerError>> {
    std::thread::spawn(move || {
        let config = crate::rt::RtConfig {
            priority: daemon_priority.saturating_sub(1).max(1),
            lock_memory: false,
            prefault_stack_bytes: 0,
            require_rt: false,
            ..crate::rt::RtConfig::default()
        };
        let _ = crate::rt::configure_current_thread(&config);
        peer.run(&stop)
    })
}

/// What [`Simulated::start`] puts together, on top of the configuration file.
#[derive(Debug)]
pub struct Setup<'a> {
    /// The whole configuration file (its `[fri]` bind and peer are replaced).
    pub file: &'a Config,
    /// The simulated KRC's configuration file.
    pub sim: &'a Path,
    /// The clock.
    pub clock: &'a ClockChoice,
    /// The control socket.
    pub socket: SocketConfig,
    /// The recorder.
    pub record: RecordConfig,
    /// Serve the live view whatever `[live]` says.
    pub live: bool,
}

/// The daemon, its control socket and the simulated KRC, running.
#[derive(Debug)]
pub struct Simulated {
    /// The control socket and what stands behind it.
    pub service: Service,
    /// The RT thread's set-up.
    pub rt: RtReport,
    /// The daemon's FRI address and the simulated KRC's.
    pub addresses: (std::net::SocketAddr, std::net::SocketAddr),
    live: Option<LiveServer>,
    peer: JoinHandle<std::result::Result<Summary, PeerError>>,
    stop: Arc<AtomicBool>,
}

impl Simulated {
    /// Starts the daemon on an ephemeral loopback port, the control socket, the recorder,
    /// the live view (when enabled) and the simulated KRC sending to the daemon.
    ///
    /// # Errors
    /// A configuration that does not load or a socket that does not bind.
    pub fn start(setup: Setup<'_>) -> Result<Self> {
        let Setup { file, sim, clock, socket, record, live } = setup;
        let mut config = file.daemon.clone();
        config.fri.bind = "127.0.0.1:0".parse()?;
        // The simulated KRC sends from loopback (and `require_rt` needs an address).
        config.fri.robot = Some(crate::rt::RobotAddr::Ip(std::net::Ipv4Addr::LOCALHOST.into()));
        let lockstep = clock.is_lockstep();
        // Its clock stands still while its thread waits for a CPU or for the recorder:
        // that pause is no silence of the robot's.
        config.fri.peer = if lockstep { FriPeer::Lockstep } else { FriPeer::Krc };
        // A lockstep peer on the robot PC's settings would be refused: here it is simulated.
        config.rt.require_rt &= !lockstep;
        let daemon = Daemon::spawn(&config)?;
        let rt = daemon.rt_report().clone();
        let fri = daemon.local_addr();
        let mut sim_config = SimConfig::load(sim)?;
        // The simulated KRC runs the KRL program the daemon is configured for (and opens
        // FRI at its period unless the simulator's file sets one).
        sim_config.krc.handshake.program = config.krl.program;
        sim_config.apply(&Overrides {
            remote: Some(fri),
            clock: Some(clock.clock),
            timeout_ms: lockstep.then_some(LOCKSTEP_ANSWER_TIMEOUT_MS),
            quiet: true,
            ..Overrides::default()
        });
        let mut peer = Peer::new(&sim_config)?;
        let peer_addr = peer.local_addr()?;
        let backlog = daemon.record_backlog();
        if lockstep {
            // Half the smallest queue on the way: the simulated world waits long before a
            // record could be dropped.
            let smallest = config.rt.queues.records.min(record.queue_records) as u64;
            peer.set_backpressure(Backpressure {
                backlog: backlog.clone(),
                high_water: smallest / 2,
            });
        }
        let info = RecordingInfo::from_daemon_config(&config, &file.file)?;
        let recording = Recording::new(record, info.clone(), backlog)?;
        let service = Service::start(daemon, &socket, None, Some(recording))?;
        let mut live_config = file.live.clone();
        live_config.enabled |= live;
        let live = crate::live::start_if_enabled(&live_config, &service.handle(), &info)?;
        let stop = Arc::new(AtomicBool::new(false));
        let peer = spawn_peer(peer, Arc::clone(&stop), config.rt.priority);
        Ok(Self { service, rt, addresses: (fri, peer_addr), live, peer, stop })
    }

    /// Stops the live view, the daemon (a session that commands blends out and stops
    /// first) and then the simulated KRC; returns the daemon's last status, what was
    /// recorded and the simulated KRC's summary.
    ///
    /// # Errors
    /// The daemon's, or the simulated KRC's (a socket error, a plant that failed).
    pub fn stop(self) -> Result<(Status, Vec<RecordSummary>, Summary)> {
        drop(self.live);
        let (last, recorded) = self.service.stop()?;
        self.stop.store(true, Ordering::Relaxed);
        let summary = self.peer.join().map_err(|_| "the simulated KRC panicked")??;
        Ok((last, recorded, summary))
    }
}

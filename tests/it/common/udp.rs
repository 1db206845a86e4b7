//! The daemon and the simulated KRC over loopback UDP, for the integration tests.

use super::{repo_path, shipped};
use lwrd::app::config::Config;
use lwrd::daemon::{CycleRecord, Daemon, DaemonConfig, Request, State, Status};
use lwrd::sim::peer::{Clock, Overrides, Peer, SimConfig, Summary};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// Long enough for anything a test waits for on a loaded CI machine.
pub const LONG: Duration = Duration::from_secs(60);

/// `config/lwrd.toml` made fit for a lockstep test: any local port, no RT, no DSCP, and a
/// receive timeout of 1 s (in lockstep the robot's clock stands still while the peer's
/// thread waits for a CPU: a receive timeout would count as robot periods missed); then
/// `edit`.
pub fn daemon_config(edit: impl FnOnce(&mut DaemonConfig)) -> DaemonConfig {
    file_config(|c| edit(&mut c.daemon)).daemon
}

/// The whole file of [`daemon_config`] (with `[socket]` and `[record]`), then `edit`.
pub fn file_config(edit: impl FnOnce(&mut Config)) -> Config {
    let mut config = shipped();
    let d = &mut config.daemon;
    d.fri.bind = "127.0.0.1:0".parse().unwrap();
    d.fri.receive_timeout_ms = 1000;
    d.fri.dscp = None;
    d.rt.require_rt = false;
    d.rt.lock_memory = false;
    edit(&mut config);
    config
}

/// A daemon from [`daemon_config`].
pub fn daemon(edit: impl FnOnce(&mut DaemonConfig)) -> Daemon {
    Daemon::spawn(&daemon_config(edit)).expect("the daemon starts")
}

/// A running simulated KRC.
pub struct SimKrc {
    thread: JoinHandle<Summary>,
    stop: Arc<AtomicBool>,
}

impl SimKrc {
    /// `config/sim.toml` with `extra` TOML appended (faults, loads), in lockstep, sending
    /// to `remote`.
    pub fn spawn(remote: std::net::SocketAddr, extra: &str) -> Self {
        Self::spawn_with(remote, extra, &[])
    }

    /// As [`SimKrc::spawn`], with `KEY=VALUE` settings (`lwrd sim-peer --set`).
    pub fn spawn_with(remote: std::net::SocketAddr, extra: &str, sets: &[&str]) -> Self {
        let text = std::fs::read_to_string(repo_path("config/sim.toml")).unwrap();
        let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
        let mut config =
            SimConfig::from_toml_str_with(&format!("{text}\n{extra}"), &repo_path("config"), &sets)
                .unwrap();
        let overrides = Overrides {
            remote: Some(remote),
            clock: Some(Clock::Lockstep),
            quiet: true,
            ..Overrides::default()
        };
        config.apply(&overrides);
        // Lockstep: a wall-clock wait for an answer longer than a loaded CI machine ever
        // keeps the daemon from answering (the default 100 ms counts a slow answer as
        // missed, and the tests are not about that).
        config.peer.timeout_ms = 2000;
        let mut peer = Peer::new(&config).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        Self { thread: std::thread::spawn(move || peer.run(&flag).expect("the peer runs")), stop }
    }

    /// Stops the peer; its summary.
    pub fn stop(self) -> Summary {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().expect("the peer thread")
    }
}

/// Waits for `Monitoring`, requests the start, waits for `Running`.
pub fn engage(d: &mut Daemon, records: &mut Vec<CycleRecord>) -> Status {
    d.wait_for("monitoring", LONG, |r| records.push(r), |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Start).unwrap();
    d.wait_for("running", LONG, |r| records.push(r), |s| s.state == State::Running).unwrap()
}

/// Waits for `cycles` more cycles of the session.
pub fn run_for(d: &mut Daemon, cycles: u64, records: &mut Vec<CycleRecord>) -> Status {
    let from = d.status().counters.cycles;
    d.wait_for("cycles", LONG, |r| records.push(r), |s| s.counters.cycles >= from + cycles).unwrap()
}

/// Experiment #1's motion (`config/trajectory-exp1.json`, 12 s) validated by `d`.
pub fn exp1_plan(d: &Daemon) -> lwrd::trajectory::Plan<7> {
    d.plan_file(&repo_path("config/trajectory-exp1.json")).expect("exp1 validates").0
}

/// Starts experiment #1's motion on the running daemon.
pub fn start_exp1(d: &mut Daemon) {
    let plan = exp1_plan(d);
    d.start(&plan, None).expect("exp1 starts");
}

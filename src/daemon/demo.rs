//! `lwrd demo` and `lwrd run`: the daemon's two front ends for now.
//!
//! - [`demo`]: the simulated KRC ([`crate::sim::peer`], real time or lockstep) and the
//!   daemon in one process over loopback UDP; engage; the paper's experiment #1 motion; a
//!   live one-line status; a summary (errors per level, timing, faults).
//! - [`run`]: the daemon alone on the robot PC: RT thread and socket from the configuration,
//!   `READY=1` to systemd, watchdog pings only while cycles advance, SIGTERM → blend out,
//!   `friStop`, exit 0. (The control socket that starts motions comes with its own issue;
//!   `--start` engages and holds the pose.)

use super::{Daemon, DaemonConfig, DaemonError, Request, State, Status};
use crate::paper::{self, Setup};
use crate::rt::{ShutdownSignal, Watchdog, notify_ready, notify_stopping};
use crate::sim::peer::{Clock, Overrides, Peer, SimConfig, Summary};
use std::error::Error;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

type Result<T> = std::result::Result<T, Box<dyn Error>>;

/// Runs the simulated KRC on its own thread, at a real-time priority just below the
/// daemon's when the machine grants one (a KRC is a real-time controller too; on a loaded
/// 2-core VM a normal thread misses cycles).
fn spawn_peer(
    mut peer: Peer,
    stop: Arc<AtomicBool>,
    daemon_priority: u8,
) -> std::thread::JoinHandle<std::result::Result<Summary, crate::sim::peer::PeerError>> {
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

fn line(status: &Status) -> String {
    let errors: Vec<String> =
        (0..status.levels).map(|i| format!("{:.2e}", status.level_error[i])).collect();
    let p99 = status.timing.latency.percentile(99.0).map_or(0.0, |d| d.as_secs_f64() * 1e6);
    format!(
        "{:<10} cycle {:>6}  t {:>6.2} s  {:?}/{:?}  latency p99 {:>5.0} µs  missed {}  errors [{}]",
        format!("{:?}", status.state),
        status.counters.cycles,
        status.time,
        status.fri_state,
        status.quality,
        p99,
        status.timing.missed,
        errors.join(", ")
    )
}

/// Runs the demo with the daemon configuration `daemon_config` and the peer's `sim_config`.
///
/// # Errors
/// A configuration that does not load, a socket that does not bind, or a session that does
/// not reach its states in time.
pub fn demo(daemon_config: &Path, sim_config: &Path, lockstep: bool, duration: f64) -> Result<()> {
    let mut config = DaemonConfig::load(daemon_config)?;
    config.fri.bind = "127.0.0.1:0".parse()?;
    config.fri.robot = None;
    let mut daemon = Daemon::spawn(&config)?;
    let report = daemon.rt_report();
    println!(
        "lwrd demo: daemon on {}, RT thread {} priority {}{}",
        daemon.local_addr(),
        report.policy.name(),
        report.priority,
        if report.is_realtime() {
            ""
        } else {
            " (not real-time on this machine: development mode)"
        }
    );
    let mut sim = SimConfig::load(sim_config)?;
    let clock = if lockstep { Clock::Lockstep } else { Clock::Realtime };
    sim.apply(&Overrides {
        remote: Some(daemon.local_addr()),
        clock: Some(clock),
        quiet: true,
        ..Overrides::default()
    });
    let peer = Peer::new(&sim)?;
    println!("simulated KRC on {} ({clock:?} clock), {}", peer.local_addr()?, sim_config.display());
    let stop = Arc::new(AtomicBool::new(false));
    let peer = spawn_peer(peer, Arc::clone(&stop), config.rt.priority);

    let outcome = drive(&mut daemon, duration);
    let (_, last) = daemon.shutdown()?;
    stop.store(true, Ordering::Relaxed);
    let summary: Summary = peer.join().map_err(|_| "the simulated KRC panicked")??;
    outcome?;
    println!("\n{}", line(&last));
    summarise(&last, &summary);
    Ok(())
}

/// Waits (up to a minute) until the session is in `state`, showing the status meanwhile.
fn wait_state(
    daemon: &mut Daemon,
    what: &'static str,
    state: State,
    show: &mut impl FnMut(&Status),
) -> Result<Status> {
    Ok(daemon.wait_for(
        what,
        Duration::from_secs(60),
        |_| {},
        |s| {
            show(s);
            s.state == state
        },
    )?)
}

fn drive(daemon: &mut Daemon, duration: f64) -> Result<()> {
    let mut out = std::io::stdout();
    let mut last_print = Instant::now();
    let mut show = |status: &Status| {
        if last_print.elapsed() > Duration::from_millis(100) {
            last_print = Instant::now();
            print!("\r{}", line(status));
            out.flush().ok();
        }
    };
    wait_state(daemon, "the KRC in monitor mode", State::Monitoring, &mut show)?;
    daemon.request(Request::Start)?;
    wait_state(daemon, "Running", State::Running, &mut show)?;
    let setup = Setup::new(Path::new("config"))?;
    let mut runs = paper::lwr_exp1(&setup, false, duration)?;
    daemon.start_trajectory(runs.remove(0).trajectory)?;
    let mut max_error = [0.0f64; 7];
    let status = daemon.wait_for(
        "the end of the motion",
        Duration::from_secs_f64(duration * 10.0 + 30.0),
        |_| {},
        |s| {
            show(s);
            for (m, e) in max_error.iter_mut().zip(&s.level_error) {
                *m = m.max(*e);
            }
            s.fault.is_some() || s.trajectory_time.is_some_and(|t| t >= duration)
        },
    )?;
    if let Some(fault) = status.fault {
        return Err(format!("fault: {fault}").into());
    }
    println!();
    let names = ["tcp translation [m]", "tcp orientation [rad]", "joint 1 [rad]"];
    for (i, m) in max_error.iter().take(status.levels).enumerate() {
        println!("  max error, level {} ({}): {:.3e}", i + 1, names.get(i).unwrap_or(&""), m);
    }
    daemon.request(Request::Stop)?;
    wait_state(daemon, "monitor mode again", State::Monitoring, &mut show)?;
    Ok(())
}

fn summarise(status: &Status, peer: &Summary) {
    let t = status.timing.summary();
    let us = |d: f64| format!("{d:.0} µs");
    println!(
        "daemon: {} cycles, {} missed (longest run {}), decode errors {}, faults {:?}",
        status.counters.cycles, t.missed, t.longest_miss_run, status.decode_errors, status.fault
    );
    println!(
        "packet-in to packet-out latency: p50 {}, p99 {}, p99.9 {}, max {}; compute p50 {}",
        us(t.latency.p50_us),
        us(t.latency.p99_us),
        us(t.latency.p999_us),
        us(t.latency.max_us),
        us(t.compute.p50_us)
    );
    println!(
        "model check (robot − ours): max |ΔM| {:.2e} kg·m², max |Δg| {:.2e} N·m",
        status.model_check.mass_matrix, status.model_check.gravity
    );
    println!(
        "simulated KRC: {} cycles, {:.1} s simulated in {:.1} s, state {:?}",
        peer.cycles, peer.sim_time, peer.wall_time, peer.state
    );
}

/// `lwrd run`: the daemon on the robot PC until SIGTERM.
///
/// # Errors
/// A configuration, socket or RT set-up that fails (with `require_rt`, a refused SCHED_FIFO).
pub fn run(config_path: &Path, start: bool) -> Result<()> {
    let config = DaemonConfig::load(config_path)?;
    let signal = ShutdownSignal::install()?;
    let mut daemon = Daemon::spawn(&config)?;
    let report = daemon.rt_report();
    eprintln!(
        "lwrd: FRI socket {}, RT thread {} priority {}",
        daemon.local_addr(),
        report.policy.name(),
        report.priority
    );
    for warning in &report.warnings {
        eprintln!("lwrd: WARNING: {warning}");
    }
    notify_ready()?;
    let mut watchdog = Watchdog::from_env();
    let mut started = false;
    let mut last_state = State::Waiting;
    while !signal.requested() {
        let status = daemon.status();
        if status.state != last_state {
            eprintln!(
                "lwrd: {:?} → {:?}{}",
                last_state,
                status.state,
                status.fault.map(|f| format!(" ({f})")).unwrap_or_default()
            );
            last_state = status.state;
        }
        if start && !started && status.state == State::Monitoring {
            daemon.request(Request::Start)?;
            started = true;
        }
        if let Some(w) = &mut watchdog {
            w.tick(status.iterations, Instant::now())?;
        }
        if !status.running {
            return Err("the real-time loop stopped".into());
        }
        daemon.drain_records(|_| {});
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("lwrd: stopping (blend out, friStop)");
    notify_stopping()?;
    let (_, last) = daemon.shutdown().map_err(|e: DaemonError| e.to_string())?;
    eprintln!("lwrd: stopped after {} cycles in state {:?}", last.counters.cycles, last.state);
    Ok(())
}

/// The loop's timing figures, as `lwrd bench loop` prints them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoopBench {
    /// Seconds held after engaging (the figures cover the whole run, monitor mode included).
    pub seconds: f64,
    /// The RT thread's scheduling.
    pub policy: String,
    /// The timing summary (latency, period, jitter, compute; misses).
    pub timing: crate::rt::TimingSummary,
    /// Faults during the run.
    pub fault: Option<String>,
}

/// `lwrd bench loop`: the daemon against the simulated KRC on its real-time clock over
/// loopback, engaged and holding, for `seconds`; returns the timing figures.
///
/// # Errors
/// As [`demo`].
pub fn bench_loop(daemon_config: &Path, sim_config: &Path, seconds: f64) -> Result<LoopBench> {
    let mut config = DaemonConfig::load(daemon_config)?;
    config.fri.bind = "127.0.0.1:0".parse()?;
    config.fri.robot = None;
    let mut daemon = Daemon::spawn(&config)?;
    let policy =
        format!("{} priority {}", daemon.rt_report().policy.name(), daemon.rt_report().priority);
    let mut sim = SimConfig::load(sim_config)?;
    sim.apply(&Overrides {
        remote: Some(daemon.local_addr()),
        clock: Some(Clock::Realtime),
        quiet: true,
        ..Overrides::default()
    });
    let peer = Peer::new(&sim)?;
    let stop = Arc::new(AtomicBool::new(false));
    let peer = spawn_peer(peer, Arc::clone(&stop), config.rt.priority);
    let measured = (|| -> Result<(Status, Status)> {
        wait_state(&mut daemon, "monitor mode", State::Monitoring, &mut |_| {})?;
        daemon.request(Request::Start)?;
        let first = wait_state(&mut daemon, "Running", State::Running, &mut |_| {})?;
        std::thread::sleep(Duration::from_secs_f64(seconds));
        Ok((first, daemon.status()))
    })();
    let (_, _) = daemon.shutdown()?;
    stop.store(true, Ordering::Relaxed);
    let _ = peer.join();
    let (_, last) = measured?;
    Ok(LoopBench {
        seconds,
        policy,
        timing: last.timing.summary(),
        fault: last.fault.map(|f| f.to_string()),
    })
}

//! `lwrd demo`: the simulated robot of [`super::simulated`] (the daemon with its control
//! socket and the simulated KRC in one process over loopback UDP, on the clock the host can
//! keep: its first line says which and why); then, as a client of that socket, like any
//! user: engage, upload `config/trajectory-exp1.json` (the paper's experiment #1), start
//! it, a live one-line status, disengage; a summary (errors per level, timing, faults, the
//! records written and lost). The control socket lives in a
//! private directory `lwrd-demo-<pid>` in the temporary directory, removed at the end; a
//! demo that was killed leaves its directory behind, and the next demo removes those of
//! processes that are gone.

use super::Result;
use super::config::ConfigArgs;
use super::simulated::{ClockArgs, ClockChoice, Setup, Simulated};
use crate::daemon::Status;
use crate::ipc::{Client, ctl};
use crate::record::RecordSummary;
use crate::sim::peer::{Clock, Summary};
use serde_json::{Value, json};
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `lwrd demo`'s arguments.
#[derive(Debug, clap::Args)]
// The doc comments are clap's help texts: units in brackets, not links.
#[allow(rustdoc::broken_intra_doc_links)]
pub struct DemoArgs {
    /// `--config` and `--set`.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The simulated KRC's configuration.
    #[arg(long, default_value = "config/sim.toml")]
    pub sim: PathBuf,
    /// `--realtime`, `--lockstep`; neither: the clock the host keeps.
    #[command(flatten)]
    pub clock: ClockArgs,
    /// The trajectory uploaded through the control socket.
    #[arg(long, default_value = "config/trajectory-exp1.json")]
    pub trajectory: PathBuf,
    /// Stop after this much of the trajectory [s].
    #[arg(long, default_value_t = 12.0)]
    pub duration: f64,
    /// Where the recording (MCAP) and its plots go.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Serve the live view (Foxglove WebSocket) too, as `live.enabled = true` does; the
    /// address to open is printed.
    #[arg(long)]
    pub live: bool,
}

/// The demo's private directory for its control socket: `lwrd-demo-<pid>` in the
/// temporary directory, mode 0700, removed with everything in it when dropped (an error
/// or a panic included). Making one first removes the directories of earlier demos whose
/// process is gone (killed: `kill -9` runs no destructor).
#[derive(Debug)]
struct PrivateDir(PathBuf);

/// The name of a demo's private directory.
const PRIVATE_PREFIX: &str = "lwrd-demo-";

impl PrivateDir {
    fn create() -> Result<Self> {
        let temp = std::env::temp_dir();
        remove_orphans(&temp);
        let dir = temp.join(format!("{PRIVATE_PREFIX}{}", std::process::id()));
        // A directory of an earlier process with our pid (long gone) would be ours to reuse.
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&dir)
            .map_err(|e| format!("{}: cannot create the demo's directory: {e}", dir.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for PrivateDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Removes the private directories in `temp` that belong to this user and to processes
/// that no longer exist.
fn remove_orphans(temp: &Path) {
    use std::os::unix::fs::MetadataExt;
    let Ok(entries) = std::fs::read_dir(temp) else { return };
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(PRIVATE_PREFIX))
            .and_then(|p| p.parse::<libc::pid_t>().ok())
            .filter(|&p| p > 0)
        else {
            continue;
        };
        // Not through a symbolic link, and only our own.
        let ours = std::fs::symlink_metadata(entry.path())
            .is_ok_and(|m| m.file_type().is_dir() && m.uid() == uid);
        // SAFETY: signal 0 only checks whether the process exists.
        let gone = unsafe { libc::kill(pid, 0) } == -1
            && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH);
        if ours && gone {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// Runs the demo of `args`: the daemon's configuration, the peer's and the trajectory
/// file, for at most `duration` seconds of it.
///
/// # Errors
/// A configuration that does not load, a socket that does not bind, a trajectory the
/// daemon refuses, or a session that does not reach its states in time.
pub fn demo(args: &DemoArgs) -> Result<()> {
    let DemoArgs { sim, trajectory, out, duration, .. } = args;
    let file = args.config.load()?;
    let clock = ClockChoice::choose(args.clock, file.daemon.rt.priority);
    println!("lwrd demo: {}", clock.line());
    // A private socket, so that the demo never meets a daemon running on this machine.
    let dir = PrivateDir::create()?;
    let mut socket = file.socket.clone();
    socket.path = Some(dir.0.join("lwrd.sock"));
    // Every cycle into an MCAP file under `out`, plotted at the end.
    let mut record = file.record.clone();
    record.enabled = true;
    record.directory = out.to_owned();
    record.prefix = "demo".into();
    let setup = Setup { file: &file, sim, clock: &clock, socket, record, live: args.live };
    let simulated = Simulated::start(setup)?;
    let (fri, krc) = simulated.addresses;
    let rt = &simulated.rt;
    println!(
        "daemon on {fri}, RT thread {} priority {}{}; simulated KRC on {krc} ({:?} clock), {}",
        rt.policy.name(),
        rt.priority,
        if rt.is_realtime() { "" } else { " (not real-time on this machine: development mode)" },
        clock.clock,
        sim.display()
    );
    println!("control socket {}", simulated.service.socket_path().display());

    let outcome = drive(simulated.service.socket_path(), trajectory, *duration);
    let (last, recorded, summary) = simulated.stop()?;
    drop(dir);
    summarise(&last, &summary, &recorded);
    let outcome =
        outcome.map_err(|e| match held_up(clock.clock, summary.overruns, summary.cycles) {
            Some(hint) => format!("{e}\n{hint}").into(),
            None => e,
        });
    for file in recorded.iter().flat_map(|r| &r.files) {
        println!("recorded {}", file.display());
        let plotted = crate::record::plot_recording(file, &file.with_extension(""))?;
        println!("  {}", plotted.losses);
        for png in &plotted.files {
            println!("  plot {}", png.display());
        }
    }
    outcome
}

/// What to say after a real-time demo that failed while the simulated KRC was itself held
/// up (`overruns` of its `cycles` started over half a period late): its cycles start on the
/// wall clock, so a host that stalls its threads for milliseconds (a busy or virtualised
/// machine) stalls the robot's side and the daemon's alike, and the daemon stops as it
/// would on the robot.
fn held_up(clock: Clock, overruns: u64, cycles: u64) -> Option<String> {
    (clock == Clock::Realtime && overruns > 0).then(|| {
        format!(
            "  the simulated KRC was itself held up: {overruns} of its {cycles} cycles started \
             over half a period late, so this machine did not keep the 1 ms timing; \
             `lwrd demo` without --realtime runs the same demo on simulated time at real-time \
             pace"
        )
    })
}

/// The demo as a client of the control socket.
fn drive(socket: &Path, trajectory: &Path, duration: f64) -> Result<()> {
    let mut client = Client::connect(socket)?;
    let minute = Duration::from_secs(60);
    let state = |s: &Value, name: &str| s["state"] == name;
    // A session that faults ends the demo with the fault, whatever it was waiting for.
    let faulted = |s: &Value| !s["fault"].is_null();
    let fault = |s: &Value| s["fault"]["message"].as_str().map(|f| format!("fault: {f}"));
    ctl::wait_until(&mut client, "monitor mode", minute, true, |s| state(s, "Monitoring"))?;
    client.call("engage", None)?;
    let engaged = ctl::wait_until(&mut client, "Running", minute, true, |s| {
        state(s, "Running") || faulted(s)
    })?;
    if let Some(fault) = fault(&engaged) {
        return Err(fault.into());
    }
    let uploaded = client
        .call("upload", Some(ctl::upload_params(trajectory)?))
        .map_err(|e| ctl::in_file(trajectory, e))?;
    let id = uploaded["id"].as_u64().ok_or("upload returned no id")?;
    let length = uploaded["summary"]["duration"].as_f64().unwrap_or(duration);
    println!("\nuploaded {} as trajectory {id}: {:.1} s", trajectory.display(), length);
    client.call("start", Some(json!({"id": id})))?;
    let until = duration.min(length);
    let mut max_error: Vec<f64> = Vec::new();
    let done = ctl::wait_until(
        &mut client,
        "the end of the motion",
        Duration::from_secs_f64(until * 10.0 + 30.0),
        true,
        |s| {
            if let Some(levels) = s["levels"].as_array() {
                max_error.resize(levels.len(), 0.0);
                for (m, l) in max_error.iter_mut().zip(levels) {
                    *m = m.max(l["error"].as_f64().unwrap_or(0.0));
                }
            }
            faulted(s) || s["trajectory"]["time"].as_f64().is_some_and(|t| t >= until)
        },
    )?;
    println!();
    if let Some(fault) = fault(&done) {
        return Err(fault.into());
    }
    let names = ["tcp translation [m]", "tcp orientation [rad]", "joint 1 [rad]"];
    for (i, m) in max_error.iter().enumerate() {
        println!("  max error, level {} ({}): {:.3e}", i + 1, names.get(i).unwrap_or(&""), m);
    }
    client.call("disengage", None)?;
    ctl::wait_until(&mut client, "monitor mode again", minute, true, |s| state(s, "Monitoring"))?;
    println!();
    Ok(())
}

fn summarise(status: &Status, peer: &Summary, recorded: &[RecordSummary]) {
    let (t, c) = (status.timing.summary(), status.counters);
    let us = |d: f64| format!("{d:.0} µs");
    println!(
        "daemon: {} cycles, {} missed (longest run {}), decode errors {}, faults {:?}",
        c.cycles, c.missed, c.longest_miss_run, status.decode_errors, status.fault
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
    let k = &peer.krc;
    println!(
        "simulated KRC: {} cycles, {:.1} s simulated in {:.1} s, state {:?}; answers {} in \
         time, {} missed ({} late); {} cycles started over half a period late",
        peer.cycles,
        peer.sim_time,
        peer.wall_time,
        peer.state,
        k.answered,
        k.missed,
        k.late,
        peer.overruns
    );
    let written: u64 = recorded.iter().map(|r| r.counts.records_written).sum();
    let queue: u64 = recorded.iter().map(|r| r.counts.records_dropped).sum();
    let peak = recorded.iter().map(|r| r.counts.queue_peak).max().unwrap_or(0);
    let ring = status.records_dropped;
    println!(
        "recording: {written} of {} cycle records written, {} lost ({ring} in the RT ring, \
         {queue} in the recorder's queue); the queue held at most {peak}; the simulated KRC \
         waited {} times for the recorder ({:.3} s)",
        status.counters.cycles,
        ring + queue,
        peer.backpressure_waits,
        peer.backpressure_seconds
    );
}

#[cfg(test)]
mod tests {
    use super::held_up;
    use crate::sim::peer::Clock;

    /// The hint names the count and the way out, only for a real-time run that was held up.
    #[test]
    fn a_failed_demo_says_when_the_machine_did_not_keep_time() {
        let hint = held_up(Clock::Realtime, 41, 3105).expect("a hint");
        assert!(hint.contains("41 of its 3105 cycles") && hint.contains("--realtime"), "{hint}");
        assert_eq!(held_up(Clock::Realtime, 0, 3105), None);
        assert_eq!(held_up(Clock::Paced, 41, 3105), None);
        assert_eq!(held_up(Clock::Lockstep, 41, 3105), None);
    }
}

//! A lab day in lockstep, end to end: the daemon behind its control socket, recording every
//! cycle, against simulated KRCs that come and go — and at the end every recorded cycle is
//! in the files and the loop's counters agree with each other.
//!
//! The day, in order, with many clients polling `status` and two subscribers (one that
//! reads, one that reads slowly) throughout:
//!
//! 1. engage; upload a trajectory as JSON and one as CSV; start the first, change the gains
//!    while it runs, switch to the second with a blend; stop (decelerate to a hold); hold;
//! 2. the robot goes silent while engaged (its KRC process ends): the link is lost, the
//!    session is `Faulted` and says so;
//! 3. a new KRC (another source port) appears: once the silent one's lock is released it
//!    takes over, the fault stays until `recover`; recover, engage again, run a trajectory,
//!    disengage; its network is cut for 2 ms on the way (bridged, counted as missed);
//! 4. that KRC restarts by itself (counters back to 0): a new FRI session, back in
//!    `Monitoring`; engage and disengage once more.
//!
//! A lockstep KRC waits for the recorder (back-pressure), so nothing may be lost.

use crate::common::repo_path;
use lwrd::daemon::Daemon;
use lwrd::ipc::{Client, Recording, Service};
use lwrd::record::RecordConfig;
use lwrd::rt::Backlog;
use lwrd::sim::peer::{Backpressure, Clock, Overrides, Peer, SimConfig, Summary};
use serde_json::{Value, json};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(120);

/// A simulated KRC in lockstep that waits for the daemon's recorder.
struct Krc {
    thread: JoinHandle<Summary>,
    stop: Arc<AtomicBool>,
}

impl Krc {
    fn spawn(remote: SocketAddr, backlog: &Backlog, extra: &str) -> Self {
        let text = std::fs::read_to_string(repo_path("config/sim.toml")).unwrap();
        let mut config =
            SimConfig::from_toml_str(&format!("{text}\n{extra}"), &repo_path("config")).unwrap();
        config.apply(&Overrides {
            remote: Some(remote),
            clock: Some(Clock::Lockstep),
            // Other tests share the two cores: wait for a starved daemon.
            timeout_ms: Some(5000),
            quiet: true,
            ..Overrides::default()
        });
        let mut peer = Peer::new(&config).unwrap();
        peer.set_backpressure(Backpressure { backlog: backlog.clone(), high_water: 1024 });
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        Self { thread: std::thread::spawn(move || peer.run(&flag).unwrap()), stop }
    }

    fn stop(self) -> Summary {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

fn wait(c: &mut Client, what: &str, done: impl FnMut(&Value) -> bool) -> Value {
    lwrd::ipc::ctl::wait_until(c, what, LONG, false, done).unwrap_or_else(|e| panic!("{e}"))
}

fn wait_state(c: &mut Client, state: &str) -> Value {
    wait(c, state, |s| s["state"] == state)
}

fn trajectory_time_past(c: &mut Client, id: &Value, t: f64) -> Value {
    wait(c, "motion", |s| {
        s["trajectory"]["id"] == *id && s["trajectory"]["time"].as_f64().is_some_and(|x| x > t)
    })
}

fn upload(c: &mut Client, file: &str) -> Value {
    let params = lwrd::ipc::ctl::upload_params(&repo_path(file)).unwrap();
    c.call("upload", Some(params)).unwrap()["id"].clone()
}

/// The `/joint_state` sequence numbers (the cycle of each record) of all files, in order.
fn recorded_cycles(files: &[PathBuf]) -> Vec<u64> {
    let mut cycles = Vec::new();
    for file in files {
        let bytes = std::fs::read(file).unwrap();
        cycles.extend(
            mcap::MessageStream::new(&bytes)
                .unwrap()
                .map(Result::unwrap)
                .filter(|m| m.channel.topic == "/joint_state")
                .map(|m| u64::from(m.sequence)),
        );
    }
    cycles
}

#[test]
fn a_lab_day_loses_no_cycle_and_keeps_its_counters_consistent() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lab_day");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = crate::common::udp::file_config(|c| c.socket.path = Some(dir.join("lwrd.sock")));
    let daemon = Daemon::spawn(&config.daemon).unwrap();
    let addr = daemon.local_addr();
    let backlog = daemon.record_backlog();
    let info = crate::common::shipped_info();
    let record = RecordConfig { directory: dir.join("rec"), ..RecordConfig::default() };
    let recording = Recording::new(record, info, backlog.clone()).unwrap();
    let service = Service::start(daemon, &config.socket, None, Some(recording)).unwrap();
    let path = dir.join("lwrd.sock");
    let mut krc = Krc::spawn(addr, &backlog, "");
    let mut c = Client::connect(&path).unwrap();

    // The crowd: pollers, a reading subscriber and a slow one, all day long.
    let done = Arc::new(AtomicBool::new(false));
    let answered = Arc::new(AtomicU64::new(0));
    let mut crowd: Vec<JoinHandle<()>> = (0..6)
        .map(|_| {
            let (path, done, answered) = (path.clone(), Arc::clone(&done), Arc::clone(&answered));
            std::thread::spawn(move || {
                let mut c = Client::connect(&path).unwrap();
                while !done.load(Ordering::Relaxed) {
                    let s = c.call("status", None).unwrap();
                    assert!(s["state"].is_string(), "{s}");
                    answered.fetch_add(1, Ordering::Relaxed);
                    std::thread::sleep(Duration::from_millis(5));
                }
            })
        })
        .collect();
    for (stream, rate, pause_ms) in [("status", 50.0, 0u64), ("records", 1000.0, 20)] {
        let (path, done) = (path.clone(), Arc::clone(&done));
        crowd.push(std::thread::spawn(move || {
            let mut c = Client::connect(&path).unwrap();
            c.call("subscribe", Some(json!({"stream": stream, "rate_hz": rate}))).unwrap();
            let mut events = 0;
            while !done.load(Ordering::Relaxed) {
                let m = c.next_message().unwrap();
                assert!(m["event"].is_string(), "{m}");
                events += 1;
                std::thread::sleep(Duration::from_millis(pause_ms));
            }
            assert!(events > 10, "{stream}: {events} events");
        }));
    }

    // 1. Engage, uploads, a run with a gain change, a switch, a stop, a hold.
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    let exp1 = upload(&mut c, "config/trajectory-exp1.json");
    let joints = upload(&mut c, "config/trajectory-joints.csv");
    c.call("start", Some(json!({"id": exp1}))).unwrap();
    trajectory_time_past(&mut c, &exp1, 1.0);
    c.call("set_gains", Some(json!({"levels": [{"level": 1, "stiffness": 2000.0}], "ramp": 0.5})))
        .unwrap();
    trajectory_time_past(&mut c, &exp1, 2.0);
    c.call("start", Some(json!({"id": joints, "blend": 2.0}))).unwrap();
    trajectory_time_past(&mut c, &joints, 2.5);
    c.call("stop", None).unwrap();
    let held = wait(&mut c, "the hold", |s| s["trajectory"].is_null());
    assert_eq!(held["state"], "Running", "{held}");
    c.call("hold", None).unwrap();
    let before_cut = c.call("status", None).unwrap();
    assert!(before_cut["fault"].is_null(), "{before_cut}");

    // 2. The robot falls silent while engaged: a lost link, Faulted, and it says so.
    krc.stop();
    let lost = wait_state(&mut c, "Faulted");
    let message = lost["fault"]["message"].as_str().unwrap().to_owned();
    assert!(message.contains("silent") || message.contains("link"), "{lost}");

    // 3. Another KRC takes over; the fault stays until recover; a run; disengage.
    // Its network is cut for 2 ms a second into its day: bridged, and counted.
    krc = Krc::spawn(addr, &backlog, "[[faults.cut]]\nat_ms = 1000.0\nduration_ms = 2.0\n");
    wait(&mut c, "the new robot", |s| s["fri"]["live"] == true);
    assert_eq!(c.call("status", None).unwrap()["state"], "Faulted");
    c.call("recover", None).unwrap();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    c.call("start", Some(json!({"id": exp1}))).unwrap();
    trajectory_time_past(&mut c, &exp1, 1.0);
    c.call("disengage", None).unwrap();
    wait_state(&mut c, "Monitoring");
    krc.stop();

    // 4. A KRC that restarts by itself (its counters back to 0) while monitored.
    let sessions = c.call("status", None).unwrap()["counters"]["sessions"].as_u64().unwrap();
    krc = Krc::spawn(addr, &backlog, "[[faults.restart]]\nat_ms = 3000.0\noff_ms = 100\n");
    wait(&mut c, "the restart", |s| {
        s["counters"]["sessions"].as_u64().is_some_and(|n| n >= sessions + 2)
            && s["state"] == "Monitoring"
    });
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    c.call("disengage", None).unwrap();
    wait_state(&mut c, "Monitoring");

    done.store(true, Ordering::Relaxed);
    for t in crowd {
        t.join().unwrap();
    }
    assert!(answered.load(Ordering::Relaxed) > 100);
    let last_seen = c.call("status", None).unwrap();
    drop(c);
    krc.stop();
    let (last, recorded) = service.stop().unwrap();
    eprintln!("the day's last status: {last_seen}");

    // Nothing lost: every cycle answered is in the files, in order, without a gap.
    assert_eq!(last.records_dropped, 0);
    let files: Vec<PathBuf> = recorded.iter().flat_map(|r| r.files.clone()).collect();
    let dropped: u64 = recorded.iter().map(|r| r.counts.records_dropped).sum();
    assert_eq!(dropped, 0, "{:?}", recorded.iter().map(|r| r.counts).collect::<Vec<_>>());
    let cycles = recorded_cycles(&files);
    assert_eq!(cycles.len() as u64, last.counters.cycles, "records against cycles answered");
    assert!(cycles.iter().zip(1..).all(|(c, k)| *c == k), "a gap in the recorded cycles");
    // The counters agree: one missed count, the clock never ahead of the robot's.
    assert_eq!(last.timing.latency.count(), last.counters.cycles, "one count of cycles");
    assert!(last.counters.missed >= 2, "the cut was not counted: {:?}", last.counters);
    assert!(last.counters.sessions >= 4, "{:?}", last.counters);
    eprintln!(
        "{} cycles over {} FRI sessions, {} missed",
        cycles.len(),
        last.counters.sessions,
        last.counters.missed
    );
}

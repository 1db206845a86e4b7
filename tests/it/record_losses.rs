//! Losses on the way from the RT thread to the disk, with a recorder slowed down on purpose
//! (`record.write_delay_us`), the daemon serving its socket and recording as `lwrd demo` and
//! `lwrd run` do:
//! - in lockstep, the simulated KRC waits for the recorder (a [`Backpressure`] on the
//!   daemon's record backlog) and nothing is lost: every cycle is in the file, its sequence
//!   numbers 1, 2, … without a gap;
//! - on the real-time clock nothing waits: the records the queue cannot hold are dropped,
//!   counted, and the gaps in the file's sequence numbers are exactly the count, which
//!   `lwrd plot` reports.

use crate::common::repo_path;
use lwrd::daemon::{Daemon, Status};
use lwrd::ipc::{Recording, Service};
use lwrd::record::{RecordConfig, RecordSummary};
use lwrd::sim::peer::{Backpressure, Clock, Overrides, Peer, SimConfig, Summary};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// A fresh directory for one test's files.
fn out_dir(test: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record_losses").join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// What a run left.
struct Run {
    last: Status,
    recorded: Vec<RecordSummary>,
    peer: Summary,
}

/// The daemon in monitor mode (it records every cycle it answers) against the simulated
/// KRC on `clock` for `cycles` cycles, recording with `record` into `dir`; a lockstep peer
/// waits while more than `high_water` records are on their way (if given).
fn run(
    dir: &Path,
    clock: Clock,
    cycles: u64,
    record: RecordConfig,
    ring: usize,
    high_water: Option<u64>,
) -> Run {
    let config = crate::common::udp::file_config(|c| {
        c.daemon.rt.queues.records = ring;
        c.socket.path = Some(dir.join("lwrd.sock"));
    });
    let daemon = Daemon::spawn(&config.daemon).unwrap();
    let mut sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
    sim.apply(&Overrides {
        remote: Some(daemon.local_addr()),
        clock: Some(clock),
        cycles: Some(cycles),
        // Other tests share the two cores: let the lockstep wait for a starved daemon.
        timeout_ms: Some(5000),
        quiet: true,
        ..Overrides::default()
    });
    let mut peer = Peer::new(&sim).unwrap();
    let backlog = daemon.record_backlog();
    if let Some(high_water) = high_water {
        peer.set_backpressure(Backpressure { backlog: backlog.clone(), high_water });
    }
    let info = crate::common::shipped_info();
    let record = RecordConfig { directory: dir.join("rec"), status_seconds: 0.2, ..record };
    let recording = Recording::new(record, info, backlog).unwrap();
    let service = Service::start(daemon, &config.socket, None, Some(recording)).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let peer = std::thread::spawn(move || peer.run(&stop).unwrap()).join().unwrap();
    let (last, recorded) = service.stop().unwrap();
    Run { last, recorded, peer }
}

/// The sequence numbers of the file's `/joint_state` messages (one per cycle record).
fn joint_state_sequences(path: &Path) -> Vec<u32> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/joint_state")
        .map(|m| m.sequence)
        .collect()
}

#[test]
fn a_lockstep_run_waits_for_a_slow_recorder_and_loses_nothing() {
    let dir = out_dir("lockstep");
    // The recorder writes at most 1 000 records/s; lockstep runs at 4 000–10 000 cycles/s
    // here. Without waiting, the 1024-record queues would overflow within a second.
    let record = RecordConfig { write_delay_us: 1000, queue_records: 1024, ..Default::default() };
    let cycles = 3000;
    let r = run(&dir, Clock::Lockstep, cycles, record, 1024, Some(512));
    let counts = r.recorded[0].counts;
    assert_eq!(r.last.counters.cycles, cycles, "{:?}", r.last.counters);
    assert_eq!((r.last.records_dropped, counts.records_dropped), (0, 0), "{counts:?}");
    assert_eq!(counts.records_written, cycles);
    assert!(counts.queue_peak <= 512 + 8, "{counts:?}");
    // It did wait: the recorder was the slower one.
    assert!(r.peer.backpressure_waits > 0, "{}", r.peer);
    let seqs = joint_state_sequences(&r.recorded[0].files[0]);
    assert_eq!(seqs, (1..=cycles as u32).collect::<Vec<_>>());
}

#[test]
fn a_real_time_run_counts_what_a_slow_recorder_loses_and_the_gaps_show_it() {
    let dir = out_dir("realtime");
    // 200 records/s written against 1 000 cycles/s: the 256-record queue overflows.
    let record = RecordConfig { write_delay_us: 5000, queue_records: 256, ..Default::default() };
    let cycles = 2000;
    let r = run(&dir, Clock::Realtime, cycles, record, 4096, None);
    let counts = r.recorded[0].counts;
    let total = r.last.counters.cycles;
    let lost = r.last.records_dropped + counts.records_dropped;
    assert!(counts.records_dropped > 0, "{counts:?}");
    assert_eq!(counts.queue_peak, 256, "{counts:?}");
    assert_eq!(counts.records_written + lost, total, "{counts:?}, {} cycles", total);
    let file = &r.recorded[0].files[0];
    let seqs = joint_state_sequences(file);
    assert_eq!(seqs.len() as u64, counts.records_written);
    // Every record lost is a missing sequence number: inside, before the first, after the
    // last.
    let inside: u64 = seqs.windows(2).map(|w| u64::from(w[1] - w[0] - 1)).sum();
    let before = u64::from(seqs[0] - 1);
    let after = total - u64::from(*seqs.last().unwrap());
    assert_eq!(inside + before + after, lost, "{inside} + {before} + {after}");
    // `lwrd plot` says so.
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .arg("plot")
        .arg(file)
        .arg("--out")
        .arg(dir.join("plots"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let expected = format!(
        "{} cycle records, {inside} missing (gaps in the cycle sequence); the last /status \
         counts {lost} lost: {} dropped by the RT ring, {} by the recorder",
        seqs.len(),
        r.last.records_dropped,
        counts.records_dropped
    );
    assert!(stdout.contains(&expected), "{stdout}\nexpected: {expected}");
}

//! The RT ↔ non-RT channels with two threads: command order, full rings refusing (and
//! giving the value back), status reads seeing the latest snapshot, payloads in by pointer
//! and back out for dropping, and records under a slow consumer never blocking the
//! producer. Every wait is bounded (seconds, never tight).

use lwrd::rt::{ChannelError, HostEnd, PayloadPoll, QueueConfig, RtEnd, rt_channels};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cmd {
    Seq(u32),
    Stop,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Status {
    cycle: u64,
    /// Every field equal to `cycle`: a torn snapshot would show a mix.
    copies: [u64; 32],
}

/// A trajectory-like payload that counts its drops.
#[derive(Debug)]
struct Payload {
    id: u32,
    drops: Arc<AtomicUsize>,
    _samples: Vec<f64>,
}

impl Drop for Payload {
    fn drop(&mut self) {
        self.drops.fetch_add(1, Ordering::SeqCst);
    }
}

type Ends = (RtEnd<Cmd, Status, u64, Payload>, HostEnd<Cmd, Status, u64, Payload>);

fn ends(commands: usize, payloads: usize, records: usize) -> Ends {
    rt_channels(&QueueConfig { commands, payloads, records }, &Status::default()).unwrap()
}

const LIMIT: Duration = Duration::from_secs(20);

#[test]
fn commands_arrive_in_order_across_threads() {
    let (mut rt, mut host) = ends(8, 2, 16);
    const N: u32 = 20_000;
    let consumer = std::thread::spawn(move || {
        let start = Instant::now();
        let mut next = 0;
        loop {
            match rt.pop_command() {
                Some(Cmd::Seq(i)) => {
                    assert_eq!(i, next, "out of order");
                    next += 1;
                }
                Some(Cmd::Stop) => return next,
                None => {
                    assert!(start.elapsed() < LIMIT, "stalled at {next}");
                    std::thread::yield_now();
                }
            }
        }
    });
    let start = Instant::now();
    let mut refused = 0u64;
    for i in (0..N).map(Cmd::Seq).chain([Cmd::Stop]) {
        let mut cmd = i;
        loop {
            match host.push_command(cmd) {
                Ok(()) => break,
                Err(ChannelError::Full { value, capacity, .. }) => {
                    assert_eq!(capacity, 8);
                    assert_eq!(value, cmd, "the refused command is given back");
                    cmd = value;
                    refused += 1;
                    assert!(start.elapsed() < LIMIT);
                    std::thread::yield_now();
                }
                Err(e) => panic!("{e}"),
            }
        }
    }
    assert_eq!(consumer.join().unwrap(), N);
    eprintln!("{refused} pushes found the ring full and were retried");
}

#[test]
fn a_full_command_ring_refuses_and_a_gone_rt_end_is_reported() {
    let (rt, mut host) = ends(4, 1, 4);
    for i in 0..4 {
        host.push_command(Cmd::Seq(i)).unwrap();
    }
    let error = host.push_command(Cmd::Seq(4)).unwrap_err();
    assert_eq!(error.to_string(), "the commands ring is full (4 waiting)");
    assert_eq!(error.into_inner(), Cmd::Seq(4));
    assert!(!host.rt_gone());
    drop(rt);
    assert!(host.rt_gone());
    let error = host.push_command(Cmd::Stop).unwrap_err();
    assert!(matches!(error, ChannelError::Disconnected { value: Cmd::Stop, .. }), "{error:?}");
}

#[test]
fn status_reads_see_the_latest_whole_snapshot() {
    let (mut rt, mut host) = ends(4, 1, 4);
    assert_eq!(*host.status(), Status::default(), "the initial snapshot before any publish");
    const N: u64 = 50_000;
    let producer = std::thread::spawn(move || {
        for cycle in 1..=N {
            rt.publish_status(&Status { cycle, copies: [cycle; 32] });
        }
        rt // kept alive until the reader has seen the last one
    });
    let start = Instant::now();
    let mut last = 0;
    let mut reads = 0u64;
    while last < N {
        let s = *host.status();
        assert!(s.copies.iter().all(|&c| c == s.cycle), "torn snapshot {s:?}");
        assert!(s.cycle >= last, "went back from {last} to {}", s.cycle);
        last = s.cycle;
        reads += 1;
        assert!(start.elapsed() < LIMIT, "stuck at {last}");
    }
    let rt = producer.join().unwrap();
    assert!(!host.status_updated());
    assert_eq!(host.status().cycle, N, "after the last publish, the last snapshot");
    eprintln!("{reads} reads while {N} snapshots were published");
    drop(rt);
}

#[test]
fn payloads_go_in_by_pointer_and_come_back_to_be_dropped_on_the_host() {
    let drops = Arc::new(AtomicUsize::new(0));
    let make = |id| Box::new(Payload { id, drops: Arc::clone(&drops), _samples: vec![0.0; 1000] });
    let (mut rt, mut host) = ends(4, 2, 4);
    assert_eq!(rt.poll_payload(), PayloadPoll::Unchanged);
    assert!(rt.payload().is_none());

    host.send_payload(make(1)).unwrap();
    host.send_payload(make(2)).unwrap();
    let full = host.send_payload(make(3)).unwrap_err();
    assert!(matches!(full, ChannelError::Full { capacity: 2, .. }), "{full:?}");
    assert_eq!(full.into_inner().id, 3);
    assert_eq!(drops.load(Ordering::SeqCst), 1, "the refused payload dropped on the host");

    // On the RT thread: take 1, then 2 (returning 1), then release 2.
    let rt_thread = std::thread::spawn(move || {
        assert_eq!(rt.poll_payload(), PayloadPoll::Swapped);
        assert_eq!(rt.payload().map(|p| p.id), Some(1));
        assert_eq!(rt.poll_payload(), PayloadPoll::Swapped);
        assert_eq!(rt.payload_mut().map(|p| p.id), Some(2));
        assert_eq!(rt.poll_payload(), PayloadPoll::Unchanged);
        assert!(rt.release_payload());
        assert!(!rt.release_payload(), "nothing left to release");
        rt
    });
    let mut rt = rt_thread.join().unwrap();
    assert_eq!(drops.load(Ordering::SeqCst), 1, "nothing dropped on the RT thread");
    assert_eq!(host.take_returned().map(|p| p.id), Some(1));
    assert_eq!(drops.load(Ordering::SeqCst), 2);
    assert_eq!(host.drop_returned(), 1);
    assert_eq!(drops.load(Ordering::SeqCst), 3);

    // A host that does not collect: the return ring (capacity payloads + 1 = 3) fills,
    // and the RT end keeps the new payload waiting instead of dropping anything.
    let mut sent = 10;
    let mut swaps = 0;
    let start = Instant::now();
    loop {
        if host.send_payload(make(sent)).is_ok() {
            sent += 1;
        }
        match rt.poll_payload() {
            PayloadPoll::Swapped => swaps += 1,
            PayloadPoll::Deferred => break,
            PayloadPoll::Unchanged => {}
        }
        assert!(start.elapsed() < LIMIT);
    }
    // 1 active + 3 returned: the 4th swap would need a fourth return slot.
    assert_eq!(swaps, 4);
    let active = rt.payload().unwrap().id;
    assert!(!rt.release_payload(), "the return ring is full");
    assert_eq!(host.drop_returned(), 3);
    assert_eq!(rt.poll_payload(), PayloadPoll::Swapped, "the waiting payload now goes in");
    assert_eq!(host.take_returned().unwrap().id, active);
    let dropped_so_far = drops.load(Ordering::SeqCst);
    drop(rt);
    drop(host);
    assert!(drops.load(Ordering::SeqCst) > dropped_so_far, "the rest go with the ends");
}

#[test]
fn records_under_a_slow_consumer_are_dropped_and_counted_never_blocking() {
    let (mut rt, mut host) = ends(4, 1, 64);
    const N: u64 = 200_000;
    let consumer = std::thread::spawn(move || {
        let mut got = Vec::new();
        let start = Instant::now();
        loop {
            match host.pop_record() {
                Some(u64::MAX) => break,
                Some(r) => got.push(r),
                None => {
                    assert!(start.elapsed() < LIMIT);
                    std::thread::sleep(Duration::from_millis(1)); // a slow recorder
                }
            }
        }
        let dropped = host.records_dropped();
        (got, dropped)
    });
    let start = Instant::now();
    let mut queued = 0u64;
    for r in 0..N {
        if rt.push_record(r) {
            queued += 1;
        }
    }
    let producing = start.elapsed();
    // 200 000 pushes take well under a millisecond each even on a loaded VM; a blocking
    // producer would wait for the 1 ms sleeps of the consumer, 200 000 × 1 ms.
    assert!(producing < Duration::from_secs(10), "the producer took {producing:?}");
    assert_eq!(rt.records_dropped(), N - queued);
    let deadline = Instant::now();
    while !rt.push_record(u64::MAX) {
        assert!(deadline.elapsed() < LIMIT, "the consumer never made room");
        std::thread::yield_now();
    }
    let (got, dropped) = consumer.join().unwrap();
    assert_eq!(got.len() as u64, queued);
    assert_eq!(dropped, rt.records_dropped());
    assert!(dropped > 0, "a 64-slot ring under a slow consumer must drop");
    assert!(got.windows(2).all(|w| w[0] < w[1]), "records that arrive keep their order");
    eprintln!(
        "{N} records in {producing:?}: {queued} delivered, {} dropped (then {} tries of \
         the end marker)",
        N - queued,
        dropped - (N - queued)
    );
}

#[test]
fn drain_records_hands_over_everything_waiting() {
    let (mut rt, mut host) = ends(1, 1, 8);
    for r in 0..5 {
        assert!(rt.push_record(r));
    }
    let mut seen = Vec::new();
    assert_eq!(host.drain_records(|r| seen.push(r)), 5);
    assert_eq!(seen, [0, 1, 2, 3, 4]);
    assert_eq!(host.pop_record(), None);
    assert!(!rt.host_gone());
    drop(host);
    assert!(rt.host_gone());
    assert!(format!("{rt:?}").contains("records_dropped: 0"));
}

#[test]
fn capacities_are_validated_with_key_and_value() {
    let error = rt_channels::<Cmd, Status, u64, Payload>(
        &QueueConfig { records: 0, ..QueueConfig::default() },
        &Status::default(),
    )
    .unwrap_err();
    assert!(error.to_string().starts_with("rt.queues.records = 0: must be in 1..="), "{error}");
    assert_eq!(QueueConfig::default(), QueueConfig { commands: 64, payloads: 4, records: 4096 });
}

#[test]
fn the_record_ring_is_bounded_and_its_backlog_counts_what_waits() {
    let error = rt_channels::<Cmd, Status, u64, Payload>(
        &QueueConfig { records: (1 << 19) + 1, ..QueueConfig::default() },
        &Status::default(),
    )
    .unwrap_err();
    assert_eq!(error.to_string(), "rt.queues.records = 524289: must be in 1..=524288");
    let (mut rt, mut host) = ends(4, 1, 8);
    let backlog = host.backlog().clone();
    for k in 0..10 {
        rt.push_record(k);
    }
    // What waits in the ring, not what it dropped.
    assert_eq!((backlog.records(), rt.records_dropped()), (8, 2));
    assert_eq!(host.pop_record(), Some(0));
    assert_eq!(backlog.records(), 7);
    // A consumer that counts in the same backlog has the record by the time the ring lets go.
    let mut held = 0;
    host.drain_records(|_| {
        backlog.add(1);
        held += 1;
    });
    assert_eq!(backlog.records(), held);
    backlog.sub(held + 5);
    assert_eq!(backlog.records(), 0, "never below 0");
}

//! Nothing on the RT side allocates after warm-up: the timing statistics, every `RtEnd`
//! operation (commands, payload swaps and releases, status snapshots, records with a full
//! ring), the socket's `recv` (its `ppoll` wait) and `send_to` (including timeouts and
//! foreign packets dropped by the lock onto the peer), and displaying the RT errors.
//!
//! `assert_no_alloc`'s global allocator counts every (de)allocation made inside
//! `assert_no_alloc(…)` on the calling thread; setup (which allocates) happens outside it.
//! The second test runs a real loop on an RT thread started by `lwrd::rt::spawn`, answering
//! a peer over loopback (127.0.0.1).

use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};
use lwrd::rt::{
    CycleTimes, Errno, FriSocket, FriSocketConfig, PayloadPoll, QueueConfig, RecvError, RobotAddr,
    RtConfig, SendError, StatsError, TimingStats, rt_channels,
};
use std::hint::black_box;
use std::io::Write;
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy)]
enum Cmd {
    Hold,
    Gain(f64),
}

#[derive(Debug, Clone, Copy)]
struct Status {
    cycle: u64,
    timing: TimingStats,
}

#[derive(Debug, Clone, Copy)]
struct Record {
    cycle: u64,
    tau: [f64; 7],
}

/// Writes `value`'s Display into a stack buffer; returns the length.
fn display(value: &dyn std::fmt::Display, buf: &mut [u8; 512]) -> usize {
    let mut cursor = std::io::Cursor::new(&mut buf[..]);
    write!(cursor, "{value}").unwrap();
    cursor.position() as usize
}

#[test]
fn stats_channels_and_errors_allocate_nothing() {
    let nominal = Duration::from_millis(1);
    let initial = Status { cycle: 0, timing: TimingStats::new(nominal) };
    let (mut rt, mut host) = rt_channels::<Cmd, Status, Record, Vec<f64>>(
        &QueueConfig { commands: 16, payloads: 2, records: 64 },
        &initial,
    )
    .unwrap();
    for i in 0..8 {
        host.push_command(if i % 2 == 0 { Cmd::Hold } else { Cmd::Gain(i as f64) }).unwrap();
    }
    host.send_payload(Box::new(vec![1.0; 1000])).unwrap();
    host.send_payload(Box::new(vec![2.0; 1000])).unwrap();
    let mut status = initial;
    let other = TimingStats::new(nominal);
    let addr: SocketAddr = "127.0.0.1:49938".parse().unwrap();
    let errors: [&dyn std::fmt::Display; 8] = [
        &RecvError::Timeout,
        &RecvError::Foreign { from: addr },
        &RecvError::Truncated { len: 2000, capacity: 1024, from: addr },
        &RecvError::Io { errno: Errno(libc::ECONNREFUSED) },
        &SendError::WouldBlock { to: addr },
        &SendError::Io { to: addr, errno: Errno(libc::ENETUNREACH) },
        &StatsError::BinWidthMismatch { ours_ns: 1000, theirs_ns: 2000 },
        &Errno(12345),
    ];
    let mut text = [0u8; 512];

    reset_violation_count();
    let (swaps, released, queued, written) = assert_no_alloc(|| {
        let (mut swaps, mut released, mut queued, mut written) = (0, 0, 0, 0);
        let t0 = Instant::now();
        for cycle in 0..10_000u64 {
            let received = t0 + Duration::from_micros(cycle * 1000 + cycle % 7);
            let compute_start = Instant::now();
            while let Some(cmd) = rt.pop_command() {
                if let Cmd::Gain(gain) = cmd {
                    black_box(gain);
                }
            }
            match rt.poll_payload() {
                PayloadPoll::Swapped => swaps += 1,
                PayloadPoll::Unchanged | PayloadPoll::Deferred => {}
            }
            if let Some(p) = rt.payload_mut() {
                p[0] += 1.0;
            }
            if cycle == 5000 && rt.release_payload() {
                released += 1;
            }
            let compute_end = Instant::now();
            status.timing.record_cycle(CycleTimes {
                received,
                compute_start,
                compute_end,
                sent: received + Duration::from_micros(20 + cycle % 13),
            });
            status.cycle = cycle;
            rt.publish_status(&status);
            if rt.push_record(Record { cycle, tau: [cycle as f64; 7] }) {
                queued += 1;
            }
            black_box(status.timing.latency.percentile(99.0));
            black_box(status.timing.summary());
            let mut merged = status.timing;
            merged.merge(&other).unwrap();
            black_box(&merged);
            black_box(rt.records_dropped());
            for error in errors {
                written += display(error, &mut text);
            }
        }
        (swaps, released, queued, written)
    });
    assert_eq!(violation_count(), 0, "the RT side allocated or freed");

    assert_eq!(swaps, 2);
    assert_eq!(released, 1);
    assert_eq!(queued, 64, "the ring holds 64; the rest were dropped");
    assert_eq!(host.records_dropped(), 10_000 - 64);
    assert!(written > 0);
    let n = display(&Errno(libc::EPERM), &mut text);
    assert_eq!(&text[..n], b"EPERM: Operation not permitted (errno 1)");
    assert_eq!(host.status().cycle, 9999);
    assert_eq!(host.status().timing.latency.count(), 10_000);
    assert_eq!(host.drop_returned(), 2, "both payloads came back to be dropped here");
}

#[test]
fn the_rt_loop_on_loopback_allocates_nothing_after_warm_up() {
    const WARM_UP: u64 = 20;
    const PACKETS: u64 = 2000;
    let localhost = Ipv4Addr::LOCALHOST;
    let peer = UdpSocket::bind((localhost, 0)).unwrap();
    peer.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let stranger = UdpSocket::bind((localhost, 0)).unwrap();
    let mut socket = FriSocket::bind(&FriSocketConfig {
        bind: SocketAddr::from((localhost, 0)),
        robot: Some(RobotAddr::Ip(localhost.into())),
        receive_timeout_ms: 5,
        ..FriSocketConfig::default()
    })
    .unwrap();
    let daemon = socket.local_addr();
    let (mut rt, mut host) = rt_channels::<Cmd, Status, Record, Vec<f64>>(
        &QueueConfig::default(),
        &Status { cycle: 0, timing: TimingStats::new(Duration::from_millis(1)) },
    )
    .unwrap();

    let config = RtConfig { require_rt: false, ..RtConfig::default() };
    let thread = lwrd::rt::spawn("lwrd-rt-noalloc", &config, move || {
        let mut timing = TimingStats::new(Duration::from_millis(1));
        let mut buf = [0u8; 2048];
        let answer = [0u8; 376];
        let start = Instant::now();
        let (mut foreign, mut timeouts) = (0u64, 0u64);
        let mut one_cycle = |timing: &mut TimingStats, cycle: &mut u64| -> bool {
            match socket.recv(&mut buf) {
                Ok(r) if r.len == 1 => return false, // the peer is done
                Ok(r) => {
                    // The FRI session's peer: the first source (the stranger, from the
                    // same address, is then foreign).
                    if socket.peer().is_none() {
                        socket.lock(r.from);
                    }
                    let compute_start = Instant::now();
                    while let Some(cmd) = rt.pop_command() {
                        black_box(cmd);
                    }
                    black_box(&buf[..r.len]);
                    let compute_end = Instant::now();
                    let sent = socket.send_to(&answer, r.from);
                    black_box(sent.is_ok());
                    timing.record_cycle(CycleTimes {
                        received: r.at,
                        compute_start,
                        compute_end,
                        sent: Instant::now(),
                    });
                    *cycle += 1;
                    rt.publish_status(&Status { cycle: *cycle, timing: *timing });
                    rt.push_record(Record { cycle: *cycle, tau: [0.0; 7] });
                }
                Err(RecvError::Foreign { .. }) => foreign += 1,
                Err(RecvError::Timeout) => {
                    timeouts += 1;
                }
                Err(e) => {
                    let mut text = [0u8; 512];
                    black_box(display(&e, &mut text));
                }
            }
            start.elapsed() < Duration::from_secs(60)
        };
        let mut cycle = 0;
        while cycle < WARM_UP && one_cycle(&mut timing, &mut cycle) {}
        reset_violation_count();
        assert_no_alloc(|| while one_cycle(&mut timing, &mut cycle) {});
        (violation_count(), cycle, foreign, timeouts, timing)
    })
    .unwrap();
    eprintln!("{}", thread.report());

    // The robot: lockstep, resending when an answer does not come within 2 s.
    let mut answer = [0u8; 1024];
    let mut resent = 0;
    for i in 0..PACKETS {
        if i % 500 == 250 {
            stranger.send_to(&[9u8; 916], daemon).unwrap();
        }
        loop {
            peer.send_to(&[1u8; 916], daemon).unwrap();
            match peer.recv_from(&mut answer) {
                Ok((376, from)) if from == daemon => break,
                Ok(other) => panic!("unexpected answer {other:?}"),
                Err(_) => {
                    resent += 1;
                    assert!(resent < 10, "the loop stopped answering");
                }
            }
        }
        if i % 100 == 0 {
            host.push_command(Cmd::Hold).unwrap();
            host.drain_records(|r| {
                black_box((r.cycle, r.tau[0]));
            });
        }
    }
    peer.send_to(&[0u8], daemon).unwrap();
    let (violations, cycles, foreign, timeouts, timing) = thread.join().unwrap();
    eprintln!(
        "{cycles} cycles ({resent} resent), {foreign} foreign, {timeouts} timeouts; latency \
         {}; compute {}",
        timing.latency.summary(),
        timing.compute.summary()
    );
    assert_eq!(violations, 0, "the RT loop allocated or freed after warm-up");
    assert_eq!(cycles, PACKETS + resent);
    assert_eq!(foreign, 4);
    assert!(host.status().cycle >= PACKETS);
}

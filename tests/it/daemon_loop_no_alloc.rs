//! The whole real-time loop — socket receive, decode, session, law, encode, send, timing,
//! status snapshot, cycle record, fault evidence, and the datagrams of a second sender
//! dropped — allocates nothing over 10 000 steady cycles against the simulated KRC over
//! loopback UDP, tracking experiment #1's motion, then taught by hand (the stiffness ramped
//! out and back in), then through a fault: braking, the evidence, `friStop`, `Faulted`,
//! `recover` and monitor mode.
//!
//! The test binary's allocator ([`crate::common::alloc`]) counts the allocations of the
//! loop's thread only (a thread-local mark set before the loop starts), once a flag is
//! raised after warm-up; the simulated KRC and the test's own thread allocate as they like.

use crate::common::alloc::{ALLOCATIONS, COUNTING, mark_loop_thread};
use crate::common::repo_path;
use crate::common::udp::{LONG, SimKrc, daemon_config};
use lwrd::daemon::{CycleRecord, Fault, LoopCommand, Request, ScheduledPlan, State, Status};
use lwrd::rt::{FriSocket, HostEnd};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

type Host = HostEnd<LoopCommand, Status, CycleRecord, ScheduledPlan>;

fn wait(host: &mut Host, what: &str, done: impl Fn(&Status) -> bool) -> Status {
    let start = Instant::now();
    loop {
        host.drain_records(|_| {});
        let s = *host.status();
        if done(&s) {
            return s;
        }
        assert!(start.elapsed() < LONG && s.running, "{what}: {:?} {:?}", s.state, s.fault);
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn ten_thousand_cycles_of_the_loop_allocate_nothing() {
    // The counter sees an allocation on a marked thread, and none on others.
    COUNTING.store(true, Ordering::SeqCst);
    std::hint::black_box(vec![1u8; 64]);
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0, "unmarked threads are not counted");
    std::thread::spawn(|| {
        mark_loop_thread();
        std::hint::black_box(vec![1u8; 64]);
    })
    .join()
    .unwrap();
    assert!(ALLOCATIONS.swap(0, Ordering::SeqCst) >= 1, "the counter counts");
    COUNTING.store(false, Ordering::SeqCst);

    let mut config = daemon_config(|_| {});
    config.safety.task_error_bound = vec![0.1, 0.5, 0.5];
    let (model, session) = config.build().unwrap();
    let gains = session.controller().hierarchy().gains();
    let socket = FriSocket::bind(&config.fri).unwrap();
    let local = socket.local_addr();
    let (end, mut host) =
        lwrd::rt::rt_channels(&config.rt.queues, &Status::initial(Duration::from_millis(1)))
            .unwrap();
    let (faults, _fault_out) = lwrd::daemon::fault_channel();
    let rt = std::thread::spawn(move || {
        mark_loop_thread();
        lwrd::daemon::run(socket, session, end, faults, model)
    });
    let krc = SimKrc::spawn(local, "");
    wait(&mut host, "monitoring", |s| s.state == State::Monitoring);
    host.push_command(LoopCommand::Session(Request::Start)).unwrap();
    wait(&mut host, "running", |s| s.state == State::Running);
    // Experiment #1's plan, begun at the desired pose of the hold.
    let probe = lwrd::daemon::Daemon::spawn(&daemon_config(|_| {})).unwrap();
    let plan = probe.plan_file(&repo_path("config/trajectory-exp1.json")).unwrap().0;
    drop(probe);
    let held = *host.status();
    let plan = plan.begin(&held.desired).unwrap();
    host.send_payload(Box::new(ScheduledPlan { plan, after: None })).unwrap();
    let warm =
        wait(&mut host, "the motion under way", |s| s.trajectory_time.is_some_and(|t| t > 0.5));
    COUNTING.store(true, Ordering::SeqCst);
    // A second sender meanwhile: its datagrams take the foreign path (dropped, counted,
    // the silence looked at).
    let stranger = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    for i in 1..=100 {
        // One at a time: a burst could overflow the socket's receive buffer.
        stranger.send_to(&[0u8; 916], local).unwrap();
        wait(&mut host, "a foreign datagram dropped", |s| s.foreign >= i);
    }
    let done =
        wait(&mut host, "10 000 cycles", |s| s.counters.cycles >= warm.counters.cycles + 10_000);
    assert_eq!(done.foreign, 100, "the second sender's datagrams were dropped");
    // Taught by hand and back: the stiffness ramped out (the trajectory held and handed
    // back), the desired pose following the measured one, the stiffness ramped back in.
    host.push_command(LoopCommand::Hold).unwrap();
    host.push_command(LoopCommand::Teach { on: true, ramp: 0.2 }).unwrap();
    let taught = wait(&mut host, "taught", |s| s.teaching && s.stiffness_scale == 0.0);
    wait(&mut host, "1000 cycles taught", |s| s.counters.cycles >= taught.counters.cycles + 1000);
    host.push_command(LoopCommand::Teach { on: false, ramp: 0.2 }).unwrap();
    let done = wait(&mut host, "held again", |s| !s.teaching && s.stiffness_scale == 1.0);
    assert!(done.fault.is_none(), "{:?}", done.fault);
    assert_eq!(done.state, State::Running);
    // A fault and its handling: gains the loop trusts (the socket validates them) with an
    // infinite stiffness make the law's torque NaN; the loop brakes for brake_time in CMD,
    // keeps the evidence, asks for friStop, is Faulted once the KRC is in MON, and recovers.
    let mut bad = gains;
    bad.stiffness = [f64::INFINITY; 7];
    host.push_command(LoopCommand::SetGains { gains: bad, ramp: 0.01 }).unwrap();
    let braking = wait(&mut host, "braking", |s| s.state == State::Braking);
    let faulted = wait(&mut host, "faulted", |s| s.state == State::Faulted);
    host.push_command(LoopCommand::Session(Request::Recover)).unwrap();
    let recovered = wait(&mut host, "recovered", |s| s.state == State::Monitoring);
    let monitored = wait(&mut host, "500 cycles recovered", |s| {
        s.counters.cycles >= recovered.counters.cycles + 500
    });
    COUNTING.store(false, Ordering::SeqCst);
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0, "the loop allocated");
    assert!(matches!(braking.fault, Some(Fault::NonFiniteTorque { .. })), "{:?}", braking.fault);
    assert_eq!(faulted.fri_state, lwrd::fri_protocol::FriState::Monitor);
    assert!(recovered.fault.is_none() && monitored.state == State::Monitoring);
    while host.push_command(LoopCommand::Shutdown).is_err() {}
    rt.join().unwrap();
    krc.stop();
}

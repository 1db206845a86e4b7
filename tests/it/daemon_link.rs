//! The FRI session follows the robot's life, over loopback UDP against a KRC driven by hand
//! (in lockstep with the test): the clock and the missed count come from the robot's
//! counter only (nothing counted while `Waiting`, a cut counted once); a request belongs to
//! one FRI session (silence, a controller restart or a start the KRC never grants cancel
//! it, with the reason); the session belongs to one peer (a second sender is dropped and
//! counted in every state); the status and the cycle records show no level errors, energies or task coordinates while
//! the law does not run.

use crate::common::hand::{HandKrc, emulator, engage, krc_socket, settled};
use crate::common::udp::{LONG, daemon};
use lwrd::daemon::{
    Cancel, CycleRecord, Daemon, DaemonConfig, Fault, LastRequest, Outcome, Request, State, Status,
};
use lwrd::fri_protocol::{FriState, MsrDatagram};
use std::time::Duration;

/// The period the emulator reports (`desiredMsrSampleTime`, an f32) [s].
fn period() -> f64 {
    f64::from(0.001f32)
}

/// A daemon that accepts only `k`'s socket, with `edit`; and the hand KRC on it.
fn setup(sets: &[&str], edit: impl FnOnce(&mut DaemonConfig)) -> (Daemon, HandKrc) {
    let socket = krc_socket();
    let from = socket.local_addr().unwrap();
    let d = daemon(|c| {
        c.fri.robot = Some(from.to_string().parse().unwrap());
        edit(c);
    });
    let k = HandKrc::with(d.local_addr(), socket, emulator(sets));
    (d, k)
}

/// The emulator never grants `friStart` (it waits for a million cycles of good quality).
const NEVER_STARTS: &str = "krc.handshake.start_cycles=1000000";

#[test]
fn nothing_is_counted_while_waiting_and_the_clock_starts_with_the_robot() {
    // A 5 ms receive timeout: the loop goes round about 200 times a second without a robot.
    let (mut d, mut k) = setup(&[], |c| c.fri.receive_timeout_ms = 5);
    let waited = d.wait_for("100 empty turns", LONG, |_| {}, |s| s.iterations >= 100).unwrap();
    assert_eq!(waited.state, State::Waiting);
    assert!(!waited.fri_live);
    assert_eq!(waited.counters.missed, 0, "missed counted with no robot");
    assert_eq!(waited.time, 0.0, "the clock ran before the robot was there");
    // The first measurement is at robot time 0; then one period per sequence number.
    k.cycle(&[], 0);
    let first = settled(&mut d, &k);
    assert_eq!(first.state, State::Monitoring);
    assert_eq!(first.time, 0.0);
    let s = k.run(&mut d, 500);
    assert!((s.time - 500.0 * period()).abs() < 1e-9, "time {} after 500 periods", s.time);
    assert_eq!(s.counters.missed, 0);
}

#[test]
fn a_cut_is_counted_once_from_the_robots_counter_and_the_clock_follows_it() {
    let (mut d, mut k) = setup(&[], |c| {
        c.fri.receive_timeout_ms = 5;
        c.session.silence_timeout = 30.0;
    });
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    let before = k.run(&mut d, 200);
    // 100 measurements lost on the way while the daemon's receive times out a few times.
    for _ in 0..100 {
        let _ = k.krc.measurement();
        k.krc.finish_cycle().unwrap();
    }
    let from = before.iterations;
    d.wait_for("receive timeouts", LONG, |_| {}, |s| s.iterations >= from + 5).unwrap();
    let after = k.run(&mut d, 10);
    assert_eq!(after.counters.missed - before.counters.missed, 100, "each lost one once");
    assert_eq!(after.counters.longest_miss_run, 100);
    let periods = f64::from(after.seq.wrapping_sub(before.seq));
    assert_eq!(periods, 110.0);
    assert!(
        (after.time - before.time - periods * period()).abs() < 1e-9,
        "the clock moved {} s over {periods} robot periods",
        after.time - before.time
    );
    assert_eq!(after.state, State::Monitoring);
}

#[test]
fn a_start_the_krc_never_grants_gives_up_after_start_timeout() {
    let (mut d, mut k) = setup(&[NEVER_STARTS], |c| c.session.start_timeout = 0.5);
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    d.request(Request::Start).unwrap();
    k.until(&mut d, "starting", |s| s.state == State::Starting);
    let s = k.run(&mut d, 600);
    assert_eq!(s.state, State::Monitoring, "{:?}", s.last_request);
    let Some(LastRequest {
        request: Request::Start,
        outcome: Outcome::Cancelled(Cancel::StartTimeout { seconds, state, code, .. }),
    }) = s.last_request
    else {
        panic!("{:?}", s.last_request)
    };
    assert_eq!((seconds, state, code), (0.5, FriState::Monitor, 0));
    assert_eq!(k.krc.state(), FriState::Monitor);
    assert!(s.fault.is_none());
    let answer = k.answers_seen.last().unwrap();
    assert_eq!(answer.krl.int_data[15], fri_protocol::krl::REQUEST_STOP, "the start withdrawn");
}

/// Cycles `n` times; panics if the session ever engages.
fn never_engages(d: &mut Daemon, k: &mut HandKrc, n: usize) -> lwrd::daemon::Status {
    for _ in 0..n {
        k.cycle(&[], 0);
        let s = settled(d, k);
        assert!(
            !matches!(s.state, State::Engaging | State::Running),
            "engaged without a new request: {:?}",
            s.last_request
        );
    }
    settled(d, k)
}

#[test]
fn a_controller_restart_cancels_the_engage_it_was_waiting_for() {
    let (mut d, mut k) = setup(&[NEVER_STARTS], |_| {});
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    k.run(&mut d, 100);
    d.request(Request::Start).unwrap();
    k.until(&mut d, "starting", |s| s.state == State::Starting);
    let before = k.run(&mut d, 100);
    assert_eq!(before.state, State::Starting);
    // A fresh controller (counter from 0 again) that would grant friStart at once.
    k.krc = emulator(&[]);
    let s = never_engages(&mut d, &mut k, 500);
    assert_eq!(s.state, State::Monitoring);
    assert!(
        matches!(
            s.last_request,
            Some(LastRequest {
                request: Request::Start,
                outcome: Outcome::Cancelled(Cancel::ControllerRestart { seq: 0, .. })
            })
        ),
        "{:?}",
        s.last_request
    );
    assert_eq!(s.counters.resynced, before.counters.resynced + 1);
    assert_eq!(s.counters.sessions, 2);
    assert_eq!(k.krc.state(), FriState::Monitor, "the fresh KRC was never asked to start");
    assert!(s.fault.is_none());
}

#[test]
fn silence_ends_the_session_and_cancels_the_engage_it_was_waiting_for() {
    let socket = krc_socket();
    let mut d = daemon(|c| c.session.silence_timeout = 0.2);
    let mut k = HandKrc::with(d.local_addr(), socket, emulator(&[NEVER_STARTS]));
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    d.request(Request::Start).unwrap();
    k.until(&mut d, "starting", |s| s.state == State::Starting);
    // The KRC goes silent.
    let s = d
        .wait_for("Waiting", Duration::from_secs(20), |_| {}, |s| s.state == State::Waiting)
        .unwrap();
    assert!(!s.fri_live, "the last FRI report is not shown as live");
    assert_eq!((s.fri_state, s.seq), (FriState::Off, 0));
    assert!(
        matches!(
            s.last_request,
            Some(LastRequest {
                request: Request::Start,
                outcome: Outcome::Cancelled(Cancel::Silence { silent_ms })
            }) if silent_ms >= 200.0
        ),
        "{:?}",
        s.last_request
    );
    // A fresh KRC, from another port (the silent one's lock is gone), that would grant
    // friStart at once: monitored, never engaged.
    let mut fresh = HandKrc::with(d.local_addr(), krc_socket(), emulator(&[]));
    let s = never_engages(&mut d, &mut fresh, 500);
    assert_eq!(s.state, State::Monitoring);
    assert_eq!(fresh.krc.state(), FriState::Monitor);
    assert_eq!(s.counters.sessions, 2);
    assert!(s.fault.is_none());
}

#[test]
fn silence_while_engaged_is_a_lost_link_and_faulted_at_once() {
    let (mut d, mut k) = setup(&[], |c| c.session.silence_timeout = 0.2);
    engage(&mut d, &mut k);
    let s = d
        .wait_for("Faulted", Duration::from_secs(20), |_| {}, |s| s.state == State::Faulted)
        .unwrap();
    assert!(matches!(s.fault, Some(Fault::LinkLost { allowed: 3, .. })), "{:?}", s.fault);
    let s = d.wait_for("not live", LONG, |_| {}, |s| !s.fri_live).unwrap();
    assert_eq!(s.state, State::Faulted, "the fault is kept through the silence");
    // The robot comes back (still in CMD: this KRC was not running meanwhile): braked,
    // friStop, Faulted; recover engages again.
    k.until(&mut d, "braking", |s| s.state == State::Braking);
    k.until(&mut d, "faulted", |s| s.state == State::Faulted);
    assert_eq!(k.krc.state(), FriState::Monitor);
    d.request(Request::Recover).unwrap();
    k.until(&mut d, "recovered", |s| s.state == State::Monitoring && s.fault.is_none());
    d.request(Request::Start).unwrap();
    k.until(&mut d, "running", |s| s.state == State::Running);
}

/// The last cycle record of `n` more cycles (the ones before them drained first).
fn last_record(d: &mut Daemon, k: &mut HandKrc, n: usize) -> (Status, CycleRecord) {
    d.drain_records(|_| {});
    let s = k.run(d, n);
    let mut last = None;
    d.drain_records(|r| last = Some(r));
    (s, last.expect("records of the cycles run"))
}

#[test]
fn level_errors_are_shown_and_recorded_only_while_the_law_runs() {
    let (mut d, mut k) = setup(&[], |_| {});
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    let (s, r) = last_record(&mut d, &mut k, 10);
    assert!(s.levels == 3 && s.level_error[..3].iter().all(|e| e.is_nan()), "{:?}", s.level_error);
    assert!(r.error.iter().chain(&r.energy).chain(&r.x).all(|v| v.is_nan()), "{r:?}");
    engage(&mut d, &mut k);
    let (s, r) = last_record(&mut d, &mut k, 10);
    assert!(s.level_error[..3].iter().all(|e| e.is_finite()), "{:?}", s.level_error);
    assert!(r.error.iter().chain(&r.x).all(|v| v.is_finite()), "{r:?}");
    assert!(r.energy[..3].iter().all(|v| v.is_finite()), "{r:?}");
    d.request(Request::Stop).unwrap();
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    let (s, r) = last_record(&mut d, &mut k, 10);
    assert!(s.level_error[..3].iter().all(|e| e.is_nan()), "stale: {:?}", s.level_error);
    assert!(s.level_energy[..3].iter().all(|e| e.is_nan()), "stale: {:?}", s.level_energy);
    assert_eq!(r.state, State::Monitoring);
    assert!(r.error.iter().chain(&r.energy).chain(&r.x).all(|v| v.is_nan()), "stale: {r:?}");
}

/// Where a cycle's time went: the phases are cut from one chain of clock readings, so
/// decode, prepare, law, shape and encode add up to the compute time, and with the send they
/// stay within the latency; the law's phase is NaN exactly when it did not run.
fn assert_phases(r: &CycleRecord, law: bool) {
    let p = &r.phases;
    assert_eq!(p.law_us.is_nan(), !law, "{p:?}");
    let law_us = if law { p.law_us } else { 0.0 };
    let sum = p.decode_us + p.prepare_us + law_us + p.shape_us + p.encode_us;
    assert!((sum - r.compute_us).abs() <= 0.01 + 1e-4 * r.compute_us, "{sum} vs {r:?}");
    assert!(r.compute_us + p.send_us <= r.latency_us + 0.01, "{r:?}");
    for v in [p.decode_us, p.prepare_us, law_us, p.shape_us, p.encode_us, p.send_us] {
        assert!(v.is_finite() && v >= 0.0, "{p:?}");
    }
    assert!(p.bookkeeping_us > 0.0, "the previous cycle's bookkeeping: {p:?}");
    if !law {
        assert_eq!(p.shape_us, 0.0, "{p:?}");
    }
}

#[test]
fn every_record_says_where_its_time_went() {
    let (mut d, mut k) = setup(&[], |_| {});
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    d.drain_records(|_| {});
    k.run(&mut d, 20);
    let mut monitoring = 0;
    d.drain_records(|r| {
        assert_phases(&r, false);
        monitoring += 1;
    });
    engage(&mut d, &mut k);
    d.drain_records(|_| {});
    k.run(&mut d, 20);
    let mut running = 0;
    d.drain_records(|r| {
        assert_eq!(r.state, State::Running);
        assert_phases(&r, true);
        assert!(r.phases.law_us > 0.0, "{r:?}");
        running += 1;
    });
    assert!(monitoring >= 20 && running >= 20, "{monitoring} and {running} records");
}

/// A spoofer: valid measurements from another socket, the real robot's last one with joint
/// 1 offset by 0.3 rad and the counter moved by `shift`.
fn spoof(k: &HandKrc, shift: u16) {
    let mut m = MsrDatagram::decode(&k.last.unwrap()).unwrap();
    m.data.msr_jnt_pos[0] += 0.3;
    m.header.send_seq_count = m.header.send_seq_count.wrapping_add(shift);
    k.stranger.send_to(&m.to_bytes(), k.daemon).unwrap();
}

/// `n` cycles with spoofed datagrams in between; asserts the session did not see them.
fn spoofed_cycles(d: &mut Daemon, k: &mut HandKrc, n: usize) {
    let before = settled(d, k);
    let shifts = [1u16, 2, 500, 65_000, 40_000];
    for i in 0..n {
        spoof(k, shifts[i % shifts.len()]);
        k.cycle(&[], 0);
    }
    let after = settled(d, k);
    let (b, a) = (before.counters, after.counters);
    assert_eq!(a.cycles - b.cycles, n as u64, "only the robot's measurements answered");
    assert_eq!(
        (a.resynced, a.missed, a.ignored, a.rejected),
        (b.resynced, b.missed, b.ignored, b.rejected)
    );
    assert_eq!(a.sessions, b.sessions);
    assert_eq!(after.foreign - before.foreign, n as u64, "each spoofed datagram counted");
    assert_eq!(after.fault, before.fault, "{:?}", after.fault);
    // Positions and torques are the robot's: q[0] as last measured, no torque step.
    let last = MsrDatagram::decode(&k.last.unwrap()).unwrap();
    assert_eq!(after.q[0], f64::from(last.data.msr_jnt_pos[0]));
    let answers = &k.answers_seen[k.answers_seen.len() - n..];
    for w in answers.windows(2) {
        for j in 0..7 {
            let step = (w[1].command.add_jnt_trq[j] - w[0].command.add_jnt_trq[j]).abs();
            assert!(step < 0.5, "joint {j}: a torque step of {step} N·m");
        }
    }
    let mut buf = [0u8; 2048];
    assert!(k.stranger.recv(&mut buf).is_err(), "the spoofer was answered");
}

#[test]
fn a_second_sender_never_takes_part_in_the_session_in_any_state() {
    // fri.robot unset: the session locks onto the first source of a valid exchange.
    let socket = krc_socket();
    let mut d = daemon(|c| c.fri.robot = None);
    // friStart granted after 300 cycles of good quality: Starting lasts that long.
    let mut k =
        HandKrc::with(d.local_addr(), socket, emulator(&["krc.handshake.start_cycles=300"]));
    k.stranger.set_nonblocking(true).unwrap();
    k.until(&mut d, "monitoring", |s| s.state == State::Monitoring);
    spoofed_cycles(&mut d, &mut k, 100);
    assert_eq!(settled(&mut d, &k).state, State::Monitoring);
    d.request(Request::Start).unwrap();
    k.until(&mut d, "starting", |s| s.state == State::Starting);
    spoofed_cycles(&mut d, &mut k, 100);
    assert_eq!(settled(&mut d, &k).state, State::Starting);
    k.until(&mut d, "running", |s| s.state == State::Running);
    spoofed_cycles(&mut d, &mut k, 300);
    let s = settled(&mut d, &k);
    assert_eq!(s.state, State::Running, "{:?}", s.fault);
    assert_eq!(k.krc.counters().checks, [0; 10], "{:?}", k.krc.counters());
    // A fault (a NaN from the robot), then spoofing while braking and faulted.
    let mut bad = k.krc.measurement().unwrap();
    bad.data.msr_jnt_pos[2] = f32::NAN;
    k.socket.send_to(&bad.to_bytes(), k.daemon).unwrap();
    let answer = k.answer().unwrap();
    k.krc.receive(&answer.to_bytes(), 0.0);
    k.krc.finish_cycle().unwrap();
    k.last = Some(bad.to_bytes());
    settled(&mut d, &k);
    k.cycle(&[], 0);
    assert_eq!(settled(&mut d, &k).state, State::Braking);
    spoofed_cycles(&mut d, &mut k, 100);
    assert_eq!(settled(&mut d, &k).state, State::Braking);
    k.until(&mut d, "faulted", |s| s.state == State::Faulted);
    spoofed_cycles(&mut d, &mut k, 100);
    let s = settled(&mut d, &k);
    assert_eq!(s.state, State::Faulted);
    assert!(matches!(s.fault, Some(Fault::NonFiniteInput { .. })), "{:?}", s.fault);
}

#[test]
fn a_second_sender_does_not_wake_a_waiting_session_with_fri_robot_set() {
    let (mut d, k) = setup(&[], |c| c.fri.receive_timeout_ms = 5);
    let mut m = emulator(&[]).measurement().unwrap();
    m.data.msr_jnt_pos[0] += 0.3;
    for i in 0..50u16 {
        m.header.send_seq_count = i;
        k.stranger.send_to(&m.to_bytes(), k.daemon).unwrap();
    }
    let s = d.wait_for("50 foreign datagrams", LONG, |_| {}, |s| s.foreign >= 50).unwrap();
    assert_eq!(s.foreign, 50);
    assert_eq!(s.state, State::Waiting);
    assert_eq!(s.counters, lwrd::daemon::Counters::default());
    k.stranger.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 2048];
    assert!(k.stranger.recv(&mut buf).is_err(), "the spoofer was answered");
}

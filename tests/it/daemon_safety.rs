//! Every safety path of the daemon, against the simulated KRC over loopback UDP in
//! lockstep, triggered by its fault injection (network cuts, a controller restart, external
//! loads) or by the configuration (limits tightened until the motion violates them): the
//! fault, `Braking` with joint damping only for the configured time, `friStop`, `Faulted`
//! refusing motion, the evidence the fault carries, and `recover` engaging again (or, for
//! the position guard at a pose that violates it, the guard tripping again).

use crate::common::udp::{LONG, SimKrc, daemon, engage, run_for, start_exp1};
use lwrd::daemon::{CycleRecord, Daemon, DaemonConfig, FAULT_EVIDENCE, Fault, Request, State};
use lwrd::fri_protocol::FriState;

/// Runs the motion under `edit`ed limits and returns the records and the final status,
/// after `cycles` cycles of it (or the first fault's `Faulted`).
fn track_under(
    edit: impl FnOnce(&mut DaemonConfig),
    sim: &str,
    sets: &[&str],
    cycles: u64,
) -> (Vec<CycleRecord>, lwrd::daemon::Status, Daemon, SimKrc) {
    let mut d = daemon(edit);
    let krc = SimKrc::spawn_with(d.local_addr(), sim, sets);
    let mut records = Vec::new();
    let engaged = engage(&mut d, &mut records);
    start_exp1(&mut d);
    let until = engaged.counters.cycles + cycles;
    let end = d
        .wait_for(
            "the motion or a fault",
            LONG,
            |r| records.push(r),
            |s| s.counters.cycles >= until || s.state == State::Faulted,
        )
        .unwrap();
    (records, end, d, krc)
}

/// The states in the order they were entered.
fn states(records: &[CycleRecord]) -> Vec<State> {
    let mut out: Vec<State> = Vec::new();
    for r in records {
        if out.last() != Some(&r.state) {
            out.push(r.state);
        }
    }
    out
}

/// How the KRC takes a fault.
#[derive(Clone, Copy)]
enum Brake {
    /// It stays in CMD: the daemon brakes for the whole brake time [s], then friStop.
    Full(f64),
    /// It may leave CMD by itself (its own checks fire): braking ends early or is skipped.
    UpTo(f64),
}

/// Asserts the fault path after a fault: Braking with joint damping only for the brake
/// time, then Faulted with the KRC back in monitor mode; the fault report carries the
/// cycles that led to it; Faulted refuses a start.
fn assert_fault_path(d: &mut Daemon, records: &mut Vec<CycleRecord>, brake: Brake) -> Fault {
    let faulted =
        d.wait_for("faulted", LONG, |r| records.push(r), |s| s.state == State::Faulted).unwrap();
    let fault = faulted.fault.expect("a fault is reported");
    let seen = states(records);
    let braking: Vec<&CycleRecord> = records.iter().filter(|r| r.state == State::Braking).collect();
    let duration = braking.last().map_or(0.0, |last| last.time - braking[0].time);
    match brake {
        Brake::Full(brake_time) => {
            let at = seen.iter().position(|s| *s == State::Braking).expect("braked");
            assert_eq!(seen.get(at + 1), Some(&State::Faulted), "{seen:?}");
            assert!(
                duration >= brake_time - 2e-3 && duration <= brake_time + 0.1,
                "braked for {duration} s (brake_time {brake_time})"
            );
        }
        Brake::UpTo(brake_time) => {
            assert!(duration <= brake_time + 0.1, "braked for {duration} s");
            assert_eq!(seen.last(), Some(&State::Faulted), "{seen:?}");
        }
    }
    // Braking: joint damping only (τ = −D q̇, the KRC adds gravity), once the torque-rate
    // limit has let the torque get there (10 N·m per cycle: a few cycles at most).
    for r in braking.iter().skip(5).filter(|r| r.fri_state == FriState::Command) {
        for k in 0..7 {
            let damping = -5.0 * r.dq[k];
            assert!(
                (f64::from(r.tau_sent[k]) - damping).abs() < 0.05 + 0.01 * damping.abs(),
                "joint {k} braking torque {} vs −D q̇ = {damping}",
                r.tau_sent[k]
            );
        }
    }
    assert_eq!(faulted.fri_state, FriState::Monitor, "friStop brought the KRC to MON");
    // The evidence: the last cycles up to the fault, in order, the last one faulted.
    let report = d.fault_report().expect("a fault report");
    assert_eq!(report.fault, fault);
    assert!(!report.records.is_empty() && report.records.len() <= FAULT_EVIDENCE);
    assert_eq!(report.records.last().unwrap().fault, Some(fault));
    assert!(report.records.iter().rev().skip(1).all(|r| r.fault.is_none()));
    assert!(report.records.windows(2).all(|w| w[1].time > w[0].time));
    // Faulted refuses motion.
    d.request(Request::Start).unwrap();
    let still = run_for(d, 300, records);
    assert_eq!(still.state, State::Faulted, "a start request left Faulted");
    fault
}

/// After a fault: `recover` goes back to `Monitoring` with the fault cleared, and an engage
/// reaches `Running` again and holds for 500 cycles.
fn recover_and_hold(d: &mut Daemon, records: &mut Vec<CycleRecord>) {
    d.request(Request::Recover).unwrap();
    let recovered = d
        .wait_for("recovered", LONG, |r| records.push(r), |s| s.state == State::Monitoring)
        .unwrap();
    assert!(recovered.fault.is_none(), "{:?}", recovered.fault);
    let engaged = engage(d, records);
    assert!(engaged.fault.is_none(), "{:?}", engaged.fault);
    let held = run_for(d, 500, records);
    assert_eq!(held.state, State::Running, "{:?}", held.fault);
}

/// A 5 N·m kick on joint 4 for 0.2 s of the peer's clock, during the motion.
const KICK: &str = "[[load]]\njoint = 4\ntorque = 5.0\nstart = 1.5\nend = 1.7\n";

#[test]
fn torque_limit_saturates_and_counts() {
    let fraction = 0.02;
    let (records, end, d, krc) = track_under(
        |c| {
            c.safety.torque_limit_fraction = fraction;
            c.safety.task_error_bound.clear();
        },
        KICK,
        &[],
        3000,
    );
    assert!(end.fault.is_none(), "{:?}", end.fault);
    assert!(end.counters.torque_saturated > 100, "saturated {}", end.counters.torque_saturated);
    let effort = [176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0];
    let mut at_limit = 0;
    for r in &records {
        for k in 0..7 {
            let limit = fraction * effort[k];
            assert!(f64::from(r.tau_sent[k].abs()) <= limit * (1.0 + 1e-6), "{r:?}");
            at_limit += usize::from(f64::from(r.tau_sent[k].abs()) >= limit * (1.0 - 1e-6));
        }
    }
    assert!(at_limit > 100, "torques at the limit: {at_limit}");
    drop(d);
    krc.stop();
}

#[test]
fn torque_rate_is_limited_and_counted() {
    // The kick makes the torque step by up to 0.22 N·m per cycle without the limit, on the
    // rigid robot: the elastic one needs faster torques than 0.1 N·m per cycle to track
    // through the kick, and its KRC's speed check stops it (the limiter is the daemon's,
    // the robot does not matter here).
    let rate = 100.0; // N·m/s: 0.1 N·m per cycle
    let (records, end, d, krc) = track_under(
        |c| {
            c.safety.torque_rate_limit = rate;
            c.safety.task_error_bound.clear();
        },
        KICK,
        &["plant.joints=\"rigid\"", "model.armature=0.01"],
        3000,
    );
    assert!(end.fault.is_none(), "{:?}", end.fault);
    assert!(end.counters.rate_limited > 10, "rate limited {}", end.counters.rate_limited);
    let mut steps = 0;
    for w in records.windows(2) {
        if w[1].seq == w[0].seq.wrapping_add(1) {
            steps += 1;
            for k in 0..7 {
                let step = f64::from(w[1].tau_sent[k] - w[0].tau_sent[k]).abs();
                assert!(step <= rate * 1e-3 + 1e-5, "joint {k} stepped {step} N·m in one cycle");
            }
        }
    }
    assert!(steps > 2000);
    drop(d);
    krc.stop();
}

#[test]
fn position_guard_faults_brakes_and_stops() {
    // q0[3] = 1.45 rad, 0.64 rad from its limit 2.094: a 0.7 rad margin is violated as
    // soon as the session checks, at the first engaged cycle.
    let mut d = daemon(|c| c.safety.position_margin = 0.7);
    let krc = SimKrc::spawn(d.local_addr(), "");
    let mut records = Vec::new();
    d.wait_for("monitoring", LONG, |r| records.push(r), |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Start).unwrap();
    let fault = assert_fault_path(&mut d, &mut records, Brake::Full(0.5));
    assert!(matches!(fault, Fault::PositionLimit { joint: 3, .. }), "{fault:?}");
    // Recovered at the same pose, the next engage trips the guard again.
    d.request(Request::Recover).unwrap();
    d.wait_for("recovered", LONG, |r| records.push(r), |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Start).unwrap();
    let again =
        d.wait_for("faulted again", LONG, |r| records.push(r), |s| s.fault.is_some()).unwrap();
    assert!(matches!(again.fault, Some(Fault::PositionLimit { joint: 3, .. })), "{again:?}");
    drop(d);
    krc.stop();
}

#[test]
fn velocity_guard_faults() {
    let (mut records, _, mut d, krc) = track_under(
        |c| {
            c.safety.velocity_limit_fraction = 0.02; // ≈ 0.04 rad/s
            c.safety.brake_time = 0.2;
        },
        "",
        &[],
        5000,
    );
    let fault = assert_fault_path(&mut d, &mut records, Brake::Full(0.2));
    let Fault::VelocityLimit { dq, limit, .. } = fault else { panic!("{fault:?}") };
    assert!(dq.abs() > limit && limit < 0.05, "{fault:?}");
    // Holding still is within the limit: recover and engage again.
    recover_and_hold(&mut d, &mut records);
    drop(d);
    krc.stop();
}

#[test]
fn task_error_bound_faults_under_a_push() {
    // 30 N down on the flange at t = 1.5 s (the peer's clock) against 1500 N/m: ≈ 2 cm,
    // far past a 5 mm bound on level 1.
    let push = "[[load]]\nframe = \"tcp\"\nforce = [0.0, 0.0, -30.0]\nstart = 1.5\nend = 3.0\n";
    let mut d = daemon(|c| c.safety.task_error_bound = vec![0.005, 0.5, 0.5]);
    let krc = SimKrc::spawn(d.local_addr(), push);
    let mut records = Vec::new();
    engage(&mut d, &mut records);
    // Damping alone does not hold the push: the KRC's own checks may end the braking.
    let fault = assert_fault_path(&mut d, &mut records, Brake::UpTo(0.5));
    let Fault::TaskError { level, error, bound } = fault else { panic!("{fault:?}") };
    assert_eq!(level, 1);
    assert!(error > bound && bound == 0.005, "{fault:?}");
    // The push over (3 s on the robot's clock), recover and engage again.
    d.wait_for("the push's end", LONG, |r| records.push(r), |s| s.time > 3.5).unwrap();
    recover_and_hold(&mut d, &mut records);
    drop(d);
    krc.stop();
}

#[test]
fn a_short_cut_is_bridged_and_a_long_one_faults() {
    // 2 lost measurements (≤ max_missed = 3) pass; 40 lost in a row fault.
    let cuts = "[[faults.cut]]\nat_ms = 1500.0\nduration_ms = 2.0\n\
                [[faults.cut]]\nat_ms = 2500.0\nduration_ms = 40.0\n";
    let mut d = daemon(|_| {});
    let krc = SimKrc::spawn(d.local_addr(), cuts);
    let mut records = Vec::new();
    engage(&mut d, &mut records);
    let mut missed_before_fault = 0;
    d.wait_for(
        "the first cut",
        LONG,
        |r| records.push(r),
        |s| {
            if s.fault.is_none() {
                missed_before_fault = s.counters.missed;
            }
            s.fault.is_some()
        },
    )
    .unwrap();
    assert!(missed_before_fault >= 2, "the short cut was counted: {missed_before_fault}");
    // The KRC, unanswered through the cut, has left CMD itself: nothing left to brake.
    let fault = assert_fault_path(&mut d, &mut records, Brake::UpTo(0.5));
    assert!(matches!(fault, Fault::MissedPackets { allowed: 3, missed } if missed >= 30));
    recover_and_hold(&mut d, &mut records);
    drop(d);
    krc.stop();
}

#[test]
fn a_controller_restart_faults_and_recover_engages_again() {
    let restart = "[[faults.restart]]\nat_ms = 2000.0\noff_ms = 100\n";
    let mut d = daemon(|_| {});
    let krc = SimKrc::spawn(d.local_addr(), restart);
    let mut records = Vec::new();
    engage(&mut d, &mut records);
    let faulted =
        d.wait_for("faulted", LONG, |r| records.push(r), |s| s.state == State::Faulted).unwrap();
    assert!(
        matches!(faulted.fault, Some(Fault::ControllerRestart { seq: 0, .. })),
        "{:?}",
        faulted.fault
    );
    assert_eq!(faulted.counters.resynced, 1);
    assert_eq!(faulted.counters.sessions, 2, "the restart began a new FRI session");
    // Back in monitor mode after the restart; recover, then engage again.
    d.wait_for("MON again", LONG, |r| records.push(r), |s| s.fri_state == FriState::Monitor)
        .unwrap();
    d.request(Request::Recover).unwrap();
    let recovered = d
        .wait_for("recovered", LONG, |r| records.push(r), |s| s.state == State::Monitoring)
        .unwrap();
    assert!(recovered.fault.is_none());
    let engaged = engage(&mut d, &mut records);
    assert!(engaged.fault.is_none());
    let held = run_for(&mut d, 1000, &mut records);
    assert_eq!(held.state, State::Running, "{:?}", held.fault);
    drop(d);
    krc.stop();
}

#[test]
fn the_robots_counter_wrapping_while_tracking_is_neither_a_restart_nor_a_miss() {
    // The simulated KRC's counter starts at 64 000: it wraps 65 535 → 0 about 1.5 s into
    // the session, while the daemon tracks experiment #1's motion.
    let (mut records, end, d, krc) = track_under(|_| {}, "", &["krc.first_seq=64000"], 4000);
    assert!(end.fault.is_none(), "{:?}", end.fault);
    assert_eq!(end.state, State::Running);
    assert!(records.iter().any(|r| r.seq == 0), "the counter wrapped while tracked");
    let c = end.counters;
    assert_eq!((c.resynced, c.sessions, c.missed), (0, 1, 0), "{c:?}");
    records.retain(|r| r.seq < 100 || r.seq > 65_400);
    assert!(records.windows(2).all(|w| w[1].time > w[0].time), "the clock ran on across it");
    drop(d);
    krc.stop();
}

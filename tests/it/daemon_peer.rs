//! The daemon against the simulated KRC over loopback UDP, in lockstep (deterministic, as
//! fast as the two answer each other): the handshake through to Running, a hold that does
//! not drift, experiment #1 tracked, the stop back to monitor mode, and the shutdown.

use crate::common::udp::{SimKrc, daemon, start_exp1};
use lwrd::daemon::{Request, State};
use std::time::Duration;

#[test]
fn handshake_hold_track_and_stop_over_udp() {
    let mut d = daemon(|_| {});
    let krc = SimKrc::spawn(d.local_addr(), "");
    let long = Duration::from_secs(30);
    let mut records = Vec::new();
    d.wait_for("monitoring", long, |r| records.push(r), |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Start).unwrap();
    let engaged =
        d.wait_for("running", long, |r| records.push(r), |s| s.state == State::Running).unwrap();
    let q_start = engaged.q;
    // Hold for 2 s of robot time: no drift.
    let t0 = engaged.time;
    let mut t_robot = 0.0;
    let held = d
        .wait_for(
            "a 2 s hold",
            long,
            |r| {
                t_robot = r.time;
                records.push(r)
            },
            |s| s.counters.cycles > engaged.counters.cycles + 2000,
        )
        .unwrap();
    let drift = held.q.iter().zip(&q_start).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-3, "the hold drifted by {drift} rad");
    assert!(held.fault.is_none(), "{:?}", held.fault);
    let _ = (t0, t_robot);
    // Experiment #1's motion (the first 5 s of it).
    start_exp1(&mut d);
    let mut max_error = [0.0f64; 3];
    let tracked = d
        .wait_for(
            "5 s of tracking",
            long,
            |r| records.push(r),
            |s| {
                for i in 0..3 {
                    max_error[i] = max_error[i].max(s.level_error[i]);
                }
                s.trajectory_time.is_some_and(|t| t > 5.0)
            },
        )
        .unwrap();
    assert!(tracked.fault.is_none(), "{:?}", tracked.fault);
    assert!(
        max_error[0] < 2e-3 && max_error[1] < 1e-2 && max_error[2] < 1e-2,
        "tracking errors {max_error:?}"
    );
    // Stop: back to monitor mode; then shut down.
    d.request(Request::Stop).unwrap();
    d.wait_for("monitoring again", long, |r| records.push(r), |s| s.state == State::Monitoring)
        .unwrap();
    let (_, last) = d.shutdown().unwrap();
    let summary = krc.stop();
    assert!(last.counters.cycles > 7000, "cycles {}", last.counters.cycles);
    assert_eq!(last.decode_errors, 0);
    assert!(summary.cycles >= last.counters.cycles);
    assert!(!records.is_empty());
    eprintln!(
        "cycles {}, max errors {:?}, latency p50 {:?} p99 {:?}",
        last.counters.cycles,
        max_error,
        last.timing.latency.percentile(50.0),
        last.timing.latency.percentile(99.0)
    );
}

/// The daemon with `[krl] program = "stanford"` against the simulated KRC playing the
/// Stanford FRI-Library's `FRIControl.src` at `period_ms`: engage, a 30 ms network cut
/// that makes the KRC fall back (the program's status stays 20), recover, engage again
/// (friStop first, then friStart), disengage, and `fri_close`: the program closes FRI and
/// ends.
fn stanford_program_at(period_ms: u32) {
    use fri_protocol::{FriState, KrlProgram};
    use lwrd::sim::krc::{EventKind, StateCause};
    // The gains checked at the period the KRL program opens FRI with.
    let mut d = daemon(|c| {
        c.krl.program = KrlProgram::Stanford;
        c.controller.period = f64::from(period_ms) * 1e-3;
        if period_ms == 2 {
            c.controller.hierarchy = crate::common::repo_path("config/hierarchy-lwr-2ms.toml");
        }
    });
    let cut = "[[faults.cut]]\nat_ms = 3000.0\nduration_ms = 30.0\n";
    let period = format!("peer.period_ms={period_ms}");
    let sets = ["krc.handshake.program=\"stanford\"", period.as_str()];
    let krc = SimKrc::spawn_with(d.local_addr(), cut, &sets);
    let long = Duration::from_secs(60);
    let mut records = Vec::new();
    let mut record = |r| records.push(r);
    d.wait_for("monitoring", long, &mut record, |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Start).unwrap();
    let engaged = d.wait_for("running", long, &mut record, |s| s.state == State::Running).unwrap();
    assert!((engaged.period - f64::from(period_ms) * 1e-3).abs() < 1e-9, "{}", engaged.period);
    assert!((engaged.period - engaged.checked_period).abs() < 1e-7, "checked at the KRC's");
    let faulted =
        d.wait_for("the cut's fault", long, &mut record, |s| s.state == State::Faulted).unwrap();
    assert!(
        matches!(faulted.fault, Some(lwrd::daemon::Fault::MissedPackets { .. })),
        "{faulted:?}"
    );
    d.request(Request::Recover).unwrap();
    d.wait_for("recovered", long, &mut record, |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Start).unwrap();
    let again = d.wait_for("running again", long, &mut record, |s| s.state == State::Running);
    let again = again.unwrap();
    assert!(again.fault.is_none());
    d.request(Request::Stop).unwrap();
    d.wait_for("disengaged", long, &mut record, |s| s.state == State::Monitoring).unwrap();
    d.request(Request::Close).unwrap();
    let closed = d.wait_for("closed", long, &mut record, |s| s.state == State::Waiting).unwrap();
    assert!(closed.fault.is_none());
    drop(d);
    let summary = krc.stop();
    let states: Vec<_> = summary
        .events
        .iter()
        .filter_map(|e| match e.kind {
            EventKind::State { to, cause, .. } => Some((to, cause)),
            _ => None,
        })
        .collect();
    use FriState::{Command, Monitor, Off};
    let expected = [
        (Monitor, StateCause::Open),
        (Command, StateCause::Start),
        (Monitor, StateCause::Fallback(lwrd::sim::krc::Check::CommandMissing)),
        (Command, StateCause::Start),
        (Monitor, StateCause::Stop),
        (Off, StateCause::Close),
    ];
    assert_eq!(states, expected, "at {period_ms} ms");
    assert_eq!(summary.state, Off, "the program ended with friClose");
}

#[test]
fn the_stanford_program_at_1_ms_engages_survives_a_fall_back_and_closes() {
    stanford_program_at(1);
}

#[test]
fn the_stanford_program_at_2_ms_engages_survives_a_fall_back_and_closes() {
    stanford_program_at(2);
}

/// Engages over the socket, retrying while the gains are being checked at the KRC's period;
/// the answer that ended the tries.
fn engage_when_checked(
    c: &mut lwrd::ipc::Client,
) -> Result<serde_json::Value, lwrd::ipc::ClientError> {
    use lwrd::ipc::protocol::ErrorCode;
    for _ in 0..500 {
        match c.call("engage", None) {
            Err(lwrd::ipc::ClientError::Rpc(e)) if e.code == ErrorCode::Busy => {
                assert!(e.message.contains("being checked"), "{}", e.message);
                std::thread::sleep(Duration::from_millis(10));
            }
            other => return other,
        }
    }
    panic!("the check at the KRC's period never came back");
}

#[test]
fn a_krc_at_2_ms_is_engaged_once_the_gains_pass_there_and_refused_where_they_do_not() {
    use crate::common::rig::{Rig, code, wait_state};
    use lwrd::ipc::protocol::ErrorCode;
    // Checked at 1 ms (controller.period); the KRC opens FRI at 2 ms. The 2 ms hierarchy's
    // gains pass there: checked on the planner, approved, engaged.
    let sets = ["peer.period_ms=2"];
    let hierarchy = crate::common::repo_path("config/hierarchy-lwr-2ms.toml");
    let rig = Rig::with_krc("period-2ms", |c| c.daemon.controller.hierarchy = hierarchy, &sets);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    engage_when_checked(&mut c).unwrap();
    let running = wait_state(&mut c, "Running");
    assert_eq!(running["period"]["checked"], running["period"]["fri"], "{}", running["period"]);
    assert!((running["period"]["fri"].as_f64().unwrap() - 0.002).abs() < 1e-7);
    drop(rig);
    // The shipped gains do not hold at 2 ms (the joint level's damping): the engage is
    // refused naming both periods and the level, and the status says why.
    let rig = Rig::with_krc("period-2ms-refused", |_| {}, &sets);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let (code_, _, message) = code(engage_when_checked(&mut c).unwrap_err());
    assert_eq!(code_, ErrorCode::InvalidGains, "{message}");
    assert!(
        message.contains("at 2.000 ms") && message.contains("checked at 1.000 ms"),
        "{message}"
    );
    assert!(message.contains("level 3") && message.contains("T = 0.002 s"), "{message}");
    let status = c.call("status", None).unwrap();
    assert_eq!(status["state"], "Monitoring", "nothing moved");
    let refused = &status["period"]["refused"];
    assert!(refused["message"].as_str().unwrap().contains("level 3"), "{refused}");
}

//! Singularities of the LWR hierarchy (TCP translation, TCP orientation, joint 1): the
//! stretched elbow (`q4 = 0`) takes a direction from level 2, the aligned wrist (`q6 = 0`,
//! axes 5 and 7 in line) leaves joint 1 nothing to move in the null space of levels 1–2, so
//! level 3 loses its task. The controller reports the level and its pivot ratio; the daemon
//! faults on it (Braking with joint damping, then Faulted), or with the damped fallback runs
//! on with bounded torques — holding the pose and on a joint-space trajectory through it.

use crate::common::udp::{LONG, SimKrc, daemon, run_for};
use crate::common::{Q0, lwr_hierarchy};
use lwrd::control::{Controller, Law, Singularity};
use lwrd::daemon::{CycleRecord, Daemon, DaemonConfig, Fault, State};
use lwrd::fri_protocol::FriState;
use lwrd::trajectory::Upload;
use nalgebra::SVector;

/// `Q0` with joint `k` (0-based) at `value`.
fn pose(k: usize, value: f64) -> [f64; 7] {
    let mut q = Q0;
    q[k] = value;
    q
}

/// The controller's verdict at `q`, holding: the singular level and ratio, every level's
/// ratio.
fn judge(q: [f64; 7], singularity: Singularity) -> (Option<(usize, f64)>, [f64; 7], [f64; 7]) {
    let (hierarchy, model, _) = lwr_hierarchy();
    let mut c = Controller::new(model, hierarchy, Law::default());
    c.set_singularity(singularity);
    let q = SVector::from(q);
    let hold = c.hold(&q);
    let out = *c.step(&q, &SVector::zeros(), &hold, None);
    assert_eq!(out.well_conditioned, c.singular_level().is_none());
    (c.singular_level(), out.pivot_ratio, out.tau.into())
}

#[test]
fn the_stretched_elbow_and_the_aligned_wrist_are_reported_with_their_level() {
    let floor = Singularity::default();
    // The start pose is well conditioned, every level far above the floor.
    let (singular, ratio, _) = judge(Q0, floor);
    assert_eq!(singular, None, "{ratio:?}");
    assert!(ratio[..3].iter().all(|r| *r > 0.05), "{ratio:?}");
    // q4 = 0: level 2, at round-off.
    let (singular, ratio, _) = judge(pose(3, 0.0), floor);
    let (level, pivot) = singular.expect("q4 = 0 is singular");
    assert_eq!(level, 2, "{ratio:?}");
    assert!(pivot < 1e-6, "{ratio:?}");
    assert!(ratio[0] > 0.05, "level 1 keeps its task: {ratio:?}");
    // q6 = 0: level 3.
    let (singular, ratio, _) = judge(pose(5, 0.0), floor);
    let (level, pivot) = singular.expect("q6 = 0 is singular");
    assert_eq!(level, 3, "{ratio:?}");
    assert!(pivot < 1e-6, "{ratio:?}");
    // Near them the ratio falls smoothly, and the floor is crossed only close by.
    let near = judge(pose(3, 0.2), floor);
    assert_eq!(near.0, None, "{:?}", near.1);
    // The damped fallback: finite torques there, the level still reported.
    for q in [pose(3, 0.0), pose(5, 0.0)] {
        let damped = Singularity { damped: true, ..floor };
        let (singular, _, tau) = judge(q, damped);
        assert!(singular.is_some());
        assert!(tau.iter().all(|t| t.is_finite() && t.abs() < 200.0), "{tau:?}");
    }
}

/// A daemon against a simulated KRC whose robot starts at `q0`, engaged (or faulted while
/// engaging).
fn engaged_at(
    q0: [f64; 7],
    edit: impl FnOnce(&mut DaemonConfig),
) -> (Daemon, SimKrc, Vec<CycleRecord>) {
    let mut d = daemon(edit);
    let set = format!("plant.q0={q0:?}");
    let krc = SimKrc::spawn_with(d.local_addr(), "", &[&set]);
    let mut records = Vec::new();
    d.wait_for("monitoring", LONG, |r| records.push(r), |s| s.state == State::Monitoring).unwrap();
    d.request(lwrd::daemon::Request::Start).unwrap();
    d.wait_for(
        "running or a fault",
        LONG,
        |r| records.push(r),
        |s| s.state == State::Running || s.state == State::Faulted,
    )
    .unwrap();
    (d, krc, records)
}

/// The fault path of a singularity: `Singular` naming `level`, braking with joint damping
/// from the first singular cycle (no torque of the untrusted law is sent), then Faulted.
fn assert_singular_fault(d: &mut Daemon, records: &mut Vec<CycleRecord>, level: usize) -> Fault {
    let faulted =
        d.wait_for("faulted", LONG, |r| records.push(r), |s| s.state == State::Faulted).unwrap();
    let fault = faulted.fault.expect("a fault");
    match fault {
        Fault::Singular { level: l, pivot, min_pivot } => {
            assert_eq!(l, level, "{fault}");
            assert!(pivot < min_pivot && min_pivot == Singularity::DEFAULT_MIN_PIVOT, "{fault}");
        }
        other => panic!("not a singularity fault: {other}"),
    }
    let text = fault.to_string();
    assert!(text.contains(&format!("level {level}")) && text.contains("pivot ratio"), "{text}");
    let first = records.iter().position(|r| r.fault.is_some()).expect("the faulted cycle");
    for r in records[first..].iter().filter(|r| r.fri_state == FriState::Command) {
        for k in 0..7 {
            let damping = -5.0 * r.dq[k];
            let sent = f64::from(r.tau_sent[k]);
            // The rate limit (10 N·m per cycle) may still be bringing the torque there.
            assert!(
                (sent - damping).abs() < 0.05 + 0.01 * damping.abs()
                    || r.time - records[first].time < 0.01,
                "joint {k} at {} s: sent {sent} vs −D q̇ = {damping}",
                r.time
            );
        }
    }
    fault
}

#[test]
fn holding_the_stretched_elbow_faults_on_level_2() {
    let (mut d, krc, mut records) = engaged_at(pose(3, 0.0), |_| {});
    assert_singular_fault(&mut d, &mut records, 2);
    d.shutdown().unwrap();
    krc.stop();
}

#[test]
fn holding_the_aligned_wrist_faults_on_level_3() {
    let (mut d, krc, mut records) = engaged_at(pose(5, 0.0), |_| {});
    assert_singular_fault(&mut d, &mut records, 3);
    d.shutdown().unwrap();
    krc.stop();
}

/// The largest |τ_sent| over `records` in CMD, and whether any was not finite.
fn peak_torque(records: &[CycleRecord]) -> f64 {
    records
        .iter()
        .filter(|r| r.fri_state == FriState::Command)
        .flat_map(|r| r.tau_sent.iter().map(|t| f64::from(*t).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn the_damped_fallback_holds_both_singular_poses_with_bounded_torques() {
    for (k, level) in [(3, 2), (5, 3)] {
        let q0 = pose(k, 0.0);
        let (mut d, krc, mut records) =
            engaged_at(q0, |c| c.controller.singularity = "damped".into());
        let end = run_for(&mut d, 1000, &mut records);
        assert_eq!(end.state, State::Running, "q{} = 0: {:?}", k + 1, end.fault);
        assert_eq!(end.counters.torque_saturated, 0, "level {level}");
        let peak = peak_torque(&records);
        assert!(peak < 5.0, "q{} = 0: peak torque {peak} N·m (τ − g)", k + 1);
        let last = records.last().unwrap();
        for j in 0..7 {
            assert!((last.q[j] - q0[j]).abs() < 0.01, "joint {j} drifted: {:?}", last.q);
        }
        d.shutdown().unwrap();
        krc.stop();
    }
}

/// Joint 4 from +0.35 rad through the stretched elbow to −0.35 rad and back, the other
/// joints at `Q0`, as the joint-space CSV form.
fn through_the_elbow() -> String {
    let mut csv = String::from("t,q1,q2,q3,q4,q5,q6,q7\n");
    for (t, q4) in [(0.0, 0.35), (3.0, -0.35), (6.0, 0.35)] {
        let q = pose(3, q4);
        let row: Vec<String> = q.iter().map(f64::to_string).collect();
        csv.push_str(&format!("{t},{}\n", row.join(",")));
    }
    csv
}

/// Engaged at q4 = 0.35 and following [`through_the_elbow`] until `cycles` more cycles or
/// Faulted.
fn through(
    edit: impl FnOnce(&mut DaemonConfig),
    cycles: u64,
) -> (Daemon, SimKrc, Vec<CycleRecord>) {
    let (mut d, krc, mut records) = engaged_at(pose(3, 0.35), edit);
    assert_eq!(d.status().state, State::Running, "{:?}", d.status().fault);
    let upload = Upload::from_csv(&through_the_elbow(), 7, d.trajectory_limits()).unwrap();
    let (plan, _) = d.plan(&upload).unwrap();
    d.start(&plan, None).unwrap();
    let from = d.status().counters.cycles;
    d.wait_for(
        "the motion or a fault",
        LONG,
        |r| records.push(r),
        |s| s.counters.cycles >= from + cycles || s.state == State::Faulted,
    )
    .unwrap();
    (d, krc, records)
}

#[test]
fn a_trajectory_through_the_stretched_elbow_faults_there() {
    let (mut d, krc, mut records) = through(|_| {}, 7000);
    let fault = assert_singular_fault(&mut d, &mut records, 2);
    let at = records.iter().find(|r| r.fault.is_some()).unwrap();
    assert!(at.q[3].abs() < 0.1, "faulted at q4 = {} ({fault})", at.q[3]);
    // Up to there the motion was ordinary.
    let before: Vec<CycleRecord> =
        records.iter().take_while(|r| r.fault.is_none()).cloned().collect();
    assert!(peak_torque(&before) < 5.0, "{}", peak_torque(&before));
    // ... and the guard fired before the self-motion the stretched elbow leaves free
    // (joints 3 and 5 against each other) grew: on the flexible robot a floor of 1e-3 let it
    // reach 0.08–0.38 rad/s, once 2.2 (docs/control-law.md); the trajectory's own is ~0.06.
    let self_motion = before.iter().map(|r| r.dq[2].abs().max(r.dq[4].abs())).fold(0.0, f64::max);
    assert!(self_motion < 0.15, "|q̇3|, |q̇5| up to {self_motion} rad/s before the fault");
    d.shutdown().unwrap();
    krc.stop();
}

#[test]
fn the_damped_fallback_follows_the_trajectory_through_the_elbow() {
    let (mut d, krc, records) = through(|c| c.controller.singularity = "damped".into(), 6500);
    let end = d.status();
    assert_eq!(end.state, State::Running, "{:?}", end.fault);
    assert_eq!(end.counters.torque_saturated, 0);
    let crossed = records.iter().any(|r| r.q[3].abs() < 0.01);
    assert!(crossed, "the robot went through q4 = 0");
    let peak = peak_torque(&records);
    // 10.0 N·m measured on the simulated KRC's elastic joints (under 5 on the rigid plant):
    // the springs and the torque loop between the law and the links.
    assert!(peak < 15.0, "peak torque {peak} N·m (τ − g)");
    // The translation level kept tracking through it (the fallback costs level 2 accuracy).
    let worst = records
        .iter()
        .filter(|r| r.state == State::Running)
        .map(|r| (r.error[0].powi(2) + r.error[1].powi(2) + r.error[2].powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "level 1 error up to {worst} m");
    d.shutdown().unwrap();
    krc.stop();
}

/// `lwrd control eval` at the stretched elbow: the level, its ratio and `well_conditioned`
/// say it (issue 13: it said `true`); `--min-pivot` moves the floor, `--damped` bounds `Λ`.
#[test]
fn control_eval_reports_the_singular_level_and_takes_the_floor() {
    let eval = |extra: &[&str]| {
        let q = "--q=-0.7,-0.554,0.22,0.0,-0.24,-1.1,0.4";
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
            .args(["control", "eval", "--hierarchy", "config/hierarchy-lwr.toml", q])
            .args(extra)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let v = eval(&[]);
    assert_eq!(v["well_conditioned"], false);
    assert_eq!(v["min_pivot"], 1e-2);
    assert_eq!(v["levels"][1]["singular"], true);
    assert!(v["levels"][1]["pivot_ratio"].as_f64().unwrap() < 1e-6, "{}", v["levels"][1]);
    assert_eq!(v["levels"][0]["singular"], false);
    let off = eval(&["--min-pivot", "0"]);
    assert_eq!(off["well_conditioned"], true, "a floor of 0 is no guard");
    let damped = eval(&["--damped"]);
    assert_eq!(damped["damped"], true);
    let largest = |v: &serde_json::Value| {
        v["levels"][1]["lambda"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| {
                r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap_or(f64::INFINITY).abs())
            })
            .fold(0.0, f64::max)
    };
    assert!(largest(&damped) < 1e-3 * largest(&v), "{} vs {}", largest(&damped), largest(&v));
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(["control", "eval", "--hierarchy", "config/hierarchy-lwr.toml", "--q=0,0,0,0,0,0,0"])
        .args(["--min-pivot", "0.5"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("min_pivot = 0.5") && err.contains("[0, 0.1]"), "{err}");
}

//! The daemon against the simulated KRC's elastic robot over loopback UDP, in lockstep:
//! Table III tracks the whole of experiment #1 on the nominal robot (`config/sim.toml`),
//! and a robot from the unstable side of the robustness map (`lwrd paper robustness`: no
//! torque feedback, the motors' full inertia on the links) makes the daemon fault and
//! brake, and never runs away.

use crate::common::udp::{LONG, SimKrc, daemon, engage, start_exp1};
use lwrd::daemon::State;
use lwrd::sim::peer::{Joints, SimConfig};

#[test]
fn the_shipped_simulated_robot_is_the_elastic_one() {
    let sim = SimConfig::load(&crate::common::repo_path("config/sim.toml")).unwrap();
    assert_eq!(sim.plant.joints, Joints::Elastic);
    let krc = sim.build_krc().unwrap();
    assert!(krc.plant().elastic().is_some());
    assert!(krc.plant().model().armature().iter().all(|a| *a == 0.0));
}

#[test]
fn table_iii_tracks_experiment_1_on_the_nominal_elastic_robot() {
    let mut d = daemon(|_| {});
    let krc = SimKrc::spawn(d.local_addr(), "");
    let mut records = Vec::new();
    engage(&mut d, &mut records);
    start_exp1(&mut d);
    let mut max_error = [0.0f64; 3];
    let end = d
        .wait_for(
            "experiment #1 to its end",
            LONG,
            |r| records.push(r),
            |s| {
                for i in 0..3 {
                    max_error[i] = max_error[i].max(s.level_error[i]);
                }
                s.fault.is_some() || s.trajectory_time.is_some_and(|t| t >= 11.9)
            },
        )
        .unwrap();
    eprintln!("experiment #1 on the elastic robot over UDP: max errors {max_error:?}");
    assert!(end.fault.is_none(), "{:?}", end.fault);
    assert_eq!(end.state, State::Running);
    // 2.5e-4 m, 2.8e-4 rad, 8.2e-4 rad measured (lwrd demo --lockstep).
    assert!(
        max_error[0] < 1e-3 && max_error[1] < 1e-3 && max_error[2] < 3e-3,
        "tracking errors {max_error:?}"
    );
    d.shutdown().unwrap();
    let summary = krc.stop();
    assert_eq!(summary.krc.checks.iter().sum::<u64>(), 0, "{:?}", summary.krc.checks);
}

#[test]
fn a_robot_from_the_unstable_side_faults_safely_and_never_runs_away() {
    let mut d = daemon(|_| {});
    let krc = SimKrc::spawn_with(d.local_addr(), "", &["krc.torque_loop.torque_gain=0.0"]);
    let mut records = Vec::new();
    let engaged = engage(&mut d, &mut records);
    start_exp1(&mut d);
    let end = d
        .wait_for(
            "a fault or the end of the motion",
            LONG,
            |r| records.push(r),
            |s| s.fault.is_some() || s.trajectory_time.is_some_and(|t| t >= 11.9),
        )
        .unwrap();
    assert!(end.fault.is_some(), "the unstable robot ran the whole motion: {:?}", end.state);
    // After the fault: the brake and the KRC's hold; the arm stays near where it was.
    let settled = d
        .wait_for(
            "monitoring or faulted",
            LONG,
            |r| records.push(r),
            |s| s.counters.cycles > end.counters.cycles + 2000,
        )
        .unwrap();
    let moved = settled.q.iter().zip(&engaged.q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("unstable robot: fault {:?}, moved {moved:.3} rad from the start", end.fault);
    assert!(moved < 0.5, "the arm ran away by {moved} rad");
    assert!(records.iter().all(|r| r.tau_sent.iter().all(|t| t.is_finite())));
    d.shutdown().unwrap();
    krc.stop();
}

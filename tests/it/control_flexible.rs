//! The flexible gain check ([`lwrd::control::FlexibleCheck`]): the law on the elastic joints
//! behind the KRC's torque loop, linearised at rest, over `[robot.elastic]`'s corners — at
//! start-up, on `set_gains` through the socket, and against `sim::flexible_margin` on a
//! plant built from the same parameters.

use crate::common::rig::{Rig, code, wait_state};
use crate::common::shipped;
use crate::common::udp::daemon_config;
use lwrd::control::{ElasticRange, FlexibleCheck, FlexibleLoop, Span};
use lwrd::ipc::protocol::ErrorCode;
use lwrd::model::LWR_Q0;
use lwrd::sim::{Plant, flexible_margin};
use nalgebra::SVector;
use serde_json::json;
use std::time::Instant;

/// The check's verdict and margin are those of `sim::flexible_margin` on a plant with the
/// corner's joints (the controller's links without armature) and its torque loop, at the
/// corner's servo ticks; the drive damping of `ζ_J = 0.02` at q0 is near (and below)
/// `config/sim.toml`'s.
#[test]
fn the_check_agrees_with_the_simulators_linearisation() {
    let config = shipped().daemon;
    let (model, hierarchy, law) = config.controller_parts().unwrap();
    let sampled = config.sampled_data().unwrap();
    let nominal = config.robot.elastic.range().unwrap();
    let q = SVector::from(LWR_Q0);
    let mut robot = model.clone();
    robot.set_armature([0.0; 7]).unwrap();
    let controller = lwrd::control::Controller::new(model.clone(), hierarchy.clone(), law);
    let corner = nominal.corners()[0];
    let (joints, _) = corner.joints(&robot, &nominal.motor_inertia, &q).unwrap();
    let sim_damping = [1.85, 1.92, 1.53, 0.73, 0.38, 0.29, 0.04];
    // The per-joint two-mass mode gives 0.58 to 0.97 of the whole arm's modal damping
    // that config/sim.toml's values came from (less damping: the conservative side).
    for (j, d) in sim_damping.iter().enumerate() {
        let r = joints.damping[j] / d;
        assert!((0.55..=1.0).contains(&r), "joint {j}: {r} of {d}: {joints:?}");
    }
    for (torque_gain, stable) in [(2.0, true), (0.5, false), (10.0, true)] {
        let range = ElasticRange {
            torque_gain: Span::new(torque_gain, torque_gain, torque_gain),
            ..nominal
        };
        let check =
            FlexibleCheck::at_poses(&model, &hierarchy, law, &sampled, &range, &[q]).unwrap();
        let worst = check.worst.as_ref().unwrap();
        let corner = range.corners()[0];
        let (joints, torque_loop) = corner.joints(&robot, &range.motor_inertia, &q).unwrap();
        let mut plant = Plant::new(robot.clone(), q, SVector::zeros()).unwrap();
        plant.set_elastic(joints).unwrap();
        let sampling = FlexibleLoop { period: 1e-3, ticks: 3, delay: 0, velocity_cutoff_hz: None };
        assert_eq!(corner.sampling(&sampled), sampling);
        let sim = flexible_margin(&plant, &torque_loop, &controller, &sampling, &q).unwrap();
        assert_eq!(check.passed(), stable, "k_T {torque_gain}: {}", check.summary());
        assert_eq!(sim.gain_margin >= range.gain_margin, stable, "k_T {torque_gain}: {sim:?}");
        if stable {
            assert!((worst.margin - sim.gain_margin).abs() < 1e-9, "{worst:?} {sim:?}");
        } else {
            assert!(worst.margin <= sim.gain_margin.max(0.0) + 1e-9 && sim.spectral_radius > 1.0);
        }
        assert!((worst.spectral_radius - sim.spectral_radius).abs() < 1e-12);
    }
}

/// A range whose torque gain goes down to 1.5 breaks the loop at some pose of the
/// workspace: the start-up check refuses it naming the corner and the margin, while the
/// rigid check alone passes the same file. Out-of-range values name their key.
#[test]
fn the_start_up_check_refuses_a_torque_gain_range_that_breaks_the_loop() {
    let shipped = daemon_config(|_| {});
    shipped.build().expect("the shipped file passes both checks");
    let low = daemon_config(|c| c.robot.elastic.torque_gain_range = Some([1.5, 10.0]));
    assert!(low.gain_check().unwrap().passed(), "the rigid check passes it");
    let e = low.build().expect_err("refused").to_string();
    assert!(
        e.contains("the flexible gain check fails at torque_gain = 1.5 (pose ")
            && e.contains("< required 1.25"),
        "{e}"
    );
    for (edit, key, value) in [
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| c.robot.elastic.torque_gain = -1.0)
                as Box<dyn Fn(&mut _)>,
            "robot.elastic.torque_gain",
            "-1.0",
        ),
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| {
                c.robot.elastic.stiffness_range = Some([3e3, 5e3])
            }),
            "robot.elastic.stiffness_range",
            "[3000.0, 5000.0]",
        ),
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| c.robot.elastic.servo_rate = 1e308),
            "robot.elastic.servo_rate",
            "1e308",
        ),
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| {
                c.robot.elastic.motor_inertia = vec![0.1; 3]
            }),
            "robot.elastic.motor_inertia",
            "[0.1, 0.1, 0.1]",
        ),
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| c.robot.elastic.motor_inertia[4] = 0.0),
            "robot.elastic.motor_inertia[4]",
            "0.0",
        ),
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| c.robot.elastic.poses = 0),
            "robot.elastic.poses",
            "0",
        ),
        (
            Box::new(|c: &mut lwrd::daemon::DaemonConfig| c.robot.elastic.gain_margin = 0.5),
            "robot.elastic.gain_margin",
            "0.5",
        ),
    ] {
        let e = daemon_config(|c| edit(c)).build().expect_err("refused").to_string();
        assert!(e.starts_with(&format!("{key} = {value}: ")), "{e}");
    }
}

/// `set_gains` through the socket: level 1 at its lowest damping ratio (0.1) passes the
/// rigid check, but on the elastic joints the nominal robot's loop is unstable at some
/// pose: refused as `invalid_gains` naming the corner and the margin, the gains in force
/// unchanged. A good change is answered with both checks.
#[test]
fn set_gains_the_rigid_check_passes_and_the_flexible_one_refuses() {
    let rig = Rig::new("flexible-gains", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let started = Instant::now();
    let e = c.call("set_gains", Some(json!({"levels": [{"level": 1, "damping_ratio": 0.1}]})));
    let (code_, field, m) = code(e.unwrap_err());
    assert_eq!(code_, ErrorCode::InvalidGains, "{m}");
    assert_eq!(field.as_deref(), Some("params.levels"), "{m}");
    assert!(
        m.contains("the flexible gain check fails at the nominal robot (pose ")
            && m.contains("margin 0.00 < required 1.25"),
        "{m}"
    );
    // The gains in force did not change: level 1 keeps its 0.7 when level 2 is set.
    let g =
        c.call("set_gains", Some(json!({"levels": [{"level": 2, "damping_ratio": 1.0}]}))).unwrap();
    let level_1 = g["gains"][0].to_string();
    assert!(level_1.contains("0.7") && !level_1.contains("0.1"), "{g}");
    assert!(g["gain_check"]["levels"][0]["margin"].as_f64().unwrap() >= 1.25, "{g}");
    assert!(g["flexible_check"]["worst"]["margin"].as_f64().unwrap() >= 1.25, "{g}");
    eprintln!("two set_gains with their checks in {:?}", started.elapsed());
}

//! The `lwrd model` and `lwrd demo` commands as a user runs them: the JSON of `model eval`
//! carries the library's numbers, errors name what was wrong, the demo runs the system.

use nalgebra::SVector;
use std::process::Command;

fn lwrd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("lwrd runs")
}

#[test]
fn model_eval_prints_the_library_terms_as_json() {
    let out = lwrd(&[
        "model",
        "eval",
        "--config",
        "config/model-lwr.toml",
        "--q",
        "-0.7,-0.554,0.22,1.45,-0.24,-1.1,0.4",
        "--dq",
        "0.3,-0.2,0.5,0.1,-0.4,0.6,0.2",
        "--ddq",
        "1,0,0,0,0,0,-1",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let mut model = crate::common::lwr();
    model.set_armature([0.01; 7]).unwrap();
    let q = SVector::from(crate::common::Q0);
    let dq = SVector::from([0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2]);
    let ddq = SVector::from([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
    let m = model.mass_matrix(&q);
    let c = model.coriolis_matrix(&q, &dq);
    let tau = model.rnea(&q, &dq, &ddq);
    // The CLI computes through the fused sweep, the test through the single algorithms.
    let same =
        |a: &serde_json::Value, b: f64| (a.as_f64().unwrap() - b).abs() <= 1e-14 * (1.0 + b.abs());
    let g = model.gravity_torque(&q);
    for i in 0..7 {
        assert!(same(&json["gravity"][i], g[i]));
        assert!(same(&json["rnea"][i], tau[i]));
        for j in 0..7 {
            // Row-major nested arrays.
            assert!(same(&json["mass_matrix"][i][j], m[(i, j)]), "M[{i}][{j}]");
            assert!(same(&json["coriolis"][i][j], c[(i, j)]), "C[{i}][{j}]");
        }
    }
    let frame = &json["frame"];
    assert_eq!(frame["name"], "tcp");
    assert_eq!(frame["jacobian"].as_array().unwrap().len(), 6);
    assert_eq!(frame["jacobian_dot"][0].as_array().unwrap().len(), 7);
    let x = frame["position"][0].as_f64().unwrap();
    assert!((x - 0.48029).abs() < 1e-5, "tcp x {x}");
}

#[test]
fn model_eval_errors_name_the_argument() {
    let out = lwrd(&["model", "eval", "--urdf", "models/kuka_lwr4plus.urdf", "--q", "1,2"]);
    assert!(!out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "lwrd: --q has 2 values, the model has 7 joints"
    );
    let out = lwrd(&[
        "model",
        "eval",
        "--urdf",
        "models/planar6.urdf",
        "--q",
        "0,0,0,0,0,0",
        "--frame",
        "hand",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("lwrd: no frame named 'hand' (frames: planar6_base,"), "{err}");
    let out = lwrd(&["model", "info", "models/missing.urdf"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("lwrd: cannot read URDF models/missing.urdf: "), "{err}");
}

#[test]
fn model_info_lists_joints_and_mass() {
    let out = lwrd(&["model", "info", "--config", "config/model-planar6.toml", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["dof"], 6);
    assert_eq!(json["total_mass"].as_f64().unwrap(), 6.0);
    assert_eq!(json["gravity"][1].as_f64().unwrap(), -9.81);
    assert_eq!(json["joints"][0]["kind"], "prismatic");
    let out = lwrd(&["model", "info", "models/kuka_lwr4plus.urdf"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("kuka_lwr4plus: 7 moving joints, moving mass 17.2915 kg"), "{text}");
}

/// `lwrd demo` end to end (the simulated KRC in lockstep, a 3 s motion uploaded through
/// the control socket): it engages, tracks, stops and prints its summary; its MCAP file
/// reads back with the `mcap` crate with every channel, one joint-state message per cycle
/// (nothing lost, also on a loaded machine), and every message valid against its channel's
/// schema; its plots are written.
#[test]
fn demo_runs_the_whole_system() {
    let dir = std::env::temp_dir().join(format!("lwrd-demo-test-{}", std::process::id()));
    let out = lwrd(&["demo", "--lockstep", "--duration", "3", "--out", dir.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}\n{}", text, String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("uploaded config/trajectory-exp1.json as trajectory 1"), "{text}");
    assert!(text.contains("max error, level 1 (tcp translation [m]): "), "{text}");
    assert!(text.contains("0 missed (longest run 0), decode errors 0, faults None"), "{text}");
    assert!(text.contains("packet-in to packet-out latency: p50 "), "{text}");
    let cycles: usize = text
        .split("daemon: ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .expect("the cycle count");
    // In lockstep the simulated KRC waits for the recorder: nothing is lost.
    let written = format!("recording: {cycles} of {cycles} cycle records written, 0 lost");
    assert!(text.contains(&written), "{text}");
    assert!(text.contains(&format!("{cycles} cycle records, 0 missing")), "{text}");
    let file = dir.join("demo-0000.mcap");
    assert!(text.contains(&format!("recorded {}", file.display())), "{text}");
    for png in ["errors", "energies", "torques", "latency"] {
        let path = dir.join("demo-0000").join(format!("{png}.png"));
        assert!(std::fs::metadata(&path).is_ok_and(|m| m.len() > 1000), "{}", path.display());
    }
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished file");
    let mut validators = std::collections::BTreeMap::new();
    for channel in summary.channels.values() {
        let schema = channel.schema.as_ref().expect("a schema");
        assert_eq!(
            (channel.message_encoding.as_str(), schema.encoding.as_str()),
            ("json", "jsonschema")
        );
        let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        validators.insert(channel.topic.clone(), jsonschema::validator_for(&schema).unwrap());
    }
    let topics: Vec<&str> = validators.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            "/fri",
            "/joint_state",
            "/robot_description",
            "/scene",
            "/session/events",
            "/status",
            "/task",
            "/tf",
            "/timing"
        ]
    );
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let v = &validators[&m.channel.topic];
        assert!(v.is_valid(&json), "{}: {json}", m.channel.topic);
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
    }
    for topic in ["/joint_state", "/task", "/fri", "/timing"] {
        assert_eq!(counts[topic], cycles, "{topic}: {counts:?}");
    }
    assert!(counts["/session/events"] >= 4, "{counts:?}"); // engage, states, disengage
    assert!(counts["/status"] >= 2, "{counts:?}");
    // The arm in 3D: /tf at record.frames_hz (100 Hz: every 10th record), the scene and the
    // URDF first and with every /status.
    assert_eq!(counts["/tf"], cycles.div_ceil(10), "{counts:?}");
    assert_eq!(counts["/scene"], counts["/status"] + 1, "{counts:?}");
    assert_eq!(counts["/robot_description"], counts["/scene"], "{counts:?}");
    std::fs::remove_dir_all(&dir).ok();
}

//! What a request can carry is bounded, against a running daemon and the simulated KRC
//! (lockstep): a blend, a ramp, a count beyond the configured maximum is refused with the
//! field, the value and the bound (a `blend` of 1e308 used to freeze the hub building
//! 10^311 check steps); the configuration's own values have upper bounds; ids come back
//! exactly as sent; a client refused as one too many reads the refusal and a clean end of
//! the stream; unfinished lines of all clients together have a budget.

use crate::common::rig::{Rig, code, file_params, wait_state};
use lwrd::ipc::SocketConfig;
use lwrd::ipc::protocol::ErrorCode;
use lwrd::trajectory::TrajectoryLimits;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::sync::mpsc;
use std::time::Duration;

/// The answer to `method` with `params` on a fresh connection, or a failure if none comes
/// within a minute (the hub is frozen).
fn call_within(path: &Path, method: &str, params: Value) -> Result<Value, lwrd::ipc::ClientError> {
    let (tx, rx) = mpsc::channel();
    let (path, name) = (path.to_owned(), method.to_owned());
    std::thread::spawn(move || {
        let mut c = lwrd::ipc::Client::connect(&path).unwrap();
        let _ = tx.send(c.call(&name, Some(params)));
    });
    rx.recv_timeout(Duration::from_secs(60))
        .unwrap_or_else(|_| panic!("no answer to {method} within 60 s: the hub is frozen"))
}

#[test]
fn durations_a_request_carries_are_bounded() {
    let rig = Rig::new("bounds", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    let id =
        c.call("upload", Some(file_params("config/trajectory-exp1.json"))).unwrap()["id"].clone();
    for blend in [1e308, 3601.0, 60.5] {
        let (e, field, m) =
            code(call_within(&rig.path(), "start", json!({"id": id, "blend": blend})).unwrap_err());
        assert_eq!((e, field.as_deref()), (ErrorCode::InvalidParams, Some("params.blend")), "{m}");
        assert!(m.contains(&blend.to_string()) && m.contains("trajectory.max_approach"), "{m}");
        assert!(m.contains("60"), "the bound is named: {m}");
    }
    for ramp in [1e308, 61.0] {
        let params = json!({"levels": [{"level": 1, "stiffness": 1000.0}], "ramp": ramp});
        let (e, field, m) = code(call_within(&rig.path(), "set_gains", params).unwrap_err());
        assert_eq!((e, field.as_deref()), (ErrorCode::InvalidGains, Some("params.ramp")), "{m}");
        assert!(m.contains(&ramp.to_string()) && m.contains("socket.max_gain_ramp"), "{m}");
    }
    let level = json!({"level": 1, "stiffness": 1000.0});
    let params = json!({"levels": vec![level; 4]});
    let (e, field, m) = code(call_within(&rig.path(), "set_gains", params).unwrap_err());
    assert_eq!((e, field.as_deref()), (ErrorCode::InvalidGains, Some("params.levels")), "{m}");
    // Nothing changed: the session holds, and a blend within the bound starts.
    let s = c.call("status", None).unwrap();
    assert!(s["trajectory"].is_null() && s["fault"].is_null(), "{s}");
    c.call("start", Some(json!({"id": id, "blend": 1.0}))).unwrap();
}

#[test]
fn the_configuration_has_upper_bounds() {
    for (edit, key) in [
        (
            Box::new(|c: &mut SocketConfig| c.stop_time = 1e9) as Box<dyn Fn(&mut SocketConfig)>,
            "socket.stop_time",
        ),
        (Box::new(|c: &mut SocketConfig| c.gain_ramp = 1e308), "socket.gain_ramp"),
        (Box::new(|c: &mut SocketConfig| c.switch_lead = 10.0), "socket.switch_lead"),
        (Box::new(|c: &mut SocketConfig| c.max_clients = 1 << 40), "socket.max_clients"),
        (Box::new(|c: &mut SocketConfig| c.max_line_bytes = 1 << 40), "socket.max_line_bytes"),
        (Box::new(|c: &mut SocketConfig| c.max_buffered_bytes = 100), "socket.max_buffered_bytes"),
        (Box::new(|c: &mut SocketConfig| c.client_queue = 1 << 30), "socket.client_queue"),
        (Box::new(|c: &mut SocketConfig| c.max_uploads = 1 << 30), "socket.max_uploads"),
    ] {
        let mut config = SocketConfig::default();
        edit(&mut config);
        let (k, _, reason) = config.validate().unwrap_err();
        assert_eq!(k, key, "{reason}");
    }
    assert!(SocketConfig::default().validate().is_ok());
    for (edit, key) in [
        (
            Box::new(|l: &mut TrajectoryLimits| l.max_duration = 1e12)
                as Box<dyn Fn(&mut TrajectoryLimits)>,
            "trajectory.max_duration",
        ),
        (Box::new(|l: &mut TrajectoryLimits| l.max_approach = 1e308), "trajectory.max_approach"),
        (Box::new(|l: &mut TrajectoryLimits| l.sample_period = 1e-300), "trajectory.sample_period"),
        (
            Box::new(|l: &mut TrajectoryLimits| l.max_waypoints = usize::MAX),
            "trajectory.max_waypoints",
        ),
        (
            Box::new(|l: &mut TrajectoryLimits| l.max_segments = usize::MAX),
            "trajectory.max_segments",
        ),
        (Box::new(|l: &mut TrajectoryLimits| l.max_bytes = usize::MAX), "trajectory.max_bytes"),
        (
            Box::new(|l: &mut TrajectoryLimits| l.translation.velocity = 1e300),
            "trajectory.translation.velocity",
        ),
        (
            Box::new(|l: &mut TrajectoryLimits| l.joints.acceleration = 1e300),
            "trajectory.joints.acceleration",
        ),
    ] {
        let mut limits = TrajectoryLimits::default();
        edit(&mut limits);
        let e = limits.validate().unwrap_err();
        assert_eq!(e.field(), Some(key), "{e}");
    }
}

#[test]
fn ids_come_back_exactly_as_sent() {
    let rig = Rig::new("ids", |_| {});
    let mut stream = UnixStream::connect(rig.path()).unwrap();
    let mut reader = BufReader::new(stream.try_clone().unwrap());
    for id in [
        "9223372036854775809",
        "18446744073709551617",
        "100000000000000000000",
        "-9223372036854775809",
        "-3",
        "-0",
        "1.5e300",
        "0.1",
        "\"a string\"",
    ] {
        // A good request, and one refused after its id was read.
        for method in ["status", "no_such_method"] {
            let line = format!("{{\"v\":1,\"id\":{id},\"method\":\"{method}\"}}\n");
            stream.write_all(line.as_bytes()).unwrap();
            let mut answer = String::new();
            reader.read_line(&mut answer).unwrap();
            assert!(answer.contains(&format!("\"id\":{id},")), "{id}: {answer}");
        }
    }
}

#[test]
fn a_client_refused_as_one_too_many_reads_why() {
    let rig = Rig::new("busy", |c| c.socket.max_clients = 1);
    let mut first = rig.client();
    first.call("status", None).unwrap();
    // The request before the refusal, and one after it went out: the refusal is read, then
    // the end of the stream (no reset), and the second write is not refused by the kernel.
    let mut s = UnixStream::connect(rig.path()).unwrap();
    s.write_all(b"{\"v\":1,\"id\":1,\"method\":\"status\"}\n").unwrap();
    std::thread::sleep(Duration::from_millis(100));
    s.write_all(b"{\"v\":1,\"id\":2,\"method\":\"status\"}\n").unwrap();
    let mut all = String::new();
    BufReader::new(&s).read_to_string(&mut all).expect("a clean end of the stream, no reset");
    let lines: Vec<Value> = all.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 1, "{all}");
    assert_eq!(lines[0]["error"]["code"], "busy", "{all}");
    assert!(lines[0]["error"]["message"].as_str().unwrap().contains("socket.max_clients = 1"));
    drop(s);
    assert!(first.call("status", None).unwrap()["state"].is_string());
}

#[test]
fn unfinished_lines_of_all_clients_have_a_budget() {
    let rig = Rig::new("budget", |c| {
        c.socket.max_line_bytes = 4096;
        c.socket.max_buffered_bytes = 4096;
    });
    let mut c = rig.client();
    // One client holds 3000 bytes of an unfinished line ...
    let mut a = UnixStream::connect(rig.path()).unwrap();
    let head = format!(
        "{{\"v\":1,\"id\":\"a\",\"method\":\"status\",\"params\":{{\"x\":\"{}",
        "x".repeat(3000)
    );
    a.write_all(head.as_bytes()).unwrap();
    // (the server has read it once a request after it on another connection is answered)
    std::thread::sleep(Duration::from_millis(200));
    c.call("status", None).unwrap();
    // ... so another's 2000-byte line does not fit: skipped, `busy`, the budget named.
    let mut b = UnixStream::connect(rig.path()).unwrap();
    let mut reader = BufReader::new(b.try_clone().unwrap());
    let line = format!(
        "{{\"v\":1,\"id\":\"b\",\"method\":\"status\",\"pad\":\"{}\"}}\n",
        "y".repeat(2000)
    );
    b.write_all(line.as_bytes()).unwrap();
    let mut answer = String::new();
    reader.read_line(&mut answer).unwrap();
    let answer: Value = serde_json::from_str(&answer).unwrap();
    assert_eq!(answer["error"]["code"], "busy", "{answer}");
    assert!(
        answer["error"]["message"].as_str().unwrap().contains("socket.max_buffered_bytes"),
        "{answer}"
    );
    // The first line, finished, is answered; then the budget is free again.
    a.write_all(b"\"}}\n").unwrap();
    let mut answer = String::new();
    BufReader::new(&a).read_line(&mut answer).unwrap();
    assert!(answer.contains("\"id\":\"a\""), "{answer}");
    b.write_all(b"{\"v\":1,\"id\":\"b2\",\"method\":\"status\"}\n").unwrap();
    let mut answer = String::new();
    reader.read_line(&mut answer).unwrap();
    assert!(answer.contains("\"ok\":true"), "{answer}");
}

//! The control socket against a running daemon and the simulated KRC (lockstep, loopback):
//! every method over the wire with its answer or structured error; oversize, malformed and
//! random lines answered with an error while the server and the loop go on untouched; many
//! clients at once beside a subscriber that never reads; a trajectory switch while running
//! without a torque jump; the socket file's mode and the peer-credential rule.

use crate::common::rig::{Rig, code, file_params, wait_state};
use lwrd::ipc::protocol::ErrorCode;
use lwrd::ipc::{Client, SocketConfig, allowed};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::{Duration, Instant};

#[test]
fn every_method_over_the_wire() {
    let rig = Rig::new("methods", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    // Wrong states are refused with the state named.
    let (e, _, m) = code(c.call("recover", None).unwrap_err());
    assert!(e == ErrorCode::WrongState && m.contains("Monitoring"), "{m}");
    let (e, _, _) = code(c.call("disengage", None).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState);
    c.call("engage", None).unwrap();
    let running = wait_state(&mut c, "Running");
    assert!(running["trajectory"].is_null());
    assert_eq!(running["levels"].as_array().unwrap().len(), 3);

    // Upload: id and summary; an invalid one names the level and waypoint.
    let up = c.call("upload", Some(file_params("config/trajectory-exp1.json"))).unwrap();
    let id = up["id"].as_u64().unwrap();
    assert!((up["summary"]["duration"].as_f64().unwrap() - 12.0).abs() < 1e-9, "{up}");
    let mut bad = file_params("config/trajectory-exp1.json");
    bad["trajectory"]["levels"][0]["waypoints"][3]["t"] = json!(-1.0);
    let (e, field, m) = code(c.call("upload", Some(bad)).unwrap_err());
    assert_eq!(e, ErrorCode::InvalidTrajectory, "{m}");
    let field = field.unwrap();
    assert!(
        field.starts_with("params.trajectory.levels[1].waypoints[") && field.ends_with("].t"),
        "{field}"
    );
    let (e, field, _) = code(c.call("upload", Some(json!({}))).unwrap_err());
    assert_eq!((e, field.as_deref()), (ErrorCode::InvalidParams, Some("params")));
    let csv = c.call("upload", Some(file_params("config/trajectory-joints.csv"))).unwrap();
    assert!(csv["id"].as_u64().unwrap() > id);
    // A refused CSV: the field is params.csv, the message names the cell as an editor counts
    // (the file's sixth line: three comments and the header above), and lwrd ctl's
    // in_file the file too.
    let mut bad = file_params("config/trajectory-joints.csv");
    bad["csv"] = json!(
        bad["csv"].as_str().unwrap().replace("\n3.0,-0.4,-0.354,0.02,", "\n3.0,-0.4,-0.354,9,")
    );
    let (e, field, m) = code(c.call("upload", Some(bad.clone())).unwrap_err());
    assert_eq!((e, field.as_deref()), (ErrorCode::InvalidTrajectory, Some("params.csv")), "{m}");
    assert!(m.starts_with("joint_limit: line 6, column q3: joint lwr_e1_joint at 9 rad"), "{m}");
    let named = lwrd::ipc::ctl::in_file(
        Path::new("config/bad.csv"),
        c.call("upload", Some(bad)).unwrap_err(),
    );
    let (_, _, m) = code(named);
    assert!(m.starts_with("joint_limit: config/bad.csv:6: column q3: joint lwr_e1_joint"), "{m}");

    // Start: unknown id, bad blend, then the real one.
    let (e, field, _) = code(c.call("start", Some(json!({"id": 999}))).unwrap_err());
    assert_eq!((e, field.as_deref()), (ErrorCode::UnknownTrajectory, Some("params.id")));
    let (e, field, _) = code(c.call("start", Some(json!({"id": id, "blend": -1.0}))).unwrap_err());
    assert_eq!((e, field.as_deref()), (ErrorCode::InvalidParams, Some("params.blend")));
    c.call("start", Some(json!({"id": id}))).unwrap();
    let moving =
        lwrd::ipc::ctl::wait_until(&mut c, "motion", Duration::from_secs(60), false, |s| {
            s["trajectory"]["time"].as_f64().is_some_and(|t| t > 2.0)
        })
        .unwrap();
    assert_eq!(moving["trajectory"]["id"], json!(id));
    assert!(moving["trajectory"]["progress"].as_f64().unwrap() > 0.1);

    // Gains: a refusal names the field; a good one ramps in.
    let bad = json!({"levels": [{"level": 1, "stiffness": [1.0, 2.0]}]});
    let (e, field, m) = code(c.call("set_gains", Some(bad)).unwrap_err());
    assert_eq!(e, ErrorCode::InvalidGains, "{m}");
    assert_eq!(field.as_deref(), Some("params.levels[1].stiffness"));
    let bad = json!({"levels": [{"level": 3, "damping_ratio": 0.7}]});
    let (e, _, m) = code(c.call("set_gains", Some(bad)).unwrap_err());
    assert!(e == ErrorCode::InvalidGains && m.contains("constant damping"), "{m}");
    let good = json!({"levels": [{"level": 1, "stiffness": 2000.0}], "ramp": 0.5});
    let g = c.call("set_gains", Some(good)).unwrap();
    assert_eq!(g["gains"][0]["stiffness"], json!([2000.0, 2000.0, 2000.0]), "{g}");

    // Stop: decelerates to a hold within stop_time (1 s), still Running.
    c.call("stop", None).unwrap();
    let held =
        lwrd::ipc::ctl::wait_until(&mut c, "the hold", Duration::from_secs(60), false, |s| {
            s["trajectory"].is_null()
        })
        .unwrap();
    assert_eq!(held["state"], "Running", "{held}");
    assert!(held["fault"].is_null());
    let (e, _, _) = code(c.call("stop", None).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState);
    c.call("hold", None).unwrap();
    // Recording is off in this daemon: a clear refusal.
    let (e, _, m) = code(c.call("record", Some(json!({"enabled": true}))).unwrap_err());
    assert!(e == ErrorCode::RecordingFailed && m.contains("without a recorder"), "{m}");
    c.call("disengage", None).unwrap();
    wait_state(&mut c, "Monitoring");
    let (e, _, _) = code(c.call("start", Some(json!({"id": id}))).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState);
}

/// One raw line in, the answer lines out (each one JSON).
fn raw(stream: &mut UnixStream, reader: &mut BufReader<UnixStream>, line: &[u8]) -> Value {
    stream.write_all(line).unwrap();
    stream.write_all(b"\n").unwrap();
    let mut answer = String::new();
    reader.read_line(&mut answer).unwrap();
    serde_json::from_str(&answer).unwrap_or_else(|e| panic!("{e}: {answer}"))
}

#[test]
fn oversize_malformed_and_random_lines_are_answered_and_change_nothing() {
    let rig = Rig::new("hostile", |c| c.socket.max_line_bytes = 4096);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    let before = wait_state(&mut c, "Running");
    let mut stream = UnixStream::connect(rig.path()).unwrap();
    let mut reader = BufReader::new(stream.try_clone().unwrap());
    // Too long: skipped, not buffered; the connection goes on.
    let long = vec![b'x'; 100_000];
    let a = raw(&mut stream, &mut reader, &long);
    assert_eq!(a["error"]["code"], "line_too_long", "{a}");
    assert!(a["error"]["message"].as_str().unwrap().contains("4096"));
    let a = raw(&mut stream, &mut reader, br#"{"v":1,"id":"after","method":"status"}"#);
    assert_eq!((a["id"].clone(), a["ok"].clone()), (json!("after"), json!(true)), "{a}");
    // Not UTF-8, not JSON, not an object.
    for bad in [&b"\xff\xfe{}"[..], b"{", b"42", b"null", br#"{"v":1,"id":{},"method":"status"}"#] {
        let a = raw(&mut stream, &mut reader, bad);
        assert_eq!(a["ok"], false, "{a}");
        assert!(!a["error"]["message"].as_str().unwrap().is_empty());
    }
    // Random lines (no newline inside): one error answer each.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let pieces: [&[u8]; 8] = [
        b"{",
        b"}",
        b"\"v\":1",
        b"\"id\":",
        b"\"method\":\"start\"",
        b",",
        b"\"params\":{\"id\":",
        b"7",
    ];
    let mut errors = 0;
    for _ in 0..300 {
        let line: Vec<u8> = if rng.random::<bool>() {
            (0..rng.random_range(1..200))
                .map(|_| rng.random_range(1u8..=255))
                .filter(|b| *b != b'\n')
                .collect()
        } else {
            (0..rng.random_range(1..12))
                .flat_map(|_| pieces[rng.random_range(0..pieces.len())].to_vec())
                .collect()
        };
        if line.iter().all(|b| b.is_ascii_whitespace()) {
            continue;
        }
        let a = raw(&mut stream, &mut reader, &line);
        assert_eq!(a["v"], 1, "{a}");
        assert_eq!(a["ok"], false, "a random line was carried out: {a}");
        let code = a["error"]["code"].as_str().unwrap_or_else(|| panic!("no error code: {a}"));
        assert!(!code.is_empty() && !a["error"]["message"].as_str().unwrap().is_empty(), "{a}");
        errors += 1;
    }
    assert!(errors > 250, "{errors} random lines answered");
    // The loop did not notice.
    let after = c.call("status", None).unwrap();
    assert_eq!(after["state"], "Running");
    assert!(after["fault"].is_null());
    assert!(after["counters"]["cycles"].as_u64() > before["counters"]["cycles"].as_u64());
    assert_eq!(after["errors"]["records_dropped"], 0);
    // A client that vanishes mid-line changes nothing either.
    let mut gone = UnixStream::connect(rig.path()).unwrap();
    gone.write_all(br#"{"v":1,"id":1,"meth"#).unwrap();
    drop(gone);
    assert_eq!(c.call("status", None).unwrap()["state"], "Running");
}

#[test]
fn many_clients_beside_a_subscriber_that_never_reads() {
    let rig = Rig::new("many", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    // A subscriber to every record that never reads: its queue and socket buffer fill.
    let mut stalled = rig.client();
    stalled.call("subscribe", Some(json!({"stream": "records", "rate_hz": 1000.0}))).unwrap();
    let (e, field, _) =
        code(c.call("subscribe", Some(json!({"stream": "status", "rate_hz": 0.0}))).unwrap_err());
    assert_eq!((e, field.as_deref()), (ErrorCode::InvalidParams, Some("params.rate_hz")));
    let started = Instant::now();
    let cycles_before = c.call("status", None).unwrap()["counters"]["cycles"].as_u64().unwrap();
    let path = rig.path();
    let threads: Vec<_> = (0..16)
        .map(|_| {
            let path = path.clone();
            std::thread::spawn(move || {
                let mut c = Client::connect(&path).unwrap();
                let mut slowest = Duration::ZERO;
                for _ in 0..50 {
                    let t = Instant::now();
                    assert_eq!(c.call("status", None).unwrap()["state"], "Running");
                    slowest = slowest.max(t.elapsed());
                }
                slowest
            })
        })
        .collect();
    let slowest = threads.into_iter().map(|t| t.join().unwrap()).max().unwrap();
    eprintln!("800 status calls from 16 clients in {:?}, slowest {slowest:?}", started.elapsed());
    // A status subscriber that reads gets its stream.
    let mut watcher = rig.client();
    watcher.call("subscribe", Some(json!({"stream": "status", "rate_hz": 50.0}))).unwrap();
    let mut events = 0;
    while events < 5 {
        if watcher.next_message().unwrap()["event"] == "status" {
            events += 1;
        }
    }
    // The loop went on through it all, dropped no record for the stalled subscriber and
    // the 17 others, and its busy-poll counts add up: nobody's load reached it.
    let s = c.call("status", None).unwrap();
    assert_eq!(s["state"], "Running");
    assert!(s["fault"].is_null(), "{s}");
    assert!(s["counters"]["cycles"].as_u64().unwrap() > cycles_before + 100, "{s}");
    assert_eq!(s["errors"]["records_dropped"], 0, "{s}");
    let b = &s["busy_poll"];
    let count = |k: &str| b[k].as_u64().unwrap_or_else(|| panic!("busy_poll.{k}: {s}"));
    assert!(count("caught") + count("missed") <= count("windows"), "{s}");
    // The stalled subscriber, reading at last, is told what it lost.
    let mut lagged = false;
    for _ in 0..5000 {
        let m = stalled.next_message().unwrap();
        if m["event"] == "lagged" {
            assert!(m["data"]["lost"].as_u64().unwrap() > 0);
            lagged = true;
            break;
        }
    }
    assert!(lagged, "the stalled subscriber was told of its losses");
}

#[test]
fn switching_trajectories_while_running_does_not_jump_the_torque() {
    // In lockstep the robot's time runs about ten times faster than the wall clock, so the
    // 50 ms lead of real time is a few ms of planning here: give it 0.5 s of robot time.
    let rig = Rig::new("switch", |c| c.socket.switch_lead = 0.5);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    // Every record, collected as the hub broadcasts them.
    let mut feed = rig.service.as_ref().unwrap().handle().records.subscribe();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = std::sync::Arc::clone(&stop);
    let collector = std::thread::spawn(move || {
        let mut all = Vec::new();
        while !flag.load(std::sync::atomic::Ordering::Relaxed) {
            match feed.try_recv() {
                Ok(r) => all.push(r),
                Err(tokio::sync::broadcast::error::TryRecvError::Lagged(_)) => {}
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        all
    });
    let exp1 =
        c.call("upload", Some(file_params("config/trajectory-exp1.json"))).unwrap()["id"].clone();
    let joints =
        c.call("upload", Some(file_params("config/trajectory-joints.json"))).unwrap()["id"].clone();
    c.call("start", Some(json!({"id": exp1}))).unwrap();
    lwrd::ipc::ctl::wait_until(&mut c, "motion", Duration::from_secs(60), false, |s| {
        s["trajectory"]["time"].as_f64().is_some_and(|t| t > 3.0)
    })
    .unwrap();
    // Away from the joint trajectory's start: refused without a blend, naming the level.
    let (e, field, m) = code(c.call("start", Some(json!({"id": joints}))).unwrap_err());
    assert_eq!(e, ErrorCode::InvalidTrajectory, "{m}");
    assert!(field.unwrap().starts_with("params.trajectory.levels["), "{m}");
    c.call("start", Some(json!({"id": joints, "blend": 2.0}))).unwrap();
    lwrd::ipc::ctl::wait_until(&mut c, "the new motion", Duration::from_secs(60), false, |s| {
        s["trajectory"]["id"] == joints && s["trajectory"]["time"].as_f64().is_some_and(|t| t > 3.0)
    })
    .unwrap();
    let s = c.call("status", None).unwrap();
    assert!(s["fault"].is_null(), "{s}");
    assert_eq!(s["errors"]["late_switches"], 0, "{s}");
    // Consecutive commands never jump: the largest step over the switch and around it.
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let records = collector.join().unwrap();
    let mut last: Option<lwrd::daemon::CycleRecord> = None;
    let mut largest = 0.0f32;
    let mut n = 0;
    for r in records {
        if let Some(p) = last.filter(|p| r.seq == p.seq.wrapping_add(1)) {
            for k in 0..7 {
                largest = largest.max((r.tau_sent[k] - p.tau_sent[k]).abs());
            }
            n += 1;
        }
        last = Some(r);
    }
    eprintln!("largest torque step over {n} cycles with a switch: {largest} N·m");
    // (The collector loses some records to the broadcast's lag in lockstep; pairs across a
    // loss are skipped.) Before the switch was scheduled on the running trajectory's time,
    // a start planned from a status a few cycles old stepped by 3.6 N·m here.
    assert!(n > 2000, "{n} consecutive pairs");
    assert!(largest < 0.1, "a torque step of {largest} N·m");
}

#[test]
fn the_socket_file_and_the_credentials_rule() {
    use std::os::unix::fs::PermissionsExt;
    let rig = Rig::new("perm", |_| {});
    let mode = std::fs::metadata(rig.path()).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o660);
    let config =
        SocketConfig { allowed_uids: vec![1234], allowed_gids: vec![77], ..Default::default() };
    // SAFETY: geteuid(2) cannot fail.
    let own = unsafe { libc::geteuid() };
    assert!(allowed(&config, 0, 0), "root");
    assert!(allowed(&config, own, 999_999), "the daemon's own user");
    assert!(allowed(&config, 1234, 999_999), "an allowed uid");
    assert!(allowed(&config, 4321, 77), "an allowed gid");
    if own != 4321 {
        assert!(!allowed(&config, 4321, 78), "anyone else is refused");
    }
    // Over the wire: another user, let through the file mode on purpose, is refused by
    // SO_PEERCRED (needs root to become someone else, and setpriv).
    let setpriv = std::path::Path::new("/usr/bin/setpriv");
    // As root (CI) it must run: setpriv (util-linux) is part of every Debian system.
    assert!(own != 0 || setpriv.exists(), "root without /usr/bin/setpriv: install util-linux");
    if own == 0 {
        std::fs::set_permissions(&rig.dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        std::fs::set_permissions(rig.path(), std::fs::Permissions::from_mode(0o666)).unwrap();
        let out = std::process::Command::new(setpriv)
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(env!("CARGO_BIN_EXE_lwrd"))
            .args(["ctl", "--socket"])
            .arg(rig.path())
            .arg("status")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "uid 65534 was let in");
        assert!(err.contains("PermissionDenied") && err.contains("uid 65534"), "{err}");
    } else {
        eprintln!("skipped the SO_PEERCRED refusal over the wire: not root (CI is)");
    }
    // A second daemon on the same path is refused, naming it.
    let again = SocketConfig { path: Some(rig.path()), ..Default::default() };
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let e = rt.block_on(async { lwrd::ipc::Server::bind(&again) }).unwrap_err();
    assert!(e.to_string().contains("another lwrd"), "{e}");
}

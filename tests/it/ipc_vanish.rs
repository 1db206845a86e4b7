//! Clients that vanish do not take `lwrd run` with them: the real daemon as a child process
//! (the simulated KRC in lockstep on the other side of its FRI port), then clients that hang
//! up at once after a request, after an upload, after pipelined requests, subscribers to
//! `records` and `status` that close, clients that half-close either way. After each the
//! daemon still answers `status` on a fresh connection and has not exited (a `SIGPIPE` of a
//! write to a closed socket used to end it with status 141).

use crate::common::repo_path;
use crate::common::udp::SimKrc;
use lwrd::ipc::Client;
use std::io::{BufRead, BufReader, Write};
use std::net::Shutdown;
use std::os::unix::net::UnixStream;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

/// The daemon is alive: it has not exited, and a fresh client's `status` is answered.
fn assert_alive(child: &mut Child, socket: &Path, after: &str, dir: &Path) {
    // Give the server time to write its answers to the vanished client.
    std::thread::sleep(Duration::from_millis(300));
    if let Some(status) = child.try_wait().unwrap() {
        let log = std::fs::read_to_string(dir.join("stderr.log")).unwrap_or_default();
        panic!(
            "after {after}: lwrd run exited with {status:?} (signal {:?}); log:\n{log}",
            status.signal()
        );
    }
    let mut client = Client::connect(socket).unwrap_or_else(|e| panic!("after {after}: {e}"));
    let status = client.call("status", None).unwrap_or_else(|e| panic!("after {after}: {e}"));
    assert!(status["state"].is_string(), "after {after}: {status}");
}

fn request(id: u64, method: &str) -> String {
    format!("{{\"v\":1,\"id\":{id},\"method\":\"{method}\"}}\n")
}

#[test]
fn clients_that_vanish_leave_the_daemon_running() {
    let dir = std::env::temp_dir().join(format!("lwrd-vanish-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let port = crate::common::run::free_port();
    let config = crate::common::run::config(&dir, port, "");
    let mut child = crate::common::run::spawn(&dir, &config);
    let socket = dir.join("lwrd.sock");
    let deadline = Instant::now() + Duration::from_secs(60);
    while Client::connect(&socket).is_err() {
        assert!(Instant::now() < deadline, "the socket never appeared");
        assert!(child.try_wait().unwrap().is_none(), "lwrd run exited at start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let krc = SimKrc::spawn(format!("127.0.0.1:{port}").parse().unwrap(), "");
    let mut client = Client::connect(&socket).unwrap();
    lwrd::ipc::ctl::wait_until(&mut client, "Monitoring", Duration::from_secs(60), false, |s| {
        s["state"] == "Monitoring"
    })
    .unwrap();
    drop(client);

    // A request, then gone.
    for _ in 0..5 {
        let mut s = UnixStream::connect(&socket).unwrap();
        s.write_all(request(1, "status").as_bytes()).unwrap();
    }
    assert_alive(&mut child, &socket, "a request and a hang-up", &dir);

    // An upload, then gone.
    let upload = lwrd::ipc::ctl::upload_params(&repo_path("config/trajectory-exp1.json")).unwrap();
    let line = format!("{{\"v\":1,\"id\":2,\"method\":\"upload\",\"params\":{upload}}}\n");
    let mut s = UnixStream::connect(&socket).unwrap();
    s.write_all(line.as_bytes()).unwrap();
    drop(s);
    assert_alive(&mut child, &socket, "an upload and a hang-up", &dir);

    // Pipelined requests, then gone.
    let mut s = UnixStream::connect(&socket).unwrap();
    let lines: String = (0..200).map(|k| request(k, "status")).collect();
    s.write_all(lines.as_bytes()).unwrap();
    drop(s);
    assert_alive(&mut child, &socket, "pipelined requests and a hang-up", &dir);

    // Subscribers that read a little, then close.
    for (stream, rate) in [("records", 1000), ("status", 100)] {
        let mut s = UnixStream::connect(&socket).unwrap();
        let line = format!(
            "{{\"v\":1,\"id\":3,\"method\":\"subscribe\",\"params\":{{\"stream\":\"{stream}\",\
             \"rate_hz\":{rate}}}}}\n"
        );
        s.write_all(line.as_bytes()).unwrap();
        let mut reader = BufReader::new(s.try_clone().unwrap());
        for _ in 0..3 {
            let mut l = String::new();
            reader.read_line(&mut l).unwrap();
        }
        drop((s, reader));
        assert_alive(&mut child, &socket, &format!("a {stream} subscriber closing"), &dir);
    }

    // Half-closed: no more requests (the answers are still read), or no more reading.
    let mut s = UnixStream::connect(&socket).unwrap();
    s.write_all(request(4, "status").as_bytes()).unwrap();
    s.shutdown(Shutdown::Write).unwrap();
    let mut answer = String::new();
    BufReader::new(&s).read_line(&mut answer).unwrap();
    assert!(answer.contains("\"id\":4"), "{answer}");
    drop(s);
    assert_alive(&mut child, &socket, "a client that stopped writing", &dir);
    let mut s = UnixStream::connect(&socket).unwrap();
    s.shutdown(Shutdown::Read).unwrap();
    s.write_all(lines.as_bytes()).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    drop(s);
    assert_alive(&mut child, &socket, "a client that stopped reading", &dir);

    krc.stop();
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert!(status.success(), "exit {status:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

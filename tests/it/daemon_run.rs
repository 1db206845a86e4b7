//! `lwrd run` as systemd runs it: a child process with a NOTIFY_SOCKET we listen on and a
//! watchdog interval (the pings stopping with the loop is tested in `rt_systemd.rs`), against the simulated KRC over loopback UDP. `READY=1` comes once
//! the daemon is up; `WATCHDOG=1` comes while its loop goes round and stops when the loop
//! stops; SIGTERM while engaged blends out, asks for `friStop` (the KRC ends in monitor
//! mode), sends `STOPPING=1` and exits 0.

use crate::common::repo_path;
use crate::common::udp::SimKrc;
use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// `config/lwrd.toml` with absolute paths, no RT, bound to `port` on loopback, and the
/// receive timeout raised to 50 ms (lockstep: see `crate::common::udp::daemon_config`; short
/// enough that the loop still goes round often while no robot is there).
fn config(dir: &std::path::Path, port: u16) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo_path("config/lwrd.toml")).unwrap();
    let config_dir = repo_path("config");
    let text = text
        .replace("\"hierarchy-lwr.toml\"", &format!("{:?}", config_dir.join("hierarchy-lwr.toml")))
        .replace("\"../models/", &format!("\"{}/", repo_path("models").display()))
        .replace("# path = \"/run/lwrd/lwrd.sock\"", &format!("path = {:?}", dir.join("lwrd.sock")))
        .replace("directory = \"recordings\"", &format!("directory = {:?}", dir.join("rec")));
    let text = format!(
        "{text}\n[rt]\nrequire_rt = false\nlock_memory = false\n\n\
         [fri]\nbind = \"127.0.0.1:{port}\"\nreceive_timeout_ms = 50\n"
    );
    let path = dir.join("lwrd.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Messages on the notify socket within `timeout`.
fn messages(socket: &UnixDatagram, timeout: Duration) -> Vec<String> {
    let end = Instant::now() + timeout;
    let mut out = Vec::new();
    let mut buf = [0u8; 512];
    while Instant::now() < end {
        if let Ok(n) = socket.recv(&mut buf) {
            out.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    out
}

#[test]
fn ready_watchdog_and_sigterm_stop() {
    let dir = std::env::temp_dir().join(format!("lwrd-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let config = config(&dir, port);
    let notify_path = dir.join("notify.sock");
    let _ = std::fs::remove_file(&notify_path);
    let notify = UnixDatagram::bind(&notify_path).unwrap();
    notify.set_read_timeout(Some(Duration::from_millis(20))).unwrap();

    let mut child = Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(["run", "--start", "--config"])
        .arg(&config)
        .env("NOTIFY_SOCKET", &notify_path)
        .env("WATCHDOG_USEC", "200000")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (lines_tx, lines) = mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines_tx.send(line);
        }
    });
    // READY=1 before any robot is there; the loop goes round on its receive timeouts, so
    // the watchdog is fed while waiting for the robot.
    let first = messages(&notify, Duration::from_millis(1500));
    assert!(
        first.iter().any(|m| m.contains("READY=1")),
        "{first:?}; log {:?}",
        lines.try_iter().collect::<Vec<_>>()
    );
    let pings = first.iter().filter(|m| m.contains("WATCHDOG=1")).count();
    assert!(pings >= 5, "watchdog pings while waiting for the robot: {first:?}");

    // The robot comes; `--start` engages.
    let krc = SimKrc::spawn(format!("127.0.0.1:{port}").parse().unwrap(), "");
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut log = Vec::new();
    while !log.iter().any(|l: &String| l.contains("to=Running")) {
        assert!(Instant::now() < deadline, "never running: {log:?}");
        if let Ok(line) = lines.recv_timeout(Duration::from_millis(100)) {
            log.push(line);
        }
    }
    let running = messages(&notify, Duration::from_millis(500));
    assert!(running.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2, "{running:?}");

    // `lwrd ctl` reaches it through the control socket.
    let ctl = |args: &[&str]| crate::common::cli::ctl(&dir.join("lwrd.sock"), args);
    let (ok, out, err) = ctl(&["--json", "status"]);
    assert!(ok, "{err}");
    let status: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(status["state"], "Running", "{status}");
    let (ok, out, _) = ctl(&["status"]);
    assert!(ok && out.starts_with("Running"), "{out}");
    let (ok, _, err) = ctl(&["recover"]);
    assert!(!ok && err.contains("WrongState") && err.contains("Running"), "{err}");
    let (ok, out, err) = ctl(&["upload", "--start"]
        .iter()
        .copied()
        .chain([repo_path("config/trajectory-exp1.json").to_str().unwrap()])
        .collect::<Vec<_>>());
    assert!(ok, "{err}");
    assert!(out.contains("uploaded") && out.contains("start:"), "{out}");

    // SIGTERM: blend out, friStop, STOPPING=1, exit 0.
    // SAFETY: kill(2) on our own child's pid.
    let sent = Instant::now();
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    let took = sent.elapsed();
    log.extend(lines.iter()); // to the end of its stderr
    assert!(status.success(), "exit {status:?}; log {log:?}");
    // Within the 5 s the unit allows (TimeoutStopSec) before systemd kills it.
    let unit = std::fs::read_to_string(repo_path("systemd/lwrd.service")).unwrap();
    assert!(unit.lines().any(|l| l.trim() == "TimeoutStopSec=5s"), "the unit's stop bound");
    assert!(took < Duration::from_secs(5), "SIGTERM to exit took {took:?}; log {log:?}");
    eprintln!("SIGTERM to exit, engaged and tracking: {took:?}");
    let last = messages(&notify, Duration::from_millis(100));
    assert!(last.iter().any(|m| m.contains("STOPPING=1")), "{last:?}");
    assert!(log.iter().any(|l| l.contains("stopped after") && l.contains("Monitoring")), "{log:?}");
    assert!(!dir.join("lwrd.sock").exists(), "the socket file is removed at exit");
    assert!(dir.join("rec/lwrd-0000.mcap").exists(), "the run was recorded");
    let summary = krc.stop();
    assert_eq!(summary.state, lwrd::fri_protocol::FriState::Monitor, "friStop: {summary:?}");
    assert_eq!(summary.krc.checks, [0; 10], "{summary:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--realtime` and `--lockstep` choose the simulated KRC's clock: without `--sim` they are
/// refused before anything starts, and together they are refused by the parser.
#[test]
fn the_clock_flags_need_the_simulated_krc_and_exclude_each_other() {
    let lwrd =
        |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_lwrd")).args(args).output().unwrap();
    for flag in ["--realtime", "--lockstep"] {
        let out = lwrd(&["run", flag]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flag}: {err}");
        assert!(err.contains("choose the simulated KRC's clock: they need --sim"), "{err}");
    }
    let out = lwrd(&["run", "--sim", "--realtime", "--lockstep"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("cannot be used with"), "{err}");
}

/// `lwrd run --sim` with `[krl] program = "stanford"`: the simulated KRC in the process runs
/// the Stanford program too, at its 2 ms; `lwrd ctl` engages, sees the period, and closes
/// the program (`fri-close --wait`: the FRI session over); SIGTERM then exits 0.
#[test]
fn run_sim_plays_the_configured_krl_program_and_ctl_closes_it() {
    let dir = std::env::temp_dir().join(format!("lwrd-run-stanford-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = config(&dir, free_port());
    let hierarchy = repo_path("config/hierarchy-lwr-2ms.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(["run", "--sim", "--lockstep", "--config"])
        .arg(&config)
        .arg("--sim-config")
        .arg(repo_path("config/sim.toml"))
        .args(["--set", "krl.program=\"stanford\"", "--set", "controller.period=0.002"])
        .arg("--set")
        .arg(format!("controller.hierarchy={:?}", hierarchy.display().to_string()))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ctl = |args: &[&str]| crate::common::cli::ctl(&dir.join("lwrd.sock"), args);
    let deadline = Instant::now() + Duration::from_secs(60);
    while !dir.join("lwrd.sock").exists() {
        assert!(Instant::now() < deadline, "no socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    let (ok, _, err) = ctl(&["engage", "--wait", "--timeout", "60"]);
    assert!(ok, "{err}");
    let (ok, out, err) = ctl(&["--json", "status"]);
    assert!(ok, "{err}");
    let status: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(status["state"], "Running");
    assert_eq!(status["period"]["fri"], 0.002, "the Stanford program's friOpen(2)");
    let (ok, _, err) = ctl(&["fri-close"]);
    assert!(!ok && err.contains("Running"), "fri-close needs Monitoring or Faulted: {err}");
    let (ok, _, err) = ctl(&["disengage", "--wait", "--timeout", "60"]);
    assert!(ok, "{err}");
    let (ok, _, err) = ctl(&["fri-close", "--wait", "--timeout", "60"]);
    assert!(ok, "{err}");
    let (ok, out, err) = ctl(&["--json", "status"]);
    assert!(ok, "{err}");
    let status: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(status["state"], "Waiting", "{status}");
    assert_eq!(status["last_request"]["request"], "fri_close");
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    assert!(child.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);
}

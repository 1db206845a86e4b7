//! systemd: READY=1 / WATCHDOG=1 / STOPPING=1 arrive on a NOTIFY_SOCKET we create; the
//! Watchdog pings only while its counter advances; everything is a no-op without
//! NOTIFY_SOCKET; SIGTERM and SIGINT set the shutdown flag.
//!
//! The test changes the process environment, which is only sound while no other thread
//! reads it: it holds [`crate::alone`], and the other test of this binary does too.

use lwrd::rt::{
    ShutdownSignal, Watchdog, WatchdogTick, notify_ready, notify_status, notify_stopping,
    notify_watchdog, under_systemd, watchdog_interval,
};
use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

fn set_env(key: &str, value: &str) {
    // SAFETY: the caller holds `crate::alone()`: no other thread reads the environment.
    unsafe { std::env::set_var(key, value) };
}

fn remove_env(key: &str) {
    // SAFETY: as above.
    unsafe { std::env::remove_var(key) };
}

fn next_message(socket: &UnixDatagram) -> Option<String> {
    let mut buf = [0u8; 512];
    match socket.recv(&mut buf) {
        Ok(n) => Some(String::from_utf8_lossy(&buf[..n]).into_owned()),
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            None
        }
        Err(e) => panic!("notify socket: {e}"),
    }
}

#[test]
fn systemd_notifications_watchdog_and_shutdown_signal() {
    let _alone = crate::alone();
    // 1. Not under systemd: no-ops.
    remove_env("NOTIFY_SOCKET");
    remove_env("WATCHDOG_USEC");
    remove_env("WATCHDOG_PID");
    assert!(!under_systemd());
    assert!(!notify_ready().unwrap(), "nothing sent without NOTIFY_SOCKET");
    assert!(!notify_watchdog().unwrap());
    assert!(!notify_stopping().unwrap());
    assert!(!notify_status("idle").unwrap());
    assert_eq!(watchdog_interval(), None);
    assert!(Watchdog::from_env().is_none());

    // 2. Under a fake systemd: a datagram socket in a fresh directory.
    let dir = std::env::temp_dir().join(format!("lwrd-rt-systemd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("notify.sock");
    let systemd = UnixDatagram::bind(&path).unwrap();
    systemd.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    set_env("NOTIFY_SOCKET", path.to_str().unwrap());
    assert!(under_systemd());

    assert!(notify_ready().unwrap());
    assert_eq!(next_message(&systemd).as_deref(), Some("READY=1\n"));
    assert!(notify_status("running: 1000 cycles").unwrap());
    assert_eq!(next_message(&systemd).as_deref(), Some("STATUS=running: 1000 cycles\n"));
    assert!(notify_watchdog().unwrap());
    assert_eq!(next_message(&systemd).as_deref(), Some("WATCHDOG=1\n"));
    assert!(notify_stopping().unwrap());
    assert_eq!(next_message(&systemd).as_deref(), Some("STOPPING=1\n"));

    // 3. The watchdog interval from the environment, for this process only.
    set_env("WATCHDOG_USEC", "2000000");
    set_env("WATCHDOG_PID", &std::process::id().to_string());
    assert_eq!(watchdog_interval(), Some(Duration::from_secs(2)));
    let from_env = Watchdog::from_env().unwrap();
    assert_eq!(from_env.ping_period(), Duration::from_secs(1));
    set_env("WATCHDOG_PID", "1");
    assert_eq!(watchdog_interval(), None, "another process's watchdog");
    remove_env("WATCHDOG_PID");
    remove_env("WATCHDOG_USEC");

    // 4. The Watchdog on synthetic instants: pings every half interval while the counter
    // advances, none while it is stuck.
    systemd.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let t0 = Instant::now();
    let at = |ms: u64| t0 + Duration::from_millis(ms);
    let mut dog = Watchdog::new(Duration::from_millis(1000));
    assert_eq!(dog.tick(0, at(0)).unwrap(), WatchdogTick::Pinged, "the first tick pings");
    assert_eq!(next_message(&systemd).as_deref(), Some("WATCHDOG=1\n"));
    assert_eq!(dog.tick(100, at(100)).unwrap(), WatchdogTick::NotDue);
    assert_eq!(dog.tick(500, at(500)).unwrap(), WatchdogTick::Pinged);
    assert_eq!(next_message(&systemd).as_deref(), Some("WATCHDOG=1\n"));
    // Stuck at 500 from here on.
    assert_eq!(dog.tick(500, at(900)).unwrap(), WatchdogTick::NotDue);
    assert_eq!(
        dog.tick(500, at(1000)).unwrap(),
        WatchdogTick::Stalled { since: Duration::from_millis(500) }
    );
    assert_eq!(
        dog.tick(500, at(2500)).unwrap(),
        WatchdogTick::Stalled { since: Duration::from_millis(2000) }
    );
    assert_eq!(next_message(&systemd), None, "a stuck counter must not ping");
    assert_eq!(dog.pings(), 2);
    // It advances again: pinging resumes.
    assert_eq!(dog.tick(501, at(2600)).unwrap(), WatchdogTick::Pinged);
    assert_eq!(next_message(&systemd).as_deref(), Some("WATCHDOG=1\n"));
    assert_eq!(dog.pings(), 3);

    // 5. A NOTIFY_SOCKET nobody listens on is an error that says what was sent.
    drop(systemd);
    std::fs::remove_file(&path).unwrap();
    let error = notify_ready().unwrap_err().to_string();
    assert!(error.contains("READY=1"), "{error}");
    remove_env("NOTIFY_SOCKET");
    std::fs::remove_dir_all(&dir).unwrap();

    // 6. SIGTERM and SIGINT set the flag instead of killing the process.
    let signal = ShutdownSignal::install().unwrap();
    assert!(!signal.requested());
    // SAFETY: raise(3) delivers to this thread; the handler only stores to the flag.
    assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
    assert!(signal.requested(), "SIGTERM sets the flag");
    let flag = signal.flag();
    flag.store(false, std::sync::atomic::Ordering::SeqCst);
    // The first SIGINT only sets the flag (the second would terminate).
    assert_eq!(unsafe { libc::raise(libc::SIGINT) }, 0);
    assert!(signal.requested(), "SIGINT sets the flag");
    drop(signal);
    // Unregistered: the flag no longer moves (signal-hook keeps a no-op handler).
    flag.store(false, std::sync::atomic::Ordering::SeqCst);
    assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
    assert!(!flag.load(std::sync::atomic::Ordering::SeqCst));
}

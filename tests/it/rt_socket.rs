//! The FRI socket on loopback (127.0.0.1 only): bind to port 0, receive and answer,
//! timeout (never shorter than configured), foreign-source filtering and the lock onto the
//! session's peer, truncation, DSCP and SO_PRIORITY set or warned, the busy-poll window
//! around the expected datagram (the loop's hook called as it opens, the timeout kept), and
//! the `[fri]` section's defaults and validation.

use lwrd::rt::{FriSocket, FriSocketConfig, RecvError, RobotAddr, SendError, SocketError};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

const LOCALHOST: IpAddr = IpAddr::V4(Ipv4Addr::LOCALHOST);

fn loopback(robot: Option<RobotAddr>, timeout_ms: u64) -> FriSocket {
    let config = FriSocketConfig {
        bind: SocketAddr::new(LOCALHOST, 0),
        robot,
        receive_timeout_ms: timeout_ms,
        ..FriSocketConfig::default()
    };
    FriSocket::bind(&config).expect("bind on loopback")
}

fn peer() -> UdpSocket {
    let p = UdpSocket::bind((LOCALHOST, 0)).unwrap();
    p.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    p
}

/// Receives, skipping timeouts, for at most 5 s.
fn recv_within(socket: &mut FriSocket, buf: &mut [u8]) -> Result<lwrd::rt::Received, RecvError> {
    let start = Instant::now();
    loop {
        match socket.recv(buf) {
            Err(RecvError::Timeout) if start.elapsed() < Duration::from_secs(5) => continue,
            other => return other,
        }
    }
}

#[test]
fn receives_from_the_peer_and_answers_to_its_address() {
    let mut socket = loopback(None, 50);
    let local = socket.local_addr();
    assert_eq!(local.ip(), LOCALHOST);
    assert_ne!(local.port(), 0, "port 0 is replaced by the real one");
    eprintln!("{}", socket.report());

    let robot = peer();
    let before = Instant::now();
    robot.send_to(&[7u8; 916], local).unwrap();
    let mut buf = [0u8; 2048];
    let got = recv_within(&mut socket, &mut buf).unwrap();
    assert_eq!(got.len, 916);
    assert_eq!(got.from, robot.local_addr().unwrap());
    assert!(got.at >= before && got.at <= Instant::now());
    assert!(buf[..916].iter().all(|&b| b == 7));

    socket.send_to(&[3u8; 376], got.from).unwrap();
    let mut answer = [0u8; 1024];
    let (n, from) = robot.recv_from(&mut answer).unwrap();
    assert_eq!((n, from), (376, local));
    assert!(answer[..376].iter().all(|&b| b == 3));
}

#[test]
fn recv_times_out_when_nothing_arrives() {
    let mut socket = loopback(None, 20);
    assert_eq!(socket.report().receive_timeout_ms, 20, "{}", socket.report());
    let mut buf = [0u8; 64];
    let start = Instant::now();
    assert_eq!(socket.recv(&mut buf), Err(RecvError::Timeout));
    let waited = start.elapsed();
    // A loaded VM may add to the wait, never take from it.
    assert!(waited >= Duration::from_millis(20), "returned after {waited:?}");
    assert!(waited < Duration::from_secs(5), "returned after {waited:?}");
}

#[test]
fn a_short_receive_timeout_is_never_cut_to_the_scheduler_tick() {
    // SO_RCVTIMEO counts in scheduler ticks (4 ms at CONFIG_HZ=250): a 5 ms timeout could
    // end after a bit more than one tick. ppoll's timer waits at least the time given.
    let mut socket = loopback(None, 5);
    let mut buf = [0u8; 64];
    for _ in 0..50 {
        let start = Instant::now();
        assert_eq!(socket.recv(&mut buf), Err(RecvError::Timeout));
        let waited = start.elapsed();
        assert!(waited >= Duration::from_millis(5), "a 5 ms timeout after {waited:?}");
    }
}

#[test]
fn a_locked_socket_takes_only_its_peer_until_unlocked() {
    let robot = peer();
    let stranger = peer();
    let mut socket = loopback(None, 50);
    let local = socket.local_addr();
    let mut buf = [0u8; 64];
    robot.send_to(b"first", local).unwrap();
    let got = recv_within(&mut socket, &mut buf).unwrap();
    assert_eq!(socket.peer(), None);
    socket.lock(got.from);
    assert_eq!(socket.peer(), Some(robot.local_addr().unwrap()));
    stranger.send_to(b"spoof", local).unwrap();
    assert_eq!(
        recv_within(&mut socket, &mut buf),
        Err(RecvError::Foreign { from: stranger.local_addr().unwrap() })
    );
    robot.send_to(b"robot", local).unwrap();
    assert_eq!(recv_within(&mut socket, &mut buf).unwrap().len, 5);
    assert_eq!(socket.foreign_count(), 1);
    socket.unlock();
    stranger.send_to(b"anyone", local).unwrap();
    assert_eq!(recv_within(&mut socket, &mut buf).unwrap().len, 6);
}

#[test]
fn packets_from_other_sources_are_dropped_and_counted() {
    let robot = peer();
    let stranger = peer();
    let robot_addr = robot.local_addr().unwrap();
    let mut socket = loopback(Some(RobotAddr::Socket(robot_addr)), 50);
    let local = socket.local_addr();
    let mut buf = [0u8; 64];

    stranger.send_to(b"not the robot", local).unwrap();
    assert_eq!(
        recv_within(&mut socket, &mut buf),
        Err(RecvError::Foreign { from: stranger.local_addr().unwrap() })
    );
    assert_eq!(socket.foreign_count(), 1);

    robot.send_to(b"robot", local).unwrap();
    let got = recv_within(&mut socket, &mut buf).unwrap();
    assert_eq!((got.len, got.from), (5, robot_addr));
    assert_eq!(&buf[..5], b"robot");
    assert_eq!(socket.foreign_count(), 1);

    // An address without a port accepts any port of it.
    let mut by_ip = loopback(Some(RobotAddr::Ip(LOCALHOST)), 50);
    stranger.send_to(b"same host", by_ip.local_addr()).unwrap();
    assert_eq!(recv_within(&mut by_ip, &mut buf).unwrap().len, 9);
    assert_eq!(by_ip.foreign_count(), 0);
}

#[test]
fn a_datagram_longer_than_the_buffer_is_reported_not_cut() {
    let mut socket = loopback(None, 50);
    let robot = peer();
    robot.send_to(&[1u8; 100], socket.local_addr()).unwrap();
    let mut small = [0u8; 64];
    assert_eq!(
        recv_within(&mut socket, &mut small),
        Err(RecvError::Truncated { len: 100, capacity: 64, from: robot.local_addr().unwrap() })
    );
    assert_eq!(socket.truncated_count(), 1);
}

#[test]
fn dscp_and_priority_are_set_or_warned() {
    let config = FriSocketConfig {
        bind: SocketAddr::new(LOCALHOST, 0),
        dscp: Some(46),
        priority: Some(5),
        ..FriSocketConfig::default()
    };
    let socket = FriSocket::bind(&config).unwrap();
    let report = socket.report();
    eprintln!("{report}");
    if report.warnings.iter().any(|w| w.contains("fri.dscp")) {
        eprintln!("SKIP: IP_TOS refused here, so the DSCP read-back is not checked");
    } else {
        assert_eq!(report.dscp, Some(46), "{report}");
    }
    if report.warnings.iter().any(|w| w.contains("fri.priority")) {
        eprintln!("SKIP: SO_PRIORITY refused here");
    } else {
        assert_eq!(report.priority, Some(5), "{report}");
    }
    assert!(report.to_string().contains("accepting ANY source"));

    // A refused priority is a warning, never an error (7 needs CAP_NET_ADMIN; as root it
    // is granted).
    let high = FriSocketConfig { priority: Some(7), ..config };
    let socket = FriSocket::bind(&high).expect("a refused SO_PRIORITY does not fail the bind");
    let report = socket.report();
    assert!(
        report.priority == Some(7) || report.warnings.iter().any(|w| w.contains("SO_PRIORITY")),
        "{report}"
    );
}

#[test]
fn binding_a_port_in_use_names_the_address_and_errno() {
    let first = loopback(None, 50);
    let config = FriSocketConfig { bind: first.local_addr(), ..FriSocketConfig::default() };
    let error = FriSocket::bind(&config).unwrap_err();
    assert!(matches!(error, SocketError::Bind { .. }), "{error:?}");
    let text = error.to_string();
    assert!(text.contains(&format!("fri.bind = {}", first.local_addr())), "{text}");
    assert!(text.contains("EADDRINUSE"), "{text}");
}

#[test]
fn sending_to_an_unreachable_family_is_an_error_value() {
    let socket = loopback(None, 50);
    let to: SocketAddr = "[::1]:9".parse().unwrap();
    let error = socket.send_to(b"x", to).unwrap_err();
    assert!(matches!(error, SendError::Io { .. }), "{error:?}");
    assert!(error.to_string().contains("[::1]:9"));
}

#[test]
fn robot_addresses_match_by_ip_or_by_ip_and_port() {
    let a: SocketAddr = "192.168.0.20:49938".parse().unwrap();
    let b: SocketAddr = "192.168.0.20:50000".parse().unwrap();
    let c: SocketAddr = "192.168.0.21:49938".parse().unwrap();
    let mapped: SocketAddr = "[::ffff:192.168.0.20]:49938".parse().unwrap();
    let by_ip: RobotAddr = "192.168.0.20".parse().unwrap();
    let by_socket: RobotAddr = "192.168.0.20:49938".parse().unwrap();
    assert_eq!(by_ip, RobotAddr::Ip("192.168.0.20".parse().unwrap()));
    assert_eq!(by_socket, RobotAddr::Socket(a));
    assert!(by_ip.accepts(a) && by_ip.accepts(b) && !by_ip.accepts(c) && by_ip.accepts(mapped));
    assert!(by_socket.accepts(a) && !by_socket.accepts(b) && !by_socket.accepts(c));
    assert!(by_socket.accepts(mapped));
    let v6: RobotAddr = "[fe80::1]:49938".parse().unwrap();
    assert_eq!(v6.to_string(), "[fe80::1]:49938");
    let bad = "robot.local".parse::<RobotAddr>().unwrap_err();
    assert!(bad.contains("fri.robot = \"robot.local\""), "{bad}");
}

#[test]
fn fri_section_defaults_parse_and_validation_names_key_and_value() {
    let config = FriSocketConfig::default();
    assert_eq!(config.bind, "0.0.0.0:49938".parse().unwrap());
    assert_eq!(config.robot, None);
    assert_eq!(config.receive_timeout_ms, 5);
    assert_eq!(config.dscp, Some(46));
    assert_eq!(config.priority, None);
    config.validate().unwrap();

    #[derive(serde::Deserialize)]
    struct File {
        fri: FriSocketConfig,
    }
    let file: File = toml::from_str(
        "[fri]\nbind = \"0.0.0.0:49939\"\nrobot = \"192.168.0.20\"\nreceive_timeout_ms = 3\n\
         dscp = 0\npriority = 6\n",
    )
    .unwrap();
    assert_eq!(file.fri.bind.port(), 49939);
    assert_eq!(file.fri.robot, Some(RobotAddr::Ip("192.168.0.20".parse().unwrap())));
    assert_eq!(
        (file.fri.receive_timeout_ms, file.fri.dscp, file.fri.priority),
        (3, Some(0), Some(6))
    );
    let empty: File = toml::from_str("[fri]\n").unwrap();
    assert_eq!(empty.fri, FriSocketConfig::default());
    let bad_robot = toml::from_str::<File>("[fri]\nrobot = \"krc\"\n").err().unwrap().to_string();
    assert!(bad_robot.contains("fri.robot = \"krc\""), "{bad_robot}");
    let unknown = toml::from_str::<File>("[fri]\nport = 1\n").err().unwrap().to_string();
    assert!(unknown.contains("port"), "{unknown}");

    assert_eq!(config.busy_poll_us, 100);
    FriSocketConfig { busy_poll_us: 850, ..config.clone() }.validate().unwrap();
    let cases: [(FriSocketConfig, &str); 7] = [
        (
            FriSocketConfig { busy_poll_us: 851, ..config.clone() },
            "fri.busy_poll_us = 851: must be in 0..=850 [µs]",
        ),
        (
            FriSocketConfig { receive_timeout_ms: 0, ..config.clone() },
            "fri.receive_timeout_ms = 0: must be in 1..=1000",
        ),
        (
            FriSocketConfig { receive_timeout_ms: 5000, ..config.clone() },
            "fri.receive_timeout_ms = 5000",
        ),
        (FriSocketConfig { dscp: Some(64), ..config.clone() }, "fri.dscp = 64: must be in 0..=63"),
        (
            FriSocketConfig { robot: Some("::1".parse().unwrap()), ..config.clone() },
            "fri.robot = ::1: an IPv6 robot address can never reach the IPv4 socket",
        ),
        (
            FriSocketConfig { robot: Some("0.0.0.0".parse().unwrap()), ..config.clone() },
            "fri.robot = 0.0.0.0: must be the robot's address",
        ),
        (
            FriSocketConfig { robot: Some("10.0.0.1:0".parse().unwrap()), ..config.clone() },
            "fri.robot = 10.0.0.1:0: port 0 never sends",
        ),
    ];
    for (bad, message) in cases {
        let error = bad.validate().unwrap_err().to_string();
        assert!(error.starts_with(message), "{error:?} should start with {message:?}");
        let bind = FriSocket::bind(&bad).unwrap_err();
        assert!(matches!(bind, SocketError::Config(_)), "{bind:?}");
    }
}

fn busy_polling(timeout_ms: u64, busy_poll_us: u64) -> FriSocket {
    let config = FriSocketConfig {
        bind: SocketAddr::new(LOCALHOST, 0),
        receive_timeout_ms: timeout_ms,
        busy_poll_us,
        ..FriSocketConfig::default()
    };
    FriSocket::bind(&config).expect("bind on loopback")
}

/// The hook runs as the window opens (never before it) and again every 20 µs of the poll up
/// to 20 µs before the expected datagram (so at most 12 times in a 250 µs window), and the
/// poll then takes the datagram. On a
/// loaded machine the thread can wake past the datagram (it is then taken at once, without
/// the hook, as in the loop); so every attempt is checked, and one of up to twenty must have
/// seen the window open before the datagram came.
#[test]
fn busy_polling_calls_the_hook_as_the_window_opens_and_takes_the_datagram() {
    let mut socket = busy_polling(1000, 250);
    let local = socket.local_addr();
    let robot = std::sync::Arc::new(peer());
    let mut buf = [0u8; 64];
    let mut seen = 0;
    let interval = Duration::from_micros(20);
    for _ in 0..20 {
        // Expected in 20 ms, sent in 20 ms: the wait sleeps to 250 µs before, the hook runs
        // there and every 20 µs up to 20 µs before, then the poll takes the datagram.
        let expected = Instant::now() + Duration::from_millis(20);
        let sender = std::thread::spawn({
            let robot = robot.clone();
            move || {
                std::thread::sleep(expected.saturating_duration_since(Instant::now()));
                robot.send_to(b"measurement", local).unwrap();
            }
        });
        socket.expect(expected);
        let mut opened = Vec::new();
        let got = socket.recv_with(&mut buf, || opened.push(Instant::now())).unwrap();
        sender.join().unwrap();
        assert_eq!(&buf[..got.len], b"measurement");
        // At most one at the opening and one per 20 µs of the window's 230 µs before it.
        assert!(opened.len() <= 1 + 230 / 20, "the hook ran {} times", opened.len());
        if let Some(&first) = opened.first() {
            let window = expected - Duration::from_micros(250);
            assert!(first >= window, "the hook ran {:?} before the window", window - first);
            for w in opened.windows(2) {
                assert!(w[1] - w[0] >= interval, "two runs {:?} apart", w[1] - w[0]);
            }
            assert!(
                got.at >= *opened.last().unwrap(),
                "the datagram was taken before the hook ran"
            );
            seen += 1;
            break;
        }
    }
    assert_eq!(seen, 1, "in twenty attempts the window never opened before the datagram");
}

/// A window wider than the wait before it (800 µs, the datagram expected in 500 µs) is open
/// as the wait begins: the wait never sleeps, the hook runs at once and then at least 20 µs
/// apart, and the poll takes the datagram. As above, one of up to twenty
/// attempts must have run the hook before the datagram came.
#[test]
fn a_window_open_as_the_wait_begins_calls_the_hook_at_once() {
    let mut socket = busy_polling(1000, 800);
    let local = socket.local_addr();
    let robot = std::sync::Arc::new(peer());
    let mut buf = [0u8; 64];
    let interval = Duration::from_micros(20);
    let mut seen = 0;
    for _ in 0..20 {
        let expected = Instant::now() + Duration::from_micros(500);
        let sender = std::thread::spawn({
            let robot = robot.clone();
            move || {
                while Instant::now() < expected {
                    std::hint::spin_loop();
                }
                robot.send_to(b"measurement", local).unwrap();
            }
        });
        socket.expect(expected);
        let start = Instant::now();
        let mut opened = Vec::new();
        let got = socket.recv_with(&mut buf, || opened.push(Instant::now())).unwrap();
        sender.join().unwrap();
        assert_eq!(&buf[..got.len], b"measurement");
        assert!(opened.len() <= 1 + 480 / 20, "the hook ran {} times", opened.len());
        for w in opened.windows(2) {
            assert!(w[1] - w[0] >= interval, "two runs {:?} apart", w[1] - w[0]);
        }
        if let Some(&last) = opened.last() {
            assert!(got.at >= last, "the datagram was taken before the hook ran");
        }
        // An attempt counts where the wait began well before the datagram, the datagram came
        // on time, and the hook ran within 100 µs of the wait's start.
        if start + Duration::from_micros(200) <= expected
            && got.at >= expected
            && opened.first().is_some_and(|&first| first <= start + Duration::from_micros(100))
        {
            seen += 1;
            break;
        }
    }
    assert_eq!(seen, 1, "in twenty attempts the hook never ran at once");
}

#[test]
fn a_datagram_before_the_window_is_taken_at_once_without_the_hook() {
    let mut socket = busy_polling(1000, 100);
    let robot = peer();
    let mut buf = [0u8; 64];
    robot.send_to(b"early", socket.local_addr()).unwrap();
    socket.expect(Instant::now() + Duration::from_millis(500));
    let start = Instant::now();
    let got = socket.recv_with(&mut buf, || panic!("the hook ran before the window")).unwrap();
    assert_eq!(&buf[..got.len], b"early");
    assert!(start.elapsed() < Duration::from_millis(400), "waited {:?}", start.elapsed());
}

#[test]
fn busy_polling_keeps_the_receive_timeout_and_an_expectation_lasts_one_recv() {
    let mut socket = busy_polling(20, 250);
    let mut buf = [0u8; 64];
    // Expected inside the timeout, nothing comes: the hook as the window opens and every
    // 20 µs up to 20 µs before the expected time, then Timeout after the whole 20 ms,
    // never before. A thread that wakes later than that (a host that holds it up for
    // milliseconds, as CI's VMs do) runs no hook, so up to twenty attempts for one that
    // woke in time; the bounds hold in every attempt.
    let mut ran = false;
    for _ in 0..20 {
        let start = Instant::now();
        socket.expect(start + Duration::from_millis(5));
        let mut hooks = 0;
        assert_eq!(socket.recv_with(&mut buf, || hooks += 1), Err(RecvError::Timeout));
        let waited = start.elapsed();
        assert!(hooks <= 1 + 230 / 20, "the hook ran {hooks} times");
        assert!(waited >= Duration::from_millis(20), "returned after {waited:?}");
        assert!(waited < Duration::from_secs(5), "returned after {waited:?}");
        if hooks > 0 {
            ran = true;
            break;
        }
    }
    assert!(ran, "in twenty attempts the hook never ran");
    // The expectation was taken by that recv: the next one only waits.
    assert_eq!(
        socket.recv_with(&mut buf, || panic!("no expectation, no window")),
        Err(RecvError::Timeout)
    );
    // Expected in the past, or past the timeout: no window inside the wait.
    socket.expect(Instant::now() - Duration::from_millis(3));
    assert_eq!(socket.recv_with(&mut buf, || panic!("a past window")), Err(RecvError::Timeout));
    socket.expect(Instant::now() + Duration::from_secs(3));
    let start = Instant::now();
    assert_eq!(
        socket.recv_with(&mut buf, || panic!("a window past the timeout")),
        Err(RecvError::Timeout)
    );
    assert!(start.elapsed() >= Duration::from_millis(20));
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "waited for the expectation, not the timeout"
    );
}

#[test]
fn without_a_window_the_hook_never_runs() {
    let mut socket = busy_polling(10, 0);
    let mut buf = [0u8; 64];
    socket.expect(Instant::now() + Duration::from_millis(2));
    assert_eq!(socket.recv_with(&mut buf, || panic!("busy_poll_us = 0")), Err(RecvError::Timeout));
    assert_eq!(socket.report().busy_poll_us, 0);
    assert!(!socket.report().to_string().contains("busy-poll"));
    let polling = busy_polling(10, 100);
    assert!(polling.report().to_string().contains("busy-poll ±100 µs"), "{}", polling.report());
}

//! The daemon's configuration: the shipped file builds a session; every bad value is refused
//! with its key and value.

use crate::common::repo_path;
use lwrd::app::config::Config;
use std::path::PathBuf;

/// Writes `body` next to the shipped files (so relative paths resolve) and builds it.
fn build(name: &str, body: &str) -> Result<(), String> {
    let path: PathBuf =
        repo_path("config").join(format!(".test-{name}-{}.toml", std::process::id()));
    std::fs::write(&path, body).unwrap();
    let result = Config::load(&path, &[])
        .map_err(|e| e.to_string())
        .and_then(|c| c.daemon.build().map(|_| ()).map_err(|e| e.to_string()));
    std::fs::remove_file(&path).ok();
    result
}

const BASE: &str = "[controller]\nhierarchy = \"hierarchy-lwr.toml\"\n";

#[test]
fn the_shipped_configuration_builds() {
    let config = crate::common::shipped().daemon;
    let (model, session) = config.build().unwrap();
    assert_eq!(model.name(), "kuka_lwr4plus");
    assert_eq!(model.armature()[0], 0.01);
    assert_eq!(session.state(), lwrd::daemon::State::Waiting);
    // Without [model] the hierarchy's model is used; the other defaults fill in.
    build("minimal", BASE).unwrap();
}

#[test]
fn bad_values_are_refused_with_their_key() {
    let cases = [
        (
            "law",
            "law = \"pid\"",
            "controller.law = \"pid\": use hierarchical or feedback-linearisation",
        ),
        ("case", "case = 3", "controller.case = 3: use 1 or 2"),
        (
            "cutoff",
            "velocity_cutoff_hz = -5.0",
            "controller.velocity_cutoff_hz = -5.0: must be 0 (off) or a frequency in (0, 500] [Hz] \
             (the Nyquist frequency of controller.period)",
        ),
        (
            "pivot",
            "min_pivot = -1.0",
            "controller.min_pivot = -1.0: must be in [0, 0.1] (a dimensionless ratio)",
        ),
        (
            "pivot-high",
            "min_pivot = 0.5",
            "controller.min_pivot = 0.5: must be in [0, 0.1] (a dimensionless ratio)",
        ),
        (
            "singularity",
            "singularity = \"ignore\"",
            "controller.singularity = \"ignore\": use fault or damped",
        ),
        ("period", "period = 0.0", "controller.period = 0.0: a control period in [1e-4, 0.1] s"),
        ("margin", "gain_margin = 0.5", "controller.gain_margin = 0.5: a factor in [1, 100]"),
        (
            "poses",
            "gain_check_poses = 0",
            "controller.gain_check_poses = 0: from 1 to 100000 poses",
        ),
    ];
    for (name, line, message) in cases {
        assert_eq!(build(name, &format!("{BASE}{line}\n")).unwrap_err(), message);
    }
    let safety = [
        (
            "fraction",
            "torque_limit_fraction = 1.5",
            "safety.torque_limit_fraction = 1.5: must be in (0, 1]",
        ),
        (
            "bounds",
            "task_error_bound = [0.1, 0.2]",
            "safety.task_error_bound = [0.1, 0.2]: give one bound per level (3) or none",
        ),
        (
            "quality",
            "min_quality = \"great\"",
            "safety.min_quality = \"great\": use unacceptable, bad, ok or perfect",
        ),
        ("brake", "brake_time = 0.0", "safety.brake_time = 0.0: must be in (0, 10] [s]"),
    ];
    for (name, line, message) in safety {
        assert_eq!(build(name, &format!("{BASE}[safety]\n{line}\n")).unwrap_err(), message);
    }
    let err = build("program", &format!("{BASE}[krl]\nprogram = \"kuka\"\n")).unwrap_err();
    assert!(err.contains("unknown variant `kuka`") && err.contains("lwrd"), "{err}");
    for (key, v) in [
        ("silence_timeout", "0.001"),
        ("silence_timeout", "61.0"),
        ("start_timeout", "0.0"),
        ("start_timeout", "1e308"),
    ] {
        let err = build(key, &format!("{BASE}[session]\n{key} = {v}\n")).unwrap_err();
        assert!(err.starts_with(&format!("session.{key} = ")), "{err}");
        assert!(err.contains("must be in"), "{err}");
    }
    // Every number has an upper bound as well as a lower one.
    for (section, key, v, bound) in [
        ("session", "blend_time", "1e308", "(0, 10] [s]"),
        ("safety", "brake_time", "11.0", "(0, 10] [s]"),
        ("safety", "brake_damping", "25.0", "(0, 20] [N·m·s/rad]"),
        ("safety", "torque_rate_limit", "1e308", "(0, 1000000] [N·m/s]"),
        ("safety", "position_margin", "1e308", "[0, 1] [rad]"),
        ("safety", "position_margin", "-0.1", "[0, 1] [rad]"),
    ] {
        let err = build(key, &format!("{BASE}[{section}]\n{key} = {v}\n")).unwrap_err();
        assert!(err.starts_with(&format!("{section}.{key} = ")), "{err}");
        assert!(err.ends_with(&format!("must be in {bound}")), "{err}");
    }
    let err = build("cutoff-high", &format!("{BASE}velocity_cutoff_hz = 501.0\n")).unwrap_err();
    assert!(err.starts_with("controller.velocity_cutoff_hz = 501.0: "), "{err}");
    let err = build("unknown", &format!("{BASE}[safety]\nmax_mised = 3\n")).unwrap_err();
    assert!(err.contains("unknown field `max_mised`"), "{err}");
    let err = build("hierarchy", "[controller]\nhierarchy = \"nothing.toml\"\n").unwrap_err();
    assert!(err.starts_with("hierarchy = "), "{err}");
}

#[test]
fn an_unknown_section_is_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("lwrd-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[controller]\nhierarchy = \"x.toml\"\n[safty]\nmax_missed = 3\n")
        .unwrap();
    let e = Config::load(&path, &[]).unwrap_err().to_string();
    assert!(e.contains("unknown section [safty]") && e.contains("safety"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A busy-poll window over 250 µs on an RT thread that is not pinned to an isolated core:
/// refused where real time is required, the error naming the key, the value and the CPUs;
/// a warning in the RT report where it is not, and the daemon runs.
#[test]
fn a_wide_busy_poll_window_wants_an_isolated_core() {
    let mut config = crate::common::shipped().daemon;
    config.fri.bind = "127.0.0.1:0".parse().unwrap();
    config.fri.robot = Some("127.0.0.1".parse().unwrap());
    config.fri.busy_poll_us = 800;
    config.rt.cpu = None;
    config.rt.require_rt = true;
    let err = lwrd::daemon::Daemon::spawn(&config).unwrap_err().to_string();
    assert!(err.starts_with("fri.busy_poll_us = 800: a window over 250 µs"), "{err}");
    assert!(err.contains("rt.cpu = <unset>") && err.contains("rt.require_rt = true"), "{err}");

    config.rt.require_rt = false;
    let daemon = lwrd::daemon::Daemon::spawn(&config).expect("runs without require_rt");
    let warnings = &daemon.rt_report().warnings;
    assert!(
        warnings.iter().any(|w| w.starts_with("fri.busy_poll_us = 800: a window over 250 µs")
            && w.contains("continuing because rt.require_rt = false")),
        "{warnings:?}"
    );
    daemon.shutdown().unwrap();

    // 250 µs is a window a shared CPU takes: no warning about it.
    config.fri.busy_poll_us = 250;
    let daemon = lwrd::daemon::Daemon::spawn(&config).expect("runs");
    let warnings = &daemon.rt_report().warnings;
    assert!(!warnings.iter().any(|w| w.contains("busy_poll_us")), "{warnings:?}");
    daemon.shutdown().unwrap();
}

#[test]
fn require_rt_refuses_to_start_without_the_robots_address() {
    let mut config = crate::common::shipped().daemon;
    config.fri.bind = "127.0.0.1:0".parse().unwrap();
    config.rt.require_rt = true;
    config.fri.robot = None;
    let err = lwrd::daemon::Daemon::spawn(&config).unwrap_err().to_string();
    assert!(err.starts_with("fri.robot = ") && err.contains("rt.require_rt = true"), "{err}");
}

/// `fri.peer = "lockstep"`: refused where real time is required (the robot PC), naming the
/// key; elsewhere the socket's receive timeout is the longest one, 1000 ms, whatever
/// `fri.receive_timeout_ms` says, and the report says why. An unknown peer is a TOML error
/// naming the value.
#[test]
fn a_lockstep_peer_is_judged_over_a_second_and_refused_on_the_robot_pc() {
    let mut config = crate::common::shipped().daemon;
    config.fri.bind = "127.0.0.1:0".parse().unwrap();
    config.fri.robot = Some("127.0.0.1".parse().unwrap());
    config.fri.peer = lwrd::rt::FriPeer::Lockstep;
    config.rt.require_rt = true;
    let err = lwrd::daemon::Daemon::spawn(&config).unwrap_err().to_string();
    assert!(err.starts_with("fri.peer = \"lockstep\": ") && err.contains("require_rt"), "{err}");

    config.rt.require_rt = false;
    config.rt.lock_memory = false;
    config.fri.receive_timeout_ms = 5;
    let socket = lwrd::rt::FriSocket::bind(&config.fri).unwrap();
    assert_eq!(socket.report().receive_timeout_ms, 1000);
    assert!(socket.report().to_string().contains("1000 ms (a lockstep simulated KRC)"));
    config.fri.peer = lwrd::rt::FriPeer::Krc;
    let socket = lwrd::rt::FriSocket::bind(&config.fri).unwrap();
    assert_eq!(socket.report().receive_timeout_ms, 5);

    let file = repo_path("config/lwrd.toml");
    let sets = ["fri.peer = \"paced\"".to_owned()];
    let err = lwrd::app::config::Config::load(&file, &sets).map(|_| ()).unwrap_err().to_string();
    assert!(err.contains("paced") && err.contains("krc") && err.contains("lockstep"), "{err}");
}

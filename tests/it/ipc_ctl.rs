//! `lwrd ctl … --wait` against a running daemon and the simulated KRC (lockstep): `engage
//! --wait` returns once the session runs, `disengage --wait` once it monitors again; against
//! a KRC that never grants `friStart` the wait ends non-zero on its timeout naming the state
//! it was in; `upload --start` while the session is still starting waits for `Running`
//! instead of failing.

use crate::common::cli::ctl;
use crate::common::repo_path;
use crate::common::rig::{Rig, wait_state};
use std::time::Duration;

#[test]
fn engage_and_disengage_wait_for_their_state() {
    let rig = Rig::new("ctl-wait", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let (ok, out, err) = ctl(&rig.path(), &["engage", "--wait", "--timeout", "120"]);
    assert!(ok, "{out}{err}");
    assert!(out.lines().last().unwrap().starts_with("Running"), "{out}");
    assert_eq!(c.call("status", None).unwrap()["state"], "Running");
    let (ok, out, err) = ctl(&rig.path(), &["disengage", "--wait", "--timeout", "120"]);
    assert!(ok, "{out}{err}");
    assert!(out.lines().last().unwrap().starts_with("Monitoring"), "{out}");
    // A refused request ends at once, non-zero, with the daemon's reason.
    let (ok, _, err) = ctl(&rig.path(), &["recover", "--wait"]);
    assert!(!ok && err.contains("WrongState") && err.contains("Monitoring"), "{err}");
    let (ok, _, err) = ctl(&rig.path(), &["engage", "--wait", "--timeout", "1e308"]);
    assert!(!ok && err.contains("--timeout"), "{err}");
    // A refused CSV file: the line and column of the cell (q3 beyond lwr_e1_joint's limit).
    let bad = rig.dir.join("bad.csv");
    std::fs::write(&bad, "t,q1,q2,q3,q4,q5,q6,q7\n0,-0.7,-0.554,9,1.45,-0.24,-1.1,0.4\n").unwrap();
    let (ok, _, err) = ctl(&rig.path(), &["upload", bad.to_str().unwrap()]);
    assert!(!ok && err.contains("joint_limit: "), "{err}");
    // The daemon's `line 2, column q3`, with the file named as editors do: `bad.csv:2:`.
    assert!(err.contains(&format!("{}:2: column q3", bad.display())), "{err}");
    assert!(err.contains("column q3: joint lwr_e1_joint at 9 rad"), "{err}");
    assert!(err.contains("(at params.csv)"), "{err}");
}

#[test]
fn a_krc_that_never_grants_the_start_ends_the_wait() {
    // friStart only after 10^9 perfect cycles: never, in this test. The session's own
    // start timeout at its longest (600 s of robot time) outlasts the client's 2 s.
    let rig = Rig::with_krc(
        "ctl-never",
        |c| c.daemon.session.start_timeout = 600.0,
        &["krc.handshake.start_cycles=1000000000"],
    );
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let (ok, out, err) = ctl(&rig.path(), &["engage", "--wait", "--timeout", "2"]);
    assert!(!ok, "{out}");
    assert!(err.contains("Running not reached within 2 s") && err.contains("Starting"), "{err}");
    let (ok, out, err) = ctl(
        &rig.path(),
        &[
            "upload",
            "--start",
            "--timeout",
            "1",
            repo_path("config/trajectory-exp1.json").to_str().unwrap(),
        ],
    );
    assert!(!ok && out.contains("uploaded"), "{out}");
    assert!(err.contains("Running not reached within 1 s"), "{err}");
}

#[test]
fn the_sessions_start_timeout_ends_the_wait_with_its_reason() {
    // The KRC never grants friStart; the session gives up after 1 s of robot time and the
    // client hears why.
    let rig = Rig::with_krc(
        "ctl-start-timeout",
        |c| c.daemon.session.start_timeout = 1.0,
        &["krc.handshake.start_cycles=1000000000"],
    );
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let (ok, out, err) = ctl(&rig.path(), &["engage", "--wait", "--timeout", "120"]);
    assert!(!ok, "{out}");
    assert!(err.contains("went to Monitoring, not Running (cancelled: "), "{err}");
    assert!(err.contains("start_timeout"), "{err}");
}

#[test]
fn upload_start_while_starting_waits_for_running() {
    // friStart after 3 s of perfect cycles: long enough to catch the session in Starting.
    let rig = Rig::with_krc("ctl-starting", |_| {}, &["krc.handshake.start_cycles=3000"]);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    lwrd::ipc::ctl::wait_until(&mut c, "Starting", Duration::from_secs(60), false, |s| {
        s["state"] == "Starting"
    })
    .unwrap();
    let file = repo_path("config/trajectory-exp1.json");
    let (ok, out, err) =
        ctl(&rig.path(), &["upload", "--start", "--timeout", "120", file.to_str().unwrap()]);
    assert!(ok, "{out}{err}");
    assert!(out.contains("uploaded") && out.contains("start:"), "{out}");
    // The start is answered once handed to the RT thread; the status (published every
    // 10 ms) shows it soon after.
    let s =
        lwrd::ipc::ctl::wait_until(&mut c, "the trajectory", Duration::from_secs(60), false, |s| {
            !s["trajectory"].is_null()
        })
        .unwrap();
    assert_eq!(s["state"], "Running", "{s}");
}

//! The hub stays live while a heavy request is worked on, and meanwhile another client's
//! `status` is answered at once — the same loop that answers it publishes the status and
//! feeds the systemd watchdog:
//! - an upload of 10 000 waypoints over 3600 s (its plan checked every millisecond, 3.6
//!   million steps) is built by the planner thread (the hub used to build it itself);
//! - the sampled-data check of a `set_gains` over 20 000 poses of the workspace (seconds)
//!   runs on the planner (the hub used to run it itself);
//! - a `record` that stops a recording whose queue holds seconds of records for a slow
//!   disk: the planner finishes the file (the hub used to wait for the disk).
//!
//! Liveness checks with a generous bound, not benchmarks.

use crate::common::rig::{Rig, wait_state};
use lwrd::ipc::Client;
use lwrd::record::RecordConfig;
use serde_json::{Value, json};
use std::sync::mpsc;
use std::time::{Duration, Instant};

#[test]
fn status_is_answered_while_a_big_plan_is_built() {
    let rig = Rig::new("liveness", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    // Level 1 (TCP translation) wanders by a centimetre; the other two hold.
    let waypoints: Vec<_> = (0..10_000)
        .map(|k| {
            let t = k as f64 * 3600.0 / 9999.0;
            let d = if k == 0 || k == 9999 { 0.0 } else { 0.01 * (k as f64).sin() };
            json!({"t": t, "x": [0.45 + d, -0.25, 0.6]})
        })
        .collect();
    let doc = json!({"version": 1, "levels": [
        {"waypoints": waypoints}, {"hold": true}, {"hold": true}
    ]});
    let mut uploader = rig.client();
    let (result, took, answered, slowest) =
        poll_while(&mut c, move || uploader.call("upload", Some(json!({"trajectory": doc}))));
    let summary = &result.expect("the upload is valid")["summary"];
    assert!((summary["duration"].as_f64().unwrap() - 3600.0).abs() < 1e-9, "{summary}");
    eprintln!(
        "upload built in {:?}; {answered} status answers meanwhile, the slowest {slowest:?}",
        took
    );
    assert!(slowest < Duration::from_millis(200), "a status took {slowest:?} during the build");
}

/// Runs `request` on a thread of its own and asks `c` for the status every 5 ms until it is
/// answered: its result, how long it took, how many statuses were answered meanwhile and
/// the slowest of them.
fn poll_while<T: Send + 'static>(
    c: &mut Client,
    request: impl FnOnce() -> T + Send + 'static,
) -> (T, Duration, usize, Duration) {
    let (tx, done) = mpsc::channel();
    let started = Instant::now();
    std::thread::spawn(move || {
        let _ = tx.send(request());
    });
    let (mut slowest, mut answered) = (Duration::ZERO, 0);
    loop {
        if let Ok(result) = done.try_recv() {
            return (result, started.elapsed(), answered, slowest);
        }
        assert!(started.elapsed() < Duration::from_secs(600), "the request never finished");
        let t = Instant::now();
        assert!(c.call("status", None).unwrap()["state"].is_string());
        slowest = slowest.max(t.elapsed());
        answered += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn status_is_answered_while_new_gains_are_checked() {
    let rig = Rig::new("liveness-gains", |c| c.daemon.controller.gain_check_poses = 20_000);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let mut setter = rig.client();
    let (result, took, answered, slowest) = poll_while(&mut c, move || {
        setter.call("set_gains", Some(json!({"levels": [{"level": 1, "stiffness": 2000.0}]})))
    });
    let answer = result.expect("the gains are in bounds and pass the check");
    assert_eq!(answer["gain_check"]["poses"], 20_000, "{answer}");
    assert!(answer["gains"].to_string().contains("2000"), "{answer}");
    eprintln!(
        "gains checked in {took:?}; {answered} status answers meanwhile, slowest {slowest:?}"
    );
    assert!(slowest < Duration::from_millis(200), "a status took {slowest:?} during the check");
}

#[test]
fn status_is_answered_while_a_recording_is_finished() {
    // A disk that writes 500 records a second under a loop that makes 1000: the queue
    // (2000 records) fills within seconds and stays full (the rest is dropped and counted).
    let record = RecordConfig { queue_records: 2000, write_delay_us: 2000, ..Default::default() };
    let rig = Rig::recording("liveness-record", |_| {}, record);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    // A record dropped by the recorder: its queue is full.
    let dropped = |c: &mut Client| -> u64 {
        let s = c.call("status", None).unwrap();
        s["recording"]["progress"]["counts"]["records_dropped"].as_u64().unwrap()
    };
    let waited = Instant::now();
    while dropped(&mut c) == 0 {
        assert!(waited.elapsed() < Duration::from_secs(120), "the recorder's queue never filled");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut stopper = rig.client();
    let (result, took, answered, slowest) =
        poll_while(&mut c, move || stopper.call("record", Some(json!({"enabled": false}))));
    let answer: Value = result.expect("the recording stops");
    assert_eq!(answer["recording"], false, "{answer}");
    assert!(answer["finished"].as_array().is_some_and(|f| !f.is_empty()), "{answer}");
    eprintln!(
        "recording finished in {took:?}; {answered} status answers meanwhile, slowest {slowest:?}"
    );
    // The queue alone is ~4 s of writing: the hub would have answered nobody meanwhile.
    assert!(took > Duration::from_secs(1), "the finish took only {took:?}: nothing to wait for");
    assert!(slowest < Duration::from_millis(200), "a status took {slowest:?} during the finish");
}

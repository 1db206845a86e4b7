//! The socket's `record` method: a new recording replaces the running one only once it is
//! open (one that cannot be opened changes nothing), and the directory a request names is
//! absolute, or relative to the configured `record.directory` and never above it.

use crate::common::rig::{Rig, code, wait_state};
use lwrd::ipc::protocol::ErrorCode;
use lwrd::record::RecordConfig;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[test]
fn a_recording_that_cannot_be_opened_leaves_the_running_one() {
    let rig = Rig::recording("liveness-reopen", |_| {}, RecordConfig::default());
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let before = c.call("status", None).unwrap()["recording"].clone();
    assert_eq!(before["on"], true, "{before}");
    // A directory below a plain file cannot be made.
    let file = rig.dir.join("plain-file");
    std::fs::write(&file, "not a directory").unwrap();
    let bad = file.join("records");
    let (e, _, m) =
        code(c.call("record", Some(json!({"enabled": true, "directory": bad}))).unwrap_err());
    assert!(e == ErrorCode::RecordingFailed && m.contains("plain-file"), "{e:?}: {m}");
    let after = c.call("status", None).unwrap()["recording"].clone();
    assert_eq!(after["on"], true, "the running recording stopped: {after}");
    assert_eq!(after["directory"], before["directory"], "the directory changed: {after}");
    let written = |s: &Value| s["progress"]["counts"]["records_written"].as_u64().unwrap();
    let waited = Instant::now();
    while written(&c.call("status", None).unwrap()["recording"]) <= written(&after) {
        assert!(waited.elapsed() < Duration::from_secs(60), "the recording stopped writing");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_relative_directory_is_below_the_configured_one_and_never_above_it() {
    let rig = Rig::recording("record-dirs", |_| {}, RecordConfig::default());
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let base =
        PathBuf::from(c.call("status", None).unwrap()["recording"]["directory"].as_str().unwrap());
    assert_eq!(base, rig.dir.join("records"));
    // Relative: below the configured directory.
    let a = c.call("record", Some(json!({"enabled": true, "directory": "run-2/a"}))).unwrap();
    assert_eq!(PathBuf::from(a["directory"].as_str().unwrap()), base.join("run-2/a"), "{a}");
    assert!(a["finished"].as_array().is_some_and(|f| f.len() == 1), "{a}");
    // Relative again: against the configured directory, not the current one.
    let b = c.call("record", Some(json!({"enabled": true, "directory": "b"}))).unwrap();
    assert_eq!(PathBuf::from(b["directory"].as_str().unwrap()), base.join("b"), "{b}");
    // Upwards: refused, naming the field; the recording goes on where it was.
    for bad in ["../escaped", "b/../../escaped", ""] {
        let (e, field, m) =
            code(c.call("record", Some(json!({"enabled": true, "directory": bad}))).unwrap_err());
        assert_eq!(
            (e, field.as_deref()),
            (ErrorCode::InvalidParams, Some("params.directory")),
            "{m}"
        );
        let now = c.call("status", None).unwrap()["recording"].clone();
        assert_eq!(now["on"], true, "{now}");
        assert_eq!(PathBuf::from(now["directory"].as_str().unwrap()), base.join("b"), "{now}");
    }
    assert!(!rig.dir.join("escaped").exists());
    // Absolute: as it is.
    let elsewhere = rig.dir.join("elsewhere");
    let d = c.call("record", Some(json!({"enabled": true, "directory": elsewhere}))).unwrap();
    assert_eq!(PathBuf::from(d["directory"].as_str().unwrap()), elsewhere, "{d}");
    let off = c.call("record", Some(json!({"enabled": false}))).unwrap();
    let files: Vec<PathBuf> = off["finished"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| PathBuf::from(f.as_str().unwrap()))
        .collect();
    assert!(files.iter().all(|f| f.starts_with(&elsewhere) && f.is_file()), "{files:?}");
}

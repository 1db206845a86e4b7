//! Teach and replay on the control socket against the simulated robot (lockstep, loopback):
//! scheduled joint torques on the plant stand in for the operator's hand. Held, the arm
//! barely gives way to a push; taught, the same push moves it by a clear amount; the taught
//! motion comes back as a trajectory that validates, uploads and replays within its path;
//! leaving teach holds the arm where it was left, without a jump. Bad parameters and the
//! wrong state are refused, naming the field, changing nothing.

use crate::common::rig::{Rig, code, wait_state};
use lwrd::daemon::CycleRecord;
use lwrd::ipc::Client;
use lwrd::ipc::protocol::ErrorCode;
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The pushes, on the plant's clock (robot time): joint 2 held against the stiffness, then
/// joint 2 and joint 4 while taught.
const PUSHES: &str = r#"
[[load]]
joint = 2
torque = 8.0
start = 2.5
end = 3.5

[[load]]
joint = 2
torque = 8.0
start = 7.0
end = 8.0

[[load]]
joint = 4
torque = -3.5
start = 8.5
end = 9.5
"#;

/// Polls the status until the robot time is `t` \[s\] or later.
fn until_time(c: &mut Client, t: f64) -> Value {
    lwrd::ipc::ctl::wait_until(c, "robot time", Duration::from_secs(120), false, |s| {
        s["time"].as_f64().is_some_and(|now| now >= t)
    })
    .unwrap()
}

/// Every record the hub broadcasts, collected until stopped.
struct Collector {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Vec<CycleRecord>>,
}

impl Collector {
    fn start(rig: &Rig) -> Self {
        let mut feed = rig.service.as_ref().unwrap().handle().records.subscribe();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            let mut all = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                match feed.try_recv() {
                    Ok(r) => all.push(r),
                    Err(tokio::sync::broadcast::error::TryRecvError::Lagged(_)) => {}
                    Err(_) => std::thread::sleep(Duration::from_millis(1)),
                }
            }
            all
        });
        Self { stop, thread }
    }

    fn finish(self) -> Vec<CycleRecord> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap()
    }
}

/// The joint positions of the record at or just after `t`.
fn q_at(records: &[CycleRecord], t: f64) -> [f64; 7] {
    records.iter().find(|r| r.time >= t - 1e-9).expect("a record at that time").q
}

/// The largest displacement of joint `j` from its value at `from`, over `[from, to]` \[rad\].
fn moved(records: &[CycleRecord], j: usize, from: f64, to: f64) -> f64 {
    let q0 = q_at(records, from)[j];
    records
        .iter()
        .filter(|r| r.time >= from && r.time <= to)
        .map(|r| (r.q[j] - q0).abs())
        .fold(0.0, f64::max)
}

fn max_abs_diff(a: &[f64; 7], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn a_taught_motion_yields_to_the_hand_replays_within_its_path_and_holds_where_left() {
    let rig = Rig::with_sim("teach", |_| {}, PUSHES);
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let collector = Collector::start(&rig);
    c.call("engage", None).unwrap();
    let running = wait_state(&mut c, "Running");
    assert!(running["time"].as_f64().unwrap() < 2.4, "engaged too late for the pushes: {running}");

    // Held: the first push (2.5–3.5 s); taught from 4 s on, recording.
    until_time(&mut c, 4.0);
    let on = c.call("teach", Some(json!({"on": true, "record": true}))).unwrap();
    assert_eq!(on, json!({"teaching": true, "ramp": 0.5, "recording": true}));
    let s = until_time(&mut c, 6.8);
    assert_eq!(s["teach"]["on"], true, "{s}");
    assert_eq!(
        s["teach"]["stiffness_scale"], 0.0,
        "the stiffness is ramped out before the push: {s}"
    );
    // Taught while the robot is told to start: refused.
    let (e, _, m) = code(c.call("start", Some(json!({"id": 1}))).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState, "{m}");
    let (e, _, m) = code(c.call("teach", Some(json!({"on": true}))).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState, "{m}");

    // The pushes while taught (7–8 s, 8.5–9.5 s); at rest again, leave at 11.5 s.
    let s = until_time(&mut c, 11.5);
    assert!(s["fault"].is_null(), "no fault while taught: {s}");
    let off = c.call("teach", Some(json!({"on": false}))).unwrap();
    assert_eq!(off["teaching"], false, "{off}");
    assert!(off["upload_error"].is_null(), "the taught trajectory validates: {off}");
    let id = off["id"].as_u64().expect("the taught trajectory's id");
    let recorded = &off["recorded"];
    let duration = recorded["duration"].as_f64().unwrap();
    assert!(duration > 7.0 && duration < 8.5, "{recorded}");
    assert_eq!(recorded["stopped_at_limit"], false);
    let document = off["trajectory"].clone();
    let points = document["points"].as_array().unwrap().clone();
    // The same document uploads as any other trajectory.
    let again = c.call("upload", Some(json!({"trajectory": document}))).unwrap();
    assert!(again["id"].as_u64().unwrap() > id, "{again}");

    // Held where it was left: after the ramp back in, the arm stays.
    let s = until_time(&mut c, 13.5);
    assert_eq!(s["teach"]["on"], false, "{s}");
    assert_eq!(s["teach"]["stiffness_scale"], 1.0, "{s}");
    let left_at = s["time"].as_f64().unwrap();

    // Replayed from its start (a blend there), tracked to its end.
    let blend = 2.0;
    c.call("start", Some(json!({"id": id, "blend": blend}))).unwrap();
    let begun =
        lwrd::ipc::ctl::wait_until(&mut c, "the replay", Duration::from_secs(120), false, |s| {
            s["trajectory"]["time"].as_f64().is_some_and(|t| t >= blend)
        })
        .unwrap();
    let ended =
        lwrd::ipc::ctl::wait_until(&mut c, "its end", Duration::from_secs(120), false, |s| {
            s["trajectory"]["ended"] == true
        })
        .unwrap();
    assert!(ended["fault"].is_null(), "{ended}");
    let records = collector.finish();

    // Held against the stiffness the push moves joint 2 a little; taught, the same push
    // moves it by a clear amount, and joint 4's push moves joint 4.
    let held = moved(&records, 1, 2.5, 4.0);
    let taught = moved(&records, 1, 7.0, 8.5);
    let taught_4 = moved(&records, 3, 8.5, 10.0);
    eprintln!(
        "joint 2 moved {held:.4} rad held, {taught:.4} rad taught; joint 4 {taught_4:.4} rad"
    );
    assert!(taught > 0.1, "taught, the arm yields to the push: {taught} rad");
    assert!(taught_4 > 0.05, "taught, joint 4 yields to its push: {taught_4} rad");
    // Measured: 0.013 rad held, 0.243 rad taught (joint 4: 0.376 rad).
    assert!(taught > 5.0 * held, "held, the stiffness holds it: {held} rad vs {taught} rad");

    // Left at rest: from the request to the end of the ramp back in, no step and no drift.
    let off_time = q_at(&records, 11.5);
    let after: Vec<&CycleRecord> =
        records.iter().filter(|r| r.time >= 11.5 && r.time <= left_at).collect();
    let step = after
        .windows(2)
        .filter(|w| w[1].cycle == w[0].cycle + 1)
        .map(|w| max_abs_diff(&w[1].q, &w[0].q))
        .fold(0.0, f64::max);
    let drift = after.iter().map(|r| max_abs_diff(&r.q, &off_time)).fold(0.0, f64::max);
    eprintln!("leaving teach: largest step {step:.2e} rad per cycle, drift {drift:.2e} rad");
    // Measured: 1.2e-7 rad, the resolution of the f32 positions FRI carries, for both.
    assert!(step < 1e-4, "no jump when leaving teach: {step} rad in one cycle");
    assert!(drift < 2e-3, "held where it was left: {drift} rad");

    // Replayed within the recorded path: every measured pose of the replay (after its
    // blend) near some measured pose of the teaching (every cycle of it).
    let t0 = begun["time"].as_f64().unwrap();
    let t1 = ended["time"].as_f64().unwrap();
    let path: Vec<[f64; 7]> =
        records.iter().filter(|r| r.time >= 4.0 && r.time <= 11.5).map(|r| r.q).collect();
    let replay: Vec<&CycleRecord> =
        records.iter().filter(|r| r.time >= t0 && r.time <= t1).collect();
    assert!(replay.len() > 1000, "{} records of the replay", replay.len());
    let deviation = replay
        .iter()
        .map(|r| path.iter().map(|p| max_abs_diff(&r.q, p)).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max);
    let span = (0..7)
        .map(|j| {
            let (lo, hi) = path.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[j]), hi.max(p[j]))
            });
            hi - lo
        })
        .fold(0.0, f64::max);
    eprintln!("replay: path deviation {deviation:.2e} rad over a span of {span:.3} rad");
    // Points every 50 ms from 0, and the last one at the end of the recording: a last
    // segment under 25 ms joins the one before it, so the last spacing is in [20, 60] ms.
    let times: Vec<f64> = points.iter().map(|p| p["t"].as_f64().unwrap()).collect();
    let last = times.len() - 1;
    for (k, w) in times.windows(2).enumerate() {
        let dt = w[1] - w[0];
        let ok = if k + 1 < last {
            (dt - 0.05).abs() < 1e-9
        } else {
            dt > 0.02 - 1e-9 && dt < 0.06 + 1e-9
        };
        assert!(ok, "points every 50 ms: {dt} s between points {k} and {}", k + 1);
    }
    assert!(
        (times[last] - duration).abs() < 1e-9,
        "the last point at {} s of {duration}",
        times[last]
    );
    assert!(span > 0.1, "{span}");
    // The bound: the taught trajectory is the samples smoothed over ±0.1 s, and its
    // accelerations are within the upload's 5 rad/s², so the smoothing moves a pose by at
    // most a·h²/6 ≈ 8e-3 rad from the measured ones; the tracking of a validated motion adds
    // less than 1e-3 rad. Measured on the elastic robot: 2.8e-3 rad over a span of 0.45 rad.
    assert!(deviation < 0.01, "the replay leaves the taught path by {deviation} rad");
}

#[test]
fn bad_parameters_and_the_wrong_state_are_refused_changing_nothing() {
    let rig = Rig::new("teach-refusals", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let (e, _, m) = code(c.call("teach", Some(json!({"on": true}))).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState, "teach before engaging: {m}");
    c.call("engage", None).unwrap();
    wait_state(&mut c, "Running");
    let (e, _, m) = code(c.call("teach", Some(json!({"on": false}))).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState, "leaving teach without teaching: {m}");
    for (params, field) in [
        (json!({"on": true, "ramp": 1e308}), "params.ramp"),
        (json!({"on": true, "ramp": -0.5}), "params.ramp"),
        (json!({"on": true, "ramp": 0.0}), "params.ramp"),
        (json!({"on": true, "ramp": 10.5}), "params.ramp"),
        (json!({"on": true, "ramp": "NaN"}), "params.ramp"),
        (json!({"on": true, "ramp": null}), "params.ramp"),
        (json!({"on": "yes"}), "params.on"),
        (json!({"on": 1}), "params.on"),
        (json!({}), "params.on"),
        (json!({"on": true, "record": 1}), "params.record"),
        (json!({"on": false, "record": true}), "params.record"),
        (json!({"on": true, "speed": 2}), "params.speed"),
    ] {
        let (e, f, m) = code(c.call("teach", Some(params.clone())).unwrap_err());
        assert_eq!(e, ErrorCode::InvalidParams, "{params}: {m}");
        assert_eq!(f.as_deref(), Some(field), "{params}: {m}");
        let s = c.call("status", None).unwrap();
        assert_eq!(s["teach"], json!({"on": false, "stiffness_scale": 1.0, "recorded": null}));
    }
    // No parameters at all: `on` is missing.
    let (e, f, _) = code(c.call("teach", None).unwrap_err());
    assert_eq!((e, f.as_deref()), (ErrorCode::InvalidParams, Some("params.on")));
    // Into teaching and out, without a recording: no trajectory.
    let on = c.call("teach", Some(json!({"on": true, "ramp": 0.1}))).unwrap();
    assert_eq!(on["recording"], false);
    let off = c.call("teach", Some(json!({"on": false, "ramp": 0.1}))).unwrap();
    assert_eq!(off, json!({"teaching": false, "ramp": 0.1}));
    // A disengage while teaching ends it.
    c.call("teach", Some(json!({"on": true}))).unwrap();
    c.call("disengage", None).unwrap();
    let s = wait_state(&mut c, "Monitoring");
    assert_eq!(s["teach"]["on"], false, "{s}");
    let (e, _, m) = code(c.call("teach", Some(json!({"on": false}))).unwrap_err());
    assert_eq!(e, ErrorCode::WrongState, "{m}");
}

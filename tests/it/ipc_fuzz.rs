//! Property tests with arbitrary JSON in every field: requests to a live daemon (the
//! simulated KRC in lockstep, engaged) get exactly one well-formed answer each, in order,
//! with the id echoed as sent, while the daemon goes on, never faults and drops no record; and
//! the trajectory parser and plan builder, given arbitrary documents and CSV, never panic
//! and end with a named error or a valid plan.

use crate::common::lwr_hierarchy;
use crate::common::rig::{Rig, wait_state};
use lwrd::trajectory::{Plan, TrajectoryLimits, Upload};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serde_json::{Map, Value, json};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;

/// Numbers at the edges: zeros of both signs, the largest and smallest floats, integers past
/// 64 bits, and ordinary ones.
fn number() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(json!(0)),
        Just(json!(-0.0)),
        Just(json!(1e308)),
        Just(json!(-1e308)),
        Just(json!(5e-324)),
        Just(json!(u64::MAX)),
        Just(json!(i64::MIN)),
        Just(serde_json::from_str::<Value>("100000000000000000000").unwrap()),
        Just(json!(1)),
        Just(json!(3601.0)),
        (-10.0..10.0f64).prop_map(|x| json!(x)),
        any::<i64>().prop_map(|x| json!(x)),
    ]
}

/// Any JSON value: nested up to 4 deep, arrays and objects up to 6 entries, strings of any
/// characters.
fn value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        number(),
        ".{0,12}".prop_map(Value::String),
    ];
    leaf.prop_recursive(4, 48, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::btree_map(".{0,6}", inner, 0..6)
                .prop_map(|m| Value::Object(m.into_iter().collect::<Map<_, _>>())),
        ]
    })
}

const METHODS: [&str; 12] = [
    "status",
    "engage",
    "disengage",
    "upload",
    "start",
    "stop",
    "hold",
    "set_gains",
    "recover",
    "subscribe",
    "record",
    "bogus",
];

/// Every parameter name of every method.
const FIELDS: [&str; 11] = [
    "trajectory",
    "csv",
    "id",
    "blend",
    "levels",
    "ramp",
    "stream",
    "rate_hz",
    "enabled",
    "directory",
    "level",
];

/// A request: the known fields mostly, with arbitrary values in each, or sometimes
/// anything at all.
fn request() -> impl Strategy<Value = Value> {
    let params = prop_oneof![
        3 => prop::collection::btree_map(prop::sample::select(&FIELDS[..]), value(), 0..4)
            .prop_map(|m| Value::Object(m.into_iter().map(|(k, v)| (k.to_owned(), v)).collect())),
        1 => value(),
    ];
    let v = prop_oneof![4 => Just(json!(1)), 1 => value()];
    let id = prop_oneof![3 => number(), 1 => ".{0,8}".prop_map(Value::String), 1 => value()];
    let method = prop_oneof![
        6 => prop::sample::select(&METHODS[..]).prop_map(|m| json!(m)),
        1 => value(),
    ];
    let whole =
        (v, id, method, proptest::option::of(params)).prop_map(|(v, id, method, params)| {
            let mut r = json!({"v": v, "id": id, "method": method});
            if let Some(p) = params {
                r["params"] = p;
            }
            r
        });
    prop_oneof![8 => whole, 1 => value()]
}

/// The id the answer must carry: the request's, as sent, when it is a number or a string
/// (and the line an object); `null` otherwise.
fn expected_id(request: &Value) -> String {
    match request.get("id") {
        Some(id @ (Value::Number(_) | Value::String(_))) => id.to_string(),
        _ => "null".into(),
    }
}

#[test]
fn arbitrary_requests_get_one_answer_each_and_never_fault_or_stall_the_loop() {
    let rig = Rig::new("fuzz", |_| {});
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    c.call("engage", None).unwrap();
    let before = wait_state(&mut c, "Running");
    let stream = UnixStream::connect(rig.path()).unwrap();
    let reader = std::cell::RefCell::new(BufReader::new(stream.try_clone().unwrap()));
    let accepted = std::cell::RefCell::new(Vec::<String>::new());
    let mut runner = TestRunner::new(Config { cases: 400, ..Config::default() });
    runner
        .run(&request(), |r| {
            let line = r.to_string();
            (&stream).write_all(format!("{line}\n").as_bytes()).unwrap();
            // Stream messages of a subscription it may have started are skipped.
            let answer = loop {
                let mut answer = String::new();
                let n = reader.borrow_mut().read_line(&mut answer).unwrap();
                prop_assert!(n > 0, "closed after {}", line);
                let a: Value = serde_json::from_str(&answer)
                    .map_err(|e| TestCaseError::fail(format!("{e}: {answer}")))?;
                if a.get("event").is_none() {
                    break (a, answer);
                }
            };
            let (a, text) = answer;
            prop_assert_eq!(&a["v"], &json!(1), "{}", text);
            let ok = a["ok"].as_bool();
            prop_assert!(ok.is_some(), "{}", text);
            if ok == Some(false) {
                prop_assert!(a["error"]["code"].is_string() && a["error"]["message"].is_string());
            } else {
                accepted.borrow_mut().push(r["method"].as_str().unwrap_or("?").to_owned());
            }
            let id = expected_id(&r);
            prop_assert!(
                text.contains(&format!("\"id\":{id},")),
                "id {} for {}: {}",
                id,
                line,
                text
            );
            Ok(())
        })
        .unwrap();
    // Still there, cycling, never faulted, no measurement rejected; and where no request
    // that moves the session was carried out, still Running.
    let after = c.call("status", None).unwrap();
    assert!(after["counters"]["cycles"].as_u64() > before["counters"]["cycles"].as_u64());
    assert!(after["fault"].is_null(), "{after}");
    assert_eq!(after["counters"]["rejected"], before["counters"]["rejected"], "{after}");
    assert_eq!(after["errors"]["records_dropped"], 0, "{after}");
    let accepted = accepted.into_inner();
    let moving = ["engage", "disengage", "start", "stop", "hold", "set_gains", "teach", "recover"];
    if !accepted.iter().any(|m| moving.contains(&m.as_str())) {
        assert_eq!(after["state"], "Running", "accepted {accepted:?}: {after}");
    }
    eprintln!("carried out: {accepted:?}; state {}", after["state"]);
}

/// A document of the upload format with arbitrary values in its fields.
fn document() -> impl Strategy<Value = Value> {
    let t = prop_oneof![4 => (0.0..5.0f64).prop_map(|t| json!(t)), 1 => number(), 1 => value()];
    let vector = |n: usize| {
        prop_oneof![
            4 => prop::collection::vec((-1.0..1.0f64).prop_map(|x| json!(x)), n),
            1 => prop::collection::vec(number(), 0..9),
        ]
        .prop_map(Value::Array)
    };
    let waypoint =
        (t.clone(), vector(3), proptest::option::of(vector(3))).prop_map(|(t, x, dx)| {
            let mut w = json!({"t": t, "x": x});
            if let Some(dx) = dx {
                w["dx"] = dx;
            }
            w
        });
    let level = prop_oneof![
        Just(json!({"hold": true})),
        prop::collection::vec(waypoint, 0..6).prop_map(|w| json!({"waypoints": w})),
        value(),
    ];
    let point = (t, vector(7)).prop_map(|(t, q)| json!({"t": t, "q": q}));
    let version = prop_oneof![4 => Just(json!(1)), 1 => value()];
    prop_oneof![
        (version.clone(), prop::collection::vec(level, 0..5))
            .prop_map(|(v, l)| json!({"version": v, "levels": l})),
        (version, prop::collection::vec(point, 0..6))
            .prop_map(|(v, p)| json!({"version": v, "points": p})),
        value(),
    ]
}

#[test]
fn the_trajectory_parser_and_builder_end_with_a_named_error_or_a_plan() {
    let (hierarchy, model, _) = lwr_hierarchy();
    let limits = TrajectoryLimits::default();
    let build = |upload: Result<Upload, lwrd::trajectory::TrajectoryError>| match upload
        .and_then(|u| Plan::build(&u, &hierarchy, &model, &limits))
    {
        Ok((plan, summary)) => {
            assert!(plan.duration().is_finite() && plan.duration() <= limits.max_duration);
            assert_eq!(summary.duration, plan.duration());
        }
        Err(e) => assert!(!e.code().is_empty() && !e.to_string().is_empty()),
    };
    let mut runner = TestRunner::new(Config { cases: 500, ..Config::default() });
    runner
        .run(&document(), |doc| {
            build(Upload::from_json(&doc.to_string(), &limits));
            Ok(())
        })
        .unwrap();
    let cell = prop_oneof![
        (-2.0..2.0f64).prop_map(|x| x.to_string()),
        Just("1e308".to_owned()),
        Just("nan".to_owned()),
        Just("-inf".to_owned()),
        Just("".to_owned()),
        "[ -~]{0,6}",
    ];
    let row = prop::collection::vec(cell, 0..23).prop_map(|r| r.join(","));
    let csv = prop::collection::vec(row, 0..8).prop_map(|rows| rows.join("\n"));
    let mut runner = TestRunner::new(Config { cases: 500, ..Config::default() });
    runner
        .run(&csv, |text| {
            build(Upload::from_csv(&text, 7, &limits));
            Ok(())
        })
        .unwrap();
}

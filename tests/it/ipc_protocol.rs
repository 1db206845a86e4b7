//! The control socket's wire format: every method round-trips; every malformed request is
//! refused with its code, the field at fault and the id echoed; `params` that are not an
//! object are refused for every method; ids come back byte for byte; random lines never
//! panic.

use lwrd::ipc::protocol::{
    ErrorCode, Id, Method, StartParams, Stream, SubscribeParams, VERSION, error_line, ok_line,
    parse_request,
};
use proptest::prelude::*;
use serde_json::{Value, json};

fn request(method: &Method) -> String {
    let mut v = serde_json::to_value(method).unwrap();
    v["v"] = json!(VERSION);
    v["id"] = json!(7);
    v.to_string()
}

#[test]
fn every_method_round_trips() {
    let methods = [
        Method::Status,
        Method::Engage,
        Method::Disengage,
        Method::Stop,
        Method::Hold,
        Method::Recover,
        Method::Start(StartParams { id: 3, blend: Some(1.5) }),
        Method::Start(StartParams { id: 4, blend: None }),
        Method::Subscribe(SubscribeParams { stream: Stream::Records, rate_hz: 100.0 }),
        serde_json::from_value(json!({"method": "upload", "params": {"csv": "0,0,0,0,0,0,0,0"}}))
            .unwrap(),
        serde_json::from_value(json!({"method": "set_gains", "params": {
            "levels": [{"level": 1, "stiffness": 800.0}, {"level": 2, "damping_ratio": [0.7, 0.8, 0.9]}],
            "ramp": 2.0}}))
        .unwrap(),
    ];
    for m in methods {
        let parsed = parse_request(&request(&m)).unwrap();
        assert_eq!(parsed.method, m);
        assert_eq!(parsed.id, json!(7));
    }
    // String ids, and an empty params object for a method without parameters.
    let r = parse_request(r#"{"v":1,"id":"a-1","method":"status","params":{}}"#).unwrap();
    assert_eq!(r.id, json!("a-1"));
    assert_eq!(r.method, Method::Status);
}

fn refused(line: &str) -> (Value, ErrorCode, Option<String>, String) {
    let (id, e) = parse_request(line).unwrap_err();
    (id.value(), e.code, e.field, e.message)
}

#[test]
fn params_are_an_object_for_every_method() {
    for method in [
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
    ] {
        for params in ["[1]", "[]", "[{\"id\": 1}]", "1", "\"x\"", "true", "null"] {
            let line = format!(r#"{{"v":1,"id":30,"method":"{method}","params":{params}}}"#);
            let (id, code, field, m) = refused(&line);
            assert_eq!(
                (id, code, field.as_deref()),
                (json!(30), ErrorCode::InvalidParams, Some("params")),
                "{line}: {m}"
            );
            assert!(m.starts_with(&format!("{method}:")) && m.contains("object"), "{m}");
        }
    }
}

#[test]
fn ids_are_echoed_byte_for_byte() {
    for id in [
        "9223372036854775809",
        "18446744073709551617",
        "100000000000000000000",
        "-9223372036854775809",
        "-0",
        "1.5e300",
        "1E3",
        "\"s\"",
    ] {
        let r = parse_request(&format!(r#"{{"v":1,"id":{id},"method":"status"}}"#)).unwrap();
        assert_eq!(r.id.as_str(), id);
        assert!(ok_line(&r.id, &json!({})).contains(&format!("\"id\":{id},")));
        let (e_id, e) =
            parse_request(&format!(r#"{{"v":1,"id":{id},"method":"fly"}}"#)).unwrap_err();
        assert!(error_line(&e_id, &e).contains(&format!("\"id\":{id},")), "{id}");
    }
    assert_eq!(Id::null().as_str(), "null");
    // An id that is neither is answered with `null` (found by tests/it/ipc_fuzz.rs).
    for id in ["[]", "{}", "true", "null"] {
        let (e_id, _) =
            parse_request(&format!(r#"{{"v":1,"id":{id},"method":"status"}}"#)).unwrap_err();
        assert_eq!(e_id.as_str(), "null", "{id}");
    }
}

#[test]
fn malformed_requests_name_what_is_wrong() {
    let (id, code, _, m) = refused("{not json");
    assert_eq!((id, code), (Value::Null, ErrorCode::InvalidRequest));
    assert!(m.contains("not JSON"), "{m}");
    let (_, code, _, _) = refused("[1, 2]");
    assert_eq!(code, ErrorCode::InvalidRequest);
    let (_, code, field, _) = refused(r#"{"v":1,"method":"status"}"#);
    assert_eq!((code, field.as_deref()), (ErrorCode::InvalidRequest, Some("id")));
    let (id, code, field, m) = refused(r#"{"v":2,"id":5,"method":"status"}"#);
    assert_eq!((id, code, field.as_deref()), (json!(5), ErrorCode::UnsupportedVersion, Some("v")));
    assert!(m.contains("version 2"), "{m}");
    let (_, code, _, _) = refused(r#"{"id":5,"method":"status"}"#);
    assert_eq!(code, ErrorCode::UnsupportedVersion);
    let (_, code, field, m) = refused(r#"{"v":1,"id":5,"method":"fly"}"#);
    assert_eq!((code, field.as_deref()), (ErrorCode::UnknownMethod, Some("method")));
    assert!(m.contains("\"fly\"") && m.contains("upload"), "{m}");
    let (_, code, field, _) = refused(r#"{"v":1,"id":5,"method":"status","extra":1}"#);
    assert_eq!((code, field.as_deref()), (ErrorCode::InvalidRequest, Some("extra")));
    let (_, code, field, m) = refused(r#"{"v":1,"id":5,"method":"start","params":{"id":"x"}}"#);
    assert_eq!((code, field.as_deref()), (ErrorCode::InvalidParams, Some("params")));
    assert!(m.starts_with("start:"), "{m}");
    let (_, code, _, m) = refused(r#"{"v":1,"id":5,"method":"start","params":{"id":1,"speed":2}}"#);
    assert_eq!(code, ErrorCode::InvalidParams);
    assert!(m.contains("speed"), "{m}");
    let (_, code, _, _) = refused(r#"{"v":1,"id":5,"method":"status","params":{"x":1}}"#);
    assert_eq!(code, ErrorCode::InvalidParams);
}

#[test]
fn response_lines_carry_version_id_and_outcome() {
    let ok: Value = serde_json::from_str(&ok_line(&json!(9), &json!({"a": 1}))).unwrap();
    assert_eq!(ok, json!({"v": 1, "id": 9, "ok": true, "result": {"a": 1}}));
    let e = lwrd::ipc::protocol::RpcError::at(ErrorCode::WrongState, "params.id", "no");
    let err: Value = serde_json::from_str(&error_line(&json!("x"), &e)).unwrap();
    assert_eq!(
        err,
        json!({"v": 1, "id": "x", "ok": false,
               "error": {"code": "wrong_state", "message": "no", "field": "params.id"}})
    );
}

proptest! {
    /// Random text and random JSON objects never panic the parser, and what it refuses
    /// comes with a message.
    #[test]
    fn random_lines_never_panic(line in ".{0,200}") {
        if let Err((_, e)) = parse_request(&line) {
            prop_assert!(!e.message.is_empty());
        }
    }

    #[test]
    fn random_requests_never_panic(
        v in prop_oneof![Just(json!(1)), Just(json!(2)), Just(json!("1")), Just(Value::Null)],
        method in prop_oneof![
            Just("status"), Just("upload"), Just("start"), Just("set_gains"),
            Just("subscribe"), Just("nope")
        ],
        params in prop_oneof![
            Just(Value::Null), Just(json!({})), Just(json!({"id": 1})),
            Just(json!({"id": -1, "blend": "x"})), Just(json!({"levels": [{"level": 0}]})),
            Just(json!({"stream": "status", "rate_hz": 1e9})), Just(json!([1, 2]))
        ],
    ) {
        let line = json!({"v": v, "id": 1, "method": method, "params": params}).to_string();
        match parse_request(&line) {
            Ok(r) => prop_assert_eq!(r.id.as_str(), "1"),
            Err((_, e)) => prop_assert!(!e.message.is_empty()),
        }
    }
}

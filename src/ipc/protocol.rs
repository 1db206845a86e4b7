//! The control socket's wire format: JSON lines, version 1.
//!
//! A request is one line `{"v": 1, "id": <number or string>, "method": "...",
//! "params": {...}}`; its response is one line `{"v": 1, "id": <the same>, "ok": true,
//! "result": {...}}` or `{"v": 1, "id": <the same>, "ok": false, "error": {"code": "...",
//! "message": "...", "field": "..."}}`. A subscription answers once like any request, then
//! streams `{"v": 1, "id": <the subscription's>, "event": "status" | "record" | "lagged",
//! "data": {...}}` lines until the client disconnects. The methods and their parameters
//! are [`Method`]'s variants.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use serde_json::value::RawValue;

/// The protocol version this daemon speaks.
pub const VERSION: u32 = 1;

/// Error codes: stable strings clients can branch on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// The line is not JSON, not an object, or lacks `v`, `id` or `method`.
    InvalidRequest,
    /// The line is longer than the configured limit.
    LineTooLong,
    /// `v` is not a version this daemon speaks.
    UnsupportedVersion,
    /// `method` is unknown.
    UnknownMethod,
    /// `params` do not fit the method.
    InvalidParams,
    /// The trajectory did not validate (the message and field say where).
    InvalidTrajectory,
    /// No uploaded trajectory has that id.
    UnknownTrajectory,
    /// The request does not fit the session's state (e.g. `start` while not engaged).
    WrongState,
    /// The gains did not validate.
    InvalidGains,
    /// The recorder could not start or finish (the message says why).
    RecordingFailed,
    /// The real-time side did not take the request (a ring full, the loop gone).
    Busy,
    /// The peer's credentials are not allowed.
    PermissionDenied,
}

/// A structured error: what went wrong, a readable message, and the field at fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[error("{code:?}: {message}{}", field.as_ref().map(|f| format!(" (at {f})")).unwrap_or_default())]
pub struct RpcError {
    /// The code.
    pub code: ErrorCode,
    /// What was wrong, with the values.
    pub message: String,
    /// The field at fault, as a path (`params.trajectory.levels[2].waypoints[4].t`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub field: Option<String>,
}

impl RpcError {
    /// An error with no field.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self { code, message: message.into(), field: None }
    }

    /// An error naming `field`.
    pub fn at(code: ErrorCode, field: impl Into<String>, message: impl Into<String>) -> Self {
        Self { code, message: message.into(), field: Some(field.into()) }
    }
}

/// What a subscription streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stream {
    /// Status snapshots.
    Status,
    /// Cycle records.
    Records,
}

/// A request's method and parameters.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "method", content = "params", rename_all = "snake_case", deny_unknown_fields)]
pub enum Method {
    /// The status: session and FRI state, quality and statistics, timing, error and energy
    /// per level, the active trajectory and its progress, the fault.
    Status,
    /// Engage: `friStart`, the torque blended in, hold the current pose.
    Engage,
    /// Disengage: blend out, `friStop`, back to monitor mode.
    Disengage,
    /// Validate a trajectory and keep it; the result has its id and summary.
    Upload(UploadParams),
    /// Start an uploaded trajectory at the next cycle.
    Start(StartParams),
    /// Decelerate the active trajectory to a hold.
    Stop,
    /// Hold the current desired pose at once (the trajectory is dropped).
    Hold,
    /// New stiffness and damping ratio per level, ramped in on the RT thread.
    SetGains(SetGainsParams),
    /// Leave `Faulted`.
    Recover,
    /// Ask the KRL program to close FRI and end (`friClose`), from `Monitoring` or
    /// `Faulted`; the FRI session ends with it (`Waiting`).
    FriClose,
    /// Stream status snapshots or cycle records at `rate_hz`.
    Subscribe(SubscribeParams),
    /// Turn the MCAP recording on (optionally into another directory) or off.
    Record(RecordParams),
    /// Teaching by hand: every level's stiffness ramped to zero (on) or back in at the
    /// measured pose (off); with `record`, the taught motion becomes an uploaded trajectory.
    Teach(TeachParams),
}

/// `teach`'s default ramp time \[s\].
pub const TEACH_RAMP: f64 = 0.5;

/// `teach`'s ramp times \[s\]: at least one cycle, at most ten seconds.
pub const TEACH_RAMP_RANGE: [f64; 2] = [1e-3, 10.0];

/// `teach`'s parameters.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TeachParams {
    /// Into teaching (true) or out of it (false).
    pub on: bool,
    /// Ramp time of the stiffness \[s\], in [`TEACH_RAMP_RANGE`] (default [`TEACH_RAMP`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp: Option<f64>,
    /// With `on`: sample the measured joint positions into a trajectory (default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<bool>,
}

impl TeachParams {
    /// Checks `teach`'s parameters one by one, so that a refusal names its field: `on` a
    /// boolean, `ramp` a number of seconds in [`TEACH_RAMP_RANGE`], `record` a boolean and
    /// only with `"on": true`, nothing else.
    ///
    /// # Errors
    /// `invalid_params` naming `params.on`, `params.ramp`, `params.record` or the unknown
    /// key, with what was wrong.
    pub fn check(params: Option<&Value>) -> Result<(), RpcError> {
        let bad = |field: &str, message: String| {
            Err(RpcError::at(ErrorCode::InvalidParams, format!("params.{field}"), message))
        };
        let empty = serde_json::Map::new();
        let p = match params {
            Some(Value::Object(p)) => p,
            _ => &empty,
        };
        if let Some(key) = p.keys().find(|k| !["on", "ramp", "record"].contains(&k.as_str())) {
            return bad(
                key,
                format!("teach: unknown parameter \"{key}\" (known: on, ramp, record)"),
            );
        }
        let on = match p.get("on") {
            Some(Value::Bool(on)) => *on,
            Some(other) => return bad("on", format!("teach: on is {other}; give true or false")),
            None => return bad("on", "teach: give \"on\": true or false".into()),
        };
        let [lo, hi] = TEACH_RAMP_RANGE;
        match p.get("ramp") {
            None => {}
            Some(Value::Number(n)) if n.as_f64().is_some_and(|r| (lo..=hi).contains(&r)) => {}
            Some(other) => {
                return bad(
                    "ramp",
                    format!("teach: ramp {other}: give a number of seconds in [{lo}, {hi}]"),
                );
            }
        }
        match p.get("record") {
            None | Some(Value::Bool(false)) => {}
            Some(Value::Bool(true)) if on => {}
            Some(Value::Bool(true)) => {
                return bad(
                    "record",
                    "teach: record is for \"on\": true (leaving teach returns the recording)"
                        .into(),
                );
            }
            Some(other) => {
                return bad("record", format!("teach: record is {other}; give true or false"));
            }
        }
        Ok(())
    }
}

/// `record`'s parameters.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RecordParams {
    /// On or off.
    pub enabled: bool,
    /// The directory of the new files (default: the configured one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub directory: Option<std::path::PathBuf>,
}

/// `upload`'s parameters: the trajectory as JSON (an object) or CSV text.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct UploadParams {
    /// The JSON trajectory document.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Value>,
    /// Or a joint-space CSV (`t,q1..q7[,qd1..qd7[,qdd1..qdd7]]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub csv: Option<String>,
}

/// `start`'s parameters.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StartParams {
    /// The id `upload` returned.
    pub id: u64,
    /// Blend from the current pose to the trajectory's start over this many seconds
    /// (otherwise the start must be within the start tolerance of the current pose).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blend: Option<f64>,
}

/// One level's new gains.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LevelGains {
    /// The level, 1-based.
    pub level: usize,
    /// Stiffness: one value for every axis or one per axis [N/m, N·m/rad].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<Gain>,
    /// Damping ratio (levels designed by damping ratio only): one value or one per axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_ratio: Option<Gain>,
}

/// One value for every axis of a level, or one per axis.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Gain {
    /// The same for every axis.
    Scalar(f64),
    /// One per axis.
    PerAxis(Vec<f64>),
}

/// `set_gains`'s parameters.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SetGainsParams {
    /// The levels to change (others keep theirs).
    pub levels: Vec<LevelGains>,
    /// Ramp time \[s\] (default from the configuration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp: Option<f64>,
}

/// `subscribe`'s parameters.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SubscribeParams {
    /// What to stream.
    pub stream: Stream,
    /// Messages per second, 0 < rate ≤ 1000 (records) or ≤ 100 (status).
    pub rate_hz: f64,
}

/// A request's id as the client wrote it (a number or a string), echoed byte for byte: an
/// integer beyond 64 bits or a float comes back exactly as sent, not as serde_json's `f64`.
#[derive(Debug, Clone)]
pub struct Id(Box<RawValue>);

impl Id {
    /// `null`: the id of an answer to a line whose id could not be read.
    pub fn null() -> Self {
        Self(RawValue::from_string("null".into()).expect("null is JSON"))
    }

    /// The id of `value` (its JSON text).
    pub fn from_value(value: &Value) -> Self {
        Self(RawValue::from_string(value.to_string()).expect("a Value is JSON"))
    }

    /// The JSON text, as it came.
    pub fn as_str(&self) -> &str {
        self.0.get()
    }

    /// As a [`Value`] (a large integer may lose digits here; the wire never does).
    pub fn value(&self) -> Value {
        serde_json::from_str(self.0.get()).unwrap_or(Value::Null)
    }
}

impl PartialEq for Id {
    fn eq(&self, other: &Self) -> bool {
        self.as_str() == other.as_str()
    }
}

impl PartialEq<Value> for Id {
    fn eq(&self, other: &Value) -> bool {
        self.value() == *other
    }
}

impl Serialize for Id {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The client's id, echoed in the response.
    pub id: Id,
    /// What it asks.
    pub method: Method,
}

/// Parses one request line.
///
/// # Errors
/// An [`RpcError`] and the id if one could be read (else `null`): not JSON or not an object
/// (`invalid_request`), no or a wrong `v` (`unsupported_version`), no `id` or `method`
/// (`invalid_request`), an unknown method (`unknown_method`), `params` that are not an object
/// or do not fit the method (`invalid_params`, the field named).
pub fn parse_request(line: &str) -> Result<Request, (Id, RpcError)> {
    let value: Value = serde_json::from_str(line).map_err(|e| {
        (Id::null(), RpcError::new(ErrorCode::InvalidRequest, format!("not JSON: {e}")))
    })?;
    let Value::Object(mut object) = value else {
        return Err((
            Id::null(),
            RpcError::new(ErrorCode::InvalidRequest, "a request is a JSON object"),
        ));
    };
    let id_value = object.remove("id").unwrap_or(Value::Null);
    /// The id's text in the line (a duplicate key, which serde refuses here, falls back to
    /// the value's text).
    #[derive(Deserialize)]
    struct RawId<'a> {
        #[serde(borrow)]
        id: Option<&'a RawValue>,
    }
    let valid = id_value.is_number() || id_value.is_string();
    let id = match serde_json::from_str::<RawId<'_>>(line) {
        Ok(RawId { id: Some(raw) }) if valid => Id(raw.to_owned()),
        _ if valid => Id::from_value(&id_value),
        _ => Id::null(),
    };
    let fail = |e: RpcError| (id.clone(), e);
    if !valid {
        return Err(fail(RpcError::at(
            ErrorCode::InvalidRequest,
            "id",
            "every request needs an \"id\" (a number or a string)",
        )));
    }
    match object.remove("v") {
        Some(v) if v == VERSION => {}
        Some(v) => {
            return Err(fail(RpcError::at(
                ErrorCode::UnsupportedVersion,
                "v",
                format!("version {v} is not spoken here (only {VERSION})"),
            )));
        }
        None => {
            return Err(fail(RpcError::at(
                ErrorCode::UnsupportedVersion,
                "v",
                format!("every request needs \"v\": {VERSION}"),
            )));
        }
    }
    let Some(Value::String(method)) = object.get("method").cloned() else {
        return Err(fail(RpcError::at(
            ErrorCode::InvalidRequest,
            "method",
            "every request needs a \"method\" (a string)",
        )));
    };
    if let Some(other) = object.keys().find(|k| *k != "method" && *k != "params") {
        return Err(fail(RpcError::at(
            ErrorCode::InvalidRequest,
            other.clone(),
            format!("unknown field \"{other}\" (allowed: v, id, method, params)"),
        )));
    }
    const METHODS: [&str; 13] = [
        "status",
        "engage",
        "disengage",
        "upload",
        "start",
        "stop",
        "hold",
        "set_gains",
        "recover",
        "fri_close",
        "subscribe",
        "record",
        "teach",
    ];
    if !METHODS.contains(&method.as_str()) {
        return Err(fail(RpcError::at(
            ErrorCode::UnknownMethod,
            "method",
            format!("unknown method \"{method}\" (known: {})", METHODS.join(", ")),
        )));
    }
    // Parameters are named: an object, never an array (positional) or a scalar. Methods
    // without parameters take none (or an empty object).
    match object.get("params") {
        None => {}
        Some(Value::Object(p))
            if p.is_empty()
                && ["status", "engage", "disengage", "stop", "hold", "recover", "fri_close"]
                    .contains(&method.as_str()) =>
        {
            object.remove("params");
        }
        Some(Value::Object(_)) => {}
        Some(other) => {
            let kind = match other {
                Value::Array(_) => "an array (positional parameters)",
                Value::Null => "null",
                Value::Bool(_) => "a boolean",
                Value::Number(_) => "a number",
                Value::String(_) => "a string",
                Value::Object(_) => unreachable!("matched above"),
            };
            return Err(fail(RpcError::at(
                ErrorCode::InvalidParams,
                "params",
                format!("{method}: params is {kind}; give an object of named parameters"),
            )));
        }
    }
    if method == "teach" {
        TeachParams::check(object.get("params")).map_err(fail)?;
    }
    let method: Method = serde_json::from_value(Value::Object(object)).map_err(|e| {
        fail(RpcError::at(ErrorCode::InvalidParams, "params", format!("{method}: {e}")))
    })?;
    Ok(Request { id, method })
}

/// One line the daemon sends: a response (`ok` and `result` or `error`) or a stream message
/// (`event` and `data`).
#[derive(Serialize)]
struct Line<'a, I: Serialize, R: Serialize> {
    v: u32,
    id: &'a I,
    #[serde(skip_serializing_if = "Option::is_none")]
    ok: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    result: Option<&'a R>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<&'a RpcError>,
    #[serde(skip_serializing_if = "Option::is_none")]
    event: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    data: Option<&'a R>,
}

impl<I: Serialize, R: Serialize> Line<'_, I, R> {
    fn text(&self) -> String {
        // Only non-finite floats fail, and serde_json writes those as null.
        serde_json::to_string(self).expect("a response serialises")
    }
}

/// A successful response line (without the newline); `id` an [`Id`] (or a [`Value`]).
pub fn ok_line(id: &impl Serialize, result: &impl Serialize) -> String {
    Line {
        v: VERSION,
        id,
        ok: Some(true),
        result: Some(result),
        error: None,
        event: None,
        data: None,
    }
    .text()
}

/// An error response line (without the newline).
pub fn error_line(id: &impl Serialize, error: &RpcError) -> String {
    Line::<_, ()> {
        v: VERSION,
        id,
        ok: Some(false),
        result: None,
        error: Some(error),
        event: None,
        data: None,
    }
    .text()
}

/// A stream message line (without the newline).
pub fn event_line(id: &impl Serialize, event: &str, data: &impl Serialize) -> String {
    Line {
        v: VERSION,
        id,
        ok: None,
        result: None,
        error: None,
        event: Some(event),
        data: Some(data),
    }
    .text()
}

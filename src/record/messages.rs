//! The recording's channels: their topics, their JSON schemas and the JSON messages the
//! recorder writes on them (message encoding `json`, schema encoding `jsonschema`, the
//! conventions Foxglove decodes; no `$ref`, which Foxglove does not resolve everywhere).
//!
//! | topic | schema | one message per | what |
//! |---|---|---|---|
//! | `/joint_state` | `lwrd.JointState` | recorded cycle | `q` \[rad\], `dq` \[rad/s\], `tau_commanded` (`addJntTrq`), `tau_measured` (`msrJntTrq`), `tau_external` (`estExtJntTrq`) \[N·m\] |
//! | `/task` | `lwrd.Task` | recorded cycle | per level: `name`, `x`, `x_des`, `error` (its rows of the stacked vectors) \[m or rad\], `error_norm`, `energy` \[J\] |
//! | `/fri` | `lwrd.Fri` | recorded cycle | `seq` (`sendSeqCount`), `answer_seq` (our `reflSeqCount`), interface `state`, `quality`, the KRC's `statistics` |
//! | `/timing` | `lwrd.Timing` | recorded cycle | `latency_us` (packet in → packet out), `compute_us` (decode → encode), and where it went: `decode_us`, `prepare_us`, `law_us`, `shape_us`, `encode_us`, `send_us`, `bookkeeping_us` (the previous cycle's, after its send) \[µs\] |
//! | `/session/events` | `lwrd.SessionEvent` | event | `kind`: `state_change`, `fault` (with its `evidence`: the last cycles before it), `request` |
//! | `/status` | `lwrd.Status` | status period | state, counters, timing histograms, model check, records dropped by the RT ring and by the recorder |
//! | `/tf` | `foxglove.FrameTransforms` | cycle record, at `frames_hz` | every URDF joint's transform at the measured `q`, and the translation levels' `target/<level>` frames ([`super::arm`]) |
//! | `/scene` | `foxglove.SceneUpdate` | status period, and a file's first record | the arm as cylinders and spheres locked to its links, a sphere per target |
//! | `/robot_description` | `std_msgs/String` | status period, and a file's first record | `data`: the URDF text |
//!
//! Every `lwrd.*` message has `time`, the robot's time \[s\] (measurement periods since the session's
//! first measurement); the MCAP log time is the same in ns. Non-finite numbers are written
//! as `null` (JSON has no NaN), which the schemas allow for every real-valued field.
//! Arrays by joint have 7 entries (joint 1 first); Foxglove plots them by index
//! (`/joint_state.q[3]`).

use super::recorder::{LevelInfo, RecorderCounts};
use crate::daemon::{CycleRecord, Fault, N, Request, State, Status};
use crate::rt::{HistogramSummary, TimingHistogram};
use fri_protocol::{FriState, Quality};
use serde::Serialize;
use serde::ser::{SerializeSeq, Serializer};
use serde_json::{Value, json};

/// A channel of the recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `/joint_state`.
    JointState,
    /// `/task`.
    Task,
    /// `/fri`.
    Fri,
    /// `/timing`.
    Timing,
    /// `/session/events`.
    Events,
    /// `/status`.
    Status,
    /// `/tf`.
    Transforms,
    /// `/scene`.
    Scene,
    /// `/robot_description`.
    RobotDescription,
}

impl Topic {
    /// Every channel, in the order the recorder adds them (channel ids 1..=9).
    pub const ALL: [Self; 9] = [
        Self::JointState,
        Self::Task,
        Self::Fri,
        Self::Timing,
        Self::Events,
        Self::Status,
        Self::Transforms,
        Self::Scene,
        Self::RobotDescription,
    ];

    /// The MCAP topic.
    pub fn name(self) -> &'static str {
        match self {
            Self::JointState => "/joint_state",
            Self::Task => "/task",
            Self::Fri => "/fri",
            Self::Timing => "/timing",
            Self::Events => "/session/events",
            Self::Status => "/status",
            Self::Transforms => "/tf",
            Self::Scene => "/scene",
            Self::RobotDescription => "/robot_description",
        }
    }

    /// The topic's channel, by MCAP topic name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The schema's name.
    pub fn schema_name(self) -> &'static str {
        match self {
            Self::JointState => "lwrd.JointState",
            Self::Task => "lwrd.Task",
            Self::Fri => "lwrd.Fri",
            Self::Timing => "lwrd.Timing",
            Self::Events => "lwrd.SessionEvent",
            Self::Status => "lwrd.Status",
            Self::Transforms => "foxglove.FrameTransforms",
            Self::Scene => "foxglove.SceneUpdate",
            Self::RobotDescription => "std_msgs/String",
        }
    }

    /// The JSON schema (draft 2020-12) of the topic's messages.
    pub fn schema(self) -> Value {
        let (description, properties) = match self {
            Self::JointState => (
                "Joint state of one cycle: measured, estimated and commanded.",
                json!({
                    "time": time(),
                    "q": joints("measured joint positions msrJntPos [rad]"),
                    "dq": joints("estimated joint velocities [rad/s]"),
                    "tau_commanded": joints("torque sent, addJntTrq [N·m]"),
                    "tau_measured": joints("measured joint torques msrJntTrq [N·m]"),
                    "tau_external": joints("the KRC's external torque estimate estExtJntTrq [N·m]"),
                }),
            ),
            Self::Task => (
                "Task coordinates, errors and energies of one cycle, per hierarchy level \
                 (highest priority first).",
                json!({
                    "time": time(),
                    "levels": {
                        "type": "array",
                        "items": object("One level.", json!({
                            "name": { "type": "string" },
                            "x": reals("task coordinates [m or rad] (orientation: unused, 0)"),
                            "x_des": reals("desired task coordinates [m or rad] (orientation: unused, 0)"),
                            "error": reals("task error x − x_des [m or rad]"),
                            "error_norm": real("norm of the error [m or rad]"),
                            "energy": real("the level's energy [J]"),
                        })),
                    },
                }),
            ),
            Self::Fri => (
                "The FRI interface as the robot reported it in this cycle's measurement.",
                json!({
                    "time": time(),
                    "seq": counter("the robot's sendSeqCount"),
                    "answer_seq": counter("the reflSeqCount of our answer (our send counter)"),
                    "state": names(&["Off", "Monitor", "Command"]),
                    "quality": names(&["Unacceptable", "Bad", "Ok", "Perfect"]),
                    "statistics": object("The KRC's link statistics (averages over 100 packets).", json!({
                        "answer_rate": real("fraction of measurements answered in time"),
                        "latency": real("average latency [s]"),
                        "jitter": real("average jitter [s]"),
                        "miss_rate": real("fraction of missing answers"),
                        "miss_counter": count("missing answers since the interface opened"),
                    })),
                }),
            ),
            Self::Timing => (
                "The loop's timing of this cycle.",
                json!({
                    "time": time(),
                    "latency_us": real("packet in to packet out [µs]"),
                    "compute_us": real("decode to encode [µs]"),
                    "decode_us": real("recv returned to the datagram decoded [µs]"),
                    "prepare_us": real("decoded to the law's start: velocity, requests, trajectory [µs]"),
                    "law_us": real("the law's step (null when it did not run) [µs]"),
                    "shape_us": real("the law's end to the answer's torque: limits, gravity, rate, saturation [µs]"),
                    "encode_us": real("the answer encoded [µs]"),
                    "send_us": real("the sendto [µs]"),
                    "bookkeeping_us": real("the previous cycle's work after its send [µs]"),
                }),
            ),
            Self::Events => (
                "A session event: a state change (seen in the cycle records), a fault with the \
                 cycles that led to it, or a request from the operator.",
                json!({
                    "time": time(),
                    "kind": names(&["state_change", "fault", "request"]),
                    "state": state(),
                    "previous_state": nullable(state()),
                    "fault": nullable(json!({ "type": "string", "description": "the fault, as the daemon words it" })),
                    "fault_detail": nullable(json!({ "type": "string", "description": "the fault's variant and numbers" })),
                    "cycle": nullable(count("the session cycle of the fault")),
                    "request": nullable(request()),
                    "evidence": {
                        "type": "array",
                        "description": "fault: the last cycle records up to and including the faulting one, oldest first",
                        "items": evidence_schema(),
                    },
                }),
            ),
            Self::Status => (
                "The loop's status snapshot (cumulative since the loop started) and the recorder's counts.",
                json!({
                    "time": time(),
                    "state": state(),
                    "fault": nullable(json!({ "type": "string" })),
                    "running": { "type": "boolean" },
                    "iterations": count("loop iterations (measurements, rejected datagrams, timeouts)"),
                    "counters": object("Session counters.", json!({
                        "cycles": count("measurements answered"),
                        "rejected": count("measurements rejected (non-finite values)"),
                        "ignored": count("duplicates and old datagrams"),
                        "missed": count("measurements missing"),
                        "longest_miss_run": count("longest run of consecutive misses"),
                        "torque_saturated": count("cycles with a saturated joint torque"),
                        "rate_limited": count("cycles with a rate-limited joint torque"),
                    })),
                    "timing": object("Timing histograms [µs].", json!({
                        "nominal_period_us": real("the nominal period [µs]"),
                        "latency": histogram("packet in to packet out"),
                        "period": histogram("between consecutive measurements"),
                        "jitter": histogram("|period − nominal|"),
                        "compute": histogram("decode to encode"),
                    })),
                    "model_check": object("Our model against the robot's (last check).", json!({
                        "mass_matrix": real("max |M_robot − M_ours| [kg·m²]"),
                        "gravity": real("max |g_robot − g_ours| [N·m]"),
                        "cycle": count("cycle of the check"),
                    })),
                    "decode_errors": count("datagrams that did not decode"),
                    "receive_errors": count("datagrams truncated, failed receives"),
                    "foreign": count("datagrams from sources other than the session's peer (and fri.robot), dropped"),
                    "send_errors": count("answers that could not be sent"),
                    "records_dropped_rt": count("cycle records dropped by the RT ring (the host drained too slowly)"),
                    "trajectory_time": nullable(real("time into the active trajectory [s]")),
                    "recorder": object("The recorder's own counts.", json!({
                        "records_written": count("cycle records written"),
                        "records_dropped": count("cycle records lost in the recorder (queue full, or it had stopped on an error)"),
                        "statuses_dropped": count("status snapshots the recorder could not take"),
                        "events_dropped": count("events the recorder could not take"),
                        "queue_peak": count("the most cycle records the recorder's queue has held"),
                    })),
                }),
            ),
            Self::Transforms => (
                "Transforms between frames (Foxglove's foxglove.FrameTransforms).",
                json!({
                    "transforms": {
                        "type": "array",
                        "items": object("The pose of child_frame_id in parent_frame_id.", json!({
                            "timestamp": stamp(),
                            "parent_frame_id": { "type": "string" },
                            "child_frame_id": { "type": "string" },
                            "translation": xyz("translation [m]"),
                            "rotation": quaternion(),
                        })),
                    },
                }),
            ),
            Self::Scene => (
                "Entities of the 3D scene (Foxglove's foxglove.SceneUpdate).",
                json!({
                    "deletions": { "type": "array", "maxItems": 0 },
                    "entities": { "type": "array", "items": entity_schema() },
                }),
            ),
            Self::RobotDescription => (
                "The robot's URDF (std_msgs/String).",
                json!({ "data": { "type": "string", "description": "the URDF text" } }),
            ),
        };
        let mut schema = object(description, properties);
        schema["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
        schema["title"] = json!(self.schema_name());
        schema
    }
}

/// An object with exactly `properties`, all required.
fn object(description: &str, properties: Value) -> Value {
    let required: Vec<&String> = properties.as_object().expect("properties").keys().collect();
    json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

fn nullable(schema: Value) -> Value {
    json!({ "anyOf": [schema, { "type": "null" }] })
}

fn time() -> Value {
    json!({ "type": "number", "minimum": 0, "description": "robot time since the session's first measurement [s]" })
}

fn real(description: &str) -> Value {
    json!({ "type": ["number", "null"], "description": format!("{description}; null: not finite") })
}

fn reals(description: &str) -> Value {
    json!({ "type": "array", "description": description, "items": { "type": ["number", "null"] } })
}

fn joints(description: &str) -> Value {
    json!({
        "type": "array",
        "description": description,
        "items": { "type": ["number", "null"] },
        "minItems": N,
        "maxItems": N,
    })
}

fn count(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

fn counter(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "maximum": u16::MAX, "description": description })
}

fn names(names: &[&str]) -> Value {
    json!({ "type": "string", "enum": names })
}

fn state() -> Value {
    names(&[
        "Waiting",
        "Monitoring",
        "Starting",
        "Engaging",
        "Running",
        "Stopping",
        "Braking",
        "Faulted",
        "Closing",
    ])
}

fn request() -> Value {
    names(&["Start", "Stop", "Recover", "Close"])
}

fn histogram(description: &str) -> Value {
    object(
        &format!("{description} [µs]: summary and bins"),
        json!({
            "count": count("samples"),
            "min_us": real("smallest (exact)"),
            "mean_us": real("mean (exact)"),
            "p50_us": real("median (to one bin width)"),
            "p90_us": real("90th percentile"),
            "p99_us": real("99th percentile"),
            "p999_us": real("99.9th percentile"),
            "max_us": real("largest (exact)"),
            "overflow": count("samples beyond the last bin"),
            "bin_width_us": real("bin width [µs]"),
            "bins": {
                "type": "array",
                "description": "samples per bin, bin i holding [i, i + 1) bin widths; up to the last non-empty bin",
                "items": { "type": "integer", "minimum": 0 },
            },
        }),
    )
}

fn evidence_schema() -> Value {
    object(
        "One cycle record (stacked task vectors).",
        json!({
            "time": time(),
            "seq": counter("the robot's sendSeqCount"),
            "answer_seq": counter("our reflSeqCount"),
            "state": state(),
            "fault": nullable(json!({ "type": "string" })),
            "fri_state": names(&["Off", "Monitor", "Command"]),
            "quality": names(&["Unacceptable", "Bad", "Ok", "Perfect"]),
            "q": joints("msrJntPos [rad]"),
            "dq": joints("estimated velocities [rad/s]"),
            "tau_commanded": joints("addJntTrq [N·m]"),
            "tau_measured": joints("msrJntTrq [N·m]"),
            "tau_external": joints("estExtJntTrq [N·m]"),
            "x": joints("stacked task coordinates"),
            "x_des": joints("stacked desired task coordinates"),
            "error": joints("stacked task errors [m, rad]"),
            "energy": joints("energy per level [J] (the first `levels` are meaningful)"),
            "levels": count("number of levels"),
            "latency_us": real("packet in to packet out [µs]"),
            "compute_us": real("decode to encode [µs]"),
        }),
    )
}

/// A Foxglove `time`.
fn stamp() -> Value {
    object(
        "time",
        json!({
            "sec": { "type": "integer", "minimum": 0, "maximum": u32::MAX },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
        }),
    )
}

fn xyz(description: &str) -> Value {
    object(
        description,
        json!({ "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } }),
    )
}

fn quaternion() -> Value {
    object(
        "unit quaternion",
        json!({
            "x": { "type": "number" },
            "y": { "type": "number" },
            "z": { "type": "number" },
            "w": { "type": "number" },
        }),
    )
}

fn pose() -> Value {
    object(
        "pose in the entity's frame",
        json!({ "position": xyz("position [m]"), "orientation": quaternion() }),
    )
}

fn color() -> Value {
    let unit = json!({ "type": "number", "minimum": 0, "maximum": 1 });
    object("RGBA", json!({ "r": unit, "g": unit, "b": unit, "a": unit }))
}

fn entity_schema() -> Value {
    let none = json!({ "type": "array", "maxItems": 0 });
    object(
        "A scene entity (foxglove.SceneEntity): spheres and cylinders locked to a frame.",
        json!({
            "timestamp": stamp(),
            "frame_id": { "type": "string" },
            "id": { "type": "string" },
            "lifetime": stamp(),
            "frame_locked": { "type": "boolean" },
            "metadata": none,
            "arrows": none,
            "cubes": none,
            "spheres": {
                "type": "array",
                "items": object("sphere", json!({ "pose": pose(), "size": xyz("diameters [m]"), "color": color() })),
            },
            "cylinders": {
                "type": "array",
                "items": object("cylinder along its z axis", json!({
                    "pose": pose(),
                    "size": xyz("diameters in x and y, length in z [m]"),
                    "bottom_scale": { "type": "number" },
                    "top_scale": { "type": "number" },
                    "color": color(),
                })),
            },
            "lines": none,
            "triangles": none,
            "texts": none,
            "models": none,
        }),
    )
}

/// The name of a session state, as the schemas spell it.
pub fn state_name(state: State) -> &'static str {
    match state {
        State::Waiting => "Waiting",
        State::Monitoring => "Monitoring",
        State::Starting => "Starting",
        State::Engaging => "Engaging",
        State::Running => "Running",
        State::Stopping => "Stopping",
        State::Braking => "Braking",
        State::Faulted => "Faulted",
        State::Closing => "Closing",
    }
}

fn fri_state_name(state: FriState) -> &'static str {
    match state {
        FriState::Off => "Off",
        FriState::Monitor => "Monitor",
        FriState::Command => "Command",
    }
}

fn quality_name(quality: Quality) -> &'static str {
    match quality {
        Quality::Unacceptable => "Unacceptable",
        Quality::Bad => "Bad",
        Quality::Ok => "Ok",
        Quality::Perfect => "Perfect",
    }
}

fn request_name(request: Request) -> &'static str {
    match request {
        Request::Start => "Start",
        Request::Stop => "Stop",
        Request::Recover => "Recover",
        Request::Close => "Close",
    }
}

#[derive(Serialize)]
struct JointStateMessage<'a> {
    time: f64,
    q: &'a [f64; N],
    dq: &'a [f64; N],
    tau_commanded: &'a [f32; N],
    tau_measured: &'a [f32; N],
    tau_external: &'a [f32; N],
}

#[derive(Serialize)]
struct LevelMessage<'a> {
    name: &'a str,
    x: &'a [f64],
    x_des: &'a [f64],
    error: &'a [f64],
    error_norm: f64,
    energy: f64,
}

/// The levels of one record, split by the hierarchy's rows.
struct Levels<'a> {
    record: &'a CycleRecord,
    levels: &'a [LevelInfo],
}

impl Serialize for Levels<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let count = usize::from(self.record.levels).min(self.levels.len());
        let mut seq = serializer.serialize_seq(Some(count))?;
        for (i, level) in self.levels[..count].iter().enumerate() {
            let rows = level.offset..level.offset + level.dim;
            let error = &self.record.error[rows.clone()];
            seq.serialize_element(&LevelMessage {
                name: &level.name,
                x: &self.record.x[rows.clone()],
                x_des: &self.record.x_des[rows],
                error,
                error_norm: error.iter().map(|e| e * e).sum::<f64>().sqrt(),
                energy: self.record.energy[i],
            })?;
        }
        seq.end()
    }
}

#[derive(Serialize)]
struct TaskMessage<'a> {
    time: f64,
    levels: Levels<'a>,
}

#[derive(Serialize)]
struct Statistics {
    answer_rate: f32,
    latency: f32,
    jitter: f32,
    miss_rate: f32,
    miss_counter: u32,
}

#[derive(Serialize)]
struct FriMessage {
    time: f64,
    seq: u16,
    answer_seq: u16,
    state: &'static str,
    quality: &'static str,
    statistics: Statistics,
}

#[derive(Serialize)]
struct TimingMessage {
    time: f64,
    latency_us: f32,
    compute_us: f32,
    decode_us: f32,
    prepare_us: f32,
    law_us: f32,
    shape_us: f32,
    encode_us: f32,
    send_us: f32,
    bookkeeping_us: f32,
}

#[derive(Serialize)]
struct EvidenceRecord<'a> {
    time: f64,
    seq: u16,
    answer_seq: u16,
    state: &'static str,
    fault: Option<String>,
    fri_state: &'static str,
    quality: &'static str,
    q: &'a [f64; N],
    dq: &'a [f64; N],
    tau_commanded: &'a [f32; N],
    tau_measured: &'a [f32; N],
    tau_external: &'a [f32; N],
    x: &'a [f64; N],
    x_des: &'a [f64; N],
    error: &'a [f64; N],
    energy: &'a [f64; N],
    levels: u8,
    latency_us: f32,
    compute_us: f32,
}

impl<'a> From<&'a CycleRecord> for EvidenceRecord<'a> {
    fn from(r: &'a CycleRecord) -> Self {
        Self {
            time: r.time,
            seq: r.seq,
            answer_seq: r.answer_seq,
            state: state_name(r.state),
            fault: r.fault.map(|f| f.to_string()),
            fri_state: fri_state_name(r.fri_state),
            quality: quality_name(r.quality),
            q: &r.q,
            dq: &r.dq,
            tau_commanded: &r.tau_sent,
            tau_measured: &r.tau_measured,
            tau_external: &r.tau_external,
            x: &r.x,
            x_des: &r.x_des,
            error: &r.error,
            energy: &r.energy,
            levels: r.levels,
            latency_us: r.latency_us,
            compute_us: r.compute_us,
        }
    }
}

#[derive(Serialize)]
struct EventMessage<'a> {
    time: f64,
    kind: &'static str,
    state: &'static str,
    previous_state: Option<&'static str>,
    fault: Option<String>,
    fault_detail: Option<String>,
    cycle: Option<u64>,
    request: Option<&'static str>,
    evidence: Vec<EvidenceRecord<'a>>,
}

#[derive(Serialize)]
struct HistogramMessage<'a> {
    #[serde(flatten)]
    summary: HistogramSummary,
    bins: &'a [u64],
}

impl<'a> HistogramMessage<'a> {
    fn new(h: &'a TimingHistogram) -> Self {
        let used = h.bins().iter().rposition(|&n| n > 0).map_or(0, |i| i + 1);
        Self { summary: h.summary(), bins: &h.bins()[..used] }
    }
}

#[derive(Serialize)]
struct TimingStatus<'a> {
    nominal_period_us: f64,
    latency: HistogramMessage<'a>,
    period: HistogramMessage<'a>,
    jitter: HistogramMessage<'a>,
    compute: HistogramMessage<'a>,
}

#[derive(Serialize)]
struct CountersMessage {
    cycles: u64,
    rejected: u64,
    ignored: u64,
    missed: u64,
    longest_miss_run: u64,
    torque_saturated: u64,
    rate_limited: u64,
}

#[derive(Serialize)]
struct ModelCheckMessage {
    mass_matrix: f64,
    gravity: f64,
    cycle: u64,
}

#[derive(Serialize)]
struct StatusMessage<'a> {
    time: f64,
    state: &'static str,
    fault: Option<String>,
    running: bool,
    iterations: u64,
    counters: CountersMessage,
    timing: TimingStatus<'a>,
    model_check: ModelCheckMessage,
    decode_errors: u64,
    receive_errors: u64,
    foreign: u64,
    send_errors: u64,
    records_dropped_rt: u64,
    trajectory_time: Option<f64>,
    recorder: RecorderCounts,
}

/// Appends one JSON value to `out`.
pub(super) fn write(out: &mut Vec<u8>, value: &impl Serialize) {
    // Serialising these structs into a Vec cannot fail: every key is a string and every
    // value a number, string, bool, null or sequence of them.
    serde_json::to_writer(out, value).expect("a JSON message serialises");
}

/// Encodes the messages of one cycle record into `out` (cleared first), one per cycle
/// topic: `/joint_state`, `/task`, `/fri`, `/timing`. Returns the end offset of each
/// message in `out`.
pub(crate) fn encode_cycle(
    record: &CycleRecord,
    levels: &[LevelInfo],
    out: &mut Vec<u8>,
) -> [(Topic, usize); 4] {
    out.clear();
    let r = record;
    write(
        out,
        &JointStateMessage {
            time: r.time,
            q: &r.q,
            dq: &r.dq,
            tau_commanded: &r.tau_sent,
            tau_measured: &r.tau_measured,
            tau_external: &r.tau_external,
        },
    );
    let joint_state = out.len();
    write(out, &TaskMessage { time: r.time, levels: Levels { record: r, levels } });
    let task = out.len();
    let s = &r.fri_statistics;
    write(
        out,
        &FriMessage {
            time: r.time,
            seq: r.seq,
            answer_seq: r.answer_seq,
            state: fri_state_name(r.fri_state),
            quality: quality_name(r.quality),
            statistics: Statistics {
                answer_rate: s.answer_rate,
                latency: s.latency,
                jitter: s.jitter,
                miss_rate: s.miss_rate,
                miss_counter: s.miss_counter,
            },
        },
    );
    let fri = out.len();
    let p = &r.phases;
    write(
        out,
        &TimingMessage {
            time: r.time,
            latency_us: r.latency_us,
            compute_us: r.compute_us,
            decode_us: p.decode_us,
            prepare_us: p.prepare_us,
            law_us: p.law_us,
            shape_us: p.shape_us,
            encode_us: p.encode_us,
            send_us: p.send_us,
            bookkeeping_us: p.bookkeeping_us,
        },
    );
    [
        (Topic::JointState, joint_state),
        (Topic::Task, task),
        (Topic::Fri, fri),
        (Topic::Timing, out.len()),
    ]
}

/// A `/session/events` message that the recorder writes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Event<'a> {
    /// The session went from `previous` (`None`: the first record) to `record.state`.
    StateChange { previous: Option<State>, record: &'a CycleRecord },
    /// A fault and its evidence.
    Fault { time: f64, state: State, fault: Fault, cycle: u64, evidence: &'a [CycleRecord] },
    /// An operator's request, at the robot time of the last record seen.
    Request { time: f64, state: State, request: Request },
}

/// Encodes `event` into `out` (cleared first).
pub(crate) fn encode_event(event: &Event<'_>, out: &mut Vec<u8>) {
    out.clear();
    let message = match *event {
        Event::StateChange { previous, record } => EventMessage {
            time: record.time,
            kind: "state_change",
            state: state_name(record.state),
            previous_state: previous.map(state_name),
            fault: record.fault.map(|f| f.to_string()),
            fault_detail: record.fault.map(|f| format!("{f:?}")),
            cycle: None,
            request: None,
            evidence: Vec::new(),
        },
        Event::Fault { time, state, fault, cycle, evidence } => EventMessage {
            time,
            kind: "fault",
            state: state_name(state),
            previous_state: None,
            fault: Some(fault.to_string()),
            fault_detail: Some(format!("{fault:?}")),
            cycle: Some(cycle),
            request: None,
            evidence: evidence.iter().map(EvidenceRecord::from).collect(),
        },
        Event::Request { time, state, request } => EventMessage {
            time,
            kind: "request",
            state: state_name(state),
            previous_state: None,
            fault: None,
            fault_detail: None,
            cycle: None,
            request: Some(request_name(request)),
            evidence: Vec::new(),
        },
    };
    write(out, &message);
}

/// Encodes a `/status` message into `out` (cleared first).
pub(crate) fn encode_status(status: &Status, recorder: RecorderCounts, out: &mut Vec<u8>) {
    out.clear();
    let t = &status.timing;
    let c = &status.counters;
    write(
        out,
        &StatusMessage {
            time: status.time,
            state: state_name(status.state),
            fault: status.fault.map(|f| f.to_string()),
            running: status.running,
            iterations: status.iterations,
            counters: CountersMessage {
                cycles: c.cycles,
                rejected: c.rejected,
                ignored: c.ignored,
                missed: c.missed,
                longest_miss_run: c.longest_miss_run,
                torque_saturated: c.torque_saturated,
                rate_limited: c.rate_limited,
            },
            timing: TimingStatus {
                nominal_period_us: t.nominal_period.as_nanos() as f64 * 1e-3,
                latency: HistogramMessage::new(&t.latency),
                period: HistogramMessage::new(&t.period),
                jitter: HistogramMessage::new(&t.jitter),
                compute: HistogramMessage::new(&t.compute),
            },
            model_check: ModelCheckMessage {
                mass_matrix: status.model_check.mass_matrix,
                gravity: status.model_check.gravity,
                cycle: status.model_check.cycle,
            },
            decode_errors: status.decode_errors,
            receive_errors: status.receive_errors,
            foreign: status.foreign,
            send_errors: status.send_errors,
            records_dropped_rt: status.records_dropped,
            trajectory_time: status.trajectory_time,
            recorder,
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every session state and request a recording can carry is in its schema's enum (a
    /// viewer validating the file would reject the message otherwise).
    #[test]
    fn every_state_and_request_is_in_the_schemas() {
        let listed = |v: Value| -> Vec<String> {
            v["enum"].as_array().unwrap().iter().map(|s| s.as_str().unwrap().to_owned()).collect()
        };
        let states = listed(state());
        for s in [
            State::Waiting,
            State::Monitoring,
            State::Starting,
            State::Engaging,
            State::Running,
            State::Stopping,
            State::Braking,
            State::Faulted,
            State::Closing,
        ] {
            // A state added to the session fails to compile here until it is listed.
            match s {
                State::Waiting
                | State::Monitoring
                | State::Starting
                | State::Engaging
                | State::Running
                | State::Stopping
                | State::Braking
                | State::Faulted
                | State::Closing => {}
            }
            assert!(states.contains(&state_name(s).to_owned()), "{s:?}");
        }
        let requests = listed(request());
        for r in [Request::Start, Request::Stop, Request::Recover, Request::Close] {
            assert!(requests.contains(&request_name(r).to_owned()), "{r:?}");
        }
    }
}

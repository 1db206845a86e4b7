//! The MCAP recorder: a session of the daemon against the simulated KRC recorded and read
//! back with the `mcap` crate (every channel, the message counts, every message valid
//! against its channel's schema, the values themselves, metadata and attachments), rotation
//! by time and by size without a lost message, drops counted when the queue is full, a
//! recording that survives `kill -9` up to its last complete chunk, the configuration's
//! checks, and `lwrd plot` on a recording; the arm in 3D (`/tf` at its rate and equal to the
//! model's forward kinematics, the targets, the scene and the URDF).

use crate::common::frames::compose;
use crate::common::repo_path;
use fri_protocol::InterfaceStatistics;
use lwrd::daemon::{CycleRecord, Daemon, Fault, FaultReport, Request, State, Status};
use lwrd::record::{Compression, RecordConfig, RecordError, Recorder, RecordingInfo, Topic};
use lwrd::rt::Backlog;
use lwrd::sim::peer::{Backpressure, Clock, Overrides, Peer, SimConfig};
use serde_json::Value;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// A fresh directory for one test's files.
fn out_dir(test: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record_mcap").join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn info() -> RecordingInfo {
    crate::common::shipped_info()
}

fn config(dir: &Path) -> RecordConfig {
    RecordConfig { directory: dir.to_owned(), ..RecordConfig::default() }
}

/// One message read back.
struct Message {
    topic: String,
    sequence: u32,
    log_time: u64,
    json: Value,
}

/// What one file holds.
struct Contents {
    messages: Vec<Message>,
    /// Schema JSON per topic, as stored in the file.
    schemas: BTreeMap<String, Value>,
    metadata: BTreeMap<String, String>,
    attachments: BTreeMap<String, (String, Vec<u8>)>,
}

impl Contents {
    fn topic(&self, topic: Topic) -> impl Iterator<Item = &Message> {
        self.messages.iter().filter(move |m| m.topic == topic.name())
    }

    fn count(&self, topic: Topic) -> usize {
        self.topic(topic).count()
    }
}

/// Reads a finished file: messages with the plain `MessageStream` (end magic required),
/// metadata and attachments through the summary's indexes.
fn read(path: &Path) -> Contents {
    let bytes = std::fs::read(path).unwrap();
    let mut messages = Vec::new();
    let mut schemas = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        messages.push(Message {
            topic: m.channel.topic.clone(),
            sequence: m.sequence,
            log_time: m.log_time,
            json: serde_json::from_slice(&m.data).unwrap(),
        });
    }
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished file has a summary");
    for channel in summary.channels.values() {
        assert_eq!(channel.message_encoding, "json");
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let json = serde_json::from_slice(&schema.data).unwrap();
        assert!(schemas.insert(channel.topic.clone(), json).is_none(), "two {}", channel.topic);
    }
    let mut metadata = BTreeMap::new();
    for index in &summary.metadata_indexes {
        let m = mcap::read::metadata(&bytes, index).unwrap();
        assert_eq!(m.name, "lwrd");
        metadata = m.metadata;
    }
    let mut attachments = BTreeMap::new();
    for index in &summary.attachment_indexes {
        let a = mcap::read::attachment(&bytes, index).unwrap();
        attachments.insert(a.name.clone(), (a.media_type.clone(), a.data.into_owned()));
    }
    Contents { messages, schemas, metadata, attachments }
}

/// Checks every message against the schema its channel carries (in the file).
fn validate_all(contents: &Contents) {
    let validators: BTreeMap<&String, jsonschema::Validator> = contents
        .schemas
        .iter()
        .map(|(topic, schema)| (topic, jsonschema::validator_for(schema).unwrap()))
        .collect();
    for m in &contents.messages {
        let validator = &validators[&m.topic];
        if let Some(error) = validator.iter_errors(&m.json).next() {
            panic!(
                "{} message {} invalid: {error} at {}",
                m.topic,
                m.sequence,
                error.instance_path()
            );
        }
    }
}

/// A recorded session of the daemon against the simulated KRC (lockstep): hold, a
/// motion, stop; the records and statuses the host saw; a fault report made of the last
/// records; the recorder's files.
struct Session {
    records: Vec<CycleRecord>,
    last: Status,
    files: Vec<PathBuf>,
    fault: FaultReport,
}

fn session() -> &'static Session {
    static SESSION: OnceLock<Session> = OnceLock::new();
    SESSION.get_or_init(|| {
        let dir = out_dir("session");
        let mut config = crate::common::shipped().daemon;
        config.fri.bind = "127.0.0.1:0".parse().unwrap();
        config.fri.dscp = None;
        config.rt.require_rt = false;
        config.rt.lock_memory = false;
        config.safety.max_missed = 1000;
        let mut d = Daemon::spawn(&config).unwrap();
        let recorder = RefCell::new(
            Recorder::spawn(
                &RecordConfig {
                    status_seconds: 0.05,
                    directory: dir.clone(),
                    ..RecordConfig::default()
                },
                info(),
                &d.record_backlog(),
            )
            .unwrap(),
        );
        let mut sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
        sim.apply(&Overrides {
            remote: Some(d.local_addr()),
            clock: Some(Clock::Lockstep),
            // Other tests share the two cores: let the lockstep wait for a starved daemon.
            timeout_ms: Some(5000),
            quiet: true,
            ..Overrides::default()
        });
        let mut peer = Peer::new(&sim).unwrap();
        // A lockstep session records every cycle: the simulated KRC waits for the recorder.
        peer.set_backpressure(Backpressure { backlog: d.record_backlog(), high_water: 2048 });
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let peer = std::thread::spawn(move || peer.run(&flag).unwrap());
        let mut records = Vec::new();
        let long = Duration::from_secs(60);
        let mut wait =
            |d: &mut Daemon, recorder: &RefCell<Recorder>, what, done: &dyn Fn(&Status) -> bool| {
                d.wait_for(
                    what,
                    long,
                    |r| {
                        records.push(r);
                        recorder.borrow_mut().push(r);
                    },
                    |s| {
                        let mut recorder = recorder.borrow_mut();
                        recorder.submit();
                        recorder.status(s);
                        done(s)
                    },
                )
                .unwrap()
            };
        wait(&mut d, &recorder, "monitoring", &|s| s.state == State::Monitoring);
        d.request(Request::Start).unwrap();
        recorder.borrow_mut().request(Request::Start);
        let engaged = wait(&mut d, &recorder, "running", &|s| s.state == State::Running);
        let hold_until = engaged.counters.cycles + 500;
        wait(&mut d, &recorder, "a hold", &|s| s.counters.cycles > hold_until);
        crate::common::udp::start_exp1(&mut d);
        wait(&mut d, &recorder, "the motion", &|s| s.trajectory_time.is_some_and(|t| t > 1.5));
        d.request(Request::Stop).unwrap();
        recorder.borrow_mut().request(Request::Stop);
        wait(&mut d, &recorder, "monitoring again", &|s| s.state == State::Monitoring);
        let (_, last) = d.shutdown().unwrap();
        stop.store(true, Ordering::Relaxed);
        peer.join().unwrap();
        // A fault report as the daemon makes one: the last 250 records, the fault in the last.
        let mut evidence = records[records.len() - 250..].to_vec();
        let fault = Fault::TaskError { level: 1, error: 0.2, bound: 0.1 };
        evidence.last_mut().unwrap().fault = Some(fault);
        let report = FaultReport { fault, cycle: last.counters.cycles, records: evidence };
        let mut recorder = recorder.into_inner();
        recorder.fault(report.clone());
        let summary = recorder.finish(&last).unwrap();
        assert_eq!(summary.counts.records_dropped, 0);
        assert_eq!(summary.counts.records_written, records.len() as u64);
        Session { records, last, files: summary.files, fault: report }
    })
}

#[test]
fn a_recorded_session_reads_back_with_every_channel_and_valid_messages() {
    let s = session();
    assert_eq!(s.files.len(), 1, "one file without rotation");
    assert!(s.files[0].file_name().unwrap().to_str().unwrap().starts_with("lwrd-"));
    let c = read(&s.files[0]);
    // Every channel, each with its schema.
    for topic in Topic::ALL {
        assert!(c.schemas.contains_key(topic.name()), "no {} channel", topic.name());
        assert_eq!(c.schemas[topic.name()]["title"], topic.schema_name());
    }
    validate_all(&c);
    // One message per record on each cycle topic, in order.
    let n = s.records.len();
    assert!(n > 2000, "{n} records");
    for topic in [Topic::JointState, Topic::Task, Topic::Fri, Topic::Timing] {
        assert_eq!(c.count(topic), n, "{}", topic.name());
        let seqs: Vec<u32> = c.topic(topic).map(|m| m.sequence).collect();
        assert_eq!(seqs, (1..=n as u32).collect::<Vec<_>>(), "{} sequences", topic.name());
    }
    // The values are the records' own, the log time is the robot time in ns. (serde_json
    // writes the shortest text that reads back exactly, but its default parser can be one
    // ulp off.)
    let same = |a: f64, b: f64| (a - b).abs() <= f64::EPSILON * a.abs().max(b.abs());
    for (m, r) in c.topic(Topic::JointState).zip(&s.records) {
        assert_eq!(m.log_time, (r.time * 1e9).round() as u64);
        assert!(same(m.json["time"].as_f64().unwrap(), r.time));
        let q: Vec<f64> = serde_json::from_value(m.json["q"].clone()).unwrap();
        assert!(q.iter().zip(&r.q).all(|(a, b)| same(*a, *b)), "{q:?} {:?}", r.q);
        let tau: Vec<f32> = serde_json::from_value(m.json["tau_commanded"].clone()).unwrap();
        assert_eq!(tau, r.tau_sent);
    }
    for (m, r) in c.topic(Topic::Fri).zip(&s.records) {
        assert_eq!(m.json["seq"], r.seq);
        assert_eq!(m.json["answer_seq"], r.answer_seq);
    }
    // Task: the levels of the hierarchy, each with its rows; the error norm is the norm of
    // the record's rows.
    let levels = info().levels;
    for (m, r) in c.topic(Topic::Task).zip(&s.records).skip(n / 2).take(50) {
        let got = m.json["levels"].as_array().unwrap();
        assert_eq!(got.len(), usize::from(r.levels).min(levels.len()));
        for (l, info) in got.iter().zip(&levels) {
            assert_eq!(l["name"], info.name.as_str());
            let rows = &r.error[info.offset..info.offset + info.dim];
            let norm = rows.iter().map(|e| e * e).sum::<f64>().sqrt();
            assert!((l["error_norm"].as_f64().unwrap() - norm).abs() <= 1e-15 * norm.max(1.0));
            assert_eq!(l["error"].as_array().unwrap().len(), info.dim);
        }
    }
    // Events: every state change of the record stream, the two requests, the fault.
    let mut changes = Vec::new();
    let mut previous = None;
    for r in &s.records {
        if previous != Some(r.state) {
            changes.push(format!("{:?}", r.state));
            previous = Some(r.state);
        }
    }
    let events: Vec<&Message> = c.topic(Topic::Events).collect();
    let recorded: Vec<String> = events
        .iter()
        .filter(|e| e.json["kind"] == "state_change")
        .map(|e| e.json["state"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(recorded, changes);
    assert!(changes.len() >= 5, "{changes:?}");
    let requests: Vec<&str> = events
        .iter()
        .filter(|e| e.json["kind"] == "request")
        .map(|e| e.json["request"].as_str().unwrap())
        .collect();
    assert_eq!(requests, ["Start", "Stop"]);
    let faults: Vec<&&Message> = events.iter().filter(|e| e.json["kind"] == "fault").collect();
    assert_eq!(faults.len(), 1);
    let evidence = faults[0].json["evidence"].as_array().unwrap();
    assert_eq!(evidence.len(), 250);
    assert!(same(evidence[249]["time"].as_f64().unwrap(), s.fault.records[249].time));
    assert_eq!(faults[0].json["fault"], s.fault.fault.to_string());
    assert_eq!(faults[0].json["cycle"], s.fault.cycle);
    // Status: periodic, and the closing one with the final counters.
    let statuses: Vec<&Message> = c.topic(Topic::Status).collect();
    assert!(statuses.len() >= 3, "{} statuses", statuses.len());
    let closing = &statuses.last().unwrap().json;
    assert_eq!(closing["counters"]["cycles"], s.last.counters.cycles);
    assert_eq!(closing["records_dropped_rt"], s.last.records_dropped);
    assert_eq!(closing["recorder"]["records_written"], n as u64);
    assert_eq!(closing["recorder"]["records_dropped"], 0);
    assert_eq!(closing["timing"]["latency"]["count"], s.last.timing.latency.count());
    let bins: u64 = closing["timing"]["latency"]["bins"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_u64().unwrap())
        .sum();
    assert_eq!(bins + s.last.timing.latency.overflow(), s.last.timing.latency.count());
    // Metadata and attachments.
    assert_eq!(c.metadata["format"], "lwrd recording 1");
    let limits: Vec<f64> = serde_json::from_str(&c.metadata["torque_limit"]).unwrap();
    assert_eq!(limits, info().torque_limit);
    assert_eq!(limits.len(), 7);
    let levels_meta: Vec<Value> = serde_json::from_str(&c.metadata["levels"]).unwrap();
    assert_eq!(levels_meta.len(), 3);
    for (name, media, file) in [
        ("lwrd.toml", "application/toml", "config/lwrd.toml"),
        ("hierarchy-lwr.toml", "application/toml", "config/hierarchy-lwr.toml"),
        ("kuka_lwr4plus.urdf", "application/xml", "models/kuka_lwr4plus.urdf"),
    ] {
        let (m, data) = c.attachments.get(name).unwrap_or_else(|| panic!("no attachment {name}"));
        assert_eq!(m, media);
        assert_eq!(data, &std::fs::read(repo_path(file)).unwrap(), "{name}");
    }
}

#[test]
fn a_recording_draws_the_arm_at_the_frames_rate_with_the_model_kinematics() {
    let s = session();
    let c = read(&s.files[0]);
    let model = crate::common::lwr();
    let tcp = model.frame_id("tcp").unwrap();
    // /tf at frames_hz (100 Hz by default) in robot time: every 10th record of the
    // gap-free lockstep session, its sequence the record's cycle.
    let tf: Vec<&Message> = c.topic(Topic::Transforms).collect();
    let n = s.records.len();
    assert_eq!(tf.len(), n.div_ceil(10), "{} /tf for {n} records", tf.len());
    let by_cycle: BTreeMap<u64, &CycleRecord> = s.records.iter().map(|r| (r.cycle, r)).collect();
    for (k, m) in tf.iter().enumerate() {
        let r = by_cycle[&u64::from(m.sequence)];
        assert_eq!(r.cycle, s.records[10 * k].cycle, "/tf {k} on the 10th record");
        assert_eq!(m.log_time, (r.time * 1e9).round() as u64);
        let transforms = m.json["transforms"].as_array().unwrap();
        // One per URDF joint (8: seven moving, the fixed TCP) and one target frame.
        assert_eq!(transforms.len(), 9);
        let q = nalgebra::SVector::<f64, 7>::from(r.q);
        let expected = model.frame_pose(&q, tcp);
        let got = compose(transforms, "tcp");
        assert!((got.translation.vector - expected.translation.vector).norm() < 1e-9);
        assert!((got.rotation.matrix() - expected.rotation.matrix()).norm() < 1e-9);
        // The TCP translation level's target: x_des, in the root link.
        let target = compose(transforms, "target/tcp_translation");
        let x_des = nalgebra::Vector3::new(r.x_des[0], r.x_des[1], r.x_des[2]);
        assert!((target.translation.vector - x_des).norm() < 1e-12, "target at x_des");
    }
    // The URDF as text and the arm's primitives, from the file's first message on and with
    // every /status.
    let first = &c.messages[0];
    assert!(
        [Topic::Scene.name(), Topic::RobotDescription.name()].contains(&first.topic.as_str()),
        "{}",
        first.topic
    );
    let descriptions: Vec<&Message> = c.topic(Topic::RobotDescription).collect();
    assert_eq!(descriptions.len(), c.count(Topic::Status) + 1);
    assert_eq!(
        descriptions[0].json["data"].as_str().unwrap(),
        std::fs::read_to_string(repo_path("models/kuka_lwr4plus.urdf")).unwrap()
    );
    let scene = &c.topic(Topic::Scene).next().unwrap().json;
    let entities = scene["entities"].as_array().unwrap();
    assert_eq!(entities.len(), 9, "one per joint, one per target");
    let cylinders: usize = entities.iter().map(|e| e["cylinders"].as_array().unwrap().len()).sum();
    // Every joint with an offset from its parent (the TCP sits on the flange).
    assert_eq!(cylinders, 7);
    assert!(entities.iter().all(|e| e["frame_locked"] == true));
}

/// `n` synthetic records, 1 ms apart, starting at `t0` [s] (cycle `1000 t0 + 1`).
fn synthetic(n: usize, t0: f64) -> Vec<CycleRecord> {
    (0..n)
        .map(|k| {
            let t = t0 + k as f64 * 1e-3;
            let mut r = CycleRecord::EMPTY;
            r.cycle = (t0 * 1e3).round() as u64 + k as u64 + 1;
            r.time = t;
            r.seq = k as u16;
            r.state = if k < 10 { State::Monitoring } else { State::Running };
            r.fri_state = fri_protocol::FriState::Command;
            r.quality = fri_protocol::Quality::Perfect;
            r.fri_statistics = InterfaceStatistics { answer_rate: 1.0, ..Default::default() };
            for j in 0..7 {
                r.q[j] = (t * (1.0 + j as f64)).sin();
                r.dq[j] = (t * (1.0 + j as f64)).cos();
                r.tau_sent[j] = (10.0 * r.q[j]) as f32;
                r.tau_measured[j] = r.tau_sent[j] + 0.1;
                r.error[j] = 1e-3 * r.q[j];
            }
            r.energy[..3].copy_from_slice(&[1e-3, 1e-4, 1e-5]);
            r.levels = 3;
            r.latency_us = 20.0 + (k % 7) as f32;
            r.compute_us = 10.0;
            r
        })
        .collect()
}

fn record_all(config: &RecordConfig, records: &[CycleRecord]) -> lwrd::record::RecordSummary {
    let mut recorder = Recorder::spawn(config, info(), &Backlog::default()).unwrap();
    for chunk in records.chunks(100) {
        for r in chunk {
            recorder.push(*r);
        }
        recorder.submit();
    }
    recorder.finish(&Status::initial(Duration::from_millis(1))).unwrap()
}

#[test]
fn rotation_by_time_makes_the_expected_files_and_loses_nothing() {
    let dir = out_dir("rotate_time");
    // 10 s of records, 2 s per file: [0, 2), [2, 4), ... [8, 10) → 5 files.
    let records = synthetic(10_000, 0.0);
    let cfg = RecordConfig { rotate_seconds: 2.0, queue_records: 10_000, ..config(&dir) };
    let summary = record_all(&cfg, &records);
    let names: Vec<String> =
        summary.files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into()).collect();
    assert_eq!(
        names,
        ["lwrd-0000.mcap", "lwrd-0001.mcap", "lwrd-0002.mcap", "lwrd-0003.mcap", "lwrd-0004.mcap"]
    );
    let mut next_seq = 1;
    let mut next_record = 0;
    for (i, path) in summary.files.iter().enumerate() {
        let c = read(path);
        validate_all(&c);
        assert_eq!(c.metadata["file_index"], i.to_string());
        assert_eq!(c.attachments.len(), 3, "{}", path.display());
        for topic in Topic::ALL {
            assert!(c.schemas.contains_key(topic.name()), "{}: {}", path.display(), topic.name());
        }
        let js: Vec<&Message> = c.topic(Topic::JointState).collect();
        if i < 4 {
            assert_eq!(js.len(), 2000, "{}", path.display());
        }
        for m in js {
            assert_eq!(m.sequence, next_seq, "{}", path.display());
            assert_eq!(m.log_time, (records[next_record].time * 1e9).round() as u64);
            next_seq += 1;
            next_record += 1;
        }
        let span = c.topic(Topic::JointState).map(|m| m.log_time).max().unwrap()
            - c.topic(Topic::JointState).map(|m| m.log_time).min().unwrap();
        assert!(span < 2_000_000_000, "file {i} spans {span} ns");
    }
    assert_eq!(next_record, records.len(), "every record in exactly one file");
    // A second recorder in the same directory continues the numbering: nothing is overwritten.
    let again = record_all(&cfg, &records[..10]);
    assert_eq!(again.files, [dir.join("lwrd-0005.mcap")]);
}

#[test]
fn rotation_by_size_keeps_files_near_the_limit_and_loses_nothing() {
    let dir = out_dir("rotate_size");
    let records = synthetic(20_000, 0.0);
    let cfg = RecordConfig {
        rotate_bytes: 200_000,
        chunk_bytes: 64 * 1024,
        compression: Compression::Lz4,
        queue_records: 20_000,
        ..config(&dir)
    };
    let summary = record_all(&cfg, &records);
    assert!(summary.files.len() >= 3, "{} files", summary.files.len());
    let mut total = 0;
    let mut next_seq = 1;
    for (i, path) in summary.files.iter().enumerate() {
        let size = std::fs::metadata(path).unwrap().len();
        if i + 1 < summary.files.len() {
            // Rotated after the chunk that reached the limit: at least the limit, and less
            // than one (compressed) chunk and the file's summary past it.
            assert!((200_000..200_000 + 64 * 1024).contains(&size), "{}: {size} B", path.display());
        }
        let c = read(path);
        for m in c.topic(Topic::Timing) {
            assert_eq!(m.sequence, next_seq);
            next_seq += 1;
            total += 1;
        }
    }
    assert_eq!(total, records.len());
}

#[test]
fn a_full_queue_drops_and_counts_and_never_blocks() {
    let dir = out_dir("drops");
    // Room for 100 records and a slow disk: what does not fit is dropped and counted, one
    // record at a time, and leaves a gap in the sequence numbers; pushing never waits.
    let cfg = RecordConfig { queue_records: 100, write_delay_us: 1000, ..config(&dir) };
    let backlog = Backlog::default();
    let mut recorder = Recorder::spawn(&cfg, info(), &backlog).unwrap();
    let records = synthetic(1000, 0.0);
    let started = Instant::now();
    for r in &records {
        recorder.push(*r);
    }
    recorder.submit();
    let pushing = started.elapsed();
    let stats = recorder.stats();
    assert!(stats.counts.records_dropped >= 500, "{stats:?}");
    assert_eq!(stats.counts.queue_peak, 100, "{stats:?}");
    assert!(pushing < Duration::from_millis(500), "pushing took {pushing:?}");
    // The records in the queue are on their way until written.
    assert!(backlog.records() > 0);
    let summary = recorder.finish(&Status::initial(Duration::from_millis(1))).unwrap();
    assert_eq!(backlog.records(), 0);
    let c = read(&summary.files[0]);
    let seqs: Vec<u32> = c.topic(Topic::JointState).map(|m| m.sequence).collect();
    let written = seqs.len() as u64;
    assert_eq!(written + summary.counts.records_dropped, records.len() as u64);
    assert_eq!(written, summary.counts.records_written);
    let gaps: u64 = seqs.windows(2).map(|w| u64::from(w[1] - w[0] - 1)).sum();
    let tail = records.len() as u64 - u64::from(*seqs.last().unwrap());
    assert_eq!(gaps + tail + u64::from(seqs[0] - 1), summary.counts.records_dropped);
    let closing = &c.topic(Topic::Status).last().unwrap().json;
    assert_eq!(closing["recorder"]["records_dropped"], summary.counts.records_dropped);
    assert_eq!(closing["recorder"]["records_written"], written);
    assert_eq!(closing["recorder"]["queue_peak"], 100);
}

#[test]
fn bad_configuration_is_refused_naming_the_key() {
    let parse = |text: &str| toml::from_str::<RecordConfig>(text);
    assert_eq!(parse("").unwrap(), RecordConfig::default());
    let e = parse("chunk_size = 10").unwrap_err().to_string();
    assert!(e.contains("chunk_size"), "{e}");
    let e = parse("compression = \"gzip\"").unwrap_err().to_string();
    assert!(e.contains("gzip"), "{e}");
    let dir = out_dir("bad_config");
    for (cfg, key) in [
        (RecordConfig { chunk_bytes: 10, ..config(&dir) }, "chunk_bytes"),
        (RecordConfig { flush_seconds: 0.0, ..config(&dir) }, "flush_seconds"),
        (RecordConfig { rotate_seconds: f64::NAN, ..config(&dir) }, "rotate_seconds"),
        (RecordConfig { queue_records: 0, ..config(&dir) }, "queue_records"),
        (RecordConfig { queue_records: (1 << 19) + 1, ..config(&dir) }, "queue_records"),
        (RecordConfig { write_delay_us: 100_001, ..config(&dir) }, "write_delay_us"),
        (RecordConfig { prefix: "a/b".into(), ..config(&dir) }, "prefix"),
    ] {
        match Recorder::spawn(&cfg, info(), &Backlog::default()) {
            Err(RecordError::Config { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
    let mut bad = info();
    bad.torque_limit.pop();
    assert!(matches!(
        Recorder::spawn(&config(&dir), bad, &Backlog::default()),
        Err(RecordError::Info { what: "torque_limit", len: 6 })
    ));
    // Nothing was created for the refused ones.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    // A directory that cannot be created names itself.
    let blocker = dir.join("file");
    std::fs::write(&blocker, b"").unwrap();
    let e =
        Recorder::spawn(&config(&blocker.join("sub")), info(), &Backlog::default()).unwrap_err();
    assert!(e.to_string().contains("file/sub"), "{e}");
}

/// The child of the kill test (run by it, ignored otherwise): records synthetic cycles
/// into `LWRD_KILL_DIR` as fast as it can with small chunks, printing `flushed N` whenever
/// more records are on disk, until it is killed.
#[test]
#[ignore = "the kill -9 test runs it as its child"]
fn kill_child() {
    let Some(dir) = std::env::var_os("LWRD_KILL_DIR") else { return };
    let cfg = RecordConfig {
        directory: dir.into(),
        chunk_bytes: 32 * 1024,
        flush_seconds: 10.0,
        ..RecordConfig::default()
    };
    let mut recorder = Recorder::spawn(&cfg, info(), &Backlog::default()).unwrap();
    let mut flushed = 0;
    let mut k = 0usize;
    loop {
        for r in synthetic(100, k as f64 * 1e-3) {
            recorder.push(r);
        }
        k += 100;
        recorder.submit();
        let now = recorder.stats().records_flushed;
        if now > flushed {
            flushed = now;
            println!("flushed {now}");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Messages readable from the start of `bytes` (a recording cut short), checking that each
/// channel's sequence numbers run without a gap (`/tf`'s, the cycles of every
/// `frames_hz`-th record, only rise).
fn readable_prefix(bytes: &[u8]) -> usize {
    let Ok(stream) =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
    else {
        return 0;
    };
    let mut next: BTreeMap<String, u32> = BTreeMap::new();
    let mut n = 0;
    for m in stream {
        let Ok(m) = m else { break };
        let seq = next.entry(m.channel.topic.clone()).or_insert(1);
        if m.channel.topic == Topic::Transforms.name() {
            assert!(m.sequence >= *seq, "/tf after {n} messages: {} after {}", m.sequence, *seq);
            *seq = m.sequence + 1;
        } else {
            assert_eq!(m.sequence, *seq, "{} after {n} messages", m.channel.topic);
            *seq += 1;
        }
        n += 1;
    }
    n
}

#[test]
fn a_killed_recorder_leaves_a_file_readable_up_to_its_last_chunk() {
    let dir = out_dir("kill");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "record_mcap::kill_child",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("LWRD_KILL_DIR", &dir)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut flushed = 0u64;
    let mut reports = 0;
    while reports < 5 {
        let line = lines.next().expect("the child ended early").unwrap();
        if let Some(n) = line.strip_prefix("flushed ") {
            flushed = n.parse().unwrap();
            reports += 1;
        }
    }
    // SIGKILL, mid-write: no destructor, no summary, no footer.
    child.kill().unwrap();
    child.wait().unwrap();
    let path = dir.join("lwrd-0000.mcap");
    let bytes = std::fs::read(&path).unwrap();
    // A finished-file reader refuses it: there is no summary.
    assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());
    // Read sequentially without the end magic, the messages come until the first
    // incomplete record; every record reported on disk is there, in order, none twice.
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    let mut times = Vec::new();
    let mut ended_with = None;
    for m in stream {
        match m {
            Ok(m) if m.channel.topic == "/joint_state" => {
                assert_eq!(m.sequence as usize, times.len() + 1);
                times.push(m.log_time);
            }
            Ok(_) => {}
            Err(e) => {
                ended_with = Some(e.to_string());
                break;
            }
        }
    }
    assert!(
        times.len() as u64 >= flushed,
        "{} records read back, {flushed} were on disk ({ended_with:?})",
        times.len()
    );
    for (k, t) in times.iter().enumerate() {
        assert_eq!(*t, k as u64 * 1_000_000, "record {k}");
    }
    // Cut short anywhere (every 4 KiB), a recording reads as a prefix of what was written:
    // no panic, sequence numbers without gaps, more bytes never fewer messages.
    let mut previous = 0;
    for cut in (0..bytes.len()).step_by(4096).chain([bytes.len()]) {
        let n = readable_prefix(&bytes[..cut]);
        assert!(n >= previous, "{cut} bytes: {n} messages, fewer than {previous}");
        previous = n;
    }
    // And `lwrd plot` draws it.
    let out = dir.join("plots");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .arg("plot")
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(stdout.lines().count(), 5, "{stdout}");
    // Cut short: no closing /status, but no gap either.
    assert!(stdout.contains(" 0 missing (gaps in the cycle sequence)"), "{stdout}");
    eprintln!(
        "killed after {flushed} records on disk; {} read back from {} bytes; stream ended with {:?}",
        times.len(),
        bytes.len(),
        ended_with
    );
}

#[test]
fn lwrd_plot_writes_the_pngs_of_a_recording() {
    let s = session();
    let out = out_dir("plot");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .arg("plot")
        .arg(&s.files[0])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    for name in ["errors.png", "energies.png", "torques.png", "latency.png"] {
        let path = out.join(name);
        assert!(stdout.contains(&path.display().to_string()), "{name} not printed: {stdout}");
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() > 1000, "{name}: {} bytes", bytes.len());
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}");
    }
    // A file that is not a recording is refused by name.
    let bad = out.join("not.mcap");
    std::fs::write(&bad, b"hello").unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .arg("plot")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("not.mcap"), "{stderr}");
}

//! The MCAP recorder: a thread of its own that writes the daemon's cycle records, session
//! events and status snapshots to chunked, compressed MCAP files.
//!
//! # Feeding it
//!
//! [`Recorder::spawn`] opens the first file (so that a bad directory fails at once) and
//! starts the thread. The host side feeds the returned [`Recorder`] and never waits on it:
//!
//! ```no_run
//! # use lwrd::record::{RecordConfig, Recorder, RecordingInfo};
//! # fn demo(daemon: &mut lwrd::daemon::Daemon, config: &lwrd::daemon::DaemonConfig)
//! # -> Result<(), Box<dyn std::error::Error>> {
//! let info = RecordingInfo::from_daemon_config(config, "config/lwrd.toml".as_ref())?;
//! let mut recorder = Recorder::spawn(&RecordConfig::default(), info, &daemon.record_backlog())?;
//! // In the host loop:
//! daemon.drain_records(|r| recorder.push(r));
//! recorder.submit(); // wakes the recorder thread
//! recorder.status(&daemon.status()); // at most once per `status_seconds`
//! // At the end:
//! let summary = recorder.finish(&daemon.status())?;
//! # Ok(()) }
//! ```
//!
//! Cycle records go through a ring of `queue_records` records (allocated and prefaulted
//! when the recorder starts: 8192 by default, 8 s at 1 kHz) that [`Recorder::push`] fills
//! without waiting: when it is full the record is dropped and counted
//! (`recorder.records_dropped` in `/status`). Status snapshots and events go through a
//! second, short queue, each after the records pushed before it (so an event is written
//! between the records it came between); one that finds it full is dropped and counted
//! too. The recorder allocates; it is not for the RT thread (the RT thread's ring is
//! drained on the host side, as above). Each record in the ring is counted in the
//! [`Backlog`] the recorder was given, until it is written: a lockstep simulation waits on
//! that count, so that it never outruns the disk (the simulated KRC's `Backpressure`).
//!
//! A record lost anywhere on its way (the RT ring, this queue, a failed write) leaves a
//! gap in the sequence numbers of the per-cycle channels, which are the records' session
//! cycles ([`CycleRecord::cycle`]); the drops are counted where they happen.
//!
//! # Files
//!
//! `<directory>/<prefix>-<n>.mcap`, `n` with four digits (`lwrd-0000.mcap`): the first file
//! of a recorder takes the number after the highest one already in the directory, so a
//! restarted daemon never overwrites a recording; every rotation takes the next number. A
//! file is rotated (finished with its summary and footer, the next one opened) before the
//! messages that would make it span more than `rotate_seconds` of robot time, or after the
//! chunk that brings it to `rotate_bytes` on disk; 0 turns either off. Every file is
//! complete on its own: the same schemas and channels, the `lwrd` metadata and the
//! attachments. The message sequence numbers run on across the files of one recorder: on
//! the per-cycle channels they are the record's session cycle (as `u32`), so a gap shows a
//! lost record; on `/session/events` and `/status` they count that channel's messages.
//!
//! - Metadata `lwrd` (string → string, values JSON where structured): `format`
//!   (`lwrd recording 1`), `robot`, `joint_names`, `torque_limit` (the session's
//!   saturation, \[N·m\], what `lwrd plot` draws the limits from), `levels` (`name`, `unit`,
//!   `offset`, `dim` of each level's rows in the stacked task vectors), `file_index`,
//!   `started_unix_ns` (when the recorder started), `time` (what the times mean).
//! - Attachments: the files of [`RecordingInfo::attachments`]; from
//!   [`RecordingInfo::from_daemon_config`] the daemon's configuration (`lwrd.toml`, media
//!   type `application/toml`), its hierarchy file (`application/toml`) and the URDF
//!   (`application/xml`), each under its file name.
//! - Channels: see [`super::messages`]. Log time: the robot's time since the session's first
//!   measurement \[ns\] (`time` × 10⁹). Publish time: the wall clock when the recorder wrote
//!   the message \[ns since the Unix epoch\], which maps robot time to wall time.
//!
//! # Chunks and crashes
//!
//! The recorder closes the open chunk itself: when it holds `chunk_bytes` of uncompressed
//! records, or `flush_seconds` after it was opened. A chunk is compressed in memory and
//! written with one `write` to the file (no user-space buffer), so after a crash or
//! `kill -9` the file holds every closed chunk and at most a torn last one, and nothing of
//! the open chunk: at most `flush_seconds` or `chunk_bytes` of data are lost. Such a file
//! has no summary or footer, so indexed readers refuse it; it reads sequentially up to its
//! last complete chunk: `mcap::MessageStream::new_with_options(bytes,
//! Options::IgnoreEndMagic.into())` yields those messages and then ends, or yields an error
//! for a torn last record (`tests/it/record_mcap.rs` checks both, on a `kill -9`ed recorder
//! and on a file cut every 4 KiB). `lwrd plot` reads such a file as far as it goes;
//! `mcap recover` rewrites it as a finished file.
//!
//! # Cost
//!
//! `benches/record.rs`: about 1.8 kB of JSON per cycle record uncompressed (0.6 kB with
//! zstd, 1 kB with lz4, for a moving robot; less while holding); the recorder thread takes
//! a few percent of one core at 1 kHz.

use super::arm::ArmFrames;
use super::messages::{self, Event, Topic};
use crate::daemon::{CycleRecord, DaemonConfig, FaultReport, N, Request, State, Status};
use crate::model::{JointKind, ModelConfig};
use crate::rt::Backlog;
use mcap::write::NoSeek;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Why the recorder could not start or write.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// A `[record]` value out of range.
    #[error("record.{key} = {value}: {reason}")]
    Config {
        /// The key, e.g. `chunk_bytes`.
        key: &'static str,
        /// The value as given.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// What the recording describes does not fit the robot (N joints).
    #[error("recording info: {what} has {len} entries, the robot has {N} joints")]
    Info {
        /// Which field.
        what: &'static str,
        /// Its length.
        len: usize,
    },
    /// A level whose rows do not fit the stacked task vectors.
    #[error("recording info: level {level} ({name}) rows {offset}..{end} past the {N} task rows")]
    Level {
        /// 1-based level.
        level: usize,
        /// Its name.
        name: String,
        /// First row.
        offset: usize,
        /// One past the last row.
        end: usize,
    },
    /// The daemon's configuration (for [`RecordingInfo::from_daemon_config`]).
    #[error(transparent)]
    Daemon(#[from] crate::daemon::ConfigError),
    /// A file could not be read, created or written.
    #[error("{path}: {message}")]
    File {
        /// The file or directory.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The recorder thread panicked.
    #[error("the recorder thread panicked")]
    Panicked,
}

fn file_error(path: &Path, e: impl std::fmt::Display) -> RecordError {
    RecordError::File { path: path.to_owned(), message: e.to_string() }
}

/// How chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// Zstandard (level 3, on the recorder thread): the better ratio.
    Zstd,
    /// LZ4 (frame format): faster, larger.
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// The `[record]` table.
///
/// ```toml
/// [record]
/// enabled = true
/// directory = "recordings"   # the caller resolves a relative path (e.g. against the config's folder)
/// prefix = "lwrd"            # files <directory>/<prefix>-<n>.mcap
/// compression = "zstd"       # zstd | lz4 | none
/// chunk_bytes = 1048576      # close a chunk at this many uncompressed bytes
/// flush_seconds = 1.0        # ... or this long after it was opened: the most a crash loses
/// rotate_bytes = 1073741824  # next file once this one has this many bytes (0: never)
/// rotate_seconds = 0.0       # next file before one spans more robot time than this (0: never)
/// status_seconds = 1.0       # period of /status (and of /scene, /robot_description)
/// frames_hz = 100.0          # rate of /tf (the arm's frames), in robot time
/// queue_records = 8192       # cycle records waiting for the recorder thread (8 s at 1 kHz)
/// write_delay_us = 0         # a pause after each record written: a slow disk, for tests
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Whether the daemon records (read by the caller; [`Recorder::spawn`] always records).
    pub enabled: bool,
    /// Folder of the files (created if missing). Default `recordings`.
    pub directory: PathBuf,
    /// File name prefix: `<prefix>-<n>.mcap`. Default `lwrd`.
    pub prefix: String,
    /// Chunk compression. Default zstd.
    pub compression: Compression,
    /// Uncompressed bytes at which a chunk is closed. Default 1 MiB.
    pub chunk_bytes: u64,
    /// Seconds (wall clock) after which an open chunk is closed. Default 1.
    pub flush_seconds: f64,
    /// Size on disk after which the next file is started \[bytes\]; 0: never. Default 1 GiB.
    pub rotate_bytes: u64,
    /// Robot time one file spans at most \[s\]; 0: no limit. Default 0.
    pub rotate_seconds: f64,
    /// Least wall-clock time between two `/status` messages \[s\] (`/scene` and
    /// `/robot_description` follow each). Default 1.
    pub status_seconds: f64,
    /// Rate of `/tf` in robot time \[Hz\], in [`MIN_FRAMES_HZ`]..=[`MAX_FRAMES_HZ`]: a record
    /// gets its transforms when it is at least `1 / frames_hz` after the last one that did.
    /// Default 100.
    pub frames_hz: f64,
    /// Cycle records the queue to the recorder thread holds, at most [`MAX_QUEUE_RECORDS`]
    /// (allocated at start, about 0.5 kB each). Default 8192 (8 s at 1 kHz).
    pub queue_records: usize,
    /// A pause after each cycle record written \[µs\], at most 100 000: a slow disk, for
    /// testing what a recorder that cannot keep up does (drops, or a lockstep simulation
    /// waiting). Default 0.
    pub write_delay_us: u32,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            directory: PathBuf::from("recordings"),
            prefix: "lwrd".to_owned(),
            compression: Compression::Zstd,
            chunk_bytes: 1 << 20,
            flush_seconds: 1.0,
            rotate_bytes: 1 << 30,
            rotate_seconds: 0.0,
            status_seconds: 1.0,
            frames_hz: 100.0,
            queue_records: 8192,
            write_delay_us: 0,
        }
    }
}

/// Largest accepted chunk (the chunk is held in memory while it fills).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Largest `queue_records`: 524 288 records, 8.7 min at 1 kHz (about 270 MB).
pub const MAX_QUEUE_RECORDS: usize = 1 << 19;

/// Largest `write_delay_us` \[µs\].
pub const MAX_WRITE_DELAY_US: u32 = 100_000;

/// Smallest `frames_hz` \[Hz\].
pub const MIN_FRAMES_HZ: f64 = 0.1;

/// Largest `frames_hz` \[Hz\] (the cycle rate).
pub const MAX_FRAMES_HZ: f64 = 1000.0;

/// Status snapshots and events waiting for the recorder thread.
pub const EVENT_QUEUE: usize = 256;

impl RecordConfig {
    /// Checks every key.
    ///
    /// # Errors
    /// [`RecordError::Config`] naming the first bad key and its value.
    pub fn validate(&self) -> Result<(), RecordError> {
        let bad = |key, value: &dyn std::fmt::Debug, reason| {
            Err(RecordError::Config { key, value: format!("{value:?}"), reason })
        };
        if self.prefix.is_empty()
            || self.prefix.contains(std::path::is_separator)
            || self.prefix.contains('\0')
        {
            return bad("prefix", &self.prefix, "must be a non-empty file name without '/'");
        }
        if self.directory.as_os_str().is_empty() {
            return bad("directory", &self.directory, "must not be empty");
        }
        if !(1024..=MAX_CHUNK_BYTES).contains(&self.chunk_bytes) {
            return bad("chunk_bytes", &self.chunk_bytes, "must be in 1024..=268435456");
        }
        for (key, v) in
            [("flush_seconds", self.flush_seconds), ("status_seconds", self.status_seconds)]
        {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, &v, "must be finite and > 0");
            }
        }
        if !(self.rotate_seconds.is_finite() && self.rotate_seconds >= 0.0) {
            return bad(
                "rotate_seconds",
                &self.rotate_seconds,
                "must be finite and ≥ 0 (0: never)",
            );
        }
        if !(MIN_FRAMES_HZ..=MAX_FRAMES_HZ).contains(&self.frames_hz) {
            return bad("frames_hz", &self.frames_hz, "must be in 0.1..=1000 [Hz]");
        }
        if !(1..=MAX_QUEUE_RECORDS).contains(&self.queue_records) {
            return bad("queue_records", &self.queue_records, "must be in 1..=524288");
        }
        if self.write_delay_us > MAX_WRITE_DELAY_US {
            return bad("write_delay_us", &self.write_delay_us, "must be in 0..=100000 [µs]");
        }
        Ok(())
    }

    /// The path of file number `index`.
    pub fn file_path(&self, index: u32) -> PathBuf {
        self.directory.join(format!("{}-{index:04}.mcap", self.prefix))
    }

    /// The number of a file of this prefix, from its name.
    fn file_index(&self, name: &str) -> Option<u32> {
        let digits = name.strip_prefix(&self.prefix)?.strip_prefix('-')?.strip_suffix(".mcap")?;
        if digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit()) {
            digits.parse().ok()
        } else {
            None
        }
    }
}

/// One hierarchy level's rows in the stacked task vectors (`x`, `x_des`, `error`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LevelInfo {
    /// The level's name.
    pub name: String,
    /// Unit of its coordinates and errors (`m` or `rad`).
    pub unit: String,
    /// First row.
    pub offset: usize,
    /// Rows (the task dimension).
    pub dim: usize,
}

/// A file stored in each recording file as an MCAP attachment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Attachment {
    /// Its name in the recording (a file name).
    pub name: String,
    /// Its media type, e.g. `application/toml`.
    pub media_type: String,
    /// Its bytes.
    pub data: Vec<u8>,
}

/// What a recording says about the robot and the controller, in every file: the `lwrd`
/// metadata and the attachments (see the module docs).
#[derive(Debug, Clone)]
pub struct RecordingInfo {
    /// The robot's (URDF) name.
    pub robot: String,
    /// The joints' names, joint 1 first (N of them).
    pub joint_names: Vec<String>,
    /// The torque the session saturates at, per joint \[N·m\] (N of them).
    pub torque_limit: Vec<f64>,
    /// The hierarchy's levels, highest priority first.
    pub levels: Vec<LevelInfo>,
    /// Files to attach.
    pub attachments: Vec<Attachment>,
    /// The arm's frames and drawing (`/tf`, `/scene`, `/robot_description`); `None`: those
    /// channels stay empty.
    pub arm: Option<ArmFrames>,
}

impl RecordingInfo {
    /// The info of the daemon configured by `config`, read from the file at `path`: robot,
    /// joints and torque limits from its model and `[safety]`, the levels of its hierarchy,
    /// the arm's frames from its model and URDF, and as attachments the configuration file,
    /// the hierarchy file and the URDF.
    ///
    /// # Errors
    /// [`RecordError::Daemon`] if the configuration does not build, [`RecordError::File`]
    /// naming a file that cannot be read.
    pub fn from_daemon_config(config: &DaemonConfig, path: &Path) -> Result<Self, RecordError> {
        let (model, session) = config.build()?;
        let hierarchy_path = &config.controller.hierarchy;
        let urdf = match &config.model {
            Some(m) => m.urdf.clone(),
            None => {
                let hierarchy = crate::control::HierarchyConfig::load(hierarchy_path)
                    .map_err(|e| file_error(hierarchy_path, e))?;
                let model_path =
                    hierarchy.model.ok_or_else(|| file_error(hierarchy_path, "names no model"))?;
                ModelConfig::load(&model_path).map_err(|e| file_error(&model_path, e))?.urdf
            }
        };
        let joints = model.joints();
        let arm = ArmFrames::new(&model, &urdf, session.controller().hierarchy())
            .map_err(|e| file_error(&urdf, e))?;
        let levels = session
            .controller()
            .hierarchy()
            .levels()
            .iter()
            .map(|l| LevelInfo {
                name: l.name.clone(),
                unit: match &l.task {
                    crate::control::Task::Translation { .. } => "m",
                    crate::control::Task::Joints { joints: js }
                        if js.iter().all(|&k| joints[k].kind == JointKind::Prismatic) =>
                    {
                        "m"
                    }
                    _ => "rad",
                }
                .to_owned(),
                offset: l.offset,
                dim: l.dim(),
            })
            .collect();
        let attach = |path: &Path, media_type: &str| -> Result<Attachment, RecordError> {
            Ok(Attachment {
                name: path.file_name().map_or_else(
                    || path.display().to_string(),
                    |n| n.to_string_lossy().into_owned(),
                ),
                media_type: media_type.to_owned(),
                data: std::fs::read(path).map_err(|e| file_error(path, e))?,
            })
        };
        Ok(Self {
            robot: model.name().to_owned(),
            joint_names: joints.iter().map(|j| j.name.clone()).collect(),
            torque_limit: (model.effort_limits() * config.safety.torque_limit_fraction)
                .iter()
                .copied()
                .collect(),
            levels,
            attachments: vec![
                attach(path, "application/toml")?,
                attach(hierarchy_path, "application/toml")?,
                attach(&urdf, "application/xml")?,
            ],
            arm: Some(arm),
        })
    }

    /// Checks the lengths and the level rows.
    ///
    /// # Errors
    /// [`RecordError::Info`] or [`RecordError::Level`].
    pub fn validate(&self) -> Result<(), RecordError> {
        for (what, len) in
            [("joint_names", self.joint_names.len()), ("torque_limit", self.torque_limit.len())]
        {
            if len != N {
                return Err(RecordError::Info { what, len });
            }
        }
        for (i, l) in self.levels.iter().enumerate() {
            if l.offset + l.dim > N {
                return Err(RecordError::Level {
                    level: i + 1,
                    name: l.name.clone(),
                    offset: l.offset,
                    end: l.offset + l.dim,
                });
            }
        }
        Ok(())
    }

    /// The `lwrd` metadata record of file `file_index`.
    fn metadata(&self, file_index: u32, started_unix_ns: u64) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("format".to_owned(), FORMAT.to_owned()),
            ("robot".to_owned(), self.robot.clone()),
            ("joint_names".to_owned(), json(&self.joint_names)),
            ("torque_limit".to_owned(), json(&self.torque_limit)),
            ("levels".to_owned(), json(&self.levels)),
            ("file_index".to_owned(), file_index.to_string()),
            ("started_unix_ns".to_owned(), started_unix_ns.to_string()),
            ("time".to_owned(), TIME_NOTE.to_owned()),
        ])
    }
}

/// The JSON text of a metadata value (strings, numbers and lists of them: cannot fail).
fn json(value: &impl Serialize) -> String {
    serde_json::to_string(value).expect("metadata serialises")
}

/// The `format` of the `lwrd` metadata.
pub const FORMAT: &str = "lwrd recording 1";

/// The name of the metadata record.
pub const METADATA_NAME: &str = "lwrd";

const TIME_NOTE: &str = "log time and `time`: robot time since the session's first \
                         measurement (ns, s); publish time: wall clock when recorded (ns since \
                         the Unix epoch)";

/// The recorder's own counts, as `/status` carries them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RecorderCounts {
    /// Cycle records written (handed to the MCAP writer).
    pub records_written: u64,
    /// Cycle records lost here: the queue was full, or the recorder had stopped on an error.
    pub records_dropped: u64,
    /// Status snapshots it could not take.
    pub statuses_dropped: u64,
    /// Events it could not take.
    pub events_dropped: u64,
    /// The most cycle records its queue has held (of `queue_records`).
    pub queue_peak: u64,
}

/// A snapshot of the recorder's progress ([`Recorder::stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RecorderStats {
    /// The counts `/status` carries.
    pub counts: RecorderCounts,
    /// Cycle records in closed chunks (on disk, readable after a crash).
    pub records_flushed: u64,
    /// Chunks closed.
    pub chunks: u64,
    /// Files opened.
    pub files: u64,
    /// Whether the thread stopped on an error (see [`Recorder::finish`]).
    pub failed: bool,
}

/// What a finished recorder wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    /// The files, in order.
    pub files: Vec<PathBuf>,
    /// Messages written per topic.
    pub messages: Vec<(Topic, u64)>,
    /// The final counts.
    pub counts: RecorderCounts,
}

#[derive(Debug, Default)]
struct Shared {
    records_written: AtomicU64,
    records_dropped: AtomicU64,
    statuses_dropped: AtomicU64,
    events_dropped: AtomicU64,
    queue_peak: AtomicU64,
    records_flushed: AtomicU64,
    chunks: AtomicU64,
    files: AtomicU64,
    failed: AtomicBool,
}

impl Shared {
    fn counts(&self) -> RecorderCounts {
        RecorderCounts {
            records_written: self.records_written.load(Ordering::Relaxed),
            records_dropped: self.records_dropped.load(Ordering::Relaxed),
            statuses_dropped: self.statuses_dropped.load(Ordering::Relaxed),
            events_dropped: self.events_dropped.load(Ordering::Relaxed),
            queue_peak: self.queue_peak.load(Ordering::Relaxed),
        }
    }
}

enum Input {
    Status(Box<Status>),
    Fault(FaultReport),
    Request(Request),
}

/// A status snapshot or an event, and the number of records pushed before it: the thread
/// writes those first.
struct Tagged {
    after: u64,
    input: Input,
}

/// The host's ends of the two queues.
struct Queues {
    records: rtrb::Producer<CycleRecord>,
    inputs: SyncSender<Tagged>,
}

/// The thread's ends.
struct Inputs {
    records: rtrb::Consumer<CycleRecord>,
    inputs: Receiver<Tagged>,
    /// Records taken from the ring so far.
    taken: u64,
    backlog: Backlog,
    delay: Duration,
    shared: Arc<Shared>,
}

/// The host side's handle of a running recorder (see the module docs).
pub struct Recorder {
    queues: Option<Queues>,
    /// Records pushed into the ring so far.
    pushed: u64,
    /// `pushed` when the thread was last woken.
    woken: u64,
    backlog: Backlog,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<RecordSummary, RecordError>>>,
    status_period: Duration,
    last_status: Option<Instant>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("pushed", &self.pushed)
            .field("counts", &self.shared.counts())
            .field("running", &self.queues.is_some())
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Checks `config` and `info`, creates the directory, opens the first file, allocates
    /// and prefaults the queue and starts the recorder thread. The records waiting in its
    /// queue are counted in `backlog` (the daemon's: [`crate::daemon::Daemon::record_backlog`],
    /// or a fresh [`Backlog`] nobody waits on).
    ///
    /// # Errors
    /// [`RecordError`] naming the bad key, the info that does not fit, or the directory or
    /// file that could not be created; nothing is left running then.
    pub fn spawn(
        config: &RecordConfig,
        info: RecordingInfo,
        backlog: &Backlog,
    ) -> Result<Self, RecordError> {
        config.validate()?;
        info.validate()?;
        let shared = Arc::new(Shared::default());
        let files = Files::open(config.clone(), info, Arc::clone(&shared))?;
        let (mut records, ring) = rtrb::RingBuffer::new(config.queue_records);
        crate::rt::prefault(&mut records);
        let (inputs, receiver) = mpsc::sync_channel(EVENT_QUEUE);
        let thread_inputs = Inputs {
            records: ring,
            inputs: receiver,
            taken: 0,
            backlog: backlog.clone(),
            delay: Duration::from_micros(u64::from(config.write_delay_us)),
            shared: Arc::clone(&shared),
        };
        let thread = std::thread::Builder::new()
            .name("lwrd-recorder".to_owned())
            .spawn(move || files.run(thread_inputs))
            .map_err(|e| file_error(&config.directory, format!("cannot start the thread: {e}")))?;
        Ok(Self {
            queues: Some(Queues { records, inputs }),
            pushed: 0,
            woken: 0,
            backlog: backlog.clone(),
            shared,
            thread: Some(thread),
            status_period: Duration::from_secs_f64(config.status_seconds),
            last_status: None,
        })
    }

    /// Queues a cycle record, or drops and counts it when the queue is full (or the
    /// recorder has stopped). Never blocks; the thread takes it after the next
    /// [`submit`](Self::submit).
    pub fn push(&mut self, record: CycleRecord) {
        let Some(q) = self.queues.as_mut() else {
            self.shared.records_dropped.fetch_add(1, Ordering::Relaxed);
            return;
        };
        if q.records.push(record).is_ok() {
            self.pushed += 1;
            self.backlog.add(1);
            let waiting = (q.records.buffer().capacity() - q.records.slots()) as u64;
            self.shared.queue_peak.fetch_max(waiting, Ordering::Relaxed);
        } else {
            self.shared.records_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Wakes the thread if records were pushed since it was last woken. Never blocks.
    pub fn submit(&mut self) {
        if self.pushed != self.woken {
            self.woken = self.pushed;
            self.wake();
        }
    }

    fn wake(&self) {
        if let Some(thread) = &self.thread {
            thread.thread().unpark();
        }
    }

    /// Records a status snapshot if `status_seconds` have passed since the last one taken.
    /// Returns whether it was queued. Never blocks.
    pub fn status(&mut self, status: &Status) -> bool {
        if self.last_status.is_some_and(|t| t.elapsed() < self.status_period) {
            return false;
        }
        self.last_status = Some(Instant::now());
        let queued = self.offer(Input::Status(Box::new(*status)));
        if !queued {
            self.shared.statuses_dropped.fetch_add(1, Ordering::Relaxed);
        }
        queued
    }

    /// Records a fault with its evidence. Never blocks.
    pub fn fault(&mut self, report: FaultReport) {
        self.event(Input::Fault(report));
    }

    /// Records an operator's request (at the robot time of the last record). Never blocks.
    pub fn request(&mut self, request: Request) {
        self.event(Input::Request(request));
    }

    fn event(&mut self, input: Input) {
        if !self.offer(input) {
            self.shared.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn offer(&mut self, input: Input) -> bool {
        let tagged = Tagged { after: self.pushed, input };
        let queued = self.queues.as_ref().is_some_and(|q| match q.inputs.try_send(tagged) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
        });
        self.woken = self.pushed;
        self.wake();
        queued
    }

    /// The recorder's progress so far.
    pub fn stats(&self) -> RecorderStats {
        let s = &self.shared;
        RecorderStats {
            counts: s.counts(),
            records_flushed: s.records_flushed.load(Ordering::Relaxed),
            chunks: s.chunks.load(Ordering::Relaxed),
            files: s.files.load(Ordering::Relaxed),
            failed: s.failed.load(Ordering::Relaxed),
        }
    }

    /// Hands over `last` (the closing `/status`, with the final counts), waiting for room if
    /// need be, then waits for the thread to write every record queued and finish the file.
    ///
    /// # Errors
    /// The first [`RecordError`] the thread met (it stopped writing then, and counted what
    /// came after as dropped), or [`RecordError::Panicked`].
    pub fn finish(mut self, last: &Status) -> Result<RecordSummary, RecordError> {
        if let Some(q) = self.queues.as_ref() {
            self.wake();
            let tagged = Tagged { after: self.pushed, input: Input::Status(Box::new(*last)) };
            if q.inputs.send(tagged).is_err() {
                self.shared.statuses_dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.join()
    }

    fn join(&mut self) -> Result<RecordSummary, RecordError> {
        self.queues = None;
        self.wake();
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) | None => Err(RecordError::Panicked),
        }
    }
}

impl Drop for Recorder {
    /// Lets the thread write what it has and finish the file (without a closing status).
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}

impl Inputs {
    /// Hands the records pushed before the `after`-th to `write` (all that are waiting for
    /// `u64::MAX`), each taken off the backlog once written, with the configured pause.
    fn records_until(
        &mut self,
        after: u64,
        mut write: impl FnMut(&CycleRecord) -> Result<(), RecordError>,
    ) -> Result<(), RecordError> {
        while self.taken < after {
            let Ok(record) = self.records.pop() else { break };
            self.taken += 1;
            let written = write(&record);
            self.backlog.sub(1);
            if written.is_err() {
                self.shared.records_dropped.fetch_add(1, Ordering::Relaxed);
            }
            written?;
            if !self.delay.is_zero() {
                std::thread::sleep(self.delay);
            }
        }
        Ok(())
    }
}

/// The MCAP writer of the current file.
type McapWriter = mcap::Writer<NoSeek<File>>;

/// Per-message overhead of a message record in a chunk: opcode, length, channel, sequence,
/// log and publish time [bytes].
const MESSAGE_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

struct OpenFile {
    path: PathBuf,
    writer: McapWriter,
    /// A second handle on the file, to read its size after a chunk.
    probe: File,
    channels: [u16; Topic::ALL.len()],
    /// Log time of the file's first message \[ns\].
    start: Option<u64>,
    /// Uncompressed bytes in the open chunk (0: no chunk open).
    chunk_bytes: u64,
    chunk_opened: Instant,
    size: u64,
}

/// The thread's state: the open file and what runs on across files.
struct Files {
    config: RecordConfig,
    info: RecordingInfo,
    shared: Arc<Shared>,
    file: Option<OpenFile>,
    next_index: u32,
    started_unix_ns: u64,
    paths: Vec<PathBuf>,
    sequence: [u32; Topic::ALL.len()],
    messages: [u64; Topic::ALL.len()],
    /// The state of the last record (None before the first).
    state: Option<State>,
    /// Robot time of the last `/tf` \[s\] (None before the first).
    frames_time: Option<f64>,
    time: f64,
    buf: Vec<u8>,
}

fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// Robot time \[s\] as a log time \[ns\] (negative and non-finite as 0).
fn log_time(time: f64) -> u64 {
    if time.is_finite() && time > 0.0 { (time * 1e9).round() as u64 } else { 0 }
}

impl Files {
    fn open(
        config: RecordConfig,
        info: RecordingInfo,
        shared: Arc<Shared>,
    ) -> Result<Self, RecordError> {
        std::fs::create_dir_all(&config.directory).map_err(|e| file_error(&config.directory, e))?;
        let mut next_index = 0;
        for entry in
            std::fs::read_dir(&config.directory).map_err(|e| file_error(&config.directory, e))?
        {
            let entry = entry.map_err(|e| file_error(&config.directory, e))?;
            if let Some(n) = entry.file_name().to_str().and_then(|n| config.file_index(n)) {
                next_index = next_index.max(n + 1);
            }
        }
        let mut files = Self {
            config,
            info,
            shared,
            file: None,
            next_index,
            started_unix_ns: unix_ns(),
            paths: Vec::new(),
            sequence: [0; Topic::ALL.len()],
            messages: [0; Topic::ALL.len()],
            state: None,
            frames_time: None,
            time: 0.0,
            buf: Vec::with_capacity(4096),
        };
        files.start_file()?;
        Ok(files)
    }

    /// Opens the next file: metadata, attachments, schemas and channels.
    fn start_file(&mut self) -> Result<(), RecordError> {
        let index = self.next_index;
        let path = self.config.file_path(index);
        let fail = |e: &dyn std::fmt::Display| file_error(&path, e);
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| fail(&format!("cannot create: {e}")))?;
        let probe = file.try_clone().map_err(|e| fail(&e))?;
        let compression = match self.config.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("lwrd ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_threads(0)
            .chunk_size(None)
            .disable_seeking(true)
            .create(NoSeek::new(file))
            .map_err(|e| fail(&e))?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_owned(),
                metadata: self.info.metadata(index, self.started_unix_ns),
            })
            .map_err(|e| fail(&e))?;
        for a in &self.info.attachments {
            writer
                .attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: self.started_unix_ns,
                    name: a.name.clone(),
                    media_type: a.media_type.clone(),
                    data: std::borrow::Cow::Borrowed(&a.data),
                })
                .map_err(|e| fail(&e))?;
        }
        let mut channels = [0; Topic::ALL.len()];
        for (id, topic) in channels.iter_mut().zip(Topic::ALL) {
            let schema = serde_json::to_vec(&topic.schema()).expect("a schema serialises");
            let schema_id = writer
                .add_schema(topic.schema_name(), "jsonschema", &schema)
                .map_err(|e| fail(&e))?;
            *id = writer
                .add_channel(schema_id, topic.name(), "json", &BTreeMap::new())
                .map_err(|e| fail(&e))?;
        }
        let size = probe.metadata().map_err(|e| fail(&e))?.len();
        self.file = Some(OpenFile {
            path: path.clone(),
            writer,
            probe,
            channels,
            start: None,
            chunk_bytes: 0,
            chunk_opened: Instant::now(),
            size,
        });
        self.paths.push(path);
        self.next_index += 1;
        self.shared.files.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn run(mut self, mut inputs: Inputs) -> Result<RecordSummary, RecordError> {
        let result = self.serve(&mut inputs);
        if result.is_err() {
            self.shared.failed.store(true, Ordering::Relaxed);
            self.discard(&mut inputs);
        }
        let finished = self.finish_file();
        if finished.is_err() {
            self.shared.failed.store(true, Ordering::Relaxed);
        }
        result?;
        finished?;
        Ok(RecordSummary {
            files: self.paths,
            messages: Topic::ALL.into_iter().zip(self.messages).collect(),
            counts: self.shared.counts(),
        })
    }

    /// Writes what comes until the host lets go of the queues: the statuses and events
    /// each after the records pushed before them, the records as they come; closes a chunk
    /// `flush_seconds` after it was opened; sleeps (parked) when there is nothing to do.
    fn serve(&mut self, inputs: &mut Inputs) -> Result<(), RecordError> {
        let flush_after = Duration::from_secs_f64(self.config.flush_seconds);
        loop {
            let mut gone = false;
            loop {
                match inputs.inputs.try_recv() {
                    Ok(tagged) => {
                        inputs.records_until(tagged.after, |r| self.record(r))?;
                        self.take(tagged.input)?;
                    }
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => {
                        gone = true;
                        break;
                    }
                }
            }
            inputs.records_until(u64::MAX, |r| self.record(r))?;
            if gone && inputs.records.is_empty() {
                return Ok(());
            }
            let open = self.file.as_ref().filter(|f| f.chunk_bytes > 0).map(|f| f.chunk_opened);
            match open {
                Some(opened) if opened.elapsed() >= flush_after => self.close_chunk()?,
                Some(opened) => {
                    std::thread::park_timeout(flush_after.saturating_sub(opened.elapsed()))
                }
                None => std::thread::park_timeout(flush_after),
            }
        }
    }

    /// After an error: takes everything still coming, counting it as dropped, until the
    /// host lets go of the queues.
    fn discard(&mut self, inputs: &mut Inputs) {
        let shared = Arc::clone(&self.shared);
        loop {
            let _ = inputs.records_until(u64::MAX, |_| {
                shared.records_dropped.fetch_add(1, Ordering::Relaxed);
                Ok(())
            });
            match inputs.inputs.try_recv() {
                Ok(Tagged { input: Input::Status(_), .. }) => {
                    shared.statuses_dropped.fetch_add(1, Ordering::Relaxed);
                }
                Ok(_) => {
                    shared.events_dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TryRecvError::Empty) => std::thread::park_timeout(Duration::from_millis(10)),
                Err(TryRecvError::Disconnected) if inputs.records.is_empty() => return,
                Err(TryRecvError::Disconnected) => {}
            }
        }
    }

    fn take(&mut self, input: Input) -> Result<(), RecordError> {
        match input {
            Input::Status(status) => {
                let at = log_time(status.time);
                self.begin(status.time)?;
                messages::encode_status(&status, self.shared.counts(), &mut self.buf);
                self.write(Topic::Status, at, None, 0..self.buf.len())?;
                self.arm_scene(status.time)?;
                self.close_chunk_if_full()?;
            }
            Input::Fault(report) => {
                let last = report.records.last();
                let time = last.map_or(self.time, |r| r.time);
                let state = last.map_or(State::Braking, |r| r.state);
                self.event(&Event::Fault {
                    time,
                    state,
                    fault: report.fault,
                    cycle: report.cycle,
                    evidence: &report.records,
                })?;
            }
            Input::Request(request) => {
                let state = self.state.unwrap_or(State::Waiting);
                self.event(&Event::Request { time: self.time, state, request })?;
            }
        }
        Ok(())
    }

    fn event(&mut self, event: &Event<'_>) -> Result<(), RecordError> {
        let time = match event {
            Event::StateChange { record, .. } => record.time,
            Event::Fault { time, .. } | Event::Request { time, .. } => *time,
        };
        let at = log_time(time);
        self.begin(time)?;
        messages::encode_event(event, &mut self.buf);
        self.write(Topic::Events, at, None, 0..self.buf.len())?;
        self.close_chunk_if_full()
    }

    /// Before a message at robot time `time` [s]: the next file if one is due, and the
    /// arm's scene first in every file (so that it draws from its first message on).
    fn begin(&mut self, time: f64) -> Result<(), RecordError> {
        self.rotate_if_due(log_time(time))?;
        if self.file.as_ref().is_some_and(|f| f.start.is_none()) {
            self.arm_scene(time)?;
        }
        Ok(())
    }

    /// `/scene` and `/robot_description` at robot time `time` \[s\] (nothing without an arm).
    fn arm_scene(&mut self, time: f64) -> Result<(), RecordError> {
        let at = log_time(time);
        for topic in [Topic::Scene, Topic::RobotDescription] {
            match &self.info.arm {
                Some(arm) if topic == Topic::Scene => arm.encode_scene(time, &mut self.buf),
                Some(arm) => arm.encode_description(&mut self.buf),
                None => return Ok(()),
            }
            self.write(topic, at, None, 0..self.buf.len())?;
        }
        Ok(())
    }

    fn record(&mut self, record: &CycleRecord) -> Result<(), RecordError> {
        let at = log_time(record.time);
        self.begin(record.time)?;
        if self.state != Some(record.state) {
            let previous = self.state;
            self.state = Some(record.state);
            self.event(&Event::StateChange { previous, record })?;
        }
        self.time = record.time;
        let ends = messages::encode_cycle(record, &self.info.levels, &mut self.buf);
        let mut start = 0;
        for (topic, end) in ends {
            self.write(topic, at, Some(record.cycle as u32), start..end)?;
            start = end;
        }
        let period = 1.0 / self.config.frames_hz;
        if let Some(arm) = &self.info.arm
            && self.frames_time.is_none_or(|t| record.time - t >= period - 1e-9)
        {
            arm.encode_transforms(record, &mut self.buf);
            self.frames_time = Some(record.time);
            self.write(Topic::Transforms, at, Some(record.cycle as u32), 0..self.buf.len())?;
        }
        self.shared.records_written.fetch_add(1, Ordering::Relaxed);
        self.close_chunk_if_full()
    }

    /// Writes `self.buf[range]` on `topic`'s channel with the sequence number `sequence`
    /// (a record's cycle), or the channel's next one.
    fn write(
        &mut self,
        topic: Topic,
        log_time: u64,
        sequence: Option<u32>,
        range: std::ops::Range<usize>,
    ) -> Result<(), RecordError> {
        let k = topic as usize;
        let file = self.file.as_mut().expect("a file is open while recording");
        self.sequence[k] = sequence.unwrap_or_else(|| self.sequence[k].wrapping_add(1));
        let header = mcap::records::MessageHeader {
            channel_id: file.channels[k],
            sequence: self.sequence[k],
            log_time,
            publish_time: unix_ns(),
        };
        let data = &self.buf[range];
        file.writer.write_to_known_channel(&header, data).map_err(|e| file_error(&file.path, e))?;
        if file.chunk_bytes == 0 {
            file.chunk_opened = Instant::now();
        }
        file.chunk_bytes += MESSAGE_OVERHEAD + data.len() as u64;
        file.start.get_or_insert(log_time);
        self.messages[k] += 1;
        Ok(())
    }

    fn close_chunk_if_full(&mut self) -> Result<(), RecordError> {
        if self.file.as_ref().is_some_and(|f| f.chunk_bytes >= self.config.chunk_bytes) {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Closes the open chunk: compressed and written to the file in one piece.
    fn close_chunk(&mut self) -> Result<(), RecordError> {
        let Some(file) = self.file.as_mut() else { return Ok(()) };
        if file.chunk_bytes == 0 {
            return Ok(());
        }
        file.writer.flush().map_err(|e| file_error(&file.path, e))?;
        file.chunk_bytes = 0;
        file.size = file.probe.metadata().map_err(|e| file_error(&file.path, e))?.len();
        let written = self.shared.records_written.load(Ordering::Relaxed);
        self.shared.records_flushed.store(written, Ordering::Relaxed);
        self.shared.chunks.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// Starts the next file if the current one is big enough or messages at `log_time`
    /// would make it span more than `rotate_seconds`.
    fn rotate_if_due(&mut self, log_time: u64) -> Result<(), RecordError> {
        let Some(file) = &self.file else { return Ok(()) };
        let by_size = self.config.rotate_bytes > 0 && file.size >= self.config.rotate_bytes;
        let span = (self.config.rotate_seconds * 1e9) as u64;
        let by_time = span > 0 && file.start.is_some_and(|s| log_time.saturating_sub(s) >= span);
        if by_size || by_time {
            self.finish_file()?;
            self.start_file()?;
        }
        Ok(())
    }

    /// Closes the chunk and writes the summary and footer.
    fn finish_file(&mut self) -> Result<(), RecordError> {
        self.close_chunk()?;
        if let Some(mut file) = self.file.take() {
            file.writer.finish().map_err(|e| file_error(&file.path, e))?;
        }
        Ok(())
    }
}

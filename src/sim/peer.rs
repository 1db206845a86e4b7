//! The simulated FRI peer over real UDP: `lwrd sim-peer`. It plays the KRC for a remote
//! (the daemon, or anything that speaks FRI 1.x): it sends the 916-byte measurements of a
//! [`Krc`] from its own socket to the remote, takes the 376-byte commands on that socket,
//! and runs them through a [`FaultInjector`].
//!
//! # Clocks
//!
//! - **`realtime`**: an absolute periodic timer. Cycle `k` starts at `start + k T` (a sleep
//!   to that instant, never relative), the measurement goes out, answers are collected until
//!   `start + (k + 1) T`; the latency is measured on the wall clock from the send. The
//!   cycle ends (the checks, the plant integrated over the period) as soon as its answer is
//!   in, so the next measurement goes out on time however long the plant takes; datagrams
//!   after that and before the deadline are counted (duplicates, old ones). An answer
//!   after the deadline is received in the next cycle, reflects an older measurement and so
//!   counts as a miss, as on the KRC. A cycle that starts more than half a period late (the
//!   peer was held up) is counted as an overrun, and the schedule starts again from now
//!   instead of catching up with cycles whose deadlines have passed (logged when more than
//!   ten periods late).
//! - **`lockstep`**: the next measurement as soon as the answer has arrived (or after
//!   `timeout_ms` of wall clock). Simulated time advances one period per cycle; latencies are
//!   simulated (the injected delays; a prompt answer has latency 0), so for a given seed and
//!   a deterministic remote the datagram stream is the same, byte for byte, on every run
//!   ([`Summary::digest`]). In a cycle the peer waits for the answers to the measurements
//!   it put on the wire that are newer than every one before (a remote such as the daemon
//!   ignores old ones and duplicates), and stops waiting for each when a datagram reflecting
//!   it arrives, whatever the injector then does to it: injected faults cost no wall time.
//!   Answers to old measurements are taken when they come, before the next expected one.
//!   With a [`Backpressure`] the world also waits for the remote's recorder: no measurement
//!   goes out while more records than its high-water mark are on their way to the disk, so
//!   a slow disk or a starved recorder slows the simulation down instead of losing records
//!   (simulated time stands still meanwhile; the remote must not take the pause for a
//!   silent robot: the daemon takes `fri.peer = "lockstep"` for a lockstep peer, which
//!   judges silence over a second instead of `fri.receive_timeout_ms`).
//! - **`paced`**: lockstep, paced to real time: each cycle waits for its answer as in
//!   lockstep, and cycle `k` also starts no earlier than `start + k T` of wall clock, so a
//!   10 s trajectory takes 10 s, as it would on the robot. When the peer or the remote is
//!   held up (a busy or virtualised host), simulated time stops with them instead of running
//!   on without answers: nothing faults because the host was slow. A cycle that starts more
//!   than half a period late is counted as an overrun and the schedule starts again from now
//!   (no rush to catch up). The datagram stream is the lockstep one, byte for byte.
//!
//! # Addresses
//!
//! The socket is bound to `peer.local` (default `127.0.0.1:0`, an ephemeral port; the real
//! KRC's port is set in its `dlrrc.ini`/`friSetup`) and sends to `peer.remote` (default
//! `127.0.0.1:49938`, [`fri_protocol::DEFAULT_PORT`]). Datagrams from another IP address
//! than the remote's are ignored and counted.
//!
//! # The configuration file
//!
//! `config/sim.toml` has the tables `[peer]` ([`PeerConfig`]), `[model]` (the plant, a
//! [`ModelConfig`]), `[plant]` ([`PlantConfig`]), `[krc]` ([`KrcConfig`]), `[sensor]`
//! ([`SensorSettings`]), `[faults]` ([`FaultConfig`]) and `[[load]]` ([`LoadConfig`]); every
//! key has a default except `[model]`. Unknown keys are errors; values are checked before
//! anything runs and errors name the key and the value. The command line overrides the
//! common settings ([`Overrides`]).

use crate::model::{Model, ModelConfig, ModelError};
use crate::sim::faults::{Direction, FaultConfig, FaultError, FaultInjector, LinkStats};
use crate::sim::krc::{Check, Krc, KrcConfig, KrcError, KrcEvent, PerJoint, QualityLevel, Receipt};
use crate::sim::{
    ElasticJoints, Friction, Load, Plant, ScheduledLoad, Sensor, SensorConfig, SimError,
};
use fri_protocol::{ControlStrategy, FriState, Quality, seq_diff};
use nalgebra::{SVector, Vector3};
use serde::Deserialize;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Joints of the LWR.
const N: usize = 7;

/// What can go wrong in the peer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PeerError {
    /// The configuration file could not be read or parsed.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong (the parser names the key, line and column).
        message: String,
    },
    /// A setting out of range.
    #[error("setting '{key}' = {value}: {reason}")]
    BadSetting {
        /// The key, e.g. `peer.period_ms`.
        key: String,
        /// The value as given.
        value: String,
        /// What it must be.
        reason: String,
    },
    /// The emulated controller.
    #[error(transparent)]
    Krc(#[from] KrcError),
    /// The fault settings.
    #[error(transparent)]
    Fault(#[from] FaultError),
    /// A model.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The plant or the sensor.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A socket operation.
    #[error("{what} {addr}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The address involved.
        addr: SocketAddr,
        /// The error.
        source: std::io::Error,
    },
}

fn bad(key: &str, value: impl std::fmt::Display, reason: &str) -> PeerError {
    PeerError::BadSetting {
        key: key.to_owned(),
        value: value.to_string(),
        reason: reason.to_owned(),
    }
}

/// How often a lockstep wait for an answer looks at the stop flag.
const STOP_POLL: Duration = Duration::from_millis(20);

/// Longest `peer.timeout_ms` accepted \[ms\]: a minute of wall clock without an answer.
pub const MAX_TIMEOUT_MS: u32 = 60_000;

/// How the peer keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// An absolute periodic timer on the wall clock, as the robot.
    Realtime,
    /// The next measurement when the answer is in; simulated time, deterministic.
    Lockstep,
    /// Lockstep, and no faster than the wall clock: simulated time, at real-time pace.
    Paced,
}

/// The `[peer]` section: the transport.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PeerConfig {
    /// Where the measurements go (the remote / daemon).
    pub remote: SocketAddr,
    /// The peer's own socket.
    pub local: SocketAddr,
    /// The FRI period \[ms\] (`friOpen` argument), 1..=100; `None`: the period the KRL
    /// program opens FRI with (`krc.handshake.program`: lwrd's 1 ms, Stanford's 2 ms).
    pub period_ms: Option<u32>,
    /// The clock.
    pub clock: Clock,
    /// Lockstep and paced: the longest wall-clock wait for an answer \[ms\],
    /// 1..=[`MAX_TIMEOUT_MS`].
    pub timeout_ms: u32,
    /// Stop after this many cycles.
    pub cycles: Option<u64>,
    /// Stop after this much simulated time \[s\].
    pub duration: Option<f64>,
    /// Seed of the sensor noise and the faults (unless they have their own).
    pub seed: u64,
    /// Log nothing per event (only the summary).
    pub quiet: bool,
}

impl Default for PeerConfig {
    fn default() -> Self {
        Self {
            remote: SocketAddr::from(([127, 0, 0, 1], fri_protocol::DEFAULT_PORT)),
            local: SocketAddr::from(([127, 0, 0, 1], 0)),
            period_ms: None,
            clock: Clock::Realtime,
            timeout_ms: 100,
            cycles: None,
            duration: None,
            seed: 1,
            quiet: false,
        }
    }
}

/// The `[plant]` section: the true robot's start state, friction and integration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Start position \[rad\] (default the Dietrich & Ott start pose).
    pub q0: [f64; N],
    /// Start velocity \[rad/s\].
    pub dq0: [f64; N],
    /// Viscous friction [N·m·s/rad], one or seven values.
    pub viscous: PerJoint,
    /// Coulomb friction [N·m], one or seven values.
    pub coulomb: PerJoint,
    /// Coulomb smoothing velocity \[rad/s\].
    pub coulomb_velocity: f64,
    /// RK4 steps per servo tick, 1..=1000; default 1 for rigid joints, and for elastic ones
    /// [`Plant::elastic_substeps`] with [`crate::sim::ELASTIC_STEP`].
    pub substeps: Option<usize>,
    /// Rigid joints (the model's armature stands for the motors) or elastic ones with
    /// their motors ([`PlantConfig::elastic`]) behind the KRC's torque loop.
    pub joints: Joints,
    /// The elastic joints' parameters.
    pub elastic: ElasticConfig,
}

/// Which joints the plant has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Joints {
    /// Rigid joints: `τ` acts on the links directly.
    Rigid,
    /// Motor, harmonic drive and torque sensor in series ([`crate::sim::ElasticJoints`]).
    Elastic,
}

/// The `[plant.elastic]` section: per joint, one value or seven.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ElasticConfig {
    /// Joint stiffness `K` [N·m/rad].
    pub stiffness: PerJoint,
    /// Joint damping `D_J` [N·m·s/rad].
    pub damping: PerJoint,
    /// Reflected motor inertia `B` [kg·m²].
    pub motor_inertia: PerJoint,
}

impl Default for ElasticConfig {
    fn default() -> Self {
        Self {
            stiffness: PerJoint::Uniform(1.0e4),
            damping: PerJoint::PerJoint(vec![1.85, 1.92, 1.53, 0.73, 0.38, 0.29, 0.04]),
            motor_inertia: PerJoint::PerJoint(crate::model::LWR_MOTOR_INERTIA.to_vec()),
        }
    }
}

/// Largest `plant.substeps`.
const MAX_SUBSTEPS: usize = 1000;

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            q0: crate::model::LWR_Q0,
            dq0: [0.0; N],
            viscous: PerJoint::Uniform(0.0),
            coulomb: PerJoint::Uniform(0.0),
            coulomb_velocity: crate::sim::DEFAULT_COULOMB_VELOCITY,
            substeps: None,
            joints: Joints::Elastic,
            elastic: ElasticConfig::default(),
        }
    }
}

/// The `[sensor]` section: `msrJntPos` noise and quantisation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSettings {
    /// Standard deviation of Gaussian noise \[rad\].
    pub noise_std: f64,
    /// Quantisation step \[rad\].
    pub quantum: f64,
    /// Seed of the noise (default `peer.seed`).
    pub seed: Option<u64>,
}

/// A joint named or numbered (1-based, A1 = 1).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum JointRef {
    /// 1-based number.
    Number(usize),
    /// URDF joint name.
    Name(String),
}

fn default_end() -> f64 {
    f64::INFINITY
}

/// A scheduled external load (`[[load]]`): a wrench at a frame (`frame`, `force`,
/// `moment`) or a torque at a joint (`joint`, `torque`), on `start ≤ t < end` \[s\].
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadConfig {
    /// The frame of a wrench (a URDF link name of the plant).
    pub frame: Option<String>,
    /// Force \[N\] in `base`.
    #[serde(default)]
    pub force: [f64; 3],
    /// Moment [N·m] in `base`.
    #[serde(default)]
    pub moment: [f64; 3],
    /// The joint of a joint torque.
    pub joint: Option<JointRef>,
    /// Joint torque [N·m].
    #[serde(default)]
    pub torque: f64,
    /// Switch-on time \[s\].
    #[serde(default)]
    pub start: f64,
    /// Switch-off time \[s\] (default never).
    #[serde(default = "default_end")]
    pub end: f64,
}

/// The whole `config/sim.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// The transport.
    #[serde(default)]
    pub peer: PeerConfig,
    /// The plant's model (the truth).
    pub model: ModelConfig,
    /// The plant's state, friction, integration.
    #[serde(default)]
    pub plant: PlantConfig,
    /// The emulated controller.
    #[serde(default)]
    pub krc: KrcConfig,
    /// The position sensor.
    #[serde(default)]
    pub sensor: SensorSettings,
    /// Fault injection.
    #[serde(default)]
    pub faults: FaultConfig,
    /// External loads.
    #[serde(default, rename = "load")]
    pub loads: Vec<LoadConfig>,
}

impl SimConfig {
    /// Reads a configuration file; relative paths in it (`model.urdf`,
    /// `krc.gravity_model`) are relative to its folder.
    ///
    /// # Errors
    /// [`PeerError::Config`] naming the file and what the parser said.
    pub fn load(path: &Path) -> Result<Self, PeerError> {
        let text = std::fs::read_to_string(path).map_err(|e| PeerError::Config {
            path: path.to_owned(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_toml_str(&text, path.parent().unwrap_or(Path::new("."))).map_err(|e| match e {
            PeerError::Config { message, .. } => {
                PeerError::Config { path: path.to_owned(), message }
            }
            other => other,
        })
    }

    /// Reads a configuration file with `KEY=VALUE` settings applied on top (`--set`): any
    /// key of the file, dotted (`krc.checks.speed_limit.max_deviation=0.05`), the value in
    /// TOML syntax (a bare word is taken as a string).
    ///
    /// # Errors
    /// [`PeerError::Config`] for a file that does not parse or a setting that does not fit
    /// (naming it), [`PeerError::BadSetting`] for a malformed `KEY=VALUE`.
    pub fn load_with(path: &Path, sets: &[String]) -> Result<Self, PeerError> {
        if sets.is_empty() {
            return Self::load(path);
        }
        let text = std::fs::read_to_string(path).map_err(|e| PeerError::Config {
            path: path.to_owned(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_toml_str_with(&text, path.parent().unwrap_or(Path::new(".")), sets).map_err(
            |e| match e {
                PeerError::Config { message, .. } => {
                    PeerError::Config { path: path.to_owned(), message }
                }
                other => other,
            },
        )
    }

    /// Parses a configuration; relative paths are taken relative to `dir`.
    ///
    /// # Errors
    /// [`PeerError::Config`] with the parser's message (key, line, column).
    pub fn from_toml_str(text: &str, dir: &Path) -> Result<Self, PeerError> {
        Self::from_toml_str_with(text, dir, &[])
    }

    /// Parses a configuration with `KEY=VALUE` settings applied on top (as
    /// [`load_with`](Self::load_with)); relative paths are taken relative to `dir`.
    ///
    /// # Errors
    /// As [`load_with`](Self::load_with), the path given as `<toml>`.
    pub fn from_toml_str_with(text: &str, dir: &Path, sets: &[String]) -> Result<Self, PeerError> {
        let config_error =
            |message: String| PeerError::Config { path: PathBuf::from("<toml>"), message };
        let mut table: toml::Table =
            text.parse().map_err(|e: toml::de::Error| config_error(e.to_string()))?;
        crate::settings::apply_all(&mut table, sets).map_err(|e| match e {
            crate::settings::SetError::Malformed { set, reason } => bad("--set", set, reason),
        })?;
        let config: Self = table.try_into().map_err(|e: toml::de::Error| {
            if sets.is_empty() {
                config_error(e.to_string().trim_end().to_owned())
            } else {
                config_error(format!("with --set {}: {}", sets.join(" --set "), e.message()))
            }
        })?;
        Ok(config.resolve_paths(dir))
    }

    fn resolve_paths(mut self, dir: &Path) -> Self {
        let config = &mut self;
        if config.model.urdf.is_relative() {
            config.model.urdf = dir.join(&config.model.urdf);
        }
        if let Some(g) = &config.krc.gravity_model
            && g.is_relative()
        {
            config.krc.gravity_model = Some(dir.join(g));
        }
        self
    }

    /// Applies the command-line overrides.
    pub fn apply(&mut self, o: &Overrides) {
        let p = &mut self.peer;
        if let Some(v) = o.remote {
            p.remote = v;
        }
        if let Some(v) = o.local {
            p.local = v;
        }
        if let Some(v) = o.period_ms {
            p.period_ms = Some(v);
        }
        if let Some(v) = o.clock {
            p.clock = v;
        }
        if let Some(v) = o.timeout_ms {
            p.timeout_ms = v;
        }
        if let Some(v) = o.cycles {
            p.cycles = Some(v);
        }
        if let Some(v) = o.duration {
            p.duration = Some(v);
        }
        if let Some(v) = o.seed {
            p.seed = v;
        }
        if o.quiet {
            p.quiet = true;
        }
        if let Some(v) = o.strategy {
            self.krc.strategy = v;
        }
        if let Some(v) = &o.gravity_model {
            self.krc.gravity_model = Some(v.clone());
        }
        if let Some(v) = o.start_cycles {
            self.krc.handshake.start_cycles = v;
        }
        if let Some(v) = o.start_quality {
            self.krc.handshake.start_quality = v;
        }
        if o.power_off {
            self.krc.power = false;
        }
        if let Some(v) = o.noise {
            self.sensor.noise_std = v;
        }
        for link in [&mut self.faults.msr, &mut self.faults.cmd] {
            if let Some(v) = o.loss {
                link.loss = v;
            }
            if let Some(v) = o.burst {
                link.burst_length = v;
            }
            if let Some(v) = o.delay_ms {
                link.delay_ms = v;
            }
            if let Some(v) = o.jitter_ms {
                link.delay_jitter_ms = v;
            }
            if let Some(v) = o.duplicate {
                link.duplicate = v;
            }
            if let Some(v) = o.reorder {
                link.reorder = v;
            }
            if let Some(v) = o.corrupt {
                link.corrupt = v;
            }
        }
        if let Some(at_ms) = o.cut_at_ms {
            self.faults.cut.push(crate::sim::faults::Cut { at_ms, duration_ms: o.cut_ms });
        }
        if let Some(at_ms) = o.restart_at_ms {
            self.faults
                .restart
                .push(crate::sim::faults::Restart { at_ms, off_ms: o.restart_off_ms });
        }
    }

    /// The FRI period \[ms\]: `peer.period_ms`, or the KRL program's `friOpen` period.
    pub fn period_ms(&self) -> u32 {
        self.peer.period_ms.unwrap_or_else(|| self.krc.handshake.program.period_ms())
    }

    /// Checks the peer's own settings (the rest is checked as it is built).
    ///
    /// # Errors
    /// [`PeerError::BadSetting`] naming the key and the value.
    pub fn validate(&self) -> Result<(), PeerError> {
        let p = &self.peer;
        if !(1..=100).contains(&self.period_ms()) {
            return Err(bad(
                "peer.period_ms",
                self.period_ms(),
                "must be 1..=100 (the friOpen period)",
            ));
        }
        if !(1..=MAX_TIMEOUT_MS).contains(&p.timeout_ms) {
            return Err(bad(
                "peer.timeout_ms",
                p.timeout_ms,
                &format!("must be in 1..={MAX_TIMEOUT_MS} [ms]"),
            ));
        }
        if p.cycles == Some(0) {
            return Err(bad("peer.cycles", 0, "must be ≥ 1"));
        }
        if let Some(d) = p.duration
            && !(d.is_finite() && d > 0.0)
        {
            return Err(bad("peer.duration", d, "must be finite and > 0 [s]"));
        }
        if p.remote.port() == 0 {
            return Err(bad("peer.remote", p.remote, "needs a port"));
        }
        if let Some(n) = self.plant.substeps
            && !(1..=MAX_SUBSTEPS).contains(&n)
        {
            return Err(bad("plant.substeps", n, "must be 1..=1000"));
        }
        self.faults.validate()?;
        Ok(())
    }

    /// Builds the plant, the controller's model, the sensor and the emulator.
    ///
    /// # Errors
    /// Any setting out of range, a model that does not load, a load on an unknown frame or
    /// joint.
    pub fn build_krc(&self) -> Result<Krc, PeerError> {
        self.validate()?;
        let model: Model<N> = self.model.build()?;
        let krc_model: Model<N> = match &self.krc.gravity_model {
            None => model.clone(),
            Some(path) if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("urdf")) => {
                let config = ModelConfig {
                    urdf: path.clone(),
                    gravity: model.gravity().into(),
                    armature: crate::model::Armature::PerJoint(model.armature().to_vec()),
                    payload: None,
                };
                config.build()?
            }
            Some(path) => ModelConfig::load(path)?.build()?,
        };
        let pc = &self.plant;
        let mut plant = Plant::new(model, SVector::from(pc.q0), SVector::from(pc.dq0))?;
        let viscous = resolve(&pc.viscous, "plant.viscous")?;
        let coulomb = resolve(&pc.coulomb, "plant.coulomb")?;
        plant.set_friction(Friction {
            viscous: SVector::from(viscous),
            coulomb: SVector::from(coulomb),
            coulomb_velocity: pc.coulomb_velocity,
        })?;
        if pc.joints == Joints::Elastic {
            let e = &pc.elastic;
            plant.set_elastic(ElasticJoints {
                stiffness: SVector::from(resolve(&e.stiffness, "plant.elastic.stiffness")?),
                damping: SVector::from(resolve(&e.damping, "plant.elastic.damping")?),
                motor_inertia: SVector::from(resolve(
                    &e.motor_inertia,
                    "plant.elastic.motor_inertia",
                )?),
            })?;
        }
        let tick = 1e-3 / f64::from(self.krc.servo_ticks_per_ms.max(1));
        let substeps = pc.substeps.unwrap_or_else(|| {
            plant.elastic_substeps(tick, crate::sim::ELASTIC_STEP, MAX_SUBSTEPS).unwrap_or(1)
        });
        plant.set_substeps(substeps);
        for (i, l) in self.loads.iter().enumerate() {
            let load = match (&l.frame, &l.joint) {
                (Some(frame), None) => Load::Wrench {
                    frame: plant.model().frame_id(frame)?,
                    force: Vector3::from(l.force),
                    torque: Vector3::from(l.moment),
                },
                (None, Some(joint)) => {
                    let joints = plant.model().joints();
                    let index = match joint {
                        JointRef::Number(k) if (1..=N).contains(k) => k - 1,
                        JointRef::Name(name) => {
                            joints.iter().position(|j| &j.name == name).ok_or_else(|| {
                                bad(&format!("load[{i}].joint"), name, "no joint of that name")
                            })?
                        }
                        JointRef::Number(k) => {
                            return Err(bad(&format!("load[{i}].joint"), k, "must be 1..=7"));
                        }
                    };
                    Load::JointTorque { joint: index, torque: l.torque }
                }
                _ => {
                    return Err(bad(
                        &format!("load[{i}]"),
                        format!("frame = {:?}, joint = {:?}", l.frame, l.joint),
                        "give either frame (with force/moment) or joint (with torque)",
                    ));
                }
            };
            plant.add_load(ScheduledLoad::new(l.start, l.end, load))?;
        }
        let sensor = Sensor::new(SensorConfig {
            noise_std: self.sensor.noise_std,
            quantum: self.sensor.quantum,
            seed: self.sensor.seed.unwrap_or(self.peer.seed),
        })?;
        Ok(Krc::new(&self.krc, self.period_ms(), plant, krc_model, sensor)?)
    }
}

fn resolve(values: &PerJoint, key: &str) -> Result<[f64; N], PeerError> {
    Ok(values.resolve(key)?)
}

/// The settings the command line can override (`lwrd sim-peer --help`). The fault flags
/// apply to both directions; the file sets them per direction. `set` (any key) is applied
/// when the file is read ([`SimConfig::load_with`]), the rest by [`SimConfig::apply`].
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Overrides {
    /// Any setting of the file, KEY=VALUE with a dotted key and a TOML value, e.g.
    /// `--set krc.checks.speed_limit.max_deviation=0.05` (repeatable; applied before the
    /// other flags).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The remote's address, where the measurements go [peer.remote].
    #[arg(long)]
    pub remote: Option<SocketAddr>,
    /// The peer's own address [peer.local].
    #[arg(long)]
    pub local: Option<SocketAddr>,
    /// FRI period in ms, 1..=100 [peer.period_ms].
    #[arg(long = "period", visible_alias = "period-ms")]
    pub period_ms: Option<u32>,
    /// realtime, lockstep or paced (lockstep at real-time pace) [peer.clock].
    #[arg(long, value_enum)]
    pub clock: Option<Clock>,
    /// Lockstep and paced: longest wait for an answer, ms of wall clock, 1..=60000
    /// [peer.timeout_ms].
    #[arg(long)]
    pub timeout_ms: Option<u32>,
    /// Stop after this many cycles [peer.cycles].
    #[arg(long)]
    pub cycles: Option<u64>,
    /// Stop after this much simulated time, s [peer.duration].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Seed of the sensor noise and the faults [peer.seed].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Log only the summary [peer.quiet].
    #[arg(long)]
    pub quiet: bool,
    /// Strategy at friOpen: 10 joint position, 30 joint impedance [krc.strategy].
    #[arg(long)]
    pub strategy: Option<i32>,
    /// The controller's model (model file or URDF) for g_KRC [krc.gravity_model].
    #[arg(long)]
    pub gravity_model: Option<PathBuf>,
    /// Cycles of good quality before friStart [krc.handshake.start_cycles].
    #[arg(long)]
    pub start_cycles: Option<u32>,
    /// Quality friStart waits for [krc.handshake.start_quality].
    #[arg(long, value_enum)]
    pub start_quality: Option<QualityLevel>,
    /// Start with the drives off [krc.power = false].
    #[arg(long)]
    pub power_off: bool,
    /// Noise on msrJntPos, standard deviation in rad [sensor.noise_std].
    #[arg(long)]
    pub noise: Option<f64>,
    /// Loss probability, both directions [faults.*.loss].
    #[arg(long)]
    pub loss: Option<f64>,
    /// Datagrams per loss burst [faults.*.burst_length].
    #[arg(long)]
    pub burst: Option<u32>,
    /// Added delay in ms, both directions [faults.*.delay_ms].
    #[arg(long)]
    pub delay_ms: Option<f64>,
    /// Added uniform jitter in ms, both directions [faults.*.delay_jitter_ms].
    #[arg(long)]
    pub jitter_ms: Option<f64>,
    /// Duplication probability [faults.*.duplicate].
    #[arg(long)]
    pub duplicate: Option<f64>,
    /// Reordering probability [faults.*.reorder].
    #[arg(long)]
    pub reorder: Option<f64>,
    /// Corruption probability [faults.*.corrupt].
    #[arg(long)]
    pub corrupt: Option<f64>,
    /// A network cut starting at this time, ms [[faults.cut]].
    #[arg(long)]
    pub cut_at_ms: Option<f64>,
    /// Length of that cut, ms.
    #[arg(long, default_value_t = 100.0)]
    pub cut_ms: f64,
    /// A controller restart at this time, ms [[faults.restart]].
    #[arg(long)]
    pub restart_at_ms: Option<f64>,
    /// Silence of that restart before friOpen, ms.
    #[arg(long, default_value_t = 100)]
    pub restart_off_ms: u32,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Cycles run.
    pub cycles: u64,
    /// Simulated time at the end \[s\].
    pub sim_time: f64,
    /// Wall-clock time of the run \[s\].
    pub wall_time: f64,
    /// Measurement datagrams sent on the socket (duplicates included, lost ones not).
    pub sent: u64,
    /// Datagrams received on the socket (from the remote's address).
    pub received: u64,
    /// Datagrams from other addresses, ignored.
    pub foreign: u64,
    /// Lockstep and paced: cycles that waited the whole timeout.
    pub timeouts: u64,
    /// Realtime and paced: cycles that started more than half a period late (the schedule
    /// started again from each).
    pub overruns: u64,
    /// Realtime: cycles ended as their answer came in (the others end at the deadline).
    pub ended_by_answer: u64,
    /// Lockstep with a [`Backpressure`]: cycles that waited for the remote's recorder.
    pub backpressure_waits: u64,
    /// ... and the wall-clock time they waited \[s\].
    pub backpressure_seconds: f64,
    /// The controller's counts (answered, missed, late, old, duplicates, decode errors,
    /// checks by code).
    pub krc: crate::sim::krc::KrcCounters,
    /// The injector on the measurements.
    pub msr_faults: LinkStats,
    /// The injector on the commands.
    pub cmd_faults: LinkStats,
    /// State at the end.
    pub state: FriState,
    /// Quality at the end.
    pub quality: Quality,
    /// Strategy at the end.
    pub strategy: ControlStrategy,
    /// Error code at the end.
    pub error_code: i32,
    /// The plant's position at the end \[rad\].
    pub q: [f64; N],
    /// FNV-1a (64 bit) of every measurement byte sent, in order: equal digests, equal
    /// streams.
    pub digest: u64,
    /// Every event of the run (at most 100 000).
    pub events: Vec<KrcEvent>,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let k = &self.krc;
        writeln!(
            f,
            "sim-peer: {} cycles, {:.3} s simulated in {:.3} s",
            self.cycles, self.sim_time, self.wall_time
        )?;
        writeln!(
            f,
            "  datagrams: {} measurements sent, {} received ({} foreign)",
            self.sent, self.received, self.foreign
        )?;
        writeln!(
            f,
            "  answers: {} in time, {} missed ({} late, {} old, {} duplicate, {} unexpected, {} undecodable)",
            k.answered, k.missed, k.late, k.old, k.duplicates, k.unexpected, k.decode_errors
        )?;
        writeln!(
            f,
            "  lockstep timeouts {}, overruns {} (cycles ended by their answer {}), \
             waits for the recorder {} ({:.3} s)",
            self.timeouts,
            self.overruns,
            self.ended_by_answer,
            self.backpressure_waits,
            self.backpressure_seconds
        )?;
        let fired: Vec<String> = Check::ALL
            .iter()
            .filter(|c| k.checks[c.code() as usize] > 0)
            .map(|c| format!("{} {} ×{}", c.code(), c.name(), k.checks[c.code() as usize]))
            .collect();
        writeln!(
            f,
            "  checks fired: {}",
            if fired.is_empty() { "none".to_owned() } else { fired.join(", ") }
        )?;
        let faults = |s: &LinkStats| {
            format!(
                "lost {} (bursts {}), cut {}, corrupted {}, delayed {}, reordered {}, duplicated {}",
                s.lost, s.bursts, s.cut, s.corrupted, s.delayed, s.reordered, s.duplicated
            )
        };
        writeln!(f, "  faults msr: {}", faults(&self.msr_faults))?;
        writeln!(f, "  faults cmd: {}", faults(&self.cmd_faults))?;
        writeln!(
            f,
            "  end: state {:?}, quality {:?}, strategy {:?}, error code {}",
            self.state, self.quality, self.strategy, self.error_code
        )?;
        writeln!(f, "  q [rad]: {:.4?}", self.q)?;
        write!(f, "  digest {:016x}", self.digest)
    }
}

/// FNV-1a, 64 bit.
#[derive(Debug, Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    const START: Self = Self(0xcbf2_9ce4_8422_2325);

    fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// The `reflSeqCount` of a received datagram, if it is long enough to have one.
fn refl_of(bytes: &[u8]) -> Option<u16> {
    (bytes.len() >= 4).then(|| u16::from_le_bytes([bytes[2], bytes[3]]))
}

/// The `sendSeqCount` of a datagram.
fn seq_of(bytes: &[u8]) -> Option<u16> {
    (bytes.len() >= 2).then(|| u16::from_le_bytes([bytes[0], bytes[1]]))
}

const MAX_EVENTS: usize = 100_000;

/// Lockstep: the records the remote has not written yet, and how many the simulated world
/// lets it have before it waits ([`Peer::set_backpressure`]).
#[derive(Debug, Clone)]
pub struct Backpressure {
    /// The count to watch (the daemon's `Daemon::record_backlog`).
    pub backlog: crate::rt::Backlog,
    /// No measurement is sent while the backlog holds more records than this: below the
    /// smallest queue on the records' way (the RT ring, the recorder's queue), nothing is
    /// dropped.
    pub high_water: u64,
}

/// The simulated peer: a [`Krc`] behind a UDP socket and a [`FaultInjector`].
#[derive(Debug)]
pub struct Peer {
    config: PeerConfig,
    krc: Krc,
    socket: UdpSocket,
    injector: FaultInjector,
    restarts: Vec<(crate::sim::faults::Restart, bool)>,
    summary: Summary,
    digest: Fnv,
    silent_logged: bool,
    backpressure: Option<Backpressure>,
}

impl Peer {
    /// Builds the emulator and binds the socket.
    ///
    /// # Errors
    /// Any setting out of range, a model that does not load, a socket that cannot be bound.
    pub fn new(config: &SimConfig) -> Result<Self, PeerError> {
        let krc = config.build_krc()?;
        let injector = FaultInjector::new(&config.faults, config.peer.seed)?;
        let local = config.peer.local;
        let socket = UdpSocket::bind(local).map_err(|source| PeerError::Io {
            what: "cannot bind",
            addr: local,
            source,
        })?;
        // Waits are ppoll's (see `recv`); a read never blocks.
        socket.set_nonblocking(true).map_err(|source| PeerError::Io {
            what: "cannot configure",
            addr: local,
            source,
        })?;
        let summary = Summary {
            cycles: 0,
            sim_time: 0.0,
            wall_time: 0.0,
            sent: 0,
            received: 0,
            foreign: 0,
            timeouts: 0,
            overruns: 0,
            ended_by_answer: 0,
            backpressure_waits: 0,
            backpressure_seconds: 0.0,
            krc: *krc.counters(),
            msr_faults: LinkStats::default(),
            cmd_faults: LinkStats::default(),
            state: krc.state(),
            quality: krc.quality(),
            strategy: krc.strategy(),
            error_code: 0,
            q: [0.0; N],
            digest: Fnv::START.0,
            events: Vec::new(),
        };
        Ok(Self {
            config: config.peer.clone(),
            krc,
            socket,
            injector,
            restarts: config.faults.restart.iter().map(|r| (*r, false)).collect(),
            summary,
            digest: Fnv::START,
            silent_logged: false,
            backpressure: None,
        })
    }

    /// Lockstep: from now on, waits before each measurement while `b.backlog` holds more
    /// than `b.high_water` records (see the module docs). The real-time clock ignores it: a
    /// real robot does not wait.
    pub fn set_backpressure(&mut self, b: Backpressure) {
        self.backpressure = Some(b);
    }

    /// Lockstep: waits (polling every 100 µs) while the backlog is above its mark, or until
    /// `stop`.
    fn wait_for_backlog(&mut self, stop: &AtomicBool) {
        let Some(b) = &self.backpressure else { return };
        if b.backlog.records() <= b.high_water {
            return;
        }
        let since = Instant::now();
        while b.backlog.records() > b.high_water && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_micros(100));
        }
        self.summary.backpressure_waits += 1;
        self.summary.backpressure_seconds += since.elapsed().as_secs_f64();
    }

    /// The address the peer sends from.
    ///
    /// # Errors
    /// If the socket cannot tell (it can once bound).
    pub fn local_addr(&self) -> Result<SocketAddr, PeerError> {
        self.socket.local_addr().map_err(|source| PeerError::Io {
            what: "local address of",
            addr: self.config.local,
            source,
        })
    }

    /// The emulator.
    pub fn krc(&self) -> &Krc {
        &self.krc
    }

    /// The emulator, to change it between runs (power, loads, plant state).
    pub fn krc_mut(&mut self) -> &mut Krc {
        &mut self.krc
    }

    fn log(&self, time: f64, message: impl std::fmt::Display) {
        if !self.config.quiet {
            eprintln!("[{time:10.3} s] {message}");
        }
    }

    fn done(&self, stop: &AtomicBool) -> bool {
        let c = &self.config;
        stop.load(Ordering::Relaxed)
            || self.krc.is_finished()
            || c.cycles.is_some_and(|n| self.krc.cycle() >= n)
            || c.duration.is_some_and(|d| self.krc.time() >= d - 1e-9)
    }

    fn send(&mut self, bytes: &[u8]) -> Result<(), PeerError> {
        match self.socket.send_to(bytes, self.config.remote) {
            Ok(_) => {}
            // Nobody listening (yet): the datagram is lost, as on the wire.
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => {}
            Err(source) => {
                return Err(PeerError::Io {
                    what: "cannot send to",
                    addr: self.config.remote,
                    source,
                });
            }
        }
        self.digest.update(bytes);
        self.summary.sent += 1;
        Ok(())
    }

    /// Receives one datagram with `timeout`; `Ok(None)` on timeout. Datagrams from other
    /// addresses are counted and skipped (`Ok(Some(0))` is an empty datagram).
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<Option<usize>, PeerError> {
        // SO_RCVTIMEO counts in scheduler ticks (4 ms at HZ = 250), far too coarse for a
        // 1 ms cycle: wait with ppoll(2), whose timeout is a high-resolution timer, then read.
        let timeout = timeout.max(Duration::from_micros(1));
        match crate::rt::socket::wait_readable(&self.socket, timeout) {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(source) if source.kind() == ErrorKind::Interrupted => return Ok(None),
            Err(source) => {
                return Err(PeerError::Io {
                    what: "cannot wait on",
                    addr: self.config.local,
                    source,
                });
            }
        }
        match self.socket.recv_from(buf) {
            Ok((n, from)) if from.ip() == self.config.remote.ip() => {
                self.summary.received += 1;
                Ok(Some(n))
            }
            Ok(_) => {
                self.summary.foreign += 1;
                Ok(None)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::ConnectionRefused
                ) =>
            {
                Ok(None)
            }
            Err(source) => {
                Err(PeerError::Io { what: "cannot receive on", addr: self.config.local, source })
            }
        }
    }

    fn start_of_cycle(&mut self) {
        let t_ms = self.krc.time() * 1e3;
        for i in 0..self.restarts.len() {
            let (restart, done) = self.restarts[i];
            if !done && t_ms >= restart.at_ms - 1e-9 {
                self.restarts[i].1 = true;
                self.krc.restart(restart.off_ms);
            }
        }
    }

    fn end_of_cycle(&mut self) -> Result<(), PeerError> {
        self.krc.finish_cycle()?;
        let events: Vec<KrcEvent> = self.krc.drain_events().collect();
        for e in events {
            self.log(e.time, e.kind);
            if self.summary.events.len() < MAX_EVENTS {
                self.summary.events.push(e);
            }
        }
        Ok(())
    }

    /// Runs until the configured cycles or duration are done, the KRL program ends, or
    /// `stop` is set; logs the events (unless quiet) and returns the summary.
    ///
    /// # Errors
    /// A socket error, or a plant that fails.
    pub fn run(&mut self, stop: &AtomicBool) -> Result<Summary, PeerError> {
        self.log(
            self.krc.time(),
            format_args!(
                "sim-peer: {:?} clock, period {} ms, {} -> {}, strategy {:?}",
                self.config.clock,
                self.krc.period_ms(),
                self.local_addr()?,
                self.config.remote,
                self.krc.strategy()
            ),
        );
        let started = Instant::now();
        let result = match self.config.clock {
            Clock::Lockstep => self.run_lockstep(stop, None),
            Clock::Paced => self.run_lockstep(stop, Some(started)),
            Clock::Realtime => self.run_realtime(stop, started),
        };
        let s = &mut self.summary;
        s.cycles = self.krc.cycle();
        s.sim_time = self.krc.time();
        s.wall_time = started.elapsed().as_secs_f64();
        s.krc = *self.krc.counters();
        s.msr_faults = self.injector.stats(Direction::Msr);
        s.cmd_faults = self.injector.stats(Direction::Cmd);
        s.state = self.krc.state();
        s.quality = self.krc.quality();
        s.strategy = self.krc.strategy();
        s.error_code = self.krc.error_code();
        s.q = (*self.krc.plant().q()).into();
        s.digest = self.digest.0;
        result.map(|()| self.summary.clone())
    }

    /// Lockstep; with `paced`, the wall-clock instant of cycle 0, each cycle also waits for
    /// its instant on the wall clock.
    fn run_lockstep(&mut self, stop: &AtomicBool, paced: Option<Instant>) -> Result<(), PeerError> {
        let period = self.krc.period();
        let timeout = Duration::from_millis(u64::from(self.config.timeout_ms));
        let mut pace = paced.map(|start| Pace::new(start, self.krc.cycle(), self.krc.period_ms()));
        let mut buf = [0u8; 2048];
        // The newest measurement put on the wire (its own sequence number), and the last one
        // built: a remote answers measurements newer than all before (the daemon ignores
        // old ones and duplicates), so those are the answers to wait for.
        let mut newest_sent: Option<u16> = None;
        let mut last_built: Option<u16> = None;
        let mut expected: Vec<(u16, f64)> = Vec::with_capacity(8);
        while !self.done(stop) {
            self.wait_for_backlog(stop);
            if let Some(pace) = &mut pace
                && pace.wait(self.krc.cycle())
            {
                self.summary.overruns += 1;
            }
            self.start_of_cycle();
            let t = self.krc.time();
            let deadline = t + period;
            if let Some(msr) = self.krc.measurement() {
                let seq = msr.header.send_seq_count;
                if last_built.is_some_and(|last| seq != last.wrapping_add(1)) {
                    newest_sent = None; // the controller's counter restarted
                }
                last_built = Some(seq);
                self.injector.push(Direction::Msr, &msr.to_bytes(), u64::from(seq), t);
            }
            expected.clear();
            while let Some((packet, release)) = self.injector.pop_due(Direction::Msr, deadline) {
                self.send(packet.as_slice())?;
                let seq = packet.tag() as u16;
                if newest_sent.is_none_or(|n| seq_diff(seq, n) > 0) {
                    newest_sent = Some(seq);
                    if let Some(wire_seq) = seq_of(packet.as_slice()) {
                        expected.push((wire_seq, release));
                    }
                }
            }
            let wait_until = Instant::now() + timeout;
            // A stop ends the wait: a remote that has gone (the daemon shut down first) is
            // not waited for the whole timeout.
            while !expected.is_empty() && !stop.load(Ordering::Relaxed) {
                let left = wait_until.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    self.summary.timeouts += 1;
                    if !self.silent_logged {
                        self.silent_logged = true;
                        let ms = timeout.as_millis();
                        self.log(t, format_args!("no answer within {ms} ms (lockstep)"));
                    }
                    break;
                }
                let Some(n) = self.recv(&mut buf, left.min(STOP_POLL))? else { continue };
                let bytes = &buf[..n];
                let refl = refl_of(bytes);
                match expected.iter().position(|(seq, _)| Some(*seq) == refl) {
                    Some(i) => {
                        // Answered at once in simulated time: at the measurement's arrival.
                        let (_, sent_at) = expected.swap_remove(i);
                        self.injector.push(Direction::Cmd, bytes, 0, sent_at);
                        if self.silent_logged {
                            self.silent_logged = false;
                            self.log(t, "answers again");
                        }
                    }
                    None => self.injector.push(Direction::Cmd, bytes, 0, t),
                }
            }
            while let Some((packet, release)) = self.injector.pop_due(Direction::Cmd, deadline) {
                self.krc.receive(packet.as_slice(), release - t);
            }
            self.end_of_cycle()?;
        }
        Ok(())
    }

    fn run_realtime(&mut self, stop: &AtomicBool, start: Instant) -> Result<(), PeerError> {
        let period = Duration::from_micros(u64::from(self.krc.period_ms()) * 1000);
        let secs = |at: Instant| at.saturating_duration_since(start).as_secs_f64();
        let mut buf = [0u8; 2048];
        // The schedule: cycle `first_cycle` starts at `anchor`.
        let (mut anchor, mut first_cycle) = (start, self.krc.cycle());
        while !self.done(stop) {
            let k = u32::try_from(self.krc.cycle() - first_cycle).unwrap_or(u32::MAX);
            let mut begin = anchor + period * k;
            let now = Instant::now();
            if now < begin {
                std::thread::sleep(begin - now);
            } else if now > begin + period / 2 {
                // Late (the peer itself was held up: preempted, starved, suspended): start
                // the schedule again from now rather than catch up with cycles whose
                // deadlines have passed, which would leave the remote no time to answer and
                // turn one stall into a run of misses; a KRC's timer does not fall behind.
                let behind = now - begin;
                self.summary.overruns += 1;
                if behind > period * 10 {
                    self.log(
                        self.krc.time(),
                        format_args!(
                            "timer {:.1} ms behind: schedule restarted",
                            behind.as_secs_f64() * 1e3
                        ),
                    );
                }
                (anchor, first_cycle, begin) = (now, self.krc.cycle(), now);
            }
            let deadline = begin + period;
            self.start_of_cycle();
            let sent_at = secs(Instant::now());
            if let Some(msr) = self.krc.measurement() {
                let seq = u64::from(msr.header.send_seq_count);
                self.injector.push(Direction::Msr, &msr.to_bytes(), seq, sent_at);
            }
            // The cycle ends (checks, the plant over the period) as soon as its answer is
            // in, not at the deadline, so that the next measurement goes out on time
            // however long the plant takes (the elastic LWR: 84 articulated-body passes a
            // period); what still comes before the deadline is counted as strays.
            let mut ended = false;
            loop {
                let now = Instant::now();
                let t_now = secs(now);
                while let Some((packet, _)) = self.injector.pop_due(Direction::Msr, t_now) {
                    self.send(packet.as_slice())?;
                }
                while let Some((packet, release)) = self.injector.pop_due(Direction::Cmd, t_now) {
                    let receipt = self.krc.receive(packet.as_slice(), release - sent_at);
                    if receipt == Receipt::Accepted && !ended {
                        self.end_of_cycle()?;
                        self.summary.ended_by_answer += 1;
                        ended = true;
                    }
                }
                let now = Instant::now();
                if now >= deadline {
                    break;
                }
                let mut wake = deadline;
                for d in [Direction::Msr, Direction::Cmd] {
                    if let Some(r) = self.injector.next_release(d) {
                        wake = wake.min(start + Duration::from_secs_f64(r.max(0.0)));
                    }
                }
                let wait = wake.saturating_duration_since(now);
                if wait.is_zero() {
                    continue;
                }
                if let Some(n) = self.recv(&mut buf, wait)? {
                    let arrived = secs(Instant::now());
                    self.injector.push(Direction::Cmd, &buf[..n], 0, arrived);
                }
            }
            if !ended {
                self.end_of_cycle()?;
            }
        }
        Ok(())
    }
}

/// The wall-clock schedule of a paced run: cycle `first` starts at `anchor`, each one a
/// period after the one before.
struct Pace {
    anchor: Instant,
    first: u64,
    period: Duration,
}

impl Pace {
    fn new(anchor: Instant, first: u64, period_ms: u32) -> Self {
        Self { anchor, first, period: Duration::from_millis(u64::from(period_ms)) }
    }

    /// Sleeps until cycle `k`'s instant; true when it was already over half a period past
    /// (the schedule then starts again from now).
    fn wait(&mut self, k: u64) -> bool {
        let n = u32::try_from(k - self.first).unwrap_or(u32::MAX);
        let begin = self.anchor + self.period * n;
        let now = Instant::now();
        if now < begin {
            std::thread::sleep(begin - now);
            false
        } else if now > begin + self.period / 2 {
            (self.anchor, self.first) = (now, k);
            true
        } else {
            false
        }
    }
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::Relaxed);
}

/// A flag set by SIGINT and SIGTERM, so that a run can end with its summary.
pub fn interrupt_flag() -> &'static AtomicBool {
    #[cfg(unix)]
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
    &INTERRUPTED
}

/// `lwrd sim-peer`: loads `config`, applies the overrides, runs until done or interrupted,
/// and prints the summary on stdout.
///
/// # Errors
/// Any [`PeerError`].
pub fn main(config: &Path, overrides: &Overrides) -> Result<Summary, PeerError> {
    let mut sim = SimConfig::load_with(config, &overrides.set)?;
    sim.apply(overrides);
    let mut peer = Peer::new(&sim)?;
    let summary = peer.run(interrupt_flag())?;
    println!("{summary}");
    Ok(summary)
}

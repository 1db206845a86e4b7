//! A daemon with its control socket in this process, against the simulated KRC in lockstep
//! over loopback, for the socket's tests.

use super::repo_path;
use super::udp::{SimKrc, file_config};
use lwrd::app::config::Config;
use lwrd::daemon::Daemon;
use lwrd::ipc::protocol::ErrorCode;
use lwrd::ipc::{Client, ClientError, Recording, Service};
use lwrd::record::RecordConfig;
use serde_json::Value;
use std::path::PathBuf;
use std::time::Duration;

/// The daemon (its socket in a directory of its own) and the simulated KRC.
pub struct Rig {
    pub service: Option<Service>,
    krc: Option<SimKrc>,
    pub dir: PathBuf,
}

impl Rig {
    /// `common::udp::daemon_config` with the socket in a temporary directory named after
    /// `name`, recording off, then `edit`; the KRC of `config/sim.toml`.
    pub fn new(name: &str, edit: impl FnOnce(&mut Config)) -> Self {
        Self::with_krc(name, edit, &[])
    }

    /// As [`Rig::new`], the KRC with `KEY=VALUE` settings (`lwrd sim-peer --set`).
    pub fn with_krc(name: &str, edit: impl FnOnce(&mut Config), sets: &[&str]) -> Self {
        Self::build(name, edit, "", sets, None)
    }

    /// As [`Rig::new`], the KRC's `config/sim.toml` with `extra` TOML appended (loads,
    /// faults).
    pub fn with_sim(name: &str, edit: impl FnOnce(&mut Config), extra: &str) -> Self {
        Self::build(name, edit, extra, &[], None)
    }

    /// As [`Rig::new`], recording with `record` from the start (its directory: `records/`
    /// in the rig's own directory).
    pub fn recording(name: &str, edit: impl FnOnce(&mut Config), mut record: RecordConfig) -> Self {
        let dir = Self::dir_for(name);
        record.enabled = true;
        record.directory = dir.join("records");
        Self::build(name, edit, "", &[], Some(record))
    }

    fn dir_for(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("lwrd-ipc-{name}-{}", std::process::id()))
    }

    fn build(
        name: &str,
        edit: impl FnOnce(&mut Config),
        extra: &str,
        sets: &[&str],
        record: Option<RecordConfig>,
    ) -> Self {
        let dir = Self::dir_for(name);
        let mut config = file_config(|c| {
            c.socket.path = Some(dir.join("lwrd.sock"));
            c.record.enabled = false;
        });
        edit(&mut config);
        let daemon = Daemon::spawn(&config.daemon).unwrap();
        let krc = SimKrc::spawn_with(daemon.local_addr(), extra, sets);
        let recording = record.map(|record| {
            let info = super::shipped_info();
            Recording::new(record, info, daemon.record_backlog()).unwrap()
        });
        let service = Service::start(daemon, &config.socket, None, recording).unwrap();
        Self { service: Some(service), krc: Some(krc), dir }
    }

    pub fn path(&self) -> PathBuf {
        self.dir.join("lwrd.sock")
    }

    pub fn client(&self) -> Client {
        Client::connect(&self.path()).unwrap()
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        if let Some(s) = self.service.take() {
            let _ = s.stop();
        }
        if let Some(k) = self.krc.take() {
            k.stop();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

pub fn wait_state(c: &mut Client, state: &str) -> Value {
    lwrd::ipc::ctl::wait_until(c, state, Duration::from_secs(60), false, |s| s["state"] == state)
        .unwrap()
}

pub fn code(e: ClientError) -> (ErrorCode, Option<String>, String) {
    match e {
        ClientError::Rpc(e) => (e.code, e.field, e.message),
        other => panic!("not an RPC error: {other}"),
    }
}

pub fn file_params(name: &str) -> Value {
    lwrd::ipc::ctl::upload_params(&repo_path(name)).unwrap()
}

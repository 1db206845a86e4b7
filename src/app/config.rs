//! The configuration file `lwrd.toml` as a whole, and `lwrd config show`.
//!
//! One file configures one daemon: the daemon's sections (`[controller]`, `[model]`,
//! `[robot]`, `[session]`, `[safety]`, `[rt]`, `[fri]`, `[trajectory]`: [`DaemonConfig`]), the control
//! socket's (`[socket]`: [`SocketConfig`]) and the recorder's (`[record]`:
//! [`RecordConfig`]). Every command that reads it (`lwrd run`, `demo`, `check`,
//! `bench loop`, `config show`) takes the same `--set KEY=VALUE` settings on top of it
//! ([`crate::settings`]): a dotted key of the file and a TOML value, validated as if it
//! were written in the file (an unknown key or a bad value is an error that names it).
//!
//! # Relative paths
//!
//! Every relative path of the configuration (`controller.hierarchy`, `model.urdf`,
//! `socket.path`), in the file or in a `--set`, is relative to the folder of the file, the
//! way cargo and git read the paths in their configuration files: the daemon finds the same
//! files from whatever directory it is started in. The one place the daemon writes to,
//! `record.directory`, is relative to the state directory: under systemd
//! `StateDirectory=` (`$STATE_DIRECTORY`, `/var/lib/lwrd`: the file's folder `/etc/lwrd` is
//! read-only there), elsewhere the same folder of the file. [`Config::load`] makes them
//! absolute; `lwrd config show` prints them so.

use crate::daemon::{ConfigError, DaemonConfig};
use crate::ipc::SocketConfig;
use crate::live::LiveConfig;
use crate::record::RecordConfig;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The sections of `lwrd.toml`.
pub const SECTIONS: [&str; 12] = [
    "controller",
    "model",
    "robot",
    "session",
    "krl",
    "safety",
    "rt",
    "fri",
    "trajectory",
    "socket",
    "record",
    "live",
];

/// The whole configuration file, with `--set` applied and its relative paths resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The daemon's sections.
    pub daemon: DaemonConfig,
    /// `[socket]`: the control socket.
    pub socket: SocketConfig,
    /// `[record]`: the MCAP recorder.
    pub record: RecordConfig,
    /// `[live]`: the live view.
    pub live: LiveConfig,
    /// The file it was read from.
    pub file: PathBuf,
}

/// The configuration file and the settings on top of it, as every command that reads one
/// takes them.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// The daemon's configuration file.
    #[arg(long, default_value = "config/lwrd.toml")]
    pub config: PathBuf,
    /// A setting of the configuration file, KEY=VALUE with a dotted key and a TOML value,
    /// e.g. `--set fri.bind=127.0.0.1:49939` (repeatable, the last one wins; validated as
    /// the file; a relative path is relative to the file's folder).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// The file with the settings applied.
    ///
    /// # Errors
    /// As [`Config::load`].
    pub fn load(&self) -> Result<Config, ConfigError> {
        Config::load(&self.config, &self.set)
    }
}

/// `lwrd config`'s actions.
#[derive(Debug, clap::Subcommand)]
pub enum ConfigAction {
    /// Print the effective configuration as TOML: the file with the settings applied,
    /// every default filled in, every path absolute (read back as a file, it gives the
    /// same configuration).
    Show(ConfigArgs),
}

/// `lwrd config show`.
///
/// # Errors
/// As [`Config::load`] and [`Config::to_toml`].
pub fn config(action: &ConfigAction) -> Result<(), ConfigError> {
    match action {
        ConfigAction::Show(args) => {
            let config = args.load()?;
            println!("# lwrd config show --config {}", args.config.display());
            for set in &args.set {
                println!("#   --set {set}");
            }
            if config.socket.path.is_none() {
                println!(
                    "# socket.path unset: the socket is at {}",
                    config.socket.path().display()
                );
            }
            print!("{}", config.to_toml()?);
            Ok(())
        }
    }
}

/// The file's layout, for printing it.
#[derive(Serialize)]
struct File<'a> {
    #[serde(flatten)]
    daemon: &'a DaemonConfig,
    socket: &'a SocketConfig,
    record: &'a RecordConfig,
    live: &'a LiveConfig,
}

impl Config {
    /// Reads the file at `path` and applies `sets` (`KEY=VALUE`, in order) on top.
    ///
    /// # Errors
    /// [`ConfigError::File`] with the parser's message (it names the key), naming a
    /// section the file does not have (a misspelt `[safty]` is an error, not ignored) or
    /// a malformed setting; [`ConfigError::Value`] for a `[socket]` or `[record]` value out
    /// of its range (the daemon's sections are checked when they are built,
    /// [`DaemonConfig::build`]).
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::File { path: path.to_owned(), message: e.to_string() })?;
        Self::parse(&text, path, sets)
    }

    /// Parses `text` as the file at `file` (its folder resolves the relative paths) with
    /// `sets` on top.
    ///
    /// # Errors
    /// As [`Config::load`].
    pub fn parse(text: &str, file: &Path, sets: &[String]) -> Result<Self, ConfigError> {
        let error = |message: String| {
            let message = if sets.is_empty() {
                message
            } else {
                format!("with --set {}: {message}", sets.join(" --set "))
            };
            ConfigError::File { path: file.to_owned(), message }
        };
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e: toml::de::Error| error(e.message().to_owned()))?;
        crate::settings::apply_all(&mut table, sets).map_err(|e| error(e.to_string()))?;
        if let Some(unknown) = table.keys().find(|k| !SECTIONS.contains(&k.as_str())) {
            return Err(error(format!(
                "unknown section [{unknown}] (known: {})",
                SECTIONS.join(", ")
            )));
        }
        let section = |table: &mut toml::Table, name: &str| {
            table.remove(name).unwrap_or_else(|| toml::Value::Table(toml::Table::new()))
        };
        let socket: SocketConfig = section(&mut table, "socket")
            .try_into()
            .map_err(|e: toml::de::Error| error(format!("[socket]: {}", e.message())))?;
        let record: RecordConfig = section(&mut table, "record")
            .try_into()
            .map_err(|e: toml::de::Error| error(format!("[record]: {}", e.message())))?;
        let live: LiveConfig = section(&mut table, "live")
            .try_into()
            .map_err(|e: toml::de::Error| error(format!("[live]: {}", e.message())))?;
        let daemon: DaemonConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| error(e.message().to_owned()))?;
        let mut config = Self { daemon, socket, record, live, file: file.to_owned() };
        config.resolve_paths();
        config.socket.validate().map_err(|(key, value, reason)| ConfigError::Value {
            key,
            value,
            reason,
        })?;
        config.record.validate().map_err(|e| ConfigError::Value {
            key: "record".into(),
            value: String::new(),
            reason: e.to_string(),
        })?;
        config.live.validate().map_err(|e| ConfigError::Value {
            key: "live".into(),
            value: String::new(),
            reason: e.to_string(),
        })?;
        Ok(config)
    }

    /// The folder the relative paths are relative to: the file's, absolute.
    pub fn dir(&self) -> PathBuf {
        let parent = self.file.parent().filter(|p| !p.as_os_str().is_empty());
        let parent = parent.unwrap_or(Path::new("."));
        std::path::absolute(parent).unwrap_or_else(|_| parent.to_owned())
    }

    /// Makes every relative path absolute: against [`Config::dir`], `record.directory`
    /// against the state directory (see the module docs).
    fn resolve_paths(&mut self) {
        let dir = self.dir();
        if self.record.directory.is_relative() {
            let state = crate::rt::env_directory("STATE_DIRECTORY").unwrap_or_else(|| dir.clone());
            self.record.directory = state.join(&self.record.directory);
        }
        let resolve = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        resolve(&mut self.daemon.controller.hierarchy);
        if let Some(m) = &mut self.daemon.model {
            resolve(&mut m.urdf);
        }
        if let Some(p) = &mut self.socket.path {
            resolve(p);
        }
    }

    /// The effective configuration as TOML (`lwrd config show`): every key with its value,
    /// the defaults filled in and the paths absolute; read back as a file, it gives this
    /// configuration again.
    ///
    /// # Errors
    /// [`ConfigError::File`] if a value has no TOML form (a non-finite number).
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        let file = File {
            daemon: &self.daemon,
            socket: &self.socket,
            record: &self.record,
            live: &self.live,
        };
        let error = |message: String| ConfigError::File { path: self.file.clone(), message };
        let table = toml::Table::try_from(&file).map_err(|e| error(e.to_string()))?;
        toml::to_string(&table).map_err(|e| error(e.to_string()))
    }
}

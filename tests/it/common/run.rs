//! `lwrd run` as a child process for the integration tests: its configuration with absolute
//! paths, a control socket in a test directory, no RT, FRI on a loopback port.

use super::repo_path;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// A free UDP port on loopback.
pub fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `config/lwrd.toml` with absolute paths, the socket at `dir/lwrd.sock`, no RT, bound to
/// `port` on loopback, a receive timeout of 50 ms (lockstep: see
/// `common::udp::daemon_config`), recording off, and `extra` TOML appended; written to
/// `dir/lwrd.toml`.
pub fn config(dir: &Path, port: u16, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo_path("config/lwrd.toml")).unwrap();
    let config_dir = repo_path("config");
    let text = text
        .replace("\"hierarchy-lwr.toml\"", &format!("{:?}", config_dir.join("hierarchy-lwr.toml")))
        .replace("\"../models/", &format!("\"{}/", repo_path("models").display()))
        .replace("# path = \"/run/lwrd/lwrd.sock\"", &format!("path = {:?}", dir.join("lwrd.sock")))
        .replace("directory = \"recordings\"", &format!("directory = {:?}", dir.join("rec")));
    let text = format!(
        "{text}\n[rt]\nrequire_rt = false\nlock_memory = false\n\n\
         [fri]\nbind = \"127.0.0.1:{port}\"\nreceive_timeout_ms = 50\n{extra}"
    );
    let path = dir.join("lwrd.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `lwrd run --config config`, its stderr to `dir/stderr.log`.
pub fn spawn(dir: &Path, config: &Path) -> Child {
    let log = std::fs::File::create(dir.join("stderr.log")).unwrap();
    Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(["run", "--config"])
        .arg(config)
        .stderr(Stdio::from(log))
        .spawn()
        .unwrap()
}

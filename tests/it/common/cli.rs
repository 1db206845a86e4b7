//! `lwrd` as a command for the integration tests: run it from the repository, a scratch
//! folder per test, its output when it succeeds or is refused.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `lwrd ARGS` run in the repository.
pub fn lwrd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

/// A folder `lwrd-PREFIX-PID-NAME` in the temporary directory, not there yet.
pub fn scratch(prefix: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lwrd-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The standard output of a command that succeeded (else its standard error as the panic).
pub fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The standard error of a command that was refused (else its standard output as the
/// panic).
pub fn refused(out: &Output) -> String {
    assert!(!out.status.success(), "accepted: {}", String::from_utf8_lossy(&out.stdout));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `lwrd ctl --socket PATH ARGS…`: success, stdout, stderr.
pub fn ctl(socket: &Path, args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(["ctl", "--socket"])
        .arg(socket)
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

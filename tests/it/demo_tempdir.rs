//! `lwrd demo` keeps its control socket in a private directory of the temporary directory:
//! removed when the demo ends, and, when a demo was killed (`kill -9` runs no destructor),
//! by the next demo.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A demo with `dir` as its temporary directory.
fn demo(tmp: &Path, out: &Path, duration: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lwrd"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["demo", "--lockstep", "--duration", duration, "--out"])
        .arg(out)
        .env("TMPDIR", tmp);
    c
}

/// The `lwrd-demo-*` entries of `tmp`.
fn private_dirs(tmp: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(tmp)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("lwrd-demo-"))
        .collect();
    dirs.sort();
    dirs
}

#[test]
fn a_killed_demo_leaves_its_directory_and_the_next_demo_removes_it() {
    let base = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo_tempdir");
    let _ = std::fs::remove_dir_all(&base);
    let tmp = base.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    // A directory of a live process of ours that is not a demo's is left alone.
    let alive = tmp.join(format!("lwrd-demo-{}", std::process::id()));
    std::fs::create_dir(&alive).unwrap();
    // A demo, killed once its socket is up.
    let mut child = demo(&tmp, &base.join("out1"), "60").stdout(Stdio::piped()).spawn().unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let socket = loop {
        let line = lines.next().expect("the demo ended before its socket was up").unwrap();
        if let Some(path) = line.strip_prefix("control socket ") {
            break PathBuf::from(path);
        }
    };
    let killed = socket.parent().unwrap().to_owned();
    assert_eq!(killed, tmp.join(format!("lwrd-demo-{}", child.id())));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(killed.is_dir(), "a killed demo cannot clean up");
    // The next demo removes it, and its own directory at its end.
    let out = demo(&tmp, &base.join("out2"), "0.5").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(private_dirs(&tmp), [alive]);
}

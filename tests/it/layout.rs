//! The layout of the crate: which room (a folder of `src/`) may use which. This table is
//! the rule; the test reads every `src/<room>/**/*.rs` and the files at the top of `src/`,
//! finds every `crate::<room>` path (use statements, paths in code, doc links) and every
//! `lwrd::<room>` path (doc tests, `main.rs`), and fails naming the file, the line and the
//! forbidden arrow.
//!
//! The real-time core, `daemon`, knows the model, the controller, the trajectories, the RT
//! plumbing (and the FRI datagrams of the `fri-protocol` crate), nothing of sockets, files
//! or front ends. `app`, the front ends, sits above every other room; `main.rs` only uses
//! `app`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Each room and the rooms it may use.
const ALLOWED: &[(&str, &[&str])] = &[
    ("model", &[]),
    ("settings", &[]),
    ("rt", &[]),
    ("control", &["model"]),
    ("trajectory", &["control", "model"]),
    ("daemon", &["control", "model", "rt", "trajectory"]),
    ("sim", &["control", "model", "rt", "settings"]),
    ("record", &["control", "daemon", "model", "rt"]),
    ("ipc", &["control", "daemon", "model", "record", "rt", "trajectory"]),
    ("paper", &["control", "model", "record", "sim"]),
    ("live", &["control", "daemon", "ipc", "model", "record", "rt"]),
    (
        "app",
        &[
            "control",
            "daemon",
            "ipc",
            "live",
            "model",
            "paper",
            "record",
            "rt",
            "settings",
            "sim",
            "trajectory",
        ],
    ),
    // The files at the top of `src/`: `lib.rs` declares the rooms, `main.rs` runs `app`.
    ("lib.rs", &[]),
    ("main.rs", &["app"]),
];

/// A path from one room into another that the table does not allow.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Violation {
    file: PathBuf,
    line: usize,
    from: String,
    to: String,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}: {} → {}", self.file.display(), self.line, self.from, self.to)
    }
}

/// The room of a file under `src/`: its first folder, or the file itself at the top.
fn room_of(relative: &Path) -> String {
    let mut parts = relative.components();
    let first = parts.next().map(|c| c.as_os_str().to_string_lossy().into_owned());
    first.unwrap_or_default()
}

/// The rooms `line` names after `crate::` or `lwrd::`.
fn rooms_named(line: &str) -> Vec<String> {
    let mut named = Vec::new();
    for prefix in ["crate::", "lwrd::"] {
        let mut rest = line;
        while let Some(at) = rest.find(prefix) {
            // `lwrd::` inside a longer name (`my_lwrd::`) is not this crate.
            let before = rest[..at].chars().next_back();
            rest = &rest[at + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue;
            }
            let name: String =
                rest.chars().take_while(|c| c.is_ascii_lowercase() || *c == '_').collect();
            if !name.is_empty() {
                named.push(name);
            }
        }
    }
    named
}

/// Every forbidden arrow in `files` (paths relative to `src/`, and their text).
fn forbidden(files: &[(PathBuf, String)]) -> Vec<Violation> {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let rooms: BTreeSet<&str> = ALLOWED.iter().map(|(r, _)| *r).collect();
    let mut found = Vec::new();
    for (file, text) in files {
        let from = room_of(file);
        for (k, line) in text.lines().enumerate() {
            for to in rooms_named(line) {
                // The re-exported protocol crate is not a room of this one.
                if to == from || to == "fri_protocol" {
                    continue;
                }
                let ok = rooms.contains(to.as_str())
                    && allowed.get(from.as_str()).is_some_and(|a| a.contains(&to.as_str()));
                if !ok {
                    found.push(Violation {
                        file: file.clone(),
                        line: k + 1,
                        from: from.clone(),
                        to,
                    });
                }
            }
        }
    }
    found
}

/// Every `.rs` file under `dir`, relative to `root`, with its text.
fn read_tree(root: &Path, dir: &Path, out: &mut Vec<(PathBuf, String)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            read_tree(root, &path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&path).unwrap();
            out.push((path.strip_prefix(root).unwrap().to_owned(), text));
        }
    }
}

fn src() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    read_tree(&root, &root, &mut files);
    files
}

#[test]
fn every_arrow_between_rooms_is_allowed() {
    let files = src();
    assert!(files.len() > 50, "read {} files", files.len());
    let found = forbidden(&files);
    let list: Vec<String> = found.iter().map(ToString::to_string).collect();
    assert!(found.is_empty(), "forbidden arrows:\n{}", list.join("\n"));
}

#[test]
fn a_planted_forbidden_import_is_reported_with_its_file_line_and_arrow() {
    let mut files = src();
    files.push((
        PathBuf::from("daemon/x.rs"),
        "//! A room that reaches up.\n\nuse crate::ipc::Client;\n".to_owned(),
    ));
    // A doc link and a path in code count as much as a `use`.
    files.push((
        PathBuf::from("sim/y.rs"),
        "/// See [`crate::daemon::Daemon`].\nfn f() { crate::paper::run(); }\n".to_owned(),
    ));
    let found = forbidden(&files);
    let arrows: Vec<(String, usize, &str, &str)> = found
        .iter()
        .map(|v| (v.file.display().to_string(), v.line, v.from.as_str(), v.to.as_str()))
        .collect();
    assert_eq!(
        arrows,
        [
            ("daemon/x.rs".to_owned(), 3, "daemon", "ipc"),
            ("sim/y.rs".to_owned(), 1, "sim", "daemon"),
            ("sim/y.rs".to_owned(), 2, "sim", "paper"),
        ]
    );
    assert_eq!(found[0].to_string(), "daemon/x.rs:3: daemon → ipc");
}

#[test]
fn an_unknown_room_is_reported() {
    let found = forbidden(&[(PathBuf::from("model/z.rs"), "use crate::nowhere::X;\n".into())]);
    assert_eq!(found.len(), 1);
    assert_eq!((found[0].from.as_str(), found[0].to.as_str()), ("model", "nowhere"));
}

#[test]
fn every_room_of_src_is_in_the_table() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let listed: BTreeSet<&str> = ALLOWED.iter().map(|(r, _)| *r).collect();
    for entry in std::fs::read_dir(&root).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(listed.contains(name.as_str()), "src/{name} is not in the layout table");
    }
}

/// The rooms in an order where each uses only rooms before it, or the rooms left on a
/// cycle.
fn topological(table: &[(&str, &[&str])]) -> Result<Vec<String>, BTreeSet<String>> {
    let mut left: BTreeMap<&str, BTreeSet<&str>> =
        table.iter().map(|(r, uses)| (*r, uses.iter().copied().collect())).collect();
    let mut order = Vec::new();
    while !left.is_empty() {
        let ready: Vec<&str> = left
            .iter()
            .filter(|(_, uses)| uses.iter().all(|u| !left.contains_key(u)))
            .map(|(r, _)| *r)
            .collect();
        if ready.is_empty() {
            return Err(left.keys().map(|r| r.to_string()).collect());
        }
        for r in ready {
            left.remove(r);
            order.push(r.to_owned());
        }
    }
    Ok(order)
}

#[test]
fn the_table_has_no_cycle() {
    let order = topological(ALLOWED).unwrap_or_else(|cycle| panic!("a cycle among {cycle:?}"));
    let at = |r: &str| order.iter().position(|o| o == r).unwrap();
    assert!(at("daemon") < at("ipc") && at("ipc") < at("app"), "{order:?}");
    // Every room the table names is in it.
    for (room, uses) in ALLOWED {
        for u in *uses {
            assert!(ALLOWED.iter().any(|(r, _)| r == u), "{room} uses {u}, which is no room");
        }
    }
    // The check itself finds a planted cycle.
    let cyclic: &[(&str, &[&str])] = &[("a", &["b"]), ("b", &["c"]), ("c", &["a"]), ("d", &[])];
    assert_eq!(topological(cyclic).unwrap_err(), ["a", "b", "c"].map(String::from).into());
}

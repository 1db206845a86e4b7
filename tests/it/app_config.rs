//! One way to configure every command: `--set KEY=VALUE` on `lwrd run`, `demo`, `check`,
//! `bench loop` and `config show` (validated as the file, errors naming the key), `lwrd
//! config show` printing the effective configuration (it reads back as the same one), one
//! rule for relative paths (the configuration file's folder), and a second daemon set up
//! from the command line alone.

use crate::common::repo_path;
use crate::common::run::free_port;
use lwrd::app::config::Config;
use lwrd::ipc::Client;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn lwrd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lwrd")).args(args).output().unwrap()
}

fn text(out: &[u8]) -> String {
    String::from_utf8_lossy(out).into_owned()
}

/// A fresh directory for one test's files.
fn test_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("app_config").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn config_show_prints_the_effective_configuration_and_reads_back_as_it() {
    let out =
        lwrd(&["config", "show", "--set", "fri.bind=127.0.0.1:49939", "--set", "rt.priority=70"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let shown = text(&out.stdout);
    assert!(shown.contains("bind = \"127.0.0.1:49939\""), "{shown}");
    assert!(shown.contains("priority = 70"), "{shown}");
    // Every default filled in: keys the shipped file does not write.
    for key in
        ["silence_timeout = ", "brake_damping = ", "receive_timeout_ms = ", "queue_records = "]
    {
        assert!(shown.contains(key), "{key} missing:\n{shown}");
    }
    let expected = Config::load(
        &repo_path("config/lwrd.toml"),
        &["fri.bind=127.0.0.1:49939".to_owned(), "rt.priority=70".to_owned()],
    )
    .unwrap();
    // Read back from elsewhere: the paths are absolute, so the folder does not matter.
    let dir = test_dir("show");
    let file = dir.join("shown.toml");
    std::fs::write(&file, &shown).unwrap();
    let again = Config::load(&file, &[]).unwrap();
    assert_eq!(Config { file: expected.file.clone(), ..again }, expected);
    assert!(expected.daemon.controller.hierarchy.is_absolute());
    assert!(expected.record.directory.is_absolute());
}

#[test]
fn a_bad_setting_is_refused_by_every_command_naming_its_key() {
    for command in [
        &["config", "show"][..],
        &["run"],
        &["demo", "--lockstep"],
        &["check", "--seconds", "1"],
        &["bench", "loop", "--seconds", "1"],
    ] {
        for (set, named) in [
            ("fri.bnd=127.0.0.1:1", "unknown field `bnd`"),
            ("safty.max_missed=3", "unknown section [safty]"),
            ("rt.priority=fast", "with --set rt.priority=fast"),
            ("socket.switch_lead=10", "socket.switch_lead = 10"),
            ("fri", "--set fri: needs KEY=VALUE"),
        ] {
            let mut args = command.to_vec();
            args.extend(["--set", set]);
            let out = lwrd(&args);
            let err = text(&out.stderr) + &text(&out.stdout);
            assert!(!out.status.success(), "{args:?} succeeded");
            assert!(err.contains(named), "{args:?}: {err}");
        }
    }
}

#[test]
fn check_runs_with_the_settings() {
    let port = free_port();
    let bind = format!("fri.bind=127.0.0.1:{port}");
    let out = lwrd(&["check", "--json", "--seconds", "1", "--set", &bind]);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}{}", text(&out.stdout), text(&out.stderr)));
    let items = report["items"].as_array().unwrap();
    let fri_port = items.iter().find(|i| i["name"] == "fri-port").unwrap();
    let reason = fri_port["reason"].as_str().unwrap();
    assert!(reason.contains(&format!("127.0.0.1:{port}")), "{fri_port}");
}

#[test]
fn relative_paths_are_relative_to_the_configuration_files_folder() {
    let dir = test_dir("relative");
    let hierarchy = std::fs::read_to_string(repo_path("config/hierarchy-lwr.toml")).unwrap();
    let model = repo_path("config/model-lwr.toml");
    let hierarchy = hierarchy.replace("\"model-lwr.toml\"", &format!("{:?}", model));
    std::fs::create_dir_all(dir.join("etc")).unwrap();
    std::fs::write(dir.join("etc/h.toml"), hierarchy).unwrap();
    let file = dir.join("etc/lwrd.toml");
    std::fs::write(
        &file,
        "[controller]\nhierarchy = \"h.toml\"\n[record]\ndirectory = \"rec\"\n\
         [socket]\npath = \"run/lwrd.sock\"\n",
    )
    .unwrap();
    // From another working directory, in the file and in a setting alike.
    let out = Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .current_dir(&dir)
        .args(["config", "show", "--config", "etc/lwrd.toml", "--set", "record.directory=out/rec"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let shown: toml::Table = text(&out.stdout).parse().unwrap();
    let etc = dir.join("etc");
    let path = |section: &str, key: &str| PathBuf::from(shown[section][key].as_str().unwrap());
    assert_eq!(path("controller", "hierarchy"), etc.join("h.toml"));
    assert_eq!(path("record", "directory"), etc.join("out/rec"));
    assert_eq!(path("socket", "path"), etc.join("run/lwrd.sock"));
    // The configuration builds from there.
    let config = Config::load(&file, &[]).unwrap();
    config.daemon.build().unwrap();
}

/// Kills the child when dropped (a failed assertion included).
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_second_daemon_runs_from_the_command_line_alone() {
    let dir = test_dir("second");
    let port = free_port();
    let socket = dir.join("b.sock");
    let log = std::fs::File::create(dir.join("stderr.log")).unwrap();
    let bind = format!("fri.bind=127.0.0.1:{port}");
    let socket_set = format!("socket.path={}", socket.display());
    let record_set = format!("record.directory={}", dir.join("rec").display());
    let _daemon = Killed(
        Command::new(env!("CARGO_BIN_EXE_lwrd"))
            .args(["run", "--set", &bind, "--set", &socket_set, "--set", &record_set])
            .args(["--set", "rt.lock_memory=false"])
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    );
    let _krc = Killed(
        Command::new(env!("CARGO_BIN_EXE_lwrd"))
            .args(["sim-peer", "--remote", &format!("127.0.0.1:{port}"), "--quiet"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut last = String::new();
    while Instant::now() < deadline {
        if let Ok(mut c) = Client::connect(&socket)
            && let Ok(s) = c.call("status", None)
        {
            if s["state"] == "Monitoring" {
                return;
            }
            last = s.to_string();
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let stderr = std::fs::read_to_string(dir.join("stderr.log")).unwrap_or_default();
    panic!("no Monitoring within 120 s; last status {last}; stderr:\n{stderr}");
}

#[test]
fn the_demo_prints_plain_status_lines_into_a_pipe() {
    let dir = test_dir("demo");
    let out = Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(["demo", "--lockstep", "--duration", "1", "--out"])
        .arg(dir.join("out"))
        .stdout(Stdio::piped())
        .output()
        .unwrap();
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(!stdout.contains('\r') && !stdout.contains('\x1b'), "control characters:\n{stdout:?}");
    // Each of the demo's four waits (monitor mode, Running, the motion, monitor mode
    // again) prints its first status at once; the motion's begins in Running.
    let status_lines: Vec<&str> = stdout.lines().filter(|l| l.contains("  cycle ")).collect();
    assert!(status_lines.len() >= 4, "{stdout}");
    assert!(status_lines.iter().any(|l| l.starts_with("Running")), "{stdout}");
}

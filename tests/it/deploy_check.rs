//! `lwrd check` as a program: with `rt.require_rt = false` every item is there with a
//! verdict, none FAILs, the loop item carries its latency figures, and the verdicts agree
//! with what this test finds out by itself; and the cases that must FAIL do, with exit
//! status 1: a model file that does not exist, the FRI port taken, and `require_rt = true`
//! where SCHED_FIFO is impossible (no CAP_SYS_NICE and `RLIMIT_RTPRIO` 0).

use crate::common::repo_path;
use serde_json::Value;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// The items, in order.
const ITEMS: [&str; 12] = [
    "config",
    "gains",
    "rt-privileges",
    "memlock",
    "kernel",
    "timer",
    "clocksource",
    "cpu-governor",
    "isolated-cpus",
    "fri-port",
    "fri-robot",
    "loop",
];

/// Runs that time the loop take turns: two at once on a small machine would time each other.
static LOOP: Mutex<()> = Mutex::new(());

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lwrd-deploy-check-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `text` with `from` replaced by `to`, which must be in it.
fn replaced(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} in the shipped file");
    text.replace(from, to)
}

/// The shipped `config/lwrd.toml` with absolute paths, written to a scratch folder with
/// `extra` appended (its `[rt]` and `[fri]`), and with the model at `urdf`.
fn config(name: &str, urdf: &Path, extra: &str) -> PathBuf {
    let dir = scratch(name);
    let shipped = std::fs::read_to_string(repo_path("config/lwrd.toml")).unwrap();
    assert!(!shipped.contains("[rt]") && !shipped.contains("[fri]"), "the test appends them");
    let hierarchy = repo_path("config/hierarchy-lwr.toml");
    let text = shipped
        .replace(
            "hierarchy = \"hierarchy-lwr.toml\"",
            &format!("hierarchy = {:?}", hierarchy.display().to_string()),
        )
        .replace(
            "urdf = \"../models/kuka_lwr4plus.urdf\"",
            &format!("urdf = {:?}", urdf.display().to_string()),
        );
    assert_ne!(text, shipped, "the paths were replaced");
    let path = dir.join("lwrd.toml");
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path
}

/// For the run that must yield figures on a shared CI machine: a stall of the VM must not end
/// it, so the simulated KRC only reports missing answers and bad quality (instead of falling
/// back), and the daemon tolerates missed packets and any quality. The timing figures still
/// count every miss. These tests check the report, not the daemon's timing: the daemon is
/// held to the KRC's rules, with the shipped limits, by `daemon_realtime`.
fn tolerant(name: &str, daemon_config: &Path) -> PathBuf {
    let text = std::fs::read_to_string(daemon_config).unwrap();
    let text = replaced(&text, "max_missed = 3", "max_missed = 1000000");
    let text = replaced(&text, "min_quality = \"ok\"", "min_quality = \"unacceptable\"");
    std::fs::write(daemon_config, text).unwrap();
    let sim = std::fs::read_to_string(repo_path("config/sim.toml")).unwrap();
    let model = format!("urdf = {:?}", urdf().display().to_string());
    let sim = replaced(&sim, "urdf = \"../models/kuka_lwr4plus.urdf\"", &model);
    let sim = replaced(
        &sim,
        "[krc.checks.quality]         # 1: quality below `min` in CMD\nreaction = \"mon\"",
        "[krc.checks.quality]\nreaction = \"report\"",
    );
    let sim = replaced(
        &sim,
        "reaction = \"brakes\"\nbridge_cycles = 3",
        "reaction = \"report\"\nbridge_cycles = 3",
    );
    let path = scratch(name).join("sim.toml");
    std::fs::write(&path, sim).unwrap();
    path
}

fn urdf() -> PathBuf {
    repo_path("models/kuka_lwr4plus.urdf")
}

/// `lwrd check --json` on `config` and the simulated KRC of `sim`: exit code and the report.
fn check(command: &mut Command, config: &Path, sim: &Path, seconds: &str) -> (i32, Value) {
    let out = command
        .arg("check")
        .arg("--config")
        .arg(config)
        .arg("--sim")
        .arg(sim)
        .args(["--seconds", seconds, "--json"])
        .output()
        .expect("lwrd runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
        panic!("JSON: {e}\n{stdout}\nstderr: {}", String::from_utf8_lossy(&out.stderr))
    });
    (out.status.code().expect("exited"), report)
}

fn lwrd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lwrd"))
}

fn item<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["name"] == name)
        .unwrap_or_else(|| panic!("no item {name}: {report:#}"))
}

fn verdict<'a>(report: &'a Value, name: &str) -> &'a str {
    item(report, name)["verdict"].as_str().unwrap()
}

/// Whether this process can put a thread under SCHED_FIFO at `priority` (tried with
/// libc directly, on a thread that ends right after).
fn fifo_possible(priority: i32) -> bool {
    std::thread::spawn(move || {
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: a valid parameter for the calling thread.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap()
}

#[test]
fn without_require_rt_every_item_has_a_verdict_and_none_fails() {
    let _turn = LOOP.lock().unwrap_or_else(|e| e.into_inner());
    let path = config("ci", &urdf(), "[rt]\nrequire_rt = false\n[fri]\nbind = \"127.0.0.1:0\"");
    let sim = tolerant("ci", &path);
    let (code, report) = check(&mut lwrd(), &path, &sim, "2");
    let items = report["items"].as_array().unwrap();
    let names: Vec<&str> = items.iter().map(|i| i["name"].as_str().unwrap()).collect();
    assert_eq!(names, ITEMS, "{report:#}");
    for i in items {
        let v = i["verdict"].as_str().unwrap();
        assert!(["PASS", "WARN"].contains(&v), "{}: {v} with require_rt = false: {i:#}", i["name"]);
        assert!(!i["reason"].as_str().unwrap().is_empty(), "{} has a reason", i["name"]);
    }
    assert_eq!(code, 0, "no FAIL, exit 0: {report:#}");
    assert_eq!(report["require_rt"], false);
    let worst = if items.iter().any(|i| i["verdict"] == "WARN") { "WARN" } else { "PASS" };
    assert_eq!(report["verdict"], worst, "the verdict is the worst item's");

    // The loop ran and measured: 2 s of 1 ms cycles, percentiles in order.
    let l = &item(&report, "loop")["details"];
    let n = |key: &str| l[key].as_f64().unwrap_or_else(|| panic!("loop.{key}: {l:#}"));
    assert!(n("cycles") >= 1500.0, "about 2000 cycles in 2 s and the start: {l:#}");
    assert!(n("latency_p50_us") > 0.0);
    assert!(n("latency_p50_us") <= n("latency_p99_us"));
    assert!(n("latency_p99_us") <= n("latency_p999_us"));
    assert!(n("latency_p999_us") <= n("latency_max_us") + 10.0, "to one bin: {l:#}");
    assert_eq!(n("p999_limit_us"), 300.0);
    assert!(n("missed") >= n("longest_miss_run"));

    // The timer probe: 500 wake-ups, their lateness in order, PASS exactly when none was
    // over half a period late on a machine that is not virtual.
    let t = &item(&report, "timer");
    let d = &t["details"];
    let n = |key: &str| d[key].as_f64().unwrap_or_else(|| panic!("timer.{key}: {t:#}"));
    assert_eq!(n("wakeups"), 500.0, "{t:#}");
    assert!(n("p50_us") <= n("p99_us") && n("p99_us") <= n("max_us"), "{t:#}");
    let trusted = n("late") == 0.0 && d["virtualised"] == false;
    assert_eq!(t["verdict"] == "PASS", trusted, "{t:#}");
    assert!(t["reason"].as_str().unwrap().starts_with("500 timer wake-ups of 1 ms at "), "{t:#}");

    // Verdicts this test can find out by itself.
    let fifo = fifo_possible(80);
    assert_eq!(verdict(&report, "rt-privileges"), if fifo { "PASS" } else { "WARN" }, "{report:#}");
    let clock =
        std::fs::read_to_string("/sys/devices/system/clocksource/clocksource0/current_clocksource")
            .map(|s| s.trim().to_owned())
            .ok();
    assert_eq!(
        verdict(&report, "clocksource"),
        if clock.as_deref() == Some("tsc") { "PASS" } else { "WARN" }
    );
    // rt.cpu unset: never PASS.
    assert_eq!(verdict(&report, "isolated-cpus"), "WARN");
    assert_eq!(verdict(&report, "fri-port"), "PASS", "port 0 always binds");
    assert_eq!(verdict(&report, "fri-robot"), "WARN", "fri.robot unset: {report:#}");
    assert_eq!(verdict(&report, "config"), "PASS");
    // The shipped gains keep their sampled-data margin, each level's numbers in the reason.
    let gains = item(&report, "gains");
    assert_eq!(gains["verdict"], "PASS", "{gains:#}");
    let reason = gains["reason"].as_str().unwrap();
    for level in ["level 1", "level 2", "level 3"] {
        assert!(reason.contains(level) && reason.contains("margin"), "{reason}");
    }
    assert!(gains["details"]["levels"][2]["margin"].as_f64().unwrap() >= 1.25, "{gains:#}");
}

#[test]
fn a_model_that_does_not_exist_fails_the_config_and_the_loop() {
    let missing = std::env::temp_dir().join("lwrd-deploy-check-no-such-model.urdf");
    let path = config("bad-model", &missing, "[fri]\nbind = \"127.0.0.1:0\"");
    let (code, report) = check(&mut lwrd(), &path, &repo_path("config/sim.toml"), "1");
    assert_eq!(code, 1, "{report:#}");
    assert_eq!(report["verdict"], "FAIL");
    let config = item(&report, "config");
    assert_eq!(config["verdict"], "FAIL");
    let reason = config["reason"].as_str().unwrap();
    assert!(reason.contains("no-such-model.urdf"), "the reason names the file: {reason}");
    assert_eq!(verdict(&report, "loop"), "FAIL");
    assert!(item(&report, "loop")["reason"].as_str().unwrap().contains("not run"));
    // The rest is still checked.
    assert_eq!(report["items"].as_array().unwrap().len(), ITEMS.len());
    assert_eq!(verdict(&report, "fri-port"), "PASS");
}

#[test]
fn a_taken_fri_port_fails() {
    let _turn = LOOP.lock().unwrap_or_else(|e| e.into_inner());
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let at = taken.local_addr().unwrap();
    let path = config("port", &urdf(), &format!("[fri]\nbind = \"{at}\""));
    let sim = tolerant("port", &path);
    let (code, report) = check(&mut lwrd(), &path, &sim, "0.5");
    assert_eq!(code, 1, "{report:#}");
    let port = item(&report, "fri-port");
    assert_eq!(port["verdict"], "FAIL");
    let reason = port["reason"].as_str().unwrap();
    assert!(reason.contains(&at.to_string()) && reason.contains("in use"), "{reason}");
    drop(taken);
}

/// `setpriv`, to drop CAP_SYS_NICE from a child that would otherwise inherit it.
fn setpriv() -> Option<PathBuf> {
    ["/usr/bin/setpriv", "/bin/setpriv"].into_iter().map(PathBuf::from).find(|p| p.is_file())
}

fn has_cap_sys_nice() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let hex = status.lines().find_map(|l| l.strip_prefix("CapEff:")).unwrap();
    u64::from_str_radix(hex.trim(), 16).unwrap() & (1 << 23) != 0
}

#[test]
fn require_rt_where_sched_fifo_is_impossible_fails() {
    let path =
        config("require-rt", &urdf(), "[rt]\nrequire_rt = true\n[fri]\nbind = \"127.0.0.1:0\"");
    // Without CAP_SYS_NICE the kernel allows SCHED_FIFO only up to RLIMIT_RTPRIO
    // (`ulimit -r`); the child gets 0, so no priority at all.
    let mut command = if has_cap_sys_nice() {
        let Some(setpriv) = setpriv() else {
            println!("SKIPPED: this process has CAP_SYS_NICE and setpriv is missing to drop it");
            return;
        };
        let mut c = Command::new(setpriv);
        c.args(["--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", "--"]);
        c.arg(env!("CARGO_BIN_EXE_lwrd"));
        c
    } else {
        lwrd()
    };
    // SAFETY: setrlimit is async-signal-safe; the closure touches nothing else.
    unsafe {
        command.pre_exec(|| {
            let zero = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
            if libc::setrlimit(libc::RLIMIT_RTPRIO, &zero) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    let (code, report) = check(&mut command, &path, &repo_path("config/sim.toml"), "0.5");
    if report.get("items").is_none() {
        panic!("no report: {report:#}");
    }
    assert_eq!(report["require_rt"], true);
    let rt = item(&report, "rt-privileges");
    if rt["details"]["cap_sys_nice"] == true {
        println!("SKIPPED: setpriv could not drop CAP_SYS_NICE here: {rt:#}");
        return;
    }
    assert_eq!(rt["details"]["rlimit_rtprio_soft"], 0, "{rt:#}");
    assert_eq!(rt["verdict"], "FAIL", "{rt:#}");
    assert!(rt["reason"].as_str().unwrap().contains("SCHED_FIFO at priority 80 refused"), "{rt:#}");
    // The daemon refuses to start its RT thread, so the loop cannot run.
    let l = item(&report, "loop");
    assert_eq!(l["verdict"], "FAIL", "{l:#}");
    assert!(l["reason"].as_str().unwrap().contains("SCHED_FIFO"), "{l:#}");
    assert_eq!(code, 1);
}

/// A busy-poll window wider than a shared CPU allows (800 µs: the thread spins most of every
/// period) on an RT thread that is not pinned to an isolated core FAILs `isolated-cpus` where
/// real time is required, the reason naming the window.
#[test]
fn a_wide_busy_poll_window_on_a_shared_cpu_fails_where_real_time_is_required() {
    let _turn = LOOP.lock().unwrap_or_else(|e| e.into_inner());
    let extra = "[rt]\nrequire_rt = true\n[fri]\nbind = \"127.0.0.1:0\"\nbusy_poll_us = 800";
    let path = config("wide-window", &urdf(), extra);
    let (code, report) = check(&mut lwrd(), &path, &repo_path("config/sim.toml"), "0.5");
    let isolation = item(&report, "isolated-cpus");
    assert_eq!(isolation["verdict"], "FAIL", "{isolation:#}");
    assert_eq!(isolation["details"]["busy_poll_us"], 800, "{isolation:#}");
    let reason = isolation["reason"].as_str().unwrap();
    assert!(
        reason.contains("fri.busy_poll_us = 800: a window over 250 µs spins most of every period"),
        "{reason}"
    );
    // `lwrd run` refuses it too, so the loop does not run.
    let l = item(&report, "loop");
    assert_eq!(l["verdict"], "FAIL", "{l:#}");
    assert!(l["reason"].as_str().unwrap().contains("fri.busy_poll_us = 800"), "{l:#}");
    assert_eq!(code, 1, "{report:#}");
}

#[test]
fn bad_seconds_are_refused_before_anything_runs() {
    let out = lwrd().args(["check", "--seconds=-1", "--json"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty(), "no report");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--seconds = -1"), "{stderr}");
}

//! The systemd units (`systemd/lwrd.service`, `systemd/lwrd@.service`), the sysusers file and
//! the limits drop-in: `systemd-analyze verify` accepts both units without a warning (on a
//! copy whose ExecStart is the built binary, since verify wants it to exist), and the
//! directives a real-time daemon needs are there, and the ones that break SCHED_FIFO are
//! not. Where a systemd tool is missing the test that needs it prints why and skips.

use crate::common::repo_path;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A unit file: `section → key → values` (a key may repeat; empty values are kept).
type Unit = BTreeMap<String, BTreeMap<String, Vec<String>>>;

fn parse_unit(path: &Path) -> Unit {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut unit = Unit::new();
    let mut section = None;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        assert!(!line.ends_with('\\'), "{}:{}: no continuation lines", path.display(), n + 1);
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = Some(name.to_owned());
            unit.entry(name.to_owned()).or_default();
            continue;
        }
        let (key, value) = line
            .split_once('=')
            .unwrap_or_else(|| panic!("{}:{}: not key=value: {raw}", path.display(), n + 1));
        let section = section
            .clone()
            .unwrap_or_else(|| panic!("{}:{}: a key outside a section", path.display(), n + 1));
        unit.entry(section)
            .or_default()
            .entry(key.trim().to_owned())
            .or_default()
            .push(value.trim().to_owned());
    }
    unit
}

fn units() -> [(&'static str, Unit); 2] {
    [
        ("lwrd.service", parse_unit(&repo_path("systemd/lwrd.service"))),
        ("lwrd@.service", parse_unit(&repo_path("systemd/lwrd@.service"))),
    ]
}

/// The single value of `[Service] key` (panics when absent or repeated).
fn one<'a>(unit: &'a Unit, name: &str, section: &str, key: &str) -> &'a str {
    let values = unit.get(section).and_then(|s| s.get(key));
    match values.map(Vec::as_slice) {
        Some([v]) => v,
        other => panic!("{name}: [{section}] {key} must be set once, found {other:?}"),
    }
}

fn service_values<'a>(unit: &'a Unit, key: &str) -> Vec<&'a str> {
    unit["Service"]
        .get(key)
        .map(|v| v.iter().flat_map(|s| s.split_whitespace()).collect())
        .unwrap_or_default()
}

/// systemd's time span: `2s`, `500ms`, `1min`, or plain seconds.
fn seconds(span: &str) -> f64 {
    let split = span.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(span.len());
    let (number, unit) = span.split_at(split);
    let number: f64 = number.parse().unwrap_or_else(|_| panic!("time span {span:?}"));
    number
        * match unit {
            "" | "s" | "sec" => 1.0,
            "ms" | "msec" => 1e-3,
            "min" | "m" => 60.0,
            other => panic!("time span unit {other:?} in {span:?}"),
        }
}

/// `name` on the PATH. Missing, it fails the test (the README says the units are verified;
/// `.ci/run` installs systemd where it is missing), unless `LWRD_NO_SYSTEMD=1` says to skip
/// knowingly.
fn tool(name: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|path| {
        std::env::split_paths(&path).map(|dir| dir.join(name)).find(|p| p.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var_os("LWRD_NO_SYSTEMD").is_some_and(|v| v == "1"),
            "{name} is not installed: install systemd (apt-get install systemd), or set \
             LWRD_NO_SYSTEMD=1 to skip the unit checks"
        );
        println!("SKIPPED (LWRD_NO_SYSTEMD=1): {name} is not installed on this machine");
    }
    found
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lwrd-deploy-units-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn systemd_analyze_verifies_both_units_without_warnings() {
    let Some(analyze) = tool("systemd-analyze") else { return };
    let dir = scratch("verify");
    let binary = env!("CARGO_BIN_EXE_lwrd");
    for file in ["lwrd.service", "lwrd@.service"] {
        let text = std::fs::read_to_string(repo_path("systemd").join(file)).unwrap();
        assert!(text.contains("ExecStart=/usr/local/bin/lwrd "), "{file}: ExecStart");
        // verify checks that ExecStart's binary exists: point it at the one just built.
        let text = text.replace("ExecStart=/usr/local/bin/lwrd ", &format!("ExecStart={binary} "));
        std::fs::write(dir.join(file), text).unwrap();
    }
    // A template is verified through an instance of it.
    for unit in ["lwrd.service", "lwrd@left.service"] {
        let out = Command::new(&analyze).arg("verify").arg(dir.join(unit)).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        // verify also reports unknown keys, but only on stderr and with exit status 0.
        let ours: Vec<&str> = stderr
            .lines()
            .filter(|l| l.contains("lwrd") || l.contains(dir.to_str().unwrap()))
            .collect();
        assert!(
            out.status.success() && ours.is_empty(),
            "verify {unit}: {:?}\n{stderr}",
            out.status
        );
    }
    // The check is not blind: an unknown key is reported.
    let typo =
        std::fs::read_to_string(dir.join("lwrd.service")).unwrap().replace("UMask=", "UMaks=");
    let bad = scratch("verify-typo");
    std::fs::write(bad.join("lwrd.service"), typo).unwrap();
    let out = Command::new(&analyze).arg("verify").arg(bad.join("lwrd.service")).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("UMaks"), "verify reports typos");
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&bad).ok();
}

#[test]
fn units_carry_the_real_time_directives() {
    for (name, unit) in &units() {
        let get = |key| one(unit, name, "Service", key);
        assert_eq!(get("Type"), "notify", "{name}");
        assert_eq!(get("NotifyAccess"), "main", "{name}");
        // The daemon's host loop polls every 20 ms and pings at half the interval; start-up
        // (URDF, model, socket, RT thread) is done before READY=1. A stuck loop should be
        // noticed within seconds.
        let watchdog = seconds(get("WatchdogSec"));
        assert!((1.0..=10.0).contains(&watchdog), "{name}: WatchdogSec = {watchdog} s");
        let caps: BTreeSet<&str> = ["CAP_SYS_NICE", "CAP_IPC_LOCK"].into();
        for key in ["AmbientCapabilities", "CapabilityBoundingSet"] {
            let got: BTreeSet<&str> = service_values(unit, key).into_iter().collect();
            assert_eq!(got, caps, "{name}: {key} must be exactly CAP_SYS_NICE CAP_IPC_LOCK");
        }
        assert_eq!(get("LimitMEMLOCK"), "infinity", "{name}");
        let rtprio: u8 = get("LimitRTPRIO").parse().expect("LimitRTPRIO is a number");
        assert!(
            (lwrd::rt::thread::DEFAULT_PRIORITY..=99).contains(&rtprio),
            "{name}: LimitRTPRIO = {rtprio} below the default rt.priority"
        );
        assert_eq!(get("User"), "lwrd", "{name}");
        assert_eq!(get("Group"), "lwrd", "{name}");
        assert_eq!(get("ConfigurationDirectory"), "lwrd", "{name}");
        assert!(!get("StateDirectory").is_empty(), "{name}: StateDirectory");
        // Restarts come up in monitoring; they must never be unconditional, and ExecStart
        // must never engage by itself.
        assert_eq!(get("Restart"), "on-failure", "{name}");
        let exec: Vec<&str> = get("ExecStart").split_whitespace().collect();
        assert_eq!(&exec[..3], ["/usr/local/bin/lwrd", "run", "--config"], "{name}: {exec:?}");
        assert_eq!(exec.len(), 4, "{name}: nothing but the config after `run`: {exec:?}");
        assert!(!exec.contains(&"--start"), "{name}: ExecStart must not engage");
        // The traps of ecosystem.md §3.
        assert_ne!(unit["Service"].get("RestrictRealtime"), Some(&vec!["yes".to_owned()]));
        for (key, forbidden) in [
            ("PrivateUsers", "yes"),
            ("ProcSubset", "pid"),
            ("PrivateNetwork", "yes"),
            ("RestrictRealtime", "yes"),
        ] {
            let values = service_values(unit, key);
            assert!(!values.contains(&forbidden), "{name}: {key}={forbidden} breaks the daemon");
        }
        for key in ["CPUSchedulingPolicy", "CPUSchedulingPriority"] {
            assert!(!unit["Service"].contains_key(key), "{name}: {key} would make every thread RT");
        }
        for value in service_values(unit, "SystemCallFilter") {
            assert!(!value.starts_with('~'), "{name}: a deny-list filter ({value}) is not audited");
        }
        assert_eq!(one(unit, name, "Install", "WantedBy"), "multi-user.target", "{name}");
    }
    let [(_, plain), (_, template)] = units();
    assert_eq!(one(&plain, "lwrd.service", "Service", "RuntimeDirectory"), "lwrd");
    assert_eq!(one(&template, "lwrd@.service", "Service", "RuntimeDirectory"), "lwrd-%i");
    assert_eq!(
        one(&template, "lwrd@.service", "Service", "ExecStart"),
        "/usr/local/bin/lwrd run --config /etc/lwrd/%i.toml"
    );
    assert_eq!(
        one(&plain, "lwrd.service", "Service", "ExecStart"),
        "/usr/local/bin/lwrd run --config /etc/lwrd/lwrd.toml"
    );
}

#[test]
fn template_differs_from_the_plain_unit_only_per_instance() {
    let [(_, mut plain), (_, mut template)] = units();
    for unit in [&mut plain, &mut template] {
        unit.get_mut("Unit").unwrap().remove("Description");
        for key in ["ExecStart", "RuntimeDirectory", "StateDirectory"] {
            unit.get_mut("Service").unwrap().remove(key);
        }
    }
    assert_eq!(plain, template, "every other directive is the same");
    let [_, (_, template)] = units();
    for key in ["ExecStart", "RuntimeDirectory", "StateDirectory"] {
        assert!(one(&template, "lwrd@.service", "Service", key).contains("%i"), "{key} per arm");
    }
}

/// Every system call of a `SystemCallFilter=` group, nested groups expanded, from
/// `systemd-analyze syscall-filter`.
fn syscalls(analyze: &Path, group: &str, seen: &mut BTreeSet<String>) -> BTreeSet<String> {
    let mut calls = BTreeSet::new();
    if !seen.insert(group.to_owned()) {
        return calls;
    }
    let out = Command::new(analyze).args(["syscall-filter", group]).output().unwrap();
    assert!(out.status.success(), "systemd-analyze syscall-filter {group}");
    for line in String::from_utf8_lossy(&out.stdout).lines().skip(1) {
        let entry = line.trim();
        if entry.is_empty() || entry.starts_with('#') {
            continue;
        }
        if entry.starts_with('@') {
            calls.extend(syscalls(analyze, entry, seen));
        } else {
            calls.insert(entry.to_owned());
        }
    }
    calls
}

#[test]
fn system_call_filter_allows_what_the_rt_setup_calls() {
    let Some(analyze) = tool("systemd-analyze") else { return };
    for (name, unit) in &units() {
        let mut allowed = BTreeSet::new();
        let mut seen = BTreeSet::new();
        for entry in service_values(unit, "SystemCallFilter") {
            if entry.starts_with('@') {
                allowed.extend(syscalls(&analyze, entry, &mut seen));
            } else {
                allowed.insert(entry.to_owned());
            }
        }
        // pthread_setschedparam, sched_setaffinity, mlockall (rt::thread), setsockopt for
        // DSCP and SO_PRIORITY (rt::socket), and the UDP traffic itself.
        for call in [
            "sched_setscheduler",
            "sched_getscheduler",
            "sched_setaffinity",
            "mlockall",
            "getrlimit",
            "setsockopt",
            "recvfrom",
            "sendto",
        ] {
            assert!(allowed.contains(call), "{name}: SystemCallFilter denies {call}");
        }
    }
}

#[test]
fn unit_hardening_scores_ok_in_systemd_analyze_security() {
    let Some(analyze) = tool("systemd-analyze") else { return };
    let out = Command::new(&analyze)
        .args(["security", "--offline=yes", "--no-pager"])
        .arg(repo_path("systemd/lwrd.service"))
        .output()
        .unwrap();
    let all =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    // `--offline` is systemd 250 or newer (Debian 12 has 252).
    let line = all
        .lines()
        .find(|l| l.contains("Overall exposure level"))
        .unwrap_or_else(|| panic!("no offline security report (systemd ≥ 250 needed): {all}"));
    let score: f64 = line
        .split(':')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no score in {line:?}"));
    println!("{line}");
    // systemd rates below 4 "OK"; an unhardened service scores 9.6.
    assert!(score < 4.0, "exposure {score}: {line}");
}

#[test]
fn sysusers_creates_the_user_the_units_run_as() {
    let text = std::fs::read_to_string(repo_path("systemd/lwrd.sysusers")).unwrap();
    let entries: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(entries.len(), 1, "one entry: {entries:?}");
    assert_eq!(&entries[0][..3], ["u", "lwrd", "-"], "a system user lwrd with its group");
    let Some(sysusers) = tool("systemd-sysusers") else { return };
    let root = scratch("sysusers");
    std::fs::create_dir_all(root.join("etc")).unwrap();
    let out = Command::new(sysusers)
        .arg(format!("--root={}", root.display()))
        .arg(repo_path("systemd/lwrd.sysusers"))
        .output()
        .unwrap();
    assert!(out.status.success(), "systemd-sysusers: {}", String::from_utf8_lossy(&out.stderr));
    let passwd = std::fs::read_to_string(root.join("etc/passwd")).unwrap();
    let group = std::fs::read_to_string(root.join("etc/group")).unwrap();
    let user: Vec<&str> =
        passwd.lines().find(|l| l.starts_with("lwrd:")).unwrap().split(':').collect();
    assert!(group.lines().any(|l| l.starts_with("lwrd:")), "group lwrd: {group}");
    let uid: u32 = user[2].parse().unwrap();
    assert!(uid < 1000, "a system uid, got {uid}");
    assert_eq!(user[5], "/var/lib/lwrd", "home is the state directory");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn limits_drop_in_matches_the_unit_limits() {
    let text = std::fs::read_to_string(repo_path("systemd/99-lwrd-rt.conf")).unwrap();
    let mut limits = BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#')) {
        let fields: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(fields.len(), 4, "domain type item value: {line}");
        assert_eq!(fields[0], "@lwrd", "for the group lwrd: {line}");
        assert_eq!(fields[1], "-", "soft and hard: {line}");
        limits.insert(fields[2].to_owned(), fields[3].to_owned());
    }
    let [(_, unit), _] = units();
    assert_eq!(limits["rtprio"], one(&unit, "lwrd.service", "Service", "LimitRTPRIO"));
    assert_eq!(limits["memlock"], "unlimited");
    assert_eq!(limits.len(), 2, "{limits:?}");
}

//! `lwrd bench loop --baseline` from the outside: one invocation runs the bare echo loop,
//! the daemon, the hot law step and the hot cycle, and reports the four ratios with their
//! targets; every figure is there and consistent, the hypervisor's steal included (no
//! timing is asserted: these are benchmarks). Bad durations are refused naming the flag.

use std::process::{Command, Output};

fn lwrd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

fn text(out: &[u8]) -> String {
    String::from_utf8_lossy(out).into_owned()
}

/// On a machine busy with other work the host can stall the real-time threads for
/// milliseconds, and the simulated KRC then faults the bench (check 7, commands missing),
/// which the bench reports and exits non-zero, as it should, saying that the host was late
/// (the simulated KRC's late starts, the hypervisor's steal). Only such a run is made again,
/// up to eight times; a fault while the host kept time, or any other failure, fails at once.
fn bench_unless_the_host_was_late() -> Output {
    for _ in 0..7 {
        let out = lwrd(&["bench", "loop", "--baseline", "--seconds", "1", "--json"]);
        if out.status.success() || !text(&out.stderr).contains("the host was late:") {
            return out;
        }
        eprintln!("the host spoiled the bench: {}", text(&out.stderr));
    }
    lwrd(&["bench", "loop", "--baseline", "--seconds", "1", "--json"])
}

#[test]
fn the_baseline_reports_the_echo_the_daemon_the_hot_step_and_cycle_and_their_ratios() {
    let out = bench_unless_the_host_was_late();
    assert!(out.status.success(), "{}{}", text(&out.stdout), text(&out.stderr));
    let b: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", text(&out.stdout)));
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));
    // The echo answered about a second of measurements, each with its latency.
    let echo = &b["echo"];
    assert!(echo["cycles"].as_u64().unwrap() >= 500, "{echo}");
    assert_eq!(echo["latency"]["count"], echo["cycles"], "{echo}");
    assert!(f(&echo["latency"]["p50_us"]) > 0.0, "{echo}");
    assert!(f(&echo["latency"]["p50_us"]) >= f(&echo["compute"]["p50_us"]), "{echo}");
    // The hot step: 200 batches before, between and after the loops.
    assert_eq!(b["hot_step"]["count"], 600, "{}", b["hot_step"]);
    assert!(f(&b["hot_step"]["p50_us"]) > 0.0);
    // The hot cycle (decode, session, encode, the law included) likewise.
    assert_eq!(b["hot_cycle"]["count"], 600, "{}", b["hot_cycle"]);
    assert!(f(&b["hot_cycle"]["p50_us"]) > 0.0);
    // The daemon held in Running, the law timed in every one of those cycles.
    assert!(b["daemon"]["fault"].is_null(), "{}", b["daemon"]);
    let running = &b["daemon"]["running"];
    let cycles = running["cycles"].as_u64().unwrap();
    assert!(cycles >= 1, "{running}");
    assert_eq!(running["law"]["count"].as_u64(), Some(cycles), "{running}");
    assert_eq!(running["compute"]["count"].as_u64(), Some(cycles), "{running}");
    for phase in ["decode", "prepare", "law", "shape", "encode", "send", "bookkeeping"] {
        assert!(f(&running[phase]["p50_us"]) >= 0.0, "{phase}: {running}");
    }
    // The law is part of the compute time.
    assert!(f(&running["law"]["p50_us"]) <= f(&running["compute"]["max_us"]), "{running}");
    // The four ratios of the issue, with their targets.
    let ratios = b["ratios"].as_array().unwrap();
    let targets: Vec<f64> = ratios.iter().map(|r| f(&r["target"])).collect();
    assert_eq!(targets, [1.5, 3.0, 1.5, 1.3], "{ratios:?}");
    for r in ratios {
        assert!(f(&r["value"]).is_finite(), "{r}");
    }
    // The hypervisor's steal during each loop, where Linux accounts it: a share of the CPU
    // time, so within [0, 100] %.
    if std::path::Path::new("/proc/stat").exists() {
        for who in [&b["echo"], &b["daemon"]] {
            let steal = &who["steal"];
            let (seconds, percent) = (f(&steal["seconds"]), f(&steal["percent"]));
            assert!(seconds >= 0.0 && (0.0..=100.0).contains(&percent), "{steal}");
        }
    }
    let (compute, step) = (f(&running["compute"]["p50_us"]), f(&b["hot_step"]["p50_us"]));
    assert!((f(&ratios[0]["value"]) - compute / step).abs() < 1e-9, "{ratios:?}");
}

#[test]
fn a_duration_out_of_bounds_is_refused_naming_it() {
    for bad in ["0", "-1", "1e308", "NaN", "inf", "soon"] {
        let out = lwrd(&["bench", "loop", "--baseline", &format!("--seconds={bad}")]);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "--seconds {bad} ran");
        assert!(err.contains("--seconds") && err.contains(bad), "{bad}: {err}");
    }
}

//! `lwrd paper robustness` and `lwrd paper merge` from the outside: a study run as four
//! shards and merged gives the summary of one run, byte for byte; shards that do not make a
//! study (one missing, one twice, of different plans) and bad shard specifications are
//! refused naming what is wrong; the nominal flexible robot tracks and the unstable side
//! is found.

use crate::common::cli::{lwrd, ok, refused};
use std::path::{Path, PathBuf};
use std::process::Output;

fn scratch(name: &str) -> PathBuf {
    crate::common::cli::scratch("robustness", name)
}

/// A short study: 3 draws, 0.5 s per run.
fn study(out: &Path, shard: Option<&str>) -> Output {
    let mut args = vec!["paper", "robustness", "--draws", "3", "--duration", "0.5", "--seed", "7"];
    let out = out.to_str().unwrap().to_owned();
    args.extend(["--out", &out]);
    if let Some(s) = shard {
        args.extend(["--shard", s]);
    }
    lwrd(&args)
}

#[test]
fn four_shards_merged_equal_one_run_and_broken_sets_are_refused() {
    let whole = scratch("whole");
    let printed = ok(&study(&whole, None));
    assert!(printed.contains("Monte Carlo: "), "{printed}");
    let shards: Vec<PathBuf> = (1..=4).map(|i| scratch(&format!("shard{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        let said = ok(&study(dir, Some(&format!("{}/4", i + 1))));
        assert!(said.contains("lwrd paper merge"), "{said}");
        assert!(!dir.join("summary.json").exists(), "a shard wrote a summary");
    }
    let merged = scratch("merged");
    let mut args: Vec<String> = ["paper", "merge", "--out", merged.to_str().unwrap()]
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    args.extend(shards.iter().map(|d| d.to_str().unwrap().to_owned()));
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&lwrd(&argv));
    for file in ["summary.json", "rows.json"] {
        let a = std::fs::read(whole.join(file)).unwrap();
        let b = std::fs::read(merged.join(file)).unwrap();
        assert!(a == b, "{file} of the merged shards differs from the single run's");
    }
    assert!(merged.join("robustness.png").exists());
    // One shard missing, one given twice, one of another plan.
    let s = |k: usize| shards[k].to_str().unwrap().to_owned();
    let out_dir = scratch("bad");
    let out = out_dir.to_str().unwrap();
    let missing = refused(&lwrd(&["paper", "merge", "--out", out, &s(0), &s(1), &s(2)]));
    assert!(missing.contains("missing"), "{missing}");
    let twice =
        refused(&lwrd(&["paper", "merge", "--out", out, &s(0), &s(0), &s(1), &s(2), &s(3)]));
    assert!(twice.contains("held twice"), "{twice}");
    let other = scratch("other");
    ok(&lwrd(&[
        "paper",
        "robustness",
        "--draws",
        "2",
        "--duration",
        "0.5",
        "--seed",
        "7",
        "--shard",
        "4/4",
        "--out",
        other.to_str().unwrap(),
    ]));
    let mixed = refused(&lwrd(&[
        "paper",
        "merge",
        "--out",
        out,
        &s(0),
        &s(1),
        &s(2),
        other.to_str().unwrap(),
    ]));
    assert!(mixed.contains("different studies"), "{mixed}");
    assert!(!out_dir.join("summary.json").exists(), "a refused merge wrote a summary");
    for dir in shards.iter().chain([&whole, &merged, &other]) {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn bad_shards_and_numbers_are_refused_naming_them() {
    let dir = scratch("refused");
    let d = dir.to_str().unwrap();
    for (shard, word) in [("0/4", "shard"), ("5/4", "shard"), ("1/0", "shard"), ("x", "shard")] {
        let err = refused(&lwrd(&["paper", "robustness", "--shard", shard, "--out", d]));
        assert!(err.contains(word), "--shard {shard}: {err}");
    }
    let err = refused(&lwrd(&["paper", "robustness", "--duration", "1e308", "--out", d]));
    assert!(err.contains("--duration"), "{err}");
    let err = refused(&lwrd(&["paper", "robustness", "--draws", "0", "--out", d]));
    assert!(err.contains("--draws"), "{err}");
    let err = refused(&lwrd(&["paper", "sim1", "--shard", "1/2", "--out", d]));
    assert!(err.contains("--shard"), "{err}");
    let err = refused(&lwrd(&["paper", "merge", "--out", d]));
    assert!(err.contains("shards"), "{err}");
    let err = refused(&lwrd(&["paper", "merge", "--out", d, "/nonexistent/lwrd-shard"]));
    assert!(err.contains("rows.json"), "{err}");
    assert!(!dir.exists(), "a refused run wrote {d}");
}

#[test]
fn the_study_finds_the_nominal_robot_tracking_and_the_unstable_side() {
    let dir = scratch("findings");
    let d = dir.to_str().unwrap();
    ok(&lwrd(&["paper", "robustness", "--draws", "1", "--duration", "3", "--out", d]));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let factors = summary["factors"].as_array().unwrap();
    let row = |factor: &str, value: f64| {
        factors
            .iter()
            .find(|f| f["name"].as_str().unwrap().starts_with(factor))
            .and_then(|f| f["rows"].as_array().unwrap().iter().find(|r| r["value"] == value))
            .unwrap_or_else(|| panic!("{factor} = {value}"))
            .clone()
    };
    let nominal = row("joint stiffness", 1e4);
    assert_eq!(nominal["tracks"], true, "{nominal}");
    // No torque feedback: the links carry the motors' whole inertia, the law loses them.
    let no_loop = row("torque gain", 0.0);
    assert_eq!(no_loop["stable"], false, "{no_loop}");
    // An armature of 0 in the controller: the start pose is under the singularity floor
    // for its model (level 2's pivot ratio 9.2e-3 < 1e-2), so the check has no margin to
    // give (the daemon would fault at once); with 0.01 it has one.
    let no_armature = row("assumed armature", 0.0);
    assert_eq!(no_armature["stable"], false, "{no_armature}");
    assert!(no_armature["check_margin"].is_null(), "{no_armature}");
    let armature = row("assumed armature", 0.01);
    assert!(armature["check_margin"].as_f64().unwrap() >= 1.0, "{armature}");
    // The flexible check sees what the rigid one cannot: the slow torque loop and the
    // armature of 0.003 that the rigid check passes; it passes the nominal robot, and it
    // never says stable where the flexible simulation failed.
    let flexible = |r: &serde_json::Value| r["flexible_margin"].as_f64().unwrap();
    assert!(flexible(&nominal) >= 1.0, "{nominal}");
    let small = row("assumed armature", 0.003);
    assert!(small["check_margin"].as_f64().unwrap() >= 1.0, "{small}");
    for unstable in [&no_loop, &row("torque gain", 0.5), &small, &no_armature] {
        assert!(flexible(unstable) < 1.0, "{unstable}");
    }
    assert_eq!(summary["flexible_disagreements"], serde_json::json!([]), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The flexible check's linearisation against the nonlinear simulation it stands for: with
/// no torque feedback (k_T = 0) the check finds a pole of magnitude ρ > 1 at the start
/// pose; the simulated arm held there from a push of 1 µrad per joint grows by ρ per period
/// (the growth of its largest deviation from 0.5 s to 1.5 s within 2 % of ρ¹⁰⁰⁰'s: measured
/// e^4.978 against e^4.961).
#[test]
fn the_flexible_checks_unstable_pole_is_the_simulations_growth() {
    use lwrd::paper::{Profile, Setup, robustness};
    let setup = Setup::new(&crate::common::repo_path("config")).unwrap();
    let point = robustness::Point { torque_gain: 0.0, ..robustness::Point::NOMINAL };
    let plan = robustness::Plan { draws: 1, seed: 1, duration: 1.6 };
    let mut run = robustness::case_run(&setup, &plan, &point).unwrap();
    let check = robustness::flexible_check(&run).expect("linearised");
    assert!(check.spectral_radius > 1.0 && check.gain_margin < 1.0, "{check:?}");
    run.trajectory.rows = [Profile::Hold; 7];
    run.record = true;
    let q0 = *run.plant.q();
    run.plant.set_state(q0.add_scalar(1e-6), nalgebra::SVector::zeros()).unwrap();
    let trace = run.simulate().unwrap().trace;
    // The largest deviation over 50 ms around t (a few periods of the growing mode).
    let amplitude = |t: f64| {
        trace
            .t
            .iter()
            .zip(&trace.q)
            .filter(|(s, _)| (**s - t).abs() <= 0.025)
            .map(|(_, q)| q.iter().zip(q0.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max)
    };
    let simulated = (amplitude(1.5) / amplitude(0.5)).ln();
    let predicted = 1000.0 * check.spectral_radius.ln();
    assert!(
        (simulated - predicted).abs() <= 0.02 * predicted,
        "growth over 1 s: simulated e^{simulated:.3}, the pole's e^{predicted:.3} \
         (amplitudes {:e}, {:e} rad)",
        amplitude(0.5),
        amplitude(1.5)
    );
}

/// The flexible check refuses a sampling outside its bounds, naming it, and accepts the
/// bounds themselves.
#[test]
fn the_flexible_check_refuses_a_sampling_out_of_bounds() {
    use lwrd::paper::{Setup, robustness};
    use lwrd::sim::{FlexibleLoop, SimError, flexible_margin};
    let setup = Setup::new(&crate::common::repo_path("config")).unwrap();
    let plan = robustness::Plan { draws: 1, seed: 1, duration: 0.1 };
    let run = robustness::case_run(&setup, &plan, &robustness::Point::NOMINAL).unwrap();
    let drive = run.drive.as_ref().unwrap();
    let q = *run.plant.q();
    let nominal = FlexibleLoop { period: 1e-3, ticks: 3, delay: 0, velocity_cutoff_hz: None };
    let check =
        |s: FlexibleLoop| flexible_margin(&run.plant, &drive.control, &run.controller, &s, &q);
    for (sampling, word) in [
        (FlexibleLoop { period: 0.0, ..nominal }, "period"),
        (FlexibleLoop { period: -1e-3, ..nominal }, "period"),
        (FlexibleLoop { period: 1e308, ..nominal }, "period"),
        (FlexibleLoop { period: f64::NAN, ..nominal }, "period"),
        (FlexibleLoop { ticks: 0, ..nominal }, "ticks"),
        (FlexibleLoop { ticks: FlexibleLoop::MAX_TICKS + 1, ..nominal }, "ticks"),
        (FlexibleLoop { delay: FlexibleLoop::MAX_DELAY + 1, ..nominal }, "delay"),
        (FlexibleLoop { velocity_cutoff_hz: Some(0.0), ..nominal }, "cutoff"),
        (FlexibleLoop { velocity_cutoff_hz: Some(f64::INFINITY), ..nominal }, "cutoff"),
        (FlexibleLoop { velocity_cutoff_hz: Some(f64::NAN), ..nominal }, "cutoff"),
    ] {
        match check(sampling) {
            Err(SimError::BadLinearisation { reason }) => {
                assert!(reason.contains(word), "{sampling:?}: {reason}")
            }
            other => panic!("{sampling:?} accepted: {other:?}"),
        }
    }
    let margin = check(nominal).unwrap();
    assert!(margin.spectral_radius < 1.0 && margin.gain_margin > 1.0, "{margin:?}");
    let at_bounds = FlexibleLoop { delay: FlexibleLoop::MAX_DELAY, ..nominal };
    assert!(check(at_bounds).is_ok());
}

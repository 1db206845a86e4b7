//! `lwrd paper montecarlo --shard I/N` and `lwrd paper merge` from the outside: the planar
//! Monte Carlo run as four shards and merged gives the summary and the plot of one run,
//! byte for byte; shard sets that do not make one study (a shard missing, one twice, one of
//! another seed, duration or draw count, a robustness shard among them) are refused naming
//! what is wrong, and nothing is written.

use crate::common::cli::{lwrd, ok, refused};
use std::path::{Path, PathBuf};
use std::process::Output;

fn scratch(name: &str) -> PathBuf {
    crate::common::cli::scratch("montecarlo", name)
}

/// A short study: 8 draws of 0.5 s (or as given), seed 7.
fn study(out: &Path, draws: &str, duration: &str, seed: &str, shard: Option<&str>) -> Output {
    let out = out.to_str().unwrap();
    let mut args = vec!["paper", "montecarlo", "--draws", draws, "--duration", duration];
    args.extend(["--seed", seed, "--out", out]);
    if let Some(s) = shard {
        args.extend(["--shard", s]);
    }
    lwrd(&args)
}

fn merge(out: &Path, shards: &[&Path]) -> Output {
    let mut args = vec!["paper", "merge", "--out", out.to_str().unwrap()];
    args.extend(shards.iter().map(|d| d.to_str().unwrap()));
    lwrd(&args)
}

#[test]
fn four_shards_merged_equal_one_run_and_broken_sets_are_refused() {
    let whole = scratch("whole");
    let printed = ok(&study(&whole, "8", "0.5", "7", None));
    assert!(printed.contains("feedback linearisation"), "{printed}");
    let shards: Vec<PathBuf> = (1..=4).map(|i| scratch(&format!("shard{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        let said = ok(&study(dir, "8", "0.5", "7", Some(&format!("{}/4", i + 1))));
        assert!(said.contains("2 of 8 draws"), "{said}");
        assert!(!dir.join("summary.json").exists(), "a shard wrote a summary");
        assert!(!dir.join("max-errors.png").exists(), "a shard wrote the plot");
    }
    let merged = scratch("merged");
    let parts: Vec<&Path> = shards.iter().map(PathBuf::as_path).collect();
    let said = ok(&merge(&merged, &parts));
    fn aggregates(s: &str) -> Vec<&str> {
        s.lines().filter(|l| !l.starts_with("wrote")).collect()
    }
    assert_eq!(aggregates(&said), aggregates(&printed), "the merge printed other aggregates");
    for file in ["summary.json", "max-errors.png"] {
        let a = std::fs::read(whole.join(file)).unwrap();
        let b = std::fs::read(merged.join(file)).unwrap();
        assert!(a == b, "{file} of the merged shards differs from the single run's");
    }
    // The shards in another order make the same study.
    let reordered = scratch("reordered");
    ok(&merge(&reordered, &[parts[2], parts[0], parts[3], parts[1]]));
    let a = std::fs::read(whole.join("summary.json")).unwrap();
    assert!(a == std::fs::read(reordered.join("summary.json")).unwrap(), "order matters");

    let bad = scratch("bad");
    let missing = refused(&merge(&bad, &parts[..3]));
    assert!(missing.contains("case 3 is missing"), "{missing}");
    let twice = refused(&merge(&bad, &[parts[0], parts[0], parts[1], parts[2], parts[3]]));
    assert!(twice.contains("case 0 is held twice"), "{twice}");
    // Shard 4/4 of studies that differ in one number each.
    for (name, draws, duration, seed, what) in [
        ("seed", "8", "0.5", "8", "seed: 8"),
        ("duration", "8", "0.25", "7", "duration: 0.25"),
        ("draws", "12", "0.5", "7", "draws: 12"),
    ] {
        let other = scratch(name);
        ok(&study(&other, draws, duration, seed, Some("4/4")));
        let mixed = refused(&merge(&bad, &[parts[0], parts[1], parts[2], &other]));
        assert!(mixed.contains("different studies") && mixed.contains(what), "{name}: {mixed}");
        let _ = std::fs::remove_dir_all(&other);
    }
    // A robustness shard among Monte Carlo shards.
    let robustness = scratch("robustness");
    ok(&lwrd(&[
        "paper",
        "robustness",
        "--draws",
        "1",
        "--duration",
        "0.1",
        "--shard",
        "40/40",
        "--out",
        robustness.to_str().unwrap(),
    ]));
    let kinds = refused(&merge(&bad, &[parts[0], parts[1], parts[2], parts[3], &robustness]));
    assert!(kinds.contains("different kinds of study"), "{kinds}");
    assert!(!bad.exists(), "a refused merge wrote {}", bad.display());
    for dir in shards.iter().chain([&whole, &merged, &reordered, &robustness]) {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn bad_shards_are_refused_naming_them() {
    let dir = scratch("refused");
    let d = dir.to_str().unwrap();
    for shard in ["0/4", "5/4", "1/0", "2/10001", "x"] {
        let err = refused(&lwrd(&["paper", "montecarlo", "--shard", shard, "--out", d]));
        assert!(err.contains("shard"), "--shard {shard}: {err}");
    }
    let err = refused(&lwrd(&["paper", "merge", "--out", d, "/nonexistent/lwrd-shard"]));
    assert!(err.contains("rows.json") && err.contains("draws.json"), "{err}");
    assert!(!dir.exists(), "a refused run wrote {d}");
}

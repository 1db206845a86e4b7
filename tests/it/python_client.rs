//! The Python client's test suite (`python/tests`, unittest) against this build's `lwrd`: it
//! starts `lwrd run` and `lwrd sim-peer` itself (`python/tests/system.py`), so the README's
//! single test command runs it. Fails if a Python test fails or none ran. Needs `python3`
//! (3.9 or newer) on the PATH; the recording reader's and the plot example's tests need the
//! client's extras (`.ci/run` installs them and sets `LWRD_PYTHON_EXTRAS=required`, so that
//! they fail instead of being skipped).

use std::process::Command;

#[test]
fn the_python_client_suite_passes_against_this_build() {
    let out = Command::new("python3")
        .args(["-m", "unittest", "discover", "-s", "python/tests", "-v"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("LWRD_BIN", env!("CARGO_BIN_EXE_lwrd"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("python3 runs (the Python client's tests need python3 3.9 or newer on the PATH)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the Python client's tests failed ({}):\n{stdout}{stderr}",
        out.status
    );
    // unittest's summary line: "Ran 24 tests in 40.1s".
    let ran = stderr
        .lines()
        .find_map(|line| line.strip_prefix("Ran "))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse::<u32>().ok());
    // Exactly the count the README states ("its 28 tests"): a test lost, or one added
    // without the README, fails here.
    let readme = std::fs::read_to_string(crate::common::repo_path("README.md")).unwrap();
    let stated = readme
        .find(" tests run against a real `lwrd run`")
        .and_then(|at| readme[..at].rsplit(' ').next())
        .and_then(|n| n.parse::<u32>().ok())
        .expect("the README states the Python tests' count");
    assert_eq!(ran, Some(stated), "Python tests run against the README's count:\n{stderr}");
    if std::env::var_os("LWRD_PYTHON_EXTRAS").is_some_and(|v| v == "required") {
        assert!(!stderr.contains("skipped"), "a Python test was skipped:\n{stderr}");
    }
    // What was skipped, and why, is in the output of `cargo test -- --nocapture`.
    println!("{stderr}");
}

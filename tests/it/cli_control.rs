//! `lwrd control eval` as a user runs it: the JSON carries the library's torque, desired
//! values come from a file, the law options switch the law, errors name what was wrong.

use std::process::Command;

fn lwrd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("lwrd runs")
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

const Q0: &str = "-0.7,-0.554,0.22,1.45,-0.24,-1.1,0.4";

#[test]
fn holding_at_rest_commands_gravity_only() {
    let out = lwrd(&["control", "eval", "--hierarchy", "config/hierarchy-lwr.toml", "--q", Q0]);
    let v = json(&out);
    assert_eq!(v["levels"].as_array().unwrap().len(), 3);
    assert_eq!(v["levels"][0]["name"], "tcp translation");
    for k in 0..7 {
        let tau = v["tau"][k].as_f64().unwrap();
        let g = v["gravity"][k].as_f64().unwrap();
        assert!((tau - g).abs() < 1e-9, "joint {k}: τ {tau} vs g {g}");
    }
    assert_eq!(v["well_conditioned"], true);
}

#[test]
fn desired_values_and_law_options() {
    let dir = std::env::temp_dir().join(format!("lwrd-cli-control-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let des = dir.join("des.json");
    std::fs::write(
        &des,
        r#"{"levels": [{"x": [0.50, -0.30, 0.41], "dx": [0.1, 0.0, 0.0], "ddx": [0.5, 0.0, 0.0]}, {}, {"x": [-0.65], "ddx": [0.5]}]}"#,
    )
    .unwrap();
    let des = des.to_str().unwrap();
    let base =
        ["control", "eval", "--hierarchy", "config/hierarchy-lwr.toml", "--q", Q0, "--des", des];
    let with = json(&lwrd(&base));
    // 2 cm behind in x: level 1 pulls towards +x with about 1500 N/m · 0.0197 m.
    let e = with["levels"][0]["error"][0].as_f64().unwrap();
    assert!((e - (0.48029 - 0.50)).abs() < 1e-4, "x̃ = {e}");
    assert!((with["levels"][2]["error"][0].as_f64().unwrap() + 0.05).abs() < 1e-12);
    assert!(with["levels"][0]["energy"].as_f64().unwrap() > 0.29);
    let without = json(&lwrd(&[&base[..], &["--no-gamma"]].concat()));
    assert_eq!(without["law"], "hierarchical (without γ, case 1)");
    assert_eq!(with["levels"][0]["force"], without["levels"][0]["force"], "γ leaves level 1 alone");
    assert_ne!(with["levels"][2]["force"], without["levels"][2]["force"]);
    let fl = json(&lwrd(
        &[&base[..], &["--law", "feedback-linearisation", "--external-feedback", "0.95"]].concat(),
    ));
    assert_eq!(fl["law"], "feedback-linearisation (external feedback 0.95)");
    let case2 = json(&lwrd(&[&base[..], &["--case", "2", "--tau-ext", "0,0,0,0,0,0,2"]].concat()));
    assert_eq!(case2["law"], "hierarchical (with γ, case 2)");
    assert_ne!(case2["tau"], with["tau"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn errors_name_the_argument() {
    let out = lwrd(&["control", "eval", "--hierarchy", "config/hierarchy-lwr.toml", "--q", "0,0"]);
    assert_eq!(
        String::from_utf8_lossy(&out.stderr).trim(),
        "lwrd: --q has 2 values, the model has 7 joints"
    );
    let out = lwrd(&["control", "eval", "--hierarchy", "config/nothing.toml", "--q", Q0]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("lwrd: hierarchy = config/nothing.toml: cannot read:"), "{err}");
    let out = lwrd(&[
        "control",
        "eval",
        "--hierarchy",
        "config/hierarchy-lwr.toml",
        "--model",
        "config/model-planar6.toml",
        "--q",
        "0,0,0,0,0,0",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("lwrd: level[3].joints = \"lwr_a1_joint\": no such joint"), "{err}");
}

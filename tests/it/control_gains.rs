//! Gains with bounds that mean something: the per-level `max_stiffness` and
//! `damping_ratio_range` of the hierarchy file, and the sampled-data check of every level at
//! the control period — on the file at start, and on `set_gains` through the socket.

use crate::common::udp::{SimKrc, daemon_config, file_config};
use crate::common::{planar6, repo_path};
use lwrd::control::{ControlError, GainCheck, Hierarchy, HierarchyConfig, Law, SampledData};
use lwrd::daemon::Daemon;
use lwrd::ipc::protocol::ErrorCode;
use lwrd::ipc::{Client, ClientError, Service};
use serde_json::json;
use std::path::PathBuf;
use std::time::Duration;

fn planar(file: &str) -> Hierarchy<6> {
    let config = HierarchyConfig::load(&repo_path(file)).unwrap();
    Hierarchy::new(&config, &planar6()).unwrap()
}

fn at(period: f64) -> SampledData {
    SampledData::new(
        period,
        SampledData::DEFAULT_GAIN_MARGIN,
        None,
        SampledData::DEFAULT_LATENCY,
        256,
    )
    .unwrap()
}

/// The planar robot's third level of simulations #2/#3 at 1 ms: `D T / Λ ≈ 1.1` at the
/// paper's start pose, below the margin; at the 0.5 ms the paper runs use it passes there.
/// Over the whole joint range (smaller `Λ` in places) it fails at both periods.
#[test]
fn the_planar_third_level_fails_at_one_millisecond() {
    let h = planar("config/hierarchy-planar6-sim23.toml");
    let start = [lwrd::paper::planar_desired_start()];
    let check = GainCheck::at_poses(&planar6(), &h, Law::default(), &at(1e-3), &start);
    let third = &check.levels[2];
    assert!(third.damping_t > 1.0 && third.damping_t < 1.2, "{third:?}");
    assert!(third.margin > 1.0 && third.margin < 1.25, "{third:?}");
    match check.verify().unwrap_err() {
        ControlError::GainMargin { level, margin, required, .. } => {
            assert_eq!((level, required), (3, SampledData::DEFAULT_GAIN_MARGIN));
            assert!(margin < required);
        }
        other => panic!("{other}"),
    }
    let half = GainCheck::at_poses(&planar6(), &h, Law::default(), &at(5e-4), &start);
    assert!(half.passed(), "{}", half.summary());
    let everywhere = GainCheck::run(&planar6(), &h, Law::default(), &at(5e-4));
    assert!(!everywhere.passed(), "{}", everywhere.summary());
    // Feedback linearisation's Λ_des = I keeps D T small: it passes at 1 ms everywhere.
    let fl = Law::FeedbackLinearisation { external_feedback: 1.0 };
    assert!(GainCheck::run(&planar6(), &h, fl, &at(1e-3)).passed());
    // Simulation #1's gains pass at 1 ms everywhere.
    let sim1 = planar("config/hierarchy-planar6-sim1.toml");
    let check = GainCheck::run(&planar6(), &sim1, Law::default(), &at(1e-3));
    assert!(check.passed(), "{}", check.summary());
}

fn lwr_config(edit: impl FnOnce(&mut String)) -> Result<(), String> {
    let dir = std::env::temp_dir().join(format!("lwrd-control-gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut hierarchy = std::fs::read_to_string(repo_path("config/hierarchy-lwr.toml")).unwrap();
    hierarchy = hierarchy
        .replace("model-lwr.toml", &repo_path("config/model-lwr.toml").display().to_string());
    edit(&mut hierarchy);
    let name = format!("h-{}.toml", hierarchy.len());
    std::fs::write(dir.join(&name), &hierarchy).unwrap();
    let mut config = daemon_config(|_| {});
    config.controller.hierarchy = dir.join(name);
    config.model = None;
    config.build().map(|_| ()).map_err(|e| e.to_string())
}

/// The file is refused at start, with the numbers: a stiffness above its level's
/// `max_stiffness`, a damping ratio outside its range, and gains that pass both but not the
/// sampled-data check.
#[test]
fn the_hierarchy_file_is_checked_at_start() {
    lwr_config(|_| {}).expect("the shipped hierarchy passes");
    let e = lwr_config(|h| *h = h.replace("stiffness = 1500.0", "stiffness = 6000.0")).unwrap_err();
    assert!(e.contains("level[1].stiffness") && e.contains("max_stiffness 5000"), "{e}");
    let e = lwr_config(|h| *h = h.replace("damping_ratio = 0.7     # D", "damping_ratio = 3.0 #"))
        .unwrap_err();
    assert!(e.contains("level[1].damping_ratio") && e.contains("[0.1, 2]"), "{e}");
    let e = lwr_config(|h| {
        *h = h.replace("damping = 30.0", "damping = 30.0\nmax_stiffness = 0.0");
    })
    .unwrap_err();
    assert!(e.contains("level[3].max_stiffness"), "{e}");
    // Joint 1 with a damping far beyond what 1 ms can carry.
    let e = lwr_config(|h| *h = h.replace("damping = 30.0", "damping = 300.0")).unwrap_err();
    assert!(e.contains("level 3 (joint 1): gain margin") && e.contains("D T/Λ"), "{e}");
}

struct Rig {
    service: Option<Service>,
    krc: Option<SimKrc>,
    dir: PathBuf,
}

impl Rig {
    /// The shipped configuration with the TCP orientation allowed up to 3000 N·m/rad.
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("lwrd-gains-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = std::fs::read_to_string(repo_path("config/hierarchy-lwr.toml")).unwrap();
        let text = text.replace(
            "stiffness = 200.0       # N·m/rad",
            "stiffness = 200.0\nmax_stiffness = 3000.0",
        );
        std::fs::write(dir.join("hierarchy.toml"), text).unwrap();
        let config = file_config(|c| {
            c.socket.path = Some(dir.join("lwrd.sock"));
            c.record.enabled = false;
            c.daemon.controller.hierarchy = dir.join("hierarchy.toml");
        });
        let daemon = Daemon::spawn(&config.daemon).unwrap();
        let krc = SimKrc::spawn(daemon.local_addr(), "");
        let service = Service::start(daemon, &config.socket, None, None).unwrap();
        Self { service: Some(service), krc: Some(krc), dir }
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        if let Some(s) = self.service.take() {
            let _ = s.stop();
        }
        if let Some(k) = self.krc.take() {
            k.stop();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn refused(c: &mut Client, params: serde_json::Value) -> (Option<String>, String) {
    match c.call("set_gains", Some(params)).unwrap_err() {
        ClientError::Rpc(e) => {
            assert_eq!(e.code, ErrorCode::InvalidGains, "{}", e.message);
            (e.field, e.message)
        }
        other => panic!("not an RPC error: {other}"),
    }
}

/// `set_gains` through the socket: 1e308 (issue 13) and every other out-of-range gain is
/// `invalid_gains` naming the field, the level's bound and the value, and changes nothing.
#[test]
fn set_gains_refuses_gains_out_of_their_bounds() {
    let rig = Rig::new("bounds");
    let mut c = Client::connect(&rig.dir.join("lwrd.sock")).unwrap();
    lwrd::ipc::ctl::wait_until(&mut c, "Monitoring", Duration::from_secs(60), false, |s| {
        s["state"] == "Monitoring"
    })
    .unwrap();
    c.call("engage", None).unwrap();
    lwrd::ipc::ctl::wait_until(&mut c, "Running", Duration::from_secs(60), false, |s| {
        s["state"] == "Running"
    })
    .unwrap();
    let (field, m) = refused(&mut c, json!({"levels": [{"level": 1, "stiffness": 1e308}]}));
    assert_eq!(field.as_deref(), Some("params.levels[1].stiffness"), "{m}");
    assert!(m.contains("1e308") && m.contains("(0, 5000]"), "{m}");
    let (field, m) =
        refused(&mut c, json!({"levels": [{"level": 2, "stiffness": [100.0, 100.0, 3001.0]}]}));
    assert_eq!(field.as_deref(), Some("params.levels[1].stiffness"), "{m}");
    assert!(m.contains("3001") && m.contains("(0, 3000]"), "{m}");
    let (field, m) = refused(&mut c, json!({"levels": [{"level": 1, "damping_ratio": 0.01}]}));
    assert_eq!(field.as_deref(), Some("params.levels[1].damping_ratio"), "{m}");
    assert!(m.contains("0.01") && m.contains("[0.1, 2]"), "{m}");
    // Within the bounds of the file but not stable at 1 ms with the margin.
    let fast =
        json!({"levels": [{"level": 1}, {"level": 2, "stiffness": 3000.0, "damping_ratio": 2.0}]});
    let (field, m) = refused(&mut c, fast);
    assert_eq!(field.as_deref(), Some("params.levels[2]"), "{m}");
    assert!(m.contains("level 2 (tcp orientation): gain margin") && m.contains("ω_n T"), "{m}");
    // Nothing changed; a good change is answered with its check. (1200 N/m on level 1, the
    // value here before the flexible check, passes the rigid check but not the flexible one:
    // a slowly growing mode at a pose of the workspace, tests/it/control_flexible.rs.)
    let status = c.call("status", None).unwrap();
    assert_eq!(status["state"], "Running", "{status}");
    let g =
        c.call("set_gains", Some(json!({"levels": [{"level": 1, "stiffness": 2000.0}]}))).unwrap();
    assert_eq!(g["gains"][1]["stiffness"], json!([200.0, 200.0, 200.0]), "{g}");
    assert!(g["gain_check"]["levels"][0]["margin"].as_f64().unwrap() >= 2.0, "{g}");
}

//! Helpers shared by the integration tests.
#![allow(dead_code, unreachable_pub)]

pub mod alloc;
pub mod cli;
pub mod frames;
pub mod hand;
pub mod rig;
pub mod run;
pub mod udp;

use lwrd::model::Model;
use nalgebra::{SVector, Vector3};
use std::path::PathBuf;

/// The Dietrich & Ott start pose of the LWR [rad].
pub const Q0: [f64; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];

pub fn repo_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// The shipped `config/lwrd.toml`.
pub fn shipped() -> lwrd::app::config::Config {
    lwrd::app::config::Config::load(&repo_path("config/lwrd.toml"), &[]).unwrap()
}

/// The recording info of the shipped `config/lwrd.toml`.
pub fn shipped_info() -> lwrd::record::RecordingInfo {
    let config = shipped();
    lwrd::record::RecordingInfo::from_daemon_config(&config.daemon, &config.file).unwrap()
}

/// The Gaz-2016 (repaired) LWR as in the URDF: no armature.
pub fn lwr() -> Model<7> {
    Model::from_urdf_file(&repo_path("models/kuka_lwr4plus.urdf")).expect("LWR URDF loads")
}

/// The ISIR CAD parameter set on the ISIR chain.
pub fn lwr_isir() -> Model<7> {
    Model::from_urdf_file(&repo_path("models/kuka_lwr4plus_isir.urdf")).expect("ISIR URDF loads")
}

/// The paper's planar robot, gravity along −y.
pub fn planar6() -> Model<6> {
    let mut m: Model<6> =
        Model::from_urdf_file(&repo_path("models/planar6.urdf")).expect("planar6 URDF loads");
    m.set_gravity(Vector3::new(0.0, -9.81, 0.0));
    m
}

/// ‖a − b‖ ≤ rel · max(‖a‖, ‖b‖) + abs.
pub fn close<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
    rel: f64,
    abs: f64,
) -> bool {
    (a - b).norm() <= rel * a.norm().max(b.norm()) + abs
}

/// A controller on the shipped hierarchy file `hierarchy` (relative to the repository) and
/// the model it names.
pub fn controller<const N: usize>(
    hierarchy: &str,
    law: lwrd::control::Law,
) -> lwrd::control::Controller<N> {
    use lwrd::control::{Controller, Hierarchy, HierarchyConfig};
    let config = HierarchyConfig::load(&repo_path(hierarchy)).unwrap();
    let model: Model<N> =
        lwrd::model::ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let h = Hierarchy::new(&config, &model).unwrap();
    Controller::new(model, h, law)
}

/// A state inside the limits from unit-interval samples: `q` within 95 % of the position
/// range, `dq` within the velocity limits.
pub fn state<const N: usize>(
    model: &Model<N>,
    uq: &[f64; N],
    udq: &[f64; N],
) -> (SVector<f64, N>, SVector<f64, N>) {
    let q = SVector::from_fn(|k, _| {
        let l = &model.joints()[k].limits;
        let (lo, hi) = (l.lower.max(-10.0), l.upper.min(10.0));
        let mid = 0.5 * (lo + hi);
        mid + 0.95 * 0.5 * (hi - lo) * uq[k]
    });
    let dq = SVector::from_fn(|k, _| model.joints()[k].limits.velocity.min(3.0) * udq[k]);
    (q, dq)
}

/// The shipped LWR hierarchy (Table III), its model, and the desired values that hold the
/// start pose `Q0`.
pub fn lwr_hierarchy() -> (lwrd::control::Hierarchy<7>, Model<7>, lwrd::control::Desired<7>) {
    use lwrd::control::{Controller, Hierarchy, HierarchyConfig, Law};
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
    let model: Model<7> =
        lwrd::model::ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    let hold =
        Controller::new(model.clone(), hierarchy.clone(), Law::default()).hold(&SVector::from(Q0));
    (hierarchy, model, hold)
}

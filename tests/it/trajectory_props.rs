//! Property tests: random valid waypoint sets on the LWR's three levels give a plan that
//! passes through every waypoint (position and given rates) and never returns a non-finite
//! value; random and mutated JSON never panics the parser or the builder.

use crate::common::repo_path;
use lwrd::control::{Hierarchy, HierarchyConfig};
use lwrd::model::{Model, ModelConfig};
use lwrd::trajectory::{CartesianLimits, LevelUpload, Plan, TrajectoryLimits, Upload, Waypoint};
use nalgebra::{Quaternion, UnitQuaternion};
use proptest::prelude::*;
use std::sync::OnceLock;

fn lwr() -> &'static (Hierarchy<7>, Model<7>) {
    static LWR: OnceLock<(Hierarchy<7>, Model<7>)> = OnceLock::new();
    LWR.get_or_init(|| {
        let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
        let model: Model<7> =
            ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
        (Hierarchy::new(&config, &model).unwrap(), model)
    })
}

/// Bounds that random motions do not hit: only the structure is under test here.
fn loose() -> TrajectoryLimits {
    let wide = CartesianLimits { velocity: 1e9, acceleration: 1e12, start_tolerance: 1.0 };
    let mut limits =
        TrajectoryLimits { translation: wide, orientation: wide, ..Default::default() };
    limits.joints.velocity_fraction = 1.0;
    limits.joints.acceleration = 1e12;
    limits
}

/// Strictly increasing times from 0 or later.
fn times(max: usize) -> impl Strategy<Value = Vec<f64>> {
    (0.0..1.0f64, prop::collection::vec(0.05..2.0f64, 0..max)).prop_map(|(t0, gaps)| {
        let mut t = vec![t0];
        for g in gaps {
            t.push(t[t.len() - 1] + g);
        }
        t
    })
}

/// Waypoints of `dim` coordinates in `range`, with a given velocity at some interior ones.
fn vector_level(dim: usize, range: f64) -> impl Strategy<Value = Vec<Waypoint>> {
    times(6).prop_flat_map(move |t| {
        let n = t.len();
        (
            Just(t),
            prop::collection::vec(prop::collection::vec(-range..range, dim), n),
            prop::collection::vec(prop::option::of(prop::collection::vec(-0.1..0.1f64, dim)), n),
        )
            .prop_map(move |(t, x, dx)| {
                (0..n)
                    .map(|j| Waypoint {
                        t: t[j],
                        x: x[j].clone(),
                        dx: if j == 0 || j + 1 == n { None } else { dx[j].clone() },
                        ddx: None,
                    })
                    .collect()
            })
    })
}

/// Random unit quaternions (normalised random 4-vectors, away from zero).
fn orientation_level() -> impl Strategy<Value = Vec<Waypoint>> {
    times(5).prop_flat_map(|t| {
        let n = t.len();
        (Just(t), prop::collection::vec(prop::collection::vec(-1.0..1.0f64, 4), n)).prop_map(
            |(t, q)| {
                t.iter()
                    .zip(q)
                    .map(|(&t, q)| {
                        let q = Quaternion::new(q[0] + 2.0, q[1], q[2], q[3]).normalize();
                        Waypoint { t, x: vec![q.w, q.i, q.j, q.k], dx: None, ddx: None }
                    })
                    .collect()
            },
        )
    })
}

/// Joint 1 as a random walk at most 0.5 rad/s between waypoints (its URDF speed limit of
/// 1.92 rad/s is kept: the quintic peaks at 1.875 times the mean slope), within ±1.9 rad.
fn joint_level() -> impl Strategy<Value = Vec<Waypoint>> {
    times(6).prop_flat_map(|t| {
        let n = t.len();
        (Just(t), -1.0..1.0f64, prop::collection::vec(-1.0..1.0f64, n)).prop_map(
            move |(t, x0, u)| {
                let mut x = x0;
                (0..n)
                    .map(|j| {
                        if j > 0 {
                            x += u[j] * 0.5 * (t[j] - t[j - 1]).min(0.3);
                        }
                        Waypoint { t: t[j], x: vec![x], dx: None, ddx: None }
                    })
                    .collect()
            },
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn plans_pass_through_their_waypoints_and_stay_finite(
        translation in vector_level(3, 0.8),
        orientation in orientation_level(),
        joint in joint_level(),
        probes in prop::collection::vec(-1.0..15.0f64, 50),
    ) {
        let (hierarchy, model) = lwr();
        let levels = [translation, orientation, joint];
        let upload = Upload::Levels(levels.iter().cloned().map(LevelUpload::Waypoints).collect());
        let (plan, _) = Plan::build(&upload, hierarchy, model, &loose()).unwrap();
        for (level, rows) in [(0, 0..3), (1, 3..6), (2, 6..7)] {
            for w in &levels[level] {
                let d = plan.at(w.t);
                if level == 1 {
                    let q = UnitQuaternion::from_quaternion(Quaternion::new(w.x[0], w.x[1], w.x[2], w.x[3]));
                    prop_assert!(q.angle_to(&d.orientation[1]) < 1e-9);
                } else {
                    for (k, r) in rows.clone().enumerate() {
                        prop_assert!((d.x[r] - w.x[k]).abs() < 1e-12);
                    }
                }
                if let Some(v) = &w.dx {
                    for (k, r) in rows.clone().enumerate() {
                        prop_assert!((d.dx[r] - v[k]).abs() < 1e-12);
                    }
                }
            }
        }
        for t in probes {
            let d = plan.at(t);
            prop_assert!(d.x.iter().chain(&d.dx).chain(&d.ddx).all(|v| v.is_finite()));
            prop_assert!(d.orientation.iter().all(|q| q.coords.iter().all(|v| v.is_finite())));
            prop_assert!((d.orientation[1].quaternion().norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn random_text_never_panics(text in ".{0,300}") {
        let (hierarchy, model) = lwr();
        let limits = TrajectoryLimits::default();
        if let Ok(upload) = Upload::from_json(&text, &limits) {
            let _ = Plan::build(&upload, hierarchy, model, &limits);
        }
        if let Ok(upload) = Upload::from_csv(&text, 7, &limits) {
            let _ = Plan::build(&upload, hierarchy, model, &limits);
        }
    }

    /// Valid documents with bytes replaced, cut short or numbers swapped for extremes.
    #[test]
    fn mutated_uploads_never_panic(
        cut in 0usize..400,
        edits in prop::collection::vec((0usize..400, any::<u8>()), 0..4),
        number in prop::sample::select(vec!["1e300", "-1e300", "0", "-0.0", "1e-320", "5e-324", "3600", "1e20"]),
        joint_form in any::<bool>(),
    ) {
        let (hierarchy, model) = lwr();
        let limits = TrajectoryLimits::default();
        let text = if joint_form {
            format!(r#"{{"version": 1, "points": [{{"t": 0, "q": [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4]}}, {{"t": {number}, "q": [-0.6, -0.554, 0.22, 1.45, -0.24, -1.1, {number}], "qd": [0, 0, 0, 0, 0, 0, 0]}}]}}"#)
        } else {
            format!(r#"{{"version": 1, "levels": [{{"waypoints": [{{"t": 0, "x": [0.48, -0.3, 0.41]}}, {{"t": {number}, "x": [0.5, {number}, 0.41], "dx": [0, 0, 0]}}]}}, {{"waypoints": [{{"t": 1, "x": [{number}, 0, 0, 1]}}]}}, {{"hold": true}}]}}"#)
        };
        let mut bytes = text.into_bytes();
        for (at, byte) in edits {
            if at < bytes.len() {
                bytes[at] = byte;
            }
        }
        bytes.truncate(cut.max(1));
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(upload) = Upload::from_json(&text, &limits) {
            let _ = Plan::build(&upload, hierarchy, model, &limits);
        }
    }
}

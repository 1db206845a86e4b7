//! The interpolation of per-level plans on the LWR's three-level hierarchy (translation,
//! orientation, joint 1): C² at the knots, resting boundaries, velocities and accelerations
//! that are the derivatives of the positions (central differences, orientation included), the
//! velocity rule, SLERP against nalgebra's own, unit quaternions, given angular velocities,
//! and the approach.

use crate::common::repo_path;
use lwrd::control::{Desired, Hierarchy, HierarchyConfig};
use lwrd::model::{Model, ModelConfig};
use lwrd::trajectory::{LevelUpload, Plan, TrajectoryLimits, Upload, Waypoint};
use nalgebra::{UnitQuaternion, Vector3};

fn lwr() -> (Hierarchy<7>, Model<7>, Desired<7>) {
    crate::common::lwr_hierarchy()
}

fn wp(t: f64, x: &[f64]) -> Waypoint {
    Waypoint { t, x: x.to_vec(), dx: None, ddx: None }
}

fn quaternion(q: &UnitQuaternion<f64>) -> Vec<f64> {
    vec![q.w, q.i, q.j, q.k]
}

/// The rotations of the orientation level's waypoints: q0's, then turned about z and x.
fn rotations(hold: &Desired<7>) -> [UnitQuaternion<f64>; 3] {
    let q = hold.orientation[1];
    [
        q,
        UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.4)) * q,
        UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.1, 0.2)) * q,
    ]
}

/// A motion of all three levels with uneven spacing, a reversal, given velocities and
/// accelerations at interior waypoints (also angular ones).
fn upload(hold: &Desired<7>) -> Upload {
    let p = [hold.x[0], hold.x[1], hold.x[2]];
    let r = rotations(hold);
    let mut translation = vec![
        wp(0.0, &p),
        wp(1.5, &[p[0] + 0.04, p[1] + 0.02, p[2] + 0.02]),
        wp(3.0, &[p[0] + 0.07, p[1] + 0.05, p[2] - 0.01]),
        wp(4.0, &[p[0] + 0.02, p[1] + 0.03, p[2] + 0.01]),
        wp(6.0, &p),
    ];
    translation[2].dx = Some(vec![0.02, 0.0, -0.01]);
    translation[2].ddx = Some(vec![0.0, 0.05, 0.0]);
    let mut orientation =
        vec![wp(0.5, &quaternion(&r[0])), wp(2.5, &quaternion(&r[1])), wp(5.0, &quaternion(&r[2]))];
    orientation[1].dx = Some(vec![0.05, -0.02, 0.1]);
    orientation[1].ddx = Some(vec![0.01, 0.02, -0.03]);
    let joint = vec![wp(0.0, &[-0.7]), wp(2.0, &[-0.5]), wp(4.0, &[-0.9]), wp(6.0, &[-0.7])];
    Upload::Levels(vec![
        LevelUpload::Waypoints(translation),
        LevelUpload::Waypoints(orientation),
        LevelUpload::Waypoints(joint),
    ])
}

fn plan() -> (Plan<7>, Upload, Desired<7>) {
    let (hierarchy, model, hold) = lwr();
    let upload = upload(&hold);
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &TrajectoryLimits::default()).unwrap();
    (plan, upload, hold)
}

fn waypoints(upload: &Upload, level: usize) -> &[Waypoint] {
    match upload {
        Upload::Levels(levels) => match &levels[level] {
            LevelUpload::Waypoints(w) => w,
            LevelUpload::Hold => panic!("no hold levels here"),
        },
        Upload::Joints(_) => panic!("per-level upload expected"),
    }
}

/// Level `i`'s rows.
const ROWS: [std::ops::Range<usize>; 3] = [0..3, 3..6, 6..7];

/// Rotation vector of `b a⁻¹` [rad].
fn rotation(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> Vector3<f64> {
    (b * a.inverse()).scaled_axis()
}

#[test]
fn plan_is_c2_at_every_knot() {
    let (plan, upload, _) = plan();
    let e = 1e-7;
    for level in 0..3 {
        for w in waypoints(&upload, level) {
            let (a, b) = (plan.at(w.t - e), plan.at(w.t + e));
            for r in ROWS[level].clone() {
                if level != 1 {
                    assert!((a.x[r] - b.x[r]).abs() < 1e-6, "x row {r} at {}", w.t);
                }
                assert!((a.dx[r] - b.dx[r]).abs() < 1e-5, "dx row {r} at {}", w.t);
                assert!((a.ddx[r] - b.ddx[r]).abs() < 1e-4, "ddx row {r} at {}", w.t);
            }
            if level == 1 {
                let gap = rotation(&a.orientation[1], &b.orientation[1]).norm();
                assert!(gap < 1e-6, "orientation at {}: {gap}", w.t);
            }
        }
    }
}

/// Every waypoint is met with its position and its given velocity and acceleration.
#[test]
fn plan_passes_through_every_waypoint() {
    let (plan, upload, _) = plan();
    for level in 0..3 {
        for w in waypoints(&upload, level) {
            let d = plan.at(w.t);
            let rows = ROWS[level].clone();
            if level == 1 {
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    w.x[0], w.x[1], w.x[2], w.x[3],
                ));
                assert!(q.angle_to(&d.orientation[1]) < 1e-12, "rotation at {}", w.t);
            } else {
                for (k, r) in rows.clone().enumerate() {
                    assert!((d.x[r] - w.x[k]).abs() < 1e-12, "x at {}", w.t);
                }
            }
            for (given, got) in [(&w.dx, &d.dx), (&w.ddx, &d.ddx)] {
                if let Some(v) = given {
                    for (k, r) in rows.clone().enumerate() {
                        assert!((got[r] - v[k]).abs() < 1e-12, "rate row {r} at {}", w.t);
                    }
                }
            }
        }
    }
}

/// Before the first waypoint, at it, at the last and after it: the boundary value at rest.
#[test]
fn boundaries_are_at_rest() {
    let (plan, upload, hold) = plan();
    assert_eq!(plan.duration(), 6.0);
    for t in [-1.0, 0.0, 6.0, 7.5, f64::NAN] {
        let d = plan.at(t);
        for level in [0, 2] {
            let w = waypoints(&upload, level);
            let w = if t.is_nan() || t < 3.0 { &w[0] } else { &w[w.len() - 1] };
            for (k, r) in ROWS[level].clone().enumerate() {
                assert_eq!(d.x[r], w.x[k], "x row {r} at {t}");
            }
        }
        for r in 0..7 {
            assert_eq!((d.dx[r], d.ddx[r]), (0.0, 0.0), "row {r} at rest at {t}");
        }
    }
    // The orientation level starts at 0.5 s: held at its first waypoint before.
    assert!(plan.at(0.2).orientation[1].angle_to(&hold.orientation[1]) < 1e-12);
    assert_eq!(plan.start(), plan.at(0.0));
    assert_eq!(plan.end(), plan.at(6.0));
}

/// `ẋ`, `ẍ` against central differences of `x` and `ẋ`; `ω` against the quaternion
/// difference `log(Q(t + h) Q(t − h)⁻¹) / 2h`, `ω̇` against differences of `ω`.
#[test]
fn rates_are_derivatives_of_positions() {
    let (plan, _, _) = plan();
    let h = 1e-5;
    let mut t = 0.013;
    let mut worst = [0.0f64; 4];
    while t < 6.0 {
        let (m, d, p) = (plan.at(t - h), plan.at(t), plan.at(t + h));
        for r in [0, 1, 2, 6] {
            worst[0] = worst[0].max((d.dx[r] - (p.x[r] - m.x[r]) / (2.0 * h)).abs());
            worst[1] = worst[1].max((d.ddx[r] - (p.dx[r] - m.dx[r]) / (2.0 * h)).abs());
        }
        let w = rotation(&m.orientation[1], &p.orientation[1]) / (2.0 * h);
        worst[2] = worst[2].max((d.dx.fixed_rows::<3>(3) - w).norm());
        let dw = (p.dx.fixed_rows::<3>(3) - m.dx.fixed_rows::<3>(3)) / (2.0 * h);
        worst[3] = worst[3].max((d.ddx.fixed_rows::<3>(3) - dw).norm());
        t += 0.0371;
    }
    println!(
        "derivative check: ẋ {:e}, ẍ {:e}, ω {:e}, ω̇ {:e}",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(worst.iter().all(|&e| e < 1e-6), "{worst:?}");
}

/// Orientation waypoints at rest: the plan is nalgebra's SLERP at the quintic time scaling
/// `s = 10τ³ − 15τ⁴ + 6τ⁵`, with `ω = ṡ φ`; the quaternions stay unit.
#[test]
fn orientation_at_rest_is_slerp_with_quintic_time_scaling() {
    let (hierarchy, model, hold) = lwr();
    let r = rotations(&hold);
    let p = [hold.x[0], hold.x[1], hold.x[2]];
    let upload = Upload::Levels(vec![
        LevelUpload::Waypoints(vec![wp(0.0, &p)]),
        LevelUpload::Waypoints(vec![
            wp(1.0, &quaternion(&r[0])),
            wp(3.0, &quaternion(&r[2])),
            wp(4.0, &quaternion(&r[1])),
        ]),
        LevelUpload::Waypoints(vec![wp(0.0, &[-0.7])]),
    ]);
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &TrajectoryLimits::default()).unwrap();
    for (t0, h, a, b) in [(1.0, 2.0, r[0], r[2]), (3.0, 1.0, r[2], r[1])] {
        let phi = rotation(&a, &b);
        for k in 0..=100 {
            let tau = k as f64 / 100.0;
            let d = plan.at(t0 + tau * h);
            let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / h;
            let q = d.orientation[1];
            assert!(q.angle_to(&a.slerp(&b, s)) < 1e-12, "SLERP at τ = {tau}");
            assert!((q.quaternion().norm() - 1.0).abs() < 1e-14, "unit at τ = {tau}");
            assert!((d.dx.fixed_rows::<3>(3) - phi * ds).norm() < 1e-12, "ω at τ = {tau}");
        }
    }
}

/// The velocity rule: the parabola's slope at an interior waypoint, zero at a reversal.
#[test]
fn interior_velocities_follow_the_rule() {
    let (plan, upload, _) = plan();
    let w = waypoints(&upload, 2);
    // Joint 1: −0.7 → −0.5 → −0.9 → −0.7: reversals at 2 s and 4 s.
    assert_eq!(plan.at(w[1].t).dx[6], 0.0);
    assert_eq!(plan.at(w[2].t).dx[6], 0.0);
    // Translation x at 1.5 s: +0.04 over 1.5 s, then +0.03 over 1.5 s: same direction.
    let w = waypoints(&upload, 0);
    let (d0, d1) = ((w[1].x[0] - w[0].x[0]) / 1.5, (w[2].x[0] - w[1].x[0]) / 1.5);
    assert!((plan.at(1.5).dx[0] - 0.5 * (d0 + d1)).abs() < 1e-12);
    // Uneven spacing at 4 s (1 s before, 2 s after) on z: +0.02 then −0.01: a reversal.
    assert_eq!(plan.at(4.0).dx[2], 0.0);
    // y at 4 s: −0.02 over 1 s, then −0.03 over 2 s: (h₁ d₀ + h₀ d₁)/(h₀ + h₁).
    let (d0, d1) = ((w[3].x[1] - w[2].x[1]) / 1.0, (w[4].x[1] - w[3].x[1]) / 2.0);
    assert!((plan.at(4.0).dx[1] - (2.0 * d0 + 1.0 * d1) / 3.0).abs() < 1e-12);
}

/// The approach: from a moving state to the plan's start in `s` seconds (C² where it joins),
/// then the plan `s` seconds later; hold levels take the current values.
#[test]
fn approach_joins_the_plan() {
    let (plan, _, hold) = plan();
    let mut from = hold;
    from.x[0] -= 0.03;
    from.dx[1] = 0.02;
    from.ddx[2] = -0.1;
    from.x[6] += 0.05;
    from.orientation[1] =
        UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.0, -0.05)) * hold.orientation[1];
    from.dx[3] = 0.01;
    let s = 1.5;
    let (approach, summary) = plan.with_approach(&from, s).unwrap();
    assert_eq!(approach.duration(), plan.duration() + s);
    assert_eq!(summary.duration, approach.duration());
    let a = approach.at(0.0);
    for r in [0, 1, 2, 6] {
        assert!((a.x[r] - from.x[r]).abs() < 1e-12);
    }
    assert!((a.dx - from.dx).norm() < 1e-12 && (a.ddx - from.ddx).norm() < 1e-12);
    assert!(a.orientation[1].angle_to(&from.orientation[1]) < 1e-12);
    for t in [0.0, 0.3, 0.5, 1.0, 2.7, 4.2, 5.99, 6.5] {
        let (p, q) = (plan.at(t), approach.at(t + s));
        assert!((p.x - q.x).norm() < 1e-12, "x at {t}");
        assert!((p.dx - q.dx).norm() < 1e-12 && (p.ddx - q.ddx).norm() < 1e-12, "rates at {t}");
        assert!(p.orientation[1].angle_to(&q.orientation[1]) < 1e-12, "rotation at {t}");
    }
    let e = 1e-7;
    let (m, p) = (approach.at(s - e), approach.at(s + e));
    assert!((m.x - p.x).norm() < 1e-6 && (m.dx - p.dx).norm() < 1e-5);
    assert!((m.ddx - p.ddx).norm() < 1e-4);
}

fn planar() -> (Hierarchy<6>, Model<6>) {
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-planar6-sim1.toml")).unwrap();
    let model: Model<6> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    (Hierarchy::new(&config, &model).unwrap(), model)
}

/// Planar angles are not wrapped: the deviation and the approach take the short way round,
/// and the joint-space form's angle is unwrapped across ±π.
#[test]
fn planar_angles_take_the_short_way() {
    let (hierarchy, model) = planar();
    let mut limits = TrajectoryLimits::default();
    limits.translation.velocity = 100.0;
    limits.translation.acceleration = 1000.0;
    let angle = LevelUpload::Waypoints(vec![wp(0.0, &[3.0]), wp(2.0, &[3.3])]);
    let hold = || LevelUpload::Hold;
    let upload = Upload::Levels(vec![hold(), angle, hold(), hold(), hold()]);
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &limits).unwrap();
    let o = hierarchy.levels()[1].offset;
    let mut from = Desired::<6>::default();
    from.x[o] = -3.0; // 3.283 rad
    let short = 2.0 * std::f64::consts::PI - 6.0;
    assert!((plan.start_deviation(&from)[1] - short).abs() < 1e-12);
    let (approach, summary) = plan.with_approach(&from, 1.0).unwrap();
    assert!((approach.at(0.0).x[o] - (3.0 + short)).abs() < 1e-12);
    assert!((approach.at(1.0).x[o] - 3.0).abs() < 1e-12);
    assert!(summary.levels[1].peak_velocity < 1.875 * short + 1e-9);

    // Joint space: the TCP angle q2 + … + q6 goes from 3.0 to 3.4 rad.
    let q0 = [0.0, 0.6, 0.6, 0.6, 0.6, 0.6];
    let mut q1 = q0;
    q1[1] = 1.0;
    let upload = Upload::Joints(lwrd::trajectory::JointUpload {
        joint_names: None,
        points: vec![
            lwrd::trajectory::JointPoint { t: 0.0, q: q0.to_vec(), qd: None, qdd: None },
            lwrd::trajectory::JointPoint { t: 2.0, q: q1.to_vec(), qd: None, qdd: None },
        ],
        lines: None,
    });
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &limits).unwrap();
    let mut previous = plan.at(0.0).x[o];
    assert!((previous - 3.0).abs() < 1e-9);
    for k in 1..=200 {
        let x = plan.at(k as f64 * 0.01).x[o];
        assert!(x >= previous - 1e-12 && x - previous < 0.01, "a jump at {k}: {previous} → {x}");
        previous = x;
    }
    assert!((previous - 3.4).abs() < 1e-9);
}

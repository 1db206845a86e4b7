//! The joint-space form on the LWR's three-level hierarchy: the per-level quintics sampled
//! from the joint quintic every 10 ms against forward kinematics of the joint quintic itself
//! (positions from `Controller::hold`, rates from the model's `J`, `J̇`) at random times; the
//! example files in JSON and CSV give the same plan; `joint_names` reorders the columns.

use crate::common::{Q0, repo_path};
use lwrd::control::{Controller, Desired, Hierarchy, HierarchyConfig, Law};
use lwrd::model::{Model, ModelConfig};
use lwrd::trajectory::{Form, JointUpload, LevelUpload, Plan, TrajectoryLimits, Upload, Waypoint};
use nalgebra::SVector;
use rand::{RngExt, SeedableRng};

fn lwr() -> (Hierarchy<7>, Model<7>) {
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
    let model: Model<7> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    (Hierarchy::new(&config, &model).unwrap(), model)
}

fn joints_json() -> Upload {
    let text = std::fs::read_to_string(repo_path("config/trajectory-joints.json")).unwrap();
    Upload::from_json(&text, &TrajectoryLimits::default()).unwrap()
}

/// The joint quintic itself: the same points as one per-level plan of a hierarchy of all
/// seven joints.
fn joint_quintic(upload: &Upload, model: &Model<7>) -> Plan<7> {
    let config = HierarchyConfig::from_toml_str(
        "[[level]]\ntask = \"joints\"\njoints = [1, 2, 3, 4, 5, 6, 7]\nstiffness = 1.0\ndamping = 1.0\n",
    )
    .unwrap();
    let hierarchy = Hierarchy::new(&config, model).unwrap();
    let Upload::Joints(JointUpload { points, .. }) = upload else { panic!("joint form") };
    let waypoints = points
        .iter()
        .map(|p| Waypoint { t: p.t, x: p.q.clone(), dx: p.qd.clone(), ddx: p.qdd.clone() })
        .collect();
    let upload = Upload::Levels(vec![LevelUpload::Waypoints(waypoints)]);
    Plan::build(&upload, &hierarchy, model, &TrajectoryLimits::default()).unwrap().0
}

/// The levels' values by forward kinematics at the joint state.
fn fk(controller: &mut Controller<7>, model: &Model<7>, joints: &Desired<7>) -> Desired<7> {
    let (q, dq, ddq) = (joints.x, joints.dx, joints.ddx);
    let mut d = controller.hold(&q);
    let tcp = model.frame_id("tcp").unwrap();
    let (j, j_dot) = model.frame_jacobian_and_derivative(&q, &dq, tcp);
    let (v, a) = (j * dq, j * ddq + j_dot * dq);
    for r in 0..6 {
        d.dx[r] = v[r];
        d.ddx[r] = a[r];
    }
    d.dx[6] = dq[0];
    d.ddx[6] = ddq[0];
    d
}

#[test]
fn joint_form_matches_forward_kinematics_of_the_joint_quintic() {
    let (hierarchy, model) = lwr();
    let upload = joints_json();
    let (plan, summary) =
        Plan::build(&upload, &hierarchy, &model, &TrajectoryLimits::default()).unwrap();
    assert_eq!(plan.form(), Form::Joints);
    assert_eq!(summary.segments, 900 * 3);
    let joints = joint_quintic(&upload, &model);
    let mut controller = Controller::new(model.clone(), hierarchy.clone(), Law::default());
    let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(8);
    // [translation, orientation, joint] × [position, velocity, acceleration]
    let mut worst = [[0.0f64; 3]; 3];
    for _ in 0..5000 {
        let t = rng.random_range(0.0..plan.duration());
        let (p, f) = (plan.at(t), fk(&mut controller, &model, &joints.at(t)));
        for (level, rows) in [(0, 0..3), (1, 3..6), (2, 6..7)] {
            let e = &mut worst[level];
            if level == 1 {
                e[0] = e[0].max(p.orientation[1].angle_to(&f.orientation[1]));
            } else {
                e[0] = e[0].max(
                    (p.x.rows(rows.start, rows.len()) - f.x.rows(rows.start, rows.len())).amax(),
                );
            }
            e[1] = e[1].max(
                (p.dx.rows(rows.start, rows.len()) - f.dx.rows(rows.start, rows.len())).amax(),
            );
            e[2] = e[2].max(
                (p.ddx.rows(rows.start, rows.len()) - f.ddx.rows(rows.start, rows.len())).amax(),
            );
        }
    }
    println!("joint form vs FK of the joint quintic (max over 5000 random times):");
    for (name, e) in ["translation [m]", "orientation [rad]", "joint 1 [rad]"].iter().zip(worst) {
        println!("  {name}: position {:e}, velocity {:e}, acceleration {:e}", e[0], e[1], e[2]);
    }
    println!("{}", serde_json::to_string(&summary).unwrap());
    for e in &worst {
        assert!(e[0] < 1e-12 && e[1] < 1e-10 && e[2] < 1e-8, "{worst:?}");
    }
    // The start is the start pose's hold values.
    let hold = controller.hold(&SVector::from(Q0));
    assert!(plan.start_deviation(&hold).iter().all(|&d| d < 1e-12));
    assert!(plan.begin(&hold).is_ok());
}

#[test]
fn json_and_csv_examples_give_the_same_plan() {
    let (hierarchy, model) = lwr();
    let limits = TrajectoryLimits::default();
    let csv = std::fs::read_to_string(repo_path("config/trajectory-joints.csv")).unwrap();
    let csv = Upload::from_csv(&csv, 7, &limits).unwrap();
    let Upload::Joints(JointUpload { points, .. }) = joints_json() else { panic!() };
    let Upload::Joints(JointUpload { points: csv_points, joint_names, .. }) = &csv else {
        panic!()
    };
    assert_eq!(&points, csv_points);
    assert_eq!(joint_names, &None);
    // Without the header and the comments, too (the same points, on other lines).
    let bare: String = std::fs::read_to_string(repo_path("config/trajectory-joints.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('t'))
        .map(|l| format!(" {} \n", l.replace(',', " , ")))
        .collect();
    let Upload::Joints(bare) = Upload::from_csv(&bare, 7, &limits).unwrap() else { panic!() };
    assert_eq!(&bare.points, csv_points);
    assert_eq!(bare.lines, Some((1..=csv_points.len()).collect()));
    let (a, _) = Plan::build(&joints_json(), &hierarchy, &model, &limits).unwrap();
    let (b, _) = Plan::build(&csv, &hierarchy, &model, &limits).unwrap();
    for k in 0..=900 {
        let t = k as f64 * 0.01 + 0.003;
        assert_eq!(a.at(t), b.at(t));
    }
}

/// `joint_names` in another order, with the columns permuted alike: the same plan.
#[test]
fn joint_names_reorder_the_columns() {
    let (hierarchy, model) = lwr();
    let limits = TrajectoryLimits::default();
    let Upload::Joints(JointUpload { points, joint_names, .. }) = joints_json() else { panic!() };
    let names = joint_names.unwrap();
    let order = [6, 0, 5, 1, 4, 2, 3];
    let permuted = Upload::Joints(JointUpload {
        joint_names: Some(order.iter().map(|&k| names[k].clone()).collect()),
        points: points
            .iter()
            .map(|p| {
                let mut p = p.clone();
                p.q = order.iter().map(|&k| p.q[k]).collect();
                p
            })
            .collect(),
        lines: None,
    });
    let (a, _) = Plan::build(&joints_json(), &hierarchy, &model, &limits).unwrap();
    let (b, _) = Plan::build(&permuted, &hierarchy, &model, &limits).unwrap();
    for k in 0..=90 {
        let t = k as f64 * 0.1 + 0.03;
        assert_eq!(a.at(t), b.at(t));
    }
}

/// Given joint velocities and accelerations at a point are met by every level's FK rates.
#[test]
fn given_joint_rates_map_through_the_jacobian() {
    let (hierarchy, model) = lwr();
    let mut upload = joints_json();
    let Upload::Joints(JointUpload { points, .. }) = &mut upload else { panic!() };
    points[1].qd = Some(vec![0.0, 0.05, -0.05, 0.02, 0.0, 0.05, 0.0]);
    points[1].qdd = Some(vec![0.01, 0.0, 0.0, -0.02, 0.0, 0.0, 0.03]);
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &TrajectoryLimits::default()).unwrap();
    let joints = joint_quintic(&upload, &model);
    let mut controller = Controller::new(model.clone(), hierarchy, Law::default());
    let (p, f) = (plan.at(3.0), fk(&mut controller, &model, &joints.at(3.0)));
    assert_eq!(joints.at(3.0).dx[1], 0.05);
    assert!((p.dx - f.dx).amax() < 1e-12 && (p.ddx - f.ddx).amax() < 1e-12);
}

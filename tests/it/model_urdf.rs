//! Loading URDFs: what is accepted (fixed joints merged, fixed branches, frames kept) and
//! every refusal, each with its message.

use lwrd::model::{Armature, Model, ModelConfig, ModelError, PayloadConfig};
use nalgebra::{SVector, Vector3};

const INERTIAL: &str = r#"<inertial><origin xyz="0 0 0.1"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn link(name: &str) -> String {
    format!(r#"<link name="{name}">{INERTIAL}</link>"#)
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
        <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" velocity="2" effort="10"/></joint>"#
    )
}

fn robot(parts: &[String]) -> String {
    format!(r#"<robot name="test">{}</robot>"#, parts.concat())
}

/// A two-joint arm: base - j1 - a - j2 - b.
fn arm(extra: &[String]) -> Vec<String> {
    let mut parts = vec![
        link("base"),
        link("a"),
        link("b"),
        joint("j1", "revolute", "base", "a"),
        joint("j2", "revolute", "a", "b"),
    ];
    parts.extend_from_slice(extra);
    parts
}

fn load<const N: usize>(parts: &[String]) -> Result<Model<N>, ModelError> {
    Model::<N>::from_urdf_str(&robot(parts))
}

fn message<const N: usize>(parts: &[String]) -> String {
    load::<N>(parts).expect_err("this URDF must be refused").to_string()
}

#[test]
fn fixed_joints_merge_into_their_parent_body_and_keep_their_frames() {
    // A tool on b by a fixed joint, and a fixed sensor branch on a.
    let extra = [
        link("tool"),
        joint("tool_joint", "fixed", "b", "tool"),
        link("sensor"),
        joint("sensor_joint", "fixed", "a", "sensor"),
    ];
    let model = load::<2>(&arm(&extra)).expect("fixed branches are fine");
    assert_eq!(model.joints()[0].name, "j1");
    assert_eq!(model.joints()[1].name, "j2");
    // Body b = link b + tool: 2 kg with the COM between their COMs.
    let b = &model.bodies()[1];
    assert!((b.mass - 2.0).abs() < 1e-12);
    assert!((b.com - Vector3::new(0.0, 0.0, 0.2)).norm() < 1e-12, "{}", b.com);
    let tool = model.frame_id("tool").unwrap();
    let pose = model.frame_pose(&SVector::<f64, 2>::zeros(), tool);
    assert!((pose.translation.vector - Vector3::new(0.0, 0.0, 0.6)).norm() < 1e-12);
    assert!(model.frame_id("sensor").is_ok() && model.frame_id("base").is_ok());
}

#[test]
fn a_fixed_joint_between_moving_joints_folds_into_the_next_origin() {
    // base - j1 - a - fixed - spacer - j2 - b: j2's origin is 0.2 + 0.2 above a.
    let parts = vec![
        link("base"),
        link("a"),
        link("spacer"),
        link("b"),
        joint("j1", "revolute", "base", "a"),
        joint("fix", "fixed", "a", "spacer"),
        joint("j2", "prismatic", "spacer", "b"),
    ];
    let model = load::<2>(&parts).unwrap();
    assert!((model.joints()[1].origin.translation.vector.z - 0.4).abs() < 1e-12);
    assert_eq!(model.joints()[1].kind, lwrd::model::JointKind::Prismatic);
    // The spacer's mass rides on body a.
    assert!((model.bodies()[0].mass - 2.0).abs() < 1e-12);
}

#[test]
fn refuses_a_tree_of_moving_joints() {
    let extra = [link("c"), joint("j3", "revolute", "a", "c")];
    assert_eq!(
        message::<3>(&arm(&extra)),
        "link 'a' has moving joints on more than one branch ('j2' and 'j3'): only a serial chain \
         is supported (fixed-joint branches are fine)"
    );
}

#[test]
fn refuses_a_branch_that_hides_a_moving_joint_behind_a_fixed_one() {
    let extra =
        [link("c"), link("d"), joint("fix", "fixed", "a", "c"), joint("j3", "revolute", "c", "d")];
    let err = message::<3>(&arm(&extra));
    assert!(err.starts_with("link 'a' has moving joints on more than one branch"), "{err}");
}

#[test]
fn refuses_mimic_joints() {
    let mut parts = arm(&[]);
    parts[4] = parts[4].replace("</joint>", r#"<mimic joint="j1" multiplier="1"/></joint>"#);
    assert_eq!(message::<2>(&parts), "joint 'j2' mimics 'j1': mimic joints are not supported");
}

#[test]
fn refuses_floating_and_planar_joints() {
    for kind in ["floating", "planar"] {
        let parts = arm(&[link("c"), joint("free", kind, "b", "c")]);
        assert_eq!(
            message::<2>(&parts),
            format!(
                "joint 'free' is of type {kind}, which is not supported (revolute, continuous, \
                 prismatic, fixed are)"
            )
        );
    }
}

#[test]
fn refuses_a_moving_body_without_inertial() {
    let parts = vec![
        link("base"),
        link("a"),
        r#"<link name="b"/>"#.to_owned(),
        joint("j1", "revolute", "base", "a"),
        joint("j2", "revolute", "a", "b"),
    ];
    assert_eq!(
        message::<2>(&parts),
        "link 'b' moves with joint 'j2' but has no inertial (mass 0, inertia 0)"
    );
}

#[test]
fn refuses_unphysical_inertials() {
    let negative = arm(&[])
        .into_iter()
        .map(|p| {
            p.replace(
                r#"<link name="b"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>"#,
                r#"<link name="b"><inertial><origin xyz="0 0 0.1"/><mass value="-2"/>"#,
            )
        })
        .collect::<Vec<_>>();
    assert_eq!(
        message::<2>(&negative),
        "link 'b' has an invalid inertial: mass -2 kg must be finite and ≥ 0"
    );
    let indefinite = arm(&[])
        .into_iter()
        .map(|p| {
            if p.starts_with(r#"<link name="a">"#) {
                p.replace(r#"ixy="0""#, r#"ixy="0.5""#)
            } else {
                p
            }
        })
        .collect::<Vec<_>>();
    let err = message::<2>(&indefinite);
    assert!(
        err.starts_with(
            "link 'a' has an invalid inertial: inertia tensor is not positive semi-definite"
        ) && err.contains("-4.900e-1"),
        "{err}"
    );
}

#[test]
fn refuses_a_wrong_number_of_joints() {
    assert_eq!(message::<7>(&arm(&[])), "URDF has 2 moving joints, this model needs 7");
}

#[test]
fn refuses_unknown_links_two_parents_and_several_roots() {
    let parts = arm(&[joint("j3", "revolute", "b", "nowhere")]);
    assert_eq!(
        message::<3>(&parts),
        "joint 'j3' refers to link 'nowhere', which the URDF does not declare"
    );
    let parts = arm(&[joint("j3", "revolute", "base", "b")]);
    assert_eq!(
        message::<3>(&parts),
        "link 'b' is the child of more than one joint ('j2' and 'j3')"
    );
    let parts = arm(&[link("stray")]);
    assert_eq!(
        message::<2>(&parts),
        "URDF has 2 root links (base, stray); exactly one link must have no parent joint"
    );
}

#[test]
fn refuses_bad_axes_and_limits() {
    let parts = arm(&[])
        .into_iter()
        .map(|p| p.replace(r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="0 0 0"/>"#))
        .collect::<Vec<_>>();
    assert_eq!(
        message::<2>(&parts),
        "joint 'j1' has axis (0, 0, 0), which is not a usable direction"
    );
    let mut parts = arm(&[]);
    parts[4] = parts[4].replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="-1""#);
    assert_eq!(
        message::<2>(&parts),
        "joint 'j2' has limits lower = 1, upper = -1, velocity = 2, effort = 10: need lower < \
         upper and velocity, effort > 0"
    );
}

#[test]
fn refuses_unreadable_files() {
    let err =
        Model::<7>::from_urdf_file(std::path::Path::new("/nonexistent/robot.urdf")).unwrap_err();
    assert!(err.to_string().starts_with("cannot read URDF /nonexistent/robot.urdf: "), "{err}");
}

#[test]
fn continuous_joints_have_no_position_limits() {
    let mut parts = arm(&[]);
    parts[3] = parts[3].replace(r#"type="revolute""#, r#"type="continuous""#);
    let model = load::<2>(&parts).unwrap();
    assert_eq!(model.joints()[0].limits.lower, f64::NEG_INFINITY);
    assert_eq!(model.joints()[0].limits.upper, f64::INFINITY);
}

#[test]
fn model_config_applies_gravity_armature_and_payload() {
    let config = ModelConfig::from_toml_str(
        r#"
        [model]
        urdf = "models/kuka_lwr4plus.urdf"
        gravity = [0.0, 0.0, -9.81]
        armature = [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.02]
        [model.payload]
        mass = 1.5
        com = [0.0, 0.0, 0.05]
        "#,
    )
    .unwrap();
    assert_eq!(config.armature, Armature::PerJoint(vec![0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.02]));
    assert_eq!(
        config.payload,
        Some(PayloadConfig {
            frame: "tcp".into(),
            mass: 1.5,
            com: [0.0, 0.0, 0.05],
            inertia: [0.0; 6]
        })
    );
    let mut config = config;
    config.urdf = crate::common::repo_path("models/kuka_lwr4plus.urdf");
    let model = config.build::<7>().unwrap();
    assert_eq!(model.armature()[6], 0.02);
    assert!((model.total_mass() - crate::common::lwr().total_mass() - 1.5).abs() < 1e-12);
}

#[test]
fn model_config_errors_name_the_setting() {
    let err = ModelConfig::from_toml_str("[model]\nurdf = \"x.urdf\"\ngravty = [0, 0, -9.81]\n")
        .unwrap_err();
    assert!(err.to_string().contains("unknown field `gravty`"), "{err}");
    let err = ModelConfig::from_toml_str("[model]\nurdf = \"x.urdf\"\ngravity = [0, -9.81]\n")
        .unwrap_err();
    assert!(err.to_string().starts_with("model setting 'model' = <toml>: "), "{err}");
    let mut config =
        ModelConfig::from_toml_str("[model]\nurdf = \"x\"\narmature = [0.1, 0.2]\n").unwrap();
    config.urdf = crate::common::repo_path("models/kuka_lwr4plus.urdf");
    assert_eq!(
        config.build::<7>().unwrap_err().to_string(),
        "model setting 'model.armature' = [0.1, 0.2]: needs one value or 7 values (one per joint), got 2"
    );
    config.armature = Armature::Uniform(0.0);
    config.payload = Some(PayloadConfig {
        frame: "gripper".into(),
        mass: 1.0,
        com: [0.0; 3],
        inertia: [0.0; 6],
    });
    let err = config.build::<7>().unwrap_err().to_string();
    assert!(
        err.starts_with("no frame named 'gripper' (frames: lwr_base_link, lwr_link_1,"),
        "{err}"
    );
    config.payload = Some(PayloadConfig {
        frame: "lwr_base_link".into(),
        mass: 1.0,
        com: [0.0; 3],
        inertia: [0.0; 6],
    });
    assert_eq!(
        config.build::<7>().unwrap_err().to_string(),
        "frame 'lwr_base_link' is fixed to the base: a payload there does not move"
    );
}

//! Controller configuration: every refusal of a hierarchy file (`HierarchyConfig::load`,
//! `HierarchyConfig::from_toml_str`, `Hierarchy::new`) and of a desired-values document
//! (`DesiredConfig::from_json`, `DesiredConfig::resolve`), each with its exact message, and
//! the acceptance of the shipped hierarchies (the paper's Table III for the LWR, Table II for
//! the planar robot), joints by name or number, full stiffness matrices and axis order.

use crate::common::{Q0, repo_path};
use lwrd::control::{
    ControlError, Controller, Damping, Desired, DesiredConfig, Hierarchy, HierarchyConfig, Law,
    LevelDesired, Task,
};
use lwrd::model::{Model, ModelConfig};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------
// Models and TOML builders
// ---------------------------------------------------------------------------------------

fn lwr() -> Model<7> {
    ModelConfig::load(&repo_path("config/model-lwr.toml")).unwrap().build::<7>().unwrap()
}

fn planar6() -> Model<6> {
    ModelConfig::load(&repo_path("config/model-planar6.toml")).unwrap().build::<6>().unwrap()
}

/// One `[[level]]` table from its `key = value` lines.
fn level(lines: &[&str]) -> String {
    format!("[[level]]\n{}\n", lines.join("\n"))
}

/// A hierarchy document from level tables.
fn doc(levels: &[String]) -> String {
    levels.join("\n")
}

/// The LWR's Table III level 1: TCP translation, damping ratio.
fn tcp_translation() -> String {
    level(&[
        r#"name = "tcp translation""#,
        r#"task = "translation""#,
        r#"frame = "tcp""#,
        "stiffness = 1500.0",
        "damping_ratio = 0.7",
    ])
}

/// The LWR's Table III level 2: TCP orientation, damping ratio.
fn tcp_orientation() -> String {
    level(&[
        r#"name = "tcp orientation""#,
        r#"task = "orientation""#,
        r#"frame = "tcp""#,
        "stiffness = 200.0",
        "damping_ratio = 0.7",
    ])
}

/// A joint level with constant damping; `joints` as written in TOML, e.g. `[1]`.
fn joint_level(joints: &str) -> String {
    level(&[
        r#"task = "joints""#,
        &format!("joints = {joints}"),
        "stiffness = 300.0",
        "damping = 30.0",
    ])
}

/// Translation + orientation + one more level (the one under test) for the LWR.
fn lwr_with_third(third: &[&str]) -> String {
    doc(&[tcp_translation(), tcp_orientation(), level(third)])
}

/// Translation + orientation + joint 1 with `extra` lines in the translation level.
fn lwr_with_translation(extra: &[&str]) -> String {
    let mut lines = vec![r#"task = "translation""#, r#"frame = "tcp""#];
    lines.extend_from_slice(extra);
    doc(&[level(&lines), tcp_orientation(), joint_level("[1]")])
}

fn parse(text: &str) -> HierarchyConfig {
    HierarchyConfig::from_toml_str(text).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn build_lwr(text: &str) -> Result<Hierarchy<7>, ControlError> {
    Hierarchy::new(&parse(text), &lwr())
}

/// The message of a hierarchy the LWR refuses.
fn lwr_error(text: &str) -> String {
    match build_lwr(text) {
        Ok(h) => panic!("accepted: {h:?}\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn planar_error(text: &str) -> String {
    match Hierarchy::new(&parse(text), &planar6()) {
        Ok(h) => panic!("accepted: {h:?}\n{text}"),
        Err(e) => e.to_string(),
    }
}

/// The message of a document the TOML parser refuses.
fn parse_error(text: &str) -> String {
    match HierarchyConfig::from_toml_str(text) {
        Ok(c) => panic!("parsed: {c:?}\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn diagonal<const N: usize>(m: &SMatrix<f64, N, N>) -> [f64; N] {
    std::array::from_fn(|i| m[(i, i)])
}

/// `m` is zero outside its diagonal.
fn is_diagonal<const N: usize>(m: &SMatrix<f64, N, N>) -> bool {
    (0..N).all(|i| (0..N).all(|j| i == j || m[(i, j)] == 0.0))
}

fn load_shipped<const N: usize>(file: &str) -> (Model<N>, Hierarchy<N>) {
    let config = HierarchyConfig::load(&repo_path(file)).unwrap();
    let model_path = config.model.clone().expect("the shipped files name their model");
    assert!(model_path.is_absolute(), "{}", model_path.display());
    let model = ModelConfig::load(&model_path).unwrap().build::<N>().unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    (model, hierarchy)
}

/// A scratch file under Cargo's per-test temporary folder.
fn scratch(name: &str, text: &str) -> PathBuf {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("control_config-{name}"));
    std::fs::write(&path, text).unwrap();
    path
}

// ---------------------------------------------------------------------------------------
// The shipped hierarchies
// ---------------------------------------------------------------------------------------

#[test]
fn shipped_lwr_hierarchy_is_table_iii() {
    let (model, h) = load_shipped::<7>("config/hierarchy-lwr.toml");
    let dims: Vec<usize> = h.levels().iter().map(|l| l.dim()).collect();
    let offsets: Vec<usize> = h.levels().iter().map(|l| l.offset).collect();
    let names: Vec<&str> = h.levels().iter().map(|l| l.name.as_str()).collect();
    assert_eq!(dims, [3, 3, 1]);
    assert_eq!(offsets, [0, 3, 6]);
    assert_eq!(names, ["tcp translation", "tcp orientation", "joint 1"]);
    assert_eq!(h.level_of(), &[0, 0, 0, 1, 1, 1, 2]);
    let tcp = model.frame_id("tcp").unwrap();
    assert_eq!(h.frame(), Some(tcp));
    assert_eq!(h.levels()[0].task, Task::Translation { frame: tcp, axes: vec![0, 1, 2] });
    assert_eq!(h.levels()[1].task, Task::Orientation { frame: tcp });
    assert_eq!(h.levels()[2].task, Task::Joints { joints: vec![0] });

    assert!(is_diagonal(h.stiffness()));
    assert_eq!(diagonal(h.stiffness()), [1500.0, 1500.0, 1500.0, 200.0, 200.0, 200.0, 300.0]);
    // Damping-ratio levels leave their constant blocks zero.
    assert!(is_diagonal(h.constant_damping()));
    assert_eq!(diagonal(h.constant_damping()), [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 30.0]);
    for (level, k) in [(0, 1500.0_f64), (1, 200.0)] {
        let Damping::Ratio { sqrt_stiffness, ratio } = &h.levels()[level].damping else {
            panic!("level {} should use a damping ratio", level + 1);
        };
        assert!((sqrt_stiffness - Matrix3::identity() * k.sqrt()).norm() < 1e-12);
        assert_eq!(*ratio, Vector3::new(0.7, 0.7, 0.7));
    }
    assert_eq!(h.levels()[2].damping, Damping::Constant);
}

/// Table II: `(K, D)` of levels 1–5 of the planar robot, level 1 being two-dimensional.
fn check_table_ii(file: &str, gains: [(f64, f64); 5]) {
    let (model, h) = load_shipped::<6>(file);
    let dims: Vec<usize> = h.levels().iter().map(|l| l.dim()).collect();
    let offsets: Vec<usize> = h.levels().iter().map(|l| l.offset).collect();
    assert_eq!(dims, [2, 1, 1, 1, 1], "{file}");
    assert_eq!(offsets, [0, 2, 3, 4, 5], "{file}");
    let tcp = model.frame_id("tcp").unwrap();
    let tasks: Vec<&Task> = h.levels().iter().map(|l| &l.task).collect();
    assert_eq!(
        tasks,
        [
            &Task::Translation { frame: tcp, axes: vec![0, 1] },
            &Task::PlanarOrientation { frame: tcp },
            &Task::Joints { joints: vec![2] },
            &Task::Joints { joints: vec![0] },
            &Task::Joints { joints: vec![3] },
        ],
        "{file}"
    );
    let rows = [0, 0, 1, 2, 3, 4]; // the level of each stacked row
    let k: [f64; 6] = std::array::from_fn(|r| gains[rows[r]].0);
    let d: [f64; 6] = std::array::from_fn(|r| gains[rows[r]].1);
    assert!(is_diagonal(h.stiffness()), "{file}");
    assert!(is_diagonal(h.constant_damping()), "{file}");
    assert_eq!(diagonal(h.stiffness()), k, "{file}");
    assert_eq!(diagonal(h.constant_damping()), d, "{file}");
    assert!(h.levels().iter().all(|l| l.damping == Damping::Constant), "{file}");
}

#[test]
fn shipped_planar_sim1_hierarchy_is_table_ii() {
    check_table_ii(
        "config/hierarchy-planar6-sim1.toml",
        [(200.0, 10.0), (50.0, 5.0), (50.0, 5.0), (100.0, 10.0), (50.0, 5.0)],
    );
}

#[test]
fn shipped_planar_sim23_hierarchy_is_table_ii() {
    check_table_ii(
        "config/hierarchy-planar6-sim23.toml",
        [(500.0, 50.0), (200.0, 40.0), (200.0, 40.0), (400.0, 250.0), (200.0, 40.0)],
    );
}

#[test]
fn load_resolves_the_model_path_against_the_file_folder() {
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
    assert_eq!(config.model, Some(repo_path("config/model-lwr.toml")));
    // An absolute model path is kept as it is.
    let text = format!(
        "model = {:?}\n{}",
        "/opt/lwrd/model-lwr.toml",
        doc(&[tcp_translation(), tcp_orientation(), joint_level("[1]")])
    );
    let path = scratch("absolute-model.toml", &text);
    let config = HierarchyConfig::load(&path).unwrap();
    assert_eq!(config.model, Some(PathBuf::from("/opt/lwrd/model-lwr.toml")));
}

// ---------------------------------------------------------------------------------------
// Accepted variants
// ---------------------------------------------------------------------------------------

#[test]
fn joints_by_name_and_by_number_give_the_same_hierarchy() {
    let with = |joints: &str| {
        build_lwr(&doc(&[
            tcp_translation(),
            level(&[
                r#"name = "arm joints""#,
                r#"task = "joints""#,
                &format!("joints = {joints}"),
                "stiffness = [300.0, 250.0, 200.0, 150.0]",
                "damping = 30.0",
            ]),
        ]))
        .unwrap()
    };
    let by_name = with(r#"["lwr_a2_joint", "lwr_e1_joint", "lwr_a3_joint", "lwr_a4_joint"]"#);
    let by_number = with("[2, 3, 4, 5]");
    let mixed = with(r#"["lwr_a2_joint", 3, "lwr_a3_joint", 5]"#);
    assert_eq!(by_name.levels()[1].task, Task::Joints { joints: vec![1, 2, 3, 4] });
    assert_eq!(by_name, by_number);
    assert_eq!(by_name, mixed);

    // And for the shipped file's single joint.
    let shipped = load_shipped::<7>("config/hierarchy-lwr.toml").1;
    let renamed = |joints: &str| {
        build_lwr(&doc(&[
            tcp_translation(),
            tcp_orientation(),
            level(&[
                r#"name = "joint 1""#,
                r#"task = "joints""#,
                &format!("joints = {joints}"),
                "stiffness = 300.0",
                "damping = 30.0",
            ]),
        ]))
        .unwrap()
    };
    assert_eq!(renamed(r#"["lwr_a1_joint"]"#), shipped);
    assert_eq!(renamed("[1]"), shipped);
}

#[test]
fn full_stiffness_matrix_is_accepted() {
    let h = build_lwr(&lwr_with_translation(&[
        "stiffness = [[1500.0, 100.0, 0.0], [100.0, 1200.0, 50.0], [0.0, 50.0, 1000.0]]",
        "damping_ratio = [0.7, 0.8, 0.9]",
    ]))
    .unwrap();
    let k = Matrix3::new(1500.0, 100.0, 0.0, 100.0, 1200.0, 50.0, 0.0, 50.0, 1000.0);
    assert_eq!(h.stiffness().fixed_view::<3, 3>(0, 0), k);
    // Nothing leaks outside the block.
    assert_eq!(h.stiffness().fixed_view::<3, 4>(0, 3), SMatrix::<f64, 3, 4>::zeros());
    let Damping::Ratio { sqrt_stiffness, ratio } = &h.levels()[0].damping else {
        panic!("level 1 should use a damping ratio");
    };
    assert!((sqrt_stiffness * sqrt_stiffness - k).norm() < 1e-9 * k.norm());
    assert!((sqrt_stiffness - sqrt_stiffness.transpose()).norm() < 1e-9);
    assert_eq!(*ratio, Vector3::new(0.7, 0.8, 0.9));
}

#[test]
fn diagonal_damping_ratio_matrix_and_integer_gains_are_accepted() {
    let h = build_lwr(&lwr_with_translation(&[
        "stiffness = 1500",
        "damping_ratio = [[0.7, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 0.9]]",
    ]))
    .unwrap();
    assert_eq!(diagonal(h.stiffness())[..3], [1500.0; 3]);
    let Damping::Ratio { ratio, .. } = &h.levels()[0].damping else {
        panic!("level 1 should use a damping ratio");
    };
    assert_eq!(*ratio, Vector3::new(0.7, 0.8, 0.9));
    // Default axes are x, y, z; default names are "level i".
    assert_eq!(
        h.levels()[0].task,
        Task::Translation { frame: lwr().frame_id("tcp").unwrap(), axes: vec![0, 1, 2] }
    );
    assert_eq!(h.levels()[0].name, "level 1");
    assert_eq!(h.levels()[2].name, "level 3");
}

#[test]
fn axes_yx_orders_the_rows_y_then_x() {
    let planar = |axes: &str| {
        doc(&[
            level(&[
                r#"task = "translation""#,
                r#"frame = "tcp""#,
                &format!("axes = {axes:?}"),
                "stiffness = [300.0, 200.0]",
                "damping = [30.0, 20.0]",
            ]),
            level(&[
                r#"task = "planar-orientation""#,
                r#"frame = "tcp""#,
                "stiffness = 50.0",
                "damping = 5.0",
            ]),
            joint_level("[3]"),
            joint_level("[1]"),
            joint_level("[4]"),
        ])
    };
    let model = planar6();
    let yx = Hierarchy::new(&parse(&planar("yx")), &model).unwrap();
    let xy = Hierarchy::new(&parse(&planar("xy")), &model).unwrap();
    let tcp = model.frame_id("tcp").unwrap();
    assert_eq!(yx.levels()[0].task, Task::Translation { frame: tcp, axes: vec![1, 0] });
    // The gains follow the rows as written: row 0 is y with 300 N/m.
    assert_eq!(diagonal(yx.stiffness())[..2], [300.0, 200.0]);
    assert_eq!(diagonal(yx.constant_damping())[..2], [30.0, 20.0]);
    // The coordinates of the rows: y then x, i.e. the "xy" rows swapped.
    let q = SVector::<f64, 6>::from_column_slice(&[0.3, 0.4, -0.5, 0.6, 0.2, -0.1]);
    let hold_yx = Controller::new(model.clone(), yx, Law::default()).hold(&q);
    let hold_xy = Controller::new(model, xy, Law::default()).hold(&q);
    assert!(hold_xy.x[0] != hold_xy.x[1]);
    assert_eq!(hold_yx.x[0], hold_xy.x[1]);
    assert_eq!(hold_yx.x[1], hold_xy.x[0]);
}

// ---------------------------------------------------------------------------------------
// Refusals: the TOML layer
// ---------------------------------------------------------------------------------------

#[test]
fn unknown_top_level_key_is_refused() {
    let text = format!("modle = \"model-lwr.toml\"\n{}", joint_level("[1]"));
    assert_eq!(
        parse_error(&text),
        "hierarchy = <toml>: unknown field `modle`, expected `model` or `level` \
         at line 1 column 1 (`modle = \"model-lwr.toml\"`)"
    );
}

#[test]
fn unknown_level_key_is_refused() {
    let text =
        lwr_with_translation(&["stiffness = 1500.0", "damping_ratio = 0.7", "stifness = 1.0"]);
    assert_eq!(
        parse_error(&text),
        "hierarchy = <toml>: unknown field `stifness`, expected one of `name`, `task`, `frame`, \
         `axes`, `joints`, `stiffness`, `damping`, `damping_ratio`, `max_stiffness`, \
         `damping_ratio_range` at line 6 column 1 (`stifness = 1.0`)"
    );
}

#[test]
fn values_of_the_wrong_type_name_their_line() {
    let text = lwr_with_translation(&[r#"stiffness = "stiff""#, "damping_ratio = 0.7"]);
    assert_eq!(
        parse_error(&text),
        "hierarchy = <toml>: data did not match any variant of untagged enum GainConfig \
         at line 4 column 13 (`stiffness = \"stiff\"`)"
    );
    let text = doc(&[tcp_translation(), tcp_orientation(), joint_level("[1.5]")]);
    assert_eq!(
        parse_error(&text),
        "hierarchy = <toml>: data did not match any variant of untagged enum JointRef \
         at line 17 column 10 (`joints = [1.5]`)"
    );
}

#[test]
fn missing_stiffness_is_refused() {
    let err = parse_error(&lwr_with_translation(&["damping_ratio = 0.7"]));
    assert!(err.starts_with("hierarchy = <toml>: missing field `stiffness`"), "{err}");
    // The position is that of the level's table.
    assert!(err.ends_with(" at line 1 column 1 (`[[level]]`)"), "{err}");
}

#[test]
fn malformed_toml_is_refused() {
    let err = parse_error("[[level]\ntask = \"joints\"\n");
    assert!(err.starts_with("hierarchy = <toml>: unclosed array table"), "{err}");
    assert!(err.ends_with(" at line 1 column 9 (`[[level]`)"), "{err}");
}

#[test]
fn empty_level_list_is_refused() {
    assert_eq!(lwr_error("level = []\n"), "level = []: a hierarchy needs at least one level");
}

#[test]
fn missing_level_list_is_refused() {
    assert!(
        parse_error("model = \"model-lwr.toml\"\n")
            .starts_with("hierarchy = <toml>: missing field `level`"),
    );
}

#[test]
fn unreadable_hierarchy_file_is_refused() {
    let err =
        HierarchyConfig::load(Path::new("/nonexistent/hierarchy.toml")).unwrap_err().to_string();
    assert!(err.starts_with("hierarchy = /nonexistent/hierarchy.toml: cannot read: "), "{err}");
    // A folder is not a file either.
    let folder = repo_path("config");
    let err = HierarchyConfig::load(&folder).unwrap_err().to_string();
    assert!(err.starts_with(&format!("hierarchy = {}: cannot read: ", folder.display())), "{err}");
}

#[test]
fn parse_error_in_a_file_names_the_file() {
    let path = scratch("unknown-key.toml", "colour = \"red\"\n");
    let err = HierarchyConfig::load(&path).unwrap_err().to_string();
    assert_eq!(
        err,
        format!(
            "hierarchy = {}: unknown field `colour`, expected `model` or `level` \
             at line 1 column 1 (`colour = \"red\"`)",
            path.display()
        )
    );
}

// ---------------------------------------------------------------------------------------
// Refusals: tasks, frames, axes, joints
// ---------------------------------------------------------------------------------------

#[test]
fn unknown_task_type_is_refused() {
    assert_eq!(
        lwr_error(&lwr_with_third(&[r#"task = "velocity""#, "stiffness = 1.0", "damping = 1.0"])),
        r#"level[3].task = "velocity": use translation, orientation, planar-orientation or joints"#
    );
}

#[test]
fn cartesian_task_without_frame_is_refused() {
    let text = doc(&[
        level(&[r#"task = "translation""#, "stiffness = 1500.0", "damping = 50.0"]),
        tcp_orientation(),
        joint_level("[1]"),
    ]);
    assert_eq!(lwr_error(&text), "level[1].frame = <missing>: translation tasks need a frame");
    let text = doc(&[
        tcp_translation(),
        level(&[r#"task = "orientation""#, "stiffness = 200.0", "damping = 20.0"]),
        joint_level("[1]"),
    ]);
    assert_eq!(lwr_error(&text), "level[2].frame = <missing>: orientation tasks need a frame");
}

#[test]
fn unknown_frame_is_refused() {
    let err = lwr_error(&doc(&[
        level(&[
            r#"task = "translation""#,
            r#"frame = "flange""#,
            "stiffness = 1500.0",
            "damping = 50.0",
        ]),
        tcp_orientation(),
        joint_level("[1]"),
    ]));
    assert!(
        err.starts_with(r#"level[1].frame = "flange": no frame named 'flange' (frames: "#),
        "{err}"
    );
    assert!(err.contains("lwr_link_7, tcp)"), "{err}");
}

#[test]
fn joints_on_a_cartesian_task_are_refused() {
    assert_eq!(
        lwr_error(&lwr_with_translation(&[
            r#"joints = ["lwr_a1_joint", 2]"#,
            "stiffness = 1500.0",
            "damping_ratio = 0.7",
        ])),
        r#"level[1].joints = ["lwr_a1_joint", 2]: 'joints' does not apply to translation tasks"#
    );
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            level(&[
                r#"task = "orientation""#,
                r#"frame = "tcp""#,
                "joints = [7]",
                "stiffness = 200.0",
                "damping_ratio = 0.7",
            ]),
            joint_level("[1]"),
        ])),
        "level[2].joints = [7]: 'joints' does not apply to orientation tasks"
    );
}

#[test]
fn axes_on_an_orientation_task_are_refused() {
    assert_eq!(
        planar_error(&doc(&[
            level(&[
                r#"task = "translation""#,
                r#"frame = "tcp""#,
                r#"axes = "xy""#,
                "stiffness = 200.0",
                "damping = 10.0",
            ]),
            level(&[
                r#"task = "planar-orientation""#,
                r#"frame = "tcp""#,
                r#"axes = "z""#,
                "stiffness = 50.0",
                "damping = 5.0",
            ]),
            joint_level("[3]"),
            joint_level("[1]"),
            joint_level("[4]"),
        ])),
        r#"level[2].axes = "z": 'axes' does not apply to planar-orientation tasks"#
    );
}

#[test]
fn axes_on_a_joint_task_are_refused() {
    assert_eq!(
        lwr_error(&lwr_with_third(&[
            r#"task = "joints""#,
            "joints = [1]",
            r#"axes = "x""#,
            "stiffness = 300.0",
            "damping = 30.0",
        ])),
        r#"level[3].axes = "x": 'axes' does not apply to joints tasks"#
    );
}

#[test]
fn frame_on_a_joint_task_is_refused() {
    assert_eq!(
        lwr_error(&lwr_with_third(&[
            r#"task = "joints""#,
            r#"frame = "tcp""#,
            "joints = [1]",
            "stiffness = 300.0",
            "damping = 30.0",
        ])),
        r#"level[3].frame = "tcp": 'frame' does not apply to joints tasks"#
    );
}

#[test]
fn bad_axis_letters_are_refused() {
    for axes in ["xw", "XYZ", "x y"] {
        assert_eq!(
            lwr_error(&lwr_with_translation(&[
                &format!("axes = {axes:?}"),
                "stiffness = 1500.0",
                "damping_ratio = 0.7",
            ])),
            format!("level[1].axes = {axes:?}: use the letters x, y, z")
        );
    }
}

#[test]
fn duplicate_axis_is_refused() {
    assert_eq!(
        lwr_error(&lwr_with_translation(&[
            r#"axes = "xyx""#,
            "stiffness = 1500.0",
            "damping_ratio = 0.7",
        ])),
        r#"level[1].axes = "xyx": an axis appears twice"#
    );
}

#[test]
fn empty_axes_are_refused() {
    assert_eq!(
        lwr_error(&lwr_with_translation(&[
            r#"axes = """#,
            "stiffness = 1500.0",
            "damping_ratio = 0.7",
        ])),
        r#"level[1].axes = "": name at least one axis"#
    );
}

#[test]
fn joint_task_without_joints_is_refused() {
    assert_eq!(
        lwr_error(&lwr_with_third(&[r#"task = "joints""#, "stiffness = 300.0", "damping = 30.0",])),
        "level[3].joints = <missing>: a joint task needs a list of joints"
    );
}

#[test]
fn empty_joint_list_is_refused() {
    assert_eq!(
        lwr_error(&doc(&[tcp_translation(), tcp_orientation(), joint_level("[]")])),
        "level[3].joints = []: name at least one joint"
    );
}

#[test]
fn unknown_joint_name_is_refused() {
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            tcp_orientation(),
            joint_level(r#"["lwr_a7_joint"]"#),
        ])),
        r#"level[3].joints = "lwr_a7_joint": no such joint (joints: lwr_a1_joint, lwr_a2_joint, lwr_e1_joint, lwr_a3_joint, lwr_a4_joint, lwr_a5_joint, lwr_a6_joint)"#
    );
}

#[test]
fn joint_numbers_outside_1_to_n_are_refused() {
    for n in [0, 8, -1] {
        assert_eq!(
            lwr_error(&doc(&[
                tcp_translation(),
                tcp_orientation(),
                joint_level(&format!("[{n}]")),
            ])),
            format!("level[3].joints = {n}: joint numbers run from 1 to 7")
        );
    }
    // N is the model's: 7 is fine on the LWR but not on the planar robot.
    assert!(build_lwr(&doc(&[tcp_translation(), tcp_orientation(), joint_level("[7]")])).is_ok());
    let planar = doc(&[
        level(&[
            r#"task = "translation""#,
            r#"frame = "tcp""#,
            r#"axes = "xy""#,
            "stiffness = 200.0",
            "damping = 10.0",
        ]),
        joint_level("[1, 2, 3, 7]"),
    ]);
    assert_eq!(planar_error(&planar), "level[2].joints = 7: joint numbers run from 1 to 6");
}

#[test]
fn the_same_joint_twice_is_refused() {
    let singular = "this joint is already a task: it would make the augmented Jacobian singular";
    // On two levels, once by number and once by name.
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            joint_level("[1, 2, 3]"),
            joint_level(r#"["lwr_a1_joint"]"#),
        ])),
        format!(r#"level[3].joints = "lwr_a1_joint": {singular}"#)
    );
    // Within one level.
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            tcp_orientation(),
            joint_level(r#"[2, "lwr_a2_joint"]"#),
        ])),
        format!(r#"level[3].joints = "lwr_a2_joint": {singular}"#)
    );
}

#[test]
fn two_frames_across_cartesian_levels_are_refused() {
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            level(&[
                r#"task = "orientation""#,
                r#"frame = "lwr_link_7""#,
                "stiffness = 200.0",
                "damping_ratio = 0.7",
            ]),
            joint_level("[1]"),
        ])),
        r#"level[2].frame = "lwr_link_7": all Cartesian tasks of a hierarchy must use one frame, and an earlier level uses 'tcp' (this build computes one frame's Jacobian per cycle)"#
    );
}

// ---------------------------------------------------------------------------------------
// Refusals: gains
// ---------------------------------------------------------------------------------------

/// The translation level with this stiffness (and a valid damping ratio).
fn translation_stiffness(stiffness: &str) -> String {
    lwr_with_translation(&[&format!("stiffness = {stiffness}"), "damping_ratio = 0.7"])
}

#[test]
fn stiffness_of_the_wrong_length_is_refused() {
    let shape = "needs a scalar, 3 values or a 3×3 matrix for this level";
    assert_eq!(
        lwr_error(&translation_stiffness("[1500.0, 1500.0]")),
        format!("level[1].stiffness = [1500.0, 1500.0]: {shape}")
    );
    assert_eq!(
        lwr_error(&translation_stiffness("[1.0, 2.0, 3.0, 4.0]")),
        format!("level[1].stiffness = [1.0, 2.0, 3.0, 4.0]: {shape}")
    );
    // The empty list is a zero-length diagonal.
    assert_eq!(
        lwr_error(&translation_stiffness("[]")),
        format!("level[1].stiffness = []: {shape}")
    );
}

#[test]
fn stiffness_matrix_of_the_wrong_shape_is_refused() {
    let shape = "needs a scalar, 3 values or a 3×3 matrix for this level";
    // 2×2 on a three-dimensional level.
    assert_eq!(
        lwr_error(&translation_stiffness("[[1.0, 0.0], [0.0, 1.0]]")),
        format!("level[1].stiffness = [[1.0, 0.0], [0.0, 1.0]]: {shape}")
    );
    // Ragged.
    assert_eq!(
        lwr_error(&translation_stiffness("[[1.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0, 1.0]]")),
        format!("level[1].stiffness = [[1.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0, 1.0]]: {shape}")
    );
    // 3×2.
    assert_eq!(
        lwr_error(&translation_stiffness("[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]")),
        format!("level[1].stiffness = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]: {shape}")
    );
    // On a one-dimensional level the sizes are 1.
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            tcp_orientation(),
            level(&[
                r#"task = "joints""#,
                "joints = [1]",
                "stiffness = 300.0",
                "damping = [30.0, 30.0]",
            ]),
        ])),
        "level[3].damping = [30.0, 30.0]: needs a scalar, 1 values or a 1×1 matrix for this level"
    );
}

#[test]
fn non_symmetric_stiffness_is_refused() {
    assert_eq!(
        lwr_error(&translation_stiffness(
            "[[1500.0, 10.0, 0.0], [0.0, 1500.0, 0.0], [0.0, 0.0, 1500.0]]"
        )),
        "level[1].stiffness = [[1500.0, 10.0, 0.0], [0.0, 1500.0, 0.0], [0.0, 0.0, 1500.0]]: \
         must be symmetric (largest |K − Kᵀ| entry 1e1)"
    );
}

#[test]
fn non_positive_definite_stiffness_is_refused() {
    assert_eq!(
        lwr_error(&translation_stiffness("[1500.0, -5.0, 1500.0]")),
        "level[1].stiffness = [1500.0, -5.0, 1500.0]: must be positive definite \
         (smallest eigenvalue -5e0)"
    );
    assert_eq!(
        lwr_error(&translation_stiffness("0.0")),
        "level[1].stiffness = 0.0: must be positive definite (smallest eigenvalue 0e0)"
    );
    // Symmetric with positive diagonal, but indefinite: eigenvalues 3 and -1.
    assert_eq!(
        lwr_error(&translation_stiffness("[[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]")),
        "level[1].stiffness = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]: \
         must be positive definite (smallest eigenvalue -1e0)"
    );
}

#[test]
fn non_positive_damping_and_damping_ratio_are_refused() {
    assert_eq!(
        lwr_error(&doc(&[
            tcp_translation(),
            tcp_orientation(),
            level(&[r#"task = "joints""#, "joints = [1]", "stiffness = 300.0", "damping = -30.0",]),
        ])),
        "level[3].damping = -30.0: must be positive definite (smallest eigenvalue -3e1)"
    );
    assert_eq!(
        lwr_error(&lwr_with_translation(&[
            "stiffness = 1500.0",
            "damping_ratio = [0.7, 0.0, 0.7]"
        ])),
        "level[1].damping_ratio = [0.7, 0.0, 0.7]: must be positive definite \
         (smallest eigenvalue 0e0)"
    );
}

#[test]
fn non_finite_stiffness_is_refused() {
    // TOML has nan and inf.
    assert_eq!(
        lwr_error(&translation_stiffness("nan")),
        "level[1].stiffness = NaN: every entry must be finite"
    );
    assert_eq!(
        lwr_error(&translation_stiffness("[1500.0, inf, 1500.0]")),
        "level[1].stiffness = [1500.0, inf, 1500.0]: every entry must be finite"
    );
    assert_eq!(
        lwr_error(&translation_stiffness(
            "[[1500.0, 0.0, 0.0], [0.0, 1500.0, 0.0], [0.0, 0.0, -inf]]"
        )),
        "level[1].stiffness = [[1500.0, 0.0, 0.0], [0.0, 1500.0, 0.0], [0.0, 0.0, -inf]]: \
         every entry must be finite"
    );
}

#[test]
fn both_damping_and_damping_ratio_are_refused() {
    assert_eq!(
        lwr_error(&lwr_with_third(&[
            r#"task = "joints""#,
            "joints = [1]",
            "stiffness = 300.0",
            "damping = 30.0",
            "damping_ratio = 0.7",
        ])),
        "level[3].damping = 30.0: give either damping or damping_ratio (= 0.7), not both"
    );
}

#[test]
fn neither_damping_nor_damping_ratio_is_refused() {
    assert_eq!(
        lwr_error(&lwr_with_third(&[r#"task = "joints""#, "joints = [1]", "stiffness = 300.0",])),
        "level[3].damping = <missing>: give damping or damping_ratio"
    );
}

#[test]
fn damping_ratio_on_a_four_dimensional_level_is_refused() {
    let text = doc(&[
        tcp_translation(),
        level(&[
            r#"task = "joints""#,
            "joints = [1, 2, 3, 4]",
            "stiffness = 300.0",
            "damping_ratio = 0.7",
        ]),
    ]);
    assert_eq!(
        lwr_error(&text),
        "level[2].damping_ratio = 0.7: a damping ratio is supported for levels of at most \
         3 dimensions (this one has 4); give a damping matrix"
    );
    // The same level with a damping matrix is fine.
    assert!(build_lwr(&text.replace("damping_ratio = 0.7", "damping = 30.0")).is_ok());
}

#[test]
fn damping_ratio_with_off_diagonal_entries_is_refused() {
    assert_eq!(
        lwr_error(&lwr_with_translation(&[
            "stiffness = 1500.0",
            "damping_ratio = [[0.7, 0.1, 0.0], [0.1, 0.7, 0.0], [0.0, 0.0, 0.7]]",
        ])),
        "level[1].damping_ratio = [[0.7, 0.1, 0.0], [0.1, 0.7, 0.0], [0.0, 0.0, 0.7]]: \
         a damping ratio is a scalar or one value per axis"
    );
}

// ---------------------------------------------------------------------------------------
// Refusals: Σ m_i ≠ N
// ---------------------------------------------------------------------------------------

#[test]
fn too_few_dimensions_are_refused() {
    let err = build_lwr(&doc(&[tcp_translation(), tcp_orientation()])).unwrap_err();
    assert_eq!(err, ControlError::DimensionMismatch { sum: 6, dof: 7, dims: "3 + 3".into() });
    assert_eq!(
        err.to_string(),
        "task dimensions 3 + 3 = 6, but the robot has 7 joints: the levels must add up to \
         exactly 7 (the paper's Assumption 1)"
    );
}

#[test]
fn too_many_dimensions_are_refused() {
    let err = build_lwr(&doc(&[tcp_translation(), tcp_orientation(), joint_level("[1, 2]")]))
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        "task dimensions 3 + 3 + 2 = 8, but the robot has 7 joints: the levels must add up to \
         exactly 7 (the paper's Assumption 1)"
    );
    // The sum counts every level, also those past N.
    let err =
        build_lwr(&doc(&[tcp_translation(), joint_level("[1, 2, 3, 4, 5]"), tcp_orientation()]))
            .unwrap_err();
    assert_eq!(err, ControlError::DimensionMismatch { sum: 11, dof: 7, dims: "3 + 5 + 3".into() });
    // The planar robot: N = 6.
    let err = planar_error(&doc(&[
        level(&[
            r#"task = "translation""#,
            r#"frame = "tcp""#,
            "stiffness = 200.0",
            "damping = 10.0",
        ]),
        joint_level("[1, 2, 3, 4]"),
    ]));
    assert_eq!(
        err,
        "task dimensions 3 + 4 = 7, but the robot has 6 joints: the levels must add up to \
         exactly 6 (the paper's Assumption 1)"
    );
}

// ---------------------------------------------------------------------------------------
// Desired values
// ---------------------------------------------------------------------------------------

fn shipped_lwr() -> Hierarchy<7> {
    load_shipped::<7>("config/hierarchy-lwr.toml").1
}

fn json_error(text: &str) -> String {
    match DesiredConfig::from_json(text) {
        Ok(d) => panic!("parsed: {d:?}\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn resolve_error<const N: usize>(desired: &DesiredConfig, h: &Hierarchy<N>) -> String {
    match desired.resolve(h, &Desired::default()) {
        Ok(d) => panic!("resolved: {d:?}"),
        Err(e) => e.to_string(),
    }
}

/// The JSON's levels resolved against the shipped LWR hierarchy; the message of the refusal.
fn lwr_resolve_error(json: &str) -> String {
    resolve_error(&DesiredConfig::from_json(json).unwrap(), &shipped_lwr())
}

#[test]
fn malformed_desired_json_is_refused() {
    assert_eq!(
        json_error(r#"{"levels": ["#),
        "desired = <json>: EOF while parsing a list at line 1 column 12"
    );
    assert_eq!(
        json_error(r#"{"levels": [{"x": [0.1, ]}]}"#),
        "desired = <json>: trailing comma at line 1 column 25"
    );
    assert_eq!(
        json_error(r#"{"levels": [{"x": "here"}]}"#),
        "desired = <json>: invalid type: string \"here\", expected a sequence at line 1 column 24"
    );
    assert_eq!(json_error("{}"), "desired = <json>: missing field `levels` at line 1 column 2");
}

#[test]
fn unknown_desired_key_is_refused() {
    assert_eq!(
        json_error(r#"{"levels": [{"v": [0.1]}]}"#),
        "desired = <json>: unknown field `v`, expected one of `x`, `dx`, `ddx` at line 1 column 16"
    );
    assert_eq!(
        json_error(r#"{"levels": [], "time": 0.0}"#),
        "desired = <json>: unknown field `time`, expected `levels` at line 1 column 21"
    );
}

#[test]
fn wrong_number_of_level_entries_is_refused() {
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {}]}"#),
        "levels = 2 entries: the hierarchy has 3 levels; give one entry per level"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {}, {}, {}]}"#),
        "levels = 4 entries: the hierarchy has 3 levels; give one entry per level"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": []}"#),
        "levels = 0 entries: the hierarchy has 3 levels; give one entry per level"
    );
}

#[test]
fn wrong_lengths_of_x_dx_ddx_are_refused() {
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{"x": [0.5, 0.0]}, {}, {}]}"#),
        "levels[1].x = [0.5, 0.0]: level 1 (tcp translation) needs 3 values"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{"dx": [0.1, 0.0, 0.0, 0.0]}, {}, {}]}"#),
        "levels[1].dx = [0.1, 0.0, 0.0, 0.0]: level 1 (tcp translation) needs 3 values"
    );
    // Orientation: x is a quaternion, dx and ddx are angular (three values).
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {"x": [0.0, 0.0, 1.0]}, {}]}"#),
        "levels[2].x = [0.0, 0.0, 1.0]: level 2 (tcp orientation) needs 4 values \
         (a unit quaternion w, x, y, z)"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {"ddx": [0.0, 0.0, 0.0, 0.0]}, {}]}"#),
        "levels[2].ddx = [0.0, 0.0, 0.0, 0.0]: level 2 (tcp orientation) needs 3 values"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {}, {"x": []}]}"#),
        "levels[3].x = []: level 3 (joint 1) needs 1 values"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {}, {"ddx": [1.0, 2.0]}]}"#),
        "levels[3].ddx = [1.0, 2.0]: level 3 (joint 1) needs 1 values"
    );
}

#[test]
fn non_unit_quaternion_is_refused() {
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {"x": [1.0, 1.0, 0.0, 0.0]}, {}]}"#),
        "levels[2].x = [1.0, 1.0, 0.0, 0.0]: a unit quaternion is needed; this one has norm \
         1.4142135623730951"
    );
    assert_eq!(
        lwr_resolve_error(r#"{"levels": [{}, {"x": [0.0, 0.0, 0.0, 0.0]}, {}]}"#),
        "levels[2].x = [0.0, 0.0, 0.0, 0.0]: a unit quaternion is needed; this one has norm 0"
    );
}

#[test]
fn non_finite_desired_values_are_refused() {
    // JSON has no NaN or infinity: build the document in Rust.
    let h = shipped_lwr();
    let with = |i: usize, level: LevelDesired| {
        let mut levels = vec![LevelDesired::default(); 3];
        levels[i] = level;
        DesiredConfig { levels }
    };
    assert_eq!(
        resolve_error(
            &with(0, LevelDesired { x: Some(vec![0.5, f64::NAN, 0.4]), ..Default::default() }),
            &h
        ),
        "levels[1].x = [0.5, NaN, 0.4]: NaN is not a finite number"
    );
    assert_eq!(
        resolve_error(
            &with(1, LevelDesired { x: Some(vec![f64::NAN, 0.0, 0.0, 1.0]), ..Default::default() }),
            &h
        ),
        "levels[2].x = [NaN, 0.0, 0.0, 1.0]: NaN is not a finite number"
    );
    assert_eq!(
        resolve_error(
            &with(
                1,
                LevelDesired { dx: Some(vec![0.0, f64::INFINITY, 0.0]), ..Default::default() }
            ),
            &h
        ),
        "levels[2].dx = [0.0, inf, 0.0]: inf is not a finite number"
    );
    assert_eq!(
        resolve_error(
            &with(2, LevelDesired { ddx: Some(vec![f64::NEG_INFINITY]), ..Default::default() }),
            &h
        ),
        "levels[3].ddx = [-inf]: -inf is not a finite number"
    );
}

/// A hold with a different value in every row, so a value in the wrong row shows.
fn marked_hold<const N: usize>() -> Desired<N> {
    let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.2, 0.3));
    Desired {
        x: SVector::from_fn(|r, _| 10.0 + r as f64),
        orientation: [q; N],
        dx: SVector::from_fn(|r, _| 20.0 + r as f64),
        ddx: SVector::from_fn(|r, _| 30.0 + r as f64),
    }
}

#[test]
fn resolve_puts_values_at_their_offsets() {
    let h = shipped_lwr();
    let hold = marked_hold::<7>();
    let desired = DesiredConfig::from_json(
        r#"{"levels": [
            {"x": [0.48, -0.30, 0.41], "dx": [0.1, 0.2, 0.3], "ddx": [1.0, 2.0, 3.0]},
            {"x": [0.0, 1.0, 0.0, 0.0], "dx": [0.4, 0.5, 0.6]},
            {"dx": [0.7], "ddx": [7.0]}
        ]}"#,
    )
    .unwrap()
    .resolve(&h, &hold)
    .unwrap();
    // Level 1, rows 0..3.
    assert_eq!(desired.x.fixed_rows::<3>(0), Vector3::new(0.48, -0.30, 0.41));
    assert_eq!(desired.dx.fixed_rows::<3>(0), Vector3::new(0.1, 0.2, 0.3));
    assert_eq!(desired.ddx.fixed_rows::<3>(0), Vector3::new(1.0, 2.0, 3.0));
    // Level 2: the quaternion by level index, the angular velocity in rows 3..6, the
    // position rows untouched, the missing ddx held.
    let half_turn_about_x = UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::PI);
    assert!(desired.orientation[1].angle_to(&half_turn_about_x) < 1e-12);
    assert_eq!(desired.orientation[1].w, 0.0);
    assert_eq!(desired.orientation[1].i, 1.0);
    assert_eq!(desired.orientation[0], hold.orientation[0]);
    assert_eq!(desired.orientation[2], hold.orientation[2]);
    assert_eq!(desired.x.fixed_rows::<3>(3), hold.x.fixed_rows::<3>(3));
    assert_eq!(desired.dx.fixed_rows::<3>(3), Vector3::new(0.4, 0.5, 0.6));
    assert_eq!(desired.ddx.fixed_rows::<3>(3), hold.ddx.fixed_rows::<3>(3));
    // Level 3, row 6: the missing x keeps the hold value.
    assert_eq!(desired.x[6], hold.x[6]);
    assert_eq!(desired.dx[6], 0.7);
    assert_eq!(desired.ddx[6], 7.0);

    // All-empty entries give the hold back.
    let held = DesiredConfig::from_json(r#"{"levels": [{}, {}, {}]}"#)
        .unwrap()
        .resolve(&h, &hold)
        .unwrap();
    assert_eq!(held, hold);
}

#[test]
fn resolve_normalises_a_nearly_unit_quaternion() {
    let h = shipped_lwr();
    let desired =
        DesiredConfig::from_json(r#"{"levels": [{}, {"x": [1.0000004, 0.0, 0.0, 0.0]}, {}]}"#)
            .unwrap()
            .resolve(&h, &marked_hold())
            .unwrap();
    assert_eq!(desired.orientation[1], UnitQuaternion::identity());
}

#[test]
fn resolve_on_the_planar_robot_fills_planar_and_joint_rows() {
    let (model, h) = load_shipped::<6>("config/hierarchy-planar6-sim1.toml");
    let mut controller = Controller::new(model, h.clone(), Law::default());
    let q = SVector::<f64, 6>::from_column_slice(&[0.1, 0.4, -0.3, 0.5, 0.2, -0.1]);
    let hold = controller.hold(&q);
    let desired = DesiredConfig::from_json(
        r#"{"levels": [{"x": [1.2, 0.8]}, {"x": [0.25], "dx": [0.5]}, {}, {"x": [0.3]}, {"ddx": [-1.0]}]}"#,
    )
    .unwrap()
    .resolve(&h, &hold)
    .unwrap();
    assert_eq!(desired.x[0], 1.2);
    assert_eq!(desired.x[1], 0.8);
    assert_eq!(desired.x[2], 0.25);
    assert_eq!(desired.dx[2], 0.5);
    assert_eq!(desired.x[3], hold.x[3]); // joint 3 held where it is
    assert_eq!(desired.x[3], q[2]);
    assert_eq!(desired.x[4], 0.3);
    assert_eq!(desired.x[5], hold.x[5]);
    assert_eq!(desired.ddx[5], -1.0);
    assert_eq!(desired.orientation, hold.orientation);
    // A planar-orientation level takes one angle, not a quaternion.
    let err =
        DesiredConfig::from_json(r#"{"levels": [{}, {"x": [1.0, 0.0, 0.0, 0.0]}, {}, {}, {}]}"#)
            .unwrap()
            .resolve(&h, &hold)
            .unwrap_err();
    assert_eq!(
        err.to_string(),
        "levels[2].x = [1.0, 0.0, 0.0, 0.0]: level 2 (tcp about z) needs 1 values"
    );
}

#[test]
fn hold_of_the_lwr_at_the_start_pose_resolves_to_itself() {
    let model = lwr();
    let h = shipped_lwr();
    let mut controller = Controller::new(model, h.clone(), Law::default());
    let hold = controller.hold(&SVector::from(Q0));
    let desired =
        DesiredConfig { levels: vec![LevelDesired::default(); 3] }.resolve(&h, &hold).unwrap();
    assert_eq!(desired, hold);
    assert_eq!(desired.x[6], Q0[0]);
}

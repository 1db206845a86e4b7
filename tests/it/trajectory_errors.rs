//! Every validation error of an upload, on the LWR's three-level hierarchy (translation,
//! orientation, joint 1): its code, the field at fault (1-based indices) and a message that
//! names the values.

use lwrd::control::{Desired, Hierarchy};
use lwrd::model::Model;
use lwrd::trajectory::{Plan, TrajectoryError, TrajectoryLimits, Upload};

fn lwr() -> (Hierarchy<7>, Model<7>, Desired<7>) {
    crate::common::lwr_hierarchy()
}

/// A per-level upload with these three levels.
fn levels(l1: &str, l2: &str, l3: &str) -> String {
    format!(r#"{{"version": 1, "levels": [{l1}, {l2}, {l3}]}}"#)
}

const P0: &str = r#"{"t": 0, "x": [0.48, -0.30, 0.41]}"#;
const HOLD: &str = r#"{"hold": true}"#;

fn translation(waypoints: &[&str]) -> String {
    format!(r#"{{"waypoints": [{}]}}"#, waypoints.join(", "))
}

/// The error of parsing and building `text` with `limits`.
fn error_with(text: &str, limits: &TrajectoryLimits) -> TrajectoryError {
    let (hierarchy, model, _) = lwr();
    let result = Upload::from_json(text, limits)
        .and_then(|upload| Plan::build(&upload, &hierarchy, &model, limits));
    match result {
        Ok(_) => panic!("{text} was accepted"),
        Err(e) => e,
    }
}

fn error(text: &str) -> TrajectoryError {
    error_with(text, &TrajectoryLimits::default())
}

/// Code, field and the values the message must contain.
fn assert_error(e: &TrajectoryError, code: &str, field: Option<&str>, values: &[&str]) {
    assert_eq!(e.code(), code, "{e}");
    assert_eq!(e.field(), field, "{e}");
    let message = e.to_string();
    for v in values {
        assert!(message.contains(v), "{message:?} does not name {v:?}");
    }
}

#[test]
fn a_valid_upload_builds() {
    let (hierarchy, model, _) = lwr();
    let limits = TrajectoryLimits::default();
    let text = levels(&translation(&[P0]), HOLD, HOLD);
    let upload = Upload::from_json(&text, &limits).unwrap();
    assert!(Plan::build(&upload, &hierarchy, &model, &limits).is_ok());
}

#[test]
fn too_large() {
    let limits = TrajectoryLimits { max_bytes: 10, ..Default::default() };
    let text = levels(&translation(&[P0]), HOLD, HOLD);
    let e = error_with(&text, &limits);
    assert_error(&e, "too_large", None, &[&text.len().to_string(), "10", "max_bytes"]);
}

#[test]
fn invalid_json_names_the_unknown_field_with_line_and_column() {
    let text = "{\"version\": 1, \"levels\": [\n  {\"waypoints\": [{\"t\": 0, \"x\": [0.5], \"speed\": 2}]}]}";
    let e = error(text);
    assert_error(&e, "invalid_json", None, &["unknown field `speed`", "line 2 column"]);
    assert!(matches!(e, TrajectoryError::Json { line: 2, .. }));
    let e = error(r#"{"levels": []}"#);
    assert_error(&e, "invalid_json", None, &["missing field `version`"]);
    let e = error(r#"{"version": 1, "levels": [{"waypoints": [{"t": "soon", "x": []}]}]}"#);
    assert_error(&e, "invalid_json", None, &["invalid type", "soon"]);
}

#[test]
fn invalid_csv() {
    let limits = TrajectoryLimits::default();
    let e = Upload::from_csv("0,1,2,3\n", 7, &limits).unwrap_err();
    assert_error(&e, "invalid_csv", None, &["line 1: ", "4 columns", "8 (t, q1..q7)"]);
    let e = Upload::from_csv("0,1,2,3,4,5,6,7\n1,1,2,x3,4,5,6,7\n", 7, &limits).unwrap_err();
    assert_error(&e, "invalid_csv", None, &["line 2, column q3: \"x3\" is not a number"]);
    let e = Upload::from_csv("t,q1,q2,q3,q4,q5,q6,qq7\n", 7, &limits).unwrap_err();
    assert_error(&e, "invalid_csv", None, &["line 1, column q7: ", "\"qq7\"", "expected \"q7\""]);
    let e = Upload::from_csv("0,1,2,3,4,5,6,7\n1,1,2,3,4,5,6,7,0,0,0,0,0,0,0\n", 7, &limits)
        .unwrap_err();
    assert_error(&e, "invalid_csv", None, &["line 2: ", "15 columns", "above have 8"]);
}

/// The CSV lines of `rows` (each a line, as an editor numbers them) as an upload.
fn csv(rows: &[&str]) -> Upload {
    let text = rows.iter().map(|r| format!("{r}\n")).collect::<String>();
    Upload::from_csv(&text, 7, &TrajectoryLimits::default()).unwrap()
}

/// The error of building the CSV lines `rows` with `limits`.
fn csv_error_with(rows: &[&str], limits: &TrajectoryLimits) -> TrajectoryError {
    let (hierarchy, model, _) = lwr();
    match Plan::build(&csv(rows), &hierarchy, &model, limits) {
        Ok(_) => panic!("{rows:?} was accepted"),
        Err(e) => e,
    }
}

fn csv_error(rows: &[&str]) -> TrajectoryError {
    csv_error_with(rows, &TrajectoryLimits::default())
}

/// The start pose q0, as the CSV's q1..q7.
const Q0: &str = "-0.7,-0.554,0.22,1.45,-0.24,-1.1,0.4";

#[test]
fn csv_lines_count_every_line_as_an_editor_does() {
    let limits = TrajectoryLimits::default();
    let text =
        format!("# a comment\r\nt,q1,q2,q3,q4,q5,q6,q7\r\n\r\n0,{Q0}\r\n# another\n\n2,{Q0}");
    let Upload::Joints(upload) = Upload::from_csv(&text, 7, &limits).unwrap() else { panic!() };
    assert_eq!(upload.lines, Some(vec![4, 7]));
    // A cell that is not a number, after comment and blank lines.
    let text = format!("# a comment\n\nt,q1,q2,q3,q4,q5,q6,q7\n#\n0,{Q0}\n1,1,2,x3,4,5,6,7\n");
    let e = Upload::from_csv(&text, 7, &limits).unwrap_err();
    assert_error(&e, "invalid_csv", None, &["line 6, column q3: \"x3\" is not a number"]);
    assert!(matches!(e, TrajectoryError::Csv { line: 6, .. }), "{e:?}");
    // The shipped example: three comment lines and the header before its first point.
    let text =
        std::fs::read_to_string(crate::common::repo_path("config/trajectory-joints.csv")).unwrap();
    let Upload::Joints(upload) = Upload::from_csv(&text, 7, &limits).unwrap() else { panic!() };
    assert_eq!(upload.lines, Some(vec![5, 6, 7, 8]));
}

#[test]
fn csv_values_are_named_by_line_and_column() {
    let header = "t,q1,q2,q3,q4,q5,q6,q7";
    let (p0, p1) = (format!("0.0,{Q0}"), format!("1.0,{Q0}"));
    // Not finite: line 5 is the file's fifth line (a comment, the header, a blank line).
    let nan = "2.0,-0.7,-0.554,0.22,nan,-0.24,-1.1,0.4";
    let e = csv_error(&["# q0 and back", header, "", &p0, nan]);
    assert_error(&e, "not_finite", Some("line 5, column q4"), &["line 5, column q4 = NaN"]);
    let e = csv_error(&[header, &p0, &format!("inf,{Q0}")]);
    assert_error(&e, "not_finite", Some("line 3, column t"), &["= inf"]);
    // Out of its joint's limits.
    let far = "1.0,-0.7,2.5,0.22,1.45,-0.24,-1.1,0.4";
    let e = csv_error(&[header, &p0, "# far", far]);
    assert_error(
        &e,
        "joint_limit",
        Some("line 4, column q2"),
        &["line 4, column q2: joint lwr_a2_joint at 2.5 rad"],
    );
    // Times not increasing; too late.
    let e = csv_error(&[header, &p0, &p1, &p1]);
    assert_error(&e, "invalid_time", Some("line 4, column t"), &["= 1 s", "previous time 1 s"]);
    let e = csv_error(&[header, &p0, &format!("4000,{Q0}")]);
    assert_error(&e, "too_long", Some("line 3, column t"), &["4000 s", "max_duration"]);
    // A moving boundary: the columns of the rates.
    let zeros = "0,0,0,0,0,0,0";
    let e = csv_error(&[&format!("0.0,{Q0},0,0,0.1,0,0,0,0"), &format!("1.0,{Q0},{zeros}")]);
    assert_error(
        &e,
        "moving_boundary",
        Some("line 1, columns qd1..qd7"),
        &["[0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0]"],
    );
    // No points: the CSV is named.
    let e = csv_error(&["# nothing", header]);
    assert_error(&e, "no_waypoints", Some("the CSV"), &["the CSV is empty"]);
    let limits = TrajectoryLimits { max_waypoints: 1, ..Default::default() };
    let e = csv_error_with(&[header, &p0, &p1], &limits);
    assert_error(&e, "too_many_waypoints", Some("the CSV"), &["2 entries", "max_waypoints"]);
}

#[test]
fn csv_bounds_between_points_name_the_lines_around() {
    let mut limits = TrajectoryLimits::default();
    limits.joints.acceleration = 100.0;
    let header = "t,q1,q2,q3,q4,q5,q6,q7";
    let p0 = format!("0.0,{Q0}");
    let p1 = format!("1.0,{Q0}");
    // q7 from 0.4 to 1.4 rad in 1 s: above lwr_a6_joint's speed bound halfway.
    let fast = "2.0,-0.7,-0.554,0.22,1.45,-0.24,-1.1,1.4";
    let e = csv_error_with(&[header, &p0, "# then fast", &p1, fast], &limits);
    assert_error(
        &e,
        "velocity_limit",
        Some("between lines 4 and 5"),
        &["between lines 4 and 5: joint lwr_a6_joint moves at", "t = 1."],
    );
    // Passing a joint limit between two points within it.
    let (q, rest) = ("-0.554,0.22,1.45,-0.24,-1.1,0.4", "0,0,0,0,0,0");
    let e = csv_error(&[
        &format!("0,2.5,{q},0,{rest}"),
        &format!("2,2.95,{q},0.3,{rest}"),
        &format!("4,2.5,{q},0,{rest}"),
    ]);
    assert_error(&e, "joint_limit", Some("between lines 2 and 3"), &["lwr_a1_joint", "t = 2."]);
    // A level's bound after the mapping onto the hierarchy (the TCP's speed, 1 cm/s at most
    // here, while joint 1 turns by 0.1 rad in 1 s).
    let mut limits = TrajectoryLimits::default();
    limits.translation.velocity = 0.01;
    let turned = "2.0,-0.6,-0.554,0.22,1.45,-0.24,-1.1,0.4";
    let e = csv_error_with(&[header, &p0, &p1, turned], &limits);
    assert_error(
        &e,
        "velocity_limit",
        Some("between lines 3 and 4"),
        &["between lines 3 and 4: level 1 (tcp translation) moves at"],
    );
    // The JSON form keeps its fields.
    let e = error(&format!(
        r#"{{"version": 1, "points": [{{"t": 0, "q": [{Q0}]}}, {{"t": 1, "q": [{Q0}]}}, {{"t": 2, "q": [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 1.4]}}]}}"#
    ));
    assert_eq!(e.field(), Some("points"), "{e}");
}

#[test]
fn unsupported_version() {
    let e = error(r#"{"version": 2, "levels": []}"#);
    assert_error(&e, "unsupported_version", Some("version"), &["version = 2", "1"]);
}

#[test]
fn invalid_form() {
    let e = error(r#"{"version": 1, "levels": [], "points": []}"#);
    assert_error(&e, "invalid_form", Some("points"), &["both levels and points"]);
    let e = error(r#"{"version": 1}"#);
    assert_error(&e, "invalid_form", Some("levels"), &["neither"]);
    let e = error(r#"{"version": 1, "levels": [], "joint_names": ["a"]}"#);
    assert_error(&e, "invalid_form", Some("joint_names"), &["joint-space form"]);
}

#[test]
fn invalid_level() {
    let e = error(&levels(&translation(&[P0]), r#"{"hold": false}"#, HOLD));
    assert_error(&e, "invalid_level", Some("levels[2]"), &["\"hold\": false"]);
    let both = format!(r#"{{"hold": true, "waypoints": [{P0}]}}"#);
    let e = error(&levels(&translation(&[P0]), HOLD, &both));
    assert_error(&e, "invalid_level", Some("levels[3]"), &["both hold and waypoints"]);
    let e = error(&levels("{}", HOLD, HOLD));
    assert_error(&e, "invalid_level", Some("levels[1]"), &["neither"]);
}

#[test]
fn level_count() {
    let e = error(&format!(r#"{{"version": 1, "levels": [{HOLD}, {HOLD}]}}"#));
    assert_error(&e, "level_count", Some("levels"), &["2 levels", "has 3", "3 joint 1"]);
}

#[test]
fn no_waypoints() {
    let e = error(&levels(HOLD, r#"{"waypoints": []}"#, HOLD));
    assert_error(&e, "no_waypoints", Some("levels[2].waypoints"), &["empty"]);
    let e = error(r#"{"version": 1, "points": []}"#);
    assert_error(&e, "no_waypoints", Some("points"), &["empty"]);
}

#[test]
fn too_many_waypoints() {
    let limits = TrajectoryLimits { max_waypoints: 2, ..Default::default() };
    let w = r#"{"t": 0, "x": [-0.7]}, {"t": 1, "x": [-0.7]}, {"t": 2, "x": [-0.7]}"#;
    let e = error_with(&levels(HOLD, HOLD, &format!(r#"{{"waypoints": [{w}]}}"#)), &limits);
    assert_error(&e, "too_many_waypoints", Some("levels[3].waypoints"), &["3 entries", "2"]);
}

#[test]
fn too_many_segments() {
    let limits = TrajectoryLimits { max_segments: 2, ..Default::default() };
    let p1 = r#"{"t": 1, "x": [0.48, -0.30, 0.41]}"#;
    let p2 = r#"{"t": 2, "x": [0.48, -0.30, 0.41]}"#;
    let j = r#"{"waypoints": [{"t": 0, "x": [-0.7]}, {"t": 3, "x": [-0.7]}]}"#;
    let e = error_with(&levels(&translation(&[P0, p1, p2]), HOLD, j), &limits);
    assert_error(&e, "too_many_segments", None, &["3 segments", "at most 2", "max_segments"]);
}

#[test]
fn not_finite() {
    // Possible in CSV only (JSON has no NaN); the field is the CSV's cell.
    let e = csv_error(&["0,-0.7,-0.554,nan,1.45,-0.24,-1.1,0.4"]);
    assert_error(&e, "not_finite", Some("line 1, column q3"), &["NaN"]);
    let e = csv_error(&["inf,-0.7,-0.554,0.2,1.45,-0.24,-1.1,0.4"]);
    assert_error(&e, "not_finite", Some("line 1, column t"), &["inf"]);
}

#[test]
fn wrong_length() {
    let e = error(&levels(&translation(&[r#"{"t": 0, "x": [0.48, -0.30]}"#]), HOLD, HOLD));
    assert_error(
        &e,
        "wrong_length",
        Some("levels[1].waypoints[1].x"),
        &["2 values", "3 expected", "level 1 (tcp translation)"],
    );
    let w = r#"{"t": 0, "x": [1, 0, 0, 0], "dx": [0, 0, 0, 0]}"#;
    let e = error(&levels(HOLD, &translation(&[w]), HOLD));
    assert_error(
        &e,
        "wrong_length",
        Some("levels[2].waypoints[1].dx"),
        &["4 values", "3 expected"],
    );
    let e = error(r#"{"version": 1, "points": [{"t": 0, "q": [0, 0, 0]}]}"#);
    assert_error(&e, "wrong_length", Some("points[1].q"), &["3 values", "7 expected"]);
}

#[test]
fn invalid_time() {
    let later =
        [P0, r#"{"t": 1, "x": [0.48, -0.30, 0.41]}"#, r#"{"t": 1, "x": [0.48, -0.30, 0.41]}"#];
    let e = error(&levels(&translation(&later), HOLD, HOLD));
    assert_error(
        &e,
        "invalid_time",
        Some("levels[1].waypoints[3].t"),
        &["= 1 s", "previous time 1 s"],
    );
    let e = error(&levels(&translation(&[r#"{"t": -0.5, "x": [0.48, -0.30, 0.41]}"#]), HOLD, HOLD));
    assert_error(&e, "invalid_time", Some("levels[1].waypoints[1].t"), &["-0.5 s", "≥ 0"]);
}

#[test]
fn not_unit_quaternion() {
    let w = r#"{"t": 0, "x": [1.1, 0, 0, 0]}"#;
    let e = error(&levels(HOLD, &translation(&[w]), HOLD));
    assert_error(
        &e,
        "not_unit_quaternion",
        Some("levels[2].waypoints[1].x"),
        &["norm 1.1", "[1.1, 0.0, 0.0, 0.0]"],
    );
    // Within 1e-6 is accepted (and normalised).
    let w = r#"{"t": 0, "x": [1.0000005, 0, 0, 0]}"#;
    let (hierarchy, model, _) = lwr();
    let limits = TrajectoryLimits::default();
    let upload = Upload::from_json(&levels(HOLD, &translation(&[w]), HOLD), &limits).unwrap();
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &limits).unwrap();
    assert!((plan.at(0.0).orientation[1].quaternion().norm() - 1.0).abs() < 1e-15);
}

#[test]
fn joint_limit_at_a_waypoint_and_between() {
    let e = error(&levels(HOLD, HOLD, r#"{"waypoints": [{"t": 0, "x": [3.0]}]}"#));
    assert_error(
        &e,
        "joint_limit",
        Some("levels[3].waypoints[1].x[1]"),
        &["lwr_a1_joint", "3 rad", "2.96705972839036"],
    );
    // Within the limits at every waypoint, but moving on past 2.95 rad at 0.3 rad/s.
    let j = r#"{"waypoints": [{"t": 0, "x": [2.5]}, {"t": 2, "x": [2.95], "dx": [0.3]}, {"t": 4, "x": [2.5]}]}"#;
    let e = error(&levels(HOLD, HOLD, j));
    assert_error(&e, "joint_limit", Some("levels[3]"), &["lwr_a1_joint", "t = 2."]);
    let q = r#"[2.5, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4]"#;
    let q1 = r#"[2.95, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4]"#;
    let text = format!(
        r#"{{"version": 1, "points": [{{"t": 0, "q": {q}}}, {{"t": 2, "q": {q1}, "qd": [0.3, 0, 0, 0, 0, 0, 0]}}, {{"t": 4, "q": {q}}}]}}"#
    );
    let e = error(&text);
    assert_error(&e, "joint_limit", Some("points"), &["lwr_a1_joint", "t = 2."]);
    let e = error(r#"{"version": 1, "points": [{"t": 0, "q": [0, 2.5, 0, 0, 0, 0, 0]}]}"#);
    assert_error(&e, "joint_limit", Some("points[1].q[2]"), &["lwr_a2_joint", "2.5 rad"]);
}

#[test]
fn moving_boundary() {
    let last = r#"{"t": 1, "x": [0.48, -0.30, 0.41], "dx": [0.1, 0, 0]}"#;
    let e = error(&levels(&translation(&[P0, last]), HOLD, HOLD));
    assert_error(
        &e,
        "moving_boundary",
        Some("levels[1].waypoints[2].dx"),
        &["[0.1, 0.0, 0.0]", "at rest"],
    );
    let first = r#"{"t": 0, "q": [0, 0, 0, 0, 0, 0, 0], "qdd": [0, 0, 1, 0, 0, 0, 0]}"#;
    let e = error(&format!(r#"{{"version": 1, "points": [{first}]}}"#));
    assert_error(&e, "moving_boundary", Some("points[1].qdd"), &["1.0"]);
}

#[test]
fn invalid_joint_name() {
    let names = r#"["lwr_a1_joint", "lwr_a2_joint", "lwr_a9_joint", "lwr_a3_joint", "lwr_a4_joint", "lwr_a5_joint", "lwr_a6_joint"]"#;
    let text = format!(
        r#"{{"version": 1, "joint_names": {names}, "points": [{{"t": 0, "q": [0, 0, 0, 0, 0, 0, 0]}}]}}"#
    );
    let e = error(&text);
    assert_error(
        &e,
        "invalid_joint_name",
        Some("joint_names[3]"),
        &["\"lwr_a9_joint\"", "lwr_e1_joint"],
    );
    let names = r#"["lwr_a1_joint", "lwr_a2_joint", "lwr_a1_joint", "lwr_a3_joint", "lwr_a4_joint", "lwr_a5_joint", "lwr_a6_joint"]"#;
    let text = format!(
        r#"{{"version": 1, "joint_names": {names}, "points": [{{"t": 0, "q": [0, 0, 0, 0, 0, 0, 0]}}]}}"#
    );
    let e = error(&text);
    assert_error(&e, "invalid_joint_name", Some("joint_names[3]"), &["\"lwr_a1_joint\"", "twice"]);
    let e = error(
        r#"{"version": 1, "joint_names": ["lwr_a1_joint"], "points": [{"t": 0, "q": [0, 0, 0, 0, 0, 0, 0]}]}"#,
    );
    assert_error(&e, "wrong_length", Some("joint_names"), &["1 values", "7 expected"]);
}

#[test]
fn velocity_limit() {
    // High acceleration bounds: the speed is what is exceeded.
    let mut limits = TrajectoryLimits::default();
    limits.translation.acceleration = 100.0;
    limits.joints.acceleration = 100.0;
    let error = |text: &str| error_with(text, &limits);
    // 0.5 m along x in 1 s: a quintic peaks at 1.875 × 0.5 m/s = 0.9375 m/s at 0.5 s.
    let far = r#"{"t": 1, "x": [0.98, -0.30, 0.41]}"#;
    let e = error(&levels(&translation(&[P0, far]), HOLD, HOLD));
    assert_error(
        &e,
        "velocity_limit",
        Some("levels[1]"),
        &["level 1 (tcp translation)", "0.5 m/s", "t = 0."],
    );
    let j = r#"{"waypoints": [{"t": 0, "x": [-0.7]}, {"t": 1, "x": [0.3]}]}"#;
    let e = error(&levels(HOLD, HOLD, j));
    assert_error(
        &e,
        "velocity_limit",
        Some("levels[3]"),
        &["joint lwr_a1_joint of level 3", "0.95993108859688"],
    );
    let q = "[-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4]";
    let q1 = "[-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 1.4]";
    let e = error(&format!(
        r#"{{"version": 1, "points": [{{"t": 0, "q": {q}}}, {{"t": 1, "q": {q1}}}]}}"#
    ));
    assert_error(&e, "velocity_limit", Some("points"), &["joint lwr_a6_joint", "rad/s"]);
}

#[test]
fn acceleration_limit() {
    let mut limits = TrajectoryLimits::default();
    limits.translation.acceleration = 0.1;
    // 0.1 m in 1 s: at most 0.19 m/s, but 0.58 m/s² at τ = 0.21.
    let near = r#"{"t": 1, "x": [0.58, -0.30, 0.41]}"#;
    let e = error_with(&levels(&translation(&[P0, near]), HOLD, HOLD), &limits);
    assert_error(
        &e,
        "acceleration_limit",
        Some("levels[1]"),
        &["level 1 (tcp translation)", "0.1 m/s²"],
    );
}

#[test]
fn start_deviation() {
    let (hierarchy, model, hold) = lwr();
    let limits = TrajectoryLimits::default();
    let p = format!(r#"{{"t": 0, "x": [{}, {}, {}]}}"#, hold.x[0] + 0.05, hold.x[1], hold.x[2]);
    let upload = Upload::from_json(&levels(&translation(&[&p]), HOLD, HOLD), &limits).unwrap();
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &limits).unwrap();
    let d = plan.start_deviation(&hold);
    assert!((d[0] - 0.05).abs() < 1e-12 && d[1] == 0.0 && d[2] == 0.0, "{d:?}");
    let e = plan.begin(&hold).unwrap_err();
    assert_error(
        &e,
        "start_deviation",
        Some("levels[1]"),
        &["tcp translation", "0.04999", "0.01 m", "translation.start_tolerance"],
    );
    // The approach gets there; hold levels take the current values.
    let (approach, _) = plan.with_approach(&hold, 1.0).unwrap();
    assert!(approach.begin(&hold).is_ok());
    assert_eq!(approach.at(0.5).orientation[1], hold.orientation[1]);
}

#[test]
fn invalid_approach_changes_nothing() {
    let (hierarchy, model, hold) = lwr();
    let limits = TrajectoryLimits::default();
    let upload = Upload::from_json(&levels(&translation(&[P0]), HOLD, HOLD), &limits).unwrap();
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &limits).unwrap();
    for seconds in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = plan.with_approach(&hold, seconds).unwrap_err();
        assert_error(&e, "invalid_approach", None, &[&format!("{seconds} s")]);
    }
    // Too fast an approach: the bounds are checked again.
    let e = plan.with_approach(&hold, 0.01).unwrap_err();
    assert_eq!(e.code(), "acceleration_limit", "{e}");
    assert_eq!(plan.duration(), 0.0);
    assert_eq!(plan.at(0.0).x[0], 0.48);
}

#[test]
fn invalid_limits() {
    let mut limits = TrajectoryLimits::default();
    limits.translation.velocity = -1.0;
    let e = error_with(&levels(HOLD, HOLD, HOLD), &limits);
    assert_error(
        &e,
        "invalid_limits",
        Some("trajectory.translation.velocity"),
        &["-1", "positive"],
    );
    let limits = TrajectoryLimits { sample_period: 0.0, ..Default::default() };
    assert_error(
        &limits.validate().unwrap_err(),
        "invalid_limits",
        Some("trajectory.sample_period"),
        &["0"],
    );
    // From TOML: a partial table keeps the other defaults; unknown keys are refused.
    let limits: TrajectoryLimits = toml::from_str("max_waypoints = 5\n[joints]\nvelocity_fraction = 0.25\nacceleration = 2.0\nstart_tolerance = 0.01\n").unwrap();
    assert_eq!(limits.max_waypoints, 5);
    assert_eq!(limits.joints.velocity_fraction, 0.25);
    assert_eq!(limits.translation, TrajectoryLimits::default().translation);
    assert!(toml::from_str::<TrajectoryLimits>("max_waypoint = 5\n").is_err());
}

#[test]
fn too_long() {
    let late = r#"{"t": 4000, "x": [0.48, -0.30, 0.41]}"#;
    let e = error(&levels(&translation(&[P0, late]), HOLD, HOLD));
    assert_error(
        &e,
        "too_long",
        Some("levels[1].waypoints[2].t"),
        &["4000 s", "3600 s", "max_duration"],
    );
}

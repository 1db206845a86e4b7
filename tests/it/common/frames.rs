//! Foxglove `FrameTransforms` read back (from a recording or the live view) as poses.

use nalgebra::{IsometryMatrix3, Quaternion, Translation3, UnitQuaternion};
use serde_json::Value;

/// The pose a transform carries (its translation and unit quaternion).
pub fn pose_of(t: &Value) -> IsometryMatrix3<f64> {
    let (p, r) = (&t["translation"], &t["rotation"]);
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        f(r, "w"),
        f(r, "x"),
        f(r, "y"),
        f(r, "z"),
    ));
    IsometryMatrix3::from_parts(
        Translation3::new(f(p, "x"), f(p, "y"), f(p, "z")),
        q.to_rotation_matrix(),
    )
}

/// The pose of `frame` in the root, composed along the transforms' tree.
pub fn compose(transforms: &[Value], frame: &str) -> IsometryMatrix3<f64> {
    let mut pose = IsometryMatrix3::identity();
    let mut child = frame.to_owned();
    while let Some(t) = transforms.iter().find(|t| t["child_frame_id"] == child.as_str()) {
        pose = pose_of(t) * pose;
        child = t["parent_frame_id"].as_str().unwrap().to_owned();
    }
    assert_eq!(child, "lwr_base_link", "{frame} reaches the root");
    pose
}

//! The Foxglove layout shipped in `docs/foxglove/lwrd.json`: every topic and message path
//! it references exists in the schemas the daemon publishes (the recorder's and the live
//! view's channels), every panel is placed, and the torque plots' y ranges are the
//! session's torque limits of `config/lwrd.toml`.

use crate::common::repo_path;
use lwrd::record::Topic;
use serde_json::Value;

fn layout() -> Value {
    serde_json::from_str(&std::fs::read_to_string(repo_path("docs/foxglove/lwrd.json")).unwrap())
        .unwrap()
}

/// The schema of the field `path` (`/topic.a.b[2].c`) points at, or why it does not exist.
fn field(path: &str) -> Result<Value, String> {
    let (topic, rest) = path.split_once('.').unwrap_or((path, ""));
    let topic = Topic::from_name(topic).ok_or(format!("{path}: no topic {topic}"))?;
    let mut schema = topic.schema();
    for segment in rest.split('.').filter(|s| !s.is_empty()) {
        let (name, index) = match segment.split_once('[') {
            Some((name, index)) => (name, Some(index.trim_end_matches(']'))),
            None => (segment, None),
        };
        schema = schema["properties"]
            .get(name)
            .cloned()
            .ok_or(format!("{path}: no field {name} in {}", topic.schema_name()))?;
        if let Some(index) = index {
            index.parse::<usize>().map_err(|_| format!("{path}: index {index}"))?;
            schema =
                schema.get("items").cloned().ok_or(format!("{path}: {name} is not an array"))?;
        }
    }
    Ok(schema)
}

/// Every string under a `value` or `topicPath` key, and every key of `topics`.
fn paths(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x) {
                    ("value" | "topicPath" | "topic", Value::String(s)) if !s.is_empty() => {
                        out.push(s.clone())
                    }
                    ("topics", Value::Object(t)) => out.extend(t.keys().cloned()),
                    _ => paths(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| paths(x, out)),
        _ => {}
    }
}

#[test]
fn every_path_of_the_layout_exists_in_the_published_schemas() {
    let layout = layout();
    let mut found = Vec::new();
    paths(&layout["configById"], &mut found);
    assert!(found.len() > 20, "{found:?}");
    let missing: Vec<String> = found.iter().filter_map(|p| field(p).err()).collect();
    assert!(missing.is_empty(), "{missing:?}");
    // And a path that is not there is caught.
    assert!(field("/task.levels[0].no_such_field").is_err());
    assert!(field("/joint_state.q.x").is_err());
    assert!(field("/no_such_topic").is_err());
}

#[test]
fn every_panel_is_placed_once_and_the_3d_view_draws_the_arm() {
    let layout = layout();
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(m) => {
                leaves(&m["first"], out);
                leaves(&m["second"], out);
            }
            _ => panic!("a layout node is a panel id or a split: {v}"),
        }
    }
    let mut placed = Vec::new();
    leaves(&layout["layout"], &mut placed);
    let mut configured: Vec<String> =
        layout["configById"].as_object().unwrap().keys().cloned().collect();
    placed.sort();
    configured.sort();
    assert_eq!(placed, configured);
    let three_d = &layout["configById"]["3D!arm"];
    let root = crate::common::shipped_info().arm.unwrap().root().to_owned();
    assert_eq!(three_d["followTf"], root.as_str());
    assert_eq!(three_d["layers"]["urdf"]["topic"], Topic::RobotDescription.name());
    assert!(three_d["topics"].get(Topic::Scene.name()).is_some());
}

#[test]
fn the_torque_plots_span_the_session_torque_limits() {
    let layout = layout();
    let info = crate::common::shipped_info();
    let mut joints_seen = Vec::new();
    for (id, panel) in layout["configById"].as_object().unwrap() {
        let Some(paths) = panel["paths"].as_array() else { continue };
        let torques: Vec<usize> = paths
            .iter()
            .filter_map(|p| p["value"].as_str()?.strip_prefix("/joint_state.tau_commanded["))
            .map(|i| i.trim_end_matches(']').parse().unwrap())
            .collect();
        if torques.is_empty() {
            continue;
        }
        for &j in &torques {
            let limit = info.torque_limit[j];
            assert!(
                (panel["maxYValue"].as_f64().unwrap() - limit).abs() < 1e-9,
                "{id}: joint {}",
                j + 1
            );
            assert!(
                (panel["minYValue"].as_f64().unwrap() + limit).abs() < 1e-9,
                "{id}: joint {}",
                j + 1
            );
        }
        joints_seen.extend(torques);
    }
    joints_seen.sort();
    assert_eq!(joints_seen, (0..7).collect::<Vec<_>>(), "every joint's torque plotted once");
}

//! The live view: a WebSocket client speaking the Foxglove protocol (`foxglove.sdk.v1`)
//! against the daemon behind its socket and the simulated KRC in lockstep. It receives the
//! advertised channels with the recorder's schemas, every message valid against its
//! schema, the cycle channels and `/tf` at their configured rates (robot time), `/tf`'s TCP
//! equal to the model's forward kinematics at the `q` of the same record; and a viewer
//! that connects, subscribes and never reads leaves the hub answering, no record dropped by
//! the RT ring, and the other viewer receiving.

use crate::common::frames::compose;
use crate::common::repo_path;
use crate::common::rig::{Rig, wait_state};
use futures_util::{SinkExt, StreamExt};
use lwrd::app::config::Config;
use lwrd::live::{LiveConfig, LiveServer, TOPICS};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(url: &str) -> Socket {
    let mut request = url.into_client_request().unwrap();
    request.headers_mut().insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (socket, response) = tokio_tungstenite::connect_async(request).await.unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.sdk.v1");
    socket
}

/// Reads until every live topic is advertised; channel id → (topic, schema).
async fn advertised(socket: &mut Socket) -> BTreeMap<u64, (String, Value)> {
    let mut channels = BTreeMap::new();
    while channels.len() < TOPICS.len() {
        let message = tokio::time::timeout(Duration::from_secs(30), socket.next())
            .await
            .expect("advertise within 30 s")
            .unwrap()
            .unwrap();
        let Message::Text(text) = message else { continue };
        let v: Value = serde_json::from_str(&text).unwrap();
        if v["op"] == "advertise" {
            for c in v["channels"].as_array().unwrap() {
                assert_eq!(c["encoding"], "json");
                assert_eq!(c["schemaEncoding"], "jsonschema");
                let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
                assert_eq!(schema["title"], c["schemaName"]);
                channels.insert(
                    c["id"].as_u64().unwrap(),
                    (c["topic"].as_str().unwrap().to_owned(), schema),
                );
            }
        }
    }
    channels
}

/// Subscribes to every channel, subscription id = channel id.
async fn subscribe_all(socket: &mut Socket, channels: &BTreeMap<u64, (String, Value)>) {
    let subscriptions: Vec<Value> =
        channels.keys().map(|&id| json!({ "id": id, "channelId": id })).collect();
    let text = json!({ "op": "subscribe", "subscriptions": subscriptions }).to_string();
    socket.send(Message::Text(text.into())).await.unwrap();
}

/// Message data (opcode 1): subscription id, log time, payload.
fn message_data(bytes: &[u8]) -> Option<(u64, Value)> {
    if bytes.first() != Some(&1) {
        return None;
    }
    let id = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
    Some((u64::from(id), serde_json::from_slice(&bytes[13..]).unwrap()))
}

#[test]
fn a_foxglove_client_gets_every_channel_at_its_rate_and_a_stalled_one_slows_nothing() {
    let rig = Rig::new("live", |_| {});
    let service = rig.service.as_ref().unwrap();
    let info = crate::common::shipped_info();
    let config = LiveConfig {
        enabled: true,
        bind: "127.0.0.1:0".parse().unwrap(),
        cycle_hz: 50.0,
        frames_hz: 50.0,
        status_hz: 10.0,
        backlog: 64,
    };
    let live = LiveServer::start(&config, &service.handle(), &info).unwrap();
    let mut c = rig.client();
    wait_state(&mut c, "Monitoring");
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (by_topic, stalled) = runtime.block_on(async {
        // The stalled viewer: subscribes to everything, then never reads again.
        let mut stalled = connect(&live.url()).await;
        let channels = advertised(&mut stalled).await;
        subscribe_all(&mut stalled, &channels).await;
        let mut socket = connect(&live.url()).await;
        let channels = advertised(&mut socket).await;
        let topics: Vec<&str> = channels.values().map(|(t, _)| t.as_str()).collect();
        for topic in TOPICS {
            assert!(topics.contains(&topic.name()), "{} advertised", topic.name());
        }
        for (topic, schema) in channels.values() {
            let ours = lwrd::record::Topic::from_name(topic).unwrap().schema();
            assert_eq!(schema, &ours, "{topic}: the recorder's schema");
        }
        subscribe_all(&mut socket, &channels).await;
        c.call("engage", None).unwrap();
        let validators: BTreeMap<u64, jsonschema::Validator> = channels
            .iter()
            .map(|(&id, (_, s))| (id, jsonschema::validator_for(s).unwrap()))
            .collect();
        let mut by_topic: BTreeMap<String, Vec<Value>> = BTreeMap::new();
        let robot_seconds = |m: &BTreeMap<String, Vec<Value>>| {
            m.get("/joint_state").map_or(0.0, |v| {
                v.last().unwrap()["time"].as_f64().unwrap() - v[0]["time"].as_f64().unwrap()
            })
        };
        // Two seconds of robot time, and three statuses (10 Hz of wall clock: a lockstep
        // session runs faster than real time).
        let statuses = |m: &BTreeMap<String, Vec<Value>>| m.get("/status").map_or(0, Vec::len);
        // A viewer that subscribes late gets the scene and the URDF within a second.
        while robot_seconds(&by_topic) < 2.0
            || statuses(&by_topic) < 3
            || !by_topic.contains_key("/robot_description")
        {
            let message = tokio::time::timeout(Duration::from_secs(60), socket.next())
                .await
                .expect("messages keep coming")
                .unwrap()
                .unwrap();
            let Message::Binary(bytes) = message else { continue };
            let Some((id, v)) = message_data(&bytes) else { continue };
            let errors: Vec<String> =
                validators[&id].iter_errors(&v).map(|e| e.to_string()).collect();
            assert!(errors.is_empty(), "{}: {errors:?}", channels[&id].0);
            by_topic.entry(channels[&id].0.clone()).or_default().push(v);
        }
        (by_topic, stalled)
    });
    // The hub was never slowed: status answered, no record lost in the RT ring.
    let status = c.call("status", None).unwrap();
    assert_eq!(status["errors"]["records_dropped"], 0, "{status}");
    drop(stalled);

    // Rates in robot time: /joint_state at 50 Hz over what was read (the first and last
    // message bound the span), within 2 %.
    let times = |topic: &str| -> Vec<f64> {
        by_topic[topic].iter().map(|v| v["time"].as_f64().unwrap()).collect()
    };
    let js = times("/joint_state");
    let span = js.last().unwrap() - js[0];
    let rate = (js.len() - 1) as f64 / span;
    assert!((rate - 50.0).abs() < 1.0, "/joint_state at {rate:.2} Hz");
    for w in js.windows(2) {
        assert!(w[1] - w[0] >= 0.02 - 1e-9, "decimated to 50 Hz: {:?}", w);
    }
    for topic in ["/task", "/fri", "/timing"] {
        assert!(by_topic[topic].len().abs_diff(js.len()) <= 1, "{topic} with /joint_state");
    }
    assert!(by_topic["/status"].len() >= 3, "/status keeps coming");
    assert!(by_topic.contains_key("/scene"), "/scene published");
    let urdf = by_topic["/robot_description"][0]["data"].as_str().unwrap().to_owned();
    assert_eq!(urdf, std::fs::read_to_string(repo_path("models/kuka_lwr4plus.urdf")).unwrap());

    // /tf: the TCP where the model puts it at the q of the same record.
    let model = crate::common::lwr();
    let tcp = model.frame_id("tcp").unwrap();
    let states: BTreeMap<u64, &Value> = by_topic["/joint_state"]
        .iter()
        .map(|v| ((v["time"].as_f64().unwrap() * 1e6).round() as u64, v))
        .collect();
    let mut compared = 0;
    for tf in &by_topic["/tf"] {
        let transforms = tf["transforms"].as_array().unwrap();
        let stamp = &transforms[0]["timestamp"];
        let time = stamp["sec"].as_f64().unwrap() + stamp["nsec"].as_f64().unwrap() * 1e-9;
        let Some(state) = states.get(&((time * 1e6).round() as u64)) else { continue };
        let q: Vec<f64> =
            state["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let q = nalgebra::SVector::<f64, 7>::from_column_slice(&q);
        let expected = model.frame_pose(&q, tcp);
        let got = compose(transforms, "tcp");
        let dp = (got.translation.vector - expected.translation.vector).norm();
        let dr = (got.rotation.matrix() - expected.rotation.matrix()).norm();
        assert!(dp < 1e-9 && dr < 1e-9, "tcp at t = {time}: {dp:e} m, {dr:e}");
        assert!(
            transforms.iter().any(|t| t["child_frame_id"].as_str().unwrap().starts_with("target/")),
            "a translation level's target frame"
        );
        compared += 1;
    }
    assert!(compared > 50, "{compared} /tf messages compared with FK");
    live.stop();
}

#[test]
fn bad_live_values_are_refused_naming_the_key() {
    assert!(LiveConfig::default().validate().is_ok());
    for (edit, key) in [
        (&(|c: &mut LiveConfig| c.cycle_hz = 0.0) as &dyn Fn(&mut LiveConfig), "cycle_hz"),
        (&|c: &mut LiveConfig| c.cycle_hz = 1000.5, "cycle_hz"),
        (&|c: &mut LiveConfig| c.frames_hz = f64::NAN, "frames_hz"),
        (&|c: &mut LiveConfig| c.frames_hz = 2000.0, "frames_hz"),
        (&|c: &mut LiveConfig| c.status_hz = 0.01, "status_hz"),
        (&|c: &mut LiveConfig| c.status_hz = 101.0, "status_hz"),
        (&|c: &mut LiveConfig| c.backlog = 8, "backlog"),
        (&|c: &mut LiveConfig| c.backlog = 1 << 20, "backlog"),
    ] {
        let mut c = LiveConfig::default();
        edit(&mut c);
        let e = c.validate().unwrap_err().to_string();
        assert!(e.starts_with(&format!("live.{key} = ")), "{e}");
    }
    // In the whole file (and through --set), a bad or unknown [live] key is an error too.
    let shipped = repo_path("config/lwrd.toml");
    let load = |set: &str| Config::load(&shipped, &[set.to_owned()]).unwrap_err().to_string();
    let e = load("live.cycle_hz=5000.0");
    assert!(e.contains("live.cycle_hz = 5000.0"), "{e}");
    let e = load("live.rate=5.0");
    assert!(e.contains("rate"), "{e}");
}

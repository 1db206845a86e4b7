//! The KRL program (`config/krl/lwrd.src`, `lwrd.dat`) and the KRC's FRI settings
//! (`config/krl/dlrrc.ini`) against the daemon and the simulated KRC: the handshake numbers
//! and user-data indices in the data list are the daemon's `krl` constants and the
//! simulated KRL program's, the program reads and writes the user data only through them,
//! its impedance, torque bounds, start pose and FRI period are the simulated KRC's, the
//! port is the daemon's, and its blocks are balanced.

mod common;

use common::repo_path;
use lwrd::daemon::{DaemonConfig, SessionSection, krl};
use lwrd::sim::krc::{self, Check, HandshakeConfig, QualityLevel};
use lwrd::sim::peer::SimConfig;
use std::collections::{BTreeMap, BTreeSet};

/// KRL names of the joints in the chain's order (E1 is the redundant third joint).
const KRL_AXES: [&str; 7] = ["A1", "A2", "E1", "A3", "A4", "A5", "A6"];

fn source() -> String {
    std::fs::read_to_string(repo_path("config/krl/lwrd.src")).unwrap()
}

fn data() -> String {
    std::fs::read_to_string(repo_path("config/krl/lwrd.dat")).unwrap()
}

/// KRL code without comments (`;` to the end of the line), upper-cased (KRL ignores case).
fn code(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| l.split(';').next().unwrap().trim().to_uppercase())
        .filter(|l| !l.is_empty())
        .collect()
}

/// `DECL INT NAME=value` of the data list.
fn integers() -> BTreeMap<String, i64> {
    code(&data())
        .iter()
        .filter_map(|l| l.strip_prefix("DECL INT "))
        .map(|decl| {
            let (name, value) = decl.split_once('=').expect("DECL INT NAME=value");
            (name.trim().to_owned(), value.trim().parse().expect("an integer"))
        })
        .collect()
}

/// An aggregate `{A1 1.0,A2 2.0,...}` as axis → value.
fn aggregate(text: &str) -> BTreeMap<String, f64> {
    let inner = text.trim().strip_prefix('{').and_then(|t| t.strip_suffix('}')).expect("{...}");
    inner
        .split(',')
        .map(|field| {
            let (axis, value) = field.trim().split_once(' ').expect("AXIS value");
            (axis.to_owned(), value.trim().parse().expect("a number"))
        })
        .collect()
}

/// The aggregate assigned to `target` in the program (`$STIFFNESS.AXISSTIFFNESS = {...}`).
fn assigned(target: &str) -> BTreeMap<String, f64> {
    let lines = code(&source());
    let line = lines
        .iter()
        .find(|l| l.starts_with(&format!("{target} =")))
        .unwrap_or_else(|| panic!("{target} is not set"));
    aggregate(line.split_once('=').unwrap().1)
}

/// Seven chain-order values as the KRL axes they belong to.
fn by_axis(values: [f64; 7]) -> BTreeMap<String, f64> {
    KRL_AXES.iter().map(|a| a.to_string()).zip(values).collect()
}

#[test]
fn handshake_numbers_are_the_daemons_and_the_simulated_krcs() {
    let n = integers();
    let get = |name: &str| *n.get(name).unwrap_or_else(|| panic!("lwrd.dat lacks {name}"));
    // What the daemon sends (src/daemon/session.rs, mod krl).
    assert_eq!(get("LWRD_STRATEGY_JOINT_IMPEDANCE"), i64::from(krl::STRATEGY_JOINT_IMPEDANCE));
    assert_eq!(get("LWRD_REQUEST_START"), i64::from(krl::START));
    assert_eq!(get("LWRD_REQUEST_STOP"), i64::from(krl::STOP));
    // The rest of the protocol, as the simulated KRL program has it (src/sim/krc).
    assert_eq!(get("LWRD_REQUEST_START"), i64::from(krc::REQUEST_START));
    assert_eq!(get("LWRD_REQUEST_STOP"), i64::from(krc::REQUEST_STOP));
    assert_eq!(get("LWRD_REQUEST_CLOSE"), i64::from(krc::REQUEST_CLOSE));
    assert_eq!(get("LWRD_STATUS_MON"), i64::from(krc::STATUS_MON));
    assert_eq!(get("LWRD_STATUS_CMD"), i64::from(krc::STATUS_CMD));
    assert_eq!(get("LWRD_STATUS_CLOSED"), i64::from(krc::STATUS_CLOSED));
    assert_eq!(get("LWRD_CODE_NONE"), 0);
    assert_eq!(get("LWRD_CODE_QUALITY"), i64::from(Check::Quality.code()));
    assert_eq!(get("LWRD_CODE_STRATEGY_REFUSED"), i64::from(Check::StrategyRefused.code()));
    // The two strategies the simulated KRL accepts: KUKA's $stiffness.strategy numbers.
    assert_eq!(get("LWRD_STRATEGY_POSITION"), 10);
    assert_eq!(get("LWRD_STRATEGY_JOINT_IMPEDANCE"), 30);
    assert_eq!(n.len(), 15, "no number the tests do not know: {n:?}");
}

#[test]
fn user_data_indices_are_the_configured_ones_counted_from_one() {
    let n = integers();
    let session = SessionSection::default();
    let shipped = DaemonConfig::load(&repo_path("config/lwrd.toml")).unwrap().session;
    let sim = HandshakeConfig::default();
    let shipped_sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap().krc.handshake;
    for (name, zero_based) in [
        ("LWRD_IDX_STRATEGY", [session.strategy_index, shipped.strategy_index, sim.strategy_index]),
        ("LWRD_IDX_REQUEST", [session.command_index, shipped.command_index, sim.request_index]),
        ("LWRD_IDX_CODE", [session.strategy_index, sim.error_index, shipped_sim.error_index]),
        ("LWRD_IDX_STATUS", [session.command_index, sim.status_index, shipped_sim.status_index]),
    ] {
        for index in zero_based {
            assert_eq!(n[name], index as i64 + 1, "{name}: KRL index = 0-based index + 1");
        }
    }
}

#[test]
fn the_program_touches_the_user_data_only_through_the_named_indices() {
    let lines = code(&source());
    let declared: BTreeSet<String> = integers().into_keys().chain(["XLWRD_START".into()]).collect();
    let mut used = BTreeSet::new();
    for line in &lines {
        for (array, allowed) in [
            ("$FRI_FRM_INT[", ["LWRD_IDX_STRATEGY", "LWRD_IDX_REQUEST"]),
            ("$FRI_TO_INT[", ["LWRD_IDX_CODE", "LWRD_IDX_STATUS"]),
        ] {
            for (at, _) in line.match_indices(array) {
                let rest = &line[at + array.len()..];
                let index = &rest[..rest.find(']').expect("closing bracket")];
                // The clearing loop at the start is the only other index.
                assert!(
                    allowed.contains(&index) || index == "I" && line.contains("= 0"),
                    "{array}{index}] in `{line}`"
                );
                let after = rest[index.len() + 1..].trim_start();
                if array == "$FRI_TO_INT["
                    && index != "I"
                    && let Some(value) = after.strip_prefix('=').filter(|v| !v.starts_with('='))
                {
                    assert!(value.trim().starts_with("LWRD_"), "named value: `{line}`");
                }
            }
        }
        let mut rest = line.as_str();
        while let Some(at) = rest.find("LWRD_") {
            let start = if rest[..at].ends_with('X') { at - 1 } else { at };
            let word: String = rest[start..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            rest = &rest[start + word.len()..];
            used.insert(word);
        }
    }
    let undeclared: Vec<_> = used.difference(&declared).collect();
    assert!(undeclared.is_empty(), "used in lwrd.src, not declared in lwrd.dat: {undeclared:?}");
    let unused: Vec<_> = declared.difference(&used).collect();
    assert!(unused.is_empty(), "declared in lwrd.dat, never used: {unused:?}");
    // Requests and strategies are compared with the names, never with bare numbers.
    for line in lines.iter().filter(|l| l.contains("REQUEST ==") || l.contains("WANTED ==")) {
        assert!(
            !line.contains("== 1") && !line.contains("== 2") && !line.contains("== 3"),
            "{line}"
        );
    }
}

#[test]
fn the_program_follows_the_simulated_krls_rules() {
    let lines = code(&source());
    let has = |needle: &str| lines.iter().any(|l| l.contains(needle));
    let sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
    // friOpen at the period the simulated KRC runs, 1 ms.
    assert_eq!(sim.peer.period_ms, 1);
    assert!(has("RET = FRIOPEN(1)"), "friOpen(1)");
    // friStart waits for the quality the simulated one waits for.
    assert_eq!(sim.krc.handshake.start_quality, QualityLevel::Perfect);
    assert!(has("$FRIQUALITY == #PERFECT"), "friStart waits for PERFECT");
    // The quality check fires below BAD, i.e. at UNACCEPTABLE, with code 1.
    assert_eq!(sim.krc.checks.quality.min, QualityLevel::Bad);
    let quality = lines.iter().position(|l| l.contains("$FRIQUALITY == #UNACCEPTABLE")).unwrap();
    assert!(lines[quality + 1].contains("= LWRD_CODE_QUALITY"), "{}", lines[quality + 1]);
    // After a fall-back the start must be withdrawn first.
    assert!(sim.krc.handshake.rearm_after_fallback);
    assert!(has("ARMED = FALSE") && has("IF REQUEST <> LWRD_REQUEST_START THEN"));
    assert!(has("(REQUEST == LWRD_REQUEST_START) AND ARMED AND ($FRISTATE == #MON)"));
    // friStart clears the code and reports CMD; friStop and fall-backs report MON.
    let start = lines.iter().position(|l| l.contains("RET = FRISTART(1.0)")).unwrap();
    assert_eq!(lines[start + 1], "IF RET == #CMD THEN");
    assert!(lines[start + 2].ends_with("= LWRD_CODE_NONE"));
    assert!(lines[start + 3].ends_with("= LWRD_STATUS_CMD"));
    for (at, l) in lines.iter().enumerate().filter(|(_, l)| l.contains("RET = FRISTOP()")) {
        let next = &lines[at + 1];
        assert!(next.ends_with("= LWRD_STATUS_MON") || next == "ENDIF", "after `{l}`: `{next}`");
    }
    // Close ends the program: status 30, then friClose, then END.
    let n = lines.len();
    assert_eq!(lines[n - 1], "END");
    assert_eq!(lines[n - 2], "RET = FRICLOSE()");
    assert!(lines[..n - 2].iter().rev().take(3).any(|l| l.ends_with("= LWRD_STATUS_CLOSED")));
}

#[test]
fn impedance_torque_bounds_and_start_pose_are_the_simulated_krcs() {
    let sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
    let stiffness = sim.krc.monitor.stiffness.resolve("krc.monitor.stiffness").unwrap();
    let damping = sim.krc.monitor.damping.resolve("krc.monitor.damping").unwrap();
    let torque = sim
        .krc
        .checks
        .torque_limit
        .max_add_jnt_trq
        .resolve("krc.checks.torque_limit.max_add_jnt_trq")
        .unwrap();
    assert_eq!(assigned("$STIFFNESS.AXISSTIFFNESS"), by_axis(stiffness));
    assert_eq!(assigned("$STIFFNESS.AXISDAMPING"), by_axis(damping));
    assert_eq!(assigned("$STIFFNESS.AXISMAXDELTATRQ"), by_axis(torque));
    let start = code(&data())
        .into_iter()
        .find_map(|l| l.strip_prefix("DECL E6AXIS XLWRD_START=").map(str::to_owned))
        .expect("the start pose");
    let start = aggregate(&start);
    for (axis, q) in by_axis(sim.plant.q0) {
        let deg = start[&axis];
        assert!((deg - q.to_degrees()).abs() < 1e-3, "{axis}: {deg} deg, sim {q} rad");
    }
    for extra in ["E2", "E3", "E4", "E5", "E6"] {
        assert_eq!(start[extra], 0.0, "no external axes");
    }
}

#[test]
fn blocks_are_balanced() {
    for (name, text, pairs) in [
        (
            "lwrd.src",
            source(),
            vec![("DEF ", "END"), ("IF ", "ENDIF"), ("WHILE ", "ENDWHILE"), ("FOR ", "ENDFOR")],
        ),
        ("lwrd.dat", data(), vec![("DEFDAT ", "ENDDAT")]),
    ] {
        let lines = code(&text);
        for (open, close) in pairs {
            let mut depth = 0i32;
            for line in &lines {
                let first = line.split_whitespace().next().unwrap_or("");
                if line.starts_with(open) {
                    depth += 1;
                } else if first == close {
                    depth -= 1;
                    assert!(depth >= 0, "{name}: {close} without {open}");
                }
            }
            assert_eq!(depth, 0, "{name}: unbalanced {open}/{close}");
        }
        // FOLDs are comments to KRL but the editor needs them paired.
        let folds = text.lines().filter(|l| l.trim_start().starts_with(";FOLD")).count();
        let ends = text.lines().filter(|l| l.trim_start().starts_with(";ENDFOLD")).count();
        assert_eq!(folds, ends, "{name}: ;FOLD / ;ENDFOLD");
    }
    assert!(code(&source())[0].starts_with("&ACCESS"), "the KRC's file header");
    assert!(code(&source()).iter().any(|l| l == "DEF LWRD( )"), "DEF named as the file");
    assert!(code(&data()).iter().any(|l| l.split_whitespace().eq(["DEFDAT", "LWRD"])));
}

#[test]
fn the_krc_sends_to_the_daemons_port() {
    let text = std::fs::read_to_string(repo_path("config/krl/dlrrc.ini")).unwrap();
    let lines = code(&text);
    assert!(lines.contains(&"[DLRRC]".to_owned()), "section [DLRRC]");
    let value = |key: &str| {
        lines
            .iter()
            .find_map(|l| l.strip_prefix(&format!("{key}=")).map(str::to_owned))
            .unwrap_or_else(|| panic!("{key}= missing"))
    };
    let port: u16 = value("FRISOCK").split(',').next().unwrap().parse().unwrap();
    assert_eq!(port, lwrd::rt::FriSocketConfig::default().bind.port());
    let host: std::net::Ipv4Addr = value("FRIHOST").parse().expect("FRIHOST is an IPv4 address");
    assert!(host.is_private(), "a dedicated private network: {host}");
}

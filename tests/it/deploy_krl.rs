//! The KRL program (`config/krl/lwrd.src`, `lwrd.dat`) and the KRC's FRI settings
//! (`config/krl/dlrrc.ini`): KRL's lexical rules as far as they can be checked without a
//! KRC (CRLF ASCII files, names of at most 24 characters that start with a letter and are
//! no keyword, every variable declared in the data list, message texts that fit), and the
//! program against the daemon and the simulated KRC: the handshake numbers and user-data
//! indices in the data list are the daemon's `krl` constants and the simulated KRL
//! program's, the program reads and writes the user data only through them, its order
//! (clean-up, tool, FRI, the A2 check, the first motion), its `friStart` / `friStop` /
//! `friClose` handling, impedance, limits, start pose and FRI period are the simulated
//! KRC's, the port is the daemon's, and its blocks are balanced.

use crate::common::repo_path;
use fri_protocol::{KrlProgram, krl};
use lwrd::sim::krc::{Check, HandshakeConfig, QualityLevel};
use lwrd::sim::peer::SimConfig;
use std::collections::{BTreeMap, BTreeSet};

/// KRL names of the joints in the chain's order (E1 is the redundant third joint).
const KRL_AXES: [&str; 7] = ["A1", "A2", "E1", "A3", "A4", "A5", "A6"];

/// The KRC's A2 minus FRI's (and the URDF's) joint-2 angle [deg]: the candle is A2 = 90°
/// on the KCP and q = 0 in FRI. Sources in `docs/robot-pc.md`, §5 "The A2 convention".
const A2_OFFSET_DEG: f64 = 90.0;

/// The longest name KRL accepts (KSS 5.x: 24 characters).
const MAX_NAME: usize = 24;

/// The longest message text the program may give `$MSG_T.KEY[]`: the longest one a public
/// FRI program gives it (Stanford's FRIControl.src, "Control scheme: switching to joint
/// impedance control.").
const MAX_MESSAGE: usize = 53;

/// KRL's reserved words (KSS 5.x), which no name may be.
const KEYWORDS: &[&str] = &[
    "AND",
    "ANIN",
    "ANOUT",
    "B_AND",
    "B_EXOR",
    "B_NOT",
    "B_OR",
    "BOOL",
    "BRAKE",
    "C_DIS",
    "C_ORI",
    "C_PTP",
    "C_VEL",
    "CASE",
    "CAST_FROM",
    "CAST_TO",
    "CHAR",
    "CIRC",
    "CIRC_REL",
    "CONST",
    "CONTINUE",
    "DECL",
    "DEF",
    "DEFAULT",
    "DEFDAT",
    "DEFFCT",
    "DELAY",
    "DISABLE",
    "DO",
    "ELSE",
    "ENABLE",
    "END",
    "ENDDAT",
    "ENDFCT",
    "ENDFOR",
    "ENDIF",
    "ENDLOOP",
    "ENDSWITCH",
    "ENDWHILE",
    "ENUM",
    "EXIT",
    "EXOR",
    "EXT",
    "EXTFCT",
    "FALSE",
    "FOR",
    "GLOBAL",
    "GOTO",
    "HALT",
    "IF",
    "IMPORT",
    "INT",
    "INTERRUPT",
    "IS",
    "LIN",
    "LIN_REL",
    "LOOP",
    "MAXIMUM",
    "MINIMUM",
    "NOT",
    "OFF",
    "ON",
    "OR",
    "PRIO",
    "PTP",
    "PTP_REL",
    "PUBLIC",
    "REAL",
    "REPEAT",
    "RESUME",
    "RETURN",
    "SEC",
    "SIGNAL",
    "STEP",
    "STRUC",
    "SWITCH",
    "THEN",
    "TO",
    "TRIGGER",
    "TRUE",
    "UNTIL",
    "WAIT",
    "WHEN",
    "WHILE",
];

/// What the program calls or reads besides its own variables: the KSS base package
/// (`BAS`, its commands' type, the stop-message routine, the tool and load tables), the
/// FRI technology package's functions and types, and the program's own name.
const BUILTINS: &[&str] = &[
    "BAS",
    "BAS_COMMAND",
    "IR_STOPM",
    "TOOL_DATA",
    "LOAD_DATA",
    "FRIOPEN",
    "FRISTART",
    "FRISTOP",
    "FRICLOSE",
    "FRISTATE",
    "E6AXIS",
    "LWRD",
];

fn bytes(name: &str) -> Vec<u8> {
    std::fs::read(repo_path(&format!("config/krl/{name}"))).unwrap()
}

fn source() -> String {
    String::from_utf8(bytes("lwrd.src")).unwrap()
}

fn data() -> String {
    String::from_utf8(bytes("lwrd.dat")).unwrap()
}

/// One line of KRL code: upper-cased (KRL ignores case), the comment (`;` outside a
/// string, to the end of the line) removed, each string literal replaced by `""` and
/// returned apart.
#[derive(Debug)]
struct Line {
    code: String,
    strings: Vec<String>,
}

fn lex(line: &str) -> Line {
    let mut code = String::new();
    let mut strings = Vec::new();
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        match c {
            ';' => break,
            '"' => {
                let literal: String = chars.by_ref().take_while(|&c| c != '"').collect();
                strings.push(literal);
                code.push_str("\"\"");
            }
            c => code.push(c.to_ascii_uppercase()),
        }
    }
    Line { code: code.trim().to_owned(), strings }
}

/// The code lines of a file, without comments and empty lines.
fn lexed(text: &str) -> Vec<Line> {
    text.lines().map(lex).filter(|l| !l.code.is_empty()).collect()
}

/// The code of a file, line by line (string literals emptied).
fn code(text: &str) -> Vec<String> {
    lexed(text).into_iter().map(|l| l.code).collect()
}

/// The names a line uses: words outside aggregates (`{...}`: field names there) that are
/// no number, system variable (`$`), enumeration value (`#`) or structure member (`.`);
/// none in the editor's attribute lines (`&ACCESS`, `&REL`).
fn names_used(line: &str) -> Vec<String> {
    let mut names = Vec::new();
    if line.starts_with('&') {
        return names;
    }
    let mut depth = 0usize;
    let mut prev = ' ';
    let mut word = String::new();
    let mut word_prev = ' ';
    for c in line.chars().chain([' ']) {
        if c.is_ascii_alphanumeric() || c == '_' || (c == '$' && word.is_empty()) {
            if word.is_empty() {
                word_prev = prev;
            }
            word.push(c);
        } else {
            if !word.is_empty() {
                let first = word.chars().next().unwrap();
                let skipped = depth > 0
                    || first.is_ascii_digit()
                    || first == '$'
                    || matches!(word_prev, '#' | '.');
                if !skipped {
                    names.push(std::mem::take(&mut word));
                }
                word.clear();
            }
            match c {
                '{' => depth += 1,
                '}' => depth = depth.saturating_sub(1),
                _ => {}
            }
        }
        prev = c;
    }
    names
}

/// A declaration of the data list: `DECL TYPE NAME[=value]`.
#[derive(Debug, Clone)]
struct Decl {
    ty: String,
    value: Option<String>,
}

/// The data list's declarations by name, in the order of the file.
fn declarations() -> BTreeMap<String, Decl> {
    let mut out = BTreeMap::new();
    for line in code(&data()) {
        let Some(decl) = line.strip_prefix("DECL ") else { continue };
        let (ty, rest) = decl.split_once(' ').expect("DECL TYPE NAME");
        let (name, value) = match rest.split_once('=') {
            Some((n, v)) => (n.trim(), Some(v.trim().to_owned())),
            None => (rest.trim(), None),
        };
        let old = out.insert(name.to_owned(), Decl { ty: ty.to_owned(), value });
        assert!(old.is_none(), "lwrd.dat declares {name} twice");
    }
    out
}

/// `DECL INT NAME=value` of the data list.
fn integers() -> BTreeMap<String, i64> {
    declarations()
        .into_iter()
        .filter(|(_, d)| d.ty == "INT")
        .filter_map(|(n, d)| Some((n, d.value?.parse().expect("an integer"))))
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

/// The position of the first code line that satisfies `f`.
fn position(lines: &[String], what: &str, f: impl Fn(&str) -> bool) -> usize {
    lines.iter().position(|l| f(l)).unwrap_or_else(|| panic!("no line {what}"))
}

#[test]
fn the_files_are_crlf_ascii_as_on_the_krc() {
    for name in ["lwrd.src", "lwrd.dat", "dlrrc.ini"] {
        let raw = bytes(name);
        assert!(raw.ends_with(b"\r\n"), "{name}: ends with CRLF");
        for (at, &b) in raw.iter().enumerate() {
            let line = raw[..at].iter().filter(|&&c| c == b'\n').count() + 1;
            match b {
                b'\n' => assert!(at > 0 && raw[at - 1] == b'\r', "{name}:{line}: LF without CR"),
                b'\r' => assert_eq!(raw.get(at + 1), Some(&b'\n'), "{name}:{line}: CR without LF"),
                b' '..=b'~' => {}
                _ => panic!("{name}:{line}: byte {b:#04x} is not printable ASCII"),
            }
        }
    }
}

#[test]
fn names_follow_krls_rules() {
    let declared = declarations();
    assert!(!declared.is_empty());
    let mut seen = BTreeSet::new();
    for name in declared.keys().map(String::as_str).chain(["LWRD"]) {
        assert!(name.len() <= MAX_NAME, "{name}: {} characters, KRL allows {MAX_NAME}", name.len());
        assert!(
            name.starts_with(|c: char| c.is_ascii_alphabetic()),
            "{name}: starts with a letter"
        );
        assert!(
            name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
            "{name}: letters, digits and _ only"
        );
        assert!(!KEYWORDS.contains(&name), "{name} is a KRL keyword");
        assert!(seen.insert(name.to_owned()), "{name} twice");
    }
    // Every word the program uses is no longer than KRL allows either (built-ins too).
    for line in code(&source()) {
        for word in names_used(&line) {
            assert!(word.len() <= MAX_NAME, "`{word}` in `{line}`");
        }
    }
    // The module: DEF and DEFDAT carry the file's name; DEFDAT may add PUBLIC, nothing else.
    let src = code(&source());
    let dat = code(&data());
    assert!(src[0].starts_with("&ACCESS") && dat[0].starts_with("&ACCESS"), "file header");
    let def: Vec<_> = src.iter().filter(|l| l.starts_with("DEF ")).collect();
    assert_eq!(def, ["DEF LWRD( )"], "one DEF, named as the file");
    let defdat: Vec<Vec<&str>> = dat
        .iter()
        .filter(|l| l.starts_with("DEFDAT"))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(defdat.len(), 1, "one DEFDAT");
    assert!(
        defdat[0] == ["DEFDAT", "LWRD"] || defdat[0] == ["DEFDAT", "LWRD", "PUBLIC"],
        "{:?}",
        defdat[0]
    );
    assert_eq!(src.last().unwrap(), "END");
    assert_eq!(dat.last().unwrap(), "ENDDAT");
    // The data list holds declarations only (and the base package's EXT).
    for line in &dat {
        let first = line.split_whitespace().next().unwrap();
        assert!(
            matches!(first, "&ACCESS" | "&REL" | "DEFDAT" | "EXT" | "DECL" | "ENDDAT"),
            "{line}"
        );
    }
}

#[test]
fn every_variable_the_program_uses_is_declared_in_the_data_list() {
    let declared: BTreeSet<String> = declarations().into_keys().collect();
    let lines = code(&source());
    let mut used = BTreeSet::new();
    for line in &lines {
        assert!(!line.starts_with("DECL "), "lwrd.src declares nothing itself: `{line}`");
        for word in names_used(line) {
            if KEYWORDS.contains(&word.as_str()) || BUILTINS.contains(&word.as_str()) {
                continue;
            }
            assert!(declared.contains(&word), "`{word}` in `{line}` is not declared in lwrd.dat");
            used.insert(word);
        }
    }
    let unused: Vec<_> = declared.difference(&used).collect();
    assert!(unused.is_empty(), "declared in lwrd.dat, never used: {unused:?}");
}

#[test]
fn names_used_skips_members_system_variables_and_aggregates() {
    let names = names_used(
        "$STIFFNESS.STRATEGY = {A1 1.0,E1 2} + FRISTART(1.0) AND #CMD OR X_1 == LWRD_CODE_NONE",
    );
    assert_eq!(names, ["FRISTART", "AND", "OR", "X_1", "LWRD_CODE_NONE"]);
}

#[test]
fn message_texts_fit_the_message_key() {
    let lines = lexed(&source());
    let mut messages = 0;
    for line in &lines {
        for text in &line.strings {
            assert!(text.len() <= MAX_MESSAGE, "{} characters: \"{text}\"", text.len());
        }
        if line.code.starts_with("$MSG_T.KEY[] =") {
            messages += 1;
        }
    }
    assert_eq!(messages, 3, "tool/load, friOpen failed, A2 unchecked");
}

#[test]
fn handshake_numbers_are_the_daemons_and_the_simulated_krcs() {
    // Both sides take the handshake from one table (fri-protocol's krl module): the daemon
    // sends its requests from it and the simulated KRL program answers from it.
    let n = integers();
    let get = |name: &str| *n.get(name).unwrap_or_else(|| panic!("lwrd.dat lacks {name}"));
    assert_eq!(get("LWRD_STRAT_JOINT_IMP"), i64::from(krl::STRATEGY_JOINT_IMPEDANCE));
    assert_eq!(get("LWRD_STRAT_POSITION"), i64::from(krl::STRATEGY_POSITION));
    assert_eq!(get("LWRD_REQUEST_START"), i64::from(krl::REQUEST_START));
    assert_eq!(get("LWRD_REQUEST_STOP"), i64::from(krl::REQUEST_STOP));
    assert_eq!(get("LWRD_REQUEST_CLOSE"), i64::from(krl::REQUEST_CLOSE));
    assert_eq!(get("LWRD_STATUS_MON"), i64::from(krl::STATUS_MON));
    assert_eq!(get("LWRD_STATUS_CMD"), i64::from(krl::STATUS_STARTED));
    assert_eq!(get("LWRD_STATUS_CLOSED"), i64::from(krl::STATUS_CLOSED));
    assert_eq!(get("LWRD_CODE_NONE"), 0);
    assert_eq!(get("LWRD_CODE_QUALITY"), i64::from(Check::Quality.code()));
    assert_eq!(get("LWRD_CODE_STRAT_REFUSED"), i64::from(Check::StrategyRefused.code()));
    // KUKA's $stiffness.strategy numbers.
    assert_eq!(get("LWRD_STRAT_POSITION"), 10);
    assert_eq!(get("LWRD_STRAT_JOINT_IMP"), 30);
    // friOpen at the program's period, the one the simulated KRC runs it at.
    let sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
    assert_eq!(sim.krc.handshake.program, KrlProgram::Lwrd);
    assert_eq!(get("LWRD_PERIOD_MS"), i64::from(KrlProgram::Lwrd.period_ms()));
    assert_eq!(get("LWRD_PERIOD_MS"), i64::from(sim.period_ms()));
    // The tool number is the operator's: a placeholder, checked at a HALT.
    assert!((1..=16).contains(&get("LWRD_TOOL")), "TOOL_DATA has 16 entries");
    assert_eq!(n.len(), 17, "no number the tests do not know: {n:?}");
}

#[test]
fn user_data_indices_are_the_tables_counted_from_one() {
    let n = integers();
    for (name, zero_based) in [
        ("LWRD_IDX_STRATEGY", krl::STRATEGY_INDEX),
        ("LWRD_IDX_REQUEST", krl::REQUEST_INDEX),
        ("LWRD_IDX_CODE", krl::INFO_INDEX),
        ("LWRD_IDX_STATUS", krl::STATUS_INDEX),
    ] {
        assert_eq!(n[name], zero_based as i64 + 1, "{name}: KRL index = 0-based index + 1");
    }
    // The shipped daemon and simulated KRC both speak this program's handshake.
    assert_eq!(crate::common::shipped().daemon.krl.program, KrlProgram::Lwrd);
    assert_eq!(HandshakeConfig::default().program, KrlProgram::Lwrd);
}

#[test]
fn the_program_touches_the_user_data_only_through_the_named_indices() {
    let lines = code(&source());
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
    }
    // Requests and strategies are compared with the names, never with bare numbers.
    for line in lines.iter().filter(|l| l.contains("REQUEST ==") || l.contains("WANTED ==")) {
        assert!(
            !line.contains("== 1") && !line.contains("== 2") && !line.contains("== 3"),
            "{line}"
        );
    }
}

#[test]
fn the_order_clean_up_tool_fri_a2_check_then_the_first_motion() {
    let lines = code(&source());
    let at = |what: &str, f: &dyn Fn(&str) -> bool| position(&lines, what, f);
    // The standard INI first: the stop-message interrupt on, then BAS's defaults.
    let interrupt = at("declaring the stop-message interrupt", &|l| {
        l.contains("WHEN $STOPMESS==TRUE DO IR_STOPM ( )")
    });
    assert_eq!(lines[interrupt + 1], "INTERRUPT ON 3");
    assert_eq!(lines[interrupt + 2], "BAS (#INITMOV,0 )");
    // Clean-up before anything else: friStop, friClose.
    let stop = at("friStop", &|l| l == "RET = FRISTOP()");
    assert!(stop > interrupt + 2);
    assert_eq!(lines[stop + 1], "RET = FRICLOSE()", "clean-up: friStop, then friClose");
    // Tool and load, then a HALT the operator acknowledges.
    let tool = at("selecting the tool", &|l| l == "BAS (#TOOL,LWRD_TOOL )");
    assert_eq!(lines[tool + 1], "$LOAD = LOAD_DATA[LWRD_TOOL]");
    assert_eq!(lines[tool + 2], "$STIFFNESS.TOOL = TOOL_DATA[LWRD_TOOL]");
    let tool_halt = tool + lines[tool..].iter().position(|l| l == "HALT").expect("a HALT");
    // friOpen, its result checked, a halt for good if it failed.
    let open = at("friOpen", &|l| l == "RET = FRIOPEN(LWRD_PERIOD_MS)");
    assert!(stop < tool && tool_halt < open);
    assert_eq!(lines[open + 1], "IF RET <> #MON THEN");
    let endif = open + lines[open..].iter().position(|l| l == "ENDIF").unwrap();
    assert!(lines[open..endif].windows(3).any(|w| w == ["WHILE TRUE", "HALT", "ENDWHILE"]));
    // The A2 check: a HALT before the first motion until LWRD_A2_CHECKED.
    let a2 = at("the A2 check", &|l| l == "IF NOT LWRD_A2_CHECKED THEN");
    assert!(a2 > endif);
    let a2_end = a2 + lines[a2..].iter().position(|l| l == "ENDIF").unwrap();
    assert_eq!(lines[a2_end - 1], "HALT");
    assert_eq!(
        declarations()["LWRD_A2_CHECKED"].value.as_deref(),
        Some("FALSE"),
        "shipped unchecked"
    );
    // The first (and only) motion comes after all that, at 20 %.
    let ptp: Vec<usize> =
        lines.iter().enumerate().filter(|(_, l)| l.starts_with("PTP ")).map(|(k, _)| k).collect();
    assert_eq!(ptp.len(), 1, "one motion");
    assert!(ptp[0] > a2_end);
    assert_eq!(lines[ptp[0]], "PTP XLWRD_START");
    assert_eq!(lines[ptp[0] - 1], "BAS (#VEL_PTP,20 )");
    // Then the strategy, and the handshake loop.
    let commit = at("the commit", &|l| l == "$STIFFNESS.COMMIT = TRUE");
    let serve = at("the loop", &|l| l == "WHILE RUNNING");
    assert!(ptp[0] < commit && commit < serve);
}

#[test]
fn the_program_follows_the_simulated_krls_rules() {
    let lines = code(&source());
    let has = |needle: &str| lines.iter().any(|l| l.contains(needle));
    let sim = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
    // friStart waits for the quality the simulated one waits for.
    assert_eq!(sim.krc.handshake.start_quality, QualityLevel::Perfect);
    assert!(has("IF ($FRIQUALITY == #PERFECT) AND $PERI_RDY THEN"), "friStart waits for PERFECT");
    // The quality check fires below BAD, i.e. at UNACCEPTABLE, with code 1.
    assert_eq!(sim.krc.checks.quality.min, QualityLevel::Bad);
    let quality = lines.iter().position(|l| l.contains("$FRIQUALITY == #UNACCEPTABLE")).unwrap();
    assert!(lines[quality + 1].contains("= LWRD_CODE_QUALITY"), "{}", lines[quality + 1]);
    // One friStart per request: the call disarms the start until the request is withdrawn
    // (a refused start or a fall-back is not retried while the daemon keeps asking).
    assert!(sim.krc.handshake.rearm_after_fallback);
    let starts: Vec<usize> =
        lines.iter().enumerate().filter(|(_, l)| l.contains("FRISTART")).map(|(k, _)| k).collect();
    assert_eq!(starts.len(), 1, "friStart is called in one place");
    let start = starts[0];
    assert_eq!(lines[start], "RET = FRISTART(1.0)");
    assert_eq!(lines[start + 1], "ARMED = FALSE");
    assert_eq!(lines[start + 2], "STARTING = TRUE");
    assert!(has("IF (REQUEST == LWRD_REQUEST_START) AND ARMED AND ($FRISTATE == #MON) THEN"));
    let rearm = position(&lines, "re-arming", |l| l == "IF REQUEST <> LWRD_REQUEST_START THEN");
    assert_eq!(lines[rearm + 1..rearm + 3], ["ARMED = TRUE", "STARTING = FALSE"]);
    // After the call the program waits for command mode (its loop keeps serving stop and
    // close meanwhile): then the code cleared and status 20.
    let cmd = position(&lines, "the wait", |l| l == "IF STARTING AND ($FRISTATE == #CMD) THEN");
    assert!(cmd > start);
    assert_eq!(lines[cmd + 1], "STARTING = FALSE");
    assert!(lines[cmd + 2].ends_with("= LWRD_CODE_NONE"));
    assert!(lines[cmd + 3].ends_with("= LWRD_STATUS_CMD"));
    // friStop reports MON (the clean-up's before friOpen and the close's reports nothing).
    for (at, l) in lines.iter().enumerate().filter(|(_, l)| l.contains("RET = FRISTOP()")) {
        let next = &lines[at + 1];
        assert!(
            next.ends_with("= LWRD_STATUS_MON") || next == "ENDIF" || next == "RET = FRICLOSE()",
            "after `{l}`: `{next}`"
        );
    }
    // Close ends the program: friStop if in CMD, status 30 for 0.1 s (the simulated KRC's
    // close_cycles at its period), then friClose, then END.
    let n = lines.len();
    assert_eq!(lines[n - 1], "END");
    assert_eq!(lines[n - 2], "RET = FRICLOSE()");
    assert_eq!(lines[n - 3], "WAIT SEC 0.1");
    assert!(lines[n - 4].ends_with("= LWRD_STATUS_CLOSED"));
    assert_eq!(lines[n - 7..n - 4], ["IF $FRISTATE == #CMD THEN", "RET = FRISTOP()", "ENDIF"]);
    assert_eq!(
        sim.krc.handshake.close_cycles * sim.period_ms(),
        100,
        "the simulated KRC reports status 30 for the program's 0.1 s"
    );
}

#[test]
fn impedance_limits_and_start_pose_are_the_simulated_krcs() {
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
    // The other limits are set, not left from the last program (Stanford's values).
    assert_eq!(assigned("$STIFFNESS.AXISMAXDELTA"), by_axis([100.0; 7]));
    let cartesian = |v: [f64; 6]| -> BTreeMap<String, f64> {
        ["X", "Y", "Z", "A", "B", "C"].iter().map(|a| a.to_string()).zip(v).collect()
    };
    assert_eq!(assigned("$STIFFNESS.CPMAXDELTA"), cartesian([100.0; 6]));
    assert_eq!(assigned("$STIFFNESS.MAXFORCE"), cartesian([300.0, 300.0, 300.0, 30.0, 30.0, 30.0]));
    // The start pose: the simulated KRC's q0 in degrees, A2 shifted by the KRC's offset.
    let start = declarations()["XLWRD_START"].clone();
    assert_eq!(start.ty, "E6AXIS");
    let start = aggregate(start.value.as_deref().expect("the start pose"));
    for (axis, q) in by_axis(sim.plant.q0) {
        let offset = if axis == "A2" { A2_OFFSET_DEG } else { 0.0 };
        let deg = start[&axis];
        assert!((deg - (q.to_degrees() + offset)).abs() < 1e-3, "{axis}: {deg} deg, sim {q} rad");
    }
    for extra in ["E2", "E3", "E4", "E5", "E6"] {
        assert_eq!(start[extra], 0.0, "no external axes");
    }
    // Within the KRC's axis ranges (A2 −30°..210°, the others the URDF's), with the 1°
    // margin the public programs' CLAMP_AXES keeps.
    let ranges =
        [("A1", 170.0), ("E1", 170.0), ("A3", 120.0), ("A4", 170.0), ("A5", 120.0), ("A6", 170.0)];
    for (axis, limit) in ranges {
        assert!(start[axis].abs() <= limit - 1.0, "{axis} {}", start[axis]);
    }
    assert!((-29.0..=209.0).contains(&start["A2"]), "A2 {}", start["A2"]);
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
}

#[test]
fn the_krc_sends_to_the_daemons_port() {
    let text = String::from_utf8(bytes("dlrrc.ini")).unwrap();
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

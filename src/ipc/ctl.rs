//! `lwrd ctl`: the control socket from the command line — readable output by default,
//! `--json` for scripts, and `watch`, a live view.

use super::client::{Client, ClientError};
use super::protocol::ErrorCode;
use serde_json::{Value, json};
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// How often a plain status line is printed where the output is no terminal \[s\].
pub const PLAIN_LINE_PERIOD: Duration = Duration::from_secs(1);

/// The live status line: redrawn in place (`\r`, `ESC[2K`) on a terminal; elsewhere (a
/// file, a pipe) a plain line about once a second ([`PLAIN_LINE_PERIOD`]), with no control
/// characters.
#[derive(Debug)]
pub struct LiveLine {
    terminal: bool,
    last: Option<Instant>,
}

impl LiveLine {
    /// The line of standard output, redrawn if it is a terminal.
    pub fn stdout() -> Self {
        Self::new(std::io::stdout().is_terminal())
    }

    /// A line redrawn in place (`terminal`) or printed plain.
    pub fn new(terminal: bool) -> Self {
        Self { terminal, last: None }
    }

    /// Shows `line` on `out`: redrawn at once on a terminal; plain, if the last plain line
    /// is a [`PLAIN_LINE_PERIOD`] old (the first one at once).
    ///
    /// # Errors
    /// The writer's error (a closed pipe).
    pub fn show(&mut self, out: &mut impl Write, line: &str) -> std::io::Result<()> {
        self.show_at(out, line, Instant::now())
    }

    /// As [`LiveLine::show`], at the time `now`.
    fn show_at(&mut self, out: &mut impl Write, line: &str, now: Instant) -> std::io::Result<()> {
        if self.terminal {
            write!(out, "\r\x1b[2K{line}")?;
        } else if self.last.is_none_or(|t| now.duration_since(t) >= PLAIN_LINE_PERIOD) {
            writeln!(out, "{line}")?;
            self.last = Some(now);
        }
        out.flush()
    }
}

/// One line of status: state, FRI state and quality, cycle, latency p99, error per level,
/// trajectory progress.
pub fn status_line(s: &Value) -> String {
    let errors: Vec<String> = s["levels"]
        .as_array()
        .map(|levels| {
            levels.iter().map(|l| format!("{:.2e}", l["error"].as_f64().unwrap_or(0.0))).collect()
        })
        .unwrap_or_default();
    let trajectory = match &s["trajectory"] {
        Value::Null => String::new(),
        t => format!(
            "  trajectory {} {:.1}/{:.1} s",
            t["id"],
            t["time"].as_f64().unwrap_or(0.0),
            t["duration"].as_f64().unwrap_or(0.0)
        ),
    };
    format!(
        "{:<10} {}/{}  cycle {:>7}  latency p99 {:>4.0} µs  missed {}  errors [{}]{}{}",
        s["state"].as_str().unwrap_or("?"),
        s["fri"]["state"].as_str().unwrap_or("?"),
        s["fri"]["quality"].as_str().unwrap_or("?"),
        s["counters"]["cycles"],
        s["timing"]["latency"]["p99_us"].as_f64().unwrap_or(0.0),
        s["counters"]["missed"],
        errors.join(", "),
        trajectory,
        s["fault"]["message"].as_str().map(|f| format!("  FAULT: {f}")).unwrap_or_default(),
    )
}

/// A multi-line readable status.
pub fn status_text(s: &Value) -> String {
    let mut out = status_line(s);
    let t = &s["timing"];
    out.push_str(&format!(
        "\nlatency µs: p50 {} p99 {} p99.9 {} max {}; compute p50 {} µs",
        t["latency"]["p50_us"],
        t["latency"]["p99_us"],
        t["latency"]["p999_us"],
        t["latency"]["max_us"],
        t["compute"]["p50_us"]
    ));
    out.push_str(&format!("\ncounters: {}", s["counters"]));
    out.push_str(&format!("\nerrors: {}", s["errors"]));
    out.push_str(&format!("\nmodel check (robot − ours): {}", s["model_check"]));
    if let Some(levels) = s["levels"].as_array() {
        for l in levels {
            out.push_str(&format!(
                "\nlevel {}: error {:.3e}, energy {:.3e} J",
                l["level"],
                l["error"].as_f64().unwrap_or(0.0),
                l["energy"].as_f64().unwrap_or(0.0)
            ));
        }
    }
    out
}

/// Reads a trajectory file into `upload`'s parameters: `.csv` as CSV, anything else JSON.
///
/// # Errors
/// A message naming the file.
pub fn upload_params(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if path.extension().is_some_and(|e| e == "csv") {
        return Ok(json!({"csv": text}));
    }
    let doc: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: not JSON: {e}", path.display()))?;
    Ok(json!({"trajectory": doc}))
}

/// `e`, a refusal of the trajectory read from `path` ([`upload_params`]), naming the file: an
/// `invalid_trajectory` message gets the file name after its trajectory code, in place of a
/// CSV's `line N` (`joint_limit: line 4, column q5: …` becomes `joint_limit:
/// config/x.csv:4: column q5: …`, as compilers and editors write a place in a file). Any other
/// error is returned as it is.
pub fn in_file(path: &Path, e: ClientError) -> ClientError {
    match e {
        ClientError::Rpc(mut rpc) if rpc.code == ErrorCode::InvalidTrajectory => {
            rpc.message = file_message(path, &rpc.message);
            ClientError::Rpc(rpc)
        }
        e => e,
    }
}

/// `message` (`code: line N, …` or `code: …`) with the file named: `code: path:N: …` or
/// `code: path: …`.
fn file_message(path: &Path, message: &str) -> String {
    let (code, rest) = match message.split_once(": ") {
        Some((code, rest))
            if !code.is_empty() && code.bytes().all(|b| b.is_ascii_lowercase() || b == b'_') =>
        {
            (Some(code), rest)
        }
        _ => (None, message),
    };
    let file = path.display();
    let located = rest
        .strip_prefix("line ")
        .and_then(|r| {
            let digits = r.bytes().take_while(u8::is_ascii_digit).count();
            let (line, tail) = r.split_at(digits);
            let tail = tail.strip_prefix(", ").or_else(|| tail.strip_prefix(": "))?;
            (digits > 0).then(|| format!("{file}:{line}: {tail}"))
        })
        .unwrap_or_else(|| format!("{file}: {rest}"));
    match code {
        Some(code) => format!("{code}: {located}"),
        None => located,
    }
}

/// `lwrd ctl watch`: the status line, refreshed `rate_hz` times a second ([`LiveLine`]:
/// plain lines once a second into a file or a pipe), until the connection ends (or the terminal or pipe it prints to closes: then quietly).
///
/// # Errors
/// The client's error when the connection breaks.
pub fn watch(client: &mut Client, rate_hz: f64) -> Result<(), ClientError> {
    client.call("subscribe", Some(json!({"stream": "status", "rate_hz": rate_hz})))?;
    let mut out = std::io::stdout();
    let mut live = LiveLine::stdout();
    loop {
        let m = client.next_message()?;
        if m["event"] == "status" && live.show(&mut out, &status_line(&m["data"])).is_err() {
            return Ok(());
        }
    }
}

/// The longest `--timeout` of `lwrd ctl … --wait` \[s\].
pub const MAX_WAIT: f64 = 3600.0;

/// What `--wait` waits for: the state asked for, and the states on the way to it.
#[derive(Debug, Clone, Copy)]
pub struct Goal {
    /// What was asked (`engage`), for the messages.
    pub action: &'static str,
    /// The state that ends the wait.
    pub target: &'static str,
    /// States passed on the way.
    pub via: &'static [&'static str],
}

/// `engage --wait`: `Running`, by way of `Starting` and `Engaging`.
pub const ENGAGE: Goal =
    Goal { action: "engage", target: "Running", via: &["Starting", "Engaging"] };
/// `disengage --wait`: `Monitoring`, by way of `Stopping`.
pub const DISENGAGE: Goal = Goal { action: "disengage", target: "Monitoring", via: &["Stopping"] };
/// `recover --wait`: `Monitoring`.
pub const RECOVER: Goal = Goal { action: "recover", target: "Monitoring", via: &[] };
/// `fri-close --wait`: `Waiting` (the FRI session over), by way of `Closing`.
pub const FRI_CLOSE: Goal = Goal { action: "fri_close", target: "Waiting", via: &["Closing"] };

/// Follows the status (polling every 20 ms) until the session reaches `goal.target`.
///
/// A request is taken by the session at its next measurement: once two more measurements
/// have been answered than at the first status read here (`counters.cycles`), a state
/// that is neither the target nor on the way (`goal.via`) means the session fell back (a
/// fault, a KRC that left or never granted the command mode, a request cancelled).
///
/// # Errors
/// A message naming why, with the status line: the robot gone (`Waiting`), a fault (its
/// message), the state it fell back to, the timeout, or the connection.
pub fn wait_for(client: &mut Client, goal: Goal, timeout: Duration) -> Result<Value, String> {
    let started = std::time::Instant::now();
    let Goal { action, target, via } = goal;
    let mut first = None;
    loop {
        let s = client.call("status", None).map_err(|e| e.to_string())?;
        let state = s["state"].as_str().unwrap_or("?");
        if state == target {
            return Ok(s);
        }
        let cycles = s["counters"]["cycles"].as_u64().unwrap_or(0);
        let taken = cycles >= *first.get_or_insert(cycles) + 2;
        let line = status_line(&s);
        if state == "Waiting" {
            return Err(format!("{action}: no robot (the session is Waiting){}: {line}", why(&s)));
        }
        if taken && let Some(fault) = s["fault"]["message"].as_str() {
            return Err(format!("{action}: the session faulted ({state}): {fault}: {line}"));
        }
        if taken && !via.contains(&state) {
            return Err(format!(
                "{action}: the session went to {state}, not {target}{}: {line}",
                why(&s)
            ));
        }
        if started.elapsed() > timeout {
            return Err(format!(
                "{action}: {target} not reached within {} s: {line}",
                timeout.as_secs_f64()
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `" (cancelled: …)"` when the status says the last request was cancelled, with the
/// session's reason (the start timeout, silence, a controller restart); else nothing.
fn why(s: &Value) -> String {
    let last = &s["last_request"];
    match last["reason"]["message"].as_str() {
        Some(reason) if last["outcome"] == "cancelled" => format!(" (cancelled: {reason})"),
        _ => String::new(),
    }
}

/// Polls `status` every `period` until `done` holds (or `timeout` passes); shows each on
/// one refreshed line if `show` ([`LiveLine`]).
///
/// # Errors
/// The client's error, or a message on timeout with the last status.
pub fn wait_until(
    client: &mut Client,
    what: &str,
    timeout: Duration,
    show: bool,
    mut done: impl FnMut(&Value) -> bool,
) -> Result<Value, String> {
    let start = std::time::Instant::now();
    let mut out = std::io::stdout();
    let mut live = LiveLine::stdout();
    loop {
        let s = client.call("status", None).map_err(|e| e.to_string())?;
        if show {
            live.show(&mut out, &status_line(&s)).ok();
        }
        if done(&s) {
            return Ok(s);
        }
        if start.elapsed() > timeout {
            return Err(format!("timed out waiting for {what}: {}", status_line(&s)));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[cfg(test)]
mod tests {
    use super::{LiveLine, PLAIN_LINE_PERIOD, file_message};
    use std::path::Path;
    use std::time::{Duration, Instant};

    #[test]
    fn a_refusal_of_a_file_names_it_and_a_csv_line_as_an_editor_does() {
        let file = Path::new("config/x.csv");
        for (message, named) in [
            (
                "joint_limit: line 4, column q5: joint lwr_a3_joint at 3 rad",
                "joint_limit: config/x.csv:4: column q5: joint lwr_a3_joint at 3 rad",
            ),
            (
                "invalid_csv: line 12: 4 columns; expected 8",
                "invalid_csv: config/x.csv:12: 4 columns; expected 8",
            ),
            (
                "velocity_limit: between lines 3 and 4: joint lwr_a6_joint moves",
                "velocity_limit: config/x.csv: between lines 3 and 4: joint lwr_a6_joint moves",
            ),
            ("no_waypoints: the CSV is empty", "no_waypoints: config/x.csv: the CSV is empty"),
            ("line 2: no code", "config/x.csv:2: no code"),
            ("lines of: nothing", "config/x.csv: lines of: nothing"),
        ] {
            assert_eq!(file_message(file, message), named);
        }
    }

    #[test]
    fn a_terminal_line_is_redrawn_and_a_plain_one_is_not() {
        let mut out = Vec::new();
        let mut live = LiveLine::new(true);
        live.show(&mut out, "a").unwrap();
        live.show(&mut out, "b").unwrap();
        assert_eq!(out, b"\r\x1b[2Ka\r\x1b[2Kb");
        let mut out = Vec::new();
        let mut live = LiveLine::new(false);
        let t0 = Instant::now();
        live.show_at(&mut out, "a", t0).unwrap();
        // Within the period: not printed; a period after the last one printed: printed.
        live.show_at(&mut out, "b", t0 + Duration::from_millis(500)).unwrap();
        live.show_at(&mut out, "c", t0 + PLAIN_LINE_PERIOD).unwrap();
        live.show_at(&mut out, "d", t0 + PLAIN_LINE_PERIOD + Duration::from_millis(999)).unwrap();
        assert_eq!(out, b"a\nc\n");
    }
}

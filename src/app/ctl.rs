//! `lwrd ctl`: a client of a running daemon's control socket, from the shell.

use super::Result;
use super::config::ConfigArgs;
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// `lwrd ctl`'s arguments.
#[derive(Debug, Args)]
pub struct CtlArgs {
    /// The control socket (default: the one `--config` names, or the default path).
    #[arg(long)]
    pub socket: Option<PathBuf>,
    /// The daemon's configuration, for the socket's path.
    /// `--config` and `--set`.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Print the daemon's JSON answer instead of readable text.
    #[arg(long)]
    pub json: bool,
    /// The request.
    #[command(subcommand)]
    pub action: CtlAction,
}

/// `lwrd ctl`'s requests.
#[derive(Debug, Subcommand)]
// The doc comments are clap's help texts: units in brackets, not links.
#[allow(rustdoc::broken_intra_doc_links)]
pub enum CtlAction {
    /// Session and FRI state, timing, errors per level, trajectory, fault.
    Status,
    /// Engage: friStart, blend the torque in, hold the pose.
    Engage(WaitArgs),
    /// Disengage: blend out, friStop.
    Disengage(WaitArgs),
    /// Validate and keep a trajectory (JSON, or joint-space CSV); prints its id and summary.
    Upload {
        /// The file (`.csv`: joint space).
        file: PathBuf,
        /// Start it right away (while the session is still engaging: once it is Running).
        #[arg(long)]
        start: bool,
        /// Blend from the current pose to its start over this many seconds.
        #[arg(long)]
        blend: Option<f64>,
        /// With --start: how long to wait for Running while engaging [s].
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
    /// Start an uploaded trajectory.
    Start {
        /// Its id.
        id: u64,
        /// Blend from the current pose to its start over this many seconds.
        #[arg(long)]
        blend: Option<f64>,
    },
    /// Decelerate the trajectory to a hold.
    Stop,
    /// Hold the current desired pose at once.
    Hold,
    /// New gains for one level, ramped in.
    SetGains {
        /// The level (1-based).
        #[arg(long)]
        level: usize,
        /// Stiffness: one value or one per axis, comma-separated.
        #[arg(long, value_delimiter = ',')]
        stiffness: Option<Vec<f64>>,
        /// Damping ratio: one value or one per axis, comma-separated.
        #[arg(long, value_delimiter = ',')]
        damping_ratio: Option<Vec<f64>>,
        /// Ramp time [s].
        #[arg(long)]
        ramp: Option<f64>,
    },
    /// Teach by hand: `on` ramps every level's stiffness to zero (damping, gravity
    /// compensation and the safety limits stay); `off` holds the pose the arm is at and
    /// ramps the stiffness back in (with a recording: prints the taught trajectory's id).
    Teach {
        /// `on` or `off`.
        switch: TeachSwitch,
        /// Stiffness ramp time [s], in [0.001, 10] (default 0.5).
        #[arg(long)]
        ramp: Option<f64>,
        /// With `on`: record the taught motion as a joint-space trajectory.
        #[arg(long)]
        record: bool,
        /// With `off`: also write the taught trajectory's JSON document to this file.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// Leave the Faulted state.
    Recover(WaitArgs),
    /// Ask the KRL program to close FRI and end (friClose), from Monitoring or Faulted.
    FriClose(WaitArgs),
    /// A live status line.
    Watch {
        /// Refreshes per second.
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
    },
}

/// `lwrd ctl teach`'s switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TeachSwitch {
    /// Into teaching.
    On,
    /// Out of it.
    Off,
}

/// `--wait` and its `--timeout`.
#[derive(Debug, Args)]
// The doc comments are clap's help texts: units in brackets, not links.
#[allow(rustdoc::broken_intra_doc_links)]
pub struct WaitArgs {
    /// Wait until the session is in the state asked for (Running after engage, Monitoring
    /// after disengage and recover); fail naming the fault, the state it fell back to or
    /// the timeout.
    #[arg(long)]
    pub wait: bool,
    /// How long to wait [s], at most 3600.
    #[arg(long, default_value_t = 30.0)]
    pub timeout: f64,
}

/// A `--timeout` as a duration.
fn wait_timeout(seconds: f64) -> Result<std::time::Duration> {
    let max = crate::ipc::ctl::MAX_WAIT;
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= max) {
        return Err(format!("--timeout {seconds}: give a number of seconds in (0, {max}]").into());
    }
    Ok(std::time::Duration::from_secs_f64(seconds))
}

/// `lwrd ctl`: one request to the daemon (and, with `--wait`, the wait for its state), or
/// a live status line.
///
/// # Errors
/// A socket that does not connect, a request the daemon refuses, a wait that fails.
pub fn ctl(args: CtlArgs) -> Result<()> {
    use crate::ipc::{Client, ctl};
    use serde_json::json;
    // --socket; else the configuration's; else the service's (/run/lwrd) if it is there.
    let path = match args.socket {
        Some(p) => p,
        None => {
            let configured = if args.config.config.exists() {
                args.config.load()?.socket.path()
            } else {
                crate::ipc::SocketConfig::default().path()
            };
            let service = PathBuf::from("/run/lwrd/lwrd.sock");
            if !configured.exists() && service.exists() { service } else { configured }
        }
    };
    let mut client = Client::connect(&path)?;
    let gain = |v: Option<Vec<f64>>| match v {
        Some(v) if v.len() == 1 => Some(json!(v[0])),
        Some(v) => Some(json!(v)),
        None => None,
    };
    let mut wait = None;
    let (method, params) = match args.action {
        CtlAction::Status => ("status", None),
        CtlAction::Engage(w) => {
            wait = w.wait.then_some((ctl::ENGAGE, w.timeout));
            ("engage", None)
        }
        CtlAction::Disengage(w) => {
            wait = w.wait.then_some((ctl::DISENGAGE, w.timeout));
            ("disengage", None)
        }
        CtlAction::Upload { file, start, blend, timeout } => {
            let timeout = wait_timeout(timeout)?;
            let result = client
                .call("upload", Some(ctl::upload_params(&file)?))
                .map_err(|e| ctl::in_file(&file, e))?;
            if args.json {
                println!("{result}");
            } else {
                println!("trajectory {} uploaded: {}", result["id"], result["summary"]);
            }
            if !start {
                return Ok(());
            }
            // Still engaging: start once it runs.
            let state = client.call("status", None)?["state"].clone();
            if state == "Starting" || state == "Engaging" {
                ctl::wait_for(&mut client, ctl::ENGAGE, timeout)?;
            }
            let mut params = json!({"id": result["id"]});
            if let Some(b) = blend {
                params["blend"] = json!(b);
            }
            ("start", Some(params))
        }
        CtlAction::Start { id, blend } => {
            let mut params = json!({"id": id});
            if let Some(b) = blend {
                params["blend"] = json!(b);
            }
            ("start", Some(params))
        }
        CtlAction::Stop => ("stop", None),
        CtlAction::Hold => ("hold", None),
        CtlAction::SetGains { level, stiffness, damping_ratio, ramp } => {
            let mut l = json!({"level": level});
            if let Some(k) = gain(stiffness) {
                l["stiffness"] = k;
            }
            if let Some(x) = gain(damping_ratio) {
                l["damping_ratio"] = x;
            }
            let mut params = json!({"levels": [l]});
            if let Some(r) = ramp {
                params["ramp"] = json!(r);
            }
            ("set_gains", Some(params))
        }
        CtlAction::Teach { switch, ramp, record, save } => {
            let on = switch == TeachSwitch::On;
            if save.is_some() && on {
                return Err(
                    "--save is for `teach off` (leaving teach returns the recording)".into()
                );
            }
            let mut params = json!({"on": on});
            if let Some(r) = ramp {
                params["ramp"] = json!(r);
            }
            if record {
                params["record"] = json!(true);
            }
            let mut result = client.call("teach", Some(params))?;
            if let Some(path) = save {
                let document = &result["trajectory"];
                if document.is_null() {
                    return Err(format!("teach: no recorded trajectory to save ({result})").into());
                }
                std::fs::write(&path, format!("{document}\n"))
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                result["trajectory"] = json!(path);
            } else if !args.json
                && let Some(points) = result["trajectory"]["points"].as_array()
            {
                result["trajectory"] =
                    json!(format!("{} points (--save FILE writes them)", points.len()));
            }
            if args.json {
                println!("{result}");
            } else {
                println!("teach: {result}");
            }
            return Ok(());
        }
        CtlAction::Recover(w) => {
            wait = w.wait.then_some((ctl::RECOVER, w.timeout));
            ("recover", None)
        }
        CtlAction::FriClose(w) => {
            wait = w.wait.then_some((ctl::FRI_CLOSE, w.timeout));
            ("fri_close", None)
        }
        CtlAction::Watch { rate } => return Ok(ctl::watch(&mut client, rate)?),
    };
    let timeout = wait.map(|(_, t)| wait_timeout(t)).transpose()?;
    let result = client.call(method, params)?;
    if args.json {
        println!("{result}");
    } else if method == "status" {
        println!("{}", ctl::status_text(&result));
    } else {
        println!("{method}: {result}");
    }
    if let (Some((goal, _)), Some(timeout)) = (wait, timeout) {
        let status = ctl::wait_for(&mut client, goal, timeout)?;
        if args.json {
            println!("{status}");
        } else {
            println!("{}", ctl::status_line(&status));
        }
    }
    Ok(())
}

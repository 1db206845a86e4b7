//! The application: the front ends of `lwrd`, one file per subcommand, above every other
//! room. Each reads its configuration (the whole `lwrd.toml` with its `--set` settings:
//! [`config`]) and assembles the system from the rooms below: the real-time core
//! ([`crate::daemon`]), the control socket ([`crate::ipc`]), the recorder
//! ([`crate::record`]), the simulated KRC ([`crate::sim`]) and the paper's runs
//! ([`crate::paper`]). Nothing below imports from here.
//!
//! - [`run`]: `lwrd run`, the daemon on the robot PC.
//! - [`demo`]: `lwrd demo`, the whole system without hardware.
//! - [`simulated`]: the daemon and the simulated KRC in one process, on the clock the host
//!   keeps, as `lwrd demo` and `lwrd run --sim` assemble them.
//! - [`bench`](mod@bench): `lwrd bench loop`, the loop's timing against the simulated KRC.
//! - [`check`]: `lwrd check`, the robot PC's self-test.
//! - [`config`]: the configuration file as a whole, and `lwrd config show`.
//! - [`ctl`]: `lwrd ctl`, a client of the control socket.
//! - [`eval`], [`paper`], [`plot`]: the commands that only print (`lwrd model`,
//!   `lwrd control`, `lwrd paper`, `lwrd plot`).
//!
//! `main.rs` parses the command line into a [`Cli`] and hands it to [`main`].

pub mod bench;
pub mod check;
pub mod config;
pub mod ctl;
pub mod demo;
pub mod eval;
pub mod paper;
pub mod plot;
pub mod run;
pub mod simulated;

use clap::{Parser, Subcommand};
use std::error::Error;
use std::path::PathBuf;
use std::process::ExitCode;

/// What a front end returns: its error, whatever room it came from.
pub type Result<T> = std::result::Result<T, Box<dyn Error>>;

/// Hard-real-time torque control for the KUKA LWR IV+ over FRI.
#[derive(Debug, Parser)]
#[command(name = "lwrd", version, about)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The whole system without hardware, with no arguments: the simulated KRC and the
    /// daemon in one process over loopback UDP; engage; the paper's experiment #1 motion;
    /// a live status line; a summary of errors, timing and faults.
    Demo(demo::DemoArgs),
    /// Talk to a running daemon through its control socket.
    Ctl(ctl::CtlArgs),
    /// Benchmarks: `loop`, the daemon against the simulated KRC on its real-time clock.
    Bench(bench::BenchArgs),
    /// Run the daemon (on the robot PC): the RT thread, the FRI socket, systemd READY=1 and
    /// watchdog; SIGTERM stops it cleanly. `--sim`: with the simulated KRC in the same
    /// process, serving the control socket until stopped.
    Run(run::RunArgs),
    /// Self-test of the robot PC, without the robot: real-time privileges, memory locking,
    /// kernel, clock source, CPU governor, isolated CPUs, the configuration, the FRI port,
    /// and the daemon's loop against the simulated KRC over loopback. PASS / WARN / FAIL per
    /// item; exit status 1 if any item FAILs. Stop the daemon first.
    Check(check::CheckArgs),
    /// The daemon's configuration: `show` prints the effective one.
    Config {
        /// What to do.
        #[command(subcommand)]
        action: config::ConfigAction,
    },
    /// Run the simulated KRC: an emulated KRC2lr with FRI that sends measurement datagrams
    /// to the remote over UDP, takes its commands, runs the KRL handshake and the
    /// controller's checks, and moves a simulated LWR. Settings in brackets are the keys of
    /// the configuration file that the flag overrides.
    SimPeer {
        /// The configuration file.
        #[arg(long, default_value = "config/sim.toml")]
        config: PathBuf,
        /// The flags and the settings on top of the file.
        #[command(flatten)]
        overrides: crate::sim::peer::Overrides,
    },
    /// Inspect and evaluate robot models.
    Model {
        /// What to do.
        #[command(subcommand)]
        command: eval::ModelCommand,
    },
    /// Evaluate controllers.
    Control {
        /// What to do.
        #[command(subcommand)]
        command: eval::ControlCommand,
    },
    /// Draw a recording (an MCAP file of the recorder, also one cut short by a crash):
    /// task error and energy per level, joint torques against their limits, the latency
    /// histogram, as PNG files; prints the files written.
    Plot {
        /// The recording.
        file: PathBuf,
        /// Output folder (default: next to the file, named after it without `.mcap`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Reproduce the paper's simulations (Section VI) and experiments (Section VII) in
    /// simulation: CSV time series, a JSON summary and PNG plots per scenario.
    Paper(paper::PaperArgs),
}

/// Logs to the journal under systemd (`JOURNAL_STREAM` set), else to stderr; the level from
/// `RUST_LOG`, else `default`.
fn init_logging(default: &str) {
    use tracing_subscriber::prelude::*;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let journald = std::env::var_os("JOURNAL_STREAM")
        .is_some()
        .then(|| tracing_journald::layer().ok())
        .flatten();
    let registry = tracing_subscriber::registry().with(filter);
    match journald {
        Some(layer) => registry.with(layer).init(),
        None => {
            use std::io::IsTerminal;
            let layer = tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_ansi(std::io::stderr().is_terminal());
            registry.with(layer).init();
        }
    }
}

/// Runs the subcommand.
fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Demo(args) => demo::demo(&args),
        Command::Ctl(args) => ctl::ctl(args),
        Command::Run(args) => run::run(&args),
        Command::Bench(args) => bench::bench(&args),
        Command::Check(args) => check::run(&args),
        Command::Config { action } => Ok(config::config(&action)?),
        Command::SimPeer { config, overrides } => {
            crate::sim::peer::main(&config, &overrides).map(|_| ()).map_err(Into::into)
        }
        Command::Model { command } => eval::model(command),
        Command::Control { command } => eval::control(command),
        Command::Plot { file, out } => plot::plot(file, out),
        Command::Paper(args) => paper::paper(args),
    }
}

/// Runs the command line `cli`: the signal dispositions and the logging it needs, then its
/// subcommand; an error is printed as `lwrd: <error>` and exits with status 1.
pub fn main(cli: Cli) -> ExitCode {
    // A closed pipe ends a command that only prints (`lwrd model eval … | head`) quietly, as
    // in other tools. The others keep SIGPIPE ignored (Rust's default): a peer that hangs up
    // on a socket is an `EPIPE` for the task writing to it, never the end of the daemon, the
    // simulated KRC, `lwrd ctl` (which reads the daemon's refusal) or a self-test.
    if matches!(
        &cli.command,
        Command::Model { .. } | Command::Control { .. } | Command::Paper(_) | Command::Plot { .. }
    ) {
        // SAFETY: setting SIGPIPE's disposition before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    // The demo's live status line owns the terminal: only warnings interrupt it.
    init_logging(if matches!(cli.command, Command::Demo(_)) { "warn" } else { "info" });
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lwrd: {e}");
            ExitCode::FAILURE
        }
    }
}

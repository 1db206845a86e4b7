//! systemd integration for the non-RT side: `Type=notify` readiness, the watchdog, and the
//! SIGTERM/SIGINT flag.
//!
//! - [`notify_ready`] once the config, the model, the socket and the RT thread are up;
//!   [`notify_stopping`] when a shutdown begins; [`notify_status`] for a one-line status.
//! - A [`Watchdog`] pings `WATCHDOG=1` every half `WatchdogSec=`, and only when the counter
//!   it is given advanced since its last ping: a stuck loop stops the pings and systemd
//!   restarts the service. Feed it the RT loop's iteration count (answered packets and
//!   receive timeouts alike), so that a daemon waiting for a silent robot stays alive.
//! - [`ShutdownSignal`]: SIGTERM and SIGINT set an `AtomicBool` (signal-hook); the daemon
//!   polls it, blends out, asks for `friStop`, flushes and exits 0. A second SIGINT while
//!   the flag is set exits at once (Ctrl-C twice).
//!
//! Without systemd (`NOTIFY_SOCKET` unset) the notifications do nothing and return
//! `Ok(false)`; without `WATCHDOG_USEC` there is no watchdog.
//!
//! # Real-time
//!
//! None of this runs on the RT thread: a notification formats a message and opens a socket.

use sd_notify::NotifyState;
use signal_hook::SigId;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A notification or a signal handler that could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SystemdError {
    /// Sending to `NOTIFY_SOCKET` failed.
    #[error("sending {state} to systemd (NOTIFY_SOCKET) failed: {source}")]
    Notify {
        /// What was sent, e.g. `READY=1`.
        state: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// Registering a signal handler failed.
    #[error("registering the {signal} handler failed: {source}")]
    Signal {
        /// The signal, e.g. `SIGTERM`.
        signal: &'static str,
        /// The error.
        source: std::io::Error,
    },
}

/// Whether the process runs under systemd's notify protocol (`NOTIFY_SOCKET` is set).
pub fn under_systemd() -> bool {
    std::env::var_os("NOTIFY_SOCKET").is_some()
}

fn notify(state: NotifyState<'_>, name: &'static str) -> Result<bool, SystemdError> {
    if !under_systemd() {
        return Ok(false);
    }
    sd_notify::notify(&[state])
        .map(|()| true)
        .map_err(|source| SystemdError::Notify { state: name, source })
}

/// Sends `READY=1`: start-up is complete.
///
/// # Errors
///
/// [`SystemdError::Notify`] when `NOTIFY_SOCKET` is set but cannot be written.
pub fn notify_ready() -> Result<bool, SystemdError> {
    notify(NotifyState::Ready, "READY=1")
}

/// Sends `WATCHDOG=1`. Prefer a [`Watchdog`], which pings only while the loop advances.
///
/// # Errors
///
/// [`SystemdError::Notify`] when `NOTIFY_SOCKET` is set but cannot be written.
pub fn notify_watchdog() -> Result<bool, SystemdError> {
    notify(NotifyState::Watchdog, "WATCHDOG=1")
}

/// Sends `STOPPING=1`: the shutdown has begun.
///
/// # Errors
///
/// [`SystemdError::Notify`] when `NOTIFY_SOCKET` is set but cannot be written.
pub fn notify_stopping() -> Result<bool, SystemdError> {
    notify(NotifyState::Stopping, "STOPPING=1")
}

/// Sends `STATUS=…` (one line shown by `systemctl status`).
///
/// # Errors
///
/// [`SystemdError::Notify`] when `NOTIFY_SOCKET` is set but cannot be written.
pub fn notify_status(status: &str) -> Result<bool, SystemdError> {
    notify(NotifyState::Status(status), "STATUS")
}

/// The first directory an environment variable names (`RUNTIME_DIRECTORY=`,
/// `STATE_DIRECTORY=`: systemd lists several separated by ':'), if it is set and not empty.
pub fn env_directory(var: &str) -> Option<std::path::PathBuf> {
    let value = std::env::var_os(var)?;
    let first = value.to_string_lossy().split(':').next().unwrap_or("").to_owned();
    (!first.is_empty()).then(|| std::path::PathBuf::from(first))
}

/// The watchdog interval (`WatchdogSec=`, from `WATCHDOG_USEC` when `WATCHDOG_PID` is
/// unset or this process), if systemd expects pings.
pub fn watchdog_interval() -> Option<Duration> {
    sd_notify::watchdog_enabled().filter(|d| !d.is_zero())
}

/// What [`Watchdog::tick`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WatchdogTick {
    /// Sent `WATCHDOG=1`.
    Pinged,
    /// Not yet half an interval since the last ping.
    NotDue,
    /// Due, but the counter has not advanced since the last ping: no ping.
    Stalled {
        /// Since the counter last advanced.
        since: Duration,
    },
}

/// Pings `WATCHDOG=1` every half interval while a counter advances.
#[derive(Debug, Clone)]
pub struct Watchdog {
    interval: Duration,
    /// When the last ping went out, and the counter then.
    last_ping: Option<(Instant, u64)>,
    /// The counter at the last tick, and when it last changed.
    last_seen: Option<(u64, Instant)>,
    pings: u64,
}

impl Watchdog {
    /// A watchdog for systemd's interval, if systemd expects pings.
    pub fn from_env() -> Option<Self> {
        watchdog_interval().map(Self::new)
    }

    /// A watchdog for `interval` (systemd's `WatchdogSec=`).
    pub fn new(interval: Duration) -> Self {
        Self { interval, last_ping: None, last_seen: None, pings: 0 }
    }

    /// systemd's interval.
    pub fn interval(&self) -> Duration {
        self.interval
    }

    /// How often it pings while the counter advances: half the interval.
    pub fn ping_period(&self) -> Duration {
        self.interval / 2
    }

    /// Pings sent.
    pub fn pings(&self) -> u64 {
        self.pings
    }

    /// Call often (at least every quarter interval) with the loop's counter. The first
    /// call pings; later ones ping when half an interval has passed since the last ping
    /// and `counter` differs from the value at that ping.
    ///
    /// # Errors
    ///
    /// [`SystemdError::Notify`] when `NOTIFY_SOCKET` is set but cannot be written.
    pub fn tick(&mut self, counter: u64, now: Instant) -> Result<WatchdogTick, SystemdError> {
        let changed_at = match self.last_seen {
            Some((seen, at)) if seen == counter => at,
            _ => now,
        };
        self.last_seen = Some((counter, changed_at));
        let Some((pinged_at, counter_then)) = self.last_ping else {
            return self.ping(counter, now);
        };
        if now.saturating_duration_since(pinged_at) < self.ping_period() {
            return Ok(WatchdogTick::NotDue);
        }
        if counter == counter_then {
            return Ok(WatchdogTick::Stalled { since: now.saturating_duration_since(changed_at) });
        }
        self.ping(counter, now)
    }

    fn ping(&mut self, counter: u64, now: Instant) -> Result<WatchdogTick, SystemdError> {
        notify_watchdog()?;
        self.last_ping = Some((now, counter));
        self.pings += 1;
        Ok(WatchdogTick::Pinged)
    }
}

/// SIGTERM and SIGINT as a flag. Dropping it unregisters the handlers (the default
/// dispositions do not come back: signal-hook keeps its handler installed, doing nothing).
#[derive(Debug)]
pub struct ShutdownSignal {
    flag: Arc<AtomicBool>,
    ids: Vec<SigId>,
}

impl ShutdownSignal {
    /// Registers the handlers: SIGTERM and SIGINT set the flag; a SIGINT arriving while it
    /// is already set terminates the process at once (exit status 130 via the default
    /// action).
    ///
    /// # Errors
    ///
    /// [`SystemdError::Signal`] when a handler cannot be registered.
    pub fn install() -> Result<Self, SystemdError> {
        let flag = Arc::new(AtomicBool::new(false));
        let mut ids = Vec::with_capacity(3);
        let err = |signal| move |source| SystemdError::Signal { signal, source };
        // Registered first, so that it sees the flag as it was before this signal.
        ids.push(
            signal_hook::flag::register_conditional_default(
                signal_hook::consts::SIGINT,
                Arc::clone(&flag),
            )
            .map_err(err("SIGINT"))?,
        );
        ids.push(
            signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&flag))
                .map_err(err("SIGINT"))?,
        );
        ids.push(
            signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&flag))
                .map_err(err("SIGTERM"))?,
        );
        Ok(Self { flag, ids })
    }

    /// Whether SIGTERM or SIGINT has arrived.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// The flag itself, to share with other threads (or to set it from code).
    pub fn flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.flag)
    }
}

impl Drop for ShutdownSignal {
    fn drop(&mut self) {
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

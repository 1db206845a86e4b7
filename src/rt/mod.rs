//! The infrastructure of the real-time side: the RT thread, the FRI socket, the lock-free
//! interfaces to the non-RT side, timing statistics and systemd.
//!
//! - [`thread`]: [`RtConfig`] (the `[rt]` section) and [`spawn`]: a named thread with
//!   SCHED_FIFO at the configured priority (policy passed explicitly, read back), CPU
//!   affinity, `mlockall` and a prefaulted stack, reported as an [`RtReport`].
//! - [`socket`]: [`FriSocketConfig`] (the `[fri]` section) and [`FriSocket`]: the UDP socket
//!   with a receive timeout, DSCP and `SO_PRIORITY`, accepting packets only from the robot.
//! - [`stats`]: fixed-bin [`Histogram`]s and [`TimingStats`]: latency, period, jitter,
//!   compute time, missed cycles.
//! - [`channels`]: [`rt_channels`] → [`RtEnd`] (held by the RT thread) and [`HostEnd`]:
//!   commands in, payloads in by pointer and back out for dropping, status snapshots and
//!   cycle records out.
//! - [`systemd`]: `READY=1`, `WATCHDOG=1`, `STOPPING=1`, a [`Watchdog`] that pings only
//!   while the loop advances, and the SIGTERM/SIGINT flag of the non-RT side.
//!
//! # Threads and data flow
//!
//! ```text
//!             UDP (FRI, 916 B in / 376 B out)
//!  KRC or sim-peer  <------------------------>  RT thread (SCHED_FIFO, pinned, mlockall)
//!                                                 |  owns: FriSocket, model workspace,
//!                                                 |  controller, active payload, RtEnd
//!               rtrb: Cmd, Box<Payload> ------->  |  (old payloads come back: rtrb)
//!  non-RT side (HostEnd: control socket, CLI) <-- |  triple_buffer: Status snapshot
//!                                                 |  rtrb: Record (Copy, fixed size)
//!  recorder (drains the records) <----------------+
//! ```
//!
//! The loop is clocked by the robot: it blocks in [`FriSocket::recv`] (with the receive
//! timeout) and answers each measurement datagram to its source. No host timer paces it.
//!
//! # Real-time
//!
//! After warm-up the RT thread never allocates, frees, locks, logs or blocks, except in
//! [`FriSocket::recv`] up to the receive timeout. Everything it receives is preallocated by
//! the sender; everything it lets go of (an old payload) goes back through a ring to be
//! dropped on the non-RT side: [`RtEnd`] makes that the only way. Commands, status
//! snapshots and records are `Copy`, so popping or overwriting one frees nothing. Errors
//! that can occur on the RT thread ([`RecvError`], [`SendError`]) are `Copy` and are
//! displayed without allocating; the RT side counts them, the non-RT side formats them.
//! Setup ([`spawn`], [`FriSocket::bind`], [`rt_channels`]) allocates and runs before the
//! loop. `tracing` and `println!` belong to the non-RT side only.
//!
//! # Example
//!
//! The wiring, with a loop that only counts its iterations (on loopback; a real loop
//! decodes, controls, encodes and answers `packet.from`):
//!
//! ```
//! use lwrd::rt::{self, FriSocket, FriSocketConfig, QueueConfig, RecvError, RtConfig, Watchdog};
//! use std::time::Instant;
//!
//! #[derive(Debug, Clone, Copy)]
//! enum Cmd { Quit }
//! #[derive(Debug, Clone, Copy)]
//! struct Status { iterations: u64 }
//!
//! let fri = FriSocketConfig { bind: "127.0.0.1:0".parse()?, ..FriSocketConfig::default() };
//! let mut socket = FriSocket::bind(&fri)?;
//! println!("{}", socket.report());
//! let (mut rt_end, mut host) = rt::rt_channels::<Cmd, Status, u64, Vec<f64>>(
//!     &QueueConfig::default(),
//!     &Status { iterations: 0 },
//! )?;
//! let thread = rt::spawn("lwrd-rt", &RtConfig::default(), move || {
//!     let mut buf = [0u8; 2048];
//!     let mut iterations = 0;
//!     loop {
//!         match socket.recv(&mut buf) {
//!             Ok(_packet) => { /* decode, control, encode, send_to(.., packet.from) */ }
//!             Err(RecvError::Timeout) => { /* the robot is silent */ }
//!             Err(_) => { /* count it */ }
//!         }
//!         iterations += 1;
//!         rt_end.publish_status(&Status { iterations });
//!         if let Some(Cmd::Quit) = rt_end.pop_command() {
//!             return iterations;
//!         }
//!     }
//! })?;
//! println!("{}", thread.report()); // the warnings, loudly
//! rt::notify_ready()?; // no-op outside systemd
//! let mut watchdog = Watchdog::from_env(); // None outside systemd
//! if let Some(dog) = watchdog.as_mut() {
//!     dog.tick(host.status().iterations, Instant::now())?;
//! }
//! host.push_command(Cmd::Quit)?;
//! assert!(thread.join().unwrap() >= 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Configuration
//!
//! ```toml
//! [rt]
//! priority = 80                 # SCHED_FIFO priority, 1..=99
//! cpu = 1                       # pin the RT thread to this CPU (optional)
//! lock_memory = true            # mlockall(MCL_CURRENT | MCL_FUTURE)
//! stack_bytes = 2097152         # the RT thread's stack size
//! prefault_stack_bytes = 524288 # stack touched once before the loop
//! require_rt = false            # true: refuse to start when any of the above is refused
//! [rt.queues]
//! commands = 64                 # non-RT → RT commands waiting
//! payloads = 4                  # payloads (trajectories) waiting to be taken
//! records = 4096                # cycle records waiting for the recorder (4 s at 1 kHz)
//!
//! [fri]
//! bind = "0.0.0.0:49938"        # local address of the FRI socket
//! robot = "192.168.0.20"        # accept packets only from here (IP or IP:port); absent: any
//! receive_timeout_ms = 5        # recv gives up after this: the loop looks around, then waits again
//! peer = "krc"                  # "lockstep": a lockstep simulated KRC (silence judged over 1 s)
//! dscp = 46                     # DSCP of the answers (46 = EF); 0 = best effort
//! priority = 6                  # SO_PRIORITY (Linux; optional)
//! ```

pub mod channels;
pub mod probe;
pub mod socket;
pub mod stats;
pub mod systemd;
pub mod thread;

pub use channels::{
    Backlog, ChannelError, HostEnd, PayloadPoll, QueueConfig, RtEnd, prefault, rt_channels,
};
pub use socket::{
    BusyPollCounts, FriPeer, FriSocket, FriSocketConfig, Received, RecvError, RobotAddr,
    SHARED_CPU_BUSY_POLL_US, SendError, SocketError, SocketReport,
};
pub use stats::{
    CycleTimes, Histogram, HistogramSummary, StatsError, TIMING_BINS, TimingHistogram, TimingStats,
    TimingSummary,
};
pub use systemd::{
    ShutdownSignal, SystemdError, Watchdog, WatchdogTick, env_directory, notify_ready,
    notify_status, notify_stopping, notify_watchdog, under_systemd, watchdog_interval,
};
pub use thread::{
    ISOLATED_CPUS, RtConfig, RtError, RtReport, RtThread, SchedPolicy, configure_current_thread,
    cpu_list, spawn, wide_window_on_a_shared_cpu,
};

use std::fmt;

/// A bad value in the `[rt]` or `[fri]` section (or its sub-tables). The message names the
/// key and the value: `rt.priority = 0: must be in 1..=99 (the SCHED_FIFO range)`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A key with a bad value.
    #[error("{key} = {value}: {reason}")]
    Invalid {
        /// The key, e.g. `rt.priority`.
        key: &'static str,
        /// The value as given.
        value: String,
        /// What is wrong and what it must be.
        reason: String,
    },
}

impl ConfigError {
    pub(crate) fn invalid(
        key: &'static str,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self::Invalid { key, value: value.to_string(), reason: reason.into() }
    }
}

/// An OS error number (`errno`), `Copy`, displayed without allocating as
/// `EPERM: Operation not permitted (errno 1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Errno(pub i32);

impl Errno {
    /// The errno of an I/O error, or `EIO` when it carries none.
    pub fn of(error: &std::io::Error) -> Self {
        Self(error.raw_os_error().unwrap_or(libc::EIO))
    }

    /// The symbolic name of the common errors (`EPERM`, `EAGAIN`, …), if known.
    pub fn name(self) -> Option<&'static str> {
        Some(match self.0 {
            libc::EPERM => "EPERM",
            libc::ENOENT => "ENOENT",
            libc::ESRCH => "ESRCH",
            libc::EINTR => "EINTR",
            libc::EIO => "EIO",
            libc::EBADF => "EBADF",
            libc::EAGAIN => "EAGAIN",
            libc::ENOMEM => "ENOMEM",
            libc::EACCES => "EACCES",
            libc::EFAULT => "EFAULT",
            libc::EBUSY => "EBUSY",
            libc::EINVAL => "EINVAL",
            libc::ENOSYS => "ENOSYS",
            libc::EMSGSIZE => "EMSGSIZE",
            libc::ENOPROTOOPT => "ENOPROTOOPT",
            libc::EOPNOTSUPP => "EOPNOTSUPP",
            libc::EADDRINUSE => "EADDRINUSE",
            libc::EADDRNOTAVAIL => "EADDRNOTAVAIL",
            libc::ENETDOWN => "ENETDOWN",
            libc::ENETUNREACH => "ENETUNREACH",
            libc::ENOBUFS => "ENOBUFS",
            libc::ETIMEDOUT => "ETIMEDOUT",
            libc::ECONNREFUSED => "ECONNREFUSED",
            libc::EHOSTUNREACH => "EHOSTUNREACH",
            _ => return None,
        })
    }
}

impl fmt::Display for Errno {
    /// # Real-time
    ///
    /// Allocation-free: the description comes from `strerror_r` into a stack buffer.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut buf = [0u8; 128];
        // SAFETY: the buffer is valid for its length; the XSI `strerror_r` writes a
        // NUL-terminated string into it (truncated if needed) and touches nothing else.
        let rc = unsafe { libc::strerror_r(self.0, buf.as_mut_ptr().cast(), buf.len()) };
        let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        let text = if rc == 0 { std::str::from_utf8(&buf[..end]).ok() } else { None };
        match (self.name(), text) {
            (Some(name), Some(text)) => write!(f, "{name}: {text} (errno {})", self.0),
            (None, Some(text)) => write!(f, "{text} (errno {})", self.0),
            (Some(name), None) => write!(f, "{name} (errno {})", self.0),
            (None, None) => write!(f, "errno {}", self.0),
        }
    }
}

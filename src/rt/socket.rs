//! The FRI UDP socket: bound to the configured address, with a receive timeout, DSCP and
//! `SO_PRIORITY`, accepting packets only from the configured robot address and, once the
//! loop has locked it onto the FRI session's peer ([`FriSocket::lock`]), only from that
//! peer.
//!
//! The RT loop blocks in [`FriSocket::recv`]: the robot's measurement datagrams clock it.
//! The receive timeout only bounds how long it waits when they stop, so that it can look at
//! its commands and report the silence; it is not a period. It is `ppoll(2)`'s, a
//! high-resolution timer (`SO_RCVTIMEO` would be rounded up to the scheduler tick: a 5 ms
//! timeout took about 7.5 ms with `CONFIG_HZ=250`), on a non-blocking socket.
//!
//! With `fri.busy_poll_us` = W > 0 and the next datagram's expected arrival given
//! ([`FriSocket::expect`]), the wait sleeps until W before it, calls the loop's hook there
//! ([`FriSocket::recv_with`]: the loop rehearses the law, `Session::rehearse`), then polls
//! without sleeping until W after it, then sleeps again for the rest of the timeout. While
//! it polls, the hook runs again every 20 µs up to 20 µs before the expected arrival: the
//! zero-timeout `ppoll`s in between are system calls that displace the law's working set
//! (three runs of each, interleaved: the in-loop law's p50 8.5–8.9 → 7.7–8.3 µs, its
//! p99.9 18–38 → 19–22 µs; docs/performance.md). A CPU
//! that has slept a millisecond wakes slowly (the idle state's exit; on a VM, the halted
//! vCPU's re-entry) and runs its first microseconds from cold caches. On a 2-core VM, the
//! law's step inside the loop went from 16.8 to 7.4 µs at the median with W = 100 µs (the hot
//! step is 7.0), and the loop's packet-in → packet-out p99.9 from 303 to 88 µs
//! (docs/performance.md). The cost is at most 2W of one CPU per period, about W when the
//! datagrams come on time; [`BusyPollCounts`] says how many windows caught theirs.
//!
//! Half a period of sleep already costs the law what a whole one does (W = 500 µs: the
//! in-loop law 7.2 µs at the median, as at 100 µs), so only a window near the period brings
//! the law near its hot figure: at W = 800–850 µs the thread sleeps a sixth to a tenth of the
//! period, and the in-loop compute's p50 was 1.16–1.22 times the hot law step in seven
//! `lwrd bench loop --baseline` runs, against 1.38–2.24 in nine at 100 µs
//! (docs/performance.md).
//! Such a window takes most of a CPU: above [`SHARED_CPU_BUSY_POLL_US`] the RT thread wants
//! a core of its own (`rt.cpu` isolated; [`super::wide_window_on_a_shared_cpu`], which
//! `lwrd run` and `lwrd check` apply). A window that is open
//! when the wait begins (a cycle that ran late, or a wide window) polls from the start and
//! runs the hook at its first poll that finds nothing.
//!
//! # Real-time
//!
//! [`FriSocket::recv`] is a `ppoll` (or, busy-polling, a run of them with a zero timeout and
//! the clock's vDSO reads) and a `recvfrom`, [`FriSocket::send_to`] one `sendto`; both
//! allocate nothing and return `Copy` errors. `recv` blocks up to the receive timeout;
//! `send_to` never blocks (`MSG_DONTWAIT`: a full send queue is [`SendError::WouldBlock`]).

use super::{ConfigError, Errno};
use serde::{Deserialize, Serialize};
use socket2::{Domain, Protocol, SockAddr, Socket, Type};
use std::fmt;
use std::io::ErrorKind;
use std::mem::MaybeUninit;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::str::FromStr;
use std::time::{Duration, Instant};

/// The UDP port FRI 1.x uses on both sides.
pub const FRI_PORT: u16 = 49938;
/// Default receive timeout \[ms\]: five 1 ms FRI periods. Long enough that a packet a few
/// periods late is not taken for silence, short enough that the loop notices a silent robot,
/// a command or a stop request within a few milliseconds. For a slower FRI cycle set it to
/// a few cycles. The wait is `ppoll`'s, precise to microseconds.
pub const DEFAULT_RECEIVE_TIMEOUT_MS: u64 = 5;
/// Longest receive timeout accepted \[ms\].
pub const MAX_RECEIVE_TIMEOUT_MS: u64 = 1000;
/// Default DSCP of the datagrams sent: 46, Expedited Forwarding.
pub const DEFAULT_DSCP: u8 = 46;
/// Longest busy-poll window accepted \[µs\]: the thread still sleeps about a tenth of a 1 ms
/// period after its cycle, so that it stays under the kernel's RT throttling (95 % of each
/// CPU-second at SCHED_FIFO by default). Spinning the whole period (1000 µs) was throttled
/// within a second, 3 runs of 3 (`sched: RT throttling activated`; the simulated KRC
/// faulted on the missing commands), 900 µs faulted 3 runs of 6, 700–850 µs none of 9
/// (docs/performance.md). Above [`SHARED_CPU_BUSY_POLL_US`] give the RT thread a core of
/// its own (`rt.cpu` on an isolated CPU; [`super::wide_window_on_a_shared_cpu`]).
pub const MAX_BUSY_POLL_US: u64 = 850;
/// Widest busy-poll window that still lets the thread sleep at least half of a 1 ms period
/// \[µs\]; wider windows are for an RT thread on a core of its own.
pub const SHARED_CPU_BUSY_POLL_US: u64 = 250;
/// How often the hook of [`FriSocket::recv_with`] runs again while a window polls (and
/// how long before the expected datagram it stops).
const REHEARSAL_INTERVAL: Duration = Duration::from_micros(20);
/// Default busy-poll window \[µs\].
pub const DEFAULT_BUSY_POLL_US: u64 = 100;

/// Where the robot's packets come from: an IP address (any port) or an address and port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(try_from = "String", into = "String")]
pub enum RobotAddr {
    /// Any port of this address.
    Ip(IpAddr),
    /// Exactly this address and port.
    Socket(SocketAddr),
}

impl RobotAddr {
    /// The robot's IP address.
    pub fn ip(&self) -> IpAddr {
        match self {
            Self::Ip(ip) => *ip,
            Self::Socket(addr) => addr.ip(),
        }
    }

    /// Whether a datagram from `from` is the robot's. IPv4-mapped IPv6 sources compare as
    /// their IPv4 address.
    ///
    /// # Real-time
    ///
    /// Pure comparison.
    pub fn accepts(&self, from: SocketAddr) -> bool {
        let ip = from.ip().to_canonical();
        match self {
            Self::Ip(robot) => robot.to_canonical() == ip,
            Self::Socket(robot) => robot.ip().to_canonical() == ip && robot.port() == from.port(),
        }
    }
}

impl FromStr for RobotAddr {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Ok(addr) = s.parse::<SocketAddr>() {
            Ok(Self::Socket(addr))
        } else if let Ok(ip) = s.parse::<IpAddr>() {
            Ok(Self::Ip(ip))
        } else {
            Err(format!(
                "fri.robot = {s:?}: must be an IP address (\"192.168.0.20\") or an address \
                 and port (\"192.168.0.20:49938\", \"[fe80::1]:49938\")"
            ))
        }
    }
}

impl TryFrom<String> for RobotAddr {
    type Error = String;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<RobotAddr> for String {
    fn from(addr: RobotAddr) -> Self {
        addr.to_string()
    }
}

impl fmt::Display for RobotAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Ip(ip) => write!(f, "{ip}"),
            Self::Socket(addr) => write!(f, "{addr}"),
        }
    }
}

/// What is at the other end of the FRI socket: it says how the robot's silence is judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FriPeer {
    /// The KRC, or a simulated KRC on its real-time clock: `fri.receive_timeout_ms` of wall
    /// clock without a measurement is the robot's silence.
    #[default]
    Krc,
    /// A simulated KRC on a lockstep clock (`lwrd sim-peer --clock lockstep` or `paced`),
    /// whose clock stands still while its process waits for a CPU: the wall clock says
    /// nothing about the robot's time, so the receive timeout is
    /// [`MAX_RECEIVE_TIMEOUT_MS`] whatever `fri.receive_timeout_ms` says. `lwrd run`
    /// refuses it where `rt.require_rt = true` (the robot PC).
    Lockstep,
}

/// The `[fri]` section: the UDP socket the robot talks to.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FriSocketConfig {
    /// Local address to bind. Default `0.0.0.0:49938`.
    pub bind: SocketAddr,
    /// Accept packets only from this address (IP, or IP and port). Default: absent, any
    /// source is accepted (development, the simulated peer).
    pub robot: Option<RobotAddr>,
    /// How long one `recv` waits \[ms\], 1..=1000. Default 5. With `peer = "lockstep"`,
    /// 1000 whatever is set.
    pub receive_timeout_ms: u64,
    /// What is at the other end, `"krc"` or `"lockstep"` ([`FriPeer`]). Default `"krc"`.
    pub peer: FriPeer,
    /// Busy-poll window \[µs\], 0..=850: `recv` polls without sleeping from this long before
    /// the next measurement's expected arrival to this long after it (module docs). 0 = never
    /// busy-poll. Default [`DEFAULT_BUSY_POLL_US`].
    pub busy_poll_us: u64,
    /// DSCP of the datagrams sent, 0..=63 (`IP_TOS` = DSCP << 2; `IPV6_TCLASS` on IPv6).
    /// Default 46 (Expedited Forwarding); 0 = best effort. A refusal is a warning.
    pub dscp: Option<u8>,
    /// `SO_PRIORITY` (Linux: the queueing priority on the host, 0..=6 without
    /// `CAP_NET_ADMIN`). Default: absent, left as the DSCP implies. A refusal is a warning.
    pub priority: Option<u32>,
}

impl Default for FriSocketConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::new(IpAddr::V4(Ipv4Addr::UNSPECIFIED), FRI_PORT),
            robot: None,
            receive_timeout_ms: DEFAULT_RECEIVE_TIMEOUT_MS,
            peer: FriPeer::Krc,
            busy_poll_us: DEFAULT_BUSY_POLL_US,
            dscp: Some(DEFAULT_DSCP),
            priority: None,
        }
    }
}

impl FriSocketConfig {
    /// The receive timeout in force \[ms\]: `receive_timeout_ms`, or
    /// [`MAX_RECEIVE_TIMEOUT_MS`] for a lockstep peer.
    pub fn effective_receive_timeout_ms(&self) -> u64 {
        match self.peer {
            FriPeer::Krc => self.receive_timeout_ms,
            FriPeer::Lockstep => MAX_RECEIVE_TIMEOUT_MS,
        }
    }

    /// The receive timeout in force ([`Self::effective_receive_timeout_ms`]).
    pub fn receive_timeout(&self) -> Duration {
        Duration::from_millis(self.effective_receive_timeout_ms())
    }

    /// Checks every key.
    ///
    /// # Errors
    ///
    /// [`ConfigError::Invalid`] naming the first bad key and its value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=MAX_RECEIVE_TIMEOUT_MS).contains(&self.receive_timeout_ms) {
            return Err(ConfigError::invalid(
                "fri.receive_timeout_ms",
                self.receive_timeout_ms,
                format!("must be in 1..={MAX_RECEIVE_TIMEOUT_MS} [ms]"),
            ));
        }
        if self.busy_poll_us > MAX_BUSY_POLL_US {
            return Err(ConfigError::invalid(
                "fri.busy_poll_us",
                self.busy_poll_us,
                format!(
                    "must be in 0..={MAX_BUSY_POLL_US} [µs] (wider, the thread would spin nearly \
                     all of a 1 ms period and meet the kernel's RT throttling)"
                ),
            ));
        }
        if let Some(dscp) = self.dscp
            && dscp > 63
        {
            return Err(ConfigError::invalid(
                "fri.dscp",
                dscp,
                "must be in 0..=63 (a 6-bit DSCP; 46 = EF)",
            ));
        }
        if let Some(robot) = self.robot {
            let ip = robot.ip();
            if self.bind.is_ipv4() && ip.to_canonical().is_ipv6() {
                return Err(ConfigError::invalid(
                    "fri.robot",
                    robot,
                    format!(
                        "an IPv6 robot address can never reach the IPv4 socket fri.bind = {}",
                        self.bind
                    ),
                ));
            }
            if ip.is_unspecified() {
                return Err(ConfigError::invalid(
                    "fri.robot",
                    robot,
                    "must be the robot's address, not the unspecified address (leave \
                     fri.robot out to accept any source)",
                ));
            }
            if let RobotAddr::Socket(addr) = robot
                && addr.port() == 0
            {
                return Err(ConfigError::invalid(
                    "fri.robot",
                    robot,
                    "port 0 never sends: give the robot's port or only its address",
                ));
            }
        }
        Ok(())
    }
}

/// What the socket setup obtained.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SocketReport {
    /// The bound address (the real port when `fri.bind` had port 0).
    pub local: SocketAddr,
    /// The receive timeout in force \[ms\] (`ppoll`'s; 1000 for a lockstep peer).
    pub receive_timeout_ms: u64,
    /// What is at the other end.
    pub peer: FriPeer,
    /// The busy-poll window \[µs\] (0: none).
    pub busy_poll_us: u64,
    /// The DSCP read back from `IP_TOS` / `IPV6_TCLASS`, if it could be read.
    pub dscp: Option<u8>,
    /// `SO_PRIORITY` read back (Linux), if it could be read.
    pub priority: Option<u32>,
    /// Packets accepted only from here; `None` = any source.
    pub robot: Option<RobotAddr>,
    /// DSCP and priority settings that were refused.
    pub warnings: Vec<String>,
}

impl fmt::Display for SocketReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "FRI socket {}: receive timeout {} ms", self.local, self.receive_timeout_ms)?;
        if self.peer == FriPeer::Lockstep {
            write!(f, " (a lockstep simulated KRC)")?;
        }
        if self.busy_poll_us > 0 {
            write!(f, ", busy-poll ±{} µs", self.busy_poll_us)?;
        }
        match self.dscp {
            Some(dscp) => write!(f, ", DSCP {dscp}")?,
            None => write!(f, ", DSCP unknown")?,
        }
        if let Some(priority) = self.priority {
            write!(f, ", SO_PRIORITY {priority}")?;
        }
        match self.robot {
            Some(robot) => write!(f, ", accepting only {robot}")?,
            None => write!(f, ", accepting ANY source (fri.robot unset)")?,
        }
        for warning in &self.warnings {
            write!(f, "\nWARNING: {warning}")?;
        }
        Ok(())
    }
}

/// Setting the socket up failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SocketError {
    /// The `[fri]` section is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `socket(2)` failed.
    #[error("creating the UDP socket for {bind} failed: {errno}")]
    Create {
        /// The address it was for.
        bind: SocketAddr,
        /// What the OS answered.
        errno: Errno,
    },
    /// `bind(2)` failed (address in use, not local, port below 1024 without the right).
    #[error("binding the FRI socket to fri.bind = {bind} failed: {errno}")]
    Bind {
        /// The address.
        bind: SocketAddr,
        /// What the OS answered.
        errno: Errno,
    },
    /// A socket option the loop relies on could not be set.
    #[error("setting {option} on the FRI socket failed: {errno}")]
    Option {
        /// The option, e.g. `O_NONBLOCK`.
        option: &'static str,
        /// What the OS answered.
        errno: Errno,
    },
}

/// A datagram received from the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// Its length \[bytes\]; the first `len` bytes of the buffer hold it.
    pub len: usize,
    /// Where it came from (answer there).
    pub from: SocketAddr,
    /// When `recv` returned it (monotonic clock; the packet-in time of the cycle).
    pub at: Instant,
}

/// Why [`FriSocket::recv`] returned no datagram. `Copy`, displayed without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RecvError {
    /// Nothing arrived within the receive timeout.
    #[error("no datagram within the receive timeout")]
    Timeout,
    /// A datagram from a source other than the robot (`fri.robot`) or the FRI session's
    /// peer; dropped and counted.
    #[error("datagram from {from}, which is not the robot: dropped")]
    Foreign {
        /// Its source.
        from: SocketAddr,
    },
    /// A datagram longer than the buffer; dropped and counted.
    #[error(
        "datagram of {len} bytes from {from} is longer than the {capacity}-byte buffer: dropped"
    )]
    Truncated {
        /// Its real length \[bytes\].
        len: usize,
        /// The buffer's length \[bytes\].
        capacity: usize,
        /// Its source.
        from: SocketAddr,
    },
    /// Interrupted by a signal (the RT thread blocks them; another thread's mask may not).
    #[error("recv interrupted by a signal")]
    Interrupted,
    /// Any other error of `ppoll(2)` or `recvfrom(2)`.
    #[error("recvfrom failed: {errno}")]
    Io {
        /// What the OS answered.
        errno: Errno,
    },
}

/// Why [`FriSocket::send_to`] did not send. `Copy`, displayed without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SendError {
    /// The socket's send queue is full (the datagram was not sent; the call did not wait).
    #[error("send queue full: datagram to {to} not sent")]
    WouldBlock {
        /// The destination.
        to: SocketAddr,
    },
    /// The kernel took only part of the datagram.
    #[error("only {sent} of {len} bytes sent to {to}")]
    Partial {
        /// Bytes sent.
        sent: usize,
        /// Bytes given.
        len: usize,
        /// The destination.
        to: SocketAddr,
    },
    /// Any other error of `sendto(2)`.
    #[error("sendto {to} failed: {errno}")]
    Io {
        /// The destination.
        to: SocketAddr,
        /// What the OS answered.
        errno: Errno,
    },
}

/// What the busy-poll windows caught ([`FriSocket::busy_poll_counts`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct BusyPollCounts {
    /// Waits that polled in a window (most slept until it opened, and the hook ran there;
    /// a wait that began inside one polls at once).
    pub windows: u64,
    /// Datagrams taken while polling in a window.
    pub caught: u64,
    /// Windows that closed without a datagram (the wait slept on).
    pub missed: u64,
}

/// The FRI socket. Owned by the RT thread.
#[derive(Debug)]
pub struct FriSocket {
    socket: Socket,
    robot: Option<RobotAddr>,
    /// The FRI session's peer, once locked.
    peer: Option<SocketAddr>,
    timeout: Duration,
    busy_poll: Duration,
    /// When the next datagram is expected ([`FriSocket::expect`]); taken by the next `recv`.
    expected: Option<Instant>,
    busy_poll_counts: BusyPollCounts,
    report: SocketReport,
    foreign: u64,
    truncated: u64,
}

#[cfg(target_os = "linux")]
const RECV_FLAGS: libc::c_int = libc::MSG_TRUNC;
#[cfg(not(target_os = "linux"))]
const RECV_FLAGS: libc::c_int = 0;

impl FriSocket {
    /// Creates the UDP socket, binds it, makes it non-blocking (the waits are `ppoll`'s),
    /// then sets DSCP and `SO_PRIORITY` (refusals of those two are warnings in the report),
    /// and reads them back.
    ///
    /// # Errors
    ///
    /// [`SocketError::Config`] for an invalid `config`; [`SocketError::Create`],
    /// [`SocketError::Bind`], [`SocketError::Option`] (`O_NONBLOCK`) from the OS.
    pub fn bind(config: &FriSocketConfig) -> Result<Self, SocketError> {
        config.validate()?;
        let bind = config.bind;
        let socket = Socket::new(Domain::for_address(bind), Type::DGRAM, Some(Protocol::UDP))
            .map_err(|e| SocketError::Create { bind, errno: Errno::of(&e) })?;
        socket
            .bind(&SockAddr::from(bind))
            .map_err(|e| SocketError::Bind { bind, errno: Errno::of(&e) })?;
        socket
            .set_nonblocking(true)
            .map_err(|e| SocketError::Option { option: "O_NONBLOCK", errno: Errno::of(&e) })?;
        let timeout = config.receive_timeout();

        let mut warnings = Vec::new();
        if let Some(dscp) = config.dscp {
            let tos = u32::from(dscp) << 2;
            let (option, result) = if bind.is_ipv4() {
                ("IP_TOS", socket.set_tos_v4(tos))
            } else {
                ("IPV6_TCLASS", socket.set_tclass_v6(tos))
            };
            if let Err(e) = result {
                warnings.push(format!(
                    "fri.dscp = {dscp}: setting {option} = {tos:#04x} refused: {}; the answers \
                     go out best effort",
                    Errno::of(&e)
                ));
            }
        }
        #[cfg(target_os = "linux")]
        if let Some(priority) = config.priority
            && let Err(e) = socket.set_priority(priority)
        {
            warnings.push(format!(
                "fri.priority = {priority}: setting SO_PRIORITY refused: {} (values above 6 \
                 need CAP_NET_ADMIN)",
                Errno::of(&e)
            ));
        }
        #[cfg(not(target_os = "linux"))]
        if let Some(priority) = config.priority {
            warnings.push(format!("fri.priority = {priority}: SO_PRIORITY exists only on Linux"));
        }

        let tos = if bind.is_ipv4() { socket.tos_v4() } else { socket.tclass_v6() };
        let dscp = tos.ok().map(|tos| (tos >> 2) as u8);
        #[cfg(target_os = "linux")]
        let priority = socket.priority().ok();
        #[cfg(not(target_os = "linux"))]
        let priority = None;
        let local = socket
            .local_addr()
            .ok()
            .and_then(|a| a.as_socket())
            .ok_or(SocketError::Option { option: "getsockname", errno: Errno(libc::EINVAL) })?;
        let report = SocketReport {
            local,
            receive_timeout_ms: config.effective_receive_timeout_ms(),
            peer: config.peer,
            busy_poll_us: config.busy_poll_us,
            dscp,
            priority,
            robot: config.robot,
            warnings,
        };
        Ok(Self {
            socket,
            robot: config.robot,
            peer: None,
            timeout,
            busy_poll: Duration::from_micros(config.busy_poll_us),
            expected: None,
            busy_poll_counts: BusyPollCounts::default(),
            report,
            foreign: 0,
            truncated: 0,
        })
    }

    /// What the setup obtained.
    pub fn report(&self) -> &SocketReport {
        &self.report
    }

    /// The bound address (with the real port when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.report.local
    }

    /// Packets accepted only from here; `None` = any.
    pub fn robot(&self) -> Option<RobotAddr> {
        self.robot
    }

    /// Accepts datagrams only from `peer` from now on (the FRI session's peer: the source
    /// of its first valid exchange), until [`unlock`](Self::unlock).
    ///
    /// # Real-time
    ///
    /// A store.
    pub fn lock(&mut self, peer: SocketAddr) {
        self.peer = Some(peer);
    }

    /// Accepts any source `fri.robot` allows again (the FRI session ended).
    ///
    /// # Real-time
    ///
    /// A store.
    pub fn unlock(&mut self) {
        self.peer = None;
    }

    /// The peer the socket is locked onto, if any.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.peer
    }

    /// Datagrams dropped because they came from elsewhere than the robot or the peer.
    pub fn foreign_count(&self) -> u64 {
        self.foreign
    }

    /// What the busy-poll windows caught so far.
    pub fn busy_poll_counts(&self) -> BusyPollCounts {
        self.busy_poll_counts
    }

    /// Datagrams dropped because they were longer than the buffer.
    pub fn truncated_count(&self) -> u64 {
        self.truncated
    }

    /// Waits up to the receive timeout for one datagram from the robot and copies it to the
    /// start of `buf`. Give a buffer longer than the longest valid datagram, so that a
    /// longer one is detected ([`RecvError::Truncated`]) rather than cut.
    ///
    /// # Errors
    ///
    /// [`RecvError::Timeout`]; [`RecvError::Foreign`] (from another source than
    /// `fri.robot` or the locked peer: dropped, counted, its bytes are not for the caller
    /// even though the buffer was overwritten); [`RecvError::Truncated`];
    /// [`RecvError::Interrupted`]; [`RecvError::Io`].
    ///
    /// # Real-time
    ///
    /// One `ppoll(2)`, blocking up to the receive timeout (busy-polling: up to two, and
    /// zero-timeout ones between them), and one non-blocking `recvfrom(2)`; no allocation,
    /// no lock.
    pub fn recv(&mut self, buf: &mut [u8]) -> Result<Received, RecvError> {
        self.recv_with(buf, || {})
    }

    /// [`FriSocket::recv`], calling `on_window` if the wait sleeps until the busy-poll
    /// window opens (no datagram yet), and again every 20 µs while the window polls, up to
    /// 20 µs before the expected datagram: the loop warms its caches there.
    ///
    /// # Errors
    /// As [`FriSocket::recv`].
    ///
    /// # Real-time
    /// As [`FriSocket::recv`], plus `on_window`.
    pub fn recv_with(
        &mut self,
        buf: &mut [u8],
        on_window: impl FnMut(),
    ) -> Result<Received, RecvError> {
        self.wait(on_window)?;
        let capacity = buf.len();
        // SAFETY: `Socket::recv_from_with_flags` never writes uninitialised bytes into the
        // buffer (socket2's documented guarantee), so viewing the initialised `buf` as
        // `MaybeUninit<u8>` for the call cannot de-initialise it.
        let uninit = unsafe { &mut *(buf as *mut [u8] as *mut [MaybeUninit<u8>]) };
        match self.socket.recv_from_with_flags(uninit, RECV_FLAGS) {
            Ok((len, addr)) => {
                let at = Instant::now();
                let Some(from) = addr.as_socket() else {
                    return Err(RecvError::Io { errno: Errno(libc::EAFNOSUPPORT) });
                };
                let robot = self.robot.is_none_or(|robot| robot.accepts(from));
                if !robot || self.peer.is_some_and(|peer| peer != from) {
                    self.foreign += 1;
                    return Err(RecvError::Foreign { from });
                }
                if len > capacity {
                    self.truncated += 1;
                    return Err(RecvError::Truncated { len, capacity, from });
                }
                Ok(Received { len, from, at })
            }
            Err(e) => Err(match e.kind() {
                ErrorKind::WouldBlock | ErrorKind::TimedOut => RecvError::Timeout,
                ErrorKind::Interrupted => RecvError::Interrupted,
                _ => RecvError::Io { errno: Errno::of(&e) },
            }),
        }
    }

    /// The next datagram is expected at `at` (the last one's arrival plus the period): the
    /// next [`FriSocket::recv`] busy-polls around it when `fri.busy_poll_us` > 0. Taken by
    /// that `recv` only.
    pub fn expect(&mut self, at: Instant) {
        self.expected = Some(at);
    }

    /// Waits until a datagram can be read or the receive timeout has passed, busy-polling
    /// around the expected arrival (module docs); `on_window` runs as the window opens and
    /// every `REHEARSAL_INTERVAL` of it until that long before the expected arrival.
    fn wait(&mut self, mut on_window: impl FnMut()) -> Result<(), RecvError> {
        let start = Instant::now();
        let deadline = start + self.timeout;
        let spin = match self.expected.take() {
            Some(at) if !self.busy_poll.is_zero() => {
                let from = at.checked_sub(self.busy_poll).unwrap_or(at).max(start);
                Some((from, at, (at + self.busy_poll).min(deadline)))
            }
            _ => None,
        };
        let Some((from, at, until)) = spin.filter(|(from, _, until)| from < until) else {
            return self.poll(self.timeout);
        };
        if from > start {
            match self.poll(from - start) {
                Err(RecvError::Timeout) => {}
                ready => return ready,
            }
        }
        self.busy_poll_counts.windows += 1;
        // The hook is due as the window opens (or, when the wait began inside it, at the
        // first poll that finds nothing), then every `REHEARSAL_INTERVAL`.
        let mut hook_due = from;
        loop {
            match self.poll(Duration::ZERO) {
                Err(RecvError::Timeout) => {}
                Ok(()) => {
                    self.busy_poll_counts.caught += 1;
                    return Ok(());
                }
                error => return error,
            }
            let now = Instant::now();
            if now >= until {
                self.busy_poll_counts.missed += 1;
                return self.poll(deadline.saturating_duration_since(now));
            }
            if now >= hook_due && now + REHEARSAL_INTERVAL <= at {
                on_window();
                hook_due = Instant::now() + REHEARSAL_INTERVAL;
            }
            std::hint::spin_loop();
        }
    }

    /// One `ppoll(2)` of the socket for reading, up to `timeout`.
    fn poll(&self, timeout: Duration) -> Result<(), RecvError> {
        match wait_readable(&self.socket, timeout) {
            Ok(true) => Ok(()),
            Ok(false) => Err(RecvError::Timeout),
            Err(e) if e.kind() == ErrorKind::Interrupted => Err(RecvError::Interrupted),
            Err(e) => Err(RecvError::Io { errno: Errno::of(&e) }),
        }
    }

    /// Sends one datagram to `to` (the source of the measurement being answered) without
    /// waiting.
    ///
    /// # Errors
    ///
    /// [`SendError::WouldBlock`] when the send queue is full; [`SendError::Partial`];
    /// [`SendError::Io`].
    ///
    /// # Real-time
    ///
    /// One `sendto(2)` with `MSG_DONTWAIT`; no allocation, no lock, never blocks.
    pub fn send_to(&self, bytes: &[u8], to: SocketAddr) -> Result<(), SendError> {
        match self.socket.send_to_with_flags(bytes, &SockAddr::from(to), libc::MSG_DONTWAIT) {
            Ok(sent) if sent == bytes.len() => Ok(()),
            Ok(sent) => Err(SendError::Partial { sent, len: bytes.len(), to }),
            Err(e) if e.kind() == ErrorKind::WouldBlock => Err(SendError::WouldBlock { to }),
            Err(e) => Err(SendError::Io { to, errno: Errno::of(&e) }),
        }
    }
}

/// Waits with one `ppoll(2)` up to `timeout` (to the nanosecond: a high-resolution timer,
/// unlike `SO_RCVTIMEO`'s scheduler ticks) until `fd` is readable: `Ok(true)` when it is,
/// `Ok(false)` on timeout.
///
/// # Errors
/// The `ppoll` error, `ErrorKind::Interrupted` for a signal.
///
/// # Real-time
/// One syscall; no allocation.
pub fn wait_readable(fd: &impl std::os::fd::AsRawFd, timeout: Duration) -> std::io::Result<bool> {
    let mut fd = libc::pollfd { fd: fd.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    let timeout = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    match unsafe { libc::ppoll(&mut fd, 1, &timeout, std::ptr::null()) } {
        0 => Ok(false),
        r if r < 0 => Err(std::io::Error::last_os_error()),
        _ => Ok(true),
    }
}

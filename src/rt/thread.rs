//! The RT thread: SCHED_FIFO at the configured priority, CPU affinity, locked memory and a
//! prefaulted stack, set up inside the thread before its body runs and read back.
//!
//! [`spawn`] starts a named thread with the configured stack size; inside it,
//! [`configure_current_thread`] does, in this order:
//!
//! 1. CPU affinity (`sched_setaffinity`) when `rt.cpu` is set, so the memory touched next
//!    is local to that CPU; the affinity is read back either way.
//! 2. `mlockall(MCL_CURRENT | MCL_FUTURE)` when `rt.lock_memory` (process-wide: every page
//!    mapped now and later stays resident). Refused beforehand when `RLIMIT_MEMLOCK` is
//!    finite and the process lacks `CAP_IPC_LOCK`: with `MCL_FUTURE` every allocation past
//!    the limit would fail later, anywhere in the process.
//! 3. The stack prefault: `rt.prefault_stack_bytes` of stack written once, so the loop takes
//!    no page fault on its stack.
//! 4. The asynchronous signals (SIGTERM, SIGINT, SIGHUP, …) blocked on this thread, so the
//!    non-RT side receives them and the RT thread's `recv` is never interrupted.
//! 5. SCHED_FIFO at `rt.priority` through `thread-priority`, with the policy passed
//!    explicitly (setting only a priority would keep SCHED_OTHER and change the niceness);
//!    then policy and priority are read back and reported.
//!
//! With `rt.require_rt = true` any refusal is an [`RtError`] and the body does not run; with
//! `false` each refusal becomes a warning in the [`RtReport`] (which the non-RT side must
//! print loudly) and the body runs anyway: development machines, CI, containers.
//!
//! What a refusal usually means, on Linux: SCHED_FIFO needs `CAP_SYS_NICE` or an
//! `RLIMIT_RTPRIO` (`LimitRTPRIO=` in the unit, `rtprio` in limits.conf) at least the
//! priority; under cgroup v1 with RT group scheduling it fails with EPERM even for root
//! unless the cgroup has an RT budget. `mlockall` needs `CAP_IPC_LOCK` or a large enough
//! `RLIMIT_MEMLOCK` (`LimitMEMLOCK=infinity`).

use super::channels::QueueConfig;
use super::socket::SHARED_CPU_BUSY_POLL_US;
use super::{ConfigError, Errno};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::thread::JoinHandle;
use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
};

/// Default SCHED_FIFO priority: above the kernel's threaded IRQ handlers (50), below the
/// watchdog and migration threads (99).
pub const DEFAULT_PRIORITY: u8 = 80;
/// Default stack size of the RT thread \[bytes\]: 2 MiB, std's default for spawned threads.
pub const DEFAULT_STACK_BYTES: usize = 2 << 20;
/// Default prefaulted part of the stack \[bytes\]: 512 KiB.
pub const DEFAULT_PREFAULT_STACK_BYTES: usize = 512 << 10;
/// Smallest stack accepted \[bytes\].
pub const MIN_STACK_BYTES: usize = 64 << 10;
/// Stack left untouched by the prefault for the frames above it \[bytes\].
pub const STACK_MARGIN_BYTES: usize = 64 << 10;

/// The `[rt]` section: how the RT thread is set up.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// SCHED_FIFO priority, 1 (lowest) ..= 99 (highest). Default 80.
    pub priority: u8,
    /// Pin the RT thread to this CPU (index as in `/proc/cpuinfo`). Default: not pinned
    /// (the process's affinity, e.g. systemd's `CPUAffinity=`, applies).
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` before the loop. Default true.
    pub lock_memory: bool,
    /// Stack size of the RT thread \[bytes\]. Default 2 MiB.
    pub stack_bytes: usize,
    /// Stack written once before the body runs \[bytes\]; 0 = none. Default 512 KiB.
    pub prefault_stack_bytes: usize,
    /// Refuse to start when SCHED_FIFO, the affinity or `mlockall` is refused. Default false:
    /// warn loudly and run without (development machines, CI).
    pub require_rt: bool,
    /// `[rt.queues]`: capacities of the rings between the RT thread and the non-RT side.
    pub queues: QueueConfig,
}

impl Default for RtConfig {
    fn default() -> Self {
        Self {
            priority: DEFAULT_PRIORITY,
            cpu: None,
            lock_memory: true,
            stack_bytes: DEFAULT_STACK_BYTES,
            prefault_stack_bytes: DEFAULT_PREFAULT_STACK_BYTES,
            require_rt: false,
            queues: QueueConfig::default(),
        }
    }
}

impl RtConfig {
    /// Checks every key.
    ///
    /// # Errors
    ///
    /// [`ConfigError::Invalid`] naming the first bad key and its value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=99).contains(&self.priority) {
            return Err(ConfigError::invalid(
                "rt.priority",
                self.priority,
                "must be in 1..=99 (the SCHED_FIFO range)",
            ));
        }
        if let Some(cpu) = self.cpu
            && cpu >= libc::CPU_SETSIZE as usize
        {
            return Err(ConfigError::invalid(
                "rt.cpu",
                cpu,
                format!("must be a CPU index below {}", libc::CPU_SETSIZE),
            ));
        }
        if self.stack_bytes < MIN_STACK_BYTES {
            return Err(ConfigError::invalid(
                "rt.stack_bytes",
                self.stack_bytes,
                format!("must be at least {MIN_STACK_BYTES} bytes"),
            ));
        }
        if self.prefault_stack_bytes.saturating_add(STACK_MARGIN_BYTES) > self.stack_bytes {
            return Err(ConfigError::invalid(
                "rt.prefault_stack_bytes",
                self.prefault_stack_bytes,
                format!(
                    "must leave {STACK_MARGIN_BYTES} bytes of rt.stack_bytes = {} untouched",
                    self.stack_bytes
                ),
            ));
        }
        self.queues.validate()
    }
}

/// A scheduling policy as read back from the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[non_exhaustive]
pub enum SchedPolicy {
    /// SCHED_OTHER (SCHED_NORMAL): time sharing, no real-time guarantee.
    Other,
    /// SCHED_BATCH.
    Batch,
    /// SCHED_IDLE.
    Idle,
    /// SCHED_FIFO: what the RT thread asks for.
    Fifo,
    /// SCHED_RR.
    RoundRobin,
    /// SCHED_DEADLINE.
    Deadline,
}

impl SchedPolicy {
    fn from_thread_priority(policy: ThreadSchedulePolicy) -> Self {
        use thread_priority::NormalThreadSchedulePolicy as N;
        match policy {
            ThreadSchedulePolicy::Normal(N::Other) => Self::Other,
            ThreadSchedulePolicy::Normal(N::Batch) => Self::Batch,
            ThreadSchedulePolicy::Normal(N::Idle) => Self::Idle,
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo) => Self::Fifo,
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::RoundRobin) => {
                Self::RoundRobin
            }
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Deadline) => {
                Self::Deadline
            }
        }
    }

    /// The kernel's name, e.g. `SCHED_FIFO`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Other => "SCHED_OTHER",
            Self::Batch => "SCHED_BATCH",
            Self::Idle => "SCHED_IDLE",
            Self::Fifo => "SCHED_FIFO",
            Self::RoundRobin => "SCHED_RR",
            Self::Deadline => "SCHED_DEADLINE",
        }
    }
}

impl fmt::Display for SchedPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the RT setup obtained, read back from the kernel.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RtReport {
    /// The thread's name.
    pub thread: String,
    /// The scheduling policy read back.
    pub policy: SchedPolicy,
    /// The scheduling priority read back (0 for the non-real-time policies).
    pub priority: i32,
    /// The CPUs the thread may run on, read back.
    pub affinity: Vec<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded.
    pub memory_locked: bool,
    /// Bytes of stack prefaulted (0 = none).
    pub stack_prefaulted: usize,
    /// The asynchronous signals are blocked on the thread.
    pub signals_blocked: bool,
    /// The kernel is a PREEMPT_RT one (`/sys/kernel/realtime` is 1, or the version string
    /// says `PREEMPT_RT`). Information only: SCHED_FIFO works on any kernel, with worse
    /// worst-case latency on a non-RT one.
    pub preempt_rt: bool,
    /// One line per refusal tolerated because `rt.require_rt = false`. Print them loudly.
    pub warnings: Vec<String>,
}

impl RtReport {
    /// SCHED_FIFO at a real-time priority and memory locked: what the loop needs for its
    /// timing to mean anything.
    pub fn is_realtime(&self) -> bool {
        self.policy == SchedPolicy::Fifo && self.priority > 0 && self.memory_locked
    }
}

impl fmt::Display for RtReport {
    /// One line, e.g. `rt thread "lwrd-rt": SCHED_FIFO priority 80, cpus [1], memory
    /// locked, 524288 B stack prefaulted, PREEMPT_RT kernel`, then one `WARNING:` line per
    /// warning.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "rt thread {:?}: {} priority {}, cpus {:?}, memory {}, {} B stack prefaulted, {} \
             kernel",
            self.thread,
            self.policy,
            self.priority,
            self.affinity,
            if self.memory_locked { "locked" } else { "NOT locked" },
            self.stack_prefaulted,
            if self.preempt_rt { "PREEMPT_RT" } else { "non-PREEMPT_RT" },
        )?;
        for warning in &self.warnings {
            write!(f, "\nWARNING: {warning}")?;
        }
        Ok(())
    }
}

/// A real-time setting the OS refused, or a thread that could not be started.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RtError {
    /// The `[rt]` section is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `pthread_setschedparam(SCHED_FIFO, priority)` was refused.
    #[error(
        "SCHED_FIFO at priority {priority} refused: {errno}; grant CAP_SYS_NICE or \
         LimitRTPRIO={priority} (rtprio in limits.conf); under cgroup v1 RT group scheduling \
         the cgroup also needs an RT budget (cpu.rt_runtime_us)"
    )]
    SchedFifo {
        /// The priority asked for.
        priority: u8,
        /// What the OS answered.
        errno: Errno,
    },
    /// The policy could not be read back, or differs from what was set.
    #[error("SCHED_FIFO at priority {priority} was set but {policy} at {got} was read back")]
    PolicyMismatch {
        /// The priority asked for.
        priority: u8,
        /// The policy read back.
        policy: SchedPolicy,
        /// The priority read back.
        got: i32,
    },
    /// Reading the scheduling policy back failed.
    #[error("reading the scheduling policy back failed: {errno}")]
    PolicyReadBack {
        /// What the OS answered.
        errno: Errno,
    },
    /// `sched_setaffinity` to the configured CPU was refused.
    #[error(
        "CPU affinity to cpu {cpu} (rt.cpu) refused: {errno}; is the CPU online and in the process's allowed set (systemd CPUAffinity=)?"
    )]
    Affinity {
        /// The CPU asked for.
        cpu: usize,
        /// What the OS answered.
        errno: Errno,
    },
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` was refused.
    #[error(
        "mlockall(MCL_CURRENT | MCL_FUTURE) refused: {errno}; grant CAP_IPC_LOCK or \
         LimitMEMLOCK=infinity (memlock in limits.conf)"
    )]
    Mlockall {
        /// What the OS answered.
        errno: Errno,
    },
    /// `mlockall` was not tried: the memlock limit is finite and `CAP_IPC_LOCK` is missing,
    /// so with `MCL_FUTURE` allocations past the limit would fail later.
    #[error(
        "mlockall(MCL_CURRENT | MCL_FUTURE) not attempted: RLIMIT_MEMLOCK is {limit_bytes} \
         bytes and the process lacks CAP_IPC_LOCK, so every allocation past the limit would \
         fail later; set LimitMEMLOCK=infinity or grant CAP_IPC_LOCK"
    )]
    MemlockLimit {
        /// The soft `RLIMIT_MEMLOCK` \[bytes\].
        limit_bytes: u64,
    },
    /// The thread could not be started.
    #[error("starting the RT thread {name:?} failed: {errno}")]
    Spawn {
        /// The thread's name.
        name: String,
        /// What the OS answered.
        errno: Errno,
    },
    /// The setup code panicked (a bug); the body did not run.
    #[error("the RT thread {name:?} panicked during its setup")]
    SetupPanicked {
        /// The thread's name.
        name: String,
    },
}

/// A running RT thread and what its setup obtained.
#[derive(Debug)]
pub struct RtThread<T> {
    report: RtReport,
    handle: JoinHandle<Option<T>>,
}

impl<T> RtThread<T> {
    /// What the setup obtained.
    pub fn report(&self) -> &RtReport {
        &self.report
    }

    /// Adds a warning to the report: a setting the set-up around the thread tolerated because
    /// `rt.require_rt = false`.
    pub(crate) fn warn(&mut self, warning: String) {
        self.report.warnings.push(warning);
    }

    /// The thread.
    pub fn thread(&self) -> &std::thread::Thread {
        self.handle.thread()
    }

    /// Whether the body has returned (or panicked).
    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Waits for the body to return.
    ///
    /// # Errors
    ///
    /// The panic payload if the body panicked.
    pub fn join(self) -> std::thread::Result<T> {
        // The body always runs once `spawn` has returned an `RtThread`.
        self.handle.join().map(|result| result.expect("the body ran"))
    }
}

/// Starts a thread named `name` with `config.stack_bytes` of stack, sets it up as
/// [`configure_current_thread`] describes, then runs `body` on it. Returns once the setup
/// is done, with its report (the body may already be running).
///
/// # Errors
///
/// [`RtError::Config`] for an invalid `config`; [`RtError::Spawn`] when the thread cannot
/// be started; with `config.require_rt`, the first refused setting (the body does not run).
pub fn spawn<F, T>(name: &str, config: &RtConfig, body: F) -> Result<RtThread<T>, RtError>
where
    F: FnOnce() -> T + Send + 'static,
    T: Send + 'static,
{
    config.validate()?;
    let (setup_tx, setup_rx) = std::sync::mpsc::sync_channel::<Result<RtReport, RtError>>(1);
    let thread_config = config.clone();
    let handle = std::thread::Builder::new()
        .name(name.to_owned())
        .stack_size(config.stack_bytes)
        .spawn(move || {
            let setup = configure_current_thread(&thread_config);
            let ok = setup.is_ok();
            // The spawner waits on this channel; if it has gone, nobody wants the body.
            let delivered = setup_tx.send(setup).is_ok();
            drop(setup_tx);
            if ok && delivered { Some(body()) } else { None }
        })
        .map_err(|e| RtError::Spawn { name: name.to_owned(), errno: Errno::of(&e) })?;
    match setup_rx.recv() {
        Ok(Ok(report)) => Ok(RtThread { report, handle }),
        Ok(Err(error)) => {
            let _ = handle.join();
            Err(error)
        }
        Err(_) => {
            let _ = handle.join();
            Err(RtError::SetupPanicked { name: name.to_owned() })
        }
    }
}

/// Where the kernel lists the CPUs isolated from the scheduler (`isolcpus=`).
pub const ISOLATED_CPUS: &str = "/sys/devices/system/cpu/isolated";

/// A kernel CPU list file (`0-3,5`, e.g. [`ISOLATED_CPUS`]) as indices; empty for an empty
/// or unreadable file.
pub fn cpu_list(path: &str) -> Vec<usize> {
    let Ok(text) = std::fs::read_to_string(path) else { return Vec::new() };
    let mut cpus = Vec::new();
    for part in text.trim().split(',').filter(|p| !p.is_empty()) {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) {
            cpus.extend(a..=b);
        }
    }
    cpus
}

/// Why a busy-poll window of `busy_poll_us` wants a core that `config` does not give the RT
/// thread: wider than [`SHARED_CPU_BUSY_POLL_US`] the thread spins most of every period at
/// SCHED_FIFO, starving whatever else runs on its CPU, unless `rt.cpu` is an isolated core
/// ([`ISOLATED_CPUS`]). `None` when the window is narrow or the core isolated.
pub fn wide_window_on_a_shared_cpu(config: &RtConfig, busy_poll_us: u64) -> Option<String> {
    if busy_poll_us <= SHARED_CPU_BUSY_POLL_US {
        return None;
    }
    let isolated = cpu_list(ISOLATED_CPUS);
    match config.cpu {
        Some(cpu) if isolated.contains(&cpu) => None,
        cpu => Some(format!(
            "a window over {SHARED_CPU_BUSY_POLL_US} µs spins most of every period at \
             SCHED_FIFO and wants the RT thread on an isolated core, but rt.cpu = {} and the \
             isolated CPUs are {isolated:?} (kernel command line isolcpus=)",
            cpu.map_or("<unset>".to_owned(), |c| c.to_string())
        )),
    }
}

/// Sets up the calling thread: CPU affinity, `mlockall`, stack prefault, signals blocked,
/// SCHED_FIFO at the configured priority (policy passed explicitly), then reads back what
/// was obtained. See the [module docs](self) for the order and the reasons.
///
/// `mlockall` is process-wide and is not undone when a later step is refused.
///
/// # Errors
///
/// [`RtError::Config`] for an invalid `config`; with `config.require_rt`, the first refused
/// setting. Without it, refusals are warnings in the report.
pub fn configure_current_thread(config: &RtConfig) -> Result<RtReport, RtError> {
    config.validate()?;
    let mut warnings = Vec::new();
    let mut refused = |error: RtError| -> Result<(), RtError> {
        if config.require_rt {
            Err(error)
        } else {
            warnings.push(format!(
                "{error} -- continuing WITHOUT it because rt.require_rt = false: cycle timing \
                 is not guaranteed"
            ));
            Ok(())
        }
    };

    if let Some(cpu) = config.cpu
        && let Err(errno) = set_affinity(cpu)
    {
        refused(RtError::Affinity { cpu, errno })?;
    }

    let mut memory_locked = false;
    if config.lock_memory {
        match lock_memory() {
            Ok(()) => memory_locked = true,
            Err(error) => refused(error)?,
        }
    }

    prefault_stack(config.prefault_stack_bytes);

    let signals_blocked = block_async_signals().is_ok();

    let priority = ThreadPriority::Crossplatform(
        ThreadPriorityValue::try_from(config.priority).expect("validated: 1..=99"),
    );
    let fifo = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    let set = thread_priority::set_thread_priority_and_policy(
        thread_priority::thread_native_id(),
        priority,
        fifo,
    );
    if let Err(error) = &set {
        let errno = match *error {
            thread_priority::Error::OS(e) => Errno(e),
            _ => Errno(libc::EINVAL),
        };
        refused(RtError::SchedFifo { priority: config.priority, errno })?;
    }

    let (policy, params) =
        thread_priority::thread_schedule_policy_param(thread_priority::thread_native_id())
            .map_err(|e| RtError::PolicyReadBack {
                errno: match e {
                    thread_priority::Error::OS(e) => Errno(e),
                    _ => Errno(libc::EINVAL),
                },
            })?;
    let policy = SchedPolicy::from_thread_priority(policy);
    let got = params.sched_priority;
    if set.is_ok() && (policy != SchedPolicy::Fifo || got != i32::from(config.priority)) {
        refused(RtError::PolicyMismatch { priority: config.priority, policy, got })?;
    }

    let affinity = current_affinity();
    let stack_prefaulted = config.prefault_stack_bytes;
    let thread = std::thread::current().name().unwrap_or("").to_owned();
    if !signals_blocked {
        warnings.push("blocking the asynchronous signals on the RT thread failed".to_owned());
    }
    Ok(RtReport {
        thread,
        policy,
        priority: got,
        affinity,
        memory_locked,
        stack_prefaulted,
        signals_blocked,
        preempt_rt: kernel_is_preempt_rt(),
        warnings,
    })
}

/// `/sys/kernel/realtime` is 1, or the kernel version string names PREEMPT_RT (some RT
/// kernels lack the sysfs file).
fn kernel_is_preempt_rt() -> bool {
    let sysfs = std::fs::read_to_string("/sys/kernel/realtime").is_ok_and(|s| s.trim() == "1");
    sysfs
        || std::fs::read_to_string("/proc/sys/kernel/version")
            .is_ok_and(|v| v.contains("PREEMPT_RT"))
}

fn last_errno() -> Errno {
    Errno::of(&std::io::Error::last_os_error())
}

fn set_affinity(cpu: usize) -> Result<(), Errno> {
    // SAFETY: a zeroed cpu_set_t is the empty set; `cpu` < CPU_SETSIZE (validated), so
    // CPU_SET stays inside it; pid 0 is the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(last_errno());
        }
    }
    Ok(())
}

fn current_affinity() -> Vec<usize> {
    // SAFETY: the set is a plain bit set written by the kernel; pid 0 is this thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&cpu| libc::CPU_ISSET(cpu, &set)).collect()
    }
}

/// The capability number of `CAP_IPC_LOCK` (linux/capability.h).
const CAP_IPC_LOCK: u32 = 14;

/// `CAP_IPC_LOCK` in the calling thread's effective set (capabilities are per thread),
/// from `/proc/thread-self/status`.
fn has_cap_ipc_lock() -> bool {
    let Ok(status) = std::fs::read_to_string("/proc/thread-self/status")
        .or_else(|_| std::fs::read_to_string("/proc/self/status"))
    else {
        return false;
    };
    status
        .lines()
        .find_map(|line| line.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

fn lock_memory() -> Result<(), RtError> {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct it is given.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) };
    if rc == 0 && limit.rlim_cur != libc::RLIM_INFINITY && !has_cap_ipc_lock() {
        return Err(RtError::MemlockLimit { limit_bytes: limit.rlim_cur });
    }
    // SAFETY: mlockall has no memory-safety preconditions.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(RtError::Mlockall { errno: last_errno() });
    }
    Ok(())
}

/// Writes `bytes` of stack below the caller, one 16 KiB frame at a time, so those pages are
/// faulted in (and, after `mlockall`, locked) before the loop needs them.
fn prefault_stack(bytes: usize) {
    const FRAME: usize = 16 << 10;
    const PAGE: usize = 4096;

    #[inline(never)]
    fn touch(frames: usize) {
        let mut buf = [0u8; FRAME];
        for i in (0..FRAME).step_by(PAGE) {
            // SAFETY: `i` < FRAME: a write inside the local array.
            unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
        }
        std::hint::black_box(&mut buf);
        if frames > 1 {
            touch(frames - 1);
        }
        // Keeps the frame alive across the call (no tail call).
        std::hint::black_box(&buf);
    }

    if bytes > 0 {
        touch(bytes.div_ceil(FRAME));
    }
}

/// Blocks SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM and SIGCHLD on the
/// calling thread: they go to the non-RT threads.
fn block_async_signals() -> Result<(), Errno> {
    // SAFETY: the set is initialised by sigemptyset before use; pthread_sigmask only
    // changes the calling thread's mask.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for signal in [
            libc::SIGINT,
            libc::SIGTERM,
            libc::SIGHUP,
            libc::SIGQUIT,
            libc::SIGUSR1,
            libc::SIGUSR2,
            libc::SIGALRM,
            libc::SIGCHLD,
        ] {
            libc::sigaddset(&mut set, signal);
        }
        let rc = libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        if rc != 0 {
            return Err(Errno(rc));
        }
    }
    Ok(())
}

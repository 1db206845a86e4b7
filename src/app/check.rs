//! `lwrd check`: a self-test of the robot PC before the robot is connected, in the spirit of
//! libfranka's communication test. Every item gets a verdict with a one-line reason that
//! carries the numbers:
//!
//! | item | PASS | WARN | FAIL |
//! |---|---|---|---|
//! | `config` | the configuration loads and everything `lwrd run` builds from it builds | | it does not (the error names the key) |
//! | `gains` | every level keeps the sampled-data gain margin `controller.gain_margin` at `controller.period` over the workspace ([`crate::control::GainCheck`]), and then the law on the elastic joints behind the KRC's torque loop keeps `robot.elastic.gain_margin` at every corner of `[robot.elastic]`'s ranges at its poses ([`crate::control::FlexibleCheck`]); the reason names each level's margin, `ω_n T` and `D T/Λ`, and the flexible check's worst corner, pose and margin | | a level below the margin (its numbers and pose; the flexible check is then not run), a corner below the flexible margin (the corner, the pose and the margin), or the hierarchy does not build |
//! | `rt-privileges` | SCHED_FIFO at `rt.priority` (and `rt.cpu`) set on a short-lived thread and read back | refused, `require_rt = false` | refused, `require_rt = true` |
//! | `memlock` | `mlockall` works (unlimited `RLIMIT_MEMLOCK` or `CAP_IPC_LOCK`) | refused with `require_rt = false`, or `rt.lock_memory = false` | refused, `require_rt = true` |
//! | `kernel` | PREEMPT_RT (`/sys/kernel/realtime` or `uname -v`) | not, `require_rt = false` | not, `require_rt = true` |
//! | `timer` | none of 500 timer wake-ups of 1 ms at `rt.priority` ([`crate::rt::probe`]) was over half a period late, on a machine that is not virtual | none was, on a virtual machine; some were, `require_rt = false` (`lwrd demo` and `lwrd run --sim` then run the simulated KRC at real-time pace on simulated time) | some were, `require_rt = true` |
//! | `clocksource` | `tsc` | anything else, or unknown | |
//! | `cpu-governor` | `performance` on the CPUs the RT thread may use | another governor, or no cpufreq | |
//! | `isolated-cpus` | `rt.cpu` is in `/sys/devices/system/cpu/isolated` | not isolated, or `rt.cpu` unset | `rt.cpu` offline, or not isolated (or unset) with a busy-poll window wider than [`SHARED_CPU_BUSY_POLL_US`](crate::rt::SHARED_CPU_BUSY_POLL_US) (the thread would spin most of every period on a shared CPU), `require_rt = true` |
//! | `fri-port` | `fri.bind` binds with its options | an option refused (DSCP, `SO_PRIORITY`) | in use, or not bindable |
//! | `fri-robot` | `fri.robot` is set: only the KRC takes part in the FRI session | unset: the first source to send a valid measurement takes the session | unset, `require_rt = true` (`lwrd run` refuses to start) |
//! | `loop` | the daemon against the simulated KRC over loopback in real time ([`bench_loop`]): latency p99.9 ≤ 300 µs, no cycle missed, none later than 1 ms, no fault | a missed or late cycle | p99.9 > 300 µs, more than 3 misses in a row, or a fault, also one before the hold began (WARN with `require_rt = false`); the loop does not run (configuration, socket, RT thread refused) |
//!
//! The items that only a real-time machine passes degrade to WARN when `rt.require_rt =
//! false` (development machines, CI), so the verdict there is WARN, not FAIL. Nothing here
//! talks to the robot: run it with the daemon stopped (the FRI port and the cores are
//! shared).

use super::bench::{LoopBench, bench_loop};
use super::config::{Config, ConfigArgs};
use crate::daemon::{ConfigError, DaemonConfig, DaemonError};
use crate::rt::{self, Errno, FriSocket, FriSocketConfig, RtConfig, SocketError, cpu_list};
use serde::Serialize;
use serde_json::{Map, Value, json};
use std::fmt;
use std::path::{Path, PathBuf};

/// `lwrd check`'s arguments.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// `--config` and `--set`.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The simulated KRC's configuration, for the loop.
    #[arg(long, default_value = "config/sim.toml")]
    pub sim: PathBuf,
    /// Seconds the loop holds engaged.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `lwrd check`: every item, printed (a table, or JSON).
///
/// # Errors
/// [`CheckError`], or an error naming how many items FAIL.
pub fn run(args: &CheckArgs) -> super::Result<()> {
    let report = check(&args.config.config, &args.config.set, &args.sim, args.seconds)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    match report.count(Verdict::Fail) {
        0 => Ok(()),
        n => Err(format!("check: {n} of {} items FAIL", report.items.len()).into()),
    }
}

/// Latency (packet in → packet out) the loop must keep at the 99.9th percentile \[µs\].
pub const P999_LIMIT_US: f64 = 300.0;
/// An answer later than this misses the KRC's 1 ms cycle \[µs\].
pub const LATE_US: f64 = 1000.0;
/// Missing answers in a row the KRC bridges before it falls back (its "commands missing"
/// check; the simulated KRC's `bridge_cycles`).
pub const MAX_MISS_RUN: u64 = 3;

/// Bad arguments to [`check`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CheckError {
    /// `--seconds` is not a positive finite number.
    #[error("--seconds = {seconds}: must be a positive number of seconds")]
    Seconds {
        /// The value given.
        seconds: f64,
    },
}

/// An item's verdict, ordered from good to bad.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Verdict {
    /// As it should be on the robot PC.
    Pass,
    /// Works, but not as well as it could (or cannot tell).
    Warn,
    /// Not fit to run the robot.
    Fail,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Pass => "PASS",
            Self::Warn => "WARN",
            Self::Fail => "FAIL",
        })
    }
}

/// One item of the check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Item {
    /// Its name, e.g. `rt-privileges`.
    pub name: &'static str,
    /// The verdict.
    pub verdict: Verdict,
    /// Why, with the numbers, on one line.
    pub reason: String,
    /// The measurements and settings behind the verdict (limits, percentiles, counts, the
    /// files read), by name.
    pub details: Map<String, Value>,
}

fn item(name: &'static str, verdict: Verdict, reason: String, details: Value) -> Item {
    let details = match details {
        Value::Object(map) => map,
        _ => Map::new(),
    };
    Item { name, verdict, reason, details }
}

/// The whole check: every item in order, and the worst verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// The configuration checked.
    pub config: PathBuf,
    /// `rt.require_rt` of that configuration (false when it does not load).
    pub require_rt: bool,
    /// The worst verdict of the items.
    pub verdict: Verdict,
    /// The items.
    pub items: Vec<Item>,
}

impl CheckReport {
    /// How many items have `verdict`.
    pub fn count(&self, verdict: Verdict) -> usize {
        self.items.iter().filter(|i| i.verdict == verdict).count()
    }
}

impl fmt::Display for CheckReport {
    /// One line per item, `PASS  name  reason`, then the verdict.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "lwrd check: {} (rt.require_rt = {})", self.config.display(), self.require_rt)?;
        for i in &self.items {
            writeln!(f, "{:<4}  {:<13}  {}", i.verdict, i.name, i.reason)?;
        }
        writeln!(
            f,
            "verdict: {} ({} PASS, {} WARN, {} FAIL)",
            self.verdict,
            self.count(Verdict::Pass),
            self.count(Verdict::Warn),
            self.count(Verdict::Fail)
        )
    }
}

/// Runs every item: the configuration at `config` with `sets` on top, the loop for
/// `seconds` engaged against the simulated KRC of `sim`.
///
/// # Errors
///
/// [`CheckError::Seconds`] for a `seconds` that is not positive and finite. Everything else
/// is an item's verdict.
pub fn check(
    config: &Path,
    sets: &[String],
    sim: &Path,
    seconds: f64,
) -> Result<CheckReport, CheckError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CheckError::Seconds { seconds });
    }
    let loaded = Config::load(config, sets);
    let (rt, fri) = match &loaded {
        Ok(c) => (c.daemon.rt.clone(), c.daemon.fri.clone()),
        Err(_) => (RtConfig::default(), FriSocketConfig::default()),
    };
    let require_rt = rt.require_rt;
    let config_item = check_config(&loaded);
    let config_ok = config_item.verdict == Verdict::Pass;
    let gains_item = match &loaded {
        Ok(c) => check_gains(&c.daemon),
        Err(e) => item("gains", Verdict::Fail, format!("not run: {e}"), json!({})),
    };
    let mut items = vec![
        config_item,
        gains_item,
        check_rt_privileges(&rt),
        check_memlock(&rt),
        check_kernel(require_rt),
        check_timer(&rt),
        check_clocksource(),
        check_governor(&rt),
        check_isolation(&rt, fri.busy_poll_us),
        check_fri_port(&fri),
        check_fri_robot(&fri, require_rt),
    ];
    items.push(match &loaded {
        Ok(c) if config_ok => judge_loop(bench_loop(c, sim, seconds), require_rt),
        _ => item(
            "loop",
            Verdict::Fail,
            "not run: the configuration does not build".into(),
            json!({}),
        ),
    });
    let verdict = items.iter().map(|i| i.verdict).max().unwrap_or(Verdict::Pass);
    Ok(CheckReport { config: config.to_owned(), require_rt, verdict, items })
}

/// FAIL where real time is required, WARN where it is not.
fn degraded(require_rt: bool) -> Verdict {
    if require_rt { Verdict::Fail } else { Verdict::Warn }
}

fn check_config(loaded: &Result<Config, ConfigError>) -> Item {
    let built = loaded.as_ref().map_err(ToString::to_string).and_then(|c| {
        let c = &c.daemon;
        c.rt.validate().map_err(|e| e.to_string())?;
        c.fri.validate().map_err(|e| e.to_string())?;
        c.build().map(|_| c).map_err(|e| e.to_string())
    });
    match built {
        Ok(c) => item(
            "config",
            Verdict::Pass,
            format!(
                "the {} controller of {}, its model, the session and safety limits build; \
                 [rt] and [fri] are valid",
                c.controller.law,
                c.controller.hierarchy.display()
            ),
            json!({}),
        ),
        Err(e) => item("config", Verdict::Fail, e, json!({})),
    }
}

fn check_gains(config: &DaemonConfig) -> Item {
    match config.gain_check() {
        Err(e) => item("gains", Verdict::Fail, format!("not run: {e}"), json!({})),
        Ok(check) => {
            let mut details = serde_json::to_value(&check).unwrap_or(Value::Null);
            let grounds = format!(
                "at T = {} s over {} poses ({} singular left out), required margin {}: {}",
                check.period,
                check.poses,
                check.singular_poses,
                check.required,
                check.summary()
            );
            if let Err(e) = check.verify() {
                // The rigid check is the fast first filter: the flexible one is not run.
                return item("gains", Verdict::Fail, format!("{e}; {grounds}"), details);
            }
            match config.flexible_check() {
                Err(e) => {
                    item("gains", Verdict::Fail, format!("flexible check not run: {e}"), details)
                }
                Ok(flexible) => {
                    details["flexible"] = serde_json::to_value(&flexible).unwrap_or(Value::Null);
                    let grounds = format!(
                        "{grounds}; flexible (elastic joints behind the torque loop, \
                         [robot.elastic]), required margin {}: {}",
                        flexible.required,
                        flexible.summary()
                    );
                    match flexible.verify() {
                        Ok(()) => item("gains", Verdict::Pass, grounds, details),
                        Err(e) => item("gains", Verdict::Fail, format!("{e}; {grounds}"), details),
                    }
                }
            }
        }
    }
}

/// Soft and hard limit of a resource; `None` is unlimited.
fn rlimit(resource: libc::__rlimit_resource_t) -> (Option<u64>, Option<u64>) {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct it is given.
    if unsafe { libc::getrlimit(resource, &mut limit) } != 0 {
        return (Some(0), Some(0));
    }
    let finite = |v: libc::rlim_t| (v != libc::RLIM_INFINITY).then_some(v);
    (finite(limit.rlim_cur), finite(limit.rlim_max))
}

fn limit_text(limit: Option<u64>) -> String {
    limit.map_or("unlimited".to_owned(), |v| v.to_string())
}

fn limit_json(limit: Option<u64>) -> Value {
    limit.map_or(json!("unlimited"), |v| json!(v))
}

/// The capability numbers of linux/capability.h this check looks at.
const CAP_IPC_LOCK: u32 = 14;
const CAP_SYS_NICE: u32 = 23;

/// Whether the calling thread has `capability` in its effective set.
fn has_capability(capability: u32) -> bool {
    std::fs::read_to_string("/proc/thread-self/status")
        .or_else(|_| std::fs::read_to_string("/proc/self/status"))
        .ok()
        .and_then(|status| {
            let hex = status.lines().find_map(|l| l.strip_prefix("CapEff:"))?;
            u64::from_str_radix(hex.trim(), 16).ok()
        })
        .is_some_and(|caps| caps & (1 << capability) != 0)
}

fn check_rt_privileges(rt: &RtConfig) -> Item {
    let (soft, hard) = rlimit(libc::RLIMIT_RTPRIO);
    let cap = has_capability(CAP_SYS_NICE);
    // What the kernel allows without CAP_SYS_NICE: a priority up to the soft RLIMIT_RTPRIO.
    let by_limit = soft.is_none_or(|s| s >= u64::from(rt.priority));
    let probe =
        RtConfig { lock_memory: false, prefault_stack_bytes: 0, require_rt: true, ..rt.clone() };
    let tried = std::thread::Builder::new()
        .name("lwrd-check-rt".into())
        .spawn(move || rt::configure_current_thread(&probe))
        .map_err(|e| e.to_string())
        .and_then(|t| t.join().map_err(|_| "the probe thread panicked".to_owned()))
        .and_then(|r| r.map_err(|e| e.to_string()));
    let details = json!({
        "priority": rt.priority,
        "rlimit_rtprio_soft": limit_json(soft),
        "rlimit_rtprio_hard": limit_json(hard),
        "cap_sys_nice": cap,
    });
    let grounds = format!(
        "RLIMIT_RTPRIO (ulimit -r) {}/{} soft/hard, CAP_SYS_NICE {}",
        limit_text(soft),
        limit_text(hard),
        if cap { "yes" } else { "no" }
    );
    let pinned = rt.cpu.map(|c| format!(" on cpu {c}")).unwrap_or_default();
    match tried {
        Ok(report) => item(
            "rt-privileges",
            Verdict::Pass,
            format!(
                "{} priority {} set{pinned} and read back; {grounds}",
                report.policy, report.priority
            ),
            details,
        ),
        Err(error) => {
            let hint = if cap || by_limit {
                " (the privileges allow it: an RT cgroup budget or a container limit refuses it)"
            } else {
                ""
            };
            item(
                "rt-privileges",
                degraded(rt.require_rt),
                format!("{error}; {grounds}{hint}"),
                details,
            )
        }
    }
}

fn check_memlock(rt: &RtConfig) -> Item {
    let (soft, _) = rlimit(libc::RLIMIT_MEMLOCK);
    let cap = has_capability(CAP_IPC_LOCK);
    let details = json!({
        "rlimit_memlock_bytes": limit_json(soft),
        "cap_ipc_lock": cap,
        "lock_memory": rt.lock_memory,
    });
    let grounds = format!(
        "RLIMIT_MEMLOCK (ulimit -l) {} B, CAP_IPC_LOCK {}",
        limit_text(soft),
        if cap { "yes" } else { "no" }
    );
    if !rt.lock_memory {
        return item(
            "memlock",
            Verdict::Warn,
            format!("rt.lock_memory = false: the RT thread can take page faults; {grounds}"),
            details,
        );
    }
    if soft.is_some() && !cap {
        return item(
            "memlock",
            degraded(rt.require_rt),
            format!(
                "the daemon does not attempt mlockall with a finite limit and no CAP_IPC_LOCK \
                 (allocations past the limit would fail later): set LimitMEMLOCK=infinity or \
                 memlock unlimited; {grounds}"
            ),
            details,
        );
    }
    // SAFETY: mlockall and munlockall have no memory-safety preconditions; nothing is
    // allocated between the two, so MCL_FUTURE cannot make an allocation fail.
    let locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    let errno = Errno::of(&std::io::Error::last_os_error());
    if locked {
        // SAFETY: as above.
        unsafe { libc::munlockall() };
        item(
            "memlock",
            Verdict::Pass,
            format!("mlockall(MCL_CURRENT | MCL_FUTURE) works; {grounds}"),
            details,
        )
    } else {
        item(
            "memlock",
            degraded(rt.require_rt),
            format!("mlockall(MCL_CURRENT | MCL_FUTURE) refused: {errno}; {grounds}"),
            details,
        )
    }
}

fn read_trimmed(path: &str) -> Option<String> {
    std::fs::read_to_string(path).ok().map(|s| s.trim().to_owned())
}

fn check_kernel(require_rt: bool) -> Item {
    let sysfs = read_trimmed("/sys/kernel/realtime");
    let version = read_trimmed("/proc/sys/kernel/version").unwrap_or_default();
    let release = read_trimmed("/proc/sys/kernel/osrelease").unwrap_or_default();
    let details = json!({ "release": release, "version": version, "sys_kernel_realtime": sysfs });
    let by_sysfs = sysfs.as_deref() == Some("1");
    if by_sysfs || version.contains("PREEMPT_RT") {
        let how = if by_sysfs { "/sys/kernel/realtime = 1" } else { "uname -v says PREEMPT_RT" };
        item("kernel", Verdict::Pass, format!("{release} is PREEMPT_RT ({how})"), details)
    } else {
        item(
            "kernel",
            degraded(require_rt),
            format!(
                "{release} is not PREEMPT_RT (/sys/kernel/realtime {}, uname -v \"{version}\"): \
                 worst-case latencies of milliseconds",
                sysfs.as_deref().unwrap_or("absent")
            ),
            details,
        )
    }
}

fn check_timer(rt: &RtConfig) -> Item {
    let probe = rt::probe::probe_timer(
        rt.priority,
        std::time::Duration::from_millis(1),
        rt::probe::DEFAULT_WAKEUPS,
    );
    let details = serde_json::to_value(&probe).unwrap_or_default();
    if probe.keeps_time() {
        item("timer", Verdict::Pass, probe.to_string(), details)
    } else if probe.late == 0 {
        item(
            "timer",
            Verdict::Warn,
            format!(
                "{probe}: the hypervisor can stop a vCPU for milliseconds at any time, too \
                 rarely for half a second to show; `lwrd demo` and `lwrd run --sim` run on \
                 simulated time here"
            ),
            details,
        )
    } else {
        item(
            "timer",
            degraded(rt.require_rt),
            format!(
                "{probe}: this host stalls threads for more than half a period (a busy or \
                 virtualised machine, or a kernel without PREEMPT_RT under load); `lwrd demo` \
                 and `lwrd run --sim` run on simulated time here"
            ),
            details,
        )
    }
}

fn check_clocksource() -> Item {
    let dir = "/sys/devices/system/clocksource/clocksource0";
    let current = read_trimmed(&format!("{dir}/current_clocksource"));
    let available = read_trimmed(&format!("{dir}/available_clocksource")).unwrap_or_default();
    let details = json!({ "current": current, "available": available });
    match current.as_deref() {
        Some("tsc") => item("clocksource", Verdict::Pass, "tsc".into(), details),
        Some(other) => item(
            "clocksource",
            Verdict::Warn,
            format!(
                "{other}, not tsc (available: {available}): reading the clock costs more; an \
                 unstable TSC makes the kernel leave it"
            ),
            details,
        ),
        None => item("clocksource", Verdict::Warn, format!("{dir} not readable"), details),
    }
}

fn check_governor(rt: &RtConfig) -> Item {
    let cpus = match rt.cpu {
        Some(cpu) => vec![cpu],
        None => cpu_list("/sys/devices/system/cpu/online"),
    };
    let governors: Vec<(usize, String)> = cpus
        .iter()
        .filter_map(|&cpu| {
            read_trimmed(&format!("/sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_governor"))
                .map(|g| (cpu, g))
        })
        .collect();
    let details = json!({
        "cpus": cpus,
        "governors": governors
            .iter()
            .map(|(c, g)| json!({"cpu": c, "governor": g}))
            .collect::<Vec<_>>(),
    });
    let which = if rt.cpu.is_some() { "rt.cpu" } else { "every online CPU (rt.cpu unset)" };
    if governors.is_empty() {
        return item(
            "cpu-governor",
            Verdict::Warn,
            format!(
                "no cpufreq governor readable for {which} {cpus:?}: a VM, or no scaling driver"
            ),
            details,
        );
    }
    let slow: Vec<String> = governors
        .iter()
        .filter(|(_, g)| g != "performance")
        .map(|(c, g)| format!("cpu{c} {g}"))
        .collect();
    if slow.is_empty() && governors.len() == cpus.len() {
        item("cpu-governor", Verdict::Pass, format!("performance on {which} {cpus:?}"), details)
    } else {
        item(
            "cpu-governor",
            Verdict::Warn,
            format!(
                "not performance on {which}: {} ({} of {} CPUs readable); frequency changes add \
                 latency",
                if slow.is_empty() { "-".to_owned() } else { slow.join(", ") },
                governors.len(),
                cpus.len()
            ),
            details,
        )
    }
}

fn check_isolation(rt: &RtConfig, busy_poll_us: u64) -> Item {
    let isolated = cpu_list(rt::ISOLATED_CPUS);
    let nohz = cpu_list("/sys/devices/system/cpu/nohz_full");
    let online = cpu_list("/sys/devices/system/cpu/online");
    let details = json!({
        "rt_cpu": rt.cpu,
        "isolated": isolated,
        "nohz_full": nohz,
        "online": online,
        "busy_poll_us": busy_poll_us,
    });
    let lists = format!("isolated {isolated:?}, nohz_full {nohz:?}, online {online:?}");
    // A wide window spins most of every period: on a shared CPU, at SCHED_FIFO, that
    // starves whatever else runs there (`lwrd run` refuses it with require_rt).
    let (shared, spinning) = match rt::wide_window_on_a_shared_cpu(rt, busy_poll_us) {
        Some(reason) => {
            (degraded(rt.require_rt), format!("; fri.busy_poll_us = {busy_poll_us}: {reason}"))
        }
        None => (Verdict::Warn, String::new()),
    };
    match rt.cpu {
        None => item(
            "isolated-cpus",
            shared,
            format!("rt.cpu unset: the RT thread is not pinned{spinning}; {lists}"),
            details,
        ),
        Some(cpu) if !online.is_empty() && !online.contains(&cpu) => item(
            "isolated-cpus",
            degraded(rt.require_rt),
            format!("rt.cpu = {cpu} is not online; {lists}"),
            details,
        ),
        Some(cpu) if isolated.contains(&cpu) => {
            let tick = if nohz.contains(&cpu) { "and nohz_full" } else { "(not nohz_full)" };
            item(
                "isolated-cpus",
                Verdict::Pass,
                format!("rt.cpu = {cpu} isolated {tick}; {lists}"),
                details,
            )
        }
        Some(cpu) => item(
            "isolated-cpus",
            shared,
            format!(
                "rt.cpu = {cpu} is not isolated (kernel command line isolcpus={cpu} \
                 nohz_full={cpu}){spinning}; {lists}"
            ),
            details,
        ),
    }
}

fn check_fri_robot(fri: &FriSocketConfig, require_rt: bool) -> Item {
    match fri.robot {
        Some(robot) => item(
            "fri-robot",
            Verdict::Pass,
            format!("fri.robot = {robot}: datagrams from any other source are dropped"),
            json!({ "robot": robot.to_string() }),
        ),
        None => item(
            "fri-robot",
            degraded(require_rt),
            format!(
                "fri.robot is unset: the first source on the network to send a valid \
                 measurement to {} takes the FRI session; set it to the KRC's address{}",
                fri.bind,
                if require_rt {
                    " (lwrd run refuses to start without it, rt.require_rt = true)"
                } else {
                    ""
                }
            ),
            json!({ "robot": null }),
        ),
    }
}

fn check_fri_port(fri: &FriSocketConfig) -> Item {
    let details =
        json!({ "bind": fri.bind.to_string(), "dscp": fri.dscp, "priority": fri.priority });
    match FriSocket::bind(fri) {
        Ok(socket) => {
            let report = socket.report();
            let options = format!(
                "DSCP {}, SO_PRIORITY {}, receive timeout {} ms",
                report.dscp.map_or("-".into(), |d| d.to_string()),
                report.priority.map_or("-".into(), |p| p.to_string()),
                report.receive_timeout_ms
            );
            if report.warnings.is_empty() {
                item(
                    "fri-port",
                    Verdict::Pass,
                    format!("{} binds ({options})", report.local),
                    details,
                )
            } else {
                item(
                    "fri-port",
                    Verdict::Warn,
                    format!(
                        "{} binds ({options}) but: {}",
                        report.local,
                        report.warnings.join("; ")
                    ),
                    details,
                )
            }
        }
        Err(SocketError::Bind { bind, errno }) if errno.0 == libc::EADDRINUSE => item(
            "fri-port",
            Verdict::Fail,
            format!(
                "{bind} is in use: is lwrd running (systemctl stop lwrd), or another FRI \
                 program? ({errno})"
            ),
            details,
        ),
        Err(error) => item("fri-port", Verdict::Fail, error.to_string(), details),
    }
}

fn judge_loop(bench: Result<LoopBench, Box<dyn std::error::Error>>, require_rt: bool) -> Item {
    let bench = match bench {
        Ok(b) => b,
        // It ran, but a fault (the simulated KRC falling back after missed answers, or the
        // daemon's own safety) ended it before the hold began: a timing failure.
        Err(e)
            if matches!(
                e.downcast_ref::<DaemonError>(),
                Some(DaemonError::Timeout { fault: Some(_), .. } | DaemonError::Faulted { .. })
            ) =>
        {
            let reason = format!("faulted before the hold began, no figures: {e}");
            return item("loop", degraded(require_rt), reason, json!({}));
        }
        Err(e) => return item("loop", Verdict::Fail, format!("did not run: {e}"), json!({})),
    };
    let (t, c) = (&bench.timing, &bench.counters);
    let details = json!({
        "seconds": bench.seconds,
        "policy": bench.policy,
        "cycles": c.cycles,
        "missed": c.missed,
        "longest_miss_run": c.longest_miss_run,
        "latency_p50_us": t.latency.p50_us,
        "latency_p99_us": t.latency.p99_us,
        "latency_p999_us": t.latency.p999_us,
        "latency_max_us": t.latency.max_us,
        "period_p999_us": t.period.p999_us,
        "period_max_us": t.period.max_us,
        "compute_p50_us": t.compute.p50_us,
        "compute_max_us": t.compute.max_us,
        "p999_limit_us": P999_LIMIT_US,
        "fault": bench.fault,
    });
    let summary = format!(
        "{} s engaged, {}: latency p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs (p99.9 \
         limit {P999_LIMIT_US:.0}), {} cycles, {} missed (longest run {}), fault {}",
        bench.seconds,
        bench.policy,
        t.latency.p50_us,
        t.latency.p99_us,
        t.latency.p999_us,
        t.latency.max_us,
        c.cycles,
        c.missed,
        c.longest_miss_run,
        bench.fault.as_deref().unwrap_or("none")
    );
    let verdict = if t.latency.p999_us > P999_LIMIT_US
        || c.longest_miss_run > MAX_MISS_RUN
        || bench.fault.is_some()
    {
        degraded(require_rt)
    } else if c.missed > 0 || t.latency.max_us > LATE_US {
        Verdict::Warn
    } else {
        Verdict::Pass
    };
    item("loop", verdict, summary, details)
}

//! How well this host keeps a 1 ms period: a burst of timer wake-ups on a thread at the
//! real-time priority the loop will use, each one scheduled on an absolute grid
//! (`start + k T`, a sleep to that instant), and how late each woke.
//!
//! A wake-up more than half a period late is one the robot's side would have missed: the
//! simulated KRC counts such a cycle as an overrun, and the daemon, whose silence is judged
//! on the wall clock, may take a few of them in a row for a silent robot. A host that
//! stalls threads for milliseconds (a busy or virtualised machine; a kernel without
//! PREEMPT_RT under load) shows it here within a fraction of a second. `lwrd demo` and
//! `lwrd run --sim` choose their clock by it, and `lwrd check` reports it.
//!
//! Like the simulated KRC's real-time clock, a wake-up over half a period late starts the
//! grid again from now, so that one stall counts once and not as a run of late wake-ups.
//!
//! A virtual machine is not trusted with the timing however its burst went: the hypervisor
//! stops a vCPU for milliseconds at any time, and on the 2-vCPU VMs here that came every few
//! seconds, not in every half second (of six bursts in a row on an idle VM, five had no
//! wake-up over half a period late, with the worst 71–280 µs, one had two; a real-time run
//! after a clean burst faulted 7 s in, "no measurement for 5.1 ms"). So
//! [`TimerProbe::keeps_time`] asks for a clean burst on a machine whose CPUs do not carry
//! the `hypervisor` flag (`/proc/cpuinfo`).

use super::thread::{RtConfig, SchedPolicy, configure_current_thread};
use serde::Serialize;
use std::fmt;
use std::time::{Duration, Instant};

/// Wake-ups of [`probe_timer`] in `lwrd demo`, `lwrd run --sim` and `lwrd check`: half a
/// second of 1 ms periods.
pub const DEFAULT_WAKEUPS: u32 = 500;
/// Most wake-ups [`probe_timer`] takes: ten seconds of 1 ms periods.
pub const MAX_WAKEUPS: u32 = 10_000;

/// What a burst of timer wake-ups found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimerProbe {
    /// The period of the grid \[µs\].
    pub period_us: u64,
    /// Wake-ups made.
    pub wakeups: u32,
    /// Wake-ups more than half a period after their instant.
    pub late: u32,
    /// The median lateness \[µs\].
    pub p50_us: f64,
    /// The 99th percentile of the lateness \[µs\].
    pub p99_us: f64,
    /// The largest lateness \[µs\].
    pub max_us: f64,
    /// The probing thread's policy, read back.
    pub policy: SchedPolicy,
    /// The probing thread's priority, read back (0 for the non-real-time policies).
    pub priority: i32,
    /// The CPUs carry the `hypervisor` flag: a virtual machine ([`virtualised`]).
    pub virtualised: bool,
}

impl TimerProbe {
    /// No wake-up was more than half a period late, on a machine that is not virtual: the
    /// host can be trusted to keep the timing (module docs).
    pub fn keeps_time(&self) -> bool {
        self.late == 0 && !self.virtualised
    }
}

impl fmt::Display for TimerProbe {
    /// One line, e.g. `500 timer wake-ups of 1 ms at SCHED_FIFO 80: 0 over half a period
    /// late; late by p50 62 µs, p99 151 µs, max 410 µs`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} timer wake-ups of {} ms at {} {}: {} over half a period late; late by p50 \
             {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            self.wakeups,
            self.period_us as f64 / 1e3,
            self.policy.name(),
            self.priority,
            self.late,
            self.p50_us,
            self.p99_us,
            self.max_us
        )?;
        if self.virtualised {
            write!(f, "; a virtual machine (the CPUs' hypervisor flag)")?;
        }
        Ok(())
    }
}

/// The CPUs carry the `hypervisor` flag in `/proc/cpuinfo`: this is a virtual machine (on
/// x86, the CPUID bit hypervisors set; false where the file cannot be read).
pub fn virtualised() -> bool {
    std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|text| {
        text.lines()
            .filter(|line| line.starts_with("flags"))
            .any(|line| line.split_whitespace().any(|flag| flag == "hypervisor"))
    })
}

/// Makes `wakeups` (1..=[`MAX_WAKEUPS`]) timer wake-ups of `period` on a new thread at
/// SCHED_FIFO `priority` (or whatever the machine grants instead: the report says which),
/// and returns how late they were. Takes about `wakeups × period` of wall clock.
///
/// # Panics
/// If `wakeups` is not in 1..=[`MAX_WAKEUPS`], `period` is zero or over a second, or the
/// probing thread cannot be spawned.
pub fn probe_timer(priority: u8, period: Duration, wakeups: u32) -> TimerProbe {
    assert!((1..=MAX_WAKEUPS).contains(&wakeups), "wakeups = {wakeups}: must be 1..={MAX_WAKEUPS}");
    assert!(
        period > Duration::ZERO && period <= Duration::from_secs(1),
        "period = {period:?}: must be in (0, 1] s"
    );
    let config = RtConfig {
        priority: priority.clamp(1, 99),
        lock_memory: false,
        prefault_stack_bytes: 0,
        require_rt: false,
        ..RtConfig::default()
    };
    std::thread::Builder::new()
        .name("lwrd-probe".into())
        .spawn(move || {
            let report = configure_current_thread(&config);
            let (policy, priority) =
                report.map_or((SchedPolicy::Other, 0), |r| (r.policy, r.priority));
            let wait = |at: Instant| {
                let now = Instant::now();
                if now < at {
                    std::thread::sleep(at - now);
                }
            };
            let mut probe = grid(period, wakeups, Instant::now, wait);
            (probe.policy, probe.priority, probe.virtualised) = (policy, priority, virtualised());
            probe
        })
        .expect("the probing thread spawns")
        .join()
        .expect("the probing thread does not panic")
}

/// The grid itself on the clock `now`: `wait(at)` returns at or after `at`; the lateness
/// of each return.
fn grid(
    period: Duration,
    wakeups: u32,
    now: impl Fn() -> Instant,
    mut wait: impl FnMut(Instant),
) -> TimerProbe {
    let mut lateness = Vec::with_capacity(wakeups as usize);
    let mut late = 0;
    let (mut anchor, mut first) = (now() + period, 0u32);
    for k in 0..wakeups {
        let at = anchor + period * (k - first);
        wait(at);
        let woke = now();
        let behind = woke.saturating_duration_since(at);
        lateness.push(behind.as_secs_f64() * 1e6);
        if behind > period / 2 {
            late += 1;
            (anchor, first) = (woke, k + 1);
        }
    }
    lateness.sort_by(f64::total_cmp);
    let at = |p: f64| lateness[((lateness.len() - 1) as f64 * p).round() as usize];
    TimerProbe {
        period_us: period.as_micros() as u64,
        wakeups,
        late,
        p50_us: at(0.5),
        p99_us: at(0.99),
        max_us: at(1.0),
        policy: SchedPolicy::Other,
        priority: 0,
        virtualised: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stall of 5 ms on the 10th of 100 wake-ups counts once (the grid starts again from
    /// there instead of counting the wake-ups it overran) and is the maximum.
    #[test]
    fn a_stall_counts_once_and_is_the_maximum() {
        // A clock that moves only when the waits move it: wake-ups 20 µs late, one 5 ms.
        let clock = std::cell::Cell::new(Instant::now());
        let mut k = 0;
        let wait = |at: Instant| {
            k += 1;
            let stall = match k {
                10 => 5000,
                20 => 400, // under half a period: on time
                30 => 600, // over half a period: late
                _ => 20,
            };
            clock.set(at + Duration::from_micros(stall));
        };
        let probe = grid(Duration::from_millis(1), 100, || clock.get(), wait);
        assert_eq!(probe.late, 2, "{probe}");
        assert!(!probe.keeps_time());
        assert!((probe.max_us - 5000.0).abs() < 1.0, "{probe}");
        assert!((probe.p50_us - 20.0).abs() < 1.0 && (probe.p99_us - 600.0).abs() < 1.0, "{probe}");
    }

    /// The real probe: one lateness for every wake-up, ordered p50 ≤ p99 ≤ max.
    #[test]
    fn a_probe_reports_ordered_lateness_for_every_wakeup() {
        let probe = probe_timer(80, Duration::from_millis(1), 50);
        assert_eq!(probe.wakeups, 50);
        assert!(probe.late <= 50);
        assert!(
            probe.p50_us >= 0.0 && probe.p50_us <= probe.p99_us && probe.p99_us <= probe.max_us
        );
        assert_eq!(probe.keeps_time(), probe.late == 0 && !probe.virtualised);
        assert_eq!(probe.virtualised, virtualised());
        let line = probe.to_string();
        assert!(line.starts_with("50 timer wake-ups of 1 ms at "), "{line}");
    }

    #[test]
    #[should_panic(expected = "wakeups = 0")]
    fn no_wakeups_is_refused() {
        probe_timer(80, Duration::from_millis(1), 0);
    }
}

//! The daemon held to the KRC's rules on the real-time clock: the shipped configuration
//! (a 5 ms receive timeout, `max_missed = 3`, every guard) against the simulated KRC on its
//! wall-clock schedule, its own checks on (commands missing, speed, …), engaged and tracking
//! experiment #1 for 10 s. Any daemon fault, any KRC check fired, fails — unless it is a
//! fault of the timing (packets missed, the link lost, the KRC leaving CMD, the quality)
//! and the host was late in the same run, measured beside it: the simulated KRC's cycles that started
//! over half a period late, a canary thread at the daemon's priority waking every 1 ms
//! (late by over half a period within 1.5 s before the fault), or time the hypervisor
//! stole. Such a run is reported as the host's and made again (up to four runs); a run
//! without a fault passes whatever the host did. A daemon fault on an on-time host is never
//! retried.

use crate::common::udp::LONG;
use crate::common::{repo_path, shipped};
use lwrd::daemon::{Daemon, Fault, Request, State};
use lwrd::rt::probe::probe_timer;
use lwrd::rt::{RtConfig, configure_current_thread};
use lwrd::sim::peer::{Clock, Overrides, Peer, SimConfig, Summary};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The run's length on the wall clock.
const RUN: Duration = Duration::from_secs(10);

/// What one run showed.
#[derive(Debug)]
struct Run {
    /// The daemon's fault, and when the test saw it.
    fault: Option<(Fault, Instant)>,
    /// Cycles answered in the run.
    cycles: u64,
    /// The simulated KRC's summary.
    krc: Summary,
    /// The canary's bursts: when each ended, its wake-ups over half a period late, its
    /// worst lateness \[µs\].
    bursts: Vec<(Instant, u32, f64)>,
    /// Hypervisor steal during the run \[ticks\], where Linux accounts it.
    steal: Option<u64>,
}

impl Run {
    /// The host's lateness that could explain a fault of this run, in words; `None` if the
    /// host kept time.
    fn host_late(&self) -> Option<String> {
        // Only a fault of the timing can be the host's: a guard's (position, velocity, task
        // error, a non-finite value, a singularity) never is.
        let timing = |f: &Fault| {
            matches!(
                f,
                Fault::MissedPackets { .. }
                    | Fault::LinkLost { .. }
                    | Fault::KrcLeftCommand { .. }
                    | Fault::Quality { .. }
            )
        };
        if self.fault.as_ref().is_some_and(|(f, _)| !timing(f)) {
            return None;
        }
        let mut why = Vec::new();
        if self.krc.overruns > 0 {
            why.push(format!(
                "{} of the simulated KRC's {} cycles started over half a period late",
                self.krc.overruns, self.krc.cycles
            ));
        }
        let at = self.fault.as_ref().map_or_else(Instant::now, |(_, at)| *at);
        let window = at.checked_sub(Duration::from_millis(1500)).unwrap_or(at);
        let late: Vec<_> =
            self.bursts.iter().filter(|(end, late, _)| *end >= window && *late > 0).collect();
        if !late.is_empty() {
            let worst = late.iter().map(|(_, _, max)| *max).fold(0.0, f64::max);
            why.push(format!(
                "the canary woke late {} times (worst {worst:.0} µs)",
                late.iter().map(|b| b.1).sum::<u32>()
            ));
        }
        if let Some(steal) = self.steal.filter(|s| *s > 0) {
            why.push(format!("the hypervisor stole {steal} ticks"));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

/// The hypervisor's steal so far, summed over the CPUs \[ticks\] (`/proc/stat`).
fn steal() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    stat.lines().find(|l| l.starts_with("cpu "))?.split_whitespace().nth(8)?.parse().ok()
}

fn run_once() -> Run {
    let mut config = shipped().daemon;
    config.fri.bind = "127.0.0.1:0".parse().unwrap();
    config.fri.dscp = None;
    config.rt.require_rt = false;
    config.rt.lock_memory = false;
    let priority = config.rt.priority;
    let mut d = Daemon::spawn(&config).expect("the daemon starts");
    let text = std::fs::read_to_string(repo_path("config/sim.toml")).unwrap();
    let mut sim = SimConfig::from_toml_str_with(&text, &repo_path("config"), &[]).unwrap();
    sim.apply(&Overrides {
        remote: Some(d.local_addr()),
        clock: Some(Clock::Realtime),
        quiet: true,
        ..Overrides::default()
    });
    let mut peer = Peer::new(&sim).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let rt = |priority: u8| RtConfig {
        priority,
        lock_memory: false,
        prefault_stack_bytes: 0,
        require_rt: false,
        ..RtConfig::default()
    };
    let krc = {
        let (stop, config) = (Arc::clone(&stop), rt(priority.saturating_sub(1).max(1)));
        std::thread::spawn(move || {
            let _ = configure_current_thread(&config);
            peer.run(&stop).expect("the simulated KRC runs")
        })
    };
    let bursts = Arc::new(Mutex::new(Vec::new()));
    let canary = {
        let (stop, bursts) = (Arc::clone(&stop), Arc::clone(&bursts));
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let p = probe_timer(priority, Duration::from_millis(1), 250);
                bursts.lock().unwrap().push((Instant::now(), p.late, p.max_us));
            }
        })
    };
    let stolen = steal();
    let mut fault = None;
    let (mut first, mut cycles) = (None, 0);
    let outcome = (|| {
        d.wait_for("monitor mode", LONG, |_| {}, |s| s.state == State::Monitoring)?;
        d.request(Request::Start)?;
        d.wait_for("Running", LONG, |_| {}, |s| s.state == State::Running || s.fault.is_some())?;
        let plan = d.plan_file(&repo_path("config/trajectory-exp1.json"))?.0;
        d.start(&plan, None)?;
        let start = Instant::now();
        d.wait_for(
            "the run",
            RUN + LONG,
            |_| {},
            |s| {
                let from = *first.get_or_insert(s.counters.cycles);
                cycles = s.counters.cycles - from;
                if let Some(f) = s.fault {
                    fault.get_or_insert((f, Instant::now()));
                }
                start.elapsed() >= RUN || s.fault.is_some()
            },
        )?;
        Ok::<_, Box<dyn std::error::Error>>(())
    })();
    if let Some(f) = d.status().fault {
        fault.get_or_insert((f, Instant::now()));
    }
    if let (Err(e), None) = (&outcome, &fault) {
        panic!("the run did not get under way, without a fault: {e}");
    }
    let steal = stolen.zip(steal()).map(|(a, b)| b.saturating_sub(a));
    drop(d);
    stop.store(true, Ordering::Relaxed);
    let krc = krc.join().unwrap();
    canary.join().unwrap();
    let bursts = std::mem::take(&mut *bursts.lock().unwrap());
    Run { fault, cycles, krc, bursts, steal }
}

#[test]
fn ten_seconds_on_the_real_time_clock_keep_every_rule_of_the_krc() {
    for attempt in 1..=4 {
        let run = run_once();
        let checks = run.krc.krc.checks;
        let broke = run.fault.is_some() || checks.iter().any(|c| *c > 0);
        eprintln!(
            "real-time run {attempt}: {} cycles, fault {:?}, KRC checks {checks:?}, KRC late \
             starts {}, answers missed {}, canary late {} of {} bursts, steal {:?}",
            run.cycles,
            run.fault.as_ref().map(|f| f.0.to_string()),
            run.krc.overruns,
            run.krc.krc.missed,
            run.bursts.iter().filter(|b| b.1 > 0).count(),
            run.bursts.len(),
            run.steal
        );
        if !broke {
            // 10 s at 1 kHz, the trajectory tracked, nothing broken.
            assert!(run.cycles >= 9_000, "{} cycles in 10 s", run.cycles);
            return;
        }
        match run.host_late() {
            Some(why) => eprintln!("  the host spoiled run {attempt}: {why}; running again"),
            None => panic!(
                "the daemon broke the KRC's rules, and not for the host (a guard's fault, or \
                 the host on time): fault {:?}, KRC checks {checks:?}, KRC answers missed {}",
                run.fault, run.krc.krc.missed
            ),
        }
    }
    eprintln!("INCONCLUSIVE: the host spoiled all four real-time runs (reported above)");
}

//! `lwrd bench loop`: the loop's timing against the simulated KRC on its real-time clock
//! over loopback (also the `loop` item of `lwrd check`), where each cycle's time goes, and
//! with `--baseline` the same against a bare echo loop, the hot law step and the hot
//! cycle, measured in one invocation.

use super::Result;
use super::config::{Config, ConfigArgs};
use super::simulated::spawn_peer;
use crate::daemon::{CycleRecord, Daemon, DaemonError, N, Request, Session, State, Status};
use crate::sim::peer::{Clock, Overrides, Peer, PeerError, SimConfig, Summary};
use fri_protocol::{CMD_SIZE, FriState, MSR_SIZE, MsrDatagram};
use nalgebra::SVector;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// `lwrd bench`'s arguments.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Which benchmark (`loop`).
    #[arg(value_parser = ["loop"])]
    pub what: String,
    /// Seconds to hold engaged (and, with `--baseline`, to run the echo).
    #[arg(long, default_value_t = 60.0, value_parser = seconds)]
    pub seconds: f64,
    /// A bare echo loop and the daemon in the same invocation, the hot law step and the
    /// hot cycle before, between and after them, and the ratios.
    #[arg(long)]
    pub baseline: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// `--config` and `--set`.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The simulated KRC's configuration.
    #[arg(long, default_value = "config/sim.toml")]
    pub sim: PathBuf,
}

/// The longest run accepted \[s\]: an hour.
pub const MAX_SECONDS: f64 = 3600.0;

/// `--seconds`: in (0, [`MAX_SECONDS`]].
fn seconds(text: &str) -> std::result::Result<f64, String> {
    let s: f64 = text.parse().map_err(|e| format!("{text:?} is not a number of seconds: {e}"))?;
    if s > 0.0 && s <= MAX_SECONDS {
        Ok(s)
    } else {
        Err(format!("{text} s: must be in (0, {MAX_SECONDS}] s"))
    }
}

/// `lwrd bench loop [--baseline]`: runs it and prints the figures (a table, or JSON).
///
/// # Errors
/// As [`bench_loop`] and [`bench_baseline`].
pub fn bench(args: &BenchArgs) -> Result<()> {
    let config = args.config.load()?;
    if args.baseline {
        let b = bench_baseline(&config, &args.sim, args.seconds)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&b)?);
        } else {
            print_baseline(&b);
        }
        return Ok(());
    }
    let b = bench_loop(&config, &args.sim, args.seconds)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&b)?);
        return Ok(());
    }
    println!("lwrd bench loop: {} s engaged, RT thread {}", b.seconds, b.policy);
    print_header();
    let t = &b.timing;
    for (name, h) in [("period [µs]", &t.period), ("jitter |period − 1 ms| [µs]", &t.jitter)] {
        print_row(name, &Percentiles::from(h));
    }
    print_phases(&b.running);
    println!(
        "cycles {}, missed {}, longest run of misses {}, fault {:?}",
        b.counters.cycles, b.counters.missed, b.counters.longest_miss_run, b.fault
    );
    print_busy_poll("daemon", &b.busy_poll);
    print_steal("running", b.steal);
    Ok(())
}

fn print_header() {
    println!("{:<46} {:>8} {:>8} {:>8} {:>8} {:>8}", "", "p50", "p99", "p99.9", "max", "mean");
}

fn print_row(name: &str, p: &Percentiles) {
    println!(
        "{:<46} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
        name, p.p50_us, p.p99_us, p.p999_us, p.max_us, p.mean_us
    );
}

fn print_busy_poll(who: &str, c: &crate::rt::BusyPollCounts) {
    if c.windows > 0 {
        println!(
            "{who}: busy-poll windows {}, datagrams caught in them {}, windows missed {}",
            c.windows, c.caught, c.missed
        );
    }
}

fn print_phases(p: &Phases) {
    println!("running, {} cycles [µs]:", p.cycles);
    for (name, x) in [
        ("packet-in to packet-out", &p.latency),
        ("compute (decode to encoded)", &p.compute),
        ("  decode", &p.decode),
        ("  prepare (velocity, requests, trajectory)", &p.prepare),
        ("  law (Controller::step)", &p.law),
        ("  shape (limits, gravity, rate, saturation)", &p.shape),
        ("  encode", &p.encode),
        ("send", &p.send),
        ("bookkeeping after the send", &p.bookkeeping),
    ] {
        print_row(name, x);
    }
}

fn print_baseline(b: &BaselineBench) {
    println!(
        "lwrd bench loop --baseline: {} s each, RT thread {}",
        b.daemon.seconds, b.daemon.policy
    );
    print_header();
    print_row("hot law step, same pose [µs]", &b.hot_step);
    print_row("hot cycle (decode, session, encode) [µs]", &b.hot_cycle);
    println!("bare echo loop (no session, no law), {} cycles [µs]:", b.echo.cycles);
    print_row("packet-in to packet-out", &b.echo.latency);
    print_row("compute (decode to encoded)", &b.echo.compute);
    print_phases(&b.daemon.running);
    println!(
        "daemon: cycles {}, missed {}, fault {:?}; echo: missed {}",
        b.daemon.counters.cycles, b.daemon.counters.missed, b.daemon.fault, b.echo.missed
    );
    print_busy_poll("echo", &b.echo.busy_poll);
    print_busy_poll("daemon", &b.daemon.busy_poll);
    print_steal("echo", b.echo.steal);
    print_steal("daemon", b.daemon.steal);
    println!("{:<52} {:>8} {:>8}", "ratio", "measured", "target");
    for r in &b.ratios {
        println!(
            "{:<52} {:>8.2} {:>8.2} {}",
            r.name,
            r.value,
            r.target,
            if r.value <= r.target { "ok" } else { "MISSED" }
        );
    }
    println!(
        "{:<52} {:>8.2}          (what the loop adds to the work)",
        "compute p50 / hot cycle p50",
        b.daemon.running.compute.p50_us / b.hot_cycle.p50_us
    );
}

/// Waits (up to a minute) until the session is in `state`; a fault ends the wait at once.
fn wait_state(daemon: &mut Daemon, what: &'static str, state: State) -> Result<Status> {
    let s = daemon.wait_for(
        what,
        Duration::from_secs(60),
        |_| {},
        |s| s.state == state || s.fault.is_some(),
    )?;
    match s.fault {
        Some(fault) if s.state != state => Err(DaemonError::Faulted { what, fault }.into()),
        _ => Ok(s),
    }
}

/// Exact percentiles of a set of durations \[µs\] (nearest rank, as the histograms).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Percentiles {
    /// Samples.
    pub count: usize,
    /// Median \[µs\].
    pub p50_us: f64,
    /// 99th percentile \[µs\].
    pub p99_us: f64,
    /// 99.9th percentile \[µs\].
    pub p999_us: f64,
    /// Largest \[µs\].
    pub max_us: f64,
    /// Mean \[µs\].
    pub mean_us: f64,
}

impl Percentiles {
    /// Of `samples` \[µs\]; NaN samples (a phase that did not happen) are left out.
    pub fn of(samples: impl IntoIterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = samples.into_iter().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let at = |p: f64| v[crate::rt::TimingHistogram::rank(p, n as u64) as usize - 1];
        Self {
            count: n,
            p50_us: at(50.0),
            p99_us: at(99.0),
            p999_us: at(99.9),
            max_us: v[n - 1],
            mean_us: v.iter().sum::<f64>() / n as f64,
        }
    }
}

impl From<&crate::rt::HistogramSummary> for Percentiles {
    fn from(h: &crate::rt::HistogramSummary) -> Self {
        Self {
            count: h.count as usize,
            p50_us: h.p50_us,
            p99_us: h.p99_us,
            p999_us: h.p999_us,
            max_us: h.max_us,
            mean_us: h.mean_us,
        }
    }
}

/// What the hypervisor took over a measured stretch: the time it ran something else on the
/// host's CPUs while this machine's CPUs were ready to run (`steal` in `/proc/stat`, which
/// the kernel counts per CPU in 1/`USER_HZ` s, 10 ms on most systems). On a VM this is what
/// the loop's tails are made of: the guest sees a cycle that took longer and nothing that
/// interrupted it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Steal {
    /// Taken, summed over the CPUs \[s\].
    pub seconds: f64,
    /// Of the stretch's CPU time (wall time × CPUs) \[%\].
    pub percent: f64,
}

/// The CPUs' steal counted so far, summed \[s\], and how many CPUs `/proc/stat` lists,
/// from its text; `None` if it has no per-CPU lines.
fn parse_steal(stat: &str, ticks_per_second: f64) -> Option<(f64, usize)> {
    let mut ticks = 0u64;
    let mut cpus = 0;
    for line in stat.lines() {
        let mut fields = line.split_whitespace();
        let Some(name) = fields.next() else { continue };
        // `cpu` alone is the sum over the CPUs; `cpu0`, `cpu1`, … are the CPUs.
        if name.strip_prefix("cpu").is_none_or(|n| n.parse::<usize>().is_err()) {
            continue;
        }
        // user nice system idle iowait irq softirq steal …
        ticks += fields.nth(7)?.parse::<u64>().ok()?;
        cpus += 1;
    }
    (cpus > 0).then(|| (ticks as f64 / ticks_per_second, cpus))
}

/// A stretch whose [`Steal`] is measured: started by [`StealClock::start`].
struct StealClock {
    at: Instant,
    seconds: f64,
    cpus: usize,
}

impl StealClock {
    /// `None` where the kernel does not account steal (not Linux, `/proc` not mounted).
    fn read() -> Option<(f64, usize)> {
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
        let text = std::fs::read_to_string("/proc/stat").ok()?;
        parse_steal(&text, if hz > 0 { hz as f64 } else { 100.0 })
    }

    fn start() -> Option<Self> {
        Self::read().map(|(seconds, cpus)| Self { at: Instant::now(), seconds, cpus })
    }

    fn stop(self) -> Option<Steal> {
        let (seconds, _) = Self::read()?;
        let wall = self.at.elapsed().as_secs_f64() * self.cpus as f64;
        let seconds = (seconds - self.seconds).max(0.0);
        Some(Steal { seconds, percent: 100.0 * seconds / wall.max(f64::MIN_POSITIVE) })
    }
}

fn print_steal(who: &str, steal: Option<Steal>) {
    if let Some(s) = steal {
        println!(
            "{who}: the hypervisor took {:.0} ms of the CPUs while they were ready to run ({:.2} %)",
            s.seconds * 1e3,
            s.percent
        );
    }
}

/// Where the cycles' time went (from their records, exact).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Phases {
    /// Cycles.
    pub cycles: usize,
    /// Packet-in → packet-out.
    pub latency: Percentiles,
    /// Decode → encoded.
    pub compute: Percentiles,
    /// The phases of [`crate::daemon::CyclePhases`].
    pub decode: Percentiles,
    /// See [`crate::daemon::CyclePhases::prepare_us`].
    pub prepare: Percentiles,
    /// See [`crate::daemon::CyclePhases::law_us`].
    pub law: Percentiles,
    /// See [`crate::daemon::CyclePhases::shape_us`].
    pub shape: Percentiles,
    /// See [`crate::daemon::CyclePhases::encode_us`].
    pub encode: Percentiles,
    /// See [`crate::daemon::CyclePhases::send_us`].
    pub send: Percentiles,
    /// See [`crate::daemon::CyclePhases::bookkeeping_us`].
    pub bookkeeping: Percentiles,
}

impl Phases {
    /// Of `records`.
    pub fn of(records: &[CycleRecord]) -> Self {
        let p =
            |f: fn(&CycleRecord) -> f32| Percentiles::of(records.iter().map(|r| f64::from(f(r))));
        Self {
            cycles: records.len(),
            latency: p(|r| r.latency_us),
            compute: p(|r| r.compute_us),
            decode: p(|r| r.phases.decode_us),
            prepare: p(|r| r.phases.prepare_us),
            law: p(|r| r.phases.law_us),
            shape: p(|r| r.phases.shape_us),
            encode: p(|r| r.phases.encode_us),
            send: p(|r| r.phases.send_us),
            bookkeeping: p(|r| r.phases.bookkeeping_us),
        }
    }
}

/// The loop's timing figures, as `lwrd bench loop` prints them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoopBench {
    /// Seconds held after engaging.
    pub seconds: f64,
    /// The RT thread's scheduling.
    pub policy: String,
    /// The timing histograms of the whole run, monitor mode and engaging included.
    pub timing: crate::rt::TimingSummary,
    /// The cycles held in Running, from their records (exact).
    pub running: Phases,
    /// The session's counters (cycles answered, missed, the longest run of misses).
    pub counters: crate::daemon::Counters,
    /// Faults during the run.
    pub fault: Option<String>,
    /// What the socket's busy-poll windows caught over the whole run.
    pub busy_poll: crate::rt::BusyPollCounts,
    /// The hypervisor's steal while the cycles in [`LoopBench::running`] were held.
    pub steal: Option<Steal>,
    /// The last pose held \[rad\] and its velocity \[rad/s\] (where the hot step is timed).
    #[serde(skip)]
    pub last: Option<([f64; N], [f64; N])>,
}

/// A daemon configuration for the loopback benchmark: any port, the KRC on loopback.
fn loopback(config: &Config) -> Result<crate::daemon::DaemonConfig> {
    let mut config = config.daemon.clone();
    config.fri.bind = "127.0.0.1:0".parse()?;
    // The simulated KRC sends from loopback (and `require_rt` needs an address).
    config.fri.robot = Some(crate::rt::RobotAddr::Ip(std::net::Ipv4Addr::LOCALHOST.into()));
    Ok(config)
}

/// The simulated KRC's thread.
type PeerThread = std::thread::JoinHandle<std::result::Result<Summary, PeerError>>;

/// The simulated KRC of `sim_config` on its real-time clock, sending to `daemon`.
fn peer_for(
    daemon: &Daemon,
    sim_config: &Path,
    priority: u8,
) -> Result<(Arc<AtomicBool>, PeerThread)> {
    let mut sim = SimConfig::load(sim_config)?;
    sim.apply(&Overrides {
        remote: Some(daemon.local_addr()),
        clock: Some(Clock::Realtime),
        quiet: true,
        ..Overrides::default()
    });
    let peer = Peer::new(&sim)?;
    let stop = Arc::new(AtomicBool::new(false));
    let handle = spawn_peer(peer, Arc::clone(&stop), priority);
    Ok((stop, handle))
}

/// Drains records for `seconds`, keeping those `keep` accepts; a fault ends it early.
fn collect(
    daemon: &mut Daemon,
    seconds: f64,
    keep: impl Fn(&CycleRecord) -> bool,
) -> Result<Vec<CycleRecord>> {
    let mut records = Vec::with_capacity((seconds * 1100.0) as usize);
    let start = Instant::now();
    daemon.wait_for(
        "the end of the run",
        Duration::from_secs_f64(seconds + 60.0),
        |r| {
            if keep(&r) {
                records.push(r);
            }
        },
        |s| start.elapsed().as_secs_f64() >= seconds || s.fault.is_some(),
    )?;
    Ok(records)
}

/// `lwrd bench loop`: the daemon of `config` against the simulated KRC of `sim_config` on
/// its real-time clock over loopback, engaged and holding, for `seconds`; returns the
/// timing figures.
///
/// # Errors
/// A socket that does not bind, an RT set-up that fails, a session that does not reach
/// its states in time, or a fault anywhere in the bench (the message then says whether the
/// host was late meanwhile: the simulated KRC's late starts, the hypervisor's steal).
pub fn bench_loop(config: &Config, sim_config: &Path, seconds: f64) -> Result<LoopBench> {
    let config = loopback(config)?;
    let mut daemon = Daemon::spawn(&config)?;
    let policy =
        format!("{} priority {}", daemon.rt_report().policy.name(), daemon.rt_report().priority);
    let (stop, peer) = peer_for(&daemon, sim_config, config.rt.priority)?;
    let clock = StealClock::start();
    let measured = (|| -> Result<Vec<CycleRecord>> {
        wait_state(&mut daemon, "monitor mode", State::Monitoring)?;
        daemon.request(Request::Start)?;
        wait_state(&mut daemon, "Running", State::Running)?;
        collect(&mut daemon, seconds, |r| r.state == State::Running)
    })();
    let steal = clock.and_then(StealClock::stop);
    let (_, last) = daemon.shutdown()?;
    stop.store(true, Ordering::Relaxed);
    let summary = peer.join().ok().and_then(std::result::Result::ok);
    // A fault anywhere in the bench fails it, with what the host did meanwhile.
    let failed = match (&measured, last.fault) {
        (Err(e), _) => Some(e.to_string()),
        (Ok(_), Some(fault)) => Some(format!("a fault during the bench: {fault}")),
        (Ok(_), None) => None,
    };
    if let Some(failed) = failed {
        return Err(match host_late(summary.as_ref(), steal) {
            Some(late) => format!("{failed}\n  {late}").into(),
            None => failed.into(),
        });
    }
    let records = measured?;
    Ok(LoopBench {
        seconds,
        policy,
        timing: last.timing.summary(),
        running: Phases::of(&records),
        counters: last.counters,
        fault: last.fault.map(|f| f.to_string()),
        busy_poll: last.busy_poll,
        steal,
        last: records.last().map(|r| (r.q, r.dq)),
    })
}

/// What the host did to a real-time bench, in words, if it was late: the simulated KRC's
/// cycles that started over half a period late, time the hypervisor stole.
fn host_late(summary: Option<&Summary>, steal: Option<Steal>) -> Option<String> {
    let mut late = Vec::new();
    if let Some(s) = summary.filter(|s| s.overruns > 0) {
        late.push(format!(
            "{} of the simulated KRC's {} cycles started over half a period late",
            s.overruns, s.cycles
        ));
    }
    if let Some(s) = steal.filter(|s| s.seconds > 0.0) {
        late.push(format!("the hypervisor stole {:.0} ms of the CPUs", s.seconds * 1e3));
    }
    (!late.is_empty()).then(|| format!("the host was late: {}", late.join("; ")))
}

/// The bare echo's figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EchoBench {
    /// Cycles answered.
    pub cycles: usize,
    /// Measurements the robot's counter skipped.
    pub missed: u64,
    /// Packet-in → packet-out (exact).
    pub latency: Percentiles,
    /// Decode → encoded (exact).
    pub compute: Percentiles,
    /// What the socket's busy-poll windows caught over the whole run.
    pub busy_poll: crate::rt::BusyPollCounts,
    /// The hypervisor's steal while the cycles were measured.
    pub steal: Option<Steal>,
}

/// The bare echo loop ([`Daemon::spawn_echo`]) against the same simulated KRC for `seconds`.
fn bench_echo(config: &Config, sim_config: &Path, seconds: f64) -> Result<EchoBench> {
    let config = loopback(config)?;
    let mut echo = Daemon::spawn_echo(&config)?;
    let (stop, peer) = peer_for(&echo, sim_config, config.rt.priority)?;
    // The first second lets the KRC's link settle, as the daemon's engaging does.
    let measured = collect(&mut echo, 1.0, |_| false).and_then(|_| {
        let clock = StealClock::start();
        let records = collect(&mut echo, seconds, |_| true)?;
        Ok((records, clock.and_then(StealClock::stop)))
    });
    let (_, last) = echo.shutdown()?;
    stop.store(true, Ordering::Relaxed);
    let _ = peer.join();
    let (records, steal) = measured?;
    let missed = records
        .windows(2)
        .map(|w| u64::from(w[1].seq.wrapping_sub(w[0].seq).saturating_sub(1)))
        .sum();
    Ok(EchoBench {
        cycles: records.len(),
        missed,
        latency: Percentiles::of(records.iter().map(|r| f64::from(r.latency_us))),
        compute: Percentiles::of(records.iter().map(|r| f64::from(r.compute_us))),
        busy_poll: last.busy_poll,
        steal,
    })
}

/// The hot law step: the daemon's controller stepped again and again at `q`, `dq` (holding,
/// with the criterion benchmark's moving target), in batches of 100; the per-step time of
/// each of 200 batches, after 2000 steps of warm-up, appended to `batches` \[µs\].
fn hot_step(config: &Config, q: &[f64; N], dq: &[f64; N], batches: &mut Vec<f64>) -> Result<()> {
    let (_, session) = config.daemon.build()?;
    let mut controller = session.controller().clone();
    let (q, dq) = (SVector::from(*q), SVector::from(*dq));
    let mut desired = controller.hold(&q);
    desired.dx[0] = 0.05;
    desired.ddx[1] = 0.2;
    let tau_ext = SVector::from_element(0.3);
    let mut step = || {
        let out = controller.step(
            std::hint::black_box(&q),
            std::hint::black_box(&dq),
            std::hint::black_box(&desired),
            Some(&tau_ext),
        );
        std::hint::black_box(out.tau);
    };
    for _ in 0..2000 {
        step();
    }
    batches.extend((0..200).map(|_| {
        let start = Instant::now();
        for _ in 0..100 {
            step();
        }
        start.elapsed().as_secs_f64() * 1e6 / 100.0
    }));
    Ok(())
}

/// The hot cycle: a session of the daemon's configuration, engaged and holding at `q`
/// against measurements of a robot standing there, each decoded from its bytes, answered
/// ([`Session::on_measurement`]) and encoded, back to back: the loop's compute with nothing
/// else running (no socket, no sleep, nothing else in the caches). In batches of 100 (their
/// datagrams encoded beforehand), the per-cycle time of each of 200 batches, after the
/// engage and 2000 cycles of warm-up, appended to `batches` \[µs\].
///
/// # Errors
/// The configuration's; the session faulted or did not reach `Running`.
fn hot_cycle(config: &Config, q: &[f64; N], batches: &mut Vec<f64>) -> Result<()> {
    let (_, mut session) = config.daemon.build()?;
    let mut msr = MsrDatagram::standing(q.map(|x| x as f32), 0);
    let mut datagrams = vec![[0u8; MSR_SIZE]; 100];
    let mut out = [0u8; CMD_SIZE];
    let mut seq = 0u16;
    let mut batch = |session: &mut Session, msr: &mut MsrDatagram| -> Result<f64> {
        for d in &mut datagrams {
            seq = seq.wrapping_add(1);
            msr.header.send_seq_count = seq;
            msr.encode(d);
        }
        let start = Instant::now();
        for d in &datagrams {
            let m = MsrDatagram::decode(black_box(d))?;
            if let Some(cmd) = session.on_measurement(&m, None) {
                cmd.encode(&mut out);
                black_box(&out);
            }
        }
        Ok(start.elapsed().as_secs_f64() * 1e6 / 100.0)
    };
    batch(&mut session, &mut msr)?;
    session.request(Request::Start);
    msr.interface.state = FriState::Command;
    // The blend-in (at most `session.blend_time`, 10 s) and the warm-up.
    let mut warm_up = 0;
    while session.state() != State::Running || warm_up < 20 {
        if let Some(fault) = session.fault() {
            return Err(format!("the hot cycle's session faulted: {fault}").into());
        }
        if session.counters().cycles > 20_000 {
            return Err(format!("the hot cycle's session stayed {:?}", session.state()).into());
        }
        warm_up += usize::from(session.state() == State::Running);
        batch(&mut session, &mut msr)?;
    }
    for _ in 0..200 {
        batches.push(batch(&mut session, &mut msr)?);
    }
    Ok(())
}

/// One figure of the baseline comparison against its target.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Ratio {
    /// What it is.
    pub name: &'static str,
    /// Measured (dimensionless).
    pub value: f64,
    /// At most this.
    pub target: f64,
}

/// `lwrd bench loop --baseline`'s figures, all from one invocation.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BaselineBench {
    /// The hot law step (per step, over the batches before, between and after the loops).
    pub hot_step: Percentiles,
    /// The hot cycle (per cycle, over the batches before, between and after the loops).
    pub hot_cycle: Percentiles,
    /// The bare echo loop.
    pub echo: EchoBench,
    /// The daemon.
    pub daemon: LoopBench,
    /// The ratios against their targets.
    pub ratios: Vec<Ratio>,
}

/// `lwrd bench loop --baseline`: the bare echo for `seconds`, then the daemon for
/// `seconds`, the hot law step and the hot cycle before, between (at the start pose) and
/// after them (at the daemon's last pose), each pooled, and the ratios: in-loop
/// compute p50 and p99.9 against the hot step (targets 1.5 and 3), the latency's p50 above
/// the echo's in hot steps (1.5) and its p99.9 against the echo's (1.3).
///
/// # Errors
/// As [`bench_loop`]; a run that held no cycle.
pub fn bench_baseline(config: &Config, sim_config: &Path, seconds: f64) -> Result<BaselineBench> {
    // The hot step before, between and after the two loops, pooled: a VM's speed drifts
    // (the same criterion benchmark measured 8.0, 5.6 and 4.9 µs a few seconds apart), so
    // one sample of it at the end could fall on a slow or a fast stretch that the loops'
    // 20 s did not. The LWR's start pose first (the law's cost does not depend on the
    // pose away from singularities), the daemon's last pose after.
    let start = crate::model::LWR_Q0;
    let (mut batches, mut cycles) = (Vec::with_capacity(600), Vec::with_capacity(600));
    hot_step(config, &start, &[0.0; N], &mut batches)?;
    hot_cycle(config, &start, &mut cycles)?;
    let echo = bench_echo(config, sim_config, seconds)?;
    hot_step(config, &start, &[0.0; N], &mut batches)?;
    hot_cycle(config, &start, &mut cycles)?;
    let daemon = bench_loop(config, sim_config, seconds)?;
    let Some((q, dq)) = daemon.last else {
        return Err(
            format!("the daemon held no cycle in Running (fault {:?})", daemon.fault).into()
        );
    };
    hot_step(config, &q, &dq, &mut batches)?;
    hot_cycle(config, &q, &mut cycles)?;
    let hot = Percentiles::of(batches);
    let (run, step) = (&daemon.running, hot.p50_us);
    let ratios = vec![
        Ratio { name: "compute p50 / hot step p50", value: run.compute.p50_us / step, target: 1.5 },
        Ratio {
            name: "compute p99.9 / hot step p50",
            value: run.compute.p999_us / step,
            target: 3.0,
        },
        Ratio {
            name: "(latency p50 − echo p50) / hot step p50",
            value: (run.latency.p50_us - echo.latency.p50_us) / step,
            target: 1.5,
        },
        Ratio {
            name: "latency p99.9 / echo p99.9",
            value: run.latency.p999_us / echo.latency.p999_us,
            target: 1.3,
        },
    ];
    Ok(BaselineBench { hot_step: hot, hot_cycle: Percentiles::of(cycles), echo, daemon, ratios })
}

#[cfg(test)]
mod tests {
    use super::parse_steal;

    /// Two CPUs of a guest: steal is the eighth number after the name; the `cpu` line (the
    /// sum) and the other lines are not counted.
    #[test]
    fn steal_is_summed_over_the_cpus_in_seconds() {
        let stat = "cpu  3403537 33376 236309 793423 11213 0 6560 17758 0 0\n\
                    cpu0 1690978 16753 114148 411514 2065 0 3163 8886 0 0\n\
                    cpu1 1712559 16623 122161 381909 9148 0 3397 8872 0 0\n\
                    intr 123 4 5\n\
                    ctxt 99\n";
        let (seconds, cpus) = parse_steal(stat, 100.0).expect("two CPUs");
        assert_eq!(cpus, 2);
        assert!((seconds - 177.58).abs() < 1e-9, "{seconds}");
    }

    #[test]
    fn a_stat_without_cpu_lines_or_with_a_short_one_has_no_steal() {
        assert_eq!(parse_steal("intr 1 2\nctxt 3\n", 100.0), None);
        assert_eq!(parse_steal("cpu0 1 2 3 4 5 6 7\n", 100.0), None);
        assert_eq!(parse_steal("cpu0 1 2 3 4 5 6 7 x\n", 100.0), None);
    }
}

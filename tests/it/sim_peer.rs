//! `lwrd sim-peer` over real UDP on loopback (127.0.0.1 only), against a scripted remote
//! written here: the handshake, lockstep determinism (two runs with the same seed give the
//! same bytes), every injected fault seen from the remote's side, the real-time clock with
//! controlled reply delays, and the command line.
//!
//! The tests of this file run one at a time (a lock), so the one real-time test is not
//! disturbed by the others on a 2-core machine.

use crate::common::repo_path;
use fri_protocol::{CmdDatagram, CommandFlags, FriState, MsrDatagram, Quality, SendCounter};
use lwrd::sim::peer::{Clock, Peer, SimConfig, Summary};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

const STRATEGY: usize = 14;
const REQUEST: usize = 15;

/// The scripted remote's answer policy.
#[derive(Debug, Clone)]
struct Script {
    counter: SendCounter,
    flags: CommandFlags,
    strategy: i32,
    request: i32,
    /// Sleep before answering (real-time tests).
    delay: Duration,
    answer: bool,
    /// Added to the mirrored A1 position \[rad\].
    mirror_offset: f32,
    /// `addJntTrq` in CMD with drives on [N·m].
    add: [f32; 7],
}

impl Script {
    fn new() -> Self {
        Self {
            counter: SendCounter::new(1),
            flags: CommandFlags::JOINT_IMPEDANCE,
            strategy: 30,
            request: 0,
            delay: Duration::ZERO,
            answer: true,
            mirror_offset: 0.0,
            add: [0.0; 7],
        }
    }

    /// Flags 0: the answer carries no position, so it never depends on the measurement's
    /// data (only its header): used where corrupted data must not change the dynamics.
    fn blind() -> Self {
        Self { flags: CommandFlags::empty(), strategy: 0, ..Self::new() }
    }

    /// Mirror in MON or with the drives off, `msrJntPos` in CMD, zero torque and gains.
    fn reply(&mut self, msr: &MsrDatagram) -> CmdDatagram {
        let mut cmd =
            CmdDatagram { header: self.counter.reply_header(&msr.header), ..Default::default() };
        cmd.krl.int_data[STRATEGY] = self.strategy;
        cmd.krl.int_data[REQUEST] = self.request;
        cmd.command.flags = self.flags;
        let commanding = msr.interface.state == FriState::Command && msr.robot.is_powered();
        cmd.command.jnt_pos =
            if commanding { msr.data.msr_jnt_pos } else { msr.data.mirror_jnt_pos() };
        if commanding {
            cmd.command.add_jnt_trq = self.add;
        } else {
            cmd.command.jnt_pos[0] += self.mirror_offset;
        }
        cmd
    }
}

/// What the remote saw: every datagram with its arrival time, and how many it could not
/// decode.
#[derive(Debug, Default)]
struct Recording {
    datagrams: Vec<(Duration, Vec<u8>)>,
    decode_errors: usize,
}

impl Recording {
    fn decoded(&self) -> Vec<(Duration, MsrDatagram)> {
        self.datagrams
            .iter()
            .filter_map(|(t, b)| MsrDatagram::decode(b).ok().map(|m| (*t, m)))
            .collect()
    }

    fn seqs(&self) -> Vec<u16> {
        self.decoded().iter().map(|(_, m)| m.header.send_seq_count).collect()
    }

    fn bytes(&self) -> Vec<u8> {
        self.datagrams.iter().flat_map(|(_, b)| b.iter().copied()).collect()
    }
}

type Director = Box<dyn FnMut(&MsrDatagram, &mut Script) + Send>;

/// A scripted remote on 127.0.0.1: answers every decodable measurement with `script` (after
/// `director` has adjusted it), to the datagram's source address, until stopped.
struct Remote {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Recording>,
}

impl Remote {
    fn spawn(mut script: Script, mut director: Director) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
        let addr = socket.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let start = Instant::now();
            let mut rec = Recording::default();
            let mut buf = [0u8; 2048];
            while !flag.load(Ordering::Relaxed) {
                let Ok((n, from)) = socket.recv_from(&mut buf) else { continue };
                rec.datagrams.push((start.elapsed(), buf[..n].to_vec()));
                let Ok(msr) = MsrDatagram::decode(&buf[..n]) else {
                    rec.decode_errors += 1;
                    continue;
                };
                director(&msr, &mut script);
                if !script.answer {
                    continue;
                }
                if !script.delay.is_zero() {
                    std::thread::sleep(script.delay);
                }
                let cmd = script.reply(&msr);
                socket.send_to(&cmd.to_bytes(), from).unwrap();
            }
            rec
        });
        Self { addr, stop, handle }
    }

    fn finish(self) -> Recording {
        // Let the last datagrams land.
        std::thread::sleep(Duration::from_millis(20));
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap()
    }
}

fn no_director() -> Director {
    Box::new(|_, _| {})
}

/// `config/sim.toml` in lockstep towards `remote`, quiet, `cycles` cycles.
fn config(remote: SocketAddr, cycles: u64) -> SimConfig {
    let mut c = SimConfig::load(&repo_path("config/sim.toml")).unwrap();
    c.peer.remote = remote;
    c.peer.clock = Clock::Lockstep;
    c.peer.cycles = Some(cycles);
    c.peer.quiet = true;
    c.peer.timeout_ms = 2000;
    c.krc.handshake.start_cycles = 20;
    c
}

/// Runs a peer with `edit` applied against a remote with `script` and `director`.
fn run(
    cycles: u64,
    script: Script,
    director: Director,
    edit: impl FnOnce(&mut SimConfig),
) -> (Summary, Recording) {
    let remote = Remote::spawn(script, director);
    let mut c = config(remote.addr, cycles);
    edit(&mut c);
    let mut peer = Peer::new(&c).unwrap();
    let summary = peer.run(&AtomicBool::new(false)).unwrap();
    (summary, remote.finish())
}

#[test]
fn handshake_over_udp() {
    let _serial = serial();
    let mut in_cmd = 0;
    let director: Director = Box::new(move |msr, s| match msr.interface.state {
        FriState::Monitor if in_cmd == 0 => s.request = 10,
        FriState::Command => {
            in_cmd += 1;
            if in_cmd >= 50 {
                s.request = 20;
            }
        }
        FriState::Monitor => s.request = 30,
        FriState::Off => s.request = 0,
    });
    // No cycle limit: the KRL program ends after friClose.
    let (summary, rec) = run(u64::MAX, Script::new(), director, |c| c.peer.cycles = None);
    eprintln!("{summary}");
    assert!(summary.events.iter().any(|e| e.kind.to_string().contains("Monitor -> Command")));
    assert_eq!(summary.state, FriState::Off);
    assert_eq!(summary.timeouts, 0);
    assert_eq!(summary.krc.missed, 0);
    let states: Vec<FriState> = rec.decoded().iter().map(|(_, m)| m.interface.state).collect();
    let mut phases = states.clone();
    phases.dedup();
    assert_eq!(phases, [FriState::Monitor, FriState::Command, FriState::Monitor, FriState::Off]);
    assert_eq!(states.iter().filter(|s| **s == FriState::Command).count(), 50);
    assert_eq!(states.iter().filter(|s| **s == FriState::Off).count(), 1, "friClose's datagram");
    let statuses: Vec<i32> = {
        let mut v: Vec<i32> = rec.decoded().iter().map(|(_, m)| m.krl.int_data[REQUEST]).collect();
        v.dedup();
        v
    };
    assert_eq!(statuses, [10, 20, 10, 30]);
    // Sequence counters: consecutive, each measurement reflects the last answer.
    let seqs = rec.seqs();
    assert!(seqs.windows(2).all(|w| w[1] == w[0].wrapping_add(1)));
    let refl: Vec<u16> = rec.decoded().iter().map(|(_, m)| m.header.refl_seq_count).collect();
    assert_eq!(refl[1], 1, "the remote's first sendSeqCount");
    assert!(refl.windows(2).skip(1).all(|w| w[1] == w[0] + 1));
    assert_eq!(summary.sent as usize, rec.datagrams.len());
}

#[test]
fn flag_change_and_mirroring_checks_fire_over_udp() {
    let _serial = serial();
    let mut k = 0;
    let director: Director = Box::new(move |msr, s| {
        s.request = 10;
        if msr.interface.state == FriState::Command {
            k += 1;
            if k == 30 {
                s.flags = CommandFlags::JNT_POS; // changed in CMD
            }
        }
    });
    let (summary, rec) = run(400, Script::new(), director, |_| {});
    assert_eq!(summary.krc.checks[2], 1, "{summary}");
    let after: Vec<MsrDatagram> = rec
        .decoded()
        .into_iter()
        .map(|(_, m)| m)
        .skip_while(|m| m.krl.int_data[STRATEGY] != 2)
        .collect();
    assert!(!after.is_empty(), "error code 2 reported");
    assert!(after.iter().all(|m| m.interface.state == FriState::Monitor));
    // With brakes the joint velocities are zero: positions frozen while braked.
    let q: Vec<[f32; 7]> = after.iter().take(5).map(|m| m.data.msr_jnt_pos).collect();
    assert!(q.windows(2).all(|w| w[0] == w[1]));

    // Not mirroring in MON (2 mrad off on A1): code 3, and no friStart.
    let script = Script { request: 10, mirror_offset: 2e-3, ..Script::new() };
    let (summary, rec) = run(100, script, no_director(), |_| {});
    let last = rec.decoded().last().unwrap().1;
    assert_eq!(summary.krc.checks[3], 1, "{summary}");
    assert_eq!(last.krl.int_data[STRATEGY], 3);
    assert_eq!(last.interface.state, FriState::Monitor);
}

/// A run with noise and every fault at once.
fn faulty_run(seed: u64) -> (Summary, Recording) {
    faulty_run_with(seed, faulty_script(), |_| {})
}

/// The remote of [`faulty_run`]: it requests the start and turns A1 in CMD.
fn faulty_script() -> Script {
    let mut script = Script { request: 10, ..Script::new() };
    script.add[0] = 0.3; // N·m on A1 in CMD: the arm turns
    script
}

/// [`faulty_run`] with `script`, and `edit` applied last.
fn faulty_run_with(
    seed: u64,
    script: Script,
    edit: impl FnOnce(&mut SimConfig),
) -> (Summary, Recording) {
    run(1500, script, no_director(), |c| {
        c.peer.seed = seed;
        c.krc.handshake.start_quality = lwrd::sim::krc::QualityLevel::Bad;
        c.sensor.noise_std = 1e-4;
        c.krc.checks.not_mirrored.reaction = lwrd::sim::krc::Reaction::Report;
        let m = &mut c.faults.msr;
        m.loss = 0.01;
        m.burst_length = 2;
        m.duplicate = 0.02;
        m.reorder = 0.02;
        m.delay_ms = 0.2;
        m.delay_jitter_ms = 0.3;
        m.corrupt = 0.01;
        m.corrupt_range = Some([216, 916]);
        let d = &mut c.faults.cmd;
        d.loss = 0.01;
        d.delay_ms = 0.1;
        d.delay_jitter_ms = 0.3;
        d.reorder = 0.01;
        d.duplicate = 0.01;
        d.corrupt = 0.005;
        d.corrupt_range = Some([4, 8]);
        edit(c);
    })
}

#[test]
fn lockstep_is_deterministic() {
    let _serial = serial();
    let (a, rec_a) = faulty_run(5);
    let (b, rec_b) = faulty_run(5);
    let (c, rec_c) = faulty_run(6);
    eprintln!("{a}");
    assert_eq!(a.timeouts, 0);
    assert!(a.msr_faults.lost > 0 && a.msr_faults.duplicated > 0 && a.msr_faults.reordered > 0);
    assert!(a.msr_faults.corrupted > 0 && a.cmd_faults.lost > 0 && a.krc.decode_errors > 0);
    assert!(a.krc.answered > 1000);
    let cmd_cycles =
        rec_a.decoded().iter().filter(|(_, m)| m.interface.state == FriState::Command).count();
    assert!(cmd_cycles > 100, "the run went through CMD ({cmd_cycles} cycles)");
    assert_eq!(rec_a.datagrams.len(), rec_b.datagrams.len());
    assert!(rec_a.bytes() == rec_b.bytes(), "same seed, same bytes");
    assert_eq!(a.digest, b.digest);
    assert_eq!(a.krc, b.krc);
    assert_eq!(a.q, b.q);
    assert!(rec_a.bytes() != rec_c.bytes(), "another seed, other bytes");
    assert_ne!(a.digest, c.digest);
}

/// Paced lockstep is lockstep at real-time pace: the same faulty run sends the same bytes
/// (its digest and the remote's recording equal lockstep's), and its 1500 cycles of 1 ms
/// take at least 1.5 s of wall clock.
#[test]
fn paced_is_lockstep_at_real_time_pace() {
    let _serial = serial();
    let (a, rec_a) = faulty_run(5);
    let (paced, rec_paced) = faulty_run_with(5, faulty_script(), |c| c.peer.clock = Clock::Paced);
    assert!(rec_a.bytes() == rec_paced.bytes(), "paced sends lockstep's bytes");
    assert_eq!(a.digest, paced.digest);
    assert_eq!(a.krc, paced.krc);
    assert_eq!(paced.cycles, 1500);
    let wall = paced.wall_time;
    assert!(wall >= 1.499, "1500 cycles of 1 ms paced took {wall:.3} s of wall clock");
}

#[test]
fn loss_shows_as_sequence_gaps() {
    let _serial = serial();
    let (summary, rec) = run(600, Script::new(), no_director(), |c| {
        c.faults.msr.loss = 0.03;
        c.faults.msr.burst_length = 3;
    });
    let seqs = rec.seqs();
    let gaps: Vec<u16> = seqs.windows(2).map(|w| w[1] - w[0] - 1).filter(|g| *g > 0).collect();
    eprintln!("loss: gaps {gaps:?}, {:?}", summary.msr_faults);
    assert!(!gaps.is_empty());
    assert!(gaps.iter().all(|g| g % 3 == 0), "bursts of 3");
    let lost: u64 = gaps.iter().map(|g| u64::from(*g)).sum();
    let tail = 599 - u64::from(*seqs.last().unwrap());
    assert_eq!(lost + tail, summary.msr_faults.lost);
    // The KRC sees them as misses, and says so in the statistics.
    assert_eq!(summary.krc.missed, summary.msr_faults.lost);
}

#[test]
fn duplication_and_reordering_show_in_the_sequence() {
    let _serial = serial();
    let (summary, rec) = run(600, Script::new(), no_director(), |c| c.faults.msr.duplicate = 0.05);
    let seqs = rec.seqs();
    let dups = seqs.windows(2).filter(|w| w[0] == w[1]).count() as u64;
    assert!(dups > 10);
    assert_eq!(dups, summary.msr_faults.duplicated);
    // A duplicated measurement gets two answers; the second is taken in the next cycle, as
    // old (the last cycle's is not taken at all).
    assert_eq!(summary.krc.duplicates, 0);
    assert!(summary.krc.old == dups || summary.krc.old + 1 == dups, "{summary}");

    let (summary, rec) = run(600, Script::new(), no_director(), |c| c.faults.msr.reorder = 0.05);
    let seqs = rec.seqs();
    let back = seqs.windows(2).filter(|w| w[1] < w[0]).count() as u64;
    eprintln!("reorder: {back} steps back, {:?}", summary.msr_faults);
    assert!(back > 10);
    assert!(back == summary.msr_faults.reordered || back + 1 == summary.msr_faults.reordered);
    // A held measurement is answered a cycle late: a miss for the KRC.
    assert_eq!(summary.krc.missed, summary.msr_faults.reordered);
}

#[test]
fn corruption_changes_bytes_or_fails_decoding() {
    let _serial = serial();
    // In the robot data: every corrupted datagram still decodes, differs from the clean
    // run in at most `corrupt_bytes` bytes, and nothing else changes.
    let corrupt = |c: &mut SimConfig| {
        c.faults.msr.corrupt = 0.05;
        c.faults.msr.corrupt_bytes = 2;
        c.faults.msr.corrupt_range = Some([216, 916]);
    };
    let (clean, rec_clean) = run(400, Script::blind(), no_director(), |_| {});
    let (dirty, rec_dirty) = run(400, Script::blind(), no_director(), corrupt);
    assert_eq!(rec_clean.datagrams.len(), rec_dirty.datagrams.len());
    assert_eq!(rec_dirty.decode_errors, 0);
    let mut differing = 0;
    for ((_, a), (_, b)) in rec_clean.datagrams.iter().zip(&rec_dirty.datagrams) {
        let n = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert!(n <= 2);
        assert!(a[..216] == b[..216]);
        differing += usize::from(n > 0);
    }
    eprintln!("corruption: {differing} datagrams differ, {:?}", dirty.msr_faults);
    assert_eq!(differing as u64, dirty.msr_faults.corrupted);
    assert!(differing > 5);
    assert_eq!(clean.krc, dirty.krc);

    // In the header: the remote fails to decode some.
    let (summary, rec) = run(300, Script::blind(), no_director(), |c| {
        c.peer.timeout_ms = 20;
        c.faults.msr.corrupt = 0.05;
        c.faults.msr.corrupt_range = Some([4, 8]);
    });
    eprintln!("header corruption: {} undecodable of {:?}", rec.decode_errors, summary.msr_faults);
    assert!(rec.decode_errors > 0);
    assert_eq!(rec.decode_errors as u64, summary.msr_faults.corrupted);
    // And corrupted commands: the KRC cannot decode them, counts them and misses those
    // cycles; the remote sees the misses in missCounter.
    let (summary, rec) = run(300, Script::new(), no_director(), |c| {
        c.faults.cmd.corrupt = 0.05;
        c.faults.cmd.corrupt_range = Some([4, 8]);
    });
    assert_eq!(summary.krc.decode_errors, summary.cmd_faults.corrupted);
    assert!(summary.krc.decode_errors > 3);
    let last = rec.decoded().last().unwrap().1;
    assert!(u64::from(last.interface.statistics.miss_counter) >= summary.krc.decode_errors - 1);
}

#[test]
fn delays_show_in_latency_and_late_answers() {
    let _serial = serial();
    // Within the period: the KRC measures them as latency (simulated, exact in lockstep).
    let (summary, rec) = run(300, Script::new(), no_director(), |c| {
        c.faults.msr.delay_ms = 0.2;
        c.faults.cmd.delay_ms = 0.3;
    });
    let last = rec.decoded().last().unwrap().1;
    eprintln!("delay 0.2 + 0.3 ms: {:?}", last.interface.statistics);
    assert!((last.interface.statistics.latency - 0.5e-3).abs() < 1e-7);
    assert_eq!(last.interface.quality, Quality::Perfect, "0.5 periods is still PERFECT");
    assert_eq!(summary.krc.missed, 0);
    // Beyond it: each measurement arrives after its cycle, so every answer is late.
    let (summary, rec) = run(300, Script::new(), no_director(), |c| c.faults.msr.delay_ms = 2.5);
    let decoded = rec.decoded();
    let last = decoded.last().unwrap().1;
    assert_eq!(last.interface.statistics.answer_rate, 0.0);
    assert_eq!(last.interface.quality, Quality::Unacceptable);
    assert_eq!(summary.krc.answered, 0);
    assert!(summary.krc.old > 290, "{summary}");
    // The last two measurements were still on their way when the run ended.
    assert_eq!(decoded.len(), 298);
}

#[test]
fn restart_and_cut_are_seen_by_the_remote() {
    let _serial = serial();
    let (summary, rec) = run(600, Script::new(), no_director(), |c| {
        c.faults.restart.push(lwrd::sim::faults::Restart { at_ms: 300.0, off_ms: 100 });
        c.faults.cut.push(lwrd::sim::faults::Cut { at_ms: 100.0, duration_ms: 50.0 });
    });
    let d = rec.decoded();
    let times: Vec<f32> = d.iter().map(|(_, m)| m.interface.timestamp).collect();
    let seqs: Vec<u16> = d.iter().map(|(_, m)| m.header.send_seq_count).collect();
    // The cut: 50 measurements lost, 50 ms of silence in the timestamps.
    let cut = seqs.windows(2).position(|w| w[1] != w[0].wrapping_add(1)).unwrap();
    assert_eq!(seqs[cut + 1] - seqs[cut], 51);
    assert!((times[cut + 1] - times[cut] - 0.051).abs() < 1e-5);
    assert_eq!(summary.msr_faults.cut, 50);
    // The restart: silence for 100 ms, then the counter starts again at 0, MON, status 10.
    let restart = seqs.iter().rposition(|s| *s == 0).unwrap();
    assert!(restart > 0);
    assert!((times[restart] - times[restart - 1] - 0.101).abs() < 1e-5, "{}", times[restart]);
    let after = &d[restart].1;
    assert_eq!(after.interface.state, FriState::Monitor);
    assert_eq!(after.krl.int_data[REQUEST], 10);
    assert_eq!(after.interface.statistics.miss_counter, 0);
    assert!(d[restart - 1].1.interface.statistics.miss_counter >= 50);
    let restarts = summary.events.iter().filter(|e| e.kind.to_string().contains("restart")).count();
    assert_eq!(restarts, 1);
}

#[test]
fn realtime_clock_measures_reply_delays() {
    let _serial = serial();
    let realtime = |delay_us: u64, edit: &dyn Fn(&mut SimConfig)| {
        let script = Script { delay: Duration::from_micros(delay_us), ..Script::new() };
        run(150, script, no_director(), |c| {
            c.peer.clock = Clock::Realtime;
            c.peer.period_ms = Some(2);
            edit(c);
        })
    };
    // 0.5 ms from the remote: the latency is at least that, and within the period.
    let (summary, rec) = realtime(500, &|_| {});
    let last = rec.decoded().last().unwrap().1.interface.statistics;
    eprintln!("realtime, 0.5 ms replies: {last:?}, wall {:.3} s", summary.wall_time);
    assert!(last.latency > 0.45e-3 && last.latency < 1.9e-3, "{last:?}");
    assert!(last.answer_rate > 0.5, "{last:?}");
    assert!((summary.wall_time - 0.3).abs() < 0.1, "the absolute timer: {}", summary.wall_time);
    // Each answered cycle ended as its answer came in, not at the deadline: the plant's
    // integration is off the path of the next measurement.
    assert_eq!(summary.ended_by_answer, summary.krc.answered, "{summary}");
    // 3 ms replies miss every 2 ms cycle: counted as missed, as on the KRC.
    let (summary, rec) = realtime(3000, &|_| {});
    let last = rec.decoded().last().unwrap().1.interface.statistics;
    eprintln!("realtime, 3 ms replies: {last:?}");
    assert!(last.answer_rate < 0.1, "{last:?}");
    assert!(summary.krc.missed > 130 && summary.krc.old > 0, "{summary}");
    assert_eq!(summary.ended_by_answer, summary.krc.answered, "{summary}");
    // A 60 ms cut: 60 ms of silence at the remote.
    let (_, rec) = realtime(0, &|c| {
        c.faults.cut.push(lwrd::sim::faults::Cut { at_ms: 100.0, duration_ms: 60.0 });
    });
    let gap = rec.datagrams.windows(2).map(|w| w[1].0 - w[0].0).max().unwrap();
    eprintln!("realtime cut: longest silence {gap:?}");
    assert!(gap >= Duration::from_millis(55) && gap < Duration::from_millis(120), "{gap:?}");
}

fn lwrd(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_lwrd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("lwrd runs")
}

#[test]
fn the_command_line_runs_the_peer() {
    let _serial = serial();
    let remote = Remote::spawn(Script { request: 10, ..Script::new() }, no_director());
    let addr = remote.addr.to_string();
    let out = lwrd(&[
        "sim-peer",
        "--config",
        "config/sim.toml",
        "--clock",
        "lockstep",
        "--cycles",
        "300",
        "--start-cycles",
        "50",
        "--start-quality",
        "bad",
        "--remote",
        &addr,
        "--loss",
        "0.01",
        "--seed",
        "9",
        "--set",
        "krc.temperature.ambient=25.0",
    ]);
    let rec = remote.finish();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("300 cycles"), "{stdout}");
    assert!(stdout.contains("digest"), "{stdout}");
    assert!(stderr.contains("Monitor -> Command"), "the log: {stderr}");
    assert!(rec.datagrams.len() > 280);
    let first = rec.decoded()[0].1;
    assert_eq!(first.robot.temperature[0], 25.0, "--set reached the emulator");

    let out = lwrd(&["sim-peer", "--period", "0", "--clock", "lockstep"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("peer.period_ms") && stderr.contains('0'), "{stderr}");
    let out = lwrd(&["sim-peer", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in
        ["--remote", "--period", "--clock", "--seed", "--cycles", "--loss", "--delay-ms", "--set"]
    {
        assert!(help.contains(flag), "{flag} in --help");
    }
}

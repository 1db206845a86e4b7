//! The KRC emulator without a network, against a scripted remote written here: the KRL
//! handshake (MON → CMD after N good cycles, friStop, friClose, strategy selection only in
//! MON), each of the controller's checks with its reaction and code, the statistics and
//! quality under controlled reply delays, the joint-impedance law with k = d = τ = 0 (the
//! KRC's gravity compensation) with the exact and with a wrong gravity model, what the
//! measurement reports, drive power, restart, and determinism.

use crate::common::repo_path;
use fri_protocol::{
    CmdDatagram, CommandFlags, ControlStrategy, FriState, Jacobian, MsrDatagram, Quality,
    SendCounter,
};
use lwrd::sim::Krc;
use lwrd::sim::krc::{Check, CycleOutcome, EventKind, Reaction, Receipt, StateCause};
use lwrd::sim::peer::{LoadConfig, SimConfig};
use nalgebra::{SVector, Vector6};

const STRATEGY: usize = 14;
const REQUEST: usize = 15;

/// How the scripted remote fills `jntPos`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pos {
    /// `cmdJntPos + offset` in MON or with drives off, `msrJntPos` in CMD (as the daemon).
    Auto,
    /// Always `cmdJntPos + offset`.
    Mirror,
    /// The mirror plus `delta` on one joint.
    Off { joint: usize, delta: f32 },
    /// The measured position `msrJntPos`, in every state.
    Measured,
    /// These positions, in every state (the Stanford FRI-Library's: the measured position
    /// taken once at `SetControlScheme`, or the application's last command).
    Fixed([f32; 7]),
}

/// The scripted remote: answers each measurement with a hand-built command.
#[derive(Debug, Clone)]
struct Script {
    counter: SendCounter,
    flags: CommandFlags,
    strategy: i32,
    request: i32,
    pos: Pos,
    add: [f32; 7],
    stiffness: [f32; 7],
    damping: [f32; 7],
    /// Reply latency \[s\].
    latency: f64,
    answer: bool,
}

impl Script {
    fn new() -> Self {
        Self {
            counter: SendCounter::new(1000),
            flags: CommandFlags::JOINT_IMPEDANCE,
            strategy: 30,
            request: 0,
            pos: Pos::Auto,
            add: [0.0; 7],
            stiffness: [0.0; 7],
            damping: [0.0; 7],
            latency: 0.0,
            answer: true,
        }
    }

    fn reply(&mut self, msr: &MsrDatagram) -> CmdDatagram {
        let mut cmd =
            CmdDatagram { header: self.counter.reply_header(&msr.header), ..Default::default() };
        cmd.krl.int_data[STRATEGY] = self.strategy;
        cmd.krl.int_data[REQUEST] = self.request;
        let c = &mut cmd.command;
        c.flags = self.flags;
        let commanding = msr.interface.state == FriState::Command && msr.robot.is_powered();
        let mirror = msr.data.mirror_jnt_pos();
        c.jnt_pos = match self.pos {
            Pos::Auto if commanding => msr.data.msr_jnt_pos,
            Pos::Auto | Pos::Mirror => mirror,
            Pos::Off { joint, delta } => {
                let mut p = mirror;
                p[joint] += delta;
                p
            }
            Pos::Measured => msr.data.msr_jnt_pos,
            Pos::Fixed(q) => q,
        };
        c.add_jnt_trq = self.add;
        c.jnt_stiffness = self.stiffness;
        c.jnt_damping = self.damping;
        cmd
    }
}

/// `config/sim.toml` on the rigid plant with the 0.01 kg·m² armature: the emulator's laws
/// and checks are tested here, exactly (gravity compensation holds the arm to 1e-12 rad);
/// the elastic plant and its torque loop have `tests/it/sim_elastic.rs` and
/// `tests/it/sim_flexible_udp.rs`.
fn sim_config() -> SimConfig {
    let sets = ["plant.joints=\"rigid\"".to_owned(), "model.armature=0.01".to_owned()];
    let mut c =
        SimConfig::load_with(&repo_path("config/sim.toml"), &sets).expect("config/sim.toml loads");
    c.peer.quiet = true;
    c.krc.handshake.start_cycles = 20;
    c
}

fn krc_with(f: impl FnOnce(&mut SimConfig)) -> Krc {
    let mut c = sim_config();
    f(&mut c);
    c.build_krc().expect("the emulator builds")
}

/// One cycle: measurement, the script's answer with its latency, finish.
fn cycle(krc: &mut Krc, s: &mut Script) -> (MsrDatagram, CycleOutcome) {
    let msr = krc.measurement().expect("the interface is sending");
    // Through the wire format, as over UDP.
    let msr = MsrDatagram::decode(&msr.to_bytes()).unwrap();
    if s.answer {
        let cmd = s.reply(&msr);
        krc.receive(&cmd.to_bytes(), s.latency);
    }
    (msr, krc.finish_cycle().unwrap())
}

/// Runs until `until` holds for a measurement (returns it and the cycles taken) or panics
/// after `max` cycles.
fn run_until(
    krc: &mut Krc,
    s: &mut Script,
    max: usize,
    until: impl Fn(&MsrDatagram) -> bool,
) -> (MsrDatagram, usize) {
    for k in 0..max {
        let (msr, _) = cycle(krc, s);
        if until(&msr) {
            return (msr, k);
        }
    }
    panic!("condition not reached in {max} cycles (state {:?})", krc.state());
}

fn run(krc: &mut Krc, s: &mut Script, n: usize) -> MsrDatagram {
    let mut last = None;
    for _ in 0..n {
        last = Some(cycle(krc, s).0);
    }
    last.unwrap()
}

fn checks_fired(krc: &mut Krc) -> Vec<(Check, Reaction)> {
    krc.drain_events()
        .filter_map(|e| match e.kind {
            EventKind::Check { check, reaction, .. } => Some((check, reaction)),
            _ => None,
        })
        .collect()
}

/// Brings the emulator into CMD with the script's settings (request 10).
fn into_cmd(krc: &mut Krc, s: &mut Script) {
    s.request = 10;
    run_until(krc, s, 500, |m| m.interface.state == FriState::Command);
}

#[test]
fn handshake_mon_to_cmd_and_back() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    // friOpen: MON, status 10, the configured strategy, no error.
    let (first, _) = cycle(&mut krc, &mut s);
    assert_eq!(first.interface.state, FriState::Monitor);
    assert_eq!(first.krl.int_data[REQUEST], 10);
    assert_eq!(first.krl.int_data[STRATEGY], 0);
    assert_eq!(first.robot.control, ControlStrategy::JointImpedance);
    assert_eq!(first.robot.power, 0x7F);
    assert_eq!(first.interface.desired_msr_sample_time, 1e-3);
    // Sequence counters: the first measurement reflects nothing yet; then the remote's.
    assert_eq!(first.header.send_seq_count, 0);
    let (second, _) = cycle(&mut krc, &mut s);
    assert_eq!(second.header.send_seq_count, 1);
    assert_eq!(second.header.refl_seq_count, 1000);

    // friStart waits for 20 consecutive PERFECT cycles (counted since the quality was
    // reached, which is at once with prompt answers).
    s.request = 10;
    let (msr, k) = run_until(&mut krc, &mut s, 100, |m| m.interface.state == FriState::Command);
    assert_eq!(msr.krl.int_data[REQUEST], 20, "status 20 in CMD");
    assert!(k <= 20, "started after {k} more cycles");
    let mut krc2 = krc_with(|c| c.krc.handshake.start_cycles = 150);
    let mut s2 = Script { request: 10, ..Script::new() };
    let (_, k2) = run_until(&mut krc2, &mut s2, 300, |m| m.interface.state == FriState::Command);
    assert_eq!(k2, 150, "CMD exactly after start_cycles good cycles (0-based measurement index)");
    let waiting = krc2.drain_events().any(|e| matches!(e.kind, EventKind::StartWaiting { .. }));
    assert!(waiting, "the wait is reported");

    // friStop: back to MON, status 10.
    s.request = 20;
    let (msr, k) = run_until(&mut krc, &mut s, 10, |m| m.interface.state == FriState::Monitor);
    assert_eq!(k, 1, "the stop acts at the end of the cycle that carried it");
    assert_eq!(msr.krl.int_data[REQUEST], 10);
    // And again into CMD (the stop request re-armed the start).
    into_cmd(&mut krc, &mut s);

    // friClose, asked in CMD (as lwrd.src): friStop first, status 30 in MON for
    // close_cycles datagrams (the program's 0.1 s), then friClose: one datagram with state
    // OFF, then the program ends.
    s.request = 30;
    let (msr, _) = run_until(&mut krc, &mut s, 10, |m| m.krl.int_data[REQUEST] == 30);
    assert_eq!(msr.interface.state, FriState::Monitor, "friStop before the close");
    let (mut closing, mut off) = (1, 0);
    while krc.is_sending() {
        let (m, _) = cycle(&mut krc, &mut s);
        assert_eq!(m.krl.int_data[REQUEST], 30, "status 30 to the end");
        match m.interface.state {
            FriState::Monitor if off == 0 => closing += 1,
            FriState::Off => off += 1,
            other => panic!("{other:?} after {closing} closing, {off} OFF datagrams"),
        }
    }
    assert_eq!((closing, off), (100, 1), "close_cycles in MON, then one OFF");
    krc.finish_cycle().unwrap();
    assert!(krc.is_finished());
    let causes: Vec<StateCause> = krc
        .drain_events()
        .filter_map(|e| match e.kind {
            EventKind::State { cause, .. } => Some(cause),
            _ => None,
        })
        .collect();
    assert_eq!(
        causes,
        [
            StateCause::Open,
            StateCause::Start,
            StateCause::Stop,
            StateCause::Start,
            StateCause::Stop,
            StateCause::Close
        ]
    );
}

#[test]
fn strategy_changes_only_in_mon() {
    let mut krc = krc_with(|_| {});
    let mut s = Script {
        strategy: 10,
        flags: CommandFlags::JOINT_POSITION,
        pos: Pos::Mirror,
        ..Script::new()
    };
    let msr = run(&mut krc, &mut s, 3);
    assert_eq!(msr.robot.control, ControlStrategy::Position, "selected in MON");
    // Cartesian impedance (20) is not emulated: refused, code 8, reported only.
    s.strategy = 20;
    let msr = run(&mut krc, &mut s, 2);
    assert_eq!(msr.robot.control, ControlStrategy::Position);
    assert_eq!(msr.krl.int_data[STRATEGY], Check::StrategyRefused.code());
    assert_eq!(checks_fired(&mut krc), [(Check::StrategyRefused, Reaction::Report)]);
    // In CMD a change is refused and the robot goes on.
    s.strategy = 10;
    into_cmd(&mut krc, &mut s);
    assert_eq!(krc.error_code(), 0, "friStart clears the error code");
    s.strategy = 30;
    let msr = run(&mut krc, &mut s, 5);
    assert_eq!(msr.interface.state, FriState::Command);
    assert_eq!(msr.robot.control, ControlStrategy::Position);
    assert_eq!(msr.krl.int_data[STRATEGY], 8);
    assert_eq!(checks_fired(&mut krc), [(Check::StrategyRefused, Reaction::Report)]);
    // Back in MON it is carried out.
    s.request = 20;
    let msr = run(&mut krc, &mut s, 3);
    assert_eq!(msr.interface.state, FriState::Monitor);
    assert_eq!(msr.robot.control, ControlStrategy::JointImpedance);
}

#[test]
fn position_strategy_follows_the_command() {
    let mut krc = krc_with(|_| {});
    let mut s = Script {
        strategy: 10,
        flags: CommandFlags::JOINT_POSITION,
        pos: Pos::Mirror,
        ..Script::new()
    };
    into_cmd(&mut krc, &mut s);
    let q0 = *krc.plant().q();
    // A 0.2 rad/s ramp on A1 for 1 s, then hold 0.5 s.
    let mut max_error: f64 = 0.0;
    for k in 0..1500 {
        let msr = krc.measurement().unwrap();
        let mut cmd = s.reply(&msr);
        let target = q0[0] + 0.2 * (f64::from(k.min(1000)) * 1e-3);
        cmd.command.jnt_pos =
            std::array::from_fn(|j| if j == 0 { target as f32 } else { q0[j] as f32 });
        krc.receive(&cmd.to_bytes(), 0.0);
        krc.finish_cycle().unwrap();
        max_error = max_error.max((krc.plant().q()[0] - target).abs());
    }
    assert_eq!(krc.state(), FriState::Command);
    let final_error = (krc.plant().q()[0] - (q0[0] + 0.2)).abs();
    eprintln!("position mode: max tracking error {max_error:.2e} rad, final {final_error:.2e} rad");
    assert!(max_error < 5e-3, "{max_error}");
    assert!(final_error < 1e-4, "{final_error}");
    assert_eq!(checks_fired(&mut krc), []);
}

#[test]
fn flag_change_in_cmd_brakes_and_falls_back() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    run(&mut krc, &mut s, 10);
    assert!(checks_fired(&mut krc).is_empty());
    s.flags = CommandFlags::JNT_POS | CommandFlags::JNT_TRQ;
    let (_, out) = cycle(&mut krc, &mut s);
    assert_eq!(out.state, FriState::Monitor, "falls back at once");
    assert!(krc.brakes());
    assert_eq!(krc.plant().dq().norm(), 0.0, "joint velocities brought to zero");
    assert_eq!(checks_fired(&mut krc), [(Check::FlagsChanged, Reaction::Brakes)]);
    let (msr, _) = cycle(&mut krc, &mut s);
    assert_eq!(msr.interface.state, FriState::Monitor);
    assert_eq!(msr.krl.int_data[STRATEGY], 2, "error code 2");
    assert_eq!(msr.krl.int_data[REQUEST], 10);
    // The remote mirrors (Auto does in MON): brakes released; the start request stays up
    // but must be withdrawn first.
    assert!(!krc.brakes(), "released once the remote mirrors in MON");
    run(&mut krc, &mut s, 50);
    assert_eq!(krc.state(), FriState::Monitor, "no restart while the request is not re-armed");
    s.request = 0;
    run(&mut krc, &mut s, 1);
    into_cmd(&mut krc, &mut s);
    assert_eq!(krc.counters().checks[2], 1);
}

#[test]
fn not_mirrored_in_mon_brakes() {
    let mut krc = krc_with(|_| {});
    let mut s = Script { pos: Pos::Off { joint: 3, delta: 0.01 }, request: 10, ..Script::new() };
    let msr = run(&mut krc, &mut s, 30);
    assert_eq!(msr.interface.state, FriState::Monitor, "never starts");
    assert_eq!(msr.krl.int_data[STRATEGY], 3);
    assert!(krc.brakes());
    let fired = checks_fired(&mut krc);
    assert_eq!(fired, [(Check::NotMirrored, Reaction::Brakes)], "once per episode");
    // Within the tolerance (1 mrad) it is fine.
    s.pos = Pos::Off { joint: 3, delta: 5e-4 };
    s.request = 0;
    run(&mut krc, &mut s, 2);
    assert!(!krc.brakes());
    s.request = 10;
    let (_, k) = run_until(&mut krc, &mut s, 100, |m| m.interface.state == FriState::Command);
    assert!(k <= 2, "the good cycles counted on meanwhile");
    // Mirroring is also required in CMD with the drives off.
    s.pos = Pos::Off { joint: 0, delta: 0.01 };
    krc.set_power(false);
    let msr = run(&mut krc, &mut s, 2);
    assert_eq!(msr.robot.power, 0);
    assert_eq!(msr.krl.int_data[STRATEGY], 3);
    assert_eq!(msr.interface.state, FriState::Monitor);
}

#[test]
fn torque_not_initialised_refuses_the_start() {
    let mut krc = krc_with(|_| {});
    let mut s = Script { request: 10, ..Script::new() };
    s.add[5] = 2.0; // N·m, above the 1 N·m limit
    let msr = run(&mut krc, &mut s, 40);
    assert_eq!(msr.interface.state, FriState::Monitor);
    assert_eq!(msr.krl.int_data[STRATEGY], 4);
    assert!(!krc.brakes(), "reaction mon: the start is refused, no brakes");
    assert_eq!(checks_fired(&mut krc), [(Check::TorqueNotInitialised, Reaction::Monitor)]);
    // One friStart per request (lwrd.src): not retried while the request stays up ...
    s.add[5] = 0.5;
    let msr = run(&mut krc, &mut s, 40);
    assert_eq!(msr.interface.state, FriState::Monitor, "a refused friStart is not retried");
    assert!(checks_fired(&mut krc).is_empty());
    // ... only once it was withdrawn.
    s.request = 0;
    run(&mut krc, &mut s, 1);
    s.request = 10;
    run_until(&mut krc, &mut s, 5, |m| m.interface.state == FriState::Command);
}

#[test]
fn speed_limit_on_a_jump_of_the_commanded_position() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    run(&mut krc, &mut s, 20);
    // 2 mrad in one 1 ms period is 2 rad/s > 1.92 rad/s on A1.
    let msr = krc.measurement().unwrap();
    let mut cmd = s.reply(&msr);
    cmd.command.jnt_pos[0] += 0.002;
    krc.receive(&cmd.to_bytes(), 0.0);
    let out = krc.finish_cycle().unwrap();
    assert_eq!(out.state, FriState::Monitor);
    assert!(krc.brakes());
    let events: Vec<_> = krc.drain_events().collect();
    let detail = events
        .iter()
        .find_map(|e| match e.kind {
            EventKind::Check { check: Check::SpeedLimit, detail, .. } => Some(detail),
            _ => None,
        })
        .expect("speed limit fired");
    eprintln!("speed limit: {detail:?}");
    assert_eq!(detail.joint, Some(0));
    assert!((detail.value - 2.0).abs() < 0.01 && (detail.limit - 1.9199).abs() < 1e-3);
    assert_eq!(cycle(&mut krc, &mut s).0.krl.int_data[STRATEGY], 5);

    // And on the distance to the measured position (0.1 rad), reached slowly.
    let mut krc = krc_with(|c| c.krc.checks.speed_limit.velocity_factor = 0.0);
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    s.pos = Pos::Off { joint: 2, delta: 0.0 };
    let mut fired_at = None;
    for k in 0..200 {
        // The remote's position runs away at 1 rad/s from the measured one.
        let msr = krc.measurement().unwrap();
        let mut cmd = s.reply(&msr);
        cmd.command.jnt_pos = msr.data.msr_jnt_pos;
        cmd.command.jnt_pos[2] += 1e-3 * k as f32;
        krc.receive(&cmd.to_bytes(), 0.0);
        if krc.finish_cycle().unwrap().state == FriState::Monitor {
            fired_at = Some(k);
            break;
        }
    }
    assert_eq!(fired_at, Some(101), "0.101 rad > 0.1 rad");
    assert_eq!(checks_fired(&mut krc), [(Check::SpeedLimit, Reaction::Brakes)]);
}

#[test]
fn torque_limit_on_added_torque() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    s.add[1] = 90.0;
    run(&mut krc, &mut s, 2);
    assert_eq!(krc.state(), FriState::Command, "90 N·m on A2 is within 100");
    s.add[1] = 0.0;
    s.add[6] = 31.0; // above 30 on A6-A7
    let msr = run(&mut krc, &mut s, 2);
    assert_eq!(msr.interface.state, FriState::Monitor);
    assert_eq!(msr.krl.int_data[STRATEGY], 6);
    assert_eq!(checks_fired(&mut krc), [(Check::TorqueLimit, Reaction::Brakes)]);
}

#[test]
fn missing_commands_are_bridged_then_an_error() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    s.answer = false;
    for _ in 0..3 {
        assert_eq!(cycle(&mut krc, &mut s).1.state, FriState::Command, "bridged");
    }
    assert_eq!(cycle(&mut krc, &mut s).1.state, FriState::Monitor, "the fourth is one too many");
    assert_eq!(checks_fired(&mut krc), [(Check::CommandMissing, Reaction::Brakes)]);
    assert_eq!(krc.statistics().miss_counter, 4);
}

#[test]
fn invalid_commands_are_refused() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    s.stiffness[0] = 6000.0; // above max_stiffness
    run(&mut krc, &mut s, 1);
    assert_eq!(krc.state(), FriState::Monitor);
    assert_eq!(checks_fired(&mut krc), [(Check::InvalidCommand, Reaction::Brakes)]);
    // Non-finite values: code 9 as well; garbage: a decode error, counted.
    let garbage = krc.receive(&[0u8; 10], 0.0);
    assert_eq!(
        garbage,
        Receipt::Decode(fri_protocol::DecodeError::WrongLength { expected: 376, actual: 10 })
    );
}

/// The script's answer to `msr` with its sequence number moved by `by`: an answer to an
/// older (`by < 0`) or a not yet sent (`by > 0`) measurement.
fn reply_to_shifted(s: &mut Script, msr: &MsrDatagram, by: i16) -> CmdDatagram {
    let mut m = *msr;
    m.header.send_seq_count = m.header.send_seq_count.wrapping_add_signed(by);
    s.reply(&m)
}

#[test]
fn receipts_classify_every_datagram() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    run(&mut krc, &mut s, 5);
    let msr = krc.measurement().unwrap();
    let old = reply_to_shifted(&mut s, &msr, -2);
    let ahead = reply_to_shifted(&mut s, &msr, 1);
    let good = s.reply(&msr);
    let mut nan = s.reply(&msr);
    nan.command.add_jnt_trq[2] = f32::NAN;
    let mut bytes = good.to_bytes();
    assert_eq!(krc.receive(&old.to_bytes(), 0.0), Receipt::Old { behind: 2 });
    assert_eq!(krc.receive(&ahead.to_bytes(), 0.0), Receipt::Unexpected);
    assert_eq!(krc.receive(&good.to_bytes(), 1e-3), Receipt::Late, "a whole period is late");
    assert_eq!(krc.receive(&good.to_bytes(), 2e-4), Receipt::Accepted);
    assert_eq!(krc.receive(&nan.to_bytes(), 2e-4), Receipt::Duplicate);
    bytes[6] = 0x06; // datagram id 0x1006
    assert!(matches!(krc.receive(&bytes, 0.0), Receipt::Decode(_)));
    krc.finish_cycle().unwrap();
    let c = *krc.counters();
    assert_eq!((c.old, c.unexpected, c.late, c.duplicates, c.decode_errors), (1, 1, 1, 1, 1));
    assert_eq!(c.answered, 6);
    // A non-finite command in MON: check 9 (brakes by default).
    let msr = krc.measurement().unwrap();
    let mut nan = s.reply(&msr);
    nan.command.jnt_pos[0] = f32::INFINITY;
    assert_eq!(krc.receive(&nan.to_bytes(), 0.0), Receipt::Accepted);
    krc.finish_cycle().unwrap();
    assert_eq!(checks_fired(&mut krc), [(Check::InvalidCommand, Reaction::Brakes)]);
}

/// A realtime peer ends the cycle as its answer comes in and keeps listening until the
/// deadline: what comes in between is counted against the measurement just answered, and
/// nothing is taken as a second answer. After a cycle without an answer there is nothing to
/// count against until the next measurement.
#[test]
fn datagrams_after_an_answered_cycle_ends_are_strays() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    run(&mut krc, &mut s, 5);
    let msr = krc.measurement().unwrap();
    let good = s.reply(&msr);
    let old = reply_to_shifted(&mut s, &msr, -1);
    let ahead = reply_to_shifted(&mut s, &msr, 1);
    assert_eq!(krc.receive(&good.to_bytes(), 1e-4), Receipt::Accepted);
    let answered = krc.finish_cycle().unwrap();
    assert!(answered.answered);
    let before = *krc.counters();
    assert_eq!(krc.receive(&good.to_bytes(), 2e-4), Receipt::Duplicate);
    assert_eq!(krc.receive(&old.to_bytes(), 2e-4), Receipt::Old { behind: 1 });
    assert_eq!(krc.receive(&ahead.to_bytes(), 2e-4), Receipt::Unexpected);
    let after = *krc.counters();
    assert_eq!(after.duplicates - before.duplicates, 1);
    assert_eq!((after.old - before.old, after.unexpected - before.unexpected), (1, 1));
    assert_eq!(after.answered, before.answered, "no second answer to one measurement");
    // The next cycle takes the strays for nothing: it is missed when nobody answers it.
    let next = krc.measurement().unwrap();
    assert_eq!(next.header.send_seq_count, msr.header.send_seq_count.wrapping_add(1));
    let missed = krc.finish_cycle().unwrap();
    assert!(!missed.answered);
    assert_eq!(krc.receive(&s.reply(&next).to_bytes(), 2e-4), Receipt::NotListening);
    assert_eq!(krc.counters().missed, after.missed + 1);
}

/// Runs 200 cycles answering with the latencies of `pattern` (in periods, cycled) and
/// returns the last measurement's statistics and quality.
fn quality_under(pattern: &[f64]) -> (fri_protocol::InterfaceStatistics, Quality) {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    let mut msr = None;
    for k in 0..200 {
        s.latency = pattern[k % pattern.len()] * 1e-3;
        msr = Some(cycle(&mut krc, &mut s).0);
    }
    let msr = msr.unwrap();
    (msr.interface.statistics, msr.interface.quality)
}

#[test]
fn quality_follows_reply_delays() {
    let cases: [(&[f64], Quality); 6] = [
        (&[0.2], Quality::Perfect),
        (&[0.6], Quality::Ok),
        (&[0.8], Quality::Bad),
        (&[1.2], Quality::Unacceptable),
        (&[0.1, 0.5], Quality::Bad), // jitter 0.4 periods > 0.35 (OK)
        (&[0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 1.2], Quality::Bad), // 90 % answered
    ];
    for (pattern, expected) in cases {
        let (stats, quality) = quality_under(pattern);
        eprintln!("latencies {pattern:?} periods: {stats:?} -> {quality:?}");
        assert_eq!(quality, expected, "{pattern:?}");
        let answered: Vec<f64> = pattern.iter().copied().filter(|l| *l < 1.0).collect();
        let rate = answered.len() as f64 / pattern.len() as f64;
        assert!((f64::from(stats.answer_rate) - rate).abs() < 1e-6);
        assert!((f64::from(stats.miss_rate) - (1.0 - rate)).abs() < 1e-6);
        if !answered.is_empty() {
            let mean = answered.iter().sum::<f64>() / answered.len() as f64 * 1e-3;
            assert!((f64::from(stats.latency) - mean).abs() < 1e-7, "{stats:?}");
        }
        // missCounter counts every miss since friOpen (200 cycles, the first measurement
        // is the one whose answer counts in the first finish).
        let misses = (0..200).filter(|k| pattern[k % pattern.len()] >= 1.0).count() as u32;
        // The measurement reports the statistics before its own cycle: the last one
        // carries 199 cycles.
        let reported = (0..199).filter(|k| pattern[k % pattern.len()] >= 1.0).count() as u32;
        assert!(stats.miss_counter == reported || stats.miss_counter == misses);
    }
    let (stats, _) = quality_under(&[0.1, 0.5]);
    assert!((f64::from(stats.jitter) - 0.4e-3).abs() < 1e-7, "{stats:?}");
}

#[test]
fn quality_drop_in_cmd_falls_back_to_mon() {
    let mut krc = krc_with(|_| {});
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    run(&mut krc, &mut s, 100);
    // Answers now arrive after 0.95 periods: the latency average rises past BAD (0.9).
    s.latency = 0.95e-3;
    let (msr, k) = run_until(&mut krc, &mut s, 200, |m| m.interface.state == FriState::Monitor);
    eprintln!("quality drop: MON after {k} slow answers, {:?}", msr.interface.statistics);
    assert!((80..=100).contains(&k), "{k}");
    assert_eq!(msr.krl.int_data[STRATEGY], 1);
    let fired = checks_fired(&mut krc);
    assert_eq!(fired, [(Check::Quality, Reaction::Monitor)]);
    assert!(!krc.brakes(), "quality: MON, the robot stopped by the impedance, no brakes");

    // The same while the arm moves fast: the answer to the last CMD measurement carries
    // `msrJntPos`, not the mirror, and must not count as a mirroring error.
    // (A tight mirror tolerance, 10 µrad, makes any motion in the last cycle count.)
    let mut krc = krc_with(|c| c.krc.checks.not_mirrored.tolerance = 1e-5);
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    s.add[0] = 0.5; // N·m on A1: it turns faster and faster
    run(&mut krc, &mut s, 100);
    s.latency = 0.95e-3;
    run_until(&mut krc, &mut s, 200, |m| m.interface.state == FriState::Monitor);
    let speed = krc.plant().dq()[0].abs();
    assert!(speed > 0.05, "{speed}");
    assert_eq!(checks_fired(&mut krc), [(Check::Quality, Reaction::Monitor)], "at {speed} rad/s");
}

/// The arm in CMD with `k = 0, d = 0, addJntTrq = 0` for `seconds`: the largest distance
/// from the start pose [rad] and the checks that fired.
fn gravity_compensation_drift(gravity_model: Option<&str>, seconds: f64) -> (f64, Vec<Check>) {
    let mut krc = krc_with(|c| c.krc.gravity_model = gravity_model.map(repo_path));
    let mut s = Script::new();
    let q0 = *krc.plant().q();
    into_cmd(&mut krc, &mut s);
    let mut drift: f64 = 0.0;
    for _ in 0..(seconds * 1e3) as usize {
        cycle(&mut krc, &mut s);
        drift = drift.max((krc.plant().q() - q0).amax());
    }
    (drift, checks_fired(&mut krc).into_iter().map(|(c, _)| c).collect())
}

#[test]
fn gravity_compensation_holds_the_arm_still() {
    let (drift, fired) = gravity_compensation_drift(None, 5.0);
    assert_eq!(fired, []);
    eprintln!("k = d = τ = 0 in CMD, g_KRC = the plant's model: drift {drift:.2e} rad in 5 s");
    assert!(drift < 1e-6, "{drift}");
}

#[test]
fn a_wrong_gravity_model_makes_the_arm_drift() {
    let (drift, fired) = gravity_compensation_drift(Some("config/model-lwr-isir.toml"), 0.5);
    eprintln!("k = d = τ = 0 in CMD, g_KRC = the ISIR parameters: drift {drift:.3} rad in 0.5 s");
    assert!(drift > 0.05, "{drift}");
    assert_eq!(fired, []);
    // A URDF works as the gravity model too.
    let (drift_urdf, _) = gravity_compensation_drift(Some("models/kuka_lwr4plus_isir.urdf"), 0.5);
    assert!((drift_urdf - drift).abs() < 1e-9);
    // Left alone, the arm falls until the KRC's speed monitoring stops it.
    let (_, fired) = gravity_compensation_drift(Some("config/model-lwr-isir.toml"), 1.5);
    assert_eq!(fired, [Check::SpeedLimit]);
}

#[test]
fn the_measurement_reports_what_the_krc_reports() {
    let mut krc = krc_with(|c| {
        c.loads.push(LoadConfig {
            frame: Some("tcp".to_owned()),
            force: [5.0, -3.0, -20.0],
            moment: [0.5, 0.0, -0.2],
            joint: None,
            torque: 0.0,
            start: 0.0,
            end: f64::INFINITY,
        });
        c.krc.estimate.relative_error = 0.1;
    });
    let mut s = Script::new();
    let msr = run(&mut krc, &mut s, 1000);
    let model = krc.model().clone();
    let q = *krc.plant().q();
    let tcp = model.frame_id("tcp").unwrap();
    let j = model.frame_jacobian(&q, tcp);
    let f = |v: &[f32; 7]| SVector::<f64, 7>::from_fn(|i, _| f64::from(v[i]));
    // The arm is held (MON impedance against the load), nearly still.
    assert!(krc.plant().dq().amax() < 1e-3);
    let tau_ext = j.transpose() * Vector6::new(5.0, -3.0, -20.0, 0.5, 0.0, -0.2);
    let est = f(&msr.data.est_ext_jnt_trq);
    assert!((est - tau_ext * 1.1).amax() < 1e-2, "{est} vs {tau_ext}");
    let wrench = msr.data.est_ext_tcp_ft;
    // Fx Fy Fz Tz Ty Tx, with the 10 % estimate error.
    let expected = [5.5, -3.3, -22.0, -0.22, 0.0, 0.55];
    for i in 0..6 {
        assert!((f64::from(wrench.0[i]) - expected[i]).abs() < 1e-2, "{wrench:?}");
    }
    // The Jacobian in KUKA's row order (x y z rz ry rx), at the tcp.
    let wire = msr.data.jacobian.to_kuka_order();
    let expected_j = Jacobian::from_conventional(&j).to_kuka_order();
    assert!((wire - expected_j).amax() < 1e-5);
    assert!((wire.row(3) - j.row(5)).amax() < 1e-5, "row 3 is about z");
    let m = msr.data.mass_matrix.to_matrix();
    assert!((m - model.mass_matrix(&q)).amax() < 1e-5);
    let g = model.gravity_torque(&q);
    assert!((f(&msr.data.gravity) - g).amax() < 1e-3);
    // msrJntTrq: the motor torque, gravity minus what the load carries, at rest.
    assert!((f(&msr.data.msr_jnt_trq) - (g - tau_ext)).amax() < 0.05, "{:?}", msr.data.msr_jnt_trq);
    let pose = model.frame_pose(&q, tcp);
    assert!((msr.data.msr_cart_pos.translation() - pose.translation.vector).amax() < 1e-4);
    let cmd_pose = model.frame_pose(&f(&msr.data.cmd_jnt_pos), tcp);
    assert!((msr.data.cmd_cart_pos.translation() - cmd_pose.translation.vector).amax() < 1e-6);
    // The setpoint is where friOpen found the robot; it sags by τ/k under the load.
    assert_eq!(msr.data.cmd_jnt_pos_fri_offset, [0.0; 7]);
    let sag = (q - f(&msr.data.cmd_jnt_pos)).amax();
    assert!(sag > 1e-3 && sag < 0.05, "sag {sag}");
    assert!(msr.robot.temperature.iter().all(|t| *t >= 30.0 && *t < 31.0));
    assert!(msr.robot.temperature[1] > 30.0, "A2 carries the most torque");
    assert_eq!(msr.interface.safety_limits, 1.0);
    assert!((msr.interface.timestamp - 0.999).abs() < 1e-6);
}

#[test]
fn drives_off_hold_the_robot_and_move_the_setpoint() {
    let mut krc = krc_with(|c| {
        c.krc.power_off.push(lwrd::sim::krc::Window { start: 0.3, end: 0.5 });
    });
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    // A torque on A1 moves the arm until the drives go off at 0.3 s.
    s.add[0] = 0.8;
    let mut moved_while_off = 0.0f64;
    let mut q_off = None;
    for _ in 0..450 {
        let (msr, _) = cycle(&mut krc, &mut s);
        if msr.robot.power == 0 {
            let q = *krc.plant().q();
            let q_at = *q_off.get_or_insert(q);
            moved_while_off = moved_while_off.max((q - q_at).amax());
            assert_eq!(msr.interface.state, FriState::Command, "CMD with drives off");
            // The mirror value follows the held position.
            let mirror = msr.data.mirror_jnt_pos();
            assert!((f64::from(mirror[0]) - q[0]).abs() < 1e-6);
        }
    }
    assert!(q_off.is_some());
    assert_eq!(moved_while_off, 0.0, "held while the drives are off");
    let msr = run(&mut krc, &mut s, 100);
    assert_eq!(msr.robot.power, 0x7F);
    assert_eq!(msr.interface.state, FriState::Command);
    // One drain: the power events, and no check fired (the remote mirrored while the drives
    // were off).
    let events: Vec<EventKind> = krc.drain_events().map(|e| e.kind).collect();
    let powers: Vec<bool> = events
        .iter()
        .filter_map(|e| match e {
            EventKind::Power { on } => Some(*on),
            _ => None,
        })
        .collect();
    assert_eq!(powers, [false, true], "the drives went off at 0.3 s and on at 0.5 s: {events:?}");
    assert!(!events.iter().any(|e| matches!(e, EventKind::Check { .. })), "{events:?}");
}

#[test]
fn restart_resets_the_counters_and_reopens() {
    let mut krc = krc_with(|c| c.krc.first_seq = 65530);
    let mut s = Script::new();
    into_cmd(&mut krc, &mut s);
    s.answer = false;
    run(&mut krc, &mut s, 2);
    s.answer = true;
    let msr = run(&mut krc, &mut s, 5);
    assert!(msr.interface.statistics.miss_counter >= 2);
    assert!(msr.header.send_seq_count < 100, "wrapped past 65535");
    krc.restart(50);
    let mut silent = 0;
    let msr = loop {
        if let Some(msr) = krc.measurement() {
            break msr;
        }
        krc.finish_cycle().unwrap();
        silent += 1;
        assert!(silent <= 50);
    };
    assert_eq!(silent, 50);
    assert_eq!(msr.header.send_seq_count, 65530, "counter reset to first_seq");
    assert_eq!(msr.interface.state, FriState::Monitor);
    assert_eq!(msr.interface.statistics.miss_counter, 0);
    assert_eq!(msr.krl.int_data[REQUEST], 10);
    krc.finish_cycle().unwrap();
    let events: Vec<_> = krc.drain_events().map(|e| e.kind).collect();
    assert!(events.iter().any(|e| matches!(e, EventKind::Restart { silent_cycles: 50 })));
    assert!(events.iter().any(|e| matches!(
        e,
        EventKind::State { from: FriState::Off, to: FriState::Monitor, cause: StateCause::Open }
    )));
}

#[test]
fn the_emulator_is_deterministic() {
    let bytes = |seed: u64| {
        let mut krc = krc_with(|c| {
            c.sensor.noise_std = 1e-4;
            c.peer.seed = seed;
        });
        let mut s = Script::new();
        s.request = 10;
        let mut all = Vec::new();
        for _ in 0..300 {
            all.extend_from_slice(&krc.measurement().unwrap().to_bytes());
            let msr = MsrDatagram::decode(&all[all.len() - 916..]).unwrap();
            krc.receive(&s.reply(&msr).to_bytes(), 0.0);
            krc.finish_cycle().unwrap();
        }
        all
    };
    assert_eq!(bytes(3), bytes(3));
    assert_ne!(bytes(3), bytes(4));
}

#[test]
fn configuration_errors_name_the_key() {
    let err = |f: &dyn Fn(&mut SimConfig)| {
        let mut c = sim_config();
        f(&mut c);
        c.build_krc().unwrap_err().to_string()
    };
    let e = err(&|c| c.krc.strategy = 20);
    assert!(e.contains("krc.strategy") && e.contains("20"), "{e}");
    let e = err(&|c| c.peer.period_ms = Some(0));
    assert!(e.contains("peer.period_ms"), "{e}");
    let e = err(&|c| c.faults.msr.loss = 1.5);
    assert!(e.contains("faults.msr.loss") && e.contains("1.5"), "{e}");
    let e = err(&|c| c.krc.quality.ok.answer_rate = 0.999);
    assert!(e.contains("krc.quality.ok"), "{e}");
    let e = err(&|c| c.krc.monitor.stiffness = lwrd::sim::krc::PerJoint::PerJoint(vec![1.0; 3]));
    assert!(e.contains("krc.monitor.stiffness"), "{e}");
    // Any key can be set from the command line (`--set`), with the same checks.
    let path = repo_path("config/sim.toml");
    let sets =
        ["krc.checks.speed_limit.max_deviation=0.05".to_owned(), "peer.clock=lockstep".to_owned()];
    let c = SimConfig::load_with(&path, &sets).unwrap();
    assert_eq!(c.krc.checks.speed_limit.max_deviation, 0.05);
    assert_eq!(c.peer.clock, lwrd::sim::peer::Clock::Lockstep, "a bare word is a string");
    let e = SimConfig::load_with(&path, &["krc.handshake.start_cycle=5".to_owned()]).unwrap_err();
    assert!(e.to_string().contains("start_cycle"), "{e}");
    let text = std::fs::read_to_string(repo_path("config/sim.toml")).unwrap();
    let bad = text.replace("timeout_ms = 100 ", "timeout_msec = 100 ");
    let e = SimConfig::from_toml_str(&bad, &repo_path("config")).unwrap_err().to_string();
    assert!(e.contains("timeout_msec"), "{e}");
}

/// The simulated KRC running the Stanford FRI-Library's `FRIControl.src`, with a pull of
/// 3 N·m on A2 so that the arm, held by the monitor-mode impedance, sags 3 mrad from its
/// setpoint.
fn stanford_krc(on_close: &str) -> Krc {
    krc_with(|c| {
        c.krc.handshake.program = fri_protocol::KrlProgram::Stanford;
        c.krc.handshake.on_close = match on_close {
            "reopen" => lwrd::sim::krc::OnClose::Reopen,
            _ => lwrd::sim::krc::OnClose::Exit,
        };
        c.loads.push(LoadConfig {
            frame: None,
            force: [0.0; 3],
            moment: [0.0; 3],
            joint: Some(lwrd::sim::peer::JointRef::Number(2)),
            torque: 3.0,
            start: 0.0,
            end: f64::INFINITY,
        });
    })
}

const STATUS: usize = fri_protocol::krl::STATUS_INDEX;
const TOKEN: usize = fri_protocol::krl::INFO_INDEX;

/// The sequences a Stanford-library remote sends (`StartRobot`, `StopRobot`, the
/// destructor's close), replayed against the simulated Stanford program, with the
/// program's own timing: friOpen at 2 ms, status 10 after its 0.3 s message, friStart 0.3 s
/// after a start request, status 20 another 0.3 s later (and kept across a fall-back),
/// friStop on a stop request, the loop left when the request equals the close token.
#[test]
fn the_stanford_program_serves_the_fri_librarys_start_stop_restart_and_close() {
    let mut krc = stanford_krc("reopen");
    assert_eq!(krc.period_ms(), 2, "friOpen(2)");
    let mut s = Script { flags: CommandFlags::empty(), ..Script::new() };
    // Before its message is done the program reports nothing; the close token is there.
    let (first, _) = cycle(&mut krc, &mut s);
    assert_eq!((first.krl.int_data[STATUS], first.krl.int_data[TOKEN]), (0, 30));
    let (msr, k) = run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 10);
    assert!((145..=150).contains(&k), "status 10 after 0.3 s: {k} cycles");
    run(&mut krc, &mut s, 100);
    // StartRobot: SetControlScheme (flags 0x35, strategy 30, jntPos = the measured
    // position, once), then request 10. The arm sags 3 mrad below its setpoint: the
    // measured position is not the setpoint, and the start goes through all the same.
    let sag = msr.data.mirror_jnt_pos()[1] - msr.data.msr_jnt_pos[1];
    assert!(sag.abs() > 2e-3, "the monitor impedance holds 3 N·m with {sag} rad");
    // (The application's joint impedance, as the library's example: 1000 N·m/rad, 0.7.)
    s.flags = CommandFlags::JOINT_IMPEDANCE;
    s.pos = Pos::Fixed(msr.data.msr_jnt_pos);
    s.stiffness = [1000.0; 7];
    s.damping = [0.7; 7];
    s.request = 10;
    let (_, to_cmd) = run_until(&mut krc, &mut s, 400, |m| m.interface.state == FriState::Command);
    assert!((150..=180).contains(&to_cmd), "friStart 0.3 s after the request: {to_cmd}");
    let (_, to_20) = run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 20);
    assert!((148..=151).contains(&to_20), "status 20 0.3 s after friStart: {to_20}");
    let fired = checks_fired(&mut krc);
    assert!(fired.is_empty(), "no check for a remote mirroring msrJntPos: {fired:?}");
    // A fall-back: the answers stop for longer than the KRC bridges.
    s.answer = false;
    run(&mut krc, &mut s, 10);
    s.answer = true;
    let msr = run(&mut krc, &mut s, 5);
    assert_eq!(msr.interface.state, FriState::Monitor);
    assert_eq!(msr.krl.int_data[STATUS], 20, "the status stays 20 until friStop");
    // The library's stale command in MON (far from both setpoint and measured position) is
    // not what the KRC applies: nothing fires until a start looks at it.
    s.pos = Pos::Off { joint: 1, delta: 0.004 };
    run(&mut krc, &mut s, 500);
    let msr = run(&mut krc, &mut s, 1);
    assert_eq!(msr.interface.state, FriState::Monitor, "request 10 kept: no new friStart");
    let fired: Vec<_> = checks_fired(&mut krc).into_iter().map(|(c, _)| c).collect();
    assert_eq!(fired, [Check::CommandMissing]);
    // StartRobot again: StopRobot first (status 20), then the start.
    s.request = 20;
    let (_, k) = run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 10);
    assert!((145..=180).contains(&k), "status 10 0.3 s after friStop: {k}");
    s.pos = Pos::Measured;
    s.request = 10;
    run_until(&mut krc, &mut s, 400, |m| m.interface.state == FriState::Command);
    run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 20);
    // The destructor: StopRobot (still in CMD), then the close token echoed.
    s.request = 20;
    run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 10);
    let msr = run(&mut krc, &mut s, 1);
    s.request = msr.krl.int_data[TOKEN];
    assert_eq!(s.request, 30);
    let (_, k) = run_until(&mut krc, &mut s, 100, |m| m.interface.state == FriState::Off);
    assert!(k <= 30, "friClose within the loop's 50 ms: {k}");
    assert!(krc.measurement().is_none(), "silent after friClose");
    krc.finish_cycle().unwrap();
    // Started over (on_close = "reopen"), it has seen 30 last: its token is now 40, and a
    // request of 30 left over from the last run does not close it again.
    let reopened = (0..400).find_map(|_| {
        let m = krc.measurement();
        if m.is_none() {
            krc.finish_cycle().unwrap();
        }
        m
    });
    let reopened = reopened.expect("friOpen again");
    assert_eq!(reopened.krl.int_data[TOKEN], 40);
    krc.finish_cycle().unwrap();
    let msr = run(&mut krc, &mut s, 300);
    assert_eq!(msr.interface.state, FriState::Monitor, "30 is not its token any more");
    s.request = 40;
    run_until(&mut krc, &mut s, 100, |m| m.interface.state == FriState::Off);
}

/// A start with the stale command far from both the setpoint and the measured position is
/// refused at friStart (check 3), and so is a close while in CMD preceded by a friStop.
#[test]
fn the_stanford_program_refuses_a_start_far_from_the_mirror_and_stops_before_it_closes() {
    let mut krc = stanford_krc("exit");
    let mut s = Script { pos: Pos::Off { joint: 1, delta: 0.01 }, request: 10, ..Script::new() };
    let msr = run(&mut krc, &mut s, 500);
    assert_eq!(msr.interface.state, FriState::Monitor, "refused");
    assert_eq!(msr.krl.int_data[STATUS], 20, "friStart was called all the same");
    assert_eq!(checks_fired(&mut krc), [(Check::NotMirrored, Reaction::Brakes)]);
    assert!(krc.brakes());
    // Mirrored again: the brakes come off; StopRobot, StartRobot, then the close in CMD.
    s.pos = Pos::Measured;
    s.request = 20;
    run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 10);
    assert!(!krc.brakes());
    s.request = 10;
    run_until(&mut krc, &mut s, 400, |m| m.interface.state == FriState::Command);
    run_until(&mut krc, &mut s, 400, |m| m.krl.int_data[STATUS] == 20);
    s.request = 30;
    let (msr, k) = run_until(&mut krc, &mut s, 400, |m| m.interface.state == FriState::Monitor);
    assert!(k <= 30, "friStop within the loop's 50 ms: {k}");
    assert_eq!(msr.krl.int_data[STATUS], 20, "its message first, then status 10");
    let (_, k) = run_until(&mut krc, &mut s, 400, |m| m.interface.state == FriState::Off);
    assert!((148..=152).contains(&k), "friClose after friStop's 0.3 s message: {k}");
    assert!(krc.measurement().is_none());
    krc.finish_cycle().unwrap();
    assert!(krc.is_finished(), "on_close = exit: the program ended");
}

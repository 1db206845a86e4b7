//! The FRI session against a scripted KRC (no dynamics, no UDP): the FRI rules it must keep
//! (flags fixed, positions mirrored, no torque outside CMD), the start and stop handshake
//! through the KRL user data, the blend-in, and the fault path.

use crate::common::repo_path;
use fri_protocol::krl;
use fri_protocol::{CommandFlags, FriState, MsrDatagram, Quality};
use lwrd::control::{Controller, Hierarchy, HierarchyConfig, Law, Singularity, VelocityEstimator};
use lwrd::daemon::{Fault, Request, Session, SessionConfig, State};
use lwrd::model::{Model, ModelConfig};

fn session() -> Session {
    session_with(|_| {})
}

fn session_with(change: impl FnOnce(&mut SessionConfig)) -> Session {
    session_of(change, Singularity::default())
}

/// A session with the singularity handling `singularity`.
fn session_of(change: impl FnOnce(&mut SessionConfig), singularity: Singularity) -> Session {
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
    let model: Model<7> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    let mut defaults = SessionConfig::defaults(&model);
    change(&mut defaults);
    let mut controller = Controller::new(model, hierarchy, Law::default());
    controller.set_singularity(singularity);
    Session::new(defaults, controller, VelocityEstimator::new(None).unwrap())
}

const Q0: [f32; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];

/// A KRC that reports a standing robot: MON or CMD, quality, drives.
struct Krc {
    seq: u16,
    state: FriState,
    quality: Quality,
    power: u16,
    q: [f32; 7],
}

impl Krc {
    fn new() -> Self {
        Self { seq: 100, state: FriState::Monitor, quality: Quality::Perfect, power: 0x7F, q: Q0 }
    }

    fn msr(&mut self) -> MsrDatagram {
        self.seq = self.seq.wrapping_add(1);
        let mut m = MsrDatagram::standing(self.q, self.seq);
        m.interface.state = self.state;
        m.interface.quality = self.quality;
        m.robot.power = self.power;
        m.data.cmd_jnt_pos_fri_offset = [0.001; 7];
        m.data.gravity = [0.0, 29.4, 1.7, -11.8, 0.34, 0.01, 0.001];
        m
    }
}

#[test]
fn monitor_mode_mirrors_and_sends_no_torque() {
    let (mut s, mut krc) = (session(), Krc::new());
    assert_eq!(s.state(), State::Waiting);
    for _ in 0..50 {
        let msr = krc.msr();
        let cmd = s.on_measurement(&msr, None).expect("every new measurement is answered");
        assert_eq!(cmd.header.refl_seq_count, msr.header.send_seq_count, "reflects the counter");
        assert_eq!(cmd.command.flags, CommandFlags::JOINT_IMPEDANCE, "flags fixed");
        assert_eq!(cmd.command.jnt_pos, msr.data.mirror_jnt_pos(), "mirrored");
        assert_eq!(cmd.command.add_jnt_trq, [0.0; 7]);
        assert_eq!(cmd.command.jnt_stiffness, [0.0; 7]);
        assert_eq!(cmd.krl.int_data[14], krl::STRATEGY_JOINT_IMPEDANCE);
        assert_eq!(cmd.krl.int_data[15], krl::REQUEST_STOP, "no start requested");
    }
    assert_eq!(s.state(), State::Monitoring);
    // A duplicate is not answered.
    krc.seq = krc.seq.wrapping_sub(1);
    assert!(s.on_measurement(&krc.msr(), None).is_none());
    assert_eq!(s.counters().ignored, 1);
}

#[test]
fn start_engage_run_and_stop() {
    let (mut s, mut krc) = (session(), Krc::new());
    let step = |s: &mut Session, krc: &mut Krc| s.on_measurement(&krc.msr(), None).unwrap();
    step(&mut s, &mut krc);
    s.request(Request::Start);
    let cmd = step(&mut s, &mut krc);
    assert_eq!(s.state(), State::Starting);
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_START, "friStart requested through the KRL data");
    assert_eq!(cmd.command.add_jnt_trq, [0.0; 7], "no torque before CMD");
    // The KRL program switches to CMD: engage, blend in from zero.
    krc.state = FriState::Command;
    let first = step(&mut s, &mut krc);
    assert_eq!(s.state(), State::Engaging);
    assert_eq!(first.command.jnt_pos, krc.q, "in CMD jntPos follows msrJntPos");
    let gravity_cancelled: f32 = first.command.add_jnt_trq.iter().map(|t| t.abs()).sum();
    assert!(
        gravity_cancelled < 1.0,
        "the torque starts near zero: {:?}",
        first.command.add_jnt_trq
    );
    let mut last = first;
    for _ in 0..600 {
        last = step(&mut s, &mut krc);
    }
    assert_eq!(s.state(), State::Running, "blended in after 0.5 s");
    // Holding still at the latched pose: τ ≈ g(q) of our model; minus the KRC's gravity.
    let g_model = s.controller().sweep().gravity;
    let g_krc = krc.msr().data.gravity;
    krc.seq = krc.seq.wrapping_sub(1);
    for k in 0..7 {
        let expected = g_model[k] as f32 - g_krc[k];
        assert!(
            (last.command.add_jnt_trq[k] - expected).abs() < 0.05,
            "joint {k}: {} vs {expected}",
            last.command.add_jnt_trq[k]
        );
    }
    // Stop: blend out, then friStop, then MON.
    s.request(Request::Stop);
    step(&mut s, &mut krc);
    assert_eq!(s.state(), State::Stopping, "{:?}", s.fault());
    let mut requested_stop = false;
    for _ in 0..600 {
        let cmd = step(&mut s, &mut krc);
        requested_stop |= cmd.krl.int_data[15] == krl::REQUEST_STOP;
        if requested_stop {
            krc.state = FriState::Monitor;
        }
    }
    assert!(requested_stop);
    assert_eq!(s.state(), State::Monitoring);
    assert_eq!(s.fault(), None);
}

#[test]
fn faults_brake_then_refuse_motion_until_recovered() {
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Start);
    krc.state = FriState::Command;
    for _ in 0..700 {
        s.on_measurement(&krc.msr(), None);
    }
    assert_eq!(s.state(), State::Running);
    // A NaN in the measurement.
    let mut bad = krc.msr();
    bad.data.msr_jnt_pos[3] = f32::NAN;
    let cmd = s.on_measurement(&bad, None).unwrap();
    assert!(cmd.check_finite().is_ok(), "never a non-finite value on the wire");
    assert_eq!(s.state(), State::Braking);
    assert_eq!(s.fault(), Some(Fault::NonFiniteInput { field: "data.msr_jnt_pos", index: 3 }));
    // Braking: joint damping only, then friStop; the KRC goes to MON: Faulted.
    let mut asked_stop = false;
    for _ in 0..700 {
        let cmd = s.on_measurement(&krc.msr(), None).unwrap();
        if cmd.krl.int_data[15] == krl::REQUEST_STOP {
            asked_stop = true;
            krc.state = FriState::Monitor;
        }
    }
    assert!(asked_stop);
    assert_eq!(s.state(), State::Faulted);
    // Start is refused while faulted; recover goes back to Monitoring.
    s.request(Request::Start);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Faulted);
    s.request(Request::Recover);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Monitoring);
    assert_eq!(s.fault(), None);
}

#[test]
fn krc_leaving_command_mode_and_missing_packets_fault() {
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Start);
    krc.state = FriState::Command;
    for _ in 0..10 {
        s.on_measurement(&krc.msr(), None);
    }
    krc.power = 0;
    s.on_measurement(&krc.msr(), None);
    assert!(matches!(s.fault(), Some(Fault::KrcLeftCommand { power: 0, .. })), "{:?}", s.fault());
    // A fresh session: a gap of 5 sequence numbers while commanding.
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Start);
    krc.state = FriState::Command;
    s.on_measurement(&krc.msr(), None);
    s.on_measurement(&krc.msr(), None);
    krc.seq = krc.seq.wrapping_add(5);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), Some(Fault::MissedPackets { missed: 5, allowed: 3 }));
    assert_eq!(s.counters().missed, 5);
}

/// Engages a session against the scripted KRC and runs it until Running.
fn running(mut s: Session) -> (Session, Krc) {
    let mut krc = Krc::new();
    engage_with(&mut s, &mut krc);
    (s, krc)
}

#[test]
fn each_guard_faults_with_its_numbers() {
    // Task-error bound on level 1: the robot is pushed slowly (0.5 rad/s on joint 1) away
    // from the latched pose until the TCP is more than 1 cm off.
    let (mut s, mut krc) = running(session_with(|c| c.task_error_bound[0] = 0.01));
    for _ in 0..200 {
        krc.q[0] += 0.0005;
        s.on_measurement(&krc.msr(), None);
    }
    assert!(
        matches!(s.fault(), Some(Fault::TaskError { level: 1, bound: 0.01, .. })),
        "{:?}",
        s.fault()
    );
    // Position margin: joint 4 at 0.03 rad from its limit of 120°.
    let (mut s, mut krc) = running(session());
    krc.q[3] = (120f32.to_radians()) - 0.03;
    s.on_measurement(&krc.msr(), None);
    assert!(matches!(s.fault(), Some(Fault::PositionLimit { joint: 3, .. })), "{:?}", s.fault());
    // Velocity guard: a jump of 0.01 rad in one millisecond is 10 rad/s.
    let (mut s, mut krc) = running(session());
    krc.q[5] += 0.01;
    s.on_measurement(&krc.msr(), None);
    assert!(matches!(s.fault(), Some(Fault::VelocityLimit { joint: 5, .. })), "{:?}", s.fault());
    // Quality at the minimum (OK) keeps commanding; below it faults.
    let (mut s, mut krc) = running(session());
    krc.quality = Quality::Ok;
    for _ in 0..100 {
        s.on_measurement(&krc.msr(), None);
    }
    assert_eq!((s.state(), s.fault()), (State::Running, None), "OK is the minimum");
    krc.quality = Quality::Bad;
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), Some(Fault::Quality { quality: Quality::Bad, minimum: Quality::Ok }));
}

#[test]
fn torques_are_saturated_and_rate_limited_and_counted() {
    let (mut s, mut krc) = running(session_with(|c| {
        c.torque_limit = nalgebra::SVector::from_element(0.5);
        c.torque_rate_limit = 100.0;
    }));
    // A growing error (0.5 rad/s on joint 2): the law soon asks for more than 0.5 N·m.
    let mut last = s.on_measurement(&krc.msr(), None).unwrap().command.add_jnt_trq;
    for _ in 0..100 {
        krc.q[1] += 0.0005;
        let cmd = s.on_measurement(&krc.msr(), None).unwrap();
        for k in 0..7 {
            assert!(cmd.command.add_jnt_trq[k].abs() <= 0.5 + 1e-6, "saturated");
            assert!(
                (cmd.command.add_jnt_trq[k] - last[k]).abs() <= 0.1 + 1e-5,
                "at most 100 N·m/s × 1 ms per cycle"
            );
        }
        last = cmd.command.add_jnt_trq;
    }
    assert!(
        s.counters().torque_saturated > 0 && s.counters().rate_limited > 0,
        "{:?}",
        s.counters()
    );
}

#[test]
fn the_answer_to_a_non_finite_measurement_carries_the_krl_request() {
    // Running: the fault brakes in CMD, so the answer still asks for friStart (10).
    let (mut s, mut krc) = running(session());
    let mut bad = krc.msr();
    bad.data.gravity[1] = f32::NAN;
    let cmd = s.on_measurement(&bad, None).unwrap();
    assert_eq!(s.state(), State::Braking);
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_START, "friStart kept while braking in CMD");
    assert_eq!(cmd.krl.int_data[14], krl::STRATEGY_JOINT_IMPEDANCE);
    // Monitoring: nothing to brake; the answer asks for friStop (20).
    let (mut s, mut krc) = (session(), Krc::new());
    for _ in 0..5 {
        s.on_measurement(&krc.msr(), None);
    }
    let mut bad = krc.msr();
    bad.data.msr_jnt_pos[0] = f32::INFINITY;
    let cmd = s.on_measurement(&bad, None).unwrap();
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_STOP);
    assert_eq!(s.state(), State::Faulted, "outside CMD the KRC holds the robot itself");
    assert_eq!(s.counters().rejected, 1, "the datagram counted as rejected");
}

#[test]
fn a_non_finite_first_measurement_begins_no_session() {
    let (mut s, mut krc) = (session(), Krc::new());
    let mut bad = krc.msr();
    bad.data.msr_jnt_pos[0] = f32::NAN;
    assert!(s.on_measurement(&bad, None).is_none(), "not answered");
    assert_eq!(s.state(), State::Waiting);
    assert_eq!(s.fault(), None);
    assert_eq!(s.counters().rejected, 1);
    s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.state(), State::Monitoring);
}

/// Experiment #1's plan, begun at the session's desired values.
fn exp1_plan(s: &Session) -> lwrd::trajectory::Plan<7> {
    use lwrd::trajectory::{Plan, TrajectoryLimits, Upload};
    let text = std::fs::read_to_string(repo_path("config/trajectory-exp1.json")).unwrap();
    let limits = TrajectoryLimits::default();
    let upload = Upload::from_json(&text, &limits).unwrap();
    let hierarchy = s.controller().hierarchy().clone();
    let (plan, _) = Plan::build(&upload, &hierarchy, s.controller().model(), &limits).unwrap();
    plan.begin(s.desired()).unwrap()
}

#[test]
fn a_trajectory_runs_on_while_stopping_and_ends_with_a_fault() {
    let (mut s, mut krc) = running(session_with(|c| c.task_error_bound = [f64::INFINITY; 7]));
    let plan = exp1_plan(&s);
    s.start_trajectory();
    for _ in 0..1000 {
        s.on_measurement(&krc.msr(), Some(&plan));
    }
    let before = s.trajectory_time().expect("tracking");
    assert!(before > 0.9, "{before}");
    s.request(Request::Stop);
    for _ in 0..100 {
        s.on_measurement(&krc.msr(), Some(&plan));
    }
    assert_eq!(s.state(), State::Stopping);
    let stopping = s.trajectory_time().expect("the trajectory goes on while blending out");
    assert!(stopping > before + 0.09, "{before} → {stopping}");
    krc.quality = Quality::Bad;
    s.on_measurement(&krc.msr(), Some(&plan));
    assert_eq!(s.state(), State::Braking);
    assert_eq!(s.trajectory_time(), None, "a fault ends the trajectory");
    assert_eq!(s.desired().dx.norm(), 0.0, "and holds");
}

#[test]
fn the_trajectory_time_stops_at_the_end_of_the_plan() {
    let (mut s, mut krc) = running(session());
    let plan = exp1_plan(&s);
    s.start_trajectory();
    // 13 s of cycles on a 12 s plan.
    for _ in 0..13_000 {
        s.on_measurement(&krc.msr(), Some(&plan));
    }
    assert_eq!(s.trajectory_time(), Some(plan.duration()), "the time ran past the end");
    assert!(s.desired().dx.norm() < 1e-9, "at rest at the end: {}", s.desired().dx);
}

#[test]
fn rehearsing_the_law_between_measurements_changes_no_answer() {
    // The loop rehearses the law as it wakes to busy-poll, and again while it polls: the
    // same measurements must get
    // the same answers, to the bit, with and without it, through engage, a moving arm, a
    // hold between cycles (new desired values), the stop and monitor mode.
    let mut plain = session();
    let mut rehearsed = session();
    let (mut a, mut b) = (Krc::new(), Krc::new());
    let mut rehearsals_with_law = 0;
    for cycle in 0..2000 {
        let q: [f32; 7] =
            std::array::from_fn(|k| Q0[k] + 0.05 * ((cycle as f32) * 0.004 + k as f32).sin());
        (a.q, b.q) = (q, q);
        match cycle {
            1 => {
                plain.request(Request::Start);
                rehearsed.request(Request::Start);
            }
            2 => (a.state, b.state) = (FriState::Command, FriState::Command),
            900 => {
                plain.hold();
                rehearsed.hold();
            }
            1200 => {
                plain.request(Request::Stop);
                rehearsed.request(Request::Stop);
            }
            _ => {}
        }
        let expected = plain.on_measurement(&a.msr(), None).unwrap();
        // The loop's window rehearses once or more (every 20 µs of it).
        for _ in 0..=cycle % 3 {
            rehearsals_with_law += usize::from(rehearsed.law_ran());
            rehearsed.rehearse();
        }
        let got = rehearsed.on_measurement(&b.msr(), None).unwrap();
        let (mut x, mut y) = ([0u8; fri_protocol::CMD_SIZE], [0u8; fri_protocol::CMD_SIZE]);
        expected.encode(&mut x);
        got.encode(&mut y);
        assert!(x == y, "cycle {cycle}: the answers differ");
        let (p, r) = (&plain.controller().output, &rehearsed.controller().output);
        assert_eq!(format!("{p:?}"), format!("{r:?}"), "cycle {cycle}: the controllers differ");
        if got.krl.int_data[15] == krl::REQUEST_STOP && cycle > 1200 {
            (a.state, b.state) = (FriState::Monitor, FriState::Monitor);
        }
    }
    assert!(rehearsals_with_law > 2000, "the law was rehearsed {rehearsals_with_law} times");
    assert_eq!(rehearsed.state(), State::Monitoring, "{:?}", rehearsed.fault());
}

/// Engages `s` against `krc` (from monitor mode) and runs it until Running.
fn engage_with(s: &mut Session, krc: &mut Krc) {
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Start);
    krc.state = FriState::Command;
    for _ in 0..700 {
        s.on_measurement(&krc.msr(), None);
    }
    assert_eq!(s.state(), State::Running, "{:?}", s.fault());
}

/// Asserts a braking answer: joint damping only, `τ = −D q̇` with the session's estimate.
fn assert_damping_only(s: &Session, cmd: &fri_protocol::CmdDatagram, what: &str) {
    for k in 0..7 {
        let damping = -5.0 * s.dq()[k];
        let sent = f64::from(cmd.command.add_jnt_trq[k]);
        assert!((sent - damping).abs() < 1e-4, "{what}: joint {k} sent {sent} vs −D q̇ {damping}");
    }
}

#[test]
fn a_non_finite_torque_faults_and_is_never_sent() {
    // Gains the session trusts (the sender validates them): an infinite stiffness makes the
    // law's torque NaN (∞ · 0 in the ramp's first step).
    let (mut s, mut krc) = running(session());
    let mut gains = s.controller().hierarchy().gains();
    gains.stiffness = [f64::INFINITY; 7];
    s.ramp_gains(gains, 0.01);
    let cmd = s.on_measurement(&krc.msr(), None).unwrap();
    assert!(matches!(s.fault(), Some(Fault::NonFiniteTorque { joint: 0 })), "{:?}", s.fault());
    assert_eq!(s.state(), State::Braking);
    assert!(cmd.check_finite().is_ok(), "a non-finite torque went on the wire: {cmd:?}");
    assert!(
        cmd.command.add_jnt_trq.iter().all(|t| t.abs() <= 30.0),
        "the replacement is zero, rate-limited from the last torque: {:?}",
        cmd.command.add_jnt_trq
    );
    // Braking from the next cycle: damping only, once the rate limit let the torque there.
    krc.q[2] += 1e-4;
    for cycle in 0..100 {
        krc.q[2] += 1e-5;
        let cmd = s.on_measurement(&krc.msr(), None).unwrap();
        assert!(cmd.check_finite().is_ok());
        if cycle >= 5 {
            assert_damping_only(&s, &cmd, "braking after a NaN torque");
        }
    }
    assert_eq!(s.state(), State::Braking);
}

#[test]
fn a_fault_while_teaching_ends_it_brakes_and_the_next_engage_is_at_full_stiffness() {
    let (mut s, mut krc) = running(session());
    s.teach(true, 0.1);
    for _ in 0..200 {
        s.on_measurement(&krc.msr(), None);
    }
    assert!(s.teaching());
    assert_eq!(s.controller().stiffness_scale(), 0.0, "taught: no stiffness");
    // The hand moves the arm too fast: the velocity guard.
    krc.q[5] += 0.01;
    let cmd = s.on_measurement(&krc.msr(), None).unwrap();
    assert!(matches!(s.fault(), Some(Fault::VelocityLimit { joint: 5, .. })), "{:?}", s.fault());
    assert_eq!(s.state(), State::Braking);
    assert!(!s.teaching(), "the fault ended the teaching");
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_START, "braking keeps the KRC in CMD");
    for cycle in 0..700 {
        krc.q[5] += 1e-5;
        let in_cmd = krc.state == FriState::Command;
        let cmd = s.on_measurement(&krc.msr(), None).unwrap();
        if cycle >= 5 && in_cmd {
            assert_damping_only(&s, &cmd, "braking a taught arm");
        }
        if cmd.krl.int_data[15] == krl::REQUEST_STOP {
            krc.state = FriState::Monitor;
        }
    }
    assert_eq!(s.state(), State::Faulted);
    s.request(Request::Recover);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Monitoring);
    // The next engage, beside a session that never taught, at the same pose: the same
    // stiffness, so the same torque for the same displacement.
    let mut fresh = session();
    let mut twin = Krc { q: krc.q, ..Krc::new() };
    engage_with(&mut s, &mut krc);
    engage_with(&mut fresh, &mut twin);
    assert_eq!(s.controller().stiffness_scale(), 1.0, "engaged at full stiffness");
    assert!(!s.teaching());
    for _ in 0..20 {
        krc.q[1] += 1e-4;
        twin.q[1] += 1e-4;
        let (a, b) = (s.on_measurement(&krc.msr(), None), fresh.on_measurement(&twin.msr(), None));
        let (a, b) = (a.unwrap().command.add_jnt_trq, b.unwrap().command.add_jnt_trq);
        for k in 0..7 {
            assert!(
                (a[k] - b[k]).abs() < 1e-3,
                "joint {k}: {} after teaching vs {} fresh",
                a[k],
                b[k]
            );
        }
    }
}

#[test]
fn the_position_guard_trips_at_the_lower_limit_too_and_not_before_the_margin() {
    // Joint 4's limits are ±120°; the margin 0.05 rad.
    let limit = -(120f32.to_radians());
    // One step of 2.4 rad in 1 ms is far past the velocity limit: only this cycle's position
    // is judged before it (joint by joint, position first).
    let (mut s, mut krc) =
        running(session_with(|c| c.velocity_limit = nalgebra::SVector::from_element(1e6)));
    krc.q[3] = limit + 0.05 + 1e-3;
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), None, "outside the margin: no fault");
    krc.q[3] = limit + 0.05 - 1e-3;
    s.on_measurement(&krc.msr(), None);
    let Some(Fault::PositionLimit { joint: 3, q, limit: l }) = s.fault() else {
        panic!("{:?}", s.fault())
    };
    assert!((l - f64::from(limit)).abs() < 1e-6, "the lower limit is named: {l}");
    assert!((q - f64::from(krc.q[3])).abs() < 1e-9, "{q}");
    // And the upper one, likewise just inside and just past the margin.
    let (mut s, mut krc) =
        running(session_with(|c| c.velocity_limit = nalgebra::SVector::from_element(1e6)));
    krc.q[3] = -limit - 0.05 - 1e-3;
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), None);
    krc.q[3] = -limit - 0.05 + 1e-3;
    s.on_measurement(&krc.msr(), None);
    assert!(
        matches!(s.fault(), Some(Fault::PositionLimit { joint: 3, limit, .. }) if limit > 2.0),
        "{:?}",
        s.fault()
    );
}

#[test]
fn the_velocity_guard_trips_just_past_its_limit_and_not_at_it() {
    let limit = 1.0; // rad/s on every joint: 1 mrad per cycle
    let (mut s, mut krc) =
        running(session_with(|c| c.velocity_limit = nalgebra::SVector::from_element(limit)));
    krc.q[2] += 0.95e-3;
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), None, "0.95 rad/s under a 1 rad/s limit");
    krc.q[2] -= 1.05e-3;
    s.on_measurement(&krc.msr(), None);
    let Some(Fault::VelocityLimit { joint: 2, dq, limit: l }) = s.fault() else {
        panic!("{:?}", s.fault())
    };
    assert!(dq < -1.0 && l == limit, "the velocity, signed, and the limit: {dq} {l}");
}

#[test]
fn the_task_error_bound_holds_on_every_level() {
    // Level 2 (TCP orientation): the wrist turned 0.03 rad against a 0.02 rad bound; level
    // 3 (joint 1): joint 1 turned 0.03 rad against a 0.02 rad bound. The other levels
    // unbounded.
    for (level, joint) in [(2, 6), (3, 0)] {
        let (mut s, mut krc) = running(session_with(|c| {
            c.task_error_bound = [f64::INFINITY; 7];
            c.task_error_bound[level - 1] = 0.02;
        }));
        for _ in 0..15 {
            krc.q[joint] += 0.001;
            s.on_measurement(&krc.msr(), None);
        }
        assert_eq!(s.fault(), None, "level {level}: 0.015 rad is within the bound");
        for _ in 0..15 {
            krc.q[joint] += 0.001;
            s.on_measurement(&krc.msr(), None);
        }
        let Some(Fault::TaskError { level: l, error, bound }) = s.fault() else {
            panic!("level {level}: {:?}", s.fault())
        };
        assert_eq!((l, bound), (level, 0.02));
        assert!(error > 0.02 && error < 0.022, "level {level}: the error as it crossed: {error}");
    }
}

#[test]
fn a_gap_of_max_missed_is_bridged_and_one_more_faults() {
    let (mut s, mut krc) = running(session());
    krc.seq = krc.seq.wrapping_add(3);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), None, "3 missing (max_missed 3) are bridged");
    assert_eq!((s.counters().missed, s.last_gap()), (3, 3));
    s.on_measurement(&krc.msr(), None);
    krc.seq = krc.seq.wrapping_add(4);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.fault(), Some(Fault::MissedPackets { missed: 4, allowed: 3 }));
    assert_eq!(s.state(), State::Braking);
    assert_eq!(s.counters().missed, 7);
}

#[test]
fn the_krc_leaving_cmd_while_running_or_stopping_faults_with_its_krl_code() {
    for (stopping, code) in [(false, 1), (false, 8), (true, 1), (true, 8)] {
        let (mut s, mut krc) = running(session());
        if stopping {
            s.request(Request::Stop);
            for _ in 0..100 {
                s.on_measurement(&krc.msr(), None);
            }
            assert_eq!(s.state(), State::Stopping);
        }
        // The KRL program's own check (1: quality unacceptable, 8: strategy refused) sends
        // the KRC to MON and reports its code.
        krc.state = FriState::Monitor;
        let mut msr = krc.msr();
        msr.krl.int_data[14] = code;
        let cmd = s.on_measurement(&msr, None).unwrap();
        let fault = s.fault().expect("a fault");
        assert_eq!(
            fault,
            Fault::KrcLeftCommand { state: FriState::Monitor, power: 0x7F, code },
            "stopping {stopping}"
        );
        assert!(fault.to_string().contains(&format!("KRL error code {code}")), "{fault}");
        assert_eq!(cmd.command.add_jnt_trq, [0.0; 7], "no torque outside CMD");
        assert_eq!(cmd.command.jnt_pos, msr.data.mirror_jnt_pos(), "mirrored in MON");
        s.on_measurement(&krc.msr(), None);
        assert_eq!(s.state(), State::Faulted, "nothing to brake with in MON");
    }
}

#[test]
fn a_krc_that_ignores_fri_stop_is_braked_until_it_leaves_cmd() {
    let (mut s, mut krc) = running(session());
    krc.quality = Quality::Bad;
    s.on_measurement(&krc.msr(), None);
    krc.quality = Quality::Perfect;
    assert_eq!(s.state(), State::Braking);
    let start = s.time();
    // 3 s of a KRC that stays in CMD although friStop is asked for after brake_time (0.5 s).
    for cycle in 0..3000 {
        krc.q[2] += 1e-5; // 10 mrad/s: the damping shows
        let cmd = s.on_measurement(&krc.msr(), None).unwrap();
        let elapsed = s.time() - start;
        let expected = if elapsed < 0.5 { krl::REQUEST_START } else { krl::REQUEST_STOP };
        assert_eq!(cmd.krl.int_data[15], expected, "at {elapsed} s of braking");
        assert_eq!(s.state(), State::Braking, "cycle {cycle}: braking while the KRC is in CMD");
        if cycle >= 5 {
            assert_damping_only(&s, &cmd, "a KRC ignoring friStop");
        }
    }
    krc.state = FriState::Monitor;
    let cmd = s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.state(), State::Faulted);
    assert_eq!(cmd.command.add_jnt_trq, [0.0; 7]);
}

#[test]
fn a_daemon_that_starts_while_the_krc_is_in_cmd_sends_no_torque_and_asks_for_fri_stop() {
    // A restart (Restart=on-failure) while the KRC's program is still in CMD.
    let (mut s, mut krc) = (session(), Krc::new());
    krc.state = FriState::Command;
    for _ in 0..200 {
        let msr = krc.msr();
        let cmd = s.on_measurement(&msr, None).unwrap();
        assert_eq!(s.state(), State::Monitoring);
        assert_eq!(cmd.command.add_jnt_trq, [0.0; 7], "no torque before an engage");
        assert_eq!(cmd.command.jnt_pos, msr.data.mirror_jnt_pos(), "mirrored");
        assert_eq!(cmd.krl.int_data[15], krl::REQUEST_STOP, "friStop asked for");
    }
    assert_eq!(s.fault(), None);
    // An engage then starts from the pose, blended in from zero.
    s.request(Request::Start);
    let first = s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.state(), State::Engaging);
    let sum: f32 = first.command.add_jnt_trq.iter().map(|t| t.abs()).sum();
    assert!(sum < 1.0, "blended in from zero: {:?}", first.command.add_jnt_trq);
}

#[test]
fn the_sequence_counter_wraps_while_commanding_without_a_fault() {
    // Engaged at 65 201; the counter wraps 65 535 → 0 while running.
    let mut s = session();
    let mut krc = Krc { seq: 64_500, ..Krc::new() };
    engage_with(&mut s, &mut krc);
    let before = s.counters();
    let mut wrapped = false;
    for _ in 0..1000 {
        let t = s.time();
        let msr = krc.msr();
        let cmd = s.on_measurement(&msr, None).unwrap();
        assert_eq!(cmd.header.refl_seq_count, msr.header.send_seq_count);
        assert!((s.time() - t - 1e-3).abs() < 1e-9, "one period on at seq {}", krc.seq);
        wrapped |= krc.seq == 0;
    }
    assert!(wrapped);
    let after = s.counters();
    assert_eq!(s.state(), State::Running, "{:?}", s.fault());
    assert_eq!((after.resynced, after.sessions, after.missed), (0, 1, 0));
    assert_eq!(after.cycles - before.cycles, 1000);
    // A gap across the wrap: 65 534 → 1 skips 65 535 and 0, two missed, no restart.
    let mut s = session();
    let mut krc = Krc { seq: 64_500, ..Krc::new() };
    engage_with(&mut s, &mut krc);
    while krc.seq != 65_534 {
        s.on_measurement(&krc.msr(), None).unwrap();
    }
    let t = s.time();
    krc.seq = 0;
    s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.last_gap(), 2);
    assert!((s.time() - t - 3e-3).abs() < 1e-9, "three periods on");
    for _ in 0..100 {
        s.on_measurement(&krc.msr(), None).unwrap();
    }
    assert_eq!(s.state(), State::Running, "{:?}", s.fault());
    let c = s.counters();
    assert_eq!((c.resynced, c.sessions, c.missed), (0, 1, 2));
}

#[test]
fn silence_while_commanding_faults_past_max_missed_periods_and_ends_the_session_at_its_timeout() {
    use lwrd::daemon::{Cancel, Outcome};
    // max_missed = 3 at 1 ms: the 4th measurement overdue (half a period of tolerance) is
    // a lost link; 4.4 ms of silence is 3 overdue, 4.6 ms is 4.
    let (mut s, _krc) = running(session());
    s.on_silence(0.0044);
    assert_eq!(s.fault(), None, "3 overdue are within max_missed");
    s.on_silence(0.0046);
    assert_eq!(s.fault(), Some(Fault::LinkLost { silent_ms: 4.6, allowed: 3 }));
    assert_eq!(s.state(), State::Faulted, "nothing to brake with: Faulted at once");
    assert!(s.linked(), "the FRI session goes on until silence_timeout");
    s.on_silence(1.0);
    assert!(!s.linked());
    assert_eq!(s.state(), State::Faulted, "Faulted stays");
    assert_eq!(s.fault(), Some(Fault::LinkLost { silent_ms: 4.6, allowed: 3 }), "the first kept");
    // Not commanding: silence faults nothing; at silence_timeout the session ends and
    // cancels the request it carried.
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Start);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Starting);
    s.on_silence(0.999);
    assert_eq!((s.state(), s.fault(), s.linked()), (State::Starting, None, true));
    s.on_silence(1.0);
    assert_eq!((s.state(), s.fault(), s.linked()), (State::Waiting, None, false));
    let last = s.last_request().unwrap();
    assert_eq!(last.request, Request::Start);
    assert_eq!(last.outcome, Outcome::Cancelled(Cancel::Silence { silent_ms: 1000.0 }));
    // The robot back: a new FRI session, in monitor mode.
    s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!((s.state(), s.counters().sessions), (State::Monitoring, 2));
}

#[test]
fn a_datagram_within_the_reorder_window_is_ignored_and_one_behind_it_restarts_the_session() {
    use lwrd::daemon::REORDER_WINDOW;
    for (behind, restart) in [(REORDER_WINDOW, false), (REORDER_WINDOW + 1, true)] {
        let (mut s, mut krc) = running(session());
        let newest = krc.seq;
        krc.seq = newest.wrapping_sub(behind + 1); // msr() adds one
        let answer = s.on_measurement(&krc.msr(), None);
        let c = s.counters();
        if restart {
            assert!(answer.is_some(), "a restarted counter's first datagram is answered");
            assert_eq!((c.resynced, c.sessions, c.ignored), (1, 2, 0), "behind {behind}");
            let last = newest;
            let seq = newest.wrapping_sub(behind);
            assert_eq!(s.fault(), Some(Fault::ControllerRestart { last, seq }));
        } else {
            assert!(answer.is_none(), "behind {behind}: overtaken on the way, not answered");
            assert_eq!((c.resynced, c.sessions, c.ignored), (0, 1, 1), "behind {behind}");
            assert_eq!(s.fault(), None);
        }
    }
}

#[test]
fn a_jump_ahead_past_silence_timeout_restarts_the_session_and_one_within_it_is_missed() {
    // silence_timeout 1 s at 1 ms (as f32, a hair over: 1000 periods are a hair under 1 s):
    // 999 missed are a gap, 1001 a restart.
    for (missed, restart) in [(999u16, false), (1001, true)] {
        let (mut s, mut krc) = (session(), Krc::new());
        s.on_measurement(&krc.msr(), None);
        krc.seq = krc.seq.wrapping_add(missed);
        s.on_measurement(&krc.msr(), None).unwrap();
        let c = s.counters();
        if restart {
            assert_eq!((c.resynced, c.sessions, c.missed), (1, 2, 0), "{missed}: {c:?}");
        } else {
            assert_eq!((c.resynced, c.sessions, c.missed), (0, 1, 999), "{missed}: {c:?}");
            assert!((s.time() - 1.0).abs() < 1e-6, "the gap is on the clock: {}", s.time());
        }
        assert_eq!(s.state(), State::Monitoring);
    }
}

/// A measurement reporting `period` \[s\] as both sample times (what the KRC sends).
fn at_period(krc: &mut Krc, period: f32) -> MsrDatagram {
    let mut msr = krc.msr();
    msr.interface.desired_msr_sample_time = period;
    msr.interface.desired_cmd_sample_time = period;
    msr
}

#[test]
fn the_clock_runs_at_the_period_the_krc_reports() {
    // friOpen(2), as the Stanford FRI-Library's KRL program opens it: 2 ms a measurement.
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&at_period(&mut krc, 0.002), None);
    assert!((s.period() - 0.002).abs() < 1e-6, "{}", s.period());
    for _ in 0..10 {
        s.on_measurement(&at_period(&mut krc, 0.002), None);
    }
    assert!((s.time() - 0.020).abs() < 1e-6, "10 measurements of 2 ms: {}", s.time());
    // A datagram without a period (or with one FRI cannot have) keeps the last one.
    for bad in [0.0, -0.001, 0.5, f32::INFINITY] {
        s.on_measurement(&at_period(&mut krc, bad), None);
    }
    assert!((s.period() - 0.002).abs() < 1e-6 && (s.time() - 0.028).abs() < 1e-6);
    // The command period decides where the two differ.
    let mut msr = at_period(&mut krc, 0.002);
    msr.interface.desired_cmd_sample_time = 0.003;
    s.on_measurement(&msr, None);
    assert!((s.period() - 0.003).abs() < 1e-6, "{}", s.period());
}

#[test]
fn an_engage_at_a_period_the_gains_were_not_checked_at_waits_for_their_approval() {
    // Checked at 1 ms (controller.period); the KRC opened FRI at 2 ms.
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&at_period(&mut krc, 0.002), None);
    s.request(Request::Start);
    let cmd = s.on_measurement(&at_period(&mut krc, 0.002), None).unwrap();
    assert_eq!(s.state(), State::Monitoring, "not started");
    assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_STOP);
    let last = s.last_request().unwrap();
    let lwrd::daemon::Outcome::Cancelled(why) = last.outcome else { panic!("{last:?}") };
    let message = why.to_string();
    assert!(
        message.contains("at 2.000 ms") && message.contains("checked at 1.000 ms"),
        "{message}"
    );
    // Approved (the gains passed the check at 2 ms): the engage goes through.
    s.approve_period(0.002);
    s.request(Request::Start);
    s.on_measurement(&at_period(&mut krc, 0.002), None);
    assert_eq!(s.state(), State::Starting);
    // Within a float's rounding of the checked period is the same period.
    let (mut s, mut krc) = (session(), Krc::new());
    s.approve_period(0.002);
    s.on_measurement(&at_period(&mut krc, 0.002_f32), None);
    s.request(Request::Start);
    s.on_measurement(&at_period(&mut krc, 0.002_f32), None);
    assert_eq!(s.state(), State::Starting, "0.002 as an f32 is 2 ms");
}

#[test]
fn a_stop_while_starting_withdraws_the_start() {
    use lwrd::daemon::Outcome;
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Start);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Starting);
    s.request(Request::Stop);
    let cmd = s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.state(), State::Monitoring);
    assert_eq!(s.last_request().unwrap().outcome, Outcome::Accepted);
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_STOP, "friStart withdrawn");
}

#[test]
fn a_start_the_krc_never_grants_is_given_up_after_start_timeout() {
    use lwrd::daemon::{Cancel, Outcome};
    let (mut s, mut krc) = (session_with(|c| c.start_timeout = 0.5), Krc::new());
    // A second in monitor mode first: the timeout counts from the start, not from 0.
    for _ in 0..1000 {
        s.on_measurement(&krc.msr(), None);
    }
    s.request(Request::Start);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Starting);
    // The KRL program reports code 1 meanwhile; the start is given up 500 cycles on.
    let mut waited = 0;
    let cmd = loop {
        let mut msr = krc.msr();
        msr.krl.int_data[14] = 1;
        let cmd = s.on_measurement(&msr, None).unwrap();
        waited += 1;
        if s.state() != State::Starting || waited > 2000 {
            break cmd;
        }
    };
    assert!((499..=501).contains(&waited), "given up after {waited} cycles, not 0.5 s");
    assert_eq!(s.state(), State::Monitoring);
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_STOP);
    let last = s.last_request().unwrap();
    let Outcome::Cancelled(Cancel::StartTimeout { seconds, state, power, code, .. }) = last.outcome
    else {
        panic!("{last:?}")
    };
    assert_eq!((seconds, state, power, code), (0.5, FriState::Monitor, 0x7F, 1));
    assert_eq!(s.fault(), None, "not a fault: nothing was commanded");
}

#[test]
fn a_stop_blends_out_and_waits_in_stopping_until_the_krc_is_in_mon() {
    let (mut s, mut krc) = running(session());
    s.request(Request::Stop);
    // The blend (0.5 s), then friStop asked for while the KRC is still in CMD: no torque,
    // still Stopping.
    for _ in 0..1000 {
        s.on_measurement(&krc.msr(), None);
    }
    let cmd = s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.state(), State::Stopping, "the KRC is still in CMD");
    assert_eq!(cmd.krl.int_data[15], krl::REQUEST_STOP);
    assert_eq!(cmd.command.add_jnt_trq, [0.0; 7], "blended out");
    krc.state = FriState::Monitor;
    s.on_measurement(&krc.msr(), None);
    assert_eq!((s.state(), s.fault()), (State::Monitoring, None));
}

#[test]
fn a_robot_back_in_cmd_after_a_lost_link_is_braked_then_stopped() {
    let (mut s, mut krc) = running(session());
    s.on_silence(0.010);
    assert_eq!(s.state(), State::Faulted);
    // The datagrams come again and the KRC is still in CMD: brake with damping only for
    // brake_time (friStart kept), then friStop; Faulted once it is in MON.
    let mut asked_stop_at = None;
    for cycle in 0..1000 {
        krc.q[4] += 1e-5;
        let in_cmd = krc.state == FriState::Command;
        let cmd = s.on_measurement(&krc.msr(), None).unwrap();
        if in_cmd {
            assert_eq!(s.state(), State::Braking, "cycle {cycle}");
            if cycle >= 5 {
                assert_damping_only(&s, &cmd, "braking after the link came back");
            }
        }
        if cmd.krl.int_data[15] == krl::REQUEST_STOP && asked_stop_at.is_none() {
            asked_stop_at = Some(cycle);
            krc.state = FriState::Monitor;
        }
    }
    let at = asked_stop_at.expect("friStop asked for");
    assert!((495..=505).contains(&at), "friStop after brake_time: cycle {at}");
    assert_eq!(s.state(), State::Faulted);
    assert!(matches!(s.fault(), Some(Fault::LinkLost { .. })), "{:?}", s.fault());
}

#[test]
fn taught_the_desired_pose_follows_the_hand_and_leaving_holds_where_it_was_left() {
    let (mut s, mut krc) = running(session());
    let error = |s: &Session| s.controller().output.error.norm();
    // Ramping out over 1 s: at 10–20 % the stiffness still pulls towards the held pose, so
    // a displacement reads as an error.
    s.teach(true, 1.0);
    for _ in 0..100 {
        s.on_measurement(&krc.msr(), None);
    }
    for _ in 0..100 {
        krc.q[0] += 1e-4; // 0.1 rad/s, 10 mrad in all
        s.on_measurement(&krc.msr(), None);
    }
    assert!(s.controller().stiffness_scale() > 0.75, "{}", s.controller().stiffness_scale());
    assert!(error(&s) > 0.005, "during the ramp the held pose stays: {}", error(&s));
    // Once the stiffness is 0, the desired pose follows the hand: no error.
    for _ in 0..1000 {
        s.on_measurement(&krc.msr(), None);
    }
    assert_eq!(s.controller().stiffness_scale(), 0.0);
    for _ in 0..50 {
        krc.q[0] += 0.0002;
        krc.q[3] -= 0.0002;
        s.on_measurement(&krc.msr(), None);
    }
    assert!(error(&s) < 1e-9, "taught: the desired pose is the measured one: {}", error(&s));
    // Leaving: the pose the hand left is held, nothing pulls the arm back.
    s.teach(false, 0.2);
    s.on_measurement(&krc.msr(), None);
    assert!(!s.teaching());
    for _ in 0..300 {
        s.on_measurement(&krc.msr(), None);
    }
    assert_eq!(s.controller().stiffness_scale(), 1.0);
    assert!(error(&s) < 1e-9, "held where the hand left it: {}", error(&s));
}

#[test]
fn the_torque_is_blended_in_and_out_linearly_over_blend_time() {
    // Standing still, the law's torque is constant: the sent torque is it times the blend.
    // A second in monitor mode first: the blend counts from the engage, not from 0.
    let (mut s, mut krc) = (session(), Krc::new());
    for _ in 0..1000 {
        s.on_measurement(&krc.msr(), None);
    }
    s.request(Request::Start);
    krc.state = FriState::Command;
    let sent = |s: &mut Session, krc: &mut Krc| {
        let tau = s.on_measurement(&krc.msr(), None).unwrap().command.add_jnt_trq;
        tau.iter().map(|t| f64::from(*t).abs()).sum::<f64>()
    };
    let engaging: Vec<f64> = (0..700).map(|_| sent(&mut s, &mut krc)).collect();
    let full = engaging[650];
    assert!(full > 0.01, "{full}");
    for (k, tau) in engaging.iter().enumerate().take(500).skip(1) {
        // Cycle k of engaging is k ms after its first (blend_time 0.5 s).
        let expected = full * (k as f64 / 500.0);
        assert!((tau - expected).abs() < 1e-3 * full + 1e-4, "cycle {k}: {tau} vs {expected}");
    }
    s.request(Request::Stop);
    let stopping: Vec<f64> = (0..500).map(|_| sent(&mut s, &mut krc)).collect();
    for (k, tau) in stopping.iter().enumerate().skip(1) {
        let expected = full * (1.0 - (k as f64 - 1.0) / 500.0);
        assert!((tau - expected).abs() < 1e-3 * full + 1e-4, "stopping {k}: {tau} vs {expected}");
    }
}

#[test]
fn a_singular_pose_brakes_at_once_unless_the_damped_fallback_is_configured() {
    // q4 = 0: the arm stretched, a level singular.
    for damped in [false, true] {
        let singularity = Singularity { damped, ..Singularity::default() };
        let mut s = session_of(|_| {}, singularity);
        let mut krc = Krc::new();
        krc.q[3] = 0.0;
        s.on_measurement(&krc.msr(), None);
        s.request(Request::Start);
        s.on_measurement(&krc.msr(), None);
        krc.state = FriState::Command;
        for cycle in 0..50 {
            krc.q[0] += 1e-5; // 10 mrad/s
            let cmd = s.on_measurement(&krc.msr(), None).unwrap();
            if damped {
                assert_eq!(s.fault(), None, "damped: no fault");
            } else {
                let Some(Fault::Singular { level, pivot, min_pivot }) = s.fault() else {
                    panic!("cycle {cycle}: {:?}", s.fault())
                };
                assert!(level >= 1 && pivot < min_pivot, "{:?}", s.fault());
                assert_eq!(s.state(), State::Braking);
                // From the first singular cycle on: damping only, no torque of the law.
                assert_damping_only(&s, &cmd, "braking at a singularity");
            }
        }
        if damped {
            assert_eq!(s.state(), State::Engaging, "the damped fallback holds and blends in");
        }
    }
}

/// A KRC whose period is 2⁻¹⁰ s: every time on the session's clock is an exact binary
/// fraction, so a limit can be met to the bit.
const EXACT_PERIOD: f32 = 0.000_976_562_5;

/// Engages `s` against a KRC reporting [`EXACT_PERIOD`], until Running; the KRC.
fn running_exact(s: &mut Session) -> Krc {
    let mut krc = Krc::new();
    s.approve_period(f64::from(EXACT_PERIOD));
    step_exact(s, &mut krc);
    s.request(Request::Start);
    krc.state = FriState::Command;
    for _ in 0..700 {
        step_exact(s, &mut krc);
    }
    assert_eq!(s.state(), State::Running, "{:?}", s.fault());
    krc
}

/// One measurement of a KRC reporting [`EXACT_PERIOD`]; its answer.
fn step_exact(s: &mut Session, krc: &mut Krc) -> fri_protocol::CmdDatagram {
    s.on_measurement(&at_period(krc, EXACT_PERIOD), None).unwrap()
}

#[test]
fn a_state_exactly_at_a_limit_is_within_it() {
    let free = |c: &mut SessionConfig| c.velocity_limit = nalgebra::SVector::from_element(1e6);
    let model_limits = session().controller().model().joints()[3].limits;
    // Joint 4 exactly at lower + margin, and exactly at upper − margin (the margins chosen
    // so that the sums are exact: Sterbenz).
    for (at, lower) in [(-2.04f32, true), (2.04f32, false)] {
        let q = f64::from(at);
        let margin = if lower { q - model_limits.lower } else { model_limits.upper - q };
        let edge = if lower { model_limits.lower + margin } else { model_limits.upper - margin };
        assert_eq!(edge, q, "the edge is met to the bit");
        let mut s = session_with(|c| {
            free(c);
            c.position_margin = margin;
        });
        let mut krc = running_exact(&mut s);
        krc.q[3] = at;
        step_exact(&mut s, &mut krc);
        assert_eq!(s.fault(), None, "q4 = {q} exactly at the margin's edge: within it");
    }
    // A velocity exactly at its limit: 2⁻¹⁰ rad in 2⁻¹⁰ s is 1 rad/s.
    let mut s = session_with(|c| c.velocity_limit = nalgebra::SVector::from_element(1.0));
    let mut krc = running_exact(&mut s);
    krc.q[2] += 0.000_976_562_5;
    step_exact(&mut s, &mut krc);
    assert_eq!(s.dq()[2], 1.0, "exactly 1 rad/s");
    assert_eq!(s.fault(), None, "at the velocity limit: within it");
    // A task error exactly at its bound: the bound read off a twin session without one.
    let mut twin = session_with(|c| c.task_error_bound = [f64::INFINITY; 7]);
    let mut krc = running_exact(&mut twin);
    for _ in 0..20 {
        krc.q[0] += 1e-4;
        step_exact(&mut twin, &mut krc);
    }
    let e = twin.controller().output.error.rows(0, 3).norm();
    assert!(e > 1e-4, "{e}");
    let mut s = session_with(|c| {
        c.task_error_bound = [f64::INFINITY; 7];
        c.task_error_bound[0] = e;
    });
    let mut krc = running_exact(&mut s);
    for _ in 0..20 {
        krc.q[0] += 1e-4;
        step_exact(&mut s, &mut krc);
    }
    assert_eq!(s.controller().output.error.rows(0, 3).norm(), e, "the twin's error");
    assert_eq!(s.fault(), None, "at the bound: within it");
}

#[test]
fn braking_asks_for_fri_stop_exactly_at_brake_time() {
    // brake_time 0.5 s = 512 periods of 2⁻¹⁰ s.
    let mut s = session();
    let mut krc = running_exact(&mut s);
    krc.quality = Quality::Bad;
    let cmd = step_exact(&mut s, &mut krc);
    krc.quality = Quality::Perfect;
    assert_eq!((s.state(), cmd.krl.int_data[15]), (State::Braking, krl::REQUEST_START));
    let start = s.time();
    for k in 1..=512 {
        let cmd = step_exact(&mut s, &mut krc);
        let expected = if k < 512 { krl::REQUEST_START } else { krl::REQUEST_STOP };
        assert_eq!(cmd.krl.int_data[15], expected, "{k} periods ({} s) braking", s.time() - start);
    }
    assert_eq!(s.time() - start, 0.5);
}

#[test]
fn stopping_asks_for_fri_stop_exactly_at_blend_time() {
    // blend_time 0.5 s = 512 periods of 2⁻¹⁰ s: friStart before, friStop from then on.
    let mut s = session();
    let mut krc = running_exact(&mut s);
    s.request(Request::Stop);
    step_exact(&mut s, &mut krc);
    assert_eq!(s.state(), State::Stopping);
    for k in 1..=512 {
        let cmd = step_exact(&mut s, &mut krc);
        let expected = if k < 512 { krl::REQUEST_START } else { krl::REQUEST_STOP };
        assert_eq!(cmd.krl.int_data[15], expected, "{k} periods stopping");
    }
    // A KRC in MON exactly at blend_time has done the friStop: Monitoring, no fault.
    let mut s = session();
    let mut krc = running_exact(&mut s);
    s.request(Request::Stop);
    step_exact(&mut s, &mut krc);
    for _ in 1..512 {
        step_exact(&mut s, &mut krc);
    }
    krc.state = FriState::Monitor;
    step_exact(&mut s, &mut krc);
    assert_eq!((s.state(), s.fault()), (State::Monitoring, None), "friStop done at 0.5 s");
}

#[test]
fn a_jump_of_exactly_silence_timeout_is_a_gap() {
    // silence_timeout 1 s = 1024 periods of 2⁻¹⁰ s, to the bit: 1024 missed are a gap,
    // 1025 a restart.
    for (missed, restart) in [(1024u16, false), (1025, true)] {
        let (mut s, mut krc) = (session(), Krc::new());
        step_exact(&mut s, &mut krc);
        krc.seq = krc.seq.wrapping_add(missed);
        step_exact(&mut s, &mut krc);
        let c = s.counters();
        let expected = if restart { (1, 2, 0) } else { (0, 1, u64::from(missed)) };
        assert_eq!((c.resynced, c.sessions, c.missed), expected, "{missed}: {c:?}");
    }
}

/// A scripted KRC running the Stanford program: its status in `msr.krl.intData[15]` and its
/// close token in `[14]`.
fn stanford_msr(krc: &mut Krc, status: i32, token: i32) -> MsrDatagram {
    let mut m = krc.msr();
    m.krl.int_data[krl::STATUS_INDEX] = status;
    m.krl.int_data[krl::INFO_INDEX] = token;
    m
}

#[test]
fn a_stanford_program_still_at_20_after_a_fall_back_is_asked_for_fri_stop_before_fri_start() {
    let mut s = session_with(|c| c.program = fri_protocol::KrlProgram::Stanford);
    let mut krc = Krc::new();
    // Engaged, then the KRC falls back: Stanford's status stays 20 (friStart was called).
    s.on_measurement(&stanford_msr(&mut krc, 10, 30), None);
    s.request(Request::Start);
    s.on_measurement(&stanford_msr(&mut krc, 10, 30), None);
    krc.state = FriState::Command;
    for _ in 0..600 {
        s.on_measurement(&stanford_msr(&mut krc, 20, 30), None);
    }
    assert_eq!(s.state(), State::Running);
    krc.state = FriState::Monitor;
    s.on_measurement(&stanford_msr(&mut krc, 20, 30), None);
    // The Stanford program reports no error code: its slot is the close token.
    assert!(matches!(s.fault(), Some(Fault::KrcLeftCommand { code: 0, .. })), "{:?}", s.fault());
    let cmd = s.on_measurement(&stanford_msr(&mut krc, 20, 30), None).unwrap();
    assert_eq!(s.state(), State::Faulted);
    assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_STOP);
    s.request(Request::Recover);
    s.on_measurement(&stanford_msr(&mut krc, 20, 30), None);
    assert_eq!(s.state(), State::Monitoring);
    // An engage while the program still says 20: friStop asked for until it says 10 ...
    s.request(Request::Start);
    for k in 0..20 {
        let cmd = s.on_measurement(&stanford_msr(&mut krc, 20, 30), None).unwrap();
        assert_eq!(s.state(), State::Starting);
        assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_STOP, "cycle {k}");
    }
    // ... then friStart, kept while the program reports the start it called (20 again).
    let cmd = s.on_measurement(&stanford_msr(&mut krc, 10, 30), None).unwrap();
    assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_START);
    for _ in 0..20 {
        let cmd = s.on_measurement(&stanford_msr(&mut krc, 20, 30), None).unwrap();
        assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_START, "ours now");
    }
    krc.state = FriState::Command;
    s.on_measurement(&stanford_msr(&mut krc, 20, 30), None);
    assert_eq!(s.state(), State::Engaging, "engaged again");
}

#[test]
fn lwrds_program_is_asked_for_fri_start_at_once_whatever_its_status() {
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&stanford_msr(&mut krc, 20, 3), None);
    s.request(Request::Start);
    let cmd = s.on_measurement(&stanford_msr(&mut krc, 20, 3), None).unwrap();
    assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_START);
}

#[test]
fn fri_close_sends_each_programs_close_request_and_ends_the_session_at_off() {
    for (program, token, expected) in [
        (fri_protocol::KrlProgram::Lwrd, 7, krl::REQUEST_CLOSE),
        (fri_protocol::KrlProgram::Stanford, 30, 30),
        (fri_protocol::KrlProgram::Stanford, 40, 40),
    ] {
        let mut s = session_with(|c| c.program = program);
        let mut krc = Krc::new();
        s.on_measurement(&stanford_msr(&mut krc, 10, token), None);
        s.request(Request::Close);
        for _ in 0..10 {
            let cmd = s.on_measurement(&stanford_msr(&mut krc, 10, token), None).unwrap();
            assert_eq!(s.state(), State::Closing);
            assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], expected, "{program}");
            assert_eq!(cmd.command.add_jnt_trq, [0.0; 7]);
        }
        // A start is ignored while closing.
        s.request(Request::Start);
        s.on_measurement(&stanford_msr(&mut krc, 10, token), None);
        assert_eq!(s.state(), State::Closing);
        // friClose: one datagram with state OFF ends the FRI session.
        krc.state = FriState::Off;
        s.on_measurement(&stanford_msr(&mut krc, 10, token), None);
        assert_eq!(s.state(), State::Waiting, "{program}");
        assert!(!s.linked());
    }
    // A stop withdraws a close the program has not carried out yet.
    let (mut s, mut krc) = (session(), Krc::new());
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Close);
    s.on_measurement(&krc.msr(), None);
    s.request(Request::Stop);
    let cmd = s.on_measurement(&krc.msr(), None).unwrap();
    assert_eq!(s.state(), State::Monitoring);
    assert_eq!(cmd.krl.int_data[krl::REQUEST_INDEX], krl::REQUEST_STOP);
    // Closing from Faulted keeps the fault once the session is over.
    let (mut s, mut krc) = running(session());
    krc.state = FriState::Monitor;
    s.on_measurement(&krc.msr(), None);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Faulted);
    s.request(Request::Close);
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Closing);
    krc.state = FriState::Off;
    s.on_measurement(&krc.msr(), None);
    assert_eq!(s.state(), State::Faulted, "the fault outlives the FRI session");
    assert!(s.fault().is_some());
}

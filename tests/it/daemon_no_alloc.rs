//! 10 000 steady cycles of the FRI session allocate nothing: engaged, tracking experiment
//! #1's motion (its preallocated plan), answering a scripted KRC, with the encode of every
//! answer and the law rehearsed before each measurement (the busy-poll window's warm-up,
//! `Session::rehearse`). (The loop around
//! it adds only the socket calls and wait-free rings, whose RT side `tests/it/rt_no_alloc.rs`
//! checks.)

use crate::common::repo_path;
use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};
use fri_protocol::{CMD_SIZE, FriState, MsrDatagram};
use lwrd::daemon::{Request, State};
use lwrd::trajectory::{Plan, Upload};
use std::hint::black_box;

#[test]
fn steady_cycles_do_not_allocate() {
    let mut config = crate::common::shipped().daemon;
    // The scripted KRC does not follow the motion: no task-error bounds here.
    config.safety.task_error_bound.clear();
    let (model, mut session) = config.build().unwrap();
    let text = std::fs::read_to_string(repo_path("config/trajectory-exp1.json")).unwrap();
    let upload = Upload::from_json(&text, &config.trajectory).unwrap();
    let hierarchy = session.controller().hierarchy().clone();
    let (plan, _) = Plan::build(&upload, &hierarchy, &model, &config.trajectory).unwrap();
    let q0: [f32; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];
    let mut msr = MsrDatagram::standing(q0, 0);
    let mut seq = 0u16;
    let mut next = |msr: &mut MsrDatagram, k: usize| {
        seq = seq.wrapping_add(1);
        msr.header.send_seq_count = seq;
        // A slow sway so that the controller has something to do.
        for j in 0..7 {
            msr.data.msr_jnt_pos[j] = q0[j] + 0.01 * ((k as f32) * 1e-3 * (1.0 + j as f32)).sin();
        }
    };
    // Warm-up, which may allocate: engage and start the motion.
    for k in 0..10 {
        next(&mut msr, k);
        session.on_measurement(&msr, None);
    }
    session.request(Request::Start);
    msr.interface.state = FriState::Command;
    for k in 10..800 {
        next(&mut msr, k);
        session.on_measurement(&msr, None);
    }
    assert_eq!(session.state(), State::Running);
    let plan = plan.begin(session.desired()).unwrap();
    session.start_trajectory();
    let mut out = [0u8; CMD_SIZE];
    reset_violation_count();
    assert_no_alloc(|| {
        for k in 800..10_800 {
            next(&mut msr, k);
            // The busy-poll window's warm-up of the law, as the loop does it.
            session.rehearse();
            let cmd = session.on_measurement(black_box(&msr), Some(&plan)).expect("answered");
            cmd.encode(&mut out);
            black_box(&out);
        }
    });
    assert_eq!(violation_count(), 0, "the session allocated");
    assert_eq!(session.state(), State::Running, "{:?}", session.fault());
    assert_eq!(session.counters().cycles, 10_800);
}

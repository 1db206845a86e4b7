//! A hostile measurement stream over loopback UDP. The test plays the KRC itself (the
//! emulator of `lwrd::sim::krc` without its network side, in lockstep) and slips hostile
//! datagrams in between the real measurements while the daemon is engaged: random bytes,
//! wrong sizes, wrong ids, a datagram from another address, duplicates, old datagrams,
//! small sequence jumps. The daemon keeps running, rejects and counts each kind exactly,
//! and every answer it sends is finite. Then the faults only a hand-driven KRC can produce:
//! a NaN in the measurement, a silent link, and answers lost until the quality drops —
//! each faults, the answers stay finite, and `recover` engages again.

use crate::common::hand::{HandKrc, engage, seq_of, settled};
use crate::common::udp::{LONG, daemon};
use lwrd::daemon::{Daemon, Fault, Request, State};
use lwrd::fri_protocol::{FriState, MSR_SIZE, MsrDatagram, Quality};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use std::net::UdpSocket;

fn setup() -> (Daemon, HandKrc) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let from = socket.local_addr().unwrap();
    let d = daemon(|c| {
        c.fri.robot = Some(from.to_string().parse().unwrap());
    });
    let krc = HandKrc::new(d.local_addr(), socket);
    (d, krc)
}

#[test]
fn hostile_datagrams_are_rejected_counted_and_never_answered_non_finite() {
    let (mut d, mut k) = setup();
    engage(&mut d, &mut k);
    let before = settled(&mut d, &k);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut garbage, mut stranger, mut ignored, mut skipped) = (0u64, 0u64, 0u64, 0u64);
    for i in 0..1200 {
        let last = k.last.unwrap();
        let hostile: Vec<Vec<u8>> = match i % 8 {
            // Random bytes of a random length.
            0 => vec![(0..rng.random_range(1..1400)).map(|_| rng.random::<u8>()).collect()],
            // Random bytes of the right length.
            1 => vec![(0..MSR_SIZE).map(|_| rng.random::<u8>()).collect()],
            // A measurement one byte short, one byte long, and with a command's id.
            2 => {
                let mut long = last.to_vec();
                long.push(0);
                let mut wrong_id = last;
                wrong_id[6..8].copy_from_slice(&0x1005u16.to_le_bytes());
                vec![last[..MSR_SIZE - 1].to_vec(), long, wrong_id.to_vec()]
            }
            // The last measurement again, and one from 5 cycles ago.
            3 => {
                ignored += 2;
                let old = k.history[k.history.len() - 6];
                vec![last.to_vec(), old.to_vec()]
            }
            // A valid measurement from another address.
            4 => {
                let mut next = last;
                next[0..2].copy_from_slice(&(seq_of(&last).wrapping_add(1)).to_le_bytes());
                k.stranger.send_to(&next, k.daemon).unwrap();
                stranger += 1;
                vec![]
            }
            // Two measurements lost (a sequence jump of 3, within max_missed).
            5 if i % 200 == 5 => {
                for _ in 0..2 {
                    let _ = k.krc.measurement();
                    k.krc.finish_cycle().unwrap();
                }
                skipped += 2;
                vec![]
            }
            _ => vec![],
        };
        garbage += match i % 8 {
            0 | 1 => 1,
            2 => 3,
            _ => 0,
        };
        k.cycle(&hostile, 0);
    }
    let after = settled(&mut d, &k);
    assert_eq!(after.state, State::Running, "{:?}", after.fault);
    assert!(after.fault.is_none());
    assert_eq!(after.decode_errors - before.decode_errors, garbage, "decode errors");
    assert_eq!(after.foreign - before.foreign, stranger, "foreign datagrams");
    assert_eq!(after.receive_errors, before.receive_errors, "no receive error");
    assert_eq!(after.counters.ignored - before.counters.ignored, ignored, "duplicates and old");
    assert_eq!(after.counters.missed - before.counters.missed, skipped, "sequence gaps");
    assert_eq!(after.counters.rejected, 0);
    // The emulated KRC saw nothing wrong with the answers: no check fired.
    assert_eq!(k.krc.counters().checks, [0; 10], "{:?}", k.krc.counters());
    assert_eq!(k.krc.state(), FriState::Command);
}

#[test]
fn nan_input_silence_and_lost_answers_fault_and_recover_engages_again() {
    let (mut d, mut k) = setup();
    // 1. A NaN joint position: rejected, fault, answered with finite values only.
    engage(&mut d, &mut k);
    let msr = k.krc.measurement().unwrap();
    let mut bad: MsrDatagram = msr;
    bad.data.msr_jnt_pos[2] = f32::NAN;
    bad.data.gravity[4] = f32::INFINITY;
    k.socket.send_to(&bad.to_bytes(), k.daemon).unwrap();
    k.last = Some(bad.to_bytes());
    let answer = k.answer().expect("answered");
    assert_eq!(answer.header.refl_seq_count, msr.header.send_seq_count);
    k.krc.receive(&answer.to_bytes(), 0.0);
    k.krc.finish_cycle().unwrap();
    let s = settled(&mut d, &k);
    assert_eq!(s.counters.rejected, 1);
    assert!(
        matches!(s.fault, Some(Fault::NonFiniteInput { field: "data.msr_jnt_pos", index: 2 })),
        "{:?}",
        s.fault
    );
    k.until(&mut d, "faulted", |s| s.state == State::Faulted);
    assert_eq!(k.krc.state(), FriState::Monitor);
    let report = d.fault_report().expect("the evidence");
    assert!(report.records.len() > 100, "{} records", report.records.len());

    // 2. recover, engage; then a silent link: the daemon's receive times out (after the
    //    lockstep tests' 1 s): the link is lost, Faulted at once (nothing to brake with);
    //    when the robot comes back still in CMD, the daemon brakes and asks for friStop.
    d.request(Request::Recover).unwrap();
    k.until(&mut d, "recovered", |s| s.state == State::Monitoring && s.fault.is_none());
    engage(&mut d, &mut k);
    let s = d.wait_for("the silence noticed", LONG, |_| {}, |s| s.fault.is_some()).unwrap();
    assert!(
        matches!(s.fault, Some(Fault::LinkLost { allowed: 3, silent_ms }) if silent_ms >= 1000.0),
        "{:?}",
        s.fault
    );
    assert_eq!(s.state, State::Faulted, "no robot: nothing to brake");
    k.until(&mut d, "braking again in CMD", |s| s.state == State::Braking);
    k.until(&mut d, "faulted", |s| s.state == State::Faulted);
    assert_eq!(k.krc.state(), FriState::Monitor);
    assert_eq!(k.krc.counters().checks, [0; 10], "{:?}", k.krc.counters());

    // 3. recover, engage; then the answers are lost on their way: the KRC's quality falls
    //    and the daemon stops commanding.
    d.request(Request::Recover).unwrap();
    k.until(&mut d, "recovered", |s| s.state == State::Monitoring);
    engage(&mut d, &mut k);
    k.lose_every = Some(3);
    k.until(&mut d, "a fault", |s| s.fault.is_some());
    let s = settled(&mut d, &k);
    assert!(
        matches!(
            s.fault,
            Some(Fault::Quality { minimum: Quality::Ok, quality }) if quality < Quality::Ok
        ),
        "{:?}",
        s.fault
    );
    k.lose_every = None;
    k.until(&mut d, "faulted", |s| s.state == State::Faulted);
    d.request(Request::Recover).unwrap();
    k.until(&mut d, "recovered", |s| s.state == State::Monitoring);
    engage(&mut d, &mut k);
}

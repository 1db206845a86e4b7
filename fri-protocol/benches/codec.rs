//! Decode and encode of both datagrams, as the daemon (measurement in, command out) and the
//! simulated controller (command in, measurement out) do them every cycle.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fri_protocol::{
    CMD_SIZE, CmdDatagram, CommandFlags, ControlStrategy, FriState, MSR_SIZE, MsrDatagram, Quality,
};

fn sample_msr() -> MsrDatagram {
    let mut m = MsrDatagram::default();
    m.interface.state = FriState::Command;
    m.interface.quality = Quality::Perfect;
    m.robot.power = 0x7F;
    m.robot.control = ControlStrategy::JointImpedance;
    m.data.msr_jnt_pos = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7];
    m.data.jacobian.0 = core::array::from_fn(|k| k as f32 * 0.01);
    m.data.mass_matrix.0 = core::array::from_fn(|k| k as f32 * 0.02);
    m
}

fn sample_cmd() -> CmdDatagram {
    let mut c = CmdDatagram::default();
    c.command.flags = CommandFlags::JOINT_IMPEDANCE;
    c.command.jnt_pos = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7];
    c.command.add_jnt_trq = [1.0, -2.0, 3.0, -4.0, 5.0, -6.0, 7.0];
    c
}

fn bench_msr(c: &mut Criterion) {
    let msr = sample_msr();
    let bytes = msr.to_bytes();
    let mut buf = [0u8; MSR_SIZE];
    let mut group = c.benchmark_group("msr");
    group.bench_function("decode", |b| b.iter(|| MsrDatagram::decode(black_box(&bytes)).unwrap()));
    group.bench_function("encode", |b| b.iter(|| black_box(&msr).encode(black_box(&mut buf))));
    group.bench_function("decode+check_finite+encode", |b| {
        b.iter(|| {
            let m = MsrDatagram::decode(black_box(&bytes)).unwrap();
            m.check_finite().unwrap();
            m.encode(black_box(&mut buf));
        })
    });
    group.finish();
}

fn bench_cmd(c: &mut Criterion) {
    let cmd = sample_cmd();
    let bytes = cmd.to_bytes();
    let mut buf = [0u8; CMD_SIZE];
    let mut group = c.benchmark_group("cmd");
    group.bench_function("decode", |b| b.iter(|| CmdDatagram::decode(black_box(&bytes)).unwrap()));
    group.bench_function("encode", |b| b.iter(|| black_box(&cmd).encode(black_box(&mut buf))));
    group.bench_function("decode+check_finite+encode", |b| {
        b.iter(|| {
            let c = CmdDatagram::decode(black_box(&bytes)).unwrap();
            c.check_finite().unwrap();
            c.encode(black_box(&mut buf));
        })
    });
    group.finish();
}

criterion_group!(benches, bench_msr, bench_cmd);
criterion_main!(benches);

//! The in-process closed loop: one second of simulated time (1000 control periods) of the
//! LWR with the Table III hierarchy tracking experiment #1's reference — plant (RK4, one
//! sub-step per period), robot-like measurement (f32 positions, velocity by differences),
//! trajectory, controller — and the same for the planar robot at its 0.5 ms period. The
//! real-time factor is 1 s divided by the median.
//!
//! `cargo bench --bench sim -- --warm-up-time 1 --measurement-time 5`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lwrd::paper::{self, Setup};

fn setup() -> Setup {
    Setup::new(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config"))
        .expect("the shipped configuration loads")
}

fn bench_closed_loop(c: &mut Criterion) {
    let setup = setup();
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(20);
    let mut lwr = paper::lwr_exp1(&setup, false, 1.0).unwrap().remove(0);
    lwr.record = false;
    group.bench_function("lwr_1s_at_1kHz", |b| {
        b.iter(|| black_box(lwr.clone().simulate().unwrap().summary))
    });
    let mut planar = paper::sim2(&setup, 1.0).unwrap().remove(0);
    planar.record = false;
    group.bench_function("planar6_1s_at_2kHz", |b| {
        b.iter(|| black_box(planar.clone().simulate().unwrap().summary))
    });
    group.finish();
}

criterion_group!(benches, bench_closed_loop);
criterion_main!(benches);

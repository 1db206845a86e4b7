//! The per-cycle model algorithms on the LWR (armature 0.01 kg·m²) at the Dietrich & Ott start
//! pose with a non-zero joint velocity: the fused sweep the controller runs every cycle, each
//! algorithm alone, the sweep of the planar robot, and the sweep on dual numbers (what exact
//! time derivatives cost).
//!
//! `cargo bench --bench model -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lwrd::model::{Kinematics, Model, Workspace};
use nalgebra::{SVector, Vector3};
use num_dual::Dual64;

/// The Dietrich & Ott start pose [rad].
const Q0: [f64; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];
/// A joint velocity [rad/s] with every joint moving.
const DQ: [f64; 7] = [0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2];
/// A joint acceleration [rad/s²] for RNEA.
const DDQ: [f64; 7] = [1.0, -2.0, 0.5, 0.7, -1.5, 2.0, -0.3];
/// A joint torque [N·m] for forward dynamics.
const TAU: [f64; 7] = [2.0, 25.0, 1.5, -10.0, 0.5, 0.2, 0.05];

fn load<const N: usize>(file: &str) -> Model<N> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models").join(file);
    Model::from_urdf_file(&path).expect("the shipped URDF loads")
}

fn lwr() -> Model<7> {
    let mut model = load("kuka_lwr4plus.urdf");
    model.set_armature([0.01; 7]).unwrap();
    model
}

fn bench_lwr(c: &mut Criterion) {
    let model = lwr();
    let tcp = model.frame_id("tcp").unwrap();
    let (q, dq) = (SVector::from(Q0), SVector::from(DQ));
    let (ddq, tau) = (SVector::from(DDQ), SVector::from(TAU));
    let mut ws = Workspace::<f64, 7, 1>::new([tcp]);
    let mut kin = Kinematics::<f64, 7>::default();

    let mut group = c.benchmark_group("lwr");
    group.bench_function("sweep", |b| {
        b.iter(|| {
            model.sweep(black_box(&q), black_box(&dq), &mut ws);
            black_box(&ws);
        })
    });
    group.bench_function("forward_pass", |b| {
        b.iter(|| {
            model.forward_pass(black_box(&q), black_box(&dq), &mut kin);
            black_box(&kin);
        })
    });
    group.bench_function("mass_matrix", |b| b.iter(|| model.mass_matrix(black_box(&q))));
    group.bench_function("coriolis_matrix", |b| {
        b.iter(|| model.coriolis_matrix(black_box(&q), black_box(&dq)))
    });
    group.bench_function("gravity_torque", |b| b.iter(|| model.gravity_torque(black_box(&q))));
    group.bench_function("rnea", |b| {
        b.iter(|| model.rnea(black_box(&q), black_box(&dq), black_box(&ddq)))
    });
    group.bench_function("frame_jacobian_and_derivative", |b| {
        b.iter(|| model.frame_jacobian_and_derivative(black_box(&q), black_box(&dq), tcp))
    });
    group.bench_function("forward_dynamics", |b| {
        b.iter(|| model.forward_dynamics(black_box(&q), black_box(&dq), black_box(&tau)))
    });
    group.finish();
}

fn bench_planar6(c: &mut Criterion) {
    let mut model: Model<6> = load("planar6.urdf");
    model.set_gravity(Vector3::new(0.0, -9.81, 0.0));
    let tcp = model.frame_id("tcp").unwrap();
    let q = SVector::from([0.3, -0.4, 0.5, -0.2, 0.6, -0.3]);
    let dq = SVector::from([0.2, -0.5, 0.4, 0.1, -0.3, 0.6]);
    let mut ws = Workspace::<f64, 6, 1>::new([tcp]);
    c.bench_function("planar6/sweep", |b| {
        b.iter(|| {
            model.sweep(black_box(&q), black_box(&dq), &mut ws);
            black_box(&ws);
        })
    });
    let tau = SVector::from([5.0, -20.0, 10.0, 3.0, -2.0, 1.0]);
    c.bench_function("planar6/forward_dynamics", |b| {
        b.iter(|| model.forward_dynamics(black_box(&q), black_box(&dq), black_box(&tau)))
    });
}

fn bench_dual(c: &mut Criterion) {
    let model = lwr();
    let tcp = model.frame_id("tcp").unwrap();
    // q + ε q̇ and q̇ + ε q̈: every output's ε part is its exact time derivative (Ṁ, Ċ, ġ, J̇, J̈).
    let q = SVector::<Dual64, 7>::from_fn(|k, _| Dual64::new(Q0[k], DQ[k]));
    let dq = SVector::<Dual64, 7>::from_fn(|k, _| Dual64::new(DQ[k], DDQ[k]));
    let mut ws = Workspace::<Dual64, 7, 1>::new([tcp]);
    c.bench_function("lwr_dual64/sweep", |b| {
        b.iter(|| {
            model.sweep(black_box(&q), black_box(&dq), &mut ws);
            black_box(&ws);
        })
    });
}

criterion_group!(benches, bench_lwr, bench_planar6, bench_dual);
criterion_main!(benches);

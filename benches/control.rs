//! The full control step of the LWR's three-level hierarchy (Table III) at the Dietrich &
//! Ott start pose with a non-zero joint velocity and a moving target, and its stages: the
//! fused model sweep, the decoupling (`G` factorisation, `B`, `Ḃ`, `J̄`, `J̄̇`, `μ`), and the
//! whole step (sweep + task rows + decoupling + damping design + law). Also the baseline and
//! the planar robot's five levels. And the gain checks of the shipped `config/lwrd.toml`
//! (what `set_gains` runs on the planner thread): the rigid sampled-data check, the
//! flexible check with the default `[robot.elastic]`, and the flexible check over the
//! documented ranges of `docs/flexible-joints.md` (65 corners).
//!
//! `cargo bench --bench control -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lwrd::control::{Controller, Hierarchy, HierarchyConfig, Law, Singularity};
use lwrd::model::{Model, ModelConfig};
use nalgebra::SVector;

const Q0: [f64; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];
const DQ: [f64; 7] = [0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2];

fn controller<const N: usize>(file: &str, law: Law) -> Controller<N> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config").join(file);
    let config = HierarchyConfig::load(&path).expect("the shipped hierarchy loads");
    let model: Model<N> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    Controller::new(model, hierarchy, law)
}

fn bench_lwr(c: &mut Criterion) {
    let (q, dq) = (SVector::from(Q0), SVector::from(DQ));
    let mut group = c.benchmark_group("control_lwr");
    for (name, law) in [
        ("step", Law::default()),
        ("step_case2", Law::Hierarchical { gamma: true, compensate_external: true }),
        ("step_feedback_linearisation", Law::FeedbackLinearisation { external_feedback: 1.0 }),
    ] {
        let mut ctrl = controller::<7>("hierarchy-lwr.toml", law);
        let mut desired = ctrl.hold(&q);
        desired.dx[0] = 0.05;
        desired.ddx[1] = 0.2;
        let tau_ext = SVector::from_element(0.3);
        group.bench_function(name, |b| {
            b.iter(|| {
                let out =
                    ctrl.step(black_box(&q), black_box(&dq), black_box(&desired), Some(&tau_ext));
                black_box(out.tau);
            })
        });
    }
    // Stages.
    let mut ctrl = controller::<7>("hierarchy-lwr.toml", Law::default());
    let desired = ctrl.hold(&q);
    ctrl.step(&q, &dq, &desired, None);
    let model = ctrl.model().clone();
    let mut ws = ctrl.sweep().clone();
    group.bench_function("stage_sweep", |b| {
        b.iter(|| {
            model.sweep(black_box(&q), black_box(&dq), &mut ws);
            black_box(&ws.coriolis);
        })
    });
    let hierarchy = ctrl.hierarchy().clone();
    let (m, cor) = (ws.mass_matrix, ws.coriolis);
    let mut decoupling = ctrl.decoupling;
    group.bench_function("stage_decoupling", |b| {
        b.iter(|| {
            // As the hierarchical law runs it: the decoupling and its rates.
            black_box(decoupling.update(&hierarchy, black_box(&m), Singularity::default()));
            decoupling.update_rates(&hierarchy, black_box(&cor));
            black_box(&decoupling.mu);
        })
    });
    group.finish();
}

fn bench_planar(c: &mut Criterion) {
    let d = 40f64.to_radians();
    let q = SVector::from([0.0, d, -d, -1.25 * d, -d, -1.25 * d]);
    let dq = SVector::from([0.1, 0.3, -0.2, 0.4, -0.3, 0.2]);
    let mut ctrl = controller::<6>("hierarchy-planar6-sim23.toml", Law::default());
    let desired = ctrl.hold(&q);
    c.bench_function("control_planar6/step", |b| {
        b.iter(|| {
            let out = ctrl.step(black_box(&q), black_box(&dq), black_box(&desired), None);
            black_box(out.tau);
        })
    });
}

fn bench_gain_checks(c: &mut Criterion) {
    use lwrd::control::{ElasticRange, FlexibleCheck, GainCheck, Span};
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config/lwrd.toml");
    let config = lwrd::app::config::Config::load(&path, &[]).unwrap().daemon;
    let (model, hierarchy, law) = config.controller_parts().unwrap();
    let sampled = config.sampled_data().unwrap();
    let elastic = config.robot.elastic.range().unwrap();
    let documented = ElasticRange {
        stiffness: Span::new(1e4, 3e3, 3e4),
        damping_ratio: Span::new(0.02, 0.005, 0.1),
        motor_inertia_factor: Span::new(1.0, 1.0 / 3.0, 3.0),
        torque_gain: Span::new(2.0, 0.0, 10.0),
        torque_damping_ratio: Span::new(0.7, 0.3, 1.0),
        servo_rate: Span::new(3000.0, 2000.0, 4000.0),
        ..elastic
    };
    let mut group = c.benchmark_group("gain_check_lwr");
    group.sample_size(10);
    group.bench_function("rigid", |b| {
        b.iter(|| black_box(GainCheck::run(&model, &hierarchy, law, &sampled)))
    });
    for (name, range) in [("flexible_default", elastic), ("flexible_documented_ranges", documented)]
    {
        group.bench_function(name, |b| {
            b.iter(|| black_box(FlexibleCheck::run(&model, &hierarchy, law, &sampled, &range)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_lwr, bench_planar, bench_gain_checks);
criterion_main!(benches);

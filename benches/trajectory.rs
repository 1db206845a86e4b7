//! `Plan::at`, what the RT thread calls every cycle: the exp1 plan (per level, 25 ms
//! waypoints, the orientation held) and the joint-space example (every level a 10 ms
//! quintic, orientation segments with non-zero rates), each stepped by 1 ms as in the loop
//! (the cached segment) and at jumping times (bisection). Also `Plan::build` of both.
//!
//! `cargo bench --bench trajectory -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lwrd::control::{Hierarchy, HierarchyConfig};
use lwrd::model::{Model, ModelConfig};
use lwrd::trajectory::{Plan, TrajectoryLimits, Upload};

fn repo(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(file)
}

fn bench_trajectory(c: &mut Criterion) {
    let config = HierarchyConfig::load(&repo("config/hierarchy-lwr.toml")).unwrap();
    let model: Model<7> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    let limits = TrajectoryLimits::default();
    let mut group = c.benchmark_group("trajectory");
    for (name, file) in
        [("exp1", "config/trajectory-exp1.json"), ("joints", "config/trajectory-joints.json")]
    {
        let text = std::fs::read_to_string(repo(file)).unwrap();
        let upload = Upload::from_json(&text, &limits).unwrap();
        let (plan, _) = Plan::build(&upload, &hierarchy, &model, &limits).unwrap();
        let duration = plan.duration();
        let mut t = 0.0;
        group.bench_function(format!("at_{name}_1ms_steps"), |b| {
            b.iter(|| {
                t += 1e-3;
                if t > duration {
                    t = 0.0;
                }
                black_box(plan.at(black_box(t)))
            })
        });
        let mut k = 0usize;
        group.bench_function(format!("at_{name}_jumping"), |b| {
            b.iter(|| {
                k = (k + 7919) % 10_007;
                black_box(plan.at(black_box(k as f64 / 10_007.0 * duration)))
            })
        });
        group.bench_function(format!("build_{name}"), |b| {
            b.iter(|| black_box(Plan::build(black_box(&upload), &hierarchy, &model, &limits)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_trajectory);
criterion_main!(benches);

//! `Plan::at` allocates nothing: 10 000 calls in order (the RT thread's 1 ms steps) and
//! 10 000 at jumping times (bisection), on the exp1 plan (per level), the joint-space
//! example (orientation segments with non-zero rates) and an approach plan.
//!
//! `assert_no_alloc`'s global allocator counts the (de)allocations made on the test's own
//! thread inside `assert_no_alloc(…)`; the plans are built (which allocates) before counting
//! starts. This binary holds a single test.

use crate::common::{Q0, repo_path};
use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};
use lwrd::control::{Controller, Hierarchy, HierarchyConfig, Law};
use lwrd::model::{Model, ModelConfig};
use lwrd::trajectory::{Plan, TrajectoryLimits, Upload};
use nalgebra::SVector;
use std::hint::black_box;

const CALLS: usize = 10_000;

fn build(file: &str, hierarchy: &Hierarchy<7>, model: &Model<7>) -> Plan<7> {
    let limits = TrajectoryLimits::default();
    let text = std::fs::read_to_string(repo_path(file)).unwrap();
    let upload = Upload::from_json(&text, &limits).unwrap();
    Plan::build(&upload, hierarchy, model, &limits).unwrap().0
}

/// A plan goes to the RT thread in a `Box` over a ring: it must be `Send`.
const _: fn() = || {
    fn send<T: Send>() {}
    send::<Plan<7>>();
};

#[test]
fn evaluating_plans_does_not_allocate() {
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
    let model: Model<7> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    let mut hold =
        Controller::new(model.clone(), hierarchy.clone(), Law::default()).hold(&SVector::from(Q0));
    let exp1 = build("config/trajectory-exp1.json", &hierarchy, &model).begin(&hold).unwrap();
    let joints = build("config/trajectory-joints.json", &hierarchy, &model);
    hold.x[0] += 0.02;
    let (approach, _) = joints.with_approach(&hold, 1.0).unwrap();
    let plans = [exp1, joints, approach];
    reset_violation_count();
    assert_no_alloc(|| {
        for plan in &plans {
            let step = plan.duration() / CALLS as f64;
            for k in 0..CALLS {
                black_box(plan.at(black_box(k as f64 * step)));
            }
            for k in 0..CALLS {
                // A jumping time, also before the start and after the end.
                let t = ((k * 7919) % CALLS) as f64 * step * 1.2 - 0.5;
                black_box(plan.at(black_box(t)));
            }
        }
    });
    assert_eq!(violation_count(), 0, "Plan::at allocated");
}

//! A full control step allocates nothing: the model sweep, the decoupling and the law, for
//! the LWR's three-level hierarchy (hierarchical law with and without γ, case 2, feedback
//! linearisation) and the planar robot's five levels.
//!
//! `assert_no_alloc`'s global allocator counts every (de)allocation made on this thread
//! inside `assert_no_alloc(…)`; the models and hierarchies are built (which allocates)
//! outside it. This binary holds a single test.

use crate::common::controller;
use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};
use lwrd::control::{Controller, Law};
use nalgebra::SVector;
use std::hint::black_box;

/// 10 000 steps along a moving state and target; returns the violations counted.
fn run<const N: usize>(c: &mut Controller<N>, q0: SVector<f64, N>) -> u32 {
    let tau_ext = SVector::<f64, N>::from_element(0.5);
    let mut desired = c.hold(&q0);
    reset_violation_count();
    assert_no_alloc(|| {
        for k in 0..10_000 {
            let s = (k as f64 * 1e-3).sin();
            let q = q0.add_scalar(0.05 * s);
            let dq = SVector::<f64, N>::from_element(0.3 * s);
            desired.dx[0] = 0.1 * s;
            desired.ddx[0] = 0.2 * s;
            let out = c.step(black_box(&q), black_box(&dq), black_box(&desired), Some(&tau_ext));
            black_box(out.tau);
            let held = c.hold(&q);
            black_box(held.x);
        }
    });
    violation_count()
}

#[test]
fn control_steps_do_not_allocate() {
    let q0 = SVector::from(crate::common::Q0);
    for law in [
        Law::Hierarchical { gamma: true, compensate_external: false },
        Law::Hierarchical { gamma: false, compensate_external: true },
        Law::FeedbackLinearisation { external_feedback: 0.95 },
    ] {
        let mut c = controller::<7>("config/hierarchy-lwr.toml", law);
        assert_eq!(run(&mut c, q0), 0, "LWR, {law:?}");
    }
    let d = 40f64.to_radians();
    let mut c = controller::<6>("config/hierarchy-planar6-sim23.toml", Law::default());
    assert_eq!(run(&mut c, SVector::from([0.0, d, -d, -1.25 * d, -d, -1.25 * d])), 0, "planar6");
    // The counter works: an allocation inside is seen.
    reset_violation_count();
    assert_no_alloc(|| black_box(vec![1u8; 16]));
    assert!(violation_count() > 0, "the allocation counter must see a Vec");
}

//! The per-cycle model algorithms allocate nothing: the fused sweep, RNEA, `M`, `C`, `g`,
//! forward dynamics and the frame Jacobians, for the LWR and the planar robot, on `f64` and
//! on dual numbers.
//!
//! `assert_no_alloc`'s global allocator counts the (de)allocations made on the test's own
//! thread inside `assert_no_alloc(…)`, so the test harness's threads cannot disturb the
//! count. The models are loaded (which allocates) before counting
//! starts. This binary holds a single test.

use std::hint::black_box;

use crate::common::{Q0, lwr, planar6};
use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};
use lwrd::model::{Model, Workspace};
use nalgebra::SVector;
use num_dual::Dual64;

/// Runs `f` with the allocator armed on this thread and returns the number of
/// (de)allocations it made.
fn count_allocations(f: impl FnOnce()) -> usize {
    reset_violation_count();
    assert_no_alloc(f);
    violation_count() as usize
}

/// Calls of each algorithm per robot (fewer in an unoptimised build, which is ~50× slower).
const CALLS: usize = if cfg!(debug_assertions) { 2_000 } else { 10_000 };

/// A state that changes every call: `(q, q̇, q̈ or τ)` around `q_mid`.
fn state<const N: usize>(
    q_mid: &SVector<f64, N>,
    call: usize,
) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>) {
    let t = call as f64 * 1e-3;
    let q = SVector::from_fn(|k, _| q_mid[k] + 0.3 * (t * (1.0 + k as f64)).sin());
    let dq = SVector::from_fn(|k, _| 0.8 * (t * (2.0 + k as f64)).cos());
    let u = SVector::from_fn(|k, _| 2.0 * (t * (0.5 + k as f64)).sin() - 0.5);
    (q, dq, u)
}

/// Every per-cycle algorithm, `CALLS` times each at changing states; returns the number of
/// allocations. The workspace is made by the caller, before counting.
fn exercise<const N: usize>(
    model: &Model<N>,
    q_mid: &SVector<f64, N>,
    ws: &mut Workspace<f64, N, 1>,
) -> usize {
    let tcp = ws.frame_ids()[0];
    count_allocations(|| {
        for call in 0..CALLS {
            let (q, dq, u) = black_box(state(q_mid, call));
            model.sweep(&q, &dq, ws);
            black_box(&*ws);
            black_box(model.rnea(&q, &dq, &u));
            black_box(model.mass_matrix(&q));
            black_box(model.coriolis_matrix(&q, &dq));
            black_box(model.gravity_torque(&q));
            black_box(model.forward_dynamics(&q, &dq, &u));
            black_box(model.frame_jacobian_and_derivative(&q, &dq, tcp));
        }
    })
}

#[test]
fn model_algorithms_do_not_allocate() {
    // The counter must see an allocation when there is one.
    let seen = count_allocations(|| {
        black_box(Box::new(1u64));
    });
    assert_eq!(seen, 2, "the counting allocator must see a Box made and dropped");

    // Everything that allocates happens here, before counting.
    let mut lwr = lwr();
    lwr.set_armature([0.01; 7]).unwrap();
    let planar = planar6();
    let lwr_tcp = lwr.frame_id("tcp").unwrap();
    let planar_tcp = planar.frame_id("tcp").unwrap();
    let mut lwr_ws = Workspace::<f64, 7, 1>::new([lwr_tcp]);
    let mut planar_ws = Workspace::<f64, 6, 1>::new([planar_tcp]);
    let mut dual_ws = Workspace::<Dual64, 7, 1>::new([lwr_tcp]);
    let q0 = SVector::from(Q0);
    let planar_mid = SVector::from([0.3, -0.4, 0.5, -0.2, 0.6, -0.3]);

    let lwr_allocations = exercise(&lwr, &q0, &mut lwr_ws);
    assert_eq!(lwr_allocations, 0, "the LWR's per-cycle algorithms allocated");
    let planar_allocations = exercise(&planar, &planar_mid, &mut planar_ws);
    assert_eq!(planar_allocations, 0, "the planar robot's per-cycle algorithms allocated");

    // Dual numbers: q + ε q̇ gives exact time derivatives of everything in the sweep.
    let dual_allocations = count_allocations(|| {
        for call in 0..100 {
            let (q, dq, u) = black_box(state(&q0, call));
            let q_dual = SVector::<Dual64, 7>::from_fn(|k, _| Dual64::new(q[k], dq[k]));
            let dq_dual = SVector::<Dual64, 7>::from_fn(|k, _| Dual64::new(dq[k], u[k]));
            lwr.sweep(&q_dual, &dq_dual, &mut dual_ws);
            black_box(&dual_ws);
        }
    });
    assert_eq!(dual_allocations, 0, "the sweep on dual numbers allocated");

    // The loops computed something: the results are finite and the sweep's Ṁ is real.
    assert!(lwr_ws.mass_matrix.iter().all(|x| x.is_finite()));
    assert!(planar_ws.coriolis.iter().all(|x| x.is_finite()));
    assert!(dual_ws.mass_matrix.iter().any(|x| x.eps != 0.0));
}

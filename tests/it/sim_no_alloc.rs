//! The simulation's per-step path allocates nothing: a plant step of the LWR with friction
//! and active loads (a wrench at the tcp, a joint torque, one switching on mid-run), the
//! robot-like sensor with noise and quantisation, and the filtered velocity estimate.
//!
//! `assert_no_alloc`'s global allocator counts every (de)allocation made on this thread
//! inside `assert_no_alloc(…)`; the plant, its load schedule and the sensor are built (which
//! allocates) outside it. This binary holds a single test.

use crate::common::{Q0, repo_path};
use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};
use lwrd::control::VelocityEstimator;
use lwrd::model::{Model, ModelConfig};
use lwrd::sim::{Friction, Load, Plant, ScheduledLoad, Sensor, SensorConfig};
use nalgebra::{SVector, Vector3};
use std::hint::black_box;

#[test]
fn simulation_steps_do_not_allocate() {
    let model: Model<7> =
        ModelConfig::load(&repo_path("config/model-lwr.toml")).unwrap().build().unwrap();
    let tcp = model.frame_id("tcp").unwrap();
    let q0 = SVector::from(Q0);
    let mut plant = Plant::new(model, q0, SVector::zeros()).unwrap();
    plant
        .set_friction(Friction::viscous_coulomb(
            SVector::from_element(0.5),
            SVector::from_element(0.2),
        ))
        .unwrap();
    plant
        .add_load(ScheduledLoad::always(Load::Wrench {
            frame: tcp,
            force: Vector3::new(5.0, -3.0, 10.0),
            torque: Vector3::new(0.2, 0.0, -0.1),
        }))
        .unwrap();
    plant
        .add_load(ScheduledLoad::new(2.0, 6.0, Load::JointTorque { joint: 2, torque: 1.0 }))
        .unwrap();
    let mut sensor = Sensor::new(SensorConfig { noise_std: 1e-5, quantum: 1e-6, seed: 7 }).unwrap();
    let mut velocity = VelocityEstimator::new(Some(200.0)).unwrap();
    let dt = 1e-3;

    reset_violation_count();
    assert_no_alloc(|| {
        for _ in 0..10_000 {
            let q = sensor.measure(black_box(plant.q()));
            let dq = velocity.update(&q, dt);
            // A joint-space PD hold with gravity compensation.
            let model = plant.model();
            let tau = model.gravity_torque(&q) - (q - q0) * 50.0 - dq * 5.0;
            let tau_ext = plant.external_torque(plant.t(), &q);
            black_box(tau_ext);
            plant.step(black_box(&tau), dt).unwrap();
        }
    });
    assert_eq!(violation_count(), 0, "the simulation step allocated");
    assert!(plant.t() > 9.99 && plant.q().iter().all(|x| x.is_finite()));

    // The counter works: an allocation inside is seen.
    reset_violation_count();
    assert_no_alloc(|| black_box(vec![1u8; 16]));
    assert!(violation_count() > 0, "the allocation counter must see a Vec");
}

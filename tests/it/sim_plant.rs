//! The simulated plant against independent computations: RK4's order on the planar robot,
//! friction's dissipation, external loads against the Jacobian and against finite
//! differences of virtual work, the sensor's rounding, grid and noise statistics, the
//! velocity estimator against the first-order low-pass formula, and the paper's Table III
//! loop on the LWR at 1 kHz with and without the armature of `control-law.md` §10.

use crate::common::{Q0, planar6, repo_path};
use lwrd::control::{Controller, Hierarchy, HierarchyConfig, Law, VelocityEstimator};
use lwrd::model::{Model, ModelConfig};
use lwrd::sim::{Friction, Load, Plant, ScheduledLoad, Sensor, SensorConfig, SimError};
use nalgebra::{SVector, Vector3};
use std::f64::consts::PI;

const DT: f64 = 1e-3;

/// The LWR as `config/model-lwr.toml` builds it: armature 0.01 kg·m² per joint.
fn lwr_with_armature() -> Model<7> {
    ModelConfig::load(&repo_path("config/model-lwr.toml")).unwrap().build().unwrap()
}

fn planar_state() -> (SVector<f64, 6>, SVector<f64, 6>) {
    (
        SVector::from([0.1, 0.5, -0.3, 0.4, 0.2, -0.6]),
        SVector::from([0.2, -0.5, 0.3, 0.4, -0.2, 0.6]),
    )
}

// ---------------------------------------------------------------------------------------
// Integrator

/// 1 s of the planar robot under a fixed open-loop torque profile (held over 10 ms periods),
/// viscous friction and a wrench at the tcp switched on and off on the period grid, with
/// `substeps` RK4 steps per period. Returns the final `(q, q̇)`.
fn planar_run(substeps: usize) -> (SVector<f64, 6>, SVector<f64, 6>) {
    let (q0, dq0) = planar_state();
    let model = planar6();
    let tcp = model.frame_id("tcp").unwrap();
    let g0 = model.gravity_torque(&q0);
    let mut plant = Plant::new(model, q0, dq0).unwrap();
    plant.set_substeps(substeps);
    plant.set_friction(Friction::viscous(SVector::from_element(0.2))).unwrap();
    plant
        .add_load(ScheduledLoad::new(
            0.2,
            0.6,
            Load::Wrench {
                frame: tcp,
                force: Vector3::new(2.0, -1.0, 0.0),
                torque: Vector3::new(0.0, 0.0, 0.3),
            },
        ))
        .unwrap();
    let period = 0.01;
    for k in 0..100 {
        let t = k as f64 * period;
        let tau = g0 + SVector::from_fn(|j, _| (2.0 * PI * (1.0 + j as f64) * t).sin());
        plant.step(&tau, period).unwrap();
    }
    (*plant.q(), *plant.dq())
}

/// Classical RK4 is fourth order: halving the sub-step divides the error by ≈16. The run
/// is violent on purpose (the arched chain falls under a torque that only holds its start
/// pose, with a wrench switched on and off on the period grid). Measured against 512
/// sub-steps per 10 ms period (h ≈ 20 µs): state errors 0.33, 2.1e-2, 1.4e-3, 8.6e-5 at
/// h = 2.5, 1.25, 0.625, 0.3125 ms, observed orders 3.97, 3.93, 4.00.
#[test]
fn rk4_is_fourth_order() {
    let (q_ref, dq_ref) = planar_run(512);
    let error = |n: usize| {
        let (q, dq) = planar_run(n);
        ((q - q_ref).norm_squared() + (dq - dq_ref).norm_squared()).sqrt()
    };
    let errors: Vec<f64> = [4, 8, 16, 32].iter().map(|&n| error(n)).collect();
    eprintln!("RK4 errors at 4, 8, 16, 32 sub-steps per 10 ms: {errors:?}");
    for w in errors.windows(2) {
        let order = (w[0] / w[1]).log2();
        eprintln!("observed order {order:.3}");
        assert!((3.5..=4.5).contains(&order), "observed order {order} from errors {errors:?}");
    }
    assert!(errors[0] > 1e-12, "the test must see the truncation error");
}

/// A failing step leaves the state as it was and says why.
#[test]
fn step_errors_keep_the_state() {
    let (q0, dq0) = planar_state();
    let mut plant = Plant::new(planar6(), q0, dq0).unwrap();
    let tau = SVector::zeros();
    assert_eq!(plant.step(&tau, 0.0), Err(SimError::BadStep { dt: 0.0 }));
    let mut bad = tau;
    bad[2] = f64::NAN;
    assert!(matches!(plant.step(&bad, DT), Err(SimError::BadTorque { joint: 2, .. })));
    // A torque so large that the state overflows.
    let huge = SVector::from_element(1e308);
    let err = plant.step(&huge, DT).unwrap_err();
    assert!(matches!(err, SimError::NonFinite { .. } | SimError::Singular { .. }), "{err}");
    assert_eq!((*plant.q(), *plant.dq(), plant.t()), (q0, dq0, 0.0));
    assert!(Plant::new(planar6(), q0 * f64::NAN, dq0).is_err());
}

// ---------------------------------------------------------------------------------------
// Friction

/// Gravity compensated (`τ = g(q)` each millisecond) and viscous friction only: the
/// kinetic energy is the only energy left, and friction takes it out monotonically, at the
/// rate `q̇ᵀ diag(c) q̇` (checked against the trapezoidal integral of that power to 1 %;
/// measured 0.3 %, the gravity torque being held over each millisecond). Measured: 1.79 J
/// to 0.07 J in 3 s.
#[test]
fn viscous_friction_dissipates_monotonically() {
    let (q0, dq0) = planar_state();
    let c = 10.0;
    let mut plant = Plant::new(planar6(), q0, dq0 * 2.0).unwrap();
    plant.set_friction(Friction::viscous(SVector::from_element(c))).unwrap();
    let mut kinetic = plant.kinetic_energy();
    let initial = kinetic;
    let mut power = c * plant.dq().norm_squared();
    let mut dissipated = 0.0;
    for _ in 0..3000 {
        let tau = plant.model().gravity_torque(plant.q());
        plant.step(&tau, DT).unwrap();
        let next = plant.kinetic_energy();
        assert!(
            next <= kinetic,
            "kinetic energy rose from {kinetic:e} to {next:e} at t = {}",
            plant.t()
        );
        kinetic = next;
        let next_power = c * plant.dq().norm_squared();
        dissipated += 0.5 * (power + next_power) * DT;
        power = next_power;
    }
    let balance = (initial - kinetic - dissipated) / dissipated;
    eprintln!(
        "kinetic energy {initial:.4} J → {kinetic:.3e} J in 3 s; dissipated {dissipated:.4} J, \
         balance {balance:.2e}"
    );
    assert!(kinetic < 0.1 * initial);
    assert!(balance.abs() < 1e-2, "energy balance off by {balance:e}");
}

/// The smoothed Coulomb term: odd, opposing the motion, bounded by its level, saturating
/// to it within a few smoothing velocities, and `tanh` at the scale of the smoothing.
#[test]
fn coulomb_friction_has_the_right_sign_and_saturates() {
    let level = SVector::<f64, 6>::from([0.5, 1.0, 2.0, 0.1, 0.3, 0.7]);
    let f = Friction::viscous_coulomb(SVector::zeros(), level);
    let v_c = f.coulomb_velocity;
    assert_eq!(v_c, lwrd::sim::DEFAULT_COULOMB_VELOCITY);
    for &speed in &[1e-6, 1e-3, 0.01, 0.03, 0.1, 1.0, 10.0] {
        let dq = SVector::from_fn(|k, _| if k % 2 == 0 { speed } else { -speed });
        let tau = f.torque(&dq);
        for k in 0..6 {
            assert!(tau[k] * dq[k] > 0.0, "opposes the motion: {tau}");
            assert!(tau[k].abs() <= level[k], "bounded by the level");
            let expected = level[k] * (speed / v_c).tanh();
            assert!((tau[k].abs() - expected).abs() <= 1e-15 * level[k]);
        }
        assert_eq!(f.torque(&-dq), -tau, "odd");
        if speed >= 4.0 * v_c {
            assert!(((tau.abs() - level).abs()).max() <= 1e-3 * level.max());
        }
    }
    assert_eq!(f.torque(&SVector::zeros()), SVector::<f64, 6>::zeros());
    // Coulomb and viscous add up.
    let both = Friction::viscous_coulomb(SVector::from_element(0.2), level);
    let dq = SVector::from_element(0.5);
    assert!((both.torque(&dq) - f.torque(&dq) - dq * 0.2).norm() < 1e-15);
    // In the plant: gravity compensated, Coulomb only, the kinetic energy goes.
    let (q0, dq0) = planar_state();
    let mut plant = Plant::new(planar6(), q0, dq0).unwrap();
    let mut coulomb = Friction::viscous_coulomb(SVector::zeros(), SVector::from_element(1.0));
    coulomb.coulomb_velocity = 0.05;
    plant.set_friction(coulomb).unwrap();
    let initial = plant.kinetic_energy();
    for _ in 0..3000 {
        assert!(plant.dq().dot(&coulomb.torque(plant.dq())) >= 0.0);
        let tau = plant.model().gravity_torque(plant.q());
        plant.step(&tau, DT).unwrap();
    }
    eprintln!(
        "Coulomb only: kinetic energy {initial:.4} J → {:.3e} J in 3 s",
        plant.kinetic_energy()
    );
    assert!(plant.kinetic_energy() < 2e-2 * initial);
    let mut bad = coulomb;
    bad.coulomb_velocity = 0.0;
    assert!(matches!(plant.set_friction(bad), Err(SimError::BadFriction { .. })));
}

// ---------------------------------------------------------------------------------------
// External loads

fn wrench_load(frame: lwrd::model::FrameId) -> Load {
    Load::Wrench {
        frame,
        force: Vector3::new(3.0, -2.0, 5.0),
        torque: Vector3::new(0.4, 0.1, -0.3),
    }
}

/// `τ_ext` of a wrench at the tcp is `J_vᵀ f + J_ωᵀ n` (the model's Jacobian) and the
/// virtual work `f·∂p/∂q_j + n·∂θ/∂q_j` (central differences of the tcp pose); a joint
/// torque lands on its joint; both only inside their windows.
#[test]
fn loads_map_to_joint_torques_inside_their_windows() {
    let model = lwr_with_armature();
    let tcp = model.frame_id("tcp").unwrap();
    let q = SVector::from(Q0) + SVector::from([0.1, -0.2, 0.3, 0.1, 0.2, -0.3, 0.5]);
    let mut plant = Plant::new(model.clone(), q, SVector::zeros()).unwrap();
    plant.add_load(ScheduledLoad::new(0.1, 0.2, wrench_load(tcp))).unwrap();
    plant
        .add_load(ScheduledLoad::new(0.15, 0.3, Load::JointTorque { joint: 1, torque: 1.5 }))
        .unwrap();

    let (f, n) = (Vector3::new(3.0, -2.0, 5.0), Vector3::new(0.4, 0.1, -0.3));
    let j = model.frame_jacobian(&q, tcp);
    let by_jacobian = j.fixed_rows::<3>(0).transpose() * f + j.fixed_rows::<3>(3).transpose() * n;
    let eps = 1e-6;
    let by_virtual_work = SVector::<f64, 7>::from_fn(|k, _| {
        let mut dq = SVector::<f64, 7>::zeros();
        dq[k] = eps;
        let (plus, minus) = (model.frame_pose(&(q + dq), tcp), model.frame_pose(&(q - dq), tcp));
        let dp = (plus.translation.vector - minus.translation.vector) / (2.0 * eps);
        // The small turn R₊ R₋ᵀ ≈ I + [2ε ω]×; its skew part (not the acos of the trace,
        // which loses half the digits at small angles) gives ω.
        let turn = (plus.rotation * minus.rotation.inverse()).into_inner();
        let skew = Vector3::new(
            turn[(2, 1)] - turn[(1, 2)],
            turn[(0, 2)] - turn[(2, 0)],
            turn[(1, 0)] - turn[(0, 1)],
        ) * 0.5;
        let dtheta = skew / (2.0 * eps);
        f.dot(&dp) + n.dot(&dtheta)
    });
    let joint = SVector::<f64, 7>::from_fn(|k, _| if k == 1 { 1.5 } else { 0.0 });

    let at = |t: f64| plant.external_torque(t, &q);
    let close = |a: SVector<f64, 7>, b: SVector<f64, 7>, tol: f64| (a - b).norm() <= tol;
    assert_eq!(at(0.05), SVector::<f64, 7>::zeros(), "before both windows");
    assert!(close(at(0.1), by_jacobian, 1e-12), "wrench from its start");
    assert!(close(at(0.1), by_virtual_work, 1e-7), "virtual work {by_virtual_work} vs {}", at(0.1));
    assert!(close(at(0.15), by_jacobian + joint, 1e-12), "both");
    assert!(close(at(0.2), joint, 1e-12), "the wrench's end is exclusive");
    assert_eq!(at(0.3), SVector::<f64, 7>::zeros(), "after both windows");

    // Refusals.
    let mut p = plant.clone();
    assert_eq!(
        p.add_load(ScheduledLoad::always(Load::JointTorque { joint: 7, torque: 1.0 })),
        Err(SimError::UnknownJoint { joint: 7, dof: 7 })
    );
    assert!(matches!(
        p.add_load(ScheduledLoad::new(0.3, 0.2, wrench_load(tcp))),
        Err(SimError::BadLoad { .. })
    ));
    // A NaN or an infinity in any component of a wrench, beside finite ones.
    for bad in [f64::NAN, f64::INFINITY] {
        for k in 0..6 {
            let Load::Wrench { frame, mut force, mut torque } = wrench_load(tcp) else {
                unreachable!()
            };
            if k < 3 {
                force[k] = bad
            } else {
                torque[k - 3] = bad
            }
            let load = Load::Wrench { frame, force, torque };
            assert!(
                matches!(p.add_load(ScheduledLoad::always(load)), Err(SimError::BadLoad { .. })),
                "component {k} = {bad} is refused"
            );
        }
    }
    assert_eq!(p.loads().len(), 2);
}

/// A constant wrench at the tcp held by `τ = g − τ_ext`: the robot does not move. The same
/// wrench uncompensated does move it; a joint torque switched on at 0.1 s (on the step
/// grid) acts from that step on and not one stage earlier.
#[test]
fn a_compensated_wrench_keeps_the_robot_still() {
    let model = lwr_with_armature();
    let tcp = model.frame_id("tcp").unwrap();
    let q0 = SVector::from(Q0);
    let mut plant = Plant::new(model, q0, SVector::zeros()).unwrap();
    plant.add_load(ScheduledLoad::always(wrench_load(tcp))).unwrap();
    let mut free = plant.clone();
    for _ in 0..1000 {
        let (q, t) = (*plant.q(), plant.t());
        let tau = plant.model().gravity_torque(&q) - plant.external_torque(t, &q);
        plant.step(&tau, DT).unwrap();
        let tau = free.model().gravity_torque(free.q());
        free.step(&tau, DT).unwrap();
    }
    let drift = (plant.q() - q0).norm();
    eprintln!(
        "held against the wrench for 1 s: |q − q0| = {drift:.2e} rad, |dq| = {:.2e} rad/s; \
         uncompensated |q − q0| = {:.3} rad",
        plant.dq().norm(),
        (free.q() - q0).norm()
    );
    assert!(drift < 1e-10 && plant.dq().norm() < 1e-9);
    assert!((free.q() - q0).norm() > 0.1);

    let mut plant = Plant::new(lwr_with_armature(), q0, SVector::zeros()).unwrap();
    plant
        .add_load(ScheduledLoad::new(0.1, 0.2, Load::JointTorque { joint: 0, torque: 1.0 }))
        .unwrap();
    while plant.t() < 0.1 - 1e-9 {
        let tau = plant.model().gravity_torque(plant.q());
        plant.step(&tau, DT).unwrap();
    }
    assert!(plant.dq().norm() < 1e-12, "nothing before 0.1 s: {}", plant.dq());
    let tau = plant.model().gravity_torque(plant.q());
    plant.step(&tau, DT).unwrap();
    assert!(plant.dq()[0] > 1e-4, "the load acts from 0.1 s: {}", plant.dq());
}

// ---------------------------------------------------------------------------------------
// Sensor

#[test]
fn sensor_rounds_to_f32_and_to_its_grid() {
    let q = SVector::<f64, 7>::from(Q0) + SVector::from_element(1.234_567_890_123e-3);
    assert_eq!(Sensor::ideal().measure(&q), q);
    let mut robot = Sensor::robot();
    let m = robot.measure(&q);
    assert_eq!(m, q.map(|x| x as f32 as f64));
    assert_ne!(m, q);
    assert!((m - q).amax() <= 1.5 * f32::EPSILON as f64 * 0.5);

    let quantum = 2.0 * PI / 2f64.powi(16);
    let mut grid = Sensor::new(SensorConfig { quantum, ..SensorConfig::default() }).unwrap();
    for i in 0..1000 {
        let q =
            SVector::<f64, 7>::from_fn(|k, _| -2.0 + 4.0 * ((i * 7 + k) as f64 * 0.618).fract());
        let m = grid.measure(&q);
        for k in 0..7 {
            let steps = m[k] / quantum;
            let f32_slack = f32::EPSILON as f64 * m[k].abs();
            assert!((steps - steps.round()).abs() * quantum <= f32_slack, "on the grid");
            assert!((m[k] - q[k]).abs() <= 0.5 * quantum + f32_slack, "nearest");
        }
    }
    assert!(matches!(
        Sensor::<7>::new(SensorConfig { noise_std: -1.0, ..SensorConfig::default() }),
        Err(SimError::BadSensor { .. })
    ));
}

#[test]
fn sensor_noise_has_the_requested_statistics_and_is_reproducible() {
    let std = 1e-3;
    let config = SensorConfig { noise_std: std, quantum: 0.0, seed: 42 };
    let q = SVector::<f64, 3>::from([0.5, -1.0, 2.0]);
    let n = 20_000;
    let mut sensor = Sensor::new(config).unwrap();
    let draws: Vec<SVector<f64, 3>> = (0..n).map(|_| sensor.measure(&q) - q).collect();
    let mean = draws.iter().sum::<SVector<f64, 3>>() / n as f64;
    let var = draws.iter().map(|d| (d - mean).component_mul(&(d - mean))).sum::<SVector<f64, 3>>()
        / (n - 1) as f64;
    let corr = draws.iter().map(|d| d[0] * d[1]).sum::<f64>() / n as f64 / (std * std);
    eprintln!(
        "noise: mean {:?}, std {:?}, corr(0, 1) {corr:.3}",
        mean.as_slice(),
        var.map(f64::sqrt).as_slice()
    );
    for k in 0..3 {
        assert!(mean[k].abs() < 4.0 * std / (n as f64).sqrt(), "mean {mean}");
        let s = var[k].sqrt();
        assert!((s / std - 1.0).abs() < 0.03, "std {s} for {std}");
    }
    assert!(corr.abs() < 0.05, "joints independent: {corr}");

    let stream = |seed: u64| {
        let mut s = Sensor::new(SensorConfig { seed, ..config }).unwrap();
        (0..100).map(|_| s.measure(&q)).collect::<Vec<_>>()
    };
    assert_eq!(stream(42), stream(42), "same seed, same stream");
    assert_eq!(stream(42)[..], draws[..100].iter().map(|d| d + q).collect::<Vec<_>>()[..]);
    assert_ne!(stream(42), stream(43));
    let mut s = Sensor::new(config).unwrap();
    let first = s.measure(&q);
    s.reseed();
    assert_eq!(s.measure(&q), first, "reseed restarts the stream");
}

// ---------------------------------------------------------------------------------------
// Velocity estimator

#[test]
fn velocity_estimate_is_exact_on_a_ramp_with_gaps() {
    let slope = SVector::<f64, 3>::from([0.3, -1.2, 2.5]);
    let offset = SVector::<f64, 3>::from([0.1, 0.2, -0.3]);
    for cutoff in [None, Some(200.0), Some(20.0)] {
        let mut est = VelocityEstimator::new(cutoff).unwrap();
        let mut t = 0.0;
        assert_eq!(est.update(&offset, DT), SVector::<f64, 3>::zeros(), "first call");
        // Periods with gaps (lost datagrams) and a jittered one.
        for (i, dt) in
            [1e-3, 1e-3, 2e-3, 1e-3, 3e-3, 1e-3, 0.9e-3].iter().cycle().take(50).enumerate()
        {
            t += dt;
            let v = est.update(&(offset + slope * t), *dt);
            assert!((v - slope).amax() < 1e-10, "cutoff {cutoff:?}, step {i}: {v}");
        }
        // A repeated datagram (dt = 0) changes nothing.
        let before = *est.estimate();
        assert_eq!(est.update(&(offset + slope * t), 0.0), before);
        t += DT;
        assert!((est.update(&(offset + slope * t), DT) - slope).amax() < 1e-10);
        est.reset();
        assert_eq!(est.update(&offset, DT), SVector::<f64, 3>::zeros(), "after reset");
    }
    assert!(VelocityEstimator::<3>::new(Some(0.0)).is_err());
    assert!(VelocityEstimator::<3>::new(Some(f64::NAN)).is_err());
}

/// Least-squares amplitude and phase of `y ≈ a sin(ω t + φ)` over `samples`.
fn fit_sine(samples: &[(f64, f64)], omega: f64) -> (f64, f64) {
    let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(t, y) in samples {
        let (s, c) = (omega * t).sin_cos();
        ss += s * s;
        sc += s * c;
        cc += c * c;
        ys += y * s;
        yc += y * c;
    }
    let det = ss * cc - sc * sc;
    let (a_s, a_c) = ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det);
    (a_s.hypot(a_c), a_c.atan2(a_s))
}

/// A 10 Hz sine through the estimator at 1 kHz, with a 50 Hz low-pass and without: the
/// estimate's amplitude and phase are exactly (1e-9) those of the discrete transfer function
/// `(1 − z⁻¹)/dt · α / (1 − (1 − α) z⁻¹)`, and those of the continuous formulas to 0.3 %
/// and 3 mrad: `ω / √(1 + (f/f_c)²)` and `π/2 − atan(f/f_c)` with the filter (its half-sample
/// lead cancels the difference's half-sample lag; measured 1.37176 against 1.37340 rad),
/// `ω` and `π/2 − ω dt/2` without. The group delay the estimator reports is the slope of the
/// exact phase at low frequency.
#[test]
fn velocity_filter_matches_the_first_order_low_pass() {
    let (f, f_c) = (10.0, 50.0);
    let omega = 2.0 * PI * f;
    for cutoff in [Some(f_c), None] {
        let mut est = VelocityEstimator::<1>::new(cutoff).unwrap();
        let samples: Vec<(f64, f64)> = (0..2000)
            .map(|k| {
                let t = k as f64 * DT;
                (t, est.update(&SVector::from([(omega * t).sin()]), DT)[0])
            })
            .skip(1000)
            .collect();
        let (amplitude, phase) = fit_sine(&samples, omega);
        // Discrete transfer function at z = e^{jωT}.
        let (c, s) = ((omega * DT).cos(), (omega * DT).sin());
        let diff = (1.0 - c, s); // 1 − z⁻¹ = 1 − cos + j sin
        let mul = |a: (f64, f64), b: (f64, f64)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
        let div = |a: (f64, f64), b: (f64, f64)| {
            let d = b.0 * b.0 + b.1 * b.1;
            ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
        };
        let h = match cutoff {
            Some(fc) => {
                let alpha = 1.0 - (-2.0 * PI * fc * DT).exp();
                let den = (1.0 - (1.0 - alpha) * c, (1.0 - alpha) * s);
                div(mul(diff, (alpha / DT, 0.0)), den)
            }
            None => (diff.0 / DT, diff.1 / DT),
        };
        let (exact_amplitude, exact_phase) = (h.0.hypot(h.1), h.1.atan2(h.0));
        let ratio = cutoff.map_or(0.0, |fc| f / fc);
        let formula_amplitude = omega / (1.0 + ratio * ratio).sqrt();
        let formula_phase = match cutoff {
            Some(_) => PI / 2.0 - ratio.atan(),
            None => PI / 2.0 - omega * DT / 2.0,
        };
        eprintln!(
            "cutoff {cutoff:?}: amplitude {amplitude:.5} (formula {formula_amplitude:.5}, \
             exact {exact_amplitude:.5}), phase {phase:.5} (formula {formula_phase:.5}, \
             exact {exact_phase:.5})"
        );
        assert!((amplitude / exact_amplitude - 1.0).abs() < 1e-9);
        assert!((phase - exact_phase).abs() < 1e-9);
        assert!((amplitude / formula_amplitude - 1.0).abs() < 3e-3);
        assert!((phase - formula_phase).abs() < 3e-3);
        // Group delay: −dφ/dω of the exact response near 0.1 Hz, by central differences.
        let exact_phase_at = |f: f64| {
            let w = 2.0 * PI * f * DT;
            let z_inv = (w.cos(), -w.sin());
            let diff = (1.0 - z_inv.0, -z_inv.1);
            let h = match cutoff {
                Some(fc) => {
                    let a = (-2.0 * PI * fc * DT).exp();
                    div(mul(diff, ((1.0 - a) / DT, 0.0)), (1.0 - a * z_inv.0, -a * z_inv.1))
                }
                None => diff,
            };
            // Unwrap around the derivative's +π/2.
            h.1.atan2(h.0) - PI / 2.0
        };
        let (f0, df) = (0.1, 1e-3);
        let slope = -(exact_phase_at(f0 + df) - exact_phase_at(f0 - df)) / (2.0 * PI * 2.0 * df);
        let delay = est.group_delay(DT);
        eprintln!("group delay {delay:.6e} s, phase slope {slope:.6e} s");
        assert!((delay - slope).abs() < 1e-5 * delay, "{delay} vs {slope}");
    }
}

// ---------------------------------------------------------------------------------------
// The Table III loop at 1 kHz

/// What one closed-loop run of the Table III hierarchy ends with.
#[derive(Debug)]
struct LoopResult {
    /// Time of the last completed step [s].
    t: f64,
    /// Why it stopped early, if it did.
    failure: Option<String>,
    /// Final errors at the true state: |translation| [m], |orientation| [rad], |joint 1| [rad].
    errors: [f64; 3],
    /// Largest errors seen along the run.
    max_errors: [f64; 3],
    /// Σ V_i at the start, the largest along the run and at the end [J].
    energy: [f64; 3],
    /// When Σ V_i first exceeded 100 times its start [s], if it did.
    diverged_at: Option<f64>,
}

fn table_iii_loop(
    model: Model<7>,
    mut sensor: Sensor<7>,
    cutoff_hz: Option<f64>,
    true_velocity: bool,
    duration: f64,
) -> LoopResult {
    let config = HierarchyConfig::load(&repo_path("config/hierarchy-lwr.toml")).unwrap();
    let hierarchy = Hierarchy::new(&config, &model).unwrap();
    let mut controller = Controller::new(model.clone(), hierarchy, Law::default());
    let mut evaluator = controller.clone();
    let q0 = SVector::from(Q0);
    let desired = controller.hold(&q0);
    let offset = SVector::from([0.05, 0.0, -0.05, 0.05, 0.0, 0.05, 0.0]);
    let mut plant = Plant::new(model, q0 + offset, SVector::zeros()).unwrap();
    let mut velocity = VelocityEstimator::new(cutoff_hz).unwrap();

    let evaluate = |c: &mut Controller<7>, p: &Plant<7>| {
        let out = c.step(p.q(), p.dq(), &desired, None);
        let e = &out.error;
        (
            [e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm(), e[6].abs()],
            out.energy.iter().sum::<f64>(),
        )
    };
    let (errors0, energy0) = evaluate(&mut evaluator, &plant);
    let mut result = LoopResult {
        t: 0.0,
        failure: None,
        errors: errors0,
        max_errors: errors0,
        energy: [energy0, energy0, energy0],
        diverged_at: None,
    };
    let steps = (duration / DT).round() as usize;
    for _ in 0..steps {
        let q = sensor.measure(plant.q());
        let dq = if true_velocity { *plant.dq() } else { velocity.update(&q, DT) };
        let tau = controller.step(&q, &dq, &desired, None).tau;
        if let Err(e) = plant.step(&tau, DT) {
            result.failure = Some(e.to_string());
            break;
        }
        let (errors, energy) = evaluate(&mut evaluator, &plant);
        result.t = plant.t();
        result.errors = errors;
        result.energy[1] = result.energy[1].max(energy);
        result.energy[2] = energy;
        for i in 0..3 {
            result.max_errors[i] = result.max_errors[i].max(errors[i]);
        }
        if result.diverged_at.is_none() && (energy.is_nan() || energy >= 100.0 * energy0) {
            result.diverged_at = Some(plant.t());
        }
    }
    result
}

/// The Table III hierarchy holding q0 from 0.05 rad away on joints 1, 3, 4, 6, the LWR
/// plant with the armature of `config/model-lwr.toml` (0.01 kg·m², plant and controller
/// alike), torque held over 1 ms (4 RK4 sub-steps), positions as `f32` and the velocity by
/// backward difference, without and with a 200 Hz low-pass: both converge on every level.
/// Measured at 3 s, without / with the filter: translation 1.4e-8 / 1.4e-8 m, orientation
/// 6.4e-8 / 6.0e-8 rad, joint 1 1.7e-8 / 1.6e-8 rad (the `f32` resolution is 1.2e-7 rad
/// at 1 rad); `Σ V_i` from 0.838 J to 1.1e-11 / 4.3e-12 J, its largest value 6e-5 above
/// the start (the first milliseconds, from the sampling).
#[test]
fn table_iii_loop_converges_at_1_khz_with_armature() {
    for cutoff in [None, Some(200.0)] {
        let r = table_iii_loop(lwr_with_armature(), Sensor::robot(), cutoff, false, 3.0);
        eprintln!("with armature, cutoff {cutoff:?}: {r:?}");
        assert!(r.failure.is_none() && r.diverged_at.is_none(), "{r:?}");
        assert!((r.t - 3.0).abs() < 1e-9);
        let [translation, orientation, joint] = r.errors;
        assert!(translation < 1e-3, "translation error {translation} m");
        assert!(orientation < 1e-2, "orientation error {orientation} rad");
        assert!(joint < 1e-2, "joint 1 error {joint} rad");
        let [start, max, end] = r.energy;
        assert!(end < 1e-6 * start, "Σ V_i {start} J → {end} J");
        assert!(max <= start * (1.0 + 1e-3), "Σ V_i rose to {max} J from {start} J");
    }
}

/// The same loop on the LWR as the URDF gives it (armature 0, plant and controller alike):
/// the orientation level's `Λ_2` has eigenvalues down to ≈1e-4 kg·m², a natural frequency
/// of ≈1500 rad/s, which 1 kHz sampling with held torques cannot hold. Measured: with the
/// robot-like sensor and the backward-difference velocity, `Σ V_i` passes 100× its start
/// (0.838 J) at 10 ms and the plant's state overflows at 29 ms; with the true velocities and
/// exact positions (the reference's experiment) at 26 ms and 38 ms. Both well inside the
/// 0.1 s of `control-law.md` §10.
#[test]
fn table_iii_loop_diverges_at_1_khz_without_armature() {
    for true_velocity in [false, true] {
        let model = crate::common::lwr();
        assert_eq!(model.armature(), &[0.0; 7]);
        let sensor = if true_velocity { Sensor::ideal() } else { Sensor::robot() };
        let r = table_iii_loop(model, sensor, None, true_velocity, 3.0);
        eprintln!("without armature, true velocity {true_velocity}: {r:?}");
        let diverged_at = r.diverged_at.expect("Σ V_i must grow past 100× its start");
        assert!(diverged_at < 0.1, "diverged at {diverged_at} s: {r:?}");
        assert!(r.failure.is_some(), "the plant state must blow up: {r:?}");
        assert!(r.t < 0.1, "blew up at {} s", r.t);
    }
}

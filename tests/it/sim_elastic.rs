//! The elastic-joint plant and the KRC's joint-torque loop against independent
//! computations: the energy of the uncontrolled plant (conserved without damping, never
//! gained with it), the rigid limit (very stiff joints move as the rigid plant whose
//! armature is the motor inertia), the joint modes of a free response against the
//! eigenvalues of the linearised two-mass system, and the torque loop's apparent inertia
//! and frequency against `B_θ = B / (1 + k_T)` and `√(K (1/B_θ + (M⁻¹)_jj))`.

use crate::common::{Q0, lwr};
use lwrd::model::Model;
use lwrd::sim::{ElasticError, ElasticJoints, Plant, SimError, TorqueController, TorqueLoop};
use nalgebra::{SMatrix, SVector, Vector3};

type V7 = SVector<f64, 7>;

/// `h ω` of the fastest mode per RK4 step.
const STEP: f64 = lwrd::sim::ELASTIC_STEP; // as the simulated KRC picks its sub-steps

/// The nominal motor inertias of `config/sim.toml` [kg·m²].
const MOTOR_INERTIA: [f64; 7] = [0.256, 0.256, 0.256, 0.036, 0.1, 0.1, 0.1];

fn joints(stiffness: f64, damping: f64, motor_inertia: V7) -> ElasticJoints<7> {
    ElasticJoints {
        stiffness: V7::from_element(stiffness),
        damping: V7::from_element(damping),
        motor_inertia,
    }
}

fn weightless() -> Model<7> {
    let mut model = lwr();
    model.set_gravity(Vector3::zeros());
    model
}

/// A plant with elastic joints, its sub-steps at `h ω ≤ 0.5` of the fastest mode for
/// steps of `dt`.
fn elastic_plant(model: Model<7>, joints: ElasticJoints<7>, dt: f64) -> Plant<7> {
    let mut plant = Plant::new(model, V7::from(Q0), V7::zeros()).unwrap();
    plant.set_elastic(joints).unwrap();
    plant.set_substeps(plant.elastic_substeps(dt, STEP, usize::MAX).unwrap());
    plant
}

#[test]
fn uncontrolled_elastic_plant_keeps_its_energy_and_damping_only_takes_it() {
    for (damping, label) in [(0.0, "undamped"), (0.5, "damped")] {
        let mut plant = elastic_plant(lwr(), joints(1e4, damping, V7::from(MOTOR_INERTIA)), 1e-3);
        // Motors wound up against the links: the springs hold 0.5 J or so.
        let theta = *plant.theta() + V7::from_fn(|j, _| 0.004 * (j as f64 + 1.0).sin());
        plant.set_motor_state(theta, V7::zeros()).unwrap();
        let e0 = plant.energy();
        let (mut worst, mut prev, mut gained) = (0.0_f64, e0, 0.0_f64);
        for _ in 0..1000 {
            plant.step(&V7::zeros(), 1e-3).unwrap();
            let e = plant.energy();
            worst = worst.max((e - e0).abs());
            gained = gained.max(e - prev);
            prev = e;
        }
        eprintln!(
            "{label}: substeps {}, E0 {e0:.4} J, spring {:.4} J at the end, max |ΔE| {worst:.3e} J, \
             largest gain in a step {gained:.3e} J",
            plant.substeps(),
            plant.spring_energy()
        );
        // RK4 only loses energy here (its error on the joint modes is dissipative), by
        // 4.5e-4 of the arm's 77 J in a second of free fall at h ω = 0.5.
        assert!(gained < 1e-9, "{label}: gained {gained} J in a step");
        if damping == 0.0 {
            assert!(worst < 1e-3 * e0.abs(), "{label}: energy drifted by {worst} J");
        } else {
            assert!(prev < e0 - 1e-3, "{label}: damping took nothing ({e0} → {prev})");
        }
    }
}

#[test]
fn very_stiff_joints_move_as_the_rigid_plant_with_the_motor_inertia_as_armature() {
    let b = 0.05;
    let mut rigid_model = lwr();
    rigid_model.set_armature([b; 7]).unwrap();
    let mut rigid = Plant::new(rigid_model, V7::from(Q0), V7::zeros()).unwrap();
    rigid.set_substeps(4);
    let mut elastic = elastic_plant(lwr(), joints(1e7, 0.0, V7::from_element(b)), 1e-3);
    let mut worst = 0.0_f64;
    for k in 0..500 {
        let t = k as f64 * 1e-3;
        // Gravity held at the start pose plus a push on every joint: the arm sags and swings.
        let tau = rigid.model().gravity_torque(&V7::from(Q0)) * 0.8
            + V7::from_fn(|j, _| 2.0 * (10.0 * t + j as f64).sin());
        rigid.step(&tau, 1e-3).unwrap();
        elastic.step(&tau, 1e-3).unwrap();
        worst = worst.max((rigid.q() - elastic.q()).amax());
    }
    let moved = (rigid.q() - V7::from(Q0)).amax();
    eprintln!(
        "rigid limit (K = 1e7): moved {moved:.3} rad, max |q_elastic − q_rigid| {worst:.2e} rad"
    );
    assert!(moved > 0.1, "the test motion is too small: {moved} rad");
    // The springs deflect by τ/K ≈ 5e-6 rad; the motion itself must agree to that order.
    assert!(worst < 5e-5, "stiff elastic joints left the rigid path by {worst} rad");
}

/// The elastic modes of the linearised two-mass system at `q`, without gravity:
/// `diag(M(q), B) ẍ + [[K, −K], [−K, K]] x = 0`, as `(ω [rad/s], x)` with `x` normalised
/// in the mass metric, lowest first; the seven rigid-body modes (ω = 0) left out.
fn linear_modes(
    model: &Model<7>,
    q: &V7,
    joints: &ElasticJoints<7>,
) -> Vec<(f64, SVector<f64, 14>)> {
    let mut mass = SMatrix::<f64, 14, 14>::zeros();
    mass.fixed_view_mut::<7, 7>(0, 0).copy_from(&model.mass_matrix(q));
    let mut stiffness = SMatrix::<f64, 14, 14>::zeros();
    for j in 0..7 {
        mass[(7 + j, 7 + j)] = joints.motor_inertia[j];
        let k = joints.stiffness[j];
        stiffness[(j, j)] = k;
        stiffness[(7 + j, 7 + j)] = k;
        stiffness[(j, 7 + j)] = -k;
        stiffness[(7 + j, j)] = -k;
    }
    // M^{-1/2} K M^{-1/2} from the Cholesky factor L (M = L Lᵀ): L⁻¹ K L⁻ᵀ.
    let l = mass.cholesky().unwrap().l();
    let l_inv = l.try_inverse().unwrap();
    let symmetric = l_inv * stiffness * l_inv.transpose();
    let eigen = symmetric.symmetric_eigen();
    let mut modes: Vec<(f64, SVector<f64, 14>)> = (0..14)
        .filter(|&i| eigen.eigenvalues[i] > 1e-6)
        .map(|i| {
            let x = l_inv.transpose() * eigen.eigenvectors.column(i);
            (eigen.eigenvalues[i].sqrt(), x)
        })
        .collect();
    modes.sort_by(|a, b| a.0.total_cmp(&b.0));
    modes
}

/// The free response of the weightless plant with `joints` from a small deflection along
/// `shape` (at rest), through the torque loop `control` (at `τ_d = 0`, ticks of the
/// plant's steps) if given: the oscillation's `ω` [rad/s] measured from ten upward zero
/// crossings of the state's projection on `shape` (mass metric of `mass_b`, the motor
/// inertia of the mode's system), and the projection's largest magnitude in the last
/// period over the first.
fn free_mode(
    joints: &ElasticJoints<7>,
    control: Option<TorqueController<7>>,
    (omega, shape): (f64, SVector<f64, 14>),
    mass_b: &V7,
) -> (f64, f64) {
    let model = weightless();
    let q0 = V7::from(Q0);
    let dt = (std::f64::consts::TAU / omega) / 200.0;
    let mut plant = elastic_plant(model.clone(), *joints, dt);
    let amplitude = 1e-6 / shape.amax();
    plant.set_state(q0 + shape.fixed_rows::<7>(0) * amplitude, V7::zeros()).unwrap();
    plant.set_motor_state(q0 + shape.fixed_rows::<7>(7) * amplitude, V7::zeros()).unwrap();
    let mut mass = SMatrix::<f64, 14, 14>::zeros();
    mass.fixed_view_mut::<7, 7>(0, 0).copy_from(&model.mass_matrix(&q0));
    for j in 0..7 {
        mass[(7 + j, 7 + j)] = mass_b[j];
    }
    let project = |plant: &Plant<7>| {
        let mut x = SVector::<f64, 14>::zeros();
        x.fixed_rows_mut::<7>(0).copy_from(&(plant.q() - q0));
        x.fixed_rows_mut::<7>(7).copy_from(&(plant.theta() - q0));
        (shape.transpose() * mass * x)[0] / amplitude
    };
    let (mut prev, mut crossings, mut peaks) = (project(&plant), Vec::new(), vec![0.0_f64]);
    let mut t = 0.0;
    while crossings.len() < 11 && t < 20.0 * std::f64::consts::TAU / omega {
        let tau_m = match &control {
            Some(c) => c.motor_torque(
                &V7::zeros(),
                &plant.joint_torque().unwrap(),
                &plant.joint_torque_rate().unwrap(),
            ),
            None => V7::zeros(),
        };
        plant.step(&tau_m, dt).unwrap();
        t += dt;
        let p = project(&plant);
        if prev < 0.0 && p >= 0.0 {
            crossings.push(t - dt * p / (p - prev));
            peaks.push(0.0);
        }
        let last = peaks.len() - 1;
        peaks[last] = peaks[last].max(p.abs());
        prev = p;
    }
    let decay = peaks[peaks.len() - 2] / peaks[1].max(1e-300);
    if crossings.len() < 11 {
        return (f64::NAN, decay);
    }
    (std::f64::consts::TAU * 10.0 / (crossings[10] - crossings[0]), decay)
}

fn hz(omega: f64) -> f64 {
    omega / std::f64::consts::TAU
}

#[test]
fn free_response_oscillates_at_the_linearised_joint_modes() {
    let nominal = joints(1e4, 0.0, V7::from(MOTOR_INERTIA));
    let modes = linear_modes(&weightless(), &V7::from(Q0), &nominal);
    assert_eq!(modes.len(), 7);
    let list: Vec<String> = modes.iter().map(|(w, _)| format!("{:.1}", hz(*w))).collect();
    eprintln!("joint modes at q0 (K = 1e4 N·m/rad, nominal B) [Hz]: {}", list.join(", "));
    for index in [0, 3, 6] {
        let (omega, _) = modes[index];
        let (measured, decay) = free_mode(&nominal, None, modes[index], &nominal.motor_inertia);
        eprintln!(
            "mode {index}: linearised {:.2} Hz, simulated {:.2} Hz, amplitude kept {decay:.4}",
            hz(omega),
            hz(measured)
        );
        assert!((measured / omega - 1.0).abs() < 2e-3, "mode {index}: ω {measured} vs {omega}");
        assert!(decay > 0.99, "mode {index}: an undamped mode lost amplitude ({decay})");
    }
}

#[test]
fn the_torque_loop_shapes_the_modes_to_the_apparent_motor_inertia_and_damps_them() {
    let nominal = joints(1e4, 0.0, V7::from(MOTOR_INERTIA));
    let b_theta = nominal.motor_inertia / 3.0; // k_T = 2
    let shaped = joints(1e4, 0.0, b_theta);
    let modes = linear_modes(&weightless(), &V7::from(Q0), &shaped);
    let open = linear_modes(&weightless(), &V7::from(Q0), &nominal);
    let list: Vec<String> = modes.iter().map(|(w, _)| format!("{:.1}", hz(*w))).collect();
    eprintln!("joint modes with the torque loop (B_θ = B/3) [Hz]: {}", list.join(", "));
    let clamped: Vec<String> =
        (0..7).map(|j| format!("{:.0}", hz((1e4 / b_theta[j]).sqrt()))).collect();
    eprintln!("torque-loop frequency against a clamped link √(K/B_θ) [Hz]: {}", clamped.join(", "));
    for (zeta, index) in [(0.0, 0), (0.0, 3), (0.7, 0), (0.7, 3)] {
        let spec = TorqueLoop { apparent_inertia: b_theta, damping_ratio: V7::from_element(zeta) };
        let control = spec.controller(&nominal).unwrap();
        let (measured, decay) = free_mode(&nominal, Some(control), modes[index], &b_theta);
        eprintln!(
            "ζ {zeta}: mode {index} of the shaped system {:.2} Hz (unshaped {:.2} Hz), simulated {:.2} Hz, amplitude after 10 periods {decay:.3}",
            hz(modes[index].0),
            hz(open[index].0),
            hz(measured)
        );
        if zeta == 0.0 {
            let (omega, _) = modes[index];
            assert!((measured / omega - 1.0).abs() < 5e-3, "ω {measured} against {omega}");
            assert!(decay > 0.95, "an undamped loop lost amplitude ({decay})");
        } else {
            // Damped within a few periods (its frequency may be unmeasurable then: NaN), and
            // the simulation did not diverge (a NaN or growing amplitude fails).
            assert!(decay.is_finite() && decay < 0.05, "ζ = 0.7 kept {decay} of the mode");
        }
    }
}

/// Runs a constant desired joint torque `tau_d` through the torque loop (ticks of `tick`
/// s, `τ_m` held between them) on the weightless elastic plant for `ticks` ticks.
fn torque_loop_run(spec: TorqueLoop<7>, tau_d: V7, tick: f64, ticks: usize) -> Plant<7> {
    let nominal = joints(1e4, 0.0, V7::from(MOTOR_INERTIA));
    let mut plant = elastic_plant(weightless(), nominal, tick);
    let control = spec.controller(&nominal).unwrap();
    for _ in 0..ticks {
        let tau_j = plant.joint_torque().unwrap();
        let rate = plant.joint_torque_rate().unwrap();
        plant.step(&control.motor_torque(&tau_d, &tau_j, &rate), tick).unwrap();
    }
    plant
}

#[test]
fn the_torque_loop_makes_the_links_feel_the_shaped_motor_inertia() {
    let b = V7::from(MOTOR_INERTIA);
    let spec = TorqueLoop { apparent_inertia: b / 3.0, damping_ratio: V7::from_element(0.7) };
    let tau_d = V7::from([3.0, -2.0, 1.0, 1.5, 0.3, -0.3, 0.1]);
    let (tick, ticks) = (1.0 / 3000.0, 900); // 0.3 s at 3 kHz
    let elastic = torque_loop_run(spec, tau_d, tick, ticks);
    // The same torque on rigid arms whose armature is B_θ, and B.
    let rigid_with = |armature: V7| {
        let mut model = weightless();
        model.set_armature(armature.into()).unwrap();
        let mut plant = Plant::new(model, V7::from(Q0), V7::zeros()).unwrap();
        plant.set_substeps(4);
        for _ in 0..ticks {
            plant.step(&tau_d, tick).unwrap();
        }
        *plant.q() - V7::from(Q0)
    };
    let moved = elastic.q() - V7::from(Q0);
    let shaped = rigid_with(spec.apparent_inertia);
    let unshaped = rigid_with(b);
    let off_shaped = (moved - shaped).norm() / shaped.norm();
    let off_unshaped = (moved - unshaped).norm() / unshaped.norm();
    eprintln!(
        "0.3 s of a constant τ_d at 3 kHz: |Δq| {:.3} rad; relative distance to the rigid arm \
         with armature B_θ {off_shaped:.3}, with B {off_unshaped:.3}",
        moved.norm()
    );
    assert!(off_shaped < 0.03, "the elastic arm is {off_shaped} away from armature B_θ");
    assert!(off_unshaped > 0.3, "the loop did not change the felt inertia ({off_unshaped})");
}

#[test]
fn bad_elastic_parameters_are_refused_and_change_nothing() {
    let mut plant = Plant::new(lwr(), V7::from(Q0), V7::zeros()).unwrap();
    let good = joints(1e4, 0.1, V7::from(MOTOR_INERTIA));
    for (bad, joint) in [
        (ElasticJoints { stiffness: V7::from_element(0.0), ..good }, 0),
        (ElasticJoints { stiffness: V7::from_element(1e308), ..good }, 0),
        (ElasticJoints { damping: V7::from_fn(|j, _| if j == 3 { -1.0 } else { 0.1 }), ..good }, 3),
        (
            ElasticJoints {
                motor_inertia: V7::from_fn(|j, _| if j == 6 { f64::NAN } else { 0.1 }),
                ..good
            },
            6,
        ),
    ] {
        match plant.set_elastic(bad) {
            Err(SimError::Elastic(ElasticError::BadElastic { joint: j, .. })) => {
                assert_eq!(j, joint)
            }
            other => panic!("{bad:?}: {other:?}"),
        }
        assert!(plant.elastic().is_none());
    }
    assert_eq!(plant.set_motor_state(V7::zeros(), V7::zeros()), Err(SimError::NotElastic));
    let mut with_armature = lwr();
    with_armature.set_armature([0.01; 7]).unwrap();
    let mut rigid = Plant::new(with_armature, V7::from(Q0), V7::zeros()).unwrap();
    assert!(matches!(rigid.set_elastic(good), Err(SimError::ArmatureWithElastic { joint: 0, .. })));
    for (b_theta, zeta, joint) in
        [(0.0, 0.7, 0), (1.0, 0.7, 0), (0.05, 5.0, 0), (0.05, f64::NAN, 0)]
    {
        let spec = TorqueLoop {
            apparent_inertia: V7::from_element(b_theta),
            damping_ratio: V7::from_element(zeta),
        };
        match spec.controller(&good) {
            Err(ElasticError::BadTorqueLoop { joint: j, .. }) => assert_eq!(j, joint),
            other => panic!("B_θ {b_theta}, ζ {zeta}: {other:?}"),
        }
    }
}

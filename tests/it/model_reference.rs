//! The shipped models against numbers computed elsewhere: the gravity torques and the flange
//! pose computed by an independent numpy implementation (itself checked against Pinocchio;
//! the figures are written here), the planar robot's geometry, and energy conservation of
//! the free plant under RK4.

use crate::common::{Q0, lwr, lwr_isir, planar6};
use lwrd::model::Model;
use nalgebra::{SVector, Vector3};

/// Asserts agreement to the printed digits (5 decimals: half a unit in the last place).
fn assert_printed<const N: usize>(what: &str, got: &SVector<f64, N>, printed: [f64; N]) {
    for k in 0..N {
        assert!(
            (got[k] - printed[k]).abs() <= 5e-6 + 1e-12,
            "{what}[{k}] = {:.6}, printed {:.5}\nfull: {got}",
            got[k],
            printed[k]
        );
    }
}

fn q2_90() -> SVector<f64, 7> {
    SVector::from([0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0])
}

/// §4 of the model-check output, "Gaz 2016" rows (the repair leaves gravity unchanged).
#[test]
fn lwr_gravity_matches_gaz_2016() {
    let m = lwr();
    assert_printed(
        "g(q0)",
        &m.gravity_torque(&SVector::from(Q0)),
        [0.0, 29.39446, 1.68168, -11.84936, 0.34376, 0.01191, 0.00103],
    );
    assert_printed(
        "g(q2 = 90°)",
        &m.gravity_torque(&q2_90()),
        [0.0, -47.27822, -0.40403, 13.36703, -0.40871, -0.28058, -0.00943],
    );
}

/// §4, "ISIR CAD*" rows.
#[test]
fn lwr_isir_gravity_matches_cad_set() {
    let m = lwr_isir();
    assert_printed(
        "g(q0)",
        &m.gravity_torque(&SVector::from(Q0)),
        [0.0, 26.59504, 1.62382, -10.98792, 0.23383, 0.00112, 0.0],
    );
    assert_printed(
        "g(q2 = 90°)",
        &m.gravity_torque(&q2_90()),
        [0.0, -42.44194, -0.47278, 12.17598, -0.26004, -0.02305, 0.0],
    );
}

/// §1 and §2: flange at q = 0 and q2 = 90°, the flange pose at q0, and the two chains'
/// identical forward kinematics.
#[test]
fn lwr_flange_poses_match() {
    let (gaz, isir) = (lwr(), lwr_isir());
    let flange = gaz.frame_id("lwr_link_7").unwrap();
    let p0 = gaz.frame_pose(&SVector::zeros(), flange).translation.vector;
    assert!((p0 - Vector3::new(0.0, 0.0, 1.1785)).norm() < 1e-12, "{p0}");
    let p90 = gaz.frame_pose(&q2_90(), flange).translation.vector;
    assert!((p90 - Vector3::new(-0.868, 0.0, 0.3105)).norm() < 1e-12, "{p90}");
    let pose = gaz.frame_pose(&SVector::from(Q0), flange).to_homogeneous();
    let printed = [
        [-0.68835, 0.72537, 0.00311, 0.48029],
        [0.72034, 0.68407, -0.11468, -0.30281],
        [-0.08531, -0.0767, -0.9934, 0.41438],
    ];
    for (i, row) in printed.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert!(
                (pose[(i, j)] - v).abs() <= 5e-6,
                "flange pose ({i},{j}) = {}, printed {v}",
                pose[(i, j)]
            );
        }
    }
    let isir_flange = isir.frame_id("lwr_link_7").unwrap();
    for k in 0..50 {
        let q = SVector::<f64, 7>::from_fn(|i, _| ((k * 7 + i) as f64 * 0.618).sin() * 2.0);
        let a = gaz.frame_pose(&q, flange).to_homogeneous();
        let b = isir.frame_pose(&q, isir_flange).to_homogeneous();
        assert!((a - b).norm() < 1e-12, "chains differ at {q}");
    }
}

/// The planar robot: the TCP at the paper's desired start configuration (see the URDF
/// header), 6 kg in all, and gravity in the plane.
#[test]
fn planar6_geometry() {
    let m = planar6();
    assert!((m.total_mass() - 6.0).abs() < 1e-12);
    let d = std::f64::consts::FRAC_PI_4;
    let q = SVector::from([0.0, d, -d, -d, -d, -d]);
    let tcp = m.frame_pose(&q, m.frame_id("tcp").unwrap());
    let s = 2f64.sqrt() / 4.0;
    assert!((tcp.translation.vector - Vector3::new(0.5 + s, 0.75 + s, 0.0)).norm() < 1e-12);
    let angle = tcp.rotation.matrix()[(1, 0)].atan2(tcp.rotation.matrix()[(0, 0)]);
    assert!((angle + 3.0 * d).abs() < 1e-12, "TCP angle {angle}");
    // Straight up: no gravity torque on the revolute joints; the rail carries none either.
    let g = m.gravity_torque(&SVector::<f64, 6>::zeros());
    assert!(g.norm() < 1e-12, "{g}");
    // Arm horizontal (q2 = 90°, the rest straight): joint 2 holds 5 kg at 1.25 m on average.
    let g =
        m.gravity_torque(&SVector::from([0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0]));
    // Pointing along −x, it is held by a clockwise (negative) torque.
    assert!((g[1] + 6.25 * 9.81).abs() < 1e-9, "{g}");
}

/// Total energy: kinetic ½ q̇ᵀ M q̇ plus potential −Σ m_k gᵀ c_k, from the body poses (a
/// path independent of the gravity torque).
fn energy<const N: usize>(model: &Model<N>, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> f64 {
    let kin = model.kinematics(q, dq);
    let potential: f64 = model
        .bodies()
        .iter()
        .zip(kin.body_pose.iter())
        .map(|(b, pose)| -b.mass * model.gravity().dot(&pose.transform_point(&b.com.into()).coords))
        .sum();
    0.5 * dq.dot(&(model.mass_matrix(q) * dq)) + potential
}

/// 10 s of the free plant (τ = 0, no friction) under RK4 at 1 kHz with `substeps` RK4 steps
/// per millisecond; returns the largest energy deviation relative to the energy that is moved
/// around (the initial kinetic energy plus the potential energy's range along the run).
fn energy_drift<const N: usize>(
    model: &Model<N>,
    q0: SVector<f64, N>,
    dq0: SVector<f64, N>,
    substeps: usize,
) -> f64 {
    let steps = 10_000 * substeps;
    let h = 1e-3 / substeps as f64;
    let f = |q: &SVector<f64, N>, dq: &SVector<f64, N>| {
        (*dq, model.forward_dynamics(q, dq, &SVector::zeros()).expect("M positive definite"))
    };
    let (mut q, mut dq) = (q0, dq0);
    let e0 = energy(model, &q, &dq);
    let (mut worst, mut e_min, mut e_max) = (0.0f64, f64::MAX, f64::MIN);
    let kinetic0 = 0.5 * dq.dot(&(model.mass_matrix(&q) * dq));
    for _ in 0..steps {
        let (k1q, k1v) = f(&q, &dq);
        let (k2q, k2v) = f(&(q + k1q * (h / 2.0)), &(dq + k1v * (h / 2.0)));
        let (k3q, k3v) = f(&(q + k2q * (h / 2.0)), &(dq + k2v * (h / 2.0)));
        let (k4q, k4v) = f(&(q + k3q * h), &(dq + k3v * h));
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
        dq += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        let kinetic = 0.5 * dq.dot(&(model.mass_matrix(&q) * dq));
        let e = energy(model, &q, &dq);
        worst = worst.max((e - e0).abs());
        e_min = e_min.min(e - kinetic);
        e_max = e_max.max(e - kinetic);
    }
    worst / (kinetic0 + (e_max - e_min))
}

#[test]
fn lwr_free_plant_conserves_energy() {
    let mut model = lwr();
    model.set_armature([0.01; 7]).unwrap();
    let dq0 = SVector::from([0.5, -0.3, 0.8, 0.2, -0.6, 0.4, 1.0]);
    let drift = energy_drift(&model, SVector::from(Q0), dq0, 1);
    assert!(drift < 1e-6, "relative energy drift {drift:e}");
}

/// The free planar chain of point masses is stiff for RK4: hanging, its fastest mode is at
/// 76 rad/s (12 Hz), and plain 1 kHz steps drift by 5.6e-6 even for a small swing (measured;
/// the error falls as h⁴–h⁵). Four RK4 sub-steps per millisecond, as the simulator uses, keep
/// it below 1e-6; the 1 kHz figure is asserted as what it is, so a change shows.
#[test]
fn planar6_free_plant_conserves_energy() {
    let model = planar6();
    let pi = std::f64::consts::PI;
    let q0 = SVector::from([0.0, pi - 0.3, 0.2, -0.1, 0.3, 0.2]);
    let dq0 = SVector::from([0.2, 0.5, -0.3, 0.4, -0.2, 0.6]);
    let drift = energy_drift(&model, q0, dq0, 4);
    assert!(drift < 1e-6, "relative energy drift {drift:e} with 0.25 ms steps");
    let plain = energy_drift(&model, q0, dq0, 1);
    assert!(plain < 1e-4, "relative energy drift {plain:e} with 1 ms steps");
}

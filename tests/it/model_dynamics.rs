//! Each dynamics and kinematics algorithm against an independent one, at random in-limit
//! states of the LWR (both parameter sets) and of the paper's planar robot:
//! RNEA against the composite-body `M`, `C`, `g`; `Ṁ` by dual numbers against `C + Cᵀ`;
//! `C` against the Christoffel formula built from dual-number derivatives of RNEA; Jacobians
//! and their derivatives against finite differences and dual numbers of forward kinematics.

use crate::common::{close, lwr, lwr_isir, planar6, state};
use lwrd::model::{FrameId, Model, Workspace};
use nalgebra::{IsometryMatrix3, SMatrix, SVector, Vector3};
use num_dual::Dual64;
use proptest::prelude::*;

type Dual<const N: usize> = SVector<Dual64, N>;

/// `q + ε v` as dual numbers.
fn dual<const N: usize>(q: &SVector<f64, N>, v: &SVector<f64, N>) -> Dual<N> {
    SVector::from_fn(|k, _| Dual64::new(q[k], v[k]))
}

fn re<const R: usize, const C: usize>(m: &SMatrix<Dual64, R, C>) -> SMatrix<f64, R, C> {
    m.map(|x| x.re)
}

fn eps<const R: usize, const C: usize>(m: &SMatrix<Dual64, R, C>) -> SMatrix<f64, R, C> {
    m.map(|x| x.eps)
}

fn tcp<const N: usize>(model: &Model<N>) -> FrameId {
    model.frame_id("tcp").expect("every shipped model has a tcp frame")
}

/// Pose of the tcp as a 6-vector-friendly pair (position, rotation matrix).
fn pose_of<const N: usize>(model: &Model<N>, q: &SVector<f64, N>) -> IsometryMatrix3<f64> {
    model.frame_pose(q, tcp(model))
}

/// A 5-point central-difference derivative of the tcp pose along `v` at `q`:
/// (linear velocity, angular velocity from Ṙ Rᵀ).
fn pose_rate_fd<const N: usize>(
    model: &Model<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
) -> (Vector3<f64>, Vector3<f64>) {
    let h = 1e-3;
    let at = |s: f64| pose_of(model, &(q + v * s));
    let (p2, p1, m1, m2) = (at(2.0 * h), at(h), at(-h), at(-2.0 * h));
    let d = |a: f64, b: f64, c: f64, e: f64| (-a + 8.0 * b - 8.0 * c + e) / (12.0 * h);
    let lin = Vector3::from_fn(|i, _| {
        d(
            p2.translation.vector[i],
            p1.translation.vector[i],
            m1.translation.vector[i],
            m2.translation.vector[i],
        )
    });
    let r_dot = SMatrix::<f64, 3, 3>::from_fn(|i, j| {
        d(p2.rotation[(i, j)], p1.rotation[(i, j)], m1.rotation[(i, j)], m2.rotation[(i, j)])
    });
    let w = r_dot * at(0.0).rotation.matrix().transpose();
    (lin, Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]))
}

fn check_inverse_dynamics<const N: usize>(
    model: &Model<N>,
    q: &SVector<f64, N>,
    dq: &SVector<f64, N>,
    ddq: &SVector<f64, N>,
) {
    let g = model.gravity_torque(q);
    let m = model.mass_matrix(q);
    let c = model.coriolis_matrix(q, dq);
    assert!(
        close(&model.rnea(q, &SVector::zeros(), &SVector::zeros()), &g, 1e-12, 1e-12),
        "RNEA(q, 0, 0) = g"
    );
    let tau = model.rnea(q, dq, ddq);
    let composite = m * ddq + c * dq + g;
    assert!(close(&tau, &composite, 1e-10, 1e-12), "RNEA = M q̈ + C q̇ + g:\n{tau}\n{composite}");
    // Forward dynamics inverts RNEA.
    let ddq_back = model.forward_dynamics(q, dq, &tau).expect("M is positive definite");
    assert!(close(&ddq_back, ddq, 1e-8, 1e-9), "forward dynamics inverts RNEA");
}

fn check_mass_matrix<const N: usize>(model: &Model<N>, q: &SVector<f64, N>) {
    let m = model.mass_matrix(q);
    assert!(close(&m, &m.transpose(), 1e-14, 0.0), "M symmetric");
    let cholesky = m.cholesky().expect("M positive definite");
    let pivots = cholesky.l().diagonal();
    assert!(pivots.min() > 1e-6, "M positive definite: Cholesky pivots {pivots}");
}

fn check_coriolis<const N: usize>(model: &Model<N>, q: &SVector<f64, N>, dq: &SVector<f64, N>) {
    let c = model.coriolis_matrix(q, dq);
    // Ṁ = dM/dq · q̇, exactly, by forward-mode dual numbers.
    let m_dot = eps(&model.mass_matrix(&dual(q, dq)));
    assert!(
        close(&m_dot, &(c + c.transpose()), 1e-10, 1e-12),
        "Ṁ = C + Cᵀ:\n{m_dot}\n{}",
        c + c.transpose()
    );
    // Christoffel: C = ½ (Ṁ + K − Kᵀ), K_ij = ∂(M(q) q̇)_i / ∂q_j, where
    // M(q) q̇ = RNEA(q, 0, q̇) − g(q); each column from one dual evaluation of RNEA.
    let zero = Dual::<N>::zeros();
    let dq_const: Dual<N> = dq.map(|x| Dual64::new(x, 0.0));
    let mut k = SMatrix::<f64, N, N>::zeros();
    for j in 0..N {
        let e = SVector::<f64, N>::from_fn(|i, _| if i == j { 1.0 } else { 0.0 });
        let qd = dual(q, &e);
        let mq = model.rnea(&qd, &zero, &dq_const) - model.rnea(&qd, &zero, &zero);
        k.set_column(j, &mq.map(|x| x.eps));
    }
    let christoffel = (m_dot + k - k.transpose()) * 0.5;
    assert!(
        close(&c, &christoffel, 1e-10, 1e-12),
        "C is the Christoffel matrix:\n{c}\n{christoffel}"
    );
}

fn check_jacobians<const N: usize>(model: &Model<N>, q: &SVector<f64, N>, dq: &SVector<f64, N>) {
    let frame = tcp(model);
    let (jac, jac_dot) = model.frame_jacobian_and_derivative(q, dq, frame);
    // Columns against central differences of forward kinematics.
    for j in 0..N {
        let e = SVector::<f64, N>::from_fn(|i, _| if i == j { 1.0 } else { 0.0 });
        let (lin, ang) = pose_rate_fd(model, q, &e);
        let fd = nalgebra::Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z);
        assert!(
            close(&jac.column(j).into_owned(), &fd, 1e-9, 1e-11),
            "J column {j}: {} vs {fd}",
            jac.column(j)
        );
    }
    // J̇ = dJ/dq · q̇: exactly by dual numbers, and by central differences of J along q̇.
    let jd = model.frame_jacobian(&dual(q, dq), frame);
    assert!(close(&re(&jd), &jac, 1e-15, 0.0));
    assert!(close(&eps(&jd), &jac_dot, 1e-10, 1e-12), "J̇ (dual) =\n{}\nJ̇ =\n{jac_dot}", eps(&jd));
    let h = 1e-3;
    let jat = |s: f64| model.frame_jacobian(&(q + dq * s), frame);
    let fd = (-jat(2.0 * h) + jat(h) * 8.0 - jat(-h) * 8.0 + jat(-2.0 * h)) / (12.0 * h);
    assert!(close(&fd, &jac_dot, 1e-9, 1e-11), "J̇ (differences) =\n{fd}\nJ̇ =\n{jac_dot}");
}

fn check_sweep<const N: usize>(model: &Model<N>, q: &SVector<f64, N>, dq: &SVector<f64, N>) {
    let frame = tcp(model);
    let mut ws = Workspace::<f64, N, 1>::new([frame]);
    model.sweep(q, dq, &mut ws);
    let (jac, jac_dot) = model.frame_jacobian_and_derivative(q, dq, frame);
    assert_eq!(ws.mass_matrix, model.mass_matrix(q));
    assert_eq!(ws.coriolis, model.coriolis_matrix(q, dq));
    assert_eq!(ws.gravity, model.gravity_torque(q));
    assert_eq!(ws.frames[0].jacobian, jac);
    assert_eq!(ws.frames[0].jacobian_dot, jac_dot);
    assert_eq!(ws.frames[0].pose, model.frame_pose(q, frame));
}

fn check_all<const N: usize>(model: &Model<N>, uq: &[f64; N], udq: &[f64; N], uddq: &[f64; N]) {
    let (q, dq) = state(model, uq, udq);
    let ddq = SVector::<f64, N>::from_fn(|k, _| 5.0 * uddq[k]);
    check_inverse_dynamics(model, &q, &dq, &ddq);
    check_mass_matrix(model, &q);
    check_coriolis(model, &q, &dq);
    check_jacobians(model, &q, &dq);
    check_sweep(model, &q, &dq);
}

fn unit<const N: usize>() -> impl Strategy<Value = [f64; N]> {
    proptest::array::uniform(-1.0f64..1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn lwr_algorithms_agree(uq in unit::<7>(), udq in unit::<7>(), uddq in unit::<7>()) {
        let mut model = lwr();
        check_all(&model, &uq, &udq, &uddq);
        model.set_armature([0.01; 7]).unwrap();
        check_all(&model, &uq, &udq, &uddq);
    }

    #[test]
    fn lwr_isir_algorithms_agree(uq in unit::<7>(), udq in unit::<7>(), uddq in unit::<7>()) {
        check_all(&lwr_isir(), &uq, &udq, &uddq);
    }

    #[test]
    fn planar6_algorithms_agree(uq in unit::<6>(), udq in unit::<6>(), uddq in unit::<6>()) {
        check_all(&planar6(), &uq, &udq, &uddq);
    }
}

/// The armature adds to the diagonal of `M` and to RNEA, and changes neither `C` nor `g`.
#[test]
fn armature_adds_reflected_inertia_only() {
    let bare = lwr();
    let mut geared = lwr();
    let a = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07];
    geared.set_armature(a).unwrap();
    let q = SVector::from(crate::common::Q0);
    let dq = SVector::from([0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2]);
    let ddq = SVector::from([1.0, -2.0, 0.5, 0.7, -1.5, 2.0, -0.3]);
    let diag = SMatrix::from_diagonal(&SVector::from(a));
    assert!(close(&(geared.mass_matrix(&q) - bare.mass_matrix(&q)), &diag, 1e-14, 0.0));
    assert_eq!(geared.coriolis_matrix(&q, &dq), bare.coriolis_matrix(&q, &dq));
    assert_eq!(geared.gravity_torque(&q), bare.gravity_torque(&q));
    let expected = bare.rnea(&q, &dq, &ddq) + diag * ddq;
    assert!(close(&geared.rnea(&q, &dq, &ddq), &expected, 1e-14, 1e-14));
    let err = geared.set_armature([0.01, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "armature of joint 'lwr_e1_joint' is -1 kg·m²; it must be finite and ≥ 0"
    );
    assert_eq!(geared.armature(), &a, "a refused armature changes nothing");
}

/// A point-mass payload at the tcp adds `J_vᵀ m (−g)` to the gravity torque: the payload's
/// weight mapped through the tcp Jacobian, an independent path to the same number.
#[test]
fn payload_weight_maps_through_the_tcp_jacobian() {
    let bare = lwr();
    let mut loaded = lwr();
    let frame = loaded.frame_id("tcp").unwrap();
    let payload =
        lwrd::model::Payload { mass: 1.7, com: Vector3::zeros(), inertia: SMatrix::zeros() };
    loaded.set_payload(Some((frame, payload))).unwrap();
    assert!((loaded.total_mass() - bare.total_mass() - 1.7).abs() < 1e-12);
    let q = SVector::from(crate::common::Q0);
    let jv = bare.frame_jacobian(&q, frame).fixed_rows::<3>(0).into_owned();
    let weight = Vector3::new(0.0, 0.0, 1.7 * 9.81);
    let expected = bare.gravity_torque(&q) + jv.transpose() * weight;
    assert!(close(&loaded.gravity_torque(&q), &expected, 1e-12, 1e-12));
    // Removing it restores the URDF body.
    loaded.set_payload(None).unwrap();
    assert_eq!(loaded.gravity_torque(&q), bare.gravity_torque(&q));
}

//! The controller against independent constructions, at random in-limit states of the LWR
//! (Table III hierarchy) and the planar robot (Table II hierarchy): the paper's own
//! decoupling (12)–(18) built the slow way, the structural properties of `control-law.md`
//! §8, time derivatives against central differences, the closed loop (34) through forward
//! dynamics, the regulation case, the γ terms and case 2.

use crate::common::{close, repo_path, state};
use lwrd::control::{Controller, Desired, Hierarchy, HierarchyConfig, Law};
use lwrd::model::{Model, ModelConfig};
use nalgebra::{DMatrix, SMatrix, SVector, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn load<const N: usize>(hierarchy: &str) -> (Model<N>, Hierarchy<N>) {
    let config = HierarchyConfig::load(&repo_path(hierarchy)).unwrap();
    let model: Model<N> =
        ModelConfig::load(config.model.as_ref().unwrap()).unwrap().build().unwrap();
    let h = Hierarchy::new(&config, &model).unwrap();
    (model, h)
}

fn lwr() -> (Model<7>, Hierarchy<7>) {
    load("config/hierarchy-lwr.toml")
}

fn planar() -> (Model<6>, Hierarchy<6>) {
    load("config/hierarchy-planar6-sim1.toml")
}

/// Desired values a little away from the current pose, with motion on every level.
fn moving_desired<const N: usize>(
    c: &mut Controller<N>,
    q: &SVector<f64, N>,
    u: &[f64; N],
) -> Desired<N> {
    let mut d = c.hold(q);
    for r in 0..N {
        d.x[r] += 0.05 * u[r];
        d.dx[r] = 0.3 * u[(r + 1) % N];
        d.ddx[r] = 1.5 * u[(r + 2) % N];
    }
    for o in d.orientation.iter_mut() {
        *o = UnitQuaternion::from_scaled_axis(Vector3::new(0.04 * u[0], -0.03 * u[1], 0.05 * u[2]))
            * *o;
    }
    d
}

fn to_d<const N: usize>(m: &SMatrix<f64, N, N>) -> DMatrix<f64> {
    DMatrix::from_fn(N, N, |i, j| m[(i, j)])
}

/// The paper's construction: N_i from dynamically consistent pseudo-inverses (12),
/// J̄_i = J_i N_iᵀ (13), Λ = J̄⁻ᵀ M J̄⁻¹ (16), B = J̄ A⁻¹ (18).
fn paper_decoupling<const N: usize>(
    h: &Hierarchy<N>,
    a: &SMatrix<f64, N, N>,
    m: &SMatrix<f64, N, N>,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (a, m) = (to_d(a), to_d(m));
    let m_inv = m.clone().try_inverse().unwrap();
    let mut jbar = DMatrix::zeros(N, N);
    for level in h.levels() {
        let (o, k) = (level.offset, level.dim());
        let ji = a.rows(o, k).into_owned();
        let ni = if o == 0 {
            DMatrix::identity(N, N)
        } else {
            let j = a.rows(0, o).into_owned();
            let inner = (&j * &m_inv * j.transpose()).try_inverse().unwrap();
            DMatrix::identity(N, N) - j.transpose() * inner * &j * &m_inv
        };
        jbar.rows_mut(o, k).copy_from(&(ji * ni.transpose()));
    }
    let jbar_inv = jbar.clone().try_inverse().unwrap();
    let lambda = jbar_inv.transpose() * &m * &jbar_inv;
    let b = &jbar * a.try_inverse().unwrap();
    (jbar, lambda, b)
}

fn check_structure<const N: usize>(
    model: &Model<N>,
    h: &Hierarchy<N>,
    uq: &[f64; N],
    udq: &[f64; N],
) {
    let (q, dq) = state(model, uq, udq);
    let mut c = Controller::new(model.clone(), h.clone(), Law::default());
    let desired = moving_desired(&mut c, &q, uq);
    c.step(&q, &dq, &desired, None);
    let d = &c.decoupling;
    assert!(c.output.well_conditioned);
    let level_of = h.level_of();
    // Against the paper's construction.
    let (jbar, lambda, b) = paper_decoupling(h, &d.a, &c.sweep().mass_matrix);
    let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).norm() / x.norm().max(1e-12);
    assert!(rel(&jbar, &to_d(&d.jbar)) < 1e-8, "J̄");
    assert!(rel(&lambda, &to_d(&d.lambda)) < 1e-8, "Λ");
    assert!(rel(&b, &to_d(&d.b)) < 1e-8, "B");
    for i in 0..N {
        for j in 0..N {
            let (li, lj) = (level_of[i], level_of[j]);
            // Λ block diagonal; B lower block triangular with identity diagonal blocks.
            if li != lj {
                assert!(lambda[(i, j)].abs() < 1e-8 * lambda.norm(), "Λ block diagonal");
            }
            if li < lj {
                assert_eq!(d.b[(i, j)], 0.0, "B above the diagonal blocks");
            }
            if li == lj {
                let expected = if i == j { 1.0 } else { 0.0 };
                assert!((d.b[(i, j)] - expected).abs() < 1e-12, "B diagonal blocks are I");
            }
            // μ_ij = −μ_jiᵀ off the diagonal blocks.
            if li != lj {
                let scale = d.mu.norm().max(1e-12);
                assert!((d.mu[(i, j)] + d.mu[(j, i)]).abs() < 1e-8 * scale, "μ_ij = −μ_jiᵀ");
            }
        }
    }
    // μ_ii + μ_iiᵀ = Λ̇_i, with Λ̇ by central differences along q̇.
    let lambda_at = |s: f64| {
        let mut c2 = Controller::new(model.clone(), h.clone(), Law::default());
        c2.step(&(q + dq * s), &dq, &desired, None);
        c2.decoupling.lambda
    };
    let step = 1e-5;
    let lambda_dot = (lambda_at(step) - lambda_at(-step)) / (2.0 * step);
    let mut mu_sym = d.mu + d.mu.transpose();
    h_keep(h, &mut mu_sym);
    assert!(close(&mu_sym, &lambda_dot, 1e-5, 1e-9), "μ_ii + μ_iiᵀ = Λ̇_i\n{mu_sym}\n{lambda_dot}");
    // Time derivatives against central differences along q̇.
    let at = |s: f64| {
        let mut c2 = Controller::new(model.clone(), h.clone(), Law::default());
        c2.step(&(q + dq * s), &dq, &desired, None);
        c2.decoupling
    };
    let (p, m) = (at(step), at(-step));
    assert!(close(&((p.b - m.b) / (2.0 * step)), &d.b_dot, 1e-5, 1e-9), "Ḃ");
    assert!(close(&((p.jbar - m.jbar) / (2.0 * step)), &d.jbar_dot, 1e-5, 1e-9), "J̄̇");
    assert!(close(&((p.a - m.a) / (2.0 * step)), &d.a_dot, 1e-5, 1e-9), "Ȧ");
    // Power conservation of τ_μ.
    let power = dq.dot(&c.output.tau_mu);
    assert!(power.abs() < 1e-10 * (1.0 + c.output.tau_mu.norm() * dq.norm()), "q̇ᵀ τ_μ = {power:e}");
}

/// `cond(G)` at `q`: the random-state tests stay inside the paper's singularity-free
/// workspace (Assumption 2), where round-off and difference quotients behave (infinite
/// where the singularity guard says singular).
fn conditioning<const N: usize>(model: &Model<N>, h: &Hierarchy<N>, u: &[f64; N]) -> f64 {
    let (q, _) = state(model, u, u);
    let mut c = Controller::new(model.clone(), h.clone(), Law::default());
    let desired = c.hold(&q);
    c.step(&q, &SVector::zeros(), &desired, None);
    if !c.output.well_conditioned {
        // Below the singularity guard's floor: no structure to check there.
        return f64::INFINITY;
    }
    let sv = to_d(&c.decoupling.g).singular_values();
    sv.max() / sv.min()
}

const MAX_CONDITION: f64 = 1e4;

fn h_keep<const N: usize>(h: &Hierarchy<N>, m: &mut SMatrix<f64, N, N>) {
    let level_of = h.level_of();
    for i in 0..N {
        for j in 0..N {
            if level_of[i] != level_of[j] {
                m[(i, j)] = 0.0;
            }
        }
    }
}

/// The closed loop of the hierarchical law through the model's own forward dynamics:
/// `Λ (B ẍ̃ + Ḃ ẋ̃) + blockdiag(μ) B ẋ̃ + D ẋ̃ + K x̃ = F_v^ext = J̄⁻ᵀ τ_ext` (27)+(32), which
/// is (34) stacked; and for feedback linearisation `ẍ̃ + D ẋ̃ + K x̃ = F_ẋ^ext` (60).
fn check_closed_loop<const N: usize>(
    model: &Model<N>,
    h: &Hierarchy<N>,
    uq: &[f64; N],
    udq: &[f64; N],
    gamma: bool,
) {
    let (q, dq) = state(model, uq, udq);
    let tau_ext = SVector::<f64, N>::from_fn(|k, _| 2.0 * uq[(k + 3) % N]);
    for law in [
        Law::Hierarchical { gamma, compensate_external: false },
        Law::FeedbackLinearisation { external_feedback: 1.0 },
    ] {
        let mut c = Controller::new(model.clone(), h.clone(), law);
        let desired = moving_desired(&mut c, &q, udq);
        let out = *c.step(&q, &dq, &desired, Some(&tau_ext));
        let d = c.decoupling;
        let ddq = model.forward_dynamics(&q, &dq, &(out.tau + tau_ext)).unwrap();
        let ddx = d.a * ddq + d.a_dot * dq;
        let (e, de, dde) = (out.error, out.velocity_error, ddx - desired.ddx);
        let k = h.stiffness();
        // Round-off grows with the conditioning of the task set near singularities.
        let sv = to_d(&d.g).singular_values();
        let rel = 1e-12 * (sv.max() / sv.min()).max(1e4);
        match law {
            Law::Hierarchical { .. } => {
                let mut mu_d = d.mu;
                h_keep(h, &mut mu_d);
                let lhs = if gamma {
                    d.lambda * (d.b * dde + d.b_dot * de)
                        + mu_d * d.b * de
                        + out.damping * de
                        + k * e
                } else {
                    // Without γ the higher levels' desired motion acts on the lower ones:
                    // the residual is the γ term of the measured motion.
                    let dx = out.dx;
                    d.lambda * (d.b * ddx + d.b_dot * dx - desired.ddx)
                        + mu_d * (d.b * dx - desired.dx)
                        + out.damping * de
                        + k * e
                };
                let rhs = d.jbar_inverse.transpose() * tau_ext;
                assert!(
                    close(&lhs, &rhs, rel, 1e-8),
                    "closed loop (34), tolerance {rel:e}:\n{lhs}\n{rhs}"
                );
            }
            Law::FeedbackLinearisation { .. } => {
                let f_ext = (d.jbar_inverse * d.b).transpose() * tau_ext;
                let lhs = dde + out.damping * de + k * e;
                assert!(
                    close(&lhs, &f_ext, rel, 1e-8),
                    "closed loop (60), tolerance {rel:e}:\n{lhs}\n{f_ext}"
                );
            }
        }
    }
}

/// Zero desired velocity and acceleration: the law is the regulation controller [24],
/// `τ = g + τ_μ + J̄ᵀ (−D ẋ − K x̃)`, with or without γ.
fn check_regulation<const N: usize>(
    model: &Model<N>,
    h: &Hierarchy<N>,
    uq: &[f64; N],
    udq: &[f64; N],
) {
    let (q, dq) = state(model, uq, udq);
    let mut with = Controller::new(
        model.clone(),
        h.clone(),
        Law::Hierarchical { gamma: true, compensate_external: false },
    );
    let mut without = Controller::new(
        model.clone(),
        h.clone(),
        Law::Hierarchical { gamma: false, compensate_external: false },
    );
    let mut desired = moving_desired(&mut with, &q, uq);
    desired.dx = SVector::zeros();
    desired.ddx = SVector::zeros();
    let out = *with.step(&q, &dq, &desired, None);
    let d = with.decoupling;
    let regulation = with.sweep().gravity
        + out.tau_mu
        + d.jbar.transpose() * (-(out.damping * out.dx) - h.stiffness() * out.error);
    assert!(close(&out.tau, &regulation, 1e-12, 1e-12));
    let out2 = *without.step(&q, &dq, &desired, None);
    assert!(close(&out.tau, &out2.tau, 1e-12, 1e-12), "γ changes nothing at rest targets");
}

/// γ only feeds the higher levels forward: level 1's task force is identical without it.
fn check_gamma_level_one<const N: usize>(
    model: &Model<N>,
    h: &Hierarchy<N>,
    uq: &[f64; N],
    udq: &[f64; N],
) {
    let (q, dq) = state(model, uq, udq);
    let mut with = Controller::new(
        model.clone(),
        h.clone(),
        Law::Hierarchical { gamma: true, compensate_external: false },
    );
    let mut without = Controller::new(
        model.clone(),
        h.clone(),
        Law::Hierarchical { gamma: false, compensate_external: false },
    );
    let desired = moving_desired(&mut with, &q, uq);
    let f1 = with.step(&q, &dq, &desired, None).force;
    let f2 = without.step(&q, &dq, &desired, None).force;
    let m1 = h.levels()[0].dim();
    for r in 0..m1 {
        assert_eq!(f1[r], f2[r], "level 1 force row {r}");
    }
    assert!((f1 - f2).norm() > 1e-9, "γ acts on the lower levels");
}

/// Case 2 subtracts Σ_{j>i} E_ij F_ẋj^ext, with E = B⁻ᵀ built the slow way.
fn check_case_two<const N: usize>(
    model: &Model<N>,
    h: &Hierarchy<N>,
    uq: &[f64; N],
    udq: &[f64; N],
) {
    let (q, dq) = state(model, uq, udq);
    let tau_ext = SVector::<f64, N>::from_fn(|k, _| 3.0 * udq[(k + 1) % N]);
    let mut one = Controller::new(
        model.clone(),
        h.clone(),
        Law::Hierarchical { gamma: true, compensate_external: false },
    );
    let mut two = Controller::new(
        model.clone(),
        h.clone(),
        Law::Hierarchical { gamma: true, compensate_external: true },
    );
    let desired = moving_desired(&mut one, &q, uq);
    let f1 = one.step(&q, &dq, &desired, Some(&tau_ext)).force;
    let f2 = two.step(&q, &dq, &desired, Some(&tau_ext)).force;
    let d = two.decoupling;
    let e = to_d(&d.b).try_inverse().unwrap().transpose();
    let f_ext = to_d(&d.a).transpose().try_inverse().unwrap()
        * DMatrix::from_column_slice(N, 1, tau_ext.as_slice());
    let level_of = h.level_of();
    for i in 0..N {
        let mut compensation = 0.0;
        for j in 0..N {
            if level_of[j] > level_of[i] {
                compensation += e[(i, j)] * f_ext[j];
            }
        }
        assert!(
            (f1[i] - f2[i] - compensation).abs() < 1e-8 * (1.0 + compensation.abs()),
            "case 2 row {i}"
        );
    }
}

fn unit<const N: usize>() -> impl Strategy<Value = [f64; N]> {
    proptest::array::uniform(-1.0f64..1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn lwr_decoupling_structure(uq in unit::<7>(), udq in unit::<7>()) {
        let (m, h) = lwr();
        prop_assume!(conditioning(&m, &h, &uq) < MAX_CONDITION);
        check_structure(&m, &h, &uq, &udq);
    }

    #[test]
    fn planar6_decoupling_structure(uq in unit::<6>(), udq in unit::<6>()) {
        let (m, h) = planar();
        prop_assume!(conditioning(&m, &h, &uq) < MAX_CONDITION);
        check_structure(&m, &h, &uq, &udq);
    }

    #[test]
    fn lwr_closed_loop(uq in unit::<7>(), udq in unit::<7>()) {
        let (m, h) = lwr();
        prop_assume!(conditioning(&m, &h, &uq) < MAX_CONDITION);
        check_closed_loop(&m, &h, &uq, &udq, true);
        check_closed_loop(&m, &h, &uq, &udq, false);
    }

    #[test]
    fn planar6_closed_loop(uq in unit::<6>(), udq in unit::<6>()) {
        let (m, h) = planar();
        prop_assume!(conditioning(&m, &h, &uq) < MAX_CONDITION);
        check_closed_loop(&m, &h, &uq, &udq, true);
    }

    #[test]
    fn regulation_gamma_and_case_two(uq in unit::<7>(), udq in unit::<7>(), up in unit::<6>(), udp in unit::<6>()) {
        let (m, h) = lwr();
        prop_assume!(conditioning(&m, &h, &uq) < MAX_CONDITION);
        check_regulation(&m, &h, &uq, &udq);
        check_gamma_level_one(&m, &h, &uq, &udq);
        check_case_two(&m, &h, &uq, &udq);
        let (m, h) = planar();
        prop_assume!(conditioning(&m, &h, &up) < MAX_CONDITION);
        check_regulation(&m, &h, &up, &udp);
        check_gamma_level_one(&m, &h, &up, &udp);
        check_case_two(&m, &h, &up, &udp);
    }

    /// `q̇ᵀ τ_μ = 0` also when the controller's model is wrong: the ISIR parameters, or the
    /// Gaz set with its mass-matrix diagonal scaled (armature changed by ±50 %).
    #[test]
    fn tau_mu_conserves_power_with_a_wrong_model(uq in unit::<7>(), udq in unit::<7>()) {
        let (plant, h) = lwr();
        prop_assume!(conditioning(&plant, &h, &uq) < MAX_CONDITION);
        let (q, dq) = state(&plant, &uq, &udq);
        let isir: Model<7> = ModelConfig::load(&repo_path("config/model-lwr-isir.toml")).unwrap().build().unwrap();
        let mut scaled = plant.clone();
        scaled.set_armature([0.005, 0.015, 0.005, 0.015, 0.005, 0.015, 0.005]).unwrap();
        for model in [isir, scaled] {
            let mut c = Controller::new(model, h.clone(), Law::default());
            let desired = moving_desired(&mut c, &q, &uq);
            let out = c.step(&q, &dq, &desired, None);
            let power = dq.dot(&out.tau_mu);
            prop_assert!(power.abs() < 1e-10 * (1.0 + out.tau_mu.norm() * dq.norm()), "q̇ᵀ τ_μ = {power:e}");
        }
    }
}

/// Level energies (41) against their definition, and the damping-ratio design reducing to
/// `2 ξ √(k λ)` on a scalar level.
/// The start poses of the paper are well inside the singularity-free workspace.
#[test]
fn start_poses_are_well_conditioned() {
    let (m, h) = lwr();
    let q0 = SVector::from(crate::common::Q0);
    let u: [f64; 7] = std::array::from_fn(|k| {
        let l = &m.joints()[k].limits;
        (q0[k] - 0.5 * (l.lower + l.upper)) / (0.95 * 0.5 * (l.upper - l.lower))
    });
    let c = conditioning(&m, &h, &u);
    assert!(c < 1e3, "cond(G) at q0 = {c}");
}

#[test]
fn energies_and_damping_design() {
    let (model, h) = lwr();
    let q = SVector::from(crate::common::Q0);
    let dq = SVector::from([0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2]);
    let mut c = Controller::new(model, h.clone(), Law::default());
    let desired = moving_desired(&mut c, &q, &[0.5, -0.3, 0.8, 0.2, -0.6, 0.4, 1.0]);
    let out = *c.step(&q, &dq, &desired, None);
    let d = c.decoupling;
    for (i, level) in h.levels().iter().enumerate() {
        let (o, m) = (level.offset, level.dim());
        let e = out.error.rows(o, m);
        let de = out.velocity_error.rows(o, m);
        let k = h.stiffness().view((o, o), (m, m));
        let l = d.lambda.view((o, o), (m, m));
        let v = 0.5 * (e.transpose() * k * e)[0] + 0.5 * (de.transpose() * l * de)[0];
        assert!((out.energy[i] - v).abs() < 1e-12 * (1.0 + v), "V_{i}");
        assert!(out.min_pivot[i] > 0.0);
    }
    // Level 3 is the joint level with constant damping 30; levels 1-2 use ξ = 0.7:
    // D = Λ^½ Ξ K^½ + K^½ Ξ Λ^½ is symmetric positive definite, and with K = k I it is
    // 2 ξ √k Λ^½.
    let dd = out.damping;
    assert_eq!(dd[(6, 6)], 30.0);
    let l1 = d.lambda.fixed_view::<3, 3>(0, 0).into_owned();
    let eig = l1.symmetric_eigen();
    let sqrt_l = eig.eigenvectors
        * SMatrix::<f64, 3, 3>::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
        * eig.eigenvectors.transpose();
    let expected = sqrt_l * (2.0 * 0.7 * 1500f64.sqrt());
    assert!(close(&dd.fixed_view::<3, 3>(0, 0).into_owned(), &expected, 1e-10, 0.0));
}

/// A mass-diagonal offset in the controller is the same as more armature in its model, and
/// a Coriolis scale of 1 changes nothing: two independent paths to the same torque.
#[test]
fn model_mismatch_matches_a_changed_model() {
    let (model, h) = lwr();
    let q = SVector::from(crate::common::Q0);
    let dq = SVector::from([0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2]);
    let offset = SVector::from([0.02, 0.01, 0.03, 0.0, 0.005, 0.001, 0.002]);
    let mut distorted = Controller::new(model.clone(), h.clone(), Law::default());
    distorted.set_mismatch(lwrd::control::ModelMismatch {
        mass_diagonal_offset: offset,
        ..Default::default()
    });
    let mut heavier = model.clone();
    let armature: [f64; 7] = std::array::from_fn(|k| model.armature()[k] + offset[k]);
    heavier.set_armature(armature).unwrap();
    let mut reference = Controller::new(heavier, h.clone(), Law::default());
    let desired = moving_desired(&mut reference, &q, &[0.5, -0.3, 0.8, 0.2, -0.6, 0.4, 1.0]);
    let a = distorted.step(&q, &dq, &desired, None).tau;
    let b = reference.step(&q, &dq, &desired, None).tau;
    assert!(close(&a, &b, 1e-12, 1e-12), "{a}\n{b}");
    // Scaling C changes τ, and only through the velocity-dependent terms.
    let mut scaled = Controller::new(model.clone(), h.clone(), Law::default());
    scaled.set_mismatch(lwrd::control::ModelMismatch { coriolis_scale: 0.7, ..Default::default() });
    let c = scaled.step(&q, &dq, &desired, None).tau;
    let at_rest = scaled.step(&q, &SVector::zeros(), &desired, None).tau;
    let mut plain = Controller::new(model, h, Law::default());
    let d = plain.step(&q, &dq, &desired, None).tau;
    assert!((c - d).norm() > 1e-6);
    assert!(close(&at_rest, &plain.step(&q, &SVector::zeros(), &desired, None).tau, 1e-12, 1e-12));
}

/// Feedback linearisation does not compute the decoupling's rates (`Ḃ`, `J̄̇`, `μ`), but its
/// evaluation report has them: the same, to the bit, as the hierarchical law's at the same
/// state, and as a fresh `update_rates`.
#[test]
fn a_feedback_linearisation_report_has_the_rates() {
    use lwrd::control::ControlEvaluation;
    let (model, h) = lwr();
    let (q, dq) = state(
        &model,
        &[0.3, -0.2, 0.5, 0.1, -0.4, 0.6, -0.1],
        &[0.2, 0.4, -0.3, 0.1, 0.5, -0.6, 0.3],
    );
    let fl = Law::FeedbackLinearisation { external_feedback: 0.0 };
    let reports = [Law::default(), fl].map(|law| {
        let mut c = Controller::new(model.clone(), h.clone(), law);
        let desired = moving_desired(&mut c, &q, &[0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7]);
        ControlEvaluation::new(&mut c, &q, &dq, &desired, None)
    });
    let [hierarchical, fl] = &reports;
    assert!(fl.law.starts_with("feedback"), "{}", fl.law);
    for (name, a, b) in [
        ("Ḃ", &hierarchical.b_dot, &fl.b_dot),
        ("J̄̇", &hierarchical.jbar_dot, &fl.jbar_dot),
        ("μ", &hierarchical.mu, &fl.mu),
    ] {
        assert_eq!(a, b, "{name}");
        assert!(a.iter().flatten().any(|x| *x != 0.0), "{name} is not all zero");
    }
}

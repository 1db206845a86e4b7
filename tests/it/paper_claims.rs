//! The paper's simulations and experiments, short versions, and what the paper claims about
//! them, each with a stated margin; plus the closed-loop properties every later test leans
//! on: convergence, the strict hierarchy (level 1 unaffected by γ), case 2's static
//! equilibrium, and the plant integrator's order inside the closed loop.

use crate::common::repo_path;
use lwrd::paper::{self, Report, Setup};
use lwrd::sim::{Load, ScheduledLoad};
use nalgebra::{SVector, Vector3};

fn setup() -> Setup {
    Setup::new(&repo_path("config")).expect("the shipped configuration loads")
}

fn level<'a>(report: &'a Report, run: &str, level: usize) -> &'a paper::LevelSummary {
    &report.summary(run).unwrap_or_else(|| panic!("no run '{run}'")).levels[level]
}

/// Simulation #1, 6 s: from the initial errors both controllers converge onto the moving
/// references on every level (the final error is below a tenth of the largest, or below
/// 0.1 mm / 0.1 mrad on a level that started on its reference).
#[test]
fn sim1_converges_on_every_level() {
    let report = Report::simulate("sim1", paper::sim1(&setup(), 6.0).unwrap()).unwrap();
    for run in report.summaries() {
        for l in &run.levels {
            assert!(
                l.final_error < (0.1 * l.max_error).max(1e-4),
                "{} / {}: final {:e}, max {:e}",
                run.label,
                l.name,
                l.final_error,
                l.max_error
            );
        }
    }
}

/// Simulation #2, 4 s: with the model errors and friction, the proposed controller's
/// maximum errors on levels 2 and 5 are below feedback linearisation's (the paper: "large
/// errors … particularly on the levels 2 and 5"); margin: at least 3× lower.
#[test]
fn sim2_proposed_beats_feedback_linearisation_on_levels_2_and_5() {
    let report = Report::simulate("sim2", paper::sim2(&setup(), 4.0).unwrap()).unwrap();
    for i in [1, 4] {
        let proposed = level(&report, "proposed", i).max_error;
        let fl = level(&report, "feedback linearisation", i).max_error;
        assert!(
            3.0 * proposed < fl,
            "level {}: proposed {proposed:e}, feedback linearisation {fl:e}",
            i + 1
        );
    }
}

/// Simulation #3 in full (10 s): feedback linearisation without force feedback reaches peak
/// energies on the levels no disturbance acts on directly (2: TCP orientation, 5: joint 4)
/// at least ten times the proposed controller's (case 1) (the paper's Fig. 16: orders of
/// magnitude); with full feedback its peak energy stays below 3 J, with 95 % it is at least
/// twice that (the paper: "about 13 J instead of less than 3 J").
#[test]
fn sim3_energies_of_undisturbed_levels() {
    let report = Report::simulate("sim3", paper::sim3(&setup(), 10.0).unwrap()).unwrap();
    for i in [1, 4] {
        let proposed = level(&report, "proposed, case 1", i).peak_energy;
        let fl = level(&report, "feedback linearisation, no feedback", i).peak_energy;
        assert!(
            fl >= 10.0 * proposed,
            "level {}: FL without feedback {fl:e} J, proposed {proposed:e} J",
            i + 1
        );
    }
    let peak = |run: &str| (0..5).map(|i| level(&report, run, i).peak_energy).fold(0.0, f64::max);
    let (full, partial) = (peak("feedback linearisation"), peak("feedback linearisation, 95 %"));
    assert!(full < 3.0, "FL with full feedback: {full} J");
    assert!(partial > 2.0 * full, "FL with 95 %: {partial} J, full: {full} J");
}

/// Experiment #1 in full (12 s): the γ terms lower the maximum errors on levels 2 and 3 (at
/// least 1.5×) and leave level 1 unchanged (within 1 % of its maximum error).
#[test]
fn lwr_exp1_gamma_helps_the_lower_levels_only() {
    let report =
        Report::simulate("lwr-exp1", paper::lwr_exp1(&setup(), false, 12.0).unwrap()).unwrap();
    for i in [1, 2] {
        let with = level(&report, "with γ", i).max_error;
        let without = level(&report, "without γ", i).max_error;
        assert!(1.5 * with < without, "level {}: with γ {with:e}, without {without:e}", i + 1);
    }
    let with = &report.outcomes[0].trace.error[0];
    let without = &report.outcomes[1].trace.error[0];
    let max = with.iter().copied().fold(0.0, f64::max);
    let diff = with.iter().zip(without).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(diff <= 0.01 * max, "level 1 differs by {diff:e} (max error {max:e})");
}

/// Experiment #2 as the paper ran it, moving: every run follows experiment #1's motion at
/// half its speed, and while the TCP wrench acts (1–3 s) it, not the motion, makes level 1's
/// energy (case 1's peak at least ten times the undisturbed run's). A speed above 1 or not a
/// number is refused.
#[test]
fn lwr_exp2_moves_slowly_and_the_disturbance_dominates() {
    let setup = setup();
    let runs = paper::lwr_exp2(&setup, false, 3.5, paper::LWR_EXP2_SPEED).unwrap();
    let labels: Vec<&str> = runs.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(labels, ["case 1", "case 2", "case 1 undisturbed"]);
    for r in &runs {
        let moved = r.trajectory.at(2.0).x[0] - r.trajectory.base.x[0];
        // 0.10 m · sin(2π · 2 s / 10 s)
        assert!((moved - 0.1 * (0.4 * std::f64::consts::PI).sin()).abs() < 1e-12, "{moved}");
    }
    let report = Report::simulate("lwr-exp2", runs).unwrap();
    let window = &report.window_peaks()[0];
    assert_eq!((window.start, window.end), (1.0, 3.0));
    let peak = |label: &str| &window.peak_energy.iter().find(|(l, _)| l == label).unwrap().1;
    let (disturbed, undisturbed) = (peak("case 1")[0], peak("case 1 undisturbed")[0]);
    assert!(
        undisturbed > 0.0 && disturbed > 10.0 * undisturbed,
        "level 1 peak {disturbed:e} J disturbed, {undisturbed:e} J undisturbed"
    );
    for bad in [1.5, -0.1, f64::NAN] {
        let e = paper::lwr_exp2(&setup, false, 3.5, bad).expect_err("refused").to_string();
        assert!(e.contains("speed") && e.contains("0..=1"), "{e}");
    }
}

/// The strict hierarchy in the closed loop with the true velocities: level 1's error trace
/// is the same with and without γ to the step's round-off, while level 2's differs.
#[test]
fn level_one_trace_does_not_see_gamma() {
    let mut runs = paper::lwr_exp1(&setup(), false, 3.0).unwrap();
    for r in &mut runs {
        r.measurement = paper::Measurement::Ideal;
    }
    let report = Report::simulate("lwr-exp1", runs).unwrap();
    let (a, b) = (&report.outcomes[0].trace, &report.outcomes[1].trace);
    let level1 = a.error[0].iter().zip(&b.error[0]).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let level2 = a.error[1].iter().zip(&b.error[1]).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(level1 < 1e-3 * level2, "level 1 differs by {level1:e}, level 2 by {level2:e}");
}

/// Case 2 under constant external forces settles where every level's spring balances its
/// own external force, `K_i x̃_i = F_ẋi^ext` with `F_ẋ^ext = A⁻ᵀ τ_ext` (the paper's
/// Table I: no cross-coupling of constant forces); case 1 does not.
#[test]
fn case_two_settles_at_the_static_balance() {
    let setup = setup();
    let tcp = setup.planar_model().unwrap().frame_id("tcp").unwrap();
    let loads = [
        ScheduledLoad::always(Load::Wrench {
            frame: tcp,
            force: Vector3::new(8.0, -6.0, 0.0),
            torque: Vector3::new(0.0, 0.0, 1.5),
        }),
        ScheduledLoad::always(Load::JointTorque { joint: 2, torque: 4.0 }),
        ScheduledLoad::always(Load::JointTorque { joint: 0, torque: 10.0 }),
    ];
    let mut residuals = Vec::new();
    for case2 in [true, false] {
        let mut runs = paper::sim3(&setup, 8.0).unwrap();
        let mut run = runs.remove(if case2 { 1 } else { 0 });
        run.trajectory.rows = [paper::Profile::Hold; 6];
        run.plant.clear_loads();
        for l in &loads {
            run.plant.add_load(*l).unwrap();
        }
        let mut controller = run.controller.clone();
        let plant_model = run.plant.model().clone();
        let outcome = run.simulate().unwrap();
        let q = SVector::<f64, 6>::from_iterator(outcome.trace.q.last().unwrap().iter().copied());
        // The static balance at the final pose.
        let desired = paper::planar_trajectory(&mut controller).at(0.0);
        controller.step(&q, &SVector::zeros(), &desired, None);
        let a = controller.decoupling.a;
        let mut plant = lwrd::sim::Plant::new(plant_model, q, SVector::zeros()).unwrap();
        for l in &loads {
            plant.add_load(*l).unwrap();
        }
        let tau_ext = plant.external_torque(0.0, &q);
        let f_ext = a.transpose().try_inverse().unwrap() * tau_ext;
        let spring = controller.hierarchy().stiffness() * controller.output.error;
        residuals.push((spring - f_ext).norm() / f_ext.norm());
    }
    assert!(residuals[0] < 1e-3, "case 2: |K x̃ − F_ext| / |F_ext| = {:e}", residuals[0]);
    assert!(residuals[1] > 1e-2, "case 1 cross-couples: {:e}", residuals[1]);
}

/// The plant integrator inside the closed loop: halving the RK4 step of simulation #1's
/// plant (the controller's period fixed) shrinks the change of the final state by about 16.
#[test]
fn plant_integration_converges_at_fourth_order() {
    let mut finals = Vec::new();
    for substeps in [1, 2, 4, 8] {
        let mut s = setup();
        s.substeps = substeps;
        let runs = paper::sim1(&s, 2.0).unwrap();
        let run = runs.into_iter().next().unwrap();
        let outcome = run.simulate().unwrap();
        finals.push(SVector::<f64, 6>::from_iterator(
            outcome.trace.q.last().unwrap().iter().copied(),
        ));
    }
    let d1 = (finals[0] - finals[1]).norm();
    let d2 = (finals[1] - finals[2]).norm();
    let d3 = (finals[2] - finals[3]).norm();
    let order1 = (d1 / d2).log2();
    let order2 = (d2 / d3).log2();
    assert!(
        (3.0..5.5).contains(&order2),
        "observed orders {order1:.2}, {order2:.2} ({d1:e}, {d2:e}, {d3:e})"
    );
}

/// A small Monte Carlo study runs, is deterministic for a seed, and reproduces Fig. 13's
/// ordering on average (the proposed controller's mean error lower on levels 2 and 5).
#[test]
fn montecarlo_small() {
    let setup = setup();
    let plan = paper::MonteCarloPlan { draws: 6, seed: 7, duration: 2.0 };
    let a = paper::montecarlo(&setup, plan, None, false).unwrap().report().unwrap();
    let b = paper::montecarlo(&setup, plan, None, false).unwrap().report().unwrap();
    assert_eq!(a.runs, b.runs, "same seed, same runs");
    let (proposed, fl) = (&a.controllers[0], &a.controllers[1]);
    assert_eq!(proposed.label, "proposed");
    for i in [1, 4] {
        assert!(proposed.average_error[i] < fl.average_error[i], "level {}", i + 1);
    }
    let (m1, _) = paper::montecarlo_draw(&setup, 7, 0).unwrap();
    let (m2, _) = paper::montecarlo_draw(&setup, 7, 1).unwrap();
    assert_ne!(m1, m2, "draws differ");
    assert!(m1.mass_diagonal_offset.iter().all(|d| *d >= 0.0));
}

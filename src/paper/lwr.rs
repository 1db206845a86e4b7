//! Section VII of the paper in simulation on the LWR IV+ (`models/kuka_lwr4plus.urdf`, Table
//! III gains), from q0 = (−0.7, −0.554, 0.22, 1.45, −0.24, −1.1, 0.4) rad, measured as the
//! robot reports it (f32 positions, velocity from differences) at 1 kHz.
//!
//! - **Experiment #1** (Figs. 18, 19): a synchronised translation of the TCP in X, Y and Z
//!   (amplitudes 0.10, 0.10, 0.08 m, one 5 s period, in phase), the orientation held, and
//!   joint 1 swinging by 23° (0.4 rad, same period) — all ramped in over 1 s and out by
//!   10 s, then held to 12 s; with and without the γ terms.
//! - **Experiment #2** (Fig. 20): disturbances while experiment #1's motion runs slower (the
//!   paper: "the desired trajectories from experiment #1 are applied with smaller
//!   velocities"; it does not say how much): at [`EXP2_SPEED`] of its speed by default, the
//!   periods `5 s / speed`, ramped in over 1 s and running to the end; speed 0 holds q0.
//!   89 N (horizontal, +y) plus 5 N·m (about z) at the TCP from 1 s to 3 s, 27 N·m on
//!   joint 1 from 5 s to 7 s, both from 9 s to 11 s; case 1 and case 2, and, when moving,
//!   case 1 undisturbed (the motion's own energies, against which the disturbances' read).
//!
//! With `mismatch`, the controller uses the ISIR parameter set (`config/model-lwr-isir.toml`)
//! while the plant keeps the Gaz set.

use super::run::{Measurement, Run};
use super::trajectory::{Profile, Trajectory};
use super::{PaperError, Setup};
use crate::control::Law;
use crate::model::LWR_Q0 as Q0;
use crate::sim::{Load, Plant, ScheduledLoad};
use nalgebra::{SVector, Vector3};

fn run(
    setup: &Setup,
    label: &str,
    law: Law,
    mismatch: bool,
    duration: f64,
) -> Result<Run<7>, PaperError> {
    let controller_model = if mismatch { "model-lwr-isir.toml" } else { "model-lwr.toml" };
    let controller = setup.lwr_controller(controller_model, law)?;
    let mut plant =
        Plant::new(setup.lwr_model("model-lwr.toml")?, SVector::from(Q0), SVector::zeros())?;
    plant.set_substeps(setup.substeps);
    let mut run = Run {
        label: label.to_owned(),
        trajectory: Trajectory { base: Default::default(), rows: [Profile::Hold; 7] },
        controller,
        plant,
        duration,
        period: setup.lwr_period,
        measurement: Measurement::Robot { cutoff_hz: setup.velocity_cutoff_hz, noise_std: 0.0 },
        external_estimate_gain: 1.0,
        record: true,
        drive: None,
        delay: 0,
    };
    run.trajectory.base = run.controller.hold(&SVector::from(Q0));
    if setup.flexible {
        let nominal = super::robustness::Point::NOMINAL;
        let (plant, drive) = super::robustness::flexible_robot(setup, &nominal, run.period)?;
        run.plant = plant;
        run.drive = Some(drive);
    }
    Ok(run)
}

/// Experiment #1's motion (module docs) at `speed` times its speed: the same amplitudes,
/// the period `5 s / speed`, ramped in over 1 s and out by `end` \[s\] (`f64::INFINITY`:
/// never).
fn exp1_rows(speed: f64, end: f64) -> [Profile; 7] {
    let period = 5.0 / speed;
    let sine = |amplitude: f64| Profile::Sine { amplitude, period, phase: 0.0, ramp: 1.0, end };
    [sine(0.10), sine(0.10), sine(0.08), Profile::Hold, Profile::Hold, Profile::Hold, sine(0.4)]
}

/// Experiment #1: the motion of the module docs, with and without γ.
///
/// # Errors
/// If a configuration file does not load.
pub fn exp1(setup: &Setup, mismatch: bool, duration: f64) -> Result<Vec<Run<7>>, PaperError> {
    let rows = exp1_rows(1.0, 10.0);
    let mut runs = vec![
        run(
            setup,
            "with γ",
            Law::Hierarchical { gamma: true, compensate_external: false },
            mismatch,
            duration,
        )?,
        run(
            setup,
            "without γ",
            Law::Hierarchical { gamma: false, compensate_external: false },
            mismatch,
            duration,
        )?,
    ];
    for r in &mut runs {
        r.trajectory.rows = rows;
    }
    Ok(runs)
}

/// The disturbances of experiment #2 (module docs).
pub fn exp2_loads(setup: &Setup) -> Result<Vec<ScheduledLoad>, PaperError> {
    let tcp = setup.lwr_model("model-lwr.toml")?.frame_id("tcp")?;
    let wrench = Load::Wrench {
        frame: tcp,
        force: Vector3::new(0.0, 89.0, 0.0),
        torque: Vector3::new(0.0, 0.0, 5.0),
    };
    let joint = Load::JointTorque { joint: 0, torque: 27.0 };
    Ok(vec![
        ScheduledLoad::new(1.0, 3.0, wrench),
        ScheduledLoad::new(5.0, 7.0, joint),
        ScheduledLoad::new(9.0, 11.0, wrench),
        ScheduledLoad::new(9.0, 11.0, joint),
    ])
}

/// Experiment #2's default speed: half of experiment #1's (periods of 10 s; the TCP at up to
/// 0.1 m/s instead of 0.2 m/s, joint 1 at 0.25 rad/s instead of 0.5).
pub const EXP2_SPEED: f64 = 0.5;

/// Experiment #2: the disturbances while experiment #1's motion runs at `speed` (0..=1) of
/// its speed (0: holding q0); case 1 and case 2, and when moving case 1 without the
/// disturbances.
///
/// # Errors
/// [`PaperError::Usage`] for a speed outside 0..=1; if a configuration file does not load.
pub fn exp2(
    setup: &Setup,
    mismatch: bool,
    duration: f64,
    speed: f64,
) -> Result<Vec<Run<7>>, PaperError> {
    if !(0.0..=1.0).contains(&speed) {
        return Err(PaperError::Usage(format!(
            "experiment #2's speed {speed}: must be in 0..=1 (a fraction of experiment #1's)"
        )));
    }
    let mut runs = vec![
        run(
            setup,
            "case 1",
            Law::Hierarchical { gamma: true, compensate_external: false },
            mismatch,
            duration,
        )?,
        run(
            setup,
            "case 2",
            Law::Hierarchical { gamma: true, compensate_external: true },
            mismatch,
            duration,
        )?,
    ];
    let loads = exp2_loads(setup)?;
    for r in &mut runs {
        for l in &loads {
            r.plant.add_load(*l)?;
        }
    }
    if speed > 0.0 {
        runs.push(run(
            setup,
            "case 1 undisturbed",
            Law::Hierarchical { gamma: true, compensate_external: false },
            mismatch,
            duration,
        )?);
        for r in &mut runs {
            r.trajectory.rows = exp1_rows(speed, f64::INFINITY);
        }
    }
    Ok(runs)
}

//! The flexible robot's closed loop, linearised at rest, on a simulated plant: whether the
//! law, sampled at the control period, stays stable on the plant's elastic joints behind
//! the KRC's joint-torque loop.
//!
//! The linearisation is the controller's ([`crate::control::flexible_margin`], the same one
//! the daemon's flexible gain check, [`crate::control::FlexibleCheck`], runs over the range
//! of the joints' parameters); this is it on a [`Plant`]'s robot and joints.

use super::SimError;
use super::plant::Plant;
use crate::control::{ControlError, Controller};
use crate::model::TorqueController;
use nalgebra::SVector;

pub use crate::control::{FlexibleLoop, FlexibleMargin};

/// The check at rest at `q`: `plant`'s robot (its true model and elastic joints) behind
/// `torque_loop`, with `controller` sampled as `sampling` says.
///
/// # Errors
/// [`SimError::NotElastic`] for a plant with rigid joints; [`SimError::BadLinearisation`]
/// for a period, ticks, delay or cutoff out of range, a robot mass matrix that is not
/// positive definite, or a law whose torque is not finite about `q`.
pub fn flexible_margin<const N: usize>(
    plant: &Plant<N>,
    torque_loop: &TorqueController<N>,
    controller: &Controller<N>,
    sampling: &FlexibleLoop,
    q: &SVector<f64, N>,
) -> Result<FlexibleMargin, SimError> {
    let joints = plant.elastic().ok_or(SimError::NotElastic)?;
    crate::control::flexible_margin(plant.model(), joints, torque_loop, controller, sampling, q)
        .map_err(|e| match e {
            ControlError::Linearisation { reason } => SimError::BadLinearisation { reason },
            ControlError::Elastic(e) => SimError::Elastic(e),
            _ => SimError::BadLinearisation { reason: "the loop does not build" },
        })
}

//! External loads on the plant: wrenches at frames and torques at joints, on a time
//! schedule.

use crate::model::FrameId;
use nalgebra::Vector3;

/// One external load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Load {
    /// A wrench acting on the body a frame is fixed to, applied at the frame's origin.
    /// Its joint torque is `J(q)ᵀ (f; n)` with `J` the frame's geometric Jacobian (linear
    /// rows first): `τ_ext = J_vᵀ f + J_ωᵀ n`.
    Wrench {
        /// The frame (see [`crate::model::Model::frame_id`]).
        frame: FrameId,
        /// Force `f` \[N\], in `base`.
        force: Vector3<f64>,
        /// Torque `n` \[N·m\], in `base`.
        torque: Vector3<f64>,
    },
    /// A torque acting directly on one joint (a force for a prismatic joint), in the joint's
    /// positive direction.
    JointTorque {
        /// The joint, 0-based from the base outwards.
        joint: usize,
        /// Torque \[N·m\] (N for a prismatic joint).
        torque: f64,
    },
}

impl Load {
    /// The largest absolute component of the load [N, N·m] (for checks and messages).
    pub fn magnitude(&self) -> f64 {
        match self {
            // Not nalgebra's `amax`, whose comparisons pass over a NaN.
            Load::Wrench { force, torque, .. } => {
                force.iter().chain(torque.iter()).fold(0.0, |m: f64, v| {
                    if m.is_nan() || v.is_nan() { f64::NAN } else { m.max(v.abs()) }
                })
            }
            Load::JointTorque { torque, .. } => torque.abs(),
        }
    }
}

/// A load active on the half-open window `start ≤ t < end` \[s\]; `end = ∞` keeps it on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledLoad {
    /// Switch-on time \[s\].
    pub start: f64,
    /// Switch-off time \[s\] (exclusive).
    pub end: f64,
    /// The load.
    pub load: Load,
}

impl ScheduledLoad {
    /// `load` on `start ≤ t < end`.
    pub fn new(start: f64, end: f64, load: Load) -> Self {
        Self { start, end, load }
    }

    /// `load` for all times.
    pub fn always(load: Load) -> Self {
        Self::new(f64::NEG_INFINITY, f64::INFINITY, load)
    }

    /// Whether the load acts at time `t` \[s\]: `start ≤ t < end`.
    ///
    /// # Real-time
    /// No allocation.
    pub fn is_active(&self, t: f64) -> bool {
        self.start <= t && t < self.end
    }
}

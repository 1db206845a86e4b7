//! Flexible joints: each joint a motor, a harmonic drive and a torque sensor in series, in
//! Spong's reduced model, and the joint-torque loop the KRC closes around them. The
//! parameters live here, below both the simulated plant (the `sim` room, which integrates
//! them) and the controller's flexible gain check (`FlexibleCheck` of the `control` room,
//! which linearises them), so that both read one definition.
//!
//! # The model
//!
//! Link side and motor side, per joint `j`, with `θ` the motor position divided by the gear
//! ratio (link units, rad) and `B` the motor inertia reflected through the gear:
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + g(q) = τ_J + τ_ext
//! B θ̈ + τ_J = τ_m − τ_f(θ̇)
//! τ_J = K (θ − q) + D_J (θ̇ − q̇)
//! ```
//!
//! What Spong's reduced model (M. W. Spong, "Modeling and control of elastic joint robots",
//! ASME J. Dyn. Sys. Meas. Control 109, 1987) leaves out: the rotors' gyroscopic coupling
//! with the links (the kinetic energy of a rotor spinning on a moving link; small at gear
//! ratios of 100 and more), the rotor masses on the links (they are part of the link
//! inertias of the URDF), the nonlinear, hysteretic stiffness of a harmonic drive (taken
//! linear here), its kinematic error, and friction on the link side (all friction acts on
//! the motor side, `τ_f(θ̇)`). `M(q)` carries no armature: the rotors are `B`.
//!
//! # The joint-torque loop
//!
//! The controller around each joint (Albu-Schäffer, Ott, Hirzinger, "A unified
//! passivity-based control framework for position, torque and impedance control of flexible
//! joint robots", IJRR 26(1), 2007, §3) feeds the sensor's torque back:
//!
//! ```text
//! τ_m = τ_J + (B / B_θ) (τ_d − τ_J) − k_s τ̇_J
//! ```
//!
//! so that the motor obeys `B_θ θ̈ + τ_J + c τ̇_J / K = τ_d`: the loop scales the motor
//! inertia the link feels from `B` down to `B_θ` (the torque gain is `B / B_θ − 1`). The
//! derivative gain `k_s` is set from a damping ratio `ζ` of the loop against a clamped link,
//! `c = 2 ζ √(K B_θ)`, so `k_s = c B / (B_θ K)`; the loop's natural frequency against a
//! clamped link is `√(K / B_θ)`. The loop runs at the KRC's servo rate with `τ_m` held
//! between its ticks; `τ̇_J` is the sensor torque's rate from the state, `K (θ̇ − q̇)`.

use nalgebra::SVector;

/// Elastic-joint or torque-loop parameters out of range. `Copy`, carrying only numbers (the
/// simulated plant's error wraps it).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ElasticError {
    /// Elastic-joint parameters out of range (see [`ElasticJoints::validate`]).
    #[error(
        "elastic joint {joint}: stiffness {stiffness} N·m/rad, damping {damping} N·m·s/rad, \
         motor inertia {motor_inertia} kg·m²; need 0 < stiffness ≤ 1e8, 0 ≤ damping ≤ 1e4, \
         0 < motor inertia ≤ 100"
    )]
    BadElastic {
        /// The joint (0-based).
        joint: usize,
        /// Its stiffness given.
        stiffness: f64,
        /// Its damping given.
        damping: f64,
        /// Its motor inertia given.
        motor_inertia: f64,
    },
    /// Torque-loop parameters out of range (see [`TorqueLoop::controller`]).
    #[error(
        "torque loop of joint {joint}: apparent inertia {apparent_inertia} kg·m² must be in \
         (0, {motor_inertia}] (the motor inertia) and the damping ratio {damping_ratio} in 0..=4"
    )]
    BadTorqueLoop {
        /// The joint (0-based).
        joint: usize,
        /// `B_θ` given \[kg·m²\].
        apparent_inertia: f64,
        /// The joint's `B` \[kg·m²\].
        motor_inertia: f64,
        /// `ζ` given.
        damping_ratio: f64,
    },
}

/// The LWR IV+'s reflected motor inertias `B` \[kg·m²\], A1 first: rotor 1e-5 kg·m² times
/// the gear ratio squared (160, 160, 160, 60, 100, 100, 100), from a public Robotics
/// Toolbox model of the LWR (`lwr_create.m`, origin unstated): low confidence, ×/÷ 3
/// (`docs/flexible-joints.md`).
pub const LWR_MOTOR_INERTIA: [f64; 7] = [0.256, 0.256, 0.256, 0.036, 0.1, 0.1, 0.1];

/// Upper bounds of the parameters (each refused above, naming the joint).
const MAX_STIFFNESS: f64 = 1e8; // N·m/rad: a rigid joint for any practical purpose
const MAX_JOINT_DAMPING: f64 = 1e4; // N·m·s/rad
const MAX_MOTOR_INERTIA: f64 = 100.0; // kg·m²
const MAX_TORQUE_DAMPING: f64 = 4.0; // damping ratio of the torque loop

/// The joints' elasticity and the motors: per joint stiffness `K` [N·m/rad], damping
/// `D_J` [N·m·s/rad] and reflected motor inertia `B` [kg·m²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticJoints<const N: usize> {
    /// `K` [N·m/rad]: harmonic drive and torque sensor in series.
    pub stiffness: SVector<f64, N>,
    /// `D_J` [N·m·s/rad]: the drive's own damping.
    pub damping: SVector<f64, N>,
    /// `B` [kg·m²]: the rotor inertia times the gear ratio squared.
    pub motor_inertia: SVector<f64, N>,
}

impl<const N: usize> ElasticJoints<N> {
    /// Checks every value: `0 < K ≤ 1e8`, `0 ≤ D_J ≤ 1e4`, `0 < B ≤ 100`, all finite.
    ///
    /// # Errors
    /// [`ElasticError::BadElastic`] naming the joint and the values.
    pub fn validate(&self) -> Result<(), ElasticError> {
        for j in 0..N {
            let (k, d, b) = (self.stiffness[j], self.damping[j], self.motor_inertia[j]);
            let ok = (k > 0.0 && k <= MAX_STIFFNESS)
                && (0.0..=MAX_JOINT_DAMPING).contains(&d)
                && (b > 0.0 && b <= MAX_MOTOR_INERTIA);
            if !ok {
                return Err(ElasticError::BadElastic {
                    joint: j,
                    stiffness: k,
                    damping: d,
                    motor_inertia: b,
                });
            }
        }
        Ok(())
    }

    /// The joint torque `τ_J = K (θ − q) + D_J (θ̇ − q̇)` [N·m].
    #[inline]
    pub fn torque(
        &self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        theta: &SVector<f64, N>,
        dtheta: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.stiffness.component_mul(&(theta - q)) + self.damping.component_mul(&(dtheta - dq))
    }
}

/// The KRC's joint-torque loop: the apparent motor inertia `B_θ` [kg·m²] per joint and the
/// loop's damping ratio `ζ` against a clamped link (derived in this module's source,
/// `src/model/elastic.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLoop<const N: usize> {
    /// `B_θ` [kg·m²], `0 < B_θ ≤ B`: the motor inertia the link feels.
    pub apparent_inertia: SVector<f64, N>,
    /// `ζ`, 0..=4.
    pub damping_ratio: SVector<f64, N>,
}

/// A [`TorqueLoop`] checked against the joints it runs on, with its gains worked out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueController<const N: usize> {
    /// `B / B_θ` per joint.
    scale: SVector<f64, N>,
    /// `k_s` \[s\] per joint.
    rate_gain: SVector<f64, N>,
}

impl<const N: usize> TorqueLoop<N> {
    /// The gains for `joints`.
    ///
    /// # Errors
    /// [`ElasticError::BadTorqueLoop`] for a `B_θ` that is not in `(0, B]` or a `ζ` not in
    /// `0..=4`, naming the joint.
    pub fn controller(
        &self,
        joints: &ElasticJoints<N>,
    ) -> Result<TorqueController<N>, ElasticError> {
        let mut scale = SVector::zeros();
        let mut rate_gain = SVector::zeros();
        for j in 0..N {
            let (b_theta, zeta) = (self.apparent_inertia[j], self.damping_ratio[j]);
            let b = joints.motor_inertia[j];
            let k = joints.stiffness[j];
            if !(b_theta > 0.0 && b_theta <= b && (0.0..=MAX_TORQUE_DAMPING).contains(&zeta)) {
                return Err(ElasticError::BadTorqueLoop {
                    joint: j,
                    apparent_inertia: b_theta,
                    motor_inertia: b,
                    damping_ratio: zeta,
                });
            }
            scale[j] = b / b_theta;
            rate_gain[j] = 2.0 * zeta * (k * b_theta).sqrt() * b / (b_theta * k);
        }
        Ok(TorqueController { scale, rate_gain })
    }
}

impl<const N: usize> TorqueController<N> {
    /// Its gains: the inertia scaling `S = B / B_θ` and the rate gain `k_s` \[s\] per joint.
    pub fn gains(&self) -> (SVector<f64, N>, SVector<f64, N>) {
        (self.scale, self.rate_gain)
    }

    /// The motor torque `τ_m` [N·m] for the desired joint torque `tau_d`, the sensor's
    /// `tau_j` and its rate `dtau_j` [N·m/s].
    ///
    /// # Real-time
    /// No allocation.
    #[inline]
    pub fn motor_torque(
        &self,
        tau_d: &SVector<f64, N>,
        tau_j: &SVector<f64, N>,
        dtau_j: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        tau_j + self.scale.component_mul(&(tau_d - tau_j)) - self.rate_gain.component_mul(dtau_j)
    }
}

//! The rigid-body model: a URDF serial chain turned into a fixed-size robot, and the
//! kinematics and dynamics the controller and the simulated plant run every cycle.
//!
//! # Frames and conventions (defined here once)
//!
//! - **`base`**: the frame of the URDF's root link, fixed to the world. Every pose, Jacobian,
//!   velocity and force in this module is expressed in it unless a doc comment says otherwise.
//! - **Body `k`** (`k = 0 … N−1`): the child link of the `k`-th moving joint, together with
//!   every link attached below it by fixed joints (merged into it). Its frame is that link's
//!   URDF frame.
//! - **Named frames**: every URDF link has one (`lwr_link_7` = the LWR's flange, `tcp` = the
//!   tool centre point); links merged by fixed joints keep their frames.
//! - **Joints**: revolute (`q` in rad, `dq` in rad/s, torque in N·m) or prismatic (m, m/s, N),
//!   about or along the URDF `axis`, positive by the right-hand rule.
//! - **Jacobians** are geometric, 6×N, **linear rows first**: `(v; ω) = J(q) q̇` with `v` the
//!   velocity of the frame's origin [m/s] and `ω` the angular velocity [rad/s], both in `base`.
//! - **Gravity** is a vector in `base` [m/s²], by default `(0, 0, −9.81)`; it is configuration,
//!   because a URDF does not carry it (the planar robot of the paper uses `(0, −9.81, 0)`).
//!   `g(q) = ∂V/∂q` is the torque that holds the robot still against gravity.
//! - **Dynamics**: `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ`, with `C` the Christoffel-consistent
//!   Coriolis matrix (`Ṁ = C + Cᵀ`, `docs/control-law.md` §4) and `M` including the per-joint
//!   reflected rotor inertia (armature) on its diagonal.
//! - **Elastic joints** ([`ElasticJoints`], [`TorqueLoop`]): the drives of a flexible robot,
//!   a spring between each link and its motor, behind the KRC's joint-torque loop; their
//!   parameters, for the simulated plant and the flexible gain check. `M` then carries no
//!   armature: the motors are `B`.
//!
//! # Real-time
//!
//! Loading a model allocates and reads files; do it at start-up. Every per-cycle algorithm
//! ([`Model::sweep`], [`Model::rnea`], [`Model::mass_matrix`], …) works on fixed-size
//! `nalgebra` types, does not allocate, lock or make system calls, and is generic over the
//! scalar ([`Real`]) so that the same code runs on dual numbers for exact time derivatives.

mod config;
mod dynamics;
mod elastic;
mod kinematics;
mod planar;
mod report;
mod spatial;
mod sweep;
mod urdf;

pub use config::{Armature, ModelConfig, PayloadConfig};
pub use elastic::{ElasticError, ElasticJoints, LWR_MOTOR_INERTIA, TorqueController, TorqueLoop};

/// The LWR's start pose of Dietrich & Ott's experiments \[rad\], joint 1 first: the paper's
/// LWR runs and the simulated KRC start there.
pub const LWR_Q0: [f64; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];
pub use kinematics::Kinematics;
pub use report::{FrameEvaluation, JointInfo, ModelEvaluation, ModelInfo};
pub use spatial::{CoriolisOperator, Force, Motion, Real, SpatialInertia};
pub use sweep::{FrameKinematics, Workspace};
pub use urdf::count_dof;

use nalgebra::{IsometryMatrix3, Matrix3, SVector, Vector3};
use std::path::PathBuf;

/// What can go wrong when building a model. Each variant names the joint, link, frame or
/// setting at fault and carries the values it saw.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF file could not be read or parsed.
    #[error("cannot read URDF {path}: {message}")]
    Urdf {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// The links do not form one tree with a single root.
    #[error("URDF has {count} root links ({links}); exactly one link must have no parent joint")]
    Roots {
        /// How many links have no parent joint.
        count: usize,
        /// Their names, comma separated.
        links: String,
    },
    /// A joint names a link that the URDF does not declare.
    #[error("joint '{joint}' refers to link '{link}', which the URDF does not declare")]
    UnknownLink {
        /// The joint.
        joint: String,
        /// The missing link.
        link: String,
    },
    /// A link is the child of more than one joint.
    #[error("link '{link}' is the child of more than one joint ('{first}' and '{second}')")]
    TwoParents {
        /// The link.
        link: String,
        /// One parent joint.
        first: String,
        /// The other parent joint.
        second: String,
    },
    /// Moving joints branch: the model supports one serial chain of moving joints.
    #[error(
        "link '{link}' has moving joints on more than one branch ('{first}' and '{second}'): \
         only a serial chain is supported (fixed-joint branches are fine)"
    )]
    Tree {
        /// The link where the chain branches.
        link: String,
        /// A moving joint on one branch.
        first: String,
        /// A moving joint on another branch.
        second: String,
    },
    /// A joint type other than revolute, continuous, prismatic or fixed.
    #[error(
        "joint '{joint}' is of type {kind}, which is not supported (revolute, continuous, prismatic, fixed are)"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A mimic joint (its position would not be an independent coordinate).
    #[error("joint '{joint}' mimics '{mimicked}': mimic joints are not supported")]
    Mimic {
        /// The joint.
        joint: String,
        /// The joint it mimics.
        mimicked: String,
    },
    /// A moving joint's axis is zero or not finite.
    #[error("joint '{joint}' has axis ({x}, {y}, {z}), which is not a usable direction")]
    BadAxis {
        /// The joint.
        joint: String,
        /// Axis x.
        x: f64,
        /// Axis y.
        y: f64,
        /// Axis z.
        z: f64,
    },
    /// A moving joint's limits are not ordered or not usable.
    #[error(
        "joint '{joint}' has limits lower = {lower}, upper = {upper}, velocity = {velocity}, \
         effort = {effort}: need lower < upper and velocity, effort > 0"
    )]
    BadLimits {
        /// The joint.
        joint: String,
        /// Lower position limit [rad or m].
        lower: f64,
        /// Upper position limit [rad or m].
        upper: f64,
        /// Velocity limit [rad/s or m/s].
        velocity: f64,
        /// Effort limit [N·m or N].
        effort: f64,
    },
    /// A moving body has no mass and no inertia (the URDF link has no `<inertial>`).
    #[error("link '{link}' moves with joint '{joint}' but has no inertial (mass 0, inertia 0)")]
    MissingInertial {
        /// The link.
        link: String,
        /// The joint that moves it.
        joint: String,
    },
    /// An inertial is not physical: negative or non-finite mass, or an inertia tensor that is
    /// not positive semi-definite.
    #[error("link '{link}' has an invalid inertial: {reason}")]
    BadInertial {
        /// The link (or `payload`).
        link: String,
        /// What is wrong, with the numbers.
        reason: String,
    },
    /// The URDF has a different number of moving joints than the model type.
    #[error("URDF has {found} moving joints, this model needs {expected}")]
    DofMismatch {
        /// Degrees of freedom of the model type.
        expected: usize,
        /// Moving joints in the URDF.
        found: usize,
    },
    /// No frame of that name.
    #[error("no frame named '{name}' (frames: {known})")]
    UnknownFrame {
        /// The name asked for.
        name: String,
        /// The names that exist, comma separated.
        known: String,
    },
    /// A payload on a frame that does not move.
    #[error("frame '{frame}' is fixed to the base: a payload there does not move")]
    PayloadOnBase {
        /// The frame.
        frame: String,
    },
    /// An armature entry that is negative or not finite.
    #[error("armature of joint '{joint}' is {value} kg·m²; it must be finite and ≥ 0")]
    BadArmature {
        /// The joint.
        joint: String,
        /// The value.
        value: f64,
    },
    /// A configuration value with the wrong shape or range.
    #[error("model setting '{key}' = {value}: {reason}")]
    BadSetting {
        /// The key, e.g. `model.gravity`.
        key: String,
        /// The value as given.
        value: String,
        /// What it must be.
        reason: String,
    },
}

/// The kind of a moving joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis; `q` in rad.
    Revolute,
    /// Translation along the axis; `q` in m.
    Prismatic,
}

/// Limits of a moving joint, from the URDF `<limit>` element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit [rad or m] (−∞ for a continuous joint).
    pub lower: f64,
    /// Upper position limit [rad or m] (+∞ for a continuous joint).
    pub upper: f64,
    /// Velocity limit [rad/s or m/s].
    pub velocity: f64,
    /// Effort limit [N·m or N].
    pub effort: f64,
}

/// A moving joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Pose of the joint frame in the parent body's frame at `q = 0` (URDF origin, with any
    /// fixed joints between the parent body and this joint folded in).
    pub origin: IsometryMatrix3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Position, velocity and effort limits.
    pub limits: JointLimits,
}

/// Mass properties of a rigid body in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidInertia {
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass \[m\] in the body frame.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass [kg·m²], body-frame axes.
    pub inertia: Matrix3<f64>,
}

impl RigidInertia {
    /// No mass.
    pub fn zero() -> Self {
        Self { mass: 0.0, com: Vector3::zeros(), inertia: Matrix3::zeros() }
    }

    /// The same body seen from another frame: `pose` is this body's frame in the new frame.
    pub fn transformed(&self, pose: &IsometryMatrix3<f64>) -> Self {
        let r = pose.rotation.matrix();
        Self {
            mass: self.mass,
            com: pose.transform_point(&self.com.into()).coords,
            inertia: r * self.inertia * r.transpose(),
        }
    }

    /// The composite of two bodies given in the same frame.
    pub fn combined(&self, other: &Self) -> Self {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Self {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |b: &Self| {
            let d = b.com - com;
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.mass
        };
        Self { mass, com, inertia: self.inertia + shift(self) + other.inertia + shift(other) }
    }

    /// Checks that the mass is finite and ≥ 0 and the inertia finite, symmetric and positive
    /// semi-definite (to a tolerance of 1e-12 kg·m²).
    ///
    /// # Errors
    /// [`ModelError::BadInertial`] naming `link` and the offending numbers.
    pub fn validate(&self, link: &str) -> Result<(), ModelError> {
        let bad = |reason: String| Err(ModelError::BadInertial { link: link.to_owned(), reason });
        if !self.mass.is_finite() || self.mass < 0.0 {
            return bad(format!("mass {} kg must be finite and ≥ 0", self.mass));
        }
        if self.com.iter().chain(self.inertia.iter()).any(|x| !x.is_finite()) {
            return bad("centre of mass or inertia is not finite".to_owned());
        }
        let eig = self.inertia.symmetric_eigenvalues();
        let min = eig.min();
        if min < -1e-12 {
            return bad(format!(
                "inertia tensor is not positive semi-definite (eigenvalues {:.3e}, {:.3e}, {:.3e} kg·m²)",
                eig[0], eig[1], eig[2]
            ));
        }
        Ok(())
    }
}

/// A payload (tool, gripper, object) rigidly attached to a frame: mass properties in that
/// frame.
pub type Payload = RigidInertia;

/// Index of a named frame in a [`Model`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameId(pub(crate) usize);

/// A named frame: a URDF link's frame, fixed to a body (or to the base).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// URDF link name.
    pub name: String,
    /// The body it is fixed to; `None` for the base.
    pub body: Option<usize>,
    /// Its pose in that body's frame (or in `base`).
    pub placement: IsometryMatrix3<f64>,
}

/// A serial-chain robot with `N` moving joints.
///
/// The Model/Data split of Pinocchio: this type is the robot description, read-only on the
/// real-time path; per-cycle results go into a [`Workspace`] or are returned by value.
#[derive(Debug, Clone)]
pub struct Model<const N: usize> {
    name: String,
    joints: [Joint; N],
    /// Body inertias from the URDF (fixed links merged), body frames.
    urdf_bodies: [RigidInertia; N],
    /// Body inertias used by the algorithms: `urdf_bodies` plus the payload.
    bodies: [RigidInertia; N],
    frames: Vec<Frame>,
    gravity: Vector3<f64>,
    armature: [f64; N],
    payload: Option<(FrameId, Payload)>,
    /// Whether the chain [lies in the plane](Model::lies_in_plane), so that forward dynamics
    /// takes the planar pass; every setter keeps it up to date.
    planar: bool,
}

/// Standard gravity [m/s²].
pub const STANDARD_GRAVITY: f64 = 9.81;

impl<const N: usize> Model<N> {
    /// Robot name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The moving joints, from the base outwards.
    pub fn joints(&self) -> &[Joint; N] {
        &self.joints
    }

    /// Mass properties of each body as the algorithms use them (payload included).
    pub fn bodies(&self) -> &[RigidInertia; N] {
        &self.bodies
    }

    /// All named frames.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// The frame of that id.
    ///
    /// # Panics
    /// If `id` comes from another model with fewer frames.
    pub fn frame(&self, id: FrameId) -> &Frame {
        &self.frames[id.0]
    }

    /// Looks a frame up by name.
    ///
    /// # Errors
    /// [`ModelError::UnknownFrame`] listing the frames that exist.
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames.iter().position(|f| f.name == name).map(FrameId).ok_or_else(|| {
            ModelError::UnknownFrame {
                name: name.to_owned(),
                known: self.frames.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", "),
            }
        })
    }

    /// Gravity [m/s²] in `base`.
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// Sets gravity [m/s²] in `base`.
    pub fn set_gravity(&mut self, gravity: Vector3<f64>) {
        self.gravity = gravity;
        self.planar = self.lies_in_plane();
    }

    /// Reflected rotor inertia per joint [kg·m² or kg], added to the diagonal of `M`.
    pub fn armature(&self) -> &[f64; N] {
        &self.armature
    }

    /// Sets the reflected rotor inertia per joint.
    ///
    /// # Errors
    /// [`ModelError::BadArmature`] for a negative or non-finite entry; nothing changes then.
    pub fn set_armature(&mut self, armature: [f64; N]) -> Result<(), ModelError> {
        if let Some(k) = armature.iter().position(|a| !a.is_finite() || *a < 0.0) {
            return Err(ModelError::BadArmature {
                joint: self.joints[k].name.clone(),
                value: armature[k],
            });
        }
        self.armature = armature;
        Ok(())
    }

    /// The payload and the frame it is attached to, if any.
    pub fn payload(&self) -> Option<(FrameId, &Payload)> {
        self.payload.as_ref().map(|(f, p)| (*f, p))
    }

    /// Attaches a payload (mass, centre of mass and inertia about it, in `frame`'s axes) to a
    /// frame, replacing any earlier one; `None` removes it.
    ///
    /// # Errors
    /// [`ModelError::BadInertial`] for an unphysical payload, [`ModelError::PayloadOnBase`] for
    /// a frame that does not move; the model is unchanged then.
    pub fn set_payload(&mut self, payload: Option<(FrameId, Payload)>) -> Result<(), ModelError> {
        let mut bodies = self.urdf_bodies;
        if let Some((id, p)) = &payload {
            p.validate("payload")?;
            let frame = &self.frames[id.0];
            let body = frame
                .body
                .ok_or_else(|| ModelError::PayloadOnBase { frame: frame.name.clone() })?;
            bodies[body] = bodies[body].combined(&p.transformed(&frame.placement));
        }
        self.bodies = bodies;
        self.payload = payload;
        self.planar = self.lies_in_plane();
        Ok(())
    }

    /// Total moving mass \[kg\] (payload included).
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// Lower and upper position limits as vectors.
    pub fn position_limits(&self) -> (SVector<f64, N>, SVector<f64, N>) {
        (
            SVector::from_fn(|k, _| self.joints[k].limits.lower),
            SVector::from_fn(|k, _| self.joints[k].limits.upper),
        )
    }

    /// Velocity limits as a vector.
    pub fn velocity_limits(&self) -> SVector<f64, N> {
        SVector::from_fn(|k, _| self.joints[k].limits.velocity)
    }

    /// Effort limits as a vector.
    pub fn effort_limits(&self) -> SVector<f64, N> {
        SVector::from_fn(|k, _| self.joints[k].limits.effort)
    }
}

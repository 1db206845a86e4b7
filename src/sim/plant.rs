//! The simulated plant: the true robot, its state, friction and external loads, integrated
//! by RK4 over each control period with the commanded torque held; rigid joints, or
//! elastic ones with their motors ([`ElasticJoints`]).

use super::{ElasticJoints, Friction, Load, ScheduledLoad, SimError};
use crate::model::{Force, FrameId, Kinematics, Model};
use nalgebra::{SVector, Vector3};

/// Default RK4 sub-steps per control period: 4, i.e. 0.25 ms at 1 kHz (the planar robot's
/// 12 Hz mode makes plain 1 kHz RK4 drift by up to 8e-5 in energy; four sub-steps bring it
/// below 1e-6, see `tests/it/model_reference.rs`).
pub const DEFAULT_SUBSTEPS: usize = 4;

/// `h ω` of an elastic plant's RK4 sub-step in its fastest joint mode: 0.5 (RK4's error
/// per step in that mode ≈ (hω)⁵/120 < 3e-4, and it only takes energy there: measured in
/// `tests/it/sim_elastic.rs`).
pub const ELASTIC_STEP: f64 = 0.5;

/// Where in a sub-step the first and last RK4 stages see the load schedule, as a fraction
/// of the sub-step: just inside it. A load window that starts or ends on a step boundary
/// (the usual case: windows on the control-period grid) is thereby seen by all four stages
/// of the sub-steps inside it and by none outside, despite round-off in the accumulated
/// time, so the integration stays fourth order across the switch.
const STAGE_EDGE: f64 = 1e-6;

/// The plant: the model taken as the truth, friction, a schedule of external loads, and the
/// state `(q, q̇, t)`; with elastic joints also the motors' `(θ, θ̇)`.
///
/// Equation of motion of rigid joints, with the commanded joint torque `τ` held over each
/// [`Plant::step`]:
///
/// ```text
/// M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_friction(q̇) = τ + τ_ext(t, q)
/// ```
///
/// solved for `q̈` by [`Model::forward_dynamics`] (RNEA for the bias, Cholesky of `M`) at
/// every RK4 stage, with friction and `τ_ext` evaluated there too.
///
/// With elastic joints ([`Plant::set_elastic`]) the commanded torque is the motors' `τ_m`,
/// friction acts on the motors, and the link side is driven by the joint torque `τ_J`
/// (Spong's reduced model, see [`ElasticJoints`]):
///
/// ```text
/// M(q) q̈ + C(q, q̇) q̇ + g(q) = τ_J + τ_ext(t, q)
/// B θ̈ + τ_J = τ_m − τ_friction(θ̇),   τ_J = K (θ − q) + D_J (θ̇ − q̇)
/// ```
///
/// # Examples
///
/// The planar robot held by its gravity torque against a joint torque pushing on joint 3
/// for the first 0.1 s:
///
/// ```
/// use lwrd::model::Model;
/// use lwrd::sim::{Friction, Load, Plant, ScheduledLoad};
/// use nalgebra::{SVector, Vector3};
///
/// let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/models/planar6.urdf");
/// let mut model: Model<6> = Model::from_urdf_file(urdf.as_ref()).unwrap();
/// model.set_gravity(Vector3::new(0.0, -9.81, 0.0));
/// let mut plant = Plant::new(model, SVector::zeros(), SVector::zeros()).unwrap();
/// plant.set_friction(Friction::viscous(SVector::from_element(1.0))).unwrap();
/// let push = Load::JointTorque { joint: 2, torque: 0.5 };
/// plant.add_load(ScheduledLoad::new(0.0, 0.1, push)).unwrap();
/// for _ in 0..200 {
///     let tau = plant.model().gravity_torque(plant.q());
///     plant.step(&tau, 1e-3).unwrap();
/// }
/// assert!((plant.t() - 0.2).abs() < 1e-12);
/// assert!(plant.q()[2] > 0.0); // pushed the positive way
/// ```
#[derive(Debug, Clone)]
pub struct Plant<const N: usize> {
    model: Model<N>,
    friction: Friction<N>,
    loads: Vec<ScheduledLoad>,
    substeps: usize,
    elastic: Option<ElasticJoints<N>>,
    q: SVector<f64, N>,
    dq: SVector<f64, N>,
    theta: SVector<f64, N>,
    dtheta: SVector<f64, N>,
    t: f64,
}

/// The accelerations `(q̈, θ̈)` of the elastic plant's state `(q, q̇, θ, θ̇)`.
type Rates<const N: usize> = (SVector<f64, N>, SVector<f64, N>);

/// The first non-finite joint of a state, if any.
fn non_finite<const N: usize>(q: &SVector<f64, N>, dq: &SVector<f64, N>) -> Option<usize> {
    (0..N).find(|&k| !(q[k].is_finite() && dq[k].is_finite()))
}

impl<const N: usize> Plant<N> {
    /// A plant of `model` at `q0` [rad, m], `dq0` [rad/s, m/s], `t = 0`, without friction
    /// or loads, with [`DEFAULT_SUBSTEPS`] sub-steps.
    ///
    /// # Errors
    /// [`SimError::BadState`] if the state is not finite.
    pub fn new(
        model: Model<N>,
        q0: SVector<f64, N>,
        dq0: SVector<f64, N>,
    ) -> Result<Self, SimError> {
        let mut plant = Self {
            model,
            friction: Friction::none(),
            loads: Vec::new(),
            substeps: DEFAULT_SUBSTEPS,
            elastic: None,
            q: SVector::zeros(),
            dq: SVector::zeros(),
            theta: SVector::zeros(),
            dtheta: SVector::zeros(),
            t: 0.0,
        };
        plant.set_state(q0, dq0)?;
        Ok(plant)
    }

    /// The plant's model (the truth).
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// Joint positions `q` [rad, m].
    pub fn q(&self) -> &SVector<f64, N> {
        &self.q
    }

    /// Joint velocities `q̇` [rad/s, m/s].
    pub fn dq(&self) -> &SVector<f64, N> {
        &self.dq
    }

    /// Motor positions `θ` \[rad\] in link units (the motor angle over the gear ratio); `q`
    /// for rigid joints.
    pub fn theta(&self) -> &SVector<f64, N> {
        if self.elastic.is_some() { &self.theta } else { &self.q }
    }

    /// Motor velocities `θ̇` \[rad/s\] in link units; `q̇` for rigid joints.
    pub fn dtheta(&self) -> &SVector<f64, N> {
        if self.elastic.is_some() { &self.dtheta } else { &self.dq }
    }

    /// The elastic joints, if the plant has them.
    pub fn elastic(&self) -> Option<&ElasticJoints<N>> {
        self.elastic.as_ref()
    }

    /// The joint torque `τ_J` [N·m] the torque sensors measure, for elastic joints.
    pub fn joint_torque(&self) -> Option<SVector<f64, N>> {
        self.elastic.as_ref().map(|e| e.torque(&self.q, &self.dq, &self.theta, &self.dtheta))
    }

    /// The rate `τ̇_J ≈ K (θ̇ − q̇)` [N·m/s] of the joint torque, for elastic joints (the
    /// damping's share, which needs the accelerations, left out).
    pub fn joint_torque_rate(&self) -> Option<SVector<f64, N>> {
        self.elastic.as_ref().map(|e| e.stiffness.component_mul(&(self.dtheta - self.dq)))
    }

    /// An estimate of the fastest joint mode `ω` \[rad/s\] of elastic joints at the current
    /// pose: `max_j √(K_j (1/B_j + (M⁻¹)_jj))`, joint `j`'s spring between its motor and
    /// what the link side feels at it with the other joints free. `None` for rigid joints
    /// or a mass matrix that is not positive definite.
    pub fn fastest_joint_mode(&self) -> Option<f64> {
        let elastic = self.elastic.as_ref()?;
        let m_inv = self.model.mass_matrix(&self.q).cholesky()?.inverse();
        (0..N)
            .map(|j| {
                (elastic.stiffness[j] * (1.0 / elastic.motor_inertia[j] + m_inv[(j, j)])).sqrt()
            })
            .reduce(f64::max)
    }

    /// The RK4 sub-steps an elastic plant needs for steps of `dt` \[s\]: enough that each
    /// is at most `step / ω` of the [fastest joint mode](Plant::fastest_joint_mode) (the
    /// simulated KRC uses [`ELASTIC_STEP`]), at least 1 and at most `max`; `None` for rigid
    /// joints.
    pub fn elastic_substeps(&self, dt: f64, step: f64, max: usize) -> Option<usize> {
        let omega = self.fastest_joint_mode()?;
        Some(((dt * omega / step).ceil() as usize).clamp(1, max.max(1)))
    }

    /// Simulated time `t` \[s\].
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The friction model.
    pub fn friction(&self) -> &Friction<N> {
        &self.friction
    }

    /// The load schedule.
    pub fn loads(&self) -> &[ScheduledLoad] {
        &self.loads
    }

    /// RK4 sub-steps per [`Plant::step`].
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Sets the state. Elastic joints are put at rest against the link's static load: the
    /// motors move with the links (`θ̇ = q̇`) at the deflection that holds gravity and the
    /// loads active now, `θ = q + K⁻¹ (g(q) − τ_ext(t, q))`.
    ///
    /// # Errors
    /// [`SimError::BadState`] if it is not finite; the state is unchanged then.
    pub fn set_state(&mut self, q: SVector<f64, N>, dq: SVector<f64, N>) -> Result<(), SimError> {
        if let Some(joint) = non_finite(&q, &dq) {
            return Err(SimError::BadState { joint, q: q[joint], dq: dq[joint] });
        }
        self.q = q;
        self.dq = dq;
        if let Some(elastic) = &self.elastic {
            let load = self.model.gravity_torque(&q) - self.external_torque(self.t, &q);
            self.theta = q + load.component_div(&elastic.stiffness);
            self.dtheta = dq;
        }
        Ok(())
    }

    /// Sets the motors' state `θ` \[rad\], `θ̇` \[rad/s\] of elastic joints (link units).
    ///
    /// # Errors
    /// [`SimError::BadState`] if it is not finite, [`SimError::NotElastic`] if the joints
    /// are rigid; the state is unchanged then.
    pub fn set_motor_state(
        &mut self,
        theta: SVector<f64, N>,
        dtheta: SVector<f64, N>,
    ) -> Result<(), SimError> {
        if let Some(joint) = non_finite(&theta, &dtheta) {
            return Err(SimError::BadState { joint, q: theta[joint], dq: dtheta[joint] });
        }
        if self.elastic.is_none() {
            return Err(SimError::NotElastic);
        }
        self.theta = theta;
        self.dtheta = dtheta;
        Ok(())
    }

    /// Makes the joints elastic (or changes their parameters), the motors at rest against
    /// the static load as [`Plant::set_state`] puts them. [`Plant::step`] takes motor
    /// torques from then on.
    ///
    /// # Errors
    /// [`SimError::Elastic`] (see [`ElasticJoints::validate`]),
    /// [`SimError::ArmatureWithElastic`] if the model carries an armature (the motors are
    /// `B` now); nothing changes then.
    pub fn set_elastic(&mut self, joints: ElasticJoints<N>) -> Result<(), SimError> {
        joints.validate()?;
        if let Some(joint) = (0..N).find(|&j| self.model.armature()[j] != 0.0) {
            return Err(SimError::ArmatureWithElastic {
                joint,
                armature: self.model.armature()[joint],
            });
        }
        self.elastic = Some(joints);
        self.set_state(self.q, self.dq)
    }

    /// Sets the simulated time \[s\].
    pub fn set_time(&mut self, t: f64) {
        self.t = t;
    }

    /// Sets the friction model.
    ///
    /// # Errors
    /// [`SimError::BadFriction`] (see [`Friction::validate`]); nothing changes then.
    pub fn set_friction(&mut self, friction: Friction<N>) -> Result<(), SimError> {
        friction.validate()?;
        self.friction = friction;
        Ok(())
    }

    /// Sets the RK4 sub-steps per [`Plant::step`] (at least 1; 0 counts as 1).
    pub fn set_substeps(&mut self, substeps: usize) {
        self.substeps = substeps.max(1);
    }

    /// Adds a load to the schedule (at set-up: this may allocate).
    ///
    /// # Errors
    /// [`SimError::UnknownJoint`], [`SimError::UnknownFrame`] for a joint or frame the plant
    /// does not have, [`SimError::BadLoad`] for an unordered or NaN window or a non-finite
    /// value; the schedule is unchanged then.
    pub fn add_load(&mut self, scheduled: ScheduledLoad) -> Result<(), SimError> {
        let magnitude = scheduled.load.magnitude();
        let (start, end) = (scheduled.start, scheduled.end);
        if start.is_nan() || end.is_nan() || start > end || !magnitude.is_finite() {
            return Err(SimError::BadLoad { start, end, magnitude });
        }
        match scheduled.load {
            Load::JointTorque { joint, .. } if joint >= N => {
                return Err(SimError::UnknownJoint { joint, dof: N });
            }
            Load::Wrench { frame: FrameId(frame), .. } if frame >= self.model.frames().len() => {
                return Err(SimError::UnknownFrame { frame, frames: self.model.frames().len() });
            }
            _ => {}
        }
        self.loads.push(scheduled);
        Ok(())
    }

    /// Removes every load.
    pub fn clear_loads(&mut self) {
        self.loads.clear();
    }

    /// The external joint torque `τ_ext(t, q)` [N·m, N] of the loads active at `t`:
    /// `Σ J(q)ᵀ (f; n)` over the wrenches (geometric Jacobian of the frame, linear rows
    /// first) plus the joint torques.
    ///
    /// Computed without forming `J`: the wrench `(f; n)` at the frame origin `p` is the
    /// spatial force `(n + p × f; f)` about the base origin, and joint `j`'s share is its
    /// power on the joint's motion axis `S_j`, for the joints that move the frame.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls; one forward pass if a wrench is active.
    pub fn external_torque(&self, t: f64, q: &SVector<f64, N>) -> SVector<f64, N> {
        let mut tau_ext = SVector::zeros();
        let mut kinematics: Option<Kinematics<f64, N>> = None;
        for scheduled in self.loads.iter().filter(|s| s.is_active(t)) {
            match scheduled.load {
                Load::JointTorque { joint, torque } => tau_ext[joint] += torque,
                Load::Wrench { frame, force, torque } => {
                    let Some(body) = self.model.frame(frame).body else {
                        continue; // a frame fixed to the base: the base takes the wrench.
                    };
                    let kin = kinematics
                        .get_or_insert_with(|| self.model.kinematics(q, &SVector::zeros()));
                    let p: Vector3<f64> = kin.frame_pose(&self.model, frame).translation.vector;
                    let spatial = Force { moment: torque + p.cross(&force), force };
                    for j in 0..=body {
                        tau_ext[j] += kin.axis[j].dot(&spatial);
                    }
                }
            }
        }
        tau_ext
    }

    /// `q̈` [rad/s², m/s²] at the current state and time for the commanded `tau` (the motor
    /// torque of elastic joints), loads and friction included.
    ///
    /// # Errors
    /// [`SimError::Singular`] if `M(q)` is not positive definite.
    ///
    /// # Real-time
    /// No allocation.
    pub fn acceleration(&self, tau: &SVector<f64, N>) -> Result<SVector<f64, N>, SimError> {
        match &self.elastic {
            Some(e) => {
                let (link, motor) = ((&self.q, &self.dq), (&self.theta, &self.dtheta));
                Ok(self.stage_elastic(e, self.t, self.t, link, motor, tau)?.0)
            }
            None => self.stage(self.t, self.t, &self.q, &self.dq, tau),
        }
    }

    /// One RK4 stage: `q̈` at `(q, q̇)`, loads seen at `t_load`; errors name `t_step`.
    #[inline]
    fn stage(
        &self,
        t_step: f64,
        t_load: f64,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, SimError> {
        let tau_net = tau + self.external_torque(t_load, q) - self.friction.torque(dq);
        self.model.forward_dynamics(q, dq, &tau_net).ok_or_else(|| match non_finite(q, dq) {
            // A stage state that overflowed makes M non-finite too: say what it was.
            Some(joint) => SimError::NonFinite { t: t_step, joint },
            None => SimError::Singular { t: t_step },
        })
    }

    /// Advances the state by `dt` \[s\] with the commanded torque `tau` [N·m, N] held (the
    /// joint torque of rigid joints, the motor torque `τ_m` of elastic ones), in
    /// [`Plant::substeps`] classical RK4 steps; friction and the loads are evaluated at
    /// every stage (the loads at the stage's time). On error the state and time are those
    /// before the call: the plant never holds a non-finite state.
    ///
    /// # Errors
    /// [`SimError::BadStep`] for a `dt` that is not finite and positive,
    /// [`SimError::BadTorque`] for a non-finite torque, [`SimError::Singular`] if forward
    /// dynamics fails, [`SimError::NonFinite`] if the state would become non-finite.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls; `4 · substeps` forward dynamics.
    pub fn step(&mut self, tau: &SVector<f64, N>, dt: f64) -> Result<(), SimError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::BadStep { dt });
        }
        if let Some(joint) = (0..N).find(|&k| !tau[k].is_finite()) {
            return Err(SimError::BadTorque { joint, value: tau[joint] });
        }
        if let Some(elastic) = self.elastic {
            return self.step_elastic(&elastic, tau, dt);
        }
        let t0 = self.t;
        let h = dt / self.substeps as f64;
        let (half, edge) = (0.5 * h, STAGE_EDGE * h);
        let (mut q, mut dq) = (self.q, self.dq);
        for i in 0..self.substeps {
            let ts = t0 + i as f64 * h;
            let a1 = self.stage(t0, ts + edge, &q, &dq, tau)?;
            let (q2, dq2) = (q + dq * half, dq + a1 * half);
            let a2 = self.stage(t0, ts + half, &q2, &dq2, tau)?;
            let (q3, dq3) = (q + dq2 * half, dq + a2 * half);
            let a3 = self.stage(t0, ts + half, &q3, &dq3, tau)?;
            let (q4, dq4) = (q + dq3 * h, dq + a3 * h);
            let a4 = self.stage(t0, ts + h - edge, &q4, &dq4, tau)?;
            q += (dq + (dq2 + dq3) * 2.0 + dq4) * (h / 6.0);
            dq += (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
            if let Some(joint) = non_finite(&q, &dq) {
                return Err(SimError::NonFinite { t: t0, joint });
            }
        }
        self.q = q;
        self.dq = dq;
        self.t = t0 + dt;
        Ok(())
    }

    /// The elastic plant's rates at a stage: link accelerations from `τ_J + τ_ext`, motor
    /// accelerations from `τ_m − τ_f(θ̇) − τ_J`.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn stage_elastic(
        &self,
        elastic: &ElasticJoints<N>,
        t_step: f64,
        t_load: f64,
        (q, dq): (&SVector<f64, N>, &SVector<f64, N>),
        (theta, dtheta): (&SVector<f64, N>, &SVector<f64, N>),
        tau_m: &SVector<f64, N>,
    ) -> Result<Rates<N>, SimError> {
        let tau_j = elastic.torque(q, dq, theta, dtheta);
        let tau_link = tau_j + self.external_torque(t_load, q);
        let ddq =
            self.model.forward_dynamics(q, dq, &tau_link).ok_or_else(|| {
                match non_finite(q, dq).or_else(|| non_finite(theta, dtheta)) {
                    Some(joint) => SimError::NonFinite { t: t_step, joint },
                    None => SimError::Singular { t: t_step },
                }
            })?;
        let ddtheta =
            (tau_m - self.friction.torque(dtheta) - tau_j).component_div(&elastic.motor_inertia);
        Ok((ddq, ddtheta))
    }

    /// [`Plant::step`] of elastic joints: RK4 on `(q, q̇, θ, θ̇)`.
    fn step_elastic(
        &mut self,
        elastic: &ElasticJoints<N>,
        tau_m: &SVector<f64, N>,
        dt: f64,
    ) -> Result<(), SimError> {
        let t0 = self.t;
        let h = dt / self.substeps as f64;
        let (half, edge) = (0.5 * h, STAGE_EDGE * h);
        let (mut q, mut dq, mut th, mut dth) = (self.q, self.dq, self.theta, self.dtheta);
        for i in 0..self.substeps {
            let ts = t0 + i as f64 * h;
            let stage = |t_load: f64, link, motor| {
                self.stage_elastic(elastic, t0, t_load, link, motor, tau_m)
            };
            let (a1, b1) = stage(ts + edge, (&q, &dq), (&th, &dth))?;
            let (q2, dq2) = (q + dq * half, dq + a1 * half);
            let (th2, dth2) = (th + dth * half, dth + b1 * half);
            let (a2, b2) = stage(ts + half, (&q2, &dq2), (&th2, &dth2))?;
            let (q3, dq3) = (q + dq2 * half, dq + a2 * half);
            let (th3, dth3) = (th + dth2 * half, dth + b2 * half);
            let (a3, b3) = stage(ts + half, (&q3, &dq3), (&th3, &dth3))?;
            let (q4, dq4) = (q + dq3 * h, dq + a3 * h);
            let (th4, dth4) = (th + dth3 * h, dth + b3 * h);
            let (a4, b4) = stage(ts + h - edge, (&q4, &dq4), (&th4, &dth4))?;
            q += (dq + (dq2 + dq3) * 2.0 + dq4) * (h / 6.0);
            dq += (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
            th += (dth + (dth2 + dth3) * 2.0 + dth4) * (h / 6.0);
            dth += (b1 + (b2 + b3) * 2.0 + b4) * (h / 6.0);
            if let Some(joint) = non_finite(&q, &dq).or_else(|| non_finite(&th, &dth)) {
                return Err(SimError::NonFinite { t: t0, joint });
            }
        }
        (self.q, self.dq, self.theta, self.dtheta) = (q, dq, th, dth);
        self.t = t0 + dt;
        Ok(())
    }

    /// Kinetic energy `½ q̇ᵀ M(q) q̇` \[J\], the rotors' included: the armature of rigid
    /// joints, `½ θ̇ᵀ B θ̇` of elastic ones.
    pub fn kinetic_energy(&self) -> f64 {
        let link = 0.5 * self.dq.dot(&(self.model.mass_matrix(&self.q) * self.dq));
        let motors = self
            .elastic
            .as_ref()
            .map_or(0.0, |e| 0.5 * self.dtheta.dot(&e.motor_inertia.component_mul(&self.dtheta)));
        link + motors
    }

    /// Elastic energy `½ (θ − q)ᵀ K (θ − q)` of the joints' springs \[J\]; 0 for rigid joints.
    pub fn spring_energy(&self) -> f64 {
        self.elastic.as_ref().map_or(0.0, |e| {
            let deflection = self.theta - self.q;
            0.5 * deflection.dot(&e.stiffness.component_mul(&deflection))
        })
    }

    /// Potential energy of gravity `−Σ_k m_k gᵀ c_k` \[J\] (zero with every centre of mass
    /// `c_k` at the base origin), from the body poses.
    pub fn potential_energy(&self) -> f64 {
        let kin = self.model.kinematics(&self.q, &SVector::zeros());
        let gravity = self.model.gravity();
        self.model
            .bodies()
            .iter()
            .zip(kin.body_pose.iter())
            .map(|(body, pose)| {
                -body.mass * gravity.dot(&pose.transform_point(&body.com.into()).coords)
            })
            .sum()
    }

    /// Total mechanical energy \[J\]: [`Plant::kinetic_energy`] plus
    /// [`Plant::potential_energy`] plus [`Plant::spring_energy`].
    pub fn energy(&self) -> f64 {
        self.kinetic_energy() + self.potential_energy() + self.spring_energy()
    }
}

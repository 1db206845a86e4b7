//! The flexible gain check: whether the law, sampled at the control period, stays stable on
//! the robot's elastic joints behind the KRC's joint-torque loop, linearised at rest, over
//! the range of the joints' and the torque loop's parameters.
//!
//! The sampled-data check of [`GainCheck`](super::GainCheck) works on the controller's rigid
//! model, level by level; it cannot see the joints' springs or the torque loop, and on the
//! flexible robot it can say "stable" where the loop is not (a slow torque loop that leaves
//! the links most of the motors' inertia, a controller that assumes too little armature:
//! `docs/flexible-joints.md`). This check linearises the whole loop instead — the elastic
//! plant of [`ElasticJoints`], the torque loop at its servo rate with the motor torque held
//! between its ticks, the law sampled at the control period with the torque held over it,
//! the velocity by differences (and the optional low-pass), and whole cycles of command
//! delay — about the robot at rest at a pose `q*`, and asks whether every pole of the
//! resulting period-to-period map lies inside the unit circle ([`flexible_margin`]).
//!
//! **The linearisation.** With `z = (δq, δq̇, δθ, δθ̇)` about rest at `q*` (the springs
//! deflected to hold gravity):
//!
//! ```text
//! M(q*) δq̈ = K (δθ − δq) + D_J (δθ̇ − δq̇) − G δq          G = ∂g/∂q at q* (the robot's)
//! B δθ̈     = δτ_m − K (δθ − δq) − D_J (δθ̇ − δq̇)
//! δτ_m     = (I − S) δτ_J + S δτ_d − k_s K (δθ̇ − δq̇)       S = B / B_θ, held over a tick
//! δτ_d     = G_c δq_k − g (K_q δq_k + D_q v_k)              the law, held over a period
//! ```
//!
//! (Coriolis and the change of `M` are second order at rest.) The law's joint-space
//! stiffness `K_q` and damping `D_q` are its own Jacobians at `q*` with the desired values
//! held there, by central differences of [`Controller::step`], its gravity model's `G_c`
//! taken out; `g` scales them for the margin. Each tick is exact for the linear plant
//! (the matrix exponential of the plant with the held motor torque), so the map is exact for
//! the linearised loop: no integrator error enters.
//!
//! **Margin.** As in the rigid check, the largest factor `g` on the law's stiffness and
//! damping (not its gravity compensation) with the loop still stable; at most
//! [`MAX_MARGIN`]. A margin below 1 says the loop as configured is unstable at `q*`; 0 that
//! no factor down to 10⁻³ is stable (the instability of a slow torque loop is not one of too
//! much gain: lower gains do not remove it).
//!
//! **Over the range** ([`FlexibleCheck`]). The robot's joint parameters are not published;
//! [`ElasticRange`] gives each a nominal value and a range, and the check runs at the
//! nominal robot and at every corner of the ranges (each ranged parameter at its two ends,
//! all combinations: 2⁶ = 64 corners with every range given), at the first
//! [`ElasticRange::poses`] poses of the rigid check's workspace sequence. Every corner at
//! every pose must be stable at the factors 1 and the margin required; the full margin is
//! searched at the case closest to instability only (failing first, then the largest pole
//! at the required factor). The robot's links are the controller's model without its
//! armature (the armature stands for the motors, which are `B` here); the drive damping is
//! given as a damping ratio `ζ_J` of each joint's mode at the pose,
//! `D_J = 2 ζ_J √(K m_j)` with `1/m_j = 1/B_j + (M⁻¹(q*))_jj`; the torque gain `k_T` sets
//! `B_θ = B / (1 + k_T)`; the servo rate is rounded to whole ticks per control period; a
//! latency of a whole period counts as one cycle of delay, a shorter one as none.
//!
//! **What it leaves out.** Saturation, friction, a latency shorter than a period, the
//! positions' `f32` rounding and noise, the motion (it is an analysis at rest; a trajectory
//! changes `M` and `G` along the way, so check the poses it visits), the inside of the
//! ranges (a loop stable at every corner is not proven stable inside them), and the model
//! error of a wrong gravity model beyond its Jacobian.

use super::ControlError;
use super::hierarchy::Hierarchy;
use super::law::{Controller, Law};
use super::sampled::{MAX_MARGIN, SampledData, workspace_poses};
use crate::model::{ElasticJoints, Model, TorqueController, TorqueLoop};
use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;

/// How the loop samples: the control period, the torque loop's ticks per period, the whole
/// cycles of command delay and the velocity estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexibleLoop {
    /// The control period `T` \[s\], in `(0, MAX_PERIOD]`.
    pub period: f64,
    /// The torque loop's ticks per control period, in `1..=MAX_TICKS`.
    pub ticks: usize,
    /// Whole cycles of command delay, at most `MAX_DELAY` (0: the torque computed from a
    /// measurement acts at once, over the period that measurement starts; a latency within
    /// the period is left out).
    pub delay: usize,
    /// The velocity low-pass's cutoff \[Hz\], finite and above 0 (`None`: plain
    /// differences).
    pub velocity_cutoff_hz: Option<f64>,
}

impl FlexibleLoop {
    /// The longest control period \[s\]: FRI's slowest rate is 10 Hz.
    pub const MAX_PERIOD: f64 = 0.1;
    /// The most torque-loop ticks per period (the matrix exponential is taken once, the
    /// ticks are products; 100 at 1 ms is a 100 kHz loop).
    pub const MAX_TICKS: usize = 100;
    /// The most whole cycles of delay (each adds `N` states to the map).
    pub const MAX_DELAY: usize = 10;

    /// Checks the settings.
    ///
    /// # Errors
    /// [`ControlError::Linearisation`] naming what is out of range.
    fn validate(&self) -> Result<(), ControlError> {
        let bad = |reason: &'static str| Err(ControlError::Linearisation { reason });
        if !(self.period > 0.0 && self.period <= Self::MAX_PERIOD) {
            return bad("the period must be in (0, 0.1] s");
        }
        if !(1..=Self::MAX_TICKS).contains(&self.ticks) {
            return bad("the torque loop's ticks per period must be in 1..=100");
        }
        if self.delay > Self::MAX_DELAY {
            return bad("the delay must be at most 10 cycles");
        }
        if self.velocity_cutoff_hz.is_some_and(|f| !(f.is_finite() && f > 0.0)) {
            return bad("the velocity cutoff must be finite and above 0 Hz");
        }
        Ok(())
    }
}

/// What the check found at one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlexibleMargin {
    /// The largest pole magnitude of the period-to-period map with the law as configured
    /// (`< 1`: stable).
    pub spectral_radius: f64,
    /// The largest factor on the law's stiffness and damping with the loop stable (see the
    /// module; below 1: unstable as configured).
    pub gain_margin: f64,
}

/// Central-difference Jacobian of `f` at `x` (columns per coordinate), step `h`.
fn jacobian<const N: usize>(
    x: &SVector<f64, N>,
    h: f64,
    mut f: impl FnMut(&SVector<f64, N>) -> SVector<f64, N>,
) -> SMatrix<f64, N, N> {
    let mut j = SMatrix::<f64, N, N>::zeros();
    for i in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[i] = h;
        j.set_column(i, &((f(&(x + e)) - f(&(x - e))) / (2.0 * h)));
    }
    j
}

fn dense<const N: usize>(m: &SMatrix<f64, N, N>) -> DMatrix<f64> {
    DMatrix::from_fn(N, N, |i, j| m[(i, j)])
}

/// What does not depend on the joints: the robot's `M⁻¹` and `∂g/∂q` at the pose, and the
/// law linearised there, `τ_d = (G_c − g K_q) δq − g D_q v`.
struct AtRest<const N: usize> {
    m_inv: SMatrix<f64, N, N>,
    robot_gravity: SMatrix<f64, N, N>,
    gravity: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    damping: DMatrix<f64>,
}

impl<const N: usize> AtRest<N> {
    fn new(
        robot: &Model<N>,
        controller: &Controller<N>,
        q: &SVector<f64, N>,
    ) -> Result<Self, ControlError> {
        let bad = |reason: &'static str| ControlError::Linearisation { reason };
        // The law's Jacobians at rest at q, the desired values held there.
        let mut law = controller.clone();
        let desired = law.hold(q);
        let zero = SVector::<f64, N>::zeros();
        let h = 1e-6;
        let dtau_dq = jacobian(q, h, |x| law.step(x, &zero, &desired, None).tau);
        let dtau_ddq = jacobian(&zero, h, |v| law.step(q, v, &desired, None).tau);
        let model_gravity = jacobian(q, h, |x| controller.model().gravity_torque(x));
        let robot_gravity = jacobian(q, h, |x| robot.gravity_torque(x));
        if !(dtau_dq.iter().chain(dtau_ddq.iter()).all(|v| v.is_finite())) {
            return Err(bad("the law's torque is not finite about the pose"));
        }
        let m_inv = robot
            .mass_matrix(q)
            .cholesky()
            .ok_or_else(|| bad("the robot's mass matrix is not positive definite"))?
            .inverse();
        // τ = g_c(q) + (∂τ/∂q − G_c) δq + ∂τ/∂q̇ v: the law's impedance without its gravity.
        Ok(Self {
            m_inv,
            robot_gravity,
            gravity: dense(&model_gravity),
            stiffness: dense(&(model_gravity - dtau_dq)),
            damping: dense(&(-dtau_ddq)),
        })
    }
}

/// The linearised loop at one pose for one set of joints, ready to be evaluated for any
/// gain factor.
struct Linearised<'a, const N: usize> {
    law: &'a AtRest<N>,
    /// The plant over one control period with the torque loop closed: `z ← Z z + W τ_d`.
    z: DMatrix<f64>,
    w: DMatrix<f64>,
    /// `α` of the velocity low-pass (1 without one).
    alpha: f64,
    period: f64,
    delay: usize,
}

impl<'a, const N: usize> Linearised<'a, N> {
    /// `sampling` validated.
    fn new(
        law: &'a AtRest<N>,
        joints: &ElasticJoints<N>,
        torque_loop: &TorqueController<N>,
        sampling: &FlexibleLoop,
    ) -> Self {
        let n = N;
        // The plant: ż = A z + Bc τ_m, z = (q, q̇, θ, θ̇).
        let m_inv = law.m_inv;
        let k = SMatrix::<f64, N, N>::from_diagonal(&joints.stiffness);
        let d = SMatrix::<f64, N, N>::from_diagonal(&joints.damping);
        let b_inv = SMatrix::<f64, N, N>::from_diagonal(&joints.motor_inertia.map(|b| 1.0 / b));
        let (scale, rate_gain) = torque_loop.gains();
        let s = SMatrix::<f64, N, N>::from_diagonal(&scale);
        let ks = SMatrix::<f64, N, N>::from_diagonal(&rate_gain);
        let mut a = DMatrix::<f64>::zeros(5 * n, 5 * n);
        let block = |a: &mut DMatrix<f64>, r: usize, c: usize, m: &SMatrix<f64, N, N>| {
            a.view_mut((r * n, c * n), (n, n)).copy_from(&dense(m));
        };
        let id = SMatrix::<f64, N, N>::identity();
        block(&mut a, 0, 1, &id);
        block(&mut a, 1, 0, &(-(m_inv * (k + law.robot_gravity))));
        block(&mut a, 1, 1, &(-(m_inv * d)));
        block(&mut a, 1, 2, &(m_inv * k));
        block(&mut a, 1, 3, &(m_inv * d));
        block(&mut a, 2, 3, &id);
        block(&mut a, 3, 0, &(b_inv * k));
        block(&mut a, 3, 1, &(b_inv * d));
        block(&mut a, 3, 2, &(-(b_inv * k)));
        block(&mut a, 3, 3, &(-(b_inv * d)));
        // The held motor torque (block column 4) drives the motors.
        block(&mut a, 3, 4, &b_inv);
        let tick = sampling.period / sampling.ticks as f64;
        let e = (a * tick).exp();
        let phi = e.view((0, 0), (4 * n, 4 * n)).into_owned();
        let gamma = e.view((0, 4 * n), (4 * n, n)).into_owned();
        // τ_m = F z + S τ_d, with τ_J = K (θ − q) + D_J (θ̇ − q̇) and τ̇_J = K (θ̇ − q̇).
        let i_s = id - s;
        let mut f = DMatrix::<f64>::zeros(n, 4 * n);
        f.view_mut((0, 0), (n, n)).copy_from(&dense(&(-(i_s * k))));
        f.view_mut((0, n), (n, n)).copy_from(&dense(&(-(i_s * d) + ks * k)));
        f.view_mut((0, 2 * n), (n, n)).copy_from(&dense(&(i_s * k)));
        f.view_mut((0, 3 * n), (n, n)).copy_from(&dense(&(i_s * d - ks * k)));
        let p = &phi + &gamma * f;
        let qd = &gamma * dense(&s);
        let mut z = DMatrix::<f64>::identity(4 * n, 4 * n);
        let mut w = DMatrix::<f64>::zeros(4 * n, n);
        for _ in 0..sampling.ticks {
            w = &p * w + &qd;
            z = &p * z;
        }
        let alpha = sampling
            .velocity_cutoff_hz
            .map_or(1.0, |f| 1.0 - (-std::f64::consts::TAU * f * sampling.period).exp());
        Self { law, z, w, alpha, period: sampling.period, delay: sampling.delay }
    }

    /// The period-to-period map with the law's impedance scaled by `g`, on the state
    /// `(z, q_{k−1}, y_{k−1}, the delayed torques, oldest first)`.
    fn map(&self, g: f64) -> DMatrix<f64> {
        let n = N;
        let size = 6 * n + self.delay * n;
        // v_k = y_k = (1 − α) y_{k−1} + (α / T)(q_k − q_{k−1}), q_k = z[0..n].
        let mut y = DMatrix::<f64>::zeros(n, size);
        let c = self.alpha / self.period;
        for i in 0..n {
            y[(i, i)] = c;
            y[(i, 4 * n + i)] = -c;
            y[(i, 5 * n + i)] = 1.0 - self.alpha;
        }
        // τ_k = (G_c − g K_q) q_k − g D_q y_k.
        let mut tau = -(&self.law.damping * &y) * g;
        let qk = &self.law.gravity - &self.law.stiffness * g;
        for i in 0..n {
            for j in 0..n {
                tau[(i, j)] += qk[(i, j)];
            }
        }
        let mut map = DMatrix::<f64>::zeros(size, size);
        // The torque that acts this period: τ_k, or the oldest one waiting.
        let applied = if self.delay == 0 {
            tau.clone()
        } else {
            let mut oldest = DMatrix::<f64>::zeros(n, size);
            for i in 0..n {
                oldest[(i, 6 * n + i)] = 1.0;
            }
            oldest
        };
        let mut plant = &self.w * applied;
        for j in 0..4 * n {
            for i in 0..4 * n {
                plant[(i, j)] += self.z[(i, j)];
            }
        }
        map.view_mut((0, 0), (4 * n, size)).copy_from(&plant);
        for i in 0..n {
            map[(4 * n + i, i)] = 1.0; // q_{k−1} ← q_k
        }
        map.view_mut((5 * n, 0), (n, size)).copy_from(&y);
        if self.delay > 0 {
            for slot in 0..self.delay - 1 {
                for i in 0..n {
                    map[(6 * n + slot * n + i, 6 * n + (slot + 1) * n + i)] = 1.0;
                }
            }
            map.view_mut((6 * n + (self.delay - 1) * n, 0), (n, size)).copy_from(&tau);
        }
        map
    }

    fn spectral_radius(&self, g: f64) -> f64 {
        self.map(g).complex_eigenvalues().iter().map(|l| l.norm()).fold(0.0, f64::max)
    }

    fn stable(&self, g: f64) -> bool {
        self.spectral_radius(g) < 1.0
    }

    /// The margin (see the module): bracket the edge by doubling (or halving), then bisect
    /// it geometrically.
    fn margin(&self) -> FlexibleMargin {
        let spectral_radius = self.spectral_radius(1.0);
        let (mut lo, mut hi) = if spectral_radius < 1.0 {
            let mut g = 1.0;
            while g < MAX_MARGIN && self.stable(2.0 * g) {
                g *= 2.0;
            }
            if g >= MAX_MARGIN {
                return FlexibleMargin { spectral_radius, gain_margin: MAX_MARGIN };
            }
            (g, 2.0 * g)
        } else {
            let mut g = 1.0;
            while g > 1e-3 && !self.stable(0.5 * g) {
                g *= 0.5;
            }
            if g <= 1e-3 {
                return FlexibleMargin { spectral_radius, gain_margin: 0.0 };
            }
            (0.5 * g, g)
        };
        for _ in 0..20 {
            let mid = (lo * hi).sqrt();
            if self.stable(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        FlexibleMargin { spectral_radius, gain_margin: lo }
    }
}

/// The check at rest at `q`: the robot of links `robot` (its true model, without armature)
/// on `joints` behind `torque_loop`, with `controller` sampled as `sampling` says.
///
/// # Errors
/// [`ControlError::Linearisation`] for a period, ticks, delay or cutoff out of range, a
/// robot mass matrix that is not positive definite, or a law whose torque is not finite
/// about `q`.
pub fn flexible_margin<const N: usize>(
    robot: &Model<N>,
    joints: &ElasticJoints<N>,
    torque_loop: &TorqueController<N>,
    controller: &Controller<N>,
    sampling: &FlexibleLoop,
    q: &SVector<f64, N>,
) -> Result<FlexibleMargin, ControlError> {
    sampling.validate()?;
    let law = AtRest::new(robot, controller, q)?;
    Ok(Linearised::new(&law, joints, torque_loop, sampling).margin())
}

/// One parameter of [`ElasticRange`]: its nominal value and the range the check holds over
/// (`min = max = nominal`: no range).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Span {
    /// The nominal value.
    pub nominal: f64,
    /// The range's lower end.
    pub min: f64,
    /// The range's upper end.
    pub max: f64,
}

impl Span {
    /// A value with the range `[min, max]`.
    pub const fn new(nominal: f64, min: f64, max: f64) -> Self {
        Self { nominal, min, max }
    }

    /// The values the corners take: both ends, or the one value without a range.
    fn ends(&self) -> Vec<f64> {
        if self.min < self.max { vec![self.min, self.max] } else { vec![self.nominal] }
    }

    /// Checks `lowest ≤ min ≤ nominal ≤ max ≤ highest`, all finite.
    fn validate(
        &self,
        key: &str,
        lowest: f64,
        highest: f64,
        unit: &str,
    ) -> Result<(), ControlError> {
        let within = |v: f64| v.is_finite() && (lowest..=highest).contains(&v);
        if !within(self.nominal) {
            return Err(ControlError::Config {
                key: key.into(),
                value: format!("{:?}", self.nominal),
                reason: format!("must be in [{lowest}, {highest}] {unit}"),
            });
        }
        if !(within(self.min)
            && within(self.max)
            && self.min <= self.nominal
            && self.nominal <= self.max)
        {
            return Err(ControlError::Config {
                key: format!("{key}_range"),
                value: format!("[{:?}, {:?}]", self.min, self.max),
                reason: format!(
                    "must be [min, max] with {lowest} ≤ min ≤ {key} ({}) ≤ max ≤ {highest} {unit}",
                    self.nominal
                ),
            });
        }
        Ok(())
    }
}

/// The robot's elastic joints and the KRC's torque loop as the flexible check takes them:
/// each parameter a nominal value and the range the check holds over
/// (`docs/flexible-joints.md` gives the sources), the poses and the margin required.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticRange<const N: usize> {
    /// The joint stiffness `K` of every joint \[N·m/rad\], in \[10, 1e8\].
    pub stiffness: Span,
    /// The drive damping as a damping ratio `ζ_J` of each joint's mode at the pose (see the
    /// module), in \[0, 1\].
    pub damping_ratio: Span,
    /// The nominal motor inertia `B` per joint \[kg·m²\], each in \[1e-6, 100\].
    pub motor_inertia: [f64; N],
    /// The factor on every `B` (nominal 1), in \[0.01, 100\].
    pub motor_inertia_factor: Span,
    /// The torque loop's gain `k_T` (`B_θ = B / (1 + k_T)`), in \[0, 100\].
    pub torque_gain: Span,
    /// The torque loop's damping ratio `ζ` against a clamped link, in \[0, 4\].
    pub torque_damping_ratio: Span,
    /// The torque loop's rate \[Hz\], in \[100, 1e5\] (rounded to whole ticks per period).
    pub servo_rate: Span,
    /// How many of the rigid check's workspace poses (the first of its sequence) are
    /// checked, 1..=1000.
    pub poses: usize,
    /// The margin every corner at every pose must keep, in \[1, 100\].
    pub gain_margin: f64,
}

impl<const N: usize> ElasticRange<N> {
    /// Checks every value against the bounds of its field.
    ///
    /// # Errors
    /// [`ControlError::Config`] naming the key (`stiffness`, `stiffness_range`, …,
    /// `motor_inertia[j]`, `poses`, `gain_margin`) and the value.
    pub fn validate(&self) -> Result<(), ControlError> {
        self.stiffness.validate("stiffness", 10.0, 1e8, "[N·m/rad]")?;
        self.damping_ratio.validate("damping_ratio", 0.0, 1.0, "")?;
        self.motor_inertia_factor.validate("motor_inertia_factor", 0.01, 100.0, "")?;
        if self.motor_inertia_factor.nominal != 1.0 {
            return Err(ControlError::Config {
                key: "motor_inertia_factor".into(),
                value: format!("{:?}", self.motor_inertia_factor.nominal),
                reason: "the nominal factor is 1: the nominal inertias are motor_inertia".into(),
            });
        }
        self.torque_gain.validate("torque_gain", 0.0, 100.0, "")?;
        self.torque_damping_ratio.validate("torque_damping_ratio", 0.0, 4.0, "")?;
        self.servo_rate.validate("servo_rate", 100.0, 1e5, "[Hz]")?;
        if let Some(j) = self.motor_inertia.iter().position(|b| !(1e-6..=100.0).contains(b)) {
            return Err(ControlError::Config {
                key: format!("motor_inertia[{j}]"),
                value: format!("{:?}", self.motor_inertia[j]),
                reason: "must be in [1e-6, 100] [kg·m²]".into(),
            });
        }
        if !(1..=1000).contains(&self.poses) {
            return Err(ControlError::Config {
                key: "poses".into(),
                value: self.poses.to_string(),
                reason: "from 1 to 1000 poses".into(),
            });
        }
        if !(1.0..=100.0).contains(&self.gain_margin) {
            return Err(ControlError::Config {
                key: "gain_margin".into(),
                value: format!("{:?}", self.gain_margin),
                reason: "a factor in [1, 100]".into(),
            });
        }
        Ok(())
    }

    /// The nominal robot and every corner of the ranges (each ranged parameter at its two
    /// ends), nominal first.
    pub fn corners(&self) -> Vec<Corner> {
        let nominal = Corner {
            stiffness: self.stiffness.nominal,
            damping_ratio: self.damping_ratio.nominal,
            motor_inertia_factor: 1.0,
            torque_gain: self.torque_gain.nominal,
            torque_damping_ratio: self.torque_damping_ratio.nominal,
            servo_rate: self.servo_rate.nominal,
        };
        let mut corners = vec![nominal];
        for k in self.stiffness.ends() {
            for zeta_j in self.damping_ratio.ends() {
                for b in self.motor_inertia_factor.ends() {
                    for k_t in self.torque_gain.ends() {
                        for zeta in self.torque_damping_ratio.ends() {
                            for rate in self.servo_rate.ends() {
                                corners.push(Corner {
                                    stiffness: k,
                                    damping_ratio: zeta_j,
                                    motor_inertia_factor: b,
                                    torque_gain: k_t,
                                    torque_damping_ratio: zeta,
                                    servo_rate: rate,
                                });
                            }
                        }
                    }
                }
            }
        }
        corners.dedup();
        corners
    }
}

/// One point of an [`ElasticRange`]: a value of every parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Corner {
    /// `K` \[N·m/rad\].
    pub stiffness: f64,
    /// `ζ_J`.
    pub damping_ratio: f64,
    /// The factor on the nominal `B`.
    pub motor_inertia_factor: f64,
    /// `k_T`.
    pub torque_gain: f64,
    /// `ζ` of the torque loop.
    pub torque_damping_ratio: f64,
    /// The torque loop's rate \[Hz\].
    pub servo_rate: f64,
}

impl Corner {
    /// The joints and the torque loop of this corner on `robot` (links only) at `q`.
    ///
    /// # Errors
    /// [`ControlError::Elastic`] for parameters the joints or the loop refuse;
    /// [`ControlError::Linearisation`] for a mass matrix that is not positive definite.
    pub fn joints<const N: usize>(
        &self,
        robot: &Model<N>,
        motor_inertia: &[f64; N],
        q: &SVector<f64, N>,
    ) -> Result<(ElasticJoints<N>, TorqueController<N>), ControlError> {
        let m_inv = robot.mass_matrix(q).cholesky().map(|c| c.inverse()).ok_or(
            ControlError::Linearisation {
                reason: "the robot's mass matrix is not positive definite",
            },
        )?;
        let b = SVector::<f64, N>::from_fn(|j, _| motor_inertia[j] * self.motor_inertia_factor);
        let k = SVector::<f64, N>::from_element(self.stiffness);
        // D_J = 2 ζ_J √(K m_j), 1/m_j = 1/B_j + (M⁻¹)_jj: the joint's mode at q.
        let damping = SVector::<f64, N>::from_fn(|j, _| {
            2.0 * self.damping_ratio * (k[j] / (1.0 / b[j] + m_inv[(j, j)])).sqrt()
        });
        let joints = ElasticJoints { stiffness: k, damping, motor_inertia: b };
        joints.validate()?;
        let spec = TorqueLoop {
            apparent_inertia: b / (1.0 + self.torque_gain),
            damping_ratio: SVector::from_element(self.torque_damping_ratio),
        };
        Ok((joints, spec.controller(&joints)?))
    }

    /// The sampling of the loop at `sampled`'s period: the servo rate in whole ticks, a
    /// latency of a whole period as one cycle of delay.
    pub fn sampling(&self, sampled: &SampledData) -> FlexibleLoop {
        let ticks = (self.servo_rate * sampled.period).round().max(1.0) as usize;
        FlexibleLoop {
            period: sampled.period,
            ticks,
            delay: usize::from(sampled.latency >= sampled.period),
            velocity_cutoff_hz: sampled.velocity_cutoff_hz,
        }
    }

    /// Whether the KRC's torque loop of `joints` alone is stable on each joint's own mode:
    /// the two-mass system of its motor `B_j` and a link of inertia `1 / (M⁻¹)_jj`
    /// (`link_inverse_inertia`, at the pose) with `τ_d = 0`, at `ticks` per `period`. In the
    /// spring's deflection `δ = θ − q` it is `δ̈ = τ_m / B − (1/B + (M⁻¹)_jj) τ_J`,
    /// `τ_J = K δ + D_J δ̇`, `τ_m = (1 − S) τ_J − k_s K δ̇` held over a tick: both poles of each joint
    /// must lie inside the unit circle. A corner where they do not is no robot a KRC runs (the
    /// KRC's decentralised loop would be unstable without lwrd): the check leaves it out and
    /// counts it.
    pub fn torque_loop_stable<const N: usize>(
        joints: &ElasticJoints<N>,
        torque_loop: &TorqueController<N>,
        sampling: &FlexibleLoop,
        link_inverse_inertia: &SVector<f64, N>,
    ) -> bool {
        let tick = sampling.period / sampling.ticks as f64;
        let (scale, rate_gain) = torque_loop.gains();
        (0..N).all(|j| {
            let (k, d, b) = (joints.stiffness[j], joints.damping[j], joints.motor_inertia[j]);
            let c = 1.0 / b + link_inverse_inertia[j];
            let a = nalgebra::Matrix3::new(0.0, 1.0, 0.0, -k * c, -d * c, 1.0 / b, 0.0, 0.0, 0.0);
            let e = (a * tick).exp();
            let f = nalgebra::RowVector2::new(
                (1.0 - scale[j]) * k,
                (1.0 - scale[j]) * d - rate_gain[j] * k,
            );
            let phi = e.fixed_view::<2, 2>(0, 0) + e.fixed_view::<2, 1>(0, 2) * f;
            phi.complex_eigenvalues().iter().all(|l| l.norm() < 1.0)
        })
    }

    /// What sets this corner apart from `nominal`, e.g. `torque_gain = 0.5, motor_inertia
    /// ×3` (`the nominal robot` when nothing does).
    pub fn label(&self, nominal: &Self) -> String {
        let mut parts = Vec::new();
        let mut differs = |name: &str, v: f64, n: f64, unit: &str| {
            if v != n {
                parts.push(format!("{name} = {v}{unit}"));
            }
        };
        differs("stiffness", self.stiffness, nominal.stiffness, " N·m/rad");
        differs("damping_ratio", self.damping_ratio, nominal.damping_ratio, "");
        differs("torque_gain", self.torque_gain, nominal.torque_gain, "");
        differs(
            "torque_damping_ratio",
            self.torque_damping_ratio,
            nominal.torque_damping_ratio,
            "",
        );
        differs("servo_rate", self.servo_rate, nominal.servo_rate, " Hz");
        if self.motor_inertia_factor != 1.0 {
            let f = self.motor_inertia_factor;
            parts.push(if f > 1.0 {
                format!("motor_inertia ×{f:.3}")
            } else {
                format!("motor_inertia ÷{:.3}", 1.0 / f)
            });
        }
        if parts.is_empty() { "the nominal robot".into() } else { parts.join(", ") }
    }
}

/// The case closest to instability: a corner at a pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlexibleCase {
    /// What sets the corner apart from the nominal robot ([`Corner::label`]).
    pub label: String,
    /// The corner.
    pub corner: Corner,
    /// The pose's number in the workspace sequence (from 1).
    pub pose: usize,
    /// The pose \[rad\].
    pub q: Vec<f64>,
    /// The largest pole magnitude with the law as configured.
    pub spectral_radius: f64,
    /// The gain margin there (at most [`MAX_MARGIN`]).
    pub margin: f64,
}

/// The flexible check's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlexibleCheck {
    /// `T` \[s\].
    pub period: f64,
    /// The margin required.
    pub required: f64,
    /// Poses checked.
    pub poses: usize,
    /// Poses left out as singular.
    pub singular_poses: usize,
    /// Corners (the nominal robot included) at each pose.
    pub corners: usize,
    /// Corners left out at some pose because the KRC's torque loop alone is unstable there
    /// against clamped links ([`Corner::torque_loop_stable`]): no KRC runs such a loop.
    pub unstable_torque_loop: usize,
    /// The case closest to instability (`None`: every pose singular).
    pub worst: Option<FlexibleCase>,
}

impl FlexibleCheck {
    /// Runs the check of `hierarchy` (with its gains now) under `law` on `model`'s links
    /// (its armature left out) at `sampled`'s period, latency and velocity filter, over
    /// `elastic`'s corners at its first `elastic.poses` poses of the rigid check's
    /// workspace sequence. The control period is `sampled.period`: to check at the period
    /// the KRC reports, pass a [`SampledData`] with it.
    ///
    /// # Errors
    /// [`ControlError::Config`] for a value of `elastic` out of its bounds;
    /// [`ControlError::Linearisation`] or [`ControlError::Elastic`] where the loop cannot be
    /// linearised (a period above 0.1 s, more than 100 servo ticks per period).
    ///
    /// # Panics
    /// For a robot of more than 16 joints (the workspace sequence's bases).
    pub fn run<const N: usize>(
        model: &Model<N>,
        hierarchy: &Hierarchy<N>,
        law: Law,
        sampled: &SampledData,
        elastic: &ElasticRange<N>,
    ) -> Result<Self, ControlError> {
        let poses = workspace_poses(model, elastic.poses);
        Self::at_poses(model, hierarchy, law, sampled, elastic, &poses)
    }

    /// The check at the given poses.
    ///
    /// # Errors
    /// As [`FlexibleCheck::run`].
    pub fn at_poses<const N: usize>(
        model: &Model<N>,
        hierarchy: &Hierarchy<N>,
        law: Law,
        sampled: &SampledData,
        elastic: &ElasticRange<N>,
        poses: &[SVector<f64, N>],
    ) -> Result<Self, ControlError> {
        elastic.validate()?;
        let required = elastic.gain_margin;
        let mut robot = model.clone();
        robot.set_armature([0.0; N]).map_err(|_| ControlError::Linearisation {
            reason: "the model's armature cannot be taken out",
        })?;
        let mut controller = Controller::new(model.clone(), hierarchy.clone(), law);
        let corners = elastic.corners();
        // The worst case so far: (fails, radius at the required factor), the case, its loop's
        // inputs for the margin search.
        let mut worst: Option<((bool, f64), usize, usize)> = None;
        let mut singular = 0;
        let mut infeasible = std::collections::BTreeSet::new();
        for (p, q) in poses.iter().enumerate() {
            let desired = controller.hold(q);
            if !controller.step(q, &SVector::zeros(), &desired, None).well_conditioned {
                singular += 1;
                continue;
            }
            let at_rest = AtRest::new(&robot, &controller, q)?;
            let link = at_rest.m_inv.diagonal();
            for (c, corner) in corners.iter().enumerate() {
                let (joints, torque_loop) = corner.joints(&robot, &elastic.motor_inertia, q)?;
                let sampling = corner.sampling(sampled);
                sampling.validate()?;
                // The nominal robot is never left out: its loop must hold.
                if c > 0 && !Corner::torque_loop_stable(&joints, &torque_loop, &sampling, &link) {
                    infeasible.insert(c);
                    continue;
                }
                let lin = Linearised::new(&at_rest, &joints, &torque_loop, &sampling);
                let radius = lin.spectral_radius(required);
                let fails = !(radius < 1.0 && lin.stable(1.0));
                let key = (fails, radius);
                let closer = worst.as_ref().is_none_or(|(w, _, _)| {
                    (key.0 && !w.0) || (key.0 == w.0 && key.1.total_cmp(&w.1).is_gt())
                });
                if closer {
                    worst = Some((key, p, c));
                }
            }
        }
        let worst = match worst {
            None => None,
            Some(((fails, _), p, c)) => {
                let (q, corner) = (&poses[p], &corners[c]);
                let at_rest = AtRest::new(&robot, &controller, q)?;
                let (joints, torque_loop) = corner.joints(&robot, &elastic.motor_inertia, q)?;
                let found =
                    Linearised::new(&at_rest, &joints, &torque_loop, &corner.sampling(sampled))
                        .margin();
                // A failing case is reported below the requirement whatever the search found.
                let margin = if fails {
                    found.gain_margin.min(required * (1.0 - 1e-9))
                } else {
                    found.gain_margin
                };
                Some(FlexibleCase {
                    label: corner.label(&corners[0]),
                    corner: *corner,
                    pose: p + 1,
                    q: q.iter().copied().collect(),
                    spectral_radius: found.spectral_radius,
                    margin,
                })
            }
        };
        Ok(Self {
            period: sampled.period,
            required,
            poses: poses.len(),
            singular_poses: singular,
            corners: corners.len(),
            unstable_torque_loop: infeasible.len(),
            worst,
        })
    }

    /// Whether every corner at every pose has the margin required.
    pub fn passed(&self) -> bool {
        self.worst.as_ref().is_none_or(|w| w.margin >= self.required)
    }

    /// `Ok` when every corner at every pose has the margin required.
    ///
    /// # Errors
    /// [`ControlError::FlexibleMargin`] naming the corner, the pose and the margin.
    pub fn verify(&self) -> Result<(), ControlError> {
        match &self.worst {
            Some(w) if w.margin.is_nan() || w.margin < self.required => {
                Err(ControlError::FlexibleMargin {
                    corner: w.label.clone(),
                    pose: w.pose,
                    q: w.q.clone(),
                    margin: w.margin,
                    required: self.required,
                    period: self.period,
                    spectral_radius: w.spectral_radius,
                })
            }
            _ => Ok(()),
        }
    }

    /// One line: `worst margin 4.31 at stiffness = 3000 N·m/rad (pose 2) over 65 corners at 8
    /// poses`.
    pub fn summary(&self) -> String {
        match &self.worst {
            None => format!("no pose checked ({} singular)", self.singular_poses),
            Some(w) => format!(
                "worst margin {:.2} at {} (pose {}) over {} corners at {} poses ({} corners left \
                 out: the torque loop alone unstable)",
                w.margin,
                w.label,
                w.pose,
                self.corners,
                self.poses - self.singular_poses,
                self.unstable_torque_loop
            ),
        }
    }
}

//! The flexible robot's closed loop, linearised at rest: whether the law, sampled at the
//! control period, stays stable on elastic joints behind the KRC's joint-torque loop.
//!
//! The sampled-data gain check of [`crate::control::GainCheck`] works on the controller's
//! rigid model, level by level; it cannot see the joints' springs or the torque loop, and on
//! the flexible robot it can say "stable" where the loop is not (a slow torque loop that
//! leaves the links most of the motors' inertia, a controller that assumes too little
//! armature: `docs/flexible-joints.md`). This check linearises the whole loop instead — the
//! plant of [`crate::sim::elastic`], the torque loop at its servo rate with the motor torque
//! held between its ticks, the law sampled at the control period with the torque held over
//! it, the velocity by differences (and the optional low-pass), and whole cycles of command
//! delay — about the robot at rest at a pose `q*`, and asks whether every pole of the
//! resulting period-to-period map lies inside the unit circle.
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
//! [`crate::control::MAX_MARGIN`]. A margin below 1 says the loop as configured is unstable
//! at `q*`; 0 that no factor down to 10⁻³ is stable (the instability of a slow torque loop
//! is not one of too much gain: lower gains do not remove it).
//!
//! **What it leaves out.** Saturation, friction (the study's robots have none), a latency
//! shorter than a period, the positions' `f32` rounding and noise, the motion (it is an analysis at rest; a trajectory
//! changes `M` and `G` along the way, so check the poses it visits), and the model error of
//! a wrong gravity model beyond its Jacobian.

use super::SimError;
use super::elastic::{ElasticJoints, TorqueController};
use super::plant::Plant;
use crate::control::{Controller, MAX_MARGIN};
use crate::model::Model;
use nalgebra::{DMatrix, SMatrix, SVector};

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

/// The linearised loop at one pose, ready to be evaluated for any gain factor.
struct Linearised {
    /// The plant over one control period with the torque loop closed: `z ← Z z + W τ_d`.
    z: DMatrix<f64>,
    w: DMatrix<f64>,
    /// The law: `τ_d = (G_c − g K_q) δq − g D_q v`.
    gravity: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    damping: DMatrix<f64>,
    /// `α` of the velocity low-pass (1 without one).
    alpha: f64,
    period: f64,
    delay: usize,
    n: usize,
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

impl Linearised {
    fn new<const N: usize>(
        robot: &Model<N>,
        joints: &ElasticJoints<N>,
        torque_loop: &TorqueController<N>,
        controller: &Controller<N>,
        sampling: &FlexibleLoop,
        q: &SVector<f64, N>,
    ) -> Result<Self, SimError> {
        let bad = |reason: &'static str| SimError::BadLinearisation { reason };
        if !(sampling.period > 0.0 && sampling.period <= FlexibleLoop::MAX_PERIOD) {
            return Err(bad("the period must be in (0, 0.1] s"));
        }
        if !(1..=FlexibleLoop::MAX_TICKS).contains(&sampling.ticks) {
            return Err(bad("the torque loop's ticks per period must be in 1..=100"));
        }
        if sampling.delay > FlexibleLoop::MAX_DELAY {
            return Err(bad("the delay must be at most 10 cycles"));
        }
        if sampling.velocity_cutoff_hz.is_some_and(|f| !(f.is_finite() && f > 0.0)) {
            return Err(bad("the velocity cutoff must be finite and above 0 Hz"));
        }
        let n = N;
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
        // The plant: ż = A z + Bc τ_m, z = (q, q̇, θ, θ̇).
        let m_inv = robot
            .mass_matrix(q)
            .cholesky()
            .ok_or_else(|| bad("the robot's mass matrix is not positive definite"))?
            .inverse();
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
        block(&mut a, 1, 0, &(-(m_inv * (k + robot_gravity))));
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
        // τ = g_c(q) + (∂τ/∂q − G_c) δq + ∂τ/∂q̇ v: the law's impedance without its gravity.
        Ok(Self {
            z,
            w,
            gravity: dense(&model_gravity),
            stiffness: dense(&(model_gravity - dtau_dq)),
            damping: dense(&(-dtau_ddq)),
            alpha,
            period: sampling.period,
            delay: sampling.delay,
            n,
        })
    }

    /// The period-to-period map with the law's impedance scaled by `g`, on the state
    /// `(z, q_{k−1}, y_{k−1}, the delayed torques, oldest first)`.
    fn map(&self, g: f64) -> DMatrix<f64> {
        let n = self.n;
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
        let mut tau = -(&self.damping * &y) * g;
        let qk = &self.gravity - &self.stiffness * g;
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
}

/// The check at rest at `q`: `plant`'s robot (its true model and elastic joints) behind
/// `torque_loop`, with `controller` sampled as `sampling` says.
///
/// # Errors
/// [`SimError::NotElastic`] for a plant with rigid joints; [`SimError::BadLinearisation`]
/// for a period that is not positive, a robot mass matrix that is not positive definite, or
/// a law whose torque is not finite about `q`.
pub fn flexible_margin<const N: usize>(
    plant: &Plant<N>,
    torque_loop: &TorqueController<N>,
    controller: &Controller<N>,
    sampling: &FlexibleLoop,
    q: &SVector<f64, N>,
) -> Result<FlexibleMargin, SimError> {
    let joints = plant.elastic().ok_or(SimError::NotElastic)?;
    let loop_ = Linearised::new(plant.model(), joints, torque_loop, controller, sampling, q)?;
    let spectral_radius = loop_.spectral_radius(1.0);
    // Bracket the edge by doubling (or halving), then bisect it geometrically.
    let (mut lo, mut hi) = if spectral_radius < 1.0 {
        let mut g = 1.0;
        while g < MAX_MARGIN && loop_.stable(2.0 * g) {
            g *= 2.0;
        }
        if g >= MAX_MARGIN {
            return Ok(FlexibleMargin { spectral_radius, gain_margin: MAX_MARGIN });
        }
        (g, 2.0 * g)
    } else {
        let mut g = 1.0;
        while g > 1e-3 && !loop_.stable(0.5 * g) {
            g *= 0.5;
        }
        if g <= 1e-3 {
            return Ok(FlexibleMargin { spectral_radius, gain_margin: 0.0 });
        }
        (0.5 * g, g)
    };
    for _ in 0..20 {
        let mid = (lo * hi).sqrt();
        if loop_.stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(FlexibleMargin { spectral_radius, gain_margin: lo })
}

//! The control step: the hierarchical impedance tracking law (25)–(33) of Dietrich & Ott and
//! its baseline, feedback linearisation (60), behind one interface.
//!
//! Hierarchical law, with `v = B ẋ`, stacked over the levels (`docs/control-law.md` §5):
//!
//! ```text
//! τ   = g + τ_μ + J̄ᵀ F
//! τ_μ = J̄ᵀ (μ − blockdiag μ) v                                   (26), power-conserving
//! F   = Λ (B ẍ_des + Ḃ ẋ_des) + blockdiag(μ) B ẋ_des − D (ẋ − ẋ_des) − K x̃ − F_ext   (32)
//! ```
//!
//! The `B`, `Ḃ` parts below the diagonal are the γ terms (29)–(31) (the desired motion of
//! the higher levels); without γ, `F = Λ ẍ_des + blockdiag(μ) ẋ_des − D ẋ̃ − K x̃ − F_ext`.
//! `F_ext = 0` in case 1 and `(E − I) F_ẋ^ext` in case 2 of (33), `F_ẋ^ext = A⁻ᵀ τ_ext`.
//!
//! Feedback linearisation gives every level `Λ_des ẍ̃ + D ẋ̃ + K x̃ = F_ẋ^ext` with
//! `Λ_des = I` (the paper's choice): `ẍ_cmd = ẍ_des + Λ_des⁻¹ (−D ẋ̃ − K x̃ + ρ F_ẋ^ext)`,
//! `τ = M A⁻¹ (ẍ_cmd − Ȧ q̇) + C q̇ + g − ρ τ_ext` with the feedback gain `ρ` of the
//! measured external torque (1, 0.95 or 0 in the paper). With the same model this equals the
//! decoupled-coordinates form `g + J̄ᵀ (Λ v̇_cmd + μ v)`.

use super::decoupling::{Decoupling, Singularity};
use super::hierarchy::{Damping, Hierarchy};
use crate::model::{Model, Workspace};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion};

/// Which control law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// The hierarchical impedance tracking law (25)–(33).
    Hierarchical {
        /// Feed the higher levels' desired motion forward (the γ terms); `false` for the
        /// paper's Fig. 19 comparison.
        gamma: bool,
        /// Case 2 of (33): compensate the external forces of the lower levels (needs
        /// `τ_ext`); `false` is case 1.
        compensate_external: bool,
    },
    /// Feedback linearisation (60) with `Λ_des = I` and a feedback gain on `τ_ext`.
    FeedbackLinearisation {
        /// `ρ`: 1 (full), 0.95 (the paper's 5 % error) or 0 (none).
        external_feedback: f64,
    },
}

impl Default for Law {
    fn default() -> Self {
        Law::Hierarchical { gamma: true, compensate_external: false }
    }
}

/// The desired trajectory of every level at one instant, stacked like the task rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Desired<const N: usize> {
    /// Desired coordinates `x_des` (translation \[m\], planar angle \[rad\], joints [rad or m]);
    /// an orientation level's rows are unused (see `orientation`).
    pub x: SVector<f64, N>,
    /// Desired orientation of each orientation level, indexed by level (others unused).
    pub orientation: [UnitQuaternion<f64>; N],
    /// Desired velocity `ẋ_des` (angular velocity [rad/s] for orientation levels).
    pub dx: SVector<f64, N>,
    /// Desired acceleration `ẍ_des`.
    pub ddx: SVector<f64, N>,
}

impl<const N: usize> Default for Desired<N> {
    fn default() -> Self {
        Self {
            x: SVector::zeros(),
            orientation: [UnitQuaternion::identity(); N],
            dx: SVector::zeros(),
            ddx: SVector::zeros(),
        }
    }
}

/// What one step produced: the torque and the per-level quantities worth recording.
#[derive(Debug, Clone, Copy)]
pub struct Output<const N: usize> {
    /// Commanded joint torque `τ` [N·m, N], gravity included.
    pub tau: SVector<f64, N>,
    /// The power-conserving coupling compensation `τ_μ`.
    pub tau_mu: SVector<f64, N>,
    /// Stacked task forces `F` (hierarchical law) or commanded task accelerations `ẍ_cmd`
    /// (feedback linearisation).
    pub force: SVector<f64, N>,
    /// Current task coordinates (orientation rows: 0).
    pub x: SVector<f64, N>,
    /// Task velocities `ẋ = A q̇`.
    pub dx: SVector<f64, N>,
    /// Position errors `x̃`.
    pub error: SVector<f64, N>,
    /// Velocity errors `ẋ − ẋ_des`.
    pub velocity_error: SVector<f64, N>,
    /// The damping `D` used (block diagonal).
    pub damping: SMatrix<f64, N, N>,
    /// Level energies `V_i = ½ x̃ᵢᵀ K_i x̃_i + ½ ẋ̃ᵢᵀ Λ_i ẋ̃_i` (41) \[J\], indexed by level.
    pub energy: [f64; N],
    /// Smallest pivot of `G = U diag(d) Uᵀ` within each level, indexed by level (as used:
    /// raised to the floor by the damped fallback).
    pub min_pivot: [f64; N],
    /// Smallest pivot ratio `d_j / ḡ_i` within each level (dimensionless, before any
    /// raising; see [`Decoupling`]), indexed by level.
    pub pivot_ratio: [f64; N],
    /// `false` when a level's pivot ratio fell below the floor ([`Singularity`]) or `G` lost
    /// positive definiteness: the tasks are (nearly) singular here, and without the damped
    /// fallback `τ` is not to be trusted.
    pub well_conditioned: bool,
}

impl<const N: usize> Default for Output<N> {
    fn default() -> Self {
        let z = SVector::zeros();
        Self {
            tau: z,
            tau_mu: z,
            force: z,
            x: z,
            dx: z,
            error: z,
            velocity_error: z,
            damping: SMatrix::zeros(),
            energy: [0.0; N],
            min_pivot: [0.0; N],
            pivot_ratio: [0.0; N],
            well_conditioned: true,
        }
    }
}

/// A deliberate error in the controller's model, for robustness studies (the paper's
/// simulation #2 and its Monte Carlo runs): added to what the model computes every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelMismatch<const N: usize> {
    /// Added to the diagonal of `M(q)` [kg·m² or kg] (the paper's Monte Carlo study: 0–7 % of
    /// the diagonal at the start configuration, as constants).
    pub mass_diagonal_offset: SVector<f64, N>,
    /// Relative change `δ` of the diagonal of `M(q)`, applied as the congruence
    /// `M ← S M S` with `S = diag(√(1 + δ_k))`: the diagonal changes by exactly `δ_k M_kk` and
    /// `M` stays positive definite (for `δ_k > −1`) however ill-conditioned it is; the
    /// off-diagonal entries change by the factors `√((1 + δ_i)(1 + δ_j))`. Zero: none.
    pub mass_diagonal_scale: SVector<f64, N>,
    /// `C(q, q̇)` is multiplied by this (the paper: 0.7, or 0.9–1.1 at random).
    pub coriolis_scale: f64,
}

impl<const N: usize> Default for ModelMismatch<N> {
    fn default() -> Self {
        Self {
            mass_diagonal_offset: SVector::zeros(),
            mass_diagonal_scale: SVector::zeros(),
            coriolis_scale: 1.0,
        }
    }
}

/// The largest eigenvalue of a symmetric 3×3 matrix that is not diagonal, in closed form
/// (the trigonometric solution of its characteristic cubic: O. K. Smith, "Eigenvalues of a
/// symmetric 3×3 matrix", Commun. ACM 4(4), 1961). To round-off relative to the largest
/// magnitude, except where it nearly coincides with the second (`acos` is steep at −1):
/// then to about `√ε`, as one of a pair whose sum and product the caller gets right.
fn largest_eigenvalue(x: &Matrix3<f64>, off: f64) -> f64 {
    let q = x.trace() / 3.0;
    let p2 =
        (x[(0, 0)] - q).powi(2) + (x[(1, 1)] - q).powi(2) + (x[(2, 2)] - q).powi(2) + 2.0 * off;
    let p = (p2 / 6.0).sqrt();
    let b = (x - Matrix3::from_diagonal_element(q)) / p;
    let r = (0.5 * b.determinant()).clamp(-1.0, 1.0);
    q + 2.0 * p * (r.acos() / 3.0).cos()
}

/// The eigenvalues of a symmetric positive definite 3×3 matrix, largest first, and the
/// square root of its determinant; `None` if it is not positive definite. The largest `λ₁`
/// in closed form ([`largest_eigenvalue`]), the determinant from the Cholesky factor
/// (`√det X` is its diagonal's product), the other two as the roots of
/// `t² − (tr X − λ₁) t + det X / λ₁`: each to round-off relative to `λ₁` (what the matrix's
/// entries determine), with no cancellation in the smallest. Two that nearly coincide come
/// out only to about `√ε` each, but as a pair whose sum and product are accurate to
/// round-off, which is all [`sqrt_spd`] takes from them.
fn spd_eigenvalues(x: &Matrix3<f64>) -> Option<([f64; 3], f64)> {
    // Cholesky, by hand (3×3): the pivots must be positive.
    let l00 = x[(0, 0)].sqrt();
    let (l10, l20) = (x[(1, 0)] / l00, x[(2, 0)] / l00);
    let l11 = (x[(1, 1)] - l10 * l10).sqrt();
    let l21 = (x[(2, 1)] - l20 * l10) / l11;
    let l22 = (x[(2, 2)] - l20 * l20 - l21 * l21).sqrt();
    let root_det = l00 * l11 * l22;
    // NaN (a negative pivot) fails this too.
    if !(root_det > 0.0 && root_det.is_finite()) {
        return None;
    }
    let off = x[(0, 1)].powi(2) + x[(0, 2)].powi(2) + x[(1, 2)].powi(2);
    if off == 0.0 {
        let mut d = [x[(0, 0)], x[(1, 1)], x[(2, 2)]];
        d.sort_by(|a, b| b.total_cmp(a));
        return Some((d, root_det));
    }
    let largest = largest_eigenvalue(x, off);
    let (sum, product) = (x.trace() - largest, root_det * root_det / largest);
    let second = 0.5 * (sum + (sum * sum - 4.0 * product).max(0.0).sqrt());
    Some(([largest, second, product / second], root_det))
}

/// `X^{1/2}` of a symmetric positive semi-definite 3×3 matrix (the principal root).
///
/// Positive definite (every `Λ_i` of a physical model): in closed form from the
/// eigenvalues `λ` ([`spd_eigenvalues`]) alone. With `μ = √λ`, `s₁ = Σ μ_i`,
/// `s₂ = Σ_{i<j} μ_i μ_j`, `s₃ = Π μ_i = √det X`, the Cayley–Hamilton identity of
/// `R = X^{1/2}` (`R³ − s₁R² + s₂R − s₃I = 0` and `R² = X`) gives
/// `R (X + s₂ I) = s₁ X + s₃ I`, where `X + s₂ I` is positive definite and no worse
/// conditioned than `1 + μ₁/μ₂`. Otherwise (an indefinite controller model, on purpose in
/// the paper's simulation #2): the root of `X`'s positive part, by its eigen-decomposition.
fn sqrt_spd(x: &Matrix3<f64>) -> Matrix3<f64> {
    if let Some((lambda, s3)) = spd_eigenvalues(x) {
        let mu = lambda.map(f64::sqrt);
        let s1 = mu[0] + mu[1] + mu[2];
        let s2 = mu[0] * mu[1] + mu[0] * mu[2] + mu[1] * mu[2];
        if let Some(inverse) = (x + Matrix3::from_diagonal_element(s2)).try_inverse() {
            let r = (x * s1 + Matrix3::from_diagonal_element(s3)) * inverse;
            // R is symmetric; make its round-off so too.
            return (r + r.transpose()) * 0.5;
        }
    }
    let eig = x.symmetric_eigen();
    let sqrt = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
    eig.eigenvectors * Matrix3::from_diagonal(&sqrt) * eig.eigenvectors.transpose()
}

/// A controller: a model, a hierarchy, a law and the preallocated workspace for one step.
#[derive(Debug, Clone)]
pub struct Controller<const N: usize> {
    model: Model<N>,
    hierarchy: Hierarchy<N>,
    law: Law,
    singularity: Singularity,
    mismatch: ModelMismatch<N>,
    /// The factor of every level's stiffness term (1; 0 while taught by hand).
    stiffness_scale: f64,
    sweep: Workspace<f64, N, 1>,
    /// The decoupling of the last step.
    pub decoupling: Decoupling<N>,
    /// The output of the last step.
    pub output: Output<N>,
}

impl<const N: usize> Controller<N> {
    /// A controller for `hierarchy` on `model` (the controller's model, which may differ
    /// from the plant's).
    pub fn new(model: Model<N>, hierarchy: Hierarchy<N>, law: Law) -> Self {
        let frame = hierarchy.frame().unwrap_or(crate::model::FrameId(0));
        Self {
            model,
            hierarchy,
            law,
            singularity: Singularity::default(),
            mismatch: ModelMismatch::default(),
            stiffness_scale: 1.0,
            sweep: Workspace::new([frame]),
            decoupling: Decoupling::default(),
            output: Output::default(),
        }
    }

    /// How singularities are judged and met: a level whose pivot ratio falls below
    /// `singularity.min_pivot` is reported ([`Output::well_conditioned`],
    /// [`Controller::singular_level`]); with `singularity.damped` its pivots are also raised to
    /// the floor, which bounds `Λ` (and the torque) at the price of task accuracy there.
    /// Default: [`Singularity::default`], reporting only.
    pub fn set_singularity(&mut self, singularity: Singularity) {
        self.singularity = singularity;
    }

    /// Scales every level's stiffness term `K x̃` (and its energy) by `scale` ∈ [0, 1]
    /// (clamped), leaving the damping `D` as designed for the full stiffness: 0 lets the
    /// arm be guided by hand against damping alone (teaching), 1 is the law as configured.
    ///
    /// # Real-time
    /// No allocation.
    pub fn set_stiffness_scale(&mut self, scale: f64) {
        self.stiffness_scale = scale.clamp(0.0, 1.0);
    }

    /// The factor of the stiffness term (see [`set_stiffness_scale`](Self::set_stiffness_scale)).
    pub fn stiffness_scale(&self) -> f64 {
        self.stiffness_scale
    }

    /// The singularity handling.
    pub fn singularity(&self) -> Singularity {
        self.singularity
    }

    /// The first level (1-based) of the last step whose pivot ratio was below the floor (or
    /// not a number), with that ratio.
    ///
    /// # Real-time
    /// No allocation.
    pub fn singular_level(&self) -> Option<(usize, f64)> {
        let floor = self.singularity.min_pivot;
        (0..self.hierarchy.levels().len())
            .map(|i| (i + 1, self.output.pivot_ratio[i]))
            .find(|&(_, ratio)| ratio.is_nan() || ratio < floor)
    }

    /// Distorts the controller's model from now on (see [`ModelMismatch`]).
    pub fn set_mismatch(&mut self, mismatch: ModelMismatch<N>) {
        self.mismatch = mismatch;
    }

    /// The controller's model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// The hierarchy.
    pub fn hierarchy(&self) -> &Hierarchy<N> {
        &self.hierarchy
    }

    /// The hierarchy, to change its gains ([`Hierarchy::set_gains`]).
    pub fn hierarchy_mut(&mut self) -> &mut Hierarchy<N> {
        &mut self.hierarchy
    }

    /// The law.
    pub fn law(&self) -> Law {
        self.law
    }

    /// Switches the law (off the real-time path or at a cycle boundary).
    pub fn set_law(&mut self, law: Law) {
        self.law = law;
    }

    /// The model sweep of the last step (M, C, g, the task frame's pose and Jacobians).
    pub fn sweep(&self) -> &Workspace<f64, N, 1> {
        &self.sweep
    }

    /// The desired values that hold every level where it is at `q`: current coordinates,
    /// zero velocity and acceleration.
    ///
    /// # Real-time
    /// No allocation.
    pub fn hold(&mut self, q: &SVector<f64, N>) -> Desired<N> {
        self.model.sweep(q, &SVector::zeros(), &mut self.sweep);
        let mut desired = Desired::default();
        let frame = &self.sweep.frames[0];
        let (mut a, mut a_dot) = (SMatrix::zeros(), SMatrix::zeros());
        for (i, level) in self.hierarchy.levels().iter().enumerate() {
            level.task.rows(level.offset, q, Some(frame), &mut a, &mut a_dot, &mut desired.x);
            desired.orientation[i] = UnitQuaternion::from_rotation_matrix(&frame.pose.rotation);
        }
        desired
    }

    /// One control step at the measured `(q, q̇)` towards `desired`; `tau_ext` is the
    /// external joint torque estimate [N·m] (used by case 2 and by feedback linearisation
    /// with `ρ > 0`; `None` counts as zero). The result is in [`Controller::output`].
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls.
    pub fn step(
        &mut self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        desired: &Desired<N>,
        tau_ext: Option<&SVector<f64, N>>,
    ) -> &Output<N> {
        self.model.sweep(q, dq, &mut self.sweep);
        if self.mismatch != ModelMismatch::default() {
            let s = self.mismatch.mass_diagonal_scale.map(|d| (1.0 + d).sqrt());
            let m = &mut self.sweep.mass_matrix;
            for j in 0..N {
                for i in 0..N {
                    m[(i, j)] *= s[i] * s[j];
                }
            }
            *m += SMatrix::from_diagonal(&self.mismatch.mass_diagonal_offset);
            self.sweep.coriolis *= self.mismatch.coriolis_scale;
        }
        let ws = &self.sweep;
        let frame = &ws.frames[0];
        let out = &mut self.output;
        let dec = &mut self.decoupling;
        for level in self.hierarchy.levels() {
            level.task.rows(level.offset, q, Some(frame), &mut dec.a, &mut dec.a_dot, &mut out.x);
        }
        for (i, level) in self.hierarchy.levels().iter().enumerate() {
            level.task.error(
                level.offset,
                &out.x,
                Some(frame),
                &desired.x,
                &desired.orientation[i],
                &mut out.error,
            );
        }
        out.dx = dec.a * dq;
        out.velocity_error = out.dx - desired.dx;
        out.well_conditioned = dec.update(&self.hierarchy, &ws.mass_matrix, self.singularity);
        let feedback_linearisation = matches!(self.law, Law::FeedbackLinearisation { .. });
        if !feedback_linearisation {
            dec.update_rates(&self.hierarchy, &ws.coriolis);
        }

        // Damping: constant blocks, plus the factorisation design on damping-ratio levels.
        out.damping = *self.hierarchy.constant_damping();
        for level in self.hierarchy.levels() {
            if let Damping::Ratio { sqrt_stiffness, ratio } = &level.damping {
                let (o, m) = (level.offset, level.dim());
                let mut lambda = Matrix3::identity();
                if !feedback_linearisation {
                    lambda.view_mut((0, 0), (m, m)).copy_from(&dec.lambda.view((o, o), (m, m)));
                }
                let sqrt_lambda = sqrt_spd(&lambda);
                let xi = Matrix3::from_diagonal(ratio);
                let d = sqrt_lambda * xi * sqrt_stiffness + sqrt_stiffness * xi * sqrt_lambda;
                out.damping.view_mut((o, o), (m, m)).copy_from(&d.view((0, 0), (m, m)));
            }
        }

        let k = self.hierarchy.stiffness() * self.stiffness_scale;
        let impedance = -(out.damping * out.velocity_error) - k * out.error;
        let external = tau_ext.copied().unwrap_or_else(SVector::zeros);
        match self.law {
            Law::Hierarchical { gamma, compensate_external } => {
                let v = dec.b * out.dx;
                let mut mu_diagonal = dec.mu;
                self.hierarchy.keep_block_diagonal(&mut mu_diagonal);
                let mu_off = dec.mu - mu_diagonal;
                out.tau_mu = dec.jbar.transpose() * (mu_off * v);
                let feedforward = if gamma {
                    dec.lambda * (dec.b * desired.ddx + dec.b_dot * desired.dx)
                        + mu_diagonal * (dec.b * desired.dx)
                } else {
                    dec.lambda * desired.ddx + mu_diagonal * desired.dx
                };
                out.force = feedforward + impedance;
                if compensate_external {
                    // F_ẋ^ext = A⁻ᵀ τ_ext = Bᵀ J̄⁻ᵀ τ_ext; subtract (E − I) F_ẋ^ext, E = Lᵀ.
                    let f_ext = dec.b.transpose() * (dec.jbar_inverse.transpose() * external);
                    out.force -= dec.l.transpose() * f_ext - f_ext;
                }
                out.tau = ws.gravity + out.tau_mu + dec.jbar.transpose() * out.force;
            }
            Law::FeedbackLinearisation { external_feedback: rho } => {
                let a_inv = dec.jbar_inverse * dec.b;
                let f_ext = a_inv.transpose() * external;
                out.force = desired.ddx + impedance + f_ext * rho;
                let ddq = a_inv * (out.force - dec.a_dot * dq);
                out.tau_mu = SVector::zeros();
                out.tau = ws.mass_matrix * ddq + ws.coriolis * dq + ws.gravity - external * rho;
            }
        }

        // Level energies (41) and conditioning.
        let kx = k * out.error;
        let lx = dec.lambda * out.velocity_error;
        out.energy = [0.0; N];
        out.min_pivot = [f64::INFINITY; N];
        out.pivot_ratio = [f64::INFINITY; N];
        let level_of = self.hierarchy.level_of();
        for r in 0..N {
            let i = level_of[r];
            out.energy[i] += 0.5 * (out.error[r] * kx[r] + out.velocity_error[r] * lx[r]);
            out.min_pivot[i] = out.min_pivot[i].min(dec.pivots[r]);
            // NaN-propagating minimum: a ratio that is not a number stays visible.
            let ratio = dec.pivot_ratios[r];
            if ratio.is_nan() || ratio < out.pivot_ratio[i] {
                out.pivot_ratio[i] = ratio;
            }
        }
        for i in self.hierarchy.levels().len()..N {
            out.min_pivot[i] = 0.0;
            out.pivot_ratio[i] = 0.0;
        }
        &self.output
    }
}

#[cfg(test)]
mod tests {
    use super::{spd_eigenvalues, sqrt_spd};
    use nalgebra::{Matrix3, Rotation3, Vector3};

    /// `Q diag(λ) Qᵀ` with `Q` a rotation about `axis` by `angle`.
    fn spd(lambda: [f64; 3], axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
        let q = *Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle).matrix();
        q * Matrix3::from_diagonal(&Vector3::from(lambda)) * q.transpose()
    }

    /// The root by eigen-decomposition, the independent algorithm.
    fn by_eigen(x: &Matrix3<f64>) -> Matrix3<f64> {
        let eig = x.symmetric_eigen();
        let sqrt = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
        eig.eigenvectors * Matrix3::from_diagonal(&sqrt) * eig.eigenvectors.transpose()
    }

    fn cases() -> Vec<Matrix3<f64>> {
        let mut cases = Vec::new();
        let axes = [Vector3::new(1.0, 2.0, 3.0), Vector3::new(-0.3, 1.0, 0.1), Vector3::z()];
        let spectra = [
            [3.0, 2.0, 1.0],
            [1.0, 1.0, 1.0],
            [2.0, 1.0, 1.0],
            [2.0, 2.0, 1.0],
            [1.0 + 1e-9, 1.0, 1.0 - 1e-9],
            [1e4, 1.0, 1e-4],
            [250.0, 3.5, 0.02],
            [1e-3, 1e-3, 5.0],
        ];
        for (k, lambda) in spectra.into_iter().enumerate() {
            for (j, axis) in axes.iter().enumerate() {
                cases.push(spd(lambda, *axis, 0.3 + 0.7 * (k + j) as f64));
            }
        }
        // A 1×1 level padded with the identity, a diagonal one.
        cases.push(Matrix3::from_diagonal(&Vector3::new(0.37, 1.0, 1.0)));
        cases.push(Matrix3::from_diagonal(&Vector3::new(4.0, 9.0, 0.25)));
        cases
    }

    /// `Σ √λ_i` and `Σ_{i<j} √(λ_i λ_j)`.
    fn root_sums(lambda: &[f64]) -> (f64, f64) {
        let mu: Vec<f64> = lambda.iter().map(|l| l.sqrt()).collect();
        (mu.iter().sum(), mu[0] * mu[1] + mu[0] * mu[2] + mu[1] * mu[2])
    }

    #[test]
    fn the_closed_form_eigenvalues_equal_the_iterative_ones() {
        for x in cases() {
            let mut reference: Vec<f64> = x.symmetric_eigenvalues().iter().copied().collect();
            reference.sort_by(|a, b| b.total_cmp(a));
            let (ours, _) = spd_eigenvalues(&x).expect("positive definite");
            for (k, (a, b)) in ours.iter().zip(&reference).enumerate() {
                let gap = (0..3)
                    .filter(|&j| j != k)
                    .map(|j| (reference[j] - b).abs() / b)
                    .fold(f64::INFINITY, f64::min);
                if gap > 1e-3 {
                    // Separated: to round-off of the largest (at condition 1e8 the smallest
                    // is 1.4e-13 from its 50-digit value, the iterative one 4e-13).
                    assert!(
                        (a - b).abs() <= 1e-14 * reference[0],
                        "{k}: {ours:?} vs {reference:?}"
                    );
                } else {
                    // Coinciding: to about √ε of the largest each.
                    assert!((a - b).abs() <= 1e-7 * reference[0], "{ours:?} vs {reference:?}");
                }
            }
            // What the root takes from them: to round-off (2e-13 measured at the condition
            // number 1e8, where the iterative reference differs from them by that much).
            let ((s1, s2), (r1, r2)) = (root_sums(&ours), root_sums(&reference));
            assert!((s1 - r1).abs() <= 1e-12 * r1, "{ours:?} vs {reference:?}");
            assert!((s2 - r2).abs() <= 1e-12 * r1 * r1, "{ours:?} vs {reference:?}");
        }
    }

    #[test]
    fn the_closed_form_root_squares_back_and_equals_the_eigen_decompositions() {
        for x in cases() {
            let r = sqrt_spd(&x);
            let scale = x.norm();
            // Measured: at most 2e-13 (condition number 1e8), else 1e-15.
            assert!((r * r - x).norm() <= 1e-12 * scale, "R² − X = {}", r * r - x);
            assert!((r - by_eigen(&x)).norm() <= 1e-12 * r.norm(), "{r} vs {}", by_eigen(&x));
            assert_eq!(r, r.transpose());
        }
    }

    #[test]
    fn an_indefinite_matrix_gets_the_root_of_its_positive_part() {
        let x = spd([2.0, 0.5, -0.7], Vector3::new(1.0, -1.0, 0.5), 0.9);
        let r = sqrt_spd(&x);
        assert!((r - by_eigen(&x)).norm() <= 1e-14 * r.norm(), "{r}");
        let positive = spd([2.0, 0.5, 0.0], Vector3::new(1.0, -1.0, 0.5), 0.9);
        assert!((r * r - positive).norm() <= 1e-13 * positive.norm());
        assert_eq!(sqrt_spd(&Matrix3::zeros()), Matrix3::zeros());
    }
}

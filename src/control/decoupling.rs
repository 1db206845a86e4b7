//! The hierarchical decoupling as one block factorisation (`control-law.md` §2–3).
//!
//! With `A = [J_1; …; J_r]` and `G = A M⁻¹ Aᵀ = L D Lᵀ` (`L` block unit lower triangular,
//! `D` block diagonal):  `B = L⁻¹`, `Λ = D⁻¹`, `J̄ = B A`, `J̄⁻¹ = A⁻¹ L`, `E = Lᵀ`.
//!
//! The block factorisation comes from the ordinary (scalar) factorisation
//! `G = U diag(d) Uᵀ`, `U` unit lower triangular: with `S = blockdiag(U)` (unit lower
//! triangular blocks), `L = U S⁻¹` and `D = S diag(d) Sᵀ`, so `B = S U⁻¹` and
//! `Λ = S⁻ᵀ diag(d)⁻¹ S⁻¹` (the diagonal blocks of `U⁻¹` are the inverses of those of `U`).
//! No square roots are taken, so the factorisation also exists for a controller model whose
//! `M` is indefinite (deliberate model errors, the paper's simulation #2); the pivots `d`
//! are then not all positive and [`Decoupling::update`] says so.
//!
//! Time derivatives, exactly: `Ġ = Ȧ W ᵀ + W Ȧᵀ − W Ṁ Wᵀ` with `W = A M⁻¹` and
//! `Ṁ = C_q + C_qᵀ`; `H = B Ġ Bᵀ = X D + Ḋ + (X D)ᵀ` with `X = L⁻¹ L̇` strictly block lower,
//! so `X = lower(H) Λ` and `Ḃ = −X B`; `J̄̇ = Ḃ A + B Ȧ`.
//!
//! Finally `J̄⁻¹ = M⁻¹ J̄ᵀ Λ` (from `Λ = J̄⁻ᵀ M J̄⁻¹`) and
//! `μ = J̄⁻ᵀ (C − M J̄⁻¹ J̄̇) J̄⁻¹ = J̄⁻ᵀ C J̄⁻¹ − Λ J̄̇ J̄⁻¹`.

use super::hierarchy::Hierarchy;
use nalgebra::{SMatrix, SVector};

/// Every matrix of the decoupling at one state, kept for diagnostics and recording.
#[derive(Debug, Clone, Copy)]
pub struct Decoupling<const N: usize> {
    /// Augmented Jacobian `A`.
    pub a: SMatrix<f64, N, N>,
    /// `Ȧ`.
    pub a_dot: SMatrix<f64, N, N>,
    /// `M⁻¹` of the controller's model.
    pub mass_matrix_inverse: SMatrix<f64, N, N>,
    /// `G = A M⁻¹ Aᵀ`.
    pub g: SMatrix<f64, N, N>,
    /// Unit lower triangular factor `U` of `G = U diag(d) Uᵀ`.
    pub g_factor: SMatrix<f64, N, N>,
    /// The pivots `d` (raised to the minimum when regularisation is on): `d_j` tends to zero
    /// exactly when row `j`'s task becomes singular given the rows above it, and is negative
    /// only for an indefinite model.
    pub pivots: SVector<f64, N>,
    /// `L` (block unit lower triangular); `E = Lᵀ`.
    pub l: SMatrix<f64, N, N>,
    /// `B = L⁻¹` (block lower triangular, identity diagonal blocks).
    pub b: SMatrix<f64, N, N>,
    /// `Ḃ`.
    pub b_dot: SMatrix<f64, N, N>,
    /// `Λ = diag(Λ_1, …, Λ_r)`.
    pub lambda: SMatrix<f64, N, N>,
    /// `J̄ = B A`.
    pub jbar: SMatrix<f64, N, N>,
    /// `J̄̇`.
    pub jbar_dot: SMatrix<f64, N, N>,
    /// `J̄⁻¹`.
    pub jbar_inverse: SMatrix<f64, N, N>,
    /// `μ` (full; its off-diagonal blocks are compensated by `τ_μ`).
    pub mu: SMatrix<f64, N, N>,
}

impl<const N: usize> Default for Decoupling<N> {
    fn default() -> Self {
        let z = SMatrix::zeros();
        Self {
            a: z,
            a_dot: z,
            mass_matrix_inverse: z,
            g: z,
            g_factor: z,
            pivots: SVector::zeros(),
            l: z,
            b: z,
            b_dot: z,
            lambda: z,
            jbar: z,
            jbar_dot: z,
            jbar_inverse: z,
            mu: z,
        }
    }
}

/// `G = U diag(d) Uᵀ` with `U` unit lower triangular, without pivoting. A pivot below
/// `min_pivot` is raised to it (`min_pivot = 0`: no regularisation; a zero pivot leaves
/// non-finite values behind). Returns whether every pivot was positive and at or above
/// `min_pivot`.
fn ldlt<const N: usize>(
    g: &SMatrix<f64, N, N>,
    min_pivot: f64,
    u: &mut SMatrix<f64, N, N>,
    d: &mut SVector<f64, N>,
) -> bool {
    let mut healthy = true;
    u.fill(0.0);
    for j in 0..N {
        let mut dj = g[(j, j)];
        for k in 0..j {
            dj -= u[(j, k)] * u[(j, k)] * d[k];
        }
        if !(dj > 0.0 && dj >= min_pivot) {
            healthy = false;
            if min_pivot > 0.0 {
                dj = min_pivot;
            }
        }
        d[j] = dj;
        u[(j, j)] = 1.0;
        for i in j + 1..N {
            let mut s = g[(i, j)];
            for k in 0..j {
                s -= u[(i, k)] * u[(j, k)] * d[k];
            }
            u[(i, j)] = s / dj;
        }
    }
    healthy
}

impl<const N: usize> Decoupling<N> {
    /// Computes everything from `A`, `Ȧ` (already in `self.a`, `self.a_dot`) and the
    /// model's `M`, `C`. Returns `false` when `G` was not positive definite (or a pivot fell
    /// below `min_pivot`): the task set is singular at this state, or the model is not
    /// physical.
    ///
    /// # Real-time
    /// No allocation; a few dozen N×N products.
    pub fn update(
        &mut self,
        hierarchy: &Hierarchy<N>,
        mass_matrix: &SMatrix<f64, N, N>,
        coriolis: &SMatrix<f64, N, N>,
        min_pivot: f64,
    ) -> bool {
        let level_of = hierarchy.level_of();
        let (a, a_dot) = (self.a, self.a_dot);
        // M is positive definite for any physical model; a deliberately wrong one may not be.
        let m_inv = match mass_matrix.cholesky() {
            Some(c) => c.inverse(),
            None => mass_matrix.try_inverse().unwrap_or_else(|| SMatrix::repeat(f64::NAN)),
        };
        self.mass_matrix_inverse = m_inv;
        let w = a * m_inv;
        self.g = w * a.transpose();
        let m_dot = coriolis + coriolis.transpose();
        let w_adot_t = w * a_dot.transpose();
        let g_dot = w_adot_t.transpose() + w_adot_t - w * m_dot * w.transpose();

        let healthy = ldlt(&self.g, min_pivot, &mut self.g_factor, &mut self.pivots);
        let u = &self.g_factor;
        let u_inv = u
            .solve_lower_triangular(&SMatrix::identity())
            .unwrap_or_else(|| SMatrix::repeat(f64::NAN));
        // S = blockdiag(U), S⁻¹ = blockdiag(U⁻¹).
        let mut s = *u;
        let mut s_inv = u_inv;
        hierarchy.keep_block_diagonal(&mut s);
        hierarchy.keep_block_diagonal(&mut s_inv);
        self.b = s * u_inv;
        self.l = u * s_inv;
        // Both are block unit lower triangular by construction: write the structure exactly
        // so that round-off never couples a level to the ones below it.
        for j in 0..N {
            for i in 0..N {
                if level_of[i] < level_of[j] || (level_of[i] == level_of[j] && i != j) {
                    self.b[(i, j)] = 0.0;
                    self.l[(i, j)] = 0.0;
                } else if i == j {
                    self.b[(i, j)] = 1.0;
                    self.l[(i, j)] = 1.0;
                }
            }
        }
        let d_inv = SMatrix::from_diagonal(&self.pivots.map(|d| 1.0 / d));
        self.lambda = s_inv.transpose() * d_inv * s_inv;

        let h = self.b * g_dot * self.b.transpose();
        let mut h_lower = h;
        for j in 0..N {
            for i in 0..N {
                if level_of[i] <= level_of[j] {
                    h_lower[(i, j)] = 0.0;
                }
            }
        }
        self.b_dot = -(h_lower * self.lambda) * self.b;
        self.jbar = self.b * a;
        self.jbar_dot = self.b_dot * a + self.b * a_dot;
        self.jbar_inverse = m_inv * self.jbar.transpose() * self.lambda;
        let p = &self.jbar_inverse;
        self.mu = p.transpose() * coriolis * p - self.lambda * self.jbar_dot * p;
        healthy
    }
}

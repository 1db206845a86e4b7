//! The hierarchical decoupling as one block factorisation (`control-law.md` §2–3).
//!
//! With `A = [J_1; …; J_r]` and `G = A M⁻¹ Aᵀ = L D Lᵀ` (`L` block unit lower triangular,
//! `D` block diagonal):  `B = L⁻¹`, `Λ = D⁻¹`, `J̄ = B A`, `J̄⁻¹ = A⁻¹ L`, `E = Lᵀ`.
//!
//! The block factorisation comes from the ordinary Cholesky factor `G = C Cᵀ`: with
//! `S = blockdiag(C)`, `L = C S⁻¹` and `D = S Sᵀ`, so `B = S C⁻¹` and `Λ = S⁻ᵀ S⁻¹`
//! (the diagonal blocks of `C⁻¹` are the inverses of those of `C`).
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
    /// Lower Cholesky factor of `G` (pivots clamped when regularisation is on).
    pub g_factor: SMatrix<f64, N, N>,
    /// The pivot `C_jj²` of each row in the Cholesky factorisation of `G`; it tends to zero
    /// exactly when that row's task becomes singular given the rows above it.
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

/// Lower Cholesky factor of a symmetric matrix with each pivot reported; a pivot below
/// `min_pivot` is raised to it (`min_pivot = 0`: no regularisation, a non-positive pivot
/// leaves non-finite values behind). Returns whether every pivot was positive and at or above
/// `min_pivot`.
fn cholesky<const N: usize>(
    g: &SMatrix<f64, N, N>,
    min_pivot: f64,
    factor: &mut SMatrix<f64, N, N>,
    pivots: &mut SVector<f64, N>,
) -> bool {
    let mut healthy = true;
    factor.fill(0.0);
    for j in 0..N {
        let mut d = g[(j, j)];
        for k in 0..j {
            d -= factor[(j, k)] * factor[(j, k)];
        }
        pivots[j] = d;
        if !(d > 0.0 && d >= min_pivot) {
            healthy = false;
            if min_pivot > 0.0 {
                d = min_pivot;
            }
        }
        let c = d.sqrt();
        factor[(j, j)] = c;
        for i in j + 1..N {
            let mut s = g[(i, j)];
            for k in 0..j {
                s -= factor[(i, k)] * factor[(j, k)];
            }
            factor[(i, j)] = s / c;
        }
    }
    healthy
}

impl<const N: usize> Decoupling<N> {
    /// Computes everything from `A`, `Ȧ` (already in `self.a`, `self.a_dot`) and the
    /// model's `M`, `C`. Returns `false` when `G` was not positive definite (or a pivot fell
    /// below `min_pivot`): the task set is singular at this state.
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
        let Some(m_chol) = mass_matrix.cholesky() else {
            self.mu.fill(f64::NAN);
            return false;
        };
        let m_inv = m_chol.inverse();
        self.mass_matrix_inverse = m_inv;
        let w = a * m_inv;
        self.g = w * a.transpose();
        let m_dot = coriolis + coriolis.transpose();
        let w_adot_t = w * a_dot.transpose();
        let g_dot = w_adot_t.transpose() + w_adot_t - w * m_dot * w.transpose();

        let healthy = cholesky(&self.g, min_pivot, &mut self.g_factor, &mut self.pivots);
        let c = &self.g_factor;
        let c_inv = c
            .solve_lower_triangular(&SMatrix::identity())
            .unwrap_or_else(|| SMatrix::repeat(f64::NAN));
        // S = blockdiag(C), S⁻¹ = blockdiag(C⁻¹).
        let mut s = *c;
        let mut s_inv = c_inv;
        hierarchy.keep_block_diagonal(&mut s);
        hierarchy.keep_block_diagonal(&mut s_inv);
        self.b = s * c_inv;
        self.l = c * s_inv;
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
        self.lambda = s_inv.transpose() * s_inv;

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

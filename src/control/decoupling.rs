//! The hierarchical decoupling as one block factorisation (`docs/control-law.md` §2–3).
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
//! **Singularities.** A pivot `d_j` tends to zero exactly when row `j`'s task direction
//! becomes dependent on the rows above it (the level's own kinematic singularity, or an
//! algorithmic one: a lower level losing a direction to the higher ones), and `Λ` grows as
//! `1/d_j`. Pivots carry the units of their level (1/kg, 1/(kg·m²)), so they are judged
//! against the level's own scale: the pivot ratio `d_j / ḡ_i` with
//! `ḡ_i = tr(G_ii) / m_i`, the mean diagonal of the level's block `G_ii = J_i M⁻¹ J_iᵀ` at the
//! same state (the level's inverse inertia before the higher levels take their share). It is
//! dimensionless, independent of the order of the level's axes and of its units, at most
//! `m_i`, about 1 for a well-placed level, and it goes to 0 both at the level's own
//! singularity (one of its rows loses its mobility while the others keep the scale) and at
//! an algorithmic one. `Λ_i`'s largest eigenvalue is then of the order `1 / (ratio · ḡ_i)`.
//!
//! Time derivatives, exactly: `Ġ = Ȧ W ᵀ + W Ȧᵀ − W Ṁ Wᵀ` with `W = A M⁻¹` and
//! `Ṁ = C_q + C_qᵀ`; `H = B Ġ Bᵀ = X D + Ḋ + (X D)ᵀ` with `X = L⁻¹ L̇` strictly block lower,
//! so `X = lower(H) Λ` and `Ḃ = −X B`; `J̄̇ = Ḃ A + B Ȧ`.
//!
//! Finally `J̄⁻¹ = M⁻¹ J̄ᵀ Λ` (from `Λ = J̄⁻ᵀ M J̄⁻¹`) and
//! `μ = J̄⁻ᵀ (C − M J̄⁻¹ J̄̇) J̄⁻¹ = J̄⁻ᵀ C J̄⁻¹ − Λ J̄̇ J̄⁻¹`.

use super::ControlError;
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
    /// The pivots `d` (raised to the floor when the damped fallback is on): `d_j` tends to
    /// zero exactly when row `j`'s task becomes singular given the rows above it, and is
    /// negative only for an indefinite model.
    pub pivots: SVector<f64, N>,
    /// The pivot ratios `d_j / ḡ_i` before any raising (dimensionless, see the module).
    pub pivot_ratios: SVector<f64, N>,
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
            pivot_ratios: SVector::zeros(),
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

/// What to do with a pivot below its floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Singularity {
    /// The smallest pivot ratio `d_j / ḡ_i` (dimensionless) of a well-conditioned level.
    pub min_pivot: f64,
    /// Raise a pivot below the floor to it (the damped fallback: `Λ` and the torque stay
    /// bounded, the level loses accuracy there) instead of only reporting it.
    pub damped: bool,
}

impl Singularity {
    /// The default floor: `10⁻²`, i.e. `Λ_i` at most about a hundred times the level's
    /// own scale. The shipped LWR hierarchy has the ratios 0.59, 0.29, 0.93 at the start
    /// pose; level 2's is `1.2·10⁻²` at `q4 = 0.1`, `3.1·10⁻³` at `q4 = 0.05` and `2·10⁻¹²`
    /// at the stretched elbow, level 3's is at round-off at `q6 = 0`. On the flexible robot
    /// (`docs/flexible-joints.md`) a floor of `10⁻³` let the level-2 self-motion of joints
    /// 3 and 5 grow before the guard fired (once into the KRC's speed limit); at `10⁻²` it
    /// faults at `q4 ≈ 0.092` with that motion at the trajectory's own speed.
    pub const DEFAULT_MIN_PIVOT: f64 = 1e-2;
    /// The largest floor accepted: above it ordinary poses count as singular.
    pub const MAX_MIN_PIVOT: f64 = 0.1;

    /// A floor `min_pivot` in `[0, MAX_MIN_PIVOT]` (0: nothing is ever singular, the guard
    /// is off).
    ///
    /// # Errors
    /// [`ControlError::Config`] naming `min_pivot` and the value otherwise.
    pub fn new(min_pivot: f64, damped: bool) -> Result<Self, ControlError> {
        if !(0.0..=Self::MAX_MIN_PIVOT).contains(&min_pivot) {
            return Err(ControlError::Config {
                key: "min_pivot".into(),
                value: format!("{min_pivot:?}"),
                reason: format!(
                    "the floor of the pivot ratios d_j / ḡ_i is dimensionless, in [0, {}]",
                    Self::MAX_MIN_PIVOT
                ),
            });
        }
        Ok(Self { min_pivot, damped })
    }
}

impl Default for Singularity {
    fn default() -> Self {
        Self { min_pivot: Self::DEFAULT_MIN_PIVOT, damped: false }
    }
}

/// `G = U diag(d) Uᵀ` with `U` unit lower triangular, without pivoting; `ratio_j = d_j /
/// scale_j`. A pivot whose ratio is below `floor.min_pivot` (or not a number) is raised to
/// `min_pivot · scale_j` when `floor.damped`. Returns whether every ratio was at or above
/// the floor.
fn ldlt<const N: usize>(
    g: &SMatrix<f64, N, N>,
    scale: &SVector<f64, N>,
    floor: Singularity,
    u: &mut SMatrix<f64, N, N>,
    d: &mut SVector<f64, N>,
    ratio: &mut SVector<f64, N>,
) -> bool {
    let mut healthy = true;
    u.fill(0.0);
    for j in 0..N {
        let mut dj = g[(j, j)];
        for k in 0..j {
            dj -= u[(j, k)] * u[(j, k)] * d[k];
        }
        ratio[j] = dj / scale[j];
        if ratio[j].is_nan() || ratio[j] < floor.min_pivot {
            healthy = false;
            if floor.damped && floor.min_pivot > 0.0 && scale[j] > 0.0 {
                dj = floor.min_pivot * scale[j];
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
    /// model's `M`, `C`. Returns `false` when a pivot ratio fell below `floor.min_pivot` (or
    /// `G` was not positive definite): the task set is singular at this state, or the model
    /// is not physical.
    ///
    /// # Real-time
    /// No allocation; a few dozen N×N products.
    pub fn update(
        &mut self,
        hierarchy: &Hierarchy<N>,
        mass_matrix: &SMatrix<f64, N, N>,
        coriolis: &SMatrix<f64, N, N>,
        floor: Singularity,
    ) -> bool {
        // Every product is written in place (`mul_to`): a product returned by value costs a
        // copy of the matrix on top of its arithmetic. The arithmetic, and so every bit of
        // the result, is that of the operator form `Ġ = Ȧ Wᵀ + W Ȧᵀ − (W Ṁ) Wᵀ`, … in the
        // module's equations, evaluated left to right.
        let level_of = hierarchy.level_of();
        // M is positive definite for any physical model; a deliberately wrong one may not be.
        self.mass_matrix_inverse = match mass_matrix.cholesky() {
            Some(c) => c.inverse(),
            None => mass_matrix.try_inverse().unwrap_or_else(|| SMatrix::repeat(f64::NAN)),
        };
        let m_inv = &self.mass_matrix_inverse;
        // Scratch: a transposed operand, a product, a second product.
        let (mut t, mut x, mut y) = (SMatrix::zeros(), SMatrix::zeros(), SMatrix::zeros());
        let mut w = SMatrix::zeros();
        self.a.mul_to(m_inv, &mut w);
        self.a.transpose_to(&mut t);
        w.mul_to(&t, &mut self.g);
        // Ġ = (W Ȧᵀ)ᵀ + W Ȧᵀ − (W Ṁ) Wᵀ, Ṁ = C + Cᵀ.
        coriolis.transpose_to(&mut t);
        let m_dot = coriolis + t;
        self.a_dot.transpose_to(&mut t);
        w.mul_to(&t, &mut x);
        w.mul_to(&m_dot, &mut y);
        w.transpose_to(&mut t);
        let mut g_dot = SMatrix::zeros();
        y.mul_to(&t, &mut g_dot);
        for j in 0..N {
            for i in 0..N {
                g_dot[(i, j)] = x[(j, i)] + x[(i, j)] - g_dot[(i, j)];
            }
        }

        // ḡ_i = tr(G_ii) / m_i for every row of level i.
        let mut scale = SVector::<f64, N>::zeros();
        for level in hierarchy.levels() {
            let (o, m) = (level.offset, level.dim());
            let mean = (o..o + m).map(|r| self.g[(r, r)]).sum::<f64>() / m as f64;
            scale.rows_mut(o, m).fill(mean);
        }
        let healthy = ldlt(
            &self.g,
            &scale,
            floor,
            &mut self.g_factor,
            &mut self.pivots,
            &mut self.pivot_ratios,
        );
        let u = &self.g_factor;
        let mut u_inv = SMatrix::identity();
        if !u.solve_lower_triangular_mut(&mut u_inv) {
            u_inv.fill(f64::NAN);
        }
        // S = blockdiag(U), S⁻¹ = blockdiag(U⁻¹).
        let mut s = *u;
        let mut s_inv = u_inv;
        hierarchy.keep_block_diagonal(&mut s);
        hierarchy.keep_block_diagonal(&mut s_inv);
        s.mul_to(&u_inv, &mut self.b);
        u.mul_to(&s_inv, &mut self.l);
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
        // Λ = (S⁻ᵀ diag(d)⁻¹) S⁻¹: the diagonal factor scales the columns of S⁻ᵀ.
        s_inv.transpose_to(&mut t);
        for (j, mut column) in t.column_iter_mut().enumerate() {
            column *= 1.0 / self.pivots[j];
        }
        t.mul_to(&s_inv, &mut self.lambda);

        // H = (B Ġ) Bᵀ, only its strictly block lower part kept: X = lower(H) Λ.
        self.b.mul_to(&g_dot, &mut x);
        self.b.transpose_to(&mut t);
        let mut h_lower = SMatrix::zeros();
        x.mul_to(&t, &mut h_lower);
        for j in 0..N {
            for i in 0..N {
                if level_of[i] <= level_of[j] {
                    h_lower[(i, j)] = 0.0;
                }
            }
        }
        // Ḃ = −(lower(H) Λ) B.
        h_lower.mul_to(&self.lambda, &mut x);
        x.neg_mut();
        x.mul_to(&self.b, &mut self.b_dot);
        self.b.mul_to(&self.a, &mut self.jbar);
        // J̄̇ = Ḃ A + B Ȧ.
        self.b_dot.mul_to(&self.a, &mut self.jbar_dot);
        self.b.mul_to(&self.a_dot, &mut x);
        self.jbar_dot += x;
        // J̄⁻¹ = (M⁻¹ J̄ᵀ) Λ.
        self.jbar.transpose_to(&mut t);
        m_inv.mul_to(&t, &mut x);
        x.mul_to(&self.lambda, &mut self.jbar_inverse);
        // μ = ((J̄⁻ᵀ C) J̄⁻¹) − ((Λ J̄̇) J̄⁻¹).
        let p = &self.jbar_inverse;
        p.transpose_to(&mut t);
        t.mul_to(coriolis, &mut x);
        x.mul_to(p, &mut self.mu);
        self.lambda.mul_to(&self.jbar_dot, &mut x);
        x.mul_to(p, &mut y);
        self.mu -= y;
        healthy
    }
}

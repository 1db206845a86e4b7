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
    /// `W = A M⁻¹`.
    pub w: SMatrix<f64, N, N>,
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
    /// `Ḃ` (as of the last [`Decoupling::update_rates`]).
    pub b_dot: SMatrix<f64, N, N>,
    /// `Λ = diag(Λ_1, …, Λ_r)`.
    pub lambda: SMatrix<f64, N, N>,
    /// `J̄ = B A`.
    pub jbar: SMatrix<f64, N, N>,
    /// `J̄̇` (as of the last [`Decoupling::update_rates`]).
    pub jbar_dot: SMatrix<f64, N, N>,
    /// `J̄⁻¹`.
    pub jbar_inverse: SMatrix<f64, N, N>,
    /// `μ` (full; its off-diagonal blocks are compensated by `τ_μ`; as of the last
    /// [`Decoupling::update_rates`]).
    pub mu: SMatrix<f64, N, N>,
}

impl<const N: usize> Default for Decoupling<N> {
    fn default() -> Self {
        let z = SMatrix::zeros();
        Self {
            a: z,
            a_dot: z,
            mass_matrix_inverse: z,
            w: z,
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

/// `c = a b` without the terms that are zero by the structure of `b`: column `j` of `b` is
/// zero outside the rows `b_rows(j)` (a half-open range). What is left is summed as
/// nalgebra's `mul_to` sums it, column by column of `a` in ascending order, and a term left
/// out is an exact zero, so for finite operands `c` is bit for bit the dense product (a zero
/// result may differ in its sign).
///
/// # Real-time
/// No allocation.
#[inline(always)]
fn mul_structured<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, N>,
    b_rows: impl Fn(usize) -> (usize, usize),
    c: &mut SMatrix<f64, N, N>,
) {
    for j in 0..N {
        let (k0, k1) = b_rows(j);
        let mut c_j = [0.0; N];
        for k in k0..k1 {
            let b_kj = b[(k, j)];
            let a_k = a.fixed_columns::<1>(k);
            for i in 0..N {
                c_j[i] += a_k[i] * b_kj;
            }
        }
        c.set_column(j, &SVector::from(c_j));
    }
}

/// Column `j` of `L⁻¹` for a lower triangular `L` (only its lower triangle is read): `L y =
/// e_j` by forward substitution from row `j` (the entries above are zero). The arithmetic
/// is that of nalgebra's `solve_lower_triangular_mut` on the identity, in its order, and so
/// is every bit of the result (the terms it adds for the rows above `j` are exact zeros).
#[inline(always)]
fn forward_unit_column<const N: usize>(l: &SMatrix<f64, N, N>, j: usize) -> [f64; N] {
    let mut y = [0.0; N];
    y[j] = 1.0;
    for i in j..N {
        let coeff = y[i] / l[(i, i)];
        y[i] = coeff;
        for r in i + 1..N {
            y[r] += -coeff * l[(r, i)];
        }
    }
    y
}

/// `M⁻¹` from the Cholesky factor `L` of `M = L Lᵀ` (only its lower triangle is read): the
/// columns of the identity solved forward (`L y = e_j`) and back (`Lᵀ x = y`). The
/// arithmetic is nalgebra's `Cholesky::inverse`, in its order, and so is every bit of the
/// result; its own solves go through dynamically sized views, these are unrolled to `N`.
///
/// # Real-time
/// No allocation.
fn cholesky_inverse<const N: usize>(l: &SMatrix<f64, N, N>, inverse: &mut SMatrix<f64, N, N>) {
    for j in 0..N {
        let mut x = forward_unit_column(l, j);
        for i in (0..N).rev() {
            let mut dot = 0.0;
            for k in i + 1..N {
                dot += l[(k, i)] * x[k];
            }
            x[i] = (x[i] - dot) / l[(i, i)];
        }
        inverse.set_column(j, &SVector::from(x));
    }
}

/// `L⁻¹` of a lower triangular `L`, bit for bit nalgebra's `solve_lower_triangular_mut` on
/// the identity (see [`forward_unit_column`]).
///
/// # Real-time
/// No allocation.
fn lower_inverse<const N: usize>(l: &SMatrix<f64, N, N>, inverse: &mut SMatrix<f64, N, N>) {
    for j in 0..N {
        inverse.set_column(j, &SVector::from(forward_unit_column(l, j)));
    }
}

/// For each row, the rows its level spans (`start..end`).
fn level_blocks<const N: usize>(hierarchy: &Hierarchy<N>) -> [(usize, usize); N] {
    let mut block = [(0, 0); N];
    for level in hierarchy.levels() {
        block[level.offset..level.offset + level.dim()]
            .fill((level.offset, level.offset + level.dim()));
    }
    block
}

impl<const N: usize> Decoupling<N> {
    /// Computes the decoupling from `A` (already in `self.a`) and the model's `M`: `M⁻¹`,
    /// `W`, `G` and its factors, `L`, `B`, `Λ`, `J̄` and `J̄⁻¹`; the time derivatives
    /// follow in [`Decoupling::update_rates`]. Returns `false` when a pivot ratio fell below
    /// `floor.min_pivot` (or `G` was not positive definite): the task set is singular at this
    /// state, or the model is not physical.
    ///
    /// # Real-time
    /// No allocation; four dense N×N products, four that skip the zeros of a right operand
    /// structured by construction (`U⁻¹`, `S⁻¹`, `Λ`), the Cholesky factor of `M` and two
    /// triangular inverses.
    pub fn update(
        &mut self,
        hierarchy: &Hierarchy<N>,
        mass_matrix: &SMatrix<f64, N, N>,
        floor: Singularity,
    ) -> bool {
        // Every product is written in place (`mul_to`): a product returned by value costs a
        // copy of the matrix on top of its arithmetic. The arithmetic, and so every bit of
        // the result, is that of the operator form `Ġ = Ȧ Wᵀ + W Ȧᵀ − (W Ṁ) Wᵀ`, … in the
        // module's equations, evaluated left to right.
        let level_of = hierarchy.level_of();
        // Row r's level spans the rows block[r].0..block[r].1. The structures of the right
        // operands, as the rows where column k can be non-zero: `lower` (U⁻¹, B: at and below
        // the diagonal), `block_of` (Λ), `block_lower` (S⁻¹: unit lower blocks).
        let block = level_blocks(hierarchy);
        let lower = |k| (k, N);
        let block_of = |k: usize| block[k];
        let block_lower = |k: usize| (k, block[k].1);
        // M is positive definite for any physical model; a deliberately wrong one may not be.
        match mass_matrix.cholesky() {
            Some(c) => cholesky_inverse(c.l_dirty(), &mut self.mass_matrix_inverse),
            None => {
                self.mass_matrix_inverse =
                    mass_matrix.try_inverse().unwrap_or_else(|| SMatrix::repeat(f64::NAN));
            }
        }
        let m_inv = &self.mass_matrix_inverse;
        // Scratch: a transposed operand, a product.
        let (mut t, mut x) = (SMatrix::zeros(), SMatrix::zeros());
        self.a.mul_to(m_inv, &mut self.w);
        self.a.transpose_to(&mut t);
        self.w.mul_to(&t, &mut self.g);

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
        let mut u_inv = SMatrix::zeros();
        lower_inverse(u, &mut u_inv);
        // S = blockdiag(U), S⁻¹ = blockdiag(U⁻¹).
        let mut s = *u;
        let mut s_inv = u_inv;
        hierarchy.keep_block_diagonal(&mut s);
        hierarchy.keep_block_diagonal(&mut s_inv);
        mul_structured(&s, &u_inv, lower, &mut self.b);
        mul_structured(u, &s_inv, block_lower, &mut self.l);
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
        mul_structured(&t, &s_inv, block_lower, &mut self.lambda);
        self.b.mul_to(&self.a, &mut self.jbar);
        // J̄⁻¹ = (M⁻¹ J̄ᵀ) Λ.
        self.jbar.transpose_to(&mut t);
        m_inv.mul_to(&t, &mut x);
        mul_structured(&x, &self.lambda, block_of, &mut self.jbar_inverse);
        healthy
    }

    /// The time derivatives `Ḃ`, `J̄̇` and `μ`, from `Ȧ` (in `self.a_dot`), the model's `C`
    /// and what [`Decoupling::update`] left at this state (the hierarchical law needs them;
    /// feedback linearisation does not).
    ///
    /// # Real-time
    /// No allocation; ten dense N×N products and three that skip the zeros of a right
    /// operand structured by construction (`Λ`, `B`, `Bᵀ`).
    pub fn update_rates(&mut self, hierarchy: &Hierarchy<N>, coriolis: &SMatrix<f64, N, N>) {
        let level_of = hierarchy.level_of();
        let block = level_blocks(hierarchy);
        // The structures of the right operands, as in `update`; `upper` for Bᵀ.
        let lower = |k| (k, N);
        let block_of = |k: usize| block[k];
        let upper = |k| (0, k + 1);
        let (mut t, mut x, mut y) = (SMatrix::zeros(), SMatrix::zeros(), SMatrix::zeros());
        let w = &self.w;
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
        // H = (B Ġ) Bᵀ, only its strictly block lower part kept: X = lower(H) Λ.
        self.b.mul_to(&g_dot, &mut x);
        self.b.transpose_to(&mut t);
        let mut h_lower = SMatrix::zeros();
        mul_structured(&x, &t, upper, &mut h_lower);
        for j in 0..N {
            for i in 0..N {
                if level_of[i] <= level_of[j] {
                    h_lower[(i, j)] = 0.0;
                }
            }
        }
        // Ḃ = −(lower(H) Λ) B.
        mul_structured(&h_lower, &self.lambda, block_of, &mut x);
        x.neg_mut();
        mul_structured(&x, &self.b, lower, &mut self.b_dot);
        // J̄̇ = Ḃ A + B Ȧ.
        self.b_dot.mul_to(&self.a, &mut self.jbar_dot);
        self.b.mul_to(&self.a_dot, &mut x);
        self.jbar_dot += x;
        // μ = ((J̄⁻ᵀ C) J̄⁻¹) − ((Λ J̄̇) J̄⁻¹).
        let p = &self.jbar_inverse;
        p.transpose_to(&mut t);
        t.mul_to(coriolis, &mut x);
        x.mul_to(p, &mut self.mu);
        self.lambda.mul_to(&self.jbar_dot, &mut x);
        x.mul_to(p, &mut y);
        self.mu -= y;
    }
}

#[cfg(test)]
mod tests {
    //! The hand-written products and inverses against nalgebra's, bit for bit: they exist
    //! only to be faster, and the Monte Carlo's summary must not move.
    use super::{cholesky_inverse, lower_inverse, mul_structured};
    use nalgebra::SMatrix;
    use proptest::prelude::*;

    type M7 = SMatrix<f64, 7, 7>;

    fn matrix() -> impl Strategy<Value = M7> {
        proptest::collection::vec(-10.0..10.0f64, 49).prop_map(M7::from_vec)
    }

    fn same_bits(a: &M7, b: &M7) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| x.to_bits() == y.to_bits() || (*x == 0.0 && *y == 0.0))
    }

    proptest! {
        #[test]
        fn cholesky_inverse_is_nalgebras(x in matrix(), shift in 0.01..10.0f64) {
            let m = x * x.transpose() + M7::identity() * shift;
            let c = m.cholesky().unwrap();
            let mut ours = M7::zeros();
            cholesky_inverse(c.l_dirty(), &mut ours);
            prop_assert!(same_bits(&ours, &c.inverse()), "{ours} against {}", c.inverse());
        }

        #[test]
        fn lower_inverse_is_nalgebras(x in matrix(), unit in any::<bool>()) {
            let mut u = x.lower_triangle();
            for i in 0..7 {
                u[(i, i)] = if unit { 1.0 } else { 0.5 + x[(i, i)].abs() };
            }
            let mut theirs = M7::identity();
            prop_assert!(u.solve_lower_triangular_mut(&mut theirs));
            let mut ours = M7::zeros();
            lower_inverse(&u, &mut ours);
            prop_assert!(same_bits(&ours, &theirs), "{ours} against {theirs}");
        }

        /// Right operands with the structures of the decoupling (levels of 3, 3 and 1 rows):
        /// lower triangular, block diagonal, block unit lower, upper triangular.
        #[test]
        fn structured_products_are_nalgebras(a in matrix(), x in matrix()) {
            let block = [(0, 3), (0, 3), (0, 3), (3, 6), (3, 6), (3, 6), (6, 7)];
            type Rows<'a> = &'a dyn Fn(usize) -> (usize, usize);
            let structures: [(Rows<'_>, &str); 4] = [
                (&|k| (k, 7), "lower"),
                (&|k| block[k], "block diagonal"),
                (&|k| (k, block[k].1), "block lower"),
                (&|k| (0, k + 1), "upper"),
            ];
            for (rows, name) in structures {
                let b = M7::from_fn(|i, j| {
                    let (lo, hi) = rows(j);
                    if (lo..hi).contains(&i) { x[(i, j)] } else { 0.0 }
                });
                let mut ours = M7::repeat(f64::NAN);
                mul_structured(&a, &b, rows, &mut ours);
                prop_assert!(same_bits(&ours, &(a * b)), "{name}: {ours} against {}", a * b);
            }
        }
    }
}

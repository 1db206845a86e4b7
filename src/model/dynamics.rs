//! Joint-space dynamics `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ` of a serial chain.
//!
//! Two independent algorithms, so that each checks the other:
//!
//! - **Composite bodies** (one backward pass over the forward pass's axes): the mass matrix
//!   (CRBA), gravity, and the Christoffel-consistent Coriolis matrix of Echeandia & Wensing
//!   (2021), `C = Σ_k J_kᵀ (I_k J̇_k + B_k J_k)`. In base-frame Plücker coordinates the column
//!   of joint `j` is `S_j` in every body it moves, so with subtree sums `I^c_j = Σ_{k≥j} I_k`
//!   and `B^c_j = Σ_{k≥j} B_k`:
//!   `M_ij = S_iᵀ I^c_j S_j`, and `C_ij = S_iᵀ (I^c_m Ṡ_j + B^c_m S_j)` with `m = max(i, j)`.
//! - **Recursive Newton–Euler** (RNEA): `τ(q, q̇, q̈)` from body accelerations and forces.
//!
//! Both add the armature (reflected rotor inertia): `M ← M + diag(a)`, `τ ← τ + a ∘ q̈`.

use super::spatial::{CoriolisOperator, Force, Motion, Real, SpatialInertia, real};
use super::{Kinematics, Model};
use nalgebra::{IsometryMatrix3, SMatrix, SVector, Vector3};

/// Where the composite pass writes; `None` skips that output (and its cost).
pub(crate) struct CompositeOutputs<'a, T: Real, const N: usize> {
    pub(crate) mass_matrix: Option<&'a mut SMatrix<T, N, N>>,
    pub(crate) coriolis: Option<&'a mut SMatrix<T, N, N>>,
    pub(crate) gravity: Option<&'a mut SVector<T, N>>,
}

impl<const N: usize> Model<N> {
    /// Inertia of body `k` at `pose`, about the base origin in `base`.
    #[inline(always)]
    fn world_inertia<T: Real>(&self, k: usize, pose: &IsometryMatrix3<T>) -> SpatialInertia<T> {
        let body = &self.bodies[k];
        let r = pose.rotation.matrix();
        let com = pose.transform_point(&body.com.map(real::<T>).into()).coords;
        let inertia_com = r * body.inertia.map(real::<T>) * r.transpose();
        SpatialInertia::from_com(real(body.mass), &com, &inertia_com)
    }

    /// The spatial acceleration of the base that stands in for gravity: `(0, −g)`.
    #[inline(always)]
    fn gravity_acceleration<T: Real>(&self) -> Motion<T> {
        let g: Vector3<T> = self.gravity.map(real);
        Motion { angular: Vector3::zeros(), linear: -g }
    }

    /// The composite-body backward pass over a forward pass `kin`.
    ///
    /// Inlined so that each caller's choice of outputs is known at compile time and the work
    /// for the others (e.g. the rotational inertias, for `g` alone) is compiled out.
    #[inline(always)]
    pub(crate) fn composite_pass<T: Real>(
        &self,
        kin: &Kinematics<T, N>,
        out: CompositeOutputs<'_, T, N>,
    ) {
        let CompositeOutputs { mut mass_matrix, mut coriolis, mut gravity } = out;
        // The base acceleration that stands in for gravity is (0, −g): only its linear part is
        // non-zero, so I (0, −g) = (h × (−g), −m g).
        let minus_g = self.gravity_acceleration::<T>().linear;
        let mut inertia_c = SpatialInertia::<T>::zero();
        let mut coriolis_c = CoriolisOperator::<T>::zero();
        // Per joint i: I^c_i S_i and (B^c_i)ᵀ S_i, for the lower triangle of C; the latter's
        // linear part is always zero, so only its moment is kept.
        let mut inertia_axis = [Force::<T>::zero(); N];
        let mut coriolis_axis_t = [Vector3::<T>::zeros(); N];
        for j in (0..N).rev() {
            let inertia = self.world_inertia(j, &kin.body_pose[j]);
            inertia_c = inertia_c.add(&inertia);
            let s = &kin.axis[j];
            let f_j = inertia_c.apply(s);
            inertia_axis[j] = f_j;
            if let Some(m) = mass_matrix.as_deref_mut() {
                for i in 0..j {
                    let m_ij = kin.axis[i].dot(&f_j);
                    m[(i, j)] = m_ij;
                    m[(j, i)] = m_ij;
                }
                m[(j, j)] = s.dot(&f_j) + real(self.armature[j]);
            }
            if let Some(g) = gravity.as_deref_mut() {
                let weight = Force {
                    moment: inertia_c.first_moment.cross(&minus_g),
                    force: minus_g * inertia_c.mass,
                };
                g[j] = s.dot(&weight);
            }
            if let Some(c) = coriolis.as_deref_mut() {
                coriolis_c = coriolis_c.add(&CoriolisOperator::new(&inertia, &kin.velocity[j]));
                let upper = inertia_c.apply(&kin.axis_dot[j]).add(&coriolis_c.apply(s));
                for i in 0..=j {
                    c[(i, j)] = kin.axis[i].dot(&upper);
                }
                coriolis_axis_t[j] = coriolis_c.apply_transpose(s).moment;
            }
        }
        if let Some(c) = coriolis {
            for i in 1..N {
                for j in 0..i {
                    c[(i, j)] = kin.axis_dot[j].dot(&inertia_axis[i])
                        + kin.axis[j].angular.dot(&coriolis_axis_t[i]);
                }
            }
        }
    }

    /// Joint-space mass matrix `M(q)` [kg·m², kg] (armature included), symmetric positive
    /// definite.
    ///
    /// # Real-time
    /// No allocation; one forward pass and one composite pass.
    pub fn mass_matrix<T: Real>(&self, q: &SVector<T, N>) -> SMatrix<T, N, N> {
        let kin = self.kinematics(q, &SVector::zeros());
        let mut m = SMatrix::zeros();
        self.composite_pass(
            &kin,
            CompositeOutputs { mass_matrix: Some(&mut m), coriolis: None, gravity: None },
        );
        m
    }

    /// Gravity torque `g(q) = ∂V/∂q` [N·m, N]: the torque that holds the robot still.
    ///
    /// # Real-time
    /// No allocation.
    pub fn gravity_torque<T: Real>(&self, q: &SVector<T, N>) -> SVector<T, N> {
        let kin = self.kinematics(q, &SVector::zeros());
        let mut g = SVector::zeros();
        self.composite_pass(
            &kin,
            CompositeOutputs { mass_matrix: None, coriolis: None, gravity: Some(&mut g) },
        );
        g
    }

    /// The Christoffel-consistent Coriolis matrix `C(q, q̇)` [N·m·s], with `Ṁ = C + Cᵀ`.
    ///
    /// # Real-time
    /// No allocation.
    pub fn coriolis_matrix<T: Real>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
    ) -> SMatrix<T, N, N> {
        let kin = self.kinematics(q, dq);
        let mut c = SMatrix::zeros();
        self.composite_pass(
            &kin,
            CompositeOutputs { mass_matrix: None, coriolis: Some(&mut c), gravity: None },
        );
        c
    }

    /// Inverse dynamics by the recursive Newton–Euler algorithm:
    /// `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)` [N·m, N], armature included.
    ///
    /// # Real-time
    /// No allocation; O(N).
    pub fn rnea<T: Real>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        ddq: &SVector<T, N>,
    ) -> SVector<T, N> {
        let kin = self.kinematics(q, dq);
        let mut acceleration = self.gravity_acceleration::<T>();
        let mut body_force = [Force::<T>::zero(); N];
        for k in 0..N {
            acceleration =
                acceleration.add_scaled(&kin.axis[k], ddq[k]).add_scaled(&kin.axis_dot[k], dq[k]);
            let inertia = self.world_inertia(k, &kin.body_pose[k]);
            let v = &kin.velocity[k];
            body_force[k] = inertia.apply(&acceleration).add(&v.cross_force(&inertia.apply(v)));
        }
        let mut tau = SVector::zeros();
        let mut subtree = Force::<T>::zero();
        for k in (0..N).rev() {
            subtree = subtree.add(&body_force[k]);
            tau[k] = kin.axis[k].dot(&subtree) + real::<T>(self.armature[k]) * ddq[k];
        }
        tau
    }

    /// Forward dynamics: `q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q))` [rad/s², m/s²] by the
    /// articulated-body algorithm (Featherstone), O(N), armature included. `None` if an
    /// articulated inertia about a joint axis is not positive (a model without mass or
    /// inertia on some joint).
    ///
    /// In base-frame Plücker coordinates: outwards the bias forces `p_k = V_k ×* I_k V_k`;
    /// inwards `U_k = I^A_k S_k`, `D_k = S_kᵀ U_k + a_k`, `u_k = τ_k − S_kᵀ p^A_k`, handing
    /// `I^A_k − U_k U_kᵀ / D_k` and `p^A_k + I^a_k c_k + U_k u_k / D_k` to the parent
    /// (`c_k = Ṡ_k q̇_k`); outwards again `q̈_k = (u_k − U_kᵀ (A_{k−1} + c_k)) / D_k` from
    /// the base acceleration `(0, −g)`.
    ///
    /// A chain that lies in the x-y plane (the paper's planar robot) runs the same algorithm
    /// on the plane's three coordinates, with the same result to the bit (`planar`).
    ///
    /// # Real-time
    /// No allocation.
    pub fn forward_dynamics<T: Real>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        tau: &SVector<T, N>,
    ) -> Option<SVector<T, N>> {
        if self.planar {
            self.planar_forward_dynamics(q, dq, tau)
        } else {
            self.spatial_forward_dynamics(q, dq, tau)
        }
    }

    /// [`Model::forward_dynamics`] in 6-vectors, for any chain.
    #[inline(always)]
    pub(crate) fn spatial_forward_dynamics<T: Real>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        tau: &SVector<T, N>,
    ) -> Option<SVector<T, N>> {
        type Vector6<T> = nalgebra::Vector6<T>;
        let six = |m: &Motion<T>| {
            Vector6::new(m.angular.x, m.angular.y, m.angular.z, m.linear.x, m.linear.y, m.linear.z)
        };
        let kin = self.kinematics(q, dq);
        let mut u_axis = [Vector6::<T>::zeros(); N];
        let mut d = [T::zero(); N];
        let mut u = [T::zero(); N];
        // What body k + 1 hands to body k: I^a_{k+1} and p^a_{k+1} (none to the last body).
        let mut child_inertia = nalgebra::Matrix6::<T>::zeros();
        let mut child_bias = Vector6::<T>::zeros();
        for k in (0..N).rev() {
            let body = self.world_inertia(k, &kin.body_pose[k]);
            let v = &kin.velocity[k];
            let p = v.cross_force(&body.apply(v));
            let mut bias =
                Vector6::new(p.moment.x, p.moment.y, p.moment.z, p.force.x, p.force.y, p.force.z);
            let h = body.first_moment.cross_matrix();
            let mut inertia = nalgebra::Matrix6::<T>::zeros();
            inertia.fixed_view_mut::<3, 3>(0, 0).copy_from(&body.rotational);
            inertia.fixed_view_mut::<3, 3>(0, 3).copy_from(&h);
            inertia.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-h));
            inertia
                .fixed_view_mut::<3, 3>(3, 3)
                .copy_from(&(nalgebra::Matrix3::identity() * body.mass));
            if k + 1 < N {
                // I^A_k = I_k + I^a_{k+1}, p^A_k = p_k + p^a_{k+1}.
                inertia += child_inertia;
                bias += child_bias;
            }
            let s = six(&kin.axis[k]);
            let uk = inertia * s;
            let dk = s.dot(&uk) + real::<T>(self.armature[k]);
            // Not positive (or NaN): no articulated inertia about this axis.
            if dk.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
                return None;
            }
            u_axis[k] = uk;
            d[k] = dk;
            u[k] = tau[k] - s.dot(&bias);
            if k > 0 {
                let c = six(&kin.axis_dot[k]) * dq[k];
                // I^a = I^A − U Uᵀ / D, a column at a time: (U_i U_j) / D for every i, so
                // the products and divisions pair up in vector registers. Entry (j, i) gets
                // the same value as (i, j): the product commutes.
                for j in 0..6 {
                    let mut column = inertia.column_mut(j);
                    column -= uk * uk[j] / dk;
                }
                child_bias = bias + inertia * c + uk * (u[k] / dk);
                child_inertia = inertia;
            }
        }
        let mut ddq = SVector::<T, N>::zeros();
        let mut a = six(&self.gravity_acceleration::<T>());
        for k in 0..N {
            let s = six(&kin.axis[k]);
            a += six(&kin.axis_dot[k]) * dq[k];
            ddq[k] = (u[k] - u_axis[k].dot(&a)) / d[k];
            a += s * ddq[k];
        }
        Some(ddq)
    }
}

//! A chain in a plane: the articulated-body pass of [`Model::forward_dynamics`] and the
//! sweep of [`Model::sweep`] in the three coordinates that move.
//!
//! A chain is planar when everything lies in the x-y plane of `base`: every revolute axis is
//! `±z`, every prismatic axis and every joint origin's offset lie in the plane, every origin
//! and named frame turns only about `z`, every centre of mass lies in the plane with no
//! product of inertia coupling it out of the plane (`I_xz = I_yz = 0`), and gravity has no
//! `z` part. Then the spatial vectors of the general passes hold zeros in the same three
//! places throughout — the angular `x`, `y` and the linear `z` parts — and the articulated
//! inertias are block diagonal. What is left is the plane's own spatial algebra on
//! `(ω_z, v_x, v_y)`: 3-vectors and 3×3 inertias instead of 6-vectors and 6×6 matrices.
//!
//! Each quantity here is computed from the same non-zero terms, in the same order, as in the
//! general passes: the zeros it leaves out add nothing to a sum (`x + 0 = x`) and the ones it
//! keeps multiply as they would there. So the two agree to the bit, up to the sign of an
//! exact zero (the tests below check it on random states of the paper's planar robot), and a
//! simulation keeps its results whichever pass it runs on: the paper's Monte Carlo writes the
//! same summary in about half the time (`docs/performance.md`).

use super::spatial::{Motion, Real, real};
use super::{JointKind, Model, Workspace};
use nalgebra::{
    IsometryMatrix3, Matrix2, Matrix3, Rotation3, SVector, Translation3, Vector2, Vector3,
};

/// The forward pass in the plane: each body's rotation (the x-y block) and origin in
/// `base`, its joint's axis `S_k`, its velocity `V_k` and the axis rate `Ṡ_k = V_k × S_k`,
/// motions as `(ω_z, v_x, v_y)`. The angular part of `Ṡ_k` is `ω_z × ω_z = 0`.
#[derive(Debug, Clone, Copy)]
struct PlanarPass<T: Real, const N: usize> {
    rotation: [Matrix2<T>; N],
    origin: [Vector2<T>; N],
    axis: [Vector3<T>; N],
    velocity: [Vector3<T>; N],
    axis_dot: [Vector3<T>; N],
}

impl<T: Real, const N: usize> Default for PlanarPass<T, N> {
    fn default() -> Self {
        Self {
            rotation: [Matrix2::identity(); N],
            origin: [Vector2::zeros(); N],
            axis: [Vector3::zeros(); N],
            velocity: [Vector3::zeros(); N],
            axis_dot: [Vector3::zeros(); N],
        }
    }
}

/// A body's (or a subtree's) inertia in the plane, about the base origin: mass `m` \[kg\],
/// first moment `h = m c` [kg·m] and the rotational inertia about `z` [kg·m²].
#[derive(Debug, Clone, Copy)]
struct PlanarInertia<T: Real> {
    mass: T,
    first_moment: Vector2<T>,
    rotational: T,
}

impl<T: Real> PlanarInertia<T> {
    fn add(&self, other: &Self) -> Self {
        Self {
            mass: self.mass + other.mass,
            first_moment: self.first_moment + other.first_moment,
            rotational: self.rotational + other.rotational,
        }
    }

    /// The momentum `I V` = `(n_z, f_x, f_y)` of a motion `(ω_z, v_x, v_y)`.
    #[inline(always)]
    fn apply(&self, motion: &Vector3<T>) -> Vector3<T> {
        let zero = T::zero();
        let (h, m) = (&self.first_moment, self.mass);
        let (w, vx, vy) = (motion.x, motion.y, motion.z);
        Vector3::new(
            self.rotational * w + (h.x * vy - h.y * vx),
            vx * m - h.y * w,
            vy * m - (zero - h.x * w),
        )
    }
}

/// `S · F`, the power of a force `(n_z, f_x, f_y)` on a motion `(ω_z, v_x, v_y)`, grouped as
/// [`super::Motion::dot`] groups it (angular, then linear).
#[inline(always)]
fn power<T: Real>(motion: &Vector3<T>, force: &Vector3<T>) -> T {
    motion.x * force.x + (motion.y * force.y + motion.z * force.z)
}

/// A planar rotation and origin as the pose in `base`.
fn pose3<T: Real>(rotation: &Matrix2<T>, origin: &Vector2<T>) -> IsometryMatrix3<T> {
    let (zero, one) = (T::zero(), T::one());
    #[rustfmt::skip]
    let r = Matrix3::new(
        rotation.m11, rotation.m12, zero,
        rotation.m21, rotation.m22, zero,
        zero,         zero,         one,
    );
    IsometryMatrix3::from_parts(
        Translation3::new(origin.x, origin.y, zero),
        Rotation3::from_matrix_unchecked(r),
    )
}

/// A planar motion `(ω_z, v_x, v_y)` as a spatial one.
fn motion3<T: Real>(m: &Vector3<T>) -> Motion<T> {
    let zero = T::zero();
    Motion { angular: Vector3::new(zero, zero, m.x), linear: Vector3::new(m.y, m.z, zero) }
}

/// `true` when a pose only turns about `z` and moves in the x-y plane.
fn in_plane(pose: &IsometryMatrix3<f64>) -> bool {
    let r = pose.rotation.matrix();
    r[(0, 2)] == 0.0
        && r[(1, 2)] == 0.0
        && r[(2, 0)] == 0.0
        && r[(2, 1)] == 0.0
        && r[(2, 2)] == 1.0
        && pose.translation.vector.z == 0.0
}

impl<const N: usize> Model<N> {
    /// Whether the chain, its bodies, its frames and gravity lie in the x-y plane of `base`
    /// (see the module docs), so that [`Model::forward_dynamics`] and [`Model::sweep`] can
    /// take the planar passes.
    pub(crate) fn lies_in_plane(&self) -> bool {
        let joints = self.joints.iter().all(|joint| {
            let axis = match joint.kind {
                JointKind::Revolute => {
                    joint.axis.x == 0.0 && joint.axis.y == 0.0 && joint.axis.z.abs() == 1.0
                }
                JointKind::Prismatic => joint.axis.z == 0.0,
            };
            axis && in_plane(&joint.origin)
        });
        let bodies = self.bodies.iter().all(|body| {
            let i = &body.inertia;
            body.com.z == 0.0
                && i[(0, 2)] == 0.0
                && i[(1, 2)] == 0.0
                && i[(2, 0)] == 0.0
                && i[(2, 1)] == 0.0
        });
        let frames = self.frames.iter().all(|f| in_plane(&f.placement));
        joints && bodies && frames && self.gravity.z == 0.0
    }

    /// The forward pass of [`Model::forward_pass`] in the plane.
    ///
    /// Written into `pass` (every entry): a pass returned by value was copied (720 bytes for
    /// N = 6, a `memmove` call) on every call, and the Monte Carlo took 2–3 % more CPU.
    #[inline(always)]
    fn planar_pass<T: Real>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        pass: &mut PlanarPass<T, N>,
    ) {
        let zero = T::zero();
        let mut parent_rotation = Matrix2::<T>::identity();
        let mut parent_origin = Vector2::<T>::zeros();
        let mut parent_velocity = Vector3::<T>::zeros();
        for (k, joint) in self.joints.iter().enumerate() {
            let offset = joint.origin.rotation.matrix().fixed_view::<2, 2>(0, 0).map(real::<T>);
            let shift = joint.origin.translation.vector.xy().map(real::<T>);
            let point = parent_origin + parent_rotation * shift;
            let joint_rotation = parent_rotation * offset;
            let s = match joint.kind {
                JointKind::Revolute => {
                    let (sin, cos) = q[k].sin_cos();
                    let sin = sin * real::<T>(joint.axis.z);
                    let (r_0, r_1) = (joint_rotation.column(0), joint_rotation.column(1));
                    pass.rotation[k] =
                        Matrix2::from_columns(&[r_0 * cos + r_1 * sin, r_1 * cos - r_0 * sin]);
                    pass.origin[k] = point;
                    // S = (z, p × z) with z = (0, 0, ±1).
                    let z: T = real(joint.axis.z);
                    Vector3::new(z, point.y * z, zero - point.x * z)
                }
                JointKind::Prismatic => {
                    let z = joint_rotation * joint.axis.xy().map(real::<T>);
                    pass.rotation[k] = joint_rotation;
                    pass.origin[k] = point + z * q[k];
                    Vector3::new(zero, z.x, z.y)
                }
            };
            let v = parent_velocity + s * dq[k];
            pass.axis[k] = s;
            pass.velocity[k] = v;
            // v × ω_S + ω × v_S in the plane.
            pass.axis_dot[k] =
                Vector3::new(zero, v.z * s.x + (zero - v.x * s.z), (zero - v.y * s.x) + v.x * s.y);
            parent_rotation = pass.rotation[k];
            parent_origin = pass.origin[k];
            parent_velocity = v;
        }
    }

    /// Inertia of body `k` at `(rotation, origin)`, about the base origin.
    #[inline(always)]
    fn planar_inertia<T: Real>(
        &self,
        k: usize,
        rotation: &Matrix2<T>,
        origin: &Vector2<T>,
    ) -> PlanarInertia<T> {
        let body = &self.bodies[k];
        let mass: T = real(body.mass);
        let com = rotation * body.com.xy().map(real::<T>) + origin;
        let first_moment = com * mass;
        // Parallel axis: I_zz + h · c.
        let rotational = real::<T>(body.inertia[(2, 2)]) + first_moment.dot(&com);
        PlanarInertia { mass, first_moment, rotational }
    }

    /// [`Model::forward_dynamics`] of a chain that [lies in the plane](Self::lies_in_plane):
    /// the same passes on `(ω_z, v_x, v_y)` motions and `(n_z, f_x, f_y)` forces.
    ///
    /// # Real-time
    /// No allocation.
    #[inline(always)]
    pub(crate) fn planar_forward_dynamics<T: Real>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        tau: &SVector<T, N>,
    ) -> Option<SVector<T, N>> {
        let zero = T::zero();
        let mut pass = PlanarPass::default();
        self.planar_pass(q, dq, &mut pass);
        // The backward pass: articulated inertias I^A_k and bias forces p^A_k.
        let mut u_axis = [Vector3::<T>::zeros(); N];
        let mut d = [zero; N];
        let mut u = [zero; N];
        let mut child_inertia = Matrix3::<T>::zeros();
        let mut child_bias = Vector3::<T>::zeros();
        for k in (0..N).rev() {
            let body = self.planar_inertia(k, &pass.rotation[k], &pass.origin[k]);
            let (mass, h) = (body.mass, &body.first_moment);
            // The bias V ×* I V from the momentum I V = (n, f); n_z does not enter it
            // (ω × n has no z part in the plane).
            let w = pass.velocity[k].x;
            let (vx, vy) = (pass.velocity[k].y, pass.velocity[k].z);
            let f = body.apply(&pass.velocity[k]);
            let mut bias = Vector3::new(vx * f.z - vy * f.y, zero - w * f.z, w * f.y);
            #[rustfmt::skip]
            let mut inertia = Matrix3::new(
                body.rotational, -h.y,  h.x,
                -h.y,            mass, zero,
                h.x,             zero, mass,
            );
            if k + 1 < N {
                inertia += child_inertia;
                bias += child_bias;
            }
            let s = &pass.axis[k];
            let uk = inertia * s;
            let dk = s.dot(&uk) + real::<T>(self.armature[k]);
            if dk.partial_cmp(&zero) != Some(std::cmp::Ordering::Greater) {
                return None;
            }
            u_axis[k] = uk;
            d[k] = dk;
            u[k] = tau[k] - s.dot(&bias);
            if k > 0 {
                let c = pass.axis_dot[k] * dq[k];
                // I^a = I^A − U Uᵀ / D on one triangle: I^A is symmetric to the bit (the
                // body's is, and so is every update), and (U_i U_j) / D = (U_j U_i) / D.
                for j in 0..3 {
                    for i in j..3 {
                        let x = uk[i] * uk[j] / dk;
                        inertia[(i, j)] -= x;
                        if i != j {
                            inertia[(j, i)] -= x;
                        }
                    }
                }
                child_bias = bias + inertia * c + uk * (u[k] / dk);
                child_inertia = inertia;
            }
        }
        let mut ddq = SVector::<T, N>::zeros();
        let g = self.gravity.xy().map(real::<T>);
        let mut a = Vector3::new(zero, -g.x, -g.y);
        for k in 0..N {
            a += pass.axis_dot[k] * dq[k];
            ddq[k] = (u[k] - u_axis[k].dot(&a)) / d[k];
            a += pass.axis[k] * ddq[k];
        }
        Some(ddq)
    }

    /// [`Model::sweep`] of a chain that [lies in the plane](Self::lies_in_plane): the forward
    /// pass, the frames' Jacobians and the composite pass in the plane's coordinates, written
    /// out as their spatial forms (zeros in the rows and parts that leave the plane).
    ///
    /// # Real-time
    /// No allocation.
    #[inline(always)]
    pub(crate) fn planar_sweep<T: Real, const F: usize>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        ws: &mut Workspace<T, N, F>,
    ) {
        let zero = T::zero();
        let mut pass = PlanarPass::default();
        self.planar_pass(q, dq, &mut pass);
        for k in 0..N {
            ws.kinematics.body_pose[k] = pose3(&pass.rotation[k], &pass.origin[k]);
            ws.kinematics.axis[k] = motion3(&pass.axis[k]);
            ws.kinematics.velocity[k] = motion3(&pass.velocity[k]);
            ws.kinematics.axis_dot[k] = motion3(&pass.axis_dot[k]);
        }
        for (id, out) in ws.frame_ids.iter().zip(ws.frames.iter_mut()) {
            let frame = self.frame(*id);
            let turn = frame.placement.rotation.matrix().fixed_view::<2, 2>(0, 0).map(real::<T>);
            let shift = frame.placement.translation.vector.xy().map(real::<T>);
            out.jacobian.fill(zero);
            out.jacobian_dot.fill(zero);
            let Some(body) = frame.body else {
                out.pose = pose3(&turn, &shift);
                continue;
            };
            let p = pass.origin[body] + pass.rotation[body] * shift;
            out.pose = pose3(&(pass.rotation[body] * turn), &p);
            // ṗ, the velocity of the frame origin fixed to `body`: v + ω × p.
            let v = &pass.velocity[body];
            let dp = Vector2::new(v.y + (zero - v.x * p.y), v.z + v.x * p.x);
            for j in 0..=body {
                let (s, ds) = (&pass.axis[j], &pass.axis_dot[j]);
                // Linear column s_v + s_ω × p and its rate ṡ_v + s_ω × ṗ (ṡ_ω = 0).
                out.jacobian[(0, j)] = s.y + (zero - s.x * p.y);
                out.jacobian[(1, j)] = s.z + s.x * p.x;
                out.jacobian[(5, j)] = s.x;
                out.jacobian_dot[(0, j)] = ds.y + (zero - s.x * dp.y);
                out.jacobian_dot[(1, j)] = ds.z + s.x * dp.x;
            }
        }
        // The composite pass of `Model::composite_pass`: M, C and g.
        let g = self.gravity.xy().map(real::<T>);
        let minus_g = Vector2::new(-g.x, -g.y);
        let mut inertia_c =
            PlanarInertia { mass: zero, first_moment: Vector2::zeros(), rotational: zero };
        // The Coriolis operator's only entry in the plane, B_zz = v · h, and its momentum f.
        let mut coriolis_zz = zero;
        let mut momentum_c = Vector2::<T>::zeros();
        let mut inertia_axis = [Vector3::<T>::zeros(); N];
        let mut coriolis_axis_t = [zero; N];
        for j in (0..N).rev() {
            let inertia = self.planar_inertia(j, &pass.rotation[j], &pass.origin[j]);
            inertia_c = inertia_c.add(&inertia);
            let s = &pass.axis[j];
            let f_j = inertia_c.apply(s);
            inertia_axis[j] = f_j;
            for i in 0..j {
                let m_ij = power(&pass.axis[i], &f_j);
                ws.mass_matrix[(i, j)] = m_ij;
                ws.mass_matrix[(j, i)] = m_ij;
            }
            ws.mass_matrix[(j, j)] = power(s, &f_j) + real::<T>(self.armature[j]);
            let h = &inertia_c.first_moment;
            let weight = Vector3::new(
                h.x * minus_g.y - h.y * minus_g.x,
                minus_g.x * inertia_c.mass,
                minus_g.y * inertia_c.mass,
            );
            ws.gravity[j] = power(s, &weight);
            let v = &pass.velocity[j];
            let momentum = inertia.apply(v);
            coriolis_zz += v.y * inertia.first_moment.x + v.z * inertia.first_moment.y;
            momentum_c += Vector2::new(momentum.y, momentum.z);
            let a = inertia_c.apply(&pass.axis_dot[j]);
            let upper = Vector3::new(
                a.x + coriolis_zz * s.x,
                a.y + -(momentum_c.y * s.x),
                a.z + -(zero - momentum_c.x * s.x),
            );
            for i in 0..=j {
                ws.coriolis[(i, j)] = power(&pass.axis[i], &upper);
            }
            coriolis_axis_t[j] = coriolis_zz * s.x + (momentum_c.x * s.z - momentum_c.y * s.y);
        }
        for i in 1..N {
            for j in 0..i {
                ws.coriolis[(i, j)] = power(&pass.axis_dot[j], &inertia_axis[i])
                    + pass.axis[j].x * coriolis_axis_t[i];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ModelConfig, Payload};
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn load<const N: usize>(config: &str) -> Model<N> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config").join(config);
        ModelConfig::load(&path).unwrap().build::<N>().unwrap()
    }

    /// Random states of `model`, the paper's start poses among them: `(q, q̇, τ)`.
    fn states(seed: u64) -> Vec<[SVector<f64, 6>; 3]> {
        let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(seed);
        let deg = std::f64::consts::PI / 180.0;
        let start = SVector::<f64, 6>::from([
            0.0,
            40.0 * deg,
            -40.0 * deg,
            -50.0 * deg,
            -40.0 * deg,
            -50.0 * deg,
        ]);
        let mut out = vec![
            [SVector::zeros(), SVector::zeros(), SVector::zeros()],
            [start, SVector::zeros(), SVector::zeros()],
        ];
        for _ in 0..500 {
            let mut draw = |scale: f64| SVector::from_fn(|_, _| rng.random_range(-scale..scale));
            out.push([draw(3.0), draw(5.0), draw(100.0)]);
        }
        out
    }

    /// The planar pass gives the general pass's `q̈` to the bit (`==`: up to the sign of an
    /// exact zero) on the paper's planar robot, with armature and an in-plane payload too.
    #[test]
    fn the_planar_pass_is_the_spatial_pass_to_the_bit() {
        let mut model = load::<6>("model-planar6.toml");
        assert!(model.planar, "the paper's planar robot lies in the plane");
        let check = |model: &Model<6>, what: &str| {
            for [q, dq, tau] in states(7) {
                let planar = model.planar_forward_dynamics(&q, &dq, &tau).unwrap();
                let spatial = model.spatial_forward_dynamics(&q, &dq, &tau).unwrap();
                for k in 0..6 {
                    assert!(
                        planar[k] == spatial[k],
                        "{what}: joint {k} at q = {q:?}, q̇ = {dq:?}: {:e} against {:e}",
                        planar[k],
                        spatial[k]
                    );
                }
            }
        };
        check(&model, "as loaded");
        model.set_armature([0.3, 0.01, 0.02, 0.0, 0.05, 0.001]).unwrap();
        check(&model, "with armature");
        let tcp = model.frame_id("tcp").unwrap();
        let mut payload = Payload::zero();
        payload.mass = 0.7;
        payload.com = Vector3::new(0.05, -0.02, 0.0);
        payload.inertia = Matrix3::new(0.01, 0.002, 0.0, 0.002, 0.02, 0.0, 0.0, 0.0, 0.003);
        model.set_payload(Some((tcp, payload))).unwrap();
        assert!(model.planar);
        check(&model, "with a payload in the plane");
    }

    /// Every output of the planar sweep equals the general sweep's to the bit (`==`).
    #[test]
    fn the_planar_sweep_is_the_spatial_sweep_to_the_bit() {
        let mut model = load::<6>("model-planar6.toml");
        model.set_armature([0.3, 0.01, 0.02, 0.0, 0.05, 0.001]).unwrap();
        let ids = ["tcp", "planar6_base", "planar6_link_3"].map(|f| model.frame_id(f).unwrap());
        let mut planar = Workspace::<f64, 6, 3>::new(ids);
        let mut spatial = Workspace::<f64, 6, 3>::new(ids);
        let same = |what: &str, a: &[f64], b: &[f64]| {
            assert_eq!(a.len(), b.len());
            for (k, (x, y)) in a.iter().zip(b).enumerate() {
                assert!(x == y, "{what}[{k}]: {x:e} against {y:e}");
            }
        };
        for [q, dq, _] in states(11) {
            model.planar_sweep(&q, &dq, &mut planar);
            model.spatial_sweep(&q, &dq, &mut spatial);
            let (p, s) = (&planar.kinematics, &spatial.kinematics);
            for k in 0..6 {
                same(
                    "body rotation",
                    p.body_pose[k].rotation.matrix().as_slice(),
                    s.body_pose[k].rotation.matrix().as_slice(),
                );
                same(
                    "body origin",
                    p.body_pose[k].translation.vector.as_slice(),
                    s.body_pose[k].translation.vector.as_slice(),
                );
                for (what, a, b) in [
                    ("axis", &p.axis[k], &s.axis[k]),
                    ("velocity", &p.velocity[k], &s.velocity[k]),
                    ("axis rate", &p.axis_dot[k], &s.axis_dot[k]),
                ] {
                    same(what, a.angular.as_slice(), b.angular.as_slice());
                    same(what, a.linear.as_slice(), b.linear.as_slice());
                }
            }
            for (a, b) in planar.frames.iter().zip(&spatial.frames) {
                same(
                    "frame rotation",
                    a.pose.rotation.matrix().as_slice(),
                    b.pose.rotation.matrix().as_slice(),
                );
                same(
                    "frame origin",
                    a.pose.translation.vector.as_slice(),
                    b.pose.translation.vector.as_slice(),
                );
                same("J", a.jacobian.as_slice(), b.jacobian.as_slice());
                same("J̇", a.jacobian_dot.as_slice(), b.jacobian_dot.as_slice());
            }
            same("M", planar.mass_matrix.as_slice(), spatial.mass_matrix.as_slice());
            same("C", planar.coriolis.as_slice(), spatial.coriolis.as_slice());
            same("g", planar.gravity.as_slice(), spatial.gravity.as_slice());
        }
    }

    /// Anything out of the plane sends the model to the general pass.
    #[test]
    fn out_of_the_plane_is_not_planar() {
        let mut model = load::<6>("model-planar6.toml");
        model.set_gravity(Vector3::new(0.0, -9.81, 0.1));
        assert!(!model.planar, "gravity with a z part");
        model.set_gravity(Vector3::new(0.0, -9.81, 0.0));
        assert!(model.planar);
        let tcp = model.frame_id("tcp").unwrap();
        let mut payload = Payload::zero();
        payload.mass = 0.7;
        payload.com = Vector3::new(0.0, 0.0, 0.01);
        model.set_payload(Some((tcp, payload))).unwrap();
        assert!(!model.planar, "a payload off the plane");
        model.set_payload(None).unwrap();
        assert!(model.planar);
        payload.com = Vector3::zeros();
        payload.inertia = Matrix3::new(0.01, 0.0, 0.001, 0.0, 0.01, 0.0, 0.001, 0.0, 0.01);
        model.set_payload(Some((tcp, payload))).unwrap();
        assert!(!model.planar, "a product of inertia I_xz");
        assert!(!load::<7>("model-lwr.toml").planar, "the LWR");
    }
}

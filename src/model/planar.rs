//! Forward dynamics of a planar chain: the articulated-body algorithm of
//! [`Model::forward_dynamics`] in the three coordinates that move.
//!
//! A chain is planar when everything lies in the x-y plane of `base`: every revolute axis is
//! `±z`, every prismatic axis and every joint origin's offset lie in the plane, every origin
//! turns only about `z`, every centre of mass lies in the plane with no product of inertia
//! coupling it out of the plane (`I_xz = I_yz = 0`), and gravity has no `z` part. Then the
//! spatial vectors of the general pass hold zeros in the same three places throughout — the
//! angular `x`, `y` and the linear `z` parts — and the articulated inertias are block
//! diagonal. What is left is the plane's own spatial algebra on `(ω_z, v_x, v_y)`: 3-vectors
//! and 3×3 inertias instead of 6-vectors and 6×6 matrices, about a quarter of the
//! arithmetic.
//!
//! Each quantity here is computed from the same non-zero terms, in the same order, as in the
//! general pass: the zeros it leaves out add nothing to a sum (`x + 0 = x`) and the ones it
//! keeps multiply as they would there. So the two agree to the bit, up to the sign of an
//! exact zero (the tests below check it on random states of the paper's planar robot), and a
//! simulation keeps its results whichever pass it runs on: the Monte Carlo of the paper writes
//! the same summary, in 0.67–0.69× the time (`docs/performance.md`).

use super::spatial::{Real, real};
use super::{JointKind, Model};
use nalgebra::{Matrix2, Matrix3, SVector, Vector2, Vector3};

/// `true` when a rotation matrix turns only about `z`: its `z` row and column are `e_z`.
fn turns_about_z(r: &Matrix3<f64>) -> bool {
    r[(0, 2)] == 0.0 && r[(1, 2)] == 0.0 && r[(2, 0)] == 0.0 && r[(2, 1)] == 0.0 && r[(2, 2)] == 1.0
}

impl<const N: usize> Model<N> {
    /// Whether the chain, its bodies and gravity lie in the x-y plane of `base` (see the
    /// module docs), so that [`Model::forward_dynamics`] can take the planar pass.
    pub(crate) fn lies_in_plane(&self) -> bool {
        let joints = self.joints.iter().all(|joint| {
            let axis = match joint.kind {
                JointKind::Revolute => {
                    joint.axis.x == 0.0 && joint.axis.y == 0.0 && joint.axis.z.abs() == 1.0
                }
                JointKind::Prismatic => joint.axis.z == 0.0,
            };
            axis && turns_about_z(joint.origin.rotation.matrix())
                && joint.origin.translation.vector.z == 0.0
        });
        let bodies = self.bodies.iter().all(|body| {
            let i = &body.inertia;
            body.com.z == 0.0
                && i[(0, 2)] == 0.0
                && i[(1, 2)] == 0.0
                && i[(2, 0)] == 0.0
                && i[(2, 1)] == 0.0
        });
        joints && bodies && self.gravity.z == 0.0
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
        // The forward pass: each body's rotation (the x-y block) and origin, its joint's
        // axis S_k, its velocity V_k and the axis rate Ṡ_k = V_k × S_k, whose angular part is
        // ω_z × ω_z = 0.
        let mut rotation = [Matrix2::<T>::identity(); N];
        let mut origin = [Vector2::<T>::zeros(); N];
        let mut axis = [Vector3::<T>::zeros(); N];
        let mut velocity = [Vector3::<T>::zeros(); N];
        let mut axis_dot = [Vector3::<T>::zeros(); N];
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
                    rotation[k] =
                        Matrix2::from_columns(&[r_0 * cos + r_1 * sin, r_1 * cos - r_0 * sin]);
                    origin[k] = point;
                    // S = (z, p × z) with z = (0, 0, ±1).
                    let z: T = real(joint.axis.z);
                    Vector3::new(z, point.y * z, zero - point.x * z)
                }
                JointKind::Prismatic => {
                    let z = joint_rotation * joint.axis.xy().map(real::<T>);
                    rotation[k] = joint_rotation;
                    origin[k] = point + z * q[k];
                    Vector3::new(zero, z.x, z.y)
                }
            };
            let v = parent_velocity + s * dq[k];
            axis[k] = s;
            velocity[k] = v;
            // (v × ω_S + ω × v_S) in the plane, (v, ω) = (v.y, v.z; v.x) and likewise for S.
            axis_dot[k] =
                Vector3::new(zero, v.z * s.x + (zero - v.x * s.z), (zero - v.y * s.x) + v.x * s.y);
            parent_rotation = rotation[k];
            parent_origin = origin[k];
            parent_velocity = v;
        }
        // The backward pass: articulated inertias I^A_k and bias forces p^A_k.
        let mut u_axis = [Vector3::<T>::zeros(); N];
        let mut d = [zero; N];
        let mut u = [zero; N];
        let mut child_inertia = Matrix3::<T>::zeros();
        let mut child_bias = Vector3::<T>::zeros();
        for k in (0..N).rev() {
            let body = &self.bodies[k];
            let mass: T = real(body.mass);
            let com = rotation[k] * body.com.xy().map(real::<T>) + origin[k];
            let h = com * mass;
            let rotational = real::<T>(body.inertia[(2, 2)]) + h.dot(&com);
            // The bias V ×* I V from the momentum I V = (n, f); n_z does not enter it
            // (ω × n has no z part in the plane).
            let (w, vx, vy) = (velocity[k].x, velocity[k].y, velocity[k].z);
            let f = Vector2::new(vx * mass - h.y * w, vy * mass - (zero - h.x * w));
            let mut bias = Vector3::new(vx * f.y - vy * f.x, zero - w * f.y, w * f.x);
            #[rustfmt::skip]
            let mut inertia = Matrix3::new(
                rotational, -h.y,  h.x,
                -h.y,       mass, zero,
                h.x,        zero, mass,
            );
            if k + 1 < N {
                inertia += child_inertia;
                bias += child_bias;
            }
            let s = &axis[k];
            let uk = inertia * s;
            let dk = s.dot(&uk) + real::<T>(self.armature[k]);
            if dk.partial_cmp(&zero) != Some(std::cmp::Ordering::Greater) {
                return None;
            }
            u_axis[k] = uk;
            d[k] = dk;
            u[k] = tau[k] - s.dot(&bias);
            if k > 0 {
                let c = axis_dot[k] * dq[k];
                for j in 0..3 {
                    let mut column = inertia.column_mut(j);
                    column -= uk * uk[j] / dk;
                }
                child_bias = bias + inertia * c + uk * (u[k] / dk);
                child_inertia = inertia;
            }
        }
        let mut ddq = SVector::<T, N>::zeros();
        let g = self.gravity.xy().map(real::<T>);
        let mut a = Vector3::new(zero, -g.x, -g.y);
        for k in 0..N {
            a += axis_dot[k] * dq[k];
            ddq[k] = (u[k] - u_axis[k].dot(&a)) / d[k];
            a += axis[k] * ddq[k];
        }
        Some(ddq)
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

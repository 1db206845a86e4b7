//! The fused per-cycle entry point: one forward pass and one composite pass give the poses,
//! the requested frames' Jacobians and their derivatives, `M`, `C` and `g`.

use super::dynamics::CompositeOutputs;
use super::spatial::Real;
use super::{FrameId, Kinematics, Model};
use nalgebra::{IsometryMatrix3, SMatrix, SVector};

/// Pose, Jacobian and Jacobian derivative of one requested frame (see
/// [the module docs](super) for the conventions).
#[derive(Debug, Clone, Copy)]
pub struct FrameKinematics<T: Real, const N: usize> {
    /// The frame's pose in `base`.
    pub pose: IsometryMatrix3<T>,
    /// Geometric Jacobian, 6×N, linear rows first.
    pub jacobian: SMatrix<T, 6, N>,
    /// Its time derivative `J̇(q, q̇)`.
    pub jacobian_dot: SMatrix<T, 6, N>,
}

/// Preallocated results of [`Model::sweep`] for `F` requested frames: the "Data" half of the
/// Model/Data split. Create it once at start-up; every sweep overwrites it.
#[derive(Debug, Clone)]
pub struct Workspace<T: Real, const N: usize, const F: usize> {
    pub(super) frame_ids: [FrameId; F],
    /// The forward pass (body poses, axes, velocities).
    pub kinematics: Kinematics<T, N>,
    /// The requested frames, in the order given to [`Workspace::new`].
    pub frames: [FrameKinematics<T, N>; F],
    /// `M(q)` [kg·m²], armature included.
    pub mass_matrix: SMatrix<T, N, N>,
    /// `C(q, q̇)` [N·m·s], Christoffel-consistent.
    pub coriolis: SMatrix<T, N, N>,
    /// `g(q)` [N·m].
    pub gravity: SVector<T, N>,
}

impl<T: Real, const N: usize, const F: usize> Workspace<T, N, F> {
    /// A workspace for the given frames (see [`Model::frame_id`]).
    pub fn new(frame_ids: [FrameId; F]) -> Self {
        let zero_frame = FrameKinematics {
            pose: IsometryMatrix3::identity(),
            jacobian: SMatrix::zeros(),
            jacobian_dot: SMatrix::zeros(),
        };
        Self {
            frame_ids,
            kinematics: Kinematics::default(),
            frames: [zero_frame; F],
            mass_matrix: SMatrix::zeros(),
            coriolis: SMatrix::zeros(),
            gravity: SVector::zeros(),
        }
    }

    /// The frames this workspace computes.
    pub fn frame_ids(&self) -> &[FrameId; F] {
        &self.frame_ids
    }
}

impl<const N: usize> Model<N> {
    /// Everything a control cycle needs from the model at `(q, q̇)`, from one kinematic
    /// sweep, into `ws`. A chain that lies in the x-y plane (the paper's planar robot) sweeps
    /// in the plane's three coordinates, with the same results to the bit (`planar`).
    ///
    /// # Panics
    /// If `ws` was made with frame ids of another model that has fewer frames.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls; O(N²) (the Coriolis matrix's entries).
    pub fn sweep<T: Real, const F: usize>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        ws: &mut Workspace<T, N, F>,
    ) {
        if self.planar {
            self.planar_sweep(q, dq, ws);
        } else {
            self.spatial_sweep(q, dq, ws);
        }
    }

    /// [`Model::sweep`] in 6-vectors, for any chain.
    #[inline(always)]
    pub(crate) fn spatial_sweep<T: Real, const F: usize>(
        &self,
        q: &SVector<T, N>,
        dq: &SVector<T, N>,
        ws: &mut Workspace<T, N, F>,
    ) {
        self.forward_pass(q, dq, &mut ws.kinematics);
        for (id, frame) in ws.frame_ids.iter().zip(ws.frames.iter_mut()) {
            frame.pose = ws.kinematics.frame_jacobians(
                self,
                *id,
                &mut frame.jacobian,
                &mut frame.jacobian_dot,
            );
        }
        self.composite_pass(
            &ws.kinematics,
            CompositeOutputs {
                mass_matrix: Some(&mut ws.mass_matrix),
                coriolis: Some(&mut ws.coriolis),
                gravity: Some(&mut ws.gravity),
            },
        );
    }
}

//! Typed views of the frame, Cartesian-vector, Jacobian and mass-matrix arrays, with the
//! conversions to `nalgebra` types. The storage orders are described once, in the crate
//! documentation ([Orders and frames](crate#orders-and-frames)).
//!
//! All conversions widen f32 to f64 (exactly) or round f64 to the nearest f32. None
//! allocates; none panics.

use nalgebra::{
    Isometry3, Matrix3, Rotation3, SMatrix, Translation3, Unit, UnitQuaternion, Vector3, Vector6,
};

use crate::NUM_JOINTS;

/// Row `i` of the conventional order (x y z, rx ry rz) is row `KUKA_ROW_OF[i]` of the KUKA
/// order (x y z, rz ry rx), and vice versa: swapping rows 3 and 5 is its own inverse.
const SWAP_ROT_ORDER: [usize; 6] = [0, 1, 2, 5, 4, 3];

/// A homogeneous transform as sent on the wire: the top three rows of the 4×4 matrix,
/// row-major, 12 f32 `[r00 r01 r02 px, r10 r11 r12 py, r20 r21 r22 pz]`.
///
/// The translation (metres) is at indices 3, 7, 11; the rotation is the remaining 3×3
/// block. `Default` is all zeros (what an unused field holds), which is *not* a valid
/// rotation; use [`Frame::IDENTITY`] for the identity transform.
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct Frame(pub [f32; 12]);

impl Frame {
    /// The identity transform.
    pub const IDENTITY: Self = Self([
        1.0, 0.0, 0.0, 0.0, //
        0.0, 1.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, 0.0,
    ]);

    /// Builds a frame from a rotation matrix and a translation \[m\].
    ///
    /// The matrix is stored as given; it is not checked or re-orthonormalised.
    pub fn from_rotation_translation(rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Self {
        let r = |i: usize, j: usize| rotation[(i, j)] as f32;
        let p = |i: usize| translation[i] as f32;
        Self([
            r(0, 0),
            r(0, 1),
            r(0, 2),
            p(0),
            r(1, 0),
            r(1, 1),
            r(1, 2),
            p(1),
            r(2, 0),
            r(2, 1),
            r(2, 2),
            p(2),
        ])
    }

    /// Builds a frame from an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let rotation = iso.rotation.to_rotation_matrix();
        Self::from_rotation_translation(rotation.matrix(), &iso.translation.vector)
    }

    /// The 3×3 rotation block, exactly as sent (not re-orthonormalised).
    pub fn rotation(&self) -> Matrix3<f64> {
        let f = |k: usize| f64::from(self.0[k]);
        // `Matrix3::new` takes its arguments row by row.
        Matrix3::new(f(0), f(1), f(2), f(4), f(5), f(6), f(8), f(9), f(10))
    }

    /// The translation \[m\] (indices 3, 7, 11).
    pub fn translation(&self) -> Vector3<f64> {
        Vector3::new(f64::from(self.0[3]), f64::from(self.0[7]), f64::from(self.0[11]))
    }

    /// The frame as an isometry.
    ///
    /// The rotation block is converted to a unit quaternion in closed form and normalised,
    /// which absorbs the f32 rounding of the wire. The block is assumed to be a rotation;
    /// a far-from-orthonormal block (such as all zeros) gives a meaningless (possibly NaN)
    /// rotation, never a panic.
    ///
    /// # Real-time
    ///
    /// No allocation, no loop: a fixed number of floating-point operations.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let rotation = Rotation3::from_matrix_unchecked(self.rotation());
        let q = UnitQuaternion::from_rotation_matrix(&rotation).into_inner();
        Isometry3::from_parts(Translation3::from(self.translation()), Unit::new_normalize(q))
    }
}

/// A Cartesian 6-vector in KUKA order: three linear components (x, y, z), then the three
/// rotational ones in the order **about z, about y, about x**.
///
/// Used for the TCP wrenches (`est_ext_tcp_ft`, `add_tcp_ft`: Fx Fy Fz \[N\], Tz Ty Tx \[Nm\])
/// and the Cartesian stiffness and damping (`cart_stiffness`, `cart_damping`: Cx Cy Cz,
/// then Ca (about z), Cb (about y), Cc (about x)). [`linear`](Self::linear),
/// [`angular`](Self::angular) and [`to_conventional`](Self::to_conventional) return the
/// rotational part in the usual x y z order.
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct CartVector(pub [f32; 6]);

impl CartVector {
    /// Builds the vector from its linear part (x, y, z; e.g. force \[N\]) and its angular part
    /// in conventional order (about x, y, z; e.g. torque \[Nm\]).
    pub fn from_linear_angular(linear: &Vector3<f64>, angular: &Vector3<f64>) -> Self {
        Self([
            linear.x as f32,
            linear.y as f32,
            linear.z as f32,
            angular.z as f32,
            angular.y as f32,
            angular.x as f32,
        ])
    }

    /// The linear part (x, y, z), e.g. the force \[N\] of a wrench.
    pub fn linear(&self) -> Vector3<f64> {
        Vector3::new(f64::from(self.0[0]), f64::from(self.0[1]), f64::from(self.0[2]))
    }

    /// The angular part in conventional order (about x, y, z), e.g. the torque \[Nm\] of a
    /// wrench. Reads wire indices 5, 4, 3.
    pub fn angular(&self) -> Vector3<f64> {
        Vector3::new(f64::from(self.0[5]), f64::from(self.0[4]), f64::from(self.0[3]))
    }

    /// The vector in conventional order (x y z, rx ry rz).
    pub fn to_conventional(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| f64::from(self.0[SWAP_ROT_ORDER[i]]))
    }

    /// Builds the vector from conventional order (x y z, rx ry rz).
    pub fn from_conventional(v: &Vector6<f64>) -> Self {
        Self(core::array::from_fn(|i| v[SWAP_ROT_ORDER[i]] as f32))
    }
}

/// The 6×7 Jacobian as sent: row-major, `J[i][j]` at index `7 * i + j`, rows in KUKA order
/// **x y z, rz ry rx** (linear rows first, then the rotational rows about z, y, x).
///
/// [`to_conventional`](Self::to_conventional) swaps rows 3 and 5 to give the usual
/// geometric Jacobian with rows x y z, rx ry rz.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct Jacobian(pub [f32; 6 * NUM_JOINTS]);

impl Default for Jacobian {
    fn default() -> Self {
        Self([0.0; 6 * NUM_JOINTS])
    }
}

impl Jacobian {
    /// The matrix with the rows in KUKA order (x y z, rz ry rx), exactly as stored.
    pub fn to_kuka_order(&self) -> SMatrix<f64, 6, NUM_JOINTS> {
        SMatrix::from_fn(|i, j| f64::from(self.0[NUM_JOINTS * i + j]))
    }

    /// The matrix with the rows in conventional order (x y z, rx ry rz).
    pub fn to_conventional(&self) -> SMatrix<f64, 6, NUM_JOINTS> {
        SMatrix::from_fn(|i, j| f64::from(self.0[NUM_JOINTS * SWAP_ROT_ORDER[i] + j]))
    }

    /// Builds the wire form from a matrix with rows in KUKA order (x y z, rz ry rx).
    pub fn from_kuka_order(m: &SMatrix<f64, 6, NUM_JOINTS>) -> Self {
        Self(core::array::from_fn(|k| m[(k / NUM_JOINTS, k % NUM_JOINTS)] as f32))
    }

    /// Builds the wire form from a matrix with rows in conventional order
    /// (x y z, rx ry rz); this is what a simulated controller writes.
    pub fn from_conventional(m: &SMatrix<f64, 6, NUM_JOINTS>) -> Self {
        Self(core::array::from_fn(|k| m[(SWAP_ROT_ORDER[k / NUM_JOINTS], k % NUM_JOINTS)] as f32))
    }
}

/// The 7×7 joint-space mass (inertia) matrix as sent: row-major, `M[i][j]` at index
/// `7 * i + j`. It is symmetric, so the order only matters for a corrupted or simulated
/// matrix.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct MassMatrix(pub [f32; NUM_JOINTS * NUM_JOINTS]);

impl Default for MassMatrix {
    fn default() -> Self {
        Self([0.0; NUM_JOINTS * NUM_JOINTS])
    }
}

impl MassMatrix {
    /// The matrix (element `(i, j)` from index `7 * i + j`).
    pub fn to_matrix(&self) -> SMatrix<f64, NUM_JOINTS, NUM_JOINTS> {
        SMatrix::from_fn(|i, j| f64::from(self.0[NUM_JOINTS * i + j]))
    }

    /// Builds the wire form (row-major) from a matrix.
    pub fn from_matrix(m: &SMatrix<f64, NUM_JOINTS, NUM_JOINTS>) -> Self {
        Self(core::array::from_fn(|k| m[(k / NUM_JOINTS, k % NUM_JOINTS)] as f32))
    }
}

//! Piecewise quintic tracks, one per hierarchy level, and the math they are made of: the
//! quintic Hermite polynomial, the C¹ velocity rule of interior knots, and orientation
//! segments `Q(t) = exp(r(t)) Q_k` with a quintic rotation vector `r(t)` (SLERP with a quintic
//! time scaling when the knots are at rest).
//!
//! A segment's polynomials are in the normalised time `τ = (t − t_k) / h ∈ [0, 1]`,
//! `h = t_{k+1} − t_k`; the boundary data are scaled to it (`h ẋ`, `h² ẍ`).

use super::super::control::Desired;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use std::cell::Cell;

/// Coefficients `c_0 … c_5` of the quintic `p(τ) = Σ c_i τ^i` with `p(0) = p0`, `p'(0) = v0`,
/// `p''(0) = a0`, `p(1) = p1`, `p'(1) = v1`, `p''(1) = a1` (derivatives in `τ`).
pub(super) fn hermite(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64) -> [f64; 6] {
    let d = p1 - p0;
    [
        p0,
        v0,
        0.5 * a0,
        10.0 * d - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1,
        -15.0 * d + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1,
        6.0 * d - 3.0 * v0 - 3.0 * v1 - 0.5 * a0 + 0.5 * a1,
    ]
}

/// `p(τ)`, `p'(τ)`, `p''(τ)` by Horner's rule.
#[inline]
fn poly(c: &[f64; 6], tau: f64) -> (f64, f64, f64) {
    let p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))));
    let d = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4] + tau * 5.0 * c[5])));
    let dd = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]));
    (p, d, dd)
}

/// The velocity of one coordinate at an interior knot without a given velocity: the slope of
/// the parabola through the knot and its neighbours, `(h₁ d₀ + h₀ d₁) / (h₀ + h₁)` with the
/// neighbouring chord slopes `d₀`, `d₁` and interval lengths `h₀`, `h₁`; zero where the
/// direction reverses or stops (`d₀ d₁ ≤ 0`).
pub(super) fn knot_velocity(
    (t0, x0): (f64, f64),
    (t1, x1): (f64, f64),
    (t2, x2): (f64, f64),
) -> f64 {
    let (h0, h1) = (t1 - t0, t2 - t1);
    let (d0, d1) = ((x1 - x0) / h0, (x2 - x1) / h1);
    if d0 * d1 <= 0.0 { 0.0 } else { (h1 * d0 + h0 * d1) / (h0 + h1) }
}

/// The coefficients of the left Jacobian of SO(3), `J_l(r) = I + a [r]× + b [r]×²`, and of
/// its rate: `a(θ) = (1 − cos θ)/θ²`, `b(θ) = (θ − sin θ)/θ³`, `α = a'(θ)/θ`, `β = b'(θ)/θ`
/// (`θ = |r|`), from their Taylor series below θ = 0.05.
fn so3_coefficients(r: &Vector3<f64>) -> (f64, f64, f64, f64) {
    let t2 = r.norm_squared();
    if t2 < 0.0025 {
        let t4 = t2 * t2;
        (
            0.5 - t2 / 24.0 + t4 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0,
            -1.0 / 12.0 + t2 / 180.0 - t4 / 6720.0,
            -1.0 / 60.0 + t2 / 1260.0 - t4 / 60480.0,
        )
    } else {
        let t = t2.sqrt();
        let (s, c) = t.sin_cos();
        (
            (1.0 - c) / t2,
            (t - s) / (t2 * t),
            (t * s - 2.0 * (1.0 - c)) / (t2 * t2),
            (t * (1.0 - c) - 3.0 * (t - s)) / (t2 * t2 * t),
        )
    }
}

/// Angular velocity and acceleration [rad/s, rad/s²] (base frame) of `exp(r(t))` from the
/// rotation vector and its rates: `ω = J_l(r) ṙ`,
/// `ω̇ = J_l(r) r̈ + (r·ṙ)(α r×ṙ + β r×(r×ṙ)) + b ṙ×(r×ṙ)`.
#[inline]
fn angular_rates(
    r: &Vector3<f64>,
    dr: &Vector3<f64>,
    ddr: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let (a, b, alpha, beta) = so3_coefficients(r);
    let jl = |v: &Vector3<f64>| {
        let rv = r.cross(v);
        v + rv * a + r.cross(&rv) * b
    };
    let rdr = r.cross(dr);
    let w = jl(dr);
    let dw = jl(ddr) + (rdr * alpha + r.cross(&rdr) * beta) * r.dot(dr) + dr.cross(&rdr) * b;
    (w, dw)
}

/// `J_l(r)` as a matrix.
fn left_jacobian(r: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b, _, _) = so3_coefficients(r);
    let k = r.cross_matrix();
    Matrix3::identity() + k * a + k * k * b
}

/// The rotation vector `φ` of `to · from⁻¹` on the short way (angle ∈ [0, π]) [rad].
pub(super) fn rotation_between(
    from: &UnitQuaternion<f64>,
    to: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let mut e = *(to * from.inverse()).quaternion();
    if e.w < 0.0 {
        e = -e;
    }
    let s = e.imag().norm();
    if s == 0.0 {
        return Vector3::zeros();
    }
    e.imag() * (2.0 * s.atan2(e.w) / s)
}

/// A knot of a vector level: time [s] and, per coordinate, position, velocity, acceleration.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct VectorKnot {
    pub(super) t: f64,
    pub(super) x: Vec<f64>,
    pub(super) dx: Vec<f64>,
    pub(super) ddx: Vec<f64>,
}

/// A knot of an orientation level: time [s], rotation, angular velocity and acceleration
/// (base frame) [rad/s, rad/s²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RotationKnot {
    pub(super) t: f64,
    pub(super) q: UnitQuaternion<f64>,
    pub(super) w: Vector3<f64>,
    pub(super) dw: Vector3<f64>,
}

/// The three rotation-vector quintics of an orientation segment from `k0` to `k1`:
/// `r(0) = 0`, `ṙ(0) = ω₀`, `r̈(0) = ω̇₀` (`J_l(0) = I`, `J̇_l(0) = 0`) and `r(1) = φ`,
/// `ṙ(1) = J_l(φ)⁻¹ ω₁`, `r̈(1) = J_l(φ)⁻¹ (ω̇₁ − (ω̇ of r̈ = 0))`, so that `ω`, `ω̇` are
/// continuous across knots. With both knots at rest this is `r = φ s(τ)`: SLERP with the
/// quintic time scaling `s = 10τ³ − 15τ⁴ + 6τ⁵`.
pub(super) fn rotation_segment(k0: &RotationKnot, k1: &RotationKnot) -> [[f64; 6]; 3] {
    let h = k1.t - k0.t;
    let phi = rotation_between(&k0.q, &k1.q);
    let jl_inv = left_jacobian(&phi).try_inverse().unwrap_or_else(Matrix3::identity);
    let dr1 = jl_inv * k1.w;
    let (_, dw_of_rate) = angular_rates(&phi, &dr1, &Vector3::zeros());
    let ddr1 = jl_inv * (k1.dw - dw_of_rate);
    let mut c = [[0.0; 6]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        *row = hermite(0.0, k0.w[i] * h, k0.dw[i] * h * h, phi[i], dr1[i] * h, ddr1[i] * h * h);
    }
    c
}

/// The coefficients of a vector segment from `k0` to `k1`, one `[c_0 … c_5]` per coordinate.
fn vector_segment(k0: &VectorKnot, k1: &VectorKnot) -> impl Iterator<Item = [f64; 6]> {
    let h = k1.t - k0.t;
    (0..k0.x.len()).map(move |r| {
        hermite(k0.x[r], k0.dx[r] * h, k0.ddx[r] * h * h, k1.x[r], k1.dx[r] * h, k1.ddx[r] * h * h)
    })
}

/// Vector level (translation, planar angle, joints) or orientation level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Shape {
    Vector,
    Rotation,
}

/// One level's piecewise quintic over its knots; before the first knot and after the last it
/// holds that knot at rest.
#[derive(Debug, Clone)]
pub(super) struct Track {
    shape: Shape,
    /// The level (index into `Desired::orientation`).
    level: usize,
    /// The level's first stacked row.
    offset: usize,
    /// Coordinates (3 for orientation: the rotation vector).
    dim: usize,
    /// Knot times [s], strictly increasing; at least one.
    times: Vec<f64>,
    /// Segment `k`'s coordinate `r` polynomial at `coeffs[k * dim + r]`.
    coeffs: Vec<[f64; 6]>,
    /// Vector levels: the knot positions, `positions[k * dim + r]`.
    positions: Vec<f64>,
    /// Orientation levels: the knot rotations.
    rotations: Vec<UnitQuaternion<f64>>,
    /// The segment of the last evaluation (the next one is most likely the same or the next).
    cursor: Cell<usize>,
}

impl Track {
    /// A vector track for the level at `level`, rows `offset..offset + dim`, through `knots`
    /// (at least one, strictly increasing times, `dim` values each).
    pub(super) fn vector(level: usize, offset: usize, dim: usize, knots: &[VectorKnot]) -> Self {
        let coeffs = knots.windows(2).flat_map(|w| vector_segment(&w[0], &w[1])).collect();
        Self {
            shape: Shape::Vector,
            level,
            offset,
            dim,
            times: knots.iter().map(|k| k.t).collect(),
            coeffs,
            positions: knots.iter().flat_map(|k| k.x.iter().copied()).collect(),
            rotations: Vec::new(),
            cursor: Cell::new(0),
        }
    }

    /// An orientation track for the level at `level` (rows `offset..offset + 3`).
    pub(super) fn rotation(level: usize, offset: usize, knots: &[RotationKnot]) -> Self {
        let coeffs =
            knots.windows(2).flat_map(|w| rotation_segment(&w[0], &w[1]).into_iter()).collect();
        Self {
            shape: Shape::Rotation,
            level,
            offset,
            dim: 3,
            times: knots.iter().map(|k| k.t).collect(),
            coeffs,
            positions: Vec::new(),
            rotations: knots.iter().map(|k| k.q).collect(),
            cursor: Cell::new(0),
        }
    }

    /// Number of segments.
    pub(super) fn segments(&self) -> usize {
        self.times.len() - 1
    }

    /// The time of the last knot [s].
    pub(super) fn end_time(&self) -> f64 {
        self.times[self.times.len() - 1]
    }

    /// Sets the value held by a single-knot track (a `hold` level) to `desired`'s.
    pub(super) fn anchor<const N: usize>(&mut self, desired: &Desired<N>) {
        match self.shape {
            Shape::Vector => {
                self.positions.copy_from_slice(desired.x.rows(self.offset, self.dim).as_slice())
            }
            Shape::Rotation => self.rotations[0] = desired.orientation[self.level],
        }
    }

    /// Prepends a segment over `[0, seconds]` from `from`'s values of this level (position,
    /// velocity, acceleration) to the track's first knot at rest, and a rest segment up to the
    /// first knot when that is later than 0; every knot moves `seconds` later.
    pub(super) fn prepend_approach<const N: usize>(&mut self, from: &Desired<N>, seconds: f64) {
        let (o, m) = (self.offset, self.dim);
        let mut times = vec![0.0];
        let (mut coeffs, mut positions, mut rotations) = (Vec::new(), Vec::new(), Vec::new());
        let rest = self.times[0] > 0.0;
        match self.shape {
            Shape::Vector => {
                let start = VectorKnot {
                    t: 0.0,
                    x: from.x.rows(o, m).iter().copied().collect(),
                    dx: from.dx.rows(o, m).iter().copied().collect(),
                    ddx: from.ddx.rows(o, m).iter().copied().collect(),
                };
                let first = VectorKnot {
                    t: seconds,
                    x: self.positions[..m].to_vec(),
                    dx: vec![0.0; m],
                    ddx: vec![0.0; m],
                };
                coeffs.extend(vector_segment(&start, &first));
                positions.extend_from_slice(&start.x);
                if rest {
                    coeffs.extend(first.x.iter().map(|&p| [p, 0.0, 0.0, 0.0, 0.0, 0.0]));
                    positions.extend_from_slice(&first.x);
                }
            }
            Shape::Rotation => {
                let start = RotationKnot {
                    t: 0.0,
                    q: from.orientation[self.level],
                    w: from.dx.fixed_rows::<3>(o).into_owned(),
                    dw: from.ddx.fixed_rows::<3>(o).into_owned(),
                };
                let first = RotationKnot {
                    t: seconds,
                    q: self.rotations[0],
                    w: Vector3::zeros(),
                    dw: Vector3::zeros(),
                };
                coeffs.extend(rotation_segment(&start, &first));
                rotations.push(start.q);
                if rest {
                    coeffs.extend([[0.0; 6]; 3]);
                    rotations.push(first.q);
                }
            }
        }
        if rest {
            times.push(seconds);
        }
        times.extend(self.times.iter().map(|t| t + seconds));
        coeffs.extend_from_slice(&self.coeffs);
        positions.extend_from_slice(&self.positions);
        rotations.extend_from_slice(&self.rotations);
        self.times = times;
        self.coeffs = coeffs;
        self.positions = positions;
        self.rotations = rotations;
        self.cursor.set(0);
    }

    /// The segment containing `t` (`times[k] ≤ t < times[k + 1]`), for `t` strictly inside
    /// the track: the cached one or its successor in O(1), else by bisection.
    #[inline]
    fn locate(&self, t: f64) -> usize {
        let k = self.cursor.get();
        let last = self.times.len() - 2;
        let inside = |k: usize| k <= last && self.times[k] <= t && t < self.times[k + 1];
        let k = if inside(k) {
            k
        } else if inside(k + 1) {
            k + 1
        } else {
            (self.times.partition_point(|&ti| ti <= t) - 1).min(last)
        };
        self.cursor.set(k);
        k
    }

    /// Writes this level's values at `t` [s] into `out`.
    ///
    /// # Real-time
    /// No allocation.
    #[inline]
    pub(super) fn write<const N: usize>(&self, t: f64, out: &mut Desired<N>) {
        let (o, m) = (self.offset, self.dim);
        let n = self.times.len();
        let rest = if t.is_nan() || t < self.times[0] {
            Some(0)
        } else if t >= self.times[n - 1] {
            Some(n - 1)
        } else {
            None
        };
        if let Some(k) = rest {
            for r in 0..m {
                out.x[o + r] = match self.shape {
                    Shape::Vector => self.positions[k * m + r],
                    Shape::Rotation => 0.0,
                };
                out.dx[o + r] = 0.0;
                out.ddx[o + r] = 0.0;
            }
            if self.shape == Shape::Rotation {
                out.orientation[self.level] = self.rotations[k];
            }
            return;
        }
        let k = self.locate(t);
        let h = self.times[k + 1] - self.times[k];
        let tau = (t - self.times[k]) / h;
        let (ih, ih2) = (1.0 / h, 1.0 / (h * h));
        let c = &self.coeffs[k * m..(k + 1) * m];
        match self.shape {
            Shape::Vector => {
                for r in 0..m {
                    let (p, d, dd) = poly(&c[r], tau);
                    out.x[o + r] = p;
                    out.dx[o + r] = d * ih;
                    out.ddx[o + r] = dd * ih2;
                }
            }
            Shape::Rotation => {
                let (mut r, mut dr, mut ddr) =
                    (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
                for i in 0..3 {
                    let (p, d, dd) = poly(&c[i], tau);
                    r[i] = p;
                    dr[i] = d * ih;
                    ddr[i] = dd * ih2;
                }
                let (w, dw) = angular_rates(&r, &dr, &ddr);
                out.orientation[self.level] =
                    UnitQuaternion::from_scaled_axis(r) * self.rotations[k];
                for i in 0..3 {
                    out.x[o + i] = 0.0;
                    out.dx[o + i] = w[i];
                    out.ddx[o + i] = dw[i];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed forms of `a, b, α, β` and their series agree where they meet, and `α`, `β`
    /// are the derivatives of `a`, `b` (central differences) divided by θ.
    #[test]
    fn so3_coefficients_are_consistent() {
        let at = |t: f64| so3_coefficients(&Vector3::new(t, 0.0, 0.0));
        let (below, above) = (at(0.05 - 1e-12), at(0.05 + 1e-12));
        assert!((below.0 - above.0).abs() < 1e-12 && (below.1 - above.1).abs() < 1e-12);
        assert!((below.2 - above.2).abs() < 1e-10 && (below.3 - above.3).abs() < 1e-10);
        for &t in &[0.01, 0.3, 1.0, 2.5] {
            let e = 1e-6;
            let (p, m, c) = (at(t + e), at(t - e), at(t));
            assert!(((p.0 - m.0) / (2.0 * e) / t - c.2).abs() < 1e-7, "α at {t}");
            assert!(((p.1 - m.1) / (2.0 * e) / t - c.3).abs() < 1e-7, "β at {t}");
        }
    }

    /// The quintic meets its six boundary conditions.
    #[test]
    fn hermite_meets_its_boundary_conditions() {
        let c = hermite(0.3, -1.2, 4.0, 2.0, 0.7, -3.0);
        let (p0, v0, a0) = poly(&c, 0.0);
        let (p1, v1, a1) = poly(&c, 1.0);
        for (got, want) in [(p0, 0.3), (v0, -1.2), (a0, 4.0), (p1, 2.0), (v1, 0.7), (a1, -3.0)] {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }
}

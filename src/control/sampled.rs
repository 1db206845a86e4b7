//! The sampled-data gain check: whether each level's stiffness and damping, with the
//! inertia `Λ_i` the level has, stay stable when the law runs at the control period `T`
//! with the robot's delays, with a margin, over the workspace.
//!
//! **Model, per level and per eigen-direction.** In the decoupled coordinates the closed
//! loop of a level is (34) without the coupling, `Λ_i ẍ + D_i ẋ + K_i x = 0`. In
//! `y = Λ_i^{1/2} x` it reads `ÿ + D̃ ẏ + K̃ y = 0` with `K̃ = Λ_i^{−1/2} K_i Λ_i^{−1/2}`,
//! `D̃ = Λ_i^{−1/2} D_i Λ_i^{−1/2}`; along each eigenvector `v` of `K̃` (eigenvalue `ω_n²`,
//! the eigen-directions of `Λ⁻¹K`) it is the scalar `ÿ + β ẏ + ω_n² y = 0` with
//! `β = vᵀ D̃ v` (exact when `K̃` and `D̃` commute, as with scalar gains or the damping-ratio
//! design of a scalar stiffness; otherwise the Rayleigh quotient of the damping on that
//! direction). What the daemon does to it each period, in units of `T`:
//!
//! ```text
//! a = ω_n² T²,  b = β T  (= D T / Λ for a scalar level)
//! δ_k = x_k − x_{k−1}                       velocity by the backward difference …
//! y_k = y_{k−1} + α (δ_k − y_{k−1})        … and the optional low-pass (α = 1 − e^{−2π f_c T}; 1 without)
//! u_k = −a x_k − b y_k                     the force, normalised by T²/Λ
//! x_{k+1} = x_k + w_k + u_{k−1} / 2        the zero-order hold over one period …
//! w_{k+1} = w_k + u_{k−1}                  … of the force computed one period earlier
//! ```
//!
//! (`w = T ẋ`, `θ = latency / T`): the force computed from the measurement at `t_k` acts from
//! `t_k + θ T` until the next one takes over (the zero-order hold, shifted by the answer's
//! latency; before it the previous force still acts). The five poles of this loop must lie
//! inside the unit circle. For `a → 0` that needs `b < 2` at `θ = 0`, `b < 1.35` at
//! `θ = 0.3`, `b < 0.83` at `θ = 1` (a whole period late); stiffness lowers the bound.
//! The default latency is the 300 µs at the 99.9th percentile that `lwrd check` requires of
//! the loop.
//!
//! **Margin.** The gain margin of a direction is the largest factor `g` by which its gains
//! (both `a` and `b`) can be multiplied with the loop still stable — the same as the robot's
//! true inertia being `1/g` of the model's (a payload left out, the reflected rotor inertia,
//! which is an assumption). The check requires `g ≥ gain_margin` (default 1.25) for every
//! direction of every level at every sample pose. The planar robot's third level of
//! simulations #2/#3 at 1 ms (`D T / Λ ≈ 1.1`) fails it (margin 1.21); at the 0.5 ms the
//! paper runs use it passes. The shipped LWR hierarchy's joint-1 level is the closest:
//! near `q2 = 0` joint 1 moves in the null space of levels 1–2 with little inertia
//! (`Λ_3 ≈ 0.03 kg·m²` with the assumed armature), `D T / Λ ≈ 0.99`, margin 1.35.
//!
//! **Workspace.** The poses are a Halton sequence filling the joint limits (deterministic);
//! poses where a level's pivot ratio is below the singularity floor are left out (the
//! singularity guard owns them, and `Λ` there is large, which only slows the loop down).
//! Feedback linearisation shapes every level to `Λ_des = I`: its check uses `Λ_i = I`.

use super::ControlError;
use super::hierarchy::Hierarchy;
use super::law::{Controller, Law};
use crate::model::Model;
use nalgebra::{DMatrix, Matrix5, SVector};
use serde::Serialize;

/// The largest gain margin reported (a level this robust is not worth a longer search).
pub const MAX_MARGIN: f64 = 1000.0;

/// What the check assumes about the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledData {
    /// The control period `T` \[s\].
    pub period: f64,
    /// The gain margin every direction must have (≥ 1).
    pub gain_margin: f64,
    /// The velocity estimate's low-pass cutoff \[Hz\] (`None`: plain differences).
    pub velocity_cutoff_hz: Option<f64>,
    /// How long after its measurement a torque acts \[s\] (at most `period`).
    pub latency: f64,
    /// How many poses of the workspace are sampled.
    pub poses: usize,
}

impl SampledData {
    /// FRI at 1 kHz.
    pub const DEFAULT_PERIOD: f64 = 1e-3;
    /// 1.25 (about 2 dB).
    pub const DEFAULT_GAIN_MARGIN: f64 = 1.25;
    /// The loop's latency at the 99.9th percentile that `lwrd check` requires.
    pub const DEFAULT_LATENCY: f64 = 3e-4;
    /// Poses sampled by default.
    pub const DEFAULT_POSES: usize = 256;

    /// Checked settings: `period` in [0.1 ms, 100 ms] (FRI's 1–100 ms, and the paper's 0.5 ms
    /// simulations), `gain_margin` in [1, 100], `latency` in [0, `period`], `poses` in
    /// [1, 100 000].
    ///
    /// # Errors
    /// [`ControlError::Config`] naming the setting and the value.
    pub fn new(
        period: f64,
        gain_margin: f64,
        velocity_cutoff_hz: Option<f64>,
        latency: f64,
        poses: usize,
    ) -> Result<Self, ControlError> {
        let bad = |key: &str, value: String, reason: &str| ControlError::Config {
            key: key.into(),
            value,
            reason: reason.into(),
        };
        if !(1e-4..=0.1).contains(&period) {
            return Err(bad("period", format!("{period:?}"), "a control period in [1e-4, 0.1] s"));
        }
        if !(1.0..=100.0).contains(&gain_margin) {
            return Err(bad("gain_margin", format!("{gain_margin:?}"), "a factor in [1, 100]"));
        }
        if !(0.0..=period).contains(&latency) {
            return Err(bad(
                "latency",
                format!("{latency:?}"),
                &format!("a latency in [0, {period}] s (the period)"),
            ));
        }
        if !(1..=100_000).contains(&poses) {
            return Err(bad("gain_check_poses", poses.to_string(), "from 1 to 100000 poses"));
        }
        Ok(Self { period, gain_margin, velocity_cutoff_hz, latency, poses })
    }

    /// The same loop at another FRI period \[s\] (the one the KRC reports): the latency
    /// is kept (at most the new period), the velocity cutoff kept while below the new
    /// Nyquist frequency.
    ///
    /// # Errors
    /// [`ControlError::Config`] for a period outside [0.1 ms, 100 ms], or a cutoff above
    /// the new Nyquist frequency, naming the period.
    pub fn at_period(&self, period: f64) -> Result<Self, ControlError> {
        if let Some(f) = self.velocity_cutoff_hz
            && f > 0.5 / period
        {
            return Err(ControlError::Config {
                key: "velocity_cutoff_hz".into(),
                value: f.to_string(),
                reason: format!("above the Nyquist frequency {} Hz of {period} s", 0.5 / period),
            });
        }
        let latency = self.latency.min(period);
        Self::new(period, self.gain_margin, self.velocity_cutoff_hz, latency, self.poses)
    }

    /// The low-pass coefficient `α` (1 without a filter).
    fn alpha(&self) -> f64 {
        self.velocity_cutoff_hz
            .map_or(1.0, |f| 1.0 - (-2.0 * std::f64::consts::PI * f * self.period).exp())
    }
}

/// The loop of one direction, normalised (see the module): state `(x, w, x_prev, y, u_prev)`.
fn loop_matrix(a: f64, b: f64, alpha: f64, theta: f64) -> Matrix5<f64> {
    // u_new = −a x − b y', y' = (1 − α) y + α (x − x_prev).
    let u = [-(a + b * alpha), 0.0, b * alpha, -b * (1.0 - alpha), 0.0];
    // u_prev over θ, u_new over 1 − θ of the period.
    let (c_old, c_new) = (theta - theta * theta / 2.0, (1.0 - theta).powi(2) / 2.0);
    let mut m = Matrix5::zeros();
    for (j, &uj) in u.iter().enumerate() {
        m[(0, j)] = c_new * uj;
        m[(1, j)] = (1.0 - theta) * uj;
        m[(4, j)] = uj;
    }
    m[(0, 0)] += 1.0;
    m[(0, 1)] += 1.0;
    m[(0, 4)] += c_old;
    m[(1, 1)] += 1.0;
    m[(1, 4)] += theta;
    m[(2, 0)] = 1.0;
    m[(3, 0)] = alpha;
    m[(3, 2)] = -alpha;
    m[(3, 3)] = 1.0 - alpha;
    m
}

/// The largest pole magnitude of a direction's loop.
fn pole_radius(a: f64, b: f64, alpha: f64, theta: f64) -> f64 {
    loop_matrix(a, b, alpha, theta)
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// The gain margin of a direction: the largest `g ≤ MAX_MARGIN` with the loop at `(g a, g b)`
/// stable (0 when it is unstable however small the gains; the stable factors form an
/// interval from 0).
fn gain_margin(a: f64, b: f64, alpha: f64, theta: f64) -> f64 {
    let stable = |g: f64| pole_radius(g * a, g * b, alpha, theta) < 1.0;
    let (mut lo, mut hi) = (1e-6, MAX_MARGIN);
    if stable(hi) {
        return MAX_MARGIN;
    }
    if !stable(lo) {
        return 0.0;
    }
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if stable(mid) {
            lo = mid
        } else {
            hi = mid
        }
        if hi / lo < 1.0 + 1e-6 {
            break;
        }
    }
    lo
}

/// A level's direction closest to instability over the sampled poses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelMargin {
    /// 1-based level.
    pub level: usize,
    /// Its label.
    pub name: String,
    /// The gain margin there (at most [`MAX_MARGIN`]).
    pub margin: f64,
    /// `ω_n T` of that direction.
    pub omega_t: f64,
    /// `β T` of that direction (`D T / Λ` for a scalar level).
    pub damping_t: f64,
    /// Its damping ratio `ζ = β / (2 ω_n)`.
    pub damping_ratio: f64,
    /// The pose [rad or m].
    pub q: Vec<f64>,
}

/// The check's result for a hierarchy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GainCheck {
    /// `T` \[s\].
    pub period: f64,
    /// The margin required.
    pub required: f64,
    /// Poses sampled.
    pub poses: usize,
    /// Poses left out as singular.
    pub singular_poses: usize,
    /// Per level, its direction closest to instability.
    pub levels: Vec<LevelMargin>,
}

/// The `i`-th point (from 1) of the Halton sequence in dimension `d` (`d`-th prime base).
fn halton(mut i: usize, base: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

const PRIMES: [usize; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

/// The first `count` poses of the workspace sequence: a Halton sequence filling the joint
/// limits (the rigid check's, and the flexible check's first ones).
///
/// # Panics
/// For a robot of more than 16 joints (the Halton bases).
pub(crate) fn workspace_poses<const N: usize>(
    model: &Model<N>,
    count: usize,
) -> Vec<SVector<f64, N>> {
    assert!(N <= PRIMES.len(), "the workspace sampling supports up to 16 joints");
    let joints = model.joints();
    (1..=count)
        .map(|p| {
            SVector::from_fn(|k, _| {
                let l = &joints[k].limits;
                l.lower + halton(p, PRIMES[k]) * (l.upper - l.lower)
            })
        })
        .collect()
}

impl GainCheck {
    /// Runs the check of `hierarchy` (with its gains now) under `law` on `model` over
    /// `config.poses` poses filling the joint limits (a Halton sequence).
    ///
    /// # Panics
    /// For a robot of more than 16 joints (the Halton bases).
    pub fn run<const N: usize>(
        model: &Model<N>,
        hierarchy: &Hierarchy<N>,
        law: Law,
        config: &SampledData,
    ) -> Self {
        let poses = workspace_poses(model, config.poses);
        Self::at_poses(model, hierarchy, law, config, &poses)
    }

    /// The check at the given poses (a trajectory's region, a start pose).
    pub fn at_poses<const N: usize>(
        model: &Model<N>,
        hierarchy: &Hierarchy<N>,
        law: Law,
        config: &SampledData,
        poses: &[SVector<f64, N>],
    ) -> Self {
        let alpha = config.alpha();
        let t = config.period;
        let theta = config.latency / t;
        let g = config.gain_margin;
        let unit_inertia = matches!(law, Law::FeedbackLinearisation { .. });
        let mut controller = Controller::new(model.clone(), hierarchy.clone(), law);
        // Per level the direction closest to instability: failing ones first, then by
        // `a + b` (the margin falls as either grows); its margin is searched at the end.
        let mut worst: Vec<Option<((bool, f64), LevelMargin)>> =
            vec![None; hierarchy.levels().len()];
        let mut singular = 0;
        for q in poses {
            let desired = controller.hold(q);
            let out = *controller.step(q, &SVector::zeros(), &desired, None);
            if !out.well_conditioned {
                singular += 1;
                continue;
            }
            let lambda = controller.decoupling.lambda;
            for (i, level) in hierarchy.levels().iter().enumerate() {
                let (o, m) = (level.offset, level.dim());
                let block = |s: &nalgebra::SMatrix<f64, N, N>| {
                    DMatrix::from_fn(m, m, |r, c| s[(o + r, o + c)])
                };
                let l = if unit_inertia { DMatrix::identity(m, m) } else { block(&lambda) };
                let eig = l.symmetric_eigen();
                let inv_sqrt = &eig.eigenvectors
                    * DMatrix::from_diagonal(&eig.eigenvalues.map(|x| 1.0 / x.sqrt()))
                    * eig.eigenvectors.transpose();
                let k = &inv_sqrt * block(hierarchy.stiffness()) * &inv_sqrt;
                let d = &inv_sqrt * block(&out.damping) * &inv_sqrt;
                let modes = k.symmetric_eigen();
                for j in 0..m {
                    let v = modes.eigenvectors.column(j);
                    let omega_t = modes.eigenvalues[j].max(0.0).sqrt() * t;
                    let damping_t = v.dot(&(&d * v)) * t;
                    let (a, b) = (omega_t * omega_t, damping_t);
                    let radius = pole_radius(g * a, g * b, alpha, theta);
                    let fails = radius.is_nan() || radius >= 1.0;
                    let key = (fails, a + b);
                    let closer = worst[i].as_ref().is_none_or(|(w, _)| {
                        (key.0 && !w.0) || (key.0 == w.0 && key.1.total_cmp(&w.1).is_gt())
                    });
                    if closer {
                        worst[i] = Some((
                            key,
                            LevelMargin {
                                level: i + 1,
                                name: level.name.clone(),
                                margin: f64::NAN,
                                omega_t,
                                damping_t,
                                damping_ratio: damping_t / (2.0 * omega_t),
                                q: q.iter().copied().collect(),
                            },
                        ));
                    }
                }
            }
        }
        let levels = worst
            .into_iter()
            .flatten()
            .map(|((fails, _), mut l)| {
                let margin = gain_margin(l.omega_t * l.omega_t, l.damping_t, alpha, theta);
                // The search assumes the stable factors form an interval from 0; a failing
                // direction is reported below the requirement whatever it found.
                l.margin = if fails { margin.min(g * (1.0 - 1e-9)) } else { margin };
                l
            })
            .collect();
        Self { period: t, required: g, poses: poses.len(), singular_poses: singular, levels }
    }

    /// The level with the smallest margin.
    pub fn worst(&self) -> Option<&LevelMargin> {
        self.levels.iter().min_by(|a, b| a.margin.total_cmp(&b.margin))
    }

    /// Whether every level has the margin required.
    pub fn passed(&self) -> bool {
        self.levels.iter().all(|l| l.margin >= self.required)
    }

    /// `Ok` when every level has the margin required.
    ///
    /// # Errors
    /// [`ControlError::GainMargin`] for the first level without it, with its numbers.
    pub fn verify(&self) -> Result<(), ControlError> {
        match self.levels.iter().find(|l| l.margin.is_nan() || l.margin < self.required) {
            None => Ok(()),
            Some(l) => Err(ControlError::GainMargin {
                level: l.level,
                name: l.name.clone(),
                margin: l.margin,
                required: self.required,
                period: self.period,
                omega_t: l.omega_t,
                damping_t: l.damping_t,
                damping_ratio: l.damping_ratio,
                q: l.q.clone(),
            }),
        }
    }

    /// One line per level: `level 1 (tcp translation) margin 12.3 (ω_n T 0.040, D T/Λ 0.056)`.
    pub fn summary(&self) -> String {
        let levels: Vec<String> = self
            .levels
            .iter()
            .map(|l| {
                format!(
                    "level {} ({}) margin {:.2} (ω_n T {:.3}, D T/Λ {:.3})",
                    l.level, l.name, l.margin, l.omega_t, l.damping_t
                )
            })
            .collect();
        levels.join("; ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The limits the module states for `a → 0`: `b < 2` on time, `b < 0.83` a period late,
    /// `b < 1.35` at 0.3 periods; the margin is the factor to the limit.
    #[test]
    fn damping_limits_without_stiffness() {
        for (theta, limit) in [(0.0, 2.0), (1.0, 0.828), (0.3, 1.346)] {
            assert!(pole_radius(1e-8, 0.99 * limit, 1.0, theta) < 1.0, "θ {theta}");
            assert!(pole_radius(1e-8, 1.01 * limit, 1.0, theta) > 1.0, "θ {theta}");
            let g = gain_margin(1e-8, limit / 2.0, 1.0, theta);
            assert!((g - 2.0).abs() < 0.01, "θ {theta}: {g}");
        }
        // A low-pass (200 Hz at 1 ms) adds lag: less damping is stable.
        let alpha = 1.0 - (-2.0 * std::f64::consts::PI * 200.0 * 1e-3).exp();
        assert!(gain_margin(1e-8, 0.5, alpha, 0.3) < gain_margin(1e-8, 0.5, 1.0, 0.3));
    }
}

//! Joint velocity from measured positions: FRI 1.x sends positions only, so the daemon
//! differentiates them (`docs/control-law.md` §9).
//!
//! See [`VelocityEstimator`] for the estimate and the lag it introduces.

use super::ControlError;
use nalgebra::SVector;

/// Velocity estimate from measured joint positions, per joint: backward difference plus an
/// optional first-order low-pass.
///
/// `v_k = (q_k − q_{k−1}) / dt_k`, the backward difference over the measured period `dt_k`
/// (the daemon derives it from the datagrams' sequence numbers, so a lost datagram shows as
/// a doubled `dt_k` and is handled exactly), then optionally a first-order low-pass
/// `1 / (1 + s / (2π f_c))` with cutoff `f_c` \[Hz\], discretised exactly for each `dt_k`:
///
/// ```text
/// α_k = 1 − exp(−2π f_c dt_k),   y_k = y_{k−1} + α_k (v_k − y_{k−1})
/// ```
///
/// is the continuous filter's exact response to the velocity held at `v_k`, its mean over
/// `(t_{k−1}, t_k]` (which is what the difference measures), across that interval.
///
/// **Lag.** The backward difference is exact for a ramp and delays a smooth signal by half a
/// period, `dt/2`. The filter as discretised above (it uses `v_k` at once) has the
/// low-frequency group delay `dt · a / (1 − a)` with `a = exp(−2π f_c dt)`, which is
/// `1/(2π f_c) − dt/2 + O(f_c dt²)`, and the amplitude `≈ 1 / √(1 + (f / f_c)²)`. Together
/// ([`VelocityEstimator::group_delay`]): `dt/2` = 0.5 ms without the filter at 1 kHz,
/// `≈ 1/(2π f_c)` with it — 0.90 ms at `f_c = 200 Hz` (1/(2π f_c) = 0.80 ms), 3.2 ms at
/// 50 Hz. (The textbook zero-order-hold form, which holds `v_k` over the *next* period,
/// `y_k = a y_{k−1} + (1 − a) v_{k−1}`, would add a whole period: `1/(2π f_c) + dt` in
/// all.) A delay in the velocity is a delay in the damping, so keep `f_c` well above the
/// closed loop's fastest mode.
///
/// # Examples
///
/// ```
/// use lwrd::control::VelocityEstimator;
/// use nalgebra::SVector;
///
/// let mut v = VelocityEstimator::<1>::new(None).unwrap();
/// assert_eq!(v.update(&SVector::from([0.0]), 1e-3)[0], 0.0); // first call
/// // A lost datagram: 2 ms since the last sample.
/// assert!((v.update(&SVector::from([0.002]), 2e-3)[0] - 1.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityEstimator<const N: usize> {
    cutoff_hz: Option<f64>,
    last_q: Option<SVector<f64, N>>,
    estimate: SVector<f64, N>,
    /// Whether the filter state has been set by a first difference.
    primed: bool,
}

impl<const N: usize> VelocityEstimator<N> {
    /// An estimator with a low-pass of cutoff `cutoff_hz` \[Hz\], or none (`None`: the bare
    /// backward difference).
    ///
    /// # Errors
    /// [`ControlError::Config`] for a cutoff that is not finite and positive.
    pub fn new(cutoff_hz: Option<f64>) -> Result<Self, ControlError> {
        if let Some(f) = cutoff_hz
            && !(f.is_finite() && f > 0.0)
        {
            return Err(ControlError::Config {
                key: "velocity.cutoff_hz".to_owned(),
                value: f.to_string(),
                reason: "must be a finite frequency > 0 Hz (or none, for no filter)".to_owned(),
            });
        }
        Ok(Self { cutoff_hz, last_q: None, estimate: SVector::zeros(), primed: false })
    }

    /// The low-pass cutoff \[Hz\], `None` without a filter.
    pub fn cutoff_hz(&self) -> Option<f64> {
        self.cutoff_hz
    }

    /// The low-frequency group delay \[s\] of the estimate at sample period `dt` \[s\]:
    /// `dt/2` of the difference plus `dt · a / (1 − a)`, `a = exp(−2π f_c dt)`, of the
    /// filter (≈ `1/(2π f_c)` in all; see [`VelocityEstimator`]).
    pub fn group_delay(&self, dt: f64) -> f64 {
        let filter = self.cutoff_hz.map_or(0.0, |f| {
            let x = 2.0 * std::f64::consts::PI * f * dt;
            // a / (1 − a) = 1 / (e^x − 1)
            dt / x.exp_m1()
        });
        0.5 * dt + filter
    }

    /// Feeds the measured positions `q` [rad, m] taken `dt` \[s\] after the previous ones and
    /// returns the velocity estimate [rad/s, m/s].
    ///
    /// The first call (after [`new`](Self::new) or [`reset`](Self::reset)) only stores `q`
    /// and returns zero. The second starts the filter at its first difference (no start-up
    /// transient from zero). A call with a `dt` that is not finite and positive (a repeated
    /// datagram) is ignored: it returns the previous estimate and keeps the previous `q`.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls.
    pub fn update(&mut self, q: &SVector<f64, N>, dt: f64) -> SVector<f64, N> {
        let Some(last) = self.last_q else {
            self.last_q = Some(*q);
            self.estimate = SVector::zeros();
            return self.estimate;
        };
        if !(dt.is_finite() && dt > 0.0) {
            return self.estimate;
        }
        let v = (q - last) / dt;
        self.last_q = Some(*q);
        self.estimate = match self.cutoff_hz {
            Some(f) if self.primed => {
                let alpha = -(-2.0 * std::f64::consts::PI * f * dt).exp_m1();
                self.estimate + (v - self.estimate) * alpha
            }
            _ => v,
        };
        self.primed = true;
        self.estimate
    }

    /// The last estimate [rad/s, m/s].
    pub fn estimate(&self) -> &SVector<f64, N> {
        &self.estimate
    }

    /// Forgets the stored positions and the filter state: the next call returns zero.
    pub fn reset(&mut self) {
        self.last_q = None;
        self.estimate = SVector::zeros();
        self.primed = false;
    }
}

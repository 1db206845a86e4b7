//! The joint position sensor: what the KRC reports as `msrJntPos`.

use super::SimError;
use nalgebra::SVector;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Settings of a robot-like [`Sensor`]. The default is the bare robot: `f32` positions, no
/// noise, no quantisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// Standard deviation of zero-mean Gaussian noise added to each joint [rad, m];
    /// 0 for none.
    pub noise_std: f64,
    /// Quantisation step [rad, m]: positions are rounded to the nearest multiple; 0 for
    /// none.
    pub quantum: f64,
    /// Seed of the noise generator (ChaCha8): the same seed gives the same noise stream, on
    /// every platform and run.
    pub seed: u64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self { noise_std: 0.0, quantum: 0.0, seed: 0 }
    }
}

/// A joint position sensor.
///
/// The robot-like sensor ([`Sensor::new`]) reports, per joint,
/// `f32(quantise(q + n))` with `n ~ N(0, noise_std²)` and `quantise` rounding to the
/// nearest multiple of `quantum`: FRI 1.x carries positions as `f32`, so the last
/// rounding is always there (≈6e-8 relative, 1.2e-7 rad near 1 rad). The ideal sensor
/// ([`Sensor::ideal`]) reports `q` exactly.
/// Not `Clone`: the generator's state is not meant to be duplicated (two copies would
/// report the same "independent" noise); build a second sensor with its own seed instead.
#[derive(Debug)]
pub struct Sensor<const N: usize> {
    config: SensorConfig,
    robot_like: bool,
    rng: ChaCha8Rng,
    last: SVector<f64, N>,
}

impl<const N: usize> Sensor<N> {
    /// A sensor that returns `q` exactly (`f64`, no noise, no rounding).
    pub fn ideal() -> Self {
        let config = SensorConfig::default();
        Self {
            config,
            robot_like: false,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            last: SVector::zeros(),
        }
    }

    /// A robot-like sensor: `f32` positions, plus the noise and quantisation of `config`.
    ///
    /// # Errors
    /// [`SimError::BadSensor`] if `noise_std` or `quantum` is negative or not finite.
    pub fn new(config: SensorConfig) -> Result<Self, SimError> {
        let ok = |x: f64| x.is_finite() && x >= 0.0;
        if !ok(config.noise_std) || !ok(config.quantum) {
            return Err(SimError::BadSensor {
                noise_std: config.noise_std,
                quantum: config.quantum,
            });
        }
        Ok(Self {
            config,
            robot_like: true,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            last: SVector::zeros(),
        })
    }

    /// The robot as it is: `f32` positions only ([`SensorConfig::default`]).
    pub fn robot() -> Self {
        Self { robot_like: true, ..Self::ideal() }
    }

    /// The settings (for the ideal sensor: zero noise and quantum).
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// Whether this sensor rounds to `f32` (every sensor but [`Sensor::ideal`]).
    pub fn is_robot_like(&self) -> bool {
        self.robot_like
    }

    /// Restarts the noise stream from the configured seed.
    pub fn reseed(&mut self) {
        self.rng = ChaCha8Rng::seed_from_u64(self.config.seed);
    }

    /// The measured joint positions [rad, m] for the true `q`; draws `N` noise samples if
    /// noise is on.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls.
    pub fn measure(&mut self, q: &SVector<f64, N>) -> SVector<f64, N> {
        if !self.robot_like {
            self.last = *q;
            return self.last;
        }
        let SensorConfig { noise_std, quantum, .. } = self.config;
        for k in 0..N {
            let mut x = q[k];
            if noise_std > 0.0 {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                x += noise_std * n;
            }
            if quantum > 0.0 {
                x = (x / quantum).round() * quantum;
            }
            self.last[k] = x as f32 as f64;
        }
        self.last
    }

    /// The last measurement (zero before the first).
    pub fn last(&self) -> &SVector<f64, N> {
        &self.last
    }
}

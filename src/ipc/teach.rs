//! The taught motion: the measured joint positions of a `teach` with `record: true`,
//! gathered by the hub from the cycle records (off the RT thread), decimated to
//! [`SAMPLE_PERIOD`], at most [`MAX_DURATION`] long, smoothed, and made into a joint-space
//! trajectory document of the form `upload` takes (`docs/teach.md`).

use crate::daemon::{CycleRecord, N, State};
use serde_json::{Value, json};

/// Time between two samples of the taught motion \[s\] (100 Hz).
pub const SAMPLE_PERIOD: f64 = 0.01;

/// The longest taught motion that is recorded \[s\]; sampling stops there (the answer says
/// so), the teaching goes on.
pub const MAX_DURATION: f64 = 600.0;

/// Samples on each side of the centred moving average that smooths the motion (10: ±0.1 s,
/// 21 samples: a hand's motion is slower; what is faster, sensor noise and the steps of a
/// push, would make the trajectory's accelerations exceed its bounds).
pub const SMOOTHING_HALF_WIDTH: usize = 10;

/// The shortest time between two points of the trajectory \[s\] (longer when the motion
/// has more points than `trajectory.max_waypoints` allows).
pub const MIN_POINT_SPACING: f64 = 0.05;

/// The joint positions sampled while teaching.
#[derive(Debug, Clone, Default)]
pub struct Taught {
    /// Every [`SAMPLE_PERIOD`] of robot time from the first, the measured `q` \[rad\].
    samples: Vec<[f64; N]>,
    /// The robot time of the first sample \[s\].
    start: f64,
    /// Sampling stopped at [`MAX_DURATION`].
    full: bool,
}

impl Taught {
    /// Nothing sampled yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes `record`'s `q` if it is in `Running` and the next sample is due by its robot
    /// time (the first one at once); past [`MAX_DURATION`] nothing more is taken.
    pub fn push(&mut self, record: &CycleRecord) {
        if record.state != State::Running || self.full {
            return;
        }
        if self.samples.is_empty() {
            self.start = record.time;
        }
        let k = self.samples.len();
        // Half a cycle of tolerance: a sample is due at its time on the robot's 1 ms grid.
        if record.time + 5e-4 < self.start + k as f64 * SAMPLE_PERIOD {
            return;
        }
        if k as f64 * SAMPLE_PERIOD > MAX_DURATION {
            self.full = true;
            return;
        }
        self.samples.push(record.q);
    }

    /// The samples taken \[rad\].
    pub fn samples(&self) -> &[[f64; N]] {
        &self.samples
    }

    /// How long the recorded motion is \[s\].
    pub fn duration(&self) -> f64 {
        self.samples.len().saturating_sub(1) as f64 * SAMPLE_PERIOD
    }

    /// Whether sampling stopped at [`MAX_DURATION`].
    pub fn full(&self) -> bool {
        self.full
    }

    /// The samples smoothed by a centred moving average of ±[`SMOOTHING_HALF_WIDTH`]
    /// samples, its half-width shrinking towards the ends so the first and last samples
    /// stay as measured (where teaching began and ended).
    pub fn smoothed(&self) -> Vec<[f64; N]> {
        let n = self.samples.len();
        (0..n)
            .map(|k| {
                let h = SMOOTHING_HALF_WIDTH.min(k).min(n - 1 - k);
                let window = &self.samples[k - h..=k + h];
                std::array::from_fn(|j| {
                    window.iter().map(|q| q[j]).sum::<f64>() / window.len() as f64
                })
            })
            .collect()
    }

    /// The smoothed motion as a joint-space trajectory document (`{"version": 1, "points":
    /// [{"t", "q"}, …]}`, the model's joint order, velocities by the velocity rule), its
    /// points every [`MIN_POINT_SPACING`] — more apart if that would give more than
    /// `max_points` — and at the last sample; a last segment shorter than half the spacing
    /// is merged into the one before it (so the last spacing is between half and one and a
    /// half times the others); `None` with fewer than two samples.
    pub fn document(&self, max_points: usize) -> Option<Value> {
        let smooth = self.smoothed();
        let n = smooth.len();
        if n < 2 {
            return None;
        }
        let min_step = (MIN_POINT_SPACING / SAMPLE_PERIOD).round() as usize;
        let step = min_step.max((n - 1).div_ceil(max_points.max(2) - 1));
        let mut index: Vec<usize> = (0..n).step_by(step).collect();
        if index.last() != Some(&(n - 1)) {
            // The last point: where teaching ended (a short last segment merged into it).
            if index.len() > 1 && (n - 1) - index[index.len() - 1] < step / 2 {
                index.pop();
            }
            index.push(n - 1);
        }
        let points: Vec<Value> = index
            .into_iter()
            .map(|k| json!({"t": k as f64 * SAMPLE_PERIOD, "q": &smooth[k][..]}))
            .collect();
        Some(json!({"version": 1, "points": points}))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(time: f64, q0: f64) -> CycleRecord {
        let mut r = CycleRecord::EMPTY;
        r.state = State::Running;
        r.time = time;
        r.q = [q0; N];
        r
    }

    /// Decimation by robot time, smoothing that keeps the ends, points every 50 ms with the
    /// last sample's time.
    #[test]
    fn samples_are_decimated_smoothed_and_made_points() {
        let mut taught = Taught::new();
        for c in 0..=1000 {
            let t = 3.0 + c as f64 * 1e-3;
            taught.push(&record(t, if c % 2 == 0 { t } else { t + 0.01 }));
        }
        assert_eq!(taught.samples().len(), 101);
        assert!((taught.duration() - 1.0).abs() < 1e-12);
        let smooth = taught.smoothed();
        assert_eq!(smooth[0], taught.samples()[0]);
        assert_eq!(smooth[100], taught.samples()[100]);
        let doc = taught.document(10_000).unwrap();
        let points = doc["points"].as_array().unwrap();
        assert_eq!(points.len(), 21);
        assert_eq!(points[1]["t"], 0.05);
        assert_eq!(points[20]["t"], 1.0);
        // Few points allowed: spaced further apart, the last one kept.
        let doc = taught.document(5).unwrap();
        assert_eq!(doc["points"].as_array().unwrap().len(), 5);
        // A last segment shorter than half the spacing joins the one before it; a longer one
        // stays its own.
        for (extra, last_gap) in [(1, 0.06), (2, 0.02), (4, 0.04)] {
            let mut longer = Taught::new();
            for c in 0..=(1000 + 10 * extra) {
                longer.push(&record(3.0 + c as f64 * 1e-3, 0.1));
            }
            let doc = longer.document(10_000).unwrap();
            let t: Vec<f64> = doc["points"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["t"].as_f64().unwrap())
                .collect();
            let gap = t[t.len() - 1] - t[t.len() - 2];
            assert!((gap - last_gap).abs() < 1e-9, "{extra} more samples: last gap {gap} s");
            assert!((t[t.len() - 1] - longer.duration()).abs() < 1e-12);
        }
    }

    /// Records outside `Running` are not sampled; sampling stops at the bound.
    #[test]
    fn only_running_is_sampled_and_the_length_is_bounded() {
        let mut taught = Taught::new();
        let mut r = record(0.0, 0.1);
        r.state = State::Braking;
        taught.push(&r);
        assert!(taught.samples().is_empty());
        for c in 0..=(MAX_DURATION as usize * 100 + 50) {
            taught.push(&record(c as f64 * SAMPLE_PERIOD, 0.1));
        }
        assert!(taught.full());
        assert!((taught.duration() - MAX_DURATION).abs() < 1e-9);
    }
}

//! The interface statistics over the last 100 packets and the quality derived from them.

use super::config::{QualityConfig, QualityThreshold};
use fri_protocol::{InterfaceStatistics, Quality};

/// Packets the statistics are averaged over (as on the KRC).
pub const WINDOW: usize = 100;

/// The outcome of the last [`WINDOW`] measurements: answered in time (with the latency) or
/// not.
///
/// Published as the KRC does (`intf.stat`), for the `n ≤ 100` packets in the window:
///
/// - `answerRate` = answered / n, `missRate` = 1 − answerRate;
/// - `latency` = mean latency of the answered packets \[s\] (time from sending the
///   measurement to receiving its answer);
/// - `jitter` = mean `|latency_k − latency_{k−1}|` over neighbouring packets that were both
///   answered \[s\] (0 with fewer than two);
/// - `missCounter` (kept by the caller) = every miss since `friOpen`.
///
/// An empty window reads as answer rate 0, hence UNACCEPTABLE.
///
/// # Real-time
/// A fixed ring; no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatsWindow {
    /// Latency \[s\] per packet, `NaN` for a miss; ring of `len` entries ending before `head`.
    latency: [f64; WINDOW],
    head: usize,
    len: usize,
}

impl Default for StatsWindow {
    fn default() -> Self {
        Self { latency: [f64::NAN; WINDOW], head: 0, len: 0 }
    }
}

impl StatsWindow {
    /// Records one packet: `Some(latency)` \[s\] if answered in time, `None` if missed.
    pub fn push(&mut self, latency: Option<f64>) {
        self.latency[self.head] = latency.unwrap_or(f64::NAN);
        self.head = (self.head + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
    }

    /// Forgets everything (at `friOpen`).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// Packets in the window.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The statistics as published, with `miss_counter` filled in by the caller.
    pub fn statistics(&self, miss_counter: u32) -> InterfaceStatistics {
        let (mut answered, mut sum, mut jitter_sum, mut pairs) = (0usize, 0.0, 0.0, 0usize);
        let mut previous = f64::NAN;
        for i in 0..self.len {
            let index = (self.head + WINDOW - self.len + i) % WINDOW;
            let l = self.latency[index];
            if !l.is_nan() {
                answered += 1;
                sum += l;
                if !previous.is_nan() {
                    jitter_sum += (l - previous).abs();
                    pairs += 1;
                }
            }
            previous = l;
        }
        let n = self.len.max(1) as f64;
        let answer_rate = answered as f64 / n;
        InterfaceStatistics {
            answer_rate: answer_rate as f32,
            latency: if answered > 0 { (sum / answered as f64) as f32 } else { 0.0 },
            jitter: if pairs > 0 { (jitter_sum / pairs as f64) as f32 } else { 0.0 },
            miss_rate: if self.len > 0 { (1.0 - answer_rate) as f32 } else { 0.0 },
            miss_counter,
        }
    }
}

/// The quality level the statistics reach with `thresholds`, latency and jitter counted in
/// units of `period` \[s\]: the best level all of whose thresholds hold; UNACCEPTABLE for an
/// empty window.
pub fn classify(
    stats: &InterfaceStatistics,
    packets: usize,
    thresholds: &QualityConfig,
    period: f64,
) -> Quality {
    if packets == 0 {
        return Quality::Unacceptable;
    }
    let meets = |t: &QualityThreshold| {
        f64::from(stats.answer_rate) >= t.answer_rate - 1e-6
            && f64::from(stats.latency) <= t.latency * period + 1e-9
            && f64::from(stats.jitter) <= t.jitter * period + 1e-9
    };
    if meets(&thresholds.perfect) {
        Quality::Perfect
    } else if meets(&thresholds.ok) {
        Quality::Ok
    } else if meets(&thresholds.bad) {
        Quality::Bad
    } else {
        Quality::Unacceptable
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_averages_the_last_hundred() {
        let mut w = StatsWindow::default();
        for k in 0..150 {
            w.push(if k % 10 == 0 { None } else { Some(if k % 2 == 0 { 2e-4 } else { 4e-4 }) });
        }
        assert_eq!(w.len(), WINDOW);
        let s = w.statistics(15);
        assert!((s.answer_rate - 0.9).abs() < 1e-6);
        assert!((s.miss_rate - 0.1).abs() < 1e-6);
        assert_eq!(s.miss_counter, 15);
        // k % 10 == 0 is even (2e-4), so the answered are 40 at 2e-4 and 50 at 4e-4.
        assert!((f64::from(s.latency) - (40.0 * 2e-4 + 50.0 * 4e-4) / 90.0).abs() < 1e-9);
        assert!((f64::from(s.jitter) - 2e-4).abs() < 1e-9);
    }

    #[test]
    fn levels_follow_the_thresholds() {
        let q = QualityConfig::default();
        let at = |latency: f64, rate: f32| {
            let s = InterfaceStatistics {
                answer_rate: rate,
                latency: latency as f32,
                ..Default::default()
            };
            classify(&s, 100, &q, 1e-3)
        };
        assert_eq!(at(2e-4, 1.0), Quality::Perfect);
        assert_eq!(at(6e-4, 1.0), Quality::Ok);
        assert_eq!(at(8e-4, 1.0), Quality::Bad);
        assert_eq!(at(2e-4, 0.5), Quality::Unacceptable);
        assert_eq!(classify(&InterfaceStatistics::default(), 0, &q, 1e-3), Quality::Unacceptable);
    }
}

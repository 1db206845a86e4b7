//! Allocation-free timing statistics: fixed-bin histograms and the RT loop's
//! [`TimingStats`] (packet-in → packet-out latency, period, jitter, compute time, misses).
//!
//! A [`Histogram`] has `BINS` bins of a fixed width \[µs\] starting at 0, an overflow bin, and
//! the exact count, minimum, maximum and sum of what it saw (kept in ns). Percentiles are
//! read by walking the bins: they are exact to one bin width (the answer is the upper edge
//! of the bin holding the nearest-rank sample, clamped to the exact minimum and maximum),
//! and a percentile in the overflow bin is the exact maximum.
//!
//! # Real-time
//!
//! Every `record*` and `merge` is a few integer operations on a fixed-size, `Copy` struct:
//! no allocation, no lock, no system call.

use serde::Serialize;
use std::fmt;
use std::time::{Duration, Instant};

/// Statistics that cannot be combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum StatsError {
    /// Two histograms with different bin widths.
    #[error("cannot merge histograms with bin widths {ours_ns} ns and {theirs_ns} ns")]
    BinWidthMismatch {
        /// This histogram's bin width \[ns\].
        ours_ns: u64,
        /// The other's \[ns\].
        theirs_ns: u64,
    },
    /// Two timing statistics for different nominal periods.
    #[error("cannot merge timing statistics for nominal periods {ours_us} µs and {theirs_us} µs")]
    PeriodMismatch {
        /// This one's nominal period \[µs\].
        ours_us: u64,
        /// The other's \[µs\].
        theirs_us: u64,
    },
}

/// A fixed-bin histogram of durations: `BINS` bins of `bin_width` from 0, then overflow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Histogram<const BINS: usize> {
    bin_width_ns: u64,
    bins: [u64; BINS],
    overflow: u64,
    count: u64,
    min_ns: u64,
    max_ns: u64,
    sum_ns: u64,
}

impl<const BINS: usize> Histogram<BINS> {
    /// An empty histogram with bins `bin_width_us` wide \[µs\] (0 is taken as 1).
    pub const fn new(bin_width_us: u32) -> Self {
        let width = if bin_width_us == 0 { 1 } else { bin_width_us as u64 };
        Self {
            bin_width_ns: width * 1000,
            bins: [0; BINS],
            overflow: 0,
            count: 0,
            min_ns: u64::MAX,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// Records one sample.
    ///
    /// # Real-time
    ///
    /// Integer arithmetic only.
    pub fn record(&mut self, sample: Duration) {
        self.record_ns(u64::try_from(sample.as_nanos()).unwrap_or(u64::MAX));
    }

    /// Records one sample given in ns.
    ///
    /// # Real-time
    ///
    /// Integer arithmetic only.
    pub fn record_ns(&mut self, ns: u64) {
        let bin = ns / self.bin_width_ns;
        if bin < BINS as u64 {
            self.bins[bin as usize] += 1;
        } else {
            self.overflow += 1;
        }
        self.count += 1;
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns = self.sum_ns.saturating_add(ns);
    }

    /// Adds `other`'s samples to this one.
    ///
    /// # Errors
    ///
    /// [`StatsError::BinWidthMismatch`] when the bin widths differ (nothing is changed).
    ///
    /// # Real-time
    ///
    /// A loop over the bins.
    pub fn merge(&mut self, other: &Self) -> Result<(), StatsError> {
        if self.bin_width_ns != other.bin_width_ns {
            return Err(StatsError::BinWidthMismatch {
                ours_ns: self.bin_width_ns,
                theirs_ns: other.bin_width_ns,
            });
        }
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            *a += b;
        }
        self.overflow += other.overflow;
        self.count += other.count;
        self.min_ns = self.min_ns.min(other.min_ns);
        self.max_ns = self.max_ns.max(other.max_ns);
        self.sum_ns = self.sum_ns.saturating_add(other.sum_ns);
        Ok(())
    }

    /// Forgets every sample, keeping the bin width.
    pub fn clear(&mut self) {
        *self = Self { bin_width_ns: self.bin_width_ns, ..Self::new(1) };
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The bin width.
    pub fn bin_width(&self) -> Duration {
        Duration::from_nanos(self.bin_width_ns)
    }

    /// The end of the last bin: samples at or above it are in the overflow bin.
    pub fn range(&self) -> Duration {
        Duration::from_nanos(self.bin_width_ns * BINS as u64)
    }

    /// Samples per bin; bin `i` holds `[i, i + 1) · bin_width`.
    pub fn bins(&self) -> &[u64; BINS] {
        &self.bins
    }

    /// Samples at or above [`range`](Self::range).
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// The smallest sample (exact), if any.
    pub fn min(&self) -> Option<Duration> {
        (self.count > 0).then(|| Duration::from_nanos(self.min_ns))
    }

    /// The largest sample (exact), if any.
    pub fn max(&self) -> Option<Duration> {
        (self.count > 0).then(|| Duration::from_nanos(self.max_ns))
    }

    /// The sum of the samples (exact, saturating at `u64::MAX` ns).
    pub fn sum(&self) -> Duration {
        Duration::from_nanos(self.sum_ns)
    }

    /// The mean (exact to 1 ns), if any.
    pub fn mean(&self) -> Option<Duration> {
        (self.count > 0).then(|| Duration::from_nanos(self.sum_ns / self.count))
    }

    /// The `p`-th percentile (`p` in 0..=100, clamped), by nearest rank: the upper edge of
    /// the bin holding the ⌈p/100 · count⌉-th smallest sample, clamped to the exact minimum
    /// and maximum, so within one bin width above the exact value; the exact maximum when
    /// that sample is in the overflow bin. `None` when empty.
    ///
    /// # Real-time
    ///
    /// A walk over the bins.
    pub fn percentile(&self, p: f64) -> Option<Duration> {
        if self.count == 0 {
            return None;
        }
        let rank = Self::rank(p, self.count);
        let mut seen = 0;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                let edge = (i as u64 + 1) * self.bin_width_ns;
                return Some(Duration::from_nanos(edge.clamp(self.min_ns, self.max_ns)));
            }
        }
        Some(Duration::from_nanos(self.max_ns))
    }

    /// The nearest rank (1-based) of the `p`-th percentile among `count` samples.
    pub fn rank(p: f64, count: u64) -> u64 {
        let p = if p.is_nan() { 100.0 } else { p.clamp(0.0, 100.0) };
        ((p / 100.0 * count as f64).ceil() as u64).clamp(1, count.max(1))
    }

    /// Count, min, mean, p50, p90, p99, p99.9, max and overflow, in µs.
    pub fn summary(&self) -> HistogramSummary {
        let us = |d: Option<Duration>| d.map_or(0.0, |d| d.as_nanos() as f64 * 1e-3);
        HistogramSummary {
            count: self.count,
            min_us: us(self.min()),
            mean_us: us(self.mean()),
            p50_us: us(self.percentile(50.0)),
            p90_us: us(self.percentile(90.0)),
            p99_us: us(self.percentile(99.0)),
            p999_us: us(self.percentile(99.9)),
            max_us: us(self.max()),
            overflow: self.overflow,
            bin_width_us: self.bin_width_ns as f64 * 1e-3,
        }
    }
}

/// A histogram's numbers \[µs\] (0 when empty), for status reports and JSON.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HistogramSummary {
    /// Samples.
    pub count: u64,
    /// Smallest \[µs\] (exact).
    pub min_us: f64,
    /// Mean \[µs\] (exact).
    pub mean_us: f64,
    /// Median \[µs\] (to one bin width).
    pub p50_us: f64,
    /// 90th percentile \[µs\].
    pub p90_us: f64,
    /// 99th percentile \[µs\].
    pub p99_us: f64,
    /// 99.9th percentile \[µs\].
    pub p999_us: f64,
    /// Largest \[µs\] (exact).
    pub max_us: f64,
    /// Samples beyond the last bin.
    pub overflow: u64,
    /// Bin width \[µs\]: the percentiles' resolution.
    pub bin_width_us: f64,
}

impl fmt::Display for HistogramSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "n {} min {:.1} mean {:.1} p50 {:.0} p99 {:.0} p99.9 {:.0} max {:.1} µs",
            self.count,
            self.min_us,
            self.mean_us,
            self.p50_us,
            self.p99_us,
            self.p999_us,
            self.max_us
        )?;
        if self.overflow > 0 {
            write!(f, " ({} beyond the last bin)", self.overflow)?;
        }
        Ok(())
    }
}

/// Bins of each [`TimingStats`] histogram.
pub const TIMING_BINS: usize = 256;
/// The histogram type of [`TimingStats`].
pub type TimingHistogram = Histogram<TIMING_BINS>;

/// The instants of one answered cycle (monotonic clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleTimes {
    /// `recv` returned the measurement datagram.
    pub received: Instant,
    /// Decoding started.
    pub compute_start: Instant,
    /// Encoding of the answer finished.
    pub compute_end: Instant,
    /// `send_to` of the answer returned.
    pub sent: Instant,
}

/// The RT loop's timing: histograms of latency, period, jitter and compute time (the
/// counts of cycles answered and missed are the session's, not kept here). `Copy`, fixed
/// size (about 8 KiB), part of the status snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimingStats {
    /// The period the robot is configured for.
    pub nominal_period: Duration,
    /// Packet-in → packet-out: `recv` returned → `send_to` returned [default bins 1 µs].
    pub latency: TimingHistogram,
    /// Between the arrivals of consecutive measurements [default bins nominal/50].
    pub period: TimingHistogram,
    /// `|period − nominal|` [default bins nominal/500].
    pub jitter: TimingHistogram,
    /// Decode → encode: the cycle's work [default bins 1 µs].
    pub compute: TimingHistogram,
    last_arrival: Option<Instant>,
}

impl TimingStats {
    /// Empty statistics for `nominal_period`, with the default bin widths: latency and
    /// compute 1 µs (range 256 µs), period nominal/50 (range 5.12 × nominal), jitter
    /// nominal/500 (range 0.512 × nominal); widths at least 1 µs.
    pub fn new(nominal_period: Duration) -> Self {
        let nominal_us = nominal_period.as_micros().min(u128::from(u32::MAX)) as u32;
        Self::with_bin_widths(
            nominal_period,
            1,
            (nominal_us / 50).max(1),
            (nominal_us / 500).max(1),
            1,
        )
    }

    /// Empty statistics with the given bin widths \[µs\].
    pub fn with_bin_widths(
        nominal_period: Duration,
        latency_us: u32,
        period_us: u32,
        jitter_us: u32,
        compute_us: u32,
    ) -> Self {
        Self {
            nominal_period,
            latency: Histogram::new(latency_us),
            period: Histogram::new(period_us),
            jitter: Histogram::new(jitter_us),
            compute: Histogram::new(compute_us),
            last_arrival: None,
        }
    }

    /// Records an answered cycle: its latency and compute time, and (from the second cycle
    /// on, or after [`restart_period`](Self::restart_period)) the period since the previous
    /// arrival and its deviation from the nominal period. A lost packet shows as a long
    /// period as well as a miss.
    ///
    /// # Real-time
    ///
    /// Integer arithmetic only.
    pub fn record_cycle(&mut self, t: CycleTimes) {
        self.latency.record(t.sent.saturating_duration_since(t.received));
        self.compute.record(t.compute_end.saturating_duration_since(t.compute_start));
        if let Some(last) = self.last_arrival {
            let period = t.received.saturating_duration_since(last);
            self.period.record(period);
            self.jitter.record(period.abs_diff(self.nominal_period));
        }
        self.last_arrival = Some(t.received);
    }

    /// Measures the jitter against `nominal_period` from now on (the robot opened FRI at
    /// another period); the histograms keep their bins.
    ///
    /// # Real-time
    ///
    /// One store.
    pub fn set_nominal_period(&mut self, nominal_period: Duration) {
        self.nominal_period = nominal_period;
    }

    /// Forgets the last arrival, so that the next cycle records no period (after the robot
    /// was silent for a while, or on a new session).
    ///
    /// # Real-time
    ///
    /// One store.
    pub fn restart_period(&mut self) {
        self.last_arrival = None;
    }

    /// Adds `other`'s samples.
    ///
    /// # Errors
    ///
    /// [`StatsError`] when the nominal periods or any bin widths differ (nothing is changed).
    pub fn merge(&mut self, other: &Self) -> Result<(), StatsError> {
        if self.nominal_period != other.nominal_period {
            return Err(StatsError::PeriodMismatch {
                ours_us: self.nominal_period.as_micros() as u64,
                theirs_us: other.nominal_period.as_micros() as u64,
            });
        }
        let mut merged = *self;
        merged.latency.merge(&other.latency)?;
        merged.period.merge(&other.period)?;
        merged.jitter.merge(&other.jitter)?;
        merged.compute.merge(&other.compute)?;
        *self = merged;
        Ok(())
    }

    /// The numbers, in µs.
    pub fn summary(&self) -> TimingSummary {
        TimingSummary {
            nominal_period_us: self.nominal_period.as_nanos() as f64 * 1e-3,
            latency: self.latency.summary(),
            period: self.period.summary(),
            jitter: self.jitter.summary(),
            compute: self.compute.summary(),
        }
    }
}

/// [`TimingStats`] as numbers \[µs\], for status reports and JSON.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimingSummary {
    /// The nominal period \[µs\].
    pub nominal_period_us: f64,
    /// Packet-in → packet-out.
    pub latency: HistogramSummary,
    /// Between consecutive measurements.
    pub period: HistogramSummary,
    /// `|period − nominal|`.
    pub jitter: HistogramSummary,
    /// Decode → encode.
    pub compute: HistogramSummary,
}

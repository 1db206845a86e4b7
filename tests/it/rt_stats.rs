//! Timing statistics: histogram percentiles against a sorted vector of the same random
//! samples (within one bin width), overflow, merge, and the RT loop's latency, period,
//! jitter, compute time and miss runs on synthetic instants (no sleeping, no clock).

use lwrd::rt::{CycleTimes, Histogram, StatsError, TimingStats};
use std::time::{Duration, Instant};

/// SplitMix64: a seeded, reproducible generator for the samples.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// The nearest-rank percentile of sorted samples.
fn exact(sorted: &[u64], p: f64) -> u64 {
    let rank = Histogram::<1>::rank(p, sorted.len() as u64);
    sorted[rank as usize - 1]
}

const PERCENTILES: [f64; 10] = [0.0, 1.0, 10.0, 25.0, 50.0, 75.0, 90.0, 99.0, 99.9, 100.0];

#[test]
fn percentiles_match_a_sorted_vector_within_one_bin() {
    let mut rng = SplitMix(0x5eed);
    for (width_us, spread_ns) in [(1u32, 200_000u64), (5, 900_000), (20, 5_000_000)] {
        for n in [1usize, 2, 7, 100, 10_000] {
            let mut h = Histogram::<256>::new(width_us);
            // A skewed mix: most samples low, a tail up to the full range.
            let mut samples: Vec<u64> = (0..n)
                .map(|_| {
                    let s = rng.below(spread_ns);
                    if rng.below(10) == 0 { s } else { s / 8 }
                })
                .collect();
            for &s in &samples {
                h.record_ns(s);
            }
            samples.sort_unstable();
            let width = u64::from(width_us) * 1000;
            assert_eq!(h.count(), n as u64);
            assert_eq!(h.min(), Some(Duration::from_nanos(samples[0])));
            assert_eq!(h.max(), Some(Duration::from_nanos(samples[n - 1])));
            let sum: u64 = samples.iter().sum();
            assert_eq!(h.sum(), Duration::from_nanos(sum));
            assert_eq!(h.mean(), Some(Duration::from_nanos(sum / n as u64)));
            for p in PERCENTILES {
                let want = exact(&samples, p);
                let got = h.percentile(p).unwrap().as_nanos() as u64;
                assert!(
                    got >= want && got - want <= width,
                    "width {width_us} µs, n {n}, p{p}: histogram {got} ns, exact {want} ns"
                );
            }
        }
    }
}

#[test]
fn samples_past_the_last_bin_go_to_overflow_and_the_max_stays_exact() {
    let mut h = Histogram::<10>::new(10); // bins up to 100 µs
    assert_eq!(h.range(), Duration::from_micros(100));
    assert_eq!(h.percentile(50.0), None);
    assert_eq!((h.min(), h.max(), h.mean()), (None, None, None));
    for us in [5, 15, 95, 100, 250, 10_000] {
        h.record(Duration::from_micros(us));
    }
    assert_eq!(h.count(), 6);
    assert_eq!(h.overflow(), 3);
    assert_eq!(h.bins()[0] + h.bins()[1] + h.bins()[9], 3);
    assert_eq!(h.max(), Some(Duration::from_micros(10_000)));
    // Rank 3 of 6 is 95 µs: upper edge of its bin.
    assert_eq!(h.percentile(50.0), Some(Duration::from_micros(100)));
    // Ranks in the overflow bin are the exact maximum.
    assert_eq!(h.percentile(90.0), Some(Duration::from_micros(10_000)));
    assert_eq!(h.percentile(100.0), Some(Duration::from_micros(10_000)));
    // The minimum clamps the first percentile.
    assert_eq!(h.percentile(0.0), Some(Duration::from_micros(10)));
    assert_eq!(h.percentile(f64::NAN), h.percentile(100.0));
    let s = h.summary();
    assert_eq!((s.count, s.overflow), (6, 3));
    assert!((s.max_us - 10_000.0).abs() < 1e-9 && (s.min_us - 5.0).abs() < 1e-9);
    assert!(s.to_string().contains("3 beyond the last bin"), "{s}");
    // Very long samples saturate instead of wrapping.
    h.record(Duration::MAX);
    assert_eq!(h.overflow(), 4);
    h.clear();
    assert_eq!((h.count(), h.overflow()), (0, 0));
    assert_eq!(h.bin_width(), Duration::from_micros(10));
}

#[test]
fn merging_equals_recording_everything_in_one() {
    let mut rng = SplitMix(7);
    let (mut a, mut b, mut all) =
        (Histogram::<64>::new(3), Histogram::<64>::new(3), Histogram::<64>::new(3));
    for i in 0..5000 {
        let s = rng.below(300_000);
        if i % 3 == 0 {
            a.record_ns(s)
        } else {
            b.record_ns(s)
        }
        all.record_ns(s);
    }
    a.merge(&b).unwrap();
    assert_eq!(a, all);
    let mut other = Histogram::<64>::new(4);
    assert_eq!(
        other.merge(&a),
        Err(StatsError::BinWidthMismatch { ours_ns: 4000, theirs_ns: 3000 })
    );
    assert_eq!(other.count(), 0, "a refused merge changes nothing");
}

fn cycle(t0: Instant, arrival_us: u64, compute_us: u64, latency_us: u64) -> CycleTimes {
    let received = t0 + Duration::from_micros(arrival_us);
    let compute_start = received + Duration::from_micros(1);
    CycleTimes {
        received,
        compute_start,
        compute_end: compute_start + Duration::from_micros(compute_us),
        sent: received + Duration::from_micros(latency_us),
    }
}

#[test]
fn timing_stats_record_latency_period_jitter_and_compute() {
    let t0 = Instant::now();
    let mut stats = TimingStats::new(Duration::from_millis(1));
    assert_eq!(stats.period.bin_width(), Duration::from_micros(20));
    assert_eq!(stats.jitter.bin_width(), Duration::from_micros(2));
    assert_eq!(stats.latency.bin_width(), Duration::from_micros(1));

    // Arrivals at 0, 1000, 2010, 2990 µs; then two misses; an arrival at 6000; three
    // misses; an arrival at 10000 (the misses are the session's to count: here they are
    // only the long periods they make).
    stats.record_cycle(cycle(t0, 0, 5, 12));
    stats.record_cycle(cycle(t0, 1000, 6, 14));
    stats.record_cycle(cycle(t0, 2010, 4, 11));
    stats.record_cycle(cycle(t0, 2990, 5, 40));
    stats.record_cycle(cycle(t0, 6000, 5, 12));
    stats.record_cycle(cycle(t0, 10_000, 5, 12));

    assert_eq!(stats.latency.count(), 6);
    assert_eq!(stats.latency.max(), Some(Duration::from_micros(40)));
    assert_eq!(stats.compute.min(), Some(Duration::from_micros(4)));
    assert_eq!(stats.compute.max(), Some(Duration::from_micros(6)));
    // Periods: 1000, 1010, 980, 3010, 4000 µs; jitter: 0, 10, 20, 2010, 3000 µs.
    assert_eq!(stats.period.count(), 5);
    assert_eq!(stats.period.min(), Some(Duration::from_micros(980)));
    assert_eq!(stats.period.max(), Some(Duration::from_micros(4000)));
    assert_eq!(stats.jitter.min(), Some(Duration::ZERO));
    assert_eq!(stats.jitter.max(), Some(Duration::from_micros(3000)));
    assert_eq!(stats.jitter.overflow(), 2, "beyond 512 µs");
    // Rank 3 of 5 is 20 µs: the upper edge of its 2 µs bin.
    assert_eq!(stats.jitter.percentile(60.0), Some(Duration::from_micros(22)));

    // After a restart the next arrival records no period.
    stats.restart_period();
    stats.record_cycle(cycle(t0, 60_000, 5, 12));
    assert_eq!(stats.period.count(), 5);
    assert_eq!(stats.latency.count(), 7);

    let summary = stats.summary();
    assert_eq!(summary.latency.count, 7);
    assert!((summary.nominal_period_us - 1000.0).abs() < 1e-9);
    let json = serde_json::to_string(&summary).unwrap();
    assert!(json.contains("\"nominal_period_us\":1000.0"), "{json}");

    let mut merged = TimingStats::new(Duration::from_millis(1));
    merged.merge(&stats).unwrap();
    merged.merge(&stats).unwrap();
    assert_eq!(merged.latency.count(), 14);
    let mut other = TimingStats::new(Duration::from_millis(2));
    assert_eq!(
        other.merge(&stats),
        Err(StatsError::PeriodMismatch { ours_us: 2000, theirs_us: 1000 })
    );
}

#[test]
fn out_of_order_instants_count_as_zero_not_as_a_panic() {
    let t0 = Instant::now();
    let mut stats = TimingStats::new(Duration::from_millis(1));
    let later = t0 + Duration::from_millis(5);
    stats.record_cycle(CycleTimes {
        received: later,
        compute_start: later,
        compute_end: t0,
        sent: t0,
    });
    stats.record_cycle(CycleTimes { received: t0, compute_start: t0, compute_end: t0, sent: t0 });
    assert_eq!(stats.latency.max(), Some(Duration::ZERO));
    assert_eq!(stats.period.max(), Some(Duration::ZERO));
    assert_eq!(stats.jitter.max(), Some(Duration::from_millis(1)));
}

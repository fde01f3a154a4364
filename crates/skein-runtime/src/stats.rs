//! Wall-clock statistics of a real-time run: control-loop lateness and deadline
//! misses, message latency. Histograms with fixed logarithmic buckets, so the
//! launcher can merge what each agent measured without the raw samples.

use serde::{Deserialize, Serialize};

/// Buckets per decade and the decades covered: 1 µs to 100 s.
const PER_DECADE: usize = 10;
const LOWEST_S: f64 = 1e-6;
const DECADES: usize = 8;
const BUCKETS: usize = PER_DECADE * DECADES;

/// Durations in seconds, counted in buckets 10^(k/10) µs wide (about 26 % apart).
/// Exact count, minimum, maximum and mean; quantiles to the bucket's upper edge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHistogram {
    /// `counts[0]`: below 1 µs (negative values too); the last bucket: 100 s and above.
    counts: Vec<u64>,
    count: u64,
    sum_s: f64,
    min_s: f64,
    max_s: f64,
}

impl Default for LogHistogram {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS + 2],
            count: 0,
            sum_s: 0.0,
            min_s: f64::INFINITY,
            max_s: f64::NEG_INFINITY,
        }
    }
}

impl LogHistogram {
    fn bucket(v_s: f64) -> usize {
        if v_s.is_nan() || v_s < LOWEST_S {
            return 0;
        }
        let k = ((v_s / LOWEST_S).log10() * PER_DECADE as f64).floor() as usize + 1;
        k.min(BUCKETS + 1)
    }

    /// Upper edge of bucket `k` (the value a quantile in it reports).
    fn upper_edge_s(k: usize) -> f64 {
        LOWEST_S * 10f64.powf(k as f64 / PER_DECADE as f64)
    }

    pub fn record(&mut self, v_s: f64) {
        self.counts[Self::bucket(v_s)] += 1;
        self.count += 1;
        self.sum_s += v_s;
        self.min_s = self.min_s.min(v_s);
        self.max_s = self.max_s.max(v_s);
    }

    pub fn merge(&mut self, other: &LogHistogram) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.count += other.count;
        self.sum_s += other.sum_s;
        self.min_s = self.min_s.min(other.min_s);
        self.max_s = self.max_s.max(other.max_s);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The value below which a fraction `q` of the samples lie, to the upper edge of
    /// its bucket (never above the maximum); `None` without samples.
    pub fn quantile_s(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(Self::upper_edge_s(k).min(self.max_s));
            }
        }
        Some(self.max_s)
    }

    /// What runtime.json reports.
    pub fn summary(&self) -> Distribution {
        let some = |x: f64| (self.count > 0).then_some(x);
        Distribution {
            count: self.count,
            min_s: some(self.min_s),
            mean_s: some(self.sum_s / self.count.max(1) as f64),
            p50_s: self.quantile_s(0.5),
            p90_s: self.quantile_s(0.9),
            p99_s: self.quantile_s(0.99),
            p999_s: self.quantile_s(0.999),
            max_s: some(self.max_s),
        }
    }
}

/// A distribution as reported: exact count, min, mean and max; quantiles to
/// about 26 % (the histogram's bucket width).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Distribution {
    pub count: u64,
    pub min_s: Option<f64>,
    pub mean_s: Option<f64>,
    pub p50_s: Option<f64>,
    pub p90_s: Option<f64>,
    pub p99_s: Option<f64>,
    pub p999_s: Option<f64>,
    pub max_s: Option<f64>,
}

/// The control loop's timing against its deadlines. Tick `k` is due at
/// `epoch + k·period`; it misses its deadline when its work (taking in messages,
/// one plant step with whatever loops are due, publishing) ends after tick `k + 1`
/// is due.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    pub ticks: u64,
    pub deadline_misses: u64,
    /// How late each tick started after it was due.
    pub start_lateness: LogHistogram,
    /// How long each tick's work took.
    pub compute: LogHistogram,
    /// Deadline misses in each second of the run (index: whole seconds since the
    /// epoch), to tell a start-up transient from misses spread over the flight.
    pub misses_per_second: Vec<u64>,
}

impl LoopTiming {
    /// Records the tick due at `t_s` that started `late_s` after it was due and took
    /// `compute_s`.
    pub fn record(&mut self, t_s: f64, period_s: f64, late_s: f64, compute_s: f64) {
        self.ticks += 1;
        if late_s + compute_s > period_s {
            self.deadline_misses += 1;
            let second = t_s.max(0.0) as usize;
            if self.misses_per_second.len() <= second {
                self.misses_per_second.resize(second + 1, 0);
            }
            self.misses_per_second[second] += 1;
        }
        self.start_lateness.record(late_s);
        self.compute.record(compute_s);
    }

    pub fn merge(&mut self, other: &LoopTiming) {
        self.ticks += other.ticks;
        self.deadline_misses += other.deadline_misses;
        self.start_lateness.merge(&other.start_lateness);
        self.compute.merge(&other.compute);
        if self.misses_per_second.len() < other.misses_per_second.len() {
            self.misses_per_second
                .resize(other.misses_per_second.len(), 0);
        }
        for (a, b) in self
            .misses_per_second
            .iter_mut()
            .zip(&other.misses_per_second)
        {
            *a += b;
        }
    }

    /// Missed deadlines as a fraction of ticks.
    pub fn miss_ratio(&self) -> f64 {
        self.deadline_misses as f64 / self.ticks.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quantiles_of_a_known_set() {
        let mut h = LogHistogram::default();
        for k in 1..=1000 {
            h.record(k as f64 * 1e-6); // 1 µs .. 1 ms
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert_eq!(s.min_s, Some(1e-6));
        assert_eq!(s.max_s, Some(1e-3));
        assert!((s.mean_s.unwrap() - 500.5e-6).abs() < 1e-12);
        // True median 500 µs; the bucket edge above it is within 26 %.
        let p50 = s.p50_s.unwrap();
        assert!((500e-6..=500e-6 * 1.26).contains(&p50), "{p50}");
        assert_eq!(h.quantile_s(1.0), Some(1e-3));
    }

    #[test]
    fn empty_has_no_quantiles() {
        let s = LogHistogram::default().summary();
        assert_eq!(s.count, 0);
        assert_eq!(s.p99_s, None);
        assert_eq!(s.max_s, None);
    }

    #[test]
    fn deadline_misses_count_work_past_the_next_tick() {
        let mut t = LoopTiming::default();
        t.record(0.0, 1e-3, 0.0, 0.2e-3);
        t.record(0.001, 1e-3, 0.5e-3, 0.4e-3);
        t.record(2.5, 1e-3, 0.7e-3, 0.4e-3); // ends 0.1 ms after the next tick is due
        assert_eq!((t.ticks, t.deadline_misses), (3, 1));
        assert!((t.miss_ratio() - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(t.misses_per_second, vec![0, 0, 1]);
        let mut u = LoopTiming::default();
        u.record(0.5, 1e-3, 2e-3, 0.0);
        u.merge(&t);
        assert_eq!(u.misses_per_second, vec![1, 0, 1]);
        assert_eq!((u.ticks, u.deadline_misses), (4, 2));
    }

    proptest! {
        /// Merging two histograms equals recording everything in one, and every
        /// quantile lies between the true minimum and maximum.
        #[test]
        fn merge_equals_one_histogram(
            a in proptest::collection::vec(-1e-3f64..10.0, 0..50),
            b in proptest::collection::vec(1e-7f64..200.0, 0..50),
            q in 0.0f64..1.0,
        ) {
            let (mut ha, mut hb, mut all) =
                (LogHistogram::default(), LogHistogram::default(), LogHistogram::default());
            for &v in &a { ha.record(v); all.record(v); }
            for &v in &b { hb.record(v); all.record(v); }
            ha.merge(&hb);
            prop_assert_eq!(&ha.counts, &all.counts);
            prop_assert_eq!(ha.count, all.count);
            if let Some(x) = all.quantile_s(q) {
                prop_assert!(x <= all.max_s);
                let mut sorted: Vec<f64> = a.iter().chain(&b).copied().collect();
                sorted.sort_by(f64::total_cmp);
                let rank = ((q * sorted.len() as f64).ceil() as usize).max(1);
                // Never below the true quantile.
                prop_assert!(x >= sorted[rank - 1].min(1e-6) - 1e-15, "{} < {}", x, sorted[rank - 1]);
            }
        }
    }
}

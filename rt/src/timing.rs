//! Cycle timing: fixed-size histograms (no allocation after setup) of wake-up latency and
//! compute time, missed deadlines and their longest run. RT-safe. The histogram type (and its
//! one quantile) is also the benchmarks'.

/// Buckets of 1 µs from 0 to `LINEAR_US`, then one overflow bucket: at 1 kHz everything of
/// interest is below 2 ms, and 1 µs resolution gives exact-enough percentiles there.
pub const LINEAR_US: usize = 2000;

/// The cycle-timing histogram of the RT loop: 1 µs buckets up to [`LINEAR_US`].
pub type Histogram = BucketHistogram<1000, LINEAR_US>;

/// A histogram of nanosecond samples in `LINEAR` linear buckets of `BUCKET_NS` each, then one
/// overflow bucket. The resolution is part of the type, so only histograms of one resolution
/// merge. The buckets are allocated once, in [`BucketHistogram::new`] (setup); [`record`] is
/// RT-safe (no allocation, bounded arithmetic).
///
/// [`record`]: BucketHistogram::record
#[derive(Debug, Clone)]
pub struct BucketHistogram<const BUCKET_NS: u64, const LINEAR: usize> {
    /// `LINEAR + 1` counts: `[i * BUCKET_NS, (i + 1) * BUCKET_NS)`, then the overflow.
    buckets: Box<[u64]>,
    count: u64,
    min_ns: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl<const BUCKET_NS: u64, const LINEAR: usize> Default for BucketHistogram<BUCKET_NS, LINEAR> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const BUCKET_NS: u64, const LINEAR: usize> BucketHistogram<BUCKET_NS, LINEAR> {
    /// The bucket width, ns (at least 1).
    pub const BUCKET_NS: u64 = if BUCKET_NS == 0 { 1 } else { BUCKET_NS };
    /// The linear buckets before the overflow bucket.
    pub const LINEAR: usize = LINEAR;

    /// Setup (allocates the buckets once).
    pub fn new() -> Self {
        Self {
            buckets: vec![0; LINEAR + 1].into_boxed_slice(),
            count: 0,
            min_ns: u64::MAX,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// Records one sample, ns. RT-safe.
    pub fn record(&mut self, ns: u64) {
        let i = usize::try_from(ns / Self::BUCKET_NS)
            .unwrap_or(LINEAR)
            .min(LINEAR);
        if let Some(b) = self.buckets.get_mut(i) {
            *b = b.saturating_add(1);
        }
        self.count = self.count.saturating_add(1);
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns = self.sum_ns.saturating_add(u128::from(ns));
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest sample, ns (0 when empty).
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    pub fn min_us(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.min_ns as f64 / 1e3
        }
    }

    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1e3
    }

    pub fn mean_us(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_ns as f64 / self.count as f64 / 1e3
        }
    }

    /// Adds `other`'s samples (for reports that pool several runs; not for the RT thread's
    /// own use, though it does not allocate either).
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.buckets.iter_mut().zip(other.buckets.iter()) {
            *a = a.saturating_add(*b);
        }
        self.count = self.count.saturating_add(other.count);
        self.min_ns = self.min_ns.min(other.min_ns);
        self.max_ns = self.max_ns.max(other.max_ns);
        self.sum_ns = self.sum_ns.saturating_add(other.sum_ns);
    }

    /// The `p`-quantile (0..1) in ns: see [`bucket_quantile`].
    pub fn quantile_ns(&self, p: f64) -> f64 {
        let linear = self.buckets.get(..LINEAR).unwrap_or(&self.buckets);
        bucket_quantile(
            linear,
            self.count,
            Self::BUCKET_NS as f64,
            self.max_ns as f64,
            p,
        )
    }

    /// The `p`-quantile (0..1) in µs: see [`bucket_quantile`].
    pub fn quantile_us(&self, p: f64) -> f64 {
        self.quantile_ns(p) / 1e3
    }
}

impl<const BUCKET_NS: u64, const LINEAR: usize> BucketHistogram<BUCKET_NS, LINEAR> {
    /// The histogram as one line of text: `count min max sum`, then `bucket:count` for each
    /// non-empty bucket (report code, not RT: it allocates). [`Self::from_line`] reads it.
    pub fn to_line(&self) -> String {
        use std::fmt::Write;
        let mut out = format!(
            "{} {} {} {}",
            self.count, self.min_ns, self.max_ns, self.sum_ns
        );
        for (i, n) in self.buckets.iter().enumerate().filter(|(_, n)| **n > 0) {
            let _ = write!(out, " {i}:{n}");
        }
        out
    }

    /// Reads [`Self::to_line`]'s text; `None` when malformed or of another resolution (a
    /// bucket beyond this type's overflow bucket).
    pub fn from_line(line: &str) -> Option<Self> {
        let mut it = line.split_whitespace();
        let mut h = Self::new();
        h.count = it.next()?.parse().ok()?;
        h.min_ns = it.next()?.parse().ok()?;
        h.max_ns = it.next()?.parse().ok()?;
        h.sum_ns = it.next()?.parse().ok()?;
        let mut total = 0u64;
        for pair in it {
            let (i, n) = pair.split_once(':')?;
            let (i, n): (usize, u64) = (i.parse().ok()?, n.parse().ok()?);
            *h.buckets.get_mut(i)? = n;
            total = total.checked_add(n)?;
        }
        (total == h.count).then_some(h)
    }
}

/// The `p`-quantile (0..1, nearest rank) of `count` samples counted in linear `buckets` of
/// `width` (any unit; bucket `i` holds `[i * width, (i + 1) * width)`), the samples beyond
/// them in an overflow: the upper edge of the bucket holding the rank, capped at `max` (the
/// largest sample, in the same unit) but never below the bucket's lower edge; `max` when the
/// rank is in the overflow; 0 without samples. The one quantile of every osif histogram: the
/// RT loop's, the benchmarks' and cyclictest's parsed one, so they are read the same way.
pub fn bucket_quantile(buckets: &[u64], count: u64, width: f64, max: f64, p: f64) -> f64 {
    if count == 0 {
        return 0.0;
    }
    let target = ((count as f64) * p).ceil().max(1.0) as u64;
    let mut acc = 0u64;
    for (i, n) in buckets.iter().enumerate() {
        acc = acc.saturating_add(*n);
        if acc >= target {
            let lower = i as f64 * width;
            return ((i + 1) as f64 * width).min(max.max(lower));
        }
    }
    max
}

/// Everything the loop measures.
#[derive(Debug, Clone, Default)]
pub struct TimingStats {
    /// Wake-up latency: actual wake time minus the deadline (paced loops only).
    pub wake: Histogram,
    /// Work per cycle: from the wake-up to the end of the write and publish.
    pub compute: Histogram,
    /// With a spin margin (`LoopPacing::Nanosleep { spin_ns > 0 }`): how late the early sleep
    /// ended against its own target (deadline − margin). Empty without a margin.
    pub spin_wake: Histogram,
    /// Cycles whose deadline passed before the loop got to them.
    pub missed_deadlines: u64,
    /// The current run of consecutive missed cycles.
    pub miss_run: u32,
    pub longest_miss_run: u32,
    /// Worst success rate over windows of 100 cycles (libfranka's metric), 0..1.
    pub worst_success_rate_100: f64,
    window_cycles: u32,
    window_misses: u32,
    pub last_wake_ns: u64,
    pub last_compute_ns: u64,
}

impl TimingStats {
    pub fn new() -> Self {
        Self {
            worst_success_rate_100: 1.0,
            ..Self::default()
        }
    }

    /// One cycle ran; `missed` cycles before it were skipped. RT-safe.
    pub fn cycle(&mut self, missed: u64) {
        self.missed_deadlines += missed;
        if missed > 0 {
            let m = u32::try_from(missed).unwrap_or(u32::MAX);
            self.miss_run = self.miss_run.saturating_add(m);
            self.longest_miss_run = self.longest_miss_run.max(self.miss_run);
        } else {
            self.miss_run = 0;
        }
        // Success rate over windows of 100 scheduled cycles.
        let m = u32::try_from(missed).unwrap_or(u32::MAX);
        self.window_cycles = self.window_cycles.saturating_add(1).saturating_add(m);
        self.window_misses = self.window_misses.saturating_add(m);
        if self.window_cycles >= 100 {
            let rate = 1.0 - f64::from(self.window_misses) / f64::from(self.window_cycles);
            self.worst_success_rate_100 = self.worst_success_rate_100.min(rate);
            self.window_cycles = 0;
            self.window_misses = 0;
        }
    }
}

/// The first line of [`TimingStats::report`].
pub const REPORT_SCHEMA: &str = "osif-timing/1";

impl TimingStats {
    /// The loop's timing as text, for a process that measures osifd from outside (`osifd
    /// --timing-report FILE`, the `jitter` benchmark): [`REPORT_SCHEMA`], then one `name value`
    /// line each (histograms as [`BucketHistogram::to_line`]). Report code: allocates.
    pub fn report(&self) -> String {
        format!(
            "{REPORT_SCHEMA}\nwake {}\ncompute {}\nspin-wake {}\nmissed-deadlines {}\n\
             longest-miss-run {}\nworst-success-rate-100 {}\n",
            self.wake.to_line(),
            self.compute.to_line(),
            self.spin_wake.to_line(),
            self.missed_deadlines,
            self.longest_miss_run,
            self.worst_success_rate_100
        )
    }

    /// Reads [`Self::report`]'s text; the error names the line that is missing or malformed.
    pub fn from_report(text: &str) -> Result<Self, String> {
        let mut lines = text.lines();
        if lines.next() != Some(REPORT_SCHEMA) {
            return Err(format!("not an {REPORT_SCHEMA} report"));
        }
        let mut t = Self::new();
        let mut seen = 0u32;
        for line in lines.filter(|l| !l.trim().is_empty()) {
            let (key, value) = line.split_once(' ').unwrap_or((line, ""));
            let bad = || format!("timing report: malformed `{key}` line");
            let hist = |v: &str| Histogram::from_line(v).ok_or_else(bad);
            match key {
                "wake" => t.wake = hist(value)?,
                "compute" => t.compute = hist(value)?,
                "spin-wake" => t.spin_wake = hist(value)?,
                "missed-deadlines" => t.missed_deadlines = value.parse().map_err(|_| bad())?,
                "longest-miss-run" => t.longest_miss_run = value.parse().map_err(|_| bad())?,
                "worst-success-rate-100" => {
                    t.worst_success_rate_100 = value.parse().map_err(|_| bad())?
                }
                _ => return Err(format!("timing report: unknown line `{key}`")),
            }
            seen += 1;
        }
        if seen < 6 {
            return Err("timing report: lines missing".into());
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The nearest-rank quantile of the sorted samples, read as a histogram of `width`-ns
    /// buckets reads it: the upper edge of the sample's bucket capped at the maximum, the
    /// maximum beyond the last linear bucket.
    fn oracle(sorted: &[u64], width: u64, linear: usize, p: f64) -> f64 {
        let Some(&max) = sorted.last() else {
            return 0.0;
        };
        let rank = ((sorted.len() as f64 * p).ceil() as usize).clamp(1, sorted.len());
        let s = sorted[rank - 1];
        let bucket = s / width;
        if bucket >= linear as u64 {
            max as f64
        } else {
            ((bucket + 1) * width).min(max) as f64
        }
    }

    const PS: [f64; 9] = [0.0, 0.001, 0.1, 0.5, 0.9, 0.99, 0.999, 0.9999, 1.0];

    fn check<const B: u64, const L: usize>(samples: &[u64]) -> Result<(), TestCaseError> {
        let mut h = BucketHistogram::<B, L>::new();
        for &s in samples {
            h.record(s);
        }
        let mut sorted = samples.to_vec();
        sorted.sort_unstable();
        prop_assert_eq!(h.count(), samples.len() as u64);
        prop_assert_eq!(h.max_ns(), sorted.last().copied().unwrap_or(0));
        for p in PS {
            prop_assert_eq!(h.quantile_ns(p), oracle(&sorted, B, L, p), "p = {}", p);
            prop_assert_eq!(h.quantile_us(p), oracle(&sorted, B, L, p) / 1e3);
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn cycle_histogram_quantiles_match_the_sorted_samples(
            samples in prop::collection::vec(
                prop_oneof![0u64..20_000, 0u64..2_100_000, 0u64..u64::MAX],
                0..400,
            )
        ) {
            check::<1000, LINEAR_US>(&samples)?;
        }

        #[test]
        fn fine_histogram_quantiles_match_the_sorted_samples(
            samples in prop::collection::vec(
                prop_oneof![0u64..1_000, 0u64..250_000, 0u64..u64::MAX],
                0..400,
            )
        ) {
            check::<10, 20_000>(&samples)?;
        }

        #[test]
        fn merging_is_recording_both(
            a in prop::collection::vec(0u64..3_000_000, 0..200),
            b in prop::collection::vec(0u64..3_000_000, 0..200),
        ) {
            let mut ha = Histogram::new();
            let mut hb = Histogram::new();
            let mut all = Histogram::new();
            for &s in &a {
                ha.record(s);
                all.record(s);
            }
            for &s in &b {
                hb.record(s);
                all.record(s);
            }
            ha.merge(&hb);
            prop_assert_eq!(ha.count(), all.count());
            prop_assert_eq!(ha.min_us(), all.min_us());
            prop_assert_eq!(ha.mean_us(), all.mean_us());
            for p in PS {
                prop_assert_eq!(ha.quantile_us(p), all.quantile_us(p));
            }
        }
    }

    #[test]
    fn a_timing_report_reads_back_as_the_same_figures() {
        let mut t = TimingStats::new();
        for (i, ns) in [3_500u64, 21_000, 21_400, 1_250_000, 5_000_000]
            .iter()
            .enumerate()
        {
            t.wake.record(*ns);
            t.compute.record(ns / 3);
            t.cycle(i as u64 % 2);
        }
        t.spin_wake.record(40_000);
        let back = TimingStats::from_report(&t.report()).unwrap();
        assert_eq!(back.report(), t.report());
        for p in PS {
            assert_eq!(back.wake.quantile_us(p), t.wake.quantile_us(p));
            assert_eq!(back.compute.quantile_us(p), t.compute.quantile_us(p));
        }
        assert_eq!(back.wake.mean_us(), t.wake.mean_us());
        assert_eq!(back.missed_deadlines, 2);
        assert_eq!(back.spin_wake.count(), 1);
        let empty = TimingStats::from_report(&TimingStats::new().report()).unwrap();
        assert_eq!(empty.wake.count(), 0);
        assert!(TimingStats::from_report("osif-timing/1\nwake 1 0 0 0 5:2\n").is_err());
        assert!(TimingStats::from_report("something else").is_err());
    }

    #[test]
    fn an_empty_histogram_reads_zero() {
        let h = Histogram::new();
        assert_eq!(
            (h.count(), h.quantile_us(0.5), h.min_us(), h.mean_us()),
            (0, 0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn a_quantile_is_its_buckets_upper_edge_capped_at_the_maximum() {
        let mut h = BucketHistogram::<10, 20_000>::new();
        for ns in [15, 25, 35, 45, 1_000_000] {
            h.record(ns);
        }
        assert_eq!(h.quantile_ns(0.2), 20.0);
        assert_eq!(h.quantile_ns(0.5), 40.0);
        // In the overflow: the maximum.
        assert_eq!(h.quantile_ns(1.0), 1_000_000.0);
        let mut h = Histogram::new();
        h.record(1_250);
        // The bucket [1, 2) µs, but no sample above 1.25 µs.
        assert_eq!(h.quantile_us(0.5), 1.25);
    }
}

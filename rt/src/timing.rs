//! Cycle timing: fixed-size histograms (no allocation) of wake-up latency and compute time,
//! missed deadlines and their longest run. RT-safe.

/// Buckets of 1 µs from 0 to `LINEAR_US`, then one overflow bucket: at 1 kHz everything of
/// interest is below 2 ms, and 1 µs resolution gives exact-enough percentiles there.
pub const LINEAR_US: usize = 2000;

/// A histogram in microseconds.
#[derive(Debug, Clone)]
pub struct Histogram {
    buckets: Box<[u64; LINEAR_US + 1]>,
    count: u64,
    min_ns: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// Setup (allocates the buckets once).
    pub fn new() -> Self {
        Self {
            buckets: Box::new([0; LINEAR_US + 1]),
            count: 0,
            min_ns: u64::MAX,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// Records one sample. RT-safe.
    pub fn record(&mut self, ns: u64) {
        let us = usize::try_from(ns / 1000)
            .unwrap_or(LINEAR_US)
            .min(LINEAR_US);
        self.buckets[us] += 1;
        self.count += 1;
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns += u128::from(ns);
    }

    pub fn count(&self) -> u64 {
        self.count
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
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.buckets.iter_mut().zip(other.buckets.iter()) {
            *a += b;
        }
        self.count += other.count;
        self.min_ns = self.min_ns.min(other.min_ns);
        self.max_ns = self.max_ns.max(other.max_ns);
        self.sum_ns += other.sum_ns;
    }

    /// The `p`-quantile (0..1) in µs, to the bucket's upper edge (the max for the last one).
    pub fn quantile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = ((self.count as f64) * p).ceil().max(1.0) as u64;
        let mut acc = 0;
        for (i, n) in self.buckets.iter().enumerate() {
            acc += n;
            if acc >= target {
                return if i == LINEAR_US {
                    self.max_us()
                } else {
                    ((i + 1) as f64).min(self.max_us().max(i as f64))
                };
            }
        }
        self.max_us()
    }
}

/// Everything the loop measures.
#[derive(Debug, Clone, Default)]
pub struct TimingStats {
    /// Wake-up latency: actual wake time minus the deadline (paced loops only).
    pub wake: Histogram,
    /// Work per cycle: from the wake-up to the end of the write and publish.
    pub compute: Histogram,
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

//! `cyclictest` (Debian `rt-tests`) as the reference for wake-up latency: runs it with the
//! same period, priority and core as osifd's RT thread and parses its histogram output
//! (`-m -q -h <buckets>`).
//!
//! The histogram has 1 µs buckets `[i, i+1)` from 0 to `buckets - 1` plus an overflow count.
//! It is asked for 20 ms ([`BUCKETS`]) so that the periods its late wake-ups skipped can be
//! counted ([`CyclictestHistogram::periods_skipped`]); quantiles only read its first 2 ms
//! ([`QUANTILE_BUCKETS`], the daemon's own histogram size) with the daemon's own rule
//! ([`osif_rt::timing::bucket_quantile`]): the bucket's upper edge (capped at the maximum), and
//! the maximum for samples beyond 2 ms, so both sides are read the same way.

use std::path::PathBuf;
use std::process::Command;

/// Buckets asked of cyclictest: 1 µs up to 20 ms, so that a late wake-up of up to 20 periods
/// (at 1 kHz) is counted exactly in [`CyclictestHistogram::periods_skipped`].
pub const BUCKETS: usize = 20_000;

/// The buckets the quantiles read: 1 µs up to 2 ms, the daemon's wake histogram
/// ([`osif_rt::timing::LINEAR_US`]); a quantile beyond them is the maximum, on both sides.
pub const QUANTILE_BUCKETS: usize = osif_rt::timing::LINEAR_US;

/// The periods cyclictest's late wake-ups skipped ([`CyclictestHistogram::periods_skipped`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkippedPeriods {
    /// Σ floor(latency / period) over the wake-ups.
    pub periods: u64,
    /// More than one wake-up was beyond the histogram: all but the largest (known from
    /// `Max Latencies`) are counted as if at the histogram's end, so `periods` is a lower bound.
    pub lower_bound: bool,
}

/// The printed message when cyclictest is missing.
pub const NOT_FOUND: &str = "cyclictest not found: install rt-tests (apt-get install rt-tests)";

/// One parsed cyclictest run (one thread).
#[derive(Debug, Clone, PartialEq)]
pub struct CyclictestHistogram {
    /// `buckets[i]`: wake-ups with latency in `[i, i+1)` µs.
    pub buckets: Vec<u64>,
    /// Wake-ups beyond the last bucket.
    pub overflows: u64,
    /// `# Total:`: the wake-ups in the buckets (cyclictest 2.4 does not count the overflows
    /// there; [`CyclictestHistogram::samples`] is both).
    pub total: u64,
    pub min_us: f64,
    pub avg_us: f64,
    pub max_us: f64,
}

/// Why the output could not be parsed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    #[error("line {line}: {what}")]
    Line { line: usize, what: String },
    #[error("missing summary line `# {0}`")]
    Missing(&'static str),
    #[error("the histogram holds {buckets} samples, `# Total:` says {total}")]
    Inconsistent { buckets: u64, total: u64 },
}

fn summary(line: &str, key: &str) -> Option<String> {
    line.strip_prefix("# ")
        .and_then(|r| r.strip_prefix(key))
        .and_then(|r| r.strip_prefix(':'))
        .map(|r| r.trim().to_string())
}

/// Parses the stdout of `cyclictest -q -h N -t 1` (one thread: one histogram column).
pub fn parse(text: &str) -> Result<CyclictestHistogram, ParseError> {
    let mut buckets: Vec<u64> = Vec::new();
    let (mut total, mut min, mut avg, mut max, mut over) = (None, None, None, None, None);
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim_end();
        let err = |what: &str| ParseError::Line {
            line: n + 1,
            what: what.to_string(),
        };
        if line.is_empty() {
            continue;
        }
        if line.starts_with('#') {
            let num = |key: &str| -> Result<Option<f64>, ParseError> {
                summary(line, key)
                    .map(|v| {
                        let first = v.split_whitespace().next().unwrap_or("");
                        first
                            .parse::<f64>()
                            .map_err(|_| err(&format!("`{key}` is not a number: {v:?}")))
                    })
                    .transpose()
            };
            if let Some(v) = num("Total")? {
                total = Some(v as u64);
            } else if let Some(v) = num("Min Latencies")? {
                min = Some(v);
            } else if let Some(v) = num("Avg Latencies")? {
                avg = Some(v);
            } else if let Some(v) = num("Max Latencies")? {
                max = Some(v);
            } else if let Some(v) = num("Histogram Overflows")? {
                over = Some(v as u64);
            }
            continue;
        }
        let mut cols = line.split_whitespace();
        let (Some(b), Some(c)) = (cols.next(), cols.next()) else {
            return Err(err("expected `bucket count`"));
        };
        if cols.next().is_some() {
            return Err(err("more than one thread's column (run with -t 1)"));
        }
        let b: usize = b.parse().map_err(|_| err("bucket is not an integer"))?;
        let c: u64 = c.parse().map_err(|_| err("count is not an integer"))?;
        if b != buckets.len() {
            return Err(err(&format!(
                "bucket {b} out of order (expected {})",
                buckets.len()
            )));
        }
        buckets.push(c);
    }
    let total = total.ok_or(ParseError::Missing("Total"))?;
    let overflows = over.ok_or(ParseError::Missing("Histogram Overflows"))?;
    let in_buckets: u64 = buckets.iter().sum();
    if in_buckets != total {
        return Err(ParseError::Inconsistent {
            buckets: in_buckets,
            total,
        });
    }
    Ok(CyclictestHistogram {
        buckets,
        overflows,
        total,
        min_us: min.ok_or(ParseError::Missing("Min Latencies"))?,
        avg_us: avg.ok_or(ParseError::Missing("Avg Latencies"))?,
        max_us: max.ok_or(ParseError::Missing("Max Latencies"))?,
    })
}

impl CyclictestHistogram {
    /// Every wake-up measured (in the buckets and in the overflow).
    pub fn samples(&self) -> u64 {
        self.total + self.overflows
    }

    /// The `p`-quantile (0..1) in µs: the bucket's upper edge, capped at the maximum; the
    /// maximum for a quantile beyond the first [`QUANTILE_BUCKETS`] (as the daemon's own
    /// histogram reads it) or in the overflow.
    pub fn quantile_us(&self, p: f64) -> f64 {
        let linear = &self.buckets[..self.buckets.len().min(QUANTILE_BUCKETS)];
        osif_rt::timing::bucket_quantile(linear, self.samples(), 1.0, self.max_us, p)
    }

    /// The periods the late wake-ups skipped, counted as osifd counts its missed deadlines:
    /// cyclictest's loop (`while (now > next) next += interval`) silently steps over every
    /// period that passed, so a wake-up `latency` late skips floor(latency / `period_us`) of
    /// them, while it counts as one late wake-up. Bucket `i` holds `[i, i + 1)` µs, so its
    /// wake-ups skip floor(i / period) each (exact for an integer period). A wake-up in the
    /// overflow was at least `buckets` µs late: the largest is `Max Latencies`, every other
    /// one is counted at the histogram's end (a lower bound when there are several).
    pub fn periods_skipped(&self, period_us: u64) -> SkippedPeriods {
        let period = period_us.max(1);
        let in_buckets: u64 = self
            .buckets
            .iter()
            .enumerate()
            .map(|(i, n)| n.saturating_mul(i as u64 / period))
            .sum();
        let at_end = self.buckets.len() as u64 / period;
        let overflow = match self.overflows {
            0 => 0,
            n => {
                // `Max Latencies` is an integer µs count; never below the histogram's end.
                let largest = ((self.max_us.max(0.0) as u64) / period).max(at_end);
                largest + (n - 1) * at_end
            }
        };
        SkippedPeriods {
            periods: in_buckets + overflow,
            lower_bound: self.overflows > 1,
        }
    }

    /// Wake-ups at least `us` late (bucket `us` and above, and the overflow; exact when
    /// `us` is below the histogram size).
    pub fn at_least_us(&self, us: usize) -> u64 {
        self.buckets.iter().skip(us).sum::<u64>() + self.overflows
    }

    /// Two runs as one (the before and after runs).
    pub fn merge(&self, other: &Self) -> Self {
        let n = self.buckets.len().max(other.buckets.len());
        let get = |v: &Vec<u64>, i: usize| v.get(i).copied().unwrap_or(0);
        let total = self.total + other.total;
        let n_all = self.samples() + other.samples();
        let avg_us = if n_all == 0 {
            0.0
        } else {
            (self.avg_us * self.samples() as f64 + other.avg_us * other.samples() as f64)
                / n_all as f64
        };
        Self {
            buckets: (0..n)
                .map(|i| get(&self.buckets, i) + get(&other.buckets, i))
                .collect(),
            overflows: self.overflows + other.overflows,
            total,
            min_us: self.min_us.min(other.min_us),
            avg_us,
            max_us: self.max_us.max(other.max_us),
        }
    }
}

/// The cyclictest executable, if installed: `$OSIF_CYCLICTEST` when set (empty: treat as
/// not installed), else PATH, then /usr/bin and /usr/sbin.
pub fn find() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("OSIF_CYCLICTEST") {
        return (!p.is_empty()).then(|| PathBuf::from(p));
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/bin"), PathBuf::from("/usr/sbin")])
        .map(|d| d.join("cyclictest"))
        .find(|p| p.is_file())
}

/// How to run it.
#[derive(Debug, Clone, PartialEq)]
pub struct CyclictestRun {
    pub loops: u64,
    pub period_us: u64,
    pub priority: i32,
    pub cpu: usize,
    pub buckets: usize,
    /// `--laptop`: leave `/dev/cpu_dma_latency` alone. By default cyclictest holds it at 0 while
    /// it runs, so idle cores poll instead of halting: a condition osifd does not get unless
    /// `[rt] cpu-dma-latency-us = 0`.
    pub laptop: bool,
}

impl CyclictestRun {
    /// The argument list: one thread, `-m` (mlockall), `-q` (summary only), `-h` histogram,
    /// `-l` loops (exactly `loops` wake-ups: a duration would count fewer after stalls).
    pub fn args(&self) -> Vec<String> {
        let mut args: Vec<String> = vec![
            "-m".into(),
            "-q".into(),
            "-t".into(),
            "1".into(),
            "-p".into(),
            self.priority.to_string(),
            "-a".into(),
            self.cpu.to_string(),
            "-i".into(),
            self.period_us.to_string(),
            "-l".into(),
            self.loops.to_string(),
            "-h".into(),
            self.buckets.to_string(),
        ];
        if self.laptop {
            args.push("--laptop".into());
        }
        args
    }

    /// Runs it: `Ok(None)` when cyclictest is not installed.
    pub fn run(&self) -> Result<Option<CyclictestHistogram>, String> {
        let Some(exe) = find() else {
            return Ok(None);
        };
        let out = Command::new(&exe)
            .args(self.args())
            .output()
            .map_err(|e| format!("{}: {e}", exe.display()))?;
        if !out.status.success() {
            return Err(format!(
                "cyclictest {} failed ({}): {}",
                self.args().join(" "),
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        parse(&String::from_utf8_lossy(&out.stdout))
            .map(Some)
            .map_err(|e| format!("cyclictest output: {e}"))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Captured from `cyclictest -m -q -p 80 -i 1000 -a 1 -t 1 -D 2 -h 100` on the development
    /// machine while it was busy (buckets past 30 with zero counts elided here, and the
    /// overflow cycle list shortened: the parser ignores it).
    const SAMPLE: &str = "# /dev/cpu_dma_latency set to 0us
# Histogram
000000 000000
000001 000000
000002 000000
000003 000000
000004 000000
000005 000000
000006 000001
000007 000014
000008 000032
000009 000076
000010 000124
000011 000127
000012 000137
000013 000128
000014 000146
000015 000142
000016 000137
000017 000093
000018 000092
000019 000090
000020 000066
000021 000062
000022 000047
000023 000053
000024 000025
000025 000013
000026 000017
000027 000012
000028 000003
000029 000002
000030 000027
# Total: 000001666
# Min Latencies: 00006
# Avg Latencies: 00169
# Max Latencies: 07983
# Histogram Overflows: 00116
# Histogram Overflow at cycle number:
# Thread 0: 00000 00003 00005 00006 00029 # 00106 others
";

    #[test]
    fn parses_the_captured_sample() {
        let h = parse(SAMPLE).unwrap();
        assert_eq!(h.buckets.len(), 31);
        assert_eq!(h.total, 1666);
        assert_eq!(h.overflows, 116);
        assert_eq!(h.min_us, 6.0);
        assert_eq!(h.avg_us, 169.0);
        assert_eq!(h.max_us, 7983.0);
        assert_eq!(h.buckets[6], 1);
        assert_eq!(h.buckets[14], 146);
        assert_eq!(h.samples(), 1782);
        // 1782 samples: the median is the 891st; cumulative through bucket 14 is 785 and
        // through 15 is 927, so the median is in [15, 16): reported as 16.
        assert_eq!(h.quantile_us(0.5), 16.0);
        assert_eq!(h.quantile_us(0.0), 7.0);
        // p99 falls into the overflow: the maximum.
        assert_eq!(h.quantile_us(0.99), 7983.0);
        assert_eq!(h.at_least_us(30), 27 + 116);
        assert_eq!(h.at_least_us(1000), 116);
    }

    #[test]
    fn merges_runs() {
        let h = parse(SAMPLE).unwrap();
        let m = h.merge(&h);
        assert_eq!(m.total, 2 * 1666);
        assert_eq!(m.overflows, 232);
        assert_eq!(m.samples(), 2 * 1782);
        assert_eq!(m.quantile_us(0.5), 16.0);
        assert_eq!(m.max_us, 7983.0);
    }

    #[test]
    fn refuses_inconsistent_or_malformed_output() {
        let bad_total = SAMPLE.replace("Total: 000001666", "Total: 000001667");
        assert!(matches!(
            parse(&bad_total),
            Err(ParseError::Inconsistent { .. })
        ));
        let two_threads = SAMPLE.replace("000014 000146", "000014 000146 000001");
        assert!(matches!(parse(&two_threads), Err(ParseError::Line { .. })));
        let no_max = SAMPLE.replace("# Max Latencies: 07983\n", "");
        assert_eq!(parse(&no_max), Err(ParseError::Missing("Max Latencies")));
        let out_of_order = SAMPLE.replace("000007 000014", "000008 000014");
        assert!(matches!(parse(&out_of_order), Err(ParseError::Line { .. })));
    }

    /// A cyclictest output of `len` buckets (zeros but `counts`), as `-q -h len -t 1` prints
    /// it, with `overflows` beyond them and the maximum `max`.
    fn synthetic(len: usize, counts: &[(usize, u64)], overflows: u64, max: u64) -> String {
        let mut b = vec![0u64; len];
        for &(i, n) in counts {
            b[i] += n;
        }
        let mut s = String::from("# /dev/cpu_dma_latency set to 0us\n# Histogram\n");
        for (i, n) in b.iter().enumerate() {
            s.push_str(&format!("{i:06} {n:06}\n"));
        }
        let min = b.iter().position(|n| *n > 0).unwrap_or(0);
        s.push_str(&format!(
            "# Total: {:09}\n# Min Latencies: {min:05}\n# Avg Latencies: 00020\n\
             # Max Latencies: {max:05}\n# Histogram Overflows: {overflows:05}\n\
             # Histogram Overflow at cycle number:\n# Thread 0: 00007\n",
            b.iter().sum::<u64>()
        ));
        s
    }

    #[test]
    fn periods_skipped_count_floor_latency_over_period() {
        // 1 kHz, 3.5 ms of buckets: 5 on time, one just under a period (0), two of one
        // period (1 each), one just under two (1), one of two (2), one at the end (3).
        let counts = [
            (10, 5),
            (999, 1),
            (1000, 2),
            (1999, 1),
            (2000, 1),
            (3499, 1),
        ];
        let none = parse(&synthetic(3500, &counts, 0, 3499)).unwrap();
        assert_eq!(none.at_least_us(1000), 5, "late wake-ups (events)");
        assert_eq!(
            none.periods_skipped(1000),
            SkippedPeriods {
                periods: 2 + 1 + 2 + 3,
                lower_bound: false
            }
        );
        // The same period count at 500 µs: floor(i / 500).
        assert_eq!(none.periods_skipped(500).periods, 1 + 2 * 2 + 3 + 4 + 6);
        // One overflow: it is the maximum, exact (12.345 ms: 12 periods).
        let one = parse(&synthetic(3500, &counts, 1, 12_345)).unwrap();
        assert_eq!(
            one.periods_skipped(1000),
            SkippedPeriods {
                periods: 8 + 12,
                lower_bound: false
            }
        );
        // Three: the largest is known, the other two are at least 3.5 ms (3 periods each).
        let three = parse(&synthetic(3500, &counts, 3, 12_345)).unwrap();
        assert_eq!(three.at_least_us(1000), 5 + 3);
        assert_eq!(
            three.periods_skipped(1000),
            SkippedPeriods {
                periods: 8 + 12 + 2 * 3,
                lower_bound: true
            }
        );
        // Pooled runs keep the count: each run's own, the overflows then a lower bound.
        let pooled = one.merge(&none);
        assert_eq!(pooled.periods_skipped(1000).periods, 8 + 8 + 12);
        assert!(!pooled.periods_skipped(1000).lower_bound);
        assert!(one.merge(&one).periods_skipped(1000).lower_bound);
        // The captured sample (31 buckets, 116 overflows up to 7.983 ms): the 115 others are
        // counted at 0 periods, so 7 is all that is known.
        let h = parse(SAMPLE).unwrap();
        assert_eq!(
            h.periods_skipped(1000),
            SkippedPeriods {
                periods: 7,
                lower_bound: true
            }
        );
    }

    #[test]
    fn the_long_histogram_reads_as_the_daemons_below_2_ms() {
        // The same wake-ups as a 20 ms histogram and as a 2 ms one (the rest in the
        // overflow): every quantile is the same, the 2 ms side reading the maximum beyond.
        let counts = [
            (12, 900),
            (40, 60),
            (150, 25),
            (1500, 9),
            (2500, 4),
            (15_000, 2),
        ];
        let long = parse(&synthetic(BUCKETS, &counts, 0, 15_000)).unwrap();
        let short_counts: Vec<_> = counts.iter().copied().filter(|c| c.0 < 2000).collect();
        let short = parse(&synthetic(2000, &short_counts, 6, 15_000)).unwrap();
        assert_eq!(long.samples(), short.samples());
        for p in [0.0, 0.5, 0.9, 0.96, 0.99, 0.993, 0.995, 0.999, 1.0] {
            assert_eq!(long.quantile_us(p), short.quantile_us(p), "p = {p}");
        }
        assert_eq!(long.quantile_us(0.5), 13.0);
        assert_eq!(long.quantile_us(0.99), 1501.0);
        assert_eq!(long.quantile_us(0.999), 15_000.0);
        assert_eq!(long.at_least_us(1000), short.at_least_us(1000));
        // The long one counts the skipped periods exactly, the short one as a lower bound.
        assert_eq!(
            long.periods_skipped(1000),
            SkippedPeriods {
                periods: 9 + 4 * 2 + 2 * 15,
                lower_bound: false
            }
        );
        assert_eq!(
            short.periods_skipped(1000),
            SkippedPeriods {
                periods: 9 + 15 + 5 * 2,
                lower_bound: true
            }
        );
    }

    #[test]
    fn arguments() {
        let r = CyclictestRun {
            loops: 5000,
            period_us: 1000,
            priority: 80,
            cpu: 1,
            buckets: BUCKETS,
            laptop: false,
        };
        assert_eq!(
            r.args().join(" "),
            "-m -q -t 1 -p 80 -a 1 -i 1000 -l 5000 -h 20000"
        );
        let laptop = CyclictestRun { laptop: true, ..r };
        assert!(laptop.args().join(" ").ends_with("-h 20000 --laptop"));
    }
}

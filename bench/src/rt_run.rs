//! The pieces the `jitter` and `ipc-latency` benchmarks share: the real osifd RT cycle, built
//! by the daemon's own setup from its default config (`osif_daemon::daemon::sim_setup_with`:
//! the simulated Panda, the config's controller and guard, the RT settings and pacing) and run
//! by `osif_rt::run_loop` on a thread set up by `setup_current_thread`, exactly as osifd does;
//! the state publisher thread (the daemon's, optionally timing each iceoryx2 publish); a
//! nanosecond histogram, CPU load, and small helpers. Client-side ports are
//! `osif_msgs::ipc`'s openers.

use osif_daemon::config::DaemonConfig;
use osif_daemon::daemon;
use osif_hal::Hal;
use osif_msgs::ipc as dipc;
use osif_rt::channels::{RtEnd, RtShared, StateRx};
use osif_rt::thread::{RtThreadConfig, drain_states, spawn_rt_thread};
use osif_rt::timing::BucketHistogram;
use osif_rt::{RtGranted, cycle::Cycle};
use osif_sim::SimHal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::thread::JoinHandle;

/// CLOCK_MONOTONIC in ns (the clock the RT loop paces by).
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64).wrapping_mul(1_000_000_000) + ts.tv_nsec as u64
}

/// Pins the calling thread to one core; `false` when refused.
pub fn pin_current_thread(cpu: usize) -> bool {
    cpu < libc::CPU_SETSIZE as usize && osif_rt::set_thread_affinity(0, &[cpu]).is_ok()
}

/// The default scenario, `config/scenarios/probe-10n.toml` of this workspace.
pub fn default_scenario() -> PathBuf {
    let bench = Path::new(env!("CARGO_MANIFEST_DIR"));
    bench
        .parent()
        .unwrap_or(bench)
        .join("config")
        .join("scenarios")
        .join("probe-10n.toml")
}

/// osifd's default configuration (`DaemonConfig::default()`) on `scenario` (default:
/// [`default_scenario`]): what both benchmarks run, so they measure what osifd runs (last core,
/// SCHED_FIFO 80, `realtime = "ignore"` so they run without permission, 1 ms nanosleep pacing,
/// timer slack 1 ns, a 1 MiB stack, the default controller and guard).
pub fn daemon_config(scenario: Option<&Path>) -> DaemonConfig {
    let mut cfg = DaemonConfig::default();
    cfg.hal.scenario = scenario.map_or_else(default_scenario, Path::to_path_buf);
    cfg
}

/// osifd's RT side, built by the daemon's own setup.
#[derive(Debug)]
pub struct OsifdRt<H: Hal> {
    pub cycle: Cycle<H>,
    /// The RT thread's settings and pacing, as osifd derives them from its config.
    pub config: RtThreadConfig,
}

/// osifd's simulated-Panda cycle from `cfg` ([`osif_daemon::daemon::sim_setup_with`], the HAL
/// wrapped by `wrap`) and its RT thread's settings ([`osif_daemon::daemon::rt_thread_config`]),
/// leaving the loop after `max_cycles`.
pub fn osifd_rt<H: Hal>(
    cfg: &DaemonConfig,
    max_cycles: u64,
    wrap: impl FnOnce(SimHal) -> H,
) -> Result<OsifdRt<H>, String> {
    let setup = daemon::sim_setup_with(cfg, 1.0, wrap).map_err(|e| e.to_string())?;
    let config = daemon::rt_thread_config(cfg, setup.pacing, Some(max_cycles));
    Ok(OsifdRt {
        cycle: setup.cycle,
        config,
    })
}

pub use osif_rt::thread::{RtOutcome, StateSink};

/// The RT thread's handle: its outcome, `None` only when its start failed.
///
/// Boxed, as the cycle is going in: the thread's closure and its result pass through a dozen
/// frames of `std::thread` unoptimised, each holding its own copy (a 37 KiB cycle overflowed the
/// 1 MiB RT stack of a debug build before the loop ran).
#[allow(
    clippy::disallowed_types,
    reason = "the cycle crosses the thread boundary once, at setup"
)]
pub type RtJoin<H, S> = JoinHandle<Option<Box<RtOutcome<H, S>>>>;

/// Starts the RT thread as osifd does ([`osif_rt::thread::spawn_rt_thread`]: setup first,
/// then `run_loop`), every state to `sink`. Returns once the setup is done, with what the OS
/// granted.
pub fn spawn_rt<H, S>(
    rt: OsifdRt<H>,
    end: RtEnd,
    sink: S,
) -> Result<(RtGranted, RtJoin<H, S>), String>
where
    H: Hal + Send + 'static,
    S: StateSink,
{
    let OsifdRt { cycle, config } = rt;
    let cycle = Box::new(cycle);
    spawn_rt_thread(move || Ok(*cycle), end, sink, config, Box::new).map_err(|e| e.to_string())
}

/// What the publisher thread did.
#[derive(Debug)]
pub struct PublisherReport {
    pub sent: u64,
    pub failed: u64,
    /// Time of each `ipc::publish_state`, per phase (see [`spawn_publisher`]).
    pub publish_ns: Vec<NsHistogram>,
}

/// Live figures of the publisher thread, for progress output.
#[derive(Debug, Default)]
pub struct PublisherLive {
    pub last_cycles: AtomicU64,
    pub missed_deadlines: AtomicU64,
    pub max_wake_ns: AtomicU64,
}

/// The daemon's state publisher thread (`osif_rt::thread::drain_states`: drain the ring,
/// `ipc::publish_state` each sample, poll every 200 µs), timing each publish into
/// `publish_ns[phase]` (`phase` set by the caller, e.g. the number of subscribers).
pub fn spawn_publisher(
    mut rx: StateRx,
    shared: Arc<RtShared>,
    prefix: String,
    phases: usize,
    phase: Arc<AtomicUsize>,
    live: Arc<PublisherLive>,
) -> Result<JoinHandle<Result<PublisherReport, String>>, String> {
    std::thread::Builder::new()
        .name("osif-pub".into())
        .spawn(move || {
            let node = dipc::node("osif-bench-pub").map_err(|e| e.to_string())?;
            let publisher = dipc::state_publisher(&node, &prefix).map_err(|e| e.to_string())?;
            let mut report = PublisherReport {
                sent: 0,
                failed: 0,
                publish_ns: (0..phases.max(1)).map(|_| NsHistogram::new()).collect(),
            };
            drain_states(&mut rx, &shared, |s| {
                let t0 = now_ns();
                let ok = dipc::publish_state(&publisher, s);
                let dt = now_ns() - t0;
                let p = phase
                    .load(Ordering::Relaxed)
                    .min(report.publish_ns.len() - 1);
                report.publish_ns[p].record(dt);
                if ok {
                    report.sent += 1;
                } else {
                    report.failed += 1;
                }
                live.last_cycles.store(s.cycles, Ordering::Relaxed);
                live.missed_deadlines
                    .store(s.missed_deadlines, Ordering::Relaxed);
                live.max_wake_ns
                    .fetch_max(u64::from(s.last_wake_latency_ns), Ordering::Relaxed);
            });
            Ok(report)
        })
        .map_err(|e| e.to_string())
}

/// Where a cycle's compute time goes, for the `jitter --osifd` attribution (in-process loop
/// against the tight loop): the HAL read (the simulated Panda's physics up to this sample),
/// commands + controller + guard (read end → write start), the HAL write, and the rest (the
/// state message, the ring push, the timing records; write end → the next read's start, less
/// the sleep, which [`PhasedHal`] cannot see, so this one is taken from the sink).
#[derive(Debug, Clone, Default)]
pub struct Phases {
    pub read: NsHistogram,
    pub control: NsHistogram,
    pub write: NsHistogram,
    /// Write end → the state handed to the sink, plus the sink's ring push.
    pub publish: NsHistogram,
}

/// A pass-through HAL timing its `read` and `write` and the gap between them (RT-safe: the
/// histograms are allocated at setup). The sink ([`PhasedSink`]) reads `write_end` to time
/// the publish.
pub struct PhasedHal<H> {
    pub inner: H,
    pub phases: Phases,
    read_end: u64,
    pub write_end: Arc<AtomicU64>,
}

impl<H> PhasedHal<H> {
    pub fn new(inner: H) -> Self {
        Self {
            inner,
            phases: Phases::default(),
            read_end: 0,
            write_end: Arc::new(AtomicU64::new(0)),
        }
    }
}

impl<H> std::fmt::Debug for PhasedHal<H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PhasedHal")
    }
}

impl<H: Hal> Hal for PhasedHal<H> {
    fn capabilities(&self) -> osif_hal::Capabilities {
        self.inner.capabilities()
    }
    fn read(&mut self) -> Result<osif_hal::JointState, osif_hal::HalError> {
        let t0 = now_ns();
        let r = self.inner.read();
        self.read_end = now_ns();
        self.phases.read.record(self.read_end - t0);
        r
    }
    fn write(&mut self, command: &osif_hal::TorqueCommand) -> Result<(), osif_hal::HalError> {
        let t0 = now_ns();
        self.phases.control.record(t0.saturating_sub(self.read_end));
        let r = self.inner.write(command);
        let t1 = now_ns();
        self.phases.write.record(t1 - t0);
        self.write_end.store(t1, Ordering::Relaxed);
        r
    }
    fn ground_truth_wrench(&self) -> Option<[f64; 6]> {
        self.inner.ground_truth_wrench()
    }
    fn robot_fault(&self) -> Option<osif_hal::RobotFault> {
        self.inner.robot_fault()
    }
    fn robot_status(&self) -> Option<osif_hal::RobotStatus> {
        self.inner.robot_status()
    }
    fn recover(&mut self) -> Result<(), osif_hal::HalError> {
        self.inner.recover()
    }
    fn warm(&self) {
        self.inner.warm()
    }
}

/// The daemon's sink (the SPSC ring) timing write end → push done into `publish`. RT-safe.
pub struct PhasedSink {
    pub tx: osif_rt::channels::StateTx,
    pub write_end: Arc<AtomicU64>,
    pub publish: NsHistogram,
}

impl std::fmt::Debug for PhasedSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PhasedSink")
    }
}

impl StateSink for PhasedSink {
    fn publish(&mut self, s: &osif_msgs::StateV3) {
        self.tx.write_from_rt(s);
        let t = now_ns();
        self.publish
            .record(t.saturating_sub(self.write_end.load(Ordering::Relaxed)));
    }
}

/// The benchmarks' histogram of nanosecond samples: the RT loop's histogram type at 10 ns
/// buckets up to 200 µs, then one overflow bucket. Allocates once (setup); `record` is RT-safe.
pub type NsHistogram = BucketHistogram<10, 20_000>;

/// `{p50, p99, max, samples}` of `h` in µs (3 decimals).
pub fn summary_us(h: &NsHistogram) -> serde_json::Value {
    serde_json::json!({
        "p50": round3(h.quantile_ns(0.5) / 1e3),
        "p99": round3(h.quantile_ns(0.99) / 1e3),
        "max": round3(h.max_ns() as f64 / 1e3),
        "samples": h.count(),
    })
}

/// Rounds to 3 decimals (JSON readability).
pub fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The `p`-quantile of sorted samples (nearest rank).
pub fn quantile_sorted(sorted: &[u64], p: f64) -> Option<u64> {
    if sorted.is_empty() {
        return None;
    }
    let i = (((sorted.len() as f64) * p).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted.get(i).copied()
}

/// A busy thread doing arithmetic on `cpu` until `stop` (bounded load: one core, SCHED_OTHER).
/// Returns the iterations done.
pub fn spawn_load(cpu: usize, stop: Arc<AtomicBool>) -> JoinHandle<u64> {
    std::thread::spawn(move || {
        let _ = pin_current_thread(cpu);
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut v = [1.0f64; 64];
        let mut n = 0u64;
        while !stop.load(Ordering::Relaxed) {
            for _ in 0..1000 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let k = (x % 64) as usize;
                v[k] = v[k] * 1.000_000_1 + (x & 0xff) as f64 * 1e-9;
            }
            n += 1;
        }
        std::hint::black_box(&v);
        n
    })
}

/// Now as `YYYY-MM-DDTHH:MM:SSZ` (UTC).
pub fn utc_now_iso() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil from days (H. Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// A unique service prefix for this process and benchmark.
pub fn unique_prefix(what: &str) -> String {
    format!(
        "osif-bench/{}-{}/{what}/",
        std::process::id(),
        now_ns() % 1_000_000
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn ns_histogram_quantiles() {
        let mut h = NsHistogram::new();
        for ns in [15, 25, 35, 45, 1_000_000] {
            h.record(ns);
        }
        assert_eq!(h.count(), 5);
        assert_eq!(h.quantile_ns(0.2), 20.0);
        assert_eq!(h.quantile_ns(0.5), 40.0);
        assert_eq!(h.quantile_ns(1.0), 1_000_000.0);
        assert_eq!(h.max_ns(), 1_000_000);
        let s = summary_us(&h);
        assert_eq!(s["p50"], 0.04);
        assert_eq!(s["max"], 1000.0);
        assert_eq!(s["samples"], 5);
    }

    /// The benches run osifd's own setup on its default config: the RT settings a default
    /// osifd runs with, and a cycle that steps.
    #[test]
    fn the_benches_run_osifds_default_setup() {
        let cfg = daemon_config(None);
        let mut rt = osifd_rt(&cfg, 5, |sim| sim).unwrap();
        let c = rt.config;
        assert_eq!(
            c.pacing,
            osif_rt::LoopPacing::Nanosleep {
                period_ns: 1_000_000,
                spin_ns: 200_000,
                warm: false,
                warm_compute: true
            }
        );
        assert_eq!(c.max_cycles, Some(5));
        assert_eq!(
            (c.settings.cpu, c.settings.priority, c.settings.sched_fifo),
            (None, 80, true)
        );
        assert_eq!(c.settings.realtime, osif_rt::Realtime::Ignore);
        assert_eq!((c.settings.stack_kib, c.settings.timer_slack_ns), (1024, 1));
        let mut events = |_| {};
        for _ in 0..3 {
            rt.cycle.read().unwrap();
            rt.cycle.compute_and_write(0, &mut events);
        }
        assert_eq!(rt.cycle.cycles(), 3);
        assert_eq!(rt.cycle.message().fault_code, 0);
    }

    #[test]
    fn sorted_quantiles() {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(quantile_sorted(&v, 0.5), Some(50));
        assert_eq!(quantile_sorted(&v, 0.99), Some(99));
        assert_eq!(quantile_sorted(&v, 1.0), Some(100));
        assert_eq!(quantile_sorted(&[], 0.5), None);
    }

    #[test]
    fn date_format() {
        let d = utc_now_iso();
        assert_eq!(d.len(), 20);
        assert!(d.starts_with("20"));
        assert!(d.ends_with('Z'));
    }
}

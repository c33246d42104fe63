//! 1 kHz jitter of the real osifd RT cycle beside cyclictest, in one run.
//!
//! `cargo run --release -p osif-bench --bin jitter -- --seconds N [--load] [--clients K] --json OUT.json [--svg OUT.svg]`
//!
//! 1. Optional load (`--load`: a busy arithmetic thread pinned to core 0) and `K` churning
//!    client processes (this binary in `--churn-client` mode: each opens a node and a state
//!    subscriber, drains samples for 50 ms, drops both, 10 times a second). Both run for the
//!    whole measurement, cyclictest included.
//! 2. cyclictest for N/2 s (1 kHz, SCHED_FIFO 80, the RT core, `-m -q -h 20000`).
//! 3. osifd for N s: the cycle osifd builds from its default config on probe-10n
//!    (`osif_daemon::daemon::sim_setup_with`: `Cycle<SimHal>`, `SimPacing::Caller`, the
//!    config's controller and guard) on the config's 1 MiB-stack thread, `setup_current_thread`
//!    (last core, SCHED_FIFO 80, `realtime = "ignore"`), `run_loop` with 1 ms absolute-deadline
//!    nanosleep pacing, states through the daemon's SPSC ring to a publisher thread on
//!    iceoryx2; a probe is started through the command queue before the first cycle (it ends
//!    in a hold).
//! 4. cyclictest for N/2 s again; both cyclictest runs are merged (N s in all, as osifd).
//!
//! `--flood-hz F` (a setpoint flood must not disturb the RT loop) replaces 3 with
//! osifd runs with the daemon's real service thread (`osif_daemon::svc::run` with its iceoryx2
//! ports, SCHED_FIFO `service-priority`) and a probe holding for the whole run, quiet or with a
//! client thread (the lease holder) publishing valid setpoints (f_ref 30 / 31 N alternating,
//! so each applied one rebuilds the SDRE) at F Hz, each followed by a wake notification: N s
//! per condition in `--segments` runs each, alternating quiet, flood, flood, quiet, … so that
//! the host's slow drifts fall on both alike, pooled per condition. The report gives both
//! conditions' wake-up latency and misses side by side and the daemon's setpoint accounting
//! (received / applied / refused); cyclictest runs N s before.

use clap::Parser;
use osif_bench::cyclictest::{self, CyclictestHistogram, CyclictestRun};
use osif_bench::isolate::{self, Isolation};
use osif_bench::osifd_process::Variant;
use osif_bench::rt_run::{self, PublisherLive, round3};
use osif_control::task::TaskParams;
use osif_daemon::config::DaemonConfig;
use osif_rt::RtGranted;
use osif_rt::channels::{
    NonRtEnd, RtCommand, RtCommandKind, RtEvent, RtShared, StateTx, channels, state_channel,
};
use osif_rt::timing::{Histogram, TimingStats};
use osif_sim::SimHal;
use serde_json::{Value, json};
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(about = "1 kHz jitter of the osifd RT cycle beside cyclictest")]
struct Args {
    /// Seconds of osifd (cyclictest runs N/2 s before and N/2 s after).
    #[arg(long, default_value_t = 10)]
    seconds: u64,
    /// Load the other core (core 0) with a busy arithmetic thread.
    #[arg(long)]
    load: bool,
    /// Client processes that subscribe to state and connect/disconnect at 10 Hz.
    #[arg(long, default_value_t = 0)]
    clients: usize,
    /// Write the figures as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write a latency histogram plot (SVG) of both.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Scenario of the simulated Panda.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Setpoint flood mode: quiet and flooded osifd runs with the real service thread
    /// (`svc::run`) and a long probe; in the flooded ones a lease holder publishes valid
    /// setpoints at this rate (each followed by a wake notification); the report compares the
    /// two conditions.
    #[arg(long)]
    flood_hz: Option<f64>,
    /// Flood mode: the N s per condition are split into this many quiet and flooded runs,
    /// alternating (quiet, flood, flood, quiet, …), pooled per condition.
    #[arg(long, default_value_t = 3)]
    segments: u64,
    /// Measure the real osifd process (the `osifd` binary beside this one, or `--osifd-bin`):
    /// each `--variant` and cyclictest take turns for `--rounds` rounds of N/rounds s each,
    /// pooled per row, plus the tight-loop reference (the same cycles back to back).
    #[arg(long)]
    osifd: bool,
    /// The osifd binary for `--osifd`.
    #[arg(long)]
    osifd_bin: Option<PathBuf>,
    /// `--osifd`: a configuration to measure, `NAME` (the defaults) or
    /// `NAME:KEY=VALUE,KEY=VALUE` (`[rt]` keys, TOML values); repeatable.
    #[arg(long)]
    variant: Vec<String>,
    /// `--osifd`: rounds the N s of each row are split into (the rows take turns).
    #[arg(long, default_value_t = 3)]
    rounds: u64,
    /// `--osifd`: also the in-process RT loop (this benchmark's classic mode) as a row.
    #[arg(long)]
    in_process: bool,
    /// `--osifd`: also cyclictest `--laptop` (without its /dev/cpu_dma_latency = 0) as a row.
    #[arg(long)]
    ct_laptop: bool,
    /// The RT core of every row (default: osifd's, the last isolated core or else the last
    /// core this process may use).
    #[arg(long)]
    cpu: Option<usize>,
    /// Keep the RT core for the RT thread for the run, as `isolcpus=` would on a robot PC
    /// (deploy/README.md, section 3): every other task and device interrupt that can leave it
    /// is moved off it, and put back at the end (or at the next start after an interrupted
    /// run). The load and the clients then run on the other cores. Needs root.
    #[arg(long)]
    isolate: bool,
    /// Internal: run as a churning state client on this service prefix.
    #[arg(long, hide = true)]
    churn_client: Option<String>,
    /// What `--isolate` did, for the reports (null without it).
    #[arg(skip)]
    isolation: Value,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::Relaxed);
}

/// `--isolate`: the RT core emptied for the run. The isolation is kept where a signal watcher
/// can put it back before the process dies on Ctrl-C or SIGTERM (a kill -9 leaves the journal,
/// undone at the next `--isolate` start).
fn isolate(args: &mut Args, cpu: usize) -> Result<Arc<Mutex<Option<Isolation>>>, String> {
    let journal = isolate::default_journal();
    let iso = Isolation::apply(cpu, isolate::all_task_ids(), true, &journal)?;
    let s = iso.summary().clone();
    eprintln!(
        "isolated core {cpu}: {} tasks and {} interrupts moved off it; {} tasks bound to it alone, {} that refused and {} interrupts that refused stay; journal {}",
        s.tasks_moved,
        s.irqs_moved,
        s.tasks_pinned,
        s.tasks_stayed,
        s.irqs_stayed,
        journal.display()
    );
    args.isolation = json!(s);
    let shared = Arc::new(Mutex::new(Some(iso)));
    // SAFETY: installing a handler that only stores to an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let watched = shared.clone();
    std::thread::spawn(move || {
        loop {
            std::thread::sleep(Duration::from_millis(50));
            if INTERRUPTED.load(Ordering::Relaxed) {
                if let Some(iso) = watched.lock().ok().and_then(|mut g| g.take()) {
                    eprintln!("interrupted: {} affinities put back", iso.restore());
                }
                std::process::exit(130);
            }
        }
    });
    Ok(shared)
}

fn main() {
    let mut args = Args::parse();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    if let Some(prefix) = &args.churn_client {
        churn_client(prefix);
        return;
    }
    // The RT core is decided before `--isolate` narrows this process's affinity (after it,
    // "the last core this process may use" is another one), and given to every row.
    let cpu = args.cpu.or_else(osif_rt::default_rt_core).unwrap_or(0);
    args.cpu = Some(cpu);
    let isolation = if args.isolate {
        match isolate(&mut args, cpu) {
            Ok(iso) => Some(iso),
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
        }
    } else {
        None
    };
    let result = if args.osifd {
        run_process(&args)
    } else if args.flood_hz.is_some() {
        run_flood(&args)
    } else {
        run(&args)
    };
    if let Some(iso) = isolation.and_then(|m| m.lock().ok().and_then(|mut g| g.take())) {
        eprintln!("isolation ended: {} affinities put back", iso.restore());
    }
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
}

/// Churn mode: until stdin closes, 10 times a second: node + state subscriber, drain for
/// 50 ms (every 2 ms), drop both. Prints `{"connects":..,"samples":..,"errors":..}` at the end.
fn churn_client(prefix: &str) {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = std::io::stdin().lock().read_line(&mut line);
            stop.store(true, Ordering::Relaxed);
        });
    }
    let (mut connects, mut samples, mut errors) = (0u64, 0u64, 0u64);
    let mut tick = Instant::now();
    let name = format!("osif-bench-churn-{}", std::process::id());
    while !stop.load(Ordering::Relaxed) {
        match osif_msgs::ipc::node(&name) {
            Ok(node) => match osif_msgs::ipc::state_subscriber(&node, prefix) {
                Ok(sub) => {
                    connects += 1;
                    let until = Instant::now() + Duration::from_millis(50);
                    while Instant::now() < until && !stop.load(Ordering::Relaxed) {
                        loop {
                            match sub.receive() {
                                Ok(Some(_)) => samples += 1,
                                Ok(None) => break,
                                Err(_) => {
                                    errors += 1;
                                    break;
                                }
                            }
                        }
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
                Err(_) => errors += 1,
            },
            Err(_) => errors += 1,
        }
        tick += Duration::from_millis(100);
        if let Some(d) = tick.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        } else {
            tick = Instant::now();
        }
    }
    println!(
        "{}",
        json!({"connects": connects, "samples": samples, "errors": errors})
    );
}

fn lat_json(min: f64, p50: f64, p99: f64, p999: f64, max: f64) -> Value {
    json!({"min": round3(min), "p50": round3(p50), "p99": round3(p99), "p999": round3(p999), "max": round3(max)})
}

fn osifd_wake(h: &Histogram) -> Value {
    lat_json(
        h.min_us(),
        h.quantile_us(0.5),
        h.quantile_us(0.99),
        h.quantile_us(0.999),
        h.max_us(),
    )
}

fn ct_wake(h: &CyclictestHistogram) -> Value {
    lat_json(
        h.min_us,
        h.quantile_us(0.5),
        h.quantile_us(0.99),
        h.quantile_us(0.999),
        h.max_us,
    )
}

/// The work-per-cycle quantiles, µs.
fn compute_json(c: &Histogram) -> Value {
    json!({
        "p50": round3(c.quantile_us(0.5)),
        "p99": round3(c.quantile_us(0.99)),
        "p999": round3(c.quantile_us(0.999)),
        "max": round3(c.max_us()),
    })
}

/// cyclictest's late wake-ups in osifd's unit: the periods they skipped
/// ([`CyclictestHistogram::periods_skipped`]), and whether that is a lower bound (more than
/// one wake-up beyond its histogram).
fn ct_periods(h: &CyclictestHistogram, period_us: u32) -> (u64, bool) {
    let s = h.periods_skipped(u64::from(period_us));
    (s.periods, s.lower_bound)
}

fn null_wake() -> Value {
    json!({"min": null, "p50": null, "p99": null, "p999": null, "max": null})
}

/// Wake-ups of at least 1 ms in the daemon's histogram (1 µs buckets; the overflow is > 2 ms).
/// The histogram exposes quantiles only: the first sample (in rank) of bucket 1000 or above
/// is found by bisection on the rank.
fn osifd_over_1ms(h: &Histogram) -> u64 {
    let n = h.count();
    if n == 0 || h.max_us() < 1000.0 {
        return 0;
    }
    // The k-th smallest sample (1-based) is >= 1000 µs iff its bucket's upper edge > 1000.
    let late = |k: u64| h.quantile_us((k as f64 - 0.5) / n as f64) > 1000.0;
    let (mut lo, mut hi) = (1u64, n);
    if !late(hi) {
        return 0;
    }
    while lo < hi {
        let mid = (lo + hi) / 2;
        if late(mid) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    n - lo + 1
}

struct Clients {
    children: Vec<Child>,
}

/// Starts `k` churning client processes on `prefix` and gives them time to subscribe.
fn spawn_clients(k: usize, prefix: &str) -> Result<Clients, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut children = Vec::new();
    for _ in 0..k {
        let c = Command::new(&exe)
            .args(["--churn-client", prefix])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("client process: {e}"))?;
        children.push(c);
    }
    if k > 0 {
        eprintln!("clients: {k} processes churning state subscribers at 10 Hz");
        // Let them open their subscribers before the measurement starts.
        std::thread::sleep(Duration::from_millis(300));
    }
    Ok(Clients { children })
}

impl Clients {
    /// Closes their stdin (they stop) and collects their reports.
    fn finish(self) -> Vec<Value> {
        let mut out = Vec::new();
        for mut c in self.children {
            if let Some(mut stdin) = c.stdin.take() {
                let _ = stdin.write_all(b"\n");
            }
            match c.wait_with_output() {
                Ok(o) => out.push(
                    serde_json::from_slice::<Value>(&o.stdout)
                        .unwrap_or_else(|_| json!({"error": format!("exit {}", o.status)})),
                ),
                Err(e) => out.push(json!({"error": e.to_string()})),
            }
        }
        out
    }
}

/// cyclictest at osifd's period and priority (`cfg.rt`) on `cpu`.
fn run_cyclictest(
    cfg: &DaemonConfig,
    label: &str,
    seconds_x1000: u64,
    cpu: usize,
) -> (Option<CyclictestHistogram>, Option<String>) {
    run_cyclictest_with(cfg, label, seconds_x1000, cpu, false)
}

/// [`run_cyclictest`], `laptop`: with `--laptop`.
fn run_cyclictest_with(
    cfg: &DaemonConfig,
    label: &str,
    seconds_x1000: u64,
    cpu: usize,
    laptop: bool,
) -> (Option<CyclictestHistogram>, Option<String>) {
    let run = CyclictestRun {
        loops: seconds_x1000.max(1),
        period_us: u64::from(cfg.rt.period_us),
        priority: i32::from(cfg.rt.priority),
        cpu,
        buckets: cyclictest::BUCKETS,
        laptop,
    };
    if cyclictest::find().is_some() {
        eprintln!(
            "cyclictest ({label}): {:.1} s, cyclictest {}",
            run.loops as f64 / 1000.0,
            run.args().join(" ")
        );
    }
    match run.run() {
        Ok(Some(h)) => {
            eprintln!(
                "  {} wake-ups, p50 {} µs, p99 {} µs, max {} µs",
                h.samples(),
                h.quantile_us(0.5),
                h.quantile_us(0.99),
                h.max_us
            );
            (Some(h), None)
        }
        Ok(None) => {
            eprintln!("{}", cyclictest::NOT_FOUND);
            (None, Some(cyclictest::NOT_FOUND.to_string()))
        }
        Err(e) => {
            eprintln!("cyclictest failed: {e}");
            (None, Some(e))
        }
    }
}

struct OsifdRun {
    timing: TimingStats,
    realtime: bool,
    failures: Vec<String>,
    cpu: Option<usize>,
    cycles: u64,
    states_sent: u64,
    states_dropped: u64,
    events_dropped: u64,
    task_finished_cycle: Option<u64>,
    robot_state: u32,
    faults: Vec<u64>,
}

/// osifd's RT side, started: the RT thread on the simulated Panda (`cfg`, see
/// [`rt_run::daemon_config`]) for `args.seconds`, its states through the daemon's ring to a
/// publisher thread on `prefix`.
struct Osifd {
    non_rt: NonRtEnd,
    shared: Arc<RtShared>,
    live: Arc<PublisherLive>,
    publisher: JoinHandle<Result<rt_run::PublisherReport, String>>,
    granted: RtGranted,
    rt: rt_run::RtJoin<SimHal, StateTx>,
}

/// Starts [`Osifd`]; `before_first_cycle` may queue commands the RT thread applies in cycle 1.
fn start_osifd(
    cfg: &DaemonConfig,
    args: &Args,
    prefix: &str,
    before_first_cycle: impl FnOnce(&mut NonRtEnd),
) -> Result<Osifd, String> {
    let rt_side = rt_run::osifd_rt(cfg, args.seconds * 1000, |sim| sim)?;
    let (mut non_rt, rt_end) = channels();
    let (states, rx) = state_channel(rt_end.shared.clone());
    let shared = rt_end.shared.clone();
    let live = Arc::new(PublisherLive::default());
    let publisher = rt_run::spawn_publisher(
        rx,
        shared.clone(),
        prefix.to_string(),
        1,
        Arc::new(AtomicUsize::new(0)),
        live.clone(),
    )?;
    before_first_cycle(&mut non_rt);
    // The daemon's publish: `StateTx::write_from_rt` into the ring.
    let (granted, rt) = rt_run::spawn_rt(rt_side, rt_end, states)?;
    Ok(Osifd {
        non_rt,
        shared,
        live,
        publisher,
        granted,
        rt,
    })
}

fn run_osifd(cfg: &DaemonConfig, args: &Args, prefix: &str) -> Result<OsifdRun, String> {
    let Osifd {
        mut non_rt,
        shared,
        live,
        publisher,
        granted,
        rt,
    } = start_osifd(cfg, args, prefix, |non_rt| {
        // The probe, queued before the first cycle: the RT thread applies it in cycle 1.
        assert!(non_rt.write_from_non_rt(RtCommand {
            id: 1,
            kind: RtCommandKind::StartTask(TaskParams::probe()),
        }));
    })?;
    let max_cycles = args.seconds * 1000;
    let realtime = granted.sched_fifo;
    if granted.failures.is_empty() {
        eprintln!(
            "osifd: {} s on core {:?}, SCHED_FIFO {} (real time granted)",
            args.seconds, granted.cpu, cfg.rt.priority
        );
    } else {
        eprintln!(
            "osifd: {} s on core {:?}; real time NOT fully granted, running best-effort (realtime: {}): {}",
            args.seconds,
            granted.cpu,
            realtime,
            granted.failures.join("; ")
        );
    }
    let mut task_finished_cycle = None;
    let mut faults = Vec::new();
    let mut last_progress = Instant::now();
    let start = Instant::now();
    loop {
        while let Some(e) = non_rt.event_from_rt() {
            match e {
                RtEvent::TaskFinished { cycle, .. } => task_finished_cycle = Some(cycle),
                RtEvent::Fault { cycle, code } => {
                    eprintln!("  fault {code} at cycle {cycle}");
                    faults.push(cycle);
                }
                _ => {}
            }
        }
        while non_rt.ack_from_rt().is_some() {}
        if shared.stopped.load(Ordering::Acquire) {
            break;
        }
        if last_progress.elapsed() >= Duration::from_secs(3) {
            last_progress = Instant::now();
            eprintln!(
                "  osifd {:5.1} s: {} / {} cycles, missed {}, worst wake {:.0} µs, robot state {}",
                start.elapsed().as_secs_f64(),
                live.last_cycles.load(Ordering::Relaxed),
                max_cycles,
                live.missed_deadlines.load(Ordering::Relaxed),
                live.max_wake_ns.load(Ordering::Relaxed) as f64 / 1e3,
                shared.robot_state_from_non_rt()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = rt
        .join()
        .map_err(|_| "the RT thread panicked")?
        .ok_or("the RT thread did not run")?;
    let report = publisher
        .join()
        .map_err(|_| "the publisher thread panicked")??;
    while let Some(e) = non_rt.event_from_rt() {
        if let RtEvent::TaskFinished { cycle, .. } = e {
            task_finished_cycle = Some(cycle);
        }
    }
    Ok(OsifdRun {
        timing: out.cycle.timing.clone(),
        realtime,
        failures: granted.failures.clone(),
        cpu: granted.cpu,
        cycles: out.cycle.cycles(),
        states_sent: report.sent,
        states_dropped: shared.states_dropped.load(Ordering::Relaxed),
        events_dropped: shared.events_dropped.load(Ordering::Relaxed),
        task_finished_cycle,
        robot_state: out.cycle.robot_state().code() as u32,
        faults,
    })
}

fn ratio(a: f64, b: Option<f64>) -> Value {
    match b {
        Some(b) if b > 0.0 => json!(round3(a / b)),
        _ => Value::Null,
    }
}

fn run(args: &Args) -> Result<(), String> {
    if args.seconds == 0 {
        return Err("--seconds must be at least 1".into());
    }
    let date = rt_run::utc_now_iso();
    let prefix = rt_run::unique_prefix("jitter");
    let cpu = args.cpu.unwrap_or(0);
    let mut cfg = rt_run::daemon_config(args.scenario.as_deref());
    cfg.rt.cpu = Some(cpu);
    let load_stop = Arc::new(AtomicBool::new(false));
    let load = args.load.then(|| {
        eprintln!("load: a busy arithmetic thread on core 0");
        rt_run::spawn_load(0, load_stop.clone())
    });
    let clients = spawn_clients(args.clients, &prefix)?;
    let half = args.seconds * 500;
    let (before, before_err) = run_cyclictest(&cfg, "before", half, cpu);
    let osifd = run_osifd(&cfg, args, &prefix);
    let (after, after_err) = if osifd.is_ok() {
        run_cyclictest(&cfg, "after", half, cpu)
    } else {
        (None, None)
    };
    load_stop.store(true, Ordering::Relaxed);
    let load_iterations = load.map(|h| h.join().unwrap_or(0));
    let client_reports = clients.finish();
    let o = osifd?;

    let ct = match (&before, &after) {
        (Some(b), Some(a)) => Some(b.merge(a)),
        (Some(b), None) => Some(b.clone()),
        (None, Some(a)) => Some(a.clone()),
        (None, None) => None,
    };
    let w = &o.timing.wake;
    let c = &o.timing.compute;
    let ct_q = |p: f64| ct.as_ref().map(|h| h.quantile_us(p));
    let report = json!({
        "schema": "osif-jitter/1",
        "isolation": args.isolation,
        "date": date,
        "seconds": args.seconds,
        "realtime": o.realtime,
        "realtime_failures": o.failures,
        "load": args.load,
        "clients": args.clients,
        "cpu": o.cpu,
        "priority": cfg.rt.priority,
        "period_us": cfg.rt.period_us,
        "osifd": {
            "cycles": o.cycles,
            "wake_latency_us": osifd_wake(w),
            "wake_mean_us": round3(w.mean_us()),
            "wake_over_1ms": osifd_over_1ms(w),
            "compute_us": compute_json(c),
            "missed_deadlines": o.timing.missed_deadlines,
            "longest_miss_run": o.timing.longest_miss_run,
            "worst_success_rate_100": o.timing.worst_success_rate_100,
            "states_published": o.states_sent,
            "states_dropped": o.states_dropped,
            "events_dropped": o.events_dropped,
            "probe_finished_cycle": o.task_finished_cycle,
            "robot_state_at_end": o.robot_state,
            "faults": o.faults.len(),
        },
        "cyclictest": {
            "available": ct.is_some(),
            "error": before_err.or(after_err),
            "samples": ct.as_ref().map(CyclictestHistogram::samples),
            "wake_latency_us": ct.as_ref().map_or_else(null_wake, ct_wake),
            "wake_mean_us": ct.as_ref().map(|h| round3(h.avg_us)),
            "over_1ms": ct.as_ref().map(|h| h.at_least_us(1000)),
            "periods_skipped": ct.as_ref().map(|h| ct_periods(h, cfg.rt.period_us).0),
            "periods_skipped_lower_bound": ct.as_ref().map(|h| ct_periods(h, cfg.rt.period_us).1),
            "before_max_us": before.as_ref().map(|h| h.max_us),
            "after_max_us": after.as_ref().map(|h| h.max_us),
        },
        "ratio_p50": ratio(w.quantile_us(0.5), ct_q(0.5)),
        "ratio_p99": ratio(w.quantile_us(0.99), ct_q(0.99)),
        "ratio_p999": ratio(w.quantile_us(0.999), ct_q(0.999)),
        "load_iterations": load_iterations,
        "client_reports": client_reports,
    });
    print_report(&report);
    write_json(args.json.as_deref(), &report)?;
    if let Some(path) = &args.svg {
        plot(path, w, ct.as_ref()).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// `null` as "-", numbers as they are.
fn cell(v: &Value) -> String {
    match v {
        Value::Null => "-".to_string(),
        other => other.to_string(),
    }
}

/// One row of the wake-up latency table: min, p50, p99, p99.9, max (µs).
fn wake_row(name: &str, w: &Value) -> String {
    format!(
        "  {name:<18} {:>8} {:>8} {:>8} {:>8} {:>8}",
        cell(&w["min"]),
        cell(&w["p50"]),
        cell(&w["p99"]),
        cell(&w["p999"]),
        cell(&w["max"])
    )
}

fn print_report(r: &Value) {
    println!(
        "jitter, {} s at 1 kHz on core {}, load {}, clients {}, realtime {}{}",
        r["seconds"],
        cell(&r["cpu"]),
        r["load"],
        r["clients"],
        r["realtime"],
        if r["realtime"] == json!(true) {
            ""
        } else {
            " (SCHED_FIFO not granted: best-effort scheduling)"
        }
    );
    println!("wake-up latency, µs      min      p50      p99    p99.9      max");
    for (name, key) in [("osifd", "osifd"), ("cyclictest", "cyclictest")] {
        println!("{}", wake_row(name, &r[key]["wake_latency_us"]));
    }
    println!(
        "  ratio osifd/cyclictest  p50 {}  p99 {}  p99.9 {}",
        cell(&r["ratio_p50"]),
        cell(&r["ratio_p99"]),
        cell(&r["ratio_p999"])
    );
    let o = &r["osifd"];
    println!(
        "osifd compute per cycle, µs: p50 {}  p99.9 {}  max {}",
        cell(&o["compute_us"]["p50"]),
        cell(&o["compute_us"]["p999"]),
        cell(&o["compute_us"]["max"])
    );
    println!(
        "late wake-ups (> 1 ms, events): osifd {}  cyclictest {}",
        cell(&o["wake_over_1ms"]),
        cell(&r["cyclictest"]["over_1ms"])
    );
    println!(
        "periods missed: osifd {} (missed deadlines)  cyclictest {}{} (skipped by its late wake-ups)",
        cell(&o["missed_deadlines"]),
        if r["cyclictest"]["periods_skipped_lower_bound"] == json!(true) {
            "≥ "
        } else {
            ""
        },
        cell(&r["cyclictest"]["periods_skipped"])
    );
    println!(
        "osifd longest miss run {}  worst success rate /100 cycles {}",
        o["longest_miss_run"], o["worst_success_rate_100"],
    );
    println!(
        "(osifd histograms: 1 µs buckets to 2 ms, quantiles at the bucket's upper edge; cyclictest read the same way; compare events with events, periods with periods)"
    );
}

fn plot(
    path: &std::path::Path,
    w: &Histogram,
    ct: Option<&CyclictestHistogram>,
) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    // Log-spaced bins from 1 µs to the larger maximum; fraction of wake-ups per bin (log y).
    let max = w.max_us().max(ct.map_or(0.0, |h| h.max_us)).max(10.0);
    let edges: Vec<f64> = (0..=60)
        .map(|i| 10f64.powf(max.log10() * f64::from(i) / 60.0))
        .collect();
    // Counts per bin from a quantile function (both histograms are 1 µs resolution).
    let bins = |cdf: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
        edges
            .windows(2)
            .map(|e| ((e[0] * e[1]).sqrt(), (cdf(e[1]) - cdf(e[0])).max(0.0)))
            .filter(|(_, f)| *f > 0.0)
            .collect()
    };
    // CDF by bisection over the quantile function.
    let cdf_of = |q: &dyn Fn(f64) -> f64, x: f64| -> f64 {
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if q(mid) <= x {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    let osif_q = |p: f64| w.quantile_us(p);
    let osif = bins(&|x| cdf_of(&osif_q, x));
    let ct_pts = ct.map(|h| {
        let q = |p: f64| h.quantile_us(p);
        bins(&|x| cdf_of(&q, x))
    });
    let root = SVGBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "wake-up latency at 1 kHz: osifd vs cyclictest",
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((1f64..max * 1.2).log_scale(), (1e-6f64..1.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("latency, µs (log)")
        .y_desc("fraction of wake-ups per bin")
        .draw()?;
    chart
        .draw_series(LineSeries::new(osif, &RED))?
        .label("osifd")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    if let Some(pts) = ct_pts {
        chart
            .draw_series(LineSeries::new(pts, &BLUE))?
            .label("cyclictest")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    root.present()?;
    Ok(())
}

/// The client id of the flood's lease holder.
const FLOOD_CLIENT: u64 = 0xF100D;

/// A probe that holds for longer than any run (setpoints need a running task).
fn long_probe() -> osif_msgs::TaskParamsV2 {
    osif_msgs::TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 60.0,
        max_travel_m: 0.3,
        timeout_s: 600.0,
        depth_m: 0.0,
        ..osif_msgs::TaskParamsV2::base_down()
    }
}

/// One osifd run of the flood comparison.
struct FloodRun {
    timing: TimingStats,
    realtime: bool,
    cycles: u64,
    robot_state: u32,
    fault: u32,
    setpoints_sent: u64,
    counts: osif_rt::channels::SetpointCounts,
    states_dropped: u64,
    /// Runs pooled into this one.
    runs: u32,
}

/// The service thread of `osifd`: takes the lease, starts the probe, then runs `svc::run`.
fn flood_service(
    non_rt: NonRtEnd,
    prefix: String,
    token_tx: std::sync::mpsc::Sender<Result<u64, String>>,
    stop: Arc<AtomicBool>,
) {
    use osif_daemon::svc::{Ports, Service, SvcSettings};
    use osif_msgs::{CommandKind, CommandV2};
    let fail = |e: String| {
        let _ = token_tx.send(Err(e));
    };
    let ports = match Ports::open("osif-bench-jitter", &prefix) {
        Ok(p) => p,
        Err(e) => return fail(format!("service ports: {e}")),
    };
    if let Err(e) = osif_rt::set_service_thread_priority(
        osif_daemon::config::RtConfig::default().service_priority(),
    ) {
        eprintln!("warning: {e}");
    }
    let mut svc = Service::new(
        SvcSettings {
            prefix: prefix.clone(),
            node_name: "osif-bench-jitter".into(),
            // The flood client does not renew: the lease outlives the run.
            lease_timeout: Duration::from_secs(3600),
            state_event_hz: 0.0,
            task_limits: osif_control::task::TaskLimits::default(),
            ack_timeout: Duration::from_secs(5),
            moves: None,
        },
        non_rt,
        1,
    );
    let lease = svc.handle(&CommandV2::new(
        CommandKind::AcquireLease,
        FLOOD_CLIENT,
        0,
        1,
    ));
    if !lease.accepted {
        return fail(format!("lease refused (reason {})", lease.reason));
    }
    let token = lease.lease_token;
    let start = svc.handle(
        &CommandV2::new(CommandKind::StartProbe, FLOOD_CLIENT, token, 2).with_params(long_probe()),
    );
    if !start.accepted {
        return fail(format!("probe refused (reason {})", start.reason));
    }
    let _ = token_tx.send(Ok(token));
    if let Err(e) = osif_daemon::svc::run(svc, ports, stop) {
        eprintln!("service thread: {e}");
    }
}

/// The flood: valid setpoints at `hz` (absolute schedule; a late thread catches up in a
/// burst, so the average rate is exact), each followed by a wake notification. Returns the
/// number sent.
fn flood_client(prefix: &str, token: u64, hz: f64, stop: &AtomicBool) -> Result<u64, String> {
    let node = osif_msgs::ipc::node("osif-bench-flood").map_err(|e| e.to_string())?;
    let publisher = osif_msgs::ipc::setpoint_publisher(&node, prefix).map_err(|e| e.to_string())?;
    let notifier = osif_msgs::ipc::wake_notifier(&node, prefix).map_err(|e| e.to_string())?;
    let period = Duration::from_secs_f64(1.0 / hz);
    let start = Instant::now();
    let mut sent = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let due = (start.elapsed().as_secs_f64() * hz) as u64;
        while sent < due {
            sent += 1;
            let f_ref = if sent.is_multiple_of(2) { 30.0 } else { 31.0 };
            let sample = publisher
                .loan_uninit()
                .map_err(|e| format!("setpoint loan: {e:?}"))?
                .write_payload(osif_msgs::SetpointV1::new(
                    token,
                    sent,
                    Some(10.0),
                    Some(f_ref),
                ));
            sample.send().map_err(|e| format!("setpoint send: {e:?}"))?;
            notifier
                .notify()
                .map_err(|e| format!("wake notify: {e:?}"))?;
        }
        std::thread::sleep(period);
    }
    Ok(sent)
}

fn run_flood_once(
    cfg: &DaemonConfig,
    args: &Args,
    prefix: &str,
    hz: Option<f64>,
) -> Result<FloodRun, String> {
    let Osifd {
        non_rt,
        shared,
        live,
        publisher,
        granted,
        rt,
    } = start_osifd(cfg, args, prefix, |_| {})?;
    let stop = Arc::new(AtomicBool::new(false));
    let (token_tx, token_rx) = std::sync::mpsc::channel();
    let svc = {
        let (prefix, stop) = (prefix.to_string(), stop.clone());
        std::thread::Builder::new()
            .name("osif-svc".into())
            .spawn(move || flood_service(non_rt, prefix, token_tx, stop))
            .map_err(|e| e.to_string())?
    };
    let token = token_rx
        .recv_timeout(Duration::from_secs(20))
        .map_err(|_| "the service thread did not start".to_string())??;
    let flood_stop = Arc::new(AtomicBool::new(false));
    let flood = hz.map(|hz| {
        let (prefix, stop) = (prefix.to_string(), flood_stop.clone());
        std::thread::spawn(move || flood_client(&prefix, token, hz, &stop))
    });
    eprintln!(
        "osifd {}: {} s on core {:?}, realtime {}",
        hz.map_or("quiet".to_string(), |hz| format!(
            "with a {hz} Hz setpoint flood"
        )),
        args.seconds,
        granted.cpu,
        granted.sched_fifo
    );
    let start = Instant::now();
    let mut last_progress = Instant::now();
    while !shared.stopped.load(Ordering::Acquire) {
        if last_progress.elapsed() >= Duration::from_secs(3) {
            last_progress = Instant::now();
            let c = shared.setpoints.counts();
            eprintln!(
                "  {:5.1} s: {} cycles, missed {}, worst wake {:.0} µs, setpoints received {} applied {} refused {}",
                start.elapsed().as_secs_f64(),
                live.last_cycles.load(Ordering::Relaxed),
                live.missed_deadlines.load(Ordering::Relaxed),
                live.max_wake_ns.load(Ordering::Relaxed) as f64 / 1e3,
                c.received,
                c.applied,
                c.refused
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    flood_stop.store(true, Ordering::Relaxed);
    let setpoints_sent = match flood {
        Some(h) => h.join().map_err(|_| "the flood thread panicked")??,
        None => 0,
    };
    stop.store(true, Ordering::Relaxed);
    svc.join().map_err(|_| "the service thread panicked")?;
    let out = rt
        .join()
        .map_err(|_| "the RT thread panicked")?
        .ok_or("the RT thread did not run")?;
    publisher
        .join()
        .map_err(|_| "the publisher thread panicked")??;
    Ok(FloodRun {
        timing: out.cycle.timing.clone(),
        realtime: granted.sched_fifo,
        cycles: out.cycle.cycles(),
        robot_state: out.cycle.robot_state().code() as u32,
        fault: out.cycle.message().fault_code,
        setpoints_sent,
        counts: shared.setpoints.counts(),
        states_dropped: shared.states_dropped.load(Ordering::Relaxed),
        runs: 1,
    })
}

impl FloodRun {
    /// Pools another run of the same condition: histograms and counters add, the longest run
    /// and the worst end state are kept.
    fn merge(&mut self, o: &FloodRun) {
        self.timing.wake.merge(&o.timing.wake);
        self.timing.compute.merge(&o.timing.compute);
        self.timing.missed_deadlines += o.timing.missed_deadlines;
        self.timing.longest_miss_run = self.timing.longest_miss_run.max(o.timing.longest_miss_run);
        self.realtime &= o.realtime;
        self.cycles += o.cycles;
        self.robot_state = self.robot_state.max(o.robot_state);
        self.fault = self.fault.max(o.fault);
        self.setpoints_sent += o.setpoints_sent;
        self.counts.received = self.counts.received.wrapping_add(o.counts.received);
        self.counts.applied = self.counts.applied.wrapping_add(o.counts.applied);
        self.counts.refused = self.counts.refused.wrapping_add(o.counts.refused);
        self.states_dropped += o.states_dropped;
        self.runs += 1;
    }
}

fn flood_json(r: &FloodRun) -> Value {
    let w = &r.timing.wake;
    let c = &r.timing.compute;
    json!({
        "runs": r.runs,
        "cycles": r.cycles,
        "realtime": r.realtime,
        "wake_latency_us": osifd_wake(w),
        "wake_mean_us": round3(w.mean_us()),
        "wake_over_1ms": osifd_over_1ms(w),
        "compute_us": compute_json(c),
        "missed_deadlines": r.timing.missed_deadlines,
        "longest_miss_run": r.timing.longest_miss_run,
        "robot_state_at_end": r.robot_state,
        "fault_code": r.fault,
        "states_dropped": r.states_dropped,
        "setpoints": {
            "sent": r.setpoints_sent,
            "received": r.counts.received,
            "applied": r.counts.applied,
            "refused": r.counts.refused,
        },
    })
}

fn run_flood(args: &Args) -> Result<(), String> {
    let hz = args.flood_hz.unwrap_or(0.0);
    if !(hz.is_finite() && hz > 0.0 && hz <= 1e6) {
        return Err("--flood-hz must be in (0, 1e6]".into());
    }
    if args.seconds == 0 {
        return Err("--seconds must be at least 1".into());
    }
    let date = rt_run::utc_now_iso();
    let cpu = args.cpu.unwrap_or(0);
    let mut cfg = rt_run::daemon_config(args.scenario.as_deref());
    cfg.rt.cpu = Some(cpu);
    let load_stop = Arc::new(AtomicBool::new(false));
    let load = args.load.then(|| {
        eprintln!("load: a busy arithmetic thread on core 0");
        rt_run::spawn_load(0, load_stop.clone())
    });
    let (ct, ct_err) = run_cyclictest(&cfg, "before", args.seconds * 1000, cpu);
    let segments = args.segments.clamp(1, args.seconds.max(1));
    let seg_args = Args {
        seconds: (args.seconds / segments).max(1),
        scenario: args.scenario.clone(),
        ..Args::parse_from(["jitter"])
    };
    let mut quiet: Option<FloodRun> = None;
    let mut flooded: Option<FloodRun> = None;
    let mut failure = None;
    for i in 0..2 * segments {
        // Q F F Q Q F …: pair j is (Q, F) for even j, (F, Q) for odd j.
        let flood = (i % 2 == 1) != (i / 2 % 2 == 1);
        let r = run_flood_once(
            &cfg,
            &seg_args,
            &rt_run::unique_prefix(if flood { "flood-f" } else { "flood-q" }),
            flood.then_some(hz),
        );
        match r {
            Ok(r) => {
                let pool = if flood { &mut flooded } else { &mut quiet };
                match pool {
                    Some(p) => p.merge(&r),
                    None => *pool = Some(r),
                }
            }
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    load_stop.store(true, Ordering::Relaxed);
    let _ = load.map(|h| h.join());
    if let Some(e) = failure {
        return Err(e);
    }
    let (quiet, flooded) = (
        quiet.ok_or("no quiet run")?,
        flooded.ok_or("no flooded run")?,
    );
    let q = |r: &FloodRun, p: f64| r.timing.wake.quantile_us(p);
    let report = json!({
        "schema": "osif-jitter-flood/1",
        "isolation": args.isolation,
        "date": date,
        "seconds": args.seconds,
        "load": args.load,
        "flood_hz": hz,
        "segments": segments,
        "cpu": cpu,
        "quiet": flood_json(&quiet),
        "flooded": flood_json(&flooded),
        "ratio_flooded_quiet_p50": ratio(q(&flooded, 0.5), Some(q(&quiet, 0.5))),
        "ratio_flooded_quiet_p99": ratio(q(&flooded, 0.99), Some(q(&quiet, 0.99))),
        "ratio_flooded_quiet_p999": ratio(q(&flooded, 0.999), Some(q(&quiet, 0.999))),
        "cyclictest": {
            "error": ct_err,
            "wake_latency_us": ct.as_ref().map_or_else(null_wake, ct_wake),
            "over_1ms": ct.as_ref().map(|h| h.at_least_us(1000)),
            "periods_skipped": ct.as_ref().map(|h| ct_periods(h, cfg.rt.period_us).0),
            "periods_skipped_lower_bound": ct.as_ref().map(|h| ct_periods(h, cfg.rt.period_us).1),
        },
    });
    println!(
        "setpoint flood {hz} Hz vs quiet, {} s each ({segments} alternating runs) at 1 kHz on core {cpu}, load {}",
        args.seconds, args.load
    );
    println!("wake-up latency, µs      min      p50      p99    p99.9      max   missed");
    for (name, key) in [("osifd quiet", "quiet"), ("osifd flooded", "flooded")] {
        let row = wake_row(name, &report[key]["wake_latency_us"]);
        println!("{row} {:>8}", report[key]["missed_deadlines"]);
    }
    println!(
        "{}",
        wake_row("cyclictest", &report["cyclictest"]["wake_latency_us"])
    );
    println!(
        "  ratio flooded/quiet  p50 {}  p99 {}  p99.9 {}",
        cell(&report["ratio_flooded_quiet_p50"]),
        cell(&report["ratio_flooded_quiet_p99"]),
        cell(&report["ratio_flooded_quiet_p999"])
    );
    let s = &report["flooded"]["setpoints"];
    println!(
        "setpoints: sent {}  received {}  applied {}  refused {}  (applied ≤ 1 per cycle: {} cycles)",
        s["sent"], s["received"], s["applied"], s["refused"], report["flooded"]["cycles"]
    );
    write_json(args.json.as_deref(), &report)?;
    Ok(())
}

/// One row of the `--osifd` comparison.
enum Row {
    Cyclictest { laptop: bool },
    Osifd(Variant),
    InProcess,
    Tight,
}

impl Row {
    fn name(&self) -> String {
        match self {
            Row::Cyclictest { laptop: false } => "cyclictest".into(),
            Row::Cyclictest { laptop: true } => "cyclictest --laptop".into(),
            Row::Osifd(v) => format!("osifd {}", v.name),
            Row::InProcess => "in-process loop".into(),
            Row::Tight => "tight loop".into(),
        }
    }
}

/// A row's pooled runs.
#[derive(Default)]
struct Pooled {
    timing: Option<TimingStats>,
    ct: Option<CyclictestHistogram>,
    runs: u32,
    start_s: Vec<f64>,
    error: Option<String>,
    phases: Option<rt_run::Phases>,
}

impl Pooled {
    fn add_timing(&mut self, t: TimingStats) {
        self.runs += 1;
        match &mut self.timing {
            None => self.timing = Some(t),
            Some(p) => {
                p.wake.merge(&t.wake);
                p.compute.merge(&t.compute);
                p.spin_wake.merge(&t.spin_wake);
                p.missed_deadlines += t.missed_deadlines;
                p.longest_miss_run = p.longest_miss_run.max(t.longest_miss_run);
                p.worst_success_rate_100 = p.worst_success_rate_100.min(t.worst_success_rate_100);
            }
        }
    }

    fn add_phases(&mut self, p: rt_run::Phases) {
        match &mut self.phases {
            None => self.phases = Some(p),
            Some(q) => {
                q.read.merge(&p.read);
                q.control.merge(&p.control);
                q.write.merge(&p.write);
                q.publish.merge(&p.publish);
            }
        }
    }

    fn add_ct(&mut self, h: CyclictestHistogram) {
        self.runs += 1;
        self.ct = Some(match &self.ct {
            None => h,
            Some(p) => p.merge(&h),
        });
    }
}

/// The in-process loop (`tight = false`: osifd's cycle and RT thread, nanosleep pacing, the
/// publisher thread on iceoryx2, as the classic mode) or the tight-loop reference (`tight`:
/// the same cycle back to back, lockstep at speed 0, no sleep, normal scheduling, the ring
/// drained here) for `cycles` cycles from osifd's setup, the probe queued before cycle 1; the
/// HAL and the sink time the phases of each cycle ([`rt_run::PhasedHal`]).
fn run_phased(
    cfg: &DaemonConfig,
    cycles: u64,
    tight: bool,
    prefix: &str,
) -> Result<(TimingStats, rt_run::Phases), String> {
    let mut cfg = cfg.clone();
    if tight {
        cfg.rt.clock = osif_daemon::config::ClockKind::Lockstep;
    }
    let speed = if tight { 0.0 } else { 1.0 };
    let setup = osif_daemon::daemon::sim_setup_with(&cfg, speed, rt_run::PhasedHal::new)
        .map_err(|e| e.to_string())?;
    let config = osif_daemon::daemon::rt_thread_config(&cfg, setup.pacing, Some(cycles));
    let (mut non_rt, rt_end) = channels();
    let (tx, mut rx) = state_channel(rt_end.shared.clone());
    let shared = rt_end.shared.clone();
    if !non_rt.write_from_non_rt(RtCommand {
        id: 1,
        kind: RtCommandKind::StartTask(TaskParams::probe()),
    }) {
        return Err("the command queue refused the probe".into());
    }
    let sink = rt_run::PhasedSink {
        tx,
        write_end: setup.cycle.hal.write_end.clone(),
        publish: rt_run::NsHistogram::new(),
    };
    let cycle = setup.cycle;
    let (_, rt) = osif_rt::thread::spawn_rt_thread(move || Ok(cycle), rt_end, sink, config, |o| o)
        .map_err(|e| e.to_string())?;
    if tight {
        osif_rt::thread::drain_states(&mut rx, &shared, |_| {});
    } else {
        let publisher = rt_run::spawn_publisher(
            rx,
            shared.clone(),
            prefix.to_string(),
            1,
            Arc::new(AtomicUsize::new(0)),
            Arc::new(PublisherLive::default()),
        )?;
        while !shared.stopped.load(Ordering::Acquire) {
            while non_rt.event_from_rt().is_some() {}
            std::thread::sleep(Duration::from_millis(20));
        }
        publisher
            .join()
            .map_err(|_| "the publisher thread panicked")??;
    }
    while non_rt.event_from_rt().is_some() {}
    let out = rt
        .join()
        .map_err(|_| "the RT thread panicked")?
        .ok_or("the RT thread did not run")?;
    let mut phases = out.cycle.hal.phases.clone();
    phases.publish = out.sink.publish.clone();
    Ok((out.cycle.timing.clone(), phases))
}

fn phases_json(p: &rt_run::Phases) -> Value {
    json!({
        "read": rt_run::summary_us(&p.read),
        "control": rt_run::summary_us(&p.control),
        "write": rt_run::summary_us(&p.write),
        "publish": rt_run::summary_us(&p.publish),
    })
}

fn timing_json(t: &TimingStats) -> Value {
    json!({
        "wake_latency_us": osifd_wake(&t.wake),
        "wake_mean_us": round3(t.wake.mean_us()),
        "wake_over_1ms": osifd_over_1ms(&t.wake),
        "compute_us": compute_json(&t.compute),
        "missed_deadlines": t.missed_deadlines,
        "longest_miss_run": t.longest_miss_run,
        "worst_success_rate_100": t.worst_success_rate_100,
        "spin_wake_us": (t.spin_wake.count() > 0).then(|| osifd_wake(&t.spin_wake)),
        "cycles": t.compute.count(),
    })
}

fn run_process(args: &Args) -> Result<(), String> {
    use osif_bench::osifd_process::{Variant, find_osifd, run_osifd_process};
    if args.seconds == 0 || args.rounds == 0 {
        return Err("--seconds and --rounds must be at least 1".into());
    }
    let exe = args.osifd_bin.clone().or_else(find_osifd).ok_or(
        "osifd not found beside this binary: cargo build --release -p osif-daemon, or --osifd-bin",
    )?;
    let mut rows = vec![Row::Cyclictest { laptop: false }];
    if args.ct_laptop {
        rows.push(Row::Cyclictest { laptop: true });
    }
    // Every osifd on the rows' core (its own default would be another after `--isolate`).
    let core = args.cpu.unwrap_or(0).to_string();
    if args.variant.is_empty() {
        rows.push(Row::Osifd(
            Variant::parse("default")?.with_default("cpu", &core),
        ));
    }
    for v in &args.variant {
        rows.push(Row::Osifd(Variant::parse(v)?.with_default("cpu", &core)));
    }
    if args.in_process {
        rows.push(Row::InProcess);
    }
    rows.push(Row::Tight);
    let date = rt_run::utc_now_iso();
    let cpu = args.cpu.unwrap_or(0);
    let mut cfg = rt_run::daemon_config(args.scenario.as_deref());
    cfg.rt.cpu = Some(cpu);
    let cycles = (args.seconds * 1000 / args.rounds).max(1);
    let dir = std::env::temp_dir();
    let load_stop = Arc::new(AtomicBool::new(false));
    let load = args.load.then(|| {
        eprintln!("load: a busy arithmetic thread on core 0");
        rt_run::spawn_load(0, load_stop.clone())
    });
    // The churning clients subscribe to every osifd run's prefix in turn: one prefix per run
    // would leave them on a dead service, so every run uses the same one.
    let prefix = rt_run::unique_prefix("jitter-osifd");
    let clients = spawn_clients(args.clients, &prefix)?;
    eprintln!(
        "{} rows x {} rounds of {} cycles, osifd {}",
        rows.len(),
        args.rounds,
        cycles,
        exe.display()
    );
    let mut pools: Vec<Pooled> = rows.iter().map(|_| Pooled::default()).collect();
    for round in 0..args.rounds {
        for j in 0..rows.len() {
            // The rows take turns, each round starting one further, so that slow drifts of
            // the machine fall on all of them alike.
            let i = (j + round as usize) % rows.len();
            let (row, pool) = (&rows[i], &mut pools[i]);
            eprintln!("round {}/{}: {}", round + 1, args.rounds, row.name());
            match row {
                Row::Cyclictest { laptop } => {
                    match run_cyclictest_with(&cfg, &row.name(), cycles, cpu, *laptop) {
                        (Some(h), _) => pool.add_ct(h),
                        (None, e) => pool.error = e,
                    }
                }
                Row::Osifd(v) => {
                    match run_osifd_process(
                        &exe,
                        v,
                        args.scenario.as_deref(),
                        cycles,
                        &prefix,
                        &dir,
                        cpu,
                    ) {
                        Ok(r) => {
                            eprintln!(
                                "  wake p50 {} µs, p99 {} µs, compute p50 {} µs, missed {}",
                                r.timing.wake.quantile_us(0.5),
                                r.timing.wake.quantile_us(0.99),
                                r.timing.compute.quantile_us(0.5),
                                r.timing.missed_deadlines
                            );
                            pool.start_s.push(r.start_s);
                            pool.add_timing(r.timing);
                        }
                        Err(e) => {
                            eprintln!("  failed: {e}");
                            pool.error = Some(e);
                        }
                    }
                }
                Row::InProcess | Row::Tight => {
                    let tight = matches!(row, Row::Tight);
                    match run_phased(&cfg, cycles, tight, &rt_run::unique_prefix("jitter-inproc")) {
                        Ok((t, p)) => {
                            pool.add_timing(t);
                            pool.add_phases(p);
                        }
                        Err(e) => pool.error = Some(e),
                    }
                }
            }
        }
    }
    load_stop.store(true, Ordering::Relaxed);
    let load_iterations = load.map(|h| h.join().unwrap_or(0));
    let client_reports = clients.finish();
    let ct = pools[0].ct.clone();
    let ct_q = |p: f64| ct.as_ref().map(|h| h.quantile_us(p));
    let tight_p50 = rows
        .iter()
        .zip(&pools)
        .find(|(r, _)| matches!(r, Row::Tight))
        .and_then(|(_, p)| p.timing.as_ref())
        .map(|t| t.compute.quantile_us(0.5));
    let mut out_rows = Vec::new();
    for (row, pool) in rows.iter().zip(&pools) {
        let mut v = json!({"name": row.name(), "runs": pool.runs, "error": pool.error});
        match row {
            Row::Osifd(var) => v["rt"] = json!(var.describe()),
            Row::Cyclictest { laptop } => v["laptop"] = json!(laptop),
            _ => {}
        }
        if let Some(h) = &pool.ct {
            v["wake_latency_us"] = ct_wake(h);
            v["wake_mean_us"] = json!(round3(h.avg_us));
            v["wake_over_1ms"] = json!(h.at_least_us(1000));
            let (periods, lower_bound) = ct_periods(h, cfg.rt.period_us);
            v["periods_missed"] = json!(periods);
            v["periods_missed_lower_bound"] = json!(lower_bound);
            v["samples"] = json!(h.samples());
        }
        if let Some(t) = &pool.timing {
            let tj = timing_json(t);
            if let Value::Object(m) = tj {
                for (k, x) in m {
                    v[k] = x;
                }
            }
            // The same quantity as cyclictest's `periods_missed`, under the same key.
            v["periods_missed"] = json!(t.missed_deadlines);
            v["periods_missed_lower_bound"] = json!(false);
            if !matches!(row, Row::Tight) {
                v["ratio_p50"] = ratio(t.wake.quantile_us(0.5), ct_q(0.5));
                v["ratio_p99"] = ratio(t.wake.quantile_us(0.99), ct_q(0.99));
                v["ratio_p999"] = ratio(t.wake.quantile_us(0.999), ct_q(0.999));
                v["compute_ratio_tight_p50"] = ratio(t.compute.quantile_us(0.5), tight_p50);
            }
        }
        if let Some(p) = &pool.phases {
            v["phases_us"] = phases_json(p);
        }
        if !pool.start_s.is_empty() {
            v["start_s"] = json!(pool.start_s.iter().map(|s| round3(*s)).collect::<Vec<_>>());
        }
        out_rows.push(v);
    }
    let report = json!({
        "schema": "osif-jitter-osifd/1",
        "isolation": args.isolation,
        "date": date,
        "seconds": args.seconds,
        "rounds": args.rounds,
        "cycles_per_run": cycles,
        "load": args.load,
        "clients": args.clients,
        "cpu": cpu,
        "priority": cfg.rt.priority,
        "period_us": cfg.rt.period_us,
        "osifd": exe.display().to_string(),
        // What `[rt] warm-cache` prefetches: the cycle's own bytes.
        "cycle_inline_bytes": std::mem::size_of::<osif_rt::cycle::Cycle<SimHal>>(),
        "loadavg_end": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "rows": out_rows,
        "load_iterations": load_iterations,
        "client_reports": client_reports,
    });
    print_process_report(&report);
    write_json(args.json.as_deref(), &report)?;
    Ok(())
}

fn print_process_report(r: &Value) {
    println!(
        "jitter --osifd, {} s per row ({} rounds) at 1 kHz on core {}, load {}, clients {}",
        r["seconds"], r["rounds"], r["cpu"], r["load"], r["clients"]
    );
    if let Some(i) = r["isolation"].as_object() {
        println!(
            "  isolated: {} tasks and {} interrupts off core {} ({} tasks bound to it, {} tasks and {} interrupts refused)",
            i["tasks_moved"],
            i["irqs_moved"],
            i["core"],
            i["tasks_pinned"],
            i["tasks_stayed"],
            i["irqs_stayed"]
        );
    }
    println!(
        "  {:<24} {:>6} {:>6} {:>6} {:>7} {:>7} {:>6} {:>7} | {:>7} {:>7} | {:>5} {:>5} {:>6}",
        "row",
        "p50",
        "p99",
        "p99.9",
        "max",
        "mean",
        ">1ms",
        "missed",
        "cpt p50",
        "cpt p99",
        "r50",
        "r99",
        "cpt/t"
    );
    if let Some(rows) = r["rows"].as_array() {
        for v in rows {
            let w = &v["wake_latency_us"];
            let missed = if v["periods_missed_lower_bound"] == json!(true) {
                format!("≥{}", cell(&v["periods_missed"]))
            } else {
                cell(&v["periods_missed"])
            };
            println!(
                "  {:<24} {:>6} {:>6} {:>6} {:>7} {:>7} {:>6} {:>7} | {:>7} {:>7} | {:>5} {:>5} {:>6}",
                v["name"].as_str().unwrap_or(""),
                cell(&w["p50"]),
                cell(&w["p99"]),
                cell(&w["p999"]),
                cell(&w["max"]),
                cell(&v["wake_mean_us"]),
                cell(&v["wake_over_1ms"]),
                missed,
                cell(&v["compute_us"]["p50"]),
                cell(&v["compute_us"]["p99"]),
                cell(&v["ratio_p50"]),
                cell(&v["ratio_p99"]),
                cell(&v["compute_ratio_tight_p50"]),
            );
            if let Some(p) = v["phases_us"].as_object() {
                let q = |k: &str, x: &str| cell(&p[k][x]);
                println!(
                    "  {:<24} phases p50 (p99) µs: read {} ({})  control {} ({})  write {} ({})  publish {} ({})",
                    "",
                    q("read", "p50"),
                    q("read", "p99"),
                    q("control", "p50"),
                    q("control", "p99"),
                    q("write", "p50"),
                    q("write", "p99"),
                    q("publish", "p50"),
                    q("publish", "p99")
                );
            }
            if let Some(s) = v["spin_wake_us"].as_object() {
                println!(
                    "  {:<24} early wake-up (spin) p50 {} p99 {} max {}",
                    "",
                    cell(&s["p50"]),
                    cell(&s["p99"]),
                    cell(&s["max"])
                );
            }
        }
    }
    println!(
        "(wake-up latency µs; >1ms = late wake-ups (events); missed = periods missed: osifd's missed deadlines, cyclictest's periods skipped by its late wake-ups, ≥ a lower bound; cpt = compute per cycle µs; r50/r99 = ratio to cyclictest; cpt/t = compute p50 / tight loop's)"
    );
}

/// Writes `report` to `path` as pretty JSON (`--json`), when asked.
fn write_json(path: Option<&std::path::Path>, report: &serde_json::Value) -> Result<(), String> {
    if let Some(path) = path {
        std::fs::write(path, serde_json::to_string_pretty(report).unwrap() + "\n")
            .map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

//! IPC latencies of osifd, in one run.
//!
//! `cargo run --release -p osif-bench --bin ipc-latency -- [--seconds N] [--json OUT]`
//!
//! (a) **Setpoint → RT**: the real RT loop (as `jitter`: last core, SCHED_FIFO 80 when
//!     permitted, 1 ms nanosleep pacing) runs a probe (60 s hold). A client thread publishes
//!     `SetpointV1` over iceoryx2 with the daemon's QoS every 3–12 ms; a service thread runs
//!     the body of `osif_daemon::svc::run`'s loop (drain the setpoint subscriber into
//!     `Service::handle_setpoint`, `Service::forward_setpoint`, lease check, event drain, wait
//!     for the wake event) with a real `osif_daemon::svc::Service`, which pushes the newest
//!     valid setpoint into the command queue without waiting for the RT thread. The RT cycle
//!     that applies it is found from the time each cycle's HAL read ended (a pass-through HAL
//!     wrapper stamps it; the commands are drained right after the read): the first cycle
//!     whose read ended after the service pushed the command.
//!     Latency in cycles = that cycle − the last cycle that had started before publishing (1 =
//!     the next cycle); in µs = the end of that cycle's read − the publish time.
//! (b) **State publish cost**: on the RT thread, `StateTx::write_from_rt` (the ring push) per
//!     cycle; on the publisher thread, `ipc::publish_state` (iceoryx2 loan + write + send);
//!     each with 0, 1 and 4 state subscribers (threads with their own nodes, draining at
//!     1 kHz), a third of the run each.
//! (c) **Anchor**: a plain iceoryx2 publish-subscribe ping-pong between this process and a
//!     child (`--pong`), both busy-polling on different cores, 256-byte payload.

use clap::Parser;
use iceoryx2::prelude::*;
use osif_bench::rt_run::{
    self, NsHistogram, PublisherLive, PublisherReport, RtJoin, StateSink, now_ns, round3,
};
use osif_control::task::TaskLimits;
use osif_daemon::svc::{Service, SvcSettings};
use osif_hal::{Capabilities, Hal, HalError, JointState, RobotFault, TorqueCommand};
use osif_msgs::{CommandKind, CommandV2, SetpointV1, StateV3, TaskParamsV2};
use osif_rt::RtGranted;
use osif_rt::channels::{NonRtEnd, RtEnd, RtShared, StateTx, channels, state_channel};
use osif_sim::SimHal;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(about = "osifd IPC latencies: setpoint → RT, state publish cost, iceoryx2 ping-pong")]
struct Args {
    /// Seconds of the RT loop (the ping-pong anchor runs max(1, N/4) s more).
    #[arg(long, default_value_t = 10)]
    seconds: u64,
    /// The client does not notify the daemon's wake event after a setpoint (the daemon then
    /// picks it up at its next poll, within `WAKE_POLL_INTERVAL_US`).
    #[arg(long)]
    no_wake: bool,
    /// Write the figures as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Scenario of the simulated Panda.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Internal: run as the pong side on this service prefix.
    #[arg(long, hide = true)]
    pong: Option<String>,
    /// Internal: the pong side's core.
    #[arg(long, hide = true)]
    pong_cpu: Option<usize>,
}

const CLIENT_ID: u64 = 0x05E7_901B;
/// Subscriber counts of the three phases of (b).
const PHASES: [usize; 3] = [0, 1, 4];

fn main() {
    let args = Args::parse();
    set_log_level(LogLevel::Error);
    if let Some(prefix) = &args.pong {
        if let Err(e) = pong(prefix, args.pong_cpu) {
            eprintln!("pong: {e}");
            std::process::exit(2);
        }
        return;
    }
    if let Err(e) = run(&args) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
}

/// A pass-through HAL that stamps the end of each `read` (CLOCK_MONOTONIC) into a
/// preallocated vector: `stamps[i]` belongs to cycle `i + 1`. RT-safe.
struct StampHal {
    inner: SimHal,
    stamps: Vec<u64>,
    reads: usize,
}

impl Hal for StampHal {
    fn capabilities(&self) -> Capabilities {
        Hal::capabilities(&self.inner)
    }
    fn read(&mut self) -> Result<JointState, HalError> {
        let r = Hal::read(&mut self.inner);
        if let Some(s) = self.stamps.get_mut(self.reads) {
            *s = now_ns();
        }
        self.reads += 1;
        r
    }
    fn write(&mut self, command: &TorqueCommand) -> Result<(), HalError> {
        Hal::write(&mut self.inner, command)
    }
    fn ground_truth_wrench(&self) -> Option<[f64; 6]> {
        Hal::ground_truth_wrench(&self.inner)
    }
    fn robot_fault(&self) -> Option<RobotFault> {
        Hal::robot_fault(&self.inner)
    }
    fn recover(&mut self) -> Result<(), HalError> {
        Hal::recover(&mut self.inner)
    }
}

impl std::fmt::Debug for StampHal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StampHal")
    }
}

/// The RT side of (b): the daemon's ring push, timed per cycle into the current phase.
struct TimedPush {
    tx: StateTx,
    phase: Arc<AtomicUsize>,
    push_ns: Vec<NsHistogram>,
}

impl StateSink for TimedPush {
    fn publish(&mut self, s: &StateV3) {
        let t0 = now_ns();
        self.tx.write_from_rt(s);
        let dt = now_ns() - t0;
        let p = self.phase.load(Ordering::Relaxed);
        if let Some(h) = self.push_ns.get_mut(p) {
            h.record(dt);
        }
    }
}

/// What the service thread saw of one setpoint.
#[derive(Debug, Clone, Copy)]
struct Forwarded {
    seq: u64,
    push_ns: u64,
    running: bool,
}

fn probe_params() -> TaskParamsV2 {
    TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 60.0,
        max_travel_m: 0.1,
        timeout_s: 600.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    }
}

/// The service thread: `svc::run`'s loop body for setpoints, instrumented.
/// How the service thread starts: it reports its ports open (`ready`), waits for the RT
/// thread (`go`), then hands the lease token to the client (`token`).
struct ServiceStart {
    ready: mpsc::Sender<()>,
    go: mpsc::Receiver<()>,
    token: mpsc::Sender<u64>,
}

fn service_thread(
    mut svc: Service,
    prefix: String,
    start: ServiceStart,
    stop: Arc<AtomicBool>,
) -> Result<(Vec<Forwarded>, u32), String> {
    let node = osif_msgs::ipc::node("osif-bench-svc").map_err(|e| e.to_string())?;
    let setpoints =
        osif_msgs::ipc::setpoint_subscriber(&node, &prefix).map_err(|e| e.to_string())?;
    let wake = osif_msgs::ipc::wake_listener(&node, &prefix).map_err(|e| e.to_string())?;
    let poll = osif_daemon::svc::poll_interval();
    // As osifd does for its service thread (failure: the same warning, best effort).
    if let Err(e) = osif_rt::set_service_thread_priority(
        osif_daemon::config::RtConfig::default().service_priority(),
    ) {
        eprintln!("warning: {e}");
    }
    let _ = start.ready.send(());
    start.go.recv().map_err(|_| "the RT thread did not start")?;
    let mut holder = LeaseHolder::acquire(&mut svc)?;
    holder.start_probe(&mut svc)?;
    let _ = start.token.send(holder.token);
    let mut out = Vec::with_capacity(16_384);
    let mut last_renew = Instant::now();
    while !stop.load(Ordering::Relaxed) && !svc.shared().stopped.load(Ordering::Acquire) {
        while let Ok(Some(sample)) = setpoints.receive() {
            let s = *sample.payload();
            drop(sample);
            svc.handle_setpoint(&s);
        }
        forward_pending(&mut svc, &mut out);
        if last_renew.elapsed() >= Duration::from_millis(200) {
            last_renew = Instant::now();
            holder.renew(&mut svc);
        }
        svc.check_lease();
        svc.drain_events();
        osif_daemon::svc::wait_for_input(&wake, poll);
    }
    Ok((out, holder.probe_starts))
}

/// As `svc::run`: the newest valid setpoint is forwarded (never waiting for the RT thread); it
/// is pushed now unless the previous one is still in the queue. A push is noted in `out`.
fn forward_pending(svc: &mut Service, out: &mut Vec<Forwarded>) {
    let Some(seq) = svc.pending_setpoint_seq() else {
        return;
    };
    let running = svc.shared().task_running.load(Ordering::Relaxed);
    let before = svc.commands_forwarded();
    let push_ns = now_ns();
    svc.forward_setpoint();
    if svc.commands_forwarded() > before {
        out.push(Forwarded {
            seq,
            push_ns,
            running: running && svc.shared().task_running.load(Ordering::Relaxed),
        });
    }
}

/// The benchmark's client as the service sees it: the lease it holds and the probes it started.
struct LeaseHolder {
    token: u64,
    /// The last request's `request_seq`.
    seq: u64,
    probe_starts: u32,
}

impl LeaseHolder {
    fn acquire(svc: &mut Service) -> Result<Self, String> {
        let seq = 1;
        let lease = svc.handle(&CommandV2::new(
            CommandKind::AcquireLease,
            CLIENT_ID,
            0,
            seq,
        ));
        if !lease.accepted {
            return Err(format!("lease refused (reason {})", lease.reason));
        }
        Ok(Self {
            token: lease.lease_token,
            seq,
            probe_starts: 0,
        })
    }

    fn start_probe(&mut self, svc: &mut Service) -> Result<(), String> {
        self.seq += 1;
        let r = svc.handle(
            &CommandV2::new(CommandKind::StartProbe, CLIENT_ID, self.token, self.seq)
                .with_params(probe_params()),
        );
        self.probe_starts += 1;
        if r.accepted {
            Ok(())
        } else {
            Err(format!("probe start refused (reason {})", r.reason))
        }
    }

    /// Renews the lease; a run longer than the probe's hold starts it again (setpoints need a
    /// task).
    fn renew(&mut self, svc: &mut Service) {
        self.seq += 1;
        let _ = svc.handle(&CommandV2::new(
            CommandKind::RenewLease,
            CLIENT_ID,
            self.token,
            self.seq,
        ));
        let state = svc.shared().robot_state_from_non_rt();
        if !svc.shared().task_running.load(Ordering::Relaxed)
            && state == osif_msgs::RobotStateCode::Holding as u32
        {
            let _ = self.start_probe(svc);
        }
    }
}

/// The client: a setpoint every 3–12 ms (pseudo-random, so publishes fall on every phase
/// of the cycle), alternating f_ref 30 / 31 N. Returns (seq, publish time).
fn client_thread(
    prefix: String,
    token_rx: mpsc::Receiver<u64>,
    stop: Arc<AtomicBool>,
    wake: bool,
) -> Result<Vec<(u64, u64)>, String> {
    let node = osif_msgs::ipc::node("osif-bench-client").map_err(|e| e.to_string())?;
    let publisher =
        osif_msgs::ipc::setpoint_publisher(&node, &prefix).map_err(|e| e.to_string())?;
    let notifier = osif_msgs::ipc::wake_notifier(&node, &prefix).map_err(|e| e.to_string())?;
    let token = token_rx
        .recv_timeout(Duration::from_secs(20))
        .map_err(|_| "no lease token from the service thread".to_string())?;
    let mut out = Vec::with_capacity(16_384);
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut seq = 0;
    while !stop.load(Ordering::Relaxed) {
        seq += 1;
        let f_ref = if seq % 2 == 0 { 30.0 } else { 31.0 };
        let sample = publisher
            .loan_uninit()
            .map_err(|e| format!("setpoint loan: {e:?}"))?
            .write_payload(SetpointV1::new(token, seq, Some(10.0), Some(f_ref)));
        let t = now_ns();
        sample.send().map_err(|e| format!("setpoint send: {e:?}"))?;
        if wake {
            notifier
                .notify()
                .map_err(|e| format!("wake notify: {e:?}"))?;
        }
        out.push((seq, t));
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        std::thread::sleep(Duration::from_micros(3000 + x % 9000));
    }
    Ok(out)
}

/// A state subscriber thread: its own node, draining at 1 kHz until `stop`.
fn subscriber_thread(
    i: usize,
    prefix: String,
    ready: mpsc::Sender<()>,
    stop: Arc<AtomicBool>,
) -> Result<u64, String> {
    let node = osif_msgs::ipc::node(&format!("osif-bench-sub-{i}")).map_err(|e| e.to_string())?;
    let sub = osif_msgs::ipc::state_subscriber(&node, &prefix).map_err(|e| e.to_string())?;
    let _ = ready.send(());
    let mut n = 0;
    while !stop.load(Ordering::Relaxed) {
        while let Ok(Some(_)) = sub.receive() {
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(n)
}

fn summary_sorted(mut v: Vec<u64>, scale: f64) -> Value {
    v.sort_unstable();
    let q = |p: f64| rt_run::quantile_sorted(&v, p).map(|x| round3(x as f64 * scale));
    json!({
        "p50": q(0.5),
        "p99": q(0.99),
        "max": q(1.0),
        "samples": v.len(),
    })
}

/// The RT side of the run, started: osifd's cycle (the stamping HAL around the simulated
/// Panda), its RT thread, and the daemon's publisher thread timing each iceoryx2 publish.
struct RtSide {
    shared: Arc<RtShared>,
    /// The subscriber phase of (b), set by the main thread.
    phase: Arc<AtomicUsize>,
    live: Arc<PublisherLive>,
    publisher: JoinHandle<Result<PublisherReport, String>>,
    granted: RtGranted,
    rt: RtJoin<StampHal, TimedPush>,
}

/// Starts [`RtSide`] for `max_cycles` on osifd's default config (see
/// [`rt_run::daemon_config`]), on the RT end of the channels.
fn start_rt(args: &Args, prefix: &str, max_cycles: u64, rt_end: RtEnd) -> Result<RtSide, String> {
    let cfg = rt_run::daemon_config(args.scenario.as_deref());
    let rt_side = rt_run::osifd_rt(&cfg, max_cycles, |sim| StampHal {
        inner: sim,
        stamps: vec![0; max_cycles as usize + 16],
        reads: 0,
    })?;
    let (tx, rx) = state_channel(rt_end.shared.clone());
    let shared = rt_end.shared.clone();
    let phase = Arc::new(AtomicUsize::new(0));
    let live = Arc::new(PublisherLive::default());
    let publisher = rt_run::spawn_publisher(
        rx,
        shared.clone(),
        prefix.to_string(),
        PHASES.len(),
        phase.clone(),
        live.clone(),
    )?;
    let sink = TimedPush {
        tx,
        phase: phase.clone(),
        push_ns: PHASES.iter().map(|_| NsHistogram::new()).collect(),
    };
    let (granted, rt) = rt_run::spawn_rt(rt_side, rt_end, sink)?;
    if granted.failures.is_empty() {
        eprintln!(
            "RT loop: {} s on core {:?}, SCHED_FIFO {}",
            args.seconds, granted.cpu, cfg.rt.priority
        );
    } else {
        eprintln!(
            "RT loop: {} s on core {:?}; real time NOT fully granted, running best-effort (realtime: {}): {}",
            args.seconds,
            granted.cpu,
            granted.sched_fifo,
            granted.failures.join("; ")
        );
    }
    let side = RtSide {
        shared,
        phase,
        live,
        publisher,
        granted,
        rt,
    };
    Ok(side)
}

/// The threads of (a): the instrumented service thread and the setpoint client.
struct SetpointSide {
    svc: JoinHandle<Result<(Vec<Forwarded>, u32), String>>,
    client: JoinHandle<Result<Vec<(u64, u64)>, String>>,
}

/// Starts [`SetpointSide`] on the RT side's command end; both run until `stop`. Returns once
/// the service thread has opened its ports, with the sender that lets it take the lease and
/// start the probe (send once the RT thread runs).
fn start_setpoints(
    args: &Args,
    prefix: &str,
    non_rt: NonRtEnd,
    stop: &Arc<AtomicBool>,
) -> Result<(SetpointSide, mpsc::Sender<()>), String> {
    let svc = Service::new(
        SvcSettings {
            prefix: prefix.to_string(),
            node_name: "osif-bench".into(),
            lease_timeout: Duration::from_secs(5),
            state_event_hz: 0.0,
            task_limits: TaskLimits::default(),
            ack_timeout: Duration::from_millis(500),
            moves: None,
        },
        non_rt,
        osif_daemon::daemon::instance_id(),
    );
    let (token_tx, token_rx) = mpsc::channel();
    let (ready_tx, ready_rx) = mpsc::channel();
    let (go_tx, go_rx) = mpsc::channel();
    let svc = {
        let (prefix, stop) = (prefix.to_string(), stop.clone());
        let start = ServiceStart {
            ready: ready_tx,
            go: go_rx,
            token: token_tx,
        };
        std::thread::Builder::new()
            .name("osif-svc".into())
            .spawn(move || service_thread(svc, prefix, start, stop))
            .map_err(|e| e.to_string())?
    };
    if ready_rx.recv_timeout(Duration::from_secs(30)).is_err() {
        return match svc.join() {
            Ok(Err(e)) => Err(e),
            _ => Err("the service thread did not open its ports".into()),
        };
    }
    let client = {
        let (prefix, stop) = (prefix.to_string(), stop.clone());
        let wake = !args.no_wake;
        std::thread::spawn(move || client_thread(prefix, token_rx, stop, wake))
    };
    Ok((SetpointSide { svc, client }, go_tx))
}

/// Waits until the RT loop reaches `cycle` (or stops); with `progress`, prints progress every
/// 3 s after `last_progress`.
fn wait_for_cycle(
    rt: &RtSide,
    cycle: u64,
    max_cycles: u64,
    start: Instant,
    progress: Option<&mut Instant>,
) {
    let mut progress = progress;
    while rt.shared.cycles_from_non_rt() < cycle && !rt.shared.stopped.load(Ordering::Acquire) {
        if let Some(last) = progress.as_deref_mut()
            && last.elapsed() >= Duration::from_secs(3)
        {
            *last = Instant::now();
            eprintln!(
                "  {:5.1} s: {} / {} cycles, missed {}",
                start.elapsed().as_secs_f64(),
                rt.shared.cycles_from_non_rt(),
                max_cycles,
                rt.live.missed_deadlines.load(Ordering::Relaxed)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The three subscriber phases of (b), a third of the run each: the subscriber threads are
/// added at each phase's first cycle. Returns them (still draining until `sub_stop`).
fn run_phases(
    rt: &RtSide,
    prefix: &str,
    max_cycles: u64,
    sub_stop: &Arc<AtomicBool>,
) -> Result<Vec<JoinHandle<Result<u64, String>>>, String> {
    let mut subs = Vec::new();
    let start = Instant::now();
    let mut last_progress = Instant::now();
    for (p, &n) in PHASES.iter().enumerate() {
        let begin = max_cycles * p as u64 / PHASES.len() as u64;
        wait_for_cycle(rt, begin, max_cycles, start, None);
        let (ready_tx, ready_rx) = mpsc::channel();
        while subs.len() < n {
            let (prefix, stop, ready) = (prefix.to_string(), sub_stop.clone(), ready_tx.clone());
            let i = subs.len();
            subs.push(std::thread::spawn(move || {
                subscriber_thread(i, prefix, ready, stop)
            }));
            ready_rx
                .recv_timeout(Duration::from_secs(10))
                .map_err(|_| "a state subscriber did not connect")?;
        }
        rt.phase.store(p, Ordering::Relaxed);
        eprintln!(
            "  {:5.1} s: phase {} ({} state subscribers) from cycle {}",
            start.elapsed().as_secs_f64(),
            p,
            n,
            rt.shared.cycles_from_non_rt()
        );
        let end = max_cycles * (p as u64 + 1) / PHASES.len() as u64;
        wait_for_cycle(rt, end, max_cycles, start, Some(&mut last_progress));
    }
    Ok(subs)
}

/// (a): each forwarded setpoint matched to its publish time and to the first cycle whose HAL
/// read ended after the service pushed it (`stamps[i]`: the end of cycle `i + 1`'s read).
fn setpoint_json(
    wake_event: bool,
    stamps: &[u64],
    published: &[(u64, u64)],
    forwarded: &[Forwarded],
    probe_starts: u32,
) -> Value {
    let pub_time: std::collections::HashMap<u64, u64> = published.iter().copied().collect();
    let (mut cycles_lat, mut us_lat, mut pickup, mut to_rt) = (vec![], vec![], vec![], vec![]);
    let (mut not_running, mut unmatched) = (0u64, 0u64);
    for f in forwarded {
        let Some(&t_pub) = pub_time.get(&f.seq) else {
            unmatched += 1;
            continue;
        };
        if !f.running {
            not_running += 1;
            continue;
        }
        let k = stamps.partition_point(|&s| s < f.push_ns);
        let c_pub = stamps.partition_point(|&s| s < t_pub);
        match stamps.get(k) {
            Some(&applied) => {
                cycles_lat.push((k + 1 - c_pub) as u64);
                us_lat.push(applied - t_pub);
                pickup.push(f.push_ns - t_pub);
                to_rt.push(applied - f.push_ns);
            }
            _ => unmatched += 1,
        }
    }
    let within_1 = cycles_lat.iter().filter(|&&c| c <= 1).count();
    let n_set = cycles_lat.len();
    json!({
        "wake_event": wake_event,
        "samples": n_set,
        "published": published.len(),
        "not_running": not_running,
        "unmatched": unmatched,
        "probe_starts": probe_starts,
        "latency_cycles": summary_sorted(cycles_lat, 1.0),
        "latency_us": summary_sorted(us_lat, 1e-3),
        "service_pickup_us": summary_sorted(pickup, 1e-3),
        "queue_to_rt_us": summary_sorted(to_rt, 1e-3),
        "within_1_cycle": if n_set > 0 { json!(round3(within_1 as f64 / n_set as f64)) } else { Value::Null },
    })
}

/// (b): per subscriber phase, `{"subscribers_N": summary}` of each histogram.
fn per_phase(histograms: &[NsHistogram]) -> Value {
    let mut m = serde_json::Map::new();
    for (h, n) in histograms.iter().zip(PHASES) {
        m.insert(format!("subscribers_{n}"), rt_run::summary_us(h));
    }
    Value::Object(m)
}

fn run(args: &Args) -> Result<(), String> {
    if args.seconds == 0 {
        return Err("--seconds must be at least 1".into());
    }
    let date = rt_run::utc_now_iso();
    let prefix = rt_run::unique_prefix("ipc");
    let max_cycles = args.seconds * 1000;
    let (non_rt, rt_end) = channels();
    let stop = Arc::new(AtomicBool::new(false));
    // The service thread opens its ports before the RT loop's counted run starts: on a loaded
    // machine (and with the RT thread's mlockall, which makes every new mapping fault in) that
    // setup can take longer than a short run, and the probe would find the loop ended.
    let (setpoints, go) = start_setpoints(args, &prefix, non_rt, &stop)?;
    let rt = start_rt(args, &prefix, max_cycles, rt_end)?;
    let _ = go.send(());
    let sub_stop = Arc::new(AtomicBool::new(false));
    let subs = run_phases(&rt, &prefix, max_cycles, &sub_stop)?;

    let RtSide {
        shared,
        publisher,
        granted,
        rt,
        ..
    } = rt;
    let out = rt
        .join()
        .map_err(|_| "the RT thread panicked")?
        .ok_or("the RT thread did not run")?;
    stop.store(true, Ordering::Relaxed);
    let (forwarded, probe_starts) = setpoints
        .svc
        .join()
        .map_err(|_| "service thread panicked")??;
    let published = setpoints
        .client
        .join()
        .map_err(|_| "client thread panicked")??;
    sub_stop.store(true, Ordering::Relaxed);
    let sub_samples: Vec<u64> = subs
        .into_iter()
        .map(|h| h.join().ok().and_then(Result::ok).unwrap_or(0))
        .collect();
    let pub_report = publisher
        .join()
        .map_err(|_| "publisher thread panicked")??;

    let hal = &out.cycle.hal;
    let stamps = &hal.stamps[..hal.reads.min(hal.stamps.len())];
    let setpoint = setpoint_json(!args.no_wake, stamps, &published, &forwarded, probe_starts);
    // (c) the anchor.
    let pp_seconds = (args.seconds / 4).max(1);
    eprintln!("iceoryx2 ping-pong between two processes: {pp_seconds} s");
    let pingpong = ping(&rt_run::unique_prefix("pingpong"), pp_seconds)?;

    let report = json!({
        "schema": "osif-ipc-latency/1",
        "date": date,
        "seconds": args.seconds,
        "realtime": granted.sched_fifo,
        "realtime_failures": granted.failures,
        "cpu": granted.cpu,
        "cycles": out.cycle.cycles(),
        "missed_deadlines": out.cycle.timing.missed_deadlines,
        "wake_p50_us": out.cycle.timing.wake.quantile_us(0.5),
        "setpoint": setpoint,
        "state_publish": {
            "rt_ring_push_us": per_phase(&out.sink.push_ns),
            "iceoryx2_publish_us": per_phase(&pub_report.publish_ns),
            "states_published": pub_report.sent,
            "publish_failures": pub_report.failed,
            "states_dropped": shared.states_dropped.load(Ordering::Relaxed),
            "subscriber_samples": sub_samples,
        },
        "pingpong": pingpong,
    });
    print_report(&report);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report).unwrap() + "\n")
            .map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn print_report(r: &Value) {
    println!(
        "ipc-latency, {} s, realtime {}{}",
        r["seconds"],
        r["realtime"],
        if r["realtime"] == json!(true) {
            ""
        } else {
            " (SCHED_FIFO not granted: best-effort scheduling)"
        }
    );
    let s = &r["setpoint"];
    println!(
        "(a) setpoint published → applied by the RT thread ({} samples): cycles p50 {} p99 {} max {}; µs p50 {} p99 {} max {}; within 1 cycle {}",
        s["samples"],
        s["latency_cycles"]["p50"],
        s["latency_cycles"]["p99"],
        s["latency_cycles"]["max"],
        s["latency_us"]["p50"],
        s["latency_us"]["p99"],
        s["latency_us"]["max"],
        s["within_1_cycle"]
    );
    println!(
        "    of which: publish → service push µs p50 {} p99 {}; push → RT drain µs p50 {} p99 {}",
        s["service_pickup_us"]["p50"],
        s["service_pickup_us"]["p99"],
        s["queue_to_rt_us"]["p50"],
        s["queue_to_rt_us"]["p99"]
    );
    println!("(b) state publish, µs          p50      p99      max");
    for n in PHASES {
        let k = format!("subscribers_{n}");
        let a = &r["state_publish"]["rt_ring_push_us"][&k];
        let b = &r["state_publish"]["iceoryx2_publish_us"][&k];
        println!(
            "    RT ring push, {n} subs  {:>8} {:>8} {:>8}",
            a["p50"], a["p99"], a["max"]
        );
        println!(
            "    iceoryx2 publish, {n} subs {:>7} {:>8} {:>8}",
            b["p50"], b["p99"], b["max"]
        );
    }
    let p = &r["pingpong"];
    println!(
        "(c) iceoryx2 ping-pong ({} B, {} round trips): round trip p50 {} µs p99 {} µs; one way p50 {} µs p99 {} µs",
        p["payload_bytes"],
        p["round_trips"],
        p["round_trip_us"]["p50"],
        p["round_trip_us"]["p99"],
        p["one_way_us"]["p50"],
        p["one_way_us"]["p99"]
    );
}

/// The ping-pong payload (256 bytes, as the measurements in the design notes).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("osif_bench::Ping256")]
struct Ping256 {
    seq: u64,
    pad: [u64; 31],
}

type PingPub = iceoryx2::port::publisher::Publisher<ipc::Service, Ping256, ()>;
type PingSub = iceoryx2::port::subscriber::Subscriber<ipc::Service, Ping256, ()>;

fn ping_ports(
    node: &Node<ipc::Service>,
    prefix: &str,
    out: &str,
    inp: &str,
) -> Result<(PingPub, PingSub), String> {
    let open = |name: &str| {
        let sn = osif_msgs::ipc::service_name(prefix, name).map_err(|e| e.to_string())?;
        node.service_builder(&sn)
            .publish_subscribe::<Ping256>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .subscriber_max_buffer_size(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| format!("{name}: {e:?}"))
    };
    let p = open(out)?
        .publisher_builder()
        .create()
        .map_err(|e| format!("{out} publisher: {e:?}"))?;
    let s = open(inp)?
        .subscriber_builder()
        .create()
        .map_err(|e| format!("{inp} subscriber: {e:?}"))?;
    Ok((p, s))
}

fn send_ping(p: &PingPub, seq: u64) -> Result<(), String> {
    p.loan_uninit()
        .map_err(|e| format!("loan: {e:?}"))?
        .write_payload(Ping256 { seq, pad: [0; 31] })
        .send()
        .map(|_| ())
        .map_err(|e| format!("send: {e:?}"))
}

/// The pong side (child process): echo every ping, busy-polling, until seq u64::MAX or 60 s
/// without a ping.
fn pong(prefix: &str, cpu: Option<usize>) -> Result<(), String> {
    if let Some(c) = cpu {
        let _ = rt_run::pin_current_thread(c);
    }
    let node = osif_msgs::ipc::node("osif-bench-pong").map_err(|e| e.to_string())?;
    let (p, s) = ping_ports(&node, prefix, "pong", "ping")?;
    let mut last = Instant::now();
    loop {
        match s.receive() {
            Ok(Some(sample)) => {
                let seq = sample.payload().seq;
                drop(sample);
                if seq == u64::MAX {
                    return Ok(());
                }
                send_ping(&p, seq)?;
                last = Instant::now();
            }
            Ok(None) => {
                if last.elapsed() > Duration::from_secs(60) {
                    return Err("no ping for 60 s".into());
                }
                std::hint::spin_loop();
            }
            Err(e) => return Err(format!("receive: {e:?}")),
        }
    }
}

/// The ping side: spawns the pong process, waits until it answers, then times round trips
/// for `seconds`.
fn ping(prefix: &str, seconds: u64) -> Result<Value, String> {
    let last = osif_rt::default_rt_core().unwrap_or(0);
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut child = Command::new(exe)
        .args(["--pong", prefix, "--pong-cpu", &last.to_string()])
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| format!("pong process: {e}"))?;
    let result = (|| {
        let _ = rt_run::pin_current_thread(0);
        let node = osif_msgs::ipc::node("osif-bench-ping").map_err(|e| e.to_string())?;
        let (p, s) = ping_ports(&node, prefix, "ping", "pong")?;
        // Connect: ping until the first pong comes back.
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut seq = 0u64;
        'connect: loop {
            seq += 1;
            send_ping(&p, seq)?;
            let t = Instant::now();
            while t.elapsed() < Duration::from_millis(5) {
                if let Ok(Some(sample)) = s.receive()
                    && sample.payload().seq == seq
                {
                    break 'connect;
                }
            }
            if Instant::now() > deadline {
                return Err("the pong process did not answer".to_string());
            }
        }
        let mut rtt = NsHistogram::new();
        let mut n = 0u64;
        let warmup = 1000;
        let end = Instant::now() + Duration::from_secs(seconds);
        let mut lost = 0u64;
        while Instant::now() < end {
            seq += 1;
            let t0 = now_ns();
            send_ping(&p, seq)?;
            let got = loop {
                match s.receive() {
                    Ok(Some(sample)) if sample.payload().seq == seq => break true,
                    Ok(_) => {
                        if now_ns() - t0 > 100_000_000 {
                            break false;
                        }
                        std::hint::spin_loop();
                    }
                    Err(e) => return Err(format!("receive: {e:?}")),
                }
            };
            let dt = now_ns() - t0;
            if !got {
                lost += 1;
                continue;
            }
            n += 1;
            if n > warmup {
                rtt.record(dt);
            }
        }
        let _ = send_ping(&p, u64::MAX);
        let q = |p: f64| round3(rtt.quantile_ns(p) / 1e3);
        Ok(json!({
            "payload_bytes": std::mem::size_of::<Ping256>(),
            "round_trips": rtt.count(),
            "lost": lost,
            "round_trip_us": {"p50": q(0.5), "p99": q(0.99), "max": round3(rtt.max_ns() as f64 / 1e3)},
            "one_way_us": {"p50": round3(q(0.5) / 2.0), "p99": round3(q(0.99) / 2.0)},
        }))
    })();
    if result.is_err() {
        let _ = child.kill();
    }
    let _ = child.wait();
    result
}

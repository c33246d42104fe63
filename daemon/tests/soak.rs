//! Soak: probes and assemblies, alternating, on the simulated Panda carrying its gear
//! over the shaft (`assemble-aligned`: an assembly inserts it 2 cm; a probe slides it down the
//! shaft onto the bottom stop, contact at ~50 mm, and holds there), through the real RT loop
//! (`osif_rt::run_loop`, lockstep, as fast as it runs), with the state published over iceoryx2 by a
//! publisher thread, and clients churning: two threads each run `osif monitor` processes of
//! 100 ms (connect, stream, disconnect) one after another. Asserts what a long run must keep:
//! zero allocations on the RT path (counting allocator, every chunk of 1000 cycles), resident
//! memory flat within 1 MB after the first task, every task of both kinds completed, counters
//! consistent (cycles = states published + drops counted; tasks started = finished; no RT
//! event lost), every client run clean, and no drift of the force estimate at rest.
//!
//! Length: `OSIF_SOAK_SECONDS` of simulated time (default 60, the CI version; the hour-long soak
//! is `OSIF_SOAK_SECONDS=3600 cargo test --release -p osif-daemon --test soak -- --nocapture`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use osif_control::task::TaskParams;
use osif_hal::Hal;
use osif_msgs::ipc;
use osif_msgs::{RobotStateCode, StateV3, TaskOutcomeCode};
use osif_rt::channels::{RtCommand, RtCommandKind, RtEvent, channels, state_channel};
use osif_rt::{LoopPacing, cycle::Cycle, run_loop};
use osif_sim::{SimHal, SimPacing};
use osif_testkit::Watchdog;
use osif_testkit::alloc::{CountingAllocator, allocations_in, live_heap_bytes};
use osif_testkit::paths::scenario;

mod common;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Resident set size of this process, bytes (/proc/self/statm, pages).
fn rss_bytes() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: u64 = statm.split_whitespace().nth(1).unwrap().parse().unwrap();
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    pages * u64::try_from(page).unwrap_or(4096)
}

#[test]
fn repeated_probes_and_assemblies_keep_memory_counters_and_the_estimate_steady() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let sim_seconds: u64 = std::env::var("OSIF_SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let total_cycles = sim_seconds * 1000;
    // Generous: the 60 s CI soak takes about a minute in the dev profile on a loaded machine.
    let _w = Watchdog::arm(
        "repeated_probes_and_assemblies_keep_memory_counters_and_the_estimate_steady",
        Duration::from_secs(600 + 10 * sim_seconds),
    );
    let mut hal =
        SimHal::from_scenario(&scenario("assemble-aligned"), SimPacing::Lockstep).unwrap();
    let initial = hal.read().unwrap();
    let model = hal.nominal_model().clone();
    let mut cycle = Cycle::with_defaults(hal, model, initial, 9).unwrap();
    let (mut non_rt, mut rt_end) = channels();
    let (mut states, mut rx) = state_channel(rt_end.shared.clone());
    let prefix = osif_testkit::unique_prefix("soak");

    // The publisher thread, as in osifd.
    let done = Arc::new(AtomicBool::new(false));
    let published = Arc::new(AtomicU64::new(0));
    let serving = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (prefix, done, published) = (prefix.clone(), done.clone(), published.clone());
        let serving = serving.clone();
        std::thread::spawn(move || {
            let node = ipc::node("soak-pub").unwrap();
            let publisher = ipc::state_publisher(&node, &prefix).unwrap();
            // The command service exists (clients look for it to find the daemon); nothing
            // here sends commands, so its server never answers.
            let _commands = ipc::command_service(&node, &prefix)
                .unwrap()
                .server_builder()
                .create()
                .unwrap();
            serving.store(true, Ordering::Release);
            loop {
                let mut any = false;
                while let Some(s) = rx.read_from_non_rt() {
                    any = true;
                    ipc::publish_state(&publisher, &s);
                    published.fetch_add(1, Ordering::Relaxed);
                }
                if !any && done.load(Ordering::Acquire) {
                    return;
                }
                std::thread::sleep(Duration::from_micros(200));
            }
        })
    };
    let t0 = Instant::now();
    while !serving.load(Ordering::Acquire) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the publisher serves"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    // Two churning clients, as real client processes (so their memory is not this process's):
    // each runs `osif monitor` for 100 ms (connect, stream the state, disconnect), again and
    // again; the count is of the runs that exited cleanly.
    let churners: Vec<_> = (0..2)
        .map(|_| {
            let (prefix, done) = (prefix.clone(), done.clone());
            std::thread::spawn(move || {
                let (mut clean, mut failed) = (0u64, 0u64);
                while !done.load(Ordering::Acquire) {
                    let status = std::process::Command::new(common::osif_bin())
                        .args(["--service-prefix", &prefix, "monitor", "--seconds", "0.1"])
                        .stdout(std::process::Stdio::null())
                        .stderr(std::process::Stdio::null())
                        .status()
                        .unwrap();
                    if status.success() {
                        clean += 1;
                    } else {
                        failed += 1;
                    }
                }
                (clean, failed)
            })
        })
        .collect();

    let mut publish = |s: &StateV3| states.write_from_rt(s);
    let pacing = LoopPacing::Lockstep {
        period_ns: 1_000_000,
        speed: 0.0,
    };
    let probe = TaskParams {
        hold_s: 1.0,
        ..TaskParams::probe()
    };
    let assemble = TaskParams {
        hold_s: 1.0,
        ..TaskParams::assemble()
    };
    // Completed tasks by kind: [probes, assemblies].
    let mut completed_by_kind = [0u32; 2];
    let (mut started, mut finished, mut completed) = (0u32, 0u32, 0u32);
    let (mut rt_allocations, mut next_id) = (0usize, 1u64);
    let mut rss_after_first: Option<u64> = None;
    // The results, allocated up front (a task takes ~21 s; twice as many slots) so that their
    // growth does not show in the live-heap check below.
    let slots = usize::try_from(sim_seconds / 10 + 4).unwrap();
    let mut rss_by_task: Vec<u64> = Vec::with_capacity(slots);
    let mut heap_after_first = 0isize;
    let mut rest_force: Vec<(u64, f64)> = Vec::with_capacity(slots);
    let mut start_heights: Vec<f64> = Vec::with_capacity(slots);
    let mut events_seen = 0u64;
    let wall = Instant::now();
    while cycle.cycles() < total_cycles {
        // Non-RT side between chunks: start the next probe when the last one has finished.
        let state = cycle.message().robot_state;
        let running = rt_end.shared.task_running.load(Ordering::Relaxed);
        if !running
            && (state == RobotStateCode::Idle as u32 || state == RobotStateCode::Holding as u32)
            && started == finished
        {
            // At rest (before a task, after the previous one has retracted): the estimate.
            rest_force.push((cycle.cycles(), cycle.message().f_hat));
            start_heights.push(cycle.controller().last_output().p_c.z);
            // Even tasks probe, odd ones assemble.
            let task = if started % 2 == 0 { probe } else { assemble };
            assert!(non_rt.write_from_non_rt(RtCommand {
                id: next_id,
                kind: RtCommandKind::StartTask(task),
            }));
            next_id += 1;
        }
        let target = (cycle.cycles() + 1000).min(total_cycles);
        rt_end.shared.stopped.store(false, Ordering::Relaxed);
        rt_allocations += allocations_in(|| {
            run_loop(&mut cycle, &mut rt_end, pacing, Some(target), &mut publish);
        });
        while non_rt.ack_from_rt().is_some() {}
        while let Some(e) = non_rt.event_from_rt() {
            events_seen += 1;
            match e {
                RtEvent::TaskStarted { .. } => started += 1,
                RtEvent::TaskFinished { outcome, .. } => {
                    finished += 1;
                    if outcome == TaskOutcomeCode::Completed as u32 {
                        completed += 1;
                        completed_by_kind[(finished as usize - 1) % 2] += 1;
                    } else {
                        eprintln!(
                            "task {finished} ({}) ended {:?}",
                            if finished % 2 == 1 {
                                "probe"
                            } else {
                                "assembly"
                            },
                            TaskOutcomeCode::from_u32(outcome)
                        );
                    }
                    if rss_after_first.is_none() {
                        rss_after_first = Some(rss_bytes());
                        heap_after_first = live_heap_bytes();
                    }
                    rss_by_task.push(rss_bytes());
                }
                RtEvent::Fault { code, cycle: at } => {
                    let m = cycle.message();
                    panic!(
                        "fault {code} ({:?}) at cycle {at}, task {started}: phase {} mode {} f_hat {:.2} N, true {:.2} N, alpha {:.3}, k_t {:.1}, switches {}",
                        osif_msgs::fault_description(code),
                        m.task_phase,
                        m.mode,
                        m.f_hat,
                        m.f_ext_true_o[2],
                        m.alpha,
                        m.k_t,
                        m.phase_switches
                    )
                }
                _ => {}
            }
        }
    }
    let rss_end = rss_bytes();
    let heap_end = live_heap_bytes();
    eprintln!(
        "RSS after each task, KiB: {:?}",
        rss_by_task.iter().map(|b| b / 1024).collect::<Vec<_>>()
    );
    done.store(true, Ordering::Release);
    publisher.join().unwrap();
    let client_runs: Vec<(u64, u64)> = churners.into_iter().map(|c| c.join().unwrap()).collect();
    let shared = &rt_end.shared;
    let dropped = shared.states_dropped.load(Ordering::Relaxed);
    let events_dropped = shared.events_dropped.load(Ordering::Relaxed);
    let first_rss = rss_after_first.expect("a probe finished");
    eprintln!(
        "soak: {sim_seconds} s simulated in {:.1} s wall; {started} tasks started, {finished} finished, {completed} completed ({} probes, {} assemblies); \
         RT allocations {rt_allocations}; RSS {first_rss} -> {rss_end} bytes ({:+} KiB); live heap {heap_after_first} -> {heap_end} bytes; states published {}, dropped {dropped}; \
         events {events_seen} (dropped {events_dropped}); client runs (clean, failed) {client_runs:?}; f_hat at rest {rest_force:?}; start heights {start_heights:?}",
        wall.elapsed().as_secs_f64(),
        completed_by_kind[0],
        completed_by_kind[1],
        (rss_end as i64 - first_rss as i64) / 1024,
        published.load(Ordering::Relaxed),
    );
    assert_eq!(rt_allocations, 0, "allocations on the RT path");
    assert!(
        finished >= 2,
        "at least a probe and an assembly in the soak ({finished})"
    );
    assert_eq!(completed, finished, "every task completed");
    assert!(
        completed_by_kind.iter().all(|&n| n >= 1),
        "both kinds ran: {completed_by_kind:?}"
    );
    assert!(
        started - finished <= 1,
        "started {started}, finished {finished}"
    );
    assert_eq!(
        published.load(Ordering::Relaxed) + dropped,
        cycle.cycles(),
        "every cycle's state was published or counted as dropped"
    );
    assert_eq!(events_dropped, 0, "no RT event lost");
    assert_eq!(
        cycle.message().missed_deadlines,
        0,
        "lockstep: no deadlines to miss"
    );
    assert!(
        rss_end.abs_diff(first_rss) <= 1 << 20,
        "resident memory flat within 1 MB: {first_rss} -> {rss_end}"
    );
    // Nothing leaks on any thread: the live heap after the last task is where it was after the
    // first (a 4 KiB allowance for lazily made buffers: a leak of 1 byte per cycle is 60 KiB
    // in the CI version).
    assert!(
        heap_end - heap_after_first <= 4 << 10,
        "the live heap grew: {heap_after_first} -> {heap_end} bytes"
    );
    assert!(
        client_runs.iter().all(|&(clean, _)| clean >= 2),
        "the clients churned: {client_runs:?}"
    );
    // A client that starts while the publisher runs always gets its state.
    assert!(
        client_runs.iter().all(|&(_, failed)| failed <= 1),
        "client runs failed: {client_runs:?}"
    );
    // Repeated tasks do not walk: every task after the first starts within 0.5 mm of the
    // second's start (the first starts from the initial pose, before any compliant hold).
    let later = &start_heights[1..];
    let spread = later.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
        - later.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!(
        spread <= 0.5e-3,
        "the start height walked {spread:e} m over the tasks: {start_heights:?}"
    );
    // The estimate at rest (free space, before each probe) does not drift: the mean of the
    // second half of the readings is within 0.3 N of the first half's, and no reading is
    // beyond 2 N (over 5 σ of the estimate's 0.37 N noise: single readings are noisy).
    let rest: Vec<f64> = rest_force[1..].iter().map(|(_, f)| *f).collect();
    let (a, b) = rest.split_at(rest.len() / 2);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    assert!(
        (mean(a) - mean(b)).abs() <= 0.3,
        "f_hat at rest drifted: mean {:.3} N then {:.3} N ({rest_force:?})",
        mean(a),
        mean(b)
    );
    assert!(
        rest.iter().all(|f| f.abs() <= 2.0),
        "f_hat at rest beyond 2 N: {rest_force:?}"
    );
}

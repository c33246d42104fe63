//! Soak (issue 8): repeated probes on the simulated Panda through the real RT loop
//! (`rt::run_loop`, lockstep, as fast as it runs), with the state published over iceoryx2 by a
//! publisher thread and two client threads connecting and disconnecting state subscribers
//! every 100 ms. Asserts what a long run must keep: zero allocations on the RT path (counting
//! allocator, every chunk of 1000 cycles), resident memory flat within 1 MB after the first
//! task, every task completed, counters consistent (cycles = states handed over; tasks started
//! = finished; no events or states lost), and no drift of the force estimate at rest.
//!
//! Length: `OSIF_SOAK_SECONDS` of simulated time (default 60, the CI version; the soak
//! is `OSIF_SOAK_SECONDS=3600 cargo test --release -p osif-daemon --test soak -- --nocapture`).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use osif_control::task::TaskParams;
use osif_daemon::channels::{RtCommand, RtCommandKind, RtEvent, channels, state_channel};
use osif_daemon::ipc;
use osif_daemon::rt::{LoopPacing, cycle::Cycle, run_loop};
use osif_hal::Hal;
use osif_hal::testing::{CountingAllocator, allocations_in};
use osif_msgs::{RobotStateCode, StateV2, TaskOutcomeCode};
use osif_sim::{SimHal, SimPacing, scenario::Scenario};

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
fn repeated_probes_keep_memory_counters_and_the_estimate_steady() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let sim_seconds: u64 = std::env::var("OSIF_SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let total_cycles = sim_seconds * 1000;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/scenarios/probe-10n.toml"
    );
    let scenario = Scenario::from_file(path).unwrap();
    let mut hal = SimHal::from_scenario(&scenario, SimPacing::Lockstep).unwrap();
    let initial = hal.read().unwrap();
    let model = hal.nominal_model().clone();
    let mut cycle = Cycle::with_defaults(hal, model, initial, 9).unwrap();
    let (mut non_rt, mut rt_end) = channels();
    let (mut states, mut rx) = state_channel(rt_end.shared.clone());
    let prefix = format!("osif-test/{}/soak/", std::process::id());

    // The publisher thread, as in osifd.
    let done = Arc::new(AtomicBool::new(false));
    let published = Arc::new(AtomicU64::new(0));
    let publisher = {
        let (prefix, done, published) = (prefix.clone(), done.clone(), published.clone());
        std::thread::spawn(move || {
            let node = ipc::node("soak-pub").unwrap();
            let publisher = ipc::state_publisher(&node, &prefix).unwrap();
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
    // Two churning clients: a new node and subscriber every 100 ms, drained, dropped.
    let churners: Vec<_> = (0..2)
        .map(|i| {
            let (prefix, done) = (prefix.clone(), done.clone());
            std::thread::spawn(move || {
                let mut connects = 0u64;
                while !done.load(Ordering::Acquire) {
                    let node = ipc::node(&format!("soak-client-{i}")).unwrap();
                    let sub = ipc::state_service(&node, &prefix)
                        .unwrap()
                        .subscriber_builder()
                        .create()
                        .unwrap();
                    connects += 1;
                    let t = Instant::now();
                    while t.elapsed() < Duration::from_millis(100) {
                        while let Ok(Some(_)) = sub.receive() {}
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
                connects
            })
        })
        .collect();

    let mut publish = |s: &StateV2| states.write_from_rt(s);
    let pacing = LoopPacing::Lockstep {
        period_ns: 1_000_000,
        speed: 0.0,
    };
    let probe = TaskParams {
        hold_s: 1.0,
        ..TaskParams::probe()
    };
    let (mut started, mut finished, mut completed) = (0u32, 0u32, 0u32);
    let (mut rt_allocations, mut next_id) = (0usize, 1u64);
    let mut rss_after_first: Option<u64> = None;
    let mut rest_force: Vec<(u64, f64)> = Vec::new();
    let mut start_heights: Vec<f64> = Vec::new();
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
            assert!(non_rt.write_from_non_rt(RtCommand {
                id: next_id,
                kind: RtCommandKind::StartTask(probe),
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
                    }
                    if rss_after_first.is_none() {
                        rss_after_first = Some(rss_bytes());
                    }
                }
                RtEvent::Fault { code, cycle: at } => {
                    let m = cycle.message();
                    panic!(
                        "fault {code} ({:?}) at cycle {at}, probe {started}: phase {} mode {} f_hat {:.2} N, true {:.2} N, alpha {:.3}, k_t {:.1}, switches {}",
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
    done.store(true, Ordering::Release);
    publisher.join().unwrap();
    let connects: Vec<u64> = churners.into_iter().map(|c| c.join().unwrap()).collect();
    let shared = &rt_end.shared;
    let dropped = shared.states_dropped.load(Ordering::Relaxed);
    let events_dropped = shared.events_dropped.load(Ordering::Relaxed);
    let first_rss = rss_after_first.expect("a probe finished");
    eprintln!(
        "soak: {sim_seconds} s simulated in {:.1} s wall; {started} probes started, {finished} finished, {completed} completed; \
         RT allocations {rt_allocations}; RSS {first_rss} -> {rss_end} bytes ({:+} KiB); states published {}, dropped {dropped}; \
         events {events_seen} (dropped {events_dropped}); client connects {connects:?}; f_hat at rest {rest_force:?}; start heights {start_heights:?}",
        wall.elapsed().as_secs_f64(),
        (rss_end as i64 - first_rss as i64) / 1024,
        published.load(Ordering::Relaxed),
    );
    assert_eq!(rt_allocations, 0, "allocations on the RT path");
    assert!(
        finished >= 2,
        "at least two probes in the soak ({finished})"
    );
    assert_eq!(completed, finished, "every probe completed");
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
    assert!(connects.iter().all(|&c| c >= 2), "the clients churned");
    // Repeated tasks do not walk: every probe after the first starts within 0.5 mm of the
    // second's start (the first starts from the initial pose, before any compliant hold).
    let later = &start_heights[1..];
    let spread = later.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
        - later.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!(
        spread <= 0.5e-3,
        "the start height walked {spread:e} m over the probes: {start_heights:?}"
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

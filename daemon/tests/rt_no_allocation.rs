//! The RT path allocates nothing: the real loop (`osif_rt::run_loop`: commands from the SPSC queue,
//! controller, guard, HAL write, state handed to the publisher thread, timing, events) runs a whole
//! probe on the simulated Panda under a counting global allocator, with live setpoints (each
//! applied one rebuilds the SDRE) during the approach, the contact and the hold, and then paced
//! by osifd's own clock with a spin margin and cache warming.

use osif_control::task::TaskParams;
use osif_hal::Hal;
use osif_msgs::ipc;
use osif_rt::channels::{RtCommand, RtCommandKind, channels, state_channel};
use osif_rt::{LoopPacing, cycle::Cycle, run_loop};
use osif_sim::{SimHal, SimPacing};
use osif_testkit::Watchdog;
use osif_testkit::alloc::{CountingAllocator, allocations_in};
use osif_testkit::paths::scenario;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn the_rt_loop_allocates_nothing_through_a_probe() {
    let _w = Watchdog::arm(
        "the_rt_loop_allocates_nothing_through_a_probe",
        std::time::Duration::from_secs(300),
    );
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let mut hal = SimHal::from_scenario(&scenario("probe-20n"), SimPacing::Lockstep).unwrap();
    let initial = hal.read().unwrap();
    let model = hal.nominal_model().clone();
    let mut cycle = Cycle::with_defaults(hal, model, initial, 7).unwrap();
    let (mut non_rt, mut rt_end) = channels();
    let (mut states, mut rx) = state_channel(rt_end.shared.clone());
    // The publisher thread, as in the daemon: iceoryx2 on its own thread (its allocations are
    // not the RT thread's; the counter is per thread).
    let prefix = osif_testkit::unique_prefix("noalloc");
    let shared = rt_end.shared.clone();
    let publisher = std::thread::spawn(move || {
        let node = ipc::node("noalloc").unwrap();
        let publisher = ipc::state_publisher(&node, &prefix).unwrap();
        let mut sent = 0u64;
        loop {
            let mut any = false;
            while let Some(s) = rx.read_from_non_rt() {
                any = true;
                ipc::publish_state(&publisher, &s);
                sent += 1;
            }
            if !any && shared.stopped.load(std::sync::atomic::Ordering::Acquire) {
                return sent;
            }
            std::thread::sleep(std::time::Duration::from_micros(100));
        }
    });
    let mut publish = |s: &osif_msgs::StateV3| states.write_from_rt(s);
    let pacing = LoopPacing::Lockstep {
        period_ns: 1_000_000,
        speed: 0.0,
    };
    run_loop(&mut cycle, &mut rt_end, pacing, Some(100), &mut publish);
    assert!(non_rt.write_from_non_rt(RtCommand {
        id: 1,
        kind: RtCommandKind::StartTask(TaskParams {
            hold_s: 5.0,
            ..TaskParams::probe()
        }),
    }));
    rt_end
        .shared
        .stopped
        .store(false, std::sync::atomic::Ordering::Relaxed);
    let stopped = rt_end.shared.clone();
    let n = allocations_in(|| {
        // `max_cycles` counts from the loop's first cycle (the warm-up's 100 included).
        run_loop(&mut cycle, &mut rt_end, pacing, Some(1_100), &mut publish);
        // 80 setpoints, one every 100 cycles, alternately one field and both.
        for i in 0..80u64 {
            stopped
                .stopped
                .store(false, std::sync::atomic::Ordering::Relaxed);
            let f_ref = if i % 2 == 0 { 25.0 } else { 30.0 };
            assert!(non_rt.write_from_non_rt(RtCommand {
                id: 100 + i,
                kind: RtCommandKind::Setpoint {
                    seq: i + 1,
                    f_ref_imp: (i % 4 == 1).then_some(12.0),
                    f_ref: Some(f_ref),
                },
            }));
            run_loop(
                &mut cycle,
                &mut rt_end,
                pacing,
                Some(1_100 + 100 * (i + 1)),
                &mut publish,
            );
        }
        // osifd's own clock with its spin margin, the cache warming and the dry compute pass
        // (`[rt] spin-us`, `warm-cache`, `warm-compute`): the sleep, the spin, the prefetch and
        // the controller's and the simulated Panda's warm passes allocate nothing either.
        stopped
            .stopped
            .store(false, std::sync::atomic::Ordering::Relaxed);
        let spinning = LoopPacing::Nanosleep {
            period_ns: 1_000_000,
            spin_ns: 100_000,
            warm: true,
            warm_compute: true,
        };
        run_loop(&mut cycle, &mut rt_end, spinning, Some(9_200), &mut publish);
    });
    assert_eq!(n, 0, "allocations on the RT path");
    let sp = rt_end.shared.setpoints.counts();
    assert!(sp.applied >= 60, "setpoints applied: {sp:?}");
    assert!(non_rt.ack_from_rt().is_some(), "the start was acknowledged");
    assert!(
        cycle.controller().axis().counters().phase_switches >= 1,
        "it made contact"
    );
    let sent = publisher.join().unwrap();
    let dropped = rt_end
        .shared
        .states_dropped
        .load(std::sync::atomic::Ordering::Relaxed);
    // The publisher may have taken the warm-up's samples before or after the counted run.
    assert!(
        sent + dropped >= 9_000,
        "every state was published or counted as dropped"
    );
    assert!(sent > 0);
    assert_eq!(
        cycle.timing.spin_wake.count(),
        100,
        "the spinning cycles ran"
    );
}

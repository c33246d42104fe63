//! The paced loop around [`Cycle`]: wait (HAL clock | `clock_nanosleep` ABSTIME | lockstep) →
//! read → commands (SPSC) → controller → guard → write → state out → timing → atomics.
//! Nothing is constructed inside the loop; overruns are counted, never caught up. RT-safe.

use crate::channels::{RtCommandKind, RtEnd, RtEvent};
use crate::cycle::{Cycle, RobotState};
use crate::os::{now_ns, sleep_until_ns, spin_until_ns};
use osif_hal::Hal;
use osif_msgs::{RefusalReason, StateV3};

/// How the loop is paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoopPacing {
    /// The HAL's `read` blocks until the robot's next packet: no second sleeping loop.
    Hal,
    /// Absolute-deadline `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` every `period_ns`.
    /// With `spin_ns > 0` the sleep ends `spin_ns` before the deadline and the thread spins on
    /// the clock up to it: the wake-up's own latency (an idle vCPU's exit, the kernel's wake
    /// path) is then spent before the deadline, at the price of `spin_ns` of CPU per cycle
    /// (`[rt] spin-us`, `docs/rt-tuning.md`). With `warm` the spin first prefetches the
    /// cycle's own memory (`[rt] warm-cache`); with `warm_compute` it then runs a dry pass of
    /// the cycle's heaviest pure computations ([`Cycle::warm`], `[rt] warm-compute`) before
    /// spinning on the clock.
    Nanosleep {
        period_ns: u64,
        spin_ns: u64,
        warm: bool,
        warm_compute: bool,
    },
    /// Simulated time; the loop runs `speed` × faster than real time (0: as fast as it can).
    Lockstep { period_ns: u64, speed: f64 },
}

/// How the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopExit {
    Shutdown,
    /// `max_cycles` reached.
    Cycles,
}

/// Cycles the arm is held (damped, compliant) after a shutdown request before the loop ends.
pub const SHUTDOWN_HOLD_CYCLES: u64 = 200;

/// The RT loop: paced, commands from `end`, every state to `publish`. RT-safe after setup.
pub fn run_loop<H: Hal>(
    cycle: &mut Cycle<H>,
    end: &mut RtEnd,
    pacing: LoopPacing,
    max_cycles: Option<u64>,
    publish: &mut impl FnMut(&StateV3),
) -> LoopExit {
    let period = match pacing {
        LoopPacing::Hal => 0,
        LoopPacing::Nanosleep { period_ns, .. } => period_ns,
        LoopPacing::Lockstep { period_ns, speed } => {
            if speed > 0.0 {
                (period_ns as f64 / speed) as u64
            } else {
                0
            }
        }
    };
    // The warm pass (`Cycle::warm`) takes ~3.5 µs on the development VM (the controller's part
    // 3.2 µs, criterion `controller/warm_ekf`: the EKF step on a scratch copy, the model's
    // kinematics and dynamics; then the simulated Panda's first RK4 stage); it runs only when
    // about five times that is left before the deadline.
    const WARM_COMPUTE_ROOM_NS: u64 = 20_000;
    // Never spin for a whole period (the config refuses it; this keeps the loop sound anyway).
    let (spin, warm, warm_compute) = match pacing {
        LoopPacing::Nanosleep {
            spin_ns,
            warm,
            warm_compute,
            ..
        } => (spin_ns.min(period / 2), warm, warm_compute),
        _ => (0, false, false),
    };
    let mut next = now_ns() + period;
    let mut shutdown_at: Option<u64> = None;
    let mut last_seq: Option<u64> = None;
    end.event_from_rt(RtEvent::Started {
        cycle_s: period as f64 / 1e9,
    });
    loop {
        if spin > 0 {
            let early = next - spin;
            sleep_until_ns(early);
            // How late the sleep itself ended (against its own, early target): a value above
            // `spin` means the margin did not cover this wake-up.
            cycle
                .timing
                .spin_wake
                .record(now_ns().saturating_sub(early));
            if warm {
                prefetch(cycle);
            }
            // Only with room left in the margin: a pass that outlasts it delays the cycle (the
            // early wake-up itself was late by up to ~100 µs on the development VM).
            if warm_compute && now_ns().saturating_add(WARM_COMPUTE_ROOM_NS) <= next {
                cycle.warm();
            }
            spin_until_ns(next);
        } else if period > 0 {
            sleep_until_ns(next);
        }
        let wake = now_ns();
        if period > 0 && matches!(pacing, LoopPacing::Nanosleep { .. }) {
            cycle.timing.last_wake_ns = wake.saturating_sub(next);
            cycle.timing.wake.record(cycle.timing.last_wake_ns);
        }
        let mut events = |e: RtEvent| end.event_from_rt(e);
        if cycle.read().is_err() {
            events(RtEvent::HalError {
                cycle: cycle.cycles(),
            });
        }
        // A robot-paced loop: the cycle starts when the packet arrives (the read blocked for
        // it), and the robot's own counter tells the cycles lost (libfranka's metric).
        let mut robot_missed = 0;
        let wake = if matches!(pacing, LoopPacing::Hal) {
            let seq = cycle.last_state().seq;
            if let Some(prev) = last_seq {
                robot_missed = seq.saturating_sub(prev).saturating_sub(1);
            }
            last_seq = Some(seq);
            now_ns()
        } else {
            wake
        };
        while let Some(cmd) = end.read_from_rt() {
            let mut events = |e: RtEvent| end.event_from_rt(e);
            let ack = cycle.apply(&cmd, &mut events);
            if cmd.kind == RtCommandKind::Recover {
                // A robot's error recovery blocks for a while: that gap is not lost cycles.
                last_seq = None;
            }
            if cmd.kind == RtCommandKind::Shutdown && shutdown_at.is_none() {
                shutdown_at = Some(cycle.cycles());
            }
            if let RtCommandKind::Setpoint { seq, .. } = cmd.kind {
                // Not acknowledged: the verdict goes into the shared accounting.
                let stats = &end.shared.setpoints;
                if ack.reason != RefusalReason::Accepted {
                    stats.refused(seq, ack.reason, osif_msgs::FieldId::None);
                }
                stats.taken_from_rt(cmd.id, ack.reason == RefusalReason::Accepted);
            } else {
                end.ack_from_rt(ack);
            }
        }
        cycle.set_setpoint_counts(end.shared.setpoints.counts());
        let lease = end
            .shared
            .lease_holder
            .load(std::sync::atomic::Ordering::Relaxed);
        cycle.set_lease_holder(lease);
        let miss_run = cycle.timing.miss_run;
        let mut events = |e: RtEvent| end.event_from_rt(e);
        cycle.compute_and_write(miss_run, &mut events);
        publish(cycle.message());
        let done = now_ns();
        cycle.timing.last_compute_ns = done.saturating_sub(wake);
        cycle.timing.compute.record(cycle.timing.last_compute_ns);
        let mut missed = robot_missed;
        // Deadlines exist only for a wall-clock-paced loop; lockstep throttling is not one.
        if period > 0 && matches!(pacing, LoopPacing::Nanosleep { .. }) {
            next += period;
            if done > next {
                // Overrun: skip the deadlines that passed, never catch up.
                missed = (done - next) / period + 1;
                next += missed * period;
            }
        } else if period > 0 {
            next = (next + period).max(done);
        }
        let before = cycle.timing.miss_run;
        cycle.timing.cycle(missed);
        if missed > 0 && before == 0 {
            end.event_from_rt(RtEvent::DeadlineMissed {
                cycle: cycle.cycles(),
                run: cycle.timing.miss_run,
            });
        }
        end.shared.write_from_rt(
            cycle.robot_state().code() as u32,
            cycle.cycles(),
            cycle.fault(),
            matches!(
                cycle.robot_state(),
                RobotState::Running | RobotState::Moving
            ),
        );
        end.shared.joints.write(&cycle.message().q);
        if shutdown_at.is_some_and(|at| cycle.cycles() >= at + SHUTDOWN_HOLD_CYCLES) {
            end.event_from_rt(RtEvent::Stopped {
                cycle: cycle.cycles(),
            });
            end.shared
                .stopped
                .store(true, std::sync::atomic::Ordering::Release);
            return LoopExit::Shutdown;
        }
        if max_cycles.is_some_and(|m| cycle.cycles() >= m) {
            end.shared
                .stopped
                .store(true, std::sync::atomic::Ordering::Release);
            return LoopExit::Cycles;
        }
    }
}

/// Prefetches every cache line of `value`'s own bytes (not what it points to) into the caches,
/// for the spin before a deadline: the cycle's state, the controller's and the HAL's inline
/// data then meet the cycle warm. A hint only (x86-64; elsewhere nothing): no read, no fault.
/// RT-safe.
#[inline(never)]
fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        let start = (value as *const T).cast::<i8>();
        for offset in (0..std::mem::size_of::<T>()).step_by(64) {
            // SAFETY: `_mm_prefetch` is a hint that never faults; the address is within (or at
            // the line of) the live object `value`.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    start.wrapping_add(offset),
                );
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

//! RT faults: a stall of the cycle is counted exactly, and only a run of
//! `max_missed_run` (20, as libfranka) consecutive missed deadlines stops the robot.
//!
//! The real loop (`osif_rt::run_loop`, absolute-deadline `clock_nanosleep` at 1 kHz) drives the
//! simulated Panda through a HAL wrapper whose `read` sleeps N ms once, at a chosen cycle: the
//! stall hook. With a stall of N ms inside cycle k, the loop finishes k at about
//! `deadline_k + N ms`, so deadlines k+1 .. k+N have passed: exactly N are missed (the loop
//! skips them, never catches up), and the guard sees the run of N at cycle k+1.
//!
//! The development machine is a VM whose host stalls the vCPU now and then (bench/README.md): a
//! host stall next to the injected one would change the count. Each case therefore checks
//! that no deadline was missed in the 3 cycles either side of the stall (a cycle on time ends
//! a run, so misses farther away cannot join the stall's) and judges the run up to there; if
//! the machine did interfere there, the case is repeated (at most 10 times) instead of passing
//! or failing on the machine's noise.

use std::time::Duration;

use osif_hal::{Capabilities, Hal, HalError, JointState, RobotFault, TorqueCommand};
use osif_msgs::{RobotStateCode, StateV3};
use osif_rt::channels::{channels, state_channel};
use osif_rt::{LoopPacing, Realtime, RtSettings, cycle::Cycle, run_loop};
use osif_sim::{SimHal, SimPacing};

/// The stall hook: delegates to the simulated Panda, and sleeps `stall` inside the read of
/// read number `stall_at` (counted from 0).
struct StallingHal {
    inner: SimHal,
    reads: u64,
    stall_at: u64,
    stall: Duration,
}

impl Hal for StallingHal {
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }

    fn read(&mut self) -> Result<JointState, HalError> {
        if self.reads == self.stall_at {
            std::thread::sleep(self.stall);
        }
        self.reads += 1;
        self.inner.read()
    }

    fn write(&mut self, command: &TorqueCommand) -> Result<(), HalError> {
        self.inner.write(command)
    }

    fn ground_truth_wrench(&self) -> Option<[f64; 6]> {
        self.inner.ground_truth_wrench()
    }

    fn robot_fault(&self) -> Option<RobotFault> {
        self.inner.robot_fault()
    }

    fn recover(&mut self) -> Result<(), HalError> {
        Hal::recover(&mut self.inner)
    }
}

/// Per cycle: (missed deadlines so far, robot state, fault code).
type Trace = Vec<(u64, u32, u32)>;

const STALL_AT: u64 = 300;
const CYCLES: u64 = 600;

/// One run of `CYCLES` cycles at 1 kHz with a stall of `stall_ms` in read `STALL_AT`.
fn run_with_stall(stall_ms: u64) -> Trace {
    let scenario = osif_testkit::paths::scenario("probe-10n");
    let mut sim = SimHal::from_scenario(&scenario, SimPacing::Caller).unwrap();
    let initial = sim.read().unwrap();
    let model = sim.nominal_model().clone();
    let hal = StallingHal {
        inner: sim,
        reads: 0,
        stall_at: STALL_AT,
        stall: Duration::from_millis(stall_ms),
    };
    let mut cycle = Cycle::with_defaults(hal, model, initial, 1).unwrap();
    let (_non_rt, mut rt_end) = channels();
    let (_states, _rx) = state_channel(rt_end.shared.clone());
    let mut trace: Trace = Vec::with_capacity(CYCLES as usize + 1);
    let mut publish = |s: &StateV3| trace.push((s.missed_deadlines, s.robot_state, s.fault_code));
    run_loop(
        &mut cycle,
        &mut rt_end,
        LoopPacing::Nanosleep {
            period_ns: 1_000_000,
            spin_ns: 0,
            warm: false,
            warm_compute: false,
        },
        Some(CYCLES),
        &mut publish,
    );
    trace
}

/// The cycle index (in the trace) whose message first shows the stall's misses: the one after
/// the stalled read (the trace starts at read 0).
fn first_after_stall() -> usize {
    STALL_AT as usize + 1
}

/// Cycles either side of the stall that must be free of other misses for a run to be judged:
/// a cycle that makes its deadline ends a run, so a miss farther away cannot join the stall's.
const QUIET: usize = 3;

/// Runs `stall_ms` until the machine left the stall's neighbourhood alone (no miss in the
/// `QUIET` cycles before and after it, no fault before it), returns (misses counted at the
/// stall, the trace up to `QUIET` cycles after it). Misses far from the stall are the host's
/// and do not touch the property (a run of misses only adds up with adjacent ones).
fn measured(stall_ms: u64) -> (u64, Trace) {
    for attempt in 1..=10 {
        let mut trace = run_with_stall(stall_ms);
        let k = first_after_stall();
        let at = trace[k].0 - trace[k - 1].0;
        let before = trace[k - 1].0 - trace[k - QUIET].0;
        let after = trace[k + QUIET].0 - trace[k].0;
        let faulted_before = trace[..k].iter().any(|c| c.2 != 0);
        if before == 0 && after == 0 && !faulted_before {
            trace.truncate(k + QUIET + 1);
            return (at, trace);
        }
        eprintln!(
            "attempt {attempt}: the machine missed {before} deadline(s) just before and {after} \
             just after the {stall_ms} ms stall (fault before it: {faulted_before}); repeating"
        );
    }
    panic!("the machine kept stalling this test's RT thread next to the stall: 10 attempts");
}

#[test]
fn a_stall_is_counted_exactly_and_only_twenty_consecutive_misses_stop_the_robot() {
    // As osifd's RT thread, when permitted (SCHED_FIFO on the last core; best effort otherwise).
    let granted = osif_rt::setup_current_thread(&RtSettings {
        sched_fifo: true,
        cpu: None,
        priority: 80,
        realtime: Realtime::Ignore,
        stack_kib: 1024,
        timer_slack_ns: 1,
    })
    .unwrap();
    eprintln!("RT setup: {granted:?}");
    let fault_code = |t: &Trace| t.iter().find(|c| c.2 != 0).map(|c| c.2);

    // A 5 ms stall: exactly 5 missed deadlines, counted at the next cycle; the robot runs on.
    let (n, t) = measured(5);
    assert_eq!(n, 5, "a 5 ms stall misses exactly 5 deadlines");
    assert_eq!(fault_code(&t), None, "5 misses do not stop the robot");

    // 19 consecutive misses: still below the limit.
    let (n, t) = measured(19);
    assert_eq!(n, 19);
    assert_eq!(
        fault_code(&t),
        None,
        "19 consecutive misses do not stop the robot"
    );
    assert!(
        t.iter().all(|c| c.1 != RobotStateCode::Fault as u32),
        "never in Fault"
    );

    // 20: the robot is stopped at the first cycle after the stall, with the missed-run fault.
    let (n, t) = measured(20);
    assert_eq!(n, 20);
    let k = first_after_stall();
    assert!(
        t[..k].iter().all(|c| c.2 == 0),
        "no fault before the stall was seen"
    );
    let code = t[k].2;
    assert_ne!(code, 0, "20 consecutive misses stop the robot at once");
    assert_eq!(
        osif_msgs::FaultKind::from_u32(code),
        Some(osif_msgs::FaultKind::DeadlineMissed),
        "the missed-deadline fault (code {code}: {:?})",
        osif_msgs::fault_description(code)
    );
    assert_eq!(t[k].1, RobotStateCode::Fault as u32);
    assert!(
        t[k..].iter().all(|c| c.1 == RobotStateCode::Fault as u32),
        "the fault stays latched"
    );
}

//! # osif-rt: the real-time core of osifd
//!
//! Everything that runs on the RT thread, and the boundary it talks across:
//!
//! ```text
//! ┌──────────────── RT thread (run_loop) ────────────────────┐   ┌── non-RT threads ─────────┐
//! │ wait (HAL clock | clock_nanosleep ABSTIME | lockstep)     │   │ service (osifd's svc):     │
//! │ read → commands (SPSC) → Cycle: controller → guard → write│◄──│  commands, lease,          │
//! │ → state message → timing → atomics                        │   │  setpoints, events, log    │
//! │ state → SPSC ring ────────────────────────────────────────┼──►│ publisher: ring → iceoryx2 │
//! └───────────────────────────────────────────────────────────┘   └────────────────────────────┘
//! ```
//!
//! * [`cycle`]: one control cycle (the robot state machine, the controller, the safety guard as
//!   the single choke point, the state message): the same code in osifd and in the in-process
//!   experiments of `osif-lab`.
//! * [`run_loop`](mod@run_loop): the paced loop around a cycle.
//! * [`channels`]: what crosses the RT boundary (wait-free SPSC queues and atomics), named by
//!   the side that calls it (`write_from_non_rt`, `read_from_rt`).
//! * [`timing`]: allocation-free histograms of wake-up latency and compute time.
//! * [`os`]: the OS side of real time (mlockall, affinity, SCHED_FIFO, stack prefault).
//! * [`thread`]: starting the RT thread and the publisher thread (setup).
//!
//! **RT-safe** in a doc means: no allocation, lock, logging, panic or syscall other than the
//! clock and the HAL. Everything in `cycle`, `run_loop`, `channels`' RT side and `timing`'s
//! `record` is; `os` and `thread` are setup. The RT thread never calls iceoryx2: iceoryx2 0.10
//! allocates per loaned sample, so the publisher thread does it.

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod channels;
pub mod codes;
pub mod cycle;
pub mod os;
pub mod run_loop;
pub mod thread;
pub mod timing;

pub use cycle::{Cycle, RobotState};
pub use os::{
    Realtime, RtGranted, RtSettings, RtSetupError, choose_rt_core, default_rt_core,
    format_cpu_list, isolated_cores, keep_off_core, parse_cpu_list, pause,
    set_service_thread_priority, set_thread_affinity, setup_current_thread, thread_affinity,
};
pub use run_loop::{LoopExit, LoopPacing, SHUTDOWN_HOLD_CYCLES, run_loop};

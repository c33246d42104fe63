//! # osifd, the osif daemon
//!
//! * [`config`]: the typed TOML configuration (validated before anything starts).
//! * [`rt`]: **the real-time thread** — OS setup and the paced loop around
//!   [`rt::cycle::Cycle`] (read → commands → controller → guard → write → publish). Everything
//!   under `rt/` is RT-safe after setup: no allocation, lock, logging or blocking call.
//! * [`channels`]: what crosses the RT boundary (wait-free SPSC queues and atomics).
//! * [`svc`]: the non-RT service thread — iceoryx2 command server, lease, setpoints, state
//!   events, the log of RT events, the systemd notifications.
//! * [`daemon`]: setup glue: config → HAL, model, controller, guard → threads.

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod access;
pub mod channels;
pub mod config;
pub mod daemon;
pub mod ipc;
pub mod rt;
pub mod svc;

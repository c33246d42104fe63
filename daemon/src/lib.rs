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

pub mod access;
pub mod channels;
pub mod config;
pub mod daemon;
pub mod ipc;
pub mod rt;
pub mod svc;

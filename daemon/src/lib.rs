//! # osifd, the osif daemon
//!
//! The RT thread, the control cycle and the RT boundary are the `osif-rt` crate; the iceoryx2
//! service openers are `osif_msgs::ipc`. This crate is everything around them:
//!
//! * [`config`]: the typed TOML configuration (validated before anything starts).
//! * [`svc`]: the non-RT service thread — iceoryx2 command server, lease, setpoints, state
//!   events, the log of RT events, the systemd notifications.
//! * [`daemon`]: setup glue: config → HAL, model, controller, guard → the RT and publisher
//!   threads (`osif_rt::thread`) → the service thread.

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod config;
pub mod daemon;
pub mod svc;

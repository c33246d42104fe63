//! osif-client: the typed client of `osifd` over iceoryx2 (the `osif` CLI, `osif-cli`, is built
//! on it). It depends on the wire types, iceoryx2, thiserror and libc: nothing of the controller,
//! the RT core, the daemon or a robot's HAL.
//!
//! - [`Client`] — one connection per process: commands with a bounded reply wait
//!   (`COMMAND_REPLY_TIMEOUT_MS`), the lease ([`Client::acquire_lease`], [`LeaseKeeper`] renewing
//!   at 20 Hz from the caller's loop, [`Client::release_lease`]), the state stream
//!   ([`StateStream`], drained every 1 ms, counting `seq` gaps and daemon restarts).
//! - [`task::run_task`] — a probe or assembly from start to outcome, mapped onto [`Error`].
//! - [`csv`] — PlotJuggler-readable recording of every state sample, and reading it back.
//! - [`mcap`] — the same recording as MCAP (JSON-schema'd `json` messages) for Foxglove and
//!   PlotJuggler.
//! - [`metrics`] — the contact figures of merit from ground truth (impact peak, estimate lag, …).
//!
//! iceoryx2 `ipc` ports are `!Send`: everything of one [`Client`] runs on one thread. Ctrl-C and
//! SIGTERM are caught by iceoryx2's signal handler (installed with the node); the client's
//! loops sleep through [`Client::sleep`] and end with [`Error::Interrupted`] (after stopping the
//! task and releasing the lease) or, for recordings, normally.
//!
//! Every error has a process exit code ([`Error::exit_code`], table in [`error::exit`]).

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod client;
pub mod csv;
pub mod error;
pub mod mcap;
pub mod metrics;
pub mod scan;
pub mod task;

pub use client::{
    COMMAND_REPLY_TIMEOUT, Client, DRAIN_BUDGET, Lease, LeaseKeeper, POLL_INTERVAL,
    STATE_SILENCE_LIMIT, ServiceNames, StateStream,
};
pub use error::{Error, exit};
pub use task::{Progress, TaskRequest, TaskSummary, run_task};

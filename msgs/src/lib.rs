//! osif wire types: the `#[repr(C)]` payloads, service names and QoS numbers that `osifd` and
//! its clients share over iceoryx2 0.10 shared memory.
//!
//! Without feature `ipc` this crate is `no_std` plain values and pure functions: no threads, no
//! logging, no allocation, no iceoryx2 ports (iceoryx2 only for the `ZeroCopySend` derive).
//! Feature `ipc` adds the module `ipc`: the service openers and the iceoryx2-root check (std,
//! setup only).
//!
//! # Services
//!
//! | service | pattern | payload | writer → reader | rate |
//! |---|---|---|---|---|
//! | [`STATE_SERVICE`] `osif/state` | publish-subscribe | [`StateV3`] | daemon publisher thread → clients | every 1 ms cycle |
//! | [`COMMAND_SERVICE`] `osif/command` | request-response | [`CommandV2`] → [`ReplyV1`] | client → daemon (non-RT thread) → client | on demand |
//! | [`SETPOINT_SERVICE`] `osif/setpoint` | publish-subscribe, last value wins | [`SetpointV1`] | lease holder → daemon | while a task runs |
//! | [`STATE_EVENT_SERVICE`] `osif/state-event` | event | — | daemon non-RT thread → clients | [`STATE_EVENT_RATE_HZ`] |
//! | [`WAKE_SERVICE`] `osif/wake` | event | — | clients → daemon non-RT thread | after each setpoint or command |
//!
//! A client that publishes a setpoint or sends a command then notifies [`WAKE_SERVICE`]: the
//! daemon's service thread waits on it and forwards the setpoint to the RT thread at once (event
//! wake-up, ~60 µs here) instead of at its next poll ([`WAKE_POLL_INTERVAL_US`], the bound for a
//! client that does not notify). The RT thread applies it at the start of its next cycle.
//!
//! A client that wants to *wait* for new state (instead of busy polling the subscriber) waits on a
//! listener of [`STATE_EVENT_SERVICE`] (`timed_wait`, never an unbounded wait) and then drains the
//! [`STATE_SERVICE`] subscriber. No iceoryx2 call runs on the RT thread (a notify costs ~21 µs,
//! a `send()` ~1–4 µs, and iceoryx2 0.10 allocates per loaned sample): the RT thread hands each
//! state to the publisher thread through a wait-free ring, the publisher thread sends it, and
//! the service thread notifies at [`STATE_EVENT_RATE_HZ`], plus [`STATE_EVENT_CHANGED`]
//! whenever the robot state, task, phase or fault changed.
//!
//! # QoS (both sides must use these numbers)
//!
//! iceoryx2 checks on `open` that the existing service satisfies what the opener asks for, and the
//! creator fixes the numbers. Use the constants below on both sides (`open_or_create`), so it does
//! not matter who starts first.
//!
//! **State** ([`STATE_SERVICE`]): [`STATE_MAX_PUBLISHERS`] = 1 (only the daemon),
//! [`STATE_MAX_SUBSCRIBERS`] = 16 (CLI, plotters, recorders, tests at once),
//! [`STATE_HISTORY_SIZE`] = 1 (a subscriber that joins gets the latest state at once),
//! [`STATE_SUBSCRIBER_BUFFER_SIZE`] = 64 (64 ms of samples: a recorder polling every few ms
//! loses none; a slower one just sees gaps in [`StateV3::seq`]), [`STATE_SUBSCRIBER_MAX_BORROWED_SAMPLES`] = 2,
//! [`STATE_PUBLISHER_MAX_LOANED_SAMPLES`] = 1 (the publisher thread loans, writes and sends one
//! sample at a time), [`STATE_SAFE_OVERFLOW`] = true (a full subscriber buffer drops its oldest
//! sample; the publisher never blocks on a slow client). Publisher side, additionally:
//! backpressure `DiscardData` (irrelevant with safe overflow, but never `RetryUntilDelivered`: a
//! publisher blocked on a slow client would fill the RT thread's state ring).
//!
//! **Setpoint** ([`SETPOINT_SERVICE`]): [`SETPOINT_MAX_PUBLISHERS`] = [`COMMAND_MAX_CLIENTS`] (any
//! client may publish; the daemon applies only the lease holder's), [`SETPOINT_MAX_SUBSCRIBERS`] =
//! 2 (the daemon and one monitor), [`SETPOINT_HISTORY_SIZE`] = 1, [`SETPOINT_SUBSCRIBER_BUFFER_SIZE`]
//! = 1 and safe overflow: last value wins. Each publisher has its own connection, so the daemon
//! drains the subscriber with `while let Some(s) = sub.receive()?` and keeps the last sample that
//! passes [`SetpointV1::validate`], carries the lease token and has a newer `seq`.
//!
//! **Command** ([`COMMAND_SERVICE`]): [`COMMAND_MAX_SERVERS`] = 1 (the daemon),
//! [`COMMAND_MAX_CLIENTS`] = 8, [`COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT`] = 2 (a client waits for
//! its reply; 2 lets a `Stop` overtake a pending request), [`COMMAND_MAX_LOANED_REQUESTS`] = 1,
//! [`COMMAND_MAX_RESPONSE_BUFFER_SIZE`] = 2, safe overflow for requests and responses (the daemon
//! never blocks on a client that stopped reading; the active-request limit bounds every request
//! queue anyway), fire-and-forget requests enabled (a `Stop` from a client that exits at once
//! still reaches the daemon). A client waits at most [`COMMAND_REPLY_TIMEOUT_MS`] for its reply.
//!
//! **State event** ([`STATE_EVENT_SERVICE`]): [`STATE_EVENT_MAX_NOTIFIERS`] = 1,
//! [`STATE_EVENT_MAX_LISTENERS`] = 16, [`STATE_EVENT_ID_MAX_VALUE`] = 3, event ids
//! [`STATE_EVENT_NEW_STATE`], [`STATE_EVENT_CHANGED`] and [`STATE_EVENT_NOTIFIER_DEAD`] (set as
//! the service's `notifier_dead_event`, emitted when a dead daemon is cleaned up).
//!
//! **Wake** ([`WAKE_SERVICE`]): [`WAKE_MAX_NOTIFIERS`] = [`STATE_MAX_SUBSCRIBERS`],
//! [`WAKE_MAX_LISTENERS`] = 2, [`WAKE_EVENT_ID_MAX_VALUE`] = 1, clients notify
//! [`WAKE_EVENT_INPUT`].
//!
//! Every service: `max_nodes` = [`MAX_NODES`].
//!
//! # Units and frames
//!
//! SI units everywhere (m, s, rad, N, N m); field names carry the unit where it is not obvious
//! (`hold_s`, `depth_m`, `*_ns`). O is the robot base frame (`panda_link0`, z up, gravity -z); the
//! TCP is the flange plus the configured tool offset. Frames are in the names: `o_p_tcp` is the
//! TCP position in O, `o_q_tcp` its orientation, `o_v_tcp` / `o_omega_tcp` its twist; a `_o`
//! suffix on a wrench (`f_ext_hat_o`) means "expressed in O". Wrenches are
//! `[fx, fy, fz, mx, my, mz]`, the wrench the environment exerts on the robot, moments about the
//! TCP. Quaternions are `[x, y, z, w]`. A task approaches along its direction d
//! ([`StateV3::task_direction_o`], base -z by default); the scalar contact force
//! `f_hat = -d · f_ext_hat_o[0..3]` (the surface pushes the robot back) is >= 0 when pressing, and
//! heights (`z_c_latched`, the travel) are coordinates along -d.
//!
//! # Versioning
//!
//! Each payload has a versioned iceoryx2 type name (`osif::StateV3`, …) which iceoryx2 compares
//! when a port opens a service, together with size and alignment. Rules:
//! - a change of layout (a field added, removed, reordered, resized or retyped) makes a new type
//!   (`StateV1` became `StateV2`, type name `osif::StateV2`, when the setpoint accounting was
//!   added), and bumps [`WIRE_VERSION`];
//! - a change of meaning without a layout change (a new code, a changed unit or range) bumps
//!   [`WIRE_VERSION`] only. Every payload carries `wire_version`; the daemon refuses a command of
//!   another version with [`RefusalReason::VersionMismatch`], and clients check
//!   [`StateV3::check_version`].
//!
//! Codes are raw `u32` on the wire and decoded with `from_u32` (an unknown code is a
//! [`DecodeError`], never undefined behaviour).
//!
//! # Access
//!
//! iceoryx2 0.10 has no access-rights management: the shared memory and the service files are
//! created with the daemon's user and only processes of the same Unix user can open them. Run the
//! daemon and its clients as one user (and with systemd, `RemoveIPC=no`, or systemd deletes the
//! shared memory when that user's last session ends).

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![deny(missing_docs)]
#![cfg_attr(not(feature = "ipc"), no_std)]

#[cfg(feature = "ipc")]
pub mod ipc;

mod codes;
mod payloads;
mod validate;

pub use codes::{
    CommandKind, DecodeError, DirectionFrame, FieldId, ModeCode, MoveInterpolation, MoveTarget,
    RefusalReason, RobotStateCode, TaskId,
};
pub use codes::{
    ControllerFaultCode, FaultKind, TaskOutcomeCode, TaskPhaseCode, fault_description,
};
pub use codes::{RobotFaultCode, RobotModeCode, robot_fault_name, robot_mode_name};
pub use payloads::{
    CommandV2, MoveParamsV1, PayloadV1, ReplyV1, SetpointV1, StateV3, TaskParamsV2,
};
pub use validate::{
    CONTACT_FORCE_RANGE, JOINT_RANGE, K_E_MAX_RANGE, PAYLOAD_COM_RANGE, PAYLOAD_MASS_RANGE,
    POSITION_RANGE, Refusal, TaskLimits, UNIT_TOLERANCE,
};

/// Version of the wire protocol (layouts and code meanings). See the crate docs, "Versioning".
///
/// 2: `StateV2` (setpoint accounting), [`RefusalReason::StaleSequence`], task outcome
/// `tare-in-contact`, closed parameter ranges in [`TaskLimits`].
///
/// 3: the task direction and clearance (`TaskParamsV2`), moves and payloads (`CommandV2` with
/// [`MoveParamsV1`] and [`PayloadV1`], `Move`/`SetPayload`), [`StateV3`] (direction, contact point,
/// move progress, payload), [`RefusalReason::Unreachable`], task phases `clear`/`moving`/
/// `stopping`, outcomes `unexpected-contact`/`payload-detected`.
///
/// 4: a task's stiffest expected surface, [`TaskParamsV2::k_e_max_n_per_m`] (the block's
/// reserved bytes; 0 keeps the daemon's), [`FieldId::KeMax`].
pub const WIRE_VERSION: u32 = 4;

/// Joints of the arm (Franka Panda).
pub const DOF: usize = 7;

/// Publish-subscribe service of [`StateV3`], published every control cycle.
pub const STATE_SERVICE: &str = "osif/state";
/// Request-response service of [`CommandV2`] / [`ReplyV1`].
pub const COMMAND_SERVICE: &str = "osif/command";
/// Publish-subscribe service of [`SetpointV1`] (last value wins).
pub const SETPOINT_SERVICE: &str = "osif/setpoint";
/// Event service to wait for new state without busy polling.
pub const STATE_EVENT_SERVICE: &str = "osif/state-event";
/// Event service clients notify after a setpoint or a command, to wake the daemon's service
/// thread at once.
pub const WAKE_SERVICE: &str = "osif/wake";

/// `max_nodes` of every osif service: the daemon plus up to [`STATE_MAX_SUBSCRIBERS`] client
/// processes, with room for a process that is being cleaned up.
pub const MAX_NODES: usize = 24;

/// State: publishers (the daemon only).
pub const STATE_MAX_PUBLISHERS: usize = 1;
/// State: subscribers.
pub const STATE_MAX_SUBSCRIBERS: usize = 16;
/// State: history delivered to a subscriber that joins (the latest sample).
pub const STATE_HISTORY_SIZE: usize = 1;
/// State: per-subscriber buffer, samples (64 ms at 1 kHz: a recorder on a loaded machine
/// that wakes every millisecond or so loses nothing; 4 lost samples under load).
pub const STATE_SUBSCRIBER_BUFFER_SIZE: usize = 64;
/// State: samples a subscriber may hold at once.
pub const STATE_SUBSCRIBER_MAX_BORROWED_SAMPLES: usize = 2;
/// State: samples the publisher loans at once (publisher builder `max_loaned_samples`).
pub const STATE_PUBLISHER_MAX_LOANED_SAMPLES: usize = 1;
/// State: a full subscriber buffer drops its oldest sample instead of blocking the publisher.
pub const STATE_SAFE_OVERFLOW: bool = true;

/// Setpoint: publishers (any client; only the lease holder's samples are applied).
pub const SETPOINT_MAX_PUBLISHERS: usize = COMMAND_MAX_CLIENTS;
/// Setpoint: subscribers (the daemon and one monitor).
pub const SETPOINT_MAX_SUBSCRIBERS: usize = 2;
/// Setpoint: history (the latest setpoint reaches a daemon that (re)subscribes).
pub const SETPOINT_HISTORY_SIZE: usize = 1;
/// Setpoint: per-subscriber buffer, samples per publisher connection (last value wins).
pub const SETPOINT_SUBSCRIBER_BUFFER_SIZE: usize = 1;
/// Setpoint: samples a subscriber may hold at once.
pub const SETPOINT_SUBSCRIBER_MAX_BORROWED_SAMPLES: usize = 1;
/// Setpoint: overwrite the unread setpoint with the newer one.
pub const SETPOINT_SAFE_OVERFLOW: bool = true;

/// Command: servers (the daemon only).
pub const COMMAND_MAX_SERVERS: usize = 1;
/// Command: clients.
pub const COMMAND_MAX_CLIENTS: usize = 8;
/// Command: requests a client may have in flight.
pub const COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT: usize = 2;
/// Command: requests a client may loan at once.
pub const COMMAND_MAX_LOANED_REQUESTS: usize = 1;
/// Command: responses buffered per client.
pub const COMMAND_MAX_RESPONSE_BUFFER_SIZE: usize = 2;
/// Command: responses a client may hold at once per pending request.
pub const COMMAND_MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE: usize = 1;
/// Command: safe overflow for requests.
pub const COMMAND_SAFE_OVERFLOW_FOR_REQUESTS: bool = true;
/// Command: safe overflow for responses (the daemon never blocks on a slow client).
pub const COMMAND_SAFE_OVERFLOW_FOR_RESPONSES: bool = true;
/// Command: requests reach the daemon even if the client dropped the pending response.
pub const COMMAND_FIRE_AND_FORGET: bool = true;
/// Command: how long a client waits for its reply before reporting the daemon unresponsive, ms.
pub const COMMAND_REPLY_TIMEOUT_MS: u64 = 500;

/// State event: notifiers (the daemon only).
pub const STATE_EVENT_MAX_NOTIFIERS: usize = 1;
/// State event: listeners.
pub const STATE_EVENT_MAX_LISTENERS: usize = 16;
/// State event: largest event id used.
pub const STATE_EVENT_ID_MAX_VALUE: usize = 3;
/// State event id: new state samples were published since the last notification.
pub const STATE_EVENT_NEW_STATE: usize = 0;
/// State event id: robot state, task, task phase, outcome or fault code changed.
pub const STATE_EVENT_CHANGED: usize = 1;
/// State event id: the daemon's notifier was found dead (service `notifier_dead_event`).
pub const STATE_EVENT_NOTIFIER_DEAD: usize = 2;
/// State event: rate at which the daemon notifies [`STATE_EVENT_NEW_STATE`], Hz.
pub const STATE_EVENT_RATE_HZ: u32 = 100;

/// Wake: notifiers (one per client process: a client that finds none free still works, at the
/// daemon's poll interval).
pub const WAKE_MAX_NOTIFIERS: usize = STATE_MAX_SUBSCRIBERS;
/// Wake: listeners (the daemon, and one spare so a restarting daemon can open it while the old
/// one is being cleaned up).
pub const WAKE_MAX_LISTENERS: usize = 2;
/// Wake: largest event id (clients use [`WAKE_EVENT_INPUT`]).
pub const WAKE_EVENT_ID_MAX_VALUE: usize = 1;
/// Wake event id: a setpoint was published or a command sent.
pub const WAKE_EVENT_INPUT: usize = 0;
/// Wake: the longest the daemon's service thread goes without polling commands and setpoints
/// (for clients that do not notify), µs.
pub const WAKE_POLL_INTERVAL_US: u64 = 1000;

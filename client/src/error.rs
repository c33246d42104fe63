//! The client's one error enum, and the process exit code of each variant.

use std::fmt;

use osif_msgs::{CommandKind, DecodeError, FaultKind, FieldId, RefusalReason, TaskOutcomeCode};

use crate::task::TaskSummary;

/// Exit codes of the `osif` binary (also documented in `osif --help`).
pub mod exit {
    /// The command (or task) completed.
    pub const OK: i32 = 0;
    /// Any other error: I/O, a malformed CSV, a plot that failed, an IPC failure.
    pub const OTHER: i32 = 1;
    /// Command-line usage error (clap's own code).
    pub const USAGE: i32 = 2;
    /// The daemon refused the command (reason and field printed).
    pub const REFUSED: i32 = 3;
    /// The task was aborted (the abort reason printed).
    pub const ABORTED: i32 = 4;
    /// The robot faulted (the fault printed).
    pub const FAULT: i32 = 5;
    /// The client's own wait exceeded the task's timeout plus a margin.
    pub const TIMEOUT: i32 = 6;
    /// No daemon: the command service does not exist, has no server, or did not reply in time.
    pub const NO_DAEMON: i32 = 7;
    /// The daemon restarted (instance id changed), stopped publishing state for 1 s, stopped
    /// answering lease renewals, or dropped this client's lease.
    pub const DAEMON_LOST: i32 = 8;
    /// Interrupted by Ctrl-C / SIGTERM (the task was stopped and the lease released).
    pub const INTERRUPTED: i32 = 130;

    use osif_msgs::TaskOutcomeCode;

    /// The exit code of a task that ended with `outcome`: [`OK`] when it completed, [`FAULT`]
    /// when it ended in a fault, [`ABORTED`] for every other abort (and for a task still
    /// running, which a finished run should not be).
    #[must_use]
    pub const fn for_outcome(outcome: TaskOutcomeCode) -> i32 {
        match outcome {
            TaskOutcomeCode::Completed => OK,
            TaskOutcomeCode::Fault => FAULT,
            _ => ABORTED,
        }
    }
}

/// Everything the client library can fail with. `Display` starts with the variant's name.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// No daemon answers: the service does not exist, no server is connected, or no reply
    /// arrived within `COMMAND_REPLY_TIMEOUT_MS`.
    #[error("NoDaemon: {0}")]
    NoDaemon(String),
    /// The daemon refused a command.
    #[error("{}", refused_text(*.command, *.reason, *.field))]
    Refused {
        /// The command that was refused.
        command: CommandKind,
        /// Why.
        reason: RefusalReason,
        /// The parameter at fault, or [`FieldId::None`].
        field: FieldId,
    },
    /// The task was aborted by the daemon (any abort reason except a fault).
    #[error("Aborted: {} ({})", .outcome.describe(), .outcome.as_str())]
    Aborted {
        /// The abort reason.
        outcome: TaskOutcomeCode,
        /// What the task did until then.
        summary: Box<TaskSummary>,
    },
    /// The task ended with an outcome code this build does not know.
    #[error("Aborted: unknown task outcome code {code}")]
    UnknownOutcome {
        /// The raw `task_outcome`.
        code: u32,
        /// What the task did until then.
        summary: Box<TaskSummary>,
    },
    /// The robot faulted during the task (or the task aborted with outcome `fault`).
    #[error("{}", fault_text(*.fault_code))]
    Fault {
        /// The latched `fault_code` (decode with [`FaultKind::from_u32`]).
        fault_code: u32,
        /// What the task did until then.
        summary: Box<TaskSummary>,
    },
    /// The client waited longer than the task's timeout plus a margin without an outcome.
    #[error("Timeout: no task outcome after {waited_s:.1} s (task timeout {timeout_s:.1} s)")]
    Timeout {
        /// How long the client waited (daemon time), s.
        waited_s: f64,
        /// The task's own timeout, s.
        timeout_s: f64,
    },
    /// The daemon's instance id changed: it restarted, and its lease and task are gone.
    #[error(
        "DaemonRestarted: osifd restarted (instance id {old:#018x} became {new:#018x}): any task and lease of this client are gone; `osif status` shows the new daemon"
    )]
    DaemonRestarted {
        /// The instance id the client started with.
        old: u64,
        /// The new one.
        new: u64,
    },
    /// The daemon stopped publishing state.
    #[error(
        "DaemonLost: {0}: osifd stopped, restarted or stalled; any task and lease of this client are gone (a live osifd holds the arm once the lease expires)"
    )]
    DaemonLost(String),
    /// The daemon no longer accepts this client's lease (it expired or was taken over).
    #[error("LeaseLost: the daemon refused to renew the lease: {} ({})", .0.describe(), .0.as_str())]
    LeaseLost(RefusalReason),
    /// Ctrl-C or SIGTERM arrived; the running task was stopped and the lease released.
    #[error("Interrupted: termination requested (Ctrl-C / SIGTERM)")]
    Interrupted,
    /// A payload from the daemon did not decode (unknown code, other wire version).
    #[error("Protocol: {0}")]
    Protocol(#[from] DecodeError),
    /// An iceoryx2 call failed.
    #[error("Ipc: {what}: {detail}")]
    Ipc {
        /// What the client was doing.
        what: &'static str,
        /// The iceoryx2 error.
        detail: String,
    },
    /// Reading or writing a file failed.
    #[error("Io: {what}: {source}")]
    Io {
        /// What the client was doing (names the file).
        what: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A CSV file could not be parsed.
    #[error("Csv: {path}: line {line}: {msg}")]
    Csv {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// Drawing the plot failed.
    #[error("Plot: {0}")]
    Plot(String),
    /// Starting, watching or stopping the daemon process (`osif demo`) failed.
    #[error("DaemonProcess: {0}")]
    DaemonProcess(String),
}

fn refused_text(command: CommandKind, reason: RefusalReason, field: FieldId) -> String {
    let mut s = format!(
        "Refused: {} was refused: {} ({})",
        command.as_str(),
        reason.describe(),
        reason.as_str()
    );
    if field != FieldId::None {
        s.push_str(&format!(
            "; field: {} ({})",
            field.describe(),
            field.as_str()
        ));
    }
    s
}

/// `"<name> (joint N): <sentence>"` for a fault code, or the raw code when unknown.
#[must_use]
pub fn fault_text(fault_code: u32) -> String {
    match FaultKind::from_u32(fault_code) {
        Some(FaultKind::None) => {
            "Fault: the task ended with a fault (no fault code latched)".into()
        }
        Some(kind) => format!("Fault: {kind}: {} (code {fault_code})", kind.describe()),
        None => format!("Fault: unknown fault code {fault_code}"),
    }
}

impl Error {
    /// The `osif` process exit code for this error (see [`exit`]).
    #[must_use]
    pub fn exit_code(&self) -> i32 {
        match self {
            Self::NoDaemon(_) | Self::DaemonProcess(_) => exit::NO_DAEMON,
            Self::Refused { .. } => exit::REFUSED,
            Self::Aborted { outcome, .. } => exit::for_outcome(*outcome),
            Self::UnknownOutcome { .. } => exit::ABORTED,
            Self::Fault { .. } => exit::for_outcome(TaskOutcomeCode::Fault),
            Self::Timeout { .. } => exit::TIMEOUT,
            Self::DaemonRestarted { .. } | Self::DaemonLost(_) | Self::LeaseLost(_) => {
                exit::DAEMON_LOST
            }
            Self::Interrupted => exit::INTERRUPTED,
            Self::Protocol(_)
            | Self::Ipc { .. }
            | Self::Io { .. }
            | Self::Csv { .. }
            | Self::Plot(_) => exit::OTHER,
        }
    }

    /// The task summary carried by `Aborted` and `Fault`.
    #[must_use]
    pub fn summary(&self) -> Option<&TaskSummary> {
        match self {
            Self::Aborted { summary, .. }
            | Self::Fault { summary, .. }
            | Self::UnknownOutcome { summary, .. } => Some(summary),
            _ => None,
        }
    }

    pub(crate) fn ipc<E: fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> Self {
        move |e| {
            let detail = format!("{e:?}");
            if is_permission_failure(&detail) || ipc_root_denied() {
                Self::Ipc {
                    what,
                    detail: format!("{detail}: {PERMISSION_HINT}"),
                }
            } else {
                Self::Ipc { what, detail }
            }
        }
    }

    /// Maps an I/O error about `what` (it names the file) into [`Error::Io`].
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> Self {
        let what = what.into();
        move |source| Self::Io { what, source }
    }
}

/// What a permission failure of iceoryx2 means for an osif client.
pub const PERMISSION_HINT: &str = "permission denied: osifd's iceoryx2 shared memory and service \
files (/dev/shm/iox2_*, /tmp/iceoryx2) belong to the Unix user osifd runs as, and iceoryx2 has \
no other access control; run osif as that user (e.g. `sudo -u osif osif status`), or remove \
another user's leftovers as that user";

/// Whether an iceoryx2 error (its `Debug` text) is a permission failure.
fn is_permission_failure(detail: &str) -> bool {
    detail.contains("InsufficientPermissions") || detail.contains("PermissionDenied")
}

/// Whether this user may not create files in iceoryx2's root directory or its `nodes` and
/// `services` subdirectories (those that exist or cannot even be looked at). iceoryx2 0.10
/// reports that as `NodeCreationFailure::InternalError` (seen: `osif status` as another user
/// against osifd's 0700 root, `daemon/tests/who_may_command.rs`), so the error text alone
/// does not tell.
fn ipc_root_denied() -> bool {
    use std::os::unix::ffi::OsStrExt;
    let root = osif_msgs::ipc::access::ipc_root();
    [root.clone(), root.join("nodes"), root.join("services")]
        .iter()
        .any(|dir| match std::fs::metadata(dir) {
            Ok(_) => {
                let Ok(path) = std::ffi::CString::new(dir.as_os_str().as_bytes()) else {
                    return false;
                };
                // SAFETY: a NUL-terminated path that outlives the call; access(2) only reads it.
                unsafe { libc::access(path.as_ptr(), libc::W_OK | libc::X_OK) != 0 }
            }
            Err(e) => e.kind() == std::io::ErrorKind::PermissionDenied,
        })
}

#[cfg(test)]
mod permission_tests {
    use super::*;

    #[test]
    fn a_permission_failure_is_explained() {
        let e =
            Error::ipc("create node")(iceoryx2::node::NodeCreationFailure::InsufficientPermissions);
        let msg = e.to_string();
        assert!(
            msg.starts_with("Ipc: create node: InsufficientPermissions"),
            "{msg}"
        );
        assert!(msg.contains("run osif as that user"), "{msg}");
        assert_eq!(e.exit_code(), exit::OTHER);
        let e = Error::ipc("open the command service")(std::io::Error::from(
            std::io::ErrorKind::PermissionDenied,
        ));
        assert!(
            e.to_string()
                .contains("belong to the Unix user osifd runs as")
        );
        // Other failures are unchanged.
        let e = Error::ipc("create node")(iceoryx2::node::NodeCreationFailure::InternalError);
        assert_eq!(e.to_string(), "Ipc: create node: InternalError");
    }
}

"""The exceptions of the osif client. Every one is an `OsifError`; each message names what
failed and what to do about it."""

from __future__ import annotations

from typing import TYPE_CHECKING, Optional

from ._wire import CommandKind, FaultKind, FieldId, RefusalReason, TaskOutcomeCode, fault_description

if TYPE_CHECKING:  # pragma: no cover
    from .client import TaskResult


class OsifError(Exception):
    """Base class of every error the osif client raises."""


class NoDaemon(OsifError):
    """No osifd answers under the service prefix: its command service does not exist, has no
    server, or did not reply within `COMMAND_REPLY_TIMEOUT_MS`."""


class DaemonLost(OsifError):
    """The daemon that was there went away: it stopped publishing state, stopped answering
    lease renewals, or restarted (its instance id changed). A running task is over."""


class VersionMismatch(OsifError):
    """The daemon speaks another wire version than this package."""

    def __init__(self, expected: int, found: int) -> None:
        super().__init__(
            f"osifd speaks wire version {found}, this osif package speaks {expected}: "
            "install the osif Python package of the daemon's release"
        )
        self.expected = expected
        self.found = found


def _field_text(field: FieldId) -> str:
    return f"{field.kebab} ({field.describe()})"


class Refused(OsifError):
    """The daemon refused a command (or a setpoint). `reason` is a `RefusalReason`, `field`
    the `FieldId` it is about (`FieldId.NONE` when it is not about one parameter)."""

    def __init__(self, what: str, reason: RefusalReason, field: FieldId) -> None:
        text = f"{what} refused: {reason.kebab} ({reason.describe()})"
        if field != FieldId.NONE:
            text += f"; field {_field_text(field)}"
        super().__init__(text)
        self.what = what
        self.reason = reason
        self.field = field


class CommandRefused(Refused):
    """A command on `osif/command` was refused; `command` is its `CommandKind`."""

    def __init__(self, command: CommandKind, reason: RefusalReason, field: FieldId) -> None:
        super().__init__(command.kebab, reason, field)
        self.command = command


class SetpointRefused(Refused):
    """A setpoint on `osif/setpoint` was refused (the daemon reports it in the state stream:
    `last_setpoint_refused_seq`, `last_setpoint_refusal`, `last_setpoint_refusal_field`)."""

    def __init__(self, seq: int, reason: RefusalReason, field: FieldId) -> None:
        super().__init__(f"setpoint {seq}", reason, field)
        self.seq = seq


class LeaseLost(OsifError):
    """The daemon no longer honours this client's lease (it expired, another client took it
    after expiry, or the daemon restarted)."""

    def __init__(self, reason: RefusalReason) -> None:
        super().__init__(
            f"the lease was lost: renew-lease refused with {reason.kebab} ({reason.describe()})"
        )
        self.reason = reason


class TaskFailed(OsifError):
    """A task did not complete. `result` is what it got (outcome, forces, samples)."""

    def __init__(self, message: str, result: "TaskResult") -> None:
        super().__init__(message)
        self.result = result


class TaskAborted(TaskFailed):
    """The task was aborted; `outcome` is the abort reason (a `TaskOutcomeCode`)."""

    def __init__(self, outcome: TaskOutcomeCode, result: "TaskResult") -> None:
        super().__init__(
            f"{result.task.kebab} aborted: {outcome.kebab} ({outcome.describe()})", result
        )
        self.outcome = outcome


class RobotFault(TaskFailed):
    """The safety guard latched a fault; `fault` is its `FaultKind` (None for a code this
    package does not know), `joint` the joint (0-based) it is about. Send `recover()`."""

    def __init__(self, fault_code: int, result: "TaskResult") -> None:
        self.fault_code = fault_code
        self.fault: Optional[FaultKind] = FaultKind.decode(fault_code)
        described = fault_description(fault_code)
        self.joint: Optional[int] = described[1] if described else None
        if described is None:
            text = f"unknown fault code {fault_code}"
        else:
            text = described[0]
            if self.joint is not None:
                text += f" (joint {self.joint + 1})"
        super().__init__(
            f"{result.task.kebab} ended in a fault: code {fault_code}, {text}; "
            "send recover() to clear it",
            result,
        )


class TaskTimeout(TaskFailed):
    """No outcome within the task's `timeout` plus a margin of daemon time; the task was
    stopped."""

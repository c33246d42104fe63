"""`osif.Client`: osifd's commands, the lease, the state stream and live setpoints, over
iceoryx2's own Python bindings. The 1 kHz loop stays in the daemon; Python sends commands,
streams state and publishes setpoints.

Threads: a `Client` and its streams belong to the thread that made them; a `Lease` renews
from a background thread of its own and `Client.subscribe` calls back from one, each on its
own iceoryx2 node and ports.
"""

from __future__ import annotations

import itertools
import math
import random
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, List, Optional, Sequence, Tuple, Union

from . import _ipc
from . import _wire as w
from ._wire import (
    CommandKind,
    DirectionFrame,
    FaultKind,
    MoveInterpolation,
    MoveTarget,
    FieldId,
    ModeCode,
    RefusalReason,
    RobotStateCode,
    StateV3,
    TaskId,
    TaskOutcomeCode,
    TaskPhaseCode,
)
from .errors import (
    CommandRefused,
    DaemonLost,
    LeaseLost,
    NoDaemon,
    OsifError,
    RobotFault,
    SetpointRefused,
    TaskAborted,
    TaskTimeout,
    VersionMismatch,
)

#: A task direction: a unit vector (x, y, z) in the base frame, or "tool" (the TCP's z axis).
Direction = Union[Sequence[float], str]
#: Base -z, the default approach direction.
BASE_DOWN: Tuple[float, float, float] = (0.0, 0.0, -1.0)

#: No state sample for this long means the daemon is gone, s (the Rust client's limit).
STATE_SILENCE_LIMIT_S = 1.0
#: Lease renewal period, s: 20 Hz, while the daemon's lease lasts 250 ms by default.
LEASE_PERIOD_S = 0.05
#: Margin on top of a task's `timeout` before the client gives up on its own, s of daemon time.
TIMEOUT_MARGIN_S = 5.0


def _refusal(code: int) -> RefusalReason:
    """The reason of a refusal; a refusal carrying "accepted" or an unknown code is reported as
    `UNKNOWN_COMMAND` (as the Rust client does)."""
    r = RefusalReason.decode(code)
    return RefusalReason.UNKNOWN_COMMAND if r is None or r == RefusalReason.ACCEPTED else r


def _field(code: int) -> FieldId:
    """The field of a refusal (`NONE` for a code this package does not know)."""
    f = FieldId.decode(code)
    return FieldId.NONE if f is None else f


def _random_id() -> int:
    """A random, non-zero client id (what the daemon reports as `lease_holder_id`)."""
    return random.SystemRandom().getrandbits(64) or 1


class StateStream:
    """An iterator over `StateV3` samples (copies) of one subscriber, keeping count: samples
    received, gaps in `seq` (samples overwritten before they were read: the subscriber buffer
    holds `STATE_SUBSCRIBER_BUFFER_SIZE` = 64 ms), samples lost, daemon restarts.

    With `decimation` N > 1 the iterator yields only samples whose `seq` is a multiple of N
    (every N ms of daemon time); the counts cover every sample. Iteration raises `DaemonLost`
    when no sample arrives for `silence_limit` s.
    """

    def __init__(self, client: "Client", decimation: int = 1, silence_limit: Optional[float] = None):
        if decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {decimation}")
        self._client = client
        self._sub = client._state.subscriber_builder().create()
        self.decimation = decimation
        self.silence_limit = client.silence_limit if silence_limit is None else silence_limit
        self.received = 0
        self.gaps = 0
        self.lost = 0
        self.restarts = 0
        self.instance_id: Optional[int] = None
        self.last_seq: Optional[int] = None
        self._last_arrival = time.monotonic()

    def try_next(self) -> Optional[StateV3]:
        """The next waiting sample (whatever the decimation), or None; never blocks."""
        sample = self._sub.receive()
        if sample is None:
            return None
        s = _ipc.copy_payload(StateV3, sample)
        if s.wire_version != w.WIRE_VERSION:
            raise VersionMismatch(w.WIRE_VERSION, s.wire_version)
        self._account(s)
        return s

    def _account(self, s: StateV3) -> None:
        self.received += 1
        self._last_arrival = time.monotonic()
        if self.instance_id is not None and self.instance_id != s.daemon_instance_id:
            self.restarts += 1
            self.last_seq = None
        self.instance_id = s.daemon_instance_id
        if self.last_seq is not None and s.seq > self.last_seq + 1:
            self.gaps += 1
            self.lost += s.seq - self.last_seq - 1
        self.last_seq = s.seq

    def silent_for(self) -> float:
        """Wall time since the last sample arrived (or since the stream was made), s."""
        return time.monotonic() - self._last_arrival

    def check_alive(self) -> None:
        """Raises DaemonLost when no sample arrived for `silence_limit`."""
        silent = self.silent_for()
        if silent >= self.silence_limit:
            raise DaemonLost(
                f"no state sample on {self._client.prefix}{w.STATE_SERVICE} for {silent:.1f} s: "
                "osifd was stopped or crashed"
            )

    def next(self, timeout: Optional[float] = None) -> Optional[StateV3]:
        """The next sample at the stream's decimation, waiting at most `timeout` s (None: until
        the silence limit raises DaemonLost). Returns None when `timeout` passed without one."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            s = self.try_next()
            if s is not None:
                if s.seq % self.decimation == 0:
                    return s
                continue
            self.check_alive()
            if deadline is not None and time.monotonic() >= deadline:
                return None
            time.sleep(_ipc.POLL_S)

    def drain(self) -> List[StateV3]:
        """Every sample waiting now, in order (whatever the decimation)."""
        out: List[StateV3] = []
        while True:
            s = self.try_next()
            if s is None:
                return out
            out.append(s)

    def __iter__(self) -> Iterator[StateV3]:
        return self

    def __next__(self) -> StateV3:
        s = self.next()
        assert s is not None  # without a timeout, next() returns a sample or raises
        return s

    def close(self) -> None:
        """Releases the subscriber."""
        if self._sub is not None:
            self._sub.delete()
            self._sub = None

    def __enter__(self) -> "StateStream":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Subscription:
    """A state stream delivered to a callback on a background thread (`Client.subscribe`).
    `stop()` ends it and re-raises what ended it early (the callback's exception, DaemonLost)."""

    def __init__(self, prefix: str, callback: Callable[[StateV3], Any], decimation: int, silence_limit: float):
        self.received = 0
        self.delivered = 0
        self.gaps = 0
        self.lost = 0
        self.error: Optional[BaseException] = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._args = (prefix, callback, decimation, silence_limit)
        self._thread = threading.Thread(target=self._run, name="osif-state-subscription", daemon=True)
        self._setup_error: Optional[BaseException] = None
        self._thread.start()
        self._ready.wait(10.0)
        # Only a failure to open the stream is raised here; what ends a running subscription
        # (the callback's exception, DaemonLost) is raised by stop(), even when it comes
        # before this thread got to look.
        if self._setup_error is not None:
            raise self._setup_error

    def _run(self) -> None:
        prefix, callback, decimation, silence_limit = self._args
        started = False
        try:
            with Client(prefix, silence_limit=silence_limit) as c, c.states(decimation) as stream:
                started = True
                self._ready.set()
                while not self._stop.is_set():
                    s = stream.next(timeout=0.05)
                    self.received, self.gaps, self.lost = stream.received, stream.gaps, stream.lost
                    if s is not None:
                        callback(s)
                        self.delivered += 1
        except BaseException as e:  # handed to the thread that calls stop()
            self.error = e
            if not started:
                self._setup_error = e
        finally:
            self._ready.set()

    @property
    def running(self) -> bool:
        """Whether the thread still runs."""
        return self._thread.is_alive()

    def stop(self) -> None:
        """Stops the thread; raises what ended it early, if anything did."""
        self._stop.set()
        self._thread.join()
        if self.error is not None:
            raise self.error

    def __enter__(self) -> "Subscription":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


class Lease:
    """The right to command the robot, held while the `with` block runs and renewed at
    `period` (20 Hz) from a background thread. A renewal refused or unanswered ends it:
    the next call that needs the lease raises LeaseLost / DaemonLost.

        with client.lease():
            client.probe(f_ref=30)
    """

    def __init__(self, client: "Client", period: float = LEASE_PERIOD_S):
        self._client = client
        self.period = period
        self.token = 0
        self.expires_in_ms = 0
        self.renewals = 0
        self.error: Optional[OsifError] = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    @property
    def held(self) -> bool:
        """Whether the lease is held and no renewal has failed."""
        return self.token != 0 and self.error is None

    def check(self) -> None:
        """Raises the error that ended the lease, if one did."""
        if self.error is not None:
            raise self.error

    def __enter__(self) -> "Lease":
        c = self._client
        if c._lease is not None:
            raise OsifError("this client already holds the lease (nested lease())")
        reply = c._command(CommandKind.ACQUIRE_LEASE)
        self.token = reply.lease_token
        self.expires_in_ms = reply.lease_expires_in_ms
        c._lease = self
        self._thread = threading.Thread(target=self._renew, name="osif-lease", daemon=True)
        self._thread.start()
        return self

    def _renew(self) -> None:
        c = self._client
        node = _ipc.node()
        port = _ipc.command_service(node, c.prefix).client_builder().create()
        wake = _ipc.wake_notifier(node, c.prefix)
        try:
            while not self._stop.wait(self.period):
                cmd = _ipc.command(c.client_id, self.token, c._next_seq(), CommandKind.RENEW_LEASE)
                try:
                    reply = _ipc.roundtrip(port, wake, cmd, "renew-lease")
                except NoDaemon as e:
                    self.error = DaemonLost(
                        f"osifd ({c.prefix or 'default names'}) stopped answering lease renewals ({e}): "
                        "it was stopped or crashed, and any task it ran is over"
                    )
                    return
                except OsifError as e:
                    self.error = e
                    return
                if not reply.accepted:
                    self.error = LeaseLost(_refusal(reply.reason))
                    return
                self.expires_in_ms = reply.lease_expires_in_ms
                self.renewals += 1
        finally:
            for p in (wake, port):
                if p is not None:
                    p.delete()

    def __exit__(self, *exc: Any) -> None:
        self.release()

    def release(self) -> None:
        """Stops renewing and gives the lease back (a daemon that is gone took it with it)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        c = self._client
        if c._lease is self:
            c._lease = None
            if self.error is None:
                try:
                    c._command(CommandKind.RELEASE_LEASE, token=self.token)
                except (NoDaemon, CommandRefused):
                    pass  # gone with the daemon, or already expired: nothing left to release
        self.token = 0


@dataclass
class TaskResult:
    """How a task went (what `probe()`/`assemble()` return, and what `TaskFailed` carries)."""

    task: TaskId
    #: The outcome (None while not finished or for a code this package does not know).
    outcome: Optional[TaskOutcomeCode] = None
    outcome_code: int = 0
    fault_code: int = 0
    #: Largest f_hat while the task ran, N.
    peak_f_hat: float = 0.0
    #: f_hat of the last sample, N.
    final_f_hat: float = 0.0
    #: Impact<->force switches.
    switches: int = 0
    #: Daemon time from the task start to its outcome, s.
    duration_s: float = 0.0
    #: Largest travel below the start height, mm.
    max_travel_mm: float = 0.0
    #: Samples seen while the task ran, gaps in `seq` and samples lost in them.
    samples: int = 0
    gaps: int = 0
    lost: int = 0
    #: Setpoint samples the daemon applied / refused during the task.
    setpoints_applied: int = 0
    setpoints_refused: int = 0


@dataclass
class Status:
    """A snapshot: the daemon's `status` reply and one state sample."""

    robot_state: Optional[RobotStateCode]
    task: Optional[TaskId]
    phase: Optional[TaskPhaseCode]
    outcome: Optional[TaskOutcomeCode]
    fault: Optional[FaultKind]
    fault_code: int
    mode: Optional[ModeCode]
    lease_holder_id: Optional[int]
    daemon_instance_id: int
    time_s: float
    cycles: int
    missed_deadlines: int
    f_hat: float
    alpha: float
    state: StateV3 = field(repr=False)


class Task:
    """A started task (`Client.start_probe` / `start_assemble`). Iterate `states()` or call
    `wait()` to follow it to its outcome; both keep the lease the task started under."""

    def __init__(self, client: "Client", task: TaskId, timeout_s: float, stream: StateStream, lease: Lease):
        self._client = client
        self.task = task
        self._timeout_s = timeout_s
        self._stream = stream
        self._lease = lease
        self.result = TaskResult(task)
        self.started = False
        self.finished = False
        self._start_wall = time.monotonic()
        self._t0 = 0.0
        self._z0 = 0.0
        self._first_time: Optional[float] = None
        self._counters0: Optional[Tuple[int, int]] = None

    def _feed(self, s: StateV3) -> bool:
        """Accounts one sample; True once the task has ended (the same rules as the Rust
        client: samples before the task is seen running belong to the previous state)."""
        if self._first_time is None:
            self._first_time = s.time_s
            self._counters0 = (s.setpoints_applied, s.setpoints_refused)
        if not self.started:
            ours = s.task_id == int(self.task)
            running = s.robot_state in (RobotStateCode.RUNNING, RobotStateCode.MOVING) and s.task_outcome == TaskOutcomeCode.RUNNING
            late_end = s.task_outcome != 0 and time.monotonic() - self._start_wall > 2.0
            if not (ours and (running or late_end)):
                return False
            self.started = True
            self._t0, self._z0 = s.time_s, _axis_position(s)
        r = self.result
        r.samples += 1
        r.peak_f_hat = max(r.peak_f_hat, s.f_hat)
        r.final_f_hat = s.f_hat
        r.switches = s.phase_switches
        r.fault_code = s.fault_code
        r.duration_s = s.time_s - self._t0
        r.max_travel_mm = max(r.max_travel_mm, (self._z0 - _axis_position(s)) * 1e3)
        assert self._counters0 is not None
        r.setpoints_applied = s.setpoints_applied - self._counters0[0]
        r.setpoints_refused = s.setpoints_refused - self._counters0[1]
        faulted = s.robot_state == RobotStateCode.FAULT
        if s.task_outcome != 0 or faulted:
            r.outcome_code = s.task_outcome or (int(TaskOutcomeCode.FAULT) if faulted else 0)
            r.outcome = TaskOutcomeCode.decode(r.outcome_code)
            return True
        return False

    def _check_limits(self, s: StateV3) -> None:
        base = self._t0 if self.started else (self._first_time or s.time_s)
        waited = s.time_s - base
        limit = self._timeout_s + TIMEOUT_MARGIN_S
        if waited > limit or time.monotonic() - self._start_wall > 4 * limit:
            self._client.stop()
            raise TaskTimeout(
                f"{self.task.kebab}: no outcome after {waited:.1f} s of daemon time (timeout "
                f"{self._timeout_s} s); the task was stopped",
                self.result,
            )

    def states(self, decimation: int = 1) -> Iterator[StateV3]:
        """The task's state samples (every `decimation`-th by `seq`), ending with the one that
        carries the outcome. Raises DaemonLost, LeaseLost, TaskTimeout on the way."""
        instance = None
        while not self.finished:
            self._lease.check()
            s = self._stream.next(timeout=0.05)
            batch = [] if s is None else [s]
            # `next` skipped the samples between decimation points; account every one.
            batch += self._stream.drain()
            for s in batch:
                if instance is not None and s.daemon_instance_id != instance:
                    raise DaemonLost(f"osifd restarted during {self.task.kebab} (instance id changed)")
                instance = s.daemon_instance_id
                self.finished = self._feed(s)
                self._check_limits(s)
                if s.seq % decimation == 0 or self.finished:
                    yield s
                if self.finished:
                    break
        self.result.gaps, self.result.lost = self._stream.gaps, self._stream.lost

    def wait(self, on_state: Optional[Callable[[StateV3], Any]] = None, decimation: int = 1) -> TaskResult:
        """Follows the task to its outcome, calling `on_state` for every `decimation`-th sample.
        Returns the result when the task completed; raises TaskAborted (another outcome),
        RobotFault (a fault), TaskTimeout, DaemonLost, LeaseLost."""
        for s in self.states(decimation):
            if on_state is not None:
                on_state(s)
        r = self.result
        if r.outcome == TaskOutcomeCode.COMPLETED:
            return r
        if r.outcome == TaskOutcomeCode.FAULT:
            raise RobotFault(r.fault_code, r)
        if r.outcome is None:
            raise OsifError(f"{self.task.kebab} ended with unknown outcome code {r.outcome_code}")
        raise TaskAborted(r.outcome, r)


class Client:
    """One connection to osifd under a service-name prefix ("" for the daemon's own names; tests
    run daemons under unique prefixes).

        with osif.Client() as robot:
            print(robot.probe(f_ref=30.0))

    Raises NoDaemon at once when no daemon serves the prefix.
    """

    def __init__(self, prefix: str = "", *, silence_limit: float = STATE_SILENCE_LIMIT_S):
        self.prefix = prefix
        self.silence_limit = silence_limit
        self.client_id = _random_id()
        self._seq = itertools.count(1)
        self._seq_lock = threading.Lock()
        self._setpoint_seq = 0
        self._lease: Optional[Lease] = None
        self._verdicts: Optional[StateStream] = None
        self._node = _ipc.node()
        # A crashed daemon or client leaves stale resources; removing them is cheap and makes
        # the existence check below answer for the living.
        self._node.try_cleanup_dead_nodes()
        if not _ipc.command_exists(self._node, prefix):
            raise NoDaemon(
                f"the command service {prefix}{w.COMMAND_SERVICE} does not exist (is osifd "
                f"running{' with --prefix ' + prefix if prefix else ''}?)"
            )
        self._port = _ipc.command_service(self._node, prefix).client_builder().create()
        self._state = _ipc.state_service(self._node, prefix)
        self._wake = _ipc.wake_notifier(self._node, prefix)
        self._setpoints: Optional[Any] = None

    # -- plumbing ---------------------------------------------------------------------------

    def _next_seq(self) -> int:
        with self._seq_lock:
            return next(self._seq)

    def _token(self) -> int:
        return self._lease.token if self._lease is not None else 0

    def request(self, kind: CommandKind, params: Optional[w.TaskParamsV2] = None, token: Optional[int] = None, *, motion: Optional[w.MoveParamsV1] = None, payload: Optional[w.PayloadV1] = None) -> w.ReplyV1:
        """Sends any command and returns the daemon's reply, refused or not (the raw protocol;
        the methods below raise on refusal)."""
        cmd = _ipc.command(self.client_id, self._token() if token is None else token, self._next_seq(), kind, params, motion, payload)
        return _ipc.roundtrip(self._port, self._wake, cmd, kind.kebab)

    def _command(self, kind: CommandKind, params: Optional[w.TaskParamsV2] = None, token: Optional[int] = None, *, motion: Optional[w.MoveParamsV1] = None, payload: Optional[w.PayloadV1] = None) -> w.ReplyV1:
        reply = self.request(kind, params, token, motion=motion, payload=payload)
        if not reply.accepted:
            raise CommandRefused(kind, _refusal(reply.reason), _field(reply.field))
        return reply

    def _leased(self) -> Lease:
        if self._lease is None:
            raise OsifError("this command needs the lease: run it inside `with client.lease():`")
        self._lease.check()
        return self._lease

    # -- state ------------------------------------------------------------------------------

    def states(self, decimation: int = 1) -> StateStream:
        """A new state stream: the latest sample at once, then every sample (iterate it, or
        `next(timeout)`); see `StateStream`."""
        return StateStream(self, decimation)

    def subscribe(self, callback: Callable[[StateV3], Any], decimation: int = 1) -> Subscription:
        """Calls `callback(state)` for every `decimation`-th sample on a background thread
        until `stop()` (or the end of a `with` block)."""
        return Subscription(self.prefix, callback, decimation, self.silence_limit)

    def state(self) -> StateV3:
        """One current state sample (waits at most the silence limit)."""
        with self.states() as stream:
            # The first sample is the history one, up to a cycle older than this call: a
            # command answered just before would not show in it yet.
            first = stream.next()
            while True:
                s = stream.next()
                assert s is not None and first is not None
                if s.seq != first.seq or s.daemon_instance_id != first.daemon_instance_id:
                    return s

    def status(self) -> Status:
        """The daemon's status reply and one state sample, decoded."""
        reply = self._command(CommandKind.STATUS)
        s = self.state()
        return Status(
            robot_state=RobotStateCode.decode(reply.robot_state),
            task=TaskId.decode(s.task_id),
            phase=TaskPhaseCode.decode(s.task_phase),
            outcome=TaskOutcomeCode.decode(s.task_outcome),
            fault=FaultKind.decode(s.fault_code),
            fault_code=s.fault_code,
            mode=ModeCode.decode(s.mode),
            lease_holder_id=s.lease_holder_id or None,
            daemon_instance_id=reply.daemon_instance_id,
            time_s=s.time_s,
            cycles=s.cycles,
            missed_deadlines=s.missed_deadlines,
            f_hat=s.f_hat,
            alpha=s.alpha,
            state=s,
        )

    # -- lease and commands -----------------------------------------------------------------

    def lease(self, period: float = LEASE_PERIOD_S) -> Lease:
        """The lease as a context manager, renewed every `period` s in a background thread."""
        return Lease(self, period)

    @property
    def holds_lease(self) -> bool:
        """Whether this client holds a live lease."""
        return self._lease is not None and self._lease.held

    def stop(self) -> w.ReplyV1:
        """Stops the running task (retract, then hold). Any client may."""
        return self._command(CommandKind.STOP)

    def hold(self) -> w.ReplyV1:
        """Holds the current pose now. Any client may."""
        return self._command(CommandKind.HOLD)

    def recover(self) -> w.ReplyV1:
        """Clears a latched fault (the robot then holds). Takes the lease for the command if
        this client does not hold it."""
        if self._lease is not None:
            self._leased()
            return self._command(CommandKind.RECOVER)
        with self.lease():
            return self._command(CommandKind.RECOVER)

    def command_setpoint(self, f_imp: float, f_ref: float) -> w.ReplyV1:
        """The `set-setpoint` command: changes the running task's f_ref_imp and f_ref (N),
        answered at once (refusals raise CommandRefused with reason and field). Needs the
        lease. The streaming path is `set_setpoint`."""
        self._leased()
        params = w.TaskParamsV2()
        params.f_imp_max, params.f_ref = float(f_imp), float(f_ref)
        return self._command(CommandKind.SET_SETPOINT, params)

    def set_payload(self, mass: float, com: Sequence[float] = (0.0, 0.0, 0.0)) -> w.ReplyV1:
        """Declares the payload the arm carries at the flange: `mass` kg at `com` (flange frame,
        m), a point mass; 0 kg removes it. The model compensates its weight and the next tare
        is judged afresh. Refused while a task runs (CommandRefused with reason and field, e.g.
        an out-of-range mass: FieldId.PAYLOAD_MASS). Takes the lease for the command unless a
        `with client.lease()` block holds it."""
        p = w.PayloadV1()
        p.mass_kg = float(mass)
        c = [float(x) for x in com]
        if len(c) != 3:
            raise ValueError(f"com {com!r}: expected three numbers")
        p.com_m[0], p.com_m[1], p.com_m[2] = c
        if self._lease is not None:
            self._leased()
            return self._command(CommandKind.SET_PAYLOAD, payload=p)
        with self.lease():
            return self._command(CommandKind.SET_PAYLOAD, payload=p)

    # -- live setpoints ---------------------------------------------------------------------

    def set_setpoint(self, *, f_ref: Optional[float] = None, f_imp: Optional[float] = None, wait: bool = True, timeout: float = 1.0) -> int:
        """Publishes a live setpoint on `osif/setpoint` (last value wins) and wakes the daemon:
        the force reference `f_ref` and/or the impact force limit `f_imp` (N) of the running
        task. Needs the lease. Returns the setpoint's `seq`.

        With `wait`, follows the state stream (at most `timeout` s) for the daemon's verdict and
        raises SetpointRefused with its reason and field if it was refused (NaN, out of range,
        no task running, ...). Without, the verdict shows in `StateV3.last_setpoint_refused_seq`.
        """
        if f_ref is None and f_imp is None:
            raise ValueError("set_setpoint needs f_ref and/or f_imp")
        lease = self._leased()
        if self._setpoints is None:
            self._setpoints = _ipc.setpoint_service(self._node, self.prefix).publisher_builder().create()
        if wait and self._verdicts is None:
            self._verdicts = self.states()
        before: Optional[StateV3] = None
        if wait:
            assert self._verdicts is not None
            self._verdicts.drain()
            # The counters before this setpoint: a later `setpoints_applied` means it applied.
            before = self._verdicts.next(timeout)
            if before is None:
                raise DaemonLost(f"no state sample within {timeout} s")
        self._setpoint_seq += 1
        seq = self._setpoint_seq
        self._setpoints.send_copy(_ipc.setpoint(lease.token, seq, f_imp, f_ref))
        _ipc.notify(self._wake)
        if before is not None:
            self._await_verdict(seq, before, timeout)
        return seq

    def _await_verdict(self, seq: int, before: StateV3, timeout: float) -> None:
        assert self._verdicts is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            s = self._verdicts.next(max(0.0, deadline - time.monotonic()))
            if s is None:
                break
            if s.last_setpoint_refused_seq == seq:
                raise SetpointRefused(
                    seq,
                    _refusal(s.last_setpoint_refusal),
                    _field(s.last_setpoint_refusal_field),
                )
            if s.setpoints_applied > before.setpoints_applied:
                return
        raise OsifError(f"setpoint {seq}: no verdict from osifd within {timeout} s")

    # -- tasks ------------------------------------------------------------------------------

    def _start(self, kind: CommandKind, task: TaskId, params: w.TaskParamsV2, motion: Optional[w.MoveParamsV1] = None) -> Task:
        own_lease = self._lease is None
        lease = self.lease().__enter__() if own_lease else self._leased()
        try:
            stream = self.states()
            self._command(kind, params, motion=motion)
        except BaseException:
            if own_lease:
                lease.release()
            raise
        t = Task(self, task, params.timeout_s, stream, lease)
        t._own_lease = own_lease  # type: ignore[attr-defined]
        return t

    def start_probe(self, f_ref: float = 30.0, f_imp: float = 10.0, hold: float = 2.0, max_travel: float = 0.1, timeout: float = 60.0, *, direction: Direction = BASE_DOWN, clear: float = 0.0, k_e_max: Optional[float] = None) -> Task:
        """Starts a probe: impact control along `direction` (a unit vector in the base frame,
        or "tool" for the TCP's z axis; default base -z) at the speed that bounds the impact
        force to `f_imp` N on a surface as stiff as `k_e_max` N/m (default: the daemon's
        `[controller.impact] k-e-max`, 50 kN/m), force control at `f_ref` N on contact, hold
        `hold` s, retract. `clear` m of declared free space are crossed first at the clearance
        speed. Fails after `max_travel` m without contact or `timeout` s. Holds the lease until
        the task is followed to its end (`Task.wait`) unless a `with client.lease()` block
        holds it."""
        return self._start(CommandKind.START_PROBE, TaskId.PROBE, _params(f_imp, f_ref, hold, max_travel, timeout, 0.0, direction, clear, k_e_max))

    def start_assemble(self, depth: float = 0.05, f_ref: float = 30.0, f_imp: float = 10.0, hold: float = 2.0, max_travel: float = 0.1, timeout: float = 60.0, *, direction: Direction = BASE_DOWN, clear: float = 0.0, k_e_max: Optional[float] = None) -> Task:
        """Starts an assembly: as a probe, inserting to `depth` m along the direction."""
        return self._start(CommandKind.START_ASSEMBLE, TaskId.ASSEMBLE, _params(f_imp, f_ref, hold, max_travel, timeout, depth, direction, clear, k_e_max))

    def start_move(self, *, joints: Optional[Sequence[float]] = None, position: Optional[Sequence[float]] = None, orientation: Optional[Sequence[float]] = None, speed: float = 1.0, contact_force: float = 0.0, interpolation: str = "auto", timeout: float = 60.0) -> Task:
        """Starts a move along a jerk-limited, time-optimal trajectory: to `joints` (rad, seven),
        or the TCP to `position` (base frame, m) with `orientation` (a unit quaternion
        (x, y, z, w); None keeps the current one). `speed` scales the daemon's `[motion]`
        limits, (0, 1]; a tared force above `contact_force` N (0: the daemon's default) stops
        the move and holds; `interpolation` is "auto", "joint" or "cartesian". Refused with
        CommandRefused (e.g. RefusalReason.UNREACHABLE and the target's field) before anything
        moves."""
        m = w.MoveParamsV1()
        if (joints is None) == (position is None):
            raise ValueError("give either joints or position")
        if joints is not None:
            q = [float(x) for x in joints]
            if len(q) != 7:
                raise ValueError(f"joints {joints!r}: expected seven numbers")
            for i, v in enumerate(q):
                m.q[i] = v
            m.target = int(MoveTarget.JOINTS)
        else:
            assert position is not None
            p = [float(x) for x in position]
            if len(p) != 3:
                raise ValueError(f"position {position!r}: expected three numbers")
            m.o_p[0], m.o_p[1], m.o_p[2] = p
            if orientation is None:
                m.target = int(MoveTarget.POSITION)
            else:
                o = [float(x) for x in orientation]
                if len(o) != 4:
                    raise ValueError(f"orientation {orientation!r}: expected a quaternion (x, y, z, w)")
                m.o_q[0], m.o_q[1], m.o_q[2], m.o_q[3] = o
                m.target = int(MoveTarget.POSE)
        m.velocity_scale = float(speed)
        m.contact_force_n = float(contact_force)
        names = {c.kebab: c for c in MoveInterpolation}
        if interpolation not in names:
            raise ValueError(f"interpolation {interpolation!r}: one of {sorted(names)}")
        m.interpolation = int(names[interpolation])
        params = w.TaskParamsV2()
        params.timeout_s = float(timeout)
        return self._start(CommandKind.MOVE, TaskId.MOVE, params, motion=m)

    def move(self, *, joints: Optional[Sequence[float]] = None, position: Optional[Sequence[float]] = None, orientation: Optional[Sequence[float]] = None, speed: float = 1.0, contact_force: float = 0.0, interpolation: str = "auto", timeout: float = 60.0, on_state: Optional[Callable[[StateV3], Any]] = None, decimation: int = 1) -> TaskResult:
        """Runs a move to its outcome (see `start_move`): returns the TaskResult when it
        reached the target; raises TaskAborted (e.g. outcome unexpected-contact: it met
        something and holds), CommandRefused, RobotFault, TaskTimeout."""
        return self._run(self.start_move(joints=joints, position=position, orientation=orientation, speed=speed, contact_force=contact_force, interpolation=interpolation, timeout=timeout), on_state, decimation)

    def _run(self, t: Task, on_state: Optional[Callable[[StateV3], Any]], decimation: int) -> TaskResult:
        try:
            return t.wait(on_state, decimation)
        except KeyboardInterrupt:
            # Ctrl-C stops the task before the lease goes back, as the CLI does: the outcome is
            # `stopped` and the robot holds where it is.
            try:
                self.stop()
            except OsifError:
                pass
            raise
        finally:
            t._stream.close()
            if getattr(t, "_own_lease", False):
                t._lease.release()

    def probe(self, f_ref: float = 30.0, f_imp: float = 10.0, hold: float = 2.0, max_travel: float = 0.1, timeout: float = 60.0, on_state: Optional[Callable[[StateV3], Any]] = None, decimation: int = 1, *, direction: Direction = BASE_DOWN, clear: float = 0.0, k_e_max: Optional[float] = None) -> TaskResult:
        """Runs a probe to its outcome (see `start_probe`); `on_state` sees every
        `decimation`-th state sample. Returns the TaskResult when it completed; raises
        TaskAborted, RobotFault, TaskTimeout, DaemonLost, LeaseLost, CommandRefused."""
        return self._run(self.start_probe(f_ref, f_imp, hold, max_travel, timeout, direction=direction, clear=clear, k_e_max=k_e_max), on_state, decimation)

    def assemble(self, depth: float = 0.05, f_ref: float = 30.0, f_imp: float = 10.0, hold: float = 2.0, max_travel: float = 0.1, timeout: float = 60.0, on_state: Optional[Callable[[StateV3], Any]] = None, decimation: int = 1, *, direction: Direction = BASE_DOWN, clear: float = 0.0, k_e_max: Optional[float] = None) -> TaskResult:
        """Runs an assembly to its outcome (see `start_assemble` and `probe`)."""
        return self._run(self.start_assemble(depth, f_ref, f_imp, hold, max_travel, timeout, direction=direction, clear=clear, k_e_max=k_e_max), on_state, decimation)

    # -- lifetime ---------------------------------------------------------------------------

    def close(self) -> None:
        """Releases the lease (if held) and every port."""
        if self._lease is not None:
            self._lease.release()
        if self._verdicts is not None:
            self._verdicts.close()
            self._verdicts = None
        for p in (self._setpoints, self._wake, self._port):
            if p is not None:
                p.delete()
        self._setpoints = self._wake = self._port = None

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _axis_position(s: StateV3) -> float:
    """The TCP's coordinate along the task axis (-d . p; its z for the default direction)."""
    d, p = s.task_direction_o, s.o_p_tcp
    return -float(d[0] * p[0] + d[1] * p[1] + d[2] * p[2])


def _params(f_imp: float, f_ref: float, hold: float, max_travel: float, timeout: float, depth: float, direction: Direction = BASE_DOWN, clear: float = 0.0, k_e_max: Optional[float] = None) -> w.TaskParamsV2:
    p = w.TaskParamsV2()
    p.f_imp_max, p.f_ref, p.hold_s = float(f_imp), float(f_ref), float(hold)
    p.max_travel_m, p.timeout_s, p.depth_m = float(max_travel), float(timeout), float(depth)
    if isinstance(direction, str):
        if direction != "tool":
            raise ValueError(f"direction {direction!r}: give a unit vector (x, y, z) or 'tool'")
        p.direction[0], p.direction[1], p.direction[2] = 0.0, 0.0, 1.0
        p.direction_frame = int(DirectionFrame.TOOL)
    else:
        d = [float(x) for x in direction]
        if len(d) != 3:
            raise ValueError(f"direction {direction!r}: expected three numbers")
        p.direction[0], p.direction[1], p.direction[2] = d
        p.direction_frame = int(DirectionFrame.BASE)
    p.clear_m = float(clear)
    if k_e_max is not None:
        # N/m as the wire's integer; the daemon refuses it outside 100..1e7 (field k-e-max).
        k = float(k_e_max)
        if not (math.isfinite(k) and 0.0 < k < 2.0**32):
            raise ValueError(f"k_e_max {k_e_max!r}: give a stiffness in N/m (100 to 1e7)")
        p.k_e_max_n_per_m = int(round(k))
    return p


__all__ = ["Client", "Lease", "StateStream", "Subscription", "Task", "TaskResult", "Status"]

"""The iceoryx2 service openers, each with the QoS of osif-msgs (`msgs/src/ipc/mod.rs` opens
them the same way on the daemon's side, so start-up order does not matter and the daemon's
services accept these ports), and the command round trip."""

from __future__ import annotations

import ctypes
import math
import time
from typing import Any, Optional, Type, TypeVar

import iceoryx2 as iox2

from . import _wire as w
from .errors import NoDaemon, OsifError, VersionMismatch

T = TypeVar("T", bound=ctypes.Structure)

#: How long a client waits for one reply, s (`COMMAND_REPLY_TIMEOUT_MS`).
REPLY_TIMEOUT_S = w.COMMAND_REPLY_TIMEOUT_MS / 1000.0
#: The poll interval of every wait, s (the Rust client's `POLL_INTERVAL`).
POLL_S = 0.001


def service_name(prefix: str, base: str) -> Any:
    """`prefix + base` as an iceoryx2 service name."""
    try:
        return iox2.ServiceName.new(prefix + base)
    except Exception as e:  # iceoryx2 raises its own SemanticStringError
        raise OsifError(f"invalid service name {prefix + base!r}: {e!r}") from e


def node() -> Any:
    """A node with iceoryx2's default config (no "no config file" warning) that leaves
    SIGINT/SIGTERM to Python (a Ctrl-C is a KeyboardInterrupt, not swallowed)."""
    return (
        iox2.NodeBuilder.new()
        .config(iox2.config.default())
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def command_exists(n: Any, prefix: str) -> bool:
    """Whether the daemon's command service exists under `prefix`."""
    return bool(
        iox2.Service.does_exist(
            service_name(prefix, w.COMMAND_SERVICE),
            n.config,
            iox2.MessagingPattern.RequestResponse,
            iox2.ServiceType.Ipc,
        )
    )


def state_service(n: Any, prefix: str) -> Any:
    """`osif/state` (msgs `state_service`)."""
    return (
        n.service_builder(service_name(prefix, w.STATE_SERVICE))
        .publish_subscribe(w.StateV3)
        .max_publishers(w.STATE_MAX_PUBLISHERS)
        .max_subscribers(w.STATE_MAX_SUBSCRIBERS)
        .history_size(w.STATE_HISTORY_SIZE)
        .subscriber_max_buffer_size(w.STATE_SUBSCRIBER_BUFFER_SIZE)
        .subscriber_max_borrowed_samples(w.STATE_SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(w.STATE_SAFE_OVERFLOW)
        .max_nodes(w.MAX_NODES)
        .open_or_create()
    )


def command_service(n: Any, prefix: str) -> Any:
    """`osif/command` (msgs `command_service`)."""
    return (
        n.service_builder(service_name(prefix, w.COMMAND_SERVICE))
        .request_response(w.CommandV2, w.ReplyV1)
        .max_servers(w.COMMAND_MAX_SERVERS)
        .max_clients(w.COMMAND_MAX_CLIENTS)
        .max_active_requests_per_client(w.COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_loaned_requests(w.COMMAND_MAX_LOANED_REQUESTS)
        .max_response_buffer_size(w.COMMAND_MAX_RESPONSE_BUFFER_SIZE)
        .max_borrowed_responses_per_pending_response(
            w.COMMAND_MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE
        )
        .enable_safe_overflow_for_requests(w.COMMAND_SAFE_OVERFLOW_FOR_REQUESTS)
        .enable_safe_overflow_for_responses(w.COMMAND_SAFE_OVERFLOW_FOR_RESPONSES)
        .enable_fire_and_forget_requests(w.COMMAND_FIRE_AND_FORGET)
        .max_nodes(w.MAX_NODES)
        .open_or_create()
    )


def setpoint_service(n: Any, prefix: str) -> Any:
    """`osif/setpoint` (msgs `setpoint_service`)."""
    return (
        n.service_builder(service_name(prefix, w.SETPOINT_SERVICE))
        .publish_subscribe(w.SetpointV1)
        .max_publishers(w.SETPOINT_MAX_PUBLISHERS)
        .max_subscribers(w.SETPOINT_MAX_SUBSCRIBERS)
        .history_size(w.SETPOINT_HISTORY_SIZE)
        .subscriber_max_buffer_size(w.SETPOINT_SUBSCRIBER_BUFFER_SIZE)
        .subscriber_max_borrowed_samples(w.SETPOINT_SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(w.SETPOINT_SAFE_OVERFLOW)
        .max_nodes(w.MAX_NODES)
        .open_or_create()
    )


def wake_notifier(n: Any, prefix: str) -> Optional[Any]:
    """A notifier of `osif/wake` (msgs `wake_notifier`), or None when none is free (the daemon
    then handles our input at its poll interval, `WAKE_POLL_INTERVAL_US`)."""
    try:
        svc = (
            n.service_builder(service_name(prefix, w.WAKE_SERVICE))
            .event()
            .max_notifiers(w.WAKE_MAX_NOTIFIERS)
            .max_listeners(w.WAKE_MAX_LISTENERS)
            .event_id_max_value(w.WAKE_EVENT_ID_MAX_VALUE)
            .max_nodes(w.MAX_NODES)
            .open_or_create()
        )
        return svc.notifier_builder().default_event_id(iox2.EventId.new(w.WAKE_EVENT_INPUT)).create()
    except Exception:  # an optional speed-up: any failure just costs the poll interval
        return None


def notify(wake: Optional[Any]) -> None:
    """Wakes the daemon's service thread (a failure only costs its poll interval)."""
    if wake is not None:
        try:
            wake.notify()
        except Exception:
            pass


def copy_payload(cls: Type[T], sample: Any) -> T:
    """A copy of a received sample's payload, releasing the sample (the borrow limits are
    small: 2 state samples, 1 response)."""
    try:
        return cls.from_buffer_copy(sample.payload().contents)
    finally:
        sample.delete()


def roundtrip(port: Any, wake: Optional[Any], cmd: w.CommandV2, what: str) -> w.ReplyV1:
    """Sends `cmd` on the command client `port` and waits (bounded by `REPLY_TIMEOUT_S`) for the
    reply. Raises NoDaemon when no daemon is connected or none replies in time."""
    try:
        pending = port.send_copy(cmd)
    except Exception as e:
        raise OsifError(f"iceoryx2: sending {what} failed: {e!r}") from e
    try:
        if pending.number_of_server_connections == 0:
            raise NoDaemon(f"no osifd serves the command service ({what} reached nobody)")
        notify(wake)
        deadline = time.monotonic() + REPLY_TIMEOUT_S
        while True:
            response = pending.receive()
            if response is not None:
                reply = copy_payload(w.ReplyV1, response)
                if reply.wire_version != w.WIRE_VERSION:
                    raise VersionMismatch(w.WIRE_VERSION, reply.wire_version)
                return reply
            if time.monotonic() >= deadline:
                raise NoDaemon(f"no reply to {what} within {w.COMMAND_REPLY_TIMEOUT_MS} ms")
            time.sleep(POLL_S)
    finally:
        # A pending response holds one of the client's COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT.
        pending.delete()


def command(
    client_id: int,
    token: int,
    seq: int,
    kind: w.CommandKind,
    params: Optional[w.TaskParamsV2] = None,
    motion: Optional[w.MoveParamsV1] = None,
    payload: Optional[w.PayloadV1] = None,
) -> w.CommandV2:
    """A `CommandV2` of this package's wire version."""
    c = w.CommandV2()
    c.client_id = client_id
    c.lease_token = token
    c.request_seq = seq
    c.kind = int(kind)
    c.wire_version = w.WIRE_VERSION
    if params is not None:
        c.params = params
    if motion is not None:
        c.motion = motion
    if payload is not None:
        c.payload = payload
    return c


def setpoint(token: int, seq: int, f_ref_imp: Optional[float], f_ref: Optional[float]) -> w.SetpointV1:
    """A `SetpointV1` carrying whichever value is not None (the others NaN, their bit unset)."""
    s = w.SetpointV1()
    s.lease_token = token
    s.seq = seq
    s.wire_version = w.WIRE_VERSION
    s.f_ref_imp = math.nan if f_ref_imp is None else float(f_ref_imp)
    s.f_ref = math.nan if f_ref is None else float(f_ref)
    s.valid_mask = (0 if f_ref_imp is None else w.SETPOINT_F_REF_IMP_VALID) | (
        0 if f_ref is None else w.SETPOINT_F_REF_VALID
    )
    return s

"""osif.Client against a real osifd (simulated Panda, lockstep at 1x)."""

from __future__ import annotations

import math
import threading
import time

import pytest

import osif
from osif import CommandKind, FieldId, RefusalReason, TaskOutcomeCode, TaskPhaseCode

from conftest import Daemon, unique_prefix


def test_a_probe_completes_from_python_and_gives_the_lease_back(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        result = robot.probe(f_ref=20.0, f_imp=10.0, hold=0.5)
        assert result.outcome == TaskOutcomeCode.COMPLETED
        # It touched the surface and pressed with about the reference force.
        assert 15.0 < result.peak_f_hat < 40.0, result
        assert result.max_travel_mm > 1.0, result
        assert result.switches >= 1, result
        assert result.samples > 1000, result
        status = robot.status()
        assert status.lease_holder_id is None
        assert status.outcome == TaskOutcomeCode.COMPLETED


def test_a_live_f_ref_ramp_moves_the_held_force(daemon: Daemon) -> None:
    held = []

    with osif.Client(daemon.prefix) as robot, robot.lease():
        task = robot.start_probe(f_ref=15.0, f_imp=10.0, hold=1.5, timeout=60.0)
        ramped = False
        for s in task.states():
            if s.task_phase == TaskPhaseCode.HOLD and not ramped:
                for f in (18.0, 21.0, 24.0):
                    robot.set_setpoint(f_ref=f)
                ramped = True
            if ramped and s.task_phase == TaskPhaseCode.HOLD:
                held.append(s.f_hat)
        result = task.wait()
    assert result.setpoints_applied >= 3, result
    assert result.setpoints_refused == 0, result
    # The last half of the hold tracks the new reference, not the first one.
    late = held[len(held) // 2 :]
    assert late and abs(sum(late) / len(late) - 24.0) < 3.0, (len(held), late[-5:])


def test_a_second_python_client_is_refused_the_lease(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as first, osif.Client(daemon.prefix) as second:
        with first.lease() as lease:
            with pytest.raises(osif.CommandRefused) as refused:
                with second.lease():
                    pass
            assert refused.value.reason == RefusalReason.LEASE_HELD_BY_OTHER
            assert refused.value.command == CommandKind.ACQUIRE_LEASE
            assert "lease-held-by-other" in str(refused.value)
            # Refused commands that need the lease do not start anything either.
            with pytest.raises(osif.OsifError, match="needs the lease"):
                second.command_setpoint(10.0, 20.0)
            assert second.state().lease_holder_id == first.client_id
            # The first keeps it while it renews in the background.
            time.sleep(0.6)
            assert lease.held and lease.renewals >= 5
        # Released: now the second may take it.
        with second.lease():
            assert second.state().lease_holder_id == second.client_id


def test_a_nan_setpoint_is_refused_with_its_reason_and_field(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot, robot.lease():
        with pytest.raises(osif.SetpointRefused) as nan:
            robot.set_setpoint(f_ref=math.nan)
        assert nan.value.reason == RefusalReason.NOT_FINITE
        assert nan.value.field == FieldId.F_REF
        assert "not-finite" in str(nan.value) and "f-ref" in str(nan.value)
        with pytest.raises(osif.SetpointRefused) as negative:
            robot.set_setpoint(f_imp=-5.0)
        assert negative.value.reason == RefusalReason.OUT_OF_RANGE
        assert negative.value.field == FieldId.F_REF_IMP
        # The daemon counted both, and its state names the last one.
        s = robot.state()
        assert s.setpoints_refused >= 2
        assert s.last_setpoint_refused_seq == negative.value.seq
        # The command path refuses a NaN the same way, at once.
        with pytest.raises(osif.CommandRefused) as cmd:
            robot.command_setpoint(math.nan, 20.0)
        assert (cmd.value.reason, cmd.value.field) == (RefusalReason.NOT_FINITE, FieldId.F_IMP_MAX)


def test_a_daemon_killed_mid_task_raises_a_clear_error(daemon: Daemon) -> None:
    killed = threading.Event()

    def kill_once_approaching(s: osif.StateV3) -> None:
        if s.task_phase == TaskPhaseCode.APPROACH and not killed.is_set():
            killed.set()
            daemon.kill()

    with osif.Client(daemon.prefix) as robot:
        with pytest.raises(osif.DaemonLost) as lost:
            robot.probe(f_ref=20.0, on_state=kill_once_approaching)
        assert killed.is_set()
        assert "osifd" in str(lost.value) and ("stopped" in str(lost.value))
        # Nothing is left half-held: the client knows it has no lease.
        assert not robot.holds_lease
    with pytest.raises(osif.NoDaemon):
        osif.Client(daemon.prefix)


def test_a_subscriber_keeps_up_with_the_1khz_stream(daemon: Daemon) -> None:
    """10 s of state during a probe, iterated in Python: the rate and the gap count are
    reported; the subscriber must have received nearly every sample."""
    seconds = 10.0
    outcome = []

    def run_probe() -> None:
        with osif.Client(daemon.prefix) as other:
            outcome.append(other.probe(f_ref=20.0, hold=3.0).outcome)

    with osif.Client(daemon.prefix) as robot:
        probe = threading.Thread(target=run_probe)
        probe.start()
        with robot.states() as stream:
            first = stream.next()
            start = time.monotonic()
            last = first
            while time.monotonic() - start < seconds:
                last = next(stream)
            wall = time.monotonic() - start
        probe.join()
    assert outcome == [TaskOutcomeCode.COMPLETED]
    assert first is not None
    span = last.seq - first.seq
    rate = stream.received / wall
    print(f"\nPython state stream: {stream.received} samples in {wall:.2f} s = {rate:.0f}/s; "
          f"daemon published {span + 1}; {stream.gaps} gaps, {stream.lost} samples lost")
    assert stream.received + stream.lost == span + 1
    assert stream.lost <= 0.05 * span, f"{stream.lost} of {span} samples lost ({stream.gaps} gaps)"


def test_a_callback_subscription_gets_every_nth_sample(daemon: Daemon) -> None:
    seqs = []
    with osif.Client(daemon.prefix) as robot:
        with robot.subscribe(lambda s: seqs.append(s.seq), decimation=10) as sub:
            while len(seqs) < 50:
                time.sleep(0.05)
        assert sub.received >= 10 * (len(seqs) - 1) - sub.lost
    assert all(q % 10 == 0 for q in seqs)
    assert all(b > a for a, b in zip(seqs, seqs[1:]))


def test_a_callback_that_raises_ends_its_subscription_with_that_error(daemon: Daemon) -> None:
    def boom(s: osif.StateV3) -> None:
        raise ValueError("callback failed")

    with osif.Client(daemon.prefix) as robot:
        sub = robot.subscribe(boom)
        while sub.running:
            time.sleep(0.01)
        with pytest.raises(ValueError, match="callback failed"):
            sub.stop()


def test_no_daemon_is_reported_at_connect() -> None:
    with pytest.raises(osif.NoDaemon, match="does not exist"):
        osif.Client("osif-pytest/nobody-here/")


def test_status_decodes_the_snapshot(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        st = robot.status()
        assert st.robot_state is not None
        assert st.fault == osif.FaultKind.NONE
        assert st.cycles > 0 and st.time_s > 0.0
        assert st.state.wire_version == osif.WIRE_VERSION


def test_an_assembly_completes_from_python(request: pytest.FixtureRequest) -> None:
    d = Daemon(unique_prefix(request.node.name), scenario="assemble-aligned")
    try:
        d.wait_ready()
        with osif.Client(d.prefix) as robot:
            result = robot.assemble(depth=0.05, f_ref=30.0, hold=0.5)
        assert result.task == osif.TaskId.ASSEMBLE
        assert result.outcome == TaskOutcomeCode.COMPLETED
        assert result.max_travel_mm > 10.0, result
    finally:
        d.stop()


def test_a_lease_not_renewed_in_time_is_lost_and_reported(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        # Renewing every 1 s while the daemon's lease lasts 250 ms: the first renewal is late.
        with robot.lease(period=1.0) as lease:
            deadline = time.monotonic() + 30.0
            while lease.error is None and time.monotonic() < deadline:
                time.sleep(0.05)
            assert isinstance(lease.error, osif.LeaseLost)
            assert lease.error.reason in (RefusalReason.NO_LEASE, RefusalReason.BAD_LEASE_TOKEN)
            with pytest.raises(osif.LeaseLost, match="renew-lease refused"):
                robot.set_setpoint(f_ref=20.0)
        assert robot.state().lease_holder_id == 0


def test_ctrl_c_during_a_probe_stops_it_and_gives_the_lease_back(daemon: Daemon) -> None:
    def interrupt_when_holding(s: osif.StateV3) -> None:
        if s.task_phase == TaskPhaseCode.HOLD:
            raise KeyboardInterrupt

    with osif.Client(daemon.prefix) as robot:
        with pytest.raises(KeyboardInterrupt):
            robot.probe(f_ref=20.0, hold=5.0, on_state=interrupt_when_holding)
        assert not robot.holds_lease
        s = robot.state()
        assert s.task_outcome == TaskOutcomeCode.STOPPED
        assert s.robot_state == osif.RobotStateCode.HOLDING
        assert s.lease_holder_id == 0


def test_a_probe_without_contact_within_its_travel_is_aborted_with_the_reason(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        with pytest.raises(osif.TaskAborted) as aborted:
            robot.probe(f_ref=20.0, max_travel=0.002)
        assert aborted.value.outcome == TaskOutcomeCode.NO_CONTACT
        assert "no-contact" in str(aborted.value)
        assert aborted.value.result.max_travel_mm < 10.0
        assert not robot.holds_lease


def test_a_refused_start_names_the_field_and_gives_the_lease_back(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        with pytest.raises(osif.CommandRefused) as refused:
            robot.probe(f_ref=math.inf)
        assert refused.value.command == CommandKind.START_PROBE
        assert (refused.value.reason, refused.value.field) == (RefusalReason.NOT_FINITE, FieldId.F_REF)
        assert not robot.holds_lease
        assert robot.state().lease_holder_id == 0


def test_a_direction_and_a_clearance_reach_the_daemon_and_bad_ones_are_refused(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        # The shipped surface is 3 cm below: 1 cm declared free, then the approach along -z.
        result = robot.probe(f_ref=20.0, hold=0.3, direction=(0.0, 0.0, -1.0), clear=0.01)
        assert result.outcome == TaskOutcomeCode.COMPLETED
        state = robot.state()
        assert tuple(state.task_direction_o) == (0.0, 0.0, -1.0)
        assert all(math.isfinite(v) for v in state.contact_point_o)
        with pytest.raises(osif.CommandRefused) as refused:
            robot.probe(direction=(1.0, 1.0, 0.0))
        assert (refused.value.reason, refused.value.field) == (RefusalReason.OUT_OF_RANGE, FieldId.DIRECTION)
        with pytest.raises(osif.CommandRefused) as refused:
            robot.probe(clear=0.5, max_travel=0.1)
        assert (refused.value.reason, refused.value.field) == (RefusalReason.OUT_OF_RANGE, FieldId.CLEAR_M)
        assert not robot.holds_lease


def test_a_task_declares_its_stiffest_surface_and_a_bad_one_is_refused(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        # The shipped surface is 10 kN/m: declaring 10 kN/m (not the default 50) lets the
        # approach run sqrt(5) times faster and the impact stays within the 10 N limit.
        result = robot.probe(f_ref=20.0, hold=0.3, k_e_max=1e4)
        assert result.outcome == TaskOutcomeCode.COMPLETED
        for bad in (50.0, 2e7):
            with pytest.raises(osif.CommandRefused) as refused:
                robot.probe(k_e_max=bad)
            assert (refused.value.reason, refused.value.field) == (RefusalReason.OUT_OF_RANGE, FieldId.K_E_MAX)
        with pytest.raises(ValueError):
            robot.probe(k_e_max=math.nan)
        assert not robot.holds_lease


def _payload_after(robot: osif.Client, mass: float) -> osif.StateV3:
    """The first state sample (within 1 s) that carries `mass`: the sample published in the
    cycle that applied the command may be older than the reply."""
    deadline = time.monotonic() + 1.0
    while True:
        state = robot.state()
        if state.payload_mass_kg == mass or time.monotonic() > deadline:
            return state
        time.sleep(0.01)


def test_a_payload_is_declared_at_run_time_and_a_bad_one_is_refused(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        robot.set_payload(0.5, (0.0, 0.0, 0.05))
        state = _payload_after(robot, 0.5)
        assert state.payload_mass_kg == 0.5
        assert tuple(state.payload_com_m) == (0.0, 0.0, 0.05)
        with pytest.raises(osif.CommandRefused) as refused:
            robot.set_payload(5.0)
        assert (refused.value.reason, refused.value.field) == (RefusalReason.OUT_OF_RANGE, FieldId.PAYLOAD_MASS)
        assert robot.state().payload_mass_kg == 0.5
        robot.set_payload(0.0)
        assert _payload_after(robot, 0.0).payload_mass_kg == 0.0
        assert not robot.holds_lease


def test_a_move_reaches_its_target_and_an_unreachable_one_is_refused(daemon: Daemon) -> None:
    with osif.Client(daemon.prefix) as robot:
        start = robot.state()
        target = (start.o_p_tcp[0] + 0.05, start.o_p_tcp[1] - 0.03, start.o_p_tcp[2] + 0.02)
        result = robot.move(position=target, speed=0.5)
        assert result.outcome == TaskOutcomeCode.COMPLETED
        end = robot.state().o_p_tcp
        assert math.dist(end, target) < 2e-3, (end, target)
        with pytest.raises(osif.CommandRefused) as refused:
            robot.move(position=(1.5, 0.0, 0.5))
        assert refused.value.reason == RefusalReason.UNREACHABLE
        with pytest.raises(ValueError):
            robot.move(position=target, interpolation="spline")
        assert not robot.holds_lease

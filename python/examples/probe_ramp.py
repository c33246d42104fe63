"""A probe whose force reference is ramped live from Python: the probe starts at --f-start N;
once it holds, f_ref ramps to --f-end N over --ramp s of daemon time, one setpoint every 20 ms
on osif/setpoint (with the wake notification). Prints the force as it goes.

    python examples/probe_ramp.py [--prefix P] [--f-start 15] [--f-end 30] [--ramp 1.0]
"""

import argparse

import osif
from osif import TaskPhaseCode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", default="", help="osifd's service prefix (osifd --prefix)")
    ap.add_argument("--f-start", type=float, default=15.0)
    ap.add_argument("--f-end", type=float, default=30.0)
    ap.add_argument("--ramp", type=float, default=1.0, help="ramp duration, s of daemon time")
    args = ap.parse_args()

    with osif.Client(args.prefix) as robot, robot.lease():
        task = robot.start_probe(f_ref=args.f_start, hold=args.ramp + 1.0)
        ramp_t0 = None
        last_sent = -1.0
        for s in task.states(decimation=10):
            if s.task_phase == TaskPhaseCode.HOLD and ramp_t0 is None:
                ramp_t0 = s.time_s
            if ramp_t0 is not None and s.time_s - last_sent >= 0.02:
                x = min(1.0, (s.time_s - ramp_t0) / args.ramp)
                f_ref = args.f_start + x * (args.f_end - args.f_start)
                # Not waiting for each verdict keeps this loop at the stream's pace; refusals
                # are counted in the result (and the state's last_setpoint_refusal).
                robot.set_setpoint(f_ref=f_ref, wait=False)
                last_sent = s.time_s
            if s.seq % 100 == 0:
                phase = TaskPhaseCode.decode(s.task_phase)
                print(f"t={s.time_s:7.3f} s  {phase!s:9}  f_hat={s.f_hat:6.2f} N  alpha={s.alpha:4.2f}")
        result = task.wait()
    print(
        f"{result.outcome}: peak {result.peak_f_hat:.1f} N, {result.setpoints_applied} setpoints "
        f"applied, {result.setpoints_refused} refused, {result.gaps} gaps"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

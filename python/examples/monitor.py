"""A live monitor: α, the contact force and the estimated wrench at the TCP, --hz lines per
second (the stream is decimated by seq), until Ctrl-C or --seconds.

    python examples/monitor.py [--prefix P] [--hz 10] [--seconds S]
"""

import argparse
import time

import osif


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", default="", help="osifd's service prefix (osifd --prefix)")
    ap.add_argument("--hz", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=None)
    args = ap.parse_args()

    decimation = max(1, round(1000 / args.hz))  # the daemon publishes every 1 ms cycle
    start = time.monotonic()
    with osif.Client(args.prefix) as robot, robot.states(decimation) as stream:
        try:
            for s in stream:
                f = s.f_ext_hat_o
                print(
                    f"t={s.time_s:8.3f} s  alpha={s.alpha:4.2f}  f_hat={s.f_hat:6.2f} N  "
                    f"wrench=[{f[0]:6.2f} {f[1]:6.2f} {f[2]:6.2f} N | {f[3]:5.2f} {f[4]:5.2f} {f[5]:5.2f} Nm]  "
                    f"{osif.RobotStateCode.decode(s.robot_state)!s}",
                    flush=True,
                )
                if args.seconds is not None and time.monotonic() - start >= args.seconds:
                    break
        except KeyboardInterrupt:
            pass
        print(f"{stream.received} samples, {stream.gaps} gaps ({stream.lost} lost)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

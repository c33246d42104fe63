"""Runs a probe and records every state sample of it into numpy arrays, saved as --out (.npz):
time_s, seq, f_hat, alpha, k_t, task_phase, o_p_tcp (N x 3), f_ext_hat_o (N x 6), q (N x 7).

    python examples/record_numpy.py [--prefix P] [--f-ref 30] [--out probe.npz]
"""

import argparse

import numpy as np

import osif


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", default="", help="osifd's service prefix (osifd --prefix)")
    ap.add_argument("--f-ref", type=float, default=30.0)
    ap.add_argument("--hold", type=float, default=1.0)
    ap.add_argument("--out", default="probe.npz")
    args = ap.parse_args()

    rows = []  # one raw 592-byte StateV3 per sample: cheap to keep at 1 kHz
    with osif.Client(args.prefix) as robot:
        result = robot.probe(f_ref=args.f_ref, hold=args.hold, on_state=lambda s: rows.append(bytes(s)))

    # numpy reads the ctypes structure's layout (names, offsets, 592-byte items) itself.
    dtype = np.dtype(osif.StateV3)
    assert dtype.itemsize == osif.SIZES["StateV3"]
    states = np.frombuffer(b"".join(rows), dtype=dtype)
    np.savez(
        args.out,
        time_s=states["time_s"],
        seq=states["seq"],
        f_hat=states["f_hat"],
        alpha=states["alpha"],
        k_t=states["k_t"],
        task_phase=states["task_phase"],
        o_p_tcp=states["o_p_tcp"],
        f_ext_hat_o=states["f_ext_hat_o"],
        q=states["q"],
    )
    print(
        f"{result.outcome}: {len(states)} samples ({result.gaps} gaps) to {args.out}; "
        f"peak f_hat {states['f_hat'].max():.1f} N, travel {result.max_travel_mm:.1f} mm"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The examples run as a user runs them, against a real osifd."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from conftest import Daemon

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(example: str, *args: str) -> str:
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / example), *args], capture_output=True, text=True, timeout=240
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_the_probe_ramp_example_applies_its_setpoints(daemon: Daemon) -> None:
    out = run("probe_ramp.py", "--prefix", daemon.prefix, "--ramp", "0.5")
    last = out.strip().splitlines()[-1]
    assert last.startswith("completed"), out
    applied = int(last.split(" setpoints applied")[0].rsplit(" ", 1)[1])
    assert applied >= 10, last
    assert " 0 refused" in last, last


def test_the_monitor_example_prints_alpha_and_the_wrench(daemon: Daemon) -> None:
    out = run("monitor.py", "--prefix", daemon.prefix, "--hz", "20", "--seconds", "1")
    lines = [l for l in out.splitlines() if l.startswith("t=")]
    assert len(lines) >= 10, out
    assert "alpha=" in lines[0] and "wrench=[" in lines[0]


def test_the_numpy_example_records_the_whole_probe(daemon: Daemon, tmp_path: Path) -> None:
    npz = tmp_path / "probe.npz"
    out = run("record_numpy.py", "--prefix", daemon.prefix, "--f-ref", "20", "--hold", "0.3", "--out", str(npz))
    assert out.startswith("completed"), out
    data = np.load(npz)
    n = len(data["time_s"])
    assert n > 1000 and data["f_ext_hat_o"].shape == (n, 6) and data["q"].shape == (n, 7)
    assert np.all(np.diff(data["seq"]) >= 1)
    assert 15.0 < data["f_hat"].max() < 40.0

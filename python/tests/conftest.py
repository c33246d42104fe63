"""Fixtures: a real osifd (simulated Panda, lockstep at 1x) under a service prefix unique to
the test, killed at teardown; a watchdog that ends a hung test run, daemon included."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Iterator, List, Optional

import pytest

import osif

REPO = Path(__file__).resolve().parents[2]
_counter = itertools.count()
_children: List[subprocess.Popen] = []

#: The longest one test may run before the watchdog ends the run (a noisy CI machine with
#: one core busy is slow; a hang is much slower still).
WATCHDOG_S = 300.0


def binary(name: str, env: str) -> Path:
    """`$env`, else the newest of target/{release,debug}/<name> (build it with cargo first)."""
    if os.environ.get(env):
        return Path(os.environ[env])
    found = [p for p in (REPO / "target" / d / name for d in ("release", "debug")) if p.exists()]
    if not found:
        pytest.fail(
            f"no {name} binary: build it (`cargo build -p {'osif-daemon' if name == 'osifd' else 'osif-cli'}`) "
            f"or point {env} at it",
            pytrace=False,
        )
    return max(found, key=lambda p: p.stat().st_mtime)


def unique_prefix(test: str) -> str:
    """An iceoryx2 service prefix no other test or process uses."""
    return f"osif-pytest/{os.getpid()}/{test}/{next(_counter)}/"


class Daemon:
    """A running osifd."""

    def __init__(self, prefix: str, scenario: str = "probe-10n", speed: float = 1.0):
        self.prefix = prefix
        # Its log goes to a file, not a pipe nobody drains (a full pipe would block osifd).
        self.log = tempfile.NamedTemporaryFile("w+", prefix="osifd-", suffix=".log")
        self.proc = subprocess.Popen(
            [
                str(binary("osifd", "OSIFD_BIN")),
                "--hal", "sim",
                "--scenario", f"config/scenarios/{scenario}.toml",
                "--clock", "lockstep",
                "--speed", str(speed),
                "--prefix", prefix,
            ],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=self.log,
        )
        _children.append(self.proc)

    def wait_ready(self, limit: float = 120.0) -> None:
        """Until a client connects and a state sample arrives (bounded)."""
        deadline = time.monotonic() + limit
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"osifd exited with {self.proc.returncode}: {self.log_text()}")
            try:
                with osif.Client(self.prefix) as c:
                    c.state()
                    return
            except (osif.NoDaemon, osif.DaemonLost):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def log_text(self) -> str:
        """What osifd logged so far."""
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def kill(self) -> None:
        """SIGKILL, as a crash."""
        self.proc.kill()
        self.proc.wait()

    def stop(self) -> Optional[int]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()
        self.log.close()
        return self.proc.returncode


@pytest.fixture
def daemon(request: pytest.FixtureRequest) -> Iterator[Daemon]:
    """osifd on the simulated Panda (scenario probe-10n, lockstep at 1x)."""
    d = Daemon(unique_prefix(request.node.name))
    try:
        d.wait_ready()
        yield d
    finally:
        d.stop()


@pytest.fixture(autouse=True)
def watchdog(request: pytest.FixtureRequest) -> Iterator[None]:
    """Ends the whole run, daemons first, if this test outlives WATCHDOG_S."""

    def expire() -> None:
        sys.stderr.write(f"\nwatchdog: {request.node.name} ran longer than {WATCHDOG_S} s; aborting\n")
        for p in _children:
            if p.poll() is None:
                p.kill()
        os._exit(1)

    t = threading.Timer(WATCHDOG_S, expire)
    t.daemon = True
    t.start()
    yield
    t.cancel()

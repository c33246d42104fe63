#!/usr/bin/env python3
"""Runs one franka-sim 1.1.7 server on loopback for osif's end-to-end tests.

Usage: FR3_MJCF=fr3.xml python serve.py PORT [--no-enforce]

Binds 127.0.0.1:PORT (TCP commands; the state goes over UDP to the client's port), no
gripper, communication constraints enforced unless --no-enforce (20 consecutive missed
cycles abort the motion, as on a real robot). Prints "READY <port>" on stdout once the port
accepts connections and stops cleanly on SIGTERM (a background Python server ignores SIGINT).
"""

import logging
import os
import signal
import socket
import sys
import threading
import time


def main() -> int:
    if len(sys.argv) < 2 or not os.environ.get("FR3_MJCF"):
        print(__doc__, file=sys.stderr)
        return 2
    port = int(sys.argv[1])
    enforce = "--no-enforce" not in sys.argv[2:]
    logging.basicConfig(level=logging.WARNING)
    from franka_sim import FrankaSimServer

    server = FrankaSimServer(
        host="127.0.0.1",
        port=port,
        enable_gripper=False,
        enforce_comm_constraints=enforce,
    )

    def on_term(signum, frame):
        threading.Thread(target=server.stop, daemon=True).start()

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)

    def announce():
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    pass
                # The listener is bound before the physics starts: give it a moment.
                time.sleep(0.3)
                print(f"READY {port}", flush=True)
                return
            except OSError:
                time.sleep(0.05)
        print("NOT READY", flush=True)

    threading.Thread(target=announce, daemon=True).start()
    server.start()
    return 0


if __name__ == "__main__":
    sys.exit(main())

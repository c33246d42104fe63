"""osif: the Python client of osifd, the sensorless impact/force controller daemon.

The 1 kHz loop stays in osifd; this package talks to it over iceoryx2 shared memory with
iceoryx2's own Python bindings (the exact version of the daemon's crate):

    import osif
    with osif.Client() as robot:
        result = robot.probe(f_ref=30.0, f_imp=10.0, hold=1.0)
        print(result.outcome, f"{result.final_f_hat:.1f} N")

The wire types (`StateV3`, `CommandV2`, ...), the code tables (`RefusalReason`, `FieldId`,
`TaskPhaseCode`, `TaskOutcomeCode`, `FaultKind`, ...) and the protocol constants are generated
from the Rust types into `osif._wire` (`cargo run -p osif-wiregen`).
"""

from ._wire import *  # noqa: F401,F403  (the generated wire types, code tables, constants)
from ._wire import WIRE_VERSION, fault_description  # noqa: F401
from .client import Client, Lease, StateStream, Status, Subscription, Task, TaskResult  # noqa: F401
from .errors import (  # noqa: F401
    CommandRefused,
    DaemonLost,
    LeaseLost,
    NoDaemon,
    OsifError,
    Refused,
    RobotFault,
    SetpointRefused,
    TaskAborted,
    TaskFailed,
    TaskTimeout,
    VersionMismatch,
)

__version__ = "0.1.0"

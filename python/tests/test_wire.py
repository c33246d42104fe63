"""The package's wire module is the generated one, of the daemon's iceoryx2 version."""

from __future__ import annotations

import ctypes
import re
from importlib.metadata import version
from pathlib import Path

import osif

REPO = Path(__file__).resolve().parents[2]


def test_the_package_requires_exactly_the_daemons_iceoryx2() -> None:
    lock = (REPO / "Cargo.lock").read_text()
    crate = re.search(r'name = "iceoryx2"\nversion = "([^"]+)"', lock)
    assert crate is not None
    pyproject = (REPO / "python" / "pyproject.toml").read_text()
    assert f'"iceoryx2=={crate.group(1)}"' in pyproject
    assert version("iceoryx2") == crate.group(1)


def test_payloads_have_the_rust_sizes_and_type_names() -> None:
    for cls in osif.PAYLOADS:
        assert ctypes.sizeof(cls) == osif.SIZES[cls.__name__]
        assert cls.type_name() == f"osif::{cls.__name__}"


def test_codes_decode_and_describe() -> None:
    assert osif.RefusalReason.decode(1) == osif.RefusalReason.NOT_FINITE
    assert osif.RefusalReason.decode(999) is None
    assert osif.FieldId.F_REF.kebab == "f-ref"
    assert osif.fault_description(23) == ("a joint reached its position limit margin", 3)
    assert osif.FaultKind.JOINT_POSITION_LIMIT_J4 == 23
    assert osif.COMMAND_NEEDS_LEASE[osif.CommandKind.START_PROBE]
    assert not osif.COMMAND_NEEDS_LEASE[osif.CommandKind.STOP]

"""`osif record --mcap` of a probe, read back with the `mcap` Python reader (the library
Foxglove's and most Python tooling use) and checked against the probe the client saw."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

from mcap.reader import make_reader

import osif
from conftest import Daemon, binary


def test_an_mcap_recording_of_a_probe_reads_back_with_its_json_schema(daemon: Daemon, tmp_path: Path) -> None:
    path = tmp_path / "probe.mcap"
    rec = subprocess.Popen(
        [str(binary("osif", "OSIF_BIN")), "--service-prefix", daemon.prefix, "record", "--mcap", str(path)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(1.0)  # the recorder is subscribed before the task starts (it records from then on)
        with osif.Client(daemon.prefix) as robot:
            result = robot.probe(f_ref=20.0, hold=0.5)
        rec.send_signal(signal.SIGINT)  # Ctrl-C: a normal end, the file finished
        _, err = rec.communicate(timeout=60)
    finally:
        if rec.poll() is None:
            rec.kill()
    assert rec.returncode == 0, err
    assert "recorded" in err and "interrupted" in err, err

    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        (channel,) = summary.channels.values()
        schema = summary.schemas[channel.schema_id]
        assert (channel.topic, channel.message_encoding) == ("/osif/state", "json")
        assert (schema.name, schema.encoding) == ("osif.StateV3", "jsonschema")
        properties = json.loads(schema.data)["properties"]
        messages = [json.loads(m.data) for _, _, m in reader.iter_messages()]

    size = path.stat().st_size
    print(f"\nMCAP of a probe: {len(messages)} messages, {size} bytes ({size / 1e6:.2f} MB)")
    assert summary.statistics.message_count == len(messages)
    assert set(messages[0]) == set(properties)
    seqs = [m["seq"] for m in messages]
    assert all(b > a for a, b in zip(seqs, seqs[1:]))
    # The whole probe is in it: the samples the client counted, and its contact force.
    assert len(messages) >= result.samples
    assert max(m["f_hat"] for m in messages) >= result.peak_f_hat - 1e-9
    assert {"approach", "contact", "hold", "retract"} <= {m["task_phase_name"] for m in messages}

"""The wire format as a third party meets it: a client with only zenoh, msgpack and the shipped JSON Schemas."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from demonet import messages as m
from demonet.testing import free_port
from demonet.wire import SCHEMA_DIR

CLIENT = Path(__file__).resolve().parent / "clients" / "plain_zenoh_client.py"


def test_every_message_names_its_type_and_version_in_its_zenoh_encoding(demonet_bus):
    got = []
    ready = __import__("threading").Event()

    def on_sample(sample):
        got.append(str(sample.encoding))
        ready.set()

    demonet_bus.on_sample(demonet_bus.keys.motions, on_sample)
    pub = demonet_bus.publisher(demonet_bus.keys.motions)
    pub.put(m.DemoBoundary(demo="d", edge="start"))
    assert ready.wait(5)
    assert got == ["application/msgpack;demonet.DemoBoundary/1"] == [m.encoding_of(m.DemoBoundary)]


@pytest.mark.slow
def test_a_learn_decodes_with_only_zenoh_msgpack_and_the_shipped_schemas(demonet_cmd, paper_videos, tmp_path):
    """Every sample of every key during `demonet learn --connect`, decoded by a client importing nothing
    from demonet, matches its key's shipped schema and carries an encoding naming its message."""
    ep, cell = f"tcp/127.0.0.1:{free_port()}", f"w{free_port()}"
    client = subprocess.Popen([sys.executable, str(CLIENT), ep, cell, str(SCHEMA_DIR)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert client.stdout.readline().strip() == "ready", client.stderr.read()
        video = paper_videos["2block-exact"] / "2block-exact.mp4"
        res = subprocess.run([*demonet_cmd, "learn", str(video), "--out", str(tmp_path / "m"), "--quiet",
                              "--connect", ep, "--cell", cell], capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        out, err = client.communicate("done\n", timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
    assert client.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["imported_demonet"] is False
    keys = report["keys"]
    assert {"frames/<camera>", "observations", "motions", "net"} <= set(keys), keys.keys()
    for key, entry in keys.items():
        assert entry["problems"] == [], (key, entry["problems"])
        assert entry["count"] > 0
    assert set(keys["motions"]["types"]) == {"demo", "motion"}
    assert set(keys["motions"]["encodings"]) == {m.encoding_of(m.DemoBoundary), m.encoding_of(m.MotionEvent)}
    assert keys["net"]["encodings"] == [m.encoding_of(m.NetMsg)]

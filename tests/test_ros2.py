"""`demonet record --profile ros2`: a recording a ROS 2 user plays, read back by the ``rosbags`` library (pure
Python, the ROS 2 side) and by mcap-ros2-support's decoder (from the .msg definitions in the file alone)."""

import subprocess
from pathlib import Path

import pytest

from demonet import messages as m
from demonet.record import read_messages, replay

DATA = Path(__file__).parent / "data"


@pytest.fixture
def ros2_recording(demonet_bus, tmp_path):
    """The 3-block demonstration's recording played into a cell recorded with the ros2 profile; the file and
    what was played."""
    from demonet.ros2 import Ros2Recorder

    out = tmp_path / "three.mcap"
    rec = Ros2Recorder(demonet_bus, out)
    played = replay(demonet_bus, DATA / "3block-exact.mcap", fast=True)
    assert rec.wait_received(played, timeout=30), (rec.received, played)
    rec.close()  # writes what is queued
    return out, played, demonet_bus.keys.cell


def test_a_ros2_recording_reads_back_with_rosbags(ros2_recording):
    from rosbags.highlevel import AnyReader

    out, played, cell = ros2_recording
    sent = list(read_messages(DATA / "3block-exact.mcap"))
    frames = [m.decode(m.Frame, d) for t, _, d in sent if t == "frames/front"]
    prefix = f"/demonet/{cell}"
    with AnyReader([out]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types[f"{prefix}/frames/front/image"] == "sensor_msgs/msg/CompressedImage"
        assert types[f"{prefix}/frames/front/annotations"] == "foxglove_msgs/msg/ImageAnnotations"
        assert types[f"{prefix}/net"] == "demonet_msgs/msg/Net"
        assert types[f"{prefix}/net/marking"] == "demonet_msgs/msg/Marking"
        assert types[f"{prefix}/observations"] == types[f"{prefix}/motions"] == "std_msgs/msg/String"
        got = {}
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    images = got[f"{prefix}/frames/front/image"]
    assert len(images) == len([f for f in frames if not f.eos])
    assert all(msg.format == "jpeg" and bytes(msg.data[:2]) == b"\xff\xd8" and msg.header.frame_id == "front"
               for _, msg in images)
    # the header stamps are the log times, on the camera's time: the film's length, though played as fast as
    # possible, and a date of today
    assert all(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t for t, msg in images)
    filmed = frames[-2].stamp - frames[0].stamp
    assert abs((images[-1][0] - images[0][0]) / 1e9 - filmed) < 1e-6 and images[0][0] > 1_600_000_000 * 10**9
    boxes = [msg for _, msg in got[f"{prefix}/frames/front/annotations"] if len(msg.points) == 3]
    assert boxes and {t.text.split()[0] for t in boxes[-1].texts} == {"red", "green", "blue"}
    assert len({(p.outline_color.r, p.outline_color.g, p.outline_color.b) for p in boxes[-1].points}) == 3
    net = got[f"{prefix}/net"][-1][1]
    assert (len(net.places), len(net.transitions)) == (9, 3)
    assert all(a.weight == 1 for t in net.transitions for a in t.inputs)
    markings = [msg for _, msg in got[f"{prefix}/net/marking"]]
    assert markings and all(sum(tok.tokens for tok in mk.tokens) == 3 for mk in markings if mk.tokens)
    import json

    motions = [json.loads(msg.data) for _, msg in got[f"{prefix}/motions"]]
    assert [d["type"] for d in motions].count("motion") == 3


def test_a_ros2_recording_decodes_from_its_own_definitions_with_mcap_ros2_support(ros2_recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, _played, cell = ros2_recording
    counts = {}
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert channel.topic.startswith(f"/demonet/{cell}/")
            counts[schema.name] = counts.get(schema.name, 0) + 1
            if schema.name == "demonet_msgs/msg/Marking":
                assert decoded.revision > 0
    assert {"sensor_msgs/msg/CompressedImage", "foxglove_msgs/msg/ImageAnnotations", "demonet_msgs/msg/Net",
            "demonet_msgs/msg/Marking", "std_msgs/msg/String"} <= set(counts)


def test_replay_of_a_ros2_recording_is_a_one_line_error(ros2_recording, demonet_cmd):
    out, _played, _cell = ros2_recording
    res = subprocess.run([*demonet_cmd, "replay", str(out), "--as-fast-as-possible"], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode != 0 and "ROS 2 recording" in res.stderr and "Traceback" not in res.stderr


def test_ros2_names_and_definitions():
    from demonet.ros2 import definition, topic_name

    assert topic_name("demonet/cell-2/frames/0") == "/demonet/cell_2/frames/_0"
    text = definition("demonet_msgs/msg/Net")
    assert text.count("MSG: ") == len(set(text.split("MSG: ")[1:])) and "MSG: demonet_msgs/Arc" in text
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text

"""The real viewer: Foxglove Studio's open-source web app (npm @foxglove/studio-base 1.48.0, its prebuilt bundle,
on a small page served on loopback) in Debian's headless Chromium driven by playwright-core, opening a
recording of the 3-block demonstration, its ROS 2 recording (``record --profile ros2``) and a live `demonet
view`, as a person would: every topic listed, no problem on the Problems tab, the camera's picture drawn in
the Image panel. Studio 1.48 speaks subprotocol
``foxglove.websocket.v1``, so the live view is reached through demonet's relay.

Opt-in (it installs Chromium and ~40 MB of npm packages on first use, tests/viewer/setup.sh): ``make
test-viewer``, or ``DEMONET_VIEWER=1 pytest -m viewer``."""

import base64
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


HERE = Path(__file__).resolve().parent / "viewer"
DATA = Path(__file__).resolve().parent / "data"

pytestmark = [pytest.mark.viewer, pytest.mark.slow,
              pytest.mark.skipif(os.environ.get("DEMONET_VIEWER") != "1",
                                 reason="the real-viewer test is opt-in: make test-viewer")]


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    """(base URL, served folder): Foxglove Studio's page served on loopback, node_modules installed."""
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "demonet" / "viewer"
    res = subprocess.run(["bash", str(HERE / "setup.sh"), str(cache)], capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    modules = Path(res.stdout.strip().splitlines()[-1])
    root = tmp_path_factory.mktemp("studio")
    (root / "node_modules").symlink_to(modules)
    (root / "www").symlink_to(HERE)
    server = subprocess.Popen([sys.executable, str(HERE / "serve.py"), str(root)], stdout=subprocess.PIPE, text=True)
    try:
        port = int(server.stdout.readline())
        yield f"http://127.0.0.1:{port}", root, modules
    finally:
        server.terminate()
        server.wait(10)


def look(studio, query, topics, image_topic, when_listed=None, timeout_ms=60000):
    """Open Studio on ``query``; (what it listed, what it drew, the page's errors); ``when_listed`` is called
    once every topic is in the list (a live cell starts playing then)."""
    base, _root, modules = studio
    proc = subprocess.Popen(["node", str(HERE / "check.js"), f"{base}/www/index.html?{query}", json.dumps(topics),
                             image_topic, str(timeout_ms)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "NODE_PATH": str(modules)})
    try:
        listed = json.loads(proc.stdout.readline() or "{}")
        if listed.get("event") == "listed" and when_listed is not None:
            when_listed()
        done = json.loads(proc.stdout.readline() or "{}") if listed.get("event") == "listed" else listed
        proc.wait(timeout_ms / 1000 + 60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert done.get("event") == "done", (listed, done, proc.stderr.read()[-2000:])
    return listed, done


def picture_is_drawn(png_b64):
    """The Image panel's region holds a picture: many colours, not one blank fill."""
    import cv2
    import numpy as np

    img = cv2.imdecode(np.frombuffer(base64.b64decode(png_b64), np.uint8), cv2.IMREAD_COLOR)
    return img is not None and float(img.std()) > 15 and len(np.unique(img.reshape(-1, 3), axis=0)) > 200


def open_recording(studio, bus, recorder, name, image_topic):
    """The 3-block demonstration played into ``bus``'s cell, recorded by ``recorder(bus, path)`` into the
    served folder and opened in Studio: (the file's topics, what Studio listed, what it drew)."""
    from mcap.reader import make_reader

    from demonet.record import replay

    base, root, _modules = studio
    out = root / name
    rec = recorder(bus, out)
    played = replay(bus, DATA / "3block-exact.mcap", fast=True)
    assert rec.wait_received(played, timeout=30)
    rec.close()
    with open(out, "rb") as fh:
        topics = sorted(c.topic for c in make_reader(fh).get_summary().channels.values())
    listed, done = look(studio, f"ds=remote-file&ds.url={base}/{name}", topics, image_topic)
    assert listed["topics"] == topics and listed["problems"] == 0, listed
    assert done["errors"] == [] and picture_is_drawn(done["image"])
    return topics, listed, done


def test_studio_opens_a_recording_of_the_three_block_demonstration(studio, demonet_bus):
    from demonet import messages as m
    from demonet.record import Recorder, read_messages

    topics, listed, _done = open_recording(studio, demonet_bus, Recorder, "three-block.mcap",
                                           f"{demonet_bus.keys.prefix}/frames/front/image")
    assert len(topics) == 7, topics  # 7 of 7 listed, 0 problems, the camera drawn (open_recording)
    frames = [m.decode(m.Frame, d).stamp for t, _, d in read_messages(DATA / "3block-exact.mcap")
              if t == "frames/front"][:-1]  # the end-of-stream mark aside
    h, mnt, s = listed["duration"].split(":")
    assert abs(int(h) * 3600 + int(mnt) * 60 + float(s) - (frames[-1] - frames[0])) < 0.2  # plays as filmed


def test_studio_opens_a_ros2_recording_as_ros_topics(studio, demonet_bus):
    from demonet.ros2 import Ros2Recorder

    topics, _listed, _done = open_recording(studio, demonet_bus, Ros2Recorder, "three-block-ros2.mcap",
                                            f"/{demonet_bus.keys.prefix}/frames/front/image")
    assert f"/{demonet_bus.keys.prefix}/net/marking" in topics and f"/{demonet_bus.keys.prefix}/net" in topics


def test_studio_opens_a_live_view_through_the_older_subprotocol(studio, demonet_cmd):
    from cellprocs import cell_with_view

    with cell_with_view(demonet_cmd, "s") as (router, cell, url, spawn):
        prefix = f"demonet/{cell}"
        topics = sorted(f"{prefix}/{k}" for k in ("observations", "motions", "net", "net/picture", "plans",
                                                   "robot/steps", "alive", "frames/front", "frames/front/image",
                                                   "frames/front/annotations"))

        def play():  # once Studio lists the cell's channels: the film plays into the cell
            spawn("replay", str(DATA / "3block-exact.mcap"), "--frames-only", "--connect", router, "--cell", cell)

        listed, done = look(studio, f"ds=foxglove-websocket&ds.url={url}", topics, f"{prefix}/frames/front/image",
                            when_listed=play)
    assert listed["topics"] == topics and listed["problems"] == 0, listed
    assert done["errors"] == [] and picture_is_drawn(done["image"])

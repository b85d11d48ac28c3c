"""End-to-end learning speed, and message latency between stage processes over zenoh (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/pipeline.py

1. ``demonet learn`` (embedded: source -> vision -> motion -> learner over one local zenoh
   session) on the 3-block video: wall time as a multiple of the video's length, median of 3.
2. Latency between two processes through a ``demonet router`` on loopback: a sender process
   publishes MotionEvents (reliable, blocking) at 100/s and raw 320x240 frames at 30/s; a
   receiver process stamps arrival. Same clock: one-way latency, median and p99; frames lost.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from demonet.testing import free_port

ROLE = sys.argv[1] if len(sys.argv) > 1 else ""


def receiver(endpoint: str, n_motion: int, n_frames: int, out: str) -> None:
    from demonet import messages as m
    from demonet.bus import Bus, BusConfig

    lat = {"motion": [], "frame": []}
    with Bus(BusConfig(connect=[endpoint]), cell="bench") as bus:
        inbox = bus.subscribe(bus.keys.all)
        bus.token("receiver")
        deadline = time.monotonic() + 60
        while (len(lat["motion"]) < n_motion or len(lat["frame"]) < n_frames) and time.monotonic() < deadline:
            item = inbox.get(timeout=0.5)
            if item is None:
                continue
            now = time.time()
            key, payload = item
            if key.endswith("/motions"):
                msg = m.decode(m.MotionEvent, payload)
                lat["motion"].append(now - msg.duration)  # the sender put its send time in `duration`
            elif "/frames/" in key:
                msg = m.decode(m.Frame, payload)
                lat["frame"].append(now - msg.stamp)
    Path(out).write_text(json.dumps(lat))


def sender(endpoint: str, n_motion: int, n_frames: int) -> None:
    from demonet import messages as m
    from demonet.bus import Bus, BusConfig
    from demonet.sources import frame_from_array

    img = (np.random.default_rng(0).random((240, 320, 3)) * 255).astype(np.uint8)
    traj = [m.TrajectoryPoint(i / 30, float(i), 0.5) for i in range(40)]
    ch = [m.ObjectChange("red", m.State("L"), m.State("C")), m.ObjectChange("blue", m.State("R"), m.State("R"))]
    with Bus(BusConfig(connect=[endpoint]), cell="bench") as bus:
        assert bus.wait_alive(["receiver"], timeout=10)
        motions = bus.publisher(bus.keys.motions)
        frames = bus.publisher(bus.keys.frames("front"), frames=True)
        t0 = time.monotonic()
        i = j = 0
        while i < n_motion or j < n_frames:
            now = time.monotonic() - t0
            if i < n_motion and now >= i / 100:
                motions.put(m.MotionEvent(demo="b", index=i, object="red", kind="m1", changes=ch, trajectory=traj,
                                          duration=time.time()))
                i += 1
            if j < n_frames and now >= j / 30:
                f = frame_from_array(img, j, time.time(), "b")
                frames.put(f)
                j += 1
            time.sleep(0.001)
        time.sleep(0.5)


def main() -> int:
    if ROLE == "receiver":
        receiver(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
        return 0
    if ROLE == "sender":
        sender(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
        return 0
    from demonet.pipeline import learn
    from demonet.plugins import manager

    with tempfile.TemporaryDirectory() as tmp:
        paths = manager().create("robot", "dmcontrol", {}).demonstrate("3block-exact", Path(tmp) / "v")
        import cv2

        cap = cv2.VideoCapture(str(paths["video"]))
        length = cap.get(cv2.CAP_PROP_FRAME_COUNT) / cap.get(cv2.CAP_PROP_FPS)
        cap.release()
        runs = []
        for k in range(3):
            res = learn([paths["video"]], Path(tmp) / f"m{k}", quiet=True)
            runs.append(res.seconds)
        med = statistics.median(runs)
        print(f"learn 3-block video: {length:.1f} s of video in {med:.2f} s (median of 3) = "
              f"{med / length:.2f} x its length; places {len(res.net.places)}, transitions {len(res.net.transitions)}")
        ep = f"tcp/127.0.0.1:{free_port()}"
        exe = str(Path(sys.executable).parent / "demonet")
        router = subprocess.Popen([exe, "router", "--listen", ep], stderr=subprocess.DEVNULL)
        out = Path(tmp) / "lat.json"
        n_motion, n_frames = 1000, 300
        try:
            time.sleep(0.5)
            rec = subprocess.Popen([sys.executable, __file__, "receiver", ep, str(n_motion), str(n_frames), str(out)])
            snd = subprocess.Popen([sys.executable, __file__, "sender", ep, str(n_motion), str(n_frames)])
            snd.wait(120)
            rec.wait(120)
        finally:
            router.terminate()
            router.wait(5)
        lat = json.loads(out.read_text())
        for kind, n in (("motion", n_motion), ("frame", n_frames)):
            ms = np.array(lat[kind]) * 1000
            print(f"{kind:>6} events: {len(ms)}/{n} received, latency median {np.median(ms):.2f} ms, "
                  f"p99 {np.percentile(ms, 99):.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())

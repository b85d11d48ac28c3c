"""Frames per second of the vision stage, and of decoding, at 640x480, 320x240 and 1280x720 (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/vision_fps.py [--runs 3] [--no-bus]

Films the 3-block demonstration: the simulator at 640x480 and 320x240 (its offscreen buffer is 640 wide), the
OpenCV renderer (demonet_kit.drawn) at 640x480 and 1280x720. Per film:

- decode: the mp4 read by OpenCV;
- in turn: the ``som`` vision over the decoded frames in memory, one ``process`` after another;
- ahead: the same, each frame handed to ``prefetch`` before the frame before it is processed, as the vision
  stage's runner does for a file or recording (its segmentation's first part in the worker process,
  docs/vision.md);
- stage: ``demonet run vision --impl som`` as a process of its own, fed by ``demonet run source --impl video``
  (another process) over zenoh on loopback: the observations' rate from the first to the last, as a cell
  plays a recorded film (credit of 8 frames). Medians of ``--runs``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from demonet.plugins import manager
from demonet.sources import frame_from_array, read_video

EXE = str(Path(sys.executable).parent / "demonet")


def decode(path: Path) -> tuple[list, float]:
    t0 = time.perf_counter()
    frames, _fps = read_video(path)
    return frames, time.perf_counter() - t0


def in_memory(msgs: list, ahead: bool) -> float:
    from demonet.perception.vision.ahead import ahead as worker

    v = manager().create("vision", "som", {})
    if ahead and not worker().wait_ready(60):  # (its start-up is the stage's, not a frame's)
        raise RuntimeError("the worker process did not start")
    t0 = time.perf_counter()
    for i, msg in enumerate(msgs):
        if ahead and i + 1 < len(msgs):
            v.prefetch(msgs[i + 1])
        v.process(msg)
    rate = len(msgs) / (time.perf_counter() - t0)
    if ahead:
        worker().stop()  # (and this process's OpenCV threads as they were, for the runs in turn)
    return rate


def as_stage(video: Path, frames: int) -> float:
    """The vision stage's rate in a process of its own, fed by a source process over zenoh."""
    from demonet.bus import Bus, BusConfig
    from demonet.testing import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    vis = subprocess.Popen([EXE, "run", "vision", "--impl", "som", "--listen", ep, "--cell", "fps"],
                           stderr=subprocess.DEVNULL)
    try:
        with Bus(BusConfig(connect=[ep]), cell="fps") as bus:
            if not bus.wait_alive(["vision"], timeout=60):
                raise RuntimeError("the vision stage did not come up")
            inbox = bus.subscribe(bus.keys.observations)
            src = subprocess.Popen([EXE, "run", "source", "--impl", "video", "--option", f"path={video}",
                                    "--connect", ep, "--cell", "fps"], stderr=subprocess.DEVNULL)
            stamps = []
            try:
                while len(stamps) < frames and (item := inbox.get(timeout=30)) is not None:
                    stamps.append(time.perf_counter())
            finally:
                src.wait(60)
        if len(stamps) < frames:
            raise RuntimeError(f"{len(stamps)} of {frames} observations")
        return (len(stamps) - 1) / (stamps[-1] - stamps[0])
    finally:
        vis.terminate()
        vis.wait(10)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-bus", action="store_true", help="skip the stage over zenoh")
    a = ap.parse_args()
    sim = manager().create("robot", "dmcontrol", {})
    print(f"{'film':<16}{'frames':>7}{'decode':>9}{'in turn':>9}{'ahead':>8}{'stage':>8}   (frames/s, medians of "
          f"{a.runs})")
    with tempfile.TemporaryDirectory() as tmp:
        films = []
        for size in ("640x480", "320x240"):
            films.append((f"sim {size}", sim.demonstrate("3block-exact", Path(tmp) / size, size=size)["video"]))
        from demonet_kit.drawn import film
        from demonet_kit.scenario import load_scenario

        for w, h in ((640, 480), (1280, 720)):
            films.append((f"drawn {w}x{h}", film(load_scenario("3block-exact"), Path(tmp) / f"d{w}", None, w, h)["video"]))
        for name, video in films:
            dec, turn, ahead, stage = [], [], [], []
            for _ in range(a.runs):
                frames, secs = decode(video)
                dec.append(len(frames) / secs)
                msgs = [frame_from_array(f, i, i / 30, "bench") for i, f in enumerate(frames)]
                turn.append(in_memory(msgs, ahead=False))
                ahead.append(in_memory(msgs, ahead=True))
                if not a.no_bus:
                    stage.append(as_stage(Path(video), len(frames) + 1))  # (+1: the end of the stream's)
            med = statistics.median
            st = f"{med(stage):>8.0f}" if stage else f"{'-':>8}"
            print(f"{name:<16}{len(frames):>7}{med(dec):>9.0f}{med(turn):>9.0f}{med(ahead):>8.0f}{st}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Frames per second of the vision stage alone, and of decoding, at 640x480 and 320x240 (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/vision_fps.py

Films the 3-block demonstration at both sizes, then per size: decode the mp4 (OpenCV),
and run the ``som`` vision over the decoded frames (in memory), three runs each, medians.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from demonet.plugins import manager
from demonet.sources import frame_from_array, read_video


def decode(path: Path) -> tuple[list, float]:
    t0 = time.perf_counter()
    frames, _fps = read_video(path)
    return frames, time.perf_counter() - t0


def main() -> int:
    sim = manager().create("robot", "dmcontrol", {})
    print(f"{'size':<9}{'frames':>7}{'decode fps':>12}{'vision fps':>12}{'decode share':>14}   (medians of 3)")
    with tempfile.TemporaryDirectory() as tmp:
        for size in ("640x480", "320x240"):
            paths = sim.demonstrate("3block-exact", Path(tmp) / size, size=size)
            dec, vis = [], []
            for _ in range(3):
                frames, secs = decode(paths["video"])
                dec.append(len(frames) / secs)
                msgs = [frame_from_array(f, i, i / 30, "bench") for i, f in enumerate(frames)]
                v = manager().create("vision", "som", {})
                t0 = time.perf_counter()
                for msg in msgs:
                    v.process(msg)
                vis.append(len(msgs) / (time.perf_counter() - t0))
            d, f = statistics.median(dec), statistics.median(vis)
            share = (1 / d) / (1 / d + 1 / f)
            print(f"{size:<9}{len(frames):>7}{d:>12.0f}{f:>12.0f}{share:>13.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

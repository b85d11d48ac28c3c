"""Wall time of `demonet learn` (the whole command, start-up included) against the video's length
(docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/learn_speed.py

The 3-block demonstration filmed by the simulator at 640x480 and 320x240, and drawn by the OpenCV
renderer under every webcam condition at 640x480; each learned 5 times by the CLI in its own
process; medians. Target: at most 0.2 x the video's length.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from demonet.conditions import conditions_for
from demonet.visioncheck import film_set


def main() -> int:
    exe = str(Path(sys.executable).parent / "demonet")
    print(f"{'video':<34}{'length':>8}{'learn (median of 5)':>22}{'ratio':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        cases = []
        for size in ((640, 480), (320, 240)):
            v = film_set("sim", conditions_for("clean"), size, Path(tmp) / f"sim{size[0]}", ("3block-exact",))
            cases.append((f"simulator, clean, {size[0]}x{size[1]}", v["3block-exact"] / "3block-exact.mp4"))
        v = film_set("drawn", conditions_for("all", 11), (640, 480), Path(tmp) / "drawn", ("3block-exact",))
        cases.append(("drawn, all conditions, 640x480", v["3block-exact"] / "3block-exact.mp4"))
        import cv2

        for label, video in cases:
            cap = cv2.VideoCapture(str(video))
            length = cap.get(cv2.CAP_PROP_FRAME_COUNT) / (cap.get(cv2.CAP_PROP_FPS) or 30)
            cap.release()
            runs = []
            for i in range(5):
                out = Path(tmp) / f"m{i}"
                t0 = time.perf_counter()
                subprocess.run([exe, "learn", str(video), "--out", str(out), "--quiet"], check=True,
                               capture_output=True)
                runs.append(time.perf_counter() - t0)
            t = statistics.median(runs)
            print(f"{label:<34}{length:>7.1f}s{t:>20.2f} s{t / length:>8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

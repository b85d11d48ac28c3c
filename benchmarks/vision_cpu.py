"""Frames per CPU-second of the vision stage (som), single-threaded, side by side for two source trees:
a measure that holds on a shared, loaded machine where wall-clock frames per second do not.

    git worktree add /tmp/before b3db688
    .venv/bin/python benchmarks/vision_cpu.py VIDEO /tmp/before .     # the same frames, each tree in turn

Each tree runs in its own process (its core and its vision_som plugin first on the path), three runs of
every frame of VIDEO through the vision stage in memory; the median of the three is printed.
"""

from __future__ import annotations

import subprocess
import sys

CHILD = r"""
import os, statistics, sys, time
import cv2
cv2.setNumThreads(1)
tree, video = sys.argv[1], sys.argv[2]
sys.path[:0] = [os.path.join(tree, "core"), os.path.join(tree, "plugins", "vision_som")]
import demonet
assert os.path.realpath(demonet.__file__).startswith(os.path.realpath(tree)), demonet.__file__
from demonet.sources import frame_from_array, read_video
from demonet_vision_som.backend import som_vision
frames, fps = read_video(video)
msgs = [frame_from_array(f, i, i / fps, demo="d") for i, f in enumerate(frames)]
rates = []
for _ in range(3):
    vis = som_vision({})
    t = time.process_time()
    for m in msgs:
        vis.process(m)
    rates.append(len(msgs) / (time.process_time() - t))
h, w = frames[0].shape[:2]
print(f"{tree}: {w}x{h}, {len(msgs)} frames: {statistics.median(rates):.0f} frames per CPU-second (median of 3)")
"""


def main() -> int:
    if len(sys.argv) < 3:
        print(__doc__)
        return 2
    video, trees = sys.argv[1], sys.argv[2:]
    for tree in trees:
        subprocess.run([sys.executable, "-c", CHILD, tree, video], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

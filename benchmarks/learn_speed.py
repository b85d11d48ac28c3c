"""Wall time of `demonet learn` (the whole command, start-up included) against the video's length
(docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/learn_speed.py [--runs 5] [--videos DIR] [--vs TREE]

The 3-block demonstration filmed by the simulator at 640x480 and 320x240, and drawn by the OpenCV
renderer under every webcam condition at 640x480; each learned ``--runs`` times by the CLI in its own
process; medians. Target: at most 0.2 x the video's length. Each checkout's sources are compiled to bytecode
first, as `make` leaves them (where PYTHONDONTWRITEBYTECODE is set, a `demonet` process would otherwise compile
them again every time it starts). ``--videos DIR`` keeps the films there (and
films only what is missing). ``--vs TREE``: another checkout of demonet (``git worktree add TREE REV``)
learns the same videos in turn with this one, run for run (its ``core``, ``plugins/*`` and ``examples/*``
first on ``PYTHONPATH``, the same virtualenv), and both medians are printed side by side: a comparison
that holds on a machine whose speed drifts.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from demonet_kit.conditions import conditions_for
from demonet_kit.visioncheck import film_set

HERE = Path(__file__).resolve().parents[1]


def tree_env(tree: Path) -> dict[str, str]:
    """The environment in which ``demonet`` runs the code of checkout ``tree``."""
    kit = [tree / "kit"] if (tree / "kit" / "pyproject.toml").exists() else []  # (the kit in core/ before #30)
    dirs = [tree / "core"] + kit + sorted(p for group in ("plugins", "examples") for p in (tree / group).glob("*")
                                    if (p / "pyproject.toml").exists())
    return {**os.environ, "PYTHONPATH": os.pathsep.join(str(d) for d in dirs)}


def learn_once(exe: str, video: Path, out: Path, env: dict[str, str] | None) -> tuple[float, float]:
    """(wall seconds, CPU seconds: user + system, every thread) of one `demonet learn` process."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([exe, "learn", str(video), "--out", str(out), "--quiet"], check=True, capture_output=True,
                   env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--videos", type=Path, help="film into (and reuse) this folder")
    ap.add_argument("--vs", type=Path, metavar="TREE", help="another checkout, learning the same videos in turn")
    args = ap.parse_args()
    exe = str(Path(sys.executable).parent / "demonet")
    trees = [("this", tree_env(HERE))] + ([(str(args.vs), tree_env(args.vs.resolve()))] if args.vs else [])
    for tree in [HERE] + ([args.vs.resolve()] if args.vs else []):  # their bytecode, as `make` leaves it
        subprocess.run([sys.executable, "-m", "compileall", "-q", "-j", "0",  # (what fails to compile, said)
                        *(str(tree / d) for d in ("core", "kit", "plugins", "examples") if (tree / d).is_dir())])
    head = "".join(f"{'learn: ' + name:>26}{'ratio':>7}{'CPU':>8}" for name, _ in trees)
    print(f"{'video':<34}{'length':>8}{head}   (medians of {args.runs}; CPU: user + system seconds)")
    with tempfile.TemporaryDirectory() as tmp:
        root = args.videos or Path(tmp)
        cases = []
        for size in ((640, 480), (320, 240)):
            v = film_set("sim", conditions_for("clean"), size, root / f"sim{size[0]}", ("3block-exact",))
            cases.append((f"simulator, clean, {size[0]}x{size[1]}", v["3block-exact"] / "3block-exact.mp4"))
        v = film_set("drawn", conditions_for("all", 11), (640, 480), root / "drawn", ("3block-exact",))
        cases.append(("drawn, all conditions, 640x480", v["3block-exact"] / "3block-exact.mp4"))
        import cv2

        for c, (label, video) in enumerate(cases):
            cap = cv2.VideoCapture(str(video))
            length = cap.get(cv2.CAP_PROP_FRAME_COUNT) / (cap.get(cv2.CAP_PROP_FPS) or 30)
            cap.release()
            runs: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in trees}
            for i in range(args.runs):
                for k, (name, env) in enumerate(trees):  # in turn, run for run; a new model folder each run
                    runs[name].append(learn_once(exe, video, Path(tmp) / f"m{c}-{i}-{k}", env))
            cells = ""
            for name, _ in trees:
                wall = statistics.median(w for w, _ in runs[name])
                cpu = statistics.median(c for _, c in runs[name])
                cells += f"{wall:>24.2f} s{wall / length:>7.2f}{cpu:>7.2f}s"
            print(f"{label:<34}{length:>7.1f}s{cells}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

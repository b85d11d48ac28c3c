"""Condition x case: does each vision learn the paper's nets (and two tasks past the paper) from
webcam-like video? (docs/BENCHMARKS.md)

    .venv/bin/python benchmarks/vision_conditions.py                      # the table in BENCHMARKS.md
    .venv/bin/python benchmarks/vision_conditions.py --renderers drawn --sizes 320x240 --visions som

For each renderer (the simulator, and demonet.drawn's OpenCV renderer), frame size and condition
(each alone, then all together), the paper's demonstrations and the two tasks are filmed, every model
is learned from the videos with each vision, and every case is planned from its pictures
(demonet.visioncheck). A cell says how many of the 9 cases hold; below the table, what was learned
where a case fails.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from demonet.conditions import NAMES, conditions_for
from demonet.visioncheck import check_cases, film_set


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--renderers", default="drawn,sim")
    ap.add_argument("--sizes", default="320x240,640x480")
    ap.add_argument("--conditions", default=",".join(["clean", *NAMES, "all"]))
    ap.add_argument("--visions", default="som,grid")
    ap.add_argument("--seed", type=int, default=11, help="which draw of each condition (not a tuned one)")
    args = ap.parse_args()
    visions = args.visions.split(",")
    conds = args.conditions.split(",")
    rows, failures = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for renderer in args.renderers.split(","):
            for size in args.sizes.split(","):
                w, h = (int(v) for v in size.split("x"))
                for cond in conds:
                    t0 = time.perf_counter()
                    root = Path(tmp) / f"{renderer}-{size}-{cond}"
                    videos = film_set(renderer, conditions_for(cond, args.seed), (w, h), root / "videos")
                    cells = []
                    for vision in visions:
                        res = check_cases(videos, root / f"models-{vision}", vision=vision)
                        held = sum(r.holds for r in res)
                        cells.append(f"{held}/{len(res)}")
                        failures += [f"{renderer} {size} {cond} {vision}: {r.case}: {r.learned}"
                                     for r in res if not r.holds]
                    rows.append((renderer, size, cond, *cells))
                    print(f"{renderer:<6}{size:<9}{cond:<9}" + "".join(f"{c:>8}" for c in cells)
                          + f"   ({time.perf_counter() - t0:.0f} s)", flush=True)
    print()
    print("| renderer | size | condition | " + " | ".join(visions) + " |")
    print("|---|---|---|" + "---|" * len(visions))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    if failures:
        print("\nwhere a case fails (places/transitions, markings, plan):")
        for f in failures:
            print("  " + f)
    return 0


if __name__ == "__main__":
    sys.exit(main())

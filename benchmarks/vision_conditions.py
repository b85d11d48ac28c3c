"""Condition x case: does each vision learn the paper's nets (and two tasks past the paper) from
webcam-like video? (docs/BENCHMARKS.md)

    .venv/bin/python benchmarks/vision_conditions.py                      # the table in BENCHMARKS.md
    .venv/bin/python benchmarks/vision_conditions.py --renderers drawn --sizes 320x240 --visions som
    .venv/bin/python benchmarks/vision_conditions.py --looks muted,wood,printed --demonstrators hand,glove:red,arm \
        --conditions clean,all      # blocks as they really look, any demonstrator (issue #26)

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

from demonet_kit.conditions import NAMES, conditions_for, with_look
from demonet_kit.visioncheck import check_cases, film_set


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--renderers", default="drawn,sim")
    ap.add_argument("--sizes", default="320x240,640x480")
    ap.add_argument("--conditions", default=",".join(["clean", *NAMES, "all"]))
    ap.add_argument("--visions", default="som,grid")
    ap.add_argument("--seed", type=int, default=11, help="which draw of each condition (not a tuned one)")
    ap.add_argument("--looks", default="plain", help="how the blocks look: plain, muted, wood, printed")
    ap.add_argument("--demonstrators", default="hand", help="hand, glove[:COLOUR], arm[:COLOUR]")
    args = ap.parse_args()
    visions = args.visions.split(",")
    conds = args.conditions.split(",")
    rows, failures = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for renderer in args.renderers.split(","):
            for size in args.sizes.split(","):
                w, h = (int(v) for v in size.split("x"))
                for look, who, cond in [(lk, d, c) for lk in args.looks.split(",")
                                        for d in args.demonstrators.split(",") for c in conds]:
                    t0 = time.perf_counter()
                    root = Path(tmp) / f"{renderer}-{size}-{look}-{who.replace(':', '-')}-{cond}"
                    c = with_look(conditions_for(cond, args.seed), look, who)
                    videos = film_set(renderer, c, (w, h), root / "videos")
                    cells = []
                    for vision in visions:
                        res = check_cases(videos, root / f"models-{vision}", vision=vision)
                        held = sum(r.holds for r in res)
                        cells.append(f"{held}/{len(res)}")
                        failures += [f"{renderer} {size} {look} {who} {cond} {vision}: {r.case}: {r.learned}"
                                     for r in res if not r.holds]
                    rows.append((renderer, size, look, who, cond, *cells))
                    print(f"{renderer:<6}{size:<9}{look:<8}{who:<11}{cond:<9}" + "".join(f"{c:>8}" for c in cells)
                          + f"   ({time.perf_counter() - t0:.0f} s)", flush=True)
    print()
    print("| renderer | size | look | demonstrator | condition | " + " | ".join(visions) + " |")
    print("|---|---|---|---|---|" + "---|" * len(visions))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    if failures:
        print("\nwhere a case fails (places/transitions, markings, plan):")
        for f in failures:
            print("  " + f)
    return 0


if __name__ == "__main__":
    sys.exit(main())

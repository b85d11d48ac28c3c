"""Imitation success rate: every paper case, N times each with a randomised start (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/imitation_success.py [--runs 20] [--robot dmcontrol|jaco]

The models are learned once from the simulator's videos (as `demonet demo` does). Each run
films the case's start scenario with a new seed (position jitter 0.08 block, lighting and
camera jitter), plans from its first picture to the case's goal picture, and has the arm carry
the plan out; success = the marking the camera sees at the end is the goal marking; truth = the
simulator's ground truth (every block within a quarter block of the goal picture's layout, and level).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

from demonet_kit.demo import CASES, MODELS
from demonet.pipeline import learn
from demonet.plugins import manager


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--robot", default="dmcontrol", help="the robot that imitates (a World: dmcontrol, jaco)")
    args = ap.parse_args()
    pm = manager()
    sim = pm.create("robot", "dmcontrol", {})
    from demonet_robot_dmcontrol.demonstrator import demonstrate
    from demonet_kit.scenario import load_scenario

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for s in {s for v in MODELS.values() for s in v} | {c.pictures[2] for c in CASES}:
            sim.demonstrate(s, tmp / "demos" / s)
        models = {name: learn([tmp / "demos" / d / f"{d}.mp4" for d in demos], tmp / "models" / name, quiet=True)
                  for name, demos in MODELS.items()}
        print(f"robot {args.robot}\n{'case':<40}{'camera':>10}{'truth':>10}")
        total = ok_all = truth_all = 0
        for c in CASES:
            ok = truth = 0
            for run in range(args.runs):
                sc = load_scenario(c.pictures[0])
                sc = replace(sc, seed=1000 + run, jitter=0.08, light=0.15, camera=0.002, name=f"{sc.name}-{run}")
                start_dir = tmp / "starts" / f"{c.name}-{run}".replace(" ", "_")
                paths = demonstrate(sc, start_dir)
                robot = pm.create("robot", args.robot, {"model_dir": str(models[c.model].model_dir)})
                goal = tmp / "demos" / c.pictures[2] / f"{c.pictures[3]}.png"
                try:
                    from demonet.usecases.imitate import imitate

                    res = imitate(robot, models[c.model].model_dir, paths[c.pictures[1]], goal, start_dir / "imit",
                                  name=args.robot)
                    ok += bool(res["success"])
                    truth += bool(res.get("truth_success"))
                except Exception as exc:  # an error is a failed run
                    print(f"   run {run}: {type(exc).__name__}: {exc}")
            total += args.runs
            ok_all += ok
            truth_all += truth
            print(f"{c.setting + ', ' + c.name:<40}{ok:>6}/{args.runs}{truth:>6}/{args.runs}", flush=True)
        print(f"{'all':<40}{ok_all:>6}/{total}{truth_all:>6}/{total}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

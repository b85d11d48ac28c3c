"""Where the NAO-style arm reaches (issue #28, item 3; docs/BENCHMARKS.md): the table as each of the simulator's
lenses sees it, and the arm's IK error at the grasp point of a block at every tower level up to six, across it.

    .venv/bin/python benchmarks/reach.py [--levels 6] [--columns 9]

For each lens ("" the demonstrations', "wide" the scenes'), the x range of the table the camera sees (the
table line at the image's left and right edges, on the blocks' plane), then ``--columns`` positions across it
(a block's centre half a block in from each edge) and the IK error (mm, from the ready pose, 300 iterations,
on the IK's own data: nothing moves) of the grasp point of a block at each level, the torso on its rail where
the arm puts it for that point (`demonet_robot_dmcontrol.arm.rail_of`; ``--no-rail``: at 0, the arm alone).
The arm stops a carry at 8 mm and refuses a move missed by more than 4 mm (docs/simulation.md)."""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def main() -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", type=int, default=6)
    ap.add_argument("--columns", type=int, default=9)
    ap.add_argument("--no-rail", action="store_true", help="the torso kept at 0 on its rail (the arm alone)")
    args = ap.parse_args()
    from demonet_kit.arm import READY
    from demonet_robot_dmcontrol.arm import REACH_TOL, SimArm, grasp_point, rail_of
    from demonet_robot_dmcontrol.parts import BLOCK
    from demonet_robot_dmcontrol.world import World, WorldOptions

    for view in ("", "wide"):
        w = World(WorldOptions(blocks=["red"], with_hand=False, view=view))
        edges = []
        for u in (0, w.options.width):
            for v in range(w.options.height):
                p = w.unproject(u, v, plane_y=0.0)
                if p[2] <= 0.0:  # the first row from the top that is on or below the table
                    edges.append(float(p[0]))
                    break
        lo, hi = min(edges), max(edges)
        print(f"lens {view or 'demonstrations'}: the camera sees the table from x = {lo:+.3f} to {hi:+.3f} m "
              f"({lo / BLOCK:+.1f} to {hi / BLOCK:+.1f} block widths)")
        arm = SimArm(w)
        reached = total = 0
        for x in np.linspace(lo + BLOCK / 2, hi - BLOCK / 2, args.columns):
            row = []
            for level in range(args.levels):
                point = grasp_point(np.array([x, 0.0, BLOCK / 2 + level * BLOCK]))
                _, err = arm.ik.solve(point, READY, iters=300) if args.no_rail else arm.solve(point, READY, 300)[:2]
                row.append(1000 * err)
                reached += err <= REACH_TOL
                total += 1
            print(f"  x {x:+.3f} m ({x / BLOCK:+.1f} blocks), rail {0.0 if args.no_rail else rail_of(point):+.3f} m: "
                  f"IK error (mm) at levels 1-{args.levels}: "
                  + " ".join(f"{e:.1f}" for e in row))
        print(f"  within {1000 * REACH_TOL:.0f} mm: {reached}/{total}")
        w.close() if hasattr(w, "close") else None
    return 0


if __name__ == "__main__":
    sys.exit(main())

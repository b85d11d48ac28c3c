"""Generalization past what was shown (issue #17; docs/BENCHMARKS.md): models learned with the `lifted`
learner from the simulator's films of three demonstrations, imitated on scenes they never showed.

    .venv/bin/python benchmarks/generalize.py [--layouts 20] [--tasks stack2,tower4,tower5,tower6,stacks33,bridge3] [--robot jaco]
        [--spread table] [--renderer drawn]

Per task, ``--layouts`` seeded random layouts (`demonet demonstrate --blocks N --seed S --goal G`): the
imitation in the simulator (`demonet imitate`, goal given as a picture) judged by the camera (`success`)
and by the simulator's ground truth (`truth_success`), the plan's length against the blocks the goal moves,
planning time (astar on the grounded net, the median) and the grounded net's size. Then the same pictures
with the paper's learner (a model learned from the same film): how many it refuses. ``--spread table``: the
layouts over the whole table the wide lens sees, the outermost two blocks at its edges (`demonstrate --spread
table`). ``--renderer drawn``: the demonstrations filmed and the scenes pictured by the OpenCV renderer, not
the simulator (the robot imitates in the simulator from those pictures)."""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEMONET = [str(Path(sys.executable).parent / "demonet")]
TASKS = {  # name: (demonstration, blocks, goal, colours for the paper's contrast)
    "stack2": ("2block-exact", 2, "tower:2@free", "red,blue"),
    "tower4": ("tower-of-three", 4, "tower:4", ""),
    "tower5": ("tower-of-three", 5, "tower:5", ""),
    "tower6": ("tower-of-three", 6, "tower:6", ""),
    "stacks33": ("4block-two-stacks", 6, "stacks:3,3", ""),
    "bridge3": ("3block-exact", 3, "bridge", ""),
}


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*DEMONET, *args], capture_output=True, text=True)


def models(root: Path, demos: set[str], renderer: list[str]) -> dict[str, dict[str, Path]]:
    out: dict[str, dict[str, Path]] = {}
    for name in sorted(demos):
        film = root / "films" / name
        assert run("demonstrate", name, "--out", str(film), *renderer).returncode == 0
        out[name] = {}
        for learner in ("lifted", "paper"):
            model = root / f"{name}-{learner}"
            p = run("learn", str(film / f"{name}.mp4"), "--out", str(model), "--impl-learner", learner, "--quiet")
            assert p.returncode == 0, p.stderr
            out[name][learner] = model
    return out


def main() -> int:
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(1))
    ap = argparse.ArgumentParser()
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--robot", default="dmcontrol", help="the robot that imitates (a World: dmcontrol, jaco)")
    ap.add_argument("--spread", default="", choices=["", "table"], help="table: layouts over the whole table")
    ap.add_argument("--renderer", default="sim", choices=["sim", "drawn"], help="who films and pictures (demonstrate)")
    args = ap.parse_args()
    tasks = [t for t in args.tasks.split(",") if t]
    from demonet.interfaces import Budget
    from demonet.pipeline import grounding_for
    from demonet.plugins import manager

    astar = manager().create("planner", "astar", {})
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        renderer = ["--renderer", args.renderer]
        learned = models(root, {TASKS[t][0] for t in tasks}, renderer)
        for task in tasks:
            demo, n, goal, colours = TASKS[task]
            ok = truth = shortest = refused = 0
            times, sizes, failures = [], [], []
            t0 = time.perf_counter()
            for i in range(args.layouts):
                seed = args.first_seed + i
                scene = root / task / f"scene-{seed}"
                extra = (["--colours", colours] if colours else []) + (["--spread", args.spread] if args.spread else []) + renderer
                p = run("demonstrate", "--blocks", str(n), "--seed", str(seed), "--goal", goal, *extra,
                        "--out", str(scene))
                assert p.returncode == 0, p.stderr
                sc = json.loads((scene / "scene.json").read_text())
                moved = sum(sc["start"][b] != sc["goal"][b] for b in sc["blocks"])
                g = grounding_for(learned[demo]["lifted"], str(scene / "initial.png"), str(scene / "final.png"))
                c0 = time.perf_counter()
                try:  # a scene the grounding has no plan for is a layout lost, not the end of the benchmark
                    reply = astar.plan(g.net, g.initial, g.final, Budget(max_seconds=30))
                    shortest += len(reply.plan) == moved
                except Exception as exc:  # noqa: BLE001 - recorded with the layout
                    failures.append(f"{seed}: no plan on the grounded net: {str(exc)[:120]}")
                times.append(time.perf_counter() - c0)
                sizes.append((len(g.net.places), len(g.net.transitions)))
                out = root / task / f"imitation-{seed}"
                p = run("imitate", str(learned[demo]["lifted"]), "--initial", str(scene / "initial.png"),
                        "--final", str(scene / "final.png"), "--out", str(out), "--robot", args.robot)
                try:
                    res = json.loads((out / "result.json").read_text())
                except (OSError, ValueError):
                    res = {"problem": p.stderr.strip().splitlines()[-1:] or ["?"]}
                ok += bool(res.get("success"))
                truth += bool(res.get("truth_success"))
                if not res.get("truth_success"):
                    failures.append(f"{seed}: {str(res.get('problem') or res.get('truth'))[:140]}")
                p = run("plan", str(learned[demo]["paper"]), "--initial", str(scene / "initial.png"),
                        "--final", str(scene / "final.png"))
                refused += p.returncode != 0
            row = {"robot": args.robot, "renderer": args.renderer, "spread": args.spread or "middle", "task": task, "demonstration": demo, "blocks": n, "goal": goal, "layouts": args.layouts,
                   "camera_success": ok, "truth_success": truth, "shortest": shortest,
                   "plan_ms_median": round(1000 * statistics.median(times), 1),
                   "plan_ms_max": round(1000 * max(times), 1),
                   "net_places": statistics.median(s[0] for s in sizes),
                   "net_transitions": statistics.median(s[1] for s in sizes),
                   "paper_refused": refused, "seconds": round(time.perf_counter() - t0)}
            rows.append(row)
            print(json.dumps(row), flush=True)
            for f in failures:
                print(f"  {task} {f}", flush=True)
    print("| task | blocks | goal | truth success | camera success | shortest plans | planning (median / max) "
          "| grounded net | paper's learner refuses |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} (from {r['demonstration']}) | {r['blocks']} | `{r['goal']}` | "
              f"{r['truth_success']}/{r['layouts']} | {r['camera_success']}/{r['layouts']} | "
              f"{r['shortest']}/{r['layouts']} | {r['plan_ms_median']} / {r['plan_ms_max']} ms | "
              f"{r['net_places']:g} places, {r['net_transitions']:g} transitions | "
              f"{r['paper_refused']}/{r['layouts']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

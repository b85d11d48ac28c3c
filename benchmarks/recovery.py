"""Recovery from faults (issue #16; docs/BENCHMARKS.md): for the 2-block and 3-block tasks, each fault kind
at each step, N seeds each, with `--corrections auto`: truth-judged success, re-plans, corrections asked
for; then the same runs again with the corrected model (corrections asked for should be 0).

    .venv/bin/python benchmarks/recovery.py [--seeds 1] [--first-seed 0] [--tasks 2block,3block] [--kinds drop,knock,undo,swap] [--jobs 2] [--robot jaco]

Each run is `demonet imitate MODEL --initial I --final F --fault KIND@STEP --corrections auto`, a process
of its own, on a fresh copy of the learned model; the second pass runs it again on the corrected model.
Seeds vary the start: each seed lays the demonstration's blocks out again with its own jitter (the
scenario's layout, `variation.seed` = the seed and `jitter` 0.15 block, given to imitate as `--scenario`),
so the paper's absolute places still hold them. A robot that sets its blocks up from the start picture
rather than from a scenario (the JACO) gets that start filmed instead (`demonet demonstrate` of the same
start scenario, its `initial.png` given as `--initial`): `--starts picture`, the default for every robot
but `dmcontrol`. ``--learner lifted`` runs the same with the lifted
learner (issue #17), whose grounded net re-plans a swap and re-grounds a block knocked somewhere new.
The second pass repeats the fault with a new landing (`--landing new`, the default; issue #28): a drop lets
go at another point of the carry (`drop@STEP:F`, F drawn per seed from 0.25-0.75, the two passes at least
0.2 apart), a knock pushes the block another distance or the other way (`knock@STEP:D`); undo and swap
land where they must. `--landing same` repeats the first pass's fault as it was.
About half a minute a run here."""

from __future__ import annotations

import argparse
import json
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

DEMONET = str(Path(sys.executable).parent / "demonet")
TASKS = {"2block": ("2block-exact", 2), "3block": ("3block-exact", 3)}


def run(args: list[str]) -> dict:
    res = subprocess.run([DEMONET, *args], capture_output=True, text=True, timeout=1800)
    out = Path(args[args.index("--out") + 1]) / "result.json"
    doc = json.loads(out.read_text()) if out.exists() else {}
    doc["exit"] = res.returncode
    return doc


def faults(kind: str, step: int, seed: int, landing: str) -> tuple[str, str]:
    """The first pass's fault and the second's (``--fault`` items): with ``landing`` new, the repeat lands
    elsewhere (a drop at another fraction of the carry, a knock another distance or way)."""
    rng = random.Random(f"{kind}@{step}/{seed}")
    if kind == "drop":
        f1 = rng.uniform(0.25, 0.75)
        f2 = f1 if landing == "same" else rng.choice([f for f in (rng.uniform(0.25, 0.75) for _ in range(50))
                                                      if abs(f - f1) >= 0.2] or [1 - f1])
        return f"drop@{step}:{f1:.2f}", f"drop@{step}:{f2:.2f}"
    if kind == "knock":
        d1 = rng.choice((1.6, 2.6, -1.6, -2.6))
        d2 = d1 if landing == "same" else rng.choice([d for d in (1.6, 2.6, 3.6, -1.6, -2.6, -3.6) if d != d1])
        return f"knock@{step}:{d1:g}", f"knock@{step}:{d2:g}"
    return f"{kind}@{step}", f"{kind}@{step}"


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (runs of seeds 0-4 and 5-9 make ten)")
    p.add_argument("--tasks", default="2block,3block")
    p.add_argument("--kinds", default="drop,knock,undo,swap")
    p.add_argument("--learner", default="paper", help="paper (default) or lifted")
    p.add_argument("--jitter", type=float, default=0.15, help="block widths of start jitter per seed")
    p.add_argument("--robot", default="dmcontrol", help="the robot that imitates (a World: dmcontrol, jaco)")
    p.add_argument("--jobs", type=int, default=1, help="seeds run side by side (each a process of its own)")
    p.add_argument("--starts", choices=("scenario", "picture"), default=None,
                   help="how each seed's start is given: as a scenario (the NAO-style world lays it out exactly) "
                        "or as a film's start picture (a robot that sets up from pictures); default: scenario "
                        "for dmcontrol, picture otherwise")
    p.add_argument("--landing", choices=("new", "same"), default="new",
                   help="the second pass's fault: landing somewhere new (default) or as in the first pass")
    args = p.parse_args()
    starts = args.starts or ("scenario" if args.robot == "dmcontrol" else "picture")
    print(f"robot {args.robot}, starts as {starts}s, the repeat landing {args.landing}")
    print(f"{'task':<8}{'fault':<9}{'truth ok':>10}{'camera ok':>11}{'replans':>9}{'corrections':>13}"
          f"{'2nd pass truth':>16}{'2nd corrections':>17}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for task in args.tasks.split(","):
            scenario, steps = TASKS[task]
            demo = tmp / task / "demo"
            subprocess.run([DEMONET, "demonstrate", scenario, "--out", str(demo)], check=True, capture_output=True)
            base = tmp / task / "model"
            subprocess.run([DEMONET, "learn", str(demo / f"{scenario}.mp4"), "--out", str(base), "--quiet",
                            "--impl-learner", args.learner], check=True, capture_output=True)
            import yaml

            shipped = yaml.safe_load((Path(__import__("demonet_kit").__file__).parent / "scenarios" /
                                      f"{scenario}.yaml").read_text())  # the kit's since it left the core
            seeds = range(args.first_seed, args.first_seed + args.seeds)
            for seed in seeds:
                start = tmp / task / f"start-{seed}.yaml"
                start.write_text(yaml.safe_dump(
                    {**shipped, "moves": [], "name": f"start-{seed}",
                     "variation": {"seed": 1000 + seed, "jitter": args.jitter}}))
                if starts == "picture":
                    subprocess.run([DEMONET, "demonstrate", str(start), "--out", str(tmp / task / f"start-{seed}")],
                                   check=True, capture_output=True)

            def start_of(seed: int) -> list[str]:
                if starts == "picture":
                    return ["--initial", str(tmp / task / f"start-{seed}" / "initial.png")]
                return ["--initial", str(demo / "initial.png"), "--scenario", str(tmp / task / f"start-{seed}.yaml")]

            def pair(kind: str, step: int, seed: int) -> tuple[dict, dict]:
                """The first pass on a fresh copy of the model, then the second on what it became."""
                model = tmp / task / f"m-{kind}{step}-{seed}"
                shutil.copytree(base, model)
                common = ["imitate", str(model), *start_of(seed), "--final", str(demo / "final.png"),
                          "--corrections", "auto", "--robot", args.robot]
                once, again = faults(kind, step, seed, args.landing)
                a = run([*common, "--fault", once, "--out", str(tmp / task / f"r1-{model.name}")])
                b = run([*common, "--fault", again, "--out", str(tmp / task / f"r2-{model.name}")])
                a["fault"], b["fault"] = once, again
                return a, b

            for kind in args.kinds.split(","):
                for step in range(1, steps + 1):
                    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
                        pairs = list(pool.map(lambda seed: pair(kind, step, seed), seeds))
                    first, second = [a for a, _ in pairs], [b for _, b in pairs]
                    n = len(first)
                    for seed, (a, b) in zip(seeds, pairs):
                        if not (a.get("truth_success") and b.get("truth_success")):
                            print(f"  seed {seed}: 1st {a['fault']} {a.get('problem') or 'truth ' + str(a.get('truth_success'))}"
                                  f" | 2nd {b['fault']} {b.get('problem') or 'truth ' + str(b.get('truth_success'))}",
                                  flush=True)
                    print(f"{task:<8}{kind + '@' + str(step):<9}"
                          f"{sum(bool(r.get('truth_success')) for r in first):>7}/{n}"
                          f"{sum(bool(r.get('success')) for r in first):>8}/{n}"
                          f"{statistics.median(r.get('replans', 0) for r in first):>9}"
                          f"{sum(r.get('corrections', 0) for r in first):>13}"
                          f"{sum(bool(r.get('truth_success')) for r in second):>13}/{n}"
                          f"{sum(r.get('corrections', 0) for r in second):>17}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Planner scaling on two families of nets, every planner side by side in one run (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/planner_scaling.py [--quick] [--budget 60]
    .venv/bin/python benchmarks/planner_scaling.py --grounded [--sizes 4,6,10,20] [--repeat 3]

``--grounded``: (g) grounded block tasks — the ``lifted`` learner's net for a scene (every schema: shift,
stack, unstack, restack), blocks at table spots two block widths apart: ``tower`` (n blocks on the table, a
tower of them in a seeded order at a free spot), ``stacks`` (two towers of n/2 on the spots of the first
and the last block), ``rearrange`` (two towers of n/2 on two spots, rebuilt in another seeded order on one
of those spots and a third). Each task is planned by our ``astar`` (end to end: grounding the net, then the
plan call), and written as PDDL (``demonet.pddl``, what ``plan --pddl`` writes) for Fast Downward
(``up-fast-downward``'s binary, ``astar(lmcut())``) and pyperplan (``astar`` with ``lmcut``), each run in
its own process group; plan lengths are checked equal. Rows go to ``benchmarks/planner_grounded.json``.

(a) n blocks each moved on its own, then one stacking step that needs them all;
(b) k towers of m blocks, each taken down and rebuilt in reverse order on a free spot.
Each run is its own process (peak memory is that process's max RSS), under a budget of
``--budget`` seconds; once a planner runs out at some size, larger sizes of that family are
skipped for it. References in the same run: PM4Py's reachability-graph construction and its
A* with the marking-equation heuristic (``state_equation_a_star``), one token per place.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

A_SIZES = [2, 4, 8, 12, 16, 20, 50, 100, 200]
B_SIZES = [(2, 2), (2, 3), (3, 3), (3, 4), (4, 5), (5, 6), (6, 8), (6, 10)]
PLANNERS = ["dfs-tree", "bfs", "astar", "pm4py-reachability", "pm4py-astar"]


GROUNDED_TASKS = ["tower", "stacks", "rearrange"]
GROUNDED_SIZES = [4, 6, 10, 14, 20]
GROUNDED_PLANNERS = ["astar", "fast-downward", "pyperplan"]
SCHEMAS = {k: {"name": k, "kinds": ["carry"], "transitions": []} for k in ("shift", "stack", "unstack", "restack")}


def grounded_scenes(task: str, n: int, seed: int = 0):
    """The start and goal scenes of a grounded block task: columns (x, [bottom .. top]) of named blocks."""
    import random

    rnd = random.Random(f"{task}-{n}-{seed}")
    names = [f"b{i}" for i in range(n)]
    order = names[:]
    rnd.shuffle(order)
    half = n // 2
    if task == "tower":
        start, goal = [(2.0 * i, [b]) for i, b in enumerate(names)], [(-2.0, order)]
    elif task == "stacks":
        start = [(2.0 * i, [b]) for i, b in enumerate(names)]
        goal = [(0.0, order[:half]), (2.0 * (n - 1), order[half:])]
    elif task == "rearrange":
        start = [(0.0, names[:half]), (2.0, names[half:])]
        goal = [(2.0, order[:half]), (4.0, order[half:])]
    else:
        raise ValueError(f"unknown grounded task {task!r}")
    return start, goal


def make_grounded(task: str, n: int):
    from demonet.lifted import ground, scene_from_positions

    def scene(cols):
        return scene_from_positions([(b, x, lvl) for x, col in cols for lvl, b in enumerate(col)])

    start, goal = grounded_scenes(task, n)
    g = ground(SCHEMAS, scene(start), scene(goal))
    return g.net, g.initial, g.final


def fast_downward_script() -> str:
    import importlib.util
    import os

    spec = importlib.util.find_spec("up_fast_downward")  # its __init__ needs unified-planning; the driver does not
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("up-fast-downward is not installed (pip install -e '.[bench]')")
    return os.path.join(spec.submodule_search_locations[0], "downward", "fast-downward.py")


def run_group(cmd: list[str], cwd: str, timeout: float) -> tuple[str, float, bool]:
    """Run ``cmd`` in its own process group: (its output, wall seconds, finished in time)."""
    import os
    import signal

    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
        return out, time.perf_counter() - t0, True
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return out, time.perf_counter() - t0, False


def one_grounded(planner: str, task: str, n: int, budget: float) -> dict:
    import re
    import tempfile

    import demonet.lifted  # noqa: F401  (imports are not the task's time)
    import demonet.planning  # noqa: F401

    out: dict = {"planner": planner, "family": "g", "size": f"{task}-{n}", "task": task, "blocks": n}
    t0 = time.perf_counter()
    net, initial, final = make_grounded(task, n)
    out["ground_seconds"] = round(time.perf_counter() - t0, 5)
    out.update(places=len(net.places), transitions=len(net.transitions))
    if planner == "astar":
        from demonet import Budget
        from demonet.plugins import manager

        impl = manager().create("planner", "astar")
        t1 = time.perf_counter()
        try:
            reply = impl.plan(net, initial, final, Budget(max_states=10_000_000, max_seconds=budget, max_plans=16))
        except Exception as exc:  # a budget or planning error is a result
            out.update(ok=False, error=f"{type(exc).__name__}: {str(exc)[:120]}")
            return out
        out["plan_seconds"] = round(time.perf_counter() - t1, 5)
        out.update(ok=net.run(initial, reply.plan) == final, plan_len=len(reply.plan), states=reply.states_explored,
                   search_seconds=reply.seconds,
                   end_to_end_seconds=round(out["ground_seconds"] + out["plan_seconds"], 5))
        return out
    from demonet.pddl import read_plan, write_pddl

    with tempfile.TemporaryDirectory() as tmp:
        t1 = time.perf_counter()
        domain, problem = write_pddl(net, initial, final, tmp)
        out["pddl_seconds"] = round(time.perf_counter() - t1, 5)
        names = dict(line.split("\t") for line in open(f"{tmp}/actions.tsv").read().splitlines())
        if planner == "fast-downward":
            text, wall, done = run_group([sys.executable, fast_downward_script(), "--plan-file", "plan.txt",
                                          str(domain), str(problem), "--search", "astar(lmcut())"], tmp, budget)
            search = re.search(r"Search time: ([0-9.]+)s", text)
            total = re.search(r"Total time: ([0-9.]+)s", text)
            expanded = re.search(r"Expanded (\d+) state", text)
            plan_file = f"{tmp}/plan.txt"
            out.update(search_seconds=float(search.group(1)) if search else None,
                       downward_seconds=float(total.group(1)) if total else None,
                       states=int(expanded.group(1)) if expanded else None)
        else:
            text, wall, done = run_group([sys.executable, "-m", "pyperplan", "-s", "astar", "-H", "lmcut",
                                          str(domain), str(problem)], tmp, budget)
            search = re.search(r"Search time: ([0-9.e+-]+)", text)
            expanded = re.search(r"(\d+) Nodes expanded", text)
            plan_file = f"{problem}.soln"
            out.update(search_seconds=float(search.group(1)) if search else None,
                       states=int(expanded.group(1)) if expanded else None)
        out["wall_seconds"] = round(wall, 4)
        try:
            plan = read_plan(open(plan_file).read(), names) if done else None
        except OSError:
            plan = None
        if plan is None:
            out.update(ok=False, error="budget used up" if not done else text.strip().splitlines()[-1][:120])
        else:
            out.update(ok=net.run(initial, plan) == final, plan_len=len(plan))
    return out


def grounded_main(sizes: list[int], budget: float, repeat: int) -> int:
    """Every grounded task at every size, each planner ``repeat`` times (medians printed and kept)."""
    import statistics

    rows, failed = [], set()
    print(f"{'task':<11}{'n':>3}  {'planner':<14}{'ok':<4}{'plan':>5}{'states':>8}{'search s':>10}"
          f"{'end-to-end s':>14}{'wall s':>9}  note")
    for task in GROUNDED_TASKS:
        for n in sizes:
            lengths = {}
            for planner in GROUNDED_PLANNERS:
                if (planner, task) in failed:
                    continue
                runs = []
                for _ in range(repeat):
                    res = subprocess.run([sys.executable, __file__, "--one-grounded", planner, task, str(n), "--budget",
                                          str(budget)], capture_output=True, text=True, timeout=3 * budget + 60)
                    try:
                        runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
                    except (json.JSONDecodeError, IndexError):
                        runs.append({"planner": planner, "size": f"{task}-{n}", "ok": False,
                                     "error": "crashed: " + res.stderr.strip()[-120:]})
                    if not runs[-1]["ok"]:
                        break
                row = dict(runs[-1])
                for key in ("search_seconds", "end_to_end_seconds", "wall_seconds", "ground_seconds", "plan_seconds",
                            "downward_seconds"):
                    vals = [r[key] for r in runs if r.get(key) is not None]
                    if vals:
                        row[key] = round(statistics.median(vals), 5)
                        row[key + "_all"] = [r[key] for r in runs if r.get(key) is not None]
                row["runs"] = len(runs)
                if not row["ok"]:
                    failed.add((planner, task))
                else:
                    lengths[planner] = row["plan_len"]
                rows.append(row)
                print(f"{task:<11}{n:>3}  {planner:<14}{'yes' if row['ok'] else 'no':<4}{row.get('plan_len') or '':>5}"
                      f"{row.get('states') or '':>8}{row.get('search_seconds') or '':>10}"
                      f"{row.get('end_to_end_seconds') or '':>14}{row.get('wall_seconds') or '':>9}  "
                      f"{row.get('error', '')}", flush=True)
            if len(set(lengths.values())) > 1:
                print(f"  PLAN LENGTHS DIFFER: {lengths}", flush=True)
                rows.append({"family": "g", "size": f"{task}-{n}", "lengths_differ": lengths})
    with open("benchmarks/planner_grounded.json", "w") as fh:
        json.dump(rows, fh, indent=1)
    return 0


def make(family: str, size: str):
    from demonet_kit.netfamilies import family_a, family_b

    if family == "a":
        return family_a(int(size))
    k, m = (int(v) for v in size.split("x"))
    return family_b(k, m)


def to_pm4py(net, initial, final):
    from pm4py.objects.petri_net.obj import Marking, PetriNet as PmNet
    from pm4py.objects.petri_net.utils import petri_utils

    pn = PmNet("bench")
    places = {p: PmNet.Place(p) for p in net.places}
    for p in places.values():
        pn.places.add(p)
    trans = {}
    for t in net.transitions.values():
        tr = PmNet.Transition(t.id, t.id)
        pn.transitions.add(tr)
        trans[t.id] = tr
        for p, w in t.inputs.items():
            petri_utils.add_arc_from_to(places[p], tr, pn, weight=w)
        for p, w in t.outputs.items():
            petri_utils.add_arc_from_to(tr, places[p], pn, weight=w)
    im, fm = Marking(), Marking()
    for p, c in initial.items():
        im[places[p]] = c
    for p, c in final.items():
        fm[places[p]] = c
    return pn, im, fm, trans


def one(planner: str, family: str, size: str, budget: float) -> dict:
    net, initial, final = make(family, size)
    out: dict = {"planner": planner, "family": family, "size": size}
    t0 = time.perf_counter()
    try:
        if planner == "pm4py-reachability":
            from pm4py.objects.petri_net.utils import reachability_graph

            pn, im, fm, _ = to_pm4py(net, initial, final)
            t0 = time.perf_counter()
            rg = reachability_graph.construct_reachability_graph(pn, im)
            out.update(states=len(rg.states), plan_len=None, ok=True)
        elif planner == "pm4py-astar":
            from pm4py.algo.conformance.alignments.petri_net.variants import state_equation_a_star as sea

            pn, im, fm, trans = to_pm4py(net, initial, final)
            t0 = time.perf_counter()
            res = sea.apply_sync_prod(pn, im, fm, {t: 1 for t in pn.transitions}, ">>")
            out.update(states=res.get("visited_states"), plan_len=len(res.get("alignment") or []),
                       ok=res.get("alignment") is not None)
        else:
            from demonet import Budget
            from demonet.plugins import manager

            impl = manager().create("planner", planner)
            t0 = time.perf_counter()
            reply = impl.plan(
                net, initial, final, Budget(max_states=10_000_000, max_seconds=budget, max_plans=16))
            out.update(states=reply.states_explored, plan_len=len(reply.plan), ok=True,
                       shortest_plans=len(reply.shortest_plans), truncated=reply.shortest_plans_truncated)
    except Exception as exc:  # a budget or planning error is a result
        out.update(ok=False, error=f"{type(exc).__name__}: {str(exc)[:120]}")
    out["seconds"] = round(time.perf_counter() - t0, 4)  # the search alone, not imports or building the net
    out["peak_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", nargs=3, metavar=("PLANNER", "FAMILY", "SIZE"))
    ap.add_argument("--one-grounded", nargs=3, metavar=("PLANNER", "TASK", "BLOCKS"))
    ap.add_argument("--grounded", action="store_true", help="the grounded block tasks beside Fast Downward and pyperplan")
    ap.add_argument("--sizes", default=",".join(map(str, GROUNDED_SIZES)), help="with --grounded: block counts")
    ap.add_argument("--repeat", type=int, default=3, help="with --grounded: runs of each (medians kept)")
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true", help="small sizes and a 10 s budget (a smoke run)")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(*args.one, args.budget)))
        return 0
    if args.one_grounded:
        planner, task, n = args.one_grounded
        print(json.dumps(one_grounded(planner, task, int(n), args.budget)))
        return 0
    if args.grounded:
        return grounded_main([int(v) for v in args.sizes.split(",")], args.budget, args.repeat)
    budget = 10.0 if args.quick else args.budget
    cases = [("a", str(n)) for n in (A_SIZES[:5] if args.quick else A_SIZES)] + \
            [("b", f"{k}x{m}") for k, m in (B_SIZES[:4] if args.quick else B_SIZES)]
    failed: set[tuple[str, str]] = set()
    rows = []
    print(f"{'family':<7}{'size':>7}  {'planner':<19}{'ok':<4}{'states':>10}{'plan':>6}{'seconds':>10}{'peak MB':>9}  note")
    for family, size in cases:
        for planner in PLANNERS:
            if (planner, family) in failed:
                continue
            try:
                res = subprocess.run([sys.executable, __file__, "--one", planner, family, size, "--budget",
                                      str(budget)], capture_output=True, text=True, timeout=budget + 30)
                row = json.loads(res.stdout.strip().splitlines()[-1])
            except subprocess.TimeoutExpired:
                row = {"planner": planner, "family": family, "size": size, "ok": False,
                       "error": f"killed after {budget + 30:.0f} s", "seconds": budget + 30, "peak_mb": None}
            except (json.JSONDecodeError, IndexError):
                row = {"planner": planner, "family": family, "size": size, "ok": False, "error": "crashed",
                       "seconds": None, "peak_mb": None}
            if not row["ok"]:
                failed.add((planner, family))
            rows.append(row)
            note = row.get("error", "") or ("plans truncated" if row.get("truncated") else "")
            print(f"{family:<7}{size:>7}  {planner:<19}{'yes' if row['ok'] else 'no':<4}{row.get('states') or '':>10}"
                  f"{row.get('plan_len') or '':>6}{row['seconds'] or '':>10}{row['peak_mb'] or '':>9}  {note}",
                  flush=True)
    with open("benchmarks/planner_scaling.json", "w") as fh:
        json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Planner scaling on two families of nets, every planner side by side in one run (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/planner_scaling.py [--quick] [--budget 60]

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


def make(family: str, size: str):
    from demonet.netfamilies import family_a, family_b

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
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--quick", action="store_true", help="small sizes and a 10 s budget (a smoke run)")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(*args.one, args.budget)))
        return 0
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

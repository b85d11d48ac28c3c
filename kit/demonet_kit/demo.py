"""``demonet demo``: the paper's section V, end to end, beside the paper's results.

Films the paper's demonstrations in the simulator, learns the nets from the videos
(vision -> motion -> learner over zenoh), plans every test case from the start and
goal pictures with every planner, has every simulated robot installed (each robot implementation that
declares the World capability: the NAO-style arm, the JACO) imitate each plan through the core's use case,
and prints one table, a column of imitations per robot. Nothing in it is looked up: every number comes
from this run.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from demonet.contract.interfaces import Budget, World
from demonet.usecases.learn import learn
from demonet.runtime.plugins import COMPARED_PLANNERS, manager
from demonet.usecases.imitate import imitate
from demonet.usecases.pictures import task_from_pictures


@dataclass
class Case:
    setting: str
    name: str
    model: str
    pictures: tuple[str, str, str, str]  # (scenario, picture) for the start and the goal
    paper_places: int
    paper_transitions: int
    paper_initial: tuple[int, ...]
    paper_final: tuple[int, ...]
    paper_plan: str


CASES = [
    Case("2 blocks", "exact imitation", "2block", ("2block-exact", "initial", "2block-exact", "final"),
         5, 2, (1, 1, 0, 0, 0), (0, 0, 0, 1, 1), "t1 t2"),
    Case("2 blocks", "subset imitation (1)", "2block", ("2block-exact", "initial", "2block-exact", "intermediate"),
         5, 2, (1, 1, 0, 0, 0), (0, 1, 1, 0, 0), "t1"),
    Case("2 blocks", "subset imitation (2)", "2block", ("2block-exact", "intermediate", "2block-exact", "final"),
         5, 2, (0, 1, 1, 0, 0), (0, 0, 0, 1, 1), "t2"),
    Case("2 blocks", "multiple demonstrations", "2block+tap", ("2block-tap", "initial", "2block-tap", "final"),
         5, 3, (1, 1, 0, 0, 0), (0, 0, 0, 1, 1), "t1 t2"),
    Case("2 blocks", "minor generalization", "2block+tap",
         ("2block-greenblue", "initial", "2block-greenblue", "final"),
         5, 3, (1, 1, 0, 0, 0), (0, 0, 0, 1, 1), "t1 t2"),
    Case("3 blocks", "exact imitation", "3block", ("3block-exact", "initial", "3block-exact", "final"),
         9, 3, (1, 1, 1, 0, 0, 0, 0, 0, 0), (0, 0, 0, 0, 0, 0, 1, 1, 1), "t1 t2 t3 (or t2 t1 t3)"),
    Case("3 blocks", "multiple demonstrations", "3block+other", ("3block-other", "initial", "3block-other", "final"),
         9, 3, (1, 1, 1, 0, 0, 0, 0, 0, 0), (0, 0, 0, 0, 0, 0, 1, 1, 1), "t1 t2 t3, t2 t1 t3"),
]

MODELS = {
    "2block": ["2block-exact"],
    "2block+tap": ["2block-exact", "2block-tap"],
    "3block": ["3block-exact"],
    "3block+other": ["3block-exact", "3block-other"],
}


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def vector(net: Any, marking: dict[str, int]) -> str:
    return "(" + ",".join(map(str, net.vector(marking))) + ")"


def run_demo(out: Path, quick: bool = False, planners: list[str] | None = None) -> int:
    from demonet.domain.draw import write_pictures

    pm = manager()
    planners = planners or [p for p in COMPARED_PLANNERS if p in pm.names("planner")] or [pm.default("planner")]
    t0 = time.perf_counter()
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    sim = pm.simulator()
    scenarios = sorted({s for c in CASES for s in (c.pictures[0], c.pictures[2])} |
                       {s for v in MODELS.values() for s in v})
    say(f"[1/5] filming {len(scenarios)} demonstrations in the simulator")
    for s in scenarios:
        sim.demonstrate(s, out / "demonstrations" / s)
        say(f"  {s}: {out / 'demonstrations' / s / (s + '.mp4')}")
    say(f"[2/5] learning {len(MODELS)} models from the videos")
    nets = {}
    for name, demos in MODELS.items():
        res = learn([out / "demonstrations" / d / f"{d}.mp4" for d in demos], out / "models" / name, quiet=False)
        write_pictures(res.net, out / "models" / name)
        nets[name] = res.net
        say(f"  {name}: {len(res.net.places)} places, {len(res.net.transitions)} transitions "
            f"({res.seconds:.1f} s for {res.frames} frames)")
    say("[3/5] planning every case from its pictures with " + ", ".join(planners))
    rows = []
    ok_all = True
    for c in CASES:
        net = nets[c.model]
        mdir = out / "models" / c.model
        pic = lambda s, p: str(out / "demonstrations" / s / f"{p}.png")  # noqa: E731
        task = task_from_pictures(mdir, pic(c.pictures[0], c.pictures[1]), pic(c.pictures[2], c.pictures[3]),
                                  net=net, stages=pm)
        initial, final = task.initial, task.final
        answers = {}
        for pl in planners:
            try:
                r = pm.create("planner", pl).plan(net, initial, final, Budget(max_seconds=30))
                answers[pl] = (r.plan, r.shortest_plans)
            except Exception as exc:  # a planning error is a result to show
                answers[pl] = (None, str(exc))
        plan, shortest = answers[planners[0]]
        agree = all(a == answers[planners[0]] for a in answers.values())
        row = {"setting": c.setting, "case": c.name, "model": c.model, "places": len(net.places),
               "transitions": len(net.transitions), "initial": vector(net, initial), "final": vector(net, final),
               "plan": " ".join(plan) if plan is not None else f"error: {shortest}",
               "shortest": "; ".join(" ".join(p) for p in shortest) if plan is not None else "",
               "planners_agree": agree, "paper": c, "imitation": "skipped"}
        match = (len(net.places) == c.paper_places and len(net.transitions) == c.paper_transitions and
                 row["initial"] == "(" + ",".join(map(str, c.paper_initial)) + ")" and
                 row["final"] == "(" + ",".join(map(str, c.paper_final)) + ")" and plan is not None and
                 " ".join(plan) == c.paper_plan.split(" (")[0].split(",")[0])
        row["matches_paper"] = match
        ok_all &= match and agree
        rows.append(row)
    robots = [pm.simulator_name()] + [n for n in pm.with_capability("robot", World) if n != pm.simulator_name()]
    for row in rows:
        row["imitations"] = {}
    if not quick:
        say("[4/5] imitating every plan with " + ", ".join(robots) + " (every simulated robot installed)")
        for i, row in enumerate(rows):
            c = row["paper"]
            d = out / "imitations" / f"{i + 1}-{c.model}-{c.name.replace(' ', '-').replace('(', '').replace(')', '')}"
            start_pic = out / "demonstrations" / c.pictures[0] / f"{c.pictures[1]}.png"
            goal_pic = out / "demonstrations" / c.pictures[2] / f"{c.pictures[3]}.png"
            for name in robots:
                where = d if name == robots[0] else d.with_name(f"{d.name}-{name}")
                robot = pm.create("robot", name, {"model_dir": str(out / "models" / c.model)})
                try:
                    res = imitate(robot, out / "models" / c.model, start_pic, goal_pic, where, stages=pm, name=name)
                    text = "success" if res["success"] else f"failed (saw {vector(nets[c.model], res['final_marking_seen'])})"
                    if res.get("replans"):
                        text += f", {res['replans']} re-plan(s)"
                    ok_all &= bool(res["success"])
                except Exception as exc:
                    text = f"error: {exc}"
                    ok_all = False
                row["imitations"][name] = text
                say(f"  {c.setting}, {c.name}, {name}: {text}  ({where / 'imitation.mp4'})")
            row["imitation"] = row["imitations"][robots[0]]
    print_table(rows, robots if not quick else [])
    beyond = None
    if not quick:
        beyond = generalized(out, pm, sim)
        ok_all &= bool(beyond.get("truth_success"))
    (out / "results.json").write_text(json.dumps(
        [{k: v for k, v in r.items() if k != "paper"} for r in rows] + ([beyond] if beyond else []), indent=1))
    print(f"\npictures, videos and models: {out}  ({time.perf_counter() - t0:.0f} s)")
    print("every case matches the paper" if ok_all else "NOT every case matches the paper: see the table")
    return 0 if ok_all else 1


def generalized(out: Path, pm: Any, sim: Any) -> dict[str, Any]:
    """Past the paper (issue #17): the tower of three learned with the ``lifted`` learner, and a tower of
    five from a random layout it never showed, imitated and judged by the simulator's ground truth."""
    from .layouts import film_scene, scene

    say("[5/5] past the paper: a tower of five from a random layout, learned from the tower of three (lifted)")
    film = out / "demonstrations" / "tower-of-three"
    sim.demonstrate("tower-of-three", film)
    model = out / "models" / "tower-of-three-lifted"
    learn([film / "tower-of-three.mp4"], model, learner="lifted", quiet=True)
    sc = scene(5, 1, "tower:5")
    pics = film_scene(sc, out / "scenes" / "tower-of-5", lambda scenario, folder: sim.demonstrate(scenario, folder))
    robot = pm.simulator({"model_dir": str(model)})
    try:
        res = imitate(robot, model, pics["initial"], pics["final"], out / "imitations" / "tower-of-5", stages=pm,
                      name=pm.simulator_name())
    except Exception as exc:  # noqa: BLE001 - a failure is a result to show
        res = {"plan": [], "success": False, "truth_success": False, "problem": str(exc)}
    row = {"case": "tower of 5 from a random layout (lifted, from tower-of-three)", "plan": " ".join(res["plan"]),
           "moves": len(res["plan"]), "success": res["success"], "truth_success": res["truth_success"],
           "problem": res.get("problem", ""), "video": str(out / "imitations" / "tower-of-5" / "imitation.mp4")}
    print(f"\npast the paper (lifted learner): {row['case']}: plan {row['plan']} ({row['moves']} moves); "
          f"camera {'success' if row['success'] else 'failed'}, ground truth "
          f"{'success' if row['truth_success'] else 'failed'}{'; ' + row['problem'] if row['problem'] else ''}")
    say(f"  {row['video']}")
    return row


def print_table(rows: list[dict[str, Any]], robots: list[str] | None = None) -> None:
    """The table, a column of imitations per robot (``robots``; none: one column, "skipped")."""
    robots = robots or []
    head = ["setting", "case", "P ours/paper", "T ours/paper", "initial marking", "final marking", "plan (ours)",
            "plan (paper)", "shortest plans"] + ([f"imitation: {n}" for n in robots] or ["imitation"])
    body = []
    for r in rows:
        c = r["paper"]
        body.append([r["setting"], r["case"], f"{r['places']}/{c.paper_places}", f"{r['transitions']}/{c.paper_transitions}",
                     r["initial"], r["final"], r["plan"] + ("" if r["planners_agree"] else " (planners differ!)"),
                     c.paper_plan, r["shortest"]] + ([r["imitations"].get(n, "") for n in robots] or [r["imitation"]]))
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    print(line)
    print("-" * len(line))
    for b in body:
        print("  ".join(str(x).ljust(w) for x, w in zip(b, widths)))

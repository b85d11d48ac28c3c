"""Does a vision hold under webcam conditions? Film the paper's demonstrations (and two tasks past
the paper) with a renderer under :mod:`demonet_kit.conditions`, learn every model from the videos, plan
every case from its pictures, and compare with what the paper (or the task) says.

Used by the condition tests and ``benchmarks/vision_conditions.py``; a third-party vision can be
checked the same way: ``check_cases(film_set("drawn", conditions_for("all"), (320, 240), tmp), "mine")``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .conditions import Conditions
from .demo import CASES, MODELS
from demonet.contract.interfaces import Budget
from .scenario import load_scenario

# beyond the paper: (places, transitions, moves of the plan from the initial to the final picture)
TASKS = {"4block-two-stacks": (8, 2, 2), "tower-of-three": (6, 2, 2)}
SCENARIOS = ("2block-exact", "2block-tap", "2block-greenblue", "3block-exact", "3block-other", *TASKS)


@dataclass
class CaseResult:
    case: str
    holds: bool
    learned: str  # what was learned and planned, in a few words

    def __str__(self) -> str:
        return ("holds" if self.holds else "FAILS") + f" ({self.learned})"


def film_set(renderer: str, conditions: Conditions, size: tuple[int, int], root: str | Path,
             scenarios: tuple[str, ...] = SCENARIOS) -> dict[str, Path]:
    """Film each scenario with ``renderer`` ("drawn" or "sim") into root/<scenario>; name -> folder."""
    root = Path(root)
    out = {}
    for name in scenarios:
        d = root / name
        if not (d / f"{name}.mp4").exists():
            if renderer == "drawn":
                from .drawn import film

                film(load_scenario(name), d, conditions, *size)
            else:
                from demonet.runtime.plugins import manager

                manager().simulator().demonstrate(
                    name, d, size=f"{size[0]}x{size[1]}", conditions=conditions)
        out[name] = d
    return out


def check_cases(videos: dict[str, Path], root: str | Path, vision: str | None = None,
                models: dict[str, Any] | None = None) -> list[CaseResult]:
    """Learn the models from ``videos`` with ``vision`` (default: the installed default) and check every paper
    case and task."""
    from demonet.usecases.learn import learn, markings_from_images
    from demonet.runtime.plugins import manager

    root = Path(root)
    planner = manager().create("planner", manager().replanner())
    results: list[CaseResult] = []
    nets: dict[str, Any] = {}
    errors: dict[str, str] = {}
    want_models = {k: v for k, v in MODELS.items() if all(d in videos for d in v)}
    want_models.update({t: [t] for t in TASKS if t in videos})
    for name, demos in want_models.items():
        try:
            nets[name] = learn([videos[d] / f"{d}.mp4" for d in demos], root / name, vision=vision, quiet=True).net
        except Exception as exc:  # a failure to learn is a result
            errors[name] = f"learning failed: {exc}"

    def pic(s: str, p: str) -> str:
        return str(videos[s] / f"{p}.png")

    def vec(net: Any, mk: dict[str, int]) -> str:
        return "".join(map(str, net.vector(mk)))

    for c in CASES:
        if c.model not in want_models or c.pictures[0] not in videos or c.pictures[2] not in videos:
            continue
        label = f"{c.setting}, {c.name}"
        if c.model in errors:
            results.append(CaseResult(label, False, errors[c.model]))
            continue
        net = nets[c.model]
        got = f"{len(net.places)}P/{len(net.transitions)}T"
        try:
            ini, fin = markings_from_images(root / c.model, pic(c.pictures[0], c.pictures[1]),
                                            pic(c.pictures[2], c.pictures[3]), vision=vision, net=net)
            r = planner.plan(net, ini, fin, Budget(max_seconds=10))
            plan = " ".join(r.plan) if r.plan is not None else "no plan"
            got += f" {vec(net, ini)}->{vec(net, fin)} {plan}"
            holds = (len(net.places) == c.paper_places and len(net.transitions) == c.paper_transitions
                     and tuple(net.vector(ini)) == c.paper_initial and tuple(net.vector(fin)) == c.paper_final
                     and r.plan is not None and len(r.plan) == len(c.paper_plan.split(" (")[0].split(",")[0].split()))
        except Exception as exc:
            got += f" error: {exc}"
            holds = False
        results.append(CaseResult(label, holds, got))
    for t, (places, transitions, moves) in TASKS.items():
        if t not in want_models:
            continue
        if t in errors:
            results.append(CaseResult(t, False, errors[t]))
            continue
        net = nets[t]
        got = f"{len(net.places)}P/{len(net.transitions)}T"
        try:
            ini, fin = markings_from_images(root / t, pic(t, "initial"), pic(t, "final"), vision=vision, net=net)
            r = planner.plan(net, ini, fin, Budget(max_seconds=10))
            got += f" plan {' '.join(r.plan) if r.plan is not None else 'none'}"
            holds = (len(net.places) == places and len(net.transitions) == transitions and r.plan is not None
                     and len(r.plan) == moves)
        except Exception as exc:
            got += f" error: {exc}"
            holds = False
        results.append(CaseResult(t, holds, got))
    return results

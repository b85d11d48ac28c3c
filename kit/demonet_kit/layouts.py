"""Scenes for generalization: N blocks at random table positions (seeded), and a goal arrangement of them.

``demonet demonstrate --blocks N --seed S --goal SPEC --out DIR`` films two scenarios without moves (the
start and the goal: their pictures are ``initial.png`` and ``final.png``), with either renderer. A goal
``SPEC`` is one of::

    tower:K         the first K blocks (in a seeded order) in a tower on the first one's spot
    tower:K@free    the same tower on a spot no block starts on (the first block moved there too)
    tower:K@X       ... on the table at X block widths
    stacks:A,B,...  stacks of A, B, ... blocks, each on its first block's spot
    row             every block on the table, evenly spaced across it, in the seeded order
    bridge          the first block across the next two, set side by side (``BRIDGE`` apart) around a
                    spot no block starts on (the 3-block task's arrangement, anywhere; 3 or 4 blocks)

Blocks not named by the goal stay where they start. Positions are in metres (``positions`` of a scenario:
block centres, blocks 5 cm). ``--spread table`` lays the blocks out over the whole table the scenes' wide
lens sees, the outermost two at its edges (±``TABLE_SPAN``); by default they start within ±``SPAN``.
"""

from __future__ import annotations

import random
import re
from typing import Any

BLOCK_M = 0.05  # a block's edge in metres (the unit of a scenario's ``positions``)
COLOURS = ("red", "green", "blue", "yellow", "magenta", "cyan")  # a scene's blocks' colours, in order (or --colours)
SPAN = 4.2  # block widths either side of the table's centre that blocks are laid out in
# --spread table: the outermost blocks' centres this far out, at the table's edges as the scenes' wide lens
# sees them: its table line on the blocks' plane is ±8.1 block widths (benchmarks/reach.py), but a block's
# near corners lean outward in the perspective, so a block on the table is whole in the picture up to 6.8,
# with a margin (16 px at 640x480, away from the border where the demonstrator comes in) up to 6.6
TABLE_SPAN = 6.6
LEAN = 0.4  # block widths: a stack's top leans this much farther out a level, so a stack of h stands within
#             ±(TABLE_SPAN - LEAN * (h - 1)) to be whole in the picture (a tower of six within ±4.6)
SPREADS = ("", "table")
GAP = 1.6  # block widths between two blocks' centres on the table, at least
BRIDGE = 1.2  # block widths between a bridge's supports' centres (the 3-block task's CL and CR)


class LayoutError(ValueError):
    pass


def random_xs(n: int, rng: random.Random, avoid: list[float] | None = None, clear: float = GAP,
              span: float = SPAN, ends: bool = False) -> list[float]:
    """``n`` table positions (block widths, within ±``span``) at least ``GAP`` apart, and ``clear`` from those
    in ``avoid``; ``ends``: two of them at -``span`` and +``span`` (in a seeded place of the list)."""
    avoid = list(avoid or [])
    for _ in range(10_000):
        xs: list[float] = [-span, span][:n] if ends else []
        if any(abs(x - o) < clear for x in xs for o in avoid):
            break
        for _ in range(n - len(xs)):
            for _ in range(200):
                x = rng.uniform(-span, span)
                if all(abs(x - o) >= GAP for o in xs) and all(abs(x - o) >= clear for o in avoid):
                    xs.append(round(x, 3))
                    break
        if len(xs) == n:
            rng.shuffle(xs) if ends else None
            return xs
    raise LayoutError(f"{n} blocks do not fit on the table {GAP} blocks apart")


def parse_goal(spec: str, n: int) -> tuple[str, list[int], str]:
    """(kind, sizes, where) of a goal spec, checked against ``n`` blocks."""
    spec = spec.strip()
    if spec == "row":
        return "row", [], ""
    if spec == "bridge":
        if not 3 <= n <= 4:  # its supports keep 3.6 blocks of the table to themselves
            raise LayoutError(f"goal {spec!r}: a bridge is 3 blocks, beside at most one more; the scene has {n}")
        return "bridge", [3], "free"
    mm = re.fullmatch(r"tower:(\d+)(?:@(free|[-+]?\d+(?:\.\d+)?))?", spec)
    if mm:
        k = int(mm.group(1))
        if not 1 <= k <= n:
            raise LayoutError(f"goal {spec!r}: a tower of {k} from {n} blocks")
        return "tower", [k], mm.group(2) or ""
    mm = re.fullmatch(r"stacks:(\d+(?:,\d+)+)", spec)
    if mm:
        sizes = [int(v) for v in mm.group(1).split(",")]
        if min(sizes) < 1 or sum(sizes) > n:
            raise LayoutError(f"goal {spec!r}: stacks of {'+'.join(map(str, sizes))} blocks from {n} blocks")
        return "stacks", sizes, ""
    raise LayoutError(f"goal {spec!r}: one of tower:K, tower:K@free, tower:K@X, stacks:A,B,..., row, bridge")


def _pos(x: float, level: int) -> list[float]:
    return [round(x * BLOCK_M, 5), 0.0, round(BLOCK_M / 2 + level * BLOCK_M, 5)]


def scene(n: int, seed: int, goal: str, colours: list[str] | None = None, spread: str = "") -> dict[str, Any]:
    """The start and goal of a scene: ``{"blocks": [...], "order": [...], "start": {colour: [x, level]},
    "goal": {colour: [x, level]}, "start_scenario": {...}, "goal_scenario": {...}}`` (x in block widths).
    ``spread``: "" within ±SPAN, "table" over the whole table (the outermost two at ±TABLE_SPAN)."""
    if not 1 <= n <= len(COLOURS):
        raise LayoutError(f"--blocks {n}: a scene has 1 to {len(COLOURS)} blocks")
    if spread not in SPREADS:
        raise LayoutError(f"--spread {spread!r}: one of {', '.join(s or 'the default' for s in SPREADS)}")
    span, ends = (TABLE_SPAN, n >= 2) if spread == "table" else (SPAN, False)
    blocks = list(colours or COLOURS[:n])
    if len(blocks) != n or len(set(blocks)) != n:
        raise LayoutError(f"--colours {','.join(blocks)}: {n} different colours for {n} blocks")
    kind, sizes, where = parse_goal(goal, n)
    rng = random.Random(seed)
    base = 0.0
    if kind == "bridge":  # room for it first: its supports BRIDGE from every block as it starts (a spot of
        # their own, and not touching a block that stays), in the table's middle half: farther out the arm
        # turns what it carries about the vertical (its hand's heading is not controlled), and two supports
        # a fifth of a block apart, turned, touch
        base = round(rng.uniform(-SPAN / 2, SPAN / 2), 3)
        try:
            xs = random_xs(n, rng, avoid=[base - BRIDGE / 2, base + BRIDGE / 2], clear=BRIDGE, span=span, ends=ends)
        except LayoutError:
            raise LayoutError(f"goal {goal!r}: no room on the table for a bridge beside {n} blocks") from None
    elif kind == "tower" and where not in ("", "free") and spread == "table":  # no block starts within GAP of X
        try:  # (the default layouts are as they always were: a seed's scene is the same scene)
            xs = random_xs(n, rng, avoid=[float(where)], span=span, ends=ends)
        except LayoutError:
            raise LayoutError(f"goal {goal!r}: no room on the table for {n} blocks clear of {where}") from None
    else:
        xs = random_xs(n, rng, span=span, ends=ends)
    start = {b: (x, 0) for b, x in zip(blocks, xs)}
    order = list(blocks)
    rng.shuffle(order)

    def lim(height: int) -> float:  # spread table: where a stack of ``height``'s foot shows the whole stack
        return TABLE_SPAN - LEAN * (height - 1) + 1e-9

    def feet_inside(sizes: list[int]) -> None:  # spread table: each stack's foot (its first block in ``order``)
        # one that starts where the whole stack shows: the first such block swapped into the foot's place, stack
        # by stack; when that leaves a later stack none, the feet chosen before the tops instead (the blocks at
        # the table's edges go on top)
        if spread != "table":
            return
        was, i = list(order), 0
        for height in sizes:
            j = next((j for j in range(i, n) if abs(start[order[j]][0]) <= lim(height)), None)
            if j is None:
                break
            order[i], order[j] = order[j], order[i]
            i += height
        else:
            return
        order[:] = was
        feet: list[str] = []
        for height in sizes:
            foot = next((b for b in order if b not in feet and abs(start[b][0]) <= lim(height)), None)
            if foot is None:
                raise LayoutError(f"goal {goal!r}: no block starts where a stack of {height} shows whole")
            feet.append(foot)
        tops = [b for b in order if b not in feet]
        order[:] = [b for foot, height in zip(feet, sizes) for b in [foot] + [tops.pop(0) for _ in range(height - 1)]] \
            + tops

    final = dict(start)
    if kind == "tower":
        k = sizes[0]
        if not where:  # on its first block's spot
            feet_inside([k])
        tower = order[:k]
        base = start[tower[0]][0]
        if where == "free":  # a spot no block starts on
            base = random_xs(1, rng, avoid=[x for x, _ in start.values()],
                             span=span if spread != "table" else TABLE_SPAN - LEAN * (k - 1))[0]
        elif where:
            base = float(where)
        for level, b in enumerate(tower):
            final[b] = (base, level)
    elif kind == "stacks":
        feet_inside(sizes)
        i = 0
        for size in sizes:
            stack = order[i:i + size]
            for level, b in enumerate(stack):
                final[b] = (start[stack[0]][0], level)
            i += size
    elif kind == "bridge":
        top, left, right = order[:3]
        final[left], final[right], final[top] = (round(base - BRIDGE / 2, 3), 0), (round(base + BRIDGE / 2, 3), 0), \
            (base, 1)
    else:  # row
        step = min(GAP + 0.2, 2 * span / max(1, n - 1))
        for i, b in enumerate(order):
            final[b] = (round((i - (n - 1) / 2) * step, 3), 0)
    name = f"scene-{n}-{seed}" + (f"-{spread}" if spread else "")

    def scenario(which: str, where: dict[str, tuple[float, int]]) -> dict[str, Any]:
        # the blocks are named where they stand (the scenario's layout); positions put them exactly
        return {"name": f"{name}-{which}", "blocks": {b: "C" for b in blocks},
                "positions": {b: _pos(x, lv) for b, (x, lv) in where.items()}, "moves": [], "view": "wide",
                "size": [640, 480]}

    return {"blocks": blocks, "order": order, "goal_spec": goal, "seed": seed, **({"spread": spread} if spread else {}),
            "start": {b: list(v) for b, v in start.items()}, "goal": {b: list(v) for b, v in final.items()},
            "start_scenario": scenario("start", start), "goal_scenario": scenario("goal", final)}


def film_scene(sc: dict[str, Any], out: Any, film: Any) -> dict[str, Any]:
    """Film a scene's start and goal (``film(scenario_path, folder)`` -> the paths it wrote, as
    ``demonstrate`` returns them) into ``out``: ``initial.png``, ``final.png``, ``start.yaml``, ``goal.yaml``,
    ``scene.json``."""
    import json
    import shutil
    from pathlib import Path

    import yaml

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Any] = {}
    for which, picture in (("start", "initial"), ("goal", "final")):
        (out / f"{which}.yaml").write_text(yaml.safe_dump(sc[f"{which}_scenario"], sort_keys=False))
        filmed = film(str(out / f"{which}.yaml"), out / which)
        paths[picture] = out / f"{picture}.png"
        shutil.copyfile(filmed["initial"], paths[picture])
    paths["scene"] = out / "scene.json"
    paths["scene"].write_text(json.dumps({k: v for k, v in sc.items() if not k.endswith("_scenario")}, indent=1))
    return paths

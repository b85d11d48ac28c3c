"""Corrections: from a situation no demonstration shows a way out of, the demonstration that shows one.

``demonet imitate`` stops with ``situation.json`` when a block is in a state the net has no place for, or
in places from which no plan reaches the goal. :func:`correction_scenario` turns it into a scenario for the
simulated demonstrator: the blocks exactly where they are, and one move — a block that is not where the
plan needed one, put back in the place the plan needed (to its location, or onto the block there). The
film of it is learned like any demonstration (`demonet learn VIDEO --model MODEL`: new places, a new
transition — the paper's steps, no special case), and ``imitate --resume`` goes on from the situation.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

from .scenario import LOCATIONS


def read_situation(folder: str | Path) -> dict[str, Any]:
    path = Path(folder) / "situation.json"
    if not path.is_file():
        raise ValueError(f"{folder}: no situation.json (imitate writes one when it stops for a correction)")
    try:
        doc = json.loads(path.read_text())
        doc["blocks"], doc["expected_marking"], doc["places"]  # noqa: B018 - the fields a correction needs
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a situation ({type(exc).__name__}: {exc})") from None
    return doc


def correction_scenario(situation: dict[str, Any], name: str = "correction") -> dict[str, Any]:
    """The scenario (a YAML-able mapping) of the correction a person would make in ``situation``."""
    blocks = situation["blocks"]
    expected: dict[str, int] = {k: int(v) for k, v in situation["expected_marking"].items()}
    places = situation["places"]
    seen = Counter(b["place"] for b in blocks if b["place"])
    missing = [p for p, n in expected.items() for _ in range(n - seen.get(p, 0))]
    if not missing:
        raise ValueError("the situation has every place the plan needed: no correction to demonstrate")
    target = places[missing[0]]
    if target.get("x") is None:
        raise ValueError(f"the vision does not know where location {target['location']!r} is")
    tx = float(target["x"])

    def off(b: dict[str, Any]) -> float:  # how far a block is from where its place says it is
        p = places.get(b["place"]) if b["place"] else None
        if p is None or p.get("x") is None:
            return float("inf")
        return abs(b["x_blocks"] - float(p["x"]))

    surplus = [b for b in blocks if not b["place"] or seen[b["place"]] > expected.get(b["place"], 0)]
    if not surplus:
        raise ValueError("no block is out of the places the plan needed")
    mover = max(surplus, key=off)
    move: dict[str, Any] = {"move": mover["colour"]}
    if target["relation"] in ("on", "both"):
        under = min((b for b in blocks if b is not mover), key=lambda b: abs(b["x_blocks"] - tx))
        move["onto"] = under["colour"]
    else:
        move["to_x"] = tx
    nearest = min(LOCATIONS, key=lambda k: abs(LOCATIONS[k] - tx))
    return {"name": name, "blocks": {b["colour"]: min(LOCATIONS, key=lambda k: abs(LOCATIONS[k] - b["x_blocks"]))
                                     for b in blocks},
            "positions": {b["colour"]: b["truth_m"] for b in blocks}, "moves": [move],
            "comment": f"{situation['problem']}; put the {mover['colour']} block back in {missing[0]} "
                       f"({target['location']}, {target['relation']}; near {nearest})"}

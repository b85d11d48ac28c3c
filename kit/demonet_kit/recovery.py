"""Corrections: from a situation no demonstration shows a way out of, the demonstration that shows one.

``demonet imitate`` stops with ``situation.json`` when a block is in a state the net has no place for, or
in places from which no plan reaches the goal. :func:`correction_scenario` turns it into a scenario for the
simulated demonstrator: the blocks exactly where they are, and one move — a block that is not where the
plan needed one, put back in the place the plan needed (to its location, or onto the block there). The
film of it is learned like any demonstration (`demonet learn VIDEO --model MODEL`: new places, a new
transition — the paper's steps, no special case), and ``imitate --resume`` goes on from the situation.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from .layouts import BLOCK_M
from .scenario import LOCATIONS
from demonet.usecases.situation import Situation, from_json, read_situation  # noqa: F401 - read_situation: its readers



NEAR = 0.85  # block widths: a block farther than this from its place's location is in no place
HALF = BLOCK_M / 2  # half a block's height (blocks on one level of a stack are within it)


def correction_scenario(situation: Situation | dict[str, Any], name: str = "correction") -> dict[str, Any]:
    """The scenario (a YAML-able mapping) of the correction a person would make in ``situation`` (a
    :class:`~demonet.usecases.situation.Situation`, or its JSON as read): one block moved so that the blocks
    are in exactly the places the plan needed there (the expected marking)."""
    sit = situation if isinstance(situation, Situation) else from_json(situation)
    blocks = [{"colour": b.colour, "place": b.place, "world_m": list(b.world_m), "truth_m": list(b.truth_m),
               "x_blocks": b.x_blocks, "in_place": b.in_place} for b in sit.blocks]
    expected: dict[str, int] = dict(sit.expected_marking)
    places = {pid: {"location": p.location, "relation": p.relation, "x": p.x} for pid, p in sit.places.items()}

    def place_of(b: dict[str, Any]) -> str | None:  # a block the vision labels but that lies far from it: none
        p = places.get(b["place"]) if b["place"] else None
        if p is None or b["in_place"] is False:  # the robot's own judgement, when it gives one
            return None
        if b["in_place"] is None and p.get("x") is not None and abs(b["x_blocks"] - float(p["x"])) > NEAR:
            return None
        return b["place"]

    where = {b["colour"]: place_of(b) for b in blocks}
    seen = Counter(p for p in where.values() if p)
    missing = [p for p, n in expected.items() for _ in range(n - seen.get(p, 0))]
    if not missing:
        raise ValueError("the situation has every place the plan needed: no correction to demonstrate")
    for p in missing:
        if places[p].get("x") is None:
            raise ValueError(f"the vision does not know where location {places[p]['location']!r} is")
    surplus = [b for b in blocks if where[b["colour"]] is None or seen[where[b["colour"]]] > expected.get(
        where[b["colour"]], 0)]
    if not surplus:
        raise ValueError("no block is out of the places the plan needed")
    by_state = {(p["location"], p["relation"]): pid for pid, p in places.items()}

    def outcome(mover: dict[str, Any], target: str) -> tuple[Counter, dict[str, Any]] | None:
        """The marking after ``mover`` goes to ``target`` (onto the block there, if the place is on one),
        and the move; None when the block it would rest on, or leave, changes state in a way not known."""
        tgt = places[target]
        tx = float(tgt["x"])
        after = dict(where)
        after[mover["colour"]] = target
        move: dict[str, Any] = {"move": mover["colour"]}
        if tgt["relation"] in ("below", "both"):
            under = [b for b in blocks if b is not mover and abs(b["x_blocks"] - tx) < NEAR and where[b["colour"]]]
            if not under:
                return None
            top = max(b["world_m"][2] for b in under)  # the top level there, as the camera has it: one block,
            level = [b for b in under if b["world_m"][2] > top - HALF]  # or the two a bridge rests on
            for u in level:  # each gets a block above it
                up = places[where[u["colour"]]]
                rel = {"none": "above", "below": "both"}.get(up["relation"])
                if rel is None or (up["location"], rel) not in by_state:
                    return None
                after[u["colour"]] = by_state[(up["location"], rel)]
            move["onto"] = level[0]["colour"] if len(level) == 1 else [u["colour"] for u in level]
        else:
            move["to_x"] = tx
        src = places.get(where[mover["colour"]] or "")
        if src is not None and src["relation"] in ("below", "both"):
            return None  # it rests on a block that would change too: not a move this works out
        return Counter(p for p in after.values() if p), move

    moves = []
    for mover in surplus:
        for target in dict.fromkeys(missing):
            got = outcome(mover, target)
            if got is not None and got[0] == Counter(expected):
                moves.append((mover, target, got[1]))
    if moves:  # a move that leaves every block exactly where the plan needed it
        mover, target, move = moves[0]
    else:  # none found: the block farthest from its place, back to the first place missing
        def off(b: dict[str, Any]) -> float:
            p = places.get(where[b["colour"]] or "")
            return float("inf") if p is None or p.get("x") is None else abs(b["x_blocks"] - float(p["x"]))

        mover, target = max(surplus, key=off), missing[0]
        tx = float(places[target]["x"])
        move = {"move": mover["colour"]}
        if places[target]["relation"] in ("below", "both"):
            under = min((b for b in blocks if b is not mover), key=lambda b: abs(b["x_blocks"] - tx))
            move["onto"] = under["colour"]
        else:
            move["to_x"] = tx
    tx = float(places[target]["x"])
    nearest = min(LOCATIONS, key=lambda k: abs(LOCATIONS[k] - tx))
    return {"name": name, "blocks": {b["colour"]: min(LOCATIONS, key=lambda k: abs(LOCATIONS[k] - b["x_blocks"]))
                                     for b in blocks},
            "positions": {b["colour"]: b["truth_m"] for b in blocks}, "moves": [move],
            "comment": f"{sit.problem}; put the {mover['colour']} block back in {target} "
                       f"({places[target]['location']}, {places[target]['relation']}; near {nearest})"}

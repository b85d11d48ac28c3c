"""The paper's section V demonstrations as symbolic motion messages, and what they must give.

Locations are named as the paper's tables name them (L, R, C; for three blocks
the centre splits into CL and CR, "around C"). Relations: ``above`` = something
is on it, ``below`` = it is on something. Kinds are the motion stage's ids.
"""

from __future__ import annotations

from demonet.contract.messages import DemoBoundary, MotionEvent, ObjectChange, State


def S(loc: str, rel: str = "none") -> State:
    return State(loc, rel)  # type: ignore[arg-type]


def _demo(name: str, start: dict[str, State], moves: list[tuple[str, str, dict[str, State]]]):
    """moves: (moved object, kind, {object: state after}); objects keep their order in ``start``."""
    msgs: list = [DemoBoundary(demo=name, edge="start",
                               states=[ObjectChange(o, s, s) for o, s in start.items()])]
    cur = dict(start)
    for i, (obj, kind, after) in enumerate(moves):
        nxt = {**cur, **after}
        msgs.append(MotionEvent(demo=name, index=i, object=obj, kind=kind,
                                changes=[ObjectChange(o, cur[o], nxt[o]) for o in cur]))
        cur = nxt
    msgs.append(DemoBoundary(demo=name, edge="end", motions=len(moves)))
    return msgs


def two_block_exact():
    """Red L, blue R; red to the centre, then blue on top of red (Fig. 3)."""
    return _demo("2block-exact", {"red": S("L"), "blue": S("R")}, [
        ("red", "k1", {"red": S("C")}),
        ("blue", "k2", {"blue": S("C", "below"), "red": S("C", "above")}),
    ])


def two_block_tap():
    """Green L, red R; green to the centre, tapped, then red on top (Fig. 4, second video)."""
    return _demo("2block-tap", {"green": S("L"), "red": S("R")}, [
        ("green", "k1", {"green": S("C")}),
        ("green", "k3", {}),
        ("red", "k2", {"red": S("C", "below"), "green": S("C", "above")}),
    ])


def three_block(order: str = "exact"):
    """Blue L, red on green at R; red to the centre, blue beside it, green on both (Fig. 6).
    ``order="other"``: blue is moved first, then red (the second video)."""
    red = ("red", "k4", {"red": S("CR"), "green": S("R")})
    blue = ("blue", "k5", {"blue": S("CL")})
    green = ("green", "k6", {"green": S("C", "below"), "blue": S("CL", "above"), "red": S("CR", "above")})
    moves = [red, blue, green] if order == "exact" else [blue, red, green]
    return _demo(f"3block-{order}", {"blue": S("L"), "red": S("R", "below"), "green": S("R", "above")}, moves)


# what the paper reports
TWO_BLOCK = {"places": 5, "transitions": 2, "initial": {"p1": 1, "p2": 1}, "final": {"p4": 1, "p5": 1},
             "intermediate": {"p2": 1, "p3": 1}, "plan": ["t1", "t2"]}
THREE_BLOCK = {"places": 9, "transitions": 3, "initial": {"p1": 1, "p2": 1, "p3": 1},
               "final": {"p7": 1, "p8": 1, "p9": 1}, "plan": ["t1", "t2", "t3"],
               "shortest_plans": [["t1", "t2", "t3"], ["t2", "t1", "t3"]]}

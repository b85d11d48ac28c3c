"""The P/T net of the paper (section III): places, transitions, weighted arcs, markings.

Places are object *states* (location cluster + relation), never an object's
identity; transitions are motion *kinds*. A marking counts the blocks in each
state. Ids are ``p1, p2, ...`` and ``t1, t2, ...`` in the order first seen.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping

from demonet.contract import messages as m


class PlanningError(RuntimeError):
    """A plan cannot be given: unreachable goal, unknown place, unbounded net, or budget used up."""


class Unreachable(PlanningError):
    pass


class BudgetExceeded(PlanningError):
    pass


class Unbounded(PlanningError):
    pass


@dataclass
class Place:
    """A place of the paper's net: an object state (``location``, ``relation``). A place of a net
    grounded for one scene (:mod:`demonet.domain.lifted`) says more: whose it is (``block``), the block it
    rests on (``support``, "" for the table), the table spot's position (``x``, block widths), and
    ``label``, its meaning in words."""

    id: str
    location: str
    relation: str = "none"
    block: str = ""
    support: str = ""
    x: float | None = None
    label: str = ""

    @property
    def state(self) -> m.State:
        return m.State(self.location, self.relation)  # type: ignore[arg-type]

    @property
    def meaning(self) -> str:
        return self.label or self.state.describe()

    @property
    def table_spot(self) -> bool:
        """A block alone on a spot of the table: nothing on it, nothing under it (relation ``none``). A marking
        may count two tokens there; the table has room for one block a spot."""
        return self.relation == "none"


@dataclass
class Transition:
    id: str
    kind: str
    inputs: dict[str, int] = field(default_factory=dict)
    outputs: dict[str, int] = field(default_factory=dict)
    label: str = ""
    moved: tuple[str, str] | None = None  # (place before, place after) of the object that was moved

    @property
    def is_self_loop(self) -> bool:
        return self.inputs == self.outputs


_NUMBERED = re.compile(r"^[a-z]*(\d+)$")


def _num(pid: str) -> tuple[int, str]:
    mm = _NUMBERED.match(pid)
    return (int(mm.group(1)), pid) if mm else (1 << 30, pid)


class PetriNet:
    """A marked P/T net. ``places`` and ``transitions`` keep first-seen order."""

    def __init__(self) -> None:
        self.places: dict[str, Place] = {}
        self.transitions: dict[str, Transition] = {}
        self.initial_marking: dict[str, int] = {}
        self.revision = 0

    # ---------------------------------------------------------------- building
    def find_place(self, state: m.State) -> Place | None:
        """The place of a state, or None when the net has none for it."""
        return next((p for p in self.places.values()
                     if p.location == state.location and p.relation == state.relation), None)

    def place_for(self, state: m.State) -> tuple[Place, bool]:
        """The place of a state; created (next id) when never seen. Returns (place, created)."""
        found = self.find_place(state)
        if found is not None:
            return found, False
        pid = f"p{len(self.places) + 1}"
        while pid in self.places:
            pid = f"p{int(pid[1:]) + 1}"
        p = Place(pid, state.location, state.relation)
        self.places[pid] = p
        return p, True

    def add_transition(self, kind: str, inputs: Mapping[str, int], outputs: Mapping[str, int],
                       label: str = "", moved: tuple[str, str] | None = None) -> Transition:
        tid = f"t{len(self.transitions) + 1}"
        while tid in self.transitions:
            tid = f"t{int(tid[1:]) + 1}"
        t = Transition(tid, kind, dict(inputs), dict(outputs), label, moved)
        self.transitions[tid] = t
        return t

    # ------------------------------------------------------------- semantics
    def place_index(self) -> dict[str, int]:
        return {p: i for i, p in enumerate(self.places)}

    def vector(self, marking: Mapping[str, int]) -> tuple[int, ...]:
        """Marking dict -> tuple in place order. Unknown places and negative counts are errors."""
        unknown = [p for p in marking if p not in self.places]
        if unknown:
            raise PlanningError(f"marking names unknown place(s) {', '.join(sorted(unknown))}; "
                                f"this net has {', '.join(self.places) or 'no places'}")
        bad = [p for p, c in marking.items() if not isinstance(c, int) or c < 0]
        if bad:
            raise PlanningError(f"marking has a negative or non-integer count for {', '.join(bad)}")
        return tuple(int(marking.get(p, 0)) for p in self.places)

    def as_dict(self, vec: Iterable[int]) -> dict[str, int]:
        return {p: c for p, c in zip(self.places, vec) if c}

    def enabled(self, marking: Mapping[str, int]) -> list[str]:
        return [t.id for t in self.transitions.values()
                if all(marking.get(p, 0) >= w for p, w in t.inputs.items())]

    def fire(self, marking: Mapping[str, int], tid: str) -> dict[str, int]:
        t = self.transitions[tid]
        out = dict(marking)
        for p, w in t.inputs.items():
            if out.get(p, 0) < w:
                raise PlanningError(f"{tid} is not enabled: {p} holds {out.get(p, 0)}, needs {w}")
            out[p] -= w
        for p, w in t.outputs.items():
            out[p] = out.get(p, 0) + w
        return {p: c for p, c in out.items() if c}

    def crowded(self, marking: Mapping[str, int]) -> bool:
        """Whether ``marking`` asks more of the world than it has room for: two blocks or more on one table
        spot (:attr:`Place.table_spot`), which the net's arithmetic allows and a table does not."""
        return any(n > 1 and pid in self.places and self.places[pid].table_spot for pid, n in marking.items())

    def run(self, marking: Mapping[str, int], plan: Iterable[str]) -> dict[str, int]:
        cur = dict(marking)
        for tid in plan:
            cur = self.fire(cur, tid)
        return cur

    def compiled(self) -> "CompiledNet":
        return CompiledNet(self)

    # ------------------------------------------------------------- transport
    def to_message(self) -> m.NetMsg:
        return m.NetMsg(
            revision=self.revision,
            places=[m.NetPlace(p.id, p.location, p.relation, p.meaning) for p in self.places.values()],
            transitions=[
                m.NetTransition(t.id, t.kind, t.label,
                                [m.NetArc(p, w) for p, w in t.inputs.items()],
                                [m.NetArc(p, w) for p, w in t.outputs.items()], list(t.moved or []))
                for t in self.transitions.values()
            ],
            initial_marking=dict(self.initial_marking),
        )

    @classmethod
    def from_message(cls, msg: m.NetMsg) -> "PetriNet":
        net = cls()
        for p in msg.places:
            net.places[p.id] = Place(p.id, p.location, p.relation)
        for t in msg.transitions:
            net.transitions[t.id] = Transition(t.id, t.kind, {a.place: a.weight for a in t.inputs},
                                               {a.place: a.weight for a in t.outputs}, t.label,
                                               tuple(t.moved) if len(t.moved) == 2 else None)
        net.initial_marking = dict(msg.initial_marking)
        net.revision = msg.revision
        net.check()
        return net

    def check(self) -> None:
        """Every arc names a place of the net with a positive weight."""
        for t in self.transitions.values():
            for p, w in list(t.inputs.items()) + list(t.outputs.items()):
                if p not in self.places:
                    raise ValueError(f"transition {t.id} has an arc to unknown place {p}")
                if not isinstance(w, int) or w < 1:
                    raise ValueError(f"transition {t.id} has arc weight {w!r} on {p}; weights are integers >= 1")

    def same_structure(self, other: "PetriNet") -> bool:
        a = [(p.id, p.location, p.relation) for p in self.places.values()]
        b = [(p.id, p.location, p.relation) for p in other.places.values()]
        ta = [(t.id, t.inputs, t.outputs) for t in self.transitions.values()]
        tb = [(t.id, t.inputs, t.outputs) for t in other.transitions.values()]
        return a == b and ta == tb

    def summary(self) -> str:
        lines = [f"{len(self.places)} places, {len(self.transitions)} transitions"]
        for p in self.places.values():
            lines.append(f"  {p.id}: {p.meaning}")
        for t in self.transitions.values():
            ins = " + ".join(_arc(p, w) for p, w in t.inputs.items())
            outs = " + ".join(_arc(p, w) for p, w in t.outputs.items())
            loop = "  (self-loop)" if t.is_self_loop else ""
            lines.append(f"  {t.id}: {t.label or t.kind}: {ins} -> {outs}{loop}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return f"PetriNet({len(self.places)} places, {len(self.transitions)} transitions)"


def _arc(p: str, w: int) -> str:
    return p if w == 1 else f"{w}*{p}"


class CompiledNet:
    """Vector form of a net for the planners: pre/post and change per transition, in id order."""

    def __init__(self, net: PetriNet):
        self.net = net
        idx = net.place_index()
        self.place_ids = list(net.places)
        self.transition_ids = sorted(net.transitions, key=_num)
        self.pre: list[tuple[tuple[int, int], ...]] = []
        self.post: list[tuple[tuple[int, int], ...]] = []
        self.delta: list[tuple[tuple[int, int], ...]] = []
        transitions = net.transitions
        for tid in self.transition_ids:
            t = transitions[tid]
            pre = tuple((idx[p], w) for p, w in t.inputs.items())
            post = tuple((idx[p], w) for p, w in t.outputs.items())
            self.pre.append(pre)
            self.post.append(post)
            d: dict[int, int] = {}
            for i, w in pre:
                d[i] = d.get(i, 0) - w
            for i, w in post:
                d[i] = d.get(i, 0) + w
            self.delta.append(tuple(sorted((i, c) for i, c in d.items() if c)))

    def enabled(self, vec: tuple[int, ...]) -> list[int]:
        return [k for k, pre in enumerate(self.pre) if all(vec[i] >= w for i, w in pre)]

    def is_enabled(self, vec: tuple[int, ...], k: int) -> bool:
        return all(vec[i] >= w for i, w in self.pre[k])

    def fire(self, vec: tuple[int, ...], k: int) -> tuple[int, ...]:
        out = list(vec)
        for i, c in self.delta[k]:
            out[i] += c
        return tuple(out)

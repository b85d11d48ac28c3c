"""The ``lifted`` learner: the paper's steps, and beside the net they make, moves whose locations are
parameters — grounded into an ordinary P/T net for each scene.

The paper's places are absolute (a block at L; a block on top at C), so its net serves only scenes laid
out as demonstrated. This learner keeps that net (``model.json``, section V unchanged) and reads from
each transition of it what the move needs and makes, with the locations left out: the moved block is
free (nothing on it) and rests on the table or on a block before; it rests on the table or on a block
after. Those are four schemas::

    shift    X on the table at s, X free, spot s' free  ->  X at s', s free
    stack    X on the table at s, X free, Y free         ->  X on Y, s free
    unstack  X on Y, X free, spot s free                 ->  X at s, Y free
    restack  X on Y, X free, Z free                      ->  X on Z, Y free
    bridge   X on the table at s, X free, Y and Z free on the table side by side
                                                         ->  X across Y and Z, s free

Each keeps the motion kinds that showed it (a robot carries the block with that kind's motion, from
wherever it is to wherever it goes). They are saved in ``lifted.json`` beside the net. A move the
schemas do not cover (a tap; a block carried with another on it; a block taken off a bridge) stays in
the paper's net only.

**Grounding** (:meth:`LiftedLearner.ground`): a scene is the blocks of the start picture and of the goal
picture (colour, position, what each rests on). Its table *spots* are the table positions of either
picture (within 0.85 block they are one spot: pictures of one scene through a wide lens read a block's
foot up to 0.4 block apart where a tall tower hides it). A *precise* grounding (the robot's own camera
looking again after a fault, against the goal picture through the demonstrations' lens, which reads a
resting block to a tenth) merges only within ``MERGE``, 0.2 block, the goal picture's positions first: a
block half a block beside its goal spot (a drop) is not there, and is moved onto it. Spots closer than
``NEAR`` overlap: a block is set down at a spot only when every spot it overlaps is empty too (read arcs), so
no two blocks are ever put into one another. The grounded net has, for every block X, the places
``X at s`` (each spot), ``X on Y`` (each other block) and ``X free``, and ``s empty`` for every spot; its
tokens are blocks. Every learned schema gives a transition for each binding of its variables; a schema
never demonstrated gives none (from a demonstration of stacking alone, nothing is ever put on the
table). A block across two (a bridge: the block within ``NEAR`` of each, as a block resting on one is)
has the place ``X on Y+Z`` for each bridge the pictures show; its moves, from any spot onto the goal's
two supports on the table at their goal spots, read (take and give back) both supports' places (no move
takes a block off a bridge: one built anywhere else leads nowhere). Markings come from pictures
(:meth:`Grounding.marking`): each block's one place, the free blocks, the empty spots — a block at no
spot of the scene, or on nothing, is in no place.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from .files import atomic_write
from .learner import PaperLearner
from .petri import PetriNet, Place, Transition

log = logging.getLogger("demonet.lifted")

FILE = "lifted.json"
FORMAT = "demonet-lifted"
VERSION = 1
NEAR = 0.85  # block widths: a support is this close; two table spots closer than this overlap (one block
# at a time in either)
MERGE = 0.2  # block widths: in a precise grounding, table positions closer than this are one spot (a block is
# "at" a spot within it: inside the ground truth's quarter block by a camera's error at rest; at 0.3 a drop that
# came down 0.3 block from the goal picture's position was taken as there and failed by the truth)
BRIDGE_OFF = 0.4  # block widths: a block across two is this far from each support at least (a block on one
# leans less: a tower seen from above drifts 0.25 a level)
SCHEMAS = {("table", "table"): "shift", ("table", "block"): "stack", ("block", "table"): "unstack",
           ("block", "block"): "restack", ("table", "across"): "bridge"}


class GroundingError(ValueError):
    """A scene the lifted model cannot be grounded for (one line, for the CLI)."""


def schema_of(net: PetriNet, t: Transition) -> str | None:
    """The schema a transition of the paper's net shows, or None (a tap, a stack carried, a block taken
    off a bridge)."""
    if t.moved is None or t.is_self_loop:
        return None
    src, dst = net.places.get(t.moved[0]), net.places.get(t.moved[1])
    if src is None or dst is None or src.relation in ("above", "both") or dst.relation in ("above", "both"):
        return None  # something rested on the moved block: not one free block moved
    key = ("block" if src.relation == "below" else "table", "block" if dst.relation == "below" else "table")
    # the moved block, the block it left (if any), the block it joined (if any); a block set across two
    # from the table: itself and both blocks it joined, each of which had nothing on it and now has
    arcs = {("table", "table"): 1, ("table", "block"): 2, ("block", "table"): 2, ("block", "block"): 3}[key]
    ins, outs = sum(t.inputs.values()), sum(t.outputs.values())
    if key == ("table", "block") and ins == outs == 3:
        joined = [net.places[p] for p in t.outputs if p != dst.id and p in net.places]
        if len(joined) == 2 and all(p.relation == "above" for p in joined) and \
                joined[0].location != joined[1].location:
            return SCHEMAS[("table", "across")]
    if ins != arcs or outs != arcs:
        return None
    return SCHEMAS[key]


def schemas_of(net: PetriNet) -> dict[str, dict[str, Any]]:
    """The schemas of a paper net: name -> {"kinds": [motion kinds, most used first], "transitions": [...]}."""
    found: dict[str, dict[str, Any]] = {}
    for t in net.transitions.values():
        name = schema_of(net, t)
        if name is None:
            continue
        entry = found.setdefault(name, {"name": name, "kinds": [], "transitions": []})
        entry["transitions"].append(t.id)
        if t.kind not in entry["kinds"]:
            entry["kinds"].append(t.kind)
    return {k: found[k] for k in SCHEMAS.values() if k in found}


def read_lifted(model_dir: str | Path) -> dict[str, Any]:
    path = Path(model_dir) / FILE
    if not path.is_file():
        raise GroundingError(f"{model_dir}: no {FILE} (learn with --impl-learner lifted)")
    try:
        doc = json.loads(path.read_text())
        if doc.get("format") != FORMAT or not isinstance(doc.get("schemas"), list):
            raise ValueError("not a lifted model")
    except (ValueError, AttributeError) as exc:
        raise GroundingError(f"{path}: damaged ({exc})") from None
    return doc


# ------------------------------------------------------------------ scenes
@dataclass(frozen=True)
class SceneBlock:
    """A block of a picture: ``x`` (block widths), ``level`` (0 on the table), ``on`` (the block it rests
    on, "" for the table; for a block across two, both: ``"blue+red"``, names in order)."""

    name: str
    x: float
    level: int
    on: str = ""

    @property
    def supports(self) -> list[str]:
        return self.on.split("+") if self.on else []


def block_name(colour: str) -> str:
    """A block's name in place and transition ids: its colour, letters and digits only."""
    name = re.sub(r"[^A-Za-z0-9]", "", colour)
    if not name:
        raise GroundingError(f"a block labelled {colour!r} has no name usable in a net")
    return name


def scene_of(blocks: Iterable[Any], what: str = "picture") -> dict[str, SceneBlock]:
    """A picture's blocks (:class:`demonet.contract.interfaces.Block`, with ``position``) as a scene: what rests on
    what. Blocks within ``NEAR`` of each other across the table are one column (a perspective leans a tall
    tower, so each is compared with the one under it), bottom to top by height: the lowest on the table,
    each other on the one below it — heights only order a column (a camera that looks down shortens them)."""
    items = []
    for b in blocks:
        if b.position is None:
            raise GroundingError(f"the {what}: the vision gives no position for the {b.colour} block")
        items.append((block_name(b.colour), float(b.position[0]), float(b.position[1])))
    return scene_from_positions(items, what)


def scene_from_positions(items: Iterable[tuple[str, float, float]], what: str = "picture") -> dict[str, SceneBlock]:
    """(name, x, height) of every block (block widths) -> the scene (see :func:`scene_of`). A block with a
    column's top within ``NEAR`` on either side, both at one level, that is nearer their midpoint than
    either, and ``BRIDGE_OFF`` from each, rests across both (a bridge)."""
    found: dict[str, SceneBlock] = {}
    tops: list[SceneBlock] = []  # the top block of each column so far
    for name, x, _ in sorted(items, key=lambda it: it[2]):
        if name in found:
            raise GroundingError(f"the {what} shows two {name} blocks; a scene's blocks are one of each colour")
        under = [t for t in tops if abs(t.x - x) < NEAR]
        left = max((t for t in under if t.x < x), key=lambda t: t.x, default=None)
        right = min((t for t in under if t.x > x), key=lambda t: t.x, default=None)
        if left is not None and right is not None and left.level == right.level and \
                BRIDGE_OFF <= min(x - left.x, right.x - x) > abs(x - (left.x + right.x) / 2):
            s = SceneBlock(name, x, left.level + 1, "+".join(sorted((left.name, right.name))))
            tops[tops.index(left)] = s
            tops.remove(right)
        elif under:
            top = min(under, key=lambda t: abs(t.x - x))
            s = SceneBlock(name, x, top.level + 1, top.name)
            tops[tops.index(top)] = s
        else:
            s = SceneBlock(name, x, 0, "")
            tops.append(s)
        found[name] = s
    if not found:
        raise GroundingError(f"the {what} shows no block")
    return found


def on_place(block: str, on: str) -> str:
    """The id of the place of ``block`` resting on ``on`` (a block, or two joined by "+")."""
    return f"{block}_on_{on.replace('+', '_')}"


@dataclass
class Grounding:
    """The lifted model grounded for one scene: ``net`` (an ordinary P/T net; its places say whose they
    are), the ``initial`` and ``final`` markings of the two pictures, the ``spots`` (name -> x)."""

    net: PetriNet
    initial: dict[str, int]
    final: dict[str, int]
    spots: dict[str, float]
    blocks: list[str]
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)  # the lifted model's, as grounded
    within: float = NEAR  # block widths: a table position this close to a spot is at it (MERGE when precise)

    def spot_of(self, x: float) -> str | None:
        return spot_near(self.spots, x, self.within)

    def marking(self, blocks: Iterable[Any], what: str = "picture") -> dict[str, int]:
        """The marking of a picture's blocks (a :class:`GroundingError` names a block in no place)."""
        return self.marking_of_scene(scene_of(blocks, what), what)

    def marking_of_scene(self, scene: dict[str, SceneBlock], what: str = "picture") -> dict[str, int]:
        missing = [b for b in self.blocks if b not in scene]
        extra = [b for b in scene if b not in self.blocks]
        if missing or extra:
            raise GroundingError(f"the {what} shows blocks {', '.join(sorted(scene))}; the scene has "
                                 f"{', '.join(self.blocks)}")
        marking, used = self._shown(scene, what)
        for spot in self.spots:
            if spot not in used:
                marking[f"{spot}_empty"] = 1
        return marking

    def partial_marking(self, scene: dict[str, SceneBlock], what: str = "goal picture") -> dict[str, int]:
        """The partial goal a picture of some of the scene's blocks sets (``--goal at-least``): the place of
        each block it shows (at its spot, on the block it shows under it, across two) and, for each shown block
        it shows nothing on, its ``_free`` place (shown clear, it stays clear). What it does not show is free:
        the blocks it leaves out, and the spots it shows empty (an empty spot in a picture is not a demand)."""
        extra = [b for b in scene if b not in self.blocks]
        if extra:
            raise GroundingError(f"the {what} shows blocks {', '.join(sorted(extra))} the scene has not "
                                 f"({', '.join(self.blocks)})")
        return self._shown(scene, what)[0]

    def _shown(self, scene: dict[str, SceneBlock], what: str) -> tuple[dict[str, int], set[str]]:
        """The places of the blocks a picture shows (each at its spot, on or across what it rests on; ``_free``
        for each it shows nothing on), and the spots they take."""
        marking: dict[str, int] = {}
        used: set[str] = set()
        for s in scene.values():
            if s.on:
                pid = on_place(s.name, s.on)
                if pid not in self.net.places:
                    raise GroundingError(f"the {what}: the {s.name} block lies across {' and '.join(s.supports)}, "
                                         + ("as neither the start nor the goal picture has it" if "bridge" in
                                            self.schemas else "and no demonstration set a block across two"))
                marking[pid] = 1
                continue
            spot = self.spot_of(s.x)
            if spot is None or spot in used:
                raise GroundingError(f"the {what}: the {s.name} block lies at {s.x:+.1f} blocks, at no spot of "
                                     f"this scene (spots at {', '.join(f'{v:+.1f}' for v in self.spots.values())})")
            used.add(spot)
            marking[f"{s.name}_at_{spot}"] = 1
        covered = {b for s in scene.values() for b in s.supports}
        for b in scene:
            if b not in covered:
                marking[f"{b}_free"] = 1
        return marking, used


def spot_near(spots: dict[str, float], x: float, within: float = NEAR) -> str | None:
    """The spot within ``within`` of ``x`` (the nearest), or None."""
    best = min(spots, key=lambda s: abs(spots[s] - x), default=None)
    return best if best is not None and abs(spots[best] - x) < within else None


def spots_of(*scenes: dict[str, SceneBlock], within: float = NEAR) -> dict[str, float]:
    """The table positions of the scenes, one spot for positions within ``within`` (the first seen wins),
    named s1, s2... from left to right."""
    xs: list[float] = []
    for scene in scenes:
        for s in scene.values():
            if not s.on and all(abs(s.x - x) >= within for x in xs):
                xs.append(s.x)
    return {f"s{i + 1}": round(x, 3) for i, x in enumerate(sorted(xs))}


def overlaps(spots: dict[str, float]) -> dict[str, list[str]]:
    """For each spot, the other spots closer than ``NEAR`` (a block at one leaves no room at the other)."""
    return {s: [o for o in spots if o != s and abs(spots[o] - x) < NEAR] for s, x in spots.items()}


def ground(schemas: dict[str, dict[str, Any]], start: dict[str, SceneBlock],
           goal: dict[str, SceneBlock], also: Iterable[dict[str, SceneBlock]] = (),
           partial: bool = False, precise: bool = False) -> Grounding:
    """The grounded net of a scene, with the markings of its two pictures; ``also``: other pictures of the
    scene whose table positions are spots too (a robot that looks again keeps the spots it started with).
    ``partial``: the goal picture is a partial goal (``--goal at-least``): it may show fewer blocks than the
    start, and its marking names only what it shows (:meth:`Grounding.partial_marking`). ``precise``:
    the scene's pictures come through one camera that reads a resting block to a tenth of a block: table
    positions are one spot within ``MERGE`` (the goal's first), else within ``NEAR`` (the start's first)."""
    if partial and set(goal) - set(start):
        raise GroundingError(f"the goal picture shows {', '.join(sorted(set(goal) - set(start)))}, which the start "
                             f"picture does not ({', '.join(sorted(start))}): a partial goal may leave blocks out, "
                             "not bring new ones")
    if not partial and sorted(start) != sorted(goal):
        raise GroundingError(f"the start picture shows {', '.join(sorted(start))}, the goal picture "
                             f"{', '.join(sorted(goal))}: the same blocks are needed in both (a goal picture "
                             "that leaves blocks free: --goal at-least)")
    if not schemas:
        raise GroundingError("the lifted model has no move it can generalize (the demonstrations showed none "
                             "of shift, stack, unstack, restack, bridge)")
    blocks = sorted(start)
    also = list(also)  # read twice: for spots and for bridges
    within = MERGE if precise else NEAR
    spots = spots_of(goal, start, *also, within=within) if precise else spots_of(start, goal, *also, within=within)
    net = PetriNet()

    def place(pid: str, location: str, relation: str, block: str, support: str = "", x: float | None = None,
              label: str = "") -> None:
        net.places[pid] = Place(pid, location, relation, block=block, support=support, x=x, label=label)

    # a block across two only as a picture has one (no move takes a block off a bridge: one elsewhere leads
    # nowhere): the goal's bridges are built, with their supports at the goal's spots; the others' places
    # hold what a picture shows
    bridges = {(s.name, s.on) for scene in (start, goal, *also) for s in scene.values() if len(s.supports) == 2} \
        if "bridge" in schemas else set()
    for b in blocks:
        for s, x in spots.items():
            place(f"{b}_at_{s}", s, "none", b, x=x, label=f"{b} on the table at {s} ({x:+.1f})")
        for other in blocks:
            if other != b:
                place(f"{b}_on_{other}", other, "below", b, support=other, label=f"{b} on {other}")
        for x, on in sorted(bridges):
            if x == b:
                place(on_place(b, on), on, "below", b, support=on, label=f"{b} across {on.replace('+', ' and ')}")
        place(f"{b}_free", b, "none", b, label=f"nothing on {b}")
    for s, x in spots.items():
        place(f"{s}_empty", s, "none", "", x=x, label=f"{s} ({x:+.1f}) empty")

    near = overlaps(spots) if precise else {s: [] for s in spots}  # (merged within NEAR: none overlap)

    def room(s2: str, leaving: str = "") -> list[str]:
        """The places read to set a block down at ``s2``: every spot it overlaps empty (the one the block
        leaves is, once it has left)."""
        return [f"{o}_empty" for o in near[s2] if o != leaving]

    def add(name: str, tid: str, ins: list[str], outs: list[str], moved: tuple[str, str], label: str,
            read: list[str] = ()) -> None:
        kind = schemas[name]["kinds"][0]
        inputs = {p: 1 for p in [*ins, *read]}
        outputs = {p: 1 for p in [*outs, *read]}
        net.transitions[tid] = Transition(tid, kind, inputs, outputs, label, moved)

    for b in blocks:
        free = f"{b}_free"
        others = [o for o in blocks if o != b]
        for s in spots:
            here = f"{b}_at_{s}"
            if "shift" in schemas:
                for s2 in spots:
                    if s2 != s:
                        add("shift", f"{b}_{s}_to_{s2}", [here, free, f"{s2}_empty"],
                            [f"{b}_at_{s2}", free, f"{s}_empty"], (here, f"{b}_at_{s2}"), f"move {b} from {s} to {s2}",
                            read=room(s2, leaving=s))
            if "stack" in schemas:
                for o in others:
                    add("stack", f"{b}_{s}_onto_{o}", [here, free, f"{o}_free"],
                        [f"{b}_on_{o}", free, f"{s}_empty"], (here, f"{b}_on_{o}"), f"move {b} from {s} onto {o}")
        for o in others:
            on = f"{b}_on_{o}"
            if "unstack" in schemas:
                for s in spots:
                    add("unstack", f"{b}_off_{o}_to_{s}", [on, free, f"{s}_empty"],
                        [f"{b}_at_{s}", free, f"{o}_free"], (on, f"{b}_at_{s}"), f"move {b} off {o} to {s}",
                        read=room(s))
            if "restack" in schemas:
                for o2 in others:
                    if o2 != o:
                        add("restack", f"{b}_off_{o}_onto_{o2}", [on, free, f"{o2}_free"],
                            [f"{b}_on_{o2}", free, f"{o}_free"], (on, f"{b}_on_{o2}"),
                            f"move {b} off {o} onto {o2}")
        goal_bridge = goal[b].supports if b in goal and len(goal[b].supports) == 2 else []
        if "bridge" in schemas and goal_bridge and all(not goal[u].on for u in goal_bridge):
            y, z = goal_bridge
            at = {u: spot_near(spots, goal[u].x, within) for u in (y, z)}
            for s in spots:
                if s in at.values():
                    continue
                here = f"{b}_at_{s}"
                read = [f"{y}_at_{at[y]}", f"{z}_at_{at[z]}"]  # both stay where they are
                add("bridge", f"{b}_{s}_across_{y}_{at[y]}_{z}_{at[z]}",
                    [here, free, f"{y}_free", f"{z}_free", *read],
                    [on_place(b, f"{y}+{z}"), free, f"{s}_empty", *read], (here, on_place(b, f"{y}+{z}")),
                    f"move {b} from {s} across {y} at {at[y]} and {z} at {at[z]}")
    g = Grounding(net, {}, {}, spots, blocks, dict(schemas), within)
    g.initial = g.marking_of_scene(start, "start picture")
    g.final = g.partial_marking(goal, "goal picture") if partial else g.marking_of_scene(goal, "goal picture")
    net.initial_marking = dict(g.initial)
    net.check()
    return g


# ----------------------------------------------------------------- learner
class LiftedLearner(PaperLearner):
    """Implementation ``lifted``: the paper's learner, and after every change the schemas its net shows,
    saved in ``lifted.json``; :meth:`ground` grounds them for a scene."""

    def __init__(self, model_dir: str | Path | None = None):
        super().__init__(model_dir)
        self._saved: dict[str, Any] | None = None

    @property
    def schemas(self) -> dict[str, dict[str, Any]]:
        return schemas_of(self.net)

    def _commit(self) -> None:
        super()._commit()
        self._save_lifted()

    def _save_lifted(self) -> None:
        if self.model_dir is None:
            return
        doc = {"format": FORMAT, "version": VERSION, "learner": "lifted", "revision": self.net.revision,
               "schemas": list(self.schemas.values())}
        if self._saved is not None and self._saved["schemas"] == doc["schemas"]:
            return
        atomic_write(self.model_dir / FILE, json.dumps(doc, indent=1))
        self._saved = doc

    def ground(self, start: Iterable[Any], goal: Iterable[Any], partial: bool = False) -> Grounding:
        """The net of a scene: the blocks of the start and goal pictures (:class:`demonet.contract.interfaces.Block`);
        ``partial``: the goal picture a partial goal (:func:`ground`)."""
        return ground(self.schemas, scene_of(start, "start picture"), scene_of(goal, "goal picture"),
                      partial=partial)

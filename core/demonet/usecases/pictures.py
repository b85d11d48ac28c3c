"""Plan from pictures, decided once: how two pictures (the start and the goal) become a planning task.

A model whose learner grounds it for a scene (the ``lifted`` learner: its object has ``ground``) is grounded
for the blocks the two pictures show, measured (by the robot's own lens when a robot that looks is given,
:class:`demonet.contract.interfaces.Looks`, else by the model's vision with ``measure``), and planned on with the
scenes' planner (``astar``: the paper's whole reachability tree is out of reach for six blocks). Any other
model's net serves as it is: the markings are the places of the blocks' states the model's vision reads in
the two pictures, planned on with the default planner (the paper's ``dfs-tree``). A planner asked for wins.
``demonet plan``, ``demonet imitate`` (any robot), the demo and the benchmarks all come through here.

**A partial goal** (``goal="at-least"``, ``--goal at-least``): the goal picture says only what it shows. Each
block it shows must end where and as it shows it — at that location, on what it shows it on, and with what it
shows on it (nothing: it stays clear, since what rests on a block is part of its state) — and the blocks it
does not show are free, wherever they end. In a model's own net that is the goal picture's marking read
*at least* (the places of the shown blocks' states hold those tokens, every other place is free); in a scene's
grounded net, the shown blocks' places and the ``_free`` places of those shown clear (the spots it shows empty
are free too). A goal picture may so show fewer blocks than the start picture, never one the start does not.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from demonet.contract.interfaces import Block, Grounds, capability


@dataclass
class PictureTask:
    """What two pictures ask for: plan on ``net`` from ``initial`` to ``final`` with ``planner``. ``grounding``:
    the scene's (a :class:`demonet.domain.lifted.Grounding`) when the model was grounded for it, else None (the
    model's own net, ``model_net``); ``goal_blocks``: the goal picture's blocks as measured for the grounding."""

    net: Any
    initial: dict[str, int]
    final: dict[str, int]
    planner: str
    model_net: Any
    grounding: Any = None
    goal_blocks: list[Block] = field(default_factory=list)
    goal: str = "exact"  # how ``final`` is met: exact, or at-least (a partial goal: see the module)

    @property
    def grounded(self) -> bool:
        return self.grounding is not None


def model_vision(model_dir: str | Path, vision: str | None = None) -> str:
    """The vision to read a model's pictures with: ``vision`` if given, else the one that learned the
    model (its stages.json), else the default."""
    from demonet.runtime.plugins import manager

    return manager().for_model("vision", model_dir, vision)


def grounds(model_dir: str | Path, stages: Any = None) -> Any:
    """The learner object of a model whose learner grounds it for a scene (it declares
    :class:`~demonet.contract.interfaces.Grounds`), else None."""
    from demonet.runtime.plugins import manager

    pm = stages or manager()
    learner = pm.create("learner", pm.for_model("learner", model_dir), {"model_dir": str(model_dir)})
    return capability(learner, Grounds)


def task_from_pictures(model_dir: str | Path, initial: Any, final: Any, *, planner: str | None = None,
                       vision: str | None = None, measure: Callable[[Any], list[Block]] | None = None,
                       ground: bool = True, net: Any = None, stages: Any = None, goal: str = "exact") -> PictureTask:
    """The planning task of two pictures (paths or BGR arrays) for the model in ``model_dir`` (see the module;
    ``goal``: ``exact`` or ``at-least``, the goal picture a partial goal).
    ``measure(image)``: a robot's own reading of a picture's blocks, with positions, for grounding;
    ``ground=False``: the model's own net even for a model that grounds (going on from a situation);
    ``net``: the model's net, when it is loaded already."""
    from demonet.domain.modelio import load_net
    from demonet.domain.planning import check_goal
    from demonet.runtime.plugins import manager

    check_goal(goal)
    pm = stages or manager()
    model_net = net if net is not None else load_net(model_dir)
    learner = grounds(model_dir, pm) if ground else None
    if learner is not None:
        if initial is None or final is None:
            raise ValueError("a lifted model is grounded for a scene: give --initial and --final pictures")
        if measure is None:
            vis = pm.create("vision", model_vision(model_dir, vision),
                            {"model_dir": str(model_dir), "learn": False, "strict_colours": False, "measure": True})
            measure = vis.blocks_in_image
        blocks = []
        for image, what in ((initial, "initial"), (final, "final")):
            try:
                blocks.append(measure(image))
            except ValueError as exc:
                raise ValueError(f"the {what} picture {image if isinstance(image, (str, Path)) else ''}: "
                                 f"{exc}") from None
        g = learner.ground(*blocks) if goal == "exact" else learner.ground(*blocks, partial=True)  # (Grounds)
        return PictureTask(g.net, dict(g.initial), dict(g.final), planner or pm.scene_planner(), model_net, g,
                           list(blocks[1]), goal)
    if initial is None or final is None:
        raise ValueError("give both --initial and --final pictures")
    start, final_marking = markings_from_images(model_dir, initial, final, vision, net=model_net, stages=pm)
    return PictureTask(model_net, start, final_marking, planner or pm.default("planner"), model_net, goal=goal)


def markings_from_images(model_dir: str | Path, initial: Any, final: Any, vision: str | None = None,
                         strict_colours: bool = True, net: Any = None,
                         stages: Any = None) -> tuple[dict[str, int], dict[str, int]]:
    """The markings of two pictures in the model's own net, through the vision stage with the model's maps (the
    vision that learned the model unless ``vision`` is given; its net, loaded from ``model_dir`` unless given)."""
    from demonet.domain.modelio import load_net
    from demonet.runtime.plugins import manager

    if initial is None or final is None or (isinstance(initial, str) and not initial) or \
            (isinstance(final, str) and not final):
        raise ValueError("give both --initial and --final pictures")
    net = net if net is not None else load_net(model_dir)
    vis = (stages or manager()).create("vision", model_vision(model_dir, vision),
                                       {"model_dir": str(model_dir), "learn": False, "strict_colours": strict_colours})
    return (marking_of(net, vis, initial, "initial"), marking_of(net, vis, final, "final"))


def grounding_for(model_dir: str | Path, initial: Any, final: Any, vision: str | None = None) -> Any:
    """For a model whose learner grounds its model for a scene: the net of the scene of two pictures (a path or
    a BGR array each), with their markings; None for a model whose net serves as it is (the paper's)."""
    if grounds(model_dir) is None:
        return None
    return task_from_pictures(model_dir, initial, final, vision=vision).grounding


FAR = 0.75  # block widths: past a location's spread (a person puts a block down within ~0.4 of where it was)


def marking_of(net: Any, vis: Any, image: Any, what: str) -> dict[str, int]:
    """The marking of a picture's blocks in ``net``, read by the vision ``vis``; a ValueError names a block in
    no state, in a state the net has no place for, or far from every location the model learned."""
    shown = image if isinstance(image, (str, Path)) else "(a frame)"
    try:
        blocks = vis.blocks_in_image(image)
    except ValueError as exc:
        raise ValueError(f"the {what} picture {shown}: {exc}") from None
    for b in blocks:
        # a block on the table (or bridging two) is read at the learned location nearest it; one farther than
        # a location's spread from it is at none of them: an error naming it, not a silent wrong state
        if b.state is None or b.state.relation not in ("none", "above") or b.position is None:
            continue
        where = getattr(vis, "location_x", None)  # (a vision written before the protocol had it: no check)
        lx = where(b.state.location) if callable(where) else None
        if lx is not None and abs(b.position[0] - lx) > FAR:
            raise ValueError(f"the {what} picture {shown}: the {b.colour} block stands at x={b.position[0]:+.2f} "
                             f"block widths (pixel {b.pixel[0]:.0f},{b.pixel[1]:.0f}), {abs(b.position[0] - lx):.1f} "
                             f"blocks from every location the model learned (the nearest is at {lx:+.2f}): the "
                             "demonstrations never showed a block there")
    marking: Counter[str] = Counter()
    for b in blocks:
        if b.state is None:
            raise ValueError(f"the {what} picture shows the {b.colour} block in no state (held, or not at rest)")
        place = net.find_place(b.state)
        if place is None:
            raise ValueError(f"the {what} picture shows the {b.colour} block in a state the net has no place for "
                             f"({b.state.describe()}); the demonstrations never showed it")
        marking[place.id] += 1
    return dict(marking)

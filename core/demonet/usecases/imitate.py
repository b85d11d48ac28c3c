"""Imitate from pictures, with any robot: plan from the start and goal pictures, carry the plan out through
the core's executor, look again, and stop with a situation when no demonstration shows a way on.

The flow is the same for every robot; what a robot can do beyond steps and looks it declares
(:mod:`demonet.contract.interfaces`): a simulated :class:`~demonet.contract.interfaces.World` sets the blocks up as the start
picture has them, makes faults happen and tells the ground truth; a robot that :class:`~demonet.contract.interfaces.Looks`
measures what it sees (so that a lifted model's scene, or blocks exchanged under a paper net, are grounded
again from its view); a robot for :class:`~demonet.contract.interfaces.Scenes` carries out a scene's grounded net; one
that :class:`~demonet.contract.interfaces.Films` leaves a film. A robot with none of them (the hardware stub) imitates a
model's own net, seeing through its looks or blind.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demonet.contract.interfaces import Block, Budget, Films, Looks, OutsideNet, Scenes, World, capability
from .pictures import task_from_pictures
from .situation import Situation, SituationBlock, SituationPlace, to_json, write_situation

NEAR = 0.85  # block widths: a block within this of its location's x is in its place (the robot's geometry)
BLOCK_M = 0.05  # a block's edge in metres: a situation's positions (what the simulated demonstrator takes)
PLAN_SECONDS = 30.0
RECOVER = ("schemas", "ask")  # how a paper net's imitation gets out of a state no demonstration leads on from


def imitate(robot: Any, model_dir: str | Path, initial: Any, final: Any, out: str | Path, *,
            planner: str | None = None, vision: str | None = None, scenario: str | None = None,
            faults: list[str] | None = None, seed: int | None = None, resume: Situation | None = None,
            max_replans: int = 3, name: str = "robot", stages: Any = None,
            goal_mode: str = "exact", recover: str = "schemas") -> dict[str, Any]:
    """Plan from the pictures ``initial`` and ``final`` and have ``robot`` (a guarded robot object) carry the plan
    out; ``out``: the folder of result.json (and situation.json, the film). ``scenario``, ``faults``
    (``KIND@STEP``, or ``random`` with ``seed``) and ``resume`` (a situation to go on from) need a robot that is a
    simulated world. ``goal_mode``: ``exact`` (the goal picture is the whole goal) or ``at-least`` (each block
    it shows where and as it shows it, the others free: :func:`demonet.usecases.pictures.task_from_pictures`),
    kept by every re-plan. ``recover``: under a paper net, a block off the net's places (dropped, knocked) or a
    marking no demonstration leads on from is put back by the moves the net's transitions show (``schemas``,
    grounded for the blocks as the robot sees them; a person is asked only when none applies) or a person is
    asked at once (``ask``). The result has ``success`` (the robot sees a marking that holds the goal in that
    mode; a blind robot: every step acknowledged), and, from a world, ``truth_success``; a block left in a
    state no demonstration showed ends it with ``situation`` (situation.json in ``out``)."""
    from demonet.domain.planning import check_goal, plan_goal
    from demonet.runtime.executor import Executor
    from demonet.runtime.plugins import manager

    pm = stages or manager()
    check_goal(goal_mode)
    if recover not in RECOVER:
        raise ValueError(f"recover {recover!r}: one of {', '.join(RECOVER)}")
    model_dir, out = Path(model_dir), Path(out)
    world, looks = capability(robot, World), capability(robot, Looks)
    scenes, films = capability(robot, Scenes), capability(robot, Films)
    for given, what in ((scenario, "--scenario"), (faults, "--fault"), (resume, "--resume")):
        if given and world is None:
            raise ValueError(f"{what} needs a robot that is a simulated world; robot {name!r} is none")
    out.mkdir(parents=True, exist_ok=True)
    task = task_from_pictures(model_dir, initial, final, planner=planner, vision=vision,
                              measure=looks.measure if looks is not None else None, ground=resume is None,
                              stages=pm, goal=goal_mode)
    if task.grounded and scenes is None:
        raise ValueError(f"the model is grounded for each scene (a lifted model), and robot {name!r} carries out "
                         "only its model's own net (it declares no Scenes capability)")
    if scenes is not None:
        scenes.use_net(task.net, task.grounding)
    asked: list[str] = []
    if world is not None:
        asked = world.inject(list(faults or []), seed, max(1, len(task.net.transitions)))
        world.set_up(initial, final, scenario=scenario, resume=resume, scene=task.grounded)
    base = {"model": str(model_dir), "planner": planner, "goal_mode": goal_mode}

    def situation(problem: str, expected: dict[str, int], net: Any) -> dict[str, Any]:
        vis = pm.create("vision", pm.for_model("vision", model_dir, vision), {"model_dir": str(model_dir),
                                                                              "learn": False})
        sit = situation_of(looks.look() if looks is not None else [], net, vis, world, problem, expected,
                           model_dir, final, off=off_block)
        write_situation(out, sit)
        if films is not None:
            films.snapshot(out / "situation.png")
        return to_json(sit)

    try:
        start = robot.observe()
    except OutsideNet as exc:  # already outside the net (a correction that put one block of two back):
        result = {**base, "plan": [], "steps": [], "replans": 0, "success": False, "problem": str(exc),
                  "final_marking_wanted": task.final}  # a situation to correct before any step
        if not task.grounded:
            result["situation"] = situation(str(exc), dict(resume.expected_marking) if resume is not None
                                            else task.initial, task.net)
        return _conclude(result, out, world, films, asked)
    if start is None:  # a robot that cannot look starts where the start picture says
        start = dict(task.initial)
    want_start = start if resume is not None else task.initial
    plan_with = pm.create("planner", task.planner)
    reply = plan_goal(plan_with, task.net, start, task.final, Budget(max_seconds=PLAN_SECONDS), goal_mode,
                      task.planner)
    pm.notify("demonet_plan_ready", name, reply=reply)

    def executor(net: Any, planner_obj: Any) -> Executor:
        return Executor(robot, net, planner_obj, model_dir=str(model_dir), max_replans=max_replans, name=name,
                        on_event=lambda event: pm.notify("demonet_step_done", name, event=event))

    ex = executor(task.net, plan_with)
    plan = ex.choose(reply, start)  # the planner's, unless another shortest order keeps the table's spots
    result = {**base, "initial_marking_seen": start, "initial_marking_of_picture": want_start,
              "final_marking_wanted": task.final, "plan": plan}
    run = ex.run(plan, task.final, initial=start, goal_mode=goal_mode)
    result.update(run.to_json())
    if not reply.ok and not result["success"] and not result.get("problem"):  # no plan from the start itself
        result["problem"] = f"no plan from {start}: {reply.error or 'the planner found none'}"
    goal, grounding, outside = task.final, task.grounding, run.outside
    off_block = outside.block if outside is not None else ""  # a block the robot takes to be off its place
    exchanged = not task.grounded and outside is not None and outside.exchanged  # blocks exchanged places
    if exchanged:  # under a paper net, which cannot tell them apart
        result["exchanged"] = str(outside)
    stuck = str(result.get("problem", "")).startswith("no plan from")  # in places of the net, but no
    # demonstration shows a way out (a grounded net has no situation to correct: it grounds again)
    expected = next((st["marking_expected"] for st in reversed(result["steps"]) if "marking_expected" in st),
                    goal)  # where the paper net's plan needed the blocks (a situation's)
    # a block off the net's places (dropped, knocked) or a marking no demonstration leads on from, under a paper
    # net: the moves its transitions show (the lifted schemas) grounded for the blocks as they are, as for blocks
    # exchanged; a correction is asked only when no schema applies (no grounding, no plan)
    off = recover == "schemas" and not task.grounded and not exchanged and not result["success"] and \
        (outside is not None or stuck) and looks is not None and scenes is not None and \
        bool(_schemas(task.model_net))
    if off:
        result["off_places"] = str(outside) if outside is not None else result["problem"]
    regrounded, goal_blocks, spare = 0, list(task.goal_blocks), []
    while (grounding is not None or exchanged or off) and (outside is not None or (off and not regrounded)) \
            and regrounded < max_replans:
        # a lifted model knows no absolute positions: a block somewhere new is a new spot of the scene, not a
        # state no demonstration showed. Ground again from what the robot sees now, and go on. Blocks exchanged
        # or off the places of a paper net: the moves its transitions show grounded for the blocks as they are.
        regrounded += 1
        try:
            grounding, plan_with = _ground_again(robot, looks, scenes, task, grounding, initial, final, goal_blocks,
                                                 spare, plan_with, planner, pm, goal_mode)
            reply = plan_goal(plan_with, grounding.net, grounding.initial, grounding.final,
                              Budget(max_seconds=PLAN_SECONDS), goal_mode, planner or "")
            if not reply.ok:
                raise RuntimeError(reply.error or "no plan")
        except Exception as exc:  # noqa: BLE001 - nothing to do from here: the result says why
            result["problem"] = f"grounded again from the camera's view: {exc}"
            break
        goal = grounding.final
        again = executor(grounding.net, plan_with).run(reply.plan, goal, goal_mode=goal_mode)
        outside = again.outside
        doc = again.to_json()
        result["steps"] = result["steps"] + [{"regrounded": list(grounding.spots.values()), "plan": reply.plan}] + \
            doc["steps"]
        result.update({k: v for k, v in doc.items() if k != "steps"})
        result["replans"] = int(result.get("replans", 0)) + 1
    if regrounded:
        result["regrounded"] = regrounded
    if off and regrounded and scenes is not None and not result["success"]:
        scenes.use_net(task.net, None)  # the paper net's places again, for the correction and --resume
    if not task.grounded and not exchanged and not result["success"] and (outside is not None or stuck or off):
        # no schema applied, or the plan grounded from them did not get there (refused, no plan, a step that
        # failed): a person is asked to show a way on from here
        result["situation"] = situation(result["problem"], expected, task.net)
    return _conclude(result, out, world, films, asked)


def _schemas(net: Any) -> dict[str, Any]:
    from demonet.domain.lifted import schemas_of

    return schemas_of(net)


def _ground_again(robot: Any, looks: Any, scenes: Any, task: Any, grounding: Any, initial: Any, final: Any,
                  goal_blocks: list[Block], spare: list[Any], plan_with: Any, planner: str | None,
                  pm: Any, goal_mode: str = "exact") -> tuple[Any, Any]:
    """The scene's net again, from the blocks where the robot sees them now and the goal picture's (for blocks
    exchanged under a paper net: the moves the net shows, :func:`demonet.domain.lifted.schemas_of`, with the start
    picture's spots kept); the robot is given it. Returns it and the planner to plan on it with."""
    from demonet.domain.lifted import GroundingError, ground, schemas_of, scene_of

    if looks is None or scenes is None:
        raise GroundingError("the robot measures nothing it sees or carries out no scene's net (it declares no "
                             "Looks or no Scenes capability)")
    if grounding is None:  # blocks exchanged under a paper net
        schemas = schemas_of(task.model_net)
        if not schemas:
            raise GroundingError("the net shows none of the moves a grounding needs (shift, stack, unstack, "
                                 "restack, bridge)")
        goal_blocks[:] = looks.measure(final)
        spare[:] = [scene_of(looks.measure(initial), "start picture")]
        if not planner:  # a scene's net: the scenes' planner, not the paper's dfs-tree
            plan_with = pm.create("planner", pm.scene_planner())
    else:
        schemas = grounding.schemas
    now = scene_of(looks.look(), "camera's view")
    # under a paper net, the goal picture and the robot's view come through the demonstrations' lens: a block
    # half a block from where the goal has it is not there (a precise grounding)
    g = ground(schemas, now, scene_of(goal_blocks, "goal picture"), also=spare, partial=goal_mode != "exact",
               precise=task.grounding is None)
    scenes.use_net(g.net, g)
    return g, plan_with


def situation_of(blocks: list[Block], net: Any, vision: Any, world: Any, problem: str, expected: dict[str, int],
                 model_dir: Any, final: Any, off: str = "") -> Situation:
    """What the robot sees, written for the person asked to demonstrate a way out of it: every block (colour,
    state, place, position as seen, where the world really has it, and ``in_place``: whether the robot takes
    it to be in that place, by its own geometry; never the ``off`` block, which the robot said is off its place),
    the marking the plan needed there (``expected``) and the meaning of those places (location, relation, x in
    blocks)."""
    from demonet.domain.lifted import block_name

    out = []
    for b in blocks:
        colour = block_name(b.colour)
        place = net.find_place(b.state) if b.state is not None else None
        x, h = (float(b.position[0]), float(b.position[1])) if b.position is not None else (0.0, 0.0)
        seen = [round(x * BLOCK_M, 4), 0.0, round(h * BLOCK_M, 4)]
        truth = world.truth_position(colour) if world is not None else None
        truth = [float(v) for v in truth] if truth is not None else [x * BLOCK_M, 0.0, h * BLOCK_M]
        truth_m = [round(v, 4) for v in truth]
        lx = vision.location_x(b.state.location) if place is not None else None
        out.append(SituationBlock(colour=colour, state=b.state.describe() if b.state is not None else None,
                                  place=place.id if place is not None else None, world_m=seen, truth_m=truth_m,
                                  x_blocks=round(truth[0] / BLOCK_M, 3),
                                  in_place=place is not None and (lx is None or abs(x - lx) <= NEAR)
                                  and not (off and colour == block_name(off))))
    places = {}
    for pid in sorted(set(expected) | {b.place for b in out if b.place}):
        p = net.places[pid]
        places[pid] = SituationPlace(location=p.location, relation=p.relation, x=vision.location_x(p.location))
    return Situation(problem=problem, blocks=out, expected_marking=dict(expected), places=places,
                     model=str(model_dir), final=str(final))


def _conclude(result: dict[str, Any], out: Path, world: Any, films: Any, asked: list[str]) -> dict[str, Any]:
    """The ground truth and the faults (a world's), the film (a filming robot's); result.json."""
    if world is not None:
        truth, report = world.truth()
        result.update({"truth_success": truth, "truth": report, "faults": world.faults_done(),
                       "faults_asked": list(asked)})
    result["corrections"] = 0
    if films is not None:
        result.update(films.film(out))
    (out / "result.json").write_text(json.dumps(result, indent=1))
    return result

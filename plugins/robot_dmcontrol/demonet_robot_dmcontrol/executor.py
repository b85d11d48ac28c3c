"""The executor (robot implementation ``dmcontrol``): carries a plan out with the NAO-style arm.

One step: look with the camera; find the block
in the moved block's input state; work out the goal from the output state's meaning
(the location's position, on top of which blocks); have the motion stage generate
the transition's exemplar motion from here to there; approach, magnet on, follow,
magnet off, home; look again (``observe``). The loop over a plan (compare the marking seen with
the one expected, plan again from what is seen) is the core's executor (demonet.executor), the
same for every robot.
Everything the executor knows of the world comes through the camera and the vision
stage, never from the simulator's state.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demonet import Block, Budget, PlanStep, StepResult
from demonet import messages as m
from demonet.modelio import load_net

from .arm import SAFE_Z, SimArm, climb, grasp_point
from .parts import BLOCK, COLOURS
from .world import World, WorldOptions

log = logging.getLogger("demonet.robot")


def _name(colour: str) -> str:
    """A vision's colour label as the simulator's block name (letters only)."""
    return "".join(c for c in colour if c.isalpha())


def _vertical(lift: np.ndarray) -> tuple[float, int]:
    """Seconds and waypoints of a lift (or a set-down) of ``lift`` metres with a block on the pad: 8 s a
    metre, a waypoint a centimetre, so that the magnet holds it (faster, coarser lifts of 15 cm lose it)."""
    return climb(0.0, float(lift[2]), 0.3, per_metre=8.0, step=0.01)


def _positions(blocks: list[Seen]) -> list[tuple[str, float, float]]:
    """(name, x, height) of what the camera sees, in block widths: a scene's blocks (demonet.lifted)."""
    return [(_name(s.block.colour), float(s.world[0]) / BLOCK, float(s.world[2]) / BLOCK) for s in blocks]


KNOCK_SPAN = 4.6  # block widths from the table's centre that a knocked block may land in (the table's top)
CEILING = 0.345  # m: the highest the pad reaches all across the table (at x = ±0.2 m, measured); a tall
# tower's crossings and lifts stop there

LIFT = 0.012  # how far a block is lifted clear before the learned motion, and set down after it


class ExecutionError(RuntimeError):
    pass


class OutsideNet(ExecutionError):
    """The camera sees a block in a state no demonstration showed (no place of the net)."""


class Exchanged(ExecutionError):
    """Blocks exchanged their places: the paper's marking is the same, the colours in its places are not."""


class NotEnabled(ExecutionError):
    """What the camera sees just before a step is not a marking the step fires from (the world changed
    since the last look): the step is not begun; ``seen`` is that marking."""

    def __init__(self, message: str, seen: dict[str, int]):
        super().__init__(message)
        self.seen = seen


FAULTS = ("drop", "knock", "undo", "swap")


def parse_faults(items: list[str] | None, seed: int | None = None, steps: int = 3) -> list[tuple[str, int]]:
    """``["drop@2", "undo@1"]`` -> [("drop", 2), ("undo", 1)]; ``random`` draws one kind at one step (of
    ``steps``) with ``seed``. A clear ValueError for anything else."""
    out = []
    for item in items or []:
        if item == "random":
            import random

            rng = random.Random(seed)
            out.append((rng.choice(FAULTS), rng.randint(1, max(1, steps))))
            continue
        kind, _, step = item.partition("@")
        if kind not in FAULTS or not step.isdigit() or int(step) < 1:
            raise ValueError(f"--fault {item!r}: KIND@STEP with KIND one of {', '.join(FAULTS)} and STEP 1, 2, ... "
                             f"(or 'random' with --seed)")
        out.append((kind, int(step)))
    return out


@dataclass
class Seen:
    """A block the robot's camera sees, and where it is in the world (metres)."""

    block: Block
    world: np.ndarray


class SimRobot:
    """Options: ``model_dir`` (the model to execute with), ``planner`` (the default planner), ``vision`` (the one
    that learned the model), ``motion`` (likewise), ``max_replans`` (3)."""

    def __init__(self, options: dict[str, Any] | None = None):
        o = dict(options or {})
        self.options = o
        self.stages = o.get("stages")  # injected by the core: builds the vision, motion and planner it uses
        self.model_dir = Path(o["model_dir"]) if o.get("model_dir") else None
        self.planner_name = o.get("planner")  # default: the installed default planner
        self.vision_name = o.get("vision")
        self.motion_name = o.get("motion")
        self.max_replans = int(o.get("max_replans", 3))
        self.world: World | None = None
        self.arm: SimArm | None = None
        self.frames: list[np.ndarray] = []
        self.faults: list[tuple[str, int]] = []  # (kind, step): what the simulated world does to the plan
        self.fault_log: list[dict[str, Any]] = []
        self.steps_done = 0
        self.outside: list[Seen] | None = None  # what the camera saw when a block was in no place of the net
        self._net = None
        self._model_net = None  # the model's own net (``_net`` is a scene's, when the model is grounded)
        self._grounding: Any = None  # the scene's grounding (a lifted model), else None
        self._goal_blocks: list[Block] = []  # the goal picture's blocks, as grounded
        self._view = ""  # the camera: "" the demonstrations', "wide" for grounded scenes
        self._seen: tuple[dict[str, int], dict[str, str]] | None = None  # the marking and whose block is in
        # which place, at the last look after a step (a paper net's places do not tell blocks apart)
        self._exchanged = ""  # why the blocks are known to be exchanged (observe() says so, until grounded)
        self._spare_scenes: list[Any] = []  # pictures whose table positions a grounding keeps as spots
        self._lenses: list[World] = []
        self._vision = None
        self._motion = None

    # ------------------------------------------------------------ the model
    def _load(self, model_dir: Path) -> None:
        if self._model_net is not None and self.model_dir == model_dir:
            return
        self.model_dir = Path(model_dir)
        pm = self._stages()
        self._net = self._model_net = load_net(self.model_dir)
        vision = pm.for_model("vision", self.model_dir, self.vision_name)
        motion = pm.for_model("motion", self.model_dir, self.motion_name)
        self._vision = pm.create("vision", vision, {"model_dir": str(self.model_dir), "learn": False})
        self._motion = pm.create("motion", motion, {"model_dir": str(self.model_dir)})

    def _stages(self) -> Any:
        if self.stages is None:
            raise ExecutionError("the simulator robot needs the core's stage factory (options['stages']): build it "
                                 "with demonet.plugins.manager().create('robot', 'dmcontrol', ...)")
        return self.stages

    # ---------------------------------------------------------- demonstrate
    def demonstrate(self, scenario: str, out: str | Path, size: str | None = None,
                    conditions: Any = None) -> dict[str, Path]:
        """Film a scenario; ``conditions``: a :class:`demonet.conditions.Conditions` (webcam-like video)."""
        from .demonstrator import demonstrate
        from demonet.scenario import load_scenario, parse_size

        width, height = parse_size(size) if size else (None, None)
        return demonstrate(load_scenario(scenario), Path(out), width, height, conditions=conditions)

    # ------------------------------------------------------------- the world
    def setup_world(self, layout: dict[str, np.ndarray], record: bool = True) -> None:
        size = {"width": 640, "height": 480} if self._view == "wide" else {}  # the wide lens: blocks as many pixels
        self.world = World(WorldOptions(blocks=list(layout), with_hand=False, view=self._view, **size))
        for colour, pos in layout.items():
            self.world.set_block(colour, pos)
        self.world.physics.forward()
        self.world.step(300)
        self.frames = []
        self.arm = SimArm(self.world, record=self._record if record else None)

    def _record(self) -> None:
        # the video at 320x240 whatever the camera looks with (the wide lens looks at 640x480: 4x the pixels)
        self.frames.append(np.ascontiguousarray(self.world.render(320, 240)[:, :, ::-1]))

    def look(self) -> list[Seen]:
        """What the camera and the vision stage see now: every block with its world position."""
        img = np.ascontiguousarray(self.world.render()[:, :, ::-1])
        seen = []
        for b in self._vision.blocks_in_image(img):
            # the bottom edge of the front face is what occlusion leaves alone: unproject it on the
            # front face's plane (the blocks' depth is fixed, as in the paper) and go up half a block
            base = self.world.unproject(*b.base_pixel, plane_y=-BLOCK / 2)
            seen.append(Seen(b, base + np.array([0.0, BLOCK / 2, BLOCK / 2])))
        return seen

    def marking(self, blocks: list[Seen]) -> dict[str, int]:
        if self._grounding is not None:
            return self._grounded_marking(blocks)
        out: Counter[str] = Counter()
        for s in blocks:
            p = self._place_of(s.block.state)
            if p is None:
                self.outside = blocks
                if s.block.state is None:
                    raise OutsideNet(f"the {s.block.colour} block is held, or not at rest")
                raise OutsideNet(f"the {s.block.colour} block lies at {s.block.state.describe()}, which no "
                                 f"demonstration showed")
            x = self._vision.location_x(s.block.state.location)
            if not self._in_place(s):  # the geometry the steps use disagrees with the vision's label
                self.outside = blocks
                raise OutsideNet(f"the {s.block.colour} block lies {abs(s.world[0] / BLOCK - x):.1f} blocks from "
                                 f"{s.block.state.location}, where no demonstration left one")
            out[p] += 1
        return dict(out)

    def _identity(self, blocks: list[Seen]) -> dict[str, str]:
        """Which block (by colour) the camera sees in which place of the net."""
        return {_name(s.block.colour): self._place_of(s.block.state) or "" for s in blocks}

    def _seen_now(self) -> dict[str, int]:
        """The marking the camera sees now, remembered with whose block is in which place: what a paper net's
        next step goes on from (see the exchange check in :meth:`_carry_out`)."""
        blocks = self.look()
        marking = self.marking(blocks)
        self._seen = (dict(marking), self._identity(blocks)) if self._grounding is None else None
        return marking

    def _in_place(self, s: Seen) -> bool:
        """The block is in the place its state names: one of the net's, and (where the vision knows the
        location's position) within 0.85 block of it, as the camera puts it."""
        if self._place_of(s.block.state) is None:
            return False
        x = self._vision.location_x(s.block.state.location)
        return x is None or bool(abs(s.world[0] / BLOCK - x) <= 0.85)

    # ------------------------------------------------------ grounded scenes
    def _grounded_marking(self, blocks: list[Seen]) -> dict[str, int]:
        """The marking of a grounded net: who rests on whom, and at which spot, from where the camera puts
        the blocks (their world positions: the geometry the steps use)."""
        from demonet.lifted import GroundingError, scene_from_positions

        try:
            return self._grounding.marking_of_scene(scene_from_positions(_positions(blocks), "camera's view"),
                                                    "camera's view")
        except GroundingError as exc:
            self.outside = blocks
            raise OutsideNet(str(exc)) from None

    def _measured(self, image: Any, camera: World) -> tuple[list[Block], dict[str, np.ndarray]]:
        """A picture's blocks with their positions measured through ``camera``'s geometry (block widths,
        x across and height up, as :class:`demonet.Block` has them), and the layout that matches it."""
        import dataclasses

        from demonet.lifted import scene_from_positions
        from demonet.sources import read_image

        img = read_image(image) if isinstance(image, (str, Path)) else image
        h, w = img.shape[:2]
        found = []
        for b in self._vision.blocks_in_image(img):
            base = camera.unproject(*b.base_pixel, plane_y=-BLOCK / 2, width=w, height=h) + \
                np.array([0.0, BLOCK / 2, BLOCK / 2])
            found.append(dataclasses.replace(b, colour=_name(b.colour),
                                             position=(float(base[0]) / BLOCK, float(base[2]) / BLOCK)))
        for b in found:
            if b.colour not in COLOURS:
                raise ExecutionError(f"the picture shows a {b.colour} block; the simulator has {', '.join(COLOURS)}")
        scene = scene_from_positions([(b.colour, b.position[0], b.position[1]) for b in found])
        base_x = {}
        for name in sorted(scene, key=lambda n: scene[n].level):  # a column stands on its bottom block's x
            sb = scene[name]  # (a block across two, midway between theirs)
            base_x[name] = float(np.mean([base_x[u] for u in sb.supports])) if sb.on else sb.x
        layout = {n: np.array([base_x[n] * BLOCK, 0.0, BLOCK / 2 + sb.level * BLOCK + 0.0005])
                  for n, sb in scene.items()}
        return found, layout

    def _picture(self, image: Any) -> tuple[list[Block], dict[str, np.ndarray]]:
        """:meth:`_measured` through the lens that took the picture (the scenes' wide one, or the
        demonstrations'): the one whose geometry puts the lowest block on the table, half a block up."""
        if not self._lenses:
            self._lenses = [World(WorldOptions(blocks=[], with_arm=False, with_hand=False, view=v))
                            for v in ("wide", "")]
        found = [self._measured(image, c) for c in self._lenses]
        return min(found, key=lambda f: abs(min(b.position[1] for b in f[0]) - 0.5) if f[0] else 0.0)

    def _ground(self, initial: Any, final: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]] | None:
        """For a model whose learner grounds it (``lifted``): the scene's net from the two pictures, seen by
        the wide camera; returns the start and goal layouts, or None for a model whose net serves as it is."""
        stages = self._stages()
        learner = stages.create("learner", stages.for_model("learner", self.model_dir), {"model_dir": str(self.model_dir)})
        if not callable(getattr(learner, "ground", None)):
            self._grounding, self._view = None, ""
            return None
        self._view = "wide"
        start, start_layout = self._picture(initial)
        goal, goal_layout = self._picture(final)
        self._grounding = learner.ground(start, goal)
        self._goal_blocks = goal
        self._net = self._grounding.net
        return start_layout, goal_layout

    def _reground(self, schemas: dict[str, Any] | None = None) -> None:
        """The scene's net again (``schemas``: the lifted model's, as grounded before), from the blocks where
        the camera sees them now and the goal picture's."""
        from demonet.lifted import ground, scene_from_positions, scene_of

        now = scene_from_positions(_positions(self.look()), "camera's view")
        self._grounding = ground(schemas if schemas is not None else self._grounding.schemas, now,
                                 scene_of(self._goal_blocks, "goal picture"), also=self._spare_scenes)
        self._net = self._grounding.net

    def _ground_exchanged(self, initial: Any, final: Any) -> None:
        """Blocks exchanged under a paper net, which cannot tell them apart: the moves its transitions show
        (:func:`demonet.lifted.schemas_of`, as the ``lifted`` learner reads them), grounded for the blocks
        where the camera sees them now, the goal picture's and the start picture's spots."""
        from demonet.lifted import GroundingError, schemas_of, scene_of

        schemas = schemas_of(self._model_net)
        if not schemas:
            raise GroundingError("the net shows none of the moves a grounding needs (shift, stack, unstack, "
                                 "restack, bridge)")
        self._goal_blocks = self._picture(final)[0]
        self._spare_scenes = [scene_of(self._picture(initial)[0], "start picture")]
        self._exchanged = ""
        self._reground(schemas)

    def _place_of(self, state: m.State | None) -> str | None:
        if state is None:
            return None
        place = self._net.find_place(state)
        return place.id if place is not None else None

    # ------------------------------------------------------------------ step
    def execute_step(self, step: PlanStep) -> StepResult:
        if self.model_dir is None and step.model_dir:
            self._load(Path(step.model_dir))
        if self._net is None:
            return StepResult(False, "the robot has no model loaded")
        t = self._net.transitions.get(step.transition)
        if t is None:
            return StepResult(False, f"refused: transition {step.transition} is not in the model "
                                     f"{self.model_dir} (it has {', '.join(self._net.transitions)})")
        if self.world is None:
            return StepResult(False, "the simulator has no world set up (imitate sets it up from a picture)")
        step_no = self.steps_done + 1
        self._begun = False
        try:
            self._fault("swap", step_no, t)
            self._carry_out(t, drop=("drop", step_no) in self.faults)
            self.steps_done = step_no
            self._fault("knock", step_no, t)
            self._fault("undo", step_no, t)
            seen = self._seen_now()
        except NotEnabled as exc:  # not begun: the executor re-plans from what is seen
            return StepResult(False, str(exc), observed_marking=exc.seen)
        except OutsideNet as exc:
            return StepResult(True, f"{t.id} carried out; then {exc}")  # the executor's look says the rest
        except ExecutionError as exc:
            if self._begun:  # a step the arm began counts (STEP of --fault counts the steps begun)
                self.steps_done = step_no
            return StepResult(False, str(exc))
        return StepResult(True, f"{t.id} done", observed_marking=seen)

    # ---------------------------------------------------------------- faults
    def _fault(self, kind: str, step_no: int, t: Any) -> None:
        """The simulated world going wrong at this step (``--fault KIND@STEP``): ``swap`` before it, a person
        exchanging two blocks; ``knock`` after it, a hand pushing the block just placed off its support (or
        aside, if it went to the table); ``undo`` after it, a person putting the moved block back where it
        came from. (``drop``: the magnet lets go mid-carry, in :meth:`_carry_out`.)"""
        if (kind, step_no) not in self.faults or self.world is None or \
                any((f["kind"], f["step"]) == (kind, step_no) for f in self.fault_log):  # each happens once
            return
        w = self.world
        colours = list(w.blocks)
        entry: dict[str, Any] = {"kind": kind, "step": step_no, "transition": t.id}
        if kind == "swap":
            if len(colours) < 2:
                return
            a, b = colours[0], colours[1]
            pa, pb = w.block_pos(a), w.block_pos(b)
            w.set_block(a, np.array([pb[0], pb[1], pb[2] + 0.0005]))
            w.set_block(b, np.array([pa[0], pa[1], pa[2] + 0.0005]))
            entry["what"] = f"the {a} and {b} blocks exchanged"
        else:
            moved = self._last_moved
            if moved is None:
                return
            pos = w.block_pos(moved)
            if kind == "knock":  # onto the table beside it, away from the nearest block beside it (not one
                # it rests on): 1.6 blocks, else 2.6, 3.6, else the other way, the first spot that is free
                x0 = float(pos[0]) / BLOCK
                at = {c: (float(w.block_pos(c)[0]) / BLOCK, float(w.block_pos(c)[2])) for c in colours if c != moved}
                others = [x for x, _ in at.values()]
                beside = [x for x, z in at.values() if not (abs(x - x0) < 1.0 and z < pos[2] - BLOCK / 2)]
                away = 1.0 if not beside or min(beside, key=lambda o: abs(o - x0)) <= x0 else -1.0
                dx = next((d for d in (away * k for k in (1.6, 2.6, 3.6, -1.6, -2.6, -3.6))
                           if abs(x0 + d) <= KNOCK_SPAN and all(abs(x0 + d - o) >= 1.2 for o in others)), away * 1.6)
                w.set_block(moved, np.array([(x0 + dx) * BLOCK, 0.0, BLOCK / 2 + 0.0005]))
                entry["what"] = f"the {moved} block pushed off, to the table {abs(dx):.1f} blocks " \
                                f"{'right' if dx > 0 else 'left'}"
            else:
                start = self._last_start
                w.set_block(moved, np.array([start[0], 0.0, start[2] + 0.0005]))
                entry["what"] = f"the {moved} block put back where it came from"
        w.physics.forward()
        self.arm.settle(0.8)
        self.fault_log.append(entry)

    def _situation(self, out: Path, problem: str, expected: dict[str, int], final: Any) -> dict[str, Any]:
        """What the camera sees, written for the person asked to demonstrate a way out of it: every block
        (colour, state, place, world position, where the simulator really has it, and ``in_place``: whether
        the robot takes it to be in that place, by the camera's geometry), the marking the plan
        needed there (``expected``) and the meaning of those places (location, relation, x in blocks)."""
        import cv2

        blocks = []
        for s in self.outside or []:
            colour = "".join(c for c in s.block.colour if c.isalpha())
            truth = self.world.block_pos(colour) if colour in self.world.blocks else s.world
            blocks.append({"colour": colour, "state": s.block.state.describe() if s.block.state else None,
                           "place": self._place_of(s.block.state), "world_m": [round(float(v), 4) for v in s.world],
                           "truth_m": [round(float(v), 4) for v in truth],
                           "x_blocks": round(float(truth[0]) / BLOCK, 3), "in_place": self._in_place(s)})
        places = {}
        for pid in set(expected) | {b["place"] for b in blocks if b["place"]}:
            p = self._net.places[pid]
            places[pid] = {"location": p.location, "relation": p.relation,
                           "x": self._vision.location_x(p.location)}
        doc = {"problem": problem, "blocks": blocks, "model": str(self.model_dir), "expected_marking": expected,
               "places": places, "final": str(final)}
        (out / "situation.json").write_text(json.dumps(doc, indent=1))
        cv2.imwrite(str(out / "situation.png"), np.ascontiguousarray(self.world.render()[:, :, ::-1]))
        return doc

    def truth(self, goal: dict[str, np.ndarray]) -> tuple[bool, dict[str, Any]]:
        """The simulator's ground truth against a goal configuration: every block within a quarter block of
        where the goal picture has it, and level (a face within 10 degrees of flat: the blocks are cubes, so one
        that tumbled onto another face and was set down again is level)."""
        report = {}
        ok = True
        for colour, want in goal.items():
            have = self.world.block_pos(colour)
            q = self.world.block_quat(colour)
            w, x, y, z = (float(v) for v in q)  # a cube is level on any of its faces: the axis nearest upright
            up = max(abs(2 * (x * z - w * y)), abs(2 * (y * z + w * x)), abs(1 - 2 * (x * x + y * y)))
            tilt = float(np.degrees(np.arccos(min(1.0, up))))
            err = float(np.linalg.norm((have - want)[[0, 2]]))
            good = err <= BLOCK / 4 and tilt < 10.0
            ok &= good
            report[colour] = {"error_blocks": round(err / BLOCK, 3), "tilt_deg": round(tilt, 1), "ok": good}
        return ok, report

    _begun = False  # the arm has begun the step in hand (errors before it leave the step not begun)
    _last_moved: str | None = None
    _last_start: np.ndarray | None = None

    def _carry_out(self, t: Any, drop: bool = False) -> None:
        blocks = self.look()
        outside = self.outside
        try:  # a robot looks before it reaches: a step whose blocks are no longer where it needs them waits
            now = self.marking(blocks)
        except OutsideNet:  # a block in no place: the step may still be carried out (the look after says)
            now, self.outside = None, outside
        if now is not None and any(now.get(p, 0) < n for p, n in t.inputs.items()):
            raise NotEnabled(f"{t.id} not begun: the camera sees {now}, which it does not fire from", now)
        if now is not None and self._seen is not None and now == self._seen[0] and self._grounding is None:
            was, ident = self._seen[1], self._identity(blocks)
            moved = sorted(c for c in ident if c in was and ident[c] != was[c])
            if moved:  # the same marking, other blocks in its places: someone exchanged them
                self.outside = blocks
                self._exchanged = (f"{t.id} not begun: the {' and '.join(moved)} blocks exchanged places since the "
                                   "last look (the net's places do not tell blocks apart)")
                raise Exchanged(self._exchanged)
        if t.moved is None:
            raise ExecutionError(f"{t.id} does not say which block it moves (a net from PNML without demonet's "
                                 "tool data?)")
        src_place, dst_place = t.moved
        src = self._net.places[src_place]
        dst = self._net.places[dst_place]
        if self._grounding is not None:  # a scene's net: the place names the block
            block = next((b for b in blocks if _name(b.block.colour) == src.block), None)
        else:
            block = next((b for b in blocks if self._place_of(b.block.state) == src_place), None)
        if block is None:
            raise ExecutionError(f"no block is in {src_place} ({src.meaning}) for {t.id}")
        start = np.array(block.world)
        start[2] = max(start[2], BLOCK / 2)
        goal = self._grounded_goal(dst, block, blocks) if self._grounding is not None else \
            self._goal(dst, block, blocks, start)
        colour = "".join(c for c in block.block.colour if c.isalpha())
        if colour in self.world.blocks:
            self._last_moved, self._last_start = colour, self.world.block_pos(colour)
        g0, g1 = grasp_point(start), grasp_point(goal)
        # the learned motion carries the block from just above where it was to just above where it goes:
        # lifted clear first and set down last, so that it never drags across what it stood on
        lift = lift0 = lift1 = np.array([0.0, 0.0, LIFT])
        high = SAFE_Z
        if self._grounding is not None:  # a scene's tall towers: carried above every block on the way
            high = min(CEILING, max(SAFE_Z, max(float(b.world[2]) for b in blocks) + BLOCK / 2 + 0.04))
            lo, hi = sorted((float(start[0]), float(goal[0])))
            tops = [float(b.world[2]) + BLOCK / 2 for b in blocks
                    if b is not block and lo - BLOCK <= b.world[0] <= hi + BLOCK]
            clear = max(tops, default=0.0) + 0.4 * BLOCK + (g0[2] - start[2]) + BLOCK / 2  # the grasp height
            clear = min(clear, CEILING)
            lift0 = np.array([0.0, 0.0, max(LIFT, clear - g0[2])])
            lift1 = np.array([0.0, 0.0, max(LIFT, clear - g1[2])])
        short = t.is_self_loop or np.linalg.norm(g1 - g0) < 0.3 * BLOCK  # a tap needs fewer waypoints
        path = self._motion.generate(t.kind, g0 + lift0, g1 + lift1, samples=40 if short else 80)
        if self._grounding is not None:  # a motion stretched across a scene arcs as much higher as it is
            path[:, 2] = np.minimum(path[:, 2], CEILING)  # longer: no higher than the arm reaches
        arm = self.arm
        self._begun = True
        arm.approach(g0 + np.array([0, 0, 0.05]), 1.4, high=high)
        if not arm.descend_until_contact(g0, extra=0.015, seconds=0.5):
            raise ExecutionError(f"the hand found no block at {np.round(start, 3).tolist()} for {t.id}")
        arm.magnet(True)
        arm.move_to(g0 + lift0, *_vertical(lift0))
        if drop:  # the block slips from the magnet half way, and lands where physics puts it
            half = len(path) // 2
            arm.follow(path[:half], 0.9)
            arm.magnet(False)
            self.fault_log.append({"kind": "drop", "step": self.steps_done + 1, "transition": t.id,
                                   "what": f"the {colour} block slipped from the magnet mid-carry"})
            arm.follow(path[half:], 0.9)
            arm.settle(0.8)
            arm.home(1.0)
            return
        arm.follow(path, 1.8)
        if lift1[2] > lift[2]:  # set down from above
            arm.move_to(g1 + lift, *_vertical(lift1))
        # press the block onto its support so that it stands flat before the magnet lets go
        arm.move_to(g1 + np.array([0, 0, -0.004]), 0.35, samples=12)
        arm.settle(0.2)
        arm.magnet(False)
        up = 0.05 if high <= SAFE_Z else max(0.02, min(0.05, CEILING - float(arm.tip()[2])))
        arm.move_to(arm.tip() + np.array([0, 0, up]), 0.4)
        arm.home(1.0, high=min(CEILING, max(high, float(goal[2]) + BLOCK / 2 + 0.04)) if high > SAFE_Z else SAFE_Z)
        arm.settle(0.5)

    def _goal(self, dst: Any, moved: Seen, blocks: list[Seen], start: np.ndarray) -> np.ndarray:
        x = self._vision.location_x(dst.location)
        if x is None:
            raise ExecutionError(f"the vision model does not know where location {dst.location!r} is")
        gx = x * BLOCK
        if dst.relation == "none" and dst.location == self._location_of(moved):
            return start + np.array([0.15 * BLOCK, 0, 0])  # a tap: a nudge that keeps the state
        others = [b for b in blocks if b is not moved]
        supports = [b for b in others if abs(b.world[0] - gx) < 0.85 * BLOCK]
        if dst.relation in ("below", "both"):
            if not supports:
                raise ExecutionError(f"{dst.id} ({dst.meaning}) puts the block on something, but nothing is "
                                     f"at {dst.location}")
            top = max(b.world[2] for b in supports)
            level = [b for b in supports if b.world[2] > top - BLOCK / 2]
            gx = float(np.mean([b.world[0] for b in level]))
            return np.array([gx, 0.0, top + BLOCK])
        if supports:
            raise ExecutionError(f"{dst.id} ({dst.meaning}) is on the table, but a block is already there")
        return np.array([gx, 0.0, BLOCK / 2])

    def _grounded_goal(self, dst: Any, moved: Seen, blocks: list[Seen]) -> np.ndarray:
        """Where a grounded place puts the block: on top of its support block, across both of a bridge's
        (midway, on the higher), or at its table spot."""
        if "+" in dst.support:
            under = [b for b in blocks if _name(b.block.colour) in dst.support.split("+")]
            if len(under) != 2:
                raise ExecutionError(f"{dst.id} ({dst.meaning}): the camera sees no {dst.support.replace('+', ' and ')}")
            return np.array([float(np.mean([b.world[0] for b in under])), 0.0, max(b.world[2] for b in under) + BLOCK])
        if dst.support:
            under = next((b for b in blocks if _name(b.block.colour) == dst.support), None)
            if under is None:
                raise ExecutionError(f"{dst.id} ({dst.meaning}): the camera sees no {dst.support} block")
            # over the column's bottom block, not the top one: a tower's small errors do not add up
            column = [b for b in blocks if b is not moved and abs(b.world[0] - under.world[0]) < 0.5 * BLOCK
                      and b.world[2] <= under.world[2] + 0.01]
            bottom = min(column, key=lambda b: b.world[2])
            x = float(bottom.world[0]) if abs(bottom.world[0] - under.world[0]) < 0.3 * BLOCK else float(under.world[0])
            return np.array([x, 0.0, under.world[2] + BLOCK])
        gx = float(dst.x) * BLOCK
        if any(abs(b.world[0] - gx) < 0.85 * BLOCK for b in blocks if b is not moved):
            raise ExecutionError(f"{dst.id} ({dst.meaning}) is on the table, but a block is already there")
        return np.array([gx, 0.0, BLOCK / 2])

    @staticmethod
    def _location_of(seen: Seen) -> str | None:
        return seen.block.state.location if seen.block.state is not None else None

    def observe(self) -> dict[str, int]:
        """The marking the camera sees now, through the vision stage (the core executor asks after each step)."""
        if self.world is None:
            raise ExecutionError("the simulator has no world set up (imitate sets it up from a picture)")
        if self._exchanged:
            raise OutsideNet(self._exchanged)
        return self._seen_now()

    # --------------------------------------------------------------- imitate
    def layout_from_picture(self, image: Any) -> dict[str, np.ndarray]:
        """A start layout that matches a picture: the blocks' colours, positions and stacking, as seen."""
        blocks = sorted(self._vision.blocks_in_image(image), key=lambda b: b.position[1] if b.position else 0.0)
        layout: dict[str, np.ndarray] = {}
        for b in blocks:
            colour = "".join(c for c in b.colour if c.isalpha())
            if colour not in COLOURS:
                raise ExecutionError(f"the picture shows a {b.colour} block; the simulator has "
                                     f"{', '.join(COLOURS)}")
            if b.position is None:
                raise ExecutionError(f"the vision gives no position for the {b.colour} block of the picture")
            x = b.position[0] * BLOCK
            level = max(0, int(round(b.position[1] - 0.5)))
            below = [p for p in layout.values() if abs(p[0] - x) < 0.85 * BLOCK]
            z = (max(p[2] for p in below) + BLOCK) if (level and below) else BLOCK / 2
            layout[colour] = np.array([x, 0.0, z + 0.0005])
        return layout

    def imitate(self, model_dir: str | Path, initial: str | Path, final: str | Path, out: str | Path,
                scenario: str | None = None, faults: list[str] | None = None,
                seed: int | None = None, resume: dict[str, Any] | None = None) -> dict[str, Any]:
        """Plan from the pictures and carry the plan out; ``faults``: ``KIND@STEP`` items (or ``random`` with
        ``seed``) the simulated world does to it. The result has ``success`` (the camera sees the goal
        marking) and ``truth_success`` (the simulator's ground truth: every block within a quarter block of
        the goal picture's layout, and level); a block left in a state no demonstration showed ends it with
        ``situation`` (and situation.json / situation.png in ``out``)."""
        from demonet.pipeline import marking_of

        self._load(Path(model_dir))
        self._net = self._model_net
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self._grounding = None  # a model's own net unless it grounds (a swap's grounding is not kept)
        grounded = self._ground(initial, final) if resume is None else None
        if grounded is not None:  # a lifted model: the scene's net; the layouts through the wide camera
            layout, goal_layout = grounded
            if scenario:
                from demonet.scenario import load_scenario

                sc = load_scenario(scenario)
                layout = {b: np.array(p) + np.array([0.0, 0.0, 0.0005]) for b, p in sc.positions.items()} or layout
        elif resume is not None:  # go on from a situation: the blocks where the simulator had them
            layout = {b["colour"]: np.array(b["truth_m"]) + np.array([0.0, 0.0, 0.0005]) for b in resume["blocks"]}
        elif scenario:
            from .demonstrator import Demonstrator
            from demonet.scenario import load_scenario

            demo = Demonstrator(load_scenario(scenario))
            demo.place_initial()
            layout = demo.world.block_positions()
        else:
            from demonet.sources import read_image

            layout = self.layout_from_picture(read_image(initial))
        if grounded is not None:
            goal = self._grounding.final
        else:
            goal = marking_of(self._net, self._vision, str(final), "final")
            from demonet.sources import read_image

            goal_layout = self.layout_from_picture(read_image(final))
        self.faults = parse_faults(faults, seed, steps=max(1, len(self._net.transitions)))
        self.fault_log, self.steps_done, self.outside = [], 0, None
        self._seen, self._exchanged, self._spare_scenes = None, "", []
        self.setup_world(layout)
        self._record()
        try:
            start = self._seen_now()
        except OutsideNet as exc:  # already outside the net (a correction that put one block of two back):
            self.outside = self.look()  # a situation to correct before any step
            expected = dict(resume["expected_marking"]) if resume is not None else \
                self._grounding.initial if grounded is not None else \
                marking_of(self._net, self._vision, str(initial), "initial")
            result = {"model": str(model_dir), "planner": self.planner_name, "plan": [], "steps": [],
                      "replans": 0, "success": False, "problem": str(exc), "final_marking_wanted": goal}
            if grounded is None:
                result["situation"] = self._situation(out, str(exc), expected, final)
            return self._conclude(result, goal_layout, out)
        want_start = start if resume is not None else self._grounding.initial if grounded is not None else \
            marking_of(self._net, self._vision, str(initial), "initial")
        stages = self._stages()
        planner = stages.create("planner", self.planner_name or (stages.scene_planner() if grounded is not None
                                                                  else stages.default("planner")))
        reply = planner.plan(self._net, start, goal, Budget(max_seconds=30))
        stages.notify("demonet_plan_ready", "dmcontrol", reply=reply)
        from demonet.executor import Executor

        ex = Executor(self, self._net, planner, model_dir=str(self.model_dir), max_replans=self.max_replans,
                      name="dmcontrol", on_event=lambda event: stages.notify("demonet_step_done", "dmcontrol",
                                                                          event=event))
        plan = ex.choose(reply, start)  # the planner's, unless another shortest order keeps the table's spots
        result = {"model": str(model_dir), "planner": self.planner_name, "initial_marking_seen": start,
                  "initial_marking_of_picture": want_start, "final_marking_wanted": goal, "plan": plan}
        result.update(ex.run(plan, goal).to_json())
        regrounded = 0
        exchanged = grounded is None and bool(self._exchanged)  # under a paper net: blocks exchanged places
        if exchanged:
            result["exchanged"] = self._exchanged
        while (grounded is not None or exchanged) and self.outside is not None and regrounded < self.max_replans:
            # a lifted model knows no absolute positions: a block somewhere new is a new spot of the scene,
            # not a state no demonstration showed. Ground again from what the camera sees now, and go on.
            # Blocks exchanged under a paper net: its moves grounded for the blocks as they are, likewise.
            regrounded += 1
            self.outside = None
            try:
                if exchanged and self._grounding is None:
                    self._ground_exchanged(initial, final)
                    if not self.planner_name:  # a scene's net: the scenes' planner, not the paper's dfs-tree
                        planner = stages.create("planner", stages.scene_planner())
                else:
                    self._reground()
                reply = planner.plan(self._net, self._grounding.initial, self._grounding.final,
                                     Budget(max_seconds=30))
            except Exception as exc:  # noqa: BLE001 - nothing to do from here: the result says why
                result["problem"] = f"grounded again from the camera's view: {exc}"
                break
            goal = self._grounding.final
            ex = Executor(self, self._net, planner, model_dir=str(self.model_dir), max_replans=self.max_replans,
                          name="dmcontrol", on_event=lambda event: stages.notify("demonet_step_done", "dmcontrol",
                                                                              event=event))
            again = ex.run(reply.plan, goal).to_json()
            result["steps"] = result["steps"] + [{"regrounded": list(self._grounding.spots.values()),
                                                  "plan": reply.plan}] + again["steps"]
            result.update({k: v for k, v in again.items() if k != "steps"})
            result["replans"] = int(result.get("replans", 0)) + 1
        if regrounded:
            result["regrounded"] = regrounded
        stuck = str(result.get("problem", "")).startswith("no plan from")  # in places of the net, but no
        # demonstration shows a way out (a grounded net has no situation to correct: it grounds again)
        if grounded is None and not exchanged and not result["success"] and (self.outside is not None or stuck):
            if self.outside is None:
                self.outside = self.look()
            expected = next((st["marking_expected"] for st in reversed(result["steps"]) if "marking_expected" in st),
                            goal)
            result["situation"] = self._situation(out, result["problem"], expected, final)
        return self._conclude(result, goal_layout, out)

    def _conclude(self, result: dict[str, Any], goal_layout: dict[str, np.ndarray], out: Path) -> dict[str, Any]:
        """The ground truth, the faults, the film; result.json."""
        import cv2

        truth, report = self.truth(goal_layout)
        result.update({"truth_success": truth, "truth": report, "faults": self.fault_log,
                       "faults_asked": [f"{k}@{n}" for k, n in self.faults], "corrections": 0})
        video = out / "imitation.mp4"
        if self.frames:
            h, w = self.frames[0].shape[:2]
            writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
            for f in self.frames:
                writer.write(f)
            writer.release()
            cv2.imwrite(str(out / "imitation-final.png"), self.frames[-1])
        result["video"] = str(video)
        result["ik_max_error_m"] = round(self.arm.max_error, 5)
        (out / "result.json").write_text(json.dumps(result, indent=1))
        return result

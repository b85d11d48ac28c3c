"""The executor (robot implementation ``dmcontrol``): carries a plan out with the NAO-style arm.

One step: look with the camera; find the block
in the moved block's input state; work out the goal from the output state's meaning
(the location's position, on top of which blocks); have the motion stage generate
the transition's exemplar motion from here to there; approach, magnet on, follow,
magnet off, home; look again (``observe``). The loop over a plan (compare the marking seen with
the one expected, plan again from what is seen) is the core's executor (demonet.executor), the
same for every robot, and so is imitation from pictures (demonet.usecases.imitate): this robot provides
its capabilities to it — a simulated World (demonstrate, set up, faults, the ground truth), Looks (what
its camera measures), Scenes (a scene's grounded net) and Films.
Everything the executor knows of the world comes through the camera and the vision
stage, never from the simulator's state.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demonet import Block, PlanStep, StepResult
from demonet import messages as m
from demonet.interfaces import OutsideNet as SeesNoMarking
from demonet.modelio import load_net

from .arm import REACH_TOL, SAFE_Z, TURN_OK, OutOfReach, SimArm, climb, grasp_point
from demonet_kit.faults import Fault, cut, parse_faults
from .parts import BLOCK, COLOURS
from .world import World, WorldOptions
from demonet_kit.scene import follow_plan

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


CEILING = 0.345  # m: the highest the pad reaches all across the table (at x = ±0.2 m, measured); a tall
# tower's crossings and lifts stop there

AIMED = 0.25  # block widths: a block a step set down on the table lies within this of where the step aimed, or
# it is in no place (a drop short of it, say): the ground truth's quarter block. A block the arm set down right
# but read farther off by the camera is grounded again and moved the little way (a step more, not a failure)
BESIDE = 1.6  # block widths: a block set down this near another's centre (beside it, not on it) is turned as
# little as the rail lets it be on the way (SimArm.stances): a turned cube reaches a fifth of a block farther
SPACING = 1.3  # block widths: a grounded table spot beside a block is moved away from it (its foot, as the
CLEAR = 1.15  # camera sees it): by what it takes to leave CLEAR between their centres (up to SHIFT_MAX) or, where
SHIFT_MAX = 0.2  # that is less and the block beside it is one this arm set down turned, toward SPACING by up to
PREFER_MAX = 0.1  # PREFER_MAX (so that a block set down there is within a precise grounding's 0.2 block of its
# spot); never nearer than CLEAR to a block beyond it, and left where it is when CLEAR cannot be had. The camera
# does not see how a block is turned, but the arm knows how it set one down: a neighbour set down as the arm
# usually turns a block (no stance: up to 20 degrees, 0.64 block from its centre to its side) beside one set
# down with a stance (under 12 degrees: 0.59), taken 0.05 block off its centre by the camera's error at the
# grasp, meet at 1.28; two set down square (6 degrees or less, or with a stance) at 1.15
STANCES_TRIED = 6  # the best stances whose way there and home is tried before the torso stands as it usually does
LIFT = 0.012  # how far a block is lifted clear before the learned motion, and set down after it


class ExecutionError(RuntimeError):
    pass


class OutsideNet(ExecutionError, SeesNoMarking):
    """The camera sees a block in a state no demonstration showed (no place of the net)."""


class Exchanged(ExecutionError):
    """Blocks exchanged their places: the paper's marking is the same, the colours in its places are not."""


class Unreachable(ExecutionError):
    """A step the arm cannot reach, found before it moves."""


class NotEnabled(ExecutionError):
    """What the camera sees just before a step is not a marking the step fires from (the world changed
    since the last look): the step is not begun; ``seen`` is that marking."""

    def __init__(self, message: str, seen: dict[str, int]):
        super().__init__(message)
        self.seen = seen


@dataclass
class Seen:
    """A block the robot's camera sees, and where it is in the world (metres)."""

    block: Block
    world: np.ndarray


@dataclass
class Move:
    """One step's way, worked out before the arm stirs (:meth:`SimRobot._move`)."""

    colour: str
    block: Seen
    start: np.ndarray
    goal: np.ndarray
    g0: np.ndarray
    g1: np.ndarray
    lift: np.ndarray
    lift0: np.ndarray
    lift1: np.ndarray
    high: float
    path: np.ndarray
    dst: Any
    dst_place: str
    stance: tuple[float, float] = (0.0, 0.0)  # the torso's offsets along its rail at the take and the set-down
    square: bool = False  # set down turned TURN_OK or less, or with a stance (else as the arm turns it)

    def offsets(self) -> np.ndarray:
        """The stance at each of the carry's waypoints: from the take's to the set-down's."""
        return np.linspace(self.stance[0], self.stance[1], len(self.path))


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
        self.faults: list[Fault] = []  # what the simulated world does to the plan (demonet_kit.faults)
        self.fault_log: list[dict[str, Any]] = []
        self.steps_done = 0
        self._net = None
        self._model_net = None  # the model's own net (``_net`` is a scene's, when the model is grounded)
        self._grounding: Any = None  # the scene's grounding (a lifted model), else None
        self._goal_layout: dict[str, np.ndarray] = {}  # where the goal picture has the blocks (the truth's goal)
        self._measured_cache: dict[str, tuple[list[Block], dict[str, np.ndarray]]] = {}
        self._view = ""  # the camera: "" the demonstrations', "wide" for grounded scenes
        self._seen: tuple[dict[str, int], dict[str, str]] | None = None  # the marking and whose block is in
        # which place, at the last look after a step (a paper net's places do not tell blocks apart)
        self._exchanged = ""  # why the blocks are known to be exchanged (observe() says so, until grounded)
        self._turned: set[str] = set()  # the blocks this arm set down on the table turned as it turns them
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
        self._motion = pm.create("motion", motion, {"model_dir": str(self.model_dir), "learn": False})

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
        from demonet_kit.scenario import load_scenario, parse_size

        width, height = parse_size(size) if size else (None, None)
        return demonstrate(load_scenario(scenario), Path(out), width, height, conditions=conditions)

    # ------------------------------------------------------------- the world
    def setup_world(self, layout: dict[str, np.ndarray], record: bool = True) -> None:
        size = {"width": 640, "height": 480} if self._view == "wide" else {}  # the wide lens: blocks as many pixels
        self.world = World(WorldOptions(blocks=list(layout), with_hand=False, view=self._view, **size))
        self._turned = set()  # (laid out square)
        for colour, pos in layout.items():
            self.world.set_block(colour, pos)
        self.world.physics.forward()
        self.world.step(300)
        self.frames = []
        self.arm = SimArm(self.world, record=self._record if record else None)

    def _record(self) -> None:
        # the video at 320x240 whatever the camera looks with (the wide lens looks at 640x480: 4x the pixels)
        self.frames.append(np.ascontiguousarray(self.world.render(320, 240)[:, :, ::-1]))

    def _look(self) -> list[Seen]:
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
                if s.block.state is None:
                    raise OutsideNet(f"the {s.block.colour} block is held, or not at rest")
                raise OutsideNet(f"the {s.block.colour} block lies at {s.block.state.describe()}, which no "
                                 f"demonstration showed")
            x = self._vision.location_x(s.block.state.location)
            if not self._in_place(s):  # the geometry the steps use disagrees with the vision's label
                raise OutsideNet(f"the {s.block.colour} block lies {abs(s.world[0] / BLOCK - x):.1f} blocks from "
                                 f"{s.block.state.location}, where no demonstration left one")
            if self._aim is not None and p == self._aim[2] and _name(s.block.colour) == self._aim[0] and \
                    abs(s.world[0] / BLOCK - self._aim[1]) > AIMED:  # the vision's label, not where it was to be
                raise OutsideNet(f"the {s.block.colour} block lies {abs(s.world[0] / BLOCK - self._aim[1]):.1f} blocks "
                                 f"from where its step was to set it down ({self._net.places[p].meaning})",
                                 block=s.block.colour)
            out[p] += 1
        return dict(out)

    def _identity(self, blocks: list[Seen]) -> dict[str, str]:
        """Which block (by colour) the camera sees in which place of the net."""
        return {_name(s.block.colour): self._place_of(s.block.state) or "" for s in blocks}

    def _seen_now(self) -> dict[str, int]:
        """The marking the camera sees now, remembered with whose block is in which place: what a paper net's
        next step goes on from (see the exchange check in :meth:`_carry_out`)."""
        blocks = self._look()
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
        key = str(image) if isinstance(image, (str, Path)) else None  # a picture file is measured once
        if key is not None and key in self._measured_cache:
            return self._measured_cache[key]
        if not self._lenses:
            self._lenses = [World(WorldOptions(blocks=[], with_arm=False, with_hand=False, view=v))
                            for v in ("wide", "")]
        found = [self._measured(image, c) for c in self._lenses]
        best = min(found, key=lambda f: abs(min(b.position[1] for b in f[0]) - 0.5) if f[0] else 0.0)
        if key is not None:
            self._measured_cache[key] = best
        return best

    # ----------------------------------------------- capabilities: Looks, Scenes
    def measure(self, image: Any) -> list[Block]:
        """Looks: a picture's blocks measured through the lens that took it (:meth:`_picture`), positions in
        block widths on the table frame, named as the simulator's blocks."""
        self._ready()
        return list(self._picture(image)[0])

    def look(self) -> list[Block]:
        """Looks: what the camera sees now, every block at the position the camera puts it (block widths)."""
        import dataclasses

        return [dataclasses.replace(s.block, colour=_name(s.block.colour),
                                    position=(float(s.world[0]) / BLOCK, float(s.world[2]) / BLOCK))
                for s in self._look()]

    def use_net(self, net: Any, grounding: Any = None) -> None:
        """Scenes: carry out the steps of ``net`` from now on — the model's own, or a scene's grounded net
        (``grounding``, a :class:`demonet.lifted.Grounding`: its places say whose block is where)."""
        self._ready()
        self._grounding = grounding
        self._net = net if net is not None else self._model_net
        self._seen, self._exchanged, self._aim = None, "", None  # a scene's tokens are blocks: nothing exchanged

    def _ready(self) -> None:
        if self.model_dir is None:
            raise ExecutionError("the simulator robot has no model (build it with the option model_dir)")
        self._load(self.model_dir)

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
        self._begun, self._squared = False, ""
        due = [f for f in self.faults if f.step == step_no and not f.happened]  # each happens once
        try:
            self._faults(due, "before", t)
            self._carry_out(t, mid_carry=[f for f in due if f.mid_carry])
            self.steps_done = step_no
            self._faults(due, "after", t)
            seen = self._seen_now()
        except NotEnabled as exc:  # not begun: the executor re-plans from what is seen
            return StepResult(False, str(exc), observed_marking=exc.seen)
        except OutsideNet as exc:
            return StepResult(True, f"{t.id} carried out; then {exc}")  # the executor's look says the rest
        except ExecutionError as exc:
            if self._begun:  # a step the arm began counts (STEP of --fault counts the steps begun)
                self.steps_done = step_no
            return StepResult(False, str(exc))
        return StepResult(True, f"{t.id} done" + (f"; {self._squared}" if self._squared else ""), observed_marking=seen)

    # ---------------------------------------------------------------- faults
    def _faults(self, due: list[Fault], when: str, t: Any) -> None:
        """The simulated world going wrong at this step (``--fault KIND@STEP``, :mod:`demonet_kit.faults`): each fault
        due ``before`` or ``after`` the step acts; what it did is logged, and the world settles."""
        if self.world is None:
            return
        for f in due:
            if f.happened:
                continue
            what = getattr(f, when)(self, t)
            if what is None:
                continue
            self._fault_done(f, t, what)
            self.world.physics.forward()
            self.arm.settle(0.8)

    def _fault_done(self, f: Fault, t: Any, what: str) -> None:
        f.happened = True
        self.fault_log.append({"kind": f.kind, "step": f.step, "transition": t.id, "what": what})

    def let_go(self) -> str:
        """For a fault: the hand lets the block it carries go (what a ``drop`` does); says how."""
        self.arm.magnet(False)
        return "slipped from the magnet"

    @property
    def last_moved(self) -> str | None:
        """The block the last step moved (for a fault after it)."""
        return self._last_moved

    @property
    def last_start(self) -> np.ndarray | None:
        """Where the block the last step moved came from (metres)."""
        return self._last_start

    # ----------------------------------------------------- capability: World
    def inject(self, faults: list[str], seed: int | None = None, steps: int = 3) -> list[str]:
        """World: the faults to make happen in the next imitation (``KIND@STEP``, or ``random`` with ``seed``);
        returns them as asked (a random one drawn)."""
        self.faults = parse_faults(faults, seed, steps=steps)
        self.fault_log, self.steps_done = [], 0
        return [str(f) for f in self.faults]

    def faults_done(self) -> list[dict[str, Any]]:
        return list(self.fault_log)

    def set_up(self, initial: Any, final: Any, *, scenario: str | None = None, resume: Any = None,
               scene: bool = False) -> None:
        """World: the blocks where the start picture has them — as measured through its lens for a scene
        (``scene``: a lifted model's, seen by the wide camera), else as the vision reads it — or at a
        scenario's start, or where a situation (``resume``) had them in truth; the goal picture's layout is
        kept for :meth:`truth`."""
        self._ready()
        self._view = "wide" if scene else ""
        if scene:
            layout = self._picture(initial)[1]
            goal_layout = self._picture(final)[1]
            if scenario:
                from demonet_kit.scenario import load_scenario

                sc = load_scenario(scenario)
                layout = {b: np.array(p) + np.array([0.0, 0.0, 0.0005]) for b, p in sc.positions.items()} or layout
        else:
            from demonet.sources import read_image

            if resume is not None:  # go on from a situation: the blocks where the simulator had them
                layout = {b.colour: np.array(b.truth_m) + np.array([0.0, 0.0, 0.0005]) for b in resume.blocks}
            elif scenario:
                from .demonstrator import Demonstrator
                from demonet_kit.scenario import load_scenario

                demo = Demonstrator(load_scenario(scenario))
                demo.place_initial()
                layout = demo.world.block_positions()
            else:
                layout = self.layout_from_picture(read_image(initial))
            goal_layout = self.layout_from_picture(read_image(final))
        self._goal_layout = goal_layout
        self._seen, self._exchanged, self._aim = None, "", None
        self.setup_world(layout)
        self._record()

    def truth_position(self, colour: str) -> tuple[float, float, float] | None:
        if self.world is None or colour not in self.world.blocks:
            return None
        return tuple(float(v) for v in self.world.block_pos(colour))

    # ----------------------------------------------------- capability: Films
    def film(self, out: Path) -> dict[str, Any]:
        """Films: the imitation's video (imitation.mp4, at 320x240) and its last frame."""
        import cv2

        video = Path(out) / "imitation.mp4"
        if self.frames:
            h, w = self.frames[0].shape[:2]
            writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
            for f in self.frames:
                writer.write(f)
            writer.release()
            cv2.imwrite(str(Path(out) / "imitation-final.png"), self.frames[-1])
        return {"video": str(video), "ik_max_error_m": round(self.arm.max_error, 5) if self.arm else 0.0}

    def snapshot(self, path: Path) -> None:
        import cv2

        cv2.imwrite(str(path), np.ascontiguousarray(self.world.render()[:, :, ::-1]))

    def truth(self, goal: dict[str, np.ndarray] | None = None) -> tuple[bool, dict[str, Any]]:
        """World: the simulator's ground truth against a goal configuration (the goal picture's layout unless
        ``goal``): every block within a quarter block of where the goal picture has it, and level (a face
        within 10 degrees of flat: the blocks are cubes, so one that tumbled onto another face and was set
        down again is level)."""
        goal = self._goal_layout if goal is None else goal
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
    _aim: tuple[str, float, str] | None = None  # the block the last step set down on the table: (name, x, place)
    _squared = ""  # what the step's look after it set right (_square_up), for its message
    _last_moved: str | None = None
    _last_start: np.ndarray | None = None

    def _carry_out(self, t: Any, mid_carry: list[Fault] | None = None) -> None:
        blocks = self._look()
        try:  # a robot looks before it reaches: a step whose blocks are no longer where it needs them waits
            now = self.marking(blocks)
        except OutsideNet:  # a block in no place: the step may still be carried out (the look after says)
            now = None
        if now is not None and any(now.get(p, 0) < n for p, n in t.inputs.items()):
            raise NotEnabled(f"{t.id} not begun: the camera sees {now}, which it does not fire from", now)
        if now is not None and self._seen is not None and now == self._seen[0] and self._grounding is None:
            was, ident = self._seen[1], self._identity(blocks)
            moved = sorted(c for c in ident if c in was and ident[c] != was[c])
            if moved:  # the same marking, other blocks in its places: someone exchanged them
                self._exchanged = (f"{t.id} not begun: the {' and '.join(moved)} blocks exchanged places since the "
                                   "last look (the net's places do not tell blocks apart)")
                raise Exchanged(self._exchanged)
        mv = self._move(t, blocks)
        colour, g0, g1, lift, lift0, lift1, high, path, dst, dst_place = (
            mv.colour, mv.g0, mv.g1, mv.lift, mv.lift0, mv.lift1, mv.high, mv.path, mv.dst, mv.dst_place)
        # where the block is to be set down on the table: the look after the step holds it to that (AIMED)
        self._aim = (_name(mv.block.block.colour), float(mv.goal[0]) / BLOCK, dst_place) \
            if dst.table_spot and self._grounding is None else None
        goal, start = mv.goal, mv.start
        if colour in self.world.blocks:
            self._last_moved, self._last_start = colour, self.world.block_pos(colour)
        arm = self.arm
        self._begun = True
        arm.offset = mv.stance[0]
        arm.approach(g0 + np.array([0, 0, 0.05]), 1.4, high=high)
        found = self._feel_for(g0)
        if found is None:
            if arm.offset:  # the stance given back on the way home (the next step's way in starts from there)
                arm.move_to(arm.tip() + np.array([0, 0, 0.05]), 0.3)
                arm.home(1.0, high=high)
            raise ExecutionError(f"the hand found no block at {np.round(start, 3).tolist()} for {t.id}")
        arm.magnet(True)
        arm.move_to(found + lift0, *_vertical(lift0))
        if mid_carry:  # a fault part way through the carry (the magnet lets go: the block lands where physics
            half = cut(mid_carry, len(path))  # puts it, and the arm carries nothing on)
            arm.follow(path[:half], 0.9, offsets=mv.offsets()[:half])
            acted = False
            for f in mid_carry:
                what = f.during(self, t, colour)
                if what is not None:
                    self._fault_done(f, t, what)
                    acted = True
                    self._turned.add(colour)  # (it fell as physics put it)
            arm.follow(path[half:], 0.9, offsets=mv.offsets()[half:])
            if acted:
                arm.settle(0.8)
                arm.home(1.0)
                self._square_up(t, mv)
                return
        else:
            try:
                # never swinging on toward a point out of reach
                arm.follow(path, 1.8, stop_above=2 * REACH_TOL, offsets=mv.offsets())
            except OutOfReach as exc:  # stopped where it was: let the block go (it falls where physics puts it),
                arm.magnet(False)  # rise clear and go home, so that the next step starts as every step does
                arm.settle(0.5)
                arm.move_to(arm.tip() + np.array([0, 0, 0.03]), 0.3)
                arm.home(1.0, high=max(SAFE_Z, min(CEILING, float(arm.tip()[2]))))
                raise ExecutionError(f"{t.id}: {exc} carrying the {colour} block to {dst.meaning or dst_place}; "
                                     "the block let go there") from None
        if lift1[2] > lift[2]:  # set down from above
            arm.move_to(g1 + lift, *_vertical(lift1))
        # press the block onto its support so that it stands flat before the magnet lets go
        arm.move_to(g1 + np.array([0, 0, -0.004]), 0.35, samples=12)
        arm.settle(0.2)
        arm.magnet(False)
        up = 0.05 if high <= SAFE_Z else max(0.02, min(0.05, CEILING - float(arm.tip()[2])))
        arm.move_to(arm.tip() + np.array([0, 0, up]), 0.4)
        arm.home(1.0, high=self._home_high(high, goal))
        arm.settle(0.5)
        self._turned.discard(colour)
        if dst.table_spot and not mv.square:
            self._turned.add(colour)
        self._square_up(t, mv)

    def _feel_for(self, g: np.ndarray) -> np.ndarray | None:
        """A guarded descent onto the block's top at the grasp point ``g`` the camera gave; where the pad touches
        it (None: it found none). The camera reads a block at a fixed depth (the paper's), so a block pushed
        along its line of sight (a drop that came down on another and shoved both back) stands 2-3 cm deeper and
        reads higher than it is (on blocks, and on the table after a long carry set it down off its line in
        depth: generalize.py --spread table's bridges): the pad feels on a block deeper than its top (a
        support's top is half a block farther; on the table it meets nothing deeper: it touches blocks only),
        and when it finds nothing it feels again half a block farther along the line of sight and half a block
        nearer, once each."""
        arm = self.arm
        tries = [(0.0, 0.015), (0.0, 0.035), (BLOCK / 2, 0.035), (-BLOCK / 2, 0.035)]
        for i, (dy, extra) in enumerate(tries):
            here = g + np.array([0.0, dy, 0.0])
            if i:
                arm.move_to(arm.tip() + np.array([0.0, 0.0, 0.05]), 0.3)
                arm.move_to(here + np.array([0.0, 0.0, 0.05]), 0.4)
            if arm.descend_until_contact(here, extra=extra, seconds=0.5 + (extra - 0.015) * 25):
                return here
        return None

    def _square_up(self, t: Any, mv: "Move") -> None:
        """The look after a step that sets its block on others: a block lying on them more than AIMED from where
        the step aimed (let go above a support's edge, say) is in its place by the net but not as the
        demonstration left it, and no move of the net's can say so (on red is on red); so the arm takes it again
        where it lies and sets it down square, once. Left as it is when it is not on its supports (the look
        says the rest), out of reach, or not found under the hand; and in a scene's grounded net, whose wide
        lens reads a tall stack's blocks a few tenths of a block apart from look to look (re-placing on that
        noise toppled towers: generalize.py --spread table, tower4 17/20)."""
        if mv.dst.table_spot or self._grounding is not None:
            return  # (on the table, a block off its aim is off its place: OutsideNet, put back by the schemas)
        blocks = self._look()
        block = next((b for b in blocks if _name(b.block.colour) == _name(mv.block.block.colour)), None)
        if block is None or block.world[2] < BLOCK or self._place_of(block.block.state) != mv.dst_place:
            return  # (a block that came down on others than its step's: not its place; the look says the rest)
        try:
            goal = self._goal(mv.dst, block, blocks, np.array(block.world))
        except ExecutionError:
            return
        if abs(float(block.world[0] - goal[0])) <= AIMED * BLOCK:
            return
        g0, g1 = grasp_point(np.array(block.world)), grasp_point(goal)
        over0, over1 = g0 + np.array([0, 0, 0.03]), g1 + np.array([0, 0, 0.03])
        err, _ = self.arm.reach_error([g0 + np.array([0, 0, 0.05]), g0, over0, over1, g1], high=mv.high)
        if err > REACH_TOL:
            return
        arm = self.arm
        arm.offset = 0.0
        arm.approach(g0 + np.array([0, 0, 0.05]), 1.2, high=mv.high)
        if self._feel_for(g0) is None:
            arm.home(1.0, high=mv.high)
            return
        arm.magnet(True)
        arm.move_to(over0, 0.4)
        arm.move_to(over1, 0.6)
        arm.move_to(g1 + np.array([0, 0, -0.004]), 0.35, samples=12)
        arm.settle(0.2)
        arm.magnet(False)
        arm.move_to(arm.tip() + np.array([0, 0, 0.05]), 0.4)
        arm.home(1.0, high=mv.high)
        arm.settle(0.5)
        self._squared = (f"the {mv.colour} block lay {abs(float(block.world[0] - goal[0])) / BLOCK:.2f} blocks off "
                         "its aim on its support: taken again and set down square")
        log.info("%s: %s", t.id, self._squared)

    def _move(self, t: Any, blocks: list[Seen], stance: bool = True) -> "Move":
        """The way step ``t`` takes with the blocks where ``blocks`` has them: which block, from where to where,
        the learned motion between and how high it goes, checked for reach (an :class:`ExecutionError` when
        the arm cannot do it: nothing has moved); ``stance``: choose the torso's stance too (the plan's check
        before the first step does not: a stance is taken only where the usual one reaches)."""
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
        goal = self._grounded_goal(dst, block, blocks, quiet=not stance, turned=self._turned) \
            if self._grounding is not None else \
            self._goal(dst, block, blocks, start)
        colour = "".join(c for c in block.block.colour if c.isalpha())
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
        # the whole move checked for reach before the arm stirs: a step it cannot do is refused, nothing moves
        way = [g0 + np.array([0, 0, 0.05]), g0, g0 + lift0, *path, g1 + lift1, g1]
        err, where = self.arm.reach_error(way, high=high)
        if err > REACH_TOL:
            spot = dst.meaning or dst_place
            raise Unreachable(f"{t.id} refused before moving: the arm cannot reach the {colour} block's way "
                                 f"to {spot} ({1000 * err:.0f} mm short at {np.round(where, 3).tolist()} m)")
        mv = Move(colour, block, start, goal, g0, g1, lift, lift0, lift1, high, path, dst, dst_place)
        # a block set down beside another, or on the table in a scene (where the next may be set down beside it,
        # a bridge's second foot a fifth of a block from the first): turned as little as it can be
        if stance and ((self._grounding is not None and dst.table_spot) or self._beside(goal, block, blocks)):
            usual, options = self.arm.stances(g0, g1)
            mv.square = usual <= TURN_OK
            for _, o0, o1 in options[:STANCES_TRIED] if usual > TURN_OK else []:
                offsets = [o0] * 3 + list(np.linspace(o0, o1, len(path))) + [o1] * 2
                err, turn = self.arm.transit(way, offsets, high=high, home_high=self._home_high(high, goal))
                # (the way there and home too, as it will go)
                if err <= 2 * REACH_TOL and turn < min(usual, TURN_OK * 2):
                    mv.stance, mv.square = (o0, o1), True
                    log.info("%s: the torso %+.2f m and %+.2f m off its usual places on the rail turns the %s block "
                             "%.0f degrees, not %.0f", t.id, o0, o1, colour, turn, usual)
                    break
        return mv

    @staticmethod
    def _home_high(high: float, goal: np.ndarray) -> float:
        """The height the arm crosses the table at on its way home from setting a block down at ``goal``."""
        return min(CEILING, max(high, float(goal[2]) + BLOCK / 2 + 0.04)) if high > SAFE_Z else SAFE_Z

    @staticmethod
    def _beside(goal: np.ndarray, moved: Seen, blocks: list[Seen]) -> bool:
        """Does a block stand beside where ``moved`` is set down (``goal``, its centre), within BESIDE of it and
        high enough for the block coming down to meet it (not one it is set down on)?"""
        return any(abs(float(b.world[0] - goal[0])) < BESIDE * BLOCK and abs(float(b.world[0] - goal[0])) >= 0.85 * BLOCK
                   and float(b.world[2]) > float(goal[2]) - BLOCK + 0.005 for b in blocks if b is not moved)

    # ----------------------------------------------------- capability: ChecksReach
    def check_plan(self, steps: list[PlanStep]) -> str:
        """ChecksReach: follow ``steps`` through the blocks as the camera sees them now, each moved block put
        where its step sets it down, and check every move for reach as the step itself will (grasp, carry,
        place); "" when the arm reaches them all, else the first refusal, in one line. A step whose block it
        cannot follow ends the check there (for a paper net: after a step that puts a block onto another or
        takes one off, whose supports' places change too): "" for the rest, which each step checks again
        before it moves."""
        if self._net is None and steps and steps[0].model_dir:
            self._load(Path(steps[0].model_dir))
        if self.world is None or self._net is None:
            return ""

        def move(t: Any, blocks: list[Seen]) -> tuple[Seen, np.ndarray]:
            mv = self._move(t, blocks, stance=False)  # (a stance is taken only where reach holds without one)
            return mv.block, mv.goal

        return follow_plan(steps, self._net, self._look(), move, Unreachable, ExecutionError,
                           self._grounding is not None)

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

    def _grounded_goal(self, dst: Any, moved: Seen, blocks: list[Seen], quiet: bool = False,
                       turned: set[str] | frozenset[str] = frozenset()) -> np.ndarray:
        """Where a grounded place puts the block: on top of its support block, across both of a bridge's
        (midway, on the higher), or at its table spot, kept clear of the block beside it (``turned``: the
        blocks set down turned; ``quiet``: do not log a spot moved beside a block)."""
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
        others = [float(b.world[0]) for b in blocks if b is not moved]
        if any(abs(x - gx) < 0.85 * BLOCK for x in others):
            raise ExecutionError(f"{dst.id} ({dst.meaning}) is on the table, but a block is already there")
        # beside a block (a bridge's first foot set down a little off its own spot, a neighbour set down turned),
        # the spot keeps its gap to that block as the camera sees it rather than its place on the table: a block
        # coming down beside another a few millimetres off grazes it and shoves it away
        feet = [b for b in blocks if b is not moved and float(b.world[2]) < BLOCK  # (a column's foot)
                and abs(float(b.world[0]) - gx) < SPACING * BLOCK]
        if feet:
            foot = min(feet, key=lambda b: abs(float(b.world[0]) - gx))
            near = float(foot.world[0])
            side = 1.0 if gx >= near else -1.0
            gap = abs(gx - near)
            room = [side * (x - gx) - CLEAR * BLOCK for x in others if side * (x - gx) > 0]  # (blocks beyond it)
            prefer = PREFER_MAX * BLOCK if _name(foot.block.colour) in turned else 0.0
            shift = max(CLEAR * BLOCK - gap, min(SPACING * BLOCK - gap, prefer))
            shift = max(0.0, min([shift, SHIFT_MAX * BLOCK, *room]))
            if gap + shift >= CLEAR * BLOCK - 1e-9 and shift > 1e-6:
                gx += side * shift
                if not quiet:
                    log.info("%s: the spot moved %.2f block off its place, %.2f blocks from the block beside it",
                             dst.id, shift / BLOCK, (gap + shift) / BLOCK)
        return np.array([gx, 0.0, BLOCK / 2])

    @staticmethod
    def _location_of(seen: Seen) -> str | None:
        return seen.block.state.location if seen.block.state is not None else None

    def observe(self) -> dict[str, int]:
        """The marking the camera sees now, through the vision stage (the core executor asks after each step)."""
        if self.world is None:
            raise ExecutionError("the simulator has no world set up (imitate sets it up from a picture)")
        if self._exchanged:
            raise OutsideNet(self._exchanged, exchanged=True)
        return self._seen_now()

    # ------------------------------------------------------------- pictures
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

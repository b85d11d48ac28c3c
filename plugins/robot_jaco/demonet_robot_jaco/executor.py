"""The JACO robot (implementation ``jaco``): carries out one plan step at a time with the Kinova JACO and its
three-finger hand, and says what its camera sees.

One step: look with the camera; find the block in the moved block's input place; work out the goal from the
output place's meaning (its location's x, on top of which blocks); have the motion stage generate the
transition's learned motion (the block's path, in the table's frame) from just above where the block is to just
above where it goes, capped to the JACO's workspace; solve the whole path (approach, grasp, carry, set-down)
with the arm's IK and refuse the step before anything moves when a point of it is out of reach; then approach,
close the fingers, check the grasp (the block rises with the hand and the fingers touch it, by the physics'
contacts), take it again when it slipped, carry it along the path, set it down, open, park; look again. The
loop over a plan, re-planning from what is seen and imitation from pictures are the core's
(demonet.runtime.executor, demonet.usecases.imitate): this robot only carries out steps and looks, and declares
what else it is — a simulated World (set up, faults, the ground truth), Looks (what its camera measures), Scenes
(a scene's grounded net: a lifted model's, or the paper net's moves grounded again after blocks were exchanged)
and Films. Everything it knows of the blocks comes through the camera and the model's vision, never from the
simulator's state (the ground truth is the World capability's, for judging).
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demonet import Block, PlanStep, StepResult
from demonet.contract.interfaces import OutsideNet as SeesNoMarking

from .arm import GRIP, REACH_Z, JacoArmDriver, Slipped, Unreachable, block_path_to_grip, grasp_point, in_workspace
from demonet_kit.faults import Fault, cut, parse_faults
from demonet_kit.scene import BLOCK, COLOURS, follow_plan
from .world import JacoWorld, WorldOptions

log = logging.getLogger("demonet.robot.jaco")

AIMED = 0.25  # block widths: a block a step set down on the table lies within this of where the step aimed, or
# it is in no place (a drop short of it, say): the ground truth's quarter block. A block the arm set down right
# but read farther off by the camera is grounded again and moved the little way (a step more, not a failure)
LIFT = 0.015  # m: a block is lifted clear before the learned motion and set down after it
CEILING = REACH_Z[1] - GRIP[2] - 0.005  # m: the highest a held block's centre goes (the arm's reach)
NEAR = 0.85  # block widths: a block within this of its location's x is in its place
REGRASPS = 2  # how many times a block that slipped is taken again


def _name(colour: str) -> str:
    """A vision's colour label as the simulator's block name (letters only)."""
    return "".join(c for c in colour if c.isalpha())


class ExecutionError(RuntimeError):
    pass


class OutsideNet(ExecutionError, SeesNoMarking):
    """The camera sees a block in a state no demonstration showed (no place of the net)."""


class NotEnabled(ExecutionError):
    """What the camera sees just before a step is not a marking the step fires from: the step is not begun."""

    def __init__(self, message: str, seen: dict[str, int]):
        super().__init__(message)
        self.seen = seen


class Refused(ExecutionError):
    """A step the arm cannot reach, refused before it moves."""

    def __init__(self, message: str, seen: dict[str, int] | None):
        super().__init__(message)
        self.seen = seen


@dataclass
class Seen:
    """A block the robot's camera sees, and where it is in the world (metres)."""

    block: Block
    world: np.ndarray


class JacoRobot:
    """Options: ``model_dir`` (the model to execute with), ``vision`` and ``motion`` (default: the ones that
    learned the model). The core injects ``stages`` (its stage factory)."""

    def __init__(self, options: dict[str, Any] | None = None):
        o = dict(options or {})
        self.options = o
        self.stages = o.get("stages")
        self.model_dir = Path(o["model_dir"]) if o.get("model_dir") else None
        self.vision_name = o.get("vision")
        self.motion_name = o.get("motion")
        self.world: JacoWorld | None = None
        self.arm: JacoArmDriver | None = None
        self.frames: list[np.ndarray] = []
        self.faults: list[Fault] = []
        self.fault_log: list[dict[str, Any]] = []
        self.steps_done = 0
        self.regrasps = 0  # how many times a block slipped and was taken again (all steps)
        self._net = None
        self._model_net = None  # the model's own net (``_net`` is a scene's, when one is given: Scenes)
        self._grounding: Any = None  # the scene's grounding (a lifted model, or blocks exchanged), else None
        self._view = ""  # the camera's lens: "" the demonstrations', "wide" for grounded scenes
        self._lenses: list[JacoWorld] = []
        self._measured_cache: dict[str, tuple[list[Block], dict[str, np.ndarray]]] = {}
        self._vision = None
        self._motion = None
        self._goal_layout: dict[str, np.ndarray] = {}
        self._seen: tuple[dict[str, int], dict[str, str]] | None = None
        self._exchanged = ""
        self._last_moved: str | None = None
        self._aim: tuple[str, float, str] | None = None  # the block the last step set down on the table
        self._squared = ""  # what the step's look after it set right (_square_up), for its message
        self._last_start: np.ndarray | None = None
        self._begun = False

    # ------------------------------------------------------------ the model
    def _load(self, model_dir: Path) -> None:
        from demonet.domain.modelio import load_net

        if self._model_net is not None and self.model_dir == Path(model_dir):
            return
        if self.stages is None:
            raise ExecutionError("the JACO robot needs the core's stage factory (options['stages']): build it with "
                                 "demonet.runtime.plugins.manager().create('robot', 'jaco', ...)")
        self.model_dir = Path(model_dir)
        pm = self.stages
        self._net = self._model_net = load_net(self.model_dir)
        vision = pm.for_model("vision", self.model_dir, self.vision_name)
        motion = pm.for_model("motion", self.model_dir, self.motion_name)
        self._vision = pm.create("vision", vision, {"model_dir": str(self.model_dir), "learn": False})
        self._motion = pm.create("motion", motion, {"model_dir": str(self.model_dir), "learn": False})

    def _ready(self) -> None:
        if self.model_dir is None:
            raise ExecutionError("the JACO robot has no model (build it with the option model_dir)")
        self._load(self.model_dir)

    # ------------------------------------------------------------- the world
    def setup_world(self, layout: dict[str, np.ndarray], record: bool = True) -> None:
        """A world with the blocks of ``layout`` (colour -> centre, metres), settled, and the arm parked."""
        if self.world is not None:
            self.world.close()
        size = {"width": 640, "height": 480} if self._view == "wide" else {}  # the wide lens: as many pixels
        self.world = JacoWorld(WorldOptions(blocks=list(layout), view=self._view, **size))
        for colour, pos in layout.items():
            self.world.set_block(colour, pos)
        self.world.physics.forward()
        self.frames = []
        self.arm = JacoArmDriver(self.world, record=self._record if record else None)
        self.arm.settle(0.6)

    def _record(self) -> None:
        self.frames.append(np.ascontiguousarray(self.world.render(320, 240)[:, :, ::-1]))

    def _look(self) -> list[Seen]:
        """What the camera and the vision stage see now: every block with its world position."""
        img = np.ascontiguousarray(self.world.render()[:, :, ::-1])
        seen = []
        for b in self._vision.blocks_in_image(img):
            # the bottom edge of the front face: unprojected on the front faces' plane, up half a block
            base = self.world.unproject(*b.base_pixel, plane_y=-BLOCK / 2)
            seen.append(Seen(b, base + np.array([0.0, BLOCK / 2, BLOCK / 2])))
        return seen

    def _place_of(self, state: Any) -> str | None:
        if state is None:
            return None
        place = self._net.find_place(state)
        return place.id if place is not None else None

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
            if x is not None and abs(s.world[0] / BLOCK - x) > NEAR:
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
        return {_name(s.block.colour): self._place_of(s.block.state) or "" for s in blocks}

    def _seen_now(self) -> dict[str, int]:
        blocks = self._look()
        marking = self.marking(blocks)
        self._seen = (dict(marking), self._identity(blocks)) if self._grounding is None else None
        return marking

    # ------------------------------------------------------------ capability: Scenes
    def use_net(self, net: Any, grounding: Any = None) -> None:
        """Scenes: carry out the steps of ``net`` from now on — the model's own, or a scene's grounded net
        (``grounding``, a :class:`demonet.domain.lifted.Grounding`: its places say whose block is where)."""
        self._ready()
        self._grounding = grounding
        self._net = net if net is not None else self._model_net
        self._seen, self._exchanged, self._aim = None, "", None

    def _grounded_marking(self, blocks: list[Seen]) -> dict[str, int]:
        """A grounded net's marking: who rests on whom, and at which spot, from where the camera puts them."""
        from demonet.domain.lifted import GroundingError, scene_from_positions

        items = [(_name(s.block.colour), float(s.world[0]) / BLOCK, float(s.world[2]) / BLOCK) for s in blocks]
        try:
            return self._grounding.marking_of_scene(scene_from_positions(items, "camera's view"), "camera's view")
        except GroundingError as exc:
            raise OutsideNet(str(exc)) from None

    def _grounded_goal(self, dst: Any, moved: Seen, blocks: list[Seen]) -> np.ndarray:
        """Where a grounded place puts the block: on its support block, across both of a bridge's, or at its
        table spot."""
        if "+" in dst.support:
            under = [b for b in blocks if _name(b.block.colour) in dst.support.split("+")]
            if len(under) != 2:
                pair = dst.support.replace("+", " and ")
                raise ExecutionError(f"{dst.id} ({dst.meaning}): the camera sees no {pair}")
            return np.array([float(np.mean([b.world[0] for b in under])), 0.0, max(b.world[2] for b in under) + BLOCK])
        if dst.support:
            under = next((b for b in blocks if _name(b.block.colour) == dst.support), None)
            if under is None:
                raise ExecutionError(f"{dst.id} ({dst.meaning}): the camera sees no {dst.support} block")
            column = [b for b in blocks if b is not moved and abs(b.world[0] - under.world[0]) < 0.5 * BLOCK
                      and b.world[2] <= under.world[2] + 0.01]
            bottom = min(column, key=lambda b: b.world[2])  # over the column's bottom block: errors do not add up
            x = float(bottom.world[0]) if abs(bottom.world[0] - under.world[0]) < 0.3 * BLOCK else float(under.world[0])
            return np.array([x, 0.0, under.world[2] + BLOCK])
        gx = float(dst.x) * BLOCK
        if any(abs(b.world[0] - gx) < NEAR * BLOCK for b in blocks if b is not moved):
            raise ExecutionError(f"{dst.id} ({dst.meaning}) is on the table, but a block is already there")
        return np.array([gx, 0.0, BLOCK / 2])

    def observe(self) -> dict[str, int]:
        """The marking the camera sees now, through the model's vision."""
        if self.world is None:
            raise ExecutionError("the JACO world has no blocks set up (imitate sets it up from a picture)")
        self._ready()
        if self._exchanged:
            raise OutsideNet(self._exchanged, exchanged=True)
        return self._seen_now()

    # ------------------------------------------------------------ capability: Looks
    def look(self) -> list[Block]:
        """Looks: what the camera sees now, every block at the position the camera puts it (block widths)."""
        import dataclasses

        self._ready()
        return [dataclasses.replace(s.block, colour=_name(s.block.colour),
                                    position=(float(s.world[0]) / BLOCK, float(s.world[2]) / BLOCK))
                for s in self._look()]

    def measure(self, image: Any) -> list[Block]:
        """Looks: a picture's blocks measured through the lens that took it (block widths, the table frame)."""
        self._ready()
        return list(self._picture(image)[0])

    def _measured(self, image: Any, lens: JacoWorld) -> tuple[list[Block], dict[str, np.ndarray]]:
        """A picture's blocks with positions measured through ``lens``'s geometry, and the layout matching it."""
        import dataclasses

        from demonet.domain.lifted import scene_from_positions
        from demonet.perception.sources import read_image

        img = read_image(image) if isinstance(image, (str, Path)) else image
        h, w = img.shape[:2]
        found = []
        for b in self._vision.blocks_in_image(img):
            base = lens.unproject(*b.base_pixel, plane_y=-BLOCK / 2, width=w, height=h) + \
                np.array([0.0, BLOCK / 2, BLOCK / 2])
            found.append(dataclasses.replace(b, colour=_name(b.colour),
                                             position=(float(base[0]) / BLOCK, float(base[2]) / BLOCK)))
        for b in found:
            if b.colour not in COLOURS:
                raise ExecutionError(f"the picture shows a {b.colour} block; the simulator has {', '.join(COLOURS)}")
        scene = scene_from_positions([(b.colour, b.position[0], b.position[1]) for b in found])
        base_x: dict[str, float] = {}
        for name in sorted(scene, key=lambda n: scene[n].level):  # a column stands on its bottom block's x
            sb = scene[name]
            base_x[name] = float(np.mean([base_x[u] for u in sb.supports])) if sb.on else sb.x
        layout = {n: np.array([base_x[n] * BLOCK, 0.0, BLOCK / 2 + sb.level * BLOCK + 0.0005])
                  for n, sb in scene.items()}
        return found, layout

    def _picture(self, image: Any) -> tuple[list[Block], dict[str, np.ndarray]]:
        """:meth:`_measured` through the lens that took the picture (the scenes' wide one, or the
        demonstrations'): the one whose geometry puts the lowest block on the table, half a block up."""
        key = str(image) if isinstance(image, (str, Path)) else None
        if key is not None and key in self._measured_cache:
            return self._measured_cache[key]
        if not self._lenses:
            self._lenses = [JacoWorld(WorldOptions(blocks=[], with_arm=False, view=v)) for v in ("wide", "")]
        found = [self._measured(image, lens) for lens in self._lenses]
        best = min(found, key=lambda f: abs(min(b.position[1] for b in f[0]) - 0.5) if f[0] else 0.0)
        if key is not None:
            self._measured_cache[key] = best
        return best

    # ------------------------------------------------------------ capability: World
    def demonstrate(self, scenario: str, out: str | Path, size: str | None = None,
                    conditions: Any = None) -> dict[str, Path]:
        """World: the JACO's world does not film demonstrations. A demonstration is a person's, and the person's
        films come from the NAO-style world (robot ``dmcontrol``, ``demonet demonstrate``), whose table, blocks
        and camera this world shares: the JACO imitates what was filmed there, it is not the demonstrator."""
        raise ValueError("the jaco robot does not film demonstrations: film them with the NAO-style world "
                         "(`demonet demonstrate SCENARIO`, robot dmcontrol), which has the demonstrator's hand; "
                         "the JACO imitates models learned from those films")

    def inject(self, faults: list[str], seed: int | None = None, steps: int = 3) -> list[str]:
        """World: the faults to make happen in the next imitation (``KIND@STEP``, or ``random`` with ``seed``)."""
        self.faults = parse_faults(faults, seed, steps=steps)
        self.fault_log, self.steps_done = [], 0
        return [str(f) for f in self.faults]

    def faults_done(self) -> list[dict[str, Any]]:
        return list(self.fault_log)

    def set_up(self, initial: Any, final: Any, *, scenario: str | None = None, resume: Any = None,
               scene: bool = False) -> None:
        """World: the blocks where the start picture has them (as the vision reads it), or where a situation
        (``resume``) had them in truth; the goal picture's layout is kept for :meth:`truth`. The JACO sets up
        no scenario by name and no grounded scene (it declares no Scenes)."""
        from demonet.perception.sources import read_image

        self._ready()
        if scenario:
            raise ValueError("the jaco robot sets its blocks up from the start picture (or a situation), not from a "
                             "scenario")
        self._view = "wide" if scene else ""
        if scene:  # a lifted model's scene, seen by the wide lens: measured through the lens that took it
            layout, self._goal_layout = self._picture(initial)[1], self._picture(final)[1]
        else:
            if resume is not None:
                layout = {b.colour: np.array(b.truth_m) + np.array([0.0, 0.0, 0.0005]) for b in resume.blocks}
            else:
                layout = self.layout_from_picture(read_image(initial))
            self._goal_layout = self.layout_from_picture(read_image(final))
        self._seen, self._exchanged, self._aim = None, "", None
        self.setup_world(layout)
        self._record()

    def truth_position(self, colour: str) -> tuple[float, float, float] | None:
        if self.world is None or colour not in self.world.blocks:
            return None
        return tuple(float(v) for v in self.world.block_pos(colour))

    def truth(self, goal: dict[str, np.ndarray] | None = None) -> tuple[bool, dict[str, Any]]:
        """World: every block within a quarter block of where the goal picture has it (x and height), and level
        (a face within 10 degrees of flat), by the simulator's ground truth."""
        goal = self._goal_layout if goal is None else goal
        report, ok = {}, True
        for colour, want in goal.items():
            if colour not in self.world.blocks:
                report[colour] = {"ok": False, "missing": True}
                ok = False
                continue
            have = self.world.block_pos(colour)
            w, x, y, z = (float(v) for v in self.world.block_quat(colour))
            up = max(abs(2 * (x * z - w * y)), abs(2 * (y * z + w * x)), abs(1 - 2 * (x * x + y * y)))
            tilt = float(np.degrees(np.arccos(min(1.0, up))))
            err = float(np.linalg.norm((have - want)[[0, 2]]))
            good = err <= BLOCK / 4 and tilt < 10.0
            ok &= good
            report[colour] = {"error_blocks": round(err / BLOCK, 3), "tilt_deg": round(tilt, 1), "ok": good}
        return ok, report

    # ------------------------------------------------------------ capability: Films
    def film(self, out: Path) -> dict[str, Any]:
        """Films: the imitation's video (imitation.mp4, 320x240) and its last frame."""
        import cv2

        video = Path(out) / "imitation.mp4"
        if self.frames:
            h, w = self.frames[0].shape[:2]
            writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
            for f in self.frames:
                writer.write(f)
            writer.release()
            cv2.imwrite(str(Path(out) / "imitation-final.png"), self.frames[-1])
        return {"video": str(video), "ik_max_error_m": round(self.arm.max_error, 5) if self.arm else 0.0,
                "regrasps": self.regrasps}

    def snapshot(self, path: Path) -> None:
        import cv2

        cv2.imwrite(str(path), np.ascontiguousarray(self.world.render()[:, :, ::-1]))

    # ------------------------------------------------------------------ step
    def execute_step(self, step: PlanStep) -> StepResult:
        if self.model_dir is None and step.model_dir:
            self.model_dir = Path(step.model_dir)
        try:
            self._ready()
        except ExecutionError as exc:
            return StepResult(False, str(exc))
        t = self._net.transitions.get(step.transition)
        if t is None:
            return StepResult(False, f"refused: transition {step.transition} is not in the model "
                                     f"{self.model_dir} (it has {', '.join(self._net.transitions)})")
        if self.world is None:
            return StepResult(False, "the JACO world has no blocks set up (imitate sets it up from a picture)")
        step_no = self.steps_done + 1
        self._begun, self._squared = False, ""
        due = [f for f in self.faults if f.step == step_no and not f.happened]
        try:
            self._faults(due, "before", t)
            self._carry_out(t, mid_carry=[f for f in due if f.mid_carry])
            self.steps_done = step_no
            self._faults(due, "after", t)
            seen = self._seen_now()
        except (NotEnabled, Refused) as exc:  # not begun: the executor re-plans from what is seen
            return StepResult(False, str(exc), observed_marking=exc.seen)
        except OutsideNet as exc:
            return StepResult(True, f"{t.id} carried out; then {exc}")  # the executor's look says the rest
        except ExecutionError as exc:
            if self._begun:
                self.steps_done = step_no
            return StepResult(False, str(exc))
        return StepResult(True, f"{t.id} done" + (f"; {self._squared}" if self._squared else ""), observed_marking=seen)

    def _faults(self, due: list[Fault], when: str, t: Any) -> None:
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
        self.arm.grip(False, 0.4)
        return "dropped from the fingers"

    @property
    def last_moved(self) -> str | None:
        return self._last_moved

    @property
    def last_start(self) -> np.ndarray | None:
        return self._last_start

    def _move(self, t: Any, blocks: list[Seen], now: dict[str, int] | None = None, dry: bool = False) -> tuple:
        """Step ``t``'s way with the blocks where ``blocks`` has them: (colour, the block, start, goal, the lift
        at the start, the hand's path), solved whole by the IK (a :class:`Refused` when a point of it is out of
        reach, ``now`` the marking it leaves; nothing has moved)."""
        if t.moved is None:
            raise ExecutionError(f"{t.id} does not say which block it moves")
        src_place, dst_place = t.moved
        dst = self._net.places[dst_place]
        src = self._net.places[src_place]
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
        colour = _name(block.block.colour)
        lift0 = lift1 = LIFT  # lifted clear first and set down last, so that it never drags across its support
        if self._grounding is not None:  # a scene's tall towers: carried above every block on the way
            lo, hi = sorted((float(start[0]), float(goal[0])))
            tops = [float(b.world[2]) + BLOCK / 2 for b in blocks
                    if b is not block and lo - BLOCK <= b.world[0] <= hi + BLOCK]
            clear = min(max(tops, default=0.0) + 0.9 * BLOCK, CEILING)  # the held block's centre
            lift0, lift1 = max(LIFT, clear - float(start[2])), max(LIFT, clear - float(goal[2]))
        up0, up1 = np.array([0.0, 0.0, lift0]), np.array([0.0, 0.0, lift1])
        short = t.is_self_loop or np.linalg.norm(goal - start) < 0.3 * BLOCK
        path = np.asarray(self._motion.generate(t.kind, start + up0, goal + up1, samples=30 if short else 60), float)
        try:  # the whole of it solved before the arm moves: a step out of reach is refused here
            grips = block_path_to_grip(path)
            self.arm.plan_path(np.vstack([grasp_point(start) + [0, 0, 0.06], grasp_point(start), grips,
                                          grasp_point(goal), grasp_point(goal) + [0, 0, 0.05]]), record=not dry)
        except Unreachable as exc:
            raise Refused(f"{t.id} refused before moving: {exc}", now) from None
        return colour, block, start, goal, lift0, grips

    # ----------------------------------------------------- capability: ChecksReach
    def check_plan(self, steps: list[PlanStep]) -> str:
        """ChecksReach: follow ``steps`` through the blocks as the camera sees them now, each moved block put
        where its step sets it down, and solve every step's way as the step itself will; "" when the arm
        reaches them all, else the first refusal, in one line (a step whose block it cannot follow ends the
        check, as after a paper net's step onto or off another block: the rest check themselves as they
        come)."""
        if self._net is None and steps and steps[0].model_dir:
            self._load(Path(steps[0].model_dir))
        if self.world is None or self._net is None or self.arm is None:
            return ""

        def move(t: Any, blocks: list[Seen]) -> tuple[Seen, np.ndarray]:
            _, block, _, goal, _, _ = self._move(t, blocks, dry=True)
            return block, goal

        return follow_plan(steps, self._net, self._look(), move, Refused, ExecutionError, self._grounding is not None)

    def _carry_out(self, t: Any, mid_carry: list[Fault] | None = None) -> None:
        blocks = self._look()
        try:  # a robot looks before it reaches: a step whose blocks are not where it needs them is not begun
            now = self.marking(blocks)
        except OutsideNet:
            now = None
        if now is not None and any(now.get(p, 0) < n for p, n in t.inputs.items()):
            raise NotEnabled(f"{t.id} not begun: the camera sees {now}, which it does not fire from", now)
        if now is not None and self._seen is not None and now == self._seen[0] and self._grounding is None:
            was, ident = self._seen[1], self._identity(blocks)
            moved = sorted(c for c in ident if c in was and ident[c] != was[c])
            if moved:  # the same marking, other blocks in its places
                self._exchanged = (f"{t.id} not begun: the {' and '.join(moved)} blocks exchanged places since the "
                                   "last look (the net's places do not tell blocks apart)")
                raise ExecutionError(self._exchanged)
        colour, block, start, goal, lift0, grips = self._move(t, blocks, now)
        dst_place = t.moved[1] if t.moved else ""
        # where the block is to be set down on the table: the look after the step holds it to that (AIMED)
        self._aim = (_name(block.block.colour), float(goal[0]) / BLOCK, dst_place) \
            if dst_place in self._net.places and self._net.places[dst_place].table_spot and self._grounding is None \
            else None
        if colour in self.world.blocks:
            self._last_moved, self._last_start = colour, self.world.block_pos(colour)
        self._begun = True
        arm = self.arm
        start = self._pick(colour, start, blocks, lift0)
        if mid_carry:
            half = cut(mid_carry, len(grips))
            arm.follow(grips[:half], 0.9)
            acted = False
            for f in mid_carry:
                what = f.during(self, t, colour)
                if what is not None:
                    self._fault_done(f, t, what)
                    acted = True
            if acted:  # the fingers let go: the block lands where physics puts it, the arm carries nothing on
                arm.settle(0.6)
                arm.park()
                self._square_up(t, colour, dst_place)
                return
            self._carry(colour, grips[half:], goal, t, 0.9)
        else:
            self._carry(colour, grips, goal, t, 1.8)
        arm.place(goal)
        arm.park()
        self._square_up(t, colour, dst_place)

    def _square_up(self, t: Any, colour: str, dst_place: str) -> None:
        """The look after a step that sets its block on others: a block lying on them more than AIMED from where
        the step aimed (let go above a support's edge, say) is in its place by the net but not as the
        demonstration left it, and no move of the net's can say so (on red is on red); so the hand takes it
        again where it lies and sets it down square, once. Left as it is when it is not on its supports (the
        look says the rest), out of reach, or slips; and in a scene's grounded net, whose wide lens reads a tall
        stack's blocks a few tenths of a block apart from look to look."""
        dst = self._net.places.get(dst_place)
        if dst is None or dst.table_spot or self._grounding is not None:
            return  # (on the table, a block off its aim is off its place: OutsideNet, put back by the schemas)
        blocks = self._look()
        block = next((b for b in blocks if _name(b.block.colour) == _name(colour)), None)
        if block is None or block.world[2] < BLOCK or self._place_of(block.block.state) != dst_place:
            return  # (a block that came down on others than its step's: not its place; the look says the rest)
        here = np.array(block.world)
        try:
            goal = self._goal(dst, block, blocks, here)
        except ExecutionError:
            return
        off = abs(float(here[0] - goal[0])) / BLOCK
        if off <= AIMED:
            return
        over = np.array([0.0, 0.0, 0.03])
        try:
            self.arm.plan_path(np.vstack([grasp_point(here) + [0, 0, 0.06], grasp_point(here), grasp_point(here) + over,
                                          grasp_point(goal) + over, grasp_point(goal)]), record=False)
            self._pick(colour, here, blocks, lift=0.03)
            self.arm.move_to(grasp_point(goal) + over, 0.6, holding=colour)
            self.arm.place(goal, holding=colour)
        except (Unreachable, Slipped, ExecutionError) as exc:
            log.info("%s: the %s block %.2f blocks off its aim left as it is: %s", t.id, colour, off, exc)
            self.arm.release_and_rise()
            self.arm.park()
            return
        self.arm.park()
        self._squared = f"the {colour} block lay {off:.2f} blocks off its aim on its support: taken again and set down square"
        log.info("%s: %s", t.id, self._squared)

    def _pick(self, colour: str, centre: np.ndarray, blocks: list[Seen], lift: float = LIFT) -> np.ndarray:
        """Take the block with the fingers, checked; when it slips, look again (the camera) and take it again."""
        for attempt in range(REGRASPS + 1):
            try:
                self.arm.pick(colour, centre, lift=lift)
                return centre
            except Slipped as exc:
                if attempt == REGRASPS:
                    raise ExecutionError(f"the {colour} block slipped from the fingers {attempt + 1} times: {exc}")
                self.regrasps += 1
                log.info("the %s block slipped (%s): taking it again", colour, exc)
                self.arm.release_and_rise()
                centre = self._find(colour, centre)
        return centre

    def _carry(self, colour: str, grips: np.ndarray, goal: np.ndarray, t: Any, seconds: float) -> None:
        """Along the path with the block; one that slips on the way is found by the camera, taken again where it
        fell, and carried on to the goal with the motion generated again from there."""
        for attempt in range(REGRASPS + 1):
            try:
                self.arm.follow(grips, seconds, holding=colour)
                return
            except Slipped as exc:
                if attempt == REGRASPS:
                    raise ExecutionError(f"the {colour} block slipped from the fingers on the way: {exc}")
                self.regrasps += 1
                log.info("the %s block slipped on the way (%s): taking it again", colour, exc)
                self.arm.release_and_rise()
                here = self._find(colour, None)
                self._pick(colour, here, [])
                lift = np.array([0.0, 0.0, LIFT])
                path = self._motion.generate(t.kind, here + lift, goal + lift, samples=60)
                grips = block_path_to_grip(np.asarray(path, float))

    def _find(self, colour: str, near: np.ndarray | None) -> np.ndarray:
        """Where the camera sees the ``colour`` block now (with the arm parked out of its view)."""
        self.arm.park()
        found = [s for s in self._look() if _name(s.block.colour) == colour]
        if not found:
            raise ExecutionError(f"the camera no longer sees the {colour} block")
        here = np.array(found[0].world)
        here[2] = max(here[2], BLOCK / 2)
        if not in_workspace(grasp_point(here)):
            raise ExecutionError(f"the {colour} block fell out of the arm's reach, at {np.round(here, 3).tolist()}")
        return here

    def _goal(self, dst: Any, moved: Seen, blocks: list[Seen], start: np.ndarray) -> np.ndarray:
        x = self._vision.location_x(dst.location)
        if x is None:
            raise ExecutionError(f"the vision model does not know where location {dst.location!r} is")
        gx = x * BLOCK
        if dst.relation == "none" and dst.location == (moved.block.state.location if moved.block.state else None):
            return start + np.array([0.15 * BLOCK, 0, 0])  # a tap: a nudge that keeps the state
        others = [b for b in blocks if b is not moved]
        supports = [b for b in others if abs(b.world[0] - gx) < NEAR * BLOCK]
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

    # ------------------------------------------------------------- pictures
    def layout_from_picture(self, image: Any) -> dict[str, np.ndarray]:
        """A start layout that matches a picture: the blocks' colours, positions and stacking, as seen."""
        blocks = sorted(self._vision.blocks_in_image(image), key=lambda b: b.position[1] if b.position else 0.0)
        layout: dict[str, np.ndarray] = {}
        for b in blocks:
            colour = _name(b.colour)
            if colour not in COLOURS:
                raise ExecutionError(f"the picture shows a {b.colour} block; the simulator has {', '.join(COLOURS)}")
            if b.position is None:
                raise ExecutionError(f"the vision gives no position for the {b.colour} block of the picture")
            x = b.position[0] * BLOCK
            level = max(0, int(round(b.position[1] - 0.5)))
            below = [p for p in layout.values() if abs(p[0] - x) < NEAR * BLOCK]
            z = (max(p[2] for p in below) + BLOCK) if (level and below) else BLOCK / 2
            layout[colour] = np.array([x, 0.0, z + 0.0005])
        return layout

"""What a stage implementation is: the objects that plugins hand to the core.

A plugin registers named :class:`Implementation` s through the per-stage hooks in
:mod:`demonet.contract.hookspecs`; each one's ``factory(options)`` builds an object that
follows the stage's protocol below. The core checks the object against the
protocol when it builds it, so a plugin returning the wrong thing is named
with its distribution instead of failing later.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol, runtime_checkable

from .stages import Method, StageSpec

from .messages import DemoBoundary, Frame, MotionEvent, MotionSegment, Observations, PlanReply, State

@dataclass(frozen=True)
class Implementation:
    """One named implementation of a stage, as a plugin offers it.

    ``factory`` is called with a dict of options (from the CLI or a launch file)
    and returns the stage object. ``summary`` is one line for ``demonet plugins``. ``provides``: the typed
    capabilities the object has beyond its stage's protocol (a robot's :class:`World`, :class:`Looks`,
    :class:`Scenes`, :class:`Films`), declared here and checked when the object is built.
    """

    name: str
    factory: Callable[[dict[str, Any]], Any]
    summary: str = ""
    # filled in by the plugin manager:
    stage: str = ""
    plugin: str = ""
    distribution: str = ""
    version: str = ""
    provides: tuple[type, ...] = ()  # the object's capabilities beyond its stage's protocol (a robot's World, ...)


@dataclass(frozen=True)
class Command:
    """A ``demonet`` subcommand a plugin adds (hook ``demonet_commands``): ``demonet NAME ...``.

    ``arguments(parser)`` adds its options to its ``argparse`` parser; ``run(args)`` carries it out and returns
    the exit code. Errors a user can fix are raised as ``ValueError``/``OSError`` (one line, exit 1), as the
    core's own commands do.
    """

    name: str
    help: str
    arguments: Callable[[Any], None]
    run: Callable[[Any], int]


@runtime_checkable
class Source(Protocol):
    """Produces frames. ``live`` sources (a webcam) are read latest-frame-first;
    others (a file, a recording) are played with back-pressure so no frame is lost."""

    live: bool

    def frames(self) -> Iterator[Frame]: ...


@dataclass(frozen=True)
class Block:
    """One block a vision sees in a still picture.

    ``colour``: its object label (what the model calls it). ``pixel``: its centre in the image;
    ``base_pixel``: the middle of its bottom edge (where it stands; what a robot aims at). ``position``:
    (x, y) in block widths in the table frame, x from the image's vertical centre line, y up from the
    table line to the block's centre, None when the vision does not measure it. ``state``: its state
    (location label, relation), None when it is in none (held, or not at rest)."""

    colour: str
    pixel: tuple[float, float]
    base_pixel: tuple[float, float]
    position: tuple[float, float] | None
    state: State | None


@runtime_checkable
class Vision(Protocol):
    """Frames in, per-frame observations out (tracked objects, states, finished motion segments); still
    pictures in, blocks out. :mod:`demonet.perception.vision` is a toolkit that does all of it for a vision that
    supplies only its labellers; a vision may also be written from scratch against this protocol."""

    def process(self, frame: Frame) -> Observations: ...

    def blocks_in_image(self, image: Any) -> list[Block]:
        """Every block of a still picture (a path or a BGR array): for planning from pictures, and for a
        robot that looks at its work."""
        ...

    def location_x(self, label: str) -> float | None:
        """Where a location label of this vision's model is (block widths, the table frame), None if
        it has no such location: a robot turns a place into a target with it."""
        ...

    def save(self, model_dir: Path) -> None: ...

    def load(self, model_dir: Path) -> None: ...


@runtime_checkable
class Motion(Protocol):
    """Motion segments in, motion events with a stable kind out; generates a kind's motion to a new goal."""

    def identify(self, segment: MotionSegment, demo: str, index: int) -> MotionEvent: ...

    def generate(self, kind: str, start: Any, goal: Any, samples: int = 100) -> Any: ...

    def save(self, model_dir: Path) -> None: ...

    def load(self, model_dir: Path) -> None: ...


@runtime_checkable
class Learner(Protocol):
    """Motion events in, net updates out (the paper's five steps are the default)."""

    def begin(self, boundary: DemoBoundary) -> bool: ...

    def observe(self, event: MotionEvent) -> bool:
        """Apply one motion event; True when the net changed."""
        ...

    @property
    def net(self) -> Any: ...


@runtime_checkable
class Planner(Protocol):
    """A net and two markings in, the shortest firing sequences out. The final marking is exact (every place
    it does not name empty); a planner that also plans partial goals takes a keyword ``goal`` ("exact", or
    "at-least": the places named hold at least those tokens, the others are free — ``demonet.domain.planning.GOALS``),
    which the core passes only when a partial goal is asked for."""

    def plan(
        self, net: Any, initial: dict[str, int], final: dict[str, int], budget: "Budget"
    ) -> PlanReply: ...


@runtime_checkable
class Robot(Protocol):
    """Carries out one plan step at a time and says what happened, and says what it sees. The loop over a plan
    (look, compare the marking, re-plan) is the core's (:mod:`demonet.runtime.executor`), and so is imitation from
    pictures (:mod:`demonet.usecases.imitate`); a robot only does steps and looks.

    ``observe()`` is the marking it sees now, or None when it cannot look (a blind robot: the executor takes an
    acknowledged step as done and a failed one as not done); it raises :class:`OutsideNet` when what it sees
    is no marking of the net. What else a robot can do it declares, as typed capabilities
    (``Implementation(..., provides=(World, Looks, ...))``, below), never found by looking for a method: a
    robot that talks to hardware over the caller's zenoh session declares :class:`OnBus`."""

    def execute_step(self, step: "PlanStep") -> "StepResult": ...

    def observe(self) -> dict[str, int] | None: ...


class OutsideNet(RuntimeError):
    """What a robot sees is no marking of its net: a block in a state no demonstration showed, or held, or
    (``exchanged``) blocks that exchanged places since its last look, which a net whose places count blocks
    cannot tell apart. ``block``: the colour of a block the robot takes to be off its place although the
    vision names one (set down too far from where its step aimed), which a situation then shows as not in
    place. Raised by ``Robot.observe``; passed through the guard unchanged."""

    def __init__(self, message: str, exchanged: bool = False, block: str = ""):
        super().__init__(message)
        self.exchanged = exchanged
        self.block = block


# ------------------------------------------------------------------ a robot's capabilities
# Declared by the robot's Implementation (``provides``) and checked when it is built; found with
# :func:`capability`. A capability is a protocol of its own: the core calls only what it declares.


@runtime_checkable
class World(Protocol):
    """A simulated world the robot works in (the simulator): it films a scenario's demonstration, sets the
    blocks up as a start picture (or a scenario, or a situation) has them, makes things go wrong on purpose
    (faults) and tells the ground truth."""

    def demonstrate(self, scenario: str, out: str | Path, size: str | None = None,
                    conditions: Any = None) -> dict[str, Path]:
        """Film ``scenario`` (a name or a YAML file) to ``out``: video, pictures, ground truth."""
        ...

    def set_up(self, initial: Any, final: Any, *, scenario: str | None = None, resume: Any = None,
               scene: bool = False) -> None:
        """Put the blocks where the start picture has them (or ``scenario``'s start, or where a
        :class:`~demonet.usecases.situation.Situation` had them, ``resume``), and keep the goal picture's
        layout for :meth:`truth`. ``scene``: the model is grounded for the scene (a wide lens)."""
        ...

    def inject(self, faults: list[str], seed: int | None = None, steps: int = 3) -> list[str]:
        """Faults, ``KIND@STEP`` items (or ``random`` with ``seed``, at one of ``steps``), the world will make
        happen in the next imitation; returns them as ``KIND@STEP`` (a random one drawn), a ``ValueError``
        naming the kinds for anything else."""
        ...

    def faults_done(self) -> list[dict[str, Any]]:
        """What the faults did so far (kind, step, transition, what)."""
        ...

    def truth(self) -> tuple[bool, dict[str, Any]]:
        """Whether every block is where the goal picture has it (and level), with a report per block."""
        ...

    def truth_position(self, colour: str) -> tuple[float, float, float] | None:
        """Where a block really is (metres), None if the world has no such block."""
        ...


@runtime_checkable
class Looks(Protocol):
    """A robot with a camera that measures what it sees: every block with its position (block widths, the
    table frame), for grounding a scene again from what it sees and for the situation it reports."""

    def look(self) -> list[Block]: ...

    def measure(self, image: Any) -> list[Block]:
        """A still picture's blocks, measured as this robot's camera would (its lens)."""
        ...


@runtime_checkable
class Scenes(Protocol):
    """A robot that carries out the steps of a net given to it (a lifted model grounded for one scene,
    :class:`demonet.domain.lifted.Grounding`), not only of the model it was built with."""

    def use_net(self, net: Any, grounding: Any = None) -> None: ...


@runtime_checkable
class Films(Protocol):
    """A robot whose camera films what it does."""

    def film(self, out: Path) -> dict[str, Any]:
        """Write the film of the work so far to ``out`` (imitation.mp4, imitation-final.png); returns fields
        for the result (``video``, ...)."""
        ...

    def snapshot(self, path: Path) -> None:
        """A picture of what the camera sees now."""
        ...


@runtime_checkable
class ChecksReach(Protocol):
    """A robot that can tell before it moves whether it reaches a whole plan: ``check_plan(steps)`` follows the
    steps through the world as it sees it now (each block where the step before left it) and returns "" when
    the arm reaches every grasp, carry and place, else one line naming the first step it cannot do, the block
    and the spot. The core's executor asks it before the first step and before each re-planned plan, and a
    refused plan moves nothing."""

    def check_plan(self, steps: list[Any]) -> str: ...


@runtime_checkable
class OnBus(Protocol):
    """A robot that talks to its hardware over zenoh: the robot stage (or ``demonet imitate``) hands it its own
    session on the cell (``attach_bus``) before the first step, and ``close()`` when it is done with it (what
    the robot opened itself it closes there)."""

    def attach_bus(self, bus: Any) -> None: ...

    def close(self) -> None: ...


# ------------------------------------------------------------------ a vision's capability
@runtime_checkable
class Prefetches(Protocol):
    """A vision that may begin a frame's work before its turn. When the next frame of a file or recording is
    already waiting, the vision stage's runner hands it to ``prefetch`` before it calls ``process`` for the frame
    before it, the very object ``process`` will be given next (live frames that arrive one at a time are not
    prefetched). It is a hint: whatever the vision begins must not depend on the frames before it, and
    ``process`` must return the same whether or not ``prefetch`` came (the toolkit's segmentation begins the
    part of a frame's segmentation that needs no earlier frame in a worker process). An exception in it
    is logged and prefetching stops; the frame is then processed as usual."""

    def prefetch(self, frame: Frame) -> None: ...


# ------------------------------------------------------------------ a planner's capability
@runtime_checkable
class PartialGoals(Protocol):
    """A planner that plans partial goals: ``plan(net, initial, final, budget, goal="at-least")`` reaches a
    marking in which every place ``final`` names holds at least its tokens, the others free (``goal="exact"``,
    the default, is the whole marking). A planner that does not declare it is asked exact goals only, and a
    partial one is refused for it (:func:`demonet.domain.planning.plan_goal`)."""

    def plan(self, net: Any, initial: Any, final: Any, budget: Any, goal: str = "exact") -> Any: ...


# ------------------------------------------------------------------ a learner's capability
@runtime_checkable
class Grounds(Protocol):
    """A learner whose model is of a kind of block, not of named ones (the ``lifted`` learner): it grounds
    the model for a scene, the blocks of a start and a goal picture (:class:`~demonet.contract.interfaces.Block`
    lists), as a net over those blocks and the table spots they need. ``partial``: the goal picture is a
    partial goal (``--goal at-least``): the blocks it shows where and as it shows them, the others free."""

    def ground(self, start: Any, goal: Any, partial: bool = False) -> Any: ...


CAPABILITIES: dict[str, type] = {"World": World, "Looks": Looks, "Scenes": Scenes, "Films": Films,
                                 "ChecksReach": ChecksReach, "OnBus": OnBus, "Grounds": Grounds, "PartialGoals": PartialGoals,
                                 "Prefetches": Prefetches}


def capability(obj: Any, cap: type) -> Any:
    """``obj`` if its implementation declares ``cap`` (``Implementation.provides``; the object was checked
    against it when it was built), else None."""
    return obj if cap in tuple(getattr(obj, "provides", ()) or ()) else None


@dataclass
class Budget:
    """How far a planner may search before it must say it ran out."""

    max_states: int = 1_000_000
    max_seconds: float = 60.0
    max_plans: int = 16


@dataclass
class PlanStep:
    """One transition to fire, with what the executor needs to carry it out."""

    transition: str
    inputs: dict[str, int]
    outputs: dict[str, int]
    kind: str = ""
    model_dir: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    id: str = ""  # an idempotency key ("" none): the same id is the same attempt, sent again after a crash;
    # a robot that can tell (the hardware bridge) carries out an attempt it already did only once


@dataclass
class StepResult:
    ok: bool
    message: str = ""
    observed_marking: dict[str, int] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


# One declaration per stage (demonet.contract.stages): its protocol, its hook (demonet_<stage>_implementations),
# its runner, the methods the core checks on every call (what each returns; which may take long), and the keys of
# the key-space (demonet.contract.keyspace) its runner is wired to. The stages' names and order, PROTOCOLS,
# demonet.runtime.guard's RETURNS and PATIENT and demonet.runtime.runners' RUNNERS come from it.
_RUNNERS = "demonet.runtime.runners"
STAGE_SPECS: tuple[StageSpec, ...] = (
    StageSpec("source", Source, f"{_RUNNERS}.source:SourceRunner", (Method("frames", patient=True),),
              subscribes=("observations",), publishes=("frames",)),  # the vision's observations: credit
    StageSpec("vision", Vision, f"{_RUNNERS}.vision:VisionRunner", (
        Method("process", Observations), Method("blocks_in_image", list),
        Method("location_x", (float, int, type(None))), Method("save"), Method("load")),
        subscribes=("frames",), answers=("observation_log",), publishes=("observations",)),
    StageSpec("motion", Motion, f"{_RUNNERS}.motion:MotionRunner", (
        Method("identify", MotionEvent), Method("generate"), Method("save"), Method("load")),
        subscribes=("observations",), answers=("motion_log",), publishes=("motions",), asks=("observation_log",)),
    StageSpec("learner", Learner, f"{_RUNNERS}.learner:LearnerRunner", (Method("begin", bool), Method("observe", bool)),
              subscribes=("motions",), answers=("net",), publishes=("net",), asks=("motion_log",), lease="learner"),
    StageSpec("planner", Planner, f"{_RUNNERS}.planner:PlannerRunner", (Method("plan", PlanReply, patient=True),),
              answers=("plan",), publishes=("plans",), asks=("net",)),
    StageSpec("robot", Robot, f"{_RUNNERS}.robot:RobotRunner", (
        Method("execute_step", StepResult, patient=True),
        Method("observe", (dict, type(None)), patient=True)),  # None: it cannot see now
        answers=("execute",), publishes=("steps",), lease="robot"),
)
SPECS: dict[str, StageSpec] = {s.name: s for s in STAGE_SPECS}
STAGES: tuple[str, ...] = tuple(SPECS)
PROTOCOLS: dict[str, type] = {s.name: s.protocol for s in STAGE_SPECS}

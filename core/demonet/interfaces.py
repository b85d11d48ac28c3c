"""What a stage implementation is: the objects that plugins hand to the core.

A plugin registers named :class:`Implementation` s through the per-stage hooks in
:mod:`demonet.hookspecs`; each one's ``factory(options)`` builds an object that
follows the stage's protocol below. The core checks the object against the
protocol when it builds it, so a plugin returning the wrong thing is named
with its distribution instead of failing later.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol, runtime_checkable

from .messages import (
    DemoBoundary,
    Frame,
    MotionEvent,
    MotionSegment,
    Observations,
    PlanReply,
    State,
)

STAGES = ("source", "vision", "motion", "learner", "planner", "robot")


@dataclass(frozen=True)
class Implementation:
    """One named implementation of a stage, as a plugin offers it.

    ``factory`` is called with a dict of options (from the CLI or a launch file)
    and returns the stage object. ``summary`` is one line for ``demonet plugins``.
    """

    name: str
    factory: Callable[[dict[str, Any]], Any]
    summary: str = ""
    # filled in by the plugin manager:
    stage: str = ""
    plugin: str = ""
    distribution: str = ""
    version: str = ""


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
    pictures in, blocks out. :mod:`demonet.vision` is a toolkit that does all of it for a vision that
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
    "at-least": the places named hold at least those tokens, the others are free — ``demonet.planning.GOALS``),
    which the core passes only when a partial goal is asked for."""

    def plan(
        self, net: Any, initial: dict[str, int], final: dict[str, int], budget: "Budget"
    ) -> PlanReply: ...


@runtime_checkable
class Robot(Protocol):
    """Carries out one plan step at a time and says what happened. The loop over a plan (look, compare
    the marking, re-plan) is the core's (:mod:`demonet.executor`); a robot only does steps.

    Optional: ``observe() -> dict[str, int]``, the marking it sees now (a robot without one is blind:
    the executor takes an acknowledged step as done and a failed one as not done); ``attach_bus(bus)``,
    to talk to hardware over the robot stage's own zenoh session."""

    def execute_step(self, step: "PlanStep") -> "StepResult": ...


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


PROTOCOLS: dict[str, type] = {
    "source": Source,
    "vision": Vision,
    "motion": Motion,
    "learner": Learner,
    "planner": Planner,
    "robot": Robot,
}

"""Typed, schema-versioned messages for every key of the cell's key-space.

Messages are msgspec structs encoded as MessagePack: strict validation on receipt,
no pickle, and raw ``bytes`` fields for images (a frame travels as header + bytes,
never as a JSON list). Every struct carries ``schema``; a receiver rejects a
message whose schema it does not know instead of misreading it.

``decode(kind, payload)`` raises :class:`MalformedMessage` with a one-line reason;
stages log it and drop the message (see ``demonet.runtime.runners``).
"""

from __future__ import annotations

from typing import Literal, Union

import msgspec

SCHEMA = 1


class MalformedMessage(ValueError):
    """A payload that does not decode to the message type expected on its key."""


class Msg(msgspec.Struct, kw_only=True, omit_defaults=False, forbid_unknown_fields=True):
    schema: int = SCHEMA


# --------------------------------------------------------------------- frames
class Frame(Msg, tag="frame"):
    """One camera image. ``encoding``: ``bgr8`` (raw, height*width*3 bytes), ``jpeg`` or ``png``.

    ``eos`` marks the end of a stream (a video or recording ran out): it has no data.
    ``demo`` names the demonstration the frame belongs to (the video's stem). ``stream`` identifies one
    playing of it (a source draws a new one each time it starts a demonstration; a re-sent stream keeps
    its own): ``seq`` counts from 0 within a stream, and the same demonstration played twice is two
    streams, so two demonstrations.
    """

    camera: str
    seq: int
    stamp: float
    width: int
    height: int
    encoding: str
    data: bytes
    demo: str = ""
    eos: bool = False
    stream: str = ""


# ---------------------------------------------------------------- observations
class State(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """An object state: a location cluster and the relation to other objects.

    ``relation`` is one of ``none``, ``above`` (something is above it), ``below``
    (something is below it) or ``both``. ``location`` is a location-cluster label;
    ``under``/``on`` name the location labels of what is above/below, so that the
    executor can work out a goal from a place's meaning.
    """

    location: str
    relation: Literal["none", "above", "below", "both"] = "none"

    @property
    def key(self) -> str:
        return f"{self.location}|{self.relation}"

    def describe(self) -> str:
        words = {"none": "", "above": ", under", "below": ", on", "both": ", between"}
        return f"{self.location}{words[self.relation]}"


class TrackedObject(msgspec.Struct, forbid_unknown_fields=True):
    id: int
    colour: str
    centroid: tuple[float, float]
    bbox: tuple[float, float, float, float]
    moving: bool = False
    state: State | None = None


class Region(msgspec.Struct, forbid_unknown_fields=True):
    """A region of the frame the vision saw that is no block: the demonstrator's (``kind`` "demonstrator"), or
    one that stood out from the background and was rejected, with ``why`` ("too small", "too grey").
    ``bbox``: x, y, width, height in the frame's pixels."""

    kind: Literal["demonstrator", "rejected"]
    bbox: tuple[float, float, float, float]
    why: str = ""


class TrajectoryPoint(msgspec.Struct, array_like=True):
    t: float
    x: float
    y: float


class ObjectChange(msgspec.Struct, forbid_unknown_fields=True):
    """One object's state before and after a motion."""

    object: str
    before: State
    after: State


class MotionSegment(msgspec.Struct, forbid_unknown_fields=True):
    """A finished motion as the vision saw it: the moved object, its path, every state change."""

    object: str
    trajectory: list[TrajectoryPoint]
    changes: list[ObjectChange]


class Observations(Msg, tag="observations"):
    """Per frame: the tracked objects; when a motion just ended, the segment."""

    camera: str
    seq: int
    stamp: float
    objects: list[TrackedObject]
    demo: str = ""
    segment: MotionSegment | None = None
    eos: bool = False
    initial: list[ObjectChange] | None = None  # first resting states of a demo (before == after)
    error: str = ""  # the vision failed on this frame (and says why): a file source stops, it does not wait
    stream: str = ""  # the frame's stream (a source takes credit only from its own)
    regions: list[Region] = []  # what else the vision saw in the frame (the overlay of ``demonet look``)


class ObservationsLog(Msg, tag="observations_log"):
    """The vision stage's recent observations that matter downstream — a demonstration's start, each
    finished motion, its end — oldest first (the answer on ``observations/log``): what a motion stage
    that was down catches up from."""

    observations: list[Observations]


# --------------------------------------------------------------------- motions
class MotionEvent(Msg, tag="motion"):
    """A finished motion with its kind: what the learner turns into a transition firing.

    ``kind`` is the motion stage's cluster id (stable once issued); ``changes`` lists
    every object's state before and after, the moved object included.
    """

    demo: str
    index: int
    object: str
    kind: str
    changes: list[ObjectChange]
    trajectory: list[TrajectoryPoint] = []
    duration: float = 0.0


class DemoBoundary(Msg, tag="demo"):
    """Start or end of a demonstration; at start, every object's resting state."""

    demo: str
    edge: Literal["start", "end"]
    states: list[ObjectChange] = []
    motions: int = 0


MotionMsg = Union[MotionEvent, DemoBoundary]


class MotionLog(Msg, tag="motion_log"):
    """Every motion message the motion stage has sent, in order (the answer on ``motions/log``):
    what a learner that missed some (restarted, or cut off for longer than a zenoh lease) catches up from."""

    messages: list[MotionMsg]


# ------------------------------------------------------------------------- net
class NetArc(msgspec.Struct, array_like=True):
    place: str
    weight: int


class NetPlace(msgspec.Struct, forbid_unknown_fields=True):
    id: str
    location: str
    relation: str
    meaning: str


class NetTransition(msgspec.Struct, forbid_unknown_fields=True):
    id: str
    kind: str
    label: str
    inputs: list[NetArc]
    outputs: list[NetArc]
    moved: list[str] = []  # [place before, place after] of the moved object


class NetMsg(Msg, tag="net"):
    """The learned net as it stands (also the answer to a query on the net key)."""

    revision: int
    places: list[NetPlace]
    transitions: list[NetTransition]
    initial_marking: dict[str, int] = {}


# ------------------------------------------------------------------------ plan
Goal = Literal["exact", "at-least"]
"""What a final marking asks: ``exact`` — the whole marking, every place it does not name empty;
``at-least`` — the places it names hold at least those tokens, the others are free (a partial goal)."""


class PlanRequest(Msg, tag="plan_request"):
    """Plan from ``initial_marking`` to ``final_marking``; ``goal``: ``exact`` (the default: the final marking
    is the whole marking, every place it does not name empty) or ``at-least`` (the places it names hold at
    least those tokens, the others are free). A request without ``goal`` (sent before it existed) is exact."""

    initial_marking: dict[str, int]
    final_marking: dict[str, int]
    planner: str = ""
    max_plans: int = 16
    max_states: int = 1_000_000
    max_seconds: float = 60.0
    goal: Goal = "exact"


class PlanReply(Msg, tag="plan_reply"):
    """A plan, or why there is none; ``goal``: the goal it was planned for (``exact`` or ``at-least``, as asked:
    an at-least plan ends in a marking that covers ``final_marking``, not one equal to it)."""

    ok: bool
    error: str = ""
    initial_marking: dict[str, int] = {}
    final_marking: dict[str, int] = {}
    plan: list[str] = []
    shortest_plans: list[list[str]] = []
    shortest_plans_truncated: bool = False
    planner: str = ""
    states_explored: int = 0
    seconds: float = 0.0
    goal: Goal = "exact"


# ----------------------------------------------------------------------- robot
class ExecuteRequest(Msg, tag="execute"):
    """Carry ``plan`` out. ``initial``/``goal``: the markings it starts from and should reach (default:
    what the robot sees, or the net's initial marking; where the plan leads). ``model_dir`` may only name
    the model the robot stage was started with (anything else is refused). ``id``: the client's name for
    this request (a fresh one per plan, e.g. a UUID): the robot stage journals a request with an id, and
    the same id sent again — after the robot stage was restarted mid-plan, or a reply was lost — goes on
    where it stopped (no step carried out twice) or is answered again if it had finished. The same id
    with another plan is refused. ``goal_mode``: ``exact`` (the default) or ``at-least`` — how ``goal`` is
    met (the places it names hold at least those tokens, the others free), in the re-plans and at the end."""

    plan: list[str]
    model_dir: str = ""
    initial: dict[str, int] = {}
    goal: dict[str, int] = {}
    id: str = ""
    goal_mode: Goal = "exact"


class ExecuteReply(Msg, tag="execute_reply"):
    ok: bool
    error: str = ""
    steps_done: int = 0
    final_marking: dict[str, int] = {}
    replans: int = 0
    steps: list[str] = []  # one line per step or re-plan, in order


class StepEvent(Msg, tag="step"):
    """What a robot does with a plan, as it does it (published on ``robot/steps``, for watchers): a step
    (``transition`` fired, ``ok``, ``message``, the marking seen and the one the net expected), a re-plan
    (``replan``: the new plan, from ``marking_seen``), or the run's end (``done``; ``ok``: the goal was
    reached; ``message``: what went wrong)."""

    robot: str
    index: int  # 1-based, counting steps and re-plans alike
    transition: str = ""
    ok: bool = True
    message: str = ""
    marking_seen: dict[str, int] = {}
    marking_expected: dict[str, int] = {}
    replan: list[str] | None = None
    done: bool = False


class StageState(msgspec.Struct, forbid_unknown_fields=True):
    """One stage of a launch: ``state`` is ``running``, ``restarting``, ``done`` (a source that finished)
    or ``given up``; ``exits`` its exit codes so far (negative: the signal that killed it)."""

    name: str
    state: str
    pid: int = 0
    starts: int = 0
    exits: list[int] = []
    message: str = ""


class LaunchStatus(Msg, tag="launch_status"):
    """What ``demonet launch`` on a host runs (the answer on ``launch/<host>``); ``given_up``: stages given
    up on by this launch or by one before it on the host (kept in the model folder's launch-state.json,
    since a launcher that gives up exits and its service manager starts a new one)."""

    host: str
    stages: list[StageState]
    given_up: list[StageState] = []


class HwTrajectory(Msg, tag="hw_trajectory"):
    """A joint trajectory for a hardware arm bridge: ``positions[i]`` (rad, in ``joints`` order) at
    ``times[i]`` (s from the start); ``magnet[i]`` is the electromagnet's set-point (0..1) there."""

    step: str
    joints: list[str]
    times: list[float]
    positions: list[list[float]]
    magnet: list[float]
    id: str = ""  # the step attempt's idempotency key ("" none): a bridge that has carried out this id acks it again


class HwAck(Msg, tag="hw_ack"):
    """The bridge's answer: ``done`` only once the arm has carried the trajectory out."""

    step: str
    done: bool
    message: str = ""


_encoder = msgspec.msgpack.Encoder()
_decoders: dict[object, msgspec.msgpack.Decoder] = {}


def encode(msg: msgspec.Struct) -> bytes:
    return _encoder.encode(msg)


def decode(kind: object, payload: bytes | bytearray | memoryview):
    """Decode ``payload`` as ``kind`` (a struct type or a Union); raise MalformedMessage."""
    dec = _decoders.get(kind)
    if dec is None:
        dec = _decoders[kind] = msgspec.msgpack.Decoder(kind)
    try:
        msg = dec.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise MalformedMessage(f"not a valid {_name(kind)}: {exc}") from None
    if getattr(msg, "schema", SCHEMA) != SCHEMA:
        raise MalformedMessage(f"{_name(kind)} schema {msg.schema} is not the supported {SCHEMA}")
    return msg


ENCODING_PREFIX = "application/msgpack;demonet."


def encoding_of(msg_or_kind: object) -> str:
    """The zenoh encoding every put and reply of this message carries: the MIME type, then the message and
    its schema version, ``application/msgpack;demonet.Frame/1``. A receiver can tell what a sample is
    (``MotionEvent`` from ``DemoBoundary``, say) before decoding it."""
    cls = msg_or_kind if isinstance(msg_or_kind, type) else type(msg_or_kind)
    return f"{ENCODING_PREFIX}{cls.__name__}/{SCHEMA}"


def _name(kind: object) -> str:
    return getattr(kind, "__name__", None) or " | ".join(a.__name__ for a in kind.__args__)  # type: ignore[attr-defined]


def to_builtins(msg: msgspec.Struct) -> object:
    return msgspec.to_builtins(msg)

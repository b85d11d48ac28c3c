"""The hook specifications: everything a demonet plugin can do.

A plugin is a module registered through an entry point in the group ``demonet``
(see docs/plugins.md). It implements any of these hooks with ``@demonet.hookimpl``.
There is one group per stage; each hook is called with no arguments when the core
builds its table of implementations (``demonet plugins``, ``--impl NAME``), and
*all* results are collected: every plugin may offer several implementations of
every stage. An implementation's ``factory(options)`` must return an object that
follows the stage's protocol in :mod:`demonet.contract.interfaces`; the core checks that.

Three more hooks let plugins watch the pipeline without being a stage; two let a plugin add to the command
line: its own commands, and the correction a simulated demonstrator films for ``imitate --corrections auto``.
"""

from __future__ import annotations

import pluggy

from .interfaces import Command, Implementation

hookspec = pluggy.HookspecMarker("demonet")


# ---------------------------------------------------------------------- source
@hookspec
def demonet_source_implementations() -> list[Implementation]:
    """Sources of frames: a video file, an image, a webcam, a simulator camera, a recording.

    Called: once, when the core lists implementations. All results are collected.
    Returns: a list of :class:`Implementation`; each factory takes options such as
    ``{"path": "demo.mp4", "camera": "front"}`` and returns a :class:`~demonet.contract.interfaces.Source`.
    """


# ---------------------------------------------------------------------- vision
@hookspec
def demonet_vision_implementations() -> list[Implementation]:
    """Vision backends: frame -> tracked objects with object (colour) and state labels.

    Called: once, when the core lists implementations. All results are collected.
    Returns: a list of :class:`Implementation`; each factory takes options (for
    example ``{"model_dir": ...}`` to reuse a model's SOMs) and returns a
    :class:`~demonet.contract.interfaces.Vision`: ``process(frame) -> Observations`` for every
    frame, a :class:`~demonet.contract.messages.MotionSegment` in the observations when a
    motion ends, ``blocks_in_image(image) -> list[Block]`` for pictures (planning, a
    robot that looks) and ``location_x(label)`` for where a location is.
    :class:`demonet.perception.vision.TrackingVision` is all of it for a vision that supplies
    only a :class:`demonet.perception.vision.Labeller`.
    """


# ---------------------------------------------------------------------- motion
@hookspec
def demonet_motion_implementations() -> list[Implementation]:
    """Motion models: trajectory -> motion model, its kind, and generation to a new goal.

    Called: once, when the core lists implementations. All results are collected.
    Returns: a list of :class:`Implementation` whose factories return a
    :class:`~demonet.contract.interfaces.Motion`: ``identify(segment, demo, index) -> MotionEvent``
    (the kind id never changes once issued), ``generate(kind, start, goal)``, ``save``/``load``.
    """


# --------------------------------------------------------------------- learner
@hookspec
def demonet_learner_implementations() -> list[Implementation]:
    """Learners: motion events -> net updates. The paper's five steps are ``paper``.

    Called: once, when the core lists implementations. All results are collected.
    Returns: a list of :class:`Implementation` whose factories (options: ``model_dir``)
    return a :class:`~demonet.contract.interfaces.Learner`: ``begin(DemoBoundary)``,
    ``observe(MotionEvent) -> changed``, ``net``.
    """


# --------------------------------------------------------------------- planner
@hookspec
def demonet_planner_implementations() -> list[Implementation]:
    """Planners: net + initial and final marking -> the shortest firing sequences.

    Called: once, when the core lists implementations. All results are collected.
    Returns: a list of :class:`Implementation` whose factories return a
    :class:`~demonet.contract.interfaces.Planner`: ``plan(net, initial, final, budget) -> PlanReply``.
    A planner raises :class:`demonet.domain.petri.PlanningError` for an unreachable goal,
    an unbounded net or an exhausted budget; it never returns a wrong plan.
    """


# ----------------------------------------------------------------------- robot
@hookspec
def demonet_robot_implementations() -> list[Implementation]:
    """Robots: carry out one plan step and report the result (simulator, hardware bridge).

    Called: once, when the core lists implementations. All results are collected.
    Returns: a list of :class:`Implementation` whose factories return a
    :class:`~demonet.contract.interfaces.Robot`: ``execute_step(PlanStep) -> StepResult`` and ``observe()`` (the
    marking it sees, None: it cannot look); what else it can do it declares in ``Implementation.provides``
    (the capabilities ``World``, ``Looks``, ``Scenes``, ``Films`` of :mod:`demonet.contract.interfaces`).
    """


# -------------------------------------------------------------------- watchers
@hookspec
def demonet_net_changed(net: object, model_dir: str | None) -> None:
    """Called in the learner's process after every change of the net, once it is saved.

    Gets: the :class:`demonet.domain.petri.PetriNet` and the model folder (or None).
    Returns: nothing; every plugin that implements it is called.
    """


@hookspec
def demonet_plan_ready(reply: object) -> None:
    """Called in the planner's process with every :class:`~demonet.contract.messages.PlanReply` it sends.

    Returns: nothing; every plugin that implements it is called.
    """


@hookspec
def demonet_step_done(event: object) -> None:
    """Called in the robot's process (the robot stage, or ``demonet imitate``) with every
    :class:`~demonet.contract.messages.StepEvent` of a plan being carried out: each step, each re-plan, the end.

    Returns: nothing; every plugin that implements it is called.
    """


# ------------------------------------------------------------ the command line
@hookspec
def demonet_commands() -> list[Command]:
    """Subcommands a plugin adds to ``demonet`` (the simulation kit adds ``demonstrate`` and ``demo``).

    Returns: a list of :class:`~demonet.contract.interfaces.Command`; every plugin's are added. A name the
    core or another plugin already has is refused with a warning (the first one stays).
    """


@hookspec(firstresult=True)
def demonet_film_correction(situation_dir: str, out: str) -> dict | None:
    """Film a person (a simulated demonstrator) putting right the situation an imitation stopped in
    (``situation_dir/situation.json``), for ``imitate --corrections auto``, which then learns the film.

    Returns: what was filmed (``{"video": PATH, ...}``), or None if this plugin cannot; the first answer wins.
    """

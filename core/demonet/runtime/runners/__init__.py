"""The stages' runners, one module a stage, each named by its stage's declaration (``StageSpec.runner`` in
:data:`demonet.contract.interfaces.STAGE_SPECS`), which also gives the keys it is wired to; :mod:`.base` is what they
share (the loop, the wiring, typed options)."""

from __future__ import annotations

from demonet.contract.interfaces import STAGE_SPECS
from .base import NoOptions, Options, StageRunner
from .learner import LearnerRunner
from .motion import MotionRunner
from .planner import CAP_PLANS, CAP_SECONDS, CAP_STATES, LIMITS, MAX_TOKENS, PlannerOptions, PlannerRunner, capped, \
    marking_problem
from .robot import RobotOptions, RobotRunner
from .source import SourceOptions, SourceRunner
from .vision import VisionRunner, end_of_stream

# each stage's runner, as its declaration names it
RUNNERS: dict[str, type[StageRunner]] = {s.name: s.load_runner() for s in STAGE_SPECS}

__all__ = ["CAP_PLANS", "CAP_SECONDS", "CAP_STATES", "LIMITS", "MAX_TOKENS", "RUNNERS", "LearnerRunner",
           "MotionRunner", "NoOptions", "Options", "PlannerOptions", "PlannerRunner", "RobotOptions", "RobotRunner",
           "SourceOptions", "SourceRunner", "StageRunner", "VisionRunner", "capped", "end_of_stream",
           "marking_problem"]

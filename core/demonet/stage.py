"""The stage runtime, as it has always been imported: the runners now live one a module in
:mod:`demonet.runtime.runners` (with what they share in :mod:`demonet.runtime.runners.base`); this module
names them where plugins, tests and commands have found them."""

from __future__ import annotations

from .runtime.runners import (CAP_PLANS, CAP_SECONDS, CAP_STATES, LIMITS, MAX_TOKENS, RUNNERS, LearnerRunner,
                              MotionRunner, NoOptions, Options, PlannerOptions, PlannerRunner, RobotOptions,
                              RobotRunner, SourceOptions, SourceRunner, StageRunner, VisionRunner, capped,
                              end_of_stream, marking_problem)

__all__ = ["CAP_PLANS", "CAP_SECONDS", "CAP_STATES", "LIMITS", "MAX_TOKENS", "RUNNERS", "LearnerRunner",
           "MotionRunner", "NoOptions", "Options", "PlannerOptions", "PlannerRunner", "RobotOptions", "RobotRunner",
           "SourceOptions", "SourceRunner", "StageRunner", "VisionRunner", "capped", "end_of_stream",
           "marking_problem"]

"""demonet: learn a Petri net of a task from videos of it, plan with it, have a robot carry it out.

The public surface of the core; everything else is in single-purpose modules.
"""

from __future__ import annotations

from .interfaces import Block, Budget, Implementation, PlanStep, StepResult
from .petri import PetriNet, PlanningError
from .plugins import PluginManager, hookimpl

__version__ = "0.1.0"

__all__ = [
    "Block",
    "Budget",
    "Implementation",
    "PetriNet",
    "PlanStep",
    "PlanningError",
    "PluginManager",
    "StepResult",
    "hookimpl",
]

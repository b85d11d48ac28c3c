"""demonet: learn a Petri net of a task from videos of it, plan with it, have a robot carry it out.

The public surface of the core; everything else is in single-purpose modules.
"""

from __future__ import annotations

import os as _os

# OpenCV's decoders (every format it reads: TIFF, WebP, BMP, ...) refuse a picture past this many pixels, from its
# header, before allocating it; read when cv2 loads, so set before anything imports it (= sources.MAX_PIXELS)
_os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", "40000000")
_os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # its warnings (a bogus TIFF tag) are no line of ours

from . import _moved

_moved.install()  # the old import paths (demonet.messages, demonet.bus, ...) keep working: demonet/_moved.py

from .contract.interfaces import Block, Budget, Implementation, PlanStep, StepResult
from .domain.petri import PetriNet, PlanningError
from .runtime.plugins import PluginManager, hookimpl

__version__ = "0.1.0"



def __getattr__(name: str):
    """``demonet.bus`` and the like without importing them first, as when they were this package's modules."""
    new = _moved.new_name(f"{__name__}.{name}")
    if new is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return importlib.import_module(new)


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

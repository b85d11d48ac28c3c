"""demonet-motion-dmp-ap: every observed motion as a DMP, motion kinds by affinity propagation, exemplars."""

from __future__ import annotations

from demonet import Implementation, hookimpl

from .library import DmpApMotion

__all__ = ["DmpApMotion"]


@hookimpl
def demonet_motion_implementations() -> list[Implementation]:
    return [Implementation("dmp-ap", DmpApMotion,
                           "DMP per motion, affinity propagation over DMP features, exemplar generation")]

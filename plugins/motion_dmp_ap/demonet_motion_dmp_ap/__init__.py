"""demonet-motion-dmp-ap: every observed motion as a DMP, motion kinds by affinity propagation, exemplars."""

from __future__ import annotations

from demonet import Implementation, hookimpl


def _motion(options: dict) -> object:
    from .library import DmpApMotion

    return DmpApMotion(options)


@hookimpl
def demonet_motion_implementations() -> list[Implementation]:
    return [Implementation("dmp-ap", _motion,
                           "DMP per motion, affinity propagation over DMP features, exemplar generation")]

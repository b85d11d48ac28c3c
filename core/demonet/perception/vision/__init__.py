"""A vision toolkit: segmentation, tracking, support and release, states and motion segments.

A vision stage built on it supplies only its *labellers* (a :class:`Labeller`: names for colours and
for locations) and gets the rest: ``TrackingVision(labeller, options, kind=...)`` is a complete
:class:`demonet.contract.interfaces.Vision`. The ``som`` vision is the paper's two SOMs as a labeller;
``demonet new-plugin vision NAME`` writes one with fixed hue bins. What the rules are, and why:
docs/vision.md.
"""

from __future__ import annotations

from .segment import Blob, hue_name, segment
from .toolkit import TrackingVision, UnknownColour
from .tracker import Labeller, Tracker, register_to_locations

__all__ = ["Blob", "Labeller", "Tracker", "TrackingVision", "UnknownColour", "hue_name", "register_to_locations",
           "segment"]

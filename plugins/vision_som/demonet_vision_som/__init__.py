"""demonet-vision-som: label objects by colour and states by place with two SOMs (``som``) or fixed bins and
cells (``grid``), on the core's vision toolkit (segmentation, tracking, states, motion segments)."""

from __future__ import annotations

from demonet import Implementation, hookimpl
from demonet.contract.interfaces import Prefetches

from .backend import GridLabeller, SomLabeller, grid_vision, som_vision

__all__ = ["GridLabeller", "SomLabeller", "grid_vision", "som_vision"]


@hookimpl
def demonet_vision_implementations() -> list[Implementation]:
    return [
        Implementation("som", som_vision, "the paper's vision: colour SOM -> object, location SOM + relation -> state",
                       provides=(Prefetches,)),
        Implementation("grid", grid_vision, "no SOM: fixed hue bins for objects, fixed-radius location cells for states",
                       provides=(Prefetches,)),
    ]

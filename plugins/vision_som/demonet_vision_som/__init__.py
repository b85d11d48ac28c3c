"""demonet-vision-som: segment and track blocks; label objects by colour and states by place with two SOMs."""

from __future__ import annotations

from demonet import Implementation, hookimpl

from .backend import VisionBackend, grid_vision, som_vision

__all__ = ["VisionBackend", "grid_vision", "som_vision"]


@hookimpl
def demonet_vision_implementations() -> list[Implementation]:
    return [
        Implementation("som", som_vision, "the paper's vision: colour SOM -> object, location SOM + relation -> state"),
        Implementation("grid", grid_vision, "no learning: fixed hue bins for objects, a half-block grid for states"),
    ]

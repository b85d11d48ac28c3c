"""demonet-robot-dmcontrol: a MuJoCo world (dm_control) with a NAO-style arm, a demonstrator that films
demonstrations, and the executor that carries plans out (robot implementation ``dmcontrol``)."""

from __future__ import annotations

from demonet import Implementation, hookimpl


@hookimpl
def demonet_robot_implementations() -> list[Implementation]:
    from .executor import SimRobot

    return [Implementation("dmcontrol", SimRobot,
                           "MuJoCo NAO-style arm with a magnet hand; also films demonstrations")]


@hookimpl
def demonet_source_implementations() -> list[Implementation]:
    from .camera import SimCameraSource

    return [Implementation("sim-camera", SimCameraSource,
                           "the simulator's front camera performing a scenario, live")]

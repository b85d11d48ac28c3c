"""demonet-robot-dmcontrol: a MuJoCo world (dm_control) with a NAO-style arm, a demonstrator that films
demonstrations, and the executor that carries plans out (robot implementation ``dmcontrol``). It declares the
robot capabilities a simulator has (demonet.interfaces): World, Looks, Scenes, Films, and ChecksReach (a whole
plan checked for reach before the arm stirs)."""

from __future__ import annotations

from demonet import Implementation, hookimpl
from demonet.interfaces import ChecksReach, Films, Looks, Scenes, World


def _robot(options: dict) -> object:
    from .executor import SimRobot  # MuJoCo and dm_control load only when a simulator is wanted

    return SimRobot(options)


def _camera(options: dict) -> object:
    from .camera import SimCameraSource

    return SimCameraSource(options)


@hookimpl
def demonet_robot_implementations() -> list[Implementation]:
    return [Implementation("dmcontrol", _robot, "MuJoCo NAO-style arm with a magnet hand; also films demonstrations",
                           provides=(World, Looks, Scenes, Films, ChecksReach))]


@hookimpl
def demonet_source_implementations() -> list[Implementation]:
    return [Implementation("sim-camera", _camera, "the simulator's front camera performing a scenario, live")]

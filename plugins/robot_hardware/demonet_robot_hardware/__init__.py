"""demonet-robot-hardware: the executor for a real NAO-style arm behind a bridge (robot implementation
``hardware``). Same robot interface as the simulator's; each step becomes a joint trajectory (the
same arm model and IK, from ``demonet_kit.arm``) sent over zenoh to ``demonet/<cell>/robot/hw/trajectory``."""

from __future__ import annotations

from demonet import Implementation, hookimpl
from demonet.contract.interfaces import OnBus


def _robot(options: dict) -> object:
    from .stub import HardwareRobot

    return HardwareRobot(options)


@hookimpl
def demonet_robot_implementations() -> list[Implementation]:
    return [Implementation("hardware", _robot,
                           "a real arm behind a zenoh bridge: joint trajectories out, acknowledgements in",
                           provides=(OnBus,))]

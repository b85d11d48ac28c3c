"""demonet-robot-jaco: dm_control's Kinova JACO arm with its three-finger hand (robot implementation ``jaco``), on
the NAO-style world's table, blocks and camera, grasping the blocks with its fingers under physics. It carries
out plan steps with the learned motions and looks with its camera; the imitation is the core's. It declares the
capabilities it has (demonet.contract.interfaces): World, Looks, Scenes, Films, ChecksReach."""

from __future__ import annotations

from demonet import Implementation, hookimpl
from demonet.contract.interfaces import ChecksReach, Films, Looks, Scenes, World


def _robot(options: dict) -> object:
    from .executor import JacoRobot  # MuJoCo and dm_control load only when the robot is wanted

    return JacoRobot(options)


@hookimpl
def demonet_robot_implementations() -> list[Implementation]:
    return [Implementation("jaco", _robot, "MuJoCo Kinova JACO with a three-finger hand, grasping under physics",
                           provides=(World, Looks, Scenes, Films, ChecksReach))]

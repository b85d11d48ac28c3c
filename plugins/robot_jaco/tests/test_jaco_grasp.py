"""The JACO's grasp: the three fingers hold a block under physics (no weld, no magnet, no kinematic attachment),
off the table and off a stack, set down on the table and on another block; judged by the simulator's truth."""

from __future__ import annotations

import numpy as np
import pytest

from demonet_robot_jaco.arm import JacoArmDriver, Slipped, Unreachable, grasp_point
from demonet_kit.scene import BLOCK
from demonet_robot_jaco.world import JacoWorld, WorldOptions, place_xy


@pytest.fixture
def world():
    w = JacoWorld(WorldOptions(blocks=["red", "blue", "green"]))
    w.set_block("red", place_xy(-3))
    w.set_block("green", place_xy(3))
    w.set_block("blue", place_xy(3, level=1))  # blue on green
    w.physics.forward()
    yield w
    w.close()


def carry(arm, colour, goal, rise=0.06, n=30):
    """The held block along an arc to just above ``goal`` (its centre), then set down there."""
    s = np.linspace(0, 1, n)[:, None]
    p0, p1 = arm.tip(), grasp_point(goal) + [0, 0, 0.015]
    path = p0 + (p1 - p0) * s
    path[:, 2] += rise * np.sin(np.pi * s[:, 0])
    arm.follow(path, 1.5, holding=colour)
    arm.place(goal, holding=colour)
    arm.park()


def test_the_fingers_pick_blocks_off_the_table_and_off_a_stack_and_place_them(world):
    ph = world.physics
    assert ph.model.neq == 0 and "adhesion" not in {str(a.tag) for a in world.arena.mjcf_model.find_all("actuator")}
    arm = JacoArmDriver(world)
    arm.settle(0.5)
    # off the table, onto the table at C
    arm.pick("red", world.block_pos("red"))
    assert arm.holds("red") and arm.contacts()["red"] >= {1, 2}  # thumb and a finger, in the physics' contacts
    assert world.block_pos("red")[2] > BLOCK / 2 + 0.01  # it rose with the hand
    carry(arm, "red", place_xy(0) - [0, 0, 0.0005])
    arm.settle(1.0)
    red = world.block_pos("red")
    assert abs(red[0]) < 0.25 * BLOCK and abs(red[2] - BLOCK / 2) < 0.002 and world.block_velocity("red") < 1e-3
    assert not arm.hand_touches()
    # off the stack (blue on green), onto the red block
    arm.pick("blue", world.block_pos("blue"))
    assert np.linalg.norm(world.block_pos("green") - place_xy(3)) < 0.003  # the block under it stays
    carry(arm, "blue", world.block_pos("red") + [0, 0, BLOCK], rise=0.08)
    arm.settle(1.0)
    red, blue = world.block_pos("red"), world.block_pos("blue")
    assert abs(blue[2] - red[2] - BLOCK) < 0.003 and np.linalg.norm(blue[:2] - red[:2]) < 0.3 * BLOCK
    assert world.block_velocity("blue") < 1e-3


def test_a_grasp_that_does_not_lift_the_block_is_told_and_a_point_out_of_reach_refused(world):
    arm = JacoArmDriver(world)
    arm.settle(0.3)
    slippery = world.physics.bind([world.blocks["red"].geom, *world.hand.finger_geoms])  # (a pair's friction is
    was = np.array(slippery.friction)  # the larger of its two geoms')
    slippery.friction[:, 0] = 0.02  # a wet block: the fingers close on it, and it stays on the table
    with pytest.raises(Slipped):
        arm.pick("red", world.block_pos("red"))
    assert world.block_pos("red")[2] < BLOCK / 2 + 0.005
    slippery.friction[:] = was
    arm.release_and_rise()
    before = np.array(arm.joints.qpos)
    with pytest.raises(Unreachable, match="outside the JACO's workspace"):
        arm.follow(np.array([[0.1, 0.0, 0.1], [0.6, 0.0, 0.1]]), 1.0)  # solved whole before it moves (past the rail)
    assert np.allclose(arm.joints.qpos, before, atol=1e-6)


@pytest.mark.parametrize("module", ["demonet_robot_jaco.executor", "demonet_robot_jaco.world",
                                    "demonet_robot_dmcontrol.executor", "demonet_robot_dmcontrol.world"])
def test_a_robot_renders_headless_with_no_mujoco_gl_set(module):
    """`demonet imitate --robot jaco` on a machine with no display and no MUJOCO_GL set died in mjr_makeContext
    (dm_control chose GLFW: the JACO's arm imported dm_control before the kit's scene set EGL)."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    p = subprocess.run([sys.executable, "-c", f"import {module}; from dm_control import _render; print(_render.BACKEND)"],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0 and p.stdout.split() == ["egl"], p.stderr[-800:]

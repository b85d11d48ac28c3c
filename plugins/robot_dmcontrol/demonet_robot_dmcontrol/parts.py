"""The world's parts as dm_control composer entities: table arena, block, NAO-style arm, demonstrator hand.

Frame: the table top is z = 0, x runs across the table (left to right as the
camera sees it), y away from the robot and the camera, z up. Lengths in metres.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
from dm_control import composer, mjcf  # noqa: E402

# the table, its blocks and the front camera are the simulation kit's, shared with the JACO's world
from demonet_kit.scene import BLOCK, COLOURS, Block, TableArena  # noqa: E402,F401

# the arm's numbers live in the simulation kit (demonet_kit.arm), shared with the hardware bridge
from demonet_kit.arm import NAO_HAND, NAO_JOINTS, NAO_LOWER_ARM, NAO_UPPER_ARM, SCALE, SHOULDER, TIP  # noqa: E402


RAIL_RANGE = 0.2  # m: the torso slides this far either way along its rail (the arm.py's rail_of says when)


class NaoArm(composer.Robot):
    """A NAO-style left arm: NAO's five joints and joint ranges, NAO's link proportions scaled by
    ``scale``, and an electromagnet hand (a MuJoCo adhesion actuator on a flat pad). The torso stands
    on a linear rail along the table's near edge (a cell's "seventh axis", a slide joint with a
    position servo): the arm alone reaches ±0.24 m of the table at every tower level up to six, the
    wide lens sees ±0.405 m."""

    def _build(self, name: str = "nao", scale: float = SCALE, shoulder: tuple[float, float, float] = SHOULDER,
               rail: bool = True):
        self._mjcf_root = mjcf.RootElement(model=name)
        root = self._mjcf_root
        root.default.joint.damping = 0.5
        root.default.joint.armature = 0.01
        root.default.geom.contype = 0
        root.default.geom.conaffinity = 0
        grey = (0.75, 0.76, 0.78, 1)
        self.scale = scale
        up, low, hand = NAO_UPPER_ARM * scale, NAO_LOWER_ARM * scale, NAO_HAND * scale
        sx, sy, sz = shoulder
        base = root.worldbody.add("body", name="torso", pos=shoulder)
        self.rail = self.rail_servo = self.rail_brake = None  # rail=False: the torso fixed, as it always stood
        if rail:
            root.worldbody.add("geom", name="rail", type="box", size=(RAIL_RANGE + 0.08, 0.03, 0.01),
                               pos=(sx + 0.09, sy - 0.06, sz - 0.21), rgba=(0.3, 0.3, 0.32, 1))
            self.rail = base.add("joint", name="rail", type="slide", axis=(1, 0, 0), range=(-RAIL_RANGE, RAIL_RANGE),
                                 limited=True, damping=5.0, armature=0.5)
        base.add("geom", name="torso", type="box", size=(0.06, 0.05, 0.12), pos=(0.09, -0.06, -0.08), rgba=grey)
        # NAO frame (x forward, y left, z up) -> world: forward = +y, left = -x, up = +z
        fwd, left, upv = (0, 1, 0), (-1, 0, 0), (0, 0, 1)
        sp = base.add("body", name="shoulder", gravcomp=1)
        sp.add("joint", name="shoulder_pitch", axis=left, range=NAO_JOINTS[0][1], limited=True)
        sr = sp.add("body", name="shoulder_roll_link", gravcomp=1)
        sr.add("joint", name="shoulder_roll", axis=upv, range=NAO_JOINTS[1][1], limited=True)
        sr.add("geom", name="upper_arm", type="capsule", fromto=(0, 0, 0, 0, up, 0), size=(0.018,), rgba=grey)
        ey = sr.add("body", name="elbow", pos=(0, up, 0), gravcomp=1)
        ey.add("joint", name="elbow_yaw", axis=fwd, range=NAO_JOINTS[2][1], limited=True)
        er = ey.add("body", name="elbow_roll_link", gravcomp=1)
        er.add("joint", name="elbow_roll", axis=upv, range=NAO_JOINTS[3][1], limited=True)
        er.add("geom", name="lower_arm", type="capsule", fromto=(0, 0, 0, 0, low, 0), size=(0.016,), rgba=grey)
        wy = er.add("body", name="wrist", pos=(0, low, 0), gravcomp=1)
        wy.add("joint", name="wrist_yaw", axis=fwd, range=NAO_JOINTS[4][1], limited=True)
        self.hand = wy.add("body", name="hand", gravcomp=1)
        self.hand.add("geom", name="hand", type="capsule", fromto=(0, 0, 0, 0, hand - 0.01, 0), size=(0.014,),
                      rgba=grey)
        # the electromagnet: a flat pad on the palm near the tip (its face looks along the hand's -z),
        # the only part of the arm that touches blocks
        self.pad = self.hand.add("geom", name="pad", type="box", size=(0.012, 0.012, 0.003), pos=(0, hand - 0.02, -0.017),
                                 rgba=(0.25, 0.25, 0.28, 1), contype=2, conaffinity=2,  # touches blocks only
                                 margin=0.004, gap=0.0, friction=(1.0, 0.02, 0.001), mass=0.01)
        self.tip = self.hand.add("site", name="tip", pos=TIP, size=(0.004,))
        self.joints = [root.find("joint", j) for j, _ in NAO_JOINTS]
        for j in self.joints:
            root.actuator.add("position", name=j.name, joint=j, kp=250.0, kv=6.0, ctrllimited=True, ctrlrange=j.range,
                              forcelimited=True, forcerange=(-40, 40))
        if rail:
            self.rail_servo = root.actuator.add("position", name="rail", joint=self.rail, kp=20000.0, kv=800.0,
                                                ctrllimited=True, ctrlrange=(-RAIL_RANGE, RAIL_RANGE),
                                                forcelimited=True, forcerange=(-1500, 1500))
            # the rail's brake: the torso held where it stands while the rail is not moving it (an equality on
            # the slide, released for a move): the arm's pushes never shift it on its servo
            self.rail_brake = root.equality.add("joint", name="rail_brake", joint1=self.rail,
                                                polycoef=(0, 0, 0, 0, 0))
        root.default.joint.damping = 2.0
        for j in self.joints:
            j.damping = 1.0
        self.magnet = root.actuator.add("adhesion", name="magnet", body=self.hand, ctrlrange=(0, 1), gain=8.0)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def actuators(self):
        return self._mjcf_root.find_all("actuator")


class DemonstratorHand:
    """A skin-toned hand and forearm driven by a mocap body: it reaches, carries, occludes.

    MuJoCo wants a mocap body to be a direct child of the world, and composer's ``attach``
    wraps an entity in an attachment body; so this part installs itself into the arena's
    worldbody instead of being attached."""

    def __init__(self, arena: composer.Arena, name: str = "demonstrator",
                 skin_rgb: tuple[float, float, float] | None = None,
                 sleeve_rgb: tuple[float, float, float] | None = None) -> None:
        skin = (*(skin_rgb or (0.87, 0.67, 0.55)), 1)
        arm = (*sleeve_rgb, 1) if sleeve_rgb else (*(np.array(skin[:3]) * 0.96), 1)
        self.body = arena.mjcf_model.worldbody.add("body", name=name, mocap=True, pos=(0.0, 0.5, 1.2))
        # the palm hangs in front of the block's upper part (toward the camera) and the forearm
        # rises back and up to the demonstrator across the table
        self.body.add("geom", name="palm", type="box", size=(0.026, 0.010, 0.016), pos=(0, -0.034, 0.004),
                      rgba=skin, contype=0, conaffinity=0)
        self.body.add("geom", name="fingers", type="capsule", fromto=(-0.016, -0.032, -0.014, 0.016, -0.032, -0.014),
                      size=(0.006,), rgba=skin, contype=0, conaffinity=0)
        self.body.add("geom", name="forearm", type="capsule", fromto=(0, -0.02, 0.04, 0, 0.25, 0.35), size=(0.026,),
                      rgba=arm, contype=0, conaffinity=0)

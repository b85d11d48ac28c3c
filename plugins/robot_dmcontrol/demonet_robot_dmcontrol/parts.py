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

BLOCK = 0.05  # edge of a block (m)

COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.08, 0.08),
    "green": (0.10, 0.65, 0.15),
    "blue": (0.08, 0.20, 0.85),
    "yellow": (0.92, 0.80, 0.08),
    "orange": (0.95, 0.45, 0.05),
    "purple": (0.50, 0.10, 0.80),
    "magenta": (0.80, 0.10, 0.65),
    "cyan": (0.08, 0.70, 0.80),
}

# the arm's numbers live in the simulation kit (demonet_kit.arm), shared with the hardware bridge
from demonet_kit.arm import NAO_HAND, NAO_JOINTS, NAO_LOWER_ARM, NAO_UPPER_ARM, SCALE, SHOULDER, TIP  # noqa: E402


class TableArena(composer.Arena):
    """A grey table under soft, uneven light, seen by one fixed camera from the robot's side."""

    def _build(self, name: str = "table", camera_tilt: float = 0.637, light: float = 0.7,
               light_offset: tuple[float, float] = (0.0, 0.0), fovy: float = 34.0,
               camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0), shadows: bool = False,
               raise_camera: float = 0.0, clutter: bool = False) -> None:
        super()._build(name=name)
        root = self._mjcf_root
        # shadows cost ~10x render time on this CPU (docs/simulation.md): only under the shadows condition
        root.visual.quality.shadowsize = 2048 if shadows else 0
        root.visual.headlight.ambient = (0.25, 0.25, 0.25)
        root.visual.headlight.diffuse = (0.35, 0.35, 0.35)
        root.visual.headlight.specular = (0.0, 0.0, 0.0)
        root.option.timestep = 0.002
        root.option.cone = "elliptic"
        root.option.noslip_iterations = 3
        for geom in list(root.worldbody.find_all("geom")):
            geom.remove()
        for light_el in list(root.worldbody.find_all("light")):
            light_el.remove()
        wall = root.asset.add("texture", name="wall", type="2d", builtin="flat", width=8, height=8,
                              rgb1=(0.55, 0.56, 0.58), rgb2=(0.5, 0.5, 0.52))
        wall_mat = root.asset.add("material", name="wall", texture=wall, rgba=(0.55, 0.56, 0.58, 1))
        root.worldbody.add("geom", name="backdrop", type="box", size=(1.5, 0.01, 0.8), pos=(0, 0.6, 0.3),
                           material=wall_mat, contype=0, conaffinity=0)
        root.worldbody.add("geom", name="table", type="box", size=(0.6, 0.35, 0.02), pos=(0, 0.1, -0.02),
                           rgba=(0.62, 0.60, 0.57, 1), friction=(1.0, 0.02, 0.001))
        root.worldbody.add("geom", name="floor", type="plane", size=(2, 2, 0.1), pos=(0, 0, -0.75),
                           rgba=(0.4, 0.4, 0.4, 1))
        lx, ly = light_offset
        root.worldbody.add("light", name="key", pos=(-0.4 + lx, -0.5 + ly, 0.9), dir=(0.4, 0.5, -0.9),
                           diffuse=(light, light, light * 0.95), castshadow=bool(shadows))
        root.worldbody.add("light", name="fill", pos=(0.6, 0.2, 0.6), dir=(-0.6, -0.2, -0.6),
                           diffuse=(0.25, 0.25, 0.27), castshadow=False)
        if clutter:  # still things of low saturation behind the blocks and on the wall: never objects
            root.worldbody.add("geom", name="mug", type="cylinder", size=(0.03, 0.035), pos=(-0.30, 0.22, 0.035),
                               rgba=(0.50, 0.57, 0.60, 1), contype=0, conaffinity=0)
            root.worldbody.add("geom", name="box", type="box", size=(0.045, 0.035, 0.03), pos=(0.30, 0.25, 0.03),
                               euler=(0, 0, 0.3), rgba=(0.58, 0.52, 0.44, 1), contype=0, conaffinity=0)
            root.worldbody.add("geom", name="poster", type="box", size=(0.08, 0.002, 0.06), pos=(0.15, 0.585, 0.25),
                               rgba=(0.62, 0.60, 0.66, 1), contype=0, conaffinity=0)
        cx, cy, cz = camera_offset
        # the camera looks at about (0, 0.034, 0.025) from 0.664 m; raising it swings it up on that circle
        tilt = camera_tilt + np.deg2rad(raise_camera)
        s, c = np.sin(tilt), np.cos(tilt)
        target, dist = np.array([0.0, 0.034, 0.025]), 0.664
        pos = target + dist * np.array([0.0, -c, s]) if raise_camera else np.array([0.0, -0.50, 0.42])
        self.camera = root.worldbody.add("camera", name="front", pos=tuple(pos + [cx, cy, cz]),
                                         xyaxes=(1, 0, 0, 0, s, c), fovy=fovy)


class Block(composer.Entity):
    """An equal-sized block of one colour (a free body when attached)."""

    def _build(self, name: str, colour: str, rgb: tuple[float, float, float] | None = None,
               grain: float = 0.0) -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        self.colour = colour
        r, g, b = rgb or COLOURS[colour]
        self.body = self._mjcf_root.worldbody.add("body", name="block")
        extra = {}
        if grain:  # a textured face: MuJoCo's procedural speckle of the paint and a darker shade of it
            tex = self._mjcf_root.asset.add("texture", name="grain", type="2d", builtin="flat", mark="random",
                                            random=grain, width=64, height=64, rgb1=(r, g, b),
                                            markrgb=(r * 0.72, g * 0.72, b * 0.72))
            extra["material"] = self._mjcf_root.asset.add("material", name="paint", texture=tex, texrepeat=(1, 1))
            r = g = b = 1.0  # the texture carries the colour
        self.geom = self.body.add("geom", name="geom", type="box", size=(BLOCK / 2,) * 3, rgba=(r, g, b, 1), **extra,
                                  mass=0.05, friction=(1.0, 0.02, 0.001), solref=(0.004, 1), condim=3,  # no torsional friction: the pad may turn above it
                                  contype=1, conaffinity=3)

    @property
    def mjcf_model(self):
        return self._mjcf_root


class NaoArm(composer.Robot):
    """A NAO-style left arm: NAO's five joints and joint ranges, NAO's link proportions scaled by
    ``scale``, and an electromagnet hand (a MuJoCo adhesion actuator on a flat pad)."""

    def _build(self, name: str = "nao", scale: float = SCALE, shoulder: tuple[float, float, float] = SHOULDER):
        self._mjcf_root = mjcf.RootElement(model=name)
        root = self._mjcf_root
        root.default.joint.damping = 0.5
        root.default.joint.armature = 0.01
        root.default.geom.contype = 0
        root.default.geom.conaffinity = 0
        grey = (0.75, 0.76, 0.78, 1)
        self.scale = scale
        up, low, hand = NAO_UPPER_ARM * scale, NAO_LOWER_ARM * scale, NAO_HAND * scale
        base = root.worldbody.add("body", name="torso", pos=shoulder)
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

"""The JACO's world: the NAO-style world's table, blocks and front camera (the simulation kit's :mod:`demonet_kit.scene`), and dm_control's
Kinova JACO arm with its three-finger hand, mounted on a bracket from the back wall behind the blocks.

Where the arm stands: the camera looks down at the blocks (its view's top edge falls about 20 degrees below the
horizontal), so a base 0.42 m behind the blocks' row and 0.14 m above the table is out of its view, and so is
the arm parked high over its base (:data:`HOME_TIP`); from there the hand reaches every spot of the table the
scenarios use (x within ±0.275 m, up to three blocks high) with the hand pointing straight down. Mounted on
the table's side instead, the far side (x = -0.25 m) was out of reach of a downward hand. The bracket is a
carriage on a rail along the back wall (±``RAIL_RANGE``): beyond ±0.2 m it follows the hand
(:func:`.arm.rail_of`), so the hand reaches the whole table the scenes' wide lens sees (±0.405 m).
"""

from __future__ import annotations

import atexit
import sys
import weakref
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

# the kit's scene first: it sets MUJOCO_GL=egl (headless) before dm_control is imported
from demonet_kit.scenario import FOVY
from demonet_kit.scene import BLOCK, COLOURS, Block, TableArena, renderer as _renderer
from dm_control import mjcf  # noqa: E402
from dm_control.entities.manipulators.kinova import JacoArm, JacoHand  # noqa: E402

BASE_POS = (0.0, 0.42, 0.14)  # the arm's base (m), on a bracket from the back wall
BASE_YAW = -np.pi / 2  # the base turned so that its joint angles below reach toward the camera
BRACKET = dict(type="box", size=(0.05, 0.09, 0.01), pos=(0.0, 0.50, 0.13), rgba=(0.35, 0.35, 0.37, 1))
# The bracket is a carriage on a rail along the back wall (a linear axis, as a cell's arm has one): the hand
# alone reaches ±0.275 m across the table pointing down, the scenes' wide lens sees ±0.405 m (arm.rail_of)
RAIL_RANGE = 0.2  # m either way


def _close_at_exit(ref: "weakref.ref[JacoWorld]") -> None:
    world = ref()
    if world is not None:
        world.close()


@dataclass
class WorldOptions:
    blocks: list[str] = field(default_factory=lambda: ["red", "blue"])
    width: int = 320
    height: int = 240
    with_arm: bool = True
    view: str = ""  # "wide": the scenes' wider lens


class JacoWorld:
    """The physics of one scene: the table, its blocks, the JACO arm and hand."""

    def __init__(self, options: WorldOptions | None = None):
        o = self.options = options or WorldOptions()
        if len(o.blocks) > 6:
            raise ValueError(f"the world holds up to six blocks, not {len(o.blocks)}")
        unknown = [b for b in o.blocks if b not in COLOURS]
        if unknown:
            raise ValueError(f"unknown block colour(s) {', '.join(unknown)}; known: {', '.join(COLOURS)}")
        self.arena = TableArena(fovy=FOVY[o.view])
        self.blocks: dict[str, Block] = {}
        self._frames = {}
        for i, colour in enumerate(o.blocks):
            block = Block(name=colour, colour=colour)
            frame = self.arena.add_free_entity(block)
            frame.pos = (0.0, 0.0, -0.5 - i * 0.1)  # parked under the table until placed
            self.blocks[colour] = block
            self._frames[colour] = frame
        self.arm = self.hand = None
        if o.with_arm:
            world = self.arena.mjcf_model.worldbody
            bx, by, bz = BRACKET["pos"]
            world.add("geom", name="rail", type="box", size=(RAIL_RANGE + 0.08, 0.015, 0.01),
                      pos=(bx, by + 0.08, bz + 0.02), contype=0, conaffinity=0, rgba=(0.3, 0.3, 0.32, 1))
            carriage = world.add("body", name="carriage", pos=BASE_POS)
            self.rail_joint_element = carriage.add("joint", name="rail", type="slide", axis=(1, 0, 0),
                                                   range=(-RAIL_RANGE, RAIL_RANGE), limited=True, damping=5.0,
                                                   armature=0.5)
            carriage.add("geom", name="bracket", contype=0, conaffinity=0, mass=2.0,
                         **{**BRACKET, "pos": (bx - BASE_POS[0], by - BASE_POS[1], bz - BASE_POS[2])})
            site = carriage.add("site", name="mount", euler=(0.0, 0.0, BASE_YAW))
            self.rail_servo_element = self.arena.mjcf_model.actuator.add(
                "position", name="rail", joint=self.rail_joint_element, kp=20000.0, kv=800.0, ctrllimited=True,
                ctrlrange=(-RAIL_RANGE, RAIL_RANGE), forcelimited=True, forcerange=(-1500, 1500))
            self.arm, self.hand = JacoArm(), JacoHand()
            self.arm.attach(self.hand)
            self.arena.attach(self.arm, attach_site=site)
        self.physics = mjcf.Physics.from_mjcf_model(self.arena.mjcf_model)
        self._joint_of = {c: self._frames[c].find_all("joint")[0] for c in self.blocks}
        self._block_geom = {self.physics.bind(b.geom).element_id: c for c, b in self.blocks.items()}
        self.physics.forward()
        self._at_exit: Callable[[], None] | None = None

    def close(self) -> None:
        """Free the physics and its rendering context (on the render thread); the world is unusable after."""
        physics, self.physics = getattr(self, "physics", None), None
        at_exit, self._at_exit = getattr(self, "_at_exit", None), None
        if at_exit is not None:
            atexit.unregister(at_exit)
        if physics is None:
            return
        if at_exit is None:
            physics.free()
        elif not sys.is_finalizing():
            _renderer().call(physics.free)

    def __del__(self, _finalizing: Callable[[], bool] = sys.is_finalizing) -> None:
        if _finalizing():
            return
        try:
            self.close()
        except Exception:  # (nothing left to free)
            pass

    # ---------------------------------------------------------------- blocks
    def set_block(self, colour: str, pos: np.ndarray) -> None:
        j = self.physics.bind(self._joint_of[colour])
        j.qpos[:3] = pos
        j.qpos[3:] = (1, 0, 0, 0)
        j.qvel[:] = 0

    def block_pos(self, colour: str) -> np.ndarray:
        return np.array(self.physics.bind(self.blocks[colour].body).xpos, float)

    def block_quat(self, colour: str) -> np.ndarray:
        return np.array(self.physics.bind(self.blocks[colour].body).xquat, float)

    def block_positions(self) -> dict[str, np.ndarray]:
        return {c: self.block_pos(c) for c in self.blocks}

    def block_velocity(self, colour: str) -> float:
        return float(np.linalg.norm(self.physics.bind(self._joint_of[colour]).qvel[:3]))

    def block_of_geom(self, geom_id: int) -> str | None:
        return self._block_geom.get(int(geom_id))

    # ---------------------------------------------------------------- camera
    def render(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """An RGB image from the fixed front camera."""
        h, w = height or self.options.height, width or self.options.width
        if self._at_exit is None:
            self._at_exit = lambda ref=weakref.ref(self): _close_at_exit(ref)
            rgb = _renderer().call(lambda: self.physics.render(h, w, camera_id="front"))
            atexit.register(self._at_exit)
            return rgb
        return _renderer().call(lambda: self.physics.render(h, w, camera_id="front"))

    def unproject(self, u: float, v: float, plane_y: float = 0.0, width: int | None = None,
                  height: int | None = None) -> np.ndarray:
        """The world point at pixel (u, v) on the vertical plane y = ``plane_y`` (the blocks' fixed depth)."""
        w, h = width or self.options.width, height or self.options.height
        cam = self.physics.bind(self.arena.camera)
        pos, mat = np.array(cam.xpos), np.array(cam.xmat).reshape(3, 3)
        fovy = np.deg2rad(self.physics.model.cam_fovy[cam.element_id])
        f = 0.5 * h / np.tan(fovy / 2)
        ray = mat @ np.array([(u - w / 2) / f, -(v - h / 2) / f, -1.0])
        t = (plane_y - pos[1]) / ray[1]
        return pos + t * ray

    def step(self, n: int = 1) -> None:
        self.physics.step(n)

    @property
    def time(self) -> float:
        return float(self.physics.data.time)


def place_xy(x_blocks: float, level: int = 0) -> np.ndarray:
    """A block's centre at ``x_blocks`` block widths across, ``level`` blocks up (metres, a hair above)."""
    return np.array([x_blocks * BLOCK, 0.0, BLOCK / 2 + level * BLOCK + 0.0005])

"""The world: a table arena with blocks, the NAO-style arm and the demonstrator's hand, built from parts."""

from __future__ import annotations

import atexit
import sys
import weakref
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

# the kit's scene first: it sets MUJOCO_GL=egl (headless) before dm_control is imported
from demonet_kit.scenario import FOVY
from demonet_kit.scene import renderer as _renderer  # the one render thread of the process
from dm_control import mjcf  # noqa: E402

from demonet_kit.arm import HOME  # the arm's rest pose, out of the camera's view

from .parts import BLOCK, COLOURS, Block, DemonstratorHand, NaoArm, TableArena




def _close_at_exit(ref: "weakref.ref[World]") -> None:
    world = ref()
    if world is not None:
        world.close()


@dataclass
class WorldOptions:
    blocks: list[str] = field(default_factory=lambda: ["red", "blue"])
    width: int = 320
    height: int = 240
    light: float = 0.7
    light_offset: tuple[float, float] = (0.0, 0.0)
    camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    with_arm: bool = True
    with_hand: bool = True
    colours: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    shadows: bool = False
    raise_camera: float = 0.0  # degrees
    view: str = ""  # "wide": a wider lens (the scenes of demonet.layouts, where a tower of six must fit)
    clutter: bool = False
    skin: tuple[float, float, float] | None = None
    sleeve: tuple[float, float, float] | None = None
    grain: float = 0.0  # the blocks' faces speckled with a darker shade of their paint (0: flat paint)
    rail: bool = True  # the arm's torso on its rail (False: fixed, as the NAO arm demonstrating has always stood)


class World:
    """Owns the MuJoCo physics of one scene and what the demonstrator and executor need from it."""

    def __init__(self, options: WorldOptions | None = None):
        o = self.options = options or WorldOptions()
        if len(o.blocks) > 6:
            raise ValueError(f"the world holds up to six blocks, not {len(o.blocks)}")
        unknown = [b for b in o.blocks if b not in COLOURS and b not in o.colours]
        if unknown:
            raise ValueError(f"unknown block colour(s) {', '.join(unknown)}; known: {', '.join(COLOURS)}")
        self.arena = TableArena(light=o.light, light_offset=o.light_offset, camera_offset=o.camera_offset,
                                shadows=o.shadows, raise_camera=o.raise_camera, clutter=o.clutter,
                                fovy=FOVY[o.view])
        self.blocks: dict[str, Block] = {}
        self._frames = {}
        for i, colour in enumerate(o.blocks):
            block = Block(name=colour, colour=colour, rgb=o.colours.get(colour), grain=o.grain)
            frame = self.arena.add_free_entity(block)
            frame.pos = (0.0, 0.0, -0.5 - i * 0.1)  # parked under the table until placed
            self.blocks[colour] = block
            self._frames[colour] = frame
        self.arm = NaoArm(rail=o.rail) if o.with_arm else None
        if self.arm is not None:
            self.arena.attach(self.arm)
        self.hand = DemonstratorHand(self.arena, skin_rgb=o.skin, sleeve_rgb=o.sleeve) if o.with_hand else None
        self.physics = mjcf.Physics.from_mjcf_model(self.arena.mjcf_model)
        self._joint_of = {c: self._frames[c].find_all("joint")[0] for c in self.blocks}
        if self.arm is not None:
            self.arm_joints = self.physics.bind(self.arm.joints)
            self.arm_actuators = self.physics.bind([a for a in self.arm.actuators if a.name not in ("magnet", "rail")])
            self.rail_joint = self.rail = self.rail_brake = None
            if self.arm.rail is not None:
                self.rail_joint = self.physics.bind(self.arm.rail)
                self.rail = self.physics.bind(self.arm.rail_servo)
                self.rail_brake = self.physics.bind(self.arm.rail_brake).element_id  # (an index: eq_active, eq_data)
            self.magnet = self.physics.bind(self.arm.magnet)
            self.arm_joints.qpos[:] = HOME
            self.arm_actuators.ctrl[:] = HOME
        self.physics.forward()
        self._at_exit: Callable[[], None] | None = None

    def close(self) -> None:
        """Free the physics and its rendering context (on the render thread); the world is unusable after.
        Done at interpreter exit for a world that rendered and is still open, before dm_control's own clean-up."""
        physics, self.physics = getattr(self, "physics", None), None
        at_exit, self._at_exit = getattr(self, "_at_exit", None), None
        if at_exit is not None:
            atexit.unregister(at_exit)
        if physics is None:
            return
        if at_exit is None:  # it never rendered: no context bound to a thread, freed here
            physics.free()
        elif not sys.is_finalizing():
            _renderer().call(physics.free)

    def __del__(self, _finalizing: Callable[[], bool] = sys.is_finalizing) -> None:
        # (is_finalizing bound now: late in finalization the module's globals are gone)
        if _finalizing():  # the process ends, and every world that rendered was closed at exit: wait on no
            return  # thread, the render thread may be gone (waiting on it hung `demonet demo` at exit)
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

    # ----------------------------------------------------------------- hand
    def set_hand(self, pos: np.ndarray) -> None:
        if self.hand is not None:
            self.physics.bind(self.hand.body).mocap_pos = pos

    # ---------------------------------------------------------------- camera
    def render(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """An RGB image from the fixed front camera."""
        h, w = height or self.options.height, width or self.options.width
        if self._at_exit is None:  # registered after dm_control's (its context is made at the first render):
            # run before it at exit (atexit runs last-registered first)
            self._at_exit = lambda ref=weakref.ref(self): _close_at_exit(ref)
            rgb = _renderer().call(lambda: self.physics.render(h, w, camera_id="front"))
            atexit.register(self._at_exit)
            return rgb
        return _renderer().call(lambda: self.physics.render(h, w, camera_id="front"))

    def project(self, point: np.ndarray, width: int | None = None, height: int | None = None) -> np.ndarray:
        """Pixel (u, v) of a world point in the front camera image."""
        w, h = width or self.options.width, height or self.options.height
        cam = self.physics.bind(self.arena.camera)
        pos, mat = np.array(cam.xpos), np.array(cam.xmat).reshape(3, 3)
        rel = mat.T @ (np.asarray(point) - pos)
        fovy = np.deg2rad(self.physics.model.cam_fovy[cam.element_id])
        f = 0.5 * h / np.tan(fovy / 2)
        return np.array([w / 2 + f * rel[0] / -rel[2], h / 2 - f * rel[1] / -rel[2]])

    def unproject(self, u: float, v: float, plane_y: float = 0.0, width: int | None = None,
                  height: int | None = None) -> np.ndarray:
        """The world point at pixel (u, v) on the vertical plane y = ``plane_y`` (the blocks' fixed depth,
        as in the paper: one camera, the distance to the blocks known)."""
        w, h = width or self.options.width, height or self.options.height
        cam = self.physics.bind(self.arena.camera)
        pos, mat = np.array(cam.xpos), np.array(cam.xmat).reshape(3, 3)
        fovy = np.deg2rad(self.physics.model.cam_fovy[cam.element_id])
        f = 0.5 * h / np.tan(fovy / 2)
        ray = mat @ np.array([(u - w / 2) / f, -(v - h / 2) / f, -1.0])
        t = (plane_y - pos[1]) / ray[1]
        return pos + t * ray

    def move_camera(self, dx: float, dy: float) -> None:
        """Shift the camera so that the scene moves by (dx, dy) pixels at the blocks' depth (a shaking
        or drifting camera; (0, 0) puts it back)."""
        cam = self.physics.bind(self.arena.camera)
        if getattr(self, "_cam_base", None) is None:
            self._cam_base = np.array(cam.pos, float)
        mat = np.array(cam.xmat).reshape(3, 3)
        fovy = np.deg2rad(self.physics.model.cam_fovy[cam.element_id])
        f = 0.5 * self.options.height / np.tan(fovy / 2)
        depth = 0.664  # the camera's distance to the blocks' row
        cam.pos = self._cam_base + (-dx * mat[:, 0] + dy * mat[:, 1]) * depth / f
        self.physics.forward()

    def step(self, n: int = 1) -> None:
        self.physics.step(n)

    @property
    def time(self) -> float:
        return float(self.physics.data.time)


def place_xy(x_blocks: float, y: float = 0.0) -> np.ndarray:
    return np.array([x_blocks * BLOCK, y, BLOCK / 2])

"""The simulated scene both robot plugins build their worlds on (dm_control composer entities): the table
arena (its lights, backdrop and the front camera) and a block; and the one thread of a process that renders
every world (:func:`renderer`). The NAO-style world (demonet-robot-dmcontrol) and the JACO's
(demonet-robot-jaco) share them, so that a model's vision, which learned from the NAO-style world's films,
reads either world's pictures. Needs dm_control (the robot plugins' dependency: ``demonet-kit[sim]``).

Frame: the table top is z = 0, x runs across the table (left to right as the camera sees it), y away from the
camera, z up. Lengths in metres.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import queue  # noqa: E402
import threading  # noqa: E402
from concurrent.futures import Future  # noqa: E402
from typing import Any, Callable  # noqa: E402

import numpy as np  # noqa: E402
from dm_control import composer, mjcf  # noqa: E402

from .scenario import FOVY  # noqa: E402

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


CAMERA_TILT = 0.637  # radians (36.5 degrees) the front camera looks down by, as NAO's head camera does


class TableArena(composer.Arena):
    """A grey table under soft, uneven light, seen by one fixed camera from the robot's side."""

    def _build(self, name: str = "table", camera_tilt: float = CAMERA_TILT, light: float = 0.7,
               light_offset: tuple[float, float] = (0.0, 0.0), fovy: float = FOVY[""],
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


class RenderThread:
    """The one thread of a process that renders and frees every world's OpenGL context. dm_control's EGL
    context stays current on whichever thread last rendered with it (a zenoh callback's, a stage's), and
    can be neither used nor freed from another: freed at interpreter exit from the main thread, it
    printed EGL_BAD_ACCESS tracebacks after a green test run."""

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="demonet-render", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            fn, fut = self._jobs.get()
            try:
                fut.set_result(fn())
            except BaseException as exc:  # handed to the caller
                fut.set_exception(exc)

    def call(self, fn: Callable[[], Any]) -> Any:
        if threading.current_thread() is self._thread:
            return fn()
        fut: Future = Future()
        self._jobs.put((fn, fut))
        return fut.result()


_render_thread: RenderThread | None = None
_render_lock = threading.Lock()


def renderer() -> RenderThread:
    """This process's render thread (made at the first render of any world)."""
    global _render_thread
    with _render_lock:
        if _render_thread is None:
            _render_thread = RenderThread()
        return _render_thread


def follow_plan(steps: list[Any], net: Any, blocks: list[Any], move: Callable[[Any, list[Any]], tuple[Any, Any]],
                refused: type[Exception], stuck: type[Exception], grounded: bool) -> str:
    """A simulated robot's ChecksReach, shared by both arms: follow ``steps`` (PlanSteps of ``net``) through
    ``blocks`` (the robot's own seen blocks: dataclasses with ``block`` and ``world``), each moved block set
    where its step puts it. ``move(t, blocks)`` works a step's way out as the step itself will and returns (the
    block it moves, where it goes), raising ``refused`` when the arm cannot reach it and ``stuck`` when it
    cannot tell. Returns "" when every step is reached, else the first refusal in one line. A step it cannot
    follow ends the check ("" for the rest, which check themselves as they come): ``stuck``, or, for a paper
    net (not ``grounded``), after a step onto or off another block, whose supports' places change too."""
    import dataclasses

    from demonet.contract import messages as m

    for n, step in enumerate(steps, 1):
        t = net.transitions.get(step.transition)
        if t is None or t.moved is None:
            return ""
        try:
            block, goal = move(t, blocks)
        except refused as exc:
            return f"step {n} of the plan, {exc}"
        except stuck:
            return ""
        moved = dataclasses.replace(block, world=np.array(goal, dtype=float))
        if not grounded:  # a paper net's places: the moved block's state is its new place's
            src, dst = net.places[t.moved[0]], net.places[t.moved[1]]
            if dst.relation in ("below", "both") or src.relation in ("below", "both"):
                return ""  # a support gained or left: the other blocks' states change too (not followed)
            moved = dataclasses.replace(moved, block=dataclasses.replace(
                block.block, state=m.State(location=dst.location, relation=dst.relation)))
        blocks = [moved if b is block else b for b in blocks]
    return ""

"""The demonstrator: performs a scenario with a mocap hand (or the NAO-style arm) and films it.

A move: the hand comes down from out of view, takes the block from above (its palm
in front of the block's top, between block and camera, as a real hand would be),
carries it on a lifted arc with a little tremor, puts it down, lets go and withdraws.
While carried, the block follows the hand kinematically (the demonstrator is a
person, not a controller under test); everything else is simulated. A tap pushes
the block about 0.15 block widths and leaves it in its state.

With ``--demonstrator nao`` the scenario is carried out by the NAO-style arm itself, as a teleoperated robot
would demonstrate: under physics, with its magnet (the executor's own moves: up from home, over the block, a
guarded descent, magnet on, a lifted arc to the target, set down, magnet off, home), filmed frame by frame.

Output (``demonstrate``): ``<name>.mp4`` (30 fps), ``initial.png``,
``intermediate.png`` (after the first move), ``final.png`` and ``<name>.truth.json``:
per frame every block's pose (position in metres and orientation; image position in pixels) and the move
boundaries (first and last frame in which the block moves).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .parts import BLOCK, COLOURS
from demonet_kit.conditions import SKIN_TONES, SLEEVES, CameraEffects, Conditions, block_rgb
from demonet_kit.scenario import LOCATIONS, Move, Scenario, reach
from demonet_kit.scene import CAMERA_TILT
from .world import World, WorldOptions

USUAL_ELEVATION = float(np.degrees(CAMERA_TILT))  # the front camera's usual tilt
NAO = "nao"  # the demonstrator that is the simulator's own arm (demonet_kit.conditions.DEMONSTRATORS)

GRASP_Z = BLOCK / 2 + 0.004  # mocap point above a block's centre when holding it
PARK = np.array([0.0, 0.45, 0.55])


@dataclass
class FrameTruth:
    frame: int
    t: float
    blocks: dict[str, list[float]]
    pixels: dict[str, list[float]]
    carried: str | None = None
    quats: dict[str, list[float]] = field(default_factory=dict)  # orientation (w, x, y, z) of each block


@dataclass
class Truth:
    scenario: str
    fps: int
    width: int
    height: int
    block_size: float
    frames: list[FrameTruth] = field(default_factory=list)
    moves: list[dict] = field(default_factory=list)
    intermediate_frame: int = -1

    def to_json(self) -> dict:
        return {"scenario": self.scenario, "fps": self.fps, "width": self.width, "height": self.height,
                "block_size": self.block_size, "moves": self.moves, "intermediate_frame": self.intermediate_frame,
                "frames": [f.__dict__ for f in self.frames]}


class Demonstrator:
    """Performs a scenario; ``conditions`` (:class:`demonet.conditions.Conditions`) make it look like a
    webcam filming a person: the camera shakes and drifts (its pose moves every frame), exposure and white
    balance drift, shadows, a raised camera, a hand of any skin tone in a sleeve, clutter, pauses in
    mid-air, hesitations and a re-grasp."""

    def __init__(self, scenario: Scenario, width: int | None = None, height: int | None = None,
                 conditions: Conditions | None = None):
        self.sc = scenario
        self.cond = c = conditions or Conditions()
        self.rng = np.random.default_rng(scenario.seed)
        rgb = {}
        if scenario.colours or c.look != "plain":
            for b in scenario.blocks:
                base = np.array(block_rgb(b, COLOURS[b], c.look))
                vary = scenario.colours * (1.0 if c.look in ("plain", "printed") else 0.33)
                rgb[b] = tuple(np.clip(base + self.rng.normal(0, vary, 3), 0, 1)) if vary else tuple(base)
        wear = c.wear_rgb()  # a glove covers the hand; a robot arm's links are its colour, hand and forearm
        self.nao = c.demonstrator == NAO  # the NAO-style arm demonstrates (no hand in the world)
        light = 0.7 * (1 + scenario.light * self.rng.normal())
        self.width = width or scenario.width
        self.height = height or scenario.height
        opts = WorldOptions(blocks=scenario.blocks, width=self.width, height=self.height, light=light,
                            light_offset=tuple(self.rng.normal(0, 0.3 * scenario.light, 2)),
                            camera_offset=tuple(self.rng.normal(0, scenario.camera, 3)), with_arm=self.nao,
                            rail=False,  # the NAO arm demonstrating stands fixed, as it always has
                            with_hand=not self.nao,
                            colours=rgb, shadows=c.shadows, clutter=c.clutter,
                            raise_camera=c.camera_elevation(USUAL_ELEVATION) - USUAL_ELEVATION,
                            skin=wear or (SKIN_TONES[c.skin] if c.skin else None),
                            sleeve=wear if c.demonstrator == "arm" else SLEEVES[c.sleeve] if c.sleeve else None,
                            view=scenario.view, grain=0.35 if c.look in ("wood", "printed") else 0.0)
        self.world = World(opts)
        self.fps = int(c.fps or scenario.fps)
        self.dt = 1.0 / self.fps
        self.fx = CameraEffects(c, self.width, duration=2.0 + 3.2 * len(scenario.moves))
        self.stills = self.fx.picture()
        self._timing = np.random.default_rng([scenario.seed, c.seed, 5])
        self.substeps = max(1, int(round(self.dt / self.world.physics.model.opt.timestep)))
        self.hand = PARK.copy()
        self.carried: str | None = None
        self._tremor_phase = self.rng.uniform(0, 2 * np.pi, (3, 3))
        self._tremor_freq = self.rng.uniform(5.0, 9.0, (3, 3))

    # ------------------------------------------------------------- layout
    def _jitter(self) -> np.ndarray:
        j = self.sc.jitter * BLOCK
        return np.array([self.rng.normal(0, j), self.rng.normal(0, 0.3 * j), 0.0])

    def place_initial(self) -> None:
        if self.sc.positions:  # a situation to start from (a correction): exactly where the blocks were
            for block, pos in self.sc.positions.items():
                self.world.set_block(block, np.array(pos) + np.array([0.0, 0.0, 0.0005]))
            self.world.set_hand(self.hand)
            self.world.physics.forward()
            self.world.step(200)
            return
        placed: dict[str, np.ndarray] = {}
        pending = dict(self.sc.layout)
        while pending:
            for block, (loc, on) in list(pending.items()):
                if all(b in placed for b in on):
                    if on:
                        x = float(np.mean([placed[b][0] for b in on]))
                        z = max(placed[b][2] for b in on) + BLOCK + 0.0005
                        pos = np.array([x, placed[on[0]][1], z]) + self._jitter() * 0.3
                    else:
                        pos = np.array([LOCATIONS[loc] * BLOCK, 0.0, BLOCK / 2 + 0.0005]) + self._jitter()
                    placed[block] = pos
                    del pending[block]
                    break
            else:
                raise ValueError(f"scenario {self.sc.name}: blocks rest on each other in a circle")
        for block, pos in placed.items():
            self.world.set_block(block, pos)
        self.world.set_hand(self.hand)
        self.world.physics.forward()
        self.world.step(200)

    def target_of(self, mv: Move) -> np.ndarray:
        pos = self.world.block_positions()
        if mv.onto:
            x = float(np.mean([pos[b][0] for b in mv.onto]))
            y = float(np.mean([pos[b][1] for b in mv.onto]))
            z = max(pos[b][2] for b in mv.onto) + BLOCK + 0.001
            return np.array([x, y, z]) + self._jitter() * 0.3
        x = mv.x if mv.x is not None else LOCATIONS[mv.to]
        return np.array([x * BLOCK, 0.0, BLOCK / 2 + 0.001]) + self._jitter()

    # ------------------------------------------------------------- motion
    def _tremor(self, t: float, amp: float = 0.0007) -> np.ndarray:
        return amp * np.sin(2 * np.pi * self._tremor_freq * t + self._tremor_phase).sum(axis=1) / 3

    def _path(self, a: np.ndarray, b: np.ndarray, seconds: float, lift: float = 0.0) -> Iterator[np.ndarray]:
        return reach(a, b, seconds, self.dt, lift)

    def _frames(self, path: Iterator[np.ndarray], tremor: bool, record: Callable[[], None]) -> None:
        for p in path:
            self.hand = p + (self._tremor(self.world.time) if tremor else 0.0)
            self.world.set_hand(self.hand)
            if self.carried is not None:
                self.world.set_block(self.carried, self.hand - np.array([0, 0, GRASP_Z]))
            self.world.step(self.substeps)
            if self.carried is not None:
                self.world.set_block(self.carried, self.hand - np.array([0, 0, GRASP_Z]))
                self.world.physics.forward()
            record()

    def hold(self, seconds: float, record: Callable[[], None]) -> None:
        for _ in range(max(1, int(round(seconds / self.dt)))):
            self.world.step(self.substeps)
            record()

    def hold_hand(self, seconds: float, record: Callable[[], None]) -> None:
        """The hand (and what it holds) kept still, with its tremor."""
        here = self.hand.copy()
        self._frames((here.copy() for _ in range(max(1, int(round(seconds / self.dt))))), True, record)
        self.hand = here

    def _speed(self) -> float:
        return float(self._timing.uniform(0.65, 1.6)) if self.cond.hesitate else 1.0

    def perform_with_arm(self, mv: Move, record: Callable[[], None]) -> None:
        """The move carried out by the NAO-style arm under physics, its magnet holding the block."""
        from .arm import SimArm, grasp_point

        arm = SimArm(self.world, record=record, frame_dt=self.dt)
        start = self.world.block_pos(mv.block)
        g0 = grasp_point(start)
        arm.approach(g0 + np.array([0, 0, 0.05]), 1.4 * self._speed())
        if not arm.descend_until_contact(g0, extra=0.015, seconds=0.5):
            raise RuntimeError(f"scenario {self.sc.name}: the arm found no {mv.block} block at "
                               f"{np.round(start, 3).tolist()}")
        arm.magnet(True)
        self.carried = mv.block
        if mv.tap:  # slid a little along the table, never lifted: borne just clear of the table's friction
            # (pressed down, the magnet dragged it 0.03 block of its 0.15), the pad led 0.2 block, as the block
            # lags the pad: it slides about 0.15
            end = g0 + np.array([0.2 * BLOCK, 0.0, 0.003])
            arm.move_to(g0 + np.array([0.0, 0.0, 0.003]), 0.15, samples=4)
            arm.follow(np.array(list(self._path(arm.tip(), end, 0.5))), 0.5)
            arm.move_to(end - np.array([0.0, 0.0, 0.003]), 0.3, samples=6)
        else:
            end = grasp_point(self.target_of(mv))
            up = np.array([0.0, 0.0, 0.012])
            arm.move_to(g0 + up, 0.3, samples=8)
            lift = max(start[2], end[2] - BLOCK / 2) - max(g0[2], end[2]) + 1.4 * BLOCK
            seconds = 1.4 * self._speed()
            arm.follow(np.array(list(self._path(g0 + up, end + up, seconds, lift=lift))), seconds)
            arm.move_to(end + np.array([0, 0, -0.004]), 0.35, samples=12)  # pressed onto its support
        arm.settle(0.2)
        arm.magnet(False)
        self.carried = None
        arm.move_to(arm.tip() + np.array([0, 0, 0.05]), 0.4)
        arm.home(1.0)
        arm.settle(0.3)

    def perform(self, mv: Move, record: Callable[[], None]) -> None:
        if self.nao:
            return self.perform_with_arm(mv, record)
        c = self.cond
        start = self.world.block_pos(mv.block)
        grasp = start + np.array([0, 0, GRASP_Z])
        above = grasp + np.array([0, 0.02, 0.08])
        self._frames(self._path(self.hand, above, 0.6 * self._speed()), False, record)
        if c.hesitate:
            self.hold_hand(float(self._timing.uniform(0.2, 0.5)), record)
        self._frames(self._path(above, grasp, 0.3 * self._speed()), False, record)
        if c.hesitate and not mv.tap:  # a re-grasp: let go, lift the hand a little, take it again
            up = grasp + np.array([0, -0.003, 0.015])
            self._frames(self._path(grasp, up, 0.2), False, record)
            self._frames(self._path(up, grasp, 0.2), False, record)
        if mv.tap:
            nudge = grasp + np.array([0.15 * BLOCK, 0, 0])
            self.carried = mv.block
            self._frames(self._path(grasp, nudge, 0.35), True, record)
            self.carried = None
            end = nudge
        else:
            target = self.target_of(mv) + np.array([0, 0, GRASP_Z])
            self.carried = mv.block
            top = max(start[2], target[2])
            lift = top - max(grasp[2], target[2]) + 1.4 * BLOCK
            seconds = 1.1 * self._speed()
            if c.pause:  # up to the apex, held still in mid-air, then on down to the target
                apex = (grasp + target) / 2
                apex[2] = max(grasp[2], target[2]) + lift
                self._frames(self._path(grasp, apex, seconds / 2), True, record)
                self.hold_hand(c.pause, record)
                self._frames(self._path(apex, target, seconds / 2), True, record)
            else:
                self._frames(self._path(grasp, target, seconds, lift=lift), True, record)
            self.carried = None
            end = target
        self._frames(self._path(end, end + np.array([0, 0.02, 0.06]), 0.25), False, record)
        self._frames(self._path(self.hand, PARK + [end[0] * 0.5, 0, 0], 0.5 * self._speed()), False, record)

    # ------------------------------------------------------------- filming
    def film(self, on_frame: Callable[[np.ndarray, FrameTruth], None],
             on_mark: Callable[[str, np.ndarray], None] = lambda name, rgb: None) -> Truth:
        """Perform the whole scenario, calling ``on_frame(rgb, truth)`` for every video frame and
        ``on_mark(name, rgb)`` with the initial, intermediate and final pictures (taken right after the
        frames they follow; under conditions, with their own exposure and camera offset)."""
        sc = self.sc
        truth = Truth(sc.name, self.fps, self.width, self.height, BLOCK)
        self.place_initial()
        counter = [0]
        shaky = bool(self.cond.shake or self.cond.drift)

        def shot(fx: CameraEffects) -> np.ndarray:
            rgb = self.world.render()
            if self.cond.clean:
                return rgb
            return fx.finish(np.ascontiguousarray(rgb[:, :, ::-1]), self.world.time)[:, :, ::-1]

        def mark(name: str) -> None:
            if not self.cond.clean:
                if shaky:
                    self.world.move_camera(*self.stills.offset(self.world.time))
                on_mark(name, shot(self.stills))
            else:
                on_mark(name, last[0])

        last: list[np.ndarray] = []

        def record() -> None:
            if shaky:
                self.world.move_camera(*self.fx.offset(self.world.time))
            pos = self.world.block_positions()
            ft = FrameTruth(counter[0], counter[0] * self.dt, {b: p.round(5).tolist() for b, p in pos.items()},
                            {b: self.world.project(p).round(2).tolist() for b, p in pos.items()}, self.carried,
                            {b: self.world.block_quat(b).round(4).tolist() for b in pos})
            truth.frames.append(ft)
            last[:] = [shot(self.fx)]
            on_frame(last[0], ft)
            counter[0] += 1

        self.hold(0.5, record)
        mark("initial")
        for i, mv in enumerate(sc.moves):
            first = counter[0]
            self.perform(mv, record)
            self.hold(0.5, record)
            truth.moves.append({"block": mv.block, "tap": mv.tap, "to": mv.to, "onto": mv.onto,
                                "first_frame": first, "last_frame": counter[0] - 1})
            if i == 0:
                truth.intermediate_frame = counter[0] - 1
                mark("intermediate")
        self.hold(0.3, record)
        mark("final")
        return truth


def demonstrate(scenario: Scenario, out_dir: Path, width: int | None = None, height: int | None = None,
                progress: Callable[[int], None] | None = None, conditions: Conditions | None = None
                ) -> dict[str, Path]:
    """Film a scenario into ``out_dir``; returns the paths written."""
    import cv2

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    demo = Demonstrator(scenario, width, height, conditions)
    video_path = out_dir / f"{scenario.name}.mp4"
    writer = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"mp4v"), demo.fps,
                             (demo.width, demo.height))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {video_path} (no mp4v encoder?)")
    paths = {"video": video_path}

    def on_frame(rgb: np.ndarray, ft: FrameTruth) -> None:
        writer.write(np.ascontiguousarray(rgb[:, :, ::-1]))
        if progress is not None:
            progress(ft.frame)

    def on_mark(name: str, rgb: np.ndarray) -> None:
        paths[name] = out_dir / f"{name}.png"
        cv2.imwrite(str(paths[name]), np.ascontiguousarray(rgb[:, :, ::-1]))

    try:
        truth = demo.film(on_frame, on_mark)
    finally:
        writer.release()
    tp = out_dir / f"{scenario.name}.truth.json"
    tp.write_text(json.dumps(truth.to_json()))
    paths["truth"] = tp
    return paths

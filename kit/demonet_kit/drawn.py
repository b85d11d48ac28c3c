"""An OpenCV renderer of block demonstrations that is not the simulator.

It films a scenario (:mod:`demonet_kit.scenario`) the way a person in front of a
webcam would be filmed, drawn with OpenCV polygons from a small pinhole camera: a
table with a little grain under uneven light, a wall, cubes whose top and side
faces show as the camera sees them, a hand (palm in front of what it carries,
fingers, a forearm rising back to the person, a sleeve) and, under
:class:`demonet_kit.conditions.Conditions`, everything a real camera brings: drifting
exposure and white balance, shake and drift, soft shadows under blocks and under
the hand (falling across the blocks), a raised camera, any skin tone, still
clutter of low saturation, pauses in mid-air, hesitations and a re-grasp, 15-60 fps,
noise and JPEG. Its geometry, shading and timing share nothing with the
simulator's, so a vision that holds on both holds on more than one rendering.

Units: one block = 1. x across the table (left to right as the camera sees it), y
away from the camera, z up; the table top is z = 0 and the blocks stand in the row y = 0.
``film`` writes what the simulator's ``demonstrate`` writes: ``<name>.mp4``,
``initial.png``, ``intermediate.png``, ``final.png`` and ``<name>.truth.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .conditions import SKIN_TONES, SLEEVES, CameraEffects, Conditions, block_rgb, texture_tile
from .scenario import FOVY, LOCATIONS, Move, Scenario, reach

# block colours (RGB 0..1): saturated, not pure
COLOURS = {
    "red": (0.80, 0.12, 0.10), "green": (0.15, 0.62, 0.20), "blue": (0.12, 0.25, 0.80),
    "yellow": (0.90, 0.78, 0.12), "magenta": (0.78, 0.15, 0.70), "cyan": (0.12, 0.72, 0.78),
    "orange": (0.92, 0.45, 0.08), "purple": (0.45, 0.15, 0.75),
}
LIGHT = np.array([-0.45, -0.55, 1.0]) / np.linalg.norm([-0.45, -0.55, 1.0])  # toward the key light


@dataclass
class Camera:
    width: int
    height: int
    elevation: float  # degrees above the table
    distance: float = 13.0
    target: tuple[float, float, float] = (0.0, 0.0, 1.0)
    view: str = ""  # a scenario's view: "wide" sees as much wider as the simulator's wide lens does

    def __post_init__(self) -> None:
        e = np.deg2rad(self.elevation)
        t = np.array(self.target)
        self.pos = t + self.distance * np.array([0.0, -np.cos(e), np.sin(e)])
        f = (t - self.pos) / np.linalg.norm(t - self.pos)
        r = np.cross(f, [0.0, 0.0, 1.0])
        r /= np.linalg.norm(r)
        self.axes = np.stack([r, np.cross(r, f), f])  # right, up, forward
        lens = np.tan(np.deg2rad(FOVY[""]) / 2) / np.tan(np.deg2rad(FOVY[self.view]) / 2)
        self.f = self.width / 11.5 * self.distance * lens  # a block is ~1/11.5 of the width at the row

    def project(self, pts: np.ndarray) -> np.ndarray:
        p = (np.atleast_2d(pts) - self.pos) @ self.axes.T
        z = np.maximum(p[:, 2], 1e-3)
        return np.stack([self.width / 2 + self.f * p[:, 0] / z, self.height / 2 - self.f * p[:, 1] / z], axis=1)


CUBE = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.0, 1.0)])
FACES = [((0, 1, 5, 4), (0, -1, 0)), ((2, 3, 7, 6), (0, 1, 0)), ((0, 1, 3, 2), (-1, 0, 0)),
         ((4, 5, 7, 6), (1, 0, 0)), ((1, 3, 7, 5), (0, 0, 1)), ((0, 2, 6, 4), (0, 0, -1))]


def box_points(centre_bottom: np.ndarray, size=(1.0, 1.0, 1.0), yaw: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return (CUBE * np.array(size)) @ rot.T + centre_bottom


def to_bgr(rgb) -> np.ndarray:
    return np.array(rgb[::-1], float) * 255


class Scene:
    """The state of the table at one instant and how to draw it."""

    def __init__(self, sc: Scenario, c: Conditions, width: int, height: int):
        if c.demonstrator == "nao":
            raise ValueError("the drawn renderer has no NAO-style arm: --demonstrator nao films in the simulator "
                             "(--renderer sim); --demonstrator arm[:COLOUR] draws a robot arm here")
        self.sc, self.c = sc, c
        self.rng = np.random.default_rng([sc.seed, c.seed, 11])
        self.cam = Camera(width, height, elevation=c.camera_elevation(9.0), view=sc.view)
        self.w, self.h = width, height
        self.blocks: dict[str, np.ndarray] = {}  # bottom-centre positions
        self.yaw: dict[str, float] = {}
        # the paint varies a little from film to film (as the light on it does); muted paint less, since the
        # same variation moves a muted colour's hue three times as far, and a block is the same block
        vary = 1.0 if c.look in ("plain", "printed") else 0.33
        self.rgb = {b: np.clip(np.array(block_rgb(b, COLOURS.get(b, (0.5, 0.5, 0.5)), c.look))
                               + self.rng.normal(0, 0.03, 3) * vary, 0, 1) for b in sc.blocks}
        # a textured look: a tile per face of every block (wood grain, or a printed letter and a gloss)
        # (from a generator of their own: a plain film draws exactly what it drew before looks existed)
        tex = np.random.default_rng([sc.seed, c.seed, 23])
        self.tiles = {b: [texture_tile(c.look, int(tex.integers(1 << 30))) for _ in FACES] for b in sc.blocks}
        self.skin = np.array(SKIN_TONES[c.skin] if c.skin else (0.86, 0.68, 0.56))
        self.sleeve = np.array(SLEEVES[c.sleeve]) if c.sleeve else None
        wear = c.wear_rgb()
        if c.demonstrator == "glove":  # the glove covers the hand and the wrist
            self.skin = np.array(wear)
        self.robot = np.array(wear) if c.demonstrator == "arm" else None
        self.hand = np.array([0.0, -1.0, 9.0])  # the palm's reference point: above a held block's centre
        self.held: str | None = None
        self.background = self._background()

    # ----------------------------------------------------------- the still parts
    def _background(self) -> np.ndarray:
        w, h, cam = self.w, self.h, self.cam
        wall = to_bgr((0.52, 0.53, 0.55)) * self.rng.uniform(0.9, 1.1)
        table = to_bgr((0.60, 0.57, 0.52)) * self.rng.uniform(0.9, 1.1)
        img = np.empty((h, w, 3), np.float32)
        img[:] = wall
        quad = cam.project(np.array([[-30, -6, 0], [30, -6, 0], [30, 7, 0], [-30, 7, 0]]))
        tmp = np.zeros((h, w), np.uint8)
        import cv2

        cv2.fillConvexPoly(tmp, np.round(quad * 16).astype(np.int32), 255, cv2.LINE_AA, shift=4)
        a = (tmp.astype(np.float32) / 255)[:, :, None]
        img = img * (1 - a) + table[None, None, :] * a
        # grain: a little low-pass texture, and uneven light across and down
        grain = cv2.GaussianBlur(self.rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), max(1.0, w / 300))
        grain *= 6.0 / (grain.std() + 1e-6)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        light = 0.85 + 0.25 * (1 - xx / w) * 0.6 + 0.1 * np.exp(-((xx - 0.4 * w) ** 2 + (yy - 0.6 * h) ** 2) / (0.2 * w * w))
        img = img * light[:, :, None] + grain[:, :, None]
        if self.c.clutter:
            self._clutter(img)
        return img

    def _clutter(self, img: np.ndarray) -> None:
        import cv2

        r = self.rng
        # a mug (a many-sided prism) and a cardboard-grey box behind the row, a poster on the wall
        mug = to_bgr((0.50, 0.58, 0.60)) * r.uniform(0.85, 1.1)
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        mx = float(r.uniform(-6.5, -5.0))
        ring = np.stack([mx + 0.6 * np.cos(ang), 2.5 + 0.6 * np.sin(ang), np.zeros_like(ang)], 1)
        for pts in (np.concatenate([ring, ring + [0, 0, 1.4]]),):
            hull = cv2.convexHull(self.cam.project(pts).astype(np.float32))
            cv2.fillConvexPoly(img, np.round(hull * 16).astype(np.int32), mug.tolist(), cv2.LINE_AA, shift=4)
        top = self.cam.project(ring + [0, 0, 1.4])
        cv2.fillConvexPoly(img, np.round(top * 16).astype(np.int32), (mug * 0.7).tolist(), cv2.LINE_AA, shift=4)
        self._draw_box(img, np.array([float(r.uniform(5.0, 6.5)), 3.0, 0.0]), (1.8, 1.3, 1.1), 0.3,
                       np.array((0.58, 0.52, 0.44)), shade=True)
        poster = self.cam.project(np.array([[2.0, 7, 3.0], [4.5, 7, 3.0], [4.5, 7, 4.8], [2.0, 7, 4.8]]))
        cv2.fillConvexPoly(img, np.round(poster * 16).astype(np.int32), to_bgr((0.62, 0.60, 0.66)).tolist(),
                           cv2.LINE_AA, shift=4)

    # ------------------------------------------------------------------ drawing
    def _draw_box(self, img: np.ndarray, bottom: np.ndarray, size, yaw: float, rgb: np.ndarray,
                  shade: bool = True, tiles: list | None = None) -> None:
        import cv2

        pts = box_points(bottom, size, yaw)
        px = self.cam.project(pts)
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        for f, (idx, n) in enumerate(FACES):
            n = rot @ np.array(n, float)
            fc = pts[list(idx)].mean(axis=0)
            if np.dot(n, self.cam.pos - fc) <= 0:
                continue
            k = 0.5 + 0.5 * max(0.0, float(np.dot(n, LIGHT))) if shade else 1.0
            colour = to_bgr(rgb) * k
            tile = tiles[f] if tiles else None
            if tile is not None:
                self._textured_face(img, px[list(idx)], colour, tile)
                continue
            poly = np.round(px[list(idx)] * 16).astype(np.int32)
            cv2.fillConvexPoly(img, poly, colour.tolist(), cv2.LINE_AA, shift=4)

    @staticmethod
    def _textured_face(img: np.ndarray, quad: np.ndarray, colour: np.ndarray, tile: np.ndarray) -> None:
        """A face painted ``colour`` and shaded by its texture tile, mapped onto the face in perspective."""
        import cv2

        h, w = img.shape[:2]
        x0, y0 = np.floor(quad.min(axis=0)).astype(int)
        x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + 1
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 - x0 < 2 or y1 - y0 < 2:
            return
        n = tile.shape[0] - 1
        src = np.float32([[0, 0], [n, 0], [n, n], [0, n]])
        dst = (quad - [x0, y0]).astype(np.float32)
        shade = cv2.warpPerspective(tile, cv2.getPerspectiveTransform(src, dst), (x1 - x0, y1 - y0),
                                    flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        mask = np.zeros((y1 - y0, x1 - x0), np.float32)
        cv2.fillConvexPoly(mask, np.round(dst * 16).astype(np.int32), 1.0, cv2.LINE_AA, shift=4)
        sub = img[y0:y1, x0:x1]
        paint = np.clip(shade[:, :, None] * colour[None, None, :], 0, 255)
        sub[:] = sub * (1 - mask[:, :, None]) + paint * mask[:, :, None]

    def _shadow_mask(self) -> np.ndarray:
        """Soft shadows on the table: every block's and the hand's, cast along the key light."""
        import cv2

        mask = np.zeros((self.h, self.w), np.float32)

        def cast(pts: np.ndarray) -> None:
            ground = pts - (pts[:, 2:3] / LIGHT[2]) * LIGHT[None, :]
            hull = cv2.convexHull(self.cam.project(ground).astype(np.float32))
            cv2.fillConvexPoly(mask, np.round(hull * 16).astype(np.int32), 1.0, cv2.LINE_AA, shift=4)

        for b, pos in self.blocks.items():
            cast(box_points(pos, yaw=self.yaw.get(b, 0.0)))
        if self.hand[2] < 7:
            cast(self._hand_points())
        return cv2.GaussianBlur(mask, (0, 0), max(1.0, self.w / 160))

    def _hand_points(self) -> np.ndarray:
        p = self.hand
        return np.array([p + [-0.6, -0.75, -0.2], p + [0.6, -0.75, -0.2], p + [-0.6, -0.75, 0.7],
                         p + [0.6, -0.75, 0.7], p + [0.0, 3.0, 6.0], p + [0.6, 3.0, 6.0]])

    def _draw_forearm(self, img: np.ndarray) -> None:
        import cv2

        p = self.hand
        a, b = p + np.array([0.0, -0.3, 0.6]), p + np.array([0.9, 5.0, 9.0])
        n = 10
        for i in range(n):  # a tapered capsule, lit from the key light's side
            s0, s1 = i / n, (i + 1) / n
            q0, q1 = a + (b - a) * s0, a + (b - a) * s1
            u0, u1 = self.cam.project(np.stack([q0, q1]))
            r = 0.55 + 0.2 * s0
            rad = self.cam.f * r / np.linalg.norm(q0 - self.cam.pos)
            if self.robot is not None:  # a robot's link: thicker, one colour, a darker joint halfway
                colour = self.robot * (0.7 if 0.45 <= s0 < 0.55 else 1.0)
                rad *= 1.25
            else:
                colour = self.skin if (self.sleeve is None or s0 < 0.35) else self.sleeve
            cv2.line(img, tuple(np.round(u0 * 16).astype(int)), tuple(np.round(u1 * 16).astype(int)),
                     (to_bgr(colour) * 0.85).tolist(), max(2, int(rad * 2)) , cv2.LINE_AA, shift=4)

    def _draw_palm(self, img: np.ndarray) -> None:
        p = self.hand
        if self.robot is not None:  # a gripper: a wrist above what it holds, two fingers at its sides
            dark = np.clip(self.robot * 0.55 + 0.05, 0, 1)
            self._draw_box(img, p + np.array([0.0, 0.0, 0.05]), (0.8, 0.8, 0.5), 0.0, self.robot)
            for side in (-0.62, 0.62):
                self._draw_box(img, p + np.array([side, 0.0, -0.55]), (0.16, 0.5, 0.62), 0.0, dark)
            return
        # the palm in front of the upper part of what it holds (toward the camera), and the fingers
        self._draw_box(img, p + np.array([0.0, -0.75, -0.15]), (1.15, 0.3, 0.8), 0.0, self.skin)
        self._draw_box(img, p + np.array([0.0, -0.7, -0.35]), (1.0, 0.25, 0.22), 0.0, self.skin * 0.95)

    def render(self) -> np.ndarray:
        """The scene as the camera sees it (float BGR), before the camera's own effects."""
        import cv2

        img = self.background.copy()
        if self.c.shadows:
            img *= (1.0 - 0.45 * self._shadow_mask())[:, :, None]
        if self.hand[2] < 12:
            self._draw_forearm(img)
        order = sorted(self.blocks, key=lambda b: -np.linalg.norm(self.blocks[b] + [0, 0, 0.5] - self.cam.pos))
        for b in order:
            self._draw_box(img, self.blocks[b], (1, 1, 1), self.yaw.get(b, 0.0), self.rgb[b], tiles=self.tiles[b])
        if self.hand[2] < 12:
            if self.c.shadows:  # the hand's shadow falls on what lies below and behind it
                m = np.zeros((self.h, self.w), np.float32)
                pts = self.cam.project(self._hand_points()[:4] + np.array([0.35, 0.6, -0.9]))
                hull = cv2.convexHull(pts.astype(np.float32))
                cv2.fillConvexPoly(m, np.round(hull * 16).astype(np.int32), 1.0, cv2.LINE_AA, shift=4)
                m = cv2.GaussianBlur(m, (0, 0), max(1.0, self.w / 120))
                img *= (1.0 - 0.4 * m)[:, :, None]
            self._draw_palm(img)
        return img

    def centre_pixel(self, b: str) -> list[float]:
        return self.cam.project(self.blocks[b] + np.array([0, 0, 0.5]))[0].round(2).tolist()


class Drawer:
    """Performs a scenario on a :class:`Scene`, frame by frame."""

    def __init__(self, sc: Scenario, c: Conditions, width: int, height: int):
        self.sc, self.c = sc, c
        self.fps = int(c.fps or sc.fps)
        self.dt = 1.0 / self.fps
        self.scene = Scene(sc, c, width, height)
        self.rng = np.random.default_rng([sc.seed, c.seed, 5])
        self.t = 0.0

    def place_initial(self) -> None:
        s = self.scene
        if self.sc.positions:  # exactly where the scenario puts them (metres, block centres)
            from .layouts import BLOCK_M

            for b, (x, y, z) in self.sc.positions.items():
                s.blocks[b] = np.array([x / BLOCK_M, y / BLOCK_M, z / BLOCK_M - 0.5])
                s.yaw[b] = float(self.rng.normal(0, 0.04))
            return
        pending = dict(self.sc.layout)
        while pending:
            for b, (loc, on) in list(pending.items()):
                if all(o in s.blocks for o in on):
                    if on:
                        x = float(np.mean([s.blocks[o][0] for o in on]))
                        pos = np.array([x, 0.0, max(s.blocks[o][2] for o in on) + 1.0])
                    else:
                        pos = np.array([LOCATIONS[loc], 0.0, 0.0])
                    s.blocks[b] = pos + self._jitter(0.3 if on else 1.0)
                    s.yaw[b] = float(self.rng.normal(0, 0.04))
                    del pending[b]
                    break
            else:
                raise ValueError(f"scenario {self.sc.name}: blocks rest on each other in a circle")

    def _jitter(self, k: float = 1.0) -> np.ndarray:
        j = self.sc.jitter * k
        return np.array([self.rng.normal(0, j), self.rng.normal(0, 0.3 * j), 0.0])

    def target(self, mv: Move) -> np.ndarray:
        s = self.scene
        if mv.onto:
            x = float(np.mean([s.blocks[o][0] for o in mv.onto]))
            return np.array([x, 0.0, max(s.blocks[o][2] for o in mv.onto) + 1.0]) + self._jitter(0.3)
        return np.array([LOCATIONS[mv.to], 0.0, 0.0]) + self._jitter()

    def _path(self, a: np.ndarray, b: np.ndarray, seconds: float, lift: float = 0.0) -> Iterator[np.ndarray]:
        return reach(a, b, seconds, self.dt, lift)

    def _move(self, path: Iterator[np.ndarray], record: Callable[[], None], tremor: float = 0.0) -> None:
        s = self.scene
        for p in path:
            s.hand = p + (self.rng.normal(0, tremor, 3) if tremor else 0.0)
            if s.held is not None:
                s.blocks[s.held] = s.hand - np.array([0.0, 0.0, 1.0])
            record()
            self.t += self.dt

    def _hold(self, seconds: float, record: Callable[[], None], tremor: float = 0.0) -> None:
        here = self.scene.hand.copy()
        self._move((here for _ in range(max(1, int(round(seconds / self.dt))))), record, tremor)
        self.scene.hand = here
        if self.scene.held is not None:
            self.scene.blocks[self.scene.held] = here - np.array([0.0, 0.0, 1.0])

    def _speed(self) -> float:
        return float(self.rng.uniform(0.65, 1.6)) if self.c.hesitate else 1.0

    def perform(self, mv: Move, record: Callable[[], None]) -> None:
        if mv.tap:
            return self._tap(mv, record)
        s, c = self.scene, self.c
        b = mv.block
        grasp = s.blocks[b] + np.array([0.0, 0.0, 1.0])
        above = grasp + np.array([0.0, 0.3, 1.8])
        self._move(self._path(s.hand.copy(), above, 0.6 * self._speed()), record)
        if c.hesitate:
            self._hold(float(self.rng.uniform(0.2, 0.5)), record, 0.01)
        self._move(self._path(above, grasp, 0.3 * self._speed()), record)
        if c.hesitate and not mv.tap:  # a re-grasp: let go, lift the hand a little, take it again
            lift = grasp + np.array([0.0, -0.05, 0.35])
            self._move(self._path(grasp, lift, 0.2), record)
            self._move(self._path(lift, grasp, 0.2), record)
        s.held = b
        if mv.tap:
            end = grasp + np.array([0.15, 0.0, 0.0])
            self._move(self._path(grasp, end, 0.35), record, 0.004)
        else:
            end = self.target(mv) + np.array([0.0, 0.0, 1.0])
            top = max(grasp[2], end[2])
            lift = top - max(grasp[2], end[2]) + 1.4
            seconds = 1.1 * self._speed()
            if c.pause:  # up to the apex, a still hold in mid-air, then on down to the target
                apex = (grasp + end) / 2
                apex[2] = top + 1.4
                self._move(self._path(grasp, apex, seconds / 2), record, 0.006)
                self._hold(c.pause, record, 0.003)
                self._move(self._path(apex, end, seconds / 2), record, 0.006)
            else:
                self._move(self._path(grasp, end, seconds, lift=lift), record, 0.006)
        s.held = None
        s.blocks[b] = end - np.array([0.0, 0.0, 1.0])
        self._move(self._path(end, end + np.array([0.0, 0.4, 1.2]), 0.25), record)
        self._move(self._path(s.hand.copy(), np.array([end[0] * 0.5, 1.0, 14.0]), 0.5 * self._speed()), record)


    def _tap(self, mv: Move, record: Callable[[], None]) -> None:
        """A tap as a person gives it: the hand comes down beside the block (not over it), pushes it 0.15
        block along the table without lifting it, and withdraws; the block stays in view all along (the
        simulator's demonstrator taps from above, holding it)."""
        s = self.scene
        b = mv.block
        side = s.blocks[b] + np.array([-1.15, 0.0, 0.95])  # the palm's right edge just left of the block
        above = side + np.array([0.0, 0.3, 1.8])
        self._move(self._path(s.hand.copy(), above, 0.6 * self._speed()), record)
        self._move(self._path(above, side, 0.3 * self._speed()), record)
        start = s.blocks[b].copy()
        for p in self._path(side, side + np.array([0.15, 0.0, 0.0]), 0.4):
            s.hand = p + self.rng.normal(0, 0.003, 3)
            s.blocks[b] = start + np.array([max(0.0, s.hand[0] - side[0]), 0.0, 0.0])
            record()
            self.t += self.dt
        s.blocks[b] = start + np.array([0.15, 0.0, 0.0])
        end = s.hand.copy()
        self._move(self._path(end, end + np.array([-0.3, 0.4, 1.2]), 0.25), record)
        self._move(self._path(s.hand.copy(), np.array([end[0] * 0.5, 1.0, 14.0]), 0.5 * self._speed()), record)


def film(sc: Scenario, out_dir: str | Path, c: Conditions | None = None, width: int | None = None,
         height: int | None = None) -> dict[str, Path]:
    """Film a scenario under conditions into ``out_dir``; returns the paths written (as ``demonstrate``)."""
    import cv2

    c = c or Conditions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    w, h = width or sc.width, height or sc.height
    d = Drawer(sc, c, w, h)
    d.place_initial()
    d.scene.hand = np.array([0.0, 1.0, 14.0])
    # the video's length, for the camera's drifts: 1 s at each end, ~3 s a move
    fx = CameraEffects(c, w, duration=2.0 + 3.2 * len(sc.moves), stream=0)
    stills = fx.picture()
    video = out / f"{sc.name}.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), d.fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {video} (no mp4v encoder?)")
    frames: list[dict] = []
    moves: list[dict] = []
    paths = {"video": video}

    def shot(effects: CameraEffects) -> tuple[np.ndarray, tuple[float, float]]:
        img = d.scene.render()
        dx, dy = effects.offset(d.t)
        if dx or dy:
            img = cv2.warpAffine(img, np.float32([[1, 0, dx], [0, 1, dy]]), (w, h), borderMode=cv2.BORDER_REFLECT)
        return effects.finish(img, d.t), (dx, dy)

    def record() -> None:
        img, (dx, dy) = shot(fx)
        writer.write(img)
        frames.append({"frame": len(frames), "t": round(d.t, 4), "carried": d.scene.held,
                       "blocks": {b: p.round(4).tolist() for b, p in d.scene.blocks.items()},
                       "pixels": {b: [p[0] + dx, p[1] + dy] for b in d.scene.blocks
                                  for p in [d.scene.centre_pixel(b)]}})

    def picture(name: str) -> None:
        hand = d.scene.hand
        d.scene.hand = np.array([0.0, 1.0, 14.0])
        img, _ = shot(stills)
        d.scene.hand = hand
        paths[name] = out / f"{name}.png"
        cv2.imwrite(str(paths[name]), img)

    try:
        d._hold(1.0, record)
        picture("initial")
        for i, mv in enumerate(sc.moves):
            first = len(frames)
            d.perform(mv, record)
            d._hold(0.6, record)
            moves.append({"block": mv.block, "tap": mv.tap, "to": mv.to, "onto": mv.onto,
                          "first_frame": first, "last_frame": len(frames) - 1})
            if i == 0:
                picture("intermediate")
        d._hold(0.4, record)
        picture("final")
    finally:
        writer.release()
    truth = {"scenario": sc.name, "renderer": "drawn", "conditions": c.label(), "fps": d.fps, "width": w,
             "height": h, "block_size": 1.0, "block_px": d.scene.cam.f / d.scene.cam.distance,
             "moves": moves, "frames": frames}
    paths["truth"] = out / f"{sc.name}.truth.json"
    paths["truth"].write_text(json.dumps(truth))
    return paths

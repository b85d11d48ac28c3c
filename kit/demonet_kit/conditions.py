"""Webcam conditions: what a real camera and a real person bring to a demonstration video.

A :class:`Conditions` names them (exposure and white-balance drift, shake and drift of
a hand-held camera, shadows, a raised camera, a skin tone and sleeve, still clutter,
human timing, the frame rate); any renderer of demonstrations reads it (the
simulator's demonstrator and :mod:`demonet_kit.drawn`, an OpenCV renderer that is not the
simulator). :class:`CameraEffects` is the part that happens inside a camera, so both
renderers share it: auto-exposure and white balance that drift over time, sensor
noise and JPEG compression, and the per-frame offset of a shaking camera.

``conditions_for(["shake", "light"], seed=3)`` draws one instance of each named
condition from its class; ``"all"`` is every condition at once. ``"front"`` (a camera in front of
the table, raised 10-20 degrees, instead of the renderer's usual view) is one of :data:`VIEWS`: a
placement of the camera, not part of ``"all"`` (whose camera is ``raised``), but combined with any.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Iterable

import numpy as np

NAMES = ("light", "shake", "shadows", "raised", "skin", "clutter", "timing")
VIEWS = ("front",)  # other placements of the camera: with any condition, never in "all"

# skin tones (RGB, 0..1), light to dark and reddish; sleeves of low saturation
SKIN_TONES: dict[str, tuple[float, float, float]] = {
    "light": (0.95, 0.80, 0.70),
    "medium": (0.80, 0.58, 0.44),
    "tan": (0.70, 0.48, 0.33),
    "dark": (0.45, 0.29, 0.20),
    "deep": (0.30, 0.20, 0.14),
    "reddish": (0.88, 0.55, 0.47),
}
SLEEVES: dict[str, tuple[float, float, float]] = {
    "grey": (0.45, 0.45, 0.47), "navy": (0.22, 0.24, 0.33), "beige": (0.72, 0.67, 0.58),
    "olive": (0.42, 0.42, 0.33), "white": (0.88, 0.88, 0.86), "black": (0.12, 0.12, 0.13),
}

# How blocks look (``demonstrate --look``): ``plain`` saturated flat paint; ``muted`` paint of low
# saturation (down to ~0.3) with a pinkish red next to skin in hue; ``wood`` the muted paint on wood
# grain; ``printed`` saturated paint with a letter printed on each face and a gloss highlight.
LOOKS = ("plain", "muted", "wood", "printed")
# Who demonstrates (``demonstrate --demonstrator``): a bare ``hand`` (of the skin tone), a ``glove``
# (of any colour, a red one included), a robot ``arm`` (white, grey or black, with a gripper), or, in the
# simulator only, ``nao``: its own NAO-style arm carrying the scenario out with its magnet, under physics, as a
# teleoperated robot would (the drawn renderer has no such arm).
DEMONSTRATORS = ("hand", "glove", "arm", "nao")
GLOVES: dict[str, tuple[float, float, float]] = {
    "red": (0.78, 0.14, 0.12), "blue": (0.15, 0.30, 0.75), "yellow": (0.90, 0.78, 0.20),
    "black": (0.10, 0.10, 0.11), "white": (0.90, 0.90, 0.88),
}
ARMS: dict[str, tuple[float, float, float]] = {
    "white": (0.88, 0.88, 0.86), "grey": (0.55, 0.56, 0.58), "black": (0.13, 0.13, 0.14),
}
# muted paint: (hue in degrees, saturation, value) per colour name
MUTED_HSV: dict[str, tuple[float, float, float]] = {
    "red": (354.0, 0.62, 0.72), "green": (115.0, 0.36, 0.58), "blue": (215.0, 0.40, 0.62),
    "yellow": (48.0, 0.42, 0.78), "orange": (24.0, 0.50, 0.80), "magenta": (315.0, 0.35, 0.62),
    "cyan": (185.0, 0.35, 0.62), "purple": (270.0, 0.32, 0.55),
}


def block_rgb(name: str, plain: tuple[float, float, float], look: str) -> tuple[float, float, float]:
    """The paint of a block of colour ``name`` under a look (RGB 0..1): ``plain`` for plain and printed,
    the muted paint for muted and wood."""
    if look in ("muted", "wood") and name in MUTED_HSV:
        import colorsys

        h, s, v = MUTED_HSV[name]
        return colorsys.hsv_to_rgb(h / 360.0, s, v)
    return plain


def texture_tile(look: str, seed: int, size: int = 64) -> np.ndarray | None:
    """A face's texture as a multiplicative shade (size x size, float32, ~0.55..1.25), None for a flat
    face: wood grain (rings bent by noise, fine streaks), or a printed letter (dark ink) with a gloss."""
    import cv2

    rng = np.random.default_rng([seed, 31])
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    if look == "wood":
        warp = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), size / 10)
        warp *= 0.6 / (warp.std() + 1e-6)
        angle = rng.uniform(-0.3, 0.3)
        u = xx * np.cos(angle) + yy * np.sin(angle)
        rings = np.sin(2 * np.pi * (u * rng.uniform(5, 9) + warp))
        streak = cv2.GaussianBlur(rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), 0.7)
        streak *= 0.04 / (streak.std() + 1e-6)
        return (0.92 + 0.12 * rings + streak).astype(np.float32)
    if look == "printed":
        ink = np.zeros((size, size), np.uint8)
        letter = "ABCDEFGHKMNPRSTUXZ"[int(rng.integers(18))]
        scale = size / 40
        (tw, th), _ = cv2.getTextSize(letter, cv2.FONT_HERSHEY_DUPLEX, scale, 1)
        cv2.putText(ink, letter, ((size - tw) // 2, (size + th) // 2), cv2.FONT_HERSHEY_DUPLEX, scale, 255,
                    max(2, size // 16), cv2.LINE_AA)
        tile = 1.0 - 0.55 * ink.astype(np.float32) / 255
        gx, gy = rng.uniform(0.25, 0.75, 2)
        tile += 0.3 * np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / 0.01)  # a gloss highlight
        return tile
    return None


@dataclass
class Conditions:
    """What the camera and the person do. Zero / ``None`` everywhere is a clean render."""

    exposure: float = 0.0  # relative swing of the auto-exposure gain over the video (0.15 = +-15 %)
    cast: float = 0.0  # strength of a white-balance cast that drifts (0.1 = red and blue +-10 % apart)
    shake: float = 0.0  # per-frame camera shake, at most this fraction of the image width
    drift: float = 0.0  # slow camera drift over the whole video, fraction of the image width
    shadows: bool = False
    elevation: float = 0.0  # degrees the camera is raised above the renderer's usual view
    front: float = 0.0  # a camera in front of the table, this many degrees above it (0: the renderer's view)
    skin: str | None = None  # a name from SKIN_TONES (None: the renderer's own)
    sleeve: str | None = None  # a name from SLEEVES (None: bare forearm)
    clutter: bool = False
    pause: float = 0.0  # seconds the person holds the block still in mid-air, once per carry
    hesitate: bool = False  # hesitations before a grasp, a re-grasp, uneven speed
    noise: float = 0.0  # sensor noise (grey levels, sigma)
    jpeg: int = 0  # JPEG quality of every frame (0: none)
    fps: int | None = None  # None: the scenario's frame rate
    look: str = "plain"  # how the blocks look (LOOKS)
    demonstrator: str = "hand"  # who demonstrates (DEMONSTRATORS)
    wear: str | None = None  # the glove's (GLOVES) or the arm's (ARMS) colour; None: drawn from the seed
    seed: int = 0
    names: tuple[str, ...] = field(default_factory=tuple)

    @property
    def clean(self) -> bool:
        return not self.names

    def camera_elevation(self, usual: float) -> float:
        """Degrees above the table the camera looks down from, for a renderer whose usual view is ``usual``."""
        return (self.front or usual) + self.elevation

    def label(self) -> str:
        extra = [x for x, plain in ((self.look, "plain"), (self.demonstrator, "hand")) if x != plain]
        return "+".join(list(self.names) + extra) if self.names or extra else "clean"

    def wear_rgb(self) -> tuple[float, float, float] | None:
        """The glove's or the robot arm's colour (None for a bare hand)."""
        table = GLOVES if self.demonstrator == "glove" else ARMS if self.demonstrator == "arm" else None
        if table is None:
            return None
        name = self.wear or list(table)[int(np.random.default_rng([self.seed, 17]).integers(len(table)))]
        if name not in table:
            raise ValueError(f"unknown {self.demonstrator} colour {name!r}; one of {', '.join(table)}")
        return table[name]


def with_look(c: "Conditions", look: str | None = None, demonstrator: str | None = None) -> "Conditions":
    """``c`` with a look and a demonstrator (``glove:red``, ``arm:black``: with its colour), checked."""
    look = look or c.look
    who, _, wear = (demonstrator or c.demonstrator).partition(":")
    if look not in LOOKS:
        raise ValueError(f"unknown look {look!r}; looks: {', '.join(LOOKS)}")
    if who not in DEMONSTRATORS:
        raise ValueError(f"unknown demonstrator {who!r}; demonstrators: {', '.join(DEMONSTRATORS)}")
    if who == "nao" and wear:
        raise ValueError("the NAO-style arm demonstrates in its own colours: --demonstrator nao takes none")
    if who == "nao" and c.front:
        raise ValueError("the NAO-style arm stands on the camera's side of the table: a front camera 10-20 degrees "
                         "up sees its shoulder, not the blocks; film the arm from the usual view")
    out = replace(c, look=look, demonstrator=who, wear=wear or c.wear)
    out.wear_rgb()  # an unknown colour is an error now, not when filming
    return out


def conditions_for(names: Iterable[str] | str, seed: int = 0) -> Conditions:
    """One draw from the class of each named condition (``"all"``: every one)."""
    if isinstance(names, str):
        names = [n for n in names.replace("+", ",").split(",") if n]
    names = list(names)
    if "all" in names:
        names = list(NAMES)
    unknown = [n for n in names if n not in NAMES and n not in VIEWS and n != "clean"]
    if unknown:
        raise ValueError(f"unknown condition(s) {', '.join(unknown)}; conditions: {', '.join(NAMES)}, all, "
                         f"and the views {', '.join(VIEWS)}")
    names = [n for n in names if n != "clean"]
    rng = np.random.default_rng(seed)
    c = Conditions(seed=seed, names=tuple(names), noise=3.0 if names else 0.0, jpeg=80 if names else 0)
    if "light" in names:
        c = replace(c, exposure=float(rng.uniform(0.10, 0.15)), cast=float(rng.uniform(0.06, 0.12)))
    if "shake" in names:
        c = replace(c, shake=float(rng.uniform(0.006, 0.010)), drift=float(rng.uniform(0.004, 0.010)))
    if "shadows" in names:
        c = replace(c, shadows=True)
    if "raised" in names:
        c = replace(c, elevation=float(rng.uniform(8.0, 14.0)))
    if "front" in names:  # (a draw of its own, so that adding it changes no other condition's draw)
        c = replace(c, front=float(np.random.default_rng([seed, 20]).uniform(10.0, 20.0)))
    if "skin" in names:
        tones = list(SKIN_TONES)
        c = replace(c, skin=tones[int(rng.integers(len(tones)))],
                    sleeve=list(SLEEVES)[int(rng.integers(len(SLEEVES)))])
    if "clutter" in names:
        c = replace(c, clutter=True)
    if "timing" in names:
        c = replace(c, pause=float(rng.uniform(0.5, 1.0)), hesitate=True)
    return c


class CameraEffects:
    """The camera's own part of the conditions, as a function of time: ``gain(t)`` and the colour
    cast (auto-exposure and white balance), ``offset(t)`` (shake and drift, pixels) and ``finish``
    (noise, then JPEG). ``picture=True`` is a still taken at another moment: its own exposure and cast,
    so that pictures and the demonstration never share them."""

    def __init__(self, c: Conditions, width: int, duration: float = 10.0, stream: int = 0):
        self.c = c
        self.width = width
        self.duration = max(duration, 1.0)
        self.rng = np.random.default_rng([c.seed, stream, 7])
        r = self.rng
        self.phase = r.uniform(0, 2 * np.pi, 4)
        self.period = r.uniform(3.0, 6.0)  # a slow auto-exposure swing, seconds
        self.cast_dir = r.choice([-1.0, 1.0])  # warm (+) or cool (-) first
        self.drift_dir = r.normal(size=2)
        self.drift_dir /= np.linalg.norm(self.drift_dir) + 1e-9
        self.frame = 0

    def gain(self, t: float) -> float:
        c = self.c
        swing = 0.7 * np.sin(2 * np.pi * t / self.period + self.phase[0]) + 0.3 * np.sin(
            2 * np.pi * t / (self.period * 2.7) + self.phase[1])
        return float(1.0 + c.exposure * swing)

    def cast_gains(self, t: float) -> np.ndarray:
        """Per-channel gains (B, G, R)."""
        k = self.c.cast * self.cast_dir * np.cos(2 * np.pi * t / (self.duration * 1.3) + self.phase[2])
        return np.array([1.0 - k, 1.0 - 0.2 * k, 1.0 + k])

    def offset(self, t: float) -> tuple[float, float]:
        """The camera's image offset at time t (pixels): jitter within ``shake`` of the width, and a
        drift that grows to ``drift`` of the width over the video."""
        c = self.c
        if not c.shake and not c.drift:
            return 0.0, 0.0
        a = c.shake * self.width
        jx, jy = np.clip(self.rng.normal(0, a / 2.0, 2), -a, a)
        d = c.drift * self.width * min(1.0, t / self.duration)
        return float(jx + d * self.drift_dir[0]), float(jy + d * self.drift_dir[1])

    def picture(self) -> "CameraEffects":
        """The effects of a still taken apart from the video: another exposure and cast."""
        return CameraEffects(self.c, self.width, self.duration, stream=int(self.rng.integers(1, 1 << 30)))

    def finish(self, img: np.ndarray, t: float) -> np.ndarray:
        """Exposure, white balance, noise and compression of one frame (BGR, uint8 or float; uint8 out)."""
        import cv2

        c = self.c
        img = img.astype(np.float32, copy=False)
        if c.exposure or c.cast:
            g = self.cast_gains(t) * self.gain(t)
            img = cv2.multiply(img, (float(g[0]), float(g[1]), float(g[2]), 0.0))
        if c.noise:
            noise = np.empty_like(img)
            cv2.setRNGSeed(int(self.rng.integers(1 << 31)))  # reproducible: OpenCV's generator is global
            cv2.randn(noise, 0.0, float(c.noise))
            img = cv2.add(img, noise)
        out = np.clip(img, 0, 255, out=img).astype(np.uint8)
        if c.jpeg:
            out = cv2.imdecode(cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(c.jpeg)])[1],
                               cv2.IMREAD_COLOR)
        return out

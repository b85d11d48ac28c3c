"""What the vision sees, as a picture: every block found (its colour, and its state where a vision reads
one), the demonstrator's region, and every region rejected with why (``demonet look``).

``look_image(img, vision)`` segments one picture (and names its blocks and their states as ``vision``
reads them, or says why it refuses the picture); ``look_video(path, frames)`` carries the segmentation
through a video (the demonstrator's region from frame to frame). Each returns :class:`Look`: what was
found, ``summary()`` as one line, and ``draw()`` an overlay (BGR) on the frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .segment import Blob, Rejected, Scene, Segmenter, hue_name, segment_scene
from .tracker import picture_regions


@dataclass
class Found:
    name: str  # the colour (the model's label where a vision gave one)
    bbox: tuple[float, float, float, float]
    state: str = ""  # "L, none" where a vision read one
    hue: float = 0.0


@dataclass
class Look:
    image: np.ndarray
    blocks: list[Found] = field(default_factory=list)
    demonstrator: list[tuple[float, float, float, float]] = field(default_factory=list)
    rejected: list[Rejected] = field(default_factory=list)
    frame: int | None = None
    error: str = ""  # what the model's vision says of the picture, where it refuses it

    def summary(self) -> str:
        names = ", ".join(b.name for b in self.blocks) or "none"
        why: dict[str, int] = {}
        for r in self.rejected:
            if r.reason != "demonstrator":
                why[r.reason] = why.get(r.reason, 0) + 1
        n = len(self.demonstrator)
        out = (f"{len(self.blocks)} block{'s' if len(self.blocks) != 1 else ''}: {names}; "
               f"demonstrator: {n} region{'s' if n != 1 else ''}")
        if why:
            out += "; rejected: " + ", ".join(f"{k} {v}" for k, v in sorted(why.items()))
        out += f"; the model's vision: {self.error}" if self.error else ""
        return (f"frame {self.frame}: " if self.frame is not None else "") + out

    def draw(self) -> np.ndarray:
        img = self.image.copy()
        h, w = img.shape[:2]
        thick = max(1, w // 320)
        font = 0.35 * max(1.0, w / 480)
        for x, y, bw, bh in self.demonstrator:
            over = img.copy()
            cv2.rectangle(over, (int(x), int(y)), (int(x + bw), int(y + bh)), (255, 0, 255), -1)
            img = cv2.addWeighted(over, 0.25, img, 0.75, 0)
            cv2.putText(img, "demonstrator", (int(x) + 2, int(y + bh) - 4), cv2.FONT_HERSHEY_SIMPLEX, font,
                        (255, 0, 255), thick, cv2.LINE_AA)
        for r in self.rejected:
            if r.reason == "demonstrator":
                continue
            x, y, bw, bh = (int(v) for v in r.bbox)
            cv2.rectangle(img, (x, y), (x + bw, y + bh), (128, 128, 128), thick)
            cv2.putText(img, r.reason, (x, max(8, y - 2)), cv2.FONT_HERSHEY_SIMPLEX, font * 0.9, (128, 128, 128),
                        thick, cv2.LINE_AA)
        for b in self.blocks:
            x, y, bw, bh = (int(v) for v in b.bbox)
            colour = colour_of(b.hue)
            cv2.rectangle(img, (x, y), (x + bw, y + bh), colour, thick + 1)
            label = b.name + (f" ({b.state})" if b.state else "")
            cv2.putText(img, label, (x, max(8, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, font, (255, 255, 255), thick + 2,
                        cv2.LINE_AA)
            cv2.putText(img, label, (x, max(8, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, font, colour, thick, cv2.LINE_AA)
        return img


def colour_of(hue: float) -> tuple[int, int, int]:
    """A saturated BGR colour of an OpenCV hue (0..180), for drawing a block's box in its own colour."""
    return tuple(int(v) for v in cv2.cvtColor(np.uint8([[[int(hue) % 180, 230, 230]]]), cv2.COLOR_HSV2BGR)[0, 0])


def _block_shaped(b: Blob) -> bool:
    x, y, w, h = b.bbox
    return 0.45 < w / max(h, 1.0) < 2.2


def _classify(img: np.ndarray, blobs: list[Blob], scene: Scene, frame: int | None = None) -> Look:
    look = Look(image=img, frame=frame, demonstrator=scene.mover_boxes(), rejected=list(scene.rejected))
    for b in blobs:
        if b.mover > 0.5:
            continue  # the demonstrator's (its region is drawn as a whole)
        if not _block_shaped(b):
            look.rejected.append(Rejected(b.bbox, "not block-shaped", b.hue))
            continue
        look.blocks.append(Found(hue_name(b.hue), b.bbox, hue=b.hue))
    return look


def look_image(img: np.ndarray, vision: Any = None) -> Look:
    """One picture: the blocks (named and in their states by ``vision``'s ``blocks_in_image`` when given),
    the demonstrator, the rejected regions."""
    blobs, scene = segment_scene(img)
    blobs, specks, _bp = picture_regions(blobs)  # as the vision reads a picture
    look = _classify(img, blobs, scene)
    look.rejected += [Rejected(b.bbox, "too small", b.hue) for b in specks]
    if vision is not None:
        try:
            seen = vision.blocks_in_image(img)
        except ValueError as exc:  # what plan would say of this picture: shown, not swallowed
            look.error = str(exc)
            seen = []
        for f in look.blocks:  # the vision's names and states for the blocks it found there
            cx, cy = f.bbox[0] + f.bbox[2] / 2, f.bbox[1] + f.bbox[3] / 2
            near = min(seen, key=lambda s: np.hypot(s.pixel[0] - cx, s.pixel[1] - cy), default=None)
            if near is not None and np.hypot(near.pixel[0] - cx, near.pixel[1] - cy) < max(f.bbox[2:]):
                f.name = near.colour
                f.state = f"{near.state.location}, {near.state.relation}" if near.state else ""
    return look


def look_video(path: str | Path, frames: list[int] | None = None, count: int = 6) -> list[Look]:
    """Chosen frames of a video (``frames``, or ``count`` spread over it), the segmentation carried from
    frame to frame as the vision does it."""
    from demonet.perception.sources import read_video

    video, _ = read_video(path)
    if not video:
        raise ValueError(f"{path}: no frames")
    if frames and max(frames) >= len(video):
        raise ValueError(f"{path} has {len(video)} frames (0-{len(video) - 1}); no frame {max(frames)}")
    want = set(frames) if frames else set(np.linspace(0, len(video) - 1, min(count, len(video))).round().astype(int))
    seg = Segmenter()
    out = []
    for i, img in enumerate(video):
        blobs = seg(img, debug=i in want)
        if i in want:
            out.append(_classify(img, blobs, seg.scene, frame=i))
    return out

"""The core's sources: a video file (any container OpenCV reads) and a still image.

Frames leave as raw ``bgr8`` bytes with their header; the last frame of a stream
is an ``eos`` marker so downstream stages know a demonstration ended.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .messages import Frame


class SourceError(ValueError):
    """A video or image that cannot be read."""


def frame_from_array(img: np.ndarray, seq: int, stamp: float, demo: str = "", camera: str = "front") -> Frame:
    h, w = img.shape[:2]
    return Frame(camera=camera, seq=seq, stamp=stamp, width=w, height=h, encoding="bgr8",
                 data=np.ascontiguousarray(img, dtype=np.uint8).tobytes(), demo=demo)


def array_from_frame(frame: Frame) -> np.ndarray:
    import cv2

    if frame.encoding == "bgr8":
        need = frame.width * frame.height * 3
        if len(frame.data) != need:
            raise ValueError(f"bgr8 frame {frame.seq}: {len(frame.data)} bytes, expected {need} "
                             f"for {frame.width}x{frame.height}")
        return np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)
    if frame.encoding in ("jpeg", "png"):
        img = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"{frame.encoding} frame {frame.seq} does not decode")
        return img
    raise ValueError(f"frame {frame.seq}: unknown encoding {frame.encoding!r} (bgr8, jpeg, png)")


def eos_frame(seq: int, demo: str, camera: str = "front") -> Frame:
    return Frame(camera=camera, seq=seq, stamp=time.time(), width=0, height=0, encoding="bgr8", data=b"",
                 demo=demo, eos=True)


def read_video(path: str | Path) -> tuple[list[np.ndarray], float]:
    """Every frame of a video and its frame rate; a clear error if it cannot be read."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{path}: no such video file")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise SourceError(f"{path}: OpenCV cannot open this video (corrupt, or not a video)")
        fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
        frames = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            frames.append(img)
    finally:
        cap.release()
    if not frames:
        raise SourceError(f"{path}: the video decodes to no frames (empty, truncated or corrupt)")
    return frames, float(fps if 0 < fps < 1000 else 30.0)


def read_image(path: str | Path) -> np.ndarray:
    import cv2

    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{path}: no such image file")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SourceError(f"{path}: not an image OpenCV can read")
    return img


class VideoSource:
    """Plays a video file frame by frame (not live: played with back-pressure)."""

    live = False

    def __init__(self, options: dict[str, Any]):
        if "path" not in options:
            raise ValueError("the video source needs a path (--option path=FILE.mp4)")
        self.path = Path(options["path"])
        self.demo = str(options.get("demo") or self.path.stem)
        self.camera = str(options.get("camera", "front"))
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        ok = cap.isOpened()
        self.fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
        self.count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        cap.release()
        if not self.path.is_file():
            raise SourceError(f"{self.path}: no such video file")
        if not ok:
            raise SourceError(f"{self.path}: OpenCV cannot open this video (corrupt, or not a video)")

    def frames(self) -> Iterator[Frame]:
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        seq = 0
        try:
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                yield frame_from_array(img, seq, seq / self.fps, self.demo, self.camera)
                seq += 1
        finally:
            cap.release()
        if seq == 0:
            raise SourceError(f"{self.path}: the video decodes to no frames (empty, truncated or corrupt)")
        yield eos_frame(seq, self.demo, self.camera)


class ImageSource:
    """One still picture, then the end of the stream."""

    live = False

    def __init__(self, options: dict[str, Any]):
        if "path" not in options:
            raise ValueError("the image source needs a path (--option path=FILE.png)")
        self.path = Path(options["path"])
        self.img = read_image(self.path)
        self.demo = str(options.get("demo") or self.path.stem)

    def frames(self) -> Iterator[Frame]:
        yield frame_from_array(self.img, 0, 0.0, self.demo)
        yield eos_frame(1, self.demo)

"""The core's sources: a video file (any container OpenCV reads) and a still image.

Frames leave as raw ``bgr8`` bytes with their header; the last frame of a stream
is an ``eos`` marker so downstream stages know a demonstration ended.
"""

from __future__ import annotations

import os

# FFmpeg's own messages ("moov atom not found", ...) would come before our one-line error on stderr; the
# error says what is wrong. (Read by OpenCV when it first opens a video; a user's own setting wins.)
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import threading
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from demonet.contract.messages import Frame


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


MAX_PIXELS = 40_000_000  # a picture larger than this (40 MP, e.g. 7700x5200) is refused before decoding
# (PNG and JPEG from their headers here; every format by OpenCV's own cap, set to this in demonet/__init__.py)


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG's or JPEG's header, without decoding it; None for other formats."""
    with open(path, "rb") as fh:
        head = fh.read(32)
        if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
            return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        if head[:2] != b"\xff\xd8":
            return None
        fh.seek(2)
        while True:  # JPEG markers up to the frame header (SOF0-SOF15 but DHT, JPG, DAC)
            marker = fh.read(2)
            if len(marker) < 2 or marker[0] != 0xFF:
                return None
            kind = marker[1]
            if kind in (0xD8, 0x01) or 0xD0 <= kind <= 0xD7:
                continue
            length = int.from_bytes(fh.read(2), "big")
            if 0xC0 <= kind <= 0xCF and kind not in (0xC4, 0xC8, 0xCC):
                body = fh.read(5)
                return int.from_bytes(body[3:5], "big"), int.from_bytes(body[1:3], "big")
            fh.seek(length - 2, 1)


def read_image(path: str | Path) -> np.ndarray:
    import cv2

    path = Path(path)
    if not path.is_file():
        raise SourceError(f"{path}: no such image file")
    size = image_size(path)
    if size is not None and size[0] * size[1] > MAX_PIXELS:
        raise SourceError(f"{path}: a {size[0]}x{size[1]} picture is larger than the {MAX_PIXELS // 1_000_000} "
                          "megapixels demonet reads")
    try:  # every other format OpenCV reads: its decoders refuse past OPENCV_IO_MAX_IMAGE_PIXELS (demonet/__init__)
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    except cv2.error as exc:
        if "CV_IO_MAX_IMAGE_PIXELS" in str(exc):
            raise SourceError(f"{path}: the picture is larger than the {MAX_PIXELS // 1_000_000} megapixels "
                              "demonet reads") from None
        raise SourceError(f"{path}: not an image OpenCV can read") from None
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
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0)
        cap.release()
        if not self.path.is_file():
            raise SourceError(f"{self.path}: no such video file")
        if not ok:
            raise SourceError(f"{self.path}: OpenCV cannot open this video (corrupt, or not a video)")
        if w * h > MAX_PIXELS:
            raise SourceError(f"{self.path}: a {w}x{h} video is larger than the {MAX_PIXELS // 1_000_000} "
                              "megapixels demonet reads")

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


class CameraSource:
    """A live camera: an OpenCV capture (a device index such as ``0``, a stream URL, or a video file,
    which is then played at its real frame rate through the same live path).

    Frames are live: a reader thread keeps only the newest frame, and the stream hands out whatever is
    newest when asked (latest-frame semantics; ``dropped`` counts the frames nobody took). Stamps are
    seconds since the camera opened. A demonstration ends (an ``eos`` frame, and the next frames belong to
    a new one, ``<demo>-2``, ``<demo>-3`` ...) when

    - nothing has moved for ``idle`` seconds (default 3; 0: never) after something did: a person who
      stops and steps back has finished a demonstration;
    - ``end_demo()`` is called (``demonet learn --camera`` calls it when Enter is pressed);
    - the capture ends (a file's last frame, a camera unplugged), or ``seconds`` have passed.

    Options: ``device`` (required), ``demo`` (default ``camera``), ``idle``, ``seconds``,
    ``fps`` (the pace of a file; default the file's own)."""

    live = True

    def __init__(self, options: dict[str, Any]):
        if "device" not in options:
            raise ValueError("the camera source needs a device (--option device=0, a URL or a video file)")
        dev = str(options["device"])
        self.device: int | str = int(dev) if dev.isdigit() else dev
        self.prefix = str(options.get("demo") or "camera")
        self.idle = float(options.get("idle", 3.0))
        self.seconds = float(options.get("seconds", 0) or 0)
        self.pace = float(options.get("fps", 0) or 0)
        self.camera = str(options.get("camera", "front"))
        self.demos: list[str] = []
        self.dropped = 0
        self._end = self._stop = False
        self.path = Path(dev) if isinstance(self.device, str) and Path(dev).is_file() else None
        import cv2

        cap = cv2.VideoCapture(self.device)
        ok = cap.isOpened()
        self.fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
        self.count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) if self.path else 0
        cap.release()
        if not ok:
            raise SourceError(f"camera {dev!r}: OpenCV cannot open it (no such device, URL or video)")
        self.demo = f"{self.prefix}-1"

    def end_demo(self) -> None:
        """End the current demonstration now (thread-safe)."""
        self._end = True

    def stop(self) -> None:
        """End the current demonstration and the stream (thread-safe)."""
        self._stop = True

    def _reader(self, slot: dict, cv: "threading.Condition", stop: "threading.Event") -> None:
        import cv2

        cap = cv2.VideoCapture(self.device)
        rate = self.pace or (self.fps if self.path else 0)
        t0 = time.monotonic()
        n = 0
        try:
            while not stop.is_set():
                ok, img = cap.read()
                if not ok:
                    break
                if rate:  # a file: as fast as a camera would give it
                    delay = t0 + n / rate - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                n += 1
                with cv:
                    if slot.get("img") is not None:
                        self.dropped += 1
                    slot["img"], slot["t"] = img, time.monotonic() - t0
                    cv.notify_all()
        finally:
            cap.release()
            with cv:
                slot["done"] = True
                cv.notify_all()

    def frames(self) -> Iterator[Frame]:
        import threading

        slot: dict = {}
        cv = threading.Condition()
        stop = threading.Event()
        reader = threading.Thread(target=self._reader, args=(slot, cv, stop), daemon=True, name="camera")
        reader.start()
        idle = IdleDetector(self.idle)
        seq, k = 0, 1
        self.demo = f"{self.prefix}-{k}"
        self.demos = [self.demo]
        t = 0.0
        try:
            while True:
                with cv:
                    cv.wait_for(lambda: slot.get("img") is not None or slot.get("done"), timeout=5.0)
                    img, t, done = slot.pop("img", None), slot.get("t", t), slot.get("done", False)
                if img is None:
                    if done:
                        break
                    continue
                yield frame_from_array(img, seq, t, self.demo, self.camera)
                seq += 1
                if (self.seconds and t >= self.seconds) or self._stop:
                    break
                if idle.update(img, t) or self._end:
                    self._end = False
                    idle = IdleDetector(self.idle)
                    yield eos_frame(seq, self.demo, self.camera)
                    seq += 1
                    k += 1
                    self.demo = f"{self.prefix}-{k}"
                    self.demos.append(self.demo)
        finally:
            stop.set()
            reader.join(timeout=2)
        if seq == 0:
            raise SourceError(f"camera {self.device!r}: no frames")
        yield eos_frame(seq, self.demo, self.camera)


class IdleDetector:
    """Has the scene been still for ``seconds`` after it moved? Frame differencing on a small, blurred
    grey image against the image of ~0.3 s before: a moving hand changes a good part of it; sensor noise,
    compression and a camera's small shake change next to nothing."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self.history: list[tuple[float, np.ndarray]] = []
        self.moved = False
        self.last_motion = 0.0

    def update(self, img: np.ndarray, t: float) -> bool:
        if self.seconds <= 0:
            return False
        import cv2

        small = cv2.GaussianBlur(cv2.cvtColor(cv2.resize(img, (64, 48), interpolation=cv2.INTER_AREA),
                                              cv2.COLOR_BGR2GRAY), (5, 5), 0).astype(np.int16)
        self.history.append((t, small))
        while len(self.history) > 2 and self.history[1][0] <= t - 0.3:
            self.history.pop(0)
        ref = self.history[0][1]
        changed = float(np.mean(np.abs(small - ref) > 18))
        if changed > 0.01:
            self.moved, self.last_motion = True, t
        return self.moved and t - self.last_motion >= self.seconds

"""Recording a cell's traffic to MCAP and playing it back.

A recording has one MCAP channel per key (the topic is the key below the cell,
``frames/front``, ``motions``, ...), each message is the MessagePack payload as it
travelled, and each channel's schema is the JSON schema of its message type
(msgspec), so Foxglove and other MCAP tools can list and decode it. Raw frames are
stored re-encoded as JPEG (a recording of a video costs a few MB). Chunks are zstd
compressed.

Replay publishes the messages again in their recorded order, at the recorded pace
times ``rate`` or as fast as possible. ``frames_only`` plays just the frames, through
the same credit-based source runner as a video file, so that a vision stage in
another process sees every frame however fast the replay runs.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import msgspec

from . import messages as m
from .bus import Bus

# the message type carried on each key (below demonet/<cell>/)
KEY_TYPES: list[tuple[str, Any]] = [
    ("frames/", m.Frame), ("observations", m.Observations), ("motions", m.MotionMsg), ("net", m.NetMsg),
    ("robot/hw/", m.HwTrajectory),
]


def type_of(topic: str) -> Any:
    for prefix, kind in KEY_TYPES:
        if topic == prefix or (prefix.endswith("/") and topic.startswith(prefix)):
            return kind
    return None


def _schema_name(kind: Any) -> str:
    return getattr(kind, "__name__", None) or "|".join(a.__name__ for a in kind.__args__)


def jpeg_frame(payload: bytes, quality: int = 80) -> bytes:
    """A raw bgr8 frame's payload re-encoded as JPEG (others unchanged)."""
    import cv2
    import numpy as np

    frame = m.decode(m.Frame, payload)
    if frame.encoding != "bgr8" or frame.eos:
        return payload
    img = np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        return payload
    frame.data, frame.encoding = buf.tobytes(), "jpeg"
    return m.encode(frame)


class Recorder:
    """Subscribes to a cell (or ``keys`` below it) and writes every sample to an MCAP file."""

    def __init__(self, bus: Bus, out: str | Path, keys: str = "**", jpeg_quality: int = 80):
        from mcap.writer import CompressionType, Writer

        self.path = Path(out)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="demonet")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._lock = threading.Lock()
        self._prefix = bus.keys.prefix + "/"
        self.quality = jpeg_quality
        self.count = 0
        self._closed = False
        bus.on_sample(f"{bus.keys.prefix}/{keys}", self._on_sample)

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            kind = type_of(topic)
            name = _schema_name(kind) if kind is not None else "bytes"
            if name not in self._schemas:
                schema = msgspec.json.schema(kind) if kind is not None else {"type": "string"}
                self._schemas[name] = self._writer.register_schema(name=f"demonet.{name}", encoding="jsonschema",
                                                                   data=json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="msgpack", schema_id=self._schemas[name],
                metadata={"schema_version": str(m.SCHEMA)})
        return self._channels[topic]

    def _on_sample(self, sample: Any) -> None:
        key = str(sample.key_expr)
        topic = key[len(self._prefix):] if key.startswith(self._prefix) else key
        payload = sample.payload.to_bytes()
        if topic.startswith("frames/"):
            try:
                payload = jpeg_frame(payload, self.quality)
            except m.MalformedMessage:
                pass
        now = time.time_ns()
        with self._lock:
            if self._closed:
                return
            self._writer.add_message(self._channel(topic), log_time=now, data=payload, publish_time=now,
                                     sequence=self.count)
            self.count += 1

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._fh.close()


def read_messages(path: str | Path, keys: str | None = None) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time in ns, payload) in recorded order; ``keys``: a topic prefix such as ``frames/``."""
    from mcap.reader import make_reader

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such recording")
    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            for _schema, channel, message in reader.iter_messages(log_time_order=True):
                if keys and not channel.topic.startswith(keys.rstrip("*").rstrip("/")):
                    continue
                yield channel.topic, message.log_time, message.data
        except Exception as exc:  # the mcap library raises several types for a damaged file
            raise ValueError(f"{path}: not a readable MCAP recording ({type(exc).__name__}: {exc})") from None


class McapSource:
    """The frames of a recording as a (non-live) source: played with back-pressure."""

    live = False

    def __init__(self, options: dict[str, Any]):
        if "path" not in options:
            raise ValueError("the mcap source needs a path (--option path=FILE.mcap)")
        self.path = Path(options["path"])
        next(iter(read_messages(self.path, "frames/")), None)  # fail early on a bad file

    def frames(self) -> Iterator[m.Frame]:
        for _topic, _t, data in read_messages(self.path, "frames/"):
            try:
                yield m.decode(m.Frame, data)
            except m.MalformedMessage:
                continue


def replay(bus: Bus, path: str | Path, rate: float = 1.0, fast: bool = False, keys: str | None = None) -> int:
    """Publish a recording's messages into ``bus``'s cell; returns how many."""
    pubs: dict[str, Any] = {}
    first: int | None = None
    t0 = time.monotonic()
    n = 0
    for topic, log_time, data in read_messages(path, keys):
        if first is None:
            first = log_time
        if not fast:
            due = t0 + (log_time - first) / 1e9 / max(rate, 1e-6)
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        pub = pubs.get(topic)
        if pub is None:
            pub = pubs[topic] = bus.publisher(f"{bus.keys.prefix}/{topic}")
        pub.put_bytes(data)
        n += 1
    return n

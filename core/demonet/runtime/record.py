"""Recording a cell's traffic to MCAP that Foxglove decodes, and playing it back.

A recording has one MCAP channel per zenoh key, its topic the full key
(``demonet/<cell>/frames/front``, ``demonet/<cell>/motions``, ...). Each message is the bus
message as JSON (``message_encoding`` ``json``; bytes such as a frame's image as base64), its
channel's schema the message type's JSON Schema (``jsonschema``) named ``demonet.<Type>``, in the
dialect Foxglove's and Lichtblick's readers take (:mod:`demonet.contract.wire`'s ``channel`` dialect: a flat
object, one type per field; :func:`demonet.contract.wire.to_channel`): any MCAP tool, Foxglove included,
decodes every field. The bus itself stays MessagePack; the conversion is made here, at record time,
and undone at replay, so a replayed message is the one that travelled, field for field (raw frames
are stored as JPEG; a message JSON cannot hold, with a NaN in it, say, is kept as it came, base64,
on ``<key>/raw``).

Log times, and the header stamps of the images and annotations, are the camera's time
(:class:`CameraClock`): a video's own timestamps, a live camera's capture time, so that a recording
plays at 1x as it was filmed however fast the cell worked; what a stage makes of a frame is logged
at that frame's time, a message without a stamp of its own just after the frame before it.
``demonet record --profile ros2`` writes ROS 2 messages instead (:mod:`demonet.tools.ros2`).

Beside them, what Foxglove's panels show, as protobuf with Foxglove's own schemas (from
foxglove-sdk): each camera's frames as ``foxglove.CompressedImage`` on ``<frames key>/image``;
the vision's tracked blocks as ``foxglove.ImageAnnotations`` on ``<frames key>/annotations``
(a box per block, its colour label and state); and the net, drawn with the marking the tracked
blocks are in, as a PNG ``foxglove.CompressedImage`` on ``demonet/<cell>/net/picture``. Replay
skips these derived channels.

Recordings made before this format (one channel per key below the cell, MessagePack payloads,
as in tests/data) are read and replayed as well. Chunks are zstd compressed; the header says
profile ``demonet`` and library ``demonet <version>``.

Replay publishes the messages again in their log times' order (the camera's), at the recorded pace
times ``rate`` or as fast as possible. ``frames_only`` plays just the frames, through
the same credit-based source runner as a video file, so that a vision stage in
another process sees every frame however fast the replay runs.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import msgspec

from demonet.contract import messages as m
from .bus import Bus
from demonet.contract.keyspace import KEYSPACE, KeySpace
from demonet.contract.wire import from_channel, json_schema, name_of, to_channel

log = logging.getLogger("demonet.record")

# the message type carried on each recorded key (below demonet/<cell>/: its pattern), and its schema's name:
# from the key-space's declaration (demonet.contract.keyspace, ``recorded``)
def key_types(space: KeySpace = KEYSPACE) -> list[tuple[str, Any, str]]:
    return [(k.pattern, k.payload, name_of(k.payload)) for k in space.recorded]


KEY_TYPES = key_types()
DERIVED = ("/image", "/annotations", "net/picture")  # what Foxglove shows; not bus messages
# a sample that is no demonet message (a key demonet does not know, or a malformed payload), kept as it came
RAW_SCHEMA = ("demonet.Raw", "jsonschema", json.dumps({
    "$schema": "http://json-schema.org/draft-07/schema#", "title": "demonet.Raw", "type": "object", "properties": {"base64": {"type": "string", "contentEncoding": "base64"}},
    "required": ["base64"]}).encode())


def _below_cell(topic: str) -> str:
    """A channel's topic as the key below the cell: ``demonet/<cell>/frames/front`` -> ``frames/front``
    (recordings of the first format already have it so)."""
    parts = topic.split("/")
    return "/".join(parts[2:]) if len(parts) > 2 and parts[0] == "demonet" else topic


def type_of(topic: str, space: KeySpace = KEYSPACE) -> Any:
    """The message type recorded on ``topic`` (a full key, or one below the cell; None: no recorded key)."""
    entry = _entry(topic, space)
    return entry[1] if entry else None


def _entry(topic: str, space: KeySpace = KEYSPACE) -> tuple[str, Any, str] | None:
    topic = _below_cell(topic)
    if topic.endswith(DERIVED):
        return None
    found = space.find(topic)
    if found is None or not found[0].recorded:
        return None
    key = found[0]
    return key.pattern, key.payload, name_of(key.payload)


class CameraClock:
    """Log times on the camera's timeline, so that a recording plays at 1x as it was filmed.

    A frame's (or its observations') ``stamp`` is the camera's time: a video's own (seconds from its first
    frame), a live camera's capture time (seconds from when it opened), or, above ``EPOCH``, a wall-clock
    time already (a third party's camera). A stream's relative stamps are placed after what was logged
    before: ``base + stamp``, ``base`` fixed at its first frame (when it arrives, or the end of the previous
    stream if that lies later: a video learned 4x faster than filmed still spans its own length, and the
    next video follows it). An end-of-stream mark (which carries no picture) is logged at its stream's
    latest time. A message without a stamp of its own (motions, the net, plans, steps) is logged at the
    camera time of the latest frame plus the time since it arrived: after the frame it came from."""

    EPOCH = 1e9  # seconds: a stamp above this (2001-09-09) is a wall-clock time

    def __init__(self) -> None:
        self._base: dict[tuple[str, str], float] = {}  # (camera, stream) -> the wall time of stamp 0
        self._latest: dict[tuple[str, str], int] = {}  # (camera, stream) -> its latest log time (ns)
        self._lead = 0  # ns: the latest frame's log time minus its arrival
        self._last = 0  # ns: the latest log time given

    def log_time(self, msg: Any, arrival: int) -> int:
        """The log time (ns) of ``msg``, a bus message (None: not one) that arrived at ``arrival`` (ns)."""
        if isinstance(msg, (m.Frame, m.Observations)):
            key = (msg.camera, msg.stream or msg.demo)
            if msg.eos:
                t = self._latest.get(key, max(self._last, arrival + self._lead))
            elif msg.stamp >= self.EPOCH:
                t = int(msg.stamp * 1e9)
            else:
                if key not in self._base:
                    self._base[key] = max(arrival, self._last) / 1e9 - msg.stamp
                t = int(round((self._base[key] + msg.stamp) * 1e9))
            self._latest[key] = max(t, self._latest.get(key, 0))
            if isinstance(msg, m.Frame):
                self._lead = t - arrival
        else:
            t = max(arrival + self._lead, self._last)
        self._last = max(self._last, t)
        return t


class CellTap:
    """Subscribes to a cell (or ``keys`` below it) and hands every sample, converted to what Foxglove reads
    (see the module's docstring), to :meth:`emit` — on its own thread, in arrival order: zenoh's callback only
    queues. ``foxglove``: also the derived channels Foxglove's panels show. :class:`Recorder` writes them to
    MCAP; :class:`demonet.tools.view.LiveView` serves them over Foxglove's WebSocket protocol."""

    def __init__(self, bus: Bus, keys: str = "**", jpeg_quality: int = 80, foxglove: bool = True):
        self._cell = bus.keys.prefix
        self._space = bus.keys.space  # the key-space that says what each key carries
        self.quality = jpeg_quality
        self.view = FoxgloveView() if foxglove else None
        self.clock = CameraClock()
        self.count = 0
        self.received = 0  # samples that have arrived (converted or not)
        self._arrived = threading.Condition()
        self._lock = threading.Lock()
        self._closed = False
        self._last = time.monotonic()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="demonet-tap", daemon=True)
        self._thread.start()
        bus.on_sample(f"{bus.keys.prefix}/{keys}", self._on_sample)

    def emit(self, topic: str, encoding: str, schema: tuple[str, str, bytes], data: bytes, log_time: int) -> None:
        """One converted message: ``schema`` is (name, schema encoding, schema data)."""
        raise NotImplementedError

    def finish(self) -> None:
        """After the last message (the file is written, the server stopped)."""

    def _on_sample(self, sample: Any) -> None:
        """zenoh's callback: only queue the sample, with its arrival time (callbacks never block; the
        conversion, and drawing the net, happen on the tap's thread, in arrival order)."""
        self._last = time.monotonic()
        self._queue.put((time.time_ns(), str(sample.key_expr), sample.payload.to_bytes()))
        with self._arrived:
            self.received += 1
            self._arrived.notify_all()

    def wait_received(self, n: int, timeout: float) -> bool:
        """Wait until ``n`` samples have arrived (True), or ``timeout`` seconds have passed (False)."""
        with self._arrived:
            return self._arrived.wait_for(lambda: self.received >= n, timeout)

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self._process(item)
            except Exception as exc:  # one sample that cannot be converted must not end the tap
                log.warning("%s: could not convert a sample on %s: %s", type(self).__name__, item[1], exc)

    def _process(self, item: tuple[int, str, bytes]) -> None:
        msg = self.decode(item[1], item[2])
        log_time = self.clock.log_time(msg, item[0])
        for topic, encoding, schema, data in self.convert(item[1], item[2], msg, log_time):
            self.emit(topic, encoding, schema, data, log_time)
            self.count += 1

    def decode(self, topic: str, payload: bytes) -> Any:
        """The bus message of a sample (None: no demonet message, or a malformed one)."""
        kind = type_of(topic, self._space)
        if kind is None:
            return None
        try:
            return m.decode(kind, payload)
        except m.MalformedMessage:
            return None

    def convert(self, topic: str, payload: bytes, msg: Any = None, log_time: int | None = None
                ) -> list[tuple[str, str, tuple[str, str, bytes], bytes]]:
        """A bus sample (``msg``: decoded already; ``log_time``: its camera time, ns) -> (topic, message
        encoding, schema, data): the message as JSON (or, when it is no demonet message or JSON cannot hold
        it, as it came, base64, on ``<key>/raw``), then what Foxglove's panels show of it."""
        import base64

        kind = type_of(topic, self._space)
        if msg is None:
            msg = self.decode(topic, payload)
        if log_time is None:
            log_time = time.time_ns()
        if isinstance(msg, m.Frame):
            msg = jpeg(msg, self.quality)
        data = to_channel(msg, kind) if msg is not None else b""
        if msg is not None:
            try:  # JSON has no NaN or infinity (msgspec writes null): such a message is kept as it came
                if from_channel(data, kind) != msg:
                    msg = None
            except (msgspec.MsgspecError, TypeError, ValueError):
                msg = None
        if msg is None:
            return [(topic + "/raw", "json", RAW_SCHEMA,
                     json.dumps({"base64": base64.b64encode(payload).decode()}).encode())]
        entry = _entry(topic, self._space)
        out = [(topic, "json", _json_schema(entry[1], entry[2]), data)]
        if self.view is not None:
            try:  # what Foxglove's panels show is derived after the message itself is safely converted
                out += [(t, "protobuf", sch, d) for t, sch, d in self.view.derive(topic, msg, self._cell, log_time)]
            except Exception as exc:
                log.warning("no Foxglove view of a sample on %s: %s", topic, exc)
        return out

    def settle(self, quiet: float = 0.2, longest: float = 2.0) -> None:
        """Wait until no sample has arrived for ``quiet`` seconds (at most ``longest``): a stop asked for
        while messages are still arriving keeps them."""
        deadline = time.monotonic() + longest
        while time.monotonic() < deadline and time.monotonic() - self._last < quiet:
            time.sleep(0.02)

    def close(self) -> None:
        """Emit what is queued, then finish."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._queue.put(None)
        self._thread.join()
        self.finish()


_schemas: dict[Any, tuple[str, str, bytes]] = {}


def _json_schema(kind: Any, name: str) -> tuple[str, str, bytes]:
    """A JSON channel's schema: the channel dialect of :mod:`demonet.contract.wire` (what Foxglove and Lichtblick read)."""
    if kind not in _schemas:
        _schemas[kind] = (f"demonet.{name}", "jsonschema",
                          json.dumps(json_schema(kind, "channel", title=f"demonet.{name}")).encode())
    return _schemas[kind]


class Recorder(CellTap):
    """Writes every sample of a cell to an MCAP file (see the module's docstring for what is written)."""

    def __init__(self, bus: Bus, out: str | Path, keys: str = "**", jpeg_quality: int = 80, foxglove: bool = True):
        from mcap.writer import CompressionType, Writer

        from demonet import __version__

        self.path = Path(out)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="demonet", library=f"demonet {__version__}")
        self._channels: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        super().__init__(bus, keys, jpeg_quality, foxglove)

    def emit(self, topic: str, encoding: str, schema: tuple[str, str, bytes], data: bytes, log_time: int) -> None:
        if topic not in self._channels:
            name = schema[0]
            if name not in self._schema_ids:
                self._schema_ids[name] = self._writer.register_schema(name=name, encoding=schema[1], data=schema[2])
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=encoding, schema_id=self._schema_ids[name],
                metadata={"schema_version": str(m.SCHEMA)})
        self._writer.add_message(self._channels[topic], log_time=log_time, data=data, publish_time=log_time,
                                 sequence=self.count)

    def finish(self) -> None:
        self._writer.finish()
        self._fh.close()


def jpeg(frame: m.Frame, quality: int = 80) -> m.Frame:
    """A raw bgr8 frame re-encoded as JPEG (others unchanged)."""
    import cv2
    import numpy as np

    if frame.encoding != "bgr8" or frame.eos:
        return frame
    img = np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        return frame
    frame.data, frame.encoding = buf.tobytes(), "jpeg"
    return frame


# the blocks' colour names (as the vision names them) -> RGB 0..1 for their annotations; another name gets a
# colour of its own from its hash
BLOCK_COLOURS = {
    "red": (0.9, 0.1, 0.1), "green": (0.1, 0.75, 0.2), "blue": (0.15, 0.35, 0.95), "yellow": (0.95, 0.85, 0.1),
    "orange": (1.0, 0.55, 0.0), "purple": (0.6, 0.2, 0.8), "magenta": (0.9, 0.2, 0.7), "pink": (1.0, 0.5, 0.7),
    "cyan": (0.1, 0.8, 0.85), "white": (0.95, 0.95, 0.95), "black": (0.15, 0.15, 0.15), "grey": (0.55, 0.55, 0.55),
    "gray": (0.55, 0.55, 0.55), "brown": (0.55, 0.35, 0.15),
}


def block_rgb(name: str) -> tuple[float, float, float]:
    """A block's colour for drawing it: its colour name's (the first word of a name such as ``red-2``), else
    a hue from the name's hash (the same name, the same colour, in every run)."""
    import colorsys
    import zlib

    word = name.lower().replace("_", "-").split("-")[0].strip()
    if word in BLOCK_COLOURS:
        return BLOCK_COLOURS[word]
    return colorsys.hsv_to_rgb((zlib.crc32(name.encode()) % 360) / 360.0, 0.8, 0.9)


def region_look(reg: m.Region) -> tuple[tuple[float, float, float], float, str]:
    """How a region is drawn over the image, as ``demonet look`` draws it: the demonstrator magenta and filled
    faintly, a rejected region grey with why; (rgb, fill alpha, text)."""
    if reg.kind == "demonstrator":
        return (1.0, 0.0, 1.0), 0.2, "demonstrator"
    return (0.6, 0.6, 0.6), 0.0, reg.why or "rejected"


def block_label(o: m.TrackedObject) -> str:
    """The text beside a tracked block: its colour name and its state (or that it moves)."""
    return o.colour + (f" {o.state.describe()}" if o.state is not None else " (moving)" if o.moving else "")


class NetWatch:
    """The net and its marking as a cell's messages make them: the latest net; the marking the tracked blocks
    are in (when every block is in a state the net has), or the marking a robot sees after a step.
    :meth:`update` says when either changed."""

    def __init__(self) -> None:
        self.net: Any = None
        self.marking: dict[str, int] | None = None
        self._shown: tuple[int, tuple] | None = None

    def update(self, msg: Any) -> bool:
        """Takes a bus message; True when the net or its marking is other than at the last True."""
        if isinstance(msg, m.Observations) and not msg.eos:
            marking = self._marking(msg)
            if marking is not None:
                self.marking = marking
        elif isinstance(msg, m.StepEvent) and msg.marking_seen:
            self.marking = dict(msg.marking_seen)  # the robot's view of the marking, step by step
        elif isinstance(msg, m.NetMsg):
            from demonet.domain.petri import PetriNet

            self.net = PetriNet.from_message(msg)
        if self.net is None:
            return False
        key = (self.net.revision, tuple(sorted(self.current.items())))
        if key == self._shown:
            return False
        self._shown = key
        return True

    @property
    def current(self) -> dict[str, int]:
        return self.marking if self.marking is not None else self.net.initial_marking

    def _marking(self, obs: m.Observations) -> dict[str, int] | None:
        if self.net is None or not obs.objects or any(o.state is None for o in obs.objects):
            return None
        marking: dict[str, int] = {}
        for o in obs.objects:
            place = self.net.find_place(o.state)
            if place is None:
                return None
            marking[place.id] = marking.get(place.id, 0) + 1
        return marking

    def png(self) -> bytes | None:
        """The net drawn with the current marking (None without Graphviz)."""
        try:
            from demonet.domain.draw import net_graph

            return net_graph(self.net, self.current).pipe(format="png")
        except Exception:  # no Graphviz: no picture (the net's own channel still has it all)
            return None


class FoxgloveView:
    """Bus messages -> what Foxglove's panels show: (topic, (schema name, encoding, schema data), protobuf bytes).

    Frames become ``foxglove.CompressedImage``; observations ``foxglove.ImageAnnotations`` (a box per tracked
    block in the block's own colour, filled faintly, thicker while it moves, and a text with its colour name
    and state; the demonstrator's region in magenta, each region the vision rejected in grey with why: the
    overlay of ``demonet look``); a net, or the marking the blocks are in changing, a PNG of the net with that marking
    (``net/picture``); a robot's step, the net with the marking it sees. Every header stamp is the message's
    log time, the camera's time (:class:`CameraClock`). The messages and their schemas are foxglove-sdk's."""

    def __init__(self) -> None:
        self.watch = NetWatch()

    @staticmethod
    def _stamp(t_ns: int) -> Any:
        from foxglove import messages as fm

        t_ns = max(0, int(t_ns))
        return fm.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)

    @staticmethod
    def _schema(cls: Any) -> tuple[str, str, bytes]:
        s = cls.get_schema()
        return s.name, s.encoding, bytes(s.data)

    def derive(self, topic: str, msg: Any, cell_prefix: str, log_time: int | None = None
               ) -> list[tuple[str, tuple[str, str, bytes], bytes]]:
        from foxglove import messages as fm

        log_time = time.time_ns() if log_time is None else log_time
        out = []
        if isinstance(msg, m.Frame) and not msg.eos and msg.encoding in ("jpeg", "png"):
            img = fm.CompressedImage(timestamp=self._stamp(log_time), frame_id=msg.camera, data=msg.data,
                                     format=msg.encoding)
            out.append((f"{topic}/image", self._schema(fm.CompressedImage), img.encode()))
        elif isinstance(msg, m.Observations) and not msg.eos:
            out.append((f"{cell_prefix}/frames/{msg.camera}/annotations", self._schema(fm.ImageAnnotations),
                        self._annotations(msg, log_time).encode()))
        if self.watch.update(msg):
            png = self.watch.png()
            if png is not None:
                img = fm.CompressedImage(timestamp=self._stamp(log_time), frame_id="net", data=png, format="png")
                out.append((f"{cell_prefix}/net/picture", self._schema(fm.CompressedImage), img.encode()))
        return out

    def _annotations(self, obs: m.Observations, log_time: int) -> Any:
        from foxglove import messages as fm

        stamp = self._stamp(log_time)
        points, texts = [], []
        for o in obs.objects:
            x, y, w, h = o.bbox
            r, g, b = block_rgb(o.colour)
            colour = fm.Color(r=r, g=g, b=b, a=1.0)
            points.append(fm.PointsAnnotation(
                timestamp=stamp, type=fm.PointsAnnotationType.LineLoop, outline_color=colour,
                fill_color=fm.Color(r=r, g=g, b=b, a=0.15), thickness=4.0 if o.moving else 2.0,
                points=[fm.Point2(x=x, y=y), fm.Point2(x=x + w, y=y), fm.Point2(x=x + w, y=y + h),
                        fm.Point2(x=x, y=y + h)]))
            texts.append(fm.TextAnnotation(timestamp=stamp, position=fm.Point2(x=x, y=max(0.0, y - 4)),
                                           text=block_label(o), font_size=12.0, text_color=colour,
                                           background_color=fm.Color(r=0, g=0, b=0, a=0.6)))
        for reg in obs.regions:  # what else the vision saw: the demonstrator, the regions rejected and why
            x, y, w, h = reg.bbox
            (r, g, b), fill, label = region_look(reg)
            colour = fm.Color(r=r, g=g, b=b, a=1.0)
            points.append(fm.PointsAnnotation(
                timestamp=stamp, type=fm.PointsAnnotationType.LineLoop, outline_color=colour,
                fill_color=fm.Color(r=r, g=g, b=b, a=fill), thickness=1.0,
                points=[fm.Point2(x=x, y=y), fm.Point2(x=x + w, y=y), fm.Point2(x=x + w, y=y + h),
                        fm.Point2(x=x, y=y + h)]))
            texts.append(fm.TextAnnotation(timestamp=stamp, position=fm.Point2(x=x, y=y + h), text=label,
                                           font_size=10.0, text_color=colour,
                                           background_color=fm.Color(r=0, g=0, b=0, a=0.4)))
        return fm.ImageAnnotations(points=points, texts=texts)


def read_messages(path: str | Path, keys: str | None = None, space: KeySpace = KEYSPACE
                  ) -> Iterator[tuple[str, int, bytes]]:
    """(topic below the cell, log time in ns, the bus payload: MessagePack) in recorded order, from a recording
    of either format (Foxglove's derived channels skipped); ``keys``: a topic prefix such as ``frames/``;
    ``space``: the key-space that says what each key carries."""
    import base64

    from mcap.reader import make_reader

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such recording")
    prefix = keys.rstrip("*").rstrip("/") if keys else ""
    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            if reader.get_header().profile == "ros2":
                raise ValueError(f"{path}: a ROS 2 recording (record --profile ros2), for ROS 2 tools such as "
                                 "ros2 bag play; demonet replay reads demonet's own (the default profile)")
            for _schema, channel, message in reader.iter_messages(log_time_order=True):
                topic = _below_cell(channel.topic)
                if topic.endswith("/raw"):
                    topic = topic[:-4]
                elif topic.endswith(DERIVED):
                    continue
                if prefix and not topic.startswith(prefix):
                    continue
                data = message.data
                if channel.message_encoding == "json":
                    kind = type_of(topic, space)
                    try:
                        if kind is not None and not channel.topic.endswith("/raw"):
                            data = m.encode(from_channel(data, kind))
                        else:
                            data = base64.b64decode(json.loads(data)["base64"])
                    except (msgspec.MsgspecError, ValueError, KeyError, TypeError) as exc:
                        log.warning("%s: skipped a message on %s that does not decode: %s", path, channel.topic, exc)
                        continue
                yield topic, message.log_time, data
        except ValueError:
            raise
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


MAX_GAP = 1.0  # s: the longest pause replay plays between two recorded messages


def replay(bus: Bus, path: str | Path, rate: float = 1.0, fast: bool = False, keys: str | None = None) -> int:
    """Publish a recording's messages into ``bus``'s cell; returns how many. A gap of more than ``MAX_GAP``
    seconds between two messages is played as ``MAX_GAP`` (a warning); a topic that is no exact key (a
    wildcard, an empty level, too long: :func:`demonet.runtime.bus.check_key`) is a ValueError before anything of it
    is sent. Each recorded stream of frames goes out as a new stream (a fresh id): a replay is a demonstration
    of its own, whoever played the recording before."""
    import uuid

    from .bus import check_key

    streams: dict[str, str] = {}  # a recorded stream id -> this replay's
    last_seq: dict[str, int] = {}
    pubs: dict[str, Any] = {}
    last: int | None = None
    clock = 0.0  # s of the recording played so far, gaps clamped
    t0 = time.monotonic()
    n = 0
    for topic, log_time, data in read_messages(path, keys):
        gap = 0.0 if last is None else max(0.0, (log_time - last) / 1e9)
        last = log_time
        if gap > MAX_GAP:
            log.warning("%s: a gap of %.3g s before a message on %s, played as %g s", path, gap, topic, MAX_GAP)
            gap = MAX_GAP
        clock += gap
        if not fast:
            due = t0 + clock / max(rate, 1e-6)
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        pub = pubs.get(topic)
        if pub is None:
            key = f"{bus.keys.prefix}/{topic}"
            try:
                check_key(key, what="recorded topic")
            except ValueError as exc:
                raise ValueError(f"{path}: {exc}") from None
            pub = pubs[topic] = bus.publisher(key)
        kind, encoding = type_of(topic), None
        if kind is not None:  # the encoding it travelled with (recordings do not keep it: it follows from the type)
            try:
                msg = m.decode(kind, data)
                encoding = m.encoding_of(msg)
                if isinstance(msg, m.Frame):  # a replay is a new stream (of an id-less recording's too)
                    key = msg.stream or f"{msg.camera}/{msg.demo}"
                    if not msg.stream and msg.seq <= last_seq.get(key, -1):
                        streams.pop(key, None)  # an id-less stream played again from its start: another one
                    last_seq[key] = msg.seq
                    msg.stream = streams.setdefault(key, uuid.uuid4().hex[:16])
                    data = m.encode(msg)
                elif isinstance(msg, m.Observations) and (msg.stream or f"{msg.camera}/{msg.demo}") in streams:
                    msg.stream = streams[msg.stream or f"{msg.camera}/{msg.demo}"]  # the frames' stream it answers
                    data = m.encode(msg)
            except m.MalformedMessage:
                pass
        pub.put_bytes(data, encoding)
        n += 1
    return n

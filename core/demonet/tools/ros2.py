"""Recordings a ROS 2 user plays (``demonet record --profile ros2``).

An MCAP file of profile ``ros2`` (mcap-ros2-support's writer): every message CDR-encoded with its ``.msg``
definition in the file (schema encoding ``ros2msg``, the definition followed by those of the types it uses,
as rosbag2 writes them), topics ``/demonet/<cell>/...``:

* ``/demonet/<cell>/frames/<camera>/image``: ``sensor_msgs/msg/CompressedImage`` (JPEG; a raw frame is
  compressed as for Foxglove);
* ``/demonet/<cell>/frames/<camera>/annotations``: ``foxglove_msgs/msg/ImageAnnotations``, the tracked blocks
  as in the Foxglove recording (a box in each block's colour, its colour name and state as text);
* ``/demonet/<cell>/net``: ``demonet_msgs/msg/Net``, the learned net;
* ``/demonet/<cell>/net/marking``: ``demonet_msgs/msg/Marking``, each time the marking (from the tracked
  blocks or a robot's step) or the net changes; ``/demonet/<cell>/net/picture``: the net drawn with it
  (``sensor_msgs/msg/CompressedImage``, PNG);
* every other key (``observations``, ``motions``, ``plans``, ``robot/steps``, ...): ``std_msgs/msg/String``
  whose ``data`` is the message as the JSON channels of a Foxglove recording carry it (:mod:`demonet.contract.wire`'s
  channel dialect).

Header stamps and log times are the camera's (:class:`demonet.runtime.record.CameraClock`). The definitions are the
``.msg`` files beside this module (``ros2/<package>/msg/``); ``demonet_msgs``' are demonet's own, an
interface package (``ros2/demonet_msgs``, with its package.xml and CMakeLists.txt) to build in a ROS 2
workspace for ``ros2 bag play`` to publish them (Foxglove needs nothing: it reads the definitions in the
file); the others are the standard ROS 2 types' definitions, and ``foxglove_msgs``' are those its
ROS 2 packages shipped before the ``uuid``/``lineage``/``metadata`` fields. A ROS 2 name has no ``-`` and no
token that starts with a digit: such characters of a key become ``_`` (``cell-2`` -> ``cell_2``).
``demonet replay`` does not read these files (the frames' own headers are not in them).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from demonet.contract import messages as m
from demonet.runtime.bus import Bus
from demonet.runtime.record import CellTap, block_label, block_rgb, jpeg, region_look

MSG_DIR = Path(__file__).resolve().parent / "ros2"
SEPARATOR = "=" * 80


def _text(name: str) -> str:
    """The .msg text of ``pkg/msg/Type`` (or ``pkg/Type``), comment lines kept."""
    pkg, _, typ = name.replace("/msg/", "/").partition("/")
    path = MSG_DIR / pkg / "msg" / f"{typ}.msg"
    if not path.is_file():
        raise ValueError(f"no ROS 2 message definition {name} in {MSG_DIR}")
    return path.read_text()


def _uses(text: str) -> list[str]:
    """The complex types (``pkg/Type``) a definition's fields name, in order."""
    out = []
    for line in text.splitlines():
        parts = line.split("#", 1)[0].split()
        if len(parts) < 2 or "=" in parts[1]:  # no field, or a constant
            continue
        base = re.sub(r"\[.*\]$", "", parts[0])
        if "/" in base and base not in out:
            out.append(base)
    return out


def definition(name: str) -> str:
    """``name``'s definition followed by every type it uses (depth first, each once), as rosbag2 stores it."""
    order: list[str] = []

    def visit(t: str) -> None:
        for dep in _uses(_text(t)):
            if dep not in order:
                order.append(dep)
                visit(dep)

    visit(name)
    return "\n".join([_text(name).rstrip()] + [f"{SEPARATOR}\nMSG: {dep}\n{_text(dep).rstrip()}" for dep in order]) \
        + "\n"


def topic_name(key: str) -> str:
    """A zenoh key as a ROS 2 topic: ``demonet/c/frames/front`` -> ``/demonet/c/frames/front``."""
    tokens = []
    for token in key.split("/"):
        token = re.sub(r"[^A-Za-z0-9_]", "_", token) or "_"
        tokens.append(f"_{token}" if token[0].isdigit() else token)
    return "/" + "/".join(tokens)


def _time(t_ns: int) -> dict[str, int]:
    t_ns = max(0, int(t_ns))
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _tokens(marking: dict[str, int]) -> list[dict[str, Any]]:
    return [{"place": p, "tokens": int(n)} for p, n in sorted(marking.items()) if n]


def net_message(net: m.NetMsg, t_ns: int) -> dict[str, Any]:
    """A NetMsg as ``demonet_msgs/msg/Net``."""
    return {"header": {"stamp": _time(t_ns), "frame_id": "net"}, "revision": net.revision,
            "places": [{"id": p.id, "location": p.location, "relation": p.relation, "meaning": p.meaning}
                       for p in net.places],
            "transitions": [{"id": t.id, "kind": t.kind, "label": t.label,
                             "inputs": [{"place": a.place, "weight": a.weight} for a in t.inputs],
                             "outputs": [{"place": a.place, "weight": a.weight} for a in t.outputs],
                             "moved": list(t.moved)} for t in net.transitions],
            "initial_marking": _tokens(net.initial_marking)}


def annotations_message(obs: m.Observations, t_ns: int) -> dict[str, Any]:
    """An Observations' tracked blocks, and the demonstrator and rejected regions, as
    ``foxglove_msgs/msg/ImageAnnotations``."""
    stamp = _time(t_ns)
    points, texts = [], []
    for o in obs.objects:
        x, y, w, h = o.bbox
        r, g, b = block_rgb(o.colour)
        colour = {"r": r, "g": g, "b": b, "a": 1.0}
        points.append({"timestamp": stamp, "type": 2, "outline_color": colour, "outline_colors": [],
                       "fill_color": {"r": r, "g": g, "b": b, "a": 0.15}, "thickness": 4.0 if o.moving else 2.0,
                       "points": [{"x": x, "y": y}, {"x": x + w, "y": y}, {"x": x + w, "y": y + h},
                                  {"x": x, "y": y + h}]})
        texts.append({"timestamp": stamp, "position": {"x": x, "y": max(0.0, y - 4)}, "text": block_label(o),
                      "font_size": 12.0, "text_color": colour, "background_color": {"r": 0.0, "g": 0.0, "b": 0.0,
                                                                                     "a": 0.6}})
    for reg in obs.regions:  # the demonstrator and the rejected regions, as the Foxglove profile draws them
        x, y, w, h = reg.bbox
        (r, g, b), fill, label = region_look(reg)
        colour = {"r": r, "g": g, "b": b, "a": 1.0}
        points.append({"timestamp": stamp, "type": 2, "outline_color": colour, "outline_colors": [],
                       "fill_color": {"r": r, "g": g, "b": b, "a": fill}, "thickness": 1.0,
                       "points": [{"x": x, "y": y}, {"x": x + w, "y": y}, {"x": x + w, "y": y + h},
                                  {"x": x, "y": y + h}]})
        texts.append({"timestamp": stamp, "position": {"x": x, "y": y + h}, "text": label, "font_size": 10.0,
                      "text_color": colour, "background_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.4}})
    return {"circles": [], "points": points, "texts": texts}


class Ros2Recorder(CellTap):
    """Writes a cell's traffic as a ROS 2 MCAP file (see the module's docstring)."""

    TYPES = ("sensor_msgs/msg/CompressedImage", "foxglove_msgs/msg/ImageAnnotations", "demonet_msgs/msg/Net",
             "demonet_msgs/msg/Marking", "std_msgs/msg/String")

    def __init__(self, bus: Bus, out: str | Path, keys: str = "**", jpeg_quality: int = 80):
        from mcap_ros2.writer import Writer

        from demonet.runtime.record import NetWatch

        self.path = Path(out)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._writer = Writer(self._fh)
        self._schemas = {name: self._writer.register_msgdef(name, definition(name)) for name in self.TYPES}
        self._watch = NetWatch()
        self.skipped = 0
        super().__init__(bus, keys, jpeg_quality, foxglove=False)

    def _process(self, item: tuple[int, str, bytes]) -> None:
        from demonet.runtime.record import type_of
        from demonet.contract.wire import to_channel

        arrival, key, payload = item
        msg = self.decode(key, payload)
        t = self.clock.log_time(msg, arrival)
        if msg is None:  # no demonet message (an unknown key, or malformed): a ROS 2 file has no raw channel
            self.skipped += 1
            return
        out: list[tuple[str, str, Any]] = []
        if isinstance(msg, m.Frame):
            msg = jpeg(msg, self.quality)
            if not msg.eos and msg.encoding in ("jpeg", "png"):
                out.append((f"{key}/image", "sensor_msgs/msg/CompressedImage",
                            {"header": {"stamp": _time(t), "frame_id": msg.camera}, "format": msg.encoding,
                             "data": msg.data}))
        elif isinstance(msg, m.NetMsg):
            out.append((key, "demonet_msgs/msg/Net", net_message(msg, t)))
        else:
            out.append((key, "std_msgs/msg/String", {"data": to_channel(msg, type_of(key)).decode()}))
        if isinstance(msg, m.Observations) and not msg.eos:
            out.append((f"{self._cell}/frames/{msg.camera}/annotations", "foxglove_msgs/msg/ImageAnnotations",
                        annotations_message(msg, t)))
        if self._watch.update(msg):
            out.append((f"{self._cell}/net/marking", "demonet_msgs/msg/Marking",
                        {"header": {"stamp": _time(t), "frame_id": "net"}, "revision": self._watch.net.revision,
                         "tokens": _tokens(self._watch.current)}))
            png = self._watch.png()
            if png is not None:
                out.append((f"{self._cell}/net/picture", "sensor_msgs/msg/CompressedImage",
                            {"header": {"stamp": _time(t), "frame_id": "net"}, "format": "png", "data": png}))
        for topic, type_name, message in out:
            self._writer.write_message(topic_name(topic), self._schemas[type_name], message, log_time=t,
                                       publish_time=t, sequence=self.count)
            self.count += 1

    def finish(self) -> None:
        self._writer.finish()
        self._fh.close()

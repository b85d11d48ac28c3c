"""A live view of a running cell in Foxglove (``demonet view``).

:class:`LiveView` subscribes to a cell and serves it over Foxglove's WebSocket protocol with foxglove-sdk's
server — the channels of a recording (:mod:`demonet.runtime.record`), live: every key as JSON with its JSON Schema
(topics are the full zenoh keys: ``demonet/<cell>/observations``, ``.../plans``, ``.../robot/steps``, ...),
each camera as ``foxglove.CompressedImage`` on ``<frames key>/image`` with the tracked blocks as
``foxglove.ImageAnnotations`` on ``<frames key>/annotations``, the net drawn with its live marking (from
the tracked blocks, or the marking the robot sees after each step) on ``demonet/<cell>/net/picture``, and
the cell's living stages (liveliness tokens) on ``demonet/<cell>/alive``. In Foxglove: *Open connection*,
``ws://HOST:8765``; an Image panel on the image topic with the annotations topic ticked shows the camera
with what the vision makes of it. Log times are the camera's (:class:`demonet.runtime.record.CameraClock`).

Viewers offering either name of the protocol, ``foxglove.sdk.v1`` (what the sdk's server takes) or
``foxglove.websocket.v1`` (Foxglove Studio 1.x, ``@foxglove/ws-protocol``, older Lichtblick), are served:
the sdk's server listens on loopback only, behind :class:`demonet.tools.wsrelay.Relay` on ``host:port``.

Every channel a cell has is made before the server starts (the keys' JSON channels, the net's picture,
the stage list, and the three channels of each camera named in ``cameras``, ``front`` by default), so a
viewer's first advertise has them all; a camera of another name gets its three channels together at its
first frame. A slow viewer loses its oldest messages (the server's per-client backlog), never the cell's.
What changes seldom is latched: a viewer subscribing to the stage list, the net, its picture or the last
plan gets the latest at once instead of waiting for the next change.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Any

from demonet.runtime.bus import Bus
from demonet.contract.keyspace import KEYSPACE
from demonet.runtime.record import CellTap

log = logging.getLogger("demonet.view")

ALIVE_SCHEMA = {"$schema": "http://json-schema.org/draft-07/schema#", "type": "object", "title": "demonet.Alive",
                "properties": {"alive": {"type": "array", "items": {"type": "string"}},
                               "stamp": {"type": "number"}},
                "required": ["alive", "stamp"]}


LATCHED = ("alive", "net", "net/picture", "plans")  # below the cell
# the channels every cell has, made before any viewer can connect (below the cell; frames/<camera>/...: the
# ``cameras`` given, the rest as they appear, each camera's three at once)
# (every recorded key without a parameter: demonet.contract.keyspace; and the net's picture after the net)
FIXED = tuple(x for k in KEYSPACE.recorded if not k.params
              for x in ((k.pattern, "net/picture") if k.pattern == "net" else (k.pattern,)))


class _Listener:
    """foxglove-sdk's server listener (its thread): a latched channel's latest goes out again on a subscribe;
    an unsubscribe needs nothing."""

    def __init__(self, view: "LiveView"):
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic in self.view._latched:
            self.view._queue.put(("latched", channel.topic))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        log.debug("view: client %s unsubscribed from %s", getattr(client, "id", client), channel.topic)


class LiveView(CellTap):
    """Serves ``bus``'s cell to Foxglove at ``ws://host:port`` (``port`` 0: any free one, see :attr:`port`), to
    viewers offering subprotocol ``foxglove.sdk.v1`` or ``foxglove.websocket.v1``."""

    def __init__(self, bus: Bus, host: str = "127.0.0.1", port: int = 8765, keys: str = "**",
                 jpeg_quality: int = 80, cameras: tuple[str, ...] = ("front",)):
        import foxglove

        from .wsrelay import Relay

        self._fg = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._channels_lock = threading.Lock()
        prefix = bus.keys.prefix
        self._latched = tuple(f"{prefix}/{k}" for k in LATCHED)
        self._latest: dict[str, tuple[bytes, int]] = {}
        self._alive_topic = f"{prefix}/alive"
        for key in FIXED:  # every channel known beforehand is advertised before any viewer can subscribe
            self._channel(f"{prefix}/{key}")
        self._channel(self._alive_topic)
        for camera in cameras:
            self._camera(f"{prefix}/frames/{camera}")
        self._server = foxglove.start_server(name=f"demonet {bus.keys.cell}", host="127.0.0.1", port=0,
                                             context=self._context, server_listener=_Listener(self))
        try:
            self._relay = Relay(f"ws://127.0.0.1:{self._server.port}", host=host, port=port)
        except Exception:
            self._server.stop()
            raise
        self.port = self._relay.port
        self.host = host
        self._alive: set[str] = set()
        self._alive_lock = threading.Lock()
        super().__init__(bus, keys, jpeg_quality, foxglove=True)
        self._keys = bus.keys
        bus.on_liveliness(bus.keys.alive(), self._on_token)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _schema_for(self, topic: str) -> tuple[str, str, tuple[str, str, bytes]]:
        """(topic, message encoding, schema) of a channel, from its topic alone."""
        from foxglove import messages as fm

        from demonet.runtime.record import FoxgloveView, _entry, _json_schema

        if topic == self._alive_topic:
            return topic, "json", ("demonet.Alive", "jsonschema", json.dumps(ALIVE_SCHEMA).encode())
        if topic.endswith("/image") or topic.endswith("/net/picture"):
            return topic, "protobuf", FoxgloveView._schema(fm.CompressedImage)
        if topic.endswith("/annotations"):
            return topic, "protobuf", FoxgloveView._schema(fm.ImageAnnotations)
        entry = _entry(topic)
        if entry is None:
            raise ValueError(f"no channel is known beforehand for {topic}")
        return topic, "json", _json_schema(entry[1], entry[2])

    def _channel(self, topic: str, encoding: str | None = None, schema: tuple[str, str, bytes] | None = None) -> Any:
        with self._channels_lock:
            channel = self._channels.get(topic)
            if channel is None:
                if schema is None:
                    _t, encoding, schema = self._schema_for(topic)
                name, schema_encoding, schema_data = schema
                channel = self._channels[topic] = self._fg.Channel(
                    topic, schema=self._fg.Schema(name=name, encoding=schema_encoding, data=schema_data),
                    message_encoding=encoding, context=self._context)
            return channel

    def _camera(self, frames_topic: str) -> None:
        """A camera's three channels at once: its frames (JSON), image and annotations."""
        for topic in (frames_topic, f"{frames_topic}/image", f"{frames_topic}/annotations"):
            self._channel(topic)

    def emit(self, topic: str, encoding: str, schema: tuple[str, str, bytes], data: bytes, log_time: int) -> None:
        if topic not in self._channels and topic.startswith(f"{self._cell}/frames/") and topic.count("/") == 3:
            self._camera(topic)
        channel = self._channel(topic, encoding, schema)
        channel.log(data, log_time=log_time)
        if topic in self._latched:
            self._latest[topic] = (data, log_time)

    def _on_token(self, sample: Any) -> None:
        """zenoh's liveliness callback: a stage came or went; the list goes out through the tap's thread."""
        import zenoh

        name = self._keys.alive_name(str(sample.key_expr))
        if not name:
            return
        with self._alive_lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._alive.discard(name)
            else:
                self._alive.add(name)
            doc = {"alive": sorted(self._alive), "stamp": time.time()}
        self._queue.put(("alive", json.dumps(doc).encode()))

    def _process(self, item: tuple[Any, ...]) -> None:  # the tap's thread, also carrying the stage list
        if item[0] == "latched":
            if item[1] in self._latest:
                self._channels[item[1]].log(self._latest[item[1]][0], log_time=self._latest[item[1]][1])
        elif item[0] == "alive":
            self.emit(self._alive_topic, "json", ("demonet.Alive", "jsonschema", json.dumps(ALIVE_SCHEMA).encode()),
                      item[1], self.clock.log_time(None, time.time_ns()))
        else:
            super()._process(item)

    def finish(self) -> None:
        self._relay.stop()
        self._server.stop()

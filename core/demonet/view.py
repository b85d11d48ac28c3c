"""A live view of a running cell in Foxglove (``demonet view``).

:class:`LiveView` subscribes to a cell and serves it over Foxglove's WebSocket protocol with foxglove-sdk's
server — the channels of a recording (:mod:`demonet.record`), live: every key as JSON with its JSON Schema
(topics are the full zenoh keys: ``demonet/<cell>/observations``, ``.../plans``, ``.../robot/steps``, ...),
each camera as ``foxglove.CompressedImage`` on ``<frames key>/image`` with the tracked blocks as
``foxglove.ImageAnnotations`` on ``<frames key>/annotations``, the net drawn with its live marking (from
the tracked blocks, or the marking the robot sees after each step) on ``demonet/<cell>/net/picture``, and
the cell's living stages (liveliness tokens) on ``demonet/<cell>/alive``. In Foxglove: *Open connection*,
``ws://HOST:8765``; an Image panel on the image topic with the annotations topic ticked shows the camera
with what the vision makes of it.

A channel is advertised when its first message arrives, so a viewer sees what the cell sends, nothing
else; a slow viewer loses its oldest messages (the server's per-client backlog), never the cell's. What
changes seldom is latched: a viewer subscribing to the stage list, the net, its picture or the last plan
gets the latest at once instead of waiting for the next change.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Any

from .bus import Bus
from .record import CellTap

log = logging.getLogger("demonet.view")

ALIVE_SCHEMA = {"$schema": "http://json-schema.org/draft-07/schema#", "type": "object", "title": "demonet.Alive",
                "properties": {"alive": {"type": "array", "items": {"type": "string"}},
                               "stamp": {"type": "number"}},
                "required": ["alive", "stamp"]}


LATCHED = ("alive", "net", "net/picture", "plans")  # below the cell


class LiveView(CellTap):
    """Serves ``bus``'s cell to Foxglove at ``ws://host:port`` (``port`` 0: any free one, see :attr:`port`)."""

    def __init__(self, bus: Bus, host: str = "127.0.0.1", port: int = 8765, keys: str = "**",
                 jpeg_quality: int = 80):
        import foxglove

        self._fg = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._latched = tuple(f"{bus.keys.prefix}/{k}" for k in LATCHED)
        self._latest: dict[str, tuple[bytes, int]] = {}
        self._server = foxglove.start_server(name=f"demonet {bus.keys.cell}", host=host, port=port,
                                             context=self._context, server_listener=self)
        self.port = self._server.port
        self.host = host
        self._alive: set[str] = set()
        self._alive_lock = threading.Lock()
        super().__init__(bus, keys, jpeg_quality, foxglove=True)
        self._alive_prefix = bus.keys.alive("")
        self._alive_topic = f"{bus.keys.prefix}/alive"
        bus.on_liveliness(bus.keys.alive("**"), self._on_token)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def emit(self, topic: str, encoding: str, schema: tuple[str, str, bytes], data: bytes, log_time: int) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            name, schema_encoding, schema_data = schema
            channel = self._channels[topic] = self._fg.Channel(
                topic, schema=self._fg.Schema(name=name, encoding=schema_encoding, data=schema_data),
                message_encoding=encoding, context=self._context)
        channel.log(data, log_time=log_time)
        if topic in self._latched:
            self._latest[topic] = (data, log_time)

    def on_subscribe(self, client: Any, channel: Any) -> None:
        """foxglove-sdk's server listener (its thread): a latched channel's latest goes out again."""
        if channel.topic in self._latched:
            self._queue.put(("latched", channel.topic))

    def _on_token(self, sample: Any) -> None:
        """zenoh's liveliness callback: a stage came or went; the list goes out through the tap's thread."""
        import zenoh

        name = str(sample.key_expr)[len(self._alive_prefix):]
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
                self._channels[item[1]].log(self._latest[item[1]][0], log_time=time.time_ns())
        elif item[0] == "alive":
            self.emit(self._alive_topic, "json", ("demonet.Alive", "jsonschema", json.dumps(ALIVE_SCHEMA).encode()),
                      item[1], time.time_ns())
        else:
            super()._process(item)

    def finish(self) -> None:
        self._server.stop()

"""A thin adapter in front of foxglove-sdk's WebSocket server, for viewers that speak the protocol under its
first name.

Foxglove's WebSocket protocol was published as subprotocol ``foxglove.websocket.v1`` (Foxglove Studio 1.x,
``@foxglove/ws-protocol``, Lichtblick before December 2025) and is now ``foxglove.sdk.v1``, which is all
foxglove-sdk's server accepts (an HTTP 400 for any other). The messages are the same. :class:`Relay` listens
where the viewer connects, accepts either name (the client's first that it knows), and for each viewer opens
a connection of its own to the sdk's server on loopback under ``foxglove.sdk.v1``, passing every frame, text
or binary, unchanged both ways until either side closes — but one: a subscribe the sdk refused as ``Unknown
channel ID`` for a channel it had just advertised is asked again (:class:`Resubscribe`). It runs on its own
thread with its own asyncio loop (the ``websockets`` library).

Why: foxglove-sdk's server sends a client the advertise of a new channel *before* it enters the channel in
that client's table (``ConnectedClient::advertise_channels``: ``send_control_msg``, then
``channels.write().insert``; 0.30, and its main branch in August 2026). A viewer that subscribes the instant
it reads the advertise — a camera's channels made while it is connected — can be told ``Unknown channel ID``,
and its subscription is dropped: the channel stays silent for it (issue #31). The relay sees both directions,
so it mends that at the one place every viewer passes through.
"""

from __future__ import annotations

import asyncio
import json
import logging
import re
import threading
from typing import Any

log = logging.getLogger("demonet.view")

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
UPSTREAM = "foxglove.sdk.v1"
UNKNOWN = re.compile(r"Unknown channel ID: (\d+)$")
RETRIES = 8  # asks again at most this often for one subscription, each after RETRY_DELAY * its number
RETRY_DELAY = 0.005  # s: the sdk enters the channel a moment after the advertise goes out


class Resubscribe:
    """One viewer's subscriptions as the relay sees them pass, to ask again for one the sdk refused too early.

    :meth:`from_viewer` notes each ``subscribe`` (channel -> subscription id) and drops what an ``unsubscribe``
    ends; :meth:`from_server` notes the channels advertised (and unadvertised), and for a status ``Unknown
    channel ID: N`` about a channel the server did advertise and the viewer asked for, returns the subscribe
    to send again (the same subscription id) and its delay instead of passing the status on — at most
    :data:`RETRIES` times a subscription, then the status goes to the viewer. Every other frame passes."""

    def __init__(self) -> None:
        self.advertised: set[int] = set()
        self.asked: dict[int, int] = {}  # channel id -> the viewer's subscription id
        self.tries: dict[int, int] = {}  # channel id -> times asked again

    @staticmethod
    def _doc(frame: Any) -> dict[str, Any] | None:
        if not isinstance(frame, str):
            return None  # binary: message data, never a control message
        try:
            doc = json.loads(frame)
        except ValueError:
            return None
        return doc if isinstance(doc, dict) else None

    def from_viewer(self, frame: Any) -> None:
        doc = self._doc(frame)
        if doc is None:
            return
        if doc.get("op") == "subscribe":
            for sub in doc.get("subscriptions") or []:
                if isinstance(sub, dict) and isinstance(sub.get("channelId"), int) and isinstance(sub.get("id"), int):
                    self.asked[sub["channelId"]] = sub["id"]
                    self.tries.pop(sub["channelId"], None)
        elif doc.get("op") == "unsubscribe":
            ended = set(doc.get("subscriptionIds") or [])
            for channel in [c for c, sid in self.asked.items() if sid in ended]:
                del self.asked[channel]

    def from_server(self, frame: Any) -> tuple[str, float] | None:
        """None: pass ``frame`` on; else (the subscribe to send the server again, after how many seconds)."""
        doc = self._doc(frame)
        if doc is None:
            return None
        op = doc.get("op")
        if op == "advertise":
            self.advertised.update(c["id"] for c in doc.get("channels") or [] if isinstance(c, dict) and "id" in c)
        elif op == "unadvertise":
            for channel in doc.get("channelIds") or []:
                self.advertised.discard(channel)
                self.asked.pop(channel, None)
        elif op == "status":
            found = UNKNOWN.match(str(doc.get("message", "")))
            channel = int(found.group(1)) if found else -1
            tries = self.tries.get(channel, 0)
            if channel in self.advertised and channel in self.asked and tries < RETRIES:
                self.tries[channel] = tries + 1
                again = {"op": "subscribe", "subscriptions": [{"id": self.asked[channel], "channelId": channel}]}
                log.debug("view: the server did not know channel %d yet, which it had advertised: subscribing "
                          "again (%d)", channel, tries + 1)
                return json.dumps(again), RETRY_DELAY * (tries + 1)
        return None


class Relay:
    """Serves ``host:port`` (0: any free port, see :attr:`port`) for ``upstream`` (``ws://127.0.0.1:N``)."""

    def __init__(self, upstream: str, host: str = "127.0.0.1", port: int = 8765):
        self.upstream = upstream
        self.clients = 0  # viewers served so far
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._stopped: asyncio.Event | None = None
        self._error: BaseException | None = None
        self.port = 0
        self._thread = threading.Thread(target=self._run, args=(host, port), name="demonet-view-relay", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def _run(self, host: str, port: int) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve(host, port))
        finally:
            self._loop.close()

    async def _serve(self, host: str, port: int) -> None:
        from websockets.asyncio.server import serve

        self._stopped = asyncio.Event()
        try:
            server = await serve(self._client, host, port, subprotocols=list(SUBPROTOCOLS),
                                 select_subprotocol=self._select, process_request=self._check, max_size=None,
                                 compression=None)
        except OSError as exc:
            self._error = exc
            self._ready.set()
            return
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        async with server:
            await self._stopped.wait()
            server.close()
            await server.wait_closed()

    @staticmethod
    def _check(connection: Any, request: Any) -> Any:
        """A viewer that offers neither name is refused before the handshake, as the sdk's server does."""
        from http import HTTPStatus

        offered = [p.strip() for v in request.headers.get_all("Sec-WebSocket-Protocol") for p in v.split(",")]
        if not any(p in SUBPROTOCOLS for p in offered):
            return connection.respond(HTTPStatus.BAD_REQUEST, "Foxglove's WebSocket protocol only: offer "
                                      f"subprotocol {' or '.join(SUBPROTOCOLS)}\n")
        return None

    @staticmethod
    def _select(connection: Any, offered: Any) -> str | None:
        for name in offered:
            if name in SUBPROTOCOLS:
                return name
        return None  # websockets then refuses the handshake (400), as the sdk does

    async def _client(self, viewer: Any) -> None:
        from websockets.asyncio.client import connect

        self.clients += 1
        try:
            async with connect(self.upstream, subprotocols=[UPSTREAM], max_size=None, compression=None) as server:
                await self._pump(viewer, server, Resubscribe())
        except Exception as exc:  # the sdk's server gone or refusing: the viewer's connection ends
            log.info("view: a viewer's connection ended: %s", exc)

    @staticmethod
    async def _pump(viewer: Any, server: Any, subs: Resubscribe) -> None:
        retries: set[asyncio.Task] = set()

        async def again(frame: str, delay: float) -> None:
            await asyncio.sleep(delay)
            sub = json.loads(frame)["subscriptions"][0]
            if subs.asked.get(sub["channelId"]) != sub["id"]:
                return  # the viewer unsubscribed meanwhile, or subscribed again with another id: nothing to ask
            try:
                await server.send(frame)
            except Exception as exc:  # the server's connection ended meanwhile: so does the viewer's
                log.debug("view: a subscribe asked again was not sent: %s", exc)

        async def up() -> None:
            try:
                async for frame in viewer:
                    subs.from_viewer(frame)
                    await server.send(frame)
            finally:
                await server.close()

        async def down() -> None:
            try:
                async for frame in server:
                    retry = subs.from_server(frame)
                    if retry is None:
                        await viewer.send(frame)
                    else:  # the sdk's too-early refusal: not the viewer's business, asked again
                        task = asyncio.ensure_future(again(*retry))
                        retries.add(task)
                        task.add_done_callback(retries.discard)
            finally:
                await viewer.close()

        done, pending = await asyncio.wait([asyncio.ensure_future(up()), asyncio.ensure_future(down())],
                                           return_when=asyncio.FIRST_COMPLETED)
        for task in [*pending, *retries]:
            task.cancel()
        for task in done:
            task.exception()  # a closed connection ends the pair; nothing more to do with it

    def stop(self) -> None:
        """Close the listener and every viewer's connection; returns when the relay's thread has ended."""
        if self._stopped is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stopped.set)
        self._thread.join()

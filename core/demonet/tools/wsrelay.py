"""A thin adapter in front of foxglove-sdk's WebSocket server, for viewers that speak the protocol under its
first name.

Foxglove's WebSocket protocol was published as subprotocol ``foxglove.websocket.v1`` (Foxglove Studio 1.x,
``@foxglove/ws-protocol``, Lichtblick before December 2025) and is now ``foxglove.sdk.v1``, which is all
foxglove-sdk's server accepts (an HTTP 400 for any other). The messages are the same. :class:`Relay` listens
where the viewer connects, accepts either name (the client's first that it knows), and for each viewer opens
a connection of its own to the sdk's server on loopback under ``foxglove.sdk.v1``, passing every frame, text
or binary, unchanged both ways until either side closes. It runs on its own thread with its own asyncio loop
(the ``websockets`` library).
"""

from __future__ import annotations

import asyncio
import logging
import threading
from typing import Any

log = logging.getLogger("demonet.view")

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
UPSTREAM = "foxglove.sdk.v1"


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
                await self._pump(viewer, server)
        except Exception as exc:  # the sdk's server gone or refusing: the viewer's connection ends
            log.info("view: a viewer's connection ended: %s", exc)

    @staticmethod
    async def _pump(a: Any, b: Any) -> None:
        async def copy(src: Any, dst: Any) -> None:
            try:
                async for frame in src:
                    await dst.send(frame)
            finally:
                await dst.close()

        done, pending = await asyncio.wait([asyncio.ensure_future(copy(a, b)), asyncio.ensure_future(copy(b, a))],
                                           return_when=asyncio.FIRST_COMPLETED)
        for task in pending:
            task.cancel()
        for task in done:
            task.exception()  # a closed connection ends the pair; nothing more to do with it

    def stop(self) -> None:
        """Close the listener and every viewer's connection; returns when the relay's thread has ended."""
        if self._stopped is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stopped.set)
        self._thread.join()

"""`demonet view` and a viewer that subscribes to each channel the instant it is advertised (issue #31: "Unknown
channel ID" when a client subscribed right after an advertise, and that channel then stayed silent for it).

A real WebSocket client (the ``websockets`` library, under both names of the protocol, ``foxglove.sdk.v1`` and
``foxglove.websocket.v1``) against `demonet view` as a process on a cell of processes, while `demonet replay`
plays a recording there as a camera the view has never heard of — so its three channels are made and advertised
while the viewers are connected, and viewers that connect at that moment get them in their first advertise.
Every round has four viewers: two connected before the camera's first frame, two connected the moment the first
of those is told of the camera. Each must get messages on every channel the cell publishes in the round, and
no ``Unknown channel ID`` (nor any other error status) from the server.

It did reproduce, rarely and only on a loaded machine (once in about ten runs of the first test: ``Unknown
channel ID: 11``, the first camera channel made at runtime, for a ``foxglove.sdk.v1`` viewer). The cause is
foxglove-sdk's: its server sends the advertise of a new channel, then enters it in the client's table, so a
subscribe read in between is refused and dropped. The relay in front of it asks again
(:class:`demonet.tools.wsrelay.Resubscribe`); the last test plays the race on purpose with a stand-in server,
so that the mend is checked every run, not only when the machine happens to be slow."""

from __future__ import annotations

import asyncio
import json
import struct
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
ROUNDS = 4  # a fresh camera each: 4 rounds x 4 viewers = 16 viewers subscribing as channels appear
PROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


class Viewer:
    """One viewer: subscribes to every channel in the advertise that names it, at once; counts messages a topic
    and keeps every status the server sends."""

    def __init__(self, url: str, subprotocol: str, wanted: set[str], camera_seen: asyncio.Event | None = None,
                 camera_topic: str = ""):
        self.url, self.subprotocol, self.wanted = url, subprotocol, wanted
        self.camera_seen, self.camera_topic = camera_seen, camera_topic
        self.counts: dict[str, int] = {}
        self.subscribed: dict[int, dict] = {}  # subscription id -> channel
        self.statuses: list[dict] = []
        self.connected = asyncio.Event()

    def done(self) -> bool:
        return all(self.counts.get(t, 0) > 0 for t in self.wanted)

    async def run(self, timeout: float) -> None:
        import websockets
        from cellprocs import subscribe_advertised

        # max_queue=None: a viewer that has what it wanted and closes keeps reading what still comes while it
        # closes (a bounded queue would stop reading, and the closing handshake wait behind the backlog)
        async with websockets.connect(self.url, subprotocols=[self.subprotocol], max_size=None,
                                      max_queue=None) as ws:
            assert ws.subprotocol == self.subprotocol
            self.connected.set()

            async def loop() -> None:
                while not self.done():
                    msg = await ws.recv()
                    if isinstance(msg, str):
                        doc = json.loads(msg)
                        if doc["op"] == "advertise":
                            await subscribe_advertised(ws, doc, self.subscribed)  # at once
                            if self.camera_seen is not None and any(c["topic"] == self.camera_topic
                                                                    for c in doc["channels"]):
                                self.camera_seen.set()
                        elif doc["op"] == "status":
                            self.statuses.append(doc)
                        continue
                    if msg[0] == 0x01:  # message data: subscription id, log time, payload
                        sid = struct.unpack_from("<I", msg, 1)[0]
                        topic = self.subscribed[sid]["topic"]
                        self.counts[topic] = self.counts.get(topic, 0) + 1

            try:
                await asyncio.wait_for(loop(), timeout)
            except asyncio.TimeoutError:
                pass  # what it lacks is asserted by the test, with what it got


@pytest.mark.slow  # (make test-all) the race as it comes, a cell and a replay; the suite plays it on purpose below
def test_a_viewer_subscribing_the_instant_a_channel_is_advertised_gets_it_under_both_protocols(demonet_cmd):
    from cellprocs import cell_with_view

    with cell_with_view(demonet_cmd, prefix="sub") as (router, cell, url, spawn):
        prefix = f"demonet/{cell}"
        report = []
        for r in range(ROUNDS):
            camera = f"cam{r}"
            frames = f"{prefix}/frames/{camera}"
            wanted = {frames, f"{frames}/image", f"{frames}/annotations", f"{prefix}/observations",
                      f"{prefix}/alive"}

            async def round_() -> list[Viewer]:
                seen = asyncio.Event()
                early = [Viewer(url, PROTOCOLS[i % 2], wanted, seen, frames) for i in range(2)]
                late = [Viewer(url, PROTOCOLS[(i + 1) % 2], wanted) for i in range(2)]
                tasks = [asyncio.ensure_future(v.run(120)) for v in early]
                await asyncio.gather(*(v.connected.wait() for v in early))
                replay = spawn("replay", str(DATA / "2block-exact.mcap"), "--frames-only", "--camera", camera,
                               "--connect", router, "--cell", cell)
                try:
                    await asyncio.wait_for(seen.wait(), 60)  # the camera's channels were just advertised:
                    tasks += [asyncio.ensure_future(v.run(120)) for v in late]  # two more viewers now
                    await asyncio.gather(*tasks)
                finally:
                    if replay.poll() is None:
                        replay.terminate()
                    replay.wait(30)
                return early + late

            viewers = asyncio.run(round_())
            for v in viewers:
                unknown = [s for s in v.statuses if "unknown channel" in s.get("message", "").lower()]
                errors = [s for s in v.statuses if s.get("level", 0) >= 2]  # 0 info, 1 warning, 2 error
                silent = sorted(t for t in wanted if not v.counts.get(t))
                report.append((camera, v.subprotocol, silent, unknown, errors))
                assert not unknown and not errors, (camera, v.subprotocol, v.statuses)
                assert not silent, (camera, v.subprotocol, "silent:", silent, "got:", v.counts)
                assert {c["topic"] for c in v.subscribed.values()} >= wanted  # subscribed to each it was told of
        assert {r[1] for r in report} == {"foxglove.sdk.v1", "foxglove.websocket.v1"}  # both spoken, every round
        assert len({r[0] for r in report}) == ROUNDS  # a new camera each round


STRESS_CAMERAS = 40  # cameras made one after another while viewers are connected: 120 channels advertised live


def test_channels_made_while_viewers_subscribe_at_once_are_never_unknown_and_never_silent(demonet_bus):
    """In one process, harder than a cell can be: cameras of new names appear one after another (each camera's
    three channels made and advertised while four viewers, two of each subprotocol, are connected and subscribe
    the instant they are told), each channel logged again and again until every viewer has had a message on it.
    No viewer is told ``Unknown channel ID``, and none waits for a channel in vain."""
    import threading

    from demonet.view import LiveView

    view = LiveView(demonet_bus, port=0)
    prefix = demonet_bus.keys.prefix
    topics = [t for i in range(STRESS_CAMERAS)
              for t in (f"{prefix}/frames/stress{i}", f"{prefix}/frames/stress{i}/image",
                        f"{prefix}/frames/stress{i}/annotations")]
    wanted = set(topics)
    pending = {t: 4 for t in topics}  # topic -> viewers still waiting for a message on it
    lock, stop = threading.Lock(), threading.Event()

    class Counting(Viewer):
        def done(self) -> bool:
            ok = super().done()
            with lock:  # what this viewer has now is no longer wanted from the producer
                for t, n in self.counts.items():
                    if n and t not in self.told and t in pending:
                        self.told.add(t)
                        pending[t] -= 1
            return ok

    def produce(ready: threading.Event) -> None:
        ready.wait(60)
        made = 0
        while not stop.is_set():
            if made < STRESS_CAMERAS:  # the next camera: its three channels made (advertised) and logged at once
                view.emit(topics[3 * made], "json", (), b"{}", time_ns())
                made += 1
            with lock:
                due = [t for t in topics[:3 * made] if pending[t] > 0]
            if not due and made == STRESS_CAMERAS:
                return
            for t in due:
                view.emit(t, "json", (), b"{}", time_ns())
            stop.wait(0.005)  # the cell's rate of messages: one per channel every 5 ms

    from time import time_ns

    async def run() -> list[Viewer]:
        viewers = [Counting(view.url, PROTOCOLS[i % 2], wanted) for i in range(4)]
        for v in viewers:
            v.told = set()
        tasks = [asyncio.ensure_future(v.run(120)) for v in viewers]
        await asyncio.gather(*(v.connected.wait() for v in viewers))
        producer = threading.Thread(target=produce, args=(ready,), daemon=True)
        producer.start()
        ready.set()
        try:
            await asyncio.gather(*tasks)
        finally:
            stop.set()
            producer.join(10)
        return viewers

    ready = threading.Event()
    try:
        viewers = asyncio.run(run())
    finally:
        stop.set()
        view.close()
    for v in viewers:
        unknown = [s for s in v.statuses if "unknown channel" in s.get("message", "").lower()]
        assert not unknown and not [s for s in v.statuses if s.get("level", 0) >= 2], (v.subprotocol, v.statuses)
        silent = sorted(t for t in wanted if not v.counts.get(t))
        assert not silent, (v.subprotocol, len(silent), silent[:6])


def test_the_relay_asks_again_for_a_subscription_the_server_refused_before_it_knew_its_advertised_channel():
    """The sdk's race, played on purpose by a stand-in server: it advertises channel 7 and refuses the first
    subscribe to it (``Unknown channel ID: 7``), as foxglove-sdk does when the subscribe comes before it has
    entered the channel it just advertised. Through the relay the viewer is not told, and gets channel 7's
    messages; a channel the server never advertised (99) and one it refuses for good (8) are told as they are."""
    import websockets
    from websockets.asyncio.server import serve

    from demonet.tools.wsrelay import RETRIES, Relay

    refusals = {7: 1, 8: 10 ** 6}  # channel -> subscribes refused before one is taken

    async def stand_in(ws):
        await ws.send(json.dumps({"op": "serverInfo", "name": "stand-in", "capabilities": []}))
        await ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": c, "topic": f"/t{c}", "encoding": "json", "schemaName": "x", "schema": "{}"} for c in (7, 8)]}))
        async for frame in ws:
            doc = json.loads(frame)
            for sub in doc.get("subscriptions", []):
                channel = sub["channelId"]
                if channel not in refusals or refusals[channel] > 0:
                    refusals[channel] = refusals.get(channel, 1) - 1
                    await ws.send(json.dumps({"op": "status", "level": 2, "message": f"Unknown channel ID: {channel}"}))
                else:
                    await ws.send(b"\x01" + struct.pack("<IQ", sub["id"], 1) + b'{"ok": true}')

    async def run():
        async with serve(stand_in, "127.0.0.1", 0, subprotocols=["foxglove.sdk.v1"]) as server:
            port = server.sockets[0].getsockname()[1]
            relay = Relay(f"ws://127.0.0.1:{port}", port=0)
            try:
                out = {}
                for subprotocol in PROTOCOLS:
                    refusals.clear()
                    refusals.update({7: 1, 8: 10 ** 6})
                    statuses, data = [], []
                    async with websockets.connect(f"ws://127.0.0.1:{relay.port}", subprotocols=[subprotocol]) as ws:
                        assert json.loads(await ws.recv())["op"] == "serverInfo"
                        assert json.loads(await ws.recv())["op"] == "advertise"
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 1, "channelId": 7}, {"id": 2, "channelId": 99}, {"id": 3, "channelId": 8}]}))
                        while not (data and len(statuses) == 2):
                            msg = await asyncio.wait_for(ws.recv(), 10)
                            if isinstance(msg, bytes):
                                data.append(struct.unpack_from("<I", msg, 1)[0])
                            else:
                                statuses.append(json.loads(msg)["message"])
                    out[subprotocol] = (sorted(statuses), data, {c: n for c, n in refusals.items()})
                return out
            finally:
                await asyncio.to_thread(relay.stop)  # not on this loop: the stand-in answers the relay's closing

    for subprotocol, (statuses, data, left) in asyncio.run(run()).items():
        assert data == [1], subprotocol  # channel 7's message, for the viewer's subscription 1
        assert statuses == ["Unknown channel ID: 8", "Unknown channel ID: 99"], (subprotocol, statuses)
        assert left[8] == 10 ** 6 - 1 - RETRIES  # asked RETRIES times again, then told

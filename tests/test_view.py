"""`demonet view`: a running cell served live over Foxglove's WebSocket protocol, checked by a client that
speaks the published protocol (subprotocol ``foxglove.sdk.v1`` or its first name ``foxglove.websocket.v1``:
JSON ``serverInfo``/``advertise``, ``subscribe``/``unsubscribe``, binary message-data frames) with the
``websockets`` library — nothing of foxglove-sdk's."""

import asyncio
import base64
import json
import struct
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


def protobuf_class(channel):
    """The message class of a protobuf channel, from the FileDescriptorSet it advertises (as Foxglove does)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


async def watch(url, want, timeout=90.0, subprotocol="foxglove.sdk.v1"):
    """Subscribe to every channel as it is advertised; collect decoded messages until ``want(got)``."""
    import websockets
    from cellprocs import subscribe_advertised

    got = {}  # topic -> decoded messages
    channels, subs = {}, {}
    async with websockets.connect(url, subprotocols=[subprotocol], max_size=None) as ws:
        assert ws.subprotocol == subprotocol
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo"

        async def loop():
            while not want(got):
                msg = await ws.recv()
                if isinstance(msg, str):
                    doc = json.loads(msg)
                    if doc["op"] == "advertise":
                        channels.update({ch["id"]: ch for ch in await subscribe_advertised(ws, doc, subs)})
                    continue
                assert msg[0] == 0x01, f"opcode {msg[0]}"  # message data
                sid, _log_time = struct.unpack_from("<IQ", msg, 1)
                ch, payload = subs[sid], msg[13:]
                if ch["encoding"] == "protobuf":
                    value = protobuf_class(ch).FromString(payload)
                else:
                    assert ch["encoding"] == "json"
                    value = json.loads(payload)
                got.setdefault(ch["topic"], []).append(value)

        await asyncio.wait_for(loop(), timeout)
    return got, channels


def test_view_serves_a_playing_recording_with_camera_annotations_and_stages(demonet_cmd, tmp_path):
    from cellprocs import cell_with_view

    with cell_with_view(demonet_cmd) as (router, cell, url, spawn):
        spawn("replay", str(DATA / "3block-exact.mcap"), "--frames-only", "--connect", router, "--cell", cell)
        prefix = f"demonet/{cell}"
        image, notes, alive = f"{prefix}/frames/front/image", f"{prefix}/frames/front/annotations", f"{prefix}/alive"

        def enough(got):
            return (len(got.get(image, [])) >= 5 and
                    sum(1 for a in got.get(notes, []) if len(a.points) == 3) >= 5 and
                    any("vision" in a["alive"] for a in got.get(alive, [])))

        async def both():  # a viewer of each name of the protocol, at once
            return await asyncio.gather(watch(url, enough), watch(url, enough, subprotocol="foxglove.websocket.v1"))

        (got, channels), (got_v1, _) = asyncio.run(both())
        assert enough(got_v1)
    topics = {c["topic"]: c for c in channels.values()}
    assert topics[image]["schemaName"] == "foxglove.CompressedImage"
    assert topics[notes]["schemaName"] == "foxglove.ImageAnnotations"
    frame = got[image][-1]
    assert frame.format == "jpeg" and frame.data[:2] == b"\xff\xd8"  # a real JPEG, as the image panel wants
    boxes = [a for a in got[notes] if len(a.points) == 3][-1]
    assert {t.text.split()[0] for t in boxes.texts} == {"red", "green", "blue"}
    assert f"{prefix}/observations" in topics and topics[f"{prefix}/observations"]["encoding"] == "json"


def test_view_speaks_both_names_of_the_protocol_advertises_first_and_handles_unsubscribe(demonet_bus, caplog):
    """In one process: a viewer of either subprotocol gets serverInfo and, before it subscribes to anything, the
    advertise of every channel a cell has (camera channels included); one subscribing to the net gets it live,
    unsubscribes (nothing logged amiss), subscribes again and gets the latched net at once; a client offering
    neither name is refused."""
    import logging

    import websockets

    from demonet import messages as m
    from demonet.view import LiveView

    net = m.NetMsg(revision=3, places=[m.NetPlace(id="p1", location="L", relation="none", meaning="red at L")],
                   transitions=[], initial_marking={"p1": 1})
    prefix = demonet_bus.keys.prefix
    pub = demonet_bus.publisher(demonet_bus.keys.net)
    view = LiveView(demonet_bus, port=0)

    async def session(subprotocol):
        async with websockets.connect(view.url, subprotocols=[subprotocol], max_size=None) as ws:
            assert ws.subprotocol == subprotocol
            assert json.loads(await ws.recv())["op"] == "serverInfo"
            advertised = {}
            while f"{prefix}/frames/front/image" not in advertised:
                doc = json.loads(await ws.recv())
                if doc["op"] == "advertise":
                    advertised.update({c["topic"]: c for c in doc["channels"]})
            for key in ("observations", "motions", "net", "net/picture", "plans", "robot/steps", "alive",
                        "frames/front", "frames/front/annotations"):
                assert f"{prefix}/{key}" in advertised, key
            channel = advertised[f"{prefix}/net"]
            schema = json.loads(channel["schema"])
            assert channel["encoding"] == "json" and schema["type"] == "object" and "$schema" in schema

            async def next_net(sub_id):
                while True:
                    msg = await ws.recv()
                    if isinstance(msg, bytes) and msg[0] == 0x01 and struct.unpack_from("<I", msg, 1)[0] == sub_id:
                        return json.loads(msg[13:])

            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel["id"]}]}))
            if subprotocol == "foxglove.sdk.v1":  # the first viewer: the net is put once it has subscribed (the
                pub.put(net)  # view's subscriber is on this very session: it has the net; live, or latched)
            doc = await asyncio.wait_for(next_net(1), 30)  # the second viewer: the latched net, at once
            assert doc["revision"] == 3 and doc["initial_marking"] == {"p1": 1}
            await ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [1]}))
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 2, "channelId": channel["id"]}]}))
            assert (await asyncio.wait_for(next_net(2), 30))["revision"] == 3  # latched: sent again at once

    async def refused():
        with pytest.raises(websockets.exceptions.InvalidStatus):
            async with websockets.connect(view.url, subprotocols=["something.else"]):
                pass

    try:
        with caplog.at_level(logging.WARNING):
            asyncio.run(session("foxglove.sdk.v1"))
            asyncio.run(session("foxglove.websocket.v1"))
            asyncio.run(refused())
    finally:
        view.close()
    assert not [r for r in caplog.records if "AttributeError" in r.getMessage() or "Unknown channel" in r.getMessage()]

"""A cell run as processes for the live-view tests (tests/test_view.py, tests/test_viewer.py)."""

import re
import signal
import subprocess
from contextlib import contextmanager

from demonet.bus import Bus, BusConfig
from demonet.testing import free_port


@contextmanager
def cell_with_view(demonet_cmd, prefix="v"):
    """A router, a vision stage and ``demonet view --port 0`` on a fresh cell, each a process, the vision alive:
    yields (router endpoint, cell, the view's ws:// URL, ``spawn(*args)`` for more ``demonet`` processes).
    Every process spawned is stopped (SIGTERM, then killed) at the end."""
    router, cell = f"tcp/127.0.0.1:{free_port()}", f"{prefix}{free_port()}"
    procs = []

    def spawn(*args):
        p = subprocess.Popen([*demonet_cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(p)
        return p

    try:
        assert "listening" in spawn("router", "--listen", router).stderr.readline()
        spawn("run", "vision", "--connect", router, "--cell", cell)
        view = spawn("view", "--port", "0", "--connect", router, "--cell", cell)
        url = re.search(r"ws://[\d.]+:\d+", view.stderr.readline()).group(0)
        with Bus(BusConfig(connect=[router]), cell=cell) as bus:
            assert bus.wait_alive(["vision"], timeout=30), bus.alive()
        yield router, cell, url, spawn
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


async def subscribe_advertised(ws, doc, subs):
    """A viewer's answer to an ``advertise`` (``doc``) on the WebSocket ``ws``: one subscribe to every channel it
    names, at once, each under the next subscription id; ``subs`` (subscription id -> channel) is added to.
    Returns the channels advertised."""
    import json

    new = []
    for ch in doc["channels"]:
        sid = len(subs) + 1
        subs[sid] = ch
        new.append({"id": sid, "channelId": ch["id"]})
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
    return doc["channels"]

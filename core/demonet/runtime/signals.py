"""Stopping a process on SIGTERM and SIGINT without the handler taking a lock (every stage, the router, the
launcher, and any tool of a plugin that runs as a process: ``catch_signals(stop)`` then wait on ``stop``)."""

from __future__ import annotations

import os
import signal
import threading
import weakref
from typing import Any, Callable

_RELAYED: "weakref.WeakSet[threading.Event]" = weakref.WeakSet()  # the events signals already set


def catch_signals(stop: threading.Event) -> None:
    """SIGTERM and SIGINT set ``stop`` from now on (before a stage says it is alive: a signal sent the moment
    its token shows is a clean stop, not a kill).

    The handler only writes a byte to a pipe; a thread sets ``stop``. Setting the event in the handler takes
    the event's lock, which the main thread holds while it waits on the event: a signal landing then hung the
    process for good (a router SIGTERMed under load never exited). Once per event: a second call (a stage's
    early catch, then its wait) keeps the first pipe and thread."""
    if stop in _RELAYED:
        return
    _RELAYED.add(stop)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)

    def relay() -> None:
        while os.read(read_fd, 1):
            stop.set()

    threading.Thread(target=relay, name="demonet-signals", daemon=True).start()

    def handler(signum: int, frame: Any) -> None:
        try:
            os.write(write_fd, b"s")
        except BlockingIOError:  # (a pipe full of signals: one is enough)
            pass

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def wait_for_signal(stop: threading.Event, also: Callable[[], bool] | None = None) -> None:
    catch_signals(stop)
    while not stop.is_set():
        if also is not None and also():
            break
        stop.wait(0.05)


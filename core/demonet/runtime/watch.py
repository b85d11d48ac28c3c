"""Making a command that runs in one process watchable on a cell.

``demonet plan`` and ``demonet imitate`` plan and carry out without the bus; with ``--connect EP`` (and
``--cell C``) they join the cell at EP, hold a liveliness token (``alive/plan``, ``alive/imitate``), and
:class:`CellEvents`, a watcher plugin on the notification hooks, puts every plan they make on ``plans`` and
every step, re-plan and end of a run on ``robot/steps`` — the keys the planner host and the robot stage put
them on — so that ``demonet record``, ``view`` or ``status`` elsewhere see them. ``demonet learn
--connect`` runs its stages on the cell itself (their traffic is the cell's)."""

from __future__ import annotations

import contextlib
import logging
from typing import Any, Iterator

from .plugins import hookimpl

log = logging.getLogger("demonet.watch")


class CellEvents:
    """A watcher plugin: the plans and steps of this process, put on the cell."""

    def __init__(self, bus: Any):
        self.plans = bus.publisher(bus.keys.plans)
        self.steps = bus.publisher(bus.keys.steps)

    @hookimpl
    def demonet_plan_ready(self, reply: object) -> None:
        self.plans.put(reply)

    @hookimpl
    def demonet_step_done(self, event: object) -> None:
        self.steps.put(event)


@contextlib.contextmanager
def watched(connect: list[str], cell: str, name: str) -> Iterator[Any]:
    """With ``connect``: a session in ``cell`` there, a liveliness token ``name``, and :class:`CellEvents`
    registered with the process's plugin manager for as long as the block runs (the session is closed
    after). Without: nothing (yields None)."""
    if not connect:
        yield None
        return
    from .bus import Bus, BusConfig
    from .plugins import manager

    with Bus(BusConfig(mode="peer", connect=list(connect)), cell=cell) as bus:
        if not bus.wait_connected(3.0):
            raise ConnectionError(f"no zenoh router or peer answered at {', '.join(connect)}")
        events = CellEvents(bus)
        pm = manager().pm
        pm.register(events, name=f"demonet-cell-events-{id(events)}")
        bus.token(name)
        try:
            yield bus
        finally:
            pm.unregister(events)

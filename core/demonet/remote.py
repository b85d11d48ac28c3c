"""Asking a cell's robot stage to carry a plan out, over the bus, through restarts of the robot stage.

:func:`execute` sends an :class:`~demonet.messages.ExecuteRequest` with an id to ``robot/execute``
and waits for the answer. A robot stage that dies mid-plan leaves the query unanswered (the router
ends it when the stage's session goes); when the stage is back (a new liveliness token, declared
after its queryable) the same request goes again under the same id, and the robot stage goes on
from its journal where it stopped (:mod:`demonet.journal`): no step is carried out twice. This is
what `demonet execute` runs.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid

import msgspec
import zenoh

from . import messages as m
from .bus import Bus

log = logging.getLogger("demonet.remote")


class RobotGone(RuntimeError):
    """No robot stage answered within the time given."""


def execute(bus: Bus, request: m.ExecuteRequest, *, timeout: float = 600.0, stage: str = "robot",
            on_retry=None) -> m.ExecuteReply:
    """The robot stage's reply to ``request`` (given an id if it has none), sent again each time a new
    robot stage comes up before it was answered; raises :class:`RobotGone` after ``timeout`` seconds
    without one. ``on_retry(n)``: called before the n-th sending again."""
    if not request.id:
        request = msgspec.structs.replace(request, id=uuid.uuid4().hex)
    came = threading.Condition()
    state = {"puts": 0, "alive": 0}
    key = bus.keys.alive(stage)

    def on_token(sample: zenoh.Sample) -> None:
        if str(sample.key_expr) != key:
            return
        with came:
            if sample.kind == zenoh.SampleKind.PUT:
                state["puts"] += 1
                state["alive"] += 1
            else:
                state["alive"] = max(0, state["alive"] - 1)
            came.notify_all()

    sub = bus.on_liveliness(key, on_token)
    try:
        return _execute(bus, request, timeout, key, came, state, on_retry)
    finally:
        bus.release(sub)


RETRY = 2.0  # s: after no answer, the longest wait for a new robot stage before asking again (twin tokens on
# one key can merge at the router: a restarted stage's token may show no PUT of its own)


def _execute(bus: Bus, request: m.ExecuteRequest, timeout: float, key: str, came: threading.Condition,
             state: dict, on_retry) -> m.ExecuteReply:
    deadline = time.monotonic() + timeout
    sent = 0
    while True:
        with came:  # a robot stage alive (declared after its queryable), or wait for one until the deadline
            came.wait_for(lambda: state["alive"] > 0, timeout=max(0.0, deadline - time.monotonic()))
            left = deadline - time.monotonic()
            if state["alive"] == 0 or left <= 0:
                raise RobotGone(f"no robot stage ({key}) answered request {request.id} within {timeout:g} s")
            seen = state["puts"]
        if sent and on_retry is not None:
            on_retry(sent)
        sent += 1
        replies, errors = bus.query_replies(bus.keys.execute, request, m.ExecuteReply, timeout=left)
        if replies:
            return replies[0]
        if errors:
            raise RuntimeError(f"the robot stage could not take request {request.id}: {errors[0]}")
        log.warning("request %s got no answer (the robot stage went?): sending it again when one is back",
                    request.id)
        with came:  # a robot stage that came up after this request was sent (the one before it died)
            came.wait_for(lambda: state["puts"] > seen,
                          timeout=max(0.0, min(RETRY, deadline - time.monotonic())))

"""Asking a cell's robot stage to carry a plan out, over the bus, through restarts of the robot stage.

:func:`execute` sends an :class:`~demonet.contract.messages.ExecuteRequest` with an id to ``robot/execute``
and waits for the answer. A robot stage that dies mid-plan leaves the query unanswered (the router
ends it when the stage's session goes); when the stage is back (a new liveliness token, declared
after its queryable) the same request goes again under the same id, and the robot stage goes on
from its journal where it stopped (:mod:`demonet.runtime.journal`): no step is carried out twice. This is
what `demonet execute` runs.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid

import msgspec
import zenoh

from demonet.contract import messages as m
from .bus import Bus

log = logging.getLogger("demonet.remote")


class RobotGone(RuntimeError):
    """No robot stage answered within the time given."""


class _Tokens:
    """The robot stage's liveliness on one key: how many tokens are up, and how many came so far."""

    def __init__(self, key: str):
        self.key, self.alive, self.puts = key, 0, 0
        self.changed = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:  # from zenoh's thread
        if str(sample.key_expr) != self.key:
            return
        with self.changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self.puts += 1
                self.alive += 1
            else:
                self.alive = max(0, self.alive - 1)
            self.changed.notify_all()

    def wait(self, until, deadline: float, longest: float = float("inf")) -> None:
        with self.changed:
            self.changed.wait_for(until, timeout=max(0.0, min(longest, deadline - time.monotonic())))


RETRY = 2.0  # s: after no answer, the longest wait for a new robot stage before asking again (twin tokens on
# one key can merge at the router: a restarted stage's token may show no PUT of its own)


TIMEOUT = 30.0  # s without a robot stage taking the request (a run in progress is not counted: ``run_timeout``)
RUN_TIMEOUT = 3600.0  # s: the longest one sending may be worked on


def execute(bus: Bus, request: m.ExecuteRequest, *, timeout: float = TIMEOUT, stage: str = "robot",
            on_retry=None, run_timeout: float = RUN_TIMEOUT) -> m.ExecuteReply:
    """The robot stage's reply to ``request`` (given an id if it has none), sent again each time a new
    robot stage comes up before it was answered; raises :class:`RobotGone`, naming what is missing (no robot
    token; a token but nothing answering), after ``timeout`` seconds in which no robot stage worked on it
    (a sending that was worked on — in flight longer than ``RETRY`` — starts the count again).
    ``on_retry(n)``: called before the n-th sending again."""
    if not request.id:
        request = msgspec.structs.replace(request, id=uuid.uuid4().hex)
    tokens = _Tokens(bus.keys.alive(stage))
    sub = bus.on_liveliness(tokens.key, tokens)
    leases = bus.watch_lease("robot")
    deadline = time.monotonic() + timeout
    sent = 0
    try:
        while True:
            tokens.wait(lambda: tokens.alive > 0, deadline)  # a robot stage up (its queryable declared before)
            left = deadline - time.monotonic()
            if tokens.alive == 0:
                raise RobotGone(f"no robot stage is alive in cell {bus.keys.cell} (no liveliness token {tokens.key} "
                                f"within {timeout:g} s): start one (`demonet run robot --model M`), or check --cell "
                                f"and --connect; request {request.id} not sent" if not sent else
                                f"the robot stage went and none came back within {timeout:g} s (no token "
                                f"{tokens.key}); request {request.id} not answered")
            if left <= 0:
                raise RobotGone(f"a robot stage's token is up ({tokens.key}) but nothing answered "
                                f"{bus.keys.execute} (sent {sent} time(s) in {timeout:g} s): the token's holder "
                                f"has no queryable, or the ACL keeps this host from asking; request {request.id} "
                                f"not answered")
            seen = tokens.puts
            if sent and on_retry is not None:
                on_retry(sent)
            sent += 1
            # the one robot of the cell: only its answer is taken (the lease as watched, else as asked for)
            robot = leases.holder(timeout=1.0) or bus.lease_holder("robot")
            refused = bus.refused_replies
            began = time.monotonic()
            replies, errors = bus.query_replies(bus.keys.execute, request, m.ExecuteReply, timeout=run_timeout,
                                                accept=lambda zid: bool(robot) and zid == robot)
            if not replies and not errors and bus.refused_replies > refused:
                if not robot and (leases.holder(timeout=3.0) or bus.lease_holder("robot", timeout=3.0)):
                    continue  # the lease's token reached this session after it asked (a loaded machine): again
                raise RuntimeError(f"refused the answer to request {request.id} from session(s) "
                                   f"{', '.join(sorted(z[:12] for z in bus.refused_from))}: "
                                   + (f"the cell's robot is session {robot[:12]}" if robot else
                                      f"no robot holds the cell's lease ({bus.keys.lease('robot')})"))
            if time.monotonic() - began > RETRY:  # a robot stage worked on it (then went): the count starts again
                deadline = max(deadline, time.monotonic() + timeout)
            if replies:
                return replies[0]
            if errors:
                raise RuntimeError(f"the robot stage could not take request {request.id}: {errors[0]}")
            log.warning("request %s got no answer (the robot stage went?): sending it again when one is back",
                        request.id)
            tokens.wait(lambda: tokens.puts > seen, deadline, RETRY)  # one that came up after this was sent
    finally:
        bus.release(sub)
        bus.release(leases.sub)

"""The planner stage's runner: plan queries answered with the learner's net, within the host's limits."""

from __future__ import annotations

import logging
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Annotated, Any

import msgspec
import zenoh

from demonet.contract import messages as m
from demonet.runtime.bus import Bus, reply, reply_error
from demonet.contract.interfaces import Budget
from demonet.domain.model import Model
from demonet.domain.petri import PetriNet, PlanningError
from demonet.domain.planning import plan_goal
from .base import Options, StageRunner

log = logging.getLogger("demonet.stage")

NET_PATIENCE = 2.0  # s: the learner's answer to "which net" (0.5 s was missed on a loaded machine: no net, no plan)
FIRST_NET_PATIENCE = 10.0  # s: the same while the planner has no net at all (a learner busy saving, on a loaded
# machine, answered after 2 s: with no net to fall back on, the plan was refused)


class PlannerOptions(Options):
    """The planner host's limits, whatever a request asks (a request's budget is capped by them, never raised:
    :func:`capped`): ``cap_seconds``, ``cap_states``, ``cap_plans``; a marking with more than ``max_tokens``
    tokens in a place is refused; ``workers`` threads plan, and beyond ``max_pending`` waiting requests one is
    answered "busy" at once. ``demonet plan`` (the local command) keeps to the same defaults."""

    cap_seconds: Annotated[float, msgspec.Meta(ge=0)] = 30.0
    cap_states: Annotated[int, msgspec.Meta(ge=1)] = 2_000_000
    cap_plans: Annotated[int, msgspec.Meta(ge=1)] = 64
    max_tokens: Annotated[int, msgspec.Meta(ge=0)] = 1000
    workers: Annotated[int, msgspec.Meta(ge=1)] = 2
    max_pending: Annotated[int, msgspec.Meta(ge=0)] = 16

    @property
    def caps(self) -> Budget:
        """The most any request gets."""
        return Budget(max_states=self.cap_states, max_seconds=self.cap_seconds, max_plans=self.cap_plans)


LIMITS = PlannerOptions()  # a planner's limits by default, stage or command
CAP_STATES, CAP_SECONDS, CAP_PLANS, MAX_TOKENS = LIMITS.cap_states, LIMITS.cap_seconds, LIMITS.cap_plans, \
    LIMITS.max_tokens


def capped(asked: Any, caps: Any) -> Any:
    """The budget a request gets: what it asks, within the host's ``caps`` (a :class:`~demonet.Budget` each):
    never more than the host allows, whatever it asks."""
    return Budget(max_states=max(1, min(asked.max_states, caps.max_states)),
                  max_seconds=max(0.0, min(asked.max_seconds, caps.max_seconds)),
                  max_plans=max(1, min(asked.max_plans, caps.max_plans)))


def marking_problem(name: str, marking: dict[str, int], max_tokens: int = MAX_TOKENS) -> str:
    """Why a marking is refused before planning ("" when it is not): a place with more than ``max_tokens``."""
    bad = {p: n for p, n in marking.items() if not 0 <= n <= max_tokens}
    if not bad:
        return ""
    shown = dict(list(bad.items())[:3])
    return f"refused: the {name} marking has {shown}; this host plans with 0 to {max_tokens} tokens a place"


class PlannerRunner(StageRunner):
    """Answers plan queries with the learner's latest net, asked for at each query (the learner answers
    on the net key; a net merely published there by anyone is not taken). Without an answer it plans
    with the last net it had, or the one it was started with (``--model``).

    Limits are the host's, whatever a request asks: each budget is capped (``caps``: seconds, states, plans),
    a marking with more than ``max_tokens`` tokens in a place is refused, and plans are made by ``workers``
    threads so that a long search does not hold up the next request; at most ``max_pending`` wait, and a
    request beyond that is answered at once, ``ok=false``, "busy"."""

    stage = "planner"

    Options = PlannerOptions

    def __init__(self, bus: Bus, obj: Any, *, net: Any = None, planner_name: str = "", **kw: Any):
        """``net``: the net it plans with until a learner answers (``--model``'s); ``planner_name``: the
        implementation it runs (a request for another is refused)."""
        super().__init__(bus, obj, **kw)
        self.net = net
        self.planner_name = planner_name
        self.caps = self.options.caps
        self.max_tokens = self.options.max_tokens
        self.max_pending = self.options.max_pending
        self._pool = ThreadPoolExecutor(max_workers=self.options.workers, thread_name_prefix="demonet-plan")
        self._pending = 0
        self._net_lock = threading.Lock()
        self._count_lock = threading.Lock()

    @classmethod
    def wiring(cls, *, impl: str, model: str | None, options: Any, stages: Any) -> dict[str, Any]:
        """``--option cap_seconds=S cap_states=N cap_plans=N max_tokens=N workers=N max_pending=N``
        (:class:`PlannerOptions`); the net of ``--model`` until the learner publishes a newer one."""
        out: dict[str, Any] = {"planner_name": impl}
        if model and Model.exists(model):
            out["net"] = Model.load(model).net
        return out

    def wire(self) -> None:
        self.plans = self.pubs["plans"]
        self.learner_lease = self.bus.watch_lease("learner")  # whose net it takes: watched, not asked each plan

    def stop(self) -> None:
        super().stop()
        self._pool.shutdown(wait=False, cancel_futures=True)

    def handle_query(self, query: zenoh.Query) -> None:
        """The runner's thread: decode and check the request, then hand it to a worker (or say busy)."""
        if query.payload is None:
            raise m.MalformedMessage("a plan query needs a PlanRequest payload")
        req = m.decode(m.PlanRequest, query.payload.to_bytes())
        for name, marking in (("initial", req.initial_marking), ("final", req.final_marking)):
            problem = marking_problem(name, marking, self.max_tokens)
            if problem:
                reply(query, m.PlanReply(ok=False, planner=self.planner_name, initial_marking=req.initial_marking,
                                         final_marking=req.final_marking, goal=req.goal, error=problem))
                return
        with self._count_lock:
            busy = self._pending >= self.max_pending
            if not busy:
                self._pending += 1
        if busy:
            reply(query, m.PlanReply(ok=False, planner=self.planner_name, initial_marking=req.initial_marking,
                                     final_marking=req.final_marking, goal=req.goal,
                                     error=f"busy: {self.max_pending} plan requests are waiting; ask again later"))
            return
        self._pool.submit(self._answer, query, req)

    def _answer(self, query: zenoh.Query, req: m.PlanRequest) -> None:
        try:
            answer = self._plan(req)
            self.notify("demonet_plan_ready", reply=answer)
            reply(query, answer)
            self.plans.put(answer)  # for watchers (view, record): every plan this host made
        except Exception as exc:  # a plugin that raised: an error reply, as on the runner's thread
            self.errors += 1
            self.last_problem = f"{type(exc).__name__}: {exc}"
            log.exception("%s: error planning", self.alive_name)
            reply_error(query, self.last_problem)
        finally:
            with self._count_lock:
                self._pending -= 1

    def _plan(self, req: m.PlanRequest) -> m.PlanReply:
        with self._net_lock:
            self._fetch_net()
            net = self.net
        if net is None:
            return m.PlanReply(ok=False, error="the planner has no net yet (no learner answered)")
        if req.planner and self.planner_name and req.planner != self.planner_name:
            return m.PlanReply(ok=False, planner=self.planner_name, initial_marking=req.initial_marking,
                               final_marking=req.final_marking, goal=req.goal,
                               error=f"this planner host runs {self.planner_name!r}, not {req.planner!r}")
        budget = capped(Budget(max_states=req.max_states, max_seconds=req.max_seconds, max_plans=req.max_plans),
                        self.caps)
        try:  # the request's goal (exact or at-least) as the planner takes it, or refused (plan_goal)
            return plan_goal(self.obj, net, req.initial_marking, req.final_marking, budget, req.goal,
                             self.planner_name)
        except PlanningError as exc:
            return m.PlanReply(ok=False, error=str(exc), planner=self.planner_name,
                               initial_marking=req.initial_marking, final_marking=req.final_marking, goal=req.goal)

    def _fetch_net(self) -> None:
        patience = NET_PATIENCE if self.net is not None else FIRST_NET_PATIENCE
        # the watch has the cell's lease tokens from its start: a wait only while the planner has no net at all
        learner = self.learner_lease.holder(timeout=0.0 if self.net is not None else NET_PATIENCE)
        if not learner:
            return  # no learner holds the cell's lease: the net it has (nobody else's is taken)
        # only the learner's answer, whatever else answers on `net` (and so never a revision above the learner's)
        nets = self.ask("net", m.NetMsg, timeout=patience, accept=lambda zid: zid == learner)
        for msg in sorted(nets, key=lambda n: -n.revision):
            try:
                self.net = PetriNet.from_message(msg)
                return
            except ValueError as exc:  # an inconsistent net: keep the one we have
                log.warning("planner: ignored a net that does not check: %s", exc)

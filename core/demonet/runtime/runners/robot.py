"""The robot stage's runner: execute queries answered through the core's executor, journaled and resumed."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated, Any

import msgspec
import zenoh

from demonet.contract import messages as m
from demonet.contract.interfaces import World, capability
from demonet.runtime.bus import Bus, reply
from demonet.runtime.executor import Executor
from demonet.runtime.journal import ExecutionJournal, Replan, ReplanFailed, Request, Run, Step
from demonet.domain.model import Model
from demonet.domain.modelio import bad_id, check_id
from .base import Options, StageRunner

log = logging.getLogger("demonet.stage")


class RobotOptions(Options):
    """``planner``: the planner implementation it re-plans with ("": the plugin manager's re-planner);
    ``max_replans``: how many times a run may re-plan; ``initial``: a picture a simulated robot (one that
    declares :class:`~demonet.contract.interfaces.World`) sets its blocks up as, before the stage shows in
    the cell, and ``final`` the goal picture its ground truth is judged against (default: ``initial``) — a
    simulator standing in a cell for a real robot, which finds its blocks where they are."""

    planner: str = ""
    max_replans: Annotated[int, msgspec.Meta(ge=0)] = 3
    initial: str = ""
    final: str = ""


def step_line(entry: Any) -> str:
    """One line of an :class:`~demonet.contract.messages.ExecuteReply`'s ``steps`` for a journal entry."""
    if isinstance(entry, Replan):
        return f"re-plan: {' '.join(entry.plan)}"
    if isinstance(entry, ReplanFailed):
        return f"re-plan: {entry.error}"
    return f"{entry.transition}: {'done' if entry.ok else 'failed'}: {entry.message}"


class RobotRunner(StageRunner):
    """Answers execute queries through the core's executor (:mod:`demonet.runtime.executor`): each step with the
    robot object, looking after each (when the robot can see), re-planning with ``planner`` from what is
    seen. It executes only the model it was started with (``net``, from ``model_dir``)."""

    stage = "robot"

    Options = RobotOptions

    def __init__(self, bus: Bus, obj: Any, *, net: Any = None, model_dir: str | None = None, planner: Any = None,
                 **kw: Any):
        """``net``: the model it executes (``model_dir``'s); ``planner``: the planner object it re-plans with
        (None: it does not)."""
        super().__init__(bus, obj, **kw)
        self.net = net
        self.model_dir = Path(model_dir).resolve() if model_dir else None
        self.planner = planner
        self.max_replans = self.options.max_replans
        self._journal_file: ExecutionJournal | None = None  # opened at the first request with an id

    @classmethod
    def wiring(cls, *, impl: str, model: str | None, options: Any, stages: Any) -> dict[str, Any]:
        if not model:
            return {}
        out: dict[str, Any] = {"model_dir": model,
                               "planner": stages.create("planner", options.planner or stages.replanner(),
                                                        {"model_dir": model})}
        if Model.exists(model):
            out["net"] = Model.load(model).net  # without one it answers every request "no model"
        return out

    @property
    def holds_lease(self) -> bool:
        return True  # one robot per cell, a thread of a test too: a second robot stage refuses to start

    def wire(self) -> None:
        self.steps = self.pubs["steps"]
        if self.options.final and not self.options.initial:
            raise ValueError("option final: the goal picture needs the start picture too (option initial)")
        if self.options.initial:
            world = capability(self.obj, World)
            if world is None:
                raise ValueError(f"option initial: the robot {type(self.obj).__name__} declares no World (only a "
                                 "simulated robot sets its blocks up from a picture; a real one finds them where "
                                 "they are)")
            world.set_up(self.options.initial, self.options.final or self.options.initial)
            log.info("%s: the world set up as %s", self.alive_name, self.options.initial)

    def truth(self) -> tuple[bool, dict[str, Any]] | None:
        """A simulated robot's ground truth against its ``final`` picture (None for a robot with no World)."""
        world = capability(self.obj, World)
        return world.truth() if world is not None and self.options.initial else None

    def _on_event(self, event: m.StepEvent) -> None:
        self.steps.put(event)  # for watchers (view, record): each step as it is done
        self.notify("demonet_step_done", event=event)

    def handle_query(self, query: zenoh.Query) -> None:
        if query.payload is None:
            raise m.MalformedMessage("an execute query needs an ExecuteRequest payload")
        req = m.decode(m.ExecuteRequest, query.payload.to_bytes())
        for what, value in [("request id", req.id)] * bool(req.id) + [("transition", t) for t in req.plan] + \
                [("place", p) for p in [*req.initial, *req.goal]]:
            if bad_id(value):
                try:
                    check_id(value, what)
                except ValueError as exc:
                    reply(query, m.ExecuteReply(ok=False, error=f"refused: {exc}"))
                    return
        if req.model_dir and (self.model_dir is None or Path(req.model_dir).resolve() != self.model_dir):
            reply(query, m.ExecuteReply(ok=False, error=f"refused: this robot executes only its own model "
                                                        f"({self.model_dir or 'none'}), not {req.model_dir}"))
            return
        if self.lease_lost:
            reply(query, m.ExecuteReply(ok=False, error=f"refused: {self.lease_lost}"))
            return
        if self.net is None:
            reply(query, m.ExecuteReply(ok=False, error="the robot stage has no model (start it with --model)"))
            return
        reply(query, self.execute(req))

    JOURNAL = "executions.jsonl"
    MAX_ID = 200

    def execute(self, req: m.ExecuteRequest) -> m.ExecuteReply:
        """Run one request through the executor; one with an ``id`` is journaled (:mod:`demonet.runtime.journal`) and
        resumed, or answered again, when the same id comes back."""
        history: Run | None = None
        journal = None
        if req.id:
            if len(req.id) > self.MAX_ID:
                return m.ExecuteReply(ok=False, error=f"refused: a request id is at most {self.MAX_ID} characters")
            journal = self._journal()
            run = journal.get(req.id)
            if run is not None:
                if run.request.plan != list(req.plan):
                    return m.ExecuteReply(ok=False, error=f"refused: request id {req.id} was used for another plan "
                                                          f"({' '.join(run.request.plan)})")
                if run.reply is not None:
                    log.info("%s: request %s was answered before: the same answer again", self.alive_name, req.id)
                    return run.reply
                history = run
                log.info("%s: resuming request %s after %d step(s)", self.alive_name, req.id,
                         sum(1 for e in run.entries if isinstance(e, Step)))
            else:
                journal.write(req.id, Request(plan=list(req.plan), goal=dict(req.goal), initial=dict(req.initial),
                                             goal_mode=req.goal_mode))
        ex = Executor(self.obj, self.net, self.planner, model_dir=str(self.model_dir or ""),
                      max_replans=self.max_replans, name=self.alive_name, on_event=self._on_event,
                      step_ids=req.id, journal=(lambda record: journal.write(req.id, record)) if journal else None,
                      halt=lambda: self.lease_lost)  # another robot holds the cell: not one more step
        res = ex.run(list(req.plan), goal=dict(req.goal) or None, initial=dict(req.initial) or None,
                     history=history, goal_mode=req.goal_mode)
        out = m.ExecuteReply(ok=res.success, error="" if res.success else (res.problem or
                             "the goal marking was not reached"), steps_done=res.steps_done,
                             final_marking=res.final_marking, replans=res.replans,
                             steps=[step_line(s) for s in res.steps])
        if journal is not None:
            journal.write(req.id, out)
        try:
            truth = self.truth()
        except Exception as exc:  # noqa: BLE001 - the answer stands; the truth is only logged
            log.warning("%s: no ground truth (%s: %s)", self.alive_name, type(exc).__name__, exc)
            truth = None
        if truth is not None:
            log.info("%s: ground truth against %s: %s", self.alive_name, self.options.final or self.options.initial,
                     "every block where it is to be" if truth[0] else f"not so: {truth[1]}")
        return out

    def _journal(self) -> ExecutionJournal:
        if self._journal_file is None:
            if self.model_dir is None:
                raise ValueError("a request with an id is journaled in the robot's model folder, and it has none")
            self._journal_file = ExecutionJournal(self.model_dir / self.JOURNAL)
        return self._journal_file

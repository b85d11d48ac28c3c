"""The core's executor: the closed loop every robot runs through.

Fire a step with the robot, look (the robot's own observation of the marking, when it
has one), compare with the marking the net expects, and when they differ plan again
from what is seen, within ``max_replans``. A robot plugin implements the small
:class:`demonet.contract.interfaces.Robot` protocol: ``execute_step`` (and, if it can see,
``observe``); the loop, the bookkeeping and the re-planning are here, the same for
the simulator, the hardware stub and any third-party robot. The robot stage
(``demonet run robot``) answers execute requests on the bus with it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Callable

from demonet.contract import messages as m
from demonet.contract.interfaces import Budget, ChecksReach, OutsideNet, PlanStep, StepResult, capability
from demonet.domain.planning import check_goal, holds, plan_goal
from .journal import Entry, Record, Replan, ReplanFailed, Run, Start, Step

log = logging.getLogger("demonet.executor")


@dataclass
class ExecutionResult:
    steps: list[Entry] = field(default_factory=list)  # each step and re-plan (demonet.runtime.journal's entries)
    replans: int = 0
    initial_marking: dict[str, int] = field(default_factory=dict)
    final_marking: dict[str, int] = field(default_factory=dict)
    goal: dict[str, int] = field(default_factory=dict)
    goal_mode: str = "exact"  # how ``goal`` is met: "exact" or "at-least" (demonet.domain.planning.GOALS)
    success: bool = False
    problem: str = ""
    observed: bool = True  # False: the robot cannot see; markings after a step are what the net expects
    outside: OutsideNet | None = None  # the run ended on a look that was no marking of the net (robot.observe)

    @property
    def steps_done(self) -> int:
        return sum(1 for s in self.steps if isinstance(s, Step) and s.ok)

    def to_json(self) -> dict[str, Any]:
        return {"steps": [s.as_dict() for s in self.steps], "replans": self.replans,  # result.json's, as before
                "initial_marking": self.initial_marking, "final_marking_seen": self.final_marking, "goal": self.goal,
                "goal_mode": self.goal_mode, "success": self.success, "problem": self.problem,
                "observed": self.observed}


class Executor:
    """Runs a plan on ``robot`` with ``net``; ``planner`` (a Planner object, or None: no re-planning)."""

    def __init__(self, robot: Any, net: Any, planner: Any = None, *, model_dir: str = "", max_replans: int = 3,
                 budget: Budget | None = None, name: str = "robot", on_event: Callable[[Any], None] | None = None,
                 step_ids: str = "", journal: Callable[[Record], None] | None = None,
                 halt: Callable[[], str] | None = None):
        """``on_event``: called with a :class:`~demonet.contract.messages.StepEvent` for every step, re-plan and the end
        (the robot stage publishes them on ``robot/steps``; one that raises is logged, the run goes on).
        ``step_ids``: when given, the n-th step attempt of the run goes to the robot with ``PlanStep.id``
        ``"<step_ids>/<n>"`` (an idempotency key: a run resumed after a crash sends its in-flight step again
        under the same id). ``journal``: called with the run's :class:`~demonet.runtime.journal.Start` once the run
        knows it and with each entry (:class:`~demonet.runtime.journal.Step`, :class:`~demonet.runtime.journal.Replan`,
        :class:`~demonet.runtime.journal.ReplanFailed`) before the watcher hears of it (the robot stage writes them
        down; :meth:`run`'s ``history`` takes them back). ``halt``: asked before every step; a reason it gives
        ends the run there, that step not sent (the robot stage's: it lost the cell's robot lease)."""
        self.robot, self.net, self.planner = robot, net, planner
        self.halt = halt
        self.on_event = on_event
        self.step_ids = step_ids
        self.journal = journal
        self._attempts = 0
        self.model_dir = model_dir
        self.max_replans = max_replans
        self.budget = budget or Budget(max_seconds=10)
        self.name = name
        self.can_see = callable(getattr(robot, "observe", None))  # every Robot has it (None: cannot look); a
        # bare object without one, handed in directly, is blind

    def observe(self, out: ExecutionResult | None = None) -> dict[str, int] | None:
        """The marking the robot sees now (None when it cannot see); a look that is no marking of the net
        (:class:`OutsideNet`) is kept in ``out.outside`` and raised."""
        if not self.can_see:
            return None
        try:
            seen = self.robot.observe()
        except OutsideNet as exc:
            if out is not None:
                out.outside = exc
            raise
        if seen is None and out is not None:  # it cannot look (now): the net's expectation stands in
            out.observed = False
        if seen is not None and not isinstance(seen, dict):
            raise TypeError(f"{self.name}.observe() returned {type(seen).__name__}, not a marking (dict)")
        return seen

    def _event(self, out: ExecutionResult, entry: Entry | None = None, **done: Any) -> None:
        if self.on_event is None:
            return
        if isinstance(entry, Replan):
            ev = m.StepEvent(robot=self.name, index=len(out.steps), ok=True, replan=list(entry.plan),
                             marking_seen=dict(entry.seen))
        elif isinstance(entry, ReplanFailed):
            ev = m.StepEvent(robot=self.name, index=len(out.steps), ok=False, message=entry.error,
                             marking_seen=dict(entry.seen))
        elif isinstance(entry, Step):
            ev = m.StepEvent(robot=self.name, index=len(out.steps), transition=entry.transition, ok=entry.ok,
                             message=entry.message, marking_seen=dict(entry.marking_seen or {}),
                             marking_expected=dict(entry.marking_expected or {}))
        else:
            ev = m.StepEvent(robot=self.name, index=len(out.steps), done=True, ok=out.success, message=out.problem,
                             marking_seen=dict(out.final_marking), marking_expected=dict(out.goal))
        try:
            self.on_event(ev)
        except Exception as exc:  # noqa: BLE001 - a watcher must not stop the robot
            log.error("%s: the step watcher raised %s: %s", self.name, type(exc).__name__, exc)

    def _write(self, record: Record) -> None:
        if self.journal is not None:
            self.journal(record)  # a journal that cannot write stops the run: nothing unrecorded is done

    def _add(self, out: ExecutionResult, entry: Entry) -> None:
        out.steps.append(entry)
        self._write(entry)
        self._event(out, entry)

    def step(self, tid: str) -> StepResult:
        t = self.net.transitions[tid]
        sid = f"{self.step_ids}/{self._attempts}/{tid}" if self.step_ids else ""
        self._attempts += 1
        res = self.robot.execute_step(PlanStep(tid, dict(t.inputs), dict(t.outputs), t.kind, self.model_dir,
                                               id=sid))
        if not isinstance(res, StepResult):
            raise TypeError(f"{self.name}.execute_step() returned {type(res).__name__}, not a StepResult")
        return res

    def run(self, plan: list[str], goal: dict[str, int] | None = None, initial: dict[str, int] | None = None,
            history: Run | None = None, goal_mode: str = "exact") -> ExecutionResult:
        """Carry ``plan`` out; ``goal`` defaults to where the plan leads from the start (``initial``, or
        what the robot sees, or the net's initial marking). ``goal_mode``: how the goal is met
        (:data:`demonet.domain.planning.GOALS`): ``exact``, the whole marking; ``at-least``, the places it names
        hold at least those tokens, the others free — every re-plan asks the planner for the same, and the run
        succeeds when the marking seen at the end holds the goal so. ``history``: what the journal holds of an
        earlier run of the same plan that stopped part-way (its :class:`~demonet.runtime.journal.Run`: start and
        entries), the run goes on from there — its steps are not done again, the step in flight when it stopped
        is sent again under its id, and it re-plans first if what is left no longer leads to the goal."""
        out = self._run(plan, goal, initial, history, check_goal(goal_mode))
        self._event(out)
        return out

    def _resume(self, out: ExecutionResult, plan: list[str], history: Run) -> tuple[list[str], dict, str, set[str]]:
        """Take an earlier run's record back, as the loop had it: (what was left to do, the marking it was at,
        what came next: "step" — the step in flight, todo[0], sent again under its attempt's key;
        "replan" — the last step's marking was not the one expected and the re-plan was not written down;
        "end" — the run had ended, only its answer was lost; and the steps refused from that marking)."""
        start = history.start
        assert start is not None
        out.initial_marking, out.goal, out.goal_mode = dict(start.initial), dict(start.goal), start.mode
        todo, expected, state = list(plan), dict(start.initial), "step"
        refused: set[str] = set()
        for e in history.entries:
            out.steps.append(e)
            if isinstance(e, ReplanFailed):  # no plan from there: the run ended
                out.replans += 1
                out.problem = f"no plan from {e.seen or expected}: {e.error}"
                return todo, expected, "end", refused
            if isinstance(e, Replan):
                todo, out.replans, state = list(e.plan), out.replans + 1, "step"
                if e.seen and e.seen != expected:  # planned from what was seen on resuming
                    expected, refused = dict(e.seen), set()
                continue
            if todo:
                todo.pop(0)
            if e.marking_seen is None:  # not enabled (never sent), or sent and then not seen: the run ended
                if e.marking_expected is not None:
                    self._attempts += 1
                out.problem = e.message or "the run ended here before the restart"
                return todo, expected, "end", refused
            self._attempts += 1
            state = "replan" if e.marking_seen != e.marking_expected else "step"
            if not e.ok and e.marking_seen == expected:  # as the loop keeps them
                refused.add(e.transition)
            elif e.marking_seen != expected:
                refused = set()
            expected = dict(e.marking_seen)
        return todo, expected, state, refused

    def choose(self, reply: Any, start: dict[str, int],
               refused: set[str] | frozenset[str] = frozenset()) -> list[str]:
        """Of the planner's plans (``reply.plan``, then ``reply.shortest_plans``), the one to carry out from
        ``start``: one that does not begin with a step in ``refused`` (steps that just left the world as it
        was: the same first step would meet the same obstacle), then one that never puts two blocks on one
        table spot (the net's domain says which marking is so crowded, :meth:`demonet.domain.petri.PetriNet.crowded`: a
        marking may hold two tokens there, the table may not — such a plan leans on an order the robot may
        refuse), then the planner's own."""
        plans = [list(reply.plan)] + [list(p) for p in (getattr(reply, "shortest_plans", None) or [])
                                      if list(p) and list(p) != list(reply.plan)]

        def crowded(plan: list[str]) -> bool:
            marking = dict(start)
            for tid in plan:
                try:
                    marking = self.net.fire(marking, tid)
                except Exception:  # noqa: BLE001 - a plan the planner found fires; be safe anyway
                    return True
                if self.net.crowded(marking):
                    return True
            return False

        return min(plans, key=lambda p: (bool(p) and p[0] in refused, crowded(p)))

    def _replan(self, out: ExecutionResult, seen: dict[str, int], goal: dict[str, int], why: str,
                refused: set[str] | frozenset[str] = frozenset()) -> list[str] | None:
        """A new plan from ``seen`` (written down as an entry), or None with ``out.problem`` set. ``refused``:
        the steps that failed from ``seen`` leaving it as it was (see :meth:`choose`)."""
        if self.planner is None or out.replans >= self.max_replans:
            out.problem = why
            return None
        out.replans += 1
        try:
            reply = plan_goal(self.planner, self.net, seen, goal, self.budget, out.goal_mode, self.name)
        except Exception as exc:  # noqa: BLE001 - PlanningError: nothing to do from here
            self._add(out, ReplanFailed(str(exc), dict(seen)))
            out.problem = f"no plan from {seen}: {exc}"
            return None
        todo = self.choose(reply, seen, refused)
        self._add(out, Replan(list(todo), dict(seen)))
        log.info("%s: re-planned from %s: %s", self.name, seen, " ".join(todo) or "(nothing to do)")
        return todo

    def _run(self, plan: list[str], goal: dict[str, int] | None, initial: dict[str, int] | None,
             history: Run | None, goal_mode: str = "exact") -> ExecutionResult:
        out = ExecutionResult(observed=self.can_see, goal_mode=goal_mode)
        unknown = [t for t in plan if t not in self.net.transitions]
        if unknown:
            out.problem = f"refused: transition(s) {', '.join(unknown)} not in the model"
            return out
        if history is not None and history.start is not None:
            return self._resumed(out, plan, history)
        try:
            expected = self.observe(out)
        except Exception as exc:  # noqa: BLE001 - what the robot cannot see is a result
            out.problem = f"before the first step: {exc}"
            return out
        if expected is None:
            expected = dict(initial) if initial else dict(self.net.initial_marking)
        out.initial_marking = dict(expected)
        try:
            goal = dict(goal) if goal else self.net.run(expected, plan)
        except Exception as exc:  # noqa: BLE001 - a plan that does not fire from here
            out.problem = f"the plan does not fire from {expected}: {exc}"
            return out
        out.goal = goal
        self._write(Start(initial=dict(expected), goal=dict(goal), mode=goal_mode))
        return self._loop(out, list(plan), expected, goal)

    def _resumed(self, out: ExecutionResult, plan: list[str], history: Run) -> ExecutionResult:
        todo, expected, state, refused = self._resume(out, plan, history)
        goal = out.goal
        if state == "end":
            return self._finish(out, todo, expected, goal)
        try:
            seen = self.observe(out)
        except Exception as exc:  # noqa: BLE001 - outside the net: the result says so
            out.problem = f"on resuming: {exc}"
            return self._finish(out, todo, expected, goal)
        if state == "replan":  # the last step did not give what the net expected; its re-plan was lost
            last = out.steps[-1]
            assert isinstance(last, Step)
            again = self._replan(out, seen if seen is not None else expected, goal,
                                 f"after {last.transition} the robot sees {last.marking_seen}, not "
                                 f"{last.marking_expected}",
                                 refused=frozenset(refused) if seen is None or seen == expected else frozenset())
            if again is None:
                return self._finish(out, todo, expected, goal)
            return self._loop(out, again, seen if seen is not None else expected, goal,
                              refused if seen is None or seen == expected else set())
        if seen is not None and seen != expected:  # a robot that sees: the step in flight was done, or more
            want = None
            if todo:
                try:
                    want = self.net.fire(expected, todo[0])
                except Exception:  # noqa: BLE001
                    want = None
            self._attempts += 1  # that attempt's key is spent, whatever happened to it
            if want is not None and seen == want:
                tid = todo.pop(0)
                self._add(out, Step(tid, True, "carried out before the restart", marking_seen=seen,
                                    marking_expected=want))
            else:
                again = self._replan(out, seen, goal, f"on resuming the robot sees {seen}, not {expected}")
                if again is None:
                    return self._finish(out, todo, seen, goal)
                todo = again
            expected, refused = seen, set()
        return self._loop(out, todo, expected, goal, refused)

    def unreachable(self, plan: list[str]) -> str:
        """Why the robot cannot carry ``plan`` out from where it stands ("" when it can, or cannot tell: a robot
        that does not declare :class:`~demonet.contract.interfaces.ChecksReach`)."""
        robot = capability(self.robot, ChecksReach)
        if robot is None or not plan:
            return ""
        steps = [PlanStep(tid, dict(self.net.transitions[tid].inputs), dict(self.net.transitions[tid].outputs),
                          self.net.transitions[tid].kind, self.model_dir) for tid in plan]
        try:
            return str(robot.check_plan(steps) or "")
        except Exception as exc:  # noqa: BLE001 - the check is a robot's foresight: each step checks itself too
            log.warning("%s: the plan's reach check failed (%s: %s); each step is checked when it comes", self.name,
                        type(exc).__name__, exc)
            return ""

    def _loop(self, out: ExecutionResult, todo: list[str], expected: dict[str, int],
              goal: dict[str, int], refused: set[str] | None = None) -> ExecutionResult:
        refused = set(refused or ())  # steps that failed from ``expected`` and left it as it was
        why = self.unreachable(todo)  # the whole plan, before the arm stirs
        if why:
            out.problem = f"refused before moving: {why}"
            return self._finish(out, todo, expected, goal)
        while todo:
            tid = todo.pop(0)
            try:
                want = self.net.fire(expected, tid)
            except Exception as exc:  # noqa: BLE001
                self._add(out, Step(tid, False, f"not enabled in {expected}: {exc}"))
                break
            why = self.halt() if self.halt is not None else ""
            if why:
                todo.insert(0, tid)
                out.problem = f"stopped before {tid}: {why}"
                break
            res = self.step(tid)
            seen = res.observed_marking
            if seen is None:
                try:
                    seen = self.observe(out)
                except Exception as exc:  # noqa: BLE001 - a state outside the net
                    self._add(out, Step(tid, bool(res.ok), str(res.message or ""), marking_expected=want))
                    out.problem = str(exc)
                    break
            if seen is None:  # a robot that cannot see: the net's expectation if the step was done,
                seen = want if res.ok else expected  # else nothing changed (re-planning tries another order
                # first, when the planner has one, else the same step again)
            self._add(out, Step(tid, bool(res.ok), str(res.message or ""), marking_seen=seen,
                                marking_expected=want))
            if not res.ok and seen == expected:
                refused.add(tid)
            elif seen != expected:
                refused = set()
            if seen != want:
                again = self._replan(out, seen, goal, f"after {tid} the robot sees {seen}, not {want}"
                                     if res.ok else f"{tid} failed: {res.message}", refused=frozenset(refused))
                if again is None:
                    break
                todo = again
                why = self.unreachable(todo)  # a new plan is checked as the first one was
                if why:
                    out.problem = f"the new plan refused before moving on: {why}"
                    expected = seen
                    break
            expected = seen
        return self._finish(out, todo, expected, goal)

    def _finish(self, out: ExecutionResult, todo: list[str], expected: dict[str, int],
                goal: dict[str, int]) -> ExecutionResult:
        try:
            final = self.observe(out)
        except Exception as exc:  # noqa: BLE001
            final, out.problem = {}, out.problem or str(exc)
        out.final_marking = final if final is not None else expected
        met = holds(out.final_marking, goal, out.goal_mode)
        out.success = met and not todo and not (out.problem and not met)
        return out

"""demonet-planner-cost: the quickest plan, with the demonstrated motions' durations as costs."""

from __future__ import annotations

import heapq
from typing import Any

from demonet import Budget, Implementation, PetriNet, hookimpl
from demonet.contract.interfaces import PartialGoals
from demonet import messages as m
from demonet.model import Model
from demonet.planning import Clock, NotSafe, SafeTask, goal_test, make_reply, prepare, safe_astar, unreachable


class CostPlanner:
    def __init__(self, options: dict[str, Any]):
        self.costs = dict(options.get("costs") or {})
        if not self.costs and options.get("model_dir") and Model.exists(options["model_dir"]):
            self.costs = Model.load(options["model_dir"]).durations()  # the demonstrated motions' medians
        self.default = float(options.get("default_cost", 1.0))

    def plan(self, net: PetriNet, initial: dict[str, int], final: dict[str, int], budget: Budget,
             goal: str = "exact") -> m.PlanReply:
        """The quickest plan to ``final`` (``goal``: "exact", or "at-least" — the places it names hold at least
        those tokens, the others are free)."""
        cn, start, goal_vec = prepare(net, initial, final, goal)
        clock = Clock(budget, "cost")
        cost = [float(self.costs.get(t, self.default)) for t in cn.transition_ids]
        try:  # a grounded scene's net: demonet's bit-set A* with its admissible heuristic, scaled by cost
            task = SafeTask(cn, start, goal_vec, goal)
            if task.heuristic is not None and min(cost, default=0.0) >= 0:
                seq = safe_astar(task, clock, cost)
                if seq is None:
                    raise unreachable("cost", clock.states, goal)
                plan = [cn.transition_ids[k] for k in seq]
                return make_reply("cost", net, initial, final, [plan], False, clock)
        except NotSafe:
            clock = Clock(budget, "cost")
        is_goal = goal_test(goal_vec, goal)
        best = {start: 0.0}
        came: dict[tuple, tuple | None] = {start: None}
        heap = [(0.0, 0, start)]
        n = 1
        reached = None
        while heap:
            c, _, vec = heapq.heappop(heap)
            if c > best[vec]:
                continue
            if is_goal(vec):
                reached = vec
                break
            clock.tick()
            for k in cn.enabled(vec):
                nxt = cn.fire(vec, k)
                nc = c + cost[k]
                if nc < best.get(nxt, float("inf")):
                    best[nxt] = nc
                    came[nxt] = (vec, k)
                    heapq.heappush(heap, (nc, n, nxt))
                    n += 1
        if reached is None:
            raise unreachable("cost", clock.states, goal)
        plan, cur = [], reached
        while came[cur] is not None:
            cur, k = came[cur]
            plan.append(cn.transition_ids[k])
        plan.reverse()
        return make_reply("cost", net, initial, final, [plan], False, clock)


@hookimpl
def demonet_planner_implementations() -> list[Implementation]:
    return [Implementation("cost", CostPlanner, "the quickest plan: demonstrated motion durations as costs",
                           provides=(PartialGoals,))]

"""The three planners over the reachability of a P/T net: dfs-tree (the paper), bfs, astar.

* ``dfs-tree`` — the paper's section IV verbatim: the whole reachability tree from
  the initial marking (repeated markings linked back to their first node), then a
  depth-first traversal of the entire tree that stores every path to the final
  marking; the first shortest is chosen. It holds every path: n! on n concurrent moves.
* ``bfs`` — breadth-first over the reachability *graph*: exact, every shortest plan.
* ``astar`` — on a net of one token a place at most with token groups (a grounded scene's:
  :class:`demonet.planning.SafeTask`), A* over bit-set markings with the token-group landmark
  heuristic (:func:`demonet.planning.safe_astar`); on any other net, A* with an admissible per-place
  heuristic (from the marking equation: a place ``d`` tokens away from its goal needs at least
  ``d / max change`` firings), and strong stubborn sets (a partial-order reduction that keeps an
  optimal plan): only one interleaving of concurrent moves is searched. Its ``shortest_plans`` are
  the reorderings of the plan it found that swap independent moves.

Each takes ``goal="exact"`` (the final marking is the whole marking) or ``"at-least"`` (the places
it names hold at least those tokens, the others are free; :data:`demonet.planning.GOALS`).
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from typing import Mapping

from demonet import messages as m
from demonet.interfaces import Budget
from demonet.petri import CompiledNet, PetriNet
from demonet.planning import (Clock, NotSafe, SafeTask, Vec, ancestors, check_unbounded, goal_test,
                              linearizations, make_reply, prepare, safe_astar, unreachable)


def _names(cn: CompiledNet, plans: list[list[int]]) -> list[list[str]]:
    return [[cn.transition_ids[k] for k in p] for p in plans]


class DfsTreePlanner:
    name = "dfs-tree"

    def plan(self, net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
             budget: Budget, goal: str = "exact") -> m.PlanReply:
        mode = goal
        cn, start, goal_vec = prepare(net, initial, final, mode)
        is_goal = goal_test(goal_vec, mode)
        clock = Clock(budget, self.name)
        # 1. the reachability tree: node -> marking, parent, and children (transition, node)
        marks: list[Vec] = [start]
        came: dict[Vec, tuple[Vec, int] | None] = {start: None}
        children: list[list[tuple[int, int]]] = [[]]
        first: dict[Vec, int] = {start: 0}
        frontier = deque([0])
        clock.tick()
        while frontier:
            i = frontier.popleft()
            for k in cn.enabled(marks[i]):
                nxt = cn.fire(marks[i], k)
                j = first.get(nxt)
                if j is None:  # a new node
                    check_unbounded(self.name, nxt, sum(nxt), ancestors(marks[i], came))
                    clock.tick()
                    j = len(marks)
                    marks.append(nxt)
                    came[nxt] = (marks[i], k)
                    children.append([])
                    first[nxt] = j
                    frontier.append(j)
                children[i].append((k, j))  # a repeated node links back to the first
        if not any(is_goal(v) for v in marks):
            raise unreachable(self.name, clock.states, mode)
        # 2. depth-first traversal of the whole tree (links followed), every path to the goal stored
        paths: list[list[int]] = []
        on_path = {0}
        trail: list[int] = []
        stack = [iter(children[0])]
        node_stack = [0]
        if is_goal(start):
            paths.append([])
        while stack:
            step = next(stack[-1], None)
            if step is None:
                stack.pop()
                on_path.discard(node_stack.pop())
                if trail:
                    trail.pop()
                continue
            k, j = step
            if j in on_path:
                continue
            clock.tick()
            if is_goal(marks[j]):
                paths.append(trail + [k])
                continue
            trail.append(k)
            on_path.add(j)
            node_stack.append(j)
            stack.append(iter(children[j]))
        shortest = min(len(p) for p in paths)
        best = [p for p in paths if len(p) == shortest]  # DFS order: the first is "the first found"
        truncated = len(best) > budget.max_plans
        return make_reply(self.name, net, initial, final, _names(cn, best[:budget.max_plans]), truncated, clock)


class BfsPlanner:
    name = "bfs"

    def plan(self, net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
             budget: Budget, goal: str = "exact") -> m.PlanReply:
        mode = goal
        cn, start, goal_vec = prepare(net, initial, final, mode)
        is_goal = goal_test(goal_vec, mode)
        clock = Clock(budget, self.name)
        dist = {start: 0}
        came: dict[Vec, tuple[Vec, int] | None] = {start: None}
        preds: dict[Vec, list[tuple[int, Vec]]] = {start: []}
        level = [start]
        clock.tick()
        found = [start] if is_goal(start) else []
        while level and not found:
            nxt_level = []
            for vec in level:
                d = dist[vec]
                for k in cn.enabled(vec):
                    nxt = cn.fire(vec, k)
                    seen = dist.get(nxt)
                    if seen is None:
                        check_unbounded(self.name, nxt, sum(nxt), ancestors(vec, came))
                        clock.tick()
                        dist[nxt] = d + 1
                        came[nxt] = (vec, k)
                        preds[nxt] = [(k, vec)]
                        nxt_level.append(nxt)
                        if is_goal(nxt):
                            found.append(nxt)
                    elif seen == d + 1:
                        preds[nxt].append((k, vec))
            level = nxt_level
        if not found:
            raise unreachable(self.name, clock.states, mode)
        plans, truncated = shortest_from_preds(preds, start, found, budget.max_plans)
        return make_reply(self.name, net, initial, final, _names(cn, plans), truncated, clock)


def shortest_from_preds(preds: dict[Vec, list[tuple[int, Vec]]], start: Vec, goals: list[Vec],
                        limit: int) -> tuple[list[list[int]], bool]:
    """Every shortest plan (lexicographic, up to ``limit``) from the BFS predecessor lists, to any of
    ``goals`` (the markings of the first level that satisfy the goal)."""
    succ: dict[Vec, list[tuple[int, Vec]]] = {}
    ends = set(goals)
    on = set(goals)
    todo = list(goals)
    while todo:
        v = todo.pop()
        for k, u in preds.get(v, []):
            succ.setdefault(u, []).append((k, v))
            if u not in on:
                on.add(u)
                todo.append(u)
    for lst in succ.values():
        lst.sort()
    out: list[list[int]] = []
    trail: list[int] = []

    def rec(v: Vec) -> None:
        if len(out) > limit:
            return
        if v in ends:
            out.append(list(trail))
            return
        for k, w in succ.get(v, []):
            trail.append(k)
            rec(w)
            trail.pop()

    rec(start)
    return out[:limit], len(out) > limit


class AStarPlanner:
    name = "astar"

    def plan(self, net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
             budget: Budget, goal: str = "exact") -> m.PlanReply:
        mode = goal
        cn, start, goal_vec = prepare(net, initial, final, mode)
        clock = Clock(budget, self.name)
        try:  # a net of one token a place at most, with token groups: the bit-set search (planning.SafeTask)
            task = SafeTask(cn, start, goal_vec, mode)
            if task.heuristic is not None:
                clock = Clock(budget, self.name)  # the search's time: the net's token groups are found
                seq = safe_astar(task, clock)
                if seq is None:
                    raise unreachable(self.name, clock.states, mode)
                plans, truncated = linearizations(cn, seq, budget.max_plans)
                return make_reply(self.name, net, initial, final, _names(cn, plans), truncated, clock)
        except NotSafe:
            clock = Clock(budget, self.name)
        return self._general(cn, net, initial, final, start, goal_vec, mode, budget, clock)

    def _general(self, cn: CompiledNet, net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
                 start: Vec, goal: Vec, mode: str, budget: Budget, clock: Clock) -> m.PlanReply:
        is_goal = goal_test(goal, mode)
        exact = mode == "exact"
        P = len(cn.place_ids)
        T = len(cn.transition_ids)
        producers: list[list[int]] = [[] for _ in range(P)]
        consumers: list[list[int]] = [[] for _ in range(P)]  # transitions whose firing lowers the place
        users: list[list[int]] = [[] for _ in range(P)]  # transitions with the place in their preset
        up = [0] * P
        down = [0] * P
        for k in range(T):
            for i, c in cn.delta[k]:
                if c > 0:
                    producers[i].append(k)
                    up[i] = max(up[i], c)
                else:
                    consumers[i].append(k)
                    down[i] = max(down[i], -c)
            for i, _ in cn.pre[k]:
                users[i].append(k)

        def h(vec: Vec) -> float:
            best = 0
            for i in range(P):
                d = goal[i] - vec[i]
                if d > 0:
                    if not up[i]:
                        return math.inf
                    best = max(best, -(-d // up[i]))
                elif d < 0 and exact:
                    if not down[i]:
                        return math.inf
                    best = max(best, -(-(-d) // down[i]))
            return best

        def stubborn(vec: Vec) -> list[int]:
            """Enabled transitions of a strong stubborn set at ``vec`` (vec is not the goal)."""
            # a place off its goal (at-least: one that lacks tokens): a goal path changes it
            i = next(i for i in range(P) if (vec[i] != goal[i] if exact else vec[i] < goal[i]))
            work = list(producers[i] if vec[i] < goal[i] else consumers[i])
            inset = set(work)
            enabled = []
            while work:
                k = work.pop()
                if cn.is_enabled(vec, k):
                    enabled.append(k)
                    more = {k2 for p, _ in cn.pre[k] for k2 in users[p]}
                else:
                    # a necessary enabling set: the producers of one place that lacks tokens
                    lacking = [p for p, w in cn.pre[k] if vec[p] < w]
                    p = min(lacking, key=lambda p: len(producers[p]))
                    more = set(producers[p])
                for k2 in more:
                    if k2 not in inset:
                        inset.add(k2)
                        work.append(k2)
            return sorted(enabled)

        g = {start: 0}
        came: dict[Vec, tuple[Vec, int] | None] = {start: None}
        h0 = h(start)
        if h0 == math.inf:
            raise unreachable(self.name, 1, mode)
        heap = [(h0, 0, 0, start)]
        counter = 1
        closed: set[Vec] = set()
        while heap:
            f, neg_g, _, vec = heapq.heappop(heap)
            if vec in closed:
                continue
            if is_goal(vec):
                goal = vec
                break
            closed.add(vec)
            clock.tick()
            gv = g[vec]
            for k in stubborn(vec):
                nxt = cn.fire(vec, k)
                if nxt in closed:
                    continue
                if gv + 1 < g.get(nxt, math.inf):
                    hn = h(nxt)
                    if hn == math.inf:
                        continue
                    if nxt not in g:
                        check_unbounded(self.name, nxt, sum(nxt), ancestors(vec, came))
                    g[nxt] = gv + 1
                    came[nxt] = (vec, k)
                    heapq.heappush(heap, (gv + 1 + hn, -(gv + 1), counter, nxt))
                    counter += 1
        else:
            if not is_goal(start):
                raise unreachable(self.name, clock.states, mode)
            goal = start
        seq: list[int] = []
        cur = goal
        while came[cur] is not None:
            prev, k = came[cur]  # type: ignore[misc]
            seq.append(k)
            cur = prev
        seq.reverse()
        plans, truncated = linearizations(cn, seq, budget.max_plans)
        return make_reply(self.name, net, initial, final, _names(cn, plans), truncated, clock)

"""What every planner shares: marking checks, budgets, unboundedness, the reply.

Planner plugins import this (the core), never each other. Conventions every
planner follows so that they agree: transitions are tried in id order
(``t1 < t2 < ... < t10``); ``plan`` is the first shortest plan in that order
(the lexicographically least, which is also the first one the paper's
depth-first traversal meets); ``shortest_plans`` are sorted the same way.
"""

from __future__ import annotations

import heapq
import math
import time
from typing import Iterable, Mapping, Sequence, get_args

from demonet.contract import messages as m
from demonet.contract.interfaces import Budget
from .petri import BudgetExceeded, CompiledNet, PetriNet, PlanningError, Unbounded, Unreachable  # noqa: F401

Vec = tuple[int, ...]


class Clock:
    """Counts explored states against a budget; raises BudgetExceeded with what was spent."""

    def __init__(self, budget: Budget, planner: str):
        self.budget = budget
        self.planner = planner
        self.t0 = time.perf_counter()
        self.states = 0

    def tick(self, n: int = 1) -> None:
        self.states += n
        if self.states > self.budget.max_states:
            raise BudgetExceeded(f"{self.planner}: state budget of {self.budget.max_states} markings used up "
                                 f"after {self.seconds:.2f} s; raise --max-states or use the astar planner")
        if self.states & 1023 == 0 and self.seconds > self.budget.max_seconds:
            raise BudgetExceeded(f"{self.planner}: time budget of {self.budget.max_seconds:g} s used up after "
                                 f"{self.states} markings; raise --max-seconds or use the astar planner")

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self.t0


def prepare(net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
            goal: str = "exact") -> tuple[CompiledNet, Vec, Vec]:
    """The compiled net and the two markings as vectors; ``goal`` (:data:`GOALS`) is checked."""
    check_goal(goal)
    if not net.places:
        raise PlanningError("the net is empty: learn a demonstration first")
    cn = net.compiled()
    return cn, net.vector(initial), net.vector(final)


def strictly_covers(a: Vec, b: Vec) -> bool:
    return a != b and all(x >= y for x, y in zip(a, b))


def check_unbounded(planner: str, vec: Vec, total: int, ancestors: Iterable[tuple[Vec, int]]) -> None:
    """Karp-Miller's test on one path: a marking strictly covering an ancestor means the net is unbounded."""
    for anc, anc_total in ancestors:
        if total > anc_total and strictly_covers(vec, anc):
            raise Unbounded(f"{planner}: the net is unbounded from this marking (a firing sequence strictly grows "
                            "the marking), so the search cannot be complete; no plan is given")


def ancestors(vec: Vec, came: Mapping[Vec, tuple[Vec, int] | None]) -> Iterable[tuple[Vec, int]]:
    """``vec`` and the markings it was reached from, back to the start, each with its token total
    (``came`` maps a marking to the (marking, transition) it was first reached by, None at the start)."""
    cur: Vec | None = vec
    while cur is not None:
        yield cur, sum(cur)
        link = came[cur]
        cur = link[0] if link else None


def unreachable(planner: str, explored: int, goal: str = "exact") -> Unreachable:
    what = "the final marking is not" if goal == "exact" else "no marking covering the final marking is"
    hint = "" if goal != "exact" else "; the goal is exact: every place it does not name must be empty " \
        "(--goal at-least asks only for the places it names)"
    return Unreachable(f"{planner}: {what} reachable from the initial marking in this net "
                       f"({explored} markings explored{hint})")


def make_reply(planner: str, net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
               plans: Sequence[Sequence[str]], truncated: bool, clock: Clock) -> m.PlanReply:
    return m.PlanReply(
        ok=True,
        initial_marking={p: int(c) for p, c in initial.items() if c},
        final_marking={p: int(c) for p, c in final.items() if c},
        plan=list(plans[0]) if plans else [],
        shortest_plans=[list(p) for p in plans],
        shortest_plans_truncated=truncated,
        planner=planner,
        states_explored=clock.states,
        seconds=round(clock.seconds, 6),
    )


def linearizations(cn: CompiledNet, plan: Sequence[int], limit: int) -> tuple[list[list[int]], bool]:
    """Every reordering of ``plan`` that swaps only independent transitions (its Mazurkiewicz trace),
    in lexicographic order, up to ``limit``. Two firings are dependent when they touch a common place."""
    places = [set(i for i, _ in cn.pre[k]) | set(i for i, _ in cn.post[k]) for k in plan]
    n = len(plan)
    preds: list[set[int]] = [set() for _ in range(n)]
    for j in range(n):
        for i in range(j):
            if places[i] & places[j]:
                preds[j].add(i)
    out: list[list[int]] = []

    def rec(done: list[int], used: set[int]) -> None:
        if len(out) > limit:
            return
        if len(done) == n:
            out.append([plan[i] for i in done])
            return
        ready = sorted((i for i in range(n) if i not in used and preds[i] <= used), key=lambda i: (plan[i], i))
        tried: set[int] = set()
        for i in ready:
            if plan[i] in tried:  # same transition twice in the front: same sequences
                continue
            tried.add(plan[i])
            used.add(i)
            done.append(i)
            rec(done, used)
            done.pop()
            used.discard(i)

    rec([], set())
    truncated = len(out) > limit
    return out[:limit], truncated


# ---------------------------------------------------------------------------------------- goals
GOALS: tuple[str, ...] = get_args(m.Goal)  # ("exact", "at-least"), as the wire declares them
"""What a final marking asks: ``exact`` (the default) — every place holds exactly the tokens it names, every
place it does not name is empty; ``at-least`` — every place it names holds at least those tokens, the other
places are free (a partial goal)."""


def check_goal(goal: str) -> str:
    if goal not in GOALS:
        raise PlanningError(f"unknown goal {goal!r}: give one of {', '.join(GOALS)}")
    return goal


def reached(vec: Vec, goal: Vec, mode: str = "exact") -> bool:
    """Whether the marking ``vec`` satisfies the final marking ``goal`` under ``mode`` (:data:`GOALS`)."""
    if mode == "exact":
        return vec == goal
    return all(x >= y for x, y in zip(vec, goal))


def holds(marking: Mapping[str, int], goal: Mapping[str, int], mode: str = "exact") -> bool:
    """Whether the marking ``marking`` (place -> tokens) satisfies the final marking ``goal`` under ``mode``:
    exact, the same tokens in every place (a place absent or 0 is empty); at-least, every place ``goal`` names
    holds at least its tokens."""
    check_goal(mode)
    if mode == "exact":
        return {p: c for p, c in marking.items() if c} == {p: c for p, c in goal.items() if c}
    return all(marking.get(p, 0) >= c for p, c in goal.items())


def goal_test(goal: Vec, mode: str = "exact"):
    """``reached`` as a one-argument test (exact: one comparison of tuples)."""
    check_goal(mode)
    if mode == "exact":
        return goal.__eq__
    need = [(i, c) for i, c in enumerate(goal) if c]
    return lambda vec: all(vec[i] >= c for i, c in need)


def takes_goal(planner: object) -> bool:
    """Whether a planner plans partial goals: its implementation declares
    :class:`~demonet.contract.interfaces.PartialGoals` (``Implementation(..., provides=(PartialGoals,))``)."""
    from demonet.contract.interfaces import PartialGoals, capability

    return capability(planner, PartialGoals) is not None


def plan_goal(planner: object, net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int],
              budget: Budget, goal: str = "exact", name: str = "") -> m.PlanReply:
    """``planner.plan`` for a goal of either mode (:data:`GOALS`), as every caller in the core asks it (the
    ``plan`` command, the planner stage, the executor's re-plans, imitation): an exact goal is asked without
    the keyword (so a planner written before goals serves it); a partial one passes ``goal="at-least"``, and a
    planner whose ``plan`` takes no ``goal`` is refused with a :class:`PlanningError` (never planned as
    exact). The reply says which goal it planned for (``PlanReply.goal``)."""
    check_goal(goal)
    if goal == "exact":
        reply = planner.plan(net, initial, final, budget)  # type: ignore[attr-defined]
    else:
        if not takes_goal(planner):
            raise PlanningError(f"the {name or 'chosen'} planner plans exact goals only (it declares no PartialGoals); "
                                f"--goal {goal} needs one that does")
        reply = planner.plan(net, initial, final, budget, goal=goal)  # type: ignore[attr-defined]
    if isinstance(reply, m.PlanReply):
        reply.goal = goal  # type: ignore[assignment]
    return reply


def describe_goal(mode: str) -> str:
    return "the final marking" if mode == "exact" else "a marking covering the final marking (--goal at-least)"


# ------------------------------------------------------------------ safe nets: markings as bit sets
class NotSafe(Exception):
    """A firing would put a second token in a place: the bit-set search does not apply (use the general one)."""


def _bits(v: int):
    while v:
        low = v & -v
        yield low.bit_length() - 1
        v ^= low


class SafeTask:
    """A net whose markings hold at most one token per place (a grounded net, whose tokens are blocks),
    searched with each marking one Python int (bit i: place i marked): duplicate detection is an int's
    hash, firing three bit operations, no per-state tuples or dicts.

    Its heuristic reads the net's structure. *Token groups* are sets of places that always hold exactly one
    token together (checked on the net: one token in the start marking, every transition takes as many from
    the set as it puts back): the places of one block's position (joined by the transitions' ``moved``
    pairs), and the places that share one location (a spot: empty or which block is there; a block: free or
    which block is on it). When every transition moves at most one position group's token, the moves of
    different groups are disjoint action landmarks, and

        h = sum over position groups that must move: 1, or 2 if the group is at its goal place now

    is admissible. A group must move when it is not at its goal place, when a goal place is held by it, or
    when it holds a place of a group that another group's every move out of its place needs (the block on
    top of a block that must move): found to a fixed point. Without such groups ``heuristic`` is None."""

    def __init__(self, cn: CompiledNet, start: Vec, goal: Vec, mode: str = "exact"):
        if any(c > 1 for c in start) or any(c > 1 for c in goal) or \
                any(w != 1 for arcs in cn.pre + cn.post for _, w in arcs):
            raise NotSafe("weights or counts above 1")
        self.cn = cn
        self.mode = mode
        T = len(cn.transition_ids)
        P = len(cn.place_ids)
        bit = [1 << i for i in range(P)]
        self.pre, self.take, self.give = [], [], []
        for k in range(T):
            pre = post = 0
            for i, _ in cn.pre[k]:
                pre |= bit[i]
            for i, _ in cn.post[k]:
                post |= bit[i]
            self.pre.append(pre)
            self.take.append(pre & ~post)
            self.give.append(post & ~pre)
        self.start = sum(1 << i for i, c in enumerate(start) if c)
        self.goal = sum(1 << i for i, c in enumerate(goal) if c)
        self._groups(cn, P, T)
        # successors: each transition listed under one place it takes (its moved block's place, if any)
        index = {p: i for i, p in enumerate(cn.place_ids)}
        self.triggers: list[list[int]] = [[] for _ in range(P)]
        self.always: list[int] = []
        for k, tid in enumerate(cn.transition_ids):
            t = cn.net.transitions[tid]
            src = index.get(t.moved[0]) if t.moved else None
            if src is None or not (self.take[k] >> src) & 1:
                src = next(_bits(self.pre[k]), None)
            (self.triggers[src] if src is not None else self.always).append(k)
        for lst in self.triggers:
            lst.sort()

    def _groups(self, cn: CompiledNet, P: int, T: int) -> None:
        net = cn.net
        index = {p: i for i, p in enumerate(cn.place_ids)}
        take, give = self.take, self.give
        touching: list[list[int]] = [[] for _ in range(P)]  # the transitions that change a place
        for k, d in enumerate(cn.delta):
            for i, _ in d:
                touching[i].append(k)

        def one_token(mask: int) -> bool:
            if (self.start & mask).bit_count() != 1:
                return False
            ks = {k for i in _bits(mask) for k in touching[i]}
            return all((take[k] & mask).bit_count() == (give[k] & mask).bit_count() for k in ks)

        # position groups: places joined by what the transitions move
        parent = list(range(P))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for t in net.transitions.values():
            if t.moved and t.moved[0] in index and t.moved[1] in index:
                a, b = find(index[t.moved[0]]), find(index[t.moved[1]])
                if a != b:
                    parent[a] = b
        comps: dict[int, int] = {}
        for i in range(P):
            comps[find(i)] = comps.get(find(i), 0) | (1 << i)
        positions = [g for g in comps.values() if g & (g - 1) and one_token(g)]
        # mutex groups: the position groups, and places sharing a location
        by_loc: dict[str, int] = {}
        for p, pl in net.places.items():
            for loc in pl.location.split("+"):
                by_loc[loc] = by_loc.get(loc, 0) | (1 << index[p])
        mutex = positions + [g for g in by_loc.values() if g & (g - 1) and g not in positions and one_token(g)]
        self.groups = mutex  # every set of places found to hold exactly one token in every reachable marking
        group_of = {i: n for n, g in enumerate(positions) for i in _bits(g)}
        # each transition moves one position group's token at most
        if not positions or any(len({group_of[i] for i, _ in d if i in group_of}) > 1 for d in cn.delta):
            self.heuristic = None
            return
        self.positions = positions
        self.owner = [-1] * P  # place -> the position group it is in
        for n, g in enumerate(positions):
            for i in _bits(g):
                self.owner[i] = n
        self.mutex_of: list[list[int]] = [[] for _ in range(P)]
        for g in mutex:
            for i in _bits(g):
                self.mutex_of[i].append(g)
        # what every move out of a place needs (beside the place itself); -1: nothing moves it out
        need = [-1] * P
        for k, d in enumerate(cn.delta):
            for i, c in d:
                if c < 0:
                    need[i] = self.pre[k] if need[i] == -1 else need[i] & self.pre[k]
        self.need = [(n & ~(1 << i)) if n != -1 else -1 for i, n in enumerate(need)]
        # each group's goal place (-1: free, an at-least goal that names none of it)
        self.goal_place = [(self.goal & g).bit_length() - 1 for g in positions]
        self.heuristic = self._h
        if self.mode == "exact" and min(self.goal_place) < 0:
            self.heuristic = lambda m: math.inf  # an exact goal with no token in a group: unreachable

    def _h(self, m: int) -> float:
        gp, owner, need, mutex_of = self.goal_place, self.owner, self.need, self.mutex_of
        cur = [(m & g).bit_length() - 1 for g in self.positions]
        count = [0] * len(cur)
        todo = [n for n, c in enumerate(cur) if c != gp[n] and gp[n] >= 0]  # off their goal place
        for n in todo:
            count[n] = 1
        if self.mode != "exact":  # a goal place held by another token: that token moves (exact: it is off
            lacking = self.goal & ~m  # its goal place already)
            for q in _bits(lacking):
                for g in mutex_of[q]:
                    w = owner[(m & g).bit_length() - 1]
                    if w >= 0 and not count[w]:
                        count[w] = 2 if cur[w] == gp[w] else 1
                        todo.append(w)
        for n in todo:  # a token that must move needs what every move out of its place needs
            nd = need[cur[n]]
            if nd < 0:
                return math.inf  # it must move and nothing moves it
            nd &= ~m
            while nd:
                low = nd & -nd
                nd ^= low
                for g in mutex_of[low.bit_length() - 1]:
                    w = owner[(m & g).bit_length() - 1]  # the token holding that place's group
                    if w >= 0 and w != n and not count[w]:
                        count[w] = 2 if cur[w] == gp[w] else 1
                        todo.append(w)
        return sum(count)

    def is_goal(self, m: int) -> bool:
        return m == self.goal if self.mode == "exact" else m & self.goal == self.goal

    def successors(self, m: int):
        pre, take, give = self.pre, self.take, self.give
        ks = [k for i in _bits(m) for k in self.triggers[i] if m & pre[k] == pre[k]]
        ks += [k for k in self.always if m & pre[k] == pre[k]]
        for k in ks:
            if m & give[k]:
                raise NotSafe("a second token in a place")
            yield k, (m & ~take[k]) | give[k]

    def vector(self, m: int) -> Vec:
        return tuple((m >> i) & 1 for i in range(len(self.cn.place_ids)))


def safe_astar(task: SafeTask, clock: Clock, costs: Sequence[float] | None = None) -> list[int] | None:
    """A* over the bit-set markings of ``task`` with its admissible heuristic: a cheapest plan (fewest
    firings, or least total of ``costs``), as transition indices, or None when the goal is unreachable.
    Raises :class:`NotSafe` when a firing would put two tokens in a place."""
    h = task.heuristic
    if h is None:
        raise NotSafe("no token groups for the heuristic")
    if costs is None:
        scale = 1.0
    else:  # each counted move costs at least the cheapest transition that moves a group
        moving = [c for k, c in enumerate(costs) if any(task.owner[i] >= 0
                                                         for i in _bits(task.take[k] | task.give[k]))]
        scale = min(moving, default=0.0)
    start = task.start
    h0 = h(start)
    if h0 == math.inf:
        return None
    g: dict[int, float] = {start: 0}
    came: dict[int, tuple[int, int]] = {}
    heap = [(h0 * scale, 0, 0, start)]
    counter = 1
    goal = None
    while heap:
        _, neg_g, _, m = heapq.heappop(heap)
        gm = g[m]
        if -neg_g > gm:
            continue  # a stale entry: a cheaper way here was found since
        if task.is_goal(m):
            goal = m
            break
        clock.tick()
        for k, nxt in task.successors(m):
            gn = gm + (1 if costs is None else costs[k])
            if gn < g.get(nxt, math.inf):  # a cheaper way reopens a marking (never, with a consistent h)
                hn = h(nxt)
                if hn == math.inf:
                    continue
                g[nxt] = gn
                came[nxt] = (m, k)
                heapq.heappush(heap, (gn + hn * scale, -gn, counter, nxt))
                counter += 1
    if goal is None:
        return None
    seq: list[int] = []
    cur = goal
    while cur != start:
        cur, k = came[cur]
        seq.append(k)
    seq.reverse()
    return seq

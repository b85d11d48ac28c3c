"""What every planner shares: marking checks, budgets, unboundedness, the reply.

Planner plugins import this (the core), never each other. Conventions every
planner follows so that they agree: transitions are tried in id order
(``t1 < t2 < ... < t10``); ``plan`` is the first shortest plan in that order
(the lexicographically least, which is also the first one the paper's
depth-first traversal meets); ``shortest_plans`` are sorted the same way.
"""

from __future__ import annotations

import time
from typing import Iterable, Mapping, Sequence

from . import messages as m
from .interfaces import Budget
from .petri import BudgetExceeded, CompiledNet, PetriNet, PlanningError, Unbounded, Unreachable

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


def prepare(net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int]) -> tuple[CompiledNet, Vec, Vec]:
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


def unreachable(planner: str, explored: int) -> Unreachable:
    return Unreachable(f"{planner}: the final marking is not reachable from the initial marking in this net "
                       f"({explored} markings explored)")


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

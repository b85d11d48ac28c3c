"""A planning task of a net as PDDL (STRIPS), for classical planners (Fast Downward, pyperplan).

A net whose markings hold at most one token a place — a net grounded for a scene (:mod:`demonet.domain.lifted`),
whose tokens are blocks — is a STRIPS task: each place is a proposition (true when marked), each
transition an action without parameters whose precondition is its pre-set, which deletes the places it
takes and adds the places it gives (a place it reads, in both sets, stays true). The initial state is the
start marking; the goal the places the final marking names, and for an exact goal (the default) the
places it does not name are false: those that share a token group with a goal place (the places of one
block's position, a spot, what is on a block: :class:`demonet.domain.planning.SafeTask`) are false whenever the
goal's are true and need no literal; any other is a negative goal (``:negative-preconditions``, which
Fast Downward reads and pyperplan does not). PDDL writes only the net's own moves: a plan of the PDDL task
is a firing sequence of the net, action for transition (:func:`read_plan`).

Every place must lie in such a token group: only then can no firing put a second token in a place (where
a set proposition would stay set and the two semantics part).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

from .petri import PetriNet, PlanningError
from .planning import NotSafe, SafeTask, _bits, check_goal, prepare


def _name(raw: str, used: set[str], prefix: str) -> str:
    """A PDDL name (a letter first, then letters, digits, ``-`` and ``_``; case does not count) for an id."""
    base = re.sub(r"[^a-z0-9_-]", "_", raw.lower())
    if not base or not base[0].isalpha():
        base = f"{prefix}{base}"
    name, n = base, 1
    while name in used:
        n += 1
        name = f"{base}-{n}"
    used.add(name)
    return name


def _atoms(net: PetriNet, place_ids: list[str]) -> tuple[dict[str, str], list[str], dict[str, int]]:
    """Each place as a ground atom: a grounded net's places as what they say — ``(at X s)``, ``(on X Y)``,
    ``(across X Y Z)``, ``(free X)``, ``(empty s)`` (so that a planner's translator finds the blocks' and
    spots' invariants) — any other as ``(marked p)``. Returns (place -> atom, objects, predicate -> arity)."""
    used: set[str] = set()
    obj: dict[str, str] = {}

    def o(raw: str) -> str:
        if raw not in obj:
            obj[raw] = _name(raw, used, "o")
        return obj[raw]

    def read(pid: str) -> tuple[str, ...]:
        pl = net.places[pid]
        if pl.block and pl.support:
            sup = pl.support.split("+")
            return ("on" if len(sup) == 1 else "across", pl.block, *sup)
        if pl.block and pl.x is not None:
            return ("at", pl.block, pl.location)
        if pl.block and pl.location == pl.block:
            return ("free", pl.block)
        if not pl.block and pl.x is not None:
            return ("empty", pl.location)
        return ("marked", pid)

    raw = {p: read(p) for p in place_ids}
    if len(set(raw.values())) != len(raw):  # two places read alike: each its own
        raw = {p: ("marked", p) for p in place_ids}
    atoms = {p: "(" + " ".join([a[0]] + [o(x) for x in a[1:]]) + ")" for p, a in raw.items()}
    arity: dict[str, int] = {}
    for a in raw.values():
        arity[a[0]] = len(a) - 1
    return atoms, list(obj.values()), arity


def to_pddl(net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int], goal: str = "exact",
            name: str = "demonet") -> tuple[str, str, dict[str, str]]:
    """(domain, problem, action name -> transition id) of the task from ``initial`` to ``final``."""
    check_goal(goal)
    cn, start, goal_vec = prepare(net, initial, final, goal)
    try:
        task = SafeTask(cn, start, goal_vec, goal)
    except NotSafe:
        raise PlanningError("PDDL is written for nets of at most one token a place and arcs of weight 1 "
                            "(a net grounded for a scene); this net or marking has more") from None
    covered = 0
    for g in task.groups:
        covered |= g
    everything = (1 << len(cn.place_ids)) - 1
    if covered != everything:
        loose = [cn.place_ids[i] for i in _bits(everything & ~covered)]
        raise PlanningError(f"PDDL: place(s) {', '.join(loose[:5])}{' ...' if len(loose) > 5 else ''} lie in no "
                            "group of places that holds one token (a firing could mark a marked place twice)")
    prop, objects, predicates = _atoms(net, cn.place_ids)
    used_actions: set[str] = set()
    action = {tid: _name(tid, used_actions, "t") for tid in cn.transition_ids}
    tname = _name(name, set(), "task")
    lines = [f";; the net's {len(cn.place_ids)} places as propositions, its {len(cn.transition_ids)} "
             "transitions as actions (demonet)", f"(define (domain {tname})"]
    implied = 0  # places false whenever the goal's places are true (a token group holds the goal's token)
    for g in task.groups:
        if g & task.goal:
            implied |= g
    negative = [] if goal != "exact" else [i for i in _bits(everything & ~task.goal & ~implied)]
    lines.append("  (:requirements :strips" + (" :negative-preconditions" if negative else "") + ")")
    lines.append("  (:constants " + " ".join(objects) + ")")
    lines.append("  (:predicates " + " ".join(f"({pr}{''.join(f' ?x{i}' for i in range(n))})"
                                              for pr, n in predicates.items()) + ")")
    for k, tid in enumerate(cn.transition_ids):
        pre = " ".join(prop[cn.place_ids[i]] for i in _bits(task.pre[k]))
        eff = [f"(not {prop[cn.place_ids[i]]})" for i in _bits(task.take[k])] + \
              [prop[cn.place_ids[i]] for i in _bits(task.give[k])]
        lines += [f"  (:action {action[tid]}", "    :parameters ()",
                  f"    :precondition (and {pre})", f"    :effect (and {' '.join(eff)}))"]
    lines.append(")")
    domain = "\n".join(lines) + "\n"
    goals = [prop[cn.place_ids[i]] for i in _bits(task.goal)] + \
            [f"(not {prop[cn.place_ids[i]]})" for i in negative]
    problem = "\n".join([
        f"(define (problem {tname}-task)", f"  (:domain {tname})",
        "  (:init " + " ".join(prop[cn.place_ids[i]] for i in _bits(task.start)) + ")",
        "  (:goal (and " + " ".join(goals) + "))", ")"]) + "\n"
    return domain, problem, {a: tid for tid, a in action.items()}


def write_pddl(net: PetriNet, initial: Mapping[str, int], final: Mapping[str, int], out_dir: str | Path,
               goal: str = "exact", name: str = "demonet") -> tuple[Path, Path]:
    """``domain.pddl`` and ``problem.pddl`` in ``out_dir`` (made if missing), and ``actions.tsv`` (each
    action's transition id)."""
    from .files import atomic_write

    domain, problem, names = to_pddl(net, initial, final, goal, name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "domain.pddl", domain)
    atomic_write(out / "problem.pddl", problem)
    atomic_write(out / "actions.tsv", "".join(f"{a}\t{t}\n" for a, t in names.items()))
    return out / "domain.pddl", out / "problem.pddl"


def read_plan(text: str, names: Mapping[str, str]) -> list[str]:
    """A classical planner's plan (``(action)`` a line, ``;`` comments) as the net's transition ids."""
    out = []
    for line in text.splitlines():
        line = line.split(";", 1)[0].strip()
        if line:
            act = line.strip("()").split()[0].lower()
            if act not in names:
                raise PlanningError(f"the plan names action {act!r}, which the task does not have")
            out.append(names[act])
    return out

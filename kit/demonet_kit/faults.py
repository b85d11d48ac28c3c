"""Faults: a simulated world going wrong on purpose (``imitate --fault KIND@STEP[:ARG]``), one class a kind,
for every simulated robot (the NAO-style arm's world and the JACO's take the same kinds).

A fault is a small object that acts at its step of the plan (the n-th step the arm begins): ``before`` it
(a person exchanging two blocks), ``during`` the carry (the hand letting go part way: a class with
``mid_carry``) or ``after`` it (a hand pushing the block just placed off, a person putting it back). Each
returns one line saying what it did, or None when there was nothing to do; it acts once. A new kind is one
subclass with its ``kind``: it is registered by being defined (:data:`KINDS`), and ``--fault`` takes it.

``ARG`` says where a fault lands, so that the same fault can happen again somewhere else: a ``drop`` lets
go at that fraction of the carry (default 0.5, half way), a ``knock`` pushes the block that many block widths
first (signed, right positive; default: 1.6 away from the nearest block beside it).

What a fault needs of the robot (``sim``): ``world`` (its blocks: ``blocks``, ``block_pos``, ``set_block``),
``last_moved`` (the colour the step moved), ``last_start`` (where it came from, metres) and ``let_go()``
(the hand opens or the magnet is switched off: returns how, "slipped from the magnet").
"""

from __future__ import annotations

import random
from typing import Any, ClassVar

import numpy as np

from .scene import BLOCK

KINDS: dict[str, type["Fault"]] = {}  # kind -> class, in the order defined (``random`` draws from it)
KNOCK_SPAN = 4.6  # block widths from the table's centre that a knocked block may land in (the table's top)
KNOCK_TRIES = (1.6, 2.6, 3.6)  # block widths a knock pushes, the first that lands clear (away, then back)


class Fault:
    """One fault at ``step`` (1, 2, ...), with its kind's ``arg`` (None: the kind's default). Subclasses set
    ``kind`` and override what they do; one that takes an ``arg`` overrides :meth:`check`."""

    kind: ClassVar[str] = ""
    mid_carry: ClassVar[bool] = False  # acts during the carry (``during``): the arm then carries nothing on

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if cls.kind:
            KINDS[cls.kind] = cls

    def __init__(self, step: int, arg: float | None = None):
        self.step = step
        self.arg = arg
        self.happened = False

    def __str__(self) -> str:
        return f"{self.kind}@{self.step}" + (f":{self.arg:g}" if self.arg is not None else "")

    @classmethod
    def check(cls, arg: float | None) -> str | None:
        """Why ``arg`` is not one this kind takes (one line), or None. By default a kind takes none."""
        return None if arg is None else f"{cls.kind} takes no :ARG"

    @property
    def at(self) -> float:
        """For a ``mid_carry`` fault: the fraction of the carry at which it acts."""
        return 0.5

    def before(self, sim: Any, t: Any) -> str | None:
        """Before the step's arm moves (the world as the arm's look will find it)."""
        return None

    def during(self, sim: Any, t: Any, colour: str) -> str | None:
        """Part way through carrying the ``colour`` block (only for a class with ``mid_carry``; at :attr:`at`)."""
        return None

    def after(self, sim: Any, t: Any) -> str | None:
        """Once the step is carried out, before the robot looks at it."""
        return None


class Drop(Fault):
    """The hand lets the block go part way through the carry (half way, or at ``ARG`` of it), and it lands
    where physics puts it."""

    kind = "drop"
    mid_carry = True

    @classmethod
    def check(cls, arg: float | None) -> str | None:
        return None if arg is None or 0.0 < arg < 1.0 else "drop:ARG is the fraction of the carry, between 0 and 1"

    @property
    def at(self) -> float:
        return 0.5 if self.arg is None else float(self.arg)

    def during(self, sim: Any, t: Any, colour: str) -> str | None:
        how = sim.let_go()
        return f"the {colour} block {how} mid-carry" + (f" ({self.at:.0%} of the way)" if self.arg is not None else "")


def cut(faults: list[Fault], n: int) -> int:
    """Where along a carry of ``n`` waypoints the first of the ``mid_carry`` faults acts (at least one
    waypoint either side)."""
    at = min(f.at for f in faults)
    return max(1, min(n - 1, int(round(n * at))))


class Knock(Fault):
    """After the step, a hand pushes the block just placed onto the table beside it, away from the nearest
    block beside it (not one it rests on): 1.6 blocks, else 2.6, 3.6, else the other way, the first spot free;
    with ``ARG``, that far first (signed)."""

    kind = "knock"

    @classmethod
    def check(cls, arg: float | None) -> str | None:
        return None if arg is None or 1.2 <= abs(arg) <= 2 * KNOCK_SPAN else \
            f"knock:ARG is a signed distance in block widths, 1.2 to {2 * KNOCK_SPAN:g} either way"

    def after(self, sim: Any, t: Any) -> str | None:
        w, moved = sim.world, sim.last_moved
        if moved is None:
            return None
        pos = w.block_pos(moved)
        x0 = float(pos[0]) / BLOCK
        at = {c: (float(w.block_pos(c)[0]) / BLOCK, float(w.block_pos(c)[2])) for c in w.blocks if c != moved}
        others = [x for x, _ in at.values()]
        beside = [x for x, z in at.values() if not (abs(x - x0) < 1.0 and z < pos[2] - BLOCK / 2)]
        away = 1.0 if not beside or min(beside, key=lambda o: abs(o - x0)) <= x0 else -1.0
        tries = [away * k for k in KNOCK_TRIES] + [-away * k for k in KNOCK_TRIES]
        if self.arg is not None:
            tries.insert(0, float(self.arg))
        dx = next((d for d in tries if abs(x0 + d) <= KNOCK_SPAN and all(abs(x0 + d - o) >= 1.2 for o in others)),
                  away * KNOCK_TRIES[0])
        w.set_block(moved, np.array([(x0 + dx) * BLOCK, 0.0, BLOCK / 2 + 0.0005]))
        asked = f" ({self.arg:g} asked: no room there)" if self.arg is not None and dx != self.arg else ""
        return f"the {moved} block pushed off, to the table {abs(dx):.1f} blocks {'right' if dx > 0 else 'left'}{asked}"


class Undo(Fault):
    """After the step, a person puts the block just moved back where it came from."""

    kind = "undo"

    def after(self, sim: Any, t: Any) -> str | None:
        moved, start = sim.last_moved, sim.last_start
        if moved is None or start is None:
            return None
        sim.world.set_block(moved, np.array([start[0], 0.0, start[2] + 0.0005]))
        return f"the {moved} block put back where it came from"


class Swap(Fault):
    """Before the step, a person exchanges the first two blocks."""

    kind = "swap"

    def before(self, sim: Any, t: Any) -> str | None:
        w = sim.world
        colours = list(w.blocks)
        if len(colours) < 2:
            return None
        a, b = colours[0], colours[1]
        pa, pb = w.block_pos(a), w.block_pos(b)
        w.set_block(a, np.array([pb[0], pb[1], pb[2] + 0.0005]))
        w.set_block(b, np.array([pa[0], pa[1], pa[2] + 0.0005]))
        return f"the {a} and {b} blocks exchanged"


def parse_faults(items: list[str] | None, seed: int | None = None, steps: int = 3) -> list[Fault]:
    """``["drop@2", "undo@1", "drop@1:0.3"]`` -> a Drop at step 2, an Undo at step 1, a Drop at step 1 that
    lets go at 0.3 of the carry; ``random`` draws one kind (of those defined) at one step (of ``steps``) with
    ``seed``. A clear ValueError for anything else."""
    out: list[Fault] = []
    for item in items or []:
        if item == "random":
            rng = random.Random(seed)
            kind = rng.choice(list(KINDS))
            out.append(KINDS[kind](rng.randint(1, max(1, steps))))
            continue
        kind, _, rest = item.partition("@")
        step, colon, arg_text = rest.partition(":")
        if kind not in KINDS or not (step.isascii() and step.isdigit()) or int(step) < 1 or (colon and not arg_text):
            raise ValueError(f"--fault {item!r}: KIND@STEP[:ARG] with KIND one of {', '.join(KINDS)} and STEP 1, "
                             f"2, ... (or 'random' with --seed)")
        try:
            arg = float(arg_text) if arg_text else None
        except ValueError:
            arg = float("nan")
        why = KINDS[kind].check(arg) if arg is None or arg == arg else f"{kind}:ARG must be a number"
        if why:
            raise ValueError(f"--fault {item!r}: {why}")
        out.append(KINDS[kind](int(step), arg))
    return out

"""Faults: the JACO's world going wrong on purpose (``imitate --fault KIND@STEP``), one class a kind.

A fault is a small object that acts at its step of the plan (the n-th step the arm begins): ``before`` it
(a person exchanging two blocks), ``during`` the carry (the fingers letting go half way: a class with
``mid_carry``) or ``after`` it (a hand pushing the block just placed off, a person putting it back). Each
returns one line saying what it did, or None when there was nothing to do; it acts once. A new kind is one
subclass with its ``kind``: it is registered by being defined (:data:`KINDS`), and ``--fault`` takes it.
The kinds and what they do are the NAO-style world's (demonet-robot-dmcontrol's faults.py); a drop here is the
fingers opening, not a magnet switched off.
"""

from __future__ import annotations

import random
from typing import Any, ClassVar

import numpy as np

from demonet_kit.scene import BLOCK

KINDS: dict[str, type["Fault"]] = {}  # kind -> class, in the order defined (``random`` draws from it)
KNOCK_SPAN = 4.6  # block widths from the table's centre that a knocked block may land in (the table's top)


class Fault:
    """One fault at ``step`` (1, 2, ...). Subclasses set ``kind`` and override what they do. ``sim``, the
    JACO robot, gives a fault ``world`` (its blocks: ``block_pos``, ``set_block``), ``arm`` (``grip``),
    ``last_moved`` (the colour the step moved) and ``last_start`` (where it came from, metres)."""

    kind: ClassVar[str] = ""
    mid_carry: ClassVar[bool] = False  # acts during the carry (``during``): the arm then carries nothing on

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if cls.kind:
            KINDS[cls.kind] = cls

    def __init__(self, step: int):
        self.step = step
        self.happened = False

    def __str__(self) -> str:
        return f"{self.kind}@{self.step}"

    def before(self, sim: Any, t: Any) -> str | None:
        """Before the step's arm moves (the world as the arm's look will find it)."""
        return None

    def during(self, sim: Any, t: Any, colour: str) -> str | None:
        """Half way through carrying the ``colour`` block (only for a class with ``mid_carry``)."""
        return None

    def after(self, sim: Any, t: Any) -> str | None:
        """Once the step is carried out, before the robot looks at it."""
        return None


class Drop(Fault):
    """The fingers open half way through the carry, and the block lands where physics puts it."""

    kind = "drop"
    mid_carry = True

    def during(self, sim: Any, t: Any, colour: str) -> str | None:
        sim.arm.grip(False, 0.4)
        return f"the {colour} block dropped from the fingers mid-carry"


class Knock(Fault):
    """After the step, a hand pushes the block just placed onto the table beside it, away from the nearest
    block beside it (not one it rests on): 1.6 blocks, else 2.6, 3.6, else the other way, the first spot free."""

    kind = "knock"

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
        dx = next((d for d in (away * k for k in (1.6, 2.6, 3.6, -1.6, -2.6, -3.6))
                   if abs(x0 + d) <= KNOCK_SPAN and all(abs(x0 + d - o) >= 1.2 for o in others)), away * 1.6)
        w.set_block(moved, np.array([(x0 + dx) * BLOCK, 0.0, BLOCK / 2 + 0.0005]))
        return f"the {moved} block pushed off, to the table {abs(dx):.1f} blocks {'right' if dx > 0 else 'left'}"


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
    """``["drop@2", "undo@1"]`` -> a Drop at step 2 and an Undo at step 1; ``random`` draws one kind (of those
    defined) at one step (of ``steps``) with ``seed``. A clear ValueError for anything else."""
    out: list[Fault] = []
    for item in items or []:
        if item == "random":
            rng = random.Random(seed)
            kind = rng.choice(list(KINDS))
            out.append(KINDS[kind](rng.randint(1, max(1, steps))))
            continue
        kind, _, step = item.partition("@")
        if kind not in KINDS or not step.isdigit() or int(step) < 1:
            raise ValueError(f"--fault {item!r}: KIND@STEP with KIND one of {', '.join(KINDS)} and STEP 1, 2, ... "
                             f"(or 'random' with --seed)")
        out.append(KINDS[kind](int(step)))
    return out

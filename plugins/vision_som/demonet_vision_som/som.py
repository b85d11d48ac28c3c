"""A self-organizing map that grows: prototypes on a 1-D lattice, a novelty threshold for new units.

The paper uses two SOMs (object colour -> object label; location and relation ->
state label). A fixed-size map trained offline cannot name states it has not seen
yet while a demonstration plays, and calling MiniSom's ``train`` again restarts
its decay; the thesis behind the paper finds new states by searching the states
seen before. So this map is a Kohonen map whose lattice grows: the winner for an
input (nearest prototype) and its lattice neighbours move toward the input with a
learning rate that decays per unit as it wins (``lr / (1 + wins)``), so a label's
prototype settles where its samples are; an input farther than ``novelty`` from
every prototype becomes a new unit with a new, never reused label. Labels are the
map's output and are stable: a prototype moves, its label does not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class Unit:
    label: str
    w: np.ndarray
    wins: int = 0


@dataclass
class GrowingSom:
    dim: int
    novelty: float
    lr: float = 0.5
    neighbour: float = 0.15  # share of the winner's step taken by its lattice neighbours
    units: list[Unit] = field(default_factory=list)

    def winner(self, x: np.ndarray) -> tuple[int, float]:
        if not self.units:
            return -1, float("inf")
        best, bd = -1, float("inf")
        xs = [float(v) for v in x]
        for i, u in enumerate(self.units):  # a handful of units: plain Python beats stacking arrays
            d = sum((a - b) * (a - b) for a, b in zip(u.w.tolist(), xs))
            if d < bd:
                best, bd = i, d
        return best, float(np.sqrt(bd))

    def label(self, x: np.ndarray) -> tuple[str | None, float]:
        """The label of the nearest unit, without learning (None if the map is empty)."""
        i, d = self.winner(np.asarray(x, float))
        return (self.units[i].label if i >= 0 else None), d

    def learn(self, x: np.ndarray, new_label: Callable[[np.ndarray], str]) -> str:
        """Map ``x`` to a label, updating the map; a novel input grows a unit named ``new_label(x)``."""
        x = np.asarray(x, float)
        i, d = self.winner(x)
        if i < 0 or d > self.novelty:
            unit = Unit(new_label(x), x.copy(), 1)
            self.units.append(unit)
            self._order()
            return unit.label
        u = self.units[i]
        rate = self.lr / (1 + u.wins)
        u.w = u.w + rate * (x - u.w)
        u.wins += 1
        for j in (i - 1, i + 1):  # lattice neighbours (the lattice is kept in order along the first axis)
            if 0 <= j < len(self.units):
                v = self.units[j]
                # the neighbourhood is two novelty radii wide in input space: far units stay where their
                # samples are, and a neighbour is never pulled inside the winner's radius
                if np.linalg.norm(x - v.w) > 2 * self.novelty:
                    continue
                step = self.neighbour * self.lr / (1 + v.wins) * (x - v.w)
                if np.linalg.norm(v.w + step - u.w) > self.novelty:
                    v.w = v.w + step
        return u.label

    def _order(self) -> None:
        self.units.sort(key=lambda u: tuple(u.w))

    def to_json(self) -> dict:
        return {"dim": self.dim, "novelty": self.novelty, "lr": self.lr, "neighbour": self.neighbour,
                "units": [{"label": u.label, "w": u.w.tolist(), "wins": u.wins} for u in self.units]}

    @classmethod
    def from_json(cls, doc: dict) -> "GrowingSom":
        som = cls(int(doc["dim"]), float(doc["novelty"]), float(doc.get("lr", 0.5)),
                  float(doc.get("neighbour", 0.15)))
        som.units = [Unit(str(u["label"]), np.asarray(u["w"], float), int(u.get("wins", 0))) for u in doc["units"]]
        return som

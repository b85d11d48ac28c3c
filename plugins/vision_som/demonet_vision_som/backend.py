"""The labellers of two visions built on the core's toolkit (:mod:`demonet.vision`): ``som`` (the paper's
two SOMs) and ``grid`` (fixed colour bins, fixed-radius location cells)."""

from __future__ import annotations

from typing import Any

import numpy as np

from demonet.vision import Blob, TrackingVision, hue_name

from .som import GrowingSom


def region(x: float) -> str:
    return "L" if x < -1.2 else "R" if x > 1.2 else "C"


class SomLabeller:
    """SOM 1: a block's colour -> object label; SOM 2: its location (x) -> location label.
    With the relation to other blocks, the location label makes the state label.

    A colour enters SOM 1 as its hue on the unit circle (cos, sin): brightness and the
    share of lit top face change a block's mean RGB or Lab a lot, its hue hardly."""

    def __init__(self, colour_novelty: float = 0.2, location_novelty: float = 0.35):
        self.colours = GrowingSom(2, colour_novelty)
        self.locations = GrowingSom(1, location_novelty)

    @staticmethod
    def _hue_vector(blob: Blob) -> np.ndarray:
        angle = np.deg2rad(blob.hue * 2.0)
        return np.array([np.cos(angle), np.sin(angle)])

    def match(self, blob: Blob) -> str | None:
        """The colour label this blob has if it is near a colour already learned, else None (no learning).
        Near is within twice the novelty radius: a block's hue shifts a little as its top face turns into
        view or the light changes, and it stays the same block."""
        label, d = self.colours.label(self._hue_vector(blob))
        return label if label is not None and d <= 2 * self.colours.novelty else None

    def colour(self, blob: Blob, learn: bool) -> str:
        x = self._hue_vector(blob)
        if not learn:
            label, d = self.colours.label(x)
            if label is None or d > 2 * self.colours.novelty:
                return hue_name(blob.hue)  # a colour never learned: its own name, not the nearest one's
            return label
        taken = {u.label for u in self.colours.units}

        def name(_: np.ndarray) -> str:
            base = hue_name(blob.hue)
            label, k = base, 2
            while label in taken:
                label, k = f"{base}{k}", k + 1
            return label

        return self.colours.learn(x, name)

    def location(self, x: float, learn: bool) -> str:
        v = np.array([x])
        if not learn:
            label, _ = self.locations.label(v)
            return label if label is not None else f"{region(x)}{x:+.1f}"
        taken = {u.label for u in self.locations.units}

        def name(_: np.ndarray) -> str:
            r = region(x)
            return r if r not in taken else f"{r}{x:+.1f}"

        return self.locations.learn(v, name)

    def location_prototypes(self) -> list[float]:
        return [float(u.w[0]) for u in self.locations.units]

    def location_x(self, label: str) -> float | None:
        for u in self.locations.units:
            if u.label == label:
                return float(u.w[0])
        return None

    def to_json(self) -> dict:
        return {"colours": self.colours.to_json(), "locations": self.locations.to_json()}

    def from_json(self, doc: dict) -> None:
        self.colours = GrowingSom.from_json(doc["colours"])
        self.locations = GrowingSom.from_json(doc["locations"])


class GridLabeller:
    """No SOM: colour from fixed hue bins; a location is a cell of fixed radius (0.4 block) around
    the mean of the resting positions it has held, founded where a block first rests outside every
    cell so far (leader clustering with running means), so no cell boundary is fixed in advance where
    blocks may be put down. ``learn=False`` (a picture) founds and moves none."""

    RADIUS = 0.4  # block widths: more than a person's scatter in putting a block down, less than the
    # 0.5 block between a block on the table and one bridging two

    def __init__(self) -> None:
        self.cells: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def match(self, blob: Blob) -> str | None:
        return hue_name(blob.hue)

    def colour(self, blob: Blob, learn: bool) -> str:
        return hue_name(blob.hue)

    def location(self, x: float, learn: bool) -> str:
        if self.cells:
            label, cx = min(self.cells.items(), key=lambda kv: abs(kv[1] - x))
            if abs(cx - x) <= self.RADIUS:
                if learn:
                    n = self.counts.get(label, 1) + 1
                    self.cells[label] = cx + (x - cx) / n
                    self.counts[label] = n
                return label
        label = f"x{x:+.1f}"
        if learn:
            while label in self.cells:
                label += "'"
            self.cells[label], self.counts[label] = float(x), 1
        return label

    def location_prototypes(self) -> list[float]:
        return list(self.cells.values())

    def location_x(self, label: str) -> float | None:
        if label in self.cells:
            return self.cells[label]
        try:
            return float(label[1:])
        except ValueError:
            return None

    def to_json(self) -> dict:
        return {"cells": self.cells, "counts": self.counts}

    def from_json(self, doc: dict) -> None:
        self.cells = {k: float(v) for k, v in doc.get("cells", {}).items()}
        self.counts = {k: int(v) for k, v in doc.get("counts", {}).items()}


def som_vision(options: dict[str, Any]) -> TrackingVision:
    """Options: ``colour_novelty`` (0.2), ``location_novelty`` (0.35), and TrackingVision's."""
    return TrackingVision(SomLabeller(float(options.get("colour_novelty", 0.2)),
                                      float(options.get("location_novelty", 0.35))), options, kind="som")


def grid_vision(options: dict[str, Any]) -> TrackingVision:
    return TrackingVision(GridLabeller(), options, kind="grid")

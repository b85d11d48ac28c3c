"""The vision stage objects: ``som`` (the paper's two SOMs) and ``grid`` (fixed colour bins and a position grid)."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from demonet import messages as m
from demonet.modelio import atomic_write
from demonet.sources import array_from_frame

from .segment import Blob, hue_name
from .som import GrowingSom
from .tracker import Tracker, states_of_image, tracks_of_image

log = logging.getLogger("demonet.vision")
FILE = "vision.json"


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
        self.hue_of: dict[str, float] = {}
        self.strict = False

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
                if self.strict:
                    raise UnknownColour(f"a {hue_name(blob.hue)} block (hue {blob.hue:.0f}) whose colour the model "
                                        "has never seen")
                return label or hue_name(blob.hue)
            return label
        taken = {u.label for u in self.colours.units}

        def name(_: np.ndarray) -> str:
            base = hue_name(blob.hue)
            label, k = base, 2
            while label in taken:
                label, k = f"{base}{k}", k + 1
            self.hue_of[label] = blob.hue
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
        return {"colours": self.colours.to_json(), "locations": self.locations.to_json(), "hues": self.hue_of}

    def from_json(self, doc: dict) -> None:
        self.colours = GrowingSom.from_json(doc["colours"])
        self.locations = GrowingSom.from_json(doc["locations"])
        self.hue_of = {k: float(v) for k, v in doc.get("hues", {}).items()}


class GridLabeller:
    """No SOM: colour from fixed hue bins; a location is a cell of fixed radius (0.4 block) around
    the mean of the resting positions it has held, founded where a block first rests outside every
    cell so far (leader clustering with running means), so no cell boundary is fixed in advance where
    blocks may be put down. ``learn=False`` (a picture) founds and moves none."""

    strict = False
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


class UnknownColour(ValueError):
    pass


class VisionBackend:
    """Frames -> observations; pictures -> states. Options: ``model_dir`` (load vision.json),
    ``move_threshold`` (0.1 block), ``rest_frames`` (6), ``learn`` (True)."""

    def __init__(self, labeller: Any, options: dict[str, Any] | None = None, kind: str = "som"):
        o = dict(options or {})
        self.kind = kind
        self.labeller = labeller
        self.block_scale: float | None = None  # a block's width / the image width, measured in the first video
        self.tracker = Tracker(labeller, move_threshold=float(o.get("move_threshold", 0.1)),
                               rest_frames=int(o.get("rest_frames", 6)), learn=bool(o.get("learn", True)))
        if o.get("model_dir") and (Path(o["model_dir"]) / FILE).exists():
            self.load(Path(o["model_dir"]))
        self.model_dir = Path(o["model_dir"]) if o.get("model_dir") else None

    def process(self, frame: m.Frame) -> m.Observations:
        if frame.demo != self.tracker.demo:
            self.tracker.reset(frame.demo)
        if frame.eos:
            if self.model_dir is not None:
                self.save(self.model_dir)
            return m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=[],
                                  demo=frame.demo, eos=True)
        img = array_from_frame(frame)
        objects, initial, seg = self.tracker.update(img, frame.stamp)
        if self.block_scale is None and self.tracker.block_px:
            self.block_scale = self.tracker.block_scale = self.tracker.block_px / img.shape[1]
        return m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=objects,
                              demo=frame.demo, segment=seg, initial=initial)

    def states_in_image(self, image: Any) -> list[tuple[str, m.State]]:
        if isinstance(image, (str, Path)):
            from demonet.sources import read_image

            image = read_image(image)
        return states_of_image(self.labeller, image, self.block_scale)

    def blocks_in_image(self, image: Any) -> list[dict[str, Any]]:
        """Every block of a picture: colour, pixel centre, the middle of its bottom edge (``base_pixel``),
        position (block widths), state."""
        if isinstance(image, (str, Path)):
            from demonet.sources import read_image

            image = read_image(image)
        return [{"colour": t.colour, "pixel": t.px, "base_pixel": (t.px[0], t.bbox[1] + t.bbox[3]),
                 "x": float(t.rest_pos[0]), "y": float(t.rest_pos[1]), "state": t.state}
                for t in tracks_of_image(self.labeller, image, self.block_scale)]

    def location_x(self, label: str) -> float | None:
        return self.labeller.location_x(label)

    def save(self, model_dir: Path) -> None:
        doc = {"format": "demonet-vision", "version": 1, "kind": self.kind, "maps": self.labeller.to_json(),
               "block_scale": self.block_scale}
        atomic_write(Path(model_dir) / FILE, json.dumps(doc))

    def load(self, model_dir: Path) -> None:
        path = Path(model_dir) / FILE
        try:
            doc = json.loads(path.read_text())
            if doc.get("format") != "demonet-vision" or doc.get("version") != 1:
                raise ValueError("wrong format or version")
            if doc.get("kind") != self.kind:
                raise ValueError(f"it was written by the {doc.get('kind')!r} vision, not {self.kind!r}")
            self.labeller.from_json(doc["maps"])
            self.block_scale = doc.get("block_scale")
            self.tracker.block_scale = self.block_scale
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a readable vision model ({type(exc).__name__}: {exc})") from None


def som_vision(options: dict[str, Any]) -> VisionBackend:
    return VisionBackend(SomLabeller(float(options.get("colour_novelty", 0.2)),
                                     float(options.get("location_novelty", 0.35))), options)


def grid_vision(options: dict[str, Any]) -> VisionBackend:
    return VisionBackend(GridLabeller(), options, kind="grid")

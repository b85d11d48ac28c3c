"""The learned model of a folder, as one object: :class:`Model`.

A model folder holds ``model.json`` (the truth: the net, the demonstrations seen with each
motion's kind, transition and duration, the contradictions kept as variants, which motion
events were applied), ``net.pnml`` (derived from it), and the parts other stages own
(``motion.json``, ``vision.json``, ``stages.json``). :class:`Model` reads and writes the first
two, atomically, model.json first (see :mod:`demonet.domain.modelio`): learners keep their state in one,
planners and robots load one, and a third party reads a model's demonstrations from it instead of
parsing model.json by hand.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .modelio import FORMAT, VERSION, ModelError, atomic_write, net_from_json, net_to_json, read_model_json
from .petri import PetriNet

FILE = "model.json"


@dataclass
class Model:
    """A net and how it was learned. ``folder``: where it is saved (None: in memory only).

    ``demonstrations``: name -> ``{"name", "initial_marking", "motions": [{"index", "object", "kind",
    "transition", "duration"}]}``; ``conflicts``: a record of each variant transition kept for a kind
    seen with other places; ``applied``: the (demo, index) motion events already applied (learning is
    idempotent)."""

    net: PetriNet = field(default_factory=PetriNet)
    demonstrations: dict[str, dict[str, Any]] = field(default_factory=dict)
    conflicts: list[dict[str, Any]] = field(default_factory=list)
    applied: set[tuple[str, int]] = field(default_factory=set)
    folder: Path | None = None

    @property
    def revision(self) -> int:
        """Counts the changes: every change the learner commits adds one."""
        return self.net.revision

    @staticmethod
    def exists(folder: str | Path) -> bool:
        return (Path(folder) / FILE).is_file()

    @classmethod
    def load(cls, folder: str | Path) -> "Model":
        """The model saved in ``folder`` (a :class:`~demonet.domain.modelio.ModelError` if it has none, or a
        damaged one)."""
        folder = Path(folder)
        doc = read_model_json(folder)
        net = net_from_json(doc, str(folder / FILE))
        try:
            return cls(net=net, demonstrations={str(d["name"]): d for d in doc.get("demonstrations", [])},
                       conflicts=list(doc.get("conflicts", [])),
                       applied={(str(a), int(b)) for a, b in doc.get("applied", [])}, folder=folder)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise ModelError(f"{folder / FILE}: not a demonet model ({type(exc).__name__}: {str(exc)[:200]})") from None

    @classmethod
    def open(cls, folder: str | Path | None) -> "Model":
        """The model of ``folder`` if it has one, else a new, empty one that saves there."""
        if folder is not None and cls.exists(folder):
            return cls.load(folder)
        return cls(folder=Path(folder) if folder is not None else None)

    def save(self, folder: str | Path | None = None) -> None:
        """Write model.json, then net.pnml, each atomically (to ``folder``, or where it was loaded from)."""
        from .pnml import write_pnml

        where = Path(folder) if folder is not None else self.folder
        if where is None:
            raise ValueError("this model has no folder to save to")
        where.mkdir(parents=True, exist_ok=True)
        doc = {"format": FORMAT, "version": VERSION, **net_to_json(self.net),
               "demonstrations": list(self.demonstrations.values()), "conflicts": self.conflicts,
               "applied": sorted([list(k) for k in self.applied])}
        atomic_write(where / FILE, json.dumps(doc, indent=1, sort_keys=False))
        atomic_write(where / "net.pnml", write_pnml(self.net))  # derived from the truth: at most one change behind

    def durations(self) -> dict[str, float]:
        """The median demonstrated duration of each transition's motions (seconds)."""
        seen: dict[str, list[float]] = {}
        for demo in self.demonstrations.values():
            for mo in demo.get("motions", []):
                try:
                    d = float(mo.get("duration") or 0)
                except (TypeError, ValueError):
                    continue
                if 0 < d < 3600:  # a motion's seconds: finite and bounded (an Infinity in model.json is not one)
                    seen.setdefault(mo["transition"], []).append(d)
        return {t: statistics.median(v) for t, v in seen.items()}
